"""A 2-D table (depth x air temperature) as the carrier receives it: a C99 header or JSON grid.

Integer units: depths in millimetres, air temperatures in tenths of a kelvin, motor steps whole.
The header's ``tpk_motor_steps_2d(depth_mm, air_temperature_dk)`` applies the rule the gate
certified (:func:`tpk_opt.config.carrier.carrier_steps_2d`) in the same integer arithmetic: in
the cell ``[d_a, d_b] x [t_a, t_b]`` with corner steps ``s_xy`` at ``(d_x, t_y)``::

    num = s_aa (d_b - d)(t_b - t) + s_ab (d_b - d)(t - t_a) + s_ba (d - d_a)(t_b - t) + s_bb (d - d_a)(t - t_a)
    den = (d_b - d_a)(t_b - t_a)
    steps = floor((2 num + den) / (2 den))

the bilinear interpolation rounded half up, exactly (on a row or a column it is the 1-D rule).
Outside the grid it returns a negative code, the depth tested first: :data:`TOO_SHALLOW`,
:data:`TOO_DEEP`, :data:`TOO_COLD`, :data:`TOO_HOT`. A ``no-safe-setting`` row is exported as
:data:`~tpk_opt.deliverables.firmware.DO_NOT_FIRE`, returned at every point whose setting would
come from it (a corner of the point's cell with a nonzero weight there: every point of the four
cells touching it but their far edges, :func:`tpk_opt.core.status.withholds_fire`).
The products are formed in 64 bits, and
:func:`integer_grid` refuses a grid whose largest ``2 num + den`` could reach ``2^63`` (a cell
deeper than about 4,000 km at 300 K of span): no ``int32_t`` input overflows.
:func:`motor_steps_2d` is the Python reference of ``--self-test``.
"""
from __future__ import annotations

import bisect
import json
import random
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any

from tpk_opt._version import __version__
from tpk_opt.config.carrier import (
    INTERPOLATION,
    bilinear_weights,
    carrier_steps_2d,
    depth_mm,
    midpoint,
    temperature_dk,
)
from tpk_opt.config.digest import config_digest
from tpk_opt.core.errors import TableError
from tpk_opt.core.status import Status
from tpk_opt.deliverables.firmware import (
    C_FLAGS,
    C_FLOOR_DIV,
    DO_NOT_FIRE,
    JSON_FORMAT_VERSION,
    TOO_DEEP,
    TOO_SHALLOW,
    exported_steps,
    fires,
    withheld_note,
)
from tpk_opt.deliverables.firmware import compile_and_run as _compile_and_run

if TYPE_CHECKING:
    from tpk_opt.config.tablefile import TableRow

#: Returned for an air temperature colder than the first column.
TOO_COLD = -3
#: Returned for an air temperature warmer than the last column.
TOO_HOT = -4
_INT64 = 2 ** 63


def integer_grid(rows: Sequence[TableRow]) -> tuple[list[int], list[int], list[list[int]]]:
    """``(depths_mm, temperatures_dk, steps)`` of a validated 2-D table, ``steps[i][j]`` at depth ``i``
    and temperature ``j`` (a ``no-safe-setting`` row's :data:`~tpk_opt.deliverables.firmware.DO_NOT_FIRE`).

    Raises
    ------
    TableError
        A ``solver-failed`` row, fewer than two depths or temperatures, a grid that is not
        rectangular, or one whose arithmetic could overflow 64 bits.
    """
    for i, r in enumerate(rows, 1):
        if r["status"] == Status.SOLVER_FAILED:
            raise TableError(f"row {i} is solver-failed: no setting to export")
    depths = sorted({depth_mm(r["depth_m"]) for r in rows})
    temps = sorted({temperature_dk(r["air_temperature_k"]) for r in rows})
    if len(depths) < 2 or len(temps) < 2:
        raise TableError(f"a 2-D table needs two depths and two air temperatures at least to interpolate "
                         f"(it has {len(depths)} and {len(temps)})")
    cell = {(depth_mm(r["depth_m"]), temperature_dk(r["air_temperature_k"])): exported_steps(r) for r in rows}
    if len(cell) != len(rows) or len(cell) != len(depths) * len(temps):
        raise TableError("the 2-D table's rows are not one per depth and air temperature")
    for values, what in ((depths, "depths [mm]"), (temps, "air temperatures [0.1 K]")):
        if values[0] < -(2 ** 31) or values[-1] >= 2 ** 31:
            raise TableError(f"the table's {what} do not fit int32_t")
    steps = [[cell[d, t] for t in temps] for d in depths]
    largest = max(abs(s) for line in steps for s in line)
    span_d = max(b - a for a, b in zip(depths, depths[1:]))
    span_t = max(b - a for a, b in zip(temps, temps[1:]))
    # the header forms 2 num + den (|num| <= 4 largest D T) and 2 den (den <= D T) in 64 bits
    if max(2 * 4 * largest * span_d * span_t + span_d * span_t, 2 * span_d * span_t) >= _INT64:
        raise TableError("the 2-D table's cells are too large for the header's 64-bit arithmetic")
    return depths, temps, steps


