"""The editor's handles in a real JupyterLab in a real (headless, Debian) Chromium, on the street clip.

``handles_editor.ipynb`` makes ``PoseEditor("street.avi", "handles.humocap.json",
max_width=960)`` on frame 117 of ``../shared/data/video/openpose_examples_media_video.avi``
(1280×720; ``street.avi`` is a link to it beside the notebook). The test, at a 1366×768
viewport, as a person would:

1. finds the frame and the flip control on screen together;
2. drags twelve joint handles (shoulders, elbows, wrists, hips, knees, ankles) with the
   mouse onto the shared MediaPipe landmarks of that frame (``..._mediapipe.json``, read as
   ``tests/test_fit_data.py`` does), a few pointer moves each, timing every pointer move →
   new composited image on screen, in the page (the canvas draws a drag's images on its
   draft layer: the time ends at the next animation frame after the draw; an image shown by
   the ``<img>`` ends at its ``load``); then checks that the key file holds the twelve
   targets where they were dropped (video pixels) and that the pose it holds projects
   within 5 px RMS of the drop points (computed here, from the file);
3. picks a limb's end handle and presses F: the 3D (top) view changes, the handles' pixels
   do not;
4. steps a frame with the keyboard and back;
5. reloads the page and runs the notebook again: the targets are back where they were
   dropped (the old editor, still open in the kernel, is closed by the new one: no error);
6. closes the editor from a new cell: it greys out and says so.

It runs with JupyterLab's ``commsOverSubshells`` ``"disabled"`` and ``"perCommTarget"``.
The drag latency (median, p90) goes to the "browser timings" section of pytest's summary and
to ``benchmarks/RESULTS.md``, one section per setting (``HUMOCAP_BROWSER_RESULTS`` names
another file), rewritten by every run of the test, with where the time goes: the canvas's
page events (``window.__hcTrace``, and every websocket message the page receives) and the
kernel's (the notebook's ``PROFILE``: message in, fit, render, JPEG, the message handed to
ZMQ), epoch ms all on the one clock of this machine, followed
move by move (:func:`move_breakdown`), and the latency of the stick figure the browser
draws from the fit before the image comes.

A press is checked to have grabbed the handle it aimed at (the page's selected handle); one
that grabbed another (the handles moved between finding the point and pressing it) is let
go and tried again, and counted in the summary.
"""

from __future__ import annotations

import json
import math
import os
import platform
import re
import statistics
import time
from pathlib import Path

import numpy as np
import pytest
from playwright.sync_api import expect

from humocap import Skeleton
from humocap.camera import Camera
from humocap.fit.landmarks import targets_from_mediapipe
from humocap.io.keyframes import load
from humocap.skeleton import forward_kinematics
from humocap.widgets.editor import CLOSED_NOTICE

from .harness import (
    HarnessError,
    button,
    html_widget,
    image,
    notebook_state,
    output_area,
    percentile,
    reload_and_reopen,
    run_all_cells,
    wait_for_json,
    wait_image_change,
    wait_kernel_idle,
    write_results_section,
)
from .harness import open_notebook as open_nb

pytestmark = pytest.mark.browser

HERE = Path(__file__).resolve().parent
NOTEBOOK = HERE / "handles_editor.ipynb"
KEYS_FILE = "handles.humocap.json"
FRAME = 117                  # every one of the twelve landmarks is visible (MediaPipe visibility ≥ 0.5)
N_FRAMES = 205
VIDEO_SIZE = (1280, 720)
DISPLAY_SIZE = (960, 540)    # the notebook's max_width=960
VIEWPORT = (1366, 768)
#: The order a person might take: the torso, then each limb from its end.
JOINTS = ["l_shoulder", "r_shoulder", "l_hip", "r_hip", "l_wrist", "l_elbow", "r_wrist", "r_elbow",
          "l_ankle", "l_knee", "r_ankle", "r_knee"]
STEPS = 4                    # pointer moves per drag, each waiting for its image
RMS_BUDGET_PX = 5.0
LATENCY_TARGET_MS = 100.0    # issue 10: pointer move → new composited image, median
#: What fails the test: a broken update path (a lost wake-up, a render per second), not a
#: slow, shared machine (the median is printed against the target above).
LATENCY_BUDGET_MS = 2000.0
WAIT_S = 60.0


@pytest.fixture(scope="module")
def street(shared_data):
    video = shared_data / "video" / "openpose_examples_media_video.avi"
    marks = json.loads((shared_data / "video" / "openpose_examples_media_video_mediapipe.json").read_text())
    targets = targets_from_mediapipe(marks["landmark_names"], marks["frames"][FRAME],
                                     camera=Camera.default(*VIDEO_SIZE))
    missing = [j for j in JOINTS if j not in targets]
    assert not missing, f"frame {FRAME}: MediaPipe does not see {missing}"
    return video, {j: np.array(targets[j]) for j in JOINTS}


