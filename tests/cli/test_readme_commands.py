"""Every ``tpk-opt`` command line of the README's and the documentation pages' bash blocks works verbatim.

The lines are taken from README.md and docs/*.md themselves (``\\`` continuations joined, ``# comments``
dropped; ``pip install . && tpk-opt table`` gives ``tpk-opt table``). A reader follows the README first,
then a page: README's lines run in order in a temporary working directory holding copies of ``tables/``
and ``examples/``; a page's lines run in order in a copy of that directory after them, so a line may use
a file an earlier line (of the README, or of its page) wrote. The yaml block (a template for the reader's
own repository) is not a bash block and is not run.

* default suite: every line parses with the real parser (flags, choices), every file it reads is
  shipped or written by an earlier line, every line of the (short) README runs verbatim (about 8 s),
  and what its lines print is what the README shows (:func:`shown_outputs`), and so do the pages'
  short lines (:data:`QUICK`, about 3 s in all);
* ``-m slow``: every line of every page runs verbatim, in order, one test per page (the longest,
  docs/gate.md's ``check table.csv --every-step`` and docs/calibration.md's fits, well under a
  minute each on the 2-core CI machine; ``cache build`` compiles into a temporary cache).
"""
import difflib
import os
import shlex
import shutil
from pathlib import Path

import pytest

from tpk_opt import Launcher
from tpk_opt.cli import build_parser, join_negative_values, main

#: The gates of a line and of the lines after it (check, export, report of the same table) share their
#: launches (tests/conftest.py's shared_launches): export runs the gate itself.
pytestmark = pytest.mark.usefixtures("shared_launches")

ROOT = Path(__file__).resolve().parents[2]
README = ROOT / "README.md"
#: The documentation pages with command lines (docs/getting-started.md includes the README's tour).
PAGES = sorted((ROOT / "docs").glob("*.md"))
#: The pages' lines short enough for the default suite (their argv, as on the page).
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


