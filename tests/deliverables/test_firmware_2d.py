"""The 2-D (depth x air temperature) export: the C99 header's tpk_motor_steps_2d and the JSON grid.

References: the gate's own integer rule (tpk_opt.config.tablefile.carrier_steps_2d) and hand-made
cells whose bilinear value is exactly a half step (rounded up), or outside the grid (negative codes).
"""
import json
import shutil

import pytest

from tpk_opt import TableError
from tpk_opt.config.tablefile import carrier_steps_2d
from tpk_opt.deliverables.firmware import C_FLAGS, compile_and_run
from tpk_opt.deliverables.firmware_2d import (
    TOO_COLD,
    TOO_DEEP,
    TOO_HOT,
    TOO_SHALLOW,
    c_header_2d,
    integer_grid,
    json_export_2d,
    motor_steps_2d,
    probe_points,
    self_test_2d,
)

needs_cc = pytest.mark.skipif(shutil.which("cc") is None and shutil.which("gcc") is None, reason="no C compiler")
META = {"config": {"x": 1}, "valve": {}, "limits": {"target_speed_mps": 18.9, "max_overload_g": 70.0},
        "motor": {"deg_per_step": 0.01125}}


def _rows(depths_mm, temps_dk, steps):
    return [{"depth_m": d / 1000.0, "air_temperature_k": t / 10.0, "motor_steps": steps[i][j], "status": "ok"}
            for i, d in enumerate(depths_mm) for j, t in enumerate(temps_dk)]


#: A grid with steps of both signs of slope, unequal cells and large values (2800 steps).
DEPTHS, TEMPS = [9817, 20000, 20003, 55551, 99353], [2780, 2855, 2930, 3080]
STEPS = [[2500, 2561, 2630, 2799], [1990, 2050, 2101, 2240], [1989, 2049, 2100, 2239], [900, 960, 1015, 1150],
         [0, 0, 13, 120]]


def test_the_grid_comes_back_in_integer_units():
    depths, temps, steps = integer_grid(_rows(DEPTHS, TEMPS, STEPS))
    assert (depths, temps, steps) == (DEPTHS, TEMPS, STEPS)


def test_the_reference_is_the_gates_rule_and_codes_are_negative_outside():
    assert motor_steps_2d(20001, 2900, DEPTHS, TEMPS, STEPS) == carrier_steps_2d(
        20001, 2900, 20000, 20003, 2855, 2930, 2050, 2101, 2049, 2100)
    assert motor_steps_2d(DEPTHS[0], TEMPS[0], DEPTHS, TEMPS, STEPS) == STEPS[0][0]
    assert motor_steps_2d(DEPTHS[-1], TEMPS[-1], DEPTHS, TEMPS, STEPS) == STEPS[-1][-1]
    assert motor_steps_2d(DEPTHS[0] - 1, TEMPS[0] - 1, DEPTHS, TEMPS, STEPS) == TOO_SHALLOW  # depth first
    assert motor_steps_2d(DEPTHS[-1] + 1, 2900, DEPTHS, TEMPS, STEPS) == TOO_DEEP
    assert motor_steps_2d(30000, TEMPS[0] - 1, DEPTHS, TEMPS, STEPS) == TOO_COLD
    assert motor_steps_2d(30000, TEMPS[-1] + 1, DEPTHS, TEMPS, STEPS) == TOO_HOT
    assert min(TOO_SHALLOW, TOO_DEEP, TOO_COLD, TOO_HOT) < 0 and len({TOO_SHALLOW, TOO_DEEP, TOO_COLD, TOO_HOT}) == 4


