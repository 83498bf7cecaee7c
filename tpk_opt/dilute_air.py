"""Real-gas air at low density: a fitted residual Helmholtz energy, cheap enough for every RK4 stage.

The expansion chamber of a launcher holds air at a few tens of bar, where the
residual Helmholtz energy of the Lemmon et al. (2000) equation
(:mod:`tpk_opt.real_air`) is a short series in the reduced density::

    alphar(delta, tau) ~ sum_{k=1..K} delta^k sum_{j=0..J} c_kj T_j(x(tau))

(``T_j`` Chebyshev polynomials, ``x`` the reduced inverse temperature mapped onto
[-1, 1]). The coefficients are fitted once, by linear least squares, to the
exact equation's ``delta alphar_delta`` (the pressure) and ``tau alphar_tau``
(the energy) over the domain :data:`DENSITY_MAX_KG_M3`, :data:`TEMPERATURE_RANGE_K`;
the ideal part is the exact ``alpha0``. Every property is an exact derivative
of this ``alpha``, so the balances stay thermodynamically consistent.

Accuracy against the exact equation over the domain (``tests/test_dilute_air.py``):
pressure within 5e-6 relative, internal energy within 0.5 J/kg, ``c_v`` and
``(du/drho)_T`` within 1e-4 relative. The design path uses it only inside the
domain (:func:`inside`); outside it the exact equation is used.
"""
import functools

import casadi as ca
import numpy as np
from numpy.polynomial import chebyshev

from . import real_air

#: The fit's domain: density up to [kg/m^3] and temperature range [K].
DENSITY_MAX_KG_M3 = 40.0
TEMPERATURE_RANGE_K = (200.0, 450.0)
#: Powers of the reduced density and degree of the polynomial in the inverse temperature.
DENSITY_TERMS, TAU_DEGREE = 3, 6
#: Degree of the ideal-gas internal energy's polynomial in the temperature (within 2e-3 J/kg).
IDEAL_DEGREE = 7
_TAU_RANGE = (real_air.T_REDUCING_K / TEMPERATURE_RANGE_K[1], real_air.T_REDUCING_K / TEMPERATURE_RANGE_K[0])


def _scaled(value, bounds):
    """``value`` mapped from ``bounds`` onto [-1, 1], and the map's slope."""
    lo, hi = bounds
    return (2.0 * value - (lo + hi)) / (hi - lo), 2.0 / (hi - lo)


def _horner(coefs, x):
    """``sum_j coefs[j] x^j`` (Horner; floats, arrays or symbols)."""
    total = coefs[-1]
    for c in reversed(coefs[:-1]):
        total = total * x + c
    return total


def _derivative(coefs):
    """Power-basis coefficients of the derivative of ``sum_j coefs[j] x^j``."""
    return [j * c for j, c in enumerate(coefs)][1:]


def _exact_functions():
    d, t = ca.SX.sym("delta"), ca.SX.sym("tau")
    alpha0, alphar = real_air.reduced_helmholtz(d, t)
    # u0 = R T tau alpha0_tau = R T_j alpha0_tau
    u0 = real_air.GAS_CONSTANT_J_KG_K * real_air.T_REDUCING_K * ca.gradient(alpha0, t)
    return ca.Function("exact_parts", [d, t], [ca.gradient(alphar, d), ca.gradient(alphar, t), u0])


