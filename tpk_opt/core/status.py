"""The vocabularies of the results' statuses, one per kind of result, and of the gate's points.

:class:`Status` is a valve setting's (a table row's): which case holds for a setting, a claim
``tpk-opt check`` verifies against its own re-simulation (see :mod:`tpk_opt.gate.claims`).
:class:`LaunchStatus` is a simulated launch's, :class:`ScheduleStatus` a valve schedule's and
:class:`DesignStatus` a launcher design's; :class:`PointKind` says what a point the gate judges
is. The values are strings (``Status.OK == "ok"``), so CSV and JSON files hold the plain words.
"""
import enum


class Words(enum.StrEnum):
    """A vocabulary of plain words (the statuses here, the gate's point kinds), shown as the words
    themselves (``'ok'``)."""

    def __repr__(self):
        return repr(self.value)


class Status(Words):
    """Status of a valve setting (a table row)."""

    #: The target exit speed is met within :data:`SPEED_TOLERANCE_MPS`, the overload under the limit.
    OK = "ok"
    #: The target needs more overload than allowed: the largest safe setting.
    OVERLOAD_LIMITED = "overload-limited"
    #: Even the fully open valve falls short of the target (its speed, under the limit).
    VALVE_LIMITED = "valve-limited"
    #: Even the most closed setting that still opens is too fast or over the limit.
    CLOSURE_LIMITED = "closure-limited"
    #: No whole motor step meets the target within the tolerance: the closest safe step.
    QUANTISATION_LIMITED = "quantisation-limited"
    #: No safe opening reaches the target, and the fastest safe one is none of the above.
    SPEED_LIMITED = "speed-limited"
    #: Even the fully open valve does not get the vehicle out of the tube: the row is at the open
    #: valve, or where that is over the overload limit at the most closed step that opens.
    NO_EXIT = "no-exit"
    #: Closed beyond the nominal optimum so that every tolerance corner stays under the limit.
    ROBUST_LIMITED = "robust-limited"
    #: No setting keeps every tolerance corner under the limit.
    ROBUST_INFEASIBLE = "robust-infeasible"
    #: No step count gets the vehicle out under the overload limit (every opening that exits is over
    #: it): *do not fire*. The row is at the most closed step that opens, which the carrier never
    #: applies: the firmware export returns its do-not-fire code at the row and at every depth (and
    #: air temperature) it interpolates from the row (:func:`withholds_fire`).
    NO_SAFE_SETTING = "no-safe-setting"
    #: The optimiser failed on this row (its message says how); never safe to use.
    SOLVER_FAILED = "solver-failed"


class PointKind(Words):
    """What a point ``tpk-opt check`` judges is (:attr:`tpk_opt.gate.check.CheckPoint.kind`)."""

    #: A row of the table, at its own steps.
    ROW = "row"
    #: The carrier's point halfway between two rows (or two columns' rows at one temperature).
    MIDPOINT = "midpoint"
    #: A millimetre of the carrier's path between two rows that its bound needs (:mod:`tpk_opt.gate.path`).
    PATH = "path"
    #: The centre of a cell of a 2-D table, at the carrier's bilinear steps.
    CELL_CENTRE = "cell-centre"
    #: A lattice point inside a cell of a 2-D table that the bound of its bilinear steps needs
    #: (:mod:`tpk_opt.gate.cells`).
    CELL_POINT = "cell-point"
    #: A tenth of a kelvin between two columns at a row depth that its bound needs.
    TEMPERATURE_POINT = "temperature-point"
    #: ``--every-step``: the shallowest and the deepest millimetre of a step count's run.
    STEP_SHALLOW = "step-shallow"
    STEP_DEEP = "step-deep"
    #: ``--every-step`` of a 2-D table: a corner that bounds a region of step counts and columns.
    STEP_BOUND = "step-bound"


class LaunchStatus(Words):
    """Status of one simulated launch (:class:`tpk_opt.model.launch_result.LaunchResult`)."""

    #: The vehicle left the tube.
    OK = "ok"
    #: It stopped or fell back before the stroke (or a holdback never let it go).
    NO_EXIT = "no-exit"


class ScheduleStatus(Words):
    """Status of a valve schedule (:class:`tpk_opt.scheduling.valve_schedule.ScheduleResult`)."""

    #: Solved, and the adaptive re-simulation agrees.
    OK = "ok"
    #: Under a limit the target is out of reach: the schedule comes closest.
    SPEED_LIMITED = "speed-limited"
    #: Solved, but the re-simulation disagrees (the message says by how much): not to be used.
    UNVERIFIED = "unverified"
    #: No schedule within the rate (and the limit) gets the vehicle out of the tube.
    INFEASIBLE = "infeasible"
    #: IPOPT failed (its status in the message).
    SOLVER_FAILED = "solver-failed"


class DesignStatus(Words):
    """Status of a launcher design (:class:`tpk_opt.sizing.outcome.DesignResult`)."""

    #: Solved, and every row of the table at the design is ``ok``.
    OPTIMAL = "optimal"
    #: Solved on the design path, but some row of the table at the design is not ``ok``.
    TABLE_SHORT = "table-short"
    #: No design within the bounds serves every depth.
    INFEASIBLE = "infeasible"


#: A setting meets the target when its exit speed is within this of it [m/s].
SPEED_TOLERANCE_MPS = 0.01
#: The table builder keeps every peak overload of its design path at least this far under the
#: limit [g], so that the design path's error (measured below 2e-3 g) cannot carry a row over
#: the limit in the gate's adaptive re-simulation.
OVERLOAD_MARGIN_G = 0.01


#: A point between rows whose design-path peak is over the builder's margin passes where rounding
#: to whole steps alone put it there: the carrier's interpolation before rounding is within the
#: margin, and its adaptive launch (the one ``tpk-opt check`` re-simulates) at least this far under
#: the limit [g]. Rounding can put the carrier one step more open than the point's own best (a step
#: is about 0.018 g near a 45 g limit, more than :data:`OVERLOAD_MARGIN_G`), and no number of
#: inserted rows removes it; this margin guards the gate's figures against another CasADi's last
#: digits (CVODES runs at a relative 1e-10).
INTERPOLATION_MARGIN_G = 0.001


def safe_limit_g(max_overload_g):
    """The largest design-path peak overload the builder accepts under a limit [g]."""
    return max_overload_g - OVERLOAD_MARGIN_G


def withholds_fire(weights, statuses):
    """Whether the carrier must not fire at a point between rows: the one do-not-fire rule.

    ``statuses`` are the rows the carrier interpolates from there (two along the depth, a cell's
    four in a 2-D table, or the one row at its own depth) and ``weights`` their weights in the
    interpolation at the point (zero where a row's setting does not enter: the far row of a point
    at a row's depth). The setting would come from a ``no-safe-setting`` row wherever that row's
    weight is not zero, and there the carrier does not fire (the firmware export,
    :mod:`tpk_opt.deliverables.firmware`, returns its do-not-fire code).
    """
    return any(w != 0 and s == Status.NO_SAFE_SETTING for w, s in zip(weights, statuses, strict=True))


def parse_status(text):
    """The :class:`Status` of a string, or ``None`` if it is not one."""
    try:
        return Status(text)
    except ValueError:
        return None
