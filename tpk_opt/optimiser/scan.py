"""The best safe opening by a scan: the method behind every row IPOPT cannot settle.

When IPOPT fails (infeasible from a warm start, iteration limit) or ends at a
point no constraint explains (a local maximum of the exit speed below the
target, see :mod:`tpk_opt.optimiser.methods`), the setting is found directly
on the same RK4 discretisation: :data:`SCAN_POINTS` openings spaced
geometrically from :data:`~tpk_opt.optimiser.setting.MIN_OPENING` to the open valve,
all evaluated in one mapped call (exact exit and peak); among the safe
ones (exit, peak overload under the limit) the one closest to the target
wins, and a boundary with an unsafe neighbour is located by regula falsi. The
status says which case holds (see :class:`tpk_opt.core.status.Status`):

* ``ok`` -- a scanned or bisected opening meets the target;
* ``valve-limited`` -- the open valve is the fastest safe opening, short of the target;
* ``overload-limited`` -- the fastest safe opening is at the overload limit;
* ``closure-limited`` -- even the smallest opening is over the limit, or too fast;
* ``speed-limited`` -- the fastest safe opening is an interior maximum of the speed;
* ``None`` when no opening gets the vehicle out (the caller decides: no-exit).

(:func:`tpk_opt.optimiser.setting.classify` words the message of every status.)
"""
import numpy as np

from tpk_opt.core.status import SPEED_TOLERANCE_MPS, Status
from tpk_opt.designpath.discretisation import T_REF_S
from tpk_opt.designpath.graph import ROW

#: Openings scanned, geometrically spaced from the smallest opening to 1.
SCAN_POINTS = 97
#: Most regula-falsi steps on a safe/unsafe boundary or the target (a bracket of 2**-24 of its
#: width is far below one motor step, about 2e-4 of the opening); most end in a handful.
BISECTIONS = 24
#: How close under the limit a located overload boundary is [g] (far below the stated 0.01 g margin).
BOUNDARY_TOL_G = 1e-6


def _shots(shooter, openings, par, tau=1.0):
    cols = np.repeat(np.asarray(par, float)[:, None], len(openings), axis=1)
    return shooter.shots(np.asarray(openings, float), np.full(len(openings), tau), cols)


def _safe(shot, n_max):
    return shot is not None and shot.peak_overload_g <= n_max


def regula_falsi(evaluate, a_neg, g_neg, a_pos, g_pos, done):
    """Regula falsi (Illinois variant) on a bracket with ``g(a_neg) <= 0 < g(a_pos)`` (either order).

    ``evaluate(a)`` returns ``(g, result)``, ``g`` None where the function is undefined (the point
    then counts as the positive side and the next step bisects). Returns ``(a, result)`` of the first
    point with ``done(g)``, else of the last point on the non-positive side after at most
    :data:`BISECTIONS` steps or once the bracket is ``2**-BISECTIONS`` of its width (``result`` is
    None if that side never moved).
    """
    best, side, width = None, 0, abs(a_pos - a_neg)
    for _ in range(BISECTIONS):
        a = 0.5 * (a_neg + a_pos)
        if g_pos is not None and g_pos > g_neg:
            t = -g_neg / (g_pos - g_neg)
            if 1e-3 < t < 1.0 - 1e-3:
                a = a_neg + t * (a_pos - a_neg)
        g, result = evaluate(a)
        if g is not None and done(g):
            return a, result
        if g is not None and g <= 0.0:
            a_neg, g_neg, best = a, g, result
            if side == -1 and g_pos is not None:  # the same side twice: halve the other's value
                g_pos *= 0.5
            side = -1
        else:
            a_pos, g_pos = a, g
            if side == 1:
                g_neg *= 0.5
            side = 1
        if abs(a_pos - a_neg) <= width * 2.0 ** -BISECTIONS:
            break
    return a_neg, best


