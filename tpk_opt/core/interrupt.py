"""The signal that stops a command, for the code that would otherwise take its traces for a failure.

CasADi checks for a signal inside its own calls (the right-hand side of an integration, a function
evaluation) and, when the handler raises, catches the exception there and reports a failed call
("rhs failed: KeyboardInterrupt", an integrator's ``RuntimeError``): a launch interrupted that way
would become a solver failure, and a retry with another method would even turn it into a result. The
``tpk-opt`` command's signal handlers :func:`record` the signal before they raise; where tpk_opt
turns a CasADi error into a :class:`~tpk_opt.core.errors.SolverError` it calls
:func:`raise_if_received` first, so the signal goes on unwinding instead.

Nothing here installs a handler: without the command's (a library call, Python's own SIGINT handler)
:func:`received` is ``None`` and the translation is unchanged.
"""

_received: list[type[BaseException]] = []


def record(exc_type):
    """Remember that a signal arrived whose handler raises ``exc_type`` (a BaseException subclass)."""
    _received[:] = [exc_type]


def clear():
    """Forget the signal (a new command starts)."""
    _received.clear()


def received():
    """The exception type of the signal that arrived since :func:`clear`, or ``None``."""
    return _received[0] if _received else None


def raise_if_received():
    """Raise the recorded signal's exception (an error that came out of a call it interrupted is the
    signal, not a failure of the call); return if no signal arrived."""
    if _received:
        raise _received[0]()
