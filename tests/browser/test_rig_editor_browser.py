"""The editor on two views of a rig, in a real JupyterLab in a real (headless, Debian) Chromium.

``rig_editor.ipynb`` makes ``RigEditor`` on cam01 and cam02 of the shared four-camera
Pose2Sim take (``../shared/data/video/pose2sim_single_person/``: 1080×1920 portrait videos
and their Qualisys calibration; ``clip`` is a link to it beside the notebook), each view
shown 270 px wide. The test, as a person would:

1. finds both views with a handle on every joint;
2. drags cam01's left wrist handle with the mouse (a few pointer moves, each answered by
   the kernel): the handle ends where it was dropped in cam01, and the left wrist moves in
   **cam02** too (one humanoid, fitted to the targets of every view);
3. drags cam02's right knee: cam01's right knee moves;
4. the key file (format version 3) holds each target in its own view, in that video's
   pixels, where it was dropped, and its pose projects there (computed here from the file
   with the file's own cameras);
5. reloads the page and runs the notebook again: both targets are back, each in its view.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

from humocap.camera import Camera
from humocap.skeleton import forward_kinematics

from .harness import open_notebook as open_nb
from .harness import output_area, reload_and_reopen, run_all_cells, wait_for_json

pytestmark = pytest.mark.browser

HERE = Path(__file__).resolve().parent
NOTEBOOK = HERE / "rig_editor.ipynb"
KEYS_FILE = "rig.humocap.json"
VIEWS = ("cam01", "cam02")
VIDEO_SIZE = (1080, 1920)
DISPLAY_SIZE = (270, 480)
STEPS = 4
WAIT_S = 60.0
#: A dropped handle ends within this of the drop point (display px: the fit meets one target
#: exactly; the rest is the browser's rounding).
DROP_PX = 1.5
#: The same point in the other view moves at least this far (display px) for the drag to count
#: as moving the model there.
MOVED_PX = 3.0


@pytest.fixture(scope="module")
def rig_lab(lab_for, shared_data):
    lab = lab_for(NOTEBOOK)
    link = lab.root_dir / "clip"
    if not link.exists():
        os.symlink(shared_data / "video" / "pose2sim_single_person", link)
    return lab


_HANDLES_JS = """(k) => {
  const root = document.querySelectorAll('.hc-root')[k];
  if (!root) return null;
  return Array.from(root.querySelectorAll('.hc-handle'), g => ({
    name: g.dataset.name, u: g.dataset.u === undefined ? null : +g.dataset.u,
    v: g.dataset.v === undefined ? null : +g.dataset.v,
    tu: g.dataset.tu === undefined ? null : +g.dataset.tu, tv: g.dataset.tv === undefined ? null : +g.dataset.tv}));
}"""

_CENTRE_JS = """([k, name]) => {
  const root = document.querySelectorAll('.hc-root')[k];
  const g = Array.from(root.querySelectorAll('.hc-handle')).find(h => h.dataset.name === name);
  const c = g.querySelector('circle').getBoundingClientRect();
  return {x: c.left + c.width / 2, y: c.top + c.height / 2};
}"""

_ANSWERED_JS = """(k) => { const s = document.querySelectorAll('.hc-root')[k].querySelector('.hc-svg');
  return s && +(s.dataset.seq || -1) >= +(s.dataset.sent || -1); }"""


def handles(page, k: int) -> dict:
    return {h["name"]: h for h in page.evaluate(_HANDLES_JS, k) or []}


def stage_box(page, k: int) -> dict:
    return output_area(page).locator(".hc-stage").nth(k).bounding_box()


def css_of(box: dict, uv) -> tuple[float, float]:
    u, v = uv
    return box["x"] + (u + 0.5) * box["width"] / DISPLAY_SIZE[0], box["y"] + (v + 0.5) * box["height"] / DISPLAY_SIZE[1]


def to_video(uv_display) -> np.ndarray:
    return (np.asarray(uv_display, float) + 0.5) * VIDEO_SIZE[0] / DISPLAY_SIZE[0] - 0.5


def drag(page, k: int, name: str, by_display) -> np.ndarray:
    """Drag view ``k``'s handle of ``name`` by ``by_display`` (display px) in STEPS moves, each
    answered by the kernel; returns the drop point (display px)."""
    start_uv = np.array([handles(page, k)[name]["u"], handles(page, k)[name]["v"]])
    drop = start_uv + np.asarray(by_display, float)
    output_area(page).locator(".hc-stage").nth(k).scroll_into_view_if_needed()
    box = stage_box(page, k)
    centre = page.evaluate(_CENTRE_JS, [k, name])
    page.mouse.move(centre["x"], centre["y"])
    page.mouse.down()
    held = page.evaluate("(k) => { const g = document.querySelectorAll('.hc-root')[k].querySelector("
                         "'.hc-handle.hc-sel'); return g ? g.dataset.name : null; }", k)
    assert held == name, f"pressing {name}'s handle in view {k} grabbed {held!r}"
    a, b = np.array(css_of(box, start_uv)), np.array(css_of(box, drop))
    offset = np.array([centre["x"], centre["y"]]) - a
    for s in range(1, STEPS + 1):
        page.mouse.move(*(a + (b - a) * s / STEPS + offset))
        page.wait_for_function(_ANSWERED_JS, arg=k, timeout=WAIT_S * 1000)
    page.mouse.up()
    page.wait_for_function(_ANSWERED_JS, arg=k, timeout=WAIT_S * 1000)
    return drop


def wait_handle_near(page, k: int, name: str, uv, tol: float) -> dict:
    """Until view ``k``'s handle of ``name`` is within ``tol`` display px of ``uv`` (the
    release's image and handles come after its ack)."""
    page.wait_for_function(
        """([k, name, u, v, tol]) => { const root = document.querySelectorAll('.hc-root')[k];
          const g = Array.from(root.querySelectorAll('.hc-handle')).find(h => h.dataset.name === name);
          return g && Math.hypot(+g.dataset.u - u, +g.dataset.v - v) <= tol; }""",
        arg=[k, name, float(uv[0]), float(uv[1]), tol], timeout=WAIT_S * 1000)
    return handles(page, k)[name]


