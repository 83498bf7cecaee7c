"""The gas of a launcher: its equation of state and its valve flow, one interface for every variant.

``[gas] equation_of_state`` selects the model the launch balances are written
with (:mod:`tpk_opt.model.dynamics` uses only this interface):

* ``"ideal"`` -- the seed's ideal gas of constant ``gamma`` and ``R``
  (:mod:`tpk_opt.gas.ideal`): ``p = rho R T``, ``u = c_v T``, the ideal orifice;
* ``"real-air"`` -- real-gas air (:mod:`tpk_opt.gas.real_air`, Lemmon et al. 2000)
  with the real-gas isentropic nozzle (:mod:`tpk_opt.gas.real_nozzle`).

Every method takes floats, numpy arrays or CasADi symbols, with states
``rho`` [kg/m^3] and ``T`` [K].
"""
import functools
from dataclasses import dataclass

import casadi as ca

from tpk_opt.core import backend as bk
from tpk_opt.gas import ideal as gas
from tpk_opt.gas import real_air, real_nozzle


class IdealGas:
    """The seed's ideal gas of constant specific heats."""

    name = "ideal"

    def __init__(self, gamma, gas_constant_j_kg_k):
        self.gamma, self.r = float(gamma), float(gas_constant_j_kg_k)
        self.cv = self.r / (self.gamma - 1.0)

    def pressure(self, rho, temperature):
        """Pressure [Pa] (thesis eq. 9 per unit volume)."""
        return gas.ideal_gas_pressure(rho, temperature, 1.0, self.r)

    def density(self, pressure, temperature):
        """Density [kg/m^3] at a pressure [Pa] and temperature [K]."""
        return gas.ideal_gas_mass(pressure, temperature, 1.0, self.r)

    def properties(self, rho, temperature):
        """``(p, u, h, c_v, (du/drho)_T)`` [Pa, J/kg, J/kg, J/(kg K), J m^3/kg^2]."""
        u = self.cv * temperature
        return self.pressure(rho, temperature), u, u + self.r * temperature, self.cv, 0.0 * rho

    def entropy(self, rho, temperature):
        """Specific entropy [J/(kg K)] relative to 1 kg/m^3 and 1 K: ``c_v ln T - R ln rho``."""
        return self.cv * bk.log(temperature) - self.r * bk.log(rho)

    def mass_flux(self, rho0, t0, p_down):
        """Orifice mass flux per unit flow area [kg/(m^2 s)] from the stagnation state
        ``(rho0, T0)`` to ``p_down`` [Pa] (thesis eqs. 5 and 6)."""
        return gas.orifice_mass_flow(self.pressure(rho0, t0), t0, p_down, 1.0, 1.0, self.gamma, self.r)


class RealAir:
    """Real-gas air (Lemmon et al. 2000) and its isentropic nozzle."""

    name = "real-air"

    def pressure(self, rho, temperature):
        """Pressure [Pa]."""
        return real_air.pressure(rho, temperature)

    def density(self, pressure, temperature):
        """Density [kg/m^3] at a pressure [Pa] and temperature [K] (Newton on the equation)."""
        return real_air.density(pressure, temperature)

    def properties(self, rho, temperature):
        """``(p, u, h, c_v, (du/drho)_T)`` [Pa, J/kg, J/kg, J/(kg K), J m^3/kg^2]."""
        return tuple(real_air.properties(rho, temperature, ("p_pa", "u_j_kg", "h_j_kg", "cv_j_kg_k", "du_drho")))

    def entropy(self, rho, temperature):
        """Specific entropy [J/(kg K)] (CoolProp's reference state)."""
        return real_air.entropy(rho, temperature)

    def mass_flux(self, rho0, t0, p_down):
        """Isentropic-nozzle mass flux [kg/(m^2 s)] from the stagnation state ``(rho0, T0)``."""
        return real_nozzle.mass_flux(rho0, t0, p_down)


@functools.lru_cache(maxsize=16)
def _model(equation_of_state, gamma, gas_constant_j_kg_k):
    if equation_of_state == "real-air":
        return RealAir()
    return IdealGas(gamma, gas_constant_j_kg_k)


@dataclass(frozen=True)
class GasChoice:
    """Which air a launcher holds and how each part of tpk_opt computes it: the one object the
    model, the design path and sizing ask (a :class:`~tpk_opt.config.params.Geometry`'s ``gas``).

    Attributes
    ----------
    equation_of_state : {"ideal", "real-air"}
        ``[gas] equation_of_state``.
    gamma, gas_constant_j_kg_k : float
        The ideal gas's constants ([-], [J/(kg K)]; unused by real-gas air).
    adiabatic : bool
        No wall heat transfer (``wall_heat_transfer_w_m2_k == 0``).
    """

    equation_of_state: str
    gamma: float
    gas_constant_j_kg_k: float
    adiabatic: bool

    @property
    def real_gas(self):
        """True for real-gas air."""
        return self.equation_of_state == "real-air"

    @property
    def on_series(self):
        """True when the design path integrates on the isentrope series (real-gas air in an
        adiabatic launcher: the cylinder's states stay on the charge's isentrope)."""
        return self.real_gas and self.adiabatic

    def model(self):
        """The equation of state and valve flow: an :class:`IdealGas` or :class:`RealAir`."""
        return _model(self.equation_of_state, self.gamma, self.gas_constant_j_kg_k)

    def symbol_type(self, series=False, compiled=False):
        """The CasADi symbol type of the design path's graphs: ``casadi.SX`` for the ideal gas and, in
        the virtual machine, the isentrope series (one flat graph); ``casadi.MX`` for the exact
        real-gas air, whose right-hand side (an equation of state and an isentropic nozzle, thousands
        of operations) is called as one function per RK4 stage instead of being copied into the
        graph 128 times, and for the series when ``compiled`` (their flat graph of 200,000 operations
        takes a C compiler minutes and gigabytes; called per stage, seconds)."""
        return ca.MX if self.real_gas and (compiled or not series) else ca.SX


def stored_air_kg(geometry, cylinder_pressure_pa, air_temperature_k, cylinder_volume_m3):
    """The air a charged cylinder holds, ``rho(P10, T0) V1`` [kg] (numbers or CasADi symbols)."""
    return geometry.gas.model().density(cylinder_pressure_pa, air_temperature_k) * cylinder_volume_m3
