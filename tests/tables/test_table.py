"""2-D tables (depth x air temperature): each row at its own temperature, checked bilinearly."""

import pytest
from conftest import run_cli as run

from tpk_opt import build_table, check_table, simulate

#: The module's checks share their launches (tests/conftest.py's shared_launches).
pytestmark = pytest.mark.usefixtures("shared_launches")


@pytest.fixture(scope="module")
def table_2d(launcher):
    # unrefined: the grid as requested (refined, a cell centre that misses by over the refinement's
    # 0.05 m/s inserts a fourth depth, 64.533 m, at every temperature)
    return build_table(launcher, pressures_bar=[3.0, 6.0, 9.0], temperatures_k=[278.15, 293.15, 308.15], refine=False)


def test_2d_table_meets_target_at_each_temperature(launcher, table_2d):
    assert len(table_2d.rows) == 9
    for r in table_2d.rows:
        assert r["status"] == "ok"
        res = simulate(launcher, r["pressure_bar"], r["area_mm2"], air_temperature_k=r["air_temperature_k"])
        assert abs(res.exit_speed_mps - launcher.target_speed_mps) < 0.01
        # the row states the launch at its own temperature (1 K moves the speed by about 0.024 m/s at 6 bar;
        # the row's figures and this launch differ by the integrators' tolerances)
        assert r["exit_speed_mps"] == pytest.approx(res.exit_speed_mps, abs=1e-4)
        assert r["peak_overload_g"] == pytest.approx(res.peak_overload_g, abs=1e-3)
    for d in sorted({r["depth_m"] for r in table_2d.rows}):
        areas = [r["area_mm2"] for r in table_2d.rows if r["depth_m"] == d]
        assert areas[0] > areas[1] > areas[2]  # hotter air needs a smaller area


def test_2d_table_check_and_bad_grid(capsys, launcher, table_2d, tmp_path):
    report = check_table(table_2d, launcher)
    kinds = [p.kind for p in report.points]
    assert report.passed and kinds.count("row") == 9 and kinds.count("cell-centre") == 4
    # along depth: a midpoint per column and interval; along temperature: the bound's points
    assert kinds.count("midpoint") == 6 and kinds.count("temperature-point") >= 6
    path = tmp_path / "t2.csv"
    table_2d.write(path)
    assert run(capsys, "check", path)[0] == 0
    lines = path.read_text().splitlines()
    path.write_text("\n".join(lines[:-1]) + "\n")  # drop one grid point
    code, _, err = run(capsys, "check", path)
    assert code == 2 and "needs every depth at the same air temperatures" in err


def test_a_table_with_friction_states_the_chamber_pressure_that_carries_it(launcher):
    # P2 at the peak overload carries the vehicle's load and the friction: P_out + (n m g + F_f) / F_p
    # (the design path once left the friction out, 0.49 bar low at 600 N, and its table failed the gate)
    la = launcher.replace(friction_force_n=600.0)
    table = build_table(la, pressures_bar=[9.0, 10.0], refine=False)
    for row in table.rows:
        exact = simulate(la, row["pressure_bar"], row["area_mm2"])
        assert row["peak_pressure_bar"] == pytest.approx(exact.peak_pressure_bar, abs=0.01)
    assert check_table(table, la).passed
