"""Launcher sizing: what must change so that every depth of a range reaches the target under the limit.

:func:`design` answers it with one NLP over all depths at once
(:class:`tpk_opt.sizing.problem.SizingProblem`): some of the launcher's values are
free (:data:`~tpk_opt.sizing.problem.DESIGN_KEYS`), every depth keeps its own valve
opening and launch time, and the objective is one of :data:`OBJECTIVES`. The
answer is checked the way a table is: the lookup table at the design is
built by the table path (whole motor steps, exact peak) and every row must be
``ok``.

Objectives
----------
``valve_area_max_mm2``, ``cylinder_pressure_bar``, ``cylinder_volume_m3``,
``chamber_volume_m3``, ``stroke_m``
    The smallest value of that (free) key that serves every depth.
``air_mass_kg``
    The smallest stored air mass ``rho(P10, T0) V1`` [kg] (needs the charge
    pressure or the cylinder volume free).
``peak_overload_g``
    The smallest largest peak overload over the range [g] (every depth still
    at the target speed).

The launch tube's length is not modelled beyond the stroke; minimise
``stroke_m`` for the shortest tube. The wall areas of the wall heat transfer
stay as configured when the volumes change.
"""
import math
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

from tpk_opt.config.keys import PLAUSIBLE_RANGES
from tpk_opt.config.params import Launcher
from tpk_opt.config.tolerances import corners
from tpk_opt.core.errors import ConfigError, InputError, SolverError
from tpk_opt.core.status import SPEED_TOLERANCE_MPS, safe_limit_g
from tpk_opt.designpath.graph import RowParameters
from tpk_opt.sizing.corners import corner_overloads, start_point
from tpk_opt.sizing.outcome import (
    ACTIVE_TOL,
    OBJECTIVES,
    UNITS,
    DesignResult,
    infeasible,
    infeasible_alone,
    solved,
)
from tpk_opt.sizing.problem import DESIGN_KEYS, SizingProblem
from tpk_opt.tables.table import operating_points

#: Default bounds of a free value, as multiples of the launcher's own (within the key's plausible range).
DEFAULT_RANGE = (0.1, 10.0)
#: The default lower bound of a free charge, as a multiple of the deepest outboard pressure plus the
#: charge's tolerance (where it is above :data:`DEFAULT_RANGE`'s): a charge at that pressure moves nothing.
CHARGE_FLOOR = 1.1
#: Rounds of the robust design's active set of tolerance corners at most.
MAX_CORNER_ROUNDS = 6


def _valid(launcher, key, value):
    try:
        launcher.replace(**{key: value})
    except ConfigError:
        return False
    return True


def _valid_extent(launcher, key, wanted):
    """``wanted`` if the launcher is valid with ``key`` at it, else the valid value nearest to it on
    the way from the launcher's own (bisection on the configuration's own validation: plausible
    ranges, the tolerance box, the uncertainty's six standard deviations)."""
    if _valid(launcher, key, wanted):
        return wanted
    inside, outside = float(getattr(launcher, key)), wanted
    for _ in range(200):
        middle = 0.5 * (inside + outside)
        if middle in (inside, outside):
            break
        inside, outside = (middle, outside) if _valid(launcher, key, middle) else (inside, middle)
    return inside


def default_bounds(launcher, key):
    """The default bounds of a free key: :data:`DEFAULT_RANGE` times the launcher's value, clipped to
    the key's valid range (both ends are values the configuration accepts).

    Returns
    -------
    (float, float)
        ``(low, high)`` in the key's unit.
    """
    base = float(getattr(launcher, key))
    high = min(base * DEFAULT_RANGE[1], PLAUSIBLE_RANGES[key][1])
    return _valid_extent(launcher, key, base * DEFAULT_RANGE[0]), _valid_extent(launcher, key, high)


