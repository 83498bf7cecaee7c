"""The builder confirms every row that misses the target with the adaptive launch the gate uses.

Deep rows of the default launcher are slow launches that nearly come to rest before the muzzle:
the design path's default RK4 grid (32 intervals) gets their figures wrong by more than the gate
allows and, between 400 and 560 m, launches that stall in the tube, which the adaptive launch (CVODES,
the gate's re-simulation) follows until the vehicle is driven out again (tpk_opt.model.stall) and the
design path does not. The references here are that adaptive launch (``simulate``), an
implementation independent of the design path's fixed grid.
"""
import dataclasses

import pytest

from tpk_opt import build_table, check_table, simulate
from tpk_opt.config.environment import depth_to_pressure_bar
from tpk_opt.core.status import Status
from tpk_opt.designpath.graph import RowParameters
from tpk_opt.tables import confirm

DEPTHS_M = (300.0, 350.0, 400.0, 450.0)

#: The module's tests share one deep table (about 4.3 s): on one worker it is built once.
pytestmark = pytest.mark.xdist_group("deep-table")


@pytest.fixture(scope="module")
def deep_table(launcher):
    """Rows the default grid got wrong: 300 m (its exit time by 1.2e-4 s), 350 m (its speed by
    0.03 m/s), 400 m (an exit at 598 steps CVODES does not make, while the open valve exits at
    2.99 m/s), 450 m (a launch that stalls)."""
    return build_table(launcher, depths_m=list(DEPTHS_M), refine=False)


@pytest.fixture
def rows(deep_table):
    return {r["depth_m"]: r for r in deep_table.rows}


@pytest.mark.slow  # the deep table: about 14 s (its 450 m row stalls and is followed)
def test_a_deep_row_whose_launch_stalls_is_set_from_adaptive_launches(launcher, rows):
    # 450 m: on 32 RK4 intervals the open valve exits at 0.86 m/s; CVODES stalls the vehicle at 0.895 m and
    # follows it (tpk_opt.model.stall) until it is driven out again. The design path does not follow a stall,
    # so it cannot rank the openings there: the row is set from adaptive launches and states their figures
    row = rows[450.0]
    open_valve = simulate(launcher, row["pressure_bar"])
    assert open_valve.success and open_valve.stalls > 0
    reference = simulate(launcher, row["pressure_bar"], row["area_mm2"])
    assert row["status"] not in (Status.NO_EXIT, Status.OK) and reference.success
    for name, tol in confirm.AGREE.items():
        assert row[name] == pytest.approx(getattr(reference, name), abs=tol), name
    assert row["exit_speed_mps"] >= open_valve.exit_speed_mps - confirm.AGREE["exit_speed_mps"]


@pytest.mark.slow  # the deep table: about 14 s (its 450 m row stalls and is followed)
@pytest.mark.parametrize("depth_m", [300.0, 350.0, 400.0])
def test_a_slow_row_states_its_adaptive_figures_at_its_setting(launcher, rows, depth_m):
    row = rows[depth_m]
    assert row["status"] not in (Status.OK, Status.NO_EXIT)
    reference = simulate(launcher, row["pressure_bar"], row["area_mm2"])
    assert reference.success
    for name, tol in confirm.AGREE.items():  # half the gate's tolerances on stated figures
        assert row[name] == pytest.approx(getattr(reference, name), abs=tol), name


@pytest.mark.slow
def test_deep_rows_pass_the_gate(launcher, deep_table):
    # the rows (the midpoints 50 m apart are the refinement's business: refine=False here)
    report = check_table(deep_table, launcher)
    row_points = [p for p in report.points if p.kind == "row"]
    assert len(row_points) == len(DEPTHS_M) and all(p.passed for p in row_points), [p.violations for p in row_points]


@pytest.mark.slow  # the deep table: about 14 s (its 450 m row stalls and is followed)
def test_a_row_whose_figures_disagree_states_the_adaptive_ones(launcher, rows):
    row = rows[300.0]
    wrong = dict(row, exit_speed_mps=row["exit_speed_mps"] + 0.3, exit_time_s=row["exit_time_s"] - 0.01)
    settings = [_setting(launcher, row)]
    fixed = confirm.confirm_rows(launcher, settings, [wrong], row_of=lambda s: s.row, scan=_no_scan,
                                 row_at=lambda s, k, shot, status: dict(row, exit_speed_mps=shot.exit_speed_mps,
                                                                         exit_time_s=shot.exit_time_s))[0]
    assert fixed["exit_speed_mps"] == pytest.approx(row["exit_speed_mps"], abs=confirm.AGREE["exit_speed_mps"])
    assert fixed["exit_time_s"] == pytest.approx(row["exit_time_s"], abs=confirm.AGREE["exit_time_s"])


