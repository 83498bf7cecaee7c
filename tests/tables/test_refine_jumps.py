"""A jump of the best setting between two branches is bracketed by two rows, not bisected row by row.

Past a launcher's reach two settings far apart can give nearly the same speed, and the best one jumps
from one to the other at some depth (a 324 mm tube at 109.780/109.781 m: 2214 steps at 7.602 m/s,
2889 steps at 7.612 m/s). The world of these tests is synthetic, so that the refinement's bookkeeping
is judged alone: the best setting is 2200 steps above ``JUMP_M`` and 2900 steps below it, and the
carrier's interpolation fails exactly where it spans the jump (a midpoint between rows on different
branches). The refinement must write the two rows at most a millimetre apart around the jump and
nothing else, where bisection level by level wrote a row at every level (about 13 for a 10 m interval).
"""
import math

import pytest

import tpk_opt.tables.refine as refine
from tpk_opt.config.tablefile import depth_mm
from tpk_opt.core.status import Status

JUMP_M = 104.3217


def best_steps(depth_m, smooth=False):
    if smooth:  # no jump: the steps change linearly, 70 steps a metre
        return round(2200 + 70.0 * (depth_m - 100.0))
    return 2200 if depth_m < JUMP_M else 2900


@pytest.fixture()
def world(monkeypatch):
    """The synthetic refinement: rows solved by ``best_steps``, a midpoint failing where its ends lie on
    different branches (or, in the smooth world, never); the solved depths are counted."""
    solved = []
    state = {"smooth": False}

    def solve_columns(variants, depths, robust, memo=None):
        solved.extend(depths)
        return {float(d): [(None, {"depth_m": float(d), "motor_steps": best_steps(d, state["smooth"]),
                                   "status": Status.SPEED_LIMITED})] for d in depths}

    def judge(variants, columns, pairs, candidates, robust, tol):
        return {refine.midpoint_m(a, b) for a, b in pairs
                if (a < JUMP_M) != (b < JUMP_M) and not state["smooth"]}

    monkeypatch.setattr(refine, "solve_columns", solve_columns)
    monkeypatch.setattr(refine, "saturation_depths", lambda variants, columns: [])
    monkeypatch.setattr(refine, "passing_midpoints", lambda variants, columns, pairs, tol: set())
    monkeypatch.setattr(refine, "_judge", judge)
    return solved, state


def columns_at(depths, smooth=False):
    return {float(d): [(None, {"depth_m": float(d), "motor_steps": best_steps(d, smooth),
                               "status": Status.SPEED_LIMITED})] for d in depths}


def test_a_jump_is_bracketed_by_two_rows_a_millimetre_apart(world):
    solved, _ = world
    columns = columns_at([90.0, 100.0, 110.0, 120.0])
    inserted = refine.refine([object()], columns)
    assert len(inserted) == 2
    lo, hi = inserted
    assert lo < JUMP_M <= hi and depth_mm(hi) - depth_mm(lo) == 1
    assert columns[lo][0][1]["motor_steps"] == 2200 and columns[hi][0][1]["motor_steps"] == 2900
    # one midpoint a level on the jump's side (10 m to 1 mm: 14 levels), the three first intervals,
    # and the four intervals next to the bracket, judged at the end
    assert len(solved) <= 3 + math.ceil(math.log2(10_000)) + 4


def test_steps_that_change_on_both_sides_are_not_a_jump(world):
    """In the smooth world the midpoint's steps lie halfway: no side, no jump (an interval that fails
    there is bisected as before)."""
    _, state = world
    state["smooth"] = True
    columns = columns_at([100.0, 110.0], smooth=True)
    middle = columns_at([105.0], smooth=True)[105.0]
    assert refine.jump_side([object()], columns, 100.0, 110.0, middle) is None
    jump = columns_at([100.0, 110.0])
    assert refine.jump_side([object()], jump, 100.0, 110.0, columns_at([105.0])[105.0]) == "left"
    assert refine.jump_side([object()], jump, 100.0, 110.0, columns_at([102.0])[102.0]) == "right"
