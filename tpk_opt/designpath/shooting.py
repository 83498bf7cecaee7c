"""The RK4 design path: one shooting graph per geometry, mapped evaluations, batch Newton, exact peak.

``N_INTERVALS`` classical Runge-Kutta (RK4) steps of the time- and state-scaled
model on the grid ``t_k = T (k/N)^GRID_EXPONENT`` (denser early, where the
overload peaks), written as one CasADi graph (:mod:`tpk_opt.designpath.graph`) with
the valve opening ``a = A/A_max`` and the launch time ``T`` as inputs and the
operating and uncertain quantities as the row's parameters (:class:`RowParameters`)::

    w   = [a, T / T_REF_S]
    par = [P_out, v_target, n_max, mu, m, T0, P10, L, F_f, t_open]   (SI units, :data:`ROW`)

Figures between the grid points are recovered exactly enough for a table:
the exit by Newton's method on ``x(T) = L`` (``dx/dT = v``), the peak overload
by Newton's method on ``dn/dt = 0`` along a partial RK4 step, started where the
cubic Hermite interpolant of ``n`` and ``dn/dt`` peaks: both are figures of the
RK4 solution itself, fourth order in the step. Measured against the adaptive
simulation on the default table's rows: exit speed within 3e-5 m/s, peak
overload within 3.5e-5 g.

:class:`Shooter` evaluates the graph for many rows in one mapped call and
solves ``x(T) = L`` (and ``v(T) = v_target``) by a vectorised Newton; its
functions run as compiled C when :func:`compile_batch_functions` has put them
in the on-disk cache (:mod:`tpk_opt.compiled.cache`), else in CasADi's virtual machine.
An adiabatic real-gas launcher runs on the isentrope series, its rows outside
them on the exact model (see :class:`Shooter`).
"""
import functools

import numpy as np

from tpk_opt.compiled import cache, function_store
from tpk_opt.config.environment import PA_PER_BAR, STANDARD_GRAVITY
from tpk_opt.core.backend import call_arrays
from tpk_opt.designpath.discretisation import (
    N_INTERVALS,
    T_REF_S,
    first_crossing,
    hermite_midpoints,
    release_grid,
    time_grid,
)
from tpk_opt.designpath.graph import (
    RELEASE,
    ROW,
    batch_functions,
    partial_step_function,
    shooting_graph,
)
from tpk_opt.designpath.peaks import rk4_peaks
from tpk_opt.designpath.shot_results import ChargeSeries, ShotResult, Trajectories
from tpk_opt.gas import isentrope_series
from tpk_opt.model.dynamics import PHYSICAL, STATE
from tpk_opt.model.simulate import MAX_LAUNCH_TIME_S

NEWTON_TOL = 1e-11
NEWTON_MAX_ITER = 25
#: Below this residual a Newton step lands under NEWTON_TOL (quadratic convergence): with
#: ``confirm=False`` it is taken without evaluating the result (the caller's evaluation confirms).
FINAL_STEP_TOL = 3e-8
#: The fixed-opening Newton (:meth:`Shooter.solve` without the target) restarts a row whose residual
#: ``x(T)/L - 1`` is over :data:`RESTART_RESIDUAL` at these iterations where its trial trajectory
#: reaches the stroke (a start far from the exit: a scan's step count far from the row's own), a row
#: short of it looked at over :data:`RESTART_STRETCH` times its trial time (up to
#: :data:`RESTART_STRETCHES` times over); it gives up a row whose trajectory stalls short of the stroke.
RESTART_ITERATIONS, RESTART_RESIDUAL, RESTART_STRETCH, RESTART_STRETCHES = (0, 4, 8, 16), 1e-3, 4.0, 3


