"""Rare-event probabilities of one setting: FORM with exact gradients, confirmed by importance sampling.

Random variables: the toleranced parameters whose delta is not zero, each
uniform over nominal +- delta, or normal with the standard deviation
``[uncertainty]`` gives it (the laws :mod:`tpk_opt.uncertainty.montecarlo` draws from),
written as independent standard normals ``u`` by ``x = c + delta (2 Phi(u) - 1)``
(uniform) or ``x = c + s u`` (normal); the motor's step error is uniform over the
whole numbers ``-t ... t`` and conditioned on (the probability is the mean over
the step errors).

Events: the peak overload over the limit, ``g(u) = n_max - n*(x(u)) <= 0``, and,
given a minimum, the exit speed below it, ``g(u) = v(x(u)) - v_min <= 0``.

* **FORM**: Hasofer-Lind-Rackwitz-Fiessler iterations on ``g`` with its exact
  gradient (:func:`tpk_opt.model.sensitivity.launch_sensitivities`: CVODES forward
  sensitivities and the implicit-function theorem, no finite differences); the
  design point ``u*``, the reliability index ``beta = +-|u*|`` (negative when the
  nominal launch already fails) and ``P ~ Phi(-beta)``.
* **Importance sampling** around the design point: ``u ~ N(u*, I)`` with weights
  ``phi(u) / phi(u - u*)``, the events judged by the batch path
  (:func:`tpk_opt.uncertainty.montecarlo.batch_figures`); the estimate with its standard
  error and a 95 % interval. Exact for any shape of the failure domain, so it
  checks FORM's linearisation.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from tpk_opt.config.keys import USER_PARAMETERS
from tpk_opt.config.tolerances import TOLERANCED, distributions, toleranced
from tpk_opt.core.errors import InputError, SolverError
from tpk_opt.model.sensitivity import launch_sensitivities
from tpk_opt.model.simulate import simulate
from tpk_opt.uncertainty.montecarlo import Z95, batch_figures

if TYPE_CHECKING:
    from tpk_opt.config.params import Launcher

#: Iterations at most, and the step in ``u`` below which they have converged (beta then to ~1e-5).
FORM_MAX_ITER, FORM_TOL = 60, 1e-5


def _phi_cdf(u):
    return 0.5 * (1.0 + np.vectorize(math.erf)(np.asarray(u, float) / math.sqrt(2.0)))


def _phi_pdf(u):
    return np.exp(-0.5 * np.asarray(u, float) ** 2) / math.sqrt(2.0 * math.pi)


@dataclass
class EventProbability:
    """The probability of one event at one setting (both estimates, per step error and combined)."""

    event: str
    threshold: float
    beta: float
    probability_form: float
    probability: float
    probability_standard_error: float
    probability_ci95: tuple
    #: The design point of the nominal step count (else of the most likely step error; ``None`` when the
    #: event cannot occur within the box): the parameters (configuration keys, their units).
    design_point: dict | None
    #: Per step error: ``{"step_error", "beta", "probability_form", "probability", "standard_error",
    #: "iterations"}``.
    per_step: list = field(default_factory=list)


@dataclass
class ReliabilityResult:
    """Rare-event probabilities of a setting (see the module docstring).

    A setting whose nominal launch does not leave the tube has no launch to judge: ``exits`` is False,
    ``over_limit`` None and ``message`` says so (a result, not a failure: such a setting is never fired).
    """

    pressure_bar: float
    motor_steps: int
    samples: int
    seed: int
    variables: tuple
    over_limit: EventProbability | None
    below_speed: EventProbability | None = None
    exits: bool = True
    message: str = ""

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready, with ``exits``, ``probability_over_limit``, its ``_standard_error``, ``beta``,
        ``design_point`` (None where the nominal launch does not exit) and ``message``."""
        if not self.exits:
            return {"pressure_bar": self.pressure_bar, "motor_steps": self.motor_steps, "samples": self.samples,
                    "seed": self.seed, "variables": list(self.variables), "exits": False, "message": self.message,
                    "probability_over_limit": None, "beta": None, "design_point": None}
        def finite(value):  # an infinite beta (the event out of reach) is null in JSON
            return value if math.isfinite(value) else None

        def event(e, name):
            steps = [{k: finite(v) if k == "beta" else v for k, v in r.items()} for r in e.per_step]
            return {f"probability_{name}": e.probability, f"probability_{name}_standard_error":
                    e.probability_standard_error, f"probability_{name}_ci95": list(e.probability_ci95),
                    f"probability_{name}_form": e.probability_form, f"beta_{name}": finite(e.beta),
                    f"design_point_{name}": e.design_point, f"per_step_{name}": steps}
        over = self.over_limit
        assert over is not None  # a setting whose launch exits has the probability of its overload
        out = {"pressure_bar": self.pressure_bar, "motor_steps": self.motor_steps, "samples": self.samples,
               "seed": self.seed, "variables": list(self.variables), "exits": True, "message": self.message,
               **event(over, "over_limit")}
        out.update(beta=finite(over.beta), design_point=over.design_point)
        if self.below_speed is not None:
            out.update(event(self.below_speed, "below_speed"))
        return out


