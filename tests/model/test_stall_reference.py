"""Launches that stall and go on: the independent reference (tests/scipy_reference.py,
``launch_following_stalls``) checked against itself, then tpk_opt.simulate against it.

After the first stall (the speed back to 0 inside the tube) the launch goes on: moving back the
friction turns round (m a = D + F_f, D = (P2 - P_out) F_p), at rest in the tube static friction
holds the vehicle while |D| <= F_f, back on its stops an inelastic stop (1/2 m v^2 lost), and the
launch ends at the exit, at rest for good (at rest with the cylinder and chamber equalised,
P1 - P2 <= 1e-9 P1) or at 60 s. The reference integrates each of these modes by DOP853 up to a
terminal event and restarts from the event's state.

Self-checks (no tpk_opt code): mass and energy conserved along every phase (less the friction's
work and the impacts' losses) to 1e-8 relative (measured 2e-15 ... 1.7e-12); frictionless, the
stall-following launch equals one continuous integration through v < 0 (measured: exit speed within
2.6e-10, exit time 3e-12, the peak identical); launches that never stall are :func:`launch`'s to
1e-9; and the first forward phase ends where :func:`launch` ends a stalling launch (``no-exit``).

tpk_opt.simulate against the reference (the last test; skipped while LaunchResult has no ``stalls``):
measured on the eleven default cases, exit speed within 1.5e-8, exit time 8e-10, peak overload 3e-10,
peak chamber pressure 4e-11 relative, status and stalls equal (the brief's bound: 1e-6). The slow
time-limit case is an expected failure while tpk_opt gives up after a fixed number of stalls (50)
instead of following the launch to 60 s.

The cases (default launcher, examples/launcher.toml, fully open unless said; outboard pressure
1.01325e5 + 1025 g0 depth Pa), found by scanning depths with the reference:

==============================  ========  =======  ============  =========================================
case                            status    stalls   exit [m/s]    what it exercises
==============================  ========  =======  ============  =========================================
open 380 m                      ok        0        2.9070        no stall, deep (control)
open 430 m                      ok        2        2.8492        stall at 0.964 m, 2.5 mm back, turn, exit
open 440 m                      ok        2        2.5490        the same, the study's second depth
open 480 m                      ok        4        1.5389        two back swings
friction 500 N, 430 m           ok        1        2.6280        stall, static friction holds it, restart
friction 3000 N, 410 m          ok        1        2.5750        the same with a strong friction
friction 500 N, 580 m           no-exit   7        -             comes to rest for good at 0.939 m
friction 3000 N, 540 m          no-exit   7        -             comes to rest for good at 0.978 m
stroke 3.0 m, 180 m             ok        2        3.9536        a long stroke: stall at 2.49 m, back, exit
5 kg vehicle, 500 m             ok        14       1.8763        seven back swings, a light vehicle
holdback 50 kN, 450 m           ok        8        7.4819        latch, then swings from 0.38 m to 0.18 m
5 kg vehicle, 550 m (slow)      no-exit   2396     -             frictionless: swings until the 60 s limit
==============================  ========  =======  ============  =========================================

No launch of this model was found that returns to its stops: the back swings turned at 0.07 m or
more in every scan (depths to 800 m, holdbacks to 95 % of the equalised force, wall heat up to
2e5 W/(m^2 K), light vehicles, valves from 5 to 500 mm^2). The gas in the chamber on the way back
holds more mass than on the way out, so the net work of a swing is not positive and the vehicle
cannot arrive back at x = 0 with speed. The reference's impact branch is checked on a synthetic
start instead (the vehicle started at 0.05 m moving back at 6 m/s): energy with the impact's
loss, then on its stops until the drive exceeds the friction.
"""
import tomllib
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy_reference import (
    EQUAL,
    G0,
    Plain,
    chamber_pressure_rate,
    drive,
    energy,
    launch,
    launch_following_stalls,
    mode_acceleration,
    rhs_mode,
)

try:  # only for the marker: the self-checks need nothing of tpk_opt
    from tpk_opt.model.launch_result import LaunchResult
except Exception:  # pragma: no cover - tpk_opt mid-edit
    LaunchResult = None

