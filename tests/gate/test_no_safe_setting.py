"""Where no step count gets the vehicle out under the limit the table says ``no-safe-setting`` (do not
fire), and the gate verifies that claim and the claims of the statuses it checked too little:
``robust-infeasible`` (no step count safe at every tolerance corner) and ``speed-limited`` /
``quantisation-limited`` (no whole step count meets the target).

The launcher without a safe setting is a 324 mm tube (250 kg, 60 L at 200 bar, 25 L chamber, 3 m
stroke, 900 mm2 open, 12 m/s, 40 g) on a motor of 34 whole steps (1.8 deg, no gearing) held by a latch
that lets go at 120 kN: its release alone is 48.9 g, so every opening that gets the vehicle out is over
40 g. (Without the latch, at 240-260 m the more closed openings were thought to stall; followed past the
stall, tpk_opt.model.stall, they leave slowly and under the limit.) Its rows are re-simulated here step
count by step count with :func:`tpk_opt.model.simulate.simulate`.
"""
import copy

import pytest
from conftest import SHIPPED_TABLE, latched_tube
from conftest import run_cli as run

from tpk_opt import read_table, simulate
from tpk_opt.config.tablefile import Table, table_meta, validate
from tpk_opt.core.errors import NoSafeSettingWarning
from tpk_opt.core.status import OVERLOAD_MARGIN_G, SPEED_TOLERANCE_MPS, Status
from tpk_opt.gate.check import check_table, judged_point
from tpk_opt.gate.resimulator import Resimulator
from tpk_opt.gate.steps import point_spec
from tpk_opt.tables.table import build_table

#: The module's checks share their launches (tests/conftest.py's shared_launches), on one worker.
pytestmark = [pytest.mark.usefixtures("shared_launches"), pytest.mark.xdist_group("no-safe-setting")]

tube = latched_tube  # the launcher of this module (tests/conftest.py)


def launches_at_every_step(la, row):
    """The independent re-simulation of a row's depth at every step count that opens."""
    return {k: simulate(la, row["pressure_bar"], float(la.area_at_steps_mm2(k))) for k in range(la.max_motor_steps)}


@pytest.fixture(scope="module")
def coarse_tube():
    return tube()


@pytest.fixture(scope="module")
def row_250(coarse_tube):
    with pytest.warns(NoSafeSettingWarning, match="at 250.00 m: do not fire there"):
        table = build_table(coarse_tube, depths_m=[250.0], refine=False)
    return table


@pytest.fixture(scope="module")
def every_250(coarse_tube, row_250):
    return launches_at_every_step(coarse_tube, row_250.rows[0])


@pytest.mark.slow  # with the next: about 15 s (a 120 kN latch's solvers, every step count re-simulated)
def test_a_depth_where_every_exit_is_over_the_limit_is_no_safe_setting(coarse_tube, row_250, every_250):
    la, row, every = coarse_tube, row_250.rows[0], every_250
    top = la.max_motor_steps - 1
    assert row["status"] == Status.NO_SAFE_SETTING and row["motor_steps"] == top
    exits = {k: r for k, r in every.items() if r.success}
    assert exits and all(r.peak_overload_g > la.max_overload_g for r in exits.values())  # nothing safe exits
    own = every[top]
    assert (row["exit_speed_mps"] is None) == (not own.success)
    assert row["peak_overload_g"] == pytest.approx(own.peak_overload_g, abs=0.05)
    # the gate's judgement of the row (its claims and its search): it holds
    sim = Resimulator(la, la.max_overload_g, robust=False)
    point = judged_point(sim, point_spec("row", row["depth_m"], None, row["motor_steps"], [row], la.sea, row), 0.1)
    assert point.passed, point.violations


@pytest.mark.slow
def test_a_no_safe_setting_row_at_another_step_or_with_a_safe_setting_fails(coarse_tube, row_250, every_250):
    la, row = coarse_tube, row_250.rows[0]
    sim = Resimulator(la, la.max_overload_g, robust=False)

    def judged(r, limit=la.max_overload_g):
        s = Resimulator(la, limit, robust=False) if limit != la.max_overload_g else sim
        return judged_point(s, point_spec("row", r["depth_m"], None, r["motor_steps"], [r], la.sea, r), 0.1)

    moved = dict(row)
    res = simulate(la, row["pressure_bar"], float(la.area_at_steps_mm2(4)))  # exits, over the limit
    moved.update(motor_steps=4, angle_deg=float(la.angle_at_steps_deg(4)), area_mm2=res.area_mm2,
                 exit_speed_mps=res.exit_speed_mps, peak_overload_g=res.peak_overload_g,
                 peak_pressure_bar=res.peak_pressure_bar, exit_time_s=res.exit_time_s)
    assert res.success and res.peak_overload_g > la.max_overload_g
    assert any("written at the most closed step that opens" in v for v in judged(moved).violations)
    # with a limit over the open valve's peak every opening is safe: the claim is false
    loose = max(r.peak_overload_g for r in every_250.values()) + 1.0
    lines = judged(row, limit=loose).violations
    assert any(v.startswith("status no-safe-setting, but the gate's search finds a safe setting here") for v in lines)


