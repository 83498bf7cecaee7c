"""One launch under a valve schedule, by the adaptive integrator: the reference for the optimiser.

A schedule is the ball angle at node times, linear in time between them (the
rate constant on each segment) and held after the last node. The launch of
:mod:`tpk_opt.model.schedule_model` is integrated segment by segment with CVODES
(Adams, ``rtol`` 1e-10, on states scaled to order one), sampled densely on
every segment; the exit time is found by Newton's method on ``x(t) = L`` and
the peak overload by Newton's method on ``dn/dt = 0`` inside the segment of
the largest sample (a peak at a node, where the rate jumps, is that node's
sample). Mass and energy are checked as in :func:`tpk_opt.model.simulate.simulate`.

A launcher with a holdback (``release_force_n`` > 0) starts with the hold, as
:func:`~tpk_opt.model.simulate.simulate` does (:mod:`tpk_opt.model.holdback`): the same segments
integrated with the latch that never lets go (:func:`~tpk_opt.model.dynamics.held`) until the
first sample at which the release margin ``(P2 - P_out) F_p - R``
(:func:`~tpk_opt.model.dynamics.release_margin`) is no longer negative; the release is placed
between that sample and the one before by Newton's method on the margin (its rate along the hold,
:attr:`~tpk_opt.model.schedule_model.ScheduledModel.margin`, kept in the bracket), and the motion
runs from the state there with the latch gone (:func:`~tpk_opt.model.dynamics.released`), the rest
of that segment first. No integration crosses the release. The histories hold the hold's samples
(its last the release, held) and then the motion's (its first the release again, moving).
"""
from __future__ import annotations

import functools
import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import casadi as ca
import numpy as np

from tpk_opt.config.environment import PA_PER_BAR
from tpk_opt.core.errors import InputError, SolverError
from tpk_opt.core.interrupt import raise_if_received
from tpk_opt.core.status import LaunchStatus
from tpk_opt.model.dynamics import PARAM, PARAMETERS, held, parameter_vector, released
from tpk_opt.model.launch_result import MAX_RESIDUAL, drift_residuals
from tpk_opt.model.schedule_model import OUTPUTS, SSTATE, scheduled_model
from tpk_opt.model.simulate import CVODES_OPTIONS, MAX_LAUNCH_TIME_S

if TYPE_CHECKING:
    from tpk_opt.config.params import Launcher

#: Samples per schedule segment.
SAMPLES_PER_SEGMENT = 40
#: A launch whose vehicle moves back into the tube faster than this has failed [m/s] (a schedule
#: may bring the vehicle to rest for a moment: the optimiser's constraint v >= 0 holds to ~1e-7).
BACK_TOL_MPS = 1e-6


@dataclass
class ScheduledLaunch:
    """One launch under a valve schedule (figures [m/s, s, g] and histories)."""

    status: LaunchStatus
    message: str
    pressure_bar: float
    exit_speed_mps: float | None
    exit_time_s: float | None
    peak_overload_g: float
    peak_time_s: float
    mass_residual: float
    energy_residual: float
    time_s: np.ndarray = field(repr=False)
    angle_deg: np.ndarray = field(repr=False)
    area_mm2: np.ndarray = field(repr=False)
    x_m: np.ndarray = field(repr=False)
    v_mps: np.ndarray = field(repr=False)
    overload_g: np.ndarray = field(repr=False)
    #: When the holdback let the vehicle go [s] (``None`` without a holdback, or where it never does).
    release_time_s: float | None = None

    @property
    def success(self) -> bool:
        """True when the vehicle left the tube."""
        return self.status == LaunchStatus.OK


