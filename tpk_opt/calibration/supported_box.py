"""The tolerance box and uncertainty that a fit to firings supports, as a configuration.

For a fitted key with an axis in the box (``[tolerances]``/``[uncertainty]``: temperature, charge,
mass, discharge coefficient, friction, opening time) the standard deviation is the fit's standard
error and the half-width the larger distance of its 95 % interval's ends from the value. The
full-open area has no axis of its own, but the flow sees only ``mu A``: its relative half-width and
standard error are added in quadrature to the discharge coefficient's (unless the coefficient is
fitted too). Other fitted keys (the stroke, geometry) have no axis: they are fixed at the fit, and
the configuration says so in a comment. ``montecarlo``, ``reliability`` and ``table --robust`` then
use what the firings support.
"""
import math

from tpk_opt.config.keys import UNCERTAIN_KEYS
from tpk_opt.core.errors import InputError


def _half_width(result, key):
    lo, hi = result.ci95[key]
    value = result.fitted[key]
    return max(value - lo, hi - value)


def box_room(launcher, key, value=None):
    """The largest half-width of the key's tolerance box at ``value`` (default the launcher's) that
    stays in its valid range (friction's box may touch 0, the others stay strictly inside)."""
    low, high = launcher._uncertain_ranges()[key]
    value = getattr(launcher, key) if value is None else value
    room = value - low if key == "friction_force_n" else (value - low) * (1 - 1e-9)
    if high is not None:
        room = min(room, high - value)
    return max(room, 0.0)


def _inside(launcher, key, half):
    """The largest half-width not above ``half`` whose box stays in the key's valid range."""
    return min(half, box_room(launcher, key))


def supported_configuration(result):
    """``(launcher, notes)``: the fitted launcher with the box and uncertainty the fit supports, and one
    line per decision (what each fitted key contributes).

    Raises
    ------
    InputError
        The fit has no standard errors (not identifiable, no degrees of freedom, or failed).
    """
    missing = [k for k, v in result.standard_errors.items() if v is None and k not in result.binding]
    if not result.success or missing:
        raise InputError(f"--uncertainty-out: the fit gives no standard error of {', '.join(missing) or 'its keys'} "
                         f"(status {result.status}: {result.message})")
    la, notes, changes = result.launcher, [], {}
    for key, se in result.standard_errors.items():
        if key in result.binding:
            notes.append(f"{key}: held at a bound of the search, no interval: not carried into the box")
            continue
        half = _half_width(result, key)
        if key in UNCERTAIN_KEYS:
            width = _inside(la, key, half)
            changes[f"tolerance_{key}"], changes[f"uncertainty_{key}"] = width, se
            notes.append(f"{key}: s.e. {se:.4g}, tolerance +-{width:.4g} (95 % interval"
                         + (")" if width == half else f" +-{half:.4g}, cut to stay in the valid range)"))
        elif key == "valve_area_max_mm2" and "discharge_coefficient" not in result.fitted:
            mu, rel_half, rel_se = la.discharge_coefficient, half / result.fitted[key], se / result.fitted[key]
            tol = math.hypot(la.tolerance("discharge_coefficient"), mu * rel_half)
            width = changes["tolerance_discharge_coefficient"] = _inside(la, "discharge_coefficient", tol)
            sd = la.uncertainty("discharge_coefficient")
            if sd > 0:
                changes["uncertainty_discharge_coefficient"] = math.hypot(sd, mu * rel_se)
            notes.append(f"valve_area_max_mm2: s.e. {se:.4g} mm2 ({rel_se:.3%}); the flow sees mu*A only, so its "
                         f"95 % half-width ({rel_half:.3%}) widens tolerances.discharge_coefficient to {width:.4g}"
                         + ("" if width == tol else f" (+-{tol:.4g}, cut to stay in the valid range: the box "
                                                    "understates the area's uncertainty)")
                         + ("" if sd > 0 else "; uncertainty.discharge_coefficient stays 0: uniform over the box"))
        else:
            notes.append(f"{key}: s.e. {se:.4g}: no axis in the tolerance box, fixed at the fit")
    return la.replace(**changes), notes


def configuration_text(launcher, notes, source):
    """The configuration as TOML, headed by the notes as comments."""
    head = [f"# Fitted by tpk-opt calibrate to {source}."] + [f"# {n}" for n in notes]
    return "\n".join(head) + "\n" + launcher.to_toml()
