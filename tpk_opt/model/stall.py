"""A launch followed past a stall: the vehicle pushed back, at rest in the tube, back on its stops.

A slow, deep launch can stall: the chamber's pressure falls behind the outboard pressure and the
vehicle comes to rest before the muzzle. That is not the end of the launch. The valve still fills
the chamber, and the sea pushes the vehicle back, compressing the chamber's gas, so the vehicle can
turn round and leave after all (the default launcher fully open at 430 m: it stalls at 0.964 m,
slides back, and leaves at about 2.85 m/s after about 0.47 s). With the net pressure force on the
piston ``D = (P2 - P_out) F_p`` [N] and the Coulomb friction ``F_f`` (the holdback's latch, if
any, gone since its release), the vehicle is in one of three phases, each a smooth right-hand side
integrated on its own (:mod:`tpk_opt.model.events` places the switches exactly):

* **forward** (``v > 0``, or on its stops waiting for ``D > F_f``): ``m a = D - F_f``, the motion
  of :func:`tpk_opt.model.dynamics.acceleration`;
* **back** (``v < 0``): ``m a = D + F_f`` (the friction turned round; the model's parameters with
  the friction's sign reversed, its work still dissipated);
* **stuck** (at rest in the tube, ``-F_f <= D <= F_f``): ``a = 0`` while the chamber fills (the
  vehicle's mass taken infinite in the integration: nothing moves it).

At a stall (the speed reaches 0 inside the tube) the vehicle moves on forward where ``D > F_f``,
back where ``D < -F_f``, else it is stuck; a stuck vehicle moves when ``D`` leaves ``[-F_f, F_f]``.
A vehicle sliding back onto its stops stops there (an inelastic stop: its kinetic energy
``m v^2 / 2`` is lost, booked as dissipated) and starts again once ``D > F_f``. The launch ends
when the vehicle leaves the tube, when it comes to rest for good (stuck, or on its stops, with a
drive that changes by less than :data:`REST_CHANGE` of ``max(F_f, 1 N)`` over a whole search
segment: the cylinder and the chamber have equalised), when it swings for good (a frictionless
vehicle whose turning point repeats with no gas crossing the valve over the swing, :func:`_repeats`:
it never rests and never reaches the muzzle), after :data:`MAX_STALLS` stalls or
:data:`FOLLOW_TIME_S` after its first stall; all but the first are ``no-exit``.
"""
import math

import numpy as np

from tpk_opt.config.environment import PA_PER_BAR
from tpk_opt.core.status import LaunchStatus
from tpk_opt.model import events, holdback
from tpk_opt.model.dynamics import PARAM, STATE, with_parameter
from tpk_opt.model.launch_result import checked_result, histories_of

#: Stalls followed at most: the vehicle coming to rest in the tube, turning from back to forward or
#: returning to its stops (each an event of the search; about 6 ms each).
MAX_STALLS = 1000
#: A launch is followed for at most this long after its first stall [s]: a vehicle still in the tube then
#: (one that swings for seconds while a nearly closed valve fills the chamber, and may leave much later at
#: a few cm/s: a launch that failed) is ``no-exit``; about 0.3 s of computing for the longest such launches.
FOLLOW_TIME_S = 2.0
#: A vehicle at rest whose drive changes by less than this share of ``max(F_f, 1 N)`` over a whole
#: search segment (of at least the launch's first horizon) without moving has come to rest for good.
REST_CHANGE = 1e-9
#: A turning point repeats the one of its kind before it where the travel agrees to this share of the
#: stroke and the cylinder's and the chamber's gas to this share of their mass: twenty times the
#: integration's own scatter of a swing (about 5e-11 at the tolerances of
#: :data:`tpk_opt.model.simulate.CVODES_METHODS`), so that the swing is caught where the valve's
#: exchange has decayed to it, whatever the method or the search's samples. A vehicle whose turning
#: point moves by less than that each swing stays at least ``1 - 1e-6`` of the stroke from the
#: muzzle within :data:`MAX_STALLS` swings.
REPEAT_TOLERANCE = 1e-9
#: A phase after the first is searched from this many times the duration of the phase before it on (at
#: most the launch's first horizon), doubled until an event is found.
PHASE_HORIZON_FACTOR = 4.0
FORWARD, BACK, STUCK = "forward", "back", "stuck"


