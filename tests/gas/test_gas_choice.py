"""The gas choice: the one object the model, the design path and sizing ask which air to compute."""
import dataclasses

import casadi as ca

from tpk_opt import Launcher
from tpk_opt.gas.thermo import IdealGas, RealAir


def test_the_defaults_are_the_ideal_gas_on_flat_sx_graphs():
    gas = Launcher.default().geometry.gas
    assert (gas.equation_of_state, gas.real_gas, gas.adiabatic, gas.on_series) == ("ideal", False, True, False)
    assert isinstance(gas.model(), IdealGas) and gas.model().gamma == Launcher.default().gamma
    assert gas.symbol_type() is ca.SX and gas.symbol_type(series=True, compiled=True) is ca.SX


def test_real_air_is_on_the_series_only_when_adiabatic():
    real = dataclasses.replace(Launcher.default(), equation_of_state="real-air")
    assert real.gas.on_series and isinstance(real.gas.model(), RealAir)
    # the exact equation is called per RK4 stage (MX); the series is a flat SX graph but when compiled
    assert real.gas.symbol_type() is ca.MX
    assert real.gas.symbol_type(series=True) is ca.SX and real.gas.symbol_type(series=True, compiled=True) is ca.MX
    heated = dataclasses.replace(real, wall_heat_transfer_w_m2_k=50.0, cylinder_wall_area_m2=0.5,
                                 chamber_wall_area_m2=0.2)
    assert heated.gas.real_gas and not heated.gas.adiabatic and not heated.gas.on_series


def test_a_sized_geometry_with_symbolic_volumes_asks_the_same_choice():
    """Sizing builds the launch with its volumes CasADi symbols on a real Geometry (no stand-in)."""
    geometry = Launcher.default().geometry
    sized = dataclasses.replace(geometry, cylinder_volume_m3=ca.SX.sym("v1"), chamber_volume_m3=ca.SX.sym("v2"))
    assert sized.gas == geometry.gas
