"""The carrier's bilinear steps inside the cells of a 2-D table, bounded at every lattice point.

Inside a cell ``[d_a, d_b] x [t_a, t_b]`` (whole millimetres by whole tenths of a kelvin) the
carrier applies ``k(d, t)``, the four rows' steps interpolated bilinearly and rounded half up
(:func:`tpk_opt.config.carrier.carrier_steps_2d`), at every lattice point. The default check bounds
the carrier's path along every column of the table and along every row depth
(:mod:`tpk_opt.gate.path`, :func:`tpk_opt.gate.points.temperature_points`); this module bounds the
lattice points between them, so that the default check of a 2-D table is complete.

**What is assumed, and how it is checked.** What the path along a column assumes, in two
dimensions: nothing is assumed monotone. A rectangle of the cell is bounded from the figures at its
four corners, the peak overload ``n`` and (where the four rows are ``ok``) the exit speed ``v``,
simulated at the carrier's steps there: every lattice point of the rectangle lies within half its
depth span and half its temperature span of one of its corners, so a figure lies within
``0.5 (L_d dd + L_t dt)`` of that corner's, where ``L_d`` and ``L_t`` are local slopes,
:data:`tpk_opt.gate.search.SLOPE_FACTOR` times the steepest secant along the rectangle's two edges of
each direction and along its parent's (the rectangle it was split from). The steps are a staircase:
the interpolation before rounding is bilinear, so its rounded count is monotone along every line of
the lattice and a rectangle's counts lie between its corners' (exactly: no launch is needed); where
they differ the bound is widened by ``SLOPE_FACTOR`` times the largest change one whole step makes at
the cell's four rows and its centre (measured for this table; a launch there that does not exit
leaves the speed unbounded). A rectangle whose bound could break the limit (or the speed tolerance)
is split in two across the direction that contributes more to its spread. The first samples are the
corners of the cell's four quarters (its centre, the midpoints of its edges: points the column and
row-depth bounds judge too).

**Near a limit, tread by tread.** Where the rows hug a limit closer than one step's effect, every
rectangle across a change of steps fails its bound by the step allowance alone, and the changes of
steps run across the cell: rectangles would have to shrink to the staircase's own treads. So a
failing rectangle where the allowance alone takes a corner past a limit, or that holds few counts
(:data:`TREADS_AT_ONCE`), or is one tenth of a kelvin wide, is bounded tread by tread; any other is
split across the direction that contributes more to the spread of the bounds that fail (the overload's
slope along the depth says nothing where only the speed's bound fails). A *tread* is where the carrier
applies one count ``k``: in each column ``t`` one run of millimetres ``[lo(t), hi(t)]``
(:func:`tpk_opt.gate.steps_2d.column_runs`, the rule's own integer arithmetic; a tread whose columns
are not contiguous is taken piece by piece).
On it the steps do not change, so the figures are those of one valve setting, smooth in the depth and
the temperature, and need no step allowance: a tread is mapped onto the unit square (the column, and
the position ``s`` between the run's ends, the lattice point ``lo + floor(s (hi - lo))``) and bounded
there as a rectangle of the cell is, its corners real carrier points. The carrier's steps follow the
figures' iso-lines, so along a tread the figures change little: a few corners bound it.

Once a simulated point breaks the limit (or misses the target where it is claimed), that point fails
the table and that figure needs no further bound in the rectangles of the cell. Every point simulated
here is judged in full (:attr:`tpk_opt.core.status.PointKind.CELL_POINT`), the speed only where the
four rows are ``ok`` (elsewhere the speed is judged at the cell's centre against the gate's own best
safe setting, as between two limited rows of a column). A cell one of whose rows has no safe setting
is not fired in, and not judged.
"""
from tpk_opt.config.carrier import carrier_steps_2d, depth_mm, dk_to_k, midpoint, mm_to_m, temperature_dk
from tpk_opt.config.environment import depth_to_pressure_bar
from tpk_opt.core.errors import SolverError
from tpk_opt.core.status import PointKind
from tpk_opt.gate.search import SLOPE_FACTOR
from tpk_opt.gate.steps import claims_target, fire_withheld_between, point_spec
from tpk_opt.gate.steps_2d import column_runs

