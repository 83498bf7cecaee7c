"""Events of an adaptive launch placed exactly: where a function of the state changes sign.

The simulation integrates each phase of a launch with one smooth right-hand side (the hold on the
stops, the motion, a vehicle sliding back or at rest in the tube) and places the switch between
phases as an event: the first output sample at which the event function is no longer negative
(:func:`search`, the same for every phase) brackets it, and the Illinois variant of regula falsi
narrows the bracket to round-off, each iterate one integrator call from the sample before. No
integrator step crosses a switch.
"""
import numpy as np

from tpk_opt.core.errors import SolverError

#: Largest number of regula-falsi iterations that place an event between two samples.
EVENT_ITERATIONS = 100
#: The name :func:`search` gives a search that its ``settled`` test ended.
SETTLED = "settled"


class Crossing:
    """Where :func:`search` stopped.

    Attributes
    ----------
    names : list of str
        The events that hold at the first sample at which any does; ``[SETTLED]`` where the search's
        ``settled`` test ended it, ``[]`` at its time limit.
    before : ndarray
        The scaled state of the last sample before that one (where no event holds), else the last sample.
    t_before : float
        Its time [s].
    dt : float
        The samples' spacing there [s] (an event lies within ``(t_before, t_before + dt]``).
    times, states : list of ndarray
        The samples searched after the start, up to ``before``: times [s] and scaled states (columns).
    """

    def __init__(self, names, before, t_before, dt, times, states):
        self.names, self.before, self.t_before, self.dt = names, before, t_before, dt
        self.times, self.states = times, states


def search(run, y, t0, horizon, p, checks, samples, max_time_s, settled=None):
    """Integrate from the scaled state ``y`` at ``t0`` [s] to the first sample at which an event holds.

    The integration runs in segments of ``samples`` uniform samples, the first ``horizon`` [s] long and
    each twice the one before, until an event function of ``checks`` is not negative at a sample, the
    time ``max_time_s`` [s] is reached, or ``settled(y_from, y_to, horizon)`` holds over a segment
    without an event.

    Parameters
    ----------
    run : tpk_opt.model.simulate._Launch
        The launch (its integrators).
    p : list of float
        The parameters of the phase searched.
    checks : dict
        ``{name: ys -> values}``: event functions of scaled states (columns); an event where a value >= 0.

    Returns
    -------
    Crossing
    """
    times, states = [], []
    while t0 < max_time_s:
        ys = run.samples(y, horizon, p)
        dt = horizon / samples
        found = {name: np.nonzero(g(ys) >= 0.0)[0] for name, g in checks.items()}
        first = min((idx[0] for idx in found.values() if idx.size), default=None)
        if first is not None:
            times.append(t0 + dt * np.arange(1, first + 1))
            states.append(ys[:, :first])
            names = [name for name, idx in found.items() if idx.size and idx[0] == first]
            return Crossing(names, y if first == 0 else ys[:, first - 1], t0 + first * dt, dt, times, states)
        times.append(t0 + dt * np.arange(1, samples + 1))
        states.append(ys)
        if settled is not None and settled(y, ys[:, -1], horizon):
            return Crossing([SETTLED], ys[:, -1], t0 + horizon, dt, times, states)
        t0, y, horizon = t0 + horizon, ys[:, -1], 2.0 * horizon
    return Crossing([], y, t0, None, times, states)


def locate(run, start, t_start, dt, p, event, what):
    """``(delta, y)``: the time after ``start`` at which ``event`` reaches 0 within ``(0, dt]`` [s], and
    the state there (``event(y) >= 0``).

    Parameters
    ----------
    run : tpk_opt.model.simulate._Launch
        The launch (its integrators).
    start : ndarray
        The scaled state at ``t_start`` [s], where ``event(start) < 0``.
    dt : float
        The bracket's length [s]: ``event`` is not negative at ``start`` advanced by ``dt``.
    p : list of float
        The parameters the phase is integrated with.
    event : callable
        ``y -> float``: the event function of a scaled state.
    what : str
        The event's name for the error message.

    Raises
    ------
    SolverError
        Regula falsi did not converge.
    """
    def value(delta):
        y = run.advance(start, delta, p)
        return float(event(y)), y

    lo, hi = 0.0, dt
    g_lo = float(event(start))
    g_hi, y_hi = value(hi)
    side = 0
    for _ in range(EVENT_ITERATIONS):
        if hi - lo <= 1e-14 * (t_start + hi):
            return hi, y_hi
        c = hi - g_hi * (hi - lo) / (g_hi - g_lo)
        if not lo < c < hi:
            c = 0.5 * (lo + hi)
        g_c, y_c = value(c)
        if g_c >= 0.0:
            hi, g_hi, y_hi = c, g_c, y_c
            if side == 1:
                g_lo *= 0.5
            side = 1
        else:
            lo, g_lo = c, g_c
            if side == -1:
                g_hi *= 0.5
            side = -1
        if g_c == 0.0:
            return hi, y_hi
    raise SolverError(f"{what} could not be located (regula falsi did not converge)")
