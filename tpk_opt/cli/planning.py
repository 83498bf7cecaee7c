"""``calibrate --plan``: choose the test firings that pin the fitted keys down best."""
import math

from tpk_opt.core.errors import InputError

from ._common import EXIT_OK, UsageError, emit, flag_error, log, output_path, progress, write_output
from .paths import Reads, Writes

_FLAGS = {"path": "--candidates", "candidates": "--candidates", "--plan": "--plan", "--robust": "--robust",
          "--criterion": "--criterion", "pressures_bar": "--pressures", "depths_m": "--depths",
          "charges": "--charges", "valve_steps": "--valve-steps", "data": "--data", "--fit": "--fit",
          "--bounds": "--bounds"}


def parse_std(args):
    """``--std NAME=VALUE`` (repeatable) -> ``{figure: std}``."""
    from tpk_opt.calibration.firings import MEASURABLE
    from tpk_opt.calibration.plan import check_std

    out = {}
    for text in args.std or []:
        name, _, value = text.partition("=")
        try:
            number = float(value)
        except ValueError:
            number = math.nan
        if name not in MEASURABLE or not (math.isfinite(number) and number > 0):
            raise UsageError(f"{args.prog}: argument --std: expected NAME=VALUE with NAME one of "
                             f"{', '.join(MEASURABLE)} and VALUE > 0, got {text!r}")
        out[name] = number
    try:
        check_std(out)
    except InputError as exc:
        raise flag_error(args, exc, {"std": "--std"}) from None
    return out


def parse_measure(args):
    from tpk_opt.calibration.firings import MEASURABLE

    text = args.measure if args.measure is not None else "exit_speed_mps"
    names = [n.strip() for n in text.split(",") if n.strip()]
    bad = [n for n in names if n not in MEASURABLE]
    if bad or not names:
        raise UsageError(f"{args.prog}: argument --measure: {bad[0] if bad else '(none)'!r} is not one of "
                         + ", ".join(MEASURABLE))
    return tuple(dict.fromkeys(names))


def _candidates(args, la):
    from tpk_opt.calibration.firings import read_candidates
    from tpk_opt.calibration.plan import check_candidates, grid_candidates
    from tpk_opt.tables.table import parse_range

    grid = [args.pressures, args.depths, args.charges, args.valve_steps]
    if args.candidates:
        if any(g is not None for g in grid):
            raise UsageError(f"{args.prog}: argument --candidates: not allowed with a grid "
                             "(--pressures, --depths, --charges, --valve-steps)")
        candidates = read_candidates(args.candidates, la.sea)
        check_candidates(len(candidates))  # names --candidates
        return candidates
    axes = {"--pressures": (args.pressures, "pressures_bar"), "--depths": (args.depths, "depths_m"),
            "--charges": (args.charges, "charges"), "--valve-steps": (args.valve_steps, "valve_steps")}
    values = {flag: None if text is None else parse_range(text, name) for flag, (text, name) in axes.items()}
    given = [flag for flag, v in values.items() if v is not None]
    try:  # the grid's size before any of its firings is made
        check_candidates(math.prod(len(v) for v in values.values() if v is not None) if given else 0, "grid")
    except InputError as exc:
        raise UsageError(f"{args.prog}: argument {', '.join(given)}: {str(exc)[len('grid: '):]}") from None
    return grid_candidates(la, pressures_bar=values["--pressures"], depths_m=values["--depths"],
                           charges_bar=values["--charges"], motor_steps=values["--valve-steps"])


