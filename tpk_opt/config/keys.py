"""The configuration's keys: TOML sections, value kinds and plausible ranges, and flattening.

Pure data and two helpers used by :class:`tpk_opt.config.params.Launcher`: which keys each TOML
section holds (the field names, units in the names), which must be positive, whole numbers or
strings, the range a value must lie in, and the mapping of ``{section: {key: value}}`` onto
field names with one-line errors for unknown sections and keys.
"""
import difflib
import math
from typing import Any, NamedTuple

from tpk_opt.config.environment import PA_PER_BAR
from tpk_opt.core.errors import ConfigError

#: The launcher values with a tolerance (``[tolerances]``) and a law (``[uncertainty]``).
UNCERTAIN_KEYS = ("air_temperature_k", "cylinder_pressure_bar", "vehicle_mass_kg", "discharge_coefficient",
                  "friction_force_n", "opening_time_s", "release_force_n")
#: TOML section -> keys, in the order they are written.
SECTIONS = {
    "launcher": (
        "caliber_m", "vehicle_mass_kg", "cylinder_volume_m3", "cylinder_pressure_bar",
        "chamber_volume_m3", "stroke_m", "valve_area_max_mm2", "air_temperature_k",
        "discharge_coefficient", "friction_force_n", "wall_heat_transfer_w_m2_k", "cylinder_wall_area_m2",
        "chamber_wall_area_m2", "release_force_n",
    ),
    "gas": ("equation_of_state", "gamma", "gas_constant_j_kg_k"),
    "mission": ("target_speed_mps", "max_overload_g"),
    "sea": ("water_density_kg_m3", "surface_pressure_bar"),
    "valve": ("characteristic", "closing_angle_deg", "opening_time_s"),
    "motor": ("step_angle_deg", "microsteps", "gear_ratio"),
    "tolerances": UNCERTAIN_KEYS + ("motor_steps",),
    "uncertainty": UNCERTAIN_KEYS,
}
#: Keys added after tables were first written, with the value their absence means (a table's
#: ``meta.config`` without them was built with that value; at that value a table does not record
#: them, and the tolerance box and Monte Carlo leave them out): ``(section, key) -> value``.
ADDED_KEYS = {("valve", "opening_time_s"): 0.0, ("tolerances", "opening_time_s"): 0.0,
              ("uncertainty", "opening_time_s"): 0.0, ("launcher", "release_force_n"): 0.0,
              ("tolerances", "release_force_n"): 0.0, ("uncertainty", "release_force_n"): 0.0}
#: Sections whose keys repeat other sections' names: field = prefix + key.
SECTION_PREFIX = {"tolerances": "tolerance_", "uncertainty": "uncertainty_"}
#: The launcher values among :data:`ADDED_KEYS` (not a tolerance or a law) -> the value their absence means.
ADDED_VALUES = {key: value for (sec, key), value in ADDED_KEYS.items() if sec not in SECTION_PREFIX}

