"""``check --every-step``: certify every depth between the rows, not only rows and midpoints.

Between two rows the carrier applies whole step counts; each count ``k``
between the rows' counts applies on a sub-interval of depths
``[d_lo(k), d_hi(k)]`` (where the interpolated steps round to ``k``). At a
fixed valve setting the peak overload falls as the depth grows (more outboard
pressure opposes the same charge), so simulating ``k`` at the shallowest depth
of its sub-interval bounds the overload over the whole sub-interval. The exit
speed falls with depth too on the fast branch (the vehicle still accelerating
towards the exit: above about 8 m/s for the default launcher), so there the
shallow end bounds it from above and the deep end from below, and the two ends
of every step count certify the interval. Both properties are checked by the
tests over the launcher's range of areas and pressures. Slower launches stall
and re-accelerate, and their exit speed oscillates with depth: between rows
that slow (deep, flagged rows far from the target) the speed is judged at the
two ends only.
"""
import math

from .environment import depth_to_pressure_bar
from .errors import InputError
from .status import Status


def point_spec(kind, depth, temp, steps, neighbours, sea, row=None):
    """A point for the gate to simulate (dict): where, at which steps, and how to judge it."""
    return {"kind": kind, "depth": depth, "pressure": float(depth_to_pressure_bar(depth, *sea)), "temp": temp,
            "steps": steps, "both_ok": all(r["status"] == Status.OK for r in neighbours), "row": row}


def step_depths(row_a, row_b):
    """``(k, shallowest, deepest)`` depth [m] of every step count the carrier applies between two rows."""
    d_a, s_a, d_b, s_b = row_a["depth_m"], row_a["motor_steps"], row_b["depth_m"], row_b["motor_steps"]
    if s_a == s_b:
        return [(s_a, d_a, d_b)]
    out = []
    for k in range(min(s_a, s_b), max(s_a, s_b) + 1):
        # steps(t) = s_a + (s_b - s_a) t rounds to k for k - 1/2 <= steps(t) < k + 1/2
        t1, t2 = sorted(((k - 0.5 - s_a) / (s_b - s_a), (k + 0.5 - s_a) / (s_b - s_a)))
        t1, t2 = max(t1, 0.0), min(t2, 1.0)
        if t1 <= t2:
            out.append((k, d_a + t1 * (d_b - d_a), d_a + t2 * (d_b - d_a)))
    return out


def step_points(rows, sea):
    """The extra points of ``--every-step``: both ends of every step count of every interval."""
    if "air_temperature_k" in rows[0]:
        raise InputError("every_step: a 2-D (depth x temperature) table is checked at its rows, midpoints and "
                         "cell centres only")
    todo = []
    for a, b in zip(rows, rows[1:]):
        for k, lo, hi in step_depths(a, b):
            todo.append(point_spec("step-shallow", lo, None, k, [a, b], sea))
            if not math.isclose(lo, hi):
                todo.append(point_spec("step-deep", hi, None, k, [a, b], sea))
    return todo
