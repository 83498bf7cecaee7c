"""Launcher sizing: what must change so that every depth of a range reaches the target under the limit.

:func:`design` answers it with one NLP over all depths at once
(:class:`tpk_opt.sizing.SizingProblem`): some of the launcher's values are
free (:data:`~tpk_opt.sizing.DESIGN_KEYS`), every depth keeps its own valve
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
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from .config_keys import PLAUSIBLE_RANGES
from .design_corners import corner_overloads, start_point
from .errors import ConfigError, InputError, SolverError
from .params import Launcher
from .shooting import RowParameters
from .sizing import DESIGN_KEYS, SizingProblem
from .status import SPEED_TOLERANCE_MPS, Status, safe_limit_g
from .table import build_table, operating_points
from .thermo import gas_model
from .tolerances import corners

#: Unit of every design key and objective.
UNITS = {"valve_area_max_mm2": "mm2", "cylinder_pressure_bar": "bar", "cylinder_volume_m3": "m3",
         "chamber_volume_m3": "m3", "stroke_m": "m", "air_mass_kg": "kg", "peak_overload_g": "g"}
#: What each objective minimises.
OBJECTIVES = {
    **{k: f"the smallest {k} that serves every depth" for k in DESIGN_KEYS},
    "air_mass_kg": "the smallest stored air mass rho(P10, T0) V1 that serves every depth",
    "peak_overload_g": "the smallest largest peak overload over the range, every depth at the target speed",
}
#: Default bounds of a free value, as multiples of the launcher's own (within the key's plausible range).
DEFAULT_RANGE = (0.1, 10.0)
#: Rounds of the robust design's active set of tolerance corners at most.
MAX_CORNER_ROUNDS = 6
#: A value or opening within this (relative) of its bound is at the bound.
ACTIVE_TOL = 1e-6


@dataclass
class DesignResult:
    """The answer of :func:`design`.

    Attributes
    ----------
    status : str
        ``"optimal"`` (solved, and every row of the table at the design is ``ok``),
        ``"table-short"`` (solved on the design path, but some row of the table at the design is
        not ``ok``: ``message`` names them) or ``"infeasible"`` (no design within the bounds serves
        every depth: ``shortfalls`` says where and by how much).
    message : str
        One line.
    free : tuple of str
    objective : dict
        ``{"name", "value", "unit", "meaning"}`` (``value`` ``None`` when infeasible).
    design, base : dict
        Every key of :data:`~tpk_opt.sizing.DESIGN_KEYS` at the design and in the given launcher
        (user units).
    bounds : dict
        ``{key: (low, high)}`` of the free keys (user units).
    binding : list of dict
        The constraints that hold the design where it is: ``{"kind", "text", ...}`` with kind
        ``"open-valve"``, ``"overload-limit"``, ``"peak"`` (a depth at the minimised peak),
        ``"lower-bound"`` or ``"upper-bound"``.
    shortfalls : list of dict
        Infeasible only: ``{"depth_m", "pressure_bar", "best_speed_mps", "miss_mps",
        "peak_overload_g"}`` per depth the relaxed problem cannot bring to the target.
    depths_m, pressures_bar : list of float
        The grid of the design.
    speeds_mps, peaks_g : list of float
        The NLP's exit speed and peak overload per depth (design path, nominal launcher).
    ipopt_status : str
    iterations : int
    launcher : Launcher or None
        The launcher at the design.
    table : Table or None
        The lookup table at the design.
    """

    status: str
    message: str
    free: tuple
    objective: dict
    design: dict
    base: dict
    bounds: dict
    binding: list
    shortfalls: list
    depths_m: list
    pressures_bar: list
    speeds_mps: list
    peaks_g: list
    ipopt_status: str
    iterations: int
    launcher: Launcher | None = field(default=None, repr=False)
    table: object = field(default=None, repr=False)

    @property
    def success(self):
        """True when the design serves every depth (``status == "optimal"``)."""
        return self.status == "optimal"

    def to_dict(self):
        """JSON-ready: ``{"design", "objective", "binding", "rows", "status", ...}``."""
        return {"status": self.status, "success": self.success, "message": self.message, "free": list(self.free),
                "design": self.design, "base": self.base,
                "bounds": {k: list(v) for k, v in self.bounds.items()}, "objective": self.objective,
                "binding": self.binding, "shortfalls": self.shortfalls,
                "depths_m": self.depths_m, "pressures_bar": self.pressures_bar, "nlp_speeds_mps": self.speeds_mps,
                "nlp_peaks_g": self.peaks_g, "ipopt_status": self.ipopt_status, "iterations": self.iterations,
                "rows": None if self.table is None else self.table.rows}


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
    out = {}
    for key in free:
        base = float(getattr(launcher, key))
        out[key] = (base * DEFAULT_RANGE[0], min(base * DEFAULT_RANGE[1], PLAUSIBLE_RANGES[key][1]))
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


def design(launcher: Launcher, free, objective: str, pressures_bar=None, depths_m=None, bounds: dict | None = None,
           robust: bool = False, build: bool = True, progress: Callable[[str], None] | None = None) -> DesignResult:
    """The launcher design that serves every depth of a range, minimising an objective.

    Parameters
    ----------
    launcher : Launcher
        The base design: the values that are not free, the start and the default bounds.
    free : sequence of str
        Keys of :data:`~tpk_opt.sizing.DESIGN_KEYS` the design may change.
    objective : str
        A key of :data:`OBJECTIVES`.
    pressures_bar, depths_m : sequence of float, optional
        The range (default 2, 3, ..., 11 bar), as for :func:`tpk_opt.table.build_table`.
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
    free, bounds = validate_design_request(launcher, free, objective, bounds)
    depths, pressures = operating_points(launcher, pressures_bar, depths_m)
    low_p10 = bounds.get("cylinder_pressure_bar", (launcher.cylinder_pressure_bar,))[0]
    if low_p10 - launcher.tolerance_cylinder_pressure_bar <= pressures.max():
        raise InputError(f"bounds: cylinder_pressure_bar's lower bound {low_p10:g} bar (less its tolerance) is "
                         f"not above the deepest outboard pressure {pressures.max():g} bar")
    base = {k: float(getattr(launcher, k)) for k in DESIGN_KEYS}
    z_lo = np.array([bounds[k][0] / base[k] for k in free])
    z_hi = np.array([bounds[k][1] / base[k] for k in free])
    rows = [RowParameters.of(launcher, float(p)) for p in pressures]
    box = corners(launcher) if robust else []
    all_corner_rows = [[RowParameters.of(launcher, float(p), **c) for c in box] for p in pressures]
    z, openings, taus, corner_taus, corner_peaks = start_point(launcher, free, np.clip(1.0, z_lo, z_hi), pressures,
                                                                          robust)
    # robust: the corners enter the NLP as they bind (each depth's worst at the start first; then any
    # corner the solution takes over the limit), an active set that ends with every corner checked
    active = [[int(np.argmax(peaks))] for peaks in corner_peaks] if robust else None
    if progress:
        progress(f"design: {len(free)} free value(s), {len(pressures)} depths"
                 + (f" x {len(box)} tolerance corners" if robust else "") + f", minimising {objective}")
    for _ in range(MAX_CORNER_ROUNDS):
        corner_rows = [[all_corner_rows[j][c] for c in cs] for j, cs in enumerate(active)] if robust else None
        problem = SizingProblem(launcher, free, objective, rows, corner_rows)
        x0 = problem.start(z, openings, taus, [corner_taus[j][c] for j, cs in enumerate(active or []) for c in cs])
        # first a design near the start that meets every depth (or how close one comes), then the optimum
        relaxed = problem.solve((z_lo, z_hi), x0, relaxed=True)
        misses = relaxed.speeds_mps - np.array([r.target_speed_mps for r in rows])
        if not np.all(np.abs(misses) <= SPEED_TOLERANCE_MPS):  # fewer corners can only make it easier
            return _infeasible(free, objective, bounds, base, depths, pressures, rows, relaxed)
        sol = problem.solve((z_lo, z_hi), relaxed.x)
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
    return _solved(launcher, free, objective, bounds, base, depths, pressures, rows, sol, robust, build, progress)