def validate_schedule(launcher, times_s, angles_deg):
    """``(times, angles)`` as arrays; :class:`InputError` naming ``times_s`` or ``angles_deg``."""
    times, angles = np.asarray(times_s, float), np.asarray(angles_deg, float)
    if times.ndim != 1 or times.size < 2 or times.shape != angles.shape:
        raise InputError(f"times_s, angles_deg: need two arrays of the same length >= 2, got {times.shape} and "
                         f"{angles.shape}")
    if not (np.all(np.isfinite(times)) and times[0] == 0.0 and np.all(np.diff(times) > 0)):
        raise InputError("times_s: must start at 0 and increase strictly")
    closing = launcher.valve.closing_angle_deg
    if not (np.all(np.isfinite(angles)) and angles.min() >= 0.0 and angles.max() < closing):
        raise InputError(f"angles_deg: must lie in [0, {closing:g}) deg (fully open ... the closing angle)")
    return times, angles


@functools.lru_cache(maxsize=8)
def _integrators(geometry, valve):
    model = scheduled_model(geometry, valve)
    n_p = len(PARAMETERS)
    y, q = ca.SX.sym("y", len(SSTATE)), ca.SX.sym("q", n_p + 1 + 1 + len(SSTATE))
    p, rate, h, scale = q[:n_p], q[n_p], q[n_p + 1], q[n_p + 2:]
    dae = {"x": y, "p": q, "ode": h * model.ode(y * scale, p, rate) / scale}
    grid = list(np.linspace(0.0, 1.0, SAMPLES_PER_SEGMENT + 1)[1:])
    return (ca.integrator("schedule_grid", "cvodes", dae, 0.0, grid, CVODES_OPTIONS),
            ca.integrator("schedule_step", "cvodes", dae, 0.0, 1.0, CVODES_OPTIONS))


