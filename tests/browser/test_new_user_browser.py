"""A new user drives notebook 01 in a real JupyterLab in a real (headless, Debian) Chromium at 1366×768.

The notebook is ``notebooks/01_pose_a_video.ipynb`` itself (a copy, in ``notebooks/`` under the
server's root, with ``../../shared`` linked to the shared data so that its "Your own video"
cell opens the real street clip, ``openpose_examples_media_video.avi``, 1280×720 at 50 fps,
shown 960 px wide). The test runs it all, then on that editor (``own``), as a person would:

1. types frame 117 into the frame slider's readout;
2. drags twelve joint handles with the mouse onto the shared MediaPipe landmarks of that frame
   (``..._mediapipe.json``, mapped by :func:`humocap.fit.landmarks.targets_from_mediapipe`),
   a few pointer moves each; the key file then holds the twelve targets, and the pose it holds
   projects within 5 px RMS of the drop points;
3. fine-tunes with a slider ("Left elbow · bend −", one key press): the key holds the angle shown;
4. changes the focal ("Camera · focal (px)", three key presses): the file's focal changes, the
   pelvis stays where it is in the image; *Undo* restores the focal (file and slider) and leaves
   the slider's pose edit alone;
5. replays from frame 0 in the mesh view, then in the skeleton view, and counts in the page the
   distinct images presented per second (``requestVideoFrameCallback``, the player's count):
   issue 16 asks ≥ 20 (mesh) and ≥ 25 (skeleton);
6. closes the editor from a new cell: it greys out, says "closed: run the cell again", its
   controls are disabled, and a drag, a slider key and a click on a button change nothing
   (the image, the key file and the frame stay as they were);
7. re-runs every code cell twice, in order (each cell, then at once that cell again): nothing
   raises, nothing is written to stderr, and the editor reopened on the key file shows the key
   and its twelve targets.

At every step the image and the control being changed both lie inside the 1366×768 viewport
(bounding boxes from the page, after scrolling the notebook to the editor and the control
column to the control, as a person scrolls), and no label of the editor is truncated
(``scrollWidth ≤ clientWidth`` for every visible label, button and group title; once with every
group open). Runs with JupyterLab's ``commsOverSubshells`` ``"disabled"`` and ``"perCommTarget"``.
The measured rates go to the "browser timings" section of pytest's summary.

Notebooks 00, 02 and 03 are re-run the same way (every code cell twice, in order) in a kernel
driven by nbclient, without a browser: :func:`test_notebook_cells_run_twice_in_order`.
"""

from __future__ import annotations

import math
import os
import re
import shutil
import time
from pathlib import Path

import nbformat
import numpy as np
import pytest
from nbclient import NotebookClient
from playwright.sync_api import expect

from humocap.io.keyframes import load
from humocap.widgets.editor import CLOSED_NOTICE

from . import harness
from .harness import (
    HarnessError,
    notebook_state,
    press_slider_key,
    run_all_cells,
    set_slider_value,
    slider_handle,
    slider_readout,
    wait_for_json,
    wait_image_change,
    wait_kernel_idle,
)
from .harness import open_notebook as open_nb
from .test_handles_browser import DISPLAY_SIZE as SHOWN_SIZE  # notebook 01 shows the street clip 960 px wide
from .test_handles_browser import (  # the 1366×768 browser, the street clip's frame and its landmarks
    FRAME,
    JOINTS,
    RMS_BUDGET_PX,
    VIEWPORT,
    browser_context,  # noqa: F401 - a fixture: this module's pages are 1366×768 too
    in_viewport,
    projected_joints,
    run_new_cell,
    street,  # noqa: F401 - a fixture
    to_display,
    to_video,
)
from .test_pose_editor_browser import demo_clip, elbow_x_deg  # noqa: F401 - demo_clip is a fixture

