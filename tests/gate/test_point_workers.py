"""tpk-opt check --workers N: the points judged in worker processes give the serial check's report."""
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from conftest import edit_csv
from conftest import run_cli as run

from tpk_opt.config.tablefile import read_table, validate
from tpk_opt.gate.check import check_table

DEFAULT_TABLE = Path(__file__).resolve().parents[2] / "tables" / "default.csv"


def _tampered(tmp_path):
    """The shipped table with the 6 bar row stating 19.5 m/s (it exits at 18.90) and the 11 bar row
    claiming ``ok`` (0.34 m/s short of the target)."""
    def change(header, rows):
        for row in rows:
            if row[header.index("depth_m")] == "49.61":
                row[header.index("exit_speed_mps")] = "19.5"
            if row[header.index("depth_m")] == "99.353":
                row[header.index("status")] = "ok"
        return header, rows

    return edit_csv(DEFAULT_TABLE, tmp_path / "tampered.csv", change)


@pytest.mark.slow  # CI's budget: the default suite runs in 2 minutes
@pytest.mark.parametrize("tampered", [False, True])
def test_the_workers_report_is_the_serial_report(launcher, tmp_path, tampered):
    table = read_table(_tampered(tmp_path) if tampered else DEFAULT_TABLE)
    serial = check_table(table, launcher)
    lines = []
    shared = check_table(table, launcher, workers=2, progress=lines.append)
    assert shared.to_dict() == serial.to_dict()
    assert serial.passed is not tampered
    # the progress lines come in the check's order, one a point
    assert [ln.split()[1] for ln in lines] == [f"{k}/{len(serial.points)}" for k in range(1, len(serial.points) + 1)]


def test_the_points_of_one_worker_share_their_launches(launcher, monkeypatch):
    """A worker judges its points on one resimulator (forked from the parent's, launches included):
    the second of two points at the same depth launches nothing the first did, and a worker started
    without the parent's makes its own once."""
    import tpk_opt.gate.check as check
    import tpk_opt.gate.resimulator as resimulator
    from tpk_opt.gate.points import check_points
    from tpk_opt.gate.resimulator import Resimulator

    launches = []
    simulate = resimulator.simulate
    monkeypatch.setattr(resimulator, "simulate", lambda *a, **k: launches.append(a[1:3]) or simulate(*a, **k))
    rows = validate(read_table(DEFAULT_TABLE), launcher)
    spec = check_points(rows, launcher.sea)[-1]  # the deepest row: valve-limited, judged by a search
    monkeypatch.setattr(check, "_WORKER_SIM", {})
    check._judged_alone((launcher, launcher.max_overload_g, False, spec, 0.1))
    first = len(launches)
    assert first > 1
    check._judged_alone((launcher, launcher.max_overload_g, False, spec, 0.1))
    assert len(launches) == first  # all memoised in the worker's resimulator
    parent = Resimulator(launcher, launcher.max_overload_g, False)
    monkeypatch.setattr(check, "_WORKER_SIM", {(launcher, launcher.max_overload_g, False): parent})
    check._judged_alone((launcher, launcher.max_overload_g, False, spec, 0.1))
    assert len(launches) == 2 * first and parent._memo  # the inherited one is the one used


@pytest.mark.parametrize("value", ["0", "-2", "1025"])
def test_a_bad_worker_count_is_refused_before_anything_runs(capsys, value):
    code, out, err = run(capsys, "check", str(DEFAULT_TABLE), "--workers", value)
    assert code == 2 and out == "" and err.startswith("tpk-opt check: argument --workers: must be in [1, 1024]")


def _processes_naming(marker):
    found = []
    for pid in filter(str.isdigit, os.listdir("/proc")):
        try:
            cmdline = Path("/proc", pid, "cmdline").read_bytes()
        except OSError:
            continue
        if marker.encode() in cmdline:
            found.append(int(pid))
    return found


@pytest.mark.slow
@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_a_signal_stops_a_check_with_workers_and_leaves_none(tmp_path):
    table = shutil.copy(DEFAULT_TABLE, tmp_path / "stopped.csv")
    proc = subprocess.Popen([sys.executable, "-m", "tpk_opt.cli", "check", str(table), "--every-step",
                             "--workers", "2"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    time.sleep(3.0)  # --every-step's launches take about 12 s on two workers
    assert len(_processes_naming(str(table))) == 3  # the command and its two workers
    proc.send_signal(signal.SIGTERM)
    try:
        out, err = proc.communicate(timeout=15)
    except subprocess.TimeoutExpired:
        proc.kill()
        pytest.fail("the check went on after the signal")
    assert proc.returncode == 143 and "tpk-opt: terminated" in err and "Traceback" not in err
    deadline = time.monotonic() + 5
    while _processes_naming(str(table)) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert _processes_naming(str(table)) == []
