"""tpk_opt against a plain scipy baseline, side by side, in one run.

usage: python benchmarks/bench.py [--repeats N] [--quick] [--big [--deep]] [--write-results [FILE.json]]

1. one launch: simulate vs solve_ivp (DOP853, terminal event)
2. the default 10-row table: build_table vs solve_ivp + brentq per depth, both
   with the compiled functions (warm) and in CasADi's virtual machine (cold)
3. a fine table, depths 10...98 m every metre (89 rows), the same ways
4. fresh processes, interleaved, each beside the import floor
   (`python -c "import casadi, numpy"`): `import tpk_opt`, `tpk-opt check
   tables/default.csv`, `tpk-opt table --depths 10:98:1` (refined and
   `--no-refine`) cold (virtual machine) and warm (compiled cache), and the
   baseline script (all with Python's bytecode cache, as installed).
5. with ``--big``, big jobs as a new user runs them (fresh processes, no compiled cache), each
   once beside the default 11-row table's build and check (medians of 3) in the same run: a
   324 mm tube's ``table --depths 10:300:10`` and its complete ``check`` (written rows per
   requested row), the default 2-D table (``--temperatures 278:308:15``) beside the 1-D one,
   ``export`` beside ``report`` given ``check``'s record; with ``--deep`` also
   ``table --depths 10:2000:10`` and its check (many minutes).
The tables are built for exactly the requested grid (``refine=False``, as the
baseline does); the refinement's extra cost is reported beside them. Every
figure is a median of several runs, printed with its ratio to the baseline;
accuracy of both against a high-accuracy reference (solve_ivp, rtol 1e-12) at
each row's own area: exit speed and peak overload.

Works on a fresh clone: the compiled cache is built into a temporary
directory of its own (removed at the end), never the user's. Results are
printed; ``--write-results`` also writes them (default benchmarks/results.json).
"""
import argparse
import atexit
import json
import os
import platform
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent / "tests"))
sys.path.insert(0, str(HERE))
CACHE_DIR = Path(tempfile.mkdtemp(prefix="tpk_opt_bench_cache_"))  # this run's own compiled cache
atexit.register(shutil.rmtree, CACHE_DIR, True)
os.environ["TPK_OPT_CACHE"] = str(CACHE_DIR)

import scipy_baseline  # noqa: E402
from scipy_reference import Plain, launch  # noqa: E402

from tpk_opt import Launcher, build_table, simulate  # noqa: E402
from tpk_opt.config.environment import depth_to_pressure_bar  # noqa: E402
from tpk_opt.designpath.shooting import compile_batch_functions, runs_compiled, shooter_of  # noqa: E402


def median_time(fn, repeats):
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t)
    return statistics.median(times), out


def reference(pressure_bar, area_mm2):
    r = launch(Plain(area=area_mm2 * 1e-6, p_out=pressure_bar * 1e5), rtol=1e-12)
    return r["exit_speed"], r["peak_overload"]


def errors(rows):
    """Worst |exit speed| and |peak overload| error of (pressure, area, v, n) rows vs the reference."""
    dv, dn = 0.0, 0.0
    for p, a, v, n in rows:
        v_ref, n_ref = reference(p, a)
        if v is not None:
            dv = max(dv, abs(v - v_ref))
        dn = max(dn, abs(n - n_ref))
    return dv, dn


def baseline_rows(pressures):
    return [(p, *scipy_baseline.solve_depth(p, 1e-8)[:3]) for p in pressures]


def tpk_rows(table):
    return [(r["pressure_bar"], r["area_mm2"], r["exit_speed_mps"], r["peak_overload_g"]) for r in table.rows]


