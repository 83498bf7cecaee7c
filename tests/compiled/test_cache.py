"""The compiled cache: explicit, keyed by content, verified before use, never able to break a run."""
import json
import os
import warnings

import numpy as np
import pytest
from conftest import CACHE_TABLE as TABLE
from conftest import run_cache_table as run_table

from tpk_opt.cli import main
from tpk_opt.compiled import cache
from tpk_opt.designpath.graph import RowParameters, columns, shooting_graph
from tpk_opt.designpath.shooting import Shooter, compile_batch_functions, shooter_of
from tpk_opt.model.launch_model import model_of

#: One worker runs the module (``--dist loadgroup``): its reference outputs are computed once. The group is
#: the slow compiled-cache tests' (their marks would otherwise join the module's into another group).
pytestmark = [pytest.mark.usefixtures("fresh_shooters"), pytest.mark.xdist_group("compiled-cache")]


def functions(launcher):
    return Shooter(launcher.geometry, use_cache=False).functions


def fake_entry(root, launcher, content=b"\x7fELF not really a library", **meta_changes):
    """A cache entry at the right key whose metadata describes ``content``."""
    fs = functions(launcher)
    inputs = cache.key_inputs(fs)
    entry = root / cache.key(fs, inputs)
    entry.mkdir(parents=True)
    (entry / cache.LIBRARY).write_bytes(content)
    import hashlib
    meta = {"inputs": inputs, "size": len(content), "sha256": hashlib.sha256(content).hexdigest(),
            "geometry": launcher.geometry.to_dict()}
    meta.update(meta_changes)
    (entry / cache.METADATA).write_text(json.dumps(meta))
    return entry


@pytest.mark.slow  # CI's budget: the default suite runs in 2 minutes
def test_key_depends_on_the_geometry_not_on_the_parameters(launcher):
    base = cache.key(functions(launcher))
    for change in (dict(vehicle_mass_kg=25.0), dict(cylinder_pressure_bar=200.0), dict(stroke_m=0.9),
                   dict(target_speed_mps=17.0), dict(air_temperature_k=280.0)):
        assert cache.key(functions(launcher.replace(**change))) == base
    for change in (dict(caliber_m=0.1), dict(valve_area_max_mm2=50.0), dict(chamber_volume_m3=0.003),
                   dict(gas_constant_j_kg_k=288.0)):
        assert cache.key(functions(launcher.replace(**change))) != base


def test_a_constant_baked_into_the_graph_changes_the_key(launcher, monkeypatch):
    """Standard gravity enters the overload in the compiled graph; no source list to keep."""
    import tpk_opt.model.launch_model as launch_model
    base = cache.key(functions(launcher))
    monkeypatch.setattr(launch_model, "STANDARD_GRAVITY", 9.81)
    model_of.cache_clear()
    shooting_graph.cache_clear()
    try:
        assert cache.key(functions(launcher)) != base
    finally:
        monkeypatch.undo()
        model_of.cache_clear()
        shooting_graph.cache_clear()
    assert cache.key(functions(launcher)) == base


def test_key_includes_compiler_and_machine(launcher, monkeypatch, tmp_path):
    fs = functions(launcher)
    inputs = cache.key_inputs(fs)
    assert {"casadi", "machine", "flags", "compiler"} <= set(inputs)
    other = dict(inputs, machine="sparc64")
    assert cache.key(fs, other) != cache.key(fs, inputs)


@pytest.mark.parametrize("location", ["off", "", "nonexistent-home", "empty-home"])
def test_locations(monkeypatch, tmp_path, location):
    monkeypatch.delenv("XDG_CACHE_HOME", raising=False)
    monkeypatch.setenv("TPK_OPT_CACHE", "off" if location == "off" else "")
    if location == "nonexistent-home":
        monkeypatch.setenv("HOME", "/nonexistent")
        assert cache.directory() == cache.Path("/nonexistent/.cache/tpk_opt")
    elif location == "empty-home":
        monkeypatch.setenv("HOME", "")
        assert cache.directory() is None  # never /.cache
    elif location == "off":
        assert cache.directory() is None
    else:
        monkeypatch.setenv("HOME", str(tmp_path))
        assert cache.directory() == tmp_path / ".cache" / "tpk_opt"


