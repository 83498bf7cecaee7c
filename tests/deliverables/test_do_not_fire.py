"""No unsafe setting reaches the carrier: a ``no-safe-setting`` row is a do-not-fire code in the firmware
export, wherever the setting would come from it, and a table that fails the gate is not exported at all.

The rule (:func:`tpk_opt.core.status.withholds_fire`) is checked here on hand-made integer rows against
its definition (the rows the carrier interpolates from at a millimetre, and their weights there), in
Python and in the compiled header; the export and the report of a table that fails the gate exit 1 and
write nothing.
"""
import json
import shutil

import pytest
from conftest import SHIPPED_TABLE, edit_csv
from conftest import run_cli as run

from tpk_opt import read_table
from tpk_opt.config.tablefile import carrier_steps, carrier_steps_2d
from tpk_opt.core.status import SPEED_TOLERANCE_MPS
from tpk_opt.deliverables import firmware, firmware_2d
from tpk_opt.deliverables.firmware import DO_NOT_FIRE

#: The module's checks share their launches (tests/conftest.py's shared_launches).
pytestmark = pytest.mark.usefixtures("shared_launches")

HAS_CC = shutil.which("cc") is not None or shutil.which("gcc") is not None
META = {"limits": {"target_speed_mps": 18.9, "max_overload_g": 70.0}, "motor": {"deg_per_step": 0.01125}}

#: Hand-made rows: do-not-fire rows first, inside (two neighbouring ones and a lone one) and last, rows
#: 1 mm apart, ties of the half-up rounding between two usable rows.
DEPTHS = [1000, 1001, 1500, 1503, 2000, 2001, 2500, 3000, 3007]
STEPS = [DO_NOT_FIRE, 40, 41, DO_NOT_FIRE, DO_NOT_FIRE, 10, 13, DO_NOT_FIRE, 5]


def expected_1d(d):
    """The carrier's return at ``d`` [mm] by the definition: the interpolation between the two rows
    around ``d``, unless a do-not-fire row enters it with a nonzero weight (``d`` not at the other row)."""
    if d < DEPTHS[0]:
        return firmware.TOO_SHALLOW
    if d > DEPTHS[-1]:
        return firmware.TOO_DEEP
    if d in DEPTHS:
        return STEPS[DEPTHS.index(d)]
    i = next(k for k in range(1, len(DEPTHS)) if d < DEPTHS[k])
    if DO_NOT_FIRE in (STEPS[i - 1], STEPS[i]):
        return DO_NOT_FIRE
    return carrier_steps(d, DEPTHS[i - 1], STEPS[i - 1], DEPTHS[i], STEPS[i])


def test_the_rule_withholds_fire_wherever_a_do_not_fire_row_enters_the_interpolation():
    probes = range(DEPTHS[0] - 3, DEPTHS[-1] + 4)
    assert [firmware.motor_steps(d, DEPTHS, STEPS) for d in probes] == [expected_1d(d) for d in probes]
    # never a step count next to a do-not-fire row, and the usable rows still interpolate (rounded up)
    assert firmware.motor_steps(1001, DEPTHS, STEPS) == 40 and firmware.motor_steps(1002, DEPTHS, STEPS) == 40
    assert firmware.motor_steps(2001, DEPTHS, STEPS) == 10 and firmware.motor_steps(2251, DEPTHS, STEPS) == 12
    assert {firmware.motor_steps(d, DEPTHS, STEPS) for d in range(2501, 3007)} == {DO_NOT_FIRE}
    assert firmware.motor_steps(1000, [1000], [DO_NOT_FIRE]) == DO_NOT_FIRE  # a one-row table


