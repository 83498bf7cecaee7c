"""The one helper of tpk_opt's IPOPT problems: options, bounds by name, the outcome.

The three nonlinear programs (the setting per depth, :mod:`tpk_opt.optimiser.setting`; sizing,
:mod:`tpk_opt.sizing.problem`; the valve schedule, :mod:`tpk_opt.scheduling.ocp`) build their
CasADi expressions themselves and share the plumbing here: quiet IPOPT options with each problem's
tolerances, their variables and constraints as named blocks with bounds (never packed by index
arithmetic), and one solve that starts inside the bounds, turns an exception of IPOPT into a
:class:`~tpk_opt.core.errors.SolverError` and returns what IPOPT said (status, iterations, the
duals) without storing it.
"""
from dataclasses import dataclass

import casadi as ca
import numpy as np

from tpk_opt.core.errors import SolverError
from tpk_opt.core.interrupt import raise_if_received

#: IPOPT's return statuses that are a solution.
IPOPT_OK = ("Solve_Succeeded", "Solved_To_Acceptable_Level")
#: Every problem's IPOPT runs silent and without CasADi's evaluation warnings.
QUIET = {"ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes", "show_eval_warnings": False}


def ipopt_options(tol, acceptable_tol, max_iter, **ipopt):
    """Options of :func:`casadi.nlpsol` for IPOPT: quiet, with the given tolerances [-] and iteration
    limit, and any further IPOPT option by its own name (``mu_strategy="adaptive"``)."""
    return {**QUIET, "ipopt.tol": tol, "ipopt.acceptable_tol": acceptable_tol, "ipopt.max_iter": max_iter,
            **{f"ipopt.{key}": value for key, value in ipopt.items()}}


class Blocks:
    """Named blocks of a vector (an NLP's variables or its constraints) with their bounds.

    Examples
    --------
    >>> x = Blocks().add("opening", 1, 1e-4, 1.0).add("tau", 1, 0.5, 2.0)
    >>> x["tau"], x.lower.tolist()
    (slice(1, 2, None), [0.0001, 0.5])
    """

    def __init__(self):
        self._slices, self._lower, self._upper = {}, [], []

    def add(self, name, size, lower=-np.inf, upper=np.inf):
        """Append a block of ``size`` entries bounded by ``lower`` and ``upper`` (numbers or arrays)."""
        if name in self._slices:
            raise ValueError(f"block {name!r} is defined twice")
        start = self.size
        self._slices[name] = slice(start, start + int(size))
        self._lower.append(np.broadcast_to(np.asarray(lower, float), (int(size),)))
        self._upper.append(np.broadcast_to(np.asarray(upper, float), (int(size),)))
        return self

    def __getitem__(self, name):
        return self._slices[name]

    @property
    def size(self):
        """Entries in all blocks."""
        return sum(s.stop - s.start for s in self._slices.values())

    @property
    def lower(self):
        """Lower bounds of every entry (an array of :attr:`size`)."""
        return np.concatenate(self._lower) if self._lower else np.zeros(0)

    @property
    def upper(self):
        """Upper bounds of every entry (an array of :attr:`size`)."""
        return np.concatenate(self._upper) if self._upper else np.zeros(0)


@dataclass
class NlpOutcome:
    """What one IPOPT solve returned."""

    #: The solution (the last iterate when IPOPT did not converge).
    x: np.ndarray
    #: IPOPT's return status (``"Solve_Succeeded"``, ``"Infeasible_Problem_Detected"``, ...).
    status: str
    iterations: int
    #: The bounds' and constraints' multipliers (a warm start of a neighbouring problem).
    lam_x: np.ndarray
    lam_g: np.ndarray

    @property
    def success(self):
        """True when IPOPT's status is a solution (:data:`IPOPT_OK`)."""
        return self.status in IPOPT_OK


def solve(solver, what, variables, constraints, x0, p=None, duals=None):
    """One IPOPT solve of ``solver`` (a :func:`casadi.nlpsol`) within the blocks' bounds.

    Parameters
    ----------
    solver : casadi.Function
    what : str
        The problem's name in an error (``"the sizing problem"``).
    variables, constraints : Blocks
        The decision variables' and the constraints' bounds.
    x0 : array
        The start, moved into the variables' bounds.
    p : array, optional
        The problem's parameters.
    duals : (lam_x, lam_g), optional
        Multipliers to start from (a warm-started solver).

    Raises
    ------
    SolverError
        IPOPT raised (an evaluation error it could not recover from).
    """
    lbx, ubx = variables.lower, variables.upper
    args = dict(x0=np.clip(np.asarray(x0, float), lbx, ubx), lbx=lbx, ubx=ubx, lbg=constraints.lower,
                ubg=constraints.upper)
    if p is not None:
        args["p"] = p
    if duals is not None:
        args.update(lam_x0=duals[0], lam_g0=duals[1])
    try:
        sol = solver(**args)
    except RuntimeError as exc:
        raise_if_received()  # an interrupted solve is the signal, not a failure
        raise SolverError(f"IPOPT failed on {what}: {exc}") from None
    stats = solver.stats()
    return NlpOutcome(x=np.asarray(sol["x"]).ravel(), status=stats["return_status"],
                      iterations=int(stats.get("iter_count", -1)), lam_x=np.asarray(sol["lam_x"]).ravel(),
                      lam_g=np.asarray(sol["lam_g"]).ravel())


def ipopt(name, x, f, g, p=None, options=None):
    """``casadi.nlpsol(name, "ipopt", {x, p, f, g}, options)``: an IPOPT solver of the problem."""
    problem = {"x": x, "f": f, "g": g}
    if p is not None:
        problem["p"] = p
    return ca.nlpsol(name, "ipopt", problem, options or {})
