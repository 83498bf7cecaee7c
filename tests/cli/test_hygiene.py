"""No command harms what it did not create, and no failure is dressed as a result (issue 33):
the cache's clear, signals and worker processes, failed schedules, design bounds, export's
checks, the header in any translation unit, table's flags. Adversarial cases in temporary dirs."""
import hashlib
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from conftest import run_cli as run

from tpk_opt.compiled import cache
from tpk_opt.config.tablefile import Table, read_table
from tpk_opt.sizing.launcher_design import default_bounds, hold_to_bounds
from tpk_opt.sizing.outcome import _binding


@pytest.fixture(scope="module")
def small_table(launcher, tmp_path_factory):
    from tpk_opt import build_table

    path = tmp_path_factory.mktemp("table") / "t.csv"
    build_table(launcher, pressures_bar=[5.0, 6.0]).write(path)
    return path


# ---------------------------------------------------------------- cache clear
def _own_entry(root, key, content=b"\x7fELF"):
    entry = root / key
    entry.mkdir()
    (entry / cache.LIBRARY).write_bytes(content)
    (entry / cache.METADATA).write_text(json.dumps({"made_by": cache.MADE_BY, "inputs": {}, "size": len(content),
                                                    "sha256": hashlib.sha256(content).hexdigest()}))
    return entry


def test_cache_clear_removes_only_what_says_the_cache_made_it_and_follows_no_symlink(capsys, monkeypatch, tmp_path):
    root, outside = tmp_path / "cache", tmp_path / "outside"
    root.mkdir()
    outside.mkdir()
    monkeypatch.setenv("TPK_OPT_CACHE", str(root))
    (root / "notes.txt").write_text("mine")
    (root / "projects" / "p").mkdir(parents=True)
    (root / "projects" / "p" / "a.py").write_text("x")
    (root / ".git").mkdir()
    (root / ".git" / "HEAD").write_text("ref")
    _own_entry(root, "a" * 24)
    (root / ("b" * 24)).mkdir()  # an entry's name and files, no metadata: a user's C code (issue 46)
    (root / ("b" * 24) / "functions.c").write_text("int main(void) { return 0; }")
    (root / ("3" * 24)).mkdir()  # an empty directory named like an entry
    (root / ("c" * 24)).mkdir()  # an entry's name, but holding a user's file
    (root / ("c" * 24) / "thesis.tex").write_text("x")
    (root / ("d" * 24)).mkdir()  # an entry's layout, but someone else's JSON
    (root / ("d" * 24) / cache.METADATA).write_text('{"name": "not a cache entry"}')
    victim = _own_entry(outside, "e" * 24)  # an entry outside the cache, linked in
    (root / ("e" * 24)).symlink_to(victim)
    (root / ("f" * 24 + ".lock")).write_text("my notes on the f key\n")  # a user's file named like a lock
    (root / ("7" * 24 + ".lock")).write_text(f"999999999 0 {cache.MADE_BY}\n")  # ours, stale: its process is gone
    build = root / f".{'f' * 24}.k3j4h5g6"  # a killed build's temporary directory
    build.mkdir()
    cache.mark_build(build, "f" * 24)
    (build / "functions.c").write_text("int x;")
    backup = _own_entry(root, "5180ea444623f31b86e1e7db")  # a user's copy of an entry, named like a build
    backup = backup.rename(root / ".5180ea444623f31b86e1e7db.mybackup")
    live = root / ("9" * 24 + ".lock")  # a running build: its lock stays
    live.write_text(cache.lock_text())
    keep = {".git", "notes.txt", "projects", "b" * 24, "3" * 24, "c" * 24, "d" * 24, "e" * 24, "f" * 24 + ".lock",
            backup.name, live.name}

    code, out, _ = run(capsys, "cache", "info", "--json")
    assert code == 0 and [e["key"] for e in json.loads(out)["entries"]] == ["a" * 24]  # no user's item, no link
    code, out, err = run(capsys, "cache", "clear", "--json")
    done = json.loads(out)
    assert code == 0 and set(done["removed"]) == {"a" * 24, "7" * 24 + ".lock", build.name}
    assert set(done["left"]) == keep and {p.name for p in root.iterdir()} == keep
    assert (root / "projects" / "p" / "a.py").read_text() == "x" and (root / ".git" / "HEAD").read_text() == "ref"
    assert (victim / cache.LIBRARY).exists() and (victim / cache.METADATA).exists()
    assert (root / ("b" * 24) / "functions.c").exists() and (backup / cache.LIBRARY).exists()
    code, out, _ = run(capsys, "cache", "clear")
    assert code == 0 and out.startswith("removed 0 cache item(s)") and f"left {len(keep)} item(s)" in out


