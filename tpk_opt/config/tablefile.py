"""The lookup-table file format: columns, metadata, reading, writing, schema validation.

Nothing here imports the optimiser: the gate (:mod:`tpk_opt.gate.check`) reads
tables through this module alone.

A table is ``meta`` (a dict) and ``rows`` (:class:`TableRow`: dicts of :data:`ALL_COLUMNS`, the same
numbers whatever the file format, :func:`read_table` types the cells). CSV:
``#`` comment lines on top, one of them ``# meta: {...}`` (the full JSON
metadata), then a header and the rows. JSON: ``{"meta": ..., "rows": [...]}``.
The metadata holds the complete configuration (``config``, the TOML keys), the
limits, the motor, the valve characteristic (a measured one embedded with its
points and SHA-256), the grid (requested and inserted depths), the
interpolation rule, the tool and CasADi versions and :data:`FORMAT_VERSION`.

The carrier's units and its rule between rows (:mod:`tpk_opt.config.carrier`) and what a table
records of its launcher (:mod:`tpk_opt.config.digest`) are the carrier's contract; their names are
re-exported here.
"""
from __future__ import annotations

import io
import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, NotRequired, TypedDict, cast

from tpk_opt.config.carrier import (  # noqa: F401 (the carrier's names, re-exported where tables are read)
    DK_PER_K,
    INTERPOLATION,
    MM_PER_M,
    carrier_steps,
    carrier_steps_2d,
    depth_mm,
    round_depth_m,
    round_temperature_k,
    temperature_dk,
)
from tpk_opt.config.digest import configuration_record, valve_meta  # noqa: F401 (valve_meta re-exported)
from tpk_opt.config.environment import depth_to_pressure_bar
from tpk_opt.config.keys import PLAUSIBLE_RANGES, shown
from tpk_opt.core.errors import TableError
from tpk_opt.core.outfile import write_file
from tpk_opt.core.status import SPEED_TOLERANCE_MPS, Status, parse_status
from tpk_opt.core.textfile import read_text

if TYPE_CHECKING:
    from tpk_opt.config.params import Launcher

#: Version of the metadata layout; the gate refuses other versions (4: rows at whole millimetres
#: and tenths of a kelvin, the carrier's units).
FORMAT_VERSION = 4
#: Columns of a table, in order (units in the names).
COLUMNS = ("depth_m", "pressure_bar", "area_mm2", "angle_deg", "motor_steps", "exit_speed_mps",
           "peak_overload_g", "peak_pressure_bar", "exit_time_s", "status", "optimal_area_mm2")
#: Extra columns of a robust table.
ROBUST_COLUMNS = ("worst_overload_g", "speed_min_mps", "speed_max_mps")
#: Every column a table may have, in the order written (2-D and robust tables add some).
ALL_COLUMNS = COLUMNS[:2] + ("air_temperature_k",) + COLUMNS[2:] + ROBUST_COLUMNS
#: Columns every table must have (optimal_area_mm2 is informative only).
REQUIRED = COLUMNS[:-1]
#: Numeric columns a row may leave empty where the vehicle does not exit.
EXIT_FIGURES = ("exit_speed_mps", "exit_time_s")
#: Numeric columns only a ``solver-failed`` row may leave empty.
PEAK_FIGURES = ("peak_overload_g", "peak_pressure_bar")
#: Tolerance of the consistency of steps <-> angle <-> area and depth <-> pressure [-].
CONSISTENCY_RTOL = 1e-8


