"""What every ``tpk-opt`` command shares: usage errors, output, the launcher, the operating point."""
from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
import re
import sys
import threading
import time
from collections.abc import Callable, Iterator, Mapping
from pathlib import Path
from typing import IO, TYPE_CHECKING, Any

from tpk_opt.config.environment import depth_to_pressure_bar, pressure_to_depth_m
from tpk_opt.config.params import Launcher
from tpk_opt.core.errors import ConfigError, OutputError

if TYPE_CHECKING:
    from tpk_opt.config.tablefile import Table
    from tpk_opt.gate.check import CheckReport

EXIT_OK, EXIT_VIOLATION, EXIT_BAD_INPUT, EXIT_SOLVER = 0, 1, 2, 3


class UsageError(Exception):
    """A bad flag or flag value: one line on stderr, exit 2."""


def finite(text: str) -> float:
    """argparse type: a finite float."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"not a finite number: {text!r}")
    return value


def log(args: argparse.Namespace, line: str) -> None:
    """A progress line on stderr (silent with ``--quiet``)."""
    if not getattr(args, "quiet", False):
        print(line, file=sys.stderr, flush=True)


class Progress:
    """Progress lines on stderr: a bar redrawn in place on a terminal, sparse lines elsewhere.

    Lines that carry a count ``k/N`` are the steps of one long job: on a
    terminal they redraw one line with a bar; off a terminal only about every
    tenth of the job is printed, and nothing at all for a job that is over
    within :data:`QUIET_S` seconds. Other lines are printed as they come.
    Work that says nothing for :data:`HEARTBEAT_S` seconds (a long solve or integration inside the
    library) gets a line saying it is still going, how long it has run and what it last said.
    """

    QUIET_S = 1.0
    HEARTBEAT_S = 15.0
    _COUNT = re.compile(r"(\d+)/(\d+)")

    def __init__(self, stream: IO[str] | None = None, label: str = "tpk-opt") -> None:
        self.stream = stream or sys.stderr
        self.tty = self.stream.isatty()
        self.start = self.heard = time.monotonic()
        self.drawn = False
        self.shown = False
        self.label = label
        self.last: str | None = None  # the last line heard
        self.lock = threading.Lock()
        self.stopped = threading.Event()
        _LIVE.append(self)
        threading.Thread(target=self._heartbeat, name="tpk-opt progress", daemon=True).start()

    def __call__(self, line: str) -> None:
        with self.lock:
            self.heard, self.last = time.monotonic(), line
            self._line(line)

    def _line(self, line):
        m = self._COUNT.search(line)
        if m is None:
            self._end_bar()
            print(line, file=self.stream, flush=True)
            return
        done, total = int(m.group(1)), max(int(m.group(2)), 1)
        if time.monotonic() - self.start < self.QUIET_S and not self.shown:
            return
        self.shown = True
        if self.tty:
            width = 24
            bar = "#" * (width * done // total)
            self.stream.write(f"\r[{bar:<{width}}] {line[:100]:<100}")
            self.stream.flush()
            self.drawn = True
            if done == total:
                self._end_bar()
        elif done == total or done % max(1, total // 10) == 0:
            print(line, file=self.stream, flush=True)

    def _heartbeat(self):
        while not self.stopped.wait(min(1.0, self.HEARTBEAT_S)):
            with self.lock:
                now = time.monotonic()
                if now - self.heard < self.HEARTBEAT_S or self.stopped.is_set():
                    continue
                self.heard = now
                self._end_bar()
                print(f"{self.label}: still working, {now - self.start:.0f} s so far"
                      + (f" (last: {self.last})" if self.last else ""), file=self.stream, flush=True)

    def stop(self) -> None:
        """No more heartbeat lines (the command is over)."""
        self.stopped.set()
        with contextlib.suppress(ValueError):
            _LIVE.remove(self)

    def _end_bar(self):
        if self.drawn:
            self.stream.write("\n")
            self.drawn = False


#: The :class:`Progress` of the running command (stopped when it ends: :func:`stop_progress`).
_LIVE: list[Progress] = []


def _hold_progress():
    """Before a fork (a worker process): no heartbeat is halfway through a line, whose stream lock the
    child would inherit held."""
    for live in list(_LIVE):
        live.lock.acquire()


def _release_progress():
    for live in list(_LIVE):
        with contextlib.suppress(RuntimeError):
            live.lock.release()


if hasattr(os, "register_at_fork"):
    os.register_at_fork(before=_hold_progress, after_in_parent=_release_progress, after_in_child=_release_progress)


def stop_progress() -> None:
    """Stop every :class:`Progress` the command made (``tpk_opt.cli.main`` calls it as a command ends)."""
    for live in list(_LIVE):
        live.stop()


@contextlib.contextmanager
def progress_stops() -> Iterator[None]:
    """The command's progress lines (and their heartbeat) end with it, however it ends."""
    try:
        yield
    finally:
        stop_progress()


