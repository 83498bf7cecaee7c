"""The carrier's contract: its units and the rule by which it sets the valve between rows.

The carrier's firmware works in whole millimetres of depth, whole tenths of a kelvin of air
temperature and whole motor steps, in integer arithmetic. This module is the one place that
says so; the builder (:mod:`tpk_opt.tables.table`, :mod:`~tpk_opt.tables.refine`,
:mod:`~tpk_opt.tables.refine_2d`), the gate (:mod:`tpk_opt.gate`), the export
(:mod:`tpk_opt.deliverables.firmware`, :mod:`~tpk_opt.deliverables.firmware_2d`, whose C
mirrors these functions) call it:

* the units (:data:`MM_PER_M`, :data:`DK_PER_K`), a row's depth and air temperature in them
  (:func:`depth_mm`, :func:`temperature_dk`: ``None`` where a value is not whole), their inverses
  (:func:`mm_to_m`, :func:`dk_to_k`) and the rounding of any value to them
  (:func:`round_depth_m`, :func:`floor_depth_m`, :func:`round_temperature_k`);
* the rule between rows (:data:`INTERPOLATION`): linear in depth between two rows
  (:func:`carrier_steps`), bilinear in a cell of a 2-D table (:func:`carrier_steps_2d`), with
  the weights the do-not-fire rule reads (:func:`linear_weights`, :func:`bilinear_weights`),
  rounded half up exactly (:func:`round_half_up`);
* the midpoint between two rows or columns (:func:`midpoint`, :func:`midpoint_depth_m`), and the
  staircase the rule makes between them (:func:`stairs`: each step count's first and last unit).

Which launcher the carrier's table is for is the contract's other half, in
:mod:`tpk_opt.config.digest` (a function of the configuration, not of the units): the one
configuration digest that the header, the JSON export, the report and the check record state.
"""
import math

import numpy as np

#: Row depths are whole millimetres and air temperatures whole tenths of a kelvin: the units the
#: carrier's firmware works in, so the rule the gate certifies between rows is the one the carrier
#: applies (:data:`tpk_opt.config.tablefile.FORMAT_VERSION` 4). Millimetres per metre [mm/m].
MM_PER_M = 1000
#: Tenths of a kelvin per kelvin [dK/K].
DK_PER_K = 10
#: How the carrier is assumed to set the valve between two rows (recorded in every table's
#: ``meta.interpolation``; the gate and the export refuse a table that assumes another rule).
INTERPOLATION = ("motor_steps interpolated linearly in depth [mm] between neighbouring rows "
                 "(bilinearly in depth [mm] and air temperature [0.1 K] in a 2-D table), rounded half up to "
                 "whole steps in integer arithmetic")


# ----------------------------------------------------------------------------- units
def _whole(value, per_unit):
    """``value * per_unit`` as an int if it is whole (to 1e-6 of a unit), else ``None``."""
    scaled = value * per_unit
    whole = int(math.floor(scaled + 0.5))
    return whole if abs(scaled - whole) <= 1e-6 else None


def depth_mm(depth_m):
    """A row depth in the carrier's unit.

    Parameters
    ----------
    depth_m : float
        Depth [m].

    Returns
    -------
    int or None
        The depth [mm], ``None`` where it is not a whole millimetre (to 1e-6 mm).
    """
    return _whole(depth_m, MM_PER_M)


def temperature_dk(temperature_k):
    """A row's air temperature in the carrier's unit.

    Parameters
    ----------
    temperature_k : float
        Air temperature [K].

    Returns
    -------
    int or None
        The temperature [0.1 K], ``None`` where it is not a whole tenth of a kelvin (to 1e-6 of one).
    """
    return _whole(temperature_k, DK_PER_K)


def mm_to_m(depth_mm):
    """The inverse of :func:`depth_mm`: a whole depth [mm] in metres (a float, exact to the last bit
    of the quotient).

    Parameters
    ----------
    depth_mm : int
        Depth [mm] (any integer type).

    Returns
    -------
    float
        Depth [m].
    """
    return float(depth_mm) / MM_PER_M


