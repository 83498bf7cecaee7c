"""What a fit to firings pins down, how well, and whether it is to be trusted.

Every residual is in its measurement's standard errors (a stated ``_std``, the noise floor of a figure
without one, or the scatter of repeated rows: :mod:`tpk_opt.calibration.noise`), so the misfit is a
chi-squared on ``dof`` = residuals less free keys, counted over distinct operating points.

* **Intervals.** The misfit may rise at an interval's end by ``max(z^2, t^2 chi^2/dof)``: the wider of
  the interval the deviations give (the normal quantile ``z``: they are stated, not estimated) and the
  one the residual scatter gives (Student's ``t`` at ``dof``: a variance estimated from ``dof``
  degrees of freedom). If the deviations are right, the intervals cover the truth in at least 95 %
  of campaigns (about 97 % at 10 degrees of freedom, 96 % at 30, for a model linear in its keys);
  if the firings scatter more than stated, they widen with that scatter and Student's t, and cover
  95 % again. Few degrees of freedom make t large; with none, no interval is given (nothing could
  check the deviations or the model). Standard errors are ``sqrt(max(1, chi^2/dof) C_kk)``.
* **Where it comes from**, per key: which deviations carry its variance (the share of each kind,
  :func:`~tpk_opt.calibration.fit_statistics.variance_shares`), which quantile won, and whether the
  end is Fisher's or the profile likelihood's, or lies at a search bound (then the true interval is
  wider than shown).
* **Status.** ``misfit`` where ``P(chi2_dof >= chi^2) <`` :data:`MISFIT_P` (the firings scatter far
  beyond their deviations: a unit error, an outlier, or physics the model lacks), ``at-bound``
  where a key is held at a bound of the search, and before them the failures ``outcome-violated``,
  ``not-converged`` and ``not-identifiable``. A fit that cannot identify its keys still reports the
  product of two keys' powers that the data do identify, with its interval.
"""
import math
from dataclasses import dataclass, field

import numpy as np

from tpk_opt.calibration import fit_statistics as stats
from tpk_opt.calibration.intervals import confidence_intervals, fisher_intervals
from tpk_opt.calibration.status import FitStatus

#: Confidence level of the intervals [-].
LEVEL = 0.95
#: Below this many degrees of freedom the fit says that the firings can hardly test their deviations.
FEW_DOF = 5
#: Tail probability of the misfit below which the fit is a ``misfit`` (one campaign in a thousand of
#: a right model with right deviations) [-].
MISFIT_P = 1e-3
#: How the kinds of deviation are named in the text.
SOURCE_NAMES = {"stated": "stated _std", "floor": "noise floor", "repeats": "scatter of repeated rows",
                "relative": "relative error"}
#: Ratios of a measured to a model value that suggest a unit error (ms for s, km/h for m/s, ...).
UNIT_RATIOS = (3.6, 9.80665) + tuple(10.0 ** k for k in range(1, 7))


@dataclass
class Assessment:
    """A fit's uncertainty and verdict, per key in the problem's order (None where not given)."""

    dof: int
    standard_errors: list
    intervals: list
    methods: list
    sources: list
    correlation: np.ndarray | None
    status: FitStatus
    message: str
    notes: list = field(default_factory=list)
    identified: dict | None = None
    p_value: float | None = None


def interval_rule(chi2, dof, level=LEVEL):
    """How far the misfit may rise at an interval's end, and why: ``{"rise", "variance", "quantile",
    "deviations", "scatter"}`` (``deviations``: ``"stated"`` where the deviations' interval is the
    wider, ``"scatter"`` where the residual scatter's is)."""
    z = stats.normal_quantile(0.5 + level / 2)
    t = stats.student_t_quantile(0.5 + level / 2, dof)
    scatter = chi2 / dof
    if t * t * scatter > z * z:
        return {"rise": t * t * scatter, "variance": max(1.0, scatter), "quantile": t, "deviations": "scatter",
                "scatter": scatter}
    return {"rise": z * z, "variance": 1.0, "quantile": z, "deviations": "stated", "scatter": scatter}


def p_text(p):
    """``p = 0.44``, or ``p < 1e-16`` where the tail is below what a double resolves."""
    return f"p = {p:.2g}" if p >= 1e-16 else "p < 1e-16"


