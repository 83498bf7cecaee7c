"""One launch: adaptive CasADi integration (CVODES) ending exactly at the stroke.

Method
------
1. Integrate the time-scaled model over an output grid with a horizon guess
   (doubled until the travel crosses the stroke, or the vehicle falls back).
2. Locate the exit time by Newton's method on ``x(t) = L`` from the last
   sample before the crossing (``dx/dt = v``), each iterate one integrator call.
3. Keep the search's samples as the histories if at least N_SAMPLES/2 lie
   before the exit, else integrate again over a uniform grid on ``[0, t_exit]``.
4. Locate the true peak overload by safeguarded Newton on ``dn/dt = 0``
   around the largest sample (``dn/dt`` and ``d2n/dt2`` are exact CasADi
   expressions of the state).

CVODES runs Adams-Moulton with functional iteration at ``rtol = 1e-10`` and
``atol = 1e-12`` on states scaled to order one.
"""
import math
import re
import threading

import numpy as np

from tpk_opt.config.environment import PA_PER_BAR
from tpk_opt.config.params import Launcher
from tpk_opt.config.valve import check_open_area
from tpk_opt.core.errors import InputError, SolverError
from tpk_opt.core.interrupt import raise_if_received
from tpk_opt.core.status import LaunchStatus
from tpk_opt.model import events, holdback, stall
from tpk_opt.model.dynamics import (
    PARAM,
    STATE,
    finite_real,
    held,
    parameter_vector,
    released,
    validate_overrides,
)
from tpk_opt.model.integrators import TimedIntegrator
from tpk_opt.model.launch_model import launch_model
from tpk_opt.model.launch_result import LaunchResult, checked_result, histories_of

#: Number of output samples of a launch's time histories.
N_SAMPLES = 400
#: Integrator settings of every simulation (adaptive, tight).
_TOLERANCES = {"abstol": 1e-12, "reltol": 1e-10, "max_num_steps": 200000, "disable_internal_warnings": True}
#: Steps Adams may take between two samples of a launch's search before the launch is taken as stiff
#: and integrated by BDF from its start (the launchers of the tests' zoo take at most about 40; a stiff
#: one, a valve far larger than a small cylinder, took a few hundred to tens of thousands, 17 s a launch
#: where BDF takes 0.4 s).
ADAMS_MAX_STEPS_PER_SAMPLE = 500
#: Adams-Moulton with functional iteration over a whole integration, unbounded but by the tolerances'
#: step limit (the schedule's simulation and the sensitivities integrate a launch in one interval).
CVODES_OPTIONS = {**_TOLERANCES, "linear_multistep_method": "adams", "nonlinear_solver_iteration": "functional"}
#: CVODES settings of the adaptive launch by method, tried in order: Adams (non-stiff) with at most
#: :data:`ADAMS_MAX_STEPS_PER_SAMPLE` steps between two samples, then BDF with Newton iteration.
CVODES_METHODS = {
    "adams": {**CVODES_OPTIONS, "max_num_steps": ADAMS_MAX_STEPS_PER_SAMPLE},
    "bdf": {**_TOLERANCES, "linear_multistep_method": "bdf", "nonlinear_solver_iteration": "newton"},
}
#: Longest launch searched before a launch is declared ``no-exit`` [s].
MAX_LAUNCH_TIME_S = 60.0


_THREAD = threading.local()


def _integrators(launcher, method="adams", bounded=True):
    """The launch's CVODES integrators, built once per launcher, method and thread
    (a CasADi integrator's memory must not be shared by concurrent calls); ``bounded=False``: without
    the search's step limit between samples (an integration over a whole launch in one interval)."""
    cache = getattr(_THREAD, "integrators", None)
    if cache is None:
        cache = _THREAD.integrators = {}
    key = (launcher, method, bounded)
    if key not in cache:
        if len(cache) >= 16:
            cache.pop(next(iter(cache)))
        options = CVODES_METHODS[method] if bounded else {**CVODES_METHODS[method],
                                                           "max_num_steps": _TOLERANCES["max_num_steps"]}
        cache[key] = _build_integrators(launcher, options)
    return cache[key]


def _build_integrators(launcher, options):
    model = launch_model(launcher)
    grid = np.linspace(0.0, 1.0, N_SAMPLES + 1)[1:]
    return (TimedIntegrator(model, "launch_grid", grid, options),
            TimedIntegrator(model, "launch_step", [1.0], options))