#: The other command of the damaged-entries test: its output with the cache off is every damage's reference.
OPTIMIZE = ["optimize", "--pressure", "5", "--json"]


@pytest.fixture(scope="module")
def optimize_reference():
    """What ``OPTIMIZE`` prints with the cache off and fresh shooters (once for every damage)."""
    from contextlib import redirect_stdout
    from io import StringIO

    before = os.environ.get("TPK_OPT_CACHE")
    os.environ["TPK_OPT_CACHE"] = "off"
    shooter_of.cache_clear()
    buf = StringIO()
    try:
        with redirect_stdout(buf):
            assert main(OPTIMIZE) == 0
    finally:
        shooter_of.cache_clear()
        if before is None:
            os.environ.pop("TPK_OPT_CACHE", None)
        else:
            os.environ["TPK_OPT_CACHE"] = before
    return json.loads(buf.getvalue())


@pytest.mark.parametrize("damage", ["truncated", "empty", "garbage", "foreign-machine", "no-metadata"])
def test_damaged_entries_warn_once_and_change_nothing(capsys, monkeypatch, tmp_path, launcher, reference_output,
                                                       optimize_reference, damage):
    monkeypatch.setenv("TPK_OPT_CACHE", str(tmp_path))
    content = b"\x7fELF" + bytes(range(256)) * 64
    entry = fake_entry(tmp_path, launcher, content, **({"inputs": {"machine": "sparc64"}}
                                                        if damage == "foreign-machine" else {}))
    lib = entry / cache.LIBRARY
    if damage == "truncated":
        lib.write_bytes(content[:100])
    elif damage == "empty":
        lib.write_bytes(b"")
    elif damage == "no-metadata":
        (entry / cache.METADATA).unlink()
    # "garbage": metadata consistent with a file that is no library: the load itself fails
    code, out, err = run_table(capsys)
    assert code == 0 and out == reference_output
    assert len(err) == 1 and err[0].startswith("tpk-opt: warning: compiled cache entry"), err
    assert "Traceback" not in "\n".join(err)
    # other commands that use the batch functions behave alike (their output with the cache off: the fixture)
    shooter_of.cache_clear()
    assert main(OPTIMIZE) == 0
    captured = capsys.readouterr()
    assert json.loads(captured.out) == optimize_reference and captured.err.count("tpk-opt: warning:") == 1


@pytest.mark.parametrize("where", ["file", "read-only", "under-a-file"])
def test_unusable_locations_never_break_a_run(capsys, monkeypatch, tmp_path, reference_output, where):
    target = tmp_path / "c"
    if where == "file":
        target.write_text("not a directory")
    elif where == "under-a-file":
        (tmp_path / "f").write_text("x")
        target = tmp_path / "f" / "cache"
    else:
        target.mkdir()
        target.chmod(0o555)
    monkeypatch.setenv("TPK_OPT_CACHE", str(target))
    code, out, err = run_table(capsys)
    assert code == 0 and out == reference_output
    assert len(err) <= 1 and "Traceback" not in "\n".join(err)
    if where != "read-only":
        assert err and err[0].startswith("tpk-opt: warning: compiled cache"), err


