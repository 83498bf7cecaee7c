"""A table's rows are numbers whatever its file format (issue 45, typed data where it crosses rooms):
the same table read from CSV and from JSON gives equal rows, every figure a ``float`` (``None``
where the row leaves it empty), ``motor_steps`` an ``int`` and ``status`` a :class:`Status`; a cell
that is no number is refused where the file is read, naming the row and the column, in either format."""
import csv
import json

import pytest
from conftest import SHIPPED_TABLE

from tpk_opt.config.tablefile import ALL_COLUMNS, read_table
from tpk_opt.core.errors import TableError
from tpk_opt.core.status import Status

#: A small table with what the shipped one lacks: a 2-D column, the robust columns, rows without an
#: exit (empty figures) and a row the optimiser failed (no peaks). ``read_table`` types cells; it
#: does not validate a table against a launcher (that is ``validate``'s), so the figures are free.
SMALL = """# a table that only its reading sees
depth_m,pressure_bar,air_temperature_k,area_mm2,angle_deg,motor_steps,exit_speed_mps,peak_overload_g,\
peak_pressure_bar,exit_time_s,status,optimal_area_mm2,worst_overload_g,speed_min_mps,speed_max_mps
1.5,1.16,283.1,12.5,30.0,2748,18.9,33.1,7.29,0.0976,ok,12.4,35.5,18.7,19.1
1.5,1.16,293.1,3.0,80.0,0,,40.2,5.1,,no-exit,,,,
2,1.21,283.1,3.0,80.0,5333,,,,,solver-failed,,,,
2,1.21,293.1,7.25,60.5,4000,17.25,60.0,9.5,0.11,robust-limited,7.3,69.9,17.0,17.5
"""


def _json_of(csv_text):
    """The JSON file of a CSV table, written by hand: the cells as JSON numbers, ``null`` where empty,
    the status as its word, the ``# meta:`` line as ``meta``."""
    meta = {}
    lines = []
    for ln in csv_text.splitlines():
        if ln.startswith("# meta:"):
            meta = json.loads(ln[len("# meta:"):])
        elif ln.strip() and not ln.startswith("#"):
            lines.append(ln)
    rows = []
    for raw in csv.DictReader(lines):
        row = {}
        for key, cell in raw.items():
            if key == "status":
                row[key] = cell
            elif cell == "":
                row[key] = None
            else:
                row[key] = int(cell) if key == "motor_steps" else float(cell)
        rows.append(row)
    return json.dumps({"meta": meta, "rows": rows}, indent=1)


def _both(tmp_path, csv_text, name="t"):
    (tmp_path / f"{name}.csv").write_text(csv_text)
    (tmp_path / f"{name}.json").write_text(_json_of(csv_text))
    return read_table(tmp_path / f"{name}.csv"), read_table(tmp_path / f"{name}.json")


def _assert_typed(rows):
    for row in rows:
        assert type(row["status"]) is Status, row
        assert type(row["motor_steps"]) is int, row
        for key in ALL_COLUMNS:
            if key not in ("status", "motor_steps") and key in row:
                assert row[key] is None or type(row[key]) is float, (key, row[key])


@pytest.mark.parametrize("source", ["shipped", "small"])
def test_csv_and_json_give_the_same_numeric_rows(tmp_path, source):
    text = SHIPPED_TABLE.read_text() if source == "shipped" else SMALL
    from_csv, from_json = _both(tmp_path, text)
    assert from_csv.rows == from_json.rows and len(from_csv.rows) >= 4
    assert from_csv.meta == from_json.meta and from_csv.columns == from_json.columns
    _assert_typed(from_csv.rows)
    _assert_typed(from_json.rows)


def test_the_rows_hold_the_cells_values(tmp_path):
    rows = _both(tmp_path, SMALL)[0].rows
    assert rows[0]["depth_m"] == 1.5 and rows[0]["motor_steps"] == 2748 and rows[0]["status"] == Status.OK
    assert rows[1]["exit_speed_mps"] is None and rows[1]["peak_overload_g"] == 40.2
    assert rows[2]["depth_m"] == 2.0 and rows[2]["peak_overload_g"] is None
    assert rows[2]["status"] == Status.SOLVER_FAILED and rows[3]["speed_max_mps"] == 17.5


def test_a_whole_float_of_steps_is_an_int_in_json(tmp_path):
    data = json.loads(_json_of(SMALL))
    data["rows"][0]["motor_steps"] = 2748.0
    (tmp_path / "f.json").write_text(json.dumps(data))
    row = read_table(tmp_path / "f.json").rows[0]
    assert row["motor_steps"] == 2748 and type(row["motor_steps"]) is int


def test_written_and_read_again_in_the_other_format_the_rows_stay(tmp_path):
    table = read_table(SHIPPED_TABLE)
    table.write(tmp_path / "again.json")
    assert read_table(tmp_path / "again.json").rows == table.rows
    table.write(tmp_path / "again.csv")
    assert (tmp_path / "again.csv").read_text() == SHIPPED_TABLE.read_text()


@pytest.mark.parametrize("column, cell, json_cell, fragment", [
    ("exit_speed_mps", "fast", "fast", "row 2: exit_speed_mps = 'fast' is not a number"),
    ("peak_overload_g", "nan", "nan", "row 2: peak_overload_g = 'nan' is not finite"),
    ("depth_m", "1e999", "1e999", "row 2: depth_m = '1e999' is not finite"),
    ("motor_steps", "12.5", 12.5, "row 2: motor_steps = 12.5 is not a whole number"),
    ("status", "great", "great", "row 2: status 'great' is not one of ok, "),
    ("area_mm2", "true", True, "row 2: area_mm2 = "),
])
def test_a_cell_that_is_no_number_is_refused_in_either_format(tmp_path, column, cell, json_cell, fragment):
    lines = SMALL.splitlines()
    header = lines[1].split(",")
    cells = lines[3].split(",")
    cells[header.index(column)] = cell
    bad = "\n".join(lines[:3] + [",".join(cells)] + lines[4:]) + "\n"
    (tmp_path / "bad.csv").write_text(bad)
    data = json.loads(_json_of(SMALL))
    data["rows"][1][column] = json_cell
    (tmp_path / "bad.json").write_text(json.dumps(data))
    for name in ("bad.csv", "bad.json"):
        with pytest.raises(TableError) as exc:
            read_table(tmp_path / name)
        assert fragment in str(exc.value) and str(exc.value).startswith(str(tmp_path / name)), str(exc.value)
