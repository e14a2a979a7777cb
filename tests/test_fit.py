"""humocap.fit: the 2D-target fit, its Jacobian, limits, prior, robust loss, depth flips, bad input.

Expected values come from the data (poses projected by ``Camera.project`` of
``forward_kinematics``), never from the code under test.
"""

from __future__ import annotations

import numpy as np
import pytest
from finite_diff import nudged  # tests/ is on sys.path
from hypothesis import given, settings
from hypothesis import strategies as st

import humocap
from humocap import _quat, forward_kinematics
from humocap.camera import Camera
from humocap.errors import HumocapError
from humocap.fit import ANATOMICAL_LIMITS_DEG, anatomical_limits, branch, depth_alternatives, fit_pose, flip
from humocap.fit._model import camera_base, model_for, project
from humocap.fit.depth import inbetween

SK = humocap.Skeleton.humanoid(1.75)
CAM = Camera.default(1920, 1080)


def points(pose, sk=SK):
    _, tf = forward_kinematics(sk, pose.root_position, pose.rotations)
    return sk.point_positions(tf)


def pixels(pose, cam=CAM, sk=SK):
    return cam.project(points(pose, sk))


def posed(**joints_deg):
    pose = humocap.Pose.rest(SK)
    for name, angles in joints_deg.items():
        pose = pose.with_joint(SK, name, angles, degrees=True)
    return pose


ARMS_BENT = dict(l_elbow=(-70, 0, 0), r_elbow=(-40, 10, 0), l_shoulder=(-30, 0, 20),
                 r_shoulder=(-50, 0, -10), l_hip=(-30, 0, 5), l_knee=(40, 0, 0), r_knee=(10, 0, 0))


# ---------------------------------------------------------------------------- kernel
def test_the_jacobian_matches_finite_differences(rng):
    m = model_for(SK)
    B = 2
    e = rng.normal(0, 0.5, (B, len(SK), 3))
    q = _quat.from_rotvec(rng.normal(0, 1, (B, 3)))
    t = np.array([[0.1, 0.9, -0.2], [-0.3, 1.0, 0.4]])
    idx = np.arange(m.n_points)
    base = camera_base(CAM)
    T, R, M2 = m.frames(t, q, e, base)
    Xc = m.points_of(T, idx)
    jac = m.pixel_jacobian(CAM.focal, Xc, T, m.axes(T, R, M2, base), CAM.rotation, idx).reshape(B, -1, 2, m.n_params)
    P, W, _ = m.fk(t, q, e)
    uv = project(CAM, m.points(P, W, idx))[0]
    np.testing.assert_allclose(uv, CAM.project(m.points(P, W, idx).reshape(-1, 3)).reshape(uv.shape), atol=1e-9)
    h = 1e-6
    for k in range(m.n_params):
        P2, W2, _ = m.fk(*nudged(t, q, e, k, h))
        num = (project(CAM, m.points(P2, W2, idx))[0] - uv) / h
        np.testing.assert_allclose(jac[..., k], num, atol=2e-3 * max(1.0, np.abs(num).max()))


def test_the_kernel_fk_is_forward_kinematics(rng):
    m = model_for(SK)
    e = rng.normal(0, 0.7, (3, len(SK), 3))
    q = _quat.from_rotvec(rng.normal(0, 1, (3, 3)))
    t = rng.normal(size=(3, 3))
    P, W, _ = m.fk(t, q, e)
    local = np.stack([humocap.rotations.quat_from_euler_per_joint(e[b, 1:], SK.euler_orders[1:]) for b in range(3)])
    rot = np.concatenate([q[:, None], local], axis=1)
    pos, tf = forward_kinematics(SK, t, rot)
    np.testing.assert_allclose(P, pos, atol=1e-12)
    np.testing.assert_allclose(m.points(P, W), SK.point_positions(tf), atol=1e-12)


# ---------------------------------------------------------------------------- fitting
def test_a_perturbed_start_recovers_the_pose_exactly(rng):
    truth = posed(**ARMS_BENT)
    start_e = truth.euler + np.radians(10) * rng.choice([-1, 1], truth.euler.shape)
    start = humocap.Pose.from_euler(SK, truth.root_position + [0.05, -0.03, 0.05], start_e)
    r = fit_pose(SK, CAM, pixels(truth), init=start, flips="keep")
    err = np.linalg.norm(points(r.pose) - points(truth), axis=1)
    assert r.converged
    assert r.rms_px < 1e-3
    assert err.max() < 1e-3                     # metres: 1 mm
    assert r.residuals_px.shape == (len(SK.point_names),)


