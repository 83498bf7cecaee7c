"""The fit's statistics against independent references: scipy's t distribution, a direct profile."""
import numpy as np
import pytest

from tpk_opt.calibration.fit_statistics import regularized_beta, student_t_cdf, student_t_quantile

scipy_stats = pytest.importorskip("scipy.stats")
scipy_special = pytest.importorskip("scipy.special")


@pytest.mark.parametrize("dof", [1, 2, 3, 5, 8, 14, 18, 30, 100, 1000])
def test_student_t_quantile_matches_scipy(dof):
    for q in (0.5, 0.9, 0.975, 0.995, 0.025):
        assert student_t_quantile(q, dof) == pytest.approx(scipy_stats.t.ppf(q, dof), abs=1e-9)
    for t in (-3.0, -0.5, 0.0, 1.0, 2.2, 6.0):
        assert student_t_cdf(t, dof) == pytest.approx(scipy_stats.t.cdf(t, dof), abs=1e-12)


def test_regularized_beta_matches_scipy():
    for a, b, x in [(0.5, 0.5, 0.3), (9.0, 0.5, 0.9), (2.5, 7.0, 0.05), (50.0, 0.5, 0.99), (1.0, 1.0, 0.4)]:
        assert regularized_beta(a, b, x) == pytest.approx(scipy_special.betainc(a, b, x), rel=1e-12)


def test_a_profile_end_is_where_the_profile_misfit_has_risen_by_t2_s2(launcher, table1_fit):
    # Table 1's stroke has a profile interval: at its profile end(s) the misfit, refitted over A_max with the
    # stroke held, is S_min + t^2 s^2 (checked by an independent refit, not the interval's own search)
    from tpk_opt.calibration.calibrate import table1_firings
    from tpk_opt.calibration.least_squares import levenberg_marquardt
    from tpk_opt.calibration.residuals import FitProblem

    fit = table1_fit
    assert fit.ci95_method["stroke_m"] == "profile"
    t = student_t_quantile(0.975, fit.dof)
    target = fit.chi2 * (1 + t * t / fit.dof)
    problem = FitProblem(launcher, table1_firings(), ("valve_area_max_mm2", "stroke_m"))
    bounds = [tuple(fit.bounds[k]) for k in problem.keys]
    fisher = [fit.stroke_m + sign * t * fit.standard_errors["stroke_m"] for sign in (-1, 1)]
    profile_ends = [end for end, f in zip(fit.ci95["stroke_m"], fisher) if abs(end - f) > 1e-9]
    assert profile_ends  # at least one end moved off the Fisher interval
    for end in profile_ends:
        held = levenberg_marquardt(problem, np.array([fit.fitted["valve_area_max_mm2"], end]), bounds,
                                   tol=1e-10, fixed=1)
        assert held.evaluation.cost == pytest.approx(target, rel=2e-3)
