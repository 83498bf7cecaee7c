"""Bad input of every kind: exit 2, one line on stderr naming what is wrong, no traceback, nothing written."""
import json
import os

import pytest

from tpk_opt import build_table
from tpk_opt.cli import main

GOOD_TABLE = None


@pytest.fixture(scope="module")
def table_json(launcher, tmp_path_factory):
    d = tmp_path_factory.mktemp("fuzz")
    table = build_table(launcher, pressures_bar=[4.0, 5.0], refine=False)
    path = d / "good.json"
    table.write(path)
    return json.loads(path.read_text())


def _meta_edit(change):
    def make(data):
        data = json.loads(json.dumps(data))
        change(data)
        return json.dumps(data)
    return make


def _row_edit(change):
    def make(data):
        data = json.loads(json.dumps(data))
        change(data["rows"][0])
        return json.dumps(data)
    return make


# (argv with {cfg} / {file} / {dir} placeholders, file content (str, bytes or table edit), fragment of the message)
CONFIGS = [
    (b"\xff\xfe[launcher]\n", "not UTF-8 text"),
    (b"[launcher]\x00\x01\x02", "a binary file, not text"),
    ("[launcher\ncaliber_m = 1\n", "invalid TOML"),
    ("launcher = 3\n", "[launcher] must be a table of keys"),
    ("[rocket]\nx = 1\n", "unknown section [rocket]"),
    ("[launcher]\ncalibre_m = 0.1\n", "unknown key launcher.calibre_m (did you mean launcher.caliber_m?)"),
    ("[launcher]\ncaliber_m = -0.1\n", "launcher.caliber_m = -0.1: must be > 0"),
    ("[launcher]\ncaliber_m = 1e300\n", "launcher.caliber_m = 1e+300: outside the plausible range"),
    ("[launcher]\nvehicle_mass_kg = 1e300\n", "launcher.vehicle_mass_kg = 1e+300: outside the plausible range"),
    ("[launcher]\ncylinder_pressure_bar = 1e300\n", "launcher.cylinder_pressure_bar = 1e+300: outside"),
    ("[launcher]\ncylinder_pressure_bar = 0.5\n", "launcher.cylinder_pressure_bar = 0.5: must be above"),
    ("[launcher]\nstroke_m = inf\n", "launcher.stroke_m = inf: must be finite"),
    ("[launcher]\nstroke_m = nan\n", "launcher.stroke_m = nan: must be finite"),
    ("[launcher]\nstroke_m = true\n", "launcher.stroke_m = True: must be a number"),
    ("[launcher]\nstroke_m = [1, 2]\n", "launcher.stroke_m = [1, 2]: must be a number"),
    ("[launcher]\nair_temperature_k = 5\n", "launcher.air_temperature_k = 5: outside the plausible range"),
    ("[launcher]\ndischarge_coefficient = 1.5\n", "launcher.discharge_coefficient = 1.5: must be <= 1"),
    ("[launcher]\nvalve_area_max_mm2 = 1e300\n", "launcher.valve_area_max_mm2 = 1e+300: outside"),
    ("[gas]\ngamma = 1.0\n", "gas.gamma = 1.0"),
    ("[gas]\ngamma = 7\n", "gas.gamma = 7: outside the plausible range"),
    ("[gas]\ngas_constant_j_kg_k = 1e300\n", "gas.gas_constant_j_kg_k = 1e+300: outside"),
    ("[mission]\nmax_overload_g = 0\n", "mission.max_overload_g = 0: must be > 0"),
    ("[mission]\ntarget_speed_mps = 1e300\n", "mission.target_speed_mps = 1e+300: outside"),
    ("[sea]\nwater_density_kg_m3 = 1e300\n", "sea.water_density_kg_m3 = 1e+300: outside"),
    ("[sea]\nsurface_pressure_bar = -1\n", "sea.surface_pressure_bar = -1: must be > 0"),
    ("[valve]\nclosing_angle_deg = 95\n", "valve.closing_angle_deg = 95"),
    ("[valve]\ncharacteristic = ''\n", "valve.characteristic = '': must be a non-empty string"),
    ("[valve]\ncharacteristic = 'missing.csv'\n", "cannot read"),
    ("[motor]\nmicrosteps = 2.5\n", "motor.microsteps = 2.5: must be a whole number"),
    ("[motor]\nmicrosteps = 1e300\n", "motor.microsteps = 1e+300: outside"),
    ("[tolerances]\nair_temperature_k = -1\n", "tolerances.air_temperature_k = -1: must be >= 0"),
    ("[tolerances]\ndischarge_coefficient = 0.5\n", "tolerances.discharge_coefficient = 0.5: the box"),
    ("[tolerances]\nmotor_steps = 1e300\n", "tolerances.motor_steps = 1e+300: outside"),
    ("[uncertainty]\nvehicle_mass_kg = -1\n", "uncertainty.vehicle_mass_kg = -1: must be >= 0"),
    ("[uncertainty]\ndischarge_coefficient = 0.5\n", "uncertainty.discharge_coefficient = 0.5: a normal"),
    ("[uncertainty]\nmotor_steps = 1\n", "unknown key uncertainty.motor_steps"),
]

