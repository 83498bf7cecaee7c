"""From continuous settings to rows the motor can apply: whole steps, evaluated on the design path.

:func:`quantise` rounds each setting to whole motor steps on the safe side and
evaluates the rounded settings, all rows in one batch (:func:`evaluate`).
"""
import bisect
import dataclasses
import math

import numpy as np

from tpk_opt.core.status import SPEED_TOLERANCE_MPS, Status, safe_limit_g
from tpk_opt.designpath.discretisation import T_REF_S
from tpk_opt.designpath.graph import columns
from tpk_opt.designpath.shooting import shooter_of
from tpk_opt.model.simulate import natural_launch_time_s
from tpk_opt.tables.adaptive_launches import AdaptiveLaunches, is_slow, row_parameters_of
from tpk_opt.tables.confirm import confirm_rows, over_safe_limit
from tpk_opt.tables.step_scan import FAST_SCAN_STRIDES, SCAN_STRIDES, miss_mps, status_of, stride_scan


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
    one batch, :class:`tpk_opt.designpath.shooting.Shooter`: exact exit, Hermite peak);
    the one that keeps the overload under the limit with the exit speed closest
    to the target wins; if neither does, the first more closed step count that
    does (all of them evaluated in one batch), else the most closed step that
    still opens (``closure-limited``). A ``closure-limited`` setting is at that
    most closed step; a ``no-exit`` one fully open; a ``solver-failed`` one at
    the most closed step with no figures. A ``closure-limited`` row over the
    limit after the scan and the adaptive confirmation (every step count that
    exits is over it) is ``no-safe-setting``, at the most closed step that opens
    (:func:`tpk_opt.tables.confirm.no_safe_setting_row`). Returns one row dict (COLUMNS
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
    rows = confirm_rows(launcher, settings, rows, row_of=lambda s: row_parameters_of(launcher, s),
                        scan=lambda s: fine_ranking(launcher, s, top),
                        row_at=lambda s, steps, shot, status: _row_at(launcher, s, steps, shot, status))
    return rows[0] if single else rows


#: Statuses a scan leaves alone: nothing exits, nothing was solved, or the target is met.
_SETTLED = (Status.NO_EXIT, Status.SOLVER_FAILED, Status.OK)


def _best_by_scan(launcher, settings, rows):
    """Rows that miss the target moved to the safe step count closest to it over the whole range.

    Where the target is out of reach the exit speed need not be monotone in the
    opening (a slow launch stalls on its stops and re-accelerates), so the
    neighbourhood of the continuous optimum is not enough: every 64th step count
    is evaluated (all such rows in one batch), then every 8th and finally every
    step count around each local best and across each change between safe and
    unsafe (:func:`tpk_opt.tables.step_scan.stride_scan`). A row that the scan improves by more than the
    status tolerance (a row over the limit: by any safe setting) gets that setting, ``overload-limited`` where one step
    more open is over the limit, else ``speed-limited`` (``ok`` or
    ``quantisation-limited`` if it reaches the target): the gate judges every
    row against the best safe setting it finds itself. A row without figures (the
    most closed step does not exit) gets any safe setting the scan finds. The scan
    runs on the fine grid for slow rows (``evaluate(..., fine=...)``,
    :func:`tpk_opt.tables.adaptive_launches.is_slow`); its own step count is one of the scanned.
    """
    top = launcher.max_motor_steps - 1
    live = [i for i, r in enumerate(rows) if r["status"] not in _SETTLED and (
        r["exit_speed_mps"] is None or abs(r["exit_speed_mps"] - settings[i].target_speed_mps) > SPEED_TOLERANCE_MPS
        or over_safe_limit(r, settings[i]))]
    if not live:
        return rows
    slow = {i: is_slow(rows[i], settings[i].target_speed_mps) for i in live}

    def evaluate_many(todo):
        owner = [i for i in live for _ in todo[i]]
        steps = [k for i in live for k in todo[i]]
        shots = evaluate(launcher, [settings[i] for i in owner], steps, fine=[slow[i] for i in owner])
        out = {i: {} for i in live}
        for i, k, shot in zip(owner, steps, shots):
            out[i][k] = (miss_mps(shot, settings[i].target_speed_mps, settings[i].max_overload_g), shot)
        return out

    targets = {i: settings[i].target_speed_mps for i in live}
    strides = {i: SCAN_STRIDES if slow[i] else FAST_SCAN_STRIDES for i in live}
    scanned = stride_scan(evaluate_many, live, top, include={i: [rows[i]["motor_steps"]] for i in live},
                          target_mps=targets, strides=strides)
    launches = {i: AdaptiveLaunches(launcher, settings[i], row_parameters_of(launcher, settings[i])) for i in live}
    found, rejected = {}, {}
    for i in live:
        found[i], rejected[i] = _verified_best(settings[i], rows[i], scanned[i], launches[i])
    # the scan was pruned against its best; where the adaptive launch rejects that one, a range
    # pruned against it may hold a better confirmed setting: scanned again, pruned against the best
    # step count not rejected (the rejected ones count as unsafe), and the new candidates verified
    redo = [i for i in live if rejected[i]]

    def known_or_evaluated(todo):
        got = evaluate_many({i: [k for k in todo.get(i, ()) if k not in scanned[i]] for i in live})
        out = {}
        for i, ks in todo.items():
            seen = {k: (None, scanned[i][k][1]) if k in rejected[i] else scanned[i][k] for k in ks if k in scanned[i]}
            out[i] = {**got[i], **seen}
        return out

    if redo:
        again = stride_scan(known_or_evaluated, redo, top, include={i: sorted(scanned[i]) for i in redo},
                            target_mps=targets, strides=strides)
        for i in redo:
            scanned[i].update({k: v for k, v in again[i].items() if k not in scanned[i]})
            found[i], _ = _verified_best(settings[i], rows[i], scanned[i], launches[i], skip=rejected[i])
    out = list(rows)
    for i in live:
        if all(shot is None for _, shot in scanned[i].values()):  # no scanned step exits on the fine grid
            out[i] = setting_row(settings[i], 0, launcher.valve_area_max_mm2, 0.0, None, Status.NO_EXIT)
            continue
        if found[i] is None:
            if rows[i]["exit_speed_mps"] is None:  # nothing safe, and the most closed step does not exit
                out[i] = _most_closed_exiting(launcher, settings[i], scanned[i], rows[i])
            continue
        miss, steps, shot = found[i]
        s, row = settings[i], rows[i]
        if row["exit_speed_mps"] is None or over_safe_limit(row, s) or (
                miss < abs(row["exit_speed_mps"] - s.target_speed_mps) - SPEED_TOLERANCE_MPS):
            out[i] = _row_at(launcher, s, steps, shot, status_of(miss, shot, s.target_speed_mps, steps, scanned[i]))
    return out


def fine_ranking(launcher, setting, top):
    """``[(miss, steps)]`` of the safe step counts of a scan of ``setting`` on the fine grid
    (:func:`tpk_opt.tables.step_scan.stride_scan`), nearest the target first."""
    def evaluate_many(todo):
        shots = evaluate(launcher, [setting] * len(todo[0]), todo[0], fine=True)
        return {0: {k: (miss_mps(shot, setting.target_speed_mps, setting.max_overload_g), shot)
                    for k, shot in zip(todo[0], shots)}}

    return sorted((m, k) for k, (m, _) in stride_scan(evaluate_many, [0], top)[0].items() if m is not None)


def _row_at(launcher, setting, steps, shot, status):
    """The row of ``setting`` at whole ``steps`` with the figures ``shot`` (angle and area from the motor)."""
    angle, area = launcher.setting_at_steps(steps)
    return setting_row(setting, steps, area, angle, shot, status)


#: Candidates of a scan checked by the adaptive simulation at most, best first.
VERIFIED_CANDIDATES = 5
#: A candidate's fine-grid speed must agree with the adaptive launch's within this [m/s] (half the
#: 0.1 m/s by which the gate lets a row be slower than the best safe setting it finds).
VERIFY_SPEED_MPS = 0.05


def _verified_best(setting, row, scanned, launches, skip=frozenset()):
    """``((miss, steps, launch) or None, rejected)``: the safe scanned step closest to the target that
    the adaptive launch confirms (it exits under the limit, at a speed within :data:`VERIFY_SPEED_MPS`
    of the scan's), with the adaptive launch's figures, and the set of closer step counts it rejected
    (``launches``: the setting's memoised :class:`~tpk_opt.tables.adaptive_launches.AdaptiveLaunches`;
    ``skip``: step counts rejected before, not tried again).

    Far from the target (a slow launch that stalls on its stops and re-accelerates) the fixed RK4
    grid of the design path can be off by more than the gate's tolerances, even on whether the
    vehicle exits; a row moves only to a setting the adaptive launch confirms, trying the
    :data:`VERIFIED_CANDIDATES` best ones.
    """
    ranked = [c for c in _candidates(setting, row, scanned) if c[1] not in skip]
    rejected = set()
    for _, k, shot in ranked[:VERIFIED_CANDIDATES]:
        res = launches.shot(k)
        miss = miss_mps(res, setting.target_speed_mps, setting.max_overload_g)
        if miss is not None and abs(res.exit_speed_mps - shot.exit_speed_mps) <= VERIFY_SPEED_MPS:
            return (miss, k, res), rejected
        rejected.add(k)
    return None, rejected


def _candidates(setting, row, scanned):
    """``[(miss, steps, shot)]`` of the safe scanned step counts closer to the target than the row's
    own by more than the status tolerance (every one, where the row's own is over the limit), nearest
    first."""
    own = scanned.get(row["motor_steps"], (None, None))[1] if row["exit_speed_mps"] is not None else None
    own_speed = row["exit_speed_mps"] if own is None else own.exit_speed_mps
    worth = math.inf if own_speed is None or over_safe_limit(row, setting) else (
        abs(own_speed - setting.target_speed_mps) - SPEED_TOLERANCE_MPS)
    return sorted((m, k, shot) for k, (m, shot) in scanned.items() if m is not None and m < worth)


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
        trial = evaluate(launcher, [setting], [mid], fine=True)[0]  # a row without figures is slow
        lo, hi, shot = (mid, hi, trial) if trial is not None else (lo, mid, shot)
    return _row_at(launcher, setting, lo, shot, Status.CLOSURE_LIMITED)


def evaluate(launcher, settings, steps, physics=None, fine=False):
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
    fine : bool or list of bool
        On the fine grid (:data:`tpk_opt.designpath.shooting.FINE_INTERVALS`): for settings far below
        the target, whose slow launches the default grid does not resolve (all, or per evaluation).
    """
    if not steps:
        return []
    if not isinstance(fine, bool):
        physics = physics or [{}] * len(steps)
        out = [None] * len(steps)
        for grid in (False, True):
            which = [j for j, f in enumerate(fine) if bool(f) == grid]
            for j, shot in zip(which, evaluate(launcher, [settings[j] for j in which], [steps[j] for j in which],
                                               [physics[j] for j in which], grid)):
                out[j] = shot
        return out
    shooter = shooter_of(launcher.geometry, fine)
    openings = launcher.opening_at_area(np.atleast_1d(launcher.area_at_steps_mm2(np.array(steps))))
    physics = physics or [{}] * len(steps)
    par = columns([dataclasses.replace(row_parameters_of(launcher, s), **ph) for s, ph in zip(settings, physics)])
    guesses = [launch_time_guess_s(launcher, s) for s in settings]
    shots = shooter.shots(openings, np.array(guesses) / T_REF_S, par)
    if fine:  # slow launches: a setting's exit time can be far from its solution's; start again from the
        retry = _retry_times(settings, physics, steps, shots, guesses)  # nearest exit of the same setting
        if retry:
            which = list(retry)
            for j, shot in zip(which, shooter.shots(openings[which], np.array([retry[j] for j in which]),
                                                     par[:, which])):
                shots[j] = shot
    return shots


def launch_time_guess_s(launcher, setting):
    """The launch time a shot of ``setting`` starts from [s]: its NLP's exit time, or where the design
    path solved nothing there (a ``solver-failed`` setting, its row set from adaptive launches) the
    launch's natural time (:func:`tpk_opt.model.simulate.natural_launch_time_s`)."""
    if setting.nlp_exit_time_s is not None:
        return setting.nlp_exit_time_s
    mass = row_parameters_of(launcher, setting).vehicle_mass_kg
    return natural_launch_time_s(launcher, setting.pressure_bar * 1e5, mass)


def _retry_times(settings, physics, steps, shots, guesses):
    """``{j: launch time guess [T_REF_S]}`` for the evaluations without an exit: the exit time of
    the nearest step count of the same setting (and physics) that exits, where it differs from the
    evaluation's own guess (``guesses`` [s]) by over 10 %."""
    groups = {}
    for j in range(len(shots)):
        groups.setdefault((id(settings[j]), tuple(sorted(physics[j].items()))), []).append(j)
    out = {}
    for members in groups.values():
        exits = sorted((steps[j], shots[j].exit_time_s) for j in members if shots[j] is not None)
        if not exits:
            continue
        at = [k for k, _ in exits]
        for j in (j for j in members if shots[j] is None):
            i = bisect.bisect_left(at, steps[j])
            near = min(exits[max(i - 1, 0):i + 1], key=lambda e: abs(e[0] - steps[j]))
            if abs(near[1] - guesses[j]) > 0.1 * guesses[j]:
                out[j] = near[1] / T_REF_S
    return out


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