def _source_text(src, dof):
    shares = ", ".join(f"{SOURCE_NAMES.get(k, k)} {100 * v:.0f} %"
                       for k, v in sorted(src["shares"].items(), key=lambda kv: -kv[1]) if v >= 0.005)
    if src["deviations"] == "stated":
        text = (f"the deviations ({shares}) and the normal quantile {src['quantile']:.3g}; the residual scatter "
                f"(chi2/dof {src['scatter']:.3g}, Student's t at {dof}) gives a narrower one")
    else:
        text = (f"the residual scatter (chi2/dof {src['scatter']:.3g}) and Student's t {src['quantile']:.3g} at {dof} "
                f"degrees of freedom, wider than the deviations' ({shares}) with the normal quantile")
    text += f"; {src['method']}"
    if src["search_bound"]:
        text += ("; reaches the search bound " + " and ".join(f"{b:g}" for b in src["search_bound"])
                 + ": the interval is wider than shown")
    return text


def _clip(interval, box, valid):
    """The interval inside the search bounds, and the search bounds it reaches (not a valid range's end)."""
    lo, hi = max(interval[0], box[0]), min(interval[1], box[1])
    reached = [b for b, end, limit in ((box[0], lo, valid[0]), (box[1], hi, valid[1])) if end == b and b != limit]
    return [float(lo), float(hi)], reached


def _identified(ev, keys, free, values, scales, null):
    """The product of powers the data identify, its value and interval (None: not such a product)."""
    power = stats.identified_power([keys[i] for i in free], null, values[free], scales)
    if power is None:
        return None
    name, exponents = power
    value = float(np.prod([v ** e for v, e in zip(values[free], exponents)]))
    out = {"combination": name, "exponents": dict(zip((keys[i] for i in free), exponents)), "value": value,
           "standard_error": None, "ci95": None}
    shape, rank = stats.combination_shape(ev.jacobian[:, free], values[free], exponents)
    out["dof"] = dof = len(ev.residuals) - rank
    if dof > 0:
        rule = interval_rule(ev.cost, dof)
        half = math.sqrt(rule["rise"] * shape)
        out.update(standard_error=value * math.sqrt(rule["variance"] * shape), ci95=[value * (1 - half),
                                                                                      value * (1 + half)],
                   deviations=rule["deviations"])
    return out


def _worst(ev):
    """The worst residual as words: its line, figure, model and measured values (None without rows)."""
    if not len(ev.residuals) or ev.figures is None or not ev.rows:
        return None
    r = int(np.argmax(np.abs(ev.residuals)))
    row, figure = ev.rows[ev.owners[r]], ev.figures[r]
    model, measured = row[f"model_{figure}"], row[figure]
    text = (f"line {row['line']} {figure}: model {model:.4g} against {measured:.4g} measured "
            f"({model / measured - 1:+.1%}, {ev.residuals[r]:+.3g} deviations)")
    ratio = measured / model if model else math.inf
    if any(abs(math.log(ratio * f) if ratio > 0 else math.inf) < math.log(1.05) for u in UNIT_RATIOS
           for f in (u, 1 / u)):
        text += ": is the unit right?"
    return text


def _held(keys, values, binding, valid):
    out = []
    for i, k in enumerate(keys):
        if k not in binding:
            continue
        if values[i] in valid[i]:
            out.append(f"{k} held at {values[i]:g}, the end of its valid range (the firings want it beyond)")
        else:
            out.append(f"{k} held at its search bound {values[i]:g} (widen --bounds {k}=LO:HI, or fix it)")
    return out


def _verdict(sol, ev, null, dof, keys, free, values, scales, valid, p, identified):
    if ev.violations:
        return FitStatus.OUTCOME_VIOLATED, "the fit contradicts firing outcomes: " + "; ".join(ev.violations)
    if not sol.converged:
        return FitStatus.NOT_CONVERGED, sol.message
    if null is not None:
        text = stats.describe_null([keys[i] for i in free], null, values[free], scales)
        if identified is not None:
            text += f"; fitted, {identified['combination']} = {identified['value']:.6g}"
            if identified["ci95"] is not None:
                text += f" (95 % [{identified['ci95'][0]:.6g}, {identified['ci95'][1]:.6g}])"
            text += ": fix one of them (in --config) and fit the other"
        return FitStatus.NOT_IDENTIFIABLE, text
    held = _held(keys, values, sol.binding, valid)
    parts, status = [], FitStatus.OK
    if p is not None and p < MISFIT_P:
        status = FitStatus.MISFIT
        parts.append(f"chi2 = {ev.cost:.4g} over {dof} degrees of freedom ({p_text(p)}): the firings scatter far "
                     "beyond their deviations")
        worst = _worst(ev)
        if worst:
            parts.append("the worst, " + worst)
    if held:
        status = FitStatus.AT_BOUND if status == FitStatus.OK else status
        parts.append("held at a bound: " + "; ".join(held) + "; no interval for it")
    parts.append(sol.message)
    if dof <= 0:
        points = len(set(ev.owners.tolist())) if ev.owners is not None else len(ev.residuals)
        parts.append(f"no degrees of freedom ({len(ev.residuals)} residuals at {points} operating points for "
                     f"{len(free)} free key{'s' if len(free) != 1 else ''}): no uncertainty (nothing can check "
                     "the deviations or the model)")
    return status, "; ".join(parts)


