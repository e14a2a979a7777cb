"""2D keypoints of common detectors and datasets as fit targets (H-Anim joints and sites).

One job: the mapping, written once, from MediaPipe Pose's 33 landmarks and COCO's 17
keypoints to the humanoid's points (``Skeleton.point_names``), and the conversion of one
frame / one annotation to a ``targets`` mapping for :func:`humocap.fit.fit_pose`.

Which landmark is which point (left = the person's left, as in both sources and H-Anim):

=====================  ===============================  =================================
MediaPipe / COCO       humanoid point                   note
=====================  ===============================  =================================
shoulder               ``l_shoulder`` / ``r_shoulder``  joint centre (approximately)
elbow                  ``l_elbow`` / ``r_elbow``
wrist                  ``l_wrist`` / ``r_wrist``
hip                    ``l_hip`` / ``r_hip``            detectors put the hips wider than
                                                        the joint centres
knee, ankle            ``l_knee``, ``l_ankle`` ...
ear                    ``l_tragion_pt`` / ``r_tragion_pt``   the tragion is the ear's notch
heel (MediaPipe)       ``l_calcaneus_posterior_pt`` ...
foot index (MediaPipe) ``l_digit2_pt`` ...              tip of the second toe
index (MediaPipe)      ``l_metacarpal_phalanx_2_pt``    MediaPipe's "index" is the index
                                                        finger's knuckle
=====================  ===============================  =================================

Not mapped: the nose, eyes and mouth (no H-Anim site of this humanoid there; the
sellion is the bridge of the nose, not its tip), MediaPipe's pinky and thumb.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ..camera import Camera
from ..errors import HumocapError

__all__ = ["MEDIAPIPE_TO_HANIM", "COCO_TO_HANIM", "targets_from_mediapipe", "targets_from_coco"]

#: MediaPipe Pose landmark name → humanoid point name.
MEDIAPIPE_TO_HANIM = {
    "LEFT_SHOULDER": "l_shoulder", "RIGHT_SHOULDER": "r_shoulder",
    "LEFT_ELBOW": "l_elbow", "RIGHT_ELBOW": "r_elbow",
    "LEFT_WRIST": "l_wrist", "RIGHT_WRIST": "r_wrist",
    "LEFT_HIP": "l_hip", "RIGHT_HIP": "r_hip",
    "LEFT_KNEE": "l_knee", "RIGHT_KNEE": "r_knee",
    "LEFT_ANKLE": "l_ankle", "RIGHT_ANKLE": "r_ankle",
    "LEFT_EAR": "l_tragion_pt", "RIGHT_EAR": "r_tragion_pt",
    "LEFT_HEEL": "l_calcaneus_posterior_pt", "RIGHT_HEEL": "r_calcaneus_posterior_pt",
    "LEFT_FOOT_INDEX": "l_digit2_pt", "RIGHT_FOOT_INDEX": "r_digit2_pt",
    "LEFT_INDEX": "l_metacarpal_phalanx_2_pt", "RIGHT_INDEX": "r_metacarpal_phalanx_2_pt",
}

#: COCO keypoint name → humanoid point name.
COCO_TO_HANIM = {
    "left_shoulder": "l_shoulder", "right_shoulder": "r_shoulder",
    "left_elbow": "l_elbow", "right_elbow": "r_elbow",
    "left_wrist": "l_wrist", "right_wrist": "r_wrist",
    "left_hip": "l_hip", "right_hip": "r_hip",
    "left_knee": "l_knee", "right_knee": "r_knee",
    "left_ankle": "l_ankle", "right_ankle": "r_ankle",
    "left_ear": "l_tragion_pt", "right_ear": "r_tragion_pt",
}


def _inside(camera: Camera | None, u: float, v: float) -> bool:
    if camera is None:
        return True
    return -0.5 <= u <= camera.width - 0.5 and -0.5 <= v <= camera.height - 0.5


def targets_from_mediapipe(landmark_names: Sequence[str], landmarks, *, min_visibility: float = 0.5,
                           camera: Camera | None = None) -> dict[str, tuple[float, float]]:
    """Targets from one frame of MediaPipe Pose landmarks ``(33, 4)``: ``[x_px, y_px, z,
    visibility]`` rows in ``landmark_names`` order.  Landmarks below ``min_visibility`` or
    outside ``camera``'s image are left out."""
    names = list(landmark_names)
    arr = np.asarray(landmarks, dtype=float)
    if arr.ndim != 2 or arr.shape[0] != len(names) or arr.shape[1] < 2:
        raise HumocapError(f"landmarks: expected shape ({len(names)}, 4) (x_px, y_px, z, visibility), "
                           f"got {arr.shape}")
    out = {}
    for mp_name, point in MEDIAPIPE_TO_HANIM.items():
        if mp_name not in names:
            continue
        row = arr[names.index(mp_name)]
        vis = row[3] if arr.shape[1] > 3 else 1.0
        u, v = float(row[0]), float(row[1])
        if np.isfinite(u) and np.isfinite(v) and vis >= min_visibility and _inside(camera, u, v):
            out[point] = (u, v)
    return out


def targets_from_coco(keypoint_names: Sequence[str], keypoints, *,
                      camera: Camera | None = None) -> dict[str, tuple[float, float]]:
    """Targets from one COCO annotation's ``keypoints`` (``[x, y, v] * 17``, v = 0 for
    unlabelled): labelled keypoints (v > 0) inside ``camera``'s image."""
    arr = np.asarray(keypoints, dtype=float).reshape(-1, 3)
    names = list(keypoint_names)
    if arr.shape[0] != len(names):
        raise HumocapError(f"keypoints: expected {len(names)} (x, y, v) triples, got {arr.shape[0]}")
    out = {}
    for coco_name, point in COCO_TO_HANIM.items():
        if coco_name not in names:
            continue
        x, y, vis = arr[names.index(coco_name)]
        if vis > 0 and _inside(camera, x, y):
            out[point] = (float(x), float(y))
    return out
