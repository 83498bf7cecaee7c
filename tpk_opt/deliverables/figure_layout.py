"""Figure layout that keeps labels and reference lines apart (used by :mod:`tpk_opt.deliverables.plotting`).

:func:`place_line` sets the y-limits of an axis so that its reference line sits at a chosen
height (two twin axes' lines at different heights cannot overprint); :func:`cluster_labels`
writes one depth label per cluster of operating points that would overprint on screen.
"""
import numpy as np


def place_line(ax, values, line, fraction):
    """y-limits of ``ax`` that show every value and put the reference ``line`` at ``fraction`` of the
    height (two twin axes' lines at different fractions cannot overlap)."""
    values = [v for v in values if v is not None and np.isfinite(v)] or [line]
    span = 1.1 * max((line - min(values)) / fraction, (max(values) - line) / (1 - fraction), 1e-3 * abs(line))
    ax.set_ylim(line - fraction * span, line + (1 - fraction) * span)


def cluster_labels(ax, rows, min_px=14.0):
    """Depth labels of the operating points ``rows`` (``angle_deg``, ``area_mm2``, ``depth_m``), none
    overprinting another: a point within ``min_px`` of the previous label's point, or whose label
    would overlap one already written, joins the previous label as a range ("98 ... 99 m"), and
    the joined label is checked again against those before it."""
    ax.figure.canvas.draw()  # the data-to-pixel transform of the final limits
    renderer = ax.figure.canvas.get_renderer()

    def xy(row):
        return ax.transData.transform((row["angle_deg"], row["area_mm2"]))

    placed = []  # (annotation, first row, last row) in depth order
    for r in sorted(rows, key=lambda row: row["depth_m"]):
        first = r
        while True:
            lo, hi = f"{first['depth_m']:.0f}", f"{r['depth_m']:.0f}"
            label = ax.annotate(f"{lo} m" if lo == hi else f"{lo} ... {hi} m", (first["angle_deg"], first["area_mm2"]),
                                fontsize=7, xytext=(5, 3), textcoords="offset points")
            label.set_in_layout(False)  # else the layout engine moves the axes, and the points, after this
            box = label.get_window_extent(renderer)
            if placed and (np.hypot(*(xy(first) - xy(placed[-1][1]))) < min_px
                           or any(box.overlaps(p[0].get_window_extent(renderer)) for p in placed)):
                label.remove()
                previous = placed.pop()
                previous[0].remove()
                first = previous[1]  # the two clusters become one, labelled at the shallower's point
                continue
            placed.append((label, first, r))
            break
