"""Series 2: the valve area at one depth, by an NLP in CasADi solved by IPOPT.

Problem
-------
Decision ``w = (a, tau)``: valve opening ``a = A / A_max`` in ``(0, 1]`` and the
free launch time ``T = tau * T_REF_S``. Dynamics: the RK4 shooting of
:mod:`tpk_opt.discretisation` (one SX graph, exact first and second
derivatives). Parameters: outboard pressure, target speed, overload limit and
the physics ``mu, m, T0, P10, L``, so one solver serves every depth, mission
and tolerance corner of a launcher geometry::

    minimise    ((v(T) - v_target) / v_target)^2
    subject to  x(T) = L                                    (exit at the stroke)
                n <= n_max at every grid point and at every
                cubic-Hermite midpoint between them          (the whole launch)
                a_min <= a <= 1

The grid's peak is within 0.05 g of the true peak (tests); every figure a user
sees is re-simulated (adaptively in :func:`optimize`, by the discretisation's
exact exit and Hermite peak in the table's fast path).

Method: IPOPT, silent, solver built once per launcher geometry (on first use)
and warm-started, primal and dual, from the neighbouring depth.
"""
import functools
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from .batch import batch_shooter
from .discretisation import (N_INTERVALS, T_REF_S, TAU, hermite_midpoints, nlp_parameters, shooting_graph,
                             structural_launcher)
from .errors import SolverError
from .scan import best_safe_opening
from .status import SPEED_TOLERANCE_MPS, Status
from .simulate import simulate, validate_operating_point

#: Smallest opening the NLP may choose, as a fraction of A_max [-].
MIN_OPENING = 1e-4
#: The launch time may move within this factor of its guess per solve.
TIME_WINDOW = 2.0
_IPOPT_OK = ("Solve_Succeeded", "Solved_To_Acceptable_Level")
#: Methods whose settings are solutions (not failures).
_SOLVED_BY = ("newton", "scan")
#: Extra options of the warm-started solver (primal and dual start from a neighbouring row).
WARM_OPTIONS = {"ipopt.warm_start_init_point": "yes", "ipopt.warm_start_bound_push": 1e-9,
                "ipopt.warm_start_mult_bound_push": 1e-9, "ipopt.mu_init": 1e-7, "ipopt.mu_strategy": "monotone"}
IPOPT_OPTIONS = {"ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes", "ipopt.tol": 1e-12,
                 "ipopt.acceptable_tol": 1e-9, "ipopt.max_iter": 200, "ipopt.mu_strategy": "adaptive"}


@dataclass
class ValveSetting:
    """The optimal valve area at one outboard pressure.

    Attributes
    ----------
    status : str
        ``ok`` (target met within 0.01 m/s, overload under the limit),
        ``overload-limited`` (the target needs more than the overload limit
        allows: the largest area at the limit), ``valve-limited`` (even fully
        open the target is not reached), ``closure-limited`` (even the smallest
        opening is too fast), ``no-exit`` (even fully open the vehicle does not
        leave the tube; the NLP has no solution).
    ipopt_status : str
        IPOPT's own return status.
    optimal_area_mm2 : float
        The NLP's continuous optimum [mm^2].
    nlp_exit_speed_mps, nlp_peak_overload_g, nlp_exit_time_s : float
        The discretised model's figures at the optimum (grid peak).
    launch : LaunchResult or None
        Adaptive re-simulation at the optimal area (``None`` when not asked for).
    method : str
        ``"ipopt"``, or ``"newton"`` for a table row solved at its zero-residual
        point (:mod:`tpk_opt.batch`; then ``ipopt_status`` is ``"not-run"``).
    """

    pressure_bar: float
    status: str
    message: str
    ipopt_status: str
    iterations: int
    optimal_area_mm2: float
    nlp_exit_speed_mps: float
    nlp_peak_overload_g: float
    nlp_exit_time_s: float
    target_speed_mps: float
    max_overload_g: float
    launch: object = field(repr=False, default=None)
    warm_start: dict = field(repr=False, default=None)
    method: str = "ipopt"

    @property
    def success(self):
        return self.method in _SOLVED_BY or (self.method == "ipopt" and self.ipopt_status in _IPOPT_OK)


