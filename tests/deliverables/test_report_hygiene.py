"""The review report and the figures as a new user meets them (issue 46): each violation on the panel of
its own quantity, a failing row marked in the rows table, a PASS badge that says which rows fall short of
the target, depth labels at their rows' own points (a 324 mm tube whose deep rows lie where shallow ones
do), and the Monte Carlo figure's operating point as a depth in metres."""
import re
from types import SimpleNamespace

import matplotlib

matplotlib.use("Agg")

import numpy as np  # noqa: E402
import pytest  # noqa: E402
from conftest import SHIPPED_TABLE, edit_csv  # noqa: E402

from tpk_opt import Launcher, read_table  # noqa: E402
from tpk_opt.deliverables import plotting  # noqa: E402
from tpk_opt.deliverables.report import report_html  # noqa: E402
from tpk_opt.gate.check import CheckPoint, CheckReport, check_table  # noqa: E402

#: The module's checks share their launches (tests/conftest.py's shared_launches).
pytestmark = pytest.mark.usefixtures("shared_launches")


def _marks(ax, label="violation"):
    """The (x, y) of the points drawn with ``label`` on ``ax`` (data coordinates)."""
    return [(float(x), float(y)) for line in ax.get_lines() if line.get_label() == label
            for x, y in zip(line.get_xdata(), line.get_ydata())]


def _point(kind, depth, speed, peak, violations):
    return CheckPoint(kind, depth, 5.0, 100, 20.0, speed, peak, violations=violations)


def test_each_violation_is_drawn_on_the_panel_of_its_own_quantity():
    report = CheckReport([
        _point("row", 10.0, 18.0, 69.0, ["exit speed 18.000 m/s misses the target 18.9 m/s by -0.900 m/s "
                                         "(tolerance 0.1)"]),
        _point("midpoint", 15.0, 18.9, 71.0, ["peak overload 71.000 g exceeds the limit 70 g by 1.000 g"]),
        _point("row", 20.0, None, 12.0, ["status valve-limited: no exit: the vehicle does not leave the tube, but "
                                         "the gate's search finds a safe setting here: 10 steps"]),
        _point("row", 30.0, 18.9, 50.0, []),
    ], [], 70.0, 18.9, 0.1)
    fig, (ax_n, ax_v) = plotting.plot_check(report)
    assert _marks(ax_n) == [(15.0, 71.0)]  # the speed violation at 69 g is not an overload violation
    assert _marks(ax_v) == [(10.0, 18.0)]
    [(x, y)] = _marks(ax_v, "violation: no exit")  # drawn at the panel's foot (axes fraction), at its depth
    assert x == 20.0 and 0 < y < 0.1
    plotting.plt.close(fig)


@pytest.fixture(scope="module")
def tampered(launcher, tmp_path_factory):
    """The shipped table with its first row's stated exit speed made 19.5 m/s (a speed violation at
    33 g), checked (rows and midpoints), and its report."""
    path = edit_csv(SHIPPED_TABLE, tmp_path_factory.mktemp("tampered") / "t.csv", lambda h, rows: (h, [
        [c if h[j] != "exit_speed_mps" or i else "19.5" for j, c in enumerate(r)] for i, r in enumerate(rows)]))
    table = read_table(path)
    check = check_table(table, launcher, midpoints_only=True)
    return table, check, report_html(table, launcher, check, "the embedded defaults", "t.csv")


def test_a_failing_rows_speed_claim_is_drawn_on_the_speed_panel(tampered):
    _, check, _ = tampered
    [bad] = [p for p in check.points if not p.passed]
    assert bad.kind == "row" and all(v.startswith("stated exit_speed_mps") for v in bad.violations)
    fig, (ax_n, ax_v) = plotting.plot_check(check)
    assert _marks(ax_n) == [] and _marks(ax_v) == [(bad.depth_m, bad.exit_speed_mps)]
    plotting.plt.close(fig)


def test_the_failing_row_is_marked_in_the_rows_table(tampered):
    table, check, text = tampered
    body = text.split("<table class=rows>", 1)[1].split("</table>", 1)[0]
    rows = re.findall(r"<tr([^>]*)>(.*?)</tr>", body)[1:]
    assert len(rows) == len(table.rows)
    failing = [i for i, (attrs, _) in enumerate(rows) if 'class="fail"' in attrs]
    assert failing == [0]
    assert "stated exit_speed_mps" in rows[0][0]  # the row says why (its title)
    assert 'class="flag"' in rows[-1][0]  # a valve-limited row that passes keeps its flag


