"""Rare-event probabilities (`tpk-opt reliability`): FORM on a case with a known answer, importance
sampling against plain Monte Carlo, determinism, the command line."""
import json

import pytest
from conftest import run_cli as run

from tpk_opt import montecarlo, simulate
from tpk_opt.core.errors import InputError
from tpk_opt.uncertainty.reliability import reliability

#: Only the discharge coefficient uncertain (0.95 +- 0.04), the motor exact: 1-D, monotone.
ONE_VARIABLE = {"tolerance_air_temperature_k": 0.0, "tolerance_cylinder_pressure_bar": 0.0,
                "tolerance_vehicle_mass_kg": 0.0, "tolerance_discharge_coefficient": 0.04,
                "tolerance_motor_steps": 0}
STEPS = 120


def critical_mu(launcher):
    """The discharge coefficient at which the adaptive peak reaches the limit (bisection; the peak rises
    with mu)."""
    area = float(launcher.valve.area_mm2(launcher.motor.angle_deg(STEPS)))
    lo, hi = 0.91, 0.99

    def peak(mu):
        return simulate(launcher, 10.0, area, discharge_coefficient=mu).peak_overload_g

    assert peak(lo) < launcher.max_overload_g < peak(hi)
    for _ in range(50):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if peak(mid) < launcher.max_overload_g else (lo, mid)
    return 0.5 * (lo + hi)


def exact_probability(launcher):
    """P(peak > limit) when mu alone is uniform over 0.91 ... 0.99: the share of the range above it."""
    return (0.99 - critical_mu(launcher)) / 0.08


@pytest.fixture(scope="module")
def one_variable(launcher):
    la = launcher.replace(**ONE_VARIABLE)
    return la, exact_probability(la)


def test_form_is_exact_for_one_monotone_variable(one_variable):
    la, exact = one_variable
    res = reliability(la, 10.0, STEPS, samples=2000, seed=3)
    event = res.over_limit
    assert res.variables == ("discharge_coefficient",)
    assert 0.05 < exact < 0.5
    # one monotone variable: the failure domain is a half-line in u, so FORM is exact up to its tolerance
    assert event.probability_form == pytest.approx(exact, rel=1e-4)
    assert abs(event.probability - exact) <= 4 * event.probability_standard_error
    assert event.design_point["discharge_coefficient"] == pytest.approx(0.99 - 0.08 * exact, abs=1e-5)
    assert event.beta > 0
    again = reliability(la, 10.0, STEPS, samples=2000, seed=3)
    assert again.over_limit.probability == event.probability  # a seed gives the same answer


@pytest.mark.slow
def test_importance_sampling_agrees_with_plain_monte_carlo(launcher):
    """At the nominal 10 bar setting (278 steps, about 0.5 % over the limit) over the default box."""
    res = reliability(launcher, 10.0, 278, samples=4000, seed=1)
    plain = montecarlo(launcher, 10.0, 278, 20000, seed=3)
    se = (res.over_limit.probability_standard_error ** 2 + plain.fraction_over_limit_standard_error ** 2) ** 0.5
    assert abs(res.over_limit.probability - plain.fraction_over_limit) <= 3 * se
    # four curved variables: FORM alone is off by a factor of about 3 here, importance sampling is not
    assert res.over_limit.probability_standard_error < plain.fraction_over_limit_standard_error / 3


def test_bad_requests(launcher):
    with pytest.raises(InputError, match="samples = 5"):
        reliability(launcher, 10.0, 278, samples=5)
    with pytest.raises(InputError, match="min_speed_mps = -1"):
        reliability(launcher, 10.0, 278, min_speed_mps=-1.0)
    flat = launcher.replace(tolerance_air_temperature_k=0.0, tolerance_cylinder_pressure_bar=0.0,
                            tolerance_vehicle_mass_kg=0.0, tolerance_discharge_coefficient=0.0)
    with pytest.raises(InputError, match="nothing is uncertain"):
        reliability(flat, 10.0, 278)


def test_cli_reliability_json(capsys, tmp_path):
    cfg = tmp_path / "one.toml"
    cfg.write_text("[tolerances]\nair_temperature_k = 0\ncylinder_pressure_bar = 0\nvehicle_mass_kg = 0\n"
                   "discharge_coefficient = 0.04\nmotor_steps = 0\n")
    code, out, _ = run(capsys, "reliability", "--pressure", "10", "--motor-steps", STEPS, "--samples", "500",
                       "--min-speed", "18", "--config", cfg, "--json")
    data = json.loads(out)
    assert code == 0
    for key in ("probability_over_limit", "probability_over_limit_standard_error", "beta", "design_point",
                "probability_below_speed", "probability_below_speed_standard_error"):
        assert key in data
    assert set(data["design_point"]) == {"discharge_coefficient"}
    code, _, err = run(capsys, "reliability", "--pressure", "10", "--samples", "3")
    assert code == 2 and "argument --samples" in err
    # the text names each variable's law: a normal one from [uncertainty], else the box's uniform one
    cfg.write_text(cfg.read_text() + "[uncertainty]\ndischarge_coefficient = 0.0075\n")
    code, out, _ = run(capsys, "reliability", "--pressure", "10", "--motor-steps", STEPS, "--samples", "500",
                       "--config", cfg)
    assert code == 0 and "uncertain: discharge_coefficient (normal, std 0.0075)" in out
    cfg.write_text(cfg.read_text().split("[uncertainty]")[0])
    code, out, _ = run(capsys, "reliability", "--pressure", "10", "--motor-steps", STEPS, "--samples", "500",
                       "--config", cfg)
    assert code == 0 and "uncertain: discharge_coefficient (uniform +- 0.04)" in out


def test_a_normal_law_from_the_uncertainty_section(launcher, one_variable):
    """[uncertainty] gives mu a normal law (0.95, 0.0075): FORM is again exact in one monotone variable,
    P = 1 - Phi((mu_c - 0.95) / 0.0075), and Monte Carlo draws that law."""
    import math

    la = one_variable[0].replace(uncertainty_discharge_coefficient=0.0075)
    mu_c = critical_mu(one_variable[0])
    exact = 0.5 * math.erfc((mu_c - 0.95) / (0.0075 * math.sqrt(2)))
    res = reliability(la, 10.0, STEPS, samples=2000, seed=4)
    assert res.over_limit.probability_form == pytest.approx(exact, rel=1e-4)
    assert abs(res.over_limit.probability - exact) <= 4 * res.over_limit.probability_standard_error
    draws = montecarlo(la, 10.0, STEPS, 4000, seed=4).parameters["discharge_coefficient"]
    assert abs(draws.mean() - 0.95) < 4 * 0.0075 / 4000 ** 0.5 and abs(draws.std() / 0.0075 - 1) < 0.05
    with pytest.raises(ValueError, match="uncertainty.discharge_coefficient = 0.01: a normal"):
        launcher.replace(uncertainty_discharge_coefficient=0.01)
