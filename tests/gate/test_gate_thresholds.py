"""Every threshold of the gate, from both sides, close to where it decides (issue 30).

A gate whose tests only try gross violations can be loosened by a wide margin and stay green; each
test here puts a figure just over and just under one threshold (about twice the tolerance of the
figure compared, or a fraction of the threshold where the figure is exact) and asserts that the
verdict flips. ``tools/mutate_gate.py`` checks that loosening any of them makes these tests fail.

Every table is built fresh in the test (the default launcher, 6 and 7 bar: two ``ok`` rows and
their midpoint); tampered rows carry the adaptive simulation's figures at their new steps (what the
gate re-simulates), so only the figure or claim under test is wrong. The thresholds' positions are
taken from the gate's own re-simulation of the fresh table (its largest peak, its worst corner, its
worst midpoint miss), so nothing here is typed in to make a test pass; the tolerance box is written
out from ``tpk_opt/data/defaults.toml`` and the worst corner re-computed with the independent scipy
model (``tests/scipy_reference.py``).
"""
import copy
import functools
import itertools

import pytest
from scipy_reference import Plain, launch

from tpk_opt import Launcher, simulate
from tpk_opt.config.tolerances import corners, step_range
from tpk_opt.core.status import Status
from tpk_opt.gate.check import check_table
from tpk_opt.gate.resimulator import Resimulator
from tpk_opt.tables.table import build_table

#: The module's checks share their launches (tests/conftest.py's shared_launches), on one worker
#: (``--dist loadgroup``), so each launch is simulated once.
#: The thresholds are judged point by point by one code path (tpk_opt.gate.check._check_point), whatever
#: the point; they are set against the fixed points of the rows and their midpoint, so that the point set
#: does not move with the limit under test. The carrier's path between rows: tests/gate/test_path.py.
check_midpoints = functools.partial(check_table, midpoints_only=True)

pytestmark = [pytest.mark.usefixtures("shared_launches"), pytest.mark.xdist_group("gate-thresholds")]

# The gate's documented tolerances, written out here (not imported) so that a changed constant fails a
# test instead of moving it: tpk_opt/gate/claims.py's and tpk_opt/core/status.py's docstrings, docs/model.md
# ("what the gate allows (0.01 m/s, 0.05 g)").
#: Stated figure vs re-simulation: (column, re-simulation attribute, tolerance, unit).
STATED = (("exit_speed_mps", "exit_speed_mps", 0.01, "m/s"), ("peak_overload_g", "peak_overload_g", 0.05, "g"),
          ("peak_pressure_bar", "peak_pressure_bar", 0.05, "bar"), ("exit_time_s", "exit_time_s", 1e-4, "s"))
STATED_SPEED_TOL_MPS, STATED_OVERLOAD_TOL_G = 0.01, 0.05
#: An ok row meets the target within this [m/s] (status.SPEED_TOLERANCE_MPS).
SPEED_TOLERANCE_MPS = 0.01
#: The builder keeps its design-path peaks this far under the limit [g] (status.OVERLOAD_MARGIN_G).
OVERLOAD_MARGIN_G = 0.01
#: A step count meets the target, against a status that says none does, within the status tolerance less
#: this [m/s] (claims.TARGET_MET_SLACK_MPS).
TARGET_MET_SLACK_MPS = 1e-4

#: How far past a threshold the figure is put [g]: twice the builder's overload margin, which is
#: itself five times the design path's measured overload error (status.OVERLOAD_MARGIN_G).
OVERLOAD_STEP_G = 2 * OVERLOAD_MARGIN_G
#: A stated figure is put at this fraction of its tolerance off the re-simulation: just over, just under.
OVER, UNDER = 1.2, 0.8
#: The gate's default speed tolerance [m/s] (check_table's docstring, the CLI's --speed-tol default).
DEFAULT_SPEED_TOL_MPS = 0.1


@pytest.fixture(scope="module")
def la():
    return Launcher.default()


