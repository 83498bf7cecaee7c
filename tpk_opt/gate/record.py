"""The record of a check's verdict: what ``tpk-opt check --record`` writes, and the rule by which
``export`` and ``report`` (``--check-record``) take its verdict in place of running the gate again.

What a record holds (JSON, ``"kind": "tpk-opt check record"``, :data:`FORMAT_VERSION`): the
verdict (``PASS`` or ``FAIL``); the table's SHA-256 (of the file's bytes, as read: a copy matches,
an edit of one byte does not); the configuration the table was checked against by the one
configuration digest (:func:`tpk_opt.config.digest.launcher_digest`: the pinned configuration and
its valve characteristic as a table records them, so the digest the header and the JSON export state
of a table built with that configuration) and, where the characteristic is
a measured CSV, that file's SHA-256; the options of the check that change its verdict (the mode:
``midpoints``, ``complete`` or ``every-step``; robust or not, after the automatic robustness of a
robust table; the overload limit; the speed tolerance); tpk_opt's and CasADi's versions; the number
of points judged, the table-level problems and every point judged with what the report shows of it
(:data:`POINT_COLUMNS`). Not in the record: the gate's best safe setting at a point (its
``best_setting``: the violation it disproves says it in words) and the region a ``step-bound``
corner bounds (its ``bounds``: its note says it in words); ``tpk-opt check --json`` has both.

When it matches (:func:`mismatch`): a record is taken in place of the gate only when the check
it records is the check the command would run, or a stricter one where stricter is a proof:
the same tpk_opt and CasADi, the same table bytes, the same configuration digest (and valve
file), the same robustness, limit and speed tolerance (none of them is monotone: a lower limit or
a robust check narrows the best safe setting a point is judged against), and a complete check (a
``PASS`` of ``--every-step`` too, whose points include the complete check's; a ``FAIL`` only of
the complete check itself). A ``--midpoints`` record is never a proof. A record that matches
and says ``FAIL`` refuses the export as the gate would. Which configuration file or table path
was named, and ``--workers``, do not change the verdict and are not compared.

The record carries the SHA-256 of its own content (``record_sha256``): a damaged or hand-edited
record is refused. It is not a signature: whoever can write the file can write a record that
matches; the record saves the run of the gate for the pipeline that made it, it does not replace
the gate for a file from elsewhere.
"""
import hashlib
import inspect
import json
import math
from pathlib import Path

from tpk_opt.config.digest import launcher_digest
from tpk_opt.config.tablefile import validate
from tpk_opt.core.errors import InputError, TableError
from tpk_opt.core.textfile import read_text
from tpk_opt.gate.check import CheckPoint, CheckReport, check_table, json_figure
from tpk_opt.gate.pinned_config import claims_robustness

#: The record's ``kind``: what says a JSON file is a check record.
KIND = "tpk-opt check record"
#: The layout of the record this tpk_opt writes and reads.
FORMAT_VERSION = 1
#: The modes of a check, from the fewest points to the most (:func:`mode_of`).
MODES = ("midpoints", "complete", "every-step")
#: What a record keeps of each point judged (a :class:`~tpk_opt.gate.check.CheckPoint` less
#: ``best_setting`` and ``bounds``), one list per point in this order.
POINT_COLUMNS = ("kind", "depth_m", "pressure_bar", "air_temperature_k", "motor_steps", "area_mm2",
                 "exit_speed_mps", "peak_overload_g", "worst_overload_g", "expected_speed_mps", "speed_judged",
                 "violations", "notes")
#: The speed tolerance ``export`` and ``report`` judge with: :func:`~tpk_opt.gate.check.check_table`'s default.
SPEED_TOL_MPS = inspect.signature(check_table).parameters["speed_tol_mps"].default


def file_sha256(path):
    """SHA-256 of a file's bytes (hexadecimal), or ``None`` where it cannot be read (its reader says why)."""
    try:
        return hashlib.sha256(Path(path).read_bytes()).hexdigest()
    except OSError:
        return None


