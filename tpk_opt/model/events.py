"""Events of an adaptive launch placed exactly: where a function of the state changes sign.

The simulation integrates each phase of a launch with one smooth right-hand side (the hold on the
stops, the motion, a vehicle sliding back or at rest in the tube) and places the switch between
phases as an event: the first output sample at which the event function is no longer negative
brackets it, and the Illinois variant of regula falsi narrows the bracket to round-off, each
iterate one integrator call from the sample before. No integrator step crosses a switch.
"""
from tpk_opt.core.errors import SolverError

#: Largest number of regula-falsi iterations that place an event between two samples.
EVENT_ITERATIONS = 100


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