@pytest.fixture(scope="module")
def table(la):
    return build_table(la, pressures_bar=[6.0, 7.0])


@pytest.fixture(scope="module")
def nominal(la, table):
    report = check_midpoints(table, la)
    assert report.passed, report.violations()
    assert [p.kind for p in report.points] == ["row", "midpoint", "row"]
    return report


@pytest.fixture(scope="module")
def nominal_robust(la, table):
    """The nominal table checked at the corners of the tolerance box."""
    report = check_midpoints(table, la, robust=True)
    assert report.passed and report.robust, report.violations()
    return report


@pytest.fixture(scope="module")
def robust_table(la):
    return build_table(la, pressures_bar=[6.0, 7.0], robust=True)


@pytest.fixture(scope="module")
def robust(la, robust_table):
    report = check_midpoints(robust_table, la)
    assert report.robust and report.passed, report.violations()
    return report


def retarget(la, table, i, steps, status=None):
    """A copy of ``table`` with row ``i`` at ``steps``, its figures the adaptive simulation's there."""
    table = copy.deepcopy(table)
    r = table.rows[i]
    angle = float(la.motor.angle_deg(steps))
    area = float(la.valve.area_mm2(angle))
    res = simulate(la, r["pressure_bar"], area)
    r.update(motor_steps=steps, angle_deg=angle, area_mm2=area, exit_speed_mps=res.exit_speed_mps,
             peak_overload_g=res.peak_overload_g, peak_pressure_bar=res.peak_pressure_bar,
             exit_time_s=res.exit_time_s, status=status or r["status"])
    return table, res


def lines_at(report, kind=None, depth=None):
    return [v for p, v in report.violations()
            if p is not None and (kind is None or p.kind == kind) and (depth is None or p.depth_m == depth)]


# ----------------------------------------------------------------------------- the overload limit
@pytest.mark.parametrize("side", ["below", "above"])
def test_the_limit_just_below_the_largest_peak_fails_and_just_above_passes(la, table, nominal, side):
    worst = max(nominal.points, key=lambda p: p.peak_overload_g)
    limit = worst.peak_overload_g + (-OVERLOAD_STEP_G if side == "below" else OVERLOAD_STEP_G)
    report = check_midpoints(table, la, max_overload_g=limit)
    assert report.max_overload_g == limit
    if side == "above":
        assert report.passed, report.violations()
        return
    assert not report.passed
    assert [v for _, v in report.violations()] == [
        f"peak overload {worst.peak_overload_g:.3f} g exceeds the limit {limit:g} g by {OVERLOAD_STEP_G:.3f} g"]
    assert [p for p, _ in report.violations()][0].depth_m == worst.depth_m


@pytest.mark.parametrize("side", ["below", "above"])
def test_the_robust_limit_just_below_the_worst_corner_fails_and_just_above_passes(la, table, nominal_robust, side):
    base = nominal_robust
    worst = max(base.points, key=lambda p: p.worst_overload_g)
    # the nominal peaks stay clear of the band, so only the corner check can decide
    assert max(p.peak_overload_g for p in base.points) < worst.worst_overload_g - 2 * OVERLOAD_STEP_G
    limit = worst.worst_overload_g + (-OVERLOAD_STEP_G if side == "below" else OVERLOAD_STEP_G)
    report = check_midpoints(table, la, max_overload_g=limit, robust=True)
    if side == "above":
        assert report.passed, report.violations()
        return
    lines = [v for _, v in report.violations()]
    assert len(lines) == 1 and lines[0].startswith(
        f"robust: peak overload {worst.worst_overload_g:.3f} g exceeds the limit {limit:g} g by "
        f"{OVERLOAD_STEP_G:.3f} g"), lines


