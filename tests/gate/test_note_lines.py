"""The gate's notes as a reader meets them: one line per kind of note, with the count and the depths
(issue 46: the 324 mm tube's check printed 88 identical notes before its verdict)."""
from types import SimpleNamespace

from tpk_opt.gate.check import CheckReport
from tpk_opt.gate.notes import one_line_per_kind


def _point(depth, note, kind="row"):
    return SimpleNamespace(depth_m=depth, kind=kind, notes=[note], violations=[])


def test_notes_that_differ_only_in_their_numbers_are_one_line_with_their_count_and_depths():
    same = [_point(d, f"judged against the best safe setting: none closer ({n} step counts searched)")
            for d, n in ((12.5, 18), (250.0, 62), (40.0, 27))]
    other = _point(60.0, "no safe setting: the carrier does not fire here")
    shown = one_line_per_kind([(p, p.notes[0]) for p in same + [other]])
    assert len(shown) == 2
    point, line = shown[0]
    assert point is None and line.startswith("3 points at 12.50 ... 250.00 m: judged against the best safe setting")
    assert "(18 step counts searched)" in line and "at row 12.50 m" in line
    assert shown[1] == (other, other.notes[0])


def test_every_note_is_shown_on_request_and_a_lone_note_keeps_its_point():
    points = [_point(10.0 + i, f"searched {i} step counts") for i in range(4)]
    report = CheckReport.__new__(CheckReport)
    report.points = points
    assert len(report.shown_notes()) == 1 and len(report.shown_notes(every=True)) == 4
    report.points = points[:1]
    assert report.shown_notes() == [(points[0], points[0].notes[0])]
