"""The design path's CasADi graphs: a row's parameters, the RK4 shooting graph and the partial step.

One graph per geometry (and grid), with the valve opening ``a = A/A_max`` and the
launch time ``T`` as inputs and the row's operating and uncertain quantities as its
parameters (:class:`RowParameters`)::

    w   = [a, T / T_REF_S]
    par = [P_out, v_target, n_max, mu, m, T0, P10, L, F_f, t_open, R]   (SI units, :data:`ROW`)

The main valve's opening ramp (``t_open`` > 0, :func:`~tpk_opt.model.dynamics.flow_area`) has a
corner where it reaches the ball valve's area, at ``t_c = t_open a`` (``a <= 1``). On a geometry
with the ramp (:attr:`~tpk_opt.config.geometry.Geometry.opening_ramp`) every RK4 step is split at
``t_c`` (:func:`~tpk_opt.designpath.discretisation.rk4_step`): the steps never cross the corner, so
the figures keep RK4's accuracy and are smooth in ``a`` and ``T`` (the NLP's derivatives exist)
without smoothing the ramp; ``docs/model.md`` gives the measured effect.

On the isentrope series (adiabatic real-gas air, :func:`tpk_opt.model.dynamics.series_rhs`)
``par`` is extended by the charge's series, which :class:`tpk_opt.designpath.shooting.Shooter`
computes once per charge. :mod:`tpk_opt.designpath.shooting` evaluates these graphs for many rows.
"""
import dataclasses
import functools
from dataclasses import dataclass
from typing import NamedTuple

import casadi as ca
import numpy as np

from tpk_opt.config.environment import PA_PER_BAR
from tpk_opt.core.backend import NamedIndex
from tpk_opt.core.errors import InputError
from tpk_opt.designpath.discretisation import N_INTERVALS, T_REF_S, rk4_hold_states, rk4_states, rk4_step, time_grid
from tpk_opt.gas import isentrope_series
from tpk_opt.model.dynamics import PARAM, PARAMETERS, PHYSICAL, STATE, held, parameter_vector, released
from tpk_opt.model.launch_model import model_of, state_scale

#: Charge [Pa], temperature [K] and stroke [m] that scale the design path's states to order one
#: (RK4 is invariant under the scaling: it moves results only at round-off).
SCALE_REFERENCE = (220e5, 293.15, 1.0)


@dataclass(frozen=True)
class RowParameters:
    """The parameters of one row of the design path (SI units), in the graph's order."""

    pressure_out_pa: float
    target_speed_mps: float
    max_overload_g: float
    discharge_coefficient: float
    vehicle_mass_kg: float
    air_temperature_k: float
    cylinder_pressure_pa: float
    stroke_m: float
    friction_force_n: float = 0.0
    opening_time_s: float = 0.0
    release_force_n: float = 0.0

    @classmethod
    def of(cls, launcher, pressure_bar, target_speed_mps=None, max_overload_g=None, stroke_m=None, **physics):
        """A launcher's row at an outboard pressure [bar].

        ``physics`` overrides the model parameters by their names in
        :data:`tpk_opt.model.dynamics.PARAMETERS` (SI), e.g. a tolerance corner.
        """
        geometric = sorted(set(physics) - set(ROW_PHYSICS) & set(PARAMETERS))
        if geometric:
            raise InputError(f"{geometric[0]}: not an override of a row (the design path's graph is built on the "
                             "launcher's geometry); change the launcher, e.g. launcher.replace(valve_area_max_mm2=...)")
        p = parameter_vector(launcher, pressure_bar * PA_PER_BAR, 0.0, **physics)
        return cls(p[PARAM.pressure_out_pa],
                   float(launcher.target_speed_mps if target_speed_mps is None else target_speed_mps),
                   float(launcher.max_overload_g if max_overload_g is None else max_overload_g),
                   p[PARAM.discharge_coefficient], p[PARAM.vehicle_mass_kg], p[PARAM.air_temperature_k],
                   p[PARAM.cylinder_pressure_pa], float(launcher.stroke_m if stroke_m is None else stroke_m),
                   p[PARAM.friction_force_n], p[PARAM.opening_time_s], p[PARAM.release_force_n])

    def vector(self):
        """The values in the graph's order (list)."""
        return [float(getattr(self, name)) for name in ROW]  # (dataclasses.astuple deep-copies: 40 us a row)


#: The model parameters a row carries and an override may set (SI names of
#: :data:`tpk_opt.model.dynamics.PARAMETERS`; the pressure and the area are a row's inputs).
ROW_PHYSICS = ("discharge_coefficient", "vehicle_mass_kg", "air_temperature_k", "cylinder_pressure_pa",
               "friction_force_n", "opening_time_s", "release_force_n")

