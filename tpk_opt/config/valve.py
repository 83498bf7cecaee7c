"""The ball valve's area-vs-angle characteristic and the stepper motor that sets it.

Angles are ball rotations counted from the fully open position [deg]; the valve
is fully open (A = A_max) at 0 and closed (A = 0) at its closing angle.

Geometric model (default, ``[valve] characteristic = "geometric"``)
-------------------------------------------------------------------
The "area of overlapping circles" ball-valve characteristic (as in the
MathWorks Simscape Fluids *Ball Valve (IL)* block, opening characteristic
"Area of overlapping circles"), here with a full bore: port and bore have the
same radius ``r = sqrt(A_max/pi)``. Rotating the ball by ``theta`` displaces the
bore mouth across the port by ``l = R' sin(theta)``, ``R'`` being the distance of
the mouth plane from the ball centre, and tilts the bore so that its projection
shrinks by ``cos(theta)``::

    lambda = l / (2 r)
    A(theta) = (1 + cos theta) r^2 [acos(lambda) - lambda sqrt(1 - lambda^2)]

``A(0) = pi r^2 = A_max``; the circles part at ``lambda = 1``, i.e. at the
closing angle ``theta_c`` with ``sin(theta_c) = 2 r / R'``, which is the
configured ``closing_angle_deg`` (it fixes ``R'``). ``A`` is strictly
decreasing on ``[0, theta_c]`` and 0 beyond.

Measured model (``[valve] characteristic = "file.csv"``)
--------------------------------------------------------
Columns ``angle_deg,area_mm2``: angles strictly increasing from 0, areas
strictly decreasing from A_max (which must match ``valve_area_max_mm2``) to
0 at the closing angle; piecewise-linear interpolation and its exact inverse.
"""
from __future__ import annotations

import csv
import functools
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from tpk_opt.core import backend as bk
from tpk_opt.core.errors import ConfigError, InputError
from tpk_opt.core.textfile import read_text


def ball_valve_area_mm2(angle_deg, area_max_mm2, closing_angle_deg):
    """Flow area of the geometric ball-valve model [mm^2].

    Parameters
    ----------
    angle_deg : float, array or CasADi symbol
        Ball rotation from fully open [deg]; numbers are clipped to ``[0, closing_angle_deg]``
        (a symbol must stay inside the range).
    area_max_mm2 : float
        Fully open area A_max [mm^2].
    closing_angle_deg : float
        Rotation at which the valve closes [deg], in (0, 90).
    """
    if bk.is_symbolic(angle_deg):  # a CasADi symbol: no clipping, the caller keeps it within the range
        theta = angle_deg * (math.pi / 180.0)
        lam = bk.sin(theta) / math.sin(math.radians(closing_angle_deg))
    else:
        theta = np.radians(np.clip(np.asarray(angle_deg, float), 0.0, closing_angle_deg))
        lam = np.clip(np.sin(theta) / math.sin(math.radians(closing_angle_deg)), 0.0, 1.0)
    lens = bk.acos(lam) - lam * bk.sqrt(1.0 - lam * lam)
    out = (1.0 + bk.cos(theta)) * lens * area_max_mm2 / math.pi
    return out if bk.is_symbolic(out) else out[()]


@dataclass(frozen=True)
class GeometricValve:
    """The geometric ball valve (see module docstring)."""

    area_max_mm2: float
    closing_angle_deg: float

    def area_mm2(self, angle_deg: Any) -> Any:
        """Flow area at a rotation [mm^2] (of a number, an array or a CasADi symbol)."""
        return ball_valve_area_mm2(angle_deg, self.area_max_mm2, self.closing_angle_deg)

    def angle_deg(self, area_mm2: float | np.ndarray) -> float | np.ndarray:
        """Rotation giving a flow area [deg] (bisection to machine precision)."""
        target = np.clip(np.asarray(area_mm2, float), 0.0, self.area_max_mm2)
        lo, hi = np.zeros_like(target), np.full_like(target, self.closing_angle_deg)
        for _ in range(64):
            mid = 0.5 * (lo + hi)
            larger = self.area_mm2(mid) > target
            lo, hi = np.where(larger, mid, lo), np.where(larger, hi, mid)
        out = 0.5 * (lo + hi)
        out = np.where(target >= self.area_max_mm2, 0.0, np.where(target <= 0, self.closing_angle_deg, out))
        return out[()]


@dataclass(frozen=True)
class MeasuredValve:
    """A measured characteristic, interpolated piecewise-linearly."""

    angles_deg: tuple[float, ...]
    areas_mm2: tuple[float, ...]
    source: str = "measured"

    @property
    def area_max_mm2(self) -> float:
        return self.areas_mm2[0]

    @property
    def closing_angle_deg(self) -> float:
        return self.angles_deg[-1]

    def area_mm2(self, angle_deg: Any) -> Any:
        """Flow area at a rotation [mm^2] (also of a CasADi symbol)."""
        out = bk.interp_linear(angle_deg, self.angles_deg, self.areas_mm2)
        return out if bk.is_symbolic(out) else out[()]

    def angle_deg(self, area_mm2: float | np.ndarray) -> float | np.ndarray:
        return np.interp(area_mm2, self.areas_mm2[::-1], self.angles_deg[::-1])


#: How closely a measured characteristic's open end must equal ``valve_area_max_mm2`` [-] (relative; what
#: ten significant digits resolve). The one rule for the fully open area: checked where the configuration
#: is read (:func:`read_characteristic_csv`), and the only slack any later check of an area allows
#: (:func:`check_open_area`, which every launch calls), so what the configuration accepts is usable.
OPEN_AREA_RTOL = 1e-9