def test_a_drag_in_one_view_moves_the_model_in_both(rig_lab, page, browser_metrics):
    keys_path = rig_lab.root_dir / KEYS_FILE
    assert not keys_path.exists()
    open_nb(page, rig_lab, NOTEBOOK.name)
    state = run_all_cells(page, timeout=180)
    assert state["stderr"] == [], state["stderr"]
    output_area(page).filter(has_text="rig editor ready").wait_for(timeout=WAIT_S * 1000)
    page.wait_for_function("() => document.querySelectorAll('.hc-root').length == 2 && "
                           "Array.from(document.querySelectorAll('.hc-root')).every("
                           "r => r.querySelectorAll('.hc-handle').length >= 16)", timeout=WAIT_S * 1000)
    for k in range(2):
        output_area(page).locator(".hc-sites input").nth(k).uncheck()   # joints only: sites sit on them

    # -- 2. a drag in cam01 moves the model in cam02
    before = [handles(page, 0), handles(page, 1)]
    drop1 = drag(page, 0, "l_wrist", (25.0, -35.0))
    got = wait_handle_near(page, 0, "l_wrist", drop1, DROP_PX)
    assert got["tu"] is not None, "cam01's l_wrist has no target after the drag"
    other = handles(page, 1)["l_wrist"]
    moved = float(np.hypot(other["u"] - before[1]["l_wrist"]["u"], other["v"] - before[1]["l_wrist"]["v"]))
    assert moved >= MOVED_PX, f"a drag in cam01 moved cam02's l_wrist by {moved:.1f} px only"
    assert other["tu"] is None, "the target set in cam01 must not appear in cam02"

    # -- 3. a drag in cam02 moves the model in cam01
    before = [handles(page, 0), handles(page, 1)]
    drop2 = drag(page, 1, "r_knee", (-20.0, 15.0))
    wait_handle_near(page, 1, "r_knee", drop2, DROP_PX)
    k0 = handles(page, 0)["r_knee"]
    moved = float(np.hypot(k0["u"] - before[0]["r_knee"]["u"], k0["v"] - before[0]["r_knee"]["v"]))
    assert moved >= MOVED_PX, f"a drag in cam02 moved cam01's r_knee by {moved:.1f} px only"
    # cam01's wrist target still holds (both views' targets constrain the one pose)
    wait_handle_near(page, 0, "l_wrist", drop1, DROP_PX)

    # -- 4. the key file: version 3, each target in its view, the pose projecting onto them
    from humocap.io.keyframes import load

    # the autosave writes once the edits pause: wait for the second view's target to be there
    doc = wait_for_json(keys_path, WAIT_S, what="the cam02 target in the key file",
                        want=lambda d: any("r_knee" in k.get("views", {}).get("cam02", {}) for k in d["keys"]))
    assert doc["version"] == 3
    keys = load(keys_path)
    (frame,) = keys.frames
    views = keys.view_targets(frame)
    assert set(views) == {"cam01", "cam02"}
    assert set(views["cam01"]) == {"l_wrist"} and set(views["cam02"]) == {"r_knee"}
    for view, point, drop in (("cam01", "l_wrist", drop1), ("cam02", "r_knee", drop2)):
        np.testing.assert_allclose(views[view][point].uv, to_video(drop), atol=VIDEO_SIZE[0] / DISPLAY_SIZE[0] * 0.6)
        cam = Camera.from_dict(next(v for v in doc["rig"]["cameras"] if v["name"] == view)["camera"])
        sk = keys.skeleton
        pose = keys[frame]
        _, tf = forward_kinematics(sk, pose.root_position, pose.rotations)
        uv = cam.project(sk.point_positions(tf))[sk.point_names.index(point)]
        err = float(np.hypot(*(uv - np.asarray(views[view][point].uv))))
        assert err < 2.0, f"the saved pose projects {err:.2f} px from {view}'s {point} target"
    browser_metrics(f"two views: cam01 drag moved cam02's wrist; cam02 drag moved cam01's knee {moved:.1f} px")

    # -- 5. reload: both targets are back, each in its view
    reload_and_reopen(page, rig_lab, NOTEBOOK.name)
    state = run_all_cells(page, timeout=180)
    assert state["stderr"] == [], state["stderr"]
    output_area(page).filter(has_text="rig editor ready").wait_for(timeout=WAIT_S * 1000)
    page.wait_for_function("() => document.querySelectorAll('.hc-root').length == 2 && "
                           "document.querySelectorAll('.hc-handle[data-tu]').length >= 2", timeout=WAIT_S * 1000)
    h0, h1 = handles(page, 0), handles(page, 1)
    assert [n for n, h in h0.items() if h["tu"] is not None] == ["l_wrist"]
    assert [n for n, h in h1.items() if h["tu"] is not None] == ["r_knee"]
    np.testing.assert_allclose([h0["l_wrist"]["tu"], h0["l_wrist"]["tv"]], drop1, atol=1.0)
    np.testing.assert_allclose([h1["r_knee"]["tu"], h1["r_knee"]["tv"]], drop2, atol=1.0)
