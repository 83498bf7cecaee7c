"""What the design path's :class:`~tpk_opt.designpath.shooting.Shooter` returns and keeps: a launch's
figures (:class:`ShotResult`), many launches on the grid (:class:`Trajectories`), and the charges'
isentrope series it appends to the rows of an adiabatic real-gas launcher (:class:`ChargeSeries`)."""
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from tpk_opt.core.backend import call_arrays
from tpk_opt.designpath.graph import ROW


@dataclass
class ShotResult:
    """A launch's results on the design path (exact exit, peak on the RK4 solution)."""

    exit_speed_mps: float
    exit_time_s: float
    peak_overload_g: float
    peak_time_s: float
    peak_pressure_bar: float


class Trajectories(NamedTuple):
    """The design path's launches of many rows on its grid (:meth:`Shooter.trajectories`).

    Attributes
    ----------
    states : ndarray
        Physical states (6, N+1, R) at the grid points.
    overload_points : ndarray
        The overload [g] a constraint holds under the limit (2N+1, R): at the grid points and the
        cubic-Hermite midpoints between them (with a holdback the motion's, from the release on).
    n, ndot : ndarray
        Overload [g] and its rate [g/s] at the grid points (N+1, R).
    release : ndarray or None
        With a holdback, ``[let_go, t_r / T]`` per row (the
        :class:`~tpk_opt.designpath.graph.ShootingGraph`'s release; the grid points are then the
        motion's, :meth:`Shooter.grid`), else ``None``.
    """

    states: np.ndarray
    overload_points: np.ndarray
    n: np.ndarray
    ndot: np.ndarray
    release: np.ndarray | None


class ChargeSeries:
    """The isentrope series of the rows' charges ``(P10, T0)``, each computed once
    (:func:`tpk_opt.gas.isentrope_series.series_function`; ``function`` None off the series)."""

    #: Charges kept before the memo starts again.
    LIMIT = 100_000

    def __init__(self, function):
        self.function, self._known = function, {}

    def appended(self, par):
        """The rows' parameters (columns) with their charges' isentrope series below."""
        charges = par[[ROW.cylinder_pressure_pa, ROW.air_temperature_k]]
        if (charges == charges[:, :1]).all():  # a table's rows: one charge
            unique, which = charges[:, :1], np.zeros(charges.shape[1], int)
        else:
            unique, which = np.unique(charges, axis=1, return_inverse=True)
        new = [j for j, k in enumerate(map(tuple, unique.T)) if k not in self._known]
        if new:
            if len(self._known) + len(new) > self.LIMIT:
                self._known.clear()
                new = list(range(unique.shape[1]))
            values, = call_arrays(self.function.map(len(new)), unique[0, new], unique[1, new])
            self._known.update(zip(map(tuple, unique[:, new].T), values.T))
        series = np.column_stack([self._known[k] for k in map(tuple, unique.T)])
        return np.vstack([par, series[:, np.ravel(which)]])
