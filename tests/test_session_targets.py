"""Assisted posing in a PoseSession (humocap.posing): scripted drags on the demo skeleton with a
synthetic camera, one undo step per drag, flips that keep the projection, targets through
slider moves, key edits, auto-key off, merges and the key file."""

from __future__ import annotations

import numpy as np
import pytest

from humocap import HumocapError, KeyframeSet, Pose, Skeleton, Target, forward_kinematics
from humocap.camera import Camera
from humocap.demo import walk_motion
from humocap.session import PoseSession, WriteConflict

CAMERA = Camera.default(1280, 720)
POINTS = ("l_wrist", "r_wrist", "l_ankle", "r_ankle", "l_knee", "r_knee", "l_elbow", "r_elbow")


@pytest.fixture(scope="module")
def scene():
    """The humanoid walking, keys at frames 0 and 59, the truth at frame 30 and its pixels."""
    sk = Skeleton.humanoid()
    walk = walk_motion(sk, 60, 25)
    truth = walk.pose(30)
    return sk, walk, truth, pixels(sk, truth)


def pixels(sk, pose) -> dict[str, np.ndarray]:
    """Where every joint and site of ``pose`` projects in CAMERA (forward kinematics and the
    pinhole, not the code under test)."""
    _, tf = forward_kinematics(sk, pose.root_position, pose.rotations)
    uv = CAMERA.project(sk.point_positions(tf))
    return dict(zip(sk.point_names, uv))


def new_session(scene, path=None, **kwargs) -> PoseSession:
    sk, walk, _, _ = scene
    keys = KeyframeSet(sk, 25.0, 60, camera=CAMERA.to_dict())
    for f in (0, 59):
        keys.set(f, Pose.from_euler(sk, walk.root_positions[f], walk.pose(f).euler_angles(sk)))
    s = PoseSession(keys, path, autosave=path is not None, **kwargs)
    s.go_to(30)
    return s


def drag_to(s: PoseSession, point: str, uv, steps: int = 3):
    """A pointer drag of ``point`` from where it projects now to ``uv``: moves, then release."""
    here = pixels(s.skeleton, s.pose)[point]
    for t in np.linspace(0, 1, steps + 1)[1:]:
        s.drag(point, here + (np.asarray(uv) - here) * t)
    return s.drag(point, uv, final=True)


def max_error(s: PoseSession, want: dict, names) -> float:
    got = pixels(s.skeleton, s.pose)
    return max(float(np.linalg.norm(got[n] - want[n])) for n in names)


# ----------------------------------------------------------------------------- drags
def test_a_scripted_drag_sequence_meets_the_targets(scene):
    sk, _, _, true_uv = scene
    s = new_session(scene)
    assert not s.is_key and s.camera == CAMERA
    first = max_error(s, true_uv, POINTS)
    assert first > 5                                            # the interpolated pose is off
    for k, p in enumerate(POINTS, start=1):
        undo_before = len(s._undo)
        result = drag_to(s, p, true_uv[p])
        assert len(s._undo) == undo_before + 1                  # one undo step per drag
        assert s.is_key and s.keys.targets(30)[p] == Target(*true_uv[p])
        assert len(s.targets) == k and all(t.pinned for t in s.targets.values())
        assert s.pose is result.pose and s.keys[30] == result.pose
    assert max_error(s, true_uv, POINTS) < 1.0                  # the pose meets every target
    res = s.residuals()
    assert res.rms_px < 1.0 and np.nanmax(res.px) < 1.0
    assert int(res.pinned.sum()) == len(POINTS) and np.isnan(res["skullbase"])
    assert 0 <= res.rms_mm < 10                                 # < 1 px at ~4 m and f ≈ 1100 px


def test_moves_during_a_drag_change_only_the_pose(scene):
    _, _, _, true_uv = scene
    s = new_session(scene)
    keys_before, pose_before, undo_before = s.keys.snapshot(), s.pose, len(s._undo)
    version = s.version
    here = pixels(s.skeleton, s.pose)["l_wrist"]
    fit = s.drag("l_wrist", (here + true_uv["l_wrist"]) / 2)
    assert s.dragging == "l_wrist" and s.pose is fit.pose and s.pose is not pose_before
    assert s.keys.snapshot() == keys_before and s.version == version and len(s._undo) == undo_before
    assert np.linalg.norm(pixels(s.skeleton, s.pose)["l_wrist"] - (here + true_uv["l_wrist"]) / 2) < 1.0
    s.cancel_drag()                                             # abandoned: back to where it was
    assert s.pose is pose_before and s.dragging is None and s.keys.snapshot() == keys_before


