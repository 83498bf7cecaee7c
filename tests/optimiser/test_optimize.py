"""Series 2: the NLP, its statuses, and the default lookup table.

The independent re-simulation is the plain scipy model of tests/scipy_reference.py
(DOP853, rtol 1e-12, exact events), not tpk_opt's integrators.
"""
import numpy as np
import pytest
from scipy.optimize import brentq
from scipy_reference import Plain, launch

from tpk_opt import SolverError, simulate
from tpk_opt.config.environment import depth_to_pressure_bar
from tpk_opt.optimiser.optimize import optimize
from tpk_opt.optimiser.setting import SettingProblem
from tpk_opt.tables.table import build_table


@pytest.fixture(scope="module")
def table(launcher):
    return build_table(launcher, refine=False)  # exactly the requested 2:11:1 bar


def test_ok_rows_meet_target_under_limit_by_independent_resimulation(launcher, table):
    ok = [r for r in table.rows if r["status"] == "ok"]
    assert len(ok) == 9  # 2...10 bar; 11 bar is valve-limited with the calibrated A_max
    for row in table.rows:
        ref = launch(Plain.from_launcher(launcher, row["pressure_bar"], row["area_mm2"]))
        assert ref["peak_overload"] <= launcher.max_overload_g
        # the row's figures come from the discretisation (exact exit, Hermite peak): the
        # accuracy table.py states, against the independent reference
        assert ref["peak_overload"] == pytest.approx(row["peak_overload_g"], abs=1e-3)
        assert ref["exit_speed"] == pytest.approx(row["exit_speed_mps"], abs=1e-4)
        if row["status"] == "ok":
            assert abs(ref["exit_speed"] - launcher.target_speed_mps) <= 0.05


def test_deepest_row_is_valve_limited_and_flagged(launcher, table):
    last = table.rows[-1]
    assert last["status"] == "valve-limited" and last["motor_steps"] == 0
    assert last["area_mm2"] == launcher.valve_area_max_mm2
    assert last["exit_speed_mps"] < launcher.target_speed_mps


def test_area_increases_with_depth(table):
    areas = [r["area_mm2"] for r in table.rows]
    steps = [r["motor_steps"] for r in table.rows]
    assert all(a < b for a, b in zip(areas, areas[1:]))
    assert all(a > b for a, b in zip(steps, steps[1:]))


def test_rows_are_at_the_rounded_setting(launcher, table):
    from tpk_opt.config.valve import motor_of, valve_of
    valve, motor = valve_of(launcher), motor_of(launcher)
    for row in table.rows:
        assert isinstance(row["motor_steps"], int)
        assert row["angle_deg"] == pytest.approx(row["motor_steps"] * motor.deg_per_step, rel=1e-14)
        assert row["area_mm2"] == pytest.approx(valve.area_mm2(row["angle_deg"]), rel=1e-14)
        # one step of rounding moves the area by far less than a percent
        assert row["area_mm2"] == pytest.approx(row["optimal_area_mm2"], rel=1e-3)


@pytest.mark.parametrize("pressure", [2.0, 6.0, 10.0])
def test_nlp_area_agrees_with_brentq_on_the_simulation(launcher, pressure):
    setting = optimize(launcher, pressure)
    assert setting.status == "ok"
    v_t = launcher.target_speed_mps
    root = brentq(lambda a: simulate(launcher, pressure, a).exit_speed_mps - v_t,
                  1.0, launcher.valve_area_max_mm2, xtol=1e-12, rtol=1e-14)
    assert setting.optimal_area_mm2 == pytest.approx(root, rel=1e-4)


def test_overload_limited_case(launcher):
    # 60 m/s at 2 bar needs far more than 70 g: the largest area with the overload at the limit
    setting = optimize(launcher, 2.0, target_speed_mps=60.0)
    assert setting.status == "overload-limited"
    assert setting.nlp_peak_overload_g == pytest.approx(70.0, abs=1e-6)
    # the NLP's path constraint is dense enough: the adaptive peak agrees within 0.05 g
    assert setting.launch.peak_overload_g == pytest.approx(70.0, abs=0.05)
    assert setting.launch.exit_speed_mps < 60.0
    # it is the largest safe area: a bit more opening breaks the limit
    more = simulate(launcher, 2.0, setting.optimal_area_mm2 * 1.01)
    assert more.peak_overload_g > 70.0


