"""The vocabularies of the calibration room's outcomes: a fit's and a plan's.

They are words of their own (a fit is ``misfit`` or ``at-bound``, never ``overload-limited``), on the
:class:`~tpk_opt.core.status.Words` base of the table statuses: the values are strings
(``FitStatus.OK == "ok"``), so the JSON, CSV and text outputs hold the plain words.
"""
from tpk_opt.core.status import Words


class FitStatus(Words):
    """Status of a fit (:class:`tpk_opt.calibration.calibrate.CalibrationResult`, a variant of
    :func:`tpk_opt.calibration.compare.compare`)."""

    #: Converged, identifies every key and honours every firing's outcome.
    OK = "ok"
    #: Converged, but chi-squared is far beyond its degrees of freedom (``p < MISFIT_P``): not to be
    #: trusted.
    MISFIT = "misfit"
    #: Converged, but a key is held at a bound of the search (no interval for it): not to be trusted.
    AT_BOUND = "at-bound"
    #: The firings do not identify every key (a combination of them at most): failed.
    NOT_IDENTIFIABLE = "not-identifiable"
    #: The fit contradicts a firing's outcome (a vehicle that left the tube, or did not): failed.
    OUTCOME_VIOLATED = "outcome-violated"
    #: The least squares did not converge: failed.
    NOT_CONVERGED = "not-converged"


#: A fit's verdict, not its failure: converged, but not to be trusted (what ``--compare`` compares).
VERDICTS = frozenset({FitStatus.MISFIT, FitStatus.AT_BOUND})
#: The statuses of a fit that converged to values (``ok`` or a verdict).
FITTED = frozenset({FitStatus.OK}) | VERDICTS


class PlanStatus(Words):
    """Status of a planned campaign (:class:`tpk_opt.calibration.plan.PlanResult`)."""

    #: The planned firings (with those already made) identify every key.
    OK = "ok"
    #: They do not: some key's predicted standard error is not given.
    NOT_IDENTIFIABLE = "not-identifiable"