# ---------------------------------------------------------------- signals and worker processes
def _children(pid):
    kids = []
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                with open(f"/proc/{entry}/stat") as fh:
                    fields = fh.read().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if fields[1] == str(pid):
                kids.append(int(entry))
    return kids


def _alive(pid):
    try:
        with open(f"/proc/{pid}/stat") as fh:
            return fh.read().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


@pytest.mark.skipif(not os.path.isdir("/proc"), reason="needs /proc to find the worker processes")
@pytest.mark.parametrize("sig, code", [
    (signal.SIGTERM, 143),
    pytest.param(signal.SIGINT, 130, marks=pytest.mark.slow),
])
def test_a_signal_stops_montecarlo_and_every_worker_it_started(tmp_path, sig, code):
    samples = tmp_path / "samples.csv"
    proc = subprocess.Popen([sys.executable, "-m", "tpk_opt.cli", "montecarlo", "--pressure", "10", "--samples",
                             "20000", "--method", "adaptive", "--motor-steps", "300", "--workers", "2",
                             "--samples-out", str(samples)], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, cwd=tmp_path)
    deadline = time.monotonic() + 60
    workers = []
    while time.monotonic() < deadline and len(workers) < 2:
        time.sleep(0.1)
        workers = _children(proc.pid)
    assert len(workers) == 2, "the workers did not start"
    proc.send_signal(sig)
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == code, err
    assert err.strip().splitlines()[-1] == ("tpk-opt: terminated" if sig == signal.SIGTERM else "tpk-opt: interrupted")
    assert "Traceback" not in err
    time.sleep(0.2)
    assert [w for w in workers if _alive(w)] == []
    assert list(tmp_path.iterdir()) == []  # no partial output, no temporary file


def test_a_process_pool_left_by_an_exception_ends_its_workers():
    from tpk_opt.core.workers import process_pool

    with pytest.raises(RuntimeError, match="stop"):
        with process_pool(2) as pool:
            pool.submit(time.sleep, 30)
            pool.submit(time.sleep, 30)
            start = time.monotonic()  # the workers start on submit; on a loaded machine that takes a while
            while len(pool._processes) < 2 and time.monotonic() - start < 20:
                time.sleep(0.05)
            workers = list(pool._processes.values())
            raise RuntimeError("stop")
    assert workers and not any(p.is_alive() for p in workers)


# ---------------------------------------------------------------- a failed schedule is no schedule
@pytest.mark.slow  # the default suite's time (2 minutes on two cores)
def test_an_infeasible_schedule_prints_no_figures_and_writes_no_csv(capsys, tmp_path):
    out_csv = tmp_path / "schedule.csv"
    code, out, err = run(capsys, "schedule", "--pressure", "11", "--max-rate-deg-s", "300", "-o", out_csv)
    assert code == 1 and "infeasible" in out
    assert "18.9000" not in out and "time_s,angle_deg" not in out and "nothing written" in err
    assert list(tmp_path.iterdir()) == []
    code, out, _ = run(capsys, "schedule", "--pressure", "11", "--max-rate-deg-s", "300", "--json")
    data = json.loads(out)
    assert code == 1 and data["status"] == "infeasible" and not data["success"]
    assert data["exit_speed_mps"] is None and data["peak_overload_g"] is None and data["schedule"] is None


# ---------------------------------------------------------------- design's bounds
def test_default_bounds_stay_within_each_keys_valid_range(launcher):
    assert default_bounds(launcher, "cylinder_pressure_bar") == (22.0, 2000.0)  # 10 x 220 is past 2000
    # the tolerance box must stay above the surface: 0.1 x 100 bar less 15 bar would not
    tight = launcher.replace(cylinder_pressure_bar=100.0, tolerance_cylinder_pressure_bar=15.0)
    low, high = default_bounds(tight, "cylinder_pressure_bar")
    assert high == 1000.0 and 16.01325 < low < 16.01326
    for value in (low, high):
        tight.replace(cylinder_pressure_bar=value)  # both ends are accepted by the configuration
    with pytest.raises(Exception, match="leaves the valid range"):
        tight.replace(cylinder_pressure_bar=16.01325)


