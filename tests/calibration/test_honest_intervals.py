"""Intervals that stay honest on few firings (issue 44): the noise floor of a measurement without a
stated deviation, repeated rows as one operating point, Student's t where the scatter sets the
variance, the status of a fit held at a bound or far beyond its deviations, and the combination a fit
that cannot identify its keys does identify.

The references are independent of the fit's own statistics: derivatives are central differences of
:func:`tpk_opt.simulate` (not the CasADi sensitivities the fit uses), quantiles closed forms."""
import math

import numpy as np
import pytest
from conftest import run_cli as run

from tpk_opt import InputError, Launcher, simulate
from tpk_opt.calibration.calibrate import calibrate
from tpk_opt.calibration.firings import Firing, Measurement
from tpk_opt.calibration.noise import DEFAULT_NOISE, merge_repeats, parse_noise, with_noise

Z95 = 1.959963984540054  # the normal's 97.5 % quantile
#: Student's t 97.5 % quantile at 2 degrees of freedom in closed form: a sqrt(2 / (1 - a^2)), a = 0.95.
T95_2DOF = 0.95 * math.sqrt(2 / (1 - 0.95 ** 2))
PRESSURES = (3.0, 6.0, 9.0)


def _speeds(la, errors=(0.0, 0.0, 0.0), std=None):
    """Speed-only firings of ``la`` at :data:`PRESSURES`, each off by a relative error."""
    return [Firing(i + 2, p, measured={"exit_speed_mps": Measurement(simulate(la, p).exit_speed_mps * (1 + e), std)})
            for i, (p, e) in enumerate(zip(PRESSURES, errors))]


def _speed_slopes(la, key="valve_area_max_mm2", rel=1e-4):
    """d v / d key at :data:`PRESSURES` by central differences of the simulation."""
    v, h = getattr(la, key), rel * getattr(la, key)
    return np.array([(simulate(la.replace(**{key: v + h}), p).exit_speed_mps
                      - simulate(la.replace(**{key: v - h}), p).exit_speed_mps) / (2 * h) for p in PRESSURES])


# --------------------------------------------------------------------------------------------- floors
def test_a_column_without_its_std_takes_the_documented_floor(launcher):
    # the model's own speeds without _std: the interval is the floor's (1 % of each speed), not the
    # residual scatter's (which is 0 here and gave an interval of width ~0)
    assert DEFAULT_NOISE["exit_speed_mps"].relative and DEFAULT_NOISE["exit_speed_mps"].value == 0.01
    fit = calibrate(launcher, _speeds(launcher), ["valve_area_max_mm2"], scan=False)
    assert fit.status == "ok" and fit.ci95_method["valve_area_max_mm2"] == "fisher", fit.message
    speeds = np.array([simulate(launcher, p).exit_speed_mps for p in PRESSURES])
    information = np.sum((_speed_slopes(launcher) / (0.01 * speeds)) ** 2)
    lo, hi = fit.ci95["valve_area_max_mm2"]
    assert (hi - lo) / 2 == pytest.approx(Z95 / math.sqrt(information), rel=1e-4)
    source = fit.interval_source["valve_area_max_mm2"]
    assert source["deviations"] == "stated" and source["shares"] == {"floor": pytest.approx(1.0)}
    assert "noise floor" in source["text"]
    # a floor twice as large gives an interval twice as wide; an absolute floor in the figure's unit too
    wide = calibrate(launcher, _speeds(launcher), ["valve_area_max_mm2"], scan=False,
                     noise={"exit_speed_mps": "2%"})
    assert np.diff(wide.ci95["valve_area_max_mm2"])[0] == pytest.approx(2 * (hi - lo), rel=1e-4)
    absolute = calibrate(launcher, _speeds(launcher), ["valve_area_max_mm2"], scan=False,
                         noise={"exit_speed_mps": 0.5})
    half = Z95 / math.sqrt(np.sum((_speed_slopes(launcher) / 0.5) ** 2))
    assert np.diff(absolute.ci95["valve_area_max_mm2"])[0] / 2 == pytest.approx(half, rel=1e-4)


