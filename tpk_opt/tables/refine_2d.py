"""Refinement of a 2-D table (depth x air temperature) that keeps its grid rectangular.

The carrier interpolates a 2-D table bilinearly in whole millimetres and tenths of a kelvin
(:func:`tpk_opt.config.carrier.carrier_steps_2d`; along a column or a row it is
:func:`~tpk_opt.config.carrier.carrier_steps`). Between the rows of one air temperature the
depth refinement (:func:`tpk_opt.tables.refine.refine`) already inserts depths, at every
temperature. Between two temperature columns the carrier can still miss: the saturation depth
(the open valve just at the target) moves with the temperature, so a cell that holds it at one
side does not at the other. :func:`refine_2d` repeats, until nothing fails or :data:`MAX_ROUNDS`:

1. the depth refinement of every column;
2. the judgement of every cell's centre and of every row depth's point halfway between two
   temperature columns, at the steps the carrier applies there: each is solved as a row of its
   own (the best setting at its depth and temperature) and evaluated like a depth midpoint (over
   the limit, or missing the target or the best speed by more than the tolerance, fails);
   and (nominal tables) the judgement of both ends of every stair of the carrier's staircase along
   each row depth between two columns (:func:`judge_temperature_runs`), which ``tpk-opt check``
   bounds along its whole length;
3. a failing cell centre inserts its depth (a row at every temperature), or its temperature when
   the cell is already :data:`~tpk_opt.tables.refine.MIN_INTERVAL_M` deep; a failing point
   between columns inserts its temperature (a row at every depth), down to
   :data:`MIN_TEMPERATURE_INTERVAL_K`, at most :data:`MAX_INSERTED_TEMPERATURES` temperatures; where
   it stops at a cap with points failing or insertions not judged again it says so
   (:mod:`tpk_opt.tables.stop_policy`).

Rows at the overload limit: one motor step moves the peak by about 0.018 g near a 45 g limit, more
than the builder's margin at its rows (:data:`~tpk_opt.core.status.OVERLOAD_MARGIN_G`), so the
carrier's rounding can put a point between columns one step more open than that point's own best,
and no inserted column removes the rounding (a refinement that insisted on the margin there inserted
columns and depths until its caps). A point between columns over the margin on the design path
therefore passes when its interpolation before rounding is within the margin and its adaptive
launch (the gate's) is under the limit by :data:`~tpk_opt.core.status.INTERPOLATION_MARGIN_G`; the
stairs' ends are judged against the same limit.
"""

from tpk_opt.config.carrier import (
    DK_PER_K,
    carrier_steps,
    carrier_steps_2d,
    depth_mm,
    dk_to_k,
    midpoint,
    mm_to_m,
    stairs,
    temperature_dk,
)
from tpk_opt.core.status import Status, safe_limit_g
from tpk_opt.tables.adaptive_launches import is_slow
from tpk_opt.tables.confirm import no_exit_point_fails
from tpk_opt.tables.refine import (
    MIN_INTERVAL_M,
    REFINE_SPEED_TOL_MPS,
    adaptive_peak_over,
    interpolated_point_fails,
    setting_at_depth,
    solve_columns,
)
from tpk_opt.tables.refine_stairs import refine_depths
from tpk_opt.tables.rows import evaluate
from tpk_opt.tables.stop_policy import StopPolicy

#: Rounds of depth refinement and judgement of the points between columns at most.
MAX_ROUNDS = 6
#: Temperature columns closer than this are not split further [K].
MIN_TEMPERATURE_INTERVAL_K = 0.2
#: Temperature columns inserted at most (each is a row at every depth).
MAX_INSERTED_TEMPERATURES = 12


def _between_columns(depths, temps, columns):
    """The points between temperature columns: ``(kind, depth [m], temperature [K], steps, corners,
    exact)`` for every cell centre and every row depth's point halfway between two columns
    (``corners`` the ``(setting, row)`` of the rows the carrier interpolates there, ``exact`` its
    interpolation before rounding to ``steps``)."""
    out = []
    t_dk = [temperature_dk(t) for t in temps]
    for j in range(len(temps) - 1):
        mid_t = midpoint(t_dk[j], t_dk[j + 1])
        if mid_t in (t_dk[j], t_dk[j + 1]):
            continue  # columns a tenth of a kelvin apart leave no temperature between
        for i, d in enumerate(depths):
            a, b = columns[d][j], columns[d][j + 1]
            ends = (mid_t, t_dk[j], a[1]["motor_steps"], t_dk[j + 1], b[1]["motor_steps"])
            out.append(("temperature", d, dk_to_k(mid_t), carrier_steps(*ends), (a, b),
                        carrier_steps(*ends, rounded=False)))
            if i + 1 == len(depths) or depth_mm(depths[i + 1]) - depth_mm(d) < 2:
                continue
            e = depths[i + 1]
            c, f = columns[e][j], columns[e][j + 1]
            mid_d = midpoint(depth_mm(d), depth_mm(e))
            cell = (mid_d, mid_t, depth_mm(d), depth_mm(e), t_dk[j], t_dk[j + 1],
                    *(x[1]["motor_steps"] for x in (a, b, c, f)))
            out.append(("cell", mm_to_m(mid_d), dk_to_k(mid_t), carrier_steps_2d(*cell), (a, b, c, f),
                        carrier_steps_2d(*cell, rounded=False)))
    return out


