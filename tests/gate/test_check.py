"""tpk-opt check: fresh tables pass, tampered tables fail with the right exit code."""
import json
import re

import pytest
from conftest import edit_csv
from conftest import run_cli as run
from scipy_reference import Plain, launch

from tpk_opt.config.tablefile import read_table
from tpk_opt.config.valve import motor_of, valve_of
from tpk_opt.gate.check import check_table
from tpk_opt.tables.table import build_table

#: The module's checks share their launches (tests/conftest.py's shared_launches), on one worker
#: (``--dist loadgroup``), so each launch is simulated once.
pytestmark = [pytest.mark.usefixtures("shared_launches"), pytest.mark.xdist_group("gate-check")]


@pytest.fixture(scope="module")
def fresh(launcher, tmp_path_factory):
    table = build_table(launcher)  # the default 2:11:1 bar
    d = tmp_path_factory.mktemp("tables")
    table.write(d / "t.csv")
    table.write(d / "t.json")
    return table, d / "t.csv", d / "t.json"




def set_setting(launcher, header, row, steps):
    valve, motor = valve_of(launcher), motor_of(launcher)
    row[header.index("motor_steps")] = str(steps)
    row[header.index("angle_deg")] = f"{motor.angle_deg(steps):.10g}"
    row[header.index("area_mm2")] = f"{valve.area_mm2(motor.angle_deg(steps)):.10g}"


@pytest.mark.parametrize("which", [1, 2])
def test_fresh_table_passes(capsys, fresh, which):
    code, out, err = run(capsys, "check", fresh[which])
    assert code == 0, out + err
    assert "PASS" in out and "points (rows and the carrier's path at every millimetre)" in out
    assert "against the embedded defaults" in out


def test_json_report(capsys, fresh):
    code, out, _ = run(capsys, "check", fresh[1], "--json")
    rep = json.loads(out)
    assert code == 0 and rep["passed"] and rep["complete"] and rep["max_overload_g"] == 70.0
    kinds = [p["kind"] for p in rep["points"]]
    # every row, every midpoint, and the path's points between them, in depth order
    assert [k for k in kinds if k != "path"] == ["row", "midpoint"] * 10 + ["row"] and rep["problems"] == []
    assert kinds.count("path") > 0 and rep["n_points"] == len(kinds)
    depths = [p["depth_m"] for p in rep["points"]]
    assert depths == sorted(depths)
    code, out, _ = run(capsys, "check", fresh[1], "--json", "--midpoints")
    quick = json.loads(out)
    assert code == 0 and not quick["complete"] and [p["kind"] for p in quick["points"]] == ["row", "midpoint"] * 10 + [
        "row"]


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
    assert code == 1 and "FAIL" in out
    # the shallowest row (2 bar) fully open: its peak is the independent scipy model's (tests/scipy_reference.py)
    found = re.search(r"row at depth 9.82 m \(2 bar, 0 steps\): peak overload ([\d.]+) g exceeds the limit 70 g by "
                      r"([\d.]+) g", out)
    assert found, out
    row = fresh[0].rows[0]
    ref = launch(Plain.from_launcher(launcher, row["pressure_bar"], valve_of(launcher).area_mm2(0.0)))
    assert float(found[1]) == pytest.approx(ref["peak_overload"], abs=1.5e-3)  # printed to 3 decimals
    assert float(found[2]) == pytest.approx(ref["peak_overload"] - 70.0, abs=1.5e-3)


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


