import numpy as np
import pytest

from tpk_opt import InputError, calibrate, read_series1_csv, series1, thesis_table1

#: The module's tests share one fit (about 7.5 s): on one worker it is computed once.
pytestmark = pytest.mark.xdist_group("calibrate-fit")


@pytest.fixture(scope="module")
def fit(launcher):
    start = launcher.replace(valve_area_max_mm2=40.0, stroke_m=0.8)
    return calibrate(start)


def test_calibration_reproduces_the_embedded_defaults(launcher, fit):
    # the defaults carry the fitted values rounded to 6 significant digits
    assert fit.success
    assert fit.valve_area_max_mm2 == pytest.approx(launcher.valve_area_max_mm2, rel=1e-5)
    assert fit.stroke_m == pytest.approx(launcher.stroke_m, rel=1e-5)
    assert fit.air_temperature_k == launcher.air_temperature_k


def test_table1_reproduced_within_one_percent_rms(fit):
    assert fit.rms_rel_err == pytest.approx(0.009535, abs=5e-6)  # the 0.953 % of the README and defaults.toml
    # Table 1 states no deviations: both figures take their noise floor, 1 % (so its 20 relative errors
    # weigh alike, as in the seed's calibration), and chi2 is the 20 errors' squares over 1e-4
    assert fit.weights == "floor" and fit.dof == 18 and fit.status == "ok"
    assert fit.chi2 == pytest.approx(20 * fit.rms_rel_err ** 2 / 1e-4, rel=1e-9)
    assert fit.max_rel_err < 0.03
    assert len(fit.rows) == 10


def test_series1_with_defaults_matches_table1(launcher):
    rows = series1(launcher)
    err = []
    for r in rows:
        err += [r["exit_speed_mps"] / r["thesis_exit_speed_mps"] - 1,
                r["peak_overload_g"] / r["thesis_peak_overload_g"] - 1]
    assert np.sqrt(np.mean(np.square(err))) <= 0.01
    # the thesis's own findings in series 1: speed falls with depth, overload above 70 g shallow
    speeds = [r["exit_speed_mps"] for r in rows]
    assert all(a > b for a, b in zip(speeds, speeds[1:]))
    assert rows[0]["peak_overload_g"] > 70


def test_fit_own_synthetic_data_recovers_truth(launcher, tmp_path):
    truth = launcher.replace(valve_area_max_mm2=60.0, stroke_m=0.9)
    rows = series1(truth, [3.0, 6.0, 9.0])
    path = tmp_path / "firing.csv"
    path.write_text("# synthetic test firing\npressure_bar,exit_speed_mps,peak_overload_g\n" + "".join(
        f"{r['pressure_bar']},{r['exit_speed_mps']},{r['peak_overload_g']}\n" for r in rows))
    fit = calibrate(launcher, read_series1_csv(path))
    assert fit.valve_area_max_mm2 == pytest.approx(60.0, rel=1e-6)
    assert fit.stroke_m == pytest.approx(0.9, rel=1e-6)
    assert fit.rms_rel_err < 1e-8


def test_seed_table1_values():
    t = thesis_table1()
    assert t.shape == (10, 3) and t[0].tolist() == [2.0, 32.47, 83.1] and t[-1].tolist() == [11.0, 18.88, 68.2]


@pytest.mark.parametrize("text, fragment", [
    ("", "no data"),
    ("pressure_bar,exit_speed_mps\n2,30\n", "a series-1 file has the columns pressure_bar,exit_speed_mps"),
    ("pressure_bar,exit_speed_mps,peak_overload_g\n2,abc,80\n", "line 2: exit_speed_mps = 'abc': not a number"),
    ("pressure_bar,exit_speed_mps,peak_overload_g\n2,nan,80\n", "exit_speed_mps = 'nan': must be finite"),
    ("pressure_bar,exit_speed_mps,peak_overload_g\n", "no firings (only a header)"),
])
def test_bad_data_file(tmp_path, text, fragment):
    path = tmp_path / "d.csv"
    path.write_text(text)
    with pytest.raises(InputError) as exc:
        read_series1_csv(path)
    assert fragment in str(exc.value)


def test_a_profile_end_is_where_the_profile_misfit_has_risen_by_t2_s2(launcher, fit):
    # Table 1's stroke has a profile interval: at its profile end(s) the misfit, refitted over A_max with the
    # stroke held, is S_min + t^2 chi2/dof: Table 1 scatters a little more than its 1 % floors (chi2/dof
    # 1.01), so the residual scatter with Student's t sets the interval (checked by an independent refit,
    # not the interval's own search)
    from tpk_opt.calibration.calibrate import table1_firings
    from tpk_opt.calibration.fit_statistics import student_t_quantile
    from tpk_opt.calibration.least_squares import levenberg_marquardt
    from tpk_opt.calibration.noise import prepare
    from tpk_opt.calibration.residuals import FitProblem

    assert fit.ci95_method["stroke_m"] == "profile" and fit.interval_source["stroke_m"]["deviations"] == "scatter"
    t = student_t_quantile(0.975, fit.dof)
    assert t * t * fit.chi2 / fit.dof > 1.959963984540054 ** 2
    target = fit.chi2 * (1 + t * t / fit.dof)
    problem = FitProblem(launcher, prepare(table1_firings())[0], ("valve_area_max_mm2", "stroke_m"))
    bounds = [tuple(fit.bounds[k]) for k in problem.keys]
    fisher = [fit.stroke_m + sign * t * fit.standard_errors["stroke_m"] for sign in (-1, 1)]
    profile_ends = [end for end, f in zip(fit.ci95["stroke_m"], fisher) if abs(end - f) > 1e-9]
    assert profile_ends  # at least one end moved off the Fisher interval
    for end in profile_ends:
        held = levenberg_marquardt(problem, np.array([fit.fitted["valve_area_max_mm2"], end]), bounds,
                                   tol=1e-10, fixed=1)
        assert held.evaluation.cost == pytest.approx(target, rel=2e-3)
