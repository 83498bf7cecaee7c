"""Sphinx configuration of the docs: ``python -m sphinx -W --keep-going -b html docs docs/_build/html``.

Sphinx rather than MkDocs: the docstrings are numpydoc (units in the Parameters sections), which numpydoc
renders as the reference's tables, autodoc imports every public name through tpk_opt's lazy ``__getattr__``
like a user does, and myst-parser keeps the existing Markdown pages as they are. The configuration keys,
the command line and the notebook are generated from the code by ``docs/_ext/tpk_docs.py`` at each build.
"""
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent / "_ext"))

from tpk_opt._version import __version__  # noqa: E402

project = "tpk_opt"
author = "The tpk_opt developers"
copyright = "The tpk_opt developers, MIT licence"
release = __version__
version = __version__

extensions = ["myst_parser", "sphinx.ext.autodoc", "numpydoc", "sphinx.ext.mathjax", "tpk_docs"]
source_suffix = {".md": "markdown", ".rst": "restructuredtext"}
root_doc = "index"
exclude_patterns = ["_build", "_generated/configuration_keys.md", "_generated/cli_reference.md"]
myst_heading_anchors = 4
myst_enable_extensions = ["colon_fence"]

autodoc_default_options = {"members": True, "member-order": "bysource"}
autodoc_typehints = "none"
autodoc_inherit_docstrings = False
numpydoc_show_class_members = False
numpydoc_class_members_toctree = False
numpydoc_xref_param_type = False
numpydoc_validation_checks = set()

html_theme = "furo"
html_title = f"tpk_opt {__version__}"
html_static_path = []
