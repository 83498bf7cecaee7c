"""Many rows at once: vectorised Newton on the discretisation, IPOPT where constraints bind.

For a row whose target speed is reachable without touching a limit, the NLP of
:mod:`tpk_opt.optimize` has objective 0 at its solution: the point ``(a, T)``
with ``x(T) = L`` and ``v(T) = v_target``. Solving those two equations by
Newton's method (exact 2x2 Jacobian from CasADi) for all rows together, and
then checking that no inequality of the NLP is violated (``n <= n_max`` at every
grid and Hermite point, ``0 < a <= 1``), gives the NLP's global optimum
(a feasible point with the least possible objective). Rows that fail the check,
or whose Newton iteration does not converge, are solved by IPOPT, warm-started
from the nearest solved row. All evaluations are one mapped CasADi call for
all rows (compiled C when :func:`compile_batch_functions` has put them in the
on-disk cache, see :mod:`tpk_opt.cache`).
"""
import functools

import casadi as ca
import numpy as np

from . import cache
from .discretisation import (STRUCTURAL, T_REF_S, TAU, FastFigures, hermite_midpoints, hermite_peak, shooting_graph,
                             structural_launcher)
from .environment import PA_PER_BAR, STANDARD_GRAVITY

NEWTON_TOL = 1e-11
NEWTON_MAX_ITER = 25


class BatchShooter:
    """Mapped evaluations of the RK4 shooting for many rows (one per geometry)."""

    def __init__(self, structural, use_cache=True):
        self.structural = structural
        w, par, states, n, ndot = shooting_graph(structural)
        end = ca.vertcat(states[4, -1], states[5, -1])
        self.shoot = ca.Function("tpk_shoot", [w, par], [states, n, ndot])
        self.newton = ca.Function("tpk_newton", [w, par], [end, ca.jacobian(end, w)])
        # the exit alone, with dx(T)/dT: cheaper than the full Jacobian
        self.exit = ca.Function("tpk_exit", [w, par], [end, ca.jtimes(states[4, -1], w, ca.DM([0.0, 1.0]))])
        compiled = cache.load(self.functions, geometry_of(structural)) if use_cache else None
        #: True when the functions run as compiled C from the on-disk cache.
        self.compiled = compiled is not None
        if compiled is not None:
            self.shoot, self.newton, self.exit = compiled

    @property
    def functions(self):
        """The batch functions (what the compiled cache stores), in a fixed order."""
        return [self.shoot, self.newton, self.exit]

    @functools.lru_cache(maxsize=32)
    def _mapped(self, which, count):
        return getattr(self, which).map(count)

    def end_and_jacobian(self, w, par):
        """``(x(T), v(T))`` (2, R) and their Jacobian in ``(a, tau)`` (2, 2, R) for R rows."""
        end, jac = self._mapped("newton", w.shape[1])(w, par)
        end, jac = np.asarray(end), np.asarray(jac)
        return end.reshape(2, -1, order="F"), jac.reshape(2, 2, -1, order="F")

    def solve(self, openings, taus, par, target_speed=True):
        """Newton for all rows: ``x(T) = L`` and (if ``target_speed``) ``v(T) = v_t``.

        Returns ``(openings, taus, converged)``; with ``target_speed=False`` the
        openings are fixed and only the launch times move.
        """
        w = np.vstack([openings, taus]).astype(float)
        par = np.asarray(par, float)
        converged = np.zeros(w.shape[1], bool)
        for _ in range(NEWTON_MAX_ITER):
            if target_speed:
                end, jac = self.end_and_jacobian(w, par)
            else:
                end, dx_dt = self._mapped("exit", w.shape[1])(w, par)
                end, dx_dt = np.asarray(end).reshape(2, -1, order="F"), np.asarray(dx_dt).ravel()
            r_x = end[0] / par[7] - 1.0
            if target_speed:
                r_v = end[1] / par[1] - 1.0
                a11, a12 = jac[0, 0] / par[7], jac[0, 1] / par[7]
                a21, a22 = jac[1, 0] / par[1], jac[1, 1] / par[1]
                det = a11 * a22 - a12 * a21
                with np.errstate(divide="ignore", invalid="ignore"):
                    d_a = (a22 * r_x - a12 * r_v) / det
                    d_t = (a11 * r_v - a21 * r_x) / det
                res = np.maximum(abs(r_x), abs(r_v))
            else:
                with np.errstate(divide="ignore", invalid="ignore"):
                    d_t = r_x / (dx_dt / par[7])
                d_a = np.zeros_like(d_t)
                res = abs(r_x)
            converged = np.isfinite(res) & (res < NEWTON_TOL)
            if converged.all():
                break
            ok = np.isfinite(d_a) & np.isfinite(d_t)
            # damped, bounded steps keep single shooting on the resolved branch
            d_a = np.where(ok, np.clip(d_a, -0.25, 0.25), 0.0)
            d_t = np.where(ok, np.clip(d_t, -0.5 * w[1], 0.5 * w[1]), 0.0)
            w[0] = np.clip(w[0] - d_a, 1e-4, 1.5)
            w[1] = np.maximum(w[1] - d_t, 1e-3)
        return w[0], w[1], converged

    def trajectories(self, openings, taus, par):
        """States (6, N+1, R), overload at nodes and Hermite midpoints (2N+1, R), and ndot."""
        w = np.vstack([openings, taus])
        states, n, ndot = self._mapped("shoot", w.shape[1])(w, np.asarray(par, float))
        count, nodes = w.shape[1], len(TAU)
        states = np.asarray(states).reshape(6, count, nodes).transpose(0, 2, 1)
        n = np.asarray(n).reshape(count, nodes).T
        ndot = np.asarray(ndot).reshape(count, nodes).T
        times = TAU[:, None] * taus[None, :] * T_REF_S
        mids = hermite_midpoints(n, ndot, times)
        return states, np.vstack([n, mids]), n, ndot

    def figures(self, openings, taus, par):
        """FastFigures per row (``None`` where the vehicle does not exit), times solved first."""
        par = np.asarray(par, float)
        openings = np.asarray(openings, float)
        _, taus, ok = self.solve(openings, taus, par, target_speed=False)
        states, _, n, ndot = self.trajectories(openings, taus, par)
        out = []
        for i in range(len(openings)):
            if not ok[i] or np.any(states[5, 1:, i] < 0):
                out.append(None)
                continue
            times = TAU * taus[i] * T_REF_S
            t_pk, n_pk = hermite_peak(times, n[:, i], ndot[:, i])
            p2 = par[0, i] + n_pk * par[4, i] * STANDARD_GRAVITY / self.structural.piston_area_m2
            out.append(FastFigures(float(states[5, -1, i]), float(taus[i] * T_REF_S), float(n_pk), float(t_pk),
                                   float(p2 / PA_PER_BAR)))
        return out