#: Cells whose bilinear value is exactly k + 1/2 somewhere: (corner steps s_aa, s_ab, s_ba, s_bb on a
#: 2 mm x 2 dK cell, the point, the value rounded half up).
TIES = [((0, 1, 0, 1), (1, 1), 1),   # halfway along the temperature: 0.5 -> 1
        ((0, 0, 1, 1), (1, 0), 1),   # halfway along the depth: 0.5 -> 1
        ((0, 0, 0, 2), (1, 1), 1),   # the centre: 2/4 = 0.5 -> 1
        ((5, 5, 5, 6), (1, 2), 6),   # 5.5 -> 6
        ((0, 0, 0, 1), (1, 1), 0)]   # 0.25 -> 0


@pytest.mark.parametrize("corners, point, value", TIES)
def test_half_steps_round_up(corners, point, value):
    steps = [[corners[0], corners[1]], [corners[2], corners[3]]]
    assert motor_steps_2d(1000 + point[0], 2900 + point[1], [1000, 1002], [2900, 2902], steps) == value


@needs_cc
def test_the_header_compiles_strictly_and_equals_the_rule_everywhere():
    header = c_header_2d(META, DEPTHS, TEMPS, STEPS)
    ok, message = self_test_2d(header, DEPTHS, TEMPS, STEPS)
    assert ok is True, message
    assert "-std=c99 -Wall -Wextra -Werror -pedantic" in " ".join(C_FLAGS)
    probes = probe_points(DEPTHS, TEMPS)
    assert len(probes) > 2000 and (-(2 ** 31), -(2 ** 31)) in probes and (2 ** 31 - 1, 2 ** 31 - 1) in probes


@needs_cc
def test_the_header_rounds_the_hand_made_ties_up():
    main = ('#include <stdio.h>\n#include "tpk_valve_table.h"\nint main(void) { long d, t; '
            'while (scanf("%ld %ld", &d, &t) == 2) printf("%ld\\n", (long)tpk_motor_steps_2d((int32_t)d, (int32_t)t));'
            ' return 0; }\n')
    for corners, point, value in TIES:
        steps = [[corners[0], corners[1]], [corners[2], corners[3]]]
        header = c_header_2d(META, [1000, 1002], [2900, 2902], steps)
        ok, got = compile_and_run(header, main, f"{1000 + point[0]} {2900 + point[1]}\n999 2900\n1000 2903\n")
        assert ok is True and got == [value, TOO_SHALLOW, TOO_HOT]


def test_the_json_holds_the_same_grid():
    data = json.loads(json_export_2d(META, DEPTHS, TEMPS, STEPS))
    assert data["format"] == "tpk_opt-firmware-table-2d"
    assert (data["depth_mm"], data["air_temperature_dk"], data["motor_steps"]) == (DEPTHS, TEMPS, STEPS)
    assert data["units"] == {"depth": "mm", "air_temperature": "0.1 K", "steps": "motor steps from fully open"}


def test_grids_that_cannot_be_exported_are_refused():
    with pytest.raises(TableError, match="two depths and two air temperatures"):
        integer_grid(_rows([1000], [2900, 2910], [[1, 2]]))
    rows = _rows(DEPTHS, TEMPS, STEPS)[:-1]
    with pytest.raises(TableError, match="not one per depth and air temperature"):
        integer_grid(rows)
    failed = _rows(DEPTHS, TEMPS, STEPS)
    failed[3]["status"] = "solver-failed"
    with pytest.raises(TableError, match="row 4 is solver-failed"):
        integer_grid(failed)
    with pytest.raises(TableError, match="too large for the header's 64-bit arithmetic"):
        integer_grid(_rows([0, 2 ** 31 - 1], [-(2 ** 31), 2 ** 31 - 1], [[2 ** 30, 0], [0, 2 ** 30]]))


def test_a_grid_whose_denominator_alone_could_overflow_is_refused():
    """All steps 0 (the numerator vanishes) but 2 (d_b - d_a)(t_b - t_a) >= 2^63: the header forms it."""
    with pytest.raises(TableError, match="64-bit arithmetic"):
        integer_grid(_rows([-(2 ** 31), 2 ** 31 - 1], [0, 2 ** 31 - 1], [[0, 0], [0, 0]]))
