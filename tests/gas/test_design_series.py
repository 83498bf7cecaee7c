"""The design path's real-gas model: the isentrope series (cylinder and valve), the low-density fit
(chamber), and the Shooter that runs on them with the exact model for rows outside them.

References: the exact Lemmon equation (:mod:`tpk_opt.gas.real_air`, itself tested against CoolProp in
``test_real_gas.py``); CoolProp's isentropic expansion (``real_gas_reference.Air``) for the valve
flux; the exact model's design path (``Shooter(series=False)``) for whole launches.
"""
import casadi as ca
import numpy as np
import pytest

from tpk_opt import Launcher
from tpk_opt.designpath.graph import RowParameters, columns
from tpk_opt.designpath.shooting import Shooter
from tpk_opt.gas import dilute_air, isentrope_series, real_air
from tpk_opt.gas.thermo import GasChoice
from tpk_opt.model.dynamics import STATE

REAL = Launcher.default().replace(equation_of_state="real-air")
CHARGES = [(220e5, 293.15), (250e5, 350.0), (100e5, 250.0), (30e5, 300.0)]

#: One worker runs the module and test_real_gas (``--dist loadgroup``): the series' functions are built
#: once, and only that worker imports CoolProp.
pytestmark = pytest.mark.xdist_group("coolprop")


def test_dilute_fit_against_the_exact_equation():
    """Over its domain (up to 40 kg/m3, 200-450 K): pressure within 5e-6, u and h within 0.5 J/kg,
    c_v within 1e-4, (du/drho)_T within 0.05 J m3/kg2 of about 200 (measured 2.4e-6, 0.34 J/kg,
    5.3e-5, 0.035)."""
    rho, t = (a.ravel() for a in np.meshgrid(np.linspace(0.2, 40.0, 31), np.linspace(200.0, 450.0, 29)))
    fit = dilute_air.properties(rho, t)
    exact = real_air.properties(rho, t, ("p_pa", "u_j_kg", "h_j_kg", "cv_j_kg_k", "du_drho"))
    assert np.max(np.abs(fit[0] / exact[0] - 1.0)) < 5e-6
    assert np.max(np.abs(fit[1] - exact[1])) < 0.5
    assert np.max(np.abs(fit[2] - exact[2])) < 0.5
    assert np.max(np.abs(fit[3] / exact[3] - 1.0)) < 1e-4
    assert np.max(np.abs(fit[4] - exact[4])) < 0.05
    assert np.array_equal(dilute_air.inside(np.array([39.0, 41.0, 20.0, 20.0]), np.array([300.0, 300.0, 190.0, 460.0])),
                          [1, 0, 0, 0])


@pytest.fixture(scope="module")
def series_functions():
    p10, t0 = ca.SX.sym("P10"), ca.SX.sym("T0")
    make = ca.Function("series", [p10, t0], [isentrope_series.series(p10, t0)])
    c, rho1, p_down = ca.SX.sym("c", isentrope_series.SIZE), ca.SX.sym("rho1"), ca.SX.sym("p_down")
    cylinder = ca.Function("cylinder", [c, rho1, p_down], list(isentrope_series.cylinder(c, rho1, p_down)))
    return make, cylinder


def _on_isentrope(rho10, t0, rho1):
    """The exact temperature at ``rho1`` on the isentrope of ``(rho10, T0)`` (Newton on s)."""
    s0 = real_air.entropy(rho10, t0)
    t = t0 * (rho1 / rho10) ** 0.4
    for _ in range(30):
        s, cv = real_air.properties(rho1, t, ("s_j_kg_k", "cv_j_kg_k"))
        t = t - (s - s0) / (cv / t)
    return t


