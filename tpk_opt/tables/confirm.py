"""The builder's adaptive confirmation of the rows the design path may get wrong.

The design path's fixed grid of RK4 steps (:mod:`tpk_opt.designpath.discretisation`) is accurate
where the vehicle reaches the target speed; the slow rows that miss it are scanned on a grid twice as
fine (:func:`tpk_opt.tables.rows.evaluate`, ``fine``). A slow launch far below the target (a
deep row, where the vehicle nearly comes to rest before the muzzle and the outcome turns on whether
its speed touches zero) can still be off by more than a stated figure may be, and even wrong on
whether the vehicle leaves the tube: at 450 m the default launcher's open valve exits at 0.86 m/s
on the default grid, while the adaptive launch stops at 0.895 m of its 1.029 m stroke.

:func:`confirm_rows` simulates every slow row (:func:`is_slow`) that misses the target adaptively
(:func:`tpk_opt.model.simulate.simulate`, the launch ``tpk-opt check`` re-simulates), at its own
step count. A row whose figures agree within half the gate's stated-figure tolerances keeps them.
A row that disagrees only in its figures (both launches exit, the adaptive one under the limit,
or over it at a ``closure-limited`` row, which is over it anyway) states the adaptive figures: its
step count was chosen on the fine grid. Any other row (the two
disagree on the exit, or the adaptive launch is over the limit) is set again from a bounded number of
adaptive launches (the fine grid's :data:`VERIFIED` best step counts and :data:`PROBES` spread over
the range), and states its adaptive figures; so is a row the design path could not solve at all (its
NLP failed: the 324 mm tube held by a 120 kN latch at 260 m, whose launches stall on the fixed grid).
A row whose own adaptive launch the integrator cannot follow is ``solver-failed``: nothing the gate
could re-simulate is stated.
"""
import math

from tpk_opt.core.status import Status, safe_limit_g
from tpk_opt.tables.adaptive_launches import (
    AGREE,
    AdaptiveLaunches,
    agrees,
    is_slow,
    is_throttled,
    row_parameters_of,
)
from tpk_opt.tables.step_scan import miss_mps, status_of

#: The fine grid's best safe step counts a row set again launches adaptively (adaptive launches cost
#: 10-600 ms each, the design path's batch microseconds: a bounded number of them, not a scan).
VERIFIED = 5
#: Step counts spread evenly over the range launched adaptively too where a row is set again.
PROBES = 17
def needs_confirmation(launcher, setting, row):
    """Whether the builder confirms a row adaptively: a slow row that misses the target
    (:func:`is_slow`), a throttled one (:func:`is_throttled`), and one whose status is a claim about
    its neighbouring step counts (:data:`NEIGHBOUR_CLAIMS` and ``closure-limited``: a fuzzed row's
    neighbour was 0.24 m/s faster in the adaptive launch than the design path said, another's next
    more closed step exits), and one the design path could not solve (``solver-failed``)."""
    return row["status"] in NEIGHBOUR_CLAIMS + (Status.CLOSURE_LIMITED, Status.SOLVER_FAILED) or (
        row["status"] in CONFIRMED and is_slow(row, setting.target_speed_mps)) or is_throttled(launcher, setting, row)


#: Statuses confirmed (of slow rows): every row that does not meet the target (an ``ok`` row's launch is the fast
#: one the grid resolves; a ``solver-failed`` row has no figures).
CONFIRMED = (Status.VALVE_LIMITED, Status.SPEED_LIMITED, Status.OVERLOAD_LIMITED, Status.CLOSURE_LIMITED,
             Status.NO_EXIT)


