"""Plan the test firings: which firings pin the fitted keys (or the lookup table) down best.

Optimal experiment design on the model's exact sensitivities. A candidate firing ``c`` measuring
figures ``f`` with standard deviations ``sigma_f`` carries the Fisher information
``F_c = J_c^T J_c``, ``J_c[f, k] = d f / d k / sigma_f`` (:class:`~tpk_opt.calibration.residuals.
FitProblem`'s Jacobian). A campaign's information is the sum of its firings' (and of the firings
already made, ``F_0``); its predicted covariance of the fitted keys is ``F^-1``, exact for a model
linear in its keys and measurements of the stated standard deviations.

Criteria (smaller is better):

* ``d`` (D-optimal): ``-ln det F``, the volume of the keys' confidence ellipsoid;
* ``table``: ``sum_d g_d^T F^-1 g_d``, the predicted variance of the lookup table's motor steps summed
  over its depths, with ``g_d = d steps_d / d k`` by the implicit function theorem at each row: a
  row on the target speed keeps ``v(s, k) = v*`` (``g = -(dv/dk) / (dv/ds)``), a row at the overload
  limit keeps ``n(s, k) = n_max`` (a robust-limited row, held by its worst corner, is taken at the
  nominal overload's gradient: the same direction, an approximation); a fully open row does not move.

The design is locally optimal: the sensitivities are taken at the configured values (calibrate
first and plan with the fitted configuration). ``robust`` takes the criterion at every corner of
the ``[tolerances]`` box and minimises the worst or the average.

Search: greedy (each firing the one that most improves the criterion given those before), then
Fedorov exchange (swap a planned firing for a candidate while that improves it). Candidates may be
chosen more than once: a repeated firing is a group of shots.
"""
import itertools
import math
from dataclasses import dataclass

import numpy as np

from tpk_opt.calibration.firings import Firing, Measurement
from tpk_opt.calibration.noise import prepare
from tpk_opt.calibration.residuals import FitProblem
from tpk_opt.calibration.status import PlanStatus
from tpk_opt.core.errors import InputError
from tpk_opt.core.status import Status

#: Standard deviations assumed for a measured figure when none is given (one shot) [its unit].
DEFAULT_STD = {"exit_speed_mps": 0.1, "peak_overload_g": 1.0, "peak_pressure_bar": 0.5, "exit_time_s": 0.001}
#: A stated standard deviation may lie this factor either side of :data:`DEFAULT_STD` (a deviation
#: beyond it is no instrument's, and its weight ``1 / std^2`` overflows the information).
STD_RANGE = 1e6
#: Candidate firings at most (each is one launch with its sensitivities, and the search compares them
#: all per planned firing: a plan of 10000 candidates runs for minutes).
MAX_CANDIDATES = 10000
CHUNK = 250  # candidates per call of the model when their information is taken (a progress line each)
#: Ridge (relative to the candidates' mean information) that keeps a singular start invertible.
RIDGE = 1e-10
#: Exchange passes at most.
MAX_PASSES = 50


@dataclass
class PlanResult:
    """A planned campaign beside an even spread of the same size.

    Attributes
    ----------
    firings : list of Firing
        The planned firings (measurements empty, their standard deviations set).
    picked : list of int
        Their candidates' positions.
    standard_errors, even_standard_errors : dict
        Predicted ``key -> s.e.`` of the plan and of the even spread [key units] (None: not identified).
    correlation, even_correlation : list of list or None
        Predicted correlations of the keys, of the plan and of the even spread (None: not identified).
    step_errors, even_step_errors : list of dict
        Per table depth: ``depth_m``, ``pressure_bar``, ``motor_steps`` and the predicted s.e. of the
        steps [steps].
    criterion, even_criterion : float
    message : str
    """

    firings: list
    picked: list
    standard_errors: dict
    even_standard_errors: dict
    correlation: list | None
    even_correlation: list | None
    step_errors: list
    even_step_errors: list
    criterion: float
    even_criterion: float
    criterion_name: str
    message: str
    status: PlanStatus = PlanStatus.OK

    @property
    def success(self):
        """True when the planned firings identify every key."""
        return self.status == PlanStatus.OK

    def to_dict(self):
        return {"firings": [f.inputs() for f in self.firings], "standard_errors": self.standard_errors,
                "even_standard_errors": self.even_standard_errors, "correlation": self.correlation,
                "even_correlation": self.even_correlation,
                "step_errors": self.step_errors, "even_step_errors": self.even_step_errors,
                "criterion": self.criterion_name, "criterion_value": _finite(self.criterion),
                "even_criterion_value": _finite(self.even_criterion), "status": self.status,
                "message": self.message}


