"""Per-call overrides and operating points: one rule each.

An override (an SI name of the model's parameter vector) of ``optimize`` is checked by the rule of
the configuration key it stands for, as ``Launcher.replace`` checks that key (``simulate`` checks
that it is a finite number: reliability's FORM evaluates it beyond a key's range, in a normal
law's tail); a geometry value the
design path is built on is not an override of a row; an outboard pressure is at least the surface
pressure and below the charge, of any real number type (issue 45: ``optimize(la, 6.0,
friction_force_n=-5)`` was solved as ``ok``, ``optimize(la, 0.5)`` too, ``np.int64(6)`` refused).
"""
import numpy as np
import pytest

from tpk_opt import Launcher, optimize, simulate
from tpk_opt.core.errors import ConfigError, InputError


@pytest.mark.parametrize("override, key", [
    ({"friction_force_n": -5.0}, "friction_force_n"), ({"air_temperature_k": 5000.0}, "air_temperature_k"),
    ({"discharge_coefficient": 1.5}, "discharge_coefficient"), ({"vehicle_mass_kg": 0.0}, "vehicle_mass_kg"),
    ({"release_force_n": -3.0}, "release_force_n"), ({"opening_time_s": 2.0}, "opening_time_s"),
])
def test_an_override_follows_the_rule_of_its_configuration_key(override, key):
    la = Launcher.default()
    with pytest.raises(ConfigError) as rule:  # what the configuration says of the same value
        la.replace(**{key: next(iter(override.values()))})
    with pytest.raises(InputError) as exc:
        optimize(la, 6.0, **override)
    assert str(exc.value).startswith(f"{key} = ") and str(rule.value) in str(exc.value)


@pytest.mark.parametrize("value", [float("nan"), float("inf"), True, "5"])
def test_an_override_that_is_no_finite_number_is_refused_by_simulate_and_optimize(value):
    la = Launcher.default()
    for call in (lambda: simulate(la, 6.0, 20.0, friction_force_n=value),
                 lambda: optimize(la, 6.0, friction_force_n=value)):
        with pytest.raises(InputError, match=r"friction_force_n = .*: must be a finite number"):
            call()


def test_a_corner_of_the_tolerance_box_is_a_valid_override_though_a_box_about_it_is_not():
    """Friction 0 at the box's lower corner: valid alone, though 0 +- the tolerance leaves the range."""
    la = Launcher.default().replace(friction_force_n=200.0, tolerance_friction_force_n=200.0)
    assert optimize(la, 6.0, friction_force_n=0.0).status == "ok"


def test_a_geometry_value_is_not_an_override_of_a_row():
    with pytest.raises(InputError, match=r"valve_area_max_m2: not an override of a row .* launcher.replace"):
        optimize(Launcher.default(), 6.0, valve_area_max_m2=5e-5)


@pytest.mark.parametrize("pressure, fragment", [(0.5, "below the surface pressure"), (True, "must be a finite number"),
                                                ("6", "must be a finite number"), (float("inf"), "finite")])
def test_an_outboard_pressure_is_checked_the_same_way_everywhere(pressure, fragment):
    la = Launcher.default()
    for call in (lambda: simulate(la, pressure), lambda: optimize(la, pressure)):
        with pytest.raises(InputError, match=fragment):
            call()


def test_numpy_numbers_are_numbers():
    la = Launcher.default()
    assert simulate(la, np.float32(6.0), np.int64(20)).success
    assert optimize(la, np.int64(6)).status == optimize(la, 6.0).status