def validate_operating_point(launcher, pressure_bar, area_mm2):
    """Check an outboard pressure [bar] and valve area [mm^2]; raise InputError.

    The pressure is the launcher's depth: at least the surface pressure (``sea.surface_pressure_bar``;
    below it is a depth above the sea) and below the cylinder charge. Any real number type is taken
    (``numpy.int64(6)`` too); a bool, a string or a non-finite value is not."""
    if not finite_real(pressure_bar) or pressure_bar <= 0:
        raise InputError(f"pressure_bar = {pressure_bar!r}: must be a finite number > 0")
    if pressure_bar < launcher.surface_pressure_bar:
        raise InputError(f"pressure_bar = {pressure_bar!r}: below the surface pressure sea.surface_pressure_bar = "
                         f"{launcher.surface_pressure_bar!r} (a depth above the sea)")
    if pressure_bar >= launcher.cylinder_pressure_bar:
        raise InputError(f"pressure_bar = {pressure_bar!r}: must be below the cylinder charge "
                         f"launcher.cylinder_pressure_bar = {launcher.cylinder_pressure_bar!r}")
    if not finite_real(area_mm2) or area_mm2 <= 0:
        raise InputError(f"area_mm2 = {area_mm2!r}: must be a finite number > 0")
    check_open_area(area_mm2, launcher.valve_area_max_mm2)


class _Launch:
    """Numerics of one launch (internal): scaled states, integrator calls."""

    def __init__(self, launcher, p, method="adams"):
        self.launcher, self.method = launcher, method
        self.model = launch_model(launcher)
        self.scale = np.array(self.model.scale)
        self.grid, self.step = _integrators(launcher, method)
        self.y0 = np.asarray(self.model.initial(list(p))).ravel() / self.scale
        self.before = None
        #: A launch followed past a stall (:func:`tpk_opt.model.stall.follow`), else ``None``.
        self.followed = None
        #: The parameters of the motion (the latch gone, :func:`released`) and the hold before it
        #: (:func:`tpk_opt.model.holdback.find_release`: times, scaled states, whether it let go).
        self.p, self.hold = list(p), None
        if p[PARAM.release_force_n] > 0.0 and holdback.holds(self, self.p):
            self.hold = holdback.find_release(self, self.p, MAX_LAUNCH_TIME_S, N_SAMPLES)
            self.held_p, self.release_force_n, self.p = held(self.p), self.p[PARAM.release_force_n], released(self.p)

    def start(self):
        """``(t, y)``: where the motion starts, at ignition or at the holdback's release."""
        return (0.0, self.y0) if self.hold is None else (float(self.hold[0][-1]), self.hold[1][:, -1])

    def advance(self, y, dt, p=None):
        """Scaled state after ``dt`` seconds from scaled state ``y`` (parameters ``p``, default the motion's)."""
        if dt == 0.0:
            return np.array(y)
        try:
            out = self.step(x0=y, p=(self.p if p is None else p) + [dt])["xf"]
        except RuntimeError as exc:
            raise SolverError(_cvodes_failure(exc)) from None
        return np.asarray(out).ravel()

    def samples(self, y, horizon, p=None):
        """Scaled states at ``N_SAMPLES`` uniform times over ``(0, horizon]`` (parameters ``p``,
        default the motion's)."""
        try:
            out = self.grid(x0=y, p=(self.p if p is None else p) + [horizon])["xf"]
        except RuntimeError as exc:
            raise SolverError(_cvodes_failure(exc)) from None
        return np.asarray(out)

    def out(self, y, name):
        return float(self.model.outputs(y * self.scale, self.p)[self.model.output_index(name)])

    def horizon_guess(self):
        """Time to the stroke under the full initial pressure difference, x5 [s]."""
        return 5.0 * natural_launch_time_s(self.launcher, self.p[PARAM.pressure_out_pa], self.p[PARAM.vehicle_mass_kg])

    def find_exit(self):
        """``(t_exit, y_exit)`` at travel = stroke, or ``(None, (t_stop, y))``.

        Keeps the samples before the exit (``self.before``: times and scaled
        states) for the histories.
        """
        t0, y = self.start()
        found = events.search(self, y, t0, self.horizon_guess(), self.p, stall.forward_events(self), N_SAMPLES,
                              MAX_LAUNCH_TIME_S)
        if "exit" in found.names:  # at the same sample as a stall too: the vehicle is out first
            self.before = (np.concatenate(found.times), np.hstack(found.states))
            return self._newton_exit(found.before, found.t_before, found.dt)
        if found.names:  # a stall: followed to the end
            t_all = np.concatenate([[t0], *found.times])
            y_all = np.hstack([y[:, None], *found.states])
            self.followed = stall.follow(self, found.t_before, found.before, found.dt, (t_all, y_all),
                                         MAX_LAUNCH_TIME_S, N_SAMPLES)
            end = self.followed.exit
            return (None, (t_all[-1], y_all[:, -1])) if end is None else end
        return None, (found.t_before, found.before)

    def _newton_exit(self, y_prev, t_prev, dt):
        x_l, s, x, v = self.launcher.stroke_m, self.scale, STATE.x_m, STATE.v_mps
        x0, v0 = y_prev[x] * s[x], y_prev[v] * s[v]
        delta = min(max((x_l - x0) / max(v0, 1e-12), 0.0), dt)
        for _ in range(50):
            y = self.advance(y_prev, delta)
            step = (y[x] * s[x] - x_l) / (y[v] * s[v])
            delta = min(max(delta - step, 0.0), 2.0 * dt)
            if abs(step) <= 1e-14 * (t_prev + delta) + 1e-300:
                y = self.advance(y_prev, delta)
                return t_prev + delta, y
        raise SolverError("exit-time Newton iteration did not converge")

    def refine_peak(self, ts, ys, n, p=None):
        """True maximum ``(t, y, n)`` of the overload near the largest sample (the first sample, the
        start of the motion, where the overload falls from it, as after a holdback's release), with the
        parameters ``p`` (default the motion's)."""
        p = self.p if p is None else p
        k = int(np.argmax(n))
        i_rate = self.model.output_index("overload_rate_g_s")
        i_curv = self.model.output_index("overload_curvature_g_s2")
        rising_start = k == 0 and len(n) > 1 and float(self.model.outputs(ys[:, 0] * self.scale, p)[i_rate]) > 0
        if k == len(n) - 1 or (k == 0 and not rising_start):
            return ts[k], ys[:, k], float(n[k])
        first = max(k - 1, 0)  # the bracket: the samples either side of the largest
        lo, hi = 0.0, ts[k + 1] - ts[first]
        y_lo = ys[:, first]
        delta = 0.5 * hi if k == 0 else ts[k] - ts[first]
        for _ in range(60):
            y = self.advance(y_lo, delta, p)
            out = self.model.outputs(y * self.scale, p)
            rate, curv = float(out[i_rate]), float(out[i_curv])
            if rate > 0:
                lo = delta
            else:
                hi = delta
            step = rate / curv if curv < 0 else math.inf
            new = delta - step
            if not lo < new < hi:
                new = 0.5 * (lo + hi)
            converged = abs(new - delta) <= 1e-13 * ts[-1]
            delta = new
            if converged or hi - lo <= 1e-13 * ts[-1]:
                break
        y = self.advance(y_lo, delta, p)
        n_star = float(self.model.outputs(y * self.scale, p)[self.model.output_index("overload_g")])
        if n_star < n[k]:  # cannot happen for a smooth hump; keep the honest sample
            return ts[k], ys[:, k], float(n[k])
        return ts[first] + delta, y, n_star


