"""The carrier's staircase along the depth, judged at its stairs' ends: the 1-D refinement completed.

Between two rows the carrier applies whole step counts, each on a run of millimetres (a stair,
:func:`tpk_opt.config.carrier.stairs`). The refinement by midpoints
(:func:`tpk_opt.tables.refine.refine`) judges one point of each interval; ``tpk-opt check``
bounds the carrier's path at every millimetre. Near the overload limit the two part: a row a
hundredth of a g under the limit whose neighbouring stair is one step more open (the rounding, half
a step) at a depth where the peak is higher can be over the limit at the stair's end, 1 mm past a
midpoint that passes (an 8 kg vehicle at 90 g: 90.001 g 60 mm from a row at 89.988 g).

:func:`judge_depth_stairs` judges the overload at both ends of every stair between two rows, on the
design path, from the nearer row's setting moved to the stair's end. No monotonicity is assumed
to skip a stair; an interval is skipped only where the most open step count it applies is within the
builder's margin at its two rows and at its midpoint (where that bound could be wrong the gate
still judges every millimetre). A stair end fails where the design path is over the builder's margin
and the adaptive launch (the gate's) is over the limit less
:data:`~tpk_opt.core.status.INTERPOLATION_MARGIN_G` or does not leave the tube.

:func:`refine_depths` repeats the refinement by midpoints and this judgement, each failing stair end
becoming a row (its own best setting there: a row at the depth where the carrier was more open
than safe), until nothing fails, for at most :data:`MAX_STAIR_ROUNDS` rounds and
:data:`STAIR_ROWS_PER_ROW` rows per requested row (where it stops at a cap with stair ends failing or
rows not judged again it says so, :mod:`tpk_opt.tables.stop_policy`). Robust tables are not judged so (their rows carry
the tolerance box's margin; the gate judges their path at every corner).
"""
from tpk_opt.config.carrier import depth_mm, midpoint, mm_to_m, stairs
from tpk_opt.core.status import Status, safe_limit_g
from tpk_opt.tables.adaptive_launches import is_slow
from tpk_opt.tables.refine import adaptive_peak_over, refine, setting_at_depth, solve_columns
from tpk_opt.tables.rows import evaluate
from tpk_opt.tables.stop_policy import StopPolicy, depths_m

#: Rounds of refinement by midpoints and judgement of the stairs at most.
MAX_STAIR_ROUNDS = 6
#: Rows inserted at failing stair ends at most: this many per requested row, at least :data:`MIN_STAIR_ROWS`.
STAIR_ROWS_PER_ROW = 2
MIN_STAIR_ROWS = 12
#: Failing stair ends of one interval made rows in one round at most (the worst first).
STAIR_ROWS_PER_INTERVAL = 4
#: Rows of these statuses bound no stair a row could make pass (nothing exits, nothing settled, every
#: step count that exits is over the limit, or the carrier does not fire next to them).
_UNJUDGED = (Status.SOLVER_FAILED, Status.NO_EXIT, Status.CLOSURE_LIMITED, Status.NO_SAFE_SETTING)


def _intervals(columns, j):
    """The intervals of variant ``j`` whose stairs a row could make pass: ``(a, b, end_a, end_b)``, the
    depths [m] and the ``(setting, row)`` of the two rows, at least 2 mm apart (a millimetre between)."""
    depths = sorted(columns)
    out = []
    for a, b in zip(depths, depths[1:]):
        (s_a, row_a), (s_b, row_b) = columns[a][j], columns[b][j]
        if depth_mm(b) - depth_mm(a) < 2 or {row_a["status"], row_b["status"]} & set(_UNJUDGED):
            continue
        out.append((a, b, (s_a, row_a), (s_b, row_b)))
    return out


def _launches(la, jobs):
    """Design-path launches of ``jobs`` ``[(depth [m], steps, (setting, row))]`` from the row's setting
    moved to the depth (the fine grid where the row is slow)."""
    settings = [setting_at_depth(la, setting, d) for d, _, (setting, _) in jobs]
    return settings, evaluate(la, settings, [k for _, k, _ in jobs],
                              fine=[is_slow(row, la.target_speed_mps) for *_, (_, row) in jobs])


