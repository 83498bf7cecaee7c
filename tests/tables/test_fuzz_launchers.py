"""Fuzzing: valid but unusual launchers (and model variants) through simulate, optimize and a 3-row table.

Every case must end in a result with an honest status or a one-line tpk_opt error (never a
traceback of another kind), with mass and energy conserved, and its table gated
(:func:`assert_gate_agrees`). 4 seeded cases of the seed model run by default; the slow job runs
2 more and 6 with the model variants (friction, wall heat), half of them with refined tables
(``TPK_OPT_FUZZ_CASES`` sets how many; 12 passed gated in one run), and real-gas air on request
(``TPK_OPT_FUZZ_REAL_AIR_CASES``);
every case that once failed is kept in ``fuzz_regressions.json`` and runs in the slow job (CI).
"""
import json
import math
import os
from pathlib import Path

import numpy as np
import pytest

from tpk_opt import Launcher, TpkError, build_table, check_table, optimize, simulate
from tpk_opt.core.errors import SolverError
from tpk_opt.core.status import Status

REGRESSIONS = Path(__file__).parent / "fuzz_regressions.json"


def random_launcher(seed, variants=True):
    """A valid launcher drawn log-uniformly over wide ranges (calibers, masses, volumes, gases...),
    with the model variants (friction, wall heat, real-gas air) drawn too unless ``variants`` is
    False."""
    rng = np.random.default_rng(seed)

    def log_uniform(lo, hi):
        return float(math.exp(rng.uniform(math.log(lo), math.log(hi))))

    gas = [(1.4, 287.0), (1.667, 2077.0), (1.3, 189.0), (1.4, 297.0)][int(rng.integers(4))]  # air, He, CO2, N2
    config = {
        "launcher": {"caliber_m": log_uniform(0.03, 0.6), "vehicle_mass_kg": log_uniform(0.5, 2000.0),
                     "cylinder_volume_m3": log_uniform(2e-4, 0.2), "cylinder_pressure_bar": log_uniform(15.0, 400.0),
                     "chamber_volume_m3": log_uniform(1e-5, 0.05), "stroke_m": log_uniform(0.2, 8.0),
                     "valve_area_max_mm2": log_uniform(1.0, 2e4), "air_temperature_k": rng.uniform(250.0, 330.0),
                     "discharge_coefficient": rng.uniform(0.6, 1.0)},
        "gas": {"gamma": gas[0], "gas_constant_j_kg_k": gas[1]},
        "mission": {"target_speed_mps": log_uniform(2.0, 60.0), "max_overload_g": log_uniform(5.0, 500.0)},
        "tolerances": {"cylinder_pressure_bar": 1.0, "air_temperature_k": 5.0, "vehicle_mass_kg": 0.0,
                       "discharge_coefficient": 0.0},
    }
    # the model variants, drawn after the rest so that the older cases keep their launchers: friction
    # up to about the force of 2 bar on the piston, and wall heat (real-gas air: real_air_launcher)
    caliber = config["launcher"]["caliber_m"]
    if not variants:
        return config
    if rng.uniform() < 0.3:
        config["launcher"]["friction_force_n"] = log_uniform(1.0, 2e5 * math.pi * caliber ** 2 / 4)
    if rng.uniform() < 0.3:
        body = config["launcher"]
        body["wall_heat_transfer_w_m2_k"] = log_uniform(1.0, 3000.0)
        # the wetted areas of the drawn volumes: a cylinder three diameters long, the chamber a tube
        # of the caliber
        diameter = (4.0 * body["cylinder_volume_m3"] / (3.0 * math.pi)) ** (1.0 / 3.0)
        piston = math.pi * caliber ** 2 / 4
        body["cylinder_wall_area_m2"] = 3.5 * math.pi * diameter ** 2
        body["chamber_wall_area_m2"] = 2.0 * piston + math.pi * caliber * body["chamber_volume_m3"] / piston
    return config


def real_air_launcher(seed):
    """A fuzzed launcher of real-gas air (its gas keys replaced by the equation of state)."""
    config = random_launcher(seed)
    config["gas"] = {"equation_of_state": "real-air"}
    return config


def _one_line(exc):
    return isinstance(exc, TpkError) and "\n" not in str(exc) and str(exc)


