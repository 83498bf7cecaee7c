"""Exact sensitivities of a launch's figures through the CasADi integrator.

The exit speed ``v_e = v(T)`` with ``x(T) = L`` and the peak overload
``n* = n(t*)`` with ``dn/dt(t*) = 0`` are differentiated by the implicit
function theorem on top of CVODES forward sensitivities ``ds(t)/dp``:

    dT/dp   = -(dx/dp)(T) / v(T),           dT/dL = 1 / v(T)
    dv_e/dp = (dv/dp)(T) + a(T) dT/dp,     dv_e/dL = a(T) / v(T)
    dn*/dp  = grad_s n . ds/dp (t*) + dn/dp   (interior peak: t* is stationary)

For a peak at the exit (``t* = T``) the term ``dn/dt(T) dT/dp`` is added.

A holdback's release is an event at ``t_r`` with ``g(s(t_r), p) = (P2 - P_out) F_p - R = 0``: the
hold's flow ``s_h = phi_h(p, t_r)`` (the latch never letting go) is followed by the motion's
``s(t) = phi_m(s_h, p, t - t_r)`` (the latch gone), and

    dt_r/dp = -(dg/ds . ds_h/dp + dg/dp) / (dg/ds . f_h(s_h))
    ds(t)/dp = (partial at fixed t_r) + (ds(t)/dt_r) dt_r/dp

(the state is continuous at the release; the acceleration jumps). A peak at the release (the
overload then falls) moves with it: ``dn*/dp`` gains ``dn/dt(t_r+) dt_r/dp``.
No finite differences anywhere.
"""
import functools
from collections.abc import Sequence

import casadi as ca
import numpy as np

from tpk_opt.config.environment import PA_PER_BAR
from tpk_opt.config.keys import USER_PARAMETERS
from tpk_opt.config.params import Launcher
from tpk_opt.core.errors import InputError
from tpk_opt.model.dynamics import (
    PARAM,
    PARAMETERS,
    STATE,
    STATES,
    held,
    parameter_vector,
    release_margin,
    released,
)
from tpk_opt.model.launch_model import launch_model
from tpk_opt.model.simulate import LaunchResult, _integrators, simulate


def _flow(step, y, p, t_from, t_to):
    """The scaled state at ``t_to`` [s] from ``y`` at ``t_from`` [s] (MX), the integration split at
    the opening ramp's corner ``t_open A / A_max`` where it falls between: the right-hand side is
    continuous there but its derivative in ``A`` and ``t_open`` is not, so the split keeps the
    sensitivities as exact as the states."""
    t_open = p[PARAM.opening_time_s]
    corner = ca.if_else(t_open > 0.0, t_open * ca.fmin(p[PARAM.area_m2] / p[PARAM.valve_area_max_m2], 1.0), 0.0)
    first = ca.fmin(ca.fmax(corner - t_from, 0.0), t_to - t_from)
    y = step(x0=y, p=ca.vertcat(p, first))["xf"]
    return step(x0=y, p=ca.vertcat(p, t_to - t_from - first))["xf"]


@functools.lru_cache(maxsize=16)
def _flow_jacobian(launcher):
    """``(p, H) -> (s(H), ds(H)/dp)`` from the initial state, a CasADi Function."""
    model = launch_model(launcher)
    _, step = _integrators(launcher, bounded=False)
    p = ca.MX.sym("p", len(PARAMETERS))
    h = ca.MX.sym("h")
    scale = ca.DM(model.scale)
    s_h = _flow(step, model.initial(p) / scale, p, 0.0, h) * scale
    return ca.Function("flow_jacobian", [p, h], [s_h, ca.jacobian(s_h, p)])


@functools.lru_cache(maxsize=16)
def _held_flow_jacobian(launcher):
    """``(p, t_r, H) -> (s(H), ds(H)/dp, dt_r/dp)``: the flow of a launch whose holdback lets go at
    ``t_r`` [s] (the hold, then the motion for ``H - t_r``), with the release's own sensitivity."""
    model = launch_model(launcher)
    _, step = _integrators(launcher, bounded=False)
    p, t_r, h = ca.MX.sym("p", len(PARAMETERS)), ca.MX.sym("t_r"), ca.MX.sym("h")
    scale = ca.DM(model.scale)
    y_r = _flow(step, model.initial(p) / scale, held(p), 0.0, t_r)
    s_h = _flow(step, y_r, released(p), t_r, h) * scale
    g = release_margin(model.geometry, y_r * scale, p)
    dt_dp = -ca.jacobian(g, p) / ca.jacobian(g, t_r)
    return ca.Function("held_flow_jacobian", [p, t_r, h], [s_h, ca.jacobian(s_h, p) + ca.jacobian(s_h, t_r) @ dt_dp,
                                                         dt_dp])


