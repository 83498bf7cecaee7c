"""The valve-angle lookup table: depth -> area -> ball-valve angle -> motor steps.

Every row is the series-2 NLP's solution (:mod:`tpk_opt.optimiser.optimize`; all rows
together, :func:`~tpk_opt.optimiser.methods.solve_settings`), then quantised to whole motor
steps and evaluated again at the rounded setting (exact exit and Hermite peak
of the design path, within 1e-4 m/s and 1e-3 g of the adaptive simulation
near the target, see tests): the row's ``area_mm2``, ``exit_speed_mps``,
``peak_overload_g``, ``peak_pressure_bar`` and ``exit_time_s`` are those of
the setting the motor can really apply. Rounding goes to whichever
neighbouring step meets the overload limit with the exit speed closest to the
target (more steps close the valve, so the safe side is up);
``optimal_area_mm2`` keeps the continuous optimum.

Unless ``refine=False``, rows are inserted where the carrier's interpolation
between two rows would miss (:mod:`tpk_opt.tables.refine`); ``meta.grid`` records
the requested and the inserted depths. A row the optimiser cannot settle is
written with an honest status, never dropped, and never aborts the table.
"""
import math
import warnings
from collections.abc import Callable
from typing import cast

import numpy as np

from tpk_opt.config.carrier import round_depth_m, round_temperature_k
from tpk_opt.config.digest import configuration_record
from tpk_opt.config.environment import depth_to_pressure_bar, pressure_to_depth_m
from tpk_opt.config.params import Launcher
from tpk_opt.config.tablefile import ALL_COLUMNS, Table, TableRow, table_meta
from tpk_opt.core.errors import ConfigError, InputError, NoSafeSettingWarning
from tpk_opt.core.status import Status
from tpk_opt.designpath.discretisation import N_INTERVALS
from tpk_opt.tables.refine import solve_columns
from tpk_opt.tables.refine_2d import refine_2d
from tpk_opt.tables.refine_stairs import refine_depths
from tpk_opt.tables.row_workers import building_with

#: How the rows were found (recorded in ``meta.method``).
METHOD = (f"NLP on RK4 single shooting ({N_INTERVALS} intervals): IPOPT, or Newton at its zero-residual optimum, "
          "or a scan of the openings where IPOPT cannot settle a row; rows evaluated at the rounded motor steps "
          "(exact exit, Hermite peak)")
#: Rows at most in one table.
MAX_ROWS = 100000


def parse_range(text, name):
    """``"LO:HI:STEP"`` -> inclusive array; :class:`InputError` naming ``name``."""
    try:
        lo, hi, step = (float(v) for v in str(text).split(":"))
    except ValueError:
        raise InputError(f"{name} {text!r}: expected LO:HI:STEP, three numbers") from None
    if not all(math.isfinite(v) for v in (lo, hi, step)) or step <= 0 or hi < lo:
        raise InputError(f"{name} {text!r}: need finite LO <= HI and STEP > 0")
    count = (hi - lo) / step
    n = int(round(count)) + 1 if abs(count - round(count)) < 1e-9 else int(math.floor(count)) + 1
    if n > MAX_ROWS:
        raise InputError(f"{name} {text!r}: {n} rows is too many (at most {MAX_ROWS})")
    if max(abs(lo), abs(hi)) > 1e15:
        raise InputError(f"{name} {text!r}: values beyond 1e15 are no operating points")
    return np.round(lo + step * np.arange(n), 12)


