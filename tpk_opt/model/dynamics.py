"""The zero-dimensional launch model and its CasADi functions (equations: ``docs/model.md``).

States ``s = [m1, T1, m2, T2, x, v, Q, t]`` (:data:`STATE`): gas mass [kg] and
temperature [K] in the cylinder (1) and the expansion chamber (2), travel [m]
and speed [m/s] of the vehicle, the energy the system has exchanged so far
[J] (heat from the walls minus friction work; 0 in the seed's adiabatic,
frictionless model) and the time since ignition [s] (``dt/dt = 1``: the main valve's
opening ramp, :func:`flow_area`). The operating and uncertain parameters form the vector
``p = [P_out, A, mu, m, T0, P10, F_f, A_max, t_open, R]`` (:data:`PARAM`; ``R`` the holdback's
release force, :func:`acceleration`), so one set of CasADi
functions, built once per :class:`~tpk_opt.config.params.Geometry` (and state
scaling), serves every depth, valve setting and tolerance corner. The
geometry, the gas (:mod:`tpk_opt.gas.thermo`: ideal or real-gas air) and the wall
heat transfer are constants. Every function takes the geometry (a
:class:`~tpk_opt.config.params.Launcher` serves as well).

The balances hold for any equation of state ``p(rho, T)``, ``u(rho, T)``:

* cylinder: ``m1 du1/dt = -mdot p1/rho1 + Q1`` (outflow at its own enthalpy);
* chamber: ``m2 du2/dt = mdot (h1 - u2) - p2 F_p v + Q2`` (inflow at the
  cylinder's stagnation enthalpy ``h1``);
* ``du = c_v dT + (du/drho)_T drho``, with ``drho1/dt = -mdot/V1`` and
  ``drho2/dt = (mdot - rho2 F_p v)/V2``;
* walls at the initial air temperature: ``Q_i = h_w A_i (T0 - T_i)``, the
  chamber's wall ``A2 = A20 + pi d x``;
* the main valve opens in ``t_open`` (0: instantly): the flow area is
  ``min(A, A_max t / t_open)`` (:func:`flow_area`; a smooth form with ``smoothing`` > 0 for the
  valve schedule's NLP).
"""
import math
import numbers

import casadi as ca

from tpk_opt.config.keys import USER_PARAMETERS
from tpk_opt.core import backend as bk
from tpk_opt.core.errors import ConfigError, InputError
from tpk_opt.gas import dilute_air, isentrope_series

#: Names of the state components, in order (the time since ignition last).
STATES = ("m1_kg", "t1_k", "m2_kg", "t2_k", "x_m", "v_mps", "exchanged_j", "t_s")
#: Names of the parameter vector components, in order (SI units).
PARAMETERS = ("pressure_out_pa", "area_m2", "discharge_coefficient", "vehicle_mass_kg",
              "air_temperature_k", "cylinder_pressure_pa", "friction_force_n", "valve_area_max_m2",
              "opening_time_s", "release_force_n")
#: Named positions of the state and parameter vectors (``STATE.x_m``, ``PARAM.area_m2``).
STATE, PARAM = bk.NamedIndex(STATES), bk.NamedIndex(PARAMETERS)
#: Positions of the physical states: every state but the time since ignition (the last state).
PHYSICAL = tuple(i for i in range(len(STATES)) if i != STATE.t_s)


