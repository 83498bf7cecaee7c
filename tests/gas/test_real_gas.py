"""Real-gas air (Lemmon et al. 2000) against CoolProp, and the launch model's variants.

References: CoolProp's HEOS "Air" (the same equation, an independent implementation) for the
properties and the isentropic nozzle; ``tests/real_gas_reference.py`` (CoolProp flashes in
other states, ``solve_ivp``) for a whole real-gas launch; ``tests/scipy_reference.py`` for
friction and wall heat with the ideal gas (``test_crosscheck_scipy.py``).
"""
import math

import casadi as ca
import numpy as np
import pytest
from conftest import run_cli

from tpk_opt import ConfigError, Launcher, simulate
from tpk_opt.gas import real_air, real_nozzle
from tpk_opt.model.dynamics import STATE, cylinder_entropy

#: The module's tests and test_design_series' run on one worker (``--dist loadgroup``): only it imports CoolProp.
pytestmark = pytest.mark.xdist_group("coolprop")

PRESSURES_PA = [1e5, 5e5, 20e5, 60e5, 120e5, 180e5, 220e5, 250e5]
TEMPERATURES_K = [200.0, 230.0, 260.0, 293.15, 320.0, 350.0]
REAL = Launcher.default().replace(equation_of_state="real-air")


@pytest.fixture(scope="module")
def coolprop():
    """CoolProp's property functions (the test extra: the tests that need them skip without it), imported
    by the first test that needs them, not as the module is collected (about 3 s on every xdist worker)."""
    return pytest.importorskip("CoolProp.CoolProp")


def _coolprop(cp, out, p, t):
    return cp.PropsSI(out, "P", p, "T", t, "Air")


@pytest.mark.parametrize("p", PRESSURES_PA)
def test_equation_of_state_against_coolprop(coolprop, p):
    """Pressure within 0.1 %, u and h within 0.5 kJ/kg (the issue's bounds; measured: 1e-15
    relative and 1e-7 kJ/kg, the same equation), density by Newton on p(rho, T) likewise."""
    t = np.array(TEMPERATURES_K)
    rho = np.array([_coolprop(coolprop, "D", p, x) for x in t])
    assert np.allclose(real_air.pressure(rho, t), p, rtol=1e-3)
    assert np.allclose(real_air.pressure(rho, t), p, rtol=1e-12)
    for name, fn in (("U", real_air.internal_energy), ("H", real_air.enthalpy)):
        ref = np.array([_coolprop(coolprop, name, p, x) for x in t])
        assert np.max(np.abs(fn(rho, t) - ref)) < 500.0
        assert np.max(np.abs(fn(rho, t) - ref)) < 1e-3
    assert np.allclose(real_air.entropy(rho, t), [_coolprop(coolprop, "S", p, x) for x in t], atol=1e-3)
    assert np.allclose(real_air.sound_speed(rho, t), [_coolprop(coolprop, "A", p, x) for x in t], rtol=1e-9)
    assert np.allclose(real_air.density(p, t), rho, rtol=1e-12)


def test_air_is_not_ideal_at_the_charge(coolprop):
    """What the variant is for: at 220 bar and 20 degC Z is about 1.04 and throttling to 1 bar
    cools the air by tens of kelvin (Joule-Thomson), where the ideal gas stays at 293 K."""
    rho = real_air.density(220e5, 293.15)
    z = 220e5 / (rho * real_air.GAS_CONSTANT_J_KG_K * 293.15)
    assert 1.03 < z < 1.05
    h = real_air.enthalpy(rho, 293.15)
    t_after = coolprop.PropsSI("T", "P", 1e5, "H", h, "Air")
    assert 293.15 - t_after > 20.0


@pytest.mark.parametrize("p0", [1.5e5, 20e5, 100e5, 220e5, 250e5])
@pytest.mark.parametrize("t0", [200.0, 293.15, 350.0])
def test_nozzle_flux_against_coolprop_isentropic_expansion(coolprop, p0, t0):
    """Choked and subcritical, within 0.5 % of CoolProp's isentropic expansion (measured: 2e-4)."""
    from real_gas_reference import Air

    air = Air()
    rho0, u0 = air.pt(p0, t0)
    ratios = [0.01, 0.3, 0.5, 0.6, 0.75, 0.9, 0.99]
    ours = real_nozzle.mass_flux(np.full(len(ratios), rho0), np.full(len(ratios), t0), np.array(ratios) * p0)
    ref = np.array([air.mass_flux(rho0, u0, r * p0) for r in ratios])
    assert np.max(np.abs(ours / ref - 1.0)) < 5e-3
    assert np.max(np.abs(ours / ref - 1.0)) < 5e-4


