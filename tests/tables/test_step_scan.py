"""The coarse-to-fine step scan of rows that miss the target, and its pruning by a bound on the speed.

Far past what the launcher can serve the exit speed is jagged in the opening (each stall on the stops
adds a local best); a scan given the target skips the ranges where a bound on the speed rules out a
setting closer to the target than the best found (``step_scan.may_come_closer``). The reference is
the same scan without the pruning (every promising range scanned step by step): the pruned scan's
best must be as close to the target within the pruning's resolution, with fewer launches.
"""
import math

import pytest

import tpk_opt.tables.rows as rows_module
import tpk_opt.tables.step_scan as step_scan
from tpk_opt import build_table
from tpk_opt.core.status import Status
from tpk_opt.designpath.shooting import Shooter, ShotResult
from tpk_opt.tables.step_scan import (
    FAST_SCAN_STRIDES,
    RESOLUTION_MPS,
    SCAN_STRIDES,
    level_strides,
    may_come_closer,
    stride_scan,
)


def _shot(speed):
    return ShotResult(exit_speed_mps=speed, exit_time_s=0.1, peak_overload_g=10.0, peak_time_s=0.01,
                      peak_pressure_bar=5.0)


def _scanned(speeds, target, limit_unsafe=()):
    """``{steps: (miss or None, shot)}`` of speeds at steps 0, 10, 20, ... (``None``: no exit)."""
    out = {}
    for j, v in enumerate(speeds):
        k = 10 * j
        shot = None if v is None else _shot(v)
        miss = None if v is None or k in limit_unsafe else abs(v - target)
        out[k] = (miss, shot)
    return out


def test_a_range_that_cannot_come_closer_than_the_best_is_skipped():
    # best safe miss 1.0 at step 0 (9 m/s, target 10); around step 40 the speed is ~5 m/s with
    # secants of 0.01 m/s/step: the bound allows 5 +- 0.5 m/s there, nowhere near 9
    scanned = _scanned([9.0, 8.0, 6.0, 5.1, 5.0, 5.1, 5.0, 4.9], 10.0)
    assert not may_come_closer(scanned, 30, 50, 10.0)
    assert may_come_closer(scanned, 0, 10, 10.0)  # the best's own neighbourhood


def test_a_steep_neighbour_widens_the_bound():
    # the same local best at step 40, but a steep rise to its right: the slope bound reaches the target
    flat = _scanned([9.0, 8.0, 6.0, 5.1, 5.2, 5.1, 5.0, 4.9], 10.0)
    steep = _scanned([9.0, 8.0, 6.0, 5.1, 5.2, 5.1, 2.0, 4.9], 10.0)
    assert not may_come_closer(flat, 30, 50, 10.0)
    assert may_come_closer(steep, 30, 50, 10.0)


def test_unsafe_and_stopped_step_counts_bound_the_speed_but_never_set_the_best():
    # the fastest step counts are over the limit: the best safe miss is 4 (6 m/s), so a range around
    # 9.5 m/s is kept whether or not its ends are safe
    scanned = _scanned([9.4, 9.5, 9.4, 6.0, None], 10.0, limit_unsafe={0, 10, 20})
    assert may_come_closer(scanned, 0, 20, 10.0)
    # nothing safe yet: nothing is ruled out
    assert may_come_closer(_scanned([1.0, 1.0, 1.0], 10.0, limit_unsafe={0, 10, 20}), 0, 20, 10.0)
    # a step count that does not exit counts as 0 m/s: between it and a 1.9 m/s neighbour the bound
    # stays far below the best (9.9 m/s), but a drop from the best to no exit at all keeps the range
    assert not may_come_closer(_scanned([9.9, 9.8, 2.0, 1.9, None], 10.0), 30, 40, 10.0)
    assert may_come_closer(_scanned([9.9, 9.8, None], 10.0), 10, 20, 10.0)


def _hump_and_jag(k):
    """A speed [m/s] with its best (9 m/s) at step 300, between two coarse samples, and a jagged
    slow branch far below it beyond step 600 (local bests every ~125 steps)."""
    return 9.0 - ((k - 300) / 100.0) ** 2 if k < 600 else 3.0 + 0.5 * math.sin(k / 20.0)


def _counting(speed, targets):
    calls = []

    def evaluate_many(todo):
        calls.append(sum(map(len, todo.values())))
        return {i: {k: (abs(targets[i] - speed(k)), _shot(speed(k))) for k in ks} for i, ks in todo.items()}

    return evaluate_many, calls


@pytest.mark.parametrize("targets", [{0: 10.0}, {0: 10.0, 1: 8.99}])
def test_the_pruned_scan_finds_a_best_between_coarse_samples_with_fewer_launches(targets):
    evaluate_many, calls = _counting(_hump_and_jag, targets)
    full = stride_scan(evaluate_many, list(targets), 1023)
    n_full = sum(calls)
    calls.clear()
    pruned = stride_scan(evaluate_many, list(targets), 1023, target_mps=targets)
    assert sum(calls) < 0.8 * n_full
    for i in targets:
        best_full = min((m, k) for k, (m, _) in full[i].items())
        best_pruned = min((m, k) for k, (m, _) in pruned[i].items())
        assert best_pruned[0] <= best_full[0] + RESOLUTION_MPS
        assert best_pruned[0] < abs(targets[i] - _hump_and_jag(320)) - RESOLUTION_MPS  # not the coarse sample's
    assert min(pruned[0]) == 0 and min((m, k) for k, (m, _) in pruned[0].items())[1] == 300
    # the best's neighbours are scanned (they decide quantisation- and overload-limited)
    assert {299, 301} <= set(pruned[0])