def test_each_drag_starts_from_the_pose_before_it(scene, monkeypatch):
    from humocap import fit
    _, _, _, true_uv = scene
    s = new_session(scene)
    start = s.pose
    seen, solvers = [], []
    real, real_drag = fit.release_fit, fit.DragFit          # the release's fit (fit_pose inside it)

    def spy(*args, **kwargs):
        result = real(*args, **kwargs)
        seen.append((kwargs["init"], kwargs.get("flips", "auto"), kwargs.get("tol"), kwargs.get("neighbours"),
                     result.pose))
        return result

    class SpyDrag(real_drag):
        def __init__(self, *args, **kwargs):
            solvers.append((kwargs["init"], kwargs.get("tol")))
            super().__init__(*args, **kwargs)

        def move(self, point, uv):
            result = super().move(point, uv)
            seen.append(("move", point, result.pose))
            return result

    monkeypatch.setattr(fit, "release_fit", spy)
    monkeypatch.setattr(fit, "DragFit", SpyDrag)
    drag_to(s, "r_knee", true_uv["r_knee"], steps=2)
    # the moves: one solver for the drag, held towards the pose before it, loose tolerance
    assert len(solvers) == 1 and solvers[0][0] is start and solvers[0][1] == 1e-3
    assert [m[:2] for m in seen[:2]] == [("move", "r_knee"), ("move", "r_knee")]
    init, flips, tol, neighbours, _ = seen[2]          # the release: from the last move's pose
    assert init is seen[1][2] and flips == "auto" and tol is None
    assert [n is s.keys[f] for n, f in zip(neighbours, (0, 59))] == [True, True]     # neighbours decide
    s.drag("l_knee", true_uv["l_knee"])
    s.set_joint("l_elbow", [-20, 0, 0], degrees=True)   # another edit ends the drag that was not released
    assert s.dragging is None
    edited = s.pose
    s.drag("l_knee", true_uv["l_knee"])
    assert solvers[-1][0] is edited                     # a new drag, from the edited pose


def test_undo_and_redo_step_over_whole_drags(scene):
    _, _, _, true_uv = scene
    s = new_session(scene)
    before = s.pose
    drag_to(s, "l_ankle", true_uv["l_ankle"])
    after_one = s.pose
    drag_to(s, "r_ankle", true_uv["r_ankle"])
    after_two = s.pose
    s.undo()
    assert s.pose == after_one and list(s.targets) == ["l_ankle"]
    s.undo()
    assert not s.is_key and s.targets == {} and np.allclose(s.pose.rotations, before.rotations)
    s.redo()
    s.redo()
    assert s.pose == after_two and set(s.targets) == {"l_ankle", "r_ankle"}


def test_flip_keeps_the_projection_and_pins_the_branch(scene):
    sk, _, _, true_uv = scene
    s = new_session(scene)
    for p in ("l_elbow", "l_wrist", "l_knee", "l_ankle"):
        drag_to(s, p, true_uv[p])
    before_pose, before_uv = s.pose, pixels(sk, s.pose)
    old = s.last_fit.branches["l_elbow"]
    undo_before = len(s._undo)
    new = s.flip("l_elbow")
    assert len(s._undo) == undo_before + 1 and s.pose is new and s.keys[30] == new
    after_uv = pixels(sk, new)
    joints = sk.joint_names
    assert max(float(np.linalg.norm(after_uv[j] - before_uv[j])) for j in joints) < 1e-6
    _, tf0 = forward_kinematics(sk, before_pose.root_position, before_pose.rotations)
    _, tf1 = forward_kinematics(sk, new.root_position, new.rotations)
    wrist = sk.index("l_wrist")
    assert np.linalg.norm(tf1[wrist, :3, 3] - tf0[wrist, :3, 3]) > 0.01           # it moved in depth
    assert s.branches == {"l_elbow": "far" if old == "near" else "near"}
    assert s.keys.branches(30) == s.branches
    s.undo()
    assert s.pose == before_pose and s.branches == {}
    s.redo()
    assert s.branches == {"l_elbow": "far" if old == "near" else "near"}
    # the next drag keeps the pinned branch
    drag_to(s, "l_wrist", true_uv["l_wrist"] + np.array([3.0, 0.0]))
    assert s.last_fit.branches["l_elbow"] == s.branches["l_elbow"]


def test_alternatives_of_the_pose(scene):
    _, _, _, true_uv = scene
    s = new_session(scene)
    assert s.alternatives() == {}                                 # no targets yet
    for p in ("l_elbow", "l_wrist"):
        drag_to(s, p, true_uv[p])
    alts = s.alternatives()
    assert alts is s.last_fit.alternatives and {"l_shoulder", "l_elbow"} <= set(alts)
    assert all(len(a) == 2 and a[0].score <= a[1].score and {x.branch for x in a} == {"near", "far"}
               for a in alts.values())
    s.set_joint("r_knee", [30, 0, 0], degrees=True)              # another pose: ranked again
    again = s.alternatives()
    assert again is not alts and set(again) == set(alts) and s.alternatives() is again
    s.set_target("l_knee", pixels(s.skeleton, s.pose)["l_knee"])  # another target: ranked again
    third = s.alternatives()
    assert third is not again and "l_hip" in third and "l_hip" not in again