def assess(problem, sol, box, valid, intervals=True):
    """The uncertainty and verdict of a fit.

    Parameters
    ----------
    problem : FitProblem
        Its ``keys`` and ``evaluate`` (for the profile likelihood).
    sol : Solution
        Where the iteration stopped (:func:`tpk_opt.calibration.least_squares.solve`).
    box, valid : list of (lo, hi)
        Per key, the search bounds and the valid range (an interval end at a search bound that is not
        the valid range's end is wider than shown).
    intervals : bool
        Check the Fisher intervals' ends and take the profile likelihood's where needed (else Fisher).

    Returns
    -------
    Assessment
    """
    ev, keys, values = sol.evaluation, problem.keys, sol.values
    free = [i for i, k in enumerate(keys) if k not in sol.binding]
    dof = len(ev.residuals) - len(free)
    scales = stats.key_scales(values[free], [box[i] for i in free])
    null, _ = stats.null_direction(ev.jacobian[:, free], scales) if free else (None, 1.0)
    n = len(keys)
    se, sources = [None] * n, [None] * n
    ci = [[float(v), float(v)] if k in sol.binding else None for k, v in zip(keys, values)]
    method = ["bound" if k in sol.binding else None for k in keys]
    corr, notes, identified = None, [], None
    usable = sol.converged and not ev.violations
    p = stats.chi2_sf(ev.cost, dof) if usable and dof > 0 else None
    if null is None and free and dof > 0 and usable:
        rule = interval_rule(ev.cost, dof)
        jac = ev.jacobian[:, free]
        shape = np.linalg.inv(jac.T @ jac)
        if len(free) == n and intervals:
            ends, methods = confidence_intervals(problem, values, box, shape, ev.cost, rule["rise"])
        else:
            ends, methods = fisher_intervals(values[free], shape, rule["rise"]), ["fisher"] * len(free)
        kinds = ev.sources if ev.sources is not None else np.array(["stated"] * len(ev.residuals))
        shares = stats.variance_shares(jac, shape, kinds)
        for j, i in enumerate(free):
            ci[i], reached = _clip(ends[j], box[i], valid[i])
            method[i] = methods[j]
            se[i] = float(math.sqrt(rule["variance"] * shape[j, j]))
            sources[i] = {"deviations": rule["deviations"], "quantile": rule["quantile"],
                          "scatter": rule["scatter"], "dof": dof, "method": method[i], "shares": shares[j],
                          "search_bound": reached}
            sources[i]["text"] = _source_text(sources[i], dof)
        full = np.zeros((n, n))
        full[np.ix_(free, free)] = stats.correlation(shape)
        for i in set(range(n)) - set(free):
            full[i, i] = 1.0
        corr = full
        if dof < FEW_DOF:
            keys_text = f"{len(free)} free key" + ("s" if len(free) > 1 else "")
            notes.append(f"only {dof} degree{'s' if dof > 1 else ''} of freedom ({len(ev.residuals)} residuals, "
                         f"{keys_text}): the firings can hardly test their deviations; each interval is "
                         f"the wider of the deviations' and the scatter's (Student's t at {dof}: "
                         f"{stats.student_t_quantile(0.5 + LEVEL / 2, dof):.3g})")
    elif null is not None and usable:
        identified = _identified(ev, keys, free, values, scales, null)
    status, message = _verdict(sol, ev, null, dof, keys, free, values, scales, valid, p, identified)
    return Assessment(dof, se, ci, method, sources, corr, status, message, notes, identified, p)