def read_digested(path, read):
    """``(read(), sha256 of the file at path)``, the digest taken before and after the read.

    Raises
    ------
    TableError
        The file changed while it was read: the digest would not be of what was read.
    """
    before = file_sha256(path)
    result = read()
    if file_sha256(path) != before:
        raise TableError(f"{path}: the file changed while it was read; try again")
    return result, before


def valve_file_sha256(launcher):
    """SHA-256 of the measured valve characteristic's CSV file (``None`` for the geometric one)."""
    return None if launcher.characteristic == "geometric" else file_sha256(launcher.characteristic)


def mode_of(report):
    """The mode of a :class:`~tpk_opt.gate.check.CheckReport`: one of :data:`MODES`."""
    return "midpoints" if not report.complete else "every-step" if report.every_step else "complete"


def make_record(report, table_path, table_sha256, launcher, source):
    """The record of a finished check (a JSON-ready dict, its ``record_sha256`` included).

    Parameters
    ----------
    report : CheckReport
        The verdict of :func:`~tpk_opt.gate.check.check_table`.
    table_path : str
        The table's file as named (said, not compared).
    table_sha256 : str
        SHA-256 of the bytes the check read (:func:`read_digested`).
    launcher : Launcher
        The configuration the table was checked against.
    source : str
        Where that configuration came from (said, not compared).

    Returns
    -------
    dict
    """
    import datetime

    import casadi

    from tpk_opt._version import __version__

    record = {
        "kind": KIND, "format_version": FORMAT_VERSION, "verdict": "PASS" if report.passed else "FAIL",
        "written_utc": datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%dT%H:%M:%SZ"),
        "table": {"path": str(table_path), "sha256": table_sha256},
        "configuration": {"source": str(source), "sha256": launcher_digest(launcher),
                          "valve_characteristic_sha256": valve_file_sha256(launcher)},
        "options": {"mode": mode_of(report), "robust": report.robust, "max_overload_g": report.max_overload_g,
                    "speed_tol_mps": report.speed_tol_mps, "trusted_table_config": report.trusted_table_config},
        "versions": {"tpk_opt": __version__, "casadi": casadi.__version__},
        "target_speed_mps": report.target_speed_mps, "n_points": len(report.points),
        "n_violations": len(report.violations()), "problems": list(report.problems),
        "point_columns": list(POINT_COLUMNS),
        "points": [[_encoded(getattr(p, c)) for c in POINT_COLUMNS] for p in report.points],
    }
    record["record_sha256"] = _content_sha256(record)
    return record


def _encoded(value):
    """A figure as JSON holds it (:func:`~tpk_opt.gate.check.json_figure`), a list as a list."""
    return list(value) if isinstance(value, (list, tuple)) else json_figure(value)


def _content_sha256(record):
    body = {k: v for k, v in record.items() if k != "record_sha256"}
    return hashlib.sha256(json.dumps(body, sort_keys=True, separators=(",", ":"), allow_nan=False)
                          .encode()).hexdigest()


def record_text(record):
    """The record as the file holds it: JSON, one point per line."""
    head = {k: v for k, v in record.items() if k not in ("point_columns", "points")}
    text = json.dumps(head, indent=2, allow_nan=False)[:-2]  # without the closing brace
    points = ",\n".join("    " + json.dumps(p, allow_nan=False) for p in record["points"])
    return (f'{text},\n  "point_columns": {json.dumps(record["point_columns"])},\n'
            f'  "points": [\n{points}\n  ]\n}}\n')


def summary(record):
    """``PASS, 41 points, complete`` (and ``, robust``): what a record says, in one phrase."""
    opts = record["options"]
    return f"{record['verdict']}, {record['n_points']} points, {opts['mode']}" + (", robust" if opts["robust"] else "")


def provenance(record, path):
    """Where a verdict taken from a record came from, in words (the report says it)."""
    return (f"the check record {path}: tpk-opt check of {record['table']['path']} against "
            f"{record['configuration']['source']}, {record['written_utc']} (tpk_opt {record['versions']['tpk_opt']}, "
            f"CasADi {record['versions']['casadi']}; {summary(record)}); its table and configuration digests "
            "match this report's, so the gate was not run again")


