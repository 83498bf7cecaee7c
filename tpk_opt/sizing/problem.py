"""The sizing NLP: one launcher design for every depth of a range at once (multi-scenario).

Decision ``x = (z, a_1..a_J, tau_1..tau_J, [tau_jc], [e])``: the free design
values as multiples ``z`` of the launcher's own, one valve opening ``a_j`` and
one launch time ``T_j = tau_j T_REF_S`` per depth, with ``--robust`` one launch
time per depth and tolerance corner (the corner keeps its depth's opening),
and for the ``peak_overload_g`` objective an epigraph variable ``e``::

    minimise    the objective (a free value / the stored air mass / e)
    subject to  x_j(T_j) = L,  v_j(T_j) = v_target               (every depth)
                x_jc(T_jc) = L                                     (every corner)
                n <= n_safe (or n <= e n_safe) at every grid point and Hermite
                midpoint of every launch                           (the limit)
                MIN_OPENING <= a_j <= 1,  z within its bounds

Every launch is the design path's RK4 shooting (:mod:`tpk_opt.designpath.discretisation`)
of the same model (:mod:`tpk_opt.model.dynamics`), here with the valve's full-open
area and the two volumes as inputs of the graph instead of constants
(:func:`sized_scenario`); the charge pressure and the stroke are already
parameters of a row. One scenario function is mapped over all launches, so
the NLP is built once, with exact first and second derivatives.

When IPOPT cannot meet every depth, a relaxed problem (the target speed as a
least-squares objective instead of a constraint, the limit kept) says how
close the best design of the bounds comes at each depth.
"""
import dataclasses
import functools
from dataclasses import dataclass

import casadi as ca
import numpy as np

from tpk_opt.config.environment import PA_PER_BAR, STANDARD_GRAVITY
from tpk_opt.core.backend import NamedIndex
from tpk_opt.core.nlp import Blocks, ipopt, ipopt_options, solve
from tpk_opt.core.status import safe_limit_g
from tpk_opt.designpath.discretisation import N_INTERVALS, overload_points
from tpk_opt.designpath.graph import ROW, SCALE_REFERENCE, columns, holdback, ramp_corner, rk4_launch, row_inputs
from tpk_opt.gas.thermo import stored_air_kg
from tpk_opt.model.dynamics import (
    PARAMETERS,
    STATE,
    STATES,
    acceleration,
    held,
    initial_state,
    motion_margin,
    rhs,
)
from tpk_opt.model.launch_model import state_scale
from tpk_opt.optimiser.setting import MIN_OPENING

#: The launcher values a design may change (configuration keys, user units).
DESIGN_KEYS = ("valve_area_max_mm2", "cylinder_pressure_bar", "cylinder_volume_m3", "chamber_volume_m3", "stroke_m")
#: The size entering the geometry of a sized scenario (SI units).
SIZE = NamedIndex(("valve_area_max_m2", "cylinder_volume_m3", "chamber_volume_m3"))
#: Threads that evaluate the launches of the NLP (and their derivatives) in parallel.
MAP_THREADS = 2
#: Launch times may range over these multiples of T_REF_S.
TAU_BOUNDS = (1e-3, 100.0)
#: IPOPT on hundreds of variables (a size, and per launch an opening and a launch time).
IPOPT_OPTIONS = ipopt_options(tol=1e-10, acceptable_tol=1e-8, max_iter=400, mu_strategy="adaptive")
#: Weight of ``|z - z_start|^2`` beside the squared relative speed misses of the relaxed problem: it
#: picks, of the designs that meet every depth, one near the start (a start for the design solve).
PROXIMAL_WEIGHT = 1e-8


def sized_scenario(geometry, n_intervals=N_INTERVALS):
    """``(w, par, size) -> (x(T), v(T), n at the constraint points)``: one launch of the design path
    with the launcher's size ``size`` (:data:`SIZE`, SI) an input (built once for every geometry that
    differs from this one only in its size)."""
    unsized = dataclasses.replace(geometry, valve_area_max_mm2=1.0, cylinder_volume_m3=1.0, chamber_volume_m3=1.0)
    return _sized_scenario(unsized, n_intervals)


