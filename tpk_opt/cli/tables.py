"""Commands about lookup tables and the compiled cache: table, check, cache."""
import sys

from tpk_opt.core.errors import InputError

from ._common import (
    EXIT_OK,
    EXIT_SOLVER,
    EXIT_VIOLATION,
    UsageError,
    emit,
    flag_error,
    grid_error,
    grid_of,
    launcher,
    log,
    output_path,
    plot_directory,
    plotting,
    progress,
    save_plots,
    table_and_configuration,
    violation_lines,
    write_output,
    write_table,
)

#: Library parameter names -> the flags that set them.
_FLAGS = {"depths_m": "--depths", "pressures_bar": "--pressures", "temperatures_k": "--temperatures",
          "workers": "--workers"}


def table_text(table):
    """The table as aligned text for the terminal."""
    head = (f"{'depth m':>8} {'P_out bar':>9} {'area mm2':>9} {'angle deg':>10} {'steps':>6} "
            f"{'v_exit m/s':>10} {'n_peak g':>9} {'P2max bar':>9}  status")
    lines = [head]
    for r in table.rows:
        speed = "no exit" if r["exit_speed_mps"] is None else f"{r['exit_speed_mps']:.4f}"
        peak = "n/a" if r["peak_overload_g"] is None else f"{r['peak_overload_g']:.3f}"
        p2 = "n/a" if r["peak_pressure_bar"] is None else f"{r['peak_pressure_bar']:.3f}"
        lines.append(f"{r['depth_m']:8.2f} {r['pressure_bar']:9.4g} {r['area_mm2']:9.4f} {r['angle_deg']:10.5f} "
                     f"{r['motor_steps']:6d} {speed:>10} {peak:>9} {p2:>9}  {r['status']}")
    return "\n".join(lines)


def table_summary(table):
    """One line: the rows' depth range, how many rows have each status, and where there is no safe
    setting (the carrier must not fire there)."""
    from tpk_opt.tables.table import no_safe_setting_rows, where

    counts = {}
    for r in table.rows:
        counts[str(r["status"])] = counts.get(str(r["status"]), 0) + 1
    depths = [r["depth_m"] for r in table.rows]
    unsafe = no_safe_setting_rows(table)
    return (f"depths {min(depths):.2f} ... {max(depths):.2f} m, "
            + ", ".join(f"{n} {status}" for status, n in counts.items())
            + (f"; no safe setting, do not fire, at {where(unsafe)}" if unsafe else ""))


def table_file_summary(table, path, fmt):
    """What ``table --json -o FILE`` prints: the file, its format, the rows, how many have each status, the
    depths of the rows without a safe setting and of the solver-failed rows."""
    from tpk_opt.tables.table import failed_rows, no_safe_setting_rows

    counts = {}
    for r in table.rows:
        counts[str(r["status"])] = counts.get(str(r["status"]), 0) + 1
    return {"file": str(path), "format": fmt, "rows": len(table.rows),
            "depths_m": [min(r["depth_m"] for r in table.rows), max(r["depth_m"] for r in table.rows)],
            "statuses": counts, "no_safe_setting_depths_m": [r["depth_m"] for r in no_safe_setting_rows(table)],
            "solver_failed_depths_m": [r["depth_m"] for r in failed_rows(table)]}


def _row_launches(la, table):
    """The launch of every row of a table (its figures), by the reference simulation."""
    from tpk_opt.model.simulate import simulate

    return [simulate(la, r["pressure_bar"], r["area_mm2"], **({} if r.get("air_temperature_k") is None else
                                                              {"air_temperature_k": r["air_temperature_k"]}))
            for r in table.rows]


