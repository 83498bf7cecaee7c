"""The tolerance box: its corners and its validation."""

import pytest

from tpk_opt import ConfigError, Launcher
from tpk_opt.config.tolerances import corners


def test_corners_span_the_box(launcher):
    box = corners(launcher)
    assert len(box) == 16
    temps = sorted({c["air_temperature_k"] for c in box})
    assert temps == [launcher.air_temperature_k - 15.0, launcher.air_temperature_k + 15.0]
    assert sorted({c["cylinder_pressure_pa"] for c in box}) == [210e5, 230e5]
    assert sorted({c["vehicle_mass_kg"] for c in box}) == [19.8, 20.2]




@pytest.mark.parametrize("text, fragment", [
    ("[tolerances]\nair_temperature_k = -1\n", "tolerances.air_temperature_k = -1: must be >= 0"),
    ("[tolerances]\ndischarge_coefficient = 0.1\n", "tolerances.discharge_coefficient = 0.1: the box"),
    ("[tolerances]\nmotor_steps = 1.5\n", "tolerances.motor_steps = 1.5: must be a whole number"),
    ("[tolerances]\nmass = 1\n", "unknown key tolerances.mass"),
])
def test_bad_tolerances(tmp_path, text, fragment):
    path = tmp_path / "c.toml"
    path.write_text(text)
    with pytest.raises(ConfigError) as exc:
        Launcher.from_toml(path)
    assert fragment in str(exc.value)
