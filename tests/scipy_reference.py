"""An independent, plain scipy version of the launch model (docs/model.md).

Written from the brief without importing tpk_opt's physics, so that the tests
(and the benchmarks) can cross-check tpk_opt's CasADi model against it. Uses
``solve_ivp`` (DOP853, tight tolerances) with terminal events for the exit
(x = L) and for the vehicle stopping (v = 0 while moving back), and an event on
dP2/dt = 0 for the exact peak of the chamber pressure (hence of the overload).

The main valve's opening ramp (``opening_time`` > 0): the flow area is
``min(area, area_max t / opening_time)``; the integration is split at the corner
``t = opening_time area / area_max`` so that DOP853 never steps across it.

The holdback (``release`` R > 0 [N]): a latch keeps the vehicle on its stops (x = v = 0,
acceleration 0, the chamber's volume fixed) while the cylinder fills the chamber, until the net
gas force ``(P2 - P_out) F_p`` reaches R: a terminal event of a hold phase. The latch then lets
go for good and the launch goes on from that state exactly as without a holdback (Coulomb
friction still keeps the vehicle on its stops while the force is below ``friction``). The
acceleration jumps at the release from 0 to ``max((R - friction) / m, 0)``, so the overload just
after the release is a candidate for the peak besides the interior peaks (the dP2/dt = 0 event of
the motion phase) and the end. If the chamber and the cylinder equalise before the force reaches
R (an event at ``P1 - P2 = 1e-9 P1``; adiabatic only: then P2, which rises monotonically during
an adiabatic hold, can rise no more) the vehicle never leaves: ``no-exit`` with a peak of 0.
``release`` = 0 skips the hold phase: every figure is the model's without a holdback bit for bit.

``launch`` ends a launch at its first stall (``no-exit``); ``launch_following_stalls`` (below) follows it
on: moving back, at rest in the tube, back on the stops, until the exit, rest for good or 60 s.
"""
import math
from dataclasses import dataclass

import numpy as np
from scipy.integrate import solve_ivp

G0 = 9.80665


@dataclass
class Plain:
    """Parameters in SI units."""

    d: float = 0.125
    m: float = 20.0
    v1: float = 0.006
    p10: float = 220e5
    v20: float = 0.0025
    stroke: float = 1.02867
    area: float = 46.9351e-6
    t0: float = 293.15
    mu: float = 0.95
    gamma: float = 1.4
    r: float = 287.0
    p_out: float = 11e5
    friction: float = 0.0
    h_wall: float = 0.0
    a1_wall: float = 0.0
    a2_wall: float = 0.0
    area_max: float = 46.9351e-6
    opening_time: float = 0.0
    release: float = 0.0

    @classmethod
    def from_launcher(cls, la, pressure_bar, area_mm2):
        return cls(la.caliber_m, la.vehicle_mass_kg, la.cylinder_volume_m3, la.cylinder_pressure_bar * 1e5,
                   la.chamber_volume_m3, la.stroke_m, area_mm2 * 1e-6, la.air_temperature_k,
                   la.discharge_coefficient, la.gamma, la.gas_constant_j_kg_k, pressure_bar * 1e5,
                   la.friction_force_n, la.wall_heat_transfer_w_m2_k, la.cylinder_wall_area_m2,
                   la.chamber_wall_area_m2, la.valve_area_max_mm2 * 1e-6, la.opening_time_s,
                   getattr(la, "release_force_n", 0.0))

    def corner_time(self):
        """Time [s] the ramp reaches the ball valve's area (0: no ramp)."""
        return self.opening_time * min(self.area / self.area_max, 1.0)

    def flow_area(self, t):
        """The flow area [m^2] at time ``t`` [s] since ignition."""
        if self.opening_time > 0 and t < self.opening_time:
            return min(self.area, self.area_max * t / self.opening_time)
        return self.area