def geometry_of(structural):
    """The geometry a compiled entry is built for (JSON-ready dict of the structural fields)."""
    return {k: getattr(structural, k) for k in STRUCTURAL}


@functools.lru_cache(maxsize=8)
def batch_shooter(structural):
    """The (memoised) BatchShooter of a geometry: compiled C if the on-disk cache
    holds a verified entry for its functions, else CasADi's virtual machine."""
    return BatchShooter(structural)


def compile_batch_functions(launcher, progress=None):
    """Compile a launcher geometry's batch functions into the on-disk cache (synchronously).

    Parameters
    ----------
    launcher : Launcher
        Only its geometry matters (:func:`~tpk_opt.discretisation.structural_launcher`).
    progress : callable, optional
        Called with a line of text per stage.

    Returns
    -------
    pathlib.Path
        The cache entry.

    Raises
    ------
    tpk_opt.cache.CacheError
        No compiler, cache disabled or unwritable, compile failure.
    """
    structural = structural_launcher(launcher)
    shooter = BatchShooter(structural, use_cache=False)
    entry = cache.build(shooter.functions, geometry=geometry_of(structural), progress=progress)
    batch_shooter.cache_clear()
    return entry


def runs_compiled(launcher):
    """True when the launcher geometry's batch functions run as compiled C."""
    return batch_shooter(structural_launcher(launcher)).compiled
