"""Calibration of the unknowns A_max and L to series-1 (fully open) data.

Least squares on the relative errors of exit speed and peak overload,
solved by Levenberg-Marquardt-damped Gauss-Newton whose Jacobian is exact:
CasADi forward sensitivities through the CVODES integrator
(:mod:`tpk_opt.model.sensitivity`). The default data are the thesis's Table 1.
"""
import csv
import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from tpk_opt.config.params import DATA_DIR, Launcher
from tpk_opt.core.errors import InputError, SolverError
from tpk_opt.core.textfile import read_text
from tpk_opt.model.sensitivity import launch_sensitivities

#: Columns of a series-1 data file.
DATA_COLUMNS = ("pressure_bar", "exit_speed_mps", "peak_overload_g")


@dataclass
class CalibrationResult:
    """Calibrated full-open area and stroke, with the fit quality.

    Attributes
    ----------
    valve_area_max_mm2 : float
        Fitted full-open valve area A_max [mm^2].
    stroke_m : float
        Fitted stroke L [m].
    air_temperature_k : float
        Air temperature assumed (not identifiable, fixed) [K].
    rms_rel_err, max_rel_err : float
        Root-mean-square and worst relative error over all data values [-].
    rows : list of dict
        Per data point: measured and modelled speed and overload, relative errors.
    iterations : int
    success : bool
    message : str
    launcher : Launcher
        The input launcher with the fitted values.
    """

    valve_area_max_mm2: float
    stroke_m: float
    air_temperature_k: float
    rms_rel_err: float
    max_rel_err: float
    rows: list
    iterations: int
    success: bool
    message: str
    launcher: object

    def to_dict(self):
        return {"valve_area_max_mm2": self.valve_area_max_mm2, "stroke_m": self.stroke_m,
                "air_temperature_k": self.air_temperature_k, "rms_rel_err": self.rms_rel_err,
                "max_rel_err": self.max_rel_err, "iterations": self.iterations,
                "success": self.success, "message": self.message, "rows": self.rows}


def thesis_table1() -> np.ndarray:
    """The thesis's Table 1 as an ``(n, 3)`` array (pressure [bar], speed [m/s], overload [g])."""
    with (DATA_DIR / "table1.csv").open() as fh:
        return _parse_data(fh, "Table 1")


def read_series1_csv(path: "str | Path") -> np.ndarray:
    """Read a series-1 data set ``pressure_bar,exit_speed_mps,peak_overload_g``.

    ``#`` lines are comments. Raises :class:`InputError` naming the file, the
    line and the column of any problem.
    """
    text = read_text(path, "path", InputError)
    return _parse_data(text.splitlines(keepends=True), str(path))


def _parse_data(fh, source):
    lines = [(i, ln) for i, ln in enumerate(fh, 1) if ln.strip() and not ln.lstrip().startswith("#")]
    if not lines:
        raise InputError(f"path = {source!r}: no data (empty file)")
    reader = csv.reader([ln for _, ln in lines])
    header = [h.strip() for h in next(reader)]
    missing = [c for c in DATA_COLUMNS if c not in header]
    if missing:
        raise InputError(f"path = {source!r}: missing column(s) {', '.join(missing)} "
                         f"(need {','.join(DATA_COLUMNS)})")
    idx = [header.index(c) for c in DATA_COLUMNS]
    rows = []
    for (lineno, _), rec in zip(lines[1:], reader):
        try:
            vals = [float(rec[i]) for i in idx]
        except (ValueError, IndexError):
            raise InputError(f"path = {source!r}: line {lineno}: not {len(DATA_COLUMNS)} numbers: "
                             f"{','.join(rec)!r}") from None
        for col, v in zip(DATA_COLUMNS, vals):
            if not math.isfinite(v) or v <= 0:
                raise InputError(f"path = {source!r}: line {lineno}: {col} = {v!r} must be finite and > 0")
        rows.append(vals)
    if len(rows) < 1:
        raise InputError(f"path = {source!r}: needs at least 1 data row for 2 unknowns x 2 figures")
    return np.array(rows)


