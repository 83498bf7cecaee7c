"""The builder's adaptive launches: the gate's integrator, memoised per setting, and when a row needs it.

:class:`AdaptiveLaunches` simulates a setting at whole motor steps with
:func:`tpk_opt.model.simulate.simulate` (the launch ``tpk-opt check`` re-simulates), memoised;
:func:`is_slow` and :func:`is_throttled` say which rows the design path's fixed grid may get wrong,
:func:`agrees` whether a row's stated figures are its adaptive launch's
(:mod:`tpk_opt.tables.confirm` decides what to do about it).
"""
from tpk_opt.core.errors import SolverError
from tpk_opt.core.status import Status
from tpk_opt.designpath.graph import ROW_PHYSICS, RowParameters
from tpk_opt.model.simulate import natural_launch_time_s, simulate

#: Half the gate's stated-figure tolerances (:mod:`tpk_opt.gate.claims`): a row whose design-path
#: figures are within these of its adaptive launch keeps them [m/s], [g], [bar], [s].
AGREE = {"exit_speed_mps": 0.005, "peak_overload_g": 0.025, "peak_pressure_bar": 0.025, "exit_time_s": 5e-5}
#: A row is slow when the vehicle leaves the tube at under this fraction of the target speed, or
#: does not leave it: the open valve cannot drive it, the vehicle decelerates before the muzzle and
#: may come to rest, where the default grid errs (on the default launcher, 0.2-0.5 m/s at 360 m,
#: 3-9 m/s; an exit that is none at 450 m). Faster rows (at the target, or just short of it fully
#: open) are the launches the default grid resolves, and are left as they are.
SLOW_FRACTION = 0.75


#: A launch that takes longer than this many natural times (:func:`~tpk_opt.model.simulate.natural_launch_time_s`)
#: is throttled (a nearly closed valve fills the chamber slowly): the design path's 32 intervals are
#: long against its filling, and its rows are confirmed whatever their speed. The default launcher's
#: rows that meet the target take 5-7 natural times (there the grid is within 3e-5 m/s of CVODES);
#: a fuzzed launcher's row at 57 stated its exit time 4.8e-4 s off (the gate allows 1e-4 s).
THROTTLED_LAUNCHES = 20.0


def is_throttled(launcher, setting, row):
    """Whether a row's launch is throttled (:data:`THROTTLED_LAUNCHES`)."""
    if row.get("exit_time_s") is None:
        return False
    mass = row_parameters_of(launcher, setting).vehicle_mass_kg
    return row["exit_time_s"] > THROTTLED_LAUNCHES * natural_launch_time_s(launcher, setting.pressure_bar * 1e5, mass)


def is_slow(row, target_mps):
    """Whether a row's launch is slow (:data:`SLOW_FRACTION`): confirmed, and scanned on the fine grid
    (a row that meets the target is not)."""
    if row.get("status") in (Status.OK, Status.QUANTISATION_LIMITED):
        return False
    speed = row.get("exit_speed_mps")
    return speed is None or speed < SLOW_FRACTION * target_mps


class AdaptiveLaunches:
    """Memoised adaptive launches of one setting by whole motor steps (calling it: the launch, or
    ``None`` where the integrator cannot follow it; :meth:`shot`: ``None`` also where the vehicle
    does not leave the tube). A launch the integrator cannot follow is never a safe setting."""

    def __init__(self, launcher, setting, row_parameters):
        self.launcher, self.setting = launcher, setting
        self.physics = {name: getattr(row_parameters, name) for name in ROW_PHYSICS}
        self.launches = {}
        known = getattr(setting, "launch", None)  # the setting's own adaptive launch, if it has one
        if known is not None:  # simulated under the row the setting was solved under
            for k in {0, launcher.max_motor_steps - 1}:
                if abs(float(launcher.area_at_steps_mm2(k)) - known.area_mm2) <= 1e-9 * max(known.area_mm2, 1.0):
                    self.launches[k] = known

    def __call__(self, steps):
        if steps not in self.launches:
            area = float(self.launcher.area_at_steps_mm2(steps))
            try:
                self.launches[steps] = simulate(self.launcher, self.setting.pressure_bar, area, **self.physics)
            except SolverError:
                self.launches[steps] = None
        return self.launches[steps]

    def shot(self, steps):
        """The launch at ``steps`` if the vehicle leaves the tube, else ``None``."""
        launch = self(steps)
        return launch if launch is not None and launch.success else None


def agrees(row, launch):
    """Whether a row's stated figures are its adaptive launch's within :data:`AGREE`."""
    if launch is None:
        return False
    if row["exit_speed_mps"] is None or not launch.success:
        return row["exit_speed_mps"] is None and not launch.success and (
            row["peak_overload_g"] is None or launch.peak_overload_g is None
            or abs(row["peak_overload_g"] - launch.peak_overload_g) <= AGREE["peak_overload_g"])
    return all(abs(row[name] - getattr(launch, name)) <= tol for name, tol in AGREE.items())


def row_parameters_of(launcher, setting):
    """The row parameters a setting was solved under (its overrides included), or a plain row of the
    launcher at its pressure, target and limit."""
    if setting.row is not None:
        return setting.row
    return RowParameters.of(launcher, setting.pressure_bar, setting.target_speed_mps, setting.max_overload_g)
