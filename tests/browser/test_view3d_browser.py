"""The free 3D view in a real JupyterLab and a real (headless) Chromium.

``view3d.ipynb`` displays ``interactive_view(Skeleton.humanoid(), rest transforms,
camera=Camera.default(640, 360))`` and a slider whose callback calls ``View3D.update``.
In the page: the view's iframe comes from the trame server on 127.0.0.1 (which listens
nowhere else), vtk.js draws the humanoid in the model's colours into a WebGL canvas, framed
exactly as the posing view frames it (checked against ``HumanoidScene``'s off-screen
render), a drag on the canvas orbits the camera, and a slider move re-poses the model from
a widget callback without resetting the camera the user orbited to.  Nothing in the page
goes off 127.0.0.1, and a page without the view's secret is refused by the trame server.

It runs with JupyterLab's ``commsOverSubshells`` off (the callback runs on the kernel's main
thread) and on (on the main thread first, then on a subshell).

Every wait on the view waits for vtk.js to have drawn (the harness counts the WebGL frames
the canvas draws) and then to go quiet -- the render is complete -- before it looks at the
pixels, with a deadline generous enough for a loaded 2-core machine (:data:`VIEW_WAIT_S`);
it ends as soon as its condition holds, and on a time-out it says how many frames vtk.js
drew and how many pointer events reached the view.
"""

from __future__ import annotations

import re
import time
import urllib.parse
from pathlib import Path

import cv2
import numpy as np
import pytest
from playwright.sync_api import Error as PlaywrightError

from .harness import (
    HarnessError,
    new_page,
    open_notebook,
    output_area,
    press_slider_key,
    run_all_cells,
    slider,
    slider_handle,
)

pytestmark = pytest.mark.browser

NOTEBOOK = Path(__file__).resolve().parent / "view3d.ipynb"
MODEL_COLOR = (0.85, 0.55, 0.35)     # interactive_view's default (the notebook uses it)
#: a pixel "changed" when a channel moved by more than this (vtk.js redraws are deterministic)
CHANGE_LEVEL = 24
#: Deadline of each wait on the view. Long: headless Chromium renders WebGL on the CPU
#: (SwiftShader), which on a loaded 2-core machine can take seconds a frame; a wait ends as
#: soon as its condition holds, so this costs nothing when all is well.
VIEW_WAIT_S = 120.0
#: The render is complete when vtk.js has drawn no frame for this long.
QUIET_MS = 500.0


# ----------------------------------------------------------------------------- helpers
@pytest.fixture(scope="module")
def view3d_lab(lab_for):
    return lab_for(NOTEBOOK)


def canvas_rgb(canvas) -> np.ndarray:
    """The canvas as the page shows it: an RGB uint8 image (H, W, 3).

    Less a 2-pixel margin: the canvas sits at a fractional page position, so the
    screenshot's outer rows blend in the iframe's border, differently from one shot to
    the next.
    """
    png = canvas.screenshot(timeout=15_000, animations="disabled")
    bgr = cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_COLOR)
    return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)[2:-2, 2:-2]


def hue_deg(rgb: np.ndarray) -> np.ndarray:
    return cv2.cvtColor(np.ascontiguousarray(rgb, np.uint8), cv2.COLOR_RGB2HSV)[..., 0].astype(float) * 2


def body_mask(rgb: np.ndarray) -> np.ndarray:
    """The humanoid's pixels: coloured ones (the background is white, the floor and grid grey)."""
    hsv = cv2.cvtColor(rgb, cv2.COLOR_RGB2HSV)
    return (hsv[..., 1] > 0.15 * 255) & (hsv[..., 2] > 0.1 * 255)


def changed_fraction(a: np.ndarray, b: np.ndarray) -> float:
    if a.shape != b.shape:
        return 1.0
    return float((np.abs(a.astype(int) - b.astype(int)).max(axis=-1) > CHANGE_LEVEL).mean())


_GL_JS = """c => { const g = c.__humocapGL, h = window.__humocap;
  return {frames: g ? g.frames : null, draws: g ? g.draws : null,
          idle_ms: g && g.last !== null ? performance.now() - g.last : null,
          pointers: h && h.pointers ? {...h.pointers} : null}; }"""


