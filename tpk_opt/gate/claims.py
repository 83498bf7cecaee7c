"""A row's claims, verified by re-simulation: its stated figures and what its status asserts.

Stated figures must agree with the gate's own adaptive simulation at the row's
motor steps within the tolerances below (the table's figures come from the
RK4 design path, measured within 3e-5 m/s and 4e-4 g of the adaptive path, so
the tolerances are generous and a tampered figure is still caught).

A status is verified by what it claims (:class:`tpk_opt.core.status.Status`):

=====================  ==================================================================
``ok``                 exit speed within the status tolerance of the target (plus the
                       stated-figure tolerance)
``valve-limited``      fully open (0 steps) and short of the target
``overload-limited``   short of the target, and one step more open exceeds the limit less
                       the builder's margin (:data:`~tpk_opt.core.status.OVERLOAD_MARGIN_G`)
``closure-limited``    the most closed step that opens (or whose next step does not exit),
                       and still too fast or over the limit
``quantisation-limited`` no neighbouring safe step is closer to the target
``speed-limited``      short of the target, and no neighbouring safe step is faster
``no-exit``            the vehicle does not leave the tube, not even fully open; the row at the
                       open valve, or where that exceeds the limit less the builder's margin at
                       the most closed step that opens
``robust-limited``     short of the target, and one step more open is not safe at every
                       tolerance corner (checked with the corners)
``robust-infeasible``  judged by the corner check (over the limit at some corner)
``solver-failed``      always a violation
=====================  ==================================================================
"""
from tpk_opt.core.status import OVERLOAD_MARGIN_G, SPEED_TOLERANCE_MPS, Status

#: Stated exit speed vs re-simulation [m/s].
STATED_SPEED_TOL_MPS = 0.01
#: Stated peak (and worst-case) overload vs re-simulation [g].
STATED_OVERLOAD_TOL_G = 0.05
#: Stated peak chamber pressure vs re-simulation [bar].
STATED_PRESSURE_TOL_BAR = 0.05
#: Stated exit time vs re-simulation [s].
STATED_TIME_TOL_S = 1e-4
#: (column, re-simulation attribute, tolerance, unit) of every stated figure.
STATED = (("exit_speed_mps", "exit_speed_mps", STATED_SPEED_TOL_MPS, "m/s"),
          ("peak_overload_g", "peak_overload_g", STATED_OVERLOAD_TOL_G, "g"),
          ("peak_pressure_bar", "peak_pressure_bar", STATED_PRESSURE_TOL_BAR, "bar"),
          ("exit_time_s", "exit_time_s", STATED_TIME_TOL_S, "s"))


#: Figures a launch has only if the vehicle leaves the tube (the peaks exist either way).
EXIT_ONLY = ("exit_speed_mps", "exit_time_s")


def stated_figure_violations(row, launch):
    """Stated figures that differ from the re-simulated launch (``None``: no launch at all).

    A launch that does not leave the tube has its peaks but no exit figures.
    """
    exits = launch is not None and launch.success
    out = []
    for column, attr, tol, unit in STATED:
        stated = row.get(column)
        actual = None if launch is None or (column in EXIT_ONLY and not exits) else getattr(launch, attr)
        if stated is None and actual is None:
            continue
        if stated is None or actual is None:
            out.append(f"stated {column} = {stated!r} but the re-simulation gives {actual!r}")
        elif abs(stated - actual) > tol:
            out.append(f"stated {column} {stated:.6g} {unit} differs from the re-simulated {actual:.6g} {unit} "
                       f"(tolerance {tol:g} {unit})")
    return out


def _safe(launch, n_max):
    return launch is not None and launch.success and launch.peak_overload_g <= n_max