def parameter_vector(launcher, pressure_out_pa, area_m2, /, **overrides):
    """The parameter vector ``p`` for one launch (launcher values unless overridden).

    Parameters
    ----------
    launcher : Launcher
    pressure_out_pa : float
        Outboard pressure [Pa].
    area_m2 : float
        Valve flow area [m^2].
    **overrides
        Any other entry of :data:`PARAMETERS` by name (SI units).
    """
    values = {
        "pressure_out_pa": pressure_out_pa,
        "area_m2": area_m2,
        "discharge_coefficient": launcher.discharge_coefficient,
        "vehicle_mass_kg": launcher.vehicle_mass_kg,
        "air_temperature_k": launcher.air_temperature_k,
        "cylinder_pressure_pa": launcher.cylinder_pressure_pa,
        "friction_force_n": launcher.friction_force_n,
        "valve_area_max_m2": launcher.valve_area_max_m2,
        "opening_time_s": launcher.opening_time_s,
        "release_force_n": launcher.release_force_n,
    }
    inputs = {"pressure_out_pa", "area_m2"} & set(overrides)
    if inputs:
        raise InputError(f"{', '.join(sorted(inputs))}: not an override (the outboard pressure and the valve area "
                         "are the launch's own arguments, pressure_bar and area_mm2)")
    unknown = set(overrides) - set(values)
    if unknown:
        known = [k for k in PARAMETERS if k not in ("pressure_out_pa", "area_m2")]
        raise InputError(f"unknown parameter(s) {sorted(unknown)}; known: {', '.join(known)}")
    values.update(overrides)
    return [float(values[k]) for k in PARAMETERS]


def validate_overrides(launcher, overrides, rules=True):
    """Check per-launch overrides (SI names of :data:`PARAMETERS`, e.g. a point of the tolerance box):
    finite real numbers and, with ``rules``, by the rules of the configuration key each stands for (a
    friction ``>= 0``, a plausible air temperature, ...), as :meth:`~tpk_opt.config.params.Launcher.replace`
    would; raise InputError naming the override. A value is checked on its own: the key's tolerance
    and law are not applied to it (a corner of the box is a valid value though the box about it would
    not be). Without ``rules`` (the adaptive simulation, which reliability's FORM also evaluates
    beyond a key's range, where a normal law's tail lies) only the numbers are checked."""
    for name, value in overrides.items():
        if not finite_real(value):
            raise InputError(f"{name} = {value!r}: must be a finite number")
        key = _CONFIGURATION_KEY.get(name) if rules else None
        if key is None:
            continue  # not an override (parameter_vector says so)
        field, factor = key
        alone = {f"{prefix}{field}": 0.0 for prefix in ("tolerance_", "uncertainty_")
                 if hasattr(launcher, f"{prefix}{field}")}
        try:
            launcher.replace(**{field: float(value) / factor}, **alone)
        except ConfigError as exc:
            raise InputError(f"{name} = {value!r}: {exc}") from None


def finite_real(value):
    """True for a finite real number of any numeric type (``numpy.int64(6)`` too; not a bool)."""
    return isinstance(value, numbers.Real) and not isinstance(value, bool) and math.isfinite(value)


#: The overrides' configuration keys: SI name -> (key, factor from the key's unit to SI); the stroke,
#: no entry of the parameter vector but an override of a row, by its own name.
_CONFIGURATION_KEY = {spec.si_name or key: (key, spec.to_si) for key, spec in USER_PARAMETERS.items()
                      if spec.si_name not in ("pressure_out_pa", "area_m2")}


def initial_state(geometry, p):
    """State at ignition: charged cylinder, chamber at outboard pressure, at rest."""
    p_out, t0, p10 = p[PARAM.pressure_out_pa], p[PARAM.air_temperature_k], p[PARAM.cylinder_pressure_pa]
    eos = geometry.gas.model()
    m1 = eos.density(p10, t0) * geometry.cylinder_volume_m3
    m2 = eos.density(p_out, t0) * geometry.chamber_volume_m3
    return [m1, t0, m2, t0, 0.0 * t0, 0.0 * t0, 0.0 * t0, 0.0 * t0]


def chamber_volume(geometry, x):
    """Chamber volume ``V2 = V20 + F_p x`` [m^3]."""
    return geometry.chamber_volume_m3 + geometry.piston_area_m2 * x


def densities(geometry, s):
    """Cylinder and chamber gas densities ``(rho1, rho2)`` [kg/m^3] of a state."""
    return (s[STATE.m1_kg] / geometry.cylinder_volume_m3,
            s[STATE.m2_kg] / chamber_volume(geometry, s[STATE.x_m]))


