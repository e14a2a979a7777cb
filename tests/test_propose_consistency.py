"""The editor's Propose and the check see the same detection of a frame (issue 11).

On the street clip, frame 90's left wrist is 37–45 px apart between a single-image detection
and the tracker's (its region from frame 89, One-Euro smoothing): the wrist moves 70 px in
that frame, and the tracker's region leaves it low (MediaPipe's own output agrees with the
fresh one there; over the clip the tracker is the nearer, bench_detect.py).  The check of the
in-betweens measures against the tracker; so Propose on a video frame poses the key from the
tracker's detection too (stored beside the key file, tracked first when it is not), and a
proposed key is not flagged by the check for a disagreement between two detectors."""

from __future__ import annotations

import numpy as np
import pytest
from projection import projected  # tests/ is on sys.path

from humocap.detect import LANDMARK_NAMES, detect_pose, detections_path, load_detections

FRAME = 90
LW = LANDMARK_NAMES.index("LEFT_WRIST")


@pytest.fixture
def ed(street_editor):
    return street_editor


def test_propose_on_a_video_frame_takes_the_tracked_detection_the_check_uses(ed, street_video):
    s = ed.session
    s.go_to(0)
    s.set_key()
    s.go_to(100)
    s.copy_previous_key()
    ed.go_to(FRAME)                                    # as the frame slider does
    assert not detections_path(ed.keys_path).exists()
    ed.propose(wait=True)                              # nothing stored: the tracker runs first
    assert ed.detect_error is None, ed.notice
    assert "tracked now" in ed.notice
    stored = load_detections(detections_path(ed.keys_path), fingerprint=street_video.fingerprint)
    assert stored.covers(range(0, 101))                # the span the check needs
    row = stored.index(FRAME)
    targets = s.keys.targets(FRAME)
    assert targets["l_wrist"].uv == tuple(stored.landmarks[row, LW])
    # a fresh single-image detection of the frame puts the wrist elsewhere (the 37–45 px)
    fresh = detect_pose(street_video[FRAME])
    assert np.hypot(*(fresh.landmarks[LW] - stored.landmarks[row, LW])) > 20.0
    # the check measures the new key against the very targets it was fitted to
    ed.check_in_betweens(wait=True)
    check = ed.check
    i = list(check.frames).index(FRAME)
    at = projected(ed, s.keys[FRAME])
    compared = 0
    for point, target in targets.items():
        j = check.points.index(point)
        if np.isfinite(check.error_px[i, j]):
            assert check.error_px[i, j] == pytest.approx(np.hypot(*(at[point] - np.array(target.uv))), abs=1e-6)
            compared += 1
    assert compared >= 12
    assert not [f for f in check.flags if f.kind == "key_off" and f.frame == FRAME]
    # a second Propose reuses the file: the same detection, no tracking
    ed.detect_progress.observe(lambda change: pytest.fail("the tracker ran again"), "value")
    ed.propose(wait=True)
    assert "from the stored detections" in ed.notice
    assert s.keys.targets(FRAME)["l_wrist"].uv == targets["l_wrist"].uv
