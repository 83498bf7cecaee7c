"""The default check inside the cells of a 2-D table (tpk_opt.gate.cells): every lattice point bounded.

The figures come from a stand-in re-simulator whose peak overload and exit speed are analytic
functions of the depth, the temperature and the steps (so a violation can be put where the rows,
the edges and the centre do not see it), and from the default launcher for the cost on a real table.
"""
import math
from types import SimpleNamespace

import pytest

from tpk_opt import Launcher
from tpk_opt.config.carrier import carrier_steps_2d, depth_mm, temperature_dk
from tpk_opt.config.environment import depth_to_pressure_bar
from tpk_opt.core.status import PointKind, Status
from tpk_opt.gate.cells import cell_points

SEA = Launcher.default().sea
D_A, D_B, T_A, T_B = 40.0, 60.0, 280.0, 300.0  # one cell: 20 m x 20 K (20,000 mm x 200 dK)


def depth_of(pressure_bar):
    """The depth [m] of an outboard pressure, inverting the linear depth_to_pressure_bar."""
    p0, p1 = (float(depth_to_pressure_bar(d, *SEA)) for d in (0.0, 1.0))
    return (pressure_bar - p0) / (p1 - p0)


class FakeSim:
    """``launch(pressure, steps, temperature)`` -> figures of ``figure(depth [m], temperature [K], steps)``."""

    def __init__(self, figure, n_max=70.0, target=18.9):
        self.figure, self.n_max, self.calls = figure, n_max, []
        self.launcher = SimpleNamespace(target_speed_mps=target)

    def launch(self, pressure, steps, temperature=None):
        n, v = self.figure(depth_of(pressure), temperature, steps)
        self.calls.append((depth_of(pressure), temperature, steps))
        return SimpleNamespace(peak_overload_g=n, exit_speed_mps=v, success=v is not None)


def rows(status=Status.OK, counts=(1000, 1040, 600, 640)):
    out = []
    for (d, t), k in zip(((D_A, T_A), (D_A, T_B), (D_B, T_A), (D_B, T_B)), counts):
        out.append({"depth_m": d, "air_temperature_k": t, "motor_steps": k, "status": status})
    return out


def bump(d, t, centre=(45.0, 285.0), width=(8.0, 8.0), height=30.0):
    """A smooth bump as wide as the cell's first samples are apart (a feature narrower than that is not
    seen by a bound on samples, as along a column: docs/gate.md)."""
    return height * math.exp(-((d - centre[0]) / width[0]) ** 2 - ((t - centre[1]) / width[1]) ** 2)


def test_a_violation_inside_a_cell_that_its_rows_edges_and_centre_do_not_see_is_found():
    """A bump of 30 g a quarter of the way into the cell: the rows, the edges and the centre are under
    the limit (under 70 g), the carrier's point at the bump's top about 80 g. The bound of the cell
    simulates a point over the limit (which the gate then fails)."""
    def figure(d, t, k):
        return 50.0 + bump(d, t), 18.9

    sim = FakeSim(figure)
    specs = cell_points(sim, rows(), SEA, 0.1)
    assert all(spec.kind == PointKind.CELL_POINT for spec in specs)
    worst = max(figure(spec.depth, spec.temp, spec.steps)[0] for spec in specs)
    assert worst > 70.0
    for d, t in ((D_A, T_A), (D_B, T_B), (D_A, 0.5 * (T_A + T_B)), (0.5 * (D_A + D_B), 0.5 * (T_A + T_B))):
        assert figure(d, t, 0)[0] < 70.0  # the premise: the rows, the edges and the centre pass


def test_a_speed_that_sags_inside_a_cell_of_ok_rows_is_found():
    def figure(d, t, k):
        return 50.0, 18.9 - 0.01 * bump(d, t, centre=(55.0, 296.0))  # 0.3 m/s slow at its bottom

    sim = FakeSim(figure)
    specs = cell_points(sim, rows(), SEA, 0.1)
    assert min(figure(spec.depth, spec.temp, spec.steps)[1] for spec in specs) < 18.8
    assert all(spec.judge_speed and spec.both_ok for spec in specs)


def test_flat_figures_need_only_the_first_samples_and_the_steps_effect():
    """Where the figures are far inside the limits the cell costs its quarters' corners and the launches
    one step away that measure the staircase's jump: a handful of launches, not a scan."""
    sim = FakeSim(lambda d, t, k: (50.0 - 0.001 * k, 18.9 + 1e-6 * k))
    specs = cell_points(sim, rows(), SEA, 0.1)
    assert len(specs) == 5  # the centre and the four edge midpoints
    assert len(set(sim.calls)) <= 4 + 5 + 10


def test_the_points_are_the_carriers_own_steps_and_the_speed_is_not_judged_where_a_row_is_limited():
    def figure(d, t, k):
        return 60.0 + bump(d, t, height=15.0), 18.5

    table_rows = rows()
    table_rows[3]["status"] = Status.SPEED_LIMITED
    specs = cell_points(FakeSim(figure), table_rows, SEA, 0.1)
    assert specs and not any(spec.judge_speed for spec in specs)
    d_a, d_b, t_a, t_b = depth_mm(D_A), depth_mm(D_B), temperature_dk(T_A), temperature_dk(T_B)
    for spec in specs:
        assert spec.steps == carrier_steps_2d(depth_mm(spec.depth), temperature_dk(spec.temp), d_a, d_b, t_a, t_b,
                                              1000, 1040, 600, 640)


