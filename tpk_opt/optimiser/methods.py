"""Methods that solve the setting problem, registered by name, all returning :class:`ValveSetting`.

========  ========================================================================
name      what it does
========  ========================================================================
newton    All rows together. A row whose open valve falls short of the target
          under the limit, with the speed rising in the area, is ``valve-limited``
          at ``a = 1`` (a KKT point with the bound active). The others: damped
          vectorised Newton on ``x(T) = L, v(T) = v_target`` (exact 2x2
          Jacobian); a converged point that keeps every inequality is the
          NLP's global optimum (objective 0). Every few rows an anchor starts
          from the open valve; the rows between start from the anchors'
          solutions interpolated in pressure, then from the open valve.
ipopt     Row by row: IPOPT warm-started in primal and dual variables from a
          neighbouring solution, then from the open valve, the launch time kept
          within a window of its guess. The exit speed is not monotone in the
          area at great depth, so a solution no bound explains (a local
          maximum of the speed below the target) is no answer.
scan      Row by row: :func:`tpk_opt.optimiser.scan.best_safe_opening`.
auto      ``newton`` for all rows, ``ipopt`` for those left (warm-started from
          the nearest solved row), ``scan`` for those still left.
========  ========================================================================

:func:`solve_settings` runs one of them; a row no method settles is
``no-exit`` when even the adaptive simulation of the open valve does not
leave the tube, else ``solver-failed`` (with ``fallback=False``: an error).
"""
import numpy as np

from tpk_opt.core.errors import InputError, SolverError
from tpk_opt.core.interrupt import raise_if_received
from tpk_opt.core.nlp import IPOPT_OK
from tpk_opt.core.status import Status
from tpk_opt.designpath.discretisation import T_REF_S
from tpk_opt.designpath.graph import ROW, ROW_PHYSICS, RowParameters, columns
from tpk_opt.model.dynamics import STATE
from tpk_opt.model.simulate import simulate
from tpk_opt.optimiser.scan import best_safe_opening
from tpk_opt.optimiser.setting import MIN_OPENING, ValveSetting, classify, setting_problem, status_message

#: The launch time may move within this factor of its guess per IPOPT solve.
TIME_WINDOW = 2.0
#: Rows solved from the open valve first by ``newton``; the others start from their solutions.
ANCHORS = 8


def _setting(launcher, pressure, row, opening, status, message, fig_speed, fig_peak, fig_time, method,
             ipopt_status="not-run", iterations=0, warm_start=None):
    return ValveSetting(pressure_bar=float(pressure), status=status, message=message, method=method,
                        ipopt_status=ipopt_status, iterations=iterations,
                        optimal_area_mm2=float(launcher.area_at_opening_mm2(opening)),
                        nlp_exit_speed_mps=None if fig_speed is None else float(fig_speed),
                        nlp_peak_overload_g=None if fig_peak is None else float(fig_peak),
                        nlp_exit_time_s=None if fig_time is None else float(fig_time),
                        target_speed_mps=row.target_speed_mps, max_overload_g=row.max_overload_g,
                        warm_start=warm_start)


