"""The design path's batch Newton on the exit time: rows that cannot exit are given up at once."""
import numpy as np
import pytest

from tpk_opt import simulate
from tpk_opt.designpath import shooting
from tpk_opt.designpath.graph import ROW, RowParameters


def _counting(shooter):
    """Wrap the shooter's evaluations: returns the list of (function, rows) it is called with."""
    calls, call = [], shooter._call

    def counted(which, *args):
        calls.append((which, np.shape(args[-1])[1]))
        return call(which, *args)

    shooter._call = counted
    return calls


@pytest.fixture
def shooter(launcher):
    return shooting.Shooter(launcher.geometry, use_cache=False)


def test_a_vehicle_stopping_short_is_given_up_at_once(launcher):
    """A weak charge (25 bar in 1 L) at 11 bar: the vehicle comes to rest in the tube (the adaptive
    simulation agrees). Newton's method on the exit time stops for that row after its first
    evaluation instead of running to its iteration limit, while a row charged to 220 bar at 2 bar
    (an exit at 21.4 m/s with 20 mm2) converges as before."""
    weak = launcher.replace(cylinder_pressure_bar=25.0, cylinder_volume_m3=0.001)
    assert simulate(weak, 11.0).status == "no-exit"
    shooter = shooting.Shooter(weak.geometry, use_cache=False)
    openings = np.array([1.0, 20.0 / launcher.valve_area_max_mm2])
    par = np.column_stack([RowParameters.of(weak, 11.0).vector(),
                           RowParameters.of(weak, 2.0, cylinder_pressure_pa=220e5).vector()])
    calls = _counting(shooter)
    _, taus, converged = shooter.solve(openings, np.full(2, 3.0), par, target_speed=False)
    assert list(converged) == [False, True]
    exits = [rows for which, rows in calls if which == "exit"]
    assert exits[0] == 2 and all(rows == 1 for rows in exits[1:])  # the stopped row left after one
    assert len(exits) < shooting.NEWTON_MAX_ITER
    fig = shooter.figures(openings, np.full(2, 3.0), par)
    assert list(fig["exits"]) == [False, True] and np.isnan(fig["exit_speed_mps"][0])
    assert fig["exit_speed_mps"][1] == pytest.approx(simulate(weak.replace(cylinder_pressure_bar=220.0), 2.0,
                                                              20.0).exit_speed_mps, abs=1e-4)


def test_a_row_that_does_not_integrate_is_given_up(launcher, shooter):
    par = np.repeat(np.array(RowParameters.of(launcher, 6.0).vector())[:, None], 2, axis=1)
    par[ROW.vehicle_mass_kg, 0] = np.nan
    calls = _counting(shooter)
    _, _, converged = shooter.solve(np.array([0.5, 0.5]), np.ones(2), par, target_speed=True)
    assert list(converged) == [False, True]
    assert all(rows == 1 for _, rows in calls[1:])  # only the finite row iterates after the first call


@pytest.mark.parametrize("factor", [0.1, 6.0])
def test_a_start_far_from_the_exit_is_restarted_where_the_trajectory_reaches_the_stroke(launcher, shooter, factor):
    """A row started at a tenth or six times its launch time (a scan's step count far from the row's
    own) is restarted where its trial trajectory reaches the stroke: it converges to the same launch
    time as from a good start (the same RK4 solution, to the Newton tolerance) within 5 evaluations
    (the restart lands within about 1e-3 of the stroke; Newton then converges quadratically): 4 with
    the restart, where Newton's method alone, its steps bounded to half the launch time, took 9 and 6
    (measured with RESTART_ITERATIONS = ())."""
    par = np.array(RowParameters.of(launcher, 6.0).vector())[:, None]
    opening = np.array([30.0 / launcher.valve_area_max_mm2])
    _, tau, converged = shooter.solve(opening, np.ones(1), par, target_speed=False)
    assert converged[0]
    calls = _counting(shooter)
    _, far_tau, converged = shooter.solve(opening, tau * factor, par, target_speed=False)
    assert converged[0] and far_tau[0] == pytest.approx(tau[0], rel=1e-9)
    assert sum(which == "exit" for which, _ in calls) <= 5
    # the trial trajectories: at 0.1 the launch is looked at over 0.4 and 1.6 times its launch time
    assert sum(which == "shoot" for which, _ in calls) == (2 if factor < 1.0 else 1)


def test_first_crossing_of_a_known_motion():
    """The Hermite crossing of x = t^2 (exact in a cubic) at 0.5 m is sqrt(0.5) s; a motion that turns
    back before the stroke stalls at the first grid point moving backwards; a row that does not
    integrate neither crosses nor stalls."""
    from tpk_opt.designpath.discretisation import first_crossing
    t = np.linspace(0.0, 1.0, 11)[:, None]
    x = np.hstack([t**2, 0.4 * np.sin(3.0 * t), np.full_like(t, np.nan)])
    v = np.hstack([2.0 * t, 1.2 * np.cos(3.0 * t), np.full_like(t, np.nan)])
    t_exit, t_stall = first_crossing(np.broadcast_to(t, x.shape), x, v, 0.5)
    assert t_exit[0] == pytest.approx(np.sqrt(0.5), rel=1e-12) and np.isnan(t_stall[0])
    assert np.isnan(t_exit[1]) and t_stall[1] == pytest.approx(0.6)  # cos(3 t) < 0 from t = 0.52
    assert np.isnan(t_exit[2]) and np.isnan(t_stall[2])
