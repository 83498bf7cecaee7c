"""The setting problem of one geometry, its result type and its one classifier.

Problem (series 2 of the thesis, for every depth)
-------------------------------------------------
Decision ``w = (a, tau)``: valve opening ``a = A / A_max`` in ``[MIN_OPENING, 1]``
and the free launch time ``T = tau * T_REF_S``. Dynamics: the RK4 shooting of
:mod:`tpk_opt.designpath.shooting` (one SX graph, exact first and second derivatives).
Parameters: the row's :class:`~tpk_opt.designpath.graph.RowParameters` (outboard
pressure, target speed, overload limit and the physics ``mu, m, T0, P10, L``),
so one problem serves every depth, mission and tolerance corner of a
geometry::

    minimise    ((v(T) - v_target) / v_target)^2
    subject to  x(T) = L                                    (exit at the stroke)
                n <= n_max at every grid point and at every
                cubic-Hermite midpoint between them          (the whole launch)
                MIN_OPENING <= a <= 1

Methods that solve it are in :mod:`tpk_opt.optimiser.methods`; each returns a
:class:`ValveSetting` whose status comes from :func:`classify`.
"""
import functools
from dataclasses import asdict, dataclass, field

import casadi as ca
import numpy as np

from tpk_opt.core.nlp import Blocks, ipopt, ipopt_options, solve
from tpk_opt.core.status import SPEED_TOLERANCE_MPS, Status
from tpk_opt.designpath.discretisation import overload_points
from tpk_opt.designpath.graph import ROW, shooting_graph
from tpk_opt.designpath.shooting import shooter_of
from tpk_opt.model.dynamics import STATE

#: Smallest opening any method may choose, as a fraction of A_max [-].
MIN_OPENING = 1e-4
#: IPOPT on two variables: a tolerance far below the speed tolerance costs a few iterations.
IPOPT_OPTIONS = ipopt_options(tol=1e-12, acceptable_tol=1e-9, max_iter=200, mu_strategy="adaptive")
#: The warm-started solver (primal and dual start from a neighbouring row).
WARM_OPTIONS = ipopt_options(tol=1e-12, acceptable_tol=1e-9, max_iter=200, mu_strategy="monotone",
                             warm_start_init_point="yes", warm_start_bound_push=1e-9, warm_start_mult_bound_push=1e-9,
                             mu_init=1e-7)


@dataclass
class ValveSetting:
    """The best valve area at one outboard pressure (the result of every method).

    Attributes
    ----------
    pressure_bar : float
        Outboard pressure [bar].
    status : Status
        Which case holds (:class:`~tpk_opt.core.status.Status`).
    message : str
        One line explaining the status.
    method : str
        ``"ipopt"``, ``"newton"``, ``"scan"`` (the method that settled the row),
        ``"none"`` for ``no-exit`` and ``"failed"`` for ``solver-failed``.
    ipopt_status : str
        IPOPT's return status when IPOPT ran (or the failure that sent the row
        to the scan), else ``"not-run"``.
    iterations : int
        IPOPT's iterations (0 when it did not run).
    optimal_area_mm2 : float
        The continuous optimum [mm^2].
    nlp_exit_speed_mps, nlp_peak_overload_g, nlp_exit_time_s : float or None
        The design path's figures at the optimum (grid peak for IPOPT).
    target_speed_mps, max_overload_g : float
        The row's target [m/s] and limit [g].
    launch : LaunchResult or None
        Adaptive re-simulation at the optimal area (when asked for).
    warm_start : dict or None
        ``{"w": (a, tau), "duals": ...}``: a start for a neighbouring row.
    """

    pressure_bar: float
    status: Status
    message: str
    method: str
    ipopt_status: str
    iterations: int
    optimal_area_mm2: float
    nlp_exit_speed_mps: float | None
    nlp_peak_overload_g: float | None
    nlp_exit_time_s: float | None
    target_speed_mps: float
    max_overload_g: float
    launch: object = field(repr=False, default=None)
    warm_start: dict | None = field(repr=False, default=None)
    #: The row's parameters (SI, :class:`~tpk_opt.designpath.graph.RowParameters`) with every override
    #: the setting was solved under: what every later evaluation of the setting starts from.
    row: object = field(repr=False, default=None)

    @property
    def success(self):
        """True when a method settled the row (any status but ``no-exit`` and ``solver-failed``)."""
        return self.status not in (Status.NO_EXIT, Status.SOLVER_FAILED)

    def to_dict(self):
        """The scalar fields as a JSON-ready dict."""
        out = {k: v for k, v in asdict(self).items() if k not in ("launch", "warm_start", "row")}
        out["success"] = self.success
        return out


