"""The record of a check's verdict (tpk_opt.gate.record): what it holds, that it reads back as the
report it records, when it matches the check export and report would run, and what is not a record.

One complete check of the shipped table (about 1 s) makes the record the tests edit; an edited
record is sealed again (its record_sha256) where the test is about the rule, not the seal."""
import copy
import json

import pytest
from conftest import SHIPPED_TABLE

from tpk_opt.config.params import Launcher
from tpk_opt.config.tablefile import read_table
from tpk_opt.core.errors import InputError, TableError
from tpk_opt.gate import record as rec
from tpk_opt.gate.check import check_table

pytestmark = pytest.mark.usefixtures("shared_launches")


@pytest.fixture(scope="module")
def checked(launcher):
    """``(table, sha256, report, record)`` of the complete check of the shipped table."""
    table, sha = rec.read_digested(SHIPPED_TABLE, lambda: read_table(SHIPPED_TABLE))
    report = check_table(table, launcher)
    return table, sha, report, rec.make_record(report, SHIPPED_TABLE, sha, launcher, "the embedded defaults")


def _sealed(record, **changes):
    """A copy of ``record`` with ``changes`` (``"options.mode": "midpoints"``) and its digest made again."""
    out = copy.deepcopy(record)
    for path, value in changes.items():
        *heads, last = path.split(".")
        target = out
        for head in heads:
            target = target[head]
        target[last] = value
    out["record_sha256"] = rec._content_sha256(out)
    return out


def _written(tmp_path, record, name="r.json"):
    path = tmp_path / name
    path.write_text(rec.record_text(record) if isinstance(record, dict) else record)
    return path


def test_a_record_reads_back_as_the_report_it_records(checked, tmp_path):
    table, sha, report, record = checked
    assert record["verdict"] == "PASS" and record["n_points"] == len(report.points) == 41
    assert record["table"]["sha256"] == sha == rec.file_sha256(SHIPPED_TABLE)
    assert record["options"] == {"mode": "complete", "robust": False, "max_overload_g": 70.0, "speed_tol_mps": 0.1,
                                 "trusted_table_config": False}
    again = rec.read_record(_written(tmp_path, record))
    assert again == record
    back = rec.report_of(again)
    assert back.passed and back.judged_what() == report.judged_what()
    def said(pairs):
        return [(p and (p.kind, p.depth_m), line) for p, line in pairs]

    assert said(back.shown_notes()) == said(report.shown_notes()) and back.violations() == report.violations() == []
    kept = [{k: v for k, v in p.to_dict().items() if k not in ("best_setting", "bounds")} for p in report.points]
    assert [{k: v for k, v in p.to_dict().items() if k not in ("best_setting", "bounds")}
            for p in back.points] == kept
    assert rec.mismatch(again, table, sha, Launcher.default()) is None


def test_a_corner_that_does_not_exit_survives_the_record(checked, tmp_path):
    """A robust point whose worst corner does not exit has an infinite worst overload: JSON has no
    infinity, the record writes it as a string and reads it back."""
    *_, report, record = checked
    report = copy.deepcopy(report)
    report.points[0].worst_overload_g = float("inf")
    report.points[0].violations.append("robust: the vehicle does not leave the tube")
    made = rec.make_record(report, SHIPPED_TABLE, record["table"]["sha256"], Launcher.default(), "x")
    back = rec.report_of(rec.read_record(_written(tmp_path, made)))
    assert back.points[0].worst_overload_g == float("inf") and not back.passed and made["verdict"] == "FAIL"


@pytest.mark.parametrize("changes, field", [
    ({"versions.tpk_opt": "0.1.0"}, "tool version: tpk_opt: the record's '0.1.0'"),
    ({"versions.casadi": "3.6.0"}, "CasADi version"),
    ({"table.sha256": "0" * 64}, "table SHA-256: the record's 000000000000..."),
    ({"configuration.sha256": "1" * 64}, "configuration digest"),
    ({"configuration.valve_characteristic_sha256": "2" * 64}, "valve characteristic file SHA-256"),
    ({"options.mode": "midpoints"}, "mode: the record's check is --midpoints"),
    ({"options.mode": "every-step", "verdict": "FAIL", "problems": ["x"], "n_violations": 1},
     "mode: the record's FAIL is of --every-step"),
    ({"options.robust": True}, "robust: the record's True, here False"),
    ({"options.max_overload_g": 71.0}, "max overload [g]: the record's 71.0, here 70.0"),
    ({"options.max_overload_g": 69.0}, "max overload [g]: the record's 69.0, here 70.0"),
    ({"options.speed_tol_mps": 0.05}, "speed tolerance [m/s]: the record's 0.05, here 0.1"),
    ({"format_version": 2}, "format_version: the record's 2, this tpk_opt reads 1"),
])
def test_a_record_matches_only_the_check_export_and_report_run(checked, launcher, changes, field):
    table, sha, _, record = checked
    assert rec.mismatch(_sealed(record, **changes), table, sha, launcher).startswith(field)


def test_a_stricter_record_that_passes_matches_and_one_of_the_robust_check_where_it_is_asked(checked, launcher):
    """A PASS of --every-step judged the complete check's points and more; ``report --robust`` needs a
    robust record and takes one."""
    table, sha, _, record = checked
    assert rec.mismatch(_sealed(record, **{"options.mode": "every-step"}), table, sha, launcher) is None
    robust = _sealed(record, **{"options.robust": True})
    assert rec.mismatch(robust, table, sha, launcher, robust=True) is None
    assert rec.mismatch(record, table, sha, launcher, robust=True).startswith("robust: the record's False")


