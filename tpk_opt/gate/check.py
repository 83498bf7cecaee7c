"""``tpk-opt check``: the gate. Validate a lookup table, then verify it by independent re-simulation.

What the gate trusts: nothing in the file. Physics, limits, tolerance box and
valve characteristic come from the configuration it is given (the embedded
defaults unless the caller passes another); the table's metadata is compared
with it key by key (:mod:`tpk_opt.gate.pinned_config`), its rows must be exactly
the grid it declares, and every stated figure and status is compared with
the re-simulation (:mod:`tpk_opt.gate.claims`).

Re-simulation: :func:`tpk_opt.model.simulate.simulate`, CVODES (Adams-Moulton,
rtol 1e-10, atol 1e-12 on scaled states, adaptive steps), exit located by
Newton on x = L, true peak by Newton on dn/dt = 0. It shares the model
equations with the optimiser but none of its discretisation (the optimiser
uses a fixed RK4 grid), and this module imports nothing of the optimiser.

Points: every row at its motor steps, and the midpoint of every pair of
neighbouring rows at the steps the carrier applies there
(:mod:`tpk_opt.gate.points`; :func:`tpk_opt.config.tablefile.carrier_steps`, on the rows' whole millimetres: the
carrier's rule exactly; in a 2-D table also every cell centre, bilinear, and
along every row, in the air temperature, as many points as the bound of
:func:`tpk_opt.gate.search.bounded_points` needs to keep the interpolation
between columns under the limit). Every point must keep the peak overload under
the limit. A row that claims ``ok`` and a point between two ``ok`` rows must
meet the target within ``speed_tol_mps``. Every other point, whatever its
status claims, is judged against the best safe setting the gate finds there
itself (:func:`tpk_opt.gate.search.best_safe_setting`, the whole step range,
no monotonicity assumed): no safe whole step count may come closer to the
target by more than ``speed_tol_mps``. With ``robust`` (automatic for a table that
claims robustness) every point is also simulated at the 16 corners of the tolerance box and at the steps +- the step
tolerance, and "safe" means safe at all of them. ``every_step`` adds
:mod:`tpk_opt.gate.steps` (a 2-D table: :mod:`tpk_opt.gate.steps_2d`, whose
``step-bound`` points are corners that bound a step count over part of a cell,
not points the carrier applies).
"""
import math
from collections.abc import Callable
from dataclasses import asdict, dataclass, field

from tpk_opt.config.digest import launcher_digest
from tpk_opt.config.params import Launcher
from tpk_opt.config.tablefile import Table, validate
from tpk_opt.core.errors import SolverError, TableError
from tpk_opt.core.status import PointKind, Status
from tpk_opt.gate.claims import (
    STATED_OVERLOAD_TOL_G,
    STATED_SPEED_TOL_MPS,
    figure_text,
    stated_figure_violations,
    status_violations,
)
from tpk_opt.gate.notes import one_line_per_kind
from tpk_opt.gate.pinned_config import claims_robustness, meta_differences, require_meta, structural_problems
from tpk_opt.gate.points import check_points, complete_points, temperature_points
from tpk_opt.gate.resimulator import Resimulator
from tpk_opt.gate.steps import step_points
from tpk_opt.gate.steps_2d import step_points_2d


@dataclass
class CheckPoint:
    """One re-simulated point of a table (figures at the nominal launcher).

    ``expected_speed_mps`` is what the point's speed was judged against
    (the target, or the best safe speed the gate found there; ``None`` when
    nothing exits); ``best_setting`` the gate's search there (``None`` where the
    point meets the target and no search was needed).
    """

    kind: PointKind
    depth_m: float
    pressure_bar: float
    motor_steps: int
    area_mm2: float
    exit_speed_mps: float | None
    peak_overload_g: float | None
    air_temperature_k: float | None = None
    worst_overload_g: float | None = None
    expected_speed_mps: float | None = None
    best_setting: dict | None = None
    bounds: dict | None = None  # a step-bound corner: the steps, depths and temperatures it bounds, and the figure
    #: False: a point of the carrier's path between rows that do not both claim the target; it bounds the path's
    #: overload, and the speed there is judged at the rows and the midpoint (:mod:`tpk_opt.gate.path`)
    speed_judged: bool = True
    violations: list = field(default_factory=list)
    notes: list = field(default_factory=list)

    @property
    def passed(self):
        return not self.violations

    def to_dict(self):
        """The point as JSON holds it (``json_figure``: a corner that does not exit, ``inf``, as a string)."""
        return {**{name: json_figure(value) for name, value in asdict(self).items()}, "passed": self.passed}


