"""Launches predicted from a reference launch (the batch Monte Carlo's evaluation) against the design
path's Newton solution, and the buffered evaluation of CasADi functions on numpy arrays."""
import importlib

import casadi as ca
import numpy as np
import pytest

from tpk_opt.core.backend import call_arrays
from tpk_opt.designpath import shooting
from tpk_opt.designpath.graph import ROW, RowParameters
from tpk_opt.uncertainty.launch_prediction import PREDICTION_TOL, Reference, figures_near

montecarlo_module = importlib.import_module("tpk_opt.uncertainty.montecarlo")
NAMES = ("exit_speed_mps", "exit_time_s", "peak_overload_g", "peak_time_s", "peak_pressure_bar")


def _box_draws(launcher, pressure_bar, motor_steps, samples, seed):
    """Openings and row parameters of Monte Carlo draws over the tolerance box."""
    params = montecarlo_module.draw(launcher, motor_steps, samples, seed)
    par = np.repeat(np.array(RowParameters.of(launcher, pressure_bar).vector())[:, None], samples, axis=1)
    for fieldname, si, factor in montecarlo_module.TOLERANCED:
        par[getattr(ROW, si)] = np.asarray(params[fieldname]) * factor
    areas = launcher.valve.area_mm2(launcher.motor.angle_deg(params["motor_steps"]))
    return np.asarray(areas) / launcher.valve_area_max_mm2, par


def _reference(launcher, pressure_bar, motor_steps):
    opening = launcher.valve.area_mm2(launcher.motor.angle_deg(motor_steps)) / launcher.valve_area_max_mm2
    return Reference.of(shooting.shooter_of(launcher.geometry), opening,
                        RowParameters.of(launcher, pressure_bar).vector())


@pytest.mark.parametrize("pressure_bar, motor_steps", [(10.0, 278), (2.0, 2748)])
def test_predicted_launches_match_the_newton_solution(launcher, pressure_bar, motor_steps):
    """Over the tolerance box the predicted launches agree with Newton's exact exit within 2e-6 (of
    m/s and g; measured 8e-7 at 10 bar): the difference of RK4 grids up to 1 % apart in step, twenty
    times under the design path's own 3e-5 from the adaptive simulation."""
    shooter = shooting.shooter_of(launcher.geometry)
    openings, par = _box_draws(launcher, pressure_bar, motor_steps, 400, seed=4)
    reference = _reference(launcher, pressure_bar, motor_steps)
    near = figures_near(shooter, reference, openings, par)
    newton = shooter.figures(openings, np.full(len(openings), reference.tau), par)
    assert np.array_equal(near["exits"], newton["exits"]) and near["exits"].all()
    for name, tol in zip(NAMES, (2e-6, 1e-9, 2e-6, 1e-9, 1e-6)):
        assert np.max(np.abs(near[name] - newton[name])) < tol, name
    # the prediction serves most draws directly: its miss of the stroke is first-order small
    miss = (shooter.trajectories(openings, reference.launch_times(openings, par), par)[0][4, -1]
            / par[ROW.stroke_m] - 1.0)
    assert np.mean(np.abs(miss) <= PREDICTION_TOL) > 0.9


def test_launches_far_from_the_reference_are_solved_by_newton(launcher):
    """An opening twice the reference's misses the stroke by far more than the prediction's tolerance:
    it is solved by Newton's method and gives the Newton figures to round-off."""
    shooter = shooting.shooter_of(launcher.geometry)
    reference = _reference(launcher, 10.0, 278)
    par = np.array(RowParameters.of(launcher, 10.0).vector())[:, None]
    far = [2.0 * reference.opening]
    taus = reference.launch_times(np.array(far), par)
    miss = shooter.trajectories(np.array(far), taus, par)[0][4, -1, 0] / par[ROW.stroke_m, 0] - 1.0
    assert abs(miss) > PREDICTION_TOL
    near, newton = figures_near(shooter, reference, far, par), shooter.figures(far, [reference.tau], par)
    for name in NAMES:
        assert near[name][0] == pytest.approx(newton[name][0], rel=1e-9, abs=1e-12), name


def test_a_reference_that_does_not_exit_leaves_every_launch_to_newton(launcher):
    shooter = shooting.shooter_of(launcher.geometry)
    par = np.array(RowParameters.of(launcher, 10.0).vector())
    reference = Reference.of(shooter, 1e-4, par)  # a valve barely open: the vehicle stays in the tube
    assert reference.gradient is None
    openings, pars = _box_draws(launcher, 10.0, 278, 8, seed=2)
    near = figures_near(shooter, reference, openings, pars)
    newton = shooter.figures(openings, np.full(8, reference.tau), pars)
    assert near["exits"].all() and np.allclose(near["exit_speed_mps"], newton["exit_speed_mps"], rtol=1e-12)


def test_launch_time_gradient_against_finite_differences(launcher):
    """The reference's dT/d(opening) and dT/d(charge) against central differences of the exact exit time."""
    shooter = shooting.shooter_of(launcher.geometry)
    reference = _reference(launcher, 6.0, 1524)

    def exit_time(opening, par):
        return shooter.figures([opening], [reference.tau], par[:, None])["exit_time_s"][0] / shooting.T_REF_S

    h = 1e-5 * reference.opening
    fd = (exit_time(reference.opening + h, reference.par) - exit_time(reference.opening - h, reference.par)) / (2 * h)
    assert reference.gradient[0] == pytest.approx(fd, rel=1e-5)
    dp = np.zeros(len(ROW))
    dp[ROW.cylinder_pressure_pa] = 1e-5 * reference.par[ROW.cylinder_pressure_pa]
    fd = (exit_time(reference.opening, reference.par + dp) - exit_time(reference.opening, reference.par - dp)) / (
        2 * dp[ROW.cylinder_pressure_pa])
    assert reference.gradient[1 + ROW.cylinder_pressure_pa] == pytest.approx(fd, rel=1e-5)


def test_call_arrays_matches_the_ordinary_call():
    x, y = ca.SX.sym("x", 2), ca.SX.sym("y")
    f = ca.Function("f", [x, y], [ca.vertcat(x[0] * y, x[1] + y, ca.sin(x[0])), ca.jacobian(x * y, x)])
    mapped = f.map(5)
    xs, ys = np.arange(10.0).reshape(2, 5) / 7.0, np.linspace(-1.0, 2.0, 5)
    dense, sparse = call_arrays(mapped, xs, ys)
    reference = mapped(xs, ys)
    assert dense.shape == (3, 5) and np.array_equal(dense, np.asarray(reference[0]))
    assert np.array_equal(sparse, np.asarray(reference[1]))  # a sparse output: the ordinary call
    g = ca.Function("g", [x, y], [ca.vertcat(x[0] * y, x[1] + y)]).map(5)
    assert np.array_equal(call_arrays(g, xs, ys)[0], np.asarray(g(xs, ys)))
