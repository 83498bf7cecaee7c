"""The default (complete) check against the midpoint-only check, in the same run; with ``--deliver``,
``export`` and ``report`` with and without a check record (issue 43).

    python benchmarks/bench_check.py [--runs 5] [--table tables/default.csv] [--config launcher.toml]
                                     [--every-step] [--deliver] [--write-results]

Each command runs as a fresh process (as a user or CI runs it), interleaved so that the machine's drift
hits all alike; the medians and their ratio to ``check --midpoints`` are printed (the ratios are the
figures to quote). ``--every-step`` adds the exhaustive step-end check (about 30 s on the default table).

``--deliver`` times, instead, what hands the table on: ``check --record`` once (the record), then
interleaved ``export`` and ``report`` as they run without a record (the gate first) and with the
record (``--check-record``: the gate is not run; the benchmark stops if a run does not say so). The
ratio to quote is ``report`` with the record against ``export`` without one (the issue's "report with
a matching check record within 2x export's time"); the ratio to ``export`` with the record is printed
too. ``--write-results`` writes ``results_check_record.json`` then (``results_check.json`` without it).
"""
import argparse
import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
#: What ``export`` and ``report`` say on stderr when they take a record's verdict.
REUSED = "the gate is not run again"


def fresh(cmd, reused=False):
    """``(seconds, stdout)`` of one fresh process (exit 0 or 1; with ``reused`` it must have said :data:`REUSED`)."""
    t = time.perf_counter()
    proc = subprocess.run(cmd, capture_output=True, text=True)
    seconds = time.perf_counter() - t
    if proc.returncode not in (0, 1):
        raise SystemExit(f"bench_check: {' '.join(cmd)} exited {proc.returncode}: {proc.stderr.strip()}")
    if reused and REUSED not in proc.stderr:
        raise SystemExit(f"bench_check: {' '.join(cmd)} ran the gate: {proc.stderr.strip()}")
    return seconds, proc.stdout


def interleaved(commands, runs, reused=()):
    """``({name: median seconds}, {name: stdout})`` of each command over ``runs`` interleaved fresh runs
    (after one warm-up run each, which writes the bytecode caches)."""
    outputs = {name: fresh(cmd, name in reused)[1] for name, cmd in commands.items()}
    times = {name: [] for name in commands}
    for _ in range(runs):
        for name, cmd in commands.items():
            times[name].append(fresh(cmd, name in reused)[0])
    return {name: statistics.median(t) for name, t in times.items()}, outputs


def check_modes(args, base):
    commands = {"midpoints": base + ["--midpoints"], "complete": base}
    if args.every_step:
        commands["complete_every_step"] = base + ["--every-step"]
    seconds, outputs = interleaved(commands, args.runs)
    points = {name: json.loads(out)["n_points"] for name, out in outputs.items()}
    res = {"table": Path(args.table).name, "runs": args.runs, "seconds": seconds, "points": points,
           "ratio_to_midpoints": {name: s / seconds["midpoints"] for name, s in seconds.items()}}
    print(f"check of {res['table']} (fresh processes, median of {args.runs}, interleaved)")
    for name in commands:
        print(f"   {name:<22}{points[name]:>7} points{seconds[name]:9.3f} s{res['ratio_to_midpoints'][name]:7.2f}x")
    return res, "results_check.json"


def deliver(args, base, work):
    record = work / "check.json"
    cli = base[:3]
    check_s, out = fresh(base + ["--record", str(record)])
    points = json.loads(out)["n_points"]
    table = [args.table] + (["--config", args.config] if args.config else [])
    commands = {
        "export": cli + ["export", *table, "-q", "-o", str(work / "h.h")],
        "export_with_record": cli + ["export", *table, "-q", "-o", str(work / "h.h"), "--check-record", str(record)],
        "report": cli + ["report", *table, "-q", "-o", str(work / "r.html")],
        "report_with_record": cli + ["report", *table, "-q", "-o", str(work / "r.html"), "--check-record",
                                     str(record)],
    }
    seconds, _ = interleaved(commands, args.runs, reused=("export_with_record", "report_with_record"))
    res = {"table": Path(args.table).name, "runs": args.runs, "points": points, "check_with_record_s": check_s,
           "seconds": seconds, "report_with_record_to_export": seconds["report_with_record"] / seconds["export"],
           "report_with_record_to_export_with_record":
               seconds["report_with_record"] / seconds["export_with_record"],
           "report_with_record_to_report": seconds["report_with_record"] / seconds["report"]}
    print(f"export and report of {res['table']} ({points} points; fresh processes, median of {args.runs}, "
          f"interleaved; check --record once: {check_s:.3f} s)")
    for name in commands:
        print(f"   {name:<22}{seconds[name]:9.3f} s{seconds[name] / seconds['export']:7.2f}x export")
    print(f"   report with the record / export with the record: "
          f"{res['report_with_record_to_export_with_record']:.2f}x; / report: "
          f"{res['report_with_record_to_report']:.2f}x")
    return res, "results_check_record.json"


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--table", default=str(HERE.parent / "tables" / "default.csv"))
    ap.add_argument("--config")
    ap.add_argument("--every-step", action="store_true")
    ap.add_argument("--deliver", action="store_true", help="export and report with and without a check record")
    ap.add_argument("--write-results", action="store_true")
    args = ap.parse_args(argv)
    base = [sys.executable, "-m", "tpk_opt.cli", "check", args.table, "--json", "-q"]
    if args.config:
        base += ["--config", args.config]
    with tempfile.TemporaryDirectory(prefix="bench_check_") as work:
        res, name = deliver(args, base, Path(work)) if args.deliver else check_modes(args, base)
    if args.write_results:
        (HERE / name).write_text(json.dumps(res, indent=2) + "\n")


if __name__ == "__main__":
    main()
