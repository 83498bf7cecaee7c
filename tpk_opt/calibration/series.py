"""Series 1 of the seed: the valve fully open at every depth, beside Table 1."""
from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any

from tpk_opt.calibration.calibrate import thesis_table1
from tpk_opt.model.simulate import simulate

if TYPE_CHECKING:
    from tpk_opt.config.params import Launcher
    from tpk_opt.model.launch_result import LaunchResult


def series1_launches(launcher: Launcher, pressures_bar: Sequence[float] | None = None,
                     progress: Callable[[str], None] | None = None) -> list[LaunchResult]:
    """The series-1 launches (valve fully open) as LaunchResults, for their histories.

    ``pressures_bar`` defaults to the thesis's Table 1 pressures 2...11 [bar].
    """
    if pressures_bar is None:
        pressures_bar = [row[0] for row in thesis_table1()]
    out = []
    for i, p in enumerate(pressures_bar, 1):
        out.append(simulate(launcher, float(p)))
        if progress:
            progress(f"series1: {i}/{len(pressures_bar)} P_out = {p:g} bar")
    return out


def series1(launcher: Launcher, pressures_bar: Sequence[float] | None = None,
            progress: Callable[[str], None] | None = None,
            launches: list[LaunchResult] | None = None) -> list[dict[str, Any]]:
    """Simulate the unregulated launcher (A = A_max) at each outboard pressure.

    Parameters
    ----------
    launcher : Launcher
    pressures_bar : sequence of float, optional
        Outboard pressures [bar]; default the thesis's Table 1 pressures 2...11.
    progress : callable, optional
        Called with one line of text per launch.

    Returns
    -------
    list of dict
        Per pressure the launch figures (the interface's JSON names) and, where the
        thesis's Table 1 has the pressure, ``thesis_exit_speed_mps`` and
        ``thesis_peak_overload_g`` beside it (``None`` elsewhere).
    launches : list of LaunchResult, optional
        Already simulated :func:`series1_launches` (not simulated again).
    """
    table = {row[0]: row for row in thesis_table1()}
    if launches is None:
        launches = series1_launches(launcher, pressures_bar, progress)
    rows = []
    for res in launches:
        row = res.to_dict()
        ref = table.get(res.pressure_bar)
        row["thesis_exit_speed_mps"] = None if ref is None else float(ref[1])
        row["thesis_peak_overload_g"] = None if ref is None else float(ref[2])
        rows.append(row)
    return rows
