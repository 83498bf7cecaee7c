"""Exact sensitivities of a launch's figures through the CasADi integrator.

The exit speed ``v_e = v(T)`` with ``x(T) = L`` and the peak overload
``n* = n(t*)`` with ``dn/dt(t*) = 0`` are differentiated by the implicit
function theorem on top of CVODES forward sensitivities ``ds(t)/dp``:

    dT/dp   = -(dx/dp)(T) / v(T),           dT/dL = 1 / v(T)
    dv_e/dp = (dv/dp)(T) + a(T) dT/dp,     dv_e/dL = a(T) / v(T)
    dn*/dp  = grad_s n . ds/dp (t*) + dn/dp   (interior peak: t* is stationary)

For a peak at the exit (``t* = T``) the term ``dn/dt(T) dT/dp`` is added.
No finite differences anywhere.
"""
import functools

import casadi as ca
import numpy as np

from tpk_opt.config.environment import PA_PER_BAR
from tpk_opt.config.params import USER_PARAMETERS, Launcher
from tpk_opt.core.errors import InputError
from tpk_opt.model.dynamics import PARAMETERS, STATE, STATES, launch_model, parameter_vector
from tpk_opt.model.simulate import LaunchResult, _integrators, simulate


@functools.lru_cache(maxsize=16)
def _flow_jacobian(launcher):
    """``(p, H) -> (s(H), ds(H)/dp)`` from the initial state, a CasADi Function."""
    model = launch_model(launcher)
    _, step = _integrators(launcher)
    p = ca.MX.sym("p", len(PARAMETERS))
    h = ca.MX.sym("h")
    scale = ca.DM(model.scale)
    y0 = model.initial(p) / scale
    s_h = step(x0=y0, p=ca.vertcat(p, h))["xf"] * scale
    return ca.Function("flow_jacobian", [p, h], [s_h, ca.jacobian(s_h, p)])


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
                         parameters=("area_mm2", "stroke_m"), result: LaunchResult | None = None, **physics):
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
                       parameters=("area_mm2", "stroke_m"), result: LaunchResult | None = None, **physics):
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
    model = launch_model(launcher)
    p = parameter_vector(launcher, pressure_bar * PA_PER_BAR, area_mm2 * 1e-6, **physics)
    flow, peak = _flow_jacobian(launcher), _peak_jacobian(launcher)

    s_t, j_t = (np.asarray(a) for a in flow(p, result.exit_time_s))
    s_t = s_t.ravel()
    f_t = np.asarray(model.ode(s_t, p)).ravel()
    v, a = s_t[STATE.v_mps], f_t[STATE.v_mps]
    dtdp = -j_t[STATE.x_m] / v
    dvdp = j_t[STATE.v_mps] + a * dtdp

    at_exit = result.peak_time_s >= result.exit_time_s * (1 - 1e-12)
    s_k, j_k = (np.asarray(x) for x in flow(p, result.peak_time_s))
    _, dn_ds, dn_dp, ndot, _, dp2_ds, dp2_dp, p2dot = (np.asarray(x) for x in peak(s_k.ravel(), p))
    ndot, p2dot = ndot.item(), p2dot.item()
    dndp = (dn_ds @ j_k + dn_dp).ravel() + (ndot * dtdp if at_exit else 0.0)
    dp2dp = ((dp2_ds @ j_k + dp2_dp).ravel() + (p2dot * dtdp if at_exit else 0.0)) / PA_PER_BAR

    out = {figure: {} for figure in FIGURES}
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
