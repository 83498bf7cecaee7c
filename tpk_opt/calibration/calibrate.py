"""Calibration of the model to test firings: any keys, weighted least squares, the fit's uncertainty.

Without keys named it fits the unknowns of the seed, the full-open area ``A_max`` and the stroke
``L``, to the thesis's Table 1 (the relative errors of exit speed and peak overload: rms 0.953 %).
A team's own firings (:mod:`tpk_opt.calibration.firings`) may vary the operating point, the charge,
the temperature, the mass and the valve from firing to firing, measure any of the figures with
standard deviations of N shots, and record shots that did not leave the tube.

Method: :mod:`~tpk_opt.calibration.noise` (the deviation of a measurement that states none, repeated
rows), :mod:`~tpk_opt.calibration.residuals` (exact derivatives),
:mod:`~tpk_opt.calibration.least_squares` (bounded, globalised Levenberg-Marquardt),
:mod:`~tpk_opt.calibration.assessment`, :mod:`~tpk_opt.calibration.fit_statistics` and
:mod:`~tpk_opt.calibration.intervals` (what the data pin down, how well, and whether to trust it).
"""
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from tpk_opt.calibration.assessment import assess
from tpk_opt.calibration.firings import Firing, Measurement, parse_firings, read_firings
from tpk_opt.calibration.least_squares import default_bounds, solve, valid_range
from tpk_opt.calibration.noise import prepare
from tpk_opt.calibration.residuals import FitProblem, exact_keys
from tpk_opt.calibration.status import FitStatus
from tpk_opt.config.keys import POSITIVE_KEYS, SECTIONS
from tpk_opt.config.params import DATA_DIR, Launcher
from tpk_opt.core.errors import ConfigError, InputError

#: The keys fitted when none are named: the seed's unknowns.
DEFAULT_KEYS = ("valve_area_max_mm2", "stroke_m")
#: Keys a fit may name: every numeric ``[launcher]`` key and the main valve's opening time.
FITTABLE = tuple(SECTIONS["launcher"]) + tuple(k for k in ("opening_time_s",) if k in SECTIONS["valve"])


@dataclass
class CalibrationResult:
    """A fit of the model to firings.

    Attributes
    ----------
    fitted : dict
        ``key -> value`` [the key's unit].
    standard_errors : dict
        ``key -> s.e.`` (None where not identifiable or without degrees of freedom).
    ci95 : dict
        ``key -> [lo, hi]``, the 95 % interval (None where none is given); ``ci95_method``:
        ``"fisher"``, ``"profile"`` or ``"bound"`` (a key held at a bound).
    correlation : list of list
        Correlation matrix of the fitted keys (key order), or None.
    chi2 : float
        Sum of squared residuals, each in its measurement's standard errors (a stated deviation, the
        noise floor or the scatter of repeated rows): chi-squared.
    dof : int
        Residuals less free keys (repeated rows of one operating point are one firing).
    weights : str
        ``"std"`` (every deviation stated), ``"floor"`` (every one a noise floor) or ``"mixed"``.
    rms_rel_err, max_rel_err : float or None
        Root-mean-square and worst ``model/measured - 1`` over every measured figure [-] (None
        where no figure is measured).
    rows : list of dict
        Per firing: inputs, measured and model figures, residuals (and each figure's deviation with
        ``<figure>_std_from``: ``stated``, ``floor`` or ``repeats``), ``exited``, ``model_status``.
    status : FitStatus
        ``"ok"``; ``"misfit"`` (chi-squared far beyond its degrees of freedom) or ``"at-bound"`` (a key
        held at a bound of the search): converged, but not to be trusted; ``"not-identifiable"``,
        ``"outcome-violated"`` or ``"not-converged"``: failed.
    message : str
    iterations : int
    launcher : Launcher
        The input launcher with the fitted values.
    binding : list of str
        Keys held at a bound of the search.
    interval_source : dict
        ``key -> {deviations, quantile, scatter, dof, method, shares, search_bound, text}``: where the
        key's interval comes from (:mod:`~tpk_opt.calibration.assessment`), None where none is given.
    notes : list of str
        Repeated rows merged, few degrees of freedom.
    identified : dict or None
        For a fit that cannot identify its keys, the product of powers the data identify:
        ``combination``, ``exponents``, ``value``, ``standard_error``, ``ci95``, ``dof``.
    p_value : float or None
        ``P(chi2_dof >= chi2)``: below 1e-3 the status is ``misfit``.
    noise : dict
        The noise floor of each figure (``"1 %"`` or a deviation in its unit) given to measurements
        without a stated deviation.
    """

    fitted: dict
    standard_errors: dict
    ci95: dict
    ci95_method: dict
    correlation: list | None
    chi2: float
    dof: int
    rms_rel_err: float | None
    max_rel_err: float | None
    rows: list
    status: FitStatus
    message: str
    iterations: int
    launcher: Launcher
    bounds: dict = field(default_factory=dict)
    binding: list = field(default_factory=list)
    weights: str = "std"
    derivatives: dict = field(default_factory=dict)
    interval_source: dict = field(default_factory=dict)
    notes: list = field(default_factory=list)
    identified: dict | None = None
    p_value: float | None = None
    noise: dict = field(default_factory=dict)

    @property
    def success(self) -> bool:
        """True when the fit converged, identifies every key and honours every outcome."""
        return self.status == FitStatus.OK

    valve_area_max_mm2 = property(lambda self: self.launcher.valve_area_max_mm2, doc="A_max of the fit [mm^2].")
    stroke_m = property(lambda self: self.launcher.stroke_m, doc="L of the fit [m].")
    air_temperature_k = property(lambda self: self.launcher.air_temperature_k, doc="T0 of the fit [K].")

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready: the fit, its uncertainty, the rows and the status (the former top-level
        ``valve_area_max_mm2``, ``stroke_m`` and ``air_temperature_k`` beside them)."""
        return {"fitted": self.fitted, "standard_errors": self.standard_errors, "ci95": self.ci95,
                "ci95_method": self.ci95_method, "correlation": self.correlation, "chi2": self.chi2,
                "dof": self.dof, "rms_rel_err": self.rms_rel_err, "max_rel_err": self.max_rel_err,
                "weights": self.weights, "bounds": self.bounds, "binding": self.binding,
                "interval_source": self.interval_source, "notes": self.notes, "identified": self.identified,
                "p_value": self.p_value, "noise": self.noise,
                "derivatives": self.derivatives, "rows": self.rows, "status": self.status,
                "success": self.success, "message": self.message, "iterations": self.iterations,
                "valve_area_max_mm2": self.valve_area_max_mm2, "stroke_m": self.stroke_m,
                "air_temperature_k": self.air_temperature_k}


def thesis_table1() -> np.ndarray:
    """The thesis's Table 1 as an ``(n, 3)`` array (pressure [bar], speed [m/s], overload [g])."""
    return _as_array(table1_firings())