def _finite(value):
    """A JSON number, or None where the criterion is infinite (the information is singular)."""
    return float(value) if math.isfinite(value) else None


def check_std(std):
    """A :class:`InputError` naming ``std`` for a deviation outside :data:`STD_RANGE` of its default."""
    from tpk_opt.config.keys import key_unit

    for name, value in (std or {}).items():
        low, high = DEFAULT_STD[name] / STD_RANGE, DEFAULT_STD[name] * STD_RANGE
        if not low <= value <= high:
            raise InputError(f"std: {name}={value:g}: no measurement of it is that "
                             f"{'precise' if value < low else 'imprecise'} (from {low:g} to {high:g} "
                             f"{key_unit(name)})")


def check_candidates(count, what="candidates"):
    """A :class:`InputError` naming ``what`` for more than :data:`MAX_CANDIDATES` candidates."""
    if count > MAX_CANDIDATES:
        raise InputError(f"{what}: {count} candidate firings is too many (at most {MAX_CANDIDATES}: a coarser grid "
                         "or fewer candidates)")


def candidate_information(launcher, candidates, keys, measure, std, progress=None):
    """``(infos, kept)``: per candidate that exits the ``(k, k)`` information, and the candidates kept
    (taken :data:`CHUNK` candidates at a time, a ``progress`` line each)."""
    infos, kept = [], []
    for start in range(0, len(candidates), CHUNK):
        chunk = candidates[start:start + CHUNK]
        firings = [Firing(c.line, c.pressure_bar, c.depth_m, c.launcher_values, c.valve,
                          {f: Measurement(1.0, std[f]) for f in measure}) for c in chunk]
        ev = FitProblem(launcher, firings, keys, "candidate").evaluate([getattr(launcher, k) for k in keys])
        for i, c in enumerate(chunk):
            rows = ev.owners == i
            if rows.any():
                j = ev.jacobian[rows]
                infos.append(j.T @ j)
                kept.append(c)
        if progress:
            progress(f"calibrate --plan: sensitivities of {start + len(chunk)}/{len(candidates)} candidates")
    return np.array(infos).reshape(len(infos), len(keys), len(keys)), kept


def data_information(launcher, data, keys):
    """The information of firings already made (their measurements' standard deviations; the noise
    floor, :data:`~tpk_opt.calibration.noise.DEFAULT_NOISE`, where none is given and the firings were
    not prepared with other floors)."""
    if not data:
        return np.zeros((len(keys), len(keys)))
    data, _, _ = prepare(data)
    ev = FitProblem(launcher, data, keys).evaluate([getattr(launcher, k) for k in keys])
    return ev.jacobian.T @ ev.jacobian


#: The table rows whose motor steps move with the fitted keys in the ``table`` criterion
#: (:func:`step_gradients`): a row on the target speed (``ok``) or held at the overload limit; every
#: other row is taken not to move.
MOVING_ROWS = frozenset({Status.OK, Status.OVERLOAD_LIMITED, Status.ROBUST_LIMITED})