class _Space:
    """The standard-normal space of a launcher's uncertain parameters (uniform over the tolerance box,
    or normal where ``[uncertainty]`` says so)."""

    def __init__(self, launcher):
        self.launcher = launcher
        laws = distributions(launcher)
        self.fields = [(f, si, factor) for f, si, factor in toleranced(launcher) if laws[f][2] > 0]
        if not self.fields:
            raise InputError("launcher: nothing is uncertain (every [tolerances] delta and [uncertainty] standard "
                             "deviation of a launcher value is 0)")
        self.normal = np.array([laws[f][0] == "normal" for f, _, _ in self.fields])
        self.centre = np.array([laws[f][1] for f, _, _ in self.fields])
        self.width = np.array([laws[f][2] for f, _, _ in self.fields])

    def _column(self, values, u):
        return values.reshape((-1,) + (1,) * (np.ndim(u) - 1))

    def x(self, u):
        """Parameters [user units] of points ``u`` (rows: variables)."""
        u = np.asarray(u, float)
        unit = np.where(self._column(self.normal, u), u, 2.0 * _phi_cdf(u) - 1.0)
        return self._column(self.centre, u) + self._column(self.width, u) * unit

    def dx_du(self, u):
        return self.width * np.where(self.normal, 1.0, 2.0 * _phi_pdf(u))

    def physics(self, x):
        return {si: float(v) * factor for (_, si, factor), v in zip(self.fields, x)}


class _NoExit(SolverError):
    """A launch of the limit state does not exit (at ``at``: the parameters, as text)."""

    def __init__(self, at):
        super().__init__(f"the vehicle does not exit at {at}")
        self.at = at


def _limit_state(space, pressure_bar, area_mm2, u, event, threshold):
    """``(g, dg/du)`` at ``u``: exact, through the adaptive simulation's sensitivities."""
    names = [f for f, _, _ in space.fields]
    assert all(n in USER_PARAMETERS for n in names)
    x = space.x(u)
    try:
        res, d_speed, d_over = launch_sensitivities(space.launcher, pressure_bar, area_mm2, names,
                                                    **space.physics(x))
    except InputError:  # the launch does not exit there: for both events a failure far inside
        raise _NoExit(", ".join(f"{n} = {float(v):.4g}" for n, v in zip(names, np.ravel(x)))) from None
    if event == "over_limit":
        g, grad = threshold - res.peak_overload_g, -np.array([d_over[n] for n in names])
    else:
        g, grad = res.exit_speed_mps - threshold, np.array([d_speed[n] for n in names])
    return g, grad * space.dx_du(u)


def _merit(u, g, c):
    return 0.5 * float(u @ u) + c * abs(g)


