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


# ------------------------------------------------------------------ an interrupt is final: CasADi's calls
def test_an_integration_failure_while_a_signal_is_pending_is_the_signal():
    from tpk_opt.core import interrupt
    from tpk_opt.model.simulate import _cvodes_failure

    assert _cvodes_failure(RuntimeError('CVode returned "CV_RHSFUNC_FAIL"')) == "CV_RHSFUNC_FAIL"
    interrupt.record(KeyboardInterrupt)
    try:
        with pytest.raises(KeyboardInterrupt):
            _cvodes_failure(RuntimeError('CVode returned "CV_RHSFUNC_FAIL"'))
    finally:
        interrupt.clear()


def test_casadi_reports_of_interrupted_calls_are_dropped_after_a_signal_and_only_then():
    import io

    from tpk_opt.cli.streams import Diagnostics
    from tpk_opt.core import interrupt

    sink = io.StringIO()
    err = Diagnostics(sink)
    for piece in ("rhs failed: ", "KeyboardInterrupt", "\n"):  # before a signal: a message like any other
        err.write(piece)
    interrupt.record(KeyboardInterrupt)
    try:
        for piece in ("rhs failed: ", "KeyboardInterrupt", "\n", "psetup failed: ", "KeyboardInterrupt", "\n",
                      "tpk-opt: interrupted", "\n", "rhs failed: CV_TOO_MUCH_WORK\n", "[###   ] check 3/9"):
            err.write(piece)
        err.flush()
    finally:
        interrupt.clear()
    assert sink.getvalue() == ("rhs failed: KeyboardInterrupt\ntpk-opt: interrupted\nrhs failed: CV_TOO_MUCH_WORK\n"
                               "[###   ] check 3/9")


#: A launcher whose launches are stiff: one integration takes 10-30 s, and CasADi checks for signals
#: inside it (each check that raised printed "rhs failed: KeyboardInterrupt" and failed the launch).
STIFF = ROOT / "examples" / "launcher.toml"


@pytest.fixture(scope="module")
def stiff_toml(tmp_path_factory):
    import re

    text = re.sub(r"(?m)^cylinder_volume_m3 = .*$", "cylinder_volume_m3 = 1e-9", STIFF.read_text())
    path = tmp_path_factory.mktemp("stiff") / "stiff.toml"
    path.write_text(text)
    return path


def _signal_during_integration(argv, signum, after_s=1.5, timeout=90.0):
    """Run ``tpk-opt argv``; once it has loaded CVODES (its first adaptive launch), wait ``after_s`` and
    send ``signum``. Returns ``(returncode, stdout, stderr, seconds from the signal to the exit)``."""
    import os

    proc = subprocess.Popen([sys.executable, "-m", "tpk_opt", *map(str, argv)], cwd=ROOT, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + timeout
    try:
        while "integrator_cvodes" not in Path(f"/proc/{proc.pid}/maps").read_text():
            assert proc.poll() is None and time.monotonic() < deadline, "never reached an integration"
            time.sleep(0.1)
        time.sleep(after_s)
        assert proc.poll() is None, "finished before the signal"
        os.kill(proc.pid, signum)
        sent = time.monotonic()
        out, err = proc.communicate(timeout=max(10.0, deadline - sent))
        return proc.returncode, out, err, time.monotonic() - sent
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()


@pytest.mark.slow
@pytest.mark.parametrize("signum, code, word", [(2, 130, "interrupted"), (15, 143, "terminated")])
def test_a_signal_during_a_stiff_check_is_no_verdict(stiff_toml, signum, code, word):
    from conftest import SHIPPED_TABLE

    rc, out, err, seconds = _signal_during_integration(["check", SHIPPED_TABLE, "--config", stiff_toml], signum)
    assert (rc, out, err) == (code, "", f"tpk-opt: {word}\n")
    assert seconds < 10.0


@pytest.mark.slow
def test_a_signal_during_a_stiff_table_keeps_the_old_file(stiff_toml, tmp_path):
    old = tmp_path / "t.csv"
    old.write_text("the old table\n")
    rc, out, err, _ = _signal_during_integration(["table", "--config", stiff_toml, "--depths", "10:40:10", "-o", old],
                                                 15, after_s=3.0)
    assert (rc, out, err.splitlines()[-1]) == (143, "", "tpk-opt: terminated")
    assert not any("KeyboardInterrupt" in line or "solver-failed" in line for line in err.splitlines())
    assert old.read_text() == "the old table\n" and [p.name for p in tmp_path.iterdir()] == ["t.csv"]


@pytest.mark.slow
def test_a_stiff_simulate_interrupted_prints_no_launch(stiff_toml):
    rc, out, err, seconds = _signal_during_integration(
        ["simulate", "--config", stiff_toml, "--depth", "20", "--area-mm2", "10"], 2)
    assert (rc, out, err) == (130, "", "tpk-opt: interrupted\n")
    assert seconds < 10.0
