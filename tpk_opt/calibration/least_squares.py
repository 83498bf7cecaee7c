"""Bounded, globalised weighted least squares for the fit to firings.

Levenberg-Marquardt-damped Gauss-Newton on the exact Jacobian (:mod:`residuals`), in variables
scaled to order one and projected onto the bounds. A step that makes the model contradict an
outcome (a firing that stayed in the tube, or one measured that the model's vehicle does not
finish) is rejected like a step that raises the misfit. Globalisation: a coarse scan over the
bounds (a grid for up to two keys, a Latin hypercube beyond), then the iteration from the
configured values and from the best points of the scan; the lowest misfit wins. A key configured
as 0 whose figures change with its square there (the opening ramp, the holdback: the gradient gives
no pull away from 0) starts a further iteration a tenth into its range.
"""
import math
from dataclasses import dataclass

import numpy as np

from tpk_opt.config.keys import PLAUSIBLE_RANGES
from tpk_opt.core.errors import ConfigError, InputError

#: Default bounds of a key whose configured value is 0 (no factor of it can bound the search).
ZERO_START_BOUNDS = {"friction_force_n": (0.0, 5000.0), "opening_time_s": (0.0, 0.05),
                     "wall_heat_transfer_w_m2_k": (0.0, 2000.0), "release_force_n": (0.0, 20000.0)}
#: Factor of the configured value that bounds a positive key by default (``value/F ... value*F``).
BOUND_FACTOR = 3.0
#: Where in its range a key that starts at 0 without a first-order pull starts a second iteration [-].
INSIDE_FRACTION = 0.1
#: Points of the coarse scan per key (grid, up to two keys) and in all (hypercube, more keys).
SCAN_PER_KEY, SCAN_POINTS = 5, 16
#: Relative decrease of the misfit the linearised model must promise for another step [-].
PREDICTED_TOL = 1e-12
#: Largest cosine between the residual and a column of the Jacobian that counts as converged [-].
ORTHOGONALITY_TOL = 1e-4


def valid_range(key):
    """``(lo, hi)``: the values a fitted key may take (its plausible range, not below 0; a discharge
    coefficient up to 1)."""
    lo, hi = PLAUSIBLE_RANGES.get(key, (-math.inf, math.inf))
    return max(lo, 0.0), 1.0 if key == "discharge_coefficient" else hi


def default_bounds(launcher, key, valid=(0.0, math.inf)):
    """The default search range of a fitted key: a factor :data:`BOUND_FACTOR` either side of its
    configured value, inside the key's valid range ``valid``."""
    value = getattr(launcher, key)
    if value == 0.0:
        if key not in ZERO_START_BOUNDS:
            raise InputError(f"--fit {key}: configured as 0, so it needs --bounds {key}=LO:HI")
        return ZERO_START_BOUNDS[key]
    lo, hi = sorted((value / BOUND_FACTOR, value * BOUND_FACTOR))
    return max(lo, valid[0]), min(hi, valid[1])


@dataclass
class Solution:
    """Where the iteration stopped.

    Attributes
    ----------
    values : ndarray
        The fitted keys [their units].
    evaluation : Evaluation
        Residuals, Jacobian and rows there.
    iterations : int
    converged : bool
    message : str
    starts : int
        Iterations started (the configured point and the scan's best).
    binding : list of str
        Keys held at a bound that the misfit would cross.
    """

    values: np.ndarray
    evaluation: object
    iterations: int
    converged: bool
    message: str
    starts: int = 1
    binding: list | None = None


def _feasible(ev):
    return ev is not None and not ev.violations


def scan_points(bounds, rng=None):
    """The coarse scan's points in the bounds: a grid of :data:`SCAN_PER_KEY` per key for one or two
    keys, else :data:`SCAN_POINTS` of a Latin hypercube (seeded: the same every run)."""
    lo, hi = (np.array(b, float) for b in zip(*bounds))
    k = len(bounds)
    if k <= 2:
        axes = [np.linspace(a, b, SCAN_PER_KEY + 2)[1:-1] for a, b in zip(lo, hi)]
        return np.array(np.meshgrid(*axes, indexing="ij")).reshape(k, -1).T
    rng = np.random.default_rng(0) if rng is None else rng
    u = (np.array([rng.permutation(SCAN_POINTS) for _ in range(k)]).T + rng.random((SCAN_POINTS, k))) / SCAN_POINTS
    return lo + u * (hi - lo)


def solve(problem, start, bounds, max_iterations=50, tol=1e-8, progress=None, scan=True):
    """Fit ``problem``'s keys within ``bounds`` (``[(lo, hi)]`` in key order) from ``start``.

    Returns the best :class:`Solution` over the iterations started; an evaluation with violations
    is kept only if no start is free of them.
    """
    starts = [np.clip(np.asarray(start, float), *np.array(bounds, float).T)]
    base = _safe(problem, starts[0], jacobian=False)
    inside = _inside_start(problem.keys, starts[0], bounds)
    if inside is not None and _feasible(_safe(problem, inside, jacobian=False)):
        starts.append(inside)
    if scan:
        points, scored = scan_points(bounds), []
        for point in points:
            ev = _safe(problem, point, jacobian=False)
            if _feasible(ev):
                scored.append((ev.cost, tuple(point)))
        scored.sort()
        if scored and (not _feasible(base) or scored[0][0] < base.cost):
            starts.append(np.array(scored[0][1]))
    if base is None and len(starts) > 1:  # the configured values cannot be simulated: the scan's best
        starts = starts[1:]
    if scan and progress:
        progress(f"calibrate: scan of {len(points)} points, {len(starts)} start(s)")
    best = None
    for point in starts:
        sol = levenberg_marquardt(problem, point, bounds, max_iterations, tol, progress)
        better = best is None or (_feasible(sol.evaluation), -sol.evaluation.cost) > (
            _feasible(best.evaluation), -best.evaluation.cost)
        best = sol if better else best
    best.starts = len(starts)
    return best


