"""The front door and the documentation site (issue 29): a short README, an API reference with every
public name, the configuration keys and the command line generated from the code."""
import argparse
import re
import sys
from pathlib import Path

import pytest

import tpk_opt
from tpk_opt.cli import build_parser
from tpk_opt.config import keys

ROOT = Path(__file__).resolve().parents[2]
DOCS = ROOT / "docs"
sys.path.insert(0, str(DOCS / "_ext"))
import tpk_docs  # noqa: E402

README = (ROOT / "README.md").read_text(encoding="utf-8")
#: What CI and users run first: the README opens with exactly these two commands.
OPENING = """# tpk_opt

```bash
pip install . && tpk-opt table                   # install, run the main job on the embedded defaults
pip install -e '.[test]' && python -m pytest -q -n 2  # install with the test tools, run the tests
```
"""


def test_the_readme_is_at_most_200_lines_and_opens_with_the_two_commands():
    assert len(README.splitlines()) <= 200
    assert README.startswith(OPENING)


def test_every_page_and_link_of_the_readme_exists():
    for target in re.findall(r"\]\(([^)#]+)(?:#[^)]*)?\)", README):
        if not target.startswith("http"):
            assert (ROOT / target).exists(), target
    toctree = (DOCS / "index.md").read_text(encoding="utf-8") + (DOCS / "figures.md").read_text(encoding="utf-8")
    for page in DOCS.glob("*.md"):
        assert page.name == "index.md" or f"\n{page.stem}\n" in toctree, f"{page.name} is in no toctree"


def _plotting_functions():
    import inspect

    from tpk_opt import plotting
    return sorted(n for n, o in vars(plotting).items()
                  if inspect.isfunction(o) and not n.startswith("_") and o.__module__ == plotting.__name__)


def test_every_public_name_is_in_the_api_reference():
    api = (DOCS / "api.md").read_text(encoding="utf-8")
    documented = set(re.findall(r"^\.\. (?:auto|py:)?(?:function|class|exception|data):: tpk_opt\.(\w+)", api, re.M))
    assert set(tpk_opt.__all__) <= documented, sorted(set(tpk_opt.__all__) - documented)
    assert ".. automodule:: tpk_opt.deliverables.plotting" in api and _plotting_functions()


@pytest.mark.slow  # about 10 s: Sphinx imports every room
def test_the_built_api_reference_has_every_public_name(tmp_path):
    """The API page alone, built with warnings as errors: its inventory names every public name."""
    sphinx = pytest.importorskip("sphinx.cmd.build", reason="the docs extra: pip install -e '.[docs]'")
    from sphinx.util.inventory import InventoryFile

    source = tmp_path / "docs"
    source.mkdir()
    for name in ("conf.py", "api.md"):
        (source / name).write_text((DOCS / name).read_text(encoding="utf-8"), encoding="utf-8")
    (source / "_ext").symlink_to(DOCS / "_ext")
    (source / "index.md").write_text("# API\n\n```{toctree}\napi\n```\n", encoding="utf-8")
    assert sphinx.build_main(["-W", "--keep-going", "-q", "-b", "html", "-D", "root_doc=index",
                              str(source), str(tmp_path / "html")]) == 0
    with open(tmp_path / "html" / "objects.inv", "rb") as f:
        inventory = InventoryFile.load(f, "", lambda *parts: "/".join(parts))
    names = {name for entries in inventory.values() for name in entries} if isinstance(inventory, dict) else {
        item.name for item in inventory}
    assert {f"tpk_opt.{n}" for n in tpk_opt.__all__} <= names
    assert {f"tpk_opt.deliverables.plotting.{n}" for n in _plotting_functions()} <= names


def test_the_configuration_reference_has_every_key_with_its_unit_default_and_range():
    page = tpk_docs.configuration_keys_markdown()
    assert "{include} _generated/configuration_keys.md" in (DOCS / "configuration.md").read_text(encoding="utf-8")
    for section, names in keys.SECTIONS.items():
        body = page.split(f"### `[{section}]`")[1].split("###")[0]
        for key in names:
            assert f"| `{key}` |" in body, (section, key)
    assert "| `cylinder_pressure_bar` | bar (absolute) | `220.0` | (0, 2000] |" in page
    assert "| `microsteps` | microsteps per step | `16` | (0, 1024], whole |" in page
    assert '| `equation_of_state` | - | `"ideal"` | `"ideal"` or `"real-air"` |' in page
    assert "| `friction_force_n` | N | `0.0` | [0, 1e+08] |" in page


@pytest.mark.parametrize("field, text", [("caliber_m", "(0, 5]"), ("discharge_coefficient", "> 0"),
                                         ("tolerance_air_temperature_k", "≥ 0"), ("tolerance_motor_steps",
                                                                                  "[0, 1000], whole")])
def test_the_accepted_range_is_what_the_launcher_accepts(field, text):
    assert tpk_docs.accepted_range(field) == text


def test_the_cli_reference_has_every_option_of_every_command_also_the_deferred_ones():
    page = tpk_docs.cli_reference_markdown()
    assert "{include} _generated/cli_reference.md" in (DOCS / "cli.md").read_text(encoding="utf-8")
    parser = build_parser()
    commands = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction)).choices
    for name, sub in commands.items():
        section = page.split(f"### `tpk-opt {name}`")[1].split("\n### ")[0]
        options = [s for a in sub.fill()._actions if not isinstance(a, argparse._HelpAction)
                   for s in a.option_strings if s.startswith("--")]
        assert options or name == "series1"
        for option in options:
            assert f"`{option}" in section or f", {option}" in section, (name, option)
    for deferred in ("--plan", "--fit", "--uncertainty-out", "--free", "--minimize"):
        assert f"`{deferred} " in page


def test_the_notebook_page_has_the_committed_outputs(tmp_path):
    page = tpk_docs.notebook_markdown(ROOT / "notebooks" / "exploration.ipynb", tmp_path / "figures")
    assert "check passed: True" in page and "importance sampling:" in page
    assert len(list((tmp_path / "figures").glob("*.png"))) >= 7 and "](figures/exploration_1.png)" in page
