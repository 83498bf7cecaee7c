"""Optional on-disk cache of compiled CasADi functions: explicit, content-keyed, never fatal.

What it speeds up: the table's batch functions (RK4 shooting, its Newton
Jacobian, the exit; :mod:`tpk_opt.designpath.shooting`) run 2-4x faster as C code than in
CasADi's virtual machine. Compiling is a deliberate act: :func:`build`
(``tpk-opt cache build``) generates C code and compiles it synchronously with
the machine's C compiler; nothing in tpk_opt ever starts a process otherwise.
Later runs find the library by its key and load it (``casadi.external``); the
numbers are identical either way.

Key: SHA-256 of the serialised CasADi functions themselves (so any change of a
constant or formula baked into them changes it), the CasADi version, the
compiler (resolved path, size and modification time of its binary), the flags
and the machine architecture. Each entry is a directory ``<key>/`` holding
``functions.so`` and ``entry.json`` (the key inputs, the compiler's version
line, the geometry, the library's size and SHA-256).

Verified before use: a library is loaded only if its size and SHA-256 match
its metadata and the metadata's key inputs match this machine; anything else
(a corrupt or truncated file, an unreadable location, a cache path that is a
file, a failed load) gives one :class:`CacheWarning` and the virtual machine.
Writes are atomic (a temporary directory renamed into place) under a lock that
is released on every path; a lock older than :data:`STALE_LOCK_S` or whose
process is gone is taken over.

``tpk-opt cache build`` also stores, under a key that needs nothing built (tpk_opt's source,
CasADi, numpy, the geometry), the library's key and the small functions that are never compiled
(:mod:`tpk_opt.compiled.function_store`): a fresh process then finds the library without building
and serialising the functions (:func:`load_key`).

Location: ``$TPK_OPT_CACHE`` (``off`` disables the cache), else
``$XDG_CACHE_HOME/tpk_opt``, else ``$HOME/.cache/tpk_opt``.
"""
import hashlib
import json
import os
import platform
import shutil
import sys
import tempfile
import time
import warnings
from pathlib import Path

import casadi as ca

from tpk_opt.core.errors import TpkError

#: Compile time per megabyte of generated C [s], measured with gcc -O1 on a 2-core machine: the
#: default grid's 2.6 MB took 26-29 s, the fine grid's 5.9 MB 60-80 s (the rate grows with the size).
COMPILE_S_PER_MB = 11.0
#: Compiler flags of every library (part of the key).
FLAGS = ("-O1", "-shared", "-fPIC")
LIBRARY = "functions.so"
#: The file of an entry of serialised functions (:mod:`tpk_opt.compiled.function_store`).
SERIALISED = "functions.casadi"
METADATA = "entry.json"
#: What the cache writes into everything it makes (an entry's metadata, a build's temporary directory, a
#: build lock): ``cache clear`` removes, and ``cache info`` lists, only what says so.
MADE_BY = "tpk_opt compiled cache"
#: The file a build's temporary directory holds from its start (``{"made_by", "key", "pid"}``).
BUILDING = "building.json"
#: A build lock older than this [s] is stale (its builder was killed).
STALE_LOCK_S = 300.0
_OFF = ("off", "0", "no", "false")


class CacheWarning(UserWarning):
    """The compiled cache cannot be used; tpk_opt runs in CasADi's virtual machine."""


class CacheError(TpkError, RuntimeError):
    """``build`` could not compile or write an entry (the message says why)."""


def directory():
    """The cache directory, or ``None`` when disabled or no location is known.

    Returns
    -------
    pathlib.Path or None
        ``$TPK_OPT_CACHE``; ``None`` for ``off``; else ``$XDG_CACHE_HOME/tpk_opt``
        or ``$HOME/.cache/tpk_opt`` (``None`` when neither is set).
    """
    value = os.environ.get("TPK_OPT_CACHE", "").strip()
    if value.lower() in _OFF:
        return None
    if value:
        return Path(value)
    for var, sub in (("XDG_CACHE_HOME", "tpk_opt"), ("HOME", ".cache/tpk_opt")):
        base = os.environ.get(var, "").strip()
        if base and os.path.isabs(base):
            return Path(base) / sub
    return None


def compiler():
    """Path of the C compiler (``$CC``, else ``cc`` or ``gcc``), or ``None``."""
    return shutil.which(os.environ.get("CC", "cc")) or shutil.which("gcc")