FLAGS = [
    (["simulate", "--pressure", "abc"], "argument --pressure: not a number"),
    (["simulate", "--pressure", "inf"], "argument --pressure: not a finite number"),
    (["simulate", "--pressure", "0.5"], "argument --pressure: 0.5 bar is below the surface pressure"),
    (["simulate", "--pressure", "-3"], "argument --pressure: -3.0 bar is below the surface pressure"),
    (["simulate", "--depth", "-1"], "argument --depth: must be >= 0"),
    (["simulate", "--depth", "1e300"], "pressure_bar = "),
    (["simulate", "--pressure", "5", "--area-mm2", "0"], "area_mm2 = 0.0"),
    (["simulate", "--pressure", "5", "--area-mm2", "1e9"], "exceeds the fully open valve"),
    (["simulate", "--pressure", "5", "--angle-deg", "-1"], "argument --angle-deg: must be in [0, 60.0)"),
    (["simulate", "--pressure", "5", "--plot", "{file}"], "argument --plot: "),
    (["series1", "--plot", "{file}"], "argument --plot: "),
    (["optimize", "--pressure", "250"], "pressure_bar = 250.0"),
    (["optimize", "--depth", "nan"], "argument --depth: not a finite number"),
    (["table", "--pressures", "a:b:c"], "argument --pressures: 'a:b:c': expected LO:HI:STEP"),
    (["table", "--pressures", "2:11:0"], "need finite LO <= HI and STEP > 0"),
    (["table", "--pressures", "2:11:1e-9"], "rows is too many"),
    (["table", "--pressures", "0.2:3:1"], "argument --pressures: 0.2 bar is below the surface pressure"),
    (["table", "--depths", "0:1e300:1e299"], "argument --depths: '0:1e300:1e299': values beyond 1e15"),
    (["table", "--depths", "0:1e6:1e5"], "argument --depths: outboard pressure"),
    (["table", "--depths", "nan:1:1"], "need finite LO <= HI"),
    (["table", "--temperatures", "0:10:5"], "argument --temperatures: 0 K"),
    (["table", "--temperatures", "280:1e300:1e299"], "argument --temperatures: '280:1e300:1e299': values beyond"),
    (["table", "--temperatures", "280:2000:500"], "argument --temperatures: 1280 K: launcher.air_temperature_k"),
    (["table", "-o", "{dir}"], "argument -o: "),
    (["table", "--plot", "{file}"], "argument --plot: "),
    (["table", "--format", "yaml"], "invalid choice: 'yaml'"),
    (["montecarlo", "--pressure", "5", "--samples", "10", "--seed", "-1"], "argument --seed: must be >= 0"),
    (["montecarlo", "--pressure", "5", "--samples", "1000000000000"], "argument --samples: must be in [1, 10000000]"),
    (["montecarlo", "--pressure", "5", "--samples", "-5"], "argument --samples: must be in"),
    (["montecarlo", "--pressure", "5", "--samples", "x"], "argument --samples: invalid int value"),
    (["montecarlo", "--pressure", "5", "--samples", "10", "--workers", "0"], "argument --workers"),
    (["montecarlo", "--pressure", "5", "--samples", "10", "--motor-steps", "99999"], "argument --motor-steps"),
    (["calibrate", "--data", "{dir}"], "argument --data: "),
    (["check", "{table}", "--max-overload", "0"], "argument --max-overload: must be > 0"),
    (["check", "{table}", "--max-overload=-inf"], "argument --max-overload: not a finite number"),
    (["check", "{table}", "--trust-table-config", "--config", "{cfg}"], "--trust-table-config: not allowed"),
    (["check"], "the following arguments are required: FILE"),
    (["cache", "rebuild"], "invalid choice: 'rebuild'"),
    (["design", "--free", "caliber_m", "--minimize", "stroke_m"], "argument --free: invalid choice: 'caliber_m'"),
    (["design", "--free", "stroke_m"], "the following arguments are required: --minimize"),
    (["design", "--free", "stroke_m", "--minimize", "stroke_m", "--bounds", "stroke_m=1:x"], "expected KEY=LO:HI"),
    (["design", "--free", "stroke_m", "--minimize", "stroke_m", "--bounds", "stroke_m=nan:2"], "two finite numbers"),
    (["design", "--free", "stroke_m", "--minimize", "stroke_m", "--bounds", "stroke_m=1:2", "--bounds",
      "stroke_m=1:3"], "argument --bounds: stroke_m is bounded twice"),
    (["design", "--free", "stroke_m", "--minimize", "stroke_m", "--bounds", "stroke_m=1e-9:1e9"],
     "argument --bounds: stroke_m = 1e-09:1e+09: launcher.stroke_m = 1000000000.0: outside"),
    (["design", "--free", "stroke_m", "--minimize", "stroke_m", "-o", "{dir}"], "argument -o: "),
    (["design", "--free", "stroke_m", "--minimize", "stroke_m", "--config-out", "{dir}"], "argument --config-out: "),
    (["design", "--free", "stroke_m", "--minimize", "stroke_m", "--pressures", "2:302:150"],
     "argument --pressures: outboard pressure 302 bar is not below the cylinder charge"),
    (["schedule", "--pressure", "6", "--max-rate-deg-s", "inf"], "argument --max-rate-deg-s: not a finite number"),
    (["schedule", "--pressure", "6", "--rates", ""], "argument --rates: expected numbers"),
    (["schedule", "--pressure", "6", "--rates", "10,1e9"], "argument --rates: 1e+09 deg/s is beyond any actuator"),
    (["schedule", "--pressure", "6", "--rates", "10,-1"], "argument --rates: -1.0: must be a finite number > 0"),
    (["schedule", "--depth", "5", "--max-rate-deg-s", "10", "--plot", "{file}"], "argument --plot: "),
    (["schedule", "--pressure", "6", "--max-rate-deg-s", "10", "-o", "{dir}"], "argument -o: "),
    (["schedule", "--pressure", "6", "--max-rate-deg-s", "10", "--rates", "1,2"], "not allowed with argument"),
    (["--frobnicate"], "the following arguments are required"),
]

