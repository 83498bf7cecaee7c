"""The carrier's contract (tpk_opt.config.carrier) against brute force and exact rational arithmetic,
and the builder, the gate and the firmware deriving the same points and steps from it (issue 45).

Every reference here is computed independently: the midpoint as the integer nearest the middle found
by search, the rounding with :class:`fractions.Fraction`, the bilinear rule as two linear
interpolations in exact arithmetic. All of it runs in well under a second.
"""
import math
import random
from fractions import Fraction

import numpy as np
import pytest

from tpk_opt.config import carrier
from tpk_opt.config.carrier import (
    DK_PER_K,
    MM_PER_M,
    bilinear_weights,
    carrier_steps,
    carrier_steps_2d,
    depth_mm,
    dk_to_k,
    floor_depth_m,
    linear_weights,
    midpoint,
    midpoint_depth_m,
    mm_to_m,
    round_depth_m,
    round_half_up,
    round_temperature_k,
    temperature_dk,
)
from tpk_opt.core.status import Status

SEA = (1025.0, 1.01325)
HALF = Fraction(1, 2)


def _half_up(q):
    """``q`` rounded half up (exact): the reference of :func:`round_half_up`."""
    return math.floor(q + HALF)


def _middle(a, b, everywhere=False):
    """The integer nearest ``(a + b) / 2``, the lower on a tie, by search: over every integer from ``a`` to
    ``b`` (``everywhere``), else over the few about the exact middle."""
    if everywhere:
        candidates = range(min(a, b), max(a, b) + 1)
    else:
        middle = Fraction(a + b, 2)
        candidates = range(math.floor(middle) - 2, math.ceil(middle) + 3)
    return min(candidates, key=lambda x: (abs(2 * x - a - b), x))


def _linear(x, x_a, s_a, x_b, s_b):
    return Fraction(s_a) + Fraction((s_b - s_a) * (x - x_a), x_b - x_a)


def _bilinear(d, t, d_a, d_b, t_a, t_b, s_aa, s_ab, s_ba, s_bb):
    """Along the temperature at both row depths, then along the depth (exact)."""
    at_a, at_b = _linear(t, t_a, s_aa, t_b, s_ab), _linear(t, t_a, s_ba, t_b, s_bb)
    return at_a + (at_b - at_a) * Fraction(d - d_a, d_b - d_a)


# ----------------------------------------------------------------------------- the contract alone
def test_midpoint_is_the_integer_nearest_the_middle_the_lower_on_a_tie():
    rng = random.Random(45)
    pairs = [(rng.randint(-3000, 3000), rng.randint(-3000, 3000)) for _ in range(400)]
    pairs += [(a, a + g) for a in (0, 1, 9817, -7) for g in range(0, 5)]
    for a, b in pairs:
        assert midpoint(a, b) == _middle(a, b, everywhere=True) == _middle(a, b), (a, b)


def test_round_half_up_is_exact_for_any_integers():
    rng = random.Random(1)
    cases = [(rng.randint(-10 ** 6, 10 ** 6), rng.randint(1, 2000)) for _ in range(3000)]
    cases += [(k, 2) for k in range(-7, 8)] + [(2 ** 70 + 1, 2), (-(2 ** 70) - 1, 2), (3 * 10 ** 30, 7)]
    for num, den in cases:
        assert round_half_up(num, den) == _half_up(Fraction(num, den)), (num, den)


def test_the_1d_rule_is_the_rows_interpolation_rounded_half_up():
    rng = random.Random(2)
    for _ in range(300):
        x_a = rng.randint(0, 200_000)
        x_b = x_a + rng.randint(1, 3000)
        s_a, s_b = rng.randint(0, 5334), rng.randint(0, 5334)
        assert carrier_steps(x_a, x_a, s_a, x_b, s_b) == s_a and carrier_steps(x_b, x_a, s_a, x_b, s_b) == s_b
        for x in {rng.randint(x_a, x_b) for _ in range(20)} | {midpoint(x_a, x_b)}:
            exact = _linear(x, x_a, s_a, x_b, s_b)
            assert carrier_steps(x, x_a, s_a, x_b, s_b) == _half_up(exact)
            assert carrier_steps(x, x_a, s_a, x_b, s_b, rounded=False) == pytest.approx(float(exact), abs=1e-9)
            w = linear_weights(x, x_a, x_b)
            assert min(w) >= 0 and sum(w) == x_b - x_a