@pytest.mark.parametrize("charge", CHARGES)
def test_series_follow_the_exact_isentrope(series_functions, charge):
    """Down to half the charge's density: pressure within 1e-6, enthalpy within 0.1 J/kg and
    d ln T / d ln rho within 1e-7 of the exact equation on its isentrope (measured 2.2e-7,
    0.056 J/kg, 1.6e-8)."""
    make, cylinder = series_functions
    p10, t0 = charge
    c = np.asarray(make(p10, t0)).ravel()
    rho10 = real_air.density(p10, t0)
    for ratio in np.linspace(0.5, 1.0, 6):
        t1 = _on_isentrope(rho10, t0, ratio * rho10)
        p, h, g = real_air.properties(ratio * rho10, t1, ("p_pa", "h_j_kg", "grueneisen"))
        p1, h1, g1, _ = (float(v) for v in cylinder(c, ratio * rho10, 1e5))
        assert abs(p1 / p - 1.0) < 1e-6
        assert abs(h1 - h) < 0.1
        assert abs(g1 - g) < 1e-7


@pytest.mark.parametrize("charge", CHARGES[:3])
def test_series_flux_against_coolprop_isentropic_expansion(series_functions, charge):
    """Choked and subcritical (to 90 % of the cylinder pressure), within 2e-5 of CoolProp's
    isentropic expansion from the cylinder's state on the isentrope (measured 1.4e-6 against a
    direct two-variable Newton solve; the exact model's own nozzle is within 5e-5)."""
    pytest.importorskip("CoolProp.CoolProp")
    from real_gas_reference import Air
    air = Air()
    make, cylinder = series_functions
    p10, t0 = charge
    c = np.asarray(make(p10, t0)).ravel()
    rho10 = real_air.density(p10, t0)
    for ratio in (1.0, 0.7, 0.5):
        rho1 = ratio * rho10
        t1 = _on_isentrope(rho10, t0, rho1)
        p1, u1 = real_air.pressure(rho1, t1), real_air.internal_energy(rho1, t1)
        for r in (0.05, 0.5, 0.6, 0.75, 0.9):
            ours = float(cylinder(c, rho1, r * p1)[3])
            assert abs(ours / air.mass_flux(rho1, u1, r * p1) - 1.0) < 2e-5, (ratio, r)
        # no reverse flow: above p1 only the series' round-off (under 1e-9 of the choked flux)
        assert 0.0 <= float(cylinder(c, rho1, 1.01 * p1)[3]) < 1e-9 * float(cylinder(c, rho1, 0.05 * p1)[3])


def _figures(shooter, launcher, pressures_bar, openings, **physics):
    par = columns([RowParameters.of(launcher, b, **physics) for b in pressures_bar])
    return shooter.figures(np.asarray(openings, float), np.ones(len(openings)), par)


def test_series_design_path_agrees_with_the_exact_model():
    """The default launcher's rows from 1 to 11 bar: exit speed within 2e-5 m/s and peak overload
    within 1e-4 g of the exact model's design path (measured 6e-6 m/s, 3e-5 g; the exact model's
    nozzle interpolation is itself good to 5e-5)."""
    assert REAL.geometry.gas.on_series and not Launcher.default().geometry.gas.on_series
    series, exact = Shooter(REAL.geometry, use_cache=False), Shooter(REAL.geometry, use_cache=False, series=False)
    assert series.series and not exact.series
    pressures, openings = [1.0, 2.0, 4.0, 6.0, 8.0, 10.0, 11.0], [0.3, 0.35, 0.4, 0.5, 0.6, 0.8, 1.0]
    a, b = _figures(series, REAL, pressures, openings), _figures(exact, REAL, pressures, openings)
    assert a["exits"].all() and b["exits"].all()
    assert np.max(np.abs(a["exit_speed_mps"] - b["exit_speed_mps"])) < 2e-5
    assert np.max(np.abs(a["peak_overload_g"] - b["peak_overload_g"])) < 1e-4


def test_rows_outside_the_series_run_on_the_exact_model():
    """A charge colder than the series' range (230 K) gives NaN on the series and is evaluated on
    the exact model: its figures are the exact model's to the last digit, while the row beside it
    stays on the series."""
    series, exact = Shooter(REAL.geometry, use_cache=False), Shooter(REAL.geometry, use_cache=False, series=False)
    par = columns([RowParameters.of(REAL, 6.0, air_temperature_k=230.0), RowParameters.of(REAL, 6.0)])
    w = np.array([[0.5, 0.5], [1.0, 1.0]])
    raw = series.shoot.map(2)(w, series.with_series(par))[0]
    assert not np.isfinite(np.asarray(raw)[:, :33]).all() and np.isfinite(np.asarray(raw)[:, 33:]).all()
    a = series.figures(w[0], w[1], par)
    b = exact.figures(w[0], w[1], par)
    assert a["exit_speed_mps"][0] == b["exit_speed_mps"][0]
    assert a["peak_overload_g"][0] == b["peak_overload_g"][0]
    assert a["exit_speed_mps"][1] != b["exit_speed_mps"][1]
    assert abs(a["exit_speed_mps"][1] - b["exit_speed_mps"][1]) < 2e-5


