"""The holdback's release force as a calibration key (``--fit release_force_n``) and a ``--compare``
variant (``holdback``). Its figures change with its square at 0 (the model skips the hold), so a fit
from 0 also starts inside its range, and at 0 its derivative is one-sided."""
import pytest

from tpk_opt import simulate
from tpk_opt.calibration.calibrate import calibrate
from tpk_opt.calibration.compare import VARIANTS, compare, parse_variants
from tpk_opt.calibration.firings import Firing, Measurement
from tpk_opt.calibration.least_squares import default_bounds

PRESSURES = (3.0, 6.0, 9.0)


def _firings(la, speed=1.0, overload=1.0, shots=1):
    """Speed (0.1 m/s a shot) and peak overload (1 g) of ``la`` at :data:`PRESSURES`, scaled."""
    out = []
    for i, p in enumerate(PRESSURES):
        r = simulate(la, p)
        out.append(Firing(i + 2, p, measured={
            "exit_speed_mps": Measurement(r.exit_speed_mps * speed, 0.1, shots),
            "peak_overload_g": Measurement(r.peak_overload_g * overload, 1.0, shots)}))
    return out


def test_the_release_force_is_a_key_that_may_start_at_0(launcher):
    assert launcher.release_force_n == 0.0 and default_bounds(launcher, "release_force_n") == (0.0, 20000.0)
    assert parse_variants("friction,holdback") == ["friction", "holdback"]
    assert VARIANTS["holdback"] == ({}, ("release_force_n",))


def test_firings_slower_than_without_a_holdback_hold_it_at_0(launcher):
    # speeds and overloads below the model's without a hold: the release force wants to be negative
    fit = calibrate(launcher, _firings(launcher, 0.999, 0.99), ["release_force_n"], scan=False)
    assert fit.status == "at-bound" and fit.fitted["release_force_n"] == 0.0
    assert "release_force_n held at 0, the end of its valid range" in fit.message


@pytest.mark.slow  # the hold's launches and sensitivities from two starts: about 3 s
def test_a_fit_from_0_recovers_a_release_force(launcher):
    truth = launcher.replace(release_force_n=5000.0)
    fit = calibrate(launcher, _firings(truth), ["release_force_n"], scan=False)
    assert fit.status == "ok", fit.message
    assert fit.fitted["release_force_n"] == pytest.approx(5000.0, rel=1e-6)
    lo, hi = fit.ci95["release_force_n"]
    assert lo < 5000.0 < hi and fit.derivatives == {"release_force_n": "exact"}


@pytest.mark.slow  # two variants, each a fit and a leave-one-out: about 10 s
def test_compare_prefers_the_holdback_that_made_the_data(launcher):
    # means of 20 shots: a holdback raises the overload's first peak where friction would lower it; with
    # the deviations of single shots the three firings cannot tell the two (friction's chi2 0.59)
    truth = launcher.replace(release_force_n=5000.0)
    friction, holdback = compare(launcher, _firings(truth, shots=20), ["valve_area_max_mm2"],
                                 ["friction", "holdback"])
    assert holdback.keys == ("valve_area_max_mm2", "release_force_n") and holdback.status == "ok"
    assert holdback.fitted["release_force_n"] == pytest.approx(5000.0, rel=1e-4)
    assert holdback.aic < friction.aic - 2 and holdback.chi2 < 1e-6