def test_noise_values_are_checked_in_one_line_naming_the_flag():
    assert parse_noise(["peak_overload_g=3%"])["peak_overload_g"].value == pytest.approx(0.03)
    assert not parse_noise(["exit_time_s=0.002"])["exit_time_s"].relative
    for bad, fragment in [("exit_speed=1%", "not a measured figure"), ("exit_speed_mps", "NAME=VALUE"),
                          ("exit_speed_mps=-1", "must be positive"), ("exit_speed_mps=abc", "not a number"),
                          ("exit_speed_mps=150%", "below 100 %"), ("exit_speed_mps=nan", "must be positive")]:
        with pytest.raises(InputError, match=r"^--noise ") as exc:
            parse_noise([bad])
        assert fragment in str(exc.value) and "\n" not in str(exc.value)


def test_the_scatter_beyond_the_floor_widens_the_interval_with_students_t(launcher):
    # three speeds off by -0.3, +0.3, -0.3 % against a floor of 0.1 %: chi2/dof >> 1 on 2 degrees of
    # freedom, so the interval is t(2) = 4.30 times the scatter's standard error, not 1.96 times the floor's
    firings = _speeds(launcher, (-0.003, 0.003, -0.003))
    fit = calibrate(launcher, firings, ["valve_area_max_mm2"], scan=False, noise={"exit_speed_mps": "0.1%"})
    assert fit.dof == 2 and fit.ci95_method["valve_area_max_mm2"] == "fisher", fit.message
    at_fit = launcher.replace(valve_area_max_mm2=fit.fitted["valve_area_max_mm2"])
    sigma = np.array([1e-3 * f.measured["exit_speed_mps"].value for f in firings])
    chi2 = sum(((simulate(at_fit, f.pressure_bar).exit_speed_mps - f.measured["exit_speed_mps"].value) / s) ** 2
               for f, s in zip(firings, sigma))
    information = np.sum((_speed_slopes(at_fit) / sigma) ** 2)
    lo, hi = fit.ci95["valve_area_max_mm2"]
    assert (hi - lo) / 2 == pytest.approx(T95_2DOF * math.sqrt(chi2 / 2 / information), rel=1e-3)
    source = fit.interval_source["valve_area_max_mm2"]
    assert source["deviations"] == "scatter" and source["quantile"] == pytest.approx(T95_2DOF, rel=1e-9)
    assert any("2 degrees of freedom" in n for n in fit.notes)


# ------------------------------------------------------------------------------------ repeated rows
def test_repeated_rows_are_one_operating_point(launcher):
    # the two firings each written twice: before, intervals of width 5e-13 mm2 with status ok;
    # they are the same two operating points as the firings listed once: no degrees of freedom
    once = [Firing(2, 2.0, measured={"exit_speed_mps": Measurement(32.47)}),
            Firing(3, 11.0, measured={"exit_speed_mps": Measurement(18.88)})]
    twice = once + [Firing(4, 2.0, measured={"exit_speed_mps": Measurement(32.47)}),
                    Firing(5, 11.0, measured={"exit_speed_mps": Measurement(18.88)})]
    a, b = (calibrate(launcher, f, scan=False) for f in (once, twice))
    assert a.dof == b.dof == 0
    assert b.ci95 == {"valve_area_max_mm2": None, "stroke_m": None} and b.standard_errors == a.standard_errors
    assert b.fitted == pytest.approx(a.fitted, rel=1e-9)
    assert "no degrees of freedom" in b.message and any("lines 2 and 4" in n for n in b.notes)


def test_merged_rows_keep_their_shots_and_never_a_smaller_deviation():
    # rows of 1-3 shots at one point: the mean over every shot, the shots summed, and a deviation that
    # is the larger of the rows' stated one and the scatter of their means (numpy on the rows)
    rows = [Firing(2, 5.0, measured={"exit_speed_mps": Measurement(20.0, 0.1, 3)}),
            Firing(3, 5.0, measured={"exit_speed_mps": Measurement(20.9, 0.1, 1)}),
            Firing(4, 5.0, measured={"exit_speed_mps": Measurement(20.1, 0.1, 2)}),
            Firing(5, 6.0, measured={"exit_speed_mps": Measurement(19.0, 0.1, 1)})]
    merged, notes = merge_repeats(rows)
    assert [f.line for f in merged] == [2, 5] and merged[0].lines == (2, 3, 4) and len(notes) == 1
    m = merged[0].measured["exit_speed_mps"]
    values, shots = np.array([20.0, 20.9, 20.1]), np.array([3, 1, 2])
    mean = np.average(values, weights=shots)
    spread = math.sqrt(np.sum(shots * (values - mean) ** 2) / 2)
    assert m.shots == 6 and m.value == pytest.approx(mean, rel=1e-12)
    assert m.std == pytest.approx(spread, rel=1e-12) and spread > 0.1 and m.origin == "repeats"
    # exact copies: the stated deviation, not 0
    copies, _ = merge_repeats([rows[0], Firing(9, 5.0, measured={"exit_speed_mps": Measurement(20.0, 0.1, 3)})])
    assert copies[0].measured["exit_speed_mps"] == Measurement(20.0, 0.1, 6)


