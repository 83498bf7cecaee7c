"""The 1-D refinement says when it stops at its caps with intervals unjudged, as the 2-D one does
(issue 45: it stopped silently)."""
import warnings

import pytest

from tpk_opt import Launcher
from tpk_opt.core.errors import RefinementWarning
from tpk_opt.tables import refine
from tpk_opt.tables.table import build_table


@pytest.mark.slow  # CI's budget: the default suite runs in 2 minutes
def test_a_budget_that_cuts_the_refinement_short_is_said(monkeypatch):
    """The default launcher between 10 and 98 m every 44 m needs rows inserted (its midpoints miss the
    target by more than the tolerance); with no budget for them the refinement stops and says so."""
    monkeypatch.setattr(refine, "MIN_INSERTED", 0)
    monkeypatch.setattr(refine, "INSERTED_PER_ROW", 0)
    with pytest.warns(RefinementWarning, match=r"stopped at its budget of 0 inserted rows .* left unjudged"):
        table = build_table(Launcher.default(), depths_m=[10.0, 54.0, 98.0])
    assert len(table.rows) == 4  # the valve's saturation depth only, no interval judged (7 rows within the caps)


def test_a_refinement_that_ends_within_its_caps_says_nothing():
    with warnings.catch_warnings():
        warnings.simplefilter("error", RefinementWarning)
        table = build_table(Launcher.default(), depths_m=[10.0, 54.0, 98.0])
    assert len(table.rows) > 3  # the same grid, refined within its budget
