"""A coarse-to-fine scan of a setting's whole step range, for the safe step count closest to the target.

Where the target is out of reach the exit speed need not be monotone in the opening (a slow launch
stalls on its stops and re-accelerates), so the neighbourhood of the continuous optimum is not
enough: :func:`stride_scan` evaluates every 64th step count, then every 8th and finally every step
count around each local best and across each change between safe and unsafe
(:data:`SCAN_STRIDES`), on the design path's batch launches (:mod:`tpk_opt.tables.rows`).

Far past what the launcher can serve the speed is jagged (every stall adds a local best), and most
of those ranges cannot hold a setting closer to the target than the best one already found. Given
the target, the scan skips a range where a bound on the speed rules that out (Piyavskii's bound
with a local slope, :func:`may_come_closer`; the range around the best itself is always scanned), so a
row far from the target costs about half the launches (tests compare the pruned scan's best with the
full scan's).
"""

from tpk_opt.core.status import SPEED_TOLERANCE_MPS, Status, safe_limit_g

#: Strides of the scan of every row that misses the target [steps], coarse to fine: each level
#: scans, at its stride, the ranges the previous level found promising.
SCAN_STRIDES = (64, 8, 1)
#: The strides of a row whose launch is fast (not :func:`~tpk_opt.tables.adaptive_launches.is_slow`: a
#: ``valve-limited`` row near the depth where the open valve just reaches the target): its speed is
#: smooth in the opening away from the closed end, so a level coarser than 64 steps finds the ranges
#: worth scanning at 64 (a third of the launches of the default launcher's ``valve-limited`` rows).
FAST_SCAN_STRIDES = (512,) + SCAN_STRIDES
#: The coarsest level has at least this many step counts (a motor of few steps is scanned finer).
SCAN_POINTS = 32
#: The scanned step counts nearest the target scanned around at the next stride too, local bests or
#: not (at 312 m the default launcher's speed peaks 0.12 m/s higher between two coarse samples than
#: at the best of them).
NEAR_BEST = 4
#: The local slope bound of a pruned scan is this times the steepest secant of the interval and its
#: two neighbours (the gate's search uses 2; the design path's slow launches are jagged, so more).
SLOPE_FACTOR = 3.0
#: A range is scanned further only where it may hold a setting closer to the target than the best
#: safe one found by more than this [m/s] (the gate judges rows to 0.1 m/s of its own best).
RESOLUTION_MPS = 0.005