class TableRow(TypedDict):
    """A row of a table as every room reads it: the same numbers whatever the file it came from.

    The keys are the columns (:data:`ALL_COLUMNS`): every figure a ``float``, ``None`` where the row
    leaves it empty (:data:`EXIT_FIGURES` where the vehicle does not exit, :data:`PEAK_FIGURES` in a
    ``solver-failed`` row); ``motor_steps`` an ``int``; ``status`` a
    :class:`~tpk_opt.core.status.Status` (which equals its word, ``"ok"``). ``air_temperature_k``
    only in a 2-D table, ``optimal_area_mm2`` where the builder gave it, :data:`ROBUST_COLUMNS` only
    in a robust table.

    :func:`read_table` gives rows of this type (the cells typed, nothing checked against a
    launcher); :func:`validate` checks them against one (columns, statuses, order, steps,
    consistency) and returns them so typed."""

    depth_m: float
    pressure_bar: float
    air_temperature_k: NotRequired[float]
    area_mm2: float
    angle_deg: float
    motor_steps: int
    exit_speed_mps: float | None
    peak_overload_g: float | None
    peak_pressure_bar: float | None
    exit_time_s: float | None
    status: Status
    optimal_area_mm2: NotRequired[float | None]
    worst_overload_g: NotRequired[float | None]
    speed_min_mps: NotRequired[float | None]
    speed_max_mps: NotRequired[float | None]


@dataclass
class Table:
    """A lookup table: ``meta`` (everything to reproduce it) and ``rows`` (:class:`TableRow`)."""

    meta: dict[str, Any]
    rows: list[TableRow]

    @property
    def columns(self) -> list[str]:
        """The columns present, in the standard order."""
        present = set(self.rows[0]) if self.rows else set(COLUMNS)
        return [c for c in ALL_COLUMNS if c in present]

    def to_json(self) -> str:
        """The JSON form ``{"meta": ..., "rows": [...]}`` (text)."""
        return json.dumps({"meta": self.meta, "rows": self.rows}, indent=2, allow_nan=False) + "\n"

    def to_csv(self) -> str:
        """The CSV form with its comment lines (text)."""
        out = io.StringIO()
        lim, mot = self.meta["limits"], self.meta["motor"]
        out.write(f"# tpk_opt valve-angle lookup table (tpk_opt {self.meta['tool_version']}, "
                  f"CasADi {self.meta['casadi_version']})\n")
        out.write(f"# target {lim['target_speed_mps']} m/s within {lim['speed_tolerance_mps']} m/s, "
                  f"overload limit {lim['max_overload_g']} g; motor {mot['deg_per_step']} deg/step, "
                  f"steps 0 (open) ... {mot['max_steps']} (closed)\n")
        out.write(f"# between rows: {self.meta['interpolation']}\n")
        out.write("# meta: " + json.dumps(self.meta, separators=(",", ":"), allow_nan=False) + "\n")
        out.write(",".join(self.columns) + "\n")
        for row in self.rows:
            out.write(",".join(_cell(row.get(c)) for c in self.columns) + "\n")
        return out.getvalue()

    def write(self, path: str | Path, fmt: str | None = None) -> None:
        """Write as ``csv`` or ``json`` by the one safe writer (:func:`tpk_opt.core.outfile.write_file`:
        atomic, regular files only, symlinks followed, no temporary file left on failure).

        The file gets the permissions of a plain ``open`` (an existing file keeps its mode, a new
        one ``0o666`` less the umask).

        Raises
        ------
        OutputError
            The path is refused or the write failed (names ``path``).
        """
        path = Path(path)
        fmt = fmt or ("json" if path.suffix.lower() == ".json" else "csv")
        write_file(path, self.to_json() if fmt == "json" else self.to_csv(), "path")


def _cell(value: object) -> str:
    if isinstance(value, str):
        return str(value)
    if isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, int):
        return str(value)
    return "" if value is None else f"{cast(float, value):.10g}"