POSITIVE_KEYS = {
    "caliber_m", "vehicle_mass_kg", "cylinder_volume_m3", "cylinder_pressure_bar",
    "chamber_volume_m3", "stroke_m", "valve_area_max_mm2", "air_temperature_k",
    "discharge_coefficient", "gas_constant_j_kg_k", "target_speed_mps", "max_overload_g",
    "water_density_kg_m3", "surface_pressure_bar", "closing_angle_deg", "step_angle_deg",
    "microsteps", "gear_ratio",
}
STRING_KEYS = {"characteristic", "equation_of_state"}
#: The equations of state of ``[gas] equation_of_state``: the seed's ideal gas (``gamma`` and
#: ``gas_constant_j_kg_k``) or real-gas air (Lemmon et al. 2000, :mod:`tpk_opt.gas.real_air`).
EQUATIONS_OF_STATE = ("ideal", "real-air")
#: Plausible ranges ``(low, high)`` of the physical keys, wide enough for any launcher of
#: the field; a value outside is a typo or a unit error, refused with the key named.
PLAUSIBLE_RANGES = {
    "caliber_m": (0.0, 5.0), "vehicle_mass_kg": (0.0, 1e5), "cylinder_volume_m3": (0.0, 2.0),
    "cylinder_pressure_bar": (0.0, 2000.0), "chamber_volume_m3": (0.0, 2.0), "stroke_m": (0.0, 100.0),
    "valve_area_max_mm2": (0.01, 1e6), "air_temperature_k": (100.0, 1000.0), "gas_constant_j_kg_k": (0.0, 1e4),
    "gamma": (0.0, 2.0), "target_speed_mps": (0.0, 1000.0), "max_overload_g": (0.0, 1e4),
    "water_density_kg_m3": (500.0, 2000.0), "surface_pressure_bar": (0.0, 10.0), "step_angle_deg": (0.0, 90.0),
    "microsteps": (0.0, 1024.0), "gear_ratio": (0.0, 1e4), "tolerance_motor_steps": (-1.0, 1000.0),
    "friction_force_n": (-1.0, 1e8), "wall_heat_transfer_w_m2_k": (-1.0, 1e5), "cylinder_wall_area_m2": (-1.0, 1e4),
    "chamber_wall_area_m2": (-1.0, 1e4), "opening_time_s": (-1.0, 1.0), "release_force_n": (-1.0, 1e8),
}
#: The unit a value outside its plausible range was likely given in: ``key -> {"small" | "large": unit}``
#: (a valve area in m2 is far too small for mm2, a volume in litres far too large for m3).
UNIT_SLIPS = {
    "valve_area_max_mm2": {"small": "m2"}, "cylinder_volume_m3": {"large": "litres"},
    "chamber_volume_m3": {"large": "litres"}, "caliber_m": {"large": "millimetres"},
    "stroke_m": {"large": "millimetres"}, "vehicle_mass_kg": {"large": "grams"},
    "air_temperature_k": {"small": "degrees Celsius"}, "cylinder_pressure_bar": {"large": "Pa or psi"},
    "surface_pressure_bar": {"large": "Pa"}, "water_density_kg_m3": {"small": "g/cm3"},
}
#: The unit of a key by the end of its name (units in the names), for messages.
_UNIT_SUFFIXES = (("_w_m2_k", "W/(m2 K)"), ("_j_kg_k", "J/(kg K)"), ("_kg_m3", "kg/m3"), ("_mm2", "mm2"),
                  ("_m2", "m2"), ("_m3", "m3"), ("_mps", "m/s"), ("_bar", "bar"), ("_deg", "deg"),
                  ("_kg", "kg"), ("_m", "m"), ("_k", "K"), ("_n", "N"), ("_s", "s"), ("_g", "g"))


def shown(value: float, digits: int | None = None) -> str:
    """A number for a message: as written (``repr``, or ``digits`` significant digits), but three
    significant digits for a magnitude below 1e-3, where more only show noise (``5.24e-08``, not
    ``5.2443651e-08``)."""
    x = float(value)
    if x != 0 and abs(x) < 1e-3 and math.isfinite(x):
        return f"{x:.3g}"
    return repr(value) if digits is None else f"{x:.{digits}g}"


def key_unit(name: str) -> str:
    """The unit of a configuration field by its name (``"mm2"`` for ``valve_area_max_mm2``; ``""`` for a
    dimensionless key)."""
    if name.endswith("_steps") or name in ("microsteps", "gear_ratio", "gamma"):
        return ""
    return next((unit for suffix, unit in _UNIT_SUFFIXES if name.endswith(suffix)), "")