# The angle 27.37125 deg is row 2's 2433 steps (0.01125 deg each), the builder's setting: a regression pin,
# like the step counts of the default table quoted below (2127, 2432: rows 3 and 2 as of a38e43c).
@pytest.mark.parametrize("change, fragment", [
    (_col("motor_steps", "2000"), "row 2: angle_deg = 27.37125 does not match motor_steps = 2000"),
    (_drop("peak_overload_g"), "missing column 'peak_overload_g'"),
    (_rename("depth_m", "depth"), "missing column 'depth_m' (found 'depth': a column name must carry its unit)"),
    (_col("peak_overload_g", "nan"), "row 2: peak_overload_g = 'nan' is not finite"),
    (_col("exit_speed_mps", "fast"), "row 2: exit_speed_mps = 'fast' is not a number"),
    (_swap, "row 2: depth_m = 9.817 is not greater than the previous row's 19.765"),
    (_col("motor_steps", "99999"), "row 2: motor_steps = 99999 outside the motor's range 0...5334"),
    (_col("motor_steps", "12.5"), "row 2: motor_steps = 12.5 is not a whole number"),
    (_col("area_mm2", "15.9"), "row 2: area_mm2 = 15.9 does not match angle_deg = 27.37125"),
    (_col("pressure_bar", "3.5"), "row 2: pressure_bar = 3.5 does not match depth_m = 19.765"),
    (_col("status", "great"), "row 2: status 'great' is not one of"),
])
def test_invalid_table_exit_2(capsys, fresh, tmp_path, change, fragment):
    code, out, err = run(capsys, "check", edit_csv(fresh[1], tmp_path / "bad.csv", change))
    assert code == 2 and out == ""
    assert "Traceback" not in err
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
    for extra in ([], ["--config", _toml(tmp_path, "")]):
        code, out, err = run(capsys, "check", bare, *extra)
        assert code == 2 and "carries no metadata" in err and out == ""


def _toml(tmp_path, text, name="c.toml"):
    path = tmp_path / name
    path.write_text(text)
    return path


def test_config_and_limit_overrides(capsys, fresh, tmp_path):
    # a lighter vehicle than the table was built for: the configuration differs, and the
    # re-simulation with it sees more overload at the same setting
    code, out, _ = run(capsys, "check", fresh[1], "--config", _toml(tmp_path, "[launcher]\nvehicle_mass_kg = 15\n"))
    assert code == 1 and "exceeds the limit" in out
    assert "table: meta.config.launcher.vehicle_mass_kg: table 20.0, configuration 15.0" in out
    code, out, _ = run(capsys, "check", fresh[1], "--max-overload", "60")
    assert code == 1 and "exceeds the limit 60 g" in out
    code, _, err = run(capsys, "check", fresh[1], "--speed-tol", "-1")
    assert code == 2 and "--speed-tol: must be > 0" in err


def test_two_row_table_fails_on_its_midpoint(capsys, tmp_path):
    # With the calibrated model the default 18.9 m/s is out of reach at 11 bar (valve-limited),
    # so the coarse 2 + 11 bar table is built for 18 m/s, which both rows meet.
    cfg = _toml(tmp_path, "[mission]\ntarget_speed_mps = 18.0\n")
    path = tmp_path / "two.csv"
    assert run(capsys, "table", "--pressures", "2:11:9", "--config", cfg, "-o", path, "--no-refine")[0] == 0
    code, out, _ = run(capsys, "check", path, "--config", cfg)
    assert code == 1
    # regression pin: the gate's report of this table as of a38e43c (steps from the builder's rows and the
    # carrier's rule; the speed re-simulated, checked against scipy in test_resimulation_is_independent_and_exact)
    assert "midpoint at depth 54.59 m (6.5 bar, 1490 steps): exit speed 18.118 m/s misses the target 18 m/s" in out
    # refined, the same request passes its own gate
    assert run(capsys, "table", "--pressures", "2:11:9", "--config", cfg, "-o", path)[0] == 0
    code, out, _ = run(capsys, "check", path, "--config", cfg)
    assert code == 0 and "PASS" in out, out


# ----------------------------------------------------------------------------- the holes of a trusting gate
def edit_meta(src, dst, change):
    lines = src.read_text().splitlines()
    for i, ln in enumerate(lines):
        if ln.startswith("# meta: "):
            meta = json.loads(ln[len("# meta: "):])
            change(meta)
            lines[i] = "# meta: " + json.dumps(meta)
    dst.write_text("\n".join(lines) + "\n")
    return dst


