"""RigSession: one humanoid posed by drags in several calibrated views (issue 12, item 3)."""

from __future__ import annotations

import json

import numpy as np
import pytest

import humocap
from humocap.camera import Camera
from humocap.errors import HumocapError
from humocap.io import keyframes
from humocap.io.rigkeys import KeyRig, RigKeyframeSet
from humocap.rig_session import RigSession
from humocap.session import PoseSession
from humocap.skeleton import forward_kinematics

SK = humocap.Skeleton.humanoid(1.75)
#: Two cameras 90° apart around the subject, 3.5 m away, one with lens distortion.
CAMS = {
    "front": Camera.default(640, 480).look_at([0.0, 1.2, 3.5], [0.0, 1.0, 0.0]),
    "side": Camera(640, 480, 600.0, 321.0, 238.0, focal_y=604.0,
                   distortion=(-0.12, 0.03, 0.001, -0.0005, 0.0)).look_at([3.5, 1.1, 0.2], [0.0, 1.0, 0.0]),
}
JOINTS = ["l_shoulder", "r_shoulder", "l_elbow", "r_elbow", "l_wrist", "r_wrist", "l_hip", "r_hip",
          "l_knee", "r_knee", "l_ankle", "r_ankle", "skullbase"]


def truth_pose() -> humocap.Pose:
    """The rest pose with the left arm raised forward, the right elbow bent, a knee bent."""
    e = np.zeros((len(SK), 3))
    e[SK.joint_names.index("l_shoulder")] = np.radians([-70.0, 0.0, -20.0])
    e[SK.joint_names.index("r_elbow")] = np.radians([-60.0, 0.0, 0.0])
    e[SK.joint_names.index("l_knee")] = np.radians([35.0, 0.0, 0.0])
    return humocap.Pose.from_euler(SK, [0.05, 0.93, -0.1], e)


def pixels(cam: Camera, pose: humocap.Pose) -> dict[str, np.ndarray]:
    _, tf = forward_kinematics(SK, pose.root_position, pose.rotations)
    uv = cam.project(SK.point_positions(tf))
    return dict(zip(SK.point_names, uv))


def new_session(path=None) -> RigSession:
    keys = RigKeyframeSet(SK, 25, 100, rig=KeyRig.of(CAMS))
    return RigSession(keys, path, autosave=path is not None)


def test_a_drag_in_one_view_moves_the_model_in_the_other():
    s = new_session()
    side_before = s.project("side")[SK.point_names.index("l_wrist")]
    front = s.project("front")[SK.point_names.index("l_wrist")]
    for k in range(1, 4):
        s.drag_in("front", "l_wrist", front + [0.0, -20.0 * k])
    s.drag_in("front", "l_wrist", front + [0.0, -60.0], final=True)
    side_after = s.project("side")[SK.point_names.index("l_wrist")]
    assert np.hypot(*(side_after - side_before)) > 5.0
    np.testing.assert_allclose(s.project("front")[SK.point_names.index("l_wrist")], front + [0.0, -60.0], atol=0.05)
    assert set(s.view_targets("front")) == {"l_wrist"} and s.view_targets("side") == {}
    assert s.frame in s.keys


def test_targets_in_two_views_recover_the_pose_that_made_them():
    truth = truth_pose()
    seen = {name: pixels(cam, truth) for name, cam in CAMS.items()}
    s = new_session()
    for joint in JOINTS:                               # each joint dropped where it is, in both views
        for view in CAMS:
            s.drag_in(view, joint, seen[view][joint], final=True)
    _, tf_fit = forward_kinematics(SK, s.pose.root_position, s.pose.rotations)
    _, tf_true = forward_kinematics(SK, truth.root_position, truth.rotations)
    err = np.linalg.norm(tf_fit[:, :3, 3] - tf_true[:, :3, 3], axis=-1)
    assert np.max(err) < 0.01, f"joints {err.max() * 1000:.1f} mm from the truth"
    for view, rms in s.rms_by_view().items():
        assert rms < 0.1, (view, rms)