def test_the_result_is_a_pose_with_euler_angles_sliders_continue_from():
    truth = posed(**ARMS_BENT)
    r = fit_pose(SK, CAM, pixels(truth), init=posed(l_elbow=(-60, 0, 0)), flips="keep")
    assert r.pose.euler is not None and r.pose.euler_orders == SK.euler_orders
    q = humocap.rotations.quat_from_euler_per_joint(r.pose.euler, SK.euler_orders)
    assert np.all(humocap.rotations.quat_angle(q, r.pose.rotations) < 1e-6)
    keys = humocap.KeyframeSet(SK, 25, 10)
    keys.set(0, r.pose)                          # accepted as a key


def test_residuals_are_nan_without_a_target_and_name_the_points():
    truth = posed(**ARMS_BENT)
    uv = pixels(truth)
    tg = {n: uv[SK.point_index(n)] for n in ("l_hip", "r_hip", "l_shoulder", "r_shoulder", "l_elbow", "l_wrist")}
    r = fit_pose(SK, CAM, tg, init=truth, flips="keep")
    assert np.isnan(r.residual("r_wrist")) and np.isfinite(r.residual("l_wrist"))
    assert np.sum(np.isfinite(r.residuals_px)) == 6
    assert r.rms_px == pytest.approx(np.sqrt(np.nanmean(r.residuals_px ** 2)))


def test_joints_without_targets_and_unseen_twists_stay_where_the_user_left_them():
    init = posed(r_elbow=(-40, 30, 0), r_shoulder=(-20, 15, 0), l_elbow=(-30, 0, 0))
    uv = pixels(init)
    tg = {n: uv[SK.point_index(n)] for n in ("l_hip", "r_hip", "l_shoulder", "r_shoulder", "l_elbow")}
    tg["l_wrist"] = uv[SK.point_index("l_wrist")] + [12.0, -8.0]       # drag the left wrist
    r = fit_pose(SK, CAM, tg, init=init, flips="keep")
    assert r.residual("l_wrist") < 0.5
    for joint in ("r_elbow", "r_shoulder", "r_wrist", "l_knee", "skullbase"):
        j = SK.index(joint)
        assert np.degrees(humocap.rotations.quat_angle(r.pose.rotations[j], init.rotations[j])) < 0.5, joint


def test_the_fit_keeps_to_the_anatomical_limits():
    # a knee bent backwards 40° projects like a knee bent forwards; the limits pick forwards
    truth = posed(l_knee=(40, 0, 0), l_hip=(-20, 0, 0))
    wrong = posed(l_knee=(-40, 0, 0), l_hip=(20, 0, 0))
    uv = pixels(truth)
    r = fit_pose(SK, CAM, uv, init=wrong, flips="keep")
    lim = anatomical_limits(SK)
    e = r.pose.euler
    assert np.all(e[1:] >= lim[1:, :, 0] - 1e-9) and np.all(e[1:] <= lim[1:, :, 1] + 1e-9)


def test_one_wrong_target_does_not_wreck_the_pose_with_the_robust_loss():
    truth = posed(**ARMS_BENT)
    uv = pixels(truth)
    bad = uv.copy()
    bad[SK.index("r_wrist")] += [150.0, 90.0]                         # a wrong detection
    start = posed(l_elbow=(-50, 0, 0), r_elbow=(-30, 0, 0))
    errs = {}
    for loss in ("huber", "squared"):
        r = fit_pose(SK, CAM, bad, init=start, loss=loss, flips="keep")
        others = [i for i in range(len(SK.point_names)) if SK.point_names[i] not in
                  ("r_wrist", "r_dactylion_pt", "r_metacarpal_phalanx_2_pt")]
        errs[loss] = np.median(np.linalg.norm(pixels(r.pose)[others] - uv[others], axis=1))
    assert errs["huber"] < 0.5 * errs["squared"]
    assert errs["huber"] < 2.0


