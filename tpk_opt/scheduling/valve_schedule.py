"""In-launch valve schedules: what a valve that moves during the launch buys, and at what rate.

:func:`schedule` solves the optimal-control problem of :mod:`tpk_opt.scheduling.ocp`
at one depth (the ball angle a trajectory over the launch, its rate limited)
and re-simulates the answer with the adaptive integrator
(:func:`tpk_opt.model.schedule_sim.simulate_schedule`): the schedule is ``ok`` only
when both agree within :data:`AGREE_SPEED_MPS` and :data:`AGREE_OVERLOAD_G`.
Beside it stand the fixed setting's peak (the valve set before the launch,
as in a table) and the constant-acceleration bound ``v^2 / (2 L g)``, which no
schedule can beat. :func:`rate_tradeoff` gives the peak overload against the
actuator's rate (one problem, solved rate after rate).

A launcher with a holdback (``release_force_n`` > 0) is scheduled over its hold and its motion
(:mod:`tpk_opt.scheduling.ocp`; the re-simulation integrates the hold too); the result carries the
release time of both. Where the latch never lets the vehicle go, even with the valve fully open
from ignition (the chamber filling fastest), the schedule is ``infeasible`` with the adaptive
simulation's reason, and no problem is solved; so is a limit below the overload of the release
itself, ``(R - F_f) / (m g)`` (:func:`~tpk_opt.model.schedule_model.release_overload_g`: the net force
as the latch lets go is ``R`` whatever the valve does).
"""
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from tpk_opt.config.environment import PA_PER_BAR, pressure_to_depth_m
from tpk_opt.config.params import Launcher
from tpk_opt.core.errors import InputError
from tpk_opt.core.nlp import IPOPT_OK
from tpk_opt.core.status import SPEED_TOLERANCE_MPS, ScheduleStatus
from tpk_opt.designpath.discretisation import T_REF_S
from tpk_opt.model.dynamics import parameter_vector
from tpk_opt.model.schedule_model import SSTATE, constant_acceleration_bound_g, release_overload_g
from tpk_opt.model.schedule_sim import simulate_schedule
from tpk_opt.model.simulate import simulate, validate_operating_point
from tpk_opt.optimiser.optimize import optimize
from tpk_opt.scheduling.ocp import MAX_ANGLE_FRACTION, SEGMENTS, ScheduleProblem

#: The optimiser and the adaptive re-simulation must agree within these [m/s], [g].
AGREE_SPEED_MPS, AGREE_OVERLOAD_G = 0.01, 0.1
#: The largest actuator rate accepted [deg/s] (the ball's whole travel in 0.1 ms).
MAX_RATE_DEG_S = 1e6
#: IPOPT's status of a result where no problem was solved (:attr:`ScheduleResult.screened`).
NOT_SOLVED = "not solved"
#: CSV columns of a schedule.
SCHEDULE_COLUMNS = ("time_s", "angle_deg", "area_mm2", "motor_steps")