def test_missing_library_gives_one_hint_unless_quiet(capsys, monkeypatch, tmp_path, reference_output):
    monkeypatch.setenv("TPK_OPT_CACHE", str(tmp_path))
    code, out, err = run_table(capsys)
    assert code == 0 and out == reference_output and err == []  # --quiet
    shooter_of.cache_clear()
    assert main([a for a in TABLE if a != "-q"]) == 0
    captured = capsys.readouterr()
    hints = [ln for ln in captured.err.splitlines() if ln.startswith("tpk-opt:")]
    assert captured.out == reference_output
    if cache.compiler() is not None:
        assert len(hints) == 1 and "tpk-opt cache build" in hints[0] and "hint" in hints[0]


def test_stale_and_live_locks(monkeypatch, tmp_path):
    lock = tmp_path / "k.lock"
    lock.write_text("999999999 0\n")  # a killed builder: dead PID, old
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        cache._acquire(lock)
    assert any("stale build lock" in str(w.message) for w in caught)
    assert lock.read_text().split()[0] == str(os.getpid())
    with pytest.raises(cache.CacheError, match="another build is running"):
        cache._acquire(lock)  # our own live, fresh lock
    lock.unlink()


def test_failed_build_releases_its_lock_and_leaves_nothing(monkeypatch, tmp_path, launcher):
    monkeypatch.setenv("TPK_OPT_CACHE", str(tmp_path))
    monkeypatch.setenv("CC", "false")  # a "compiler" that always fails
    with pytest.raises(cache.CacheError, match="failed"):
        compile_batch_functions(launcher)
    assert list(tmp_path.iterdir()) == []


def test_build_refuses_when_disabled(monkeypatch, launcher):
    monkeypatch.setenv("TPK_OPT_CACHE", "off")
    with pytest.raises(cache.CacheError, match="disabled"):
        compile_batch_functions(launcher)


def test_entries_of_other_geometries_cost_nothing(capsys, monkeypatch, tmp_path, launcher, reference_output):
    monkeypatch.setenv("TPK_OPT_CACHE", str(tmp_path))
    fake_entry(tmp_path, launcher.replace(caliber_m=0.1), b"garbage")  # another launcher's entry
    code, out, err = run_table(capsys)
    assert code == 0 and out == reference_output and err == []


