"""Launcher sizing (`tpk-opt design`): the multi-scenario NLP, its designs verified by the adaptive
simulation and the gate, infeasible requests, binding bounds, bad input."""
import json

import casadi as ca
import numpy as np
import pytest
from conftest import run_cli as run

from tpk_opt import Launcher, check_table, simulate
from tpk_opt.core.errors import InputError
from tpk_opt.core.status import safe_limit_g
from tpk_opt.designpath.graph import RowParameters, columns
from tpk_opt.designpath.shooting import Shooter
from tpk_opt.sizing.launcher_design import design
from tpk_opt.sizing.outcome import air_mass_kg
from tpk_opt.sizing.problem import sized_scenario

#: The module's tests share its solved fixtures: one worker computes them once (``--dist loadgroup``).
pytestmark = pytest.mark.xdist_group("design")

#: The design path's exit speed is within 3e-5 m/s of the adaptive simulation (see test_shooting);
#: a depth counts as reachable / unreachable beyond this margin only.
REACH_MARGIN_MPS = 1e-3


def best_safe_speed(launcher, pressure_bar, limit_g):
    """The fastest exit speed under ``limit_g`` at one depth by the adaptive simulation alone: the open
    valve if it is safe, else the opening where the peak reaches the limit (bisection; in this range the
    exit speed and the peak both rise with the opening)."""
    full = simulate(launcher, pressure_bar)
    if full.success and full.peak_overload_g <= limit_g:
        return full.exit_speed_mps
    lo, hi = 0.0, 1.0
    for _ in range(30):
        mid = 0.5 * (lo + hi)
        launch = simulate(launcher, pressure_bar, mid * launcher.valve_area_max_mm2)
        lo, hi = (mid, hi) if launch.success and launch.peak_overload_g <= limit_g else (lo, mid)
    return simulate(launcher, pressure_bar, lo * launcher.valve_area_max_mm2).exit_speed_mps


@pytest.mark.parametrize("size, variant", [(None, {}), ((60e-6, 0.008, 0.003), {}),
                                           ((60e-6, 0.008, 0.003), {"friction_force_n": 500.0,
                                                                     "wall_heat_transfer_w_m2_k": 300.0})])
def test_sized_scenario_is_the_design_path(launcher, size, variant):
    """The graph with the size as an input reproduces the constant-geometry design path (round-off), also
    with friction and wall heat."""
    launcher = launcher.replace(**variant)
    sized = launcher if size is None else launcher.replace(valve_area_max_mm2=size[0] * 1e6,
                                                           cylinder_volume_m3=size[1], chamber_volume_m3=size[2])
    shooter = Shooter(sized.geometry, use_cache=False)
    par = columns([RowParameters.of(sized, p) for p in (2.0, 6.0, 11.0)])
    w = np.array([[0.3, 0.6, 1.0], [1.5, 1.4, 1.2]])
    states, n, ndot = (np.asarray(v) for v in shooter.shoot.map(3)(w, par))
    size_in = [sized.valve_area_max_m2, sized.cylinder_volume_m3, sized.chamber_volume_m3]
    x_end, v_end, n_pts = (np.asarray(v) for v in
                           sized_scenario(launcher.geometry).map(3)(w, par, ca.repmat(ca.DM(size_in), 1, 3)))
    last = states.reshape(7, 3, -1)[:, :, -1]
    np.testing.assert_allclose(x_end.ravel(), last[4], rtol=1e-12)
    np.testing.assert_allclose(v_end.ravel(), last[5], rtol=1e-12)
    np.testing.assert_allclose(n_pts[:32].max(axis=0), n.reshape(3, -1)[:, 1:].max(axis=1), rtol=1e-12)


@pytest.fixture(scope="module")
def designs(launcher):
    """The smallest charge pressure, chamber volume and stroke for the default 2-11 bar range."""
    keys = ("cylinder_pressure_bar", "cylinder_volume_m3", "chamber_volume_m3", "stroke_m")
    return {key: design(launcher, [key], key) for key in keys}


