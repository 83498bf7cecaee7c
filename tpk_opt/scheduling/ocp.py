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
"""
import functools

import casadi as ca
import numpy as np

from tpk_opt.core.nlp import Blocks, ipopt, ipopt_options, solve
from tpk_opt.model.dynamics import PARAMETERS, RAMP_SMOOTHING, STATES
from tpk_opt.model.schedule_model import SSTATE, scheduled_model
from tpk_opt.optimiser.discretisation import T_REF_S, hermite_midpoints, rk4_states

#: Segments of the schedule and RK4 steps per segment.
SEGMENTS, STEPS_PER_SEGMENT = 24, 4
#: The largest angle a schedule may reach, as a fraction of the closing angle (the valve stays open).
MAX_ANGLE_FRACTION = 1.0 - 1e-3
#: IPOPT on the multiple-shooting problem (continuity constraints at every node, held to 1e-10).
IPOPT_OPTIONS = ipopt_options(tol=1e-10, acceptable_tol=1e-8, max_iter=500, constr_viol_tol=1e-10)
#: Weight of the squared angle steps (as fractions of the closing angle) beside the objective.
SMOOTHING = 1e-6
N_LAUNCH = len(STATES)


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
        self.segment = seg = segment_function(launcher.geometry, launcher.valve, self.scale)
        scale = ca.DM(self.scale[:N_LAUNCH])
        tau, th = ca.MX.sym("tau"), ca.MX.sym("th", segments + 1)
        ys, e = ca.MX.sym("y", N_LAUNCH, segments), ca.MX.sym("e", 0 if self.limited else 1)
        rate = ca.MX.sym("rate")
        angles = th * self.closing
        dt = tau * T_REF_S / segments
        y0 = model.initial(self.p, angles[0])[:N_LAUNCH] / scale
        starts = ca.horzcat(y0, ys[:, :-1])
        ends, n_pts, speeds = seg.map(segments)(starts, angles[:-1].T, angles[1:].T, dt,
                                                ca.repmat(ca.DM(self.p), 1, segments))
        self.n_ref = float(max_overload_g or launcher.max_overload_g)
        end = ys[:, -1] * scale
        speed_miss = end[SSTATE.v_mps] / target_speed_mps - 1.0
        step = angles[1:] - angles[:-1]
        reach = rate * dt
        g_cont = ca.vec(ends - ys)
        g_term = ca.vertcat(end[SSTATE.x_m] / stroke_m - 1.0, *([] if self.limited else [speed_miss]))
        g_rate = ca.vertcat((step - reach) / self.closing, (-step - reach) / self.closing)
        g_over = ca.vec(n_pts) / self.n_ref - (1.0 if self.limited else e)
        g_back = -ca.vec(speeds) / target_speed_mps  # the vehicle never slides back into the tube
        self.x = ca.vertcat(tau, th, ca.vec(ys), e)
        #: The launch time [T_REF_S], the angles at the nodes (fractions of the closing angle), the
        #: scaled launch states at the segments' ends, and the peak overload (a fraction of the limit)
        #: when it is the objective.
        self.variables = (Blocks().add("tau", 1, 1e-3, 100.0).add("angle", segments + 1, 0.0, MAX_ANGLE_FRACTION)
                          .add("states", ys.numel()).add("e", e.numel(), 0.0, 10.0))
        self.g = ca.vertcat(g_cont, g_term, g_rate, g_over, g_back)
        n_ineq = g_rate.numel() + g_over.numel() + g_back.numel()
        self.constraints = (Blocks().add("continuity", g_cont.numel(), 0.0, 0.0)
                            .add("terminal", g_term.numel(), 0.0, 0.0).add("inequality", n_ineq, -np.inf, 0.0))
        # a faint preference for smooth schedules (it picks one of the equally good ones)
        smooth = SMOOTHING * ca.sumsqr(th[1:] - th[:-1])
        f = (speed_miss ** 2 if self.limited else e) + smooth
        self.solver = ipopt("tpk_schedule", self.x, f, self.g, p=rate, options=IPOPT_OPTIONS)
        self._trajectory = ca.Function("trajectory", [self.x], [ca.horzcat(y0, ys) * ca.repmat(scale, 1, segments + 1),
                                                                n_pts])

    def start(self, angle_deg, tau):
        """A start from a fixed setting: the angle held, the states of that launch at the nodes."""
        th = np.full(self.segments + 1, angle_deg / self.closing)
        dt = tau * T_REF_S / self.segments
        y = np.asarray(self.model.initial(self.p, angle_deg)).ravel()[:N_LAUNCH] / np.asarray(self.scale[:N_LAUNCH])
        ys = []
        for _ in range(self.segments):
            y = np.asarray(self.segment(y, angle_deg, angle_deg, dt, self.p)[0]).ravel()
            ys.append(y)
        return np.concatenate([[tau], th, np.concatenate(ys), [] if self.limited else [1.0]])

    def solve(self, rate_deg_s, x0):
        """IPOPT from ``x0`` at a rate limit [deg/s]: ``(x, status, iterations, trajectory, overloads)``."""
        out = solve(self.solver, "the schedule problem", self.variables, self.constraints, x0, p=rate_deg_s)
        x = out.x
        states, n_pts = (np.asarray(v) for v in self._trajectory(x))
        return x, out.status, out.iterations, states, n_pts