# ----------------------------------------------------------------------------- newton
def newton(launcher, pressures, rows, settings, progress=None, warm_start=None, failures=None):
    """Solve the rows that the zero-residual Newton settles (in place in ``settings``)."""
    problem = setting_problem(launcher)
    par = columns(rows)
    count = len(rows)
    stride = max(1, count // ANCHORS)
    anchors = sorted(set(range(0, count, stride)) | {count - 1})
    _from_open_valve(launcher, problem, pressures, rows, par, anchors, settings)
    solved = [i for i in anchors if settings[i] is not None]
    rest = [i for i in range(count) if settings[i] is None and i not in anchors]
    if rest and solved:
        xp = pressures[solved]
        guess = [np.interp(pressures[rest], xp, [settings[i].warm_start["w"][k] for i in solved]) for k in (0, 1)]
        _from_guess(launcher, problem, pressures, rows, par, rest, np.minimum(guess[0], 1.0), guess[1], settings)
    _from_open_valve(launcher, problem, pressures, rows, par, [i for i in rest if settings[i] is None], settings)
    if progress:
        done = sum(s is not None for s in settings)
        progress(f"table: {done} of {count} rows solved together by Newton at the NLP's optimum")


def _newton_setting(launcher, pressure, row, opening, tau, n_peak, speed):
    status, message = classify(opening, speed, n_peak, row.target_speed_mps, row.max_overload_g)
    return _setting(launcher, pressure, row, opening, status, message, speed, n_peak, tau * T_REF_S, "newton",
                    warm_start={"w": (float(opening), float(tau)), "duals": None})


def _from_open_valve(launcher, problem, pressures, rows, par, which, settings):
    """Valve-limited check at ``a = 1``, then Newton from there."""
    if not which:
        return
    shooter, p, ones = problem.shooter, par[:, which], np.ones(len(which))
    _, tau1, exits = shooter.solve(ones, ones, p, target_speed=False)
    end, jac = shooter.end_and_jacobian(np.vstack([ones, tau1]), p)
    states1, n1 = shooter.trajectories(ones, tau1, p)[:2]
    safe1 = exits & (n1.max(axis=0) <= p[ROW.max_overload_g]) & (states1[STATE.v_mps, 1:, :].min(axis=0) >= 0)
    # dv/da along x(T) = L: dv/da - (dv/dT)(dx/da)/(dx/dT)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):  # rows that did not exit: NaN, skipped
        dv_da = jac[1, 0] - jac[1, 1] * jac[0, 0] / jac[0, 1]
    for j in np.nonzero(safe1 & (end[1] < p[ROW.target_speed_mps]) & (dv_da > 0))[0]:
        i = which[j]
        settings[i] = _newton_setting(launcher, pressures[i], rows[i], 1.0, tau1[j], n1[:, j].max(), end[1, j])
    todo = [j for j in range(len(which)) if settings[which[j]] is None and exits[j]]
    _from_guess(launcher, problem, pressures, rows, par, [which[j] for j in todo], ones[todo], tau1[todo], settings)


def _from_guess(launcher, problem, pressures, rows, par, which, openings, taus, settings):
    """Newton on ``x(T) = L, v(T) = v_target`` from a start; keep the feasible points."""
    if not which:
        return
    p = par[:, which]
    a, tau, conv = problem.shooter.solve(openings, taus, p)
    states, n_all = problem.shooter.trajectories(np.clip(a, MIN_OPENING, 1.5), tau, p)[:2]
    feasible = (conv & (a > 0) & (a <= 1.0) & (n_all.max(axis=0) <= p[ROW.max_overload_g])
                & (states[STATE.v_mps, 1:, :].min(axis=0) >= 0))
    for j in np.nonzero(feasible)[0]:
        i = which[j]
        settings[i] = _newton_setting(launcher, pressures[i], rows[i], a[j], tau[j], n_all[:, j].max(),
                                      states[STATE.v_mps, -1, j])


# ----------------------------------------------------------------------------- ipopt
def _time_guess(problem, par, opening, previous=None):
    """Launch time (in T_REF_S) at an opening: Newton on the design path's exit."""
    shot = problem.shooter.shots([opening], [previous or 1.0], np.asarray(par, float)[:, None])[0]
    return None if shot is None else shot.exit_time_s / T_REF_S


class IpoptFailure(SolverError):
    """IPOPT did not settle a row: its return status and iterations, for the method that settles the
    row after it (its :class:`~tpk_opt.optimiser.setting.ValveSetting` reports what IPOPT did)."""

    def __init__(self, message, ipopt_status, iterations):
        super().__init__(message)
        self.ipopt_status, self.iterations = ipopt_status, int(iterations)


def _solve_windowed(problem, par, w, pressure_bar, duals=None):
    """IPOPT with the launch time kept within TIME_WINDOW of its guess (re-centred if it binds)."""
    for _ in range(4):
        bounds = (w[1] / TIME_WINDOW, w[1] * TIME_WINDOW)
        w, ipopt_status, iters, duals = problem.solve_nlp(par, list(w), bounds, duals)
        if ipopt_status not in IPOPT_OK:
            raise IpoptFailure(f"IPOPT: {ipopt_status} at P_out = {pressure_bar} bar after {iters} iterations",
                               ipopt_status, iters)
        if not (w[1] <= bounds[0] * (1 + 1e-6) or w[1] >= bounds[1] * (1 - 1e-6)):
            return w, ipopt_status, iters, duals
        duals = None
    raise IpoptFailure(f"IPOPT: the launch time keeps hitting its window at P_out = {pressure_bar} bar",
                       ipopt_status, iters)


def ipopt_row(launcher, pressure, row, warm_start=None):
    """``(setting or None, failure or None)`` of one row by IPOPT (the failure an :class:`IpoptFailure`,
    or its text where IPOPT ended where no constraint explains it)."""
    problem = setting_problem(launcher)
    par = row.vector()
    starts = ([warm_start] if warm_start is not None else []) + [{"w": (1.0, None)}]
    failure = None
    for start in starts:
        opening, tau = start["w"]
        tau = _time_guess(problem, par, opening, tau)
        if tau is None:
            continue
        try:
            w, ipopt_status, iters, duals = _solve_windowed(problem, par, [opening, tau], pressure, start.get("duals"))
        except IpoptFailure as exc:
            failure = exc
            continue
        w[0] = min(w[0], 1.0)  # IPOPT relaxes bounds by 1e-8
        states, overload = problem.trajectory(w, par)
        v_end, n_peak = float(states[STATE.v_mps, -1]), float(np.max(overload))
        status, message = classify(w[0], v_end, n_peak, row.target_speed_mps, row.max_overload_g)
        if status is not None:
            return _setting(launcher, pressure, row, w[0], status, message, v_end, n_peak, w[1] * T_REF_S, "ipopt",
                            ipopt_status, iters, {"w": (float(w[0]), float(w[1])), "duals": duals}), None
    return None, failure or "IPOPT ended at a local maximum of the exit speed that no constraint explains"


def ipopt(launcher, pressures, rows, settings, progress=None, warm_start=None, failures=None):
    """Solve the unsettled rows by IPOPT, each warm-started from the nearest settled row."""
    for i in range(len(rows)):
        if settings[i] is not None:
            continue
        near = min((j for j in range(len(rows)) if settings[j] is not None and settings[j].warm_start),
                   key=lambda j: abs(j - i), default=None)
        warm = settings[near].warm_start if near is not None else warm_start
        settings[i], failure = ipopt_row(launcher, pressures[i], rows[i], warm)
        if failures is not None and failure:
            failures[i] = failure
        if progress:
            progress(f"table: IPOPT row {pressures[i]:.4g} bar: {settings[i].status if settings[i] else failure}")


# ----------------------------------------------------------------------------- scan
def scan(launcher, pressures, rows, settings, progress=None, warm_start=None, failures=None):
    """Settle the unsettled rows by :func:`tpk_opt.optimiser.scan.best_safe_opening`."""
    problem = setting_problem(launcher)
    for i in range(len(rows)):
        if settings[i] is not None:
            continue
        why = (failures or {}).get(i, "")
        try:
            status, opening, shot = best_safe_opening(problem.shooter, rows[i].vector(), MIN_OPENING)
        except RuntimeError as exc:
            raise_if_received()  # an interrupted scan is the signal, not a failed row
            if failures is not None:
                failures[i] = f"{why}; the scan failed too ({exc})" if why else f"the scan failed ({exc})"
            continue
        if status is None:
            continue
        v_t, n_max = rows[i].target_speed_mps, rows[i].max_overload_g
        message = status_message(status, shot.exit_speed_mps, shot.peak_overload_g, v_t, n_max)  # the scan's status
        message = f"{message}; found by a scan of the openings" + (f" ({why})" if why else "")
        ran = isinstance(why, IpoptFailure)  # what IPOPT did before the scan, as IPOPT reported it
        settings[i] = _setting(launcher, pressures[i], rows[i], opening, status, message, shot.exit_speed_mps,
                               shot.peak_overload_g, shot.exit_time_s, "scan", why.ipopt_status if ran else "not-run",
                               why.iterations if ran else 0)


def auto(launcher, pressures, rows, settings, progress=None, warm_start=None, failures=None):
    """``newton``, then ``ipopt`` for the rows left, then ``scan`` for those still left."""
    newton(launcher, pressures, rows, settings, progress)
    ipopt(launcher, pressures, rows, settings, progress, warm_start, failures)
    scan(launcher, pressures, rows, settings, progress, failures=failures)


#: The methods by name; each ``(launcher, pressures, rows, settings, progress, warm_start, failures)``
#: fills the rows it settles into ``settings`` and notes why it could not settle others in ``failures``.
METHODS = {"auto": auto, "newton": newton, "ipopt": ipopt, "scan": scan}


def solve_settings(launcher, pressures_bar, method="auto", fallback=True, progress=None, warm_start=None,
                   resimulate=False, **overrides):
    """Settings for many outboard pressures by a method of :data:`METHODS`.

    Parameters
    ----------
    launcher : Launcher
    pressures_bar : sequence of float
        Outboard pressures [bar].
    method : str
        A key of :data:`METHODS`.
    fallback : bool
        Rows the method leaves unsettled go to ``scan``; a row still unsettled
        is ``no-exit`` or ``solver-failed``. With ``False`` such a row raises.
    progress : callable, optional
    warm_start : dict, optional
        A start for IPOPT (``ValveSetting.warm_start`` of a neighbouring depth).
    resimulate : bool
        Attach the adaptive launch at each optimum (``ValveSetting.launch``).
    **overrides
        Of :meth:`RowParameters.of`: ``target_speed_mps``, ``max_overload_g``,
        ``stroke_m`` and the physics parameters (SI names).

    Returns
    -------
    list of ValveSetting

    Raises
    ------
    InputError
        Unknown method or parameter.
    SolverError
        With ``fallback=False``, a row the method does not settle.
    """
    if method not in METHODS:
        raise InputError(f"method = {method!r}: one of {', '.join(METHODS)}")
    pressures = np.array([float(p) for p in pressures_bar])
    rows = [RowParameters.of(launcher, float(p), **overrides) for p in pressures]
    settings, failures = [None] * len(rows), {}
    METHODS[method](launcher, pressures, rows, settings, progress, warm_start, failures)
    if fallback and method not in ("auto", "scan"):
        scan(launcher, pressures, rows, settings, progress, failures=failures)
    for i, s in enumerate(settings):
        if s is None:
            settings[i] = s = _unsettled(launcher, pressures[i], rows[i], failures.get(i), fallback, method)
        elif resimulate:
            s.launch = _row_launch(launcher, rows[i], s.pressure_bar, s.optimal_area_mm2)
        s.row = rows[i]
    return settings


def _row_launch(launcher, row, pressure_bar, area_mm2=None):
    """The adaptive launch of a row with every one of its overrides: the physics parameters and the
    stroke (a geometry key, so a launcher of that stroke)."""
    if row.stroke_m != launcher.stroke_m:
        launcher = launcher.replace(stroke_m=row.stroke_m)
    physics = {name: getattr(row, name) for name in ROW_PHYSICS}
    return simulate(launcher, float(pressure_bar), area_mm2, **physics)


def _unsettled(launcher, pressure, row, failure, fallback, method):
    try:
        full_open = _row_launch(launcher, row, pressure)
    except SolverError as exc:  # not even the open valve can be integrated: a failed row, not an abort
        full_open, failure = None, f"{failure or 'no method settled the row'}; the open valve: {exc}"
    if full_open is not None and not full_open.success:
        s = _setting(launcher, pressure, row, 1.0, Status.NO_EXIT, f"even fully open {full_open.message}: no "
                     "setting exists", None, None, None, "none")
        s.launch = full_open
        return s
    why = failure or f"the {method} method did not settle the row"
    if not fallback:
        raise SolverError(f"{why} (P_out = {pressure:g} bar)")
    return _setting(launcher, pressure, row, 1.0, Status.SOLVER_FAILED, why, None, None, None, "failed",
                    "failed")


