"""The design-review report: one self-contained HTML file about a table and its check.

Everything is inside the file (figures as PNG data, inline styles): it opens
offline in any browser and can be archived with the review. Contents: the
verdict of ``tpk-opt check`` with every violation (and the check record it
came from, where it did; a PASS says which rows fall short of the target,
:func:`verdict_words`), the configuration it was checked against and its
digest, the rows (a row the gate failed marked), the figures (settings against depth, what the gate
re-simulated, the exit speeds and overloads of the rows, the valve
characteristic with the operating points, and the robust margins where the
check was robust), versions and the date.
"""
from __future__ import annotations

import base64
import datetime
import html
import io
import math
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

from tpk_opt._version import __version__
from tpk_opt.config.digest import launcher_digest
from tpk_opt.config.tablefile import ALL_COLUMNS
from tpk_opt.core.backend import casadi_version
from tpk_opt.core.status import SPEED_TOLERANCE_MPS, PointKind, Status

if TYPE_CHECKING:
    from tpk_opt.config.params import Launcher
    from tpk_opt.config.tablefile import Table, TableRow

# ``check`` below is a tpk_opt.gate.check.CheckReport, typed Any: the deliverables import nothing of
# the gate, not even for its type (the contracts in pyproject.toml)

_STYLE = """
body { font-family: system-ui, -apple-system, Segoe UI, sans-serif; margin: 2em auto; max-width: 1100px;
       padding: 0 1em; color: #222; line-height: 1.4; }
h1 { font-size: 1.6em; margin-bottom: 0.2em; } h2 { border-bottom: 1px solid #ccc; padding-bottom: 0.2em; }
.verdict { font-size: 1.3em; font-weight: bold; padding: 0.5em 1em; border-radius: 4px; display: inline-block; }
.pass { background: #e3f4e3; color: #1d6b1d; } .fail { background: #fbe3e3; color: #9b1c1c; }
.pass.short { background: #fff0d0; color: #7a4a00; } p.shortfall { font-size: 0.9em; max-width: 90ch; }
table { border-collapse: collapse; font-size: 0.85em; margin: 0.5em 0 1em 0; max-width: 100%; }
th, td { border: 1px solid #ddd; padding: 0.2em 0.45em; text-align: right; }
td { font-variant-numeric: tabular-nums; white-space: nowrap; }
th { background: #f4f4f4; font-weight: 600; vertical-align: bottom; }
th .unit { display: block; font-weight: normal; color: #555; }
td.text, th.text { text-align: left; white-space: normal; }
table.rows { font-size: 0.78em; width: 100%; }
tr.flag td { background: #fff7e0; } li.violation { color: #9b1c1c; }
tr.fail td { background: #fbe3e3; color: #9b1c1c; } tr.fail td:first-child { border-left: 3px solid #9b1c1c; }
.meta td { text-align: left; white-space: normal; overflow-wrap: anywhere; }
figure { margin: 1em 0; } figcaption { font-size: 0.9em; color: #555; max-width: 75ch; }
img { max-width: 100%; } .scroll { overflow-x: auto; }
"""
#: The rows table's columns: header, unit and format (fixed decimals per column, so the numbers of a
#: column align on the decimal point; depths are whole millimetres).
ROW_COLUMNS = {
    "depth_m": ("depth", "m", ".3f"), "pressure_bar": ("P<sub>out</sub>", "bar", ".4f"),
    "air_temperature_k": ("T<sub>0</sub>", "K", ".1f"), "area_mm2": ("area", "mm²", ".4f"),
    "angle_deg": ("angle", "deg", ".5f"), "motor_steps": ("steps", "", "d"),
    "exit_speed_mps": ("v<sub>exit</sub>", "m/s", ".4f"), "peak_overload_g": ("n<sub>peak</sub>", "g", ".3f"),
    "peak_pressure_bar": ("P<sub>2,max</sub>", "bar", ".3f"), "exit_time_s": ("t<sub>exit</sub>", "s", ".5f"),
    "status": ("status", "", None), "optimal_area_mm2": ("optimal area", "mm²", ".4f"),
    "worst_overload_g": ("worst corner", "g", ".3f"), "speed_min_mps": ("v<sub>min</sub>", "m/s", ".4f"),
    "speed_max_mps": ("v<sub>max</sub>", "m/s", ".4f"),
}


