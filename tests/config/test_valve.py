import numpy as np
import pytest

from tpk_opt import ConfigError, Launcher
from tpk_opt.config.valve import GeometricValve, StepperMotor, ball_valve_area_mm2, read_characteristic_csv, valve_of


@pytest.fixture
def valve():
    return GeometricValve(46.9351, 60.0)


def test_open_and_closed_ends_exact(valve):
    assert valve.area_mm2(0.0) == 46.9351
    assert valve.area_mm2(60.0) == 0.0 and valve.area_mm2(75.0) == 0.0
    assert valve.angle_deg(46.9351) == 0.0 and valve.angle_deg(0.0) == 60.0


def test_round_trip_and_monotone(valve):
    areas = np.linspace(0.01, 46.9, 500)
    assert np.allclose(valve.area_mm2(valve.angle_deg(areas)), areas, rtol=1e-12, atol=1e-12)
    angles = np.linspace(0, 60, 2001)
    assert np.all(np.diff(valve.area_mm2(angles)) < 0)


def test_overlapping_circles_formula_at_a_known_point():
    # lambda = 1/2 (sin(theta) = sin(60 deg)/2): lens = acos(.5) - .5 sqrt(.75) = pi/3 - sqrt(3)/4
    theta = np.degrees(np.arcsin(np.sin(np.radians(60.0)) / 2))
    expected = (1 + np.cos(np.radians(theta))) * (np.pi / 3 - np.sqrt(3) / 4) * 10.0 / np.pi
    assert ball_valve_area_mm2(theta, 10.0, 60.0) == pytest.approx(expected, rel=1e-12)


def test_motor():
    m = StepperMotor(1.8, 16, 10.0)
    assert m.deg_per_step == pytest.approx(0.01125)
    assert m.angle_deg(1000) == pytest.approx(11.25) and m.steps(11.25) == pytest.approx(1000)
    assert m.max_steps(60.0) == 5334


def _csv(tmp_path, text):
    path = tmp_path / "valve.csv"
    path.write_text(text)
    return path


def test_measured_characteristic_round_trip(tmp_path):
    path = _csv(tmp_path, "angle_deg,area_mm2\n0,46.9351\n20,25\n40,8\n55,0\n")
    v = read_characteristic_csv(path, 46.9351)
    assert v.area_mm2(10.0) == pytest.approx((46.9351 + 25) / 2)
    for a in (46.9351, 30.0, 8.0, 1.0, 0.0):
        assert v.area_mm2(v.angle_deg(a)) == pytest.approx(a, abs=1e-12)
    assert v.closing_angle_deg == 55.0


def test_measured_characteristic_from_config_relative_path(tmp_path):
    _csv(tmp_path, "angle_deg,area_mm2\n0,46.9351\n20,25\n40,8\n55,0\n")
    cfg = tmp_path / "c.toml"
    cfg.write_text('[valve]\ncharacteristic = "valve.csv"\n')
    la = Launcher.from_toml(cfg)
    assert valve_of(la).area_mm2(20.0) == 25.0


@pytest.mark.parametrize("text, fragment", [
    ("angle,area\n0,46.9351\n60,0\n", "header must be angle_deg,area_mm2"),
    ("angle_deg,area_mm2\n0,46.9351\n20,abc\n60,0\n", "two numbers"),
    ("angle_deg,area_mm2\n0,46.9351\n20,30\n30,35\n60,0\n", "not monotone at data row 3"),
    ("angle_deg,area_mm2\n0,46.9351\n30,20\n20,10\n60,0\n", "angle_deg must increase strictly"),
    ("angle_deg,area_mm2\n0,40\n60,0\n", "differs from launcher.valve_area_max_mm2"),
    ("angle_deg,area_mm2\n0,46.9351\n60,1\n", "area 0 at the closing angle"),
    ("angle_deg,area_mm2\n0,46.9351\n", "at least two rows"),
])
def test_bad_measured_characteristic(tmp_path, text, fragment):
    with pytest.raises(ConfigError) as exc:
        read_characteristic_csv(_csv(tmp_path, text), 46.9351)
    assert fragment in str(exc.value) and "valve.characteristic" in str(exc.value)