def _compiler_identity(path):
    real = os.path.realpath(path)
    st = os.stat(real)
    return {"path": real, "size": st.st_size, "mtime_ns": st.st_mtime_ns}


def key_inputs(functions):
    """What the key hashes, besides the functions (JSON-ready dict)."""
    cc = compiler()
    return {"casadi": ca.__version__, "machine": platform.machine(), "platform": sys.platform,
            "flags": list(FLAGS), "compiler": _compiler_identity(cc) if cc else None,
            "functions": [f.name() for f in functions]}


def key(functions, inputs=None):
    """The content key of a list of CasADi functions (24 hex digits)."""
    h = hashlib.sha256()
    h.update(json.dumps(inputs or key_inputs(functions), sort_keys=True).encode())
    for f in functions:
        h.update(f.serialize().encode())
    return h.hexdigest()[:24]


def _sha256(path):
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _warn(message):
    warnings.warn(message + "; using CasADi's virtual machine", CacheWarning, stacklevel=3)


def _usable_directory(root):
    """``root`` if it is a directory or can become one; else warn and return None."""
    probe = root
    while not probe.exists():
        if probe.parent == probe:
            break
        probe = probe.parent
    if probe.exists() and not probe.is_dir():
        _warn(f"compiled cache {root} is unusable ({probe} is a file)")
        return None
    return root


def _has_geometry(root, geometry):
    """True if some entry was built for ``geometry`` (cheap: reads the small metadata files)."""
    for entry in root.iterdir():
        if not entry.is_dir() or entry.name.startswith("."):
            continue
        try:
            if json.loads((entry / METADATA).read_text()).get("geometry") == geometry:
                return True
        except (OSError, ValueError, AttributeError):
            return True  # missing or unreadable metadata: let the full lookup report it
    return False


def load(functions, geometry=None):
    """The compiled versions of ``functions`` if a verified entry exists, else ``None``.

    Never raises for a cache problem: a corrupt, foreign or unloadable entry, or
    an unusable location, gives one :class:`CacheWarning` and ``None``. With
    ``geometry`` (as recorded by :func:`build`), the functions are serialised
    for the key only when some entry was built for that geometry; ``functions``
    may then be a callable returning them, called only then.

    Returns
    -------
    list of casadi.Function or None
        In the order of ``functions``.
    """
    root = directory()
    if root is None or compiler() is None or _usable_directory(root) is None:
        return None
    try:
        if not root.is_dir() or not any(root.iterdir()):
            return None
        if geometry is not None and not _has_geometry(root, geometry):
            return None
    except OSError as exc:
        _warn(f"compiled cache {root} is unreadable ({exc.strerror})")
        return None
    if callable(functions):
        functions = functions()
    inputs = key_inputs(functions)
    return _load_entry(root / key(functions, inputs), inputs, [f.name() for f in functions])


def load_key(names, entry_key):
    """The compiled functions ``names`` of the entry ``entry_key`` (a key :func:`key` gave when the
    functions were stored, :mod:`tpk_opt.compiled.function_store`), verified as :func:`load` does,
    else ``None``: the functions need not be built or serialised."""
    root = directory()
    if root is None or compiler() is None or not entry_key or _usable_directory(root) is None:
        return None
    inputs = {**key_inputs([]), "functions": list(names)}
    return _load_entry(root / entry_key, inputs, names)


def _load_entry(entry, inputs, names):
    if not entry.exists():
        return None
    lib = entry / LIBRARY
    try:
        meta = json.loads((entry / METADATA).read_text())
        if meta.get("inputs") != inputs:
            _warn(f"compiled cache entry {entry} was built for another machine or compiler")
            return None
        if lib.stat().st_size != meta["size"] or _sha256(lib) != meta["sha256"]:
            _warn(f"compiled cache entry {entry} is corrupt (size or SHA-256 differs from its metadata; "
                  "`tpk-opt cache build` rebuilds it)")
            return None
        return [ca.external(name, str(lib)) for name in names]
    except (OSError, ValueError, KeyError, TypeError, RuntimeError) as exc:
        _warn(f"compiled cache entry {entry} cannot be used ({str(exc).splitlines()[0] if str(exc) else exc!r})")
        return None


def lock_text():
    """The content of a build lock: the builder's pid, its start time and :data:`MADE_BY`."""
    return f"{os.getpid()} {time.time()} {MADE_BY}\n"


