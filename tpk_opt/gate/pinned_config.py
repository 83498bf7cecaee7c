"""What the gate compares before it simulates: the table's metadata against the pinned configuration.

The gate takes physics, limits, tolerance box and valve characteristic from
the configuration it is given (``--config``, or the embedded defaults), never
from the table. The table's ``meta`` must agree with that configuration key by
key (a measured valve characteristic by its embedded points and SHA-256, not
by its file path), and its rows must be exactly the grid ``meta.grid``
declares: the requested depths plus the inserted ones.
"""
import atexit
import math
import shutil
import tempfile
from pathlib import Path

from tpk_opt.config.carrier import INTERPOLATION
from tpk_opt.config.digest import valve_meta, valve_points_sha256
from tpk_opt.config.keys import ADDED_KEYS
from tpk_opt.config.params import Launcher
from tpk_opt.config.tablefile import FORMAT_VERSION, ROBUST_COLUMNS
from tpk_opt.core.errors import ConfigError, TableError
from tpk_opt.core.status import Status

#: Relative tolerance of a numeric key of the table's metadata against the configuration [-].
META_RTOL = 1e-12


def require_meta(meta):
    """Raise :class:`TableError` unless the table carries metadata of this format version."""
    if not meta:
        raise TableError("the table carries no metadata (no '# meta:' line): the gate cannot verify what it was "
                         "built for or that it is complete")
    version = meta.get("format_version")
    if version != FORMAT_VERSION:
        raise TableError(f"meta.format_version = {version!r}: this gate reads format {FORMAT_VERSION} "
                         "(rebuild the table with this tpk_opt)")
    for key in ("config", "limits", "motor", "valve", "grid"):
        if not isinstance(meta.get(key), dict):
            raise TableError(f"meta.{key} is missing or not an object")
    for key in ("requested_depths_m", "inserted_depths_m"):
        values = meta["grid"].get(key)
        if not isinstance(values, list) or not all(
                isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in values):
            raise TableError(f"meta.grid.{key} is missing or not a list of finite numbers")
    for sec, body in meta["config"].items():
        if not isinstance(body, dict):
            raise TableError(f"meta.config.{sec} is not an object")


def _same(a, b):
    if isinstance(a, bool) or isinstance(b, bool) or isinstance(a, str) or isinstance(b, str):
        return a == b
    if isinstance(a, (int, float)) and isinstance(b, (int, float)):
        return math.isclose(a, b, rel_tol=META_RTOL, abs_tol=0.0)
    return a == b


def _compare(prefix, table, expected):
    out = []
    for key, want in expected.items():
        have = table.get(key, "<missing>") if isinstance(table, dict) else "<missing>"
        if isinstance(want, dict):
            out += _compare(f"{prefix}{key}.", have if isinstance(have, dict) else {}, want)
        elif isinstance(want, list):
            if not isinstance(have, list) or len(have) != len(want) or not all(map(_same, have, want)):
                out.append(f"{prefix}{key}: the table's differs from the configuration's")
        elif not _same(have, want):
            out.append(f"{prefix}{key}: table {have!r}, configuration {want!r}")
    if isinstance(table, dict):
        out += [f"{prefix}{key}: in the table, not a key of the configuration" for key in table if key not in expected]
    return out


def meta_differences(meta, launcher, robust=False):
    """Every difference between a table's metadata and the configuration, one line each.

    Parameters
    ----------
    meta : dict
        The table's metadata (validated by :func:`require_meta`).
    launcher : Launcher
        The pinned configuration.
    robust : bool
        Also compare the tolerance box (``meta.tolerances``).
    """
    config = launcher.to_dict()
    table_config = {sec: dict(body) if isinstance(body, dict) else body for sec, body in meta["config"].items()}
    # the characteristic is compared by content (meta.valve), not by the path it was read from; the
    # [uncertainty] distributions do not enter a table (only Monte Carlo and reliability use them)
    config["valve"].pop("characteristic")
    config.pop("uncertainty", None)
    if isinstance(table_config.get("valve"), dict):
        table_config["valve"].pop("characteristic", None)
    table_config.pop("uncertainty", None)
    # a key added after the table's format (the main valve's opening time) is recorded only where it is
    # not at the value its absence means
    _with_added_keys(table_config)
    out = _compare("meta.config.", table_config, config)
    out += _compare("meta.valve.", meta["valve"], valve_meta(launcher))
    out += _compare("meta.limits.", {k: meta["limits"].get(k, "<missing>") for k in
                                     ("target_speed_mps", "max_overload_g")},
                    {"target_speed_mps": launcher.target_speed_mps, "max_overload_g": launcher.max_overload_g})
    out += _compare("meta.motor.", meta["motor"], {"deg_per_step": launcher.motor.deg_per_step,
                                                   "max_steps": launcher.max_motor_steps})
    if meta.get("interpolation") != INTERPOLATION:
        out.append(f"meta.interpolation: the table assumes {meta.get('interpolation')!r}; the gate checks "
                   f"{INTERPOLATION!r}")
    if robust and "tolerances" in meta:
        tolerances = dict(meta["tolerances"]) if isinstance(meta["tolerances"], dict) else meta["tolerances"]
        _with_added_keys({"tolerances": tolerances})
        out += _compare("meta.tolerances.", tolerances, config["tolerances"])
    return out