def plan_text(result, keys):
    lines = [f"calibrate --plan: {result.status}: {result.message}", "planned firings:"]
    for f in result.firings:
        where = f"{f.depth_m:g} m" if f.depth_m is not None else f"{f.pressure_bar:g} bar"
        valve = "fully open" if f.valve is None else f"{f.valve[0]} {f.valve[1]:g}"
        extra = "".join(f", {k} {v:g}" for k, v in f.launcher_values.items())
        lines.append(f"  {f.line:>3}: {where}, valve {valve}{extra}")
    lines.append(f"{'predicted s.e.':<26} {'plan':>12} {'even spread':>12}")
    for k in keys:
        a, b = result.standard_errors[k], result.even_standard_errors[k]
        lines.append(f"  {k:<24} {'-' if a is None else f'{a:.4g}':>12} {'-' if b is None else f'{b:.4g}':>12}")
    pairs = [(i, j, f"{keys[i]} ~ {keys[j]}") for i in range(len(keys)) for j in range(i + 1, len(keys))]
    width = max([24] + [len(name) for *_, name in pairs])
    if pairs:
        lines.append(f"{'predicted correlation':<{width + 2}} {'plan':>12} {'even spread':>12}")
    for i, j, name in pairs:
        a, b = (("-" if c is None else f"{c[i][j]:+.3f}") for c in (result.correlation, result.even_correlation))
        lines.append(f"  {name:<{width}} {a:>12} {b:>12}")
    lines.append(f"{'table motor steps s.e.':<26} {'plan':>12} {'even spread':>12}")
    for a, b in zip(result.step_errors, result.even_step_errors):
        at = f"{a['depth_m']:.1f} m" if a["depth_m"] is not None else f"{a['pressure_bar']:.3g} bar"
        fmt = [("-" if e["steps_se"] is None else f"{e['steps_se']:.3g}") for e in (a, b)]
        lines.append(f"  {at:<24} {fmt[0]:>12} {fmt[1]:>12}   ({a['status']}, {a['motor_steps']} steps)")
    lines.append(f"criterion {result.criterion_name}: plan {result.criterion:.6g}, "
                 f"even spread {result.even_criterion:.6g}")
    return "\n".join(lines)


def cmd_plan(args, la, data):
    from tpk_opt.calibration.calibrate import DEFAULT_KEYS, validate_fit
    from tpk_opt.calibration.firings import firings_text
    from tpk_opt.calibration.plan import plan_firings

    from ._common import EXIT_SOLVER

    out = output_path(args, "-o", args.output)
    measure, std = parse_measure(args), parse_std(args)
    try:
        keys, _ = validate_fit(la, args.fit or DEFAULT_KEYS, {})
        candidates = _candidates(args, la)
        result = plan_firings(la, candidates, keys, args.plan, measure, std, data or (), args.criterion,
                              args.robust, progress=progress(args))
    except InputError as exc:
        raise flag_error(args, exc, _FLAGS) from None
    if not result.success:
        emit(args, result.to_dict(), plan_text(result, keys))
        log(args, f"calibrate --plan: {result.status}: the planned firings do not identify "
                  + ", ".join(k for k, v in result.standard_errors.items() if v is None)
                  + " (plan more firings, measure more figures, or widen the candidates); nothing written")
        return EXIT_SOLVER
    if out is not None:
        head = (f"Test plan (tpk-opt calibrate --plan {args.plan}): {result.message}.\n"
                "Fill in the measured cells (mean of the shots) and calibrate with --data this file.")
        write_output(args, out, firings_text(result.firings, head), "the planned firings", "-o")
    elif not args.json:
        log(args, "calibrate --plan: add -o plan.csv to write the firings as a file to fill in")
    emit(args, result.to_dict(), plan_text(result, keys))
    return EXIT_OK


def add_arguments(p):
    """The plan's flags of ``calibrate``."""
    g = p.add_argument_group("test planning (--plan N)")
    g.add_argument("--plan", type=int, metavar="N", help="choose N firings that pin the fitted keys down best")
    g.add_argument("--candidates", metavar="FILE.csv", action=Reads,
                   help="the firings that could be made (a firings file; measured cells ignored)")
    where = g.add_mutually_exclusive_group()
    where.add_argument("--pressures", metavar="LO:HI:STEP", help="candidate outboard pressures [bar] (default 2:11:1)")
    where.add_argument("--depths", metavar="LO:HI:STEP", help="candidate depths [m]")
    g.add_argument("--charges", metavar="LO:HI:STEP", help="candidate cylinder charges [bar] (default the configured)")
    g.add_argument("--valve-steps", metavar="LO:HI:STEP", help="candidate valve settings [motor steps] (default open)")
    g.add_argument("--measure", metavar="NAMES", help="what each firing measures, comma-separated "
                                                     "(default exit_speed_mps)")
    g.add_argument("--std", action="append", metavar="NAME=VALUE",
                   help="standard deviation of one measurement (default: speed 0.1 m/s, overload 1 g, pressure "
                        "0.5 bar, time 0.001 s)")
    g.add_argument("--criterion", choices=("d", "table"), default="d",
                   help="d: D-optimal for the fitted keys (default); table: least variance of the table's steps")
    g.add_argument("--robust", choices=("worst", "average"),
                   help="the criterion over the tolerance box's corners: the worst or the average")
    g.add_argument("-o", "--output", metavar="plan.csv", action=Writes,
                   help="write the planned firings as a firings file to fill in")
