"""The zero-dimensional launch model and its CasADi functions (equations: ``docs/model.md``).

States ``s = [m1, T1, m2, T2, x, v]`` (:data:`STATE`): gas mass [kg] and
temperature [K] in the cylinder (1) and the expansion chamber (2), travel [m]
and speed [m/s] of the vehicle. The operating and uncertain parameters form
the vector ``p = [P_out, A, mu, m, T0, P10]`` (:data:`PARAM`), so one set of
CasADi functions, built once per :class:`~tpk_opt.params.Geometry` (and state
scaling), serves every depth, valve setting and tolerance corner. The
geometry and the gas are constants. Every function takes the geometry (a
:class:`~tpk_opt.params.Launcher` serves as well).
"""
import functools

import casadi as ca

from . import _backend as bk
from . import gas
from .environment import STANDARD_GRAVITY
from .errors import InputError

#: Names of the state components, in order.
STATES = ("m1_kg", "t1_k", "m2_kg", "t2_k", "x_m", "v_mps")
#: Names of the parameter vector components, in order (SI units).
PARAMETERS = ("pressure_out_pa", "area_m2", "discharge_coefficient", "vehicle_mass_kg",
              "air_temperature_k", "cylinder_pressure_pa")
#: Named positions of the state and parameter vectors (``STATE.x_m``, ``PARAM.area_m2``).
STATE, PARAM = bk.NamedIndex(STATES), bk.NamedIndex(PARAMETERS)



def parameter_vector(launcher, pressure_out_pa, area_m2, **overrides):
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
    }
    unknown = set(overrides) - set(values)
    if unknown:
        raise InputError(f"unknown parameter(s) {sorted(unknown)}; known: {', '.join(PARAMETERS)}")
    values.update(overrides)
    return [float(values[k]) for k in PARAMETERS]


def initial_state(geometry, p):
    """State at ignition: charged cylinder, chamber at outboard pressure, at rest."""
    p_out, t0, p10 = p[PARAM.pressure_out_pa], p[PARAM.air_temperature_k], p[PARAM.cylinder_pressure_pa]
    r = geometry.gas_constant_j_kg_k
    m1 = gas.ideal_gas_mass(p10, t0, geometry.cylinder_volume_m3, r)
    m2 = gas.ideal_gas_mass(p_out, t0, geometry.chamber_volume_m3, r)
    return [m1, t0, m2, t0, 0.0 * t0, 0.0 * t0]


def chamber_volume(geometry, x):
    """Chamber volume ``V2 = V20 + F_p x`` [m^3]."""
    return geometry.chamber_volume_m3 + geometry.piston_area_m2 * x


def pressures(geometry, s):
    """Cylinder and chamber pressures ``(P1, P2)`` [Pa] of a state."""
    m1, t1, m2, t2, x, _ = (s[i] for i in range(len(STATES)))
    r = geometry.gas_constant_j_kg_k
    return (gas.ideal_gas_pressure(m1, t1, geometry.cylinder_volume_m3, r),
            gas.ideal_gas_pressure(m2, t2, chamber_volume(geometry, x), r))


def mass_flow(geometry, s, p):
    """Valve mass flow cylinder -> chamber [kg/s]."""
    p1, p2 = pressures(geometry, s)
    return gas.orifice_mass_flow(p1, s[STATE.t1_k], p2, p[PARAM.area_m2], p[PARAM.discharge_coefficient],
                                 geometry.gamma, geometry.gas_constant_j_kg_k)


def acceleration(geometry, s, p):
    """Vehicle acceleration [m/s^2]: ``(P2 - P_out) F_p / m``.

    While the vehicle rests on its stops (``x <= 0``, ``v <= 0``) it cannot be
    pushed backwards, so the acceleration is not negative.
    """
    _, p2 = pressures(geometry, s)
    acc = (p2 - p[PARAM.pressure_out_pa]) * geometry.piston_area_m2 / p[PARAM.vehicle_mass_kg]
    on_stops = bk.logical_and(s[STATE.x_m] <= 0.0, s[STATE.v_mps] <= 0.0)
    return bk.where(on_stops, bk.fmax(acc, 0.0), acc)


