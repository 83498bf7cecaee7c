"""Solving and quantising many table rows (the table's fast path).

:func:`solve_rows` finds the NLP's optimum for all rows together (Newton where
the optimum is a zero-residual point or the open valve, IPOPT elsewhere, see
:mod:`tpk_opt.batch`); :func:`quantise` rounds to whole motor steps on the
safe side and evaluates the rounded settings, all rows in one batch.
"""
import math

import numpy as np

from .batch import batch_shooter
from .discretisation import T_REF_S, nlp_parameters, structural_launcher
from .optimize import ValveSetting, optimize
from .status import SPEED_TOLERANCE_MPS, Status, safe_limit_g
from .valve import motor_of, valve_of


def setting_row(setting, steps, area, angle, fig, status):
    """A table row (COLUMNS without ``depth_m``) of a setting at ``steps`` with figures ``fig``.

    Without figures (no exit on the discretisation) the peaks are those of the
    setting's adaptive launch if it has one, else ``None``.
    """
    none = fig is None
    launch = setting.launch
    return {"pressure_bar": setting.pressure_bar, "area_mm2": area, "angle_deg": angle, "motor_steps": int(steps),
            "exit_speed_mps": None if none else fig.exit_speed_mps,
            "peak_overload_g": (launch.peak_overload_g if launch else None) if none else fig.peak_overload_g,
            "peak_pressure_bar": (launch.peak_pressure_bar if launch else None) if none else fig.peak_pressure_bar,
            "exit_time_s": None if none else fig.exit_time_s, "status": status,
            "optimal_area_mm2": setting.optimal_area_mm2}


def quantise(launcher, settings):
    """Round continuous settings to whole motor steps on the safe side.

    For each setting the two neighbouring step counts are evaluated (all rows in
    one batch, :class:`tpk_opt.batch.BatchShooter`: exact exit, Hermite peak);
    the one that keeps the overload under the limit with the exit speed closest
    to the target wins; if neither does, the first more closed step count that
    does (all of them evaluated in one batch), else the most closed step that
    still opens (``closure-limited``). A ``closure-limited`` setting is at that
    most closed step; a ``no-exit`` one fully open; a ``solver-failed`` one at
    the most closed step with no figures. Returns one row dict (COLUMNS
    without ``depth_m``) per setting.
    """
    single = not isinstance(settings, (list, tuple))
    settings = [settings] if single else list(settings)
    valve, motor = valve_of(launcher), motor_of(launcher)
    top = motor.max_steps(valve.closing_angle_deg) - 1  # the last step that still opens
    cand, owner = [], []
    s_stars = np.atleast_1d(motor.steps(valve.angle_deg(np.array([s.optimal_area_mm2 for s in settings]))))
    for i, (s, s_star) in enumerate(zip(settings, s_stars)):
        if s.status in (Status.NO_EXIT, Status.SOLVER_FAILED):
            continue
        options = {top} if s.status == Status.CLOSURE_LIMITED else {
            min(max(int(math.floor(s_star)), 0), top), min(max(int(math.ceil(s_star)), 0), top)}
        for steps in sorted(options):
            cand.append(steps)
            owner.append(i)
    figs = evaluate(launcher, [settings[i] for i in owner], cand)
    best = {}
    for i, steps, fig in zip(owner, cand, figs):
        s = settings[i]
        if fig is not None and fig.peak_overload_g <= safe_limit_g(s.max_overload_g):
            miss = abs(fig.exit_speed_mps - s.target_speed_mps)
            if i not in best or miss < best[i][0]:
                best[i] = (miss, steps, fig)
    rows = []
    for i, s in enumerate(settings):
        if s.status == Status.NO_EXIT:
            rows.append(setting_row(s, 0, launcher.valve_area_max_mm2, 0.0, None, Status.NO_EXIT))
            continue
        if s.status == Status.SOLVER_FAILED:
            angle = float(motor.angle_deg(top))
            rows.append(setting_row(s, top, float(valve.area_mm2(angle)), angle, None, Status.SOLVER_FAILED))
            continue
        status = s.status
        if i not in best:
            best[i] = _close_until_safe(launcher, s, max(c for o, c in zip(owner, cand) if o == i), top)
            if best[i][1] == top and best[i][2] is not None and best[i][2].peak_overload_g > safe_limit_g(s.max_overload_g):
                status = Status.CLOSURE_LIMITED
        miss, steps, fig = best[i]
        if status == Status.OK and miss > SPEED_TOLERANCE_MPS:
            status = Status.QUANTISATION_LIMITED
        angle = float(motor.angle_deg(steps))
        rows.append(setting_row(s, steps, float(valve.area_mm2(angle)), angle, fig, status))
    return rows[0] if single else rows


