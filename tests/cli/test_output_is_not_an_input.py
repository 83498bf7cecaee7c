"""No output of a command is one of its inputs or another of its outputs (issue 46): the same name, a
symlink, a hard link, a symlinked directory, the valve characteristic a configuration names. Every
case is refused by one rule (tpk_opt.cli.paths) before any work: one line naming both flags, exit 2,
every input byte for byte as it was, nothing written. Each case refuses before anything is computed."""
import argparse
import os
from pathlib import Path

import pytest
from conftest import SHIPPED_TABLE
from conftest import run_cli as run

from tpk_opt.cli import build_parser, paths

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"
VALVE = "angle_deg,area_mm2\n0,46.9351\n30,20\n60,0\n"


@pytest.fixture
def files(tmp_path):
    """A copy of the shipped table, the example configuration, firings and a check record, in tmp_path."""
    (tmp_path / "T.csv").write_bytes(SHIPPED_TABLE.read_bytes())
    (tmp_path / "L.toml").write_bytes((EXAMPLES / "launcher.toml").read_bytes())
    (tmp_path / "F.csv").write_bytes((EXAMPLES / "test_firings.csv").read_bytes())
    (tmp_path / "R.json").write_text("{}\n")
    return tmp_path


def _refused(capsys, directory, argv, flag, value, other, other_value):
    """Run ``argv`` (``@name``: the file ``name`` in ``directory``): exit 2, the one line, nothing changed."""
    before = {p: p.read_bytes() for p in directory.rglob("*") if p.is_file()}
    listing = sorted(directory.rglob("*"))
    code, out, err = run(capsys, *[directory / a[1:] if a.startswith("@") else a for a in argv])
    command = argv[0]
    expected = (f"tpk-opt {command}: argument {flag}: {str(directory / value)!r} is the same file as "
                f"{other} {str(directory / other_value)!r}")
    assert code == 2 and out == "" and err == expected + "\n", err
    assert {p: p.read_bytes() for p in directory.rglob("*") if p.is_file()} == before
    assert sorted(directory.rglob("*")) == listing  # nothing written, no temporary file


# ---------------------------------------------------------------- the same name
@pytest.mark.parametrize("argv, flag, value, other, other_value", [
    (["export", "@T.csv", "-o", "@T.csv"], "-o", "T.csv", "the table", "T.csv"),
    (["report", "@T.csv", "-o", "@T.csv"], "-o", "T.csv", "the table", "T.csv"),
    (["check", "@T.csv", "--record", "@T.csv"], "--record", "T.csv", "the table", "T.csv"),
    (["check", "@T.csv", "--config", "@L.toml", "--record", "@L.toml"], "--record", "L.toml", "--config", "L.toml"),
    (["export", "@T.csv", "--check-record", "@R.json", "-o", "@R.json"], "-o", "R.json", "--check-record", "R.json"),
    (["report", "@T.csv", "--config", "@L.toml", "-o", "@L.toml"], "-o", "L.toml", "--config", "L.toml"),
    (["table", "--config", "@L.toml", "-o", "@L.toml"], "-o", "L.toml", "--config", "L.toml"),
    (["schedule", "--depth", "50", "--max-rate-deg-s", "100", "--config", "@L.toml", "-o", "@L.toml"],
     "-o", "L.toml", "--config", "L.toml"),
    (["montecarlo", "--depth", "50", "--samples", "10", "--config", "@L.toml", "--samples-out", "@L.toml"],
     "--samples-out", "L.toml", "--config", "L.toml"),
    (["calibrate", "--config", "@L.toml", "--config-out", "@L.toml"], "--config-out", "L.toml", "--config", "L.toml"),
    (["calibrate", "--data", "@F.csv", "--uncertainty-out", "@F.csv"], "--uncertainty-out", "F.csv", "--data",
     "F.csv"),
    (["calibrate", "--plan", "3", "--candidates", "@F.csv", "-o", "@F.csv"], "-o", "F.csv", "--candidates", "F.csv"),
    (["design", "--free", "stroke_m", "--minimize", "stroke_m", "--config", "@L.toml", "--config-out", "@L.toml"],
     "--config-out", "L.toml", "--config", "L.toml"),
    (["simulate", "--depth", "50", "--config", "@L.toml", "--plot", "@L.toml"], "--plot", "L.toml", "--config",
     "L.toml"),
])
def test_an_output_named_as_an_input_is_refused(capsys, files, argv, flag, value, other, other_value):
    _refused(capsys, files, argv, flag, value, other, other_value)


# ---------------------------------------------------------------- links
def test_an_output_that_is_a_symlink_to_the_configuration_is_refused(capsys, files):
    (files / "linkL").symlink_to("L.toml")
    _refused(capsys, files, ["table", "--config", "@L.toml", "-o", "@linkL"], "-o", "linkL", "--config", "L.toml")


def test_a_plan_written_over_the_firings_through_a_symlink_is_refused(capsys, files):
    (files / "link.csv").symlink_to(files / "F.csv")
    _refused(capsys, files, ["calibrate", "--plan", "3", "--data", "@F.csv", "-o", "@link.csv"],
             "-o", "link.csv", "--data", "F.csv")


