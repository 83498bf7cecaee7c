"""``tpk-opt check``: the gate. Validate a lookup table, then verify it by independent re-simulation.

What the gate trusts: nothing in the file. Physics, limits, tolerance box and
valve characteristic come from the configuration it is given (the embedded
defaults unless the caller passes another); the table's metadata is compared
with it key by key (:mod:`tpk_opt.check_config`), its rows must be exactly
the grid it declares, and every stated figure and status is compared with
the re-simulation (:mod:`tpk_opt.check_claims`).

Re-simulation: :func:`tpk_opt.simulate.simulate`, CVODES (Adams-Moulton,
rtol 1e-10, atol 1e-12 on scaled states, adaptive steps), exit located by
Newton on x = L, true peak by Newton on dn/dt = 0. It shares the model
equations with the optimiser but none of its discretisation (the optimiser
uses a fixed RK4 grid), and this module imports nothing of the optimiser.

Points: every row at its motor steps, and the midpoint of every pair of
neighbouring rows at the steps the carrier applies there
(:func:`tpk_opt.tablefile.carrier_steps`; in a 2-D table also along the
temperature axis and at every cell centre, bilinear). Every point must keep
the peak overload under the limit. A midpoint between two ``ok`` rows must
meet the target within ``speed_tol_mps``; so must any other midpoint where
the target is reachable under the limit, and where it is not, the midpoint may
be no more than ``speed_tol_mps`` slower than the best safe speed the gate
finds there (:meth:`Resimulator.best_speed`: the most open safe step; where
the exit speed is not monotone in the opening a faster safe point passes). With
``robust`` (automatic for a table that claims robustness) every point is also
simulated at the 16 corners of the tolerance box and at the steps +- the step
tolerance. ``every_step`` adds :mod:`tpk_opt.check_steps`.
"""
import math
from collections.abc import Callable
from dataclasses import asdict, dataclass, field

from .check_claims import STATED_OVERLOAD_TOL_G, stated_figure_violations, status_violations
from .check_config import grid_differences, meta_differences, require_meta
from .check_steps import point_spec, step_points
from .errors import TableError
from .params import Launcher
from .simulate import simulate
from .status import Status
from .tablefile import ROBUST_COLUMNS, Table, carrier_steps, validate
from .tolerances import corners, step_range

#: Statuses that only a robust table writes.
ROBUST_STATUSES = (Status.ROBUST_LIMITED, Status.ROBUST_INFEASIBLE)


@dataclass
class CheckPoint:
    """One re-simulated point of a table (figures at the nominal launcher).

    ``expected_speed_mps`` is what the point's speed was judged against
    (the target, or the best reachable speed there; ``None`` when nothing exits).
    """

    kind: str  # "row", "midpoint", "cell-centre", "step-shallow", "step-deep"
    depth_m: float
    pressure_bar: float
    motor_steps: int
    area_mm2: float
    exit_speed_mps: float | None
    peak_overload_g: float | None
    air_temperature_k: float | None = None
    worst_overload_g: float | None = None
    expected_speed_mps: float | None = None
    violations: list = field(default_factory=list)
    notes: list = field(default_factory=list)

    @property
    def passed(self):
        return not self.violations

    def to_dict(self):
        return {**asdict(self), "passed": self.passed}


@dataclass
class CheckReport:
    """The verdict of the gate: points, table-level problems and the limits used."""

    points: list
    problems: list
    max_overload_g: float
    target_speed_mps: float
    speed_tol_mps: float
    robust: bool = False
    every_step: bool = False
    trusted_table_config: bool = False

    @property
    def passed(self):
        return not self.problems and all(p.passed for p in self.points)

    def violations(self):
        """``(point or None, line)`` of every violation, table-level problems first."""
        return [(None, v) for v in self.problems] + [(p, v) for p in self.points for v in p.violations]

    def to_dict(self):
        return {"passed": self.passed, "robust": self.robust, "every_step": self.every_step,
                "trusted_table_config": self.trusted_table_config, "max_overload_g": self.max_overload_g,
                "target_speed_mps": self.target_speed_mps, "speed_tol_mps": self.speed_tol_mps,
                "n_points": len(self.points), "n_violations": len(self.violations()), "problems": self.problems,
                "points": [p.to_dict() for p in self.points]}


