"""The zero-dimensional launch model (DESIGN section 2) and its CasADi functions.

States ``s = [m1, T1, m2, T2, x, v]``: gas mass [kg] and temperature [K] in the
cylinder (1) and the expansion chamber (2), travel [m] and speed [m/s] of the
vehicle. The operating and uncertain parameters form the vector
``p = [P_out, A, mu, m, T0, P10]`` (see :data:`PARAMETERS`), so one set of CasADi
functions, built once per :class:`~tpk_opt.params.Launcher`, serves every depth,
valve setting and tolerance corner. The geometry and the gas are constants.
"""
import functools

import casadi as ca

from . import _backend as bk
from . import gas
from .environment import PA_PER_BAR, STANDARD_GRAVITY

#: Names of the state components, in order.
STATES = ("m1_kg", "t1_k", "m2_kg", "t2_k", "x_m", "v_mps")
#: Names of the parameter vector components, in order (SI units).
PARAMETERS = ("pressure_out_pa", "area_m2", "discharge_coefficient", "vehicle_mass_kg",
              "air_temperature_k", "cylinder_pressure_pa")

#: User-facing parameters (configuration units) -> (their SI entry of ``PARAMETERS``, factor to SI);
#: the stroke is no entry of the vector (``None``).
USER_PARAMETERS = {
    "pressure_bar": ("pressure_out_pa", PA_PER_BAR),
    "area_mm2": ("area_m2", 1e-6),
    "discharge_coefficient": ("discharge_coefficient", 1.0),
    "vehicle_mass_kg": ("vehicle_mass_kg", 1.0),
    "air_temperature_k": ("air_temperature_k", 1.0),
    "cylinder_pressure_bar": ("cylinder_pressure_pa", PA_PER_BAR),
    "stroke_m": (None, 1.0),
}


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
        raise KeyError(f"unknown parameter(s) {sorted(unknown)}; known: {PARAMETERS}")
    values.update(overrides)
    return [float(values[k]) for k in PARAMETERS]


def initial_state(launcher, p):
    """State at ignition: charged cylinder, chamber at outboard pressure, at rest."""
    p_out, _, _, _, t0, p10 = (p[i] for i in range(6))
    r = launcher.gas_constant_j_kg_k
    m1 = gas.ideal_gas_mass(p10, t0, launcher.cylinder_volume_m3, r)
    m2 = gas.ideal_gas_mass(p_out, t0, launcher.chamber_volume_m3, r)
    return [m1, t0, m2, t0, 0.0 * t0, 0.0 * t0]


def chamber_volume(launcher, x):
    """Chamber volume ``V2 = V20 + F_p x`` [m^3] (seed eq. 13)."""
    return launcher.chamber_volume_m3 + launcher.piston_area_m2 * x


def pressures(launcher, s):
    """Cylinder and chamber pressures ``(P1, P2)`` [Pa] of a state."""
    m1, t1, m2, t2, x, _ = (s[i] for i in range(6))
    r = launcher.gas_constant_j_kg_k
    return (gas.ideal_gas_pressure(m1, t1, launcher.cylinder_volume_m3, r),
            gas.ideal_gas_pressure(m2, t2, chamber_volume(launcher, x), r))


def mass_flow(launcher, s, p):
    """Valve mass flow cylinder -> chamber [kg/s]."""
    p1, p2 = pressures(launcher, s)
    return gas.orifice_mass_flow(p1, s[1], p2, p[1], p[2], launcher.gamma,
                                 launcher.gas_constant_j_kg_k)


def acceleration(launcher, s, p):
    """Vehicle acceleration [m/s^2] (DESIGN eq. of motion, with the stops).

    ``(P2 - P_out) F_p / m``; while the vehicle rests on its stops (``x <= 0``,
    ``v <= 0``) it cannot be pushed backwards, so the acceleration is not negative.
    """
    _, p2 = pressures(launcher, s)
    acc = (p2 - p[0]) * launcher.piston_area_m2 / p[3]
    on_stops = bk.logical_and(s[4] <= 0.0, s[5] <= 0.0)
    return bk.where(on_stops, bk.fmax(acc, 0.0), acc)


