"""The gate judges every row against the best safe setting it finds itself, and certifies what the
carrier's firmware applies.

Every tampered table here is built from a fresh table in the test, with the tampered row's figures
from the adaptive simulation (what the gate re-simulates), so only the claim is wrong.
"""
import copy
import math
import os

import pytest
from conftest import run_cli as run

from tpk_opt import Launcher, simulate
from tpk_opt.config.environment import depth_to_pressure_bar
from tpk_opt.config.tablefile import carrier_steps, depth_mm, read_table, validate
from tpk_opt.deliverables.firmware import integer_rows, motor_steps, self_test
from tpk_opt.gate.check import check_table
from tpk_opt.gate.points import check_points
from tpk_opt.gate.resimulator import Resimulator
from tpk_opt.gate.search import best_safe_setting
from tpk_opt.tables.table import build_table

#: The module's checks share their launches (tests/conftest.py's shared_launches), on one worker
#: (``--dist loadgroup``), so each launch is simulated once.
pytestmark = [pytest.mark.usefixtures("shared_launches"), pytest.mark.xdist_group("gate-claims")]


@pytest.fixture(scope="module")
def la():
    return Launcher.default()


@pytest.fixture(scope="module")
def shipped(la):
    return build_table(la)  # the default 2:11:1 bar, as tables/default.csv


def retarget(la, table, i, steps, status):
    """Row ``i`` moved to ``steps`` with the adaptive simulation's figures there, claiming ``status``."""
    r = table.rows[i]
    angle = float(la.motor.angle_deg(steps))
    area = float(la.valve.area_mm2(angle))
    res = simulate(la, r["pressure_bar"], area, **({"air_temperature_k": r["air_temperature_k"]}
                                                     if "air_temperature_k" in r else {}))
    r.update(motor_steps=steps, angle_deg=angle, area_mm2=area, exit_speed_mps=res.exit_speed_mps,
             peak_overload_g=res.peak_overload_g, peak_pressure_bar=res.peak_pressure_bar,
             exit_time_s=res.exit_time_s, status=status)
    return res


def row_lines(report, depth):
    return [v for p, v in report.violations() if p is not None and p.kind == "row" and p.depth_m == depth]


def named_setting(line):
    """``(steps, miss [m/s])`` of the safe setting a violation line names."""
    text = line.split("closer to the target here: ")[1]
    return int(text.split(" steps")[0]), float(text.split("(")[1].split(" m/s from")[0])


@pytest.fixture(scope="module")
def three_rows(la):
    return build_table(la, pressures_bar=[5.0, 6.0, 7.0])


@pytest.mark.parametrize("status", ["speed-limited", "quantisation-limited", "robust-infeasible"])
def test_a_row_short_of_a_reachable_target_fails_whatever_it_claims(la, three_rows, status):
    table = copy.deepcopy(three_rows)
    res = retarget(la, table, 1, 1900, status)  # the 6 bar row; 1524 steps give 18.9 m/s
    assert res.exit_speed_mps < 16.5 and res.peak_overload_g < 70.0  # safe, but 2.7 m/s short
    report = check_table(table, la, midpoints_only=True)  # the row's claim (the path between rows: test_path)
    assert not report.passed and report.robust == (status == "robust-infeasible")
    lines = row_lines(report, table.rows[1]["depth_m"])
    named = [ln for ln in lines if ln.startswith(f"status {status}: exit speed")]
    assert named, lines
    steps, miss = named_setting(named[0])
    assert miss < abs(res.exit_speed_mps - 18.9) - 0.1
    if status != "robust-infeasible":  # nominally the search goes on to the best setting (18.9 m/s there)
        assert abs(steps - three_rows.rows[1]["motor_steps"]) <= 3 and miss < 0.01


def test_a_one_row_table_short_of_the_target_fails(la):
    table = build_table(la, pressures_bar=[6.0])
    assert check_table(table, la).passed
    retarget(la, table, 0, 1900, "speed-limited")
    report = check_table(table, la)
    lines = row_lines(report, table.rows[0]["depth_m"])
    assert any("but the gate's search finds a safe setting closer to the target here" in ln for ln in lines), lines


