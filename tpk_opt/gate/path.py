"""The carrier's path between two rows, bounded at every millimetre: the default check's proof.

Between two neighbouring rows ``a`` and ``b`` (depths ``d_a < d_b`` in whole
millimetres) the carrier applies ``k(d)``, the rows' steps interpolated and
rounded half up (:func:`tpk_opt.config.carrier.carrier_steps`), at every whole
millimetre ``d``. The gate must know the peak overload ``n(d)`` and, where the
target is claimed (both rows ``ok``), the exit speed ``v(d)`` of that setting at
*every* millimetre, not only at the midpoint: a coarse motor, a light vehicle or
a launcher whose speed falls and climbs again with depth can break the limit or
miss the target between two points that pass.

**What is assumed, and how it is checked.** Nothing is assumed monotone: not in
the depth, not in the opening, not on a "fast branch". The bound is the one the
gate's search uses (:mod:`tpk_opt.gate.search`): Piyavskii's bound with a local
slope, :data:`tpk_opt.gate.search.SLOPE_FACTOR` times the steepest secant of an
interval and of its two neighbours, on the path's own figures ``n(d)`` and
``v(d)`` simulated at whole millimetres. The path is a staircase: ``k(d)`` moves
by whole steps, so besides its smooth part it jumps by the effect of one step.
That jump is measured for this table, at both rows of the interval and at its
midpoint (the launch one step away: :func:`step_effects`), and every bound of an
interval across which the steps change is widened by :data:`SLOPE_FACTOR` times
the larger of the two; an interval whose two ends share their step count holds
no jump. An interval whose bound could break the limit (or the speed tolerance)
is split at its middle, down to single millimetres, where every point is
simulated. Every millimetre simulated is judged in full, as a midpoint is.

A launch that does not leave the tube has no exit speed, and the speed is
discontinuous where the vehicle stops leaving: an interval with such an end is
never bounded in speed (it is split down to the boundary). Once a simulated
point of the interval breaks the overload limit (or, where the target is
claimed, misses it), that point fails the table and that figure needs no
further bound there. Where a row is not ``ok`` the speed is judged, against the
gate's own best safe setting, at the points simulated (the overload is bounded
at every millimetre all the same).

Cost: the default table's path needs about one point per 1-2 m where its rows
meet the target with room to spare, and single millimetres only near a limit.
"""
import math

from tpk_opt.config.carrier import carrier_steps, depth_mm, midpoint, mm_to_m
from tpk_opt.config.environment import depth_to_pressure_bar
from tpk_opt.core.errors import SolverError
from tpk_opt.core.status import PointKind
from tpk_opt.gate.search import SLOPE_FACTOR
from tpk_opt.gate.steps import claims_target, fire_withheld_between, point_spec, step_depths

#: The first samples of a path: its two rows and this many equal parts between them.
INITIAL_PARTS = 4
#: An interval across at most this many changes of the steps whose bound fails is split at every change
#: (both ends of every step count's run in it), not at its middle: between those ends the path has no
#: stairs, so its bound needs no step allowance (near a limit the allowance alone can fail a bound).
STAIRS_AT_ONCE = 8


class _Figures:
    """The path's figures at whole millimetres: ``n`` (peak overload [g], ``None`` where the valve is shut
    or the integrator cannot follow the launch) and ``v`` (exit speed [m/s], ``None`` where the vehicle
    does not leave the tube)."""

    def __init__(self, sim, sea, temp, steps_at):
        self.sim, self.sea, self.temp, self.steps_at = sim, sea, temp, steps_at
        self.n, self.v = {}, {}

    def pressure(self, d):
        return float(depth_to_pressure_bar(mm_to_m(d), *self.sea))

    def launch(self, d, steps):
        try:
            return self.sim.launch(self.pressure(d), steps, self.temp)
        except SolverError:  # the point itself is judged (and fails) in full; here it bounds nothing
            return None

    def add(self, d):
        if d not in self.n:
            res = self.launch(d, self.steps_at(d))
            self.n[d] = None if res is None else res.peak_overload_g
            self.v[d] = res.exit_speed_mps if res is not None and res.success else None
        return d


