"""The layering of humocap, read from the source with ``ast``: what may import what.

The rules (docs/architecture.md explains them):

* No module imports a private name (``_x``) of another module.  Private *modules*
  (``humocap._quat``, ``humocap._validation``, ``humocap._worker``) may be imported, for
  their public names.
* The math layer (rotations, interpolation, skeleton, motion, camera, fit, io, and the
  private kernels) never imports the media or UI layers (video, overlay, flow, render,
  view3d, widgets), not even inside a function.
* Each heavy dependency has one home: OpenCV only in the media layer (video, overlay, flow),
  PyAV only in video, PyVista/VTK only in render (and its render thread), trame and
  anywidget only in view3d and widgets, ipywidgets only in widgets, matplotlib only in plots.
* Module-level imports between humocap's modules form no cycle.  A lazy import that goes
  back up a layer is allowed only where listed below, with its reason.
"""

from __future__ import annotations

import ast
from collections import defaultdict
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "humocap"

MATH = ("humocap.rotations", "humocap.interpolation", "humocap.skeleton", "humocap.motion",
        "humocap.camera", "humocap.placement", "humocap.fit", "humocap.io", "humocap._quat",
        "humocap._validation", "humocap.errors", "humocap.body_terms", "humocap.sizing", "humocap.targets",
        "humocap.metrics")
MEDIA_AND_UI = ("humocap.video", "humocap.overlay", "humocap.flow", "humocap.render",
                "humocap.view3d", "humocap.widgets", "humocap._worker", "humocap.plots")

HOMES = {
    "cv2": ("humocap.video", "humocap.overlay", "humocap.flow", "humocap.calibration"),
    "orjson": ("humocap.io._keyread",),
    "av": ("humocap.video",),
    "pyvista": ("humocap.render", "humocap._worker"),
    "vtkmodules": ("humocap.render", "humocap._worker", "humocap.view3d"),
    "trame": ("humocap.view3d",),
    "trame_vtk": ("humocap.view3d",),
    "trame_pyvista": ("humocap.view3d",),
    "trame_server": ("humocap.view3d",),
    "anywidget": ("humocap.view3d", "humocap.widgets"),
    "traitlets": ("humocap.view3d", "humocap.widgets"),
    "ipywidgets": ("humocap.widgets",),
    "matplotlib": ("humocap.plots",),
    "ai_edge_litert": ("humocap.detect",),
    "dask": ("humocap.batch",),
    "distributed": ("humocap.batch",),
    "tqdm": ("humocap.batch",),
}

#: (importing module, imported module): lazy imports allowed to point back up a layer.
LAZY_UPWARD = {
    # KeyframeSet.save / KeyframeSet.load are conveniences over the file format's home
    ("humocap.motion", "humocap.io.keyframes"),
    # export_overlay's mesh view draws with the PyVista scene, loaded only when asked for, so
    # the stick-figure export (and `humocap render`) needs no PyVista
    ("humocap.overlay", "humocap.render"),
    # deprecated aliases humocap.render.View3D / interactive_view, for one release
    ("humocap.render", "humocap.view3d"),
    # humocap.camera.Placement / place_at_pixel / place_on_floor / move_to_depth, moved to
    # humocap.placement (which imports camera), kept at their old path for one release
    ("humocap.camera", "humocap.placement"),
}


def module_name(path: Path) -> str:
    rel = path.relative_to(PACKAGE.parent).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def modules() -> dict[str, Path]:
    return {module_name(p): p for p in sorted(PACKAGE.rglob("*.py"))}


def is_package(name: str) -> bool:
    return (PACKAGE.parent / Path(*name.split(".")) / "__init__.py").exists()


def imports(name: str, path: Path):
    """(imported module, imported names or None, line, module level?) of each import."""
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    package = name if is_package(name) else name.rpartition(".")[0]
    top = {id(node) for node in tree.body}
    for node in ast.walk(tree):
        level = id(node) in top
        if isinstance(node, ast.Import):
            for alias in node.names:
                yield alias.name, None, node.lineno, level
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[:len(base) - (node.level - 1)]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            yield target, [a.name for a in node.names], node.lineno, level


def within(module: str, homes: tuple[str, ...]) -> bool:
    return any(module == h or module.startswith(h + ".") for h in homes)


ALL = modules()


def test_the_package_is_where_the_test_looks():
    assert "humocap.rotations" in ALL and "humocap.motion" in ALL


@pytest.mark.parametrize("name", sorted(ALL))
def test_no_private_name_crosses_a_module(name):
    bad = []
    for target, names, line, _ in imports(name, ALL[name]):
        if not target.startswith("humocap") or names is None or target == name:
            continue
        for n in names:
            private = n.startswith("_") and not n.startswith("__")
            if private and f"{target}.{n}" not in ALL:       # a private module may be imported
                bad.append(f"line {line}: from {target} import {n}")
    assert not bad, f"{name} imports private names of other modules: " + "; ".join(bad)


@pytest.mark.parametrize("name", sorted(n for n in ALL if within(n, MATH)))
def test_the_math_layer_imports_no_media_or_ui(name):
    bad = [f"line {line}: {target}" for target, names, line, _ in imports(name, ALL[name])
           for t in [target] + [f"{target}.{n}" for n in (names or [])]
           if within(t, MEDIA_AND_UI) and t in ALL]
    assert not bad, f"{name} (math) imports media/UI modules: " + "; ".join(sorted(set(bad)))


@pytest.mark.parametrize("dependency", sorted(HOMES))
def test_each_heavy_dependency_has_one_home(dependency):
    users = {name for name, path in ALL.items() for target, _, _, _ in imports(name, path)
             if target == dependency or target.startswith(dependency + ".")}
    strays = sorted(u for u in users if not within(u, HOMES[dependency]))
    assert not strays, f"{dependency} is imported outside its home {HOMES[dependency]}: {strays}"


def internal_edges(module_level_only: bool):
    """name -> the humocap modules it imports (``from pkg import module`` is an edge to the
    module alone)."""
    edges = defaultdict(set)
    for name, path in ALL.items():
        for target, names, _, level in imports(name, path):
            if module_level_only and not level:
                continue
            subs = [f"{target}.{n}" for n in (names or []) if f"{target}.{n}" in ALL]
            rest = names is None or len(subs) < len(names)
            for t in subs + ([target] if rest else []):
                if t in ALL and t != name:
                    edges[name].add(t)
    return edges


def test_module_level_imports_form_no_cycle():
    edges = internal_edges(module_level_only=True)
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(n):
        state[n] = 1
        stack.append(n)
        for m in sorted(edges[n]):
            if state.get(m) == 1:
                cycle = stack[stack.index(m):] + [m]
                pytest.fail("import cycle: " + " -> ".join(cycle))
            if m not in state:
                visit(m)
        stack.pop()
        state[n] = 2

    for n in sorted(ALL):
        if n not in state:
            visit(n)


def test_lazy_imports_go_back_up_only_where_listed():
    # every import edge, lazy ones included, that would close a cycle with the module-level graph
    edges = internal_edges(module_level_only=True)

    def reaches(a, b, seen=None):
        seen = seen or set()
        if a == b:
            return True
        seen.add(a)
        return any(reaches(c, b, seen) for c in edges[a] if c not in seen)

    upward = set()
    for a, targets in internal_edges(module_level_only=False).items():
        for b in targets:
            if b not in edges[a] and b != a and reaches(b, a):
                upward.add((a, b))
    unlisted = sorted(upward - LAZY_UPWARD)
    assert not unlisted, f"lazy imports that close a cycle: {unlisted} (list them with a reason, or fix)"
