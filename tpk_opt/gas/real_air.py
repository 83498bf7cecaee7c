"""Real-gas air: the Lemmon et al. (2000) equation of state, written symbolically in CasADi.

Air is treated as a pseudo-pure fluid whose reduced Helmholtz energy
``alpha = a / (R T) = alpha0(delta, tau) + alphar(delta, tau)`` is a function of
``delta = rho / rho_j`` and ``tau = T_j / T`` (Lemmon, Jacobsen, Penoncello and
Friend, "Thermodynamic properties of air and mixtures of nitrogen, argon and
oxygen from 60 to 2000 K at pressures to 2000 MPa", J. Phys. Chem. Ref. Data
29, 331 (2000), Tables 12 and 13; the same coefficients as CoolProp's HEOS
"Air", whose reference state, enthalpy and entropy zero, is used here too).
Every property is an exact derivative of ``alpha``:

* pressure ``p = rho R T (1 + delta alphar_delta)``,
* internal energy ``u = R T tau (alpha0_tau + alphar_tau)``,
* enthalpy ``h = u + p / rho``, entropy ``s = R (tau alpha_tau - alpha)``,
* isochoric heat ``c_v = -R tau^2 alpha_tautau`` and the speed of sound.

The functions take floats, numpy arrays or CasADi symbols (states ``rho`` [kg/m^3]
and ``T`` [K]); derivatives come from CasADi's algorithmic differentiation of
``alpha``, so the launch model, its sensitivities and the NLP stay exact.
Validity claimed here (tests against CoolProp): 1-250 bar, 200-350 K, pressure
within 0.1 %, ``u`` and ``h`` within 0.5 kJ/kg.
"""
import functools

import casadi as ca
import numpy as np

#: Molar gas constant used by the equation [J/(mol K)] and the molar mass of air [kg/mol].
MOLAR_GAS_CONSTANT, MOLAR_MASS = 8.31451, 0.02896546
#: Specific gas constant of air in the equation [J/(kg K)].
GAS_CONSTANT_J_KG_K = MOLAR_GAS_CONSTANT / MOLAR_MASS
#: Reducing temperature [K] and density [kg/m^3] (the maxcondentherm point).
T_REDUCING_K, RHO_REDUCING_KG_M3 = 132.6312, 10447.7 * MOLAR_MASS

# Residual part (Table 13): n_k delta^d_k tau^t_k exp(-delta^l_k) (no exponential where l_k = 0).
_RESIDUAL_N = (0.118160747229, 0.713116392079, -1.61824192067, 0.0714140178971, -0.0865421396646,
               0.134211176704, 0.0112626704218, -0.0420533228842, 0.0349008431982, 0.000164957183186,
               -0.101365037912, -0.17381369097, -0.0472103183731, -0.0122523554253, -0.146629609713,
               -0.0316055879821, 0.000233594806142, 0.0148287891978, -0.00938782884667)
_RESIDUAL_D = (1, 1, 1, 2, 3, 3, 4, 4, 4, 6, 1, 3, 5, 6, 1, 3, 11, 1, 3)
_RESIDUAL_T = (0, 0.33, 1.01, 0, 0, 0.15, 0, 0.2, 0.35, 1.35, 1.6, 0.8, 0.95, 1.25, 3.6, 6, 3.25, 3.5, 15)
_RESIDUAL_L = (0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 1, 1, 1, 1, 2, 2, 2, 3, 3)
# Ideal part (Table 12): power terms in tau, a log term, two Planck-Einstein terms, one generalised,
# and the offset that puts CoolProp's reference state (a1 + a2 tau).
_IDEAL_POWER_N = (6.057194e-08, -2.10274769e-05, -0.000158860716, -13.841928076, 17.275266575, -0.00019536342)
_IDEAL_POWER_T = (-3, -2, -1, 0, 1, 1.5)
_IDEAL_LOG_TAU = 2.490888032
_IDEAL_PLANCK_N, _IDEAL_PLANCK_T = (0.791309509, 0.212236768), (25.36365, 16.90741)
_IDEAL_GENERAL_N, _IDEAL_GENERAL_C, _IDEAL_GENERAL_T = -0.197938904, 2.0 / 3.0, 87.31279
_IDEAL_OFFSET = (10.3753039487406, 3.31112445645577)


def reduced_helmholtz(delta, tau):
    """``(alpha0, alphar)``: the ideal and residual reduced Helmholtz energies (expressions).

    Written for cheap derivatives: ``tau^t = exp(t ln tau)`` and ``exp(-delta^l)`` are computed once
    each, so algorithmic differentiation reuses them instead of adding new powers.
    """
    log_tau = ca.log(tau)
    powers = {t: ca.exp(t * log_tau) for t in set(_RESIDUAL_T + _IDEAL_POWER_T) if t not in (0, 1)}
    powers[0], powers[1] = 1.0, tau
    delta_powers = [1.0, delta]
    for _ in range(max(_RESIDUAL_D) + max(_RESIDUAL_L) - 1):
        delta_powers.append(delta_powers[-1] * delta)
    damping = {k: ca.exp(-delta_powers[k]) for k in set(_RESIDUAL_L) if k}
    alpha0 = (ca.log(delta) + _IDEAL_OFFSET[0] + _IDEAL_OFFSET[1] * tau + _IDEAL_LOG_TAU * log_tau
              + sum(n * powers[t] for n, t in zip(_IDEAL_POWER_N, _IDEAL_POWER_T))
              + sum(n * ca.log(1.0 - ca.exp(-t * tau)) for n, t in zip(_IDEAL_PLANCK_N, _IDEAL_PLANCK_T))
              # n ln(c + exp(t tau)), written without overflow
              + _IDEAL_GENERAL_N * (_IDEAL_GENERAL_T * tau
                                    + ca.log(1.0 + _IDEAL_GENERAL_C * ca.exp(-_IDEAL_GENERAL_T * tau))))
    alphar = 0.0
    for n, d, t, e in zip(_RESIDUAL_N, _RESIDUAL_D, _RESIDUAL_T, _RESIDUAL_L):
        term = n * delta_powers[d] * powers[t]
        alphar = alphar + (term * damping[e] if e else term)
    return alpha0, alphar