def fresh_process(cmd, env):
    t = time.perf_counter()
    subprocess.run(cmd, check=True, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    return time.perf_counter() - t


#: The fresh-process rows of section 4: name -> (command after the interpreter, compiled cache on).
def fresh_commands():
    table = ["-m", "tpk_opt.cli", "table", "--depths", "10:98:1", "-q", "-o", str(CACHE_DIR / "bench_table.csv")]
    return {
        "floor": (["-c", "import casadi, numpy"], False),
        "import_tpk_opt": (["-c", "import tpk_opt"], False),
        "check_default": (["-m", "tpk_opt.cli", "check", str(HERE.parent / "tables" / "default.csv"), "-q"], False),
        "table_cold": (table, False),
        "table_warm": (table, True),
        "table_no_refine_cold": (table + ["--no-refine"], False),
        "table_no_refine_warm": (table + ["--no-refine"], True),
        "scipy_script": ([str(HERE / "scipy_baseline.py"), "--depths", "10:98:1"], False),
    }


def fresh_rows(runs):
    """Every command of :func:`fresh_commands` as a fresh process, ``runs`` times, interleaved (drift
    of the machine hits all alike): medians [s] and their ratios to the floor (``import casadi, numpy``).
    As after a normal install: Python's bytecode cache on (this machine sets PYTHONDONTWRITEBYTECODE,
    which would recompile every module at each start)."""
    base_env = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
    envs = {True: {**base_env, "TPK_OPT_CACHE": str(CACHE_DIR)}, False: {**base_env, "TPK_OPT_CACHE": "off"}}
    commands = {name: ([sys.executable, *cmd], envs[warm]) for name, (cmd, warm) in fresh_commands().items()}
    for cmd, env in commands.values():  # writes the bytecode caches once
        fresh_process(cmd, env)
    times = {name: [] for name in commands}
    for _ in range(runs):
        for name, (cmd, env) in commands.items():
            times[name].append(fresh_process(cmd, env))
    seconds = {name: statistics.median(t) for name, t in times.items()}
    return {"runs": runs, "seconds": seconds,
            "ratio_to_floor": {name: t / seconds["floor"] for name, t in seconds.items()},
            "scipy_over_table_warm": seconds["scipy_script"] / seconds["table_warm"]}


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--write-results", nargs="?", const=str(HERE / "results.json"), metavar="FILE.json",
                    help="also write the results as JSON (default benchmarks/results.json)")
    ap.add_argument("--quick", action="store_true", help="fewer repeats, skip the fresh-process section")
    ap.add_argument("--big", action="store_true", help="also the big jobs of section 5 (minutes)")
    ap.add_argument("--deep", action="store_true", help="with --big: also table --depths 10:2000:10 and its check")
    args = ap.parse_args(argv)
    rep = 1 if args.quick else args.repeats
    la = Launcher.default()
    results = {"machine": f"{platform.machine()}, {os.cpu_count()} cores, {platform.python_version()}"}

    t = time.perf_counter()
    print("compiling the batch functions once (generated C, cc -O1) ...", flush=True)
    compile_batch_functions(la)
    results["one_time_compile_s"] = time.perf_counter() - t
    t = time.perf_counter()
    build_table(la, pressures_bar=[5.0], refine=False)  # one-time load of the solver and shooter
    results["one_time_load_s"] = time.perf_counter() - t
    assert runs_compiled(la), "the compiled functions did not load"

    # 1. one launch
    p, a = 6.0, 26.39
    t_ours, r = median_time(lambda: simulate(la, p, a), max(rep, 5) * 4)
    t_base, b = median_time(lambda: launch(Plain(area=a * 1e-6, p_out=p * 1e5), rtol=1e-10), max(rep, 5) * 4)
    v_ref, n_ref = reference(p, a)
    results["launch"] = {"tpk_s": t_ours, "scipy_s": t_base, "speedup": t_base / t_ours,
                         "tpk_err": [abs(r.exit_speed_mps - v_ref), abs(r.peak_overload_g - n_ref)],
                         "scipy_err": [abs(b["exit_speed"] - v_ref), abs(b["peak_overload"] - n_ref)]}

    # 2. and 3. tables in one process, compiled (warm) and in the virtual machine (cold)
    grids = {"table_10": [2.0 + i for i in range(10)],
             "table_89": [float(depth_to_pressure_bar(h)) for h in np.arange(10.0, 98.5, 1.0)]}
    for name, pressures in grids.items():
        n = len(pressures)
        def tpk(refine=False, pressures=pressures):
            return build_table(la, pressures_bar=pressures, refine=refine)

        t_warm, table = median_time(tpk, max(rep, 3))
        t_refined, _ = median_time(lambda: tpk(refine=True), max(rep, 3))
        os.environ["TPK_OPT_CACHE"] = "off"
        shooter_of.cache_clear()
        t_cold, _ = median_time(tpk, max(rep, 3))
        os.environ["TPK_OPT_CACHE"] = str(CACHE_DIR)
        shooter_of.cache_clear()
        build_table(la, pressures_bar=[5.0], refine=False)
        t_base, base = median_time(lambda pressures=pressures: baseline_rows(pressures), rep)
        results[name] = {"rows": n, "tpk_s": t_warm, "tpk_cold_s": t_cold, "tpk_refined_s": t_refined,
                         "scipy_s": t_base, "speedup": t_base / t_warm, "speedup_cold": t_base / t_cold,
                         "tpk_ms_per_row": 1e3 * t_warm / n, "tpk_cold_ms_per_row": 1e3 * t_cold / n,
                         "scipy_ms_per_row": 1e3 * t_base / n,
                         "tpk_err": errors(tpk_rows(table)), "scipy_err": errors(base)}

    # 4. end to end, fresh processes
    if not args.quick:
        results["fresh_process"] = fresh_rows(max(rep, 5))
        f = results["fresh_process"]["seconds"]
        results["end_to_end_89"] = {"tpk_cold_s": f["table_no_refine_cold"], "tpk_warm_s": f["table_no_refine_warm"],
                                    "scipy_s": f["scipy_script"],
                                    "speedup_cold": f["scipy_script"] / f["table_no_refine_cold"],
                                    "speedup_warm": f["scipy_script"] / f["table_no_refine_warm"]}
        # the floor of the refined table: the import floor plus the in-process numerics (warm, refined)
        floor_numerics = f["floor"] + results["table_89"]["tpk_refined_s"]
        results["fresh_process"]["floor_plus_numerics_s"] = floor_numerics
        results["fresh_process"]["table_warm_vs_floor_plus_numerics"] = f["table_warm"] / floor_numerics

    if args.big:
        results["big_jobs"] = big_jobs(args.deep)
    report(results)
    if args.write_results:
        Path(args.write_results).write_text(json.dumps(results, indent=2) + "\n")
        print(f"\nwrote {args.write_results}")


