"""Starts and tolerance corners of the sizing NLP, on the table's own path (settings, robust rows).

:func:`start_point` gives the sizing NLP its start: per depth the setting of the
launcher at the start values (with a tolerance box, the robust setting, which
keeps every corner under the limit) and every corner's launch time and peak.
:func:`corner_overloads` evaluates every corner at a solution, so that the
robust design (:func:`tpk_opt.sizing.launcher_design.design`) can add the corners it takes
over the limit. Peaks are the NLP's own measure: the largest overload at the
grid points and Hermite midpoints of the design path.
"""
import numpy as np

from tpk_opt.config.tolerances import corners
from tpk_opt.core.status import Status
from tpk_opt.designpath.discretisation import T_REF_S
from tpk_opt.designpath.graph import RowParameters, columns
from tpk_opt.designpath.shooting import shooter_of
from tpk_opt.optimiser.methods import solve_settings
from tpk_opt.tables.robust import robust_rows
from tpk_opt.tables.rows import quantise

#: Rows whose robust setting is no start (nothing safe, no exit, failed: a ``no-safe-setting`` row's
#: most closed step usually has no exit figures).
_NO_START = (Status.ROBUST_INFEASIBLE, Status.NO_EXIT, Status.SOLVER_FAILED, Status.NO_SAFE_SETTING)


def start_point(launcher, free, z0, pressures, robust):
    """``(z0, openings, taus, corner_taus, corner_peaks, served)``: the start of the sizing NLP.

    Parameters
    ----------
    launcher : Launcher
        The base design.
    free : sequence of str
        The free keys; ``z0`` their start values as multiples of the launcher's.
    pressures : array
        Outboard pressures [bar].
    robust : bool
        Start from the robust settings and evaluate the corners.

    Returns
    -------
    tuple
        Openings ``A / A_max`` and launch times [T_REF_S] per depth (with ``robust``, of the
        robust settings), per depth the corners' launch times and peaks (lists of arrays,
        empty without ``robust``), and per depth whether the start design serves it (its
        setting ``ok``: the target met under the limit; boolean array).
    """
    start = launcher.replace(**{k: getattr(launcher, k) * z for k, z in zip(free, z0)})
    settings = solve_settings(start, pressures)
    openings = np.array([start.opening_at_area(s.optimal_area_mm2) if s.nlp_exit_time_s else 1.0
                         for s in settings])
    taus = np.array([s.nlp_exit_time_s / T_REF_S if s.nlp_exit_time_s else 1.0 for s in settings])
    served = np.array([s.status == Status.OK for s in settings])
    if not robust:
        return np.asarray(z0, float), openings, taus, [], [], served
    for j, row in enumerate(robust_rows(start, settings, quantise(start, settings))):
        if row["status"] not in _NO_START:
            openings[j] = start.opening_at_area(row["area_mm2"])
            taus[j] = row["exit_time_s"] / T_REF_S
    corner_taus, corner_peaks = corner_overloads(start, openings, taus, pressures)
    return np.asarray(z0, float), openings, taus, corner_taus, corner_peaks, served


def corner_overloads(launcher, openings, taus, pressures):
    """Per depth, every tolerance corner's launch time [T_REF_S] and peak overload [g] (``inf`` where
    a corner does not exit) at the depth's opening, all in one batch."""
    box = corners(launcher)
    reps = len(box)
    par = columns([RowParameters.of(launcher, float(p), **c) for p in pressures for c in box])
    shooter = shooter_of(launcher.geometry)
    a = np.repeat(np.asarray(openings, float), reps)
    _, tau_c, ok = shooter.solve(a, np.repeat(np.asarray(taus, float), reps), par, target_speed=False)
    n_all = shooter.trajectories(a, tau_c, par).overload_points
    peaks = np.where(ok, np.nan_to_num(n_all.max(axis=0), nan=np.inf), np.inf)
    tau_c = np.where(ok, tau_c, np.repeat(taus, reps))
    return ([tau_c[j * reps:(j + 1) * reps] for j in range(len(pressures))],
            [peaks[j * reps:(j + 1) * reps] for j in range(len(pressures))])