REPO = Path(__file__).resolve().parents[2]
NOTEBOOK = REPO / "notebooks" / "01_pose_a_video.ipynb"
NB_PATH = "notebooks/01_pose_a_video.ipynb"     # under the server's root
KEYS_FILE = "notebooks/my_video.humocap.json"   # the "Your own video" cell's key file
OWN_CELL = "own = PoseEditor(mine"              # the source line of the cell that shows the editor
N_FRAMES = 205
ELBOW = "Left elbow · bend −"                   # l_elbow x (humocap.body_terms)
FOCAL = "Camera · focal (px)"
FOCAL_PRESSES = 3
STEPS = 3                                       # pointer moves per drag, each waiting for its image
PLAY_S = 2.0                                    # of the clip's 4.1 s, from frame 0
ATTEMPTS = 3
RATE_TARGETS = {"mesh": 20.0, "skeleton": 25.0}  # issue 16: distinct images/s in the page
#: What fails the test on any machine: a replay no faster than the kernel's old one (4-6 images/s).
RATE_BUDGET = 8.0
WAIT_S = 60.0
PREVIEW_S = 300.0                               # building a replay's preview of 205 frames (mesh, 960×540)


@pytest.fixture(scope="module")
def new_user_lab(lab_for, shared_data, demo_clip):  # noqa: F811 - demo_clip: the cached demo video
    lab = lab_for()
    harness.copy_notebook(NOTEBOOK, lab.root_dir / "notebooks")
    link = lab.root_dir.parent / "shared"       # the notebook's ../../shared/data/video/...
    if not link.exists():
        os.symlink(shared_data.parent, link)
    return lab


# --------------------------------------------------------------------------- one editor on the page


class Editor:
    """The widgets of the editor shown by the code cell whose source contains ``marker``
    (notebook 01 shows three editors: the demo's, the reopened one and this one)."""

    def __init__(self, page, marker: str):
        self.page = page
        index = page.evaluate("""(marker) => {
          const nb = window.jupyterapp.shell.currentWidget.content;
          const i = nb.widgets.findIndex(c => c.model.sharedModel.getSource().includes(marker));
          if (i >= 0) nb.widgets[i].node.setAttribute('data-hc-cell', 'new-user');
          return i; }""", marker)
        if index < 0:
            raise HarnessError(f"no cell of the notebook contains {marker!r}")
        self.cell = page.locator("[data-hc-cell='new-user']")
        self.root = self.cell.locator(".hc-editor").first

    def slider(self, description: str):
        label = self.page.locator("label.widget-label",
                                  has_text=re.compile(rf"^\s*{re.escape(description)}\s*$"))
        return self.root.locator(".widget-slider").filter(has=label)

    def button(self, text: str):
        return self.root.locator("button.widget-button").filter(has_text=re.compile(rf"^\s*{re.escape(text)}\s*$"))

    def toggle(self, text: str):
        return self.root.locator("button.widget-toggle-button").filter(
            has_text=re.compile(rf"^\s*{re.escape(text)}\s*$"))

    def header(self, title: str):
        return self.root.locator(".jupyter-widget-Collapse-header").filter(
            has_text=re.compile(rf"^\s*{re.escape(title)}\s*$"))

    def html(self, pattern: str):
        return self.root.locator(".widget-html .widget-html-content").filter(has_text=re.compile(pattern))

    @property
    def image(self):
        return self.root.locator("img.hc-image").first

    @property
    def stage(self):
        return self.root.locator(".hc-stage").first

    @property
    def video(self):
        return self.root.locator("video.humocap-replay").first

    @property
    def frame_label(self):
        return self.html(rf"^\s*\d+ / {N_FRAMES - 1} · ")

    def open_group(self, title: str) -> None:
        header = self.header(title)
        if "jupyter-widget-Collapse-open" not in (header.locator("xpath=..").get_attribute("class") or ""):
            show(header)
            header.click()