@dataclass
class ScheduleResult:
    """A valve schedule at one depth and actuator rate.

    Attributes
    ----------
    status : ScheduleStatus
        ``"ok"`` (solved, re-simulated within the agreement), ``"speed-limited"`` (with a limit:
        the target is out of reach under it; the schedule comes closest), ``"unverified"`` (the
        re-simulation disagrees: ``message`` says by how much), ``"infeasible"`` (no schedule leaves the
        tube within the rate and limit) or ``"solver-failed"``.
    message : str
    pressure_bar, depth_m, max_rate_deg_s : float
    max_overload_g : float or None
        The limit of a limited problem (``None``: the peak was minimised).
    time_s, angle_deg, area_mm2, motor_steps : ndarray
        The schedule's nodes (the angle linear in time between them).
    exit_speed_mps, peak_overload_g : float
        The optimiser's figures; ``resim_exit_speed_mps``, ``resim_peak_overload_g`` the adaptive
        re-simulation's.
    fixed_peak_overload_g, fixed_angle_deg : float
        The fixed setting at this depth (adaptive figure) and its angle.
    bound_overload_g : float
        ``v_t^2 / (2 L g)``: the constant-acceleration bound.
    ipopt_status : str
    iterations : int
    launch : ScheduledLaunch
        The re-simulation (histories).
    release_time_s, resim_release_time_s : float or None
        With a holdback: when the latch lets go [s], the optimiser's and the re-simulation's (``None``
        without one, or where there is no schedule or the re-simulated latch never lets go).
    holdback : bool
        The launcher has a holdback (then :meth:`to_dict` gives the release times).
    let_go : bool
        False where the holdback never lets the vehicle go at this depth, whatever the valve does
        (``infeasible``; no problem was solved, ``message`` says why).
    """

    status: ScheduleStatus
    message: str
    pressure_bar: float
    depth_m: float
    max_rate_deg_s: float
    max_overload_g: float | None
    time_s: np.ndarray
    angle_deg: np.ndarray
    area_mm2: np.ndarray
    motor_steps: np.ndarray
    exit_speed_mps: float
    peak_overload_g: float
    resim_exit_speed_mps: float | None
    resim_peak_overload_g: float | None
    fixed_peak_overload_g: float
    fixed_angle_deg: float
    bound_overload_g: float
    ipopt_status: str
    iterations: int
    launch: object = field(default=None, repr=False)
    release_time_s: float | None = None
    resim_release_time_s: float | None = None
    holdback: bool = False
    let_go: bool = True

    @property
    def success(self) -> bool:
        """True for ``ok`` (and ``speed-limited``, an honest answer of a limited problem)."""
        return self.status in (ScheduleStatus.OK, ScheduleStatus.SPEED_LIMITED)

    @property
    def screened(self) -> bool:
        """True where the depth was ruled out before any problem was solved (the latch never lets go,
        or the limit is below the release's own overload): ``message`` says why, in one line."""
        return self.ipopt_status == NOT_SOLVED

    @property
    def largest_rate_deg_s(self) -> float:
        """The largest rate the schedule uses [deg/s]."""
        return float(np.max(np.abs(np.diff(self.angle_deg) / np.diff(self.time_s))))

    @property
    def solved(self) -> bool:
        """True when IPOPT returned a schedule (every status but ``infeasible`` and ``solver-failed``):
        only then do the optimiser's figures and the schedule mean anything."""
        return self.status not in (ScheduleStatus.INFEASIBLE, ScheduleStatus.SOLVER_FAILED)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready: the figures and the schedule as lists (``None`` where IPOPT found none:
        :attr:`solved`)."""
        out = {k: getattr(self, k) for k in (
            "status", "message", "pressure_bar", "depth_m", "max_rate_deg_s", "max_overload_g", "exit_speed_mps",
            "peak_overload_g", "resim_exit_speed_mps", "resim_peak_overload_g", "fixed_peak_overload_g",
            "fixed_angle_deg", "bound_overload_g", "ipopt_status", "iterations")}
        out.update(success=self.success, largest_rate_deg_s=self.largest_rate_deg_s if self.time_s.size > 1 else None,
                   schedule={c: [float(v) for v in getattr(self, c)] for c in SCHEDULE_COLUMNS})
        out["schedule"]["motor_steps"] = [int(v) for v in self.motor_steps]
        if not self.solved:  # IPOPT's last iterate is no schedule: no figures to quote
            out.update(exit_speed_mps=None, peak_overload_g=None, schedule=None, largest_rate_deg_s=None)
        if self.holdback:
            out.update(release_time_s=self.release_time_s if self.solved else None,
                       resim_release_time_s=self.resim_release_time_s)
        return out

    def to_csv(self) -> str:
        """The schedule as CSV text (:data:`SCHEDULE_COLUMNS`)."""
        lines = [",".join(SCHEDULE_COLUMNS)]
        lines += [f"{t:.9g},{a:.9g},{s:.9g},{int(k)}" for t, a, s, k in
                  zip(self.time_s, self.angle_deg, self.area_mm2, self.motor_steps)]
        return "\n".join(lines) + "\n"


def _positive(value, name, unit):
    """A finite number > 0, else an :class:`InputError` naming ``name``."""
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value <= 0:
        raise InputError(f"{name} = {value!r}: must be a finite number > 0 [{unit}]")
    return float(value)


class _Solver:
    """One depth's problem, its fixed setting and starts (shared by every rate of a trade-off)."""

    def __init__(self, launcher, pressure_bar, max_overload_g, segments):
        validate_operating_point(launcher, pressure_bar, launcher.valve_area_max_mm2)
        if max_overload_g is not None:
            _positive(max_overload_g, "max_overload_g", "g")
        self.launcher, self.pressure_bar, self.limit = launcher, float(pressure_bar), max_overload_g
        fixed = optimize(launcher, pressure_bar, max_overload_g=max_overload_g)
        closing = launcher.valve.closing_angle_deg
        self.fixed_angle = float(min(launcher.angle_at_area_deg(fixed.optimal_area_mm2), closing * MAX_ANGLE_FRACTION))
        self.fixed_peak = float(fixed.launch.peak_overload_g) if fixed.launch is not None else math.nan
        self.last, self.never, self.below_release = None, None, None
        released = fixed.launch is not None and fixed.launch.release_time_s is not None
        if launcher.release_force_n > 0.0 and not released:
            wide = simulate(launcher, pressure_bar)  # the valve fully open: the chamber fills fastest
            if wide.release_time_s is None:  # the latch never lets go: there is no schedule to look for
                self.never = wide.message
                return
        released_g = release_overload_g(launcher.release_force_n, launcher.friction_force_n, launcher.vehicle_mass_kg)
        if max_overload_g is not None and max_overload_g < released_g:  # the release alone exceeds the limit
            self.below_release = (f"the holdback lets the vehicle go at {released_g:.4g} g, over the limit of "
                                  f"{max_overload_g:g} g whatever the valve does ((R - F_f) / (m g), "
                                  f"launcher.release_force_n = {launcher.release_force_n:g} N)")
            return
        p = parameter_vector(launcher, pressure_bar * PA_PER_BAR, 0.0)
        self.problem = ScheduleProblem(launcher, p, launcher.target_speed_mps, launcher.stroke_m, max_overload_g,
                                       segments)
        if self.problem.hold and released and fixed.launch.exit_time_s is not None:  # the motion's time
            tau = (fixed.launch.exit_time_s - fixed.launch.release_time_s) / T_REF_S
        else:
            tau = (fixed.nlp_exit_time_s or 0.1) / T_REF_S
        self.fixed_start = self.problem.start(self.fixed_angle, tau)

    def solve(self, rate):
        """The best of the solves from the last rate's answer and from the fixed setting."""
        best = None
        for x0 in [x for x in (self.last, self.fixed_start) if x is not None]:
            x, status, iters, states, n_pts = self.problem.solve(rate, x0)
            miss = abs(states[SSTATE.v_mps, -1] - self.launcher.target_speed_mps)
            value = float(n_pts.max()) if self.limit is None else miss
            if best is None or (status in IPOPT_OK, -value) > (best[1] in IPOPT_OK, -best[-1]):
                best = (x, status, iters, states, n_pts, value)
        if best[1] in IPOPT_OK:
            self.last = best[0]
        return best[:5]

    def starts(self):
        """The starts of a solve: the last rate's answer (if any) and the fixed setting."""
        return [x for x in (self.last, self.fixed_start) if x is not None]

    def verified(self, rate):
        """The result of a limited problem (two barriers: ocp.LIMITED_MU_INIT), each answer re-simulated
        and the best kept by :func:`_rank`. With a holdback every start with both barriers (the default
        barrier's answers with one were all spurious stalls); without one the default barrier's result
        as without the second (:meth:`solve`), and only where it is not ``ok`` the second barrier from
        the same starts, its best kept if better (so a schedule that was ``ok`` with one barrier is
        unchanged, and the warm start of the next rate stays the default barrier's)."""
        starts = self.starts()
        if self.problem.hold:
            return self._best(rate, starts, range(len(self.problem.solvers)), None, True)
        first = _result(self, rate, *self.solve(rate))
        if first.status == ScheduleStatus.OK:
            return first
        return self._best(rate, starts, range(1, len(self.problem.solvers)), (_rank(self, first), None, first), False)

    def _best(self, rate, starts, barriers, best, warm):
        """The best re-simulated result of every start with every one of ``barriers`` beside ``best``
        (``(rank, x, result)`` or ``None``); ``warm``: its answer is the next rate's start."""
        for x0 in starts:
            for barrier in barriers:
                x, *rest = self.problem.solve(rate, x0, barrier)
                r = _result(self, rate, x, *rest)
                key = _rank(self, r)
                if best is None or key > best[0]:
                    best = (key, x, r)
        if warm and best[2].ipopt_status in IPOPT_OK:
            self.last = best[1]
        return best[2]