@pytest.mark.slow  # CI's budget: the default suite runs in 2 minutes
def test_a_table_built_for_other_limits_fails_against_the_pinned_config(capsys, tmp_path):
    loose = _toml(tmp_path, "[mission]\nmax_overload_g = 200\ntarget_speed_mps = 30\n", "loose.toml")
    path = tmp_path / "loose.csv"
    assert run(capsys, "table", "--config", loose, "-o", path, "--pressures", "2:4:1")[0] == 0
    code, out, _ = run(capsys, "check", path, "--config", _toml(tmp_path, "", "launcher.toml"))
    assert code == 1 and "limit 70 g, target 18.9" in out and "FAIL" in out
    assert "meta.config.mission.max_overload_g: table 200.0, configuration 70.0" in out
    assert "meta.config.mission.target_speed_mps: table 30.0, configuration 18.9" in out
    # opting in to the table's own configuration says so, and then the table is judged by it
    code, out, _ = run(capsys, "check", path, "--trust-table-config")
    assert code == 0 and "the table's own meta.config (--trust-table-config)" in out and "limit 200 g" in out


def test_editing_only_the_meta_line_does_not_loosen_the_gate(capsys, fresh, tmp_path):
    def loosen(meta):
        meta["config"]["mission"]["max_overload_g"] = 200.0
        meta["limits"]["max_overload_g"] = 200.0
    code, out, _ = run(capsys, "check", edit_meta(fresh[1], tmp_path / "m.csv", loosen))
    assert code == 1 and "limit 70 g" in out
    assert "meta.config.mission.max_overload_g: table 200.0, configuration 70.0" in out
    assert "meta.limits.max_overload_g: table 200.0, configuration 70.0" in out


@pytest.mark.extended  # CI's budget (10 minutes): -m extended
def test_zeroed_tolerances_do_not_pass_the_robust_check(capsys, fresh, tmp_path):
    def zero(meta):
        meta["config"]["tolerances"] = {k: 0 for k in meta["config"]["tolerances"]}
    code, out, _ = run(capsys, "check", "--robust", edit_meta(fresh[1], tmp_path / "z.csv", zero))
    assert code == 1 and "meta.config.tolerances.air_temperature_k: table 0, configuration 15.0" in out
    assert "robust: peak overload" in out  # the pinned box, not the table's


@pytest.mark.parametrize("column, value, unit, reference", [
    ("exit_speed_mps", "25", "m/s", "exit_speed"),
    ("peak_overload_g", "30", "g", "peak_overload"),
    ("peak_pressure_bar", "5", "bar", None),
    ("exit_time_s", "0.5", "s", "exit_time"),
])
def test_stated_figures_are_verified(capsys, launcher, fresh, tmp_path, column, value, unit, reference):
    code, out, _ = run(capsys, "check", edit_csv(fresh[1], tmp_path / "s.csv", _col(column, value)))
    assert code == 1 and "row at depth 19.77 m" in out, out
    found = re.search(rf"stated {column} {value} {unit} differs from the re-simulated (\S+) {unit}", out)
    assert found, out
    if reference:  # the re-simulated figure (6 significant digits) is the independent scipy model's
        row = fresh[0].rows[1]
        ref = launch(Plain.from_launcher(launcher, row["pressure_bar"], row["area_mm2"]))
        assert float(found[1]) == pytest.approx(ref[reference], rel=1e-5)


def _resimulated(launcher, header, row, steps):
    """Set a row to ``steps`` with every stated figure equal to the re-simulation (a consistent lie)."""
    from tpk_opt import simulate
    set_setting(launcher, header, row, steps)
    res = simulate(launcher, float(row[header.index("pressure_bar")]), float(row[header.index("area_mm2")]))
    for col, attr in (("exit_speed_mps", "exit_speed_mps"), ("peak_overload_g", "peak_overload_g"),
                      ("peak_pressure_bar", "peak_pressure_bar"), ("exit_time_s", "exit_time_s")):
        row[header.index(col)] = f"{getattr(res, attr):.10g}"


def test_an_opened_row_relabelled_valve_limited_fails(capsys, launcher, fresh, tmp_path):
    def relabel(header, rows):
        # 9 bar opened from 603 to 500 steps: about 19.6 m/s, still under 70 g, called valve-limited
        _resimulated(launcher, header, rows[7], 500)
        rows[7][header.index("status")] = "valve-limited"
        return header, rows
    code, out, _ = run(capsys, "check", edit_csv(fresh[1], tmp_path / "v.csv", relabel))
    assert code == 1
    assert "status valve-limited claims the open valve, but the row is at 500 steps" in out
    assert "claims the target is out of reach, but the exit speed" in out