def gated_rows(table, la):
    """The gate's verdict on every row of ``table`` (a list of violation lists, one per row): its
    stated figures and what its status claims, verified by the gate's own re-simulation
    (:mod:`tpk_opt.gate.claims`), and its peak overload against the limit.

    The gate's search for a better safe setting is left out (about 20 adaptive launches a point,
    and one launch of a fuzzed launcher takes up to a minute: ``TPK_OPT_FUZZ_GATE=full`` runs
    ``check_table`` itself on every case instead).
    """
    from tpk_opt.config.tablefile import validate
    from tpk_opt.gate.check import _RowContext
    from tpk_opt.gate.claims import stated_figure_violations, status_violations
    from tpk_opt.gate.points import check_points
    from tpk_opt.gate.resimulator import Resimulator

    sim = Resimulator(la, la.max_overload_g, robust=False)
    out = []
    for spec in check_points(validate(table, la), la.sea):
        if spec.kind != "row":
            continue
        row = spec.row
        try:
            launch = sim.launch(spec.pressure, spec.steps, spec.temp)
        except SolverError as exc:  # the gate fails such a point (check_table: "cannot re-simulate")
            out.append([f"the gate cannot re-simulate this point: {exc}"])
            continue
        found = stated_figure_violations(row, launch) + status_violations(row, launch, _RowContext(sim, spec))
        if launch is not None and launch.peak_overload_g > la.max_overload_g:
            found.append(f"peak overload {launch.peak_overload_g:.3f} g exceeds the limit {la.max_overload_g:g} g")
        out.append(found)
    return out


def _unservable(row, la):
    """Whether a row states that no setting is safe there (the gate fails it on the limit, honestly):
    ``no-safe-setting`` (whose steps the carrier never applies), ``closure-limited``, or ``no-exit`` at
    the most closed step that opens."""
    return row["status"] in (Status.NO_SAFE_SETTING, Status.CLOSURE_LIMITED) or (
        row["status"] == Status.NO_EXIT and row["motor_steps"] == la.max_motor_steps - 1)


def assert_gate_agrees(table, la, refine):
    """Every row's claims hold in the gate's re-simulation (a row that says no setting is safe fails on
    the limit alone); with ``TPK_OPT_FUZZ_GATE=full`` the whole ``check_table``, whose midpoints
    must pass too where the table was refined."""
    if os.environ.get("TPK_OPT_FUZZ_GATE") == "full":
        report = check_table(table, la)
        assert not report.problems, report.problems
        for p in report.points:
            row = next((r for r in table.rows if p.kind == "row" and r["depth_m"] == p.depth_m), None)
            excused = row is not None and (_unservable(row, la) or row["status"] == Status.SOLVER_FAILED)
            if p.kind == "row" or refine:
                assert p.passed or excused, (p.kind, p.depth_m, p.violations)
        return
    for row, found in zip(table.rows, gated_rows(table, la)):
        if row["status"] == Status.SOLVER_FAILED:  # states no figures; the gate always fails it
            assert any(v.startswith("status solver-failed") for v in found), found
            continue
        if _unservable(row, la):
            found = [v for v in found if not v.startswith("peak overload")]
        assert not found, (row["depth_m"], row["status"], found)


def run_case(config, refine=True):
    """simulate at two depths, optimize at one, a 3-row table (refined unless ``refine`` is False),
    gated (:func:`assert_gate_agrees`); returns what happened (for messages)."""
    la = Launcher.from_dict(config, source="fuzz case")
    top = la.cylinder_pressure_bar
    pressures = [p for p in (1.5, 0.3 * top, 0.7 * top) if 1.05 < p < top]
    done = []
    for p in pressures[:2]:
        try:
            r = simulate(la, p)
        except TpkError as exc:
            assert _one_line(exc), exc
            done.append(f"simulate {p:.3g} bar: error {exc}")
            continue
        assert r.status in ("ok", "no-exit") and r.mass_residual < 1e-6 and r.energy_residual < 1e-6
        assert r.peak_overload_g >= 0 and (r.exit_speed_mps is None or r.exit_speed_mps > 0)
        done.append(f"simulate {p:.3g} bar: {r.status}")
    try:
        s = optimize(la, pressures[0], resimulate=False)
        assert isinstance(s.status, Status)
        done.append(f"optimize: {s.status}")
    except TpkError as exc:
        assert _one_line(exc), exc
    try:
        t = build_table(la, pressures_bar=pressures, refine=refine)
        assert len(t.rows) >= len(pressures) and all(isinstance(r["status"], Status) for r in t.rows)
        done.append("table: " + ", ".join(str(r["status"]) for r in t.rows))
    except TpkError as exc:
        assert _one_line(exc), exc
        return done
    assert_gate_agrees(t, la, refine)
    return done