TABLES = [
    (b"\xff\xfedepth_m\n", "not UTF-8 text"),
    (b"depth_m,\x00\x00", "a binary file, not text"),
    ('{"meta": [1, 2], "rows": []}', "the table's meta must be a JSON object"),
    ('{"meta": {}, "rows": [1]}', "row 1 is not an object"),
    ("# meta: {oops\ndepth_m\n1\n", "the '# meta:' line is not valid JSON"),
    ("# meta: [1]\ndepth_m\n1\n", "the table's meta must be a JSON object"),
    (_meta_edit(lambda d: d["meta"].pop("grid")), "meta.grid is missing or not an object"),
    (_meta_edit(lambda d: d["meta"]["grid"].update(requested_depths_m="all")), "meta.grid.requested_depths_m"),
    (_meta_edit(lambda d: d["meta"].update(format_version=1)), "meta.format_version = 1"),
    (_meta_edit(lambda d: d["meta"]["config"].update(launcher=3)), "meta.config.launcher is not an object"),
    (_row_edit(lambda r: r.pop("status")), "missing column 'status'"),
    (lambda d: json.dumps({**d, "rows": [d["rows"][0], {k: v for k, v in d["rows"][1].items() if k != "status"}]}),
     "row 2: no 'status'"),
    (_row_edit(lambda r: r.update(status=7)), "row 1: status 7 is not one of"),
    (_row_edit(lambda r: r.update(motor_steps=[1])), "row 1: motor_steps = [1] is not a number"),
    (_row_edit(lambda r: r.update(depth_m=True)), "row 1: depth_m = True is not a number"),
    (_row_edit(lambda r: r.update(peak_overload_g=None)), "row 1: peak_overload_g = None is not a number"),
    (_row_edit(lambda r: r.update(exit_speed_mps="1e999")), "row 1: exit_speed_mps = '1e999' is not finite"),
]


