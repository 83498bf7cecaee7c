"""``check --every-step`` of a 2-D table: every whole step count the carrier applies in every cell.

**The lattice.** The carrier's inputs are whole millimetres and whole tenths of a
kelvin, so a cell ``[d_a, d_b] x [t_a, t_b]`` is a finite lattice. In one column
(a fixed ``t``) its rule (:func:`tpk_opt.config.carrier.carrier_steps_2d`) is
linear in the depth, then rounded half up: monotone in the depth. So for each
count ``k`` the millimetres where the carrier applies ``k`` in column ``t`` are
one run ``[lo_k(t), hi_k(t)]`` (possibly empty), and the runs of a column tile it.
:func:`column_runs` computes every column's runs at once, in the same exact
integer arithmetic (int64; Python integers where int64 could overflow). The
cells of one band of depths share their edge columns, and are searched as one
band (each column once).

**Why the corners bound.** At a fixed valve setting the peak overload falls as
the depth grows (:mod:`tpk_opt.gate.steps`) and rises with the air temperature
(hotter air at the same charge pressure flows faster); at a fixed depth and
temperature it rises with the opening (fewer steps). The exit speed on the fast
branch (above :data:`FAST_MPS`) does the same: it falls with the depth, rises
with the temperature and with the opening. The tests check all of them over the
launcher's range of areas, pressures and temperatures (263-323 K). So for a
region (the counts ``k_1 ... k_2`` in the columns ``t_1 ... t_2``, every lattice
point there where the carrier applies one of them) the *upper corner*
(the region's shallowest millimetre, its warmest column, its most open count
``k_1``) bounds the peak overload and the exit speed of every point of the region
from above, and the *lower corner* (deepest, coldest, most closed ``k_2``)
bounds the exit speed from below. With the tolerance box the worst peak over its
corners and the motor's step error (``k_1`` +- the step tolerance: the most open
of every count's range; counted whether the launch exits or not) bounds the same
way: each is monotone, so is their maximum. A corner is generally not a point
where the carrier applies anything.

**The search.** Each band's whole region is tried first; a corner that fails is
not a violation: the region is split and its parts are tried, down to one count
in one column, which is the 1-D case: its run's shallowest and deepest
millimetre are real carrier points, judged in full (``step-shallow``,
``step-deep``, at the column's temperature) exactly as :mod:`tpk_opt.gate.steps`
judges them. A corner that passes certifies its region; it is reported as a
passed ``step-bound`` point whose note and ``bounds`` say what it bounds (the
figure, the steps, depths and temperatures), never as a violation. A corner's
slack (how far it is past the region's real points) grows with the span of its
counts and of its columns: the carrier's steps follow the speed's iso-lines,
which run against all three monotone directions. So the exit speed's regions
are small (about 5-10 counts by 1-3 K for the default launcher): a failed
corner's distance from the target predicts how far to split (counts and columns
in the proportion the rows' steps change with the temperature), three parts
check the prediction, and each side (faster, slower) is split by its own slack.

**What is certified where.** The peak overload (and with the tolerance box its
worst case) is certified at every step of every cell. The exit speed is
certified at every step, within ``speed_tol`` of the target, in the cells whose
four rows are ``ok`` (the target is claimed there) when the target less the
tolerance is on the fast branch: there no upper corner may exceed the target by
more than the tolerance, and every lower corner must leave the tube and fall
short by no more (so every point of the region leaves the tube too). In every
other cell (a row limited or flagged) the speed is not bounded between points:
it is judged, against the best safe setting the gate finds there, at the
standard points (rows, midpoints, cell centres, points along the temperature)
and at the single-column points the overload's search reaches, as the 1-D check
judges it at its step ends. That every corner of the tolerance box leaves the
tube is judged at the points only.
"""
import dataclasses
import math

import numpy as np

from tpk_opt.config.carrier import depth_mm, dk_to_k, mm_to_m, temperature_dk
from tpk_opt.core.status import PointKind, Status
from tpk_opt.gate.steps import point_spec, step_points

