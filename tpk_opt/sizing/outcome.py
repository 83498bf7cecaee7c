"""What a sizing answer says: the result type, the constraints that bind, the infeasibility report.

Used by :func:`tpk_opt.sizing.launcher_design.design`: :class:`DesignResult`, the
binding constraints of a solution (bounds, open valves, the limit or the
minimised peak, by depth), the table at a solved design and the report of
an infeasible request (which depths fall short and by how much).
"""
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from tpk_opt.config.params import Launcher
from tpk_opt.core.status import SPEED_TOLERANCE_MPS, DesignStatus, Status, safe_limit_g
from tpk_opt.gas.thermo import stored_air_kg
from tpk_opt.sizing.problem import DESIGN_KEYS
from tpk_opt.tables.table import build_table

if TYPE_CHECKING:
    from tpk_opt.config.tablefile import Table

#: Unit of every design key and objective.
UNITS = {"valve_area_max_mm2": "mm2", "cylinder_pressure_bar": "bar", "cylinder_volume_m3": "m3",
         "chamber_volume_m3": "m3", "stroke_m": "m", "air_mass_kg": "kg", "peak_overload_g": "g"}
#: What each objective minimises.
OBJECTIVES = {
    **{k: f"the smallest {k} that serves every depth" for k in DESIGN_KEYS},
    "air_mass_kg": "the smallest stored air mass rho(P10, T0) V1 that serves every depth",
    "peak_overload_g": "the smallest largest peak overload over the range, every depth at the target speed",
}
#: A value or opening within this (relative) of its bound is at the bound.
ACTIVE_TOL = 1e-6

@dataclass
class DesignResult:
    """The answer of :func:`design`.

    Attributes
    ----------
    status : DesignStatus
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
        Every key of :data:`~tpk_opt.sizing.problem.DESIGN_KEYS` at the design and in the given launcher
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

    status: DesignStatus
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
    table: "Table | None" = field(default=None, repr=False)

    @property
    def success(self) -> bool:
        """True when the design serves every depth (``status == "optimal"``)."""
        return self.status == DesignStatus.OPTIMAL

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready: ``{"design", "objective", "binding", "rows", "status", ...}``."""
        return {"status": self.status, "success": self.success, "message": self.message, "free": list(self.free),
                "design": self.design, "base": self.base,
                "bounds": {k: list(v) for k, v in self.bounds.items()}, "objective": self.objective,
                "binding": self.binding, "shortfalls": self.shortfalls,
                "depths_m": self.depths_m, "pressures_bar": self.pressures_bar, "nlp_speeds_mps": self.speeds_mps,
                "nlp_peaks_g": self.peaks_g, "ipopt_status": self.ipopt_status, "iterations": self.iterations,
                "rows": None if self.table is None else self.table.rows}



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
    return float(stored_air_kg(launcher.geometry, launcher.cylinder_pressure_pa, launcher.air_temperature_k,
                               launcher.cylinder_volume_m3))


def solved(launcher, free, objective, bounds, base, depths, pressures, rows, sol, robust, build, progress):
    """The :class:`DesignResult` of a solved sizing problem (with the table at the design if ``build``)."""
    design_launcher = launcher.replace(**{k: sol.values[k] for k in free})
    binding = _binding(sol, free, bounds, depths, pressures, rows, objective)
    table, status, short = None, DesignStatus.OPTIMAL, []
    if build:
        table = build_table(design_launcher, pressures_bar=pressures, robust=robust, progress=progress)
        short = [r for r in table.rows if r["status"] != Status.OK]
        status = DesignStatus.TABLE_SHORT if short else DesignStatus.OPTIMAL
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