def json_figure(value):
    """A figure as the gate's JSON holds it: a non-finite float (the worst overload of a corner that
    does not leave the tube is ``inf``) as its string, which strict JSON can carry."""
    return str(value) if isinstance(value, float) and not math.isfinite(value) else value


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
    complete: bool = True  # False: rows and midpoints only (``midpoints_only``), not a proof between them
    #: The configuration's digest (:func:`tpk_opt.config.digest.launcher_digest`), the one the table's
    #: header, its JSON export and the report state.
    configuration_sha256: str | None = None

    @property
    def passed(self):
        return not self.problems and all(p.passed for p in self.points)

    def judged_what(self):
        """What the points are, in words (the check's summary line and the report say it)."""
        if not self.complete:
            what = "rows and midpoints only: not a proof of the steps between rows"
        else:
            two_d = any(p.air_temperature_k is not None for p in self.points)
            what = "rows and the carrier's path at every millimetre" + (
                " and tenth of a kelvin" if two_d else "") + (", every step" if self.every_step else "")
        return what + (", every tolerance corner" if self.robust else "")

    def violations(self):
        """``(point or None, line)`` of every violation, table-level problems first."""
        return [(None, v) for v in self.problems] + [(p, v) for p in self.points for v in p.violations]

    def shown_notes(self, every=False):
        """``(point or None, note)`` to show a reader: one line per kind of note (notes that differ
        only in their numbers), with the count and the depths where more than one point has it, the
        first point's note as its example (``every``: each point's notes instead); the notes of the
        ``step-bound`` corners of a 2-D ``every_step`` (thousands) summed up in one line."""
        bounds = [p for p in self.points if p.kind == PointKind.STEP_BOUND]
        shown = [(p, n) for p in self.points if p.kind != PointKind.STEP_BOUND for n in p.notes]
        if not every:
            shown = one_line_per_kind(shown)
        if bounds:
            shown.append((None, f"every step: {len(bounds)} step-bound corners certify the step counts of the "
                                "cells between the single-column points (their notes in --json)"))
        return shown

    def to_dict(self):
        return {"passed": self.passed, "complete": self.complete, "robust": self.robust, "every_step": self.every_step,
                "trusted_table_config": self.trusted_table_config, "max_overload_g": self.max_overload_g,
                "target_speed_mps": self.target_speed_mps, "speed_tol_mps": self.speed_tol_mps,
                "n_points": len(self.points), "n_violations": len(self.violations()), "problems": self.problems,
                "configuration_sha256": self.configuration_sha256, "points": [p.to_dict() for p in self.points]}


def check_table(table: Table, launcher: Launcher, max_overload_g: float | None = None, speed_tol_mps: float = 0.1,
                progress: Callable[[str], None] | None = None, robust: bool = False, every_step: bool = False,
                trusted_table_config: bool = False, workers: int = 1, midpoints_only: bool = False) -> CheckReport:
    """Validate and verify a table: every row, and the carrier's setting at every millimetre between rows.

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
        Also certify every depth between the rows (:func:`tpk_opt.gate.steps.step_points`; a 2-D table:
        every step count the carrier applies in every cell, :func:`tpk_opt.gate.steps_2d.step_points_2d`).
    trusted_table_config : bool
        Recorded in the report: ``launcher`` came from the table itself.
    workers : int
        Processes that judge the points (1: this process); the report is the same either way.
    midpoints_only : bool
        Judge the rows and the midpoint between rows only (quick, for exploration; not a proof of the
        steps the carrier applies between them). By default the carrier's path between every two rows
        is bounded at every millimetre (:mod:`tpk_opt.gate.path`).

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
    problems = structural_problems(table, rows, launcher, robust)
    n_max = float(launcher.max_overload_g if max_overload_g is None else max_overload_g)
    sim = Resimulator(launcher, n_max, robust)
    todo = (check_points(rows, launcher.sea) if midpoints_only else complete_points(
        sim, rows, launcher.sea, speed_tol_mps)) + temperature_points(sim, rows, launcher.sea, speed_tol_mps)
    bounds = []
    if every_step and "air_temperature_k" in rows[0]:
        bounds, leaves = step_points_2d(sim, rows, launcher.sea, speed_tol_mps, progress)
        todo += leaves
    elif every_step:
        todo += step_points(rows, launcher.sea)
    todo = [spec for spec in todo if not spec.withheld]  # the carrier does not fire there
    points = []
    if workers > 1 and len(todo) > 1:  # shared out in runs of neighbouring points, back in order
        from tpk_opt.core.workers import ordered_map
        jobs = [(launcher, n_max, robust, spec, speed_tol_mps) for spec in todo]
        _WORKER_SIM.clear()
        _WORKER_SIM[launcher, n_max, robust] = sim  # a forked worker starts with the launches made so far
        count = min(workers, len(jobs))
        judged = ordered_map(_judged_alone, [jobs], count, chunksize=max(1, len(jobs) // (POINT_RUNS * count)))
    else:
        judged = (judged_point(sim, spec, speed_tol_mps) for spec in todo)
    for k, pt in enumerate(judged, 1):
        points.append(pt)
        if progress:
            progress(f"check: {k}/{len(todo)} {pt.kind} depth {pt.depth_m:.2f} m, {pt.motor_steps} steps: "
                     + ("ok" if pt.passed else "VIOLATION"))
    _WORKER_SIM.clear()
    points += [_bound_point(sim, spec) for spec in bounds]
    return CheckReport(points, problems, n_max, launcher.target_speed_mps, speed_tol_mps, robust, every_step,
                       trusted_table_config, not midpoints_only, launcher_digest(launcher))


def judged_point(sim, spec, speed_tol_mps):
    """The :class:`CheckPoint` of one point of :func:`check_table` (``sim``: a :class:`Resimulator`)."""
    try:
        return _check_point(sim, spec, speed_tol_mps)
    except SolverError as exc:  # nothing the point states can be verified: it fails
        return CheckPoint(spec.kind, spec.depth, spec.pressure, spec.steps, sim.area(spec.steps),
                          None, None, spec.temp, violations=[f"the gate cannot re-simulate this point: {exc}"])


#: Runs of neighbouring points per worker process that ``check --workers`` shares the points out in
#: (neighbours share launches: a row's own, its claims' and its search's; more runs balance the load).
POINT_RUNS = 8
#: The resimulator of a worker process by ``(launcher, limit, robust)`` (:func:`_judged_alone`): a forked
#: worker inherits the parent's, with the launches of the path and the rows so far, and keeps it for
#: every point it judges; a worker started afresh (no fork) makes its own once.
_WORKER_SIM: dict[tuple[Launcher, float, bool], Resimulator] = {}


def _judged_alone(job):
    """``judged_point`` of ``job = (launcher, limit, robust, spec, speed_tol)`` in a worker process, on
    the worker's resimulator (:data:`_WORKER_SIM`): the points one worker judges share their launches."""
    launcher, n_max, robust, spec, speed_tol_mps = job
    sim = _WORKER_SIM.get((launcher, n_max, robust))
    if sim is None:
        _WORKER_SIM.clear()
        sim = _WORKER_SIM[launcher, n_max, robust] = Resimulator(launcher, n_max, robust)
    return judged_point(sim, spec, speed_tol_mps)