class Segment:
    """One phase's samples: ``times`` [s], the scaled ``states`` (columns) and the ``phase``."""

    def __init__(self, phase, times, states):
        self.phase, self.times, self.states = phase, np.asarray(times, float), np.asarray(states, float)


class Followed:
    """How a followed launch ended: ``segments`` (every phase's samples, the first the motion up to the
    first stall), ``stalls``, ``exit`` (``(t, y)`` at the stroke, else ``None``) and ``why`` (a
    no-exit's reason)."""

    def __init__(self, segments, stalls, exit_state=None, why=""):
        self.segments, self.stalls, self.exit, self.why = segments, stalls, exit_state, why


def phase_parameters(p):
    """``{phase: parameters}``: the motion's parameters ``p`` (latch gone) forward, with the friction
    reversed back, with an infinite vehicle mass stuck."""
    return {FORWARD: list(p), BACK: with_parameter(p, PARAM.friction_force_n, -p[PARAM.friction_force_n]),
            STUCK: with_parameter(p, PARAM.vehicle_mass_kg, math.inf)}


def _drive(run, ys):
    """The net pressure force on the piston ``(P2 - P_out) F_p`` [N] at scaled states ``ys`` (columns)."""
    return holdback.margins(run, ys, run.p)  # the motion's release force is 0: the margin is the drive


def forward_events(run):
    """``{name: y-columns -> values}``: the events of the vehicle moving forward, ``exit`` (the travel
    reaches the stroke) and ``stall`` (the speed reaches 0 in the tube)."""
    x, v = STATE.x_m, STATE.v_mps
    x_l = run.launcher.stroke_m / run.scale[x]
    return {"exit": lambda ys: ys[x] - x_l, "stall": lambda ys: np.where(ys[x] > 0.0, -ys[v], -1.0)}


def _events(run, phase):
    """``{name: y-columns -> values}``: the phase's event functions (an event where a value is >= 0)."""
    x, v, friction = STATE.x_m, STATE.v_mps, run.p[PARAM.friction_force_n]
    if phase == FORWARD:
        return forward_events(run)
    if phase == BACK:
        return {"turn": lambda ys: ys[v], "stops": lambda ys: -ys[x]}
    return {"push": lambda ys: _drive(run, ys) - friction, "pull": lambda ys: -_drive(run, ys) - friction}


def _decide(run, y):
    """The phase of a vehicle at rest in the tube with scaled state ``y``."""
    drive, friction = float(_drive(run, y[:, None])[0]), run.p[PARAM.friction_force_n]
    return FORWARD if drive > friction else BACK if drive < -friction else STUCK


def _at_rest(run, y, stops=False):
    """The scaled state ``y`` with the vehicle at rest (and on its stops): the kinetic energy it had
    booked as dissipated (an inelastic stop; at a stall it is round-off)."""
    y, s = np.array(y), run.scale
    v = y[STATE.v_mps] * s[STATE.v_mps]
    y[STATE.exchanged_j] -= 0.5 * run.p[PARAM.vehicle_mass_kg] * v * v / s[STATE.exchanged_j]
    y[STATE.v_mps] = 0.0
    if stops:
        y[STATE.x_m] = 0.0
    return y


def _repeats(run, before, now):
    """Whether a turning point repeats the one of the same kind before it: the same travel and the same
    gas in the cylinder and the chamber (to :data:`REPEAT_TOLERANCE`): no gas has crossed the valve over
    a whole swing, so the launch has become a periodic swing that never reaches the muzzle."""
    x, scale = STATE.x_m, run.scale
    same_gas = all(abs(now[i] - before[i]) <= REPEAT_TOLERANCE * abs(now[i]) for i in (STATE.m1_kg, STATE.m2_kg))
    return same_gas and abs(now[x] - before[x]) * scale[x] <= REPEAT_TOLERANCE * run.launcher.stroke_m


