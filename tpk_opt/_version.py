"""The package version: one source, the installed distribution's metadata (pyproject.toml)."""
from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("tpk_opt")
except PackageNotFoundError:  # a source tree that was never installed
    __version__ = "0+unknown"