class _RowContext:
    def __init__(self, sim, spec):
        self.sim, self.spec = sim, spec
        self.n_max, self.v_t, self.top = sim.n_max, sim.launcher.target_speed_mps, sim.top
        self.robust_worst = (lambda k: sim.worst(spec.pressure, k, spec.temp)[0]) if sim.robust else None

    def launch_at(self, steps):
        """The launch at other ``steps`` of the point (``None`` where the integrator cannot follow it:
        unknown, never a safe setting, as in the search)."""
        try:
            return self.sim.launch(self.spec.pressure, steps, self.spec.temp)
        except SolverError:
            return None


def _check_point(sim, spec, speed_tol):
    steps, row = spec.steps, spec.row
    res = sim.launch(spec.pressure, steps, spec.temp)
    exits = res is not None and res.success
    pt = CheckPoint(spec.kind, spec.depth, spec.pressure, steps, sim.area(steps),
                    res.exit_speed_mps if exits else None, None if res is None else res.peak_overload_g, spec.temp,
                    speed_judged=spec.judge_speed)
    # a row with no safe setting is never fired (the firmware's do-not-fire code): its claim is verified
    # by claims.py (over the limit or no exit at its steps, and no safe step count by the search)
    fired = row is None or row["status"] not in (Status.SOLVER_FAILED, Status.NO_SAFE_SETTING)
    if fired and pt.peak_overload_g is not None and pt.peak_overload_g > sim.n_max:
        pt.violations.append(f"peak overload {pt.peak_overload_g:.3f} g exceeds the limit {sim.n_max:g} g "
                             f"by {pt.peak_overload_g - sim.n_max:.3f} g")
    if row is not None:
        pt.violations += stated_figure_violations(row, res)
        pt.violations += status_violations(row, res, _RowContext(sim, spec))
    if row is not None and row["status"] == Status.NO_SAFE_SETTING:
        pt.notes.append("no safe setting: the carrier does not fire here nor between this row and its "
                        "neighbours (the firmware's do-not-fire code); those points are not judged")
    if fired and spec.judge_speed:
        _judge_speed(sim, pt, spec, exits, speed_tol)
    if fired and sim.robust:
        _check_corners(sim, pt, row, spec)
    return pt


