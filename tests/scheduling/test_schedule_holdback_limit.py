"""The valve schedule of a launcher with a holdback under an overload limit (``--max-overload``):
the limited problem converges to the schedule that meets the target where one exists (it ended in a
spurious stall, 17.31 m/s at 26.27 g, at 40, 45 and 50 g: ocp.LIMITED_MU_INIT), and a limit below the
release's own overload ``(R - F_f) / (m g)`` is infeasible in one line without a problem solved."""
import json

import pytest
from conftest import run_cli as run

from tpk_opt.core.status import SPEED_TOLERANCE_MPS
from tpk_opt.model.schedule_model import release_overload_g
from tpk_opt.model.schedule_sim import simulate_schedule
from tpk_opt.scheduling.valve_schedule import AGREE_OVERLOAD_G, AGREE_SPEED_MPS, schedule

pytestmark = pytest.mark.xdist_group("schedule")

#: The issue's holdback [N] (its release at 25.49 g on the default 20 kg vehicle without friction).
RELEASE_N = 5000.0


def test_the_release_overload(launcher):
    assert release_overload_g(5000.0, 0.0, 20.0) == pytest.approx(5000.0 / (20.0 * 9.80665), rel=1e-15)
    assert release_overload_g(5000.0, 2000.0, 20.0) == pytest.approx(3000.0 / (20.0 * 9.80665), rel=1e-15)
    assert release_overload_g(2000.0, 3000.0, 20.0) == 0.0  # the friction holds it beyond the latch
    assert release_overload_g(0.0, 0.0, 20.0) == 0.0


@pytest.mark.slow  # CI's budget: the default suite runs in 2 minutes
@pytest.mark.parametrize("limit", [25.0])
def test_a_limit_below_the_release_overload_is_infeasible_in_one_line(launcher, capsys, tmp_path, limit):
    """5 kN lets the 20 kg vehicle go at 25.49 g whatever the valve does: a limit of 25 g is
    infeasible with no problem solved (IPOPT took 96 iterations and 16 s to say so at 20 g), one line and exit 1
    from the command, its JSON an object without a schedule."""
    la = launcher.replace(release_force_n=RELEASE_N)
    floor = release_overload_g(RELEASE_N, la.friction_force_n, la.vehicle_mass_kg)
    assert limit < floor < 25.5
    r = schedule(la, 6.0, 300.0, max_overload_g=limit)
    assert r.status == "infeasible" and r.screened and r.let_go and not r.success and r.iterations == 0
    assert r.message == (f"no schedule: the holdback lets the vehicle go at 25.49 g, over the limit of {limit:g} g "
                         "whatever the valve does ((R - F_f) / (m g), launcher.release_force_n = 5000 N)")
    payload = r.to_dict()
    assert payload["schedule"] is None and payload["release_time_s"] is None and json.dumps(payload)
    config = tmp_path / "r5k.toml"
    config.write_text("[launcher]\nrelease_force_n = 5000\n")
    code, out, err = run(capsys, "schedule", "--config", config, "--pressure", "6", "--max-rate-deg-s", "300",
                         "--max-overload", f"{limit:g}", "-q")
    assert code == 1 and err == ""
    assert out.strip().splitlines() == [f"6 bar (49.6 m): {r.message}"]


def _independent(la, r):
    """The schedule re-simulated afresh from its nodes alone (schedule_sim, CVODES)."""
    return simulate_schedule(la, 6.0, r.time_s, r.angle_deg)


@pytest.mark.slow  # 8-10 s each: the fixed setting, the limited problem, the re-simulation
@pytest.mark.parametrize("limit", [45.0, 50.0])
def test_a_limited_holdback_schedule_meets_the_target(launcher, limit):
    """5 kN at 6 bar, 300 deg/s: the unlimited optimum (41.5 g) is feasible under 45 and 50 g, so the
    limited schedule meets the target. Measured: 18.8999991 (45 g) and 18.8999995 m/s (50 g) by the
    re-simulation, peaks 44.9970 and 49.9945 g by it (the optimiser's 44.9961, 49.9907 g)."""
    la = launcher.replace(release_force_n=RELEASE_N)
    r = schedule(la, 6.0, 300.0, max_overload_g=limit)
    assert r.status == "ok", r.message
    assert abs(r.exit_speed_mps - la.target_speed_mps) <= SPEED_TOLERANCE_MPS
    assert abs(r.resim_exit_speed_mps - la.target_speed_mps) <= SPEED_TOLERANCE_MPS
    assert r.peak_overload_g <= limit + 1e-6
    fresh = _independent(la, r)
    assert fresh.success and fresh.peak_overload_g < limit
    assert fresh.exit_speed_mps == pytest.approx(r.resim_exit_speed_mps, abs=1e-9)
    assert abs(fresh.exit_speed_mps - la.target_speed_mps) <= SPEED_TOLERANCE_MPS
    # the vehicle never nearly stalls (the wrong point had it at rest mid-stroke): every sample after the
    # first motion's is well under way
    moving = fresh.time_s > fresh.release_time_s + 0.01
    assert fresh.v_mps[moving].min() > 1.0
    assert fresh.release_time_s == pytest.approx(r.release_time_s, abs=1e-6)
    assert r.largest_rate_deg_s <= 300.0 * (1 + 1e-6)
    assert r.launch.mass_residual < 1e-12 and r.launch.energy_residual < 1e-8


@pytest.mark.slow  # 8-10 s: as above
def test_a_limit_under_the_unlimited_optimum_comes_closest(launcher):
    """Under 40 g the target is out of reach at 300 deg/s (the unlimited optimum is 41.5 g): the schedule
    is speed-limited, its exit speed the re-simulation's within the agreement; measured 18.3802 m/s, 40.0000
    g by the optimiser and 40.0013 g by the re-simulation."""
    la = launcher.replace(release_force_n=RELEASE_N)
    r = schedule(la, 6.0, 300.0, max_overload_g=40.0)
    assert r.status == "speed-limited", r.message
    assert 18.0 < r.exit_speed_mps < la.target_speed_mps - SPEED_TOLERANCE_MPS
    assert r.resim_exit_speed_mps == pytest.approx(r.exit_speed_mps, abs=1e-4)
    assert r.peak_overload_g <= 40.0 + 1e-6 and r.resim_peak_overload_g <= 40.0 + AGREE_OVERLOAD_G
    assert abs(r.resim_exit_speed_mps - r.exit_speed_mps) <= AGREE_SPEED_MPS
