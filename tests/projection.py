"""Where a pose's points project in an editor's full-size camera, computed here from the
skeleton and the camera (not by the code under test)."""

from __future__ import annotations

import numpy as np

from humocap.skeleton import forward_kinematics


def projected(ed, pose) -> dict[str, np.ndarray]:
    """point name → ``(u, v)`` of ``pose`` in ``ed.camera`` (the video's full size)."""
    sk = ed.skeleton
    _, tf = forward_kinematics(sk, pose.root_position, pose.rotations)
    return dict(zip(sk.point_names, ed.camera.project(sk.point_positions(tf))))
