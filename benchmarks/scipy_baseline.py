"""What a user would write instead of tpk_opt: solve_ivp with terminal events + brentq per depth.

usage: python benchmarks/scipy_baseline.py --depths LO:HI:STEP [--rtol R]

Prints one CSV line per depth: depth_m,pressure_bar,area_mm2,exit_speed_mps,peak_overload_g,status.
The model is tests/scipy_reference.py (the plain model of docs/model.md).
"""
import argparse
import sys
from pathlib import Path

import numpy as np
from scipy.optimize import brentq

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))
from scipy_reference import Plain, launch  # noqa: E402

A_MAX_MM2, TARGET, LIMIT = 46.9351, 18.9, 70.0


def solve_depth(pressure_bar, rtol, xtol_mm2=1e-6):
    """Area for the target speed, capped by the overload limit and the open valve."""
    def run(area):
        q = Plain(area=area * 1e-6, p_out=pressure_bar * 1e5)
        return launch(q, rtol=rtol, atol=None if rtol < 1e-11 else np.array([1e-9, 1e-6, 1e-9, 1e-6, 1e-9, 1e-8]))

    def speed_miss(area):
        r = run(area)
        return (r["exit_speed"] if r["status"] == "ok" else 0.0) - TARGET

    full = run(A_MAX_MM2)
    if full["status"] != "ok" or full["exit_speed"] < TARGET:
        area, status = A_MAX_MM2, "valve-limited"
    else:
        area, status = brentq(speed_miss, 0.2 * A_MAX_MM2, A_MAX_MM2, xtol=xtol_mm2), "ok"
    r = run(area)
    if r["peak_overload"] > LIMIT:
        area = brentq(lambda a: run(a)["peak_overload"] - LIMIT, 0.2 * A_MAX_MM2, area, xtol=xtol_mm2)
        r, status = run(area), "overload-limited"
    return area, r["exit_speed"], r["peak_overload"], status


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--depths", default="10:98:1")
    ap.add_argument("--rtol", type=float, default=1e-8)
    args = ap.parse_args(argv)
    lo, hi, step = (float(v) for v in args.depths.split(":"))
    print("depth_m,pressure_bar,area_mm2,exit_speed_mps,peak_overload_g,status")
    for depth in np.arange(lo, hi + step / 2, step):
        p = 1.01325 + 1025.0 * 9.80665 * depth / 1e5
        area, v, n, status = solve_depth(p, args.rtol)
        print(f"{depth:.6g},{p:.10g},{area:.10g},{v:.10g},{n:.10g},{status}", flush=True)


if __name__ == "__main__":
    main()
