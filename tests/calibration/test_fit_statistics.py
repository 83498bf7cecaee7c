"""The fit's statistics against independent references: scipy's t distribution, a direct profile."""
import math

import numpy as np
import pytest

from tpk_opt.calibration.fit_statistics import fisher_intervals, regularized_beta, student_t_cdf, student_t_quantile

#: One worker runs the module (``--dist loadgroup``): only it imports scipy.stats.
pytestmark = pytest.mark.xdist_group("scipy-stats")


@pytest.fixture(scope="module")
def scipy_stats():
    """scipy.stats (the test extra: the tests skip without it), imported by the first test that needs it,
    not as the module is collected (about 1.5 s on every xdist worker)."""
    return pytest.importorskip("scipy.stats")


@pytest.fixture(scope="module")
def scipy_special():
    return pytest.importorskip("scipy.special")


@pytest.mark.parametrize("dof", [1, 2, 3, 5, 8, 14, 18, 30, 100, 1000])
def test_student_t_quantile_matches_scipy(scipy_stats, dof):
    for q in (0.5, 0.9, 0.975, 0.995, 0.025):
        assert student_t_quantile(q, dof) == pytest.approx(scipy_stats.t.ppf(q, dof), abs=1e-9)
    for t in (-3.0, -0.5, 0.0, 1.0, 2.2, 6.0):
        assert student_t_cdf(t, dof) == pytest.approx(scipy_stats.t.cdf(t, dof), abs=1e-12)


def test_regularized_beta_matches_scipy(scipy_special):
    for a, b, x in [(0.5, 0.5, 0.3), (9.0, 0.5, 0.9), (2.5, 7.0, 0.05), (50.0, 0.5, 0.99), (1.0, 1.0, 0.4)]:
        assert regularized_beta(a, b, x) == pytest.approx(scipy_special.betainc(a, b, x), rel=1e-12)


def test_a_stated_variance_takes_the_normal_quantile(scipy_stats):
    (lo, hi), = fisher_intervals(np.array([2.0]), np.array([[0.25]]), math.inf)[0]
    assert hi - 2.0 == pytest.approx(0.5 * scipy_stats.norm.ppf(0.975), rel=1e-12)
    assert 2.0 - lo == pytest.approx(hi - 2.0)
    assert fisher_intervals(np.array([2.0]), np.array([[0.25]]), 10)[1] == pytest.approx(scipy_stats.t.ppf(0.975, 10))


@pytest.mark.parametrize("dof", [1, 2, 3, 7, 18, 60, 400])
def test_the_chi2_tail_matches_scipy(scipy_stats, dof):
    from tpk_opt.calibration.fit_statistics import chi2_sf

    for x in (1e-6, 0.3, 1.0, 0.5 * dof, dof, 2.0 * dof, dof + 10 * math.sqrt(dof), 5000.0):
        assert chi2_sf(x, dof) == pytest.approx(scipy_stats.chi2.sf(x, dof), rel=1e-9, abs=1e-300)
    assert chi2_sf(0.0, dof) == 1.0