def test_the_pass_badge_says_which_rows_fall_short_of_the_target(launcher):
    table = read_table(SHIPPED_TABLE)
    check = check_table(table, launcher)
    text = report_html(table, launcher, check, "the embedded defaults", "default.csv")
    [badge] = re.findall(r'<p class="verdict ([^"]*)">(.*?)</p>', text)
    assert badge == ("pass short", "check: PASS: 1 row short of the target, valve-limited")
    assert "99.353 m: valve-limited, 18.556 m/s, 0.344 m/s short of 18.9 m/s" in text


def test_the_badge_of_a_table_whose_rows_all_meet_the_target_says_pass(launcher):
    table = read_table(SHIPPED_TABLE)
    from tpk_opt.config.tablefile import Table
    ok = Table(table.meta, [r for r in table.rows if r["status"] == "ok"])
    check = CheckReport([], [], 70.0, 18.9, 0.1)
    text = report_html(ok, launcher, check, "the embedded defaults", "ok.csv")
    assert re.findall(r'<p class="verdict ([^"]*)">(.*?)</p>', text) == [("pass", "check: PASS")]


#: Rows of a 324 mm tube (250 kg, 60 L at 200 bar, 25 L chamber, 3 m stroke, 900 mm2, 12 m/s, 40 g):
#: depth [m] and ball angle [deg] of its table at whole metres. Past 110 m the rows open again and
#: lie where the 70-90 m rows do; from 250 m on they are at the closed valve (no safe setting, no exit).
TUBE_ROWS = [(10, 48.61125), (20, 45.59625), (30, 42.76125), (40, 40.06125), (50, 37.44), (60, 34.88625),
             (70, 32.3775), (80, 29.89125), (90, 27.405), (95, 26.1675), (100, 25.30125), (110, 32.45625),
             (120, 30.40875), (130, 28.45125), (140, 26.2575), (150, 24.12), (160, 23.07375), (170, 22.73625),
             (180, 22.41), (190, 26.2575), (200, 24.40125), (210, 22.44375), (220, 21.16125), (230, 20.8575),
             (240, 20.57625), (250, 59.99625), (260, 59.99625), (270, 59.99625), (280, 59.99625),
             (290, 59.99625), (300, 59.99625)]


def _named_depths(text):
    """The depths a label names: ``"70, 110 ... 130 m"`` -> runs ``[(70, 70), (110, 130)]``."""
    runs = []
    for run in text.removesuffix(" m").split(", "):
        lo, _, hi = run.partition(" ... ")
        runs.append((int(lo), int(hi or lo)))
    return runs


@pytest.mark.parametrize("rows", [TUBE_ROWS, [(d, 30.0 - d / 4) for d in range(10, 100, 3)]],
                         ids=["tube-324mm", "dense-monotone"])
def test_every_depth_label_is_at_its_rows_own_point(rows):
    la = Launcher.default().replace(valve_area_max_mm2=900.0)
    table = SimpleNamespace(rows=[{"depth_m": float(d), "angle_deg": a, "area_mm2": float(la.area_at_angle_mm2(a))}
                                  for d, a in rows])
    fig, ax = plotting.plot_valve_characteristic(la.valve, table)
    fig.canvas.draw()
    px = {r["depth_m"]: ax.transData.transform((r["angle_deg"], r["area_mm2"])) for r in table.rows}
    named = []
    for label in ax.texts:
        anchor = ax.transData.transform(label.xy)
        mine = [d for lo, hi in _named_depths(label.get_text()) for d in px if lo <= d <= hi]
        named += mine
        assert min(np.hypot(*(px[d] - anchor)) for d in mine) < 1e-6, label.get_text()  # at one of its rows
        far = max(np.hypot(*(px[d] - anchor)) for d in mine)
        assert far <= 14.0, (label.get_text(), far)  # every row it names is where it is written
        box = label.get_window_extent()
        assert ax.bbox.x0 <= box.x0 and box.x1 <= ax.bbox.x1, label.get_text()  # inside the axes
    assert sorted(named) == sorted(px)  # every row named once
    boxes = [t.get_window_extent() for t in ax.texts]
    assert not any(a.overlaps(b) for i, a in enumerate(boxes) for b in boxes[i + 1:])
    plotting.plt.close(fig)


def test_the_monte_carlo_figure_gives_the_depth_in_metres(launcher):
    from tpk_opt import montecarlo
    from tpk_opt.deliverables.figure_sets import montecarlo_figures

    run = montecarlo(launcher, 6.0, 1500, 40, seed=1)
    fig = montecarlo_figures(run, depth_m=49.61)["montecarlo"]
    assert fig.axes[0].get_title() == "49.61 m (6 bar outboard): launches drawn from the tolerance box"
    _, ax = plotting.plot_montecarlo(run)  # no depth given: the pressure alone, said to be one
    assert ax.get_title() == "6 bar outboard: launches drawn from the tolerance box"
    plotting.plt.close("all")