def test_the_default_limit_is_the_configurations(la, table, nominal):
    """``max_overload_g=None`` is the launcher's limit: a launcher whose limit is just under the
    table's largest peak fails it (and the configuration difference is reported), just over passes."""
    peak = max(p.peak_overload_g for p in nominal.points)
    below = check_midpoints(table, la.replace(max_overload_g=peak - OVERLOAD_STEP_G))
    above = check_midpoints(table, la.replace(max_overload_g=peak + OVERLOAD_STEP_G))
    assert below.max_overload_g == pytest.approx(peak - OVERLOAD_STEP_G)
    assert any("exceeds the limit" in v for v in lines_at(below))
    assert not any("exceeds the limit" in v for v in lines_at(above)) and not lines_at(above)


# ----------------------------------------------------------------------------- stated figures
@pytest.mark.parametrize("column, attr, tol, unit", STATED, ids=[s[0] for s in STATED])
@pytest.mark.parametrize("sign", [1, -1], ids=["high", "low"])
def test_a_stated_figure_just_over_its_tolerance_fails_and_just_under_passes(la, table, nominal, column, attr,
                                                                                tol, unit, sign):
    pt = nominal.points[2]  # the 7 bar row
    actual = getattr(simulate(la, pt.pressure_bar, pt.area_mm2), attr)  # what the gate re-simulates
    for factor, fails in ((OVER, True), (UNDER, False)):
        tampered = copy.deepcopy(table)
        tampered.rows[1][column] = actual + sign * factor * tol
        report = check_midpoints(tampered, la)
        lines = [v for _, v in report.violations()]
        if fails:
            assert len(lines) == 1 and lines[0].startswith(f"stated {column} ") and f"(tolerance {tol:g} {unit})" \
                in lines[0], lines
        else:
            assert report.passed, (factor, lines)


@pytest.mark.parametrize("sign", [1, -1], ids=["high", "low"])
def test_a_stated_worst_case_overload_just_over_its_tolerance_fails_and_just_under_passes(la, robust_table, robust,
                                                                                         sign):
    worst = robust.points[2].worst_overload_g
    for factor, fails in ((OVER, True), (UNDER, False)):
        tampered = copy.deepcopy(robust_table)
        tampered.rows[1]["worst_overload_g"] = worst + sign * factor * STATED_OVERLOAD_TOL_G
        lines = [v for _, v in check_midpoints(tampered, la).violations()]
        if fails:
            assert lines == [f"stated worst-case overload {worst + sign * factor * STATED_OVERLOAD_TOL_G:.3f} g "
                             f"differs from the re-simulated {worst:.3f} g"]
        else:
            assert lines == [], (factor, lines)


# ----------------------------------------------------------------------------- the speed tolerance
def _misses(la, report, kind):
    return sorted(abs(p.exit_speed_mps - la.target_speed_mps) for p in report.points if p.kind == kind)


@pytest.mark.parametrize("side", ["below", "above"])
def test_the_speed_tolerance_just_below_the_worst_midpoint_miss_fails_and_just_above_passes(la, table, nominal,
                                                                                           side):
    miss = _misses(la, nominal, "midpoint")[-1]
    rows = _misses(la, nominal, "row")[-1]
    assert rows < miss  # the rows meet the target more closely than their midpoint
    step = 0.2 * (miss - rows)  # inside the gap, so only the midpoint can decide
    tol = miss + (-step if side == "below" else step)
    report = check_midpoints(table, la, speed_tol_mps=tol)
    if side == "above":
        assert report.passed, report.violations()
        return
    lines = [v for _, v in report.violations()]
    assert len(lines) == 1 and "misses the target 18.9 m/s" in lines[0] and f"(tolerance {tol:g})" in lines[0]
    assert lines_at(report, "midpoint") == lines