def test_floors_fill_only_the_columns_without_a_std():
    firing = Firing(2, 5.0, measured={"exit_speed_mps": Measurement(20.0, 0.2), "peak_overload_g": Measurement(70.0)})
    (filled,) = with_noise([firing], parse_noise(None))
    assert filled.measured["exit_speed_mps"] == Measurement(20.0, 0.2)
    overload = filled.measured["peak_overload_g"]
    assert (overload.value, overload.shots, overload.origin) == (70.0, 1, "floor")
    assert overload.std == pytest.approx(0.01 * 70.0, rel=1e-15)


# ---------------------------------------------------------------------------------- what is not ok
def _file(tmp_path, name, text):
    path = tmp_path / name
    path.write_text(text)
    return str(path)


def test_an_exit_time_in_milliseconds_is_a_misfit_not_ok(capsys, tmp_path):
    # a 0.7 m stroke: exit times of about 50 ms, one of them written as 52.7 (ms for s: the model is
    # 99.9 % below it). Before: status ok, exit 0
    la = Launcher.default().replace(stroke_m=0.7)
    config = _file(tmp_path, "c.toml", "[launcher]\nstroke_m = 0.7\n")
    rows = [f"{p},{simulate(la, p).exit_speed_mps:.3f},0.1," + (f"{simulate(la, p).exit_time_s * 1e3:.1f}" if p == 6
                                                                  else "") for p in PRESSURES]
    data = _file(tmp_path, "f.csv", "pressure_bar,exit_speed_mps,exit_speed_mps_std,exit_time_s\n" + "\n".join(rows))
    code, out, err = run(capsys, "calibrate", "--config", config, "--data", data, "--fit", "valve_area_max_mm2",
                         "--json")
    import json

    result = json.loads(out)
    assert code == 1 and result["status"] == "misfit", err
    assert "line 3 exit_time_s" in result["message"] and "is the unit right?" in result["message"]
    assert result["p_value"] < 1e-3 and result["max_rel_err"] > 0.99
    # the last line on stderr says it, in one line
    assert err.splitlines()[-1] == f"calibrate: misfit: {result['message']}"


def test_an_outlier_that_pins_a_key_at_its_bound_is_not_ok(launcher):
    # the 150 m/s at 4.5 bar pulls A_max up to the top of its search range 40-48 mm2
    firings = _speeds(launcher) + [Firing(9, 4.5, measured={"exit_speed_mps": Measurement(150.0)})]
    fit = calibrate(launcher, firings, ["valve_area_max_mm2"], {"valve_area_max_mm2": (40.0, 48.0)}, scan=False)
    assert fit.status == "misfit" and not fit.success
    assert "valve_area_max_mm2" in fit.binding and "held at a bound" in fit.message
    assert "line 9 exit_speed_mps" in fit.message and "held at its search bound 48" in fit.message
    assert fit.ci95["valve_area_max_mm2"] == [48.0, 48.0] and fit.ci95_method["valve_area_max_mm2"] == "bound"


def test_a_key_held_at_a_bound_is_its_own_status(capsys, tmp_path, launcher):
    # speeds 0.5 % above the frictionless model's: the friction wants to be negative and stays at 0
    rows = [f"{p},{simulate(launcher, p).exit_speed_mps * 1.005:.4f},0.1" for p in PRESSURES]
    data = _file(tmp_path, "f.csv", "pressure_bar,exit_speed_mps,exit_speed_mps_std\n" + "\n".join(rows))
    box = tmp_path / "box.toml"
    code, out, err = run(capsys, "calibrate", "--data", data, "--fit", "friction_force_n", "--uncertainty-out",
                         str(box), "-q")
    assert code == 1 and out.startswith("calibrate: at-bound: ") and not box.exists(), out + err
    assert "friction_force_n held at 0, the end of its valid range" in out