RHO, SURFACE = 1025.0, 1.01325e5
ROOT = Path(__file__).resolve().parents[2]


def outboard_pa(depth_m):
    """The outboard pressure [Pa] at a depth [m] (sea water 1025 kg/m^3, standard atmosphere)."""
    return SURFACE + RHO * G0 * depth_m


#: name: (Plain / Launcher overrides (Launcher key names), depth [m]); the table in the docstring.
CASES = {
    "open-380m": ({}, 380.0),
    "open-430m": ({}, 430.0),
    "open-440m": ({}, 440.0),
    "open-480m": ({}, 480.0),
    "friction-500N-430m": (dict(friction_force_n=500.0), 430.0),
    "friction-3000N-410m": (dict(friction_force_n=3000.0), 410.0),
    "friction-500N-580m-rests": (dict(friction_force_n=500.0), 580.0),
    "friction-3000N-540m-rests": (dict(friction_force_n=3000.0), 540.0),
    "stroke-3m-180m": (dict(stroke_m=3.0), 180.0),
    "light-5kg-500m": (dict(vehicle_mass_kg=5.0), 500.0),
    "holdback-50kN-450m": (dict(release_force_n=50000.0), 450.0),
    "light-5kg-550m-time-limit": (dict(vehicle_mass_kg=5.0), 550.0),
}
EXTENDED_CASES = ("light-5kg-550m-time-limit",)
#: What the reference gives (rtol 1e-12): status, stalls, exit speed [m/s] (None: no exit), how it ends.
EXPECTED = {
    "open-380m": ("ok", 0, 2.9070, "exit"),
    "open-430m": ("ok", 2, 2.8492, "exit"),
    "open-440m": ("ok", 2, 2.5490, "exit"),
    "open-480m": ("ok", 4, 1.5389, "exit"),
    "friction-500N-430m": ("ok", 1, 2.6280, "exit"),
    "friction-3000N-410m": ("ok", 1, 2.5750, "exit"),
    "friction-500N-580m-rests": ("no-exit", 7, None, "rest"),
    "friction-3000N-540m-rests": ("no-exit", 7, None, "rest"),
    "stroke-3m-180m": ("ok", 2, 3.9536, "exit"),
    "light-5kg-500m": ("ok", 14, 1.8763, "exit"),
    "holdback-50kN-450m": ("ok", 8, 7.4819, "exit"),
    "light-5kg-550m-time-limit": ("no-exit", 2396, None, "time-limit"),
}
PLAIN_KEYS = {"friction_force_n": "friction", "stroke_m": "stroke", "vehicle_mass_kg": "m",
              "release_force_n": "release"}


def plain(name):
    overrides, depth = CASES[name]
    return Plain(p_out=outboard_pa(depth), **{PLAIN_KEYS[k]: v for k, v in overrides.items()})


def params(names):
    return [pytest.param(n, marks=pytest.mark.extended) if n in EXTENDED_CASES else n for n in names]


_CACHE = {}


def reference(name):
    if name not in _CACHE:
        _CACHE[name] = launch_following_stalls(plain(name))
    return _CACHE[name]


# ------------------------------------------------------------------------------------------ self-checks
def test_plain_defaults_are_the_example_launcher():
    """Plain()'s defaults are examples/launcher.toml's values (the "default launcher" of the cases)."""
    cfg = tomllib.loads((ROOT / "examples" / "launcher.toml").read_text())
    la, gas = cfg["launcher"], cfg["gas"]
    q = Plain()
    assert (q.d, q.m, q.v1, q.p10, q.v20, q.stroke, q.area, q.t0, q.mu, q.gamma, q.r) == pytest.approx(
        (la["caliber_m"], la["vehicle_mass_kg"], la["cylinder_volume_m3"], la["cylinder_pressure_bar"] * 1e5,
         la["chamber_volume_m3"], la["stroke_m"], la["valve_area_max_mm2"] * 1e-6, la["air_temperature_k"],
         la["discharge_coefficient"], gas["gamma"], gas["gas_constant_j_kg_k"]), rel=1e-15)
    assert (cfg["sea"]["water_density_kg_m3"], cfg["sea"]["surface_pressure_bar"] * 1e5) == (RHO, SURFACE)
    assert la["friction_force_n"] == 0 and la["wall_heat_transfer_w_m2_k"] == 0