def judge_between_columns(at_temperature, depths, temps, columns, robust, tol=REFINE_SPEED_TOL_MPS, memo=None):
    """The failing points between temperature columns: ``[(kind, depth [m], temperature [K])]``.

    ``at_temperature(t)`` is the launcher at air temperature ``t`` [K]. A point whose corner rows
    are all ``ok`` claims the target and is judged against it (launched from a corner's setting at
    its own depth and temperature); any other is judged against its own best setting, solved."""
    points = _between_columns(depths, temps, columns)
    bad = []
    for t in sorted({p[2] for p in points}):
        group = [p for p in points if p[2] == t]
        la = at_temperature(t)
        claims = [p for p in group if all(c[1]["status"] == Status.OK for c in p[4])]
        judged = [p for p in group if p not in claims]
        best = solve_columns([la], sorted({p[1] for p in judged}), robust, memo)
        no_exit = [p for p in judged if best[p[1]][0][1]["status"] == Status.NO_EXIT]
        bad += [p[:3] for p in no_exit if no_exit_point_fails(la, *best[p[1]][0], p[3])]
        jobs = [(p, *best[p[1]][0], False) for p in judged
                if best[p[1]][0][1]["status"] not in (Status.SOLVER_FAILED, Status.NO_EXIT)]
        # a corner's setting moved to the point (its launch time a start)
        jobs += [(p, setting_at_depth(la, p[4][0][0], p[1]), {"status": Status.OK}, True)
                 for p in claims]
        shots = evaluate(la, [s for _, s, _, _ in jobs], [p[3] for p, *_ in jobs],
                         fine=[is_slow(row, la.target_speed_mps) for _, _, row, _ in jobs])
        for (p, setting, row, claims_target), shot in zip(jobs, shots):
            if interpolated_point_fails(la, setting, row, p[3], shot, robust, claims_target, tol, p[5]):
                bad.append(p[:3])
    return bad


def carrier_runs(t_a, steps_a, t_b, steps_b):
    """``[(t, steps)]``: the first and the last temperature [0.1 K] of every run of equal steps the
    carrier applies strictly between two columns at ``t_a`` and ``t_b`` (its staircase along a row
    depth, :func:`~tpk_opt.config.carrier.stairs`), where its rounding puts it furthest from
    its interpolation on either side of the run."""
    inner = [(k, max(lo, t_a + 1), min(hi, t_b - 1)) for k, lo, hi in stairs(t_a, steps_a, t_b, steps_b)]
    return sorted({(t, k) for k, lo, hi in inner if lo <= hi for t in (lo, hi)})


def judge_temperature_runs(at_temperature, depths, temps, columns):
    """The failing points along the air temperature at the row depths: ``[("run", depth [m], temperature [K])]``.

    ``tpk-opt check`` bounds the peak overload (and between two ``ok`` columns the speed's miss) along
    the whole staircase the carrier applies between two columns at a row depth; the midpoint alone
    can pass where a stair's end is over the limit. This judges the overload there (the speed only
    at the midpoint, :func:`judge_between_columns`). At a fixed
    setting the peak rises with the air temperature and with the opening (docs/gate.md), so the
    segment's most open step count at its warmer column bounds every stair from above: a segment
    whose bound is within the builder's margin passes. On any other segment every stair's two ends
    (:func:`carrier_runs`) are launched on the design path from the colder column's setting at their
    own temperature, and one fails over the limit (by its adaptive launch, against the limit less
    :data:`~tpk_opt.core.status.INTERPOLATION_MARGIN_G`, where the design path is over the margin)
    or without an exit. Of each pair of columns the failing point nearest its middle is returned
    (one temperature to insert per pair and round), of those at least
    :data:`MIN_TEMPERATURE_INTERVAL_K` from both columns. Rows that do not exit or failed are the
    midpoints' to judge (:func:`judge_between_columns`)."""
    t_dk = [temperature_dk(t) for t in temps]
    base = at_temperature(temps[0])  # launches at another temperature: its air temperature is a row's parameter
    launchers = {}

    def moved(setting, d, t):
        if t not in launchers:
            launchers[t] = at_temperature(dk_to_k(t))
        return setting_at_depth(launchers[t], setting, d)

    segments = []
    for j in range(len(temps) - 1):
        for d in depths:
            (setting, row_a), (_, row_b) = columns[d][j], columns[d][j + 1]
            if {row_a["status"], row_b["status"]} & {Status.SOLVER_FAILED, Status.NO_EXIT, Status.CLOSURE_LIMITED,
                                                     Status.NO_SAFE_SETTING}:
                continue  # no row could make these pass here (the midpoints' judgement excuses them too)
            slow = is_slow(row_a, setting.target_speed_mps) or is_slow(row_b, setting.target_speed_mps)
            segments.append((j, d, setting, row_a["motor_steps"], row_b["motor_steps"], slow))
    bounds = evaluate(base, [moved(g[2], g[1], t_dk[g[0] + 1]) for g in segments],
                      [min(g[3], g[4]) for g in segments], fine=[g[5] for g in segments])
    jobs = [(j, d, t, k, moved(setting, d, t), slow)
            for (j, d, setting, s_a, s_b, slow), bound in zip(segments, bounds)
            if bound is None or bound.peak_overload_g > safe_limit_g(setting.max_overload_g)
            for t, k in carrier_runs(t_dk[j], s_a, t_dk[j + 1], s_b)]
    shots = evaluate(base, [job[4] for job in jobs], [job[3] for job in jobs], fine=[job[5] for job in jobs])
    failing = {}
    closest = round(DK_PER_K * MIN_TEMPERATURE_INTERVAL_K)  # a column inserted no closer to another [0.1 K]
    for (j, d, t, k, setting, _), shot in zip(jobs, shots):
        if min(t - t_dk[j], t_dk[j + 1] - t) < closest:
            continue
        if shot is None or (shot.peak_overload_g > safe_limit_g(setting.max_overload_g)
                            and adaptive_peak_over(base, setting, k)):
            failing.setdefault(j, []).append((d, t))
    return [("run", *min(((d, dk_to_k(t)) for d, t in points),
                         key=lambda p: abs(2 * DK_PER_K * p[1] - t_dk[j] - t_dk[j + 1])))
            for j, points in sorted(failing.items())]