def step_gradients(launcher, table, keys):
    """Per table row ``(row, g)``: ``g = d motor_steps / d key`` at the row (None: the row does not move)."""
    out = []
    for row in table.rows:
        if (status := row["status"]) not in MOVING_ROWS or row.get("exit_speed_mps") is None:
            out.append((row, None))
            continue
        figure = "exit_speed_mps" if status == Status.OK else "peak_overload_g"
        s = int(row["motor_steps"])
        probe = Firing(0, row["pressure_bar"], None, {}, ("motor_steps", s), {figure: Measurement(1.0, 1.0)})
        ev = FitProblem(launcher, [probe], keys).evaluate([getattr(launcher, k) for k in keys])
        # d figure / d step by the area's slope per step (a central difference of the valve's steps)
        near = [Firing(0, row["pressure_bar"], None, {}, ("motor_steps", s + d), {figure: Measurement(1.0, 1.0)})
                for d in (-1, 1)]
        ends = FitProblem(launcher, near, ()).evaluate([], jacobian=False)
        if len(ends.residuals) < 2:
            out.append((row, None))
            continue
        per_step = (ends.residuals[1] - ends.residuals[0]) / 2.0
        out.append((row, -ev.jacobian[0] / per_step))
    return out


def _criterion(name, info, weight):
    if name == "d":
        sign, logdet = np.linalg.slogdet(info)
        return -logdet if sign > 0 else math.inf
    try:
        return float(np.trace(weight @ np.linalg.inv(info)))
    except np.linalg.LinAlgError:
        return math.inf


def _score(name, infos_by_corner, base_by_corner, design, weights, ridge, how):
    values = [_criterion(name, base + ridge + infos[design].sum(axis=0), w)
              for infos, base, w in zip(infos_by_corner, base_by_corner, weights)]
    return max(values) if how == "worst" else float(np.mean(values))


def choose(infos_by_corner, base_by_corner, weights, n, name="d", how="worst", progress=None):
    """Greedy then exchange: the positions of ``n`` candidates (repeats allowed) that minimise the
    criterion (over corners: the worst or the average); a ``progress`` line per firing and pass."""
    scale = np.mean([np.trace(i) for i in infos_by_corner[0]]) or 1.0
    ridge = RIDGE * scale * np.eye(infos_by_corner[0].shape[1])
    m = infos_by_corner[0].shape[0]
    design = []
    for k in range(n):
        scores = [_score(name, infos_by_corner, base_by_corner, design + [c], weights, ridge, how) for c in range(m)]
        design.append(int(np.argmin(scores)))
        if progress:
            progress(f"calibrate --plan: firing {k + 1}/{n} chosen from {m} candidates")
    best = _score(name, infos_by_corner, base_by_corner, design, weights, ridge, how)
    for passes in range(MAX_PASSES):
        if progress:
            progress(f"calibrate --plan: exchange pass {passes + 1}/{MAX_PASSES} at most")
        improved = False
        for i, c in itertools.product(range(n), range(m)):
            if design[i] == c:
                continue
            trial = design[:i] + [c] + design[i + 1:]
            value = _score(name, infos_by_corner, base_by_corner, trial, weights, ridge, how)
            if value < best * (1 - 1e-12) - 1e-15:
                design, best, improved = trial, value, True
        if not improved:
            break
    return sorted(design), best


