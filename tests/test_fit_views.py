"""humocap.fit.views: one pose on several calibrated (distorted) cameras.

Expected values come from the data: poses projected by ``cv2.projectPoints`` or
``Camera.project`` of ``forward_kinematics``, never from the code under test.
"""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from finite_diff import nudged  # tests/ is on sys.path
from hypothesis import given, settings
from hypothesis import strategies as st

import humocap
from humocap import _quat, forward_kinematics
from humocap.camera import Camera
from humocap.errors import HumocapError
from humocap.fit import MultiViewDragFit, MultiViewFit, NoDepthChoice, View, fit_pose
from humocap.fit._model import ViewRows, model_for

SK = humocap.Skeleton.humanoid(1.75)
NAMES = SK.point_names
LENS = [-0.18, 0.06, 0.0012, -0.0008, -0.01]


def points(pose):
    _, tf = forward_kinematics(SK, pose.root_position, pose.rotations)
    return SK.point_positions(tf)


def posed(**joints_deg):
    pose = humocap.Pose.rest(SK)
    for name, angles in joints_deg.items():
        pose = pose.with_joint(SK, name, angles, degrees=True)
    return pose


TRUTH = posed(l_elbow=(-70, 0, 0), r_elbow=(-40, 10, 0), l_shoulder=(-30, 0, 20), r_shoulder=(-50, 0, -10),
              l_hip=(-30, 0, 5), l_knee=(40, 0, 0), r_knee=(10, 0, 0), skullbase=(10, 20, 0))


def camera(yaw_deg, distance=4.0, height=1.4, focal=1300.0, lens=LENS, size=(1920, 1080)):
    yaw = np.radians(yaw_deg)
    eye = [distance * np.sin(yaw), height, distance * np.cos(yaw)]
    return Camera(*size, focal, size[0] / 2 + 7, size[1] / 2 - 5, focal_y=focal * 1.004,
                  distortion=lens).look_at(eye, [0.0, 0.9, 0.0])


def cv2_pixels(cam, X):
    """cv2.projectPoints of world points X (n, 3): an implementation other than ours."""
    rvec, _ = cv2.Rodrigues(np.asarray(cam.rotation))
    uv, _ = cv2.projectPoints(np.asarray(X, float).reshape(-1, 1, 3), rvec, np.asarray(cam.translation),
                              cam.intrinsic_matrix, np.asarray(cam.distortion))
    return uv.reshape(-1, 2)


CAMS = {"front": camera(20), "side": camera(110, distance=5.0, height=2.0, focal=1100.0)}


def views_of(pose, cams=CAMS):
    X = points(pose)
    return {n: (c, cv2_pixels(c, X)) for n, c in cams.items()}


def perturbed(pose, rng, deg=10.0):
    e = pose.euler + np.radians(deg) * rng.choice([-1, 1], pose.euler.shape)
    return humocap.Pose.from_euler(SK, pose.root_position + [0.05, -0.03, 0.05], e)


# ---------------------------------------------------------------------------- kernel
def test_the_several_cameras_jacobian_matches_finite_differences(rng):
    m = model_for(SK)
    B = 2
    e = rng.normal(0, 0.5, (B, len(SK), 3))
    q = _quat.from_rotvec(rng.normal(0, 1, (B, 3)))
    t = np.array([[0.1, 0.9, -0.2], [-0.3, 1.0, 0.4]])
    cams = [c.without_distortion() for c in CAMS.values()]
    idx = np.concatenate([np.arange(m.n_points), np.arange(0, m.n_points, 2)])
    rows = ViewRows(np.r_[np.zeros(m.n_points), np.ones(len(idx) - m.n_points)], idx, cams)

    def pixels(tt, qq, ee):
        T = m.frames(tt, qq, ee)[0]
        Xw, Xc = rows.to_cameras(m, T)
        return rows.f * Xc[..., :2] / Xc[..., 2:] + rows.c

    T, R, M2 = m.frames(t, q, e)
    Xw, Xc = rows.to_cameras(m, T)
    jac = m.views_jacobian(rows, Xc, Xw, T, m.axes(T, R, M2)).reshape(B, -1, 2, m.n_params)
    uv = pixels(t, q, e)
    P, W, _ = m.fk(t, q, e)                     # the rows' pixels are each camera's own projection
    for k, cam in enumerate(cams):
        sel = rows.view == k
        np.testing.assert_allclose(uv[:, sel], cam.project(m.points(P, W, idx[sel])), atol=1e-9)
    h = 1e-6
    for k in range(m.n_params):
        num = (pixels(*nudged(t, q, e, k, h)) - uv) / h
        np.testing.assert_allclose(jac[..., k], num, atol=2e-3 * max(1.0, np.abs(num).max()))