@pytest.fixture(scope="module")
def wide(la):
    """Two ``ok`` rows (5.6 and 10 bar, unrefined) whose midpoint misses by a little over the default
    speed tolerance: the pair was chosen by scanning unrefined pairs of the default launcher for a
    miss between 0.1 and 0.115 m/s; the test asserts that it is."""
    table = build_table(la, pressures_bar=[5.6, 10.0], refine=False)
    assert [r["status"] for r in table.rows] == ["ok", "ok"]
    miss = _misses(la, check_midpoints(table, la, speed_tol_mps=1.0), "midpoint")[0]
    assert DEFAULT_SPEED_TOL_MPS + 0.002 < miss < 1.15 * DEFAULT_SPEED_TOL_MPS - 0.002
    return table, miss


def test_the_default_speed_tolerance_fails_a_midpoint_just_over_it(la, wide):
    table, miss = wide
    report = check_midpoints(table, la)
    assert report.speed_tol_mps == DEFAULT_SPEED_TOL_MPS
    lines = lines_at(report, "midpoint")
    assert len(lines) == 1 and f"(tolerance {DEFAULT_SPEED_TOL_MPS:g})" in lines[0]
    assert check_midpoints(table, la, speed_tol_mps=miss + 0.002).passed


# ----------------------------------------------------------------------------- what a status claims
def _near_steps(la, row, lo, hi):
    """The step count nearest the row's whose re-simulated miss is in ``(lo, hi]`` (on the slow side,
    short of the target), with the launch."""
    for k in range(row["motor_steps"], row["motor_steps"] + 40):
        res = simulate(la, row["pressure_bar"], float(la.valve.area_mm2(la.motor.angle_deg(k))))
        if lo < la.target_speed_mps - res.exit_speed_mps <= hi:
            return k
    raise AssertionError(f"no step count misses by ({lo}, {hi}]")


def test_an_ok_row_just_outside_the_status_tolerance_fails_and_just_inside_passes(la, table):
    limit = SPEED_TOLERANCE_MPS + STATED_SPEED_TOL_MPS  # status ok: within the status tolerance + stated
    row = table.rows[0]
    over = _near_steps(la, row, limit, 1.5 * limit)
    under = _near_steps(la, row, 0.5 * limit, limit)
    report = check_midpoints(retarget(la, table, 0, over)[0], la)
    assert [v for _, v in report.violations()] == [
        v for v in lines_at(report, "row") if v.startswith("status ok, but the exit speed misses the target by -0.0")]
    assert len(lines_at(report)) == 1
    assert check_midpoints(retarget(la, table, 0, under)[0], la).passed


def test_a_row_claiming_the_target_out_of_reach_must_be_short_of_it(la, table):
    """valve-limited at 0 steps claims the open valve falls short: the 7 bar row one step faster than the
    target is refused however little it overshoots, one step slower is not."""
    row = table.rows[1]
    fast = row["motor_steps"] - 1
    t_fast, res = retarget(la, table, 1, fast, "speed-limited")
    assert 0 < res.exit_speed_mps - la.target_speed_mps < SPEED_TOLERANCE_MPS + STATED_SPEED_TOL_MPS
    assert any("claims the target is out of reach" in v for v in lines_at(check_midpoints(t_fast, la), "row"))
    slow = _near_steps(la, row, 0.0, STATED_SPEED_TOL_MPS)
    slow_table = retarget(la, table, 1, slow, "speed-limited")[0]
    assert not any("out of reach" in v for v in lines_at(check_midpoints(slow_table, la)))


@pytest.fixture(scope="module")
def limited(la, table):
    """The 7 bar row one step short of the target, claiming overload-limited, and the peaks of its
    step count and the next more open one."""
    row = table.rows[1]
    k = _near_steps(la, row, 0.0, STATED_SPEED_TOL_MPS)
    tampered, res = retarget(la, table, 1, k, "overload-limited")
    more_open = simulate(la, row["pressure_bar"], float(la.valve.area_mm2(la.motor.angle_deg(k - 1))))
    assert more_open.peak_overload_g > res.peak_overload_g  # the limit stays over the row's own peak
    return tampered, k, more_open.peak_overload_g


