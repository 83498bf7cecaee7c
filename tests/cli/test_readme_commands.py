"""Every ``tpk-opt`` command line of the README's bash blocks works verbatim.

The lines are taken from README.md itself (``\\`` continuations joined, ``# comments`` dropped;
``pip install . && tpk-opt table`` gives ``tpk-opt table``) and run in order in a temporary
working directory holding copies of ``tables/`` and ``examples/``, so a line may use a file an
earlier line wrote, as a reader following the README would. The yaml block (a template for the
reader's own repository) is not a bash block and is not run.

* default suite: every line parses with the real parser (flags, choices), every file it reads is
  shipped or written by an earlier line, and the short lines (:data:`QUICK`, 9 of the 25, about
  3 s in all) run verbatim;
* ``-m slow``: every line runs verbatim, in order (about 90 s on the 2-core CI machine, 31 s of
  it ``check table.csv --every-step`` and 18 s ``cache build``, which compiles into a temporary
  cache).
"""
import os
import shlex
import shutil
from pathlib import Path

import pytest

from tpk_opt import Launcher
from tpk_opt.cli import build_parser, join_negative_values, main

ROOT = Path(__file__).resolve().parents[2]
README = ROOT / "README.md"
#: Lines short enough for the default suite (their argv, as in the README).
QUICK = {
    "tpk-opt optimize --depth 50 --json",
    "tpk-opt simulate --depth 50 --angle-deg 17.02",
    "tpk-opt optimize --pressure 10 --json",
    "tpk-opt export tables/default.csv -o tpk_valve_table.h --self-test",
    "tpk-opt export tables/default.csv --format json -o table.json",
    "tpk-opt schedule --pressure 6 --max-rate-deg-s 300 -o schedule.csv",
    "tpk-opt montecarlo --pressure 10 --samples 1000 --robust",
    "tpk-opt cache info",
    "tpk-opt cache clear",
}


def readme_commands(text=None):
    """The README's ``tpk-opt`` command lines, in order: ``[(line number, argv)]``."""
    lines = (text if text is not None else README.read_text(encoding="utf-8")).splitlines()
    out, in_bash, pending = [], False, None
    for number, line in enumerate(lines, 1):
        if line.startswith("```"):
            in_bash = line.strip() == "```bash" and not in_bash
            continue
        if not in_bash:
            continue
        if pending is not None:
            pending = (pending[0], pending[1] + " " + line.strip())
        elif "tpk-opt " in line or line.strip() == "tpk-opt":
            pending = (number, line[line.index("tpk-opt"):].strip())
        else:
            continue
        if pending[1].endswith("\\"):
            pending = (pending[0], pending[1][:-1].rstrip())
            continue
        words = shlex.split(pending[1], comments=True)
        out.append((pending[0], words))
        pending = None
    return out


COMMANDS = readme_commands()
#: Files the lines read that come with the repository.
SHIPPED = {"tables/default.csv", "examples/launcher.toml", "examples/firings.csv", "examples/test_firings.csv"}


def _reads(argv):
    """The files a command line reads (table arguments, --config, --data)."""
    reads = [argv[i + 1] for i, w in enumerate(argv[:-1]) if w in ("--config", "--data")]
    if argv[1] in ("check", "export", "report"):
        reads += [w for w in argv[2:] if w.endswith((".csv", ".json")) and argv[argv.index(w) - 1] not in (
            "-o", "--data")]
    return reads


def _writes(argv):
    return [argv[i + 1] for i, w in enumerate(argv[:-1]) if w in ("-o", "--config-out", "--samples-out")]


@pytest.fixture()
def workdir(tmp_path, monkeypatch):
    shutil.copytree(ROOT / "tables", tmp_path / "tables")
    shutil.copytree(ROOT / "examples", tmp_path / "examples")
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("TPK_OPT_CACHE", str(tmp_path / "cache"))
    return tmp_path


def test_the_readme_has_the_command_lines_and_the_example_configuration_is_the_defaults():
    assert len(COMMANDS) >= 25 and all(argv[0] == "tpk-opt" for _, argv in COMMANDS)
    assert Launcher.from_toml(ROOT / "examples" / "launcher.toml") == Launcher.default()
    assert {" ".join(argv) for _, argv in COMMANDS} >= QUICK


def test_every_line_parses_and_reads_only_files_that_exist_by_then():
    parser, made = build_parser(), set()
    for number, argv in COMMANDS:
        args = parser.parse_args(join_negative_values(parser, argv[1:]))  # SystemExit/UsageError: a bad line
        assert callable(args.func), number
        missing = [f for f in _reads(argv) if f not in SHIPPED and f not in made]
        assert not missing, f"README.md:{number}: {' '.join(argv)} reads {missing}, which nothing provides"
        assert all((ROOT / f).exists() for f in _reads(argv) if f in SHIPPED)
        made.update(_writes(argv))


def _run(argv, capsys):
    code = main(argv[1:])
    out, err = capsys.readouterr()
    return code, out, err


def test_the_quick_lines_run_verbatim(workdir, capsys):
    for number, argv in COMMANDS:
        if " ".join(argv) in QUICK:
            code, out, err = _run(argv, capsys)
            assert code == 0, f"README.md:{number}: {' '.join(argv)}: exit {code}: {err}"
            for f in _writes(argv):
                assert (workdir / f).is_file(), f"README.md:{number}: {f} not written"


@pytest.mark.slow
def test_every_line_runs_verbatim_in_order(workdir, capsys):
    if shutil.which(os.environ.get("CC", "cc")) is None and shutil.which("gcc") is None:
        pytest.skip("cache build and export --self-test need a C compiler")
    for number, argv in COMMANDS:
        code, out, err = _run(argv, capsys)
        assert code == 0, f"README.md:{number}: {' '.join(argv)}: exit {code}: {err}"
        for f in _writes(argv):
            assert (workdir / f).is_file(), f"README.md:{number}: {f} not written"