class _Run:
    """The numerics of one scheduled launch (internal): ``p`` the motion's parameters (the latch gone
    where there is a holdback), ``p_held`` the hold's, ``p_latch`` the launch's own (its release force)."""

    def __init__(self, launcher, p):
        self.launcher, self.p, self.p_latch = launcher, list(p), list(p)
        self.model = scheduled_model(launcher.geometry, launcher.valve)
        self.scale = np.array(self.model.scale(launcher.cylinder_pressure_pa, launcher.air_temperature_k,
                                               launcher.stroke_m))
        self.grid, self.step = _integrators(launcher.geometry, launcher.valve)
        self.release_force_n, self.p_held = float(p[PARAM.release_force_n]), None
        if self.release_force_n > 0.0:
            self.p, self.p_held = released(p), held(p)

    def _call(self, integrator, y, rate, h, p=None):
        try:
            return np.asarray(integrator(x0=y, p=(self.p if p is None else p) + [rate, h] + list(self.scale))["xf"])
        except RuntimeError as exc:
            raise_if_received()  # an interrupted integration is the signal, not a failure
            raise SolverError(f"CVODES failed on a scheduled launch: {str(exc).splitlines()[-1][:200]}") from None

    def samples(self, y, rate, h, p=None):
        return self._call(self.grid, y, rate, h, p)

    def advance(self, y, rate, h, p=None):
        return y if h == 0.0 else self._call(self.step, y, rate, h, p).ravel()

    def margins(self, ys, rate):
        """``(g, dg/dt)``: the release margin [N] at the scaled states ``ys`` (columns) and its rate
        along the hold [N/s]."""
        s = ys * self.scale[:, None]
        g, rate_g = self.model.margin.map(s.shape[1])(s, self.p_latch, rate)
        return np.asarray(g).ravel(), np.asarray(rate_g).ravel()

    def release_in(self, y_prev, rate, dt):
        """``(delta, y)``: the time within ``(0, dt]`` after the held state ``y_prev`` (margin < 0) at
        which the release margin reaches 0 (it is >= 0 at ``dt``), by Newton's method on the margin
        kept in the bracket, and the held state there."""
        lo, hi = 0.0, dt
        (g_lo,), _ = self.margins(y_prev[:, None], rate)
        (g_hi,), _ = self.margins(self.advance(y_prev, rate, dt, self.p_held)[:, None], rate)
        delta = dt * g_lo / (g_lo - g_hi)  # the chord's crossing
        for _ in range(60):
            y = self.advance(y_prev, rate, delta, self.p_held)
            (g,), (slope,) = self.margins(y[:, None], rate)
            lo, hi = (delta, hi) if g < 0.0 else (lo, delta)
            new = delta - g / slope if slope > 0.0 else math.inf
            new = new if lo <= new <= hi else 0.5 * (lo + hi)
            if g == 0.0 or abs(new - delta) <= 1e-14 * (1.0 + dt) or hi - lo <= 1e-15:
                return new, self.advance(y_prev, rate, new, self.p_held)
            delta = new
        raise SolverError("the holdback's release could not be located on a scheduled launch (Newton's method "
                          "did not converge)")

    def outputs(self, ys, rate, p=None):
        s = ys * self.scale[:, None]
        out = self.model.outputs.map(s.shape[1])(s, self.p if p is None else p, rate)
        return {name: np.asarray(o).ravel() for name, o in zip(OUTPUTS, out)}

    def exit_in(self, y_prev, rate, dt):
        """Time after ``y_prev`` at which ``x = L`` (Newton, ``dx/dt = v``) and the state there."""
        x_l, s, x, v = self.launcher.stroke_m, self.scale, SSTATE.x_m, SSTATE.v_mps
        delta = min(max((x_l - y_prev[x] * s[x]) / max(y_prev[v] * s[v], 1e-12), 0.0), dt)
        for _ in range(50):
            y = self.advance(y_prev, rate, delta)
            step = (y[x] * s[x] - x_l) / (y[v] * s[v])
            delta = min(max(delta - step, 0.0), 2.0 * dt)
            if abs(step) <= 1e-14 * (1.0 + delta):
                return delta, self.advance(y_prev, rate, delta)
        raise SolverError("exit-time Newton iteration did not converge on a scheduled launch")

    def peak_in(self, y_lo, rate, width):
        """``(delta, n)``: the overload's maximum within ``width`` after ``y_lo`` (Newton on dn/dt = 0,
        kept in a bracket)."""
        lo, hi, delta = 0.0, width, 0.5 * width
        for _ in range(60):
            out = self.outputs(self.advance(y_lo, rate, delta)[:, None], rate)
            slope, curv = out["overload_rate_g_s"][0], out["overload_curvature_g_s2"][0]
            lo, hi = (delta, hi) if slope > 0 else (lo, delta)
            new = delta - slope / curv if curv < 0 else math.inf
            new = new if lo < new < hi else 0.5 * (lo + hi)
            if abs(new - delta) <= 1e-13 * (1.0 + width) or hi - lo <= 1e-13:
                delta = new
                break
            delta = new
        return delta, float(self.outputs(self.advance(y_lo, rate, delta)[:, None], rate)["overload_g"][0])


