"""The holdback ([launcher] release_force_n) against the independent scipy model (tests/scipy_reference.py).

A latch keeps the vehicle on its stops until the net gas force (P2 - P_out) F_p reaches the release
force R; the chamber fills meanwhile at a fixed volume, and the vehicle then starts with the force
R - F_f at once. The reference implements it from that description alone (a hold phase ended by a
terminal event on (P2 - P_out) F_p = R, then the motion phase from that state; the overload just
after the release is a candidate for the peak). It is ideal gas only, so no real-air case here.

Must-show (issue): exit speed, peak overload and exit time with a release force agree within 1e-6
relative over a range of launchers and release forces, including one where the hold lasts longer
than the valve's opening time. Both integrators run far tighter (CVODES rtol 1e-10, DOP853 rtol
1e-12): measured on the cases below, exit speed within 2.1e-9, exit time 1.5e-9, peak overload
7.2e-9, peak time 1.9e-8, release time 5.5e-9 relative (the reference against itself at rtol 1e-11:
1.4e-10). A release close to the equalised pressure, where the peak follows the release within
2e-5 s (``test_peak_just_after_a_release_near_equalisation``), was 1.0e-5 under on the peak before
1c2f858 (simulate took the release's sample); since then 2.6e-12. The default suite runs four
cases of the range and the invariants (about 1.5 s on an idle machine); the rest of the range runs
with -m slow (about 1.3 s).
"""
import math

import pytest
from scipy_reference import G0, Plain, launch, overload_g

from tpk_opt.config.params import Launcher
from tpk_opt.model.simulate import simulate

#: The Must-show's tolerance (relative) on exit speed, exit time and peak overload (and on the peak's
#: and the release's times).
REL = 1e-6

#: name: (launcher overrides, pressure_bar, area_mm2 (None: the open valve), release_force_n)
CASES = {
    "default-5kN": ({}, 6.0, 26.0, 5000.0),
    "default-20kN": ({}, 6.0, 26.0, 20000.0),
    "open-valve-11bar-50kN": ({}, 11.0, None, 50000.0),
    "small-caliber-light": (dict(caliber_m=0.1, vehicle_mass_kg=15.0, cylinder_volume_m3=0.004,
                                 cylinder_pressure_bar=150.0), 5.0, 30.0, 3000.0),
    "heavy-large": (dict(caliber_m=0.2, vehicle_mass_kg=60.0, cylinder_volume_m3=0.012, chamber_volume_m3=0.005,
                         cylinder_pressure_bar=200.0, stroke_m=1.5, valve_area_max_mm2=200.0), 8.0, 150.0, 30000.0),
    "helium": (dict(gamma=5.0 / 3.0, gas_constant_j_kg_k=2077.0, air_temperature_k=280.0), 4.0, 20.0, 5000.0),
    "subcritical": (dict(cylinder_pressure_bar=30.0, cylinder_volume_m3=0.03, chamber_volume_m3=0.001,
                         valve_area_max_mm2=3000.0, discharge_coefficient=0.8), 2.0, 3000.0, 10000.0),
    "wall-heat": (dict(wall_heat_transfer_w_m2_k=500.0), 6.0, 26.3934, 5000.0),
    "friction-and-strong-wall-heat": (dict(friction_force_n=1000.0, wall_heat_transfer_w_m2_k=2000.0),
                                      6.0, 26.3934, 5000.0),
    "friction-below-release": (dict(friction_force_n=2000.0), 6.0, 26.3934, 5000.0),
    "release-below-friction": (dict(friction_force_n=2000.0), 6.0, 26.3934, 1000.0),
    "ramp-released-during-ramp": (dict(opening_time_s=0.02), 11.0, None, 5000.0),
    "ramp-hold-past-opening": (dict(opening_time_s=0.02), 6.0, 26.0, 20000.0),
}
#: The cases of the default suite (every case costs 0.05-0.3 s; the rest run with -m slow).
DEFAULT_CASES = ("default-5kN", "friction-below-release", "release-below-friction", "ramp-hold-past-opening")


