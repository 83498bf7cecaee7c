"""The figures of the gate's verdict: what ``tpk-opt check`` re-simulated, against depth (and the air
temperature of a 2-D table). The review report (:mod:`tpk_opt.deliverables.report`) draws them; like
every figure here they draw the :class:`~tpk_opt.gate.check.CheckReport` they are given (they are
names of :mod:`tpk_opt.deliverables.plotting` too).
"""
import math

import matplotlib.pyplot as plt
import numpy as np

from tpk_opt.core.status import PointKind
from tpk_opt.deliverables.figure_layout import figure_of

#: How the gate's violations of the overload open (``tpk_opt.gate.check``, ``tpk_opt.gate.claims``), and
#: the figure of the point each is about: these are drawn on the overload panel, at that figure. Every
#: other violation (the exit speed against the target or the best safe setting, a status's claim, a
#: stated speed or time) is drawn on the speed panel.
OVERLOAD_VIOLATIONS = (("peak overload ", "peak_overload_g"), ("robust: peak overload ", "worst_overload_g"),
                       ("stated peak_overload_g", "peak_overload_g"),
                       ("stated worst-case overload", "worst_overload_g"))
#: Height [axes fraction] of the mark of a violation at a point that has no exit speed to draw.
FOOT = 0.04


def overload_figure(point, violation):
    """The overload [g] a violation of ``point`` is about (the figure to mark on the overload panel),
    or ``None``: a violation about the exit speed or a claim, drawn on the speed panel."""
    for opening, attribute in OVERLOAD_VIOLATIONS:
        if violation.startswith(opening):
            value = getattr(point, attribute)
            if value is None or not math.isfinite(value):
                value = point.peak_overload_g
            return value
    return None


def _mark_violations(report, ax_n, ax_v):
    """Each failing point's violations as red crosses on the panel of their own quantity."""
    on_n, on_v, no_exit = [], [], []
    for p in report.points:
        figures = [overload_figure(p, v) for v in p.violations]
        on_n += [(p.depth_m, n) for n in sorted({n for n in figures if n is not None})]
        if any(n is None for n in figures):
            (on_v if p.exit_speed_mps is not None else no_exit).append((p.depth_m, p.exit_speed_mps))
    for ax, marks, label, transform in ((ax_n, on_n, "violation", ax_n.transData),
                                        (ax_v, on_v, "violation", ax_v.transData),
                                        (ax_v, [(d, FOOT) for d, _ in no_exit], "violation: no exit",
                                         ax_v.get_xaxis_transform())):
        if marks:
            ax.plot([d for d, _ in marks], [y for _, y in marks], "rx", ms=10, label=label, transform=transform)


def plot_table_2d(table, check=None, ax=None, worst=8):
    """A 2-D table's motor steps as a heat map over depth and air temperature.

    Parameters
    ----------
    table : Table
        With an ``air_temperature_k`` column (a row per depth and temperature).
    check : CheckReport, optional
        The gate's result on the table: its violations (red crosses) and its ``worst`` points by
        peak overload (white triangles) are marked.
    ax : Axes, optional

    Returns
    -------
    fig, ax
    """
    fig, ax = figure_of(ax)
    depths, temps = (sorted({r[k] for r in table.rows}) for k in ("depth_m", "air_temperature_k"))
    steps = {(r["depth_m"], r["air_temperature_k"]): r["motor_steps"] for r in table.rows}
    grid = np.array([[steps[d, t] for d in depths] for t in temps], float)
    fig.colorbar(ax.pcolormesh(depths, temps, grid, shading="gouraud", cmap="viridis"), ax=ax,
                 label="motor steps from fully open [-]")
    ax.plot(np.repeat(depths, len(temps)), np.tile(temps, len(depths)), ".", color="k", ms=2, label="rows")
    pts = [] if check is None else [p for p in check.points if p.air_temperature_k is not None]
    top = sorted((p for p in pts if p.peak_overload_g is not None), key=lambda p: -p.peak_overload_g)[:worst]
    for marks, style, label in ((top, dict(marker="v", color="w", mec="k", ms=7), "highest peak overloads checked"),
                                ([p for p in pts if not p.passed], dict(marker="x", color="r", ms=9), "violation")):
        if marks:
            ax.plot([p.depth_m for p in marks], [p.air_temperature_k for p in marks], ls="none", label=label, **style)
    ax.set(xlabel="depth [m]", ylabel="air temperature [K]")
    ax.legend(fontsize=8, loc="upper left")
    return fig, ax


