"""2D targets and pinned depth branches on keys (humocap.targets, KeyframeSet): they belong to
their key, go with it through edits, snapshots and merges, are checked naming the frame and
the point, and the key-frame check warns about keys that miss their targets."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from humocap import HumocapError, KeyframeSet, Motion, Pose, Skeleton, Target
from humocap.camera import Camera
from humocap.targets import limb_names, scale_pixels, target_residuals


@pytest.fixture
def sk():
    return Skeleton.humanoid()


@pytest.fixture
def ks(sk):
    keys = KeyframeSet(sk, fps=25, n_frames=100)
    keys.set(10, Pose.rest(sk))
    keys.set(20, Pose.from_euler(sk, [0, 1, 0], np.zeros((len(sk), 3))))
    return keys


# ----------------------------------------------------------------------------- the value
def test_a_target_is_two_finite_floats_and_a_pinned_flag():
    t = Target(3, 4.5)
    assert (t.u, t.v, t.pinned) == (3.0, 4.5, True) and type(t.u) is float and t.uv == (3.0, 4.5)
    assert Target(1, 2, pinned=False).pinned is False
    with pytest.raises(dataclasses.FrozenInstanceError):
        t.u = 5.0                                          # type: ignore[misc]
    for bad in (np.nan, np.inf, "3", None, True):
        with pytest.raises(HumocapError, match="u: expected a finite number"):
            Target(bad, 1.0)                               # type: ignore[arg-type]
    with pytest.raises(HumocapError, match="pinned"):
        Target(1.0, 2.0, pinned="yes")                     # type: ignore[arg-type]


def test_the_limbs_are_the_joints_that_move_one_segment_with_one_end(sk):
    assert limb_names(sk) == ("l_hip", "l_knee", "l_ankle", "r_hip", "r_knee", "r_ankle", "skullbase",
                              "l_shoulder", "l_elbow", "l_wrist", "r_shoulder", "r_elbow", "r_wrist")


@pytest.mark.parametrize("skeleton", ["humanoid", "no sites"])
def test_the_limbs_are_those_the_solver_can_flip(sk, skeleton):
    from humocap import fit
    if skeleton == "no sites":
        sk = Skeleton(sk.joint_names, sk.parents, sk.offsets, sk.euler_orders, sk.limits)
    cam = Camera.default(640, 360)
    pose = Pose(sk.offsets[0] + [0, 0, 0.5], Pose.rest(sk).rotations)
    flippable = []
    for name in sk.joint_names:
        try:
            fit.branch(sk, cam, pose, name)
            flippable.append(name)
        except HumocapError as exc:
            assert "limb" in str(exc)
    assert limb_names(sk) == tuple(flippable)


# ----------------------------------------------------------------------------- on keys
def test_targets_and_branches_are_set_read_and_cleared_per_key(ks):
    assert ks.targets(10) == {} and ks.branches(10) == {} and ks.targets(55) == {}
    ks.set_target(10, "l_wrist", (100, 200.5))
    ks.set_target(10, "skull_vertex_pt", np.array([300.0, 40.0]), pinned=False)
    ks.set_branch(10, "l_elbow", "far")
    assert ks.targets(10) == {"l_wrist": Target(100.0, 200.5), "skull_vertex_pt": Target(300.0, 40.0, False)}
    assert ks.branches(10) == {"l_elbow": "far"} and ks.targets(20) == {}
    got = ks.targets(10)
    got["r_wrist"] = Target(1, 1)                          # a copy: the key is not changed
    assert "r_wrist" not in ks.targets(10)
    ks.set_target(10, "l_wrist", None)
    assert list(ks.targets(10)) == ["skull_vertex_pt"]
    ks.set_branch(10, "l_elbow", None)
    assert ks.branches(10) == {}
    ks.set_targets(20, {"l_knee": (5, 6), "r_knee": Target(7, 8, False)})
    assert ks.targets(20) == {"l_knee": Target(5, 6), "r_knee": Target(7, 8, False)}
    ks.set_targets(20, None)
    ks.set_branches(20, {"r_knee": "near", "skullbase": "far"})
    assert ks.targets(20) == {} and ks.branches(20) == {"r_knee": "near", "skullbase": "far"}


def test_a_target_needs_a_key(ks):
    with pytest.raises(HumocapError, match=r"frame 11: there is no key here.*belongs to a key"):
        ks.set_target(11, "l_wrist", (1, 2))
    with pytest.raises(HumocapError, match="frame 11: there is no key"):
        ks.set_branch(11, "l_elbow", "near")
    with pytest.raises(HumocapError, match="outside the video"):
        ks.set_target(100, "l_wrist", (1, 2))


@pytest.mark.parametrize("point, uv, match", [
    ("l_wrst", (1, 2), r"frame 10: unknown point 'l_wrst' \(did you mean 'l_wrist'\?\).*16 joints.*12 sites"),
    (3, (1, 2), "frame 10: unknown point 3"),
    ("l_wrist", (1, np.nan), r"frame 10, point l_wrist: expected finite pixel coordinates, got \(1.0, nan\)"),
    ("l_wrist", (np.inf, 2), "frame 10, point l_wrist: expected finite"),
    ("l_wrist", (1, 2, 3), r"frame 10, point l_wrist: expected a pair \(u, v\)"),
    ("l_wrist", 5.0, r"frame 10, point l_wrist: expected a pair \(u, v\)"),
    ("l_wrist", "12", r"frame 10, point l_wrist: expected a pair \(u, v\)"),
    ("l_wrist", (True, 2), r"frame 10, point l_wrist: expected a pair \(u, v\)"),
    ("l_wrist", ("1", "2"), r"frame 10, point l_wrist: expected a pair \(u, v\)"),
    ("l_wrist", {"u": 1, "v": 2}, r"frame 10, point l_wrist: expected a pair \(u, v\)"),
])
def test_bad_targets_name_the_frame_and_the_point(ks, point, uv, match):
    before = ks.targets(10)
    with pytest.raises(HumocapError, match=match):
        ks.set_target(10, point, uv)
    with pytest.raises(HumocapError, match=match):
        ks.set_targets(10, {"r_wrist": (1, 1), point: uv})            # all or none
    assert ks.targets(10) == before


def test_bad_branches_name_the_frame_and_the_limb(ks):
    with pytest.raises(HumocapError, match=r"frame 10: 'l_elbw' is not a limb \(did you mean 'l_elbow'\?\); "
                                           "limbs are l_hip, "):
        ks.set_branch(10, "l_elbw", "near")
    with pytest.raises(HumocapError, match="frame 10: 'HumanoidRoot' is not a limb"):
        ks.set_branch(10, "HumanoidRoot", "near")
    with pytest.raises(HumocapError, match="frame 10, limb l_elbow: expected 'near', 'far' or None, got 'left'"):
        ks.set_branch(10, "l_elbow", "left")
    with pytest.raises(HumocapError, match="frame 10, limb l_elbow: expected 'near' or 'far', got None"):
        ks.set_branches(10, {"l_elbow": None})
    with pytest.raises(HumocapError, match="frame 10: expected targets as a mapping"):
        ks.set_targets(10, [("l_wrist", (1, 2))])


def test_targets_go_with_their_key(ks, sk):
    ks.set_target(10, "l_wrist", (1, 2))
    ks.set_branch(10, "l_knee", "near")
    ks.set(10, Pose.from_euler(sk, [0, 1, 0], np.full((len(sk), 3), 0.1)))   # a slider move keeps them
    assert ks.targets(10) == {"l_wrist": Target(1, 2)} and ks.branches(10) == {"l_knee": "near"}
    ks.move(10, 30)                                                          # moving the key moves them
    assert ks.targets(30) == {"l_wrist": Target(1, 2)} and ks.branches(30) == {"l_knee": "near"}
    assert ks.targets(10) == {} and ks.branches(10) == {}
    ks.set(10, Pose.rest(sk))                                                # a new key there has none
    assert ks.targets(10) == {}
    ks.remove(30)                                                            # deleting the key drops them
    ks.set(30, Pose.rest(sk))
    assert ks.targets(30) == {} and ks.branches(30) == {}


def test_snapshots_hold_the_targets_for_undo(ks):
    ks.set_target(10, "l_wrist", (1, 2))
    snap = ks.snapshot()
    assert snap.targets == ((10, {"l_wrist": Target(1, 2)}),)
    ks.set_target(10, "l_wrist", (5, 6))
    ks.set_target(20, "r_knee", (7, 8), pinned=False)
    ks.set_branch(20, "r_knee", "far")
    assert ks.snapshot() != snap
    assert snap.targets == ((10, {"l_wrist": Target(1, 2)}),)                 # the snapshot did not change
    ks.restore(snap)
    assert ks.targets(10) == {"l_wrist": Target(1, 2)} and ks.targets(20) == {} and ks.branches(20) == {}
    assert ks.snapshot() == snap
    ks.remove(10)                                                            # its targets go with the key ...
    ks.restore(snap)
    assert ks.targets(10) == {"l_wrist": Target(1, 2)}                       # ... and come back with it


def test_a_copy_of_the_set_has_its_own_targets(ks):
    ks.set_target(10, "l_wrist", (1, 2))
    other = dataclasses.replace(ks, notes="copy")
    other.set_target(10, "l_wrist", (9, 9))
    assert ks.targets(10) == {"l_wrist": Target(1, 2)} and other.targets(10) == {"l_wrist": Target(9, 9)}
    with pytest.raises(HumocapError, match="frame 50: there is no key"):
        dataclasses.replace(ks, _targets={50: {"l_wrist": Target(1, 2)}})


def test_from_motion_keys_have_no_targets(sk):
    m = Motion(np.zeros((5, 3)), np.tile([1.0, 0, 0, 0], (5, len(sk), 1)), 25.0, sk)
    keys = KeyframeSet.from_motion(m, [0, 4])
    assert keys.targets(0) == {} and keys.snapshot().targets == ()


def test_take_copies_keys_with_their_targets_as_one_unit(ks, sk):
    theirs = KeyframeSet(sk, fps=25, n_frames=100)
    theirs.set(10, Pose.rest(sk))
    theirs.set(40, Pose.rest(sk))
    theirs.set_target(40, "l_wrist", (3, 4))
    theirs.set_branch(40, "l_elbow", "near")
    assert ks.same_key(10, theirs) and not ks.same_key(40, theirs)
    theirs.set_target(10, "r_wrist", (1, 1))
    assert not ks.same_key(10, theirs)                    # same pose, other targets: another key
    ks.take(theirs, [10, 40])
    assert ks.targets(10) == {"r_wrist": Target(1, 1)} and ks.targets(40) == {"l_wrist": Target(3, 4)}
    assert ks.branches(40) == {"l_elbow": "near"} and ks.same_key(40, theirs)
    with pytest.raises(HumocapError, match="no key at frames"):
        ks.take(theirs, [20])


# ----------------------------------------------------------------------------- residuals
def _camera() -> Camera:
    return Camera(640, 480, focal=500.0)          # at the origin, looking along +Z


def test_residuals_in_pixels_and_millimetres_at_the_points_depth(sk):
    pose = Pose(np.array([0.0, 0.0, 4.0]), Pose.rest(sk).rotations)   # the root 4 m along the optical axis
    res = target_residuals(sk, _camera(), pose, {
        "HumanoidRoot": Target(329.5, 239.5),                          # the root projects to the centre
        "l_wrist": Target(0.0, 0.0, pinned=False)})
    assert res["HumanoidRoot"] == pytest.approx(10.0, abs=1e-9)
    assert res.mm[0] == pytest.approx(10 * 4.0 / 500 * 1000, abs=1e-6)   # 80 mm
    assert res.rms_px == pytest.approx(10.0, abs=1e-9)                  # over the pinned target only
    assert res.pinned.sum() == 1 and np.isfinite(res["l_wrist"]) and np.isnan(res["r_wrist"])
    assert res.worst(3) == [("HumanoidRoot", pytest.approx(10.0))]
    empty = target_residuals(sk, _camera(), pose, {})
    assert np.isnan(empty.rms_px) and np.isnan(empty.px).all()


def test_scale_pixels_maps_pixel_edges_like_camera_scaled():
    np.testing.assert_allclose(scale_pixels([[-0.5, -0.5], [319.5, 179.5]], (640, 360), (1280, 720)),
                               [[-0.5, -0.5], [639.5, 359.5]])
    np.testing.assert_allclose(scale_pixels([639.5, 359.5], (1280, 720), (640, 360)), [319.5, 179.5])
    with pytest.raises(HumocapError, match="sizes"):
        scale_pixels([1, 2], (0, 360), (1280, 720))
    with pytest.raises(HumocapError, match="uv"):
        scale_pixels([1, np.nan], (640, 360), (1280, 720))


# ----------------------------------------------------------------------------- the check
def test_the_check_warns_about_keys_far_from_their_pinned_targets(sk):
    cam = _camera()
    keys = KeyframeSet(sk, fps=25, n_frames=100, camera=cam.to_dict())
    root = np.array([0.0, 0.0, 4.0])
    keys.set(10, Pose(root, Pose.rest(sk).rotations))
    keys.set(20, Pose(root, Pose.rest(sk).rotations))
    # the root projects to the image centre (319.5, 239.5): a target 20 px off, and one on it
    keys.set_targets(10, {"HumanoidRoot": (339.5, 239.5)})
    keys.set_targets(20, {"HumanoidRoot": (319.5, 239.5)})
    only = [w for w in keys.check() if w.kind == "high_residual"]
    assert [(w.frame, w.joint) for w in only] == [(10, "HumanoidRoot")]
    assert "frame 10: the pose is 20.0 px RMS from its 1 pinned target (more than 8 px)" in only[0].message
    assert "worst: HumanoidRoot 20.0 px" in only[0].message
    assert not [w for w in keys.check(residual_px=25) if w.kind == "high_residual"]
    keys.set_target(10, "HumanoidRoot", (339.5, 239.5), pinned=False)          # unpinned: not used
    assert not [w for w in keys.check() if w.kind == "high_residual"]
    keys.camera = None                                                         # no camera: not checked
    keys.set_target(10, "HumanoidRoot", (339.5, 239.5))
    assert not [w for w in keys.check() if w.kind == "high_residual"]
    assert [w.frame for w in keys.check(camera=cam) if w.kind == "high_residual"] == [10]
    keys.camera = {"focal": 1000}
    with pytest.raises(HumocapError, match="camera: the key set's camera cannot be used"):
        keys.check()
    with pytest.raises(HumocapError, match="residual_px"):
        keys.check(residual_px=0, camera=cam)


def test_the_check_names_the_worst_points_first(sk):
    cam = _camera()
    keys = KeyframeSet(sk, fps=25, n_frames=100, camera=cam.to_dict())
    keys.set(10, Pose(np.array([0.0, 0.0, 4.0]), Pose.rest(sk).rotations))
    # targets put 0, 30, 12 and 6 px from where each point projects (along u)
    uv = {p: (u + d, v) for (p, d), (u, v) in zip(
        {"l_hip": 0, "r_hip": 30, "skullbase": 12, "l_ankle": 6}.items(),
        [cam.project(x) for x in _points(sk, keys[10], ["l_hip", "r_hip", "skullbase", "l_ankle"])])}
    keys.set_targets(10, uv)
    (w,) = [w for w in keys.check() if w.kind == "high_residual"]
    rms = np.sqrt((0 + 30 ** 2 + 12 ** 2 + 6 ** 2) / 4)                 # 16.4 px
    assert f"{rms:.1f} px RMS from its 4 pinned targets" in w.message
    assert "worst: r_hip 30.0 px, skullbase 12.0 px, l_ankle 6.0 px" in w.message and w.joint == "r_hip"


def _points(sk, pose, names):
    from humocap import forward_kinematics
    _, tf = forward_kinematics(sk, pose.root_position, pose.rotations)
    allp = sk.point_positions(tf)
    return [allp[sk.point_names.index(n)] for n in names]
