"""The gate's own search for the best safe setting at an operating point, and its bounds.

The gate does not believe a row's status: wherever a point is off the target by
more than the speed tolerance, it looks for a safe whole step count that comes
closer (:func:`best_safe_setting`), over the whole step range, without assuming
that the overload or the speed is monotone in the opening.

Method: a branch and bound on the whole step counts ``0 ... top`` (the most
closed step that still opens), on the adaptive simulation's figures. It starts
from :data:`INITIAL_SAMPLES` step counts spread evenly over the range (and the
point's own steps), then repeatedly splits every interval between two simulated
step counts that may still hold a better safe setting, until none may. An
interval ``[a, b]`` may hold one unless the bounds

    ``f(k) <= (f(a) + f(b)) / 2 + L (b - a) / 2``  and
    ``f(k) >= (f(a) + f(b)) / 2 - L (b - a) / 2``

(any function of slope at most ``L`` on ``[a, b]``; Piyavskii's bound) rule it
out: the peak overload is over the limit everywhere on it, or the exit speed is
nowhere closer to the target than the best found, less the resolution. With the
tolerance box (robust tables) the bound on the worst-case overload rules out
intervals too, and a step count is safe only when every corner is.

``L`` is local: :data:`SLOPE_FACTOR` times the steepest secant slope of the
interval and its two neighbours. A step count that does not exit has no exit
speed, and the speed is not continuous at the no-exit boundary (a launch that
stalls half way up the tube, opened a little more, leaves at several m/s): an
interval between two counts that do not exit is bounded by the launch's travel
ratio instead (its largest travel over the stroke, 1 when it leaves) and stays
open while the bound reaches 1; an interval with one end exiting and the other
not is bounded by its exiting end's speed alone and, while it may hold a closer
setting, bisected down to the boundary. The figures are smooth in the opening
(the area is smooth in the steps, the launch smooth in the area) on either side
of that boundary, so between two samples no closer than the
neighbouring ones the slope exceeds that steepest secant by less than the
factor; the tests compare the search with a scan of every step count on the
default and on fuzzed launchers. Intervals shrink to single steps where the
bounds cannot decide, so the search ends with every undecided step simulated
or ruled out. Its cost is a few dozen launches per judged point (about 8 ms
each); points on the target need no search.

:func:`bounded_points` applies the same bound along a row of a 2-D table, in
the air temperature, to bound the carrier's interpolation between columns.
"""
import math
from dataclasses import dataclass

from tpk_opt.core.errors import SolverError

#: Step counts simulated before the bounds take over.
INITIAL_SAMPLES = 17
#: Local slope bound = this times the steepest neighbouring secant slope. A safety margin over the
#: secants: on every launcher tested (tests/gate/test_gate_claims.py, the mutation run of
#: tools/mutate_gate.py) a factor of 1 already finds the best setting, 0.5 does not; 2 covers
#: figures whose slope grows between samples up to twice the neighbouring secant's.
SLOPE_FACTOR = 2.0
#: A setting counts as closer to the target only by more than this [m/s].
RESOLUTION_MPS = 0.005
#: Launches at most per search (never reached on the tested launchers: about 20-120 are used);
#: a search that reaches it says so (``exhausted``), and the gate reports the point.
MAX_EVALUATIONS = 2000


@dataclass
class BestSetting:
    """The best safe setting the gate found at one operating point.

    ``steps``/``exit_speed_mps``/``peak_overload_g``/``miss_mps`` (``|v - v_t|``)
    describe it, ``None`` when no safe step count was found that beats the
    threshold the search was given (with the tolerance box: the first one
    found that beats it); ``evaluations`` counts distinct step counts
    simulated; ``exhausted`` says the search stopped at :data:`MAX_EVALUATIONS`.
    """

    steps: int | None
    exit_speed_mps: float | None
    peak_overload_g: float | None
    miss_mps: float | None
    evaluations: int
    exhausted: bool = False

    def describe(self):
        if self.steps is None:
            return "no safe setting closer to the target"
        return (f"{self.steps} steps, {self.exit_speed_mps:.4f} m/s at {self.peak_overload_g:.3f} g "
                f"({self.miss_mps:.4f} m/s from the target)")