#: Named positions of a row's parameter vector (``ROW.stroke_m``).
ROW = NamedIndex(f.name for f in dataclasses.fields(RowParameters))


def columns(rows):
    """Parameters of many rows as an array (len(ROW), R), one column per row."""
    return np.column_stack([r.vector() for r in rows])


def row_inputs(geometry, valve_area_max_m2=None, series=False, compiled=False):
    """``(w, par, p, q)``: the graph's inputs and the model parameters and ``(p, T)`` built from them
    (the valve's full-open area [m^2] the geometry's unless given, e.g. as a symbol)."""
    sym = geometry.gas.symbol_type(series, compiled)
    w = sym.sym("w", 2)
    par = sym.sym("par", len(ROW))
    area_max = geometry.valve_area_max_m2 if valve_area_max_m2 is None else valve_area_max_m2
    p = ca.vertcat(par[ROW.pressure_out_pa], w[0] * area_max, par[ROW.discharge_coefficient],
                   par[ROW.vehicle_mass_kg], par[ROW.air_temperature_k], par[ROW.cylinder_pressure_pa],
                   par[ROW.friction_force_n], area_max, par[ROW.opening_time_s], par[ROW.release_force_n])
    return w, par, p, ca.vertcat(p, w[1] * T_REF_S)


def _scaled_model(geometry, series=False):
    """``(model, ode, scale)``: the scaled model of a geometry, its right-hand side and state scale."""
    model = model_of(geometry, state_scale(geometry, *SCALE_REFERENCE), series)
    y, q, f = model.scaled_dae()
    return model, ca.Function("ode_scaled", [y, q], [f]), ca.DM(model.scale)


def _extended_inputs(geometry, series, compiled=False):
    """``(model, ode, scale, w, par, p, p_ext, q)``: :func:`row_inputs` with the parameters the
    model's functions take. On the series, ``par`` is extended by the charge's isentrope series
    ``c`` (:func:`tpk_opt.gas.isentrope_series.series`), an input the :class:`Shooter` computes once
    per charge, and ``p_ext = [p; c]``."""
    model, ode, scale = _scaled_model(geometry, series)
    w, par, p, q_val = row_inputs(geometry, series=series, compiled=compiled)
    if not series:
        return model, ode, scale, w, par, p, p, q_val
    c = geometry.gas.symbol_type(series, compiled).sym("c", isentrope_series.SIZE)
    return model, ode, scale, w, ca.vertcat(par, c), p, ca.vertcat(p, c), ca.vertcat(p, c, q_val[-1])


class ShootingGraph(NamedTuple):
    """The design path's shooting graph of one geometry and grid (:func:`shooting_graph`): its inputs
    ``w``, ``par``, the physical states at the grid points, the overload and its rate there, and, on a
    geometry with a holdback, the release ``[let_go, tau_r]`` (``None`` without a holdback): the
    points are then the motion's after the release (:func:`~tpk_opt.designpath.discretisation.rk4_hold_states`,
    :func:`~tpk_opt.designpath.discretisation.release_grid`), and the overload is 0 where the latch
    has not let go within the launch time."""

    w: ca.SX
    par: ca.SX
    states: ca.SX
    n: ca.SX
    ndot: ca.SX
    release: ca.SX | None


#: Named entries of a :class:`ShootingGraph`'s release.
RELEASE = NamedIndex(("let_go", "tau"))


@functools.lru_cache(maxsize=8)
def shooting_graph(geometry, n_intervals=N_INTERVALS, series=False, compiled=False):
    """The :class:`ShootingGraph` of the RK4 shooting (built once per geometry and grid;
    ``states``: the physical states, :data:`~tpk_opt.model.dynamics.PHYSICAL`, at the grid points;
    ``series``: on the isentrope-series model, ``par`` then extended by the series, see
    :class:`Shooter`; ``compiled``: the form the compiled cache stores, see
    :meth:`~tpk_opt.gas.thermo.GasChoice.symbol_type`)."""
    model, ode, scale, w, par, p, p_ext, q_val = _extended_inputs(geometry, series, compiled)
    hold = holdback(model.margin, scale, p_ext, q_val, q_val[-1]) if geometry.holdback else None
    states, n, ndot, release = rk4_launch(ode, model.initial(p), q_val, scale, model.overload, p_ext, n_intervals,
                                          ramp_corner(geometry, w, p), hold)
    return ShootingGraph(w, par, states[list(PHYSICAL), :], n, ndot, release)