@pytest.mark.skipif(not HAS_CC, reason="no C compiler on this machine")
def test_the_header_gives_the_do_not_fire_code_and_its_self_test_covers_it():
    header = firmware.c_header(META, DEPTHS, STEPS)
    assert f"#define TPK_DO_NOT_FIRE ({DO_NOT_FIRE})" in header and "no safe setting in this table: 4" in header
    ok, message = firmware.self_test(header, DEPTHS, STEPS)
    assert ok is True and f"do not fire at {sum(expected_1d(d) == DO_NOT_FIRE for d in range(995, 3013)):,} " \
                          "depth(s)" in message, message
    # a header that interpolated through a do-not-fire row would apply a step count there: the self-test fails
    blind = header.replace("return TPK_DO_NOT_FIRE;\n            }", "}")
    assert blind != header
    ok, message = firmware.self_test(blind, DEPTHS, STEPS)
    assert ok is False and "differ" in message, message


#: A hand-made 3 x 3 grid: one do-not-fire corner in the middle of an edge, one at a grid corner.
GRID_D, GRID_T = [1000, 1010, 1030], [2800, 2806, 2830]
GRID = [[100, 90, DO_NOT_FIRE], [DO_NOT_FIRE, 80, 70], [60, 50, 41]]


def expected_2d(d, t):
    """The 2-D rule by its definition: in the cell holding the point, a do-not-fire corner whose weight
    is not zero there withholds fire; else the bilinear interpolation."""
    i = min(max(next((k for k, x in enumerate(GRID_D) if d <= x), len(GRID_D) - 1), 1), len(GRID_D) - 1)
    j = min(max(next((k for k, x in enumerate(GRID_T) if t <= x), len(GRID_T) - 1), 1), len(GRID_T) - 1)
    (d_a, d_b), (t_a, t_b) = GRID_D[i - 1:i + 1], GRID_T[j - 1:j + 1]
    corners = [(GRID[i - 1][j - 1], (d_b - d) * (t_b - t)), (GRID[i - 1][j], (d_b - d) * (t - t_a)),
               (GRID[i][j - 1], (d - d_a) * (t_b - t)), (GRID[i][j], (d - d_a) * (t - t_a))]
    if any(s == DO_NOT_FIRE and w for s, w in corners):
        return DO_NOT_FIRE
    return carrier_steps_2d(d, t, d_a, d_b, t_a, t_b, *(s for s, _ in corners))


def test_the_2d_rule_withholds_fire_in_every_cell_touching_a_do_not_fire_corner():
    inside = [(d, t) for d in range(GRID_D[0], GRID_D[-1] + 1) for t in range(GRID_T[0], GRID_T[-1] + 1)]
    got = {p: firmware_2d.motor_steps_2d(*p, GRID_D, GRID_T, GRID) for p in inside}
    assert got == {p: expected_2d(*p) for p in inside}
    # the cell [1010, 1030] x [2806, 2830] touches no do-not-fire corner but on its edges: it fires inside
    assert all(got[d, t] >= 0 for d in range(1011, 1031) for t in range(2807, 2831))
    assert got[1010, 2806] == 80 and got[1020, 2806] >= 0 and got[1010, 2803] == DO_NOT_FIRE


@pytest.mark.skipif(not HAS_CC, reason="no C compiler on this machine")
def test_the_2d_header_gives_the_do_not_fire_code_and_its_self_test_covers_it():
    header = firmware_2d.c_header_2d(META, GRID_D, GRID_T, GRID)
    assert f"#define TPK_DO_NOT_FIRE ({DO_NOT_FIRE})" in header
    probes = firmware_2d.probe_points(GRID_D, GRID_T)
    ok, message = firmware_2d.self_test_2d(header, GRID_D, GRID_T, GRID)
    withheld = sum(firmware_2d.motor_steps_2d(d, t, GRID_D, GRID_T, GRID) == DO_NOT_FIRE for d, t in probes)
    assert ok is True and f"do not fire at {withheld:,} point(s)" in message, message
    blind = header.replace("        return TPK_DO_NOT_FIRE;\n    }", "    }")
    assert blind != header
    ok, message = firmware_2d.self_test_2d(blind, GRID_D, GRID_T, GRID)
    assert ok is False and "differ" in message, message


