"""The main valve's opening time ([valve] opening_time_s): the flow area min(A, A_max t / t_open).

Against the independent scipy model (tests/scipy_reference.py, split at the ramp's corner), the
physics the ramp must show, the seed's figures at an instant opening, and the exact sensitivities
with respect to the opening time and the full-open area against central differences.
"""
import numpy as np
import pytest
from scipy_reference import Plain, launch

from tpk_opt import launch_sensitivities, simulate
from tpk_opt.gas.ideal import critical_pressure_ratio

#: (pressure_bar, area_mm2): a throttled shallow launch (corner at 0.27 t_open) and the open valve at 11 bar.
RAMP_CASES = [(2.0, 12.7), (11.0, 46.9351)]


@pytest.mark.parametrize("opening_time_s", [0.005, 0.02])
@pytest.mark.parametrize("pressure_bar, area_mm2", RAMP_CASES)
def test_ramp_agrees_with_scipy(launcher, opening_time_s, pressure_bar, area_mm2):
    """Exit speed within 1e-7 and peak overload within 1e-6 relative (measured: 2e-9 and 1.7e-8 at
    worst, the open valve at 11 bar with 0.02 s): CVODES steps across the ramp's corner unaided."""
    la = launcher.replace(opening_time_s=opening_time_s)
    ours, ref = simulate(la, pressure_bar, area_mm2), launch(Plain.from_launcher(la, pressure_bar, area_mm2))
    assert ours.status == ref["status"] == "ok"
    assert ours.exit_speed_mps == pytest.approx(ref["exit_speed"], rel=1e-7)
    assert ours.exit_time_s == pytest.approx(ref["exit_time"], rel=1e-7)
    assert ours.peak_overload_g == pytest.approx(ref["peak_overload"], rel=1e-6)
    assert max(ours.mass_residual, ours.energy_residual) < 1e-9


def test_an_instant_opening_is_the_seed_model(launcher):
    """opening_time_s = 0 (the default) gives the seed's figures (recorded before the ramp existed;
    on this machine they are equal bit for bit)."""
    assert launcher.opening_time_s == 0.0
    r = simulate(launcher, 6.0, 30.0)
    seed = (20.670607496272883, 54.52750590547943, 0.07931045612604203, 14.714779383335966)
    assert (r.exit_speed_mps, r.peak_overload_g, r.exit_time_s, r.peak_pressure_bar) == pytest.approx(
        seed, rel=1e-12, abs=0)
    _, d_speed, d_over = launch_sensitivities(launcher, 6.0, 30.0, ["area_mm2"])
    assert d_speed["area_mm2"] == pytest.approx(0.4601689985936167, rel=1e-8)
    assert d_over["area_mm2"] == pytest.approx(1.3834135765985427, rel=1e-8)


def test_exit_speed_falls_with_the_opening_time(launcher):
    """The open valve at 6 bar: every millisecond the main valve takes costs exit speed and peak."""
    runs = [simulate(launcher.replace(opening_time_s=t), 6.0) for t in (0.0, 0.002, 0.005, 0.01, 0.02)]
    speeds, peaks = [r.exit_speed_mps for r in runs], [r.peak_overload_g for r in runs]
    assert all(a > b for a, b in zip(speeds, speeds[1:])), speeds
    assert all(a > b for a, b in zip(peaks, peaks[1:])), peaks
    assert all(a < b for a, b in zip([r.exit_time_s for r in runs], [r.exit_time_s for r in runs[1:]]))


def test_the_ball_valve_reaches_its_own_area_at_its_time(launcher):
    """A ball-valve area below A_max is reached at t = t_open A / A_max: while the flow is choked, the
    flow area the histories imply, mdot sqrt(R T1) / (mu P1 psi*), is min(A, A_max t / t_open)."""
    t_open, area = 0.02, 12.7
    la = launcher.replace(opening_time_s=t_open)
    r = simulate(la, 2.0, area)
    g, gas_r = la.gamma, la.gas_constant_j_kg_k
    psi = np.sqrt(g * (2 / (g + 1)) ** ((g + 1) / (g - 1)))
    choked = (r.p2_bar / r.p1_bar < critical_pressure_ratio(g)) & (r.time_s > 0)
    t = r.time_s[choked]
    implied = r.mass_flow_kg_s[choked] * np.sqrt(gas_r * r.t1_k[choked]) / (
        la.discharge_coefficient * r.p1_bar[choked] * 1e5 * psi) * 1e6
    corner = t_open * area / la.valve_area_max_mm2
    assert t.min() < corner / 4 and t.max() > 2 * corner  # the samples span the corner, choked
    np.testing.assert_allclose(implied, np.minimum(area, la.valve_area_max_mm2 * t / t_open), rtol=1e-9)
    assert np.all(implied[t < corner] < area) and np.all(implied[t > corner] == pytest.approx(area, rel=1e-9))


@pytest.mark.parametrize("area_mm2", [None, 30.0])
def test_ramp_sensitivities_against_central_differences(launcher, area_mm2):
    """d/d(opening_time_s) and d/d(valve_area_max_mm2) (the ramp's A_max, the ball valve's area held)
    by CVODES sensitivities, against central differences of the adaptive simulation (steps 1e-4 s
    and 0.2 mm2; measured agreement 1e-5 and 2e-4 relative)."""
    la = launcher.replace(opening_time_s=0.005)
    names = ("opening_time_s", "valve_area_max_mm2")
    _, d_speed, d_over = launch_sensitivities(la, 5.0, area_mm2, names)
    a_max = la.valve_area_max_mm2
    steps = {"opening_time_s": (1e-4, lambda d: {"opening_time_s": 0.005 + d}, 2e-4),
             "valve_area_max_mm2": (0.2, lambda d: {"valve_area_max_m2": (a_max + d) * 1e-6}, 5e-4)}
    for name in names:
        h, physics, rel = steps[name]
        up, down = simulate(la, 5.0, area_mm2, **physics(h)), simulate(la, 5.0, area_mm2, **physics(-h))
        assert d_speed[name] == pytest.approx((up.exit_speed_mps - down.exit_speed_mps) / (2 * h), rel=rel), name
        assert d_over[name] == pytest.approx((up.peak_overload_g - down.peak_overload_g) / (2 * h), rel=rel), name
    assert d_speed["opening_time_s"] < 0 and d_speed["valve_area_max_mm2"] > 0
