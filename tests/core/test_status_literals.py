"""No bare status literal in tpk_opt: every status a result carries, sets or compares is a member of
its vocabulary (:mod:`tpk_opt.core.status`, :mod:`tpk_opt.calibration.status`), issue 45.

The scan reads every module's syntax tree and fails on a string constant equal to a status word
(``"ok"``, ``"no-exit"``, ``"misfit"``, ...) outside a docstring, an f-string's text and the
vocabularies' own definitions, unless the allow-list below says why the word is text there.
"""
import ast
import json
import pathlib

import tpk_opt
import tpk_opt.calibration.status
import tpk_opt.core.status
from tpk_opt.core.status import PointKind, Words

ROOT = pathlib.Path(tpk_opt.__file__).parent

#: Where a status word is text, not a status: ``(module, word) -> why``.
ALLOWED = {
    ("gate/check.py", "ok"): "check's listing marks a passed point 'ok' beside 'VIOLATION'",
}


def _vocabularies():
    """Every status vocabulary: the subclasses of Words but the gate's point kinds (words such as
    ``path`` and ``row`` that name other things too; the gate compares kinds by member)."""
    out, todo = [], list(Words.__subclasses__())
    while todo:
        cls = todo.pop()
        todo += cls.__subclasses__()
        if cls is not PointKind and cls.__module__.startswith("tpk_opt."):
            out.append(cls)
    return out


def _words():
    return {m.value for cls in _vocabularies() for m in cls}


#: The bases of a vocabulary's class (whose body defines the words).
VOCABULARY_BASES = {"Words", "enum.StrEnum", "StrEnum"}


def _text_constants(tree):
    """ids of the constants that are text by their place: docstrings and other expression statements,
    the literal parts of f-strings, the member values in a vocabulary's class body."""
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Expr) and isinstance(node.value, ast.Constant):
            out.add(id(node.value))
        elif isinstance(node, ast.JoinedStr):
            out.update(id(v) for v in node.values if isinstance(v, ast.Constant))
        elif isinstance(node, ast.ClassDef) and any(getattr(b, "id", None) in VOCABULARY_BASES for b in node.bases):
            out.update(id(n) for stmt in node.body if isinstance(stmt, ast.Assign)
                       for n in ast.walk(stmt.value) if isinstance(n, ast.Constant))
    return out


def bare_status_literals(root=ROOT, words=None):
    """``[(module, line, word)]``: the string constants of ``root``'s modules equal to a status word."""
    words = _words() if words is None else words
    found = []
    for path in sorted(root.rglob("*.py")):
        tree = ast.parse(path.read_text(), str(path))
        text = _text_constants(tree)
        module = path.relative_to(root).as_posix()
        found += [(module, n.lineno, n.value) for n in ast.walk(tree)
                  if isinstance(n, ast.Constant) and isinstance(n.value, str) and n.value in words
                  and id(n) not in text]
    return sorted(found)


def test_the_vocabularies_are_found():
    names = {cls.__name__ for cls in _vocabularies()}
    assert {"Status", "LaunchStatus", "ScheduleStatus", "DesignStatus", "FitStatus", "PlanStatus"} <= names
    assert {"ok", "no-exit", "no-safe-setting", "infeasible", "misfit", "at-bound", "not-identifiable",
            "not-converged", "outcome-violated", "table-short", "unverified"} <= _words()


def test_no_bare_status_literal():
    bare = [f"tpk_opt/{m}:{line}: {w!r}" for m, line, w in bare_status_literals() if (m, w) not in ALLOWED]
    assert not bare, "bare status literals (use the vocabulary's member):\n" + "\n".join(bare)


def test_the_allow_list_is_not_stale():
    found = {(m, w) for m, _, w in bare_status_literals()}
    assert [k for k in ALLOWED if k not in found] == []


def test_the_scan_finds_a_status_compared_set_or_returned(tmp_path):
    (tmp_path / "m.py").write_text('"""Says "ok"."""\n'
                                   'def f(r):\n'
                                   '    """ok"""\n'
                                   '    log(f"ok {r}")\n'
                                   '    if r.status != "no-exit":\n'
                                   '        return Result(status="misfit")\n'
                                   '    return "ok", "message"\n')
    assert bare_status_literals(tmp_path) == [("m.py", 5, "no-exit"), ("m.py", 6, "misfit"), ("m.py", 7, "ok")]


def test_every_status_is_written_as_its_word():
    """JSON, CSV and text outputs hold the plain words, whichever vocabulary a status is of."""
    for cls in _vocabularies():
        for m in cls:
            assert json.dumps({"status": m}) == json.dumps({"status": m.value})
            assert (f"{m}", f"{m:>20}", str(m), repr(m)) == (m.value, f"{m.value:>20}", m.value, repr(m.value))
            assert m == m.value and hash(m) == hash(m.value)
