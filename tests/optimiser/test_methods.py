"""The methods of the setting problem: Newton on all rows gives the NLP's optimum, accurately evaluated."""
import numpy as np
import pytest
from scipy_reference import Plain, launch

from tpk_opt import build_table, optimize
from tpk_opt.optimiser.methods import METHODS, solve_settings


@pytest.fixture(scope="module")
def pressures():
    return [2.0, 3.5, 5.0, 6.5, 8.0, 9.5, 10.5, 11.0]


def test_newton_rows_are_the_ipopt_optimum(launcher, pressures):
    fast = solve_settings(launcher, pressures)
    for p, s in zip(pressures, fast):
        ref = optimize(launcher, p, resimulate=False)  # IPOPT on the same NLP
        assert s.status == ref.status
        assert s.optimal_area_mm2 == pytest.approx(ref.optimal_area_mm2, rel=1e-7)
        assert s.nlp_exit_time_s == pytest.approx(ref.nlp_exit_time_s, rel=1e-6)
    assert [s.method for s in fast].count("newton") == len(pressures)  # no row needed IPOPT here


def test_rows_needing_ipopt_fall_back(launcher):
    # 60 m/s is out of reach under 70 g: the Newton point breaks the limit, IPOPT finds the bound
    strict = launcher.replace(target_speed_mps=30.0)
    fast = solve_settings(strict, [2.0, 4.0, 11.0])
    assert [s.status for s in fast] == ["overload-limited", "overload-limited", "valve-limited"]
    assert [s.method for s in fast][:2] == ["ipopt", "ipopt"]
    for p, s in zip([2.0, 4.0], fast):
        assert s.optimal_area_mm2 == pytest.approx(optimize(strict, p, resimulate=False).optimal_area_mm2, rel=1e-7)


def test_fine_table_accuracy_against_reference(launcher):
    # the performance issue's accuracy goal: every row within 1e-3 m/s and 0.01 g of a
    # high-accuracy reference; the table states (and we assert) ten times better
    table = build_table(launcher, depths_m=np.arange(10.0, 98.5, 8.0))
    for row in table.rows:
        ref = launch(Plain.from_launcher(launcher, row["pressure_bar"], row["area_mm2"]), rtol=1e-12)
        assert abs(row["exit_speed_mps"] - ref["exit_speed"]) < 1e-4
        assert abs(row["peak_overload_g"] - ref["peak_overload"]) < 1e-3


@pytest.mark.parametrize("method", sorted(METHODS))
def test_every_method_returns_the_same_result_type_and_answer(launcher, method):
    # 2 bar (Newton's zero-residual point) and 11 bar (the open valve, valve-limited)
    settings = solve_settings(launcher, [2.0, 11.0], method=method, fallback=False)
    assert [s.status for s in settings] == ["ok", "valve-limited"]
    reference = solve_settings(launcher, [2.0, 11.0], method="ipopt", fallback=False)
    for s, ref in zip(settings, reference):
        assert type(s) is type(ref) and s.success
        # the scan bisects to the status tolerance; the others solve the NLP exactly
        assert s.optimal_area_mm2 == pytest.approx(ref.optimal_area_mm2, rel=2e-3 if method == "scan" else 1e-7)
    assert settings[0].message.startswith("target 18.9 m/s met")  # one classifier, one wording


def test_unknown_method_names_the_parameter(launcher):
    from tpk_opt import InputError
    with pytest.raises(InputError, match="method = 'bfgs': one of auto, newton, ipopt, scan"):
        solve_settings(launcher, [2.0], method="bfgs")


def test_the_nlp_graph_is_built_only_for_rows_that_need_ipopt(launcher, monkeypatch):
    """Newton settles a table on the shooter alone: the setting NLP's graph (about 45 ms in a fresh
    process, where a built cache loads the shooter without building) is built when IPOPT first runs."""
    import tpk_opt.optimiser.setting as setting

    built = []

    def counted(geometry, *args, **kwargs):
        built.append(geometry)
        return shooting_graph(geometry, *args, **kwargs)

    shooting_graph = setting.shooting_graph
    monkeypatch.setattr(setting, "shooting_graph", counted)
    setting.problem_of.cache_clear()
    try:
        assert [s.method for s in solve_settings(launcher, [5.0, 8.0])] == ["newton", "newton"]
        assert built == []
        strict = launcher.replace(target_speed_mps=30.0)  # the same geometry: IPOPT settles the bound
        assert solve_settings(strict, [4.0])[0].method == "ipopt"
        assert built == [launcher.geometry]
    finally:
        setting.problem_of.cache_clear()  # the next test builds its own, unpatched