def judge_depth_stairs(variants, columns, memo=None):
    """The failing stair ends between rows: ``{(a, b): [depth [m], ...]}``, worst first per interval.

    Parameters
    ----------
    variants : list of Launcher
        One per air temperature (one for a 1-D table).
    columns : dict
        ``{depth: [(setting, row) per variant]}``.
    memo : dict, optional
        Verdicts of intervals judged before (the caller keeps it for one table): an interval between
        the same two rows is not judged again.
    """
    memo = {} if memo is None else memo
    failing = {}
    for j, la in enumerate(variants):
        limit = safe_limit_g(la.max_overload_g)
        intervals = []
        for a, b, end_a, end_b in _intervals(columns, j):
            key = (la, a, b, end_a[1]["motor_steps"], end_b[1]["motor_steps"])
            if key not in memo:
                intervals.append((a, b, end_a, end_b))
            elif memo[key]:
                failing.setdefault((a, b), []).extend(memo[key])
        if not intervals:
            continue
        bound_jobs = []
        for a, b, end_a, end_b in intervals:
            k = min(end_a[1]["motor_steps"], end_b[1]["motor_steps"])  # the most open count applied
            m = mm_to_m(midpoint(depth_mm(a), depth_mm(b)))
            bound_jobs += [(a, k, end_a), (m, k, end_a), (b, k, end_b)]
        _, bounds = _launches(la, bound_jobs)
        jobs = []
        for i, (a, b, end_a, end_b) in enumerate(intervals):
            if all(shot is not None and shot.peak_overload_g <= limit for shot in bounds[3 * i:3 * i + 3]):
                continue
            d_a, d_b = depth_mm(a), depth_mm(b)
            for k, lo, hi in stairs(d_a, end_a[1]["motor_steps"], d_b, end_b[1]["motor_steps"]):
                for d in {max(lo, d_a + 1), min(hi, d_b - 1)}:
                    if d_a < d < d_b:
                        jobs.append(((a, b), mm_to_m(d), k, end_a if d - d_a <= d_b - d else end_b))
        settings, shots = _launches(la, [job[1:] for job in jobs])
        verdicts = {(a, b): [] for a, b, *_ in intervals}
        for (pair, d, k, _), setting, shot in zip(jobs, settings, shots):
            if (shot is None or shot.peak_overload_g > limit) and adaptive_peak_over(la, setting, k):
                verdicts[pair].append((float("inf") if shot is None else shot.peak_overload_g - limit, d))
        for (a, b, end_a, end_b) in intervals:
            memo[la, a, b, end_a[1]["motor_steps"], end_b[1]["motor_steps"]] = verdicts[a, b]
            if verdicts[a, b]:
                failing.setdefault((a, b), []).extend(verdicts[a, b])
    return {pair: [d for _, d in sorted(found, key=lambda e: -e[0])] for pair, found in failing.items()}


def refine_depths(variants, columns, robust=False, progress=None, memo=None):
    """The 1-D refinement (:func:`~tpk_opt.tables.refine.refine`) and, for nominal tables, the
    judgement of the stairs' ends (:func:`judge_depth_stairs`), repeated until no stair end fails
    (see module docstring). Arguments as :func:`~tpk_opt.tables.refine.refine`; returns the
    inserted depths [m], sorted."""
    memo = {} if memo is None else memo
    inserted = refine(variants, columns, robust, progress, memo=memo)
    if robust:
        return inserted
    policy = StopPolicy("the judgement of the carrier's stairs", MAX_STAIR_ROUNDS, "round",
                        max(MIN_STAIR_ROWS, STAIR_ROWS_PER_ROW * (len(columns) - len(inserted))),
                        "rows at failing stairs")
    added, judged, new = [], {}, []
    for round_no in policy.rounds():
        failing = judge_depth_stairs(variants, columns, judged)
        ends = sorted(d for found in failing.values() for d in found)
        new = policy.admit(sorted({d for found in failing.values() for d in found[:STAIR_ROWS_PER_INTERVAL]}
                                  - set(columns)), len(added))
        if progress:
            progress(f"table: the carrier's stairs, round {round_no + 1}: {len(ends)} stair "
                     f"ends over the limit in {len(failing)} intervals; {len(new)} rows inserted")
        if not new:
            policy.at_nothing_to_insert(len(ends), "stair end(s) over the limit", depths_m(ends))
            break
        columns.update(solve_columns(variants, new, robust, memo))
        added += new
        inserted += refine(variants, columns, robust, progress, memo=memo)
    else:
        policy.at_rounds(len(new), "row(s) inserted in its last round not judged again", depths_m(new))
    return sorted(set(inserted) | set(added))