@pytest.mark.slow  # the designs take 10 s: the default suite's time
@pytest.mark.parametrize("key", ["cylinder_pressure_bar", "cylinder_volume_m3", "chamber_volume_m3", "stroke_m"])
def test_single_key_design_is_minimal(launcher, designs, key):
    """The design serves every depth (its table all ok, passed by the gate), and 1 % less of the value
    leaves the binding depth unreachable: both by the adaptive simulation, not the NLP's grid."""
    result = designs[key]
    assert result.success and result.status == "optimal", result.message
    assert {r["status"] for r in result.table.rows} == {"ok"}
    assert check_table(result.table, result.launcher).passed
    deepest = [b for b in result.binding if b.get("pressure_bar") == 11.0]
    assert deepest, result.binding  # the deepest depth is what holds every one of these designs
    at_design = best_safe_speed(result.launcher, 11.0, launcher.max_overload_g)
    assert at_design >= launcher.target_speed_mps - REACH_MARGIN_MPS
    smaller = launcher.replace(**{key: result.design[key] * 0.99})
    assert best_safe_speed(smaller, 11.0, launcher.max_overload_g) < launcher.target_speed_mps - REACH_MARGIN_MPS


@pytest.mark.slow  # the designs fixture: the default suite's time
def test_what_binds_each_design(designs):
    """The charge is held by the overload limit at 11 bar (the valve not fully open), the volumes and
    the stroke by the open valve there."""
    kinds = {key: {b["kind"] for b in r.binding} for key, r in designs.items()}
    assert kinds["cylinder_pressure_bar"] == {"overload-limit"}
    assert designs["cylinder_pressure_bar"].table.rows[-1]["motor_steps"] > 0
    for key in ("cylinder_volume_m3", "chamber_volume_m3", "stroke_m"):
        assert kinds[key] == {"open-valve"}, key
        assert designs[key].table.rows[-1]["motor_steps"] == 0
    # the default launcher itself does not serve 11 bar, so each design differs from it
    assert designs["cylinder_pressure_bar"].design["cylinder_pressure_bar"] > 220.0
    assert designs["cylinder_volume_m3"].design["cylinder_volume_m3"] > 0.006
    assert designs["chamber_volume_m3"].design["chamber_volume_m3"] > 0.0025
    assert designs["stroke_m"].design["stroke_m"] < 1.02867  # past ~0.7 m the vehicle slows at 11 bar


def test_valve_area_alone_cannot_serve_11_bar(launcher):
    """Only the open area A_max a counts, so a bigger valve cannot beat the overload limit at 11 bar:
    infeasible, and the best speed it reports is what the adaptive simulation finds with any valve."""
    result = design(launcher, ["valve_area_max_mm2"], "valve_area_max_mm2", build=False)
    assert result.status == "infeasible" and not result.success and result.table is None
    assert [s["pressure_bar"] for s in result.shortfalls] == [11.0]
    best = result.shortfalls[0]["best_speed_mps"]
    assert best < launcher.target_speed_mps - 0.05
    huge_valve = launcher.replace(valve_area_max_mm2=200.0)
    # the NLP holds its grid points and Hermite midpoints under the limit; the peak between them is a few
    # thousandths of a g higher, worth a few mm/s here
    assert best_safe_speed(huge_valve, 11.0, safe_limit_g(launcher.max_overload_g)) == pytest.approx(best, abs=5e-3)
    assert "11 bar" in result.message and "reaches at best" in result.message


@pytest.mark.slow  # CI's budget: the default suite runs in 2 minutes
def test_bounds_that_bind(launcher):
    """A lower bound above the smallest stroke that works holds the design (still optimal); an upper
    bound below the chamber volume that works makes the request infeasible at 11 bar."""
    held = design(launcher, ["stroke_m"], "stroke_m", bounds={"stroke_m": (0.6, 2.0)})
    assert held.status == "optimal" and held.design["stroke_m"] == pytest.approx(0.6, rel=1e-7)
    assert [b["kind"] for b in held.binding] == ["lower-bound"]
    capped = design(launcher, ["chamber_volume_m3"], "chamber_volume_m3", bounds={"chamber_volume_m3": (0.001, 0.0027)},
                    build=False)
    assert capped.status == "infeasible"
    assert capped.design["chamber_volume_m3"] == pytest.approx(0.0027, rel=1e-6)
    assert [s["pressure_bar"] for s in capped.shortfalls] == [11.0]


