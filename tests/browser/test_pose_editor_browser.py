"""PoseEditor in a real JupyterLab in a real (headless, Debian) Chromium.

``pose_editor.ipynb`` makes ``PoseEditor(demo_video(), "session.humocap.json")``. The test
opens and runs it, then, as a person would:

1. moves the ``l_elbow x°`` slider (labelled "Left elbow · bend −") with the keyboard 20
   times and sees 20 different images
   (the threading trap: with ``commsOverSubshells`` on, ipykernel 7 delivers widget messages
   on a kernel subshell thread; an EGL context belongs to the thread that made it, and a
   render from another thread silently returns the previous image -- which would show here
   as an image that does not change, or one seen before); it times key press -> image ``load``;
2. scrubs the frame slider (arrow keys, then typing a frame number): new image, new frame
   label, and no key made by merely looking at a frame;
3. presses *Set key* and finds the key in ``session.humocap.json``; moves the elbow on that
   key frame (auto-key) and finds the angle it set (radians, under ``euler``);
4. moves on to another frame and picks another interpolation method (view state only);
5. reloads the page, runs the notebook again and finds the session where it was left:
   frame, elbow angle, method, key count.

It runs twice: with JupyterLab's ``commsOverSubshells`` ``"disabled"`` (4.7's default: every
callback on the kernel's main thread) and ``"perCommTarget"`` (4.6's: on a subshell thread).

The latency (median, p90) is written to ``benchmarks/RESULTS.md``, one section per setting,
``## Browser: key press → image loaded (commsOverSubshells: ...)``
(``HUMOCAP_BROWSER_RESULTS`` names another file).
"""

from __future__ import annotations

import base64
import json
import math
import os
import platform
import re
import statistics
import subprocess
import time
from pathlib import Path

import cv2
import numpy as np
import pytest
from playwright.sync_api import expect

from .harness import (
    HarnessError,
    accordion_header,
    button,
    dropdown,
    html_widget,
    image,
    keep_image_bytes,
    listbox,
    open_notebook,
    output_area,
    percentile,
    press_slider_key,
    reload_and_reopen,
    run_all_cells,
    set_slider_value,
    slider,
    slider_handle,
    slider_readout,
    wait_for_json,
    wait_image_change,
    write_results_section,
)

pytestmark = pytest.mark.browser

HERE = Path(__file__).resolve().parent
NOTEBOOK = HERE / "pose_editor.ipynb"
KEYS_FILE = "session.humocap.json"          # beside the notebook, in the server's root
REPO = HERE.parents[1]
RESULTS = Path(os.environ.get("HUMOCAP_BROWSER_RESULTS", REPO / "benchmarks" / "RESULTS.md"))
SECTION = "## Browser: key press → image loaded (commsOverSubshells: {comms})"

PRESSES = 20          # keyboard steps of the elbow slider, one image each
STEP_DEG = 0.5        # the joint sliders' step (PoseEditor: FloatSlider(step=0.5))
SCRUB_PRESSES = 5     # frame slider steps
KEY_FRAME = 60        # typed into the frame readout; "Set key" there
MORE_PRESSES = 6      # elbow steps on KEY_FRAME (auto-key)
#: the l_elbow x slider, by its visible label (humocap.body_terms.axis_terms)
ELBOW = "Left elbow · bend −"
BETWEEN_FRAME = 35    # between the keys: l_elbow x interpolates to -11.75°, off the 0.5° grid
LAST_FRAME = 90       # where the session is left (no key there; the pose holds the last key)
LAST_METHOD = "spline"
N_FRAMES = 120        # the demo clip
FPS = 25

#: Generous (seen here: ~100-250 ms on a loaded 2-core machine). This catches a broken
#: update path (a render per second, a lost wake-up), not a slow machine.
MEDIAN_BUDGET_MS = 2000.0
#: Every wait for the kernel's answer. Long, because a loaded CI machine can stall for
#: seconds; a wait ends as soon as its condition holds, so this costs nothing when all is well.
WAIT_S = 30.0


@pytest.fixture(scope="module")
def demo_clip():
    """Make (or find) the cached demo clip in this process, so the notebook's first run
    does not spend its time encoding a video."""
    from humocap.demo import demo_video

    return demo_video()


@pytest.fixture(scope="module")
def pose_lab(lab_for, demo_clip):
    return lab_for(NOTEBOOK)


