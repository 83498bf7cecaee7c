"""The default check bounds the carrier's path between rows at every millimetre (tpk_opt/gate/path.py).

Each case is a recipe of a launcher far from the thesis's where the midpoint between two rows passes and
the carrier's setting elsewhere between them does not; the reference is the figures at every millimetre
(or at every step count's run), computed here by brute force, not by the gate's bound.
"""
import types

import numpy as np
import pytest

from tpk_opt import Launcher, simulate
from tpk_opt.config.environment import depth_to_pressure_bar, pressure_to_depth_m
from tpk_opt.config.tablefile import carrier_steps, depth_mm
from tpk_opt.gate.path import path_depths, step_effects
from tpk_opt.gate.resimulator import Resimulator
from tpk_opt.gate.steps import step_depths


class SawtoothSim:
    """A gate resimulator stand-in whose figures are exact functions of the depth and the steps.

    The exit speed is ``v_t + a (k - rate (d - d_a))``: the steps compensate the depth exactly, as a
    carrier's steps follow the target, so at every whole step the path meets the target and between
    them the rounding leaves a sawtooth of amplitude ``a / 2``. The overload is ``n0 + b k`` likewise.
    """

    def __init__(self, a_mps, b_g=0.0, n0_g=40.0, n_max=70.0, rate_per_mm=0.004, d_a_mm=10000, bump=None):
        self.a, self.b, self.n0, self.rate, self.d_a = a_mps, b_g, n0_g, rate_per_mm, d_a_mm
        self.n_max, self.sea, self.bump = n_max, Launcher.default().sea, bump or (lambda d_mm: 0.0)
        self.launcher = types.SimpleNamespace(target_speed_mps=18.9)
        self.launches = 0

    def figures(self, d_mm, steps):
        drift = steps - self.rate * (d_mm - self.d_a)
        return 18.9 + self.a * drift + self.bump(d_mm), self.n0 + self.b * drift

    def launch(self, pressure, steps, temperature=None):
        self.launches += 1
        d_mm = round(float(pressure_to_depth_m(pressure, *self.sea)) * 1000)
        v, n = self.figures(d_mm, steps)
        return types.SimpleNamespace(success=True, exit_speed_mps=v, peak_overload_g=n)


def rows(d_a, s_a, d_b, s_b, status="ok"):
    return ({"depth_m": d_a, "motor_steps": s_a, "status": status},
            {"depth_m": d_b, "motor_steps": s_b, "status": status})


def brute_force(sim, a, b):
    """``(largest speed miss, largest overload)`` of the carrier's path at every millimetre."""
    d_a, d_b = depth_mm(a["depth_m"]), depth_mm(b["depth_m"])
    figs = [sim.figures(d, carrier_steps(d, d_a, a["motor_steps"], d_b, b["motor_steps"])) for d in
            range(d_a, d_b + 1)]
    return max(abs(v - 18.9) for v, _ in figs), max(n for _, n in figs)