def _value(x):
    return x if x is not None and math.isfinite(x) else math.nan


class _Samples:
    """Simulated step counts of one point: nominal speed and overload, worst-case overload (robust)."""

    def __init__(self, sim, pressure, temp):
        self.sim, self.pressure, self.temp = sim, pressure, temp
        self.v, self.n, self.w, self.x = {}, {}, {}, {}

    def add(self, k):
        if k not in self.v:
            try:
                res = self.sim.launch(self.pressure, k, self.temp)
            except SolverError:  # a launch the integrator cannot follow: unknown, never a safe setting
                self.v[k], self.n[k], self.w[k], self.x[k] = 0.0, math.nan, math.inf, math.nan
                return k
            exits = res is not None and res.success
            self.v[k] = res.exit_speed_mps if exits else 0.0
            self.n[k] = _value(None if res is None else res.peak_overload_g)
            self.x[k] = 0.0 if res is None else _value(res.travel_ratio)
            if not exits:
                self.w[k] = math.inf
        return k

    def exits(self, k):
        return self.x[k] >= 1.0  # NaN (unknown) compares false

    def safe(self, k):
        """Nominally under the limit and out of the tube, and (robust) at every corner."""
        if not (self.v[k] > 0 and self.n[k] <= self.sim.n_max):
            return False
        if self.sim.robust:
            self.worst(k)
            return self.w[k] <= self.sim.n_max
        return True

    def worst(self, k):
        if k not in self.w:
            self.w[k] = self.sim.worst(self.pressure, k, self.temp)[0]
        return self.w[k]


def _slopes(keys, values):
    """Secant slopes ``|f(k_i+1) - f(k_i)| / (k_i+1 - k_i)`` (NaN where a value is unknown)."""
    return [abs(values[b] - values[a]) / (b - a) for a, b in zip(keys, keys[1:])]


def _local(slopes, i):
    near = [s for s in slopes[max(i - 1, 0):i + 2] if not math.isnan(s)]
    if len(near) < len(slopes[max(i - 1, 0):i + 2]):
        return math.inf  # an unknown value nearby: nothing is ruled out
    return SLOPE_FACTOR * max(near)


def _range(fa, fb, lip, h):
    mid, spread = 0.5 * (fa + fb), 0.5 * lip * h
    return mid - spread, mid + spread


def _miss_bound(v_lo, v_hi, v_t):
    """The smallest ``|v - v_t|`` for a speed anywhere in ``[v_lo, v_hi]``."""
    return 0.0 if v_lo <= v_t <= v_hi else min(abs(v_lo - v_t), abs(v_hi - v_t))


