"""Messages that name the right thing, results that say what they know, refusals before the work
(issue 46: what a new user meets with a launcher of their own). In-process CLI calls."""
import json
import re

import pytest
from conftest import run_cli as run


def _toml(tmp_path, text, name="la.toml"):
    path = tmp_path / name
    path.write_text(text)
    return path


# ---------------------------------------------------------------- plausible ranges and units
@pytest.mark.parametrize("section, key, value, says", [
    ("launcher", "valve_area_max_mm2", "4.69e-5", "implausibly small for mm2 (did you give m2?)"),
    ("launcher", "cylinder_volume_m3", "6", "implausibly large for m3 (did you give litres?)"),
    ("launcher", "chamber_volume_m3", "2.5", "implausibly large for m3 (did you give litres?)"),
    ("launcher", "caliber_m", "125", "implausibly large for m (did you give millimetres?)"),
    ("launcher", "air_temperature_k", "20", "implausibly small for K (did you give degrees Celsius?)"),
    ("sea", "surface_pressure_bar", "101325", "implausibly large for bar (did you give Pa?)"),
])
def test_a_value_in_the_wrong_unit_is_refused_naming_the_key_and_its_unit(capsys, tmp_path, section, key, value,
                                                                          says):
    cfg = _toml(tmp_path, f"[{section}]\n{key} = {value}\n")
    code, out, err = run(capsys, "simulate", "--pressure", "5", "--config", cfg)
    assert code == 2 and out == ""
    assert len(err.strip().splitlines()) == 1
    assert f"{section}.{key} = " in err and "outside the plausible range" in err and says in err


def test_check_refuses_a_speed_tolerance_that_passes_every_miss(capsys):
    from conftest import SHIPPED_TABLE

    code, out, err = run(capsys, "check", SHIPPED_TABLE, "--speed-tol", "100")
    assert code == 2 and out == ""
    assert err.startswith("tpk-opt check: argument --speed-tol: ") and "at most 1.89 m/s" in err


@pytest.mark.parametrize("name", ["newdir/", "newdir//"])
def test_an_output_named_with_a_trailing_separator_is_refused(capsys, tmp_path, monkeypatch, name):
    monkeypatch.chdir(tmp_path)
    code, out, err = run(capsys, "table", "--pressures", "5:6:1", "--no-refine", "-o", name)
    assert code == 2 and out == ""
    assert err.startswith("tpk-opt table: argument -o: ") and "a directory" in err
    assert list(tmp_path.iterdir()) == []


# ---------------------------------------------------------------- messages that name the right thing
def test_simulate_at_a_depth_beyond_the_charge_names_the_depth(capsys):
    code, out, err = run(capsys, "simulate", "--depth", "1e9")
    assert code == 2 and out == ""
    assert err.startswith("tpk-opt simulate: argument --depth: 1e+09 m")
    assert not re.search(r"(?<![\w.])pressure_bar", err)  # only the configuration key of the charge
    assert "cylinder charge" in err


def test_a_c_header_given_as_a_table_is_not_a_table_file(capsys, tmp_path):
    header = tmp_path / "T.h"
    header.write_text("/*\n * tpk_valve_table.h: valve-angle lookup table\n * Rows: 11, depths 9817 ... 99353 mm.\n"
                      " */\n#include <stdint.h>\nstatic const int32_t tpk_depth_mm[11] = {9817, 19635};\n")
    code, out, err = run(capsys, "check", header)
    assert code == 2 and out == ""
    assert "not a table file" in err and "cells" not in err


def test_a_computed_value_is_shown_in_three_significant_digits_not_float_noise(launcher):
    from tpk_opt.core.errors import ConfigError

    with pytest.raises(ConfigError) as caught:
        launcher.replace(valve_area_max_mm2=4.46659567273357e-05)  # a fit's or a design's value, not typed
    assert str(caught.value).startswith("launcher.valve_area_max_mm2 = 4.47e-05: outside the plausible range")
    with pytest.raises(ConfigError, match=r"^launcher.release_force_n = 1000000000.0: outside"):  # as written
        launcher.replace(release_force_n=1e9)


