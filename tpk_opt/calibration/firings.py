"""Test firings: what a launcher's team measured, read from a CSV file.

One row per firing, or per group of identical shots. Columns (all optional but one operating
point and one measurement; ``#`` lines are comments):

* the operating point: ``pressure_bar`` (absolute outboard pressure, or a test tank's) or
  ``depth_m`` (converted with the configuration's ``[sea]``);
* any numeric ``[launcher]`` key as a per-firing value (``cylinder_pressure_bar``,
  ``air_temperature_k``, ``vehicle_mass_kg``, ...), in the key's unit;
* the valve as ``area_mm2``, ``angle_deg`` or ``motor_steps`` (absent or empty: fully open);
* measured figures (:data:`MEASURABLE`), an empty cell meaning "not measured", each with an
  optional ``<figure>_std`` (the shots' standard deviation, same unit) and ``shots`` (their
  number N, default 1);
* ``exited``: 1 if the vehicle left the tube, 0 if it did not. A row with ``exited = 0`` needs no
  other measurement: the outcome is its measurement.

The thesis's Table 1 (``pressure_bar,exit_speed_mps,peak_overload_g``) is a firings file.
"""
import csv
import math
from dataclasses import dataclass, field

from tpk_opt.config.environment import depth_to_pressure_bar
from tpk_opt.config.keys import PLAUSIBLE_RANGES, SECTIONS
from tpk_opt.core.errors import InputError
from tpk_opt.core.textfile import read_text

#: The figures a firing may record, with the range a value in the column's unit can have (a value
#: outside is a unit error: km/h for m/s, Pa for bar, ms for s).
MEASURABLE = {"exit_speed_mps": (0.0, 500.0), "peak_overload_g": (0.0, 5000.0),
              "peak_pressure_bar": (0.0, 2000.0), "exit_time_s": (0.0, 60.0)}
#: The columns that set the valve (one at most per file).
VALVE_COLUMNS = ("area_mm2", "angle_deg", "motor_steps")
#: The launcher keys a firing may set, all numeric.
LAUNCHER_COLUMNS = SECTIONS["launcher"]
_OPERATING = {"pressure_bar": (0.0, 1100.0), "depth_m": (0.0, 11000.0)}
_OTHER = ("shots", "exited")
#: Most firings a file may hold (a campaign is dozens; a larger file is not a campaign) [-].
MAX_FIRINGS = 10_000
#: Smallest standard deviation relative to its measurement: no instrument resolves finer [-].
MIN_RELATIVE_STD = 1e-6


@dataclass(frozen=True)
class Measurement:
    """One measured figure of a firing: the mean of ``shots`` shots, and their standard deviation.

    Attributes
    ----------
    value : float
        The measured mean [the figure's unit].
    std : float or None
        Standard deviation of one shot [the figure's unit]; None: not given (the fit then takes the
        figure's noise floor, :mod:`tpk_opt.calibration.noise`).
    shots : int
        Number of shots averaged.
    origin : str
        Where ``std`` comes from: ``"stated"`` (the file's ``_std`` column), ``"floor"`` (the noise
        floor of a figure without one) or ``"repeats"`` (the scatter of repeated rows at one operating
        point, where larger than their stated deviation).
    """

    value: float
    std: float | None = None
    shots: int = 1
    origin: str = "stated"

    def scale(self):
        """The residual's denominator: the standard error of the mean ``std/sqrt(N)``, or without a
        standard deviation the value itself (a relative error)."""
        return self.std / math.sqrt(self.shots) if self.std is not None else abs(self.value)


@dataclass(frozen=True)
class Firing:
    """One firing (or group of identical shots) of a firings file.

    Attributes
    ----------
    line : int
        Line of the file [-].
    pressure_bar : float
        Outboard pressure [bar].
    depth_m : float or None
        Depth as given [m] (None when the file gives the pressure).
    launcher_values : dict
        ``key -> value`` of the per-firing ``[launcher]`` keys (the key's unit).
    valve : tuple or None
        ``(column, value)`` of the valve setting, None: fully open.
    measured : dict
        ``figure -> Measurement``.
    exited : int or None
        1: left the tube, 0: did not, None: not recorded.
    lines : tuple of int
        Every line of the file merged into this firing (repeated rows of one operating point,
        :func:`tpk_opt.calibration.noise.merge_repeats`); empty: the one line ``line``.
    """

    line: int
    pressure_bar: float
    depth_m: float | None = None
    launcher_values: dict = field(default_factory=dict)
    valve: tuple | None = None
    measured: dict = field(default_factory=dict)
    exited: int | None = None
    lines: tuple = ()

    def inputs(self):
        """The firing's operating point and settings as a JSON-ready dict."""
        out = {"line": self.line, "pressure_bar": self.pressure_bar}
        if self.lines:
            out["lines"] = list(self.lines)
        if self.depth_m is not None:
            out["depth_m"] = self.depth_m
        if self.valve is not None:
            out[self.valve[0]] = self.valve[1]
        out.update(self.launcher_values)
        return out