def best_safe_setting(sim, pressure, temp, beat_mps, start_steps=()):
    """The safe step count closest to the target, if one beats ``beat_mps``.

    Parameters
    ----------
    sim : tpk_opt.gate.check.Resimulator
        The gate's memoised adaptive launches (``launch``, ``worst``, ``n_max``,
        ``robust``, ``top``, ``launcher.target_speed_mps``).
    pressure : float
        Outboard pressure [bar].
    temp : float or None
        Air temperature of a 2-D table's point [K].
    beat_mps : float
        Only settings closer to the target than this [m/s] are of interest (a
        point judged against the best setting: its own miss less the tolerance).
    start_steps : iterable of int
        Step counts to include in the first samples (the point's own steps).

    Returns
    -------
    BestSetting
        The closest safe setting found with ``miss_mps < beat_mps``, or one
        with ``steps=None`` when the search proves there is none.
    """
    v_t = sim.launcher.target_speed_mps
    s = _Samples(sim, pressure, temp)
    top = sim.top
    for k in {round(i * top / (INITIAL_SAMPLES - 1)) for i in range(INITIAL_SAMPLES)} | set(start_steps):
        if 0 <= k <= top:
            s.add(k)
    best = None
    beat = beat_mps

    def consider(k):
        nonlocal best, beat
        miss = abs(s.v[k] - v_t)
        if miss < beat and s.safe(k):
            # a better setting proves the point wrong; nominally the search goes on to the best one,
            # with the tolerance box (48 launches a step count) the first one found is named
            best, beat = k, (-math.inf if sim.robust else miss - RESOLUTION_MPS)

    for k in sorted(s.v):
        consider(k)
    while len(s.v) < MAX_EVALUATIONS:
        keys = sorted(s.v)
        open_intervals = _open_intervals(s, keys, v_t, beat)
        if not open_intervals:
            break
        for _, a, b in open_intervals[:max(MAX_EVALUATIONS - len(s.v), 0)]:
            consider(s.add((a + b) // 2))
    else:
        return _result(s, best, v_t, exhausted=bool(_open_intervals(s, sorted(s.v), v_t, beat)))
    return _result(s, best, v_t)


def _open_intervals(s, keys, v_t, beat):
    """``(bound, a, b)`` of every interval that may hold a safe setting closer than ``beat``, best first."""
    sv, sn, sx = _slopes(keys, s.v), _slopes(keys, s.n), _slopes(keys, s.x)
    robust = s.sim.robust
    out = []
    for i, (a, b) in enumerate(zip(keys, keys[1:])):
        h = b - a
        if h < 2:
            continue
        n_lo, _ = _range(s.n[a], s.n[b], _local(sn, i), h)
        if n_lo > s.sim.n_max:  # NaN compares false: an unknown overload rules nothing out
            continue
        exits = s.exits(a), s.exits(b)
        if not any(exits):  # nothing exits at either end: open only if the travel may reach the stroke inside
            if _range(s.x[a], s.x[b], _local(sx, i), h)[1] < 1.0:  # NaN compares false: unknown stays open
                continue
            out.append((0.0, a, b))
            continue
        if all(exits):
            v_lo, v_hi = _range(s.v[a], s.v[b], _local(sv, i), h)
        else:  # the exit boundary inside: the exiting end's speed, bounded from that end alone
            e = a if exits[0] else b
            spread = _local(sv, i) * h
            v_lo, v_hi = s.v[e] - spread, s.v[e] + spread
        bound = _miss_bound(v_lo, v_hi, v_t)
        if not bound < beat:
            continue
        if robust and all(s.v[k] > 0 and s.n[k] <= s.sim.n_max for k in (a, b)):  # both nominally safe
            w_a, w_b = s.worst(a), s.worst(b)
            if math.isfinite(w_a) and math.isfinite(w_b):
                lip = max(_local(sn, i), SLOPE_FACTOR * abs(w_b - w_a) / h)
                if _range(w_a, w_b, lip, h)[0] > s.sim.n_max:
                    continue
        out.append((bound, a, b))
    out.sort()
    return out


def _result(s, best, v_t, exhausted=False):
    if best is None:
        return BestSetting(None, None, None, None, len(s.v), exhausted)
    return BestSetting(best, s.v[best], s.n[best], abs(s.v[best] - v_t), len(s.v), exhausted)


def bounded_points(f, lo, hi, exceeds, initial=4):
    """The points of ``[lo, hi]`` (whole units) to judge so that ``f`` is bounded between them.

    ``f(x)`` returns a tuple of figures (``None`` where unknown) and
    ``exceeds(bounds)`` says whether a list of ``(low, high)`` bounds of those
    figures over an interval could break a limit. Starting from ``initial``
    equal parts of ``[lo, hi]``, every interval whose Piyavskii bounds (local
    slopes as in :func:`best_safe_setting`) could break it is split, down to
    single units. Returns the sorted interior points simulated.
    """
    values = {}
    for i in range(initial + 1):
        x = lo + round(i * (hi - lo) / initial)
        if x not in values:
            values[x] = f(x)
    while True:
        keys = sorted(values)
        columns = list(zip(*(values[k] for k in keys)))
        slopes = [_slopes(keys, dict(zip(keys, (math.nan if c is None else c for c in col)))) for col in columns]
        split = []
        for i, (a, b) in enumerate(zip(keys, keys[1:])):
            if b - a < 2:
                continue
            bounds = [(-math.inf, math.inf) if col[i] is None or col[i + 1] is None
                      else _range(col[i], col[i + 1], _local(slopes[j], i), b - a) for j, col in enumerate(columns)]
            if exceeds(bounds):
                split.append((a + b) // 2)
        if not split:
            break
        for x in split:
            values[x] = f(x)
    return [k for k in sorted(values) if lo < k < hi]
