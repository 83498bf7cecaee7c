"""Execute the notebooks top to bottom and commit their outputs (the documentation renders them).

``python tools/execute_notebooks.py`` runs every ``notebooks/*.ipynb`` on a fresh kernel (nbclient) and
writes it back with its outputs (text and PNG figures), execution counts cleared of timing metadata so a
re-run changes only what the code prints or draws. ``tests/test_notebooks.py`` (slow) executes them again
and fails when the committed text outputs are stale; run this script after changing a notebook or
anything it prints.
"""
import os
import sys
from pathlib import Path

import nbformat
from nbclient import NotebookClient

ROOT = Path(__file__).resolve().parent.parent
NOTEBOOKS = sorted((ROOT / "notebooks").glob("*.ipynb"))


def execute(path):
    """The notebook at ``path`` executed on a fresh kernel (figures inline), without timing metadata."""
    nb = nbformat.read(path, as_version=4)
    saved = {key: os.environ.get(key) for key in ("MPLBACKEND", "TPK_OPT_CACHE")}
    os.environ["MPLBACKEND"] = "module://matplotlib_inline.backend_inline"  # the kernel inherits the environment
    os.environ.setdefault("TPK_OPT_CACHE", "off")
    try:
        NotebookClient(nb, timeout=600, kernel_name="python3",
                       resources={"metadata": {"path": str(path.parent)}}).execute()
    finally:
        for key, value in saved.items():
            if value is None:
                os.environ.pop(key, None)
            else:
                os.environ[key] = value
    for cell in nb.cells:
        cell.metadata.pop("execution", None)
    nb.metadata.pop("widgets", None)
    return nb


def main(paths=None):
    for path in [Path(p) for p in paths] if paths else NOTEBOOKS:
        nbformat.write(execute(path), path)
        print(f"executed {path.relative_to(ROOT) if path.is_absolute() else path}")


if __name__ == "__main__":
    main(sys.argv[1:])
