"""[valve] opening_time_s and its tolerance: validation with one line naming the key, the tolerance
box it joins, and the defaults' instant opening."""
import pytest
from conftest import run_cli as run

from tpk_opt import Launcher
from tpk_opt.config.keys import USER_PARAMETERS
from tpk_opt.config.params import DATA_DIR
from tpk_opt.config.tolerances import corners, distributions
from tpk_opt.core.errors import ConfigError
from tpk_opt.model.dynamics import PARAM, parameter_vector


def test_the_defaults_open_instantly_and_say_so():
    text = (DATA_DIR / "defaults.toml").read_text()
    assert "opening_time_s = 0.0" in text and "min(A_ball, A_max * t / opening_time_s)" in text
    la = Launcher.default()
    assert la.opening_time_s == la.tolerance("opening_time_s") == la.uncertainty("opening_time_s") == 0.0
    p = parameter_vector(la.replace(opening_time_s=0.005), 5e5, 1e-5)
    assert p[PARAM.opening_time_s] == 0.005 and p[PARAM.valve_area_max_m2] == pytest.approx(46.9351e-6)
    assert USER_PARAMETERS["valve_area_max_mm2"] == ("valve_area_max_m2", 1e-6)
    assert USER_PARAMETERS["opening_time_s"] == ("opening_time_s", 1.0)


@pytest.mark.parametrize("section, value, message", [
    ("valve", -0.001, "valve.opening_time_s = -0.001: must be >= 0"),
    ("valve", 1.5, "valve.opening_time_s = 1.5: outside the plausible range [0, 1]"),
    ("valve", "nan", "valve.opening_time_s = nan: must be finite"),
    ("valve", '"fast"', "valve.opening_time_s = 'fast': must be a number"),
    ("tolerances", 0.01, "tolerances.opening_time_s = 0.01: the box -0.005 ... 0.015 leaves the valid range"),
    ("uncertainty", 0.001, "uncertainty.opening_time_s = 0.001: a normal of this standard deviation"),
])
def test_a_bad_opening_time_is_one_line_naming_the_key(capsys, tmp_path, section, value, message):
    config = tmp_path / "bad.toml"
    nominal = "" if section == "valve" else "[valve]\nopening_time_s = 0.005\n"
    config.write_text(f"{nominal}[{section}]\nopening_time_s = {value}\n")
    code, out, err = run(capsys, "simulate", "--pressure", "6", "--config", config)
    assert code == 2 and out == "" and len(err.strip().splitlines()) == 1 and message in err, err
    with pytest.raises(ConfigError):
        Launcher.from_toml(config)


def test_the_opening_time_joins_the_tolerance_box():
    la = Launcher.default()
    seed_box = corners(la)
    assert len(seed_box) == 16 and all("opening_time_s" not in c for c in seed_box)
    ramp = la.replace(opening_time_s=0.01, tolerance_opening_time_s=0.005)
    box = corners(ramp)
    assert len(box) == 32 and sorted({c["opening_time_s"] for c in box}) == pytest.approx([0.005, 0.015])
    assert distributions(ramp)["opening_time_s"] == ("uniform", 0.01, 0.005)
    assert distributions(ramp.replace(uncertainty_opening_time_s=0.001))["opening_time_s"] == ("normal", 0.01, 0.001)
    assert "opening_time_s" not in distributions(la.replace(opening_time_s=0.01))  # no tolerance: its value
    # an instant opening may sit on the box's edge (the friction's rule)
    assert corners(la.replace(opening_time_s=0.002, tolerance_opening_time_s=0.002))[0]["opening_time_s"] == 0.0