def table_meta(launcher: Launcher, grid: dict[str, Any] | None = None, method: str | None = None) -> dict[str, Any]:
    """The metadata block of a table built with ``launcher`` (JSON-ready dict)."""
    from tpk_opt._version import __version__
    from tpk_opt.core.backend import casadi_version

    motor, record = launcher.motor, configuration_record(launcher)
    meta = {
        "tool": "tpk_opt", "tool_version": __version__, "casadi_version": casadi_version(),
        "format_version": FORMAT_VERSION,
        "config": record["config"],
        "limits": {"target_speed_mps": launcher.target_speed_mps, "max_overload_g": launcher.max_overload_g,
                   "speed_tolerance_mps": SPEED_TOLERANCE_MPS},
        "motor": {"deg_per_step": motor.deg_per_step, "max_steps": launcher.max_motor_steps},
        "valve": record["valve"],
        "grid": grid or {},
        "interpolation": INTERPOLATION,
    }
    if method:
        meta["method"] = method
    return meta


# ----------------------------------------------------------------------------- reading
def read_table(path: str | Path) -> Table:
    """Read a table in CSV or JSON (as written by ``tpk-opt table``).

    The rows are :class:`TableRow`, the same numbers from either format: a figure a ``float``
    (an empty CSV cell or a JSON ``null`` is ``None``), ``motor_steps`` an ``int``, ``status`` a
    :class:`~tpk_opt.core.status.Status`; a column the format does not know is kept as it is.
    Nothing is checked against a launcher here (:func:`validate` does that).

    Raises
    ------
    TableError
        Unreadable, binary or non-UTF-8 file, invalid JSON, malformed metadata,
        ragged CSV rows, a cell that is no finite number, a fractional step count or an unknown
        status (the message names the file, the row and the column).
    """
    path = Path(path)
    text = read_text(path, "path", TableError)
    if not text.strip():
        raise TableError(f"{path}: empty file")
    if text.lstrip().startswith("{"):
        try:
            data = json.loads(text)
        except (json.JSONDecodeError, RecursionError) as exc:
            raise TableError(f"{path}: not valid JSON ({exc})") from None
        if not isinstance(data, dict) or not isinstance(data.get("rows"), list):
            raise TableError(f"{path}: JSON must be an object with a 'rows' list")
        for i, row in enumerate(data["rows"], 1):
            if not isinstance(row, dict):
                raise TableError(f"{path}: row {i} is not an object")
        return Table(_meta_dict(data.get("meta"), path), _typed_rows(data["rows"], path))
    return _read_csv(text, path)


def _typed_rows(rows: list[dict[str, Any]], path: Path) -> list[TableRow]:
    """The rows of a file with their cells typed (:class:`TableRow`), one rule for CSV and JSON."""
    try:
        return [_typed_row(row, i) for i, row in enumerate(rows, 1)]
    except TableError as exc:
        raise TableError(f"{path}: {exc}") from None


def _typed_row(row: dict[str, Any], i: int) -> TableRow:
    out = dict(row)
    for key in ALL_COLUMNS:
        if key == "status" and key in row:
            out[key] = _status(row, i)
        elif key in row:
            out[key] = _number(row, key, i, optional=True)
    if out.get("motor_steps") is not None:
        out["motor_steps"] = _whole_steps(out["motor_steps"], i)
    return cast(TableRow, out)


def _meta_dict(meta: object, path: Path) -> dict[str, Any]:
    if meta is None:
        return {}
    if not isinstance(meta, dict):
        raise TableError(f"{path}: the table's meta must be a JSON object, got {type(meta).__name__}")
    return meta


def _read_csv(text: str, path: Path) -> Table:
    meta, lines = None, []
    for ln in text.splitlines():
        if ln.startswith("# meta:"):
            if meta is not None:
                raise TableError(f"{path}: more than one '# meta:' line")
            try:
                meta = _meta_dict(json.loads(ln[len("# meta:"):]), path)
            except (json.JSONDecodeError, RecursionError) as exc:
                raise TableError(f"{path}: the '# meta:' line is not valid JSON ({exc})") from None
        elif ln.strip() and not ln.startswith("#"):
            lines.append(ln)
    if not lines:
        raise TableError(f"{path}: no header row and no data")
    header = [h.strip() for h in lines[0].split(",")]
    if not set(header) & set(ALL_COLUMNS):
        raise TableError(f"{path}: not a table file: its first line that is not a comment, {lines[0][:40]!r}, is no "
                         f"header of a table's columns ({', '.join(REQUIRED[:3])}, ...); give the CSV or JSON "
                         "that tpk-opt table wrote")
    if len(set(header)) != len(header):
        raise TableError(f"{path}: the header repeats a column")
    rows = []
    for i, ln in enumerate(lines[1:], 1):
        cells = [c.strip() for c in ln.split(",")]
        if len(cells) != len(header):
            raise TableError(f"{path}: row {i} has {len(cells)} cells, the header {len(header)}")
        rows.append(dict(zip(header, cells)))
    return Table(meta or {}, _typed_rows(rows, path))


