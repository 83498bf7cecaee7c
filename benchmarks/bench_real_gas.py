"""The real-gas air model's cost: the default table (2...11 bar, refined) with real-gas air against
the ideal gas, in one run, in CasADi's virtual machine and with compiled functions.

usage: python benchmarks/bench_real_gas.py [--repeats N] [--no-compile] [--write-results [FILE.json]]

Each figure is the median of ``--repeats`` in-process builds after one warm-up build (the
functions are built once per geometry, as in a session that builds several tables); the
first build of each (graph construction included) is reported beside. The two variants'
builds alternate, so a drift of this shared machine's speed moves both alike. The compiled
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

from tpk_opt import Launcher, build_table, shooting  # noqa: E402

VARIANTS = {"ideal": Launcher.default(), "real-air": Launcher.default().replace(equation_of_state="real-air")}


def _time(fn):
    t = time.perf_counter()
    out = fn()
    return time.perf_counter() - t, out


def measure(launchers, repeats):
    """``{name: {"first_s", "median_s", "rows"}}`` of the launchers' default tables, their builds
    alternating."""
    first = {name: _time(lambda la=la: build_table(la)) for name, la in launchers.items()}
    times = {name: [] for name in launchers}
    for _ in range(repeats):
        for name, la in launchers.items():
            times[name].append(_time(lambda la=la: build_table(la))[0])
    return {name: {"first_s": first[name][0], "median_s": statistics.median(times[name]),
                   "rows": len(first[name][1].rows)} for name in launchers}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--no-compile", action="store_true", help="only the virtual machine")
    ap.add_argument("--write-results", nargs="?", const=str(Path(__file__).with_name("results_real_gas.json")))
    args = ap.parse_args(argv)
    results = {"virtual_machine": measure(VARIANTS, args.repeats), "compiled": {}}
    if not args.no_compile:
        os.environ["TPK_OPT_CACHE"] = str(CACHE_DIR)
        compile_s = {}
        for name, la in VARIANTS.items():
            compile_s[name], _ = _time(lambda la=la: shooting.compile_batch_functions(la))
        shooting.shooter_of.cache_clear()
        assert all(shooting.runs_compiled(la) for la in VARIANTS.values()), "the compiled functions did not load"
        results["compiled"] = measure(VARIANTS, args.repeats)
        for name in VARIANTS:
            results["compiled"][name]["compile_s"] = compile_s[name]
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
