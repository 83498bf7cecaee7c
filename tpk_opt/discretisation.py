"""The discretisation of the design path: the time grid, classical Runge-Kutta steps, the overload
points a constraint holds under the limit.

The grid ``t_k = T (k/N)^GRID_EXPONENT`` is denser early, where the overload
peaks; the launch time ``T`` enters the graphs in units of :data:`T_REF_S`.
Used by the batch design path (:mod:`tpk_opt.shooting`) and the sizing NLP
(:mod:`tpk_opt.sizing`), which integrate the same model on the same grid.
"""
import casadi as ca
import numpy as np

N_INTERVALS = 32
GRID_EXPONENT = 1.5
#: Unit of the launch time inside the graph [s].
T_REF_S = 0.1


def time_grid(n_intervals=N_INTERVALS):
    """Grid points as fractions of the launch time, ``(k/N)^GRID_EXPONENT`` (array of N+1)."""
    return np.linspace(0.0, 1.0, n_intervals + 1) ** GRID_EXPONENT


#: Grid points of the design path as fractions of the launch time.
TAU = time_grid()


def rk4_step(ode, y, h, q):
    """One classical Runge-Kutta step of ``dy/dtau = ode(y, q)`` of size ``h``."""
    k1 = ode(y, q)
    k2 = ode(y + h / 2 * k1, q)
    k3 = ode(y + h / 2 * k2, q)
    k4 = ode(y + h * k3, q)
    return y + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)


def rk4_states(ode, y0, q, scale, grid):
    """States (unscaled) at the grid points of RK4 steps of ``dy/dtau = ode(y, q)`` from ``y0``
    (unscaled; the steps run on ``y / scale``), one column per point of ``grid``."""
    yk = y0 / scale
    nodes = [yk]
    for k in range(len(grid) - 1):
        yk = rk4_step(ode, yk, float(grid[k + 1] - grid[k]), q)
        nodes.append(yk)
    return ca.horzcat(*nodes) * ca.repmat(scale, 1, len(grid))


def overload_points(n, ndot, tau):
    """The overload a design-path constraint holds under the limit: at every grid point after the
    start and at the cubic-Hermite midpoints between them (column; ``n``, ``ndot`` rows over the
    grid :data:`TAU`, ``tau`` the launch time in :data:`T_REF_S`)."""
    times = ca.DM(TAU) * tau * T_REF_S
    return ca.vertcat(n[1:].T, hermite_midpoints(n.T, ndot.T, times))


def hermite_midpoints(n, ndot, times):
    """Cubic Hermite values of ``n`` halfway between grid points (O(h^4) exact)."""
    h = times[1:] - times[:-1]
    if isinstance(n, np.ndarray):
        with np.errstate(invalid="ignore", over="ignore"):  # rows that did not integrate stay non-finite
            return 0.5 * (n[:-1] + n[1:]) + h * (ndot[:-1] - ndot[1:]) / 8.0
    return 0.5 * (n[:-1] + n[1:]) + h * (ndot[:-1] - ndot[1:]) / 8.0
