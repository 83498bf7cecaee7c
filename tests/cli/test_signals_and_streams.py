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


# ------------------------------------------------------------------ streams
def _tpk(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, timeout=120.0):
    """``tpk-opt argv`` in a fresh process with the given streams (a file object, ``subprocess.DEVNULL``, or
    ``None`` for a closed descriptor): ``(returncode, stdout, stderr)`` (text where piped)."""
    def closed(fd):
        return lambda: __import__("os").close(fd)

    hooks = [closed(1)] * (stdout is None) + [closed(2)] * (stderr is None)
    done = subprocess.run([sys.executable, "-m", "tpk_opt", *map(str, argv)], cwd=ROOT, timeout=timeout,
                          stdout=subprocess.DEVNULL if stdout is None else stdout,
                          stderr=subprocess.DEVNULL if stderr is None else stderr,
                          preexec_fn=(lambda: [h() for h in hooks]) if hooks else None)
    text = [v.decode() if isinstance(v, bytes) else v for v in (done.stdout, done.stderr)]
    return done.returncode, *text


#: A verdict that passes in under a second.
QUICK_CHECK = ["check", "tables/default.csv", "--midpoints"]


@pytest.mark.parametrize("argv", [["simulate", "--depth", "50"], ["simulate", "--depth", "50", "--json"],
                                  QUICK_CHECK, ["table", "--json", "--depths", "10:30:10", "--no-refine"]],
                         ids=["simulate", "simulate-json", "check", "table-json"])
def test_a_full_stdout_is_one_line_and_exit_4(argv):
    with open("/dev/full", "w") as full:
        code, _, err = _tpk(argv, stdout=full)
    assert code == 4, err
    assert err.splitlines()[-1] == "tpk-opt: cannot write the result to stdout (No space left on device)"
    assert "Traceback" not in err


def test_a_closed_stdout_is_exit_4():
    code, _, err = _tpk(["simulate", "--depth", "50"], stdout=None)
    assert (code, err) == (4, "tpk-opt: cannot write the result to stdout (stdout is closed)\n")


@pytest.mark.slow  # CI's budget: the default suite runs in 2 minutes
@pytest.mark.parametrize("stderr", ["closed", "full"])
def test_a_closed_or_full_stderr_does_not_change_the_verdict_or_the_files(stderr, tmp_path):
    with open("/dev/full", "w") as full:
        err = None if stderr == "closed" else full
        code, out, _ = _tpk(QUICK_CHECK, stderr=err)
        assert code == 0 and out.splitlines()[-1].endswith(": PASS")
        table = tmp_path / "x.csv"
        code, out, _ = _tpk(["table", "--depths", "10:30:10", "-o", table], stderr=err)
    assert code == 0 and out.startswith(f"3 rows (csv) in {table}: ")
    assert table.read_text().count("\n") > 3 and [p.name for p in tmp_path.iterdir()] == ["x.csv"]


# ------------------------------------------------------------------ --json always prints JSON
def test_json_usage_config_and_input_errors_are_error_objects(capsys, tmp_path):
    import json

    from conftest import run_cli

    bad = tmp_path / "bad.toml"
    bad.write_text("[launcher]\ncylinder_volume_m3 = -1\n")
    cases = [(["table", "--json", "--depths", "1:2:0"], {"kind": "usage", "flag": "--depths"}),
             (["simulate", "--json", "--depth", "5", "--config", bad], {"kind": "config",
                                                                         "key": "launcher.cylinder_volume_m3"}),
             (["simulate", "--json", "--depth", "5", "--area-mm2", "-3"], {"kind": "input"}),
             (["simulate", "--json", "--depth", "5", "--bogus"], {"kind": "usage", "flag": "--bogus"})]
    for argv, expected in cases:
        code, out, err = run_cli(capsys, *argv)
        error = json.loads(out)["error"]
        assert code == 2 and {k: error.get(k) for k in expected} == expected, (argv, out)
        assert error["message"] and error["message"] in err