def rhs(launcher, s, p):
    """Time derivative of the state ``ds/dt`` (list of 6 expressions)."""
    m1, t1, m2, t2, _, v = (s[i] for i in range(6))
    g, cv, cp = launcher.gamma, launcher.cv, launcher.cp
    _, p2 = pressures(launcher, s)
    mdot = mass_flow(launcher, s, p)
    dt1 = -(g - 1.0) * t1 * mdot / m1
    dt2 = (mdot * (cp * t1 - cv * t2) - p2 * launcher.piston_area_m2 * v) / (cv * m2)
    return [-mdot, dt1, mdot, dt2, v, acceleration(launcher, s, p)]


def energy(launcher, s, p):
    """Conserved energy ``c_v (m1 T1 + m2 T2) + m v^2/2 + P_out F_p x`` [J]."""
    m1, t1, m2, t2, x, v = (s[i] for i in range(6))
    return (launcher.cv * (m1 * t1 + m2 * t2) + 0.5 * p[3] * v * v
            + p[0] * launcher.piston_area_m2 * x)


class LaunchModel:
    """CasADi functions of one launcher, built once (use :func:`launch_model`).

    Attributes
    ----------
    ode : casadi.Function
        ``(s, p) -> ds/dt``.
    outputs : casadi.Function
        ``(s, p) -> [P1, P2, mdot, acc, n, dn/dt, d2n/dt2, E]`` (SI, n in g).
    scale : list of float
        State scaling used inside the integrators (states of order one).
    """

    OUTPUTS = ("p1_pa", "p2_pa", "mass_flow_kg_s", "acceleration_mps2", "overload_g",
               "overload_rate_g_s", "overload_curvature_g_s2", "energy_j")

    def __init__(self, launcher):
        self.launcher = launcher
        s = ca.SX.sym("s", 6)
        p = ca.SX.sym("p", 6)
        f = ca.vertcat(*rhs(launcher, s, p))
        acc = acceleration(launcher, s, p)
        n = acc / STANDARD_GRAVITY
        ndot = ca.jtimes(n, s, f)
        nddot = ca.jtimes(ndot, s, f)
        p1, p2 = pressures(launcher, s)
        self.ode = ca.Function("ode", [s, p], [f], ["s", "p"], ["sdot"])
        self.outputs = ca.Function(
            "outputs", [s, p],
            [p1, p2, mass_flow(launcher, s, p), acc, n, ndot, nddot, energy(launcher, s, p)],
            ["s", "p"], list(self.OUTPUTS))
        self.initial = ca.Function("initial", [p], [ca.vertcat(*initial_state(launcher, p))])
        m_ref = gas.ideal_gas_mass(launcher.cylinder_pressure_pa, launcher.air_temperature_k,
                                   launcher.cylinder_volume_m3, launcher.gas_constant_j_kg_k)
        m2_ref = m_ref * launcher.chamber_volume_m3 / launcher.cylinder_volume_m3
        t_ref = launcher.air_temperature_k
        self.scale = [m_ref, t_ref, m2_ref, t_ref, launcher.stroke_m, 10.0]
        self._scaled = (s, p, f)

    def scaled_dae(self):
        """Time-scaled, state-scaled ODE ``dy/dtau = H f(S y) / S`` for integrators.

        Returns ``(y, q, rhs)`` with ``q = [p; H]``: integrating ``tau`` over
        [0, 1] advances the physical time by ``H``.
        """
        s, p, f = self._scaled
        y = ca.SX.sym("y", 6)
        h = ca.SX.sym("h")
        scale = ca.DM(self.scale)
        f_y = ca.substitute(f, s, y * scale)
        return y, ca.vertcat(p, h), h * f_y / scale


@functools.lru_cache(maxsize=16)
def launch_model(launcher):
    """The (cached) :class:`LaunchModel` of a launcher."""
    return LaunchModel(launcher)