def evaluate(launcher, settings, steps, physics=None):
    """FastFigures of settings at whole step counts, all in one batch.

    Parameters
    ----------
    settings : list of ValveSetting
        One per evaluation (its pressure, target, limit and launch time guess).
    steps : list of int
        Motor steps of each evaluation.
    physics : list of dict, optional
        Per evaluation, overrides of the physics parameters (SI names of
        :data:`tpk_opt.discretisation.NLP_PARAMETERS`), e.g. a tolerance corner.
    """
    if not steps:
        return []
    valve, motor = valve_of(launcher), motor_of(launcher)
    shooter = batch_shooter(structural_launcher(launcher))
    openings = np.atleast_1d(valve.area_mm2(motor.angle_deg(np.array(steps)))) / launcher.valve_area_max_mm2
    physics = physics or [{}] * len(steps)
    par = np.column_stack([nlp_parameters(launcher, s.pressure_bar, s.target_speed_mps, s.max_overload_g, **ph)
                           for s, ph in zip(settings, physics)])
    taus = np.array([s.nlp_exit_time_s / T_REF_S for s in settings])
    return shooter.figures(openings, taus, par)


def _close_until_safe(launcher, setting, steps, top):
    """``(miss, steps, figures)`` of the first safe step count above ``steps``, else of ``top``.

    The counts are evaluated in batches of doubling size (8, 16, 32, ...) until one is safe.
    """
    start, size, fig, k = steps + 1, 8, None, top
    while start <= top:
        more = list(range(start, min(start + size, top + 1)))
        for k, fig in zip(more, evaluate(launcher, [setting] * len(more), more)):
            if fig is not None and fig.peak_overload_g <= safe_limit_g(setting.max_overload_g):
                return abs(fig.exit_speed_mps - setting.target_speed_mps), k, fig
        start, size = start + size, 2 * size
    if fig is None and k == top:
        fig = evaluate(launcher, [setting], [top])[0]
    return (math.inf if fig is None else abs(fig.exit_speed_mps - setting.target_speed_mps)), top, fig