@pytest.fixture(scope="module")
def handles_lab(lab_for, street):
    lab = lab_for(NOTEBOOK)
    link = lab.root_dir / "street.avi"
    if not link.exists():
        os.symlink(street[0], link)
    return lab


@pytest.fixture
def browser_context(playwright, tmp_path):
    """At 1366×768, the smallest screen issue 16 asks the editor to fit."""
    from . import harness
    context = harness.launch_chromium(playwright, tmp_path / "chromium-profile", viewport=VIEWPORT)
    yield context
    context.close()


# --------------------------------------------------------------------------- pixels


def to_display(uv_video):
    """Video pixels → the editor's 960×540 copy (pixel edges scale: camera.py's convention)."""
    return (np.asarray(uv_video, float) + 0.5) * DISPLAY_SIZE[0] / VIDEO_SIZE[0] - 0.5


def to_video(uv_display):
    return (np.asarray(uv_display, float) + 0.5) * VIDEO_SIZE[0] / DISPLAY_SIZE[0] - 0.5


class Stage:
    """The canvas's image on the page: image pixels ↔ CSS pixels, from its bounding box."""

    def __init__(self, page):
        self.page = page
        self.locator = output_area(page).locator(".hc-stage").first
        self.box = self.locator.bounding_box()

    def css(self, uv_display):
        u, v = uv_display
        b = self.box
        return (b["x"] + (u + 0.5) * b["width"] / DISPLAY_SIZE[0], b["y"] + (v + 0.5) * b["height"] / DISPLAY_SIZE[1])

    def display(self, xy):
        x, y = xy
        b = self.box
        return np.array([(x - b["x"]) * DISPLAY_SIZE[0] / b["width"] - 0.5,
                         (y - b["y"]) * DISPLAY_SIZE[1] / b["height"] - 0.5])


_HANDLES_JS = """() => Array.from(document.querySelectorAll('.hc-handle'), g => ({
  name: g.dataset.name, u: g.dataset.u === undefined ? null : +g.dataset.u,
  v: g.dataset.v === undefined ? null : +g.dataset.v,
  tu: g.dataset.tu === undefined ? null : +g.dataset.tu, tv: g.dataset.tv === undefined ? null : +g.dataset.tv,
  target: g.classList.contains('hc-has-target')}))"""

#: A point of the handle's circle that the pointer hits first (other handles may cover part of it).
_GRAB_JS = """([name, r]) => {
  const g = Array.from(document.querySelectorAll('.hc-handle')).find(h => h.dataset.name === name);
  const c = g.querySelector('circle').getBoundingClientRect();
  const cx = c.left + c.width / 2, cy = c.top + c.height / 2;
  for (const [dx, dy] of [[0, 0], [r, 0], [-r, 0], [0, r], [0, -r], [r, r], [-r, -r], [r, -r], [-r, r]]) {
    const hit = document.elementFromPoint(cx + dx, cy + dy);
    if (hit && g.contains(hit)) return {x: cx + dx, y: cy + dy, cx, cy};
  }
  return null;
}"""

_DEPTH_JS = """() => Array.from(document.querySelectorAll('.hc-depth line.hc-dbone'), l => ({
  preview: l.classList.contains('hc-preview'), xy: ['x1', 'y1', 'x2', 'y2'].map(a => +l.getAttribute(a))}))"""


#: The stages of one handle move, in order: (label, from event, to event), events as
#: :func:`move_breakdown` names them (``page:`` the canvas's trace and the page's websocket
#: log, ``kernel:`` the notebook's profile, epoch ms all, one clock: the same machine).  A
#: move's image ends either on the canvas's draft layer (decoded, drawn, the next animation
#: frame) or, where the page cannot decode it there, in the ``<img>`` (its ``load``).
STAGES = (
    ("page: pointermove → comm message sent", "move", "send"),
    ("page → kernel: message in the kernel's handler", "send", "recv"),
    ("kernel: the fit (`DragFit.move` via `Handles.drag`)", "fit_start", "fit_end"),
    ("kernel: fit done → render job starts (the render thread's queue)", "fit_end", "render_start"),
    ("kernel: video frame + FK + mesh render + read back + blend", "render_start", "composed"),
    ("kernel: JPEG encode", "composed", "jpeg"),
    ("kernel: JPEG → its message to ZMQ (with the handles and the top view; the IOPub thread)", "jpeg", "zmq"),
    ("ZMQ → page: the message's websocket frame in the page (JupyterLab's server, the browser)", "zmq", "ws"),
    ("page: websocket frame → the canvas's `change:value` (JupyterLab, ipywidgets)", "ws", "value"),
    ("page: decoded (WebCodecs `ImageDecoder`, off the main thread)", "value", "decoded"),
    ("page: drawn on the canvas's draft layer", "decoded", "drawn"),
    ("page: drawn → the next animation frame (the frame that shows it)", "drawn", "shown"),
    ("page: blob → `<img>` `load` (an image not drawn on the layer)", "value", "load"),
)