# ---------------------------------------------------------------------------------- identification
@pytest.mark.slow  # two fits (about 2 s); the default suite has the ramp's rate below
def test_a_fit_that_cannot_identify_its_keys_reports_the_combination_they_identify(launcher):
    # with the valve fully open the flow sees mu*A: the data identify the product, and its interval is
    # mu0 times that of A_max fitted alone with mu held at mu0 (an independent fit)
    from test_firings_fit import campaign

    firings = campaign(launcher, {"valve_area_max_mm2": 52.0})[:3]
    both = calibrate(launcher, firings, ["valve_area_max_mm2", "discharge_coefficient"], scan=False)
    alone = calibrate(launcher, firings, ["valve_area_max_mm2"], scan=False)
    assert both.status == "not-identifiable" and alone.ci95_method["valve_area_max_mm2"] == "fisher"
    ident = both.identified
    mu = launcher.discharge_coefficient
    assert ident["combination"] == "valve_area_max_mm2 * discharge_coefficient^1"
    assert ident["value"] == pytest.approx(52.0 * mu, rel=1e-6)
    lo, hi = (mu * v for v in alone.ci95["valve_area_max_mm2"])
    assert ident["ci95"] == pytest.approx([lo, hi], rel=1e-5)
    assert ident["dof"] == alone.dof
    assert "fix one" in both.message


# ------------------------------------------------------------------------------ the campaign
TUBE = dict(caliber_m=0.324, vehicle_mass_kg=250.0, cylinder_volume_m3=0.06, cylinder_pressure_bar=200.0,
            chamber_volume_m3=0.025, stroke_m=3.0, valve_area_max_mm2=900.0)
TUBE_TRUTH = {"valve_area_max_mm2": 860.0, "friction_force_n": 1500.0}


@pytest.mark.slow  # one fit of the 324 mm tube with profile intervals and the box: about 6 s
def test_three_firings_of_a_324_mm_tube_give_intervals_that_hold_the_truth(capsys, tmp_path):
    # issue 44: a speed-only row, a row with speed, overload and peak pressure, a row that did not exit;
    # the speeds with _std, the overload and the pressure without; small errors. Before: friction
    # 3744 N, 95 % [3743.3, 3744.1] (the truth 1500 N far outside), status ok, and --uncertainty-out
    # failed on a normal of s.e. 8600 N
    truth = Launcher.default().replace(**{**TUBE, **TUBE_TRUTH})
    r10, r20 = simulate(truth, 10.0), simulate(truth, 20.0)
    assert not simulate(truth, 40.0).success  # at 30 bar it stalls and leaves after all (tpk_opt.model.stall)
    config = _file(tmp_path, "tube.toml", "[launcher]\n" + "".join(f"{k} = {v}\n" for k, v in TUBE.items()))
    data = _file(tmp_path, "firings.csv", "pressure_bar,exit_speed_mps,exit_speed_mps_std,peak_overload_g,"
                 "peak_pressure_bar,exited\n"
                 f"10,{r10.exit_speed_mps * 1.001:.2f},0.1,,,1\n"
                 f"20,{r20.exit_speed_mps * 0.998:.2f},0.1,{r20.peak_overload_g * 1.005:.1f},"
                 f"{r20.peak_pressure_bar * 0.996:.2f},1\n40,,,,,0\n")
    box = tmp_path / "box.toml"
    code, out, err = run(capsys, "calibrate", "--config", config, "--data", data, "--fit", "valve_area_max_mm2",
                         "--fit", "friction_force_n", "--uncertainty-out", str(box), "--json", "-q")
    import json

    result = json.loads(out)
    given = {k: ci for k, ci in result["ci95"].items() if ci is not None}
    if code != 0 or len(given) < 2:  # the command may say that it cannot give them, but then says why
        assert result["status"] != "ok" or "no uncertainty" in result["message"]
        return
    for key, (lo, hi) in given.items():
        assert lo <= TUBE_TRUTH[key] <= hi, (key, lo, hi)
    # the box holds every interval: friction on its own axis, A_max through mu (in quadrature)
    fitted = Launcher.from_toml(box)
    lo, hi = given["friction_force_n"]
    assert fitted.friction_force_n - fitted.tolerance("friction_force_n") <= lo + 1e-9
    assert fitted.friction_force_n + fitted.tolerance("friction_force_n") >= hi - 1e-9
    area, (a_lo, a_hi) = result["fitted"]["valve_area_max_mm2"], given["valve_area_max_mm2"]
    mu = fitted.discharge_coefficient
    assert fitted.tolerance("discharge_coefficient") >= mu * max(area - a_lo, a_hi - area) / area
    assert result["interval_source"]["friction_force_n"]["shares"]["floor"] > 0.5  # the overload and pressure


