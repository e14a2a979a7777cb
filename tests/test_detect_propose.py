"""humocap.detect.propose_pose: a key's first pose from the detector, on the street clip."""

from __future__ import annotations

import numpy as np
import pytest

from humocap import Skeleton
from humocap.camera import Camera
from humocap.detect import LANDMARK_NAMES, propose, propose_pose
from humocap.errors import HumocapError
from humocap.fit import PoseFit
from humocap.skeleton import forward_kinematics
from humocap.video import VideoSource


@pytest.fixture(scope="module")
def frames(shared_data):
    with VideoSource(shared_data / "video" / "openpose_examples_media_video.avi") as video:
        return {i: video[i] for i in (0, 100)}


@pytest.fixture(scope="module")
def scene():
    return Skeleton.humanoid(1.65), Camera.default(1280, 720)


@pytest.fixture(scope="module")
def proposal(frames, scene):
    return propose(*scene, frames[0])


def test_the_proposal_lands_on_the_landmarks(proposal):
    fit = proposal.fit
    assert isinstance(fit, PoseFit)
    assert proposal.chosen == "most confident"
    targeted = np.isfinite(fit.residuals_px)
    assert targeted.sum() >= 12                       # joints and sites with visible landmarks
    assert fit.rms_px < 5.0
    assert fit.alternatives                           # depth alternatives ranked, as in assisted posing


def test_the_first_pose_points_the_bones_along_the_world_landmarks(proposal, scene):
    skeleton, camera = scene
    _, tf = forward_kinematics(skeleton, proposal.start.root_position, proposal.start.rotations)
    at = {n: tf[i, :3, 3] for i, n in enumerate(skeleton.joint_names)}
    world = proposal.detection.world @ camera.rotation          # camera axes -> humocap's world
    for a, b, la, lb in (("l_hip", "l_knee", "LEFT_HIP", "LEFT_KNEE"), ("l_knee", "l_ankle", "LEFT_KNEE", "LEFT_ANKLE"),
                         ("r_knee", "r_ankle", "RIGHT_KNEE", "RIGHT_ANKLE"),
                         ("l_shoulder", "l_elbow", "LEFT_SHOULDER", "LEFT_ELBOW"),
                         ("l_elbow", "l_wrist", "LEFT_ELBOW", "LEFT_WRIST")):
        u = at[b] - at[a]
        w = world[LANDMARK_NAMES.index(lb)] - world[LANDMARK_NAMES.index(la)]
        angle = np.degrees(np.arccos(np.clip(u @ w / np.linalg.norm(u) / np.linalg.norm(w), -1, 1)))
        assert angle < 5.0, (a, b, angle)
    # and it stands where the person is: projected within a few tens of pixels before the fit
    uv = camera.project(skeleton.point_positions(tf))
    targets = proposal.detection.targets()
    error = [np.linalg.norm(uv[skeleton.point_names.index(k)] - v) for k, v in targets.items()]
    assert np.median(error) < 40.0


def test_a_model_placed_on_the_person_keeps_to_her(frames, scene, proposal):
    skeleton, camera = scene
    fit = propose_pose(skeleton, camera, frames[100], init=proposal.fit.pose)
    assert fit.rms_px < 5.0
    again = propose(skeleton, camera, frames[100], init=proposal.fit.pose)
    assert again.chosen in ("where the model is", "nearest the model")


def test_no_person_is_said_so(scene):
    with pytest.raises(HumocapError, match="no person found"):
        propose_pose(*scene, np.full((720, 1280, 3), 90, np.uint8))


def test_the_camera_must_fit_the_image(frames, scene):
    skeleton, _ = scene
    with pytest.raises(HumocapError, match="Camera.scaled"):
        propose_pose(skeleton, Camera.default(640, 360), frames[0])


def test_the_world_landmarks_decide_the_depth_branches(proposal):
    """Each limb's two branches are ranked against the first pose (from the world landmarks):
    where they differ clearly in their angle to it, the fitted pose is on the nearer one."""
    assert proposal.ranked_by == "world landmarks"
    judged = 0
    for limb, (best, other) in proposal.fit.alternatives.items():
        if abs(best.neighbours_deg - other.neighbours_deg) < 30.0:
            continue                                   # nearly square to the ray: both alike
        judged += 1
        current = best if best.current else other
        assert current.neighbours_deg <= min(best.neighbours_deg, other.neighbours_deg), limb
    assert judged >= 3


def test_without_the_world_ranking_it_says_what_ranked(frames, scene):
    got = propose(*scene, frames[0], rank_by_world=False)
    assert got.ranked_by == "limits and prior"
    assert all(np.isnan(a.neighbours_deg) for alts in got.fit.alternatives.values() for a in alts)