def holdback(release_force_n, **overrides):
    """The default launcher with a release force: a clear failure while tpk_opt has no such key."""
    if "release_force_n" not in getattr(Launcher, "__dataclass_fields__", {}):
        pytest.fail("tpk_opt's Launcher has no release_force_n field yet: the holdback (launcher key "
                    "release_force_n [N]) has not landed, so simulate() cannot be checked against the reference")
    return Launcher.default().replace(release_force_n=release_force_n, **overrides)


def pair(overrides, pressure_bar, area_mm2, release_force_n):
    """``(launcher, tpk_opt's LaunchResult, the reference's dict)`` of one launch."""
    la = holdback(release_force_n, **overrides)
    area = la.valve_area_max_mm2 if area_mm2 is None else area_mm2
    q = Plain.from_launcher(la, pressure_bar, area)
    assert q.release == release_force_n, "Plain.from_launcher did not read launcher.release_force_n"
    return la, simulate(la, pressure_bar, area_mm2), launch(q)


def assert_agree(ours, ref, rel=REL):
    assert ours.status == ref["status"], (ours.status, ref["status"], ours.message)
    if ref["status"] == "ok":
        assert ours.exit_speed_mps == pytest.approx(ref["exit_speed"], rel=rel), "exit speed"
        assert ours.exit_time_s == pytest.approx(ref["exit_time"], rel=rel), "exit time"
    else:
        assert ours.exit_speed_mps is None and ours.exit_time_s is None
    assert ours.peak_overload_g == pytest.approx(ref["peak_overload"], rel=rel, abs=1e-12), "peak overload"
    assert ours.peak_time_s == pytest.approx(ref["peak_time"], rel=rel, abs=1e-12), "peak time"
    if hasattr(ours, "release_time_s") and ref["release_time"]:  # tpk_opt reports it (not in the brief's API)
        assert ours.release_time_s == pytest.approx(ref["release_time"], rel=rel), "release time"


def max_force(q):
    """The largest net pressure force [N] a hold can reach: adiabatic ideal gas at fixed volumes conserves
    c_v (m1 T1 + m2 T2), so the equalised pressure is (P10 V1 + P_out V20) / (V1 + V20)."""
    p_eq = (q.p10 * q.v1 + q.p_out * q.v20) / (q.v1 + q.v20)
    return (p_eq - q.p_out) * math.pi * q.d ** 2 / 4


@pytest.mark.parametrize("name", [pytest.param(n, marks=() if n in DEFAULT_CASES else pytest.mark.slow)
                                  for n in CASES])
def test_holdback_agrees_with_reference(name):
    """The Must-show: exit speed, exit time and peak overload (and the peak's time) within 1e-6 relative."""
    la, ours, ref = pair(*CASES[name])
    assert ref["status"] == "ok" and ref["release_time"] > 0
    assert_agree(ours, ref)
    assert max(ours.mass_residual, ours.energy_residual) < 1e-9


def test_hold_lasts_past_the_opening_time():
    """The hold outlasts the main valve's 0.02 s opening (the reference's own release time says so). An
    adiabatic hold's state moves along one path at a rate proportional to the flow area, so a release
    after the ramp's corner t_c = t_open A / A_max leaves the launch unchanged but t_c / 2 later."""
    overrides, pressure, area, force = CASES["ramp-hold-past-opening"]
    la, ours, ref = pair(overrides, pressure, area, force)
    assert ref["release_time"] > la.opening_time_s
    assert_agree(ours, ref)
    _, instant, ref_instant = pair({}, pressure, area, force)
    shift = la.opening_time_s * area / la.valve_area_max_mm2 / 2
    assert ref["exit_speed"] == pytest.approx(ref_instant["exit_speed"], rel=1e-10)
    assert ref["exit_time"] - ref_instant["exit_time"] == pytest.approx(shift, rel=1e-8)
    assert ours.exit_speed_mps == pytest.approx(instant.exit_speed_mps, rel=REL)
    assert ours.peak_overload_g == pytest.approx(instant.peak_overload_g, rel=REL)
    assert ours.exit_time_s - instant.exit_time_s == pytest.approx(shift, rel=1e-5)