class Shooter:
    """Mapped evaluations of the RK4 shooting for many rows (one per geometry; use :func:`shooter_of`).

    An adiabatic real-gas launcher is integrated on the isentrope series (``series``, the default
    for it; :func:`tpk_opt.model.dynamics.series_rhs`), a tenth of the exact model's cost; a row whose
    launch leaves the series' domain (its results not finite) is evaluated again on the exact
    model, so every figure is the exact model's wherever the series do not hold.
    """

    def __init__(self, geometry, use_cache=True, n_intervals=N_INTERVALS, series=None):
        self.geometry = geometry
        #: True when the launches run on the isentrope series (exact model for rows outside them).
        self.series = geometry.gas.on_series if series is None else bool(series)
        #: Grid points as fractions of the launch time.
        self.tau = time_grid(n_intervals)
        self._exact = Shooter(geometry, use_cache, n_intervals, series=False) if self.series else None
        self._n_intervals = n_intervals
        self._maps = {}
        stored = function_store.load(geometry, n_intervals, self.series) if use_cache else None
        compiled = None if stored is None else cache.load_key(stored[1].get("compiled_names") or [],
                                                              stored[1].get("compiled_key"))
        #: True when the compiled functions were found through ``tpk-opt cache build``'s stored entry
        #: (nothing built or serialised for the key).
        self.loaded = compiled is not None
        if compiled is None:
            self.shoot, self.newton, self.exit = batch_functions(shooting_graph(geometry, n_intervals, self.series))
            #: The overload along a partial step (the peak between grid points); never compiled.
            self.partial_step = partial_step_function(geometry, self.series)
            self._series = ChargeSeries(isentrope_series.series_function() if self.series else None)
            if use_cache and stored is None:
                compiled = cache.load(lambda: self.functions, geometry.to_dict())
        else:
            self.partial_step = stored[0][0]
        #: True when the functions run as compiled C from the on-disk cache.
        self.compiled = compiled is not None and (self._exact is None or self._exact.compiled)
        if compiled is not None:
            self.shoot, self.newton, self.exit = compiled[:3]
            if self.series:
                self._series = ChargeSeries(compiled[3])

    @functools.cached_property
    def functions(self):
        """The batch functions the compiled cache stores, in a fixed order: :attr:`shoot`,
        :attr:`newton`, :attr:`exit`; on the series the same functions in their compiled form (see
        :meth:`~tpk_opt.gas.thermo.GasChoice.symbol_type`) and the series of a charge."""
        if not self.series:
            return [self.shoot, self.newton, self.exit]
        graph = shooting_graph(self.geometry, self._n_intervals, True, compiled=True)
        return batch_functions(graph) + [self._series.function]

    def store(self):
        """Store the key of the compiled library of :attr:`functions` and the (small, never compiled)
        partial step, serialised, under a key that needs nothing built (``tpk-opt cache build``); the
        exact model's too on the series. Returns the entry."""
        if self._exact is not None:
            self._exact.store()
        return function_store.save(self.geometry, self._n_intervals, self.series, [self.partial_step],
                                   {"compiled_key": cache.key(self.functions),
                                    "compiled_names": [f.name() for f in self.functions]})

    def _mapped(self, which, count):
        """The function ``which`` mapped over ``count`` rows (built once per count)."""
        key = (which, count)
        if key not in self._maps:
            if len(self._maps) >= 64:
                self._maps.pop(next(iter(self._maps)))
            self._maps[key] = getattr(self, which).map(count)
        return self._maps[key]

    def _call(self, which, *args):
        """The function ``which`` on numpy arrays of rows (columns of the last input, the rows'
        parameters), mapped over them; on the series, with each row's isentrope series, and the rows
        whose outputs are not all finite again on the exact model."""
        count = np.shape(args[-1])[1]
        if self._exact is None:
            return call_arrays(self._mapped(which, count), *args)
        out = call_arrays(self._mapped(which, count), *args[:-1], self._series.appended(np.asarray(args[-1], float)))
        blocks = [o.reshape(o.shape[0], count, -1) for o in out]  # (rows of an output, row, columns)
        bad = np.nonzero(~np.all([np.isfinite(b).all(axis=(0, 2)) for b in blocks], axis=0))[0]
        if bad.size:
            redo = self._exact._call(which, *(np.atleast_2d(a)[:, bad] for a in args))
            for b, r in zip(blocks, redo):
                b[:, bad, :] = r.reshape(r.shape[0], bad.size, -1)
        return [b.reshape(b.shape[0], -1) for b in blocks]

    def with_series(self, par):
        """The rows' parameters with their charges' isentrope series below (computed once per charge)."""
        return self._series.appended(par)

    def end_and_jacobian(self, w, par):
        """``(x(T), v(T))`` (2, R) and their Jacobian in ``(a, tau)`` (2, 2, R) for R rows."""
        end, jac = self._call("newton", w, par)
        return end.reshape(2, -1, order="F"), jac.reshape(2, 2, -1, order="F")

    def solve(self, openings, taus, par, target_speed=True, confirm=True):
        """Newton for all rows: ``x(T) = L`` and (if ``target_speed``) ``v(T) = v_t``.

        Returns ``(openings, taus, converged)``; with ``target_speed=False`` the
        openings are fixed and only the launch times move. Each iteration evaluates
        only the rows still live: a row without a finite step (it does not integrate)
        is given up at once, and so, with the openings fixed, is a row whose vehicle
        comes to rest short of the stroke (not converged: no exit). With
        ``confirm=False`` a row whose residual is under :data:`FINAL_STEP_TOL` takes its
        last (quadratically convergent) step unevaluated and counts as converged: the
        caller confirms it.
        """
        w = np.vstack([openings, taus]).astype(float)
        par = np.asarray(par, float)
        converged = np.zeros(w.shape[1], bool)
        live = np.arange(w.shape[1])  # rows still iterating: a converged row is left where it is
        for iteration in range(NEWTON_MAX_ITER):
            wl, pl = w[:, live], par[:, live]
            stroke, v_t = pl[ROW.stroke_m], pl[ROW.target_speed_mps]
            if target_speed:
                end, jac = self.end_and_jacobian(wl, pl)
            else:
                end, dx_dt = self._call("exit", wl, pl)
                end, dx_dt = end.reshape(2, -1, order="F"), dx_dt.ravel()
            r_x = end[0] / stroke - 1.0
            if target_speed:
                r_v = end[1] / v_t - 1.0
                a11, a12 = jac[0, 0] / stroke, jac[0, 1] / stroke
                a21, a22 = jac[1, 0] / v_t, jac[1, 1] / v_t
                det = a11 * a22 - a12 * a21
                with np.errstate(divide="ignore", invalid="ignore"):
                    d_a = (a22 * r_x - a12 * r_v) / det
                    d_t = (a11 * r_v - a21 * r_x) / det
                res = np.maximum(abs(r_x), abs(r_v))
            else:
                with np.errstate(divide="ignore", invalid="ignore"):
                    d_t = r_x / (dx_dt / stroke)
                d_a = np.zeros_like(d_t)
                res = abs(r_x)
            done = np.isfinite(res) & (res < NEWTON_TOL)
            last = np.isfinite(res) & (res < FINAL_STEP_TOL) & ~done if not confirm else np.zeros_like(done)
            converged[live[done | last]] = True
            if done.all():
                break
            ok = np.isfinite(d_a) & np.isfinite(d_t)
            # a row without a finite step (it does not integrate) would stay where it is: given up
            gave_up = ~ok
            # damped, bounded steps keep single shooting on the resolved branch
            d_a = np.where(ok, np.clip(d_a, -0.25, 0.25), 0.0)
            d_t = np.where(ok, np.clip(d_t, -0.5 * wl[1], 0.5 * wl[1]), 0.0)
            # still on its stops at T (a holdback that has not let go yet): a longer launch, up to the limit
            held = (self.geometry.holdback & (end[0] <= 0.0) & (end[1] <= 0.0)
                    & (wl[1] * T_REF_S * RESTART_STRETCH <= MAX_LAUNCH_TIME_S))
            d_t, gave_up = np.where(held, (1.0 - RESTART_STRETCH) * wl[1], d_t), gave_up & ~held
            if not target_speed:  # rows far from their exit restarted near it, rows that stall given up
                stalled, start = self._restart(wl, pl, r_x, end[1], ~done, iteration in RESTART_ITERATIONS)
                gave_up |= stalled
                d_t = np.where(np.isfinite(start), wl[1] - start, d_t)
            moving = ~done
            d_a, d_t = d_a[moving], d_t[moving]
            stepped = live[moving]
            w[0, stepped] = np.clip(w[0, stepped] - d_a, 1e-4, 1.5)
            w[1, stepped] = np.maximum(w[1, stepped] - d_t, 1e-3)
            live = live[moving & ~last & ~gave_up]
            if not live.size:
                break
        return w[0], w[1], converged

    def _restart(self, w, par, r_x, v_end, live, far_too):
        """``(stalled, start)`` per row of the fixed-opening Newton (:meth:`solve`; ``r_x``: the residual
        ``x(T)/L - 1``, ``v_end``: ``v(T)`` [m/s]): whether the row's trajectory on its trial grid moves
        backwards before it reaches the stroke (no launch time gives it an exit; looked at where the
        vehicle is short and not moving forward at ``T``), and, where ``far_too`` and the residual is
        over :data:`RESTART_RESIDUAL`, a new start [T_REF_S] (NaN: none): the time its trajectory
        first reaches the stroke (:func:`~tpk_opt.designpath.discretisation.first_crossing`), a row
        short of it looked at over :data:`RESTART_STRETCH` times its trial time (started where that
        one stalls, or at its end)."""
        far = live & (abs(r_x) > RESTART_RESIDUAL) & far_too
        rows = np.nonzero(live & (r_x < 0.0) & (v_end <= 0.0) | far)[0]
        stalled, start = np.zeros(len(r_x), bool), np.full(len(r_x), np.nan)
        short = far[rows] & (r_x[rows] < 0.0) & (v_end[rows] > 0.0)  # looked at over longer trial launches
        trial = w[1, rows] * np.where(short, RESTART_STRETCH, 1.0)
        look = np.arange(rows.size)
        for _ in range(RESTART_STRETCHES if rows.size else 0):
            at = rows[look]
            paths = self.trajectories(w[0, at], trial[look], par[:, at])
            states = paths.states
            t_exit, t_stall = first_crossing(self.grid(paths.release) * trial[look], states[STATE.x_m],
                                             states[STATE.v_mps], par[ROW.stroke_m, at])
            stalled[at] = np.isfinite(t_stall) & ~short[look]
            start[at] = np.where(far[at] & np.isfinite(t_exit), t_exit, np.where(short[look], t_stall, np.nan))
            again = short[look] & ~np.isfinite(start[at])  # neither reaches the stroke nor stalls: longer
            start[at[again]] = trial[look[again]]
            look = look[again]
            trial[look] *= RESTART_STRETCH
            if not look.size:
                break
        return stalled, start

    def trajectories(self, openings, taus, par):
        """The rows' :class:`Trajectories` on the grid (launch times ``taus`` [T_REF_S] given)."""
        w = np.vstack([openings, taus])
        out = self._call("shoot", w, par)
        count, nodes = w.shape[1], len(self.tau)
        states = out[0].reshape(len(PHYSICAL), count, nodes).transpose(0, 2, 1)
        n = out[1].reshape(count, nodes).T
        ndot = out[2].reshape(count, nodes).T
        release = out[3].reshape(-1, count) if len(out) > 3 else None
        times = self.grid(release) * taus[None, :] * T_REF_S
        return Trajectories(states, np.vstack([n, hermite_midpoints(n, ndot, times)]), n, ndot, release)

    def grid(self, release=None):
        """The grid points as fractions of the launch time: :attr:`tau` (N+1, 1), or with a holdback's
        ``release`` (:attr:`Trajectories.release`) the motion's per row (N+1, R),
        :func:`~tpk_opt.designpath.discretisation.release_grid`."""
        return self.tau[:, None] if release is None else release_grid(self.tau, release[RELEASE.tau])

    def figures(self, openings, taus, par):
        """The launches' figures as arrays (one entry per row), launch times solved first.

        Returns
        -------
        dict
            ``exits`` (bool), ``exit_speed_mps``, ``exit_time_s``, ``peak_overload_g``, ``peak_time_s``,
            ``peak_pressure_bar`` (NaN where the vehicle does not exit, but the peak overload).
        """
        par = np.asarray(par, float)
        openings = np.asarray(openings, float)
        _, taus, ok = self.solve(openings, np.asarray(taus, float), par, target_speed=False, confirm=False)
        states, _, n, ndot, release = self.trajectories(openings, taus, par)
        with np.errstate(invalid="ignore"):
            unconfirmed = np.nonzero(ok & ~(abs(states[STATE.x_m, -1, :] / par[ROW.stroke_m] - 1.0) < NEWTON_TOL))[0]
        if unconfirmed.size:  # the unevaluated last step fell short: finish those rows the usual way
            _, taus[unconfirmed], ok[unconfirmed] = self.solve(openings[unconfirmed], taus[unconfirmed],
                                                               par[:, unconfirmed], target_speed=False)
            redo = self.trajectories(openings[unconfirmed], taus[unconfirmed], par[:, unconfirmed])
            states[:, :, unconfirmed], n[:, unconfirmed], ndot[:, unconfirmed] = redo.states, redo.n, redo.ndot
            if release is not None:
                release[:, unconfirmed] = redo.release
        t_pk, n_pk = self.peaks(states, n, ndot, openings, taus, par, release)
        exits = ok & np.all(states[STATE.v_mps, 1:, :] >= 0, axis=0)
        return self.report(exits, states[STATE.v_mps, -1, :], taus * T_REF_S, n_pk, t_pk, par)

    def report(self, exits, exit_speed_mps, exit_time_s, peak_overload_g, peak_time_s, par):
        """The figures dict of :meth:`figures` from its arrays (the peak pressure is the chamber pressure
        that carries the vehicle's load and the friction at the peak overload, ``P_out + (n m g + F_f) /
        F_p``; every figure but the peak overload NaN where ``exits`` is False)."""
        force = (peak_overload_g * par[ROW.vehicle_mass_kg] * STANDARD_GRAVITY
                 + par[ROW.friction_force_n]) / self.geometry.piston_area_m2

        def where_exits(values):
            return np.where(exits, values, np.nan)

        return {"exits": exits, "exit_speed_mps": where_exits(exit_speed_mps),
                "exit_time_s": where_exits(exit_time_s), "peak_overload_g": peak_overload_g,
                "peak_time_s": where_exits(peak_time_s),
                "peak_pressure_bar": where_exits((par[ROW.pressure_out_pa] + force) / PA_PER_BAR)}

    def shots(self, openings, taus, par):
        """:class:`ShotResult` per row (``None`` where the vehicle does not exit), times solved first."""
        fig = self.figures(openings, taus, par)
        names = ("exit_speed_mps", "exit_time_s", "peak_overload_g", "peak_time_s", "peak_pressure_bar")
        return [ShotResult(*(float(fig[k][i]) for k in names)) if fig["exits"][i] else None
                for i in range(len(fig["exits"]))]

    def peaks(self, states, n, ndot, openings, taus, par, release=None):
        """``(t*, n*)`` arrays: the largest overload of each row's RK4 solution itself
        (:func:`tpk_opt.designpath.peaks.rk4_peaks`, on this shooter's partial step; with a holdback's
        ``release``, :attr:`Trajectories.release`, on the motion's grid)."""
        def partial_step(*args):
            return [v.ravel() for v in self._call("partial_step", *args)]

        return rk4_peaks(partial_step, self.grid(release), states, n, ndot, openings, taus, par)