def _cell(x, grid):
    """The index ``i`` of the cell ``[grid[i - 1], grid[i]]`` holding ``x`` (inside the grid)."""
    return min(max(bisect.bisect_left(grid, x), 1), len(grid) - 1)


def motor_steps_2d(d: int, t: int, depths_mm: Sequence[int], temperatures_dk: Sequence[int],
                   steps: Sequence[Sequence[int]]) -> int:
    """The rule of the exported grid at an integer depth [mm] and air temperature [0.1 K]."""
    if d < depths_mm[0]:
        return TOO_SHALLOW
    if d > depths_mm[-1]:
        return TOO_DEEP
    if t < temperatures_dk[0]:
        return TOO_COLD
    if t > temperatures_dk[-1]:
        return TOO_HOT
    i, j = _cell(d, depths_mm), _cell(t, temperatures_dk)
    d_a, d_b, t_a, t_b = depths_mm[i - 1], depths_mm[i], temperatures_dk[j - 1], temperatures_dk[j]
    corners = (steps[i - 1][j - 1], steps[i - 1][j], steps[i][j - 1], steps[i][j])
    if not fires(bilinear_weights(d, t, d_a, d_b, t_a, t_b), corners):
        return DO_NOT_FIRE
    return carrier_steps_2d(d, t, d_a, d_b, t_a, t_b, *corners)


def _c_rows(values, indent="    "):
    return ",\n".join(indent + "{" + ", ".join(str(v) for v in line) + "}" for line in values)