@pytest.mark.parametrize("amplitude, fails", [(0.3, True), (0.15, False)])
def test_the_staircase_between_samples_is_bounded_by_the_measured_step(amplitude, fails):
    """Four steps over a metre: every sample of the first pass lands on a whole step (the target exactly),
    the stairs' jumps lie between them. A bound of the samples alone would pass a sawtooth of any height."""
    sim = SawtoothSim(amplitude)
    a, b = rows(10.0, 0, 11.0, 4)
    worst_miss, _ = brute_force(sim, a, b)
    assert (worst_miss > 0.1) == fails  # the premise: a step worth 0.3 m/s leaves half of it between stairs
    d_a, d_b = depth_mm(a["depth_m"]), depth_mm(b["depth_m"])
    first = [d_a + (d_b - d_a) * i // 4 for i in range(5)]
    assert all(abs(sim.figures(d, carrier_steps(d, d_a, 0, d_b, 4))[0] - 18.9) < 1e-9 for d in first)
    judged = path_depths(sim, a, b, sim.sea, 0.1)
    misses = [abs(sim.figures(d, carrier_steps(d, d_a, 0, d_b, 4))[0] - 18.9) for d in judged]
    if fails:
        assert max(misses) > 0.1  # a depth the gate judges (and fails) is over the tolerance
    else:
        assert max(misses) <= 0.1 and len(judged) < 200  # no false alarm, and not every millimetre


def test_a_smooth_excursion_between_samples_is_bounded_by_the_local_slope():
    """One step count throughout (no stairs): the speed rises smoothly to its largest miss at two thirds of
    the interval, between the first samples, whose own misses are all under the tolerance."""
    sim = SawtoothSim(0.0, bump=lambda d_mm: 0.69 * ((d_mm - 10000) / 1000) ** 2 * (1 - (d_mm - 10000) / 1000))
    a, b = rows(10.0, 7, 11.0, 7)
    assert max(sim.figures(d, 7)[0] - 18.9 for d in range(10000, 11001, 250)) < 0.1  # the samples pass
    assert brute_force(sim, a, b)[0] > 0.1  # the premise: 0.69 * 4/27 = 0.102 m/s at 10.667 m
    assert max(sim.figures(d, 7)[0] - 18.9 for d in path_depths(sim, a, b, sim.sea, 0.1)) > 0.1


def _figures(sim, d_a, s_a, d_b, s_b):
    """The launches of a path between rows ``(d_a, s_a)`` and ``(d_b, s_b)`` [mm, steps] at the carrier's steps."""
    return types.SimpleNamespace(launch=lambda d, k: sim.launch(float(depth_to_pressure_bar(d / 1000, *sim.sea)), k),
                                 steps_at=lambda d: carrier_steps(d, d_a, s_a, d_b, s_b))


def test_the_step_effect_is_measured_towards_the_other_row():
    sim = SawtoothSim(0.3, b_g=0.5)
    dn, dv = step_effects(_figures(sim, 10000, 0, 11000, 4), 10000, 11000)
    assert dv == pytest.approx(0.3) and dn == pytest.approx(0.5)
    assert step_effects(_figures(sim, 10000, 4, 11000, 4), 10000, 11000) == (0.0, 0.0)  # one count: no stairs


def test_the_step_effect_is_the_largest_of_the_rows_and_the_midpoint():
    """A step moves the speed by 0.3 m/s in the middle of the opening's range and by 0.01 m/s at both rows'
    counts (as where the valve's area changes little per step): the allowance is the middle's."""
    sim = SawtoothSim(0.0)
    sim.figures = lambda d_mm, k: (18.9 + sum(0.3 if j == 2 else 0.01 for j in range(k)), 40.0)
    assert step_effects(_figures(sim, 10000, 0, 11000, 4), 10000, 11000)[1] == pytest.approx(0.3)


def test_the_overload_over_the_limit_between_samples_is_found():
    """The overload's sawtooth crosses the limit only between the first samples."""
    sim = SawtoothSim(0.0, b_g=0.4, n0_g=59.9, n_max=60.0)
    a, b = rows(10.0, 0, 11.0, 4, status="overload-limited")
    assert brute_force(sim, a, b)[1] > 60.0  # the premise
    d_a, d_b = 10000, 11000
    judged = path_depths(sim, a, b, sim.sea, 0.1)
    assert max(sim.figures(d, carrier_steps(d, d_a, 0, d_b, 4))[1] for d in judged) > 60.0


# ------------------------------------------------------------------ real launchers far from the thesis's
@pytest.fixture(scope="module")
def coarse():
    """A coarse motor (a full step is 0.9 deg of ball: 67 steps in all) at a 60 g limit."""
    return Launcher.default().replace(microsteps=1, gear_ratio=2.0, max_overload_g=60.0)


def test_a_coarse_motor_over_the_limit_between_two_overload_limited_rows(coarse):
    """Rows 79.456 m (9 steps) and 89.404 m (8 steps), as ``tpk-opt table`` writes them for this launcher
    (both overload-limited): the midpoint applies 9 steps (half up), under the limit; 1 mm past it the
    carrier applies 8 steps, over the limit."""
    a, b = rows(79.456, 9, 89.404, 8, status="overload-limited")
    sim = Resimulator(coarse, coarse.max_overload_g, robust=False)
    sea = coarse.sea

    def overload(d_mm, k):
        return simulate(coarse, float(depth_to_pressure_bar(d_mm / 1000, *sea)),
                        float(coarse.area_at_steps_mm2(k))).peak_overload_g

    d_a, d_b = depth_mm(a["depth_m"]), depth_mm(b["depth_m"])
    mid = (d_a + d_b) // 2
    assert overload(mid, carrier_steps(mid, d_a, 9, d_b, 8)) < 60.0  # the midpoint passes
    # the reference: the shallowest millimetre of the 8-step run, and ten more along it
    (k8, lo, hi), = [s for s in step_depths(a, b) if s[0] == 8]
    along = [overload(d, 8) for d in np.linspace(lo, hi, 10).round().astype(int)]
    assert max(along) > 60.0
    judged = path_depths(sim, a, b, sea, 0.1)
    assert any(overload(d, carrier_steps(d, d_a, 9, d_b, 8)) > 60.0 for d in judged)


def test_a_light_vehicles_speed_dip_between_two_ok_rows_at_the_open_valve():
    """A 5 kg vehicle (200 g): fully open, its exit speed falls from 12.3 m/s at 90 m to 5.9 m/s at 100 m and
    climbs back to 13.7 m/s at 130 m (it stalls and re-accelerates). Two rows at 0 steps that meet a target
    their own speeds share, 90.4 m and 141.6 m, and their midpoint (116 m) all meet it within the tolerance;
    the carrier's open valve misses it by metres per second between them."""
    la = Launcher.default().replace(vehicle_mass_kg=5.0, max_overload_g=200.0)

    def speed(d_m):
        res = simulate(la, float(depth_to_pressure_bar(d_m, *la.sea)), la.valve_area_max_mm2)
        return res.exit_speed_mps if res.success else 0.0

    ends = [speed(90.4), speed(116.0), speed(141.6)]
    target = 0.5 * (max(ends) + min(ends))
    tol = 0.5 * (max(ends) - min(ends)) + 0.01
    assert tol < 0.3 and min(speed(d) for d in (95.0, 100.0, 105.0)) < target - 3.0  # the premise
    la = la.replace(target_speed_mps=target)
    sim = Resimulator(la, la.max_overload_g, robust=False)
    judged = path_depths(sim, *rows(90.4, 0, 141.6, 0), la.sea, tol)
    assert any(abs(speed(d / 1000) - target) > tol for d in judged)