def cmd_table(args):
    from tpk_opt.designpath.shooting import runs_compiled
    from tpk_opt.tables.table import build_table, failed_rows, parse_range

    la = launcher(args)
    out = output_path(args, "-o", args.output)
    plot_directory(args)
    fmt = "json" if args.json and out is None else args.format  # with -o, --json is stdout's (the summary)
    if out is not None and fmt is None:
        fmt = "json" if out.suffix.lower() == ".json" else "csv"
    if args.sensitivities and fmt != "json":  # refused before the work: only JSON holds them
        where = (f"-o {str(out)!r} is {fmt.upper()}" if out is not None else
                 f"--format is {fmt}" if fmt else "stdout gets the text table")
        raise UsageError(f"{args.prog}: argument --sensitivities: only the JSON form holds them, and {where} "
                         "(use -o FILE.json, --format json or --json)")
    grid = grid_of(args)  # the flags, else --config's [table], else 2:11:1 bar
    if "depths_m" not in grid and "pressures_bar" not in grid:
        grid = {"pressures_bar": "2:11:1", **grid}
    try:
        kwargs = {name: parse_range(text, name) for name, text in grid.items()}
        table = build_table(la, progress=progress(args), grid=grid, robust=args.robust, refine=not args.no_refine,
                            workers=args.workers, **kwargs)
    except InputError as exc:
        raise grid_error(args, exc, _FLAGS) from None
    if args.sensitivities:
        from tpk_opt.model.sensitivity import row_sensitivities
        for i, row in enumerate(table.rows, 1):
            row["sensitivities"] = row_sensitivities(la, row)
            log(args, f"table: sensitivities {i}/{len(table.rows)}")
    save_plots(args, lambda: plotting().table_figures(la, table, _row_launches(la, table)))
    if out is not None:
        write_table(args, table, out, fmt)
        log(args, f"table: wrote {len(table.rows)} rows to {out}")
        # the file holds the table; stdout says what it holds (with --json as JSON)
        emit(args, table_file_summary(table, out, fmt), f"{len(table.rows)} rows ({fmt}) in {out}: "
             + table_summary(table))
    elif fmt == "json":
        print(table.to_json(), end="")
    elif fmt == "csv":
        print(table.to_csv(), end="")
    else:
        print(table_text(table))
    from tpk_opt.tables.adaptive_launches import is_slow

    slow = any(is_slow(r, la.target_speed_mps) for r in table.rows)  # those ran on the fine grid
    if not (runs_compiled(la) and (not slow or runs_compiled(la, fine=True))) and not getattr(args, "warned", False):
        from tpk_opt.compiled import cache

        if cache.directory() is not None and cache.compiler() is not None:
            what = f" --depths {args.depths}" if slow and args.depths else ""
            log(args, "tpk-opt: hint: ran in CasADi's virtual machine; `tpk-opt cache build"
                      f"{what}` compiles this launcher's functions" + (" and the fine grid its slow rows run on"
                                                                       if slow else "")
                      + " (long and robust tables about 2x faster)")
    failed = failed_rows(table)
    if failed:
        print(f"tpk-opt table: {len(failed)} row(s) solver-failed (written, flagged): "
              + ", ".join(f"{r['depth_m']:.2f} m" for r in failed), file=sys.stderr)
        return EXIT_SOLVER
    return EXIT_OK


def configured_coverage(args, table, la):
    """Whether the table's rows cover ``--config``'s ``[table]`` range (its depths or pressures, as
    depths, and its temperatures): ``{"key", "value", "covered", "text"}`` of the first range they do
    not cover (else of the grid's), or ``None`` without a ``[table]`` range."""
    from tpk_opt.config.environment import pressure_to_depth_m
    from tpk_opt.config.table_section import read_table_section

    section = read_table_section(args.config) if args.config else {}
    found = None
    for key, column, unit in (("depths", "depth_m", "m"), ("pressures", "depth_m", "m"),
                              ("temperatures", "air_temperature_k", "K")):
        if key not in section:
            continue
        low, high = (float(v) for v in section[key].split(":")[:2])
        if key == "pressures":
            low, high = (float(pressure_to_depth_m(v, *la.sea)) for v in (low, high))
        values = [r[column] for r in table.rows if r.get(column) is not None]  # numbers (tablefile.TableRow)
        covered = bool(values) and min(values) <= low + 5e-4 and max(values) >= high - 5e-4
        span = f"{min(values):.4g} ... {max(values):.4g} {unit}" if values else f"no {column} (a 1-D table)"
        text = (f"the table's rows span {span}, {'covering' if covered else 'short of'} --config's [table] "
                f"{key} = {section[key]!r} ({low:.4g} ... {high:.4g} {unit})"
                + ("" if covered else ": the carrier has no setting outside the rows"))
        entry = {"key": f"table.{key}", "value": section[key], "covered": covered, "text": text}
        if found is None or not covered:
            found = entry
        if not covered:
            break
    return found