def c_header_2d(meta: Mapping[str, Any], depths_mm: Sequence[int], temperatures_dk: Sequence[int],
                steps: Sequence[Sequence[int]], limits: Mapping[str, float] | None = None) -> str:
    """A self-contained C99 header with the grid and ``tpk_motor_steps_2d`` (text); ``limits`` as in
    :func:`tpk_opt.deliverables.firmware.c_header`."""
    lim = meta.get("limits", {}) if limits is None else limits
    withheld = sum(s == DO_NOT_FIRE for line in steps for s in line)
    return f"""/*
 * tpk_valve_table.h: valve-angle lookup table (depth x air temperature) of a compressed-air launcher.
 * Generated by tpk_opt {__version__}; do not edit.
 *
 * Configuration digest (SHA-256 of meta.config and meta.valve): {config_digest(meta)}
 * Limits: target exit speed {lim.get("target_speed_mps")} m/s, peak overload <= {lim.get("max_overload_g")} g.
 * Motor: {meta.get("motor", {}).get("deg_per_step")} deg of ball per step; 0 steps = fully open.
 * Grid: {len(depths_mm)} depths {depths_mm[0]} ... {depths_mm[-1]} mm x {len(temperatures_dk)} air temperatures
 *   {temperatures_dk[0]} ... {temperatures_dk[-1]} (tenths of a kelvin).
 * Between grid points: {INTERPOLATION}
 *   (integer rule in the cell [d_a, d_b] x [t_a, t_b]: floor((2 num + den) / (2 den)) with
 *   num = s_aa (d_b - d)(t_b - t) + s_ab (d_b - d)(t - t_a) + s_ba (d - d_a)(t_b - t) + s_bb (d - d_a)(t - t_a),
 *   den = (d_b - d_a)(t_b - t_a)).
 * Outside the grid tpk_motor_steps_2d returns TPK_TOO_SHALLOW, TPK_TOO_DEEP, TPK_TOO_COLD or TPK_TOO_HOT
 * (the depth tested first), and TPK_DO_NOT_FIRE where the setting would come from a grid point with no
 * safe setting (steps TPK_DO_NOT_FIRE: no step count gets the vehicle out under the limit there), i.e.
 * wherever such a corner of the point's cell has a nonzero weight. Grid points with no safe setting in
 * this table: {withheld}. Launch only on a result >= 0.
 * C99, no dynamic memory, fixed-width integers; products in 64 bits, no overflow for any input
 * (tpk_opt refuses a grid whose cells could overflow).
 */
#ifndef TPK_VALVE_TABLE_H
#define TPK_VALVE_TABLE_H

#include <stdint.h>

#define TPK_TABLE_DEPTHS {len(depths_mm)}
#define TPK_TABLE_TEMPERATURES {len(temperatures_dk)}
#define TPK_TOO_SHALLOW ({TOO_SHALLOW})
#define TPK_TOO_DEEP ({TOO_DEEP})
#define TPK_TOO_COLD ({TOO_COLD})
#define TPK_TOO_HOT ({TOO_HOT})
#define TPK_DO_NOT_FIRE ({DO_NOT_FIRE})

/* Grid depths [mm] and air temperatures [0.1 K], strictly increasing. */
static const int32_t tpk_depth_mm[TPK_TABLE_DEPTHS] = {{
    {", ".join(map(str, depths_mm))}
}};
static const int32_t tpk_temperature_dk[TPK_TABLE_TEMPERATURES] = {{
    {", ".join(map(str, temperatures_dk))}
}};

/* Motor steps from fully open at each depth (row) and air temperature (column); TPK_DO_NOT_FIRE at a
 * grid point with no safe setting. */
static const int32_t tpk_steps[TPK_TABLE_DEPTHS][TPK_TABLE_TEMPERATURES] = {{
{_c_rows(steps)}
}};

{C_FLOOR_DIV}
/* Motor steps at a depth [mm] and air temperature [0.1 K]: the grid interpolated bilinearly,
 * rounded half up. Negative codes outside the grid. */
static inline int32_t tpk_motor_steps_2d(int32_t depth_mm, int32_t air_temperature_dk)
{{
    int32_t i = 1, j = 1;
    int64_t da, db, ta, tb, num, den;
    if (depth_mm < tpk_depth_mm[0]) {{
        return TPK_TOO_SHALLOW;
    }}
    if (depth_mm > tpk_depth_mm[TPK_TABLE_DEPTHS - 1]) {{
        return TPK_TOO_DEEP;
    }}
    if (air_temperature_dk < tpk_temperature_dk[0]) {{
        return TPK_TOO_COLD;
    }}
    if (air_temperature_dk > tpk_temperature_dk[TPK_TABLE_TEMPERATURES - 1]) {{
        return TPK_TOO_HOT;
    }}
    while (i < TPK_TABLE_DEPTHS - 1 && depth_mm > tpk_depth_mm[i]) {{
        ++i;
    }}
    while (j < TPK_TABLE_TEMPERATURES - 1 && air_temperature_dk > tpk_temperature_dk[j]) {{
        ++j;
    }}
    da = (int64_t)depth_mm - (int64_t)tpk_depth_mm[i - 1];
    db = (int64_t)tpk_depth_mm[i] - (int64_t)depth_mm;
    ta = (int64_t)air_temperature_dk - (int64_t)tpk_temperature_dk[j - 1];
    tb = (int64_t)tpk_temperature_dk[j] - (int64_t)air_temperature_dk;
    if ((tpk_steps[i - 1][j - 1] == TPK_DO_NOT_FIRE && db * tb != 0)
        || (tpk_steps[i - 1][j] == TPK_DO_NOT_FIRE && db * ta != 0)
        || (tpk_steps[i][j - 1] == TPK_DO_NOT_FIRE && da * tb != 0)
        || (tpk_steps[i][j] == TPK_DO_NOT_FIRE && da * ta != 0)) {{
        return TPK_DO_NOT_FIRE;
    }}
    num = (int64_t)tpk_steps[i - 1][j - 1] * db * tb + (int64_t)tpk_steps[i - 1][j] * db * ta
          + (int64_t)tpk_steps[i][j - 1] * da * tb + (int64_t)tpk_steps[i][j] * da * ta;
    den = (da + db) * (ta + tb);
    return (int32_t)tpk_floor_div(2 * num + den, 2 * den);
}}

#endif /* TPK_VALVE_TABLE_H */
"""


