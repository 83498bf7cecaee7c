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
tpk_opt.plotting    figures (matplotlib; imported on demand)
"""
from ._version import __version__
from .calibrate import CalibrationResult, calibrate, read_series1_csv, seed_table1, thesis_table1
from .check import CheckReport, check_table
from .check_config import table_launcher
from .environment import depth_to_pressure_bar, pressure_to_depth_m
from .errors import ConfigError, InputError, SolverError, TableError, TpkError
from .launcher_design import DesignResult, design, tradeoff
from .montecarlo import MonteCarloResult, montecarlo
from .optimize import ValveSetting, optimize
from .params import Launcher
from .reliability import ReliabilityResult, reliability
from .schedule_sim import ScheduledLaunch, simulate_schedule
from .sensitivity import launch_sensitivities
from .series import series1, series1_launches
from .simulate import LaunchResult, simulate
from .status import Status
from .table import build_table
from .tablefile import Table, read_table
from .valve import motor_of, valve_of
from .valve_schedule import ScheduleResult, rate_tradeoff, schedule

#: Former name of :func:`launch_sensitivities` (kept for existing scripts).
figure_sensitivities = launch_sensitivities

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
