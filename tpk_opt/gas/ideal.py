"""Ideal gas and isentropic orifice flow (the thesis's eqs. 5, 6, 9, 10).

Pure functions on floats, numpy arrays and CasADi symbols (see :mod:`tpk_opt.core.backend`).
"""
from tpk_opt.core import backend as bk

#: Regularisation of ``sqrt`` at zero pressure drop [-]. The subcritical flow function
#: behaves like ``sqrt(1 - beta)`` at ``beta -> 1``, whose slope is infinite, which no
#: integrator can follow where a large valve equalises the two volumes (the flow
#: becomes non-Lipschitz below the tolerance). For ``w = psi**2 < w0 = FLOW_SMOOTHING**2``
#: the root is replaced by the quadratic ``sqrt(w0) (w/w0) (3 - w/w0) / 2``, which
#: meets it with value and slope at ``w0`` and has slope ``1.5/sqrt(w0)`` at 0; above
#: ``w0`` the flow is the exact formula (at ``beta_cr`` ``w`` is 0.47 for air, so the
#: regimes meet exactly). ``w0 = 1e-8`` is a pressure difference of about 1e-8 relative.
FLOW_SMOOTHING = 1e-4


def critical_pressure_ratio(gamma):
    """Critical pressure ratio ``beta_cr = (2/(g+1))**(g/(g-1))`` [-].

    Parameters
    ----------
    gamma : float
        Ratio of specific heats [-], > 1.

    Returns
    -------
    float
        0.5283 for ``gamma = 1.4``.
    """
    return (2.0 / (gamma + 1.0)) ** (gamma / (gamma - 1.0))


def choked_flow_function(gamma):
    """Dimensionless flow function of a choked orifice [-].

    ``sqrt(g * (2/(g+1))**((g+1)/(g-1)))``; the mass flow is this times
    ``mu A P1 / sqrt(R T1)``.
    """
    return (gamma * (2.0 / (gamma + 1.0)) ** ((gamma + 1.0) / (gamma - 1.0))) ** 0.5


def flow_function(pressure_ratio, gamma):
    """Dimensionless orifice flow function ``psi(beta)`` [-], both regimes.

    ``psi = choked_flow_function(gamma)`` for ``beta <= beta_cr`` (supercritical),
    ``psi = sqrt(2g/(g-1) (beta**(2/g) - beta**((g+1)/g)))`` above it
    (subcritical), 0 at ``beta >= 1`` (no reverse flow). Continuous and once
    continuously differentiable at ``beta_cr`` (the subcritical formula has its
    maximum there).

    Parameters
    ----------
    pressure_ratio : float, array or CasADi symbol
        Downstream over upstream pressure ``beta = P2/P1`` [-], >= 0.
    gamma : float
        Ratio of specific heats [-].
    """
    beta = bk.fmin(bk.fmax(pressure_ratio, 0.0), 1.0)
    term = 2.0 * gamma / (gamma - 1.0) * (beta ** (2.0 / gamma) - beta ** ((gamma + 1.0) / gamma))
    subcritical = regularised_root(term)
    return bk.where(beta <= critical_pressure_ratio(gamma), choked_flow_function(gamma), subcritical)


def regularised_root(term):
    """``sqrt(max(term, 0))``, replaced below ``w0 = FLOW_SMOOTHING**2`` by the quadratic that meets
    it with value and slope at ``w0`` (see :data:`FLOW_SMOOTHING`) [-]."""
    term = bk.fmax(term, 0.0)
    w0 = FLOW_SMOOTHING ** 2
    small = FLOW_SMOOTHING * (term / w0) * (3.0 - term / w0) / 2.0
    return bk.where(term >= w0, bk.sqrt(bk.fmax(term, w0)), small)


def orifice_mass_flow(p_up, t_up, p_down, area, discharge_coefficient, gamma, gas_constant):
    """Mass flow of an ideal gas through an orifice [kg/s] (thesis eqs. 5 and 6).

    ``mdot = mu A P1 psi(P2/P1) / sqrt(R T1)``.

    Parameters
    ----------
    p_up : float, array or CasADi symbol
        Upstream (cylinder) pressure [Pa].
    t_up : float, array or CasADi symbol
        Upstream temperature [K].
    p_down : float, array or CasADi symbol
        Downstream (chamber) pressure [Pa].
    area : float, array or CasADi symbol
        Geometric flow area [m^2].
    discharge_coefficient : float or CasADi symbol
        Flow coefficient mu [-].
    gamma : float
        Ratio of specific heats [-].
    gas_constant : float
        Specific gas constant R [J/(kg K)].
    """
    psi = flow_function(p_down / p_up, gamma)
    return discharge_coefficient * area * p_up * psi / bk.sqrt(gas_constant * t_up)


def ideal_gas_pressure(mass, temperature, volume, gas_constant):
    """Pressure of an ideal gas ``P = m R T / V`` [Pa] (thesis eq. 9).

    Parameters
    ----------
    mass : float, array or CasADi symbol
        Gas mass [kg].
    temperature : float, array or CasADi symbol
        Temperature [K].
    volume : float, array or CasADi symbol
        Volume [m^3].
    gas_constant : float
        Specific gas constant R [J/(kg K)].
    """
    return mass * gas_constant * temperature / volume


def ideal_gas_mass(pressure, temperature, volume, gas_constant):
    """Mass of an ideal gas ``m = P V / (R T)`` [kg] (thesis eq. 11)."""
    return pressure * volume / (gas_constant * temperature)