# ----------------------------------------------------------------------------- validation
def _number(row: Any, key: str, i: int, optional: bool = False) -> float | None:
    value = row.get(key)
    if optional and value in (None, ""):
        return None
    if isinstance(value, bool):
        raise TableError(f"row {i}: {key} = {value!r} is not a number")
    try:
        x = float(value)
    except (TypeError, ValueError, OverflowError):
        raise TableError(f"row {i}: {key} = {value!r} is not a number") from None
    if not math.isfinite(x):
        raise TableError(f"row {i}: {key} = {value!r} is not finite")
    return x


def _status(row: Any, i: int) -> Status:
    status = parse_status(row["status"]) if isinstance(row["status"], str) else None
    if status is None:
        raise TableError(f"row {i}: status {row['status']!r} is not one of {', '.join(s.value for s in Status)}")
    return status


def _whole_steps(steps: float, i: int) -> int:
    if steps != int(steps):
        raise TableError(f"row {i}: motor_steps = {steps:.10g} is not a whole number")
    return int(steps)


def validate(table: Table, launcher: Launcher) -> list[TableRow]:
    """Check columns, numbers, statuses, order, step range and consistency.

    Parameters
    ----------
    table : Table
    launcher : Launcher
        The configuration whose valve, motor and sea the rows must agree with.

    Returns
    -------
    list of TableRow
        The rows as numbers (``motor_steps`` int, ``status`` a :class:`Status`), every cell checked
        again: a table made in memory is trusted no more than one read from a file.

    Raises
    ------
    TableError
        The first problem found, naming the row and the column.
    """
    if not table.rows:
        raise TableError("the table has no rows")
    present = set(table.rows[0])
    for col in REQUIRED:
        if col not in present:
            unit_less = col.rsplit("_", 1)[0]
            hint = f" (found {unit_less!r}: a column name must carry its unit)" if unit_less in present else ""
            raise TableError(f"missing column {col!r}{hint}")
    top = launcher.max_motor_steps
    out: list[TableRow] = []
    for i, row in enumerate(table.rows, 1):
        missing = [c for c in REQUIRED if c not in row]
        if missing:
            raise TableError(f"row {i}: no {missing[0]!r}")
        status = _status(row, i)
        r: dict[str, Any] = {k: _number(row, k, i) for k in ("depth_m", "pressure_bar", "area_mm2", "angle_deg",
                                                             "motor_steps")}
        r["status"] = status
        for key in PEAK_FIGURES:
            r[key] = _number(row, key, i, optional=status == Status.SOLVER_FAILED)
        exits = status not in (Status.NO_EXIT, Status.SOLVER_FAILED, Status.NO_SAFE_SETTING)
        for key in EXIT_FIGURES:
            r[key] = _number(row, key, i, optional=not exits)
        for key in ("air_temperature_k", "optimal_area_mm2") + ROBUST_COLUMNS:
            if key in row:
                r[key] = _number(row, key, i, optional=key != "air_temperature_k")
        _check_units(r, i)
        _check_setting(r, i, launcher, top)
        p = float(depth_to_pressure_bar(r["depth_m"], *launcher.sea))
        if not math.isclose(r["pressure_bar"], p, rel_tol=CONSISTENCY_RTOL):
            raise TableError(f"row {i}: pressure_bar = {_g(r['pressure_bar'])} does not match depth_m = "
                             f"{_g(r['depth_m'])} ({_g(p)} bar)")
        _check_order(out, r, i)
        out.append(cast(TableRow, r))
    if "air_temperature_k" in out[0]:
        _check_full_grid(out)
    return out