def test_an_ok_row_relabelled_no_exit_fails(capsys, launcher, fresh, tmp_path):
    def relabel(header, rows):
        rows[2][header.index("status")] = "no-exit"
        rows[2][header.index("exit_speed_mps")] = ""
        rows[2][header.index("exit_time_s")] = ""
        return header, rows
    code, out, _ = run(capsys, "check", edit_csv(fresh[1], tmp_path / "n.csv", relabel))
    assert code == 1 and "status no-exit, but the re-simulated vehicle leaves the tube" in out
    assert ("status no-exit claims the open valve or, where that is over the limit, the most closed step that "
            "opens (5333 steps), but the row is at 2127 steps") in out

    def closed_down(header, rows):  # the most closed step does not exit either, but the open valve does
        header, rows = relabel(header, rows)
        set_setting(launcher, header, rows[2], 5333)
        return header, rows
    code, out, _ = run(capsys, "check", edit_csv(fresh[1], tmp_path / "c.csv", closed_down))
    assert code == 1 and "status no-exit claims that not even the open valve gets the vehicle out, but at 0" in out


def test_an_overload_limited_claim_must_be_at_the_limit(capsys, fresh, tmp_path):
    code, out, _ = run(capsys, "check", edit_csv(fresh[1], tmp_path / "o.csv", _col("status", "overload-limited")))
    assert code == 1 and "status overload-limited, but one step more open (2432 steps) is still under" in out


def test_a_truncated_table_fails(capsys, fresh, tmp_path):
    def cut(header, rows):
        return header, rows[:5]
    code, out, _ = run(capsys, "check", edit_csv(fresh[1], tmp_path / "cut.csv", cut))
    assert code == 1
    assert "table: meta.grid declares a row at depth 59.559 m that the table does not have" in out


def test_an_extra_row_fails(capsys, fresh, tmp_path):
    data = json.loads(fresh[2].read_text())
    data["meta"]["grid"]["requested_depths_m"].remove(data["rows"][3]["depth_m"])
    path = tmp_path / "extra.json"
    path.write_text(json.dumps(data))
    code, out, _ = run(capsys, "check", path)
    assert code == 1 and "the row at depth 39.662 m is not in meta.grid" in out, out


def test_unrefined_default_table_fails_between_10_and_11_bar(capsys, tmp_path):
    path = tmp_path / "raw.csv"
    assert run(capsys, "table", "--no-refine", "-o", path)[0] == 0
    code, out, _ = run(capsys, "check", path)
    assert code == 1 and "FAIL: 1 violation(s)" in out
    # regression pin: the gate's report of the unrefined default table as of a38e43c (see above)
    assert "midpoint at depth 94.38 m (10.5 bar, 139 steps): exit speed 18.738 m/s misses the target" in out


def test_shipped_table_passes_with_no_excused_point(capsys):
    from conftest import SHIPPED_TABLE as shipped
    code, out, _ = run(capsys, "check", shipped, "--json")
    rep = json.loads(out)
    assert code == 0 and rep["passed"]
    # every midpoint is judged: against the target, or where it is out of reach the best safe speed
    assert all(p["expected_speed_mps"] is not None for p in rep["points"] if p["kind"] == "midpoint")
    meta = json.loads([ln for ln in shipped.read_text().splitlines() if ln.startswith("# meta: ")][0][8:])
    inserted = meta["grid"]["inserted_depths_m"]
    assert len(inserted) == 1 and 97.0 < inserted[0] < 98.0  # the saturation depth


@pytest.mark.parametrize("config, grid", [
    # extended: 15 inserted rows resolve a jump of the best setting between branches down to 1 mm (about 22 s)
    pytest.param("[mission]\nmax_overload_g = 30\n", ["--pressures", "7:11:2"], marks=pytest.mark.extended),
    pytest.param("", ["--depths", "150:200:25"], marks=pytest.mark.slow)])  # 5 s: the default suite's time
def test_hard_tables_are_written_complete_and_pass(capsys, tmp_path, config, grid):
    cfg = _toml(tmp_path, config)
    path = tmp_path / "hard.csv"
    code, _, err = run(capsys, "table", "--config", cfg, *grid, "-o", path)
    assert code == 0, err
    code, out, _ = run(capsys, "check", path, "--config", cfg)
    assert code == 0 and "PASS" in out, out