def implausible(name: str, value: float) -> str | None:
    """The one-line complaint about a value outside its key's plausible range, or ``None`` inside it:
    the range in the key's unit and, where the value is far off the way a unit slip puts it, the unit
    it was likely given in."""
    low, high = PLAUSIBLE_RANGES.get(name, (-math.inf, math.inf))
    if low < value <= high:
        return None
    unit = key_unit(name)
    shown = f"[0, {high:g}]" if name in NON_NEGATIVE_KEYS and low < 0 else f"({low:g}, {high:g}]"
    text = f"outside the plausible range {shown}" + (f" {unit}" if unit else "")
    side = "small" if value <= low else "large"
    slip = UNIT_SLIPS.get(name, {}).get(side)
    return text + (f": implausibly {side} for {unit} (did you give {slip}?)" if slip else "")


NON_NEGATIVE_KEYS = {SECTION_PREFIX[s] + k for s in ("tolerances", "uncertainty") for k in SECTIONS[s]} | {
    "friction_force_n", "wall_heat_transfer_w_m2_k", "cylinder_wall_area_m2", "chamber_wall_area_m2", "opening_time_s",
    "release_force_n"}
WHOLE_KEYS = {"microsteps", "tolerance_motor_steps"}


def without_unset_added_keys(sections: dict[str, dict[str, Any]]) -> dict[str, dict[str, Any]]:
    """A ``{section: {key: value}}`` mapping without the :data:`ADDED_KEYS` at the value their absence
    means (what a table records: a seed-model table stays as it was written before them)."""
    return {sec: {k: v for k, v in body.items() if ADDED_KEYS.get((sec, k), object()) != v}
            for sec, body in sections.items()}


def qualified_key(name: str) -> str:
    for sec, keys in SECTIONS.items():
        prefix = SECTION_PREFIX.get(sec, "")
        if name.startswith(prefix) and name[len(prefix):] in keys:
            return f"{sec}.{name[len(prefix):]}"
    return name


def flatten_sections(data: dict[str, Any], source: str) -> dict[str, Any]:
    flat = {}
    for sec, body in data.items():
        if sec not in SECTIONS:
            hint = difflib.get_close_matches(sec, [*SECTIONS, "table"], n=1)  # [table]: config.table_section
            raise ConfigError(f"{source}: unknown section [{sec}]"
                              + (f" (did you mean [{hint[0]}]?)" if hint else ""))
        if not isinstance(body, dict):
            raise ConfigError(f"{source}: [{sec}] must be a table of keys, got {body!r}")
        for key, value in body.items():
            if key not in SECTIONS[sec]:
                hint = difflib.get_close_matches(key, SECTIONS[sec], n=1)
                raise ConfigError(f"{source}: unknown key {sec}.{key}"
                                  + (f" (did you mean {sec}.{hint[0]}?)" if hint else ""))
            flat[SECTION_PREFIX.get(sec, "") + key] = value
    return flat


class UserParameter(NamedTuple):
    """A launch parameter's SI name in the model's parameter vector
    (:data:`tpk_opt.model.dynamics.PARAMETERS`; ``None`` for the stroke, no entry of it) and the
    factor from its configuration unit to SI."""

    si_name: str | None
    to_si: float


#: The launch parameters in configuration units (their key) -> :class:`UserParameter`: the one
#: bridge between a key and the model's SI vocabulary.
USER_PARAMETERS = {
    "pressure_bar": UserParameter("pressure_out_pa", PA_PER_BAR),
    "area_mm2": UserParameter("area_m2", 1e-6),
    "discharge_coefficient": UserParameter("discharge_coefficient", 1.0),
    "vehicle_mass_kg": UserParameter("vehicle_mass_kg", 1.0),
    "air_temperature_k": UserParameter("air_temperature_k", 1.0),
    "cylinder_pressure_bar": UserParameter("cylinder_pressure_pa", PA_PER_BAR),
    "friction_force_n": UserParameter("friction_force_n", 1.0),
    "valve_area_max_mm2": UserParameter("valve_area_max_m2", 1e-6),
    "opening_time_s": UserParameter("opening_time_s", 1.0),
    "release_force_n": UserParameter("release_force_n", 1.0),
    "stroke_m": UserParameter(None, 1.0),
}