def _png(fig):
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=100)
    return base64.b64encode(buf.getvalue()).decode()


def _cell(value, spec=None):
    if value is None:
        return ""
    if spec is not None and isinstance(value, (int, float)) and not isinstance(value, bool):
        return format(int(value) if spec == "d" else float(value), spec)
    if isinstance(value, float):
        return f"{value:.6g}"
    return html.escape(str(value))


def failing_rows(table: Table, check: Any) -> dict[int, list[str]]:
    """``{index of a row: its violations}``: the rows whose own point the gate failed."""
    out: dict[int, list[str]] = {}
    for p in check.points:
        if p.kind != PointKind.ROW or p.passed:
            continue
        for i, r in enumerate(table.rows):
            t = r.get("air_temperature_k")
            if math.isclose(r["depth_m"], p.depth_m, rel_tol=0.0, abs_tol=5e-4) and (
                    (t is None and p.air_temperature_k is None)
                    or (t is not None and p.air_temperature_k is not None and abs(t - p.air_temperature_k) < 5e-3)):
                out.setdefault(i, []).extend(p.violations)
    return out


def shortfalls(rows: Sequence[TableRow], target_speed_mps: float) -> list[tuple[str, list[TableRow]]]:
    """``[(what, rows)]``: the rows that do not meet the target, by what they do instead: ``"short of
    the target"`` or ``"over the target"`` (by more than the statuses' tolerance,
    :data:`~tpk_opt.core.status.SPEED_TOLERANCE_MPS`), ``"do not fire"`` (``no-safe-setting``) or
    ``"with no exit"``; only the kinds that occur, in that order."""
    kinds: dict[str, list[TableRow]] = {"short of the target": [], "over the target": [], "do not fire": [],
                                        "with no exit": []}
    for r in rows:
        v = r.get("exit_speed_mps")
        if r["status"] == Status.NO_SAFE_SETTING:
            kinds["do not fire"].append(r)
        elif v is None:
            kinds["with no exit"].append(r)
        elif v < target_speed_mps - SPEED_TOLERANCE_MPS:
            kinds["short of the target"].append(r)
        elif v > target_speed_mps + SPEED_TOLERANCE_MPS:
            kinds["over the target"].append(r)
    return [(what, found) for what, found in kinds.items() if found]


def _words(items):
    items = sorted(set(items))
    return items[0] if len(items) == 1 else ", ".join(items[:-1]) + " and " + items[-1]


def verdict_words(table: Table, check: Any) -> tuple[str, list[str]]:
    """The badge (``"PASS: 1 row short of the target, valve-limited"``; ``"PASS"`` where every row
    meets the target; ``"FAIL: n violation(s)"``) and the rows behind it, one phrase each."""
    if not check.passed:
        return f"FAIL: {len(check.violations())} violation(s)", []
    found, v_t = shortfalls(table.rows, check.target_speed_mps), check.target_speed_mps
    badge = "; ".join(f"{len(rows)} row{'s' if len(rows) > 1 else ''} {what}, {_words(r['status'] for r in rows)}"
                      for what, rows in found)
    details = []
    for what, rows in found:
        for r in rows:
            v, where = r.get("exit_speed_mps"), f"{r['depth_m']:.3f} m"
            if "air_temperature_k" in r:
                where += f", {r['air_temperature_k']:.1f} K"
            if what == "short of the target":
                details.append(f"{where}: {r['status']}, {v:.3f} m/s, {v_t - v:.3f} m/s short of {v_t:g} m/s")
            elif what == "over the target":
                details.append(f"{where}: {r['status']}, {v:.3f} m/s, {v - v_t:.3f} m/s over {v_t:g} m/s")
            else:
                details.append(f"{where}: {r['status']} ({what})")
    return ("PASS: " + badge if badge else "PASS"), details