#: RK4 intervals of the fine design path: rows far below the target, whose slow launch nearly comes
#: to rest and re-accelerates, where the exit speed is not monotone in the opening and the default
#: grid's error reaches 0.2-0.5 m/s (360 m of the default launcher, 0 ... 1000 steps: 0.02 m/s with
#: 64 intervals, 0.001 m/s with 128 at twice the cost; the gate allows 0.1 m/s from the best setting).
FINE_INTERVALS = 2 * N_INTERVALS


@functools.lru_cache(maxsize=8)
def shooter_of(geometry, fine=False):
    """The (memoised) :class:`Shooter` of a geometry: compiled C if the on-disk cache holds a
    verified entry for its functions, else CasADi's virtual machine; ``fine``: on
    :data:`FINE_INTERVALS` intervals."""
    return Shooter(geometry, n_intervals=FINE_INTERVALS) if fine else Shooter(geometry)


def compile_batch_functions(launcher, progress=None, fine=False):
    """Compile a launcher geometry's batch functions into the on-disk cache (synchronously).

    Parameters
    ----------
    launcher : Launcher
        Only its :attr:`~tpk_opt.config.params.Launcher.geometry` matters.
    progress : callable, optional
        Called with a line of text per stage.
    fine : bool
        Also the fine grid's (:data:`FINE_INTERVALS`: slow rows; about three times as long to compile).

    Returns
    -------
    pathlib.Path
        The default grid's cache entry.

    Raises
    ------
    tpk_opt.compiled.cache.CacheError
        No compiler, cache disabled or unwritable, compile failure.
    """
    geometry, entries = launcher.geometry, []
    for n_intervals in (N_INTERVALS, FINE_INTERVALS) if fine else (N_INTERVALS,):
        shooter = Shooter(geometry, use_cache=False, n_intervals=n_intervals)
        if shooter.series:  # the exact model's functions too: the rows outside the series run on them
            cache.build(shooter._exact.functions, geometry=geometry.to_dict(), progress=progress)
        entries.append(cache.build(shooter.functions, geometry=geometry.to_dict(), progress=progress))
        try:
            shooter.store()
        except OSError as exc:
            raise cache.CacheError(f"cannot write the compiled cache {cache.directory()} ({exc.strerror or exc})"
                                   ) from None
    shooter_of.cache_clear()
    return entries[0]


def runs_compiled(launcher, fine=False):
    """True when the launcher geometry's batch functions (``fine``: the fine grid's) run as compiled C."""
    return shooter_of(launcher.geometry, fine).compiled