def _resting(run, phase, y_from, y_to, horizon):
    """Whether a vehicle at rest over a whole segment of ``horizon`` [s] (stuck, or on its stops) has come
    to rest for good (judged on segments at least as long as the launch's first horizon)."""
    at_rest = phase == STUCK or (y_to[STATE.x_m] <= 0.0 and y_to[STATE.v_mps] <= 0.0)
    if not at_rest or horizon < run.horizon_guess():
        return False
    change = abs(float(np.diff(_drive(run, np.column_stack([y_from, y_to])))[0]))
    return change < REST_CHANGE * max(run.p[PARAM.friction_force_n], 1.0)


def _phase(run, phase, p, t0, y, max_time_s, samples, horizon):
    """``(segment, t, y, what)``: one phase integrated from ``(t0, y)`` to its first event (``what``:
    the event's name), or to rest for good (``"rest"``) or the time limit (``"time"``), searched over
    segments of ``samples`` samples from ``horizon`` [s] on, each twice the one before."""
    checks = _events(run, phase)
    found = events.search(run, y, t0, horizon, p, checks, samples, max_time_s,
                          settled=lambda y_from, y_to, h: _resting(run, phase, y_from, y_to, h))
    times, states = [np.array([t0]), *found.times], [y[:, None], *found.states]
    if not found.names or found.names == [events.SETTLED]:
        what = "rest" if found.names else "time"
        return Segment(phase, np.concatenate(times), np.hstack(states)), found.t_before, found.before, what
    placed = []
    for name in found.names:
        if name == "exit":
            t_e, y_e = run._newton_exit(found.before, found.t_before, found.dt)
            placed.append((t_e - found.t_before, y_e, name))
        else:
            g = checks[name]
            placed.append((*events.locate(run, found.before, found.t_before, found.dt, p,
                                          lambda z, g=g: g(z[:, None])[0], f"the launch's {name} event"), name))
    delta, y_event, name = min(placed, key=lambda e: e[0])
    times.append(np.array([found.t_before + delta]))
    states.append(y_event[:, None])
    return Segment(phase, np.concatenate(times), np.hstack(states)), found.t_before + delta, y_event, name


def follow(run, t_prev, y_prev, dt, motion, max_time_s, samples):
    """Follow a launch from its first stall, between ``t_prev`` [s] (scaled state ``y_prev``, still moving
    forward) and ``t_prev + dt``, to its end (see module docstring).

    Parameters
    ----------
    run : tpk_opt.model.simulate._Launch
    motion : (ndarray, ndarray)
        The motion's samples (times [s] and scaled states, columns) from its start to ``t_prev``, both
        included.
    max_time_s : float
        The launch's time limit [s].
    samples : int
        Samples of each search segment.

    Returns
    -------
    Followed
    """
    params = phase_parameters(run.p)
    stall = _events(run, FORWARD)["stall"]
    delta, y = events.locate(run, y_prev, t_prev, dt, run.p, lambda z: stall(z[:, None])[0], "the launch's stall")
    t, y = t_prev + delta, _at_rest(run, y)
    max_time_s = min(max_time_s, t + FOLLOW_TIME_S)
    segments = [Segment(FORWARD, np.append(motion[0], t), np.column_stack([motion[1], y]))]
    stalls, phase, last = 1, _decide(run, y), {"stall": y}
    horizon = run.horizon_guess()
    while True:
        t_from = t
        segment, t, y, what = _phase(run, phase, params[phase], t, y, max_time_s, samples, horizon)
        segments.append(segment)
        # the next phase searched from about as long as this one lasted (a swing repeats its length)
        horizon = min(run.horizon_guess(), max(PHASE_HORIZON_FACTOR * (t - t_from),
                                               run.horizon_guess() / samples))
        if what == "exit":
            return Followed(segments, stalls, (t, y))
        x_m = y[STATE.x_m] * run.scale[STATE.x_m]
        if what == "rest":
            where = "on its stops" if x_m <= 0.0 else f"at {x_m:.4g} m of {run.launcher.stroke_m:.4g} m"
            return Followed(segments, stalls, why=f"the vehicle comes to rest for good {where} after {stalls} "
                                                  f"stall(s): the net pressure force no longer overcomes the "
                                                  f"friction of {run.p[PARAM.friction_force_n]:.4g} N")
        if what == "time":
            return Followed(segments, stalls, why=f"the vehicle is still in the tube {FOLLOW_TIME_S:g} s after it "
                                                  f"first stalled ({stalls} stall(s) followed; the limit of "
                                                  "tpk_opt.model.stall.FOLLOW_TIME_S)")
        if what in ("push", "pull"):
            phase = FORWARD if what == "push" else BACK
            continue
        stalls += 1
        if what in last and _repeats(run, last[what], y):
            turn = last.get("turn" if what == "stall" else "stall", y)
            ends = sorted(float(z[STATE.x_m] * run.scale[STATE.x_m]) for z in (y, turn))
            return Followed(segments, stalls, why=f"the vehicle oscillates in the tube for good between {ends[0]:.4g} "
                                                  f"and {ends[1]:.4g} m of {run.launcher.stroke_m:.4g} m (the "
                                                  "cylinder and the chamber no longer exchange gas)")
        last[what] = y
        if stalls > MAX_STALLS:
            return Followed(segments, stalls - 1, why=f"the vehicle is still in the tube after {MAX_STALLS} stalls "
                                                      f"(it oscillates about {x_m:.4g} m; the limit of "
                                                      "tpk_opt.model.stall.MAX_STALLS)")
        y = _at_rest(run, y, stops=what == "stops")
        phase = FORWARD if what == "stops" else _decide(run, y)