@functools.lru_cache(maxsize=4)
def _sized_scenario(geometry, n_intervals):
    # the launch's functions with the size an input: the model parameters and the size in one vector
    n_par = len(PARAMETERS)
    s, p_size = ca.SX.sym("s", len(STATES)), ca.SX.sym("p_size", n_par + len(SIZE))
    p, size = p_size[:n_par], p_size[n_par:]
    # the geometry with its two volumes the size's symbols (every other value its own)
    sized = dataclasses.replace(geometry, cylinder_volume_m3=size[SIZE.cylinder_volume_m3],
                                chamber_volume_m3=size[SIZE.chamber_volume_m3])
    f = ca.vertcat(*rhs(sized, s, p))
    n = acceleration(sized, s, p) / STANDARD_GRAVITY
    ode = ca.Function("ode_sized", [s, p_size], [f])
    overload = ca.Function("overload_sized", [s, p_size], [n, ca.jtimes(n, s, f)])
    initial = ca.Function("initial_sized", [p_size], [ca.vertcat(*initial_state(sized, p))])
    # the states scaled by the sized launcher's own charge (RK4 is invariant under the scaling)
    scale_of = ca.Function("scale_sized", [size], [ca.vertcat(*state_scale(sized, *SCALE_REFERENCE))])

    sym = geometry.gas.symbol_type()
    y, q = sym.sym("y", len(STATES)), sym.sym("q", n_par + 1 + len(SIZE))
    q_p, q_h, q_size = q[:n_par], q[n_par], q[n_par + 1:]
    scaled = ca.Function("ode_sized_scaled", [y, q],
                         [q_h * ode(y * scale_of(q_size), ca.vertcat(q_p, q_size)) / scale_of(q_size)])

    size_in = sym.sym("size", len(SIZE))
    w, par, p_row, q_row = row_inputs(geometry, size_in[SIZE.valve_area_max_m2])
    p_sized, q_sized = ca.vertcat(p_row, size_in), ca.vertcat(q_row, size_in)
    hold = None
    if geometry.holdback:  # as the design path: the hold marched, the motion on the grid from the release
        g = motion_margin(sized, s, p)
        margin_of = ca.Function("margin_sized", [s, p_size], [g, ca.jtimes(g, s, ode(s, ca.vertcat(held(p), size)))])
        hold = holdback(margin_of, scale_of(size_in), p_sized, q_sized, q_row[-1])
    states, n_grid, ndot, release = rk4_launch(scaled, initial(p_sized), q_sized, scale_of(size_in), overload,
                                               p_sized, n_intervals, ramp_corner(geometry, w, p_row), hold)
    return ca.Function("tpk_sized_scenario", [w, par, size_in],
                       [states[STATE.x_m, -1], states[STATE.v_mps, -1], overload_points(n_grid, ndot, w[1], release)],
                       ["w", "par", "size"], ["x_end_m", "v_end_mps", "overload_g"])


@dataclass
class SizingSolution:
    """IPOPT's answer to a sizing NLP (see :class:`SizingProblem`)."""

    success: bool
    ipopt_status: str
    iterations: int
    #: Design values by key (user units), the free ones solved, the others the launcher's.
    values: dict
    openings: np.ndarray
    taus: np.ndarray
    #: Exit speed [m/s] and largest constraint-point overload [g] per depth (nominal).
    speeds_mps: np.ndarray
    peaks_g: np.ndarray
    #: Largest overload per depth over every launch of the depth (its corners with --robust) [g].
    worst_g: np.ndarray
    #: The decision vector (a start for another solve).
    x: np.ndarray


