"""The lookup table as the carrier's controller receives it: a C99 header or a compact JSON file.

Integer units: row depths in millimetres, motor steps as whole numbers. A
table's rows are written in these units already (:data:`tpk_opt.config.tablefile.FORMAT_VERSION`
4), so nothing is rounded here and the header applies the rule the gate
certified (:func:`tpk_opt.config.carrier.carrier_steps`), in the same integer
arithmetic: between rows ``(d_a, s_a)`` and ``(d_b, s_b)``, ``D = d_b - d_a``::

    steps(d) = s_a + floor((2 (s_b - s_a) (d - d_a) + D) / (2 D))

which is ``s_a + (s_b - s_a)(d - d_a)/D`` rounded half up, exactly. The
products are formed in 64 bits (``|s_b - s_a| < 2^31``, ``d - d_a <= D <
2^32``), so no ``int32_t`` input overflows; a depth outside the table's range
returns :data:`TOO_SHALLOW` or :data:`TOO_DEEP`. A ``no-safe-setting`` row (no step
count gets the vehicle out under the limit there) is exported as :data:`DO_NOT_FIRE`
in place of its steps, and the header returns :data:`DO_NOT_FIRE` at every depth
whose setting would come from it: the row's own depth and every depth strictly
between it and its neighbours (:func:`tpk_opt.core.status.withholds_fire`), never a
step count. :func:`motor_steps` is the same rule on the exported rows (it calls the
gate's :func:`~tpk_opt.config.carrier.carrier_steps`), the reference of ``--self-test``.
"""
from __future__ import annotations

import bisect
import json
import os
import shutil
import subprocess
import tempfile
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from tpk_opt._version import __version__
from tpk_opt.config.carrier import INTERPOLATION, carrier_steps, linear_weights
from tpk_opt.config.carrier import depth_mm as row_depth_mm
from tpk_opt.config.digest import config_digest
from tpk_opt.core.errors import InputError, TableError
from tpk_opt.core.status import SPEED_TOLERANCE_MPS, Status, withholds_fire

if TYPE_CHECKING:
    from tpk_opt.config.params import Launcher
    from tpk_opt.config.tablefile import TableRow

#: Returned for a depth shallower than the first row.
TOO_SHALLOW = -1
#: Returned for a depth deeper than the last row.
TOO_DEEP = -2
#: Returned (and exported in place of a row's steps) where the setting would come from a
#: ``no-safe-setting`` row: the carrier must not fire (shared by the 1-D and the 2-D header).
DO_NOT_FIRE = -5
#: Version of the JSON export's layout (``docs/firmware.md``; 2: a ``no-safe-setting`` row's steps are
#: :data:`DO_NOT_FIRE`).
JSON_FORMAT_VERSION = 2
#: The header's floor division (shared by the 1-D and the 2-D header).
C_FLOOR_DIV = """/* floor(num / den) for den > 0 (C division truncates towards zero). */
static inline int64_t tpk_floor_div(int64_t num, int64_t den)
{
    int64_t q = num / den;
    return (num % den != 0 && num < 0) ? q - 1 : q;
}
"""
#: Flags the self-test compiles the header with.
C_FLAGS = ("-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic", "-O1")


def exported_steps(row: TableRow) -> int:
    """A validated row's steps as the carrier receives them: :data:`DO_NOT_FIRE` for a
    ``no-safe-setting`` row (the carrier never applies its steps), else its motor steps."""
    return DO_NOT_FIRE if row["status"] == Status.NO_SAFE_SETTING else int(row["motor_steps"])


def fires(weights: Sequence[float], steps: Sequence[int]) -> bool:
    """Whether the carrier fires at a point it interpolates from exported ``steps`` with ``weights``
    (the one rule, :func:`tpk_opt.core.status.withholds_fire`, on the exported integers)."""
    return not withholds_fire(weights, [Status.NO_SAFE_SETTING if s == DO_NOT_FIRE else None for s in steps])


