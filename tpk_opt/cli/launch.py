"""Commands about launches at one operating point: simulate, series1, optimize, montecarlo."""
from tpk_opt.core.errors import InputError

from ._common import (
    EXIT_OK,
    UsageError,
    emit,
    flag_error,
    launcher,
    log,
    operating_pressure,
    output_path,
    plot_directory,
    plotting,
    progress,
    save_plots,
    write_output,
)

#: Largest Monte Carlo sample count accepted on the command line.
MAX_SAMPLES = 10_000_000


def cmd_simulate(args):
    from tpk_opt.model.simulate import simulate

    la = launcher(args)
    plot_directory(args)
    pressure, depth = operating_pressure(args, la)
    area = args.area_mm2
    if args.angle_deg is not None:
        valve = la.valve
        if not 0 <= args.angle_deg < valve.closing_angle_deg:
            raise UsageError(f"{args.prog}: argument --angle-deg: must be in [0, {valve.closing_angle_deg}) "
                             f"(0 = fully open, {valve.closing_angle_deg} = closed), got {args.angle_deg!r}")
        area = float(la.area_at_angle_mm2(args.angle_deg))
    result = simulate(la, pressure, area)
    payload = {"depth_m": depth, **result.to_dict(), "peak_time_s": result.peak_time_s,
               "message": result.message}
    if args.angle_deg is not None:
        payload["angle_deg"] = args.angle_deg
    save_plots(args, lambda: plotting().launch_figures(la, [result]))
    if result.success:
        text = (f"P_out = {pressure:.4g} bar (depth {depth:.4g} m), valve area {result.area_mm2:.4g} mm2\n"
                f"  exit speed      {result.exit_speed_mps:10.4f} m/s\n"
                f"  exit time       {result.exit_time_s:10.6f} s\n"
                f"  peak overload   {result.peak_overload_g:10.4f} g   (at {result.peak_time_s:.6f} s)\n"
                f"  peak chamber P  {result.peak_pressure_bar:10.4f} bar")
    else:
        text = f"P_out = {pressure:.4g} bar, valve area {result.area_mm2:.4g} mm2: no exit: {result.message}"
    emit(args, payload, text)
    return EXIT_OK


def cmd_series1(args):
    from tpk_opt.calibration.calibrate import thesis_table1
    from tpk_opt.calibration.series import series1, series1_launches

    la = launcher(args)
    plot_directory(args)
    launches = series1_launches(la, progress=progress(args))
    rows = series1(la, launches=launches)
    save_plots(args, lambda: plotting().series1_figures(la, launches, rows, thesis_table1()))
    lines = [f"{'P_out bar':>9} {'v_exit m/s':>11} {'thesis':>7} {'n_peak g':>9} {'thesis':>6} {'P2max bar':>9}"]
    for r in rows:
        v = "no exit" if r["exit_speed_mps"] is None else f"{r['exit_speed_mps']:.3f}"
        ref_v = "" if r["thesis_exit_speed_mps"] is None else f"{r['thesis_exit_speed_mps']:.2f}"
        ref_n = "" if r["thesis_peak_overload_g"] is None else f"{r['thesis_peak_overload_g']:.1f}"
        lines.append(f"{r['pressure_bar']:9.3g} {v:>11} {ref_v:>7} {r['peak_overload_g']:9.2f} "
                     f"{ref_n:>6} {r['peak_pressure_bar']:9.2f}")
    emit(args, {"rows": rows}, "\n".join(lines))
    return EXIT_OK