def read_record(path):
    """The check record in a file, its layout and its own digest verified.

    A record of another :data:`FORMAT_VERSION` is returned as it is (:func:`mismatch` says so: the
    gate runs).

    Raises
    ------
    InputError
        Not a record: unreadable, not JSON, not a check record, a field missing or of the wrong
        type, a verdict its points contradict, or content that does not match its ``record_sha256``
        (the message starts ``check_record = 'path': ``).
    """
    name = f"check_record = {str(path)!r}"
    text = read_text(path, "check_record", InputError)
    try:
        record = json.loads(text)
    except (json.JSONDecodeError, RecursionError) as exc:
        raise InputError(f"{name}: not JSON ({exc})") from None
    if not isinstance(record, dict) or record.get("kind") != KIND:
        raise InputError(f"{name}: not a check record (no \"kind\": \"{KIND}\"; `tpk-opt check --record` "
                         "writes one)")
    version = record.get("format_version")
    if not isinstance(version, int) or isinstance(version, bool):
        raise InputError(f"{name}: format_version is {version!r}, not a whole number")
    if version != FORMAT_VERSION:
        return record
    problem = _layout_problem(record)
    if problem is None and record.get("record_sha256") != _content_sha256(record):
        problem = "its content does not match its record_sha256 (damaged, or edited by hand)"
    if problem is not None:
        raise InputError(f"{name}: not a valid check record: {problem}")
    return record


def _number(v):
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _figure(v):
    return v is None or _number(v) or v in ("inf", "-inf", "nan")


def _hex(v):
    return isinstance(v, str) and len(v) == 64 and all(c in "0123456789abcdef" for c in v)


def _texts(v):
    return isinstance(v, list) and all(isinstance(s, str) for s in v)


def _text(v):
    return isinstance(v, str)


def _flag(v):
    return isinstance(v, bool)


def _count(v):
    return isinstance(v, int) and not isinstance(v, bool) and v >= 0


#: Every field of a record of this format and what it must be.
_LAYOUT = {
    "verdict": lambda v: v in ("PASS", "FAIL"), "written_utc": _text, "record_sha256": _hex,
    "table": {"path": _text, "sha256": _hex},
    "configuration": {"source": _text, "sha256": _hex, "valve_characteristic_sha256": lambda v: v is None or _hex(v)},
    "options": {"mode": lambda v: v in MODES, "robust": _flag, "max_overload_g": _number, "speed_tol_mps": _number,
                "trusted_table_config": _flag},
    "versions": {"tpk_opt": _text, "casadi": _text},
    "target_speed_mps": _number, "n_points": _count, "n_violations": _count, "problems": _texts,
    "point_columns": lambda v: v == list(POINT_COLUMNS), "points": lambda v: isinstance(v, list),
}
_COLUMN_TYPES = {"kind": _text, "depth_m": _number, "pressure_bar": _number, "air_temperature_k": _figure,
                 "motor_steps": lambda v: isinstance(v, int) and not isinstance(v, bool), "area_mm2": _number,
                 "exit_speed_mps": _figure, "peak_overload_g": _figure, "worst_overload_g": _figure,
                 "expected_speed_mps": _figure, "speed_judged": _flag, "violations": _texts, "notes": _texts}


