"""The points the gate judges: every row, the points between rows the carrier applies, and (2-D)
the points along the air temperature that bound the interpolation between columns.

Each point is a dict (:func:`tpk_opt.gate.steps.point_spec`): where, at which
whole motor steps (the carrier's own integer rule on the rows' whole
millimetres and tenths of a kelvin, :func:`tpk_opt.config.carrier.carrier_steps`),
and how to judge it.
"""
from tpk_opt.config.carrier import (
    carrier_steps,
    carrier_steps_2d,
    depth_mm,
    dk_to_k,
    midpoint,
    mm_to_m,
    temperature_dk,
)
from tpk_opt.core.status import PointKind
from tpk_opt.gate.cells import cell_points
from tpk_opt.gate.path import path_points
from tpk_opt.gate.search import bounded_points
from tpk_opt.gate.steps import claims_target, fire_withheld_between, point_spec


def _between(kind, rows, sea):
    """The point between rows (two along depth, or a cell's four) at the steps the carrier applies."""
    d = [depth_mm(r["depth_m"]) for r in rows]
    if len(rows) == 2:
        a, b = rows
        mid = midpoint(d[0], d[1])
        steps = carrier_steps(mid, d[0], a["motor_steps"], d[1], b["motor_steps"])
        return point_spec(kind, mm_to_m(mid), a.get("air_temperature_k"), steps, rows, sea)
    t = [temperature_dk(r["air_temperature_k"]) for r in rows]  # a cell: (d_a, t_a), (d_a, t_b), (d_b, t_a), (d_b, t_b)
    mid_d, mid_t = midpoint(d[0], d[3]), midpoint(t[0], t[3])
    steps = carrier_steps_2d(mid_d, mid_t, d[0], d[3], t[0], t[3], *(r["motor_steps"] for r in rows))
    return point_spec(kind, mm_to_m(mid_d), dk_to_k(mid_t), steps, rows, sea)


def check_points(rows, sea):
    """The points to simulate: every row, every midpoint in depth, every cell centre (dicts).

    Along the air temperature of a 2-D table the points depend on the
    re-simulation (:func:`temperature_points`).
    """
    row_specs = [point_spec(PointKind.ROW, r["depth_m"], r.get("air_temperature_k"), r["motor_steps"], [r], sea, r)
                 for r in rows]
    if "air_temperature_k" not in rows[0]:
        todo = []
        for i, spec in enumerate(row_specs):
            todo.append(spec)
            if i + 1 < len(rows) and depth_mm(rows[i + 1]["depth_m"]) - depth_mm(rows[i]["depth_m"]) > 1:
                todo.append(_between(PointKind.MIDPOINT, rows[i:i + 2], sea))  # rows 1 mm apart leave no depth between
        return todo
    depths, temps, grid = _grid(rows)
    todo = row_specs
    for a, b in zip(depths, depths[1:]):
        todo += [_between(PointKind.MIDPOINT, [grid[a, t], grid[b, t]], sea) for t in temps]
        todo += _band_centres(grid, a, b, temps, sea)
    return todo


def _grid(rows):
    """``(depths, temperatures, {(depth, temperature): row})`` of a 2-D table."""
    return (sorted({r["depth_m"] for r in rows}), sorted({r["air_temperature_k"] for r in rows}),
            {(r["depth_m"], r["air_temperature_k"]): r for r in rows})


def cell_centres(rows, sea):
    """The centre of every cell of a 2-D table at the carrier's bilinear steps (dicts)."""
    depths, temps, grid = _grid(rows)
    return [spec for a, b in zip(depths, depths[1:]) for spec in _band_centres(grid, a, b, temps, sea)]


def _band_centres(grid, a, b, temps, sea):
    """The centres of the cells between row depths ``a`` and ``b``."""
    return [_between(PointKind.CELL_CENTRE, [grid[a, t], grid[a, u], grid[b, t], grid[b, u]], sea)
            for t, u in zip(temps, temps[1:])]


def complete_points(sim, rows, sea, speed_tol):
    """The points of the default (complete) check: every row, and every millimetre between rows that the
    bound of the carrier's path needs (:func:`tpk_opt.gate.path.path_points`: the midpoint among them);
    in a 2-D table the same along the depth in every column, every cell centre, and the lattice points
    inside the cells that bound the carrier's bilinear steps there (:func:`tpk_opt.gate.cells.cell_points`).

    Along the air temperature of a 2-D table the points depend on the re-simulation
    (:func:`temperature_points`).
    """
    if "air_temperature_k" not in rows[0]:
        return path_points(sim, rows, sea, speed_tol)
    columns = {}
    for r in sorted(rows, key=lambda r: (r["air_temperature_k"], r["depth_m"])):
        columns.setdefault(r["air_temperature_k"], []).append(r)
    along = [spec for column in columns.values() for spec in path_points(sim, column, sea, speed_tol)]
    rows_first = sorted(along, key=lambda spec: spec.kind != PointKind.ROW)  # stable: each in its order
    standard = rows_first + cell_centres(rows, sea)
    seen = {(spec.depth, spec.temp) for spec in standard}
    return standard + [spec for spec in cell_points(sim, rows, sea, speed_tol) if (spec.depth, spec.temp) not in seen]


def temperature_points(sim, rows, sea, speed_tol):
    """Points along the air temperature between neighbouring columns of a 2-D table (dicts).

    At every row depth the carrier's steps between two columns are linear in
    the temperature [0.1 K], rounded (:func:`tpk_opt.config.carrier.carrier_steps`).
    The peak overload (and, between two ``ok`` rows, the speed's miss) along the
    segment is bounded by :func:`tpk_opt.gate.search.bounded_points`: points are
    added until no interval between them can exceed the limit (or the speed
    tolerance) by the local slope bound, down to single tenths of a kelvin.
    """
    if "air_temperature_k" not in rows[0]:
        return []
    by_depth = {}
    for r in rows:
        by_depth.setdefault(r["depth_m"], []).append(r)
    return [spec for line in by_depth.values() for a, b in zip(line, line[1:])
            for spec in _temperature_segment(sim, a, b, sea, speed_tol)]


def _temperature_segment(sim, a, b, sea, speed_tol):
    """The points :func:`temperature_points` judges between two columns ``a`` and ``b`` of one depth."""
    v_t, pressure = sim.launcher.target_speed_mps, point_spec(PointKind.ROW, a["depth_m"], None, 0, [], sea).pressure
    t_a, t_b = temperature_dk(a["air_temperature_k"]), temperature_dk(b["air_temperature_k"])
    if fire_withheld_between([a, b]):  # the carrier does not fire in between
        return []
    both_ok = claims_target([a, b])
    speed_missed = []  # once a point between two ok columns misses, the speed needs no further bound

    def steps_at(t):
        return carrier_steps(t, t_a, a["motor_steps"], t_b, b["motor_steps"])

    def figures(t):
        res = sim.launch(pressure, steps_at(t), dk_to_k(t))
        if res is None:
            return None, None
        miss = abs(res.exit_speed_mps - v_t) if res.success else None
        if miss is None or miss > speed_tol:
            speed_missed.append(t)
        return res.peak_overload_g, miss

    def exceeds(bounds):
        (_, n_hi), (_, miss_hi) = bounds
        return not n_hi <= sim.n_max or (both_ok and not speed_missed and not miss_hi <= speed_tol)

    return [point_spec(PointKind.TEMPERATURE_POINT, a["depth_m"], dk_to_k(t), steps_at(t), [a, b], sea)
            for t in bounded_points(figures, t_a, t_b, exceeds)]