def _with_added_keys(sections):
    """Fill in, in place, the :data:`~tpk_opt.config.keys.ADDED_KEYS` a table's sections do not record
    (their absence means that value)."""
    for (sec, key), value in ADDED_KEYS.items():
        if isinstance(sections.get(sec), dict):
            sections[sec].setdefault(key, value)


def grid_differences(meta, rows):
    """Rows missing from, or not declared by, ``meta.grid`` (requested plus inserted depths)."""
    grid = meta["grid"]
    declared = sorted({float(v) for key in ("requested_depths_m", "inserted_depths_m") for v in grid[key]})
    present = sorted({r["depth_m"] for r in rows})
    out = []
    i = j = 0
    while i < len(declared) or j < len(present):
        if j == len(present) or (i < len(declared) and declared[i] < present[j]
                                 and not math.isclose(declared[i], present[j], rel_tol=1e-9, abs_tol=1e-9)):
            out.append(f"meta.grid declares a row at depth {declared[i]:.10g} m that the table does not have")
            i += 1
        elif i == len(declared) or not math.isclose(declared[i], present[j], rel_tol=1e-9, abs_tol=1e-9):
            out.append(f"the row at depth {present[j]:.10g} m is not in meta.grid")
            j += 1
        else:
            i, j = i + 1, j + 1
    temps = grid.get("temperatures_k")
    if temps is not None or "air_temperature_k" in rows[0]:
        have = sorted({r.get("air_temperature_k") for r in rows if r["depth_m"] == rows[0]["depth_m"]},
                      key=lambda t: (t is None, t))
        if not isinstance(temps, list) or len(temps) != len(have) or not all(map(_same, temps, have)):
            out.append(f"the rows' air temperatures {have} differ from meta.grid.temperatures_k {temps!r}")
        parts = [grid.get(k) for k in ("requested_temperatures_k", "inserted_temperatures_k")]
        if any(p is not None for p in parts):  # tables before the 2-D refinement do not have them
            declared = sorted(float(v) for p in parts if isinstance(p, list) for v in p)
            if not all(isinstance(p, list) for p in parts) or len(declared) != len(have) or not all(
                    map(_same, declared, have)):
                out.append(f"meta.grid's requested and inserted air temperatures {declared} are not the rows' "
                           f"{have}")
    return out


#: The temporary folder (made once) of the measured characteristics embedded in tables' metadata.
_EMBEDDED: list[Path] = []


def table_launcher(table) -> Launcher:
    """The launcher a table says it was built with (``meta.config``; opt-in, ``--trust-table-config``).

    A measured valve characteristic is rebuilt from the points embedded in
    ``meta.valve`` (its SHA-256 verified), not read from the recorded path.

    Raises
    ------
    TableError
        No usable metadata, or an invalid configuration in it.
    """
    require_meta(table.meta)
    config = {sec: dict(body) for sec, body in table.meta["config"].items() if isinstance(body, dict)}
    valve = table.meta["valve"]
    if valve.get("characteristic") == "measured":
        angles, areas = valve.get("angles_deg"), valve.get("areas_mm2")
        if not isinstance(angles, list) or not isinstance(areas, list) or len(angles) != len(areas):
            raise TableError("meta.valve: a measured characteristic needs angles_deg and areas_mm2 lists")
        points = {"angles_deg": angles, "areas_mm2": areas}
        if valve_points_sha256(points) != valve.get("sha256"):
            raise TableError("meta.valve: the embedded characteristic does not match its SHA-256")
        if not _EMBEDDED:
            _EMBEDDED.append(Path(tempfile.mkdtemp(prefix="tpk_opt_valve_")))
            atexit.register(shutil.rmtree, _EMBEDDED[0], True)
        path = _EMBEDDED[0] / f"{valve['sha256'][:16]}.csv"
        path.write_text("angle_deg,area_mm2\n" + "".join(f"{a!r},{b!r}\n" for a, b in zip(angles, areas)))
        config.setdefault("valve", {})["characteristic"] = str(path)
    try:
        return Launcher.from_dict(config, source="the table's meta.config")
    except (ConfigError, TypeError) as exc:
        raise TableError(str(exc)) from None


#: Statuses that only a robust table writes.
ROBUST_STATUSES = (Status.ROBUST_LIMITED, Status.ROBUST_INFEASIBLE)


def claims_robustness(table, rows):
    """True when the table says it is robust (meta, a robust column in any row, or a status)."""
    return bool(table.meta.get("robust")) or any(c in r for r in rows for c in ROBUST_COLUMNS) or any(
        r["status"] in ROBUST_STATUSES for r in rows)


def structural_problems(table, rows, launcher, robust=False):
    """What the gate finds wrong with a table before it simulates anything (one line each): its ``meta``
    against the pinned configuration (:func:`meta_differences`, robust where asked or where the table
    claims it, :func:`claims_robustness`) and its rows against ``meta.grid`` (:func:`grid_differences`).
    ``check`` lists them as ``table:`` lines; ``export`` refuses a table that has any."""
    robust = robust or claims_robustness(table, rows)
    return meta_differences(table.meta, launcher, robust) + grid_differences(table.meta, rows)
