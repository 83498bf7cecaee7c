"""Figure layout that keeps labels and reference lines apart (used by :mod:`tpk_opt.deliverables.plotting`).

:func:`figure_of` gives the figure to draw into; :func:`place_line` sets the y-limits of an axis so
that its reference line sits at a chosen height (two twin axes' lines at different heights cannot
overprint); :func:`cluster_labels` writes one depth label per cluster of operating points that would
overprint on screen, at the cluster's own point.
"""
import matplotlib.pyplot as plt
import numpy as np

#: Where a label may sit beside its point, in the order tried: (x, y) offset in points and the
#: horizontal alignment (right above, left below: both off a falling characteristic; right below,
#: left above, above, below).
LABEL_PLACES = (((5, 3), "left"), ((-5, -10), "right"), ((5, -10), "left"), ((-5, 3), "right"),
                ((0, 8), "center"), ((0, -15), "center"))


def figure_of(ax):
    """``(fig, ax)``: the given axes' figure, or a new single-panel figure."""
    if ax is None:
        return plt.subplots(figsize=(7, 4.5), constrained_layout=True)
    return ax.figure, ax


def place_line(ax, values, line, fraction):
    """y-limits of ``ax`` that show every value and put the reference ``line`` at ``fraction`` of the
    height (two twin axes' lines at different fractions cannot overlap)."""
    values = [v for v in values if v is not None and np.isfinite(v)] or [line]
    span = 1.1 * max((line - min(values)) / fraction, (max(values) - line) / (1 - fraction), 1e-3 * abs(line))
    ax.set_ylim(line - fraction * span, line + (1 - fraction) * span)


def depths_text(rows, order):
    """The depths of ``rows`` as a label: runs of rows that are neighbours in ``order`` (every row's
    index by depth) joined, ``"70, 110 ... 130 m"``."""
    runs = []
    for r in sorted(rows, key=lambda row: order[id(row)]):
        if runs and order[id(r)] == order[id(runs[-1][-1])] + 1:
            runs[-1].append(r)
        else:
            runs.append([r])
    words = []
    for run in runs:
        lo, hi = f"{run[0]['depth_m']:.0f}", f"{run[-1]['depth_m']:.0f}"
        words.append(lo if lo == hi else f"{lo} ... {hi}")
    return ", ".join(words) + " m"


def cluster_labels(ax, rows, min_px=14.0):
    """Depth labels of the operating points ``rows`` (``angle_deg``, ``area_mm2``, ``depth_m``), each
    written at its rows' own point, none overprinting another or leaving the axes.

    A row within ``min_px`` of a cluster's point (its shallowest row's) joins that cluster, whatever
    its depth: where the setting is not monotone in depth (a launcher whose deep rows open again) deep
    rows share a point with shallow ones, and the label names both, as runs of neighbouring rows
    (``"70, 110 m"``). Each label is written beside its point at the first of :data:`LABEL_PLACES`
    where it overlaps no label written before and stays inside the axes; where none is free, the
    cluster joins the nearest cluster within ``min_px`` whose label is in the way and the two are
    labelled again, and where there is none, the label is written at the first place inside the axes
    (which may overlap: no label is moved off its point).

    Returns
    -------
    list of (Text, list of dict)
        The labels and the rows each names.
    """
    ax.figure.canvas.draw()  # the data-to-pixel transform of the final limits
    renderer = ax.figure.canvas.get_renderer()
    ordered = sorted(rows, key=lambda row: row["depth_m"])
    order = {id(r): i for i, r in enumerate(ordered)}

    def xy(row):
        return ax.transData.transform((row["angle_deg"], row["area_mm2"]))

    clusters = []  # [first row, [rows]] in the order of their first rows' depths
    for r in ordered:
        near = [c for c in clusters if np.hypot(*(xy(r) - xy(c[0]))) < min_px]
        if near:
            min(near, key=lambda c: np.hypot(*(xy(r) - xy(c[0]))))[1].append(r)
        else:
            clusters.append([r, [r]])

    placed = []  # [(label, cluster)]
    todo = list(clusters)
    while todo:
        cluster = todo.pop(0)
        first, members = cluster
        inside, free = None, None
        for offset, align in LABEL_PLACES:
            label = ax.annotate(depths_text(members, order), (first["angle_deg"], first["area_mm2"]), fontsize=7,
                                xytext=offset, textcoords="offset points", ha=align)
            label.set_in_layout(False)  # else the layout engine moves the axes, and the points, after this
            box = label.get_window_extent(renderer)
            if ax.bbox.x0 <= box.x0 and box.x1 <= ax.bbox.x1 and ax.bbox.y0 <= box.y0 and box.y1 <= ax.bbox.y1:
                in_way = [p for p in placed if box.overlaps(p[0].get_window_extent(renderer))]
                if not in_way:
                    free = label
                    break
                if inside is None:
                    inside = (offset, align, in_way)
            label.remove()
        if free is not None:
            placed.append((free, cluster))
            continue
        near = [p for p in (inside[2] if inside else []) if np.hypot(*(xy(first) - xy(p[1][0]))) < min_px]
        if near:  # join the nearest cluster in the way: both are labelled again, at the shallower's point
            other = min(near, key=lambda p: np.hypot(*(xy(first) - xy(p[1][0]))))
            placed.remove(other)
            other[0].remove()
            keep, join = sorted((other[1], cluster), key=lambda c: order[id(c[0])])
            todo.insert(0, [keep[0], keep[1] + join[1]])
            continue
        offset, align = inside[:2] if inside else LABEL_PLACES[0]
        label = ax.annotate(depths_text(members, order), (first["angle_deg"], first["area_mm2"]), fontsize=7,
                            xytext=offset, textcoords="offset points", ha=align)
        label.set_in_layout(False)
        placed.append((label, cluster))
    return [(label, cluster[1]) for label, cluster in placed]