def holdback(margin_function, scale, p_ext, q, launch_time_s):
    """``(q_held, q_moving, margin)`` of :func:`~tpk_opt.designpath.discretisation.rk4_hold_states`:
    the scaled model's parameters ``q`` (``p_ext`` first) with the latch holding and gone, and the
    margin until the vehicle moves of a scaled state (``margin_function(s, p_ext) -> (g, dg/dt)`` of
    the unscaled state, :attr:`~tpk_opt.model.launch_model.LaunchModel.margin`, ``scale`` the states')
    with its rate per unit of the grid's ``tau`` (the launch time ``launch_time_s`` [s] times its rate
    in time)."""
    def margin(y):
        g, rate = margin_function(y * scale, p_ext)
        return g, rate * launch_time_s

    return held(q), released(q), margin


def ramp_corner(geometry, w, p):
    """Where the opening ramp reaches the ball valve's area, as a fraction of the launch time
    ``t_open a / T`` (0 for an instant opening), or ``None`` on a geometry without the ramp."""
    if not geometry.opening_ramp:
        return None
    t_open = p[PARAM.opening_time_s]
    return ca.if_else(t_open > 0.0, t_open * ca.fmin(w[0], 1.0) / (w[1] * T_REF_S), 0.0)


def rk4_launch(ode, y0, q, scale, overload, p_overload, n_intervals=N_INTERVALS, corner=None, hold=None):
    """``(states, n, ndot, release)``: the design path's launch on its grid, the one RK4 integration of
    the shooting graph and the sizing scenario: RK4 steps of the scaled ``ode(y, q)`` from ``y0``
    (unscaled; the steps run on ``y / scale``; split at ``corner``, :func:`ramp_corner`) and
    ``overload(states, p_overload)`` at every point of the grid of ``n_intervals`` steps. With
    ``hold`` (:func:`holdback`) the launch starts on the holdback's latch, and the points are the
    motion's from the release (:func:`~tpk_opt.designpath.discretisation.rk4_hold_states`, whose
    ``release`` is returned; else ``None``): the overload is the motion's (the latch gone), 0 where
    the latch has not let go within the launch time."""
    grid = time_grid(n_intervals)
    nodes = len(grid)
    if hold is None:
        states = rk4_states(ode, y0, q, scale, grid, corner)
        n, ndot = overload.map(nodes)(states, ca.repmat(p_overload, 1, nodes))
        return states, n, ndot, None
    states, release = rk4_hold_states(ode, y0, hold, scale, grid, corner)
    n, ndot = overload.map(nodes)(states, ca.repmat(released(p_overload), 1, nodes))
    return states, n * release[RELEASE.let_go], ndot * release[RELEASE.let_go], release


@functools.lru_cache(maxsize=8)
def partial_step_function(geometry, series=False):
    """``(y, t, h, w, par) -> (n, dn/dt, d(dn/dt)/dh)``: the overload after one RK4 step of size ``h``
    (a fraction of the launch time) from the unscaled physical state ``y`` at the time ``t`` [s] since
    ignition: the design path's own solution between its grid points, on which the peak overload is
    found (with a holdback, the motion's: the peak lies after the release)."""
    model, ode, scale, w, par, p, p_ext, q_val = _extended_inputs(geometry, series)
    if geometry.holdback:
        p_ext, q_val = released(p_ext), released(q_val)
    y = geometry.gas.symbol_type(series).sym("y", len(PHYSICAL))
    t, h = geometry.gas.symbol_type(series).sym("t"), geometry.gas.symbol_type(series).sym("h")
    corner = ramp_corner(geometry, w, p)
    if corner is not None:  # relative to the step's start, a fraction of the launch time
        corner = corner - t / (w[1] * T_REF_S)
    n, ndot = model.overload(rk4_step(ode, ca.vertcat(y, t) / scale, h, q_val, corner) * scale, p_ext)
    return ca.Function("tpk_partial_step", [y, t, h, w, par], [n, ndot, ca.jacobian(ndot, h)])


def batch_functions(graph):
    """``[shoot, newton, exit]`` of a :class:`ShootingGraph` (``shoot``: the states, the overload, its
    rate and, with a holdback, the release)."""
    w, par, states, n, ndot, release = graph
    end = ca.vertcat(states[STATE.x_m, -1], states[STATE.v_mps, -1])
    # exit: the end alone, with dx(T)/dT: cheaper than the full Jacobian
    return [ca.Function("tpk_shoot", [w, par], [states, n, ndot] + ([] if release is None else [release])),
            ca.Function("tpk_newton", [w, par], [end, ca.jacobian(end, w)]),
            ca.Function("tpk_exit", [w, par], [end, ca.jtimes(states[STATE.x_m, -1], w, ca.DM([0.0, 1.0]))])]
