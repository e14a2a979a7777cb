"""humocap.fit: the depth ranking scores both branches of a limb alike, whichever the pose
is on; a fit from the user's pose keeps its branches on near ties; the release fit.

Expected values come from the data (poses projected by ``Camera.project`` of
``forward_kinematics``), never from the code under test.
"""

from __future__ import annotations

import numpy as np
import pytest

import humocap
from humocap import forward_kinematics
from humocap.camera import Camera
from humocap.fit import branch, depth_alternatives, fit_pose, flip, release_fit

SK = humocap.Skeleton.humanoid(1.75)
CAM = Camera.default(1920, 1080)
ARMS_BENT = dict(l_elbow=(-70, 0, 0), r_elbow=(-40, 10, 0), l_shoulder=(-30, 0, 20),
                 r_shoulder=(-50, 0, -10), l_hip=(-30, 0, 5), l_knee=(40, 0, 0), r_knee=(10, 0, 0))


def points(pose):
    _, tf = forward_kinematics(SK, pose.root_position, pose.rotations)
    return SK.point_positions(tf)


def pixels(pose):
    return CAM.project(points(pose))


def posed(**joints_deg):
    pose = humocap.Pose.rest(SK)
    for name, angles in joints_deg.items():
        pose = pose.with_joint(SK, name, angles, degrees=True)
    return pose


@pytest.mark.parametrize("limb", ["l_elbow", "l_knee", "l_shoulder", "r_elbow"])
def test_both_branches_are_scored_alike_whichever_the_pose_is_on(limb):
    # The neighbouring keys a little either side of the truth; the prior a neutral pose, so
    # that nothing but the branch itself differs between the two rankings.
    truth = posed(**ARMS_BENT)
    keys = [posed(**{**ARMS_BENT, limb: tuple(a + 8 for a in ARMS_BENT[limb])}),
            posed(**{**ARMS_BENT, limb: tuple(a - 8 for a in ARMS_BENT[limb])})]
    other = flip(truth, limb, SK, CAM)
    assert branch(SK, CAM, other, limb) != branch(SK, CAM, truth, limb)
    want = branch(SK, CAM, truth, limb)
    rest = humocap.Pose.rest(SK)
    ranked = {}
    for start in (truth, other):
        alts = depth_alternatives(SK, CAM, start, pixels(truth), neighbours=keys, init=rest)[limb]
        assert alts[0].branch == want
        ranked[start is truth] = {a.branch: a for a in alts}
    for side in ("near", "far"):         # a branch's excess over the limits: the same from either side
        assert abs(ranked[True][side].limit_deg - ranked[False][side].limit_deg) < 1.0
    # the true branch, reached by flipping the other one back, is the truth again
    best = ranked[False][want]
    assert not best.current
    assert np.linalg.norm(points(best.pose) - points(truth), axis=1).max() < 0.01


def test_a_fit_from_the_users_pose_keeps_its_branches_without_evidence():
    # Every point targeted where the pose already is and no neighbouring keys: nothing
    # speaks for another branch, so the release fit leaves every limb as the user left it.
    pose = posed(**ARMS_BENT)
    fit = fit_pose(SK, CAM, pixels(pose), init=pose)
    for limb, side in fit.branches.items():
        assert side == branch(SK, CAM, pose, limb), limb
    np.testing.assert_allclose(points(fit.pose), points(pose), atol=1e-3)


def test_the_release_fit_is_the_fit_with_its_alternatives_when_it_meets_the_targets():
    truth = posed(**ARMS_BENT)
    start = posed(**{**ARMS_BENT, "l_elbow": (-50, 0, 0), "r_knee": (25, 0, 0)})
    uv = {n: tuple(p) for n, p in zip(SK.point_names, pixels(truth))
          if n in ("l_wrist", "r_ankle", "l_elbow", "r_knee", "l_shoulder", "r_hip", "l_hip", "r_shoulder")}
    rel = release_fit(SK, CAM, uv, init=start, neighbours=[start])
    ref = fit_pose(SK, CAM, uv, init=start, neighbours=[start], alternatives=True)
    assert rel.rms_px < 1.0
    np.testing.assert_allclose(points(rel.pose), points(ref.pose), atol=1e-9)
    assert set(rel.alternatives) == set(ref.alternatives) and rel.alternatives
