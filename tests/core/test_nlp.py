"""The shared IPOPT helper: bounds by name, the outcome, errors (on problems with known answers)."""
import casadi as ca
import numpy as np
import pytest

from tpk_opt.core.errors import SolverError
from tpk_opt.core.nlp import Blocks, ipopt, ipopt_options, solve


def test_blocks_name_their_slices_and_bounds():
    b = Blocks().add("z", 2, [0.5, 0.1], 2.0).add("tau", 3, 1e-3, 100.0).add("e", 0, 0.0, 1.0)
    assert (b["z"], b["tau"], b["e"], b.size) == (slice(0, 2), slice(2, 5), slice(5, 5), 5)
    assert b.lower.tolist() == [0.5, 0.1, 1e-3, 1e-3, 1e-3]
    assert b.upper.tolist() == [2.0, 2.0, 100.0, 100.0, 100.0]
    with pytest.raises(ValueError, match="'z' is defined twice"):
        b.add("z", 1)


def test_a_bound_constrained_problem_has_its_analytic_solution():
    """min (x - 2)^2 + (y - p)^2 s.t. x + y <= 1, 0 <= x <= 10: for p = 0 the constraint binds at
    x = 1.5, y = -0.5 (Lagrange: 2(x - 2) = 2(y - p) = -lambda, lambda = 1)."""
    x = ca.SX.sym("x", 2)
    p = ca.SX.sym("p")
    solver = ipopt("t", x, (x[0] - 2) ** 2 + (x[1] - p) ** 2, x[0] + x[1], p=p,
                   options=ipopt_options(tol=1e-12, acceptable_tol=1e-9, max_iter=50))
    variables = Blocks().add("x", 1, 0.0, 10.0).add("y", 1)
    constraints = Blocks().add("sum", 1, -np.inf, 1.0)
    out = solve(solver, "the test problem", variables, constraints, [20.0, 0.0], p=0.0)  # start moved into bounds
    assert out.success and out.status == "Solve_Succeeded" and out.iterations > 0
    assert out.x == pytest.approx([1.5, -0.5], abs=1e-7)  # the interior point stops 5e-9 inside
    assert out.lam_g == pytest.approx([1.0], abs=1e-6)


def test_an_iteration_limit_is_a_status_not_a_solution():
    x = ca.SX.sym("x")
    solver = ipopt("t", x, (x - 3) ** 4, x, options=ipopt_options(tol=1e-14, acceptable_tol=1e-14, max_iter=1))
    out = solve(solver, "the test problem", Blocks().add("x", 1), Blocks().add("g", 1), [0.0])
    assert out.status == "Maximum_Iterations_Exceeded" and not out.success


def test_an_evaluation_error_is_a_solver_error_naming_the_problem():
    x = ca.MX.sym("x")
    failing = ca.Function("f", [x], [ca.sqrt(x)])
    solver = ipopt("t", x, failing(x), x, options={**ipopt_options(tol=1e-8, acceptable_tol=1e-6, max_iter=5),
                                                   "error_on_fail": True})
    with pytest.raises(SolverError, match="IPOPT failed on the test problem"):
        solve(solver, "the test problem", Blocks().add("x", 1, -2.0, -1.0), Blocks().add("g", 1), [-1.5])
