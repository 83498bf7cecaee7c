"""Rows inserted where the carrier's interpolation between two rows would miss.

The carrier interpolates the motor steps linearly in depth between two rows
(:func:`tpk_opt.config.carrier.carrier_steps`). Between two rows far apart, or on
both sides of a change of regime (the depth where the open valve just reaches
the target, the "saturation" depth), that can miss the target or exceed the
overload limit. :func:`refine` makes a table that passes ``tpk-opt check``:

1. at every interval between a ``valve-limited`` row and a shallower row that
   meets the target, the saturation depth (open valve exactly at the target
   speed, by bisection in pressure on the design path) becomes a row;
2. adaptive bisection: every interval's midpoint is solved as a row of its own
   (the best setting there) and evaluated at the steps the carrier would apply;
   where that point exceeds the limit, or misses the best speed by more than
   :data:`REFINE_SPEED_TOL_MPS` (the target where the midpoint's own row meets
   it), the midpoint becomes a row and both halves are examined again, down to
   :data:`MIN_INTERVAL_M`, for at most :data:`MAX_LEVELS` levels and :data:`INSERTED_PER_ROW` rows
   per requested row (where the best setting jumps between branches, no number of rows resolves the
   jump); where it stops at a cap with intervals not judged it says so
   (:mod:`tpk_opt.tables.stop_policy`).

All midpoints of one level are solved and evaluated together (one batch per
air temperature of a 2-D table; a 2-D table inserts a depth at every
temperature). Robust tables judge the midpoints at every tolerance corner.

A midpoint between two ``ok`` rows (at every temperature) is first evaluated at the carrier's
steps alone (:func:`passing_midpoints`): where that launch is under the limit and within the
tolerance of the target it passes whatever its own best is, so its row is solved only where it
does not (in a fine table nearly every midpoint passes so: half the work of a refined table).
"""
import dataclasses

import numpy as np

from tpk_opt.config.carrier import carrier_steps, depth_mm, floor_depth_m, midpoint_depth_m
from tpk_opt.config.environment import depth_to_pressure_bar, pressure_to_depth_m
from tpk_opt.core.status import INTERPOLATION_MARGIN_G, Status, safe_limit_g
from tpk_opt.designpath.discretisation import T_REF_S
from tpk_opt.designpath.graph import RowParameters
from tpk_opt.designpath.graph import columns as parameter_columns
from tpk_opt.designpath.shooting import shooter_of
from tpk_opt.optimiser.methods import solve_settings
from tpk_opt.optimiser.scan import regula_falsi
from tpk_opt.tables.adaptive_launches import AdaptiveLaunches, is_slow, row_parameters_of
from tpk_opt.tables.confirm import no_exit_point_fails
from tpk_opt.tables.robust import robust_results, robust_rows
from tpk_opt.tables.row_workers import solved_in_runs
from tpk_opt.tables.rows import evaluate, quantise
from tpk_opt.tables.stop_policy import StopPolicy, intervals_m

#: Speed miss of an interpolated midpoint that makes it a row [m/s] (the gate allows 0.1).
REFINE_SPEED_TOL_MPS = 0.05
#: Bisection levels at most.
MAX_LEVELS = 18
#: Rows inserted at most: this many per requested row, and at least :data:`MIN_INSERTED`
#: (where the best setting jumps between branches no number of rows resolves it; the gate
#: then reports the interval).
INSERTED_PER_ROW = 4
MIN_INSERTED = 20
#: Intervals narrower than this are not split further [m]: two rows a millimetre apart leave the
#: carrier no depth to interpolate (it reads whole millimetres), so a jump of the best setting
#: between branches is resolved by rows on both sides of it.
MIN_INTERVAL_M = 0.002
#: How close to the target the open valve's speed is at an inserted saturation depth [m/s] (from
#: above: the row still reaches the target).
SATURATION_TOL_MPS = 1e-7
MEETS_TARGET = (Status.OK, Status.QUANTISATION_LIMITED)
#: A failing interval whose midpoint's best setting continues one end's (its steps within this
#: fraction of the two rows' difference of that end's) holds a jump of the best setting between
#: branches (past the launcher's reach two settings far apart give nearly the same speed): it is
#: bracketed, its midpoints solved on the jump's side only, and only the two rows at the jump (at
#: most a millimetre apart) are written, instead of a row at every level of the bisection.
JUMP_FRACTION = 0.25
#: Rows this many steps apart or fewer are never treated as a jump.
JUMP_MIN_STEPS = 32


