"""In-launch valve schedules (`tpk-opt schedule`): the moving-valve model, its adaptive re-simulation,
the optimal-control problem against both limits (slow actuator -> fixed setting, fast -> the
constant-acceleration bound), the rate limit, the command line."""
import csv
import io
import json

import casadi as ca
import numpy as np
import pytest
from conftest import run_cli as run

from tpk_opt import optimize, simulate
from tpk_opt.config.valve import MeasuredValve
from tpk_opt.core.errors import InputError
from tpk_opt.model.schedule_model import constant_acceleration_bound_g
from tpk_opt.model.schedule_sim import simulate_schedule
from tpk_opt.scheduling.valve_schedule import AGREE_OVERLOAD_G, rate_tradeoff, schedule

#: The module's tests share its solved fixtures: one worker computes them once (``--dist loadgroup``).
pytestmark = pytest.mark.xdist_group("schedule")


def test_valve_area_of_a_symbol(launcher):
    """The characteristic evaluates on CasADi symbols (what the moving-valve model needs) exactly as on
    numbers, geometric and measured."""
    theta = ca.SX.sym("theta")
    measured = MeasuredValve((0.0, 20.0, 60.0), (46.9351, 20.0, 0.0))
    for valve in (launcher.valve, measured):
        f = ca.Function("area", [theta], [valve.area_mm2(theta)])
        for angle in (0.0, 7.5, 20.0, 33.3, 59.0):
            assert float(f(angle)) == pytest.approx(float(valve.area_mm2(angle)), rel=1e-12, abs=1e-12)


@pytest.mark.parametrize("pressure, variant", [(2.0, {}), (10.0, {}),
                                               (6.0, {"friction_force_n": 500.0, "wall_heat_transfer_w_m2_k": 300.0})])
def test_a_held_angle_is_the_fixed_setting(launcher, pressure, variant):
    """A schedule that holds the angle re-simulates the fixed-setting launch of simulate() (an independent
    integration of the same model without the angle state), also with friction and wall heat."""
    launcher = launcher.replace(**variant)
    setting = optimize(launcher, pressure, resimulate=False)
    angle = float(launcher.valve.angle_deg(setting.optimal_area_mm2))
    ref = simulate(launcher, pressure, float(launcher.valve.area_mm2(angle)))
    held = simulate_schedule(launcher, pressure, [0.0, 0.03, 0.2], [angle] * 3)
    assert held.success
    assert held.exit_speed_mps == pytest.approx(ref.exit_speed_mps, abs=1e-6)
    assert held.peak_overload_g == pytest.approx(ref.peak_overload_g, abs=1e-5)
    assert held.exit_time_s == pytest.approx(ref.exit_time_s, abs=1e-8)
    assert held.mass_residual < 1e-12 and held.energy_residual < 1e-8


@pytest.fixture(scope="module")
def six_bar(launcher):
    return dict(zip((1.0, 100.0, 1000.0), rate_tradeoff(launcher, 6.0, [1.0, 100.0, 1000.0])))


def test_resimulation_agrees_and_the_rate_limit_holds(launcher, six_bar):
    for rate, r in six_bar.items():
        assert r.status == "ok", r.message  # "ok" already says both agree within AGREE_SPEED_MPS/AGREE_OVERLOAD_G
        # the adaptive re-simulation conserves mass and energy (as the held angle's), and meets the target far
        # closer than the agreement "ok" promises: within 1e-4 m/s (measured 6e-7; the fixed-setting design path
        # is within 3e-5 m/s of the adaptive one, tpk_opt.gate.claims)
        assert r.launch.mass_residual < 1e-12 and r.launch.energy_residual < 1e-8
        assert r.resim_exit_speed_mps == pytest.approx(launcher.target_speed_mps, abs=1e-4)
        assert r.exit_speed_mps == pytest.approx(launcher.target_speed_mps, abs=1e-6)
        assert r.largest_rate_deg_s <= rate * (1 + 1e-6)
        assert r.angle_deg.min() >= 0.0 and r.angle_deg.max() < launcher.valve.closing_angle_deg
        assert np.all(np.diff(r.time_s) > 0) and r.time_s[-1] == pytest.approx(r.launch.exit_time_s, rel=1e-3)
    # measured agreement is far inside the promise
    assert max(abs(r.resim_peak_overload_g - r.peak_overload_g) for r in six_bar.values()) < 0.01