def _boundary(shooter, par, safe_a, safe_shot, unsafe_a, unsafe_shot, n_max):
    """The largest safe opening between a safe and an unsafe one (to 1e-6 g of the limit), and its results."""
    tau = [safe_shot.exit_time_s / T_REF_S]

    def evaluate(a):
        shot = _shots(shooter, [a], par, tau[0])[0]
        if shot is None:
            return None, None
        tau[0] = shot.exit_time_s / T_REF_S
        return shot.peak_overload_g - n_max, shot

    lo, shot = regula_falsi(evaluate, safe_a, safe_shot.peak_overload_g - n_max, unsafe_a,
                         None if unsafe_shot is None else unsafe_shot.peak_overload_g - n_max,
                         lambda g: -BOUNDARY_TOL_G <= g <= 0.0)
    return lo, safe_shot if shot is None else shot


def _target_crossing(shooter, par, a_lo, f_lo, a_hi, f_hi, v_t):
    """An opening between two safe ones whose speeds bracket the target (to a tenth of the
    tolerance, else the closest one found)."""
    found = [(a_lo, f_lo), (a_hi, f_hi)]

    def evaluate(a):
        shot = _shots(shooter, [a], par, found[-1][1].exit_time_s / T_REF_S)[0]
        if shot is None:
            return None, None
        found.append((a, shot))
        return shot.exit_speed_mps - v_t, shot

    (a_neg, f_neg), (a_pos, f_pos) = sorted(found, key=lambda item: item[1].exit_speed_mps)
    regula_falsi(evaluate, a_neg, f_neg.exit_speed_mps - v_t, a_pos, f_pos.exit_speed_mps - v_t,
              lambda g: abs(g) <= 0.1 * SPEED_TOLERANCE_MPS)
    return min(found, key=lambda item: abs(item[1].exit_speed_mps - v_t))


def best_safe_opening(shooter, par, min_opening):
    """``(status, opening, figures)`` of the best safe opening, or ``(None, None, None)``.

    Parameters
    ----------
    shooter : tpk_opt.designpath.shooting.Shooter
    par : sequence of float
        The row's NLP parameters (in the order of :class:`tpk_opt.designpath.graph.RowParameters`).
    min_opening : float
        Smallest opening considered [-].
    """
    v_t, n_max = float(par[ROW.target_speed_mps]), float(par[ROW.max_overload_g])
    openings = np.geomspace(min_opening, 1.0, SCAN_POINTS)
    shots = _shots(shooter, openings, par)
    safe = [i for i, f in enumerate(shots) if _safe(f, n_max)]
    if not any(f is not None for f in shots):
        return None, None, None
    if not safe:  # even the most closed opening that exits is over the limit
        first = next(i for i, f in enumerate(shots) if f is not None)
        return Status.CLOSURE_LIMITED, float(openings[first]), shots[first]
    # a pair of neighbouring safe openings on both sides of the target: the target is reachable
    for i in safe:
        j = i + 1
        if j in safe and (shots[i].exit_speed_mps - v_t) * (shots[j].exit_speed_mps - v_t) <= 0:
            a, shot = _target_crossing(shooter, par, openings[i], shots[i], openings[j], shots[j], v_t)
            if abs(shot.exit_speed_mps - v_t) <= SPEED_TOLERANCE_MPS:
                return Status.OK, float(a), shot
    k = min(safe, key=lambda i: abs(shots[i].exit_speed_mps - v_t))
    if shots[k].exit_speed_mps > v_t:
        return Status.CLOSURE_LIMITED, float(openings[k]), shots[k]
    if k == len(openings) - 1:
        return Status.VALVE_LIMITED, 1.0, shots[k]
    if not _safe(shots[k + 1], n_max):
        a, shot = _boundary(shooter, par, openings[k], shots[k], openings[k + 1], shots[k + 1], n_max)
        return Status.OVERLOAD_LIMITED, float(a), shot
    return Status.SPEED_LIMITED, float(openings[k]), shots[k]
