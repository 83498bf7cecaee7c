import sys

import numpy as np
import pytest
from scipy_reference import Plain, launch

from tpk_opt import InputError, simulate
from tpk_opt.config.environment import STANDARD_GRAVITY, depth_to_pressure_bar
from tpk_opt.core.errors import SolverError
from tpk_opt.model.sensitivity import figure_derivatives
from tpk_opt.model.stall import MAX_STALLS

LAUNCHES = [(2.0, None), (11.0, None), (6.0, 20.0), (2.0, 5.0)]


@pytest.fixture(scope="module")
def launches(launcher):
    return [simulate(launcher, p, a) for p, a in LAUNCHES]


def test_mass_and_energy_are_conserved(launches):
    # invariants of the model (docs/model.md), measured as the largest relative deviation
    # from the initial value over all output samples (exit state included)
    for r in launches:
        mass = r.m1_kg + r.m2_kg
        assert np.max(np.abs(mass - mass[0])) / mass[0] < 1e-8
        assert np.max(np.abs(r.energy_j - r.energy_j[0])) / r.energy_j[0] < 1e-8


def test_launch_ends_exactly_at_the_stroke(launcher, launches):
    for r in launches:
        assert r.status == "ok" and r.success
        assert r.x_m[-1] == pytest.approx(launcher.stroke_m, rel=1e-12)
        assert r.time_s[-1] == r.exit_time_s and r.v_mps[-1] == r.exit_speed_mps
        assert np.all(np.diff(r.x_m) >= 0) and np.all(r.x_m[:-1] < launcher.stroke_m)


def test_peak_is_the_true_maximum(launcher, launches):
    # against the independent scipy model, whose peak is an event on dP2/dt = 0 (exact to its
    # rtol 1e-12): the refined peak agrees to 1e-8, the largest sample does not have to
    for (p, a), r in zip(LAUNCHES, launches):
        ref = launch(Plain.from_launcher(launcher, p, a if a is not None else launcher.valve_area_max_mm2), rtol=1e-12)
        assert r.peak_overload_g == pytest.approx(ref["peak_overload"], rel=1e-8)
        assert r.overload_g.max() <= ref["peak_overload"] * (1 + 1e-9)
        assert r.time_s[0] < r.peak_time_s < r.exit_time_s


def test_peak_pressure_and_overload_are_consistent(launcher, launches):
    # n = (P2 - P_out) F_p / (m g0): at the peak both are maximal together
    for r in launches:
        n = (r.peak_pressure_bar - r.pressure_bar) * 1e5 * launcher.piston_area_m2 / (
            launcher.vehicle_mass_kg * STANDARD_GRAVITY)
        assert n == pytest.approx(r.peak_overload_g, rel=1e-12)


def test_cylinder_pressure_independent_of_depth_when_choked(launcher):
    # the seed: "the pressure in the cylinder in the absence of regulation does not
    # depend on the pressure of the external environment" (choked flow)
    a, b = simulate(launcher, 2.0), simulate(launcher, 11.0)
    t = np.linspace(0, min(a.exit_time_s, b.exit_time_s), 50)
    assert np.max(b.p2_bar / b.p1_bar) < 0.528
    assert np.allclose(np.interp(t, a.time_s, a.p1_bar), np.interp(t, b.time_s, b.p1_bar), rtol=1e-6)


def test_more_area_more_speed_and_overload(launcher):
    small, large = simulate(launcher, 6.0, 20.0), simulate(launcher, 6.0, 40.0)
    assert large.exit_speed_mps > small.exit_speed_mps
    assert large.peak_overload_g > small.peak_overload_g


def test_vehicle_rests_on_stops_without_nan(launcher):
    r = simulate(launcher, 2.0, 1.0)
    for key in ("p1_bar", "p2_bar", "overload_g", "v_mps", "t2_k"):
        assert np.all(np.isfinite(getattr(r, key)))
    assert np.all(r.v_mps >= 0)


def test_no_exit_has_no_exit_speed(launcher):
    weak = launcher.replace(cylinder_pressure_bar=25.0, cylinder_volume_m3=0.001)
    r = simulate(weak, 11.0)
    assert r.status == "no-exit" and not r.success
    assert r.exit_speed_mps is None and r.exit_time_s is None
    assert r.to_dict()["exit_speed_mps"] is None
    # frictionless, the vehicle swings in the tube: followed until no gas crosses the valve over a swing
    # and its turning point repeats (tpk_opt.model.stall), then no-exit
    assert 1 < r.stalls < MAX_STALLS and "oscillates in the tube for good between 0.0588 and 0.1016 m" in r.message
    assert r.to_dict()["stalls"] == r.stalls and r.travel_ratio < 1.0