INF = float("inf")
#: A failing rectangle that holds at most this many step counts is bounded tread by tread (more, and it
#: is split: its parts hold fewer), as is one whose corners the step allowance alone takes past a limit
#: (its parts would fail as long as they hold a change of steps).
TREADS_AT_ONCE = 16
#: The unit of the position along a tread's runs (``s`` in ``0 ... S_UNIT``): finer than any millimetre.
S_UNIT = 1 << 40


class _Cell:
    """The figures of one cell's lattice points at the carrier's steps, simulated when first needed."""

    def __init__(self, sim, rows, sea, speed_tol):
        self.sim, self.rows, self.sea, self.speed_tol = sim, rows, sea, speed_tol
        d = [depth_mm(r["depth_m"]) for r in rows]
        t = [temperature_dk(r["air_temperature_k"]) for r in rows]
        self.d_a, self.d_b, self.t_a, self.t_b = d[0], d[3], t[0], t[3]
        self.counts = [r["motor_steps"] for r in rows]
        self.claimed = claims_target(rows)
        self.n, self.v = {}, {}
        #: A simulated point over the limit; a simulated point that misses the target (or does not exit).
        self.over = self.missed = False
        self._effects = self._runs = None

    def steps(self, d, t):
        return carrier_steps_2d(d, t, self.d_a, self.d_b, self.t_a, self.t_b, *self.counts)

    def launch(self, d, t, steps):
        try:
            return self.sim.launch(float(depth_to_pressure_bar(mm_to_m(d), *self.sea)), steps, dk_to_k(t))
        except SolverError:  # the point is judged (and fails) in full; here it bounds nothing
            return None

    def add(self, d, t):
        if (d, t) not in self.n:
            res = self.launch(d, t, self.steps(d, t))
            self.n[d, t] = None if res is None else res.peak_overload_g
            self.v[d, t] = res.exit_speed_mps if res is not None and res.success else None
            v_t = self.sim.launcher.target_speed_mps
            self.over = self.over or (self.n[d, t] is not None and self.n[d, t] > self.sim.n_max)
            self.missed = self.missed or self.v[d, t] is None or abs(self.v[d, t] - v_t) > self.speed_tol

    def step_effects(self):
        """``(overload, speed)``: the largest change one whole step more open (more closed at the open
        valve) makes at the cell's four rows and its centre [g, m/s] (``inf`` where a launch does not
        exit or cannot be followed), measured when first needed."""
        if self._effects is None:
            dn = dv = 0.0
            centre = (midpoint(self.d_a, self.d_b), midpoint(self.t_a, self.t_b))
            for d, t in ((self.d_a, self.t_a), (self.d_a, self.t_b), (self.d_b, self.t_a), (self.d_b, self.t_b),
                         centre):
                k = self.steps(d, t)
                here, there = self.launch(d, t, k), self.launch(d, t, k - 1 if k > 0 else k + 1)
                if here is None or there is None:
                    dn = dv = INF
                    break
                dn = max(dn, abs(there.peak_overload_g - here.peak_overload_g))
                dv = max(dv, abs(there.exit_speed_mps - here.exit_speed_mps)) if here.success and there.success else INF
            self._effects = dn, dv
        return self._effects

    def first_slopes(self, grid, gaps_1, gaps_2):
        """The local slopes ``((overload), (speed))`` of a grid of first samples (``grid[i][j]``, lattice
        points ``(d, t)``, simulated here; ``gaps_1``, ``gaps_2`` the spacings of its two coordinates): the
        steepest secant along each coordinate between neighbouring samples (``None`` where a figure is
        unknown at one of them), the parent's slopes of the rectangles they span. A feature between two
        samples that the secants of its own rectangle miss (a bump centred between them) shows in its
        neighbours', as along a column (:func:`tpk_opt.gate.path._secants`)."""
        for line in grid:
            for point in line:
                self.add(*point)
        out = []
        for values in (self.n, self.v):
            f = [[values[point] for point in line] for line in grid]
            if any(x is None for line in f for x in line):
                out.append(None)
                continue
            s_1 = max((abs(f[i + 1][j] - f[i][j]) / gaps_1[i] for i in range(len(grid) - 1) for j in range(len(grid[0]))
                       if gaps_1[i] > 0), default=0.0)
            s_2 = max((abs(f[i][j + 1] - f[i][j]) / gaps_2[j] for i in range(len(grid)) for j in range(len(grid[0]) - 1)
                       if gaps_2[j] > 0), default=0.0)
            out.append((s_1, s_2))
        return tuple(out)

    def runs(self):
        """The carrier's staircase in every column of the cell (:func:`tpk_opt.gate.steps_2d.column_runs`)."""
        if self._runs is None:
            self._runs = column_runs(self.d_a, self.d_b, self.t_a, self.t_b, *self.counts)
        return self._runs

    def judge(self, corners, spans, parents, jump):
        """Whether the bounds of a rectangle hold, from its four ``corners`` (``(d, t)`` lattice points,
        in the order ``(0, 0), (0, 1), (1, 0), (1, 1)`` of its two coordinates, simulated here), the
        ``spans`` of its two coordinates, the local slopes of its ``parents`` (overload, speed; ``None``
        at a cell's first rectangles) and the staircase's ``jump`` in it (overload, speed).

        Returns ``(holds, steep_stairs, slopes, failing)``: the bounds hold; the jump alone takes a
        corner past a limit (the rectangle's parts would fail as long as they hold a change of steps);
        the local slopes of the overload and the speed (``None`` where unbounded), for the parts of a
        split; the slopes of the figures whose bound fails (which direction a split should halve).
        """
        for d, t in corners:
            self.add(d, t)
        v_t, n_max, tol = self.sim.launcher.target_speed_mps, self.sim.n_max, self.speed_tol
        over, missed = self.over, self.missed or not self.claimed
        n = None if over else _spread([self.n[c] for c in corners], spans, parents[0])
        v = None if missed else _spread([self.v[c] for c in corners], spans, parents[1])

        n_holds = over or (n is not None and n[1] + jump[0] <= n_max)
        v_holds = missed or (v is not None and v_t - tol <= v[0] - jump[1] and v[1] + jump[1] <= v_t + tol)
        n_c, v_c = [self.n[c] for c in corners], [self.v[c] for c in corners]
        steep = (not over and None not in n_c and max(n_c) + jump[0] > n_max) or (
            not missed and None not in v_c and not v_t - tol <= min(v_c) - jump[1] <= max(v_c) + jump[1] <= v_t + tol)
        slopes = (n[2] if n else None, v[2] if v else None)
        failing = tuple(s for s, ok in zip(slopes, (n_holds, v_holds)) if not ok)
        return n_holds and v_holds, steep, slopes, failing


