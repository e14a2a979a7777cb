"""Real-time replay in a real JupyterLab and a real (headless) Chromium.

``replay.ipynb`` encodes three previews at 640 px wide (:func:`humocap.widgets.replay.build_preview`
of :func:`humocap.overlay.export_overlay`, H.264) and shows each in a
:class:`~humocap.widgets.replay.ReplayPlayer`: the demo clip (25 fps) in the mesh view, the
real street clip (50 fps) in the skeleton and the mesh view. The test plays each in the page
as a user's click on the player does, for a few seconds, and counts the *distinct* images the
page presented per second (``requestVideoFrameCallback``, counted by the player itself and
read from its element). Issue 16's targets: >= 20 images/s in the mesh view and >= 25 in the
skeleton view, at 640x360, on this 2-core machine. On pause the player tells the kernel the
frame it stopped on (the notebook writes it to a file): the editor goes on from there.
"""

from __future__ import annotations

import json
import os
import time
from pathlib import Path

import pytest

from .harness import HarnessError, open_notebook, run_all_cells

pytestmark = pytest.mark.browser

NOTEBOOK = Path(__file__).resolve().parent / "replay.ipynb"
SHARED = Path(__file__).resolve().parents[3] / "shared"
TARGETS = {"skeleton": 25.0, "mesh": 20.0}
PLAY_S = 3.0


@pytest.fixture(scope="module")
def replay_lab(lab_for):
    street = SHARED / "data/video/openpose_examples_media_video.avi"
    assert street.is_file(), f"the real street clip is missing: {street} (see ../shared/data/MANIFEST.md)"
    os.environ["HUMOCAP_SHARED"] = str(SHARED)       # read by the notebook's kernel
    return lab_for(NOTEBOOK)


def test_replay_plays_in_real_time_and_reports_where_it_stopped(page, replay_lab, browser_metrics):
    open_notebook(page, replay_lab, NOTEBOOK.name)
    run_all_cells(page, timeout=600)
    players = page.locator("video.humocap-replay")
    labels = [t.strip() for t in page.locator(".replay-label").all_inner_texts()]
    assert len(labels) == 3 and players.count() == 3, labels
    for i, name in enumerate(labels):
        video = players.nth(i)
        video.scroll_into_view_if_needed()
        video.wait_for(state="visible", timeout=30_000)
        ready = time.monotonic() + 60
        while video.evaluate("v => v.readyState") < 3:          # HAVE_FUTURE_DATA
            if time.monotonic() > ready:
                raise HarnessError(f"{name}: the preview did not load "
                                   f"(error: {video.evaluate('v => v.error && v.error.message')})")
            time.sleep(0.1)
        video.evaluate("v => v.play()")
        time.sleep(PLAY_S)
        video.evaluate("v => v.pause()")
        box = video.locator("xpath=..")
        deadline = time.monotonic() + 10
        while box.get_attribute("data-rate") is None and time.monotonic() < deadline:
            time.sleep(0.05)
        rate = float(box.get_attribute("data-rate") or 0)
        presented = int(box.get_attribute("data-presented") or 0)
        view = name.split("-", 1)[1]
        browser_metrics(f"replay {name}: {rate:.1f} distinct images/s ({presented} presented)")
        assert rate >= TARGETS[view], f"{name}: {rate:.1f} distinct images/s ({presented} in {PLAY_S} s), " \
                                      f"target >= {TARGETS[view]}"
        stopped = replay_lab.root_dir / f"replay-{name}.json"
        deadline = time.monotonic() + 20
        while not stopped.exists() and time.monotonic() < deadline:
            time.sleep(0.05)
        assert stopped.exists(), f"{name}: the kernel was not told where the replay stopped"
        frame = json.loads(stopped.read_text())["frame"]
        fps = float(box.evaluate("el => el.dataset.fps"))
        assert 0.5 * PLAY_S * fps <= frame <= 1.5 * PLAY_S * fps, \
            f"{name}: stopped on frame {frame} after {PLAY_S} s of play at {fps} fps"