def test_a_cell_next_to_a_row_with_no_safe_setting_is_not_fired_in_and_not_judged():
    table_rows = rows()
    table_rows[0]["status"] = Status.NO_SAFE_SETTING
    sim = FakeSim(lambda d, t, k: (90.0, 18.9))
    assert cell_points(sim, table_rows, SEA, 0.1) == [] and sim.calls == []


@pytest.mark.parametrize("jump_g", [0.0, 0.4])
def test_the_staircase_jump_is_bounded_by_the_step_effect(jump_g):
    """Figures smooth in depth and temperature, 69.5 g at most, with a jump of ``jump_g`` every step:
    with no jump the first samples suffice; with 0.4 g a step the bound (twice the jump) could pass
    70 g, so the cell is split where its steps change."""
    def figure(d, t, k):
        return 69.0 + 0.5 * (D_B - d) / (D_B - D_A) + jump_g * (k % 2), 18.9

    sim = FakeSim(figure)
    specs = cell_points(sim, rows(), SEA, 0.1)
    if jump_g == 0.0:
        assert len(specs) == 5
    else:
        assert len(specs) > 5


def _rounding_figure(base_g, effect_g, counts=(1000, 1040, 600, 640)):
    """A peak overload of ``base_g`` everywhere at the interpolation before rounding, ``effect_g`` a step
    more where the carrier rounds up: the rows (whole counts) sit at ``base_g``, and only the rounding
    inside the cell moves the figure, by up to half a step either way (as where a table's rows hug the
    limit closer than one step's effect)."""
    d_a, d_b, t_a, t_b = depth_mm(D_A), depth_mm(D_B), temperature_dk(T_A), temperature_dk(T_B)

    def figure(d, t, k):
        u = carrier_steps_2d(depth_mm(d), temperature_dk(t), d_a, d_b, t_a, t_b, *counts, rounded=False)
        return base_g + effect_g * (u - k), 18.9  # fewer steps is more open: more overload
    return figure


def test_a_cell_whose_rounding_alone_breaks_the_limit_is_found_tread_by_tread():
    """Rows at 69.995 g, a step worth 0.02 g: where the carrier rounds to the more open count the point is
    up to 70.005 g. The rows, the edges' midpoints and the centre are at most 70 g less ... only the
    treads' ends see it."""
    figure = _rounding_figure(69.995, 0.02)
    sim = FakeSim(figure)
    specs = cell_points(sim, rows(status=Status.OVERLOAD_LIMITED), SEA, 0.1)
    assert max(figure(spec.depth, spec.temp, spec.steps)[0] for spec in specs) > 70.0


def test_a_cell_that_hugs_the_limit_closer_than_a_step_passes_at_a_bounded_cost():
    """The same with rows at 69.985 g: every lattice point is at most 69.995 g. No point over the limit
    is simulated, and the bound needs the treads' samples, not the lattice: the cell holds 20,000 x 200
    lattice points and 400 counts; its bound simulates about 21 a count (8,505), far under 0.5 % of the
    lattice."""
    figure = _rounding_figure(69.985, 0.02)
    sim = FakeSim(figure)
    specs = cell_points(sim, rows(status=Status.OVERLOAD_LIMITED), SEA, 0.1)
    assert max(figure(spec.depth, spec.temp, spec.steps)[0] for spec in specs) <= 70.0
    assert len(set(sim.calls)) < 0.005 * 20_000 * 200


def test_a_bump_along_a_tread_between_its_first_samples_is_found():
    """Rows hugging the limit (69.975 g, a step worth 0.02 g: bounded tread by tread) and a bump of
    0.02 g as wide as the cell's first samples are apart, centred between them (45 m, 285 K): every first
    sample of the cell and of every tread is under 70 g, the carrier's points at the bump's top where it
    rounds to the more open count are over it. A tread is split where its bound needs it."""
    rounding = _rounding_figure(69.975, 0.02)

    def figure(d, t, k):
        n, v = rounding(d, t, k)
        return n + bump(d, t, centre=(45.0, 285.0), width=(8.0, 8.0), height=0.02), v

    sim = FakeSim(figure)
    specs = cell_points(sim, rows(status=Status.OVERLOAD_LIMITED), SEA, 0.1)
    assert max(figure(spec.depth, spec.temp, spec.steps)[0] for spec in specs) > 70.0


def test_a_bump_between_the_cells_first_samples_shows_in_their_secants():
    """A bump of 25 g centred at 45 m, 290 K: symmetric about the cell's first samples along the
    temperature and halfway between two of them along the depth, so that the cell's four corners alone
    bound it at about 55 g; the first samples (at most 67 g) give the slopes that say otherwise, and the
    point at its top (75 g) is found."""
    def figure(d, t, k):
        return 50.0 + bump(d, t, centre=(45.0, 290.0), height=25.0), 18.9

    first = [(d, t) for d in (D_A, 0.5 * (D_A + D_B), D_B) for t in (T_A, 0.5 * (T_A + T_B), T_B)]
    assert max(figure(d, t, 0)[0] for d, t in first) < 70.0  # the premise: no first sample is over
    specs = cell_points(FakeSim(figure), rows(), SEA, 0.1)
    assert max(figure(spec.depth, spec.temp, spec.steps)[0] for spec in specs) > 70.0