#: A launcher far from the thesis's: a 324 mm tube (configuration keys that differ from the defaults).
TUBE_324 = """[launcher]
caliber_m = 0.324
vehicle_mass_kg = 250.0
cylinder_volume_m3 = 0.06
cylinder_pressure_bar = 200.0
chamber_volume_m3 = 0.025
stroke_m = 3.0
valve_area_max_mm2 = 900.0
[mission]
target_speed_mps = 12.0
max_overload_g = 40.0
"""


def big_jobs(deep=False):
    """Section 5: ``{job: seconds}`` of fresh processes without the compiled cache, with the ratios the
    performance targets are stated in (each job against the default table's build or check)."""
    env = {**{k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}, "TPK_OPT_CACHE": "off"}
    work = Path(tempfile.mkdtemp(prefix="tpk_opt_bench_big_"))
    atexit.register(shutil.rmtree, work, True)
    tube = work / "tube324.toml"
    tube.write_text(TUBE_324)

    def cli(*args):
        return [sys.executable, "-m", "tpk_opt.cli", *map(str, args), "-q"]

    default_table, tube_table = work / "default.csv", work / "tube.csv"
    out = {"default_table_s": statistics.median(fresh_process(cli("table", "-o", default_table), env)
                                                 for _ in range(3)),
           "default_check_s": statistics.median(fresh_process(cli("check", default_table), env) for _ in range(3))}
    print("big jobs: the 324 mm tube ...", flush=True)
    out["tube_table_s"] = fresh_process(cli("table", "--config", tube, "--depths", "10:300:10", "-o", tube_table), env)
    out["tube_rows_per_requested_row"] = (len(tube_table.read_text().splitlines()) - 5) / 30
    out["tube_table_workers2_s"] = fresh_process(cli("table", "--config", tube, "--depths", "10:300:10", "--workers", 2,
                                                     "-o", work / "tube2.csv"), env)
    out["tube_check_workers2_s"] = fresh_process(cli("check", tube_table, "--config", tube, "--workers", 2), env)
    record = work / "tube_check.json"
    out["tube_check_s"] = fresh_process(cli("check", tube_table, "--config", tube, "--record", record), env)
    out["tube_export_s"] = fresh_process(cli("export", tube_table, "--config", tube, "-o", work / "t.h"), env)
    out["tube_report_with_record_s"] = fresh_process(cli("report", tube_table, "--config", tube, "--check-record",
                                                         record, "-o", work / "t.html"), env)
    out["report_with_record_over_export"] = out["tube_report_with_record_s"] / out["tube_export_s"]
    print("big jobs: the default 2-D table ...", flush=True)
    out["table_2d_s"] = fresh_process(cli("table", "--temperatures", "278:308:15", "-o", work / "t2d.csv"), env)
    if deep:
        print("big jobs: table --depths 10:2000:10 ...", flush=True)
        out["deep_table_s"] = fresh_process(cli("table", "--depths", "10:2000:10", "-o", work / "deep.csv"), env)
        out["deep_check_s"] = fresh_process(cli("check", work / "deep.csv"), env)
    for job, base in (("tube_table_s", "default_table_s"), ("tube_check_s", "default_check_s"),
                      ("tube_table_workers2_s", "default_table_s"), ("tube_check_workers2_s", "default_check_s"),
                      ("table_2d_s", "default_table_s"), ("deep_table_s", "default_table_s"),
                      ("deep_check_s", "default_check_s")):
        if job in out:
            out[job.replace("_s", "_ratio")] = out[job] / out[base]
    return out