def test_series_launch_keeps_mass_and_the_cylinder_entropy():
    """Invariants on the series: the gas mass is conserved to round-off, and the cylinder's
    exact entropy at the integrated (rho1, T1) stays at the charge's within 1e-4 J/(kg K)."""
    shooter = Shooter(REAL.geometry, use_cache=False)
    par = columns([RowParameters.of(REAL, 6.0)])
    states = shooter.trajectories(np.array([0.6]), np.array([1.0]), par)[0][:, :, 0]
    mass = states[STATE.m1_kg] + states[STATE.m2_kg]
    assert np.max(np.abs(mass / mass[0] - 1.0)) < 1e-12
    rho1 = states[STATE.m1_kg] / REAL.cylinder_volume_m3
    s = real_air.entropy(rho1, states[STATE.t1_k])
    assert rho1[-1] < 0.95 * rho1[0]  # the cylinder did empty
    assert np.max(np.abs(s - s[0])) < 1e-4


def test_the_compiled_form_computes_the_same_numbers():
    """What the compiled cache stores for the series (MX calling the right-hand side per stage, which
    compiles in about a minute where the flat graph took five) evaluates, in the virtual machine, to
    the flat graph's numbers within 1e-12 relative."""
    shooter = Shooter(REAL.geometry, use_cache=False)
    par = shooter.with_series(columns([RowParameters.of(REAL, b) for b in (2.0, 10.0)]))
    w = np.array([[0.4, 0.8], [1.0, 1.1]])
    stored = dict(zip(("shoot", "newton", "exit"), shooter.functions[:3]))
    assert all(isinstance(f, ca.Function) for f in stored.values()) and len(shooter.functions) == 4
    for name, compiled_form in stored.items():
        flat = getattr(shooter, name)
        assert flat.n_instructions() > 20 * compiled_form.n_instructions()  # not the same graph
        for a, b in zip(flat.map(2)(w, par), compiled_form.map(2)(w, par)):
            a, b = np.asarray(a), np.asarray(b)
            assert np.allclose(a, b, rtol=1e-12, atol=1e-12 * np.max(np.abs(a)))
    c = np.asarray(shooter.functions[3](220e5, 293.15)).ravel()
    assert np.array_equal(c, shooter.with_series(columns([RowParameters.of(REAL, 2.0)]))[-len(c):, 0])


@pytest.mark.extended  # CI's budget (10 minutes): -m extended
def test_a_table_on_the_series_has_the_exact_models_settings(monkeypatch):
    """The same motor steps and statuses at 2, 6 and 10 bar as a table on the exact model, its
    figures within 2e-5 m/s and 1e-4 g (slow: the valve-limited 10 bar row is scanned over the
    whole step range, on the exact model about 30 s)."""
    from tpk_opt import build_table
    from tpk_opt.designpath import shooting

    pressures = [2.0, 6.0, 10.0]
    on = build_table(REAL, pressures_bar=pressures, refine=False)
    monkeypatch.setattr(GasChoice, "on_series", property(lambda self: False))
    shooting.shooter_of.cache_clear()
    try:
        off = build_table(REAL, pressures_bar=pressures, refine=False)
    finally:
        shooting.shooter_of.cache_clear()
    assert [r["motor_steps"] for r in on.rows] == [r["motor_steps"] for r in off.rows]
    assert [r["status"] for r in on.rows] == [r["status"] for r in off.rows] == ["ok", "ok", "valve-limited"]
    for a, b in zip(on.rows, off.rows):
        assert abs(a["exit_speed_mps"] - b["exit_speed_mps"]) < 2e-5
        assert abs(a["peak_overload_g"] - b["peak_overload_g"]) < 1e-4