class SizingProblem:
    """The multi-scenario sizing NLP of one launcher, free keys, objective and set of launches.

    Parameters
    ----------
    launcher : Launcher
        The base design (its values are the start and the unit of ``z``).
    free : sequence of str
        Keys of :data:`DESIGN_KEYS` the NLP may change.
    objective : str
        A free key, ``"air_mass_kg"`` or ``"peak_overload_g"``.
    nominal_rows : list of RowParameters
        One per depth, at the base launcher.
    corner_rows : list of list of RowParameters, optional
        Per depth, the tolerance corners (robust designs).
    """

    def __init__(self, launcher, free, objective, nominal_rows, corner_rows=None):
        self.launcher, self.free, self.objective = launcher, tuple(free), objective
        self.depths = len(nominal_rows)
        corners = corner_rows or [[] for _ in nominal_rows]
        self.corner_counts = [len(c) for c in corners]
        launches = list(nominal_rows) + [r for c in corners for r in c]
        self.owner = np.array(list(range(self.depths)) + [j for j, c in enumerate(corners) for _ in c])
        count, n_corner = len(launches), len(launches) - self.depths
        base = {k: float(getattr(launcher, k)) for k in DESIGN_KEYS}

        z = ca.MX.sym("z", len(self.free))
        a, tau, tau_c = ca.MX.sym("a", self.depths), ca.MX.sym("tau", self.depths), ca.MX.sym("tau_c", n_corner)
        e = ca.MX.sym("e", 1 if objective == "peak_overload_g" else 0)
        values = {k: base[k] * z[self.free.index(k)] if k in self.free else base[k] for k in DESIGN_KEYS}
        self._values = ca.Function("values", [z], [ca.vertcat(*[values[k] for k in DESIGN_KEYS])])
        size = ca.vertcat(values["valve_area_max_mm2"] * 1e-6, values["cylinder_volume_m3"],
                          values["chamber_volume_m3"])
        par0 = columns(launches)
        shift_p10 = np.zeros_like(par0)
        shift_p10[ROW.cylinder_pressure_pa] = 1.0
        shift_l = np.zeros_like(par0)
        shift_l[ROW.stroke_m] = 1.0
        stroke = values["stroke_m"]
        par = (ca.DM(par0) + ca.DM(shift_p10) * ((values["cylinder_pressure_bar"] - base["cylinder_pressure_bar"])
                                                 * PA_PER_BAR)
               + ca.DM(shift_l) * (stroke - base["stroke_m"]))
        openings = a[self.owner.tolist()] if count > self.depths else a
        w = ca.vertcat(ca.reshape(openings, 1, count), ca.reshape(ca.vertcat(tau, tau_c), 1, count))
        launches_map = sized_scenario(launcher.geometry).map(count, "thread", MAP_THREADS)
        x_end, v_end, n_pts = launches_map(w, par, ca.repmat(size, 1, count))
        limit = ca.DM([[safe_limit_g(r.max_overload_g) for r in launches]])
        v_t = ca.DM([r.target_speed_mps for r in nominal_rows])
        overload = n_pts / ca.repmat(limit, n_pts.shape[0], 1)
        overload = overload - (e if objective == "peak_overload_g" else 1.0)
        speed = v_end[:self.depths].T / v_t - 1.0
        self.x = ca.vertcat(z, a, tau, tau_c, e)
        self.g = ca.vertcat((x_end / stroke - 1.0).T, speed, ca.vec(overload))
        self._figures = ca.Function("figures", [self.x], [v_end, n_pts])
        self.objective_expr = self._objective(objective, values, z, e)
        self.z_ref = ca.MX.sym("z_ref", len(self.free))
        self._miss = ca.sumsqr(speed) + PROXIMAL_WEIGHT * ca.sumsqr(z - self.z_ref)
        self._solvers = {}

    def _objective(self, objective, values, z, e):
        if objective == "peak_overload_g":
            return e
        if objective == "air_mass_kg":
            la = self.launcher
            mass = stored_air_kg(la.geometry, values["cylinder_pressure_bar"] * PA_PER_BAR, la.air_temperature_k,
                                 values["cylinder_volume_m3"])
            return mass / stored_air_kg(la.geometry, la.cylinder_pressure_pa, la.air_temperature_k,
                                        la.cylinder_volume_m3)
        return z[self.free.index(objective)]

    def solver(self, relaxed):
        """IPOPT on the problem, built once; ``relaxed``: the target speed a least-squares objective
        instead of a constraint (plus a small pull towards the start's design values)."""
        if relaxed not in self._solvers:
            f = self._miss if relaxed else self.objective_expr
            self._solvers[relaxed] = ipopt("tpk_sizing_relaxed" if relaxed else "tpk_sizing", self.x, f, self.g,
                                           p=self.z_ref, options=IPOPT_OPTIONS)
        return self._solvers[relaxed]

    def solve(self, z_bounds, x0, relaxed=False):
        """One IPOPT solve from ``x0``; ``z_bounds`` ``(lo, hi)`` arrays of multiples of the base values.

        Raises
        ------
        SolverError
            IPOPT raised (an evaluation error it could not recover from).
        """
        nd, nc = self.depths, sum(self.corner_counts)
        variables = self.variables(z_bounds)
        n_over = self.g.numel() - (nd + nc) - nd
        speed = (-np.inf, np.inf) if relaxed else (0.0, 0.0)
        constraints = (Blocks().add("exit", nd + nc, 0.0, 0.0).add("speed", nd, *speed)
                       .add("overload", n_over, -np.inf, 0.0))
        x0 = np.asarray(x0, float)
        z0 = np.clip(x0[variables["z"]], variables.lower[variables["z"]], variables.upper[variables["z"]])
        out = solve(self.solver(relaxed), "the sizing problem", variables, constraints, x0, p=z0)
        x = out.x
        v_end, n_pts = self._figures(x)
        v_end, peaks = np.asarray(v_end).ravel(), np.asarray(n_pts).max(axis=0)
        worst = np.array([peaks[self.owner == j].max() for j in range(nd)])
        values = dict(zip(DESIGN_KEYS, np.asarray(self._values(x[variables["z"]])).ravel().tolist()))
        return SizingSolution(
            success=out.success, ipopt_status=out.status, iterations=out.iterations, values=values,
            openings=x[variables["opening"]], taus=x[variables["tau"]], speeds_mps=v_end[:nd], peaks_g=peaks[:nd],
            worst_g=worst, x=x)

    def variables(self, z_bounds):
        """The decision variables' blocks: the free values ``z`` (multiples of the base values, within
        ``z_bounds``), the depths' openings, the launch times (depths, then corners) [T_REF_S], and
        the largest overload as a fraction of the limit when it is the objective."""
        nd, nc = self.depths, sum(self.corner_counts)
        return (Blocks().add("z", len(self.free), z_bounds[0], z_bounds[1]).add("opening", nd, MIN_OPENING, 1.0)
                .add("tau", nd + nc, *TAU_BOUNDS).add("e", 1 if self.objective == "peak_overload_g" else 0, 0.0, 1.0))

    def start(self, z0, openings, taus, corner_taus):
        """The decision vector of a start (``z0`` multiples; per depth opening and launch time [T_REF_S])."""
        e0 = [1.0] if self.objective == "peak_overload_g" else []
        return np.concatenate([z0, openings, taus, corner_taus, e0])