#: Scroll as a person does: the notebook so that the editor's top (its frame) is at the top of
#: the notebook's area, and the control column (which scrolls on its own) to the control.
_SHOW_JS = """(el) => {
  const ed = el.closest('.hc-editor');
  if (ed) ed.scrollIntoView({block: 'start'});
  const col = el.closest('.hc-controls');
  if (col) {
    const c = col.getBoundingClientRect(), r = el.getBoundingClientRect();
    if (r.top < c.top || r.bottom > c.bottom) col.scrollTop += r.top - c.top - Math.max(0, (c.height - r.height) / 2);
  }
}"""


def show(locator) -> None:
    locator.first.evaluate(_SHOW_JS)
    locator.page.wait_for_timeout(100)


def both_in_view(ed: Editor, control, what: str, picture=None) -> None:
    """The frame (or ``picture``: the replay's player) and ``control`` inside the viewport."""
    picture = picture if picture is not None else ed.stage
    a, b = picture.bounding_box(), control.first.bounding_box()
    assert in_viewport(a) and in_viewport(b), f"{what}: frame {a}, control {b}, viewport {VIEWPORT}"


#: Every visible label, button and group title of the editor whose text does not fit.
_CUT_JS = """(root) => Array.from(root.querySelectorAll(
    'label, .widget-label, .jupyter-widget-Collapse-header, button, .hc-selected, .hc-legend > span'))
  .filter(e => e.offsetParent !== null && e.clientWidth > 0 && e.scrollWidth > e.clientWidth)
  .map(e => `${e.className}: ${e.textContent.trim()} (${e.scrollWidth} > ${e.clientWidth})`)"""


def cut_labels(ed: Editor) -> list[str]:
    return ed.root.evaluate(_CUT_JS)


_HANDLES_JS = """(root) => Object.fromEntries(Array.from(root.querySelectorAll('.hc-handle'), g => [g.dataset.name, {
  u: +g.dataset.u, v: +g.dataset.v, tu: g.dataset.tu === undefined ? null : +g.dataset.tu,
  tv: g.dataset.tv === undefined ? null : +g.dataset.tv, target: g.classList.contains('hc-has-target')}]))"""

#: A point of the handle's circle that the pointer hits first (other handles may cover part of it).
_GRAB_JS = """(root, [name, r]) => {
  const g = Array.from(root.querySelectorAll('.hc-handle')).find(h => h.dataset.name === name);
  if (!g) return null;
  const c = g.querySelector('circle').getBoundingClientRect();
  const cx = c.left + c.width / 2, cy = c.top + c.height / 2;
  for (const [dx, dy] of [[0, 0], [r, 0], [-r, 0], [0, r], [0, -r], [r, r], [-r, -r], [r, -r], [-r, r]]) {
    const hit = document.elementFromPoint(cx + dx, cy + dy);
    if (hit && g.contains(hit))
      return {x: cx + dx, y: cy + dy, cx, cy, box: {x: c.left, y: c.top, width: c.width, height: c.height}};
  }
  return null;
}"""


def handles(ed: Editor) -> dict:
    return ed.root.evaluate(_HANDLES_JS)


def wait_answered(ed: Editor) -> None:
    """Until the kernel answered every handle move the page sent (``data-seq`` ≥ ``data-sent``)."""
    ed.root.locator(".hc-svg").first.evaluate(
        """(s, ms) => new Promise((ok, fail) => { const t0 = performance.now();
          const tick = () => +(s.dataset.seq || -1) >= +(s.dataset.sent || -1) ? ok()
            : performance.now() - t0 > ms ? fail(new Error('handle moves not answered')) : setTimeout(tick, 20);
          tick(); })""", WAIT_S * 1000)


class Mapping:
    """The frame on the page: shown-image pixels ↔ CSS pixels, from its bounding box."""

    def __init__(self, ed: Editor):
        self.box = ed.stage.bounding_box()

    def css(self, uv):
        b = self.box
        return np.array([b["x"] + (uv[0] + 0.5) * b["width"] / SHOWN_SIZE[0],
                         b["y"] + (uv[1] + 0.5) * b["height"] / SHOWN_SIZE[1]])

    def shown(self, xy):
        b = self.box
        return np.array([(xy[0] - b["x"]) * SHOWN_SIZE[0] / b["width"] - 0.5,
                         (xy[1] - b["y"]) * SHOWN_SIZE[1] / b["height"] - 0.5])