def test_a_table_that_claims_robustness_needs_a_robust_record(checked, launcher):
    """The gate is robust by itself for a table that claims robustness: so must the record be."""
    from tpk_opt.config.tablefile import Table

    table, sha, _, record = checked
    claims = Table({**table.meta, "robust": True}, table.rows)
    assert rec.mismatch(record, claims, sha, launcher).startswith("robust: the record's False, here True")
    assert rec.mismatch(_sealed(record, **{"options.robust": True}), claims, sha, launcher) is None


@pytest.mark.parametrize("mode, complete, every_step", [("midpoints", False, False), ("every-step", True, True)])
def test_the_mode_reads_back_as_the_reports_flags(checked, mode, complete, every_step):
    back = rec.report_of(_sealed(checked[3], **{"options.mode": mode}))
    assert (back.complete, back.every_step) == (complete, every_step) and rec.mode_of(back) == mode


def test_the_digests_are_of_the_bytes_and_of_every_configuration_value(checked, launcher, tmp_path):
    table, sha, _, record = checked
    copied = tmp_path / "copy.csv"
    copied.write_bytes(SHIPPED_TABLE.read_bytes())
    assert rec.file_sha256(copied) == sha  # a copy is the same table
    copied.write_bytes(SHIPPED_TABLE.read_bytes() + b"# reviewed\n")  # the same rows, one comment more
    assert rec.mismatch(record, read_table(copied), rec.file_sha256(copied), launcher).startswith("table SHA-256")
    cfg = tmp_path / "l.toml"
    cfg.write_text("[launcher]\nvehicle_mass_kg = 20.000001\n")
    assert rec.mismatch(record, table, sha, Launcher.from_toml(cfg)).startswith("configuration digest")


def test_a_measured_valve_is_matched_by_its_files_bytes_too(checked, tmp_path):
    """Two characteristic files of the same points at the same path are one configuration digest; the
    record still tells them apart by the file's SHA-256 (a comment line more)."""
    table, sha, report, _ = checked
    csv = tmp_path / "valve.csv"
    csv.write_text("angle_deg,area_mm2\n0,46.9351\n30,20\n60,0\n")
    cfg = tmp_path / "l.toml"
    cfg.write_text('[valve]\ncharacteristic = "valve.csv"\n')
    measured = Launcher.from_toml(cfg)
    record = rec.make_record(report, SHIPPED_TABLE, sha, measured, str(cfg))
    assert record["configuration"]["valve_characteristic_sha256"] == rec.file_sha256(csv)
    csv.write_text("# bench 2\nangle_deg,area_mm2\n0,46.9351\n30,20\n60,0\n")
    again = Launcher.from_toml(cfg)
    assert rec.launcher_digest(again) == record["configuration"]["sha256"]
    assert rec.mismatch(record, table, sha, again).startswith("valve characteristic file SHA-256")


def test_a_table_that_changes_while_it_is_read_is_refused(tmp_path):
    path = tmp_path / "t.csv"
    path.write_bytes(SHIPPED_TABLE.read_bytes())

    def read():
        path.write_bytes(SHIPPED_TABLE.read_bytes() + b"\n")
        return read_table(path)

    with pytest.raises(TableError, match="changed while it was read"):
        rec.read_digested(path, read)


def _hostile(record):
    """Files that are not check records, and the phrase that says why."""
    edited = json.loads(rec.record_text(record))
    edited["options"]["max_overload_g"] = 75.0  # by hand: the seal is not made again
    contradicted = _sealed(record, verdict="FAIL")
    miscounted = _sealed(record, n_points=40)
    bad_point = _sealed(record, points=[["row", "deep", *record["points"][0][2:]]])
    return [("", "not JSON"), ("{", "not JSON"), ("[1, 2]", "not a check record"),
            ('{"kind": "tpk-opt table"}', "not a check record"),
            (json.dumps({"kind": rec.KIND, "format_version": "1"}), "format_version is '1'"),
            (json.dumps({"kind": rec.KIND, "format_version": 1}), "verdict is missing"),
            (json.dumps({**record, "table": "t.csv"}), "table is not an object"),
            (json.dumps(edited), "does not match its record_sha256"),
            (rec.record_text(contradicted), "verdict FAIL and its 0 violation(s) disagree"),
            (rec.record_text(miscounted), "says 40 points"),
            (rec.record_text(bad_point), "points[1] is not a point"),
            ("[" * 100000 + "]" * 100000, "not JSON")]


def test_what_is_not_a_record_is_refused_with_the_reason(checked, tmp_path):
    for i, (text, phrase) in enumerate(_hostile(checked[3])):
        path = _written(tmp_path, text, f"h{i}.json")
        with pytest.raises(InputError, match="^check_record = ") as exc:
            rec.read_record(path)
        assert phrase in str(exc.value), (i, str(exc.value))
    (tmp_path / "bin.json").write_bytes(b"\0\1")
    for path, phrase in ((tmp_path / "missing.json", "cannot read"), (tmp_path, "cannot read"),
                         (tmp_path / "bin.json", "binary")):
        with pytest.raises(InputError, match=phrase):
            rec.read_record(path)


def test_a_record_of_another_format_is_read_and_does_not_match(checked, launcher, tmp_path):
    table, sha, *_ = checked
    later = rec.read_record(_written(tmp_path, json.dumps({"kind": rec.KIND, "format_version": 2, "x": []})))
    assert rec.mismatch(later, table, sha, launcher).startswith("format_version")