def test_the_2d_rule_is_the_bilinear_interpolation_rounded_half_up_and_the_1d_rule_on_its_edges():
    rng = random.Random(3)
    for _ in range(200):
        d_a, t_a = rng.randint(0, 100_000), rng.randint(2000, 3500)
        d_b, t_b = d_a + rng.randint(1, 20_000), t_a + rng.randint(1, 400)
        s = [rng.randint(0, 5334) for _ in range(4)]
        for _ in range(10):
            d, t = rng.randint(d_a, d_b), rng.randint(t_a, t_b)
            exact = _bilinear(d, t, d_a, d_b, t_a, t_b, *s)
            assert carrier_steps_2d(d, t, d_a, d_b, t_a, t_b, *s) == _half_up(exact)
            assert carrier_steps_2d(d, t, d_a, d_b, t_a, t_b, *s, rounded=False) == pytest.approx(float(exact))
            w = bilinear_weights(d, t, d_a, d_b, t_a, t_b)
            assert min(w) >= 0 and sum(w) == (d_b - d_a) * (t_b - t_a)
            # on an edge of the cell the bilinear rule is the linear one
            assert carrier_steps_2d(d, t_a, d_a, d_b, t_a, t_b, *s) == carrier_steps(d, d_a, s[0], d_b, s[2])
            assert carrier_steps_2d(d_b, t, d_a, d_b, t_a, t_b, *s) == carrier_steps(t, t_a, s[2], t_b, s[3])


def test_the_units_and_their_inverses():
    assert (MM_PER_M, DK_PER_K) == (1000, 10)
    rng = random.Random(4)
    for k in [0, 1, -1, 9817, 99353, 10 ** 7] + [rng.randint(-10 ** 7, 10 ** 7) for _ in range(2000)]:
        assert depth_mm(mm_to_m(k)) == k and temperature_dk(dk_to_k(k)) == k
        assert mm_to_m(k) == k / 1000 and dk_to_k(k) == k / 10  # what the gate wrote inline before
        assert isinstance(mm_to_m(np.int64(k)), float) and mm_to_m(np.int64(k)) == mm_to_m(k)
    assert depth_mm(9.8175) is None and temperature_dk(293.2) == 2932 and temperature_dk(293.15) is None


def test_rounding_to_the_carriers_units():
    rng = random.Random(5)
    values = [rng.uniform(0, 1000) for _ in range(3000)] + [9.8165, 0.0005, 12.3454999, 0.0]
    rounded = round_depth_m(np.array(values))
    for x, r in zip(values, rounded):
        assert round_depth_m(x) == r  # the table's array and a single depth alike
        mm = depth_mm(r)
        assert mm is not None and abs(mm - x * MM_PER_M) <= 0.5 + 1e-6
        f = floor_depth_m(x)
        assert depth_mm(f) is not None and x * MM_PER_M - 1 - 1e-6 <= depth_mm(f) * 1.0 <= x * MM_PER_M + 1e-6
        t = round_temperature_k(200 + x / 10)
        assert temperature_dk(t) is not None and abs(t - (200 + x / 10)) <= 0.05 + 1e-9
    assert round_depth_m(0.0625) == 0.063 and round_temperature_k(293.25) == 293.3  # a half, exactly: up


