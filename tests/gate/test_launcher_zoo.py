"""A zoo of thirteen launchers far from the thesis's, each built by ``build_table`` and checked end to end (two of
them also as 2-D tables).

For each: the table passes its own default (complete) check, and an independent spot check agrees:
at 40 millimetres between rows drawn at random (seeded), the adaptive simulation of the steps the
carrier applies there (:func:`tpk_opt.config.tablefile.carrier_steps`, computed here) is under the
overload limit, and between two ``ok`` rows within the gate's speed tolerance of the target. The
default suite holds the three quickest; two in the slow job, eight with -m extended.
"""
import random

import pytest

from tpk_opt import Launcher, simulate
from tpk_opt.config.environment import depth_to_pressure_bar
from tpk_opt.config.tablefile import carrier_steps, depth_mm, validate
from tpk_opt.core.status import Status
from tpk_opt.gate.check import check_table
from tpk_opt.tables.table import build_table

#: name -> (overrides of the embedded defaults, depths [m]): thirteen launchers.
ZOO = {
    "short-stroke-12mps": (dict(stroke_m=0.5, target_speed_mps=12.0), range(10, 101, 10)),
    "small-100mm-8kg": (dict(caliber_m=0.1, vehicle_mass_kg=8.0, stroke_m=0.8, max_overload_g=120.0),
                        range(10, 101, 10)),
    "slow-6mps": (dict(target_speed_mps=6.0), range(10, 151, 10)),
    "light-5kg-200g": (dict(vehicle_mass_kg=5.0, max_overload_g=200.0), range(10, 151, 10)),
    "fast-30mps-150g": (dict(target_speed_mps=30.0, max_overload_g=150.0), range(10, 101, 10)),
    "friction-3kN-ramp-20ms": (dict(friction_force_n=3000.0, opening_time_s=0.02), range(10, 101, 10)),
    "real-air": (dict(equation_of_state="real-air"), range(10, 101, 10)),
    "past-the-reach": ({}, range(10, 201, 10)),
    "limit-30g": (dict(max_overload_g=30.0), range(10, 101, 10)),
    "coarse-motor-60g": (dict(microsteps=1, gear_ratio=2.0, max_overload_g=60.0), range(10, 101, 10)),
    # a latch that lets go at 8 kN: the overload jumps at the release (the first peak raised)
    "holdback-8kN-ramp-10ms": (dict(release_force_n=8000.0, friction_force_n=300.0, opening_time_s=0.01),
                               range(10, 101, 10)),
    # overload-limited rows a hundredth of a g under the limit, 0.03 g a step: the carrier's stairs next
    # to them are over the limit 60 mm from a row unless the builder judges the stairs' ends
    "light-8kg-90g-holdback-4kN": (dict(vehicle_mass_kg=8.0, target_speed_mps=25.0, max_overload_g=90.0,
                                        release_force_n=4000.0), range(0, 91, 30)),
    # past its reach from 98.75 m, deep slow launches that stall and whose speed rises and falls with the
    # opening, no safe setting at 300 m: 44 rows, about 12 min with its check under load
    "tube-324mm": (dict(caliber_m=0.324, vehicle_mass_kg=250.0, cylinder_volume_m3=0.06, cylinder_pressure_bar=200.0,
                        chamber_volume_m3=0.025, stroke_m=3.0, valve_area_max_mm2=900.0, target_speed_mps=12.0,
                        max_overload_g=40.0), range(10, 301, 10)),
}
QUICK = ("short-stroke-12mps", "small-100mm-8kg", "slow-6mps")
#: Beyond CI's budget (about 1-2 min each on this machine): run with -m extended.
LONG = ("holdback-8kN-ramp-10ms", "light-8kg-90g-holdback-4kN", "limit-30g", "light-5kg-200g", "past-the-reach",
        "coarse-motor-60g", "tube-324mm", "real-air")
#: The builder's known failures on its own complete check, with the reason (strict: a fix makes them fail).
KNOWN = {"coarse-motor-60g": "the 1-D refinement's insertion budget (4 rows per requested row) runs out: a motor "
                             "whose step is worth 0.5 m/s needs two rows at every change of the best step count, "
                             "and the carrier's stairs over the limit 1 mm past a midpoint are not judged"}
SPEED_TOL_MPS = 0.1  # the gate's default tolerance (check_table's docstring)


def spot_check(launcher, rows, n=40, seed=7):
    """``[(depth [m], steps, what)]`` of random millimetres between rows where the carrier's setting fails."""
    rng, bad = random.Random(seed), []
    for _ in range(n):
        i = rng.randrange(len(rows) - 1)
        a, b = rows[i], rows[i + 1]
        d_a, d_b = depth_mm(a["depth_m"]), depth_mm(b["depth_m"])
        if d_b - d_a < 2:
            continue
        d = rng.randrange(d_a + 1, d_b)
        k = carrier_steps(d, d_a, a["motor_steps"], d_b, b["motor_steps"])
        if Status.NO_SAFE_SETTING in (a["status"], b["status"]):
            continue  # the carrier does not fire there (the firmware's do-not-fire code)
        area = float(launcher.area_at_steps_mm2(k))
        res = simulate(launcher, float(depth_to_pressure_bar(d / 1000, *launcher.sea)), area)
        if res.peak_overload_g > launcher.max_overload_g:
            bad.append((d / 1000, k, f"{res.peak_overload_g:.3f} g"))
        if a["status"] == b["status"] == Status.OK and (
                not res.success or abs(res.exit_speed_mps - launcher.target_speed_mps) > SPEED_TOL_MPS):
            bad.append((d / 1000, k, f"{res.exit_speed_mps} m/s"))
    return bad


def _marks(name):
    marks = [] if name in QUICK else [pytest.mark.extended if name in LONG else pytest.mark.slow]
    if name in KNOWN:
        marks.append(pytest.mark.xfail(reason=KNOWN[name], strict=True))
    return marks


@pytest.mark.parametrize("name", [pytest.param(n, marks=_marks(n)) for n in ZOO])
def test_the_builders_table_passes_its_own_complete_check(name):
    overrides, depths = ZOO[name]
    launcher = Launcher.default().replace(**overrides)
    table = build_table(launcher, depths_m=[float(d) for d in depths])
    report = check_table(table, launcher)
    assert report.complete and report.passed, [line for _, line in report.violations()][:5]
    assert spot_check(launcher, validate(table, launcher)) == []


#: Launchers of the zoo built as 2-D tables (depth x air temperature): name -> (depths [m], temperatures [K]).
ZOO_2D = {"short-stroke-12mps": ((10.0, 40.0, 70.0), (278.0, 308.0)),
          "slow-6mps": ((10.0, 60.0, 110.0), (278.0, 308.0))}


@pytest.mark.parametrize("name", list(ZOO_2D))
def test_the_builders_2d_table_passes_its_own_complete_check_inside_its_cells(name):
    """A 2-D table of a launcher far from the thesis's passes its default check, whose bound reaches every
    lattice point of every cell (``cell-point`` points judged beside the rows, columns and centres)."""
    depths, temps = ZOO_2D[name]
    launcher = Launcher.default().replace(**ZOO[name][0])
    table = build_table(launcher, depths_m=list(depths), temperatures_k=list(temps))
    report = check_table(table, launcher)
    assert report.complete and report.passed, [line for _, line in report.violations()][:5]
    assert {"cell-centre", "cell-point", "temperature-point"} <= {p.kind for p in report.points}