#: Exit speeds above this are on the fast branch, where the speed is monotone in depth and
#: temperature [m/s] (:func:`tests/gate/test_check.py::test_fixed_setting_figures_fall_with_depth`).
FAST_MPS = 8.0
#: A region that fails the speed bound is split so that its parts' corners come to about this share
#: of the tolerance from the target (the rest for the real points' own miss).
SLACK_SHARE = 0.8
#: A part that just missed is split so that its parts' corners come to about this share of the tolerance.
RETRY_SHARE = 0.95
#: The least factor a failing region's slack is divided by.
MIN_SPLIT = 1.15
#: int64 holds every intermediate of :func:`column_runs` below this magnitude.
_INT64_SAFE = 2 ** 62


def _first_reaching(base, slope, k, den, span):
    """The least ``x`` in ``0 ... span`` at which ``floor((2 (base + x slope) + den) / (2 den)) >= k``
    (``slope >= 0``, so the left side does not fall with ``x``), else ``span + 1``. Exact."""
    need = den * (2 * k - 1) - 2 * base  # k is reached where 2 x slope >= need
    rising = slope > 0
    x = np.where(rising, -((-need) // np.where(rising, 2 * slope, 1)), np.where(need <= 0, 0, span + 1))
    return np.clip(x, 0, span + 1)


def column_runs(d_a, d_b, t_a, t_b, s_aa, s_ab, s_ba, s_bb):
    """Every column's runs of every step count in a cell (whole millimetres, tenths of a kelvin).

    Returns
    -------
    temps : ndarray, shape (m,)
        The columns ``t_a ... t_b``.
    counts : ndarray, shape (n,)
        The step counts ``min ... max`` of the cell's four rows (every count its rule can give).
    lo, hi : ndarray, shape (m, n)
        ``[lo, hi]`` the millimetres where the carrier applies ``counts[j]`` in column ``temps[i]``;
        empty where ``lo > hi``.
    """
    span, width = d_b - d_a, t_b - t_a
    den = span * width
    corners = (s_aa, s_ab, s_ba, s_bb)
    k_lo, k_hi = min(corners), max(corners)
    big = 2 * den * (abs(k_lo) + abs(k_hi) + 2) + 4 * span * width * max(map(abs, corners))
    dtype = np.int64 if big < _INT64_SAFE else object
    t = np.arange(t_a, t_b + 1).astype(dtype)[:, None]
    counts = np.arange(k_lo, k_hi + 1).astype(dtype)
    k = counts[None, :]
    # the rule's numerator is (d_b - d) p + (d - d_a) q: base + x (q - p) at x = d - d_a
    p = s_aa * (t_b - t) + s_ab * (t - t_a)
    q = s_ba * (t_b - t) + s_bb * (t - t_a)
    slope = q - p
    up = slope >= 0
    # where the steps fall with the depth, count from the deep end: x' = span - x has base q, slope p - q
    base, rate = np.where(up, span * p, span * q), np.where(up, slope, -slope)
    first = _first_reaching(base, rate, k, den, span)
    past = _first_reaching(base, rate, k + 1, den, span) - 1
    lo = np.where(up, first, span - past) + d_a
    hi = np.where(up, past, span - first) + d_a
    return t[:, 0].astype(np.int64), counts.astype(np.int64), lo.astype(np.int64), hi.astype(np.int64)


def _strips(rows):
    """The cells of a 2-D table by depth band: ``[(rows, units)]`` per band, in temperature order, with
    ``rows = [r_aa, r_ab, r_ba, r_bb]`` and ``units = (d_a, d_b, t_a, t_b)`` (mm, 0.1 K)."""
    depths = sorted({r["depth_m"] for r in rows})
    temps = sorted({r["air_temperature_k"] for r in rows})
    grid = {(r["depth_m"], r["air_temperature_k"]): r for r in rows}
    return [[([grid[a, t], grid[a, u], grid[b, t], grid[b, u]],
              (depth_mm(a), depth_mm(b), temperature_dk(t), temperature_dk(u))) for t, u in zip(temps, temps[1:])]
            for a, b in zip(depths, depths[1:])]


class _Strip:
    """The search of one depth band (all its cells' columns, each once): the bound points that passed,
    and the single-column points to judge.

    A region is ``(j0, j1, i0, i1)``: the counts ``counts[j0 ... j1]`` in the columns
    ``temps[i0 ... i1]``, every lattice point there where the carrier applies one of them; it may
    span several cells.
    """

    def __init__(self, sim, sea, speed_tol, cells):
        self.sim, self.sea, self.tol, self.v_t = sim, sea, speed_tol, sim.launcher.target_speed_mps
        runs = [column_runs(*units, *(r["motor_steps"] for r in rows)) for rows, units in cells]
        k_lo, k_hi = min(int(c[1][0]) for c in runs), max(int(c[1][-1]) for c in runs)
        self.counts = np.arange(k_lo, k_hi + 1)
        d_a, d_b = cells[0][1][:2]
        self.temps = np.concatenate([runs[0][0]] + [c[0][1:] for c in runs[1:]])  # a shared column once
        self.lo = np.full((self.temps.size, self.counts.size), d_b + 1, dtype=np.int64)
        self.hi = np.full_like(self.lo, d_a)
        self.cell_of, self.edges, i = np.zeros(self.temps.size, dtype=int), {}, 0
        for n, ((rows, _), (temps, counts, lo, hi)) in enumerate(zip(cells, runs)):
            skip = 0 if n == 0 else 1
            j = int(counts[0]) - k_lo
            self.lo[i:i + temps.size - skip, j:j + counts.size] = lo[skip:]
            self.hi[i:i + temps.size - skip, j:j + counts.size] = hi[skip:]
            self.cell_of[i:i + temps.size - skip] = n
            self.edges[int(temps[0])], self.edges[int(temps[-1])] = rows[0::2], rows[1::2]
            i += temps.size - skip
        self.cells, self.valid = cells, self.lo <= self.hi
        # steps per tenth of a kelvin the rows change by to hold the target: the speed's sensitivity to the
        # air temperature over its sensitivity to one step, to split a region where both weigh alike
        self.ratio = max(float(np.mean([(abs(r[1]["motor_steps"] - r[0]["motor_steps"]) + abs(
            r[3]["motor_steps"] - r[2]["motor_steps"])) / (2 * (u[3] - u[2])) for r, u in cells])), 1e-9)
        self.bounds, self.leaves = [], []

    def search(self):
        """Certify the overload over the whole band, and the speed over every run of ``ok`` cells."""
        self._certify((0, self.counts.size - 1, 0, self.temps.size - 1), self._overload_holds, top=True)
        if self.v_t - self.tol <= FAST_MPS:
            return
        ok = [all(r["status"] == Status.OK for r in rows) for rows, _ in self.cells]
        n = 0
        while n < len(ok):
            if not ok[n]:
                n += 1
                continue
            m = n
            while m + 1 < len(ok) and ok[m + 1]:
                m += 1
            i0 = int(np.searchsorted(self.temps, self.cells[n][1][2]))
            i1 = int(np.searchsorted(self.temps, self.cells[m][1][3]))
            for holds in (self._faster_holds, self._slower_holds):
                self._certify((0, self.counts.size - 1, i0, i1), holds, top=True)
            n = m + 1

    def _spec(self, kind, d, i, j):
        t = int(self.temps[i])
        rows = self.edges.get(t, self.cells[self.cell_of[i]][0])  # on a row column: its two rows
        return point_spec(kind, mm_to_m(d), dk_to_k(t), int(self.counts[j]), rows, self.sea)

    def _occurring(self, region):
        j0, j1, i0, i1 = region
        return self.valid[i0:i1 + 1, j0:j1 + 1]

    def _trim(self, region):
        """The region shrunk to the counts and columns that occur in it (``None``: none does)."""
        j0, _, i0, _ = region
        occurs = self._occurring(region)
        cols, cnts = np.flatnonzero(occurs.any(axis=1)), np.flatnonzero(occurs.any(axis=0))
        if not cols.size:
            return None
        return j0 + cnts[0], j0 + cnts[-1], i0 + cols[0], i0 + cols[-1]

    def _depths(self, region):
        """The shallowest and the deepest millimetre of the region."""
        j0, j1, i0, i1 = region
        occurs = self._occurring(region)
        return (self.lo[i0:i1 + 1, j0:j1 + 1][occurs].min(), self.hi[i0:i1 + 1, j0:j1 + 1][occurs].max())

    def _certify(self, region, holds, top=False):
        """Certify a region by ``holds``: ``(bound point dicts or None, used)``, ``used`` the share of
        the tolerance its corner takes (``None``: split in two)."""
        region = self._trim(region)
        if region is None:
            return
        j0, j1, i0, i1 = region
        if j0 == j1 and i0 == i1:  # one count in one column: the 1-D case, its run's two ends
            lo, hi = self.lo[i0, j0], self.hi[i0, j0]
            self.leaves.append(self._spec(PointKind.STEP_SHALLOW, lo, i0, j0))
            if hi != lo:
                self.leaves.append(self._spec(PointKind.STEP_DEEP, hi, i0, j0))
            return
        passed, used = holds(region)
        if passed is not None:
            self.bounds += passed
            return
        if used is None:
            parts = self._split(region, 2.0)
        elif not top:  # a part that just missed: into as few parts as its own slack needs
            parts = self._split(region, max(used / RETRY_SHARE, MIN_SPLIT))
        else:  # a whole band: its slack predicts the parts'; three parts correct the prediction
            factor = used / SLACK_SHARE
            parts = self._split(region, factor)
            probes = [self._trim(parts[len(parts) * q // 4]) for q in (1, 2, 3)]
            seen = [holds(p)[1] for p in probes if p is not None and (p[0] != p[1] or p[2] != p[3])]
            seen = sorted(u for u in seen if u is not None)  # memoised: a probe that passes costs nothing twice
            if seen and not 0.6 <= seen[len(seen) // 2] <= 0.97:
                parts = self._split(region, max(factor * seen[len(seen) // 2] / RETRY_SHARE, MIN_SPLIT))
        for part in parts:
            self._certify(part, holds)

    def _split(self, region, factor):
        """Split a region into parts with about ``factor`` times less slack each.

        A corner's slack is about ``a dk + b dt`` (the span of its counts and of its columns,
        ``b / a`` about :attr:`ratio`); the fewest parts ``g_k x g_t`` with
        ``c_k / g_k + c_t / g_t <= 1 / factor`` (``c`` the shares of the slack) split each side in
        proportion to its share.
        """
        j0, j1, i0, i1 = region
        n_k, n_t = j1 - j0 + 1, i1 - i0 + 1
        w_k, w_t = n_k - 1, self.ratio * (self.temps[i1] - self.temps[i0])
        c_k = w_k / (w_k + w_t)
        c_t = 1.0 - c_k
        best = None
        for g_t in {math.floor(2 * c_t * factor), math.ceil(2 * c_t * factor)}:
            g_t = min(max(g_t, 1), n_t)
            room = 1.0 / factor - c_t / g_t
            g_k = n_k if room <= 0 else min(n_k, max(1, math.ceil(c_k / room)))
            if best is None or g_k * g_t < best[0] * best[1]:
                best = (g_k, g_t)
        g_k, g_t = best
        if g_k * g_t < 2:  # at least halve the heavier side
            g_k, g_t = (2, 1) if (n_k > 1 and (c_k >= 0.5 or n_t == 1)) else (1, 2)
        return [(k[0], k[-1], t[0], t[-1]) for k in np.array_split(np.arange(j0, j1 + 1), g_k)
                for t in np.array_split(np.arange(i0, i1 + 1), g_t)]

    def _corners(self, region):
        """``(upper, lower)`` corners of a region: shallowest, warmest, most open; deepest, coldest,
        most closed."""
        j0, j1, i0, i1 = region
        d_top, d_bottom = self._depths(region)
        return self._spec(PointKind.STEP_BOUND, d_top, i1, j0), self._spec(PointKind.STEP_BOUND, d_bottom, i0, j1)

    def _describe(self, region, figure):
        j0, j1, i0, i1 = region
        d = self._depths(region)
        ks, ts = (int(self.counts[j0]), int(self.counts[j1])), (int(self.temps[i0]), int(self.temps[i1]))
        depths, temps = [mm_to_m(d[0]), mm_to_m(d[1])], [dk_to_k(ts[0]), dk_to_k(ts[1])]
        return ({"figure": figure, "steps": list(ks), "depth_m": depths, "air_temperature_k": temps},
                f"{ks[0]}-{ks[1]} steps over {depths[0]:.3f}-{depths[1]:.3f} m x {temps[0]:.1f}-{temps[1]:.1f} K")

    def _overload_holds(self, region):
        sim, (upper, _) = self.sim, self._corners(region)
        res = sim.launch(upper.pressure, upper.steps, upper.temp)
        if res is not None and res.peak_overload_g > sim.n_max:
            return None, None
        if sim.robust and sim.worst(upper.pressure, upper.steps, upper.temp, exit_needed=False)[0] > \
                sim.n_max:
            return None, None
        bounds, text = self._describe(region, "overload")
        what = "peak overload" + (" (its worst over the tolerance box)" if sim.robust else "")
        return [dataclasses.replace(upper, note=f"bounds the {what} of {text} from above", bounds=bounds)], None

    def _faster_holds(self, region):
        return self._speed_holds(region, 0, 1.0, "speed-max", "above")

    def _slower_holds(self, region):
        return self._speed_holds(region, 1, -1.0, "speed-min", "below")

    def _speed_holds(self, region, corner, sign, figure, side):
        """The exit speed of a region bounded on one side (each side splits by its own slack)."""
        spec = self._corners(region)[corner]
        res = self.sim.launch(spec.pressure, spec.steps, spec.temp)
        if res is None or not res.success:
            return None, None
        used = sign * (res.exit_speed_mps - self.v_t) / self.tol  # past the target, on this side
        if used > 1.0:
            return None, used
        bounds, text = self._describe(region, figure)
        return [dataclasses.replace(spec, note=f"bounds the exit speed of {text} from {side}", bounds=bounds)], used


def step_points_2d(sim, rows, sea, speed_tol, progress=None):
    """``--every-step`` of a 2-D table: ``(bounds, leaves)``.

    ``bounds`` are the corners that certified a region (point dicts of kind
    ``step-bound`` with a ``note`` and ``bounds``, already judged: they passed);
    ``leaves`` the real carrier points to judge in full (``step-shallow``,
    ``step-deep``), each once.
    """
    if len({r["air_temperature_k"] for r in rows}) == 1:
        return [], step_points(rows, sea)  # one column has no cell: along it the rule is the 1-D one
    bounds, leaves, seen = [], [], set()
    strips = _strips(rows)
    for n, cells in enumerate(strips, 1):
        strip = _Strip(sim, sea, speed_tol, cells)
        strip.search()
        bounds += strip.bounds
        for spec in strip.leaves:
            key = (spec.depth, spec.temp, spec.steps)
            if key not in seen:
                seen.add(key)
                leaves.append(spec)
        if progress:
            d_a, d_b = cells[0][1][:2]
            progress(f"check: every step, depths {n}/{len(strips)} ({mm_to_m(d_a):g}-{mm_to_m(d_b):g} m): "
                     f"{len(strip.bounds)} bound points, {len(strip.leaves)} single-column points")
    return bounds, leaves