def followed_result(run, pressure_bar, area_mm2):
    """The result of a launch followed past a stall (:func:`tpk_opt.model.follow`): its phases'
    histories joined, the peak overload the largest of the moving phases' refined peaks."""
    launcher, followed = run.launcher, run.followed
    params = phase_parameters(run.p)
    hists, peaks = [], []
    for seg in followed.segments:
        if seg.phase == STUCK:  # at rest: no acceleration (the integration's infinite mass, not the history's)
            hist = histories_of(run, seg.times, seg.states)
            hist["acceleration_mps2"], hist["overload_g"] = np.zeros_like(seg.times), np.zeros_like(seg.times)
        else:
            hist = histories_of(run, seg.times, seg.states, params[seg.phase])
            peaks.append(run.refine_peak(seg.times, seg.states, hist["overload_g"], params[seg.phase])
                         + (params[seg.phase],))
        hists.append(hist)
    hist = {name: np.concatenate([h[name] for h in hists]) for name in hists[0]}
    t_pk, y_pk, n_pk, p_pk = max(peaks, key=lambda e: e[2])
    if run.hold is not None:  # the hold's samples first, its last (the release) held
        hold = histories_of(run, run.hold[0], run.hold[1], run.held_p)
        hist = {name: np.concatenate([hold[name], hist[name]]) for name in hist}
    exited = followed.exit is not None
    if exited:
        t_end, y_end = followed.exit
        status, message = LaunchStatus.OK, (f"the vehicle left the tube after {followed.stalls} stall(s) (it came "
                                            "to rest in the tube and was driven out again)")
    else:
        status, message = LaunchStatus.NO_EXIT, followed.why
    p2_pk = float(run.model.outputs(y_pk * run.scale, p_pk)[run.model.output_index("p2_pa")])
    travel = 1.0 if exited else min(float(np.max(hist["x_m"])) / launcher.stroke_m, math.nextafter(1.0, 0.0))
    return checked_result(run, hist, status=status, message=message, pressure_bar=pressure_bar, area_mm2=area_mm2,
                   exit_speed_mps=float(y_end[STATE.v_mps] * run.scale[STATE.v_mps]) if exited else None,
                   exit_time_s=float(t_end) if exited else None, peak_overload_g=n_pk, peak_time_s=float(t_pk),
                   peak_pressure_bar=p2_pk / PA_PER_BAR, integrator=run.method, travel_ratio=travel,
                   release_time_s=None if run.hold is None else run.start()[0], stalls=followed.stalls)
