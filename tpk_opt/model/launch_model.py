"""The CasADi functions of the launch model for one geometry and state scaling, built once.

:class:`LaunchModel` turns the equations of :mod:`tpk_opt.model.dynamics` into CasADi functions
(the right-hand side, the outputs along a launch, the overload alone, the holdback's release
margin, the initial state) and the time- and state-scaled ODE the integrators take;
:func:`model_of` memoises them per geometry and scaling, :func:`launch_model` per launcher.
"""
import functools

import casadi as ca

from tpk_opt.config.environment import STANDARD_GRAVITY
from tpk_opt.gas import dilute_air, isentrope_series
from tpk_opt.model.dynamics import (
    PARAMETERS,
    STATE,
    STATES,
    acceleration,
    densities,
    energy,
    held,
    initial_state,
    mass_flow,
    motion_margin,
    pressures,
    rhs,
    series_rhs,
)

#: Scale of the time since ignition inside the integrators [s].
TIME_SCALE_S = 0.1


def state_scale(geometry, cylinder_pressure_pa, air_temperature_k, stroke_m):
    """Scales that make the states of order one inside the integrators (tuple, SI).

    The cylinder's charge mass, the chamber's share of it, the temperature, the
    stroke, 10 m/s, the charge's ``P10 V1`` [J] and :data:`TIME_SCALE_S`.
    """
    m_ref = geometry.gas.model().density(cylinder_pressure_pa, air_temperature_k) * geometry.cylinder_volume_m3
    m2_ref = m_ref * geometry.chamber_volume_m3 / geometry.cylinder_volume_m3
    return (m_ref, air_temperature_k, m2_ref, air_temperature_k, stroke_m, 10.0,
            cylinder_pressure_pa * geometry.cylinder_volume_m3, TIME_SCALE_S)


