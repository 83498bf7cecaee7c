"""The package's rooms and their one-way layers (the import-linter contracts in pyproject.toml).

The contracts name subpackages, so a module is placed by the folder it lies in; these tests keep
that true (no module outside a room of the layers) and show that the contracts catch an import
the wrong way (lint-imports run on a copy of the package with wrong imports injected).
"""
import os
import pkgutil
import shutil
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

import tpk_opt

ROOT = Path(__file__).resolve().parents[1]
CONFIG = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["importlinter"]
LAYERS = next(c for c in CONFIG["contracts"] if c["type"] == "layers")["layers"]
#: The public front: the package itself and ``python -m tpk_opt``.
FRONT = {"tpk_opt", "tpk_opt.__main__"}


def _layer_members():
    return [name.strip() for layer in LAYERS for name in layer.split("|")]


def _modules():
    yield "tpk_opt"
    for info in pkgutil.walk_packages(tpk_opt.__path__, "tpk_opt."):
        yield info.name


def test_every_module_lies_in_a_layer_of_the_contract():
    members = _layer_members()
    outside = [m for m in _modules() if m not in FRONT
               and not any(m == room or m.startswith(room + ".") for room in members)]
    assert outside == []


def test_the_layers_name_rooms_not_modules():
    """Every layer entry is a subpackage (a room), but for the version module at the bottom."""
    for name in _layer_members():
        path = ROOT / name.replace(".", "/")
        assert (path / "__init__.py").is_file() or name == "tpk_opt._version", name


def test_the_top_level_keeps_only_the_public_front():
    files = sorted(p.name for p in (ROOT / "tpk_opt").glob("*.py"))
    assert files == ["__init__.py", "__main__.py", "_version.py"]


def test_no_public_name_shadows_a_room():
    """``tpk_opt.<room>`` is the room after importing it (a public function of the same name would
    hide it: ``tpk_opt.design`` is the sizing function, so that room is ``sizing``)."""
    import importlib

    for room in sorted({m.split(".")[1] for m in _layer_members() if m.count(".") == 1}):
        module = importlib.import_module(f"tpk_opt.{room}")
        assert getattr(tpk_opt, room) is module, room


INJECTED = {
    # a sibling product importing another (sizing and the valve schedule are independent rooms)
    "tpk_opt/sizing/problem.py": ("from tpk_opt.scheduling import valve_schedule",
                                  "tpk_opt.sizing is not allowed to import tpk_opt.scheduling"),
    # the model importing the design path above it
    "tpk_opt/model/simulate.py": ("from tpk_opt.designpath import shooting",
                                  "tpk_opt.model is not allowed to import tpk_opt.designpath"),
    # the table's builder importing the gate that re-checks it (siblings on one floor)
    "tpk_opt/tables/refine.py": ("from tpk_opt.gate import claims",
                                 "tpk_opt.tables is not allowed to import tpk_opt.gate"),
    # the gate importing the design path, or the table's builder
    "tpk_opt/gate/check.py": ("from tpk_opt.designpath import shooting",
                              "tpk_opt.gate.check -> tpk_opt.designpath.shooting"),
    "tpk_opt/gate/claims.py": ("from tpk_opt.tables import rows",
                               "tpk_opt.gate.claims -> tpk_opt.tables.rows"),
    # a figure computing what it draws
    "tpk_opt/deliverables/plotting.py": ("from tpk_opt.model.simulate import simulate",
                                         "tpk_opt.deliverables.plotting -> tpk_opt.model.simulate"),
}


@pytest.mark.skipif(shutil.which("lint-imports") is None, reason="import-linter (the lint extra) not installed")
def test_an_import_the_wrong_way_breaks_the_contracts(tmp_path):
    shutil.copytree(ROOT / "tpk_opt", tmp_path / "tpk_opt", ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copy(ROOT / "pyproject.toml", tmp_path)
    env = {**os.environ, "PYTHONPATH": str(tmp_path)}
    run = [shutil.which("lint-imports"), "--no-cache"]
    clean = subprocess.run(run, cwd=tmp_path, env=env, capture_output=True, text=True)
    assert clean.returncode == 0, clean.stdout
    for rel, (line, _) in INJECTED.items():
        path = tmp_path / rel
        path.write_text(path.read_text() + f"\n{line}  # injected\n")
    broken = subprocess.run(run, cwd=tmp_path, env=env, capture_output=True, text=True)
    assert broken.returncode == 1
    for _, message in INJECTED.values():
        assert message in broken.stdout
    # all four contracts: the layers (sizing -> scheduling, model -> design path, builder <-> gate), the
    # gate's and the deliverables' forbidden lists, and the cycles (model -> design path -> model)
    assert "Contracts: 0 kept, 4 broken." in broken.stdout
    assert str(tmp_path) in subprocess.run([sys.executable, "-c", "import tpk_opt; print(tpk_opt.__file__)"],
                                           cwd=tmp_path, env=env, capture_output=True, text=True).stdout
