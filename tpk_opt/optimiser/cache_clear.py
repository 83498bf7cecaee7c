"""Clearing the compiled cache (``tpk-opt cache clear``): what in its directory is its own.

Only what :mod:`tpk_opt.optimiser.cache` itself writes is removed: an entry, a killed build's
temporary directory, a stale lock. Anything else in the location (a user's files, a symlink, a
running build) is left where it is and reported.
"""
import json
import re

from tpk_opt.optimiser.cache import LIBRARY, METADATA, SERIALISED, directory, lock_is_stale

#: What an entry directory may hold (``functions.c`` only while it is being built; the serialised
#: functions' entries hold ``functions.casadi``).
ENTRY_FILES = frozenset((LIBRARY, METADATA, "functions.c", SERIALISED))
_KEY = re.compile(r"^[0-9a-f]{24}$")
_BUILD_DIR = re.compile(r"^\.([0-9a-f]{24})\.[A-Za-z0-9_]+$")
_LOCK = re.compile(r"^([0-9a-f]{24})\.lock$")


def _own_files(directory):
    """True if ``directory`` (not a symlink) holds only regular files an entry holds, none a symlink."""
    try:
        return all(c.name in ENTRY_FILES and not c.is_symlink() and c.is_file() for c in directory.iterdir())
    except OSError:
        return False


def _own_metadata(entry):
    """False if the entry's metadata is someone else's JSON (a missing or unreadable one is a broken
    entry of ours: its layout says so)."""
    try:
        meta = json.loads((entry / METADATA).read_text())
    except (OSError, ValueError):
        return True
    return isinstance(meta, dict) and "inputs" in meta and "sha256" in meta


def _kind(item):
    """``"entry"``, ``"build"`` (a build's temporary directory), ``"lock"`` or ``None`` (not ours)."""
    if item.is_symlink():  # never followed: what a link points to is not the cache's
        return None
    if item.is_dir():
        if _KEY.match(item.name) and _own_files(item) and _own_metadata(item):
            return "entry"
        if _BUILD_DIR.match(item.name) and _own_files(item):
            return "build"
        return None
    if item.is_file() and _LOCK.match(item.name):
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