def gl_state(canvas) -> dict:
    """What the canvas's WebGL context did (the harness's INSTRUMENT_JS counts it): ``frames``
    drawn, ``draws`` (draw calls), ``idle_ms`` since the last frame, and the ``pointers``
    events that reached the view's document."""
    return canvas.evaluate(_GL_JS)


def wait_view(canvas, predicate, what: str, save_to: Path, since: dict | None = None,
              timeout: float = VIEW_WAIT_S) -> tuple[np.ndarray, dict]:
    """Wait until vtk.js has drawn a frame after ``since`` (a :func:`gl_state`), has gone
    quiet for :data:`QUIET_MS` (its render is complete), and the canvas then shows an image
    for which ``predicate(image)`` holds; return the image and the :func:`gl_state`.

    On a time-out, save the last image to ``save_to`` and say what vtk.js did meanwhile."""
    start = since["frames"] if since and since["frames"] is not None else 0
    deadline = time.monotonic() + timeout
    img, state, looked = None, gl_state(canvas), 0
    while True:
        state = gl_state(canvas)
        counted = state["frames"] is not None
        settled = (not counted) or (state["frames"] > start and state["idle_ms"] is not None
                                    and state["idle_ms"] >= QUIET_MS)
        if settled:
            img = canvas_rgb(canvas)
            looked += 1
            if predicate(img):
                return img, state
        if time.monotonic() > deadline:
            if img is None:
                img = canvas_rgb(canvas)
            cv2.imwrite(str(save_to), cv2.cvtColor(img, cv2.COLOR_RGB2BGR))
            drawn = "?" if not counted else state["frames"] - start
            raise HarnessError(
                f"timed out after {timeout:.0f} s waiting for {what}: vtk.js drew {drawn} frames since "
                f"(WebGL draw calls in all: {state['draws']}; last frame {state['idle_ms']} ms ago); "
                f"the canvas was looked at {looked} times once quiet; pointer events in the view's page: "
                f"{state['pointers']}; last canvas: {save_to}")
        time.sleep(0.1)


_DRAG_JS = """(canvas, [dx, dy, steps]) => {
  const r = canvas.getBoundingClientRect();
  const x0 = r.left + r.width / 2, y0 = r.top + r.height / 2;
  const send = (type, x, y, buttons) => canvas.dispatchEvent(new PointerEvent(type, {
      bubbles: true, cancelable: true, composed: true, view: window, pointerId: 1, pointerType: 'mouse',
      isPrimary: true, clientX: x, clientY: y, button: type === 'pointermove' ? -1 : 0, buttons}));
  send('pointerdown', x0, y0, 1);
  for (let k = 1; k <= steps; k++) send('pointermove', x0 + dx * k / steps, y0 + dy * k / steps, 1);
  send('pointerup', x0 + dx, y0 + dy, 0);
}"""


def drag(canvas, dx: float, dy: float = 0.0, steps: int = 25) -> None:
    """Drag with the left button from the middle of the canvas by (dx, dy) pixels: the
    pointer events a mouse sends (pointerdown, ``steps`` pointermoves, pointerup), dispatched
    on the canvas in the view's page, one right after the other.

    Not Playwright's ``page.mouse``: each of its moves waits until the page has handled it,
    and while vtk.js animates a drag, headless Chromium draws every frame on the CPU -- on a
    loaded 2-core machine 1.2-2.5 s apart (measured). vtk.js's RenderWindowInteractor takes a
    pointer move that comes more than 200 ms after the previous one for the *start* of a new
    mouse move (``StartMouseMove``, then ``EndMouseMove`` 200 ms later), never for a
    ``MouseMove``, and its camera manipulators turn the camera on ``MouseMove`` only: such a
    drag animates (it draws frames) but never orbits. (A hand on a real machine sends moves
    ~16 ms apart.) The events here reach vtk.js's own listeners exactly as a mouse's would.
    """
    canvas.evaluate(_DRAG_JS, [dx, dy, steps])


def listening_addresses(port: int) -> set[str]:
    """Local addresses listening on TCP ``port`` (from /proc/net/tcp and tcp6)."""
    found = set()
    for table, width in (("/proc/net/tcp", 8), ("/proc/net/tcp6", 32)):
        try:
            lines = Path(table).read_text().splitlines()[1:]
        except OSError:
            continue
        for line in lines:
            fields = line.split()
            addr, p = fields[1].split(":")
            if fields[3] == "0A" and int(p, 16) == port:
                raw = bytes.fromhex(addr)
                found.add(".".join(str(b) for b in raw[::-1]) if width == 8 else raw.hex())
    return found