def test_one_camera_with_two_focal_lengths_fits_exactly(rng):
    cam = Camera(1920, 1080, 1300.0, focal_y=1400.0).look_at([0.5, 1.3, 4.0], [0, 0.9, 0])
    r = fit_pose(SK, cam, cam.project(points(TRUTH)), init=perturbed(TRUTH, rng), flips="keep")
    assert type(r).__name__ == "PoseFit"        # no lens: the one-camera path
    assert r.rms_px < 0.1                       # fy ignored would leave pixels tens of px off
    np.testing.assert_allclose(r.residuals_px, np.linalg.norm(cam.project(points(r.pose)) - cam.project(
        points(TRUTH)), axis=1), atol=1e-9)


# ---------------------------------------------------------------------------- reference checks
@pytest.mark.parametrize("start", ["rest", "perturbed"])
def test_two_views_of_a_known_pose_recover_it(start, rng):
    init = None if start == "rest" else perturbed(TRUTH, rng)
    r = fit_pose(SK, views_of(TRUTH), init=init)
    assert isinstance(r, MultiViewFit)
    err = np.linalg.norm(points(r.pose) - points(TRUTH), axis=1)
    assert err.max() < 1e-3                     # metres: 1 mm, every joint and site
    assert r.view_names == ("front", "side")
    assert max(r.rms_by_view.values()) < 1e-3
    assert r.swapped == {} and r.adjusted == {}


def test_per_view_residuals_are_cv2_distances_in_the_distorted_images(rng):
    X = points(TRUTH)
    targets = {n: cv2_pixels(c, X) + rng.normal(0, 3.0, (len(NAMES), 2)) for n, c in CAMS.items()}
    r = fit_pose(SK, {n: (c, targets[n]) for n, c in CAMS.items()}, init=TRUTH)
    Y = points(r.pose)
    for n, c in CAMS.items():
        want = np.linalg.norm(cv2_pixels(c, Y) - targets[n], axis=1)
        np.testing.assert_allclose(r.residuals_by_view[n], want, atol=1e-6)
        assert r.rms_by_view[n] == pytest.approx(np.sqrt(np.mean(want ** 2)), abs=1e-6)
        assert r.residual_in(n, "l_wrist") == pytest.approx(want[NAMES.index("l_wrist")], abs=1e-6)
    np.testing.assert_array_equal(r.residuals_px, r.residuals_by_view["front"])      # the first view's
    every = np.concatenate([r.residuals_by_view[n] for n in CAMS])
    assert r.rms_px == pytest.approx(np.sqrt(np.mean(every ** 2)))                      # over every view


def test_a_view_sees_only_some_points_and_the_rest_is_nan():
    X = points(TRUTH)
    front = CAMS["front"]
    arms = ["l_shoulder", "l_elbow", "l_wrist", "r_shoulder", "r_elbow", "r_wrist", "l_hip", "r_hip"]
    some = {p: tuple(cv2_pixels(front, X[[NAMES.index(p)]])[0]) for p in arms}
    r = fit_pose(SK, [View(front, some, name="front"), (CAMS["side"], cv2_pixels(CAMS["side"], X))], init=TRUTH)
    assert r.view_names == ("front", 1)
    res = r.residuals_by_view["front"]
    assert np.isnan(res[NAMES.index("l_knee")]) and np.isfinite(res[NAMES.index("l_wrist")])
    assert np.linalg.norm(points(r.pose) - X, axis=1).max() < 1e-3


def test_several_views_need_no_depth_choice():
    r = fit_pose(SK, views_of(TRUTH), init=TRUTH, alternatives=True)
    assert isinstance(r.alternatives, NoDepthChoice) and len(r.alternatives) == 0
    assert "2 views" in r.alternatives.reason and "no depth branch" in r.alternatives.reason


