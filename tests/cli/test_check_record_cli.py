"""``check --record`` and ``export`` / ``report --check-record`` (issue 43): a record that matches
exactly what they are given stands for the gate, which is then not run (the gate's entry is made to
raise, and the stderr line says so); any other record lets the gate run; a FAIL record refuses as
the gate would; a file that is not a record is a usage error naming the flag, and nothing is written.
The shipped table checks in about a second; the checks here share their launches."""
import html
import json
import re

import pytest
from conftest import SHIPPED_TABLE, edit_csv
from conftest import run_cli as run

from tpk_opt.gate import check as gate_check
from tpk_opt.gate import record as rec

pytestmark = pytest.mark.usefixtures("shared_launches")


@pytest.fixture(scope="module")
def shipped_record(tmp_path_factory):
    """The record of the shipped table's complete check (written by the CLI)."""
    from contextlib import redirect_stderr, redirect_stdout
    from io import StringIO

    from tpk_opt.cli import main

    path = tmp_path_factory.mktemp("record") / "check.json"
    out = StringIO()
    with redirect_stdout(out), redirect_stderr(StringIO()):
        assert main(["check", str(SHIPPED_TABLE), "--record", str(path), "--json", "-q"]) == 0
    assert json.loads(out.getvalue())["record"] == str(path)
    return path


@pytest.fixture
def gate_calls(monkeypatch):
    """The calls of the gate's entry by export and report (a list that grows by one per run)."""
    calls, original = [], gate_check.check_table

    def counted(*args, **kwargs):
        calls.append(args[0])
        return original(*args, **kwargs)

    monkeypatch.setattr(gate_check, "check_table", counted)
    return calls


def _refused(*args, **kwargs):
    raise AssertionError("the gate ran although the record matches")


@pytest.fixture
def no_gate(monkeypatch):
    monkeypatch.setattr(gate_check, "check_table", _refused)


def test_check_writes_a_record_of_its_verdict(shipped_record):
    record = rec.read_record(shipped_record)
    assert record["verdict"] == "PASS" and record["n_points"] == 41 and record["options"]["mode"] == "complete"
    assert record["table"]["sha256"] == rec.file_sha256(SHIPPED_TABLE)
    assert [p.name for p in shipped_record.parent.iterdir()] == ["check.json"]  # no temporary file left


def test_export_with_a_matching_record_does_not_run_the_gate(capsys, tmp_path, shipped_record, no_gate,
                                                             monkeypatch):
    header = tmp_path / "h.h"
    code, out, err = run(capsys, "export", SHIPPED_TABLE, "--check-record", shipped_record, "-o", header, "-q")
    assert code == 0, err
    line = (f"tpk-opt export: gate verdict from {shipped_record} (PASS, 41 points, complete) matches {SHIPPED_TABLE} "
            "and the configuration: the gate is not run again")
    assert err.splitlines() == [line]
    monkeypatch.undo()  # the gate runs: the same header
    code, _, _ = run(capsys, "export", SHIPPED_TABLE, "-o", tmp_path / "gate.h", "-q")
    assert code == 0 and header.read_text() == (tmp_path / "gate.h").read_text()


def test_report_with_a_matching_record_shows_the_records_verdict(capsys, tmp_path, shipped_record, no_gate):
    out = tmp_path / "r.html"
    code, stdout, err = run(capsys, "report", SHIPPED_TABLE, "--check-record", shipped_record, "-o", out, "-q",
                            "--json")
    assert code == 0, err
    assert "the gate is not run again" in err and json.loads(stdout)["check_record"] == str(shipped_record)
    text = html.unescape(re.sub(r"<[^>]+>", " ", out.read_text()))
    assert "check: PASS" in text and "41 points (rows and the carrier's path at every millimetre)" in text
    assert f"the check record {shipped_record}: tpk-opt check of {SHIPPED_TABLE}" in text


def _record_of(capsys, tmp_path, *flags, name="other.json", table=SHIPPED_TABLE):
    path = tmp_path / name
    code, _, err = run(capsys, "check", table, "--record", path, "-q", *flags)
    assert code in (0, 1) and path.is_file(), err
    return path


@pytest.mark.parametrize("flags, field", [
    (("--midpoints",), "mode: the record's check is --midpoints"),
    (("--max-overload", "71"), "max overload [g]: the record's 71.0, here 70.0"),
    (("--speed-tol", "0.2"), "speed tolerance [m/s]: the record's 0.2, here 0.1"),
])
def test_a_record_of_another_check_lets_the_gate_run(capsys, tmp_path, gate_calls, flags, field):
    record = _record_of(capsys, tmp_path, *flags)
    gate_calls.clear()  # the check's own run
    code, _, err = run(capsys, "export", SHIPPED_TABLE, "--check-record", record, "-o", tmp_path / "h.h", "-q")
    assert code == 0 and len(gate_calls) == 1
    [line] = err.splitlines()
    assert line.startswith(f"tpk-opt export: {record} does not match ({field}") and line.endswith("): the gate runs")