def report(res):
    print(f"\nmachine: {res['machine']}")
    for key in ("one_time_compile_s", "one_time_load_s"):
        if key in res:
            print(f"{key}: {res[key]:.2f} s")
    print(f"\n{'benchmark':<34}{'tpk_opt':>12}{'scipy':>12}{'ratio':>9}   accuracy vs reference (|dv| m/s, |dn| g)")
    la = res["launch"]
    print(f"{'1. one launch':<34}{la['tpk_s']*1e3:10.2f}ms{la['scipy_s']*1e3:10.2f}ms{la['speedup']:8.1f}x   "
          f"tpk {la['tpk_err'][0]:.1e}, {la['tpk_err'][1]:.1e}; "
          f"scipy {la['scipy_err'][0]:.1e}, {la['scipy_err'][1]:.1e}")
    for key, label in (("table_10", "2. default table, 10 rows"), ("table_89", "3. fine table, 89 rows")):
        t = res[key]
        print(f"{label + ', warm':<34}{t['tpk_s']:11.3f}s{t['scipy_s']:11.3f}s{t['speedup']:8.1f}x   "
              f"tpk {t['tpk_err'][0]:.1e}, {t['tpk_err'][1]:.1e}; "
              f"scipy {t['scipy_err'][0]:.1e}, {t['scipy_err'][1]:.1e}")
        print(f"{'   cold (virtual machine)':<34}{t['tpk_cold_s']:11.3f}s{t['scipy_s']:11.3f}s"
              f"{t['speedup_cold']:8.1f}x")
        print(f"{'   warm, per row':<34}{t['tpk_ms_per_row']:10.2f}ms{t['scipy_ms_per_row']:10.2f}ms")
        print(f"{'   warm, refined table':<34}{t['tpk_refined_s']:11.3f}s")
    if "fresh_process" in res:
        f = res["fresh_process"]
        print(f"\n4. fresh processes (median of {f['runs']}, interleaved)   time   x floor")
        labels = {"floor": "python -c 'import casadi, numpy'", "import_tpk_opt": "python -c 'import tpk_opt'",
                  "check_default": "tpk-opt check tables/default.csv",
                  "table_cold": "tpk-opt table --depths 10:98:1", "table_warm": "   with the compiled cache",
                  "table_no_refine_cold": "   --no-refine", "table_no_refine_warm": "   --no-refine, compiled cache",
                  "scipy_script": "scipy script, 89 rows"}
        for name, label in labels.items():
            print(f"   {label:<40}{f['seconds'][name]:7.3f}s{f['ratio_to_floor'][name]:7.2f}x")
        print(f"   scipy script / table with the compiled cache: {f['scipy_over_table_warm']:.1f}x; the table with the "
              f"cache / (floor + in-process refined table {f['floor_plus_numerics_s']:.3f} s): "
              f"{f['table_warm_vs_floor_plus_numerics']:.2f}x")
    if "end_to_end_89" in res:
        e = res["end_to_end_89"]
        print(f"{'4. CLI 89 rows, cold':<34}{e['tpk_cold_s']:11.3f}s{e['scipy_s']:11.3f}s{e['speedup_cold']:8.1f}x")
        print(f"{'4. CLI 89 rows, warm cache':<34}{e['tpk_warm_s']:11.3f}s{e['scipy_s']:11.3f}s"
              f"{e['speedup_warm']:8.1f}x")
    if "big_jobs" in res:
        b = res["big_jobs"]
        print("\n5. big jobs, fresh processes without the compiled cache        time   x default's")
        print(f"   {'tpk-opt table (default, 11 rows), median of 3':<58}{b['default_table_s']:8.2f}s")
        print(f"   {'tpk-opt check of it, median of 3':<58}{b['default_check_s']:8.2f}s")
        for job, label in (("tube_table", "324 mm tube, table --depths 10:300:10"),
                           ("tube_check", "   its complete check"), ("tube_table_workers2", "   table --workers 2"),
                           ("tube_check_workers2", "   check --workers 2"),
                           ("table_2d", "default 2-D table, 278:308:15 K"),
                           ("deep_table", "table --depths 10:2000:10"), ("deep_check", "   its complete check")):
            if job + "_s" in b:
                print(f"   {label:<58}{b[job + '_s']:8.2f}s{b[job + '_ratio']:7.1f}x")
        print(f"   324 mm tube: {b['tube_rows_per_requested_row']:.2f} written rows per requested row")
        print(f"   324 mm tube: export (runs the gate) {b['tube_export_s']:.2f} s, report given check's record "
              f"{b['tube_report_with_record_s']:.2f} s: {b['report_with_record_over_export']:.2f}x")


if __name__ == "__main__":
    main()