@pytest.mark.extended  # about 21 s: the 600 m launches stall and are followed (tpk_opt.model.stall)
def test_a_row_claiming_an_exit_the_adaptive_launch_does_not_make_is_set_again(launcher, rows):
    # 600 m: no exit anywhere (fully open the vehicle swings in the tube for good, tpk_opt.model.stall)
    row = dict(rows[450.0], pressure_bar=float(depth_to_pressure_bar(600.0, *launcher.sea)))
    assert not simulate(launcher, row["pressure_bar"]).success
    claimed = dict(row, exit_speed_mps=0.86, exit_time_s=0.49, status=Status.VALVE_LIMITED)
    scans = []

    def scan(setting):  # the fine grid's ranking: here one wrong candidate
        scans.append(setting.pressure_bar)
        return [(17.5, 1285)]

    launched = []
    original = confirm.AdaptiveLaunches.__call__

    def spy(self, steps):
        launched.append(steps)
        return original(self, steps)

    confirm.AdaptiveLaunches.__call__ = spy
    try:
        out = confirm.confirm_rows(launcher, [_setting(launcher, row)], [claimed], row_of=lambda s: s.row, scan=scan,
                                   row_at=lambda s, k, shot, status: dict(row, motor_steps=k, status=status))[0]
    finally:
        confirm.AdaptiveLaunches.__call__ = original
    assert scans == [row["pressure_bar"]]
    # bounded: the row's own launch, the candidate, the probes spread over the range (memoised; the denser
    # ones where the launches stall); nothing exits, so there is no pattern search
    assert 1285 in launched and len(set(launched)) <= 2 + confirm.PROBES + confirm.STALL_PROBES
    assert out["status"] == Status.NO_EXIT and out["motor_steps"] == 0


def _no_scan(*args):
    raise AssertionError("a row whose launch exits under the limit is not scanned again")


def _setting(launcher, row):
    """The row's setting as the builder solves it (its row parameters, pressure, target and limit)."""
    return _Setting(row["pressure_bar"], launcher.target_speed_mps, launcher.max_overload_g,
                    RowParameters.of(launcher, row["pressure_bar"]))


@dataclasses.dataclass
class _Setting:
    pressure_bar: float
    target_speed_mps: float
    max_overload_g: float
    row: object


@pytest.mark.slow
def test_a_no_exit_row_whose_open_valve_is_over_the_limit_is_at_the_most_closed_step(launcher):
    """At 600 m nothing gets the default vehicle out (fully open it swings in the tube for good,
    tpk_opt.model.stall), and fully open its peak is 39.9 g: under a 30 g limit the no-exit row is where
    firing anyway harms least, the most closed step that opens, and the gate holds it there."""
    from tpk_opt.config.tablefile import Table
    from tpk_opt.gate.check import check_table as gate

    strict = launcher.replace(max_overload_g=30.0)
    table = build_table(strict, depths_m=[600.0], refine=False)
    (row,) = table.rows
    p, top = row["pressure_bar"], strict.max_motor_steps - 1
    fully_open, closed = (simulate(strict, p, float(strict.area_at_steps_mm2(s))) for s in (0, top))
    assert row["status"] == Status.NO_EXIT and row["motor_steps"] == top
    assert not fully_open.success and fully_open.peak_overload_g > 30.0 and not closed.success
    assert row["peak_overload_g"] == pytest.approx(closed.peak_overload_g, abs=1e-9) and row["peak_overload_g"] < 30.0
    assert gate(table, strict).passed
    for steps, message in ((1500, "but the row is at 1500 steps"), (0, "peak overload")):
        tampered = dict(row, motor_steps=steps, area_mm2=float(strict.area_at_steps_mm2(steps)),
                        angle_deg=float(strict.angle_at_steps_deg(steps)))
        launch = simulate(strict, p, tampered["area_mm2"])
        tampered["peak_overload_g"], tampered["peak_pressure_bar"] = launch.peak_overload_g, launch.peak_pressure_bar
        report = gate(Table(table.meta, [tampered]), strict)
        assert not report.passed and any(message in v for v in report.points[0].violations), report.points[0]


