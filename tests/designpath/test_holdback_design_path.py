"""The design path with a holdback (``release_force_n``): the hold marched, the release placed, the
motion on its own grid; against the adaptive simulation and the independent scipy reference.

The tolerances: the design path is RK4 on 32 intervals; without a holdback it is within about
2e-5 m/s and 2e-5 g of CVODES on the default launcher (``tests/model/test_verification.py``). With a
holdback the same holds when the motion runs on the grid laid over what follows the release; a
step across the acceleration's jump was 0.16 m/s off on a 0.29 s hold (measured before the release
was placed).
"""
import numpy as np
import pytest
from scipy_reference import Plain, launch

from tpk_opt.config.params import Launcher
from tpk_opt.designpath.graph import RowParameters, columns
from tpk_opt.designpath.shooting import Shooter
from tpk_opt.model.simulate import simulate

#: name: (launcher overrides, outboard pressure [bar], areas [mm^2])
LAUNCHERS = {
    "5 kN": (dict(release_force_n=5000.0), 6.0, (10.0, 26.0, 46.0)),
    "40 kN, a long hold, friction": (dict(release_force_n=40000.0, friction_force_n=1000.0), 6.0, (5.0, 26.0)),
    "hold past a 0.1 s opening": (dict(release_force_n=40000.0, friction_force_n=1000.0, opening_time_s=0.1), 6.0,
                                  (10.0, 46.0)),
    "release below the friction": (dict(release_force_n=500.0, friction_force_n=1000.0), 6.0, (26.0, 46.0)),
}


def _design(launcher, pressure_bar, areas_mm2):
    shooter = Shooter(launcher.geometry, use_cache=False)
    openings = np.asarray(areas_mm2) / launcher.valve_area_max_mm2
    par = columns([RowParameters.of(launcher, pressure_bar)] * len(openings))
    return shooter.figures(openings, np.ones(len(openings)), par)


@pytest.mark.parametrize("name", [pytest.param(n, marks=() if n == "5 kN" else pytest.mark.slow) for n in LAUNCHERS])
def test_the_design_path_follows_the_adaptive_launch_through_the_release(name):
    overrides, pressure, areas = LAUNCHERS[name]
    la = Launcher.default().replace(**overrides)
    assert la.geometry.holdback
    fig = _design(la, pressure, areas)
    for i, area in enumerate(areas):
        ref = simulate(la, pressure, area)
        assert ref.release_time_s is not None and ref.status == "ok"
        assert fig["exits"][i]
        assert fig["exit_speed_mps"][i] == pytest.approx(ref.exit_speed_mps, abs=1e-4), area
        assert fig["peak_overload_g"][i] == pytest.approx(ref.peak_overload_g, abs=1e-3), area
        assert fig["exit_time_s"][i] == pytest.approx(ref.exit_time_s, abs=1e-5), area


def test_the_design_path_with_a_hold_agrees_with_the_scipy_reference():
    """The independent reference (DOP853, the hold ended by an event), not tpk_opt's own simulation."""
    la = Launcher.default().replace(release_force_n=20000.0, opening_time_s=0.02)
    fig = _design(la, 6.0, [26.0])
    ref = launch(Plain.from_launcher(la, 6.0, 26.0))
    assert ref["release_time"] > la.opening_time_s * 26.0 / la.valve_area_max_mm2  # the hold outlasts the ramp
    assert fig["exit_speed_mps"][0] == pytest.approx(ref["exit_speed"], abs=1e-4)
    assert fig["peak_overload_g"][0] == pytest.approx(ref["peak_overload"], abs=1e-3)


def test_a_latch_that_never_lets_go_is_no_exit_on_the_design_path_too():
    la = Launcher.default().replace(release_force_n=1e6)  # over the equalised pressure's force (1.9e5 N)
    assert simulate(la, 6.0, 26.0).status == "no-exit"
    fig = _design(la, 6.0, [26.0])
    assert not fig["exits"][0] and np.isnan(fig["exit_speed_mps"][0])


def test_a_zero_release_force_in_a_holdback_geometry_is_the_seed_launch():
    """A tolerance box may reach R = 0: the holdback graph then lets go at ignition and the launch is the
    plain one (within RK4's round-off of the graph without the hold)."""
    plain = Launcher.default()
    boxed = plain.replace(tolerance_release_force_n=0.0, uncertainty_release_force_n=10.0, release_force_n=100.0)
    assert boxed.geometry.holdback and not plain.geometry.holdback
    zero = Shooter(boxed.geometry, use_cache=False)
    par = columns([RowParameters.of(plain, 6.0)])
    ours = zero.figures(np.array([0.55]), np.ones(1), par)
    seed = Shooter(plain.geometry, use_cache=False).figures(np.array([0.55]), np.ones(1), par)
    for key in ("exit_speed_mps", "peak_overload_g", "exit_time_s"):
        assert ours[key][0] == pytest.approx(seed[key][0], rel=1e-12), key


def test_the_sizing_scenario_holds_as_the_design_path_does():
    """``design``'s NLP integrates the hold as the design path does: at the launcher's own size its
    graph gives the design path's end state and overload points (identical operations)."""
    import casadi as ca

    from tpk_opt.sizing.problem import sized_scenario

    la = Launcher.default().replace(release_force_n=40000.0, friction_force_n=1000.0, opening_time_s=0.02)
    par = columns([RowParameters.of(la, p) for p in (2.0, 6.0, 11.0)])
    w = np.array([[0.3, 0.6, 1.0], [1.5, 1.4, 1.2]])
    paths = Shooter(la.geometry, use_cache=False).trajectories(w[0], w[1], par)
    size = ca.repmat(ca.DM([la.valve_area_max_m2, la.cylinder_volume_m3, la.chamber_volume_m3]), 1, 3)
    x_end, v_end, points = (np.asarray(v) for v in sized_scenario(la.geometry).map(3)(w, par, size))
    assert np.all(paths.release[0] == 1.0)  # every launch let go within its time
    np.testing.assert_allclose(x_end.ravel(), paths.states[4, -1], rtol=1e-12)
    np.testing.assert_allclose(v_end.ravel(), paths.states[5, -1], rtol=1e-12)
    np.testing.assert_allclose(points, paths.overload_points, rtol=1e-12)
