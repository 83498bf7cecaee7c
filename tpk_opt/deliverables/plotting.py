"""Figures of launches, series and lookup tables.

Every function takes an optional ``ax`` (or ``axes``) to draw into and returns
``(fig, ax)``. Axis labels carry units; legends name the depth / pressure.
The thesis's figures: 9-14 and 16-21 are :func:`plot_histories` of series 1 and
series 2, 15 and 22 are :func:`plot_summary`. The figures of the gate's verdict,
:func:`~tpk_opt.deliverables.check_plots.plot_check` and
:func:`~tpk_opt.deliverables.check_plots.plot_table_2d`, are in
:mod:`tpk_opt.deliverables.check_plots` and are names of this module too.
"""
import matplotlib.pyplot as plt
import numpy as np

from tpk_opt.core.status import DesignStatus, Status
from tpk_opt.deliverables.check_plots import plot_check, plot_table_2d  # noqa: F401 (names of tpk_opt.plotting)
from tpk_opt.deliverables.figure_layout import cluster_labels, figure_of, place_line

#: Panels of :func:`plot_histories`: (result attribute, y label, scale).
HISTORY_PANELS = (
    ("p1_bar", "cylinder pressure P1 [bar]", 1.0),
    ("p2_bar", "chamber pressure P2 [bar]", 1.0),
    ("mass_flow_kg_s", "mass flow [kg/s]", 1.0),
    ("x_m", "travel x [m]", 1.0),
    ("v_mps", "speed v [m/s]", 1.0),
    ("overload_g", "acceleration [g]", 1.0),
)


def _label(result):
    return f"{result.pressure_bar:.4g} bar, {result.area_mm2:.3g} mm²"


def plot_histories(results, axes=None, max_overload_g=None, title=None, labels=None):
    """Time histories of one or several launches (the thesis's Figs. 9-14 / 16-21).

    Parameters
    ----------
    results : LaunchResult or sequence of LaunchResult
    axes : array of 6 Axes, optional
        Where to draw (cylinder pressure, chamber pressure, mass flow, travel,
        speed, acceleration); default a new 3x2 figure.
    max_overload_g : float, optional
        Draws the overload limit on the acceleration panel.
    title : str, optional
    labels : sequence of str, optional
        Legend entries, one per launch (default pressure and area).

    Returns
    -------
    fig, axes
    """
    if not isinstance(results, (list, tuple)):
        results = [results]
    if axes is None:
        fig, axes = plt.subplots(3, 2, figsize=(11, 10), sharex=True, constrained_layout=True)
    axes = np.asarray(axes).ravel()
    fig = axes[0].figure
    colors = plt.cm.viridis(np.linspace(0, 0.9, max(len(results), 1)))
    labels = labels or [_label(r) for r in results]
    for res, color, name in zip(results, colors, labels):
        t_ms = res.time_s * 1e3
        for ax, (key, label, scale) in zip(axes, HISTORY_PANELS):
            ax.plot(t_ms, getattr(res, key) * scale, color=color, label=name)
            ax.set_ylabel(label)
    if max_overload_g is not None:
        axes[5].axhline(max_overload_g, color="red", ls="--", lw=1, label=f"limit {max_overload_g:g} g")
    for ax in axes:
        ax.grid(True, alpha=0.3)
    for ax in axes[-2:]:
        ax.set_xlabel("time [ms]")
    axes[5].legend(fontsize=7, loc="upper right")
    if title:
        fig.suptitle(title)
    return fig, axes