def test_undo_takes_back_a_drag_and_its_target_in_that_view():
    s = new_session()
    uv = s.project("side")[SK.point_names.index("r_knee")] + [15.0, 5.0]
    before = s.pose
    s.drag_in("side", "r_knee", uv, final=True)
    assert "r_knee" in s.view_targets("side")
    s.undo()
    assert s.view_targets("side") == {}
    np.testing.assert_allclose(s.pose.rotations, before.rotations)
    s.redo()
    np.testing.assert_allclose(s.view_targets("side")["r_knee"].uv, uv)


def test_clear_view_target_refits_nothing_and_undoes(tmp_path):
    s = new_session()
    uv = s.project("front")[SK.point_names.index("l_ankle")] + [5.0, 5.0]
    s.drag_in("front", "l_ankle", uv, final=True)
    s.clear_view_target("front", "l_ankle")
    assert s.view_targets("front") == {}
    s.undo()
    assert "l_ankle" in s.view_targets("front")


def test_the_key_file_keeps_every_views_targets_and_reopens(tmp_path):
    path = tmp_path / "rig.humocap.json"
    s = new_session(path)
    truth = truth_pose()
    seen = {name: pixels(cam, truth) for name, cam in CAMS.items()}
    s.drag_in("front", "l_wrist", seen["front"]["l_wrist"], final=True)
    s.drag_in("side", "r_ankle", seen["side"]["r_ankle"], final=True)
    s.flush()
    s.close()
    assert json.loads(path.read_text())["version"] == 3
    again = RigSession.open(path, autosave=False)
    assert again.view_names == ("front", "side")
    np.testing.assert_allclose(again.view_targets("front")["l_wrist"].uv, seen["front"]["l_wrist"])
    np.testing.assert_allclose(again.view_targets("side")["r_ankle"].uv, seen["side"]["r_ankle"])
    assert again.view_camera("side") == CAMS["side"]
    again.close()


def test_bad_input_names_the_view_and_the_point(tmp_path):
    s = new_session()
    with pytest.raises(HumocapError, match=r"view 'side', point l_wrist: .*outside"):
        s.drag_in("side", "l_wrist", (900.0, 10.0))
    with pytest.raises(HumocapError, match=r"unknown view 'top'.*'front', 'side'"):
        s.drag_in("top", "l_wrist", (10.0, 10.0))
    with pytest.raises(HumocapError, match="nose"):
        s.drag_in("front", "nose", (10.0, 10.0))
    with pytest.raises(HumocapError, match="view 'front', point l_wrist"):
        s.drag_in("front", "l_wrist", (float("nan"), 10.0))
    with pytest.raises(HumocapError, match="RigKeyframeSet"):
        RigSession(humocap.KeyframeSet(SK, 25, 10), autosave=False)
    with pytest.raises(HumocapError, match="no view has a pinned target"):
        s.refit_views()


def test_a_file_without_a_rig_is_refused_with_what_to_open_instead(tmp_path):
    path = tmp_path / "one.humocap.json"
    keyframes.save(humocap.KeyframeSet(SK, 25, 10), path)
    with pytest.raises(HumocapError, match="has no rig.*PoseSession"):
        RigSession.open(path)
    PoseSession.open(path, autosave=False).close()      # what it says works


def test_apply_views_makes_the_key_and_every_named_views_targets_in_one_undo_step():
    s = new_session()
    truth = truth_pose()
    seen = {name: pixels(cam, truth) for name, cam in CAMS.items()}
    s.drag_in("side", "l_knee", seen["side"]["l_knee"], final=True)
    s.apply_views(truth, {"front": {j: seen["front"][j] for j in JOINTS}})
    assert set(s.view_targets("front")) == set(JOINTS)
    assert set(s.view_targets("side")) == {"l_knee"}          # a view not named keeps its targets
    assert s.rms_by_view()["front"] < 1e-6
    s.undo()
    assert s.view_targets("front") == {} and "l_knee" in s.view_targets("side")
    with pytest.raises(HumocapError, match="view 'front', point l_wrist: .*outside"):
        s.apply_views(truth, {"front": {"l_wrist": (-50.0, 10.0)}})