@pytest.fixture
def keys_file_on_failure(pose_lab, request):
    """On failure, print what the key-frame file holds (next to the page fixture's evidence)."""
    yield pose_lab.root_dir / KEYS_FILE
    report = getattr(request.node, "rep_call", None)
    if report is None or not report.failed:
        return
    path = pose_lab.root_dir / KEYS_FILE
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
        keys = {k["frame"]: round(elbow_x_deg(k, doc), 6) for k in doc["keys"]}
        print(f"\n{path}: editor {doc.get('editor')}; keys (frame: l_elbow x°) {keys}")
    except Exception as err:  # noqa: BLE001 - evidence for a failure already reported
        print(f"\n{path}: {err!r}")


# --------------------------------------------------------------------------- the page


def frame_label(page):
    """The frame label beside the frame slider: ``"60 / 119 · 2.40 s · key"``."""
    return html_widget(page, rf"^\s*\d+ / {N_FRAMES - 1} · ")


def status_line(page):
    """The status line: ``"2 keys · autosaved 12:34:56"`` (+ warnings)."""
    return html_widget(page, r"^\s*\d+ keys?(\s|$)")


def label_re(frame: int, kind: str) -> re.Pattern:
    return re.compile(rf"^\s*{frame} / {N_FRAMES - 1} · {frame / FPS:.2f} s · {kind}\s*$")


def show_left_arm(page):
    """Pick ``l_elbow`` in the joint dropdown: the editor opens the "Left arm" group."""
    dropdown(page, "joint").select_option("l_elbow")
    handle = slider_handle(slider(page, ELBOW))
    handle.wait_for(state="visible", timeout=WAIT_S * 1000)
    return handle


def open_group(page, title: str, description: str):
    """Open the accordion group ``title`` (click its title bar, unless it is open already)
    and return the handle of its slider ``description``, once shown."""
    header = accordion_header(page, title)
    if "jupyter-widget-Collapse-open" not in (header.locator("xpath=..").get_attribute("class") or ""):
        header.click()
    handle = slider_handle(slider(page, description))
    handle.wait_for(state="visible", timeout=WAIT_S * 1000)
    return handle


def cut_labels(page) -> list[str]:
    """The visible slider labels whose text does not fit (``scrollWidth > clientWidth``)."""
    return output_area(page).locator(".widget-slider label.widget-label").evaluate_all(
        "els => els.filter(e => e.offsetParent !== null && e.scrollWidth > e.clientWidth)"
        ".map(e => e.textContent)")


def readout_of(page, description: str) -> str:
    """A slider's readout; its text even while its accordion group is closed. (d3-format
    writes negative numbers with U+2212 MINUS SIGN: returned as ASCII '-'.)"""
    text = slider(page, description).locator(".widget-readout").text_content() or ""
    return text.strip().replace("\u2212", "-")


def image_pixels(change) -> np.ndarray:
    img = cv2.imdecode(np.frombuffer(base64.b64decode(change.b64), np.uint8), cv2.IMREAD_COLOR)
    assert img is not None, "the image is not a JPEG the browser could have shown"
    return img


def press_and_wait(page, img, handle, key: str, previous_src: str, what: str):
    pressed = press_slider_key(page, handle, key)
    try:
        return wait_image_change(page, img, previous_src, timeout=WAIT_S, pressed_at=pressed)
    except HarnessError as err:
        raise HarnessError(
            f"{what}: no new image after {key}. If the key-frame file (printed below) has the edit, "
            "the render returned the previous image: the threading trap (a render on a thread that "
            f"does not own the GL context). ({err})") from None


# --------------------------------------------------------------------------- the file


def keys_by_frame(doc: dict) -> dict[int, dict]:
    return {k["frame"]: k for k in doc["keys"]}


def elbow_x_deg(key: dict, doc: dict) -> float:
    """The l_elbow x angle of a key, degrees: the entered Euler angle if stored, else
    from the quaternion (a key made from an interpolated pose has no ``euler``)."""
    if "euler" in key:
        return math.degrees(key["euler"]["l_elbow"][0])
    (joint,) = [j for j in doc["skeleton"]["joints"] if j["name"] == "l_elbow"]
    assert joint["euler_order"] == "XYZ"
    w, x, y, z = key["rotations"]["l_elbow"]
    assert abs(y) < 1e-9 and abs(z) < 1e-9, key["rotations"]["l_elbow"]
    return math.degrees(2 * math.atan2(x, w))


# --------------------------------------------------------------------------- results