@pytest.mark.parametrize("side", ["claim-holds", "claim-false"])
def test_overload_limited_holds_only_when_one_step_more_open_is_over_the_limit_less_the_margin(la, limited, side):
    """The claim holds when one step more open exceeds the limit less the builder's margin
    (status.OVERLOAD_MARGIN_G): the limit is put a little below or above that step's peak plus the margin."""
    tampered, k, peak_more_open = limited
    shift = 0.2 * OVERLOAD_MARGIN_G
    limit = peak_more_open + OVERLOAD_MARGIN_G + (-shift if side == "claim-holds" else shift)
    report = check_midpoints(tampered, la, max_overload_g=limit)
    lines = [v for _, v in report.violations()]
    if side == "claim-holds":
        assert report.passed, lines
    else:
        assert lines == [f"status overload-limited, but one step more open ({k - 1} steps) is still under the "
                         f"{limit:g} g limit"]


@pytest.mark.parametrize("side", ["claim-holds", "claim-false"])
def test_robust_limited_holds_only_when_one_step_more_open_breaks_a_corner(la, robust_table, side):
    row = robust_table.rows[1]
    k = _near_steps(la, row, 0.0, STATED_SPEED_TOL_MPS)
    tampered, _ = retarget(la, robust_table, 1, k, "robust-limited")
    sim = Resimulator(la, la.max_overload_g, True)  # the gate's own corner re-simulation
    worst_here, worst_more_open = (sim.worst(row["pressure_bar"], s)[0] for s in (k, k - 1))
    tampered.rows[1]["worst_overload_g"] = worst_here
    assert worst_more_open > worst_here  # so the limit below stays over this row's own corners
    shift = 0.2 * OVERLOAD_MARGIN_G
    limit = worst_more_open + OVERLOAD_MARGIN_G + (-shift if side == "claim-holds" else shift)
    lines = [v for _, v in check_midpoints(tampered, la, max_overload_g=limit, robust=True).violations()]
    if side == "claim-holds":
        assert lines == [], lines
    else:
        assert lines == [f"status robust-limited, but one step more open ({k - 1} steps) is safe at every "
                         f"tolerance corner ({worst_more_open:.3f} g)"]


#: The claim of ``speed-limited`` and ``quantisation-limited`` that no whole step count meets the target
#: (tests/gate/test_no_safe_setting.py): a row of these tests moved off the target on the default launcher
#: breaks it as well, besides the threshold each test puts at its boundary; its line is set aside here.
TARGET_MET = "claims that no whole step count meets the target"


def threshold_lines(report):
    """The report's violation lines but those of the target-met claim (:data:`TARGET_MET`)."""
    return [v for _, v in report.violations() if TARGET_MET not in v]


@pytest.fixture(scope="module")
def far_off(la, table):
    """The 7 bar row moved to the first step count more closed that misses by over 0.1 m/s, claiming
    quantisation-limited (its neighbours are no closer by more than the stated-speed tolerance), and the
    smallest miss of a safe step count within 12 of the row's own (scanned here)."""
    row = table.rows[1]
    k = _near_steps(la, row, 0.1, 0.13)
    tampered, res = retarget(la, table, 1, k, "quantisation-limited")
    best = min(abs(r.exit_speed_mps - la.target_speed_mps) for r in (
        simulate(la, row["pressure_bar"], float(la.valve.area_mm2(la.motor.angle_deg(j))))
        for j in range(row["motor_steps"] - 12, row["motor_steps"] + 13)) if r.peak_overload_g <= la.max_overload_g)
    return tampered, la.target_speed_mps - res.exit_speed_mps, best