def _spread(corners, spans, parent):
    """``(low, high, slopes)`` of one figure on a rectangle from its four ``corners``' values (``None``
    if one is unknown: unbounded), the local slopes ``L_1, L_2`` (:data:`~tpk_opt.gate.search.SLOPE_FACTOR`
    times its own edges' and its ``parent``'s steepest secants along each of its two coordinates,
    ``spans`` their lengths ``w_1, w_2``).

    Piyavskii's bound in two dimensions: along either edge of the first coordinate a figure lies within
    ``L_1 w_1 / 2`` of its two corners' mean (the 1-D bound), and between the two edges within
    ``L_2 w_2 / 2`` of their bounds' mean: so within ``(L_1 w_1 + L_2 w_2) / 2`` of the four corners'
    mean everywhere on the rectangle."""
    if any(c is None for c in corners):
        return None
    f00, f01, f10, f11 = corners
    s_1 = max(abs(f10 - f00), abs(f11 - f01)) / spans[0] if spans[0] > 0 else 0.0
    s_2 = max(abs(f01 - f00), abs(f11 - f10)) / spans[1] if spans[1] > 0 else 0.0
    if parent is not None:
        s_1, s_2 = max(s_1, parent[0]), max(s_2, parent[1])
    half = 0.5 * SLOPE_FACTOR * (s_1 * spans[0] + s_2 * spans[1])
    mean = 0.25 * (f00 + f01 + f10 + f11)
    return mean - half, mean + half, (s_1, s_2)