def simulate_schedule(launcher: Launcher, pressure_bar: float, times_s: Sequence[float] | np.ndarray,
                      angles_deg: Sequence[float] | np.ndarray, **parameters: float) -> ScheduledLaunch:
    """Simulate one launch with the ball angle moving linearly between schedule nodes.

    Parameters
    ----------
    launcher : Launcher
    pressure_bar : float
        Outboard pressure [bar].
    times_s, angles_deg : sequence of float
        The schedule's nodes: times from 0 [s] and ball angles from fully open [deg]; the angle
        is held after the last node.
    **parameters
        Overrides of the model parameters (SI names of :data:`tpk_opt.model.dynamics.PARAMETERS`).

    Returns
    -------
    ScheduledLaunch

    Raises
    ------
    InputError
        A bad schedule or pressure.
    SolverError
        The integrator failed, or the launch drifts in mass or energy.
    """
    times, angles = validate_schedule(launcher, times_s, angles_deg)
    if not (isinstance(pressure_bar, (int, float)) and 0 < pressure_bar < launcher.cylinder_pressure_bar):
        raise InputError(f"pressure_bar = {pressure_bar!r}: must lie between 0 and the cylinder charge")
    run = _Run(launcher, parameter_vector(launcher, pressure_bar * PA_PER_BAR, 0.0, **parameters))
    y = np.asarray(run.model.initial(run.p, angles[0])).ravel() / run.scale
    pieces = _pieces(times, angles)
    t_ts, t_ys = [np.array([0.0])], [y[:, None]]
    t_rates = [np.array([float((angles[1] - angles[0]) / (times[1] - times[0]))])]
    n_held, t_release = 0, None
    if run.p_held is not None:  # the hold first: the latch lets go, or never does
        release = _hold(run, y, pieces, t_ts, t_ys, t_rates)
        n_held = sum(t.size for t in t_ts)
        if release is None:
            ts, ys, rates = np.concatenate(t_ts), np.hstack(t_ys), np.concatenate(t_rates)
            force = float(np.max(run.margins(ys, 0.0)[0])) + run.release_force_n
            message = (f"the holdback never lets go: the net pressure force reaches {force:.4g} N of the release "
                       f"force {run.release_force_n:.4g} N (launcher.release_force_n)")
            return _result(run, launcher, pressure_bar, ts, ys, rates, None, None, n_held, None, message)
        t_release, y, piece = release
        pieces = itertools.chain([piece], pieces)  # the motion: the rest of the release's piece first
        t_ts.append(np.array([t_release]))
        t_ys.append(y[:, None])
        t_rates.append(np.array([piece[2]]))
    t_end, y_end = None, None
    for t0, h, rate in pieces:
        if t0 > MAX_LAUNCH_TIME_S:
            break
        ys = run.samples(y, rate, h)
        ts = t0 + h * np.linspace(0.0, 1.0, SAMPLES_PER_SEGMENT + 1)[1:]
        crossed = np.nonzero(ys[SSTATE.x_m] * run.scale[SSTATE.x_m] >= launcher.stroke_m)[0]
        back = np.nonzero((ys[SSTATE.v_mps] * run.scale[SSTATE.v_mps] < -BACK_TOL_MPS) & (ys[SSTATE.x_m] > 0.0))[0]
        if back.size and (not crossed.size or back[0] < crossed[0]):
            t_ts.append(ts[:back[0] + 1])
            t_ys.append(ys[:, :back[0] + 1])
            t_rates.append(np.full(back[0] + 1, rate))
            break
        if crossed.size:
            j = crossed[0]
            y_prev, t_prev = (y, t0) if j == 0 else (ys[:, j - 1], ts[j - 1])
            delta, y_end = run.exit_in(y_prev, rate, h / SAMPLES_PER_SEGMENT)
            t_end = t_prev + delta
            ts, ys = np.append(ts[:j], t_end), np.column_stack([ys[:, :j], y_end])
        t_ts.append(ts)
        t_ys.append(ys)
        t_rates.append(np.full(ts.size, rate))
        if t_end is not None:
            break
        y = ys[:, -1]
    ts, ys, rates = np.concatenate(t_ts), np.hstack(t_ys), np.concatenate(t_rates)
    return _result(run, launcher, pressure_bar, ts, ys, rates, t_end, y_end, n_held, t_release)


def _pieces(times, angles):
    """``(t0, h, rate)`` of each linear piece of a schedule [s, s, deg/s], then of its last angle held
    over spans of the schedule's length, doubling (without end)."""
    t_end = None
    for t0, t1, a0, a1 in zip(times[:-1], times[1:], angles[:-1], angles[1:]):
        t0, h = float(t0), float(t1 - t0)
        yield t0, h, float((a1 - a0) / (t1 - t0))
        t_end = t0 + h
    horizon = times[-1]
    while True:
        yield t_end, horizon, 0.0
        t_end, horizon = t_end + horizon, 2.0 * horizon


