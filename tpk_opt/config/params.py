"""The launcher configuration: a frozen, validated dataclass and its TOML form.

Field names are the TOML keys (units in the names); each section of the TOML
file (``[launcher]``, ``[gas]``, ``[mission]``, ``[sea]``, ...) lists its keys in
:data:`SECTIONS`. Derived SI quantities are properties (``cylinder_pressure_pa``).
"""
from __future__ import annotations

import dataclasses
import json
import math
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from tpk_opt.config.environment import PA_PER_BAR
from tpk_opt.config.geometry import GEOMETRY_FIELDS, Geometry
from tpk_opt.config.keys import (
    EQUATIONS_OF_STATE,
    NON_NEGATIVE_KEYS,
    POSITIVE_KEYS,
    SECTION_PREFIX,
    SECTIONS,
    STRING_KEYS,
    WHOLE_KEYS,
    flatten_sections,
    implausible,
    qualified_key,
    shown,
)
from tpk_opt.config.table_section import table_section
from tpk_opt.config.valve import motor_of, read_characteristic_csv, valve_of
from tpk_opt.core.errors import ConfigError

if TYPE_CHECKING:
    import numpy as np

    from tpk_opt.config.valve import StepperMotor, Valve

#: The package's data files (embedded defaults, the thesis's Table 1).
DATA_DIR = Path(__file__).resolve().parents[1] / "data"
@dataclass(frozen=True)
class Launcher:
    """Every parameter of the launcher model (validated on construction).

    Attributes
    ----------
    caliber_m : float
        Caliber = piston diameter d [m].
    vehicle_mass_kg : float
        Mass of the launched vehicle m [kg].
    cylinder_volume_m3 : float
        High-pressure cylinder volume V1 [m^3].
    cylinder_pressure_bar : float
        Cylinder charge pressure P10 [bar] (absolute).
    chamber_volume_m3 : float
        Initial expansion-chamber volume V20 [m^3].
    stroke_m : float
        Travel of the vehicle until it leaves the tube L [m] (calibrated).
    valve_area_max_mm2 : float
        Geometric flow area of the fully open ball valve A_max [mm^2] (calibrated).
    air_temperature_k : float
        Initial air temperature T0 in cylinder and chamber [K].
    discharge_coefficient : float
        Valve flow coefficient mu [-], in (0, 1].
    friction_force_n : float
        Coulomb friction of piston and obturator F_f [N], >= 0: it opposes the motion, and the
        vehicle leaves its stops only once the net pressure force exceeds it.
    release_force_n : float
        Release force of the holdback R [N], >= 0 (0, the default: no holdback, the seed's model): a
        latch, stop bolt or shear pin keeps the vehicle on its stops until the net gas force on the
        piston ``(P2 - P_out) F_p`` reaches it; the chamber fills meanwhile, and the vehicle then
        starts with the force ``R - F_f`` at once (the overload jumps to ``(R - F_f) / (m g)``) and
        moves with ``friction_force_n``. The latch lets go for good.
    wall_heat_transfer_w_m2_k : float
        Heat transfer coefficient between the air and the walls h [W/(m^2 K)], >= 0 (0: adiabatic,
        the seed's model); the walls stay at the initial air temperature T0.
    cylinder_wall_area_m2 : float
        Wetted wall area of the cylinder [m^2].
    chamber_wall_area_m2 : float
        Wetted wall area of the chamber at rest [m^2]; it grows by ``pi d`` per metre of travel.
    equation_of_state : str
        ``"ideal"`` (the seed's ideal gas of ``gamma`` and ``gas_constant_j_kg_k``) or
        ``"real-air"`` (Lemmon et al. 2000 air; then ``gamma`` and ``gas_constant_j_kg_k`` are not
        used, and a configuration that sets them is refused).
    gamma : float
        Ratio of specific heats of the gas [-], > 1 (ideal gas only).
    gas_constant_j_kg_k : float
        Specific gas constant R [J/(kg K)] (ideal gas only).
    target_speed_mps : float
        Required exit speed [m/s].
    max_overload_g : float
        Permissible peak overload [g].
    water_density_kg_m3 : float
        Sea-water density for depth <-> pressure [kg/m^3].
    surface_pressure_bar : float
        Atmospheric pressure at the surface [bar].
    characteristic : str
        Ball-valve area-vs-angle characteristic: ``"geometric"`` (the
        overlapping-circles model of :mod:`tpk_opt.config.valve`) or the path of a
        measured ``angle_deg,area_mm2`` CSV (relative to the TOML file).
    closing_angle_deg : float
        Ball rotation from fully open to closed of the geometric model [deg], in (0, 90).
    opening_time_s : float
        Opening time of the main valve (in series with the ball valve) [s], in [0, 1]: the flow area is
        ``min(A, A_max t / opening_time_s)`` until then (0: the seed's instant opening).
    step_angle_deg : float
        Stepper motor full-step angle [deg].
    microsteps : int
        Microsteps per full step [-].
    gear_ratio : float
        Motor turns per ball turn [-].
    tolerance_air_temperature_k, tolerance_cylinder_pressure_bar, tolerance_vehicle_mass_kg,
    tolerance_discharge_coefficient, tolerance_friction_force_n, tolerance_opening_time_s,
    tolerance_release_force_n, tolerance_motor_steps : float
        Symmetric deltas of the ``[tolerances]`` section (K, bar, kg, -, N, s, N, steps)
        spanning the box of launchers a robust setting must keep safe.
    uncertainty_air_temperature_k, uncertainty_cylinder_pressure_bar, uncertainty_vehicle_mass_kg,
    uncertainty_discharge_coefficient, uncertainty_friction_force_n, uncertainty_opening_time_s,
    uncertainty_release_force_n : float
        The ``[uncertainty]`` section: what Monte Carlo and reliability draw. 0 (the default): uniform
        over the tolerance box; a positive value: a normal distribution about the nominal value with
        this standard deviation (K, bar, kg, -, N, s, N), which must keep 6 of them inside the valid range.
    """

    caliber_m: float
    vehicle_mass_kg: float
    cylinder_volume_m3: float
    cylinder_pressure_bar: float
    chamber_volume_m3: float
    stroke_m: float
    valve_area_max_mm2: float
    air_temperature_k: float
    discharge_coefficient: float
    friction_force_n: float
    wall_heat_transfer_w_m2_k: float
    cylinder_wall_area_m2: float
    chamber_wall_area_m2: float
    equation_of_state: str
    gamma: float
    gas_constant_j_kg_k: float
    target_speed_mps: float
    max_overload_g: float
    water_density_kg_m3: float
    surface_pressure_bar: float
    characteristic: str
    closing_angle_deg: float
    step_angle_deg: float
    microsteps: int
    gear_ratio: float
    tolerance_air_temperature_k: float
    tolerance_cylinder_pressure_bar: float
    tolerance_vehicle_mass_kg: float
    tolerance_discharge_coefficient: float
    tolerance_friction_force_n: float
    tolerance_motor_steps: int
    uncertainty_air_temperature_k: float = 0.0
    uncertainty_cylinder_pressure_bar: float = 0.0
    uncertainty_vehicle_mass_kg: float = 0.0
    uncertainty_discharge_coefficient: float = 0.0
    uncertainty_friction_force_n: float = 0.0
    opening_time_s: float = 0.0
    tolerance_opening_time_s: float = 0.0
    uncertainty_opening_time_s: float = 0.0
    release_force_n: float = 0.0
    tolerance_release_force_n: float = 0.0
    uncertainty_release_force_n: float = 0.0

    def __post_init__(self):
        for name in (f.name for f in dataclasses.fields(self)):
            value = getattr(self, name)
            key = qualified_key(name)
            if name in STRING_KEYS:
                if not isinstance(value, str) or not value:
                    raise ConfigError(f"{key} = {value!r}: must be a non-empty string")
                continue
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ConfigError(f"{key} = {value!r}: must be a number, got {type(value).__name__}")
            if not math.isfinite(value):
                raise ConfigError(f"{key} = {value!r}: must be finite")
            if name in POSITIVE_KEYS and value <= 0:
                raise ConfigError(f"{key} = {shown(value)}: must be > 0")
            if name in NON_NEGATIVE_KEYS and value < 0:
                raise ConfigError(f"{key} = {shown(value)}: must be >= 0")
            complaint = implausible(name, value)
            if complaint is not None:
                raise ConfigError(f"{key} = {shown(value)}: {complaint}")
            if name in WHOLE_KEYS:
                if value != int(value):
                    raise ConfigError(f"{key} = {shown(value)}: must be a whole number")
                object.__setattr__(self, name, int(value))
            else:
                object.__setattr__(self, name, float(value))
        if self.gamma <= 1.0:
            raise ConfigError(f"gas.gamma = {self.gamma!r}: must be > 1")
        if self.discharge_coefficient > 1.0:
            raise ConfigError(f"launcher.discharge_coefficient = {self.discharge_coefficient!r}: must be <= 1")
        if self.cylinder_pressure_bar <= self.surface_pressure_bar:
            raise ConfigError(
                f"launcher.cylinder_pressure_bar = {self.cylinder_pressure_bar!r}: must be above "
                f"sea.surface_pressure_bar = {self.surface_pressure_bar!r}")
        self._validate_tolerances()
        self._validate_uncertainty()
        if self.equation_of_state not in EQUATIONS_OF_STATE:
            raise ConfigError(f"gas.equation_of_state = {self.equation_of_state!r}: must be one of "
                              + ", ".join(repr(e) for e in EQUATIONS_OF_STATE))
        if self.closing_angle_deg >= 90.0:
            raise ConfigError(f"valve.closing_angle_deg = {self.closing_angle_deg!r}: must be < 90")
        if self.characteristic != "geometric":
            read_characteristic_csv(self.characteristic, self.valve_area_max_mm2)

    def _uncertain_ranges(self):
        """``key -> (low, high)``: the values a toleranced parameter can take (``high`` None: unbounded)."""
        return {"air_temperature_k": (0.0, None), "cylinder_pressure_bar": (self.surface_pressure_bar, None),
                "vehicle_mass_kg": (0.0, None), "discharge_coefficient": (0.0, 1.0), "friction_force_n": (0.0, None),
                "opening_time_s": (0.0, 1.0), "release_force_n": (0.0, None)}

    def _validate_tolerances(self):
        for key, (low, high) in self._uncertain_ranges().items():
            nominal, delta = getattr(self, key), self.tolerance(key)
            # may be 0 at the box's edge, the others not
            edge = key in ("friction_force_n", "opening_time_s", "release_force_n")
            below = nominal - delta < low if edge else nominal - delta <= low
            if below or (high is not None and nominal + delta > high):
                bounds = f"({low}, {high}]" if high is not None else f"> {low}"
                raise ConfigError(f"tolerances.{key} = {delta!r}: the box {nominal - delta:g} ... "
                                  f"{nominal + delta:g} leaves the valid range {bounds}")

    def _validate_uncertainty(self):
        for key, (low, high) in self._uncertain_ranges().items():
            std, nominal = self.uncertainty(key), getattr(self, key)
            if std > 0 and (nominal - 6 * std <= low or (high is not None and nominal + 6 * std > high)):
                raise ConfigError(f"uncertainty.{key} = {std!r}: a normal of this standard deviation about "
                                  f"{nominal:g} reaches outside the valid range within 6 standard deviations")

    # ------------------------------------------------------------------ construction
    @classmethod
    def default(cls) -> Launcher:
        """The embedded defaults: the thesis's launcher with the calibrated A_max and L."""
        text = (DATA_DIR / "defaults.toml").read_text()
        return cls(**flatten_sections(tomllib.loads(text), source="embedded defaults"))

    @classmethod
    def from_toml(cls, path: str | Path) -> Launcher:
        """Load a TOML file; any subset of keys overrides the embedded defaults.

        Raises
        ------
        ConfigError
            Unreadable file, TOML syntax error, unknown section or key, bad value.
        """
        from tpk_opt.core.textfile import read_text

        path = Path(path)
        try:
            data = tomllib.loads(read_text(path, "path", ConfigError))
        except tomllib.TOMLDecodeError as exc:
            raise ConfigError(f"path = {str(path)!r}: invalid TOML ({exc})") from None
        char = data.get("valve", {}).get("characteristic") if isinstance(data.get("valve"), dict) else None
        if isinstance(char, str) and char not in ("geometric", "") and not Path(char).is_absolute():
            data["valve"]["characteristic"] = str((path.parent / char).resolve())
        return cls.from_dict(data, source=str(path))

    @classmethod
    def from_dict(cls, data: dict[str, Any], source: str = "configuration") -> Launcher:
        """Build from a nested ``{section: {key: value}}`` mapping over the defaults (a ``[table]``
        section is validated, and is not part of the launcher: :mod:`tpk_opt.config.table_section`).

        With ``[gas] equation_of_state = "real-air"`` the ideal gas's ``gamma`` and
        ``gas_constant_j_kg_k`` are not used: a mapping that sets them is refused.
        """
        if "table" in data:  # where the launcher is used (tpk_opt.config.table_section), not the launcher
            table_section(data["table"], source)
            data = {k: v for k, v in data.items() if k != "table"}
        flat = flatten_sections(data, source)
        if flat.get("equation_of_state") == "real-air":
            unused = [k for k in ("gamma", "gas_constant_j_kg_k") if k in flat]
            if unused:
                raise ConfigError(f"{source}: gas.{unused[0]} is not used with gas.equation_of_state = "
                                  "\"real-air\" (real-gas air has its own equation); remove it")
        return dataclasses.replace(cls.default(), **flat)

    def to_dict(self) -> dict[str, dict[str, Any]]:
        """The configuration as ``{section: {key: value}}`` (the TOML layout)."""
        return {sec: {k: getattr(self, SECTION_PREFIX.get(sec, "") + k) for k in keys}
                for sec, keys in SECTIONS.items()}

    def to_toml(self) -> str:
        """The configuration as TOML text (every key it uses; :meth:`from_toml` reads it back unchanged)."""
        unused = ("gamma", "gas_constant_j_kg_k") if self.gas.real_gas else ()
        lines = ["# tpk_opt launcher configuration"]
        for sec, body in self.to_dict().items():
            lines += ["", f"[{sec}]"]
            lines += [f"{k} = {json.dumps(v) if isinstance(v, str) else repr(v)}" for k, v in body.items()
                      if not (sec == "gas" and k in unused)]
        return "\n".join(lines) + "\n"

    def replace(self, **changes: Any) -> Launcher:
        """A copy with some fields changed (validated again)."""
        return dataclasses.replace(self, **changes)

    # ------------------------------------------------------------------ derived
    @property
    def geometry(self) -> Geometry:
        """The :class:`Geometry`: what the model's equations are built from."""
        ramp = max(self.opening_time_s, self.tolerance_opening_time_s, self.uncertainty_opening_time_s) > 0
        holdback = max(self.release_force_n, self.tolerance_release_force_n, self.uncertainty_release_force_n) > 0
        return Geometry(**{k: getattr(self, k) for k in GEOMETRY_FIELDS}, opening_ramp=ramp, holdback=holdback)

    @property
    def sea(self) -> tuple[float, float]:
        """``(water_density_kg_m3, surface_pressure_bar)``: the arguments of the hydrostatics."""
        return (self.water_density_kg_m3, self.surface_pressure_bar)

    @property
    def cylinder_pressure_pa(self) -> float:
        """Cylinder charge pressure P10 [Pa]."""
        return self.cylinder_pressure_bar * PA_PER_BAR

    @property
    def valve(self) -> Valve:
        """The configured ball-valve characteristic (:func:`tpk_opt.config.valve.valve_of`)."""
        return valve_of(self)

    @property
    def motor(self) -> StepperMotor:
        """The configured stepper motor (:func:`tpk_opt.config.valve.motor_of`)."""
        return motor_of(self)

    @property
    def max_motor_steps(self) -> int:
        """Steps from fully open to closed: the motor's range is ``0 ... max_motor_steps`` [-]."""
        return self.motor.max_steps(self.valve.closing_angle_deg)

    def tolerance(self, key: str) -> float:
        """The half-width of the tolerance box of an uncertain parameter (``[tolerances] key``, in
        the key's unit), e.g. ``tolerance("air_temperature_k")`` [K]."""
        return getattr(self, SECTION_PREFIX["tolerances"] + _uncertain(key, "tolerances"))

    def uncertainty(self, key: str) -> float:
        """The standard deviation of an uncertain parameter (``[uncertainty] key``, in the key's
        unit; 0: drawn uniformly over the tolerance box)."""
        return getattr(self, SECTION_PREFIX["uncertainty"] + _uncertain(key, "uncertainty"))

    # The one conversion of a valve setting: motor steps <-> ball angle <-> flow area <-> opening.
    # Each takes a number or an array; steps are counted from fully open, an opening is the flow
    # area as a fraction of A_max (the design path's variable).
    def angle_at_steps_deg(self, steps: float | np.ndarray) -> float | np.ndarray:
        """The ball's rotation from fully open [deg] with the motor at ``steps``."""
        return self.motor.angle_deg(steps)

    def steps_at_angle(self, angle_deg: float | np.ndarray) -> float | np.ndarray:
        """Motor steps [-] (not rounded) that turn the ball ``angle_deg`` from fully open."""
        return self.motor.steps(angle_deg)

    def area_at_angle_mm2(self, angle_deg: float | np.ndarray) -> float | np.ndarray:
        """The valve's flow area [mm^2] at a ball rotation [deg] (its characteristic)."""
        return self.valve.area_mm2(angle_deg)

    def angle_at_area_deg(self, area_mm2: float | np.ndarray) -> float | np.ndarray:
        """The ball rotation [deg] that gives a flow area [mm^2] (the characteristic inverted)."""
        return self.valve.angle_deg(area_mm2)

    def area_at_steps_mm2(self, steps: float | np.ndarray) -> float | np.ndarray:
        """The valve's flow area [mm^2] with the motor at ``steps`` from fully open."""
        return self.area_at_angle_mm2(self.angle_at_steps_deg(steps))

    def steps_at_area(self, area_mm2: float | np.ndarray) -> float | np.ndarray:
        """Motor steps [-] (not rounded) that give a flow area [mm^2]."""
        return self.steps_at_angle(self.angle_at_area_deg(area_mm2))

    def setting_at_steps(self, steps: int) -> tuple[float, float]:
        """``(angle_deg, area_mm2)`` of the valve with the motor at a whole step count (floats)."""
        angle = float(self.angle_at_steps_deg(steps))
        return angle, float(self.area_at_angle_mm2(angle))

    def opening_at_area(self, area_mm2: float | np.ndarray) -> float | np.ndarray:
        """The opening [-]: a flow area [mm^2] as a fraction of the full-open area A_max."""
        return area_mm2 / self.valve_area_max_mm2

    def area_at_opening_mm2(self, opening: float | np.ndarray) -> float | np.ndarray:
        """The flow area [mm^2] of an opening [-] (a fraction of A_max)."""
        return opening * self.valve_area_max_mm2

    piston_area_m2 = property(lambda self: self.geometry.piston_area_m2, doc=Geometry.piston_area_m2.__doc__)
    valve_area_max_m2 = property(lambda self: self.geometry.valve_area_max_m2,
                                 doc=Geometry.valve_area_max_m2.__doc__)
    cv = property(lambda self: self.geometry.cv, doc=Geometry.cv.__doc__)
    gas = property(lambda self: self.geometry.gas, doc=Geometry.gas.__doc__)
    cp = property(lambda self: self.geometry.cp, doc=Geometry.cp.__doc__)


def _uncertain(key, section):
    if key not in SECTIONS[section]:
        raise KeyError(f"{key!r} is no key of [{section}] ({', '.join(SECTIONS[section])})")
    return key