def cmd_optimize(args):
    from tpk_opt.optimiser.optimize import optimize
    from tpk_opt.optimiser.setting import status_message
    from tpk_opt.tables.rows import quantise

    la = launcher(args)
    pressure, depth = operating_pressure(args, la)
    setting = optimize(la, pressure)
    row = quantise(la, setting)
    message = setting.message
    if row["status"] != setting.status:  # the whole steps settled it otherwise: say what the row's status means
        said = status_message(row["status"], row["exit_speed_mps"], row["peak_overload_g"], setting.target_speed_mps,
                              setting.max_overload_g)
        message = f"{said} at {row['motor_steps']} steps (the continuous optimum: {setting.status}, {setting.message})"
    if row["exit_speed_mps"] is None:
        emit(args, {"depth_m": depth, **row, "message": message, "ipopt_status": setting.ipopt_status,
                    "ipopt_iterations": setting.iterations}, f"P_out = {pressure:.4g} bar "
             f"(depth {depth:.4g} m): {row['status']}: {message}")
        return EXIT_OK
    payload = {"depth_m": depth, **row, "message": message, "ipopt_status": setting.ipopt_status,
               "ipopt_iterations": setting.iterations, "target_speed_mps": setting.target_speed_mps,
               "max_overload_g": setting.max_overload_g}
    if args.json:
        from tpk_opt.model.sensitivity import row_sensitivities
        payload["sensitivities"] = row_sensitivities(la, row)
    text = (f"P_out = {pressure:.4g} bar (depth {depth:.4g} m): {row['status']} ({message})\n"
            f"  optimal area    {row['optimal_area_mm2']:10.4f} mm2 (IPOPT: {setting.ipopt_status}, "
            f"{setting.iterations} iterations)\n"
            f"  motor steps     {row['motor_steps']:10d}     -> angle {row['angle_deg']:.5f} deg, "
            f"area {row['area_mm2']:.4f} mm2\n"
            f"  exit speed      {row['exit_speed_mps']:10.4f} m/s (target {setting.target_speed_mps})\n"
            f"  peak overload   {row['peak_overload_g']:10.4f} g   (limit {setting.max_overload_g})\n"
            f"  peak chamber P  {row['peak_pressure_bar']:10.4f} bar")
    emit(args, payload, text)
    return EXIT_OK


def _fmt(value, spec):
    return "n/a" if value is None else format(value, spec)


def _setting_steps(args, la, pressure):
    """``--motor-steps``, checked, or the (robust with ``--robust``) optimum's steps at the pressure."""
    from tpk_opt.optimiser.optimize import optimize
    from tpk_opt.tables.robust import robust_rows
    from tpk_opt.tables.rows import quantise

    steps, top = args.motor_steps, la.max_motor_steps
    if steps is not None and not 0 <= steps < top:
        raise UsageError(f"{args.prog}: argument --motor-steps: must be in [0, {top}), got {steps}")
    if steps is None:
        setting = optimize(la, pressure, resimulate=False)
        row = quantise(la, setting)
        if getattr(args, "robust", False):
            row = robust_rows(la, [setting], [row])[0]
        steps = row["motor_steps"]
    return steps


def cmd_montecarlo(args):
    from tpk_opt.core.workers import process_pool
    from tpk_opt.uncertainty.montecarlo import montecarlo, samples_csv

    if not 1 <= args.samples <= MAX_SAMPLES:
        raise UsageError(f"{args.prog}: argument --samples: must be in [1, {MAX_SAMPLES}], got {args.samples}")
    if args.seed < 0:
        raise UsageError(f"{args.prog}: argument --seed: must be >= 0, got {args.seed}")
    if args.workers is not None and not 1 <= args.workers <= 1024:
        raise UsageError(f"{args.prog}: argument --workers: must be in [1, 1024], got {args.workers}")
    samples_out = output_path(args, "--samples-out", args.samples_out)
    plot_directory(args)
    la = launcher(args)
    pressure, depth = operating_pressure(args, la)
    steps = _setting_steps(args, la, pressure)
    log(args, f"montecarlo: {args.samples} launches at {steps} steps ({args.method})")
    with process_pool(args.workers) as pool:  # SIGINT/SIGTERM end its workers too
        res = montecarlo(la, pressure, steps, args.samples, args.seed, executor=pool, method=args.method,
                         progress=progress(args))
    if samples_out is not None:
        write_output(args, samples_out, samples_csv(res), f"{res.samples} samples", "--samples-out")
    text = "\n".join([_over_limit_line(res),
                      f"P_out = {pressure:.4g} bar (depth {depth:.4g} m), {steps} steps, {res.samples} launches "
                      f"(random seed {res.seed}, {res.method})",
                      f"  exit speed      {_fmt(res.speed_mean_mps, '.3f')} +- {_fmt(res.speed_std_mps, '.3f')} m/s "
                      f"(mean to +- {_fmt(res.speed_mean_standard_error_mps, '.1e')}; "
                      f"min {_fmt(res.speed_min_mps, '.3f')}, max {_fmt(res.speed_max_mps, '.3f')})",
                      f"  peak overload   mean {res.overload_mean_g:.3f} g, max {res.overload_max_g:.3f} g",
                      f"  no exit         {res.fraction_no_exit:.2%} of the launches"]
                     + ([f"  {res.adaptive_fallbacks} launch(es) the design path could not settle were simulated "
                         "adaptively"] if res.adaptive_fallbacks else []))
    emit(args, {"depth_m": depth, **res.to_dict()}, text)
    save_plots(args, lambda: plotting().montecarlo_figures(res, depth))
    return EXIT_OK