@pytest.fixture()
def launches(monkeypatch):
    """Counts the design path's launch points."""
    count = [0]
    shots = Shooter.shots

    def counted(self, openings, taus, par):
        count[0] += len(openings)
        return shots(self, openings, taus, par)

    monkeypatch.setattr(Shooter, "shots", counted)
    return count


@pytest.mark.slow  # 2-8 s each: the default suite's time
@pytest.mark.parametrize("depth_m, fewer", [(160.0, 0.75), (300.0, 0.75), (450.0, 0.95)])
def test_the_pruned_scan_finds_the_full_scans_best_far_past_the_launcher(launcher, launches, monkeypatch, depth_m,
                                                                       fewer):
    """The default launcher at 160 m (speed-limited, 7.5 m/s), 300 m (valve-limited, 4.2 m/s) and
    450 m (no-exit: the adaptive launch rejects the scan's best candidates, and the row is scanned
    again, pruned against the best step count not rejected: 801 launch points against the full
    scan's 887): elsewhere the full scan evaluates about twice as many step counts far from the
    target (measured over 100-480 m every 20 m, the same rows)."""
    pruned = build_table(launcher, depths_m=[depth_m], refine=False).rows[0]
    n_pruned, launches[0] = launches[0], 0
    monkeypatch.setattr(step_scan, "_bound", lambda scanned, target: lambda a, b: True)
    full = build_table(launcher, depths_m=[depth_m], refine=False).rows[0]
    assert (pruned["status"], pruned["exit_speed_mps"] is None) == (full["status"], full["exit_speed_mps"] is None)
    v_t = launcher.target_speed_mps
    if full["exit_speed_mps"] is not None:
        assert abs(pruned["exit_speed_mps"] - v_t) <= abs(full["exit_speed_mps"] - v_t) + RESOLUTION_MPS
    assert n_pruned <= fewer * launches[0]


def test_a_flat_best_is_still_scanned_step_by_step_around_it():
    """Near a flat best the slope bound alone would rule its own range out (the spread vanishes with
    the secants); the range holding the best is always scanned, so its neighbouring step counts, which
    decide ``quantisation-limited`` and ``overload-limited``, are simulated."""
    def plateau(k):
        return 9.0 - 1e-6 * (k - 300) ** 2 if k < 600 else _hump_and_jag(k)

    evaluate_many, _ = _counting(plateau, {0: 10.0})
    scanned = stride_scan(evaluate_many, [0], 1023, target_mps=10.0)[0]
    best = min((m, k) for k, (m, _) in scanned.items())[1]
    assert {best - 1, best + 1} <= set(scanned)


def test_keys_of_different_strides_are_scanned_level_by_level_in_the_same_batches():
    targets, top = {0: 10.0, 1: 8.99}, 16383
    strides = {0: FAST_SCAN_STRIDES, 1: SCAN_STRIDES}
    assert level_strides(top, FAST_SCAN_STRIDES) == [512, 64, 8, 1]
    assert level_strides(1023, FAST_SCAN_STRIDES) == [32, 8, 1]  # at least SCAN_POINTS step counts
    evaluate_many, calls = _counting(_hump_and_jag, targets)
    together = stride_scan(evaluate_many, [0, 1], top, target_mps=targets, strides=strides)
    assert len(calls) == 4  # the fast key's four levels; the other key's three ride in the first three
    for i in targets:
        alone = stride_scan(_counting(_hump_and_jag, targets)[0], [i], top, target_mps=targets, strides=strides[i])
        assert together[i] == alone[i]


@pytest.mark.parametrize("changes, depth_m, status", [
    ({}, 99.353, Status.VALVE_LIMITED),  # 11 bar: the open valve 0.34 m/s short of the target
    ({"max_overload_g": 45.0}, 60.0, Status.OVERLOAD_LIMITED),  # 15.4 m/s at 45 g: a fast launch still
])
def test_a_fast_row_scanned_from_a_coarser_level_gets_the_same_setting_for_fewer_launches(
        launcher, launches, monkeypatch, changes, depth_m, status):
    """A row whose launch is fast is scanned from every 512th step count (``FAST_SCAN_STRIDES``); the
    reference is the scan from every 64th, as for a slow row: the same row, about half the launches."""
    la = launcher.replace(**changes)
    quick = build_table(la, depths_m=[depth_m], refine=False).rows[0]
    n_quick, launches[0] = launches[0], 0
    monkeypatch.setattr(rows_module, "FAST_SCAN_STRIDES", SCAN_STRIDES)
    full = build_table(la, depths_m=[depth_m], refine=False).rows[0]
    assert quick["status"] == status
    assert quick == full
    assert n_quick < 0.7 * launches[0]