def test_the_issue_figures():
    """The default launcher at 6 bar and 26 mm^2 (loose: the reference above is the ground truth):
    18.69 m/s and 48.9 g without a holdback, 19.01 m/s and 53.9 g with 5 kN, about 108 g with 20 kN."""
    for force, speed, peak, tol in ((0.0, 18.69, 48.9, 0.05), (5000.0, 19.01, 53.9, 0.05), (20000.0, None, 108.0, 0.5)):
        r = simulate(holdback(force), 6.0, 26.0)
        assert r.status == "ok"
        if speed is not None:
            assert r.exit_speed_mps == pytest.approx(speed, abs=0.01), force
        assert r.peak_overload_g == pytest.approx(peak, abs=tol), force


def test_a_release_below_the_friction_changes_nothing():
    """R < F_f: friction holds the vehicle on its stops after the latch has let go, until the force exceeds
    F_f, as without a holdback: the launch is the friction launch's (the reference: 1e-9; measured 1e-11)."""
    overrides, pressure, area, force = CASES["release-below-friction"]
    assert force < overrides["friction_force_n"]
    la, ours, ref = pair(overrides, pressure, area, force)
    _, plain, ref_plain = pair(overrides, pressure, area, 0.0)
    for key in ("exit_speed", "exit_time", "peak_overload", "peak_time"):
        assert ref[key] == pytest.approx(ref_plain[key], rel=1e-9), key
    assert_agree(ours, ref)
    assert_agree(plain, ref_plain)


def test_never_released_is_no_exit():
    """A release force above the largest force the hold can reach (the equalised pressure's): the vehicle
    never leaves its stops, no exit, and its overload stays 0."""
    la = holdback(2e5)
    q = Plain.from_launcher(la, 6.0, 26.0)
    assert max_force(q) < la.release_force_n < 1.1 * max_force(q)
    ref, ours = launch(q), simulate(la, 6.0, 26.0)
    assert ref["status"] == "no-exit" and ref["release_time"] is None and ref["peak_overload"] == 0.0
    assert ours.status == "no-exit", ours.message
    assert ours.exit_speed_mps is None and ours.exit_time_s is None
    assert ours.peak_overload_g == pytest.approx(0.0, abs=1e-9)


@pytest.mark.slow  # about 9 s: the stall is followed to the end (tpk_opt.model.stall)
def test_released_but_stops_in_the_tube():
    """A small cylinder at 11 bar (without a holdback it stops at 9 cm): released at 4.5 kN of the 4.9 kN
    it can reach, the vehicle still stops in the tube; the peak agrees within 1e-6."""
    overrides = dict(cylinder_pressure_bar=25.0, cylinder_volume_m3=0.001)
    la, ours, ref = pair(overrides, 11.0, 46.9351, 4500.0)
    assert ref["status"] == "no-exit" and 0 < ref["release_time"] < ref["peak_time"]
    assert_agree(ours, ref)


def test_peak_just_after_a_release_near_equalisation():
    """Released at 180 kN of the 185.4 kN the hold can reach (default launcher, 6 bar, 26 mm^2): the
    overload jumps to R / (m g0) = 917.745 g, and since the valve still delivers (dP2/dt > 0 at the
    release, where v = 0) the chamber pressure, hence the overload, goes on rising for 1.8e-5 s more:
    the peak is the interior one, 917.754 g, above the jump."""
    la, ours, ref = pair({}, 6.0, 26.0, 1.8e5)
    jump = la.release_force_n / (la.vehicle_mass_kg * G0)
    assert ref["peak_overload"] > jump * (1 + 5e-6) and 0 < ref["peak_time"] - ref["release_time"] < 3e-5
    assert_agree(ours, ref)