def test_one_distorted_camera_fits_through_its_ideal_pinhole(rng):
    cam = CAMS["front"]
    uv = cv2_pixels(cam, points(TRUTH))
    r = fit_pose(SK, cam, uv, init=perturbed(TRUTH, rng), flips="keep")
    assert isinstance(r, MultiViewFit) and r.view_names == (0,)
    np.testing.assert_allclose(r.residuals_px, np.linalg.norm(cv2_pixels(cam, points(r.pose)) - uv, axis=1),
                               atol=1e-6)
    assert r.rms_px < 0.1
    same = fit_pose(SK, [(cam, uv)], init=perturbed(TRUTH, np.random.default_rng(7)), flips="keep")
    assert same.rms_px < 0.1


def test_one_undistorted_view_in_a_list_is_the_one_camera_fit():
    cam = CAMS["front"].without_distortion()
    uv = cam.project(points(TRUTH))
    a = fit_pose(SK, cam, uv, init=TRUTH, flips="keep", tol=1e-3)
    b = fit_pose(SK, {"only": (cam, uv)}, init=TRUTH, flips="keep", tol=1e-3)
    np.testing.assert_allclose(a.pose.rotations, b.pose.rotations, atol=1e-12)
    np.testing.assert_allclose(b.residuals_by_view["only"], a.residuals_px, atol=1e-9)


# ---------------------------------------------------------------------------- robustness
def swapped(uv):
    out = uv.copy()
    for i, n in enumerate(NAMES):
        if n.startswith("l_"):
            j = NAMES.index("r_" + n[2:])
            out[[i, j]] = uv[[j, i]]
    return out


@pytest.mark.parametrize("n_views", [2, 3])
def test_a_view_with_left_and_right_swapped_is_found(n_views):
    cams = {"a": camera(20), "b": camera(110, distance=5.0), "c": camera(-120, height=0.8)}
    cams = dict(list(cams.items())[:n_views])
    views = views_of(TRUTH, cams)
    views["b"] = (views["b"][0], swapped(views["b"][1]))
    r = fit_pose(SK, views)
    assert r.swapped == {"b": "all"}
    assert np.linalg.norm(points(r.pose) - points(TRUTH), axis=1).max() < 2e-3
    kept = fit_pose(SK, views, flips="keep")          # labels trusted: no relabelling
    assert kept.swapped == {}


def test_a_camera_that_moved_is_re_posed():
    cams = {"a": camera(20), "b": camera(110, distance=5.0), "c": camera(-120, height=0.8), "d": camera(200)}
    views = views_of(TRUTH, cams)
    c = cams["c"]
    off = c.with_pose(c.rotation, c.translation - c.rotation @ np.array([0.06, -0.05, 0.06]))
    views["c"] = (off, views["c"][1])
    r = fit_pose(SK, views)
    assert list(r.adjusted) == ["c"]
    assert np.linalg.norm(points(r.pose) - points(TRUTH), axis=1).max() < 5e-3
    assert r.rms_by_view["c"] < 0.5


def test_a_drag_in_one_view_moves_the_model_in_both():
    views = views_of(TRUTH)
    w = NAMES.index("l_wrist")
    views["side"] = (CAMS["side"], np.where(np.arange(len(NAMES))[:, None] == w, np.nan, views["side"][1]))
    d = MultiViewDragFit(SK, views, init=TRUTH)
    goal = views["front"][1][w] + [25.0, -15.0]
    r = d.move("front", "l_wrist", goal)
    assert r.residual_in("front", "l_wrist") < 5.0               # of a 29 px move: the hand holds it a little
    side = CAMS["side"]
    before = cv2_pixels(side, points(TRUTH)[[w]])[0]
    after = cv2_pixels(side, points(r.pose)[[w]])[0]
    assert np.linalg.norm(after - before) > 1.0                  # the wrist moved in the other view too
    assert d.targets["front"]["l_wrist"] == pytest.approx(tuple(goal))
    r2 = d.move("side", "sellion_pt", cv2_pixels(side, points(TRUTH)[[NAMES.index("sellion_pt")]])[0])
    assert np.isfinite(r2.residual_in("side", "sellion_pt"))
    release = fit_pose(SK, d.views(), init=r2.pose, flips="keep")
    assert release.rms_px < 5.0


# ---------------------------------------------------------------------------- bad input
def test_a_view_whose_camera_is_behind_is_named():
    behind = camera(200).look_at([0, 1.4, -4.0], [0, 0.9, -8.0])      # looking away from the person
    views = views_of(TRUTH)
    views["back"] = (behind, {"l_wrist": (900.0, 500.0), "r_wrist": (1000.0, 500.0)})
    with pytest.raises(HumocapError, match=r"views\['back'\]: init's \w+ is behind that camera"):
        fit_pose(SK, views, init=TRUTH)


