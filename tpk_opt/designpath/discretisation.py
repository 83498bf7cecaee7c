"""The discretisation of the design path: the time grid, classical Runge-Kutta steps, the overload
points a constraint holds under the limit, the interval where the Hermite interpolant peaks.

The grid ``t_k = T (k/N)^GRID_EXPONENT`` is denser early, where the overload
peaks; the launch time ``T`` enters the graphs in units of :data:`T_REF_S`.
Used by the batch design path (:mod:`tpk_opt.designpath.shooting`) and the sizing NLP
(:mod:`tpk_opt.sizing.problem`), which integrate the same model on the same grid.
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


def rk4_step(ode, y, h, q, corner=None):
    """One classical Runge-Kutta step of ``dy/dtau = ode(y, q)`` of size ``h``.

    ``corner``: where the right-hand side has a corner, relative to the step's start (in the units of
    ``h``; the main valve's opening ramp): the step is two steps, to the corner and on from it, so
    that neither crosses it. A corner outside the step makes one of them of size 0 (the identity),
    the other the plain step.
    """
    if corner is not None:
        to_corner = ca.fmin(ca.fmax(corner, 0.0), h)
        return rk4_step(ode, rk4_step(ode, y, to_corner, q), h - to_corner, q)
    k1 = ode(y, q)
    k2 = ode(y + h / 2 * k1, q)
    k3 = ode(y + h / 2 * k2, q)
    k4 = ode(y + h * k3, q)
    return y + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)


def rk4_states(ode, y0, q, scale, grid, corner=None):
    """States (unscaled) at the grid points of RK4 steps of ``dy/dtau = ode(y, q)`` from ``y0``
    (unscaled; the steps run on ``y / scale``), one column per point of ``grid`` (``corner``: where
    the right-hand side has a corner, in the units of ``grid``, see :func:`rk4_step`)."""
    yk = y0 / scale
    nodes = [yk]
    for k in range(len(grid) - 1):
        at = None if corner is None else corner - float(grid[k])
        yk = rk4_step(ode, yk, float(grid[k + 1] - grid[k]), q, at)
        nodes.append(yk)
    return ca.horzcat(*nodes) * ca.repmat(scale, 1, len(grid))


def rk4_hold_states(ode, y0, hold, scale, grid, corner=None):
    """``(states, release)``: :func:`rk4_states` of a launch that starts on the holdback's latch.

    ``hold = (q_held, q_moving, margin)``: the scaled model's parameters with the latch holding
    (:func:`tpk_opt.model.dynamics.held`) and gone (:func:`~tpk_opt.model.dynamics.released`), and
    ``margin(y) -> (g, dg/dtau)``, the release margin ``(P2 - P_out) F_p - R`` [N] of a scaled state
    and its rate along the hold [N per unit of ``tau``].

    The hold is marched on ``grid`` with the latch holding until a step ends with the margin no
    longer negative; the cubic Hermite interpolant of the margin (values and rates at both ends of
    that step, :func:`hermite_root`) places the release ``tau_r`` in it, and a partial held step
    reaches the state there. The motion then runs on the same grid laid over what is left of the
    launch, ``tau_r + (1 - tau_r) grid`` (:func:`release_grid`), from the release: no RK4 stage sees
    the acceleration's jump, and a long hold leaves the motion all of the grid's steps. The states
    are the motion's at those points (the first the release). ``release = [let_go, tau_r]``: 1 where
    the latch lets go within the launch time (at once where it cannot hold the vehicle at all,
    ``tau_r = 0``), 0 where the vehicle is still held at its end (``tau_r = 1``).
    """
    q_held, q_moving, margin = hold
    yk = y0 / scale
    g0, rate0 = margin(yk)
    let_go = g0 >= 0.0
    y_r, tau_r = yk, 0.0 * yk[0]
    for k in range(len(grid) - 1):
        h = float(grid[k + 1] - grid[k])
        at = None if corner is None else corner - float(grid[k])
        trial = rk4_step(ode, yk, h, q_held, at)
        g1, rate1 = margin(trial)
        crossing = ca.logic_and(ca.logic_not(let_go), g1 >= 0.0)
        theta = hermite_root(g0, h * rate0, g1, h * rate1)
        y_r = ca.if_else(crossing, rk4_step(ode, yk, theta * h, q_held, at), ca.if_else(let_go, y_r, trial))
        tau_r = ca.if_else(crossing, float(grid[k]) + theta * h, ca.if_else(let_go, tau_r, float(grid[k + 1])))
        let_go, yk, g0, rate0 = ca.logic_or(let_go, crossing), trial, g1, rate1  # the next step starts at the trial
    span, nodes, yk = 1.0 - tau_r, [y_r], y_r
    for k in range(len(grid) - 1):
        start = tau_r + span * float(grid[k])
        at = None if corner is None else corner - start
        yk = rk4_step(ode, yk, span * float(grid[k + 1] - grid[k]), q_moving, at)
        nodes.append(yk)
    states = ca.horzcat(*nodes) * ca.repmat(scale, 1, len(grid))
    return states, ca.vertcat(ca.if_else(let_go, 1.0, 0.0), tau_r)


def release_grid(grid, tau_r):
    """The points of the motion after a holdback's release at ``tau_r`` (fractions of the launch
    time, a number or an array of rows): ``grid`` laid over ``[tau_r, 1]`` (:func:`rk4_hold_states`;
    numpy arrays give one column per row)."""
    if isinstance(tau_r, (ca.SX, ca.MX)):
        return tau_r + (1.0 - tau_r) * ca.DM(grid)
    tau_r = np.asarray(tau_r, float)
    return tau_r[None, :] + (1.0 - tau_r[None, :]) * np.asarray(grid, float)[:, None]


def hermite_root(g0, m0, g1, m1, iterations=3):
    """Where the cubic Hermite interpolant of values ``g0 < 0 <= g1`` and slopes ``m0``, ``m1`` (per
    unit of the interval) crosses 0, as a fraction of the interval in [0, 1]: from the chord's
    crossing, ``iterations`` Newton steps on the cubic (each kept in [0, 1])."""
    s = ca.fmin(ca.fmax(g0 / ca.fmin(g0 - g1, -1e-300), 0.0), 1.0)
    for _ in range(iterations):
        value, slope = hermite_cubic(s, g0, m0, g1, m1)
        s = ca.fmin(ca.fmax(s - ca.if_else(slope > 0.0, value / ca.fmax(slope, 1e-300), 0.0), 0.0), 1.0)
    return s


def hermite_cubic(s, p0, m0, p1, m1):
    """``(value, slope)`` of the cubic Hermite interpolant of values ``p0``, ``p1`` and slopes ``m0``,
    ``m1`` (per unit of the interval) at the fraction ``s`` of the interval (numbers, arrays or CasADi
    symbols; the slope per unit of the interval)."""
    h00, h10, h01, h11 = 2 * s**3 - 3 * s**2 + 1, s**3 - 2 * s**2 + s, -2 * s**3 + 3 * s**2, s**3 - s**2
    value = h00 * p0 + h10 * m0 + h01 * p1 + h11 * m1
    slope = (6 * s**2 - 6 * s) * p0 + (3 * s**2 - 4 * s + 1) * m0 + (6 * s - 6 * s**2) * p1 + (3 * s**2 - 2 * s) * m1
    return value, slope


def overload_points(n, ndot, tau, release=None):
    """The overload a design-path constraint holds under the limit: at every grid point after the
    start and at the cubic-Hermite midpoints between them (column; ``n``, ``ndot`` rows over the
    grid :data:`TAU`, ``tau`` the launch time in :data:`T_REF_S`). With a holdback's ``release`` (the
    :class:`~tpk_opt.designpath.graph.ShootingGraph`'s) the points are the motion's
    (:func:`release_grid`), the first of them, the release, included."""
    if release is None:
        return ca.vertcat(n[1:].T, hermite_midpoints(n.T, ndot.T, ca.DM(TAU) * tau * T_REF_S))
    return ca.vertcat(n.T, hermite_midpoints(n.T, ndot.T, release_grid(TAU, release[1]) * tau * T_REF_S))


def hermite_midpoints(n, ndot, times):
    """Cubic Hermite values of ``n`` halfway between grid points (O(h^4) exact)."""
    h = times[1:] - times[:-1]
    if isinstance(n, np.ndarray):
        with np.errstate(invalid="ignore", over="ignore"):  # rows that did not integrate stay non-finite
            return 0.5 * (n[:-1] + n[1:]) + h * (ndot[:-1] - ndot[1:]) / 8.0
    return 0.5 * (n[:-1] + n[1:]) + h * (ndot[:-1] - ndot[1:]) / 8.0


def peak_intervals(times, n, ndot):
    """``(i, s)`` per row (column of ``n``, ``ndot`` over the grid ``times``, one for all rows or a
    column per row): the grid interval holding
    the largest overload and the fraction ``s`` of it where the cubic Hermite interpolant peaks;
    ``s`` is NaN where the peak is at a grid point (the start, the exit while the overload still
    rises, or a row that did not integrate)."""
    cols = np.arange(n.shape[1])
    finite = np.all(np.isfinite(n), axis=0) & np.all(np.isfinite(ndot), axis=0)
    k = np.argmax(np.where(np.isfinite(n), n, -np.inf), axis=0)
    i = np.where(ndot[k, cols] < 0.0, k - 1, k)
    valid = finite & (i >= 0) & (i + 1 < n.shape[0])
    i = np.clip(i, 0, n.shape[0] - 2)
    valid &= (ndot[i, cols] > 0.0) & (ndot[i + 1, cols] < 0.0)
    times = np.broadcast_to(times[:, None] if np.ndim(times) == 1 else times, n.shape)
    h = times[i + 1, cols] - times[i, cols]
    p0, p1, m0, m1 = n[i, cols], n[i + 1, cols], ndot[i, cols] * h, ndot[i + 1, cols] * h
    # p(s) = a s^3 + b s^2 + c s + p0 on s in [0, 1]; p'(s) = 3a s^2 + 2b s + c: its first root in (0, 1)
    a, b, c = 3 * (2 * p0 + m0 - 2 * p1 + m1), 2 * (-3 * p0 - 2 * m0 + 3 * p1 - m1), m0
    with np.errstate(all="ignore"):
        disc = b * b - 4.0 * a * c
        q = -0.5 * (b + np.copysign(np.sqrt(disc), b))
        first, second, linear = q / a, np.where(q != 0.0, c / q, np.nan), np.where(b != 0.0, -c / b, np.nan)
    inside = lambda r: np.isfinite(r) & (r > 0.0) & (r < 1.0)  # noqa: E731
    quadratic = np.where(inside(first), first, np.where(inside(second), second, np.nan))
    root = np.where(a == 0.0, np.where(inside(linear), linear, np.nan), np.where(disc >= 0.0, quadratic, np.nan))
    return i, np.where(valid, np.where(np.isnan(root), 0.5, root), np.nan)


def first_crossing(times, x, v, stroke):
    """``(t_exit, t_stall)`` per row (column of ``x``, ``v`` over the grid ``times``, one column of
    times per row): the time [s] at which the cubic Hermite interpolant of ``x`` (slope ``v``) first
    reaches ``stroke`` [m], and the time of the first grid point at which the vehicle moves backwards
    before it reaches the stroke (the launch stalls short of the exit); NaN where neither happens on
    the grid, and both NaN where a row does not integrate (non-finite states) up to either event."""
    times = np.broadcast_to(np.asarray(times, float), x.shape)
    cols = np.arange(x.shape[1])
    with np.errstate(invalid="ignore"):
        reached, backwards = x >= stroke, v < 0.0
    nodes = np.arange(len(x))[:, None]
    first_reached = np.where(reached.any(axis=0), np.argmax(reached, axis=0), len(x))
    first_backwards = np.where(backwards.any(axis=0), np.argmax(backwards, axis=0), len(x))
    looked_at = nodes <= np.minimum(first_reached, first_backwards)  # the nodes up to either event
    finite = np.all(np.isfinite(x) & np.isfinite(v) | ~looked_at, axis=0)
    stalls = finite & (first_backwards < first_reached)
    crosses = finite & ~stalls & (first_reached < len(x)) & (first_reached >= 1)
    k = np.clip(first_reached, 1, len(x) - 1)
    t0, t1 = times[k - 1, cols], times[k, cols]
    h = t1 - t0
    x0, x1, m0, m1 = x[k - 1, cols], x[k, cols], v[k - 1, cols] * h, v[k, cols] * h
    with np.errstate(all="ignore"):
        s = np.clip((stroke - x0) / (x1 - x0), 0.0, 1.0)  # the chord's crossing, then Newton on the cubic
        for _ in range(3):
            value, slope = hermite_cubic(s, x0 - stroke, m0, x1 - stroke, m1)
            s = np.clip(s - np.where(slope > 0.0, value / slope, 0.0), 0.0, 1.0)
    t_stall = times[np.clip(first_backwards, 0, len(x) - 1), cols]
    return np.where(crosses, t0 + s * h, np.nan), np.where(stalls, t_stall, np.nan)
