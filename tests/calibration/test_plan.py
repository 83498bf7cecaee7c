"""Test planning: the campaign that pins the fitted keys down best, checked against brute force and
against the spread of fits to simulated noisy campaigns."""
import dataclasses
import json

import numpy as np
import pytest
from conftest import run_cli as run

from tpk_opt import InputError, simulate
from tpk_opt.calibration.calibrate import calibrate
from tpk_opt.calibration.firings import Firing, Measurement, read_candidates
from tpk_opt.calibration.plan import grid_candidates, plan_firings

KEYS = ["valve_area_max_mm2", "stroke_m"]
STD = 0.1  # [m/s], one chronograph shot


@pytest.fixture(scope="module")
def candidates(launcher):
    return grid_candidates(launcher, pressures_bar=np.arange(2.0, 12.0, 1.0), motor_steps=[0, 1000, 2000])


@pytest.fixture(scope="module")
def plan(launcher, candidates):
    return plan_firings(launcher, candidates, KEYS, 6, std={"exit_speed_mps": STD})


def test_the_plan_pins_the_keys_down_better_than_an_even_spread(plan):
    assert plan.criterion < plan.even_criterion
    for key in KEYS:
        assert plan.standard_errors[key] < plan.even_standard_errors[key]
    # the table's steps move less too, at every depth the table sets
    moving = [(a, b) for a, b in zip(plan.step_errors, plan.even_step_errors) if a["status"] == "ok"]
    assert moving and all(a["steps_se"] < b["steps_se"] for a, b in moving)


def test_the_plan_reports_the_correlations_of_both_designs(plan):
    from tpk_opt.cli.planning import plan_text

    for corr in (plan.correlation, plan.even_correlation):
        assert np.allclose(corr, np.transpose(corr)) and np.allclose(np.diag(corr), 1.0)
    assert plan.to_dict()["even_correlation"] == plan.even_correlation
    line = next(x for x in plan_text(plan, KEYS).splitlines() if "valve_area_max_mm2 ~ stroke_m" in x)
    assert line.split()[-2:] == [f"{c[0][1]:+.3f}" for c in (plan.correlation, plan.even_correlation)]


def test_an_instant_opening_carries_no_information_about_the_opening_time(launcher):
    # v(T) - v(0) grows as T^2: the one-sided slope over T is proportional to T, its limit at 0 is 0
    slopes = [(simulate(launcher.replace(opening_time_s=t), 2.0, launcher.valve_area_max_mm2).exit_speed_mps
               - simulate(launcher, 2.0, launcher.valve_area_max_mm2).exit_speed_mps) / t for t in (1e-4, 1e-3)]
    assert slopes[0] / slopes[1] == pytest.approx(0.1, rel=0.05)
    with pytest.raises(InputError, match="instant opening"):
        plan_firings(launcher, [], ["valve_area_max_mm2", "opening_time_s"], 3)


@pytest.mark.parametrize("criterion", ["d", "table"])
@pytest.mark.parametrize("how", ["worst", "average"])
def test_the_next_firing_minimises_the_criterion_over_the_corners(criterion, how):
    # random informations at three corners: with firings already made, choose's one firing is the brute
    # force's best candidate, for either criterion and either robust rule
    from tpk_opt.calibration.plan import _criterion, choose

    rng = np.random.default_rng(3)
    rows = rng.normal(size=(3, 12, 2, 3))  # corner, candidate, two measured figures, three keys
    infos = [np.einsum("cfi,cfj->cij", r, r) for r in rows]
    bases = [np.eye(3) * 0.1 + np.outer(v, v) for v in rng.normal(size=(3, 3))]
    weights = [np.outer(g, g) + np.outer(h, h) for g, h in rng.normal(size=(3, 2, 3))]
    scores = [[_criterion(criterion, b + i[c], w) for i, b, w in zip(infos, bases, weights)] for c in range(12)]
    scores = [max(s) if how == "worst" else np.mean(s) for s in scores]
    picked, _ = choose(infos, bases, weights, 1, criterion, how)
    assert picked == [int(np.argmin(scores))] and sorted(scores)[0] < sorted(scores)[1]


@pytest.mark.parametrize("flag", ["--data", "--candidates", "--config"])
def test_cli_the_plan_never_overwrites_its_inputs(capsys, tmp_path, flag):
    from pathlib import Path

    examples = Path(__file__).resolve().parents[2] / "examples"
    source = examples / {"--data": "test_firings.csv", "--candidates": "test_firings.csv",
                         "--config": "launcher.toml"}[flag]
    path = tmp_path / "input"
    path.write_bytes(source.read_bytes())
    code, _, err = run(capsys, "calibrate", "--plan", "3", flag, str(path), "-o", str(path), "-q")
    assert code == 2 and "argument -o:" in err and f"is the same file as {flag}" in err and err.count("\n") == 1, err
    assert path.read_bytes() == source.read_bytes()