@pytest.mark.slow  # the default suite's time (2 minutes on two cores)
def test_every_step_certifies_the_intervals(capsys, launcher, tmp_path):
    from tpk_opt.config.tablefile import carrier_steps
    from tpk_opt.gate.steps import step_depths
    a, b = {"depth_m": 10.0, "motor_steps": 100}, {"depth_m": 12.0, "motor_steps": 96}
    spans = step_depths(a, b)  # whole millimetres
    assert [k for k, _, _ in spans] == [96, 97, 98, 99, 100]
    # 100 - 4 (d - 10000) / 2000 rounds half up: 99.5 at 10250 mm gives 100, 96.5 at 11750 mm gives 97
    assert spans[-1] == (100, 10000, 10250) and spans[0] == (96, 11751, 12000)
    covered = [d for _, lo, hi in sorted(spans, key=lambda x: x[1]) for d in range(lo, hi + 1)]
    assert covered == list(range(10000, 12001))  # the spans tile the interval, every millimetre once
    for k, lo, hi in spans:  # inside each the carrier applies its count
        assert all(carrier_steps(d, 10000, 100, 12000, 96) == k for d in range(lo, hi + 1))
    path = tmp_path / "t.csv"
    assert run(capsys, "table", "--pressures", "9:10:1", "-o", path)[0] == 0
    code, out, _ = run(capsys, "check", path, "--every-step")
    assert code == 0 and "rows and the carrier's path at every millimetre, every step" in out
    # 603 -> 278 steps: 326 step counts, both ends each (the rows' own ends shared)
    assert int(out.split(" points")[0].rsplit(" ", 1)[1]) >= 2 * 326


def test_fixed_setting_figures_fall_with_depth(launcher):
    """The property --every-step rests on: at a fixed area the peak overload falls as depth grows
    (everywhere), and so does the exit speed on the fast branch (above 8 m/s; slower launches
    stall and re-accelerate, and their exit speed oscillates with depth)."""
    import numpy as np

    from tpk_opt import simulate
    for area in (5.0, 10.0, 12.7, 15.0, 25.0, 46.9351):
        runs = [simulate(launcher, p, area) for p in np.linspace(2.0, 11.0, 10)]
        assert all(a.peak_overload_g > b.peak_overload_g for a, b in zip(runs, runs[1:]))
        fast = [r for r in runs if r.success and r.exit_speed_mps > 8.0]
        assert all(a.exit_speed_mps > b.exit_speed_mps for a, b in zip(fast, fast[1:]))


def _measured_valve_csv(path, launcher, bend=0.0):
    """A measured characteristic: the geometric one sampled every 2 deg (``bend`` perturbs it)."""
    from tpk_opt.config.valve import valve_of
    valve = valve_of(launcher)
    angles = list(range(0, 61, 2))
    areas = [float(valve.area_mm2(a)) * (1 - bend * a * (60 - a) / 900) for a in angles]
    areas[-1] = 0.0
    path.write_text("angle_deg,area_mm2\n" + "".join(f"{a},{v!r}\n" for a, v in zip(angles, areas)))
    return path


def test_a_measured_valve_travels_inside_the_table(capsys, launcher, tmp_path):
    work = tmp_path / "work"
    work.mkdir()
    _measured_valve_csv(work / "valve.csv", launcher)
    cfg = _toml(work, '[valve]\ncharacteristic = "valve.csv"\n', "launcher.toml")
    table = tmp_path / "t.csv"
    assert run(capsys, "table", "--config", cfg, "--pressures", "4:6:1", "-o", table)[0] == 0
    meta = json.loads([ln for ln in table.read_text().splitlines() if ln.startswith("# meta: ")][0][8:])
    assert meta["valve"]["characteristic"] == "measured" and len(meta["valve"]["sha256"]) == 64
    assert len(meta["valve"]["angles_deg"]) == 31
    # the same points at another path pass; the file of the machine that made the table is not needed
    other = tmp_path / "elsewhere"
    other.mkdir()
    (other / "valve.csv").write_text((work / "valve.csv").read_text())
    cfg2 = _toml(other, '[valve]\ncharacteristic = "valve.csv"\n', "launcher.toml")
    (work / "valve.csv").unlink()
    code, out, _ = run(capsys, "check", table, "--config", cfg2)
    assert code == 0 and "PASS" in out, out
    code, out, _ = run(capsys, "check", table, "--trust-table-config")
    assert code == 0 and "PASS" in out, out
    # a different measured curve is a difference of the configuration
    _measured_valve_csv(other / "valve.csv", launcher, bend=0.05)
    code, out, err = run(capsys, "check", table, "--config", cfg2)
    assert code == 2 and "does not match angle_deg" in err  # the rows' areas are not this valve's
    assert "built for another configuration (meta.valve.areas_mm2: the table's differs" in err


