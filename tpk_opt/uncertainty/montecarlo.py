"""Monte Carlo over the tolerance box: spread of the exit speed, share over the limit, their errors.

Draws the toleranced parameters (air temperature, cylinder charge, vehicle
mass, discharge coefficient, friction: uniform within nominal +- delta, or
normal where ``[uncertainty]`` gives a standard deviation; motor steps: uniform
whole numbers within +- the step tolerance) from a seeded
generator in the calling process, so a seed gives the same draws whatever runs
them, and evaluates them in chunks on a ``concurrent.futures`` executor (any
executor with ``map``, e.g. ``dask.distributed.Client(...).get_executor()``):

* ``method="batch"`` (default): thousands of launches per call of the design
  path's mapped (and, once ``tpk-opt cache build`` has run, compiled) shooting
  functions, each launch's time predicted from the nominal launch's exact
  sensitivities (:func:`tpk_opt.uncertainty.launch_prediction.figures_near`: exact exit, peak
  on the RK4 solution, within 3e-5 m/s and 4e-5 g of the adaptive simulation); a
  launch the design path cannot settle (no exit, or its exit-time Newton not
  converged) is simulated adaptively instead, and counted;
* ``method="adaptive"``: every launch by :func:`tpk_opt.model.simulate.simulate`.

Every fraction comes with its standard error and a 95 % Wilson interval, the
mean exit speed with its standard error.
"""
import math
import os
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from tpk_opt.config.keys import ADDED_VALUES
from tpk_opt.config.params import Launcher
from tpk_opt.config.tolerances import TOLERANCED, distributions
from tpk_opt.core.errors import InputError
from tpk_opt.core.workers import process_pool
from tpk_opt.designpath.graph import ROW, RowParameters
from tpk_opt.designpath.shooting import shooter_of
from tpk_opt.model.simulate import simulate
from tpk_opt.uncertainty.launch_prediction import Reference, figures_near

if TYPE_CHECKING:
    from concurrent.futures import Executor

#: Evaluation methods of :func:`montecarlo`.
METHODS = ("batch", "adaptive")
#: Launches per call of the design path's mapped functions (bounds the memory: ~8 MB of states).
BATCH_SIZE = 4096
#: Normal quantile of the 95 % intervals.
Z95 = 1.959963984540054
#: Columns of :func:`samples_csv`: the sampled parameters (configuration key names) and the figures.
SAMPLE_COLUMNS = tuple(f for f, _, _ in TOLERANCED) + ("motor_steps", "area_mm2", "exit_speed_mps",
                                                       "peak_overload_g")