def mark_build(directory, key_name):
    """Write the :data:`BUILDING` file of a build's temporary directory."""
    (directory / BUILDING).write_text(json.dumps({"made_by": MADE_BY, "key": key_name, "pid": os.getpid()}) + "\n")


def lock_is_stale(lock):
    try:
        pid, started = (float(v) for v in lock.read_text().split()[:2])
    except (OSError, ValueError):
        return True
    if time.time() - started > STALE_LOCK_S:
        return True
    try:
        os.kill(int(pid), 0)
    except ProcessLookupError:
        return True
    except PermissionError:
        return False
    return False


def _acquire(lock):
    for _ in range(2):
        try:
            fd = os.open(lock, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
        except FileExistsError:
            if not lock_is_stale(lock):
                raise CacheError(f"{lock}: another build is running (remove the lock if it is not)") from None
            warnings.warn(f"taking over the stale build lock {lock}", CacheWarning, stacklevel=3)
            lock.unlink(missing_ok=True)
            continue
        with os.fdopen(fd, "w") as fh:
            fh.write(lock_text())
        return
    raise CacheError(f"{lock}: cannot take the build lock")


def build(functions, geometry=None, progress=None):
    """Generate C code for ``functions``, compile it, and store it in the cache (synchronously).

    Parameters
    ----------
    functions : list of casadi.Function
    geometry : dict, optional
        Description recorded in the entry's metadata (``cache info`` shows it).
    progress : callable, optional
        Called with a line of text per stage.

    Returns
    -------
    pathlib.Path
        The entry directory.

    Raises
    ------
    CacheError
        Cache disabled, no location, no compiler, unwritable location, compile failure.
    """
    import subprocess

    say = progress or (lambda line: None)
    root = directory()
    if root is None:
        raise CacheError("the compiled cache is disabled (TPK_OPT_CACHE=off) or has no location "
                         "(set TPK_OPT_CACHE or HOME)")
    cc = compiler()
    if cc is None:
        raise CacheError("no C compiler found (set CC, or install cc/gcc)")
    inputs = key_inputs(functions)
    entry = root / key(functions, inputs)
    try:
        root.mkdir(parents=True, exist_ok=True)
        lock = root / (entry.name + ".lock")
        _acquire(lock)
    except OSError as exc:
        raise CacheError(f"cannot write the compiled cache {root} ({exc.strerror or exc})") from None
    tmp = None
    try:
        tmp = Path(tempfile.mkdtemp(dir=root, prefix=f".{entry.name}."))
        mark_build(tmp, entry.name)
        say(f"cache: generating C code for {', '.join(f.name() for f in functions)}")
        gen = ca.CodeGenerator("functions.c")
        for f in functions:
            gen.add(f)
        gen.generate(str(tmp) + os.sep)
        megabytes = (tmp / "functions.c").stat().st_size / 1e6
        say(f"cache: compiling {megabytes:.1f} MB of C with {cc} {' '.join(FLAGS)} (about "
            f"{COMPILE_S_PER_MB * megabytes:.0f} s on a machine like the one this estimate was measured on)")
        done = subprocess.run([cc, *FLAGS, str(tmp / "functions.c"), "-o", str(tmp / LIBRARY), "-lm"],
                              capture_output=True, text=True, check=False)
        if done.returncode != 0:
            raise CacheError(f"{cc} failed: {(done.stderr.strip().splitlines() or ['no message'])[-1]}")
        version = subprocess.run([cc, "--version"], capture_output=True, text=True, check=False).stdout
        lib = tmp / LIBRARY
        meta = {"made_by": MADE_BY, "inputs": inputs, "compiler_version": (version.splitlines() or [""])[0],
                "geometry": geometry, "size": lib.stat().st_size, "sha256": _sha256(lib),
                "created": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())}
        (tmp / METADATA).write_text(json.dumps(meta, indent=2) + "\n")
        (tmp / "functions.c").unlink()
        (tmp / BUILDING).unlink()
        os.chmod(tmp, 0o755)
        if entry.exists():
            shutil.rmtree(entry)
        os.replace(tmp, entry)
        tmp = None
        say(f"cache: wrote {entry}")
        return entry
    except OSError as exc:
        raise CacheError(f"cannot write the compiled cache {root} ({exc.strerror or exc})") from None
    finally:
        if tmp is not None:
            shutil.rmtree(tmp, ignore_errors=True)
        lock.unlink(missing_ok=True)