#: The whole millimetre at (or just above) the middle of two row depths [m]: the carrier's midpoint,
#: :func:`tpk_opt.config.carrier.midpoint_depth_m` (this name kept for the callers that know it).
midpoint_m = midpoint_depth_m


def solve_columns(variants, depths, robust, memo=None):
    """Rows at ``depths`` for every variant: ``{depth: [(setting, row) per variant]}``.

    ``memo`` (a dict the caller keeps for one table) holds the rows solved before, by variant and
    depth: a refinement that judges the same point again does not solve it again."""
    memo = {} if memo is None else memo
    out = {float(d): [] for d in depths}
    for la in variants:
        todo = [float(d) for d in depths if (la, float(d), robust) not in memo]
        if todo:
            for d, (s, r) in zip(todo, solved_in_runs(solve_depths, la, todo, robust)):
                memo[la, d, robust] = (s, {"depth_m": d, **r})
        for d in depths:
            s, r = memo[la, float(d), robust]
            out[float(d)].append((s, dict(r)))
    return out


def solve_depths(la, depths, robust):
    """``[(setting, row)]`` of launcher ``la`` at ``depths`` [m], solved as one batch (IPOPT warm-starts
    each from its neighbours) and quantised to whole steps (rows without ``depth_m``)."""
    settings = solve_settings(la, np.atleast_1d(depth_to_pressure_bar(np.asarray(depths, float), *la.sea)))
    rows = quantise(la, settings)
    if robust:
        rows = robust_rows(la, settings, rows)
    return list(zip(settings, rows))


class _OpenValveShortfall:
    """``p -> (v_t - v, shot)`` of the open valve at outboard pressure ``p`` [bar] (<= 0: it reaches
    the target), warm-starting each launch time from the last."""

    def __init__(self, launcher, shooter):
        self.launcher, self.shooter, self.tau = launcher, shooter, 1.0

    def __call__(self, pressure_bar):
        par = parameter_columns([RowParameters.of(self.launcher, pressure_bar)])
        shot = self.shooter.shots([1.0], [self.tau], par)[0]
        if shot is None:
            return None, None
        self.tau = shot.exit_time_s / T_REF_S
        return self.launcher.target_speed_mps - shot.exit_speed_mps, shot


def saturation_depths(variants, columns):
    """Depths where the open valve just reaches the target, between a row that meets it and a
    deeper ``valve-limited`` row (one per such interval and variant)."""
    depths = sorted(columns)
    found = []
    for j, la in enumerate(variants):
        pairs = [(a, b) for a, b in zip(depths, depths[1:])
                 if columns[a][j][1]["status"] in MEETS_TARGET and columns[b][j][1]["status"] == Status.VALVE_LIMITED]
        if not pairs:
            continue
        shooter = shooter_of(la.geometry)
        for a, b in pairs:
            lo, hi = (float(depth_to_pressure_bar(d, *la.sea)) for d in (a, b))
            # the shallow end of the bracket: the open valve still reaches the target there
            p_sat, _ = regula_falsi(_OpenValveShortfall(la, shooter), lo, -1.0, hi, 1.0,
                                    lambda g: -SATURATION_TOL_MPS <= g <= 0.0)
            # the whole millimetre at or above it: the open valve still reaches the target there
            found.append(floor_depth_m(float(pressure_to_depth_m(p_sat, *la.sea))))
    return sorted(set(found) - set(depths))