def _parts(q, y, t=math.inf):
    g, r = q.gamma, q.r
    cv = r / (g - 1)
    fp = math.pi * q.d ** 2 / 4
    m1, t1, m2, t2, x, v = y
    v2 = q.v20 + fp * x
    p1 = m1 * r * t1 / q.v1
    p2 = m2 * r * t2 / v2
    beta = min(p2 / p1, 1.0)
    beta_cr = (2 / (g + 1)) ** (g / (g - 1))
    if beta <= beta_cr:
        psi = math.sqrt(g * (2 / (g + 1)) ** ((g + 1) / (g - 1)))
    else:
        psi = math.sqrt(max(2 * g / (g - 1) * (beta ** (2 / g) - beta ** ((g + 1) / g)), 0.0))
    mdot = q.mu * q.flow_area(t) * p1 * psi / math.sqrt(r * t1)
    # Coulomb friction: the vehicle moves only once the pressure force exceeds it (it never moves
    # back in these launches: it stops, and the stop event ends the run)
    acc = ((p2 - q.p_out) * fp - q.friction) / q.m
    if v <= 0:
        acc = max(acc, 0.0)
    # walls at the initial temperature: heat into each volume h A (T0 - T)
    q1 = q.h_wall * q.a1_wall * (q.t0 - t1)
    q2 = q.h_wall * (q.a2_wall + math.pi * q.d * x) * (q.t0 - t2)
    dt1 = -(g - 1) * t1 * mdot / m1 + q1 / (cv * m1)
    dt2 = (mdot * (g * cv * t1 - cv * t2) - p2 * fp * v + q2) / (cv * m2)
    return np.array([-mdot, dt1, mdot, dt2, v, acc]), p1, p2, v2, fp


def rhs(t, y, q):
    return _parts(q, y, t)[0]


def chamber_pressure_rate(t, y, q):
    """dP2/dt [Pa/s] (zero at the peak of P2, i.e. of the overload)."""
    f, _, p2, v2, fp = _parts(q, y, t)
    return (q.r * (f[2] * y[3] + y[2] * f[3]) - p2 * fp * y[5]) / v2


def overload_g(y, q):
    f = _parts(q, y)[0]
    return f[5] / G0


def rhs_hold(t, y, q):
    """The right-hand side while the latch holds the vehicle: x and v stay 0."""
    f = _parts(q, y, t)[0]
    f[4] = f[5] = 0.0
    return f


def release_margin(t, y, q):
    """``(P2 - P_out) F_p - R`` [N] during the hold (zero at the release)."""
    _, _, p2, _, fp = _parts(q, y, t)
    return (p2 - q.p_out) * fp - q.release


def equalised(t, y, q):
    """``P1 - P2 - 1e-9 P1`` [Pa] during the hold (zero when the two volumes have equalised)."""
    _, p1, p2, _, _ = _parts(q, y, t)
    return p1 - p2 - 1e-9 * p1


def launch(q, t_max=60.0, rtol=1e-12, atol=None):
    """``dict(status, exit_speed, exit_time, peak_overload, peak_time, release_time, sol)`` of one
    launch (``release_time`` 0 without a holdback, None if the latch never lets go)."""
    y0 = [q.p10 * q.v1 / (q.r * q.t0), q.t0, q.p_out * q.v20 / (q.r * q.t0), q.t0, 0.0, 0.0]
    scale = np.array([y0[0], q.t0, y0[0] * q.v20 / q.v1, q.t0, q.stroke, 10.0])
    exit_ = lambda t, y, q: y[4] - q.stroke  # noqa: E731
    exit_.terminal, exit_.direction = True, 1
    stop = lambda t, y, q: y[5] if y[4] > 0 else 1.0  # noqa: E731
    stop.terminal, stop.direction = True, -1
    peak = chamber_pressure_rate
    peak.terminal, peak.direction = False, -1
    corner = q.corner_time()
    bounds = [0.0, corner, t_max] if 0.0 < corner < t_max else [0.0, t_max]
    release_, equal_ = release_margin, equalised
    release_.terminal, release_.direction = True, 1
    equal_.terminal, equal_.direction = True, -1
    holding, release_time, y_release = q.release > 0, 0.0, None
    held, pieces = [], []
    segments = list(zip(bounds[:-1], bounds[1:]))
    k = 0
    while k < len(segments):
        t_a, t_b = segments[k]
        if holding:
            sol = solve_ivp(rhs_hold, (t_a, t_b), y0, method="DOP853", args=(q,), rtol=rtol,
                            atol=scale * 1e-13 if atol is None else atol,
                            events=[release_, equal_], dense_output=False)
            held.append(sol)
            if sol.status == 1 and sol.t_events[0].size:  # the latch lets go: move on from there
                release_time, y_release = sol.t_events[0][0], sol.y_events[0][0].copy()
                y_release[4] = y_release[5] = 0.0
                y0, holding = y_release, False
                if release_time < t_b:
                    segments[k] = (release_time, t_b)
                else:  # released at the segment's end (the ramp's corner)
                    k += 1
                continue
            if sol.status == 1:  # equalised below the release force: the vehicle never leaves
                if q.h_wall > 0:
                    raise NotImplementedError("a hold that equalises with wall heat transfer")
                break
            y0 = sol.y[:, -1]
            k += 1
            continue
        sol = solve_ivp(rhs, (t_a, t_b), y0, method="DOP853", args=(q,), rtol=rtol,
                        atol=scale * 1e-13 if atol is None else atol,
                        events=[exit_, stop, peak], dense_output=False)
        pieces.append(sol)
        if sol.status == 1:  # a terminal event
            break
        y0 = sol.y[:, -1]
        k += 1
    if not pieces:  # held to the end: no motion, no acceleration
        sol.y = np.hstack([s.y for s in held])
        sol.t = np.concatenate([s.t for s in held])
        return {"status": "no-exit", "exit_speed": None, "exit_time": None, "peak_overload": 0.0,
                "peak_time": 0.0, "release_time": None, "sol": sol}
    sol.y = np.hstack([s.y for s in held + pieces])
    sol.t = np.concatenate([s.t for s in held + pieces])
    peaks = [y for s in pieces for y in s.y_events[2]]
    times = [t for s in pieces for t in s.t_events[2]]
    candidates = [overload_g(y, q) for y in peaks] + [overload_g(sol.y[:, -1], q)]
    times.append(sol.t[-1])
    if y_release is not None:  # the overload just after the release (the vehicle still at rest)
        candidates.append(overload_g(y_release, q))
        times.append(release_time)
    best = int(np.argmax(candidates))
    out = {"peak_overload": max(candidates), "peak_time": times[best], "release_time": release_time,
           "sol": sol}
    if sol.t_events[0].size:
        out.update(status="ok", exit_speed=sol.y_events[0][0][5], exit_time=sol.t_events[0][0])
    else:
        out.update(status="no-exit", exit_speed=None, exit_time=None)
    return out


