"""The shipped tables/default.csv is what `tpk-opt table` makes today (a stale table fails)."""
import math

import pytest
from conftest import SHIPPED_TABLE as SHIPPED

from tpk_opt import build_table, read_table

NUMERIC = ("depth_m", "pressure_bar", "area_mm2", "angle_deg", "exit_speed_mps", "peak_overload_g",
           "peak_pressure_bar", "exit_time_s", "optimal_area_mm2")


def differences(old, new):
    """Every difference that matters between two tables (rows equal to 1e-6 relative)."""
    for key in ("config", "limits", "valve", "format_version"):
        if old.meta.get(key) != new.meta.get(key):
            yield f"meta.{key} differs"
    for key in ("requested_depths_m", "inserted_depths_m"):
        a, b = old.meta.get("grid", {}).get(key, []), new.meta["grid"][key]
        if len(a) != len(b) or not all(math.isclose(x, y, rel_tol=1e-9) for x, y in zip(a, b)):
            yield f"meta.grid.{key}: {a} committed, {b} generated"
    if len(old.rows) != len(new.rows):
        yield f"{len(old.rows)} rows committed, {len(new.rows)} generated"
        return
    for i, (a, b) in enumerate(zip(old.rows, new.rows), 1):
        for key in ("motor_steps", "status"):
            if str(a[key]) != str(b[key]):
                yield f"row {i}: {key} {a[key]} committed, {b[key]} generated"
        for key in NUMERIC:
            x, y = a[key], b[key]
            if (x in ("", None)) != (y in ("", None)):
                yield f"row {i}: {key} {x!r} committed, {y!r} generated"
            elif x not in ("", None) and not math.isclose(float(x), float(y), rel_tol=1e-6, abs_tol=1e-12):
                yield f"row {i}: {key} {x} committed, {y} generated"


def test_shipped_table_is_not_stale(launcher):
    diffs = list(differences(read_table(SHIPPED), build_table(launcher, grid={"pressures_bar": "2:11:1"})))
    assert not diffs, "regenerate it: tpk-opt table -o tables/default.csv\n" + "\n".join(diffs)


@pytest.mark.parametrize("change", ["row", "grid"])
def test_the_staleness_check_sees_changes(launcher, change):
    fresh = build_table(launcher, grid={"pressures_bar": "2:11:1"})
    old = read_table(SHIPPED)
    if change == "row":
        old.rows[3]["motor_steps"] = str(int(old.rows[3]["motor_steps"]) + 1)
    else:
        old.meta["grid"]["inserted_depths_m"] = []
    assert list(differences(old, fresh))
