"""tpk_opt: optimal ball-valve settings for a compressed-air launcher of
underwater vehicles at every depth, and the proof that they are safe.

Public API
----------
Launcher            the configuration (``Launcher.default()``, ``Launcher.from_toml``)
simulate            one launch -> LaunchResult
launch_sensitivities exact derivatives of exit speed and peak overload
calibrate           fit A_max and L to series-1 data -> CalibrationResult
series1             the unregulated series beside the thesis's Table 1
optimize            series 2 at one depth: the NLP -> ValveSetting
build_table         the valve-angle lookup table -> Table
design, tradeoff    size the launcher for a whole depth range (one multi-scenario NLP) -> DesignResult
schedule, rate_tradeoff   the valve moving during the launch (optimal control) -> ScheduleResult
simulate_schedule   one launch under a valve schedule (adaptive) -> ScheduledLaunch
read_table, check_table   read a table file; verify it by re-simulation -> CheckReport
table_launcher      the configuration a table says it was built with (opt-in trust)
Status              the status vocabulary of settings and table rows
valve_of, motor_of  the configured ball valve and stepper motor
montecarlo          launches drawn from the [tolerances] box -> MonteCarloResult (with standard errors)
reliability         probabilities over the limit / below a speed: FORM + importance sampling -> ReliabilityResult
depth_to_pressure_bar, pressure_to_depth_m   hydrostatics
plotting            figures (``tpk_opt.plotting``, the module tpk_opt.deliverables.plotting; matplotlib,
                    imported on first use)
"""
from tpk_opt.calibration.calibrate import CalibrationResult, calibrate, read_series1_csv, seed_table1, thesis_table1
from tpk_opt.calibration.series import series1, series1_launches
from tpk_opt.config.environment import depth_to_pressure_bar, pressure_to_depth_m
from tpk_opt.config.params import Launcher
from tpk_opt.config.tablefile import Table, read_table
from tpk_opt.config.valve import motor_of, valve_of
from tpk_opt.core.errors import ConfigError, InputError, SolverError, TableError, TpkError
from tpk_opt.core.status import Status
from tpk_opt.gate.check import CheckReport, check_table
from tpk_opt.gate.pinned_config import table_launcher
from tpk_opt.model.schedule_sim import ScheduledLaunch, simulate_schedule
from tpk_opt.model.sensitivity import launch_sensitivities
from tpk_opt.model.simulate import LaunchResult, simulate
from tpk_opt.optimiser.optimize import optimize
from tpk_opt.optimiser.setting import ValveSetting
from tpk_opt.optimiser.table import build_table
from tpk_opt.scheduling.valve_schedule import ScheduleResult, rate_tradeoff, schedule
from tpk_opt.sizing.launcher_design import design, tradeoff
from tpk_opt.sizing.outcome import DesignResult
from tpk_opt.uncertainty.montecarlo import MonteCarloResult, montecarlo
from tpk_opt.uncertainty.reliability import ReliabilityResult, reliability

from ._version import __version__

#: Former name of :func:`launch_sensitivities` (kept for existing scripts).
figure_sensitivities = launch_sensitivities



def __getattr__(name):
    """``tpk_opt.plotting``: the figures module, imported on first use (matplotlib is slow to import)."""
    if name == "plotting":
        from tpk_opt.deliverables import plotting

        return plotting
    raise AttributeError(f"module 'tpk_opt' has no attribute {name!r}")


__all__ = [
    "__version__",
    "Launcher", "simulate", "LaunchResult", "launch_sensitivities", "figure_sensitivities", "calibrate",
    "CalibrationResult", "read_series1_csv", "thesis_table1", "seed_table1", "series1", "series1_launches",
    "optimize", "ValveSetting", "build_table", "Table", "read_table", "check_table", "table_launcher",
    "design", "tradeoff", "DesignResult", "schedule", "rate_tradeoff", "ScheduleResult", "simulate_schedule",
    "ScheduledLaunch",
    "CheckReport", "valve_of", "motor_of", "montecarlo", "MonteCarloResult", "reliability", "ReliabilityResult",
    "depth_to_pressure_bar", "pressure_to_depth_m",
    "Status", "TpkError", "ConfigError", "InputError", "SolverError", "TableError",
]
