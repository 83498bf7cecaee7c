"""The design-review report: one self-contained HTML file with the rows, the figures and the verdict."""
import html.parser
import json

import pytest
from conftest import SHIPPED_TABLE
from conftest import run_cli as run

#: The module's checks share their launches (tests/conftest.py's shared_launches).
pytestmark = pytest.mark.usefixtures("shared_launches")


class _Parsed(html.parser.HTMLParser):
    def __init__(self):
        super().__init__()
        self.images, self.rows, self.links, self.text = [], 0, [], []

    def handle_starttag(self, tag, attrs):
        attrs = dict(attrs)
        if tag == "img":
            self.images.append(attrs.get("src", ""))
        if tag == "tr":
            self.rows += 1
        if tag in ("link", "script") or (tag == "img" and not attrs.get("src", "").startswith("data:")):
            self.links.append(tag)

    def handle_data(self, data):
        self.text.append(data)


def _parse(path):
    parser = _Parsed()
    parser.feed(path.read_text(encoding="utf-8"))
    return parser, " ".join(parser.text)


def test_report_of_the_shipped_table(capsys, tmp_path):
    out = tmp_path / "report.html"
    code, stdout, err = run(capsys, "report", SHIPPED_TABLE, "-o", out, "--json")
    assert code == 0, err
    assert json.loads(stdout)["passed"] is True
    parsed, text = _parse(out)
    assert len(parsed.images) >= 4 and all(src.startswith("data:image/png;base64,") for src in parsed.images)
    assert parsed.links == []  # nothing fetched from the network or another file
    assert "check: PASS" in text and "the embedded defaults" in text
    from tpk_opt import read_table
    for row in read_table(SHIPPED_TABLE).rows:  # every row is listed
        assert f"{float(row['depth_m']):.6g}" in text and f"{int(row['motor_steps'])}" in text
    assert "valve-limited" in text and "caliber_m" in text and "tpk_opt" in text


def test_report_of_a_failing_table_shows_its_violations(capsys, tmp_path):
    """The report is for tables that pass: of a failing one it writes nothing (exit 1, the violations on
    stderr) unless ``--write-failing`` asks for the report that says FAIL."""
    cfg = tmp_path / "light.toml"
    cfg.write_text("[launcher]\nvehicle_mass_kg = 15\n")
    out = tmp_path / "report.html"
    code, stdout, err = run(capsys, "report", SHIPPED_TABLE, "--config", cfg, "-o", out)
    assert code == 1 and stdout == "" and not out.exists()
    assert "meta.config.launcher.vehicle_mass_kg: table 20.0, configuration 15.0" in err and "nothing written" in err
    code, stdout, _ = run(capsys, "report", SHIPPED_TABLE, "--config", cfg, "-o", out, "--write-failing")
    assert code == 1 and "check FAIL" in stdout
    _, text = _parse(out)
    assert "check: FAIL" in text
    assert "meta.config.launcher.vehicle_mass_kg: table 20.0, configuration 15.0" in text
    assert "exceeds the limit 70 g" in text


def test_report_needs_an_output(capsys):
    code, out, err = run(capsys, "report", SHIPPED_TABLE)
    assert code == 2 and "the following arguments are required: -o/--output" in err and out == ""
