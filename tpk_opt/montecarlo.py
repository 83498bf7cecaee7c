"""Monte Carlo over the tolerance box: spread of the exit speed, share over the limit.

Draws the toleranced parameters (air temperature, cylinder charge, vehicle
mass, discharge coefficient: uniform within nominal +- delta; motor steps:
uniform whole numbers within +- the step tolerance) from a seeded generator in
the calling process, so a seed gives the same draws whatever runs them, and
simulates every draw adaptively (:func:`tpk_opt.simulate.simulate`) in chunks
on a ``concurrent.futures`` executor: by default a process pool on all cores;
any executor with ``map`` works, e.g. ``dask.distributed.Client(...).get_executor()``.
"""
import math
import os
from dataclasses import dataclass, field

import numpy as np

from .errors import InputError
from .params import Launcher
from .simulate import simulate
from .tolerances import TOLERANCED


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

    def to_dict(self):
        return {k: v for k, v in self.__dict__.items() if not isinstance(v, np.ndarray)}


def draw(launcher, motor_steps, samples, seed):
    """The sampled parameters: dict of arrays (config field names) plus ``motor_steps``."""
    rng = np.random.default_rng(seed)
    out = {}
    for fieldname, _, _ in TOLERANCED:
        nominal, delta = getattr(launcher, fieldname), getattr(launcher, "tolerance_" + fieldname)
        out[fieldname] = rng.uniform(nominal - delta, nominal + delta, samples)
    tol = launcher.tolerance_motor_steps
    out["motor_steps"] = rng.integers(motor_steps - tol, motor_steps + tol + 1, samples)
    return out


def _simulate_chunk(args):
    """Worker: simulate a chunk of draws; returns (exit speeds with NaN for no-exit, peaks)."""
    launcher, pressure_bar, chunk = args
    valve, motor = launcher.valve, launcher.motor
    speeds, peaks = [], []
    for i in range(len(chunk["motor_steps"])):
        physics = {si: float(chunk[f][i]) * factor for f, si, factor in TOLERANCED}
        area = float(valve.area_mm2(motor.angle_deg(int(chunk["motor_steps"][i]))))
        res = simulate(launcher, pressure_bar, area, **physics)
        speeds.append(res.exit_speed_mps if res.success else math.nan)
        peaks.append(res.peak_overload_g)
    return np.array(speeds), np.array(peaks)


def montecarlo(launcher: Launcher, pressure_bar: float, motor_steps: int, samples: int, seed: int = 0,
               executor=None, chunks: int | None = None) -> MonteCarloResult:
    """Simulate ``samples`` launches drawn from the tolerance box at one setting.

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
        Seed of the draws (reproducible).
    executor : concurrent.futures.Executor, optional
        Where to run the chunks; default a process pool with one worker per core.
    chunks : int, optional
        Number of chunks (default 4 per worker).

    Returns
    -------
    MonteCarloResult
    """
    if isinstance(samples, bool) or not isinstance(samples, (int, np.integer)) or samples < 1:
        raise InputError(f"samples = {samples!r}: must be a whole number >= 1")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise InputError(f"seed = {seed!r}: must be a whole number >= 0")
    params = draw(launcher, int(motor_steps), int(samples), seed)
    workers = os.cpu_count() or 1
    count = max(1, min(samples, chunks or 4 * workers))
    bounds = np.linspace(0, samples, count + 1).astype(int)
    jobs = [(launcher, float(pressure_bar), {k: v[a:b] for k, v in params.items()})
            for a, b in zip(bounds[:-1], bounds[1:]) if b > a]
    own = executor is None
    if own:
        from concurrent.futures import ProcessPoolExecutor

        executor = ProcessPoolExecutor(max_workers=workers)
    try:
        parts = list(executor.map(_simulate_chunk, jobs))
    finally:
        if own:
            executor.shutdown()
    speeds = np.concatenate([p[0] for p in parts])
    peaks = np.concatenate([p[1] for p in parts])
    exited = speeds[np.isfinite(speeds)]
    n_max = launcher.max_overload_g
    return MonteCarloResult(
        pressure_bar=float(pressure_bar), motor_steps=int(motor_steps), samples=int(samples), seed=int(seed),
        max_overload_g=n_max, fraction_over_limit=float(np.mean(peaks > n_max)),
        fraction_no_exit=float(np.mean(~np.isfinite(speeds))),
        speed_mean_mps=float(exited.mean()) if exited.size else None,
        speed_std_mps=float(exited.std(ddof=1)) if exited.size > 1 else (0.0 if exited.size else None),
        speed_min_mps=float(exited.min()) if exited.size else None,
        speed_max_mps=float(exited.max()) if exited.size else None,
        overload_max_g=float(peaks.max()), overload_mean_g=float(peaks.mean()),
        exit_speeds_mps=speeds, peak_overloads_g=peaks)