class _Launches:
    """Adaptive launches by step count, given as ``{steps: (exit speed or None, peak)}`` (the climb's
    logic on figures written out; its physics is the fuzz's, in the slow job)."""

    def __init__(self, figures):
        self.figures, self.asked = figures, []

    def shot(self, steps):
        self.asked.append(steps)
        speed, peak = self.figures[steps]
        return None if speed is None else dataclasses.make_dataclass("Shot", ["exit_speed_mps", "peak_overload_g"])(
            speed, peak)


def _row_at(setting, steps, shot, status):
    return {"motor_steps": steps, "status": status, "exit_speed_mps": shot.exit_speed_mps}


def test_a_row_is_settled_on_its_adaptive_neighbours(launcher):
    """A fuzzed launcher's row said overload-limited at 444 steps, but the adaptive launch at 443 was
    under the limit (10 g of 18 g): the design path had no exit there. Settled on adaptive launches,
    the row climbs to the safe neighbour nearer the target and takes the status they support."""
    from types import SimpleNamespace
    setting = SimpleNamespace(target_speed_mps=5.0, max_overload_g=18.0)
    speeds = {k: 2.0 + 0.01 * (450 - k) for k in range(430, 460)}  # faster as the valve opens
    figures = {k: (v, 10.0) for k, v in speeds.items()}
    figures[439] = (2.11, 18.5)  # over the limit one step more open than 440
    row = confirm._settled(launcher, setting, _Launches(figures), 444, _row_at)
    assert (row["motor_steps"], row["status"]) == (440, Status.OVERLOAD_LIMITED)
    figures[439] = (None, 12.0)  # 439 does not exit: nothing says the overload binds at 440
    row = confirm._settled(launcher, setting, _Launches(figures), 444, _row_at)
    assert (row["motor_steps"], row["status"]) == (440, Status.SPEED_LIMITED)
    figures = {k: (5.0 + 0.01 * (450 - k), 10.0) for k in range(430, 460)}  # the target at 450 steps
    row = confirm._settled(launcher, setting, _Launches(figures), 444, _row_at)
    assert (row["motor_steps"], row["status"]) == (450, Status.OK)
    # another fuzzed row (adaptive launches): the target 10.4076 m/s lies between 5304 and 5305 steps,
    # so the row is quantisation-limited, not speed-limited (the gate: "5304 steps is safe and faster")
    setting = SimpleNamespace(target_speed_mps=10.40762338830493, max_overload_g=6.749605641221)
    figures = {5303: (10.851948664009136, 1.46), 5304: (10.615696937530718, 1.40), 5305: (10.37408148544683, 1.35),
               5306: (10.12672637158306, 1.29)}
    row = confirm._settled(launcher, setting, _Launches(figures), 5305, _row_at)
    assert (row["motor_steps"], row["status"]) == (5305, Status.QUANTISATION_LIMITED)
    # a speed that is not monotone in the opening: one step more closed is safe and passes the target
    # (0.06 m/s over it, against the row's 0.05 under): the gate would find it faster than a speed-limited row
    figures = {5304: (10.30, 1.40), 5305: (10.35762, 1.35), 5306: (10.46762, 1.29), 5307: (10.2, 1.2)}
    row = confirm._settled(launcher, setting, _Launches(figures), 5305, _row_at)
    assert (row["motor_steps"], row["status"]) == (5305, Status.QUANTISATION_LIMITED)


def test_a_throttled_launch_is_confirmed_whatever_its_speed(launcher):
    """The default launcher's rows that meet the target take 5-7 natural times; a row 57 natural times
    long (a fuzzed launcher's, nearly closed) is confirmed, and one without an exit is not throttled."""
    from types import SimpleNamespace

    from tpk_opt.model.simulate import natural_launch_time_s
    setting = SimpleNamespace(pressure_bar=2.0, target_speed_mps=18.9, max_overload_g=70.0, row=None)
    natural = natural_launch_time_s(launcher, 2e5)
    row = {"status": Status.OK, "exit_speed_mps": 18.9, "exit_time_s": 6.0 * natural}
    assert not confirm.is_throttled(launcher, setting, row) and not confirm.needs_confirmation(launcher, setting, row)
    row["exit_time_s"] = 57.0 * natural
    assert confirm.is_throttled(launcher, setting, row) and confirm.needs_confirmation(launcher, setting, row)
    assert not confirm.is_throttled(launcher, setting, dict(row, exit_time_s=None))


