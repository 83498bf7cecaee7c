"""The result of one simulated launch (:class:`LaunchResult`), the names of its time histories, and how a
launch's samples become one (:func:`histories_of`, :func:`checked_result`: its drift checked)."""
import dataclasses
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from tpk_opt.config.environment import PA_PER_BAR
from tpk_opt.core.backend import call_columns
from tpk_opt.core.errors import SolverError
from tpk_opt.core.status import LaunchStatus
from tpk_opt.model.dynamics import STATES

#: The time histories of a launch, in the order :class:`LaunchResult` holds them.
HISTORIES = ("time_s", "p1_bar", "p2_bar", "t1_k", "t2_k", "m1_kg", "m2_kg", "mass_flow_kg_s", "x_m", "v_mps",
             "acceleration_mps2", "overload_g", "energy_j")


@dataclass
class LaunchResult:
    """One simulated launch.

    Attributes
    ----------
    status : LaunchStatus
        ``"ok"`` (the vehicle left the tube) or ``"no-exit"`` (it came to rest for good in the tube
        or on its stops, or was still in the tube at the time limit; then the exit figures are
        ``None``).
    message : str
        One line explaining the status.
    pressure_bar, area_mm2 : float
        Outboard pressure [bar] and valve area [mm^2] simulated.
    exit_speed_mps, exit_time_s : float or None
        Speed [m/s] and time [s] at travel = stroke.
    peak_overload_g, peak_time_s : float
        True maximum of the overload n(t) [g] over the launch, and its time [s].
    peak_pressure_bar : float
        Chamber pressure at the peak overload [bar].
    mass_residual, energy_residual : float
        Largest relative drift of the total gas mass and of the energy over the
        launch [-] (both conserved exactly by the model; a launch drifting by
        more than :data:`MAX_RESIDUAL` is an error, never a result).
    integrator : str
        The CVODES method that integrated it: ``"adams"``, or ``"bdf"`` for a
        stiff launch the Adams method could not integrate.
    travel_ratio : float
        Largest travel over the stroke [-]: 1 on exit, else where it stopped or fell back (< 1).
    release_time_s : float or None
        When the holdback let the vehicle go [s] (``None``: no holdback, ``release_force_n = 0``, or
        one that never let go, ``no-exit``). The histories then hold the sample at the release twice,
        held (acceleration 0) and released.
    stalls : int
        How often the vehicle came to rest in the tube (or turned from sliding back, or fell back onto
        its stops) and the launch was followed on (:mod:`tpk_opt.model.stall`): 0 for a launch that
        leaves in one stroke.
    time_s, p1_bar, p2_bar, t1_k, t2_k, m1_kg, m2_kg, mass_flow_kg_s, x_m, v_mps,
    acceleration_mps2, overload_g, energy_j : ndarray
        Time histories from 0 to the exit (or the stop) [s, bar, bar, K, K, kg,
        kg, kg/s, m, m/s, m/s^2, g, J]: at least N_SAMPLES/2 points, uniform in
        time on each search segment (the last interval ends at the exit).
    """

    status: LaunchStatus
    message: str
    pressure_bar: float
    area_mm2: float
    exit_speed_mps: float | None
    exit_time_s: float | None
    peak_overload_g: float
    peak_time_s: float
    peak_pressure_bar: float
    mass_residual: float
    energy_residual: float
    integrator: str
    travel_ratio: float
    time_s: np.ndarray = field(repr=False)
    p1_bar: np.ndarray = field(repr=False)
    p2_bar: np.ndarray = field(repr=False)
    t1_k: np.ndarray = field(repr=False)
    t2_k: np.ndarray = field(repr=False)
    m1_kg: np.ndarray = field(repr=False)
    m2_kg: np.ndarray = field(repr=False)
    mass_flow_kg_s: np.ndarray = field(repr=False)
    x_m: np.ndarray = field(repr=False)
    v_mps: np.ndarray = field(repr=False)
    acceleration_mps2: np.ndarray = field(repr=False)
    overload_g: np.ndarray = field(repr=False)
    energy_j: np.ndarray = field(repr=False)
    release_time_s: float | None = None
    stalls: int = 0

    @property
    def success(self) -> bool:
        """True when the vehicle left the tube."""
        return self.status == LaunchStatus.OK

    @property
    def histories(self) -> dict[str, np.ndarray]:
        """The time histories as ``{name: array}`` (:data:`HISTORIES`)."""
        return {name: getattr(self, name) for name in HISTORIES}

    def figures_only(self) -> "LaunchResult":
        """A copy with the scalar figures and empty time histories: what a caller that keeps many
        launches needs (a launch's histories hold some 40 kB)."""
        empty: dict[str, Any] = {name: np.zeros(0) for name in HISTORIES}
        return dataclasses.replace(self, **empty)

    def to_dict(self) -> dict[str, Any]:
        """The scalar figures as a JSON-ready dict (the interface's names)."""
        return {"pressure_bar": self.pressure_bar, "area_mm2": self.area_mm2,
                "exit_speed_mps": self.exit_speed_mps, "peak_overload_g": self.peak_overload_g,
                "peak_pressure_bar": self.peak_pressure_bar, "exit_time_s": self.exit_time_s,
                "status": self.status, "mass_residual": self.mass_residual,
                "energy_residual": self.energy_residual, "integrator": self.integrator,
                **({} if self.release_time_s is None else {"release_time_s": self.release_time_s}),
                **({"stalls": self.stalls} if self.stalls else {})}

#: Largest relative drift of the total gas mass or the energy a launch may show.
MAX_RESIDUAL = 1e-6


def drift_residuals(mass_kg, energy_j):
    """Largest relative drift of the total gas mass and of the energy along a launch's histories [-]."""
    return (float(np.max(np.abs(mass_kg - mass_kg[0])) / mass_kg[0]),
            float(np.max(np.abs(energy_j - energy_j[0])) / abs(energy_j[0])))


def checked_result(run, hist, **figures):
    """The :class:`LaunchResult` of a launch's histories and figures, once its drift is checked."""
    mass_residual, energy_residual = drift_residuals(hist["m1_kg"] + hist["m2_kg"], hist["energy_j"])
    if max(mass_residual, energy_residual) > MAX_RESIDUAL:
        raise SolverError(f"the launch drifts: gas mass by {mass_residual:.2e}, energy by {energy_residual:.2e} "
                          f"(relative; at most {MAX_RESIDUAL:g} is accepted)")
    return LaunchResult(**figures, mass_residual=mass_residual, energy_residual=energy_residual, **hist)


def histories_of(run, ts, ys, p=None):
    """The time histories (:data:`HISTORIES`) of a launch ``run`` (:class:`tpk_opt.model.simulate._Launch`) at
    times ``ts`` [s] and scaled states ``ys`` (columns), with the parameters ``p`` (default the motion's)."""
    s = ys * run.scale[:, None]
    out = call_columns(run.model.histories, s, np.asarray(run.p if p is None else p, float))
    vals = {name: np.asarray(o).ravel() for name, o in zip(run.model.HISTORY_OUTPUTS, out)}
    return {
        "time_s": ts, **{name: s[i] for i, name in enumerate(STATES) if name in HISTORIES},
        "p1_bar": vals["p1_pa"] / PA_PER_BAR, "p2_bar": vals["p2_pa"] / PA_PER_BAR,
        "mass_flow_kg_s": vals["mass_flow_kg_s"], "acceleration_mps2": vals["acceleration_mps2"],
        "overload_g": vals["overload_g"], "energy_j": vals["energy_j"],
    }