def test_cli_noise_flag_and_its_errors(capsys, tmp_path, launcher):
    rows = [f"{p},{simulate(launcher, p).exit_speed_mps:.4f}" for p in PRESSURES]
    data = _file(tmp_path, "f.csv", "pressure_bar,exit_speed_mps\n" + "\n".join(rows) + "\n")
    code, out, err = run(capsys, "calibrate", "--data", data, "--fit", "valve_area_max_mm2", "--noise",
                         "exit_speed_mps=3%", "-q")
    assert code == 0 and "noise floors: exit_speed_mps 3 %" in out, out + err
    for bad, fragment in [("exit_speed=1%", "argument --noise: exit_speed=1%: not a measured figure"),
                          ("exit_speed_mps=0", "argument --noise: exit_speed_mps=0: must be positive")]:
        code, _, err = run(capsys, "calibrate", "--data", data, "--noise", bad, "-q")
        assert code == 2 and fragment in err and err.count("\n") == 1, err
    code, _, err = run(capsys, "calibrate", "--plan", "2", "--noise", "exit_speed_mps=1%", "-q")
    assert code == 2 and "argument --noise: with --plan only for the firings already made (--data)" in err


@pytest.mark.slow  # CI's budget: the default suite runs in 2 minutes
def test_a_ramp_longer_than_every_firing_identifies_the_ramps_rate(launcher):
    # every firing ends before the main valve is fully open (0.2 s ramp, exits at 0.13-0.17 s): the flow
    # area is A_max t / T, so the firings identify A_max / T, with the interval of A_max fitted alone at T
    la = launcher.replace(opening_time_s=0.2)
    truth = la.replace(valve_area_max_mm2=50.0)
    firings = []
    for i, p in enumerate(PRESSURES):
        r = simulate(truth, p)
        assert r.exit_time_s < 0.2
        firings.append(Firing(i + 2, p, measured={"exit_speed_mps": Measurement(r.exit_speed_mps, 0.1),
                                                  "peak_pressure_bar": Measurement(r.peak_pressure_bar, 0.3)}))
    both = calibrate(la, firings, ["valve_area_max_mm2", "opening_time_s"], scan=False)
    alone = calibrate(la, firings, ["valve_area_max_mm2"], scan=False)
    assert both.status == "not-identifiable" and alone.ci95_method["valve_area_max_mm2"] == "fisher"
    ident = both.identified
    assert ident["combination"] == "valve_area_max_mm2 * opening_time_s^-1"
    assert ident["value"] == pytest.approx(50.0 / 0.2, rel=1e-6)
    assert ident["ci95"] == pytest.approx([v / 0.2 for v in alone.ci95["valve_area_max_mm2"]], rel=1e-5)


@pytest.mark.slow  # 2 s: a fit on fifteen firings
def test_a_fit_where_no_firing_exits_is_said_in_one_verdict_not_a_traceback(capsys, tmp_path):
    """A start where the model's vehicle never leaves the tube (a latch far over what the charge can
    push) leaves no figure to compare: the text says so (it raised on the missing rms error)."""
    config = tmp_path / "never.toml"
    config.write_text("[launcher]\nrelease_force_n = 1e7\n")
    code, out, err = run(capsys, "calibrate", "--config", config, "--data", "examples/holdback_firings.csv",
                         "--fit", "release_force_n", "-q")
    assert code == 3 and "Traceback" not in err
    assert "outcome-violated" in out + err and "rms relative error: none" in out
