"""tpk-opt check: fresh tables pass, tampered tables fail with the right exit code."""
import json

import pytest
from scipy_reference import Plain, launch

from tpk_opt.check import check_table
from tpk_opt.tablefile import read_table
from tpk_opt.cli import main
from tpk_opt.table import build_table
from tpk_opt.valve import motor_of, valve_of


@pytest.fixture(scope="module")
def fresh(launcher, tmp_path_factory):
    table = build_table(launcher)  # the default 2:11:1 bar
    d = tmp_path_factory.mktemp("tables")
    table.write(d / "t.csv")
    table.write(d / "t.json")
    return table, d / "t.csv", d / "t.json"


def run(capsys, *argv):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def edit_csv(src, dst, change):
    """Apply ``change(header, rows)`` to the data rows of a CSV table, keep the comments."""
    lines = src.read_text().splitlines()
    comments = [ln for ln in lines if ln.startswith("#")]
    data = [ln.split(",") for ln in lines if ln and not ln.startswith("#")]
    header, rows = data[0], data[1:]
    header, rows = change(header, rows)
    dst.write_text("\n".join(comments + [",".join(header)] + [",".join(r) for r in rows]) + "\n")
    return dst


def set_setting(launcher, header, row, steps):
    valve, motor = valve_of(launcher), motor_of(launcher)
    row[header.index("motor_steps")] = str(steps)
    row[header.index("angle_deg")] = f"{motor.angle_deg(steps):.10g}"
    row[header.index("area_mm2")] = f"{valve.area_mm2(motor.angle_deg(steps)):.10g}"


@pytest.mark.parametrize("which", [1, 2])
def test_fresh_table_passes(capsys, fresh, which):
    code, out, err = run(capsys, "check", fresh[which])
    assert code == 0, out + err
    assert "PASS" in out and "19 points" in out


def test_json_report(capsys, fresh):
    code, out, _ = run(capsys, "check", fresh[1], "--json")
    rep = json.loads(out)
    assert code == 0 and rep["passed"] and rep["n_points"] == 19 and rep["max_overload_g"] == 70.0
    kinds = [p["kind"] for p in rep["points"]]
    assert kinds == ["row", "midpoint"] * 9 + ["row"]


def test_resimulation_is_independent_and_exact(launcher, fresh):
    table = read_table(fresh[1])
    report = check_table(table, launcher)
    for pt in report.points:
        ref = launch(Plain.from_launcher(launcher, pt.pressure_bar, pt.area_mm2))
        assert pt.exit_speed_mps == pytest.approx(ref["exit_speed"], rel=1e-6)
        assert pt.peak_overload_g == pytest.approx(ref["peak_overload"], rel=1e-5)


def test_opened_up_table_fails(capsys, launcher, fresh, tmp_path):
    def open_up(header, rows):
        deepest = rows[-1][header.index("motor_steps")]
        for r in rows:
            set_setting(launcher, header, r, int(deepest))
        return header, rows
    code, out, _ = run(capsys, "check", edit_csv(fresh[1], tmp_path / "open.csv", open_up))
    assert code == 1
    assert "row at depth 9.82 m (2 bar, 0 steps): peak overload 83.0" in out
    assert "exceeds the limit 70 g by 13.0" in out
    assert "FAIL" in out


def test_one_row_moved_consistently_fails_on_speed(capsys, launcher, fresh, tmp_path):
    def move(header, rows):
        s = int(rows[1][header.index("motor_steps")])
        set_setting(launcher, header, rows[1], s - 100)
        return header, rows
    code, out, _ = run(capsys, "check", edit_csv(fresh[1], tmp_path / "moved.csv", move))
    assert code == 1
    assert "row at depth 19.77 m" in out and "misses the target 18.9 m/s by +0." in out


def test_opened_up_json_fails(capsys, launcher, fresh, tmp_path):
    data = json.loads(fresh[2].read_text())
    for r in data["rows"]:
        r.update({k: data["rows"][-1][k] for k in ("motor_steps", "angle_deg", "area_mm2")})
    path = tmp_path / "open.json"
    path.write_text(json.dumps(data))
    code, out, _ = run(capsys, "check", path)
    assert code == 1 and "exceeds the limit" in out


def _col(name, value, row=1):
    def change(header, rows):
        rows[row][header.index(name)] = value
        return header, rows
    return change


def _drop(name):
    def change(header, rows):
        i = header.index(name)
        return header[:i] + header[i + 1:], [r[:i] + r[i + 1:] for r in rows]
    return change


def _rename(old, new):
    def change(header, rows):
        header[header.index(old)] = new
        return header, rows
    return change


