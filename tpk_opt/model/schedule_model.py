"""The launch model with a moving valve: the ball angle is a state, its rate an input.

The launch model of :mod:`tpk_opt.model.dynamics` with one more state, the ball's
rotation from fully open ``theta`` [deg], and its rate ``dtheta/dt`` [deg/s] as
an input; the valve's flow area is the configured characteristic at
``theta`` (:mod:`tpk_opt.config.valve`), so the ``area_m2`` entry of the parameter
vector is not used. A schedule that holds the angle reproduces the fixed
setting exactly. Built once per geometry and valve (:func:`scheduled_model`);
used by the schedule optimiser and by its adaptive re-simulation alike. The main
valve's opening ramp limits the flow area as in the fixed-setting launch
(:func:`~tpk_opt.model.dynamics.flow_area`: the time since ignition is a state), in its
smooth form in the optimiser (``smoothing``: the ramp's corner moves with the ball, so the RK4
steps cannot be split at it as the design path's are). A holdback's hold is the same model with the
latch that never lets go (:func:`~tpk_opt.model.dynamics.held`), its end where the release margin
(:attr:`ScheduledModel.margin`) reaches 0, the motion after it the model with the latch gone
(:func:`~tpk_opt.model.dynamics.released`).
"""
import functools

import casadi as ca

from tpk_opt.config.environment import STANDARD_GRAVITY
from tpk_opt.core.backend import NamedIndex
from tpk_opt.model.dynamics import (
    PARAM,
    PARAMETERS,
    STATES,
    acceleration,
    energy,
    held,
    initial_state,
    mass_flow,
    pressures,
    release_margin,
    rhs,
)
from tpk_opt.model.launch_model import state_scale

#: States of the scheduled launch: the launch's and the ball angle [deg].
SCHEDULE_STATES = STATES + ("angle_deg",)
#: Named positions of the scheduled state (``SSTATE.angle_deg``).
SSTATE = NamedIndex(SCHEDULE_STATES)
#: Outputs of :attr:`ScheduledModel.outputs`.
OUTPUTS = ("p2_pa", "mass_flow_kg_s", "area_mm2", "overload_g", "overload_rate_g_s", "overload_curvature_g_s2",
           "energy_j")


def _with_area(p, area_m2):
    """The parameter vector with its valve area replaced."""
    return ca.vertcat(p[:PARAM.area_m2], area_m2, p[PARAM.area_m2 + 1:])


class ScheduledModel:
    """CasADi functions of the launch with a moving valve (use :func:`scheduled_model`).

    Attributes
    ----------
    ode : casadi.Function
        ``(s, p, rate) -> ds/dt`` (``s`` of :data:`SCHEDULE_STATES`, ``rate`` [deg/s]).
    overload : casadi.Function
        ``(s, p, rate) -> (n, dn/dt)`` [g, g/s].
    outputs : casadi.Function
        ``(s, p, rate) ->`` :data:`OUTPUTS` (SI, n in g, area in mm^2).
    initial : casadi.Function
        ``(p, theta0) -> s(0)``.
    margin : casadi.Function
        ``(s, p, rate) -> (g, dg/dt)``: the holdback's release margin ``(P2 - P_out) F_p - R`` [N]
        (:func:`~tpk_opt.model.dynamics.release_margin`) and its rate along the hold [N/s] (the
        latch holding, the valve moving at ``rate``).
    """

    def __init__(self, geometry, valve, smoothing=0.0):
        self.geometry, self.valve = geometry, valve
        s = ca.SX.sym("s", len(SCHEDULE_STATES))
        p = ca.SX.sym("p", len(PARAMETERS))
        rate = ca.SX.sym("rate")
        theta0 = ca.SX.sym("theta0")
        launch = s[:len(STATES)]
        area_mm2 = valve.area_mm2(s[SSTATE.angle_deg])
        p_eff = _with_area(p, area_mm2 * 1e-6)
        f = ca.vertcat(*rhs(geometry, launch, p_eff, smoothing), rate)
        n = acceleration(geometry, launch, p_eff) / STANDARD_GRAVITY
        ndot = ca.jtimes(n, s, f)
        nddot = ca.jtimes(ndot, s, f)
        self.ode = ca.Function("ode_scheduled", [s, p, rate], [f])
        self.overload = ca.Function("overload_scheduled", [s, p, rate], [n, ndot])
        self.outputs = ca.Function("outputs_scheduled", [s, p, rate],
                                   [pressures(geometry, launch)[1], mass_flow(geometry, launch, p_eff, None, smoothing),
                                    area_mm2, n, ndot, nddot, energy(geometry, launch, p_eff)])
        g = release_margin(geometry, launch, p_eff)
        f_held = ca.vertcat(*rhs(geometry, launch, held(p_eff), smoothing), rate)
        self.margin = ca.Function("margin_scheduled", [s, p, rate], [g, ca.jtimes(g, s, f_held)])
        p0 = _with_area(p, valve.area_mm2(theta0) * 1e-6)
        self.initial = ca.Function("initial_scheduled", [p, theta0],
                                   [ca.vertcat(*initial_state(geometry, p0), theta0)])

    def scale(self, cylinder_pressure_pa, air_temperature_k, stroke_m):
        """States scaled to order one: the launch's scale and the closing angle (tuple)."""
        return tuple(state_scale(self.geometry, cylinder_pressure_pa, air_temperature_k, stroke_m)) + (
            float(self.valve.closing_angle_deg),)

    def output_index(self, name):
        """Position of an output of :attr:`outputs` by name."""
        return OUTPUTS.index(name)


@functools.lru_cache(maxsize=8)
def scheduled_model(geometry, valve, smoothing=0.0):
    """The (memoised) :class:`ScheduledModel` of a geometry and a valve characteristic (``smoothing``:
    the opening ramp's, :func:`~tpk_opt.model.dynamics.flow_area`; 0 the exact one)."""
    return ScheduledModel(geometry, valve, smoothing)


def constant_acceleration_bound_g(target_speed_mps, stroke_m):
    """The overload of a vehicle accelerated evenly over the stroke to the target, ``v^2 / (2 L g)``
    [g]: no schedule can launch with a lower peak."""
    return target_speed_mps ** 2 / (2.0 * stroke_m * STANDARD_GRAVITY)


def release_overload_g(release_force_n, friction_force_n, vehicle_mass_kg):
    """The overload as a holdback lets go, ``(R - F_f) / (m g)`` [g] (0 without one, or where the
    friction holds the vehicle beyond the release): the net force at the release is ``R`` whatever
    the valve does, so no schedule launches under a limit below it."""
    return max(release_force_n - friction_force_n, 0.0) / (vehicle_mass_kg * STANDARD_GRAVITY)