def even_spread(m, n):
    """``n`` candidate positions spread evenly over ``m`` (in the candidates' order)."""
    return [int(round(x)) for x in np.linspace(0, m - 1, n)] if n > 1 else [m // 2]


def _inverse(info, scales):
    """``info^-1``, or None where the information does not identify every key (the scaled matrix's
    condition number beyond 1e12)."""
    d = np.diag(scales)
    scaled = d @ info @ d
    if not np.all(np.isfinite(scaled)) or np.linalg.cond(scaled) > 1e12:
        return None
    return d @ np.linalg.inv(scaled) @ d


def predicted(info, keys, scales):
    """``(standard errors, correlation)`` of the keys from an information matrix (None where singular)."""
    cov = _inverse(info, scales)
    if cov is None or np.any(np.diag(cov) <= 0):
        return {k: None for k in keys}, None
    se = np.sqrt(np.diag(cov))
    return dict(zip(keys, (float(v) for v in se))), (cov / np.outer(se, se)).tolist()


def step_errors(gradients, info, scales):
    """Per table row the predicted s.e. of its motor steps under the information ``info`` (None where
    the information does not identify the keys and the row moves with them)."""
    cov = _inverse(info, scales)
    out = []
    for row, g in gradients:
        se = 0.0 if g is None else (None if cov is None else float(math.sqrt(max(g @ cov @ g, 0.0))))
        out.append({"depth_m": row.get("depth_m"), "pressure_bar": row["pressure_bar"],
                    "motor_steps": row["motor_steps"], "status": row["status"], "steps_se": se})
    return out


def validate_plan(n, keys, measure, data):
    """One-line errors for a plan that cannot identify its keys."""
    if not isinstance(n, int) or n < 1 or n > 1000:
        raise InputError(f"--plan {n!r}: the number of firings must be a whole number in 1 ... 1000")
    have = n * len(measure) + sum(len(f.measured) for f in data)
    if have < len(keys):
        raise InputError(f"--plan {n}: {n} firing(s) measuring {len(measure)} figure(s) give {have} values for "
                         f"{len(keys)} fitted keys; plan more firings or measure more figures")


def grid_candidates(launcher, pressures_bar=None, depths_m=None, charges_bar=None, motor_steps=None):
    """Candidate firings on a grid: every operating point (pressures or depths; default the table's
    2 ... 11 bar) with every charge (default the configured one) and valve setting (default fully open)."""
    from tpk_opt.tables.table import operating_points

    depths, pressures = operating_points(launcher, pressures_bar, depths_m)
    given_depths = depths_m is not None
    if charges_bar is not None:
        low = float(np.max(pressures))
        bad = [c for c in charges_bar if not low < c <= 2000.0]
        if bad:
            raise InputError(f"charges {bad[0]:g}: a charge must be above every candidate's outboard pressure "
                             f"({low:g} bar) and at most 2000 bar")
    if motor_steps is not None:
        bad = [s for s in motor_steps if s != int(s) or not 0 <= s <= launcher.max_motor_steps]
        if bad:
            raise InputError(f"valve_steps {bad[0]:g}: a setting is a whole number of motor steps in 0 ... "
                             f"{launcher.max_motor_steps} (closed)")
    check_candidates(len(depths) * (1 if charges_bar is None else len(charges_bar))
                     * (1 if motor_steps is None else len(motor_steps)))
    out = []
    for (d, p), charge, steps in itertools.product(zip(depths, pressures), charges_bar if charges_bar is not None
                                                   else [None], motor_steps if motor_steps is not None else [None]):
        values = {} if charge is None else {"cylinder_pressure_bar": float(charge)}
        valve = None if steps is None else ("motor_steps", int(steps))
        out.append(Firing(len(out) + 1, float(p), float(d) if given_depths else None, values, valve))
    return out


def corner_launchers(launcher):
    """The launcher at every corner of its ``[tolerances]`` box (the box itself zeroed at a corner)."""
    from tpk_opt.config.tolerances import corners, toleranced

    axes = {t.si_name: t for t in toleranced(launcher)}
    zero = {f"tolerance_{t.key}": 0.0 for t in axes.values()}
    return [launcher.replace(**zero, **{axes[si].key: v / axes[si].to_si for si, v in c.items()})
            for c in corners(launcher)]


def plan_firings(launcher, candidates, keys, n, measure=("exit_speed_mps",), std=None, data=(), criterion="d",
                 robust=None, table=None, progress=None):
    """Choose ``n`` firings from ``candidates`` that pin ``keys`` down best.

    Parameters
    ----------
    launcher : Launcher
        The current values: the design is locally optimal at them.
    candidates : list of Firing
        The firings that could be made (measurements ignored).
    keys : sequence of str
        The keys the campaign is to fit.
    n : int
        Firings to plan.
    measure : sequence of str
        The figures each firing measures (:data:`~tpk_opt.calibration.firings.MEASURABLE`).
    std : dict, optional
        Standard deviation of one measurement per figure (default :data:`DEFAULT_STD`).
    data : list of Firing
        Firings already made: the plan is the next best firings given them.
    criterion : {"d", "table"}
    robust : {None, "worst", "average"}
        Take the criterion over the tolerance box's corners.
    table : Table, optional
        The lookup table of the ``table`` criterion and of the step errors reported (default: the
        configuration's default table, built here).

    Returns
    -------
    PlanResult
    """
    from tpk_opt.tables.table import build_table

    check_std(std)
    check_candidates(len(candidates))
    std = {**DEFAULT_STD, **(std or {})}
    validate_plan(n, keys, measure, data)
    if "opening_time_s" in keys and launcher.opening_time_s == 0:
        # the ramp's effect grows with its square (v(T) - v(0) ~ -k T^2): the one-sided derivative is 0
        raise InputError("--fit opening_time_s: at an instant opening (opening_time_s = 0) the figures change "
                         "with its square, so no firing carries first-order information about it; plan at the "
                         "opening time you expect (--config with [valve] opening_time_s > 0)")
    if "release_force_n" in keys and launcher.release_force_n == 0:
        raise InputError("--fit release_force_n: without a holdback (release_force_n = 0) the figures change with "
                         "its square, so no firing carries first-order information about it; plan at the release "
                         "force you expect (--config with [launcher] release_force_n > 0)")
    if criterion not in ("d", "table"):
        raise InputError(f"--criterion {criterion!r}: must be d or table")
    if table is None:
        table = build_table(launcher, refine=False)
    points = corner_launchers(launcher) if robust else [launcher]
    infos, bases, weights, gradients, kept = [], [], [], [], None
    for i, la in enumerate(points):
        if progress and robust:
            progress(f"calibrate --plan: information at corner {i + 1}/{len(points)}")
        info, kept_here = candidate_information(la, candidates, keys, measure, std, None if robust else progress)
        if kept is None:
            kept = kept_here
        elif [c.line for c in kept_here] != [c.line for c in kept]:
            raise InputError("--robust: a candidate leaves the tube at some corners of the box and not at others; "
                             "remove the candidates near the launcher's reach")
        grads = step_gradients(la, table, keys)
        gradients.append(grads)
        infos.append(info)
        bases.append(data_information(la, list(data), keys))
        weights.append(sum((np.outer(g, g) for _, g in grads if g is not None), np.zeros((len(keys), len(keys)))))
    if not kept:
        raise InputError("candidates: no candidate firing leaves the tube (nothing could be measured)")
    picked, value = choose(infos, bases, weights, n, criterion, robust or "worst", progress)
    even = even_spread(len(kept), n)
    even_value = _score(criterion, infos, bases, even, weights, 0.0, robust or "worst")
    nominal_info, nominal_base = infos[0], bases[0]
    grads = gradients[0] if not robust else step_gradients(launcher, table, keys)  # the corners' are not nominal
    scales = np.array([abs(getattr(launcher, k)) or 1.0 for k in keys])
    se, corr = predicted(nominal_base + nominal_info[picked].sum(axis=0), keys, scales)
    even_se, even_corr = predicted(nominal_base + nominal_info[even].sum(axis=0), keys, scales)
    planned = [Firing(i + 1, kept[c].pressure_bar, kept[c].depth_m, kept[c].launcher_values, kept[c].valve,
                      {f: Measurement(math.nan, std[f]) for f in measure}) for i, c in enumerate(picked)]
    dropped = len(candidates) - len(kept)
    message = (f"{n} firing(s) from {len(kept)} candidates"
               + (f" ({dropped} that do not exit left out)" if dropped else "")
               + "; locally optimal at the configured values"
               + (f", over the tolerance box ({robust})" if robust else ""))
    return PlanResult(planned, picked, se, even_se, corr, even_corr,
                      step_errors(grads, nominal_base + nominal_info[picked].sum(axis=0), scales),
                      step_errors(grads, nominal_base + nominal_info[even].sum(axis=0), scales),
                      float(value), float(even_value), criterion, message,
                      PlanStatus.OK if all(v is not None for v in se.values()) else PlanStatus.NOT_IDENTIFIABLE)
