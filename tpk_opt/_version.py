"""The package version: one source, the installed distribution's metadata (pyproject.toml).

Read on first use (``__version__`` is a lazy module attribute) and cheaply: the ``Version:`` line of
the first ``tpk_opt-*.dist-info/METADATA`` on ``sys.path`` (the distribution ``importlib.metadata``
would find first), falling back to ``importlib.metadata`` itself (about 40 ms to import) for any
other layout.
"""
import os
import sys

_DIST = "tpk_opt"


def _from_dist_info():
    """The version in the first ``tpk_opt-*.dist-info`` on ``sys.path``, or None."""
    for entry in sys.path:
        try:
            names = os.listdir(entry or ".")
        except OSError:
            continue
        for name in sorted(names):
            if name.split("-", 1)[0].lower().replace("-", "_") != _DIST or not name.endswith(".dist-info"):
                continue
            try:
                with open(os.path.join(entry or ".", name, "METADATA"), encoding="utf-8") as f:
                    for line in f:
                        if line.startswith("Version:"):
                            return line.split(":", 1)[1].strip()
                        if not line.strip():  # the end of the headers
                            break
            except OSError:
                pass
            return None
    return None


def _read_version():
    found = _from_dist_info()
    if found:
        return found
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version(_DIST)
    except PackageNotFoundError:  # a source tree that was never installed
        return "0+unknown"


def __getattr__(name: str) -> str:
    """``__version__``, read on first use and kept."""
    if name == "__version__":
        value = _read_version()
        globals()["__version__"] = value
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
