"""Verification: an exact limit solution, the design path's order of accuracy, stiff launches, run-time checks."""
import math
import sys

import numpy as np
import pytest
from conftest import run_cli as run

from tpk_opt import SolverError, simulate
from tpk_opt.shooting import RowParameters, Shooter, columns


def single_volume_exit_speed(launcher, pressure_bar):
    """Closed form of the limit valve -> infinity, chamber -> 0: the cylinder's air expands
    isentropically from V1 to V1 + F_p L pushing the piston against the outboard pressure."""
    g, p0, v0 = launcher.gamma, launcher.cylinder_pressure_pa, launcher.cylinder_volume_m3
    vf = v0 + launcher.piston_area_m2 * launcher.stroke_m
    work = p0 * v0 ** g * (v0 ** (1 - g) - vf ** (1 - g)) / (g - 1)
    kinetic = work - pressure_bar * 1e5 * launcher.piston_area_m2 * launcher.stroke_m
    return math.sqrt(2.0 * kinetic / launcher.vehicle_mass_kg)


@pytest.mark.parametrize("pressure_bar", [2.0, 11.0])
def test_launch_tends_to_the_single_volume_expansion(launcher, pressure_bar):
    exact = single_volume_exit_speed(launcher, pressure_bar)
    errors = []
    for area_mm2, chamber_m3 in ((1e3, 1e-4), (1e4, 1e-5), (1e5, 1e-6)):
        r = simulate(launcher.replace(valve_area_max_mm2=area_mm2, chamber_volume_m3=chamber_m3), pressure_bar)
        assert r.success and r.mass_residual < 1e-12 and r.energy_residual < 1e-7
        errors.append(abs(r.exit_speed_mps / exact - 1.0))
    # measured: 22.6 %, 0.52 %, 0.0088 % at 2 bar; 24.3 %, 0.54 %, 0.0090 % at 11 bar
    assert errors[0] > errors[1] > errors[2]
    assert errors[2] < 2e-3  # the stiff launch within 0.2 % of the closed form


def test_the_stiff_launch_is_integrated_by_bdf(launcher):
    stiff = launcher.replace(valve_area_max_mm2=1e5, chamber_volume_m3=1e-6)
    r = simulate(stiff, 2.0)
    assert r.integrator == "bdf"
    assert r.exit_speed_mps == pytest.approx(single_volume_exit_speed(stiff, 2.0), rel=2e-3)
    assert simulate(launcher, 2.0).integrator == "adams"  # ordinary launches stay on Adams


def test_a_launch_no_integrator_manages_is_one_line_naming_the_stiffness(launcher, monkeypatch, capsys, tmp_path):
    sim = sys.modules["tpk_opt.simulate"]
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
    sim = sys.modules["tpk_opt.simulate"]
    monkeypatch.setattr(sim, "MAX_RESIDUAL", 1e-18)  # stricter than round-off: every launch "drifts"
    with pytest.raises(SolverError, match=r"the launch drifts: gas mass by .*, energy by .* \(relative"):
        simulate(launcher, 6.0, 20.0)


def _design_path_speeds(launcher, pressure_bar, area_mm2, grids):
    ref = simulate(launcher, pressure_bar, area_mm2)
    par = columns([RowParameters.of(launcher, pressure_bar)])
    shots = [Shooter(launcher.geometry, use_cache=False, n_intervals=n).shots(
        [area_mm2 / launcher.valve_area_max_mm2], [ref.exit_time_s / 0.1], par)[0] for n in grids]
    return ref, shots


@pytest.mark.parametrize("pressure_bar, area_mm2", [(2.0, 12.7166), (6.0, 26.3934), (10.0, 43.1407),
                                                    (11.0, 46.9351)])
def test_order_of_accuracy_of_the_design_path(launcher, pressure_bar, area_mm2):
    """RK4 is fourth order: the exit speed's differences between N = 32, 64, 128 intervals fall by
    2^4 (self-convergence, free of the reference's own error), and its error against the adaptive
    reference falls by about 16 from 32 to 64 intervals. The peak overload, a cubic-Hermite maximum
    between nodes, is O(h^4)-bounded but its ratios jump with where the peak falls between nodes; it
    is asserted against its error budget instead."""
    ref, shots = _design_path_speeds(launcher, pressure_bar, area_mm2, (32, 64, 128))
    v = [s.exit_speed_mps for s in shots]
    order_self = math.log2(abs(v[0] - v[1]) / abs(v[1] - v[2]))
    order_ref = math.log2(abs(v[0] - ref.exit_speed_mps) / abs(v[1] - ref.exit_speed_mps))
    # measured: self 3.79 ... 3.90, against the reference 3.78 ... 3.92
    assert abs(order_self - 4.0) <= 0.3 and abs(order_ref - 4.0) <= 0.3
    # the chosen N = 32: within 3e-5 m/s of the reference, and the peak within 4e-4 g
    assert abs(v[0] - ref.exit_speed_mps) < 3e-5
    peaks = np.array([abs(s.peak_overload_g - ref.peak_overload_g) for s in shots])
    assert peaks[0] < 4e-4 and peaks[2] < peaks[0] / 16