def move_breakdown(moves_page: list[dict], kernel: list[dict], loads: list[dict], ws: list[dict]) -> list[dict]:
    """Per pointer move of a drag: the time stamp of each stage's events (epoch ms).

    ``moves_page`` is the canvas's ``window.__hcTrace``, ``kernel`` the notebook's
    ``PROFILE``, ``loads`` the harness's image loads, ``ws`` the page's websocket log (epoch
    ms all).  A move is followed to the first image on screen after it (what the test's
    latency measures): the next animation frame after a draw on the draft layer, or an
    ``<img>`` ``load``; the kernel's events of that move are matched by the drag message's
    ``seq``, the image's page events by its number (``n``) or blob address, its message by
    its size.  Moves whose chain cannot be followed (coalesced away) are left out.
    """
    out = []
    sends = [e for e in moves_page if e["ev"] == "send"]
    values = [e for e in moves_page if e["ev"] == "value"]
    ends = sorted([(e["t"], "shown", e) for e in moves_page if e["ev"] == "shown"]
                  + [(e["t"], "load", e) for e in loads], key=lambda x: x[0])
    canvas_comm = next((w.get("comm") for w in ws if w.get("kind") == "figure"), None)
    frames = [w for w in ws if w.get("comm") == canvas_comm and w.get("method") == "update" and not w.get("out")]

    def first(events, ev, after, **match):
        return next((e for e in events if e["ev"] == ev and e["t"] >= after
                     and all(e.get(k) == v for k, v in match.items())), None)

    for m in (e for e in moves_page if e["ev"] == "move"):
        send = next((e for e in sends if e["t"] >= m["t"]), None)
        end = next((x for x in ends if x[0] >= m["t"]), None)
        if send is None or end is None or send["final"]:
            continue
        t_end, kind, end_ev = end
        if kind == "shown":
            value = next((e for e in values if e.get("n") == end_ev["n"]), None)
        else:
            value = next((e for e in values if e.get("src") == end_ev["src"]), None)
        recv = first(kernel, "recv", send["t"] - 1000, seq=send["seq"])
        if value is None or recv is None:
            continue
        fit_start = first(kernel, "fit_start", recv["t"])
        fit_end = first(kernel, "fit_end", recv["t"])
        start = next((e for e in kernel if e["ev"] == "render_start" and e["seq"] >= send["seq"]), None)
        if None in (fit_start, fit_end, start):
            continue
        composed, jpeg = first(kernel, "composed", start["t"]), first(kernel, "jpeg", start["t"])
        if composed is None or jpeg is None:
            continue
        zmq = next((e for e in kernel if e["ev"] == "zmq_sent" and e["t"] >= jpeg["t"]
                    and e["bytes"] >= value["bytes"]), None)
        frame = next((w for w in reversed(frames) if w["t"] <= value["t"] and w["bytes"] >= value["bytes"]), None)
        if zmq is None or frame is None:
            continue
        chain = {"move": m["t"], "send": send["t"], "recv": recv["t"], "fit_start": fit_start["t"],
                 "fit_end": fit_end["t"], "render_start": start["t"], "composed": composed["t"],
                 "jpeg": jpeg["t"], "zmq": zmq["t"], "ws": frame["t"], "value": value["t"], "end": t_end,
                 "kind": kind, "jpeg_bytes": value["bytes"], "message_bytes": frame["bytes"]}
        if kind == "shown":
            for ev in ("decoded", "drawn"):
                e = first(moves_page, ev, value["t"], n=value["n"])
                chain[ev] = e["t"] if e else None
            chain["shown"] = t_end
            if chain["decoded"] is None or chain["drawn"] is None:
                continue
        else:
            chain["load"] = t_end
        figure = first(moves_page, "figure_frame", send["t"], seq=send["seq"])
        drawn = first(moves_page, "figure", send["t"], seq=send["seq"])
        chain.update(figure=figure["t"] if figure else None, figure_drawn=drawn["t"] if drawn else None)
        out.append(chain)
    return out