def _one_row(tmp_path, change):
    """The shipped table's 6 bar row alone, changed by ``change(row)`` (its grid declared)."""
    table = read_table(SHIPPED_TABLE)
    row = dict(table.rows[4])
    change(row)
    table.meta["grid"].update(requested_depths_m=[float(row["depth_m"])], inserted_depths_m=[])
    table.rows[:] = [row]
    path = tmp_path / "one.csv"
    table.write(path)
    return path


def test_a_table_that_fails_the_gate_is_neither_exported_nor_reported(capsys, tmp_path):
    """A row relabelled ``ok`` far from the target (the gate's violation): export (C, JSON, with and
    without the self-test) and report exit 1 with the violations, and write nothing."""
    def move(row):
        row["status"] = "overload-limited"  # an ok row: it is not short of the target, one step more open is safe
    path = _one_row(tmp_path, move)
    expected = run(capsys, "check", path)
    assert expected[0] == 1
    violations = [ln for ln in expected[1].splitlines() if ln.startswith("row at depth")]
    assert violations
    for argv in (["export", path, "-o", tmp_path / "t.h"],
                 ["export", path, "--format", "json", "-o", tmp_path / "t.json"],
                 ["export", path, "--self-test", "-o", tmp_path / "t.h"], ["export", path, "-q"],
                 ["report", path, "-o", tmp_path / "r.html"]):
        code, out, err = run(capsys, *argv)
        assert code == 1 and out == "", (argv, out, err)
        assert all(v in err for v in violations) and "fails the gate" in err and "nothing written" in err
    assert not any((tmp_path / name).exists() for name in ("t.h", "t.json", "r.html"))
    code, out, _ = run(capsys, "export", path, "--json", "-q")
    assert code == 1 and json.loads(out)["passed"] is False and json.loads(out)["violations"] == violations


def test_the_exports_limits_are_the_pinned_configurations_not_the_tables(capsys, tmp_path, launcher):
    table = read_table(SHIPPED_TABLE)
    table.meta["limits"]["speed_tolerance_mps"] = 5.0
    table.meta["limits"]["note"] = "typed in"
    path = tmp_path / "loose.csv"
    table.write(path)
    code, out, err = run(capsys, "export", path, "--format", "json", "-q")
    assert code == 0, err
    assert json.loads(out)["limits"] == {"target_speed_mps": launcher.target_speed_mps,
                                         "max_overload_g": launcher.max_overload_g,
                                         "speed_tolerance_mps": SPEED_TOLERANCE_MPS}


def test_a_no_safe_setting_row_is_exported_as_the_do_not_fire_code(tmp_path, launcher):
    """What the export writes for a validated ``no-safe-setting`` row (its steps never reach the header)."""
    from tpk_opt.config.tablefile import validate

    path = edit_csv(SHIPPED_TABLE, tmp_path / "t.csv",
                    lambda header, rows: (header, [r[:header.index("status")] + ["no-safe-setting"]
                                                   + r[header.index("status") + 1:] if i == 4 else r
                                                   for i, r in enumerate(rows)]))
    rows = validate(read_table(path), launcher)
    depths, steps = firmware.integer_rows(rows)
    assert steps[4] == DO_NOT_FIRE and steps[:4] + steps[5:] == [int(r["motor_steps"]) for r in rows[:4] + rows[5:]]
    assert firmware.motor_steps(depths[4], depths, steps) == DO_NOT_FIRE
    assert {firmware.motor_steps(d, depths, steps) for d in range(depths[3] + 1, depths[5])} == {DO_NOT_FIRE}
    assert firmware.motor_steps(depths[3], depths, steps) == steps[3] >= 0
    assert firmware.motor_steps(depths[5], depths, steps) == steps[5] >= 0