def step_effects(figures, d_a, d_b):
    """``(overload, speed)``: the largest change one whole step makes at the interval's two ends (one step
    more open, where the peak rises: the same launch for both intervals of a row) and at its midpoint
    (one step towards the deeper row's count) [g, m/s] (``inf`` where a launch there does not exit or
    cannot be followed; ``0`` where both rows have the same steps, so the path has no jump). The step's
    effect changes along the opening (a step moves the area more in some parts of the valve's travel than
    in others): three places, and the bound's factor over the largest."""
    mid = midpoint(d_a, d_b)
    s_a, s_mid, s_b = (figures.steps_at(d) for d in (d_a, mid, d_b))
    if s_a == s_b:
        return 0.0, 0.0
    toward = 1 if s_b > s_a else -1
    dn = dv = 0.0
    for d, k, step in ((d_a, s_a, -1 if s_a > 0 else 1), (mid, s_mid, toward if s_mid != s_b else -toward),
                       (d_b, s_b, -1 if s_b > 0 else 1)):
        here, there = figures.launch(d, k), figures.launch(d, k + step)
        if here is None or there is None:
            return math.inf, math.inf
        dn = max(dn, abs(there.peak_overload_g - here.peak_overload_g))
        dv = (max(dv, abs(there.exit_speed_mps - here.exit_speed_mps)) if here.success and there.success
              else math.inf)
    return dn, dv


def _range(values, keys, i, jump, secants):
    """Piyavskii's ``(low, high)`` of one figure on ``[keys[i], keys[i + 1]]`` (``None``: unknown there),
    with the local slope of the ``secants`` (indices of intervals: the interval and its neighbours),
    widened by ``jump`` (the path's stairs)."""
    if any(values[keys[j]] is None or values[keys[j + 1]] is None for j in secants):
        return None
    slope = SLOPE_FACTOR * max(abs(values[keys[j + 1]] - values[keys[j]]) / (keys[j + 1] - keys[j]) for j in secants)
    fa, fb = values[keys[i]], values[keys[i + 1]]
    spread = 0.5 * slope * (keys[i + 1] - keys[i]) + jump
    return 0.5 * (fa + fb) - spread, 0.5 * (fa + fb) + spread


def _secants(counts, i):
    """The intervals whose secants give interval ``i``'s local slope: it and its two neighbours, but for an
    interval inside one stair (one step count at both ends) only those inside the same stair: a secant
    across a change of steps holds the step's jump, which the allowance bounds, not the slope."""
    near = range(max(i - 1, 0), min(i + 2, len(counts) - 1))
    if counts[i] != counts[i + 1]:
        return list(near)
    return [j for j in near if counts[j] == counts[j + 1] == counts[i]]


def path_depths(sim, row_a, row_b, sea, speed_tol):
    """Every millimetre of ``(row_a, row_b)`` (exclusive) the gate simulates to bound the carrier's path.

    Parameters
    ----------
    sim : tpk_opt.gate.resimulator.Resimulator
        The gate's memoised adaptive launches (``launch``, ``n_max``, ``launcher.target_speed_mps``).
    row_a, row_b : dict
        Neighbouring rows (validated; ``depth_m`` whole millimetres, the same ``air_temperature_k`` in a
        2-D table's column).
    sea : tuple
        The environment of :func:`tpk_opt.config.environment.depth_to_pressure_bar`.
    speed_tol : float
        The speed tolerance where both rows claim the target [m/s].

    Returns
    -------
    list of int
        The interior depths [mm], sorted: with the rows they bound the peak overload at every millimetre
        of the interval under ``sim.n_max`` (and, between two ``ok`` rows, the exit speed within
        ``speed_tol`` of the target), unless a depth among them breaks it itself.
    """
    d_a, d_b = depth_mm(row_a["depth_m"]), depth_mm(row_b["depth_m"])
    s_a, s_b = row_a["motor_steps"], row_b["motor_steps"]

    def steps_at(d):
        return carrier_steps(d, d_a, s_a, d_b, s_b)

    return column_path_depths(sim, sea, row_a.get("air_temperature_k"), d_a, d_b, steps_at,
                              lambda: step_depths(row_a, row_b), claims_target([row_a, row_b]), speed_tol)