#: Names of the outputs of :func:`air_properties`, in order (SI, per kg).
PROPERTIES = ("p_pa", "u_j_kg", "h_j_kg", "s_j_kg_k", "cv_j_kg_k", "sound_speed2_m2_s2",
              "dp_drho", "dp_dt", "du_drho", "grueneisen")


@functools.lru_cache(maxsize=1)
def air_properties():
    """The CasADi function ``(rho [kg/m^3], T [K]) -> PROPERTIES`` (built once).

    ``dp_drho`` and ``du_drho`` are at constant temperature, ``dp_dt`` at constant density;
    ``grueneisen = (dp/dT)_rho / (rho c_v)`` is ``d ln T / d ln rho`` along an isentrope.
    """
    rho, t = ca.SX.sym("rho"), ca.SX.sym("T")
    delta, tau = rho / RHO_REDUCING_KG_M3, T_REDUCING_K / t
    alpha0, alphar = reduced_helmholtz(delta, tau)
    r = GAS_CONSTANT_J_KG_K
    ar_delta = ca.gradient(alphar, rho) * RHO_REDUCING_KG_M3
    alpha_tau = ca.gradient(alpha0 + alphar, t) * (-t * t / T_REDUCING_K)
    p = rho * r * t * (1.0 + delta * ar_delta)
    u = r * t * tau * alpha_tau
    h = u + p / rho
    s = r * (tau * alpha_tau - alpha0 - alphar)
    cv = ca.gradient(u, t)
    dp_drho, dp_dt, du_drho = ca.gradient(p, rho), ca.gradient(p, t), ca.gradient(u, rho)
    # c^2 = (dp/drho)_s = (dp/drho)_T + T (dp/dT)_rho^2 / (rho^2 c_v)
    w2 = dp_drho + t * dp_dt ** 2 / (rho * rho * cv)
    return ca.Function("air_properties", [rho, t], [p, u, h, s, cv, w2, dp_drho, dp_dt, du_drho,
                                                    dp_dt / (rho * cv)],
                       ["rho", "T"], list(PROPERTIES))


def evaluate(function, *args):
    """The outputs of a CasADi ``function`` of scalar inputs for floats, numpy arrays (broadcast,
    one mapped call) or CasADi symbols; a list, floats for scalar inputs."""
    if any(isinstance(a, (ca.SX, ca.MX)) for a in args):
        out = function(*args)
        return list(out) if isinstance(out, (tuple, list)) else [out]
    arrays = np.broadcast_arrays(*(np.asarray(a, float) for a in args))
    out = function.map(max(arrays[0].size, 1))(*(a.ravel() for a in arrays))
    out = out if isinstance(out, (tuple, list)) else [out]
    values = [np.asarray(v).reshape(arrays[0].shape) for v in out]
    return [float(v) if v.ndim == 0 else v for v in values]


def properties(rho, temperature, names):
    """The named :data:`PROPERTIES` at ``(rho, T)`` for floats, arrays or CasADi symbols (list)."""
    out = evaluate(air_properties(), rho, temperature)
    return [out[PROPERTIES.index(n)] for n in names]


def pressure(rho, temperature):
    """Pressure [Pa] of air at density ``rho`` [kg/m^3] and temperature [K]."""
    return properties(rho, temperature, ("p_pa",))[0]


def internal_energy(rho, temperature):
    """Specific internal energy [J/kg] (CoolProp's reference state)."""
    return properties(rho, temperature, ("u_j_kg",))[0]


def enthalpy(rho, temperature):
    """Specific enthalpy [J/kg] (CoolProp's reference state)."""
    return properties(rho, temperature, ("h_j_kg",))[0]


def entropy(rho, temperature):
    """Specific entropy [J/(kg K)] (CoolProp's reference state)."""
    return properties(rho, temperature, ("s_j_kg_k",))[0]


def sound_speed(rho, temperature):
    """Speed of sound [m/s]."""
    return properties(rho, temperature, ("sound_speed2_m2_s2",))[0] ** 0.5


def density(pressure_pa, temperature, iterations=6):
    """Density [kg/m^3] at a pressure [Pa] and temperature [K]: Newton's method on ``p(rho, T)``
    from the ideal-gas density, a fixed number of ``iterations`` so that it is one expression for
    CasADi symbols too (quadratic convergence: 6 reach round-off over 1-400 bar, 150-400 K)."""
    rho = pressure_pa / (GAS_CONSTANT_J_KG_K * temperature)
    for _ in range(iterations):
        p, dp_drho = properties(rho, temperature, ("p_pa", "dp_drho"))
        rho = rho - (p - pressure_pa) / dp_drho
    return rho
