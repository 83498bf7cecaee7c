"""From continuous settings to rows the motor can apply: whole steps, evaluated on the design path.

:func:`quantise` rounds each setting to whole motor steps on the safe side and
evaluates the rounded settings, all rows in one batch (:func:`evaluate`).
"""
import dataclasses
import math

import numpy as np

from tpk_opt.core.status import SPEED_TOLERANCE_MPS, Status, safe_limit_g
from tpk_opt.model.simulate import simulate
from tpk_opt.optimiser.discretisation import T_REF_S
from tpk_opt.optimiser.graph import RowParameters, columns
from tpk_opt.optimiser.shooting import shooter_of


def setting_row(setting, steps, area, angle, shot, status):
    """A table row (COLUMNS without ``depth_m``) of a setting at ``steps`` with figures ``shot``.

    Without figures (no exit on the discretisation) the peaks are those of the
    setting's adaptive launch if it has one, else ``None``.
    """
    none = shot is None
    launch = setting.launch
    return {"pressure_bar": setting.pressure_bar, "area_mm2": area, "angle_deg": angle, "motor_steps": int(steps),
            "exit_speed_mps": None if none else shot.exit_speed_mps,
            "peak_overload_g": (launch.peak_overload_g if launch else None) if none else shot.peak_overload_g,
            "peak_pressure_bar": (launch.peak_pressure_bar if launch else None) if none else shot.peak_pressure_bar,
            "exit_time_s": None if none else shot.exit_time_s, "status": status,
            "optimal_area_mm2": setting.optimal_area_mm2}


