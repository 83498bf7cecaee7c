"""Worker processes that end with the command that started them.

:func:`process_pool` is a :class:`concurrent.futures.ProcessPoolExecutor` whose workers

* ignore SIGINT (a Ctrl-C reaches the whole process group: the parent alone handles it, and
  no worker prints a traceback);
* are terminated (SIGTERM, then SIGKILL after :data:`GRACE_S`) when the ``with`` block is
  left by an exception: a KeyboardInterrupt, the ``tpk-opt`` command's SIGTERM handler, an
  error of the work itself;
* on Linux, get SIGKILL from the kernel when their parent dies, whatever killed it
  (``PR_SET_PDEATHSIG``; strictly: when the thread that started them ends), so even a SIGKILL of
  the parent leaves none running.
"""
import contextlib
import ctypes
import ctypes.util
import signal
import sys
from concurrent.futures import ProcessPoolExecutor

#: Seconds a terminated worker has to exit before it is killed.
GRACE_S = 5.0
_PR_SET_PDEATHSIG = 1


def _worker_setup():
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)  # a forked worker inherits the parent's handler
    if sys.platform.startswith("linux"):
        try:
            libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
            libc.prctl(_PR_SET_PDEATHSIG, signal.SIGKILL)
        except (OSError, AttributeError):
            pass


def terminate(pool):
    """Stop ``pool``'s worker processes now (queued work is cancelled, running work is lost)."""
    processes = list((getattr(pool, "_processes", None) or {}).values())
    pool.shutdown(wait=False, cancel_futures=True)
    for p in processes:
        if p.is_alive():
            p.terminate()
    for p in processes:
        p.join(GRACE_S)
        if p.is_alive():
            p.kill()
            p.join(GRACE_S)


@contextlib.contextmanager
def process_pool(max_workers=None):
    """A process pool (``with process_pool(n) as pool:``) whose workers end with the block.

    Parameters
    ----------
    max_workers : int, optional
        Worker processes (default: one per core).

    Yields
    ------
    concurrent.futures.ProcessPoolExecutor
    """
    pool = ProcessPoolExecutor(max_workers=max_workers, initializer=_worker_setup)
    try:
        yield pool
    except BaseException:
        terminate(pool)
        raise
    pool.shutdown()