def tradeoff(launcher: Launcher, x_key: str, x_values, y_key: str, progress: Callable[[str], None] | None = None,
             **kwargs) -> list:
    """A trade-off curve: for each value of ``x_key`` the smallest ``y_key`` that serves the range.

    Parameters
    ----------
    launcher : Launcher
    x_key, y_key : str
        Two different keys of :data:`~tpk_opt.sizing.DESIGN_KEYS`: ``x_key`` is set to each of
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


def _point(depth, pressure):
    return f"{pressure:g} bar ({depth:.1f} m)"


def _binding(sol, free, bounds, depths, pressures, rows, objective):
    out = []
    for key in free:
        value, (low, high) = sol.values[key], bounds[key]
        for kind, edge in (("lower-bound", low), ("upper-bound", high)):
            if abs(value - edge) <= ACTIVE_TOL * edge:
                out.append({"kind": kind, "key": key, "value": edge,
                            "text": f"{key} at its {kind.split('-')[0]} bound {edge:g} {UNITS[key]}"})
    top = sol.worst_g.max()
    for j, (d, p, r) in enumerate(zip(depths, pressures, rows)):
        where = {"depth_m": float(d), "pressure_bar": float(p)}
        if sol.openings[j] >= 1.0 - ACTIVE_TOL:
            out.append({"kind": "open-valve", **where, "text": f"{_point(d, p)}: open valve"})
        if objective == "peak_overload_g":
            if sol.worst_g[j] >= top * (1 - ACTIVE_TOL):
                out.append({"kind": "peak", **where, "peak_overload_g": float(sol.worst_g[j]),
                            "text": f"{_point(d, p)}: at the minimised peak {sol.worst_g[j]:.3f} g"})
        elif sol.worst_g[j] >= safe_limit_g(r.max_overload_g) * (1 - ACTIVE_TOL):
            corner = sol.peaks_g[j] < sol.worst_g[j] * (1 - ACTIVE_TOL)
            out.append({"kind": "overload-limit", **where, "corner": bool(corner),
                        "text": f"{_point(d, p)}: overload limit {r.max_overload_g:g} g"
                                + (" at a tolerance corner" if corner else "")})
    return out


def _objective(objective, value):
    return {"name": objective, "value": value, "unit": UNITS[objective], "meaning": OBJECTIVES[objective]}


def _objective_value(objective, sol, design_launcher):
    if objective in DESIGN_KEYS:
        return sol.values[objective]
    if objective == "peak_overload_g":
        return float(sol.worst_g.max())
    return air_mass_kg(design_launcher)


def air_mass_kg(launcher):
    """Stored air ``rho(P10, T0) V1`` of a launcher [kg]."""
    return float(gas_model(launcher.geometry).density(launcher.cylinder_pressure_pa, launcher.air_temperature_k)
                 * launcher.cylinder_volume_m3)


def _solved(launcher, free, objective, bounds, base, depths, pressures, rows, sol, robust, build, progress):
    design_launcher = launcher.replace(**{k: sol.values[k] for k in free})
    binding = _binding(sol, free, bounds, depths, pressures, rows, objective)
    table, status, short = None, "optimal", []
    if build:
        table = build_table(design_launcher, pressures_bar=pressures, robust=robust, progress=progress)
        short = [r for r in table.rows if r["status"] != Status.OK]
        status = "table-short" if short else "optimal"
    value = _objective_value(objective, sol, design_launcher)
    text = ", ".join(f"{k} = {sol.values[k]:.6g} {UNITS[k]}" for k in free)
    if short:
        message = (f"{text} serves every depth on the design path, but the table at it has "
                   f"{len(short)} row(s) not ok: "
                   + ", ".join(f"{_point(r['depth_m'], r['pressure_bar'])} {r['status']}" for r in short))
    else:
        message = (f"every depth served with {text}"
                   + ("" if objective in free else f" ({objective} = {value:.6g} {UNITS[objective]})")
                   + "; binding: " + ("; ".join(b["text"] for b in binding) or "none"))
    return DesignResult(status, message, free, _objective(objective, value), dict(sol.values), base, bounds, binding,
                        [], [float(d) for d in depths], [float(p) for p in pressures], sol.speeds_mps.tolist(),
                        sol.worst_g.tolist(), sol.ipopt_status, sol.iterations, design_launcher, table)


def _infeasible(free, objective, bounds, base, depths, pressures, rows, relaxed):
    shortfalls = []
    for j, (d, p, r) in enumerate(zip(depths, pressures, rows)):
        miss = float(relaxed.speeds_mps[j] - r.target_speed_mps)
        if abs(miss) > SPEED_TOLERANCE_MPS:
            shortfalls.append({"depth_m": float(d), "pressure_bar": float(p),
                               "best_speed_mps": float(relaxed.speeds_mps[j]), "miss_mps": miss,
                               "peak_overload_g": float(relaxed.worst_g[j])})
    target = rows[0].target_speed_mps
    worst = min(shortfalls, key=lambda s: -abs(s["miss_mps"]))
    near = ", ".join(f"{k} = {relaxed.values[k]:.6g} {UNITS[k]}" for k in free)
    count = f"{len(shortfalls)} depths fall short, the worst" if len(shortfalls) > 1 else "one depth falls short"
    where = _point(worst["depth_m"], worst["pressure_bar"])
    message = (f"no design within the bounds serves every depth: {count}: {where}"
               f" reaches at best {worst['best_speed_mps']:.4f} m/s ({worst['miss_mps']:+.4f} m/s from {target:g} m/s, "
               f"{worst['peak_overload_g']:.2f} g) (closest design: {near})")
    return DesignResult("infeasible", message, free, _objective(objective, None), dict(relaxed.values), base, bounds,
                        [], shortfalls, [float(d) for d in depths], [float(p) for p in pressures],
                        relaxed.speeds_mps.tolist(), relaxed.worst_g.tolist(), relaxed.ipopt_status,
                        relaxed.iterations)


__all__ = ["design", "tradeoff", "DesignResult", "OBJECTIVES", "UNITS", "DESIGN_KEYS", "validate_design_request",
           "air_mass_kg"]
