"""2-D tables refined until they pass: depths and air temperatures inserted, the grid rectangular.

The refinement judges the points the carrier interpolates between temperature columns (cell
centres, points halfway between columns at every row depth) against each point's own best
setting; the gate (an independent re-simulation) then checks the table with nothing excused.
"""
import os

import pytest

from tpk_opt import Launcher, build_table, check_table
from tpk_opt.tables.refine import solve_columns
from tpk_opt.tables.refine_2d import judge_between_columns


def _rectangular(table):
    depths = {r["depth_m"] for r in table.rows}
    temps = {r["air_temperature_k"] for r in table.rows}
    return len(table.rows) == len(depths) * len(temps) == len({(r["depth_m"], r["air_temperature_k"])
                                                                for r in table.rows})


def test_a_coarse_grid_across_the_saturation_depth_fails_between_its_columns():
    """90 and 99 m at 278 and 308 K: the open valve reaches the target at 90 m and not at 99 m, and the
    saturation depth moves with the temperature, so the cell's centre and the point between the
    columns at 99 m miss."""
    la = Launcher.default()
    variants = [la.replace(air_temperature_k=t) for t in (278.0, 308.0)]
    columns = solve_columns(variants, [90.0, 99.0], False)
    bad = judge_between_columns(lambda t: la.replace(air_temperature_k=t), [90.0, 99.0], [278.0, 308.0], columns,
                                False)
    assert ("cell", 94.5, 293.0) in bad and ("temperature", 99.0, 293.0) in bad


def test_a_shallow_2d_table_needs_nothing_inserted_and_passes():
    table = build_table(Launcher.default(), depths_m=[10.0, 20.0, 30.0], temperatures_k=[278.0, 293.0, 308.0])
    grid = table.meta["grid"]
    assert grid["inserted_temperatures_k"] == [] and grid["inserted_depths_m"] == []
    assert grid["temperatures_k"] == grid["requested_temperatures_k"] == [278.0, 293.0, 308.0]
    assert _rectangular(table) and check_table(table, Launcher.default()).passed


def _every_step_passed(report):
    """The check with ``every_step`` passed, its standard points and its every-step points among them."""
    kinds = {p.kind for p in report.points}
    assert report.passed and report.every_step, [v for _, v in report.violations()][:3]
    assert {"row", "midpoint", "cell-centre", "temperature-point", "step-bound"} <= kinds
    assert all(p.bounds and p.notes for p in report.points if p.kind == "step-bound")


#: ``--every-step`` of the default 2-D table costs about 2.5 min more than its plain check (12,695
#: bound points; docs/gate.md): over the CI budget, so the slow job runs it with
#: ``TPK_OPT_EVERY_STEP_2D=1`` only.
EVERY_STEP_DEFAULT_2D = os.environ.get("TPK_OPT_EVERY_STEP_2D") == "1"


@pytest.mark.extended  # about 55 s
def test_the_default_2d_table_is_refined_until_it_passes_the_gate():
    """``tpk-opt table --temperatures 278:308:15`` (34 s): it once failed its own check at a cell
    centre (96.25 m) and between columns (99.35 m). With ``TPK_OPT_EVERY_STEP_2D=1`` the check
    is ``--every-step`` (its points include the plain check's)."""
    la = Launcher.default()
    table = build_table(la, temperatures_k=[278.0, 293.0, 308.0])
    grid = table.meta["grid"]
    assert _rectangular(table) and grid["inserted_temperatures_k"] and grid["inserted_depths_m"]
    assert sorted(grid["temperatures_k"]) == sorted(grid["requested_temperatures_k"] + grid["inserted_temperatures_k"])
    report = check_table(table, la, every_step=EVERY_STEP_DEFAULT_2D)
    assert report.passed, [v for _, v in report.violations()][:3]
    assert not report.problems
    if EVERY_STEP_DEFAULT_2D:
        _every_step_passed(report)


@pytest.mark.parametrize("every_step", [pytest.param(False, marks=pytest.mark.slow),
                                        pytest.param(True, marks=pytest.mark.extended)])
def test_a_robust_2d_table_passes_the_robust_gate(every_step):
    """10-50 m at 278 and 308 K, every corner of the tolerance box (5 s), and with ``-m extended``
    every step (about 30 s more for --every-step's 5,440 bound points; across the saturation depth a
    robust 2-D table does not converge yet: its rows are all robust-limited there)."""
    la = Launcher.default()
    table = build_table(la, depths_m=[10.0, 30.0, 50.0], temperatures_k=[278.0, 308.0], robust=True)
    assert _rectangular(table) and table.meta["robust"]
    report = check_table(table, la, robust=True, every_step=every_step)  # every_step: the plain points too
    assert report.passed and report.robust, [v for _, v in report.violations()][:3]
    if every_step:
        _every_step_passed(report)


@pytest.mark.parametrize("cap", ["rounds", "intervals"])
def test_a_refinement_stopped_at_its_caps_says_so(monkeypatch, cap):
    """90 and 99 m at 278 and 308 K fail between their columns (the saturation depth moves with the
    temperature): with one round, or with no cell and no pair of columns wide enough to split, the
    refinement stops with points still failing and warns; the table is still written (complete and
    rectangular), for ``tpk-opt check`` to judge."""
    from tpk_opt.core.errors import RefinementWarning
    from tpk_opt.tables import refine_2d

    if cap == "rounds":
        monkeypatch.setattr(refine_2d, "MAX_ROUNDS", 1)
    else:
        monkeypatch.setattr(refine_2d, "MIN_TEMPERATURE_INTERVAL_K", 100.0)
        monkeypatch.setattr(refine_2d, "MIN_INTERVAL_M", 100.0)
    with pytest.warns(RefinementWarning, match="limit of 1 round" if cap == "rounds" else "nothing left to insert"):
        table = build_table(Launcher.default(), depths_m=[90.0, 99.0], temperatures_k=[278.0, 308.0])
    assert _rectangular(table)
    if cap == "intervals":
        assert table.meta["grid"]["inserted_temperatures_k"] == []
