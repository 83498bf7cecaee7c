"""The design path's batch Newton on the exit time: rows that cannot exit are given up at once."""
import numpy as np
import pytest

from tpk_opt import simulate
from tpk_opt.optimiser import shooting
from tpk_opt.optimiser.graph import ROW, RowParameters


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
