"""Sphinx extension: the pages generated from the code, written into ``docs/_generated/`` at each build.

* ``configuration_keys.md``: every TOML key of :mod:`tpk_opt.config.keys` (the one source of the keys,
  their kinds and plausible ranges) with its unit (from the key's name), default (the embedded
  defaults) and accepted range, one table per section;
* ``cli_reference.md``: every ``tpk-opt`` command from the real argparse parser
  (:func:`tpk_opt.cli.build_parser`), including the arguments ``calibrate`` and ``design`` add when
  they are first used;
* ``exploration.md``: ``notebooks/exploration.ipynb`` with its committed outputs (text and figures),
  which ``tests/test_notebooks.py`` keeps fresh.

The generators are plain functions (``tests/docs/`` calls them too); nothing here runs tpk_opt's numerics.
"""
import argparse
import base64
import math
from pathlib import Path

DOCS = Path(__file__).resolve().parent.parent
ROOT = DOCS.parent
GENERATED = DOCS / "_generated"

#: Unit of a key by the end of its name (units are in the names); longest ending first.
UNITS = (("_w_m2_k", "W/(m² K)"), ("_j_kg_k", "J/(kg K)"), ("_kg_m3", "kg/m³"), ("_mm2", "mm²"),
         ("_m3", "m³"), ("_m2", "m²"), ("_mps", "m/s"), ("_bar", "bar (absolute)"), ("_deg", "deg"),
         ("_kg", "kg"), ("_m", "m"), ("_k", "K"), ("_n", "N"), ("_g", "g (9.80665 m/s²)"), ("_s", "s"),
         ("motor_steps", "motor steps"), ("microsteps", "microsteps per step"))


def unit_of(key):
    """The unit of a configuration key, read from its name (``-`` where it has none)."""
    for ending, unit in UNITS:
        if key.endswith(ending):
            return unit
    return "-"


def accepted_range(field):
    """The values :class:`tpk_opt.Launcher` accepts for the field ``field``, as text."""
    from tpk_opt.config import keys

    if field in keys.STRING_KEYS:
        if field == "equation_of_state":
            return " or ".join(f'`"{e}"`' for e in keys.EQUATIONS_OF_STATE)
        return "a non-empty string"
    low, high = keys.PLAUSIBLE_RANGES.get(field, (-math.inf, math.inf))
    if field in keys.POSITIVE_KEYS and low < 0:
        low = 0.0
    if field in keys.NON_NEGATIVE_KEYS and low < 0:
        text = "≥ 0"
    else:
        text = f"> {low:g}" if low > -math.inf else "any number"
    if high < math.inf:
        text = f"[0, {high:g}]" if text == "≥ 0" else f"({low:g}, {high:g}]"
    return text + (", whole" if field in keys.WHOLE_KEYS else "")


def configuration_keys_markdown():
    """The configuration keys' reference (Markdown), one table per TOML section."""
    from tpk_opt import Launcher
    from tpk_opt.config import keys

    defaults = Launcher.default().to_dict()
    out = []
    for section, names in keys.SECTIONS.items():
        out += [f"### `[{section}]`", "", "| key | unit | default | accepted |", "|---|---|---|---|"]
        for key in names:
            field = keys.SECTION_PREFIX.get(section, "") + key
            value = defaults.get(section, {}).get(key, keys.ADDED_KEYS.get((section, key), ""))
            value = f'`"{value}"`' if isinstance(value, str) else f"`{value!r}`"
            out.append(f"| `{key}` | {unit_of(key)} | {value} | {accepted_range(field)} |")
        out.append("")
    return "\n".join(out)


def _escape(text):
    return (text or "").replace("|", "\\|").replace("*", "\\*").replace("<", "&lt;").replace("\n", " ")


def _subcommands(parser):
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            helps = {a.dest: a.help for a in action._choices_actions}
            for name, sub in action.choices.items():
                yield name, helps.get(name, ""), sub.fill() if hasattr(sub, "fill") else sub


def cli_reference_markdown():
    """The ``tpk-opt`` reference (Markdown): per command its purpose, usage and every option."""
    from tpk_opt.cli import build_parser

    parser = build_parser()
    out = []
    for name, summary, sub in _subcommands(parser):
        sub.prog = f"tpk-opt {name}"
        usage = sub.format_usage().strip().removeprefix("usage: ")
        out += [f"### `tpk-opt {name}`", "", f"{summary[0].upper()}{summary[1:]}." if summary else "", "",
                "```text", usage, "```", "", "| option | meaning |", "|---|---|"]
        for action in sub._actions:
            if isinstance(action, argparse._HelpAction):
                continue
            flags = ", ".join(action.option_strings) or action.metavar or action.dest
            if action.option_strings and action.nargs != 0:
                flags += f" {action.metavar or action.dest.upper()}"
            meaning = _escape(action.help)
            if action.choices is not None and action.metavar is not None:
                meaning += " (one of: " + ", ".join(f"`{c}`" for c in action.choices) + ")"
            if action.required and action.option_strings:
                meaning += " (required)"
            out.append(f"| `{flags}` | {meaning} |")
        out.append("")
    return "\n".join(out)


def _merged_streams(outputs):
    """Consecutive stdout chunks of a cell as one output (a kernel splits a cell's printing as it flushes)."""
    merged = []
    for output in outputs:
        if (output.get("output_type") == "stream" and output.get("name") == "stdout" and merged
                and merged[-1].get("output_type") == "stream" and merged[-1].get("name") == "stdout"):
            merged[-1] = {**merged[-1], "text": merged[-1]["text"] + output["text"]}
        else:
            merged.append(output)
    return merged


def notebook_markdown(path, figures):
    """A notebook with its committed outputs as a MyST page; its PNG figures are written into ``figures``."""
    import nbformat

    nb = nbformat.read(path, as_version=4)
    figures.mkdir(parents=True, exist_ok=True)
    out, count = [], 0
    for cell in nb.cells:
        cell.outputs = _merged_streams(cell.get("outputs", []))
        if cell.cell_type == "markdown":
            out += [cell.source, ""]
            continue
        if cell.cell_type != "code":
            continue
        out += ["```python", cell.source, "```", ""]
        for output in cell.get("outputs", []):
            data = output.get("data", {})
            if "image/png" in data:
                count += 1
                name = f"{path.stem}_{count}.png"
                (figures / name).write_bytes(base64.b64decode(data["image/png"]))
                out += [f"![figure {count}]({figures.name}/{name})", ""]
                continue
            if output.get("output_type") == "stream":
                text = output.get("text", "") if output.get("name") == "stdout" else ""
            else:
                text = data.get("text/plain", "")
            if text:
                out += ["```text", "".join(text).rstrip("\n"), "```", ""]
    return "\n".join(out)


def generate(app=None):
    """Write the generated pages (only those whose text changed, so a rebuild stays incremental)."""
    GENERATED.mkdir(exist_ok=True)
    pages = {"configuration_keys.md": configuration_keys_markdown(), "cli_reference.md": cli_reference_markdown(),
             "exploration.md": notebook_markdown(ROOT / "notebooks" / "exploration.ipynb", GENERATED / "figures")}
    for name, text in pages.items():
        path = GENERATED / name
        if not path.exists() or path.read_text(encoding="utf-8") != text:
            path.write_text(text, encoding="utf-8")


def setup(app):
    app.connect("builder-inited", generate)
    return {"version": "1", "parallel_read_safe": True, "parallel_write_safe": True}
