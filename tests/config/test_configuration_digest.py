"""One configuration digest (issue 45): the C header, the JSON export, the design-review report and the
check record state the same digest for the same table and configuration.

The report and the check record hashed ``launcher.to_dict()``, the header and the JSON export the
table's ``meta.config``, which leaves out the keys added after tables were first written at the value
their absence means (the valve's opening time, the holdback's release force): for the shipped table
and the embedded defaults the report said ``0b779d...`` and the header ``c9b507...``. Both now hash
:func:`tpk_opt.config.digest.configuration_record`, what the table records.
"""
import json
import re

import pytest
from conftest import SHIPPED_TABLE

from tpk_opt.config.digest import config_digest, configuration_record, launcher_digest, valve_points_sha256
from tpk_opt.config.params import Launcher
from tpk_opt.config.tablefile import Table, read_table, table_meta, validate

#: The shipped table's digest against the embedded defaults (what its header has always stated).
SHIPPED_DIGEST = "c9b507860235bcc50b8832459015e051dc2fe7a68a17f4d57f7cb4e5b5830367"


def _header_digest(text):
    return re.search(r"Configuration digest \(SHA-256 of meta\.config and meta\.valve\): ([0-9a-f]{64})", text)[1]


def _report_digest(text):
    return re.search(r"configuration digest \(SHA-256\)</th><td>([0-9a-f]{64})<", text)[1]


def test_the_header_the_json_the_report_and_the_check_record_state_one_digest(monkeypatch, tmp_path):
    from tpk_opt.deliverables import firmware, report
    from tpk_opt.gate.check import CheckReport
    from tpk_opt.gate.record import file_sha256, make_record

    la, table = Launcher.default(), read_table(SHIPPED_TABLE)
    rows = firmware.integer_rows(validate(table, la))
    limits = firmware.pinned_limits(la)
    header = firmware.c_header(table.meta, *rows, limits=limits)
    exported = json.loads(firmware.json_export(table.meta, *rows, limits=limits))
    check = CheckReport([], [], la.max_overload_g, la.target_speed_mps, 0.1)  # the verdict is not what is tested
    record = make_record(check, SHIPPED_TABLE, file_sha256(SHIPPED_TABLE), la, "the embedded defaults")
    monkeypatch.setattr(report, "_figures", lambda *args: [])  # the figures are not what is tested
    html = report.report_html(table, la, check, "the embedded defaults", str(SHIPPED_TABLE))
    stated = {"header": _header_digest(header), "json": exported["config_sha256"],
              "report": _report_digest(html), "record": record["configuration"]["sha256"]}
    assert stated == dict.fromkeys(stated, SHIPPED_DIGEST)


def test_the_2d_header_and_json_state_the_configurations_digest():
    from tpk_opt.deliverables.firmware_2d import c_header_2d, json_export_2d

    la = Launcher.default()
    meta = table_meta(la)
    grid = ([10_000, 20_000], [2780, 3080], [[100, 110], [90, 95]])
    assert _header_digest(c_header_2d(meta, *grid)) == json.loads(json_export_2d(meta, *grid))["config_sha256"] \
        == launcher_digest(la)


@pytest.fixture
def measured(tmp_path):
    csv = tmp_path / "valve.csv"
    csv.write_text("angle_deg,area_mm2\n0,46.9351\n30,20\n60,0\n")
    cfg = tmp_path / "measured.toml"
    cfg.write_text('[valve]\ncharacteristic = "valve.csv"\n')
    return Launcher.from_toml(cfg)


@pytest.mark.parametrize("change", [{}, {"opening_time_s": 0.004}, {"release_force_n": 500.0},
                                    {"opening_time_s": 0.004, "tolerance_opening_time_s": 0.001},
                                    {"vehicle_mass_kg": 20.5}])
def test_a_launchers_digest_is_that_of_the_metadata_of_a_table_built_with_it(change):
    la = Launcher.default().replace(**change)
    meta = table_meta(la)
    assert launcher_digest(la) == config_digest(meta)
    # through the files as written: the CSV's '# meta:' line and the JSON
    back = Table(json.loads(Table(meta, []).to_json())["meta"], [])
    assert config_digest(back.meta) == launcher_digest(la)
    line = next(ln for ln in Table(meta, [{"depth_m": 1.0}]).to_csv().splitlines() if ln.startswith("# meta:"))
    assert config_digest(json.loads(line[len("# meta:"):])) == launcher_digest(la)


def test_the_digest_leaves_out_only_what_the_table_leaves_out():
    default = Launcher.default()
    assert "opening_time_s" in default.to_dict()["valve"]  # the configuration has the key ...
    assert "opening_time_s" not in configuration_record(default)["config"]["valve"]  # ... its table does not
    assert launcher_digest(default.replace(opening_time_s=0.0)) == launcher_digest(default)
    assert len({launcher_digest(default.replace(**c)) for c in ({}, {"opening_time_s": 0.004},
                                                                {"release_force_n": 500.0})}) == 3


def test_a_measured_valve_is_digested_by_its_points_in_one_place(measured):
    from tpk_opt.gate.pinned_config import table_launcher

    record = configuration_record(measured)
    points = {k: record["valve"][k] for k in ("angles_deg", "areas_mm2")}
    assert record["valve"]["sha256"] == valve_points_sha256(points)
    meta = json.loads(Table(table_meta(measured, {"requested_depths_m": [], "inserted_depths_m": []}), []).to_json())[
        "meta"]  # as a table file holds it
    assert config_digest(meta) == launcher_digest(measured)
    rebuilt = table_launcher(Table(meta, []))  # the gate's --trust-table-config reads the same points back
    assert configuration_record(rebuilt)["valve"] == record["valve"]
    tampered = {**meta, "valve": {**meta["valve"], "areas_mm2": [46.9351, 21.0, 0.0]}}
    with pytest.raises(Exception, match="does not match its SHA-256"):
        table_launcher(Table(tampered, []))


@pytest.mark.slow  # about 4 s: the gate's complete check of the shipped table and the report's figures
def test_the_commands_state_one_digest(capsys, tmp_path):
    from conftest import run_cli as run

    record, header, exported, html = (tmp_path / n for n in ("check.json", "t.h", "t.json", "r.html"))
    code, out, _ = run(capsys, "check", SHIPPED_TABLE, "--record", record, "--json", "-q")
    assert code == 0
    for argv in (["export", SHIPPED_TABLE, "-o", header], ["export", SHIPPED_TABLE, "--format", "json", "-o", exported],
                 ["report", SHIPPED_TABLE, "-o", html]):
        assert run(capsys, *argv, "--check-record", record, "-q")[0] == 0
    stated = {_header_digest(header.read_text()), json.loads(exported.read_text())["config_sha256"],
              _report_digest(html.read_text()), json.loads(record.read_text())["configuration"]["sha256"],
              json.loads(out)["configuration_sha256"]}
    assert stated == {SHIPPED_DIGEST}
