"""The valve schedule without a holdback under an overload limit (``--max-overload``): where the
default barrier's answer is not ``ok`` (at 6 bar, 300 deg/s under 40 and 45 g a spurious stall,
17.07 m/s at 24.31 g, unverified) the second barrier (ocp.LIMITED_MU_INIT) is tried and the better
answer kept; where it is ``ok`` the second barrier is never tried, so the schedule is as it was."""
import pytest

from tpk_opt.core.status import SPEED_TOLERANCE_MPS
from tpk_opt.model.schedule_sim import simulate_schedule
from tpk_opt.scheduling import valve_schedule
from tpk_opt.scheduling.ocp import ScheduleProblem
from tpk_opt.scheduling.valve_schedule import AGREE_OVERLOAD_G, AGREE_SPEED_MPS, schedule

pytestmark = pytest.mark.xdist_group("schedule")


@pytest.fixture
def barriers(monkeypatch):
    """The barriers (indices of ScheduleProblem.solvers) of every solve, in order."""
    used = []
    solve = ScheduleProblem.solve

    def spy(self, rate_deg_s, x0, barrier=0):
        used.append(barrier)
        return solve(self, rate_deg_s, x0, barrier)

    monkeypatch.setattr(ScheduleProblem, "solve", spy)
    return used


@pytest.mark.slow  # 4-5 s each: the fixed setting, the limited problem with both barriers, two re-simulations
@pytest.mark.parametrize("limit, peak", [(40.0, 39.855), (45.0, 44.601)])
def test_a_limit_above_the_unlimited_optimum_meets_the_target(launcher, barriers, limit, peak):
    """The unlimited optimum at 6 bar, 300 deg/s is 34.43 g: under 40 and 45 g the target is in reach.
    Measured by the re-simulation: 18.899999 m/s at 39.855 and 44.601 g (the default barrier alone:
    unverified, 17.07 m/s at 24.31 g, the re-simulated vehicle stopping in the tube)."""
    r = schedule(launcher, 6.0, 300.0, max_overload_g=limit)
    assert r.status == "ok", r.message
    assert barriers == [0, 1]  # the default barrier's answer was not ok
    assert abs(r.exit_speed_mps - launcher.target_speed_mps) <= SPEED_TOLERANCE_MPS
    assert abs(r.resim_exit_speed_mps - launcher.target_speed_mps) <= SPEED_TOLERANCE_MPS
    assert r.peak_overload_g <= limit + 1e-6 and r.resim_peak_overload_g < limit
    assert r.resim_peak_overload_g == pytest.approx(peak, abs=0.01)
    fresh = simulate_schedule(launcher, 6.0, r.time_s, r.angle_deg)  # afresh from the nodes alone
    assert fresh.success and fresh.peak_overload_g < limit
    assert fresh.exit_speed_mps == pytest.approx(r.resim_exit_speed_mps, abs=1e-9)
    assert fresh.v_mps[fresh.time_s > 0.01].min() > 1.0  # no near-stall mid-stroke
    assert r.largest_rate_deg_s <= 300.0 * (1 + 1e-6)


@pytest.mark.slow  # 4 s: one barrier, one start
def test_an_ok_schedule_never_tries_the_second_barrier(launcher, barriers):
    """At 6 bar, 300 deg/s under 50 g the default barrier's answer is ok (47.917 g): the second barrier is
    not tried, so the schedule is the one-barrier schedule (the CLI's outputs byte for byte, measured)."""
    r = schedule(launcher, 6.0, 300.0, max_overload_g=50.0)
    assert r.status == "ok", r.message
    assert barriers == [0]  # the fixed setting's start only (no last rate's answer)
    assert r.resim_peak_overload_g == pytest.approx(47.919, abs=0.01)


@pytest.mark.extended  # CI's budget (10 minutes): -m extended
def test_a_trade_off_keeps_the_default_barriers_warm_start(launcher, barriers):
    """The second barrier's answer is no rate's warm start: a trade-off's 1000 deg/s row (ok with the
    default barrier from the 300 deg/s row's default answer) is as it was, the 300 deg/s row now ok."""
    slow, fast = valve_schedule.rate_tradeoff(launcher, 6.0, [300.0, 1000.0], max_overload_g=45.0)
    assert slow.status == "ok" and fast.status == "ok"
    assert barriers == [0, 1, 0, 0]  # 300: default, second; 1000: default from both starts
    assert fast.resim_peak_overload_g == pytest.approx(44.582, abs=0.01)


@pytest.mark.slow  # 5-6 s
def test_deep_under_a_limit_below_the_optimum_the_answer_is_speed_limited(launcher):
    """10 bar, 300 deg/s under 40 g (the unlimited optimum 56.73 g): the default barrier's answer was a
    spurious stall (15.45 m/s at 28.97 g, unverified); the second's is speed-limited, measured 15.0436 m/s
    at 40.001 g re-simulated."""
    r = schedule(launcher, 10.0, 300.0, max_overload_g=40.0)
    assert r.status == "speed-limited", r.message
    assert abs(r.resim_exit_speed_mps - r.exit_speed_mps) <= AGREE_SPEED_MPS
    assert r.peak_overload_g <= 40.0 + 1e-6 and r.resim_peak_overload_g <= 40.0 + AGREE_OVERLOAD_G
    assert r.exit_speed_mps == pytest.approx(15.0436, abs=1e-3)