def pressures(geometry, s):
    """Cylinder and chamber pressures ``(P1, P2)`` [Pa] of a state."""
    eos = geometry.gas.model()
    rho1, rho2 = densities(geometry, s)
    return eos.pressure(rho1, s[STATE.t1_k]), eos.pressure(rho2, s[STATE.t2_k])


#: Width of the smooth opening ramp's corner where an NLP cannot step onto the corner (the valve
#: schedule's, whose corner moves with the ball), as a fraction of the time the ramp takes to reach the
#: ball valve's area (:func:`flow_area`, :func:`smooth_corner`; its own effect on a launch, measured in
#: ``docs/model.md``, is below 2e-6 m/s and 1e-4 g). The design path splits its steps at the corner instead.
RAMP_SMOOTHING = 0.02


def flow_area(s, p, smoothing=0.0):
    """The valve's flow area [m^2] at the time since ignition ``t = s[STATE.t_s]`` [s].

    The main valve, in series with the ball valve, opens linearly in ``t_open =
    p[PARAM.opening_time_s]`` [s]: the area is ``min(A, A_max t / t_open)`` (``A`` the ball valve's
    area ``p[PARAM.area_m2]``, ``A_max = p[PARAM.valve_area_max_m2]`` [m^2], ``A <= A_max``), so the
    ball valve's own area is reached at ``t_open A / A_max``; ``t_open = 0`` is an instant opening
    (exactly ``A``, no division). ``smoothing`` > 0 (the schedule's NLP, which needs derivatives)
    replaces the min by ``A smooth_corner(A_max t / (t_open A), smoothing)`` (:func:`smooth_corner`).
    """
    a_ball, t_open = p[PARAM.area_m2], p[PARAM.opening_time_s]
    ramping = t_open > 0.0
    ramp = p[PARAM.valve_area_max_m2] * s[STATE.t_s] / bk.where(ramping, t_open, 1.0)
    if smoothing > 0.0:
        opened = a_ball * smooth_corner(ramp / a_ball, smoothing)
    else:
        opened = bk.fmin(a_ball, ramp)
    return bk.where(ramping, opened, a_ball)


def smooth_corner(rho, width):
    """``min(1, rho)`` for ``rho >= 0`` with its corner smoothed over ``width`` [-] and no net bias.

    The softplus form ``1 - w ln(1 + exp((1 - rho)/w))`` lies below the corner by
    ``w ln(1 + exp(-|rho - 1|/w))`` (symmetric about ``rho = 1``, integral ``pi^2 w^2 / 6``); a bump
    ``(pi^2 w / 12) sech^2((rho - 1)/w)`` of the same integral and symmetry gives that back, so the
    smoothed ramp's area-time integral and its first moment about the corner are the exact ramp's.
    The result is 0 at ``rho = 0`` and tends to 1 exponentially (within ``1e-9`` beyond ``rho - 1 > 21 w``).
    """
    w = width

    def shape(r):
        z = (r - 1.0) / w
        e = bk.exp(-2.0 * bk.fabs(z))  # sech^2 z = 4 e / (1 + e)^2, finite with its derivatives for any z
        return 1.0 - w * bk.log(1.0 + bk.exp(-z)) + math.pi ** 2 * w / 3.0 * e / ((1.0 + e) * (1.0 + e))

    return shape(rho) - shape(0.0) * bk.exp(-rho / w)


def mass_flow(geometry, s, p, p2=None, smoothing=0.0):
    """Valve mass flow cylinder -> chamber [kg/s]: ``mu`` times the flow area (:func:`flow_area`)
    times the gas's mass flux (to the chamber pressure ``p2`` [Pa], computed from the state unless
    the caller has it)."""
    rho1, _ = densities(geometry, s)
    if p2 is None:
        _, p2 = pressures(geometry, s)
    return (p[PARAM.discharge_coefficient] * flow_area(s, p, smoothing)
            * geometry.gas.model().mass_flux(rho1, s[STATE.t1_k], p2))


