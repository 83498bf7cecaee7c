"""When a table's refinement stops short of its end, and what it says then: one policy for the three.

The depth refinement (:func:`tpk_opt.tables.refine.refine`, by midpoints), the judgement of the
carrier's stairs (:func:`tpk_opt.tables.refine_stairs.refine_depths`) and the 2-D refinement between
temperature columns (:func:`tpk_opt.tables.refine_2d.refine_2d`) each repeat a round (a level of the
bisection, a round of stairs, a round between columns) until nothing fails, within two caps: rounds
at most (:meth:`StopPolicy.rounds`) and insertions at most (:meth:`StopPolicy.admit`, what the
budget still has room for). Where one stops at a cap with something left (points failing, or
intervals and rows not judged again) it gives one :class:`~tpk_opt.core.errors.RefinementWarning`
naming the refinement, the cap, how many are left and the first of them; the table is still written,
and ``tpk-opt check`` judges it (the CLI prints the warning as ``tpk-opt: warning: ...``). Nothing
left, nothing said.
"""
import sys
import warnings
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from types import FrameType

from tpk_opt.core.errors import RefinementWarning

#: The places left that a warning names (then "...").
SHOWN = 3


@dataclass
class StopPolicy:
    """One refinement's caps and the warning where it stops at one.

    ``name`` names the refinement in the warning ("the depth refinement"); ``max_rounds`` its rounds
    at most, each a ``round_word`` ("level", "round"); ``budget`` its insertions at most, in
    ``budget_words`` ("inserted rows (4 per requested row, at least 20)"). ``turned_away`` holds what
    :meth:`admit` had no room for."""

    name: str
    max_rounds: int
    round_word: str
    budget: int
    budget_words: str
    turned_away: list = field(default_factory=list)

    def rounds(self) -> range:
        """The rounds the refinement may run (``for round_no in policy.rounds(): ...``, ``else``: out of rounds)."""
        return range(self.max_rounds)

    def admit(self, wanted: Sequence, spent: int) -> list:
        """The first of ``wanted`` that the budget still has room for, ``spent`` of it used; the rest is
        kept in :attr:`turned_away`."""
        wanted = list(wanted)
        room = max(self.budget - spent, 0)
        self.turned_away += wanted[room:]
        return wanted[:room]

    def at_rounds(self, left: int, what: str, where: Iterable[str] = ()) -> None:
        """Out of rounds with ``left`` ``what`` (e.g. "interval(s) not judged again") at ``where``."""
        self._said(f"stopped at its limit of {self.max_rounds} {self.round_word}(s) with", left, what, where)

    def at_budget(self, left: int, what: str, where: Iterable[str] = ()) -> None:
        """Out of budget with ``left`` ``what`` at ``where``."""
        self._said(f"stopped at its budget of {self.budget} {self.budget_words} with", left, what, where)

    def at_nothing_to_insert(self, left: int, what: str, where: Iterable[str] = ()) -> None:
        """Nothing left that it may insert (its budget spent, or what fails already as fine as it may split)
        with ``left`` ``what`` still failing at ``where``."""
        self._said(f"stopped with nothing left to insert (at most {self.budget} {self.budget_words}) and", left,
                   what, where)

    def _said(self, how: str, left: int, what: str, where: Iterable[str]) -> None:
        if not left:
            return
        places = list(where)
        shown = ", ".join(places[:SHOWN]) + (", ..." if len(places) > SHOWN else "")
        warnings.warn(f"{self.name} {how} {left} {what}{f' ({shown})' if shown else ''}; tpk-opt check judges the "
                      "table", RefinementWarning, stacklevel=_caller_outside_the_room())


def _caller_outside_the_room() -> int:
    """The ``stacklevel`` of :meth:`StopPolicy._said`'s warning that names the first caller outside
    ``tpk_opt.tables`` (the line that built the table: ``build_table(...)``, the CLI's), however deep
    the refinement that stopped."""
    frame: FrameType | None = sys._getframe(2)  # _said's frame is level 1
    level = 2
    while frame is not None and frame.f_globals.get("__name__", "").startswith("tpk_opt.tables."):
        frame, level = frame.f_back, level + 1
    return level


def depths_m(depths: Iterable[float]) -> list[str]:
    """Depths [m] as a warning names them (whole millimetres)."""
    return [f"{d:.3f} m" for d in depths]


def intervals_m(pairs: Iterable[tuple[float, float]]) -> list[str]:
    """Intervals ``(a, b)`` of depths [m] as a warning names them."""
    return [f"{a:.3f}-{b:.3f} m" for a, b in pairs]