# ---------------------------------------------------------------------------------------------------
# Launches that stall and go on (``launch_following_stalls``)
#
# A hybrid automaton of five modes, each integrated by solve_ivp (DOP853) up to a terminal event and
# restarted from the event's state with the next mode's right-hand side. With the drive
# D = (P2 - P_out) F_p [N] and the Coulomb friction F_f >= 0:
#
#   "hold"   on the stops with the latch (R > 0): x = v = 0 until D = R (the release);
#   "stops"  on the stops, the latch gone: x = v = 0 while D <= F_f; forward once D > F_f;
#   "fwd"    v > 0: m a = D - F_f; ends at the exit (x = L) or a stall (v = 0, x > 0);
#   "back"   v < 0: m a = D + F_f (the chamber compressed, the valve still filling); ends at a turn
#            (v = 0) or on the stops (x = 0: an inelastic stop, v := 0, 1/2 m v^2 lost);
#   "rest"   at rest in the tube (v = 0, 0 < x < L) while -F_f <= D <= F_f; forward once D > F_f,
#            back once D < -F_f.
#
# At rest (in the tube or on the stops) with P1 - P2 <= 1e-9 P1 (adiabatic: the two volumes
# equalised, or the chamber above the cylinder after a compression, so that no more gas flows and D
# can no longer change) the vehicle has come to rest for good: ``no-exit``. A 7th state, the
# dissipated energy ``e_loss`` (d e_loss/dt = F_f |v| - Q1 - Q2), lets tests check the energy
# c_v (m1 T1 + m2 T2) + m v^2/2 + P_out F_p x + e_loss + (the impacts' losses) along the launch.
# ---------------------------------------------------------------------------------------------------

#: A rest phase whose cylinder and chamber are this close (P1 - P2 <= EQUAL P1) cannot change D.
EQUAL = 1e-9


def drive(q, y):
    """``(D, P1, P2)``: the net pressure force ``(P2 - P_out) F_p`` [N] and the two pressures [Pa]."""
    _, p1, p2, _, fp = _parts(q, y[:6])
    return (p2 - q.p_out) * fp, p1, p2


def mode_acceleration(q, y, mode):
    """The acceleration [m/s^2] of a mode at state ``y`` (0 in the modes at rest)."""
    if mode == "fwd":
        return (drive(q, y)[0] - q.friction) / q.m
    if mode == "back":
        return (drive(q, y)[0] + q.friction) / q.m
    return 0.0