def test_cache_info_and_clear(capsys, monkeypatch, tmp_path, launcher):
    monkeypatch.setenv("TPK_OPT_CACHE", str(tmp_path))
    fake_entry(tmp_path, launcher)
    assert main(["cache", "info", "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["directory"] == str(tmp_path) and len(info["entries"]) == 1 and info["entries"][0]["valid"]
    assert main(["cache", "clear"]) == 0
    assert "removed 1" in capsys.readouterr().out and list(tmp_path.iterdir()) == []


def _children():
    me = str(os.getpid())
    kids = []
    for pid in filter(str.isdigit, os.listdir("/proc")):
        try:
            with open(f"/proc/{pid}/stat") as fh:
                fields = fh.read().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if fields[1] == me:
            kids.append(pid)
    return kids


@pytest.mark.skipif(not os.path.isdir("/proc"), reason="needs /proc")
def test_library_calls_leave_no_child_process(monkeypatch, tmp_path, launcher):
    from tpk_opt import build_table, optimize
    monkeypatch.setenv("TPK_OPT_CACHE", str(tmp_path))  # an enabled, empty cache: nothing may compile
    before = set(_children())
    optimize(launcher, 6.0)
    build_table(launcher, pressures_bar=[3.0, 5.0])
    assert set(_children()) - before == set()
    assert list(tmp_path.iterdir()) == []


@pytest.mark.slow
@pytest.mark.xdist_group("compiled-cache")
@pytest.mark.skipif(cache.compiler() is None, reason="no C compiler on this machine")
def test_compiled_library_gives_the_same_numbers(capsys, monkeypatch, compiled_default_cache, launcher,
                                                 reference_output):
    directory, entry, lines = compiled_default_cache
    monkeypatch.setenv("TPK_OPT_CACHE", str(directory))
    assert (entry / cache.LIBRARY).is_file() and not list(directory.glob("*.lock"))
    assert any("compiling" in ln for ln in lines)
    vm, compiled = Shooter(launcher.geometry, use_cache=False), Shooter(launcher.geometry)
    assert compiled.compiled and not vm.compiled
    par = columns([RowParameters.of(launcher, p) for p in (2.0, 6.0, 11.0)])
    a, tau = np.array([0.3, 0.6, 1.0]), np.array([1.0, 0.8, 0.75])
    for x, y in zip(vm.trajectories(a, tau, par), compiled.trajectories(a, tau, par)):
        assert (x is None and y is None) or np.allclose(x, y, rtol=1e-12, atol=1e-12)  # None: no holdback
    code, out, err = run_table(capsys)
    assert code == 0 and out == reference_output and err == []  # compiled: no hint, same table


def test_fine_build_compiles_and_stores_both_grids(monkeypatch, tmp_path, launcher):
    """``compile_batch_functions(fine=True)`` builds the default grid's functions and the fine grid's
    (twice as many RK4 intervals) and stores both loaders; it returns the default grid's entry (the
    compiler is not run here: the build is recorded)."""
    from tpk_opt.designpath import shooting

    built, stored = [], []
    monkeypatch.setattr(cache, "build", lambda functions, geometry=None, progress=None: built.append(
        functions[0].name()) or tmp_path / f"entry{len(built)}")
    monkeypatch.setattr(shooting.Shooter, "store", lambda self: stored.append(self._n_intervals))
    assert compile_batch_functions(launcher, fine=True) == tmp_path / "entry1"
    assert stored == [shooting.N_INTERVALS, shooting.FINE_INTERVALS] and len(built) == 2
    built.clear(), stored.clear()
    compile_batch_functions(launcher)
    assert stored == [shooting.N_INTERVALS] and len(built) == 1


@pytest.mark.slow  # 2.5 s: a row at 420 m
def test_cache_build_compiles_the_fine_grid_only_for_a_table_that_needs_it(launcher):
    """The default launcher's table to 98 m (its deepest row valve-limited at 18.6 m/s, fast) is served by
    the default grid; one to 420 m (fully open the vehicle stalls in the tube and leaves slowly) runs the fine grid."""
    from tpk_opt.tables.table import fine_grid_needed

    assert fine_grid_needed(launcher, 98.0)[0] is False
    needed, reason = fine_grid_needed(launcher, 420.0)
    assert needed and "slow rows run the fine grid too" in reason  # 420 m: it stalls and leaves, slowly


def test_cache_depths_only_with_build(capsys):
    assert main(["cache", "info", "--depths", "10:20:5"]) == 2
    assert "--depths: only with build" in capsys.readouterr().err


def test_the_hint_names_the_fine_grid_where_slow_rows_ran_uncompiled(capsys, monkeypatch, tmp_path):
    """A table with slow rows (the default launcher at 300 m, far past its reach) ran them on the fine
    grid: with the default grid compiled and the fine one not, the hint says to build with the
    table's --depths; a table without slow rows, the default grid compiled, gets no hint."""
    from tpk_opt.designpath import shooting

    monkeypatch.setenv("TPK_OPT_CACHE", str(tmp_path))
    monkeypatch.setattr(shooting, "runs_compiled", lambda launcher, fine=False: not fine)
    if cache.compiler() is None:
        pytest.skip("no C compiler: no hint is given")
    assert main(["table", "--depths", "300:300:1", "--no-refine", "-o", str(tmp_path / "t.csv")]) == 0
    hints = [ln for ln in capsys.readouterr().err.splitlines() if "hint:" in ln]
    assert len(hints) == 1 and "cache build --depths 300:300:1" in hints[0] and "fine grid" in hints[0]
    assert main(["table", "--depths", "50:50:1", "--no-refine", "-o", str(tmp_path / "u.csv")]) == 0
    assert not [ln for ln in capsys.readouterr().err.splitlines() if "hint:" in ln]