@functools.lru_cache(maxsize=1)
def coefficients():
    """The fit: ``(a, b, u0)`` with ``alphar = sum_kj a[k][j] delta^(k+1) x^j`` (``b[k][j] = (k+1)
    a[k][j]``, for ``delta alphar_delta``) and the ideal ``u0(T) = sum_j u0[j] xT^j`` (power bases of
    the mapped ``x(tau)`` and ``xT(T)``), least squares to the exact equation."""
    exact = _exact_functions()
    delta_max = DENSITY_MAX_KG_M3 / real_air.RHO_REDUCING_KG_M3
    dd, tt = (a.ravel() for a in np.meshgrid(np.linspace(0.0, delta_max, 30), np.linspace(*_TAU_RANGE, 30)))
    ar_d, ar_t, _ = (np.asarray(v).ravel() for v in exact.map(dd.size)(dd, tt))
    x, slope = _scaled(tt, _TAU_RANGE)
    eye = np.eye(TAU_DEGREE + 1)
    cheb = [chebyshev.chebval(x, e) for e in eye]
    cheb_t = [chebyshev.chebval(x, chebyshev.chebder(e)) * slope for e in eye]
    powers = range(1, DENSITY_TERMS + 1)
    # rows: the pressure's delta alphar_delta, then the energy's tau alphar_tau (both of order 1e-2)
    a = np.vstack([np.column_stack([k * dd ** k * c for k in powers for c in cheb]),
                   np.column_stack([dd ** k * tt * c for k in powers for c in cheb_t])])
    fit, *_ = np.linalg.lstsq(a, np.concatenate([dd * ar_d, tt * ar_t]), rcond=None)
    a_kj = [list(chebyshev.cheb2poly(row)) for row in fit.reshape(DENSITY_TERMS, TAU_DEGREE + 1)]
    temps = np.linspace(*TEMPERATURE_RANGE_K, 200)
    u0 = np.asarray(exact.map(temps.size)(0.0 * temps + 1e-3, real_air.T_REDUCING_K / temps)[2]).ravel()
    u0_fit = chebyshev.cheb2poly(chebyshev.chebfit(_scaled(temps, TEMPERATURE_RANGE_K)[0], u0, IDEAL_DEGREE))
    return a_kj, [[(k + 1) * c for c in row] for k, row in enumerate(a_kj)], list(u0_fit)


def properties(rho, temperature):
    """``(p, u, h, c_v, (du/drho)_T)`` [Pa, J/kg, J/kg, J/(kg K), J m^3/kg^2] of the fit (floats,
    arrays or CasADi symbols; valid inside the domain, see :func:`inside`).

    With ``z = delta alphar_delta``: ``p = rho R T (1 + z)``, ``u = u0(T) + R T_j alphar_tau``,
    ``c_v = u0'(T) - R tau^2 alphar_tautau``, ``(du/drho)_T = R T_j z_tau / rho``.
    """
    a_kj, b_kj, u0 = coefficients()
    r, t_j = real_air.GAS_CONSTANT_J_KG_K, real_air.T_REDUCING_K
    delta, tau = rho / real_air.RHO_REDUCING_KG_M3, t_j / temperature
    x, slope = _scaled(tau, _TAU_RANGE)
    powers = [delta]
    while len(powers) < DENSITY_TERMS:
        powers.append(powers[-1] * delta)
    # the polynomials in x of alphar and of z, their coefficients summed over the density powers
    alphar_x = [sum(row[j] * dk for row, dk in zip(a_kj, powers)) for j in range(TAU_DEGREE + 1)]
    z_x = [sum(row[j] * dk for row, dk in zip(b_kj, powers)) for j in range(TAU_DEGREE + 1)]
    z = _horner(z_x, x)
    z_tau = slope * _horner(_derivative(z_x), x)
    alphar_tau = slope * _horner(_derivative(alphar_x), x)
    alphar_tautau = slope * slope * _horner(_derivative(_derivative(alphar_x)), x)
    xt, slope_t = _scaled(temperature, TEMPERATURE_RANGE_K)
    p = rho * r * temperature * (1.0 + z)
    u = _horner(u0, xt) + r * t_j * alphar_tau
    cv = slope_t * _horner(_derivative(u0), xt) - r * tau * tau * alphar_tautau
    return p, u, u + p / rho, cv, r * t_j * z_tau / rho


def inside(rho, temperature):
    """1 where ``(rho, T)`` lies in the fit's domain, else 0 (expression or array)."""
    lo, hi = TEMPERATURE_RANGE_K
    return (rho <= DENSITY_MAX_KG_M3) * (temperature >= lo) * (temperature <= hi)
