"""The ``tpk-opt`` command line (thin: parse, call the public API, format).

Exit codes: 0 ok, 1 ``check`` found violations (``design``: infeasible,
``schedule``: not verified or out of reach), 2 bad input (one line that
names the bad key or flag), 3 a solver failed (its message is printed; a
table is still written complete, its failed rows flagged), 130 and 143
after SIGINT and SIGTERM, 141 stdout was closed before the output was written (its
reader went away), 4 the result could not be written to stdout (full, closed, an I/O error). With
``--json`` an exit 2 or 3 also prints an error object on stdout (``kind``, ``message``, ``flag`` or
``key`` where there is one).
"""
import argparse
import contextlib
import re
import signal
import sys
import threading
import warnings

from tpk_opt.core import interrupt
from tpk_opt.core.errors import SolverError, TpkError

from . import calibration, schedule, sizing
from ._common import EXIT_BAD_INPUT, EXIT_SOLVER, UsageError, error_kind, failed, finite, progress_stops
from .paths import Reads, Writes, WritesInto, refuse_overwrites

#: Exit code when stdout is closed early (128 + SIGPIPE, as a shell reports it).
EXIT_BROKEN_PIPE = 141
#: Exit codes after SIGINT and SIGTERM (128 + the signal, as a shell reports it).
EXIT_INTERRUPTED, EXIT_TERMINATED = 130, 143


class Parser(argparse.ArgumentParser):
    """argparse with one-line errors and exit code 2."""

    #: Adds this parser's own arguments when it is first used (a subcommand whose choices and help
    #: need a heavy room imported: a fresh process pays for it only when it runs that command).
    deferred = None

    def error(self, message):
        raise UsageError(f"{self.prog}: {message}")

    def fill(self):
        fill, self.deferred = self.deferred, None
        if fill is not None:
            fill(self)
        return self

    def parse_known_args(self, args=None, namespace=None):
        return super(Parser, self.fill()).parse_known_args(args, namespace)

    def format_usage(self):
        return super(Parser, self.fill()).format_usage()

    def format_help(self):
        return super(Parser, self.fill()).format_help()


def _command(module, name):
    """The command ``name`` of ``tpk_opt.cli.<module>``, imported when it runs (a fresh process pays
    only for the command it runs)."""
    def run(args):
        import importlib

        return getattr(importlib.import_module(f"tpk_opt.cli.{module}"), name)(args)

    run.__name__ = run.__qualname__ = name
    return run


class _Version(argparse.Action):
    """``--version``: the version read only when asked for."""

    def __call__(self, parser, namespace, values, option_string=None):
        from tpk_opt._version import __version__

        parser._print_message(f"tpk-opt {__version__}\n", sys.stdout)
        parser.exit()