def level_strides(top, strides=SCAN_STRIDES):
    """The strides of a scan of 0 ... ``top`` [steps], coarse to fine: ``strides``, none coarser than
    leaves :data:`SCAN_POINTS` step counts (a motor of few steps is scanned finer)."""
    return sorted({min(s, max(1, (top + 1) // SCAN_POINTS)) for s in strides}, reverse=True)


def stride_scan(evaluate_many, keys, top, include=None, target_mps=None, strides=SCAN_STRIDES):
    """``{key: {steps: (miss or None, shot)}}``: a coarse-to-fine scan of the step range 0 ... ``top``
    for each key, at the strides of :data:`SCAN_STRIDES` (each level around the previous level's local
    bests and safe/unsafe changes, :func:`_promising`; ``include``: ``{key: [steps]}`` added to the
    coarsest level); ``evaluate_many({key: [steps]})`` returns ``{key: {steps: (miss or None where
    unsafe, shot)}}``. With ``target_mps`` [m/s] (``{key: speed}`` or one speed for all keys) a range
    is scanned further only where it may hold a safe setting closer to the target than the best one
    found (:func:`may_come_closer`); without it every promising range is. ``strides`` (one tuple, or
    ``{key: tuple}``) replaces :data:`SCAN_STRIDES`; keys of different strides are scanned level by
    level in the same batches."""
    plan = {i: level_strides(top, strides[i] if isinstance(strides, dict) else strides) for i in keys}
    scanned = {i: {} for i in keys}
    todo = {i: sorted(set(range(0, top + 1, plan[i][0])) | {top} | set((include or {}).get(i, ()))) for i in keys}
    for level in range(1, max(map(len, plan.values()), default=0) + 1):
        for i, found in evaluate_many(todo).items():
            scanned[i].update(found)
        todo = {i: [] for i in keys}  # a key whose levels are done rides along with nothing to evaluate
        for i in keys:
            if level < len(plan[i]):
                worth = _bound(scanned[i], target_mps[i] if isinstance(target_mps, dict) else target_mps)
                todo[i] = sorted({k for a, b in _promising(scanned[i]) if worth(a, b)
                                  for k in range(a, b + 1, plan[i][level])} - set(scanned[i]))
    return scanned


def may_come_closer(scanned, a, b, target_mps):
    """Whether a step count in ``[a, b]`` may exit closer to ``target_mps`` [m/s] than the best safe
    one of ``scanned`` (``{steps: (miss or None, shot)}``) by more than :data:`RESOLUTION_MPS`.

    Between two neighbouring scanned step counts the speed lies within their mean plus or minus
    ``L h / 2`` (``h`` their distance, ``L`` :data:`SLOPE_FACTOR` times the steepest secant slope of
    the interval and its two neighbours; a step count that does not exit counts as 0 m/s, the speed a
    launch tends to as it only just fails to leave): a range none of whose intervals can come within
    the best miss less the resolution holds no better setting, safe or not. The range that holds the
    best itself may (its neighbours decide the row's status, :func:`status_of`)."""
    return _bound(scanned, target_mps)(a, b)


def _bound(scanned, target_mps):
    """``(a, b) -> bool``: :func:`may_come_closer` for every range of one scan, the intervals that may
    come closer found once (every range may where ``target_mps`` is ``None`` or nothing is safe)."""
    safe = [(m, k) for k, (m, _) in scanned.items() if m is not None]
    if target_mps is None or not safe:
        return lambda a, b: True
    best, best_steps = min(safe)
    beat = best - RESOLUTION_MPS
    keys = sorted(scanned)
    speed = [0.0 if scanned[k][1] is None else scanned[k][1].exit_speed_mps for k in keys]
    slopes = [abs(speed[j + 1] - speed[j]) / (keys[j + 1] - keys[j]) for j in range(len(keys) - 1)]
    closer = []  # the intervals between neighbouring scanned step counts that may come closer
    for j in range(len(keys) - 1):
        spread = 0.5 * SLOPE_FACTOR * max(slopes[max(j - 1, 0):j + 2]) * (keys[j + 1] - keys[j])
        mid = 0.5 * (speed[j] + speed[j + 1])
        lo, hi = mid - spread, mid + spread
        if (0.0 if lo <= target_mps <= hi else min(abs(lo - target_mps), abs(hi - target_mps))) < beat:
            closer.append((keys[j], keys[j + 1]))
    return lambda a, b: a <= best_steps <= b or any(left < b and right > a for left, right in closer)


def miss_mps(shot, target_mps, limit_g):
    """A shot's distance from the target [m/s], ``None`` where it does not exit or is over the limit."""
    if shot is None or shot.peak_overload_g > safe_limit_g(limit_g):
        return None
    return abs(shot.exit_speed_mps - target_mps)


def status_of(miss, shot, target_mps, steps, scanned):
    """The status of the best safe setting of a scan: ``steps`` with ``shot`` (``miss`` from the
    target); ``quantisation-limited`` where it or a safe neighbouring step count reaches the target,
    ``overload-limited`` where one step more open exits over the limit (``scanned``:
    ``{steps: (miss or None, shot)}``)."""
    if miss <= SPEED_TOLERANCE_MPS:
        return Status.OK
    more_open = scanned.get(steps - 1, (None, None))
    if shot.exit_speed_mps >= target_mps or any(
            miss is not None and other.exit_speed_mps >= target_mps
            for miss, other in (scanned.get(k, (None, None)) for k in (steps - 1, steps + 1))):
        return Status.QUANTISATION_LIMITED  # the target lies between this step count and a safe neighbour
    return Status.OVERLOAD_LIMITED if steps > 0 and more_open[1] is not None and more_open[0] is None else (
        Status.SPEED_LIMITED)


def _promising(scanned):
    """Step ranges to scan step by step: around every local best of the coarse scan and across every
    change between safe and unsafe (where the best safe setting sits when the overload binds), and around
    the :data:`NEAR_BEST` step counts nearest the target."""
    keys = sorted(scanned)
    miss = [scanned[k][0] for k in keys]  # None where unsafe
    out = []
    for j, k in enumerate(keys):
        left, right = (miss[j - 1] if j else None), (miss[j + 1] if j + 1 < len(keys) else None)
        if miss[j] is not None and all(m is None or miss[j] <= m for m in (left, right)):
            out.append((keys[max(j - 1, 0)], keys[min(j + 1, len(keys) - 1)]))  # a local best
        if j + 1 < len(keys) and (miss[j] is None) != (right is None):
            out.append((k, keys[j + 1]))  # the overload crosses the limit here
    nearest = sorted((m, j) for j, m in enumerate(miss) if m is not None)[:NEAR_BEST]
    # a jagged speed (a launch that stalls and re-accelerates) can peak between samples
    out += [(keys[max(j - 1, 0)], keys[min(j + 1, len(keys) - 1)]) for _, j in nearest]
    return out
