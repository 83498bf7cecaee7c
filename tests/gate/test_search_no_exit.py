"""The gate's search does not stop at the no-exit boundary (issue 42).

A launcher with a 3.0 m stroke, 222.7 m deep: fully open the vehicle swings in the tube for good (its
stalls followed, tpk_opt.model.stall), and so it does at every one of the search's first samples;
about 100-230 steps more closed it leaves the tube at a few tenths of a m/s under the limit (at 180 m,
the recipe before the stalls were followed, every count now leaves). A no-exit count is not an exit
speed of 0 in a Lipschitz bound (the speed jumps at the boundary): the search bounds the launch's
travel ratio (largest travel over the stroke, 1 when it leaves) between no-exit samples and bisects
where one end exits and the other does not.
"""
import json
import math

import pytest
from conftest import run_cli as run

from tpk_opt import Launcher, simulate
from tpk_opt.config.environment import depth_to_pressure_bar
from tpk_opt.config.tablefile import Table, table_meta
from tpk_opt.gate.search import INITIAL_SAMPLES, best_safe_setting

#: About 25 s in all: every first sample's launch stalls and is followed (tpk_opt.model.stall).
pytestmark = pytest.mark.slow  # every launch of the first samples stalls and is followed (about 20 s)

DEPTH_M = 222.7


@pytest.fixture(scope="module")
def long_stroke():
    """The thesis's launcher with a 3.0 m stroke (the issue's recipe)."""
    return Launcher.default().replace(stroke_m=3.0)


class Launches:
    """The search's view of the launcher (what the gate's resimulator gives it), memoised, counting."""

    def __init__(self, launcher):
        self.launcher, self.n_max, self.robust = launcher, launcher.max_overload_g, False
        self.top = launcher.max_motor_steps - 1
        self.memo = {}

    def launch(self, pressure, steps, temperature=None):
        key = (pressure, steps)
        if key not in self.memo:
            self.memo[key] = simulate(self.launcher, pressure, float(self.launcher.area_at_steps_mm2(steps)))
        return self.memo[key]


@pytest.fixture(scope="module")
def searched(long_stroke):
    """The search at 222.7 m for any safe exiting count (a no-exit point's threshold: the target less
    the tolerance), and the launches it made."""
    sim = Launches(long_stroke)
    p = float(depth_to_pressure_bar(DEPTH_M, *long_stroke.sea))
    best = best_safe_setting(sim, p, None, long_stroke.target_speed_mps - 0.1, (0,))
    return sim, p, best


def test_every_first_sample_stalls_in_the_tube(long_stroke, searched):
    """The recipe holds: the open valve and every first sample fail to leave the tube."""
    sim, p, _ = searched
    top = sim.top
    first = {round(i * top / (INITIAL_SAMPLES - 1)) for i in range(INITIAL_SAMPLES)}
    for k in first:
        res = sim.launch(p, k)
        assert not res.success and 0.0 <= res.travel_ratio < 1.0, (k, res.status)


def test_the_search_finds_a_safe_exiting_count_beyond_the_no_exit_samples(long_stroke, searched):
    sim, p, best = searched
    assert best.steps is not None and not best.exhausted
    res = simulate(long_stroke, p, float(long_stroke.area_at_steps_mm2(best.steps)))
    assert res.success and res.peak_overload_g <= long_stroke.max_overload_g
    assert res.exit_speed_mps == pytest.approx(best.exit_speed_mps, rel=1e-9)
    # the best of the exiting band: no count of a scan beside it (every 4th step, the band's side the
    # open valve is on) is faster under the limit by more than the search's resolution
    scan = [sim.launch(p, k) for k in range(max(best.steps - 24, 0), best.steps + 25, 4)]
    fastest = max(r.exit_speed_mps for r in scan if r.success and r.peak_overload_g <= long_stroke.max_overload_g)
    assert best.exit_speed_mps >= fastest - 0.005


def test_the_travel_ratio_is_one_on_exit_and_the_largest_travel_otherwise(long_stroke, searched):
    sim, p, best = searched
    exits = simulate(long_stroke, p, float(long_stroke.area_at_steps_mm2(best.steps)))
    stalls = simulate(long_stroke, p)
    assert exits.travel_ratio == 1.0
    assert stalls.travel_ratio == pytest.approx(float(max(stalls.x_m)) / long_stroke.stroke_m, rel=1e-12)
    assert 0.5 < stalls.travel_ratio < 1.0
    assert stalls.figures_only().travel_ratio == stalls.travel_ratio  # kept where the histories are dropped


def _one_row_table(launcher, depth_m, steps):
    """A one-row table at ``steps`` with the adaptive simulation's figures (the gate's own)."""
    p = float(depth_to_pressure_bar(depth_m, *launcher.sea))
    angle, area = launcher.setting_at_steps(steps)
    res = simulate(launcher, p, float(area))
    assert not res.success
    row = {"depth_m": depth_m, "pressure_bar": p, "area_mm2": float(area), "angle_deg": float(angle),
           "motor_steps": steps, "exit_speed_mps": None, "peak_overload_g": res.peak_overload_g,
           "peak_pressure_bar": res.peak_pressure_bar, "exit_time_s": None, "status": "no-exit",
           "optimal_area_mm2": launcher.valve_area_max_mm2}
    grid = {"requested_depths_m": [depth_m], "inserted_depths_m": [], "refined": True}
    return Table(table_meta(launcher, grid), [row])


def test_a_no_exit_row_at_the_open_valve_fails_where_a_more_closed_count_exits_safely(capsys, tmp_path,
                                                                                     long_stroke):
    config = tmp_path / "stroke3.toml"
    config.write_text(long_stroke.to_toml())
    table = tmp_path / "t.csv"
    _one_row_table(long_stroke, DEPTH_M, 0).write(table)
    code, out, err = run(capsys, "check", table, "--config", config, "--json", "-q")
    report = json.loads(out)
    lines = [v for pt in report["points"] for v in pt["violations"]]
    assert code == 1 and not report["passed"], lines
    found = [ln for ln in lines if "no exit: the vehicle does not leave the tube, but the gate's search finds a safe "
             "setting here: " in ln]
    assert len(found) == 1, lines
    steps = int(found[0].split("setting here: ")[1].split(" steps")[0])
    res = simulate(long_stroke, report["points"][0]["pressure_bar"], float(long_stroke.area_at_steps_mm2(steps)))
    assert res.success and res.peak_overload_g <= long_stroke.max_overload_g and math.isfinite(res.exit_speed_mps)


@pytest.mark.extended  # about 15 s: CI's ten minutes
def test_a_no_exit_claim_fails_whatever_the_speed_tolerance_where_a_safe_count_exits(long_stroke):
    """Any safe count that gets the vehicle out disproves a ``no-exit`` point, however far from the target:
    with a tolerance wider than the target less that count's speed (0.35 m/s against 18.9), the point
    fails all the same (it passed when a no-exit point searched only for speeds within the target less
    the tolerance)."""
    from tpk_opt.gate.check import check_table

    table = _one_row_table(long_stroke, DEPTH_M, 0)
    report = check_table(table, long_stroke, speed_tol_mps=18.7)
    assert not report.passed
    assert any("no exit: the vehicle does not leave the tube, but the gate's search finds a safe setting" in v
               for _, v in report.violations())