def test_a_tiny_mismatch_in_a_table_row_is_shown_in_three_significant_digits(capsys, tmp_path):
    from conftest import SHIPPED_TABLE, edit_csv

    def tiny_angle(header, rows):
        rows[-1][header.index("angle_deg")] = "5.2443651e-08"  # the deepest row, fully open at 0 steps
        return header, rows

    table = edit_csv(SHIPPED_TABLE, tmp_path / "t.csv", tiny_angle)
    code, out, err = run(capsys, "check", table)
    assert code == 2 and out == ""
    assert "angle_deg = 5.24e-08 does not match motor_steps = 0 (0 deg at 0.01125 deg/step)" in err


# ---------------------------------------------------------------- reliability
def test_reliability_of_a_setting_that_does_not_exit_is_a_one_line_result(capsys):
    code, out, err = run(capsys, "reliability", "--pressure", "5", "--motor-steps", "5333", "-q")
    assert code == 0 and "np.float64" not in out + err
    assert out.strip().count("\n") == 0 and "does not leave the tube" in out and "5333 steps" in out
    code, out, _ = run(capsys, "reliability", "--pressure", "5", "--motor-steps", "5333", "-q", "--json")
    result = json.loads(out)
    assert code == 0 and result["exits"] is False and result["probability_over_limit"] is None


def test_reliability_where_part_of_the_box_does_not_exit_says_so_in_one_line(capsys):
    code, out, err = run(capsys, "reliability", "--depth", "400", "--motor-steps", "0", "-q")
    assert code == 0 and err == "" and "np.float64" not in out and out.strip().count("\n") == 0
    assert "does not leave the tube over part of the tolerance box (at air_temperature_k = " in out


def test_a_limit_state_that_leaves_the_exit_region_is_said_without_python_reprs(capsys, monkeypatch):
    import tpk_opt.uncertainty.reliability as reliability
    from tpk_opt.core.errors import InputError

    def no_exit(*args, **kwargs):
        raise InputError("no sensitivities of a launch with status 'no-exit' (it does not exit)")

    monkeypatch.setattr(reliability, "launch_sensitivities", no_exit)  # the nominal launch (simulate) exits
    code, out, err = run(capsys, "reliability", "--pressure", "5", "--motor-steps", "300", "-q", "--json")
    result = json.loads(out)
    assert code == 0 and err == "" and result["exits"] is False
    assert result["message"].startswith("the vehicle does not leave the tube over part of the tolerance box (at "
                                        "air_temperature_k = 293.1, cylinder_pressure_bar = 220, vehicle_mass_kg = 20, "
                                        "discharge_coefficient = 0.95)")


@pytest.mark.parametrize("argv, flag", [
    (["--samples", "0"], "--samples"), (["--min-speed", "-1"], "--min-speed"), (["--seed", "-1"], "--seed")])
def test_reliability_refuses_bad_flags_before_its_work(capsys, monkeypatch, argv, flag):
    import tpk_opt.optimiser.optimize as optimize

    def never(*a, **k):
        raise AssertionError("the work started")

    monkeypatch.setattr(optimize, "optimize", never)
    code, out, err = run(capsys, "reliability", "--pressure", "5", *argv)
    assert code == 2 and out == "" and err.startswith(f"tpk-opt reliability: argument {flag}: ")


def test_reliability_refuses_an_all_zero_tolerance_box_before_its_work(capsys, monkeypatch, tmp_path):
    import tpk_opt.optimiser.optimize as optimize

    monkeypatch.setattr(optimize, "optimize", lambda *a, **k: pytest.fail("the work started"))
    cfg = _toml(tmp_path, "[tolerances]\nair_temperature_k = 0\ncylinder_pressure_bar = 0\nvehicle_mass_kg = 0\n"
                          "discharge_coefficient = 0\nmotor_steps = 0\n")
    code, out, err = run(capsys, "reliability", "--pressure", "5", "--config", cfg)
    assert code == 2 and out == "" and err.count("\n") == 1
    assert err.startswith("tpk-opt reliability: argument --config: nothing is uncertain")


