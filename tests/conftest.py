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

#: Tests started first, longest first: on two workers a long test collected last (the notebook
#: comes after every room's tests) keeps one worker busy after the other has finished.
LONGEST_FIRST = (
    "tests/test_notebooks.py::test_notebook_executes",
    "tests/tables/test_table_2d_refine.py",
)


def pytest_collection_modifyitems(config, items):
    def rank(item):
        return next((j for j, prefix in enumerate(LONGEST_FIRST) if item.nodeid.startswith(prefix)),
                    len(LONGEST_FIRST))

    items.sort(key=rank)  # stable: every other test keeps its place


#: The shipped lookup table.
SHIPPED_TABLE = Path(__file__).resolve().parent.parent / "tables" / "default.csv"


#: A 324 mm tube far from the thesis's launcher (250 kg, 60 L at 200 bar, 25 L chamber, 3 m stroke,
#: 900 mm2 open, 12 m/s, 40 g): deep down its slow launches stall and their speed rises and falls with
#: the opening.
TUBE_324 = {"launcher": {"caliber_m": 0.324, "vehicle_mass_kg": 250.0, "cylinder_volume_m3": 0.060,
                         "cylinder_pressure_bar": 200.0, "chamber_volume_m3": 0.025, "stroke_m": 3.0,
                         "valve_area_max_mm2": 900.0},
            "mission": {"target_speed_mps": 12.0, "max_overload_g": 40.0}}
COARSE_MOTOR = {"motor": {"step_angle_deg": 1.8, "microsteps": 1, "gear_ratio": 1.0}}


def tube_324(release_force_n=0.0, coarse=False):
    """The :data:`TUBE_324` launcher, held by a latch that lets go at ``release_force_n`` [N], on the
    :data:`COARSE_MOTOR` (34 whole steps: 1.8 deg, no gearing) with ``coarse``."""
    from tpk_opt import Launcher

    d = Launcher.default().to_dict()
    for section, values in {**TUBE_324, **(COARSE_MOTOR if coarse else {})}.items():
        d[section].update(values)
    d["launcher"]["release_force_n"] = release_force_n
    return Launcher.from_dict(d, source="test")


def latched_tube(coarse=True):
    """A launcher with no safe setting deep down: :func:`tube_324` held by a latch that lets go at
    120 kN (its release alone is 48.9 g), on the coarse motor with ``coarse``."""
    return tube_324(120000.0, coarse)


def edit_csv(src, dst, change):
    """Apply ``change(header, rows)`` to the data rows of a CSV table, keep the comments."""
    lines = src.read_text().splitlines()
    comments = [ln for ln in lines if ln.startswith("#")]
    data = [ln.split(",") for ln in lines if ln and not ln.startswith("#")]
    header, rows = data[0], data[1:]
    header, rows = change(header, rows)
    dst.write_text("\n".join(comments + [",".join(header)] + [",".join(r) for r in rows]) + "\n")
    return dst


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



#: A small table through the CLI: what the compiled-cache tests run (test_cache, test_function_store).
CACHE_TABLE = ["table", "--pressures", "4:6:1", "--no-refine", "-q"]


@pytest.fixture
def fresh_shooters():
    """No design-path shooter of an earlier test (each cache state builds or loads its own)."""
    from tpk_opt.designpath.shooting import shooter_of

    shooter_of.cache_clear()
    yield
    shooter_of.cache_clear()


@pytest.fixture(scope="module")
def reference_output():
    """What the cache tests' table prints with the cache off (every cache state must reproduce it)."""
    import os
    from contextlib import redirect_stdout
    from io import StringIO

    from tpk_opt.cli import main
    from tpk_opt.designpath.shooting import shooter_of

    os.environ["TPK_OPT_CACHE"] = "off"
    shooter_of.cache_clear()
    buf = StringIO()
    with redirect_stdout(buf):
        assert main(CACHE_TABLE) == 0
    return buf.getvalue()


@pytest.fixture(scope="session")
def compiled_default_cache(tmp_path_factory):
    """The default launcher's functions compiled once (about 27 s) into a cache directory of the
    session's: ``(directory, entry, progress lines)``. The slow tests that need a built cache share
    it (their ``xdist_group("compiled-cache")`` keeps them on one worker)."""
    import os

    from tpk_opt import Launcher
    from tpk_opt.designpath.shooting import compile_batch_functions

    directory, before, lines = tmp_path_factory.mktemp("compiled"), os.environ.get("TPK_OPT_CACHE"), []
    os.environ["TPK_OPT_CACHE"] = str(directory)
    try:
        entry = compile_batch_functions(Launcher.default(), progress=lines.append)
    finally:
        if before is None:
            os.environ.pop("TPK_OPT_CACHE", None)
        else:
            os.environ["TPK_OPT_CACHE"] = before
    return directory, entry, lines


def run_cache_table(capsys):
    """The cache tests' table by the CLI with fresh shooters: ``(code, stdout, stderr lines)``."""
    from tpk_opt.cli import main
    from tpk_opt.designpath.shooting import shooter_of

    shooter_of.cache_clear()
    code = main(CACHE_TABLE)
    out, err = capsys.readouterr()
    return code, out, [ln for ln in err.splitlines() if ln.strip()]


@pytest.fixture(scope="session")
def gate_launches():
    """The memo of ``shared_launches``: launcher (or its id) -> (launcher, {launch key: result}); the
    launcher is held, so an id stays its own."""
    return {}


@pytest.fixture(scope="module")
def shared_launches(gate_launches):
    """The gate's launches shared by the checks of the modules that use it: ``check_table`` makes a
    fresh :class:`~tpk_opt.gate.resimulator.Resimulator` each call, which memoises its adaptive launches
    for that call only; a module that checks the same launcher's tables again and again (a tampered
    claim, another limit or tolerance, ``check`` then ``report``) re-simulates the same points each
    time. In a module that uses this fixture (``pytestmark = pytest.mark.usefixtures("shared_launches")``)
    every resimulator of an equal launcher looks its launches up in one memo first (the worker's,
    shared by those modules): a launch is a function of the launcher's parameters (a frozen
    dataclass), the pressure, the step count and the corner, so every check still judges the same
    figures, by the gate's own code, each time; only the simulation is not repeated. A launcher with
    a measured valve is matched by identity only (its characteristic names a file, whose content a
    test may change). No module that uses it may patch the physics (simulate's integrators, limits)."""
    from tpk_opt.gate.resimulator import Resimulator

    original = Resimulator.launch
    launches = gate_launches

    def launch(self, pressure, steps, temperature=None, **physics):
        if temperature is not None:
            physics.setdefault("air_temperature_k", temperature)
        la = self.launcher
        memo = launches.setdefault(la if la.characteristic == "geometric" else id(la), (la, {}))[1]
        key = (pressure, steps, tuple(sorted(physics.items())))
        if key not in memo:  # a launch that raises is not kept (nor is it by the gate's own memo)
            memo[key] = original(self, pressure, steps, **physics)
        return memo[key]

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(Resimulator, "launch", launch)
        yield launches