def _residuals(launcher, data, with_jacobian):
    res, jac, rows = [], [], []
    for p_bar, v_meas, n_meas in data:
        if with_jacobian:
            r, dv, dn = launch_sensitivities(launcher, float(p_bar), None, ("area_mm2", "stroke_m"))
        else:
            from tpk_opt.model.simulate import simulate
            r = simulate(launcher, float(p_bar))
        if not r.success:
            return None, None, None
        ev, en = (r.exit_speed_mps - v_meas) / v_meas, (r.peak_overload_g - n_meas) / n_meas
        res += [ev, en]
        rows.append({"pressure_bar": float(p_bar), "exit_speed_mps": r.exit_speed_mps,
                     "data_exit_speed_mps": float(v_meas), "speed_rel_err": ev,
                     "peak_overload_g": r.peak_overload_g, "data_peak_overload_g": float(n_meas),
                     "overload_rel_err": en})
        if with_jacobian:
            # d(A_max) moves the simulated full-open area: d/dA_max = d/d(area)
            jac += [[dv["area_mm2"] / v_meas, dv["stroke_m"] / v_meas],
                    [dn["area_mm2"] / n_meas, dn["stroke_m"] / n_meas]]
    return np.array(res), (np.array(jac) if with_jacobian else None), rows


#: Largest cosine between the residual and a column of the Jacobian that counts as converged [-].
ORTHOGONALITY_TOL = 1e-4


def calibrate(launcher: Launcher, data=None, max_iterations: int = 50, tol: float = 1e-8,
              progress: Callable[[str], None] | None = None) -> "CalibrationResult":
    """Fit ``valve_area_max_mm2`` and ``stroke_m`` to series-1 data.

    Parameters
    ----------
    launcher : Launcher
        Starting point (its A_max and L) and all other, fixed, parameters.
    data : array-like (n, 3), optional
        Rows ``pressure_bar, exit_speed_mps, peak_overload_g``; default Table 1.
    max_iterations : int
    tol : float
        Convergence on the relative parameter step [-].
    progress : callable, optional
        Called with one line of text per iteration.

    Returns
    -------
    CalibrationResult

    Raises
    ------
    SolverError
        The iteration did not converge or the start point gives no exit.
    """
    data = thesis_table1() if data is None else np.asarray(data, float)
    theta = np.array([launcher.valve_area_max_mm2, launcher.stroke_m])
    current = launcher
    r, jac, rows = _residuals(current, data, True)
    if r is None:
        raise SolverError("calibration start point: a launch of the data set does not exit")
    lam, rel = 1e-3, math.inf
    for it in range(1, max_iterations + 1):
        d = np.diag(jac.T @ jac)
        step = -np.linalg.solve(jac.T @ jac + lam * np.diag(d), jac.T @ r)
        trial_theta = np.maximum(theta + step, 0.2 * theta)
        trial = launcher.replace(valve_area_max_mm2=float(trial_theta[0]), stroke_m=float(trial_theta[1]))
        r_new, jac_new, rows_new = _residuals(trial, data, True)
        if r_new is not None and r_new @ r_new <= r @ r:
            rel = np.max(np.abs(trial_theta - theta) / theta)
            theta, current, r, jac, rows = trial_theta, trial, r_new, jac_new, rows_new
            lam = max(lam / 10, 1e-12)
            if progress:
                progress(f"calibrate: iteration {it}: A_max = {theta[0]:.6f} mm2, L = {theta[1]:.6f} m, "
                         f"rms = {math.sqrt(np.mean(r ** 2)):.5%}")
            if rel < tol:
                break
        else:
            lam *= 10
            if lam > 1e8:
                break
    else:
        raise SolverError(f"calibration did not converge in {max_iterations} iterations")
    grad = np.linalg.norm(jac.T @ r)
    # where no step decreases the misfit any more, the optimum is reached to the precision of the
    # launch sensitivities (1e-7, about 5e-5 with friction, whose start of motion is a kink the
    # sensitivities cross without an event) if the residual is orthogonal to the Jacobian's
    # columns (MINPACK's gtol test)
    cosine = float(np.max(np.abs(jac.T @ r) / (np.linalg.norm(jac, axis=0) * np.linalg.norm(r) + 1e-300)))
    ok = grad < 1e-8 or rel < tol or cosine < ORTHOGONALITY_TOL
    return CalibrationResult(
        valve_area_max_mm2=float(theta[0]), stroke_m=float(theta[1]),
        air_temperature_k=launcher.air_temperature_k, rms_rel_err=float(math.sqrt(np.mean(r ** 2))),
        max_rel_err=float(np.max(np.abs(r))), rows=rows, iterations=it, success=bool(ok),
        message="converged" if ok else f"stopped with gradient norm {grad:.3g} (residual-Jacobian cosine "
                                       f"{cosine:.2g})", launcher=current)


#: Former name of :func:`thesis_table1` (kept for existing scripts).
seed_table1 = thesis_table1