def _longer(slopes, spans):
    """Whether a failing rectangle is split across its first coordinate: the one that contributes more
    to the spread of the bounds that fail (``slopes`` of those figures, ``None`` where unbounded)."""
    known = [s for s in slopes if s is not None]
    if not known:
        return spans[0] >= spans[1]
    return max(s[0] * spans[0] for s in known) >= max(s[1] * spans[1] for s in known)


def cell_points(sim, rows, sea, speed_tol):
    """The lattice points of every cell of a 2-D table that bound the carrier's bilinear steps inside it.

    Parameters
    ----------
    sim : tpk_opt.gate.resimulator.Resimulator
    rows : list of dict
        The table's validated rows (a full rectangular grid).
    sea : tuple
        The environment of :func:`tpk_opt.config.environment.depth_to_pressure_bar`.
    speed_tol : float
        The speed tolerance where the four rows claim the target [m/s].

    Returns
    -------
    list of PointSpec
        ``cell-point`` specs, cell by cell: with the rows and the points along the table's columns and
        row depths they bound the peak overload at every lattice point of every cell under
        ``sim.n_max`` (and, in a cell of four ``ok`` rows, the exit speed within ``speed_tol`` of the
        target), unless a point among them breaks it itself.
    """
    depths = sorted({r["depth_m"] for r in rows})
    temps = sorted({r["air_temperature_k"] for r in rows})
    grid = {(r["depth_m"], r["air_temperature_k"]): r for r in rows}
    out = []
    for a, b in zip(depths, depths[1:]):
        for t, u in zip(temps, temps[1:]):
            out += _cell_points(sim, [grid[a, t], grid[a, u], grid[b, t], grid[b, u]], sea, speed_tol)
    return out


def _cell_points(sim, rows, sea, speed_tol):
    """The points :func:`cell_points` simulates in one cell (its rows ``(d_a, t_a), (d_a, t_b), (d_b, t_a),
    (d_b, t_b)``)."""
    cell = _Cell(sim, rows, sea, speed_tol)
    if fire_withheld_between(rows) or cell.d_b - cell.d_a < 2 or cell.t_b - cell.t_a < 2:
        return []  # not fired in, or every lattice point on a column or a row depth of the table
    d_m, t_m = midpoint(cell.d_a, cell.d_b), midpoint(cell.t_a, cell.t_b)
    # the first samples, the corners of the cell's quarters, give the whole cell's local slopes
    first = cell.first_slopes([[(d, t) for t in (cell.t_a, t_m, cell.t_b)] for d in (cell.d_a, d_m, cell.d_b)],
                              (d_m - cell.d_a, cell.d_b - d_m), (t_m - cell.t_a, cell.t_b - t_m))
    todo = [(cell.d_a, cell.d_b, cell.t_a, cell.t_b, first)]
    while todo:
        d0, d1, t0, t1, parents = todo.pop()
        if d1 - d0 < 2 and t1 - t0 < 2:
            continue  # every lattice point of it is a corner
        ks = [cell.steps(d, t) for d in (d0, d1) for t in (t0, t1)]
        jump = (0.0, 0.0) if min(ks) == max(ks) else tuple(SLOPE_FACTOR * e for e in cell.step_effects())
        holds, steep, slopes, failing = cell.judge(_rectangle(d0, d1, t0, t1), (d1 - d0, t1 - t0), parents, jump)
        if holds:
            continue
        counts = max(ks) - min(ks) + 1
        if steep or counts <= TREADS_AT_ONCE or t1 - t0 < 2:
            _bound_treads(cell, d0, d1, t0, t1)
        elif d1 - d0 >= 2 and _longer(failing, (d1 - d0, t1 - t0)):
            mid = midpoint(d0, d1)  # the cell's first samples are its halves' corners
            todo += [(d0, mid, t0, t1, slopes), (mid, d1, t0, t1, slopes)]
        else:
            mid = midpoint(t0, t1)
            todo += [(d0, d1, t0, mid, slopes), (d0, d1, mid, t1, slopes)]
    corners = set(_rectangle(cell.d_a, cell.d_b, cell.t_a, cell.t_b))
    return [point_spec(PointKind.CELL_POINT, mm_to_m(d), dk_to_k(t), cell.steps(d, t), rows, sea,
                       judge_speed=cell.claimed) for d, t in sorted(set(cell.n) - corners)]


