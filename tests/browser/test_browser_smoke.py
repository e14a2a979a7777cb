"""The harness, proved on a stand-in notebook shaped like the pose editor.

In a real JupyterLab in a real (headless) Chromium: open ``smoke.ipynb`` and run it, press
ArrowRight on the "angle" slider 20 times and check that 20 different images arrive, each
the one its angle should give, and how long each took from key press to ``load``; click
"save" and find the value in the file it writes; reload the page, run the notebook again,
and find a working widget again. Along the way: nothing in the page goes off 127.0.0.1.

It runs twice, with JupyterLab's ``commsOverSubshells`` set to ``"disabled"`` (4.7's
default) and to ``"perCommTarget"`` (4.6's), and checks what each means for a widget: the
page uses the value set; with ``disabled`` every callback runs on the kernel's main thread,
and a slider moved while a cell runs is handled (and its image shown) once the cell ends;
with ``perCommTarget`` callbacks also run on a subshell thread, and that slider move is
handled while the cell still runs.
"""

from __future__ import annotations

import base64
import json
import statistics
import time
from pathlib import Path

import nbformat
import pytest

from .harness import (
    button,
    comms_over_subshells,
    image,
    keep_image_bytes,
    open_notebook,
    percentile,
    press_slider_key,
    reload_and_reopen,
    run_all_cells,
    set_slider_value,
    slider,
    slider_handle,
    slider_readout,
    wait_image_change,
    wait_kernel_idle,
)
from .harness import wait_for_json as wait_for_file

pytestmark = pytest.mark.browser

NOTEBOOK = Path(__file__).resolve().parent / "smoke.ipynb"
PRESSES = 20
#: Generous: the stand-in takes ~20-80 ms here. This catches a broken update path (one
#: image a second, a debounce gone wrong), not a slow machine.
MEDIAN_BUDGET_MS = 1000.0


def tagged_cell(notebook: Path, tag: str) -> dict:
    """Run the code cell tagged ``tag`` in a fresh namespace and return the namespace."""
    nb = nbformat.read(notebook, as_version=4)
    (cell,) = [c for c in nb.cells if tag in c.get("metadata", {}).get("tags", [])]
    namespace: dict = {}
    exec(compile(cell.source, f"{notebook.name}[{tag}]", "exec"), namespace)
    return namespace


def wait_for_json(path: Path, timeout: float, want=lambda data: True) -> dict:
    deadline = time.monotonic() + timeout
    data = None
    while time.monotonic() < deadline:
        if path.exists():
            data = json.loads(path.read_text())
            if want(data):
                return data
        time.sleep(0.05)
    raise AssertionError(f"{path.name} not written as expected within {timeout} s (last: {data})")


#: How long the busy cell sleeps while the slider is moved.
BUSY_S = 4.0
BUSY_CODE = f"""
import json as _json, os as _os, time as _time
def _mark(**d):
    open("busy.json.tmp", "w").write(_json.dumps(d)); _os.replace("busy.json.tmp", "busy.json")
_t0 = _time.time(); _mark(start=_t0); _time.sleep({BUSY_S}); _mark(start=_t0, end=_time.time())
"""


@pytest.fixture(scope="module")
def smoke_lab(lab_for):
    return lab_for(NOTEBOOK)


def start_busy_cell(page, lab) -> None:
    """Run ``BUSY_CODE`` on the notebook's kernel (as a cell would, from the page) and
    return once it has started sleeping."""
    (lab.root_dir / "busy.json").unlink(missing_ok=True)
    page.evaluate("""code => { const k = window.jupyterapp.shell.currentWidget.sessionContext.session.kernel;
                               window.__busy = k.requestExecute({code, store_history: false}).done; }""",
                  BUSY_CODE)
    wait_for_file(lab.root_dir / "busy.json", 30, what="the busy cell to start")