def interpolated_point_fails(la, setting, row, steps, shot, robust, claims_target, tol, exact_steps=None):
    """Whether the carrier's ``steps`` at a point between rows fail there.

    ``setting`` and ``row`` are the point's own best (solved there), ``shot`` the design path's
    launch at ``steps`` (``None``: no exit), ``claims_target`` whether every row the carrier
    interpolates there is ``ok``, ``exact_steps`` the carrier's interpolation before rounding. It
    fails over the limit: at the worst corner when ``robust``; else over the builder's margin, unless
    the rounding alone put it there (:data:`~tpk_opt.core.status.INTERPOLATION_MARGIN_G`); it fails
    off the target by more than ``tol`` where it claims the target or its own row meets it, and
    otherwise slower than its own row by more than ``tol``; a point that does not exit fails unless
    nothing exits there even fully open. A point whose own best is ``no-safe-setting`` (over the
    limit at every step count that exits) or ``closure-limited`` is not one a row could make pass: it
    does not fail here (a ``no-safe-setting`` row's neighbours do not fire there)."""
    if row["status"] in (Status.CLOSURE_LIMITED, Status.NO_SAFE_SETTING):  # no row can make it pass
        return False
    worst = shot.peak_overload_g if shot is not None else None
    if robust and shot is not None:
        shot, worst, _, _ = robust_results(la, setting, steps, row.get("air_temperature_k"))
    if shot is None:
        return row["status"] != Status.NO_EXIT
    if worst > safe_limit_g(setting.max_overload_g) and (
            robust or exact_steps is None or not _only_rounding(la, setting, row, steps, exact_steps)):
        return True
    v, v_t = shot.exit_speed_mps, setting.target_speed_mps
    if claims_target or row["status"] in MEETS_TARGET:
        return abs(v - v_t) > tol
    return row["exit_speed_mps"] is not None and v < row["exit_speed_mps"] - tol


def _only_rounding(la, setting, row, steps, exact_steps):
    """Whether a point over the builder's margin at the carrier's whole ``steps`` is there by the
    rounding alone: at its interpolation before rounding (``exact_steps``) the design path is within
    the margin, and its adaptive launch at ``steps`` is at least
    :data:`~tpk_opt.core.status.INTERPOLATION_MARGIN_G` under the limit (and leaves the tube)."""
    limit = setting.max_overload_g
    exact = evaluate(la, [setting], [exact_steps], fine=is_slow(row, la.target_speed_mps))[0]
    if exact is None or exact.peak_overload_g > safe_limit_g(limit):
        return False
    return not adaptive_peak_over(la, setting, steps)


def adaptive_peak_over(la, setting, steps):
    """Whether the adaptive launch of ``setting`` at whole ``steps`` (the gate's) is over the limit less
    :data:`~tpk_opt.core.status.INTERPOLATION_MARGIN_G`, or does not leave the tube, or cannot be followed."""
    launch = AdaptiveLaunches(la, setting, row_parameters_of(la, setting))(steps)
    return launch is None or not launch.success or launch.peak_overload_g > setting.max_overload_g - (
        INTERPOLATION_MARGIN_G)


def setting_at_depth(la, setting, depth_m, exit_time_s=None):
    """A row's ``setting`` moved to ``depth_m`` [m] of launcher ``la`` (its row parameters there), to be
    evaluated at other steps; its launch time [s] a start for the exit (``exit_time_s``, default its own).
    The adaptive launch it may carry is its own row's, not the moved one's: it is dropped."""
    pressure = float(depth_to_pressure_bar(depth_m, *la.sea))
    return dataclasses.replace(setting, pressure_bar=pressure, row=RowParameters.of(la, pressure), launch=None,
                               nlp_exit_time_s=setting.nlp_exit_time_s if exit_time_s is None else exit_time_s)


def passing_midpoints(variants, columns, pairs, tol):
    """The pairs whose midpoint passes without solving its own row.

    A pair qualifies when both rows are ``ok`` at every variant: the carrier's steps there then
    claim the target, and :func:`interpolated_point_fails` judges them on the target and the limit
    alone (the midpoint's own best could only excuse a point over the limit at every step count,
    which a passing launch is not). Each qualifying midpoint is evaluated at the carrier's steps
    under its own row parameters (:func:`setting_at_depth` of the shallower row's), one batch per
    variant; it passes when it exits under the limit within ``tol`` of the target.
    """
    candidates = [(a, b) for a, b in pairs
                  if all(columns[d][j][1]["status"] == Status.OK for d in (a, b) for j in range(len(variants)))]
    passing = set(candidates)
    for j, la in enumerate(variants):
        jobs, steps = [], []
        for a, b in candidates:
            m = midpoint_depth_m(a, b)
            (s_a, row_a), (s_b, row_b) = columns[a][j], columns[b][j]
            jobs.append(setting_at_depth(la, s_a, m, 0.5 * (s_a.nlp_exit_time_s + s_b.nlp_exit_time_s)))
            steps.append(carrier_steps(depth_mm(m), depth_mm(a), row_a["motor_steps"], depth_mm(b),
                                       row_b["motor_steps"]))
        for pair, setting, shot in zip(candidates, jobs, evaluate(la, jobs, steps)):
            if (shot is None or shot.peak_overload_g > safe_limit_g(setting.max_overload_g)
                    or abs(shot.exit_speed_mps - setting.target_speed_mps) > tol):
                passing.discard(pair)
    return passing