def test_a_slow_actuator_tends_to_the_fixed_setting_and_faster_is_better(six_bar):
    slow, mid, fast = six_bar[1.0], six_bar[100.0], six_bar[1000.0]
    assert slow.peak_overload_g == pytest.approx(slow.fixed_peak_overload_g, abs=0.1)
    assert slow.peak_overload_g <= slow.fixed_peak_overload_g + 0.01
    assert fast.resim_peak_overload_g < mid.resim_peak_overload_g < slow.resim_peak_overload_g
    assert fast.peak_overload_g < 0.4 * fast.fixed_peak_overload_g


@pytest.mark.slow  # CI's budget: the default suite runs in 2 minutes
def test_a_fast_actuator_approaches_the_constant_acceleration_bound(launcher):
    bound = constant_acceleration_bound_g(launcher.target_speed_mps, launcher.stroke_m)
    assert bound == pytest.approx(18.9 ** 2 / (2 * launcher.stroke_m * 9.80665))
    r = schedule(launcher, 2.0, 3000.0)
    assert r.status == "ok" and r.bound_overload_g == bound
    assert bound - 0.01 <= r.resim_peak_overload_g <= bound + 0.1


@pytest.mark.slow  # CI's budget: the default suite runs in 2 minutes
def test_under_a_limit_the_schedule_comes_closest_to_the_target(launcher):
    capped = schedule(launcher, 6.0, 100.0, max_overload_g=40.0)
    assert capped.status == "speed-limited"
    assert capped.resim_exit_speed_mps == pytest.approx(capped.exit_speed_mps, abs=1e-4)  # as for the ok schedules
    assert capped.exit_speed_mps < launcher.target_speed_mps - 0.5
    assert capped.resim_peak_overload_g <= 40.0 + AGREE_OVERLOAD_G
    assert capped.peak_overload_g <= 40.0 + 1e-6
    loose = schedule(launcher, 6.0, 100.0, max_overload_g=50.0)
    assert loose.status == "ok" and loose.exit_speed_mps == pytest.approx(18.9, abs=1e-6)


@pytest.mark.parametrize("kwargs, fragment", [
    ({"max_rate_deg_s": 0.0}, "max_rate_deg_s = 0.0: must be a finite number > 0"),
    ({"max_rate_deg_s": float("nan")}, "must be a finite number > 0"),
    ({"max_rate_deg_s": 10.0, "max_overload_g": -1.0}, "max_overload_g = -1.0"),
    ({"max_rate_deg_s": 10.0, "segments": 1}, "segments = 1"),
])
def test_bad_arguments_name_the_parameter(launcher, kwargs, fragment):
    with pytest.raises(InputError, match=fragment.replace("(", r"\(").replace(")", r"\)")):
        schedule(launcher, 6.0, **kwargs)


@pytest.mark.parametrize("times, angles, fragment", [
    ([0.0], [10.0], "need two arrays"),
    ([0.0, 0.1], [10.0], "need two arrays"),
    ([0.01, 0.1], [10.0, 10.0], "times_s: must start at 0"),
    ([0.0, 0.0], [10.0, 10.0], "times_s: must start at 0 and increase strictly"),
    ([0.0, 0.1], [10.0, 60.0], "angles_deg: must lie in"),
    ([0.0, 0.1], [-1.0, 10.0], "angles_deg: must lie in"),
])
def test_bad_schedules(launcher, times, angles, fragment):
    with pytest.raises(InputError, match=fragment):
        simulate_schedule(launcher, 6.0, times, angles)