def form(space, pressure_bar, area_mm2, event, threshold):
    """``(u*, beta, iterations)``: the improved HL-RF iterations (Zhang and Der Kiureghian 1995) from the
    nominal point: the HL-RF direction with a step length that decreases the merit
    ``|u|^2 / 2 + c |g(u)|`` (plain HL-RF oscillates on this limit state, curved by the uniform
    distributions' transformation)."""
    def at(u):
        return _limit_state(space, pressure_bar, area_mm2, u, event, threshold)

    u = np.zeros(len(space.fields))
    g, grad = at(u)
    scale, c, iterations = abs(g) or 1.0, 0.0, 0
    while True:
        norm2 = float(grad @ grad)
        if norm2 == 0.0:
            raise SolverError("FORM: the limit state does not depend on the uncertain parameters here")
        direction = (float(grad @ u) - g) / norm2 * grad - u
        if float(np.linalg.norm(direction)) < FORM_TOL and abs(g) < 1e-6 * scale:
            break
        if iterations == FORM_MAX_ITER:
            raise SolverError(f"FORM did not converge in {FORM_MAX_ITER} iterations")
        iterations += 1
        c = max(c, 2.0 * float(np.linalg.norm(u)) / math.sqrt(norm2) + 1.0)
        base, step = _merit(u, g, c), 1.0
        while True:
            trial = u + step * direction
            g_t, grad_t = at(trial)
            if _merit(trial, g_t, c) < base or step < 1e-3:
                break
            step *= 0.5
        u, g, grad = trial, g_t, grad_t
    g0, _ = _limit_state(space, pressure_bar, area_mm2, np.zeros_like(u), event, threshold)
    beta = float(np.linalg.norm(u)) * (1.0 if g0 > 0 else -1.0)
    return u, beta, iterations


#: ``|u|`` per variable of a box corner: ``x`` within 1e-15 of the box's edge.
CORNER_U = 8.0


def _reach(space, pressure_bar, area_mm2, event, threshold):
    """``None`` when the limit state changes sign within the box, else the probability it has without
    one: 0 when even the box's corner the nominal gradient points to keeps the event away, 1 when even
    the opposite corner still has it (limit states monotone in each parameter, as these are)."""
    g, grad = _limit_state(space, pressure_bar, area_mm2, np.zeros(len(space.fields)), event, threshold)
    corner = -np.sign(grad) * CORNER_U * (1.0 if g > 0.0 else -1.0)
    g_corner = _limit_state(space, pressure_bar, area_mm2, corner, event, threshold)[0]
    if g > 0.0 and g_corner > 0.0:
        return 0.0
    if g <= 0.0 and g_corner <= 0.0:
        return 1.0
    return None


def _importance(space, launcher, pressure_bar, steps, u_star, event, threshold, samples, rng):
    """``(estimate, standard error)`` of the event's probability by sampling around ``u*``."""
    u = u_star[:, None] + rng.standard_normal((len(space.fields), samples))
    x = space.x(u)
    params = {f: np.full(samples, getattr(launcher, f), float) for f, _, _ in TOLERANCED}
    for (f, _, _), values in zip(space.fields, x):
        params[f] = values
    params["motor_steps"] = np.full(samples, steps)
    params["area_mm2"] = np.full(samples, float(launcher.area_at_steps_mm2(steps)))
    speeds, peaks, _ = batch_figures(launcher, pressure_bar, params)
    if event == "over_limit":
        fail = peaks > threshold
    else:
        fail = ~(speeds >= threshold)  # no exit counts as below any speed
    weights = np.exp(-u_star @ u + 0.5 * float(u_star @ u_star))
    values = fail * weights
    return float(values.mean()), float(values.std(ddof=1) / math.sqrt(samples))


def check_arguments(launcher, samples, seed, min_speed_mps):
    """The arguments of :func:`reliability` checked before any work (each error names its parameter;
    ``launcher`` where nothing is uncertain); returns the standard-normal space of the launcher."""
    if isinstance(samples, bool) or not isinstance(samples, (int, np.integer)) or not 10 <= samples <= 10 ** 7:
        raise InputError(f"samples = {samples!r}: must be a whole number in 10 ... 10000000")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise InputError(f"seed = {seed!r}: must be a whole number >= 0")
    if min_speed_mps is not None and not (math.isfinite(min_speed_mps) and min_speed_mps > 0):
        raise InputError(f"min_speed_mps = {min_speed_mps!r}: must be a finite speed > 0 [m/s]")
    return _Space(launcher)