def drag_handle(ed: Editor, mapping: Mapping, name: str, drop_shown) -> np.ndarray:
    """Press ``name``'s handle, move it in STEPS pointer moves (each waiting for a new image) so
    that its centre ends on ``drop_shown`` (shown-image pixels), release; return where its centre
    was dropped (CSS px). The frame and the handle are in the viewport when it is pressed."""
    page = ed.page
    grab = ed.root.evaluate(_GRAB_JS, [name, 4])
    assert grab is not None, f"the handle of {name} is covered by others everywhere"
    both_in_view(ed, _Box(grab["box"]), f"dragging {name}")
    offset = np.array([grab["x"] - grab["cx"], grab["y"] - grab["cy"]])
    start = np.array([grab["x"], grab["y"]])
    end = mapping.css(drop_shown) + offset
    page.mouse.move(*start)
    page.mouse.down()
    layer = ed.root.locator("canvas.hc-draft").first      # a drag's images are drawn there
    for k in range(1, STEPS + 1):
        previous = ed.image.get_attribute("src")
        shown = int(layer.get_attribute("data-shown") or 0)
        # bowed upwards: every move moves the handle (a new image) even when it starts near its drop
        page.mouse.move(*(start + (end - start) * k / STEPS + np.array([0.0, -8.0]) * math.sin(math.pi * k / STEPS)))
        page.wait_for_function(
            "([layer, img, n, src]) => +(layer.dataset.shown || 0) > n || (img.src && img.src !== src)",
            arg=[layer.element_handle(), ed.image.element_handle(), shown, previous], timeout=WAIT_S * 1000)
    page.mouse.up()
    wait_answered(ed)
    return end - offset


class _Box:
    """A bounding box where :func:`both_in_view` expects a locator."""

    def __init__(self, box: dict):
        self._box = box
        self.first = self

    def bounding_box(self) -> dict:
        return self._box


def keys_by_frame(doc: dict) -> dict:
    return {k["frame"]: k for k in doc["keys"]}


def readout(slider_locator) -> float:
    return float(slider_readout(slider_locator).replace("\u2212", "-"))


def press_and_wait(ed: Editor, handle, key: str) -> None:
    previous = ed.image.get_attribute("src")
    t = press_slider_key(ed.page, handle, key)
    wait_image_change(ed.page, ed.image, previous, timeout=WAIT_S, pressed_at=t)


def replay_rate(ed: Editor, view: str, metrics) -> tuple[float, float]:
    """From frame 0, press Replay in ``view``, let it play PLAY_S seconds, pause; the distinct
    images per second the page presented (the player's count). On a shared machine a play can
    stall: up to ATTEMPTS plays (the preview is built once), the best rate counts. Returns it and
    the highest 1-minute load average seen after a play."""
    page = ed.page
    if "mod-active" not in (ed.toggle(view).get_attribute("class") or ""):
        show(ed.toggle(view))
        both_in_view(ed, ed.toggle(view), f"view {view}")
        ed.toggle(view).click()
        expect(ed.toggle(view)).to_have_class(re.compile(r"mod-active"), timeout=WAIT_S * 1000)
    rates, loads = [], []
    for attempt in range(ATTEMPTS):
        frame = ed.slider("frame")
        show(frame)
        if slider_readout(frame) != "0":
            previous = ed.image.get_attribute("src")
            t = set_slider_value(page, frame, 0)
            wait_image_change(page, ed.image, previous, timeout=WAIT_S, pressed_at=t)
        replay = ed.button("Replay")
        show(replay)
        both_in_view(ed, replay, f"Replay ({view})")
        t0 = time.monotonic()
        replay.click()
        box = ed.video.locator("xpath=..")
        expect(box).to_have_attribute("data-playing", "1", timeout=PREVIEW_S * 1000)
        built = time.monotonic() - t0
        both_in_view(ed, replay, f"replaying ({view})", picture=ed.video)
        expect(ed.image).to_be_hidden()
        time.sleep(PLAY_S)
        loads.append(os.getloadavg()[0])
        ed.video.evaluate("v => v.pause()")
        expect(box).to_have_attribute("data-playing", "0", timeout=WAIT_S * 1000)
        expect(ed.video).to_be_hidden(timeout=WAIT_S * 1000)
        expect(ed.image).to_be_visible()
        rates.append(float(box.get_attribute("data-rate") or 0))
        presented = int(box.get_attribute("data-presented") or 0)
        size = ed.video.evaluate("v => [v.videoWidth, v.videoHeight]")
        metrics(f"replay {view} (play {attempt + 1}): {rates[-1]:.1f} distinct images/s ({presented} presented, "
                f"preview {size[0]}x{size[1]}, playing {built:.1f} s after the click; load average {loads[-1]:.1f})")
        assert size[0] <= 640, f"the preview is {size[0]}x{size[1]}: issue 16's rates are for 640x360"
        if rates[-1] >= RATE_TARGETS[view]:
            break
    return max(rates), max(loads)


