"""Every notebook is committed with its outputs (the documentation renders them), runs top to bottom on a
fresh kernel (nbclient), and prints what its committed outputs say.

The committed outputs are written by ``python tools/execute_notebooks.py``; the slow test executes the
notebook again and compares each code cell's text output with the committed one, numbers within 0.1 %
relative (or both below 1e-2 in magnitude: round-off residuals such as a mass drift of 1e-16), every
other character exactly. Figures are not compared (a PNG's bytes depend on the fonts and the matplotlib
version); their number per cell is.
"""
import re
import sys
from pathlib import Path

import nbformat
import pytest

ROOT = Path(__file__).parent.parent
NOTEBOOKS = sorted((ROOT / "notebooks").glob("*.ipynb"))
NUMBER = re.compile(r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?")
REFRESH = "stale committed outputs: run python tools/execute_notebooks.py and commit the notebook"


def cell_texts(nb):
    """Per code cell: its stdout and results as one text, and the number of figures it shows."""
    out = []
    for cell in nb.cells:
        if cell.cell_type != "code":
            continue
        shown = [o for o in cell.outputs if o.get("output_type") in ("stream", "execute_result")
                 and o.get("name", "stdout") == "stdout"]
        text = "".join(o["text"] if o["output_type"] == "stream" else o.get("data", {}).get("text/plain", "")
                       for o in shown)
        images = sum(1 for o in cell.outputs if "image/png" in o.get("data", {}))
        out.append((text, images))
    return out


def same_text(committed, executed):
    """``committed`` and ``executed`` alike but for numbers within the tolerance (module docstring)."""
    if NUMBER.sub("#", committed) != NUMBER.sub("#", executed):
        return False
    for a, b in zip(map(float, NUMBER.findall(committed)), map(float, NUMBER.findall(executed)), strict=True):
        if not (abs(a - b) <= 1e-3 * max(abs(a), abs(b)) or max(abs(a), abs(b)) < 1e-2):
            return False
    return True


def test_there_are_notebooks():
    assert NOTEBOOKS


def test_the_comparison_tolerates_round_off_only():
    assert same_text("drift 8.3e-16, 18.900 m/s, 69.27 g", "drift 3.1e-15, 18.900 m/s, 69.27 g")
    assert same_text("278 steps: 0.525 %", "278 steps: 0.5252 %")
    assert not same_text("278 steps: 0.525 %", "279 steps: 0.525 %")
    assert not same_text("check passed: True", "check passed: False")


@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.name for p in NOTEBOOKS])
def test_notebook_is_committed_with_its_outputs(path):
    nb = nbformat.read(path, as_version=4)
    cells = [c for c in nb.cells if c.cell_type == "code"]
    assert all(c.outputs and c.execution_count for c in cells), "run python tools/execute_notebooks.py"
    assert not [o for c in cells for o in c.outputs if o.get("output_type") == "error"]
    text = "".join(t for t, _ in cell_texts(nb))
    assert "check passed: True" in text and "importance sampling:" in text
    # series 1 and 2 histories and summaries, the table, the valve, the what-if panel
    assert sum(n for _, n in cell_texts(nb)) >= 7


@pytest.mark.extended  # about 170 s: the sizing and schedule sections solve dozens of NLPs (run it, or
# tools/execute_notebooks.py, after changing anything a notebook prints)
@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.name for p in NOTEBOOKS])
def test_notebook_executes_and_its_committed_outputs_are_fresh(path, monkeypatch):
    sys.path.insert(0, str(ROOT / "tools"))
    from execute_notebooks import execute

    committed = cell_texts(nbformat.read(path, as_version=4))
    executed = cell_texts(execute(path))  # the kernel shows figures inline whatever backend the suite has set
    assert len(executed) == len(committed)
    for number, ((old, old_images), (new, new_images)) in enumerate(zip(committed, executed, strict=True), 1):
        assert same_text(old, new), f"code cell {number}: {REFRESH}\ncommitted:\n{old}\nexecuted:\n{new}"
        assert old_images == new_images, f"code cell {number}: {new_images} figures, {old_images} committed; {REFRESH}"
