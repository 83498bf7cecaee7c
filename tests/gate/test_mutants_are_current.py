"""The gate's mutation run (tools/mutate_gate.py) applies to the code as it is: every mutant's text
occurs exactly once in its file (a refactor that moves the text makes the mutant stale, and a stale
mutant tests nothing)."""
import importlib.util
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def test_every_mutant_replaces_text_that_occurs_once():
    spec = importlib.util.spec_from_file_location("mutate_gate", ROOT / "tools" / "mutate_gate.py")
    tool = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(tool)
    counts = {m.name: (ROOT / m.path).read_text().count(m.old) for m in tool.MUTANTS}
    assert len(counts) >= 40
    assert {name: n for name, n in counts.items() if n != 1} == {}