@pytest.mark.parametrize("heading", [0, 90, 180, 270, 135])
def test_the_default_start_does_not_depend_on_the_person_facing_the_camera(heading):
    truth = posed(l_elbow=(-50, 0, 0), r_elbow=(-20, 0, 0), l_knee=(20, 0, 0), r_shoulder=(-20, 0, -15))
    turned = _quat.from_euler(np.radians([heading, 0, 0]), "YXZ")
    e = truth.euler.copy()
    e[0] = np.radians([heading, 0, 0])
    truth = humocap.Pose.from_euler(SK, [0.2, 0.95, -0.5], e)
    assert np.allclose(truth.rotations[0], turned) or np.allclose(truth.rotations[0], -turned)
    r = fit_pose(SK, CAM, pixels(truth))
    assert r.rms_px < 1.0
    # the body's heading: the lines through the hips and through the shoulders (the root,
    # pelvis and trunk rotations share it, so the root's own rotation is not the measure)
    for a, b in (("l_hip", "r_hip"), ("l_shoulder", "r_shoulder")):
        u, v = (points(p)[SK.index(a)] - points(p)[SK.index(b)] for p in (r.pose, truth))
        assert np.degrees(np.arccos(np.clip(np.dot(u, v) / np.linalg.norm(u) / np.linalg.norm(v), -1, 1))) < 20


def test_a_drag_from_the_previous_pose_follows_with_one_target_moved():
    pose = posed(**ARMS_BENT)
    uv = pixels(pose)
    uv[SK.index("l_wrist")] += [20.0, -15.0]
    r = fit_pose(SK, CAM, uv, init=pose, flips="keep", tol=1e-3)
    assert r.residual("l_wrist") < 2.0 and r.iterations <= 30


# ---------------------------------------------------------------------------- depth flips
@pytest.mark.parametrize("limb", ["l_elbow", "l_shoulder", "r_knee", "l_hip"])
def test_a_flip_keeps_the_joints_pixels_and_moves_the_limb_in_depth(limb):
    pose = posed(**ARMS_BENT)
    flipped = flip(pose, limb, SK, CAM)
    before, after = pixels(pose), pixels(flipped)
    J = len(SK)
    np.testing.assert_allclose(after[:J], before[:J], atol=1e-6)
    end = {"l_elbow": "l_wrist", "l_shoulder": "l_elbow", "r_knee": "r_ankle", "l_hip": "l_knee"}[limb]
    moved = np.linalg.norm(points(flipped)[SK.index(end)] - points(pose)[SK.index(end)])
    assert moved > 0.01
    assert branch(SK, CAM, flipped, limb) != branch(SK, CAM, pose, limb)
    back = flip(flipped, limb, SK, CAM)
    np.testing.assert_allclose(points(back), points(pose), atol=1e-6)


def test_neighbouring_keys_rank_the_true_branch_first():
    truth = posed(**ARMS_BENT)
    neighbours = [posed(**{**ARMS_BENT, "l_elbow": (-60, 0, 0)}), posed(**{**ARMS_BENT, "l_elbow": (-80, 0, 0)})]
    wrong = flip(truth, "l_elbow", SK, CAM)
    alts = depth_alternatives(SK, CAM, wrong, pixels(truth), neighbours=neighbours)
    best = alts["l_elbow"][0]
    assert best.branch == branch(SK, CAM, truth, "l_elbow")
    assert not best.current and best.neighbours_deg < alts["l_elbow"][1].neighbours_deg
    assert np.linalg.norm(points(best.pose) - points(truth), axis=1).max() < 0.01


def _swung(pose, joint, q_from, q_to, u):
    """``pose`` with ``joint``'s local rotation at ``u`` along the slerp from q_from to q_to
    (u outside [0, 1]: the same turn continued)."""
    q = np.array(pose.rotations)
    q[SK.index(joint)] = _quat.slerp(q_from, _quat.shortest(q_from, q_to), np.array(u))
    return humocap.Pose(pose.root_position, q)