def solve_rows(launcher, pressures_bar, progress=None):
    """ValveSettings for many outboard pressures: Newton for all rows together, IPOPT where needed.

    Every few rows an anchor row is solved from the fully open valve (``a = 1``,
    the robust start, see :func:`tpk_opt.optimize.optimize`); the rows between
    anchors start from the anchors' solutions, interpolated in pressure, and
    fall back to the open-valve start. A row whose open valve falls short of the
    target with the overload under the limit is ``valve-limited`` at ``a = 1``
    (a KKT point of the NLP with the bound active, the exit speed increasing in
    the area). The others go to a damped vectorised Newton solve of
    ``x(T) = L, v(T) = v_target``; a converged point that keeps every
    inequality of the NLP is its optimum (objective 0). Every other row is
    solved by IPOPT, warm-started from the nearest solved row.
    """
    pressures = np.array([float(p) for p in pressures_bar])
    count = len(pressures)
    settings = [None] * count
    batch = _RowBatch(launcher, pressures)
    stride = max(1, count // ANCHORS)
    anchors = sorted(set(range(0, count, stride)) | {count - 1})
    batch.from_open_valve(anchors, settings)
    solved = [i for i in anchors if settings[i] is not None and settings[i].warm_start]
    rest = [i for i in range(count) if settings[i] is None and i not in anchors]
    if rest and len(solved) >= 1:
        xp = pressures[solved]
        guess = [np.interp(pressures[rest], xp, [settings[i].warm_start["w"][k] for i in solved]) for k in (0, 1)]
        batch.from_guess(rest, np.minimum(guess[0], 1.0), guess[1], settings)
    batch.from_open_valve([i for i in rest if settings[i] is None], settings)
    if progress:
        done = sum(s is not None for s in settings)
        progress(f"table: {done} of {count} rows solved together by Newton at the NLP's optimum, "
                 f"{count - done} left for IPOPT")
    for i in range(count):
        if settings[i] is None:
            near = min((j for j in range(count) if settings[j] is not None and settings[j].warm_start),
                       key=lambda j: abs(j - i), default=None)
            warm = settings[near].warm_start if near is not None else None
            settings[i] = optimize(launcher, float(pressures[i]), warm_start=warm, resimulate=False)
            if progress:
                progress(f"table: IPOPT row {pressures[i]:.4g} bar: {settings[i].status}")
    return settings


#: Rows solved from the open valve first; the others start from their solutions.
ANCHORS = 8


class _RowBatch:
    """The Newton steps of :func:`solve_rows` on subsets of the rows."""

    def __init__(self, launcher, pressures):
        self.launcher = launcher
        self.pressures = pressures
        self.shooter = batch_shooter(structural_launcher(launcher))
        self.par = np.column_stack([nlp_parameters(launcher, float(p)) for p in pressures])

    def from_open_valve(self, rows, settings):
        """Valve-limited check at ``a = 1``, then Newton from there."""
        if not rows:
            return
        par, ones = self.par[:, rows], np.ones(len(rows))
        _, tau1, exits = self.shooter.solve(ones, ones, par, target_speed=False)
        end, jac = self.shooter.end_and_jacobian(np.vstack([ones, tau1]), par)
        states1, n1, _, _ = self.shooter.trajectories(ones, tau1, par)
        safe1 = exits & (n1.max(axis=0) <= par[2]) & (states1[5, 1:, :].min(axis=0) >= 0)
        # dv/da along x(T) = L: dv/da - (dv/dT)(dx/da)/(dx/dT)
        dv_da = jac[1, 0] - jac[1, 1] * jac[0, 0] / jac[0, 1]
        for j in np.nonzero(safe1 & (end[1] < par[1]) & (dv_da > 0))[0]:
            settings[rows[j]] = self._setting(rows[j], 1.0, tau1[j], n1[:, j].max(), Status.VALVE_LIMITED, end[1, j])
        todo = [j for j in range(len(rows)) if settings[rows[j]] is None and exits[j]]
        self.from_guess([rows[j] for j in todo], ones[todo], tau1[todo], settings)

    def from_guess(self, rows, openings, taus, settings):
        """Newton on ``x(T) = L, v(T) = v_target`` from a start; keep the feasible points."""
        if not rows:
            return
        par = self.par[:, rows]
        a, tau, conv = self.shooter.solve(openings, taus, par)
        states, n_all, _, _ = self.shooter.trajectories(np.clip(a, 1e-4, 1.5), tau, par)
        feasible = (conv & (a > 0) & (a <= 1.0) & (n_all.max(axis=0) <= par[2])
                    & (states[5, 1:, :].min(axis=0) >= 0))
        for j in np.nonzero(feasible)[0]:
            settings[rows[j]] = self._setting(rows[j], a[j], tau[j], n_all[:, j].max(), Status.OK, par[1, j])

    def _setting(self, i, opening, tau, n_peak, status, speed):
        return _newton_setting(self.launcher, float(self.pressures[i]), opening, tau, n_peak, self.par[:, i],
                               status, speed)


def _newton_setting(launcher, pressure, opening, tau, n_peak, par, status, speed):
    if status == Status.OK:
        message = f"target {par[1]} m/s met, overload {n_peak:.3f} g <= {par[2]} g"
    else:
        message = f"fully open the valve gives {speed:.3f} m/s ({speed - par[1]:+.3f} m/s from the target)"
    return ValveSetting(
        pressure_bar=pressure, status=status, message=message,
        ipopt_status="not-run", iterations=0, optimal_area_mm2=float(opening * launcher.valve_area_max_mm2),
        nlp_exit_speed_mps=float(speed), nlp_peak_overload_g=float(n_peak), nlp_exit_time_s=float(tau * T_REF_S),
        target_speed_mps=float(par[1]), max_overload_g=float(par[2]),
        warm_start={"w": (float(opening), float(tau)), "duals": None}, method="newton")
