"""The valve-schedule optimal-control problem: direct multiple shooting on the launch model.

The ball angle is a control trajectory, piecewise linear in time on ``K``
equal segments of a free launch time ``T`` (its node values ``theta_k`` are
decisions, so the rate on a segment is ``(theta_{k+1} - theta_k) K / T``).
Each segment is ``M`` classical RK4 steps of :mod:`tpk_opt.model.schedule_model`
(the angle a state moving at the segment's rate); the launch state at every
node but the first is a decision (multiple shooting)::

    minimise    e                          (or ((v(T) - v_t)/v_t)^2 with a limit given)
                + 1e-6 sum (theta_{k+1} - theta_k)^2 / theta_closed^2     (smoothness)
    subject to  y_{k+1} = F(y_k, theta_k, theta_{k+1}, T/K)     continuity
                |theta_{k+1} - theta_k| <= R T / K               the rate limit (linear)
                x(T) = L,  v(T) = v_t                            (v(T) free with a limit)
                n <= e (or n <= the limit) at every RK4 node and Hermite midpoint
                v >= 0 at every RK4 node (the vehicle never slides back)
                0 <= theta_k <= (1 - 1e-3) theta_closed

States are scaled to order one, the angles by the closing angle, ``e`` by the
limit. Built once per launcher geometry, valve, grid and objective; solved by
IPOPT with exact derivatives.

A launcher with a holdback (``release_force_n`` ``F_R`` > 0; ``R`` above is the actuator's rate)
launches in two phases. The hold: the vehicle on its stops and the chamber filling,
:func:`hold_segments` more segments ``K_h`` of a free hold time ``t_h`` (in :data:`T_REF_S`, at
least 0), RK4 steps with the latch that never lets go (:func:`~tpk_opt.model.dynamics.held`); their end
states are decisions too, with the vehicle's travel and speed fixed at 0 (the latch holds only on
the stops: a node a round-off off them would let the held dynamics move the vehicle). The angle
runs through the hold under the same rate limit, so the schedule's nodes are ``t_h k / K_h`` and
then ``t_h + T k / K``. The release closes the hold, an equality::

    ((P2 - P_out) F_p - F_R) / F_R = 0        at the hold's end (dynamics.release_margin)

then the motion runs as above from the hold's end state with the latch gone
(:func:`~tpk_opt.model.dynamics.released`), ``T`` its own time, and the overload at the release
itself (the jump to ``(F_R - F_f) / m``) is one more constraint point. The objective gains
``1e-6 t_h`` (:data:`SMOOTHING`, ``t_h`` in :data:`T_REF_S`), a tie-break: with the vehicle at rest
and adiabatic walls the state at the release does not depend on how the valve moved before it (the
cylinder expands on its isentrope, the chamber's energy is the enthalpy it received, both functions
of the mass moved alone, and the release is at a fixed chamber pressure), so the hold's angles only
decide how long the hold lasts and how far the rate limit lets the valve be at the release. The
peak is blind to the hold's length: without the tie-break IPOPT is left a flat valley of equal
schedules (a hold of seconds with the valve nearly shut is one of them); with it, the shortest
hold among the best. The margin rises monotonically along the hold while the valve is open (the
chamber fills at a fixed volume), so the equality has one root in ``t_h`` and is differentiable:
no complementarity, and no RK4 step sees the acceleration's jump. A latch that never lets go (the
chamber and cylinder level off below ``F_R``) makes it infeasible;
:mod:`tpk_opt.scheduling.valve_schedule` finds that out before IPOPT is called.

Under a limit the objective is the squared speed miss, a few 1e-3 at most and with no gradient at
the target, while IPOPT's barrier starts at ``mu = 0.1`` over some 350 inequalities (the overload
points, the rates, the speeds). Its first iterations then follow the barrier alone, away from the
limit and from a feasible start (at 6 bar, 5 kN, 300 deg/s the unlimited optimum, 41.5 g at the
target, is left for a speed miss of 80 % within four iterations), and the central path ends in a
spurious local minimum where the valve closes mid-stroke and the vehicle nearly stalls between
RK4 nodes (17.31 m/s, 26.27 g; the re-simulated vehicle stops in the tube), whatever the start and
the limit. A limited problem therefore has a second solver whose barrier starts
at :data:`LIMITED_MU_INIT`, below the objective's own scale (at 6 bar, 5 kN, 300 deg/s every
``mu_init`` from 1e-4 to 1e-8 gives the same schedules, 18.9 m/s under 44.996 and 49.991 g, from the
fixed setting's start and from the unlimited optimum's). Neither barrier is best everywhere (the
problem has other local minima: at 10 bar, 1000 deg/s, 45 g only the default finds the target), so
:mod:`tpk_opt.scheduling.valve_schedule` solves a holdback's with both and keeps the best
re-simulated answer. Without a holdback the same stall appears (6 bar, 300 deg/s, 40 and 45 g: 17.07
m/s at 24.31 g); there the second solver is tried only where the default's answer is not ``ok``, so
every schedule the default solves is as before. Without a limit there is one solver.
"""
import functools