def test_the_answer_is_held_exactly_to_its_bounds_and_reported_binding():
    bounds = {"cylinder_pressure_bar": (22.0, 2000.0), "chamber_volume_m3": (0.00025, 0.005)}
    # IPOPT's answers of the issue, past their upper bounds by its bound_relax_factor
    sol = SimpleNamespace(values={"cylinder_pressure_bar": 2000.0000187640594,
                                  "chamber_volume_m3": 0.005000000049863217})
    hold_to_bounds(sol, bounds)
    assert sol.values == {"cylinder_pressure_bar": 2000.0, "chamber_volume_m3": 0.005}
    inside = SimpleNamespace(values={"cylinder_pressure_bar": 1999.999986769032, "chamber_volume_m3": 0.003})
    hold_to_bounds(inside, bounds)
    assert inside.values == {"cylinder_pressure_bar": 2000.0, "chamber_volume_m3": 0.003}
    # one depth, half-open valve, far under the limit: only the two bounds bind
    held = SimpleNamespace(values=sol.values, openings=[0.5], worst_g=np.array([10.0]), peaks_g=np.array([10.0]))
    binding = _binding(held, tuple(bounds), bounds, [10.0], [2.0], [SimpleNamespace(max_overload_g=70.0)],
                       "chamber_volume_m3")
    assert [b["text"] for b in binding] == ["cylinder_pressure_bar at its upper bound 2000 bar",
                                            "chamber_volume_m3 at its upper bound 0.005 m3"]


@pytest.mark.slow  # CI's budget: the default suite runs in 2 minutes
def test_a_design_at_the_plausible_limit_is_held_there_not_blamed_on_the_user(capsys):
    code, out, err = run(capsys, "design", "--free", "cylinder_pressure_bar", "--free", "chamber_volume_m3",
                         "--minimize", "chamber_volume_m3", "--pressures", "2:2:1", "--json", "-q")
    data = json.loads(out)
    assert code == 0 and data["status"] == "optimal", err
    assert data["bounds"]["cylinder_pressure_bar"] == [22.0, 2000.0]
    assert data["design"]["cylinder_pressure_bar"] == 2000.0
    assert {"kind": "upper-bound", "key": "cylinder_pressure_bar", "value": 2000.0,
            "text": "cylinder_pressure_bar at its upper bound 2000 bar"} in data["binding"]


# ---------------------------------------------------------------- export
def test_export_refuses_a_table_without_meta(capsys, tmp_path, small_table):
    bare = tmp_path / "bare.csv"
    bare.write_text("".join(ln for ln in small_table.read_text().splitlines(True) if not ln.startswith("#")))
    code, out, err = run(capsys, "export", bare)
    assert code == 2 and out == "" and len(err.strip().splitlines()) == 1 and "no metadata" in err


def test_export_says_when_the_table_is_for_another_configuration(capsys, tmp_path, small_table):
    """The export runs the gate against the pinned configuration (the embedded defaults without
    --config): a table built for another fails it, with the difference listed, and nothing is written."""
    table = read_table(small_table)
    table.meta["config"]["launcher"]["vehicle_mass_kg"] = 21.0
    other = tmp_path / "other.csv"
    table.write(other)
    code, out, err = run(capsys, "export", other)
    assert code == 1 and out == ""
    assert "table: meta.config.launcher.vehicle_mass_kg: table 21.0, configuration 20.0" in err
    assert "fails the gate" in err and "nothing written" in err
    cfg = tmp_path / "l.toml"
    cfg.write_text("[launcher]\nvehicle_mass_kg = 20.0\n")
    code, out, err = run(capsys, "export", other, "--config", cfg, "-o", tmp_path / "t.h")
    assert code == 2 and out == "" and len(err.strip().splitlines()) == 1
    assert f"argument --config: the table was not built for '{cfg}'" in err and not (tmp_path / "t.h").exists()


def test_export_self_test_checks_its_size_before_allocating(capsys, tmp_path, small_table, launcher):
    from tpk_opt.config.environment import depth_to_pressure_bar

    table = read_table(small_table)
    deep = dict(table.rows[-1], depth_m=2_000_000.0)
    deep["pressure_bar"] = float(depth_to_pressure_bar(2_000_000.0, *launcher.sea))
    table.meta["grid"]["requested_depths_m"].append(2_000_000.0)
    path = tmp_path / "deep.csv"
    Table(table.meta, table.rows + [deep]).write(path)
    start = time.monotonic()
    code, out, err = run(capsys, "export", path, "--self-test", "-o", tmp_path / "t.h")
    assert code == 2 and out == "" and len(err.strip().splitlines()) == 1, err
    assert "argument --self-test: the rows span" in err and "more than 10,000,000" in err
    assert time.monotonic() - start < 5 and not (tmp_path / "t.h").exists()