def dk_to_k(temperature_dk):
    """The inverse of :func:`temperature_dk`: a whole air temperature [0.1 K] in kelvin.

    Parameters
    ----------
    temperature_dk : int
        Air temperature [0.1 K] (any integer type).

    Returns
    -------
    float
        Air temperature [K].
    """
    return float(temperature_dk) / DK_PER_K


def round_depth_m(depth_m):
    """A depth rounded to the nearest whole millimetre (a half up), in metres.

    Parameters
    ----------
    depth_m : float or ndarray
        Depth(s) [m].

    Returns
    -------
    float or ndarray
        The rounded depth(s) [m], elementwise for an array.
    """
    if isinstance(depth_m, np.ndarray):
        return np.floor(depth_m * MM_PER_M + 0.5) / MM_PER_M
    return math.floor(depth_m * MM_PER_M + 0.5) / MM_PER_M


def floor_depth_m(depth_m):
    """A depth moved to the whole millimetre at or above it (the shallower one), in metres.

    Parameters
    ----------
    depth_m : float
        Depth [m].

    Returns
    -------
    float
        Depth [m], a whole millimetre.
    """
    return math.floor(depth_m * MM_PER_M) / MM_PER_M


def round_temperature_k(temperature_k):
    """An air temperature rounded to the nearest tenth of a kelvin (a half up), in kelvin.

    Parameters
    ----------
    temperature_k : float
        Air temperature [K].

    Returns
    -------
    float
        Air temperature [K], a whole tenth of a kelvin.
    """
    return math.floor(temperature_k * DK_PER_K + 0.5) / DK_PER_K


# ----------------------------------------------------------------------------- the rule between rows
def round_half_up(num, den):
    """``num / den`` rounded half up, exactly: ``floor((2 num + den) / (2 den))``.

    Parameters
    ----------
    num, den : int
        Integers, ``den > 0``.

    Returns
    -------
    int
    """
    return (2 * num + den) // (2 * den)


def midpoint(a, b):
    """The carrier's point between two rows (or two columns): the whole unit at the middle of ``a``
    and ``b``, the lower of the two middle ones where ``a + b`` is odd (the shallower millimetre, the
    colder tenth of a kelvin).

    Parameters
    ----------
    a, b : int
        Whole carrier units (depths [mm] or air temperatures [0.1 K]).

    Returns
    -------
    int
        ``floor((a + b) / 2)``.
    """
    return (a + b) // 2


def midpoint_depth_m(depth_a_m, depth_b_m):
    """:func:`midpoint` of two row depths given in metres (whole millimetres).

    Parameters
    ----------
    depth_a_m, depth_b_m : float
        Row depths [m], whole millimetres.

    Returns
    -------
    float
        The midpoint's depth [m], a whole millimetre.
    """
    return mm_to_m(midpoint(depth_mm(depth_a_m), depth_mm(depth_b_m)))


def linear_weights(x, x_a, x_b):
    """The weights of the rows at ``x_a`` and ``x_b`` in :func:`carrier_steps` at ``x`` (integers, their
    sum ``x_b - x_a``): what :func:`tpk_opt.core.status.withholds_fire` reads.

    Parameters
    ----------
    x, x_a, x_b : int
        Whole carrier units, ``x_a <= x <= x_b``.

    Returns
    -------
    (int, int)
        ``(x_b - x, x - x_a)``.
    """
    return x_b - x, x - x_a


def bilinear_weights(d, t, d_a, d_b, t_a, t_b):
    """The weights of the four rows of a cell in :func:`carrier_steps_2d` at ``(d, t)`` (integers, their
    sum ``(d_b - d_a)(t_b - t_a)``).

    Parameters
    ----------
    d, d_a, d_b : int
        Depths [mm].
    t, t_a, t_b : int
        Air temperatures [0.1 K].

    Returns
    -------
    tuple of int
        The weights of the rows at ``(d_a, t_a)``, ``(d_a, t_b)``, ``(d_b, t_a)``, ``(d_b, t_b)``.
    """
    return (d_b - d) * (t_b - t), (d_b - d) * (t - t_a), (d - d_a) * (t_b - t), (d - d_a) * (t - t_a)


