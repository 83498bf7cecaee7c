"""The tolerance box a fit supports (``--uncertainty-out``) is never narrower than the fit's interval."""
import pytest

from tpk_opt import InputError
from tpk_opt.calibration.calibrate import CalibrationResult
from tpk_opt.calibration.supported_box import supported_configuration


def _result(launcher, fitted, se, ci, bounds):
    """A fit's result as calibrate returns it (only what the box reads is meaningful)."""
    keys = list(fitted)
    return CalibrationResult(
        fitted=fitted, standard_errors=se, ci95=ci, ci95_method=dict.fromkeys(keys, "profile"), correlation=None,
        chi2=4.0, dof=5, rms_rel_err=0.01, max_rel_err=0.02, rows=[], status="ok", message="converged",
        iterations=4, launcher=launcher.replace(**fitted), bounds=bounds)


def _covers(la, key, interval):
    lo, hi = interval
    return la.__getattribute__(key) - la.tolerance(key) <= lo + 1e-9 and la.__getattribute__(key) + la.tolerance(
        key) >= hi - 1e-9


def test_the_box_is_the_intervals_half_width_about_the_fit(launcher):
    fit = _result(launcher, {"friction_force_n": 900.0}, {"friction_force_n": 140.0},
                  {"friction_force_n": [600.0, 1250.0]}, {"friction_force_n": [0.0, 5000.0]})
    la, notes = supported_configuration(fit)
    assert la.friction_force_n == 900.0 and la.tolerance("friction_force_n") == 350.0
    assert la.uncertainty("friction_force_n") == 140.0 and _covers(la, "friction_force_n", [600.0, 1250.0])


def test_an_interval_at_the_valid_ranges_end_centres_the_box_on_the_interval(launcher):
    # friction 100 N, interval [0, 400]: +-300 about the fit would reach -200 N, cut to +-100 N it would
    # drop 200-400 N that the firings allow; the box is the interval itself, 200 +- 200 N
    fit = _result(launcher, {"friction_force_n": 100.0}, {"friction_force_n": 90.0},
                  {"friction_force_n": [0.0, 400.0]}, {"friction_force_n": [0.0, 5000.0]})
    la, notes = supported_configuration(fit)
    assert la.friction_force_n == 200.0 and la.tolerance("friction_force_n") == 200.0
    assert _covers(la, "friction_force_n", [0.0, 400.0])
    # a normal of s.e. 90 N about 200 N reaches below 0 within 6 of them: uniform over the box instead
    assert la.uncertainty("friction_force_n") == 0.0
    text = " ".join(notes)
    assert "centred on its 95 % interval" in text and "uniform over the box" in text


def test_an_interval_that_reaches_a_search_bound_gives_no_box(launcher):
    fit = _result(launcher, {"friction_force_n": 1400.0}, {"friction_force_n": 900.0},
                  {"friction_force_n": [300.0, 5000.0]}, {"friction_force_n": [0.0, 5000.0]})
    with pytest.raises(InputError, match=r"^--uncertainty-out: friction_force_n's 95 % interval reaches the search "
                                         r"bound 5000") as exc:
        supported_configuration(fit)
    assert "--bounds friction_force_n=" in str(exc.value) and "\n" not in str(exc.value)


def test_an_area_whose_interval_the_discharge_coefficients_box_cannot_hold_gives_no_box(launcher):
    # A_max +- 6 %: mu 0.95 would need +-0.06, beyond mu = 1; cutting it would understate the area
    fit = _result(launcher, {"valve_area_max_mm2": 50.0}, {"valve_area_max_mm2": 1.5},
                  {"valve_area_max_mm2": [47.0, 53.0]}, {"valve_area_max_mm2": [16.0, 150.0]})
    with pytest.raises(InputError, match=r"^--uncertainty-out: valve_area_max_mm2's 95 % interval") as exc:
        supported_configuration(fit)
    assert "discharge_coefficient" in str(exc.value)
    # +-1 %: it fits, and mu's box holds the area's interval in quadrature with its own
    small = _result(launcher, {"valve_area_max_mm2": 50.0}, {"valve_area_max_mm2": 0.25},
                    {"valve_area_max_mm2": [49.5, 50.5]}, {"valve_area_max_mm2": [16.0, 150.0]})
    la, _ = supported_configuration(small)
    mu = launcher.discharge_coefficient
    assert la.tolerance("discharge_coefficient") == pytest.approx(
        (launcher.tolerance("discharge_coefficient") ** 2 + (mu * 0.01) ** 2) ** 0.5, rel=1e-12)
    assert la.tolerance("discharge_coefficient") >= mu * 0.01