def status_violations(row, launch, ctx):
    """What the row's status claims and the re-simulation does not confirm (list of lines).

    Parameters
    ----------
    row : dict
        The validated row (``status`` a :class:`Status`).
    launch : LaunchResult or None
        The re-simulation at the row's steps.
    ctx : object
        ``launch_at(steps)`` (re-simulation at other steps of the same row),
        ``robust_worst(steps)`` (worst overload over the tolerance box, ``None``
        when the check is not robust), ``n_max``, ``v_t``, ``top`` (the most
        closed step that still opens).
    """
    status, steps = row["status"], row["motor_steps"]
    exits = launch is not None and launch.success
    v = launch.exit_speed_mps if exits else None
    if status == Status.SOLVER_FAILED:
        return ["status solver-failed: the table's builder could not solve this row; it is no setting to use"]
    if status == Status.NO_EXIT:
        return (["status no-exit, but the re-simulated vehicle leaves the tube"] if exits else []) + (
            _no_exit_step_violations(steps, ctx) if steps > 0 else [])
    if not exits:
        return [f"status {status}, but the re-simulated vehicle does not leave the tube"]
    miss = v - ctx.v_t
    short = [] if v < ctx.v_t else [f"status {status} claims the target is out of reach, but the exit speed "
                                    f"{v:.4f} m/s reaches {ctx.v_t:g} m/s"]
    if status == Status.OK:
        if abs(miss) > SPEED_TOLERANCE_MPS + STATED_SPEED_TOL_MPS:
            return [f"status ok, but the exit speed misses the target by {miss:+.4f} m/s "
                    f"(status tolerance {SPEED_TOLERANCE_MPS:g} m/s)"]
        return []
    if status == Status.VALVE_LIMITED:
        return short + ([] if steps == 0 else [f"status valve-limited claims the open valve, but the row is at "
                                               f"{steps} steps"])
    if status == Status.OVERLOAD_LIMITED:
        more_open = ctx.launch_at(steps - 1) if steps > 0 else None
        if steps == 0 or _safe(more_open, ctx.n_max - OVERLOAD_MARGIN_G):
            return short + [f"status overload-limited, but one step more open ({max(steps - 1, 0)} steps) is still "
                            f"under the {ctx.n_max:g} g limit"]
        return short
    if status == Status.CLOSURE_LIMITED:
        more_closed = ctx.launch_at(steps + 1) if steps < ctx.top else None
        out = [] if more_closed is None or not more_closed.success else [
            f"status closure-limited claims the most closed opening that gets the vehicle out ({ctx.top} steps, "
            f"or one whose next step does not exit), but {steps + 1} steps still exits"]
        if v <= ctx.v_t and launch.peak_overload_g <= ctx.n_max:
            out.append(f"status closure-limited, but the setting is neither too fast ({v:.4f} m/s) nor over the limit")
        return out
    if status in (Status.QUANTISATION_LIMITED, Status.SPEED_LIMITED):
        return (short if status == Status.SPEED_LIMITED else []) + _neighbour_violations(status, steps, v, ctx)
    if status == Status.ROBUST_LIMITED:
        if ctx.robust_worst is None or steps == 0:
            return short
        worst = ctx.robust_worst(steps - 1)
        if worst <= ctx.n_max - OVERLOAD_MARGIN_G:
            return short + [f"status robust-limited, but one step more open ({steps - 1} steps) is safe at every "
                            f"tolerance corner ({worst:.3f} g)"]
        return short
    return []


def _no_exit_step_violations(steps, ctx):
    """A ``no-exit`` row more closed than the open valve: it must be at the most closed step that
    opens, the open valve must not get the vehicle out either, and its peak must be over the limit
    less the builder's margin (else the row belongs at the open valve)."""
    if steps != ctx.top:
        return [f"status no-exit claims the open valve or, where that is over the limit, the most closed step "
                f"that opens ({ctx.top} steps), but the row is at {steps} steps"]
    fully_open = ctx.launch_at(0)
    if fully_open is None:
        return ["status no-exit at the most closed step claims the open valve over the limit without an exit, but "
                "the gate cannot re-simulate the open valve"]
    out = []
    if fully_open.success:
        out.append(f"status no-exit claims that not even the open valve gets the vehicle out, but at 0 steps it "
                   f"leaves the tube at {fully_open.exit_speed_mps:.4f} m/s")
    if fully_open.peak_overload_g <= ctx.n_max - OVERLOAD_MARGIN_G:
        out.append(f"status no-exit at the most closed step ({steps} steps), but the open valve is under the "
                   f"{ctx.n_max:g} g limit ({fully_open.peak_overload_g:.3f} g): the row belongs there")
    return out


def _neighbour_violations(status, steps, v, ctx):
    out = []
    for k in (steps - 1, steps + 1):
        if not 0 <= k <= ctx.top:
            continue
        other = ctx.launch_at(k)
        if not _safe(other, ctx.n_max):
            continue
        if status == Status.QUANTISATION_LIMITED:
            better = abs(other.exit_speed_mps - ctx.v_t) < abs(v - ctx.v_t) - STATED_SPEED_TOL_MPS
        else:
            better = other.exit_speed_mps > v + STATED_SPEED_TOL_MPS
        if better:
            out.append(f"status {status}, but {k} steps is safe and gives {other.exit_speed_mps:.4f} m/s "
                       f"(the row's {v:.4f} m/s)")
    return out