def test_midpoint_depth_is_the_midpoint_in_whole_millimetres():
    rng = random.Random(6)
    for _ in range(3000):
        a = rng.randint(0, 10 ** 6)
        b = a + rng.randint(1, 10 ** 5)
        m = midpoint_depth_m(mm_to_m(a), mm_to_m(b))
        assert depth_mm(m) == _middle(a, b)
        assert m == math.floor(0.001 * ((a + b) // 2) * 1000 + 0.5) / 1000  # the builder's rule before


# ----------------------------------------------------------------------------- builder, gate and firmware
def _random_1d(rng, span_mm=55_000):
    depths = sorted(rng.sample(range(5_000, 5_000 + span_mm), rng.randint(2, 6)))
    return [{"depth_m": mm_to_m(d), "motor_steps": rng.randint(0, 3000), "status": Status.OK} for d in depths]


def _random_2d(rng):
    """A grid whose depths lie at least 2 mm and temperatures at least 0.2 K apart (the builder leaves no
    point between closer ones)."""
    depths = sorted(rng.sample(range(5_000, 30_000, 2), rng.randint(2, 4)))
    temps = sorted(rng.sample(range(2700, 3200, 2), rng.randint(2, 3)))
    return [{"depth_m": mm_to_m(d), "air_temperature_k": dk_to_k(t), "motor_steps": rng.randint(0, 3000),
             "status": Status.OK} for d in depths for t in temps]


def test_the_gate_and_the_builder_judge_the_same_midpoints_at_the_carriers_steps():
    from tpk_opt.gate.points import check_points
    from tpk_opt.tables.refine import midpoint_m

    rng = random.Random(7)
    for _ in range(40):
        rows = _random_1d(rng)
        got = [(p.depth, p.steps) for p in check_points(rows, SEA) if p.kind == "midpoint"]
        want = []
        for a, b in zip(rows, rows[1:]):
            d_a, d_b = depth_mm(a["depth_m"]), depth_mm(b["depth_m"])
            m = _middle(d_a, d_b)
            want.append((m / 1000, _half_up(_linear(m, d_a, a["motor_steps"], d_b, b["motor_steps"]))))
            assert midpoint_m(a["depth_m"], b["depth_m"]) == m / 1000
        assert got == want


def test_the_firmware_applies_the_rule_at_every_millimetre_and_the_gates_steps_between_rows():
    from tpk_opt.deliverables.firmware import integer_rows, motor_steps
    from tpk_opt.gate.steps import step_depths

    rng = random.Random(8)
    for _ in range(15):
        rows = _random_1d(rng, span_mm=1500)
        depths, steps = integer_rows(rows)
        for a, b in zip(rows, rows[1:]):
            d_a, d_b, s_a, s_b = depth_mm(a["depth_m"]), depth_mm(b["depth_m"]), a["motor_steps"], b["motor_steps"]
            runs = {}
            for d in range(d_a, d_b + 1):
                k = _half_up(_linear(d, d_a, s_a, d_b, s_b))
                assert motor_steps(d, depths, steps) == k
                runs[k] = (runs.get(k, (d, d))[0], d)
            assert {k: (lo, hi) for k, lo, hi in step_depths(a, b)} == runs  # the gate's --every-step runs


def test_the_gate_the_builder_and_the_firmware_take_the_same_cell_centres_at_the_same_steps():
    from tpk_opt.deliverables.firmware_2d import integer_grid, motor_steps_2d, probe_points
    from tpk_opt.gate.points import cell_centres
    from tpk_opt.tables.refine_2d import _between_columns

    rng = random.Random(9)
    for _ in range(30):
        rows = _random_2d(rng)
        depths = sorted({r["depth_m"] for r in rows})
        temps = sorted({r["air_temperature_k"] for r in rows})
        grid = {(r["depth_m"], r["air_temperature_k"]): r for r in rows}
        want = []
        for a, b in zip(depths, depths[1:]):
            for t, u in zip(temps, temps[1:]):
                units = (depth_mm(a), depth_mm(b), temperature_dk(t), temperature_dk(u))
                s = [grid[d, x]["motor_steps"] for d in (a, b) for x in (t, u)]  # (a, t), (a, u), (b, t), (b, u)
                m_d, m_t = _middle(*units[:2]), _middle(*units[2:])
                want.append((m_d / 1000, m_t / 10, _half_up(_bilinear(m_d, m_t, *units, *s))))
        gate = sorted((p.depth, p.temp, p.steps) for p in cell_centres(rows, SEA))
        columns = {d: [(None, grid[d, t]) for t in temps] for d in depths}
        builder = sorted(p[1:4] for p in _between_columns(depths, temps, columns) if p[0] == "cell")
        assert gate == builder == sorted(want)
        depths_mm, temps_dk, steps = integer_grid(rows)
        probes = set(probe_points(depths_mm, temps_dk, per_cell=0))
        for d, t, k in want:
            assert motor_steps_2d(depth_mm(d), temperature_dk(t), depths_mm, temps_dk, steps) == k
            assert (depth_mm(d), temperature_dk(t)) in probes  # the self-test compares C there


def test_the_places_use_the_contracts_own_functions():
    """The gate, the builder, the export and the table format name the contract's functions (no local
    rule of the same name)."""
    from tpk_opt.config import tablefile
    from tpk_opt.deliverables import firmware, firmware_2d
    from tpk_opt.gate import path, points, steps, steps_2d
    from tpk_opt.tables import refine, refine_2d, table

    uses = {points: ("carrier_steps", "carrier_steps_2d", "midpoint", "mm_to_m", "dk_to_k"),
            path: ("carrier_steps", "midpoint", "mm_to_m"), steps: ("stairs", "mm_to_m"),
            steps_2d: ("mm_to_m", "dk_to_k"), refine: ("carrier_steps", "midpoint_depth_m", "floor_depth_m"),
            refine_2d: ("carrier_steps", "carrier_steps_2d", "midpoint", "mm_to_m", "dk_to_k", "stairs"),
            table: ("round_depth_m", "round_temperature_k"), firmware: ("carrier_steps", "linear_weights"),
            firmware_2d: ("carrier_steps_2d", "bilinear_weights", "midpoint"),
            tablefile: ("carrier_steps", "carrier_steps_2d", "depth_mm", "temperature_dk", "round_depth_m")}
    for module, names in uses.items():
        for name in names:
            assert getattr(module, name) is getattr(carrier, name), f"{module.__name__}.{name}"
    assert tablefile.INTERPOLATION is carrier.INTERPOLATION and tablefile.MM_PER_M == carrier.MM_PER_M