def build_parser():
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument("--config", metavar="FILE.toml", action=Reads,
                        help="launcher configuration (overrides the embedded defaults)")
    common.add_argument("--json", action="store_true", help="machine-readable result on stdout")
    common.add_argument("-q", "--quiet", action="store_true", help="no progress lines on stderr")

    parser = Parser(prog="tpk-opt", description="Ball-valve settings for a compressed-air launcher, per depth.")
    parser.add_argument("--version", action=_Version, nargs=0, default=argparse.SUPPRESS,
                        help="show program's version number and exit")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=Parser)

    plot = argparse.ArgumentParser(add_help=False)
    plot.add_argument("--plot", metavar="DIR", action=WritesInto,
                      help="also write the matching figures as PNGs into DIR")

    p = sub.add_parser("simulate", parents=[common, plot], help="one launch")
    where = p.add_mutually_exclusive_group(required=True)
    where.add_argument("--pressure", type=finite, metavar="BAR", help="outboard absolute pressure [bar]")
    where.add_argument("--depth", type=finite, metavar="M", help="carrier depth [m]")
    setting = p.add_mutually_exclusive_group()
    setting.add_argument("--area-mm2", type=finite, metavar="A", help="valve flow area [mm2] (default fully open)")
    setting.add_argument("--angle-deg", type=finite, metavar="D", help="ball rotation from fully open [deg]")
    p.set_defaults(func=_command("launch", "cmd_simulate"))

    p = sub.add_parser("optimize", parents=[common], help="one series-2 solve: the valve setting at one depth")
    where = p.add_mutually_exclusive_group(required=True)
    where.add_argument("--pressure", type=finite, metavar="BAR", help="outboard absolute pressure [bar]")
    where.add_argument("--depth", type=finite, metavar="M", help="carrier depth [m]")
    p.set_defaults(func=_command("launch", "cmd_optimize"))

    p = sub.add_parser("table", parents=[common, plot], help="the valve-angle lookup table (default 2:11:1 bar)")
    grid = p.add_mutually_exclusive_group()
    grid.add_argument("--pressures", metavar="LO:HI:STEP",
                      help="outboard pressures [bar] (default: --config's [table], else 2:11:1)")
    grid.add_argument("--depths", metavar="LO:HI:STEP", help="depths [m] (default: --config's [table])")
    p.add_argument("-o", "--output", metavar="FILE", action=Writes, help="write the table to FILE (atomically)")
    p.add_argument("--format", choices=("csv", "json"), help="file/stdout format (default: from -o's suffix, "
                   "csv; a text table on the terminal)")
    p.add_argument("--robust", action="store_true",
                   help="keep every corner of the [tolerances] box under the overload limit")
    p.add_argument("--temperatures", metavar="LO:HI:STEP",
                   help="2-D table: cylinder air temperatures [K] (default: --config's [table])")
    p.add_argument("--sensitivities", action="store_true",
                   help="add exact d(exit speed)/d(p) and d(peak overload)/d(p) to each row (JSON only)")
    p.add_argument("--no-refine", action="store_true",
                   help="write exactly the requested grid (no rows inserted where interpolation would miss)")
    p.add_argument("--workers", type=int, metavar="W", default=1,
                   help="processes that solve the rows (default 1: this one; the same table but for the last "
                        "digits of the continuous optima)")
    p.set_defaults(func=_command("tables", "cmd_table"))

    p = sub.add_parser("check", parents=[common], help="verify a table by re-simulation; exit 1 on any violation")
    p.add_argument("file", metavar="FILE", action=Reads, label="the table",
                   help="a table written by tpk-opt table (csv or json)")
    p.add_argument("--max-overload", type=finite, metavar="G", help="limit [g] (default: the configuration's)")
    p.add_argument("--speed-tol", type=finite, metavar="V", default=0.1,
                   help="allowed exit-speed miss of points judged against the target or the best reachable "
                        "speed [m/s] (default 0.1; at most a tenth of the target speed)")
    p.add_argument("--robust", action="store_true",
                   help="also check every point at all corners of the [tolerances] box (automatic for robust "
                        "tables)")
    p.add_argument("--every-step", action="store_true",
                   help="also judge both ends of the depth range of each step count the carrier applies (a "
                        "2-D table: every step count in every cell, bounded by corners; docs/gate.md)")
    p.add_argument("--midpoints", action="store_true",
                   help="judge the rows and the midpoint between rows only: quick, for exploration, and not a "
                        "proof of the steps the carrier applies between rows (by default the carrier's path is "
                        "bounded at every millimetre)")
    p.add_argument("--trust-table-config", action="store_true",
                   help="take the configuration from the table's own metadata instead of --config (said in "
                        "the output)")
    p.add_argument("--workers", type=int, metavar="W", default=1,
                   help="processes that judge the points (default 1: this one; the report is the same)")
    p.add_argument("--record", metavar="FILE.json", action=Writes,
                   help="also write a record of the verdict (the table's and the configuration's digests, the "
                        "options, the versions, the points judged) that export and report accept as "
                        "--check-record; written once the check has finished, PASS or FAIL")
    p.set_defaults(func=_command("tables", "cmd_check"))

    record = argparse.ArgumentParser(add_help=False)
    record.add_argument("--check-record", metavar="FILE.json", action=Reads,
                        help="the record of `tpk-opt check --record`: where it matches this table, the "
                             "configuration and the complete check exactly, its verdict is taken and the gate "
                             "is not run again (said on stderr); else the gate runs")

    p = sub.add_parser("export", parents=[common, record],
                       help="the table for the carrier's firmware: a C99 header or JSON (the gate runs first: a "
                            "table that fails it exits 1, nothing written)")
    p.add_argument("file", metavar="TABLE", action=Reads, label="the table",
                   help="a table written by tpk-opt table (csv or json)")
    p.add_argument("--format", choices=("c", "json"), default="c", help="c (a C99 header, default) or json")
    p.add_argument("-o", "--output", metavar="FILE", action=Writes, help="write to FILE (default: stdout)")
    p.add_argument("--self-test", action="store_true",
                   help="compile the header and compare tpk_motor_steps with tpk_opt's rule at every millimetre "
                        "(do-not-fire codes included)")
    p.set_defaults(func=_command("deliver", "cmd_export"))

    p = sub.add_parser("report", parents=[common, record], help="one self-contained HTML file for the design review")
    p.add_argument("file", metavar="TABLE", action=Reads, label="the table",
                   help="a table written by tpk-opt table (csv or json)")
    p.add_argument("-o", "--output", metavar="FILE", action=Writes, required=True,
                   help="the report to write (report.html)")
    p.add_argument("--robust", action="store_true", help="check every point at the tolerance corners too")
    p.add_argument("--trust-table-config", action="store_true",
                   help="take the configuration from the table's own metadata instead of --config")
    p.add_argument("--write-failing", action="store_true",
                   help="write the report of a table that fails its check too (it says FAIL; the exit code is "
                        "still 1): by default the report is for tables that pass, and nothing is written")
    p.set_defaults(func=_command("deliver", "cmd_report"))

    p = sub.add_parser("cache", parents=[common], help="the compiled cache: build, info, clear")
    p.add_argument("action", choices=("build", "info", "clear"),
                   help="build: compile the configured launcher's functions (and store what a fresh process needs "
                        "to load them without building them); info: location and entries; "
                        "clear: remove the cache's own entries (nothing else in its directory)")
    p.add_argument("--depths", metavar="LO:HI:STEP",
                   help="build: the depths [m] of the table to be built; where its deepest row is slow (past the "
                        "launcher's reach) the fine grid is compiled too (about three times as long)")
    p.set_defaults(func=_command("tables", "cmd_cache"))

    p = sub.add_parser("montecarlo", parents=[common, plot],
                       help="launches drawn from the tolerance box at one setting")
    where = p.add_mutually_exclusive_group(required=True)
    where.add_argument("--pressure", type=finite, metavar="BAR", help="outboard absolute pressure [bar]")
    where.add_argument("--depth", type=finite, metavar="M", help="carrier depth [m]")
    p.add_argument("--samples", type=int, required=True, metavar="N", help="number of launches")
    p.add_argument("--seed", type=int, default=0, help="random-number seed of the draws, >= 0 (default 0)")
    p.add_argument("--workers", type=int, metavar="W", help="worker processes (default: all cores)")
    setting = p.add_mutually_exclusive_group()
    setting.add_argument("--motor-steps", type=int, metavar="K", help="the setting (default: the optimum)")
    setting.add_argument("--robust", action="store_true", help="use the robust setting")
    p.add_argument("--method", choices=("batch", "adaptive"), default="batch",
                   help="batch: thousands of launches per call of the design path (default); adaptive: every "
                        "launch by the adaptive integrator")
    p.add_argument("--samples-out", metavar="FILE.csv", action=Writes,
                   help="write every sample's parameters (configuration key names, motor_steps, area_mm2) and "
                        "figures (exit_speed_mps, peak_overload_g)")
    p.set_defaults(func=_command("launch", "cmd_montecarlo"))

    p = sub.add_parser("reliability", parents=[common],
                       help="probability of a launch over the limit (and below a speed): FORM and importance sampling")
    where = p.add_mutually_exclusive_group(required=True)
    where.add_argument("--pressure", type=finite, metavar="BAR", help="outboard absolute pressure [bar]")
    where.add_argument("--depth", type=finite, metavar="M", help="carrier depth [m]")
    p.add_argument("--motor-steps", type=int, metavar="K", help="the setting (default: the optimum)")
    p.add_argument("--min-speed", type=finite, metavar="V", help="also the probability of an exit speed below V [m/s]")
    p.add_argument("--samples", type=int, default=4000, metavar="N",
                   help="importance samples per motor step error (default 4000)")
    p.add_argument("--seed", type=int, default=0, help="random-number seed, >= 0 (default 0)")
    p.set_defaults(func=_command("launch", "cmd_reliability"))

    p = sub.add_parser("series1", parents=[common, plot],
                       help="series 1 (valve fully open) beside the thesis's Table 1")
    p.set_defaults(func=_command("launch", "cmd_series1"))

    calibration.add_parser(sub, [common, plot])

    sizing.add_parser(sub, [common])
    schedule.add_parser(sub, [common, plot])
    return parser