def _rows_table(table, failing):
    cols = [c for c in ALL_COLUMNS if c in table.columns]
    head = "".join(f"<th{' class=text' if c == 'status' else ''} title=\"{c}\">{ROW_COLUMNS[c][0]}"
                   f"<span class=unit>{ROW_COLUMNS[c][1] and '[' + ROW_COLUMNS[c][1] + ']'}</span></th>" for c in cols)
    body = []
    for i, r in enumerate(table.rows):
        flag = ' class="flag"' if str(r["status"]) != Status.OK else ""
        if i in failing:  # the gate failed the row's own point: marked, its violations as the row's title
            flag = f' class="fail" title="{html.escape("; ".join(failing[i]))}"'
        body.append(f"<tr{flag}>" + "".join(f"<td{' class=text' if c == 'status' else ''}>"
                                            f"{_cell(r.get(c), ROW_COLUMNS[c][2])}</td>" for c in cols) + "</tr>")
    return f"<div class=scroll><table class=rows><tr>{head}</tr>{''.join(body)}</table></div>"


def outside_band(check: Any) -> list[str]:
    """One line of text per re-simulated point whose exit speed lies outside the target band, saying
    what the gate judged it against (the figure shows these points outside the band)."""
    out = []
    for p in check.points:
        if p.exit_speed_mps is None or abs(p.exit_speed_mps - check.target_speed_mps) <= check.speed_tol_mps:
            continue
        where = f"{p.kind} at {p.depth_m:.3f} m ({p.motor_steps} steps): {p.exit_speed_mps:.4f} m/s"
        expected = p.expected_speed_mps
        if not p.speed_judged:
            why = ("a point of the carrier's path between rows that do not both claim the target: it bounds the "
                   "overload there; the speed is judged at the rows and the midpoint")
        elif expected is not None and abs(expected - check.target_speed_mps) > check.speed_tol_mps:
            why = (f"the target is out of reach there under the limit; judged against the best safe speed the "
                   f"gate found, {expected:.4f} m/s (+- {check.speed_tol_mps:g})")
        else:
            why = "judged against the target"
        out.append(f"{where}: {why}: {'passes' if p.passed else 'a violation'}")
    return out


def _config_table(config):
    rows = []
    for section, keys in config.items():
        for key, value in keys.items():
            rows.append(f"<tr><td class=text>[{html.escape(section)}]</td><td class=text>{html.escape(key)}</td>"
                        f"<td class=text>{_cell(value)}</td></tr>")
    return "<table><tr><th class=text>section</th><th class=text>key</th><th class=text>value</th></tr>" + \
        "".join(rows) + "</table>"


def _figures(table, launcher, check):
    from tpk_opt.deliverables import check_plots, plotting

    outside = outside_band(check)
    band = (f" {len(outside)} point(s) lie outside the target band of +- {check.speed_tol_mps:g} m/s; each is "
            "drawn with the speed it was judged against (green):") if outside else ""
    if "air_temperature_k" in table.rows[0]:
        first = ("Motor steps over depth and air temperature (the carrier interpolates bilinearly between the "
                 "rows, dots); the gate's highest peak overloads and any violation marked.",
                 check_plots.plot_table_2d(table, check)[0])
    else:
        first = ("Settings against depth: ball rotation and motor steps (flagged rows marked).",
                 plotting.plot_table(table)[0])
    figs = [first,
            ("What the gate re-simulated: peak overload and exit speed of every row and every point between "
             "rows, against the limit and the target." + band, check_plots.plot_check(check)[0])]
    exiting = [r for r in table.rows if r.get("exit_speed_mps") is not None]
    if exiting:
        figs.append(("Exit speed and peak overload of the rows (the design path's figures at the motor steps).",
                     plotting.plot_summary(exiting, x="depth_m", max_overload_g=launcher.max_overload_g,
                                           target_speed_mps=launcher.target_speed_mps)[0]))
    figs.append(("The ball valve's characteristic with the rows' operating points.",
                 plotting.plot_valve_characteristic(launcher.valve, table)[0]))
    out = []
    for i, (caption, fig) in enumerate(figs):
        items = "".join(f"<li>{html.escape(line)}</li>" for line in outside) if i == 1 and outside else ""
        out.append(f'<figure><img alt="{html.escape(caption.split(".")[0])}" '
                   f'src="data:image/png;base64,{_png(fig)}"><figcaption>{html.escape(caption)}'
                   + (f"<ul class=band>{items}</ul>" if items else "") + "</figcaption></figure>")
        plotting.plt.close(fig)
    return out


