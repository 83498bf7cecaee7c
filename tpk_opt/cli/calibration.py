"""The calibrate command: fit the model to test firings, with the fit's uncertainty."""
from tpk_opt.core.errors import InputError

from . import planning
from ._common import (
    EXIT_OK,
    EXIT_SOLVER,
    EXIT_VIOLATION,
    UsageError,
    emit,
    flag_error,
    launcher,
    log,
    output_path,
    plot_directory,
    plotting,
    progress,
    save_plots,
    write_output,
)
from .paths import Reads, Writes
from .sizing import parse_bounds

_FLAGS = {"path": "--data", "data": "--data", "--fit": "--fit", "--bounds": "--bounds", "--compare": "--compare",
          "--uncertainty-out": "--uncertainty-out", "--noise": "--noise"}


def calibration_text(result):
    """The fit as text: each key with its standard error and interval and where the interval comes
    from, then the fit's quality."""
    from tpk_opt.calibration.assessment import p_text

    lines = [f"calibrate: {result.status}: {result.message}"]
    for key, value in result.fitted.items():
        se, ci, how = result.standard_errors[key], result.ci95[key], result.ci95_method[key]
        line = f"  {key:<26} = {value:<12.6g}"
        if se is not None:
            line += f" s.e. {se:<10.3g} 95 % [{ci[0]:.6g}, {ci[1]:.6g}] ({how})"
        elif key in result.binding:
            line += " at a bound of the search"
        lines.append(line)
        source = result.interval_source.get(key)
        if source:
            lines.append(f"      interval from {source['text']}")
    if result.identified is not None:
        ident = result.identified
        line = f"  identified: {ident['combination']} = {ident['value']:.6g}"
        if ident["ci95"] is not None:
            line += (f" s.e. {ident['standard_error']:.3g} 95 % [{ident['ci95'][0]:.6g}, {ident['ci95'][1]:.6g}] "
                     f"({ident['dof']} degrees of freedom)")
        lines.append(line)
    if result.correlation is not None and len(result.fitted) > 1:
        keys = list(result.fitted)
        pairs = [f"{keys[i]}/{keys[j]} {result.correlation[i][j]:+.3f}"
                 for i in range(len(keys)) for j in range(i + 1, len(keys))]
        lines.append("  correlation: " + ", ".join(pairs))
    weights = {"std": "the stated deviations", "floor": "the noise floors",
               "mixed": "the stated deviations and the noise floors"}
    floored = {k[:-len("_std_from")] for r in result.rows for k, v in r.items() if k.endswith("_std_from")
               and v == "floor"}
    floors = ", ".join(f"{k} {v}" for k, v in result.noise.items() if k in floored)
    p = "" if result.p_value is None else f", {p_text(result.p_value)}"
    lines.append(f"chi2 = {result.chi2:.6g} over {result.dof} degrees of freedom{p} "
                 f"(residuals in standard errors of {weights[result.weights]}" + (f": {floors})" if floors else ")"))
    if result.rms_rel_err is None:  # no firing's figures to compare (e.g. none exits at the fit)
        lines.append("rms relative error: none (no measured figure of an exiting launch to compare)")
    else:
        lines.append(f"rms relative error = {result.rms_rel_err:.4%}, worst {result.max_rel_err:.4%}")
    if "air_temperature_k" not in result.fitted and not any("air_temperature_k" in r for r in result.rows):
        lines.append(f"air_temperature_k = {result.air_temperature_k:.6g} (fixed: the firings do not give it)")
    lines += [f"note: {n}" for n in result.notes]
    return "\n".join(lines)


def comparison_text(fits):
    lines = [f"{'variant':<14} {'keys':>4} {'chi2':>12} {'dof':>4} {'AIC':>10} {'BIC':>10} {'LOO rms':>9}  status"]
    for f in fits:
        loo = "-" if f.loo_rms is None else f"{f.loo_rms:.4g}"
        lines.append(f"{f.name:<14} {len(f.keys):>4} {f.chi2:>12.6g} {f.dof:>4} {f.aic:>10.4g} {f.bic:>10.4g} "
                     f"{loo:>9}  {f.status}")
    return "\n".join(lines)


def cmd_calibrate(args):
    from tpk_opt.calibration.calibrate import calibrate, table1_firings
    from tpk_opt.calibration.firings import read_firings
    from tpk_opt.calibration.noise import parse_noise, prepare
    from tpk_opt.calibration.status import VERDICTS  # converged, not to be trusted: exit 1 (a failed fit 3)

    _check_flags(args)
    la = launcher(args)
    config_out = output_path(args, "--config-out", args.config_out)
    box_out = output_path(args, "--uncertainty-out", args.uncertainty_out)
    plot_directory(args)
    bounds = parse_bounds(args)
    if args.plan is not None:
        try:
            data = prepare(read_firings(args.data, la.sea), args.noise)[0] if args.data else None
        except InputError as exc:
            raise flag_error(args, exc, _FLAGS) from None
        return planning.cmd_plan(args, la, data)
    try:
        noise = parse_noise(args.noise)
        firings = read_firings(args.data, la.sea) if args.data else table1_firings()
        if args.compare is not None:
            return _compare(args, la, firings, bounds, noise)
        result = calibrate(la, firings, args.fit, bounds, progress=progress(args), noise=noise)
    except InputError as exc:
        raise flag_error(args, exc, _FLAGS) from None
    source = args.data or "the thesis's Table 1"
    if result.success:
        _write_configurations(args, result, source, config_out, box_out)
    elif config_out or box_out:
        log(args, "calibrate: no configuration written (the fit "
            + ("is not to be trusted)" if result.status in VERDICTS else "failed)"))
    save_plots(args, lambda: plotting().calibration_figures(result.rows))
    emit(args, result.to_dict(), calibration_text(result))
    if not result.success:
        log(args, f"calibrate: {result.status}: {result.message}")
        return EXIT_VIOLATION if result.status in VERDICTS else EXIT_SOLVER
    return EXIT_OK