def run_cell(page, index: int) -> dict:
    """Run code cell ``index`` (of the notebook's cells) as Shift+Enter would, without moving on."""
    page.evaluate("""async (i) => { const app = window.jupyterapp, nb = app.shell.currentWidget.content;
      nb.activeCellIndex = i; await app.commands.execute('notebook:run-cell'); }""", index)
    return wait_kernel_idle(page, PREVIEW_S)


def kernel_says(page, code: str) -> str:
    """Run ``code`` in a new cell at the end; what it printed (for a failure's message)."""
    run_new_cell(page, code)
    return page.evaluate("""() => { const nb = window.jupyterapp.shell.currentWidget.content;
      return JSON.stringify(nb.widgets[nb.widgets.length - 1].model.outputs.toJSON()).slice(0, 3000); }""")


def reopened_shows_a_frame(page, ed: Editor) -> None:
    """The editor shows a frame (a blob: image); if not, the failure says what the kernel has."""
    try:
        expect(ed.image).to_have_attribute("src", re.compile(r"^blob:"), timeout=WAIT_S * 1000)
    except AssertionError as err:
        raise HarnessError(f"the editor shows no frame: {err}\nthe kernel says: " + kernel_says(
            page, "print(own.closed, own._renders, len(own.image.value), repr(own._render_error), own.session.frame, "
                  "own._worker, own.status.value)")) from None


def code_cells(page) -> list[int]:
    return page.evaluate("""() => window.jupyterapp.shell.currentWidget.content.widgets
      .map((c, i) => c.model.type === 'code' ? i : -1).filter(i => i >= 0)""")


# --------------------------------------------------------------------------- the scenario