def _regressions():
    return json.loads(REGRESSIONS.read_text()) if REGRESSIONS.exists() else []


#: Fuzzed launchers of the default run (the seed model, tables exactly as requested: 1-12 s each since
#: the builder confirms every row that misses the target with adaptive launches, which extreme
#: launchers make slow). Seeds 0 and 1 run in the slow job (one adaptive launch of theirs takes up to
#: a minute, and gating their rows 10-40 s), and so do 4 and 5 (the default suite's time).
DEFAULT_SEEDS = range(2, 4)
#: Of those, the seeds whose deep rows stall in the tube: followed to their end (tpk_opt.model.stall), the
#: rows are set from adaptive launches (about 40 s): with -m extended.
STALLING_SEEDS = (2,)
#: Seeds of slow launches, with -m extended (4 and 5 were in the slow job: their launches stall and, followed
#: to their end, took minutes in it; 0 and 1, 26-30 s each before the stalls were followed).
SLOW_SEED_MODEL_SEEDS = (4, 5)
EXTENDED_SLOW_SEEDS = (0, 1)


@pytest.mark.parametrize("seed", [pytest.param(s, marks=pytest.mark.extended) if s in STALLING_SEEDS else s
                                  for s in DEFAULT_SEEDS])
def test_fuzzed_launchers(seed):
    """The default run's cases: the seed model, unrefined tables (a variant can make one case cost
    a minute: a wall-heated launch that never exits runs to its time limit); the slow job draws the
    variants and refines."""
    run_case(random_launcher(seed, variants=False), refine=False)


@pytest.mark.slow
@pytest.mark.parametrize("seed", range(int(os.environ.get("TPK_OPT_FUZZ_REAL_AIR_CASES", "0"))))
def test_fuzzed_real_air_launchers(seed):
    """Real-gas air over the same wide ranges (none by default, for CI's time: case 0 took 415 s here
    since its rows are confirmed and gated on adaptive launches, its equation of state ~80x the
    ideal gas's; ``TPK_OPT_FUZZ_REAL_AIR_CASES=1`` or more)."""
    run_case(real_air_launcher(1000 + seed), refine=False)


#: Fuzzed launchers of the slow job (``TPK_OPT_FUZZ_CASES=400 python -m pytest -m slow -n 2`` for more);
#: every second one refines its table.
SLOW_CASES = int(os.environ.get("TPK_OPT_FUZZ_CASES", "4"))
#: Of those, the ones beyond CI's budget (12-72 s each): run with -m extended.
EXTENDED_CASES = (7, 8, 9)


@pytest.mark.parametrize("seed", [pytest.param(s, marks=pytest.mark.extended)
                                  for s in SLOW_SEED_MODEL_SEEDS + EXTENDED_SLOW_SEEDS])
def test_fuzzed_launchers_of_slow_launches(seed):
    run_case(random_launcher(seed, variants=False), refine=False)


@pytest.mark.parametrize("seed", [pytest.param(s, marks=pytest.mark.extended if s in EXTENDED_CASES
                                               else pytest.mark.slow) for s in range(6, 6 + SLOW_CASES)])
def test_fuzzed_launchers_many(seed):
    run_case(random_launcher(seed), refine=seed % 2 == 0)


#: Regression cases beyond CI's budget (``-m extended``): the closure case's refined, confirmed and
#: gated table costs about 100 s.
EXTENDED_REGRESSIONS = ("the scan returned a closure-limited opening", "refinement inserted rows without bound")


def _regression_params():
    return [pytest.param(c, id=c["why"][:40], marks=[pytest.mark.extended] if c["why"].startswith(
        EXTENDED_REGRESSIONS) else [pytest.mark.slow]) for c in _regressions()]


@pytest.mark.parametrize("case", _regression_params())
def test_cases_that_once_failed(case):
    """Refined tables of extreme launchers (17-21 s each here) in the slow job, which CI runs on every
    change; the closure case (about 100 s) with ``-m extended``."""
    run_case(case["config"])
