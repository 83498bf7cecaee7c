"""Where tpk_opt turns a CasADi error into a failure, an error that a signal caused is the signal
(issue 46: an interrupted solve or scan became a failed row or a result)."""
import pytest

from tpk_opt.core import interrupt
from tpk_opt.core.errors import SolverError
from tpk_opt.core.nlp import Blocks, solve


class _Failing:
    """A solver CasADi's signal check interrupted: it raises RuntimeError."""

    def __call__(self, **_):
        raise RuntimeError("Error in Function::call for 'valve_setting' [IpoptInterface]: interrupted")


def test_an_ipopt_failure_is_a_solver_error_without_a_signal_and_the_signal_with_one():
    variables, constraints = Blocks().add("x", 1, 0.0, 1.0), Blocks()
    interrupt.clear()
    with pytest.raises(SolverError, match="IPOPT failed on the problem"):
        solve(_Failing(), "the problem", variables, constraints, [0.5])
    interrupt.record(KeyboardInterrupt)
    try:
        with pytest.raises(KeyboardInterrupt):
            solve(_Failing(), "the problem", variables, constraints, [0.5])
    finally:
        interrupt.clear()