# ---------------------------------------------------------------- calibrate --plan
@pytest.mark.parametrize("std", ["exit_speed_mps=1e-300", "exit_speed_mps=1e300"])
def test_plan_refuses_a_deviation_no_measurement_has(capsys, std):
    code, out, err = run(capsys, "calibrate", "--plan", "3", "--std", std)
    assert code == 2 and out == "" and "warning" not in err and err.count("\n") == 1
    assert err.startswith("tpk-opt calibrate: argument --std: ")


def test_plan_refuses_too_many_candidates_before_its_work(capsys):
    code, out, err = run(capsys, "calibrate", "--plan", "3", "--pressures", "2:11:0.001", "--charges", "100:200:1")
    assert code == 2 and out == "" and err.count("\n") == 1
    assert err.startswith("tpk-opt calibrate: argument --pressures, --charges: 909101 candidate firings is too many")


def test_a_long_plan_shows_its_progress(capsys, monkeypatch):
    from tpk_opt.cli import _common

    monkeypatch.setattr(_common.Progress, "QUIET_S", 0.0)  # a long plan's progress, here on a short one
    code, _, err = run(capsys, "calibrate", "--plan", "2", "--pressures", "4:8:1")
    assert code == 0
    assert "calibrate --plan: sensitivities of 5/5 candidates" in err
    assert "calibrate --plan: firing 2/2 chosen from 5 candidates" in err


# ---------------------------------------------------------------- design
FIVE_KEYS = ["--free", "valve_area_max_mm2", "--free", "cylinder_pressure_bar", "--free", "cylinder_volume_m3",
             "--free", "chamber_volume_m3", "--free", "stroke_m", "--minimize", "air_mass_kg"]


def test_a_free_charge_gets_a_default_lower_bound_above_the_deepest_outboard_pressure(launcher):
    from tpk_opt.core.errors import InputError
    from tpk_opt.sizing.launcher_design import CHARGE_FLOOR, charge_bounds, validate_design_request

    free, bounds = validate_design_request(launcher, ["cylinder_pressure_bar"], "cylinder_pressure_bar", {})
    assert bounds["cylinder_pressure_bar"][0] == pytest.approx(22.0)  # 0.1 x 220 bar: below 190 m's 20.1 bar + 10
    low, high = charge_bounds(launcher, free, bounds, {}, 20.1117)["cylinder_pressure_bar"]
    assert low == pytest.approx(CHARGE_FLOOR * (20.1117 + 10.0)) and high == bounds["cylinder_pressure_bar"][1]
    with pytest.raises(InputError, match=r"^bounds: cylinder_pressure_bar's lower bound 22 bar"):  # the user's
        charge_bounds(launcher, free, bounds, {"cylinder_pressure_bar": (22.0, 300.0)}, 20.1117)
    with pytest.raises(InputError, match=r"^free: cylinder_pressure_bar's default bounds \(the tool's"):
        charge_bounds(launcher, free, {"cylinder_pressure_bar": (22.0, 30.0)}, {}, 40.0)


@pytest.mark.extended  # CI's budget (10 minutes): -m extended
def test_five_free_keys_without_bounds_design(capsys):
    code, out, err = run(capsys, "design", *FIVE_KEYS, "--depths", "10:190:60", "-q")
    assert code == 0 and out.startswith("design: optimal") and "argument --bounds" not in err


def _design_result(status, launcher, **kw):
    from tpk_opt.sizing.outcome import DesignResult

    keys = ("valve_area_max_mm2",)
    base = {"valve_area_max_mm2": launcher.valve_area_max_mm2}
    fields = dict(status=status, message=kw.pop("message", "a message"), free=keys,
                  objective={"name": keys[0], "value": 30.0, "unit": "mm2", "meaning": "the smallest"},
                  design={keys[0]: 30.0}, base=base, bounds={keys[0]: (4.7, 469.0)}, binding=[], shortfalls=[],
                  depths_m=[10.0, 100.0, 190.0], pressures_bar=[2.04, 11.07, 20.11], speeds_mps=[18.9] * 3,
                  peaks_g=[50.0] * 3, ipopt_status="Solve_Succeeded", iterations=9,
                  launcher=launcher.replace(valve_area_max_mm2=30.0), table=None)
    fields.update(kw)
    return DesignResult(**fields)