@pytest.mark.browser
def test_new_user_poses_a_key_on_the_street_clip(new_user_lab, street, comms, page, browser_metrics,  # noqa: F811
                                                 stopwatch):
    _, landmarks = street
    keys_path = new_user_lab.root_dir / KEYS_FILE
    assert not keys_path.exists()

    open_nb(page, new_user_lab, NB_PATH)
    state = run_all_cells(page, timeout=900)
    assert state["stderr"] == [], state["stderr"]
    browser_metrics(f"comms {comms}: open + run notebook 01: {stopwatch():.1f} s")
    ed = Editor(page, OWN_CELL)
    show(ed.stage)                                      # scrolled up to it from the notebook's end
    reopened_shows_a_frame(page, ed)
    page.wait_for_function(f"() => document.querySelectorAll('[data-hc-cell] .hc-handle').length >= {len(JOINTS)}",
                           timeout=WAIT_S * 1000)
    expect(ed.frame_label).to_contain_text(f"0 / {N_FRAMES - 1}", timeout=WAIT_S * 1000)
    show(ed.stage)
    assert cut_labels(ed) == []

    # -- 1. to the frame: typed into the frame slider's readout
    frame = ed.slider("frame")
    show(frame)
    both_in_view(ed, frame, "the frame slider")
    previous = ed.image.get_attribute("src")
    t = set_slider_value(page, frame, FRAME)
    wait_image_change(page, ed.image, previous, timeout=WAIT_S, pressed_at=t)
    expect(ed.frame_label).to_contain_text(f"{FRAME} / {N_FRAMES - 1} · ", timeout=WAIT_S * 1000)
    both_in_view(ed, frame, "the frame slider, after")

    # -- 2. twelve drags onto the landmarks
    sites = ed.root.locator(".hc-sites input")
    show(sites)
    both_in_view(ed, sites, "the sites box")
    sites.uncheck()                                     # joints only: the sites sit on them
    show(ed.stage)
    mapping = Mapping(ed)
    assert mapping.box["width"] <= SHOWN_SIZE[0] + 0.5, mapping.box
    dropped = {}
    for name in JOINTS:
        css = drag_handle(ed, mapping, name, to_display(landmarks[name]))
        dropped[name] = to_video(mapping.shown(css))
    wait_for_json(keys_path, WAIT_S, lambda d: set(keys_by_frame(d).get(FRAME, {}).get("targets", {})) == set(JOINTS),
                  f"the key of {FRAME} with the twelve targets")
    for name in JOINTS:
        assert np.hypot(*(dropped[name] - landmarks[name])) < 2.0, name          # dropped on the landmark
    joints = projected_joints(keys_path)
    res = np.array([np.hypot(*(joints[j] - dropped[j])) for j in JOINTS])
    rms = float(np.sqrt(np.mean(res ** 2)))
    browser_metrics(f"comms {comms}: after {len(JOINTS)} drags, the key's joints vs the drop points RMS {rms:.2f} px")
    assert rms <= RMS_BUDGET_PX, {j: round(float(r), 2) for j, r in zip(JOINTS, res)}
    assert cut_labels(ed) == []

    # -- 3. a slider for fine tuning
    ed.open_group("Left arm")
    elbow = ed.slider(ELBOW)
    elbow_handle = slider_handle(elbow)
    elbow_handle.wait_for(state="visible", timeout=WAIT_S * 1000)
    show(elbow_handle)
    both_in_view(ed, elbow_handle, ELBOW)
    before_deg = readout(elbow)
    press_and_wait(ed, elbow_handle, "ArrowLeft")
    both_in_view(ed, elbow_handle, f"{ELBOW}, after")
    tuned_deg = readout(elbow)
    assert tuned_deg == pytest.approx(before_deg - 0.5, abs=1e-9), (before_deg, tuned_deg)
    doc = wait_for_json(keys_path, WAIT_S, lambda d: FRAME in keys_by_frame(d) and math.isclose(
        elbow_x_deg(keys_by_frame(d)[FRAME], d), tuned_deg, abs_tol=1e-6), f"l_elbow x {tuned_deg}° in the key")
    assert set(keys_by_frame(doc)[FRAME].get("targets", {})) == set(JOINTS)   # a slider keeps the targets
    assert cut_labels(ed) == []

    # -- 4. the focal, and undo
    ed.open_group("Camera & subject")
    focal = ed.slider(FOCAL)
    focal_handle = slider_handle(focal)
    focal_handle.wait_for(state="visible", timeout=WAIT_S * 1000)
    show(focal_handle)
    both_in_view(ed, focal_handle, FOCAL)
    assert cut_labels(ed) == []
    f0, shown0 = doc["camera"]["focal"], slider_readout(focal)
    pelvis0 = handles(ed)["HumanoidRoot"]
    for _ in range(FOCAL_PRESSES):
        press_and_wait(ed, focal_handle, "ArrowRight")
    both_in_view(ed, focal_handle, f"{FOCAL}, after")
    doc = wait_for_json(keys_path, WAIT_S, lambda d: d["camera"]["focal"] > f0 + 1, "a longer focal in the key file")
    f1 = doc["camera"]["focal"]
    wait_answered(ed)
    pelvis1 = handles(ed)["HumanoidRoot"]
    moved = math.hypot(pelvis1["u"] - pelvis0["u"], pelvis1["v"] - pelvis0["v"])
    assert moved < 1.0, f"the focal moved the pelvis {moved:.2f} px in the image (it zooms about the model)"
    undo = ed.button("Undo")
    show(undo)
    both_in_view(ed, undo, "Undo")
    undo.click()
    doc = wait_for_json(keys_path, WAIT_S, lambda d: math.isclose(d["camera"]["focal"], f0, rel_tol=1e-12),
                        f"the focal back to {f0} after Undo (it was {f1})")
    expect(focal.locator(".widget-readout")).to_have_text(shown0, timeout=WAIT_S * 1000)
    assert math.isclose(elbow_x_deg(keys_by_frame(doc)[FRAME], doc), tuned_deg, abs_tol=1e-6), \
        "Undo after the focal change undid the slider's pose edit"
    assert readout(elbow) == pytest.approx(tuned_deg, abs=1e-9)
    browser_metrics(f"comms {comms}: focal {f0:.1f} -> {f1:.1f} px moved the pelvis {moved:.2f} px; Undo: {f0:.1f} px")

    # -- 5. replay from frame 0, mesh then skeleton: distinct images per second in the page
    rates = {view: replay_rate(ed, view, browser_metrics) for view in ("mesh", "skeleton")}
    assert cut_labels(ed) == []

    # -- every label in full with every group open at once
    for title in ("Body", "Torso & head", "Left arm", "Right arm", "Left leg", "Right leg", "Segment lengths"):
        ed.open_group(title)
    assert cut_labels(ed) == []

    # -- 6. close it: greyed out, says so, ignores input
    show(ed.stage)
    state = run_new_cell(page, "own.close()")
    assert state["errors"] == [], state["errors"]
    veil = ed.root.locator(".hc-veil").first
    expect(veil).to_be_visible(timeout=WAIT_S * 1000)
    expect(veil).to_have_text(CLOSED_NOTICE)
    expect(ed.root.locator(".hc-root.hc-closed")).to_have_count(1)
    expect(ed.html(re.escape(CLOSED_NOTICE))).to_have_count(1, timeout=WAIT_S * 1000)
    assert ed.stage.evaluate("s => getComputedStyle(s).filter").startswith("grayscale")
    expect(ed.button("Undo")).to_be_disabled()
    assert elbow.evaluate("s => s.querySelector('[disabled]') !== null"), "the closed editor's slider is enabled"
    snapshot = (ed.image.get_attribute("src"), keys_path.read_bytes(), ed.frame_label.inner_text())
    show(ed.stage)
    grab = ed.root.evaluate(_GRAB_JS, ["l_wrist", 0])
    if grab is not None:                                 # pointer-events are off: the press hits the image
        page.mouse.move(grab["cx"], grab["cy"])
        page.mouse.down()
        page.mouse.move(grab["cx"] + 40, grab["cy"] + 30)
        page.mouse.up()
    show(elbow_handle)
    elbow_handle.press("ArrowLeft")
    ed.button("Set key").click(force=True)
    page.wait_for_timeout(1500)
    assert (ed.image.get_attribute("src"), keys_path.read_bytes(), ed.frame_label.inner_text()) == snapshot, \
        "the closed editor changed after input"

    # -- 7. every code cell twice, in order: nothing raises, the editor comes back on its key file
    for index in code_cells(page)[:-1]:                 # not the cell that closed it
        for _ in range(2):
            state = run_cell(page, index)
            assert state["errors"] == [], (index, state["errors"])
    assert state["stderr"] == [], state["stderr"]
    ed = Editor(page, OWN_CELL)
    show(ed.stage)
    reopened_shows_a_frame(page, ed)
    frame = ed.slider("frame")                          # it reopens where it was left: back to the key
    show(frame)
    if slider_readout(frame) != str(FRAME):
        previous = ed.image.get_attribute("src")
        t = set_slider_value(page, frame, FRAME)
        wait_image_change(page, ed.image, previous, timeout=WAIT_S, pressed_at=t)
    try:
        page.wait_for_function("() => document.querySelectorAll('[data-hc-cell] .hc-root:not(.hc-closed) "
                               f".hc-handle.hc-has-target').length === {len(JOINTS)}", timeout=WAIT_S * 1000)
    except Exception as err:  # noqa: BLE001 - playwright's TimeoutError: said with the kernel's view
        raise HarnessError(f"the reopened editor: {err}\nthe kernel says: " + kernel_says(
            page, "print(own.closed, own._renders, len(own.image.value), repr(own._render_error), own.session.frame, "
                  "len(own.session.targets), own.status.value)")) from None
    ks = load(keys_path)
    assert FRAME in ks.frames and set(ks.targets(FRAME)) == set(JOINTS)

    assert page.humocap_log.offsite_requests == []
    assert page.humocap_log.errors == [], page.humocap_log.errors
    assert notebook_state(page)["errors"] == []
    # the rates: a broken replay (the kernel's 4-6 images/s) always fails; issue 16's targets are
    # judged when the machine is not overloaded (load average over the plays at most one per CPU)
    for view, (rate, busy) in rates.items():
        judged = busy <= (os.cpu_count() or 1)
        verdict = ("PASS" if rate >= RATE_TARGETS[view] else "FAIL") if judged else f"not judged (load {busy:.1f})"
        browser_metrics(f"comms {comms}: replay {view}: {rate:.1f} distinct images/s, target >= "
                        f"{RATE_TARGETS[view]:g}: {verdict}")
        assert rate >= RATE_BUDGET, f"replay in the {view} view: {rate:.1f} distinct images/s (load {busy:.1f})"
        if judged:
            assert rate >= RATE_TARGETS[view], f"replay in the {view} view: {rate:.1f} distinct images/s, " \
                                               f"target >= {RATE_TARGETS[view]:g} (load average {busy:.1f})"
    browser_metrics(f"comms {comms}: whole test {stopwatch():.1f} s")


