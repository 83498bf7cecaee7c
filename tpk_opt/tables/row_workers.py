"""Rows solved in worker processes while a table is built (``tpk-opt table --workers N``).

A table's rows are solved in batches: the requested depths, then each level of the refinement (the
midpoints it judges, the jumps it brackets). Inside :func:`building_with` every batch of two or
more depths of :func:`tpk_opt.tables.refine.solve_columns` is dealt out, every N-th depth to a
worker (the slow rows past the launcher's reach lie together: a worker gets some of them and some
fast ones), and solved in the worker processes of one pool that lives for the whole build: each worker
builds its shooters and solvers once (:func:`~tpk_opt.designpath.shooting.shooter_of` and the NLP's
caches are per process) and keeps them for every batch. A run is solved exactly as a batch of its
own, so a row's setting is the same as in one process but for the warm starts IPOPT takes from the
rows beside it in its batch (the last digits of the continuous optimum; the tests compare steps,
statuses and figures).
"""
import contextlib

from tpk_opt.core.workers import process_pool

#: The pool of the build in progress and its worker count (``None``: rows are solved here).
_POOL = [None]


@contextlib.contextmanager
def building_with(workers):
    """Solve the rows of the table built inside the block in ``workers`` processes (1: in this one)."""
    if workers <= 1 or _POOL[0] is not None:
        yield
        return
    with process_pool(workers) as pool:
        _POOL[0] = (pool, workers)
        try:
            yield
        finally:
            _POOL[0] = None


def solved_in_runs(solve, launcher, depths, robust):
    """``solve(launcher, depths, robust)`` (a module-level function returning one result per depth),
    on every N-th of ``depths`` in each of the N workers of :func:`building_with`, the results in
    order (here, in one batch, outside it or for a single depth)."""
    if _POOL[0] is None or len(depths) < 2:
        return solve(launcher, depths, robust)
    pool, workers = _POOL[0]
    count = min(workers, len(depths))
    runs = [list(depths[i::count]) for i in range(count)]  # every count-th depth: slow and fast rows mixed
    out = [None] * len(depths)
    for i, part in enumerate(pool.map(solve, [launcher] * count, runs, [robust] * count)):
        out[i::count] = part
    return out