class Resimulator:
    """Adaptive launches of one configuration at whole motor steps, memoised."""

    def __init__(self, launcher, n_max, robust):
        self.launcher, self.n_max, self.robust = launcher, n_max, robust
        self.valve, self.motor = launcher.valve, launcher.motor
        self.max_steps = launcher.max_motor_steps
        self.top = self.max_steps - 1  # the most closed step that still opens
        self._memo = {}

    def area(self, steps):
        return float(self.valve.area_mm2(self.motor.angle_deg(steps)))

    def launch(self, pressure, steps, temperature=None, **physics):
        """LaunchResult at ``steps`` (``None`` for a closed valve)."""
        if temperature is not None:
            physics.setdefault("air_temperature_k", temperature)
        key = (pressure, steps, tuple(sorted(physics.items())))
        if key not in self._memo:
            area = self.area(steps)
            self._memo[key] = simulate(self.launcher, pressure, area, **physics) if area > 0 else None
        return self._memo[key]

    def worst(self, pressure, steps, temperature=None):
        """``(worst overload, steps, corner)`` over the tolerance box and the motor's step error."""
        worst, where = -math.inf, None
        for k in step_range(steps, self.launcher.tolerance_motor_steps, self.max_steps):
            for corner in corners(self.launcher, temperature):
                res = self.launch(pressure, k, **corner)
                n = math.inf if res is not None and not res.success else (0.0 if res is None else res.peak_overload_g)
                if n > worst:
                    worst, where = n, (k, corner)
        return worst, *where

    def safe(self, pressure, steps, temperature=None):
        res = self.launch(pressure, steps, temperature)
        if res is None or not res.success or res.peak_overload_g > self.n_max:
            return False
        return not self.robust or self.worst(pressure, steps, temperature)[0] <= self.n_max

    def best_speed(self, pressure, temperature=None):
        """``(speed, reachable)``: the best exit speed a safe setting gives here.

        The most open safe whole step count is found by bisection (the peak
        overload falls as the valve closes); its speed, or the target if that
        speed reaches it (``reachable``). ``(None, False)`` when no setting is safe.
        """
        v_t = self.launcher.target_speed_mps
        if not self.safe(pressure, 0, temperature):
            if not self.safe(pressure, self.top, temperature):
                return None, False
            lo, hi = 0, self.top  # unsafe, safe
            while hi - lo > 1:
                mid = (lo + hi) // 2
                lo, hi = (lo, mid) if self.safe(pressure, mid, temperature) else (mid, hi)
            steps = hi
        else:
            steps = 0
        v = self.launch(pressure, steps, temperature).exit_speed_mps
        return (v_t, True) if v >= v_t else (v, False)


def claims_robustness(table, rows):
    """True when the table says it is robust (meta, columns or statuses)."""
    return bool(table.meta.get("robust")) or any(c in rows[0] for c in ROBUST_COLUMNS) or any(
        r["status"] in ROBUST_STATUSES for r in rows)