def charge_bounds(launcher, free, bounds, given, deepest_bar):
    """``bounds`` with a free charge's default lower bound (the tool's, where ``given`` has none) raised
    to :data:`CHARGE_FLOOR` times the deepest outboard pressure plus the charge's tolerance; an
    :class:`InputError` where the charge less its tolerance can still be at or below that pressure
    (naming ``bounds`` for a bound the user gave, else the configuration or the grid)."""
    tol, key = launcher.tolerance_cylinder_pressure_bar, "cylinder_pressure_bar"
    floor = deepest_bar + tol
    if key in free and key not in given:
        low, high = bounds[key]
        low = max(low, CHARGE_FLOOR * floor)
        if low >= high:
            raise InputError(f"free: cylinder_pressure_bar's default bounds (the tool's: {DEFAULT_RANGE[0]:g} ... "
                             f"{DEFAULT_RANGE[1]:g} times the configured {launcher.cylinder_pressure_bar:g} bar, above "
                             f"{CHARGE_FLOOR:g} times the deepest outboard pressure plus the charge's tolerance, "
                             f"{floor:g} bar) are empty; give --bounds cylinder_pressure_bar=LO:HI")
        bounds = {**bounds, key: (low, high)}
    low = bounds[key][0] if key in free else launcher.cylinder_pressure_bar
    if low - tol <= deepest_bar:
        if key in free:
            raise InputError(f"bounds: cylinder_pressure_bar's lower bound {low:g} bar (less its tolerance) is not "
                             f"above the deepest outboard pressure {deepest_bar:g} bar")
        raise InputError(f"depths_m: the deepest outboard pressure {deepest_bar:g} bar is not below the configured "
                         f"charge less its tolerance, launcher.cylinder_pressure_bar = {low:g} bar - {tol:g} bar")
    return bounds


def hold_to_bounds(sol, bounds):
    """``sol`` with every free value held exactly to its bounds: clipped into them (IPOPT may leave a
    bound by its ``bound_relax_factor``, 1e-8 relative), and a value within :data:`ACTIVE_TOL` of a
    bound set to the bound, where it is reported binding (the table at the design is built, and
    judged, at these values)."""
    for key, (low, high) in bounds.items():
        value = min(max(sol.values[key], low), high)
        for edge in (low, high):
            if abs(value - edge) <= ACTIVE_TOL * abs(edge):
                value = edge
        sol.values[key] = value
    return sol


def validate_design_request(launcher, free, objective, bounds):
    """``(free, bounds)`` checked: the free keys, the objective and the bounds (user units).

    Raises
    ------
    InputError
        Naming ``free``, ``objective`` or ``bounds``.
    """
    free = tuple(free or ())
    if not free:
        raise InputError(f"free: no free key given; choose from {', '.join(DESIGN_KEYS)}")
    for key in free:
        if key not in DESIGN_KEYS:
            raise InputError(f"free: {key!r} cannot be a design variable; choose from {', '.join(DESIGN_KEYS)}")
    if len(set(free)) != len(free):
        raise InputError(f"free: a key is given twice: {', '.join(free)}")
    if objective not in OBJECTIVES:
        raise InputError(f"objective: {objective!r} is no objective; choose from {', '.join(OBJECTIVES)}")
    if objective in DESIGN_KEYS and objective not in free:
        raise InputError(f"objective: {objective!r} is not free; add it to the free keys or minimise another")
    if objective == "air_mass_kg" and not {"cylinder_pressure_bar", "cylinder_volume_m3"} & set(free):
        raise InputError("objective: 'air_mass_kg' is fixed unless cylinder_pressure_bar or cylinder_volume_m3 "
                         "is free")
    if "valve_area_max_mm2" in free and launcher.characteristic != "geometric":
        raise InputError("free: 'valve_area_max_mm2' cannot change with a measured valve characteristic "
                         f"({launcher.characteristic}): the measured areas belong to one valve")
    out = {key: default_bounds(launcher, key) for key in free}
    for key, (low, high) in (bounds or {}).items():
        if key not in free:
            raise InputError(f"bounds: {key!r} is not a free key (free: {', '.join(free)})")
        if not (math.isfinite(low) and math.isfinite(high)) or not 0 < low < high:
            raise InputError(f"bounds: {key} = {low:g}:{high:g}: need finite 0 < LO < HI")
        out[key] = (float(low), float(high))
    for key, (low, high) in out.items():
        try:  # the configuration's own validation (plausible ranges, the tolerance box)
            launcher.replace(**{key: low})
            launcher.replace(**{key: high})
        except ConfigError as exc:
            raise InputError(f"bounds: {key} = {low:g}:{high:g}: {exc}") from None
    return free, out


