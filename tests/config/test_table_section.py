"""The ``[table]`` section (issue 46): a launcher's range written once in its configuration, used by
``table``, ``design`` and ``check`` where no flag gives one, validated like every other section."""
import json

import pytest
from conftest import run_cli as run

from tpk_opt import Launcher
from tpk_opt.config.table_section import read_table_section
from tpk_opt.core.errors import ConfigError


def _config(tmp_path, body, name="la.toml"):
    path = tmp_path / name
    path.write_text("[mission]\ntarget_speed_mps = 18.9\n\n[table]\n" + body)
    return path


def test_the_section_is_read_and_is_not_part_of_the_launcher(tmp_path, launcher):
    cfg = _config(tmp_path, 'depths = "10:100:10"\ntemperatures = "280:300:10"\n')
    assert read_table_section(cfg) == {"depths": "10:100:10", "temperatures": "280:300:10"}
    assert Launcher.from_toml(cfg) == launcher  # nor in to_dict, meta.config or the digest
    assert "table" not in Launcher.from_toml(cfg).to_dict()


@pytest.mark.parametrize("body, says", [
    ('depth = "10:100:10"\n', "unknown key table.depth (did you mean table.depths?)"),
    ('depths = [10, 100]\n', "table.depths = [10, 100]: expected \"LO:HI:STEP\" [m]"),
    ('pressures = "5:2:1"\n', "table.pressures = '5:2:1': expected \"LO:HI:STEP\" [bar]"),
    ('temperatures = "a:b:c"\n', "table.temperatures = 'a:b:c': expected"),
    ('depths = "10:100:10"\npressures = "2:11:1"\n', "table.pressures = '2:11:1': not with table.depths"),
])
def test_a_bad_section_is_one_line_naming_its_key(capsys, tmp_path, body, says):
    cfg = _config(tmp_path, body)
    with pytest.raises(ConfigError, match="table."):
        Launcher.from_toml(cfg)
    code, out, err = run(capsys, "simulate", "--pressure", "5", "--config", cfg)
    assert code == 2 and out == "" and err.count("\n") == 1 and says in err


def test_table_takes_its_grid_from_the_section_and_a_flag_overrides_it(capsys, tmp_path):
    cfg = _config(tmp_path, 'pressures = "5:6:1"\n')
    code, out, _ = run(capsys, "table", "--config", cfg, "--no-refine", "--format", "json", "-q")
    table = json.loads(out)
    assert code == 0 and [r["pressure_bar"] for r in table["rows"]] == pytest.approx([5.0, 6.0], abs=1e-3)
    assert table["meta"]["grid"]["pressures_bar"] == "5:6:1"  # as if given by --pressures
    code, out, _ = run(capsys, "table", "--config", cfg, "--pressures", "7:7:1", "--no-refine", "--format", "json",
                       "-q")
    assert code == 0 and [r["pressure_bar"] for r in json.loads(out)["rows"]] == pytest.approx([7.0], abs=1e-3)


def test_a_grid_the_command_refuses_names_the_sections_key(capsys, tmp_path):
    cfg = _config(tmp_path, 'depths = "0:1e6:1e5"\n')
    code, out, err = run(capsys, "table", "--config", cfg, "-q")
    assert code == 2 and out == "" and err.count("\n") == 1
    assert err.startswith(f"tpk-opt table: {cfg}: table.depths: outboard pressure")


def test_design_takes_its_grid_from_the_section(capsys, tmp_path, monkeypatch):
    import tpk_opt.sizing.launcher_design as launcher_design

    seen = {}

    def design(*args, **kwargs):
        seen.clear()
        seen.update(kwargs)
        raise launcher_design.InputError("free: stop here")

    monkeypatch.setattr(launcher_design, "design", design)
    cfg = _config(tmp_path, 'depths = "10:30:10"\ntemperatures = "280:300:10"\n')
    code, _, _ = run(capsys, "design", "--config", cfg, "--free", "stroke_m", "--minimize", "stroke_m")
    assert code == 2 and list(seen["depths_m"]) == [10.0, 20.0, 30.0] and "temperatures_k" not in seen
    code, _, _ = run(capsys, "design", "--config", cfg, "--free", "stroke_m", "--minimize", "stroke_m",
                     "--pressures", "4:5:1")
    assert list(seen["pressures_bar"]) == [4.0, 5.0] and "depths_m" not in seen


def test_check_says_where_the_table_does_not_cover_the_sections_range(capsys, tmp_path):
    table = tmp_path / "t.csv"
    code, _, _ = run(capsys, "table", "--pressures", "5:6:1", "--no-refine", "-o", table, "-q")
    assert code == 0
    cfg = _config(tmp_path, 'pressures = "4:6:1"\n')
    code, out, _ = run(capsys, "check", table, "--config", cfg, "--midpoints", "-q")
    assert code == 0 and out.splitlines()[-1].endswith("PASS")
    assert ("note: the table's rows span 39.66 ... 49.61 m, short of --config's [table] pressures = '4:6:1' "
            "(29.71 ... 49.61 m): the carrier has no setting outside the rows") in out
    code, out, _ = run(capsys, "check", table, "--config", cfg, "--midpoints", "-q", "--json")
    assert json.loads(out)["configured_range"]["covered"] is False
    cfg = _config(tmp_path, 'pressures = "5:6:1"\n', "covered.toml")
    code, out, _ = run(capsys, "check", table, "--config", cfg, "--midpoints", "-q")
    assert code == 0 and "note: the table's rows span" not in out


@pytest.mark.slow  # about 6 s: two reports, each with its complete check
def test_report_says_where_the_table_does_not_cover_the_sections_range(capsys, tmp_path):
    """The [table] section is read by report too (issue 46): its note is the check's, before its line."""
    table = tmp_path / "t.csv"
    assert run(capsys, "table", "--pressures", "5:6:1", "--no-refine", "-o", table, "-q")[0] == 0
    cfg = _config(tmp_path, 'pressures = "4:6:1"\n')
    code, out, _ = run(capsys, "report", table, "--config", cfg, "-o", tmp_path / "r.html", "-q")
    assert code == 0 and out.splitlines()[-1].startswith("report ") and out.splitlines()[-1].endswith("check PASS")
    assert out.startswith("note: the table's rows span 39.66 ... 49.61 m, short of --config's [table] pressures")
    code, out, _ = run(capsys, "report", table, "--config", cfg, "-o", tmp_path / "r2.html", "-q", "--json")
    assert json.loads(out)["configured_range"]["covered"] is False