def reliability(launcher: Launcher, pressure_bar: float, motor_steps: int, samples: int = 4000, seed: int = 0,
                min_speed_mps: float | None = None) -> ReliabilityResult:
    """The probabilities that a setting's launch exceeds the overload limit (and falls below a speed).

    Parameters
    ----------
    launcher : Launcher
        Its ``[tolerances]`` box (uniform laws) and ``[uncertainty]`` (normal laws where a standard
        deviation is given) are the uncertainty, its limit the threshold.
    pressure_bar : float
        Outboard pressure [bar].
    motor_steps : int
        The setting.
    samples : int
        Importance samples per step error.
    seed : int
    min_speed_mps : float, optional
        Also the probability that the exit speed falls below this [m/s].

    Returns
    -------
    ReliabilityResult
        With ``exits`` False (and no probabilities) where the setting's nominal launch does not leave
        the tube.
    """
    space = check_arguments(launcher, samples, seed, min_speed_mps)
    nominal_launch = simulate(launcher, pressure_bar, float(launcher.area_at_steps_mm2(motor_steps)))
    variables = tuple(f for f, _, _ in space.fields)
    if not nominal_launch.success:
        return ReliabilityResult(float(pressure_bar), int(motor_steps), int(samples), int(seed), variables, None,
                                 exits=False, message=f"the vehicle does not leave the tube at {motor_steps} steps "
                                 f"({nominal_launch.status}: {nominal_launch.message}): no launch to judge")
    try:
        found = _events(space, launcher, pressure_bar, motor_steps, samples, seed, min_speed_mps)
    except _NoExit as exc:
        return ReliabilityResult(float(pressure_bar), int(motor_steps), int(samples), int(seed), variables, None,
                                 exits=False, message=f"the vehicle does not leave the tube over part of the "
                                 f"tolerance box (at {exc.at}): FORM and importance sampling judge launches that "
                                 "exit; `tpk-opt montecarlo` gives the fraction that does not")
    return ReliabilityResult(float(pressure_bar), int(motor_steps), int(samples), int(seed), variables,
                             found["over_limit"], found.get("below_speed"))


def _events(space, launcher, pressure_bar, motor_steps, samples, seed, min_speed_mps):
    """``{event: EventProbability}`` of the setting (:func:`reliability`'s work); :class:`_NoExit` where a
    launch FORM or the box's corner needs does not exit."""
    rng = np.random.default_rng(seed)
    tol, top = launcher.tolerance_motor_steps, launcher.max_motor_steps
    offsets = sorted({min(max(motor_steps + k, 0), top) - motor_steps for k in range(-tol, tol + 1)})
    events = [("over_limit", launcher.max_overload_g)] + ([("below_speed", min_speed_mps)] if min_speed_mps else [])
    found = {}
    for event, threshold in events:
        rows = []
        for k in offsets:
            steps = motor_steps + k
            area = float(launcher.area_at_steps_mm2(steps))
            certain = _reach(space, pressure_bar, area, event, threshold)
            if certain is not None:
                rows.append({"step_error": k, "beta": math.inf if certain == 0.0 else -math.inf,
                             "probability_form": certain, "probability": certain, "standard_error": 0.0,
                             "iterations": 0, "design_point": None})
                continue
            u_star, beta, iters = form(space, pressure_bar, area, event, threshold)
            p_is, se = _importance(space, launcher, pressure_bar, steps, u_star, event, threshold, samples, rng)
            rows.append({"step_error": k, "beta": beta, "probability_form": 0.5 * math.erfc(beta / math.sqrt(2)),
                         "probability": p_is, "standard_error": se, "iterations": iters,
                         "design_point": dict(zip([f for f, _, _ in space.fields], space.x(u_star).tolist()))})
        m = len(rows)
        p = sum(r["probability"] for r in rows) / m
        se = math.sqrt(sum(r["standard_error"] ** 2 for r in rows)) / m
        nominal = next(r for r in rows if r["step_error"] == 0)
        if nominal["design_point"] is None:  # no design point: the event is out of reach at this setting
            reached = [r for r in rows if r["design_point"] is not None]
            nominal = min(reached, key=lambda r: r["beta"]) if reached else nominal
        found[event] = EventProbability(
            event, float(threshold), beta=nominal["beta"],
            probability_form=sum(r["probability_form"] for r in rows) / m, probability=p,
            probability_standard_error=se, probability_ci95=(max(0.0, p - Z95 * se), p + Z95 * se),
            design_point=nominal["design_point"], per_step=[{k: v for k, v in r.items() if k != "design_point"}
                                                            for r in rows])
    return found
