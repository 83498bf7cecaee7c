"""The 1-D builder judges the ends of the carrier's stairs, not only the midpoints between rows.

The references are the adaptive launches (:func:`tpk_opt.simulate`, the gate's integrator) at the
steps the carrier applies, computed here from the carrier's rule; and the gate itself
(:func:`tpk_opt.check_table`) for a table the builder wrote.
"""
import random

import pytest

from tpk_opt import Launcher, simulate
from tpk_opt.config.carrier import carrier_steps, depth_mm, stairs
from tpk_opt.config.environment import depth_to_pressure_bar
from tpk_opt.core.status import INTERPOLATION_MARGIN_G, Status
from tpk_opt.tables.refine import solve_columns
from tpk_opt.tables.refine_stairs import judge_depth_stairs
from tpk_opt.tables.rows import evaluate

pytestmark = pytest.mark.xdist_group("refine-stairs")

#: An 8 kg vehicle at 25 m/s under a 90 g limit: overload-limited at 40 and 45 m.
LIGHT = dict(vehicle_mass_kg=8.0, target_speed_mps=25.0, max_overload_g=90.0)


@pytest.mark.parametrize("seed", range(6))
def test_the_staircase_is_the_rules_runs_in_either_direction(seed):
    rng = random.Random(seed)
    x_a = rng.randrange(0, 5000)
    x_b = x_a + rng.randrange(1, 4000)
    s_a, s_b = rng.randrange(0, 5334), rng.randrange(0, 5334)
    if seed == 0:
        s_b = s_a  # one stair
    runs = {}
    for x in range(x_a, x_b + 1):
        k = carrier_steps(x, x_a, s_a, x_b, s_b)
        runs[k] = (runs.get(k, (x, x))[0], x)
    got = stairs(x_a, s_a, x_b, s_b)
    assert {k: (lo, hi) for k, lo, hi in got} == runs
    assert [lo for _, lo, _ in got] == sorted(lo for _, lo, _ in got)  # in the order of x
    assert got[0][1] == x_a and got[-1][2] == x_b


@pytest.fixture(scope="module")
def light():
    la = Launcher.default().replace(**LIGHT)
    return la, solve_columns([la], [40.0, 45.0], False)


def test_the_solved_rows_leave_no_stair_over_the_limit(light):
    la, columns = light
    assert [columns[d][0][1]["status"] for d in (40.0, 45.0)] == [Status.OVERLOAD_LIMITED] * 2
    assert judge_depth_stairs([la], columns) == {}


def test_a_stair_one_step_more_open_than_safe_is_found_and_is_over_the_limit(light):
    """The 45 m row moved one step more open (over the limit there): the stair it ends is found,
    and the adaptive launch at the carrier's steps at the failing depth is over the limit."""
    la, columns = light
    setting, row = columns[45.0][0]
    opened = dict(row, motor_steps=row["motor_steps"] - 1)
    doctored = {40.0: columns[40.0], 45.0: [(setting, opened)]}
    assert evaluate(la, [setting], [opened["motor_steps"]])[0].peak_overload_g > la.max_overload_g
    failing = judge_depth_stairs([la], doctored)
    assert list(failing) == [(40.0, 45.0)]
    d_a, d_b = depth_mm(40.0), depth_mm(45.0)
    for d in failing[40.0, 45.0]:
        k = carrier_steps(depth_mm(d), d_a, columns[40.0][0][1]["motor_steps"], d_b, opened["motor_steps"])
        launch = simulate(la, float(depth_to_pressure_bar(d, *la.sea)), float(la.area_at_steps_mm2(k)))
        assert launch.peak_overload_g > la.max_overload_g - INTERPOLATION_MARGIN_G
    worst = failing[40.0, 45.0][0]  # the worst first: the last stair, next to the opened row
    last = stairs(d_a, columns[40.0][0][1]["motor_steps"], d_b, opened["motor_steps"])[-1]
    assert depth_mm(worst) in (last[1], min(last[2], d_b - 1))


def test_a_judged_interval_is_not_judged_again(light, monkeypatch):
    la, columns = light
    memo = {}
    judge_depth_stairs([la], columns, memo)
    import tpk_opt.tables.refine_stairs as module

    def no_launches(*_):
        raise AssertionError("judged again")

    monkeypatch.setattr(module, "_launches", no_launches)
    assert judge_depth_stairs([la], columns, memo) == {}
    copied = {d: [(s, dict(r))] for d, [(s, r)] in columns.items()}  # the same rows, new dicts: the memo answers
    assert judge_depth_stairs([la], copied, memo) == {}
