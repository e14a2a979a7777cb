#!/usr/bin/env python
"""Keep each notebook's jupytext percent twin, ``notebooks/py/NAME.py``, in step with it.

The notebooks (``notebooks/*.ipynb``) are the masters; 02 and 03 are committed with their
outputs, so that the lesson and the study read on a page without a kernel.  A twin holds
only the cells' sources, as plain Python (``# %%`` starts a code cell, ``# %% [markdown]``
a markdown cell whose lines are comments), so a change to a notebook reviews as a diff of
plain text.  The twins are jupytext's ``py:percent`` format without jupytext's version in
the header, so any jupytext can read them and a new jupytext does not rewrite them all.

Usage (from the repository)::

    python scripts/sync_notebooks.py               # write every twin from its notebook
    python scripts/sync_notebooks.py --check       # write nothing; exit 1 if a twin is missing,
                                                   # out of step, or has no notebook
    python scripts/sync_notebooks.py --from-twins  # after editing twins: put their cells into
                                                   # the notebooks (outputs of unchanged cells
                                                   # are kept; re-run the changed ones)
    python scripts/sync_notebooks.py notebooks/02_interpolation_methods.ipynb   # only these

``tests/test_notebook_twins.py`` checks that every twin matches its notebook.  Needs
``jupytext`` (in the ``test`` extra).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import nbformat

from humocap.io.files import atomic_write_text

try:
    import jupytext
    from jupytext.combine import combine_inputs_with_outputs
except ImportError as e:  # the test extra has it; without it, say so when it is needed
    jupytext = None
    MISSING = f"sync_notebooks needs jupytext ({e}): pip install -e '.[test]'"

ROOT = Path(__file__).resolve().parents[1]
NOTEBOOKS = ROOT / "notebooks"
TWINS = NOTEBOOKS / "py"

#: jupytext's percent format; the header keeps the kernel and the format, not jupytext's version
FORMAT = {"extension": ".py", "format_name": "percent",
          "notebook_metadata_filter": "kernelspec,-jupytext.text_representation.jupytext_version"}


def twin_path(notebook: Path) -> Path:
    """``notebooks/NAME.ipynb`` → ``notebooks/py/NAME.py``."""
    return TWINS / (Path(notebook).stem + ".py")


def notebook_path(twin: Path) -> Path:
    """``notebooks/py/NAME.py`` → ``notebooks/NAME.ipynb``."""
    return NOTEBOOKS / (Path(twin).stem + ".ipynb")


def _need_jupytext() -> None:
    if jupytext is None:
        raise ImportError(MISSING)


def twin_text(nb: nbformat.NotebookNode) -> str:
    """The twin of a notebook, as text."""
    _need_jupytext()
    return jupytext.writes(nb, fmt=FORMAT)


def cells(nb: nbformat.NotebookNode) -> list[tuple[str, str]]:
    """``(cell type, source)`` of every cell: what a twin must agree on with its notebook."""
    return [(c.cell_type, c.source) for c in nb.cells]


def read_twin(twin: Path) -> nbformat.NotebookNode:
    """A twin read back as a notebook (sources only)."""
    _need_jupytext()
    return jupytext.read(twin, fmt=FORMAT)


def problems(notebooks: list[Path]) -> list[str]:
    """What is wrong with the twins of ``notebooks`` (and orphaned twins): one line each."""
    out = []
    for notebook in notebooks:
        twin = twin_path(notebook)
        rel = twin.relative_to(ROOT)
        if not twin.is_file():
            out.append(f"{rel}: missing (the twin of {notebook.name})")
            continue
        nb = nbformat.read(notebook, as_version=4)
        if cells(read_twin(twin)) != cells(nb):
            out.append(f"{rel}: its cells differ from {notebook.name}'s")
        elif twin.read_text(encoding="utf-8") != twin_text(nb):
            out.append(f"{rel}: same cells as {notebook.name}, but not as this script writes them")
    for twin in sorted(TWINS.glob("*.py")):
        if not notebook_path(twin).is_file():
            out.append(f"{twin.relative_to(ROOT)}: no notebook {notebook_path(twin).name}")
    return out


def write_twins(notebooks: list[Path]) -> list[Path]:
    """Write the twin of each notebook where it is missing or differs; the twins written."""
    TWINS.mkdir(exist_ok=True)
    written = []
    for notebook in notebooks:
        twin = twin_path(notebook)
        text = twin_text(nbformat.read(notebook, as_version=4))
        if not twin.is_file() or twin.read_text(encoding="utf-8") != text:
            atomic_write_text(twin, text)
            written.append(twin)
    return written


def update_notebook(notebook: Path) -> list[int]:
    """Put the twin's cells into the notebook; the indices of the cells whose source changed.

    Cells that did not change keep their outputs; changed cells lose theirs (they describe
    the old source) and must be run again.  The notebook's own metadata is kept.
    """
    old = nbformat.read(notebook, as_version=4)
    _need_jupytext()
    new = combine_inputs_with_outputs(read_twin(twin_path(notebook)), old, fmt=FORMAT)
    new.metadata = old.metadata
    before = {(c.cell_type, c.source) for c in old.cells}
    changed = []
    for i, cell in enumerate(new.cells):
        if (cell.cell_type, cell.source) not in before:
            changed.append(i)
            if cell.cell_type == "code":
                cell.outputs, cell.execution_count = [], None
    if cells(new) != cells(old):
        atomic_write_text(notebook, nbformat.writes(new) + "\n")
    return changed


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("notebooks", nargs="*", type=Path, help="notebooks (default: notebooks/*.ipynb)")
    mode = parser.add_mutually_exclusive_group()
    mode.add_argument("--check", action="store_true", help="write nothing; exit 1 if a twin is out of step")
    mode.add_argument("--from-twins", action="store_true", help="update the notebooks from their edited twins")
    args = parser.parse_args(argv)
    if jupytext is None:
        print(MISSING, file=sys.stderr)
        return 2
    notebooks = [p.resolve() for p in args.notebooks] or sorted(NOTEBOOKS.glob("*.ipynb"))
    for p in notebooks:
        if p.suffix != ".ipynb" or p.parent != NOTEBOOKS or not p.is_file():
            parser.error(f"{p}: expected a notebook in {NOTEBOOKS.relative_to(ROOT)}/")
    if args.check:
        found = problems(notebooks)
        for line in found:
            print(line)
        if found:
            print("run: python scripts/sync_notebooks.py")
        return 1 if found else 0
    if args.from_twins:
        for notebook in notebooks:
            if not twin_path(notebook).is_file():
                parser.error(f"{twin_path(notebook).relative_to(ROOT)}: no twin to update {notebook.name} from")
            changed = update_notebook(notebook)
            if changed:
                print(f"{notebook.relative_to(ROOT)}: cells {', '.join(map(str, changed))} changed; run them again")
        return 0
    for twin in write_twins(notebooks):
        print(f"wrote {twin.relative_to(ROOT)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