def progress(args: argparse.Namespace) -> Progress | None:
    """The progress callback of a command (``None`` with ``--quiet``)."""
    return None if getattr(args, "quiet", False) else Progress(label=f"{getattr(args, 'command', 'tpk-opt')}")


#: The ``kind`` of a ``--json`` error object by exception class name (else ``"error"``).
_KINDS = {"ConfigError": "config", "InputError": "input", "TableError": "table", "OutputError": "output",
          "CacheError": "cache"}
_FLAG = re.compile(r"\b(?:argument|unrecognized arguments:) (-{1,2}[\w-]+|[A-Za-z_][\w.]*)")
_KEY = re.compile(r"(?:^|[\s(])([a-z][a-z0-9_]*\.[a-z][a-z0-9_]*)(?= = |[\s,;)]|$)")


def error_kind(exc: BaseException) -> str:
    """The ``kind`` of the error object of ``exc`` (a :class:`~tpk_opt.core.errors.TpkError`)."""
    return next((_KINDS[c.__name__] for c in type(exc).__mro__ if c.__name__ in _KINDS), "error")


def error_object(kind: str, line: str) -> dict[str, str]:
    """The ``--json`` error object of a command that failed with ``line`` (its one line on stderr):
    ``kind`` (usage, config, input, table, output, cache, solver, error), ``message`` and the ``flag``
    or the configuration ``key`` the line names, where it names one."""
    message = re.sub(r"^tpk-opt(?: [\w-]+)?: (?:error: )?", "", line)
    out = {"kind": kind, "message": message}
    if (flag := _FLAG.search(line)) is not None:
        out["flag"] = flag.group(1)
    elif kind == "config" and (key := _KEY.search(message)) is not None:
        out["key"] = key.group(1)
    return out


def failed(wants_json: bool, kind: str, line: str, code: int) -> int:
    """A command that fails: ``line`` on stderr and, with ``--json``, the :func:`error_object` on stdout;
    returns ``code``."""
    print(line, file=sys.stderr)
    if wants_json:
        print(json.dumps({"error": error_object(kind, line)}, indent=2))
    return code


def emit(args: argparse.Namespace, payload: Any, text: str) -> None:
    """The result: JSON on stdout with ``--json``, else the text."""
    if args.json:
        print(json.dumps(payload, indent=2, allow_nan=False))
    else:
        print(text)


def violation_lines(report: CheckReport) -> list[str]:
    """The lines of a :class:`~tpk_opt.gate.check.CheckReport`'s violations, as ``check`` lists them: the
    point (kind, depth, pressure, temperature, steps), or ``table:`` for a table-level problem."""
    return [(f"{p.kind} at depth {p.depth_m:.2f} m ({p.pressure_bar:.4g} bar, "
             + ("" if p.air_temperature_k is None else f"{p.air_temperature_k:.1f} K, ")
             + f"{p.motor_steps} steps): " if p else "table: ") + v for p, v in report.violations()]


def output_path(args: argparse.Namespace, flag: str, value: str | Path | None) -> Path | None:
    """``value`` (a file to write) checked before any work (:func:`tpk_opt.core.outfile.check_target`):
    not a directory, FIFO or device, in a directory that exists and is writable."""
    from tpk_opt.core.outfile import check_target

    if value is None:
        return None
    try:
        check_target(value, flag)
    except OutputError as exc:
        raise flag_error(args, exc, {flag: flag}) from None
    return Path(value)