def quantise(launcher, settings):
    """Round continuous settings to whole motor steps on the safe side.

    For each setting the two neighbouring step counts are evaluated (all rows in
    one batch, :class:`tpk_opt.optimiser.shooting.Shooter`: exact exit, Hermite peak);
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
    top = launcher.max_motor_steps - 1  # the last step that still opens
    cand, owner = [], []
    s_stars = np.atleast_1d(launcher.steps_at_area(np.array([s.optimal_area_mm2 for s in settings])))
    for i, (s, s_star) in enumerate(zip(settings, s_stars)):
        if s.status in (Status.NO_EXIT, Status.SOLVER_FAILED):
            continue
        options = {top} if s.status == Status.CLOSURE_LIMITED else {
            min(max(int(math.floor(s_star)), 0), top), min(max(int(math.ceil(s_star)), 0), top)}
        for steps in sorted(options):
            cand.append(steps)
            owner.append(i)
    shots = evaluate(launcher, [settings[i] for i in owner], cand)
    best = {}
    for i, steps, shot in zip(owner, cand, shots):
        s = settings[i]
        if shot is not None and shot.peak_overload_g <= safe_limit_g(s.max_overload_g):
            miss = abs(shot.exit_speed_mps - s.target_speed_mps)
            if i not in best or miss < best[i][0]:
                best[i] = (miss, steps, shot)
    rows = []
    for i, s in enumerate(settings):
        if s.status == Status.NO_EXIT:
            rows.append(setting_row(s, 0, launcher.valve_area_max_mm2, 0.0, None, Status.NO_EXIT))
            continue
        if s.status == Status.SOLVER_FAILED:
            angle, area = launcher.setting_at_steps(top)
            rows.append(setting_row(s, top, area, angle, None, Status.SOLVER_FAILED))
            continue
        status = s.status
        if i not in best:
            best[i] = _close_until_safe(launcher, s, max(c for o, c in zip(owner, cand) if o == i), top)
            closed, shot = best[i][1:]
            if closed == top and shot is not None and shot.peak_overload_g > safe_limit_g(s.max_overload_g):
                status = Status.CLOSURE_LIMITED
        miss, steps, shot = best[i]
        if status == Status.OK and miss > SPEED_TOLERANCE_MPS:
            status = Status.QUANTISATION_LIMITED
        angle, area = launcher.setting_at_steps(steps)
        rows.append(setting_row(s, steps, area, angle, shot, status))
    rows = _best_by_scan(launcher, settings, rows)
    return rows[0] if single else rows


#: Strides of the scan of every row that misses the target [steps], coarse to fine: each level
#: scans, at its stride, the ranges the previous level found promising.
SCAN_STRIDES = (64, 8, 1)
#: The coarsest level has at least this many step counts (a motor of few steps is scanned finer).
SCAN_POINTS = 32
#: Statuses a scan leaves alone: nothing exits, nothing was solved, or the target is met.
_SETTLED = (Status.NO_EXIT, Status.SOLVER_FAILED, Status.OK)


def _best_by_scan(launcher, settings, rows):
    """Rows that miss the target moved to the safe step count closest to it over the whole range.

    Where the target is out of reach the exit speed need not be monotone in the
    opening (a slow launch stalls on its stops and re-accelerates), so the
    neighbourhood of the continuous optimum is not enough: every 64th step count
    is evaluated (all such rows in one batch), then every 8th and finally every
    step count around each local best and across each change between safe and
    unsafe (:data:`SCAN_STRIDES`). A row that the scan improves by more than the
    status tolerance gets that setting, ``overload-limited`` where one step
    more open is over the limit, else ``speed-limited`` (``ok`` or
    ``quantisation-limited`` if it reaches the target): the gate judges every
    row against the best safe setting it finds itself. A row without figures (the
    most closed step does not exit) gets any safe setting the scan finds.
    """
    top = launcher.max_motor_steps - 1
    live = [i for i, r in enumerate(rows) if r["status"] not in _SETTLED and (
        r["exit_speed_mps"] is None or abs(r["exit_speed_mps"] - settings[i].target_speed_mps) > SPEED_TOLERANCE_MPS)]
    if not live:
        return rows
    # a motor of few steps: the coarse grid keeps at least SCAN_POINTS step counts
    strides = sorted({min(s, max(1, (top + 1) // SCAN_POINTS)) for s in SCAN_STRIDES}, reverse=True)
    scanned = {i: {} for i in live}
    todo = {i: list(range(0, top + 1, strides[0])) + [top] for i in live}
    for level in range(len(strides)):
        for i, found in _scan(launcher, settings, live, todo).items():
            scanned[i].update(found)
        if level + 1 < len(strides):
            nxt = strides[level + 1]
            todo = {i: sorted({k for a, b in _promising(scanned[i]) for k in range(a, b + 1, nxt)} - set(scanned[i]))
                    for i in live}
    found = {i: _verified_best(launcher, settings[i], rows[i], scanned[i]) for i in live}
    out = list(rows)
    for i in live:
        if found[i] is None:
            if rows[i]["exit_speed_mps"] is None:  # nothing safe, and the most closed step does not exit
                out[i] = _most_closed_exiting(launcher, settings[i], scanned[i], rows[i])
            continue
        miss, steps, shot = found[i]
        s, row = settings[i], rows[i]
        if row["exit_speed_mps"] is None or (
                miss < abs(row["exit_speed_mps"] - s.target_speed_mps) - SPEED_TOLERANCE_MPS):
            more_open = scanned[i].get(steps - 1, (None, None))
            status = Status.OK if miss <= SPEED_TOLERANCE_MPS else (
                Status.QUANTISATION_LIMITED if shot.exit_speed_mps >= s.target_speed_mps else
                Status.OVERLOAD_LIMITED if steps > 0 and more_open[1] is not None and more_open[0] is None else
                Status.SPEED_LIMITED)
            out[i] = _row_at(launcher, s, steps, shot, status)
    return out


def _row_at(launcher, setting, steps, shot, status):
    """The row of ``setting`` at whole ``steps`` with the figures ``shot`` (angle and area from the motor)."""
    angle, area = launcher.setting_at_steps(steps)
    return setting_row(setting, steps, area, angle, shot, status)


#: Candidates of a scan checked by the adaptive simulation at most, best first.
VERIFIED_CANDIDATES = 5
#: A candidate's design-path figures must agree with the adaptive simulation within these (half the
#: gate's stated-figure tolerances, :mod:`tpk_opt.gate.claims`) [m/s], [g].
AGREE_SPEED_MPS, AGREE_OVERLOAD_G = 0.005, 0.025


def _verified_best(launcher, setting, row, scanned):
    """``(miss, steps, shot)`` of the safe scanned step closest to the target whose design-path figures
    the adaptive simulation confirms, or ``None``.

    Far from the target (a slow launch that stalls on its stops and re-accelerates) the fixed RK4
    grid of the design path can be off by more than the gate's tolerances, even on whether the
    vehicle exits; a row moves only to a setting the adaptive launch confirms, trying the
    :data:`VERIFIED_CANDIDATES` best ones.
    """
    own = row["exit_speed_mps"]
    worth = math.inf if own is None else abs(own - setting.target_speed_mps) - SPEED_TOLERANCE_MPS
    ranked = sorted((m, k, shot) for k, (m, shot) in scanned.items() if m is not None and m < worth)
    for miss, k, shot in ranked[:VERIFIED_CANDIDATES]:
        res = simulate(launcher, setting.pressure_bar, float(launcher.area_at_steps_mm2(k)))
        if (res.success and abs(res.exit_speed_mps - shot.exit_speed_mps) <= AGREE_SPEED_MPS
                and abs(res.peak_overload_g - shot.peak_overload_g) <= AGREE_OVERLOAD_G):
            return miss, k, shot
    return None


def _most_closed_exiting(launcher, setting, scanned, row):
    """A row with no safe setting whose most closed step does not exit: at the most closed step that
    gets the vehicle out (``closure-limited``, over the limit), so that it has figures; found by
    bisection between the scanned steps that exit and those that do not."""
    exiting = [k for k, (_, shot) in scanned.items() if shot is not None]
    if not exiting:
        return row
    lo = max(exiting)
    hi = min([k for k, (_, shot) in scanned.items() if shot is None and k > lo], default=None)
    shot = scanned[lo][1]
    while hi is not None and hi - lo > 1:
        mid = (lo + hi) // 2
        trial = evaluate(launcher, [setting], [mid])[0]
        lo, hi, shot = (mid, hi, trial) if trial is not None else (lo, mid, shot)
    return _row_at(launcher, setting, lo, shot, Status.CLOSURE_LIMITED)


def _scan(launcher, settings, live, candidates):
    """``{i: {steps: (miss or None if unsafe, shot)}}`` of every candidate step count, in one batch."""
    owner = [i for i in live for _ in candidates[i]]
    steps = [k for i in live for k in candidates[i]]
    out = {i: {} for i in live}
    for i, k, shot in zip(owner, steps, evaluate(launcher, [settings[i] for i in owner], steps)):
        s = settings[i]
        safe = shot is not None and shot.peak_overload_g <= safe_limit_g(s.max_overload_g)
        out[i][k] = (abs(shot.exit_speed_mps - s.target_speed_mps) if safe else None, shot)
    return out


def _promising(scanned):
    """Step ranges to scan step by step: around every local best of the coarse scan and across every
    change between safe and unsafe (where the best safe setting sits when the overload binds)."""
    keys = sorted(scanned)
    miss = [scanned[k][0] for k in keys]  # None where unsafe
    out = []
    for j, k in enumerate(keys):
        left, right = (miss[j - 1] if j else None), (miss[j + 1] if j + 1 < len(keys) else None)
        if miss[j] is not None and all(m is None or miss[j] <= m for m in (left, right)):
            out.append((keys[max(j - 1, 0)], keys[min(j + 1, len(keys) - 1)]))  # a local best
        if j + 1 < len(keys) and (miss[j] is None) != (right is None):
            out.append((k, keys[j + 1]))  # the overload crosses the limit here
    return out
def evaluate(launcher, settings, steps, physics=None):
    """ShotResult of settings at whole step counts, all in one batch.

    Parameters
    ----------
    settings : list of ValveSetting
        One per evaluation (its pressure, target, limit and launch time guess).
    steps : list of int
        Motor steps of each evaluation.
    physics : list of dict, optional
        Per evaluation, overrides of the physics parameters (SI names of
        :data:`tpk_opt.model.dynamics.PARAMETERS`), e.g. a tolerance corner.
    """
    if not steps:
        return []
    shooter = shooter_of(launcher.geometry)
    openings = launcher.opening_at_area(np.atleast_1d(launcher.area_at_steps_mm2(np.array(steps))))
    physics = physics or [{}] * len(steps)
    par = columns([dataclasses.replace(_row_of(launcher, s), **ph) for s, ph in zip(settings, physics)])
    taus = np.array([s.nlp_exit_time_s / T_REF_S for s in settings])
    return shooter.shots(openings, taus, par)


def _row_of(launcher, setting):
    """The row parameters a setting was solved under (its overrides included), or a plain row of the
    launcher at its pressure, target and limit."""
    if setting.row is not None:
        return setting.row
    return RowParameters.of(launcher, setting.pressure_bar, setting.target_speed_mps, setting.max_overload_g)


def _close_until_safe(launcher, setting, steps, top):
    """``(miss, steps, figures)`` of the first safe step count above ``steps``, else of ``top``.

    The counts are evaluated in batches of doubling size (8, 16, 32, ...) until one is safe.
    """
    start, size, shot, k = steps + 1, 8, None, top
    while start <= top:
        more = list(range(start, min(start + size, top + 1)))
        for k, shot in zip(more, evaluate(launcher, [setting] * len(more), more)):
            if shot is not None and shot.peak_overload_g <= safe_limit_g(setting.max_overload_g):
                return abs(shot.exit_speed_mps - setting.target_speed_mps), k, shot
        start, size = start + size, 2 * size
    if shot is None and k == top:
        shot = evaluate(launcher, [setting], [top])[0]
    return (math.inf if shot is None else abs(shot.exit_speed_mps - setting.target_speed_mps)), top, shot
