"""``import tpk_opt`` pays only for what is used: the public names are imported from their owners on
first use (behaviour, not timing: the timings are in benchmarks/bench.py)."""
import subprocess
import sys

import tpk_opt

#: Rooms a bare ``import tpk_opt`` must not import (the numerics, the products, the figures).
HEAVY = ("calibration", "sizing", "scheduling", "uncertainty", "deliverables", "tables", "optimiser", "designpath",
         "compiled", "gate", "model", "gas", "config", "cli")


def _fresh_modules(code):
    out = subprocess.run([sys.executable, "-c", code + "; import sys; "
                          "print(sorted(m for m in sys.modules if m.startswith(('tpk_opt', 'casadi', 'numpy', "
                          "'matplotlib', 'scipy', 'importlib.metadata'))))"],
                         capture_output=True, text=True, check=True)
    return eval(out.stdout)


def test_a_fresh_import_loads_no_heavy_room():
    modules = _fresh_modules("import tpk_opt")
    assert not [m for m in modules if m.split(".")[1:2] and m.split(".")[1] in HEAVY]
    assert not [m for m in modules if not m.startswith("tpk_opt")]  # neither casadi, numpy nor importlib.metadata


def test_a_public_name_imports_only_its_owner():
    modules = _fresh_modules("from tpk_opt import Launcher")
    assert "tpk_opt.config.params" in modules
    assert not [m for m in modules if m.split(".")[1:2] and m.split(".")[1] in
                ("calibration", "sizing", "scheduling", "uncertainty", "deliverables", "tables", "optimiser",
                 "designpath", "compiled", "gate")]


def test_every_public_name_is_importable_and_listed():
    names = [n for n in dir(tpk_opt) if not n.startswith("_")]
    for name in tpk_opt.__all__ + ["figure_sensitivities", "plotting"]:
        assert getattr(tpk_opt, name) is not None, name
    assert set(tpk_opt.__all__) - {"__version__"} <= set(names)
    assert tpk_opt.figure_sensitivities is tpk_opt.launch_sensitivities
    assert tpk_opt.calibrate.__module__ == "tpk_opt.calibration.calibrate"
    from tpk_opt import calibrate, check_table, design  # noqa: F401


def test_an_unknown_name_is_an_attribute_error():
    import pytest

    with pytest.raises(AttributeError, match="no attribute 'nope'"):
        tpk_opt.nope  # noqa: B018
    assert not hasattr(tpk_opt, "nope")


def test_the_version_is_the_installed_metadata():
    from importlib.metadata import version

    from tpk_opt import _version

    assert tpk_opt.__version__ == version("tpk_opt") == _version._read_version()


def test_the_command_line_imports_per_command():
    modules = _fresh_modules("from tpk_opt.cli import build_parser; build_parser().parse_args(['check', 'x.csv'])")
    assert not [m for m in modules if m.startswith(("tpk_opt.gate", "tpk_opt.tables", "tpk_opt.optimiser",
                                                    "tpk_opt.designpath", "tpk_opt.compiled", "tpk_opt.calibration.",
                                                    "tpk_opt.sizing.", "tpk_opt.deliverables", "matplotlib",
                                                    "importlib.metadata"))]
