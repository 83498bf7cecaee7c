"""A table built with the main valve's opening time: recorded in its metadata, checked with it, and
refused when the configuration's opening time differs; a table without the key was built with 0."""
import json

import pytest
from conftest import SHIPPED_TABLE
from conftest import run_cli as run

from tpk_opt.config.tablefile import read_table
from tpk_opt.gate.check import check_table
from tpk_opt.tables.table import build_table

#: The module's checks share their launches (tests/conftest.py's shared_launches).
pytestmark = pytest.mark.usefixtures("shared_launches")


@pytest.fixture(scope="module")
def ramp_table(tmp_path_factory, launcher):
    """A table of three depths built with opening_time_s = 0.005 s, its file and configuration."""
    directory = tmp_path_factory.mktemp("ramp")
    config = directory / "ramp.toml"
    config.write_text("[valve]\nopening_time_s = 0.005\n")
    table = build_table(launcher.replace(opening_time_s=0.005), pressures_bar=[2.0, 6.0, 10.0], refine=False)
    path = directory / "ramp.csv"
    table.write(path)
    return path, config


def test_a_ramp_table_records_its_opening_time(ramp_table, launcher):
    path, _ = ramp_table
    meta = read_table(path).meta
    assert meta["config"]["valve"]["opening_time_s"] == 0.005
    assert "opening_time_s" not in meta["config"]["tolerances"]  # 0: recorded by its absence
    seed = build_table(launcher, pressures_bar=[6.0], refine=False).meta["config"]
    assert "opening_time_s" not in seed["valve"] and "opening_time_s" not in seed["uncertainty"]


def test_check_passes_with_the_tables_opening_time_and_fails_with_another(capsys, ramp_table, tmp_path):
    path, config = ramp_table
    # three unrefined rows 40 m apart: the carrier's path between them misses the target somewhere, which the
    # default check finds; the opening time is what this test is about, judged at the rows and midpoints
    code, out, err = run(capsys, "check", path, "--config", config, "--midpoints")
    assert code == 0 and "PASS" in out, out + err
    other = tmp_path / "other.toml"
    other.write_text("[valve]\nopening_time_s = 0.006\n")
    for argv in (["--config", other], []):  # another opening time; the embedded defaults' instant opening
        code, out, err = run(capsys, "check", path, *argv, "--midpoints")
        assert code == 1 and "FAIL" in out, out + err
        assert "meta.config.valve.opening_time_s: table 0.005, configuration" in out
        assert "differs from the re-simulated" in out  # the figures are re-simulated with the configuration's


def test_the_gate_simulates_with_the_configurations_opening_time(ramp_table, launcher):
    path, _ = ramp_table
    table = read_table(path)
    assert check_table(table, launcher.replace(opening_time_s=0.005), midpoints_only=True).passed  # unrefined
    assert not check_table(table, launcher.replace(opening_time_s=0.005)).passed  # its path misses between rows
    report = check_table(table, launcher.replace(opening_time_s=0.02), midpoints_only=True)
    assert not report.passed and any("opening_time_s" in line for _, line in report.violations())


def test_a_table_without_the_key_was_built_with_an_instant_opening(launcher, tmp_path):
    """The shipped table predates the key: it passes against the instant opening, not against a ramp."""
    table = read_table(SHIPPED_TABLE)
    assert "opening_time_s" not in table.meta["config"]["valve"]
    ramp = check_table(table, launcher.replace(opening_time_s=0.005))
    assert not ramp.passed
    assert "meta.config.valve.opening_time_s: table 0.0, configuration 0.005" in ramp.problems
    assert json.dumps(table.meta["config"]["valve"]) == json.dumps(
        {k: v for k, v in launcher.to_dict()["valve"].items() if k != "opening_time_s"})


@pytest.mark.slow
def test_overload_limited_ramp_rows_pass_the_gate(launcher):
    """Rows held at the limit (45 g) with a 0.02 s ramp: the design path's peaks, its RK4 steps split
    at the ramp's corner, are within the builder's 0.01 g margin of CVODES's, so every
    overload-limited claim holds (with steps across the corner, 0.02 g off, three of them failed)."""
    la = launcher.replace(opening_time_s=0.02, max_overload_g=45.0)
    table = build_table(la, pressures_bar=[7.0, 8.0, 9.0, 10.0], refine=False)
    assert {r["status"] for r in table.rows} == {"overload-limited"}
    report = check_table(table, la)
    assert report.passed, report.violations()