def rhs_mode(t, y, q, mode):
    """The 7-state right-hand side ``(m1, T1, m2, T2, x, v, e_loss)`` of one mode."""
    f, p1, p2, v2, fp = _parts(q, y[:6], t)
    x, v = y[4], y[5]
    d = (p2 - q.p_out) * fp
    if mode == "fwd":
        f[5] = (d - q.friction) / q.m
    elif mode == "back":
        f[5] = (d + q.friction) / q.m
    else:
        f[4] = f[5] = 0.0
    q1 = q.h_wall * q.a1_wall * (q.t0 - y[1])
    q2 = q.h_wall * (q.a2_wall + math.pi * q.d * x) * (q.t0 - y[3])
    return np.append(f, q.friction * abs(v) - q1 - q2)


def energy(q, y):
    """``c_v (m1 T1 + m2 T2) + m v^2/2 + P_out F_p x + e_loss`` [J] (constant along every mode)."""
    cv = q.r / (q.gamma - 1)
    fp = math.pi * q.d ** 2 / 4
    m1, t1, m2, t2, x, v, e_loss = y
    return cv * (m1 * t1 + m2 * t2) + 0.5 * q.m * v ** 2 + q.p_out * fp * x + e_loss


def _event(fun, terminal, direction):
    fun.terminal, fun.direction = terminal, direction
    return fun


def _mode_events(q, mode, threshold):
    """``[(name, event)]`` of a mode; ``threshold`` is the force the drive must exceed to move on."""
    peak = _event(lambda t, y, *_: chamber_pressure_rate(t, y[:6], q), False, -1)
    equal = _event(lambda t, y, *_: (lambda d, p1, p2: p1 - p2 - EQUAL * p1)(*drive(q, y)), True, -1)
    if mode == "fwd":
        return [("exit", _event(lambda t, y, *_: y[4] - q.stroke, True, 1)),
                ("stall", _event(lambda t, y, *_: y[5], True, -1)), ("peak", peak)]
    if mode == "back":
        return [("turn", _event(lambda t, y, *_: y[5], True, 1)),
                ("stops", _event(lambda t, y, *_: y[4], True, -1)), ("peak", peak)]
    if mode == "rest":
        return [("start-fwd", _event(lambda t, y, *_: drive(q, y)[0] - q.friction, True, 1)),
                ("start-back", _event(lambda t, y, *_: drive(q, y)[0] + q.friction, True, -1)),
                ("equal", equal)]
    # "hold" and "stops": on the stops until the drive reaches the threshold
    return [("start-fwd", _event(lambda t, y, *_: drive(q, y)[0] - threshold, True, 1)), ("equal", equal)]


