"""What in the compiled cache's directory is its own (``tpk-opt cache info`` and ``cache clear``).

Only what :mod:`tpk_opt.compiled.cache` itself made, by its own mark (:data:`~tpk_opt.compiled.cache.MADE_BY`
in an entry's metadata, a build's :data:`~tpk_opt.compiled.cache.BUILDING` file, a lock's content), is
listed and removed: an entry, a killed build's temporary directory, a stale lock. Anything else in the
location (a user's files and directories, copies, symlinks, a running build) is left where it is and
reported.
"""
import hashlib
import json
import re

from tpk_opt.compiled.cache import (
    BUILDING,
    LIBRARY,
    MADE_BY,
    METADATA,
    SERIALISED,
    _sha256,
    compiler,
    directory,
    lock_is_stale,
)

#: The keys of a compiled entry's key inputs (:func:`~tpk_opt.compiled.cache.key_inputs`): the metadata
#: of entries made before :data:`MADE_BY` was written is recognised by them.
_COMPILED_INPUTS = frozenset(("casadi", "machine", "platform", "flags", "compiler", "functions"))

#: What an entry directory may hold (``functions.c`` only while it is being built; the serialised
#: functions' entries hold ``functions.casadi``).
ENTRY_FILES = frozenset((LIBRARY, METADATA, "functions.c", SERIALISED))
_KEY = re.compile(r"^[0-9a-f]{24}$")
_BUILD_DIR = re.compile(r"^\.([0-9a-f]{24})\.[A-Za-z0-9_]+$")
_LOCK = re.compile(r"^([0-9a-f]{24})\.lock$")


def _own_files(directory, allowed=ENTRY_FILES):
    """True if ``directory`` holds only regular files an entry (or a build) holds, none a symlink."""
    try:
        return all(c.name in allowed and not c.is_symlink() and c.is_file() for c in directory.iterdir())
    except OSError:
        return False


def manifest_kind(entry):
    """``"compiled"`` or ``"serialised"`` if ``entry`` is a directory (not a symlink) whose own metadata
    says the cache made it (:data:`MADE_BY`; an entry made before that was written: the metadata's full
    layout, and for serialised functions its key), else ``None``: a user's directory, a copy without
    metadata, someone else's JSON."""
    try:
        if entry.is_symlink() or not entry.is_dir():
            return None
        meta = json.loads((entry / METADATA).read_text())
    except (OSError, ValueError):
        return None
    if not isinstance(meta, dict) or not isinstance(inputs := meta.get("inputs"), dict):
        return None
    serialised = inputs.get("kind") == "serialised-functions"
    if meta.get("made_by") != MADE_BY:  # before the mark: the layout, and for serialised functions the key
        sha = meta.get("sha256")
        if not (isinstance(meta.get("size"), int) and isinstance(sha, str) and len(sha) == 64):
            return None
        if serialised and hashlib.sha256(json.dumps(inputs, sort_keys=True).encode()).hexdigest()[:24] != entry.name:
            return None
        if not serialised and set(inputs) != _COMPILED_INPUTS:
            return None
    return "serialised" if serialised else "compiled"


def is_own_lock(lock):
    """True if ``lock`` is a regular file whose content is a build lock's (:func:`lock_text`)."""
    try:
        if lock.is_symlink() or not lock.is_file():
            return False
        pid, started, *mark = lock.read_text().strip().split(maxsplit=2)
        int(pid), float(started)
    except (OSError, ValueError):
        return False
    return mark == [MADE_BY]


def is_own_build(directory, key_name):
    """True if ``directory`` is a build's temporary directory for the key ``key_name``: its
    :data:`BUILDING` file, written first, says so."""
    try:
        if directory.is_symlink() or not directory.is_dir():
            return False
        mark = json.loads((directory / BUILDING).read_text())
    except (OSError, ValueError):
        return False
    return isinstance(mark, dict) and mark.get("made_by") == MADE_BY and mark.get("key") == key_name


def _kind(item):
    """``"entry"``, ``"build"`` (a build's temporary directory), ``"lock"`` or ``None`` (not ours)."""
    build = _BUILD_DIR.match(item.name)
    if _KEY.match(item.name) and manifest_kind(item) and _own_files(item):
        return "entry"
    if build and is_own_build(item, build.group(1)) and _own_files(item, ENTRY_FILES | {BUILDING}):
        return "build"
    if _LOCK.match(item.name) and is_own_lock(item):
        return "lock"
    return None


def _remove(item, kind):
    if kind == "lock":
        item.unlink()
        return
    for child in item.iterdir():
        child.unlink()
    item.rmdir()


def clear():
    """Remove the cache's own entries, stale locks and leftovers of killed builds; nothing else.

    Recognised as the cache's own: a directory named by a 24-hex-digit key that holds only an
    entry's files (:data:`ENTRY_FILES`, regular files) and whose metadata, if readable, is an
    entry's (``inputs``, ``sha256``); a build's temporary directory ``.KEY.XXXXXXXX`` holding
    only those files; a lock ``KEY.lock``. Symlinks are never followed or removed, a running
    build's lock and temporary directory are kept, and anything else is left where it is.

    Returns
    -------
    dict
        ``{"removed": [names], "left": [names]}``: what was removed and what was left (not the
        cache's, or a running build's), both sorted.
    """
    root = directory()
    out = {"removed": [], "left": []}
    if root is None or not root.is_dir():
        return out
    items = sorted(root.iterdir())
    busy = {m.group(1) for m in map(_LOCK.match, (i.name for i in items))
            if m and not lock_is_stale(root / m.group(0))}
    for item in items:
        kind = _kind(item)
        build = _BUILD_DIR.match(item.name) or _LOCK.match(item.name)
        if kind is None or (kind != "entry" and build.group(1) in busy):
            out["left"].append(item.name)
            continue
        try:
            _remove(item, kind)
            out["removed"].append(item.name)
        except OSError:
            out["left"].append(item.name)
    return out


def info():
    """The cache's state: location, compiler, and every entry with its geometry and size (dict): the
    entries whose own metadata says the cache made them (:func:`manifest_kind`); a corrupt one is one
    whose file does not match its metadata."""
    root = directory()
    out = {"directory": None if root is None else str(root), "enabled": root is not None,
           "compiler": compiler(), "entries": []}
    if root is None or not root.is_dir():
        return out
    for entry in sorted(p for p in root.iterdir() if not p.name.startswith(".")):
        kind = manifest_kind(entry) if _KEY.match(entry.name) else None
        if kind is None:  # not the cache's: a user's file or directory, a symlink
            continue
        try:
            meta = json.loads((entry / METADATA).read_text())
            serialised = kind == "serialised"
            lib = entry / (SERIALISED if serialised else LIBRARY)
            valid = lib.is_file() and lib.stat().st_size == meta["size"] and _sha256(lib) == meta["sha256"]
            out["entries"].append({"key": entry.name, "kind": "serialised" if serialised else "compiled",
                                   "size_bytes": meta["size"], "valid": valid,
                                   "geometry": meta.get("geometry"), "created": meta.get("created"),
                                   "compiler_version": meta.get("compiler_version")})
        except (OSError, ValueError, KeyError, TypeError):
            out["entries"].append({"key": entry.name, "size_bytes": None, "valid": False, "geometry": None,
                                   "created": None, "compiler_version": None})
    return out
