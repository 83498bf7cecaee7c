"""The default (complete) check against the midpoint-only check, in the same run.

    python benchmarks/bench_check.py [--runs 5] [--table tables/default.csv] [--config launcher.toml]
                                     [--every-step] [--write-results]

Each command runs as a fresh process (as a user or CI runs it), interleaved so that the machine's drift
hits all alike; the medians and their ratio to ``check --midpoints`` are printed (the ratios are the
figures to quote). ``--every-step`` adds the exhaustive step-end check (about 30 s on the default table).
"""
import argparse
import json
import statistics
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent


def fresh(cmd):
    t = time.perf_counter()
    proc = subprocess.run(cmd, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    if proc.returncode not in (0, 1):
        raise SystemExit(f"bench_check: {' '.join(cmd)} exited {proc.returncode}")
    return time.perf_counter() - t, json.loads(proc.stdout)["n_points"]


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--table", default=str(HERE.parent / "tables" / "default.csv"))
    ap.add_argument("--config")
    ap.add_argument("--every-step", action="store_true")
    ap.add_argument("--write-results", action="store_true")
    args = ap.parse_args(argv)
    base = [sys.executable, "-m", "tpk_opt.cli", "check", args.table, "--json", "-q"]
    if args.config:
        base += ["--config", args.config]
    commands = {"midpoints": base + ["--midpoints"], "complete": base}
    if args.every_step:
        commands["complete_every_step"] = base + ["--every-step"]
    for cmd in commands.values():  # bytecode caches written once
        fresh(cmd)
    times, points = {name: [] for name in commands}, {}
    for _ in range(args.runs):
        for name, cmd in commands.items():
            t, points[name] = fresh(cmd)
            times[name].append(t)
    seconds = {name: statistics.median(t) for name, t in times.items()}
    res = {"table": Path(args.table).name, "runs": args.runs, "seconds": seconds, "points": points,
           "ratio_to_midpoints": {name: s / seconds["midpoints"] for name, s in seconds.items()}}
    print(f"check of {res['table']} (fresh processes, median of {args.runs}, interleaved)")
    for name in commands:
        print(f"   {name:<22}{points[name]:>7} points{seconds[name]:9.3f} s{res['ratio_to_midpoints'][name]:7.2f}x")
    if args.write_results:
        (HERE / "results_check.json").write_text(json.dumps(res, indent=2) + "\n")


if __name__ == "__main__":
    main()
