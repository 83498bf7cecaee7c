"""The launcher's geometry: what the launch model's equations are built from.

A :class:`Geometry` is the part of a :class:`~tpk_opt.config.params.Launcher` that fixes the
model's CasADi functions (sizes, the gas and the wall heat transfer); it is the key of the model,
the design path and the compiled cache. Every other value is a parameter of those functions.
"""
import dataclasses
import math
from dataclasses import dataclass

from tpk_opt.gas.thermo import GasChoice

#: Launcher fields that fix the model's equations: the key of its CasADi functions and compiled cache.
GEOMETRY_FIELDS = ("caliber_m", "cylinder_volume_m3", "chamber_volume_m3", "valve_area_max_mm2", "gamma",
                   "gas_constant_j_kg_k", "equation_of_state", "wall_heat_transfer_w_m2_k", "cylinder_wall_area_m2",
                   "chamber_wall_area_m2")


@dataclass(frozen=True)
class Geometry:
    """What the launch model's equations are built from (the rest are parameters of its functions).

    Attributes
    ----------
    caliber_m, cylinder_volume_m3, chamber_volume_m3, valve_area_max_mm2, gamma, gas_constant_j_kg_k
        As in :class:`~tpk_opt.config.params.Launcher` ([m], [m^3], [m^3], [mm^2], [-], [J/(kg K)]).
    equation_of_state, wall_heat_transfer_w_m2_k, cylinder_wall_area_m2, chamber_wall_area_m2
        As in :class:`~tpk_opt.config.params.Launcher` ([-], [W/(m^2 K)], [m^2], [m^2]).
    """

    caliber_m: float
    cylinder_volume_m3: float
    chamber_volume_m3: float
    valve_area_max_mm2: float
    gamma: float
    gas_constant_j_kg_k: float
    equation_of_state: str = "ideal"
    wall_heat_transfer_w_m2_k: float = 0.0
    cylinder_wall_area_m2: float = 0.0
    chamber_wall_area_m2: float = 0.0
    #: The main valve opens in finite time somewhere in the launcher's box (its opening time, its
    #: tolerance or its standard deviation > 0): the design path then splits its RK4 steps at the
    #: ramp's corner (:func:`tpk_opt.designpath.graph.ramp_corner`).
    opening_ramp: bool = False
    #: A holdback somewhere in the launcher's box (its release force, its tolerance or its standard
    #: deviation > 0): the design path then splits the RK4 step in which the latch lets go at the
    #: release (:func:`tpk_opt.designpath.discretisation.rk4_hold_step`).
    holdback: bool = False

    @property
    def gas(self):
        """The :class:`~tpk_opt.gas.thermo.GasChoice` of this geometry: the air and how it is computed."""
        return GasChoice(self.equation_of_state, self.gamma, self.gas_constant_j_kg_k,
                         self.wall_heat_transfer_w_m2_k == 0.0)

    @property
    def piston_area_m2(self):
        """Piston (caliber) area F_p = pi d^2 / 4 [m^2]."""
        return math.pi * self.caliber_m ** 2 / 4.0

    @property
    def valve_area_max_m2(self):
        """Full-open valve area A_max [m^2]."""
        return self.valve_area_max_mm2 * 1e-6

    @property
    def cv(self):
        """Specific heat at constant volume c_v = R/(g-1) [J/(kg K)]."""
        return self.gas_constant_j_kg_k / (self.gamma - 1.0)

    @property
    def cp(self):
        """Specific heat at constant pressure c_p = g c_v [J/(kg K)]."""
        return self.gamma * self.cv

    def to_dict(self) -> dict:
        """The fields as a JSON-ready dict."""
        return dataclasses.asdict(self)
