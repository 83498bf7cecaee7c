"""The firmware export: a C99 header whose integer interpolation is exactly the table's rule."""
import json
import shutil

import pytest
from conftest import SHIPPED_TABLE
from conftest import run_cli as run

from tpk_opt import build_table
from tpk_opt.config.tablefile import carrier_steps
from tpk_opt.deliverables import firmware

#: The module's checks share their launches (tests/conftest.py's shared_launches).
pytestmark = pytest.mark.usefixtures("shared_launches")

HAS_CC = shutil.which("cc") is not None or shutil.which("gcc") is not None


def test_integer_rule_is_the_tables_rule_on_integer_rows():
    # rows in millimetres: the integer formula equals floor(s_a + (s_b - s_a) t + 1/2) exactly,
    # including the ties at .5 (rounded up, also when the steps fall with depth)
    depths, steps = [0, 2, 1000, 2_000_000_000], [10, 11, 0, 5000]
    for d in list(range(0, 1001)) + [1_000_000_000, 1_999_999_999, 2_000_000_000]:
        i = next(k for k in range(1, 4) if d <= depths[k])
        expected = carrier_steps(float(d), depths[i - 1], steps[i - 1], depths[i], steps[i])
        if abs(steps[i] - steps[i - 1]) * (d - depths[i - 1]) < 2 ** 52:  # where floats are exact
            assert firmware.motor_steps(d, depths, steps) == expected, d
    assert firmware.motor_steps(1, depths, steps) == 11  # 10.5 rounds up
    assert firmware.motor_steps(501, depths, steps) == 6  # 11 - 11 * 499/998 = 5.5 rounds up to 6
    assert firmware.motor_steps(-1, depths, steps) == firmware.TOO_SHALLOW
    assert firmware.motor_steps(2_000_000_001, depths, steps) == firmware.TOO_DEEP


@pytest.mark.skipif(not HAS_CC, reason="no C compiler on this machine")
def test_self_test_of_a_hand_made_table_with_ties_and_large_depths():
    # ties at .5 both ways, a span of nearly 2^31 mm (products beyond 32 bits), the int32 extremes
    depths, steps = [-5, 0, 2, 1000, 2_000_000, 2_147_483_000], [0, 3, 4, 5334, 1, 5334]
    meta = {"limits": {"target_speed_mps": 18.9, "max_overload_g": 70.0}, "motor": {"deg_per_step": 0.01125}}
    header = firmware.c_header(meta, depths, steps)
    probes = list(range(-10, 2100)) + [1_999_999, 2_000_000, 2_000_001, 1_073_741_500, 1_073_741_501,
                                       2_147_482_999, 2_147_483_000, 2_147_483_001, 2_147_483_647, -2_147_483_648]
    ok, message = firmware.self_test(header, depths, steps, probe_mm=probes)
    assert ok is True, message
    assert firmware.motor_steps(-2_147_483_648, depths, steps) == firmware.TOO_SHALLOW
    assert firmware.motor_steps(2_147_483_647, depths, steps) == firmware.TOO_DEEP


@pytest.mark.skipif(not HAS_CC, reason="no C compiler on this machine")
def test_cli_self_test_passes_on_the_default_table(capsys, tmp_path):
    out = tmp_path / "tpk_valve_table.h"
    code, stdout, err = run(capsys, "export", SHIPPED_TABLE, "-o", out, "--self-test")
    assert code == 0, stdout + err
    assert "self-test passed" in stdout and "agree with tpk_opt's rule" in stdout
    text = out.read_text()
    assert "int32_t tpk_motor_steps(int32_t depth_mm)" in text and "#define TPK_TOO_DEEP (-2)" in text
    assert "malloc" not in text and "double" not in text and "float" not in text


@pytest.mark.skipif(not HAS_CC, reason="no C compiler on this machine")
def test_self_test_passes_on_an_89_row_table(launcher):
    """The header of a fine table (the export's own functions; the CLI's export, which runs the gate
    first, is test_cli_self_test_passes_on_the_default_table's)."""
    from tpk_opt.config.tablefile import validate

    table = build_table(launcher, depths_m=[10.0 + k for k in range(89)])
    depths, steps = firmware.integer_rows(validate(table, launcher))
    header = firmware.c_header(table.meta, depths, steps, limits=firmware.pinned_limits(launcher))
    ok, message = firmware.self_test(header, depths, steps)
    assert ok is True and "self-test passed" in message, message
    rows = [ln for ln in header.splitlines() if ln.startswith("#define TPK_TABLE_ROWS")]
    assert int(rows[0].split()[-1]) >= 89


def test_json_export_is_versioned_and_integer(capsys, tmp_path):
    out = tmp_path / "t.json"
    assert run(capsys, "export", SHIPPED_TABLE, "--format", "json", "-o", out)[0] == 0
    data = json.loads(out.read_text())
    assert data["format"] == "tpk_opt-firmware-table" and data["format_version"] == 2
    assert all(isinstance(v, int) for v in data["depth_mm"] + data["motor_steps"])
    assert data["depth_mm"] == sorted(data["depth_mm"]) and len(data["config_sha256"]) == 64


def test_a_broken_header_fails_the_self_test():
    depths, steps = [0, 1000], [0, 100]
    header = firmware.c_header({}, depths, steps).replace("+ span;", "+ 0;")  # truncation, not rounding
    ok, message = firmware.self_test(header, depths, steps)
    if ok is None:
        pytest.skip(message)
    assert ok is False and "differ" in message


@pytest.mark.slow  # CI's budget: the default suite runs in 2 minutes
def test_a_2d_table_goes_from_table_to_check_export_and_report(capsys, tmp_path):
    """The chain a user runs: a depth x temperature table, its check, the C header with its
    self-test, the JSON grid and the report (with the heat map)."""
    import json

    path = tmp_path / "t2.csv"
    assert run(capsys, "table", "--depths", "10:30:10", "--temperatures", "278:308:15", "-o", path)[0] == 0
    assert run(capsys, "check", path)[0] == 0
    code, out, err = run(capsys, "export", path, "--format", "c", "-o", tmp_path / "t2.h", "--self-test")
    assert code == 0 and ("self-test passed" in out or "self-test skipped" in out), out + err
    header = (tmp_path / "t2.h").read_text()
    assert "int32_t tpk_motor_steps_2d(int32_t depth_mm, int32_t air_temperature_dk)" in header
    code, out, _ = run(capsys, "export", path, "--format", "json")
    grid = json.loads(out)
    assert (grid["depth_mm"], grid["air_temperature_dk"]) == ([10000, 20000, 30000], [2780, 2930, 3080])
    code, _, _ = run(capsys, "report", path, "-o", tmp_path / "t2.html")
    assert code == 0 and "Motor steps over depth and air temperature" in (tmp_path / "t2.html").read_text()


def test_a_table_that_assumes_another_interpolation_is_not_exported(capsys, launcher, tmp_path):
    """The header applies the rule the gate certifies; a table whose meta says the carrier does
    something else cannot be given that header (it was a warning and a header)."""
    import json

    data = json.loads(build_table(launcher, pressures_bar=[5.0, 6.0], refine=False).to_json())
    data["meta"]["interpolation"] = "nearest row"
    path = tmp_path / "t.json"
    path.write_text(json.dumps(data))
    code, _, err = run(capsys, "export", path, "-o", tmp_path / "t.h")
    assert code == 2 and "meta.interpolation: the table assumes 'nearest row'" in err
    assert not (tmp_path / "t.h").exists()
