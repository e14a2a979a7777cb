"""Triangulated BlazePose detections on the shared four-camera clip (issue 12, the check).

``../shared/data/video/pose2sim_single_person``: four portrait views at 60 fps, 100 frames,
with a Qualisys calibration.  BlazePose (:meth:`humocap.rig.Rig.track`) runs in every view
once per test session (35-80 s on the shared 2-core machine, by its load; the detections are kept in
the session's tmp folder as a plain ``.npz``), then the humanoid's 20 mapped points are
triangulated with the visibility as confidence.

Measured (this machine): median reprojection error 6.7 px over every used view; per view
(used points) cam01 7.1, cam02 5.7, cam03 9.5, cam04 6.3 px.  Pose2Sim's acceptance threshold
is 15 px, its published result on this take 8–18 px per view.  cam03 sees the person from the
side: its right-side landmarks (hidden) are 25–40 px off and left out by the 15 px rule in
about half the frames, so its median over every point it saw is 27 px.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from humocap.detect import LANDMARK_NAMES  # the detect extra: CI installs it, never skipped
from humocap.fit.landmarks import MEDIAPIPE_TO_HANIM
from humocap.rig import Rig
from humocap.triangulation import triangulate_landmarks

CLIP = Path("video/pose2sim_single_person")
NAMES = [f"cam0{i}" for i in range(1, 5)]


@pytest.fixture(scope="session")
def rig(shared_data):
    videos = {n: shared_data / CLIP / f"{n}.mp4" for n in NAMES}
    with Rig(shared_data / CLIP / "Calib.qca.txt", videos, fit="letterbox") as r:
        yield r


@pytest.fixture(scope="session")
def detections(rig, tmp_path_factory):
    """Every view's landmarks ``(100, 33, 3)``, detected once per session, stored in tmp."""
    cache = tmp_path_factory.getbasetemp() / "pose2sim_single_person_blazepose.npz"
    if not cache.exists():
        found = rig.track()
        np.savez(cache, **found)
    with np.load(cache, allow_pickle=False) as data:
        return {n: data[n] for n in NAMES}


@pytest.fixture(scope="session")
def markers(rig, detections):
    return triangulate_landmarks(rig.cameras, detections, LANDMARK_NAMES, MEDIAPIPE_TO_HANIM)


def test_the_detector_finds_the_person_in_every_frame_of_every_view(detections):
    for n, d in detections.items():
        assert d.shape == (100, 33, 3)
        assert np.isfinite(d[..., :2]).all(), n


def test_triangulated_detections_reproject_within_pose2sims_threshold(markers):
    t = markers.triangulation
    assert t.median_px() <= 10.0                       # measured 6.7 px; the issue asks <= 15
    per_view = markers.per_view_median_px()
    assert set(per_view) == set(NAMES)
    assert all(v <= 12.0 for v in per_view.values()), per_view   # measured 5.7-9.5 px
    # nearly all points have a 3D position, most from three or four views (measured: 3 of
    # 2000 from one view, 518 from two, 1479 from three or four)
    n = t.n_views
    assert (n >= 2).mean() >= 0.97 and (n >= 3).mean() >= 0.65, np.bincount(n.ravel())


def test_the_triangulated_body_is_a_body(markers):
    """Independent of the reprojection: bone lengths in metres are a person's and steady."""
    p = markers.points
    i = {name: k for k, name in enumerate(markers.names)}

    def length(a, b):
        d = np.linalg.norm(p[:, i[a]] - p[:, i[b]], axis=-1)
        return d[np.isfinite(d)]

    for a, b, lo, hi in (("l_hip", "l_knee", 0.30, 0.55), ("r_hip", "r_knee", 0.30, 0.55),
                         ("l_knee", "l_ankle", 0.30, 0.55), ("r_knee", "r_ankle", 0.30, 0.55),
                         ("l_shoulder", "l_elbow", 0.20, 0.40), ("r_shoulder", "r_elbow", 0.20, 0.40),
                         ("l_shoulder", "r_shoulder", 0.25, 0.50)):
        d = length(a, b)
        assert d.size >= 80, (a, b)
        assert lo <= np.median(d) <= hi, (a, b, np.median(d))
        # steady: the 10-90 % spread measured 0.03-0.09 m (the left shin the widest)
        assert np.percentile(d, 90) - np.percentile(d, 10) <= 0.12, (a, b)


def test_a_camera_moved_10_cm_shows_in_its_reprojection(rig, detections, markers):
    """The figure can fail: the same detections with cam02 shifted 10 cm sideways."""
    cams = dict(rig.cameras)
    cam = cams["cam02"]
    cams["cam02"] = cam.with_pose(cam.rotation, cam.translation + [0.1, 0.0, 0.0])
    moved = triangulate_landmarks(cams, detections, LANDMARK_NAMES, MEDIAPIPE_TO_HANIM)
    before, after = markers.per_view_median_px(used_only=False), moved.per_view_median_px(used_only=False)
    assert after["cam02"] > before["cam02"] + 5.0, (before, after)


def test_one_views_left_right_swaps_are_undone(rig, detections, markers):
    """cam04's left and right landmarks exchanged on frames 5-39, where no other view is
    swapped (the detector swapped cam02 itself from frame 42 on): found, and the figure holds.
    Measured: 28 of the 35 frames found, none elsewhere; without the fix cam04 goes into 16 %
    of its points in those frames, with it 78 %."""
    assert not any(markers.swapped[n][:41].any() for n in NAMES if n != "cam01")
    swapped = {n: d.copy() for n, d in detections.items()}
    left = [k for k, name in enumerate(LANDMARK_NAMES) if name.startswith("LEFT_")]
    right = [LANDMARK_NAMES.index("RIGHT_" + LANDMARK_NAMES[k][5:]) for k in left]
    swapped["cam04"][5:40, left + right] = detections["cam04"][5:40, right + left]
    again = triangulate_landmarks(rig.cameras, swapped, LANDMARK_NAMES, MEDIAPIPE_TO_HANIM)
    found = again.swapped["cam04"]
    assert found[5:40].mean() >= 0.7 and not found[40:].any()
    assert again.triangulation.median_px() <= markers.triangulation.median_px() + 0.5
    without = triangulate_landmarks(rig.cameras, swapped, LANDMARK_NAMES, MEDIAPIPE_TO_HANIM, swaps=False)
    assert (without.triangulation.used["cam04"][5:40].mean()
            < again.triangulation.used["cam04"][5:40].mean() - 0.2)