def _hold(run, y, pieces, t_ts, t_ys, t_rates):
    """March the hold from the scaled state ``y`` over the schedule's ``pieces`` (appending its samples to
    ``t_ts``, ``t_ys``, ``t_rates``) until the release margin is no longer negative: ``(t_r, y_r, rest)``,
    the release [s], the held state there and the rest of its piece (``(t_r, h, rate)``); ``None`` where
    the latch still holds after :data:`~tpk_opt.model.simulate.MAX_LAUNCH_TIME_S`."""
    for t0, h, rate in pieces:
        if t0 > MAX_LAUNCH_TIME_S:
            return None
        ys = run.samples(y, rate, h, run.p_held)
        ts = t0 + h * np.linspace(0.0, 1.0, SAMPLES_PER_SEGMENT + 1)[1:]
        above = np.nonzero(run.margins(ys, rate)[0] >= 0.0)[0]
        if above.size:
            j = above[0]
            y_prev, t_prev = (y, t0) if j == 0 else (ys[:, j - 1], ts[j - 1])
            delta, y_r = run.release_in(y_prev, rate, h / SAMPLES_PER_SEGMENT)
            t_r = t_prev + delta
            t_ts.append(np.append(ts[:j], t_r))
            t_ys.append(np.column_stack([ys[:, :j], y_r]))
            t_rates.append(np.full(j + 1, rate))
            return t_r, y_r, (t_r, t0 + h - t_r, rate)
        t_ts.append(ts)
        t_ys.append(ys)
        t_rates.append(np.full(ts.size, rate))
        y = ys[:, -1]
    return None  # (the pieces have no end: not reached)


def _result(run, launcher, pressure_bar, ts, ys, rates, t_end, y_end, n_held=0, t_release=None, message=None):
    """The :class:`ScheduledLaunch` of the samples (the first ``n_held`` the hold's, with the latch)."""
    n = np.empty(ts.size)
    energy = np.empty(ts.size)
    area = np.empty(ts.size)
    holding = np.arange(ts.size) < n_held
    for r in np.unique(rates):
        for mask, p in ((rates == r) & ~holding, run.p), ((rates == r) & holding, run.p_held):
            if mask.any():
                out = run.outputs(ys[:, mask], float(r), p)
                n[mask], energy[mask], area[mask] = out["overload_g"], out["energy_j"], out["area_mm2"]
    k = int(np.argmax(n))
    t_pk, n_pk = float(ts[k]), float(n[k])
    if n_held < k < ts.size - 1 and rates[k - 1] == rates[k] == rates[k + 1]:  # an interior maximum of a segment
        delta, n_star = run.peak_in(ys[:, k - 1], float(rates[k]), ts[k + 1] - ts[k - 1])
        if n_star >= n_pk:
            t_pk, n_pk = float(ts[k - 1] + delta), n_star
    s = ys * run.scale[:, None]
    mass_residual, energy_residual = drift_residuals(s[SSTATE.m1_kg] + s[SSTATE.m2_kg], energy)
    if max(mass_residual, energy_residual) > MAX_RESIDUAL:
        raise SolverError(f"the scheduled launch drifts: gas mass by {mass_residual:.2e}, energy by "
                          f"{energy_residual:.2e}")
    ok = t_end is not None
    return ScheduledLaunch(
        status=LaunchStatus.OK if ok else LaunchStatus.NO_EXIT,
        message=message or ("the vehicle left the tube" if ok else "the vehicle stops before the stroke"),
        pressure_bar=float(pressure_bar), exit_speed_mps=float(y_end[SSTATE.v_mps] * run.scale[SSTATE.v_mps])
        if ok else None, exit_time_s=float(t_end) if ok else None, peak_overload_g=n_pk, peak_time_s=t_pk,
        mass_residual=mass_residual, energy_residual=energy_residual, time_s=ts, angle_deg=s[SSTATE.angle_deg],
        area_mm2=area, x_m=s[SSTATE.x_m], v_mps=s[SSTATE.v_mps], overload_g=n,
        release_time_s=None if t_release is None else float(t_release))