#: The widest ``check --speed-tol`` as a fraction of the target speed: a wider one passes misses by far.
MAX_SPEED_TOL_FRACTION = 0.1


def cmd_check(args):
    from tpk_opt.gate.check import check_table
    from tpk_opt.gate.record import make_record, read_digested, record_text, summary
    for flag, value in (("--max-overload", args.max_overload), ("--speed-tol", args.speed_tol)):
        if value is not None and value <= 0:
            raise UsageError(f"{args.prog}: argument {flag}: must be > 0, got {value!r}")
    if not 1 <= args.workers <= 1024:
        raise UsageError(f"{args.prog}: argument --workers: must be in [1, 1024], got {args.workers}")
    record_out = output_path(args, "--record", args.record)  # never an input (cli.paths, before any work)
    (table, la, source), table_sha256 = read_digested(args.file, lambda: table_and_configuration(args))
    cap = MAX_SPEED_TOL_FRACTION * la.target_speed_mps
    if args.speed_tol > cap:
        raise UsageError(f"{args.prog}: argument --speed-tol: {args.speed_tol:g} m/s would pass launches that miss "
                         f"the target {la.target_speed_mps:g} m/s by far; at most {cap:.3g} m/s (a tenth of it)")
    try:
        report = check_table(table, la, args.max_overload, args.speed_tol, progress=progress(args),
                             robust=args.robust, every_step=args.every_step,
                             trusted_table_config=args.trust_table_config, workers=args.workers,
                             midpoints_only=args.midpoints)
    except InputError as exc:
        raise UsageError(f"{args.prog}: {exc}") from None
    lines = violation_lines(report)
    notes = [f"note: {p.kind} at depth {p.depth_m:.2f} m ({p.motor_steps} steps): {n}" if p else f"note: {n}"
             for p, n in report.shown_notes()]
    coverage = None if args.trust_table_config else configured_coverage(args, table, la)
    if coverage is not None and not coverage["covered"]:
        notes.append(f"note: {coverage['text']}")
    verdict = "PASS" if report.passed else f"FAIL: {len(lines)} violation(s)"
    text = "\n".join(notes + lines + [
        f"check {args.file} against {source}: {len(report.points)} points ({report.judged_what()}), "
        f"limit {report.max_overload_g:g} g, target {report.target_speed_mps:g} +- {report.speed_tol_mps:g} m/s: "
        f"{verdict}"])
    if record_out is not None:  # once the check has finished, PASS or FAIL
        record = make_record(report, args.file, table_sha256, la, source)
        write_output(args, record_out, record_text(record), f"the check record ({summary(record)})", "--record")
    emit(args, {"file": str(args.file), "configuration": source, **({"configured_range": coverage} if coverage else {}),
                "record": None if record_out is None else str(record_out), **report.to_dict()}, text)
    return EXIT_OK if report.passed else EXIT_VIOLATION


#: Launches of the design path timed by ``cache build`` to say what the compiled functions save.
GAIN_LAUNCHES = 256


