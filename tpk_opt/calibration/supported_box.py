"""The tolerance box and uncertainty that a fit to firings supports, as a configuration.

The box is never narrower than what the firings support: it holds every fitted key's 95 % interval.

* A fitted key with an axis in the box (``[tolerances]``/``[uncertainty]``: temperature, charge, mass,
  discharge coefficient, friction, opening time, release force): the half-width is the larger
  distance of its interval's ends from the value, and the standard deviation its standard error.
  Where that box would leave the key's valid range (a friction of 100 N whose interval is [0, 400] N),
  the box is the interval itself, centred on its midpoint (200 +- 200 N), and the configuration's
  value is that midpoint; where a normal of the standard error would reach outside the valid range,
  the draws are uniform over the box (``[uncertainty]`` 0).
* The full-open area has no axis of its own, but the flow sees only ``mu A``: its relative half-width
  and standard error are added in quadrature to the discharge coefficient's (unless the coefficient
  is fitted too). Where that box would pass ``mu = 1``, nothing is written: a cut box would
  understate the area's uncertainty.
* Other fitted keys (the stroke, geometry) have no axis: they are fixed at the fit, and the
  configuration says so in a comment.

Nothing is written for a fit that is not ``ok``, that gives a key no interval, or whose interval of
a key reaches a bound of the search (the firings do not bound the key there: the true interval is
wider than the one shown). ``montecarlo``, ``reliability`` and ``table --robust`` then use what the
firings support.
"""
import math

from tpk_opt.calibration.least_squares import valid_range
from tpk_opt.config.keys import UNCERTAIN_KEYS
from tpk_opt.core.errors import InputError

#: Standard deviations within which a normal about the value must stay in the valid range
#: (the configuration's own rule for ``[uncertainty]``).
NORMAL_REACH = 6.0


def _half_width(result, key):
    lo, hi = result.ci95[key]
    value = result.fitted[key]
    return max(value - lo, hi - value)


def box_room(launcher, key, value=None):
    """The largest half-width of the key's tolerance box at ``value`` (default the launcher's) that
    stays in its valid range (friction's box may touch 0, the others stay strictly inside)."""
    low, high = launcher._uncertain_ranges()[key]
    value = getattr(launcher, key) if value is None else value
    edge = key in ("friction_force_n", "opening_time_s", "release_force_n")
    room = value - low if edge else (value - low) * (1 - 1e-9)
    if high is not None:
        room = min(room, high - value)
    return max(room, 0.0)


def _normal_fits(launcher, key, value, std):
    low, high = launcher._uncertain_ranges()[key]
    return value - NORMAL_REACH * std > low and (high is None or value + NORMAL_REACH * std <= high)


def _search_bound(result, key):
    """The search bound an interval's end lies at, where it is not the key's valid range's end."""
    (lo, hi), (b_lo, b_hi), (v_lo, v_hi) = result.ci95[key], result.bounds[key], valid_range(key)
    return next((b for end, b, v in ((lo, b_lo, v_lo), (hi, b_hi, v_hi)) if end == b and b != v), None)


def _refuse(key, why):
    raise InputError(f"--uncertainty-out: {key}'s 95 % interval {why}")


def _axis(la, result, key, se, changes, notes):
    """The box of a key with an axis: ``changes`` (value, tolerance, uncertainty) and a note."""
    value, half = result.fitted[key], _half_width(result, key)
    lo, hi = result.ci95[key]
    note = f"{key}: s.e. {se:.4g}, tolerance +-{half:.4g} (95 % interval [{lo:.6g}, {hi:.6g}])"
    if half > box_room(la, key, value):
        value, half = 0.5 * (lo + hi), 0.5 * (hi - lo)
        if half > box_room(la, key, value):
            _refuse(key, f"[{lo:.6g}, {hi:.6g}] leaves the valid range of its tolerance box")
        changes[key] = value
        note = (f"{key}: s.e. {se:.4g}; the box about the fit {result.fitted[key]:.6g} would leave the valid range, "
                f"so it is centred on its 95 % interval [{lo:.6g}, {hi:.6g}]: {value:.6g} +-{half:.4g}")
    changes[f"tolerance_{key}"] = half
    if _normal_fits(la, key, value, se):
        changes[f"uncertainty_{key}"] = se
    else:
        changes[f"uncertainty_{key}"] = 0.0
        note += (f"; uncertainty 0, uniform over the box (a normal of s.e. {se:.4g} about {value:.6g} would reach "
                 f"outside the valid range within {NORMAL_REACH:g} of them)")
    notes.append(note)


def _area(la, result, se, changes, notes):
    """The full-open area's interval carried into the discharge coefficient's box (in quadrature)."""
    key = "valve_area_max_mm2"
    half, area = _half_width(result, key), result.fitted[key]
    mu, rel_half, rel_se = la.discharge_coefficient, half / area, se / area
    tol = math.hypot(la.tolerance("discharge_coefficient"), mu * rel_half)
    if tol > box_room(la, "discharge_coefficient"):
        _refuse(key, f"(+-{rel_half:.3%}) needs tolerances.discharge_coefficient = +-{tol:.4g} about {mu:g}, beyond "
                "its valid range (0, 1]: configure a lower discharge_coefficient with a proportionally larger "
                "valve_area_max_mm2 (the flow sees their product), or fit discharge_coefficient")
    changes["tolerance_discharge_coefficient"] = tol
    sd = la.uncertainty("discharge_coefficient")
    if sd > 0:
        changes["uncertainty_discharge_coefficient"] = math.hypot(sd, mu * rel_se)
    notes.append(f"valve_area_max_mm2: s.e. {se:.4g} mm2 ({rel_se:.3%}); the flow sees mu*A only, so its 95 % "
                 f"half-width ({rel_half:.3%}) widens tolerances.discharge_coefficient to {tol:.4g}"
                 + ("" if sd > 0 else "; uncertainty.discharge_coefficient stays 0: uniform over the box"))


def supported_configuration(result):
    """``(launcher, notes)``: the fitted launcher with the box and uncertainty the fit supports, and one
    line per decision (what each fitted key contributes).

    Raises
    ------
    InputError
        The fit is not ok, gives a key no interval, or a key's interval reaches a bound of the search
        (or cannot be held in the box), in one line naming the key.
    """
    missing = [k for k, v in result.standard_errors.items() if v is None or result.ci95.get(k) is None]
    if not result.success or missing:
        raise InputError(f"--uncertainty-out: the fit gives no interval of {', '.join(missing) or 'its keys'} "
                         f"(status {result.status}: {result.message})")
    la, notes, changes = result.launcher, [], {}
    for key, se in result.standard_errors.items():
        bound = _search_bound(result, key)
        if bound is not None:
            _refuse(key, f"reaches the search bound {bound:g}: the firings do not bound it there, the interval is "
                    f"wider than shown; widen --bounds {key}=LO:HI, or add firings")
        if key in UNCERTAIN_KEYS:
            _axis(la, result, key, se, changes, notes)
        elif key == "valve_area_max_mm2" and "discharge_coefficient" not in result.fitted:
            _area(la, result, se, changes, notes)
        else:
            notes.append(f"{key}: s.e. {se:.4g}: no axis in the tolerance box, fixed at the fit")
    return la.replace(**changes), notes


def configuration_text(launcher, notes, source):
    """The configuration as TOML, headed by the notes as comments."""
    head = [f"# Fitted by tpk-opt calibrate to {source}."] + [f"# {n}" for n in notes]
    return "\n".join(head) + "\n" + launcher.to_toml()
