"""The review report as a reader sees it: tables that fit the page (measured in headless Chromium,
skipped where it is absent), fixed decimals per column, figures whose reference lines and labels
do not overlap, and an explanation beside every point shown outside the target band."""
import html
import json
import os
import re
import shutil
import subprocess
import tempfile

import numpy as np
import pytest

from tpk_opt import build_table
from tpk_opt.deliverables.report import ROW_COLUMNS, outside_band, report_html
from tpk_opt.gate.check import check_table

#: The module's tests share its reviewed table, check and report: one worker computes them once
#: (``--dist loadgroup``).
pytestmark = pytest.mark.xdist_group("report-layout")

CHROMIUM = next((shutil.which(c) for c in ("chromium", "chromium-browser", "google-chrome") if shutil.which(c)), None)


@pytest.fixture(scope="module")
def reviewed(launcher):
    """A table with a valve-limited row (11 bar, below the target band), its check and its report."""
    table = build_table(launcher, pressures_bar=[10.0, 11.0])
    check = check_table(table, launcher)
    return table, check, report_html(table, launcher, check, "the embedded defaults", "t.csv")


def _rows_cells(text):
    body = text.split("<table class=rows>", 1)[1].split("</table>", 1)[0]
    rows = re.findall(r"<tr[^>]*>(.*?)</tr>", body)
    heads = re.findall(r'title="([a-z0-9_]+)"', rows[0])
    return heads, [[html.unescape(c) for c in re.findall(r"<td[^>]*>(.*?)</td>", r)] for r in rows[1:]]


def test_every_number_column_has_fixed_decimals(reviewed):
    table, _, text = reviewed
    heads, rows = _rows_cells(text)
    assert heads == table.columns and len(rows) == len(table.rows) >= 3
    for j, col in enumerate(heads):
        spec = ROW_COLUMNS[col][2]
        cells = [r[j] for r in rows if r[j]]
        if spec is None:
            continue
        decimals = {len(c.split(".")[1]) if "." in c else 0 for c in cells}
        assert decimals == {0 if spec == "d" else int(spec[1:-1])}, (col, cells)


def test_points_outside_the_band_are_explained_next_to_the_figure(reviewed):
    _, check, text = reviewed
    outside = [p for p in check.points if p.exit_speed_mps is not None
               and abs(p.exit_speed_mps - check.target_speed_mps) > check.speed_tol_mps]
    assert check.passed and outside  # a PASS report that shows points outside the band
    lines = outside_band(check)
    assert len(lines) == len(outside)
    for p, line in zip(outside, lines):
        why = ("judged against the best safe speed" if p.speed_judged
               else "the speed is judged at the rows and the midpoint")
        assert f"{p.depth_m:.3f} m" in line and why in line and "passes" in line
        assert f"<li>{html.escape(line)}</li>" in text
    assert any(p.speed_judged for p in outside)


def test_the_check_figure_marks_the_speed_each_outside_point_is_judged_against(reviewed):
    from tpk_opt.deliverables import plotting

    _, check, _ = reviewed
    fig, (_, ax_v) = plotting.plot_check(check)
    labels = ax_v.get_legend_handles_labels()[1]
    assert "best safe speed there (judged against)" in labels
    plotting.plt.close(fig)


def test_the_summary_puts_the_limit_and_the_target_at_different_heights(reviewed, launcher):
    from tpk_opt.deliverables import plotting

    table, _, _ = reviewed
    fig, (ax, ax2) = plotting.plot_summary(table.rows, x="depth_m", max_overload_g=70.0, target_speed_mps=18.9)
    fig.canvas.draw()
    y_target = ax.transData.transform((0, 18.9))[1]
    y_limit = ax2.transData.transform((0, 70.0))[1]
    height = ax.bbox.height
    assert abs(y_target - y_limit) > 0.3 * height  # the issue: both lines at the top, one over the other
    for a, key in ((ax, "exit_speed_mps"), (ax2, "peak_overload_g")):
        lo, hi = a.get_ylim()
        values = [r[key] for r in table.rows]
        assert lo < min(values) and max(values) < hi  # every point still shown
    plotting.plt.close(fig)


@pytest.mark.parametrize("grid", [{"pressures_bar": [2.0, 6.0, 10.0, 11.0]},  # 10.82 and 11 bar: both open
                                  {"depths_m": list(range(10, 100, 3)), "refine": False}])  # 30 rows, dense
def test_depth_labels_of_the_valve_characteristic_do_not_overprint(launcher, grid):
    from tpk_opt.deliverables import plotting

    table = build_table(launcher, **grid)
    fig, ax = plotting.plot_valve_characteristic(launcher.valve, table)
    fig.canvas.draw()
    boxes = [t.get_window_extent() for t in ax.texts]
    assert 2 <= len(boxes) < len(table.rows)  # the fully open rows share one label
    assert any(" ... " in t.get_text() for t in ax.texts)
    for i, a in enumerate(boxes):
        for b in boxes[i + 1:]:
            assert not a.overlaps(b), (a, b)
    plotting.plt.close(fig)


_MEASURE = """<script>
window.addEventListener("load", () => {
  const body = document.body.getBoundingClientRect();
  const tables = [...document.querySelectorAll("table")].map(t => {
    const r = t.getBoundingClientRect();
    return {right: r.right, scroll: t.parentElement.scrollWidth, client: t.parentElement.clientWidth};
  });
  document.body.setAttribute("data-layout", JSON.stringify({body_right: body.right, tables: tables,
    page_scroll: document.documentElement.scrollWidth, page_client: document.documentElement.clientWidth}));
});
</script></body>"""


@pytest.mark.skipif(CHROMIUM is None, reason="headless Chromium is not installed")
@pytest.mark.parametrize("width", [1200, 1000])
def test_every_table_fits_the_page_in_a_real_browser(reviewed, tmp_path, width):
    _, _, text = reviewed
    page = tmp_path / "report.html"
    page.write_text(text.replace("</body>", _MEASURE), encoding="utf-8")
    profile = tempfile.mkdtemp(dir=tmp_path)
    done = subprocess.run([CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
                           "--disable-component-update", "--disable-sync", "--no-first-run",
                           f"--user-data-dir={profile}", f"--window-size={width},2000", "--virtual-time-budget=3000",
                           "--dump-dom", page.as_uri()], capture_output=True, text=True, timeout=120,
                          env={**os.environ, "HOME": str(tmp_path)})
    found = re.search(r'data-layout="([^"]*)"', done.stdout)
    assert found, done.stderr[-2000:]
    layout = json.loads(html.unescape(found.group(1)))
    assert layout["page_scroll"] <= layout["page_client"]  # no horizontal scrolling of the page
    assert len(layout["tables"]) == 3
    for t in layout["tables"]:
        assert t["right"] <= layout["body_right"] + 0.5 and t["scroll"] <= t["client"], t
    assert np.isfinite(layout["body_right"])
