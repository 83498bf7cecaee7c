import casadi as ca
import numpy as np
import pytest

from tpk_opt.gas import ideal as gas


def test_critical_pressure_ratio_air():
    # textbook value for gamma = 1.4: (2/2.4)**3.5 = 0.528282
    assert gas.critical_pressure_ratio(1.4) == pytest.approx(0.528282, abs=1e-6)


def test_choked_flow_function_air():
    # sqrt(1.4 * (2/2.4)**6) = 0.684731 (isentropic nozzle tables)
    assert gas.choked_flow_function(1.4) == pytest.approx(0.684731, abs=1e-6)


@pytest.mark.parametrize("gamma", [1.4, 5.0 / 3.0, 1.3])
def test_flow_function_continuous_at_critical_ratio(gamma):
    bcr = gas.critical_pressure_ratio(gamma)
    below, above = gas.flow_function(bcr * (1 - 1e-10), gamma), gas.flow_function(bcr * (1 + 1e-10), gamma)
    assert above == pytest.approx(below, rel=1e-9)
    # and the subcritical formula, evaluated plainly at beta_cr, equals the choked one
    plain = np.sqrt(2 * gamma / (gamma - 1) * (bcr ** (2 / gamma) - bcr ** ((gamma + 1) / gamma)))
    assert plain == pytest.approx(gas.choked_flow_function(gamma), rel=1e-12)


def test_flow_function_shape():
    beta = np.linspace(0, 1, 2001)
    psi = gas.flow_function(beta, 1.4)
    assert psi[-1] == 0.0
    assert np.all(np.diff(psi) <= 1e-15)  # non-increasing in beta
    assert np.all(psi[beta <= gas.critical_pressure_ratio(1.4)] == gas.choked_flow_function(1.4))
    assert gas.flow_function(1.2, 1.4) == 0.0  # no reverse flow


def test_same_numbers_for_floats_arrays_and_casadi():
    b = ca.SX.sym("b")
    f = ca.Function("f", [b], [gas.flow_function(b, 1.4)])
    for beta in (0.1, 0.6, 0.9, 0.999):
        assert float(f(beta)) == pytest.approx(gas.flow_function(beta, 1.4), rel=1e-14)
    arr = gas.flow_function(np.array([0.1, 0.6]), 1.4)
    assert isinstance(arr, np.ndarray) and arr.shape == (2,)


def test_derivative_finite_everywhere_including_equal_pressures():
    b = ca.SX.sym("b")
    df = ca.Function("df", [b], [ca.gradient(gas.flow_function(b, 1.4), b)])
    for beta in np.linspace(0, 1.5, 301):
        assert np.isfinite(float(df(beta)))


def test_orifice_mass_flow_reference():
    # 1 cm^2, mu = 1, 220 bar, 293.15 K, choked: A P1 psi / sqrt(R T)
    expected = 1e-4 * 220e5 * 0.684731 / np.sqrt(287 * 293.15)
    got = gas.orifice_mass_flow(220e5, 293.15, 1e5, 1e-4, 1.0, 1.4, 287.0)
    assert got == pytest.approx(expected, rel=1e-6)


def test_ideal_gas():
    # 1 kg of air at 287 K in 1 m^3 (R = 287): P = 287 * 287 = 82369 Pa
    assert gas.ideal_gas_pressure(1.0, 287.0, 1.0, 287.0) == pytest.approx(82369.0)
    assert gas.ideal_gas_mass(82369.0, 287.0, 1.0, 287.0) == pytest.approx(1.0)
