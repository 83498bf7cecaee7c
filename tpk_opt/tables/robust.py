"""Robust settings: safe at every corner of the tolerance box.

The box (``[tolerances]``): air temperature, cylinder charge, vehicle mass and
discharge coefficient each at nominal +- delta (16 corners), and the motor
missing up to ``motor_steps`` steps either way. A robust setting keeps the peak
overload under the limit at every corner and every step error, with the
nominal exit speed as close to the target as that allows.

Method (an equivalent of the multi-scenario NLP, then verified on the corners):
the worst-case overload over the 16 corners at ``steps - tol`` (the most open
the motor may end up) falls as the valve closes, so the smallest safe step
count is bracketed by doubling strides and found by regula falsi on whole
steps, all rows in one batch; the
chosen setting is then evaluated at all 16 corners x (steps - tol, steps,
steps + tol), which gives ``worst_overload_g``, ``speed_min_mps``,
``speed_max_mps``. ``tpk-opt check --robust`` re-simulates the same points
adaptively.
"""
from tpk_opt.config.tolerances import corners, step_range
from tpk_opt.core.status import SPEED_TOLERANCE_MPS, Status, safe_limit_g
from tpk_opt.tables.rows import evaluate, setting_row

#: Rows a robust table leaves as they are (nothing to make robust: not even the nominal launcher has a
#: safe setting there).
_NOT_ROBUST = (Status.NO_EXIT, Status.SOLVER_FAILED, Status.NO_SAFE_SETTING)


def _worst(launcher, settings, steps, temperatures):
    """Worst-case peak overload of each setting over the corners at ``steps`` (one batch)."""
    boxes = [corners(launcher, t) for t in temperatures]
    combos = [(i, c) for i in range(len(settings)) for c in boxes[i]]
    shots = evaluate(launcher, [settings[i] for i, _ in combos], [steps[i] for i, _ in combos],
                    [c for _, c in combos])
    worst = [0.0] * len(settings)
    for (i, _), shot in zip(combos, shots):
        worst[i] = max(worst[i], float("inf") if shot is None else shot.peak_overload_g)
    return worst


def robust_rows(launcher, settings, rows, temperatures=None):
    """Move nominal rows (from :func:`tpk_opt.tables.rows.quantise`) to robust step counts.

    Returns new row dicts with ``ROBUST_COLUMNS`` added; rows needing a more
    closed valve than nominal, at a cost in speed, get status ``robust-limited``.
    """
    tol = launcher.tolerance_motor_steps
    top = launcher.max_motor_steps - 1 - tol
    temperatures = temperatures or [launcher.air_temperature_k] * len(rows)
    live = [i for i, r in enumerate(rows) if r["status"] not in _NOT_ROBUST]
    n_max = {i: safe_limit_g(settings[i].max_overload_g) for i in live}
    steps = {i: min(rows[i]["motor_steps"], top) for i in live}
    value = dict(zip(live, _worst(launcher, [settings[i] for i in live], [max(steps[i] - tol, 0) for i in live],
                                  [temperatures[i] for i in live])))
    lo = {i: (steps[i], value[i]) for i in live if value[i] > n_max[i]}  # unsafe: search towards closed
    hi, stride = {}, 16
    while len(hi) < len(lo) and stride < 2 * top:  # geometric expansion to a safe bracket
        ends = [i for i in lo if i not in hi]
        trial = {i: min(lo[i][0] + stride, top) for i in ends}
        for i, v in zip(ends, _worst(launcher, [settings[i] for i in ends], [trial[i] - tol for i in ends],
                                     [temperatures[i] for i in ends])):
            if v <= n_max[i]:
                hi[i] = (trial[i], v)
            elif trial[i] < top:
                lo[i] = (trial[i], v)
        stride *= 2
    while True:
        open_rows = [i for i in lo if i in hi and hi[i][0] - lo[i][0] > 1 and hi[i][1] <= n_max[i]]
        if not open_rows:
            break
        guess = {}
        for i in open_rows:
            (s0, v0), (s1, v1) = lo[i], hi[i]
            s = s0 + (v0 - n_max[i]) * (s1 - s0) / (v0 - v1) if v0 != v1 else 0.5 * (s0 + s1)
            guess[i] = int(min(max(round(s), s0 + 1), s1 - 1))
        vals = _worst(launcher, [settings[i] for i in open_rows], [guess[i] - tol for i in open_rows],
                      [temperatures[i] for i in open_rows])
        for i, v in zip(open_rows, vals):
            (lo if v > n_max[i] else hi)[i] = (guess[i], v)
    for i in lo:
        steps[i] = hi[i][0] if i in hi and hi[i][1] <= n_max[i] else None
    return [_verified(launcher, settings[i], rows[i], steps.get(i), tol, temperatures[i]) for i in range(len(rows))]


def robust_results(launcher, setting, steps, temperature=None):
    """A setting's figures at whole ``steps`` over the tolerance box, in one batch.

    Returns
    -------
    nominal : ShotResult or None
        At the nominal launcher (``temperature`` for a 2-D table's row).
    worst_overload_g : float
        Largest peak overload over the 16 corners x the step counts the motor
        may end up at (``inf`` where a corner does not exit).
    speed_min_mps, speed_max_mps : float or None
        Range of the exit speed over those points.
    """
    tol = launcher.tolerance_motor_steps
    top = launcher.max_motor_steps
    box = corners(launcher, temperature)
    combos = [(k, c) for k in step_range(steps, tol, top) for c in box]
    nominal_physics = {} if temperature is None else {"air_temperature_k": temperature}
    shots = evaluate(launcher, [setting] * (len(combos) + 1), [k for k, _ in combos] + [steps],
                    [c for _, c in combos] + [nominal_physics])
    speeds = [f.exit_speed_mps for f in shots[:-1] if f is not None]
    worst = max(float("inf") if f is None else f.peak_overload_g for f in shots[:-1])
    return (shots[-1], worst, min(speeds) if len(speeds) == len(combos) else None,
            max(speeds) if speeds else None)


def _verified(launcher, setting, row, steps, tol, temperature):
    out = dict(row)
    if row["status"] in _NOT_ROBUST or steps is None:
        out.update(worst_overload_g=None, speed_min_mps=None, speed_max_mps=None)
        if steps is None and row["status"] not in _NOT_ROBUST:
            out["status"] = Status.ROBUST_INFEASIBLE
        return out
    nominal, worst, v_min, v_max = robust_results(launcher, setting, steps, temperature)
    angle, area = launcher.setting_at_steps(steps)
    out.update(setting_row(setting, steps, area, angle, nominal, row["status"]))
    out.update(worst_overload_g=worst, speed_min_mps=v_min, speed_max_mps=v_max)
    if steps != row["motor_steps"] and (
            row["status"] != Status.OK or abs(nominal.exit_speed_mps - setting.target_speed_mps) > SPEED_TOLERANCE_MPS):
        out["status"] = Status.ROBUST_LIMITED  # closing for the corners cost speed
    return out
