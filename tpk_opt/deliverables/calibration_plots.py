"""Figures of a fit to firings: measured against model with error bars, and the residuals.

Draws the rows a calibration returns (:attr:`tpk_opt.calibration.calibrate.CalibrationResult.rows`,
plain dicts); nothing is simulated here.
"""
import matplotlib.pyplot as plt
import numpy as np

#: Axis labels of the measurable figures.
LABELS = {"exit_speed_mps": "exit speed [m/s]", "peak_overload_g": "peak overload [g]",
          "peak_pressure_bar": "peak chamber pressure [bar]", "exit_time_s": "exit time [s]"}


def plot_calibration(rows, title="Calibration"):
    """``{"calibration_<figure>": fig}``: for every measured figure, model against measured (error
    bars: the standard error of the mean, ``std/sqrt(N)``, where a standard deviation is given) beside
    the residuals over the outboard pressure.

    Parameters
    ----------
    rows : list of dict
        A calibration's rows (``pressure_bar``, ``<figure>``, ``model_<figure>``, ``residual_<figure>``,
        optional ``<figure>_std`` and ``shots``).
    title : str

    Returns
    -------
    dict of str -> matplotlib.figure.Figure
    """
    figures = {}
    for figure, label in LABELS.items():
        measured = [r for r in rows if f"model_{figure}" in r]
        if not measured:
            continue
        meas = np.array([r[figure] for r in measured])
        model = np.array([r[f"model_{figure}"] for r in measured])
        err = np.array([r.get(f"{figure}_std", 0.0) / np.sqrt(r.get("shots", 1)) for r in measured])
        resid = np.array([r[f"residual_{figure}"] for r in measured])
        pressure = np.array([r["pressure_bar"] for r in measured])
        fig, (ax, ax_r) = plt.subplots(1, 2, figsize=(10, 4.2), layout="constrained")
        ax.errorbar(meas, model, xerr=np.where(err > 0, err, np.nan), fmt="o", capsize=3, label="firings")
        span = [min(meas.min(), model.min()), max(meas.max(), model.max())]
        ax.plot(span, span, "k--", lw=0.8, label="model = measured")
        ax.set(xlabel=f"measured {label}", ylabel=f"model {label}", title=f"{title}: {LABELS[figure].split(' [')[0]}")
        ax.legend(fontsize=8)
        weighted = any(r.get(f"{figure}_std") is not None for r in measured)
        ax_r.axhline(0.0, color="k", lw=0.8)
        ax_r.plot(pressure, resid, "o")
        ax_r.set(xlabel="outboard pressure [bar]",
                 ylabel="(model - measured) / s.e." if weighted else "(model - measured) / measured",
                 title="residuals")
        figures[f"calibration_{figure}"] = fig
    return figures
