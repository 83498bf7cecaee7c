"""The one conversion of a valve setting on Launcher: motor steps <-> ball angle <-> flow area <-> opening.

References: the motor's step angle from the configuration's numbers (full-step angle / microsteps /
gear ratio), the overlapping-circles model's end points (A_max fully open, zero area closed), and
round trips through the inverted characteristic.
"""
import numpy as np
import pytest

from tpk_opt import Launcher


@pytest.fixture(scope="module")
def la():
    return Launcher.default()


def test_steps_and_angles_follow_the_configured_motor(la):
    deg_per_step = la.step_angle_deg / la.microsteps / la.gear_ratio
    steps = np.array([0, 1, 17, la.max_motor_steps])
    assert la.angle_at_steps_deg(steps) == pytest.approx(steps * deg_per_step, rel=1e-15)
    assert la.steps_at_angle(steps * deg_per_step) == pytest.approx(steps, rel=1e-14)
    assert la.max_motor_steps == int(np.ceil(la.closing_angle_deg / deg_per_step - 1e-9))


def test_areas_run_from_the_full_open_area_to_closed(la):
    assert la.area_at_steps_mm2(0) == pytest.approx(la.valve_area_max_mm2, rel=1e-12)
    assert la.area_at_angle_mm2(la.closing_angle_deg) == pytest.approx(0.0, abs=1e-9)
    areas = la.area_at_steps_mm2(np.arange(la.max_motor_steps))
    assert np.all(np.diff(areas) < 0)  # every step closes the valve further


def test_round_trips_through_the_inverted_characteristic(la):
    steps = np.arange(0, la.max_motor_steps - 1, 37)
    assert la.steps_at_area(la.area_at_steps_mm2(steps)) == pytest.approx(steps, abs=1e-6)
    angle, area = la.setting_at_steps(250)
    assert isinstance(angle, float) and isinstance(area, float)
    assert (angle, area) == (pytest.approx(float(la.angle_at_steps_deg(250))),
                             pytest.approx(float(la.area_at_steps_mm2(250))))
    assert la.angle_at_area_deg(area) == pytest.approx(angle, rel=1e-9)


def test_an_opening_is_the_area_as_a_fraction_of_a_max(la):
    assert la.opening_at_area(la.valve_area_max_mm2) == 1.0
    assert la.area_at_opening_mm2(0.25) == pytest.approx(0.25 * la.valve_area_max_mm2, rel=1e-15)
    openings = np.array([1e-4, 0.3, 1.0])
    assert la.opening_at_area(la.area_at_opening_mm2(openings)) == pytest.approx(openings, rel=1e-15)
