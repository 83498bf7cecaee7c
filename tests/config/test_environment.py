import numpy as np
import pytest

from tpk_opt import depth_to_pressure_bar, pressure_to_depth_m


def test_surface_and_100_m():
    assert depth_to_pressure_bar(0.0) == pytest.approx(1.01325)
    # 1.01325 + 1025 * 9.80665 * 100 / 1e5 = 11.06507 bar
    assert depth_to_pressure_bar(100.0) == pytest.approx(11.0650663, abs=1e-6)


def test_round_trip_and_settable_sea():
    h = np.array([0.0, 10.0, 98.0])
    assert np.allclose(pressure_to_depth_m(depth_to_pressure_bar(h)), h)
    assert depth_to_pressure_bar(10.0, 1000.0, 1.0) == pytest.approx(1.0 + 1000 * 9.80665 * 10 / 1e5)