def known_columns():
    """Every column a firings file may have."""
    figures = [c for f in MEASURABLE for c in (f, f + "_std")]
    return list(_OPERATING) + list(LAUNCHER_COLUMNS) + list(VALVE_COLUMNS) + figures + list(_OTHER)


def read_candidates(path, sea=(1025.0, 1.01325)):
    """Read candidate firings for a plan: a firings file whose measured columns may be absent or
    empty (they are ignored)."""
    text = read_text(path, "path", InputError)
    return parse_firings(text.splitlines(), str(path), sea, candidates=True)


def read_firings(path, sea=(1025.0, 1.01325)):
    """Read a firings file.

    Parameters
    ----------
    path : str or Path
    sea : tuple
        ``(water_density_kg_m3, surface_pressure_bar)`` for ``depth_m`` columns (``Launcher.sea``).

    Returns
    -------
    list of Firing

    Raises
    ------
    InputError
        One line naming the file, the line and the column of the first problem.
    """
    text = read_text(path, "path", InputError)
    return parse_firings(text.splitlines(), str(path), sea)


def parse_firings(lines, source, sea=(1025.0, 1.01325), candidates=False):
    """:func:`read_firings` of the file's lines (``source`` names it in messages; ``candidates``:
    no measurement needed)."""
    numbered = [(i, ln) for i, ln in enumerate(lines, 1) if ln.strip() and not ln.lstrip().startswith("#")]
    if not numbered:
        raise InputError(f"path = {source!r}: no data (empty file)")
    if len(numbered) - 1 > MAX_FIRINGS:
        raise InputError(f"path = {source!r}: {len(numbered) - 1} rows; at most {MAX_FIRINGS} firings")
    records = list(csv.reader([ln for _, ln in numbered]))
    header = [h.strip() for h in records[0]]
    _check_header(header, source, candidates)
    firings = [_firing(dict(zip(header, (c.strip() for c in rec))), lineno, rec, header, source, sea, candidates)
               for (lineno, _), rec in zip(numbered[1:], records[1:])]
    if not firings:
        raise InputError(f"path = {source!r}: no firings (only a header)")
    return firings


def _check_header(header, source, candidates=False):
    known = known_columns()
    for name in header:
        if name not in known:
            import difflib

            hint = difflib.get_close_matches(name, known, n=1)
            raise InputError(f"path = {source!r}: unknown column {name!r}"
                             + (f" (did you mean {hint[0]!r}?)" if hint else f"; known: {', '.join(known)}"))
    if len(set(header)) != len(header):
        raise InputError(f"path = {source!r}: a column appears twice")
    if not any(c in header for c in _OPERATING):
        raise InputError(f"path = {source!r}: needs an operating point column, pressure_bar or depth_m")
    if all(c in header for c in _OPERATING):
        raise InputError(f"path = {source!r}: give pressure_bar or depth_m, not both")
    valves = [c for c in VALVE_COLUMNS if c in header]
    if len(valves) > 1:
        raise InputError(f"path = {source!r}: give the valve as one of {', '.join(VALVE_COLUMNS)}, not "
                         + " and ".join(valves))
    for name in header:
        if name.endswith("_std") and name[:-4] not in header:
            raise InputError(f"path = {source!r}: column {name!r} without column {name[:-4]!r}")
    if not candidates and not any(c in header for c in list(MEASURABLE) + ["exited"]):
        raise InputError(f"path = {source!r}: no measured column (one of {', '.join(MEASURABLE)}, or exited)")