def refine_2d(at_temperature, variants, temps, columns, robust=False, progress=None):
    """Refine a 2-D table until no point between rows or columns fails (see module docstring).

    Parameters
    ----------
    at_temperature : callable
        ``t [K] -> Launcher`` at that air temperature.
    variants, temps : list
        The launcher and its air temperature [K] per column, in temperature order (extended in place).
    columns : dict
        ``{depth: [(setting, row) per column]}`` (updated in place).
    robust : bool
    progress : callable, optional

    Returns
    -------
    (list of float, list of float)
        The inserted depths [m] and air temperatures [K], sorted.
    """
    policy = StopPolicy("the 2-D refinement", MAX_ROUNDS, "round", MAX_INSERTED_TEMPERATURES,
                        f"temperatures; columns {MIN_TEMPERATURE_INTERVAL_K:g} K and rows "
                        f"{depth_mm(MIN_INTERVAL_M)} mm apart at the finest")
    depths_in, temps_in, memo, new = [], [], {}, []
    for round_no in policy.rounds():
        depths_in += refine_depths(variants, columns, robust, progress, memo=memo)
        depths = sorted(columns)
        bad = judge_between_columns(at_temperature, depths, temps, columns, robust, memo=memo)
        if not robust:
            bad += judge_temperature_runs(at_temperature, depths, temps, columns)
        new_depths, new_temps = set(), set()
        for kind, d, t in bad:
            j = max(i for i, u in enumerate(temps) if u < t)
            split_t = temps[j + 1] - temps[j] >= 2 * MIN_TEMPERATURE_INTERVAL_K
            i = depths.index(max(x for x in depths if x < d)) if kind == "cell" else None
            if kind == "cell" and depth_mm(depths[i + 1]) - depth_mm(depths[i]) >= 2 * depth_mm(MIN_INTERVAL_M):
                new_depths.add(d)
            elif split_t:
                new_temps.add(t)
        new_temps = policy.admit(sorted(new_temps), len(temps_in))
        if progress:
            progress(f"table: between temperature columns, round {round_no + 1}: {len(bad)} points fail; "
                     f"{len(new_depths)} depths and {len(new_temps)} temperatures inserted")
        if not new_depths and not new_temps:
            policy.at_nothing_to_insert(len(bad), "point(s) between columns still failing", _points(bad))
            break
        for t in new_temps:
            la = at_temperature(t)
            solved = solve_columns([la], sorted(columns), robust, memo)
            j = sum(u < t for u in temps)
            variants.insert(j, la)
            temps.insert(j, t)
            for d in columns:
                columns[d].insert(j, solved[d][0])
        columns.update(solve_columns(variants, sorted(new_depths), robust, memo))
        depths_in += sorted(new_depths)
        temps_in += new_temps
        new = [f"{d:.3f} m" for d in sorted(new_depths)] + [f"{t:.1f} K" for t in new_temps]
    else:
        policy.at_rounds(len(new), "insertion(s) of its last round not judged again", new)
    return sorted(depths_in), sorted(temps_in)


def _points(points):
    """Points ``(kind, depth [m], temperature [K])`` between columns as a warning names them."""
    return [f"{d:.3f} m at {t:.1f} K" for _, d, t in sorted(points, key=lambda p: p[1:])]
