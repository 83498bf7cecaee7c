"""The built batch functions themselves in the on-disk cache (CasADi serialisation): a fresh process
with a built cache loads the design path's functions instead of building their graphs.

Written only by ``tpk-opt cache build`` (:func:`save`, beside the compiled library); read by every
:class:`~tpk_opt.designpath.shooting.Shooter` (:func:`load`). Keyed by what determines the
functions without building them: a hash of tpk_opt's own source files, the CasADi and numpy
versions, the geometry (with its gas variant), the RK4 intervals and whether the launch runs on the
isentrope series. An entry is a directory ``<key>/`` of the compiled cache holding
``functions.casadi`` and ``entry.json`` (the key inputs, the compiled library's key, size and
SHA-256 of the serialised file). Verified before use like a compiled entry: the metadata's key
inputs must be this process's and the file's size and SHA-256 its metadata's; anything else gives
one :class:`~tpk_opt.compiled.cache.CacheWarning` and the functions are built (the numbers are
the same either way: tests).
"""
import functools
import hashlib
import json
import os
import shutil
import tempfile
from pathlib import Path

import casadi as ca
import numpy as np

from tpk_opt.compiled.cache import MADE_BY, METADATA, SERIALISED, _sha256, _warn, directory, mark_build

#: The serialised functions of an entry.
FUNCTIONS = SERIALISED


@functools.lru_cache(maxsize=1)
def source_hash():
    """SHA-256 of tpk_opt's own files (the sources and the embedded data: their paths and bytes,
    sorted by path; Python's bytecode caches left out)."""
    root = Path(__file__).resolve().parents[1]
    h = hashlib.sha256()
    for path in sorted(p for p in root.rglob("*") if p.is_file() and "__pycache__" not in p.parts
                       and p.suffix not in (".pyc", ".pyo")):
        h.update(str(path.relative_to(root)).encode() + b"\0")
        h.update(path.read_bytes())
    return h.hexdigest()


def key_inputs(geometry, n_intervals, series):
    """What the key hashes (JSON-ready dict)."""
    return {"kind": "serialised-functions", "source": source_hash(), "casadi": ca.__version__,
            "numpy": np.__version__, "geometry": geometry.to_dict(), "n_intervals": int(n_intervals),
            "series": bool(series)}


def key(inputs):
    """The entry's key (24 hex digits)."""
    return hashlib.sha256(json.dumps(inputs, sort_keys=True).encode()).hexdigest()[:24]


def load(geometry, n_intervals, series):
    """``(functions, extra)`` of a verified entry (``extra``: what :func:`save` was given), else
    ``None`` (never raises for a cache problem: a corrupt or foreign entry gives one warning)."""
    root = directory()
    if root is None:
        return None
    inputs = key_inputs(geometry, n_intervals, series)
    entry = root / key(inputs)
    try:
        if not (entry / FUNCTIONS).is_file():
            return None
        meta = json.loads((entry / METADATA).read_text())
        if meta.get("inputs") != inputs:
            _warn(f"serialised functions {entry} were stored by another tpk_opt, CasADi or numpy")
            return None
        path = entry / FUNCTIONS
        if path.stat().st_size != meta["size"] or _sha256(path) != meta["sha256"]:
            _warn(f"serialised functions {entry} are corrupt (size or SHA-256 differs from their metadata; "
                  "`tpk-opt cache build` rebuilds them)")
            return None
        reader = ca.FileDeserializer(str(path))
        functions = [reader.unpack() for _ in range(meta["count"])]
        if [f.name() for f in functions] != meta["names"] or not isinstance(meta["extra"], dict):
            raise ValueError("the stored functions are not the ones its metadata names")
        return functions, meta["extra"]
    except (OSError, ValueError, KeyError, TypeError, RuntimeError) as exc:
        _warn(f"serialised functions {entry} cannot be used ({str(exc).splitlines()[0] if str(exc) else exc!r})")
        return None


def save(geometry, n_intervals, series, functions, extra):
    """Store ``functions`` (a list of casadi.Function) and ``extra`` (JSON-ready) for this key;
    returns the entry directory. OSError passes to the caller (``cache build`` reports it)."""
    root = directory()
    inputs = key_inputs(geometry, n_intervals, series)
    entry = root / key(inputs)
    root.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(dir=root, prefix=f".{entry.name}."))
    try:
        mark_build(tmp, entry.name)
        path = tmp / FUNCTIONS
        s = ca.FileSerializer(str(path))
        for f in functions:
            s.pack(f)
        del s  # flushes and closes the file
        meta = {"made_by": MADE_BY, "inputs": inputs, "extra": extra, "count": len(functions),
                "names": [f.name() for f in functions], "size": path.stat().st_size, "sha256": _sha256(path),
                "geometry": geometry.to_dict()}
        (tmp / METADATA).write_text(json.dumps(meta, indent=2) + "\n")
        (tmp / "building.json").unlink()
        os.chmod(tmp, 0o755)
        if entry.exists():
            shutil.rmtree(entry)
        os.replace(tmp, entry)
        tmp = None
        return entry
    finally:
        if tmp is not None:
            shutil.rmtree(tmp, ignore_errors=True)
