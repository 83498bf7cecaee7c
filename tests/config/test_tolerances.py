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


def test_tolerance_and_uncertainty_are_read_by_key_and_refuse_other_keys():
    """The configuration's [tolerances] and [uncertainty] sections by their keys (the TOML's names)."""
    import tomllib

    from tpk_opt import Launcher
    from tpk_opt.config.params import DATA_DIR

    la = Launcher.default()
    toml = tomllib.loads((DATA_DIR / "defaults.toml").read_text())
    for key, value in toml["tolerances"].items():
        assert la.tolerance(key) == value
    for key in ("air_temperature_k", "friction_force_n"):
        assert la.uncertainty(key) == toml.get("uncertainty", {}).get(key, 0.0)
    with pytest.raises(KeyError, match=r"'stroke_m' is no key of \[tolerances\]"):
        la.tolerance("stroke_m")
    with pytest.raises(KeyError, match=r"'motor_steps' is no key of \[uncertainty\]"):
        la.uncertainty("motor_steps")