#: The order of a limited problem's results (:func:`_rank`), the best last.
_RANKS = {ScheduleStatus.OK: 3, ScheduleStatus.SPEED_LIMITED: 2, ScheduleStatus.UNVERIFIED: 1}


def _rank(solver, r):
    """A limited result's rank: by its status (``ok``, ``speed-limited``, then ``unverified``), then by the
    speed miss (an unverified schedule's the optimiser's)."""
    return _RANKS.get(r.status, 0), -abs(r.exit_speed_mps - solver.launcher.target_speed_mps)


def schedule(launcher: Launcher, pressure_bar: float, max_rate_deg_s: float, max_overload_g: float | None = None,
             segments: int = SEGMENTS) -> ScheduleResult:
    """The valve schedule with the lowest peak overload (or, under a limit, the closest to the target).

    Parameters
    ----------
    launcher : Launcher
    pressure_bar : float
        Outboard pressure [bar].
    max_rate_deg_s : float
        The actuator's largest ball rotation rate [deg/s].
    max_overload_g : float, optional
        A limit [g]: then the schedule comes as close to the target speed as it allows.
    segments : int
        Linear pieces of the schedule over the launch.

    Returns
    -------
    ScheduleResult
    """
    rate = _positive(max_rate_deg_s, "max_rate_deg_s", "deg/s")
    if rate > MAX_RATE_DEG_S:
        raise InputError(f"max_rate_deg_s = {rate!r}: beyond any actuator (at most {MAX_RATE_DEG_S:g} deg/s)")
    return rate_tradeoff(launcher, pressure_bar, [rate], max_overload_g, segments=segments)[0]