@pytest.mark.slow  # about 10 s: the launches stall and are followed (tpk_opt.model.stall)
def test_a_row_whose_open_valve_stalls_is_settled_where_a_more_closed_valve_gets_the_vehicle_out():
    """A 3.0 m stroke at 222.7 m: fully open the vehicle swings in the tube for good (its stalls followed,
    tpk_opt.model.stall), while at about 100-230 steps it leaves at a few tenths of a m/s under the limit
    (tests/gate/test_search_no_exit.py). The row is not ``no-exit`` (the gate's search finds that setting),
    and its setting exits under the limit by the independent adaptive simulation. (Before stalls were
    followed, the 324 mm tube at 240 m was the recipe; followed, its open valve leaves.)"""
    from tpk_opt import Launcher

    la = Launcher.default().replace(stroke_m=3.0)
    table = build_table(la, depths_m=[222.7], refine=False)
    row = table.rows[0]
    open_valve = simulate(la, row["pressure_bar"], la.valve_area_max_mm2)
    assert not open_valve.success  # the premise: fully open it does not leave the tube
    assert row["status"] != Status.NO_EXIT
    res = simulate(la, row["pressure_bar"], float(la.area_at_steps_mm2(row["motor_steps"])))
    assert res.success and res.peak_overload_g <= la.max_overload_g
    assert check_table(table, la).passed


def test_a_no_exit_row_whose_open_valve_the_integrator_cannot_follow_is_solver_failed(launcher):
    """Where no launch of the row can be followed (every adaptive launch a solver failure) the row
    states nothing: ``solver-failed`` at the most closed step, not a ``no-exit`` with the open valve's
    figures (which do not exist)."""
    from types import SimpleNamespace

    class NothingFollows:
        launches = {}

        def __call__(self, steps):
            return None

        def shot(self, steps):
            return None

    setting = SimpleNamespace(pressure_bar=50.0, target_speed_mps=18.9, max_overload_g=70.0, row=None)
    row = confirm.no_exit_row(launcher, setting, NothingFollows(),
                              lambda s, steps, shot, status: {"motor_steps": steps, "status": status})
    assert row == {"motor_steps": launcher.max_motor_steps - 1, "status": Status.SOLVER_FAILED}


def test_a_setting_the_design_path_could_not_solve_is_evaluated_from_the_launchs_natural_time():
    """A ``solver-failed`` setting has no NLP exit time; its row is set from adaptive launches, and the
    stairs' judgement then evaluates it on the design path at other steps: from the natural launch time
    (it raised a TypeError: the 324 mm tube over 10-300 m, at 290 and 300 m). The 324 mm tube held by a
    120 kN latch at 260 m, whose NLP fails: the shots equal those of the same setting given that time."""
    from conftest import latched_tube

    from tpk_opt import optimize
    from tpk_opt.model.simulate import natural_launch_time_s
    from tpk_opt.tables.rows import evaluate

    la = latched_tube()
    s = optimize(la, float(depth_to_pressure_bar(260.0, *la.sea)))
    assert s.status == Status.SOLVER_FAILED and s.nlp_exit_time_s is None
    shots = evaluate(la, [s, s], [0, 20])
    timed = dataclasses.replace(s, nlp_exit_time_s=natural_launch_time_s(la, s.pressure_bar * 1e5))
    assert [None if x is None else x.exit_speed_mps for x in shots] == [
        None if x is None else x.exit_speed_mps for x in evaluate(la, [timed, timed], [0, 20])]


@pytest.mark.slow  # about 20 s: two deep rows of a 324 mm tube whose launches stall, and the gate's search at each
def test_a_slow_rows_setting_is_the_best_past_its_local_best():
    """Deep down the 324 mm tube's speed rises and falls with the opening (its launches stall): at
    238.391 m 1833 steps (the most open under 40 g) leave at 2.05 m/s and 2103 steps at 3.88 m/s; at
    264.222 m (and 285, 290 m) the design path's more closed local best was 0.4 m/s (0.2-0.4) slower
    than the most open step under the limit. Each row is the best the gate's own search finds (its
    claims hold: no safe step count comes closer to the target by more than the tolerance), where the
    builder wrote the local best and the gate failed those rows."""
    from conftest import tube_324

    from tpk_opt.gate.check import judged_point
    from tpk_opt.gate.resimulator import Resimulator
    from tpk_opt.gate.steps import point_spec

    la = tube_324()
    table = build_table(la, depths_m=[238.391, 264.222], refine=False)
    sim = Resimulator(la, la.max_overload_g, robust=False)
    for row in table.rows:
        point = judged_point(sim, point_spec("row", row["depth_m"], None, row["motor_steps"], [row], la.sea, row), 0.1)
        assert point.passed, point.violations