def _over_limit_line(res):
    """The first line of ``montecarlo``'s text: the share of the launches over the limit, a safety figure
    (with the count and the 95 % interval)."""
    low, high = (f"{100 * f:.3g} %" for f in res.fraction_over_limit_ci95)
    over, limit = round(res.fraction_over_limit * res.samples), f"over the {res.max_overload_g:g} g limit"
    if not over:
        return f"{limit}: none of the {res.samples} launches (95 % interval {low} ... {high})"
    return (f"{limit}: {100 * res.fraction_over_limit:.3g} % of the launches ({over} of {res.samples}; 95 % interval "
            f"{low} ... {high})")


def cmd_reliability(args):
    from tpk_opt.config.tolerances import distributions
    from tpk_opt.uncertainty.reliability import check_arguments, reliability

    flags = {"samples": "--samples", "seed": "--seed", "min_speed_mps": "--min-speed", "launcher": "--config"}
    la = launcher(args)
    pressure, depth = operating_pressure(args, la)
    try:
        check_arguments(la, args.samples, args.seed, args.min_speed)  # before any work
        steps = _setting_steps(args, la, pressure)
        log(args, f"reliability: FORM and importance sampling at {steps} steps")
        res = reliability(la, pressure, steps, samples=args.samples, seed=args.seed, min_speed_mps=args.min_speed)
    except InputError as exc:
        raise flag_error(args, exc, flags) from None
    if not res.exits:  # a result: such a setting is never fired
        emit(args, {"depth_m": depth, **res.to_dict()},
             f"P_out = {pressure:.4g} bar (depth {depth:.4g} m), {steps} steps: {res.message}")
        return EXIT_OK
    laws = distributions(la)
    lines = [f"P_out = {pressure:.4g} bar (depth {depth:.4g} m), {steps} steps; uncertain: "
             + ", ".join(f"{v} ({'normal, std' if laws[v][0] == 'normal' else 'uniform +-'} {laws[v][2]:g})"
                         for v in res.variables)]
    for e in (res.over_limit, res.below_speed):
        if e is None:
            continue
        what = f"peak over {e.threshold:g} g" if e.event == "over_limit" else f"exit speed below {e.threshold:g} m/s"
        if e.design_point is None:
            lines.append(f"  {what}: {e.probability:g} (no design point: the event is "
                         + ("out of reach within the tolerance box)" if e.probability == 0 else "certain over it)"))
            continue
        lines.append(f"  {what}: {e.probability:.4%} +- {e.probability_standard_error:.4%} (importance sampling, "
                     f"{res.samples} per step error); FORM beta {e.beta:.4f}, {e.probability_form:.4%}")
        lines.append("    design point: " + ", ".join(f"{k} = {v:.6g}" for k, v in e.design_point.items()))
    emit(args, {"depth_m": depth, **res.to_dict()}, "\n".join(lines))
    return EXIT_OK
