"""Verification: an exact limit solution, the design path's order of accuracy, stiff launches, run-time checks."""
import functools
import math
import sys

import numpy as np
import pytest
from conftest import run_cli as run

from tpk_opt import SolverError, simulate
from tpk_opt.designpath.graph import RowParameters, columns
from tpk_opt.designpath.shooting import Shooter

#: One worker runs the module (``--dist loadgroup``), so the stiff launch two tests judge is simulated once.
pytestmark = pytest.mark.xdist_group("verification")


@functools.cache
def limit_launch(launcher, pressure_bar):
    """``simulate(launcher, pressure_bar)`` once per launcher and pressure (a frozen, hashable dataclass): the
    stiffest launch of the limit, at 2 bar, is judged against the closed form by both tests below."""
    return simulate(launcher, pressure_bar)


def single_volume_exit_speed(launcher, pressure_bar):
    """Closed form of the limit valve -> infinity, chamber -> 0: the cylinder's air expands
    isentropically from V1 to V1 + F_p L pushing the piston against the outboard pressure."""
    g, p0, v0 = launcher.gamma, launcher.cylinder_pressure_pa, launcher.cylinder_volume_m3
    vf = v0 + launcher.piston_area_m2 * launcher.stroke_m
    work = p0 * v0 ** g * (v0 ** (1 - g) - vf ** (1 - g)) / (g - 1)
    kinetic = work - pressure_bar * 1e5 * launcher.piston_area_m2 * launcher.stroke_m
    return math.sqrt(2.0 * kinetic / launcher.vehicle_mass_kg)


@pytest.mark.slow  # the default suite's time (2 minutes on two cores)
@pytest.mark.parametrize("pressure_bar", [2.0, 11.0])
def test_launch_tends_to_the_single_volume_expansion(launcher, pressure_bar):
    exact = single_volume_exit_speed(launcher, pressure_bar)
    errors = []
    for area_mm2, chamber_m3 in ((1e3, 1e-4), (1e4, 1e-5), (1e5, 1e-6)):
        r = limit_launch(launcher.replace(valve_area_max_mm2=area_mm2, chamber_volume_m3=chamber_m3), pressure_bar)
        assert r.success and r.mass_residual < 1e-12 and r.energy_residual < 1e-7
        errors.append(abs(r.exit_speed_mps / exact - 1.0))
    # measured: 22.6 %, 0.52 %, 0.0088 % at 2 bar; 24.3 %, 0.54 %, 0.0090 % at 11 bar
    assert errors[0] > errors[1] > errors[2]
    assert errors[2] < 2e-3  # the stiff launch within 0.2 % of the closed form


def test_the_stiff_launch_is_integrated_by_bdf(launcher):
    stiff = launcher.replace(valve_area_max_mm2=1e5, chamber_volume_m3=1e-6)
    r = limit_launch(stiff, 2.0)
    assert r.integrator == "bdf"
    assert r.exit_speed_mps == pytest.approx(single_volume_exit_speed(stiff, 2.0), rel=2e-3)
    assert simulate(launcher, 2.0).integrator == "adams"  # ordinary launches stay on Adams


def test_a_launch_no_integrator_manages_is_one_line_naming_the_stiffness(launcher, monkeypatch, capsys, tmp_path):
    sim = sys.modules["tpk_opt.model.simulate"]
    for method in sim.CVODES_METHODS:
        monkeypatch.setitem(sim.CVODES_METHODS, method, {**sim.CVODES_METHODS[method], "max_num_steps": 5})
    monkeypatch.setattr(sim, "_THREAD", type(sim._THREAD)())
    with pytest.raises(SolverError) as exc:
        simulate(launcher, 2.0)
    text = str(exc.value)
    assert "\n" not in text and "adams: CV_TOO_MUCH_WORK" in text and "bdf: CV_TOO_MUCH_WORK" in text
    assert "makes a launch stiff" in text
    code, out, err = run(capsys, "simulate", "--pressure", "2")
    assert code == 3 and out == "" and len(err.strip().splitlines()) == 1