@pytest.mark.slow  # the default suite's time (2 minutes on two cores)
def test_every_row_more_closed_fails(la, shipped):
    table = copy.deepcopy(shipped)
    for i in range(9):  # the 2-10 bar rows
        retarget(la, table, i, table.rows[i]["motor_steps"] + 300, "speed-limited")
    report = check_table(table, la, midpoints_only=True)  # the rows' claims
    failing_rows = {p.depth_m for p, v in report.violations() if p is not None and p.kind == "row"
                    and v.startswith("status speed-limited: exit speed")}
    assert failing_rows == {r["depth_m"] for r in table.rows[:9]}


@pytest.mark.slow  # CI's budget: the default suite runs in 2 minutes
def test_check_and_report_give_the_same_verdict(capsys, la, three_rows, tmp_path):
    table = copy.deepcopy(three_rows)
    for i in range(3):
        retarget(la, table, i, table.rows[i]["motor_steps"] + 300, "speed-limited")
    path = tmp_path / "closed.csv"
    table.write(path)
    code, out, _ = run(capsys, "check", path)
    # three rows and both midpoints off the target, and the three rows' claim that no step meets it
    assert code == 1 and "FAIL: 8 violation(s)" in out
    html = tmp_path / "closed.html"
    code, _, _ = run(capsys, "report", path, "-o", html, "--write-failing")
    assert code == 1 and "FAIL: 8 violation(s)" in html.read_text()  # the report shows check's verdict


