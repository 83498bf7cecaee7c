"""The figure sets of the command line's ``--plot``: ``{file stem: figure}`` for each command.

Built from the figures of :mod:`tpk_opt.deliverables.plotting`; like them they draw what they are
given (the launches are simulated by the caller)."""
from tpk_opt.config.environment import pressure_to_depth_m
from tpk_opt.deliverables.plotting import (
    plot_histories,
    plot_montecarlo,
    plot_schedule,
    plot_schedule_tradeoff,
    plot_summary,
    plot_table,
    plot_valve_characteristic,
)


def depth_labels(launcher, launches):
    """Legend entries ``"50 m (6.04 bar), 26.4 mm²"`` for launches of a launcher."""
    return [f"{pressure_to_depth_m(r.pressure_bar, *launcher.sea):.0f} m ({r.pressure_bar:.4g} bar), "
            f"{r.area_mm2:.3g} mm²" for r in launches]


def launch_figures(launcher, launches):
    """``{"launch": fig}``: the histories of launches (``simulate --plot``)."""
    return {"launch": plot_histories(list(launches), max_overload_g=launcher.max_overload_g,
                                     labels=depth_labels(launcher, launches))[0]}


def series1_figures(launcher, launches, rows, thesis_rows=None):
    """The thesis's Figs. 9-15: series-1 histories and the summary beside Table 1.

    ``launches`` and ``rows`` are :func:`tpk_opt.series1_launches` and :func:`tpk_opt.series1`;
    ``thesis_rows`` (:func:`tpk_opt.thesis_table1`) are drawn beside them."""
    return {"series1_histories": plot_histories(launches, max_overload_g=launcher.max_overload_g,
                                                labels=depth_labels(launcher, launches),
                                                title="Series 1: valve fully open (thesis Figs. 9-14)")[0],
            "series1_summary": plot_summary(rows, thesis_rows=thesis_rows, max_overload_g=launcher.max_overload_g,
                                            title="Series 1 (thesis Fig. 15)")[0]}


def table_figures(launcher, table, launches):
    """The thesis's Figs. 16-22 for a table's rows, the valve characteristic and the table.

    ``launches`` are the rows' launches (:func:`tpk_opt.simulate` at each row's pressure and area)."""
    return {"series2_histories": plot_histories(launches, max_overload_g=launcher.max_overload_g,
                                                labels=depth_labels(launcher, launches),
                                                title="Series 2: regulated valve (thesis Figs. 16-21)")[0],
            "series2_summary": plot_summary(table.rows, max_overload_g=launcher.max_overload_g,
                                            target_speed_mps=launcher.target_speed_mps,
                                            title="Series 2 (thesis Fig. 22)")[0],
            "valve_characteristic": plot_valve_characteristic(launcher.valve, table)[0],
            "lookup_table": plot_table(table)[0]}


def montecarlo_figures(result, depth_m=None):
    """``{"montecarlo": fig}``: the peak overloads of a Monte Carlo run (``montecarlo --plot``), titled
    with its depth [m] where given."""
    return {"montecarlo": plot_montecarlo(result, depth_m=depth_m)[0]}


def schedule_figures(results):
    """``{name: figure}`` of ``tpk-opt schedule --plot``: the trade-off (several rates) or the schedule."""
    if len(results) > 1:
        return {"schedule_tradeoff": plot_schedule_tradeoff(results)[0]}
    return {"schedule": plot_schedule(results[0])[0]}


def calibration_figures(rows):
    """``{"calibration_<figure>": fig}`` of ``tpk-opt calibrate --plot``: model against measured, and
    the residuals, per measured figure (:func:`tpk_opt.deliverables.calibration_plots.plot_calibration`)."""
    from tpk_opt.deliverables.calibration_plots import plot_calibration

    return plot_calibration(rows)