def rate_tradeoff(launcher: Launcher, pressure_bar: float, rates_deg_s: Sequence[float],
                  max_overload_g: float | None = None, progress: Callable[[str], None] | None = None,
                  segments: int = SEGMENTS) -> list[ScheduleResult]:
    """:func:`schedule` at each of several actuator rates [deg/s] (one problem, warm-started rate by
    rate in increasing order; results in the order given)."""
    rates = [_positive(r, "rates_deg_s", "deg/s") for r in (rates_deg_s or [])]
    if any(r > MAX_RATE_DEG_S for r in rates):
        raise InputError(f"rates_deg_s: {max(rates):g} deg/s is beyond any actuator (at most {MAX_RATE_DEG_S:g})")
    if not rates:
        raise InputError("rates_deg_s: no rate given")
    if not isinstance(segments, int) or isinstance(segments, bool) or not 2 <= segments <= 200:
        raise InputError(f"segments = {segments!r}: must be a whole number in 2 ... 200")
    solver = _Solver(launcher, pressure_bar, max_overload_g, segments)
    out = {}
    for i, rate in enumerate(sorted(set(rates)), 1):
        if solver.never or solver.below_release:
            out[rate] = _never(solver, rate)
        elif len(solver.problem.solvers) > 1:
            out[rate] = solver.verified(rate)
        else:
            out[rate] = _result(solver, rate, *solver.solve(rate))
        if progress:
            progress(f"schedule: {i}/{len(set(rates))} rates")
    return [out[r] for r in rates]


def rate_limited(angles_deg, times_s, rate_deg_s):
    """The angles with every step clipped to the rate limit, node by node (IPOPT meets the limit to
    its tolerance, about 1e-7 deg; the schedule delivered meets it exactly) [deg]."""
    out = np.array(angles_deg, float)
    reach = np.diff(times_s) * rate_deg_s * (1.0 - 1e-12)
    for k in range(len(out) - 1):
        out[k + 1] = out[k] + np.clip(out[k + 1] - out[k], -reach[k], reach[k])
    return out


def _common(solver, rate):
    """The figures of a result that describe its depth and rate."""
    la = solver.launcher
    return dict(pressure_bar=solver.pressure_bar, depth_m=float(pressure_to_depth_m(solver.pressure_bar, *la.sea)),
                max_rate_deg_s=rate, max_overload_g=solver.limit, fixed_peak_overload_g=solver.fixed_peak,
                fixed_angle_deg=solver.fixed_angle,
                bound_overload_g=constant_acceleration_bound_g(la.target_speed_mps, la.stroke_m),
                holdback=la.release_force_n > 0.0)