def _inside_start(keys, start, bounds):
    """The start with every key that starts at 0 and whose figures change with its square there
    (:data:`~tpk_opt.calibration.residuals.ONE_SIDED_AT_ZERO`: no first-order pull away from 0) moved
    :data:`INSIDE_FRACTION` into its range; None if there is no such key."""
    from tpk_opt.calibration.residuals import ONE_SIDED_AT_ZERO

    moved = np.array(start, float)
    flat = [i for i, k in enumerate(keys) if k in ONE_SIDED_AT_ZERO and start[i] == 0.0]
    for i in flat:
        lo, hi = bounds[i]
        moved[i] = lo + INSIDE_FRACTION * (hi - lo)
    return moved if flat else None


def _safe(problem, values, jacobian=True):
    """An evaluation, or None where the launch cannot be simulated or the configuration refuses it."""
    try:
        return problem.evaluate(values, jacobian)
    except (InputError, ConfigError):
        return None


def levenberg_marquardt(problem, start, bounds, max_iterations=50, tol=1e-8, progress=None, fixed=None):
    """Projected Levenberg-Marquardt from ``start``; ``fixed``: index of a key held at its value (the
    profile likelihood's inner fits)."""
    lo, hi = (np.array(b, float) for b in zip(*bounds))
    scale = np.maximum(np.abs(np.asarray(start, float)), (hi - lo) / 10)
    scale = np.where(np.isfinite(scale) & (scale > 0), scale, 1.0)
    theta = np.asarray(start, float)
    try:
        ev = problem.evaluate(theta)
    except (InputError, ConfigError) as exc:
        raise InputError(f"calibration start point ({', '.join(f'{k} = {v:.6g}' for k, v in zip(problem.keys, theta))})"
                         f": {exc}") from None
    free = np.ones(len(theta), bool)
    if fixed is not None:
        free[fixed] = False
    lam, rel, it, message, blocked = 1e-3, math.inf, 0, "", []
    for it in range(1, max_iterations + 1):
        jac = ev.jacobian * scale
        # a key at a bound that the descent would push across is held for this step (active set)
        g_full = jac.T @ ev.residuals
        held = ~free | (np.isclose(theta, lo, rtol=1e-12, atol=0) & (g_full > 0)) | (
            np.isclose(theta, hi, rtol=1e-12, atol=0) & (g_full < 0))
        jac[:, held] = 0.0
        jtj, grad = jac.T @ jac, jac.T @ ev.residuals
        d = np.where(~held, np.maximum(np.diag(jtj), 1e-300), 1.0)
        step = -np.linalg.solve(jtj + lam * np.diag(d), grad) * scale
        trial = np.clip(theta + step, lo, hi)
        if np.all(trial == theta):  # the projected step is zero: every free key is held at a bound
            message, rel = "converged at the bounds", 0.0
            break
        u = (trial - theta) / scale
        predicted = -(2 * grad @ u + u @ jtj @ u)  # the linearised model's decrease of the misfit
        if predicted <= PREDICTED_TOL * ev.cost:
            message, rel = "converged (the linearised misfit cannot decrease further)", 0.0
            break
        new = _safe(problem, trial, jacobian=False)
        if new is not None and not _feasible(new) and _feasible(ev) and new.cost <= ev.cost:
            blocked = new.violations  # a better misfit, but across a firing's outcome
        better = new is not None and (_feasible(new) or not _feasible(ev)) and new.cost <= ev.cost
        full = _safe(problem, trial) if better else None  # None: its sensitivities cannot be integrated
        if full is not None:
            rel = float(np.max(np.abs(trial - theta) / scale))
            theta, ev = trial, full
            lam, blocked = max(lam / 10, 1e-9), []
            if progress:
                progress(f"calibrate: iteration {it}: " + ", ".join(
                    f"{k} = {v:.6g}" for k, v in zip(problem.keys, theta)) + f", misfit {ev.cost:.6g}")
            if rel < tol:
                message = "converged (relative step below tolerance)"
                break
        else:
            lam *= 10
            if lam > 1e8:
                message = "converged (no step lowers the misfit)"
                break
    else:
        message = f"did not converge in {max_iterations} iterations"
    jac = ev.jacobian * scale
    r = ev.residuals
    g = jac.T @ r  # the misfit's half-gradient: descent is -g
    at_lo = np.isclose(theta, lo, rtol=1e-12, atol=0)
    at_hi = np.isclose(theta, hi, rtol=1e-12, atol=0)
    binding = free & ((at_lo & (g > 0)) | (at_hi & (g < 0)))  # the descent leaves the bounds there
    moving = free & ~binding
    norms = np.linalg.norm(jac, axis=0) * max(np.linalg.norm(r), 1e-300)
    cosines = np.where(moving & (norms > 0), np.abs(g) / np.where(norms > 0, norms, 1.0), 0.0)
    cosine = float(np.max(cosines)) if len(cosines) else 0.0
    ok = rel < tol or not moving.any() or cosine < ORTHOGONALITY_TOL or float(np.linalg.norm(g[moving])) < 1e-10
    if not ok and blocked and "did not converge" not in message:
        ok, message = True, "converged at the edge of a firing's outcome (" + "; ".join(blocked) + ")"
    if not ok and "did not converge" not in message:
        message = f"stopped with residual-Jacobian cosine {cosine:.2g}"
    return Solution(theta, ev, it, bool(ok), message, binding=[problem.keys[i] for i in np.flatnonzero(binding)])