def test_nozzle_flux_is_smooth_at_the_choke_and_zero_without_a_pressure_drop():
    """Once continuously differentiable where it chokes (the flux's maximum); no reverse flow."""
    rho0, t0 = real_air.density(150e5, 280.0), 280.0
    p_star = real_nozzle.isentrope_knots(rho0, t0)[-1][2]
    p_star = float(ca.Function("p", [], [p_star])()["o0"])
    pd = ca.SX.sym("pd")
    flux = real_nozzle.mass_flux(rho0, t0, pd)
    fn = ca.Function("f", [pd], [flux, ca.jacobian(flux, pd)])
    below, above = (float(v) for v in fn(p_star * (1 - 1e-6))), (float(v) for v in fn(p_star * (1 + 1e-6)))
    (f_lo, d_lo), (f_hi, d_hi) = below, above
    assert f_lo == pytest.approx(f_hi, rel=1e-9)
    assert abs(d_lo) < 1e-12 and abs(d_hi) * p_star / f_hi < 1e-3
    assert real_nozzle.mass_flux(rho0, t0, 150e5) == 0.0 and real_nozzle.mass_flux(rho0, t0, 200e5) == 0.0


@pytest.mark.parametrize("variant", [
    {}, {"equation_of_state": "real-air"}, {"friction_force_n": 1500.0},
    {"wall_heat_transfer_w_m2_k": 800.0}, {"equation_of_state": "real-air", "wall_heat_transfer_w_m2_k": 800.0,
                                            "friction_force_n": 1500.0}])
def test_invariants_hold_in_every_variant(variant):
    """Total mass and total energy (with wall heat and friction work) conserved; the cylinder's
    entropy constant when adiabatic, and with wall heat it follows its balance
    ``m1 ds1/dt = Q1 / T1`` (outflow carries the cylinder's own entropy)."""
    la = Launcher.default().replace(**variant)
    r = simulate(la, 6.0, 26.0)
    assert r.status == "ok" and r.mass_residual < 1e-12 and r.energy_residual < 1e-9
    s = np.array([r.m1_kg, r.t1_k]).T
    state = np.zeros((len(s), len(STATE)))
    state[:, STATE.m1_kg], state[:, STATE.t1_k] = s[:, 0], s[:, 1]
    entropy = np.array([float(cylinder_entropy(la, row)) for row in state])
    if la.wall_heat_transfer_w_m2_k == 0.0:
        assert np.ptp(entropy) < 1e-6 * abs(entropy[0]) + 1e-6
    else:
        q1 = la.wall_heat_transfer_w_m2_k * la.cylinder_wall_area_m2 * (la.air_temperature_k - r.t1_k)
        rate = q1 / (r.m1_kg * r.t1_k)
        gained = float(np.sum(0.5 * (rate[1:] + rate[:-1]) * np.diff(r.time_s)))
        assert gained > 0.05 and entropy[-1] - entropy[0] == pytest.approx(gained, rel=1e-2)


@pytest.mark.slow
@pytest.mark.parametrize("pressure_bar, area_mm2", [(2.0, 12.7166), (10.0, 43.1407)])
def test_real_gas_launch_against_coolprop_solve_ivp(coolprop, pressure_bar, area_mm2):
    """Exit speed within 0.02 m/s (the issue's bound; measured 3e-6 m/s), peak within 1e-3 g."""
    from real_gas_reference import launch

    ours, ref = simulate(REAL, pressure_bar, area_mm2), launch(REAL, pressure_bar, area_mm2)
    assert abs(ours.exit_speed_mps - ref["exit_speed"]) < 0.02
    assert abs(ours.exit_speed_mps - ref["exit_speed"]) < 1e-4
    assert ours.exit_time_s == pytest.approx(ref["exit_time"], rel=1e-6)
    assert ours.peak_overload_g == pytest.approx(ref["peak_overload"], abs=1e-3)


