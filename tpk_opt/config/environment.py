"""Sea environment: depth <-> outboard pressure (hydrostatics).

``P_out = P_atm + rho g0 h``. Pure functions on floats and arrays.
"""
import numpy as np

#: Standard gravity [m/s^2] (also the unit of overload, 1 g).
STANDARD_GRAVITY = 9.80665
#: Pascals per bar [Pa/bar].
PA_PER_BAR = 1.0e5


def depth_to_pressure_bar(depth_m: "float | np.ndarray", water_density_kg_m3: float = 1025.0,
                          surface_pressure_bar: float = 1.01325) -> "float | np.ndarray":
    """Outboard absolute pressure at a depth [bar].

    Parameters
    ----------
    depth_m : float or array
        Depth below the surface [m], >= 0.
    water_density_kg_m3 : float
        Sea-water density [kg/m^3]; 1025 for typical sea water.
    surface_pressure_bar : float
        Pressure at the surface [bar]; 1.01325 standard atmosphere.

    Returns
    -------
    float or array
        Absolute pressure [bar]. 100 m in 1025 kg/m^3 sea water: 11.065 bar.
    """
    return surface_pressure_bar + water_density_kg_m3 * STANDARD_GRAVITY * np.asarray(depth_m, float)[()] / PA_PER_BAR


def pressure_to_depth_m(pressure_bar: "float | np.ndarray", water_density_kg_m3: float = 1025.0,
                        surface_pressure_bar: float = 1.01325) -> "float | np.ndarray":
    """Depth at which the outboard absolute pressure is ``pressure_bar`` [m].

    The inverse of :func:`depth_to_pressure_bar`; negative for pressures below
    the surface pressure (a depth the carrier cannot have).
    """
    p = np.asarray(pressure_bar, float)[()]
    return (p - surface_pressure_bar) * PA_PER_BAR / (water_density_kg_m3 * STANDARD_GRAVITY)