def confirm_rows(launcher, settings, rows, row_of, scan, row_at):
    """Rows whose figures the adaptive launch confirms, found again where it does not.

    Parameters
    ----------
    launcher : Launcher
    settings : list of ValveSetting
    rows : list of dict
        The design path's rows (COLUMNS without ``depth_m``), one per setting.
    row_of : callable
        ``setting -> RowParameters`` the setting was solved under (its overrides).
    scan : callable
        ``setting -> [(miss, steps)]``: the safe step counts of a scan on the fine grid, nearest the
        target first (:func:`tpk_opt.tables.rows.fine_ranking`).
    row_at : callable
        ``(setting, steps, shot, status) -> row``.

    Returns
    -------
    list of dict
    """
    out = list(rows)
    for i, (s, row) in enumerate(zip(settings, rows)):
        if not needs_confirmation(launcher, s, row):
            continue
        launches = AdaptiveLaunches(launcher, s, row_of(s))
        launch = launches(row["motor_steps"])
        if row["status"] == Status.SOLVER_FAILED or (launch is not None and launch.success and launch.stalls
                                                     and row["status"] != Status.CLOSURE_LIMITED):
            # the design path found nothing, or it follows no stall: the adaptive launches alone
            out[i] = _rescanned(launcher, s, launches, lambda _: [], row_at)
        elif agrees(row, launch):
            if row["status"] == Status.NO_EXIT:  # the peaks of the launch that does not exit
                out[i] = no_exit_row(launcher, s, launches, row_at)
            elif row["status"] in NEIGHBOUR_CLAIMS and miss_mps(
                    launches.shot(row["motor_steps"]), s.target_speed_mps, s.max_overload_g) is not None:
                settled = _settled(launcher, s, launches, row["motor_steps"], row_at)
                if (settled["motor_steps"], settled["status"]) != (row["motor_steps"], row["status"]):
                    out[i] = settled
        elif launch is None:  # the integrator cannot follow the row's own launch: the row cannot be stated
            out[i] = row_at(s, launcher.max_motor_steps - 1, None, Status.SOLVER_FAILED)
        elif launch.success and row["exit_speed_mps"] is not None and row["status"] in SETTLED_BY_NEIGHBOURS and (
                launch.peak_overload_g <= safe_limit_g(s.max_overload_g)):
            out[i] = _settled(launcher, s, launches, row["motor_steps"], row_at)
        elif launch.success and row["exit_speed_mps"] is not None and (
                launch.peak_overload_g <= safe_limit_g(s.max_overload_g) or row["status"] == Status.CLOSURE_LIMITED):
            out[i] = row_at(s, row["motor_steps"], launch, row["status"])
        elif row["status"] == Status.CLOSURE_LIMITED:  # over the limit wherever it exits: the gate fails it
            out[i] = _without_safe_setting(launcher, s, launches, row_at, most_closed=False)
        else:
            out[i] = _rescanned(launcher, s, launches, scan, row_at)
        if not _closure_holds(launcher, launches, out[i]):  # the design path was wrong about the next step
            out[i] = _without_safe_setting(launcher, s, launches, row_at)
        out[i] = _best_of_slow_row(launcher, s, launches, out[i], row_at)
        if has_no_safe_setting(out[i], s):
            out[i] = no_safe_setting_row(launcher, s, launches, row_at)
    return out


def has_no_safe_setting(row, setting):
    """Whether a row says that no step count gets the vehicle out under the limit: ``closure-limited``
    (every opening more closed does not exit) and over the limit less the builder's margin, or
    without an exit at all. Such a row is written ``no-safe-setting`` (:func:`no_safe_setting_row`);
    a ``closure-limited`` row that is only too fast stays as it is."""
    return row["status"] == Status.CLOSURE_LIMITED and (
        row["exit_speed_mps"] is None or row["peak_overload_g"] is None or over_safe_limit(row, setting))


def over_safe_limit(row, setting):
    """Whether a row's own setting is over the limit less the builder's margin (its peak stated)."""
    return row["peak_overload_g"] is not None and row["peak_overload_g"] > safe_limit_g(setting.max_overload_g)