def check_table(table: Table, launcher: Launcher, max_overload_g: float | None = None, speed_tol_mps: float = 0.1,
                progress: Callable[[str], None] | None = None, robust: bool = False, every_step: bool = False,
                trusted_table_config: bool = False) -> CheckReport:
    """Validate and verify a table (rows, interpolation midpoints, optionally every step).

    Parameters
    ----------
    table : Table
    launcher : Launcher
        The pinned configuration (physics, limits, tolerances, valve).
    max_overload_g : float, optional
        Limit [g]; default ``launcher.max_overload_g``.
    speed_tol_mps : float
        Allowed exit-speed miss of points judged against the target or the best reachable speed [m/s].
    progress : callable, optional
        Called with a line ``check: k/N ...`` per point.
    robust : bool
        Also simulate every point at the corners of the tolerance box (automatic for robust tables).
    every_step : bool
        Also certify every depth between the rows (:func:`tpk_opt.check_steps.step_points`).
    trusted_table_config : bool
        Recorded in the report: ``launcher`` came from the table itself.

    Returns
    -------
    CheckReport

    Raises
    ------
    TableError
        The table fails validation or carries no usable metadata (before anything is simulated).
    """
    require_meta(table.meta)
    differences = meta_differences(table.meta, launcher, robust=True)
    try:
        rows = validate(table, launcher)
    except TableError as exc:
        if not differences:
            raise
        more = f" and {len(differences) - 1} more" if len(differences) > 1 else ""
        raise TableError(f"{exc}: the table was built for another configuration ({differences[0]}{more})") from None
    robust = robust or claims_robustness(table, rows)
    problems = meta_differences(table.meta, launcher, robust) + grid_differences(table.meta, rows)
    n_max = float(launcher.max_overload_g if max_overload_g is None else max_overload_g)
    sim = Resimulator(launcher, n_max, robust)
    todo = check_points(rows, launcher.sea)
    if every_step:
        todo += step_points(rows, launcher.sea)
    points = []
    for k, spec in enumerate(todo, 1):
        pt = _check_point(sim, spec, speed_tol_mps)
        points.append(pt)
        if progress:
            progress(f"check: {k}/{len(todo)} {pt.kind} depth {pt.depth_m:.2f} m, {pt.motor_steps} steps: "
                     + ("ok" if pt.passed else "VIOLATION"))
    return CheckReport(points, problems, n_max, launcher.target_speed_mps, speed_tol_mps, robust, every_step,
                       trusted_table_config)


def _between(kind, rows, sea):
    depth = sum(r["depth_m"] for r in rows) / len(rows)
    temps = [r.get("air_temperature_k") for r in rows]
    temp = None if temps[0] is None else sum(temps) / len(temps)
    if len(rows) == 2 and rows[0]["depth_m"] != rows[1]["depth_m"]:
        a, b = rows
        steps = carrier_steps(depth, a["depth_m"], a["motor_steps"], b["depth_m"], b["motor_steps"])
    else:  # along temperature, or a cell centre: the mean, rounded half up
        steps = int(math.floor(sum(r["motor_steps"] for r in rows) / len(rows) + 0.5))
    return point_spec(kind, depth, temp, steps, rows, sea)


def check_points(rows, sea):
    """The points to simulate: every row and every midpoint between neighbouring rows (dicts)."""
    row_specs = [point_spec("row", r["depth_m"], r.get("air_temperature_k"), r["motor_steps"], [r], sea, r)
                 for r in rows]
    if "air_temperature_k" not in rows[0]:
        todo = []
        for i, spec in enumerate(row_specs):
            todo.append(spec)
            if i + 1 < len(rows):
                todo.append(_between("midpoint", rows[i:i + 2], sea))
        return todo
    depths = sorted({r["depth_m"] for r in rows})
    temps = sorted({r["air_temperature_k"] for r in rows})
    grid = {(r["depth_m"], r["air_temperature_k"]): r for r in rows}
    todo = row_specs
    for a, b in zip(depths, depths[1:]):
        todo += [_between("midpoint", [grid[a, t], grid[b, t]], sea) for t in temps]
        todo += [_between("cell-centre", [grid[a, t], grid[a, u], grid[b, t], grid[b, u]], sea)
                 for t, u in zip(temps, temps[1:])]
    for d in depths:
        todo += [_between("midpoint", [grid[d, t], grid[d, u]], sea) for t, u in zip(temps, temps[1:])]
    return todo


class _RowContext:
    def __init__(self, sim, spec):
        self.sim, self.spec = sim, spec
        self.n_max, self.v_t, self.top = sim.n_max, sim.launcher.target_speed_mps, sim.top
        self.robust_worst = (lambda k: sim.worst(spec["pressure"], k, spec["temp"])[0]) if sim.robust else None

    def launch_at(self, steps):
        return self.sim.launch(self.spec["pressure"], steps, self.spec["temp"])