@pytest.mark.parametrize("side", ["closer-by-over-tol", "closer-by-under-tol"])
def test_an_off_target_row_fails_only_when_a_safe_setting_is_closer_by_more_than_the_tolerance(la, far_off, side):
    """A row off the target by ``m`` (more than the speed tolerance) is judged against the best safe setting
    (miss ``b``): it fails when ``m - b`` exceeds the tolerance, here put at ``m - 1.5 b`` and ``m - 0.5 b``."""
    tampered, miss, best = far_off
    tol = miss - (1.5 if side == "closer-by-over-tol" else 0.5) * best
    report = check_midpoints(tampered, la, speed_tol_mps=tol)
    lines = threshold_lines(report)
    if side == "closer-by-under-tol":
        assert lines == [], lines
    else:
        assert len(lines) == 1 and lines[0].startswith("status quantisation-limited: exit speed") and \
            "m/s from the target)" in lines[0], lines  # names the closer setting


@pytest.fixture(scope="module")
def coarse(la):
    """A motor geared 3:1 instead of 10:1: one step changes the 7 bar exit speed by about 0.022 m/s, over the
    stated-speed tolerance the neighbour rules allow (0.01 m/s); the default motor's step is about 0.0066 m/s,
    under it. Returns the launcher, its table and the 7 bar row's step count and speed per step."""
    coarse = la.replace(gear_ratio=3.0)
    table = build_table(coarse, pressures_bar=[6.0, 7.0])
    row = table.rows[1]
    k = _near_steps(coarse, row, 0.0, 0.05)  # the first step count short of the target
    speeds = [simulate(coarse, row["pressure_bar"], float(coarse.valve.area_mm2(coarse.motor.angle_deg(j))))
              .exit_speed_mps for j in (k - 1, k)]
    assert STATED_SPEED_TOL_MPS < speeds[0] - speeds[1] < 3 * STATED_SPEED_TOL_MPS
    return coarse, table, k


def test_quantisation_limited_fails_when_a_neighbour_is_closer_by_more_than_the_stated_speed_tolerance(coarse):
    la, table, k = coarse
    closer = check_midpoints(retarget(la, table, 1, k + 1, "quantisation-limited")[0], la)  # k is closer by 0.022 m/s
    lines = [v for _, v in closer.violations()]
    assert len(lines) == 1 and lines[0].startswith(f"status quantisation-limited, but {k} steps is safe"), lines
    best = min((k - 1, k), key=lambda j: abs(retarget(la, table, 1, j)[1].exit_speed_mps - la.target_speed_mps))
    assert threshold_lines(check_midpoints(retarget(la, table, 1, best, "quantisation-limited")[0], la)) == []


@pytest.mark.parametrize("motor", ["coarse", "default"])
def test_speed_limited_fails_when_one_step_more_open_is_faster_by_more_than_the_stated_speed_tolerance(la, table,
                                                                                                     coarse, motor):
    if motor == "coarse":
        la, table, k = coarse
    else:
        k = _near_steps(la, table.rows[1], 0.0, STATED_SPEED_TOL_MPS)  # one step more open: 0.0066 m/s faster
    report = check_midpoints(retarget(la, table, 1, k + 1 if motor == "coarse" else k, "speed-limited")[0], la)
    lines = threshold_lines(report)
    if motor == "default":
        assert lines == [], lines
    else:
        assert len(lines) == 1 and lines[0].startswith(f"status speed-limited, but {k} steps is safe"), lines