def test_every_launch_reports_its_residuals(capsys, launcher):
    code, out, _ = run(capsys, "simulate", "--pressure", "6", "--json")
    import json
    data = json.loads(out)
    assert code == 0 and 0 <= data["mass_residual"] < 1e-12 and 0 <= data["energy_residual"] < 1e-8
    assert data["integrator"] == "adams"


def test_a_drifting_launch_is_an_error(launcher, monkeypatch):
    result = sys.modules["tpk_opt.model.launch_result"]  # where a launch's drift is checked
    monkeypatch.setattr(result, "MAX_RESIDUAL", 1e-18)  # stricter than round-off: every launch "drifts"
    with pytest.raises(SolverError, match=r"the launch drifts: gas mass by .*, energy by .* \(relative"):
        simulate(launcher, 6.0, 20.0)


def _design_path_speeds(launcher, pressure_bar, area_mm2, grids):
    ref = simulate(launcher, pressure_bar, area_mm2)
    par = columns([RowParameters.of(launcher, pressure_bar)])
    shots = [Shooter(launcher.geometry, use_cache=False, n_intervals=n).shots(
        [area_mm2 / launcher.valve_area_max_mm2], [ref.exit_time_s / 0.1], par)[0] for n in grids]
    return ref, shots


DEFAULT_ROWS = [(2.0, 12.7166), (6.0, 26.3934), (10.0, 43.1407), (11.0, 46.9351)]


def _observed_orders(values):
    """Observed orders of accuracy ``log2(|f_N - f_2N| / |f_2N - f_4N|)`` from successive doublings."""
    return [math.log2(abs(a - b) / abs(b - c)) for a, b, c in zip(values, values[1:], values[2:])]


@pytest.mark.parametrize("pressure_bar, area_mm2", DEFAULT_ROWS)
def test_order_of_accuracy_of_the_design_path(launcher, pressure_bar, area_mm2):
    """RK4 is fourth order: the exit speed's differences between N = 32, 64, 128 intervals fall by
    2^4 (self-convergence, free of the reference's own error), and its error against the adaptive
    reference falls by about 16 from 32 to 64 intervals. At the chosen N = 32 both figures are far
    inside what the gate allows (0.01 m/s, 0.05 g)."""
    ref, shots = _design_path_speeds(launcher, pressure_bar, area_mm2, (32, 64, 128))
    v = [s.exit_speed_mps for s in shots]
    order_ref = math.log2(abs(v[0] - ref.exit_speed_mps) / abs(v[1] - ref.exit_speed_mps))
    # measured: self 3.79 ... 3.90, against the reference 3.78 ... 3.92
    assert abs(_observed_orders(v)[0] - 4.0) <= 0.3 and abs(order_ref - 4.0) <= 0.3
    # the chosen N = 32: within 3e-5 m/s and (peak on the RK4 solution itself) 4e-5 g of the reference
    assert abs(v[0] - ref.exit_speed_mps) < 3e-5
    peaks = np.array([abs(s.peak_overload_g - ref.peak_overload_g) for s in shots])
    assert peaks[0] < 4e-5 and peaks[1] < peaks[0] / 8


@pytest.mark.slow
@pytest.mark.parametrize("pressure_bar, area_mm2", DEFAULT_ROWS)
def test_order_of_accuracy_of_the_peak_overload(launcher, pressure_bar, area_mm2):
    """The peak overload is found on the RK4 solution (Newton along a partial step), so it carries
    RK4's order: from N = 128, 256, 512 (its differences, 1e-8 ... 1e-10 g, are far above round-off
    and free of the reference's 1e-8 g) both figures show fourth order. Coarser grids are
    pre-asymptotic for the peak (the h^5 term still competes, 6-11 bar); at 2 bar the h^4 term nearly
    cancels and the peak converges faster than fourth order, which the test allows from above."""
    _, shots = _design_path_speeds(launcher, pressure_bar, area_mm2, (128, 256, 512))
    speed = _observed_orders([s.exit_speed_mps for s in shots])[0]
    peak = _observed_orders([s.peak_overload_g for s in shots])[0]
    # measured: speed 3.95 ... 3.98; peak 3.83 ... 3.91 (6-11 bar), 6.5 at 2 bar
    assert abs(speed - 4.0) <= 0.3
    assert peak >= 3.7 and (pressure_bar == 2.0 or peak <= 4.3)