def machine_line(page, load_before, load_after, kernel_said: str) -> str:
    import ipykernel
    import ipywidgets
    import jupyterlab

    import humocap

    browser = page.context.browser
    chrome = browser.version if browser is not None else "?"
    try:
        rev = subprocess.run(["git", "describe", "--always", "--dirty"], cwd=REPO, capture_output=True,
                             text=True, timeout=10, check=False).stdout.strip() or "?"
    except (OSError, subprocess.SubprocessError):
        rev = "?"
    where = re.search(r"humocap \S+ from (\S+)", kernel_said)   # the kernel's, from the notebook
    if where and Path(where.group(1)) != REPO / "humocap":
        rev += f"; the kernel imported humocap from {where.group(1)}"
    cpus = os.cpu_count()
    usable = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else cpus
    return (f"Machine: {platform.system()} {platform.machine()}, {cpus} CPUs ({usable} usable), "
            f"load average {' / '.join(f'{x:.2f}' for x in load_before)} (1 / 5 / 15 min) before the "
            f"presses, {load_after[0]:.2f} after; Chromium {chrome} "
            f"(headless, --disable-gpu); JupyterLab {jupyterlab.__version__}, ipykernel "
            f"{ipykernel.__version__}, ipywidgets {ipywidgets.__version__}; humocap "
            f"{humocap.__version__} ({rev}); Python {platform.python_version()}.")


def stats_row(what: str, ms: list[float]) -> str:
    return (f"| {what} | {len(ms)} | {statistics.median(ms):.1f} | {percentile(ms, 90):.1f} | "
            f"{min(ms):.1f} | {max(ms):.1f} |")


def record_results(page, comms, joint, decoded, scrub, load_before, load_after, opened_s, kernel_said) -> None:
    body = [
        (f"Run {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())} by "
         "`pytest tests/browser/test_pose_editor_browser.py` (every run of the test, CI's included, "
         "rewrites this section)."),
        "",
        machine_line(page, load_before, load_after, kernel_said),
        "",
        ("Workload: `PoseEditor(demo_video(), \"session.humocap.json\")` in JupyterLab (640×360 view, "
         f"mesh, JPEG), JupyterLab's `commsOverSubshells` set to `{comms}` ("
         + ("widget callbacks on the kernel's main thread" if comms == "disabled" else
            "widget callbacks on a kernel subshell thread")
         + "). One key press at "
         "a time on the focused slider handle, each waiting for its image; the time is from the "
         "`keydown` to the new `<img>`'s `load` event, both `performance.now()` in the page."),
        "",
        "| key press → image loaded | n | median ms | p90 ms | min ms | max ms |",
        "|---|---:|---:|---:|---:|---:|",
        stats_row("`l_elbow x°` slider, ArrowLeft (joint angle)", joint),
        stats_row("`l_elbow x°` slider, to `img.decode()` resolved", decoded),
        stats_row("`frame` slider, ArrowRight (new video frame)", scrub),
        "",
        (f"- all {len(joint)} joint-slider presses gave {len(joint)} different images (SHA-256 of the "
         "bytes shown)."),
        f"- open JupyterLab + run the notebook: {opened_s:.1f} s.",
    ]
    write_results_section(RESULTS, SECTION.format(comms=comms), body)


# --------------------------------------------------------------------------- the test