def _judge(variants, columns, pairs, candidates, robust, tol):
    """The midpoints (of ``pairs``) whose interpolated setting fails at some variant."""
    bad = set()
    for j, la in enumerate(variants):
        jobs = []
        for a, b in pairs:
            m = midpoint_depth_m(a, b)
            setting, row = candidates[m][j]
            if row["status"] == Status.SOLVER_FAILED:
                continue  # nothing settles there: nothing to judge
            steps = carrier_steps(depth_mm(m), depth_mm(a), columns[a][j][1]["motor_steps"], depth_mm(b),
                                  columns[b][j][1]["motor_steps"])
            if row["status"] == Status.NO_EXIT:  # nothing exits: judged on the overload alone
                if no_exit_point_fails(la, setting, row, steps):
                    bad.add(m)
                continue
            jobs.append((a, b, m, setting, row, steps))
        slow = [is_slow(row, la.target_speed_mps) and not robust for *_, row, _ in jobs]
        fast = [job for job, adaptive in zip(jobs, slow) if not adaptive]
        shots = iter(evaluate(la, [s for *_, s, _, _ in fast], [k for *_, k in fast],
                              fine=[is_slow(row, la.target_speed_mps) for *_, row, _ in fast]))
        for (a, b, m, setting, row, steps), adaptive in zip(jobs, slow):
            # a slow row states its adaptive figures (tpk_opt.tables.confirm): the carrier's steps there are
            # judged by an adaptive launch too, like against like (the fixed grid, which follows no stall,
            # disagrees with it by more than the tolerance on deep launches, and bisects to its caps)
            shot = AdaptiveLaunches(la, setting, row_parameters_of(la, setting)).shot(steps) if adaptive else next(
                shots)
            both_ok = all(columns[d][j][1]["status"] == Status.OK for d in (a, b))
            if interpolated_point_fails(la, setting, row, steps, shot, robust, both_ok, tol):
                bad.add(m)
    return bad


def jump_side(variants, columns, a, b, middle):
    """Where the best setting jumps in ``(a, b)``: ``"right"`` where the best setting at the midpoint
    (``middle``, one ``(setting, row)`` per variant) continues ``a``'s (its steps within
    :data:`JUMP_FRACTION` of the two rows' difference of ``a``'s, at every variant: the jump lies in
    the right half), ``"left"`` where it continues ``b``'s, else ``None`` (no jump: the steps change
    on both sides, or by less than :data:`JUMP_MIN_STEPS`)."""
    sides = set()
    for j in range(len(variants)):
        s_a, s_b = columns[a][j][1]["motor_steps"], columns[b][j][1]["motor_steps"]
        s_m, status = middle[j][1]["motor_steps"], middle[j][1]["status"]
        span = abs(s_b - s_a)
        if span < JUMP_MIN_STEPS or status in (Status.SOLVER_FAILED, Status.NO_EXIT):
            return None
        if abs(s_m - s_a) <= JUMP_FRACTION * span:
            sides.add("right")
        elif abs(s_m - s_b) <= JUMP_FRACTION * span:
            sides.add("left")
        else:
            return None
    return sides.pop() if len(sides) == 1 else None