def status_message(status, v_end, n_peak, v_t, n_max):
    """The one-line explanation of a status (one format for every method; ``v_end`` None: no exit)."""
    if status == Status.NO_SAFE_SETTING:
        return (f"no opening gets the vehicle out under the {n_max} g limit: do not fire (the most closed step that "
                f"opens gives {'no exit' if v_end is None else f'{v_end:.3f} m/s'}, {n_peak:.3f} g)")
    miss = v_end - v_t
    return {
        Status.QUANTISATION_LIMITED: f"no whole motor step meets the target within {SPEED_TOLERANCE_MPS} m/s: the "
                                     f"closest safe step gives {v_end:.3f} m/s ({miss:+.4f} m/s), {n_peak:.3f} g",
        Status.OK: f"target {v_t} m/s met ({miss:+.4f} m/s), overload {n_peak:.3f} g <= {n_max} g",
        Status.OVERLOAD_LIMITED: f"the overload limit {n_max} g binds: {miss:+.3f} m/s from the target at the "
                                 "largest safe area",
        Status.VALVE_LIMITED: f"fully open the valve gives {v_end:.3f} m/s ({miss:+.3f} m/s from the target)",
        Status.CLOSURE_LIMITED: f"even the smallest opening gives {v_end:.3f} m/s ({miss:+.3f} m/s), "
                                f"{n_peak:.3f} g",
        Status.SPEED_LIMITED: f"no safe opening reaches the target: the fastest found gives {v_end:.3f} m/s "
                              f"({miss:+.3f} m/s), {n_peak:.3f} g",
    }[status]


def classify(opening, v_end, n_peak, v_t, n_max, unexplained=None):
    """``(status, message)`` of a solution of the setting problem (the one classifier).

    Parameters
    ----------
    opening : float
        ``A / A_max`` of the solution [-].
    v_end, n_peak : float
        Its exit speed [m/s] and peak overload [g] on the design path.
    v_t, n_max : float
        Target [m/s] and limit [g].
    unexplained : Status, optional
        Status of a miss no bound explains (``None``: return ``(None, None)``,
        a local maximum of the exit speed the caller must resolve).
    """
    if abs(v_end - v_t) <= SPEED_TOLERANCE_MPS:
        status = Status.OK
    elif n_peak >= n_max * (1 - 1e-6):
        status = Status.OVERLOAD_LIMITED
    elif opening >= 1 - 1e-7:
        status = Status.VALVE_LIMITED
    elif opening <= MIN_OPENING * (1 + 1e-6):
        status = Status.CLOSURE_LIMITED
    elif unexplained is not None:
        status = unexplained
    else:
        return None, None
    return status, status_message(status, v_end, n_peak, v_t, n_max)


class SettingProblem:
    """The setting NLP of one geometry (use :func:`setting_problem`).

    The NLP's graph and IPOPT are built on first use: a table that Newton settles (the design
    path's shooter only) never builds them, which a fresh process with a built cache would
    otherwise pay for first (about 45 ms)."""

    def __init__(self, geometry):
        self.geometry = geometry

    @functools.cached_property
    def _nlp(self):
        """``(source, constraints)``: IPOPT's symbols and the constraint blocks."""
        w, par, states, n, ndot, release = shooting_graph(self.geometry)
        n_all = overload_points(n, ndot, w[1], release)
        v_t = par[ROW.target_speed_mps]
        objective = ((states[STATE.v_mps, -1] - v_t) / v_t) ** 2
        exit_g = states[STATE.x_m, -1] / par[ROW.stroke_m] - 1.0
        overload_g = n_all / par[ROW.max_overload_g] - 1.0
        source = dict(x=w, p=par, f=objective, g=ca.vertcat(exit_g, overload_g))
        return source, Blocks().add("exit", 1, 0.0, 0.0).add("overload", overload_g.numel(), -np.inf, 0.0)

    @property
    def constraints(self):
        """The constraints: the vehicle at the tube's end at the launch time, every overload point under the limit."""
        return self._nlp[1]

    @property
    def shooter(self):
        """The geometry's current :class:`~tpk_opt.designpath.shooting.Shooter` (compiled once the cache holds it)."""
        return shooter_of(self.geometry)

    @functools.cached_property
    def cold(self):
        """IPOPT from a cold start."""
        return ipopt("valve_setting", **self._nlp[0], options=IPOPT_OPTIONS)

    @functools.cached_property
    def warm(self):
        """IPOPT warm-started in primal and dual variables."""
        return ipopt("valve_setting_warm", **self._nlp[0], options=WARM_OPTIONS)

    def solve_nlp(self, par, w0, time_bounds, duals=None):
        """One IPOPT solve: ``(w, ipopt status, iterations, duals)`` (the duals returned, not stored)."""
        variables = Blocks().add("opening", 1, MIN_OPENING, 1.0).add("tau", 1, *time_bounds)
        out = solve(self.cold if duals is None else self.warm, "the setting problem", variables, self.constraints,
                    w0, p=par, duals=duals)
        return out.x, out.status, out.iterations, (out.lam_x, out.lam_g)

    def trajectory(self, w, par):
        """States (6, N+1) and overload at the grid and Hermite points of one solution."""
        states, n_all = self.shooter.trajectories(np.array([w[0]]), np.array([w[1]]),
                                                  np.asarray(par, float)[:, None])[:2]
        return states[:, :, 0], n_all[:, 0]


@functools.lru_cache(maxsize=8)
def problem_of(geometry):
    """The (memoised) :class:`SettingProblem` of a geometry."""
    return SettingProblem(geometry)


def setting_problem(launcher):
    """The :class:`SettingProblem` of a launcher's geometry."""
    return problem_of(launcher.geometry)
