"""The largest overload of an RK4 solution between its grid points.

The design path (:mod:`tpk_opt.designpath.shooting`) knows the overload and its rate at the grid
points. Its peak lies between two of them: :func:`rk4_peaks` starts where the cubic Hermite
interpolant peaks (:func:`tpk_opt.designpath.discretisation.peak_intervals`) and places it by
Newton's method on ``dn/dt = 0`` along a partial RK4 step, so the peak carries RK4's fourth-order
error and no interpolation error.
"""
import numpy as np

from tpk_opt.designpath.discretisation import T_REF_S, peak_intervals

#: Newton steps that place the peak overload between grid points (from the Hermite estimate).
PEAK_NEWTON_ITER = 3


def rk4_peaks(partial_step, tau, states, n, ndot, openings, taus, par):
    """``(t*, n*)`` arrays [s, g]: the largest overload of each row's RK4 solution itself.

    Parameters
    ----------
    partial_step : callable
        ``(y, t_start, h, w, par) -> (n, dn/dt, d2n/dt2)`` flat arrays: the overload, its rate and
        the rate's slope after a partial RK4 step of size ``h`` [fraction of the launch time] from the
        states ``y`` at ``t_start`` [s].
    tau : ndarray
        Grid points as fractions of the launch time (N+1,), or per row (N+1, R).
    states, n, ndot : ndarray
        States (6, N+1, R), overload [g] and its rate [g/s] (N+1, R) at the grid points.
    openings, taus, par : ndarray
        The rows' openings, launch times [T_REF_S] and parameters.
    """
    cols = np.arange(len(openings))
    tau = np.broadcast_to(tau[:, None] if np.ndim(tau) == 1 else tau, n.shape)
    with np.errstate(invalid="ignore"):
        n_pk = np.max(n, axis=0)
    t_pk = tau[np.argmax(n, axis=0), cols] * taus * T_REF_S
    starts, fractions = peak_intervals(tau, n, ndot)
    rows = np.nonzero(np.isfinite(fractions) & np.all(np.isfinite(states[:, starts, cols]), axis=0))[0]
    if not rows.size:
        return t_pk, n_pk
    starts, fractions = starts[rows], fractions[rows]
    widths = tau[starts + 1, rows] - tau[starts, rows]
    y, w = states[:, starts, rows], np.vstack([openings[rows], taus[rows]])
    t_start = tau[starts, rows] * taus[rows] * T_REF_S

    def step(h):
        return partial_step(y, t_start, h, w, par[:, rows])

    h = fractions * widths
    for _ in range(PEAK_NEWTON_ITER):
        _, ndot_h, slope = step(h)
        with np.errstate(divide="ignore", invalid="ignore"):
            move = np.where(slope < 0.0, ndot_h / slope, 0.0)
        h = np.clip(h - np.nan_to_num(move), 0.0, widths)
    n_h = step(h)[0]
    better = np.isfinite(n_h) & (n_h >= n_pk[rows])
    n_pk[rows[better]] = n_h[better]
    t_pk[rows[better]] = ((tau[starts, rows] + h) * taus[rows] * T_REF_S)[better]
    return t_pk, n_pk