def test_a_stall_is_followed_to_the_exit(launcher):
    """Fully open at 430 m the default launcher stalls at 0.964 m, slides back and leaves after all
    (issue 42: an independent integration that follows the stall gives about 2.85 m/s after 0.47 s;
    tests/model/test_stall_reference.py compares with the scipy reference to 1e-6)."""
    r = simulate(launcher, float(depth_to_pressure_bar(430.0, *launcher.sea)))
    assert r.success and r.stalls >= 1 and "after 2 stall(s)" in r.message
    assert r.exit_speed_mps == pytest.approx(2.85, abs=0.01) and r.exit_time_s == pytest.approx(0.47, abs=0.01)
    assert np.any(r.v_mps < 0) and max(r.mass_residual, r.energy_residual) < 1e-9
    with pytest.raises(InputError, match="no sensitivities of a launch that stalls"):
        figure_derivatives(launcher, r.pressure_bar, result=r)


def test_friction_brings_a_stalled_vehicle_to_rest_for_good(launcher):
    r = simulate(launcher.replace(friction_force_n=500.0), float(depth_to_pressure_bar(600.0, *launcher.sea)))
    assert r.status == "no-exit" and r.stalls >= 1
    assert "comes to rest for good at 0.8961 m of 1.029 m" in r.message


@pytest.mark.parametrize("kwargs, fragment", [
    (dict(pressure_bar=-1.0), "pressure_bar = -1.0"),
    (dict(pressure_bar=float("nan")), "pressure_bar = nan"),
    (dict(pressure_bar=300.0), "below the cylinder charge"),
    (dict(pressure_bar=5.0, area_mm2=0.0), "area_mm2 = 0.0"),
    (dict(pressure_bar=5.0, area_mm2=1000.0), "exceeds the fully open valve"),
])
def test_bad_input_names_the_parameter(launcher, kwargs, fragment):
    with pytest.raises(InputError) as exc:
        simulate(launcher, **kwargs)
    assert fragment in str(exc.value)


@pytest.mark.parametrize("override, message", [
    ({"area_m2": 1e-5}, "area_m2: not an override"),
    ({"pressure_out_pa": 6e5}, "pressure_out_pa: not an override"),
    ({"stroke": 1.0}, r"unknown parameter\(s\) \['stroke'\]; known: discharge_coefficient, vehicle_mass_kg"),
])
def test_an_override_of_a_launch_argument_or_an_unknown_name_is_an_input_error(override, message):
    from tpk_opt import Launcher, optimize

    with pytest.raises(InputError, match=message):
        simulate(Launcher.default(), 6.0, 20.0, **override)
    with pytest.raises(InputError, match=message):
        optimize(Launcher.default(), 6.0, **override)


def test_the_histories_function_gives_the_outputs_numbers(launcher):
    """A launch's histories go through ``LaunchModel.histories`` (the outputs without the overload's
    derivatives, a third of the operations): the same numbers, bit for bit, as ``outputs``."""
    from tpk_opt.core.backend import call_columns
    from tpk_opt.model.launch_model import launch_model
    from tpk_opt.model.simulate import parameter_vector

    model = launch_model(launcher)
    p = np.asarray(parameter_vector(launcher, 6e5, 26e-6), float)
    rng = np.random.default_rng(3)
    s = np.asarray(model.initial(p)).reshape(-1, 1) * (1.0 + 0.2 * rng.random((len(model.scale), 300)))
    full = dict(zip(model.OUTPUTS, call_columns(model.outputs, s, p)))
    kept = dict(zip(model.HISTORY_OUTPUTS, call_columns(model.histories, s, p)))
    assert set(kept) == set(model.OUTPUTS) - {"overload_rate_g_s", "overload_curvature_g_s2"}
    for name, values in kept.items():
        assert np.array_equal(values, full[name]), name
    assert model.histories.n_instructions() < 0.5 * model.outputs.n_instructions()


def test_a_launch_no_method_integrates_blames_the_smaller_volume(launcher, monkeypatch):
    """The message names the volume that makes the launch stiff (issue 46: a 1e-9 m3 cylinder was
    blamed on "a chamber of 2.5 L")."""
    sim = sys.modules["tpk_opt.model.simulate"]

    def fails(run, pressure_bar, area_mm2):
        raise SolverError("CV_TOO_MUCH_WORK")

    monkeypatch.setattr(sim, "_simulate", fails)
    with pytest.raises(SolverError) as exc:
        simulate(launcher.replace(cylinder_volume_m3=1e-6), 6.0, 20.0)
    assert "a valve of 20 mm2 between a cylinder of 0.001 L and the other volume" in str(exc.value)
    with pytest.raises(SolverError, match="between a chamber of 2.5 L"):
        simulate(launcher, 6.0, 20.0)