def table1_firings() -> list[Firing]:
    """The thesis's Table 1 as firings (the valve fully open, relative errors)."""
    path = DATA_DIR / "table1.csv"
    return parse_firings(path.read_text().splitlines(), "Table 1")


def read_series1_csv(path: str | Path) -> np.ndarray:
    """Read a series-1 data set ``pressure_bar,exit_speed_mps,peak_overload_g`` (a firings file of
    these columns) as an ``(n, 3)`` array. Raises :class:`InputError` naming the line and column."""
    firings = read_firings(path)
    if any(set(f.measured) != {"exit_speed_mps", "peak_overload_g"} for f in firings):
        raise InputError(f"path = {str(path)!r}: a series-1 file has the columns "
                         "pressure_bar,exit_speed_mps,peak_overload_g (read other firings with read_firings)")
    return _as_array(firings)


def _as_array(firings):
    return np.array([[f.pressure_bar, f.measured["exit_speed_mps"].value, f.measured["peak_overload_g"].value]
                     for f in firings])


def _firings_of(data):
    if data is None:
        return table1_firings()
    if isinstance(data, (list, tuple)) and data and all(isinstance(f, Firing) for f in data):
        return list(data)
    arr = np.asarray(data, float)
    if arr.ndim != 2 or arr.shape[1] != 3 or len(arr) == 0:
        raise InputError("data: an (n, 3) array of pressure_bar, exit_speed_mps, peak_overload_g, or firings")
    return [Firing(i, float(p), measured={"exit_speed_mps": Measurement(float(v)),
                                          "peak_overload_g": Measurement(float(n))})
            for i, (p, v, n) in enumerate(arr, 1)]


def validate_fit(launcher, keys, bounds):
    """The fitted keys and their search bounds, checked: one-line errors naming ``--fit``/``--bounds``."""
    keys = tuple(dict.fromkeys(keys))
    for k in keys:
        if k not in FITTABLE:
            raise InputError(f"--fit {k}: not a numeric [launcher] key or valve.opening_time_s; "
                             f"fittable: {', '.join(FITTABLE)}")
    unknown = sorted(set(bounds) - set(keys))
    if unknown:
        raise InputError(f"--bounds {unknown[0]}: not a fitted key (add --fit {unknown[0]})")
    out = []
    for k in keys:
        lo_valid, hi_valid = valid_range(k)
        lo, hi = bounds.get(k) or default_bounds(launcher, k, (lo_valid, hi_valid))
        positive = k in POSITIVE_KEYS
        if not (lo < hi) or lo < lo_valid or hi > hi_valid or (positive and lo <= 0):
            raise InputError(f"--bounds {k}={lo:g}:{hi:g}: needs LO < HI inside the key's valid range "
                             f"{'(' if positive else '['}{lo_valid:g}, {hi_valid:g}]")
        out.append((float(lo), float(hi)))
    if "valve_area_max_mm2" in keys and launcher.characteristic != "geometric":
        raise InputError("--fit valve_area_max_mm2: the measured valve characteristic fixes A_max "
                         f"({launcher.characteristic}); fit with the geometric characteristic")
    return keys, out