def operating_points(launcher, pressures_bar=None, depths_m=None):
    """``(depths_m, pressures_bar)`` arrays in depth order from either grid.


    Raises
    ------
    InputError
        A negative depth, a pressure below the surface pressure or at/above
        the cylinder charge, a repeated point (names ``depths_m`` or ``pressures_bar``).
    """
    if depths_m is not None:
        name = "depths_m"
        depths = np.atleast_1d(np.asarray(depths_m, float))
        bad = depths[~np.isfinite(depths) | (depths < 0)]
        if bad.size:
            raise InputError(f"depths_m: depths must be finite and >= 0, got {bad[0]}")
        pressures = np.atleast_1d(depth_to_pressure_bar(depths, *launcher.sea))
    else:
        name = "pressures_bar"
        pressures = np.atleast_1d(np.asarray([2.0 + i for i in range(10)] if pressures_bar is None else pressures_bar,
                                             float))
        if np.any(~np.isfinite(pressures)) or np.any(pressures < launcher.surface_pressure_bar):
            bad = pressures[~np.isfinite(pressures) | (pressures < launcher.surface_pressure_bar)][0]
            raise InputError(f"pressures_bar: {bad:.6g} bar is below the surface pressure "
                             f"sea.surface_pressure_bar = {launcher.surface_pressure_bar} (a depth above the sea)")
        depths = np.atleast_1d(pressure_to_depth_m(pressures, *launcher.sea))
    if not len(depths):
        raise InputError(f"{name}: no operating points")
    if np.any(pressures >= launcher.cylinder_pressure_bar):
        bad = pressures[pressures >= launcher.cylinder_pressure_bar][0]
        raise InputError(f"{name}: outboard pressure {bad:.6g} bar is not below the cylinder charge "
                         f"launcher.cylinder_pressure_bar = {launcher.cylinder_pressure_bar}")
    order = np.argsort(depths, kind="stable")
    depths, pressures = depths[order], pressures[order]
    if np.any(np.diff(depths) <= 0):
        raise InputError(f"{name}: repeated operating point at depth {depths[np.argmax(np.diff(depths) <= 0)]:.6g} m")
    return depths, pressures


def build_table(launcher: Launcher, pressures_bar=None, depths_m=None, progress: Callable[[str], None] | None = None,
                grid: dict | None = None, robust: bool = False, temperatures_k=None, refine: bool = True,
                workers: int = 1) -> Table:
    """Build the lookup table.

    Parameters
    ----------
    launcher : Launcher
    pressures_bar : sequence of float, optional
        Outboard pressures [bar] (default 2, 3, ..., 11: the thesis's series 2).
    depths_m : sequence of float, optional
        Depths [m] instead of pressures (hydrostatics of the ``[sea]`` settings).
        Either grid's depths are rounded to whole millimetres, the carrier's
        unit in which rows are written (the pressures follow the rounded depths).
    progress : callable, optional
        Called with a line of text per stage.
    grid : dict, optional
        Description of the requested grid for the metadata (e.g. ``{"depths_m": "10:98:1"}``).
    robust : bool
        Keep every corner of the ``[tolerances]`` box under the overload limit
        (:mod:`tpk_opt.tables.robust`); adds ``worst_overload_g``, ``speed_min_mps``,
        ``speed_max_mps``.
    temperatures_k : sequence of float, optional
        Cylinder air temperatures [K]: a 2-D table with a row per depth and
        temperature (``air_temperature_k`` column), depth-major; rounded to
        whole tenths of a kelvin (the carrier's unit).
    refine : bool
        Insert rows where the carrier's interpolation would miss (:mod:`tpk_opt.tables.refine`).
    workers : int
        Processes that solve the rows (:mod:`tpk_opt.tables.row_workers`; default 1: this one).

    Returns
    -------
    Table
        Rows in depth order; rows the launcher cannot serve are flagged by
        their ``status``, never dropped.
    """
    depths, _ = operating_points(launcher, pressures_bar, depths_m)
    # rows are written in the carrier's units (tablefile.FORMAT_VERSION): whole millimetres, the
    # pressures those of the rounded depths
    depths = round_depth_m(depths)
    if np.any(np.diff(depths) <= 0):
        raise InputError(f"{'depths_m' if depths_m is not None else 'pressures_bar'}: two operating points round to "
                         f"the same millimetre ({depths[np.argmax(np.diff(depths) <= 0)]:.3f} m)")
    temps = None if temperatures_k is None else [round_temperature_k(float(t)) for t in temperatures_k]
    if temps is not None and len(set(temps)) != len(temps):
        raise InputError(f"temperatures_k: two temperatures round to the same tenth of a kelvin ({temps})")
    variants = [launcher] if temps is None else [_at_temperature(launcher, t) for t in temps]
    requested_temps = None if temps is None else list(temps)
    inserted_temps = []
    with building_with(validate_workers(workers)):
        columns = solve_columns(variants, depths, robust)
        if progress:
            progress(f"table: {len(depths)} depths x {len(variants)} air temperature(s) solved")
        if refine and temps is not None:
            inserted, inserted_temps = refine_2d(lambda t: _at_temperature(launcher, t), variants, temps, columns,
                                                 robust, progress)
        else:
            inserted = refine_depths(variants, columns, robust, progress) if refine else []
    rows: list[TableRow] = []
    for d in sorted(columns):
        for j, (_, row) in enumerate(columns[d]):
            if temps is not None:
                row["air_temperature_k"] = temps[j]
            rows.append(cast(TableRow, {c: row[c] for c in ALL_COLUMNS if c in row}))
    meta = table_meta(launcher, {**(grid or {}), "requested_depths_m": [float(d) for d in depths],
                                 "inserted_depths_m": inserted, "refined": bool(refine),
                                 **({"temperatures_k": temps, "requested_temperatures_k": requested_temps,
                                     "inserted_temperatures_k": inserted_temps} if temps is not None else {})},
                      METHOD)
    meta["robust"] = bool(robust)
    if robust:
        meta["tolerances"] = configuration_record(launcher)["config"]["tolerances"]
    if progress:
        counts: dict[str, int] = {}
        for r in rows:
            counts[r["status"]] = counts.get(r["status"], 0) + 1
        progress(f"table: {len(rows)} rows ({len(inserted)} inserted): "
                 + ", ".join(f"{n} {s}" for s, n in counts.items()))
    table = Table(meta, rows)
    unsafe = no_safe_setting_rows(table)
    if unsafe:
        warnings.warn(f"no safe setting (status no-safe-setting: every step count that gets the vehicle out is over "
                      f"the {launcher.max_overload_g:g} g limit) at {where(unsafe)}: do not fire there; the firmware "
                      "export gives its do-not-fire code at those rows and between them and their neighbours",
                      NoSafeSettingWarning, stacklevel=2)
    return table