def test_a_table_short_design_writes_its_configuration_saying_what_falls_short(capsys, tmp_path, monkeypatch, launcher):
    import tpk_opt.sizing.launcher_design as launcher_design
    from tpk_opt import Launcher

    said = "the table at it has 1 row not ok: 190 m valve-limited 0.2 m/s short"
    monkeypatch.setattr(launcher_design, "design",
                        lambda *a, **k: _design_result("table-short", launcher, message=said))
    cfg, table = tmp_path / "sized.toml", tmp_path / "t.csv"
    code, out, err = run(capsys, "design", "--free", "valve_area_max_mm2", "--minimize", "valve_area_max_mm2",
                         "--config-out", cfg, "-o", table)
    assert code == 1 and out.startswith("design: table-short")
    text = cfg.read_text()
    assert text.startswith("# tpk-opt design: table-short") and said in text
    assert Launcher.from_toml(cfg).valve_area_max_mm2 == 30.0
    assert not table.exists() and "the table at the design not written (-o)" in err


def test_design_says_its_scenarios_are_the_grids_depths(capsys, monkeypatch, launcher):
    import tpk_opt.sizing.launcher_design as launcher_design

    short = [{"depth_m": 100.0, "pressure_bar": 11.07, "best_speed_mps": 18.7, "miss_mps": -0.2,
              "peak_overload_g": 70.0}]
    monkeypatch.setattr(launcher_design, "design", lambda *a, **k: _design_result("infeasible", launcher,
                                                                                   shortfalls=short))
    code, out, _ = run(capsys, "design", "--free", "valve_area_max_mm2", "--minimize", "valve_area_max_mm2")
    assert code == 1
    assert ("scenarios: the grid's 3 depth(s), 10 ... 190 m; the design is sized and judged at these depths only "
            "(nothing is claimed between them: another grid gives other scenarios, and other depths short)") in out


# ---------------------------------------------------------------- progress on long work
def test_work_that_says_nothing_for_a_while_says_it_is_still_going(capsys, monkeypatch, tmp_path):
    import io
    import time

    from tpk_opt.cli import _common

    monkeypatch.setattr(_common.Progress, "HEARTBEAT_S", 0.05)
    sink = io.StringIO()
    live = _common.Progress(sink, label="table")
    live("table: 3 depths x 1 air temperature(s) solved")
    time.sleep(0.3)
    live.stop()
    said = sink.getvalue().splitlines()
    assert said[0] == "table: 3 depths x 1 air temperature(s) solved"
    assert said[1].startswith("table: still working, 0 s so far (last: table: 3 depths x 1 air temperature(s) solved)")
    time.sleep(0.2)
    assert sink.getvalue().splitlines() == said  # stopped: nothing more
    code, _, err = run(capsys, "table", "--pressures", "5:6:1", "--robust", "-o", tmp_path / "t.csv")  # silent solves
    assert code == 0 and "table: still working, " in err and _common._LIVE == []  # ended with the command


def test_short_work_gets_no_heartbeat(capsys, tmp_path):
    code, _, err = run(capsys, "table", "--pressures", "5:6:1", "--no-refine", "-o", tmp_path / "t.csv")
    assert code == 0 and "still working" not in err


def test_montecarlo_by_the_adaptive_integrator_shows_its_progress(capsys, monkeypatch):
    from tpk_opt.cli import _common

    monkeypatch.setattr(_common.Progress, "QUIET_S", 0.0)
    code, _, err = run(capsys, "montecarlo", "--pressure", "5", "--samples", "4", "--motor-steps", "300",
                       "--method", "adaptive", "--workers", "1")
    assert code == 0 and "montecarlo: 4/4 chunks, 4 of 4 launches (adaptive)" in err
