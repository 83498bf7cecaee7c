"""The design command: size the launcher so that every depth of a range works."""
import math

from tpk_opt.core.errors import InputError
from tpk_opt.core.status import DesignStatus

from ._common import (
    EXIT_OK,
    EXIT_VIOLATION,
    UsageError,
    emit,
    grid_error,
    grid_of,
    launcher,
    log,
    output_path,
    progress,
    write_output,
    write_table,
)
from .paths import Writes
from .tables import table_text

#: Library parameter names -> the flags that set them.
_FLAGS = {"free": "--free", "objective": "--minimize", "bounds": "--bounds", "depths_m": "--depths",
          "pressures_bar": "--pressures"}


def parse_bounds(args):
    """``--bounds KEY=LO:HI`` (repeatable) -> ``{key: (lo, hi)}``; a usage error names the flag."""
    out = {}
    for text in args.bounds or []:
        key, sep, span = text.partition("=")
        parts = span.split(":")
        try:
            low, high = (float(v) for v in parts) if sep and len(parts) == 2 else (None, None)
        except ValueError:
            low = high = None
        if low is None or not (math.isfinite(low) and math.isfinite(high)):
            raise UsageError(f"{args.prog}: argument --bounds: expected KEY=LO:HI with two finite numbers, got "
                             f"{text!r}")
        if key in out:
            raise UsageError(f"{args.prog}: argument --bounds: {key} is bounded twice")
        out[key.strip()] = (low, high)
    return out


def scenarios_line(result):
    """What the design is claimed for: the grid's depths, each a scenario, and nothing between them."""
    depths = result.depths_m
    span = f"{min(depths):g} ... {max(depths):g} m" if len(depths) > 1 else f"{depths[0]:g} m"
    return (f"scenarios: the grid's {len(depths)} depth(s), {span}; the design is sized and judged at these "
            "depths only (nothing is claimed between them: another grid gives other scenarios"
            + (", and other depths short" if result.shortfalls else "") + ")")


def short_configuration(result):
    """The sized configuration of a ``table-short`` design as TOML, headed by comments saying what falls
    short."""
    head = ["# tpk-opt design: table-short: this configuration serves every depth of the grid on the design",
            "# path, but the lookup table at it does not meet the target everywhere:",
            f"# {result.message}",
            "# judge it with tpk-opt table and check before using it"]
    return "\n".join(head) + "\n" + result.launcher.to_toml()


def design_text(result):
    """The result as text for the terminal."""
    from tpk_opt.sizing.outcome import UNITS

    lines = [f"design: {result.status}" + ("" if result.success else f": {result.message}")]
    if result.status != DesignStatus.INFEASIBLE:
        for key in result.free:
            lines.append(f"  {key:<22} {result.base[key]:>12.6g} -> {result.design[key]:<12.6g} {UNITS[key]}"
                         f"   (bounds {result.bounds[key][0]:g} ... {result.bounds[key][1]:g})")
        obj = result.objective
        lines.append(f"objective: {obj['name']} = {obj['value']:.6g} {obj['unit']} ({obj['meaning']})")
        lines.append("binding: " + ("; ".join(b["text"] for b in result.binding) or "none"))
    lines.append(scenarios_line(result))
    for short in result.shortfalls:
        where = f"  {short['pressure_bar']:g} bar ({short['depth_m']:.1f} m): "
        lines.append(where + ("does not leave the tube" if short["best_speed_mps"] is None else
                              f"best {short['best_speed_mps']:.4f} m/s ({short['miss_mps']:+.4f} m/s), "
                              f"peak {short['peak_overload_g']:.2f} g"))
    if result.table is not None:
        lines += ["", table_text(result.table)]
    return "\n".join(lines)


def cmd_design(args):
    from tpk_opt.sizing.launcher_design import design
    from tpk_opt.tables.table import parse_range

    la = launcher(args)
    out = output_path(args, "-o", args.output)
    config_out = output_path(args, "--config-out", args.config_out)
    bounds = parse_bounds(args)
    try:
        grid = {name: parse_range(text, name) for name, text in grid_of(args, temperatures=False).items()}
        result = design(la, args.free, args.minimize, bounds=bounds, robust=args.robust, progress=progress(args),
                        **grid)
    except InputError as exc:
        raise grid_error(args, exc, _FLAGS) from None
    if result.status == DesignStatus.OPTIMAL:
        if out is not None:
            write_table(args, result.table, out)
            log(args, f"design: wrote the table at the design ({len(result.table.rows)} rows) to {out}")
        if config_out is not None:
            write_output(args, config_out, result.launcher.to_toml(), "the design's configuration", "--config-out")
    elif result.status == DesignStatus.TABLE_SHORT and result.launcher is not None:
        if config_out is not None:  # the sizing is a result; what its table misses is said in the file
            write_output(args, config_out, short_configuration(result),
                         "the sized configuration (its head says what falls short)", "--config-out")
        if out is not None:
            log(args, "design: the table at the design not written (-o): some of its rows do not meet the target "
                      "(table-short); `tpk-opt table --config` of the sized configuration builds it")
    elif out is not None or config_out is not None:
        log(args, "design: nothing written: no design within the bounds serves every depth (infeasible)")
    emit(args, result.to_dict(), design_text(result))
    return EXIT_OK if result.success else EXIT_VIOLATION


def add_parser(sub, parents):
    """The ``design`` subcommand (its arguments added when it is used: they name the sizing room's keys)."""
    p = sub.add_parser("design", parents=parents,
                       help="size the launcher so that every depth of the range reaches the target under the limit")
    p.deferred = _add_arguments
    return p


def _add_arguments(p):
    from tpk_opt.sizing.outcome import OBJECTIVES
    from tpk_opt.sizing.problem import DESIGN_KEYS

    p.add_argument("--free", action="append", required=True, choices=DESIGN_KEYS, metavar="KEY",
                   help="a launcher value the design may change (repeatable): " + ", ".join(DESIGN_KEYS))
    p.add_argument("--minimize", required=True, choices=tuple(OBJECTIVES), metavar="OBJECTIVE",
                   help="a free key (its smallest value that works), air_mass_kg (the stored air) or "
                        "peak_overload_g (the largest peak over the range)")
    grid = p.add_mutually_exclusive_group()
    grid.add_argument("--pressures", metavar="LO:HI:STEP",
                      help="outboard pressures [bar] (default: --config's [table], else 2:11:1)")
    grid.add_argument("--depths", metavar="LO:HI:STEP", help="depths [m] (default: --config's [table])")
    p.add_argument("--bounds", action="append", metavar="KEY=LO:HI",
                   help="bounds of a free key in its own unit (repeatable; default 0.1 ... 10 times the "
                        "configured value)")
    p.add_argument("--robust", action="store_true",
                   help="keep every corner of the [tolerances] box under the overload limit")
    p.add_argument("-o", "--output", metavar="FILE", action=Writes,
                   help="write the table at the design to FILE (csv or .json)")
    p.add_argument("--config-out", metavar="FILE.toml", action=Writes,
                   help="write the design's configuration (for tpk-opt check --config)")
    p.set_defaults(func=cmd_design)
    return p