def validate_workers(workers):
    """``workers`` as an int >= 1, else :class:`~tpk_opt.core.errors.InputError` naming it."""
    if isinstance(workers, bool) or not isinstance(workers, (int, np.integer)) or not 1 <= workers <= 1024:
        raise InputError(f"workers = {workers!r}: must be a whole number in [1, 1024]")
    return int(workers)


def failed_rows(table):
    """The rows of a table whose status is ``solver-failed``."""
    return [r for r in table.rows if r["status"] == Status.SOLVER_FAILED]


def no_safe_setting_rows(table):
    """The rows of a table whose status is ``no-safe-setting`` (the carrier must not fire there)."""
    return [r for r in table.rows if r["status"] == Status.NO_SAFE_SETTING]


def where(rows):
    """The depths (and air temperatures) of rows, in words: ``250.00, 260.00 m`` or, in a 2-D table,
    ``250.00 m (278.0, 293.0 K), 260.00 m (278.0 K)``."""
    by_depth = {}
    for r in rows:
        by_depth.setdefault(r["depth_m"], []).append(r.get("air_temperature_k"))
    if all(t is None for temps in by_depth.values() for t in temps):
        return ", ".join(f"{d:.2f}" for d in by_depth) + " m"
    return ", ".join(f"{d:.2f} m (" + ", ".join(f"{t:.1f}" for t in temps) + " K)" for d, temps in by_depth.items())


def _at_temperature(launcher, temp):
    try:
        return launcher.replace(air_temperature_k=temp)
    except ConfigError as exc:
        raise InputError(f"temperatures_k: {temp:g} K: {exc}") from None


def fine_grid_needed(launcher, depth_m):
    """``(needed, reason)``: whether a table down to ``depth_m`` [m] runs the design path's fine grid
    (:data:`~tpk_opt.designpath.shooting.FINE_INTERVALS`: rows that miss the target slowly, past the
    launcher's reach), judged by its deepest row alone (solved here, about a second): a guess for
    what to compile, never a proof (a launcher slow at an intermediate depth only is missed, and then
    runs that grid in the virtual machine: slower, the same table)."""
    from tpk_opt.tables.adaptive_launches import is_slow

    row = build_table(launcher, depths_m=[float(depth_m)], refine=False).rows[0]
    speed = "" if row["exit_speed_mps"] is None else f" at {row['exit_speed_mps']:.2f} m/s"
    needed = is_slow(row, launcher.target_speed_mps)
    return needed, (f"the deepest row, {depth_m:g} m, is {row['status']}{speed}: "
                    + ("slow rows run the fine grid too" if needed else "the default grid serves the table"))

