"""Issue 46, files, signals and streams: an interrupt is final, progress never aborts the work, an
unwritable stdout is one line and its own exit code, ``--json`` always prints JSON."""
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


def _python(code, timeout=60.0, **kwargs):
    """Run ``code`` in a fresh interpreter: ``(returncode, seconds, stderr)``; a hang is killed and fails."""
    start = time.monotonic()
    try:
        done = subprocess.run([sys.executable, "-c", textwrap.dedent(code)], cwd=ROOT, capture_output=True,
                              text=True, timeout=timeout, **kwargs)
    except subprocess.TimeoutExpired:
        pytest.fail(f"no exit within {timeout} s")
    return done.returncode, time.monotonic() - start, done.stderr


# ------------------------------------------------------------------ an interrupt is final: the pool's exit
#: A pool whose executor thread is wedged as an interrupt finds it: a worker died in the middle of sending
#: a result (the executor's thread waits for the rest of it forever; a worker's result is a run of check
#: points, megabytes). Python's exit hook joins that thread: the command said "interrupted" and did not
#: exit (8 of 20 interrupts of a stress run of ordered_map, 0 of 20 after the fix).
WEDGED_POOL = """
import os, struct, sys, time
from tpk_opt.core.workers import process_pool

def half_a_result(_):
    frame = sys._getframe()
    while "result_queue" not in frame.f_locals:
        frame = frame.f_back
    writer = frame.f_locals["result_queue"]._writer
    os.write(writer.fileno(), struct.pack("!i", 1 << 20) + b"half")  # a 1 MB message, 4 bytes sent
    time.sleep(600)

def main():
    try:
        with process_pool(2) as pool:
            pool.submit(half_a_result, 0)
            time.sleep(1.0)
            raise KeyboardInterrupt
    except KeyboardInterrupt:
        return 130

sys.exit(main())
"""


def test_an_interrupted_pool_exits_though_a_worker_died_sending_a_result():
    code, seconds, err = _python(WEDGED_POOL, timeout=30.0)
    assert code == 130, err
    assert seconds < 15.0