def test_smoke_notebook_in_jupyterlab(smoke_lab, comms, page, browser_metrics, stopwatch):
    render = tagged_cell(NOTEBOOK, "render")["render"]

    # -- open it and run it with JupyterLab's own command (what Run > Run All Cells runs)
    open_notebook(page, smoke_lab, "smoke.ipynb")
    used = comms_over_subshells(page)
    assert used["setting"] == comms and used["manager"] == comms, (
        f"the page does not use commsOverSubshells={comms!r} written to its user settings: {used}")
    state = run_all_cells(page, via="command")
    assert state["stderr"] == []
    ready = stopwatch()
    angle, img, save = slider(page, "angle"), image(page), button(page, "save")
    img.wait_for(state="visible", timeout=30_000)
    assert angle.count() == 1 and save.count() == 1
    assert slider_readout(angle) == "0"

    # -- 20 key presses, 20 new images
    keep_image_bytes(page)
    handle = slider_handle(angle)
    previous = img.get_attribute("src")
    changes = []
    for k in range(1, PRESSES + 1):
        pressed = press_slider_key(page, handle, "ArrowRight")
        change = wait_image_change(page, img, previous, timeout=10, pressed_at=pressed)
        assert change.src != previous, f"press {k}: the src did not change"
        changes.append(change)
        previous = change.src
    assert slider_readout(angle) == str(PRESSES)
    assert len({c.src for c in changes}) == PRESSES
    assert len({c.sha256 for c in changes}) == PRESSES, "some presses showed the same image"
    for k, change in enumerate(changes, 1):
        assert base64.b64decode(change.b64) == render(k), f"press {k}: not the image of {k} deg"

    loads = [c.load_ms for c in changes]
    median, p90 = statistics.median(loads), percentile(loads, 90)
    decoded = statistics.median(c.decoded_ms for c in changes)
    browser_metrics(f"key press -> image load over {PRESSES} presses: median {median:.1f} ms, "
                    f"p90 {p90:.1f} ms, max {max(loads):.1f} ms (decoded: median {decoded:.1f} ms); "
                    f"JupyterLab open + notebook run {ready:.1f} s")
    assert median < MEDIAN_BUDGET_MS, f"median key press -> image {median:.0f} ms"

    # -- save: the kernel writes the slider's value next to the notebook
    saved_path = smoke_lab.root_dir / "smoke_saved.json"
    save.click()
    saved = wait_for_json(saved_path, timeout=10)
    assert saved["angle"] == PRESSES
    # Where the callbacks ran is what the setting decides. With "disabled", on the main
    # thread, always. With "perCommTarget", on a subshell thread -- though not always (seen
    # here: the first message on a comm goes to the main thread, later ones to the subshell,
    # as ipykernel 7 routes them to the loop that last sent on that comm). A widget must cope
    # with both; this checks that each run exercises the path it is meant to.
    threads = saved["callback_threads"]
    assert len(threads) == PRESSES, saved
    off_main = [t for t in threads if t != saved["main_thread"]]
    if comms == "disabled":
        assert off_main == [] and saved["save_thread"] == saved["main_thread"], (
            f"commsOverSubshells is 'disabled', yet widget callbacks ran off the main thread ({saved})")
    else:
        assert off_main, f"commsOverSubshells is {comms!r}, yet no widget callback ran off the main thread ({saved})"
    runs = [[t, 1] for t in threads[:1]]
    for t in threads[1:]:
        if t == runs[-1][0]:
            runs[-1][1] += 1
        else:
            runs.append([t, 1])
    browser_metrics(f"comms {comms}: slider callbacks ran on: " + ", then ".join(f"{t} x{n}" for t, n in runs)
                    + f"; save on {saved['save_thread']}; cells on {saved['main_thread']}")

    # -- a slider move while a cell runs: handled after the cell ("disabled") or during it
    start_busy_cell(page, smoke_lab)
    pressed = press_slider_key(page, handle, "ArrowRight")
    change = wait_image_change(page, img, previous, timeout=BUSY_S + 30, pressed_at=pressed)
    assert base64.b64decode(change.b64) == render(PRESSES + 1)
    busy = wait_for_file(smoke_lab.root_dir / "busy.json", BUSY_S + 30, lambda d: "end" in d, "the busy cell's end")
    wait_kernel_idle(page)
    save.click()
    saved = wait_for_file(saved_path, 10, lambda d: d["angle"] == PRESSES + 1, "the value after the busy cell")
    handled = saved["callback_times"][-1]
    if comms == "disabled":
        assert handled >= busy["end"], (
            f"with commsOverSubshells 'disabled' the slider callback ran {busy['end'] - handled:.2f} s "
            "before the running cell ended")
    else:
        assert busy["start"] <= handled < busy["end"], (
            f"with commsOverSubshells {comms!r} the slider callback did not run while the cell ran "
            f"(callback at {handled - busy['start']:+.2f} s, cell {busy['end'] - busy['start']:.2f} s; {saved})")
    browser_metrics(f"comms {comms}: a slider move during a {BUSY_S:g} s cell was shown "
                    f"{change.load_ms:.0f} ms after the key press (callback at "
                    f"{handled - busy['start']:+.2f} s into the cell, on {saved['callback_threads'][-1]})")

    # -- reload: the outputs are gone (the notebook on disk has none), the kernel is not
    reload_and_reopen(page, smoke_lab, "smoke.ipynb")
    assert image(page).count() == 0
    run_all_cells(page, via="menu")  # Run > Run All Cells, clicked
    angle, img = slider(page, "angle"), image(page)
    img.wait_for(state="visible", timeout=30_000)
    assert slider_readout(angle) == "0"
    keep_image_bytes(page)
    previous = img.get_attribute("src")
    pressed = press_slider_key(page, slider_handle(angle), "ArrowRight")
    change = wait_image_change(page, img, previous, timeout=10, pressed_at=pressed)
    assert base64.b64decode(change.b64) == render(1)
    # typing into the readout works too
    pressed = set_slider_value(page, angle, 90)
    change = wait_image_change(page, img, change.src, timeout=10, pressed_at=pressed)
    assert base64.b64decode(change.b64) == render(90)
    assert slider_readout(angle) == "90"
    button(page, "save").click()
    assert wait_for_json(saved_path, 10, want=lambda d: d["angle"] == 90)["angle"] == 90

    # -- the page never asked for anything off this machine
    assert page.humocap_log.offsite_requests == []
    assert page.humocap_log.errors == []
    browser_metrics(f"whole test {stopwatch():.1f} s")