def test_pose_editor_in_jupyterlab(pose_lab, comms, page, keys_file_on_failure, browser_metrics, stopwatch):
    keys_path = keys_file_on_failure
    assert not keys_path.exists()

    # -- open and run: the editor shows frame 0 of a new session
    open_notebook(page, pose_lab, NOTEBOOK.name)
    state = run_all_cells(page)
    assert state["stderr"] == [], state["stderr"]
    img = image(page)
    img.wait_for(state="visible", timeout=WAIT_S * 1000)
    expect(img).to_have_attribute("src", re.compile(r"^blob:"), timeout=WAIT_S * 1000)
    expect(frame_label(page)).to_have_count(1, timeout=WAIT_S * 1000)
    expect(status_line(page)).to_have_count(1, timeout=WAIT_S * 1000)
    opened_s = stopwatch()
    kernel_said = output_area(page).filter(has_text="pose editor ready").inner_text(timeout=WAIT_S * 1000)
    browser_metrics(kernel_said.strip())
    handle = show_left_arm(page)
    assert readout_of(page, ELBOW) == "0.0"
    assert cut_labels(page) == []                # body-term labels in full (issue 16)

    # -- 1. twenty keyboard steps of the elbow: twenty different images
    keep_image_bytes(page)
    previous = img.get_attribute("src")
    first_hash = page.wait_for_function(
        "src => { const r = window.__humocap.loads.find(r => r.src === src); return r && r.sha256; }",
        arg=previous, timeout=WAIT_S * 1000).json_value()
    load_before = os.getloadavg()
    changes = []
    for k in range(1, PRESSES + 1):
        change = press_and_wait(page, img, handle, "ArrowLeft", previous, f"elbow press {k}")
        changes.append(change)
        previous = change.src
    load_after = os.getloadavg()
    hashes = [c.sha256 for c in changes]
    repeats = [k for k in range(1, PRESSES) if hashes[k] in hashes[:k] or hashes[k] == first_hash]
    assert not repeats, (
        f"presses {[k + 1 for k in repeats]} showed an image seen before: a render returned a "
        "previous image (rendering off the thread that owns the GL context?)")
    assert len(set(hashes)) == PRESSES
    for c in changes:
        assert image_pixels(c).shape == (360, 640, 3)
    after_presses = -STEP_DEG * PRESSES
    assert readout_of(page, ELBOW) == f"{after_presses:.1f}"
    expect(frame_label(page)).to_have_text(label_re(0, "key"), timeout=WAIT_S * 1000)
    expect(status_line(page)).to_contain_text(re.compile(r"^1 key · autosaved"), timeout=WAIT_S * 1000)

    loads = [c.load_ms for c in changes]
    decoded = [c.decoded_ms for c in changes]
    median, p90 = statistics.median(loads), percentile(loads, 90)
    browser_metrics(f"comms {comms}: key press -> image load over {PRESSES} elbow presses: median {median:.1f} ms, "
                    f"p90 {p90:.1f} ms, max {max(loads):.1f} ms; load average {load_before[0]:.2f}; "
                    f"JupyterLab open + notebook run {opened_s:.1f} s")

    doc = wait_for_json(keys_path, WAIT_S, lambda d: len(d["keys"]) == 1 and d["keys"][0].get("euler")
                        and math.isclose(math.degrees(d["keys"][0]["euler"]["l_elbow"][0]), after_presses,
                                         abs_tol=1e-6), f"the key of frame 0 with l_elbow x {after_presses}°")
    assert list(keys_by_frame(doc)) == [0]
    # Only the elbow was touched: every other angle of that key is still exactly 0 and the
    # body where it was. (Checked at the end, so that it does not hide what follows.)
    touched = {name: angles for name, angles in doc["keys"][0]["euler"].items()
               if name != "l_elbow" and any(angles)}
    rest_root = doc["skeleton"]["joints"][0]["offset"]
    if doc["keys"][0]["root_position"] != rest_root:
        touched["root_position"] = doc["keys"][0]["root_position"]

    # -- 2. scrub: arrow keys on the frame slider, then a frame typed into its readout
    frame = slider(page, "frame")
    frame_handle = slider_handle(frame)
    scrub = []
    for f in range(1, SCRUB_PRESSES + 1):
        change = press_and_wait(page, img, frame_handle, "ArrowRight", previous, f"frame press {f}")
        scrub.append(change.load_ms)
        previous = change.src
        assert change.sha256 not in hashes, f"frame {f} shows the image of another frame"
        hashes.append(change.sha256)
        expect(frame_label(page)).to_have_text(label_re(f, "interpolated"), timeout=WAIT_S * 1000)
        assert slider_readout(frame) == str(f)
    pressed = set_slider_value(page, frame, KEY_FRAME)
    change = wait_image_change(page, img, previous, timeout=WAIT_S, pressed_at=pressed)
    previous = change.src
    expect(frame_label(page)).to_have_text(label_re(KEY_FRAME, "interpolated"), timeout=WAIT_S * 1000)
    assert slider_readout(frame) == str(KEY_FRAME)
    # the only key is at 0, and it holds: the elbow shows its angle here too
    assert readout_of(page, ELBOW) == f"{after_presses:.1f}"

    # write the latency now: CI records it even if a later step fails
    record_results(page, comms, loads, decoded, scrub, load_before, load_after, opened_s, kernel_said)

    # -- 3. Set key on this frame, find it in the file; then edit it (auto-key)
    button(page, "Set key").click()
    expect(frame_label(page)).to_have_text(label_re(KEY_FRAME, "key"), timeout=WAIT_S * 1000)
    expect(status_line(page)).to_contain_text(re.compile(r"^2 keys · autosaved"), timeout=WAIT_S * 1000)
    doc = wait_for_json(keys_path, WAIT_S, lambda d: KEY_FRAME in keys_by_frame(d), f"a key at {KEY_FRAME}")
    assert sorted(keys_by_frame(doc)) == [0, KEY_FRAME]
    assert elbow_x_deg(keys_by_frame(doc)[KEY_FRAME], doc) == pytest.approx(after_presses, abs=1e-6)

    for k in range(1, MORE_PRESSES + 1):
        change = press_and_wait(page, img, handle, "ArrowLeft", previous, f"elbow press {k} on {KEY_FRAME}")
        previous = change.src
    final_deg = after_presses - STEP_DEG * MORE_PRESSES
    assert readout_of(page, ELBOW) == f"{final_deg:.1f}"

    def edited(d):
        key = keys_by_frame(d).get(KEY_FRAME)
        return key is not None and "euler" in key and math.isclose(
            math.degrees(key["euler"]["l_elbow"][0]), final_deg, abs_tol=1e-6)

    doc = wait_for_json(keys_path, WAIT_S, edited, f"the key of {KEY_FRAME} with l_elbow x {final_deg}°")
    assert sorted(keys_by_frame(doc)) == [0, KEY_FRAME]
    assert keys_by_frame(doc)[0]["euler"]["l_elbow"][0] == pytest.approx(math.radians(after_presses), abs=1e-12)
    assert keys_by_frame(doc)[KEY_FRAME]["euler"]["l_elbow"][0] == pytest.approx(math.radians(final_deg),
                                                                                 abs=1e-12)

    # -- 4. look at a frame between the two keys (an interpolated angle, off the sliders'
    #       0.5° grid), then leave the session on another frame with another method
    pressed = set_slider_value(page, frame, BETWEEN_FRAME)
    change = wait_image_change(page, img, previous, timeout=WAIT_S, pressed_at=pressed)
    previous = change.src
    # "interpolated" -- unless looking at it made a key: the file below says which, and how
    expect(frame_label(page)).to_have_text(label_re(BETWEEN_FRAME, "(interpolated|key)"), timeout=WAIT_S * 1000)
    pressed = set_slider_value(page, frame, LAST_FRAME)
    change = wait_image_change(page, img, previous, timeout=WAIT_S, pressed_at=pressed)
    expect(frame_label(page)).to_have_text(label_re(LAST_FRAME, "interpolated"), timeout=WAIT_S * 1000)
    dropdown(page, "between keys").select_option(LAST_METHOD)
    doc = wait_for_json(
        keys_path, WAIT_S, lambda d: (d.get("editor") or {}).get("frame") == LAST_FRAME
        and (d.get("editor") or {}).get("method") == LAST_METHOD,
        f"the view state (frame {LAST_FRAME}, method {LAST_METHOD}) after moving to frame {LAST_FRAME} and "
        f"picking {LAST_METHOD} (is it saved only along with a change of the keys?)")
    extra = {f: round(elbow_x_deg(k, doc), 6) for f, k in keys_by_frame(doc).items() if f not in (0, KEY_FRAME)}
    assert not extra, (
        f"looking at frames made keys (frame: l_elbow x°): {extra}; the front end sent back slider values "
        "it had moved onto its step grid, and the editor took them for edits")
    assert sorted(keys_by_frame(doc)) == [0, KEY_FRAME]
    assert doc["editor"]["joint"] == "l_elbow"
    expect(status_line(page)).to_contain_text(re.compile(r"^2 keys · autosaved"), timeout=WAIT_S * 1000)

    # -- 5. reload, run again: where it was left
    reload_and_reopen(page, pose_lab, NOTEBOOK.name)
    assert image(page).count() == 0
    run_all_cells(page)
    img = image(page)
    img.wait_for(state="visible", timeout=WAIT_S * 1000)
    expect(img).to_have_attribute("src", re.compile(r"^blob:"), timeout=WAIT_S * 1000)
    expect(frame_label(page)).to_have_text(label_re(LAST_FRAME, "interpolated"), timeout=WAIT_S * 1000)
    expect(status_line(page)).to_contain_text(re.compile(r"^2 keys\b"), timeout=WAIT_S * 1000)
    assert slider_readout(slider(page, "frame")) == str(LAST_FRAME)
    assert dropdown(page, "between keys").input_value() == LAST_METHOD
    assert dropdown(page, "joint").input_value() == "l_elbow"
    # after the last key the pose holds it
    assert readout_of(page, ELBOW) == f"{final_deg:.1f}"
    # and the restored editor works: back to the key frame, one more step, a new image
    keep_image_bytes(page)
    previous = img.get_attribute("src")
    pressed = set_slider_value(page, slider(page, "frame"), KEY_FRAME)
    change = wait_image_change(page, img, previous, timeout=WAIT_S, pressed_at=pressed)
    expect(frame_label(page)).to_have_text(label_re(KEY_FRAME, "key"), timeout=WAIT_S * 1000)
    handle = open_group(page, "Left arm", ELBOW)
    assert readout_of(page, ELBOW) == f"{final_deg:.1f}"
    change = press_and_wait(page, img, handle, "ArrowLeft", change.src, "elbow press after the reload")
    assert change.sha256 not in hashes
    doc = wait_for_json(keys_path, WAIT_S, lambda d: math.isclose(
        math.degrees(keys_by_frame(d)[KEY_FRAME]["euler"]["l_elbow"][0]), final_deg - STEP_DEG, abs_tol=1e-6),
        "the edit after the reload")
    assert sorted(keys_by_frame(doc)) == [0, KEY_FRAME]

    # -- 6. Suggest key frames: the search runs in a kernel thread while the page stays
    #       live; its candidates fill the "go to" list, and picking one shows that frame
    #       (ipywidgets shows the options' spaces as no-break spaces: \s, not " ")
    button(page, "Suggest key frames").click()
    go_to = listbox(page, "go to")
    expect(go_to.locator("option", has_text=re.compile(r"◆\s+119\s·"))).to_have_count(1, timeout=2 * WAIT_S * 1000)
    candidates = [int(m) for m in re.findall(r"◆\s+(\d+)\s·", " ".join(go_to.locator("option").all_inner_texts()))]
    assert candidates[0] == 0 and candidates[-1] == 119 and candidates == sorted(set(candidates)), candidates
    previous = img.get_attribute("src")
    go_to.select_option(label=go_to.locator("option", has_text=re.compile(r"◆\s+119\s·")).inner_text())
    wait_image_change(page, img, previous, timeout=WAIT_S)
    expect(frame_label(page)).to_have_text(label_re(119, "interpolated"), timeout=WAIT_S * 1000)
    assert slider_readout(slider(page, "frame")) == "119"
    browser_metrics(f"suggest key frames: {len(candidates)} candidates {candidates}")

    # -- every label in full, the longest ones too: the right arm's, the camera and subject's
    open_group(page, "Right arm", "Right shoulder · raise forward −")
    open_group(page, "Camera & subject", "Camera · focal (px)")
    open_group(page, "Segment lengths", "Pelvis (hip width)")
    assert cut_labels(page) == []

    # -- 7. Replay: the preview is built in the kernel, the player takes the frame's place and
    #       plays; paused, the editor is on the frame the player stopped on, its image back
    set_slider_value(page, slider(page, "frame"), 0)
    expect(frame_label(page)).to_have_text(label_re(0, "key"), timeout=WAIT_S * 1000)
    button(page, "Replay").click()
    video = output_area(page).locator("video.humocap-replay")
    expect(video).to_be_visible(timeout=4 * WAIT_S * 1000)
    expect(video.locator("xpath=..")).to_have_attribute("data-playing", "1", timeout=WAIT_S * 1000)
    expect(img).to_be_hidden()
    page.wait_for_timeout(1500)
    video.evaluate("v => v.pause()")
    expect(video).to_be_hidden(timeout=WAIT_S * 1000)
    expect(img).to_be_visible()
    expect(frame_label(page)).not_to_have_text(label_re(0, "key"), timeout=WAIT_S * 1000)
    stopped = int(slider_readout(slider(page, "frame")))
    assert 0 < stopped < N_FRAMES, stopped
    browser_metrics(f"replay: paused on frame {stopped}, "
                    f"{video.locator('xpath=..').get_attribute('data-rate')} images/s")

    # -- the page never asked for anything off this machine, and said nothing alarming
    assert page.humocap_log.offsite_requests == []
    assert page.humocap_log.errors == []
    # -- deferred from step 1
    assert not touched, (
        f"the key of frame 0 changed joints no one touched (radians): {touched}; the front end "
        "sent back slider values it had moved onto its step grid, and the editor took them for edits")

    assert median < MEDIAN_BUDGET_MS, f"median key press -> image {median:.0f} ms"
    browser_metrics(f"whole test {stopwatch():.1f} s")
