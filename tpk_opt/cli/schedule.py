"""The schedule command: a valve that moves during the launch, and what its actuator's rate buys."""
import argparse

from tpk_opt.core.errors import InputError
from tpk_opt.core.status import ScheduleStatus

from ._common import (
    EXIT_OK,
    EXIT_SOLVER,
    EXIT_VIOLATION,
    UsageError,
    emit,
    finite,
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
from .paths import Writes

_FLAGS = {"max_rate_deg_s": "--max-rate-deg-s", "rates_deg_s": "--rates", "max_overload_g": "--max-overload",
          "pressure_bar": "--pressure"}
#: Columns of the trade-off CSV (``--rates`` with ``-o``).
TRADEOFF_COLUMNS = ("rate_deg_s", "status", "peak_overload_g", "exit_speed_mps", "resim_peak_overload_g",
                    "resim_exit_speed_mps", "fixed_peak_overload_g", "bound_overload_g")


def parse_rates(args):
    """``--rates R1,R2,...`` -> list of float; a usage error names the flag."""
    try:
        return [finite(v) for v in args.rates.split(",")]
    except argparse.ArgumentTypeError:
        raise UsageError(f"{args.prog}: argument --rates: expected numbers separated by commas, got "
                         f"{args.rates!r}") from None


#: Trade-off columns that hold whatever IPOPT found (the others describe the depth).
_ALWAYS = ("status", "fixed_peak_overload_g", "bound_overload_g")


def _row(r):
    """A trade-off row: the schedule's figures only where IPOPT found a schedule."""
    return {"rate_deg_s": r.max_rate_deg_s,
            **{k: getattr(r, k) if r.solved or k in _ALWAYS else None for k in TRADEOFF_COLUMNS[1:]}}


def _text(results):
    head = results[0]
    if head.screened:  # the holdback never lets go at this depth, or over the limit: one line, whatever the rates
        return f"{head.pressure_bar:g} bar ({head.depth_m:.1f} m): {head.message}"
    lines = [f"{head.pressure_bar:g} bar ({head.depth_m:.1f} m): fixed setting {head.fixed_peak_overload_g:.3f} g, "
             f"constant-acceleration bound {head.bound_overload_g:.3f} g"]
    lines.append(f"{'rate deg/s':>10} {'peak g':>8} {'v_exit m/s':>10} {'resim g':>8}  status")
    for r in results:
        resim = "n/a" if r.resim_peak_overload_g is None else f"{r.resim_peak_overload_g:.3f}"
        peak, speed = (f"{r.peak_overload_g:8.3f}", f"{r.exit_speed_mps:10.4f}") if r.solved else ("n/a", "n/a")
        lines.append(f"{r.max_rate_deg_s:10g} {peak:>8} {speed:>10} {resim:>8}  {r.status}")
    if len(results) == 1:
        lines.append(results[0].message)
        if results[0].success:  # a schedule that failed is no schedule to copy
            lines += ["", results[0].to_csv().rstrip()]
    return "\n".join(lines)


def cmd_schedule(args):
    from tpk_opt.scheduling.valve_schedule import rate_tradeoff, schedule

    la = launcher(args)
    out = output_path(args, "-o", args.output)
    plot_directory(args)
    pressure, _ = operating_pressure(args, la)
    try:
        if args.rates is None:
            results = [schedule(la, pressure, args.max_rate_deg_s, args.max_overload)]
        else:
            results = rate_tradeoff(la, pressure, parse_rates(args), args.max_overload, progress=progress(args))
    except InputError as exc:
        raise flag_error(args, exc, _FLAGS) from None
    if all(r.solved for r in results):
        save_plots(args, lambda: plotting().schedule_figures(results))
    elif plot_directory(args) is not None:
        log(args, "schedule: no figures (no schedule was found)")
    if out is not None and args.rates is None and not results[0].success:
        log(args, f"schedule: nothing written to {out} (the schedule is {results[0].status})")
    elif out is not None:
        if args.rates is None:
            text = results[0].to_csv()
        else:
            text = ",".join(TRADEOFF_COLUMNS) + "\n" + "".join(
                ",".join("" if v is None else str(v) for v in _row(r).values()) + "\n" for r in results)
        write_output(args, out, text, "the schedule" if args.rates is None else "the trade-off")
    payload = results[0].to_dict() if args.rates is None else {"rates": [r.to_dict() for r in results]}
    emit(args, payload, _text(results))
    if any(r.status == ScheduleStatus.SOLVER_FAILED for r in results):
        return EXIT_SOLVER
    return EXIT_OK if all(r.success for r in results) else EXIT_VIOLATION


def add_parser(sub, parents):
    """The ``schedule`` subcommand."""
    p = sub.add_parser("schedule", parents=parents,
                       help="the valve angle as a trajectory over the launch, its rate limited (optimal control)")
    where = p.add_mutually_exclusive_group(required=True)
    where.add_argument("--pressure", type=finite, metavar="BAR", help="outboard absolute pressure [bar]")
    where.add_argument("--depth", type=finite, metavar="M", help="carrier depth [m]")
    rate = p.add_mutually_exclusive_group(required=True)
    rate.add_argument("--max-rate-deg-s", type=finite, metavar="R", help="the actuator's largest rate [deg/s]")
    rate.add_argument("--rates", metavar="R1,R2,...", help="a trade-off: peak overload against these rates [deg/s]")
    p.add_argument("--max-overload", type=finite, metavar="G",
                   help="a limit [g]: come as close to the target speed as it allows (default: minimise the peak)")
    p.add_argument("-o", "--output", metavar="FILE", action=Writes,
                   help="write the schedule (time_s,angle_deg,area_mm2,motor_steps) or, with --rates, the trade-off "
                        "as CSV")
    p.set_defaults(func=cmd_schedule)
    return p