#: Installed before JupyterLab's scripts: every websocket message the page receives, with its
#: epoch ms (when the page's main thread got it), size, and (v1 kernel protocol) its
#: ``msg_type`` and comm method / custom message type: where the kernel → page time goes.
_WS_JS = r"""(() => {
  if (window.__hcWs) return;
  const log = window.__hcWs = [];
  const Orig = window.WebSocket, dec = new TextDecoder();
  const part = (buf, offsets, i) => {
    try { return JSON.parse(dec.decode(new Uint8Array(buf, offsets[i], offsets[i + 1] - offsets[i]))); }
    catch (e) { return null; }
  };
  function describe(data) {
    if (!(data instanceof ArrayBuffer) || data.byteLength < 16) return {};
    const dv = new DataView(data), n = Number(dv.getBigUint64(0, true));
    if (n < 6 || n > 64) return {};
    const offsets = []; for (let i = 1; i <= n; i++) offsets.push(Number(dv.getBigUint64(8 * i, true)));
    offsets.push(data.byteLength);
    const header = part(data, offsets, 1), content = part(data, offsets, 4);
    const d = content && content.data;
    return {msg_type: header && header.msg_type, method: d && d.method, comm: content && content.comm_id,
            kind: d && d.content && d.content.type, keys: d && d.state ? Object.keys(d.state).join(',') : undefined};
  }
  window.WebSocket = function (...args) {
    const ws = new Orig(...args);
    ws.addEventListener('message', (e) => {
      const t = performance.timeOrigin + performance.now();
      const bytes = e.data.byteLength !== undefined ? e.data.byteLength : String(e.data).length;
      log.push(Object.assign({t, bytes}, describe(e.data)));
      if (log.length > 20000) log.splice(0, 10000);
    });
    const send = ws.send.bind(ws);
    ws.send = (data) => {
      const bytes = data.byteLength !== undefined ? data.byteLength : String(data).length;
      log.push(Object.assign({t: performance.timeOrigin + performance.now(), bytes, out: true}, describe(data)));
      return send(data);
    };
    return ws;
  };
  window.WebSocket.prototype = Orig.prototype;
  Object.assign(window.WebSocket, {CONNECTING: 0, OPEN: 1, CLOSING: 2, CLOSED: 3});
})();"""


def handles(page) -> dict:
    return {h["name"]: h for h in page.evaluate(_HANDLES_JS)}


def wait_answered(page, timeout=WAIT_S):
    """Until the kernel has answered every handle move the page sent (``data-seq`` ≥ ``data-sent``)."""
    page.wait_for_function(
        "() => { const s = document.querySelector('.hc-svg'); return s && +(s.dataset.seq || -1) >= "
        "+(s.dataset.sent || -1); }", timeout=timeout * 1000)


def install_move_clock(page):
    page.evaluate("""() => { if (window.__hcMoves) return; window.__hcMoves = [];
      document.addEventListener('pointermove', e => window.__hcMoves.push(performance.now()), true); }""")


def last_move(page) -> float:
    return page.evaluate("() => window.__hcMoves[window.__hcMoves.length - 1]")


#: Until the first image on screen after the pointer move at ``moveAt`` (``performance.now()``):
#: drawn on the canvas's draft layer (a drag's image, decoded there) and the next animation
#: frame begun (the frame that shows it), or, for an image the layer did not take, the
#: ``<img>``'s ``load`` (and the harness's decode and hash of it, as ``wait_image_change``).
_WAIT_SHOWN_JS = """async ([moveAt, prevSrc, timeoutMs]) => {
  const h = window.__humocap, t0 = performance.now(), origin = performance.timeOrigin;
  const img = document.querySelector('.hc-stage img.hc-image');
  const sleep = ms => new Promise(r => setTimeout(r, ms));
  for (;;) {
    const shown = (window.__hcTrace || []).find(e => e.ev === 'shown' && e.t - origin >= moveAt);
    if (shown) return {kind: 'layer', ms: shown.t - origin - moveAt, n: shown.n};
    if (img && img.src && img.src !== prevSrc) {
      const rec = h.loads.find(r => r.src === img.src);
      if (rec && rec.t_load >= moveAt && rec.t_decoded !== null && rec.sha256 !== null)
        return {kind: 'img', ms: rec.t_load - moveAt, src: rec.src};
    }
    if (performance.now() - t0 > timeoutMs) return {timeout: true};
    await sleep(2);
  }
}"""


def wait_shown(page, img, previous_src, moved_at, timeout=WAIT_S) -> dict:
    """``{"kind": "layer" | "img", "ms": pointer move → on screen}`` for the move at ``moved_at``."""
    res = page.evaluate(_WAIT_SHOWN_JS, [moved_at, previous_src, timeout * 1000])
    if res.get("timeout"):
        raise HarnessError(f"no new image on screen within {timeout:.0f} s of the pointer move\n"
                           f"{page.humocap_log.summary()}")
    return res