def test_another_table_or_version_lets_the_gate_run_and_an_equal_configuration_does_not(capsys, tmp_path, gate_calls,
                                                                                        shipped_record):
    reviewed = tmp_path / "reviewed.csv"
    reviewed.write_bytes(SHIPPED_TABLE.read_bytes() + b"# reviewed\n")  # one comment more: other bytes
    code, _, err = run(capsys, "export", reviewed, "--check-record", shipped_record, "-o", tmp_path / "h.h", "-q")
    assert code == 0 and len(gate_calls) == 1 and "does not match (table SHA-256" in err
    cfg = tmp_path / "same.toml"
    cfg.write_text("[launcher]\nvehicle_mass_kg = 20.0\n")  # the default's value: the same configuration
    code, _, err = run(capsys, "export", SHIPPED_TABLE, "--config", cfg, "--check-record", shipped_record,
                       "-o", tmp_path / "h.h", "-q")
    assert code == 0 and len(gate_calls) == 1 and "the gate is not run again" in err
    older = json.loads(shipped_record.read_text())
    older["versions"]["tpk_opt"] = "0.1.0"
    older["record_sha256"] = rec._content_sha256(older)
    (tmp_path / "older.json").write_text(rec.record_text(older))
    code, _, err = run(capsys, "export", SHIPPED_TABLE, "--check-record", tmp_path / "older.json", "-q",
                       "-o", tmp_path / "h.h")
    assert code == 0 and len(gate_calls) == 2 and "(tool version: tpk_opt: the record's '0.1.0'" in err


def test_a_failing_record_refuses_as_the_gate_would(capsys, tmp_path, monkeypatch):
    tampered = edit_csv(SHIPPED_TABLE, tmp_path / "t.csv", lambda h, rows: (h, [
        [c if h[j] != "exit_speed_mps" or i else "19.5" for j, c in enumerate(r)] for i, r in enumerate(rows)]))
    record = _record_of(capsys, tmp_path, table=tampered, name="fail.json")
    assert rec.read_record(record)["verdict"] == "FAIL"
    monkeypatch.setattr(gate_check, "check_table", _refused)
    header, report = tmp_path / "h.h", tmp_path / "r.html"
    code, out, err = run(capsys, "export", tampered, "--check-record", record, "-o", header, "-q")
    assert code == 1 and out == "" and not header.exists()
    assert "(FAIL, 41 points, complete) matches" in err and "stated exit_speed_mps 19.5 m/s differs" in err
    assert "fails the gate (1 violation(s)" in err
    code, out, err = run(capsys, "report", tampered, "--check-record", record, "-o", report, "-q")
    assert code == 1 and not report.exists() and "nothing written" in err
    code, out, err = run(capsys, "report", tampered, "--check-record", record, "-o", report, "-q", "--write-failing")
    assert code == 1 and "check: FAIL: 1 violation(s)" in report.read_text()


@pytest.mark.parametrize("content, phrase", [
    (None, "cannot read (No such file or directory)"),
    ("{not json", "not JSON"),
    ('{"kind": "tpk-opt table", "rows": []}', "not a check record"),
    ("EDITED", "does not match its record_sha256"),
])
@pytest.mark.parametrize("command", ["export", "report"])
def test_a_file_that_is_not_a_record_is_a_usage_error(capsys, tmp_path, shipped_record, no_gate, command, content,
                                                      phrase):
    path = tmp_path / "r.json"
    if content == "EDITED":
        content = shipped_record.read_text().replace('"max_overload_g": 70.0', '"max_overload_g": 75.0')
    if content is not None:
        path.write_text(content)
    out = tmp_path / "out"
    code, stdout, err = run(capsys, command, SHIPPED_TABLE, "--check-record", path, "-o", out)
    assert code == 2 and stdout == "" and not out.exists()
    assert len(err.splitlines()) == 1 and err.startswith(f"tpk-opt {command}: argument --check-record: "), err
    assert phrase in err


def test_check_does_not_write_its_record_over_the_table(capsys, tmp_path):
    table = tmp_path / "t.csv"
    table.write_bytes(SHIPPED_TABLE.read_bytes())
    code, _, err = run(capsys, "check", table, "--record", table)
    assert code == 2 and "argument --record:" in err and table.read_bytes() == SHIPPED_TABLE.read_bytes()
    code, _, err = run(capsys, "check", table, "--record", tmp_path / "missing" / "r.json")
    assert code == 2 and "argument --record:" in err


@pytest.mark.slow
def test_the_report_from_a_record_is_the_report_from_the_gate(capsys, tmp_path, shipped_record):
    """Everything the report shows of the verdict comes from the record (about 3 s: two reports): the
    one made from it is the one made by running the gate, but for the line that names the record (and
    the minute it was made)."""
    made = {}
    for name, flags in (("gate", ()), ("record", ("--check-record", shipped_record))):
        code, _, err = run(capsys, "report", SHIPPED_TABLE, "-o", tmp_path / f"{name}.html", "-q", *flags)
        assert code == 0, err
        text = (tmp_path / f"{name}.html").read_text()
        made[name] = re.sub(r"\d{4}-\d\d-\d\d \d\d:\d\d UTC", "", text)
    line = re.search(r"<tr><th class=text>verdict from</th><td>[^<]*</td></tr>", made["record"])
    assert line and made["record"].replace(line.group(0), "") == made["gate"]