def _g(value):
    """A row's number in a message: ten significant digits, three below 1e-3 (:func:`~tpk_opt.config.keys.shown`)."""
    return shown(value, 10)


def _check_units(r, i):
    if depth_mm(r["depth_m"]) is None:
        raise TableError(f"row {i}: depth_m = {r['depth_m']:.10g} is not a whole millimetre (rows are written in "
                         "the carrier's units)")
    if "air_temperature_k" in r:
        low, high = PLAUSIBLE_RANGES["air_temperature_k"]
        if not low < r["air_temperature_k"] <= high:  # also NaN
            raise TableError(f"row {i}: air_temperature_k = {r['air_temperature_k']:.10g}: outside the plausible "
                             f"range ({low:g}, {high:g}] K of the configuration's air temperature")
        if temperature_dk(r["air_temperature_k"]) is None:
            raise TableError(f"row {i}: air_temperature_k = {r['air_temperature_k']:.10g} is not a whole tenth of "
                             "a kelvin (rows are written in the carrier's units)")


def _check_setting(r, i, launcher, top):
    steps = _whole_steps(r["motor_steps"], i)
    if not 0 <= steps <= top:
        raise TableError(f"row {i}: motor_steps = {steps} outside the motor's range 0...{top}")
    r["motor_steps"] = steps
    angle, area = launcher.setting_at_steps(r["motor_steps"])
    if not math.isclose(r["angle_deg"], angle, rel_tol=CONSISTENCY_RTOL, abs_tol=1e-9):
        raise TableError(f"row {i}: angle_deg = {_g(r['angle_deg'])} does not match motor_steps = "
                         f"{r['motor_steps']} ({_g(angle)} deg at {_g(launcher.motor.deg_per_step)} deg/step)")
    if not math.isclose(r["area_mm2"], area, rel_tol=CONSISTENCY_RTOL, abs_tol=1e-9):
        raise TableError(f"row {i}: area_mm2 = {_g(r['area_mm2'])} does not match angle_deg = "
                         f"{_g(r['angle_deg'])} ({_g(area)} mm2 by the valve characteristic)")


def _check_order(previous, r, i):
    if not previous:
        return
    last = previous[-1]
    if ("air_temperature_k" in r) != ("air_temperature_k" in last):
        raise TableError(f"row {i}: air_temperature_k is given in some rows only")
    t, u, d, e = r.get("air_temperature_k"), last.get("air_temperature_k"), r["depth_m"], last["depth_m"]
    if t is not None and d == e:  # compared in the carrier's units: two rows in one unit are one input twice
        if temperature_dk(t) <= temperature_dk(u):
            raise TableError(f"row {i}: air_temperature_k = {t!r} is not greater than the previous row's {u!r} (row "
                             f"{i - 1}) at the same depth in whole tenths of a kelvin ({temperature_dk(t)} dK)")
    elif depth_mm(d) <= depth_mm(e):
        raise TableError(f"row {i}: depth_m = {d!r} is not greater than the previous row's {e!r} (row {i - 1}) in "
                         f"whole millimetres ({depth_mm(d)} mm), the carrier's unit: depths must increase strictly")


def _check_full_grid(rows):
    temps = [r["air_temperature_k"] for r in rows if r["depth_m"] == rows[0]["depth_m"]]
    depths = sorted({r["depth_m"] for r in rows})
    if len(rows) != len(depths) * len(temps) or any(
            [r["air_temperature_k"] for r in rows if r["depth_m"] == d] != temps for d in depths):
        raise TableError(f"a 2-D table needs every depth at the same air temperatures {temps}")