def report_html(table: Table, launcher: Launcher, check: Any, source: str, path: str | None = None,
                verdict_from: str | None = None) -> str:
    """The report as HTML text.

    Parameters
    ----------
    table : Table
        The table ``check`` is of (its rows :class:`~tpk_opt.config.tablefile.TableRow`, numbers
        whatever file they were read from).
    launcher : Launcher
        The configuration the table was checked against.
    check : CheckReport
        The result of :func:`tpk_opt.gate.check.check_table`.
    source : str
        Where the configuration came from (said in the report).
    path : str, optional
        The table's file name (said in the report).
    verdict_from : str, optional
        Where ``check`` came from when not from a run of the gate by this report (a check record of
        ``tpk-opt check``; said in the report).
    """
    verdict, short = verdict_words(table, check)
    lines = []
    for p, v in check.violations():
        where = "table" if p is None else f"{p.kind} at {p.depth_m:.2f} m ({p.motor_steps} steps)"
        lines.append(f'<li class="violation">{html.escape(where)}: {html.escape(v)}</li>')
    notes = [f"<li>{html.escape(p.kind)} at {p.depth_m:.2f} m: {html.escape(n)}</li>" if p else
             f"<li>{html.escape(n)}</li>" for p, n in check.shown_notes()]
    meta = table.meta
    now = datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%d %H:%M UTC")
    facts = [("table", path or "(in memory)"), ("checked against", source),
             ("configuration digest (SHA-256)", launcher_digest(launcher)),
             ("limits", f"peak overload <= {check.max_overload_g:g} g; exit speed {check.target_speed_mps:g} "
                        f"+- {check.speed_tol_mps:g} m/s"),
             ("re-simulated", f"{len(check.points)} points ({check.judged_what()})"),
             *([("verdict from", verdict_from)] if verdict_from else []),
             ("carrier's interpolation", meta.get("interpolation", "")),
             ("table made by", f"tpk_opt {meta.get('tool_version', '?')}, CasADi {meta.get('casadi_version', '?')}"),
             ("report made by", f"tpk_opt {__version__}, CasADi {casadi_version()}, {now}")]
    fact_rows = "".join(f"<tr><th class=text>{html.escape(k)}</th><td>{html.escape(str(v))}</td></tr>"
                        for k, v in facts)
    cls = ("pass short" if short else "pass") if check.passed else "fail"
    short_text = (f'<p class="shortfall">Rows that do not meet the target: {html.escape("; ".join(short))}.</p>'
                  if short else "")
    return f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>tpk_opt valve table report</title>
<style>{_STYLE}</style></head><body>
<h1>Valve-angle lookup table: review report</h1>
<p class="verdict {cls}">check: {html.escape(verdict)}</p>
{short_text}
<table class="meta">{fact_rows}</table>
<h2>Verdict of the gate</h2>
{"<ul>" + "".join(lines) + "</ul>" if lines else "<p>No violation: every row and every point between rows stays "
 "under the overload limit and meets the target (or the best speed reachable there), and every stated figure "
 "and status agrees with the independent re-simulation.</p>"}
{"<h3>Notes</h3><ul>" + "".join(notes) + "</ul>" if notes else ""}
<h2>Rows ({len(table.rows)})</h2>
{_rows_table(table, failing_rows(table, check))}
<h2>Figures</h2>
{"".join(_figures(table, launcher, check))}
<h2>Configuration</h2>
{_config_table(launcher.to_dict())}
</body></html>
"""