def rhs(geometry, s, p):
    """Time derivative of the state ``ds/dt`` (list of 6 expressions)."""
    m1, t1, m2, t2, _, v = (s[i] for i in range(len(STATES)))
    g, cv, cp = geometry.gamma, geometry.cv, geometry.cp
    _, p2 = pressures(geometry, s)
    mdot = mass_flow(geometry, s, p)
    dt1 = -(g - 1.0) * t1 * mdot / m1
    dt2 = (mdot * (cp * t1 - cv * t2) - p2 * geometry.piston_area_m2 * v) / (cv * m2)
    return [-mdot, dt1, mdot, dt2, v, acceleration(geometry, s, p)]


def energy(geometry, s, p):
    """Conserved energy ``c_v (m1 T1 + m2 T2) + m v^2/2 + P_out F_p x`` [J]."""
    m1, t1, m2, t2, x, v = (s[i] for i in range(len(STATES)))
    return (geometry.cv * (m1 * t1 + m2 * t2) + 0.5 * p[PARAM.vehicle_mass_kg] * v * v
            + p[PARAM.pressure_out_pa] * geometry.piston_area_m2 * x)


def state_scale(geometry, cylinder_pressure_pa, air_temperature_k, stroke_m):
    """Scales that make the states of order one inside the integrators (tuple, SI).

    The cylinder's charge mass, the chamber's share of it, the temperature, the
    stroke and 10 m/s.
    """
    m_ref = gas.ideal_gas_mass(cylinder_pressure_pa, air_temperature_k, geometry.cylinder_volume_m3,
                               geometry.gas_constant_j_kg_k)
    m2_ref = m_ref * geometry.chamber_volume_m3 / geometry.cylinder_volume_m3
    return (m_ref, air_temperature_k, m2_ref, air_temperature_k, stroke_m, 10.0)


class LaunchModel:
    """CasADi functions of one geometry and state scaling, built once (use :func:`model_of`).

    Attributes
    ----------
    geometry : Geometry
    ode : casadi.Function
        ``(s, p) -> ds/dt``.
    outputs : casadi.Function
        ``(s, p) -> [P1, P2, mdot, acc, n, dn/dt, d2n/dt2, E]`` (SI, n in g; :data:`OUTPUTS`).
    initial : casadi.Function
        ``p -> s(0)``.
    scale : tuple of float
        State scaling used inside the integrators (states of order one).
    """

    OUTPUTS = ("p1_pa", "p2_pa", "mass_flow_kg_s", "acceleration_mps2", "overload_g",
               "overload_rate_g_s", "overload_curvature_g_s2", "energy_j")

    def __init__(self, geometry, scale):
        self.geometry, self.scale = geometry, tuple(scale)
        s = ca.SX.sym("s", len(STATES))
        p = ca.SX.sym("p", len(PARAMETERS))
        f = ca.vertcat(*rhs(geometry, s, p))
        acc = acceleration(geometry, s, p)
        n = acc / STANDARD_GRAVITY
        ndot = ca.jtimes(n, s, f)
        nddot = ca.jtimes(ndot, s, f)
        p1, p2 = pressures(geometry, s)
        self.ode = ca.Function("ode", [s, p], [f], ["s", "p"], ["sdot"])
        self.outputs = ca.Function(
            "outputs", [s, p],
            [p1, p2, mass_flow(geometry, s, p), acc, n, ndot, nddot, energy(geometry, s, p)],
            ["s", "p"], list(self.OUTPUTS))
        self.initial = ca.Function("initial", [p], [ca.vertcat(*initial_state(geometry, p))])
        self._scaled = (s, p, f)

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
def model_of(geometry, scale):
    """The (memoised) :class:`LaunchModel` of a geometry and state scaling."""
    return LaunchModel(geometry, scale)


def launch_model(launcher):
    """The :class:`LaunchModel` of a launcher, scaled by its own charge, temperature and stroke."""
    geometry = launcher.geometry
    return model_of(geometry, state_scale(geometry, launcher.cylinder_pressure_pa, launcher.air_temperature_k,
                                          launcher.stroke_m))