def test_valve_limited_case(launcher):
    setting = optimize(launcher, 11.0, target_speed_mps=30.0)
    assert setting.status == "valve-limited"
    assert setting.optimal_area_mm2 == pytest.approx(launcher.valve_area_max_mm2, rel=1e-9)
    assert "fully open" in setting.message


def test_overload_limited_row_rounds_to_the_safe_side(launcher):
    from tpk_opt.tables.rows import quantise
    setting = optimize(launcher, 2.0, target_speed_mps=60.0)
    row = quantise(launcher, setting)
    assert row["peak_overload_g"] <= 70.0
    assert row["area_mm2"] <= setting.optimal_area_mm2 * (1 + 1e-12)
    assert row["status"] == "overload-limited"


def test_depth_grid_gives_hydrostatic_pressures(launcher):
    t = build_table(launcher, depths_m=[30.0, 10.0])
    assert [r["depth_m"] for r in t.rows] == [10.0, 30.0]  # depth order
    for r in t.rows:
        assert r["pressure_bar"] == pytest.approx(float(depth_to_pressure_bar(r["depth_m"])), rel=1e-14)
        assert r["pressure_bar"] == pytest.approx(1.01325 + 1025 * 9.80665 * r["depth_m"] / 1e5, rel=1e-12)


def _ipopt_gives_up(self, par, w0, bounds, duals=None):
    """A stand-in for SettingProblem.solve_nlp: IPOPT stops at its iteration limit."""
    return np.array(w0), "Maximum_Iterations_Exceeded", 200, None


def test_ipopt_failure_is_an_error_with_its_status_without_fallback(launcher, monkeypatch):
    monkeypatch.setattr(SettingProblem, "solve_nlp", _ipopt_gives_up)
    with pytest.raises(SolverError, match="Maximum_Iterations_Exceeded"):
        optimize(launcher, 5.0, fallback=False)


def test_ipopt_failure_falls_back_to_the_scan_and_says_so(launcher, monkeypatch):
    reference = optimize(launcher, 5.0)

    monkeypatch.setattr(SettingProblem, "solve_nlp", _ipopt_gives_up)
    setting = optimize(launcher, 5.0)
    assert setting.method == "scan" and setting.success and setting.status == "ok"
    assert "Maximum_Iterations_Exceeded" in setting.message and "scan" in setting.message
    # the scan finds the same optimum to the status tolerance (a bisection on the same discretisation)
    assert abs(setting.launch.exit_speed_mps - launcher.target_speed_mps) <= 0.01
    assert setting.optimal_area_mm2 == pytest.approx(reference.optimal_area_mm2, rel=2e-3)


def _cannot_integrate(*args, **kwargs):
    from tpk_opt import SolverError
    raise SolverError("CVODES could not integrate the launch (simulated)")


@pytest.mark.slow  # about 8 s
def test_a_scan_that_fails_too_is_a_solver_failed_row_and_the_table_is_written(launcher, monkeypatch, tmp_path):
    """IPOPT and the scan fail at the deeper rows, and the adaptive launches the builder would set them
    from cannot be followed either: those rows are solver-failed, the table is written, exit 3."""
    import sys

    from tpk_opt.cli import main
    methods_module = sys.modules["tpk_opt.optimiser.methods"]

    def broken_scan(*args, **kwargs):
        raise RuntimeError("simulated failure")
    monkeypatch.setattr(SettingProblem, "solve_nlp", _ipopt_gives_up)
    monkeypatch.setattr(methods_module, "best_safe_opening", broken_scan)
    cfg = tmp_path / "c.toml"
    cfg.write_text("[mission]\nmax_overload_g = 45\n")  # rows 2-4 bar are fine, deeper ones need IPOPT
    out = tmp_path / "t.csv"
    monkeypatch.setattr(sys.modules["tpk_opt.tables.adaptive_launches"], "simulate", _cannot_integrate)
    assert main(["table", "--config", str(cfg), "--pressures", "2:7:1", "-o", str(out), "-q"]) == 3
    rows = [ln.split(",") for ln in out.read_text().splitlines() if ln and not ln.startswith("#")]
    statuses = [r[rows[0].index("status")] for r in rows[1:]]
    assert len(statuses) >= 6 and "solver-failed" in statuses and statuses[0] == "ok"
    assert main(["check", str(out), "--config", str(cfg), "-q"]) == 1


