"""Many launches near a reference launch, each from one evaluation of the design path.

Monte Carlo and importance sampling evaluate launches that differ from a reference
launch by a few per cent in their parameters. Solving every launch time by Newton's
method (:meth:`tpk_opt.designpath.shooting.Shooter.figures`) costs two to three evaluations of
the shooting and its derivative per launch. Here the launch time ``T`` of each is
predicted to first order from the reference's exact sensitivities
(:class:`Reference`: CasADi's algorithmic differentiation of ``x(T) = L`` in the
opening and the row parameters),
``T_i = T_ref + (dT/dtheta) (theta_i - theta_ref)``, one evaluation of the shooting
over ``[0, T_i]`` gives every launch's grid, and the exit is placed beyond (or before)
the last node by the cubic Taylor expansion of the trajectory there (``x``, ``v``,
``a = n g``, ``da/dt = (dn/dt) g``, all outputs of that evaluation): with the
predicted end ``|x_N / L - 1| <=`` :data:`PREDICTION_TOL` the step is under
about ``1e-2 T`` and the expansion's error is far below the RK4 solution's own.
The peak overload is found on the grid as by :meth:`~tpk_opt.designpath.shooting.Shooter.peaks`.

A launch whose predicted end misses the stroke by more than that, whose overload
peaks at the last node (the exit), or that does not integrate or slides back, is
solved by Newton's method instead. Measured against
:meth:`~tpk_opt.designpath.shooting.Shooter.figures` on the 10 bar tolerance box (test): exit
speed within 8e-7 m/s and peak overload within 7e-7 g. That is the difference of
two RK4 grids up to 1 % apart in step; each is within 3e-5 of the adaptive
simulation.
"""
import functools
from dataclasses import dataclass

import casadi as ca
import numpy as np

from tpk_opt.config.environment import STANDARD_GRAVITY
from tpk_opt.designpath.discretisation import T_REF_S
from tpk_opt.designpath.graph import ROW, shooting_graph
from tpk_opt.model.dynamics import STATE

#: Largest relative miss ``|x_N / L - 1|`` of a predicted launch time taken without Newton's method.
PREDICTION_TOL = 1e-2
#: Newton steps on the cubic Taylor expansion that place the exit (quadratic from ``(L - x_N) / v_N``).
EXIT_TAYLOR_STEPS = 3


@functools.lru_cache(maxsize=8)
def _end_sensitivity(geometry):
    """``(w, par) -> (x(T), d x(T) / d[w; par])`` of the design path (virtual machine, built once)."""
    w, par, states = shooting_graph(geometry)[:3]
    x_end = states[STATE.x_m, -1]
    return ca.Function("tpk_end_sensitivity", [w, par], [x_end, ca.jacobian(x_end, ca.vertcat(w, par))])


@dataclass(frozen=True)
class Reference:
    """The launch the others are predicted from: its opening ``a = A / A_max``, row parameters
    (:data:`~tpk_opt.designpath.shooting.ROW` order), launch time ``tau`` [T_REF_S] and the gradient of the
    launch time in ``[a; par]`` (``None`` when the reference does not exit: then every launch is
    solved by Newton's method from ``tau``)."""

    opening: float
    par: np.ndarray
    tau: float
    gradient: np.ndarray | None

    @classmethod
    def of(cls, shooter, opening, par):
        """The reference launch at ``opening`` and the parameter column ``par`` (exact exit by Newton)."""
        par = np.asarray(par, float).ravel()
        fig = shooter.figures([float(opening)], [1.0], par[:, None])
        if not fig["exits"][0]:
            return cls(float(opening), par, 1.0, None)
        tau = float(fig["exit_time_s"][0] / T_REF_S)
        _, jac = _end_sensitivity(shooter.geometry)([opening, tau], par)
        jac = np.asarray(jac).ravel()
        # x(T(theta); theta) = L(theta): dT/dtheta = -(dx/dtheta - dL/dtheta) / (dx/dT)
        d_theta = np.delete(jac, 1)
        d_theta[1 + ROW.stroke_m] -= 1.0
        return cls(float(opening), par, tau, -d_theta / jac[1])

    def launch_times(self, openings, par):
        """Predicted launch times [T_REF_S] of the columns ``par`` at ``openings``."""
        if self.gradient is None:
            return np.full(len(openings), self.tau)
        theta = np.vstack([np.asarray(openings, float)[None, :] - self.opening, par - self.par[:, None]])
        return np.maximum(self.tau + self.gradient @ theta, 1e-3)


def _taylor_exit(states, n, ndot, stroke):
    """``(dt, v)``: the time from the last node [s] to ``x = L`` and the speed there, by the cubic
    Taylor expansion of the trajectory at that node."""
    x, v = states[STATE.x_m, -1], states[STATE.v_mps, -1]
    a, jerk = n[-1] * STANDARD_GRAVITY, ndot[-1] * STANDARD_GRAVITY
    with np.errstate(all="ignore"):
        dt = (stroke - x) / v
        for _ in range(EXIT_TAYLOR_STEPS):
            miss = x + dt * (v + dt * (a / 2 + dt * jerk / 6)) - stroke
            dt = dt - miss / (v + dt * (a + dt * jerk / 2))
    return dt, v + dt * (a + dt * jerk / 2)


def figures_near(shooter, reference, openings, par):
    """The launches' figures (as :meth:`tpk_opt.designpath.shooting.Shooter.figures`), launch times predicted
    from the :class:`Reference` and the exit placed by a Taylor step; launches the prediction does
    not serve are solved by Newton's method."""
    openings, par = np.asarray(openings, float), np.asarray(par, float)
    taus = reference.launch_times(openings, par)
    if shooter.geometry.holdback:  # a launch's Taylor exit does not cross the release: solve them all
        return shooter.figures(openings, taus, par)
    states, _, n, ndot, _ = shooter.trajectories(openings, taus, par)
    with np.errstate(invalid="ignore"):
        miss = states[STATE.x_m, -1] / par[ROW.stroke_m] - 1.0
        served = ((abs(miss) <= PREDICTION_TOL) & np.all(np.isfinite(states), axis=(0, 1))
                  & np.all(states[STATE.v_mps, 1:] >= 0.0, axis=0)
                  & (np.argmax(np.where(np.isfinite(n), n, -np.inf), axis=0) < n.shape[0] - 1))
    rows = np.nonzero(served)[0]
    t_pk, n_pk = shooter.peaks(states[:, :, rows], n[:, rows], ndot[:, rows], openings[rows], taus[rows],
                               par[:, rows])
    dt, speeds = _taylor_exit(states[:, :, rows], n[:, rows], ndot[:, rows], par[ROW.stroke_m, rows])
    parts = [(rows, shooter.report(np.ones(rows.size, bool), speeds, taus[rows] * T_REF_S + dt, n_pk, t_pk,
                                   par[:, rows]))]
    rest = np.nonzero(~served)[0]
    if rest.size:
        parts.append((rest, shooter.figures(openings[rest], taus[rest], par[:, rest])))
    out = {key: np.full(len(openings), np.nan) for key in parts[0][1]}
    out["exits"] = np.zeros(len(openings), bool)
    for where, fig in parts:
        for key, values in fig.items():
            out[key][where] = values
    return out
