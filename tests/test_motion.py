"""humocap.motion: poses, motions, editing key frames, interpolation and the key-frame rules."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from humocap import HumocapError, KeyframeSet, Motion, Pose, Skeleton
from humocap.interpolation import METHODS
from humocap.rotations import quat_angle, quat_from_axis_angle, quat_from_euler
from conftest import assert_quat_equal, random_quats


@pytest.fixture
def sk() -> Skeleton:
    return Skeleton.humanoid()


def euler_pose(sk, root=(0, 0.9275, 0), **joints_deg):
    e = np.zeros((len(sk), 3))
    for name, angles in joints_deg.items():
        e[sk.index(name)] = angles
    return Pose.from_euler(sk, root, e, degrees=True)


def test_pose_validates_and_is_frozen(sk):
    p = Pose.rest(sk)
    with pytest.raises(ValueError):
        p.rotations[0, 0] = 2
    with pytest.raises(HumocapError, match="root_position"):
        Pose([0, 0], p.rotations)
    with pytest.raises(HumocapError, match="rotations"):
        Pose([0, 0, 0], np.zeros((16, 3)))


def test_pose_with_joint_keeps_entered_angles(sk):
    p = Pose.rest(sk).with_joint(sk, "l_elbow", [-100, 5, 0], degrees=True)
    e = p.euler_angles(sk)
    np.testing.assert_allclose(np.degrees(e[sk.index("l_elbow")]), [-100, 5, 0])
    assert_quat_equal(p.rotations[sk.index("l_elbow")], quat_from_euler([-100, 5, 0], "XYZ", degrees=True))


def test_editing_keys(sk):
    ks = KeyframeSet(sk, fps=50, n_frames=100)
    ks.set(40, Pose.rest(sk))
    ks.set(10, euler_pose(sk, l_knee=[30, 0, 0]))
    assert ks.frames == [10, 40] and len(ks) == 2 and 10 in ks
    ks.move(40, 60)
    assert ks.frames == [10, 60]
    with pytest.raises(HumocapError, match="already has a key"):
        ks.move(10, 60)
    removed = ks.remove(10)
    assert removed == euler_pose(sk, l_knee=[30, 0, 0]) and ks.frames == [60]
    with pytest.raises(HumocapError, match="no key at frame 10"):
        ks.remove(10)
    with pytest.raises(HumocapError, match="outside the video"):
        ks.set(100, Pose.rest(sk))
    with pytest.raises(HumocapError, match="whole frame index"):
        ks.set(1.5, Pose.rest(sk))
    with pytest.raises(HumocapError, match="15"):
        ks.set(3, Pose([0, 0, 0], np.tile([1.0, 0, 0, 0], (15, 1))))


def test_inconsistent_euler_and_quaternion_are_refused(sk):
    p = Pose.rest(sk)
    bad = Pose(p.rotations[0, :3] * 0, p.rotations, np.full((len(sk), 3), 0.5))
    with pytest.raises(HumocapError, match="another rotation"):
        KeyframeSet(sk, 30, 10).set(0, bad)
    # edits of a pose keep its mismatch; edits of a pose made from its angles agree
    for edited in (bad.with_joint(sk, "l_elbow", [0.2, 0, 0]), bad.with_root_position([0, 1, 0])):
        with pytest.raises(HumocapError, match="another rotation"):
            KeyframeSet(sk, 30, 10).set(0, edited)
    good = Pose.from_euler(sk, [0, 1, 0], np.full((len(sk), 3), 0.5))
    for edited in (good.with_joint(sk, "l_elbow", [0.2, -0.4, 1.1]), good.with_root_position([1, 1, 0])):
        KeyframeSet(sk, 30, 10).set(0, edited)
        again = Pose(edited.root_position, edited.rotations, edited.euler)     # checked in full
        KeyframeSet(sk, 30, 10).set(0, again)
    # angles agree in the Euler orders of a skeleton: not in those of another one
    other = dataclasses.replace(sk, euler_orders=("ZYX",) * len(sk))
    for pose in (good, good.with_joint(sk, "l_elbow", [0.2, 0, 0]), good.with_root_position([0, 1, 0])):
        with pytest.raises(HumocapError, match="another rotation"):
            KeyframeSet(other, 30, 10).set(0, pose)


def test_interpolate_every_frame_holds_outside_the_keys(sk):
    ks = KeyframeSet(sk, fps=25, n_frames=50)
    ks.set(10, euler_pose(sk, root=(0, 1, 0), l_elbow=[0, 0, 0]))
    ks.set(30, euler_pose(sk, root=(2, 1, 0), l_elbow=[-90, 0, 0]))
    m = ks.interpolate("slerp")
    assert isinstance(m, Motion) and m.rotations.shape == (50, 16, 4) and m.fps == 25
    np.testing.assert_allclose(m.root_positions[20], [1, 1, 0])           # translation linear
    np.testing.assert_allclose(m.root_positions[:10], [[0, 1, 0]] * 10)    # held before the first key
    np.testing.assert_allclose(m.root_positions[30:], [[2, 1, 0]] * 20)
    elbow = sk.index("l_elbow")
    np.testing.assert_allclose(np.degrees(quat_angle(m.rotations[20, elbow])), 45, atol=1e-9)
    np.testing.assert_allclose(m.times[5], 0.2)
    assert m.joint_positions().shape == (50, 16, 3)


@pytest.mark.parametrize("method", METHODS)
def test_every_method_reproduces_the_keys(method, sk, rng):
    ks = KeyframeSet(sk, fps=30, n_frames=120)
    for f in (0, 17, 50, 90, 119):
        e = rng.uniform(-40, 40, (len(sk), 3))
        ks.set(f, Pose.from_euler(sk, rng.normal(size=3), e, degrees=True))
    m = ks.interpolate(method)
    for f, pose in ks.items():
        assert_quat_equal(m.rotations[f], pose.rotations, atol=1e-9)
        np.testing.assert_allclose(m.root_positions[f], pose.root_position, atol=1e-12)


def test_spline_translation_is_smooth_through_keys(sk):
    ks = KeyframeSet(sk, fps=30, n_frames=61)
    for f, x in ((0, 0.0), (20, 1.0), (40, 1.5), (60, 3.0)):
        ks.set(f, Pose([x, 1, 0], Pose.rest(sk).rotations))
    h = 1e-4

    def one_sided_speeds(method, frame):
        x = ks.interpolate(method, frames=[frame - h, frame, frame + h]).root_positions[:, 0]
        return (x[1] - x[0]) / h, (x[2] - x[1]) / h

    for frame in (20, 40):
        before, after = one_sided_speeds("slerp", frame)
        assert abs(before - after) > 0.02                      # linear: the speed jumps at a key
        before, after = one_sided_speeds("spline", frame)
        assert abs(before - after) < 1e-6                      # cubic: C¹
    cub = ks.interpolate("spline").root_positions[:, 0]
    np.testing.assert_allclose(cub[[0, 20, 40, 60]], [0, 1, 1.5, 3])


def test_euler_method_interpolates_the_entered_angles(sk):
    ks = KeyframeSet(sk, fps=30, n_frames=11)
    ks.set(0, euler_pose(sk, HumanoidRoot=[0, 0, 0]))
    ks.set(10, euler_pose(sk, HumanoidRoot=[270, 0, 0]))     # heading (Y, first in YXZ): three quarters
    euler = ks.interpolate("euler").rotations[5, 0]
    slerp = ks.interpolate("slerp").rotations[5, 0]
    assert_quat_equal(euler, quat_axis_y(135))
    assert_quat_equal(slerp, quat_axis_y(-45))


def quat_axis_y(deg):
    return quat_from_axis_angle([0, 1, 0], np.radians(deg))


def test_no_keys_is_a_clear_error(sk):
    with pytest.raises(HumocapError, match="no keys"):
        KeyframeSet(sk, 30, 10).interpolate()


# ----------------------------------------------------------------------------- check()
def test_check_flags_turns_over_half_a_turn_with_a_suggested_key(sk):
    ks = KeyframeSet(sk, fps=30, n_frames=200)
    ks.set(0, euler_pose(sk))
    ks.set(100, euler_pose(sk, HumanoidRoot=[200, 0, 0]))
    ks.set(150, euler_pose(sk, HumanoidRoot=[240, 0, 0]))
    w = [x for x in ks.check() if x.kind == "over_half_turn"]
    assert len(w) == 1
    assert (w[0].frame, w[0].end_frame, w[0].joint, w[0].suggested_frame) == (0, 100, "HumanoidRoot", 50)
    assert "Add a key" in str(w[0])
    ks.set(50, euler_pose(sk, HumanoidRoot=[100, 0, 0]))       # following the advice clears it
    assert not [x for x in ks.check() if x.kind == "over_half_turn"]


def test_check_flags_near_half_turns(sk):
    ks = KeyframeSet(sk, fps=30, n_frames=100)
    ks.set(0, euler_pose(sk))
    ks.set(40, euler_pose(sk, skullbase=[0, 175, 0]))
    kinds = [(x.kind, x.joint) for x in ks.check()]
    assert ("near_half_turn", "skullbase") in kinds


def test_check_flags_joint_limits_and_keys_outside_the_video(sk):
    ks = KeyframeSet(sk, fps=30, n_frames=100)
    ks.set(0, euler_pose(sk))
    ks.set(90, euler_pose(sk, l_knee=[-60, 0, 0]))            # a knee bent forwards
    limit = [x for x in ks.check() if x.kind == "joint_limit"]
    assert len(limit) == 1 and limit[0].joint == "l_knee" and "X angle -60.0°" in limit[0].message
    with pytest.raises(HumocapError, match="would leave the key at frame 90 outside the video"):
        ks.n_frames = 50                                      # keys are never orphaned
    assert ks.n_frames == 100 and ks.frames == [0, 90]
    # reopened against a shorter video: the key stays, and check() says where it is
    assert [x.frame for x in ks.check(video_frames=50) if x.kind == "outside_video"] == [90]


def test_check_on_decomposed_keys_does_not_invent_turns(sk, rng):
    # keys without entered Euler angles (e.g. from motion capture) near ±180° on one axis
    ks = KeyframeSet(sk, fps=30, n_frames=30)
    q = np.tile([1.0, 0, 0, 0], (len(sk), 1))
    for f, deg in ((0, 170.0), (10, -170.0), (20, 175.0)):
        q = q.copy()
        q[0] = quat_axis_y(deg)
        ks.set(f, Pose([0, 1, 0], q))
    assert not [x for x in ks.check() if x.kind == "over_half_turn"]


def test_motion_validation(sk):
    with pytest.raises(HumocapError, match="root_positions"):
        Motion(np.zeros((3, 3)), random_quats(np.random.default_rng(0), 4, 16), 30, sk)
    with pytest.raises(HumocapError, match="fps"):
        Motion(np.zeros((4, 3)), random_quats(np.random.default_rng(0), 4, 16), 0, sk)