import casadi as ca
import numpy as np

from tpk_opt.core.nlp import Blocks, ipopt, ipopt_options, solve
from tpk_opt.designpath.discretisation import T_REF_S, hermite_midpoints, rk4_states
from tpk_opt.model.dynamics import PARAM, PARAMETERS, RAMP_SMOOTHING, STATES, held, released
from tpk_opt.model.schedule_model import SSTATE, scheduled_model

#: Segments of the schedule and RK4 steps per segment.
SEGMENTS, STEPS_PER_SEGMENT = 24, 4
#: The largest angle a schedule may reach, as a fraction of the closing angle (the valve stays open).
MAX_ANGLE_FRACTION = 1.0 - 1e-3
#: IPOPT on the multiple-shooting problem (continuity constraints at every node, held to 1e-10).
IPOPT_OPTIONS = ipopt_options(tol=1e-10, acceptable_tol=1e-8, max_iter=500, constr_viol_tol=1e-10)
#: IPOPT's first barrier parameter of the second solver of a limited problem (the
#: default 0.1 outweighs its objective, the squared speed miss: see the module's docstring).
LIMITED_MU_INIT = 1e-6
#: Weight of the squared angle steps (as fractions of the closing angle) beside the objective.
SMOOTHING = 1e-6
N_LAUNCH = len(STATES)


