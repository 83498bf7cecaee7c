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
    found = events.search(run, run.y0, 0.0, run.horizon_guess(), p_held, {"release": lambda ys: margins(run, ys, p)},
                          samples, max_time_s)
    times, states = [np.zeros(1), *found.times], [run.y0[:, None], *found.states]
    if not found.names:
        return np.concatenate(times), np.hstack(states), False
    delta, y_release = events.locate(run, found.before, found.t_before, found.dt, p_held,
                                     lambda y: margins(run, y[:, None], p)[0], "the holdback's release")
    times.append(np.array([found.t_before + delta]))
    states.append(y_release[:, None])
    return np.concatenate(times), np.hstack(states), True
