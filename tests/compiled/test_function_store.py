"""The serialised functions of ``tpk-opt cache build``: keyed by tpk_opt's source, CasADi, numpy and
the geometry (nothing built for the key), verified before use, never fatal, the same numbers."""
import json
import os
import warnings

import numpy as np
import pytest
from conftest import run_cache_table as run_table

from tpk_opt.cli import main
from tpk_opt.compiled import cache, function_store
from tpk_opt.designpath.graph import RowParameters, columns
from tpk_opt.designpath.shooting import Shooter

pytestmark = pytest.mark.usefixtures("fresh_shooters")


@pytest.fixture
def stored(monkeypatch, tmp_path, launcher):
    """A stored entry of the default geometry (no compiled library: ``load_key`` finds none)."""
    monkeypatch.setenv("TPK_OPT_CACHE", str(tmp_path))
    return Shooter(launcher.geometry, use_cache=False).store()


def test_the_key_needs_nothing_built(launcher):
    a = function_store.key_inputs(launcher.geometry, 32, False)
    assert a["source"] == function_store.source_hash() and len(a["source"]) == 64
    assert function_store.key(a) != function_store.key(function_store.key_inputs(launcher.geometry, 32, True))
    other = function_store.key_inputs(launcher.replace(caliber_m=0.1).geometry, 32, False)
    assert function_store.key(a) != function_store.key(other)


def test_a_stored_entry_round_trips(stored, launcher):
    functions, extra = function_store.load(launcher.geometry, 32, False)
    assert [f.name() for f in functions] == ["tpk_partial_step"]
    assert len(extra["compiled_key"]) == 24 and extra["compiled_names"] == ["tpk_shoot", "tpk_newton", "tpk_exit"]
    assert extra["compiled_key"] == cache.key(Shooter(launcher.geometry, use_cache=False).functions)


def test_another_source_hash_is_not_used(stored, monkeypatch, launcher):
    monkeypatch.setattr(function_store, "source_hash", lambda: "0" * 64)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert function_store.load(launcher.geometry, 32, False) is None  # another key: not found
    # the entry moved to the other source's key: its metadata says whose it is
    target = stored.parent / function_store.key(function_store.key_inputs(launcher.geometry, 32, False))
    os.rename(stored, target)
    with pytest.warns(cache.CacheWarning, match="another tpk_opt") as record:
        assert function_store.load(launcher.geometry, 32, False) is None
    assert len(record) == 1


def _loaded_shooter(monkeypatch, launcher):
    """A Shooter through the stored entry, its 'compiled' functions the virtual machine's."""
    vm = Shooter(launcher.geometry, use_cache=False)
    monkeypatch.setattr(cache, "load_key", lambda names, key: [vm.shoot, vm.newton, vm.exit])
    return vm, Shooter(launcher.geometry)


def test_a_loaded_shooter_builds_nothing_and_gives_the_same_numbers(stored, monkeypatch, launcher):
    import tpk_opt.designpath.shooting as shooting

    vm, loaded = _loaded_shooter(monkeypatch, launcher)
    monkeypatch.setattr(shooting, "shooting_graph", None)  # would fail if called
    loaded = Shooter(launcher.geometry)
    assert loaded.loaded and loaded.compiled
    par = columns([RowParameters.of(launcher, p) for p in (2.0, 6.0, 11.0)])
    a, tau = np.array([0.3, 0.6, 1.0]), np.array([1.0, 0.8, 0.75])
    for x, y in zip(vm.trajectories(a, tau, par), loaded.trajectories(a, tau, par)):
        assert np.array_equal(x, y)
    assert [vars(s) for s in vm.shots(a, tau, par)] == [vars(s) for s in loaded.shots(a, tau, par)]


@pytest.mark.parametrize("damage", ["truncate", "flip", "metadata"])
def test_a_corrupt_entry_warns_once_and_changes_nothing(capsys, stored, damage, reference_output):
    path = stored / function_store.FUNCTIONS
    data = path.read_bytes()
    if damage == "truncate":
        path.write_bytes(data[: len(data) // 2])
    elif damage == "flip":
        path.write_bytes(data[:100] + bytes([data[100] ^ 1]) + data[101:])
    else:
        (stored / cache.METADATA).write_text("{not json")
    code, out, err = run_table(capsys)
    assert code == 0 and out == reference_output
    assert len(err) == 1 and err[0].startswith("tpk-opt: warning: serialised functions"), err


def test_cache_clear_removes_the_stored_entries(capsys, stored):
    assert main(["cache", "info", "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert [(e["kind"], e["valid"]) for e in info["entries"]] == [("serialised", True)]
    assert main(["cache", "clear"]) == 0
    assert "removed 1" in capsys.readouterr().out and list(stored.parent.iterdir()) == []


@pytest.mark.slow
@pytest.mark.xdist_group("compiled-cache")
@pytest.mark.skipif(cache.compiler() is None, reason="no C compiler on this machine")
def test_a_built_cache_loads_instead_of_building(capsys, monkeypatch, compiled_default_cache, launcher,
                                                 reference_output):
    monkeypatch.setenv("TPK_OPT_CACHE", str(compiled_default_cache[0]))  # `cache build`'s entries
    shooter = Shooter(launcher.geometry)
    assert shooter.loaded and shooter.compiled
    code, out, err = run_table(capsys)
    assert code == 0 and out == reference_output and err == []