@pytest.mark.slow  # the default suite's time: 4-7 s here
def test_air_mass_and_peak_objectives(launcher, designs):
    """Freeing the cylinder volume beside the charge can only lower the stored air of the charge-only
    design; the minimised peak is the largest peak of the design's table (within the table's margin)."""
    air = design(launcher, ["cylinder_pressure_bar", "cylinder_volume_m3"], "air_mass_kg", build=False)
    assert air.status == "optimal"
    sized = launcher.replace(cylinder_pressure_bar=air.design["cylinder_pressure_bar"],
                             cylinder_volume_m3=air.design["cylinder_volume_m3"])
    assert air.objective["value"] == pytest.approx(air_mass_kg(sized))
    assert air.objective["value"] <= air_mass_kg(designs["cylinder_pressure_bar"].launcher) * (1 + 1e-6)
    peak = design(launcher, ["valve_area_max_mm2", "chamber_volume_m3"], "peak_overload_g",
                  bounds={"chamber_volume_m3": (0.001, 0.005)})
    assert peak.status == "optimal"
    table_peak = max(r["peak_overload_g"] for r in peak.table.rows)
    assert table_peak == pytest.approx(peak.objective["value"], abs=0.02)
    assert table_peak < max(r["peak_overload_g"] for r in designs["chamber_volume_m3"].table.rows)
    assert any(b["kind"] == "peak" for b in peak.binding)


@pytest.mark.parametrize("kwargs, fragment", [
    ({"free": [], "objective": "stroke_m"}, "free: no free key"),
    ({"free": ["caliber_m"], "objective": "caliber_m"}, "free: 'caliber_m' cannot be a design variable"),
    ({"free": ["stroke_m", "stroke_m"], "objective": "stroke_m"}, "free: a key is given twice"),
    ({"free": ["stroke_m"], "objective": "speed"}, "objective: 'speed' is no objective"),
    ({"free": ["stroke_m"], "objective": "chamber_volume_m3"}, "objective: 'chamber_volume_m3' is not free"),
    ({"free": ["stroke_m"], "objective": "air_mass_kg"}, "objective: 'air_mass_kg' is fixed"),
    ({"free": ["stroke_m"], "objective": "stroke_m", "bounds": {"chamber_volume_m3": (1, 2)}}, "not a free key"),
    ({"free": ["stroke_m"], "objective": "stroke_m", "bounds": {"stroke_m": (2, 1)}}, "need finite 0 < LO < HI"),
    ({"free": ["stroke_m"], "objective": "stroke_m", "bounds": {"stroke_m": (1, 200)}}, "plausible range"),
    ({"free": ["cylinder_pressure_bar"], "objective": "cylinder_pressure_bar",
      "bounds": {"cylinder_pressure_bar": (15, 300)}}, "not above the deepest outboard pressure"),
])
def test_bad_requests_name_the_parameter(launcher, kwargs, fragment):
    with pytest.raises(InputError, match=fragment):
        design(launcher, **kwargs)


def test_measured_valve_keeps_its_area(tmp_path):
    csv = tmp_path / "valve.csv"
    csv.write_text("angle_deg,area_mm2\n0,46.9351\n30,20\n60,0\n")
    toml = tmp_path / "l.toml"
    toml.write_text(f'[valve]\ncharacteristic = "{csv}"\n')
    with pytest.raises(InputError, match="measured valve characteristic"):
        design(Launcher.from_toml(toml), ["valve_area_max_mm2"], "valve_area_max_mm2")


@pytest.mark.slow  # CI's budget: the default suite runs in 2 minutes
def test_cli_design_writes_table_and_configuration_the_gate_passes(capsys, tmp_path):
    table, config = tmp_path / "d.csv", tmp_path / "d.toml"
    code, out, _ = run(capsys, "design", "--free", "chamber_volume_m3", "--minimize", "chamber_volume_m3",
                       "--pressures", "4:11:1", "--json", "-o", table, "--config-out", config)
    assert code == 0
    payload = json.loads(out)
    assert payload["status"] == "optimal" and set(payload) >= {"design", "objective", "binding", "rows", "status"}
    assert payload["objective"]["unit"] == "m3" and len(payload["rows"]) >= 8
    assert Launcher.from_toml(config).chamber_volume_m3 == payload["design"]["chamber_volume_m3"]
    assert run(capsys, "check", table, "--config", config)[0] == 0
    code, _, err = run(capsys, "check", table)  # the default launcher is not the design: the gate says so
    assert code != 0