#: Flags of the plan, the fit's outputs and --compare: which go together (dest -> flag).
_PLAN_ONLY = {"candidates": "--candidates", "pressures": "--pressures", "depths": "--depths", "charges": "--charges",
              "valve_steps": "--valve-steps", "measure": "--measure", "std": "--std", "robust": "--robust",
              "output": "-o"}
_FIT_ONLY = {"config_out": "--config-out", "uncertainty_out": "--uncertainty-out", "plot": "--plot"}


def _check_flags(args):
    """Flags that would be ignored are refused: a usage error naming them."""
    given = {dest: flag for dest, flag in {**_PLAN_ONLY, **_FIT_ONLY, "compare": "--compare", "bounds": "--bounds",
                                           "noise": "--noise"}.items() if getattr(args, dest, None) is not None}
    if args.criterion != "d":
        given["criterion"] = "--criterion"
    if args.plan is not None:
        extra = [flag for dest, flag in given.items() if dest not in _PLAN_ONLY and dest not in ("criterion", "noise")]
        if "noise" in given and not args.data:
            raise UsageError(f"{args.prog}: argument --noise: with --plan only for the firings already made (--data)")
        if extra:
            raise UsageError(f"{args.prog}: argument {extra[0]}: not allowed with --plan")
        return
    extra = [flag for dest, flag in given.items() if dest in _PLAN_ONLY or dest == "criterion"]
    if extra:
        raise UsageError(f"{args.prog}: argument {extra[0]}: only with --plan")
    if args.compare is not None:
        extra = [flag for dest, flag in given.items() if dest in _FIT_ONLY]
        if extra:
            raise UsageError(f"{args.prog}: argument {extra[0]}: not allowed with --compare (it writes nothing)")


def _write_configurations(args, result, source, config_out, box_out):
    from tpk_opt.calibration.supported_box import configuration_text, supported_configuration

    if box_out is not None:  # checked first: a refusal writes neither file
        try:
            supported, notes = supported_configuration(result)
        except InputError as exc:
            raise flag_error(args, exc, _FLAGS) from None
    if config_out is not None:
        write_output(args, config_out, configuration_text(result.launcher, [], source),
                     "the fitted configuration", "--config-out")
    if box_out is not None:
        write_output(args, box_out, configuration_text(supported, notes, source),
                     "the fitted configuration with the tolerances it supports", "--uncertainty-out")


def _compare(args, la, firings, bounds, noise):
    from tpk_opt.calibration.calibrate import DEFAULT_KEYS
    from tpk_opt.calibration.compare import compare, parse_variants
    from tpk_opt.calibration.status import VERDICTS, FitStatus

    fits = compare(la, firings, args.fit or DEFAULT_KEYS, parse_variants(args.compare), bounds, progress(args),
                   noise=noise)
    emit(args, {"variants": [f.to_dict() for f in fits]}, comparison_text(fits))
    # a misfit or a key at a bound is the variant's verdict (what the comparison is for), not a failure
    failed = [f"{f.name} ({f.status})" for f in fits if f.status not in (FitStatus.OK, *VERDICTS)]
    if failed:
        log(args, "calibrate --compare: not every variant fitted: " + ", ".join(failed))
        return EXIT_SOLVER
    return EXIT_OK


def add_parser(sub, parents):
    """The ``calibrate`` subcommand (its arguments added when it is used: they name the calibration
    room's keys)."""
    p = sub.add_parser("calibrate", parents=parents,
                       help="fit launcher values to test firings (default: A_max and L to the thesis's Table 1)")
    p.deferred = _add_arguments
    return p


def _add_arguments(p):
    from tpk_opt.calibration.calibrate import FITTABLE

    p.add_argument("--data", metavar="FIRINGS.csv", action=Reads,
                   help="the firings: pressure_bar or depth_m, optional [launcher] keys and valve setting per firing, "
                        "measured exit_speed_mps/peak_overload_g/peak_pressure_bar/exit_time_s with optional "
                        "<name>_std and shots, exited (default: the thesis's Table 1)")
    p.add_argument("--fit", action="append", metavar="KEY",
                   help="a key to fit (repeatable; default valve_area_max_mm2 and stroke_m): " + ", ".join(FITTABLE))
    p.add_argument("--bounds", action="append", metavar="KEY=LO:HI",
                   help="search bounds of a fitted key in its unit (default a factor 3 either side of the "
                        "configured value)")
    p.add_argument("--noise", action="append", metavar="NAME=VALUE",
                   help="the deviation of one shot of a figure measured without its _std column: a percentage of "
                        "the measurement (exit_speed_mps=2%%) or a value in its unit (exit_time_s=0.002); repeatable "
                        "(default 1%% for exit_speed_mps, peak_overload_g and peak_pressure_bar, 2%% for exit_time_s)")
    p.add_argument("--compare", metavar="VARIANTS",
                   help="fit each model variant (comma-separated: ideal, real-air, friction, opening-time, "
                        "holdback) and print chi2, AIC, BIC and the leave-one-out error")
    p.add_argument("--config-out", metavar="F.toml", action=Writes, help="write the fitted configuration")
    p.add_argument("--uncertainty-out", metavar="F.toml", action=Writes,
                   help="write the fitted configuration with the [tolerances]/[uncertainty] the fit supports")
    planning.add_arguments(p)
    p.set_defaults(func=cmd_calibrate)
    return p
