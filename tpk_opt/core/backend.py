"""Elementary math that works on floats, numpy arrays and CasADi symbols alike.

The physics modules call these instead of ``numpy`` or ``casadi`` directly, so
that one formula serves plain numbers (``float`` / ``ndarray`` in, same out)
and CasADi graphs (``SX`` / ``MX`` / ``DM`` in, CasADi out).
"""
import functools

import casadi as ca
import numpy as np

from tpk_opt.core.interrupt import raise_if_received


def casadi_version() -> str:
    """The version of CasADi in use (``"3.6.7"``), as a table's metadata and the report state it."""
    return ca.__version__  # type: ignore[attr-defined]  # not in CasADi's type stubs


class NamedIndex:
    """Positions of named entries of a vector: ``STATE.x_m == 4`` (no bare numbers in the code).

    ``NamedIndex(("a", "b")).b == 1``; ``len()`` and iteration give the names in order.
    """

    def __init__(self, names):
        self.names = tuple(names)
        for i, name in enumerate(self.names):
            setattr(self, name, i)

    def __getattr__(self, name: str) -> int:
        """Reached for a name that is none of the entries (theirs are attributes); says to a type
        checker that an entry is an ``int``."""
        raise AttributeError(f"no entry {name!r} among {type(self).__name__}'s names")

    def __len__(self):
        return len(self.names)

    def __iter__(self):
        return iter(self.names)


def call_arrays(function, *args):
    """Evaluate a CasADi ``function`` on numpy arrays without CasADi's argument conversion.

    The inputs are laid out column-major as CasADi stores them and the dense outputs are written
    straight into numpy arrays (a :class:`casadi.FunctionBuffer`): for a function mapped over
    thousands of rows this is two to three times faster than calling it and converting the ``DM``
    results. Returns the outputs as 2-D arrays of the function's output shapes (a sparse output
    falls back to the ordinary call).
    """
    if any(function.nnz_out(i) != function.numel_out(i) for i in range(function.n_out())):
        return [np.asarray(v) for v in function.call([np.asarray(a, float) for a in args])]
    flat = [np.ascontiguousarray(np.asarray(a, float).ravel(order="F")) for a in args]
    buffer, evaluate = function.buffer()
    for i, a in enumerate(flat):
        buffer.set_arg(i, memoryview(a))
    out = [np.empty(function.numel_out(i)) for i in range(function.n_out())]
    for i, a in enumerate(out):
        buffer.set_res(i, memoryview(a))
    evaluate()
    if buffer.ret():
        raise_if_received()  # an evaluation a signal interrupted is the signal, not a failure
        raise RuntimeError(f"evaluating {function.name()} failed (return code {buffer.ret()})")
    return [a.reshape(function.size_out(i), order="F") for i, a in enumerate(out)]


#: Column counts of the mapped functions :func:`call_columns` builds (each once per function, not
#: once per number of columns: a launch's sample count differs from launch to launch).
COLUMN_CHUNKS = (1024, 256, 64, 16)


@functools.lru_cache(maxsize=256)
def _mapped(function, count, n_shared):
    return function.map(f"{function.name()}_map{count}", "serial", count, list(range(1, 1 + n_shared)), [])


def call_columns(function, columns, *shared):
    """``function`` on every column of ``columns`` (its first input), the ``shared`` inputs the same
    for every column: a list of its outputs, each with one column per column of ``columns``.

    The columns go through maps of :data:`COLUMN_CHUNKS` columns (built once each; the last chunk
    padded with copies of the last column, which are dropped): the same per-column evaluation as
    ``function.map(n)``, without building a map for every ``n``.
    """
    columns = np.asarray(columns, float)
    count, start, parts = columns.shape[1], 0, []
    while start < count:
        size = next((c for c in COLUMN_CHUNKS if c <= count - start), COLUMN_CHUNKS[-1])
        block = columns[:, start:start + size]
        if block.shape[1] < size:
            block = np.hstack([block, np.repeat(block[:, -1:], size - block.shape[1], axis=1)])
        parts.append(call_arrays(_mapped(function, size, len(shared)), block, *shared))
        start += size
    return [np.hstack(blocks)[:, :count] for blocks in zip(*parts)]


_CASADI_TYPES = (ca.SX, ca.MX, ca.DM)


def is_symbolic(*args):
    """True when any argument is a CasADi matrix (SX, MX or DM)."""
    return any(isinstance(a, _CASADI_TYPES) for a in args)


def sqrt(x):
    return ca.sqrt(x) if is_symbolic(x) else np.sqrt(x)


def log(x):
    return ca.log(x) if is_symbolic(x) else np.log(x)


def exp(x):
    return ca.exp(x) if is_symbolic(x) else np.exp(x)


def fabs(x):
    return ca.fabs(x) if is_symbolic(x) else np.abs(x)


def fmax(a, b):
    return ca.fmax(a, b) if is_symbolic(a, b) else np.fmax(a, b)


def fmin(a, b):
    return ca.fmin(a, b) if is_symbolic(a, b) else np.fmin(a, b)


def where(condition, if_true, if_false):
    """Elementwise choice; ``casadi.if_else`` for symbols, ``numpy.where`` else."""
    if is_symbolic(condition, if_true, if_false):
        return ca.if_else(condition, if_true, if_false)
    out = np.where(condition, if_true, if_false)
    return out[()] if out.ndim == 0 else out


def logical_and(a, b):
    return ca.logic_and(a, b) if is_symbolic(a, b) else np.logical_and(a, b)


def sin(x):
    return ca.sin(x) if is_symbolic(x) else np.sin(x)


def cos(x):
    return ca.cos(x) if is_symbolic(x) else np.cos(x)


def acos(x):
    return ca.acos(x) if is_symbolic(x) else np.arccos(x)


def interp_linear(x, xp, fp):
    """Piecewise-linear interpolation of the points ``(xp, fp)`` (``xp`` increasing) at ``x``."""
    if is_symbolic(x):
        return ca.interpolant("interp_linear", "linear", [list(map(float, xp))], list(map(float, fp)))(x)
    return np.interp(x, xp, fp)