def acceleration(geometry, s, p, p2=None):
    """Vehicle acceleration [m/s^2]: ``((P2 - P_out) F_p - F_f) / m``.

    Coulomb friction ``F_f`` opposes the forward motion. On its stops (``x <= 0``, ``v <= 0``) the
    vehicle stays put until the net pressure force ``(P2 - P_out) F_p`` reaches the holdback's
    release force ``R`` (:func:`held`) and exceeds the friction (and it cannot be pushed
    backwards), so there the acceleration is not negative; a release force above the friction
    makes it jump from 0 to ``(R - F_f) / m`` as the latch lets go. Off the stops the same
    expression holds on both sides of ``v = 0`` (smooth, so no integrator chatters at a stall): a
    vehicle that comes to rest in the tube ends the launch (``no-exit``), so its sliding back, where
    the friction would turn round (and the latch, gone, would not hold it again), is never needed.
    """
    if p2 is None:
        _, p2 = pressures(geometry, s)
    drive = (p2 - p[PARAM.pressure_out_pa]) * geometry.piston_area_m2
    forward = (drive - p[PARAM.friction_force_n]) / p[PARAM.vehicle_mass_kg]
    on_stops = bk.logical_and(s[STATE.x_m] <= 0.0, s[STATE.v_mps] <= 0.0)
    return bk.where(on_stops, bk.where(drive >= p[PARAM.release_force_n], bk.fmax(forward, 0.0), 0.0), forward)


def release_margin(geometry, s, p, p2=None):
    """How far the net pressure force is from letting the holdback go, ``(P2 - P_out) F_p - R``
    [N]: negative while the latch holds the vehicle on its stops, 0 at the release."""
    if p2 is None:
        _, p2 = pressures(geometry, s)
    return (p2 - p[PARAM.pressure_out_pa]) * geometry.piston_area_m2 - p[PARAM.release_force_n]


def motion_margin(geometry, s, p, p2=None):
    """How far the vehicle on its stops is from moving, ``(P2 - P_out) F_p - max(R, F_f)`` [N]: the
    holdback's release margin (:func:`release_margin`) where the release force is above the friction,
    else the friction's (what the design path's hold lasts to, so that its motion starts without the
    friction's corner)."""
    return release_margin(geometry, s, p, p2) + p[PARAM.release_force_n] - bk.fmax(
        p[PARAM.release_force_n], p[PARAM.friction_force_n])


def held(p):
    """The parameter vector ``p`` with a latch that never lets go (release force infinite): the
    dynamics of the hold, the vehicle on its stops and the chamber filling."""
    return with_parameter(p, PARAM.release_force_n, math.inf)


def released(p):
    """The parameter vector ``p`` once the latch has let go (release force 0): the motion after the
    release, the vehicle held by nothing but its friction."""
    return with_parameter(p, PARAM.release_force_n, 0.0)


def with_parameter(p, index, value):
    """A copy of the parameter vector ``p`` (numbers or a CasADi symbol) with entry ``index`` (of
    :data:`PARAM`) set to ``value``."""
    if isinstance(p, (ca.SX, ca.MX)):
        return ca.vertcat(p[:index], value, p[index + 1:])
    out = [float(v) for v in p]
    out[index] = value
    return out


def wall_heat(geometry, s, p):
    """Heat flows from the walls into the cylinder and chamber gas ``(Q1, Q2)`` [W]."""
    h_w, t_wall = geometry.wall_heat_transfer_w_m2_k, p[PARAM.air_temperature_k]
    area2 = geometry.chamber_wall_area_m2 + math.pi * geometry.caliber_m * s[STATE.x_m]
    return (h_w * geometry.cylinder_wall_area_m2 * (t_wall - s[STATE.t1_k]),
            h_w * area2 * (t_wall - s[STATE.t2_k]))