@pytest.mark.slow  # about 10 s: the adaptive launches of two deep rows that stall
def test_a_row_the_design_path_cannot_solve_is_set_from_adaptive_launches(coarse_tube):
    """At 260 and 270 m the design path's NLP fails (IPOPT ends at a local maximum no constraint
    explains; the fixed grid follows no stall); the row is not written ``solver-failed`` (which the gate
    always fails) but set from adaptive launches: every opening that gets the vehicle out is over the
    limit there (the independent re-simulation of every step count), so ``no-safe-setting``, and the
    table passes its check."""
    la = coarse_tube
    with pytest.warns(NoSafeSettingWarning):
        table = build_table(la, depths_m=[260.0, 270.0], refine=False)
    for row in table.rows:
        every = launches_at_every_step(la, row)
        exits = [r for r in every.values() if r.success]
        assert exits and all(r.peak_overload_g > la.max_overload_g for r in exits)
        assert row["status"] == Status.NO_SAFE_SETTING and row["motor_steps"] == la.max_motor_steps - 1
    report = check_table(table, la)
    assert report.passed, [v for _, v in report.violations()][:3]


def one_row(table, i):
    """Row ``i`` of a table alone, its grid declared."""
    out = copy.deepcopy(table)
    row = out.rows[i]
    out.meta["grid"].update(requested_depths_m=[float(row["depth_m"])], inserted_depths_m=[])
    out.rows[:] = [row]
    return out


def retarget(la, row, steps, status):
    """``row`` moved to ``steps`` with the adaptive simulation's figures there, claiming ``status``."""
    res = simulate(la, row["pressure_bar"], float(la.area_at_steps_mm2(steps)))
    row.update(motor_steps=steps, angle_deg=float(la.angle_at_steps_deg(steps)), area_mm2=res.area_mm2,
               exit_speed_mps=res.exit_speed_mps if res.success else None, peak_overload_g=res.peak_overload_g,
               peak_pressure_bar=res.peak_pressure_bar, exit_time_s=res.exit_time_s if res.success else None,
               status=status)
    return res


@pytest.fixture(scope="module")
def shipped(launcher):
    table = read_table(SHIPPED_TABLE)
    return Table(table.meta, validate(table, launcher))


def test_an_ok_row_relabelled_no_safe_setting_fails(launcher, shipped):
    table = one_row(shipped, 4)  # 6 bar: 1524 steps meet the target at 49 g
    table.rows[0]["status"] = "no-safe-setting"
    lines = [v for _, v in check_table(table, launcher).violations()]
    top = launcher.max_motor_steps - 1
    assert any(f"written at the most closed step that opens ({top} steps), but the row is at 1524" in v
               for v in lines), lines
    assert any("the row's own 1524 steps get the vehicle out under the 70 g limit" in v for v in lines), lines
    assert any("but the gate's search finds a safe setting here" in v for v in lines), lines


def test_a_robust_infeasible_row_with_a_safe_setting_at_every_corner_fails(launcher, shipped):
    """The 2 bar row at its nominal setting is safe at every tolerance corner: called
    ``robust-infeasible``, the claim is false; the gate's search over the box finds a setting."""
    table = one_row(shipped, 0)
    table.rows[0]["status"] = "robust-infeasible"
    report = check_table(table, launcher)
    assert report.robust and not report.passed
    worst = report.points[0].worst_overload_g
    assert worst < launcher.max_overload_g  # the corners of its own setting pass: only the claim is false
    lines = [v for _, v in report.violations()]
    assert any(v.startswith("status robust-infeasible claims that no setting is safe at every tolerance corner, "
                            "but ") for v in lines), lines


