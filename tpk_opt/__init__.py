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
plotting            figures (``tpk_opt.plotting``, the module tpk_opt.deliverables.plotting; matplotlib)

Every name is imported from its owner on first use (``import tpk_opt`` costs no more than the
errors and the status vocabulary; ``from tpk_opt import calibrate`` imports the calibration room then).
"""
from tpk_opt.core.errors import ConfigError, InputError, SolverError, TableError, TpkError
from tpk_opt.core.status import Status

#: Public name -> the module that owns it (imported on first use, then kept in this module).
_LAZY = {
    **dict.fromkeys(("CalibrationResult", "calibrate", "read_series1_csv", "seed_table1", "thesis_table1"),
                    "tpk_opt.calibration.calibrate"),
    **dict.fromkeys(("series1", "series1_launches"), "tpk_opt.calibration.series"),
    **dict.fromkeys(("depth_to_pressure_bar", "pressure_to_depth_m"), "tpk_opt.config.environment"),
    "Launcher": "tpk_opt.config.params",
    **dict.fromkeys(("Table", "read_table"), "tpk_opt.config.tablefile"),
    **dict.fromkeys(("motor_of", "valve_of"), "tpk_opt.config.valve"),
    **dict.fromkeys(("CheckReport", "check_table"), "tpk_opt.gate.check"),
    "table_launcher": "tpk_opt.gate.pinned_config",
    **dict.fromkeys(("ScheduledLaunch", "simulate_schedule"), "tpk_opt.model.schedule_sim"),
    "launch_sensitivities": "tpk_opt.model.sensitivity",
    **dict.fromkeys(("LaunchResult", "simulate"), "tpk_opt.model.simulate"),
    "optimize": "tpk_opt.optimiser.optimize",
    "ValveSetting": "tpk_opt.optimiser.setting",
    "build_table": "tpk_opt.tables.table",
    **dict.fromkeys(("ScheduleResult", "rate_tradeoff", "schedule"), "tpk_opt.scheduling.valve_schedule"),
    **dict.fromkeys(("design", "tradeoff"), "tpk_opt.sizing.launcher_design"),
    "DesignResult": "tpk_opt.sizing.outcome",
    **dict.fromkeys(("MonteCarloResult", "montecarlo"), "tpk_opt.uncertainty.montecarlo"),
    **dict.fromkeys(("ReliabilityResult", "reliability"), "tpk_opt.uncertainty.reliability"),
    "__version__": "tpk_opt._version",
}
#: The rooms an eager ``import tpk_opt`` used to leave as attributes (``tpk_opt.gate`` keeps working).
_ROOMS = ("calibration", "compiled", "config", "deliverables", "designpath", "gas", "gate", "model", "optimiser",
          "scheduling", "sizing", "tables", "uncertainty", "_version")
#: Former names (kept for existing scripts) -> (owner, name there).
_ALIASES = {"figure_sensitivities": ("tpk_opt.model.sensitivity", "launch_sensitivities")}


def __getattr__(name):
    """A public name, imported from its owner on first use; ``tpk_opt.plotting``, the figures module
    (matplotlib is slow to import)."""
    import importlib

    if name == "plotting":
        return importlib.import_module("tpk_opt.deliverables.plotting")
    if name in _ROOMS:
        return importlib.import_module(f"tpk_opt.{name}")
    if name in _LAZY:
        module, attribute = _LAZY[name], name
    elif name in _ALIASES:
        module, attribute = _ALIASES[name]
    else:
        raise AttributeError(f"module 'tpk_opt' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), attribute)
    globals()[name] = value
    return value


def __dir__():
    return sorted((set(globals()) - {"_LAZY", "_ROOMS", "_ALIASES"}) | set(_LAZY) | set(_ALIASES) | set(_ROOMS))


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