@pytest.mark.parametrize("name", params(CASES))
def test_reference_gives_the_tabled_figures(name):
    """Status, stalls and exit speed as in the docstring's table (a pin of the reference itself)."""
    r = reference(name)
    status, stalls, speed, end = EXPECTED[name]
    assert (r["status"], r["stalls"], r["end"]) == (status, stalls, end)
    if speed is None:
        assert r["exit_speed"] is None and r["exit_time"] is None and r["final_travel"] < plain(name).stroke
    else:
        assert r["exit_speed"] == pytest.approx(speed, abs=5e-5)
        assert r["final_travel"] == pytest.approx(plain(name).stroke, rel=1e-14)


def assert_conserved(q, r, rel=1e-8):
    """Mass, and energy plus the friction's work plus the impacts' losses, constant along every phase."""
    first = r["phases"][0][1]
    m0, e0 = first.y[0, 0] + first.y[2, 0], energy(q, first.y[:, 0])
    worst_m = worst_e = 0.0
    for mode, sol in r["phases"]:
        lost = sum(loss for ti, loss in r["impacts"] if ti <= sol.t[0])
        e = np.array([energy(q, y) for y in sol.y.T]) + lost
        worst_e = max(worst_e, np.max(np.abs(e - e0)) / abs(e0))
        worst_m = max(worst_m, np.max(np.abs(sol.y[0] + sol.y[2] - m0)) / m0)
        if mode in ("rest", "stops", "hold"):
            assert np.all(sol.y[5] == sol.y[5, 0]) and sol.y[5, 0] == 0.0 and np.ptp(sol.y[4]) == 0.0
    assert worst_e < rel and worst_m < 1e-12, (worst_e, worst_m)
    return worst_e


@pytest.mark.parametrize("name", ["open-480m", "friction-500N-430m", "friction-3000N-540m-rests",
                                  "light-5kg-500m", "holdback-50kN-450m"])
def test_energy_conserved_along_every_phase(name):
    assert_conserved(plain(name), reference(name))


def test_rest_phases_hold_the_drive_within_the_friction():
    """At rest in the tube |D| <= F_f at every step; it comes to rest for good with the two volumes equalised."""
    q, r = plain("friction-3000N-540m-rests"), reference("friction-3000N-540m-rests")
    rests = [sol for mode, sol in r["phases"] if mode == "rest"]
    assert len(rests) == 7 and [m for m, _ in r["phases"]][:2] == ["stops", "fwd"]
    for sol in rests:
        d = np.array([drive(q, y)[0] for y in sol.y.T])
        assert np.all(np.abs(d) <= q.friction * (1 + 1e-9))
        assert 0 < sol.y[4, 0] < q.stroke
    _, p1, p2 = drive(q, rests[-1].y[:, -1])
    assert p1 - p2 == pytest.approx(EQUAL * p1, rel=1e-3)
    assert r["end"] == "rest" and r["final_travel"] == pytest.approx(0.9782, abs=1e-4)


def continuous_frictionless(q, t_max=60.0):
    """One solve_ivp through v < 0 (m a = D both ways), no phase switch: ``(exit speed, exit time, peak [g],
    the speed's zero crossings)``; the vehicle must not return to its stops."""
    assert q.friction == 0 and q.release == 0
    y0 = [q.p10 * q.v1 / (q.r * q.t0), q.t0, q.p_out * q.v20 / (q.r * q.t0), q.t0, 0.0, 0.0, 0.0]
    scale = np.array([y0[0], q.t0, y0[0] * q.v20 / q.v1, q.t0, q.stroke, 10.0, q.r / (q.gamma - 1) * y0[0] * q.t0])

    def exit_(t, y, *_):
        return y[4] - q.stroke

    def stops(t, y, *_):
        return y[4]

    def zero_speed(t, y, *_):
        return y[5]

    def peak(t, y, *_):
        return chamber_pressure_rate(t, y[:6], q)

    exit_.terminal, exit_.direction = True, 1
    stops.terminal, stops.direction = True, -1
    peak.direction = -1
    sol = solve_ivp(rhs_mode, (0.0, t_max), y0, method="DOP853", args=(q, "fwd"), rtol=1e-12, atol=scale * 1e-13,
                    events=[exit_, stops, zero_speed, peak])
    assert sol.t_events[0].size == 1 and sol.t_events[1].size == 0
    candidates = [0.0, mode_acceleration(q, sol.y[:, -1], "fwd") / G0]
    candidates += [mode_acceleration(q, y, "fwd") / G0 for y in sol.y_events[3]]
    return sol.y[5, -1], sol.t[-1], max(candidates), int(np.count_nonzero(sol.t_events[2] > 0))


