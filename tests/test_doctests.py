"""Every example in humocap's documentation runs and prints what it says (doctest).

Each module's ``>>>`` examples are collected with :mod:`doctest` and run in the module's
own namespace (plus ``np``), so an example that goes stale fails here.  An example marked
``+SKIP`` is counted: there must be none, but in the modules listed with a reason.
"""

from __future__ import annotations

import doctest
import importlib
from pathlib import Path

import numpy as np
import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "humocap"
MODULES = sorted(".".join(p.relative_to(PACKAGE.parent).with_suffix("").parts).removesuffix(".__init__")
                 for p in PACKAGE.rglob("*.py") if p.name != "__main__.py")

#: Modules whose examples are marked +SKIP, and why: they need what a doctest has not got.
#: Every other example runs.
SKIP_ALLOWED = {
    "humocap._worker": "a render thread with an off-screen OpenGL scene",
    "humocap.render": "an off-screen OpenGL scene and a video frame",
    "humocap.overlay": "a video file to draw on",
    "humocap.view3d": "a running JupyterLab and a browser",
    "humocap.widgets.picker": "a running JupyterLab",
    "humocap.flow": "a video file",
    "humocap.flow.measure": "a video file",
    "humocap.video.source": "a video file",
    "humocap.video.write": "frames from a video file",
}
FLAGS = doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE


def examples(name: str) -> list[doctest.DocTest]:
    module = importlib.import_module(name)
    tests = doctest.DocTestFinder(exclude_empty=True).find(module, name, globs={**vars(module), "np": np})
    return [t for t in tests if t.examples]


def test_there_are_examples_to_run():
    assert sum(len(t.examples) for name in MODULES for t in examples(name)) >= 60


@pytest.mark.parametrize("name", MODULES)
def test_module_examples(name, tmp_path, monkeypatch, shared_data):
    # examples run in a folder of their own, with a real motion-capture clip as "walk.bvh"
    (tmp_path / "walk.bvh").write_bytes((shared_data / "bvh" / "cmu_131_01_walk.bvh").read_bytes())
    (tmp_path / "LOA1_WalkAnimation.x3d").write_bytes((shared_data / "hanim" / "LOA1_WalkAnimation.x3d").read_bytes())
    monkeypatch.chdir(tmp_path)
    runner = doctest.DocTestRunner(optionflags=FLAGS)
    skipped = 0
    for test in examples(name):
        skipped += sum(1 for ex in test.examples if ex.options.get(doctest.SKIP))
        runner.run(test, out=lambda s: print(s, end=""))
    results = runner.summarize(verbose=False)
    assert results.failed == 0, f"{results.failed} of {results.attempted} examples in {name} failed (output above)"
    if name not in SKIP_ALLOWED:
        assert skipped == 0, f"{name}: {skipped} examples are marked +SKIP; make them runnable"
