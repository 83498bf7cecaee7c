"""The 95 % intervals' rule on a model linear in its keys, where its coverage is known exactly.

Residuals ``(a + b x - y) / sigma`` with normal noise: the fit's own machinery (the iteration, the
degrees of freedom, the stated deviation, Student's t where the scatter sets the variance, the
linearity check) over many campaigns; the expected coverage is an independent integral over the
chi-squared distribution of the misfit. The model's campaigns (slow, extended): test_firings_fit.py.
"""
import math

import numpy as np
import pytest

from tpk_opt.calibration.assessment import assess
from tpk_opt.calibration.least_squares import solve
from tpk_opt.calibration.residuals import Evaluation

Z95 = 1.959963984540054
T95_10DOF = 2.2281388519649385  # scipy.stats.t.ppf(0.975, 10)
TRUTH = np.array([1.0, 2.0])
X = np.linspace(0.0, 1.0, 12)
SIGMA = 0.1


class _Line:
    """A straight line through 12 points with a stated deviation of :data:`SIGMA`."""

    keys = ("a", "b")

    def __init__(self, y):
        self.y = y

    def evaluate(self, values, jacobian=True):
        a, b = (float(v) for v in values)
        r = (a + b * X - self.y) / SIGMA
        jac = np.column_stack([np.full_like(X, 1 / SIGMA), X / SIGMA]) if jacobian else None
        return Evaluation(r, jac, [], [], r * SIGMA / self.y, np.arange(len(X)), np.array(["stated"] * len(X)))


def expected_coverage(scale, dof=10, t=T95_10DOF):
    """P(|Z| <= max(z, t sqrt(X / dof)) / scale) with X ~ scale^2 chi2(dof): noise ``scale`` times the stated."""
    x = np.linspace(1e-9, 80.0, 200001)
    density = np.exp((dof / 2 - 1) * np.log(x) - x / 2 - math.lgamma(dof / 2) - dof / 2 * math.log(2))
    half = np.maximum(Z95, t * np.sqrt(x * scale ** 2 / dof)) / scale
    inside = np.array([math.erf(h / math.sqrt(2)) for h in half[::100]])
    return float(np.trapezoid(density[::100] * inside, x[::100]))


def _coverage(scale, runs):
    """The fraction of ``runs`` campaigns whose intervals of a and b hold the truth."""
    rng = np.random.default_rng(44)
    hits = np.zeros(2)
    for _ in range(runs):
        problem = _Line(TRUTH[0] + TRUTH[1] * X + rng.normal(0, scale * SIGMA, len(X)))
        sol = solve(problem, np.array([0.5, 1.0]), [(-10.0, 10.0), (-10.0, 10.0)], scan=False)
        fit = assess(problem, sol, [(-10.0, 10.0), (-10.0, 10.0)], [(-math.inf, math.inf)] * 2)
        assert fit.dof == 10 and fit.methods == ["fisher", "fisher"]
        hits += [lo <= v <= hi for (lo, hi), v in zip(fit.intervals, TRUTH)]
    return hits / runs


def test_the_intervals_cover_the_truth_as_the_rule_says():
    # noise as stated, 400 campaigns (about 1.5 s): 97.0 % expected at 10 degrees of freedom, never
    # below the stated deviation's 95 % (binomial spread 0.85 %)
    expected = expected_coverage(1.0)
    spread = math.sqrt(expected * (1 - expected) / 400)
    covered = _coverage(1.0, 400)
    assert np.all(np.abs(covered - expected) < 3.5 * spread), (covered, expected)


@pytest.mark.slow
@pytest.mark.parametrize("scale", [1.0, 2.0])
def test_the_intervals_cover_the_truth_as_the_rule_says_over_many_campaigns(scale):
    # noise as stated: 97.0 % expected; noise twice the stated: 95.0 % (Student's t on the scatter);
    # 4000 campaigns, a binomial spread of 0.27 % (0.34 %)
    expected = expected_coverage(scale)
    spread = math.sqrt(expected * (1 - expected) / 4000)
    covered = _coverage(scale, 4000)
    assert np.all(np.abs(covered - expected) < 3.5 * spread), (covered, expected)
    assert expected == pytest.approx(0.970 if scale == 1.0 else 0.950, abs=0.002)  # the rule's design figures