def test_the_in_between_at_the_keys_time_ranks_the_true_branch_where_the_mean_does_not():
    # Fast, uneven motion: a key 0.1 s before and one 0.9 s after; the forearm turns at a
    # steady rate from just before the truth, through the other branch, 2.5 times as far.
    # The keys' mean direction lies nearer the other branch; the in-between at this key's
    # time (a tenth of the way) is the truth.
    truth = posed(**{**ARMS_BENT, "l_shoulder": (-80, 0, 0)})
    want = branch(SK, CAM, truth, "l_elbow")
    wrong = flip(truth, "l_elbow", SK, CAM, limits=None, exact=False)    # the hand cannot follow exactly
    qt, qw = truth.rotations[SK.index("l_elbow")], wrong.rotations[SK.index("l_elbow")]
    keys = [_swung(truth, "l_elbow", qt, qw, -2.5 / 9), _swung(truth, "l_elbow", qt, qw, 2.5)]
    mid = inbetween(keys, [-0.1, 0.9])
    np.testing.assert_allclose(points(mid), points(truth), atol=1e-9)
    by_mean = depth_alternatives(SK, CAM, wrong, pixels(truth), neighbours=keys, limits=None)["l_elbow"]
    assert by_mean[0].branch != want                     # the mean cue fails here
    by_time = depth_alternatives(SK, CAM, wrong, pixels(truth), neighbours=keys, neighbour_times=[-0.1, 0.9],
                                 limits=None)["l_elbow"]
    assert by_time[0].branch == want
    assert by_time[0].neighbours_deg < 1.0 < by_time[1].neighbours_deg
    assert np.linalg.norm(points(by_time[0].pose) - points(truth), axis=1).max() < 0.01


def test_with_keys_on_one_side_the_nearest_decides():
    far = posed(**{**ARMS_BENT, "l_elbow": (-20, 0, 0)})
    near = posed(**{**ARMS_BENT, "l_elbow": (-60, 0, 0)})
    np.testing.assert_allclose(points(inbetween([far, near], [-0.4, -0.2])), points(near), atol=0)
    np.testing.assert_allclose(points(inbetween([near, far], [0.2, 0.4])), points(near), atol=0)
    # both sides: a quarter of the way from the key before to the key after
    q = np.array(near.rotations)
    j = SK.index("l_elbow")
    q[j] = _quat.slerp(near.rotations[j], _quat.shortest(near.rotations[j], far.rotations[j]), np.array(0.25))
    quarter = humocap.Pose(near.root_position, q)
    np.testing.assert_allclose(points(inbetween([far, near], [0.3, -0.1])), points(quarter), atol=1e-9)
    elbow = np.degrees(quarter.euler_angles(SK)[j])
    np.testing.assert_allclose(elbow, [-50, 0, 0], atol=1e-6)     # 60° → 20° about one axis: 50° at 1/4


@pytest.mark.parametrize("times", [[-0.1], [-0.1, 0.0], [-0.1, float("nan")], "soon"])
def test_bad_neighbour_times_are_refused(times):
    truth = posed(**ARMS_BENT)
    with pytest.raises(HumocapError, match="neighbour_times"):
        depth_alternatives(SK, CAM, truth, pixels(truth), neighbours=[truth, truth], neighbour_times=times)


def test_pinned_branches_are_kept():
    truth = posed(**ARMS_BENT)
    other = "near" if branch(SK, CAM, truth, "l_elbow") == "far" else "far"
    r = fit_pose(SK, CAM, pixels(truth), init=truth, pinned={"l_elbow": other})
    assert r.branches["l_elbow"] == other
    assert r.rms_px < 2.0


# ---------------------------------------------------------------------------- limits table
def test_the_limits_table_mirrors_the_right_side_and_adds_the_margin():
    lim = np.degrees(anatomical_limits(SK, margin_deg=0))
    left, right = SK.index("l_shoulder"), SK.index("r_shoulder")
    np.testing.assert_allclose(lim[left], ANATOMICAL_LIMITS_DEG["l_shoulder"])
    np.testing.assert_allclose(lim[right, 0], lim[left, 0])
    np.testing.assert_allclose(lim[right, 1:], -lim[left, 1:, ::-1])
    wide = np.degrees(anatomical_limits(SK))
    np.testing.assert_allclose(wide[left, :, 0], lim[left, :, 0] - 10)
    assert np.all(np.isinf(wide[0]))
    # AAOS figures (Norkin & White, Appendix A): hip flexion 120, knee flexion 135, elbow 150
    assert lim[SK.index("l_hip"), 0, 0] == pytest.approx(-120)
    assert lim[SK.index("l_knee"), 0, 1] == pytest.approx(135)
    assert lim[SK.index("l_elbow"), 0, 0] == pytest.approx(-150)


