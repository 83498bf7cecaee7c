"""The best safe opening by a scan: the method behind every row IPOPT cannot settle.

When IPOPT fails (infeasible from a warm start, iteration limit) or ends at a
point no constraint explains (a local maximum of the exit speed below the
target, see :mod:`tpk_opt.methods`), the setting is found directly
on the same RK4 discretisation: :data:`SCAN_POINTS` openings spaced
geometrically from :data:`~tpk_opt.setting.MIN_OPENING` to the open valve,
all evaluated in one mapped call (exact exit, Hermite peak); among the safe
ones (exit, peak overload under the limit) the one closest to the target
wins, and a boundary with an unsafe neighbour is located by bisection. The
status says which case holds (see :class:`tpk_opt.status.Status`):

* ``ok`` -- a scanned or bisected opening meets the target;
* ``valve-limited`` -- the open valve is the fastest safe opening, short of the target;
* ``overload-limited`` -- the fastest safe opening is at the overload limit;
* ``closure-limited`` -- even the smallest opening is over the limit, or too fast;
* ``speed-limited`` -- the fastest safe opening is an interior maximum of the speed;
* ``None`` when no opening gets the vehicle out (the caller decides: no-exit).

(:func:`tpk_opt.setting.classify` words the message of every status.)
"""
import numpy as np

from .shooting import ROW, T_REF_S
from .status import SPEED_TOLERANCE_MPS, Status

#: Openings scanned, geometrically spaced from the smallest opening to 1.
SCAN_POINTS = 97
#: Bisection steps on a safe/unsafe boundary or the target (width 2**-24 of the bracket: far below
#: one motor step, about 2e-4 of the opening).
BISECTIONS = 24


def _shots(shooter, openings, par, tau=1.0):
    cols = np.repeat(np.asarray(par, float)[:, None], len(openings), axis=1)
    return shooter.shots(np.asarray(openings, float), np.full(len(openings), tau), cols)


def _safe(shot, n_max):
    return shot is not None and shot.peak_overload_g <= n_max


def _boundary(shooter, par, safe_a, safe_shot, unsafe_a, n_max):
    """The largest safe opening between a safe and an unsafe one, and its results."""
    lo, hi, best = safe_a, unsafe_a, safe_shot
    for _ in range(BISECTIONS):
        mid = 0.5 * (lo + hi)
        shot = _shots(shooter, [mid], par, best.exit_time_s / T_REF_S)[0]
        if _safe(shot, n_max):
            lo, best = mid, shot
        else:
            hi = mid
    return lo, best


def _target_crossing(shooter, par, a_lo, f_lo, a_hi, v_t):
    """An opening between two safe ones whose speeds bracket the target (bisection)."""
    best = (a_lo, f_lo)
    below = f_lo.exit_speed_mps < v_t
    for _ in range(BISECTIONS):
        mid = 0.5 * (a_lo + a_hi)
        shot = _shots(shooter, [mid], par, best[1].exit_time_s / T_REF_S)[0]
        if shot is None:
            break
        best = (mid, shot)
        if abs(shot.exit_speed_mps - v_t) <= 0.1 * SPEED_TOLERANCE_MPS:
            break
        if (shot.exit_speed_mps < v_t) == below:
            a_lo = mid
        else:
            a_hi = mid
    return best


def best_safe_opening(shooter, par, min_opening):
    """``(status, opening, figures)`` of the best safe opening, or ``(None, None, None)``.

    Parameters
    ----------
    shooter : tpk_opt.shooting.Shooter
    par : sequence of float
        The row's NLP parameters (in the order of :class:`tpk_opt.shooting.RowParameters`).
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
            a, shot = _target_crossing(shooter, par, openings[i], shots[i], openings[j], v_t)
            if abs(shot.exit_speed_mps - v_t) <= SPEED_TOLERANCE_MPS:
                return Status.OK, float(a), shot
    k = min(safe, key=lambda i: abs(shots[i].exit_speed_mps - v_t))
    if shots[k].exit_speed_mps > v_t:
        return Status.CLOSURE_LIMITED, float(openings[k]), shots[k]
    if k == len(openings) - 1:
        return Status.VALVE_LIMITED, 1.0, shots[k]
    if not _safe(shots[k + 1], n_max):
        a, shot = _boundary(shooter, par, openings[k], shots[k], openings[k + 1], n_max)
        return Status.OVERLOAD_LIMITED, float(a), shot
    return Status.SPEED_LIMITED, float(openings[k]), shots[k]
