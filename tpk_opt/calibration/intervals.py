"""95 % confidence intervals of the fitted keys: Fisher where linear enough, else profile likelihood.

See :mod:`tpk_opt.calibration.fit_statistics` for the rule. The profile's end is found by a
bracketing secant (regula falsi, Illinois variant) on ``profile(k) - (S_min + rise)``, each
profile point a Levenberg-Marquardt fit of the other keys with ``k`` held.
"""
import math

import numpy as np

from tpk_opt.calibration.fit_statistics import LINEARITY_TOL
from tpk_opt.calibration.least_squares import _safe, levenberg_marquardt

#: Relative accuracy of a profile interval's end, as a fraction of its Fisher half-width [-].
PROFILE_TOL = 1e-3


def _misfit(problem, values):
    ev = _safe(problem, values, jacobian=False)
    return math.inf if ev is None or ev.violations else ev.cost


def fisher_intervals(values, shape, rise):
    """``[[lo, hi]]``: ``k +- sqrt(rise C_kk)`` with ``C = shape``."""
    half = np.sqrt(rise * np.diag(shape))
    return [[float(v - h), float(v + h)] for v, h in zip(values, half)]


def confidence_intervals(problem, values, bounds, shape, cost, rise):
    """``(intervals, methods)``: per key ``[lo, hi]`` and ``"fisher"`` or ``"profile"`` (per end:
    ``"profile"`` if either end needed it).

    Parameters
    ----------
    problem : FitProblem
    values : ndarray
        The fit [key units].
    bounds : list of (lo, hi)
        The search bounds: a profile end beyond them is reported at the bound.
    shape : ndarray
        ``(J^T J)^-1``, the covariance per unit residual variance.
    cost : float
        The misfit at the fit.
    rise : float
        The rise of the misfit at an interval's end (:func:`tpk_opt.calibration.assessment.interval_rule`).
    """
    fisher = fisher_intervals(values, shape, rise)
    step = math.sqrt(rise)
    intervals, methods = [], []
    for i in range(len(values)):
        c = math.sqrt(shape[i, i])
        ends, method = [], "fisher"
        for side, sign in ((0, -1.0), (1, 1.0)):
            move = sign * step * shape[:, i] / c  # k_i to its Fisher end, the others to their linearised optimum
            ends_at = np.clip(values + move, *np.array(bounds, float).T)
            seen = _misfit(problem, ends_at) - cost
            if abs(seen / rise - 1.0) <= LINEARITY_TOL:
                ends.append(fisher[i][side])
                continue
            method = "profile"
            ends.append(_profile_end(problem, values, bounds, i, sign, step * c, cost + rise, move))
        intervals.append([float(min(ends)), float(max(ends))])
        methods.append(method)
    return intervals, methods


def _profile(problem, values, bounds, i, x, warm):
    """The misfit minimised over the other keys with key ``i`` held at ``x``."""
    start = np.array(warm, float)
    start[i] = x
    start = np.clip(start, *np.array(bounds, float).T)
    if len(values) == 1:
        return _misfit(problem, start), start
    try:
        sol = levenberg_marquardt(problem, start, bounds, max_iterations=30, tol=1e-9, fixed=i)
    except Exception:  # noqa: BLE001 - a held value the launch cannot take is outside the interval
        return math.inf, start
    cost = sol.evaluation.cost if not sol.evaluation.violations else math.inf
    return cost, sol.values


def _profile_end(problem, values, bounds, i, sign, half_width, target, move):
    """Where the profile misfit reaches ``target`` on one side of the fit (the bound if it never does)."""
    limit = bounds[i][1] if sign > 0 else bounds[i][0]
    a, fa = values[i], -(target - _misfit(problem, values))  # the fit itself: below the target
    warm = values + move
    b = values[i] + sign * half_width
    while True:
        if (b - limit) * sign >= 0:
            b = limit
        fb, warm = _profile(problem, values, bounds, i, b, warm)
        fb -= target
        if fb >= 0 or b == limit:
            break
        a, fa, b = b, fb, values[i] + 2 * (b - values[i])
    if fb < 0:
        return float(limit)  # the misfit never rises enough inside the bounds
    side = 0
    for _ in range(60):
        if not math.isfinite(fb):  # the launch fails there: halve towards the fit
            c = 0.5 * (a + b)
        else:
            c = b - fb * (b - a) / (fb - fa)
        fc, warm = _profile(problem, values, bounds, i, c, warm)
        fc -= target
        if fc >= 0:
            b, fb = c, fc
            if side == 1:
                fa /= 2
            side = 1
        else:
            a, fa = c, fc
            if side == -1 and math.isfinite(fb):
                fb /= 2
            side = -1
        if abs(b - a) < PROFILE_TOL * half_width:
            break
    return float(0.5 * (a + b))
