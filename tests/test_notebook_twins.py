"""Every notebook has a jupytext percent twin, notebooks/py/NAME.py, with the same cells.

The twins make a notebook's changes review as plain-text diffs (02 and 03 are committed with
their outputs).  scripts/sync_notebooks.py writes them; this test fails when a notebook was
changed without running it.
"""

from __future__ import annotations

import importlib.util
import re
import shutil
from pathlib import Path

import nbformat
import pytest

ROOT = Path(__file__).resolve().parents[1]
_spec = importlib.util.spec_from_file_location("sync_notebooks", ROOT / "scripts" / "sync_notebooks.py")
sync = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(sync)

NOTEBOOKS = sorted((ROOT / "notebooks").glob("*.ipynb"))
FIX = "run: python scripts/sync_notebooks.py"


def test_every_notebook_has_a_twin_and_every_twin_a_notebook():
    assert NOTEBOOKS
    twins = {p.name for p in (ROOT / "notebooks" / "py").glob("*.py")}
    assert twins == {p.stem + ".py" for p in NOTEBOOKS}, FIX


@pytest.mark.parametrize("notebook", NOTEBOOKS, ids=lambda p: p.stem)
def test_twin_has_the_notebooks_cells(notebook):
    twin = ROOT / "notebooks" / "py" / (notebook.stem + ".py")
    assert twin.is_file(), f"{twin.name} is missing; {FIX}"
    nb = nbformat.read(notebook, as_version=4)
    want = [(c.cell_type, c.source) for c in nb.cells]
    got = [(c.cell_type, c.source) for c in sync.read_twin(twin).cells]     # jupytext's reader
    for i, (g, w) in enumerate(zip(got, want)):
        assert g == w, f"{twin.name}: cell {i} differs from {notebook.name}'s; {FIX}"
    assert len(got) == len(want), f"{twin.name}: {len(got)} cells, {notebook.name}: {len(want)}; {FIX}"
    text = twin.read_text(encoding="utf-8")
    assert text == sync.twin_text(nb), f"{twin.name}: same cells, other layout; {FIX}"


@pytest.mark.parametrize("notebook", NOTEBOOKS, ids=lambda p: p.stem)
def test_twin_is_plain_percent_python(notebook):
    """Read without jupytext: one ``# %%`` marker per cell, code verbatim, markdown commented."""
    nb = nbformat.read(notebook, as_version=4)
    text = (ROOT / "notebooks" / "py" / (notebook.stem + ".py")).read_text(encoding="utf-8")
    compile(text, notebook.stem + ".py", "exec")                 # valid Python: a linter can read it
    assert "jupytext_version:" not in text                        # a new jupytext does not rewrite it
    body = text.split("# ---\n", 2)[2]                            # after the YAML header
    chunks = re.split(r"^# %%(?: \[markdown\])?\n", body, flags=re.M)[1:]
    assert len(chunks) == len(nb.cells)
    for chunk, cell in zip(chunks, nb.cells):
        if cell.cell_type == "code":
            assert chunk.strip("\n") == cell.source.strip("\n")
        else:
            assert chunk.strip("\n") == "\n".join(f"# {line}".rstrip() for line in cell.source.split("\n"))


@pytest.fixture
def scratch(tmp_path, monkeypatch):
    """The script pointed at a copy of notebook 02 (committed with outputs) and its twin."""
    (tmp_path / "notebooks" / "py").mkdir(parents=True)
    name = "02_interpolation_methods"
    shutil.copy(ROOT / "notebooks" / f"{name}.ipynb", tmp_path / "notebooks")
    shutil.copy(ROOT / "notebooks" / "py" / f"{name}.py", tmp_path / "notebooks" / "py")
    monkeypatch.setattr(sync, "ROOT", tmp_path)
    monkeypatch.setattr(sync, "NOTEBOOKS", tmp_path / "notebooks")
    monkeypatch.setattr(sync, "TWINS", tmp_path / "notebooks" / "py")
    return tmp_path / "notebooks" / f"{name}.ipynb", tmp_path / "notebooks" / "py" / f"{name}.py"


def test_check_reports_a_stale_twin_and_writing_fixes_it(scratch, capsys):
    notebook, twin = scratch
    assert sync.main(["--check"]) == 0
    nb = nbformat.read(notebook, as_version=4)
    nb.cells[1].source += "\nprint('one more line')"
    nbformat.write(nb, notebook)
    assert sync.main(["--check"]) == 1
    assert "02_interpolation_methods.py: its cells differ" in capsys.readouterr().out
    assert sync.main([]) == 0
    assert "print('one more line')" in twin.read_text(encoding="utf-8")
    assert sync.main(["--check"]) == 0
    (twin.parent / "99_gone.py").write_text("# %%\n", encoding="utf-8")
    assert sync.main(["--check"]) == 1
    assert "99_gone.py: no notebook 99_gone.ipynb" in capsys.readouterr().out


def test_from_twins_updates_the_edited_cell_and_keeps_the_other_outputs(scratch, capsys):
    notebook, twin = scratch
    old = nbformat.read(notebook, as_version=4)
    edited = next(i for i, c in enumerate(old.cells) if "print(\"methods:\"" in c.source)
    twin.write_text(twin.read_text(encoding="utf-8").replace(
        'print("methods:", ", ".join(METHODS))', 'print("the methods:", ", ".join(METHODS))'), encoding="utf-8")
    assert sync.main(["--from-twins"]) == 0
    assert f"cells {edited} changed; run them again" in capsys.readouterr().out
    new = nbformat.read(notebook, as_version=4)
    assert new.metadata == old.metadata                       # widget state and kernel kept
    assert 'print("the methods:"' in new.cells[edited].source
    assert new.cells[edited].outputs == []                    # they described the old source
    for i, (a, b) in enumerate(zip(old.cells, new.cells)):
        if i != edited:
            assert a == b, i                                  # source, outputs, id and metadata
    assert len(new.cells) == len(old.cells)
    assert sync.main(["--check"]) == 0