def test_an_input_named_through_a_symlink_is_the_file_it_points_to(capsys, files):
    (files / "linkT").symlink_to("T.csv")
    _refused(capsys, files, ["export", "@linkT", "-o", "@T.csv"], "-o", "T.csv", "the table", "linkT")


def test_an_output_that_is_a_hard_link_to_the_table_is_refused(capsys, files):
    os.link(files / "T.csv", files / "hard.csv")
    _refused(capsys, files, ["export", "@T.csv", "-o", "@hard.csv"], "-o", "hard.csv", "the table", "T.csv")


def test_the_same_file_under_another_spelling_is_refused(capsys, files):
    (files / "sub").mkdir()
    _refused(capsys, files, ["report", "@T.csv", "-o", "@sub/../T.csv"], "-o", "sub/../T.csv", "the table", "T.csv")


# ---------------------------------------------------------------- two outputs
def test_two_outputs_given_one_new_file_are_refused(capsys, files):
    _refused(capsys, files, ["design", "--free", "stroke_m", "--minimize", "stroke_m", "-o", "@d.toml",
                             "--config-out", "@d.toml"], "--config-out", "d.toml", "-o", "d.toml")


def test_two_outputs_that_meet_through_a_symlinked_directory_are_refused(capsys, files):
    (files / "real").mkdir()
    (files / "alias").symlink_to("real", target_is_directory=True)
    _refused(capsys, files, ["calibrate", "--config-out", "@real/fit.toml", "--uncertainty-out", "@alias/fit.toml"],
             "--uncertainty-out", "alias/fit.toml", "--config-out", "real/fit.toml")


def test_an_output_onto_the_plot_directory_is_refused(capsys, files):
    _refused(capsys, files, ["table", "--plot", "@figs", "-o", "@figs"], "-o", "figs", "--plot", "figs")


def test_an_input_among_the_figures_of_plot_is_refused(capsys, files):
    (files / "figs").mkdir()
    (files / "figs" / "launch.png").write_bytes((files / "L.toml").read_bytes())
    code, _, err = run(capsys, "simulate", "--depth", "50", "--config", files / "figs" / "launch.png",
                       "--plot", files / "figs")
    assert code == 2 and err.count("\n") == 1 and err.startswith("tpk-opt simulate: argument --plot: "), err
    assert "--config" in err and (files / "figs" / "launch.png").read_bytes() == (files / "L.toml").read_bytes()


# ---------------------------------------------------------------- what the configuration names
def test_an_output_over_the_valve_characteristic_the_configuration_names_is_refused(capsys, files):
    (files / "valve.csv").write_text(VALVE)
    (files / "M.toml").write_text('[valve]\ncharacteristic = "valve.csv"\n')
    before = (files / "valve.csv").read_bytes()
    code, out, err = run(capsys, "table", "--config", files / "M.toml", "-o", files / "valve.csv")
    assert code == 2 and out == "" and err == (
        f"tpk-opt table: argument -o: {str(files / 'valve.csv')!r} is the same file as --config's [valve] "
        f"characteristic {str(files / 'valve.csv')!r}\n"), err
    assert (files / "valve.csv").read_bytes() == before


# ---------------------------------------------------------------- what is not refused
def _check(argv):
    args = build_parser().parse_args([str(a) for a in argv])
    args.prog = f"tpk-opt {args.command}"
    paths.refuse_overwrites(args)


def test_distinct_files_are_not_refused_even_of_one_name(files):
    (files / "a").mkdir()
    (files / "a" / "T.csv").write_bytes(b"")
    _check(["export", files / "T.csv", "-o", files / "a" / "T.csv"])
    _check(["design", "--free", "stroke_m", "--minimize", "stroke_m", "-o", files / "d.csv",
            "--config-out", files / "d.toml", "--config", files / "L.toml"])
    _check(["simulate", "--depth", "50", "--plot", files / "figs", "--config", files / "L.toml"])


def test_every_file_flag_is_declared_a_read_or_a_write():
    """A flag whose value names a file (its metavar says FILE, DIR, TABLE or a suffix) is declared with
    paths.Reads or paths.Writes, so the one rule sees it."""
    parser = build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    seen = set()
    for name, command in sub.choices.items():
        for action in command.fill()._actions:
            metavar = str(action.metavar or "")
            if any(word in metavar for word in ("FILE", "DIR", "TABLE", ".csv", ".toml", ".json")):
                assert isinstance(action, (paths.Reads, paths.Writes)), (name, action.option_strings)
                seen.add((name, action.dest))
    assert {("table", "output"), ("check", "record"), ("export", "output"), ("report", "output"),
            ("schedule", "output"), ("montecarlo", "samples_out"), ("calibrate", "output"),
            ("calibrate", "config_out"), ("calibrate", "uncertainty_out"), ("design", "output"),
            ("design", "config_out"), ("simulate", "plot"), ("calibrate", "data"), ("calibrate", "candidates"),
            ("export", "check_record"), ("check", "file"), ("table", "config")} <= seen