def _number(cells, name, lineno, source, low, high, whole=False):
    """The cell's value, or None for an empty cell; one-line errors for a bad one."""
    text = cells.get(name, "")
    if text == "":
        return None
    where = f"path = {source!r}: line {lineno}: {name}"
    try:
        value = float(text)
    except ValueError:
        raise InputError(f"{where} = {text!r}: not a number") from None
    if not math.isfinite(value):
        raise InputError(f"{where} = {text!r}: must be finite")
    if not low < value <= high:
        raise InputError(f"{where} = {value:g}: outside ({low:g}, {high:g}] (is the unit right?)")
    if whole and value != int(value):
        raise InputError(f"{where} = {value:g}: must be a whole number")
    return value


def _firing(cells, lineno, record, header, source, sea, candidates=False):
    if len(record) != len(header):
        raise InputError(f"path = {source!r}: line {lineno}: {len(record)} cells for {len(header)} columns")
    where = f"path = {source!r}: line {lineno}"
    op = "pressure_bar" if "pressure_bar" in cells else "depth_m"
    low, high = _OPERATING[op]
    value = _number(cells, op, lineno, source, -1e-300 if op == "depth_m" else low, high)
    if value is None:
        raise InputError(f"{where}: {op} is empty (every firing needs its operating point)")
    depth = value if op == "depth_m" else None
    pressure = float(depth_to_pressure_bar(value, *sea)) if op == "depth_m" else value
    values = {}
    for key in LAUNCHER_COLUMNS:
        low, high = PLAUSIBLE_RANGES.get(key, (-math.inf, math.inf))
        v = _number(cells, key, lineno, source, low, high)
        if v is not None:
            values[key] = v
    valve = None
    for col in VALVE_COLUMNS:
        v = _number(cells, col, lineno, source, -1e-300, 1e9, whole=col == "motor_steps")
        if v is not None:
            valve = (col, v)
    shots = _number(cells, "shots", lineno, source, 0.0, 1e6, whole=True)
    shots = 1 if shots is None else int(shots)
    measured = {}
    for fig, (low, high) in MEASURABLE.items():
        v = _number(cells, fig, lineno, source, low, high)
        std = _number(cells, fig + "_std", lineno, source, 0.0, high)
        if v is None and std is not None and not candidates:
            raise InputError(f"{where}: {fig}_std given without {fig}")
        if v is not None and std is not None and std < MIN_RELATIVE_STD * abs(v):
            raise InputError(f"{where}: {fig}_std = {std:g} is below {MIN_RELATIVE_STD:g} of the measurement "
                             "(no instrument resolves that finely)")
        if v is not None:
            measured[fig] = Measurement(v, std, shots)
        elif candidates and std is not None:  # a plan's cell to fill in: the std it assumed
            measured[fig] = Measurement(math.nan, std, shots)
    exited = _number(cells, "exited", lineno, source, -1e-300, 1.0, whole=True)
    exited = None if exited is None else int(exited)
    if exited == 0 and measured:
        raise InputError(f"{where}: exited = 0 (the vehicle stayed in the tube) but {next(iter(measured))} "
                         "is measured")
    if not measured and exited is None and not candidates:
        raise InputError(f"{where}: no measurement (every measured cell is empty and exited is not given)")
    return Firing(lineno, pressure, depth, values, valve, measured, exited)


def firings_text(firings, header_comment=""):
    """Firings as a firings file (measured cells empty where the value is NaN: a plan to be filled)."""
    depth = any(f.depth_m is not None for f in firings)
    keys = [k for k in LAUNCHER_COLUMNS if any(k in f.launcher_values for f in firings)]
    valves = sorted({f.valve[0] for f in firings if f.valve is not None})
    figures = [m for m in MEASURABLE if any(m in f.measured for f in firings)]
    cols = ["depth_m" if depth else "pressure_bar"] + keys + valves
    cols += [c for m in figures for c in (m, m + "_std")] + ["shots", "exited"]
    lines = [f"# {line}" for line in header_comment.splitlines()] + [",".join(cols)]

    def cell(value):
        return "" if value is None or (isinstance(value, float) and math.isnan(value)) else f"{value:.12g}"

    for f in firings:
        row = [cell(f.depth_m if depth else f.pressure_bar)] + [cell(f.launcher_values.get(k)) for k in keys]
        row += [cell(f.valve[1] if f.valve is not None and f.valve[0] == v else None) for v in valves]
        for m in figures:
            meas = f.measured.get(m)
            row += [cell(meas.value if meas else None), cell(meas.std if meas else None)]
        row += [cell(max((m.shots for m in f.measured.values()), default=1)), cell(f.exited)]
        lines.append(",".join(row))
    return "\n".join(lines) + "\n"