@dataclass
class MonteCarloResult:
    """Statistics of a Monte Carlo run (speeds in m/s, overloads in g).

    The speed statistics are over the launches that exit (``None`` when none does).
    """

    pressure_bar: float
    motor_steps: int
    samples: int
    seed: int
    max_overload_g: float
    fraction_over_limit: float
    fraction_no_exit: float
    speed_mean_mps: float | None
    speed_std_mps: float | None
    speed_min_mps: float | None
    speed_max_mps: float | None
    overload_max_g: float
    overload_mean_g: float
    exit_speeds_mps: np.ndarray = field(repr=False)
    peak_overloads_g: np.ndarray = field(repr=False)
    method: str = "adaptive"
    fraction_over_limit_standard_error: float = 0.0
    fraction_over_limit_ci95: tuple = (0.0, 0.0)
    fraction_no_exit_standard_error: float = 0.0
    speed_mean_standard_error_mps: float | None = None
    #: Batch launches the design path could not settle, simulated adaptively instead.
    adaptive_fallbacks: int = 0
    #: The sampled parameters by configuration key, ``motor_steps`` and ``area_mm2``.
    parameters: dict = field(repr=False, default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        out = {k: v for k, v in self.__dict__.items() if not isinstance(v, (np.ndarray, dict))}
        out["fraction_over_limit_ci95"] = list(self.fraction_over_limit_ci95)
        return out


def draw(launcher, motor_steps, samples, seed):
    """The sampled parameters: dict of arrays (config field names) plus ``motor_steps``
    (:func:`tpk_opt.config.tolerances.distributions` gives each parameter's law)."""
    rng = np.random.default_rng(seed)
    out, laws = {}, distributions(launcher)
    for fieldname, _, _ in TOLERANCED:
        if fieldname not in laws:  # an added key without a tolerance: its value, no draw (a seed draws as before)
            out[fieldname] = np.full(samples, float(getattr(launcher, fieldname)))
            continue
        law, nominal, width = laws[fieldname]
        out[fieldname] = (rng.normal(nominal, width, samples) if law == "normal" else
                          rng.uniform(nominal - width, nominal + width, samples))
    tol = launcher.tolerance_motor_steps
    out["motor_steps"] = rng.integers(motor_steps - tol, motor_steps + tol + 1, samples)
    return out


def _adaptive(launcher, pressure_bar, chunk, i):
    """``(exit speed, NaN for no exit; peak overload)`` of draw ``i`` by the adaptive simulation."""
    physics = {si: float(chunk[f][i]) * factor for f, si, factor in TOLERANCED}
    res = simulate(launcher, pressure_bar, float(chunk["area_mm2"][i]), **physics)
    return (res.exit_speed_mps if res.success else math.nan), res.peak_overload_g


def _simulate_chunk(args):
    """Worker: simulate a chunk of draws adaptively; returns (exit speeds, NaN for no-exit; peaks; 0)."""
    launcher, pressure_bar, chunk, _ = args
    figures = [_adaptive(launcher, pressure_bar, chunk, i) for i in range(len(chunk["motor_steps"]))]
    speeds, peaks = (np.array(v, float) for v in zip(*figures))
    return speeds, peaks, 0


def _batch_chunk(args):
    """Worker: a chunk of draws on the design path, :data:`BATCH_SIZE` launches per call; launches it
    cannot settle are simulated adaptively. Returns (exit speeds, peaks, count of those)."""
    launcher, pressure_bar, chunk, reference = args
    shooter = shooter_of(launcher.geometry)
    count = len(chunk["motor_steps"])
    par = np.repeat(np.array(RowParameters.of(launcher, pressure_bar).vector())[:, None], count, axis=1)
    for fieldname, si, factor in TOLERANCED:
        par[getattr(ROW, si)] = np.asarray(chunk[fieldname], float) * factor
    openings = launcher.opening_at_area(np.asarray(chunk["area_mm2"], float))
    speeds, peaks = np.empty(count), np.empty(count)
    for a in range(0, count, BATCH_SIZE):
        b = min(a + BATCH_SIZE, count)
        fig = figures_near(shooter, reference, openings[a:b], par[:, a:b])
        speeds[a:b], peaks[a:b] = fig["exit_speed_mps"], fig["peak_overload_g"]
    unsettled = np.nonzero(~np.isfinite(speeds))[0]
    for i in unsettled:  # the design path's no-exit, or its Newton not converged: the adaptive verdict
        speeds[i], peaks[i] = _adaptive(launcher, pressure_bar, chunk, i)
    return speeds, peaks, len(unsettled)


def batch_figures(launcher, pressure_bar, params):
    """``(exit speeds, peaks, adaptive fallbacks)`` of draws on the batch path, in this process.

    ``params``: arrays by configuration key of every toleranced parameter, ``motor_steps`` and
    ``area_mm2`` (as :attr:`MonteCarloResult.parameters`); a NaN speed is a launch that does not exit.
    """
    physics = {si: float(np.mean(params[f])) * factor for f, si, factor in TOLERANCED}
    reference = _reference(launcher, float(pressure_bar), float(np.mean(params["area_mm2"])), **physics)
    return _batch_chunk((launcher, float(pressure_bar), params, reference))


def _reference(launcher, pressure_bar, area_mm2, **physics):
    """The launch every batch launch's time is predicted from (the same for every chunk, so a
    sample's figures do not depend on the chunk it falls in)."""
    par = RowParameters.of(launcher, pressure_bar, **physics).vector()
    return Reference.of(shooter_of(launcher.geometry), launcher.opening_at_area(area_mm2), par)


def wilson_interval(fraction, samples, z=Z95):
    """The Wilson score interval of a binomial fraction ``(low, high)`` (sound near 0 and 1)."""
    denom = 1.0 + z * z / samples
    centre = (fraction + z * z / (2 * samples)) / denom
    half = z * math.sqrt(fraction * (1 - fraction) / samples + z * z / (4 * samples * samples)) / denom
    return (0.0 if fraction == 0.0 else max(0.0, centre - half)), (1.0 if fraction == 1.0 else min(1.0, centre + half))


def samples_csv(result):
    """Every sample of a run as CSV text (:data:`SAMPLE_COLUMNS`, but an added key, the opening time, that is
    0 in every sample: the file is as before it; an empty exit speed: no exit)."""
    names = [c for c in SAMPLE_COLUMNS if c not in ADDED_VALUES
             or np.any(np.asarray(result.parameters[c]) != ADDED_VALUES[c])]
    cols = [result.parameters[c] for c in names[:-2]] + [result.exit_speeds_mps, result.peak_overloads_g]
    lines = [",".join(names)]
    steps = names.index("motor_steps")
    for row in zip(*cols):
        lines.append(",".join("" if isinstance(v, float) and math.isnan(v) else
                              (str(int(v)) if k == steps else f"{float(v):.10g}") for k, v in enumerate(row)))
    return "\n".join(lines) + "\n"


def montecarlo(launcher: Launcher, pressure_bar: float, motor_steps: int, samples: int, seed: int = 0,
               executor: "Executor | None" = None, chunks: int | None = None, method: str = "batch",
               progress: Callable[[str], None] | None = None) -> MonteCarloResult:
    """Launches drawn from the tolerance box at one setting.

    Parameters
    ----------
    launcher : Launcher
    pressure_bar : float
        Outboard pressure [bar].
    motor_steps : int
        The nominal setting (steps from fully open).
    samples : int
        Number of launches.
    seed : int
        Seed of the draws (reproducible, whatever the executor).
    executor : concurrent.futures.Executor, optional
        Where to run the chunks; default: in this process for ``batch`` runs of up to 20,000
        samples, else a process pool with one worker per core.
    chunks : int, optional
        Number of chunks (default 4 per worker).
    method : str
        ``"batch"`` (the design path, many launches per call) or ``"adaptive"``.
    progress : callable, optional
        Called with a line ``montecarlo: k/N chunks ...`` as each chunk of launches is done.

    Returns
    -------
    MonteCarloResult
    """
    if isinstance(samples, bool) or not isinstance(samples, (int, np.integer)) or samples < 1:
        raise InputError(f"samples = {samples!r}: must be a whole number >= 1")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise InputError(f"seed = {seed!r}: must be a whole number >= 0")
    if method not in METHODS:
        raise InputError(f"method = {method!r}: one of {', '.join(METHODS)}")
    params = draw(launcher, int(motor_steps), int(samples), seed)
    params["area_mm2"] = np.atleast_1d(launcher.area_at_steps_mm2(params["motor_steps"]))
    workers = os.cpu_count() or 1
    in_process = executor is None and method == "batch" and samples <= 20000
    count = 1 if in_process else max(1, min(samples, chunks or 4 * workers))
    bounds = np.linspace(0, samples, count + 1).astype(int)
    reference = None
    if method == "batch":
        reference = _reference(launcher, float(pressure_bar), float(launcher.area_at_steps_mm2(int(motor_steps))))
    jobs = [(launcher, float(pressure_bar), {k: v[a:b] for k, v in params.items()}, reference)
            for a, b in zip(bounds[:-1], bounds[1:]) if b > a]
    work = _batch_chunk if method == "batch" else _simulate_chunk

    def gathered(results):
        parts, done = [], 0
        for part in results:  # in the jobs' order, as each is done
            parts.append(part)
            done += len(part[0])
            if progress:
                progress(f"montecarlo: {len(parts)}/{len(jobs)} chunks, {done} of {samples} launches ({method})")
        return parts

    if in_process:
        parts = gathered(work(job) for job in jobs)
    elif executor is None:  # our own workers, ended with the call whatever ends it (workers.process_pool)
        with process_pool(workers) as pool:
            parts = gathered(pool.map(work, jobs))
    else:
        parts = gathered(executor.map(work, jobs))
    speeds = np.concatenate([p[0] for p in parts])
    peaks = np.concatenate([p[1] for p in parts])
    return _statistics(launcher, pressure_bar, motor_steps, samples, seed, method, params, speeds, peaks,
                       sum(p[2] for p in parts))


def _statistics(launcher, pressure_bar, motor_steps, samples, seed, method, params, speeds, peaks, fallbacks):
    exited = speeds[np.isfinite(speeds)]
    n_max = launcher.max_overload_g
    over = float(np.mean(peaks > n_max))
    no_exit = float(np.mean(~np.isfinite(speeds)))
    std = float(exited.std(ddof=1)) if exited.size > 1 else (0.0 if exited.size else None)
    return MonteCarloResult(
        pressure_bar=float(pressure_bar), motor_steps=int(motor_steps), samples=int(samples), seed=int(seed),
        max_overload_g=n_max, fraction_over_limit=over, fraction_no_exit=no_exit,
        speed_mean_mps=float(exited.mean()) if exited.size else None, speed_std_mps=std,
        speed_min_mps=float(exited.min()) if exited.size else None,
        speed_max_mps=float(exited.max()) if exited.size else None,
        overload_max_g=float(peaks.max()), overload_mean_g=float(peaks.mean()),
        exit_speeds_mps=speeds, peak_overloads_g=peaks, method=method,
        fraction_over_limit_standard_error=math.sqrt(over * (1 - over) / samples),
        fraction_over_limit_ci95=wilson_interval(over, samples),
        fraction_no_exit_standard_error=math.sqrt(no_exit * (1 - no_exit) / samples),
        speed_mean_standard_error_mps=std / math.sqrt(exited.size) if exited.size > 1 else None,
        adaptive_fallbacks=int(fallbacks), parameters=params)