def drag(page, stage, name, drop_display, latencies, grabs_missed, shown_kinds):
    """Press ``name``'s handle, move it in STEPS pointer moves so that its centre ends on
    ``drop_display`` (display pixels), each move waiting for a new image on screen and timed
    (pointer move → the next animation frame after that image is drawn on the canvas's draft
    layer, or its ``<img>`` ``load``; both in the page); release.  A press that grabbed another
    handle (the handles moved between finding the point and pressing it) is let go and
    tried again, and noted in ``grabs_missed``."""
    for _ in range(3):
        grab = page.evaluate(_GRAB_JS, [name, 4])
        assert grab is not None, f"the handle of {name} is covered by others everywhere"
        offset = np.array([grab["x"] - grab["cx"], grab["y"] - grab["cy"]])
        start = np.array([grab["x"], grab["y"]])
        page.mouse.move(*start)
        page.mouse.down()
        # the page picks the handle under the pointer at the press: if the handles moved
        # between the look above and the press (a late update), that is another one
        held = page.evaluate("() => { const g = document.querySelector('.hc-handle.hc-sel'); "
                             "return g ? g.dataset.name : null; }")
        if held == name:
            break
        page.mouse.up()
        grabs_missed.append((name, held))
        page.wait_for_timeout(300)
    else:
        raise AssertionError(f"pressing {name}'s handle grabbed {held!r}, three times: {grabs_missed}")
    end = np.array(stage.css(drop_display)) + offset
    img = image(page)
    for k in range(1, STEPS + 1):
        previous = img.get_attribute("src")
        # along the line, bowed 8 CSS px upwards: every move moves the handle (and the image
        # changes) even when it is already near its drop point
        page.mouse.move(*(start + (end - start) * k / STEPS + np.array([0.0, -8.0]) * math.sin(math.pi * k / STEPS)))
        res = wait_shown(page, img, previous, last_move(page))
        latencies.append(res["ms"])
        shown_kinds.append(res["kind"])
    page.mouse.up()
    wait_answered(page)
    return end - offset                     # where the handle's centre was dropped (CSS)


def run_new_cell(page, code: str) -> dict:
    """Add a code cell at the end of the notebook and run it; return the notebook state."""
    page.evaluate("""async (code) => {
      const app = window.jupyterapp, nb = app.shell.currentWidget.content;
      const n = nb.widgets.length;
      nb.model.sharedModel.insertCell(n, {cell_type: 'code', source: code});
      nb.activeCellIndex = n;
      await app.commands.execute('notebook:run-cell');
    }""", code)
    return wait_kernel_idle(page, WAIT_S)


def frame_label(page):
    return html_widget(page, rf"^\s*\d+ / {N_FRAMES - 1} · ")


def in_viewport(box) -> bool:
    return (box is not None and box["x"] >= 0 and box["y"] >= 0 and box["x"] + box["width"] <= VIEWPORT[0] + 1
            and box["y"] + box["height"] <= VIEWPORT[1] + 1)


def projected_joints(keys_path: Path) -> dict:
    """The key's joints projected by the key file's camera (video pixels), computed here."""
    ks = load(keys_path)
    pose = ks[FRAME]
    _, tf = forward_kinematics(ks.skeleton, pose.root_position, pose.rotations)
    cam = Camera.from_dict(ks.camera)
    uv = cam.project(tf[:, :3, 3])
    return {j: uv[ks.skeleton.index(j)] for j in JOINTS}


# --------------------------------------------------------------------------- the test


RESULTS = Path(os.environ.get("HUMOCAP_BROWSER_RESULTS", Path(__file__).resolve().parents[2] / "benchmarks"
                             / "RESULTS.md"))
SECTION = "## Browser: handle drag → composited image (commsOverSubshells: {comms})"


def _row(label: str, d: list[float]) -> str:
    return f"| {label} | {len(d)} | {statistics.median(d):.1f} | {percentile(d, 90):.1f} |"