@functools.lru_cache(maxsize=16)
def _peak_jacobian(launcher):
    """``(s, p) -> (n, dn/ds, dn/dp, dn/dt, P2, dP2/ds, dP2/dp, dP2/dt)``: the overload and the
    chamber pressure with their gradients and rates along the launch."""
    model = launch_model(launcher)
    s = ca.SX.sym("s", len(STATES))
    p = ca.SX.sym("p", len(PARAMETERS))
    out = model.outputs(s, p)
    n, ndot = out[model.output_index("overload_g")], out[model.output_index("overload_rate_g_s")]
    p2 = out[model.output_index("p2_pa")]
    p2dot = ca.jtimes(p2, s, model.ode(s, p))
    return ca.Function("peak_jacobian", [s, p], [n, ca.jacobian(n, s), ca.jacobian(n, p), ndot,
                                                 p2, ca.jacobian(p2, s), ca.jacobian(p2, p), p2dot])


#: The figures :func:`figure_derivatives` differentiates (the interface's JSON names).
FIGURES = ("exit_speed_mps", "peak_overload_g", "peak_pressure_bar", "exit_time_s")


def launch_sensitivities(launcher: Launcher, pressure_bar: float, area_mm2: float | None = None,
                         parameters: Sequence[str] = ("area_mm2", "stroke_m"), result: LaunchResult | None = None,
                         **physics: float) -> tuple[LaunchResult, dict[str, float], dict[str, float]]:
    """Derivatives of exit speed and peak overload with respect to parameters.

    Parameters
    ----------
    launcher : Launcher
    pressure_bar : float
        Outboard pressure [bar].
    area_mm2 : float, optional
        Valve area [mm^2]; default fully open.
    parameters : sequence of str
        Names from :data:`USER_PARAMETERS` (user units: bar, mm^2, kg, K, m).
    result : LaunchResult, optional
        The launch at this point if already simulated (saves one simulation).
    **physics
        Overrides of the model parameters by their SI names (:data:`tpk_opt.model.dynamics.PARAMETERS`), e.g. a
        point of the tolerance box: the derivatives are taken there (the CasADi functions are reused).

    Returns
    -------
    result : LaunchResult
    d_speed : dict
        ``name -> d(exit speed)/d(name)`` [m/s per user unit].
    d_overload : dict
        ``name -> d(peak overload)/d(name)`` [g per user unit].
    """
    result, d = figure_derivatives(launcher, pressure_bar, area_mm2, parameters, result, **physics)
    return result, d["exit_speed_mps"], d["peak_overload_g"]


