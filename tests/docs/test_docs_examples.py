"""The ``python`` examples of README.md and the documentation pages run (issue 29).

Each page's ``python`` blocks run in order in one namespace (a later block may use an earlier one's
names, as a reader following the page would), in a temporary directory holding a copy of
``examples/``. A block preceded by ``<!-- example: slow -->`` runs only with ``-m slow``. The pages
generated at build time (``docs/_generated``) are not examples: the notebook runs in
tests/test_notebooks.py.
"""
import re
import shutil
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
PAGES = [ROOT / "README.md"] + sorted((ROOT / "docs").glob("*.md"))
FENCE = re.compile(r"(?:^<!-- example: (?P<mark>slow) -->\n)?^```python\n(?P<code>.*?)^```$", re.M | re.S)


def python_blocks(text):
    """``[(line number, slow, code)]`` of the ```` ```python ```` blocks of a page's Markdown."""
    return [(text.count("\n", 0, m.start("code")) + 1, m.group("mark") == "slow", m.group("code"))
            for m in FENCE.finditer(text)]


BLOCKS = {page.relative_to(ROOT).as_posix(): python_blocks(page.read_text(encoding="utf-8")) for page in PAGES}
WITH_EXAMPLES = sorted(name for name, blocks in BLOCKS.items() if blocks)


def test_the_readme_and_the_python_page_have_examples_and_some_are_quick():
    assert {"README.md", "docs/python.md"} <= set(WITH_EXAMPLES)
    assert all(any(not slow for _, slow, _ in BLOCKS[name]) for name in ("README.md", "docs/python.md"))


def test_the_block_finder_sees_marks_and_line_numbers():
    text = "intro\n```python\nx = 1\n```\n<!-- example: slow -->\n```python\ny = x\n```\n```bash\nz\n```\n"
    assert python_blocks(text) == [(3, False, "x = 1\n"), (7, True, "y = x\n")]


def _run(name, tmp_path, monkeypatch, slow):
    shutil.copytree(ROOT / "examples", tmp_path / "examples")
    monkeypatch.chdir(tmp_path)
    namespace = {"__name__": f"docs_example_{Path(name).stem}"}
    ran = 0
    for line, is_slow, code in BLOCKS[name]:
        if is_slow and not slow:
            continue
        exec(compile(code, f"{name}:{line}", "exec"), namespace)  # a failure names the page and the line
        ran += 1
    return ran


@pytest.mark.parametrize("name", WITH_EXAMPLES)
def test_the_quick_examples_run(name, tmp_path, monkeypatch):
    _run(name, tmp_path, monkeypatch, slow=False)


@pytest.mark.slow
@pytest.mark.parametrize("name", [n for n in WITH_EXAMPLES if any(slow for _, slow, _ in BLOCKS[n])])
def test_every_example_runs(name, tmp_path, monkeypatch):
    assert _run(name, tmp_path, monkeypatch, slow=True) == len(BLOCKS[name])