def _speed(launcher, firing, **change):
    la = launcher.replace(**firing.launcher_values, **change)
    area = la.valve_area_max_mm2 if firing.valve is None else float(la.area_at_steps_mm2(firing.valve[1]))
    return simulate(la, firing.pressure_bar, area).exit_speed_mps


@pytest.mark.slow  # CI's budget: the default suite runs in 2 minutes
def test_the_next_firing_is_the_one_a_brute_force_search_picks(launcher, candidates):
    # two firings made already; the plan's next one must maximise det(F0 + F_c) over the candidates,
    # each information computed here by central differences of the adaptive simulation
    data = [Firing(1, 2.0, measured={"exit_speed_mps": Measurement(32.4, STD)}),
            Firing(2, 3.0, measured={"exit_speed_mps": Measurement(31.1, STD)})]
    steps = {"valve_area_max_mm2": 1e-3, "stroke_m": 1e-5}

    def row(firing):
        return np.array([(_speed(launcher, firing, **{k: getattr(launcher, k) + h})
                          - _speed(launcher, firing, **{k: getattr(launcher, k) - h})) / (2 * h) / STD
                         for k, h in steps.items()])

    f0 = sum(np.outer(r, r) for r in map(row, data))
    scores = [np.linalg.slogdet(f0 + np.outer(r, r))[1] for r in map(row, candidates)]
    best = candidates[int(np.argmax(scores))]
    nxt = plan_firings(launcher, candidates, KEYS, 1, std={"exit_speed_mps": STD}, data=data).firings[0]
    assert (nxt.pressure_bar, nxt.valve) == (best.pressure_bar, best.valve)
    assert sorted(scores)[-1] > sorted(scores)[-2]  # a unique best: the comparison means something


def test_bad_plans_are_one_line_errors(launcher, candidates):
    with pytest.raises(InputError, match="1 firing"):
        plan_firings(launcher, candidates, KEYS, 1)
    with pytest.raises(InputError, match="--plan 0"):
        plan_firings(launcher, candidates, KEYS, 0)


@pytest.mark.slow  # CI's budget: the default suite runs in 2 minutes
def test_cli_writes_a_plan_to_fill_in_and_the_filled_plan_calibrates(capsys, tmp_path, launcher):
    out = tmp_path / "plan.csv"
    code, text, err = run(capsys, "calibrate", "--plan", "4", "--valve-steps", "0:2000:1000", "--measure",
                          "exit_speed_mps,peak_pressure_bar", "--std", "peak_pressure_bar=0.3", "-o", str(out),
                          "--json", "-q")
    assert code == 0, err
    data = json.loads(text)
    assert len(data["firings"]) == 4 and set(data["standard_errors"]) == set(KEYS)
    planned = read_candidates(out)
    assert [f.pressure_bar for f in planned] == [f["pressure_bar"] for f in data["firings"]]
    # fill the plan with the model's own figures: the fit recovers the configured values
    lines = out.read_text().splitlines()
    header = lines[2].split(",")
    filled = lines[:3]
    for f, line in zip(planned, lines[3:]):
        cells = line.split(",")
        steps = f.valve[1] if f.valve else 0
        r = simulate(launcher, f.pressure_bar, float(launcher.area_at_steps_mm2(steps)))
        cells[header.index("exit_speed_mps")] = repr(r.exit_speed_mps)
        cells[header.index("peak_pressure_bar")] = repr(r.peak_pressure_bar)
        filled.append(",".join(cells))
    out.write_text("\n".join(filled) + "\n")
    code, text, err = run(capsys, "calibrate", "--data", str(out), "--json", "-q")
    assert code == 0, err
    assert json.loads(text)["fitted"]["stroke_m"] == pytest.approx(launcher.stroke_m, rel=1e-6)


@pytest.mark.parametrize("argv, fragment", [
    (["--plan", "3", "--std", "speed=0.1"], "argument --std: expected NAME=VALUE"),
    (["--plan", "3", "--measure", "speed"], "argument --measure: 'speed' is not one of"),
    (["--plan", "3", "--candidates", "x.csv", "--charges", "200:220:10"], "--candidates: not allowed with a grid"),
    (["--plan", "3", "--fit", "strok_m"], "argument --fit: strok_m: not a numeric"),
])
def test_cli_bad_plan_requests(capsys, argv, fragment):
    code, _, err = run(capsys, "calibrate", *argv, "-q")
    assert code == 2 and fragment in err, err