def design(launcher: Launcher, free: Sequence[str], objective: str, pressures_bar: Sequence[float] | None = None,
           depths_m: Sequence[float] | None = None, bounds: Mapping[str, tuple[float, float]] | None = None,
           robust: bool = False, build: bool = True, progress: Callable[[str], None] | None = None) -> DesignResult:
    """The launcher design that serves every depth of a range, minimising an objective.

    Parameters
    ----------
    launcher : Launcher
        The base design: the values that are not free, the start and the default bounds.
    free : sequence of str
        Keys of :data:`~tpk_opt.sizing.problem.DESIGN_KEYS` the design may change.
    objective : str
        A key of :data:`OBJECTIVES`.
    pressures_bar, depths_m : sequence of float, optional
        The range (default 2, 3, ..., 11 bar), as for :func:`tpk_opt.tables.table.build_table`.
    bounds : dict, optional
        ``{key: (low, high)}`` in user units (default :data:`DEFAULT_RANGE` times the launcher's
        value).
    robust : bool
        Keep every corner of the ``[tolerances]`` box under the limit, at each depth's opening.
    build : bool
        Build the lookup table at the design (and judge its rows).
    progress : callable, optional

    Returns
    -------
    DesignResult

    Raises
    ------
    InputError
        A bad key, objective, bound or grid (names the parameter).
    SolverError
        IPOPT failed on a problem it neither solved nor proved infeasible.
    """
    given = dict(bounds or {})
    free, bounds = validate_design_request(launcher, free, objective, bounds)
    depths, pressures = operating_points(launcher, pressures_bar, depths_m)
    bounds = charge_bounds(launcher, free, bounds, given, float(pressures.max()))
    base = {k: float(getattr(launcher, k)) for k in DESIGN_KEYS}
    z_lo = np.array([bounds[k][0] / base[k] for k in free])
    z_hi = np.array([bounds[k][1] / base[k] for k in free])
    rows = [RowParameters.of(launcher, float(p)) for p in pressures]
    box = corners(launcher) if robust else []
    all_corner_rows = [[RowParameters.of(launcher, float(p), **c) for c in box] for p in pressures]
    z, openings, taus, corner_taus, corner_peaks, served = start_point(launcher, free, np.clip(1.0, z_lo, z_hi),
                                                                        pressures, robust)
    # robust: the corners enter the NLP as they bind (each depth's worst at the start first; then any
    # corner the solution takes over the limit), an active set that ends with every corner checked
    active = [[int(np.argmax(peaks))] for peaks in corner_peaks] if robust else []  # nominal: no corners
    if progress:
        progress(f"design: {len(free)} free value(s), {len(pressures)} depths"
                 + (f" x {len(box)} tolerance corners" if robust else "") + f", minimising {objective}")
    short = short_alone(launcher, free, rows, (z_lo, z_hi), z, openings, taus, ~served, bounds, progress)
    if short:  # some depth cannot be served by any design of the bounds: no joint NLP needed to say so
        return infeasible_alone(free, objective, bounds, base, depths, pressures, rows, short)
    for _ in range(MAX_CORNER_ROUNDS):
        corner_rows = [[all_corner_rows[j][c] for c in cs] for j, cs in enumerate(active)] if robust else None
        problem = SizingProblem(launcher, free, objective, rows, corner_rows)
        x0 = problem.start(z, openings, taus, [corner_taus[j][c] for j, cs in enumerate(active) for c in cs])
        # first a design near the start that meets every depth (or how close one comes), then the optimum
        relaxed = hold_to_bounds(problem.solve((z_lo, z_hi), x0, relaxed=True), bounds)
        misses = relaxed.speeds_mps - np.array([r.target_speed_mps for r in rows])
        if not np.all(np.abs(misses) <= SPEED_TOLERANCE_MPS):  # fewer corners can only make it easier
            if not relaxed.success and relaxed.ipopt_status != "Infeasible_Problem_Detected":
                raise SolverError(f"IPOPT failed on the relaxed sizing problem ({relaxed.ipopt_status})")
            return infeasible(free, objective, bounds, base, depths, pressures, rows, relaxed)
        sol = hold_to_bounds(problem.solve((z_lo, z_hi), relaxed.x), bounds)
        if not sol.success:
            raise SolverError(f"IPOPT did not solve the sizing problem ({sol.ipopt_status}) although a design "
                              "within the bounds meets every depth: " + ", ".join(
                                  f"{k} = {relaxed.values[k]:.6g} {UNITS[k]}" for k in free))
        if not robust:
            break
        z = np.array([sol.values[k] / base[k] for k in free])
        openings, taus = sol.openings, sol.taus[:len(rows)]
        sized = launcher.replace(**{k: sol.values[k] for k in free})
        corner_taus, corner_peaks = corner_overloads(sized, openings, taus, pressures)
        added = [(j, c) for j, peaks in enumerate(corner_peaks) for c in np.nonzero(
            peaks > safe_limit_g(rows[j].max_overload_g) * (1 + ACTIVE_TOL))[0] if c not in active[j]]
        if not added:
            break
        for j, c in added:
            active[j].append(int(c))
        if progress:
            progress(f"design: {len(added)} tolerance corner(s) over the limit at the solution, added")
    else:
        raise SolverError(f"the robust design did not settle its corners in {MAX_CORNER_ROUNDS} rounds")
    return solved(launcher, free, objective, bounds, base, depths, pressures, rows, sol, robust, build, progress)


