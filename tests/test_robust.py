"""Robust settings, sensitivities in the CLI, 2-D tables and Monte Carlo (the tolerances issue)."""
import json

import numpy as np
import pytest

from tpk_opt import ConfigError, Launcher, build_table, check_table, montecarlo, simulate
from tpk_opt.cli import main
from tpk_opt.tolerances import corners


@pytest.fixture(scope="module")
def robust_table(launcher):
    return build_table(launcher, robust=True)


def run(capsys, *argv):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def test_corners_span_the_box(launcher):
    box = corners(launcher)
    assert len(box) == 16
    temps = sorted({c["air_temperature_k"] for c in box})
    assert temps == [launcher.air_temperature_k - 15.0, launcher.air_temperature_k + 15.0]
    assert sorted({c["cylinder_pressure_pa"] for c in box}) == [210e5, 230e5]
    assert sorted({c["vehicle_mass_kg"] for c in box}) == [19.8, 20.2]


def test_robust_table_safe_at_every_corner_by_independent_resimulation(launcher, robust_table):
    # check_table(robust=True) re-simulates with CVODES (not the table's RK4 discretisation)
    # at all 16 corners and at steps -1, 0, +1 for every row and midpoint
    report = check_table(robust_table, launcher, robust=True)
    assert report.passed, report.violations()
    for pt, row in zip([p for p in report.points if p.kind == "row"], robust_table.rows):
        assert pt.worst_overload_g <= launcher.max_overload_g
        assert row["worst_overload_g"] == pytest.approx(pt.worst_overload_g, abs=0.05)


def test_robustness_costs_speed_where_the_margin_is_small(launcher, robust_table):
    nominal = {r["pressure_bar"]: r for r in build_table(launcher, refine=False).rows}
    requested = robust_table.meta["grid"]["requested_depths_m"]
    rows = [r for r in robust_table.rows if r["depth_m"] in requested]  # 2:11:1 bar, without inserted rows
    statuses = [r["status"] for r in rows]
    assert statuses[:8] == ["ok"] * 8  # shallow rows have margin: unchanged
    assert statuses[8:] == ["robust-limited", "robust-limited"]
    for r in rows:
        assert r["speed_min_mps"] <= r["exit_speed_mps"] <= r["speed_max_mps"]
        assert r["motor_steps"] >= nominal[r["pressure_bar"]]["motor_steps"]
    deep = rows[8]
    assert deep["exit_speed_mps"] < launcher.target_speed_mps - 0.01
    # the smallest safe step count: one step more open breaks a corner
    assert deep["worst_overload_g"] > launcher.max_overload_g - 0.2


def test_nominal_table_fails_the_robust_check(capsys):
    code, out, _ = run(capsys, "check", "--robust", "tables/default.csv")
    assert code == 1 and "robust: peak overload" in out and "at 277 steps" in out


def test_robust_table_cli_and_check_cli(capsys, tmp_path):
    path = tmp_path / "robust.csv"
    assert run(capsys, "table", "--pressures", "9:10:1", "--robust", "-o", path)[0] == 0
    header = [ln for ln in path.read_text().splitlines() if not ln.startswith("#")][0].split(",")
    assert header[-3:] == ["worst_overload_g", "speed_min_mps", "speed_max_mps"]
    code, out, _ = run(capsys, "check", "--robust", path)
    assert code == 0 and "PASS" in out


def test_optimize_json_sensitivities_match_finite_differences(capsys, launcher):
    code, out, _ = run(capsys, "optimize", "--pressure", "6", "--json")
    data = json.loads(out)
    sens = data["sensitivities"]
    area = data["area_mm2"]
    steps = {"air_temperature_k": 1e-3, "vehicle_mass_kg": 1e-4, "cylinder_pressure_bar": 1e-3,
             "discharge_coefficient": 1e-6}
    for name, h in steps.items():
        plus = simulate(launcher.replace(**{name: getattr(launcher, name) + h}), 6.0, area)
        minus = simulate(launcher.replace(**{name: getattr(launcher, name) - h}), 6.0, area)
        assert sens["exit_speed_mps"][name] == pytest.approx(
            (plus.exit_speed_mps - minus.exit_speed_mps) / (2 * h), rel=1e-4)
        assert sens["peak_overload_g"][name] == pytest.approx(
            (plus.peak_overload_g - minus.peak_overload_g) / (2 * h), rel=1e-4)
    assert sens["exit_speed_mps"]["motor_steps"] < 0  # one more step closes the valve


def test_table_json_rows_carry_sensitivities(capsys, tmp_path):
    path = tmp_path / "t.json"
    assert run(capsys, "table", "--pressures", "5:6:1", "--sensitivities", "-o", path)[0] == 0
    rows = json.loads(path.read_text())["rows"]
    assert set(rows[0]["sensitivities"]) == {"exit_speed_mps", "peak_overload_g"}
    assert rows[0]["sensitivities"]["peak_overload_g"]["vehicle_mass_kg"] < 0


@pytest.fixture(scope="module")
def table_2d(launcher):
    return build_table(launcher, pressures_bar=[3.0, 6.0, 9.0], temperatures_k=[278.15, 293.15, 308.15])


def test_2d_table_meets_target_at_each_temperature(launcher, table_2d):
    assert len(table_2d.rows) == 9
    for r in table_2d.rows:
        assert r["status"] == "ok"
        res = simulate(launcher, r["pressure_bar"], r["area_mm2"], air_temperature_k=r["air_temperature_k"])
        assert abs(res.exit_speed_mps - launcher.target_speed_mps) < 0.01
    for p in (3.0, 6.0, 9.0):
        areas = [r["area_mm2"] for r in table_2d.rows if r["pressure_bar"] == p]
        assert areas[0] > areas[1] > areas[2]  # hotter air needs a smaller area


def test_2d_table_check_and_bad_grid(capsys, launcher, table_2d, tmp_path):
    report = check_table(table_2d, launcher)
    kinds = [p.kind for p in report.points]
    assert report.passed and kinds.count("row") == 9 and kinds.count("cell-centre") == 4
    assert kinds.count("midpoint") == 6 + 6
    path = tmp_path / "t2.csv"
    table_2d.write(path)
    assert run(capsys, "check", path)[0] == 0
    lines = path.read_text().splitlines()
    path.write_text("\n".join(lines[:-1]) + "\n")  # drop one grid point
    code, _, err = run(capsys, "check", path)
    assert code == 2 and "needs every depth at the same air temperatures" in err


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


@pytest.mark.parametrize("text, fragment", [
    ("[tolerances]\nair_temperature_k = -1\n", "tolerances.air_temperature_k = -1: must be >= 0"),
    ("[tolerances]\ndischarge_coefficient = 0.1\n", "tolerances.discharge_coefficient = 0.1: the box"),
    ("[tolerances]\nmotor_steps = 1.5\n", "tolerances.motor_steps = 1.5: must be a whole number"),
    ("[tolerances]\nmass = 1\n", "unknown key tolerances.mass"),
])
def test_bad_tolerances(tmp_path, text, fragment):
    path = tmp_path / "c.toml"
    path.write_text(text)
    with pytest.raises(ConfigError) as exc:
        Launcher.from_toml(path)
    assert fragment in str(exc.value)