def carrier_steps(x, x_a, steps_a, x_b, steps_b, rounded=True):
    """The motor steps the carrier applies at ``x`` between two rows (:data:`INTERPOLATION`).

    Linear between ``(x_a, steps_a)`` and ``(x_b, steps_b)``, rounded half up, in exact integer
    arithmetic: ``steps_a + floor((2 (steps_b - steps_a) (x - x_a) + D) / (2 D))`` with
    ``D = x_b - x_a``. :mod:`tpk_opt.deliverables.firmware` exports the same rule in C.

    Parameters
    ----------
    x, x_a, x_b : int
        Whole carrier units: depths [mm], or air temperatures [0.1 K] along a row depth of a 2-D
        table; ``x_a < x_b``.
    steps_a, steps_b : int
        The rows' motor steps [-].
    rounded : bool
        ``False``: the interpolation before the rounding (a float).

    Returns
    -------
    int or float
        Motor steps [-].
    """
    num, span = (steps_b - steps_a) * (x - x_a), x_b - x_a
    return steps_a + (round_half_up(num, span) if rounded else num / span)


def carrier_steps_2d(d, t, d_a, d_b, t_a, t_b, s_aa, s_ab, s_ba, s_bb, rounded=True):
    """The motor steps the carrier applies in the cell ``[d_a, d_b] x [t_a, t_b]`` of a 2-D table.

    Bilinear (:func:`bilinear_weights`), rounded half up, in exact integer arithmetic (on a cell
    edge it is :func:`carrier_steps`). :mod:`tpk_opt.deliverables.firmware_2d` exports the same
    rule in C.

    Parameters
    ----------
    d, d_a, d_b : int
        Depths [mm], ``d_a < d_b``.
    t, t_a, t_b : int
        Air temperatures [0.1 K], ``t_a < t_b``.
    s_aa, s_ab, s_ba, s_bb : int
        The rows' motor steps at ``(d_a, t_a)``, ``(d_a, t_b)``, ``(d_b, t_a)``, ``(d_b, t_b)`` [-].
    rounded : bool
        ``False``: the interpolation before the rounding (a float).

    Returns
    -------
    int or float
        Motor steps [-].
    """
    w_aa, w_ab, w_ba, w_bb = bilinear_weights(d, t, d_a, d_b, t_a, t_b)
    num = s_aa * w_aa + s_ab * w_ab + s_ba * w_ba + s_bb * w_bb
    den = (d_b - d_a) * (t_b - t_a)
    return round_half_up(num, den) if rounded else num / den


def stairs(x_a, steps_a, x_b, steps_b):
    """The carrier's staircase between two rows: every step count it applies on ``[x_a, x_b]`` with the
    first and the last whole unit where it applies it (:func:`carrier_steps`).

    The rule is monotone in ``x``, so each count's first unit is found by bisection on the rule itself
    (exactly what the carrier applies); the cost grows with the number of counts, not of units.

    Parameters
    ----------
    x_a, x_b : int
        Whole carrier units (depths [mm] or air temperatures [0.1 K]), ``x_a < x_b``.
    steps_a, steps_b : int
        The rows' motor steps [-].

    Returns
    -------
    list of (int, int, int)
        ``(steps, first, last)`` in the order of ``x`` (``first <= last``, both in ``[x_a, x_b]``).
    """
    if steps_a == steps_b:
        return [(steps_a, x_a, x_b)]
    rising = steps_b > steps_a

    def reached(k, x):
        got = carrier_steps(x, x_a, steps_a, x_b, steps_b)
        return got >= k if rising else got <= k

    def first(k):  # the first unit at which the rule has reached k (in its direction), else x_b + 1
        lo, hi = x_a, x_b
        while lo <= hi:
            mid = (lo + hi) // 2
            if reached(k, mid):
                hi = mid - 1
            else:
                lo = mid + 1
        return lo

    step = 1 if rising else -1
    out = []
    for k in range(steps_a, steps_b + step, step):
        lo, hi = first(k), first(k + step) - 1
        if lo <= hi:
            out.append((k, lo, hi))
    return out