def _compiled_gain(la, fine):
    """``{grid: {virtual_machine_ms, compiled_ms, speedup}}``: the design path's figures of
    :data:`GAIN_LAUNCHES` launches (openings over the range, at 50 m or half the charge) timed in the
    virtual machine and compiled (best of three)."""
    import time

    import numpy as np

    from tpk_opt.config.environment import depth_to_pressure_bar
    from tpk_opt.designpath.graph import RowParameters, columns
    from tpk_opt.designpath.shooting import FINE_INTERVALS, Shooter, shooter_of

    pressure = min(float(depth_to_pressure_bar(50.0, *la.sea)), 0.5 * la.cylinder_pressure_bar)
    par = columns([RowParameters.of(la, pressure)] * GAIN_LAUNCHES)
    openings, taus = np.linspace(0.05, 1.0, GAIN_LAUNCHES), np.ones(GAIN_LAUNCHES)
    out = {}
    for grid, fine_grid in (("default", False), ("fine", True)) if fine else (("default", False),):
        n = FINE_INTERVALS if fine_grid else None
        shooters = {"virtual_machine_ms": Shooter(la.geometry, use_cache=False, **({"n_intervals": n} if n else {})),
                    "compiled_ms": shooter_of(la.geometry, fine_grid)}
        times = {}
        for name, shooter in shooters.items():
            best = float("inf")
            for _ in range(3):
                start = time.perf_counter()
                shooter.figures(openings, taus, par)
                best = min(best, time.perf_counter() - start)
            times[name] = 1e3 * best
        out[grid] = {**times, "speedup": times["virtual_machine_ms"] / times["compiled_ms"]}
    return out


def cmd_cache(args):
    from tpk_opt.compiled import cache

    if args.depths is not None and args.action != "build":
        raise UsageError(f"{args.prog}: argument --depths: only with build (the table whose rows to compile for)")
    if args.action == "build":
        from tpk_opt.designpath.shooting import compile_batch_functions
        from tpk_opt.tables.table import fine_grid_needed, parse_range

        la, fine, reason = launcher(args), False, None
        if args.depths is not None:
            try:
                deepest = max(parse_range(args.depths, "depths_m"))
            except InputError as exc:
                raise flag_error(args, exc, _FLAGS) from None
            fine, reason = fine_grid_needed(la, deepest)
            log(args, f"cache: {reason}")
        entry = compile_batch_functions(la, progress=progress(args), fine=fine)
        gain = _compiled_gain(la, fine)
        emit(args, {"entry": str(entry), "fine_grid": fine, "reason": reason, **gain},
             f"compiled into {entry}" + ("" if args.depths is not None else
                                         " (the default grid; --depths of a table builds what its slow rows "
                                         "need too)")
             + "; " + "; ".join(f"{grid} grid: {g['virtual_machine_ms']:.1f} ms in the virtual machine, "
                                f"{g['compiled_ms']:.1f} ms compiled ({g['speedup']:.1f}x)"
                                for grid, g in gain.items()) + f" for {GAIN_LAUNCHES} launches")
    elif args.action == "info":
        from tpk_opt.compiled.cache_clear import info as cache_info

        info = cache_info()
        lines = [f"directory: {info['directory'] or 'none (disabled, or no HOME)'}",
                 f"compiler:  {info['compiler'] or 'not found'}",
                 f"entries:   {len(info['entries'])}"]
        for e in info["entries"]:
            geo = ", ".join(f"{k} = {v:g}" if isinstance(v, (int, float)) else f"{k} = {v}"
                            for k, v in (e["geometry"] or {}).items())
            size = "?" if e["size_bytes"] is None else f"{e['size_bytes'] / 1e6:.1f} MB"
            lines.append(f"  {e['key']}  {e.get('kind', 'compiled'):<10}  {size}  "
                         f"{'valid' if e['valid'] else 'CORRUPT'}  {geo}")
        emit(args, info, "\n".join(lines))
    else:
        from tpk_opt.compiled.cache_clear import clear

        done = clear()
        left = done["left"]
        emit(args, {"directory": str(cache.directory()), **done},
             f"removed {len(done['removed'])} cache item(s) from {cache.directory()}"
             + (f"; left {len(left)} item(s) that are not the cache's own or belong to a running build: "
                + ", ".join(left) if left else ""))
    return EXIT_OK
