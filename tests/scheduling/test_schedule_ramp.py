"""A valve schedule with the main valve's opening ramp: the optimal control problem (RK4, the smooth
corner) and its adaptive re-simulation (the exact ramp) agree, and the ramp changes the schedule."""
import pytest

from tpk_opt import schedule


@pytest.mark.slow  # the default suite's time (2 minutes on two cores)
def test_a_schedule_honours_the_opening_ramp(launcher):
    instant = schedule(launcher, 6.0, max_rate_deg_s=300.0)
    ramp = schedule(launcher.replace(opening_time_s=0.01), 6.0, max_rate_deg_s=300.0)
    assert ramp.status == "ok" and ramp.exit_speed_mps == pytest.approx(18.9, abs=1e-6)
    # re-simulated with CVODES on the exact ramp (measured +2.5e-4 m/s, +3.5e-3 g)
    assert ramp.resim_exit_speed_mps == pytest.approx(ramp.exit_speed_mps, abs=2e-3)
    assert ramp.resim_peak_overload_g == pytest.approx(ramp.peak_overload_g, abs=2e-2)
    assert ramp.fixed_peak_overload_g < instant.fixed_peak_overload_g  # the ramp softens the start
    assert ramp.fixed_angle_deg < instant.fixed_angle_deg  # and needs a more open ball valve