# ---------------------------------------------------------------------------- bad input
def good_targets():
    uv = pixels(posed(**ARMS_BENT))
    return {n: tuple(uv[SK.point_index(n)]) for n in ("l_hip", "r_hip", "l_shoulder", "r_shoulder", "l_wrist")}


@pytest.mark.parametrize("change, match", [
    ({"l_wrist": (5000.0, 10.0)}, r"l_wrist.*outside the 1920×1080 image"),
    ({"l_wrist": (float("nan"), 10.0)}, r"l_wrist.*not finite"),
    ({"l_wirst": (10.0, 10.0)}, r"unknown joint or site 'l_wirst'"),
    ({"l_wrist": (1.0, 2.0, 3.0)}, r"l_wrist.*\(u, v\)"),
])
def test_bad_targets_are_named(change, match):
    tg = {**good_targets(), **change}
    with pytest.raises(HumocapError, match=match):
        fit_pose(SK, CAM, tg)


def test_a_half_missing_array_row_names_the_joint():
    uv = pixels(posed(**ARMS_BENT))
    uv[SK.index("r_knee"), 1] = np.nan
    with pytest.raises(HumocapError, match=r"r_knee.*not finite"):
        fit_pose(SK, CAM, uv)
    with pytest.raises(HumocapError, match=r"expected shape \(28, 2\)"):
        fit_pose(SK, CAM, uv[:10])


def test_too_few_targets_say_which_are_missing():
    uv = pixels(posed(**ARMS_BENT))
    tg = {"l_wrist": uv[SK.index("l_wrist")], "r_wrist": uv[SK.index("r_wrist")]}
    with pytest.raises(HumocapError, match=r"needs at least 4 targets.*missing torso points: l_hip, r_hip"):
        fit_pose(SK, CAM, tg)
    with pytest.raises(HumocapError, match="no targets"):
        fit_pose(SK, CAM, {})
    # from the user's pose one target is enough
    r = fit_pose(SK, CAM, {"l_wrist": uv[SK.index("l_wrist")] + 5}, init=posed(**ARMS_BENT), flips="keep")
    assert r.residual("l_wrist") < 0.5


def test_a_camera_the_target_is_behind_is_named():
    behind = humocap.Pose.rest(SK).with_root_position([0.0, 0.95, 10.0])     # camera at z ≈ 3.4
    with pytest.raises(HumocapError, match=r"init: .* is behind the camera"):
        fit_pose(SK, CAM, good_targets(), init=behind)


@pytest.mark.parametrize("kwargs, match", [
    (dict(weights={"l_wrist": -1}), r"weights\['l_wrist'\]"),
    (dict(loss="l1"), "loss"),
    (dict(flips="maybe"), "flips"),
    (dict(pinned={"vl5": "near"}), "not a limb"),
    (dict(pinned={"l_elbow": "up"}), "near' or 'far'"),
    (dict(limits="tight"), "limits"),
    (dict(prior=0), "prior"),
])
def test_bad_arguments_are_named(kwargs, match):
    with pytest.raises(HumocapError, match=match):
        fit_pose(SK, CAM, good_targets(), **kwargs)


def test_flip_of_a_joint_that_is_no_limb_is_refused():
    with pytest.raises(HumocapError, match="vl5 does not move a single segment"):
        flip(humocap.Pose.rest(SK), "vl5", SK, CAM)
    with pytest.raises(HumocapError, match="skeleton= and camera="):
        flip(humocap.Pose.rest(SK), "l_elbow")


# ---------------------------------------------------------------------------- properties
angles = st.floats(-0.6, 0.6)


@settings(max_examples=25, deadline=None)
@given(st.lists(angles, min_size=9, max_size=9), st.floats(-np.pi, np.pi), st.integers(0, 2 ** 31))
def test_the_fit_never_returns_a_non_unit_quaternion_or_nan(a, heading, seed):
    rng = np.random.default_rng(seed)
    e = np.zeros((len(SK), 3))
    e[0] = [heading, 0, 0]
    for k, name in enumerate(("l_elbow", "r_shoulder", "l_hip")):
        e[SK.index(name)] = a[3 * k: 3 * k + 3]
    truth = humocap.Pose.from_euler(SK, [0.0, 0.95, 0.0], e)
    uv = pixels(truth) + rng.normal(0, 3, (len(SK.point_names), 2))
    uv = np.clip(uv, 0, [CAM.width - 1, CAM.height - 1])
    start = humocap.Pose.from_euler(SK, [0.1, 0.9, 0.2], e + rng.normal(0, 0.3, e.shape))
    r = fit_pose(SK, CAM, uv, init=start, flips="keep", max_iter=30)
    q = r.pose.rotations
    assert np.all(np.isfinite(q)) and np.all(np.isfinite(r.pose.root_position))
    np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-12)
    assert np.isfinite(r.rms_px)