class SettingSolver:
    """The series-2 NLP of one launcher geometry (use :func:`setting_solver`)."""

    def __init__(self, structural):
        self.structural = structural
        w, par, states, n, ndot = shooting_graph(structural)
        times = ca.DM(TAU) * w[1] * T_REF_S
        n_all = ca.vertcat(n[1:].T, hermite_midpoints(n.T, ndot.T, times))
        objective = ((states[5, -1] - par[1]) / par[1]) ** 2
        g = ca.vertcat(states[4, -1] / par[7] - 1.0, n_all / par[2] - 1.0)
        self.n_constraints = g.numel()
        self._source = {"x": w, "p": par, "f": objective, "g": g}
        self.shooter = batch_shooter(structural)
        self.lbg = [0.0] + [-ca.inf] * (self.n_constraints - 1)
        self.ubg = [0.0] * self.n_constraints

    @functools.cached_property
    def solver(self):
        """IPOPT from a cold start (built on first use: a table may need none)."""
        return ca.nlpsol("valve_setting", "ipopt", self._source, IPOPT_OPTIONS)

    @functools.cached_property
    def warm_solver(self):
        """IPOPT warm-started in primal and dual variables."""
        return ca.nlpsol("valve_setting_warm", "ipopt", self._source, {**IPOPT_OPTIONS, **WARM_OPTIONS})

    def solve(self, par, w0, time_bounds, duals=None):
        args = dict(x0=w0, p=par, lbx=[MIN_OPENING, time_bounds[0]], ubx=[1.0, time_bounds[1]],
                    lbg=self.lbg, ubg=self.ubg)
        solver = self.solver
        if duals is not None:
            args.update(lam_x0=duals[0], lam_g0=duals[1])
            solver = self.warm_solver
        try:
            sol = solver(**args)
        except RuntimeError as exc:
            raise SolverError(f"IPOPT failed: {exc}") from None
        stats = solver.stats()
        self.last_duals = (np.asarray(sol["lam_x"]).ravel(), np.asarray(sol["lam_g"]).ravel())
        return np.asarray(sol["x"]).ravel(), stats["return_status"], int(stats.get("iter_count", -1))

    def trajectory(self, w, par):
        """States (6, N+1) and overload at the grid and Hermite points of one solution."""
        states, n_all, _, _ = self.shooter.trajectories(np.array([w[0]]), np.array([w[1]]),
                                                         np.asarray(par, float)[:, None])
        return states[:, :, 0], n_all[:, 0]


@functools.lru_cache(maxsize=8)
def setting_solver(launcher):
    """The (cached) :class:`SettingSolver` of a launcher's geometry."""
    return _solver_of(structural_launcher(launcher))


@functools.lru_cache(maxsize=8)
def _solver_of(structural):
    return SettingSolver(structural)


def _time_guess(solver, par, opening, previous=None):
    """Launch time (in T_REF_S) at an opening: Newton on the discretisation's exit."""
    fig = solver.shooter.figures([opening], [previous or 1.0], np.asarray(par, float)[:, None])[0]
    return None if fig is None else fig.exit_time_s / T_REF_S


def _solve_windowed(solver, par, w, pressure_bar, duals=None):
    """IPOPT with the launch time kept within TIME_WINDOW of its guess (re-centred if it binds)."""
    for _ in range(4):
        bounds = (w[1] / TIME_WINDOW, w[1] * TIME_WINDOW)
        w, ipopt_status, iters = solver.solve(par, list(w), bounds, duals)
        if ipopt_status not in _IPOPT_OK:
            raise SolverError(f"IPOPT: {ipopt_status} at P_out = {pressure_bar} bar after {iters} iterations")
        if not (w[1] <= bounds[0] * (1 + 1e-6) or w[1] >= bounds[1] * (1 - 1e-6)):
            return w, ipopt_status, iters
        duals = None
    raise SolverError(f"IPOPT: the launch time keeps hitting its window at P_out = {pressure_bar} bar")