def figure_derivatives(launcher: Launcher, pressure_bar: float, area_mm2: float | None = None,
                       parameters: Sequence[str] = ("area_mm2", "stroke_m"), result: LaunchResult | None = None,
                       **physics: float) -> tuple[LaunchResult, dict[str, dict[str, float]]]:
    """Derivatives of every figure of a launch (:data:`FIGURES`) with respect to parameters.

    Same arguments as :func:`launch_sensitivities`. The peak chamber pressure is the chamber
    pressure at the peak overload (where ``dn/dt = 0``; off the stops the overload is an affine
    function of the chamber pressure, so the two peaks coincide), the exit time ``T`` follows from
    ``x(T) = L``: ``dT/dp = -(dx/dp)(T) / v(T)``.

    Returns
    -------
    result : LaunchResult
    derivatives : dict
        ``figure -> {name: d(figure)/d(name)}`` for the figures of :data:`FIGURES` [figure's unit per
        user unit: m/s, g, bar, s].
    """
    unknown = [k for k in parameters if k not in USER_PARAMETERS]
    if unknown:
        raise InputError(f"parameters: unknown {unknown}; known: {', '.join(USER_PARAMETERS)}")
    if area_mm2 is None:
        area_mm2 = launcher.valve_area_max_mm2
    if result is None:
        result = simulate(launcher, pressure_bar, area_mm2, **physics)
    if not result.success:
        raise InputError(f"no sensitivities of a launch with status {result.status!r} (it does not exit)")
    t_exit = result.exit_time_s
    assert t_exit is not None  # a launch that exits has its exit time
    if result.stalls:
        raise InputError(f"no sensitivities of a launch that stalls and is driven out again ({result.stalls} "
                         "stall(s) at this setting: its figures jump where a stall begins or ends)")
    model = launch_model(launcher)
    p = parameter_vector(launcher, pressure_bar * PA_PER_BAR, area_mm2 * 1e-6, **physics)
    peak, t_r = _peak_jacobian(launcher), result.release_time_s
    if t_r is None:
        def flow(t):
            s_t, j_t = _flow_jacobian(launcher)(p, t)
            return np.asarray(s_t), np.asarray(j_t), 0.0
        p_motion = p
    else:  # the holdback's release: an event whose time moves with the parameters
        def flow(t):
            return tuple(np.asarray(x) for x in _held_flow_jacobian(launcher)(p, t_r, t))
        p_motion = released(p)

    s_t, j_t, dtr_dp = flow(t_exit)
    s_t = s_t.ravel()
    f_t = np.asarray(model.ode(s_t, p_motion)).ravel()
    v, a = s_t[STATE.v_mps], f_t[STATE.v_mps]
    dtdp = -j_t[STATE.x_m] / v
    dvdp = j_t[STATE.v_mps] + a * dtdp

    at_exit = result.peak_time_s >= t_exit * (1 - 1e-12)
    at_release = t_r is not None and result.peak_time_s <= t_r * (1 + 1e-12)
    moving_end = dtdp if at_exit else dtr_dp if at_release else 0.0  # a peak at an end moves with it
    s_k, j_k, _ = flow(result.peak_time_s)
    _, dn_ds, dn_dp, ndot, _, dp2_ds, dp2_dp, p2dot = (np.asarray(x) for x in peak(s_k.ravel(), p_motion))
    ndot, p2dot = ndot.item(), p2dot.item()
    dndp = (dn_ds @ j_k + dn_dp).ravel() + ndot * moving_end
    dp2dp = ((dp2_ds @ j_k + dp2_dp).ravel() + p2dot * moving_end) / PA_PER_BAR

    out: dict[str, dict[str, float]] = {figure: {} for figure in FIGURES}
    for name in parameters:
        key, factor = USER_PARAMETERS[name]
        if key is None:  # the stroke: only the exit time moves, by 1/v per metre
            values = (a / v, ndot / v if at_exit else 0.0, p2dot / v / PA_PER_BAR if at_exit else 0.0, 1.0 / v)
        else:
            i = PARAMETERS.index(key)
            values = (dvdp[i] * factor, dndp[i] * factor, dp2dp[i] * factor, dtdp[i] * factor)
        for figure, value in zip(FIGURES, values):
            out[figure][name] = float(value)
    return result, out


#: Parameters whose sensitivities a table row / setting reports (user units).
REPORTED = ("air_temperature_k", "cylinder_pressure_bar", "vehicle_mass_kg", "discharge_coefficient", "area_mm2")


def row_sensitivities(launcher, row):
    """Exact sensitivities at a table row's setting, JSON-ready.

    ``{"exit_speed_mps": {param: d/dparam}, "peak_overload_g": {...}}`` for the
    toleranced parameters, the area [per mm^2] and the motor [per step: the
    area derivative times the area change of one step of the valve].
    """

    if row.get("exit_speed_mps") is None:
        return None
    if row.get("air_temperature_k") is not None:
        launcher = launcher.replace(air_temperature_k=row["air_temperature_k"])
    _, d_speed, d_over = launch_sensitivities(launcher, row["pressure_bar"], row["area_mm2"], REPORTED)
    s = row["motor_steps"]
    per_step = float(launcher.area_at_steps_mm2(s + 1) - launcher.area_at_steps_mm2(max(s - 1, 0)))
    per_step /= (s + 1) - max(s - 1, 0)
    d_speed["motor_steps"] = d_speed["area_mm2"] * per_step
    d_over["motor_steps"] = d_over["area_mm2"] * per_step
    return {"exit_speed_mps": d_speed, "peak_overload_g": d_over}