def calibrate(launcher: Launcher, data: Sequence[Firing] | np.ndarray | None = None, fit: Sequence[str] | None = None,
              bounds: Mapping[str, tuple[float, float]] | None = None, max_iterations: int = 50, tol: float = 1e-8,
              progress: Callable[[str], None] | None = None, scan: bool = True,
              intervals: bool = True, noise: Mapping[str, str | float] | Sequence[str] | None = None,
              ) -> CalibrationResult:
    """Fit keys of the launcher to test firings by weighted least squares.

    Parameters
    ----------
    launcher : Launcher
        Starting point of the fitted keys and every other, fixed, value.
    data : list of Firing or array-like (n, 3), optional
        Firings (:func:`tpk_opt.calibration.firings.read_firings`), or rows ``pressure_bar,
        exit_speed_mps, peak_overload_g``; default the thesis's Table 1.
    fit : sequence of str, optional
        The keys to fit (:data:`FITTABLE`); default ``valve_area_max_mm2`` and ``stroke_m``.
    bounds : dict, optional
        ``key -> (lo, hi)`` search bounds; default a factor 3 either side of the configured value.
    max_iterations : int
    tol : float
        Convergence on the relative step [-].
    progress : callable, optional
        Called with a line of text per iteration.
    scan : bool
        Start also from the best point of a coarse scan of the bounds (a flat valley does not stop
        the fit early).
    intervals : bool
        Check the 95 % intervals' ends and take the profile likelihood's where the model is not linear
        enough; without, Fisher intervals only.
    noise : dict or sequence of str, optional
        The noise floors of figures measured without a standard deviation
        (:func:`tpk_opt.calibration.noise.parse_noise`: ``{"exit_speed_mps": "2%"}``, or a deviation in
        the figure's unit); default :data:`~tpk_opt.calibration.noise.DEFAULT_NOISE`.

    Returns
    -------
    CalibrationResult
        Its ``status`` says whether the data identify every key and the fit honours every outcome.

    Raises
    ------
    InputError
        Unknown key, bad bounds, firings the launcher cannot take, or nothing measured.
    """
    firings, notes, floors = prepare(_firings_of(data), noise)
    keys, box = validate_fit(launcher, DEFAULT_KEYS if not fit else fit, dict(bounds or {}))
    problem = FitProblem(launcher, firings, keys)
    if not any(f.measured for f in firings):
        raise InputError("data: no firing measures a figure (exited = 0 rows constrain the fit, they do not measure)")
    start = np.array([getattr(launcher, k) for k in keys], float)
    sol = solve(problem, start, box, max_iterations, tol, progress, scan)
    ev, values = sol.evaluation, sol.values
    fit_ = assess(problem, sol, box, [valid_range(k) for k in keys], intervals)
    fitted = dict(zip(keys, (float(v) for v in values)))
    rel = ev.relative_errors
    fitted_launcher, cut = with_fitted(launcher, fitted)
    message = fit_.message + ("; " + cut if cut else "")
    kinds = {m.origin for f in firings for m in f.measured.values()}
    return CalibrationResult(
        fitted=fitted, standard_errors=dict(zip(keys, fit_.standard_errors)), ci95=dict(zip(keys, fit_.intervals)),
        ci95_method=dict(zip(keys, fit_.methods)),
        correlation=None if fit_.correlation is None else fit_.correlation.tolist(), chi2=ev.cost, dof=fit_.dof,
        rms_rel_err=float(math.sqrt(np.mean(rel ** 2))) if len(rel) else None,
        max_rel_err=float(np.max(np.abs(rel))) if len(rel) else None, rows=ev.rows, status=fit_.status,
        message=message, iterations=sol.iterations, launcher=fitted_launcher,
        bounds={k: list(b) for k, b in zip(keys, box)}, binding=list(sol.binding),
        weights="std" if kinds == {"stated"} else ("floor" if kinds == {"floor"} else "mixed"),
        derivatives={k: "exact" if k in exact_keys() else "central difference" for k in keys},
        interval_source=dict(zip(keys, fit_.sources)), notes=notes + fit_.notes, identified=fit_.identified,
        p_value=fit_.p_value, noise={k: str(v) for k, v in floors.items()})


def with_fitted(launcher, fitted):
    """``(launcher, note)``: the launcher with the fitted values; where a fitted value moves a
    tolerance box out of its key's valid range (a discharge coefficient of 0.99 +- 0.02), the box's
    half-width is cut to fit and the note says so."""
    try:
        return launcher.replace(**fitted), ""
    except ConfigError:
        pass
    from tpk_opt.calibration.supported_box import box_room

    changes, notes = dict(fitted), []
    for key, value in fitted.items():
        if key not in launcher._uncertain_ranges():
            continue
        room = box_room(launcher, key, value)
        if launcher.tolerance(key) > room:
            changes[f"tolerance_{key}"] = room
            notes.append(f"tolerances.{key} cut from {launcher.tolerance(key):g} to {room:.4g} "
                         "to stay in its valid range")
        if launcher.uncertainty(key) > room / 6:
            changes[f"uncertainty_{key}"] = room / 6
            notes.append(f"uncertainty.{key} cut to {room / 6:.4g}")
    return launcher.replace(**changes), "; ".join(notes)


#: Former name of :func:`thesis_table1` (kept for existing scripts).
seed_table1 = thesis_table1
