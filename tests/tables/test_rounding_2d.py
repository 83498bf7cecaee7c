"""Points between rows at the overload limit: the carrier's rounding to whole steps.

Near a 45 g limit one motor step moves the peak overload by about 0.018 g, more than the 0.01 g
margin the builder keeps at its rows, so the carrier's rounding can put a point between rows one
step more open than that point's own best. No inserted row removes the rounding; the builder
judges such points by the gate's adaptive launch against the limit itself, and along the air
temperature it judges every stair of the carrier's staircase, as ``tpk-opt check`` does. The
references here are the adaptive launches (:func:`tpk_opt.simulate`) at the carrier's steps.
"""
import pytest

from tpk_opt import Launcher, build_table, check_table, simulate
from tpk_opt.config.environment import depth_to_pressure_bar
from tpk_opt.config.tablefile import carrier_steps, carrier_steps_2d, temperature_dk
from tpk_opt.core.status import INTERPOLATION_MARGIN_G, safe_limit_g
from tpk_opt.tables.refine import setting_at_depth, solve_columns
from tpk_opt.tables.refine_2d import (
    MAX_ROUNDS,
    _between_columns,
    carrier_runs,
    judge_between_columns,
    judge_temperature_runs,
)
from tpk_opt.tables.rows import evaluate

#: The module's columns are solved once (``--dist loadgroup``).
pytestmark = pytest.mark.xdist_group("rounding-2d")

LIMIT_G = 45.0
DEPTHS_M = [58.0, 66.0]
TEMPS_K = [278.0, 293.0, 308.0]


@pytest.fixture(scope="module")
def la45():
    return Launcher.default().replace(max_overload_g=LIMIT_G)


def at_temperature(la):
    return lambda t: la.replace(air_temperature_k=t)


@pytest.fixture(scope="module")
def columns(la45):
    """Rows at 58 and 66 m and 278, 293, 308 K under 45 g: every one overload-limited."""
    cols = solve_columns([la45.replace(air_temperature_k=t) for t in TEMPS_K], DEPTHS_M, False)
    assert all(row["status"] == "overload-limited" for d in DEPTHS_M for _, row in cols[d])
    return cols


@pytest.mark.parametrize("steps_a, steps_b", [(1655, 1707), (1707, 1655), (1700, 1700), (1700, 1701)])
def test_carrier_runs_are_the_ends_of_every_stair(steps_a, steps_b):
    t_a, t_b = 2780, 2930
    stairs = {}
    for t in range(t_a + 1, t_b):  # every temperature the carrier reads between the columns
        stairs.setdefault(carrier_steps(t, t_a, steps_a, t_b, steps_b), []).append(t)
    expected = sorted({(t, k) for k, ts in stairs.items() for t in (ts[0], ts[-1])})
    assert carrier_runs(t_a, steps_a, t_b, steps_b) == expected
    assert all(ts == list(range(ts[0], ts[-1] + 1)) for ts in stairs.values())  # a stair is one run


def test_the_interpolation_before_rounding_is_the_carriers_rule_unrounded():
    """``rounded=False``: the exact fraction the carrier rounds half up (1-D and in a cell)."""
    from fractions import Fraction

    for x in range(2780, 3081, 7):
        exact = carrier_steps(x, 2780, 1655, 3080, 1756, rounded=False)
        assert exact == pytest.approx(float(1655 + Fraction(101 * (x - 2780), 300)), rel=1e-15)
        assert -0.5 < carrier_steps(x, 2780, 1655, 3080, 1756) - exact <= 0.5
    cell = (58000, 66000, 2780, 3080, 1655, 1756, 1599, 1701)
    for d, t in [(62000, 2930), (58000, 2780), (65999, 3079), (60123, 2801)]:
        exact = carrier_steps_2d(d, t, *cell, rounded=False)
        u, w = Fraction(d - 58000, 8000), Fraction(t - 2780, 300)
        reference = (1 - u) * ((1 - w) * 1655 + w * 1756) + u * ((1 - w) * 1599 + w * 1701)
        assert exact == pytest.approx(float(reference), rel=1e-15)
        assert -0.5 < carrier_steps_2d(d, t, *cell) - exact <= 0.5