@pytest.mark.parametrize("side", ["claim-false", "claim-holds"])
def test_no_step_meets_the_target_fails_just_inside_the_status_tolerance_and_holds_just_outside(coarse, side):
    """``quantisation-limited`` claims that no whole step count meets the target within the status
    tolerance: the 3:1 motor's 7 bar row at the first step count short of the target, and the target put
    just inside and just outside that tolerance less its slack above the row's re-simulated speed (the
    neighbours are a step's 0.022 m/s away, further from it)."""
    from tpk_opt.gate.check import judged_point
    from tpk_opt.gate.steps import point_spec

    la, table, k = coarse
    row = dict(table.rows[1])
    res = simulate(la, row["pressure_bar"], float(la.area_at_steps_mm2(k)))
    shift = 0.2 * TARGET_MET_SLACK_MPS
    miss = SPEED_TOLERANCE_MPS - TARGET_MET_SLACK_MPS + (-shift if side == "claim-false" else shift)
    moved = la.replace(target_speed_mps=res.exit_speed_mps + miss)  # the row is short of it by ``miss``
    row.update(motor_steps=k, angle_deg=float(la.angle_at_steps_deg(k)), area_mm2=res.area_mm2,
               exit_speed_mps=res.exit_speed_mps, peak_overload_g=res.peak_overload_g,
               peak_pressure_bar=res.peak_pressure_bar, exit_time_s=res.exit_time_s,
               status=Status.QUANTISATION_LIMITED)
    sim = Resimulator(moved, moved.max_overload_g, robust=False)
    lines = judged_point(sim, point_spec("row", row["depth_m"], None, k, [row], moved.sea, row), 0.1).violations
    if side == "claim-holds":
        assert lines == [], lines
    else:
        assert len(lines) == 1 and TARGET_MET in lines[0] and lines[0].split(" but ")[1].startswith(f"{k} steps"), lines


# ----------------------------------------------------------------------------- the tolerance box
#: The box of tpk_opt/data/defaults.toml, written out: [launcher] and [tolerances] (nominal +- delta).
BOX = {"air_temperature_k": (293.15 - 15.0, 293.15 + 15.0),
       "cylinder_pressure_pa": (210e5, 230e5),  # 220 +- 10 bar
       "vehicle_mass_kg": (19.8, 20.2),
       "discharge_coefficient": (0.93, 0.97),
       "friction_force_n": (0.0,)}  # known exactly: no second value, no repeated corner


def test_every_axis_of_the_tolerance_box_is_the_configurations(la):
    box = corners(la)
    assert set(box[0]) == set(BOX)
    for name, values in BOX.items():
        assert sorted({c[name] for c in box}) == pytest.approx(sorted(values), rel=1e-12, abs=0), name
    expected = [dict(zip(BOX, combo)) for combo in itertools.product(*BOX.values())]
    assert len(box) == len(expected) == 16
    for corner in expected:  # every corner once
        assert sum(all(c[k] == pytest.approx(v, rel=1e-12) for k, v in corner.items()) for c in box) == 1
    # a 2-D table's row: the box is centred on the row's air temperature, 283.15 +- 15 K, the rest unchanged
    cold = corners(la, 283.15)
    assert sorted({c["air_temperature_k"] for c in cold}) == pytest.approx([268.15, 298.15], rel=1e-12)
    assert [{k: v for k, v in c.items() if k != "air_temperature_k"} for c in cold] == [
        {k: v for k, v in c.items() if k != "air_temperature_k"} for c in box]
    # the motor's step error (motor_steps = 1): one step either way, clipped to the valve's range
    top = la.max_motor_steps - 1
    assert step_range(1222, 1, top) == [1221, 1222, 1223]
    assert step_range(0, 1, top) == [0, 1] and step_range(top, 1, top) == [top - 1, top]


def test_the_gates_worst_corner_is_the_independent_models(la, robust):
    """The gate's worst-case overload of the 7 bar row is the scipy model's largest peak over the box
    written out above, at one step more open (the worst of steps -1, 0, +1: the most open)."""
    pt = robust.points[2]
    area = float(la.valve.area_mm2(la.motor.angle_deg(pt.motor_steps - 1)))
    peaks = []
    for t, p, m, mu, f in itertools.product(*BOX.values()):
        q = Plain.from_launcher(la.replace(air_temperature_k=t, cylinder_pressure_bar=p / 1e5, vehicle_mass_kg=m,
                                           discharge_coefficient=mu, friction_force_n=f), pt.pressure_bar, area)
        peaks.append(float(launch(q)["peak_overload"]))
    assert pt.worst_overload_g == pytest.approx(max(peaks), rel=1e-5)
