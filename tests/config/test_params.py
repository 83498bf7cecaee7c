import dataclasses
import math

import pytest

from tpk_opt import ConfigError, Launcher


def write(tmp_path, text):
    path = tmp_path / "c.toml"
    path.write_text(text)
    return path


def test_defaults_are_the_seed(launcher):
    assert launcher.caliber_m == 0.125 and launcher.vehicle_mass_kg == 20.0
    assert launcher.cylinder_volume_m3 == 0.006 and launcher.cylinder_pressure_bar == 220.0
    assert launcher.chamber_volume_m3 == 0.0025 and launcher.discharge_coefficient == 0.95
    assert launcher.piston_area_m2 == pytest.approx(math.pi * 0.125 ** 2 / 4)
    assert launcher.cv == pytest.approx(717.5) and launcher.cp == pytest.approx(1004.5)


def test_subset_overrides(tmp_path):
    la = Launcher.from_toml(write(tmp_path, "[launcher]\nvehicle_mass_kg = 25\n[sea]\nwater_density_kg_m3 = 1000\n"))
    assert la.vehicle_mass_kg == 25.0 and la.water_density_kg_m3 == 1000.0
    assert la.caliber_m == Launcher.default().caliber_m


def test_round_trip_to_dict(launcher):
    assert Launcher.from_dict(launcher.to_dict()) == launcher


@pytest.mark.parametrize("changes", [{}, {"equation_of_state": "real-air", "stroke_m": 0.7, "microsteps": 8}])
def test_round_trip_to_toml(launcher, tmp_path, changes):
    """``to_toml`` writes every key the configuration uses; reading it back gives the same launcher
    (for real-gas air without the ideal gas's gamma and R, which such a file may not set)."""
    la = launcher.replace(**changes)
    path = tmp_path / "l.toml"
    path.write_text(la.to_toml())
    assert Launcher.from_toml(path) == la
    assert ("gamma =" in path.read_text()) == (la.equation_of_state == "ideal")


def test_frozen(launcher):
    with pytest.raises(dataclasses.FrozenInstanceError):
        launcher.caliber_m = 1.0


@pytest.mark.parametrize("text, fragment", [
    ("[launcher]\ncaliber_mm = 0.1\n", "unknown key launcher.caliber_mm (did you mean launcher.caliber_m?)"),
    ("[launchr]\ncaliber_m = 0.1\n", "unknown section [launchr] (did you mean [launcher]?)"),
    ("[launcher]\ncaliber_m = -0.1\n", "launcher.caliber_m = -0.1: must be > 0"),
    ("[launcher]\nchamber_volume_m3 = 0\n", "launcher.chamber_volume_m3 = 0"),
    ("[launcher]\nvehicle_mass_kg = nan\n", "launcher.vehicle_mass_kg = nan: must be finite"),
    ("[launcher]\nvehicle_mass_kg = \"heavy\"\n", "launcher.vehicle_mass_kg = 'heavy': must be a number, got str"),
    ("[launcher]\nvehicle_mass_kg = true\n", "must be a number, got bool"),
    ("[gas]\ngamma = 1.0\n", "gas.gamma = 1.0: must be > 1"),
    ("[launcher]\ncylinder_pressure_bar = 1.0\n",
     "launcher.cylinder_pressure_bar = 1.0: must be above sea.surface_pressure_bar"),
    ("[launcher]\ndischarge_coefficient = 1.2\n", "launcher.discharge_coefficient = 1.2: must be <= 1"),
    ("[launcher\n", "invalid TOML"),
    ("launcher = 3\n", "[launcher] must be a table"),
])
def test_bad_config_names_the_key(tmp_path, text, fragment):
    with pytest.raises(ConfigError) as exc:
        Launcher.from_toml(write(tmp_path, text))
    assert fragment in str(exc.value)
    assert "\n" not in str(exc.value)


def test_missing_file(tmp_path):
    with pytest.raises(ConfigError, match="cannot read"):
        Launcher.from_toml(tmp_path / "nope.toml")


def test_config_error_is_a_value_error():
    assert issubclass(ConfigError, ValueError)