def no_safe_setting_row(launcher, setting, launches, row_at):
    """The ``no-safe-setting`` row of a setting where every step count that exits is over the limit.

    The carrier must not fire there (the firmware export gives its do-not-fire code wherever the
    setting would come from this row), so the row's steps are never applied; it is written at the
    most closed step that opens, the setting that harms least if the carrier fired anyway (the peak
    falls as the valve closes; usually the vehicle does not leave the tube there), with that step's
    adaptive figures: the ones ``tpk-opt check`` verifies (over the limit, or no exit, and no step
    count safe). Where the most closed step's launch is safe after all, the row is settled there
    (:func:`_settled`); where the integrator cannot follow it, ``solver-failed``.
    """
    top = launcher.max_motor_steps - 1
    launch = launches(top)
    if launch is None:
        return row_at(setting, top, None, Status.SOLVER_FAILED)
    if launch.success and launch.peak_overload_g <= safe_limit_g(setting.max_overload_g):
        return _settled(launcher, setting, launches, top, row_at)
    row = row_at(setting, top, launch if launch.success else None, Status.NO_SAFE_SETTING)
    row["peak_overload_g"], row["peak_pressure_bar"] = launch.peak_overload_g, launch.peak_pressure_bar
    return row


def _closure_holds(launcher, launches, row):
    """Whether a ``closure-limited`` row that exits is at the most closed step count or one whose next
    more closed step does not exit, on adaptive launches (what the gate checks); other rows: True."""
    k = row["motor_steps"]
    return (row["status"] != Status.CLOSURE_LIMITED or row["exit_speed_mps"] is None
            or k >= launcher.max_motor_steps - 1 or launches.shot(k + 1) is None)


def _rescanned(launcher, setting, launches, scan, row_at):
    """The row of ``setting`` from adaptive launches: at the
    :data:`VERIFIED` best safe step counts of the fine grid's scan and at :data:`PROBES` step counts
    spread over the range; the safe one nearest the target, with its adaptive figures. Where a launch
    among them stalls in the tube (:mod:`tpk_opt.model.stall`: the speed then rises and falls with the
    opening, and the design path, which does not follow a stall, ranks nothing), the best is searched
    for by :func:`_best_of_stalling` instead."""
    top = launcher.max_motor_steps - 1
    ranked = scan(setting)
    for k in [k for _, k in ranked[:VERIFIED]] + [round(j * top / (PROBES - 1)) for j in range(PROBES)]:
        launches(k)
    if any(launch is not None and launch.stalls for launch in launches.launches.values()):
        best = _best_of_stalling(launcher, setting, launches)
        if best is None:  # nothing safe exits: no exit fully open, or the most closed exiting step
            return _without_safe_setting(launcher, setting, launches, row_at)
        return _settled(launcher, setting, launches, best, row_at)
    safe = _safe_launched(setting, launches)
    if not safe:
        return _without_safe_setting(launcher, setting, launches, row_at)
    return _settled(launcher, setting, launches, safe[0][1], row_at)


def _safe_launched(setting, launches):
    """``[(miss, steps)]`` of the step counts launched so far that exit under the limit, nearest the target first."""
    target, limit = setting.target_speed_mps, setting.max_overload_g
    judged = ((miss_mps(launches.shot(k), target, limit), k) for k in launches.launches)
    return sorted((miss, k) for miss, k in judged if miss is not None)


