"""The standard streams of a ``tpk-opt`` command (issue 46).

* stderr carries progress, notes, warnings and errors: writing them never fails the work. A closed,
  full or broken stderr drops them (the table is still written, the verdict's exit code is still the
  verdict's).
* stdout carries the result: a result that cannot be written (a full device, a closed descriptor, an
  I/O error) is one line on stderr, if it can be written, and exit :data:`EXIT_STDOUT`; a reader that
  went away (``| head``) stays exit 141. After a signal nothing more is written to stdout: the signal's
  exception is raised instead, so an interrupted command never prints a result.
* After a signal, CasADi's report of each call it interrupted ("rhs failed: KeyboardInterrupt") is not
  passed on: the command says "interrupted" once.
* A descriptor 0, 1 or 2 that is closed when the command starts is opened on the null device first, so
  that no file the command opens later gets its number (and C code's writes to it).
"""
import contextlib
import os
import re
import sys

from tpk_opt.core import interrupt

#: Exit code when the result cannot be written to stdout (full, closed, an I/O error).
EXIT_STDOUT = 4

#: What CasADi writes for a call of its own that a signal interrupted (in pieces: 'rhs failed: ',
#: 'KeyboardInterrupt', newline).
_CASADI_INTERRUPTED = re.compile(r"^\s*[\w ]+ failed: KeyboardInterrupt\s*$")


class StdoutError(Exception):
    """stdout cannot be written: one line on stderr, exit :data:`EXIT_STDOUT`."""


class _Wrapped:
    """A stream wrapper that otherwise behaves as the stream (``encoding``, ``isatty`` ...)."""

    def __init__(self, stream):
        self.stream = stream

    def __getattr__(self, name):
        if self.stream is None:
            raise AttributeError(name)
        return getattr(self.stream, name)

    def isatty(self):
        try:
            return bool(self.stream is not None and self.stream.isatty())
        except (OSError, ValueError):
            return False

    def writable(self):
        return True


class Diagnostics(_Wrapped):
    """The command's stderr: never raises; after a signal, CasADi's interrupted-call reports dropped."""

    def __init__(self, stream):
        super().__init__(stream)
        self.pending = ""

    def write(self, text):
        if interrupt.received() is None and not self.pending:
            self._put(text)
            return len(text)
        self.pending += text  # after a signal, whole lines: CasADi writes its report in pieces
        *lines, self.pending = self.pending.split("\n")
        for line in lines:
            if not _CASADI_INTERRUPTED.match(line):
                self._put(line + "\n")
        return len(text)

    def flush(self):
        if self.pending and not _casadi_report_begun(self.pending):  # a redrawn progress bar, a prompt
            self._put(self.pending)
            self.pending = ""
        try:
            if self.stream is not None:
                self.stream.flush()
        except (OSError, ValueError):
            self.stream = None

    def _put(self, text):
        try:
            if self.stream is not None:
                self.stream.write(text)
        except (OSError, ValueError):
            self.stream = None  # closed, full or broken: the rest of the diagnostics go nowhere


def _casadi_report_begun(text):
    """True if ``text`` may be the beginning of CasADi's report of an interrupted call."""
    head, sep, tail = text.rpartition(" failed: ")
    return bool(sep) and bool(re.fullmatch(r"\s*[\w ]+", head)) and "KeyboardInterrupt".startswith(tail)


class Results(_Wrapped):
    """The command's stdout: an unwritable one raises :class:`StdoutError`, a signal its exception."""

    def write(self, text):
        interrupt.raise_if_received()  # an interrupted command prints no result
        if self.stream is None:
            raise StdoutError("stdout is closed")
        try:
            return self.stream.write(text)
        except BrokenPipeError:
            raise
        except (OSError, ValueError) as exc:
            raise StdoutError(_why(exc)) from None

    def flush(self):
        if self.stream is None:
            return
        try:
            self.stream.flush()
        except BrokenPipeError:
            raise
        except (OSError, ValueError) as exc:
            raise StdoutError(_why(exc)) from None


def _why(exc):
    return getattr(exc, "strerror", None) or str(exc) or type(exc).__name__


def _guard_descriptors():
    """Open the null device on each of descriptors 0, 1, 2 that is closed (lowest first: ``os.open``
    returns the lowest free number)."""
    for fd in (0, 1, 2):
        try:
            os.fstat(fd)
        except OSError:
            try:
                os.open(os.devnull, os.O_RDWR)
            except OSError:
                return


@contextlib.contextmanager
def command_streams():
    """stdout as :class:`Results` and stderr as :class:`Diagnostics` for the command's duration."""
    _guard_descriptors()
    saved = sys.stdout, sys.stderr
    sys.stdout, sys.stderr = Results(saved[0]), Diagnostics(saved[1])
    try:
        yield
    finally:
        sys.stderr.flush()
        sys.stdout, sys.stderr = saved


def stdout_failed(prog, exc):
    """Say in one line on stderr (if it can be written) that the result could not be written to stdout,
    and :func:`silence_stdout`. Returns :data:`EXIT_STDOUT`."""
    print(f"{prog}: cannot write the result to stdout ({exc})", file=sys.stderr)
    silence_stdout()
    return EXIT_STDOUT


def silence_stdout():
    """Point descriptor 1 at the null device: what stdout still holds goes there at the interpreter's
    last flush, which then has nothing to complain of."""
    with contextlib.suppress(OSError, ValueError, AttributeError):
        null = os.open(os.devnull, os.O_WRONLY)
        os.dup2(null, sys.__stdout__.fileno() if sys.__stdout__ is not None else 1)
        os.close(null)