def column_path_depths(sim, sea, temp, d_a, d_b, steps_at, runs, target_claimed, speed_tol):
    """The millimetres of ``(d_a, d_b)`` (exclusive) that bound a path of the carrier along the depth at one
    air temperature: between two rows (:func:`path_depths`), or along a column inside a cell of a 2-D
    table (:mod:`tpk_opt.gate.cells`).

    Parameters
    ----------
    sim, sea, speed_tol
        As :func:`path_depths`.
    temp : float or None
        The air temperature of the path [K] (``None`` in a 1-D table).
    d_a, d_b : int
        The path's two ends [mm] (simulated and judged by the caller).
    steps_at : callable
        ``steps_at(d)``: the motor steps the carrier applies at ``d`` [mm]: monotone in ``d``.
    runs : callable
        ``runs()``: every ``(steps, first, last)`` run of the carrier's staircase on ``[d_a, d_b]``
        (called at most once, where a bound first needs the stairs' ends).
    target_claimed : bool
        Whether the path claims the target (its speed is bounded within ``speed_tol`` of it).

    Returns
    -------
    list of int
        The interior depths [mm], sorted (:func:`path_depths`).
    """
    if d_b - d_a < 2:
        return []
    f = _Figures(sim, sea, temp, steps_at)
    jump_n, jump_v = step_effects(f, d_a, d_b)
    v_t, n_max = sim.launcher.target_speed_mps, sim.n_max
    for i in range(INITIAL_PARTS + 1):
        f.add(d_a + (d_b - d_a) * i // INITIAL_PARTS)
    f.add(midpoint(d_a, d_b))  # the midpoint is one of the first samples

    def broken():
        over = any(n is not None and n > n_max for n in f.n.values())
        missed = not target_claimed or any(v is None or abs(v - v_t) > speed_tol for v in f.v.values())
        return over, missed

    ends = {}  # every step count's run of millimetres in the interval, found when first needed

    def stair_ends(a, b):
        if not ends:
            ends.update((k, (lo, hi)) for k, lo, hi in runs())
        ks = sorted((steps_at(a), steps_at(b)))  # a count the rule skips (more than a step a millimetre) has no run
        return [d for k in range(ks[0], ks[1] + 1) for d in ends.get(k, ()) if a < d < b]

    while True:
        over, missed = broken()
        keys = sorted(f.n)
        counts = [steps_at(d) for d in keys]
        split = []
        for i, (a, b) in enumerate(zip(keys, keys[1:])):
            if b - a < 2:
                continue
            stairs, secants = abs(counts[i] - counts[i + 1]), _secants(counts, i)
            n = None if over else _range(f.n, keys, i, SLOPE_FACTOR * jump_n if stairs else 0.0, secants)
            v = None if missed else _range(f.v, keys, i, SLOPE_FACTOR * jump_v if stairs else 0.0, secants)
            if (not over and (n is None or not n[1] <= n_max)) or (
                    not missed and (v is None or not v_t - speed_tol <= v[0] <= v[1] <= v_t + speed_tol)):
                split += stair_ends(a, b) if 0 < stairs <= STAIRS_AT_ONCE else [(a + b) // 2]
        if not split:
            return [d for d in keys if d_a < d < d_b]
        for d in split:
            f.add(d)


def path_points(sim, rows, sea, speed_tol):
    """The points of a 1-D table (or of one column of a 2-D table) in depth order: every row, and between
    neighbouring rows the midpoint and the depths of :func:`path_depths` (point dicts of
    :func:`tpk_opt.gate.steps.point_spec`, kinds ``row``, ``midpoint`` and ``path``)."""
    todo = []
    for i, row in enumerate(rows):
        temp = row.get("air_temperature_k")
        todo.append(point_spec(PointKind.ROW, row["depth_m"], temp, row["motor_steps"], [row], sea, row))
        if i + 1 == len(rows):
            break
        a, b = row, rows[i + 1]
        d_a, d_b = depth_mm(a["depth_m"]), depth_mm(b["depth_m"])
        mid = midpoint(d_a, d_b)
        if fire_withheld_between([a, b]):  # the carrier does not fire in between: nothing to judge or simulate
            continue
        target_claimed = claims_target([a, b])
        for d in path_depths(sim, a, b, sea, speed_tol):
            steps = carrier_steps(d, d_a, a["motor_steps"], d_b, b["motor_steps"])
            kind = PointKind.MIDPOINT if d == mid else PointKind.PATH
            todo.append(point_spec(kind, mm_to_m(d), temp, steps, [a, b], sea, judge_speed=target_claimed or d == mid))
    return todo