def simulate(launcher: Launcher, pressure_bar: float, area_mm2: float | None = None,
             **parameters: float) -> LaunchResult:
    """Simulate one launch.

    Parameters
    ----------
    launcher : Launcher
        The launcher configuration.
    pressure_bar : float
        Outboard (absolute) pressure [bar].
    area_mm2 : float, optional
        Valve flow area [mm^2]; default fully open (``launcher.valve_area_max_mm2``).
    **parameters
        Overrides of other model parameters by the names of
        :data:`tpk_opt.model.dynamics.PARAMETERS` (SI), e.g. ``air_temperature_k=278.15``.

    Returns
    -------
    LaunchResult

    Raises
    ------
    InputError
        Bad pressure or area (the message names it).
    SolverError
        The integrator failed.
    """
    if area_mm2 is None:
        area_mm2 = launcher.valve_area_max_mm2
    validate_operating_point(launcher, pressure_bar, area_mm2)
    p = parameter_vector(launcher, pressure_bar * PA_PER_BAR, area_mm2 * 1e-6, **parameters)
    validate_overrides(launcher, parameters, rules=False)
    failures = []
    for method in CVODES_METHODS:
        try:
            return _simulate(_Launch(launcher, p, method), float(pressure_bar), float(area_mm2))
        except SolverError as exc:
            failures.append(f"{method}: {exc}")
    volume, name = min((launcher.cylinder_volume_m3, "a cylinder"), (launcher.chamber_volume_m3, "a chamber"))
    raise SolverError(f"CVODES could not integrate the launch at {pressure_bar:g} bar, {area_mm2:g} mm2 "
                      f"({'; '.join(failures)}); a valve of {area_mm2:.3g} mm2 between {name} of "
                      f"{volume * 1e3:.3g} L and the other volume is what makes a launch stiff")