def integer_rows(rows: Sequence[TableRow]) -> tuple[list[int], list[int]]:
    """``(depths_mm, steps)`` of validated table rows, in integer units (a ``no-safe-setting`` row's
    steps :data:`DO_NOT_FIRE`, :func:`exported_steps`).

    Raises
    ------
    TableError
        A 2-D table, a ``solver-failed`` row, or two rows within the same millimetre.
    """
    if "air_temperature_k" in rows[0]:
        raise TableError("a 2-D (depth x temperature) table cannot be exported: export one temperature's table")
    for i, r in enumerate(rows, 1):
        if r["status"] == Status.SOLVER_FAILED:
            raise TableError(f"row {i} is solver-failed: no setting to export")
    depths = [row_depth_mm(r["depth_m"]) for r in rows]
    for i, d in enumerate(depths, 1):
        if d is None:
            raise TableError(f"row {i}: depth_m = {rows[i - 1]['depth_m']:.10g} is not a whole millimetre")
    steps = [exported_steps(r) for r in rows]
    for i in range(1, len(depths)):
        if depths[i] <= depths[i - 1]:
            raise TableError(f"rows {i} and {i + 1} round to the same millimetre ({depths[i]} mm)")
    if depths[-1] - depths[0] >= 2 ** 31 or depths[0] < -(2 ** 31) or depths[-1] >= 2 ** 31:
        raise TableError("the table's depths do not fit int32_t millimetres")
    return depths, steps


def motor_steps(depth_mm: int, depths_mm: Sequence[int], steps: Sequence[int]) -> int:
    """The rule of the exported table at an integer depth [mm] (Python reference of the C function):
    the carrier's interpolation, :data:`DO_NOT_FIRE` where it would come from a ``no-safe-setting``
    row, the out-of-range codes outside the rows."""
    if depth_mm < depths_mm[0]:
        return TOO_SHALLOW
    if depth_mm > depths_mm[-1]:
        return TOO_DEEP
    i = bisect.bisect_left(depths_mm, depth_mm)
    if i == 0:
        return steps[0]
    d_a, d_b = depths_mm[i - 1], depths_mm[i]
    if not fires(linear_weights(depth_mm, d_a, d_b), (steps[i - 1], steps[i])):
        return DO_NOT_FIRE
    return carrier_steps(depth_mm, d_a, steps[i - 1], d_b, steps[i])


def _c_array(values):
    lines, line = [], "    "
    for v in values:
        item = f"{v}, "
        if len(line) + len(item) > 100:
            lines.append(line.rstrip())
            line = "    "
        line += item
    lines.append(line.rstrip().rstrip(","))
    return "\n".join(lines)


def pinned_limits(launcher: Launcher) -> dict[str, float]:
    """The limits an export states: the pinned configuration's (``launcher``), never the table's
    ``meta.limits`` (which the gate does not trust)."""
    return {"target_speed_mps": launcher.target_speed_mps, "max_overload_g": launcher.max_overload_g,
            "speed_tolerance_mps": SPEED_TOLERANCE_MPS}