@settings(max_examples=40, deadline=None)
@given(st.lists(angles, min_size=6, max_size=6),
       st.sampled_from(["l_elbow", "r_elbow", "l_knee", "r_hip", "l_shoulder"]),
       st.floats(0, 2 * np.pi), st.floats(2.5, 6.0))
def test_a_flip_never_changes_the_projection_of_the_joints(a, limb, yaw, dist):
    e = np.zeros((len(SK), 3))
    e[SK.index(limb)] = [a[0] - 0.6, a[1], a[2]]
    e[SK.index("l_shoulder")] += a[3:]
    pose = humocap.Pose.from_euler(SK, [0.0, 0.95, 0.0], e)
    cam = Camera(1920, 1080, 1200.0).look_at([dist * np.sin(yaw), 1.2, dist * np.cos(yaw)], [0, 0.9, 0])
    try:
        flipped = flip(pose, limb, SK, cam)
    except HumocapError as exc:     # the other branch is behind the camera, or does not exist
        assert "behind the camera" in str(exc) or "cannot reach" in str(exc)
        return
    J = len(SK)
    before, after = cam.project(points(pose)[:J]), cam.project(points(flipped)[:J])
    assert np.abs(after - before).max() <= 1e-6


def test_a_flip_that_does_not_exist_exactly_is_refused_or_approximated():
    # hip bent, shank square to the camera ray: once the knee moves in depth the shank can
    # no longer reach the ankle's ray
    pose = humocap.Pose.from_euler(SK, [0.0, 0.95, 0.0], np.zeros((len(SK), 3))).with_joint(
        SK, "r_hip", [-0.6, 0, 0])
    cam = Camera(1920, 1080, 1200.0).look_at([0, 1.2, 3.0], [0, 0.9, 0])
    with pytest.raises(HumocapError, match="r_knee's segment cannot reach"):
        flip(pose, "r_hip", SK, cam)
    near = flip(pose, "r_hip", SK, cam, exact=False)
    assert branch(SK, cam, near, "r_hip") != branch(SK, cam, pose, "r_hip")


# ---------------------------------------------------------------------------- DragFit
def test_a_drag_fit_follows_the_pointer_like_fit_pose_and_names_bad_points():
    from humocap.fit import DragFit
    key = posed(**ARMS_BENT)
    uv = pixels(key)
    wrist = SK.point_index("l_wrist")
    drag = DragFit(SK, CAM, uv, init=key)
    moved = uv.copy()
    moved[wrist] += [12.0, -8.0]
    one = drag.move("l_wrist", moved[wrist])
    ref = fit_pose(SK, CAM, moved, init=key, flips="keep", tol=1e-3)
    assert one.rms_px == pytest.approx(ref.rms_px, abs=1e-9)      # the first move is fit_pose's update
    np.testing.assert_allclose(points(one.pose), points(ref.pose), atol=1e-9)
    for k in range(1, 6):                                          # a path of moves: warm starts
        last = drag.move("l_wrist", uv[wrist] + np.array([12.0, -8.0]) * (1 + k / 5))
    assert last.residual("l_wrist") < 2.0
    assert drag.targets["l_wrist"] == pytest.approx(tuple(uv[wrist] + [24.0, -16.0]))
    assert last.branches == ref.branches
    head = SK.point_index("skull_vertex_pt")
    added = drag.move("skull_vertex_pt", uv[head] + [2.0, 0.0])   # a point without a target gets one
    assert np.isfinite(added.residual("skull_vertex_pt")) and added.residual("skull_vertex_pt") < 2.0
    with pytest.raises(HumocapError, match="unknown joint or site 'nose'"):
        drag.move("nose", (10.0, 10.0))
    with pytest.raises(HumocapError, match="outside"):
        drag.move("l_wrist", (-50.0, 10.0))
    with pytest.raises(HumocapError, match="init"):
        DragFit(SK, CAM, uv, init="rest")