def refine(variants, columns, robust=False, progress=None, tol=REFINE_SPEED_TOL_MPS, memo=None):
    """Insert rows until every interval's interpolated midpoint passes (see module docstring).

    Parameters
    ----------
    variants : list of Launcher
        One per air temperature of the table (one for a 1-D table).
    columns : dict
        ``{depth: [(setting, row) per variant]}`` of the requested grid (updated in place).
    robust : bool
        Judge midpoints at every corner of the tolerance box.
    progress : callable, optional
    tol : float
        Allowed speed miss of an interpolated midpoint [m/s].
    memo : dict, optional
        Rows solved before (:func:`solve_columns`).

    Returns
    -------
    list of float
        The inserted depths [m], sorted.
    """
    policy = StopPolicy("the depth refinement", MAX_LEVELS, "level", max(MIN_INSERTED, INSERTED_PER_ROW * len(columns)),
                        f"inserted rows ({INSERTED_PER_ROW} per requested row, at least {MIN_INSERTED})")
    inserted = saturation_depths(variants, columns)
    columns.update(solve_columns(variants, inserted, robust, memo))
    depths = sorted(columns)
    pending = list(zip(depths, depths[1:]))
    jumps = []  # (lo, hi): a jump of the best setting being bracketed, both ends solved (rows or not)
    solved = dict(columns)

    def write_ends(brackets):
        """The ends of bracketed jumps become rows; returns the intervals next to them, to be judged."""
        for a, b in brackets:
            for d in (a, b):
                if d not in columns:
                    columns[d] = solved[d]
                    inserted.append(d)
        return [pair for a, b in brackets for pair in _outer_intervals(columns, a, b)]

    for level in policy.rounds():
        wanted = list(dict.fromkeys((a, b) for a, b in pending if depth_mm(b) - depth_mm(a) >= depth_mm(
            MIN_INTERVAL_M)))
        pending = policy.admit(wanted, len(inserted))  # the rest left unjudged
        narrow = [(a, b) for a, b in jumps if depth_mm(b) - depth_mm(a) < depth_mm(MIN_INTERVAL_M)]
        jumps = [pair for pair in jumps if pair not in narrow]
        pending += write_ends(narrow)
        if not pending and not jumps:
            break
        passing = set() if robust else passing_midpoints(variants, columns, pending, tol)
        judged = [pair for pair in pending if pair not in passing]
        candidates = solve_columns(variants, [midpoint_depth_m(a, b) for a, b in judged + jumps], robust, memo)
        solved.update(candidates)
        bad = _judge(variants, columns, judged, candidates, robust, tol)
        halves, bracketing, ended = [], [], []
        for a, b in judged:
            m = midpoint_depth_m(a, b)
            if m in bad and jump_side(variants, columns, a, b, candidates[m]) is not None:
                jumps.append((a, b))  # bracketed below, its midpoint solved
            elif m in bad:
                columns[m] = candidates[m]
                inserted.append(m)
                halves += [(a, m), (m, b)]
        for a, b in jumps:
            m = midpoint_depth_m(a, b)
            side = jump_side(variants, solved, a, b, solved[m])
            if side is None:
                ended.append((a, b))  # no longer a jump: its ends become rows, the interval judged as any
            else:
                bracketing.append((m, b) if side == "right" else (a, m))
        halves += write_ends(ended)
        if progress:
            progress(f"table: refinement level {level + 1}: {len(pending)} intervals, {len(bad)} rows failing, "
                     f"{len(bracketing)} jumps bracketed")
        jumps, pending = bracketing, halves
    else:
        left = sorted(set(pending + jumps))
        policy.at_rounds(len(left), "interval(s) not judged again", intervals_m(left))
    policy.at_budget(len(policy.turned_away), "interval(s) not judged", intervals_m(sorted(policy.turned_away)))
    write_ends(jumps)  # out of levels: the jumps' brackets so far
    return sorted(inserted)


def _outer_intervals(columns, a, b):
    """The intervals between the rows of ``columns`` next to a bracketed jump ``(a, b)`` and its ends:
    the row above ``a`` to ``a``, and ``b`` to the row below ``b`` (the jump itself, ``(a, b)``, is
    judged again only where its ends are more than :data:`MIN_INTERVAL_M` apart)."""
    depths = sorted(columns)
    i, j = depths.index(a), depths.index(b)
    out = [(depths[i - 1], a)] if i > 0 else []
    out += [(a, b)] if j == i + 1 and depth_mm(b) - depth_mm(a) >= depth_mm(MIN_INTERVAL_M) else []
    return out + ([(b, depths[j + 1])] if j + 1 < len(depths) else [])
