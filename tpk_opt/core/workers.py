"""Worker processes that end with the command that started them.

:func:`process_pool` is a :class:`concurrent.futures.ProcessPoolExecutor` (:func:`ordered_map`
maps a function over one) whose workers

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
import os
import signal
import sys
from concurrent.futures import ProcessPoolExecutor

#: Seconds a terminated worker has to exit before it is killed.
GRACE_S = 5.0
#: Rounds of stopping workers at most (a round also catches a worker started during the one before).
MAX_ROUNDS = 5
_PR_SET_PDEATHSIG = 1


#: Signals held back while a worker starts: a forked worker inherits the parent's handlers (the
#: command's raise an exception, and a traceback in a worker that is being stopped), and keeps them
#: until :func:`_worker_setup` has replaced them; blocked, a signal waits for the worker's own.
_HELD = (signal.SIGINT, signal.SIGTERM)
_CAN_HOLD = hasattr(signal, "pthread_sigmask")


def _worker_setup():
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)  # a forked worker inherits the parent's handler
    if _CAN_HOLD:
        signal.pthread_sigmask(signal.SIG_UNBLOCK, _HELD)  # the worker starts with them blocked
    if sys.platform.startswith("linux"):
        try:
            libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
            libc.prctl(_PR_SET_PDEATHSIG, signal.SIGKILL)
        except (OSError, AttributeError):
            pass


class _Pool(ProcessPoolExecutor):
    """A process pool that remembers every worker it ever started (the executor replaces a worker
    that dies, and forgets its process table at shutdown: :func:`terminate` must see them all)."""

    def __init__(self, *args, **kwargs):
        self.started = []
        super().__init__(*args, **kwargs)

    def _spawn_process(self):
        if not _CAN_HOLD:
            super()._spawn_process()
        else:  # the worker inherits the blocked mask: no signal reaches it before its own handlers
            previous = signal.pthread_sigmask(signal.SIG_BLOCK, _HELD)
            try:
                super()._spawn_process()
            finally:
                signal.pthread_sigmask(signal.SIG_SETMASK, previous)
        self.started.extend(p for p in self._processes.values() if p not in self.started)


def _workers(pool):
    table = getattr(pool, "_processes", None) or {}
    return list(dict.fromkeys(list(getattr(pool, "started", [])) + list(table.values())))


#: Depth of :func:`unwinding` blocks in progress (a signal handler asks :func:`cleaning`).
_CLEANING = [0]


@contextlib.contextmanager
def unwinding():
    """Mark a cleanup in progress: a signal handler that re-raises its exception until the command
    unwinds (the ``tpk-opt`` command's) waits while :func:`cleaning` is True, so the cleanup that
    *is* the unwinding (stopping the workers) is not cut short and leaves none running."""
    _CLEANING[0] += 1
    try:
        yield
    finally:
        _CLEANING[0] -= 1


def cleaning():
    """True while a cleanup marked by :func:`unwinding` runs."""
    return _CLEANING[0] > 0


def _gone(process):
    """True when no process of that pid exists any more (it ended and was reaped, maybe by the
    executor's own thread: then ``is_alive()`` may still say True until that thread records it)."""
    try:
        os.kill(process.pid, 0)
    except ProcessLookupError:
        return True
    except (PermissionError, TypeError):
        return False
    return False


def terminate(pool):
    """Stop ``pool``'s worker processes now (queued work is cancelled, running work is lost): every
    worker it started, including any that replaced one ended meanwhile (rounds until none is alive),
    then wait for the executor's own thread, which reaps workers too, to finish."""
    with unwinding():
        _stop(pool)


def _stop(pool):
    known = _workers(pool)
    manager = getattr(pool, "_executor_manager_thread", None)
    pipes = getattr(pool, "_result_queue", None), getattr(pool, "_call_queue", None)  # shutdown forgets them
    pool.shutdown(wait=False, cancel_futures=True)
    for _ in range(MAX_ROUNDS):
        alive = [p for p in dict.fromkeys(known + _workers(pool)) if p.is_alive() and not _gone(p)]
        if not alive:
            break
        for p in alive:
            p.terminate()
        for p in alive:
            p.join(GRACE_S)
            if p.is_alive() and not _gone(p):
                p.kill()
                p.join(GRACE_S)
    if manager is not None and manager.is_alive():
        _unwedge(*pipes)
        manager.join(GRACE_S)


def _unwedge(results, calls):
    """Close this process's ends of the pool's pipes that only its (now ended) workers used: the
    executor's thread may wait for the rest of a result a worker was killed in the middle of sending
    (it gets end-of-file and ends as for a broken pool), or its feeder thread to finish sending calls
    into a full pipe that no worker reads any more (it gets a broken pipe). Either kept the thread, and
    with it the interpreter's exit (``concurrent.futures`` joins that thread), waiting for ever."""
    for connection in (getattr(results, "_writer", None), getattr(calls, "_reader", None)):
        try:
            if connection is not None:
                connection.close()
        except OSError:
            pass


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
    pool = _Pool(max_workers=max_workers, initializer=_worker_setup)
    try:
        yield pool
    except BaseException:
        _CLEANING[0] += 1  # the first statement, before any call: from here no repeated signal cuts it short
        try:
            for _ in range(MAX_ROUNDS):
                try:
                    terminate(pool)
                    break
                except BaseException:  # noqa: BLE001 - a signal the command does not repeat (a second Ctrl-C)
                    continue
        finally:
            _CLEANING[0] -= 1
        raise
    pool.shutdown()


def ordered_map(function, arguments, workers, chunksize=1):
    """``function(*args)`` for the argument lists ``arguments`` (one list per parameter, as for
    :func:`map`) in ``workers`` processes of :func:`process_pool`: a generator of the results in
    order, each as soon as it and those before it are done; the workers end with it, however it
    ends. ``function`` must be a module-level function (the workers receive it by name);
    ``chunksize``: consecutive arguments a worker takes at once (neighbours kept together)."""
    with process_pool(workers) as pool:
        yield from pool.map(function, *arguments, chunksize=chunksize)