def _never(solver, rate):
    """The result where the holdback never lets go, or lets go over the limit, whatever the valve does
    (no problem solved)."""
    empty = np.zeros(0)
    return ScheduleResult(ScheduleStatus.INFEASIBLE, f"no schedule: {solver.never or solver.below_release}",
                          time_s=empty, angle_deg=empty, area_mm2=empty, motor_steps=np.zeros(0, int),
                          exit_speed_mps=math.nan, peak_overload_g=math.nan, resim_exit_speed_mps=None,
                          resim_peak_overload_g=None, ipopt_status=NOT_SOLVED, iterations=0,
                          let_go=solver.never is None, **_common(solver, rate))


def _result(solver, rate, x, status, iterations, states, n_pts):
    la, prob = solver.launcher, solver.problem
    time_s, angles = prob.schedule(x)
    angles = rate_limited(np.clip(angles, 0.0, prob.closing * MAX_ANGLE_FRACTION), time_s, rate)
    area = np.asarray(la.area_at_angle_mm2(angles), float)
    steps = np.rint(la.steps_at_angle(angles)).astype(int)
    speed, peak = float(states[SSTATE.v_mps, -1]), float(n_pts.max())
    common = dict(time_s=time_s, angle_deg=angles, area_mm2=area, motor_steps=steps, exit_speed_mps=speed,
                  peak_overload_g=peak, ipopt_status=status, iterations=iterations,
                  release_time_s=prob.release_time_s(x), **_common(solver, rate))
    if status == "Infeasible_Problem_Detected":
        limit = "" if solver.limit is None else f" under {solver.limit:g} g"
        message = f"no schedule within {rate:g} deg/s gets the vehicle out of the tube{limit} (IPOPT: {status})"
        return ScheduleResult(ScheduleStatus.INFEASIBLE, message, resim_exit_speed_mps=None, resim_peak_overload_g=None,
                              **common)
    if status not in IPOPT_OK:
        return ScheduleResult(ScheduleStatus.SOLVER_FAILED, f"IPOPT: {status}", resim_exit_speed_mps=None,
                              resim_peak_overload_g=None, **common)
    launch = simulate_schedule(la, solver.pressure_bar, time_s, angles)
    if not launch.success:
        return ScheduleResult(ScheduleStatus.UNVERIFIED,
                              f"the re-simulated vehicle does not leave the tube ({launch.message})",
                              resim_exit_speed_mps=None, resim_peak_overload_g=launch.peak_overload_g,
                              launch=launch, resim_release_time_s=launch.release_time_s, **common)
    dv, dn = launch.exit_speed_mps - speed, launch.peak_overload_g - peak
    if abs(dv) > AGREE_SPEED_MPS or abs(dn) > AGREE_OVERLOAD_G:
        status_, message = ScheduleStatus.UNVERIFIED, f"the re-simulation differs by {dv:+.4f} m/s and {dn:+.3f} g"
    elif solver.limit is not None and abs(speed - la.target_speed_mps) > SPEED_TOLERANCE_MPS:
        status_ = ScheduleStatus.SPEED_LIMITED
        message = (f"under {solver.limit:g} g the schedule reaches {speed:.4f} m/s "
                   f"({speed - la.target_speed_mps:+.4f} m/s from the target)")
    else:
        status_, message = ScheduleStatus.OK, (f"peak {peak:.3f} g (fixed setting {solver.fixed_peak:.3f} g, bound "
                                  f"{common['bound_overload_g']:.3f} g) at {speed:.4f} m/s; re-simulated "
                                  f"{dv:+.1e} m/s, {dn:+.1e} g")
    if prob.hold:
        t_r = common["release_time_s"]
        message += f"; the latch lets go at {t_r * 1e3:.3f} ms (re-simulated {launch.release_time_s - t_r:+.1e} s)"
    return ScheduleResult(status_, message, resim_exit_speed_mps=launch.exit_speed_mps,
                          resim_peak_overload_g=launch.peak_overload_g, launch=launch,
                          resim_release_time_s=launch.release_time_s, **common)
