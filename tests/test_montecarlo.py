"""Monte Carlo over the tolerance box: reproducible draws, any executor, the CLI."""
import json

import numpy as np
from conftest import run_cli as run

from tpk_opt import montecarlo


def test_montecarlo_robust_setting_never_over_limit_and_reproducible(launcher, robust_table):
    row = next(r for r in robust_table.rows if r["pressure_bar"] == 10.0)
    a = montecarlo(launcher, 10.0, row["motor_steps"], 120, seed=7)
    b = montecarlo(launcher, 10.0, row["motor_steps"], 120, seed=7)
    c = montecarlo(launcher, 10.0, row["motor_steps"], 120, seed=8)
    assert a.fraction_over_limit == 0.0 and a.overload_max_g <= row["worst_overload_g"] + 1e-6
    assert np.array_equal(a.exit_speeds_mps, b.exit_speeds_mps)
    assert not np.array_equal(a.exit_speeds_mps, c.exit_speeds_mps)
    assert row["speed_min_mps"] - 1e-6 <= a.speed_min_mps <= a.speed_max_mps <= row["speed_max_mps"] + 1e-6


def test_montecarlo_nominal_setting_does_exceed(launcher):
    # the nominal 10 bar setting (278 steps) has corners over the limit: the draws find some
    res = montecarlo(launcher, 10.0, 278, 200, seed=1)
    assert res.fraction_over_limit > 0


def test_montecarlo_with_a_thread_executor(launcher):
    from concurrent.futures import ThreadPoolExecutor
    with ThreadPoolExecutor(2) as pool:
        a = montecarlo(launcher, 6.0, 1524, 20, seed=3, executor=pool)
    b = montecarlo(launcher, 6.0, 1524, 20, seed=3)
    assert np.array_equal(a.peak_overloads_g, b.peak_overloads_g)


def test_montecarlo_cli(capsys):
    code, out, _ = run(capsys, "montecarlo", "--pressure", "6", "--samples", "16", "--json", "--workers", "2")
    data = json.loads(out)
    assert code == 0 and data["samples"] == 16 and data["fraction_over_limit"] == 0.0
    code, _, err = run(capsys, "montecarlo", "--pressure", "6", "--samples", "0")
    assert code == 2 and "--samples: must be in [1, 10000000], got 0" in err