def c_header(meta: Mapping[str, Any], depths_mm: Sequence[int], steps: Sequence[int],
             limits: Mapping[str, float] | None = None) -> str:
    """A self-contained C99 header with the table and ``tpk_motor_steps`` (text).

    ``limits`` (:func:`pinned_limits`) are stated in its comment; default the table's ``meta.limits``.
    """
    lim = meta.get("limits", {}) if limits is None else limits
    withheld = sum(s == DO_NOT_FIRE for s in steps)
    return f"""/*
 * tpk_valve_table.h: valve-angle lookup table of a compressed-air launcher.
 * Generated by tpk_opt {__version__}; do not edit.
 *
 * Configuration digest (SHA-256 of meta.config and meta.valve): {config_digest(meta)}
 * Limits: target exit speed {lim.get("target_speed_mps")} m/s, peak overload <= {lim.get("max_overload_g")} g.
 * Motor: {meta.get("motor", {}).get("deg_per_step")} deg of ball per step; 0 steps = fully open.
 * Rows: {len(depths_mm)}, depths {depths_mm[0]} ... {depths_mm[-1]} mm.
 * Between rows: {INTERPOLATION}
 *   (integer rule: s_a + floor((2 (s_b - s_a) (d - d_a) + D) / (2 D)), D = d_b - d_a).
 * Outside the rows' depth range tpk_motor_steps returns TPK_TOO_SHALLOW or TPK_TOO_DEEP.
 * TPK_DO_NOT_FIRE where the setting would come from a row with no safe setting (steps TPK_DO_NOT_FIRE:
 *   no step count gets the vehicle out under the limit there): at that row's depth and every depth
 *   between it and its neighbours. Rows with no safe setting in this table: {withheld}.
 * C99, no dynamic memory, fixed-width integers; products in 64 bits, no overflow for any input.
 * Include it in any number of translation units: the functions are static inline (no warning
 * where they are not called), the tables static const.
 */
#ifndef TPK_VALVE_TABLE_H
#define TPK_VALVE_TABLE_H

#include <stdint.h>

#define TPK_TABLE_ROWS {len(depths_mm)}
#define TPK_TOO_SHALLOW ({TOO_SHALLOW})
#define TPK_TOO_DEEP ({TOO_DEEP})
#define TPK_DO_NOT_FIRE ({DO_NOT_FIRE})

/* Row depths [mm], strictly increasing. */
static const int32_t tpk_depth_mm[TPK_TABLE_ROWS] = {{
{_c_array(depths_mm)}
}};

/* Motor steps from fully open at each row; TPK_DO_NOT_FIRE at a row with no safe setting. */
static const int32_t tpk_steps[TPK_TABLE_ROWS] = {{
{_c_array(steps)}
}};

{C_FLOOR_DIV}
/* Motor steps at a depth [mm]: the table's rows interpolated linearly in depth, rounded half up.
 * Returns TPK_TOO_SHALLOW (< first row) or TPK_TOO_DEEP (> last row) outside the table, and
 * TPK_DO_NOT_FIRE where a row it interpolates from (with a nonzero weight) has no safe setting.
 * Launch only on a result >= 0. */
static inline int32_t tpk_motor_steps(int32_t depth_mm)
{{
    int32_t i;
    if (depth_mm < tpk_depth_mm[0]) {{
        return TPK_TOO_SHALLOW;
    }}
    if (depth_mm > tpk_depth_mm[TPK_TABLE_ROWS - 1]) {{
        return TPK_TOO_DEEP;
    }}
    for (i = 1; i < TPK_TABLE_ROWS; ++i) {{
        if (depth_mm <= tpk_depth_mm[i]) {{
            int64_t span = (int64_t)tpk_depth_mm[i] - (int64_t)tpk_depth_mm[i - 1];
            int64_t num;
            if ((tpk_steps[i - 1] == TPK_DO_NOT_FIRE && depth_mm != tpk_depth_mm[i])
                || (tpk_steps[i] == TPK_DO_NOT_FIRE && depth_mm != tpk_depth_mm[i - 1])) {{
                return TPK_DO_NOT_FIRE;
            }}
            num = 2 * ((int64_t)tpk_steps[i] - (int64_t)tpk_steps[i - 1])
                  * ((int64_t)depth_mm - (int64_t)tpk_depth_mm[i - 1]) + span;
            return (int32_t)((int64_t)tpk_steps[i - 1] + tpk_floor_div(num, 2 * span));
        }}
    }}
    return tpk_steps[0];
}}

#endif /* TPK_VALVE_TABLE_H */
"""


def json_export(meta: Mapping[str, Any], depths_mm: Sequence[int], steps: Sequence[int],
                limits: Mapping[str, float] | None = None) -> str:
    """The compact, versioned JSON form (text; layout in ``docs/firmware.md``); ``limits`` as in
    :func:`c_header`."""
    return json.dumps({
        "format": "tpk_opt-firmware-table", "format_version": JSON_FORMAT_VERSION, "tool_version": __version__,
        "config_sha256": config_digest(meta), "limits": meta.get("limits", {}) if limits is None else limits,
        "deg_per_step": meta.get("motor", {}).get("deg_per_step"),
        "units": {"depth": "mm", "steps": "motor steps from fully open"},
        "interpolation": "steps = s_a + floor((2 (s_b - s_a) (d - d_a) + D) / (2 D)), D = d_b - d_a; "
                         f"{TOO_SHALLOW} above the first row, {TOO_DEEP} below the last; {DO_NOT_FIRE} (do not "
                         f"fire) at a row whose steps are {DO_NOT_FIRE} and at every depth strictly between it "
                         "and its neighbours",
        "do_not_fire": DO_NOT_FIRE,
        "depth_mm": depths_mm, "motor_steps": steps,
    }, separators=(",", ":")) + "\n"


_SELF_TEST_MAIN = """#include <stdio.h>
#include "tpk_valve_table.h"
int main(void)
{
    long d;
    while (scanf("%ld", &d) == 1) {
        printf("%ld\\n", (long)tpk_motor_steps((int32_t)d));
    }
    return 0;
}
"""


#: Most depths the self-test probes (every millimetre of 10 km: a launcher serves far less).
MAX_SELF_TEST_PROBES = 10_000_000


