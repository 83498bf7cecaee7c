"""Which physics the firings support: the same fit with several model variants, side by side.

Each variant fits the same firings; the figures of merit are

* chi-squared (the sum of squared residuals, each in its measurement's standard errors: a stated
  deviation or the noise floor, :mod:`tpk_opt.calibration.noise`) and its degrees of freedom;
* AIC and BIC: the Gaussian likelihood's ``chi2 + 2k`` and ``chi2 + k ln n`` (``k`` fitted keys,
  ``n`` residuals);
* the leave-one-out prediction error: each measured firing left out in turn, the others fitted and
  the left-out firing's residuals predicted by the model at that fit; their rms. The fit without a
  firing is one Gauss-Newton step from the whole fit on the exact Jacobian (exact for a model linear
  in its keys, and the first-order jackknife otherwise); the prediction is a full simulation.

A lower AIC, BIC or leave-one-out error is the better supported variant; a difference of 2 in AIC
or BIC is the usual threshold of a meaningful one.
"""
import math
from dataclasses import dataclass

import numpy as np

from tpk_opt.calibration.calibrate import calibrate
from tpk_opt.calibration.noise import prepare
from tpk_opt.calibration.residuals import FitProblem
from tpk_opt.calibration.status import FITTED, FitStatus
from tpk_opt.core.errors import InputError

#: The variants by name: a change of the configuration and the keys fitted besides the user's.
VARIANTS = {
    "ideal": ({"equation_of_state": "ideal"}, ()),
    "real-air": ({"equation_of_state": "real-air"}, ()),
    "friction": ({}, ("friction_force_n",)),
    "opening-time": ({}, ("opening_time_s",)),
    "holdback": ({}, ("release_force_n",)),
}


@dataclass
class VariantFit:
    """One variant's fit and its figures of merit."""

    name: str
    keys: tuple
    chi2: float
    dof: int
    aic: float
    bic: float
    loo_rms: float | None
    status: FitStatus
    fitted: dict

    def to_dict(self):
        return dict(self.__dict__, keys=list(self.keys))


def parse_variants(text):
    """``"ideal,real-air"`` -> the variants' names; an unknown one is a one-line error."""
    names = [n.strip() for n in text.split(",") if n.strip()]
    bad = [n for n in names if n not in VARIANTS]
    if bad or not names:
        raise InputError(f"--compare {text}: unknown variant {bad[0] if bad else '(none)'!r}; known: "
                         + ", ".join(VARIANTS))
    return names


def information_criteria(chi2, n, k, weighted=True):
    """``(aic, bic)`` of a least-squares fit (see the module's docstring; ``weighted=False``: residuals
    without deviations, the variance estimated from the fit, ``n ln(chi2/n) + 2k`` and ``+ k ln n``)."""
    if weighted:
        return chi2 + 2 * k, chi2 + k * math.log(n)
    base = n * math.log(max(chi2, 1e-300) / n)
    return base + 2 * k, base + k * math.log(n)


def leave_one_out(launcher, firings, keys, bounds, fitted, held=()):
    """rms of the left-out firings' predicted residuals (None with fewer than 3 measured firings, or
    where a left-out firing's vehicle does not leave the tube at the fit without it);
    ``held``: keys at a bound of the fit, held there."""
    if len([f for f in firings if f.measured]) < 3:
        return None
    problem = FitProblem(launcher, firings, keys)
    theta = np.array([fitted[k] for k in keys])
    ev = problem.evaluate(theta)
    lo, hi = np.array([bounds[k] for k in keys], float).T
    moving = np.array([k not in held for k in keys])
    predicted = []
    for i in sorted(set(ev.owners.tolist())):
        keep = ev.owners != i
        step = np.zeros(len(keys))
        step[moving] = np.linalg.lstsq(ev.jacobian[keep][:, moving], -ev.residuals[keep], rcond=None)[0]
        without = dict(zip(keys, np.clip(theta + step, lo, hi)))
        left = FitProblem(launcher.replace(**without), [firings[i]], ()).evaluate([], jacobian=False)
        if left.violations:  # the left-out firing does not exit at the fit without it: no prediction
            return None
        predicted += list(left.residuals)
    return float(math.sqrt(np.mean(np.square(predicted))))


def compare(launcher, firings, keys, variants, bounds=None, progress=None, noise=None):
    """Fit every variant and return their :class:`VariantFit` in the order named (``noise``: the
    floors of :func:`~tpk_opt.calibration.noise.parse_noise`). A variant whose status is ``misfit``
    or ``at-bound`` is compared like one that is ``ok``: that is the comparison's answer."""
    out = []
    firings = prepare(firings, noise)[0]
    for name in variants:
        change, extra = VARIANTS[name]
        la = launcher.replace(**change) if change else launcher
        fit_keys = tuple(dict.fromkeys(tuple(keys) + extra))
        if progress:
            progress(f"calibrate --compare: {name} (fitting {', '.join(fit_keys)})")
        fit = calibrate(la, firings, fit_keys, bounds, intervals=False)
        n = len([1 for r in fit.rows for k in r if k.startswith("residual_")])
        aic, bic = information_criteria(fit.chi2, n, len(fit_keys))
        fitted = fit.status in FITTED
        try:
            loo = leave_one_out(la, firings, fit_keys, fit.bounds, fit.fitted, fit.binding) if fitted else None
        except InputError:  # the one-step fit without a firing is a launcher the model cannot simulate
            loo = None
        out.append(VariantFit(name, fit_keys, fit.chi2, fit.dof, aic, bic, loo, fit.status, fit.fitted))
    return out