def posing_view_box(size: tuple[int, int]) -> np.ndarray:
    """Where the posing view (HumanoidScene, off-screen) puts the rest pose: (x0, x1, y0, y1) / size."""
    from humocap import Skeleton, forward_kinematics
    from humocap.camera import Camera
    from humocap.render import HumanoidScene

    sk = Skeleton.humanoid()
    _, tf = forward_kinematics(sk, sk.offsets[0], np.tile([1.0, 0.0, 0.0, 0.0], (len(sk), 1)))
    try:
        scene = HumanoidScene(sk, Camera.default(640, 360).scaled(*size))
    except RuntimeError as exc:
        pytest.fail(f"off-screen OpenGL is needed for the reference view: {exc}")
    with scene:
        scene.set_pose(tf)
        alpha = scene.render_rgba()[..., 3] > 0
    return mask_box(alpha)


def mask_box(mask: np.ndarray) -> np.ndarray:
    ys, xs = np.nonzero(mask)
    h, w = mask.shape
    return np.array([xs.min() / w, (xs.max() + 1) / w, ys.min() / h, (ys.max() + 1) / h])


def wait_label(page, pattern: str, timeout: float = 20.0) -> str:
    label = output_area(page).locator(".widget-label", has_text=re.compile(pattern))
    try:
        label.first.wait_for(state="visible", timeout=timeout * 1000)
    except PlaywrightError:
        raise HarnessError(f"no label matching {pattern!r} within {timeout:.0f} s\n"
                           f"{page.humocap_log.summary()}") from None
    return label.first.inner_text().strip()