@pytest.mark.slow  # CI's budget: the default suite runs in 2 minutes
def test_rows_far_too_fast_fail_whatever_they_claim(la, shipped):
    table = copy.deepcopy(shipped)
    sim = Resimulator(la, la.max_overload_g, robust=False)
    for i in range(9):
        lo, hi = 0, table.rows[i]["motor_steps"]  # the most open safe step: unsafe at 0, safe at the row
        while hi - lo > 1:
            lo, hi = (lo, (lo + hi) // 2) if sim.safe(table.rows[i]["pressure_bar"], (lo + hi) // 2) else (
                (lo + hi) // 2, hi)
        steps = hi
        res = retarget(la, table, i, steps, "quantisation-limited")  # the most open step under 70 g
        assert res.exit_speed_mps > 19.5 and res.peak_overload_g <= 70.0
    report = check_table(table, la, midpoints_only=True)  # the rows' claims (the path between rows at 70 g: test_path)
    for r in table.rows[:9]:
        lines = row_lines(report, r["depth_m"])
        assert any(ln.startswith("status quantisation-limited: exit speed") and "by +" in ln for ln in lines), lines


def test_a_robust_row_short_of_the_target_fails(la):
    table = build_table(la, pressures_bar=[6.0], robust=True)
    assert check_table(table, la).passed
    row = table.rows[0]
    retarget(la, table, 0, row["motor_steps"] + 300, "robust-limited")
    report = check_table(table, la)
    assert report.robust and any("closer to the target here" in ln for ln in row_lines(report, row["depth_m"]))


def test_the_shipped_tables_pass_with_nothing_excused(la, shipped):
    report = check_table(shipped, la)
    assert report.passed
    # off-target points (the valve-limited row and the midpoint beside it) were searched and none
    # is closer to the target: the open valve is the best safe setting there
    searched = [p for p in report.points if p.best_setting is not None]
    assert searched and all(p.best_setting["steps"] is None for p in searched)
    assert all(p.motor_steps == 0 for p in searched)


@pytest.mark.slow  # CI's budget: the default suite runs in 2 minutes
def test_the_search_finds_the_best_safe_setting_of_a_dense_scan(la):
    """Where the speed is not monotone in the opening (30 g limit, 7.52 bar: a slow launch stalls and
    re-accelerates) the branch and bound finds the best safe step of a scan of every third step."""
    la30 = la.replace(max_overload_g=30.0)
    sim = Resimulator(la30, 30.0, robust=False)
    p = float(depth_to_pressure_bar(64.77, *la30.sea))
    best = best_safe_setting(sim, p, None, math.inf)
    scan = [(abs(sim.launch(p, k).exit_speed_mps - 18.9), k) for k in range(2400, 3400, 3) if sim.safe(p, k)]
    dense = min(scan)
    assert best.steps is not None and best.miss_mps <= dense[0] + 0.005
    assert best.evaluations < 120  # a few dozen launches, not a scan


@pytest.mark.slow  # CI's budget: the default suite runs in 2 minutes
def test_2d_columns_far_apart_fail_where_the_interpolation_exceeds_the_limit(la):
    table = build_table(la, depths_m=[60.0], temperatures_k=[250.0, 390.0], refine=False)
    rows = validate(table, la)
    sim = Resimulator(la, la.max_overload_g, robust=False)
    mid = check_points(rows, la.sea)  # rows only: the 2-D points along temperature come from the bound
    assert [p.kind for p in mid] == ["row", "row"]
    a, b = rows
    p = a["pressure_bar"]

    def peak(t_dk):
        steps = carrier_steps(t_dk, 2500, a["motor_steps"], 3900, b["motor_steps"])
        return sim.launch(p, steps, t_dk / 10.0).peak_overload_g

    interior = max((peak(t), t) for t in range(2510, 3900, 10))
    at_midpoint = peak(3200)
    assert interior[0] > at_midpoint + 0.005  # the interpolation peaks off the midpoint
    limit = 0.5 * (interior[0] + at_midpoint)  # a midpoint-only check would pass under this limit
    assert max(r["peak_overload_g"] for r in rows) < limit
    report = check_table(table, la, max_overload_g=limit)
    over = [pt for pt, v in report.violations() if pt is not None and "exceeds the limit" in v]
    assert over and all(pt.kind == "temperature-point" for pt in over)
    assert any(abs(pt.air_temperature_k * 10 - interior[1]) <= 60 for pt in over)


@pytest.fixture(scope="module")
def table_89(la):
    return build_table(la, depths_m=[float(d) for d in range(10, 99)], refine=False)


@pytest.mark.parametrize("which", ["shipped", "table_89"])
def test_the_header_applies_the_gates_rule_at_every_millimetre(request, la, which):
    table = request.getfixturevalue(which)
    rows = validate(table, la)
    depths, steps = integer_rows(rows)
    assert depths == [round(r["depth_m"] * 1000) for r in rows]  # rows are whole millimetres already
    # the gate's midpoints are at the steps the firmware applies there
    for spec in check_points(rows, la.sea):
        if spec.kind == "midpoint":
            assert motor_steps(depth_mm(spec.depth), depths, steps) == spec.steps
    ok, message = self_test(_header(table, depths, steps), depths, steps)
    if ok is None:
        pytest.skip(message)
    assert ok, message
    assert f"{depths[-1] - depths[0] + 11} depths" in message  # every millimetre and 5 each side


def shipped_launcher():
    return Launcher.default()


def _header(table, depths, steps):
    from tpk_opt.deliverables.firmware import c_header
    return c_header(table.meta, depths, steps)


def test_rows_are_written_in_whole_millimetres_and_a_fraction_is_refused(capsys, shipped, tmp_path):
    path = tmp_path / "t.csv"
    shipped.write(path)
    assert all(depth_mm(r["depth_m"]) is not None for r in validate(read_table(path), shipped_launcher()))
    text = path.read_text().replace("\n9.817,", "\n9.8171,")
    (tmp_path / "bad.csv").write_text(text)
    code, out, err = run(capsys, "check", tmp_path / "bad.csv")
    assert code == 2 and "row 1: depth_m = 9.8171 is not a whole millimetre" in err


#: Fuzzed launchers the search is compared on too (``TPK_OPT_SEARCH_FUZZ=3,7``; a fuzzed launch
#: can cost 50 ms, so the slow job runs the default launcher's cases only).
SEARCH_FUZZ = [f"fuzz {s}" for s in os.environ.get("TPK_OPT_SEARCH_FUZZ", "").split(",") if s]


@pytest.mark.slow
@pytest.mark.parametrize("case", [pytest.param("30 g, 7.52 bar", marks=pytest.mark.extended)] + SEARCH_FUZZ)
def test_the_search_is_never_beaten_by_a_scan_of_every_fourth_step(case):
    """The branch and bound against a scan of every fourth step count of the whole range (about
    1,300 launches a case; fuzzed launchers 3 and 7 passed at every second step): no scanned safe
    setting is closer to the target than the search's by more than its resolution."""
    _search_against_a_scan(case)


@pytest.mark.extended
def test_the_search_is_never_beaten_by_a_scan_of_every_fourth_step_at_11_bar():
    """The same at the default launcher's deepest point (70 g, 11 bar: the open valve at the limit)."""
    _search_against_a_scan("70 g, 11 bar")


def _search_against_a_scan(case):
    from test_fuzz_launchers import random_launcher

    if case.startswith("fuzz"):
        la = Launcher.from_dict(random_launcher(int(case.split()[1]), variants=False), source="fuzz case")
        p = 0.3 * la.cylinder_pressure_bar
    else:
        la = Launcher.default().replace(max_overload_g=float(case.split()[0]))
        p = float(case.split(", ")[1].split()[0])
    sim = Resimulator(la, la.max_overload_g, robust=False)
    best = best_safe_setting(sim, p, None, math.inf)
    v_t = la.target_speed_mps
    scanned = [abs(sim.launch(p, k).exit_speed_mps - v_t) for k in range(0, sim.top + 1, 4) if sim.safe(p, k)]
    if best.steps is None:
        assert not scanned
    else:
        assert scanned and best.miss_mps <= min(scanned) + 0.005


@pytest.fixture(scope="module")
def robust_two(la):
    return build_table(la, depths_m=[50.0, 60.0], robust=True)


def test_a_robust_tables_speed_range_is_re_simulated(la, robust_two):
    assert check_table(robust_two, la).passed
    table = copy.deepcopy(robust_two)
    for r in table.rows:
        r.update(speed_min_mps=18.85, speed_max_mps=18.95)  # the box really spans about 17.5-20.3 m/s
    report = check_table(table, la)
    lines = [v for _, v in report.violations()]
    assert sum("stated speed_min_mps = 18.85 m/s differs" in v for v in lines) == 2
    assert sum("stated speed_max_mps = 18.95 m/s differs" in v for v in lines) == 2


def test_a_robust_column_in_any_row_makes_the_check_robust(la, tmp_path):
    """A JSON table may give robust columns in some rows only: any of them is a claim of robustness,
    so the corners are checked (here a row whose worst corner is 71.4 g claims 69 g)."""
    table = build_table(la, depths_m=[79.456, 89.404], robust=False)
    table.meta["robust"] = False
    table.rows[1]["worst_overload_g"] = 69.0
    report = check_table(table, la)
    assert report.robust and not report.passed
    assert any("robust: peak overload" in v and "exceeds the limit 70 g" in v for _, v in report.violations())


@pytest.fixture(scope="module")
def deep(la):
    """A fresh 587 m table (60 bar: nothing leaves the tube, even fully open)."""
    return build_table(la, depths_m=[587.0])


@pytest.mark.extended  # about 40 s: the 587 m row's launches stall and are followed (tpk_opt.model.stall)
def test_a_fresh_no_exit_row_passes_and_its_corners_are_judged(la, deep):
    table = deep
    assert table.rows[0]["status"] == "no-exit" and table.rows[0]["peak_overload_g"] > 30.0
    assert check_table(table, la).passed
    nominal = table.rows[0]["peak_overload_g"]
    robust = check_table(table, la, robust=True)
    worst = robust.points[0].worst_overload_g
    assert robust.passed and worst > nominal  # its peaks over the box are simulated too
    below = check_table(table, la, robust=True, max_overload_g=0.5 * (nominal + worst))
    assert any("robust: peak overload" in v for _, v in below.violations())
    tampered = copy.deepcopy(table)
    tampered.rows[0]["peak_overload_g"] = nominal - 1.0
    assert any("stated peak_overload_g" in v for _, v in check_table(tampered, la).violations())


@pytest.mark.slow  # 2-5 s: the deep rows' launches stall and are followed (tpk_opt.model.stall)
@pytest.mark.parametrize("side", ["claim-holds", "claim-false"])
def test_a_closed_down_no_exit_row_holds_only_where_the_open_valve_is_over_the_limit_less_the_margin(
        la, deep, side):
    """A ``no-exit`` row at the most closed step that opens (the builder's where the open valve is over
    the limit) claims the open valve over the limit less the builder's margin: the limit is put a little
    below or above the open valve's peak plus the margin; any other closed-down step is a false claim."""
    from tpk_opt.core.status import OVERLOAD_MARGIN_G
    row, top = deep.rows[0], la.max_motor_steps - 1
    fully_open, closed = (simulate(la, row["pressure_bar"], float(la.area_at_steps_mm2(s))) for s in (0, top))
    assert not fully_open.success and not closed.success and closed.peak_overload_g < fully_open.peak_overload_g
    tampered = copy.deepcopy(deep)
    tampered.rows[0].update(motor_steps=top, area_mm2=float(la.area_at_steps_mm2(top)),
                            angle_deg=float(la.angle_at_steps_deg(top)), peak_overload_g=closed.peak_overload_g,
                            peak_pressure_bar=closed.peak_pressure_bar)
    shift = 0.2 * OVERLOAD_MARGIN_G
    limit = fully_open.peak_overload_g + OVERLOAD_MARGIN_G + (-shift if side == "claim-holds" else shift)
    report = check_table(tampered, la, max_overload_g=limit)
    lines = [v for _, v in report.violations()]
    if side == "claim-holds":
        assert report.passed, lines
        tampered.rows[0].update(motor_steps=top - 1, area_mm2=float(la.area_at_steps_mm2(top - 1)),
                                angle_deg=float(la.angle_at_steps_deg(top - 1)))
        lines = [v for _, v in check_table(tampered, la, max_overload_g=limit).violations()]
        assert any(f"the most closed step that opens ({top} steps), but the row is at {top - 1} steps" in v
                   for v in lines), lines
    else:
        assert lines == [f"status no-exit at the most closed step ({top} steps), but the open valve is under the "
                         f"{limit:g} g limit ({fully_open.peak_overload_g:.3f} g): the row belongs there"]


def test_a_motor_of_few_steps_gets_its_best_step(la):
    """A 34-step motor (1.8 deg a step, no gearing) and a 3 m/s target at 2 bar: the speed is not
    monotone in the opening there (27 steps 4.11 m/s, 28 steps 1.55 m/s, 29 steps 2.74 m/s), so the
    neighbours of the continuous optimum are not the best; the builder's scan finds 29 steps and the
    gate confirms the row."""
    d = la.to_dict()
    d["motor"] = {"step_angle_deg": 1.8, "microsteps": 1, "gear_ratio": 1}
    d["mission"]["target_speed_mps"] = 3.0
    coarse = Launcher.from_dict(d, source="test")
    table = build_table(coarse, pressures_bar=[2.0], refine=False)
    row = table.rows[0]
    assert coarse.max_motor_steps == 34 and row["motor_steps"] == 29 and row["status"] == "speed-limited"
    assert check_table(table, coarse).passed


@pytest.mark.parametrize("speed, peak, fails", [(19.5, 60.0, False), (19.5, 71.0, False), (18.0, 60.0, True)])
def test_closure_limited_claims_too_fast_or_over_the_limit(speed, peak, fails):
    """The claim of ``closure-limited`` at the most closed step: the setting is too fast or over the
    limit; a setting that is neither is a false claim (the rule itself, on stated figures)."""
    from types import SimpleNamespace

    from tpk_opt.core.status import Status
    from tpk_opt.gate.claims import status_violations

    launch = SimpleNamespace(success=True, exit_speed_mps=speed, peak_overload_g=peak)
    ctx = SimpleNamespace(v_t=18.9, n_max=70.0, top=5333, launch_at=None, robust_worst=None)
    lines = status_violations({"status": Status.CLOSURE_LIMITED, "motor_steps": 5333}, launch, ctx)
    assert bool(lines) == fails
    assert all("neither too fast" in ln for ln in lines)


def test_a_stated_figure_against_none_is_shown_in_six_digits_and_its_unit(launcher):
    """Issue 46: figures in the gate's messages were Python reprs (4.46659567273357e-05)."""
    from tpk_opt.gate.claims import stated_figure_violations

    launch = simulate(launcher, 6.0, 20.0)
    lines = stated_figure_violations({"exit_speed_mps": None, "peak_overload_g": launch.peak_overload_g,
                                      "peak_pressure_bar": launch.peak_pressure_bar,
                                      "exit_time_s": launch.exit_time_s}, launch)
    assert lines == [f"stated exit_speed_mps = none but the re-simulation gives {launch.exit_speed_mps:.6g} m/s"]