# ----------------------------------------------------------------------------- targets
def test_a_slider_move_keeps_the_targets_and_shows_the_residual(scene):
    _, _, _, true_uv = scene
    s = new_session(scene)
    for p in ("l_elbow", "l_wrist"):
        drag_to(s, p, true_uv[p])
    targets = s.targets
    assert s.residuals().rms_px < 1.0
    elbow = s.euler[s.skeleton.index("l_elbow")]
    s.set_joint("l_elbow", np.degrees(elbow) + [25, 0, 0], degrees=True)
    assert s.targets == targets and s.keys.targets(30) == targets
    res = s.residuals()
    assert res["l_elbow"] < 1.0 and res["l_wrist"] > 20            # the forearm moved off its target


def test_pin_unpin_and_clear_are_undoable(scene):
    _, _, _, true_uv = scene
    s = new_session(scene)
    s.set_target("l_wrist", true_uv["l_wrist"])                   # makes the key (auto-key)
    assert s.is_key and s.pose == s.keys[30]
    s.set_target("r_wrist", true_uv["r_wrist"] + 40, pinned=False)
    assert s.targets["r_wrist"] == Target(*(true_uv["r_wrist"] + 40), pinned=False)
    res = s.residuals()
    assert res.pinned.sum() == 1 and res["r_wrist"] > 50             # shown, not in the RMS
    assert res.rms_px == pytest.approx(res["l_wrist"])
    s.pin("r_wrist")
    assert s.targets["r_wrist"].pinned
    s.unpin("r_wrist")
    s.clear_target("l_wrist")
    assert list(s.targets) == ["r_wrist"]
    s.clear_targets()
    assert s.targets == {} and s.keys.targets(30) == {} and s.is_key
    for want in (["r_wrist"], ["l_wrist", "r_wrist"], ["l_wrist", "r_wrist"], ["l_wrist", "r_wrist"],
                 ["l_wrist"]):
        s.undo()
        assert sorted(s.targets) == want
    s.undo()
    assert not s.is_key                                              # the key came with the first target
    with pytest.raises(HumocapError, match="frame 30, point r_wrist: there is no target to pin"):
        s.pin("r_wrist")


def test_a_refit_uses_the_pinned_targets(scene):
    _, _, _, true_uv = scene
    s = new_session(scene)
    with pytest.raises(HumocapError, match="frame 30: there are no pinned targets"):
        s.refit()
    for p in ("l_knee", "l_ankle"):
        s.set_target(p, true_uv[p])
    assert s.residuals().rms_px > 2
    s.refit()
    assert s.residuals().rms_px < 1.0 and s.keys[30] == s.pose


def test_key_edits_carry_the_targets(scene):
    _, _, _, true_uv = scene
    s = new_session(scene)
    drag_to(s, "l_knee", true_uv["l_knee"])
    s.move_key(35)
    assert s.frame == 35 and s.keys.targets(35) == {"l_knee": Target(*true_uv["l_knee"])}
    assert s.keys.targets(30) == {}
    s.delete_key()
    assert s.targets == {} and s.keys.snapshot().targets == ()
    s.undo()
    assert s.keys.targets(35) == {"l_knee": Target(*true_uv["l_knee"])}


def test_without_auto_key_targets_wait_for_set_key(scene):
    _, _, _, true_uv = scene
    s = new_session(scene, auto_key=False)
    drag_to(s, "l_wrist", true_uv["l_wrist"])
    assert not s.is_key and s.has_pending_edit and list(s.targets) == ["l_wrist"]
    s.go_to(31)
    s.go_to(30)                                                    # moving away discards them
    assert s.targets == {} and not s.has_pending_edit
    drag_to(s, "l_wrist", true_uv["l_wrist"])
    s.flip("l_elbow")
    s.set_key()
    assert s.is_key and s.keys.targets(30) == {"l_wrist": Target(*true_uv["l_wrist"])}
    assert list(s.keys.branches(30)) == ["l_elbow"] and s.keys[30] == s.pose