def _warning_printer(args):
    def show(message, category, filename, lineno, file=None, line=None):
        args.warned = True
        print(f"tpk-opt: warning: {message}", file=sys.stderr, flush=True)
    return show


#: A value that starts with a minus sign and a digit: a negative number or range (``-10:10:5``).
_NEGATIVE = re.compile(r"^-\.?\d")


def _value_flags(parser, argv):
    """The option strings of ``parser`` and its subcommands that take exactly one value (of a deferred
    subcommand only when ``argv`` names it)."""
    out = set()
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                if getattr(sub, "deferred", None) is None or name in argv:
                    out |= _value_flags(sub.fill(), argv)
        elif action.option_strings and action.nargs is None and isinstance(
                action, (argparse._StoreAction, argparse._AppendAction)):
            out.update(action.option_strings)
    return out


def join_negative_values(parser, argv):
    """``--depths -10:10:5`` as ``--depths=-10:10:5``: argparse takes a value that starts with a minus
    sign and is not a plain number for a flag, so the value's own check never saw it."""
    flags, out, i = _value_flags(parser, argv), [], 0
    while i < len(argv):
        token = argv[i]
        if token in flags and i + 1 < len(argv) and _NEGATIVE.match(argv[i + 1]):
            out.append(f"{token}={argv[i + 1]}")
            i += 2
            continue
        out.append(token)
        i += 1
    return out


