"""``check --every-step`` of a 1-D table (or of one column): both ends of every step count's run of millimetres.

Between two rows the carrier applies whole step counts; each count ``k``
between the rows' counts applies on a run of whole millimetres
``[d_lo(k), d_hi(k)]`` (where the carrier's integer rule gives ``k``,
:func:`step_depths`). ``--every-step`` judges both ends of every such run in
full, on top of the default check, whose bound of the carrier's path
(:mod:`tpk_opt.gate.path`) already covers every millimetre between the rows and
assumes no monotonicity. These points are real carrier points, more of them;
they are not what the proof rests on. A 2-D table: :mod:`tpk_opt.gate.steps_2d`.
"""
from dataclasses import dataclass

from tpk_opt.config.carrier import depth_mm, mm_to_m, stairs
from tpk_opt.config.environment import depth_to_pressure_bar
from tpk_opt.core.status import PointKind, Status, withholds_fire


@dataclass(frozen=True)
class PointSpec:
    """A point for the gate to simulate: where, at which steps, and how to judge it (:func:`point_spec`).

    ``depth`` [m], ``pressure`` [bar] (outboard), ``temp`` [K] (a 2-D table's air temperature, else
    ``None``), ``steps`` (the carrier's), ``both_ok`` (every row it lies between or at is ``ok``: it
    claims the target), ``row`` (the row at a row point, else ``None``), ``judge_speed``, ``withheld``
    (the carrier does not fire there); a ``step-bound`` corner's ``note`` and ``bounds`` (what it bounds).
    """

    kind: PointKind
    depth: float
    pressure: float
    temp: float | None
    steps: int
    both_ok: bool
    row: dict | None
    judge_speed: bool
    withheld: bool
    note: str | None = None
    bounds: dict | None = None


def point_spec(kind, depth, temp, steps, neighbours, sea, row=None, judge_speed=True):
    """A point for the gate to simulate (:class:`PointSpec`): where, at which steps, and how to judge it.

    ``withheld``: the point lies strictly between rows one of which is ``no-safe-setting``; the carrier
    does not fire there (:func:`tpk_opt.core.status.withholds_fire`), and the gate does not judge it.
    ``judge_speed`` False: the point bounds the peak overload of the carrier's path between rows that do
    not both claim the target, and its speed is judged at the rows and the midpoint only
    (:mod:`tpk_opt.gate.path`).
    """
    return PointSpec(PointKind(kind), depth, float(depth_to_pressure_bar(depth, *sea)), temp, steps,
                     claims_target(neighbours), row, judge_speed, row is None and fire_withheld_between(neighbours))


def claims_target(rows):
    """Whether a point between ``rows`` (or at the one row) claims the target: every one of them is ``ok``."""
    return all(r["status"] == Status.OK for r in rows)


def fire_withheld_between(rows):
    """Whether the carrier does not fire strictly between ``rows`` (every weight nonzero there): one of them
    has no safe setting (:func:`tpk_opt.core.status.withholds_fire`)."""
    return withholds_fire([1] * len(rows), [r["status"] for r in rows])


def step_depths(row_a, row_b):
    """``(k, shallowest, deepest)`` depth [mm] of every step count the carrier applies between two rows,
    in the order of ``k``: the carrier's staircase (:func:`tpk_opt.config.carrier.stairs`)."""
    return sorted(stairs(depth_mm(row_a["depth_m"]), row_a["motor_steps"], depth_mm(row_b["depth_m"]),
                         row_b["motor_steps"]))


def step_points(rows, sea):
    """The extra points of ``--every-step`` along one column: both ends of every step count of every
    interval, at the rows' air temperature (``None`` in a 1-D table; a 2-D table of several columns:
    :func:`tpk_opt.gate.steps_2d.step_points_2d`)."""
    todo, temp = [], rows[0].get("air_temperature_k")
    for a, b in zip(rows, rows[1:]):
        for k, lo, hi in step_depths(a, b):
            todo.append(point_spec(PointKind.STEP_SHALLOW, mm_to_m(lo), temp, k, [a, b], sea))
            if hi != lo:
                todo.append(point_spec(PointKind.STEP_DEEP, mm_to_m(hi), temp, k, [a, b], sea))
    return todo