# --------------------------------------------------------------------------- the other notebooks


@pytest.mark.parametrize("name", ["00_quickstart.ipynb", "02_interpolation_methods.ipynb",
                                  "03_keyframe_study.ipynb"])
def test_notebook_cells_run_twice_in_order(name, shared_data, tmp_path):
    """Every code cell twice in a row, in order, in one kernel (nbclient, no browser): no cell
    raises, none writes to stderr. The notebook runs in a copy (``../../shared`` linked)."""
    work = tmp_path / "nb"
    (work / "notebooks").mkdir(parents=True)
    shutil.copy2(REPO / "notebooks" / name, work / "notebooks" / name)
    os.symlink(shared_data.parent, tmp_path / "shared")   # notebooks/../../shared from the copy
    nb = nbformat.read(work / "notebooks" / name, as_version=4)
    env = dict(os.environ, MPLBACKEND="module://matplotlib_inline.backend_inline")
    client = NotebookClient(nb, timeout=900, kernel_name="python3",
                            resources={"metadata": {"path": str(work / "notebooks")}})
    ran = []
    with client.setup_kernel(env=env):
        for index, cell in enumerate(nb.cells):
            if cell.cell_type != "code":
                continue
            for _ in range(2):
                client.execute_cell(cell, index)       # raises CellExecutionError on an error
                stderr = [o["text"] for o in cell.outputs if o.get("output_type") == "stream"
                          and o.get("name") == "stderr"]
                assert not stderr, (index, stderr)
            ran.append(index)
    assert ran and len(ran) == sum(c.cell_type == "code" for c in nb.cells)
