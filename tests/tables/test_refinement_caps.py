"""Every refinement of a table stops at its caps by one policy (:mod:`tpk_opt.tables.stop_policy`) and
says so, with what is left and where (issue 45: the depth refinement stopped silently where the 2-D
one warned; the warnings were then written in three places, each in its own words)."""
import warnings

import pytest

from tpk_opt import Launcher
from tpk_opt.core.errors import RefinementWarning
from tpk_opt.tables import refine, refine_stairs
from tpk_opt.tables.table import build_table

#: The default launcher at 10 and 54 m: the midpoint (32 m) misses the target by more than the
#: tolerance, so it becomes a row and both halves are judged again (3 rows, about 0.2 s).
CASE = [10.0, 54.0]
CHECK = "; tpk-opt check judges the table$"


def test_the_depth_refinement_out_of_levels_says_what_is_left(monkeypatch):
    monkeypatch.setattr(refine, "MAX_LEVELS", 1)
    with pytest.warns(RefinementWarning, match=r"^the depth refinement stopped at its limit of 1 level\(s\) with 2 "
                      r"interval\(s\) not judged again \(10\.000-32\.000 m, 32\.000-54\.000 m\)" + CHECK):
        table = build_table(Launcher.default(), depths_m=CASE)
    assert [row["depth_m"] for row in table.rows] == [10.0, 32.0, 54.0]


def test_the_depth_refinement_out_of_budget_says_what_is_left(monkeypatch):
    monkeypatch.setattr(refine, "MIN_INSERTED", 0)
    monkeypatch.setattr(refine, "INSERTED_PER_ROW", 0)
    with pytest.warns(RefinementWarning, match=r"^the depth refinement stopped at its budget of 0 inserted rows \(0 "
                      r"per requested row, at least 0\) with 1 interval\(s\) not judged \(10\.000-54\.000 m\)" + CHECK):
        table = build_table(Launcher.default(), depths_m=CASE)
    assert len(table.rows) == 2  # nothing judged, nothing inserted


def test_the_stop_reaches_the_command_line(monkeypatch, capsys, tmp_path):
    from conftest import run_cli

    monkeypatch.setattr(refine, "MAX_LEVELS", 1)
    code, _, err = run_cli(capsys, "table", "--depths", "10:54:44", "-o", tmp_path / "t.csv", "-q")
    assert code == 0
    assert ("tpk-opt: warning: the depth refinement stopped at its limit of 1 level(s) with 2 interval(s) not "
            "judged again (10.000-32.000 m, 32.000-54.000 m); tpk-opt check judges the table") in err.splitlines()


@pytest.mark.parametrize("cap", ["rounds", "budget"])
def test_the_judgement_of_the_stairs_stops_by_the_same_policy(monkeypatch, cap):
    """A stair end that always fails (the judgement replaced): with one round its row is inserted and
    not judged again; with no rows to spend nothing is inserted and the failing end is said."""
    monkeypatch.setattr(refine_stairs, "judge_depth_stairs", lambda variants, columns, memo: {(10.0, 32.0): [20.0]})
    if cap == "rounds":
        monkeypatch.setattr(refine_stairs, "MAX_STAIR_ROUNDS", 1)
        expected = (r"^the judgement of the carrier's stairs stopped at its limit of 1 round\(s\) with 1 row\(s\) "
                    r"inserted in its last round not judged again \(20\.000 m\)")
    else:
        monkeypatch.setattr(refine_stairs, "MIN_STAIR_ROWS", 0)
        monkeypatch.setattr(refine_stairs, "STAIR_ROWS_PER_ROW", 0)
        expected = (r"^the judgement of the carrier's stairs stopped with nothing left to insert \(at most 0 rows at "
                    r"failing stairs\) and 1 stair end\(s\) over the limit \(20\.000 m\)")
    with pytest.warns(RefinementWarning, match=expected + CHECK):
        table = build_table(Launcher.default(), depths_m=CASE)
    assert (20.0 in [row["depth_m"] for row in table.rows]) == (cap == "rounds")


def test_the_policy_admits_what_its_budget_has_room_for():
    from tpk_opt.tables.stop_policy import StopPolicy

    policy = StopPolicy("the test refinement", max_rounds=2, round_word="round", budget=3, budget_words="rows")
    assert list(policy.rounds()) == [0, 1]
    assert policy.admit([1, 2, 3, 4], spent=1) == [1, 2] and policy.turned_away == [3, 4]
    assert policy.admit([5], spent=3) == [] and policy.turned_away == [3, 4, 5]
    assert policy.admit([6], spent=9) == [] and policy.turned_away == [3, 4, 5, 6]


def test_nothing_left_nothing_said_and_where_is_shortened():
    from tpk_opt.tables.stop_policy import StopPolicy

    policy = StopPolicy("the test refinement", max_rounds=2, round_word="round", budget=3, budget_words="rows")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        policy.at_rounds(0, "interval(s) not judged again")
        policy.at_budget(0, "interval(s) not judged")
        policy.at_nothing_to_insert(0, "point(s) failing")
    with pytest.warns(RefinementWarning) as record:
        policy.at_rounds(5, "point(s) failing", [f"{d} m" for d in range(5)])
    assert str(record[0].message) == ("the test refinement stopped at its limit of 2 round(s) with 5 point(s) failing "
                                      "(0 m, 1 m, 2 m, ...); tpk-opt check judges the table")
    assert record[0].filename == __file__  # the caller's line outside the table's room


def test_a_refinement_that_ends_within_its_caps_says_nothing():
    with warnings.catch_warnings():
        warnings.simplefilter("error", RefinementWarning)
        table = build_table(Launcher.default(), depths_m=[10.0, 54.0, 98.0])
    assert len(table.rows) > 3  # the same grid, refined within its budget
