"""Monte Carlo at scale: the batch path against the adaptive path at 10 bar, in one run.

usage: python benchmarks/bench_montecarlo.py [--samples N] [--adaptive-samples M] [--million]
                                             [--no-compile] [--write-results [FILE.json]]

* speed: ``N`` samples (default 1e5) through the batch path and ``M`` (default 2000) through the
  adaptive path, both on a process pool of 2 workers, at the nominal 10 bar setting (278 steps);
  the figure is the ratio of the wall time per sample;
* accuracy: the batch and the adaptive path on the same ``M`` draws, sample by sample
  (largest difference of exit speed and peak overload);
* ``--million``: 1e6 samples through the batch path, its wall time and the peak resident memory
  of this process and of the largest of the workers that ran it (each reports its own).

The compiled functions go into a temporary cache of this run's own (about 20 s to compile),
never the user's; ``--no-compile`` runs CasADi's virtual machine.
"""
import argparse
import atexit
import json
import os
import resource
import shutil
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

CACHE_DIR = Path(tempfile.mkdtemp(prefix="tpk_opt_bench_mc_"))
atexit.register(shutil.rmtree, CACHE_DIR, True)
os.environ["TPK_OPT_CACHE"] = "off"

import numpy as np  # noqa: E402

from tpk_opt import Launcher, montecarlo, shooting  # noqa: E402

PRESSURE_BAR, STEPS, WORKERS = 10.0, 278, 2


def _own_peak_memory_mb(_=None):
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def _run(samples, method, seed):
    """``(wall time [s], result, largest peak memory of the pool's workers [MB])``."""
    t = time.perf_counter()
    with ProcessPoolExecutor(WORKERS) as pool:
        res = montecarlo(Launcher.default(), PRESSURE_BAR, STEPS, samples, seed=seed, executor=pool, method=method)
        elapsed = time.perf_counter() - t
        # each worker reports its own peak (RUSAGE_CHILDREN would count the compiler's too)
        workers_mb = max(pool.map(_own_peak_memory_mb, range(8 * WORKERS)))
    return elapsed, res, workers_mb


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=100_000)
    ap.add_argument("--adaptive-samples", type=int, default=2000)
    ap.add_argument("--million", action="store_true", help="also 1e6 samples through the batch path")
    ap.add_argument("--no-compile", action="store_true", help="only the virtual machine")
    ap.add_argument("--write-results", nargs="?", const=str(Path(__file__).with_name("results_montecarlo.json")))
    args = ap.parse_args(argv)
    la = Launcher.default()
    out = {"pressure_bar": PRESSURE_BAR, "motor_steps": STEPS, "workers": WORKERS, "compiled": False}
    if not args.no_compile:
        os.environ["TPK_OPT_CACHE"] = str(CACHE_DIR)
        t = time.perf_counter()
        shooting.compile_batch_functions(la)
        out.update(compiled=shooting.runs_compiled(la), compile_s=time.perf_counter() - t)
    t_a, adaptive, _ = _run(args.adaptive_samples, "adaptive", seed=1)
    t_s, same, _ = _run(args.adaptive_samples, "batch", seed=1)
    t_b, batch, _ = _run(args.samples, "batch", seed=2)
    out["speed"] = {"adaptive_samples": args.adaptive_samples, "adaptive_s": t_a,
                    "adaptive_ms_per_sample": 1e3 * t_a / args.adaptive_samples,
                    "batch_samples": args.samples, "batch_s": t_b, "batch_ms_per_sample": 1e3 * t_b / args.samples,
                    "ratio_per_sample": (t_a / args.adaptive_samples) / (t_b / args.samples)}
    out["accuracy"] = {"samples": args.adaptive_samples,
                       "max_exit_speed_difference_mps": float(np.nanmax(np.abs(same.exit_speeds_mps
                                                                                - adaptive.exit_speeds_mps))),
                       "max_peak_overload_difference_g": float(np.max(np.abs(same.peak_overloads_g
                                                                             - adaptive.peak_overloads_g)))}
    out["batch_result"] = {k: v for k, v in batch.to_dict().items() if k.startswith(("fraction", "speed_mean"))}
    if args.million:
        t_m, million, workers_mb = _run(1_000_000, "batch", seed=3)
        out["million"] = {"s": t_m, "fallbacks": million.adaptive_fallbacks,
                          "this_process_mb": _own_peak_memory_mb(), "largest_worker_mb": workers_mb,
                          **{k: v for k, v in million.to_dict().items() if k.startswith("fraction_over")}}
    text = json.dumps(out, indent=2)
    print(text)
    if args.write_results:
        Path(args.write_results).write_text(text + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