@pytest.mark.skipif(shutil.which(os.environ.get("CC", "cc")) is None and shutil.which("gcc") is None,
                    reason="no C compiler")
def test_the_header_compiles_warning_free_where_it_is_included_but_not_called(capsys, tmp_path, small_table):
    from tpk_opt.deliverables.firmware import C_FLAGS

    assert run(capsys, "export", small_table, "-o", tmp_path / "tpk_valve_table.h", "-q")[0] == 0
    (tmp_path / "a.c").write_text('#include "tpk_valve_table.h"\nint a(void);\nint a(void) { return 0; }\n')
    (tmp_path / "b.c").write_text('#include "tpk_valve_table.h"\nint b(int32_t d);\n'
                                  "int b(int32_t d) { return tpk_motor_steps(d); }\n")
    cc = shutil.which(os.environ.get("CC", "cc")) or shutil.which("gcc")
    for unit in ("a.c", "b.c"):
        done = subprocess.run([cc, *C_FLAGS, "-Wunused", "-c", unit, "-o", unit + ".o"], cwd=tmp_path,
                              capture_output=True, text=True)
        assert done.returncode == 0 and done.stderr == "", done.stderr


# ---------------------------------------------------------------- table's flags
def test_table_sensitivities_to_csv_is_refused_before_the_work(capsys, tmp_path):
    start = time.monotonic()
    code, out, err = run(capsys, "table", "--pressures", "5:6:1", "--sensitivities", "-o", tmp_path / "t.csv")
    assert code == 2 and out == "" and len(err.strip().splitlines()) == 1
    assert "argument --sensitivities: only the JSON form holds them" in err
    assert time.monotonic() - start < 1 and list(tmp_path.iterdir()) == []


def test_table_to_a_file_prints_a_summary_not_the_table(capsys, tmp_path):
    code, out, err = run(capsys, "table", "--pressures", "5:6:1", "-o", tmp_path / "t.csv", "-q")
    assert code == 0 and out.splitlines() == [f"2 rows (csv) in {tmp_path / 't.csv'}: depths 39.66 ... 49.61 m, "
                                              "2 ok"]


@pytest.mark.parametrize("argv, message", [
    (["table", "--depths", "-10:10:5"], "tpk-opt table: argument --depths: depths must be finite and >= 0, got -10"),
    (["table", "--pressures", "-2:3:1"], "tpk-opt table: argument --pressures: "),
])
def test_a_negative_range_gets_its_own_message(capsys, argv, message):
    code, out, err = run(capsys, *argv)
    assert code == 2 and out == "" and err.startswith(message) and "expected one argument" not in err


# ---------------------------------------------------------------- bounded work far past the launcher
@pytest.mark.slow  # CI's budget: the default suite runs in 2 minutes
def test_a_design_over_depths_out_of_reach_is_infeasible_without_the_joint_problem(capsys):
    start = time.monotonic()
    code, out, err = run(capsys, "design", "--free", "chamber_volume_m3", "--minimize", "chamber_volume_m3",
                         "--depths", "10:300:50", "--json")
    data = json.loads(out)
    assert code == 1 and data["status"] == "infeasible" and data["ipopt_status"].startswith("not solved")
    assert [s["depth_m"] for s in data["shortfalls"]] == [160.0, 210.0, 260.0]  # 10, 60, 110 m are reachable
    assert all(s["best_speed_mps"] < 18.9 - 1 for s in data["shortfalls"])
    assert "3 of 6 depths fall short even with the design best for each alone" in data["message"]
    assert "depths the start does not serve screened alone" in err
    assert time.monotonic() - start < 20  # was > 590 s for 10:500:10 before the screening (about 13 s now)


@pytest.mark.extended  # about 37 s, beyond CI's ten minutes (its rows' launches stall and are followed)
def test_a_table_far_below_the_launcher_is_quick_and_all_no_exit(capsys, tmp_path):
    start = time.monotonic()
    code, out, err = run(capsys, "table", "--depths", "1200:2000:200", "-o", tmp_path / "deep.csv")
    rows = read_table(tmp_path / "deep.csv").rows
    assert code == 0 and [r["status"] for r in rows] == ["no-exit"] * 5
    # each row's launches stall and are followed to their end (up to 2 s of launch each,
    # tpk_opt.model.stall): about 37 s on two cores, where a launch ended at its first stall took under 15 s
    assert "table: 5 rows (0 inserted): 5 no-exit" in err and time.monotonic() - start < 60