def _swap(header, rows):
    rows[0], rows[1] = rows[1], rows[0]
    return header, rows


@pytest.mark.parametrize("change, fragment", [
    (_col("motor_steps", "2000"), "row 2: angle_deg = 27.37125 does not match motor_steps = 2000"),
    (_drop("peak_overload_g"), "missing column 'peak_overload_g'"),
    (_rename("depth_m", "depth"), "missing column 'depth_m' (found 'depth': a column name must carry its unit)"),
    (_col("peak_overload_g", "nan"), "row 2: peak_overload_g = 'nan' is not finite"),
    (_col("exit_speed_mps", "fast"), "row 2: exit_speed_mps = 'fast' is not a number"),
    (_swap, "row 2: depth_m = 9.816633884 is not greater than the previous row's 19.76508474"),
    (_col("motor_steps", "99999"), "row 2: motor_steps = 99999 outside the motor's range 0...5334"),
    (_col("motor_steps", "12.5"), "row 2: motor_steps = 12.5 is not a whole number"),
    (_col("area_mm2", "15.9"), "row 2: area_mm2 = 15.9 does not match angle_deg = 27.37125"),
    (_col("pressure_bar", "3.5"), "row 2: pressure_bar = 3.5 does not match depth_m = 19.76508474"),
    (_col("status", "great"), "row 2: status 'great' is not one of"),
])
def test_invalid_table_exit_2(capsys, fresh, tmp_path, change, fragment):
    code, out, err = run(capsys, "check", edit_csv(fresh[1], tmp_path / "bad.csv", change))
    assert code == 2 and out == ""
    assert fragment in err and len(err.strip().splitlines()) == 1, err


@pytest.mark.parametrize("text, fragment", [
    ("", "empty file"),
    ("   \n", "empty file"),
    ("# only a comment\n", "no header row and no data"),
    ("{not json", "not valid JSON"),
    ('{"meta": {}}', "JSON must be an object with a 'rows' list"),
])
def test_unreadable_files_exit_2(capsys, tmp_path, text, fragment):
    path = tmp_path / "x.csv"
    path.write_text(text)
    code, out, err = run(capsys, "check", path)
    assert code == 2 and fragment in err and out == ""


def test_missing_file_and_missing_meta(capsys, fresh, tmp_path):
    code, _, err = run(capsys, "check", tmp_path / "nope.csv")
    assert code == 2 and "cannot read" in err
    bare = tmp_path / "bare.csv"
    bare.write_text("\n".join(ln for ln in fresh[1].read_text().splitlines() if not ln.startswith("#")))
    code, _, err = run(capsys, "check", bare)
    assert code == 2 and "carries no meta.config; pass --config" in err
    code, out, _ = run(capsys, "check", bare, "--config", _toml(tmp_path, ""))
    assert code == 0 and "PASS" in out


def _toml(tmp_path, text):
    path = tmp_path / "c.toml"
    path.write_text(text)
    return path


def test_config_and_limit_overrides(capsys, fresh, tmp_path):
    # a lighter vehicle than the table was built for sees more overload at the same setting
    code, out, _ = run(capsys, "check", fresh[1], "--config", _toml(tmp_path, "[launcher]\nvehicle_mass_kg = 15\n"))
    assert code == 1 and "exceeds the limit" in out
    code, out, _ = run(capsys, "check", fresh[1], "--max-overload", "60")
    assert code == 1 and "exceeds the limit 60 g" in out
    code, _, err = run(capsys, "check", fresh[1], "--speed-tol", "-1")
    assert code == 2 and "--speed-tol: must be > 0" in err


def test_two_row_table_fails_on_its_midpoint(capsys, tmp_path):
    # With the calibrated model the default 18.9 m/s is out of reach at 11 bar (valve-limited),
    # so the coarse 2 + 11 bar table is built for 18 m/s, which both rows meet.
    cfg = _toml(tmp_path, "[mission]\ntarget_speed_mps = 18.0\n")
    path = tmp_path / "two.csv"
    assert run(capsys, "table", "--pressures", "2:11:9", "--config", cfg, "-o", path)[0] == 0
    code, out, _ = run(capsys, "check", path)
    assert code == 1
    assert "midpoint at depth 54.58 m (6.5 bar, 1490 steps): exit speed 18.118 m/s misses the target 18 m/s" in out


def test_flagged_neighbour_midpoint_is_reported_not_judged(capsys, fresh):
    code, out, _ = run(capsys, "check", fresh[1])
    assert code == 0
    assert "note: midpoint at depth 94.38 m" in out and "not judged" in out