def json_export_2d(meta: Mapping[str, Any], depths_mm: Sequence[int], temperatures_dk: Sequence[int],
                   steps: Sequence[Sequence[int]], limits: Mapping[str, float] | None = None) -> str:
    """The compact, versioned JSON form of the grid (text; layout in ``docs/firmware.md``); ``limits`` as
    in :func:`tpk_opt.deliverables.firmware.c_header`."""
    return json.dumps({
        "format": "tpk_opt-firmware-table-2d", "format_version": JSON_FORMAT_VERSION, "tool_version": __version__,
        "config_sha256": config_digest(meta), "limits": meta.get("limits", {}) if limits is None else limits,
        "deg_per_step": meta.get("motor", {}).get("deg_per_step"),
        "units": {"depth": "mm", "air_temperature": "0.1 K", "steps": "motor steps from fully open"},
        "interpolation": "in the cell [d_a, d_b] x [t_a, t_b]: floor((2 num + den) / (2 den)), num = s_aa (d_b - d)"
                         "(t_b - t) + s_ab (d_b - d)(t - t_a) + s_ba (d - d_a)(t_b - t) + s_bb (d - d_a)(t - t_a), "
                         f"den = (d_b - d_a)(t_b - t_a); {TOO_SHALLOW} above the first depth, {TOO_DEEP} below the "
                         f"last, {TOO_COLD} below the first temperature, {TOO_HOT} above the last; {DO_NOT_FIRE} (do "
                         f"not fire) wherever a corner of the cell whose steps are {DO_NOT_FIRE} has a nonzero weight",
        "do_not_fire": DO_NOT_FIRE,
        "depth_mm": depths_mm, "air_temperature_dk": temperatures_dk, "motor_steps": steps,
    }, separators=(",", ":")) + "\n"


_SELF_TEST_MAIN_2D = """#include <stdio.h>
#include "tpk_valve_table.h"
int main(void)
{
    long d, t;
    while (scanf("%ld %ld", &d, &t) == 2) {
        printf("%ld\\n", (long)tpk_motor_steps_2d((int32_t)d, (int32_t)t));
    }
    return 0;
}
"""


def probe_points(depths_mm: Sequence[int], temperatures_dk: Sequence[int], per_cell: int = 200,
                 seed: int = 0) -> list[tuple[int, int]]:
    """The self-test's points: every grid point and its neighbours, every cell's centre and edge
    midpoints and ``per_cell`` random points in it, and points just outside the grid and at the
    ends of ``int32_t``."""
    rng = random.Random(seed)
    points: set[tuple[int, int]] = set()
    for d in depths_mm:
        for t in temperatures_dk:
            points.update((d + a, t + b) for a in (-1, 0, 1) for b in (-1, 0, 1))
    for d_a, d_b in zip(depths_mm, depths_mm[1:]):
        for t_a, t_b in zip(temperatures_dk, temperatures_dk[1:]):
            md, mt = midpoint(d_a, d_b), midpoint(t_a, t_b)
            points.update({(md, mt), (md, t_a), (md, t_b), (d_a, mt), (d_b, mt)})
            points.update((rng.randint(d_a, d_b), rng.randint(t_a, t_b)) for _ in range(per_cell))
    lo, hi = -(2 ** 31), 2 ** 31 - 1
    edges_d = (lo, depths_mm[0] - 1, depths_mm[-1] + 1, hi)
    edges_t = (lo, temperatures_dk[0] - 1, temperatures_dk[-1] + 1, hi)
    mid_t, mid_d = temperatures_dk[len(temperatures_dk) // 2], depths_mm[len(depths_mm) // 2]
    points.update((d, mid_t) for d in edges_d)
    points.update((mid_d, t) for t in edges_t)
    points.update((d, t) for d in edges_d for t in edges_t)
    return sorted(p for p in points if lo <= p[0] <= hi and lo <= p[1] <= hi)


def self_test_2d(header, depths_mm, temperatures_dk, steps, probes=None):
    """Compile the header and compare ``tpk_motor_steps_2d`` with :func:`motor_steps_2d` at
    :func:`probe_points` (or ``probes``). Returns ``(ok, message)``; ``ok`` is ``None`` when no C
    compiler exists."""
    probes = probe_points(depths_mm, temperatures_dk) if probes is None else list(probes)
    ran = _compile_and_run(header, _SELF_TEST_MAIN_2D, "\n".join(f"{d} {t}" for d, t in probes) + "\n")
    if ran[0] is not True:
        return ran
    got = ran[1]
    expected = [motor_steps_2d(d, t, depths_mm, temperatures_dk, steps) for d, t in probes]
    if len(got) != len(expected):
        return False, "self-test: the compiled program failed"
    bad = [(p, g, e) for p, g, e in zip(probes, got, expected) if g != e]
    if bad:
        (d, t), g, e = bad[0]
        return False, (f"self-test: {len(bad)} point(s) differ, first at {d} mm, {t} (0.1 K): C gives {g}, "
                       f"tpk_opt {e}")
    return True, (f"self-test passed: {len(expected)} points of the {len(depths_mm)} x {len(temperatures_dk)} grid "
                  f"and outside it agree with tpk_opt's rule ({' '.join(C_FLAGS)})"
                  + withheld_note(expected.count(DO_NOT_FIRE), "point"))
