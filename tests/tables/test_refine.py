"""The refinement's midpoints: judged at the carrier's steps alone where both rows meet the target.

The reference is the refinement that solves every midpoint as a row of its own before judging it
(``refine.passing_midpoints`` replaced by one that lets no midpoint pass unsolved): the tables must
be the same, row for row, with fewer rows solved.
"""
import dataclasses

import pytest

import tpk_opt.tables.refine as refine
from tpk_opt import build_table
from tpk_opt.core.status import Status
from tpk_opt.tables.refine import REFINE_SPEED_TOL_MPS, midpoint_m, passing_midpoints, solve_columns


@pytest.fixture()
def solved_depths(monkeypatch):
    """Counts the depths the refinement solves as rows."""
    count = []

    def counted(variants, depths, robust, memo=None):
        count.append(len(depths))
        return solve_columns(variants, depths, robust, memo)

    monkeypatch.setattr(refine, "solve_columns", counted)
    return count


def _every_midpoint_solved(monkeypatch):
    monkeypatch.setattr(refine, "passing_midpoints", lambda variants, columns, pairs, tol: set())


@pytest.mark.parametrize("depths_m, inserts", [
    (list(range(10, 99, 4)), False),  # 23 rows 4 m apart: every midpoint of two ok rows passes
    ([10.0, 40.0, 70.0, 98.0], True),  # rows 30 m apart: the carrier misses between them, rows inserted
    # (both tables also insert the depth where the open valve just reaches the target, 97.568 m)
])
def test_midpoints_between_ok_rows_are_solved_only_where_the_carrier_misses(launcher, solved_depths, monkeypatch,
                                                                             depths_m, inserts):
    quick = build_table(launcher, depths_m=depths_m)
    n_quick = sum(solved_depths)
    solved_depths.clear()
    _every_midpoint_solved(monkeypatch)
    full = build_table(launcher, depths_m=depths_m)
    # the same rows; an inserted row's IPOPT optimum may differ in the last digits, as IPOPT
    # warm-starts it from a neighbour solved in the same batch
    assert [(r["depth_m"], r["motor_steps"], r["status"]) for r in quick.rows] == [
        (r["depth_m"], r["motor_steps"], r["status"]) for r in full.rows]
    for q, f in zip(quick.rows, full.rows):
        for key in ("exit_speed_mps", "peak_overload_g", "optimal_area_mm2"):
            assert q[key] == pytest.approx(f[key], rel=1e-9)
    assert quick.meta["grid"]["inserted_depths_m"] == full.meta["grid"]["inserted_depths_m"]
    assert (len(quick.meta["grid"]["inserted_depths_m"]) > 1) == inserts
    assert n_quick < sum(solved_depths)
    if not inserts:  # only the interval at the depth where the open valve saturates is solved
        ok = sum(r["status"] == Status.OK for r in quick.rows)
        assert n_quick <= sum(solved_depths) - (ok - 2)


def test_a_midpoint_passes_unsolved_only_within_the_tolerance_and_under_the_limit(launcher):
    depths = [50.0, 52.0, 54.0]
    columns = solve_columns([launcher], depths, robust=False)
    pairs = [(50.0, 52.0), (52.0, 54.0)]
    assert passing_midpoints([launcher], columns, pairs, REFINE_SPEED_TOL_MPS) == set(pairs)
    # the carrier 40 steps more open between 50 and 52 m: faster than the target by more than the
    # tolerance (about 0.5 m/s), so that midpoint goes to the full judgement with its own row
    setting, row = columns[50.0][0]
    columns[50.0] = [(setting, {**row, "motor_steps": row["motor_steps"] - 80})]
    assert passing_midpoints([launcher], columns, pairs, REFINE_SPEED_TOL_MPS) == {(52.0, 54.0)}
    # with a limit just under the midpoint's peak the carrier's own steps do not pass either
    peak = columns[52.0][0][1]["peak_overload_g"]
    tight = {d: [(dataclasses.replace(s, max_overload_g=peak - 0.5), r)] for d, [(s, r)] in columns.items()}
    assert (52.0, 54.0) not in passing_midpoints([launcher], tight, pairs, REFINE_SPEED_TOL_MPS)
    # a pair with a row that does not meet the target is never judged unsolved
    setting, row = columns[54.0][0]
    columns[54.0] = [(setting, {**row, "status": Status.VALVE_LIMITED})]
    assert passing_midpoints([launcher], columns, pairs, REFINE_SPEED_TOL_MPS) == set()
    assert midpoint_m(50.0, 52.0) == 51.0


@pytest.mark.extended  # over CI's budget (about 40 s): two deep rows of a 324 mm tube whose launches stall
def test_a_slow_rows_midpoint_is_judged_by_an_adaptive_launch_like_its_row(recwarn):
    """A slow row states its adaptive figures (tpk_opt.tables.confirm), so the carrier's steps between two
    slow rows are judged by an adaptive launch too. The 324 mm tube (250 kg, 3 m stroke, 12 m/s, 40 g) at
    240 and 250 m: speed-limited rows 3.89 and 3.94 m/s whose launches stall; the midpoint's launch on the
    fixed grid (which follows no stall) missed its own row's adaptive speed by more than the refinement's
    tolerance, and the refinement bisected to its budget (22 rows, a RefinementWarning, 240 s under load).
    Judged like against like the interval needs no row, and the table passes its check."""
    from conftest import tube_324

    from tpk_opt.gate.check import check_table

    la = tube_324()
    table = build_table(la, depths_m=[240.0, 250.0])
    assert len(table.rows) <= 3 and not [w for w in recwarn if "refinement" in str(w.message)]
    assert {r["status"] for r in table.rows} == {Status.SPEED_LIMITED}
    report = check_table(table, la)
    assert report.passed, [v for _, v in report.violations()][:3]