def infeasible(free, objective, bounds, base, depths, pressures, rows, relaxed):
    """The :class:`DesignResult` of an infeasible request, from the relaxed problem's solution."""
    # the relaxed problem keeps x(T) = L and the limit; where IPOPT proves even that infeasible, the
    # vehicle does not leave the tube under the limit at some depth, and its speeds mean nothing
    exits = relaxed.success
    shortfalls = []
    for j, (d, p, r) in enumerate(zip(depths, pressures, rows)):
        miss = float(relaxed.speeds_mps[j] - r.target_speed_mps)
        if abs(miss) > SPEED_TOLERANCE_MPS:
            shortfalls.append({"depth_m": float(d), "pressure_bar": float(p),
                               "best_speed_mps": float(relaxed.speeds_mps[j]) if exits else None,
                               "miss_mps": miss if exits else None,
                               "peak_overload_g": float(relaxed.worst_g[j]) if exits else None})
    target = rows[0].target_speed_mps
    near = ", ".join(f"{k} = {relaxed.values[k]:.6g} {UNITS[k]}" for k in free)
    if not exits:
        message = (f"no design within the bounds gets the vehicle out of the tube under the limit at every depth "
                   f"(IPOPT: {relaxed.ipopt_status}; closest design: {near})")
    else:
        worst = min(shortfalls, key=lambda s: -abs(s["miss_mps"]))
        count = f"{len(shortfalls)} depths fall short, the worst" if len(shortfalls) > 1 else "one depth falls short"
        message = (f"no design within the bounds serves every depth: {count}: "
                   f"{_point(worst['depth_m'], worst['pressure_bar'])} reaches at best "
                   f"{worst['best_speed_mps']:.4f} m/s ({worst['miss_mps']:+.4f} m/s from {target:g} m/s, "
                   f"{worst['peak_overload_g']:.2f} g) (closest design: {near})")
    return DesignResult(DesignStatus.INFEASIBLE, message, free, _objective(objective, None), dict(relaxed.values), base,
                        bounds, [], shortfalls, [float(d) for d in depths], [float(p) for p in pressures],
                        relaxed.speeds_mps.tolist(), relaxed.worst_g.tolist(), relaxed.ipopt_status,
                        relaxed.iterations)


def infeasible_alone(free, objective, bounds, base, depths, pressures, rows, short):
    """The :class:`DesignResult` of a request some depths of which no design of the bounds serves
    even on its own (``short``: ``{depth index: that depth's relaxed SizingSolution}``, of
    :func:`tpk_opt.sizing.launcher_design.short_alone`); the other depths were not solved jointly."""
    shortfalls = []
    for j, sol in sorted(short.items()):
        exits = sol.success
        speed = float(sol.speeds_mps[0])
        shortfalls.append({"depth_m": float(depths[j]), "pressure_bar": float(pressures[j]),
                           "best_speed_mps": speed if exits else None,
                           "miss_mps": speed - rows[j].target_speed_mps if exits else None,
                           "peak_overload_g": float(sol.worst_g[0]) if exits else None})
    first = shortfalls[0]
    # the closest design: the one best for the depth that falls furthest short (no exit: the deepest)
    worst = max(short, key=lambda j: (not short[j].success, abs(short[j].speeds_mps[0] - rows[j].target_speed_mps)))
    near = ", ".join(f"{k} = {short[worst].values[k]:.6g} {UNITS[k]}" for k in free)
    best = ("does not leave the tube under the limit" if first["best_speed_mps"] is None else
            f"reaches at best {first['best_speed_mps']:.4f} m/s ({first['miss_mps']:+.4f} m/s)")
    where = _point(first["depth_m"], first["pressure_bar"])
    message = (f"no design within the bounds serves every depth: {len(shortfalls)} of {len(depths)} depths fall "
               f"short even with the design best for each alone, the shallowest {where}, which {best} (closest "
               f"design for the furthest short, {_point(depths[worst], pressures[worst])}: {near})")
    unsolved = [None] * len(depths)  # the joint problem was not solved: no per-depth figures of one design
    return DesignResult(DesignStatus.INFEASIBLE, message, free, _objective(objective, None),
                        dict(short[worst].values), base, bounds, [],
                        shortfalls, [float(d) for d in depths], [float(p) for p in pressures], unsolved, unsolved,
                        "not solved (depths out of reach alone)", 0)