# ----------------------------------------------------------------------------- the test
def test_view3d_in_jupyterlab(view3d_lab, comms, page, browser_context, browser_metrics, stopwatch, tmp_path):
    open_notebook(page, view3d_lab, "view3d.ipynb")
    state = run_all_cells(page)
    assert state["stderr"] == [], state["stderr"]
    ran = stopwatch()

    # -- the iframe: the trame page on 127.0.0.1, whose server listens there only
    frame = output_area(page).locator("iframe.humocap-view3d")
    frame.wait_for(state="visible", timeout=30_000)
    url = urllib.parse.urlsplit(frame.get_attribute("src"))
    assert (url.scheme, url.hostname, url.path) == ("http", "127.0.0.1", "/index.html"), url
    assert "secret" in urllib.parse.parse_qs(url.query)
    assert listening_addresses(url.port) == {"127.0.0.1"}, "the trame server listens beyond 127.0.0.1"

    # -- vtk.js draws the humanoid, in the model's colours, into a WebGL canvas
    canvas = page.frame_locator("iframe.humocap-view3d").locator("canvas")
    try:
        canvas.wait_for(state="visible", timeout=30_000)
    except PlaywrightError:
        raise HarnessError(f"no canvas in the 3D view's iframe within 30 s\n{page.humocap_log.summary()}") from None
    webgl = canvas.evaluate("c => !!(c.getContext('webgl2') || c.getContext('webgl'))")
    assert webgl, "the canvas has no WebGL context"
    first, gl = wait_view(canvas, lambda im: body_mask(im).mean() > 0.02, "the humanoid to be drawn",
                          tmp_path / "first.png")
    drawn = stopwatch()
    cv2.imwrite(str(tmp_path / "first.png"), cv2.cvtColor(first, cv2.COLOR_RGB2BGR))
    body = body_mask(first)
    hues = hue_deg(first)[body]
    base = hue_deg(np.array([[[round(255 * c) for c in MODEL_COLOR]]]))[0, 0]       # about 24 degrees
    warm = ((hues < 45) | (hues > 330)).mean()
    near_base = (np.abs(hues - base) < 12).mean()
    assert warm > 0.9 and near_base > 0.3, (
        f"the body's pixels are not the model's colour (warm {warm:.2f}, near {base:.0f} deg {near_base:.2f})")
    h, w = first.shape[:2]
    floor = (cv2.cvtColor(first, cv2.COLOR_RGB2HSV)[..., 1] < 0.15 * 255) & (first.min(axis=-1) < 230)
    assert floor[h // 2:].mean() > 0.2, "no ground under the humanoid"
    # framed as the posing view frames it (same camera centre, axis, up and field of view)
    box, reference = mask_box(body), posing_view_box((w, h))
    np.testing.assert_allclose(box, reference, atol=0.02,
                               err_msg="the 3D view does not start from the posing camera's view")

    # -- a slider move re-poses the model (View3D.update from a widget callback)
    handle = slider_handle(slider(page, "arm"))
    before = gl_state(canvas)
    press_slider_key(page, handle, "ArrowRight")
    first_update = wait_label(page, r"^30 on ", timeout=VIEW_WAIT_S)
    raised, gl = wait_view(canvas, lambda im: changed_fraction(im, first) > 0.002, "the raised arm to be drawn",
                           tmp_path / "raised.png", since=before)
    cv2.imwrite(str(tmp_path / "raised.png"), cv2.cvtColor(raised, cv2.COLOR_RGB2BGR))
    moved = changed_fraction(raised, first)
    assert moved < 0.05, f"raising an arm changed {moved:.1%} of the view: more than the arm moved"
    # only the figure's left side (+X: the image's right half) moved
    diff = np.abs(raised.astype(int) - first.astype(int)).max(axis=-1) > CHANGE_LEVEL
    assert diff[:, w // 2:].sum() > 10 * diff[:, : w // 2].sum()

    # -- a drag orbits the camera
    before = gl_state(canvas)
    drag(canvas, dx=0.12 * w)
    orbited, gl = wait_view(canvas, lambda im: changed_fraction(im, raised) > 0.05, "the view to orbit after a drag",
                            tmp_path / "orbited.png", since=before)
    dragged = {k: gl["pointers"][k] - before["pointers"][k] for k in gl["pointers"]} if gl["pointers"] else None
    orbit_frames = gl["frames"] - before["frames"] if gl["frames"] is not None else None
    orbit_change = changed_fraction(orbited, raised)
    cv2.imwrite(str(tmp_path / "orbited.png"), cv2.cvtColor(orbited, cv2.COLOR_RGB2BGR))
    assert not np.allclose(mask_box(body_mask(orbited)), box, atol=0.005), "the body did not move in the view"

    # -- another update (its callback may run on a subshell thread): the camera stays
    before = gl_state(canvas)
    press_slider_key(page, handle, "ArrowRight")
    second_update = wait_label(page, r"^60 on ", timeout=VIEW_WAIT_S)
    again, gl = wait_view(canvas, lambda im: changed_fraction(im, orbited) > 0.002, "the arm to move again",
                          tmp_path / "again.png", since=before)
    cv2.imwrite(str(tmp_path / "again.png"), cv2.cvtColor(again, cv2.COLOR_RGB2BGR))
    kept = changed_fraction(again, orbited)
    assert kept < 0.05, (f"after an update {kept:.1%} of the orbited view changed (the orbit moved "
                         f"{orbit_change:.1%}): the update reset the camera")

    # -- the page never asked for anything off this machine
    assert page.humocap_log.offsite_requests == []
    assert page.humocap_log.errors == []

    # -- another page of this machine without the view's secret gets no scene
    intruder = new_page(browser_context)
    try:
        query = urllib.parse.parse_qs(url.query)
        query["secret"] = ["not-the-secret"]
        intruder.goto(url._replace(query=urllib.parse.urlencode(query, doseq=True)).geturl())
        deadline = time.monotonic() + 20
        while not any("Authentication failed" in m for m in intruder.humocap_log.console):
            if time.monotonic() > deadline:
                raise HarnessError("a page with a wrong secret was not refused within 20 s:\n"
                                   + intruder.humocap_log.summary())
            intruder.wait_for_timeout(100)
        assert intruder.locator("canvas").count() == 0
    finally:
        intruder.close()
    browser_metrics(f"3D view (comms {comms}): notebook run at {ran:.1f} s, humanoid drawn at {drawn:.1f} s; "
                    f"arm update changed {moved:.1%}, orbit {orbit_change:.1%} (drag: {dragged} pointer events, "
                    f"{orbit_frames} frames drawn), update after orbit {kept:.1%}; "
                    f"callbacks: {first_update!r}, {second_update!r}; whole test {stopwatch():.1f} s")
