"""No documentation page sends its reader to itself, and the firmware page's JSON sample is what
``tpk-opt export --format json`` prints (issue 46: firmware.md, calibration.md, model.md linked to
themselves, gate.md said "docs/gate.md says how", and the sample gave tool_version 0.2.0 for 0.2.0.dev0)."""
import json
import re
from pathlib import Path

import pytest
from conftest import SHIPPED_TABLE
from conftest import run_cli as run

ROOT = Path(__file__).resolve().parents[2]
PAGES = sorted((ROOT / "docs").glob("*.md"))
LINK = re.compile(r"\]\(([^)\s]+)\)")


def self_references(page, text):
    """``[(line number, what)]``: the links of a page whose file is the page itself (an in-page anchor
    is written ``(#anchor)``), and, on a page of docs/, the words ``docs/<its name>``."""
    out = []
    for number, line in enumerate(text.splitlines(), 1):
        for target in LINK.findall(line):
            file_part = target.split("#", 1)[0]
            if file_part and not re.match(r"[a-z]+:", file_part) and (
                    page.parent / file_part).resolve() == page.resolve():
                out.append((number, f"links to itself: ({target})"))
        if page.parent.name == "docs" and re.search(rf"(?<![\w/])docs/{re.escape(page.name)}\b", line):
            out.append((number, f"names itself: docs/{page.name}"))
    return out


def test_the_finder_sees_every_form_of_a_page_naming_itself(tmp_path):
    page = tmp_path / "docs" / "gate.md"
    page.parent.mkdir()
    text = ("[docs/gate.md](gate.md)\n[here](./gate.md#the-check-record)\n(docs/gate.md says how)\n"
            "[below](#the-check-record) and [the tables](tables.md), docs/tables.md, [web](https://x.org/gate.md)\n")
    assert self_references(page, text) == [(1, "links to itself: (gate.md)"), (1, "names itself: docs/gate.md"),
                                           (2, "links to itself: (./gate.md#the-check-record)"),
                                           (3, "names itself: docs/gate.md")]


@pytest.mark.parametrize("page", PAGES, ids=lambda p: p.name)
def test_no_page_links_to_itself(page):
    found = self_references(page, page.read_text(encoding="utf-8"))
    assert not found, "\n".join(f"docs/{page.name}:{n}: {what}" for n, what in found)


def _json_sample():
    text = (ROOT / "docs" / "firmware.md").read_text(encoding="utf-8")
    section = text.split("### The JSON form", 1)[1]
    return json.loads(re.search(r"^```(?:json|text)\n(.*?)^```$", section, re.M | re.S).group(1))


def test_the_json_sample_of_the_firmware_page_is_what_export_prints(capsys):
    """The sample is the export of the shipped table, in full (only its layout on the page differs:
    one key per line); its ``tool_version`` is this tpk_opt's."""
    import tpk_opt

    code, out, err = run(capsys, "export", SHIPPED_TABLE, "--format", "json", "-q")
    assert code == 0, err
    printed = json.loads(out)
    assert printed["tool_version"] == tpk_opt.__version__
    assert _json_sample() == printed
