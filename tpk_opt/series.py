"""Series 1 of the seed: the valve fully open at every depth, beside Table 1."""
from .calibrate import seed_table1
from .simulate import simulate


def series1_launches(launcher, pressures_bar=None, progress=None):
    """The series-1 launches (valve fully open) as LaunchResults, for their histories.

    ``pressures_bar`` defaults to the seed's Table 1 pressures 2...11 [bar].
    """
    if pressures_bar is None:
        pressures_bar = [row[0] for row in seed_table1()]
    out = []
    for i, p in enumerate(pressures_bar, 1):
        out.append(simulate(launcher, float(p)))
        if progress:
            progress(f"series1: {i}/{len(pressures_bar)} P_out = {p:g} bar")
    return out


def series1(launcher, pressures_bar=None, progress=None, launches=None):
    """Simulate the unregulated launcher (A = A_max) at each outboard pressure.

    Parameters
    ----------
    launcher : Launcher
    pressures_bar : sequence of float, optional
        Outboard pressures [bar]; default the seed's Table 1 pressures 2...11.
    progress : callable, optional
        Called with one line of text per launch.

    Returns
    -------
    list of dict
        Per pressure the launch summary (DESIGN section 5 names) and, where the
        seed's Table 1 has the pressure, ``seed_exit_speed_mps`` and
        ``seed_peak_overload_g`` beside it (``None`` elsewhere).
    launches : list of LaunchResult, optional
        Already simulated :func:`series1_launches` (not simulated again).
    """
    table = {row[0]: row for row in seed_table1()}
    if launches is None:
        launches = series1_launches(launcher, pressures_bar, progress)
    rows = []
    for res in launches:
        row = res.to_dict()
        seed = table.get(res.pressure_bar)
        row["seed_exit_speed_mps"] = None if seed is None else float(seed[1])
        row["seed_peak_overload_g"] = None if seed is None else float(seed[2])
        rows.append(row)
    return rows
