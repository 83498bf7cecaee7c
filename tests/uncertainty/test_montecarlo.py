"""Monte Carlo over the tolerance box: reproducible draws, any executor, the CLI."""
import json

import numpy as np
import pytest
from conftest import run_cli as run

from tpk_opt import montecarlo


def test_montecarlo_robust_setting_never_over_limit_and_reproducible(launcher, robust_table):
    row = next(r for r in robust_table.rows if abs(r["pressure_bar"] - 10.0) < 1e-3)  # 89.404 m, 9.99998 bar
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


def test_batch_and_adaptive_agree_sample_by_sample(launcher):
    """The batch path (design path, many launches per call) against the adaptive simulation on the same
    draws: within the issue's goal of 1e-3 m/s and 0.01 g (measured about 3e-5 of both)."""
    batch = montecarlo(launcher, 10.0, 278, 48, seed=11)
    adaptive = montecarlo(launcher, 10.0, 278, 48, seed=11, method="adaptive")
    assert batch.method == "batch" and adaptive.method == "adaptive" and batch.adaptive_fallbacks == 0
    assert np.max(np.abs(batch.exit_speeds_mps - adaptive.exit_speeds_mps)) < 1e-4
    assert np.max(np.abs(batch.peak_overloads_g - adaptive.peak_overloads_g)) < 1e-4
    for name in ("air_temperature_k", "cylinder_pressure_bar", "motor_steps", "area_mm2"):
        assert np.array_equal(batch.parameters[name], adaptive.parameters[name])


def test_batch_is_deterministic_whatever_the_executor(launcher):
    from concurrent.futures import ProcessPoolExecutor, ThreadPoolExecutor

    a = montecarlo(launcher, 10.0, 278, 300, seed=5)
    with ThreadPoolExecutor(2) as pool:
        b = montecarlo(launcher, 10.0, 278, 300, seed=5, executor=pool, chunks=7)
    with ProcessPoolExecutor(2) as pool:
        c = montecarlo(launcher, 10.0, 278, 300, seed=5, executor=pool, chunks=3)
    for other in (b, c):
        assert np.array_equal(a.exit_speeds_mps, other.exit_speeds_mps)
        assert np.array_equal(a.peak_overloads_g, other.peak_overloads_g)


def test_launches_the_design_path_cannot_settle_are_simulated_adaptively(launcher):
    """Near the closed valve at 10 bar the vehicle creeps out over seconds: the design path's Newton,
    started at the nominal launch, does not settle those; the adaptive simulation does, and says so."""
    res = montecarlo(launcher, 10.0, launcher.max_motor_steps - 300, 12, seed=1)
    assert res.adaptive_fallbacks == 12 and res.fraction_no_exit == 0.0 and res.speed_mean_mps < 0.2


def test_standard_errors_and_intervals(launcher):
    from tpk_opt.uncertainty.montecarlo import wilson_interval

    res = montecarlo(launcher, 10.0, 278, 2000, seed=2)
    p, n = res.fraction_over_limit, res.samples
    assert 0 < p < 0.05
    assert res.fraction_over_limit_standard_error == pytest.approx((p * (1 - p) / n) ** 0.5)
    low, high = res.fraction_over_limit_ci95
    assert low < p < high
    assert res.speed_mean_standard_error_mps == pytest.approx(res.speed_std_mps / n ** 0.5)
    assert wilson_interval(0.0, 100)[0] == 0.0 and wilson_interval(0.0, 100)[1] == pytest.approx(0.037, abs=1e-3)
    assert wilson_interval(1.0, 100)[1] == 1.0


def test_samples_out_csv(capsys, tmp_path):
    import csv

    out = tmp_path / "samples.csv"
    code, text, _ = run(capsys, "montecarlo", "--pressure", "10", "--samples", "40", "--seed", "4", "--json",
                        "--samples-out", out)
    data = json.loads(text)
    assert code == 0 and data["method"] == "batch" and "fraction_over_limit_standard_error" in data
    rows = list(csv.DictReader(out.open()))
    assert len(rows) == 40 and list(rows[0]) == ["air_temperature_k", "cylinder_pressure_bar", "vehicle_mass_kg",
                                                 "discharge_coefficient", "friction_force_n", "motor_steps",
                                                 "area_mm2", "exit_speed_mps", "peak_overload_g"]
    peaks = np.array([float(r["peak_overload_g"]) for r in rows])
    assert np.mean(peaks > 70.0) == pytest.approx(data["fraction_over_limit"])
    assert {int(r["motor_steps"]) for r in rows} <= {277, 278, 279}
    code, _, err = run(capsys, "montecarlo", "--pressure", "10", "--samples", "4", "--samples-out", tmp_path)
    assert code == 2 and "argument --samples-out" in err


def test_montecarlo_plot(capsys, tmp_path):
    code, _, _ = run(capsys, "montecarlo", "--pressure", "10", "--samples", "40", "--plot", tmp_path / "figs")
    assert code == 0 and (tmp_path / "figs" / "montecarlo.png").stat().st_size > 10_000
    blocker = tmp_path / "file"
    blocker.write_text("")
    code, out, err = run(capsys, "montecarlo", "--pressure", "10", "--samples", "40", "--plot", blocker)
    assert code == 2 and "argument --plot" in err and "is a file" in err and out == ""


@pytest.mark.slow  # CI's budget: the default suite runs in 2 minutes
def test_a_dask_cluster_runs_the_chunks(launcher):
    """With the dask extra: a real LocalCluster of two worker processes gives the same samples."""
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        with distributed.Client(cluster) as client:
            remote = montecarlo(launcher, 10.0, 278, 64, seed=9, executor=client.get_executor())
    local = montecarlo(launcher, 10.0, 278, 64, seed=9)
    assert np.array_equal(remote.exit_speeds_mps, local.exit_speeds_mps)
    assert np.array_equal(remote.peak_overloads_g, local.peak_overloads_g)


@pytest.mark.slow  # real-gas air: about 8 s
def test_real_gas_batch_and_adaptive_agree(launcher):
    """The batch path's predicted launches with real-gas air (the reference's gradient through the MX
    graph) against the adaptive simulation, sample by sample (measured 1.3e-5 m/s, 1.8e-5 g)."""
    real = launcher.replace(equation_of_state="real-air")
    batch = montecarlo(real, 6.0, 1300, 40, seed=1)
    adaptive = montecarlo(real, 6.0, 1300, 40, seed=1, method="adaptive")
    assert batch.adaptive_fallbacks == 0 and np.isfinite(batch.exit_speeds_mps).all()
    assert np.max(np.abs(batch.exit_speeds_mps - adaptive.exit_speeds_mps)) < 1e-4
    assert np.max(np.abs(batch.peak_overloads_g - adaptive.peak_overloads_g)) < 1e-4