def _layout_problem(record, layout=_LAYOUT, prefix=""):
    """The first field of ``record`` that is missing or not what :data:`_LAYOUT` says (text), or ``None``."""
    for key, want in layout.items():
        if key not in record:
            return f"{prefix}{key} is missing"
        if not isinstance(want, dict):
            problem = None if want(record[key]) else f"{prefix}{key} = {record[key]!r:.60} is not valid"
        elif isinstance(record[key], dict):
            problem = _layout_problem(record[key], want, f"{prefix}{key}.")
        else:
            problem = f"{prefix}{key} is not an object"
        if problem is not None:
            return problem
    if prefix:
        return None
    for i, point in enumerate(record["points"], 1):
        if not isinstance(point, list) or len(point) != len(POINT_COLUMNS) or not all(
                _COLUMN_TYPES[c](v) for c, v in zip(POINT_COLUMNS, point)):
            return f"points[{i}] is not a point of {len(POINT_COLUMNS)} columns (point_columns)"
    violations = len(record["problems"]) + sum(len(p[POINT_COLUMNS.index("violations")]) for p in record["points"])
    if record["n_points"] != len(record["points"]) or record["n_violations"] != violations:
        return (f"it says {record['n_points']} points and {record['n_violations']} violations, and holds "
                f"{len(record['points'])} and {violations}")
    if (record["verdict"] == "PASS") != (violations == 0):
        return f"its verdict {record['verdict']} and its {violations} violation(s) disagree"
    return None


def mismatch(record, table, table_sha256, launcher, robust=False):
    """Why a record is not the verdict of the check ``export`` and ``report`` would run, or ``None``.

    That check is :func:`~tpk_opt.gate.check.check_table` of ``table`` against ``launcher`` with its
    defaults: complete, the configuration's limit, a speed tolerance of :data:`SPEED_TOL_MPS`,
    robust with ``robust`` or where the table claims robustness.

    Parameters
    ----------
    record : dict
        A record from :func:`read_record`.
    table : Table
        The table the command was given.
    table_sha256 : str
        SHA-256 of the bytes it was read from (:func:`read_digested`).
    launcher : Launcher
        The pinned configuration.
    robust : bool
        The command asks for the robust check (``report --robust``).

    Returns
    -------
    str or None
        The first field that differs, in words (``None``: the record's verdict is the gate's).
    """
    import casadi

    from tpk_opt._version import __version__

    if record["format_version"] != FORMAT_VERSION:
        return f"format_version: the record's {record['format_version']}, this tpk_opt reads {FORMAT_VERSION}"
    versions, opts = record["versions"], record["options"]
    config = record["configuration"]
    for what, theirs, ours in (
            ("tool version: tpk_opt", versions["tpk_opt"], __version__),
            ("CasADi version", versions["casadi"], casadi.__version__),
            ("table SHA-256", record["table"]["sha256"], table_sha256),
            ("configuration digest", config["sha256"], launcher_digest(launcher)),
            ("valve characteristic file SHA-256", config["valve_characteristic_sha256"], valve_file_sha256(launcher))):
        if theirs != ours:
            return f"{what}: the record's {_short(theirs)}, here {_short(ours)}"
    if opts["mode"] == "midpoints":
        return "mode: the record's check is --midpoints (rows and midpoints only), not a proof"
    if opts["mode"] != "complete" and record["verdict"] == "FAIL":
        return f"mode: the record's FAIL is of --{opts['mode']}, not of the complete check"
    robust = robust or claims_robustness(table, validate(table, launcher))
    for what, theirs, ours in (("robust", opts["robust"], robust),
                               ("max overload [g]", opts["max_overload_g"], float(launcher.max_overload_g)),
                               ("speed tolerance [m/s]", opts["speed_tol_mps"], SPEED_TOL_MPS)):
        if theirs != ours:
            return f"{what}: the record's {theirs!r}, here {ours!r}"
    return None


def _short(value):
    """A digest as its first 12 digits (a version as it is)."""
    return f"{value[:12]}..." if _hex(value) else repr(value)


def report_of(record):
    """The :class:`~tpk_opt.gate.check.CheckReport` a record holds (its points less what
    :data:`POINT_COLUMNS` leaves out: ``best_setting`` and ``bounds`` are ``None``)."""
    points = [CheckPoint(**{c: float(v) if isinstance(v, str) and c != "kind" else v
                            for c, v in zip(POINT_COLUMNS, row)}) for row in record["points"]]
    opts = record["options"]
    return CheckReport(points, list(record["problems"]), opts["max_overload_g"], record["target_speed_mps"],
                       opts["speed_tol_mps"], opts["robust"], opts["mode"] == "every-step",
                       opts["trusted_table_config"], opts["mode"] != "midpoints", record["configuration"]["sha256"])