def _check_point(sim, spec, speed_tol):
    steps, row = spec["steps"], spec["row"]
    res = sim.launch(spec["pressure"], steps, spec["temp"])
    exits = res is not None and res.success
    pt = CheckPoint(spec["kind"], spec["depth"], spec["pressure"], steps, sim.area(steps),
                    res.exit_speed_mps if exits else None, None if res is None else res.peak_overload_g, spec["temp"])
    v_t = sim.launcher.target_speed_mps
    if pt.peak_overload_g is not None and pt.peak_overload_g > sim.n_max:
        pt.violations.append(f"peak overload {pt.peak_overload_g:.3f} g exceeds the limit {sim.n_max:g} g "
                             f"by {pt.peak_overload_g - sim.n_max:.3f} g")
    if row is not None:
        pt.violations += stated_figure_violations(row, res if exits else None)
        pt.violations += status_violations(row, res, _RowContext(sim, spec))
        if row["status"] == Status.OK:
            pt.expected_speed_mps = v_t
    elif spec["both_ok"]:
        pt.expected_speed_mps = v_t
    else:
        pt.expected_speed_mps, reachable = sim.best_speed(spec["pressure"], spec["temp"])
        if pt.expected_speed_mps is not None and not reachable:
            pt.notes.append(f"judged against the best safe speed {pt.expected_speed_mps:.4f} m/s (the target is "
                            "out of reach here)")
    if row is None:
        _judge_speed(pt, exits, speed_tol, v_t)
    elif pt.expected_speed_mps is not None and exits and abs(pt.exit_speed_mps - v_t) > speed_tol:
        pt.violations.append(f"exit speed {pt.exit_speed_mps:.3f} m/s misses the target {v_t:g} m/s by "
                             f"{pt.exit_speed_mps - v_t:+.3f} m/s (tolerance {speed_tol:g})")
    if sim.robust and (row is None or row["status"] not in (Status.NO_EXIT, Status.SOLVER_FAILED)):
        _check_corners(sim, pt, row, spec)
    return pt


def _judge_speed(pt, exits, speed_tol, v_t):
    """A point between rows against the target, or (out of reach) against the best safe speed."""
    expected = pt.expected_speed_mps
    if expected is None:
        return
    if not exits:
        pt.violations.append(f"no exit: the vehicle does not leave the tube, though {expected:.3f} m/s is "
                             "reachable here")
        return
    v = pt.exit_speed_mps
    if expected == v_t or v > v_t + speed_tol:
        if abs(v - v_t) > speed_tol:
            pt.violations.append(f"exit speed {v:.3f} m/s misses the target {v_t:g} m/s by {v - v_t:+.3f} m/s "
                                 f"(tolerance {speed_tol:g})")
    elif v < expected - speed_tol:  # out of reach: at least the best safe speed the gate finds
        pt.violations.append(f"exit speed {v:.3f} m/s is {expected - v:.3f} m/s below the best safe speed "
                             f"{expected:.4f} m/s here (tolerance {speed_tol:g})")


def _check_corners(sim, pt, row, spec):
    worst, k, corner = sim.worst(spec["pressure"], pt.motor_steps, spec["temp"])
    pt.worst_overload_g = worst
    desc = ", ".join(f"{name} = {value:.6g}" for name, value in corner.items())
    if math.isinf(worst):
        pt.violations.append(f"robust: the vehicle does not leave the tube at {k} steps, {desc}")
    elif worst > sim.n_max:
        pt.violations.append(f"robust: peak overload {worst:.3f} g exceeds the limit {sim.n_max:g} g by "
                             f"{worst - sim.n_max:.3f} g at {k} steps, {desc}")
    stated = None if row is None else row.get("worst_overload_g")
    if stated is not None and not math.isinf(worst) and abs(stated - worst) > STATED_OVERLOAD_TOL_G:
        pt.violations.append(f"stated worst-case overload {stated:.3f} g differs from the re-simulated "
                             f"{worst:.3f} g")