def _bound_point(sim, spec):
    """A corner that bounded a step count over part of a 2-D cell (it passed; its note says what it bounds)."""
    res = sim.launch(spec.pressure, spec.steps, spec.temp)
    exits = res is not None and res.success
    pt = CheckPoint(spec.kind, spec.depth, spec.pressure, spec.steps, sim.area(spec.steps),
                    res.exit_speed_mps if exits else None, None if res is None else res.peak_overload_g,
                    spec.temp, notes=[spec.note])
    pt.bounds = spec.bounds
    if sim.robust and pt.bounds["figure"] == "overload":
        pt.worst_overload_g = sim.worst(spec.pressure, spec.steps, spec.temp, exit_needed=False)[0]
    if pt.bounds["figure"] != "overload":
        pt.expected_speed_mps = sim.launcher.target_speed_mps
    return pt


def _judge_speed(sim, pt, spec, exits, speed_tol):
    """Against the target where the point claims it (an ``ok`` row, between two ``ok`` rows), and
    everywhere against the best safe setting the gate finds: none may come closer to the target by
    more than ``speed_tol``."""
    v_t, row = sim.launcher.target_speed_mps, spec.row
    what = "exit speed" if row is None else f"status {row['status']}: exit speed"
    claims_target = spec.both_ok  # an ok row, or a point between two ok rows
    miss = abs(pt.exit_speed_mps - v_t) if exits else None
    if exits and miss <= speed_tol:
        pt.expected_speed_mps = v_t
        return
    if claims_target and exits:
        pt.expected_speed_mps = v_t
        pt.violations.append(f"exit speed {pt.exit_speed_mps:.3f} m/s misses the target {v_t:g} m/s by "
                             f"{pt.exit_speed_mps - v_t:+.3f} m/s (tolerance {speed_tol:g})")
        return
    beat = miss - speed_tol if exits else math.inf  # any safe count that exits disproves a no-exit point
    best = sim.best(spec.pressure, spec.temp, beat, (pt.motor_steps,))
    pt.best_setting = {"steps": best.steps, "exit_speed_mps": best.exit_speed_mps,
                       "peak_overload_g": best.peak_overload_g, "launches": best.evaluations}
    if best.exhausted:
        pt.violations.append(f"the gate could not bound the best safe setting here within {best.evaluations} "
                             "launches")
    if best.steps is None:
        pt.expected_speed_mps = pt.exit_speed_mps
        if exits:
            pt.notes.append(f"judged against the best safe setting: none is closer to the target by more than "
                            f"{speed_tol:g} m/s ({best.evaluations} step counts searched)")
        return
    pt.expected_speed_mps = best.exit_speed_mps
    if not exits:
        pt.violations.append(f"{'' if row is None else what.split(':')[0] + ': '}no exit: the vehicle does not "
                             f"leave the tube, but the gate's search finds a safe setting here: {best.describe()}")
        return
    pt.violations.append(f"{what} {pt.exit_speed_mps:.3f} m/s misses the target {v_t:g} m/s by "
                         f"{pt.exit_speed_mps - v_t:+.3f} m/s, but the gate's search finds a safe setting closer to "
                         f"the target here: {best.describe()} (tolerance {speed_tol:g} m/s)")


def _check_corners(sim, pt, row, spec):
    """The point at every corner of the tolerance box; a row's stated worst case and speed range.

    A ``no-exit`` row claims no exit, so there its corners' peaks count whether they exit or not.
    """
    no_exit = row is not None and row["status"] == Status.NO_EXIT
    worst, k, corner = sim.worst(spec.pressure, pt.motor_steps, spec.temp, exit_needed=not no_exit)
    pt.worst_overload_g = worst
    desc = ", ".join(f"{name} = {value:.6g}" for name, value in corner.items())
    if math.isinf(worst):
        pt.violations.append(f"robust: the vehicle does not leave the tube at {k} steps, {desc}")
    elif worst > sim.n_max:
        pt.violations.append(f"robust: peak overload {worst:.3f} g exceeds the limit {sim.n_max:g} g by "
                             f"{worst - sim.n_max:.3f} g at {k} steps, {desc}")
    if row is None or no_exit:
        return
    stated = row.get("worst_overload_g")
    if stated is not None and not math.isinf(worst) and abs(stated - worst) > STATED_OVERLOAD_TOL_G:
        pt.violations.append(f"stated worst-case overload {stated:.3f} g differs from the re-simulated "
                             f"{worst:.3f} g")
    for column, actual in zip(("speed_min_mps", "speed_max_mps"),
                              sim.speed_range(spec.pressure, pt.motor_steps, spec.temp)):
        if column not in row:
            continue
        stated = row[column]
        if (stated is None) != (actual is None) or (
                stated is not None and abs(stated - actual) > STATED_SPEED_TOL_MPS):
            pt.violations.append(f"stated {column} = {figure_text(stated, 'm/s')} differs from the re-simulated "
                                 f"{figure_text(actual, 'm/s')} over the tolerance box (tolerance "
                                 f"{STATED_SPEED_TOL_MPS:g} m/s)")