def test_points_between_columns_pass_only_where_the_adaptive_launch_is_under_the_limit(la45, columns):
    """Cell centres and points halfway between columns: every one the builder lets pass is under
    the limit by the adaptive launch at the carrier's steps, and some of them are over the builder's
    margin on the design path (the rounding the margin cannot absorb)."""
    bad = set(judge_between_columns(at_temperature(la45), DEPTHS_M, TEMPS_K, columns, False))
    over_margin = 0
    for kind, depth, temp, steps, corners, _ in _between_columns(DEPTHS_M, TEMPS_K, columns):
        if (kind, depth, temp) in bad:
            continue
        la = la45.replace(air_temperature_k=temp)
        pressure = float(depth_to_pressure_bar(depth, *la.sea))
        launch = simulate(la45, pressure, float(la.area_at_steps_mm2(steps)), air_temperature_k=temp)
        assert launch.success and launch.peak_overload_g <= LIMIT_G - INTERPOLATION_MARGIN_G, (kind, depth, temp)
        shot = evaluate(la, [setting_at_depth(la, corners[0][0], depth)], [steps], fine=True)[0]
        over_margin += shot.peak_overload_g > safe_limit_g(LIMIT_G)
    assert over_margin > 0


@pytest.mark.slow  # CI's budget: the default suite runs in 2 minutes
def test_a_pair_of_columns_is_flagged_where_a_temperature_between_is_over_the_limit(la45, columns):
    """Along each row depth between two columns, the adaptive launch at the carrier's steps at every
    tenth of a kelvin (what the gate bounds): :func:`judge_temperature_runs` flags every pair of
    columns where one is over the limit, and only pairs where one is over the limit less
    :data:`INTERPOLATION_MARGIN_G`; a flagged and an unflagged pair both occur here."""
    depths = DEPTHS_M[:1]  # 58 m: over the limit between 278 and 293 K (45.003 g), not between 293 and 308 K
    flagged = judge_temperature_runs(at_temperature(la45), depths, TEMPS_K, columns)
    assert all(kind == "run" and depth in depths for kind, depth, _ in flagged)
    t_dk = [temperature_dk(t) for t in TEMPS_K]
    peaks = {}
    for j in range(len(TEMPS_K) - 1):
        peaks[j] = []
        for depth in depths:
            s_a, s_b = (columns[depth][i][1]["motor_steps"] for i in (j, j + 1))
            pressure = float(depth_to_pressure_bar(depth, *la45.sea))
            for t in range(t_dk[j] + 1, t_dk[j + 1]):
                area = float(la45.area_at_steps_mm2(carrier_steps(t, t_dk[j], s_a, t_dk[j + 1], s_b)))
                peaks[j].append(simulate(la45, pressure, area, air_temperature_k=t / 10.0).peak_overload_g)
    pairs = {j for j in peaks for _, _, t in flagged if TEMPS_K[j] < t < TEMPS_K[j + 1]}
    over = {j for j, n in peaks.items() if max(n) > LIMIT_G}
    near = {j for j, n in peaks.items() if max(n) > LIMIT_G - INTERPOLATION_MARGIN_G}
    assert over <= pairs <= near, {j: max(n) for j, n in peaks.items()}
    assert 0 < len(pairs) < len(peaks), {j: max(n) for j, n in peaks.items()}


@pytest.mark.extended  # about 70 s
def test_a_45_g_2d_table_converges_and_passes_the_gate(la45):
    """58 and 66 m at 278 and 308 K under 45 g (every row overload-limited): the refinement ends
    with nothing failing before its last round, and ``tpk-opt check`` passes the table, its
    temperature points (the staircases between the columns) among its points."""
    lines = []
    table = build_table(la45, depths_m=DEPTHS_M, temperatures_k=[278.0, 308.0], progress=lines.append)
    rounds = [line for line in lines if "between temperature columns" in line]
    assert ": 0 points fail;" in rounds[-1] and len(rounds) < MAX_ROUNDS, rounds
    report = check_table(table, la45)
    assert report.passed, [v for _, v in report.violations()][:3]
    assert "temperature-point" in {p.kind for p in report.points}


def test_a_setting_moved_to_another_depth_launches_there(la45, columns):
    """A setting that carries its own row's adaptive launch, moved to another depth: the builder's
    adaptive launches of the moved setting are those at the new depth, not the carried one."""
    import dataclasses

    from tpk_opt.tables.adaptive_launches import AdaptiveLaunches, row_parameters_of

    setting = columns[DEPTHS_M[0]][0][0]
    la = la45.replace(air_temperature_k=TEMPS_K[0])
    carried = dataclasses.replace(setting, launch=simulate(la, setting.pressure_bar))  # the open valve, at 58 m
    moved = setting_at_depth(la, carried, 100.0)
    at_100 = simulate(la, moved.pressure_bar)
    assert moved.launch is None and at_100.peak_overload_g != carried.launch.peak_overload_g
    assert AdaptiveLaunches(la, moved, row_parameters_of(la, moved))(0).peak_overload_g == at_100.peak_overload_g
