"""The gate's re-simulation: adaptive launches of one configuration at whole motor steps, memoised.

Every figure the gate judges comes from here: :func:`tpk_opt.model.simulate.simulate` (CVODES,
adaptive steps) at the area the valve characteristic gives for the whole steps, nominally and over
the tolerance box (:mod:`tpk_opt.config.tolerances`). Nothing of the optimiser is imported.
"""
import math

from tpk_opt.config.tolerances import corners, step_range
from tpk_opt.gate.search import best_safe_setting
from tpk_opt.model.simulate import simulate


class Resimulator:
    """Adaptive launches of one configuration at whole motor steps, memoised."""

    def __init__(self, launcher, n_max, robust):
        self.launcher, self.n_max, self.robust = launcher, n_max, robust
        self.max_steps = launcher.max_motor_steps
        self.top = self.max_steps - 1  # the most closed step that still opens
        self._memo = {}

    def area(self, steps):
        return float(self.launcher.area_at_steps_mm2(steps))

    def launch(self, pressure, steps, temperature=None, **physics):
        """LaunchResult at ``steps`` (``None`` for a closed valve)."""
        if temperature is not None:
            physics.setdefault("air_temperature_k", temperature)
        key = (pressure, steps, tuple(sorted(physics.items())))
        if key not in self._memo:
            area = self.area(steps)
            # the figures only: a check of thousands of points would otherwise keep gigabytes of histories
            self._memo[key] = simulate(self.launcher, pressure, area, **physics).figures_only() if area > 0 else None
        return self._memo[key]

    def box(self, pressure, steps, temperature=None):
        """The launches over the tolerance box and the motor's step error (16 corners x the steps
        the motor may end up at): ``[(steps, corner, LaunchResult or None)]``."""
        return [(k, corner, self.launch(pressure, k, **corner))
                for k in step_range(steps, self.launcher.tolerance_motor_steps, self.max_steps)
                for corner in corners(self.launcher, temperature)]

    def worst(self, pressure, steps, temperature=None, exit_needed=True):
        """``(worst overload, steps, corner)`` over the tolerance box and the motor's step error.

        A corner that does not leave the tube counts as ``inf`` (no safe setting), unless
        ``exit_needed`` is False (a ``no-exit`` row: then its peak counts).
        """
        worst, where = -math.inf, None
        for k, corner, res in self.box(pressure, steps, temperature):
            n = 0.0 if res is None else (math.inf if exit_needed and not res.success else res.peak_overload_g)
            if n > worst:
                worst, where = n, (k, corner)
        return worst, *where

    def speed_range(self, pressure, steps, temperature=None):
        """``(slowest, fastest)`` exit speed over the box [m/s]: the slowest ``None`` where a corner
        does not exit, the fastest ``None`` where none does (as a robust table states them)."""
        box = self.box(pressure, steps, temperature)
        speeds = [res.exit_speed_mps for _, _, res in box if res is not None and res.success]
        return (min(speeds) if len(speeds) == len(box) else None), (max(speeds) if speeds else None)

    def safe(self, pressure, steps, temperature=None):
        res = self.launch(pressure, steps, temperature)
        if res is None or not res.success or res.peak_overload_g > self.n_max:
            return False
        return not self.robust or self.worst(pressure, steps, temperature)[0] <= self.n_max

    def best(self, pressure, temperature, beat_mps, start_steps=()):
        """The gate's best safe setting here, if one misses the target by less than ``beat_mps``
        (:func:`tpk_opt.gate.search.best_safe_setting`)."""
        return best_safe_setting(self, pressure, temperature, beat_mps, start_steps)