def _run(capsys, argv):
    code = main(argv)
    out, err = capsys.readouterr()
    return code, out, err


def _assert_bad_input(code, out, err, fragment):
    assert code == 2, (code, err)
    assert out == ""
    assert "Traceback" not in err
    assert len(err.strip().splitlines()) == 1, err
    assert fragment in err, err


@pytest.mark.parametrize("content, fragment", CONFIGS)
def test_bad_configs(capsys, tmp_path, content, fragment):
    cfg = tmp_path / "bad.toml"
    cfg.write_bytes(content if isinstance(content, bytes) else content.encode())
    _assert_bad_input(*_run(capsys, ["simulate", "--pressure", "5", "--config", str(cfg)]), fragment)


@pytest.mark.parametrize("argv, fragment", FLAGS)
def test_bad_flags(capsys, tmp_path, table_json, argv, fragment):
    (tmp_path / "a_file").write_text("x")
    (tmp_path / "cfg.toml").write_text("")
    table = tmp_path / "t.json"
    table.write_text(json.dumps(table_json))
    subs = {"{file}": str(tmp_path / "a_file"), "{dir}": str(tmp_path), "{table}": str(table),
            "{cfg}": str(tmp_path / "cfg.toml")}
    argv = [subs.get(a, a) for a in argv]
    before = sorted(os.listdir(tmp_path))
    _assert_bad_input(*_run(capsys, argv), fragment)
    assert sorted(os.listdir(tmp_path)) == before  # nothing half-written


@pytest.mark.parametrize("content, fragment", TABLES)
def test_bad_tables(capsys, tmp_path, table_json, content, fragment):
    path = tmp_path / "bad.json"
    text = content(table_json) if callable(content) else content
    path.write_bytes(text if isinstance(text, bytes) else text.encode())
    _assert_bad_input(*_run(capsys, ["check", str(path)]), fragment)


def test_at_least_sixty_bad_inputs():
    assert len(CONFIGS) + len(FLAGS) + len(TABLES) >= 60


def test_a_bom_is_only_a_bom(capsys, tmp_path, table_json):
    cfg = tmp_path / "bom.toml"
    cfg.write_bytes("\ufeff[mission]\ntarget_speed_mps = 18.9\n".encode())
    code, out, _ = _run(capsys, ["simulate", "--pressure", "5", "--config", str(cfg), "--json"])
    assert code == 0 and json.loads(out)["status"] == "ok"
    table = tmp_path / "bom.json"
    table.write_bytes("\ufeff".encode() + json.dumps(table_json).encode())
    code, out, _ = _run(capsys, ["check", str(table), "--config", str(cfg)])
    assert code == 0 and "PASS" in out, out
    data = tmp_path / "bom.csv"
    data.write_bytes("\ufeffpressure_bar,exit_speed_mps,peak_overload_g\n2,32.47,83.1\n3,31.2,81.2\n".encode())
    code, out, err = _run(capsys, ["calibrate", "--data", str(data), "--json", "-q"])
    assert code == 0, err


@pytest.mark.slow  # about 3 s: every launch of the sample stalls and is followed (tpk_opt.model.stall)
def test_montecarlo_json_is_valid_when_nothing_exits(capsys, tmp_path):
    cfg = tmp_path / "weak.toml"
    cfg.write_text("[launcher]\ncylinder_pressure_bar = 25\ncylinder_volume_m3 = 0.001\n")
    code, out, err = _run(capsys, ["montecarlo", "--pressure", "11", "--samples", "4", "--motor-steps", "0",
                                   "--workers", "1", "--json", "--config", str(cfg), "-q"])
    assert code == 0, err
    data = json.loads(out)  # strict JSON: no NaN
    assert data["fraction_no_exit"] == 1.0 and data["speed_mean_mps"] is None


def test_output_files_get_the_umask(capsys, tmp_path):
    old = os.umask(0o022)
    try:
        path = tmp_path / "t.csv"
        assert main(["table", "--pressures", "5:6:1", "-o", str(path), "-q", "--no-refine"]) == 0
        assert (path.stat().st_mode & 0o777) == 0o644
    finally:
        os.umask(old)