def rhs(geometry, s, p, smoothing=0.0):
    """Time derivative of the state ``ds/dt`` (list of 8 expressions; ``smoothing``: the opening
    ramp's, :func:`flow_area`)."""
    eos = geometry.gas.model()
    m1, t1 = s[STATE.m1_kg], s[STATE.t1_k]
    rho1, rho2 = densities(geometry, s)
    p1, _, h1, cv1, du_drho1 = eos.properties(rho1, t1)
    chamber = eos.properties(rho2, s[STATE.t2_k])
    mdot = mass_flow(geometry, s, p, chamber[0], smoothing)
    heat = wall_heat(geometry, s, p)
    drho1 = -mdot / geometry.cylinder_volume_m3
    dt1 = ((-mdot * p1 / rho1 + heat[0]) / m1 - du_drho1 * drho1) / cv1
    return _balances(geometry, s, p, mdot, h1, dt1, chamber, heat)


def _balances(geometry, s, p, mdot, h1, dt1, chamber, heat):
    """``ds/dt`` from the valve flow, the cylinder's enthalpy and temperature rate, the chamber's
    ``(p2, u2, h2, c_v2, (du/drho)_T2)`` and the walls' heat flows ``(Q1, Q2)``."""
    m2, v = s[STATE.m2_kg], s[STATE.v_mps]
    _, rho2 = densities(geometry, s)
    p2, u2, _, cv2, du_drho2 = chamber
    q1, q2 = heat
    area = geometry.piston_area_m2
    drho2 = (mdot - rho2 * area * v) / chamber_volume(geometry, s[STATE.x_m])
    dt2 = ((mdot * (h1 - u2) - p2 * area * v + q2) / m2 - du_drho2 * drho2) / cv2
    exchanged = q1 + q2 - p[PARAM.friction_force_n] * v  # the friction force of acceleration()
    clock = 1.0 + 0.0 * v  # dt/dt, an expression of the state's kind
    return [-mdot, dt1, mdot, dt2, v, acceleration(geometry, s, p, p2), exchanged, clock]


def series_rhs(geometry, s, p, c):
    """``ds/dt`` of an adiabatic real-gas launch with the cylinder and valve on the isentrope series
    ``c`` (:func:`tpk_opt.gas.isentrope_series.series` of the row's charge) and the chamber on the
    low-density fit (:mod:`tpk_opt.gas.dilute_air`); NaN outside their domains (a charge outside the
    series' temperatures has NaN series; the caller then integrates the exact model)."""
    rho1, rho2 = densities(geometry, s)
    chamber = dilute_air.properties(rho2, s[STATE.t2_k])
    _, h1, g1, flux = isentrope_series.cylinder(c, rho1, chamber[0])
    mdot = p[PARAM.discharge_coefficient] * flow_area(s, p) * flux
    dt1 = -g1 * s[STATE.t1_k] * mdot / s[STATE.m1_kg]  # d ln T = G d ln rho on the isentrope
    inside = isentrope_series.inside(c, rho1) * dilute_air.inside(rho2, s[STATE.t2_k])
    heat = wall_heat(geometry, s, p)  # zero: on_series launchers are adiabatic
    return [ca.if_else(inside, d, math.nan) for d in _balances(geometry, s, p, mdot, h1, dt1, chamber, heat)]


def energy(geometry, s, p):
    """Conserved energy ``m1 u1 + m2 u2 + m v^2/2 + P_out F_p x - Q`` [J] (``Q``: heat from the
    walls minus friction work so far)."""
    eos = geometry.gas.model()
    rho1, rho2 = densities(geometry, s)
    u1 = eos.properties(rho1, s[STATE.t1_k])[1]
    u2 = eos.properties(rho2, s[STATE.t2_k])[1]
    v = s[STATE.v_mps]
    return (s[STATE.m1_kg] * u1 + s[STATE.m2_kg] * u2 + 0.5 * p[PARAM.vehicle_mass_kg] * v * v
            + p[PARAM.pressure_out_pa] * geometry.piston_area_m2 * s[STATE.x_m] - s[STATE.exchanged_j])


def cylinder_entropy(geometry, s):
    """Specific entropy of the cylinder gas [J/(kg K)] (constant in an adiabatic launch)."""
    rho1, _ = densities(geometry, s)
    return geometry.gas.model().entropy(rho1, s[STATE.t1_k])
