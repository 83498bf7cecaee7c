"""``check --every-step`` of a 2-D table (tpk_opt/gate/steps_2d.py): the carrier's runs, the
monotonicities the bounds rest on, every count of a cell certified, and a real point caught."""
import json
import random

import numpy as np
import pytest
from conftest import run_cli as run

from tpk_opt import simulate
from tpk_opt.config.tablefile import carrier_steps_2d, depth_mm, temperature_dk
from tpk_opt.gate.check import check_table
from tpk_opt.gate.resimulator import Resimulator
from tpk_opt.gate.steps import point_spec
from tpk_opt.gate.steps_2d import FAST_MPS, _strips, column_runs
from tpk_opt.tables.table import build_table

#: The module's checks share their launches (tests/conftest.py's shared_launches).
pytestmark = pytest.mark.usefixtures("shared_launches")

#: Hand-made cells ``(d_a, d_b, t_a, t_b, s_aa, s_ab, s_ba, s_bb)``: a saddle (the slope in depth
#: changes sign inside the cell), a constant cell, .5 ties of the rounding, steps rising and
#: falling with depth, a negative depth, large and 1-unit spans.
CELLS = [(0, 7, 0, 4, 0, 10, 10, 0), (100, 113, 50, 57, 5, 5, 5, 5), (0, 9, 0, 3, 3, 0, 0, 3),
         (10, 20, 0, 10, 7, 2, 4, 9), (0, 4, 0, 2, 1, 2, 2, 1), (0, 2, 0, 2, 0, 1, 1, 0), (-5, 3, 7, 8, 2, 9, 9, 2),
         (9817, 9830, 2780, 2783, 2712, 2721, 2393, 2403), (0, 1, 0, 1, 0, 5334, 5334, 0)]


def _random_cells(n, seed=1):
    rng = random.Random(seed)
    out = []
    for _ in range(n):
        d_a, t_a = rng.randint(-5, 50), rng.randint(0, 50)
        out.append((d_a, d_a + rng.randint(1, 30), t_a, t_a + rng.randint(1, 12),
                    *(rng.randint(0, 40) for _ in range(4))))
    return out


@pytest.mark.parametrize("cell", CELLS + _random_cells(60))
def test_the_runs_are_the_carriers_rule_and_tile_every_column_once(cell):
    d_a, d_b, t_a, t_b, *steps = cell
    temps, counts, lo, hi = column_runs(*cell)
    assert temps.tolist() == list(range(t_a, t_b + 1))
    for i, t in enumerate(temps):
        applied = {}
        for j, k in enumerate(counts):
            for d in range(lo[i, j], hi[i, j] + 1):
                assert d not in applied  # every millimetre once
                applied[d] = int(k)
        assert applied == {d: carrier_steps_2d(d, int(t), d_a, d_b, t_a, t_b, *steps) for d in range(d_a, d_b + 1)}


def test_the_runs_are_exact_where_int64_would_overflow():
    """A cell whose products would overflow int64 (a span of 1e14 mm) is computed in Python integers,
    still exactly: checked at both ends of every run and just outside."""
    cell = (0, 10 ** 14, 0, 3, 0, 5000, 3000, 1)
    temps, counts, lo, hi = column_runs(*cell)
    for i, t in enumerate(temps):
        for j in np.flatnonzero(lo[i] <= hi[i]):
            for d, inside in ((lo[i, j], True), (hi[i, j], True), (lo[i, j] - 1, False), (hi[i, j] + 1, False)):
                if cell[0] <= d <= cell[1]:
                    assert (carrier_steps_2d(int(d), int(t), *cell) == counts[j]) == inside


def test_fixed_setting_figures_rise_with_the_temperature_and_the_opening(launcher):
    """The properties the 2-D bounds rest on, beside the fall with depth
    (test_check.py::test_fixed_setting_figures_fall_with_depth): at a fixed outboard pressure and
    valve area the peak overload rises with the air temperature (hotter air at the same charge
    pressure flows faster) and with the area (everywhere), and so does the exit speed on the fast
    branch (above FAST_MPS), over the launcher's range of areas, pressures and 263-323 K."""
    areas = (5.0, 10.0, 12.7, 15.0, 25.0, 46.9351)
    temps = (263.0, 283.0, 303.0, 323.0)
    for p in (2.0, 6.5, 11.0):
        runs = [[simulate(launcher, p, a, air_temperature_k=t) for t in temps] for a in areas]
        for line in runs + [list(col) for col in zip(*runs)]:  # along the temperature, along the area
            assert all(a.peak_overload_g < b.peak_overload_g for a, b in zip(line, line[1:]))
            fast = [r.exit_speed_mps for r in line if r.success and r.exit_speed_mps > FAST_MPS]
            assert all(a < b for a, b in zip(fast, fast[1:]))


@pytest.fixture(scope="module")
def tiny(launcher, tmp_path_factory):
    """One cell, 10-11 m x 278-280 K, its rows on the target (39 step counts, 21 columns)."""
    table = build_table(launcher, depths_m=[10.0, 11.0], temperatures_k=[278.0, 280.0], refine=False)
    path = tmp_path_factory.mktemp("t2") / "t.csv"
    table.write(path)
    return table, path


