"""Shared fixtures and helpers of the suite (independent of the working directory and MPLBACKEND)."""
import os
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent))
# The suite never touches the user's compiled cache (the cache tests set their own directory).
os.environ["TPK_OPT_CACHE"] = "off"
# Figures render off screen whatever the user's MPLBACKEND says.
os.environ["MPLBACKEND"] = "Agg"

from tpk_opt import Launcher, build_table  # noqa: E402
from tpk_opt.cli import main  # noqa: E402

#: The shipped lookup table.
SHIPPED_TABLE = Path(__file__).resolve().parent.parent / "tables" / "default.csv"


def run_cli(capsys, *argv):
    """Run ``tpk-opt`` in process: ``(exit code, stdout, stderr)``."""
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


@pytest.fixture(scope="session")
def launcher():
    return Launcher.default()


@pytest.fixture(scope="session")
def robust_table(launcher):
    """The robust default table (2:11:1 bar, refined)."""
    return build_table(launcher, robust=True)