class Terminated(BaseException):
    """SIGTERM arrived: unwinds like a KeyboardInterrupt (worker processes ended, temporary files
    removed, no output file half written)."""


#: After a signal, its exception is raised again this often [s] until it unwinds: CasADi catches an
#: exception raised inside one of its calls ("rhs failed: KeyboardInterrupt") and goes on.
REPEAT_S = 0.05
_pending: list[type[BaseException]] = []


def _repeat(signum, frame):
    from tpk_opt.core.workers import cleaning

    if _pending and not cleaning():  # a cleanup in progress is the unwinding: let it finish
        raise _pending[0]()


def _raise(exc_type):
    from tpk_opt.core.workers import cleaning

    _pending[:] = [exc_type]
    interrupt.record(exc_type)  # kept after it unwinds: an error of a call it interrupted is the signal
    signal.signal(signal.SIGALRM, _repeat)
    signal.setitimer(signal.ITIMER_REAL, REPEAT_S, REPEAT_S)
    if not cleaning():  # a second signal during the cleanup: the repeat raises once it is done
        raise exc_type()


def _raise_terminated(signum, frame):
    _raise(Terminated)


def _raise_interrupted(signum, frame):
    _raise(KeyboardInterrupt)


@contextlib.contextmanager
def _sigterm_unwinds():
    """SIGTERM raises :class:`Terminated`, SIGINT :class:`KeyboardInterrupt`, for the duration, and
    again every :data:`REPEAT_S` until one unwinds (main thread only; else unchanged)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGTERM, _raise_terminated), signal.signal(signal.SIGINT, _raise_interrupted)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        _pending.clear()
        signal.signal(signal.SIGTERM, previous[0])
        signal.signal(signal.SIGINT, previous[1])


def main(argv=None):
    """Run ``tpk-opt`` with ``argv`` (default ``sys.argv[1:]``); returns the exit code.

    SIGINT (exit 130) and SIGTERM (exit 143) stop the command: its worker processes are ended, no
    result is printed and no output file is left half written or as a temporary file. A result that
    cannot be written to stdout exits 4 (:mod:`tpk_opt.cli.streams`).
    """
    from .streams import StdoutError, command_streams, silence_stdout, stdout_failed

    parser = build_parser()
    interrupt.clear()
    argv = [str(a) for a in (sys.argv[1:] if argv is None else argv)]
    with command_streams():
        try:
            code = _run(parser, argv)
            sys.stdout.flush()  # a full stdout says so now, not at the interpreter's exit
            return code
        except StdoutError as exc:
            return stdout_failed("tpk-opt", exc)
        except BrokenPipeError:  # the reader of stdout went away (``| head``): no traceback, and no
            silence_stdout()  # success claimed either, since the verdict may not have been read
            return EXIT_BROKEN_PIPE
        finally:
            interrupt.clear()  # the signal was this command's: a library call after it is not interrupted


def _run(parser, argv):
    wants_json = "--json" in argv
    try:
        args = parser.parse_args(join_negative_values(parser, argv))
        args.prog, wants_json = f"tpk-opt {args.command}", getattr(args, "json", False)
        refuse_overwrites(args)  # before any work: no output is an input or another output
        with warnings.catch_warnings(), _sigterm_unwinds(), progress_stops():
            warnings.simplefilter("default")  # but a fork beside the progress heartbeat is safe (cli._common)
            warnings.filterwarnings("ignore", r"This process .* is multi-threaded", DeprecationWarning)
            warnings.showwarning = _warning_printer(args)
            code = args.func(args)
            interrupt.raise_if_received()  # a command that took a call the signal interrupted for a failure
            return code
    except UsageError as exc:
        return failed(wants_json, "usage", f"{exc}", EXIT_BAD_INPUT)
    except (KeyboardInterrupt, Terminated, SystemError, TpkError) as exc:
        received = interrupt.received()
        if received or not isinstance(exc, (SystemError, TpkError)):
            interrupted = (received or type(exc)) is KeyboardInterrupt
            print(f"tpk-opt: {'interrupted' if interrupted else 'terminated'}", file=sys.stderr)
            return EXIT_INTERRUPTED if interrupted else EXIT_TERMINATED
        if isinstance(exc, SolverError):
            return failed(wants_json, "solver", f"tpk-opt: solver failed: {exc}", EXIT_SOLVER)
        if isinstance(exc, TpkError):
            return failed(wants_json, error_kind(exc), f"tpk-opt: error: {exc}", EXIT_BAD_INPUT)
        raise