def check_open_area(area_mm2: float, area_max_mm2: float) -> None:
    """Raise InputError if a valve area [mm^2] is past the fully open one (within :data:`OPEN_AREA_RTOL`)."""
    if area_mm2 > area_max_mm2 * (1 + OPEN_AREA_RTOL):
        raise InputError(f"area_mm2 = {area_mm2!r}: exceeds the fully open valve, "
                         f"launcher.valve_area_max_mm2 = {area_max_mm2!r}")


def read_characteristic_csv(path: str | Path, area_max_mm2: float | None = None) -> MeasuredValve:
    """Read and validate a measured characteristic ``angle_deg,area_mm2``.

    Raises
    ------
    ConfigError
        Unreadable file, missing columns, non-numbers, non-monotone data, an
        open end that is not at 0 deg or does not match ``area_max_mm2``, a
        closed end that is not 0 mm^2. The message names the file and the row.
    """
    path = Path(path)
    key = f"valve.characteristic = {str(path)!r}"
    text = read_text(path, "valve.characteristic", ConfigError)
    rows = [r for r in csv.reader(text.splitlines()) if r and not r[0].lstrip().startswith("#")]
    if not rows or [c.strip() for c in rows[0]][:2] != ["angle_deg", "area_mm2"]:
        raise ConfigError(f"{key}: the header must be angle_deg,area_mm2")
    try:
        data = np.array([[float(c) for c in r[:2]] for r in rows[1:]])
    except ValueError:
        raise ConfigError(f"{key}: every row must hold two numbers angle_deg,area_mm2") from None
    if data.shape[0] < 2 or data.shape[1] != 2 or not np.all(np.isfinite(data)):
        raise ConfigError(f"{key}: needs at least two rows of finite numbers")
    ang, area = data[:, 0], data[:, 1]
    if np.any(np.diff(ang) <= 0):
        i = int(np.argmax(np.diff(ang) <= 0)) + 2
        raise ConfigError(f"{key}: angle_deg must increase strictly (data row {i})")
    if np.any(np.diff(area) >= 0):
        i = int(np.argmax(np.diff(area) >= 0)) + 2
        raise ConfigError(f"{key}: area_mm2 must decrease strictly with the angle, not monotone at data row {i}")
    if ang[0] != 0.0 or area[-1] != 0.0:
        raise ConfigError(f"{key}: must run from the fully open valve at 0 deg to area 0 at the closing angle")
    if area_max_mm2 is not None and abs(area[0] / area_max_mm2 - 1) > OPEN_AREA_RTOL:
        off = 100 * (area[0] / area_max_mm2 - 1)
        raise ConfigError(f"{key}: its full-open area {float(area[0])!r} mm2 differs from "
                          f"launcher.valve_area_max_mm2 = {area_max_mm2!r} by {off:+.3g} % (they must agree to "
                          f"{OPEN_AREA_RTOL:g}: set valve_area_max_mm2 to the measured open area)")
    return MeasuredValve(tuple(ang), tuple(area), str(path))


@dataclass(frozen=True)
class StepperMotor:
    """Stepper motor and gear turning the ball.

    Attributes
    ----------
    step_angle_deg : float
        Full-step angle of the motor [deg] (1.8 for a 200-step motor).
    microsteps : int
        Microsteps per full step [-].
    gear_ratio : float
        Motor turns per ball turn [-].
    """

    step_angle_deg: float
    microsteps: int
    gear_ratio: float

    @property
    def deg_per_step(self) -> float:
        """Ball rotation per (micro)step [deg]."""
        return self.step_angle_deg / self.microsteps / self.gear_ratio

    def steps(self, angle_deg: float | np.ndarray) -> float | np.ndarray:
        """Steps from the fully open reference, as a float [-]."""
        return np.asarray(angle_deg, float)[()] / self.deg_per_step

    def angle_deg(self, steps: float | np.ndarray) -> float | np.ndarray:
        """Ball rotation after a number of steps [deg]."""
        return np.asarray(steps, float)[()] * self.deg_per_step

    def max_steps(self, closing_angle_deg: float) -> int:
        """Steps to the closed valve (the motor's range is 0 ... this) [-]."""
        return int(math.ceil(closing_angle_deg / self.deg_per_step - 1e-9))


#: A valve characteristic: the geometric one or a measured one (:func:`valve_of`).
Valve = GeometricValve | MeasuredValve


def valve_of(launcher) -> Valve:  # a Launcher (config.params, which imports this module)
    """The valve characteristic configured in a launcher (a measured one read once per file version)."""
    if launcher.characteristic == "geometric":
        return GeometricValve(launcher.valve_area_max_mm2, launcher.closing_angle_deg)
    path = Path(launcher.characteristic)
    try:
        st = path.stat()
        version = (st.st_mtime_ns, st.st_size)
    except OSError:
        version = None
    return _measured(str(path), version, launcher.valve_area_max_mm2)


@functools.lru_cache(maxsize=16)
def _measured(path, version, area_max_mm2):
    return read_characteristic_csv(path, area_max_mm2)


def motor_of(launcher) -> StepperMotor:  # a Launcher
    """The stepper motor configured in a launcher."""
    return StepperMotor(launcher.step_angle_deg, launcher.microsteps, launcher.gear_ratio)
