"""The tolerance box of a launcher: which parameters are uncertain, by how much, its corners, their laws.

``[tolerances]`` holds symmetric deltas of the cylinder air temperature, the
cylinder charge, the vehicle mass, the discharge coefficient and the friction
force and the main valve's opening time (a corner per sign of each non-zero delta: 16 for the
defaults, whose friction and opening time are known exactly), and of the motor steps. Pure
functions of a :class:`~tpk_opt.config.params.Launcher`.
"""
import itertools
from typing import NamedTuple

from tpk_opt.config.keys import ADDED_KEYS, UNCERTAIN_KEYS, USER_PARAMETERS


class Toleranced(NamedTuple):
    """A toleranced parameter: its configuration key, its SI name in the model's parameter vector
    and the factor to SI."""

    key: str
    si_name: str
    to_si: float


def _toleranced(key: str) -> Toleranced:
    si_name, to_si = USER_PARAMETERS[key]
    if si_name is None:  # the stroke (no entry of the model's parameter vector) is no toleranced key
        raise ValueError(f"{key}: a toleranced key must be a parameter of the model")
    return Toleranced(key, si_name, to_si)


#: The toleranced parameters, in the order of their corners.
TOLERANCED = tuple(_toleranced(name) for name in UNCERTAIN_KEYS)


def toleranced(launcher):
    """The toleranced parameters of a launcher: :data:`TOLERANCED` but a key added after the seed's
    (:data:`~tpk_opt.config.keys.ADDED_KEYS`: the opening time) whose delta and standard deviation are
    0 (it then takes the launcher's value everywhere, and the corners, the draws of a seed and
    their order are those from before the key)."""
    return tuple(t for t in TOLERANCED if ("tolerances", t.key) not in ADDED_KEYS
                 or launcher.tolerance(t.key) > 0 or launcher.uncertainty(t.key) > 0)


def corners(launcher, air_temperature_k=None):
    """The corners of the tolerance box as physics overrides (SI names); a parameter whose delta is
    0 takes its nominal value in every corner (no repeated corners).

    Parameters
    ----------
    launcher : Launcher
    air_temperature_k : float, optional
        Nominal air temperature [K] (a 2-D table's row); default the launcher's.

    Returns
    -------
    list of dict
        ``{SI name: value}`` per corner, e.g. ``{"air_temperature_k": 278.15, ...}``.
    """
    nominal = {"air_temperature_k": launcher.air_temperature_k if air_temperature_k is None else air_temperature_k}
    out = []
    axes = toleranced(launcher)
    for signs in itertools.product((-1.0, 1.0), repeat=len(axes)):
        corner = {}
        for sign, (field, si, factor) in zip(signs, axes):
            centre = nominal.get(field, getattr(launcher, field))
            corner[si] = (centre + sign * launcher.tolerance(field)) * factor
        if corner not in out:
            out.append(corner)
    return out


def step_range(steps, tolerance, top):
    """The step counts the motor may end up at: ``steps`` +- ``tolerance`` within ``0 ... top``."""
    return sorted({min(max(steps + d, 0), top) for d in (-tolerance, 0, tolerance)})


def distributions(launcher):
    """What Monte Carlo and reliability draw, per toleranced parameter (config field names).

    Returns
    -------
    dict
        ``field -> ("uniform", nominal, delta)`` (over the tolerance box: the default, and
        ``delta`` may be 0: the nominal value) or ``("normal", nominal, std)`` where
        ``[uncertainty]`` gives the parameter a standard deviation.
    """
    out = {}
    for field, _, _ in toleranced(launcher):
        std, nominal, delta = launcher.uncertainty(field), getattr(launcher, field), launcher.tolerance(field)
        out[field] = ("normal", nominal, std) if std > 0 else ("uniform", nominal, delta)
    return out