@pytest.mark.extended
def test_a_robust_plan_has_the_best_worst_corner(launcher, candidates, plan):
    from tpk_opt.calibration.plan import _score, candidate_information, corner_launchers, data_information

    robust = plan_firings(launcher, candidates, KEYS, 6, std={"exit_speed_mps": STD}, robust="worst")
    corners = corner_launchers(launcher)
    infos = [candidate_information(la, candidates, KEYS, ("exit_speed_mps",), {"exit_speed_mps": STD})[0]
             for la in corners]
    bases = [data_information(la, [], KEYS) for la in corners]
    weights = [np.zeros((2, 2))] * len(corners)
    worst_of_nominal = _score("d", infos, bases, plan.picked, weights, 0.0, "worst")
    assert robust.criterion <= worst_of_nominal + 1e-9


@pytest.mark.extended
def test_predicted_standard_errors_match_the_spread_of_simulated_campaigns(launcher, plan):
    # 100 campaigns of the planned firings, speeds with noise of the stated standard deviation (the
    # sample standard deviation of 100 draws is within 7 % of the true one at one sigma)
    rng = np.random.default_rng(5)
    exact = [dataclasses.replace(f, measured={"exit_speed_mps": Measurement(
        _speed(launcher, f), STD)}) for f in plan.firings]
    fits = []
    for _ in range(100):
        noisy = [dataclasses.replace(f, measured={"exit_speed_mps": Measurement(
            f.measured["exit_speed_mps"].value + rng.normal(0, STD), STD)}) for f in exact]
        fit = calibrate(launcher, noisy, KEYS, scan=False, intervals=False)
        fits.append([fit.fitted[k] for k in KEYS])
    spread = np.std(fits, axis=0, ddof=1)
    for key, s in zip(KEYS, spread):
        assert s == pytest.approx(plan.standard_errors[key], rel=0.2)


def test_a_plan_that_cannot_identify_its_keys_is_no_result(capsys, tmp_path):
    # fully open, the flow sees mu*A only: no firings of the grid separate them
    out = tmp_path / "p.csv"
    code, text, err = run(capsys, "calibrate", "--plan", "2", "--fit", "valve_area_max_mm2", "--fit",
                          "discharge_coefficient", "--json", "-o", str(out), "-q")
    assert code == 3 and not out.exists(), err
    data = json.loads(text)  # strict JSON: an infinite criterion is null
    assert data["status"] == "not-identifiable" and data["standard_errors"]["discharge_coefficient"] is None
    assert all(r["steps_se"] is None for r in data["step_errors"] if r["status"] == "ok")


@pytest.mark.parametrize("argv, fragment", [
    (["--plan", "3", "--charges", "0:10:5"], "argument --charges: 0: a charge must be above"),
    (["--plan", "3", "--valve-steps", "0:100000:50000"], "argument --valve-steps: 50000: a setting is a whole"),
    (["--plan", "3", "--valve-steps", "0.5:10:1"], "argument --valve-steps: 0.5: a setting is a whole"),
    (["--plan", "3", "--config-out", "c.toml"], "argument --config-out: not allowed with --plan"),
    (["--plan", "3", "--compare", "ideal"], "argument --compare: not allowed with --plan"),
    (["-o", "x.csv"], "argument -o: only with --plan"),
    (["--criterion", "table"], "argument --criterion: only with --plan"),
    (["--compare", ""], "argument --compare"),
    (["--compare", "friction", "--plot", "figs"], "argument --plot: not allowed with --compare"),
    (["--plan", "3", "--measure", ""], "argument --measure"),
    (["--plan", "3", "--fit", "opening_time_s"], "argument --fit: opening_time_s: at an instant opening"),
])
def test_cli_flags_that_would_be_ignored_or_cannot_be_served_are_refused(capsys, tmp_path, argv, fragment):
    code, _, err = run(capsys, "calibrate", *argv, "-q")
    assert code == 2 and fragment in err and err.count("\n") == 1, err


def test_the_tables_step_gradients_match_tables_rebuilt_with_the_key_moved(launcher):
    # the table criterion's d steps / d key (implicit function theorem at each row) against the rows'
    # continuous optima of two tables built with A_max moved by +-0.5 mm2 (central difference)
    from tpk_opt.calibration.plan import step_gradients
    from tpk_opt.tables.table import build_table

    pressures = [3.0, 6.0, 9.0]
    grads = step_gradients(launcher, build_table(launcher, pressures_bar=pressures, refine=False), KEYS)
    moved = [launcher.replace(valve_area_max_mm2=launcher.valve_area_max_mm2 + d) for d in (0.5, -0.5)]
    plus, minus = (build_table(la, pressures_bar=pressures, refine=False).rows for la in moved)
    for (row, g), up, down in zip(grads, plus, minus):
        fd = (float(moved[0].steps_at_area(up["optimal_area_mm2"]))
              - float(moved[1].steps_at_area(down["optimal_area_mm2"]))) / 1.0
        assert g[0] == pytest.approx(fd, rel=1e-3), row["pressure_bar"]