def record_latency(page, comms: str, latencies: list[float], load_before, load_after, chains: list[dict],
                   handle_bytes: list[int], shown_kinds: list[str]) -> None:
    browser = page.context.browser
    on_layer = shown_kinds.count("layer")
    body = [
        (f"Run {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())} by `pytest tests/browser/test_handles_browser.py` "
         "(every run of the test, CI's included, rewrites this section)."),
        "",
        (f"Machine: {platform.machine()}, {os.cpu_count()} CPUs, load average {load_before[0]:.2f} before the drags, "
         f"{load_after[0]:.2f} after; Chromium {browser.version if browser else '?'} (headless); "
         f"JupyterLab's `commsOverSubshells` `{comms}`."),
        "",
        (f"Workload: `PoseEditor` on frame {FRAME} of the street clip (1280×720, shown at 960 px), mesh view; "
         f"{len(JOINTS)} joint handles dragged by the mouse onto the MediaPipe landmarks, a few pointer moves "
         "each, each move waiting for its image (the fit, the render, the JPEG and JupyterLab's round trip). "
         "Each time is in the page (`performance.now()`), from the `pointermove` to the new composited image "
         "on screen: during a drag the canvas decodes the image (WebCodecs) and draws it on its draft layer, "
         "and the time ends at the next animation frame after that draw (the frame that shows it); an image "
         "the layer does not take goes to the `<img>`, and the time ends at its `load`. "
         f"Here {on_layer} of the {len(shown_kinds)} moves ended on the layer, {len(shown_kinds) - on_layer} "
         "at an `<img>` `load`."),
        "",
        "| pointer move → composited image on screen | n | median ms | p90 ms | min ms | max ms | target |",
        "|---|---:|---:|---:|---:|---:|---|",
        (f"| handle drag | {len(latencies)} | {statistics.median(latencies):.1f} | {percentile(latencies, 90):.1f} | "
         f"{min(latencies):.1f} | {max(latencies):.1f} | ≤ {LATENCY_TARGET_MS:.0f} ms median: "
         f"{'PASS' if statistics.median(latencies) <= LATENCY_TARGET_MS else 'FAIL'} |"),
    ]
    body += ["", (f"Where the time goes ({len(chains)} of the {len(latencies)} moves followed through the page's "
                  "and the kernel's time stamps, one clock; median ms of each stage over the moves that have it; "
                  "the stages run one after the other, so their medians add up to about the whole):"), "",
             "| stage | n | median ms | p90 ms |", "|---|---:|---:|---:|"]
    for label, a, b in STAGES:
        d = [c[b] - c[a] for c in chains if c.get(a) is not None and c.get(b) is not None]
        if d:
            body.append(_row(label, d))
    total = [c["end"] - c["move"] for c in chains]
    body.append(_row("**pointermove → on screen** (the moves followed)", total))
    fc = [c for c in chains if c["figure"] is not None and c["figure_drawn"] is not None]
    if fc:
        body += ["", (f"The browser's stick figure ({len(fc)} moves; the same moves, the same first stages up "
                      "to the fit):"), "", "| stage | n | median ms | p90 ms |", "|---|---:|---:|---:|"]
        body += [_row("kernel → page: the figure message, handles and bones drawn",
                      [c["figure_drawn"] - c["fit_end"] for c in fc]),
                 _row("page: drawn → the next animation frame", [c["figure"] - c["figure_drawn"] for c in fc]),
                 _row("**pointermove → figure on screen** (the next animation frame after the draw)",
                      [c["figure"] - c["move"] for c in fc])]
    if chains:
        body += ["", (f"- payload per move: the JPEG {statistics.median([c['jpeg_bytes'] for c in chains]) / 1024:.0f} "
                      "KiB, a binary buffer of one comm message of "
                      f"{statistics.median([c['message_bytes'] for c in chains]) / 1024:.1f} KiB that also carries the "
                      f"handles ({statistics.median(handle_bytes) / 1024:.1f} KiB of JSON) and the top view."
                      if handle_bytes else "- payload: no handles message seen.")]
    write_results_section(RESULTS, SECTION.format(comms=comms), body)