def check_self_test_size(depths_mm: Sequence[int], margin_mm: int = 5, probe_mm: Sequence[int] | None = None) -> None:
    """Raise :class:`InputError` (naming ``depths_mm``) before anything is allocated if the
    self-test would probe more than :data:`MAX_SELF_TEST_PROBES` depths."""
    count = len(probe_mm) if probe_mm is not None else depths_mm[-1] - depths_mm[0] + 2 * margin_mm + 1
    if count > MAX_SELF_TEST_PROBES:
        raise InputError(f"depths_mm: the rows span {depths_mm[0]} ... {depths_mm[-1]} mm: the self-test would "
                         f"probe {count:,} depths (every millimetre), more than {MAX_SELF_TEST_PROBES:,}")


def self_test(header, depths_mm, steps, margin_mm=5, probe_mm=None):
    """Compile the header and compare ``tpk_motor_steps`` with :func:`motor_steps`.

    Parameters
    ----------
    header : str
        The C header (:func:`c_header`).
    depths_mm, steps : list of int
        The exported rows (the reference rule is applied to them).
    margin_mm : int
        Also test this many millimetres outside each end of the range.
    probe_mm : list of int, optional
        The depths to test [mm]; default every millimetre of the range and the margins.

    Returns
    -------
    (ok, message) : (bool or None, str)
        ``None`` when no C compiler exists (nothing was tested).

    Raises
    ------
    InputError
        More than :data:`MAX_SELF_TEST_PROBES` depths to probe (checked before anything is
        allocated: :func:`check_self_test_size`).
    """
    check_self_test_size(depths_mm, margin_mm, probe_mm)
    probes = list(range(depths_mm[0] - margin_mm, depths_mm[-1] + margin_mm + 1)) if probe_mm is None else probe_mm
    probes = [d for d in probes if -(2 ** 31) <= d < 2 ** 31]
    ran = compile_and_run(header, _SELF_TEST_MAIN, "\n".join(map(str, probes)) + "\n")
    if ran[0] is not True:
        return ran
    got = ran[1]
    expected = [motor_steps(d, depths_mm, steps) for d in probes]
    if len(got) != len(expected):
        return False, "self-test: the compiled program failed"
    bad = [(d, g, e) for d, g, e in zip(probes, got, expected) if g != e]
    if bad:
        d, g, e = bad[0]
        return False, f"self-test: {len(bad)} depth(s) differ, first at {d} mm: C gives {g}, tpk_opt {e}"
    return True, (f"self-test passed: {len(expected)} depths ({min(probes)} ... {max(probes)} mm) agree with "
                  f"tpk_opt's rule ({' '.join(C_FLAGS)})" + withheld_note(expected.count(DO_NOT_FIRE), "depth"))


def withheld_note(count: int, what: str) -> str:
    """The self-test's words on the do-not-fire points it compared (none: nothing)."""
    return f"; do not fire at {count:,} {what}(s) (no safe setting)" if count else ""


def compile_and_run(header, main_c, stdin):
    """Compile ``main_c`` with the header as ``tpk_valve_table.h`` (:data:`C_FLAGS`) and run it on
    ``stdin``: ``(True, [int, ...])`` its output, ``(None, message)`` without a C compiler,
    ``(False, message)`` when it does not compile or fails."""
    cc = shutil.which(os.environ.get("CC", "cc")) or shutil.which("gcc")
    if cc is None:
        return None, "self-test skipped: no C compiler found (set CC, or install cc/gcc)"
    with tempfile.TemporaryDirectory(prefix="tpk_opt_selftest_") as tmp:
        tmp = Path(tmp)
        (tmp / "tpk_valve_table.h").write_text(header)
        (tmp / "main.c").write_text(main_c)
        built = subprocess.run([cc, *C_FLAGS, str(tmp / "main.c"), "-o", str(tmp / "selftest")],
                               capture_output=True, text=True, check=False)
        if built.returncode != 0:
            first = (built.stderr.strip().splitlines() or ["no message"])[0]
            return False, f"self-test: the header does not compile with {' '.join(C_FLAGS)}: {first}"
        ran = subprocess.run([str(tmp / "selftest")], input=stdin, capture_output=True, text=True, check=False)
    if ran.returncode != 0:
        return False, "self-test: the compiled program failed"
    return True, [int(v) for v in ran.stdout.split()]