class LaunchModel:
    """CasADi functions of one geometry and state scaling, built once (use :func:`model_of`).

    With ``series`` (the design path's model of an adiabatic real-gas launcher, :func:`series_rhs`)
    the functions' ``p`` is ``[p; c]``, ``c`` the charge's isentrope series, and there is no
    :attr:`outputs` (the simulation and the gate use the exact model).
    The main valve's opening ramp is the exact ``min`` of :func:`flow_area` (the design path splits its
    RK4 steps at the ramp's corner).

    Attributes
    ----------
    geometry : Geometry
    ode : casadi.Function
        ``(s, p) -> ds/dt``.
    outputs : casadi.Function or None
        ``(s, p) -> [P1, P2, mdot, acc, n, dn/dt, d2n/dt2, E]`` (SI, n in g; :data:`OUTPUTS`).
    histories : casadi.Function or None
        ``(s, p) -> [P1, P2, mdot, acc, n, E]``: :attr:`outputs` without the overload's derivatives
        (:data:`HISTORY_OUTPUTS`), the same numbers.
    initial : casadi.Function
        ``p -> s(0)``.
    scale : tuple of float
        State scaling used inside the integrators (states of order one).
    """

    OUTPUTS = ("p1_pa", "p2_pa", "mass_flow_kg_s", "acceleration_mps2", "overload_g",
               "overload_rate_g_s", "overload_curvature_g_s2", "energy_j")
    #: The outputs a launch's histories keep (:attr:`histories`): all but the overload's derivatives.
    HISTORY_OUTPUTS = tuple(name for name in OUTPUTS if name not in ("overload_rate_g_s", "overload_curvature_g_s2"))

    def __init__(self, geometry, scale, series=False):
        self.geometry, self.scale, self.series = geometry, tuple(scale), bool(series)
        s = ca.SX.sym("s", len(STATES))
        # the parameter vector the functions take: ``p``, then (on the series) ``c``
        p_ext = ca.SX.sym("p", len(PARAMETERS) + (isentrope_series.SIZE if series else 0))
        p = p_ext[:len(PARAMETERS)]
        if series:
            f = ca.vertcat(*series_rhs(geometry, s, p, p_ext[len(PARAMETERS):]))
            acc = f[STATE.v_mps]
        else:
            f = ca.vertcat(*rhs(geometry, s, p))
            acc = acceleration(geometry, s, p)
        n = acc / STANDARD_GRAVITY
        ndot = ca.jtimes(n, s, f)
        self.ode = ca.Function("ode", [s, p_ext], [f], ["s", "p"], ["sdot"])
        self.outputs = self.histories = None
        if not series:
            nddot = ca.jtimes(ndot, s, f)
            p1, p2 = pressures(geometry, s)
            values = dict(zip(self.OUTPUTS, [p1, p2, mass_flow(geometry, s, p), acc, n, ndot, nddot,
                                             energy(geometry, s, p)]))
            self.outputs = ca.Function("outputs", [s, p], list(values.values()), ["s", "p"], list(self.OUTPUTS))
            #: ``(s, p) ->`` :data:`HISTORY_OUTPUTS`: the same numbers as :attr:`outputs` without the
            #: overload's derivatives (a third of its operations), for every sample of a launch.
            self.histories = ca.Function("histories", [s, p], [values[k] for k in self.HISTORY_OUTPUTS], ["s", "p"],
                                         list(self.HISTORY_OUTPUTS))
        #: ``(s, p) -> (n, dn/dt)`` alone: what the design path needs at its grid points (for the real
        #: gas far cheaper than :attr:`outputs`, whose second derivative it would otherwise evaluate).
        self.overload = ca.Function("overload", [s, p_ext], [n, ndot], ["s", "p"], ["overload_g", "overload_rate_g_s"])
        #: ``(s, p) -> (g, dg/dt)``: how far the vehicle on its stops is from moving, the net pressure
        #: force less the larger of the release force and the friction [N] (:func:`motion_margin`; on
        #: the chamber pressure the model's acceleration uses), and its rate along the hold [N/s]: the
        #: design path's hold lasts until the vehicle moves, so its motion starts without a corner.
        rho2 = densities(geometry, s)[1]
        p2 = dilute_air.properties(rho2, s[STATE.t2_k])[0] if series else pressures(geometry, s)[1]
        g = motion_margin(geometry, s, p, p2)
        self.margin = ca.Function("margin", [s, p_ext], [g, ca.jtimes(g, s, self.ode(s, held(p_ext)))], ["s", "p"],
                                  ["margin_n", "margin_rate_n_s"])
        p_in = ca.SX.sym("p", len(PARAMETERS))
        self.initial = ca.Function("initial", [p_in], [ca.vertcat(*initial_state(geometry, p_in))])
        self._scaled = (s, p_ext, f)

    def output_index(self, name):
        """Position of an output of :attr:`outputs` by name."""
        return self.OUTPUTS.index(name)

    def scaled_dae(self):
        """Time-scaled, state-scaled ODE ``dy/dtau = H f(S y) / S`` for integrators.

        Returns ``(y, q, rhs)`` with ``q = [p; H]``: integrating ``tau`` over
        [0, 1] advances the physical time by ``H``.
        """
        s, p, f = self._scaled
        y = ca.SX.sym("y", len(STATES))
        h = ca.SX.sym("h")
        scale = ca.DM(self.scale)
        f_y = ca.substitute(f, s, y * scale)
        return y, ca.vertcat(p, h), h * f_y / scale


@functools.lru_cache(maxsize=16)
def model_of(geometry, scale, series=False):
    """The (memoised) :class:`LaunchModel` of a geometry and state scaling (``series``: the design
    path's isentrope-series model of an adiabatic real-gas launcher, :func:`series_rhs`)."""
    return LaunchModel(geometry, scale, series)


def launch_model(launcher):
    """The :class:`LaunchModel` of a launcher, scaled by its own charge, temperature and stroke."""
    geometry = launcher.geometry
    return model_of(geometry, state_scale(geometry, launcher.cylinder_pressure_pa, launcher.air_temperature_k,
                                          launcher.stroke_m))
