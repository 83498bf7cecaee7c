"""The design path with the main valve's opening ramp: RK4 steps split at the ramp's corner against
the adaptive simulation of the exact ramp, and the smooth corner of the schedule's NLP (numbers in
docs/model.md)."""
import casadi as ca
import numpy as np
import pytest

from tpk_opt import build_table, optimize, simulate
from tpk_opt.designpath.graph import RowParameters, columns
from tpk_opt.designpath.shooting import Shooter
from tpk_opt.model.dynamics import RAMP_SMOOTHING, smooth_corner
from tpk_opt.sizing.problem import sized_scenario


def test_the_smooth_corner_is_the_ramp_without_bias():
    """The schedule's smooth ramp: 0 at the start, 1 beyond the corner, within w ln 2 of min(1, rho),
    and the same integral and first moment about the corner as the exact ramp (so its effect on a
    launch is of third order)."""
    w = RAMP_SMOOTHING
    rho = np.linspace(0.0, 1.0 + 60 * w, 600001)
    d = smooth_corner(rho, w) - np.minimum(1.0, rho)
    step = rho[1] - rho[0]
    assert abs(smooth_corner(0.0, w)) < 1e-15 and abs(d[-1]) < 1e-15
    assert np.max(np.abs(d)) <= w * np.log(2.0)
    assert abs(np.sum(d) * step) < 1e-3 * w * w and abs(np.sum(d * (rho - 1.0)) * step) < 1e-3 * w ** 3
    x = ca.SX.sym("x")  # finite derivatives far beyond the corner (the design path's rows reach rho ~ 1e4)
    grad = ca.Function("g", [x], [ca.gradient(smooth_corner(x, w), x)])
    assert all(np.isfinite(float(grad(r))) for r in (0.0, 1.0, 1e3, 1e6))


@pytest.mark.parametrize("opening_time_s", [0.005, 0.02])
def test_table_rows_follow_the_adaptive_ramp(launcher, opening_time_s):
    """Rows at whole steps on the RK4 design path (its steps split at the corner) against CVODES on the
    exact ramp: measured at worst 3.7e-5 m/s, 1.4e-5 g at 0.005 s and 5.5e-5 m/s, 8.3e-5 g at 0.02 s
    (steps across the corner were 1.2e-3 m/s and 2.3e-2 g off at 0.02 s, more than the builder's
    0.01 g margin)."""
    speed_tol, peak_tol = 2e-4, 3e-4
    la = launcher.replace(opening_time_s=opening_time_s)
    table = build_table(la, pressures_bar=[2.0, 6.0, 10.0, 11.0], refine=False)
    for row in table.rows:
        ref = simulate(la, row["pressure_bar"], row["area_mm2"])
        assert row["exit_speed_mps"] == pytest.approx(ref.exit_speed_mps, abs=speed_tol), row
        assert row["peak_overload_g"] == pytest.approx(ref.peak_overload_g, abs=peak_tol), row
    assert [r["status"] for r in table.rows] == ["ok", "ok", "ok", "valve-limited"]


def test_an_instant_opening_keeps_the_seed_design_path(launcher):
    """The seed's optimum at 6 bar, recorded before the ramp existed (bit for bit on this machine)."""
    s = optimize(launcher, 6.0)
    assert s.optimal_area_mm2 == pytest.approx(26.389672560538344, rel=1e-12, abs=0)
    assert s.nlp_peak_overload_g == pytest.approx(49.408245238708616, rel=1e-12, abs=0)


def test_the_sized_scenario_has_the_ramp(launcher):
    """Sizing's graph (the size an input) is the design path's, ramp included."""
    la = launcher.replace(opening_time_s=0.01)
    par = columns([RowParameters.of(la, p) for p in (2.0, 11.0)])
    w = np.array([[0.3, 1.0], [1.0, 0.8]])
    states = np.asarray(Shooter(la.geometry, use_cache=False).shoot.map(2)(w, par)[0])
    size = ca.DM([la.valve_area_max_m2, la.cylinder_volume_m3, la.chamber_volume_m3])
    x_end, v_end, _ = (np.asarray(v) for v in sized_scenario(la.geometry).map(2)(w, par, ca.repmat(size, 1, 2)))
    last = states.reshape(-1, 2, states.shape[1] // 2)[:, :, -1]
    np.testing.assert_allclose(v_end.ravel(), last[5], rtol=1e-12)
    instant = np.asarray(sized_scenario(la.geometry).map(2)(w, columns([RowParameters.of(launcher, p)
                                                                         for p in (2.0, 11.0)]),
                                                            ca.repmat(size, 1, 2))[1]).ravel()
    assert np.all(np.abs(v_end.ravel() - instant) > 1e-2)  # the ramp is there (the speeds at a fixed time)