def plot_summary(rows, ax=None, thesis_rows=None, max_overload_g=None, target_speed_mps=None, x="pressure_bar",
                 title=None):
    """Exit speed and peak overload against outboard pressure or depth (Figs. 15 and 22).

    Parameters
    ----------
    rows : list of dict
        With ``exit_speed_mps``, ``peak_overload_g`` and the ``x`` key (series1 or table rows).
    ax : Axes, optional
        Axes for the speed; the overload gets a twin axis.
    thesis_rows : array (n, 3), optional
        The thesis's Table 1 (pressure, speed, overload) drawn as markers.
    max_overload_g, target_speed_mps : float, optional
        Reference lines.
    x : {"pressure_bar", "depth_m"}

    Returns
    -------
    fig, (ax_speed, ax_overload)
    """
    fig, ax = figure_of(ax)
    xs = [r[x] for r in rows]
    speeds = [np.nan if r["exit_speed_mps"] is None else r["exit_speed_mps"] for r in rows]
    ax.plot(xs, speeds, "o-", color="tab:blue", label="exit speed (model)")
    ax2 = ax.twinx()
    ax2.plot(xs, [r["peak_overload_g"] for r in rows], "s-", color="tab:orange", label="peak overload (model)")
    if thesis_rows is not None:
        seed = np.asarray(thesis_rows)
        ax.plot(seed[:, 0], seed[:, 1], "x", color="tab:blue", ms=9, label="exit speed (thesis Table 1)")
        ax2.plot(seed[:, 0], seed[:, 2], "+", color="tab:orange", ms=11, label="peak overload (thesis Table 1)")
    if target_speed_mps is not None:
        ax.axhline(target_speed_mps, color="tab:blue", ls=":", lw=1, label=f"target {target_speed_mps:g} m/s")
    if max_overload_g is not None:
        ax2.axhline(max_overload_g, color="red", ls="--", lw=1, label=f"limit {max_overload_g:g} g")
    if target_speed_mps is not None and max_overload_g is not None:  # the two lines never coincide
        place_line(ax, speeds, target_speed_mps, 0.3)
        place_line(ax2, [r["peak_overload_g"] for r in rows], max_overload_g, 0.85)
    ax.set_xlabel("outboard pressure [bar]" if x == "pressure_bar" else "depth [m]")
    ax.set_ylabel("exit speed [m/s]", color="tab:blue")
    ax2.set_ylabel("peak overload [g]", color="tab:orange")
    handles = ax.get_legend_handles_labels()[0] + ax2.get_legend_handles_labels()[0]
    labels = ax.get_legend_handles_labels()[1] + ax2.get_legend_handles_labels()[1]
    ax.legend(handles, labels, fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.14), ncols=2)
    ax.grid(True, alpha=0.3)
    if title:
        ax.set_title(title)
    return fig, (ax, ax2)


def plot_valve_characteristic(valve, table=None, ax=None):
    """Flow area against ball rotation, with a table's operating points.

    Parameters
    ----------
    valve : GeometricValve or MeasuredValve
    table : Table, optional
    ax : Axes, optional

    Returns
    -------
    fig, ax
    """
    fig, ax = figure_of(ax)
    angles = np.linspace(0, valve.closing_angle_deg, 400)
    ax.plot(angles, valve.area_mm2(angles), color="k", label="characteristic")
    if table is not None:
        ax.scatter([r["angle_deg"] for r in table.rows], [r["area_mm2"] for r in table.rows],
                   c=[r["depth_m"] for r in table.rows], cmap="viridis", zorder=3, label="table rows")
    ax.set_xlabel("ball rotation from fully open [deg]")
    ax.set_ylabel("flow area [mm²]")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    if table is not None:  # last: the labels are laid out on the figure's final axes
        cluster_labels(ax, table.rows)
    return fig, ax


def plot_table(table, ax=None):
    """The lookup table: ball angle and motor steps against depth.

    Returns
    -------
    fig, (ax_angle, ax_steps)
    """
    fig, ax = figure_of(ax)
    depth = [r["depth_m"] for r in table.rows]
    ax.plot(depth, [r["angle_deg"] for r in table.rows], "o-", color="tab:green")
    flagged = [r for r in table.rows if r["status"] != Status.OK]
    if flagged:
        ax.plot([r["depth_m"] for r in flagged], [r["angle_deg"] for r in flagged], "rx", ms=10,
                label="flagged: " + ", ".join(sorted({r["status"] for r in flagged})))
        ax.legend(fontsize=8)
    ax.set_xlabel("depth [m]")
    ax.set_ylabel("ball rotation from fully open [deg]", color="tab:green")
    ax2 = ax.twinx()
    deg_per_step = table.meta["motor"]["deg_per_step"]
    lo, hi = ax.get_ylim()
    ax2.set_ylim(lo / deg_per_step, hi / deg_per_step)
    ax2.set_ylabel("motor steps from fully open [-]")
    ax.grid(True, alpha=0.3)
    return fig, (ax, ax2)


def _unit_of(key):
    """The unit a key's name ends in (``"chamber_volume_m3"`` -> ``"m3"``)."""
    return key.rsplit("_", 1)[-1]


def plot_design_tradeoff(curve, x_key, y_key, designs=None, ax=None):
    """A sizing trade-off: the smallest ``y_key`` that serves the range against ``x_key``.

    Parameters
    ----------
    curve : list of DesignResult
        Of :func:`tpk_opt.tradeoff` (infeasible points are marked on the x axis).
    x_key, y_key : str
        The design keys of the axes (their units in the labels).
    designs : dict, optional
        ``{label: DesignResult}`` drawn as marked design points.

    Returns
    -------
    fig, ax
    """
    fig, ax = figure_of(ax)
    served = [r for r in curve if r.success]
    ax.plot([r.design[x_key] for r in served], [r.design[y_key] for r in served], "o-", color="tab:blue",
            label=f"smallest {y_key} that serves every depth")
    short = [r for r in curve if r.status == DesignStatus.INFEASIBLE]
    if short:
        ax.plot([r.design[x_key] for r in short], [min(r.design[y_key] for r in served)] * len(short)
                if served else [0.0] * len(short), "x", color="tab:red", ms=9,
                label=f"no {y_key} within its bounds serves every depth")
    for (label, result), marker in zip((designs or {}).items(), "*DPsh^"):
        ax.plot(result.design[x_key], result.design[y_key], marker, ms=13, label=label)
    ax.set_xlabel(f"{x_key} [{_unit_of(x_key)}]")
    ax.set_ylabel(f"{y_key} [{_unit_of(y_key)}]")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    return fig, ax