def plot_check(report, axes=None):
    """What the gate re-simulated: peak overload and exit speed against depth.

    Rows are dots, points between rows (midpoints, cell centres, ``--every-step`` ends, not its
    bounding corners) small marks, violations red crosses on the panel of their own quantity
    (:func:`overload_figure`: over the limit on the overload panel, at the figure over it; the exit
    speed and every other claim on the speed panel, a point that does not exit at the panel's foot);
    the limit and the target as lines, the worst case over the tolerance box where the check was robust.

    Parameters
    ----------
    report : CheckReport
    axes : pair of Axes, optional

    Returns
    -------
    fig, (ax_overload, ax_speed)
    """
    if axes is None:
        fig, axes = plt.subplots(2, 1, figsize=(7, 6.5), sharex=True, constrained_layout=True)
    else:
        fig = axes[0].figure
    ax_n, ax_v = axes
    groups = {"rows": [p for p in report.points if p.kind == PointKind.ROW],
              "between rows": [p for p in report.points if p.kind not in (PointKind.ROW, PointKind.STEP_BOUND)]}
    styles = {"rows": dict(marker="o", ms=5, ls="none"), "between rows": dict(marker=".", ms=3, ls="none")}
    for name, pts in groups.items():
        if not pts:
            continue
        ax_n.plot([p.depth_m for p in pts], [p.peak_overload_g for p in pts], color="tab:orange", label=name,
                  **styles[name])
        exits = [p for p in pts if p.exit_speed_mps is not None]
        ax_v.plot([p.depth_m for p in exits], [p.exit_speed_mps for p in exits], color="tab:blue", label=name,
                  **styles[name])
    worst = [p for p in sum(groups.values(), []) if p.worst_overload_g is not None and np.isfinite(p.worst_overload_g)]
    if worst:
        ax_n.plot([p.depth_m for p in worst], [p.worst_overload_g for p in worst], "v", color="tab:red", ms=4,
                  label="worst tolerance corner")
    judged = [p for p in report.points if p.exit_speed_mps is not None and p.expected_speed_mps is not None
              and abs(p.expected_speed_mps - report.target_speed_mps) > report.speed_tol_mps]
    if judged:  # outside the target band, but judged against the best safe speed there: show it
        ax_v.errorbar([p.depth_m for p in judged], [p.expected_speed_mps for p in judged], yerr=report.speed_tol_mps,
                      fmt="_", ms=14, color="tab:green", capsize=3, label="best safe speed there (judged against)")
    _mark_violations(report, ax_n, ax_v)
    ax_n.axhline(report.max_overload_g, color="r", ls="--", lw=1, label=f"limit {report.max_overload_g:g} g")
    ax_v.axhline(report.target_speed_mps, color="k", ls="--", lw=1, label=f"target {report.target_speed_mps:g} m/s")
    for lim in (-report.speed_tol_mps, report.speed_tol_mps):
        ax_v.axhline(report.target_speed_mps + lim, color="k", ls=":", lw=0.8)
    ax_n.set_ylabel("peak overload [g]")
    ax_v.set_ylabel("exit speed [m/s]")
    ax_v.set_xlabel("depth [m]")
    for ax in axes:
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8)
    return fig, (ax_n, ax_v)