@pytest.mark.slow  # 3 s each: the default suite's time (tests/cli/test_signals_and_streams.py runs the quick ones)
@pytest.mark.parametrize("sig, code, word", [(signal.SIGTERM, 143, "terminated"), (signal.SIGINT, 130, "interrupted")])
def test_a_signal_stops_a_long_check_inside_the_integrator(tmp_path, sig, code, word):
    """CasADi catches an exception a signal raises inside one of its calls ("rhs failed:
    KeyboardInterrupt") and goes on; the CLI raises it again until it unwinds, so a long ``check``
    stops within a second or so with the signal's exit code (it once ran on after SIGTERM)."""
    table = Path(__file__).resolve().parents[2] / "tables" / "default.csv"
    proc = subprocess.Popen([sys.executable, "-m", "tpk_opt.cli", "check", str(table), "--every-step"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=tmp_path)
    time.sleep(3.0)  # the adaptive launches of --every-step take about 25 s in all
    proc.send_signal(sig)
    try:
        out, err = proc.communicate(timeout=10)
    except subprocess.TimeoutExpired:
        proc.kill()
        pytest.fail("the check went on after the signal")
    assert proc.returncode == code and f"tpk-opt: {word}" in err and "Traceback" not in err


def _blocked_signals_at_start(path):
    path.write_text(" ".join(str(int(s)) for s in sorted(signal.pthread_sigmask(signal.SIG_BLOCK, []))))


@pytest.mark.skipif(not hasattr(signal, "pthread_sigmask"), reason="needs POSIX signal masks")
def test_a_worker_holds_the_stop_signals_until_its_own_handlers_are_set(tmp_path):
    # a forked worker inherits the command's SIGTERM handler, which raises: a SIGTERM from the pool's
    # stop that landed before the worker's setup printed a traceback from the worker (CI, once).
    from concurrent.futures import wait

    from tpk_opt.core import workers

    record = tmp_path / "mask"
    with workers._Pool(max_workers=1, initializer=_blocked_signals_at_start, initargs=(record,)) as pool:
        wait([pool.submit(int, 1)])
    held = {int(signal.SIGINT), int(signal.SIGTERM)}
    assert held <= set(map(int, record.read_text().split()))
    with workers.process_pool(1) as pool:  # and the worker's own setup releases them
        assert not held & set(map(int, pool.submit(signal.pthread_sigmask, signal.SIG_BLOCK, []).result()))
    assert not held & set(map(int, signal.pthread_sigmask(signal.SIG_BLOCK, [])))  # the parent's mask is back


def test_the_commands_repeated_signal_waits_for_the_workers_cleanup():
    # the CLI raises its signal's exception again every 50 ms until the command unwinds; landing inside
    # the pool's cleanup it once cut it short and left workers running (montecarlo hung after SIGTERM).
    # Here it is raised every millisecond: the cleanup still ends every worker, and then it arrives.
    import signal as sig

    from tpk_opt import cli
    from tpk_opt.core.workers import process_pool

    workers = []

    def repeat(signum, frame):  # the CLI's repeat, until the workers are gone (then the test runs on)
        if workers and not any(p.is_alive() for p in workers):
            return
        cli._repeat(signum, frame)

    previous = sig.signal(sig.SIGALRM, repeat)
    cli._pending[:] = [cli.Terminated]
    try:
        with pytest.raises(cli.Terminated):
            with process_pool(2) as pool:
                pool.submit(time.sleep, 30)
                pool.submit(time.sleep, 30)
                start = time.monotonic()
                while len(pool._processes) < 2 and time.monotonic() - start < 20:
                    time.sleep(0.01)
                workers = list(pool._processes.values())
                sig.setitimer(sig.ITIMER_REAL, 0.001, 0.001)
                time.sleep(1)  # the repeated signal arrives here and unwinds the block
    finally:
        cli._pending.clear()
        sig.setitimer(sig.ITIMER_REAL, 0)
        sig.signal(sig.SIGALRM, previous)
    assert len(workers) == 2 and not any(p.is_alive() for p in workers)