def _classify(opening, v_end, n_peak, v_t, n_max):
    """``(status, message)`` of a converged NLP; ``(None, None)`` if no constraint explains a miss."""
    miss = v_end - v_t
    if abs(miss) <= SPEED_TOLERANCE_MPS:
        return Status.OK, f"target {v_t} m/s met ({miss:+.4f} m/s), overload {n_peak:.3f} g <= {n_max} g"
    if n_peak >= n_max * (1 - 1e-6):
        return Status.OVERLOAD_LIMITED, (f"the overload limit {n_max} g binds: {miss:+.3f} m/s from the target "
                                    f"at the largest safe area")
    if opening >= 1 - 1e-7:
        return Status.VALVE_LIMITED, f"fully open the valve gives {v_end:.3f} m/s ({miss:+.3f} m/s from the target)"
    if opening <= MIN_OPENING * (1 + 1e-6):
        return Status.CLOSURE_LIMITED, f"even the smallest opening gives {v_end:.3f} m/s ({miss:+.3f} m/s)"
    return None, None


def _no_exit(launcher, pressure_bar, v_t, n_max, full_open):
    return ValveSetting(
        pressure_bar=float(pressure_bar), status=Status.NO_EXIT, ipopt_status="not-run", iterations=0,
        message=f"even fully open {full_open.message}: no setting exists",
        optimal_area_mm2=launcher.valve_area_max_mm2, nlp_exit_speed_mps=None, nlp_peak_overload_g=None,
        nlp_exit_time_s=None, target_speed_mps=v_t, max_overload_g=n_max, launch=full_open)


def optimize(launcher, pressure_bar, target_speed_mps=None, max_overload_g=None, warm_start=None,
             resimulate=True, fallback=True, **physics):
    """The valve area that gives the target exit speed under the overload limit.

    Parameters
    ----------
    launcher : Launcher
    pressure_bar : float
        Outboard pressure [bar].
    target_speed_mps, max_overload_g : float, optional
        Default ``launcher.target_speed_mps`` and ``launcher.max_overload_g``.
    warm_start : dict, optional
        ``ValveSetting.warm_start`` of a neighbouring depth (primal and dual start).
    resimulate : bool
        Re-simulate the optimum adaptively (``ValveSetting.launch``).
    fallback : bool
        Where IPOPT fails or ends at a point no constraint explains, find the
        best safe opening by a scan (:mod:`tpk_opt.scan`, ``method == "scan"``,
        IPOPT's failure in ``ipopt_status`` and ``message``); a scan that fails
        too gives status ``solver-failed``. With ``False`` raise instead.
    **physics
        Overrides of ``discharge_coefficient``, ``vehicle_mass_kg``,
        ``air_temperature_k``, ``cylinder_pressure_pa``, ``stroke_m`` (SI).

    Returns
    -------
    ValveSetting

    Raises
    ------
    SolverError
        With ``fallback=False``: IPOPT did not converge (its status in the message).
    """
    validate_operating_point(launcher, pressure_bar, launcher.valve_area_max_mm2)
    solver = setting_solver(launcher)
    par = nlp_parameters(launcher, pressure_bar, target_speed_mps, max_overload_g, **physics)
    v_t, n_max = par[1], par[2]
    # Exit speed is not monotone in the area at great depth (with little flow the
    # vehicle slows down before the exit), so (v - v_t)^2 has spurious local
    # minima at local maxima of v below the target. A solution no constraint
    # explains is one of those: solve again from the fully open valve.
    starts = ([warm_start] if warm_start is not None else []) + [{"w": (1.0, None)}]
    status, failure = None, None
    for start in starts:
        opening, tau = start["w"]
        tau = _time_guess(solver, par, opening, tau)
        if tau is None:
            continue
        try:
            w, ipopt_status, iters = _solve_windowed(solver, par, [opening, tau], pressure_bar, start.get("duals"))
        except SolverError as exc:
            failure = str(exc)
            continue
        w[0] = min(w[0], 1.0)  # IPOPT relaxes bounds by 1e-8
        states, overload = solver.trajectory(w, par)
        v_end, n_peak = float(states[5, -1]), float(np.max(overload))
        status, message = _classify(w[0], v_end, n_peak, v_t, n_max)
        if status is not None:
            break
    if status is None:
        failure = failure or "IPOPT ended at a local maximum of the exit speed that no constraint explains"
        if not fallback:
            raise SolverError(f"{failure} (P_out = {pressure_bar} bar)")
        return _scanned(launcher, solver, par, pressure_bar, failure, resimulate)
    area = float(w[0] * launcher.valve_area_max_mm2)
    return ValveSetting(
        pressure_bar=float(pressure_bar), status=status, message=message, ipopt_status=ipopt_status,
        iterations=iters, optimal_area_mm2=area, nlp_exit_speed_mps=v_end, nlp_peak_overload_g=n_peak,
        nlp_exit_time_s=float(w[1] * T_REF_S), target_speed_mps=v_t, max_overload_g=n_max,
        launch=simulate(launcher, pressure_bar, area) if resimulate else None,
        warm_start={"w": (float(w[0]), float(w[1])), "duals": solver.last_duals})