def _best_of_stalling(launcher, setting, launches):
    """The best safe step count of a setting whose launches stall, else ``None``: :data:`STALL_PROBES`
    step counts spread over the range (the speed rises and falls with the opening, and the design path,
    which does not follow a stall, ranks nothing), the best :data:`STALL_REFINED` of those that exit under
    the limit refined by :func:`_pattern_search`."""
    top = launcher.max_motor_steps - 1
    for k in (round(j * top / (STALL_PROBES - 1)) for j in range(STALL_PROBES)):
        launches(k)
    safe = _safe_launched(setting, launches)
    if not safe:
        return None
    spacing = max(top // (STALL_PROBES - 1), 1)
    return min(_pattern_search(launcher, setting, launches, k, spacing) for _, k in safe[:STALL_REFINED])[1]


#: Step counts spread over the range where a row's launches stall (each an adaptive launch), and how many
#: of the best are refined by :func:`_pattern_search`.
STALL_PROBES = 33
STALL_REFINED = 2


def _pattern_search(launcher, setting, launches, steps, spacing):
    """``(miss, steps)``: a local best safe step count near ``steps``, by a pattern search of the adaptive
    launches: a step of ``spacing`` counts either way taken while it comes closer to the target, then
    halved, down to single counts (a speed that rises and falls with the opening has many local bests;
    this one is the best near its start, which the probes chose)."""
    top, target, limit = launcher.max_motor_steps - 1, setting.target_speed_mps, setting.max_overload_g

    def miss(k):
        found = miss_mps(launches.shot(k), target, limit)
        return math.inf if found is None else found

    best = miss(steps)
    while spacing >= 1:
        moved = False
        for k in (steps - spacing, steps + spacing):
            if 0 <= k <= top and miss(k) < best:
                steps, best, moved = k, miss(k), True
                break
        if not moved:
            spacing //= 2
    return best, steps


#: Statuses whose claim is about the neighbouring step counts (the gate launches them): a row with one is
#: settled on adaptive launches of its neighbours (:func:`_settled`).
NEIGHBOUR_CLAIMS = (Status.OVERLOAD_LIMITED, Status.SPEED_LIMITED)
#: Statuses a row whose adaptive figures disagree is settled by (:func:`_settled`) where its adaptive
#: launch is safe: those whose claim is about the neighbours, those that claim the target (a throttled
#: row), and ``closure-limited`` (safe after all).
SETTLED_BY_NEIGHBOURS = NEIGHBOUR_CLAIMS + (Status.OK, Status.QUANTISATION_LIMITED, Status.CLOSURE_LIMITED)
#: Most single steps :func:`_settled` climbs (each an adaptive launch).
MAX_CLIMB = 64


def _settled(launcher, setting, launches, steps, row_at):
    """The row at the safe step count nearest the target that no neighbouring step count beats on
    adaptive launches (a climb from ``steps`` by single steps, at most :data:`MAX_CLIMB`), with the
    status its adaptive neighbours support: ``overload-limited`` only where one step more open exits
    over the limit (the gate launches the neighbours of such a row, and the design path may be wrong
    about them by more than the margin)."""
    top, target, limit = launcher.max_motor_steps - 1, setting.target_speed_mps, setting.max_overload_g

    def judged(k):
        return miss_mps(launches.shot(k), target, limit), launches.shot(k)

    for _ in range(MAX_CLIMB):
        miss = judged(steps)[0]
        better = [(m, k) for k in (steps - 1, steps + 1) if 0 <= k <= top
                  for m in [judged(k)[0]] if m is not None and m < miss - AGREE["exit_speed_mps"]]
        if not better:
            break
        steps = min(better)[1]
    near = {k: judged(k) for k in (steps - 1, steps, steps + 1) if 0 <= k <= top}
    miss, shot = near[steps]
    return row_at(setting, steps, shot, status_of(miss, shot, target, steps, near))


def _without_safe_setting(launcher, setting, launches, row_at, most_closed=True):
    """The row of a setting with no safe step count that exits: ``no-exit`` fully open if nothing
    exits there, else ``closure-limited`` at the most closed step count that still exits (bisection:
    the open valve exits and the most closed step does not, or it would be safe), or with
    ``most_closed`` False at the open valve (a ``closure-limited`` row whose step count does not
    exit: no setting is safe there, and the gate fails the row whatever it states); ``solver-failed``
    where the integrator cannot follow the open valve's launch (:func:`no_exit_row`)."""
    top = launcher.max_motor_steps - 1
    open_launch = launches(0)
    if open_launch is None or not open_launch.success:
        return no_exit_row(launcher, setting, launches, row_at)
    if not most_closed:
        return row_at(setting, 0, open_launch, Status.CLOSURE_LIMITED)
    lo, hi = (top, top) if launches.shot(top) is not None else (0, top)
    while hi - lo > 1:
        mid = (lo + hi) // 2
        lo, hi = (mid, hi) if launches.shot(mid) is not None else (lo, mid)
    if miss_mps(launches.shot(lo), setting.target_speed_mps, setting.max_overload_g) is not None:
        return _settled(launcher, setting, launches, lo, row_at)  # a safe exit the probes passed over
    return row_at(setting, lo, launches.shot(lo), Status.CLOSURE_LIMITED)


#: A vehicle that travels less than this share of the stroke with the valve fully open is taken to stay in
#: the tube at every opening (:func:`most_open_safe_exit` does not look further: its launches can take
#: seconds each on extreme launchers); the gate's search judges the row either way. The stalls that a more
#: closed valve turns into an exit travel 0.78 (the 324 mm tube at 240 m) and 0.88 (a 3.0 m stroke at
#: 180 m) of the stroke fully open.
NEAR_EXIT_TRAVEL = 0.5


def most_open_safe_exit(launcher, setting, launches):
    """The most open step count under the limit (less the builder's margin) if the vehicle leaves the tube
    there, else ``None``: where the open valve does not get the vehicle out, a more closed one may (a slow,
    deep launch stalls on its stops, and a valve that fills the chamber more slowly can keep it moving:
    the 324 mm tube at 240 m leaves at 1829 steps, 1.2 m/s, while fully open it does not). The boundary
    is found by regula falsi (Illinois) on the adaptive peak over whole steps, which falls as the valve
    closes, nearly linearly (the builder's heuristic: the gate's search assumes nothing of the kind and
    judges the row); a handful of launches, each of which can take seconds on an extreme launcher."""
    top, limit = launcher.max_motor_steps - 1, safe_limit_g(setting.max_overload_g)
    for k in (0, top):
        if launches(k) is None:
            return None
    if launches(0).peak_overload_g <= limit or launches(top).peak_overload_g > limit or (
            launches(0).travel_ratio < NEAR_EXIT_TRAVEL):
        return None  # the open valve is safe (and does not exit), nothing is safe, or the vehicle is far in
    hi = _overload_edge(launches, 0, top, limit)
    return hi if hi is not None and launches.shot(hi) is not None else None


def _overload_edge(launches, lo, hi, limit):
    """The most open step count in ``(lo, hi]`` under ``limit`` [g], ``lo`` over it and ``hi`` under it
    (``None`` where a launch cannot be followed): regula falsi (Illinois) on the adaptive peak over whole
    steps, which falls as the valve closes, nearly linearly (the builder's heuristic: the gate's search
    assumes nothing of the kind)."""
    g_lo, g_hi = launches(lo).peak_overload_g - limit, launches(hi).peak_overload_g - limit
    side = 0
    while hi - lo > 1:
        k = min(max(lo + round(g_lo / (g_lo - g_hi) * (hi - lo)), lo + 1), hi - 1)
        if launches(k) is None:
            return None
        g = launches(k).peak_overload_g - limit
        if g > 0:
            lo, g_lo = k, g
            g_hi, side = (0.5 * g_hi if side == 1 else g_hi), 1  # the same side twice: halve the other's value
        else:
            hi, g_hi = k, g
            g_lo, side = (0.5 * g_lo if side == -1 else g_lo), -1
    return hi


def _best_of_slow_row(launcher, setting, launches, row, row_at):
    """A slow row that misses the target, set again where another step count exits nearer the target
    under the limit by more than the figures' agreement: the most open step count under the limit (the
    edge), and where a launch of it stalls (the row's, the edge's, or one on the way there) the best of
    :func:`_best_of_stalling`'s probes. A slow
    launch's speed rises and falls with the opening (a stall, a slower fill), and the design path, which
    follows no stall, can rank a more closed local best above the edge (the 324 mm tube at 264.222 m:
    2085 steps, 3.08 m/s, where 1768 steps leave at 3.48 m/s under 40 g) or the edge above a more
    closed local best (at 238.391 m: 1833 steps, 2.05 m/s, where 2103 steps leave at 3.88 m/s)."""
    if row["status"] not in NEIGHBOUR_CLAIMS or not is_slow(row, setting.target_speed_mps):
        return row
    limit, steps = safe_limit_g(setting.max_overload_g), row["motor_steps"]
    own, open_launch = launches(steps), launches(0)
    if own is None or open_launch is None or own.peak_overload_g > limit:
        return row
    candidates = [0 if open_launch.peak_overload_g <= limit else (
        _overload_edge(launches, 0, steps, limit) if steps > 0 else None)]
    if any(launch is not None and launch.stalls for launch in launches.launches.values()):
        candidates.append(_best_of_stalling(launcher, setting, launches))

    def miss(k):
        return miss_mps(launches.shot(k), setting.target_speed_mps, setting.max_overload_g)

    judged = sorted((miss(k), k) for k in candidates if k is not None and k != steps and miss(k) is not None)
    miss_row = miss(steps)
    if not judged or (miss_row is not None and judged[0][0] >= miss_row - AGREE["exit_speed_mps"]):
        return row
    return _settled(launcher, setting, launches, judged[0][1], row_at)


def no_exit_row(launcher, setting, launches, row_at):
    """The row of a setting whose open valve does not get the vehicle out of the tube.

    Where a more closed step count gets the vehicle out under the limit (:func:`most_open_safe_exit`
    where the open valve is over the limit; where it is under it and the vehicle stalls, the probes of
    :func:`_best_of_stalling`: a valve that fills the chamber more slowly can keep it moving), the row is
    settled there (:func:`_settled`). Otherwise it is ``no-exit``, at the setting that harms least if
    the carrier fires anyway:
    the open valve where its peak overload is under the limit (less the builder's margin), else the
    most closed step count that opens (the peak falls as the valve closes; rows there interpolate to
    it, and between them the carrier applies it too). The figures are the adaptive launch's peaks
    (no exit figures).
    """
    exiting = most_open_safe_exit(launcher, setting, launches)
    top, open_launch = launcher.max_motor_steps - 1, launches(0)
    if exiting is None and open_launch is not None and open_launch.stalls and (
            open_launch.peak_overload_g <= safe_limit_g(setting.max_overload_g)
            and open_launch.travel_ratio >= NEAR_EXIT_TRAVEL):
        exiting = _best_of_stalling(launcher, setting, launches)
    if exiting is not None:
        return _settled(launcher, setting, launches, exiting, row_at)
    if open_launch is None:  # the integrator cannot follow the open valve's launch: nothing to state
        return row_at(setting, top, None, Status.SOLVER_FAILED)
    steps = 0 if open_launch.peak_overload_g <= safe_limit_g(setting.max_overload_g) else top
    launch = launches(steps)
    if launch is None or launch.success:  # only the open valve's verdict holds there
        steps, launch = 0, open_launch
    row = row_at(setting, steps, None, Status.NO_EXIT)
    row["peak_overload_g"], row["peak_pressure_bar"] = launch.peak_overload_g, launch.peak_pressure_bar
    return row


def no_exit_point_fails(launcher, setting, row, steps):
    """Whether ``steps`` (the carrier's, between rows) are over the limit at a point where nothing
    exits (``row``, the point's own ``no-exit`` row): by the adaptive launch's peak, as the gate
    judges it. A point whose own row is over the limit (even the most closed step) is not one a
    row could make pass, and does not fail here."""
    limit = safe_limit_g(setting.max_overload_g)
    if row["peak_overload_g"] is None or row["peak_overload_g"] > limit:
        return False
    launch = AdaptiveLaunches(launcher, setting, row_parameters_of(launcher, setting))(steps)
    return launch is None or launch.peak_overload_g > limit