@pytest.mark.parametrize("status", ["speed-limited", "quantisation-limited"])
def test_a_row_just_short_where_a_whole_step_meets_the_target_fails(launcher, shipped, status):
    """A row moved a few steps more closed, just inside the gate's speed tolerance of the target (0.1 m/s)
    but further than a step's worth from it (one step is worth about 0.0066 m/s), relabelled: a whole step
    count meets the target there, so neither claim holds."""
    table = one_row(shipped, 4)
    row, v_t = table.rows[0], launcher.target_speed_mps
    steps = row["motor_steps"]
    while True:  # more closed, step by step, until the row is 0.08 m/s or more short of the target
        steps += 1
        res = simulate(launcher, row["pressure_bar"], float(launcher.area_at_steps_mm2(steps)))
        if v_t - res.exit_speed_mps >= 0.08:
            break
    assert v_t - res.exit_speed_mps < 0.1  # the gate's default tolerance: no search of its own at the point
    retarget(launcher, row, steps, status)
    lines = [v for _, v in check_table(table, launcher).violations()]
    assert any(f"status {status} claims that no whole step count meets the target, but " in v
               and f"(status tolerance {SPEED_TOLERANCE_MPS:g} m/s)" in v for v in lines), lines


@pytest.mark.parametrize("room_g, holds", [(0.5 * OVERLOAD_MARGIN_G, True), (2.0 * OVERLOAD_MARGIN_G, False)])
def test_a_step_that_meets_the_target_within_the_builders_margin_does_not_disprove_the_claim(launcher, shipped,
                                                                                             room_g, holds):
    """The builder's claim that no whole step meets the target is made with its margin under the limit
    (a step within 0.01 g of the limit is not safe to it). With the limit just over the peak of the most
    closed step that meets the target (the least peak of those that do) by half the margin, the claim of
    a row one step more closed stands; by twice the margin it falls."""
    table = one_row(shipped, 4)
    row, v_t = table.rows[0], launcher.target_speed_mps

    def launch(k):
        return simulate(launcher, row["pressure_bar"], float(launcher.area_at_steps_mm2(k)))

    meeting = [k for k in range(row["motor_steps"] - 6, row["motor_steps"] + 7)
               if abs(launch(k).exit_speed_mps - v_t) < SPEED_TOLERANCE_MPS - 1e-3]
    last = max(meeting)  # the most closed count that meets the target: the least peak among them
    assert row["motor_steps"] in meeting and last < row["motor_steps"] + 6
    la = launcher.replace(max_overload_g=launch(last).peak_overload_g + room_g)
    table.meta = table_meta(la, table.meta["grid"])
    retarget(la, row, last + 1, "quantisation-limited")  # the next count misses the target, under the limit
    lines = [v for _, v in check_table(table, la).violations()]
    claim = [v for v in lines if "claims that no whole step count meets the target" in v]
    assert (not claim) == holds, lines


@pytest.mark.slow
def test_the_tube_goes_from_table_to_export_with_do_not_fire_codes(capsys, tmp_path):
    """The chain of issue 42 on the coarse tube at 230-250 m: the table names the depths without a safe
    setting (stderr and summary), passes its gate, and the header returns the do-not-fire code at
    every millimetre whose setting would come from them; every step count there re-simulated exits
    over the limit or not at all."""
    from tpk_opt.deliverables.firmware import DO_NOT_FIRE, motor_steps

    la = tube()
    cfg = tmp_path / "tube.toml"
    cfg.write_text(la.to_toml())
    path = tmp_path / "t.csv"
    code, out, err = run(capsys, "table", "--config", cfg, "--depths", "230:250:10", "-o", path, "-q")
    assert code == 0, err
    table = read_table(path)
    unsafe = [r for r in table.rows if r["status"] == "no-safe-setting"]
    names = ", ".join(f"{float(r['depth_m']):.2f}" for r in unsafe)
    assert unsafe and "tpk-opt: warning: no safe setting" in err and f"at {names} m: do not fire there" in err
    assert f"no safe setting, do not fire, at {names} m" in out
    for r in unsafe:
        every = launches_at_every_step(la, {"pressure_bar": float(r["pressure_bar"])})
        assert all(not res.success or res.peak_overload_g > la.max_overload_g for res in every.values())
    assert run(capsys, "check", path, "--config", cfg)[0] == 0
    header = tmp_path / "t.h"
    code, out, err = run(capsys, "export", path, "--config", cfg, "-o", header, "--self-test")
    assert code == 0 and ("self-test passed" in out or "self-test skipped" in out), out + err
    depths = [int(round(float(r["depth_m"]) * 1000)) for r in table.rows]
    steps = [DO_NOT_FIRE if r["status"] == "no-safe-setting" else int(r["motor_steps"]) for r in table.rows]
    for i, r in enumerate(table.rows):
        if r["status"] == "no-safe-setting":
            lo, hi = depths[max(i - 1, 0)], depths[min(i + 1, len(depths) - 1)]
            assert {motor_steps(d, depths, steps) for d in range(lo + 1, hi)} | {
                motor_steps(depths[i], depths, steps)} == {DO_NOT_FIRE}
    assert f"{DO_NOT_FIRE}" in header.read_text()