def hold_segments(segments):
    """Segments of a holdback's hold beside the motion's ``segments``: a third as many, at least 2
    (the hold is smooth: only the gas moves)."""
    return max(2, segments // 3)


@functools.lru_cache(maxsize=8)
def segment_function(geometry, valve, scale, steps=STEPS_PER_SEGMENT):
    """``(y, th0, th1, dt, p) -> (y_end, n at the constraint points, v at the RK4 nodes)``: one schedule
    segment of ``dt`` seconds from the scaled launch state ``y``, the angle moving linearly from ``th0``
    to ``th1`` [deg]."""
    model = scheduled_model(geometry, valve, RAMP_SMOOTHING)  # the design path's smooth opening ramp
    y, th0, th1, dt = ca.SX.sym("y", N_LAUNCH), ca.SX.sym("th0"), ca.SX.sym("th1"), ca.SX.sym("dt")
    p = ca.SX.sym("p", len(PARAMETERS))
    scale_all = ca.DM(scale)
    rate = (th1 - th0) / dt

    def ode(z, _):  # in time as a fraction of the segment
        return dt * model.ode(z * scale_all, p, rate) / scale_all

    grid = np.linspace(0.0, 1.0, steps + 1)
    states = rk4_states(ode, ca.vertcat(y * scale_all[:N_LAUNCH], th0), None, scale_all, grid)
    n, ndot = model.overload.map(steps + 1)(states, ca.repmat(p, 1, steps + 1), rate)
    points = ca.vertcat(n[1:].T, hermite_midpoints(n.T, ndot.T, ca.DM(grid) * dt))
    speeds = states[SSTATE.v_mps, 1:].T
    y_end = states[:N_LAUNCH, -1] / scale_all[:N_LAUNCH]
    return ca.Function("tpk_schedule_segment", [y, th0, th1, dt, p], [y_end, points, speeds],
                       ["y", "th0", "th1", "dt", "p"], ["y_end", "overload_g", "v_mps"])


class ScheduleProblem:
    """The schedule OCP of one launcher and operating point (parameters ``p``, the model's vector).

    Parameters
    ----------
    launcher : Launcher
    p : sequence of float
        The model parameters (:data:`tpk_opt.model.dynamics.PARAMETERS`, the area unused).
    target_speed_mps, stroke_m : float
    max_overload_g : float or None
        ``None``: minimise the peak overload with the exit speed at the target. A limit: minimise the
        miss of the target with every overload under it.
    segments : int
    """

    def __init__(self, launcher, p, target_speed_mps, stroke_m, max_overload_g=None, segments=SEGMENTS):
        self.model = model = scheduled_model(launcher.geometry, launcher.valve)
        self.scale = model.scale(launcher.cylinder_pressure_pa, launcher.air_temperature_k, stroke_m)
        self.segments, self.closing = segments, float(launcher.valve.closing_angle_deg)
        self.limited = max_overload_g is not None
        self.p = [float(v) for v in p]
        #: Segments of the holdback's hold (0: no holdback, the launch moves at once).
        self.hold = kh = hold_segments(segments) if self.p[PARAM.release_force_n] > 0.0 else 0
        self.segment = seg = segment_function(launcher.geometry, launcher.valve, self.scale)
        scale = ca.DM(self.scale[:N_LAUNCH])
        tau, th = ca.MX.sym("tau"), ca.MX.sym("th", kh + segments + 1)
        ys, e = ca.MX.sym("y", N_LAUNCH, segments), ca.MX.sym("e", 0 if self.limited else 1)
        rate = ca.MX.sym("rate")
        angles = th * self.closing
        dt = tau * T_REF_S / segments
        y0 = model.initial(self.p, angles[0])[:N_LAUNCH] / scale
        self.n_ref = float(max_overload_g or launcher.max_overload_g)
        p_motion = self.p
        if kh:  # the hold, then the motion from the release
            tau_h, ys_h = ca.MX.sym("tau_h"), ca.MX.sym("y_h", N_LAUNCH, kh)
            dt_h = tau_h * T_REF_S / kh
            ends_h = seg.map(kh)(ca.horzcat(y0, ys_h[:, :-1]), angles[:kh].T, angles[1:kh + 1].T, dt_h,
                                 ca.repmat(ca.DM(held(self.p)), 1, kh))[0]
            p_motion, y0 = released(self.p), ys_h[:, -1]
            release = ca.vertcat(y0 * scale, angles[kh])
            first_rate = (angles[kh + 1] - angles[kh]) / dt
            g_release = model.margin(release, self.p, first_rate)[0] / self.p[PARAM.release_force_n]
            n_release = model.overload(release, p_motion, first_rate)[0]
        starts = ca.horzcat(y0, ys[:, :-1])
        ends, n_pts, speeds = seg.map(segments)(starts, angles[kh:-1].T, angles[kh + 1:].T, dt,
                                                ca.repmat(ca.DM(p_motion), 1, segments))
        end = ys[:, -1] * scale
        speed_miss = end[SSTATE.v_mps] / target_speed_mps - 1.0
        step = angles[1:] - angles[:-1]
        reach = rate * dt if not kh else rate * ca.vertcat(ca.repmat(dt_h, kh, 1), ca.repmat(dt, segments, 1))
        g_cont = ca.vec(ends - ys)
        g_term = ca.vertcat(end[SSTATE.x_m] / stroke_m - 1.0, *([] if self.limited else [speed_miss]))
        g_rate = ca.vertcat((step - reach) / self.closing, (-step - reach) / self.closing)
        g_over = ca.vec(n_pts) / self.n_ref - (1.0 if self.limited else e)
        g_back = -ca.vec(speeds) / target_speed_mps  # the vehicle never slides back into the tube
        self.x = ca.vertcat(tau, th, ca.vec(ys), e)
        #: The launch time [T_REF_S], the angles at the nodes (fractions of the closing angle), the
        #: scaled launch states at the segments' ends, and the peak overload (a fraction of the limit)
        #: when it is the objective; with a holdback then the hold's time [T_REF_S] and its states at
        #: its segments' ends (the launch time the motion's, from the release).
        self.variables = (Blocks().add("tau", 1, 1e-3, 100.0).add("angle", kh + segments + 1, 0.0, MAX_ANGLE_FRACTION)
                          .add("states", ys.numel()).add("e", e.numel(), 0.0, 10.0))
        if kh:
            g_cont = ca.vertcat(ca.vec(ends_h - ys_h), g_cont)
            g_term = ca.vertcat(g_release, g_term)
            g_over = ca.vertcat(n_release / self.n_ref - (1.0 if self.limited else e), g_over)
            self.x = ca.vertcat(self.x, tau_h, ca.vec(ys_h))
            # the vehicle on its stops, exactly: the latch holds it only at x <= 0, v <= 0, and a node a
            # round-off off them would let the held dynamics move it
            at_rest = np.isin(np.arange(ys_h.numel()) % N_LAUNCH, (SSTATE.x_m, SSTATE.v_mps))
            self.variables.add("hold", 1, 0.0, 100.0).add("hold_states", ys_h.numel(), np.where(at_rest, 0.0, -np.inf),
                                                          np.where(at_rest, 0.0, np.inf))
        self.g = ca.vertcat(g_cont, g_term, g_rate, g_over, g_back)
        n_ineq = g_rate.numel() + g_over.numel() + g_back.numel()
        self.constraints = (Blocks().add("continuity", g_cont.numel(), 0.0, 0.0)
                            .add("terminal", g_term.numel(), 0.0, 0.0).add("inequality", n_ineq, -np.inf, 0.0))
        # a faint preference for smooth schedules (it picks one of the equally good ones)
        smooth = SMOOTHING * ca.sumsqr(th[1:] - th[:-1])
        f = (speed_miss ** 2 if self.limited else e) + smooth
        if kh:  # the tie-break: the shortest of the equally good holds
            f = f + SMOOTHING * tau_h
        #: IPOPT on the problem: under a limit, also with the barrier from LIMITED_MU_INIT
        self.solvers = [ipopt("tpk_schedule", self.x, f, self.g, p=rate, options=IPOPT_OPTIONS)]
        if self.limited:
            self.solvers.append(ipopt("tpk_schedule_low_barrier", self.x, f, self.g, p=rate,
                                      options={**IPOPT_OPTIONS, "ipopt.mu_init": LIMITED_MU_INIT}))
        self.solver = self.solvers[0]
        self._trajectory = ca.Function("trajectory", [self.x], [ca.horzcat(y0, ys) * ca.repmat(scale, 1, segments + 1),
                                                                ca.vertcat(n_release, ca.vec(n_pts)) if kh else n_pts])

    def schedule(self, x):
        """``(times [s], angles [deg])``: the schedule's nodes in a solution ``x`` (with a holdback,
        ignition first, the angle held until the release)."""
        times = np.linspace(0.0, x[self.variables["tau"]][0] * T_REF_S, self.segments + 1)
        angles = x[self.variables["angle"]] * self.closing
        if not self.hold:
            return times, angles
        t_h = self.release_time_s(x)
        return np.concatenate([np.linspace(0.0, t_h, self.hold + 1), t_h + times[1:]]), angles

    def release_time_s(self, x):
        """When the latch lets go in a solution ``x`` [s] (``None`` without a holdback)."""
        return float(x[self.variables["hold"]][0] * T_REF_S) if self.hold else None

    def start(self, angle_deg, tau):
        """A start from a fixed setting: the angle held, the states of that launch at the nodes (``tau``
        the motion's time; with a holdback the hold's time is where the held angle's RK4 hold lets go)."""
        th = np.full(self.hold + self.segments + 1, angle_deg / self.closing)
        dt = tau * T_REF_S / self.segments
        y = np.asarray(self.model.initial(self.p, angle_deg)).ravel()[:N_LAUNCH] / np.asarray(self.scale[:N_LAUNCH])
        hold, p = [], self.p
        if self.hold:
            tau_h, ys_h = self._held_release(angle_deg, y)
            hold, p, y = [[tau_h], np.concatenate(ys_h)], released(self.p), ys_h[-1]
        ys = []
        for _ in range(self.segments):
            y = np.asarray(self.segment(y, angle_deg, angle_deg, dt, p)[0]).ravel()
            ys.append(y)
        return np.concatenate([[tau], th, np.concatenate(ys), [] if self.limited else [1.0], *hold])

    def _held_release(self, angle_deg, y0):
        """``(tau_h, states)``: the hold time [T_REF_S] at which the hold's RK4 segments with the angle
        held end on the release (bisection on the release margin of their end; 0.1 ms first, doubled
        until it lets go, at most the bound of 100) and the scaled states at the segments' ends."""
        p_held, s_angle = held(self.p), np.asarray(self.scale)
        force = self.p[PARAM.release_force_n]

        def march(tau_h):
            y, ys = y0, []
            for _ in range(self.hold):
                y = np.asarray(self.segment(y, angle_deg, angle_deg, tau_h * T_REF_S / self.hold, p_held)[0]).ravel()
                ys.append(y)
            s = np.append(y * s_angle[:N_LAUNCH], angle_deg)
            return float(self.model.margin(s, self.p, 0.0)[0]) / force, ys

        lo, hi = 0.0, 1e-3
        while march(hi)[0] < 0.0 and hi < 100.0:
            lo, hi = hi, min(2.0 * hi, 100.0)
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if march(mid)[0] < 0.0 else (lo, mid)
            if hi - lo <= 1e-12 * hi:
                break
        return hi, march(hi)[1]

    def solve(self, rate_deg_s, x0, barrier=0):
        """IPOPT from ``x0`` at a rate limit [deg/s]: ``(x, status, iterations, trajectory, overloads)``
        (``barrier``: which of :attr:`solvers`)."""
        out = solve(self.solvers[barrier], "the schedule problem", self.variables, self.constraints, x0,
                    p=rate_deg_s)
        x = out.x
        states, n_pts = (np.asarray(v) for v in self._trajectory(x))
        return x, out.status, out.iterations, states, n_pts
