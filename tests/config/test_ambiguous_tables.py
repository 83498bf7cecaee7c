"""Ambiguous and degenerate tables and configurations (issue 42): refused in one line, or handled.

- Two rows in the same whole millimetre, or two columns of a 2-D table in the same tenth of a
  kelvin, are the same carrier input twice: the carrier cannot tell them apart. They are refused by
  the table's validation (exit 2, one line naming both rows), never a traceback.
- A 2-D table of one column (the builder writes one for a single air temperature) is the 1-D case
  at that temperature: ``check --every-step`` certifies every step count along its column.
- A measured valve characteristic must open to ``valve_area_max_mm2``: checked once, where the
  configuration is read, with the tolerance every later check uses.
"""
import json

import pytest
from conftest import SHIPPED_TABLE, edit_csv
from conftest import run_cli as run

from tpk_opt import Launcher
from tpk_opt.config.environment import depth_to_pressure_bar
from tpk_opt.config.tablefile import depth_mm, read_table, validate
from tpk_opt.config.valve import OPEN_AREA_RTOL, valve_of
from tpk_opt.core.errors import ConfigError, TableError
from tpk_opt.gate.steps import step_depths
from tpk_opt.tables.table import build_table


def _one_line_error(code, out, err, *fragments):
    lines = err.strip().splitlines()
    assert code == 2 and out == "" and len(lines) == 1, (code, out, err)
    assert lines[0].startswith("tpk-opt: error: ") and "Traceback" not in err
    for fragment in fragments:
        assert fragment in lines[0], lines[0]
    return lines[0]


def _nudged(value, by):
    """A value a hair away (``by``) that the table writes distinctly (``repr``)."""
    return repr(float(value) + by)


def test_two_rows_in_the_same_millimetre_are_refused(capsys, tmp_path):
    def twin(header, rows):  # the first row again, 0.4 micrometre deeper: the same whole millimetre
        d, p = header.index("depth_m"), header.index("pressure_bar")
        row = list(rows[0])
        row[d] = _nudged(rows[0][d], 4e-10)
        row[p] = repr(float(depth_to_pressure_bar(float(row[d]))))
        return header, [rows[0], row] + rows[1:]

    table = edit_csv(SHIPPED_TABLE, tmp_path / "t.csv", twin)
    with pytest.raises(TableError, match="row 2: depth_m"):
        validate(read_table(table), Launcher.default())
    line = _one_line_error(*run(capsys, "check", table), "row 2: depth_m", "(row 1)", "whole millimetres")
    assert f"({depth_mm(float(read_table(table).rows[0]['depth_m']))} mm)" in line


@pytest.fixture(scope="module")
def two_by_two():
    """A 2-D table: 4 and 5 bar at 288 and 298 K, not refined."""
    return build_table(Launcher.default(), pressures_bar=[4.0, 5.0], temperatures_k=[288.0, 298.0], refine=False)


def test_two_depths_of_a_2d_table_in_the_same_millimetre_are_refused(capsys, tmp_path, two_by_two):
    src = tmp_path / "src.csv"
    two_by_two.write(src)
    first, second = two_by_two.rows[0]["depth_m"], two_by_two.rows[2]["depth_m"]

    def twin(header, rows):  # the second depth moved to the first's millimetre
        d, p = header.index("depth_m"), header.index("pressure_bar")
        for row in rows:
            if float(row[d]) == second:
                row[d], row[p] = _nudged(first, 1e-13), rows[0][p]
        return header, rows

    table = edit_csv(src, tmp_path / "t.csv", twin)
    _one_line_error(*run(capsys, "check", table), "row 3: depth_m", "(row 2)", "whole millimetres")


def test_two_columns_in_the_same_tenth_of_a_kelvin_are_refused(capsys, tmp_path, two_by_two):
    src = tmp_path / "src.csv"
    two_by_two.write(src)

    def twin(header, rows):  # the 298 K column moved into the 288 K column's tenth of a kelvin
        t = header.index("air_temperature_k")
        for row in rows:
            if float(row[t]) == 298.0:
                row[t] = _nudged(288.0, 1e-8)
        return header, rows

    table = edit_csv(src, tmp_path / "t.csv", twin)
    for argv in (["check", table], ["check", table, "--every-step"]):
        _one_line_error(*run(capsys, *argv), "row 2: air_temperature_k", "(row 1)", "whole tenths of a kelvin",
                        "(2880 dK)")


def test_a_one_column_2d_table_is_certified_at_every_step_along_its_column(capsys, tmp_path):
    la = Launcher.default()
    table = build_table(la, depths_m=[30.0, 31.0], temperatures_k=[288.0], refine=False)
    path = tmp_path / "t.csv"
    table.write(path)
    code, out, err = run(capsys, "check", path, "--every-step", "--json", "-q")
    assert code == 0, err
    report = json.loads(out)
    rows = validate(read_table(path), la)
    judged = {(p["kind"], round(p["depth_m"] * 1000), p["motor_steps"]) for p in report["points"]}
    runs = step_depths(rows[0], rows[1])
    assert len(runs) > 2  # the rows' steps differ: several counts between them
    for k, lo, hi in runs:  # every count the carrier applies, at both ends of its run
        assert ("step-shallow", lo, k) in judged and (hi == lo or ("step-deep", hi, k) in judged), k
    assert {p["air_temperature_k"] for p in report["points"]} == {288.0} and report["passed"]


def _measured(path, launcher, scale):
    """The geometric characteristic sampled every 2 deg, its areas times ``scale``."""
    valve = valve_of(launcher)
    angles = list(range(0, 61, 2))
    areas = [float(valve.area_mm2(a)) * scale for a in angles]
    areas[0], areas[-1] = launcher.valve_area_max_mm2 * scale, 0.0
    path.write_text("angle_deg,area_mm2\n" + "".join(f"{a},{v!r}\n" for a, v in zip(angles, areas)))
    return path


def test_a_characteristic_opening_past_the_configured_area_is_refused_where_the_configuration_is_read(
        capsys, tmp_path):
    la = Launcher.default()
    _measured(tmp_path / "valve.csv", la, 1.0009)  # 0.09 % above valve_area_max_mm2
    config = tmp_path / "launcher.toml"
    config.write_text('[valve]\ncharacteristic = "valve.csv"\n')
    with pytest.raises(ConfigError, match="valve_area_max_mm2"):
        Launcher.from_toml(config)
    for argv in (["simulate", "--pressure", "5"], ["table", "--pressures", "11:11:1", "--no-refine", "-o",
                                                      tmp_path / "t.csv"]):
        _one_line_error(*run(capsys, *argv, "--config", config), "valve.characteristic", "valve_area_max_mm2")
    assert not (tmp_path / "t.csv").exists()


@pytest.mark.parametrize("side", [-1, 1])
def test_a_characteristic_within_the_tolerance_is_usable_fully_open(capsys, tmp_path, side):
    """What the configuration accepts, every later check accepts: the fully open valve simulates."""
    la = Launcher.default()
    _measured(tmp_path / "valve.csv", la, 1 + side * 0.5 * OPEN_AREA_RTOL)
    config = tmp_path / "launcher.toml"
    config.write_text('[valve]\ncharacteristic = "valve.csv"\n')
    code, out, err = run(capsys, "simulate", "--pressure", "11", "--angle-deg", "0", "--json", "--config", config)
    assert code == 0, err
    assert json.loads(out)["status"] == "ok"