def test_json_solver_failure_is_an_error_object(capsys, monkeypatch):
    import json

    from conftest import run_cli

    from tpk_opt.core.errors import SolverError
    from tpk_opt.model import simulate

    def fails(*args, **kwargs):
        raise SolverError("CV_TOO_MUCH_WORK")

    monkeypatch.setattr(simulate, "simulate", fails)
    code, out, err = run_cli(capsys, "simulate", "--json", "--depth", "5")
    assert code == 3 and json.loads(out) == {"error": {"kind": "solver", "message": "solver failed: CV_TOO_MUCH_WORK"}}
    assert err == "tpk-opt: solver failed: CV_TOO_MUCH_WORK\n"


def test_table_json_with_a_file_prints_the_summary_and_writes_the_files_format(capsys, tmp_path):
    import json

    from conftest import run_cli

    path = tmp_path / "t.csv"
    code, out, _ = run_cli(capsys, "table", "--json", "--depths", "10:30:10", "--no-refine", "-o", path, "-q")
    summary = json.loads(out)
    assert code == 0 and summary["file"] == str(path) and summary["format"] == "csv" and summary["rows"] == 3
    assert sum(summary["statuses"].values()) == 3 and path.read_text().startswith("#")


@pytest.mark.slow  # CI's budget: the default suite runs in 2 minutes
def test_export_json_puts_no_header_on_stdout(capsys, tmp_path):
    import json

    from conftest import SHIPPED_TABLE, run_cli

    code, out, _ = run_cli(capsys, "export", SHIPPED_TABLE, "--json", "-q")
    payload = json.loads(out)
    assert code == 0 and payload["file"] is None and payload["text"].startswith("/*")
    header = tmp_path / "t.h"
    code, out, _ = run_cli(capsys, "export", SHIPPED_TABLE, "--json", "-q", "-o", header)
    assert code == 0 and json.loads(out)["file"] == str(header) and header.read_text() == payload["text"]


@pytest.mark.extended  # about 40 s: thirteen interrupted checks
def test_ctrl_c_during_a_parallel_check_exits_130_every_time(tmp_path):
    """``check --workers 2 --every-step --robust`` of an 89-row table, Ctrl-C (SIGINT to the process group)
    10-15 s in: "interrupted" and no exit in 4 of 13 tries before (issue 46)."""
    import os
    import signal as signals

    table = tmp_path / "t89.csv"
    assert _tpk(["table", "--depths", "10:98:1", "-o", table, "-q"])[0] == 0
    for delay in (10.0, 12.5, 15.0):
        proc = subprocess.Popen([sys.executable, "-m", "tpk_opt", "check", "--workers", "2", "--every-step", "--robust",
                                 str(table)], cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                start_new_session=True)
        try:
            time.sleep(delay)
            assert proc.poll() is None, "the check finished before the interrupt"
            os.killpg(proc.pid, signals.SIGINT)
            out, err = proc.communicate(timeout=30.0)
        finally:
            if proc.poll() is None:
                os.killpg(proc.pid, signals.SIGKILL)
                proc.communicate()
        lines = err.splitlines()
        assert (proc.returncode, out, lines[-1]) == (130, "", "tpk-opt: interrupted"), err
        assert all(line.startswith("check: ") for line in lines[:-1]), err  # progress lines at most


def test_the_signal_of_a_command_is_forgotten_when_it_returns(capsys, monkeypatch):
    import signal as signals

    from conftest import run_cli

    from tpk_opt.core import interrupt
    from tpk_opt.model import simulate

    def interrupted(*args, **kwargs):
        signals.raise_signal(signals.SIGINT)  # the command's handler raises KeyboardInterrupt

    monkeypatch.setattr(simulate, "simulate", interrupted)
    assert run_cli(capsys, "simulate", "--depth", "5")[:3:2] == (130, "tpk-opt: interrupted\n")
    assert interrupt.received() is None  # a later library call's CasADi error is a SolverError again
