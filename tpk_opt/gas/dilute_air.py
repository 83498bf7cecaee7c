"""Real-gas air at low density: a fitted residual Helmholtz energy, cheap enough for every RK4 stage.

The expansion chamber of a launcher holds air at a few tens of bar, where the
residual Helmholtz energy of the Lemmon et al. (2000) equation
(:mod:`tpk_opt.gas.real_air`) is a short series in the reduced density::

    alphar(delta, tau) ~ sum_{k=1..3} delta^k sum_j c_kj T_j(x(tau))

(``T_j`` Chebyshev polynomials, ``x`` the reduced inverse temperature mapped onto
[-1, 1]; degrees 6, 4 and 2 for ``k`` = 1, 2, 3). The coefficients are fitted once, by linear least squares, to the
exact equation's ``delta alphar_delta`` (the pressure) and ``tau alphar_tau``
(the energy) over the domain :data:`DENSITY_MAX_KG_M3`, :data:`TEMPERATURE_RANGE_K`;
the ideal gas's ``u0(T)`` is a polynomial fit of the exact ``alpha0`` (within 0.03 J/kg).
Every property is an exact derivative of these, so the balances stay thermodynamically
consistent.

Accuracy against the exact equation over the domain (``tests/gas/test_design_series.py``):
pressure within 5e-6 relative, internal energy within 0.5 J/kg, ``c_v`` within 1e-4
relative, ``(du/drho)_T`` within 0.05 J m^3/kg^2 (of about 200). The design path uses it only inside the
domain (:func:`inside`); outside it the exact equation is used.
"""
import functools

import casadi as ca
import numpy as np
from numpy.polynomial import chebyshev

from tpk_opt.gas import real_air

#: The fit's domain: density up to [kg/m^3] and temperature range [K].
DENSITY_MAX_KG_M3 = 40.0
TEMPERATURE_RANGE_K = (200.0, 450.0)
#: Degree of the polynomial in the inverse temperature of each power of the reduced density.
TAU_DEGREES = (6, 4, 2)
#: Degree of the ideal-gas internal energy's polynomial in the temperature (within 0.03 J/kg).
IDEAL_DEGREE = 6
_TAU_RANGE = (real_air.T_REDUCING_K / TEMPERATURE_RANGE_K[1], real_air.T_REDUCING_K / TEMPERATURE_RANGE_K[0])


def _scaled(value, bounds):
    """``value`` mapped from ``bounds`` onto [-1, 1], and the map's slope."""
    lo, hi = bounds
    return (2.0 * value - (lo + hi)) / (hi - lo), 2.0 / (hi - lo)


def horner(coefs, x):
    """``(P, P', P'')`` of ``P(x) = sum_j coefs[j] x^j`` (Horner's scheme with its derivatives;
    floats, arrays or symbols; at least two coefficients)."""
    p, dp, half_ddp = coefs[-1] * x + coefs[-2], coefs[-1], 0.0 * x
    for c in reversed(coefs[:-2]):
        half_ddp = half_ddp * x + dp
        dp = dp * x + p
        p = p * x + c
    return p, dp, 2.0 * half_ddp


def _exact_functions():
    d, t = ca.SX.sym("delta"), ca.SX.sym("tau")
    alpha0, alphar = real_air.reduced_helmholtz(d, t)
    # u0 = R T tau alpha0_tau = R T_j alpha0_tau
    u0 = real_air.GAS_CONSTANT_J_KG_K * real_air.T_REDUCING_K * ca.gradient(alpha0, t)
    return ca.Function("exact_parts", [d, t], [ca.gradient(alphar, d), ca.gradient(alphar, t), u0])


