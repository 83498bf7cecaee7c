"""Series 2 at one depth: the best valve setting by the setting problem's methods.

The problem, its result type and its classifier are in :mod:`tpk_opt.optimiser.setting`,
the methods in :mod:`tpk_opt.optimiser.methods`. For one row the default is IPOPT
(silent, built once per geometry, warm-started primal and dual from a
neighbouring depth) with the scan as its fallback; a table solves all its
rows together (``method="auto"``).
"""
from tpk_opt.config.params import Launcher
from tpk_opt.model.dynamics import validate_overrides
from tpk_opt.model.simulate import validate_operating_point
from tpk_opt.optimiser.methods import solve_settings
from tpk_opt.optimiser.setting import ValveSetting


def optimize(launcher: Launcher, pressure_bar: float, target_speed_mps: float | None = None,
             max_overload_g: float | None = None, warm_start: dict | None = None, resimulate: bool = True,
             fallback: bool = True, method: str = "ipopt", **physics) -> ValveSetting:
    """The valve area that gives the target exit speed under the overload limit.

    Parameters
    ----------
    launcher : Launcher
    pressure_bar : float
        Outboard pressure [bar].
    target_speed_mps, max_overload_g : float, optional
        Default ``launcher.target_speed_mps`` and ``launcher.max_overload_g``.
    warm_start : dict, optional
        ``ValveSetting.warm_start`` of a neighbouring depth (primal and dual start).
    resimulate : bool
        Re-simulate the optimum adaptively (``ValveSetting.launch``).
    fallback : bool
        Where IPOPT fails or ends at a point no constraint explains, find the
        best safe opening by a scan (:mod:`tpk_opt.optimiser.scan`, ``method == "scan"``,
        IPOPT's failure in ``ipopt_status`` and ``message``); a row no method
        settles is ``solver-failed``. With ``False`` raise instead.
    method : str
        A method of :data:`tpk_opt.optimiser.methods.METHODS`.
    **physics
        Overrides of ``discharge_coefficient`` [-], ``vehicle_mass_kg`` [kg],
        ``air_temperature_k`` [K], ``cylinder_pressure_pa`` [Pa], ``friction_force_n`` [N] and
        ``stroke_m`` [m]: every figure the setting reports (the NLP's, the design path's, the
        attached launch) is of the launcher with them.

    Returns
    -------
    ValveSetting

    Raises
    ------
    InputError
        A bad pressure (names ``pressure_bar``), method or parameter.
    SolverError
        With ``fallback=False``: the method did not settle the row (IPOPT's status in the message).
    """
    validate_operating_point(launcher, pressure_bar, launcher.valve_area_max_mm2)
    validate_overrides(launcher, physics)
    return solve_settings(launcher, [pressure_bar], method=method, fallback=fallback, warm_start=warm_start,
                          resimulate=resimulate, target_speed_mps=target_speed_mps, max_overload_g=max_overload_g,
                          **physics)[0]


__all__ = ["optimize"]
