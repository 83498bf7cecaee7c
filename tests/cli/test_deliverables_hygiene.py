"""What a new user meets in the commands that hand a result on (issue 46): ``export`` refuses a table
whose structure ``check`` would refuse, in one line and before it simulates anything; ``montecarlo``
says first and plainly how many launches are over the limit."""
import json

import pytest
from conftest import SHIPPED_TABLE, edit_csv
from conftest import run_cli as run


def _without_a_declared_row(tmp_path):
    """The shipped table less its 49.61 m row, which meta.grid declares."""
    return edit_csv(SHIPPED_TABLE, tmp_path / "deleted.csv",
                    lambda header, rows: (header, [r for r in rows if r[0] != "49.61"]))


def _with_meta_limit(tmp_path, limit_g):
    """The shipped table with meta.limits.max_overload_g edited (its rows unchanged)."""
    lines = []
    for line in SHIPPED_TABLE.read_text().splitlines():
        if line.startswith("# meta: "):
            meta = json.loads(line[len("# meta: "):])
            meta["limits"]["max_overload_g"] = limit_g
            line = "# meta: " + json.dumps(meta, separators=(",", ":"))
        lines.append(line)
    path = tmp_path / "edited.csv"
    path.write_text("\n".join(lines) + "\n")
    return path


def _no_gate(monkeypatch):
    """The gate's simulation made to fail the test: a structural refusal comes before it."""
    from tpk_opt.gate import check, record  # noqa: F401 (record reads check_table's signature on import)

    def simulated(*args, **kwargs):
        raise AssertionError("export simulated a table check refuses by its structure alone")

    monkeypatch.setattr(check, "check_table", simulated)


@pytest.mark.parametrize("make, says", [
    (_without_a_declared_row, "meta.grid declares a row at depth 49.61 m that the table does not have"),
    (lambda tmp_path: _with_meta_limit(tmp_path, 90.0), "meta.limits.max_overload_g: table 90.0, configuration 70.0"),
])
@pytest.mark.parametrize("fmt", ["c", "json"])
def test_export_refuses_in_one_line_what_checks_structure_refuses(capsys, tmp_path, monkeypatch, make, says, fmt):
    table = make(tmp_path)
    _no_gate(monkeypatch)
    out = tmp_path / "tpk_valve_table.h"
    code, stdout, err = run(capsys, "export", table, "-o", out, "--format", fmt)
    assert code == 1 and stdout == "" and not out.exists()
    lines = err.splitlines()
    assert len(lines) == 1, err
    assert says in lines[0] and "nothing written" in lines[0] and str(table) in lines[0]


def test_export_json_of_a_structurally_failing_table_is_the_failure_object(capsys, tmp_path, monkeypatch):
    table = _without_a_declared_row(tmp_path)
    _no_gate(monkeypatch)
    code, stdout, err = run(capsys, "export", table, "-o", tmp_path / "t.h", "--json")
    assert code == 1 and not (tmp_path / "t.h").exists()
    payload = json.loads(stdout)
    assert payload["passed"] is False and payload["written"] is None
    assert payload["violations"] == ["table: meta.grid declares a row at depth 49.61 m that the table does not have"]


@pytest.mark.parametrize("make, says", [
    (_without_a_declared_row, "table: meta.grid declares a row at depth 49.61 m that the table does not have"),
    (lambda tmp_path: _with_meta_limit(tmp_path, 90.0),
     "table: meta.limits.max_overload_g: table 90.0, configuration 70.0"),
])
def test_check_finds_the_same_problems_export_names(capsys, tmp_path, make, says):
    """The rule is check's: the same line from ``check`` (which simulates the rest too)."""
    code, stdout, _ = run(capsys, "check", make(tmp_path), "--midpoints", "-q")
    assert code == 1 and says in stdout.splitlines()


@pytest.mark.parametrize("steps", [100, 600])  # at 10 bar: 100 steps puts 29 % of the launches over 70 g, 600 none
def test_montecarlo_says_first_how_many_launches_are_over_the_limit(capsys, steps):
    argv = ["montecarlo", "--pressure", "10", "--motor-steps", steps, "--samples", "400", "--workers", "1", "-q"]
    code, out, _ = run(capsys, *argv, "--json")
    res = json.loads(out)
    over = round(res["fraction_over_limit"] * res["samples"])
    assert code == 0 and (over > 100 if steps == 100 else over == 0)
    code, out, _ = run(capsys, *argv)
    first, *rest = out.splitlines()
    low, high = (f"{100 * f:.3g} %" for f in res["fraction_over_limit_ci95"])
    if over:
        assert first == (f"over the 70 g limit: {100 * res['fraction_over_limit']:.3g} % of the launches ({over} of "
                         f"400; 95 % interval {low} ... {high})")
    else:
        assert first == f"over the 70 g limit: none of the 400 launches (95 % interval {low} ... {high})"
    assert not any("over the limit" in line for line in rest)  # said once, first


def test_montecarlos_figure_is_titled_with_the_depth_asked_for(capsys, tmp_path, monkeypatch):
    from tpk_opt.deliverables import figure_sets

    titles, drawn = [], figure_sets.plot_montecarlo

    def plot(*args, **kwargs):
        fig, ax = drawn(*args, **kwargs)
        titles.append(ax.get_title())
        return fig, ax

    monkeypatch.setattr(figure_sets, "plot_montecarlo", plot)
    code, out, err = run(capsys, "montecarlo", "--depth", "50", "--motor-steps", "1500", "--samples", "40",
                         "--workers", "1", "--json", "--plot", tmp_path)
    assert code == 0, err
    pressure = json.loads(out)["pressure_bar"]
    assert titles == [f"50 m ({pressure:.4g} bar outboard): launches drawn from the tolerance box"]
    assert (tmp_path / "montecarlo.png").is_file()
