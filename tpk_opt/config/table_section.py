"""The ``[table]`` section of a configuration: the launcher's range of operating points, written once.

``depths`` or ``pressures`` (one of them: the grid of a table) and ``temperatures`` (a 2-D table's
air temperatures), each ``"LO:HI:STEP"`` as the command-line flags take it (m, bar, K). ``table``,
``design`` and ``check`` take the range from here when no flag gives one (a flag overrides its key).
The section describes where the launcher is used, not the launcher: it is not part of the
:class:`~tpk_opt.config.params.Launcher`, nor of a table's ``meta.config`` or its digest.
"""
import difflib
import math
import tomllib
from pathlib import Path

from tpk_opt.core.errors import ConfigError

#: The keys of ``[table]`` -> (the flag that overrides it, its unit).
TABLE_KEYS = {"depths": ("--depths", "m"), "pressures": ("--pressures", "bar"),
              "temperatures": ("--temperatures", "K")}


def table_section(body: object, source: str) -> dict[str, str]:
    """``{key: "LO:HI:STEP"}`` of a ``[table]`` section, validated (a :class:`ConfigError` in one line
    naming ``table.<key>``: an unknown key, a value that is not ``LO:HI:STEP``, depths and pressures
    both given)."""
    if not isinstance(body, dict):
        raise ConfigError(f"{source}: [table] must be a table of keys, got {body!r}")
    out = {}
    for key, value in body.items():
        if key not in TABLE_KEYS:
            hint = difflib.get_close_matches(key, TABLE_KEYS, n=1)
            raise ConfigError(f"{source}: unknown key table.{key}"
                              + (f" (did you mean table.{hint[0]}?)" if hint else ""))
        out[key] = _span(key, value)
    if "depths" in out and "pressures" in out:
        raise ConfigError(f"table.pressures = {out['pressures']!r}: not with table.depths (a table's grid is one "
                          "of them)")
    return out


def _span(key, value):
    unit = TABLE_KEYS[key][1]
    expected = f'expected "LO:HI:STEP" [{unit}], three numbers with LO <= HI and STEP > 0'
    if not isinstance(value, str):
        raise ConfigError(f"table.{key} = {value!r}: {expected}")
    try:
        low, high, step = (float(v) for v in value.split(":"))
    except ValueError:
        raise ConfigError(f"table.{key} = {value!r}: {expected}") from None
    if not all(math.isfinite(v) for v in (low, high, step)) or step <= 0 or high < low:
        raise ConfigError(f"table.{key} = {value!r}: {expected}")
    return value.strip()


def read_table_section(path: str | Path) -> dict[str, str]:
    """The ``[table]`` section of the TOML file ``path`` (``{}`` without one), validated."""
    from tpk_opt.core.textfile import read_text

    try:
        data = tomllib.loads(read_text(Path(path), "path", ConfigError))
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"path = {str(path)!r}: invalid TOML ({exc})") from None
    return table_section(data["table"], str(path)) if "table" in data else {}
