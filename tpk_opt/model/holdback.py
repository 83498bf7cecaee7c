"""The holdback's hold: the vehicle on its stops, the chamber filling, until the latch lets go.

A launcher with a release force ``R`` (``release_force_n`` > 0) keeps the vehicle on its stops
until the net gas force on the piston ``(P2 - P_out) F_p`` reaches ``R``
(:func:`tpk_opt.model.dynamics.acceleration`). The adaptive simulation integrates that hold on its
own, with a latch that never lets go (:func:`tpk_opt.model.dynamics.held`: the vehicle's
acceleration is 0, the right-hand side smooth), and places the release exactly, as an event:
the first sample at which the margin ``(P2 - P_out) F_p - R``
(:func:`tpk_opt.model.dynamics.release_margin`) is no longer negative brackets it, and the
Illinois variant of regula falsi on the margin narrows the bracket to round-off
(:func:`tpk_opt.model.events.locate`). The motion then
starts from the state at the release with the latch gone
(:func:`tpk_opt.model.dynamics.released`), so no integrator step ever crosses the jump of the
acceleration from 0 to ``(R - F_f) / m``.
"""
import numpy as np

from tpk_opt.core.backend import call_columns
from tpk_opt.model import events
from tpk_opt.model.dynamics import held, release_margin


def margins(run, ys, p):
    """The release margin ``(P2 - P_out) F_p - R`` [N] at the scaled states ``ys`` (columns) of a
    launch ``run`` (:class:`tpk_opt.model.simulate._Launch`) with the parameters ``p``."""
    model = run.model
    s = ys * run.scale[:, None]
    p2 = call_columns(model.histories, s, np.asarray(p, float))[model.HISTORY_OUTPUTS.index("p2_pa")]
    return release_margin(model.geometry, s, p, np.asarray(p2, float).ravel())


def holds(run, p):
    """True when the latch holds the vehicle at ignition (a release force above the initial net
    pressure force, which is 0: the chamber starts at the outboard pressure)."""
    return bool(margins(run, run.y0[:, None], p)[0] < 0.0)


def find_release(run, p, max_time_s, samples):
    """The hold of a launch: ``(times, states, let_go)``.

    Parameters
    ----------
    run : tpk_opt.model.simulate._Launch
        The launch (its integrators, scale and initial state).
    p : list of float
        The launch's parameter vector, with its release force.
    max_time_s : float
        The longest hold searched [s] (the launch's time limit).
    samples : int
        Samples of each search segment.

    Returns
    -------
    times : ndarray
        Times [s] of the hold's samples, from 0; the last is the release where the latch lets go.
    states : ndarray
        The scaled states there (one column per time).
    let_go : bool
        False when the margin stays negative up to ``max_time_s`` (the cylinder and the chamber
        level off below the release force: the vehicle never leaves).
    """
    p_held = held(p)
    t0, y, horizon = 0.0, run.y0, run.horizon_guess()
    times, states = [np.zeros(1)], [run.y0[:, None]]
    while t0 < max_time_s:
        ys = run.samples(y, horizon, p_held)
        dt = horizon / samples
        above = np.nonzero(margins(run, ys, p) >= 0.0)[0]
        if above.size:
            k = above[0]
            times.append(t0 + dt * np.arange(1, k + 1))
            states.append(ys[:, :k])
            start = y if k == 0 else ys[:, k - 1]
            t_start = t0 + k * dt
            delta, y_release = events.locate(run, start, t_start, dt, p_held,
                                             lambda y: margins(run, y[:, None], p)[0], "the holdback's release")
            times.append(np.array([t_start + delta]))
            states.append(y_release[:, None])
            return np.concatenate(times), np.hstack(states), True
        times.append(t0 + dt * np.arange(1, samples + 1))
        states.append(ys)
        t0, y, horizon = t0 + horizon, ys[:, -1], 2.0 * horizon
    return np.concatenate(times), np.hstack(states), False
