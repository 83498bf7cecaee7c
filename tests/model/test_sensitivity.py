import json

import pytest
from conftest import run_cli as run

from tpk_opt import launch_sensitivities, simulate
from tpk_opt.model.sensitivity import FIGURES, figure_derivatives

NAMES = ["area_mm2", "stroke_m", "air_temperature_k", "vehicle_mass_kg", "cylinder_pressure_bar",
         "discharge_coefficient", "pressure_bar"]
STEPS = {"area_mm2": 1e-3, "stroke_m": 1e-5, "air_temperature_k": 1e-3, "vehicle_mass_kg": 1e-4,
         "cylinder_pressure_bar": 1e-3, "discharge_coefficient": 1e-6, "pressure_bar": 1e-4}


def _figures(launcher, name, delta):
    r = _launch(launcher, name, delta)
    return r.exit_speed_mps, r.peak_overload_g


@pytest.mark.parametrize("name", NAMES)
def test_pressure_and_time_derivatives_match_central_differences(launcher, name):
    # the figures a test firing may record besides speed and overload (calibration's residuals)
    _, d = figure_derivatives(launcher, 6.0, 30.0, NAMES)
    h = STEPS[name]
    plus, minus = (_launch(launcher, name, sign * h) for sign in (1, -1))
    for figure in ("peak_pressure_bar", "exit_time_s"):
        fd = (getattr(plus, figure) - getattr(minus, figure)) / (2 * h)
        if name == "stroke_m" and figure == "peak_pressure_bar":  # interior peak: the stroke does not move it
            assert d[figure][name] == 0.0 and abs(fd) < 1e-6
        else:
            assert d[figure][name] == pytest.approx(fd, rel=1e-4), figure
    assert set(d) == set(FIGURES)


def _launch(launcher, name, delta, pressure=6.0, area=30.0):
    if name == "area_mm2":
        return simulate(launcher, pressure, area + delta)
    if name == "pressure_bar":
        return simulate(launcher, pressure + delta, area)
    return simulate(launcher.replace(**{name: getattr(launcher, name) + delta}), pressure, area)


@pytest.mark.parametrize("name", NAMES)
def test_sensitivities_match_central_differences(launcher, name):
    _, ds, dn = launch_sensitivities(launcher, 6.0, 30.0, NAMES)
    h = STEPS[name]
    (vp, np_), (vm, nm) = _figures(launcher, name, h), _figures(launcher, name, -h)
    assert ds[name] == pytest.approx((vp - vm) / (2 * h), rel=1e-4)
    if name == "stroke_m":  # the peak is interior: the stroke does not move it
        assert dn[name] == 0.0 and abs(np_ - nm) < 1e-9
    else:
        assert dn[name] == pytest.approx((np_ - nm) / (2 * h), rel=1e-4)


def test_signs_are_physical(launcher):
    _, ds, dn = launch_sensitivities(launcher, 6.0, 30.0, NAMES)
    assert ds["area_mm2"] > 0 and dn["area_mm2"] > 0
    assert ds["vehicle_mass_kg"] < 0 and ds["pressure_bar"] < 0
    assert ds["air_temperature_k"] > 0  # hotter air flows faster (mass flow ~ sqrt(T) in energy)


def test_optimize_json_sensitivities_match_finite_differences(capsys, launcher):
    code, out, _ = run(capsys, "optimize", "--pressure", "6", "--json")
    data = json.loads(out)
    sens = data["sensitivities"]
    area = data["area_mm2"]
    steps = {"air_temperature_k": 1e-3, "vehicle_mass_kg": 1e-4, "cylinder_pressure_bar": 1e-3,
             "discharge_coefficient": 1e-6}
    for name, h in steps.items():
        plus = simulate(launcher.replace(**{name: getattr(launcher, name) + h}), 6.0, area)
        minus = simulate(launcher.replace(**{name: getattr(launcher, name) - h}), 6.0, area)
        assert sens["exit_speed_mps"][name] == pytest.approx(
            (plus.exit_speed_mps - minus.exit_speed_mps) / (2 * h), rel=1e-4)
        assert sens["peak_overload_g"][name] == pytest.approx(
            (plus.peak_overload_g - minus.peak_overload_g) / (2 * h), rel=1e-4)
    assert sens["exit_speed_mps"]["motor_steps"] < 0  # one more step closes the valve


def test_table_json_rows_carry_sensitivities(capsys, tmp_path):
    path = tmp_path / "t.json"
    assert run(capsys, "table", "--pressures", "5:6:1", "--sensitivities", "-o", path)[0] == 0
    rows = json.loads(path.read_text())["rows"]
    assert set(rows[0]["sensitivities"]) == {"exit_speed_mps", "peak_overload_g"}
    assert rows[0]["sensitivities"]["peak_overload_g"]["vehicle_mass_kg"] < 0


#: Holdbacks whose release is an event of the launch: the peak just after it (R = 40 kN, the
#: overload falling from the jump), an interior peak (5 kN) and a release after the 0.02 s opening
#: ramp's corner (the integration split there as well).
HOLDBACKS = {"5 kN": dict(release_force_n=5000.0, friction_force_n=300.0),
             "40 kN": dict(release_force_n=40000.0, friction_force_n=1000.0),
             "40 kN after the ramp": dict(release_force_n=40000.0, friction_force_n=1000.0, opening_time_s=0.02)}
HOLD_STEPS = {"release_force_n": 1.0, "friction_force_n": 0.1, "area_mm2": 1e-4, "vehicle_mass_kg": 1e-4,
              "cylinder_pressure_bar": 1e-3, "pressure_bar": 1e-4}


@pytest.mark.parametrize("case", HOLDBACKS)
def test_derivatives_through_the_holdbacks_release_match_central_differences(launcher, case):
    """dt_r/dp from the release's margin (implicit function theorem), the states' sensitivities
    carried across it: every figure against central differences of the adaptive simulation (their
    own error about 1e-7 relative at these steps, so 1e-4 relative or 1e-6 absolute)."""
    held = launcher.replace(**HOLDBACKS[case])
    names = list(HOLD_STEPS)
    result, d = figure_derivatives(held, 6.0, 26.0, names)
    assert result.release_time_s is not None
    for name in names:
        h = HOLD_STEPS[name]
        plus, minus = (_launch(held, name, sign * h, area=26.0) for sign in (1, -1))
        for figure in FIGURES:
            fd = (getattr(plus, figure) - getattr(minus, figure)) / (2 * h)
            assert d[figure][name] == pytest.approx(fd, rel=1e-4, abs=1e-6), (name, figure)
