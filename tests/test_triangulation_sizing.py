"""humocap.triangulation.Markers.humanoid: the built-in humanoid sized to triangulated points.

The markers are triangulated from exact projections of a humanoid of known height and
segment scales (``humocap.sizing``); its distances are measured here on its own rest pose.
"""

from __future__ import annotations

import numpy as np
import pytest

import humocap
from humocap import forward_kinematics
from humocap.camera import Camera
from humocap.errors import HumocapError
from humocap.fit.landmarks import MEDIAPIPE_TO_HANIM
from humocap.sizing import with_segment_scales
from humocap.triangulation import SIZE_PAIRS, Markers, Triangulation, triangulate

NAMES = tuple(MEDIAPIPE_TO_HANIM.values())


def rest_distances(sk):
    _, tf = forward_kinematics(sk, np.zeros(3), np.tile([1.0, 0, 0, 0], (len(sk), 1)))
    X = sk.point_positions(tf)
    at = sk.point_names.index
    return np.array([np.linalg.norm(X[at(a)] - X[at(b)]) for a, b in SIZE_PAIRS])


def markers_of(sk, frames=4, seed=3):
    rng = np.random.default_rng(seed)
    X = []
    for _ in range(frames):
        e = np.radians(rng.uniform(-30, 30, (len(sk), 3)))
        e[0] = [0, rng.uniform(-1, 1), 0]
        pose = humocap.Pose.from_euler(sk, [0, 0.9, 0], e)
        _, tf = forward_kinematics(sk, pose.root_position, pose.rotations)
        X.append(sk.point_positions(tf)[[sk.point_names.index(n) for n in NAMES]])
    X = np.array(X)
    cams = {f"c{k}": Camera(1920, 1080, 1400.0).look_at([4 * np.sin(y), 1.5, 4 * np.cos(y)], [0, 0.9, 0])
            for k, y in enumerate((0.3, 1.9, 3.6))}
    pts = {n: c.project(X) for n, c in cams.items()}
    conf = {n: np.ones(X.shape[:2]) for n in cams}
    swapped = {n: np.zeros(frames, bool) for n in cams}
    return Markers(NAMES, triangulate(cams, pts), pts, conf, swapped)


def test_the_humanoid_takes_the_markers_sizes():
    true = with_segment_scales(humocap.Skeleton.humanoid(1.62),
                               {"l_hip": 1.08, "l_elbow": 0.93, "sacroiliac": 1.3, "vl5": 0.92})
    sk = markers_of(true).humanoid()
    assert sk.point_names == true.point_names
    np.testing.assert_allclose(rest_distances(sk), rest_distances(true), atol=2e-3)      # metres
    plain = humocap.Skeleton.humanoid(1.62)
    assert np.abs(rest_distances(plain) - rest_distances(true)).max() > 0.03            # the sizes matter


def test_too_few_distances_are_refused():
    m = markers_of(humocap.Skeleton.humanoid(1.7), frames=1)
    t = m.triangulation
    blank = Triangulation(np.full_like(t.points, np.nan), t.reprojection_px, t.used, t.n_views)
    with pytest.raises(HumocapError, match="fewer than 3 point distances"):
        Markers(m.names, blank, m.points_2d, m.confidence, m.swapped).humanoid()