def launch_following_stalls(q, t_max=60.0, rtol=1e-12, atol=None, start=None):
    """One launch that goes on after the vehicle stalls (the modes above), until it leaves (x = L), comes
    to rest for good, or ``t_max`` [s] since ignition.

    Returns ``dict(status, exit_speed, exit_time, peak_overload, peak_time, peak_pressure, release_time,
    stalls, final_travel, end, phases, impacts)``: ``peak_overload`` the largest signed acceleration
    over g0 over the whole launch (interior maxima of P2 in the moving modes, every mode's acceleration
    at its start and its end, 0 in the modes at rest; an impact's impulse is no sample),
    ``peak_pressure`` the chamber pressure at it [bar]; ``release_time`` as :func:`launch` (0 without a
    holdback, None if the latch never lets go); ``stalls`` how many times the speed reached 0 in the
    tube with x > 0 (a stall moving forward, a turn moving back) plus the returns to the stops;
    ``end`` "exit", "rest" (at rest for good), "latched" (equalised before the latch let go) or
    "time-limit"; ``phases`` the ``(mode, solve_ivp solution)`` of every integrated piece (7 states);
    ``impacts`` the ``(time, kinetic energy lost [J])`` of every return to the stops.

    ``start = (x, v)`` [m, m/s] (self-checks only: no launch starts so) starts the vehicle at travel x with
    speed v, the chamber at the outboard pressure and the initial temperature in its volume there, the
    latch gone (``release`` is then ignored). The default, ``None``, is ignition on the stops.
    """
    if q.friction < 0:
        raise ValueError("friction must be >= 0")
    x0, v0 = (0.0, 0.0) if start is None else start
    fp = math.pi * q.d ** 2 / 4
    y = np.array([q.p10 * q.v1 / (q.r * q.t0), q.t0, q.p_out * (q.v20 + fp * x0) / (q.r * q.t0), q.t0, x0, v0,
                  0.0])
    e_scale = q.r / (q.gamma - 1) * y[0] * q.t0
    scale = np.array([y[0], q.t0, y[0] * q.v20 / q.v1, q.t0, q.stroke, 10.0, e_scale])
    atol = scale * 1e-13 if atol is None else atol
    corner = q.corner_time()
    bounds = [b for b in (corner, t_max) if b > 0.0]
    latched = q.release > 0 and start is None
    if latched:
        mode = "hold"
    elif v0 > 0 or (v0 == 0 and q.friction == 0 and x0 == 0):
        mode = "fwd"  # no holdback, no friction: the vehicle moves at once (a = 0 at ignition)
    elif v0 < 0:
        mode = "back"
    elif x0 == 0:
        mode = "stops"
    else:
        d0 = drive(q, y)[0]
        mode = "fwd" if d0 > q.friction else "back" if d0 < -q.friction else "rest"
    t, stalls, release_time = 0.0, 0, (None if latched else 0.0)
    phases, impacts, samples = [], [], []  # samples: (overload [g], time [s], P2 [Pa])
    end = None

    def sample(yy, tt, md):
        samples.append((mode_acceleration(q, yy, md) / G0, tt, drive(q, yy)[2]))

    def at_rest_for_good(yy):
        _, p1, p2 = drive(q, yy)
        return p1 - p2 <= EQUAL * p1

    while end is None:
        if mode in ("rest", "stops", "hold") and at_rest_for_good(y):
            if q.h_wall > 0:
                raise NotImplementedError("coming to rest for good with wall heat transfer")
            end = "latched" if mode == "hold" else "rest"
            break
        t_end = next(b for b in bounds if b > t)
        threshold = q.release if mode == "hold" else q.friction
        named = _mode_events(q, mode, threshold)
        sample(y, t, mode)
        sol = solve_ivp(rhs_mode, (t, t_end), y, method="DOP853", args=(q, mode), rtol=rtol, atol=atol,
                        events=[e for _, e in named])
        if sol.status < 0:
            raise RuntimeError(f"solve_ivp failed in mode {mode} at t = {t}: {sol.message}")
        phases.append((mode, sol))
        for (name, _), ts, ys in zip(named, sol.t_events, sol.y_events):
            if name == "peak":
                samples.extend((mode_acceleration(q, yy, mode) / G0, tt, drive(q, yy)[2]) for tt, yy in zip(ts, ys))
        t, y = sol.t[-1], sol.y[:, -1].copy()
        sample(y, t, mode)
        if sol.status == 0:  # reached the ramp's corner or the time limit in the same mode
            if t >= t_max:
                end = "time-limit"
            continue
        fired = [name for (name, e), ts in zip(named, sol.t_events) if e.terminal and ts.size and ts[-1] == t]
        name = fired[0]
        if name == "exit":
            end = "exit"
        elif name == "equal":
            if q.h_wall > 0:
                raise NotImplementedError("coming to rest for good with wall heat transfer")
            end = "latched" if mode == "hold" else "rest"
        elif name == "start-fwd":
            if mode == "hold":  # the latch lets go for good; friction may still keep it on the stops
                release_time = t
                mode = "fwd" if drive(q, y)[0] > q.friction else "stops"
            else:
                mode = "fwd"
            y[5] = 0.0
        elif name == "start-back":
            mode, y[5] = "back", 0.0
        elif name in ("stall", "turn"):
            stalls += 1
            y[5] = 0.0
            d = drive(q, y)[0]
            mode = "fwd" if d > q.friction else "back" if d < -q.friction else "rest"
        elif name == "stops":  # back on the stops: an inelastic stop
            stalls += 1
            impacts.append((t, 0.5 * q.m * y[5] ** 2))
            y[4], y[5] = 0.0, 0.0
            mode = "fwd" if drive(q, y)[0] > q.friction else "stops"
    peak = max(samples, key=lambda s: s[0])
    out = {"peak_overload": peak[0], "peak_time": peak[1], "peak_pressure": peak[2] / 1e5,
           "release_time": release_time, "stalls": stalls, "final_travel": y[4], "end": end,
           "phases": phases, "impacts": impacts, "status": "ok" if end == "exit" else "no-exit",
           "exit_speed": y[5] if end == "exit" else None, "exit_time": t if end == "exit" else None}
    return out