def test_the_gate_keeps_the_figures_of_its_launches_not_their_histories(launcher):
    """A check of thousands of points memoises every launch: only the scalar figures (a robust
    2-D check once grew to 8 GB keeping the time histories)."""
    from tpk_opt import simulate
    from tpk_opt.gate.resimulator import Resimulator

    sim = Resimulator(launcher, launcher.max_overload_g, robust=False)
    kept = sim.launch(6.0, 1500)
    full = simulate(launcher, 6.0, float(launcher.area_at_steps_mm2(1500)))
    assert kept.time_s.size == 0 and full.time_s.size > 100
    assert (kept.exit_speed_mps, kept.peak_overload_g, kept.peak_pressure_bar, kept.exit_time_s, kept.status) == (
        full.exit_speed_mps, full.peak_overload_g, full.peak_pressure_bar, full.exit_time_s, full.status)


def test_a_2d_tables_temperatures_are_held_to_the_configurations_range_and_to_its_grid(capsys, launcher, tmp_path):
    """A row at 0 K (or 1e9 K) is refused before any launch (it once ran CVODES into NaN, or for
    minutes); meta.grid's requested and inserted temperatures must be the rows'."""
    table = build_table(launcher, depths_m=[10.0, 20.0], temperatures_k=[278.0, 308.0], refine=False)
    path = tmp_path / "t.csv"
    for value, message in ((0.0, "air_temperature_k = 0: outside the plausible range (100, 1000] K"),
                           (1e9, "air_temperature_k = 1000000000: outside the plausible range")):
        bad = json.loads(table.to_json())
        for r in bad["rows"]:
            if r["air_temperature_k"] == 308.0:
                r["air_temperature_k"] = value
        bad["meta"]["grid"]["temperatures_k"] = [278.0, value]
        path.with_suffix(".json").write_text(json.dumps(bad))
        code, _, err = run(capsys, "check", path.with_suffix(".json"))
        assert code == 2 and message in err
    grid = json.loads(table.to_json())
    grid["meta"]["grid"]["requested_temperatures_k"] = [278.0, 293.0, 308.0]
    path.with_suffix(".json").write_text(json.dumps(grid))
    code, out, _ = run(capsys, "check", path.with_suffix(".json"))
    assert code == 1 and "meta.grid's requested and inserted air temperatures [278.0, 293.0, 308.0]" in out


def test_an_input_error_of_the_table_is_not_blamed_on_every_step(capsys, launcher, tmp_path):
    table = json.loads(build_table(launcher, depths_m=[10.0, 20.0], refine=False).to_json())
    table["rows"][0]["depth_m"] = -20.0
    table["rows"][0]["pressure_bar"] = 1.01325 - 1025 * 9.80665 * 20.0 / 1e5
    path = tmp_path / "t.json"
    path.write_text(json.dumps(table))
    code, _, err = run(capsys, "check", path)
    assert code == 2 and "--every-step" not in err


def test_a_corner_that_does_not_exit_is_strict_json():
    """A robust point whose worst corner does not leave the tube has an infinite worst overload: the
    JSON report (strict: ``allow_nan=False``, as ``check --json`` writes it) carries it as ``"inf"``,
    the string the check record uses too."""
    import math

    from tpk_opt.gate.check import CheckPoint, CheckReport
    pt = CheckPoint("row", 240.0, 25.1, 1829, 433.8, 1.18, 39.97, worst_overload_g=math.inf,
                    violations=["robust: the vehicle does not leave the tube at 1829 steps"])
    report = CheckReport([pt], [], 40.0, 12.0, 0.1, robust=True)
    text = json.dumps(report.to_dict(), allow_nan=False)
    assert json.loads(text)["points"][0]["worst_overload_g"] == "inf"
