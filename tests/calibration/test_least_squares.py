"""The fit's iteration on a toy problem: a step whose sensitivities cannot be integrated is rejected."""
import numpy as np
import pytest

from tpk_opt import InputError, Launcher
from tpk_opt.calibration import residuals
from tpk_opt.calibration.firings import Firing, Measurement
from tpk_opt.calibration.least_squares import levenberg_marquardt
from tpk_opt.calibration.residuals import Evaluation, FitProblem


class _Line:
    """Residuals ``(a - 2, 2 (a - 2))``; the Jacobian cannot be had at the first step the fit would take."""

    keys = ("a",)

    def __init__(self):
        self.refused = []

    def evaluate(self, values, jacobian=True):
        a = float(values[0])
        r = np.array([a - 2.0, 2.0 * (a - 2.0)])
        if jacobian and a != 1.0 and not self.refused:
            self.refused.append(a)
            raise InputError("firing at line 2: CVODES failed on the sensitivities (CV_ERR_FAILURE)")
        return Evaluation(r, np.array([[1.0], [2.0]]) if jacobian else None, [], [], r)


def test_a_step_without_sensitivities_is_rejected_not_a_crash():
    problem = _Line()
    sol = levenberg_marquardt(problem, np.array([1.0]), [(0.0, 5.0)])
    assert problem.refused and sol.converged and sol.values[0] == pytest.approx(2.0, abs=1e-9)
    assert sol.evaluation.jacobian is not None


def test_a_cvodes_failure_of_the_sensitivities_is_an_input_error_naming_the_firing(monkeypatch):
    def fail(*args, **kwargs):
        raise RuntimeError('Error in Function::call for \'fsens9\': CVode returned "CV_ERR_FAILURE". Consult ...')

    monkeypatch.setattr(residuals, "figure_derivatives", fail)
    firing = Firing(7, 5.0, measured={"exit_speed_mps": Measurement(20.0)})
    with pytest.raises(InputError, match=r"^firing at line 7: CVODES failed on the sensitivities \(CV_ERR_FAILURE\)$"):
        FitProblem(Launcher.default(), [firing], ("friction_force_n",)).evaluate([100.0])
