"""Typed exceptions of tpk_opt.

Each subclasses a builtin so that callers who do not know tpk_opt can still
catch them (``except ValueError``), as python-control does.
"""


class TpkError(Exception):
    """Base class of every error raised on purpose by tpk_opt."""


class ConfigError(TpkError, ValueError):
    """A configuration value or key is invalid.

    The message always names the key (``section.key``) and the offending value.
    """


class InputError(TpkError, ValueError):
    """A call argument or command-line value is invalid (names the parameter)."""


class SolverError(TpkError, RuntimeError):
    """A numerical solver (integrator, IPOPT, Newton) failed; carries its message."""


class TableError(TpkError, ValueError):
    """A lookup-table file cannot be read or fails validation."""


class OutputError(TpkError, OSError):
    """A file tpk_opt was asked to write cannot be written there (names the parameter and the path).

    Raised before any work where the target is known to be wrong (a device, a FIFO, a
    directory, a missing directory) and for a write that fails (read-only or full file system).
    """


class RefinementWarning(UserWarning):
    """A table's refinement stopped at a cap with points still failing its judgement, or not judged
    again (:mod:`tpk_opt.tables.stop_policy`; ``tpk-opt check`` judges the table)."""


class NoSafeSettingWarning(UserWarning):
    """A table has ``no-safe-setting`` rows: depths (and air temperatures) where no step count gets the
    vehicle out under the overload limit, so the carrier must not fire there (the firmware export
    gives its do-not-fire code at those rows and between them and their neighbours)."""