def test_mismatched_targets_name_the_view():
    views = views_of(TRUTH)
    views["side"] = (CAMS["side"], np.zeros((5, 2)))
    with pytest.raises(HumocapError, match=r"views\['side'\]\.targets: expected shape \(28, 2\)"):
        fit_pose(SK, views)


def test_an_unknown_joint_names_the_view_and_the_joint():
    views = views_of(TRUTH)
    views["front"] = (CAMS["front"], {"l_wrist": (900.0, 500.0), "l_elbw": (950.0, 400.0)})
    with pytest.raises(HumocapError, match=r"views\['front'\]\.targets: unknown joint or site 'l_elbw'"):
        fit_pose(SK, views)


def test_a_target_outside_a_view_names_the_view_and_the_joint():
    views = views_of(TRUTH)
    views["side"] = (CAMS["side"], {"l_knee": (5000.0, 10.0)})
    with pytest.raises(HumocapError, match=r"views\['side'\]\.targets\['l_knee'\].*outside the 1920×1080"):
        fit_pose(SK, views)


@pytest.mark.parametrize("bad, message", [
    ({}, "no views given"),
    ({"a": ("not a camera", {})}, r"views\['a'\]: expected a humocap.camera.Camera first"),
    ({"a": (CAMS["front"],)}, r"views\['a'\]: expected \(camera, targets\)"),
    (42, "camera: expected a humocap.camera.Camera"),
])
def test_bad_views_are_named(bad, message):
    with pytest.raises(HumocapError, match=message):
        fit_pose(SK, bad)


def test_targets_beside_views_and_too_few_targets_are_refused():
    with pytest.raises(HumocapError, match="targets: with several views"):
        fit_pose(SK, views_of(TRUTH), {"l_wrist": (1, 1)})
    with pytest.raises(HumocapError, match="targets: expected .* got None"):
        fit_pose(SK, CAMS["front"])
    few = {n: (c, {"l_wrist": tuple(uv[NAMES.index("l_wrist")])}) for n, (c, uv) in views_of(TRUTH).items()}
    with pytest.raises(HumocapError, match="needs at least 4 points with targets"):
        fit_pose(SK, few)
    with pytest.raises(HumocapError, match=r"view: unknown view 'top'"):
        MultiViewDragFit(SK, views_of(TRUTH), init=TRUTH).move("top", "l_wrist", (900, 500))


# ---------------------------------------------------------------------------- properties
@settings(max_examples=15, deadline=None)
@given(seed=st.integers(0, 2 ** 31 - 1), n_views=st.integers(2, 4))
def test_any_fit_gives_a_unit_quaternion_pose_without_nan(seed, n_views):
    rng = np.random.default_rng(seed)
    e = np.radians(rng.uniform(-25, 25, (len(SK), 3)))
    e[0] = [0.0, rng.uniform(-np.pi, np.pi), 0.0]
    truth = humocap.Pose.from_euler(SK, [rng.uniform(-0.5, 0.5), 0.95, rng.uniform(-0.5, 0.5)], e)
    X = points(truth)
    views = {}
    for k, yaw in enumerate(rng.uniform(0, 360, n_views)):
        cam = camera(yaw, distance=rng.uniform(3.5, 6.0), lens=[rng.uniform(-0.2, 0.05), 0.02, 0, 0, 0])
        uv = cv2_pixels(cam, X) + rng.normal(0, 2.0, X[:, :2].shape)
        inside = np.all((uv > 0) & (uv < [1919, 1079]), axis=1)
        views[f"v{k}"] = (cam, {NAMES[i]: tuple(uv[i]) for i in np.flatnonzero(inside)})
    r = fit_pose(SK, views, init=perturbed(truth, rng, 15.0), max_iter=40)
    np.testing.assert_allclose(np.linalg.norm(r.pose.rotations, axis=1), 1.0, atol=1e-9)
    assert np.all(np.isfinite(r.pose.rotations)) and np.all(np.isfinite(r.pose.root_position))
    for n, (_, tg) in views.items():
        idx = [NAMES.index(p) for p in tg]
        assert np.all(np.isfinite(r.residuals_by_view[n][idx]))
    assert np.isfinite(r.rms_px) and np.isfinite(r.cost)