def test_meta_reproduces_the_table(launcher, table):
    from tpk_opt import Launcher
    assert Launcher.from_dict(table.meta["config"]) == launcher
    assert table.meta["limits"] == {"target_speed_mps": 18.9, "max_overload_g": 70.0, "speed_tolerance_mps": 0.01}
    assert table.meta["casadi_version"] and table.meta["tool_version"]


def test_a_row_whose_open_valve_cannot_be_integrated_is_failed_not_an_abort(launcher, monkeypatch):
    import sys

    from tpk_opt import build_table
    methods_module = sys.modules["tpk_opt.optimiser.methods"]
    stiff = _cannot_integrate
    monkeypatch.setattr(SettingProblem, "solve_nlp", _ipopt_gives_up)
    monkeypatch.setattr(methods_module, "best_safe_opening", lambda *a, **k: (None, None, None))
    monkeypatch.setattr(methods_module, "simulate", stiff)
    la = launcher.replace(max_overload_g=45.0)
    # the design path fails at 7 bar; the builder then sets the row from adaptive launches
    statuses = [r["status"] for r in build_table(la, pressures_bar=[2.0, 7.0], refine=False).rows]
    assert statuses[0] == "ok" and statuses[1] not in ("ok", "solver-failed")
    # and where the integrator cannot follow those either, the row is solver-failed: no abort
    monkeypatch.setattr(sys.modules["tpk_opt.tables.adaptive_launches"], "simulate", stiff)
    statuses = [r["status"] for r in build_table(la, pressures_bar=[2.0, 7.0], refine=False).rows]
    assert statuses[0] == "ok" and statuses[1] == "solver-failed"  # 2 bar by Newton, 7 bar failed


@pytest.mark.parametrize("override", [{"friction_force_n": 3000.0}, {"stroke_m": 0.8}, {"vehicle_mass_kg": 21.0},
                                      {"air_temperature_k": 280.0}, {"discharge_coefficient": 0.9},
                                      {"cylinder_pressure_pa": 2.1e7}])
def test_every_override_reaches_the_reported_launch(override):
    """The adaptive launch a setting reports is the launch of the overridden launcher: it meets the
    target as the setting says (a friction of 3000 N once gave 23.38 m/s there, the launch without
    the override)."""
    from tpk_opt import Launcher, simulate

    la = Launcher.default()
    s = optimize(la, 6.0, **override)
    assert s.status == "ok" and abs(s.launch.exit_speed_mps - 18.9) < 0.01
    # and it is the overridden launcher's launch, simulated independently of the setting's plumbing
    key, value = next(iter(override.items()))
    ref = (simulate(la.replace(stroke_m=value), 6.0, s.optimal_area_mm2) if key == "stroke_m"
           else simulate(la, 6.0, s.optimal_area_mm2, **override))
    assert s.launch.exit_speed_mps == pytest.approx(ref.exit_speed_mps, abs=1e-9)
    # the NLP and the design path saw the override too: their figures are the adaptive launch's
    # within the RK4 grid's accuracy (0.01 m/s, 0.05 g)
    assert abs(s.nlp_exit_speed_mps - ref.exit_speed_mps) < 0.01
    assert abs(s.nlp_peak_overload_g - ref.peak_overload_g) < 0.05
    # the setting keeps its overrides: rounded to whole motor steps it is still the overridden launcher's
    from tpk_opt.tables.rows import quantise
    row = quantise(la, s)
    row_ref = (simulate(la.replace(stroke_m=value), 6.0, row["area_mm2"]) if key == "stroke_m"
               else simulate(la, 6.0, row["area_mm2"], **override))
    assert row["status"] == "ok" and abs(row_ref.exit_speed_mps - 18.9) < 0.1
    assert row["exit_speed_mps"] == pytest.approx(row_ref.exit_speed_mps, abs=0.01)
    # and the sensitivities of the overridden launch are taken at that launch
    from tpk_opt import launch_sensitivities
    if key != "stroke_m":
        result, _, _ = launch_sensitivities(la, 6.0, s.optimal_area_mm2, **override)
        assert result.exit_speed_mps == pytest.approx(ref.exit_speed_mps, abs=1e-9)