def short_alone(launcher, free, rows, z_bounds, z, openings, taus, screen, bounds, progress=None):
    """The depths that no design of the bounds serves even on its own: ``{j: SizingSolution}``.

    Screened (``screen``, a boolean per depth): the depths the start design does not serve (no
    exit, valve-, speed- or overload-limited). Each gets the relaxed sizing problem of that depth
    alone (about 0.25-0.5 s):
    if even the design best for it alone misses the target, no design serves the range, and the
    joint problem (whose cost grows with the depths, and which IPOPT may wander in for hundreds of
    iterations where many depths are out of reach) is not solved. Cheaper than it, and in time
    proportional to the screened depths. The corners of a robust design are left out here: fewer
    launches can only make a depth easier.
    """
    screened = [j for j in range(len(rows)) if screen[j]]
    out = {}
    for i, j in enumerate(screened, 1):
        alone = SizingProblem(launcher, free, "peak_overload_g", [rows[j]])  # the objective is not used
        sol = alone.solve(z_bounds, alone.start(z, openings[j:j + 1], taus[j:j + 1], []), relaxed=True)
        if sol.ipopt_status == "Infeasible_Problem_Detected" or (
                sol.success and abs(sol.speeds_mps[0] - rows[j].target_speed_mps) > SPEED_TOLERANCE_MPS):
            out[j] = hold_to_bounds(sol, bounds)
        if progress:
            progress(f"design: {i}/{len(screened)} depths the start does not serve screened alone, "
                     f"{len(out)} out of reach")
    return out


def tradeoff(launcher: Launcher, x_key: str, x_values: Sequence[float], y_key: str,
             progress: Callable[[str], None] | None = None, **kwargs: Any) -> list[DesignResult]:
    """A trade-off curve: for each value of ``x_key`` the smallest ``y_key`` that serves the range.

    Parameters
    ----------
    launcher : Launcher
    x_key, y_key : str
        Two different keys of :data:`~tpk_opt.sizing.problem.DESIGN_KEYS`: ``x_key`` is set to each of
        ``x_values`` (its unit), ``y_key`` is minimised.
    **kwargs
        Of :func:`design` (``pressures_bar``, ``depths_m``, ``bounds``, ``robust``).

    Returns
    -------
    list of DesignResult
        One per value, without tables (``infeasible`` where no ``y_key`` within its bounds serves).
    """
    if x_key not in DESIGN_KEYS or x_key == y_key:
        raise InputError(f"x_key: {x_key!r} must be a design key other than y_key ({', '.join(DESIGN_KEYS)})")
    out = []
    for i, x in enumerate(x_values, 1):
        try:
            sized = launcher.replace(**{x_key: float(x)})
        except ConfigError as exc:
            raise InputError(f"x_values: {exc}") from None
        out.append(design(sized, [y_key], y_key, build=False, **kwargs))
        if progress:
            progress(f"tradeoff: {i}/{len(x_values)} designs")
    return out




__all__ = ["design", "tradeoff", "validate_design_request"]