def test_cli_infeasible_exit_1_nothing_written(capsys, tmp_path):
    table = tmp_path / "d.csv"
    code, out, err = run(capsys, "design", "--free", "valve_area_max_mm2", "--minimize", "valve_area_max_mm2",
                         "-o", table)
    assert code == 1 and not table.exists()
    assert "infeasible" in out and "11 bar (99.4 m)" in out and "nothing written" in err


@pytest.mark.parametrize("argv, fragment", [
    (["--free", "caliber_m", "--minimize", "stroke_m"], "argument --free: invalid choice"),
    (["--free", "stroke_m", "--minimize", "speed"], "argument --minimize: invalid choice"),
    (["--free", "stroke_m", "--minimize", "stroke_m", "--bounds", "stroke_m=1"], "argument --bounds: expected"),
    (["--free", "stroke_m", "--minimize", "stroke_m", "--bounds", "stroke_m=2:1"], "argument --bounds: stroke_m"),
    (["--free", "stroke_m", "--minimize", "air_mass_kg"], "argument --minimize: 'air_mass_kg' is fixed"),
    (["--free", "stroke_m", "--minimize", "stroke_m", "--depths", "5:1:1"], "argument --depths:"),
    (["--free", "stroke_m", "--minimize", "stroke_m", "-o", "/nonexistent/t.csv"], "argument -o: directory"),
])
def test_cli_bad_input_exit_2(capsys, argv, fragment):
    code, out, err = run(capsys, "design", *argv)
    assert code == 2 and fragment in err and len(err.strip().splitlines()) == 1 and out == ""


@pytest.mark.extended  # CI's budget (10 minutes): -m extended
def test_robust_design_keeps_every_corner(launcher):
    """With --robust the charge and the chamber together serve the range at every tolerance corner:
    the robust table at the design is all ok and the gate's corner check passes."""
    result = design(launcher, ["cylinder_pressure_bar", "chamber_volume_m3"], "cylinder_pressure_bar", robust=True)
    assert result.status == "optimal", result.message
    assert {r["status"] for r in result.table.rows} == {"ok"}
    assert max(r["worst_overload_g"] for r in result.table.rows) <= launcher.max_overload_g
    assert check_table(result.table, result.launcher, robust=True).passed


@pytest.mark.extended  # 25 s here (an infeasible point's relaxed solve); the notebook's section 7 runs a tradeoff
def test_tradeoff_curve_and_its_figure(launcher):
    """Each point of a trade-off curve is the single-key design at that value; a bigger chamber needs a
    smaller valve (at 11 bar the open valve binds), and too small a chamber serves with no valve."""
    import matplotlib

    matplotlib.use("Agg")
    from tpk_opt import tradeoff
    from tpk_opt.deliverables import plotting

    volumes = [0.0022, 0.0032, 0.005]
    curve = tradeoff(launcher, "chamber_volume_m3", volumes, "valve_area_max_mm2")
    assert [r.status for r in curve] == ["infeasible", "optimal", "optimal"]
    assert [r.design["chamber_volume_m3"] for r in curve] == volumes
    assert curve[1].design["valve_area_max_mm2"] > curve[2].design["valve_area_max_mm2"]
    fig, ax = plotting.plot_design_tradeoff(curve, "chamber_volume_m3", "valve_area_max_mm2",
                                            designs={"b": curve[1]})
    assert ax.get_xlabel() == "chamber_volume_m3 [m3]" and ax.get_ylabel() == "valve_area_max_mm2 [mm2]"
    assert list(ax.get_lines()[0].get_xdata()) == volumes[1:]
    with pytest.raises(InputError, match="x_key"):
        tradeoff(launcher, "stroke_m", [1.0], "stroke_m")