def test_cli_schedule_json_and_csv(capsys, tmp_path):
    out = tmp_path / "s.csv"
    code, text, _ = run(capsys, "schedule", "--pressure", "6", "--max-rate-deg-s", "300", "--json", "-o", out)
    assert code == 0
    payload = json.loads(text)
    for key in ("exit_speed_mps", "peak_overload_g", "fixed_peak_overload_g", "bound_overload_g", "schedule"):
        assert key in payload
    assert payload["peak_overload_g"] < payload["fixed_peak_overload_g"]
    rows = list(csv.DictReader(io.StringIO(out.read_text())))
    assert list(rows[0]) == ["time_s", "angle_deg", "area_mm2", "motor_steps"] and len(rows) == 25
    t = np.array([float(r["time_s"]) for r in rows])
    a = np.array([float(r["angle_deg"]) for r in rows])
    assert np.max(np.abs(np.diff(a) / np.diff(t))) <= 300.0 * (1 + 1e-6)
    assert all(int(r["motor_steps"]) == round(float(r["angle_deg"]) / 0.01125) for r in rows)


@pytest.mark.slow  # 3 s: the trade-off of three rates and its figure
def test_cli_rates_tradeoff_with_plot(capsys, tmp_path):
    code, text, err = run(capsys, "schedule", "--depth", "20", "--rates", "10,1000", "--plot", tmp_path,
                          "-o", tmp_path / "t.csv")
    assert code == 0 and "constant-acceleration bound 17.705 g" in text
    assert (tmp_path / "schedule_tradeoff.png").stat().st_size > 0
    rows = list(csv.DictReader(io.StringIO((tmp_path / "t.csv").read_text())))
    assert [float(r["rate_deg_s"]) for r in rows] == [10.0, 1000.0]
    assert float(rows[1]["peak_overload_g"]) < float(rows[0]["peak_overload_g"])


@pytest.mark.parametrize("argv, fragment", [
    (["--pressure", "6", "--max-rate-deg-s", "0"], "argument --max-rate-deg-s: 0.0: must be a finite number > 0"),
    (["--pressure", "6", "--rates", "10,x"], "argument --rates: expected numbers"),
    (["--pressure", "6", "--max-rate-deg-s", "10", "--max-overload", "-5"], "argument --max-overload"),
    (["--pressure", "500", "--max-rate-deg-s", "10"], "argument --pressure"),
    (["--pressure", "6"], "one of the arguments --max-rate-deg-s --rates is required"),
    (["--depth", "-3", "--max-rate-deg-s", "10"], "argument --depth: must be >= 0"),
])
def test_cli_bad_input_exit_2(capsys, argv, fragment):
    code, out, err = run(capsys, "schedule", *argv)
    assert code == 2 and fragment in err and len(err.strip().splitlines()) == 1 and out == ""


def test_schedule_figures(six_bar):
    import matplotlib

    matplotlib.use("Agg")
    from tpk_opt.deliverables import plotting

    fig, (ax_angle, ax_n) = plotting.plot_schedule(six_bar[100.0])
    assert ax_angle.get_ylabel() == "ball rotation from fully open [deg]" and ax_n.get_xlabel() == "time [ms]"
    sampled = max(ax_n.get_lines()[0].get_ydata())  # the samples peak just under the refined peak
    assert six_bar[100.0].resim_peak_overload_g - 1e-3 < sampled <= six_bar[100.0].resim_peak_overload_g
    fig, ax = plotting.plot_schedule_tradeoff(list(six_bar.values()))
    plotting.plot_schedule_tradeoff(list(six_bar.values()), ax)  # a second depth on the same axes
    labels = [line.get_label() for line in ax.get_lines()]
    assert labels.count("constant acceleration (bound)") == 1 and ax.get_xscale() == "log"
