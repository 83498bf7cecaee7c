"""The builder confirms every row that misses the target with the adaptive launch the gate uses.

Deep rows of the default launcher are slow launches that nearly come to rest before the muzzle:
the design path's default RK4 grid (32 intervals) gets their figures wrong by more than the gate
allows and, between 400 and 560 m, even claims an exit the adaptive launch (CVODES, the gate's
re-simulation) does not make. The references here are that adaptive launch (``simulate``), an
implementation independent of the design path's fixed grid.
"""
import dataclasses

import pytest

from tpk_opt import build_table, check_table, simulate
from tpk_opt.core.status import Status
from tpk_opt.optimiser import confirm
from tpk_opt.optimiser.graph import RowParameters

DEPTHS_M = (300.0, 350.0, 400.0, 450.0)


@pytest.fixture(scope="module")
def deep_table(launcher):
    """Rows the default grid got wrong: 300 m (its exit time by 1.2e-4 s), 350 m (its speed by
    0.03 m/s), 400 m (an exit at 598 steps CVODES does not make, while the open valve exits at
    2.99 m/s), 450 m (an exit that is none)."""
    return build_table(launcher, depths_m=list(DEPTHS_M), refine=False)


@pytest.fixture
def rows(deep_table):
    return {r["depth_m"]: r for r in deep_table.rows}


def test_a_deep_row_the_default_grid_says_exits_is_no_exit_as_the_adaptive_launch_says(launcher, rows):
    # 450 m: on 32 RK4 intervals the open valve exits at 0.86 m/s; CVODES stops the vehicle at 0.895 m
    row = rows[450.0]
    reference = simulate(launcher, row["pressure_bar"])
    assert not reference.success and "stops before the stroke" in reference.message
    assert row["status"] == Status.NO_EXIT and row["exit_speed_mps"] is None and row["exit_time_s"] is None
    assert row["peak_overload_g"] == pytest.approx(reference.peak_overload_g, abs=1e-9)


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


def test_a_row_whose_figures_disagree_states_the_adaptive_ones(launcher, rows):
    row = rows[300.0]
    wrong = dict(row, exit_speed_mps=row["exit_speed_mps"] + 0.3, exit_time_s=row["exit_time_s"] - 0.01)
    settings = [_setting(launcher, row)]
    fixed = confirm.confirm_rows(launcher, settings, [wrong], row_of=lambda s: s.row, scan=_no_scan,
                                 row_at=lambda s, k, shot, status: dict(row, exit_speed_mps=shot.exit_speed_mps,
                                                                         exit_time_s=shot.exit_time_s))[0]
    assert fixed["exit_speed_mps"] == pytest.approx(row["exit_speed_mps"], abs=confirm.AGREE["exit_speed_mps"])
    assert fixed["exit_time_s"] == pytest.approx(row["exit_time_s"], abs=confirm.AGREE["exit_time_s"])


def test_a_row_claiming_an_exit_the_adaptive_launch_does_not_make_is_set_again(launcher, rows):
    row = rows[450.0]  # no exit anywhere (the gate proves it in test_deep_rows_pass_the_gate)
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
    # bounded: the row's own launch, the candidate, the probes spread over the range (memoised)
    assert 1285 in launched and len(set(launched)) <= 2 + confirm.PROBES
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