def _lattice(table):
    """``{(steps, 0.1 K): (shallowest, deepest) mm}`` of the cell: where the carrier applies each count."""
    ((rows, units),), = _strips(table.rows)
    temps, counts, lo, hi = column_runs(*units, *(r["motor_steps"] for r in rows))
    return units, rows, {(int(k), int(t)): (int(lo[i, j]), int(hi[i, j])) for i, t in enumerate(temps)
                         for j, k in enumerate(counts) if lo[i, j] <= hi[i, j]}


def test_a_small_2d_table_passes_every_step_and_every_count_is_bounded(capsys, launcher, tiny):
    table, path = tiny
    code, out, _ = run(capsys, "check", path, "--every-step", "--json")
    rep = json.loads(out)
    assert code == 0 and rep["passed"] and rep["every_step"]
    points = rep["points"]
    assert rep["n_points"] == len(points) > 13  # 13 without --every-step
    units, rows, lattice = _lattice(table)
    steps = [r["motor_steps"] for r in rows]
    assert {k for k, _ in lattice} == set(range(min(steps), max(steps) + 1))  # 39 counts
    bounds = [p for p in points if p["kind"] == "step-bound"]
    leaves = {(p["motor_steps"], temperature_dk(p["air_temperature_k"])) for p in points
              if p["kind"] in ("step-shallow", "step-deep")}
    for figure in ("overload", "speed-max", "speed-min"):  # every count in every column, by each figure
        covered = set(leaves)
        for p in (p for p in bounds if p["bounds"]["figure"] == figure):
            b = p["bounds"]
            k_lo, k_hi = b["steps"]
            t_lo, t_hi = (temperature_dk(t) for t in b["air_temperature_k"])
            inside = {(k, t) for k, t in lattice if k_lo <= k <= k_hi and t_lo <= t <= t_hi}
            assert inside  # a bound covers points the carrier applies
            d_lo, d_hi = (depth_mm(d) for d in b["depth_m"])
            assert all(d_lo <= lattice[kt][0] and lattice[kt][1] <= d_hi for kt in inside)
            covered |= inside
        assert covered == set(lattice), figure
    # the bounds bound: the shallowest millimetre of some counts inside a speed bound's region
    sim = Resimulator(launcher, launcher.max_overload_g, robust=False)
    upper = next(p for p in bounds if p["bounds"]["figure"] == "speed-max")
    k_lo, k_hi = upper["bounds"]["steps"]
    t_lo, t_hi = (temperature_dk(t) for t in upper["bounds"]["air_temperature_k"])
    for (k, t), (d, _) in sorted(lattice.items()):
        if k_lo <= k <= k_hi and t_lo <= t <= t_hi and (k + t) % 7 == 0:
            res = sim.launch(point_spec("row", d / 1000.0, None, k, [], launcher.sea).pressure, k, t / 10.0)
            assert res.exit_speed_mps <= upper["exit_speed_mps"] and res.peak_overload_g <= upper["peak_overload_g"]
    code, out, _ = run(capsys, "check", path, "--every-step")
    what = "rows and the carrier's path at every millimetre and tenth of a kelvin, every step"
    assert code == 0 and f"{len(points)} points ({what})" in out
    assert f"note: every step: {len(bounds)} step-bound corners certify" in out and "bounds the" not in out


def test_a_point_inside_a_2d_cell_that_the_standard_points_miss_is_caught(launcher, tiny):
    """Under a limit lowered just below the peak of a point inside the cell (the shallowest
    millimetre of a count's run, in a column between the rows' temperatures) the rows, midpoints,
    cell centre and points along the temperature all pass (``--midpoints``); the default check's
    bound inside the cell (``cell-point``) and --every-step's step ends each find a point over the
    limit there, at the steps the carrier applies."""
    table, _ = tiny
    units, rows, lattice = _lattice(table)
    d_a, d_b, t_a, t_b = units
    sim = Resimulator(launcher, launcher.max_overload_g, robust=False)

    def peak(d, t, k):
        return sim.launch(point_spec("row", d / 1000.0, None, k, [], launcher.sea).pressure, k, t / 10.0)
    # candidates: in every column between the rows' temperatures, the count the carrier applies at the
    # deeper rows' depth, at the shallowest millimetre of its run (above that depth)
    inner = [(k, t) for (k, t), (lo, hi) in lattice.items() if t_a < t < t_b and hi == d_b and d_a < lo < d_b]
    k, t = max(inner, key=lambda kt: peak(lattice[kt][0], kt[1], kt[0]).peak_overload_g)
    limit = peak(lattice[k, t][0], t, k).peak_overload_g - 2e-4
    assert check_table(table, launcher, max_overload_g=limit, midpoints_only=True).passed
    steps = [r["motor_steps"] for r in rows]
    for every_step, kinds in ((False, {"cell-point"}), (True, {"cell-point", "step-shallow"})):
        report = check_table(table, launcher, max_overload_g=limit, every_step=every_step)
        bad = [p for p, _ in report.violations()]
        assert bad and {p.kind for p in bad} == kinds
        for p in bad:  # real carrier points, over the limit
            d, u = depth_mm(p.depth_m), temperature_dk(p.air_temperature_k)
            assert carrier_steps_2d(d, u, *units, *steps) == p.motor_steps and p.peak_overload_g > limit
            assert d_a < d < d_b and t_a < u < t_b
    assert (lattice[k, t][0], t) in {(depth_mm(p.depth_m), temperature_dk(p.air_temperature_k)) for p in bad}