def _rectangle(d0, d1, t0, t1):
    """The four corners ``(d, t)`` of a rectangle of the lattice, in :meth:`_Cell.judge`'s order."""
    return [(d0, t0), (d0, t1), (d1, t0), (d1, t1)]


def _bound_treads(cell, d0, d1, t0, t1):
    """Bound the lattice points of the rectangle ``[d0, d1] x [t0, t1]`` of ``cell`` tread by tread (the
    module's docstring): each tread's points where the bounds need them are simulated into ``cell``."""
    temps, counts, lo, hi = cell.runs()
    i0, i1 = t0 - cell.t_a, t1 - cell.t_a
    ks = [cell.steps(d, t) for d in (d0, d1) for t in (t0, t1)]  # the rule is monotone along lattice lines
    for j, k in enumerate(counts):
        if not min(ks) <= k <= max(ks):
            continue
        piece = []
        for i in range(i0, i1 + 2):
            first, last = (max(int(lo[i, j]), d0), min(int(hi[i, j]), d1)) if i <= i1 else (1, 0)
            if first <= last:
                piece.append((int(temps[i]), first, last))
            elif piece:
                _bound_tread(cell, piece)
                piece = []


def _bound_tread(cell, piece):
    """Bound one tread's contiguous columns ``piece`` (``(t, first, last)``: the run in each) on the unit
    square of column index and position ``s`` along the run (``0 ... S_UNIT``), from first samples no
    further apart in columns than the cell's own (half its width)."""
    def point(i, s):
        t, first, last = piece[i]
        return first + (s * (last - first)) // S_UNIT, t

    def corners(i0, i1, s0, s1):
        return [point(i0, s0), point(i0, s1), point(i1, s0), point(i1, s1)]

    def extent(i0, i1, s0, s1):  # the most millimetres between the position range's ends in one column
        return max(point(i, s1)[0] - point(i, s0)[0] for i in range(i0, i1 + 1))

    # the first samples as far apart as the cell's own (its halves): a feature that wide is seen
    parts = -(-(len(piece) - 1) // max((cell.t_b - cell.t_a) // 2, 1))
    ends = sorted({round(j * (len(piece) - 1) / max(parts, 1)) for j in range(parts + 1)})
    first = cell.first_slopes([[point(i, 0), point(i, S_UNIT)] for i in ends],
                              [b - a for a, b in zip(ends, ends[1:])], [1.0])
    todo = [(i0, i1, 0, S_UNIT, first) for i0, i1 in zip(ends, ends[1:])] or [(0, 0, 0, S_UNIT, first)]
    while todo:
        i0, i1, s0, s1, parents = todo.pop()
        spans = (i1 - i0, (s1 - s0) / S_UNIT)
        holds, _, slopes, failing = cell.judge(corners(i0, i1, s0, s1), spans, parents, (0.0, 0.0))
        along = extent(i0, i1, s0, s1) >= 2  # a column of it holds a point off its corners' depths
        if holds or (i1 - i0 < 2 and not along):
            continue  # bounded, or every lattice point of it is a corner
        if i1 - i0 >= 2 and (_longer(failing, spans) or not along):
            mid = (i0 + i1) // 2
            todo += [(i0, mid, s0, s1, slopes), (mid, i1, s0, s1, slopes)]
        else:
            mid = (s0 + s1) // 2
            todo += [(i0, i1, s0, mid, slopes), (i0, i1, mid, s1, slopes)]