@pytest.mark.parametrize("name", ["open-430m", "open-480m", "stroke-3m-180m", "light-5kg-500m"])
def test_frictionless_equals_one_continuous_integration(name):
    """Without friction the modes forward and back have one right-hand side: switching phases at every
    zero of the speed changes nothing (measured: 1e-12 ... 1e-10)."""
    q, r = plain(name), reference(name)
    speed, time, peak, zeros = continuous_frictionless(q)
    assert r["stalls"] == zeros > 0 and r["impacts"] == []
    assert r["exit_speed"] == pytest.approx(speed, rel=1e-8)
    assert r["exit_time"] == pytest.approx(time, rel=1e-10)
    assert r["peak_overload"] == pytest.approx(peak, rel=1e-10)
    assert {m for m, _ in r["phases"]} == {"fwd", "back"}


def test_the_studys_depths():
    """The default launcher fully open at 430 and 440 m, reported (by an earlier study) to leave at about 2.85
    and 2.55 m/s after about 0.47 s: the reference gives 2.8492 m/s at 0.4664 s and 2.5490 m/s at 0.4686 s,
    each after one stall, a short move back (2.5 mm at 430 m) and a turn; the continuous integration gives
    the same. Where the old reference (:func:`launch`) ends such a launch, at its first stall, the forward
    phase here ends too."""
    for name, speed, time in (("open-430m", 2.8492, 0.4664), ("open-440m", 2.5490, 0.4686)):
        q, r = plain(name), reference(name)
        cont = continuous_frictionless(q)
        assert r["exit_speed"] == pytest.approx(cont[0], rel=1e-8) and r["exit_time"] == pytest.approx(cont[1])
        assert r["exit_speed"] == pytest.approx(speed, abs=5e-5) and r["exit_time"] == pytest.approx(time, abs=5e-5)
        assert abs(r["exit_speed"] - {"open-430m": 2.85, "open-440m": 2.55}[name]) < 0.005
        assert abs(r["exit_time"] - 0.47) < 0.005
        assert [m for m, _ in r["phases"]] == ["fwd", "back", "fwd"] and r["stalls"] == 2
        old = launch(q)
        assert old["status"] == "no-exit"
        first = r["phases"][0][1]
        assert first.t[-1] == pytest.approx(old["sol"].t[-1], rel=1e-10)
        assert first.y[4, -1] == pytest.approx(old["sol"].y[4, -1], rel=1e-10)


@pytest.mark.parametrize("q", [Plain(p_out=11.065e5), Plain(p_out=6e5, area=26e-6, friction=1000.0),
                               Plain(p_out=6e5, area=26e-6, friction=2000.0, release=5000.0),
                               Plain(p_out=11e5, opening_time=0.02, release=5000.0),
                               Plain(p_out=6e5, area=26.3934e-6, h_wall=500.0, a1_wall=0.205, a2_wall=0.105)],
                         ids=["open-11bar", "friction", "holdback-friction", "holdback-ramp", "wall-heat"])
def test_launches_that_never_stall_are_the_old_references(q):
    """No stall: the stall-following launch is :func:`launch`'s (exit, peak, release) within 1e-9."""
    new, old = launch_following_stalls(q), launch(q)
    assert new["stalls"] == 0 and new["status"] == old["status"] == "ok"
    for key in ("exit_speed", "exit_time", "peak_overload", "peak_time", "release_time"):
        assert new[key] == pytest.approx(old[key], rel=1e-9, abs=1e-15), key