def write_output(args: argparse.Namespace, path: str | Path, data: str | bytes, what: str, flag: str = "-o") -> None:
    """Write ``data`` (text or bytes) to ``path`` by the one safe writer and say so; a failure is a
    usage error naming ``flag`` (one line, exit 2, no temporary file left)."""
    from tpk_opt.core.interrupt import raise_if_received
    from tpk_opt.core.outfile import write_file

    raise_if_received()  # an interrupted command writes no result (a call it interrupted may have "failed")
    try:
        write_file(path, data, flag)
    except OutputError as exc:
        raise flag_error(args, exc, {flag: flag}) from None
    log(args, f"{args.command}: wrote {what} to {path}")


def write_table(args: argparse.Namespace, table: Table, path: str | Path, fmt: str | None = None,
                flag: str = "-o") -> None:
    """:meth:`tpk_opt.config.tablefile.Table.write` with its failure as a usage error naming ``flag``."""
    from tpk_opt.core.interrupt import raise_if_received

    raise_if_received()  # the old file stays: an interrupted build is no table
    try:
        table.write(path, fmt)
    except OutputError as exc:
        raise flag_error(args, exc, {"path": flag}) from None


def plot_directory(args: argparse.Namespace) -> Path | None:
    """``--plot DIR`` checked before any work: a directory or a path that can become one."""
    value = getattr(args, "plot", None)
    if not value:
        return None
    path = Path(value)
    if path.exists() and not path.is_dir():
        raise UsageError(f"{args.prog}: argument --plot: {value!r} is a file, not a directory")
    probe = path
    while not probe.exists() and probe.parent != probe:
        probe = probe.parent
    if probe != path and not probe.is_dir():
        raise UsageError(f"{args.prog}: argument --plot: cannot create {value!r}: {str(probe)!r} is a file")
    if not os.access(probe, os.W_OK | os.X_OK):
        raise UsageError(f"{args.prog}: argument --plot: cannot write in {str(probe)!r} (permission denied)")
    return path


def save_plots(args: argparse.Namespace, figures: Callable[[], Mapping[str, Any]]) -> None:
    """Write ``{name: matplotlib figure}`` as PNGs into ``--plot DIR`` (created if missing), each by
    the safe writer (a figure is rendered in memory first: a failed write leaves no partial PNG)."""
    import io

    out = plot_directory(args)
    if out is None:
        return
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UsageError(f"{args.prog}: argument --plot: cannot create {str(out)!r} ({exc.strerror})") from None
    for name, fig in figures().items():
        buf = io.BytesIO()
        fig.savefig(buf, format="png", dpi=110)
        write_output(args, out / f"{name}.png", buf.getvalue(), f"the figure {name}", "--plot")


def plotting():
    """The figure sets of ``--plot`` (:mod:`tpk_opt.deliverables.figure_sets`), headless: only
    ``--plot`` needs matplotlib."""
    import matplotlib

    matplotlib.use("Agg")
    from tpk_opt.deliverables import figure_sets
    return figure_sets


def flag_error(args: argparse.Namespace, exc: BaseException, flags: Mapping[str, str]) -> UsageError:
    """A library error that names a Python parameter (``name = ...`` or ``name:``), as a usage
    error naming the command-line flag that set it (``flags``: parameter -> flag)."""
    text = str(exc)
    for name, flag in flags.items():
        for lead in (f"{name} = ", f"{name}: ", f"{name} "):
            if text.startswith(lead):
                return UsageError(f"{args.prog}: argument {flag}: {text[len(lead):]}")
    return UsageError(f"{args.prog}: {text}")


def launcher(args: argparse.Namespace) -> Launcher:
    """The configured launcher (``--config`` over the embedded defaults)."""
    if not args.config:
        return Launcher.default()
    try:
        return Launcher.from_toml(args.config)
    except ConfigError as exc:
        if str(exc).startswith("path = "):
            raise flag_error(args, exc, {"path": "--config"}) from None
        raise