@functools.lru_cache(maxsize=1)
def coefficients():
    """The fit: ``(a, u0)`` with ``alphar = sum_k delta^(k+1) sum_j a[k][j] x^j`` and the ideal
    ``u0(T) = sum_j u0[j] xT^j`` (power bases of ``x(tau)`` and ``xT(T)`` mapped onto [-1, 1]),
    least squares to the exact equation."""
    exact = _exact_functions()
    delta_max = DENSITY_MAX_KG_M3 / real_air.RHO_REDUCING_KG_M3
    dd, tt = (a.ravel() for a in np.meshgrid(np.linspace(0.0, delta_max, 30), np.linspace(*_TAU_RANGE, 30)))
    ar_d, ar_t, _ = (np.asarray(v).ravel() for v in exact.map(dd.size)(dd, tt))
    x, slope = _scaled(tt, _TAU_RANGE)
    pressure_cols, energy_cols = [], []
    for k, degree in enumerate(TAU_DEGREES, start=1):
        for e in np.eye(degree + 1):
            pressure_cols.append(k * dd ** k * chebyshev.chebval(x, e))
            energy_cols.append(dd ** k * tt * chebyshev.chebval(x, chebyshev.chebder(e)) * slope)
    # rows: the pressure's delta alphar_delta, then the energy's tau alphar_tau (both of order 1e-2)
    a = np.vstack([np.column_stack(pressure_cols), np.column_stack(energy_cols)])
    fit, *_ = np.linalg.lstsq(a, np.concatenate([dd * ar_d, tt * ar_t]), rcond=None)
    split = np.cumsum([d + 1 for d in TAU_DEGREES])[:-1]
    a_kj = [[float(v) for v in chebyshev.cheb2poly(part)] for part in np.split(fit, split)]
    temps = np.linspace(*TEMPERATURE_RANGE_K, 200)
    u0 = np.asarray(exact.map(temps.size)(0.0 * temps + 1e-3, real_air.T_REDUCING_K / temps)[2]).ravel()
    u0_fit = chebyshev.cheb2poly(chebyshev.chebfit(_scaled(temps, TEMPERATURE_RANGE_K)[0], u0, IDEAL_DEGREE))
    return a_kj, [float(v) for v in u0_fit]


def properties(rho, temperature):
    """``(p, u, h, c_v, (du/drho)_T)`` [Pa, J/kg, J/kg, J/(kg K), J m^3/kg^2] of the fit (floats,
    arrays or CasADi symbols; valid inside the domain, see :func:`inside`).

    With ``z = delta alphar_delta``: ``p = rho R T (1 + z)``, ``u = u0(T) + R T_j alphar_tau``,
    ``c_v = u0'(T) - R tau^2 alphar_tautau``, ``(du/drho)_T = R T_j z_tau / rho``.
    """
    a_kj, u0 = coefficients()
    r, t_j = real_air.GAS_CONSTANT_J_KG_K, real_air.T_REDUCING_K
    delta, tau = rho / real_air.RHO_REDUCING_KG_M3, t_j / temperature
    x, slope = _scaled(tau, _TAU_RANGE)
    (p1, d1, dd1), (p2, d2, dd2), (p3, d3, dd3) = (horner(a, x) for a in a_kj)
    z = delta * (p1 + delta * (2.0 * p2 + delta * 3.0 * p3))
    z_tau = slope * delta * (d1 + delta * (2.0 * d2 + delta * 3.0 * d3))
    alphar_tau = slope * delta * (d1 + delta * (d2 + delta * d3))
    alphar_tautau = slope * slope * delta * (dd1 + delta * (dd2 + delta * dd3))
    xt, slope_t = _scaled(temperature, TEMPERATURE_RANGE_K)
    u_ideal, du_ideal, _ = horner(u0, xt)
    p = rho * r * temperature * (1.0 + z)
    u = u_ideal + r * t_j * alphar_tau
    cv = slope_t * du_ideal - r * tau * tau * alphar_tautau
    return p, u, u + p / rho, cv, r * t_j * z_tau / rho


def inside(rho, temperature):
    """1 where ``(rho, T)`` lies in the fit's domain, else 0 (expression or array)."""
    lo, hi = TEMPERATURE_RANGE_K
    return (rho <= DENSITY_MAX_KG_M3) * (temperature >= lo) * (temperature <= hi)
