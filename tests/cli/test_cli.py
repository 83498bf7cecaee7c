import json
import subprocess
import sys

import pytest
from conftest import run_cli as run


def test_simulate_json(capsys, launcher):
    code, out, _ = run(capsys, "simulate", "--pressure", "11", "--json")
    data = json.loads(out)
    assert code == 0 and data["status"] == "ok" and data["pressure_bar"] == 11.0
    assert data["area_mm2"] == launcher.valve_area_max_mm2
    for key in ("exit_speed_mps", "peak_overload_g", "peak_pressure_bar", "exit_time_s", "depth_m"):
        assert isinstance(data[key], float)


def test_simulate_by_depth(capsys):
    code, out, _ = run(capsys, "simulate", "--depth", "50", "--area-mm2", "20", "--json")
    data = json.loads(out)
    assert code == 0 and data["depth_m"] == 50.0
    assert data["pressure_bar"] == pytest.approx(1.01325 + 1025 * 9.80665 * 50 / 1e5)


def test_simulate_no_exit_json(capsys, tmp_path):
    cfg = tmp_path / "weak.toml"
    cfg.write_text("[launcher]\ncylinder_pressure_bar = 25\ncylinder_volume_m3 = 0.001\n")
    code, out, _ = run(capsys, "simulate", "--pressure", "11", "--config", str(cfg), "--json")
    data = json.loads(out)
    assert code == 0 and data["status"] == "no-exit" and data["exit_speed_mps"] is None


def test_series1_json_has_seed_values(capsys):
    code, out, err = run(capsys, "series1", "--json")
    rows = json.loads(out)["rows"]
    assert code == 0 and len(rows) == 10
    assert rows[0]["thesis_exit_speed_mps"] == 32.47 and rows[-1]["thesis_peak_overload_g"] == 68.2
    assert {"pressure_bar", "exit_speed_mps", "peak_overload_g", "peak_pressure_bar"} <= set(rows[0])
    assert "series1" not in out  # progress (if any) on stderr, not stdout


@pytest.mark.slow  # the default suite's time: 4-7 s here
def test_calibrate_json(capsys):
    code, out, _ = run(capsys, "calibrate", "--json")
    data = json.loads(out)
    assert code == 0
    for key in ("valve_area_max_mm2", "stroke_m", "air_temperature_k", "rms_rel_err", "max_rel_err"):
        assert isinstance(data[key], float)
    assert data["rms_rel_err"] <= 0.01


@pytest.mark.parametrize("argv, toml, fragment", [
    (["simulate", "--pressure", "abc"], None, "argument --pressure: not a number: 'abc'"),
    (["simulate", "--pressure", "nan"], None, "argument --pressure: not a finite number"),
    (["simulate"], None, "one of the arguments --pressure --depth is required"),
    (["simulate", "--depth", "-3"], None, "argument --depth: must be >= 0"),
    (["simulate", "--pressure", "300"], None, "pressure_bar = 300.0"),
    (["simulate", "--pressure", "5", "--area-mm2", "-1"], None, "area_mm2 = -1.0"),
    (["series1"], "[launcher]\ncaliber_m = -1\n", "launcher.caliber_m = -1"),
    (["series1"], "[launcher]\nstrok_m = 1\n", "unknown key launcher.strok_m"),
    (["series1"], "[gas]\ngamma = 0.9\n", "gas.gamma = 0.9"),
    (["series1"], "[launcher]\nvehicle_mass_kg = 'x'\n", "launcher.vehicle_mass_kg = 'x'"),
    (["calibrate", "--data", "/nonexistent.csv"], None, "argument --data: '/nonexistent.csv': cannot read"),
    (["frobnicate"], None, "invalid choice: 'frobnicate'"),
])
def test_bad_input_exit_2_one_line(capsys, tmp_path, argv, toml, fragment):
    if toml is not None:
        cfg = tmp_path / "bad.toml"
        cfg.write_text(toml)
        argv = argv + ["--config", str(cfg)]
    code, out, err = run(capsys, *argv)
    assert code == 2
    assert out == ""
    assert fragment in err
    assert len(err.strip().splitlines()) == 1, err
    assert "Traceback" not in err


def test_console_script_installed():
    proc = subprocess.run([sys.executable, "-m", "tpk_opt.cli", "simulate", "--pressure", "2", "--json"],
                          capture_output=True, text=True, check=False)
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout)["status"] == "ok"


def test_optimize_json(capsys):
    code, out, _ = run(capsys, "optimize", "--pressure", "6", "--json")
    data = json.loads(out)
    assert code == 0 and data["status"] == "ok" and data["ipopt_status"] == "Solve_Succeeded"
    assert isinstance(data["motor_steps"], int)
    assert abs(data["exit_speed_mps"] - 18.9) <= 0.01 and data["peak_overload_g"] <= 70


def test_table_files_csv_and_json(capsys, tmp_path):
    csv_path, json_path = tmp_path / "t.csv", tmp_path / "t.json"
    code, out, err = run(capsys, "table", "--pressures", "4:6:1", "-o", str(csv_path))
    assert code == 0 and "table: 3 rows (0 inserted): 3 ok" in err and "wrote 3 rows" in err
    lines = [ln for ln in csv_path.read_text().splitlines() if not ln.startswith("#")]
    assert lines[0].split(",")[:5] == ["depth_m", "pressure_bar", "area_mm2", "angle_deg", "motor_steps"]
    assert len(lines) == 4
    code, out, _ = run(capsys, "table", "--depths", "10:30:10", "-o", str(json_path))
    data = json.loads(json_path.read_text())
    assert code == 0 and [r["depth_m"] for r in data["rows"]] == [10.0, 20.0, 30.0]
    assert data["meta"]["config"]["launcher"]["stroke_m"] == 1.02867


@pytest.mark.parametrize("argv, fragment", [
    (["table", "--pressures", "2:11"], "argument --pressures: '2:11': expected LO:HI:STEP"),
    (["table", "--pressures", "5:2:1"], "need finite LO <= HI and STEP > 0"),
    (["table", "--depths=-10:10:5"], "argument --depths: depths must be finite and >= 0, got -10"),
    (["table", "--pressures", "2:300:250"], "argument --pressures: outboard pressure 252 bar is not below the "
                                            "cylinder charge launcher.cylinder_pressure_bar = 220"),
    (["table", "--pressures", "0.5:2:0.5"], "argument --pressures: 0.5 bar is below the surface pressure"),
    (["table", "--pressures", "2:3:1", "--depths", "1:2:1"], "not allowed with argument"),
    (["table", "-o", "/nonexistent-dir/t.csv"], "directory '/nonexistent-dir' does not exist"),
    (["table", "--format", "xml"], "invalid choice: 'xml'"),
    (["optimize"], "one of the arguments --pressure --depth is required"),
    (["simulate", "--pressure", "5", "--angle-deg", "75"], "argument --angle-deg: must be in [0, 60.0)"),
])
def test_table_bad_input(capsys, argv, fragment):
    code, out, err = run(capsys, *argv)
    assert code == 2 and fragment in err and len(err.strip().splitlines()) == 1 and out == ""