#: The library's names of a grid -> the ``[table]`` key and the flag that give it.
GRID_NAMES = {"depths_m": ("depths", "--depths"), "pressures_bar": ("pressures", "--pressures"),
              "temperatures_k": ("temperatures", "--temperatures")}


def grid_of(args: argparse.Namespace, temperatures: bool = True) -> dict[str, str]:
    """``{library name: "LO:HI:STEP"}`` of the command's grid: ``--depths`` or ``--pressures`` (and
    ``--temperatures``) where given, else ``--config``'s ``[table]`` section (a flag overrides its key;
    either grid flag both grid keys). Records in ``args.grid_origin`` which came from the section."""
    from tpk_opt.config.table_section import read_table_section

    section = read_table_section(args.config) if getattr(args, "config", None) else {}
    out, args.grid_origin = {}, {}
    if args.depths is not None or args.pressures is not None:
        out = {"depths_m": args.depths} if args.depths is not None else {"pressures_bar": args.pressures}
    elif "depths" in section or "pressures" in section:
        name = "depths_m" if "depths" in section else "pressures_bar"
        out[name] = section[GRID_NAMES[name][0]]
        args.grid_origin[name] = f"table.{GRID_NAMES[name][0]}"
    if temperatures and getattr(args, "temperatures", None) is not None:
        out["temperatures_k"] = args.temperatures
    elif temperatures and "temperatures" in section:
        out["temperatures_k"] = section["temperatures"]
        args.grid_origin["temperatures_k"] = "table.temperatures"
    return out


def grid_error(args: argparse.Namespace, exc: BaseException, flags: Mapping[str, str]) -> UsageError:
    """A library error about the grid as a usage error naming what gave it: the flag, or the
    configuration's ``[table]`` key (``--config FILE: table.depths = '...': ...``)."""
    text = str(exc)
    for name, key in getattr(args, "grid_origin", {}).items():
        if text.startswith((f"{name} ", f"{name}: ")):
            rest = text[len(name):].lstrip(": ")
            sep = " = " if rest[:1] in ("'", '"') else ": "
            return UsageError(f"{args.prog}: {args.config}: {key}{sep}{rest}")
    return flag_error(args, exc, flags)


def table_and_configuration(args: argparse.Namespace) -> tuple[Table, Launcher, str]:
    """``(table, launcher, source)`` of a command that reads a table and pins a configuration:
    ``--config`` (or the embedded defaults), or with ``--trust-table-config`` the table's own."""
    from tpk_opt.config.tablefile import read_table
    from tpk_opt.gate.pinned_config import table_launcher

    if args.trust_table_config and args.config:
        raise UsageError(f"{args.prog}: argument --trust-table-config: not allowed with argument --config")
    table = read_table(args.file)
    if args.trust_table_config:
        return table, table_launcher(table), "the table's own meta.config (--trust-table-config)"
    return table, launcher(args), args.config or "the embedded defaults"


def operating_pressure(args: argparse.Namespace, la: Launcher) -> tuple[float, float]:
    """``(pressure_bar, depth_m)`` from ``--pressure`` or ``--depth``, both checked."""
    sea, charge = la.sea, la.cylinder_pressure_bar
    if args.depth is not None:
        if args.depth < 0:
            raise UsageError(f"{args.prog}: argument --depth: must be >= 0, got {args.depth!r}")
        pressure = float(depth_to_pressure_bar(args.depth, *sea))
        if pressure >= charge:
            raise UsageError(f"{args.prog}: argument --depth: {args.depth:g} m is an outboard pressure of "
                             f"{pressure:.4g} bar, not below the cylinder charge launcher.cylinder_pressure_bar = "
                             f"{charge:g} bar (the outboard pressure reaches it at "
                             f"{float(pressure_to_depth_m(charge, *sea)):.4g} m)")
        return pressure, args.depth
    if args.pressure < la.surface_pressure_bar:
        raise UsageError(f"{args.prog}: argument --pressure: {args.pressure!r} bar is below the surface pressure "
                         f"sea.surface_pressure_bar = {la.surface_pressure_bar!r} (a depth above the sea)")
    return args.pressure, float(pressure_to_depth_m(args.pressure, *sea))