def _scanned(launcher, solver, par, pressure_bar, failure, resimulate):
    """The setting by :func:`tpk_opt.scan.best_safe_opening` after IPOPT could not settle it."""
    v_t, n_max = par[1], par[2]
    try:
        status, opening, fig = best_safe_opening(solver.shooter, par, MIN_OPENING)
    except RuntimeError as exc:
        return _failed(launcher, pressure_bar, v_t, n_max, f"{failure}; the scan failed too ({exc})")
    if status is None:
        full_open = simulate(launcher, pressure_bar)
        if not full_open.success:
            return _no_exit(launcher, pressure_bar, v_t, n_max, full_open)
        return _failed(launcher, pressure_bar, v_t, n_max, f"{failure}; no scanned opening exits on the "
                       "discretisation, though the adaptive simulation of the open valve does")
    area = float(opening * launcher.valve_area_max_mm2)
    message = (f"{status.value}: {fig.exit_speed_mps:.3f} m/s ({fig.exit_speed_mps - v_t:+.3f} m/s from the "
               f"target), {fig.peak_overload_g:.3f} g, found by a scan of the openings ({failure})")
    return ValveSetting(
        pressure_bar=float(pressure_bar), status=status, message=message, ipopt_status=failure.split(":")[0],
        iterations=0, optimal_area_mm2=area, nlp_exit_speed_mps=fig.exit_speed_mps,
        nlp_peak_overload_g=fig.peak_overload_g, nlp_exit_time_s=fig.exit_time_s, target_speed_mps=v_t,
        max_overload_g=n_max, launch=simulate(launcher, pressure_bar, area) if resimulate else None,
        warm_start=None, method="scan")


def _failed(launcher, pressure_bar, v_t, n_max, message):
    return ValveSetting(
        pressure_bar=float(pressure_bar), status=Status.SOLVER_FAILED, ipopt_status="failed", iterations=0,
        message=message, optimal_area_mm2=launcher.valve_area_max_mm2, nlp_exit_speed_mps=None,
        nlp_peak_overload_g=None, nlp_exit_time_s=None, target_speed_mps=v_t, max_overload_g=n_max,
        launch=None, method="failed")


__all__ = ["optimize", "ValveSetting", "SettingSolver", "setting_solver", "N_INTERVALS", "SPEED_TOLERANCE_MPS"]