#: Lines whose documented outcome is a failure: argv -> (exit code, what stderr must say).
EXPECTED = {
    "tpk-opt calibrate --fit valve_area_max_mm2 --fit discharge_coefficient": (3, "not-identifiable"),
}
_COMPARE = "a fit per variant; test_firings_fit.py::test_compare_prefers_the_physics_that_made_the_data (slow)"
#: Lines of the pages that are parsed (and their files checked) but not run, to keep CI within its
#: budget; each names the test that runs the same path. A line repeated on its page runs once.
PARSED_ONLY = {
    "tpk-opt montecarlo --pressure 10 --motor-steps 278 --samples 100000 --json":
        "10^5 launches; the page's 1000-sample line and tests/uncertainty/test_montecarlo.py run the same path",
    "tpk-opt calibrate --data examples/test_firings.csv --fit valve_area_max_mm2 --compare ideal,friction":
        _COMPARE,
    "tpk-opt calibrate --data examples/test_firings.csv --fit valve_area_max_mm2 "
    "--compare ideal,friction,opening-time":
        _COMPARE,
    "tpk-opt table --temperatures 278:308:15 -o table2d.csv":
        "the default 2-D table refined until it passes; "
        "tests/tables/test_table_2d_refine.py::test_the_default_2d_table_is_refined_until_it_passes_the_gate (slow)",
    "tpk-opt table --robust -o robust.csv":
        "the robust default table: the robust_table fixture of tests/conftest.py (tests/tables/test_robust.py), "
        "and test_robust_table_cli_and_check_cli (slow) runs both lines on 9-10 bar",
    "tpk-opt check --robust robust.csv":
        "tests/tables/test_robust.py::test_robust_table_cli_and_check_cli; the robust gate on the default "
        "table: test_robust.py::test_nominal_table_fails_the_robust_check and test_robust_table_safe_at_every_"
        "corner_by_independent_resimulation (all slow)",
    "tpk-opt check table.csv --every-step":
        "tests/gate/test_check.py::test_every_step_certifies_the_intervals runs check --every-step on a table",
    "tpk-opt cache build --config examples/launcher.toml":
        "compiles for about 27 s: tests/compiled/test_cache.py::test_compiled_library_gives_the_same_numbers "
        "(slow) compiles the default launcher once and runs a table on it; the page's cache info and clear run",
    "tpk-opt table --robust --config fitted_box.toml -o table.csv":
        "tests/calibration/test_firings_fit.py::test_the_box_the_firings_support_builds_a_robust_table_that_"
        "passes_the_gate (-m extended) builds this robust table from the fitted box and gates it",
    "tpk-opt check table.csv --workers 2":
        "tests/gate/test_point_workers.py: the workers' report is the serial one, and (slow) check --every-step "
        "--workers 2 stopped by a signal",
    "tpk-opt check table.csv --midpoints":
        "tests/gate/test_check.py::test_json_report runs check --midpoints on a fresh table",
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


def shown_outputs(text=None):
    """What the README shows its lines print: ``[(line number, (first, last), shown text)]``.

    A plain fenced block (```` ``` ```` with no language) that follows a ``bash`` block, with nothing but
    blank lines between, shows what the ``tpk-opt`` lines of that block (those between its fence lines
    ``first`` and ``last``) print on stdout, one after the other (stderr, the progress, is not shown)."""
    lines = (text if text is not None else README.read_text(encoding="utf-8")).splitlines()
    out, bash, i = [], None, 0
    while i < len(lines):
        if not lines[i].startswith("```"):
            i += 1
            continue
        end = next(k for k in range(i + 1, len(lines)) if lines[k].startswith("```"))
        info = lines[i][3:].strip()
        if info == "" and bash is not None and not any(ln.strip() for ln in lines[bash[1]:i]):
            out.append((i + 1, bash, "\n".join(lines[i + 1:end]) + "\n"))
        bash = (i + 1, end + 1) if info == "bash" else None
        i = end + 1
    return out


def normalised(text):
    """What a shown output and a printed one are compared as: the lines less their trailing spaces, less
    blank lines at either end. Nothing else is normalised: the lines the README shows hold nothing that
    differs between runs or machines (no timing, no absolute path, no date), so any other difference is
    a README that shows what the command does not print."""
    return [line.rstrip() for line in text.strip("\n").splitlines()]


COMMANDS = readme_commands()
#: Each page's command lines: ``{page name: [(line number, argv)]}`` (pages without any left out).
PAGE_COMMANDS = {page.name: lines for page in PAGES if (lines := readme_commands(page.read_text(encoding="utf-8")))}
#: Files the lines read that come with the repository.
SHIPPED = {"tables/default.csv", "examples/launcher.toml", "examples/firings.csv", "examples/test_firings.csv"}


def _reads(argv):
    """The files a command line reads (table arguments, --config, --data)."""
    reads = [argv[i + 1] for i, w in enumerate(argv[:-1]) if w in ("--config", "--data")]
    if argv[1] in ("check", "export", "report"):
        reads += [w for w in argv[2:] if w.endswith((".csv", ".json")) and argv[argv.index(w) - 1] not in (
            "-o", "--data", "--record")]
    return reads


def _writes(argv):
    return [argv[i + 1] for i, w in enumerate(argv[:-1])
            if w in ("-o", "--config-out", "--uncertainty-out", "--samples-out", "--record")]


def _copy_shipped(directory):
    shutil.copytree(ROOT / "tables", directory / "tables")
    shutil.copytree(ROOT / "examples", directory / "examples")


@pytest.fixture()
def workdir(tmp_path, monkeypatch):
    _copy_shipped(tmp_path)
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("TPK_OPT_CACHE", str(tmp_path / "cache"))
    return tmp_path


def test_the_readme_and_the_pages_have_the_command_lines_and_the_example_configuration_is_the_defaults():
    assert len(COMMANDS) >= 5 and all(argv[0] == "tpk-opt" for _, argv in COMMANDS)
    assert {"check", "export", "report", "table"} <= {argv[1] for _, argv in COMMANDS}
    assert sum(map(len, PAGE_COMMANDS.values())) >= 25
    assert all(argv[0] == "tpk-opt" for lines in PAGE_COMMANDS.values() for _, argv in lines)
    assert Launcher.from_toml(ROOT / "examples" / "launcher.toml") == Launcher.default()
    lines = {" ".join(argv) for page in PAGE_COMMANDS.values() for _, argv in page}
    assert lines >= QUICK | set(PARSED_ONLY) | set(EXPECTED)


def _check_parses(parser, name, lines, made):
    for number, argv in lines:
        args = parser.parse_args(join_negative_values(parser, argv[1:]))  # SystemExit/UsageError: a bad line
        assert callable(args.func), (name, number)
        missing = [f for f in _reads(argv) if f not in SHIPPED and f not in made]
        assert not missing, f"{name}:{number}: {' '.join(argv)} reads {missing}, which nothing provides"
        assert all((ROOT / f).exists() for f in _reads(argv) if f in SHIPPED)
        made.update(_writes(argv))
    return made


def test_every_line_parses_and_reads_only_files_that_exist_by_then():
    parser = build_parser()
    after_readme = _check_parses(parser, "README.md", COMMANDS, set())
    for name, lines in PAGE_COMMANDS.items():
        _check_parses(parser, f"docs/{name}", lines, set(after_readme))


def _run(argv, capsys):
    code = main(argv[1:])
    out, err = capsys.readouterr()
    return code, out, err


def _run_lines(name, lines, directory, capsys, only=None, skip=()):
    """Run the lines in order, each to its documented exit code: ``{line number: stdout}``."""
    ran, printed = set(), {}
    for number, argv in lines:
        line = " ".join(argv)
        if (only is not None and line not in only) or line in skip or line in ran:
            continue
        ran.add(line)
        code, out, err = _run(argv, capsys)
        expected, says = EXPECTED.get(line, (0, ""))
        assert code == expected and says in err, f"{name}:{number}: {line}: exit {code}: {err}"
        for f in _writes(argv):
            assert (directory / f).is_file(), f"{name}:{number}: {f} not written"
        printed[number] = out
    return printed


def _has_compiler():
    return shutil.which(os.environ.get("CC", "cc")) is not None or shutil.which("gcc") is not None


def test_the_output_finder_pairs_each_shown_output_with_its_bash_block():
    text = ("```bash\ntpk-opt a   # one\ntpk-opt b\n```\n\n```\nA\nB  \n```\n"
            "```bash\ntpk-opt c\n```\ntext\n```\nnot an output\n```\n```python\nx\n```\n```\nnor this\n```\n")
    assert shown_outputs(text) == [(6, (1, 4), "A\nB  \n")]
    assert [n for n, _ in readme_commands(text)] == [2, 3, 11]
    assert normalised("\nA\nB  \n\n") == ["A", "B"]


def test_the_readme_shows_what_its_tour_prints():
    shown = {argv[1] for _, (first, last), _ in shown_outputs() for n, argv in COMMANDS if first < n < last}
    assert {"table", "check", "export", "report"} <= shown


def test_every_readme_line_runs_verbatim_in_order_and_prints_what_the_readme_shows(workdir, capsys):
    if not _has_compiler():
        pytest.skip("export --self-test needs a C compiler")
    printed = _run_lines("README.md", COMMANDS, workdir, capsys)
    for number, (first, last), shown in shown_outputs():
        got = "".join(printed[n] for n, _ in COMMANDS if first < n < last)
        diff = "\n".join(difflib.unified_diff(normalised(shown), normalised(got), "README.md shows", "printed",
                                               lineterm=""))
        assert normalised(got) == normalised(shown), f"README.md:{number}: the output shown is not printed:\n{diff}"


def test_the_pages_quick_lines_run_verbatim(workdir, capsys):
    for name, lines in PAGE_COMMANDS.items():
        _run_lines(f"docs/{name}", lines, workdir, capsys, only=QUICK)


@pytest.fixture(scope="module")
def after_the_readme(tmp_path_factory):
    """A working directory as a reader leaves it after the README's lines (run once per worker)."""
    directory = tmp_path_factory.mktemp("after_readme")
    _copy_shipped(directory)
    with pytest.MonkeyPatch.context() as mp:
        mp.chdir(directory)
        mp.setenv("TPK_OPT_CACHE", str(directory / "cache"))
        for number, argv in COMMANDS:
            assert main(argv[1:] + ["-q"] if argv[1] != "cache" else argv[1:]) == 0, f"README.md:{number}"
    return directory


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(PAGE_COMMANDS))
def test_every_line_of_a_page_runs_verbatim_in_order(name, after_the_readme, tmp_path, monkeypatch, capsys):
    if not _has_compiler():
        pytest.skip("cache build and export --self-test need a C compiler")
    directory = tmp_path / "reader"
    shutil.copytree(after_the_readme, directory)
    monkeypatch.chdir(directory)
    monkeypatch.setenv("TPK_OPT_CACHE", str(directory / "cache"))
    _run_lines(f"docs/{name}", PAGE_COMMANDS[name], directory, capsys, skip=PARSED_ONLY)