def test_targets_are_saved_and_reopened(scene, tmp_path):
    _, _, _, true_uv = scene
    path = tmp_path / "walk.humocap.json"
    s = new_session(scene, path)
    try:
        for p in ("l_ankle", "r_ankle", "l_wrist"):
            drag_to(s, p, true_uv[p])
        s.unpin("l_wrist")
        s.flip("l_knee")
        s.flush()
        targets, branches, pose = s.targets, s.branches, s.pose
    finally:
        s.close()
    again = PoseSession.open(path, autosave=False)
    again.go_to(30)
    assert again.targets == targets and again.branches == branches and again.pose == pose
    assert again.targets["l_wrist"].pinned is False and again.camera == CAMERA


def test_a_merge_takes_a_key_with_its_targets(scene, tmp_path):
    _, _, _, true_uv = scene
    path = tmp_path / "shared.humocap.json"
    new_session(scene).keys.save(path)
    a, b = PoseSession.open(path), PoseSession.open(path)
    try:
        a.go_to(30)
        a.set_target("l_wrist", true_uv["l_wrist"])
        a.flush()
        b.go_to(30)
        b.set_target("l_wrist", true_uv["l_wrist"])
        b.set_target("r_wrist", true_uv["r_wrist"])                # the same pose, other targets
        with pytest.raises(WriteConflict):
            b.flush()
        assert b.merge(apply=False).conflicts == (30,)
        b.merge(prefer="theirs")
        assert b.targets == {"l_wrist": Target(*true_uv["l_wrist"])}
    finally:
        a.close()
        b.close()


# ----------------------------------------------------------------------------- bad input
def test_bad_drags_name_the_frame_and_the_point(scene):
    s = new_session(scene)
    with pytest.raises(HumocapError, match=r"frame 30, point l_wrist: \(1300.0, 10.0\) is outside the 1280×720 "
                                           "image"):
        s.drag("l_wrist", (1300, 10))
    with pytest.raises(HumocapError, match="frame 30, point l_wrist: expected finite"):
        s.drag("l_wrist", (np.nan, 10))
    with pytest.raises(HumocapError, match=r"frame 30: unknown point 'l_wirst' \(did you mean 'l_wrist'\?\)"):
        s.drag("l_wirst", (10, 10))
    with pytest.raises(HumocapError, match="frame 30: 'sacroiliac' is not a limb"):
        s.flip("sacroiliac")
    with pytest.raises(HumocapError, match="frame 30, point l_wrist: expected a pair"):
        s.set_target("l_wrist", 5)
    assert s.dragging is None and not s.can_undo


def test_the_session_needs_a_camera(scene):
    sk = scene[0]
    keys = KeyframeSet(sk, 25.0, 60)
    s = PoseSession(keys, autosave=False)
    with pytest.raises(HumocapError, match="camera: this session has none"):
        s.drag("l_wrist", (10, 10))
    small = Camera.default(640, 360)
    s2 = PoseSession(keys, autosave=False, camera=small)
    assert s2.camera is small
    s2.set_camera(CAMERA.to_dict())                                 # the key file's camera wins
    assert s2.camera == CAMERA
    with pytest.raises(HumocapError, match="camera: expected a humocap.camera.Camera"):
        PoseSession(keys, autosave=False, camera=CAMERA.to_dict())


# ----------------------------------------------------------------------------- the subject's size
def test_the_subject_s_size_is_an_undoable_saved_edit_that_keeps_every_key_s_angles(tmp_path):
    from humocap.sizing import with_segment_scales

    sk = Skeleton.humanoid(1.75)
    keys = KeyframeSet(sk, 25, 50)
    pose = Pose.from_euler(sk, [0.1, 0.9, 0.2], np.radians(np.full((len(sk), 3), 10.0)))
    keys.set(10, pose)
    path = tmp_path / "size.humocap.json"
    session = PoseSession(keys, path, camera=Camera.default(640, 360))
    session.go_to(10)
    hand = session.skeleton.point_names.index("l_wrist")
    before = forward_kinematics(sk, pose.root_position, pose.rotations)[0][hand]
    small = sk.resized(height=1.55)
    session.set_skeleton(small)
    session.set_skeleton(with_segment_scales(small, {"l_elbow": 1.1}))    # one run of size edits
    assert session.skeleton.height != sk.height and np.array_equal(session.keys[10].rotations, pose.rotations)
    after = forward_kinematics(session.skeleton, pose.root_position, pose.rotations)[0][hand]
    assert np.linalg.norm(after - before) > 0.01                          # the model changed size
    session.save()
    assert KeyframeSet.load(path).skeleton == session.skeleton             # saved with the keys
    session.undo()                                                         # the whole run, one step
    assert session.skeleton == sk and np.array_equal(session.keys[10].rotations, pose.rotations)
    session.redo()
    assert session.skeleton.height == pytest.approx(with_segment_scales(small, {"l_elbow": 1.1}).height)
    with pytest.raises(HumocapError, match="same joints"):
        session.set_skeleton("tall")
    session.close()