def plot_montecarlo(results, labels=None, ax=None, bins=60, depth_m=None):
    """Histograms of the peak overload [g] of Monte Carlo runs, with the limit and each run's share
    over it (its 95 % interval in the legend).

    Parameters
    ----------
    results : MonteCarloResult or list of MonteCarloResult
        Of :func:`tpk_opt.montecarlo` (the limit is the first run's ``max_overload_g``).
    labels : list of str, optional
        One per run (default: its motor steps).
    depth_m : float, optional
        The depth of the runs' outboard pressure [m], for the title (which gives the pressure in bar
        beside it; without it, the pressure alone).

    Returns
    -------
    fig, ax
    """
    results = [results] if not isinstance(results, (list, tuple)) else list(results)
    fig, ax = figure_of(ax)
    peaks = [np.asarray(r.peak_overloads_g, float) for r in results]
    edges = np.histogram_bin_edges(np.concatenate(peaks), bins=bins)
    for i, (r, n) in enumerate(zip(results, peaks)):
        low, high = r.fraction_over_limit_ci95
        name = labels[i] if labels else f"{r.motor_steps} steps"
        ax.hist(n, bins=edges, histtype="stepfilled", alpha=0.45,
                label=f"{name}: {100 * r.fraction_over_limit:.2f} % over ({100 * low:.2f}-{100 * high:.2f} %)")
    ax.axvline(results[0].max_overload_g, color="r", ls="--", label=f"limit {results[0].max_overload_g:g} g")
    ax.set_xlabel("peak overload [g]")
    ax.set_ylabel(f"launches (of {results[0].samples})")
    where = f"{results[0].pressure_bar:.4g} bar outboard"
    ax.set_title(f"{where if depth_m is None else f'{depth_m:.4g} m ({where})'}: launches drawn from the tolerance box")
    ax.legend(fontsize=8, loc="upper left")
    return fig, ax


def plot_schedule_tradeoff(results, ax=None):
    """Peak overload against the actuator's rate: the schedules, the fixed setting, the bound.

    Call it once per depth on the same ``ax`` to compare depths (the bound is drawn once).

    Parameters
    ----------
    results : list of ScheduleResult
        Of :func:`tpk_opt.rate_tradeoff` (one depth).

    Returns
    -------
    fig, ax
    """
    fig, ax = figure_of(ax)
    good = [r for r in results if r.success]
    head = results[0]
    line, = ax.semilogx([r.max_rate_deg_s for r in good], [r.resim_peak_overload_g for r in good], "o-",
                        label=f"valve schedule, {head.pressure_bar:g} bar")
    ax.axhline(head.fixed_peak_overload_g, color=line.get_color(), ls="--", lw=1,
               label=f"fixed setting, {head.pressure_bar:g} bar")
    bound_label = "constant acceleration (bound)"
    if bound_label not in [artist.get_label() for artist in ax.get_lines()]:
        ax.axhline(head.bound_overload_g, color="k", ls=":", label=bound_label)
    ax.set_xlabel("actuator rate [deg/s]")
    ax.set_ylabel("peak overload [g]")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    return fig, ax


def plot_schedule(result, axes=None):
    """One schedule: the ball angle and the re-simulated overload against time.

    Returns
    -------
    fig, (ax_angle, ax_overload)
    """
    if axes is None:
        fig, axes = plt.subplots(2, 1, figsize=(7, 6), sharex=True, constrained_layout=True)
    fig = axes[0].figure
    ax_angle, ax_n = axes
    ax_angle.plot(np.asarray(result.time_s) * 1e3, result.angle_deg, "o-", ms=3,
                  label=f"schedule, at most {result.max_rate_deg_s:g} deg/s")
    ax_angle.axhline(result.fixed_angle_deg, color="tab:orange", ls="--", label="fixed setting")
    ax_angle.set_ylabel("ball rotation from fully open [deg]")
    if result.launch is not None:
        ax_n.plot(np.asarray(result.launch.time_s) * 1e3, result.launch.overload_g, color="tab:blue")
    ax_n.axhline(result.bound_overload_g, color="tab:green", ls=":", label="constant acceleration (bound)")
    ax_n.set_xlabel("time [ms]")
    ax_n.set_ylabel("overload [g]")
    for ax in axes:
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8)
    return fig, axes
