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
``quantisation-limited`` no neighbouring safe step is closer to the target, and no safe step
                       count meets the target (the gate's search)
``speed-limited``      short of the target, no neighbouring safe step is faster, and no safe
                       step count meets the target (the gate's search)
``no-exit``            the vehicle does not leave the tube, not even fully open; the row at the
                       open valve, or where that exceeds the limit less the builder's margin at
                       the most closed step that opens
``robust-limited``     short of the target, and one step more open is not safe at every
                       tolerance corner (checked with the corners)
``robust-infeasible``  no step count is safe at every tolerance corner (the gate's search with
                       the tolerance box), besides the corner check of the point
``no-safe-setting``    at the most closed step that opens; there over the limit or no exit, and
                       no step count gets the vehicle out under the limit (the gate's search)
``solver-failed``      always a violation
=====================  ==================================================================
"""
from tpk_opt.core.status import OVERLOAD_MARGIN_G, SPEED_TOLERANCE_MPS, Status
from tpk_opt.gate.search import INITIAL_SAMPLES, best_safe_setting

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


#: A safe step count meets the target, against a status that says none does, where the gate's launch
#: misses it by less than the status tolerance less this [m/s] (the design path is within 3e-5 m/s of
#: the gate's launch: a row at the tolerance's edge is not failed by the two paths' last digits).
TARGET_MET_SLACK_MPS = 1e-4

#: Figures a launch has only if the vehicle leaves the tube (the peaks exist either way).
EXIT_ONLY = ("exit_speed_mps", "exit_time_s")


def figure_text(value, unit):
    """A stated or re-simulated figure in a message: six significant digits and its unit, or ``none``."""
    return "none" if value is None else f"{value:.6g} {unit}"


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
            out.append(f"stated {column} = {figure_text(stated, unit)} but the re-simulation gives "
                       f"{figure_text(actual, unit)}")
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
    if status == Status.NO_SAFE_SETTING:
        return _no_safe_setting_violations(steps, launch, exits, ctx)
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
        return (short if status == Status.SPEED_LIMITED else []) + (
            _neighbour_violations(status, steps, v, ctx) or _target_met_violations(status, steps, ctx))
    if status == Status.ROBUST_LIMITED:
        if ctx.robust_worst is None or steps == 0:
            return short
        worst = ctx.robust_worst(steps - 1)
        if worst <= ctx.n_max - OVERLOAD_MARGIN_G:
            return short + [f"status robust-limited, but one step more open ({steps - 1} steps) is safe at every "
                            f"tolerance corner ({worst:.3f} g)"]
        return short
    if status == Status.ROBUST_INFEASIBLE:
        return _robust_infeasible_violations(steps, ctx)
    return []


def _search(ctx, beat_mps, steps, nominal=False, margin_g=0.0):
    """The gate's search at the row's point (:func:`tpk_opt.gate.search.best_safe_setting`), over the
    tolerance box where the check is robust unless ``nominal``, with "safe" meaning ``margin_g`` under
    the limit."""
    sim = ctx.sim
    if (nominal and sim.robust) or margin_g:
        sim = _View(sim, robust=sim.robust and not nominal, n_max=sim.n_max - margin_g)
    return best_safe_setting(sim, ctx.spec.pressure, ctx.spec.temp, beat_mps, (steps,))


def _searched_claim(ctx, status, what, beat_mps, steps, **search):
    """``(best, lines)``: the search of a status whose claim is that no step count of some kind exists
    (:func:`_search`), and the violation if the search could not bound ``what`` within its launches."""
    best = _search(ctx, beat_mps, steps, **search)
    lines = [f"status {status}, but the gate could not bound {what} here within {best.evaluations} launches"] \
        if best.exhausted else []
    return best, lines


class _View:
    """A resimulator's launches (its memo shared) judged otherwise: at the nominal launcher alone
    (``robust`` False) or against another limit (``n_max``)."""

    def __init__(self, sim, robust, n_max):
        self._sim, self.robust, self.n_max = sim, robust, n_max

    def __getattr__(self, name):
        return getattr(self._sim, name)


def _no_safe_setting_violations(steps, launch, exits, ctx):
    """A ``no-safe-setting`` row: at the most closed step that opens, there over the limit or no exit, and
    no step count exits under the limit at the nominal launcher: the gate's search for any safe setting
    slower than twice the target (a step count that does not exit rules nothing out there), and every
    step count of the search's first samples, whatever its speed."""
    out = []
    if ctx.top != steps:
        out.append(f"status no-safe-setting is written at the most closed step that opens ({ctx.top} steps), but "
                   f"the row is at {steps} steps")
    if exits and launch.peak_overload_g <= ctx.n_max:
        out.append(f"status no-safe-setting, but the row's own {steps} steps get the vehicle out under the "
                   f"{ctx.n_max:g} g limit ({launch.exit_speed_mps:.4f} m/s at {launch.peak_overload_g:.3f} g)")
    best, found = _searched_claim(ctx, Status.NO_SAFE_SETTING, "the safe settings", ctx.v_t, steps, nominal=True)
    out += found
    if best.steps is not None:
        out.append(f"status no-safe-setting, but the gate's search finds a safe setting here: {best.describe()}")
        return out
    for k in sorted({round(i * ctx.top / (INITIAL_SAMPLES - 1)) for i in range(INITIAL_SAMPLES)}):
        other = ctx.launch_at(k)
        if _safe(other, ctx.n_max):
            out.append(f"status no-safe-setting, but {k} steps gets the vehicle out under the {ctx.n_max:g} g "
                       f"limit ({other.exit_speed_mps:.4f} m/s at {other.peak_overload_g:.3f} g)")
            break
    return out


def _robust_infeasible_violations(steps, ctx):
    """A ``robust-infeasible`` row: no step count is safe at every tolerance corner (the gate's search
    with the tolerance box, for any such setting slower than twice the target)."""
    if ctx.robust_worst is None:  # a robust status: the check is robust (tpk_opt.gate.check.claims_robustness)
        return ["status robust-infeasible, but the check does not simulate the tolerance box"]
    best, exhausted = _searched_claim(ctx, Status.ROBUST_INFEASIBLE, "the robust settings", ctx.v_t, steps)
    if exhausted or best.steps is None:
        return exhausted
    return [f"status robust-infeasible claims that no setting is safe at every tolerance corner, but "
            f"{best.steps} steps is ({best.exit_speed_mps:.4f} m/s nominally, worst corner "
            f"{ctx.robust_worst(best.steps):.3f} g)"]


def _target_met_violations(status, steps, ctx):
    """A status that says no whole step count meets the target (``quantisation-limited``,
    ``speed-limited``): the gate's search must find no safe step count within the status tolerance of
    it (less :data:`TARGET_MET_SLACK_MPS`). The neighbours alone do not say: one step can be worth far
    less than the tolerance the gate allows a point (0.0066 m/s on the default motor against 0.1). A step
    count that meets the target within the builder's margin under the limit
    (:data:`~tpk_opt.core.status.OVERLOAD_MARGIN_G`) does not count: the builder's claim is made with it
    (a row of the default 2-D table: 1 step meets the target at 69.996 g)."""
    best, exhausted = _searched_claim(ctx, status, "the settings that meet the target",
                                      SPEED_TOLERANCE_MPS - TARGET_MET_SLACK_MPS, steps, margin_g=OVERLOAD_MARGIN_G)
    if exhausted or best.steps is None:
        return exhausted
    return [f"status {status} claims that no whole step count meets the target, but {best.describe()} does "
            f"(status tolerance {SPEED_TOLERANCE_MPS:g} m/s)"]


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
