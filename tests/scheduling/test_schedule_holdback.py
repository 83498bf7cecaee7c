"""The valve schedule of a launcher with a holdback (issue 44): the independent re-simulation
(schedule_sim) integrates the hold and places the release as an event, the optimal-control problem
has a hold phase closed by the release, and a latch that never lets go is said in one line."""
import json

import numpy as np
import pytest
from conftest import run_cli as run

from tpk_opt import simulate
from tpk_opt.model.schedule_sim import simulate_schedule
from tpk_opt.scheduling.valve_schedule import schedule

pytestmark = pytest.mark.xdist_group("schedule")

#: The optimiser's release against the re-simulation's [s]. The OCP's hold is RK4 (a third as many
#: segments as the motion's, four steps each) with the release an equality at its end; CVODES's hold
#: (rtol 1e-10) places it by Newton's method on the margin. Measured at 6 bar, 5 kN: 3e-11 s (300
#: deg/s) to 1e-8 s (1000 deg/s, the valve moving fast in the hold); 1e-6 s is a hundred times that
#: and 1e-4 of the hold.
AGREE_RELEASE_S = 1e-6


@pytest.mark.parametrize("release, friction, pressure, angle_deg, times", [
    (5000.0, 0.0, 6.0, 20.0, [0.0, 0.03, 0.2]),      # the launcher: 5 kN at 6 bar
    (20000.0, 0.0, 6.0, 30.0, [0.0, 0.03, 0.2]),     # a long hold, the peak at the release
    (5000.0, 2000.0, 2.0, 35.0, [0.0, 0.03, 0.2]),   # with sliding friction
    (2000.0, 3000.0, 6.0, 25.0, [0.0, 0.03, 0.2]),   # a latch weaker than the friction
    (5000.0, 0.0, 6.0, 20.0, [0.0, 0.001, 0.002]),   # the release after the schedule's last node
])
def test_a_constant_schedule_with_a_holdback_is_the_fixed_setting(launcher, release, friction, pressure, angle_deg,
                                                                   times):
    """A schedule that holds the angle from ignition, re-simulated with a holdback, is simulate()'s
    launch at that angle with the same holdback: two integrations of the hold, the release placed
    by Newton's method (schedule_sim) and by regula falsi (model/holdback.py). The tolerances are
    the held-angle test's without a holdback (test_schedule.py: both CVODES at rtol 1e-10); measured
    at most 2e-8 m/s, 1.1e-8 g, 1.3e-11 s of release and 6e-11 s of exit."""
    la = launcher.replace(release_force_n=release, friction_force_n=friction)
    ref = simulate(la, pressure, float(la.valve.area_mm2(angle_deg)))
    held = simulate_schedule(la, pressure, times, [angle_deg] * len(times))
    assert ref.success and held.success, (ref.message, held.message)
    assert held.exit_speed_mps == pytest.approx(ref.exit_speed_mps, abs=1e-6)
    assert held.peak_overload_g == pytest.approx(ref.peak_overload_g, abs=1e-5)
    assert held.release_time_s == pytest.approx(ref.release_time_s, abs=1e-8)
    assert held.exit_time_s == pytest.approx(ref.exit_time_s, abs=1e-8)
    assert held.mass_residual < 1e-12 and held.energy_residual < 1e-8
    # the hold's samples are at rest and without overload, the motion starts at the release with the jump
    at_release = np.nonzero(held.time_s == held.release_time_s)[0]  # the hold's last sample, the motion's first
    assert at_release.size == 2 and at_release[1] == at_release[0] + 1
    hold = slice(0, at_release[0] + 1)
    assert held.x_m[hold].max() == 0.0 and held.v_mps[hold].max() == 0.0 and held.overload_g[hold].max() == 0.0
    jump = max(release - friction, 0.0) / (la.vehicle_mass_kg * 9.80665)
    assert held.overload_g[at_release[1]] == pytest.approx(jump, rel=1e-9, abs=1e-12)


def test_without_a_holdback_there_is_no_release(launcher):
    launch = simulate_schedule(launcher, 6.0, [0.0, 0.03], [20.0, 20.0])
    assert launch.success and launch.release_time_s is None


@pytest.mark.slow  # CI's budget: the default suite runs in 2 minutes
def test_a_latch_that_never_lets_go(launcher, capsys, tmp_path):
    """R above what the charge can push (the chamber and cylinder level off at 1.85e5 N at 6 bar): the
    re-simulation is a no-exit saying so, the schedule infeasible without a problem solved, the command
    one line and exit 1 (no schedule), its JSON an object."""
    la = launcher.replace(release_force_n=1e6)
    launch = simulate_schedule(la, 6.0, [0.0, 0.05], [0.0, 0.0])
    assert launch.status == "no-exit" and launch.exit_speed_mps is None and launch.release_time_s is None
    assert launch.message.startswith("the holdback never lets go: the net pressure force reaches 1.85")
    r = schedule(la, 6.0, 300.0)
    assert r.status == "infeasible" and not r.let_go and not r.success and r.iterations == 0
    assert "never lets go" in r.message and "\n" not in r.message
    payload = r.to_dict()
    assert payload["schedule"] is None and payload["release_time_s"] is None and json.dumps(payload)
    config = tmp_path / "latch.toml"
    config.write_text("[launcher]\nrelease_force_n = 1e6\n")
    code, out, err = run(capsys, "schedule", "--config", config, "--pressure", "6", "--rates", "10,300", "-q")
    assert code == 1 and err == ""
    assert out.strip().splitlines() == [f"6 bar (49.6 m): {r.message}"]


@pytest.mark.slow  # 8 s: a schedule of a holdback launcher and its fixed setting
def test_a_holdback_schedule(launcher):
    """The issue's holdback, 5 kN at 6 bar, scheduled at 300 deg/s with the peak minimised."""
    la = launcher.replace(release_force_n=5000.0)
    r = schedule(la, 6.0, 300.0)
    assert r.status == "ok", r.message
    assert r.exit_speed_mps == pytest.approx(la.target_speed_mps, abs=1e-6)
    # the independent re-simulation: the target met as closely as without a holdback (test_schedule.py)
    assert r.resim_exit_speed_mps == pytest.approx(la.target_speed_mps, abs=1e-4)
    assert r.resim_release_time_s == pytest.approx(r.release_time_s, abs=AGREE_RELEASE_S)
    assert r.launch.mass_residual < 1e-12 and r.launch.energy_residual < 1e-8
    assert r.largest_rate_deg_s <= 300.0 * (1 + 1e-6)
    # the overload limit (launcher.max_overload_g) holds by the re-simulation, well under the fixed setting's
    # peak (53.6 g); no schedule goes below the release's own overload R / (m g) (no friction)
    floor = la.release_force_n / (la.vehicle_mass_kg * 9.80665)
    assert floor - 1e-6 <= r.resim_peak_overload_g <= la.max_overload_g
    assert r.resim_peak_overload_g < 0.8 * r.fixed_peak_overload_g
    # measured: 41.500 g, the re-simulation within 3.1e-6 g (the promise of "ok" is AGREE_OVERLOAD_G)
    assert r.resim_peak_overload_g == pytest.approx(r.peak_overload_g, abs=1e-3)
    # the schedule's nodes: the hold's, the release among them, then the motion's
    assert r.release_time_s in r.time_s and r.time_s[-1] == pytest.approx(r.launch.exit_time_s, rel=1e-3)
    assert r.to_dict()["release_time_s"] == r.release_time_s and "the latch lets go at" in r.message
