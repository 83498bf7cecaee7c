"""One launch under a valve schedule, by the adaptive integrator: the reference for the optimiser.

A schedule is the ball angle at node times, linear in time between them (the
rate constant on each segment) and held after the last node. The launch of
:mod:`tpk_opt.model.schedule_model` is integrated segment by segment with CVODES
(Adams, ``rtol`` 1e-10, on states scaled to order one), sampled densely on
every segment; the exit time is found by Newton's method on ``x(t) = L`` and
the peak overload by Newton's method on ``dn/dt = 0`` inside the segment of
the largest sample (a peak at a node, where the rate jumps, is that node's
sample). Mass and energy are checked as in :func:`tpk_opt.model.simulate.simulate`.
"""
import functools
import math
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from tpk_opt.config.environment import PA_PER_BAR
from tpk_opt.core.errors import InputError, SolverError
from tpk_opt.core.interrupt import raise_if_received
from tpk_opt.core.status import LaunchStatus
from tpk_opt.model.dynamics import PARAMETERS, parameter_vector
from tpk_opt.model.schedule_model import OUTPUTS, SSTATE, scheduled_model
from tpk_opt.model.simulate import CVODES_OPTIONS, MAX_LAUNCH_TIME_S, MAX_RESIDUAL, drift_residuals

#: Samples per schedule segment.
SAMPLES_PER_SEGMENT = 40
#: A launch whose vehicle moves back into the tube faster than this has failed [m/s] (a schedule
#: may bring the vehicle to rest for a moment: the optimiser's constraint v >= 0 holds to ~1e-7).
BACK_TOL_MPS = 1e-6


@dataclass
class ScheduledLaunch:
    """One launch under a valve schedule (figures [m/s, s, g] and histories)."""

    status: str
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

    @property
    def success(self):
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
    """The numerics of one scheduled launch (internal)."""

    def __init__(self, launcher, p):
        self.launcher, self.p = launcher, list(p)
        self.model = scheduled_model(launcher.geometry, launcher.valve)
        self.scale = np.array(self.model.scale(launcher.cylinder_pressure_pa, launcher.air_temperature_k,
                                               launcher.stroke_m))
        self.grid, self.step = _integrators(launcher.geometry, launcher.valve)

    def _call(self, integrator, y, rate, h):
        try:
            return np.asarray(integrator(x0=y, p=self.p + [rate, h] + list(self.scale))["xf"])
        except RuntimeError as exc:
            raise_if_received()  # an interrupted integration is the signal, not a failure
            raise SolverError(f"CVODES failed on a scheduled launch: {str(exc).splitlines()[-1][:200]}") from None

    def samples(self, y, rate, h):
        return self._call(self.grid, y, rate, h)

    def advance(self, y, rate, h):
        return y if h == 0.0 else self._call(self.step, y, rate, h).ravel()

    def outputs(self, ys, rate):
        s = ys * self.scale[:, None]
        out = self.model.outputs.map(s.shape[1])(s, self.p, rate)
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


def simulate_schedule(launcher, pressure_bar, times_s, angles_deg, **parameters) -> ScheduledLaunch:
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
    segments = [(float(t0), float(t1 - t0), float((a1 - a0) / (t1 - t0)))
                for t0, t1, a0, a1 in zip(times[:-1], times[1:], angles[:-1], angles[1:])]
    t_ts, t_ys, t_rates = [np.array([0.0])], [y[:, None]], [np.array([segments[0][2]])]
    t_end, y_end, k, horizon = None, None, 0, times[-1]
    while t_end is None:
        t0, h, rate = segments[k] if k < len(segments) else (t_ts[-1][-1], horizon, 0.0)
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
        y, k = ys[:, -1], k + 1
        if k > len(segments):
            horizon *= 2.0
    ts, ys, rates = np.concatenate(t_ts), np.hstack(t_ys), np.concatenate(t_rates)
    return _result(run, launcher, pressure_bar, ts, ys, rates, t_end, y_end)


def _result(run, launcher, pressure_bar, ts, ys, rates, t_end, y_end):
    n = np.empty(ts.size)
    energy = np.empty(ts.size)
    area = np.empty(ts.size)
    for r in np.unique(rates):
        mask = rates == r
        out = run.outputs(ys[:, mask], float(r))
        n[mask], energy[mask], area[mask] = out["overload_g"], out["energy_j"], out["area_mm2"]
    k = int(np.argmax(n))
    t_pk, n_pk = float(ts[k]), float(n[k])
    if 0 < k < ts.size - 1 and rates[k - 1] == rates[k] == rates[k + 1]:  # an interior maximum of a segment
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
        message="the vehicle left the tube" if ok else "the vehicle stops before the stroke",
        pressure_bar=float(pressure_bar), exit_speed_mps=float(y_end[SSTATE.v_mps] * run.scale[SSTATE.v_mps])
        if ok else None, exit_time_s=float(t_end) if ok else None, peak_overload_g=n_pk, peak_time_s=t_pk,
        mass_residual=mass_residual, energy_residual=energy_residual, time_s=ts, angle_deg=s[SSTATE.angle_deg],
        area_mm2=area, x_m=s[SSTATE.x_m], v_mps=s[SSTATE.v_mps], overload_g=n)