def test_peak_grows_with_the_release_force_and_zero_is_no_holdback():
    """The peak overload is non-decreasing in R (default launcher, 6 bar, 26 mm^2), in tpk_opt and in the
    reference; R = 0 is exactly the model without a holdback (the seed's figures at 6 bar, 30 mm^2,
    recorded in tests/model/test_opening_ramp.py before the holdback existed)."""
    forces = (0.0, 1000.0, 2500.0, 5000.0, 10000.0, 20000.0, 50000.0)
    ours = [simulate(holdback(f), 6.0, 26.0).peak_overload_g for f in forces]
    refs = [launch(Plain(area=26e-6, p_out=6e5, release=f))["peak_overload"] for f in forces]
    assert all(a <= b for a, b in zip(ours, ours[1:])), ours
    assert all(a <= b for a, b in zip(refs, refs[1:])), refs
    zero, plain = holdback(0.0), Launcher.default()
    assert zero == plain
    a, b = simulate(zero, 6.0, 30.0), simulate(plain, 6.0, 30.0)
    figures = ("status", "exit_speed_mps", "peak_overload_g", "exit_time_s", "peak_time_s", "peak_pressure_bar")
    assert [getattr(a, k) for k in figures] == [getattr(b, k) for k in figures]
    seed = (20.670607496272883, 54.52750590547943, 0.07931045612604203, 14.714779383335966)
    assert (a.exit_speed_mps, a.peak_overload_g, a.exit_time_s, a.peak_pressure_bar) == pytest.approx(
        seed, rel=1e-12, abs=0)


# ---------------------------------------------------------------- the reference's hold on its own


@pytest.mark.parametrize("opening_time", [0.0, 0.02])
@pytest.mark.parametrize("friction", [0.0, 2000.0])
def test_reference_hold_is_consistent(opening_time, friction):
    """The reference alone (no tpk_opt): the vehicle rests during the hold, the gas mass and the energy
    c_v (m1 T1 + m2 T2) + m v^2/2 + (P_out F_p + F_f) x stay constant along the whole launch (1e-12), the force
    at the release is R to 1e-10, and the overload just after it is (R - F_f) / (m g0)."""
    q = Plain(area=26e-6, p_out=6e5, release=20000.0, opening_time=opening_time, friction=friction)
    r = launch(q)
    sol, t_r = r["sol"], r["release_time"]
    fp, cv = math.pi * q.d ** 2 / 4, q.r / (q.gamma - 1)
    m1, t1, m2, t2, x, v = sol.y
    hold = sol.t <= t_r
    assert r["status"] == "ok" and 0 < t_r < r["peak_time"] < r["exit_time"]
    assert hold.sum() > 5 and not x[hold].any() and not v[hold].any()
    mass = m1 + m2
    energy = cv * (m1 * t1 + m2 * t2) + q.m * v ** 2 / 2 + (q.p_out * fp + q.friction) * x
    assert abs(mass / mass[0] - 1).max() < 1e-12 and abs(energy / energy[0] - 1).max() < 1e-12
    y_r = sol.y[:, hold][:, -1]
    p2 = y_r[2] * q.r * y_r[3] / q.v20
    assert (p2 - q.p_out) * fp == pytest.approx(q.release, rel=1e-10)
    assert overload_g(y_r, q) == pytest.approx((q.release - q.friction) / (q.m * G0), rel=1e-10)
    assert r["peak_overload"] > overload_g(y_r, q)


def test_reference_release_tends_to_no_holdback():
    """R -> 0: the reference's figures tend to those without a holdback (R = 0 skips the hold)."""
    base = launch(Plain(area=26e-6, p_out=6e5))
    tiny = launch(Plain(area=26e-6, p_out=6e5, release=1e-3))
    assert base["release_time"] == 0.0 and 0 < tiny["release_time"] < 1e-6
    for key in ("exit_speed", "exit_time", "peak_overload"):
        assert tiny[key] == pytest.approx(base[key], rel=1e-8), key


def test_reference_equalises_at_the_mixed_pressure():
    """A hold that never releases ends when the two volumes have equalised, at (P10 V1 + P_out V20) / (V1 + V20)."""
    q = Plain(area=26e-6, p_out=6e5, release=2e5)
    r = launch(q)
    m1, t1, m2, t2 = r["sol"].y[:4, -1]
    p1, p2 = m1 * q.r * t1 / q.v1, m2 * q.r * t2 / q.v20
    p_eq = (q.p10 * q.v1 + q.p_out * q.v20) / (q.v1 + q.v20)
    assert r["status"] == "no-exit" and p1 == pytest.approx(p_eq, rel=1e-8) and p2 == pytest.approx(p_eq, rel=1e-8)