def test_drag_twelve_handles_onto_the_landmarks_flip_and_reload(handles_lab, street, comms, page,
                                                              browser_metrics, stopwatch):
    _, landmarks = street
    keys_path = handles_lab.root_dir / KEYS_FILE
    assert not keys_path.exists()

    page.add_init_script(_WS_JS)
    open_nb(page, handles_lab, NOTEBOOK.name)
    state = run_all_cells(page, timeout=180)
    assert state["stderr"] == [], state["stderr"]
    img = image(page)
    expect(img).to_have_attribute("src", re.compile(r"^blob:"), timeout=WAIT_S * 1000)
    expect(frame_label(page)).to_contain_text(f"{FRAME} / {N_FRAMES - 1}", timeout=WAIT_S * 1000)
    page.wait_for_function(f"() => document.querySelectorAll('.hc-handle').length >= {len(JOINTS)}",
                           timeout=WAIT_S * 1000)
    kernel_said = output_area(page).filter(has_text="handles editor ready").inner_text(timeout=WAIT_S * 1000)
    browser_metrics(kernel_said.strip())

    # -- 1. the frame and the flip control together on a 1366×768 screen
    stage_loc = output_area(page).locator(".hc-stage").first
    stage_loc.scroll_into_view_if_needed()
    page.wait_for_timeout(300)
    flip_button = button(page, "Flip depth")
    assert in_viewport(stage_loc.bounding_box()), stage_loc.bounding_box()
    assert in_viewport(flip_button.bounding_box()), (stage_loc.bounding_box(), flip_button.bounding_box())
    output_area(page).locator(".hc-sites input").uncheck()       # joints only: sites sit on them

    # -- 2. twelve drags onto the landmarks
    stage = Stage(page)
    assert stage.box["width"] < DISPLAY_SIZE[0], "the image is scaled in the page (the mapping is tested)"
    install_move_clock(page)
    page.evaluate("() => { window.__hcTrace = []; }")            # the canvas's events (the breakdown)
    latencies: list[float] = []
    load_before = os.getloadavg()
    dropped = {}
    grabs_missed: list[tuple[str, str | None]] = []
    shown_kinds: list[str] = []
    ab = bool(os.environ.get("HUMOCAP_DRAG_AB"))                 # a profile: every other drag via the <img>
    for n, name in enumerate(JOINTS, start=1):
        if ab:
            page.evaluate("v => { window.__hcNoLayer = v; }", n % 2 == 0)
        css = drag(page, stage, name, to_display(landmarks[name]), latencies, grabs_missed, shown_kinds)
        dropped[name] = to_video(stage.display(css))              # where it went, as the page drew it
        # the release's last update (the status line, after its image and handles): nothing
        # on the page moves any more when the next handle is looked for
        expect(html_widget(page, rf"^\s*1 key · {n} targets? · RMS")).to_have_count(1, timeout=WAIT_S * 1000)
    browser_metrics(f"comms {comms}: presses that grabbed another handle (tried again): {grabs_missed or 'none'}")
    load_after = os.getloadavg()
    median, p90 = statistics.median(latencies), percentile(latencies, 90)
    browser_metrics(f"comms {comms}: pointer move -> new composited image over {len(latencies)} moves "
                    f"({len(JOINTS)} drags): median {median:.1f} ms (target {LATENCY_TARGET_MS:.0f}), "
                    f"p90 {p90:.1f} ms, max {max(latencies):.1f} ms; load average {load_before[0]:.2f} "
                    f"before, {load_after[0]:.2f} after")
    print(f"\ndrag latency (comms {comms}): median {median:.1f} ms, p90 {p90:.1f} ms, n {len(latencies)}")
    state = run_new_cell(page, "dump_profile()")                 # the kernel's time stamps, to a file
    assert state["errors"] == [], state["errors"]
    stage_loc.scroll_into_view_if_needed()                        # the new cell scrolled the notebook
    page.wait_for_timeout(300)
    kernel_events = json.loads((handles_lab.root_dir / "drag_profile.json").read_text())
    page_events = page.evaluate("() => window.__hcTrace")
    loads = page.evaluate("() => window.__humocap.loads.map(r => ({src: r.src, t: performance.timeOrigin + r.t_load}))")
    ws = page.evaluate("() => window.__hcWs || []")
    chains = move_breakdown(page_events, kernel_events, loads, ws)
    if os.environ.get("HUMOCAP_DRAG_DUMP"):        # the raw time stamps, for a closer look
        Path(f"{os.environ['HUMOCAP_DRAG_DUMP']}-{comms}.json").write_text(json.dumps(
            {"page": page_events, "kernel": kernel_events, "loads": loads, "latencies": latencies,
             "ws": ws, "load_before": load_before, "kinds": shown_kinds,
             "load_after": load_after}))
    assert len(chains) >= len(latencies) // 2, f"only {len(chains)} of {len(latencies)} moves followed"
    handle_bytes = [e["bytes"] for e in kernel_events if e["ev"] == "handles_sent"]
    record_latency(page, comms, latencies, load_before, load_after, chains, handle_bytes, shown_kinds)
    if os.environ.get("HUMOCAP_SCREENSHOT"):      # the README's picture: the editor after the twelve drags
        page.screenshot(path=os.environ["HUMOCAP_SCREENSHOT"], timeout=30_000)

    wait_for_json(keys_path, WAIT_S, lambda d: any(k["frame"] == FRAME and set(k.get("targets", {})) == set(JOINTS)
                                                   for k in d["keys"]), f"the key of {FRAME} with twelve targets")
    ks = load(keys_path)
    targets = ks.targets(FRAME)
    assert set(targets) == set(JOINTS)
    for name in JOINTS:
        assert np.hypot(*(np.array(targets[name].uv) - dropped[name])) < 0.05, name   # stored as dropped
        assert np.hypot(*(dropped[name] - landmarks[name])) < 2.0, name              # dropped on the landmark
    joints = projected_joints(keys_path)
    res = np.array([np.hypot(*(joints[j] - dropped[j])) for j in JOINTS])
    rms = float(np.sqrt(np.mean(res ** 2)))
    browser_metrics(f"comms {comms}: model joints vs drop points, RMS {rms:.2f} px (video pixels), worst "
                    f"{JOINTS[int(res.argmax())]} {res.max():.2f} px")
    assert rms <= RMS_BUDGET_PX, {j: round(float(r), 2) for j, r in zip(JOINTS, res)}
    shown = handles(page)                                          # the handles agree with the file
    for j in JOINTS:
        assert np.hypot(*(to_video([shown[j]["u"], shown[j]["v"]]) - joints[j])) < 0.1, j
        assert shown[j]["target"]
    expect(html_widget(page, r"^\s*1 key · 12 targets · RMS")).to_have_count(1, timeout=WAIT_S * 1000)

    # -- 3. flip a limb: the top view changes, the pixels do not
    flipped = None
    for end in ("l_ankle", "r_ankle", "l_knee", "r_knee", "l_wrist", "r_wrist", "l_elbow", "r_elbow"):
        grab = page.evaluate(_GRAB_JS, [end, 4])
        if grab is None:
            continue
        page.mouse.click(grab["x"], grab["y"])                     # selects it: its limb goes to "limb"
        label = output_area(page).locator(".hc-dlabel")
        try:
            expect(label).not_to_have_text(re.compile(r"^seen from above$"), timeout=WAIT_S * 1000)
            page.wait_for_function("() => /dashed|no exact/.test(document.querySelector('.hc-dlabel').textContent)",
                                   timeout=WAIT_S * 1000)
        except Exception as err:  # noqa: BLE001 - said below if no limb flips
            raise HarnessError(f"no depth preview after picking {end}: {err}") from None
        if "dashed" in (label.text_content() or ""):
            flipped = (label.text_content() or "").split(":")[0]
            break
    assert flipped is not None, "no limb of the fitted pose has an exact other branch"
    before_uv, before_depth = handles(page), page.evaluate(_DEPTH_JS)
    depth_text = page.evaluate("() => JSON.stringify(Array.from(document.querySelectorAll('.hc-depth line'), "
                               "l => l.getAttribute('x2')))")
    previous = img.get_attribute("src")
    page.keyboard.press("f")
    wait_image_change(page, img, previous, timeout=WAIT_S)
    expect(html_widget(page, f"flipped {flipped}")).to_have_count(1, timeout=WAIT_S * 1000)
    page.wait_for_function("before => JSON.stringify(Array.from(document.querySelectorAll('.hc-depth line'), "
                           "l => l.getAttribute('x2'))) !== before", arg=depth_text, timeout=WAIT_S * 1000)
    after_uv, after_depth = handles(page), page.evaluate(_DEPTH_JS)
    for j in Skeleton.humanoid().joint_names:
        du = abs(after_uv[j]["u"] - before_uv[j]["u"]) + abs(after_uv[j]["v"] - before_uv[j]["v"])
        assert du < 0.05, (j, before_uv[j], after_uv[j])         # the same pixels...
    def solid(lines):
        return [line["xy"] for line in lines if not line["preview"]]

    moved = float(np.abs(np.subtract(solid(after_depth), solid(before_depth))).max())
    assert moved > 1.0, "the top view did not change"             # ... another depth
    browser_metrics(f"comms {comms}: flipped {flipped}: top view moved {moved:.1f} px, handles unchanged")
    wait_for_json(keys_path, WAIT_S, lambda d: any(k["frame"] == FRAME and flipped in k.get("branches", {})
                                                   for k in d["keys"]), f"the pinned branch of {flipped}")

    # -- 4. the keyboard on the focused frame
    previous = img.get_attribute("src")
    page.keyboard.press("ArrowRight")
    wait_image_change(page, img, previous, timeout=WAIT_S)
    expect(frame_label(page)).to_contain_text(f"{FRAME + 1} / {N_FRAMES - 1}", timeout=WAIT_S * 1000)
    previous = img.get_attribute("src")
    page.keyboard.press("ArrowLeft")
    wait_image_change(page, img, previous, timeout=WAIT_S)
    expect(frame_label(page)).to_contain_text(f"{FRAME} / {N_FRAMES - 1}", timeout=WAIT_S * 1000)

    # -- 5. reload, run again: the targets are back where they were dropped
    reload_and_reopen(page, handles_lab, NOTEBOOK.name)
    state = run_all_cells(page, timeout=180)
    assert state["errors"] == [] and state["stderr"] == [], state
    # the run ends at the last cell (the notebook is longer by the profile's cell): back to
    # the editor's, which JupyterLab may not draw while it is out of view
    page.evaluate("""async () => { const nb = window.jupyterapp.shell.currentWidget.content;
      const cell = nb.widgets.find(c => c.model.type === 'code'); if (cell) await nb.scrollToCell(cell, 'start'); }""")
    page.wait_for_function(f"() => document.querySelectorAll('.hc-handle.hc-has-target').length === {len(JOINTS)}",
                           timeout=WAIT_S * 1000)
    output_area(page).locator(".hc-stage").first.scroll_into_view_if_needed()
    shown = handles(page)
    for j in JOINTS:
        assert np.hypot(*(to_video([shown[j]["tu"], shown[j]["tv"]]) - dropped[j])) < 0.02, j
    expect(frame_label(page)).to_contain_text(f"{FRAME} / {N_FRAMES - 1} · ", timeout=WAIT_S * 1000)

    # -- 6. close it from a cell: greyed out, says so, ignores the mouse
    state = run_new_cell(page, "editor.close()")
    assert state["errors"] == [], state["errors"]
    veil = output_area(page).locator(".hc-veil").first
    expect(veil).to_be_visible(timeout=WAIT_S * 1000)
    expect(veil).to_have_text(CLOSED_NOTICE)
    expect(output_area(page).locator(".hc-root.hc-closed")).to_have_count(1)
    expect(html_widget(page, re.escape(CLOSED_NOTICE))).to_have_count(1, timeout=WAIT_S * 1000)

    assert page.humocap_log.offsite_requests == []
    assert page.humocap_log.errors == [], page.humocap_log.errors
    assert notebook_state(page)["errors"] == []
    assert median < LATENCY_BUDGET_MS, f"median pointer move -> image {median:.0f} ms"
    browser_metrics(f"whole test {stopwatch():.1f} s")