def test_a_return_to_the_stops():
    """The impact branch, on a synthetic start (no launch of the model was found to return to its stops):
    the vehicle at 0.05 m moving back at 6 m/s with 3000 N of friction and a 1 mm^2 valve reaches its stops,
    loses 1/2 m v^2 there (v := 0), stays on them while D <= F_f, and leaves once D > F_f."""
    q = Plain(p_out=1.5e5, friction=3000.0, area=1e-6)
    r = launch_following_stalls(q, start=(0.05, -6.0))
    assert [m for m, _ in r["phases"]] == ["back", "stops", "fwd"] and r["stalls"] == 1
    back, held, _ = (sol for _, sol in r["phases"])
    (t_hit, loss), = r["impacts"]
    assert t_hit == back.t[-1] and abs(back.y[4, -1]) < 1e-12
    assert loss == pytest.approx(0.5 * q.m * back.y[5, -1] ** 2, rel=1e-14) and loss > 100.0
    assert drive(q, held.y[:, 0])[0] < q.friction
    assert drive(q, held.y[:, -1])[0] == pytest.approx(q.friction, rel=1e-9)
    assert assert_conserved(q, r) < 1e-8
    # the peak includes the backward motion's (forward) deceleration at the stops: (D + F_f) / m
    assert r["peak_overload"] == pytest.approx(mode_acceleration(q, back.y[:, -1], "back") / G0, rel=1e-12)
    assert r["status"] == "ok" and r["exit_speed"] == pytest.approx(1.1033, abs=1e-4)


def test_without_friction_it_never_rests():
    """F_f = 0: every stall turns the vehicle round at once (no rest phase, the drive is never exactly 0)."""
    r = reference("light-5kg-500m")
    modes = [m for m, _ in r["phases"]]
    assert modes == ["fwd", "back"] * 7 + ["fwd"]


# ------------------------------------------------------------------------------ tpk_opt against it
#: Relative agreement where both exit (the brief); status and stall count must be equal everywhere.
REL = 1e-6


@pytest.mark.skipif(not hasattr(LaunchResult, "__dataclass_fields__")
                    or "stalls" not in LaunchResult.__dataclass_fields__,
                    reason="tpk_opt's LaunchResult has no 'stalls' yet: simulate does not follow stalls")
@pytest.mark.parametrize("name", params(CASES))
def test_simulate_follows_stalls_as_the_reference(name):
    from tpk_opt.config.environment import depth_to_pressure_bar
    from tpk_opt.config.params import Launcher
    from tpk_opt.model.simulate import simulate

    overrides, depth = CASES[name]
    la = Launcher.default().replace(**overrides)
    pressure = float(depth_to_pressure_bar(depth, *la.sea))
    assert pressure * 1e5 == pytest.approx(outboard_pa(depth), rel=1e-14)
    area = la.valve_area_max_mm2
    ref = launch_following_stalls(Plain.from_launcher(la, pressure, area))
    ours = simulate(la, pressure, area)
    assert ours.status == ref["status"], ours.message
    if ref["end"] == "time-limit":
        # a frictionless vehicle swinging in the tube: the reference follows it to 60 s (2396 stalls),
        # tpk_opt until its swing repeats with no gas crossing the valve (it can never reach the muzzle)
        assert ours.stalls < ref["stalls"] and "oscillates in the tube for good" in ours.message
        return
    assert ours.stalls == ref["stalls"], ours.message
    if ref["status"] == "ok":
        assert ours.exit_speed_mps == pytest.approx(ref["exit_speed"], rel=REL), "exit speed"
        assert ours.exit_time_s == pytest.approx(ref["exit_time"], rel=REL), "exit time"
    else:
        assert ours.exit_speed_mps is None and ours.exit_time_s is None
    assert ours.peak_overload_g == pytest.approx(ref["peak_overload"], rel=REL), "peak overload"
    assert ours.peak_pressure_bar == pytest.approx(ref["peak_pressure"], rel=REL), "peak chamber pressure"
