"""Robust settings: every corner of the tolerance box under the limit, verified by the gate."""

import pytest
from conftest import SHIPPED_TABLE
from conftest import run_cli as run

from tpk_opt import build_table, check_table

#: The module's checks share their launches (tests/conftest.py's shared_launches).
pytestmark = pytest.mark.usefixtures("shared_launches")


@pytest.mark.slow  # 10 s: every corner of every row and midpoint by scipy; the gate's own robust tests stay default
def test_robust_table_safe_at_every_corner_by_independent_resimulation(launcher, robust_table):
    # check_table(robust=True) re-simulates with CVODES (not the table's RK4 discretisation)
    # at all 16 corners and at steps -1, 0, +1 for every row and midpoint
    report = check_table(robust_table, launcher, robust=True)
    assert report.passed, report.violations()
    for pt, row in zip([p for p in report.points if p.kind == "row"], robust_table.rows):
        assert pt.worst_overload_g <= launcher.max_overload_g
        assert row["worst_overload_g"] == pytest.approx(pt.worst_overload_g, abs=0.05)


@pytest.mark.slow  # CI's budget: the default suite runs in 2 minutes
def test_robustness_costs_speed_where_the_margin_is_small(launcher, robust_table):
    nominal = {r["pressure_bar"]: r for r in build_table(launcher, refine=False).rows}
    requested = robust_table.meta["grid"]["requested_depths_m"]
    rows = [r for r in robust_table.rows if r["depth_m"] in requested]  # 2:11:1 bar, without inserted rows
    statuses = [r["status"] for r in rows]
    assert statuses[:8] == ["ok"] * 8  # shallow rows have margin: unchanged
    assert statuses[8:] == ["robust-limited", "robust-limited"]
    for r in rows:
        assert r["speed_min_mps"] <= r["exit_speed_mps"] <= r["speed_max_mps"]
        assert r["motor_steps"] >= nominal[r["pressure_bar"]]["motor_steps"]
    deep = rows[8]
    assert deep["exit_speed_mps"] < launcher.target_speed_mps - 0.01
    # the smallest safe step count: one step more open breaks a corner
    assert deep["worst_overload_g"] > launcher.max_overload_g - 0.2


@pytest.mark.slow  # the default suite's time: 4-7 s here
def test_nominal_table_fails_the_robust_check(capsys):
    code, out, _ = run(capsys, "check", "--robust", SHIPPED_TABLE)
    assert code == 1 and "robust: peak overload" in out and "at 277 steps" in out


@pytest.mark.extended  # CI's budget (10 minutes): -m extended
def test_robust_table_cli_and_check_cli(capsys, tmp_path):
    path = tmp_path / "robust.csv"
    assert run(capsys, "table", "--pressures", "9:10:1", "--robust", "-o", path)[0] == 0
    header = [ln for ln in path.read_text().splitlines() if not ln.startswith("#")][0].split(",")
    assert header[-3:] == ["worst_overload_g", "speed_min_mps", "speed_max_mps"]
    code, out, _ = run(capsys, "check", "--robust", path)
    assert code == 0 and "PASS" in out