def _cvodes_failure(exc):
    """One line from a CasADi integrator error: CVODES's return code where it has one. A signal that
    arrived meanwhile is raised instead (CasADi reports an integration it interrupted as a failed one:
    :mod:`tpk_opt.core.interrupt`)."""
    raise_if_received()
    code = re.search(r'CVode returned "(\w+)"', str(exc))
    return code.group(1) if code else (str(exc).strip().splitlines() or ["failed"])[-1][:200]


def natural_launch_time_s(launcher, pressure_out_pa, vehicle_mass_kg=None):
    """A launch's natural time scale [s]: the time to the stroke under the full initial pressure
    difference (the charge shared with the chamber, less the outboard pressure ``pressure_out_pa``
    [Pa], at least 1 kPa) held constant, ``sqrt(2 L / a0)``; ``vehicle_mass_kg`` [kg] defaults to
    the launcher's."""
    la = launcher
    dp = la.cylinder_pressure_pa * la.cylinder_volume_m3 / (la.cylinder_volume_m3 + la.chamber_volume_m3) - (
        pressure_out_pa)
    mass = la.vehicle_mass_kg if vehicle_mass_kg is None else vehicle_mass_kg
    return math.sqrt(2.0 * la.stroke_m / (max(dp, 1e3) * la.piston_area_m2 / mass))


def _simulate(run, pressure_bar, area_mm2):
    launcher = run.launcher
    if run.hold is not None and not run.hold[2]:
        return _never_let_go(run, pressure_bar, area_mm2)
    t_start, y_start = run.start()
    t_end, y_end = run.find_exit()
    if run.followed is not None:
        return stall.followed_result(run, pressure_bar, area_mm2)
    if t_end is None:
        t_end, y_end = y_end
        status, message = LaunchStatus.NO_EXIT, (f"the vehicle stops before the stroke "
                                      f"({y_end[STATE.x_m] * run.scale[STATE.x_m]:.4g} m of "
                                      f"{launcher.stroke_m:.4g} m)")
    else:
        status, message = LaunchStatus.OK, "the vehicle left the tube"
    if status == LaunchStatus.OK and run.before[0].size >= N_SAMPLES // 2:
        t_before, y_before = run.before  # the search resolved the launch: reuse its samples
        ys = np.column_stack([y_start, y_before, y_end])
        ts = np.concatenate([[t_start], t_before, [t_end]])
    else:
        ys = np.column_stack([y_start, run.samples(y_start, t_end - t_start)])
        if status == LaunchStatus.OK:
            ys[:, -1] = y_end
        ts = np.linspace(t_start, t_end, N_SAMPLES + 1)
    hist = histories_of(run, ts, ys)
    t_pk, y_pk, n_pk = run.refine_peak(ts, ys, hist["overload_g"])
    if run.hold is not None:  # the hold's samples first, its last (the release) held
        hold = histories_of(run, run.hold[0], run.hold[1], run.held_p)
        hist = {name: np.concatenate([hold[name], hist[name]]) for name in hist}
    exited = status == LaunchStatus.OK
    exit_speed = float(y_end[STATE.v_mps] * run.scale[STATE.v_mps]) if exited else None
    travel = 1.0 if exited else min(float(np.max(hist["x_m"])) / launcher.stroke_m, math.nextafter(1.0, 0.0))
    return checked_result(run, hist, status=status, message=message, pressure_bar=pressure_bar, area_mm2=area_mm2,
                   exit_speed_mps=exit_speed, exit_time_s=float(t_end) if exited else None,
                   peak_overload_g=n_pk, peak_time_s=float(t_pk),
                   peak_pressure_bar=run.out(y_pk, "p2_pa") / PA_PER_BAR, integrator=run.method, travel_ratio=travel,
                   release_time_s=None if run.hold is None else t_start)


def _never_let_go(run, pressure_bar, area_mm2):
    """The launch of a holdback that never lets the vehicle go (a ``no-exit`` at rest on its stops)."""
    times, states, _ = run.hold
    hist = histories_of(run, times, states, run.held_p)
    force = float(np.max(holdback.margins(run, states, run.p)))  # released: the margin is the net force itself
    message = (f"the holdback never lets go: the net pressure force reaches {force:.4g} N of the release force "
               f"{run.release_force_n:.4g} N (launcher.release_force_n)")
    return checked_result(run, hist, status=LaunchStatus.NO_EXIT, message=message, pressure_bar=pressure_bar,
                   area_mm2=area_mm2, exit_speed_mps=None, exit_time_s=None,
                   peak_overload_g=float(np.max(hist["overload_g"])), peak_time_s=0.0,
                   peak_pressure_bar=float(hist["p2_bar"][0]), integrator=run.method, travel_ratio=0.0,
                   release_time_s=None)
