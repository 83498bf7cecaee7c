"""The real-gas air model's cost: the default table (2...11 bar, refined) with real-gas air against
the ideal gas, in one run, in CasADi's virtual machine and with compiled functions.

usage: python benchmarks/bench_real_gas.py [--repeats N] [--no-compile] [--write-results [FILE.json]]

Each figure is the median of ``--repeats`` in-process builds after one warm-up build (the
functions are built once per geometry, as in a session that builds several tables); the
first build of each (graph construction included) is reported beside. The compiled
functions go into a temporary cache of this run's own (compiling the real-gas functions takes
about a minute), never the user's.
"""
import argparse
import atexit
import json
import os
import shutil
import statistics
import sys
import tempfile
import time
from pathlib import Path

CACHE_DIR = Path(tempfile.mkdtemp(prefix="tpk_opt_bench_real_gas_"))
atexit.register(shutil.rmtree, CACHE_DIR, True)
os.environ["TPK_OPT_CACHE"] = "off"

from tpk_opt import Launcher, build_table, cache, shooting  # noqa: E402  # noqa: E402

VARIANTS = {"ideal": Launcher.default(), "real-air": Launcher.default().replace(equation_of_state="real-air")}


def _time(fn):
    t = time.perf_counter()
    out = fn()
    return time.perf_counter() - t, out


def measure(launcher, repeats):
    first, table = _time(lambda: build_table(launcher))
    times = [_time(lambda: build_table(launcher))[0] for _ in range(repeats)]
    return {"first_s": first, "median_s": statistics.median(times), "rows": len(table.rows)}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--no-compile", action="store_true", help="only the virtual machine")
    ap.add_argument("--write-results", nargs="?", const=str(Path(__file__).with_name("results_real_gas.json")))
    args = ap.parse_args(argv)
    results = {"virtual_machine": {}, "compiled": {}}
    for name, la in VARIANTS.items():
        results["virtual_machine"][name] = measure(la, args.repeats)
    if not args.no_compile:
        os.environ["TPK_OPT_CACHE"] = str(CACHE_DIR)
        for name, la in VARIANTS.items():
            t, _ = _time(lambda la=la: shooting.compile_batch_functions(la))
            shooting.shooter_of.cache_clear()
            assert shooting.runs_compiled(la), "the compiled functions did not load"
            results["compiled"][name] = {"compile_s": t, **measure(la, args.repeats)}
        cache.clear() if hasattr(cache, "clear") else None
    print(f"{'default table (refined)':<30}{'ideal':>10}{'real-air':>10}{'ratio':>8}")
    for mode, rows in results.items():
        if rows:
            ideal, real = rows["ideal"]["median_s"], rows["real-air"]["median_s"]
            rows["ratio"] = real / ideal
            print(f"{mode.replace('_', ' '):<30}{ideal:>9.3f}s{real:>9.3f}s{real / ideal:>7.1f}x")
    if args.write_results:
        Path(args.write_results).write_text(json.dumps(results, indent=2) + "\n")
        print(f"wrote {args.write_results}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
