"""simulate() against the independent plain scipy model (tests/scipy_reference.py).

Tolerances from the issue: exit speed 1e-6 relative, peak overload 1e-5.
Both integrators run at tolerances far tighter than that (CVODES rtol 1e-10,
DOP853 rtol 1e-12), so a disagreement is a modelling difference, not noise.
"""
import numpy as np
import pytest
from scipy_reference import Plain, _parts, launch

from tpk_opt import Launcher, simulate
from tpk_opt.gas.ideal import critical_pressure_ratio

CASES = {
    # name: (launcher overrides, pressure_bar, area_mm2)
    "defaults-shallow-throttled": ({}, 2.0, 20.0),
    "small-caliber-light": (dict(caliber_m=0.1, vehicle_mass_kg=15.0, cylinder_volume_m3=0.004,
                                 cylinder_pressure_bar=150.0), 5.0, 30.0),
    "heavy-large": (dict(caliber_m=0.2, vehicle_mass_kg=60.0, cylinder_volume_m3=0.012,
                         chamber_volume_m3=0.005, cylinder_pressure_bar=200.0, stroke_m=1.5,
                         valve_area_max_mm2=200.0), 8.0, 150.0),
    "helium": (dict(gamma=5.0 / 3.0, gas_constant_j_kg_k=2077.0, air_temperature_k=280.0), 4.0, 20.0),
    "subcritical": (dict(cylinder_pressure_bar=30.0, cylinder_volume_m3=0.03, chamber_volume_m3=0.001,
                         valve_area_max_mm2=3000.0, discharge_coefficient=0.8), 2.0, 3000.0),
    # the model variants of the ideal gas: Coulomb friction, wall heat transfer, both
    "friction": (dict(friction_force_n=2000.0), 6.0, 26.3934),
    "wall-heat": (dict(wall_heat_transfer_w_m2_k=500.0), 6.0, 26.3934),
    "friction-and-strong-wall-heat": (dict(friction_force_n=1000.0, wall_heat_transfer_w_m2_k=2000.0), 6.0, 26.3934),
}


def _pair(overrides, pressure, area):
    la = Launcher.default().replace(**overrides)
    return la, simulate(la, pressure, area), launch(Plain.from_launcher(la, pressure, area))


@pytest.mark.parametrize("name", list(CASES))
def test_exit_speed_and_peak_agree_with_scipy(name):
    la, ours, ref = _pair(*CASES[name])
    assert ours.status == ref["status"] == "ok"
    assert ours.exit_speed_mps == pytest.approx(ref["exit_speed"], rel=1e-6)
    assert ours.exit_time_s == pytest.approx(ref["exit_time"], rel=1e-6)
    assert ours.peak_overload_g == pytest.approx(ref["peak_overload"], rel=1e-5)


def test_subcritical_case_is_mostly_subcritical():
    la, ours, ref = _pair(*CASES["subcritical"])
    beta = ours.p2_bar / ours.p1_bar
    frac = np.mean(beta > critical_pressure_ratio(la.gamma))
    assert frac > 0.5, f"only {frac:.0%} of the samples are subcritical"


def test_no_exit_agrees_with_scipy():
    overrides = dict(cylinder_pressure_bar=25.0, cylinder_volume_m3=0.001)
    la, ours, ref = _pair(overrides, 11.0, 46.9351)
    assert ours.status == ref["status"] == "no-exit"
    assert ours.exit_speed_mps is None and ours.exit_time_s is None
    assert ours.peak_overload_g == pytest.approx(ref["peak_overload"], rel=1e-5)
    # both stall at the same travel (scipy's stop event is exact, and so is ours: tpk_opt.model.events);
    # ours follows the launch on (tpk_opt.model.stall): the frictionless vehicle oscillates in the tube
    x_stop_ref = ref["sol"].y[4, -1]
    first_back = np.nonzero(ours.v_mps < 0)[0][0]
    assert ours.x_m[:first_back].max() == pytest.approx(x_stop_ref, rel=1e-8)
    assert ours.stalls > 1 and ours.x_m.max() < la.stroke_m


def test_reference_model_is_the_same_flow_law():
    # guard on the cross-check itself: the plain flow is continuous at beta_cr
    q = Plain()
    bcr = critical_pressure_ratio(q.gamma)
    y = np.array([1.5, 293.15, 0.0, 293.15, 0.0, 0.0])
    p1 = y[0] * q.r * y[1] / q.v1
    flows = []
    for b in (bcr * (1 - 1e-9), bcr * (1 + 1e-9)):
        y[2] = b * p1 * q.v20 / (q.r * y[3])
        flows.append(-_parts(q, y)[0][0])
    assert flows[0] == pytest.approx(flows[1], rel=1e-7)