def test_real_air_refuses_the_ideal_gas_keys(tmp_path, capsys):
    with pytest.raises(ConfigError, match=r"gas\.gamma is not used with gas\.equation_of_state = \"real-air\""):
        Launcher.from_dict({"gas": {"equation_of_state": "real-air", "gamma": 1.4}})
    bad = tmp_path / "bad.toml"
    bad.write_text('[gas]\nequation_of_state = "real-air"\ngas_constant_j_kg_k = 287.0\n')
    code, out, err = run_cli(capsys, "simulate", "--config", bad, "--pressure", 6)
    assert code == 2 and "gas.gas_constant_j_kg_k is not used" in err and err.count("\n") == 1 and not out


def test_unknown_equation_of_state_is_refused():
    with pytest.raises(ConfigError, match=r"gas\.equation_of_state = 'van-der-waals': must be one of 'ideal', "
                                          r"'real-air'"):
        Launcher.from_dict({"gas": {"equation_of_state": "van-der-waals"}})


def test_friction_holds_the_vehicle_until_the_pressure_force_exceeds_it():
    """With friction the vehicle starts later (the chamber must first build the force) and exits
    slower; a friction above anything the chamber can push gives no exit, not an error."""
    free = simulate(Launcher.default(), 6.0, 26.3934)
    la = Launcher.default().replace(friction_force_n=3000.0)
    held = simulate(la, 6.0, 26.3934)
    force = (held.p2_bar - 6.0) * 1e5 * la.piston_area_m2
    still = held.x_m <= 0.0
    assert np.all(force[still][:-1] <= 3000.0 + 1e-6) and held.exit_speed_mps < free.exit_speed_mps
    assert math.isclose(held.overload_g[~still][1], (force[~still][1] - 3000.0) / la.vehicle_mass_kg / 9.80665,
                        rel_tol=1e-9)
    stuck = simulate(Launcher.default().replace(friction_force_n=5e5), 6.0, 26.3934)
    assert stuck.status == "no-exit" and stuck.exit_speed_mps is None


def test_friction_tolerance_joins_the_robust_box():
    from tpk_opt.config.tolerances import corners

    assert len(corners(Launcher.default())) == 16
    la = Launcher.default().replace(friction_force_n=500.0, tolerance_friction_force_n=500.0)
    box = corners(la)
    assert len(box) == 32 and {c["friction_force_n"] for c in box} == {0.0, 1000.0}
    with pytest.raises(ConfigError, match=r"tolerances\.friction_force_n = 600.0: the box -100"):
        Launcher.default().replace(friction_force_n=500.0, tolerance_friction_force_n=600.0)


def test_a_real_gas_table_records_its_variant_and_the_gate_resimulates_it(capsys, tmp_path):
    """The table's meta records the equation of state; the gate re-simulates with the pinned
    configuration's variant: PASS with the real-air configuration, FAIL against the ideal one
    (which first names the variant, then every claim the ideal gas contradicts)."""
    from tpk_opt import build_table

    table = build_table(REAL, pressures_bar=[2.0, 5.0, 8.0])
    assert table.meta["config"]["gas"]["equation_of_state"] == "real-air"
    path, config = tmp_path / "real.csv", tmp_path / "real.toml"
    table.write(path)
    config.write_text('[gas]\nequation_of_state = "real-air"\n')
    code, out, _ = run_cli(capsys, "check", path, "--config", config)
    assert code == 0 and "PASS" in out
    code, out, _ = run_cli(capsys, "check", path)
    assert code == 1 and "meta.config.gas.equation_of_state: table 'real-air', configuration 'ideal'" in out
    assert "stated exit_speed_mps" in out


def test_real_gas_sensitivities_are_exact():
    """The exact CasADi derivatives work through the real-gas equation of state and nozzle: they
    match central differences of the adaptive simulation (steps 1e-3 mm2, measured 1e-9 apart)."""
    from tpk_opt.model.sensitivity import launch_sensitivities

    _, dv, dn = launch_sensitivities(REAL, 6.0, 29.0, ("area_mm2",))
    up, down = simulate(REAL, 6.0, 29.001), simulate(REAL, 6.0, 28.999)
    assert dv["area_mm2"] == pytest.approx((up.exit_speed_mps - down.exit_speed_mps) / 0.002, rel=1e-6)
    assert dn["area_mm2"] == pytest.approx((up.peak_overload_g - down.peak_overload_g) / 0.002, rel=1e-6)
