"""humocap.fit on real data: motion capture projected by random cameras, MediaPipe landmarks of
the street clip, COCO ground-truth keypoints.  (The figures are in benchmarks/bench_fit.py.)"""

from __future__ import annotations

import json
import warnings

import numpy as np
import pytest

import humocap
from humocap import forward_kinematics
from humocap.camera import Camera
from humocap.fit import branch, fit_pose, flip
from humocap.fit.landmarks import COCO_TO_HANIM, MEDIAPIPE_TO_HANIM, targets_from_coco, targets_from_mediapipe
from humocap.io import bvh
from humocap.metrics import pa_mpjpe
from humocap.retarget import retarget
from humocap.rotations import euler_from_quat_per_joint

SK = humocap.Skeleton.humanoid(1.75)


def points(sk, pose):
    _, tf = forward_kinematics(sk, pose.root_position, pose.rotations)
    return sk.point_positions(tf)


@pytest.fixture(scope="module")
def walk(shared_data):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return retarget(bvh.load(shared_data / "bvh" / "cmu_131_01_walk.bvh")[1])


def test_motion_capture_frames_are_recovered_from_a_start_20_degrees_away(walk):
    """σ = 0, true flips: the pose to under a millimetre (median over frames; joints and
    sites as targets)."""
    rng = np.random.default_rng(3)
    sk = walk.skeleton
    mpjpe, pa, rms = [], [], []
    for f in (100, 300, 500, 700, 900):
        e = euler_from_quat_per_joint(walk.rotations[f], sk.euler_orders)
        truth = humocap.Pose.from_euler(sk, walk.root_positions[f], e)
        root = walk.root_positions[f]
        cam = Camera(1920, 1080, 1200.0).look_at(root + [2.5, 0.4 - root[1] + 1.0, 3.0], root)
        uv = cam.project(points(sk, truth))
        start = humocap.Pose.from_euler(sk, root + [0.05, 0.0, -0.05],
                                        e + np.radians(20) * rng.choice([-1, 1], e.shape))
        lim = humocap.fit.anatomical_limits(sk)   # admit the retargeted truth (its wrist twists)
        lim[..., 0] = np.minimum(lim[..., 0], e - 1e-9)
        lim[..., 1] = np.maximum(lim[..., 1], e + 1e-9)
        r = fit_pose(sk, cam, uv, init=start, limits=lim, flips="keep")
        for _ in range(3):                       # the true flips: the truth's branch per limb
            wrong = [n for n in r.branches if r.branches[n] != branch(sk, cam, truth, n)]
            if not wrong:
                break
            pose = r.pose
            for n in wrong:
                if branch(sk, cam, pose, n) != branch(sk, cam, truth, n):
                    pose = flip(pose, n, sk, cam, exact=False)
            r = fit_pose(sk, cam, uv, init=pose, limits=lim, flips="keep")
        x, y = points(sk, r.pose)[:len(sk)], points(sk, truth)[:len(sk)]
        rms.append(r.rms_px)
        mpjpe.append(np.mean(np.linalg.norm((x - x[0]) - (y - y[0]), axis=1)))
        pa.append(pa_mpjpe(x, y))
    assert max(rms) < 0.5                        # every frame projects onto its targets
    assert np.median(mpjpe) < 1e-3 and np.median(pa) < 1e-3


def test_noise_of_2px_gives_centimetres_not_decimetres(walk):
    rng = np.random.default_rng(5)
    sk = walk.skeleton
    f = 400
    e = euler_from_quat_per_joint(walk.rotations[f], sk.euler_orders)
    truth = humocap.Pose.from_euler(sk, walk.root_positions[f], e)
    root = walk.root_positions[f]
    cam = Camera(1920, 1080, 1300.0).look_at(root + [3.0, 0.5, 2.0], root)
    uv = cam.project(points(sk, truth)) + rng.normal(0, 2.0, (len(sk.point_names), 2))
    lim = humocap.fit.anatomical_limits(sk)
    lim[..., 0] = np.minimum(lim[..., 0], e - 1e-9)
    lim[..., 1] = np.maximum(lim[..., 1], e + 1e-9)
    r = fit_pose(sk, cam, uv, init=truth, limits=lim, flips="keep")
    assert 1.0 < r.rms_px < 2.5                  # about σ: the noise is not fitted away
    assert pa_mpjpe(points(sk, r.pose)[:len(sk)], points(sk, truth)[:len(sk)]) < 0.06


def test_the_landmark_maps_name_points_of_the_humanoid():
    assert set(MEDIAPIPE_TO_HANIM.values()) <= set(SK.point_names)
    assert set(COCO_TO_HANIM.values()) <= set(SK.point_names)
    assert len(set(MEDIAPIPE_TO_HANIM.values())) == len(MEDIAPIPE_TO_HANIM) == 20


def test_street_clip_frames_fit_the_mediapipe_landmarks(shared_data):
    data = json.loads((shared_data / "video" / "openpose_examples_media_video_mediapipe.json").read_text())
    cam = Camera.default(1280, 720)
    for f in (0, 96, 139, 193):     # 139: the right foot needs a branch the raw mirror puts beyond the limits
        tg = targets_from_mediapipe(data["landmark_names"], data["frames"][f], camera=cam)
        assert len(tg) >= 14
        r = fit_pose(SK, cam, tg)
        assert r.rms_px <= 6.0, f


def test_coco_ground_truth_keypoints_are_fitted(shared_data):
    data = json.loads((shared_data / "images" / "coco_gt" / "test_coco.json").read_text())
    names = data["categories"][0]["keypoints"]
    images = {im["id"]: im for im in data["images"]}
    fitted = 0
    for ann in data["annotations"]:
        im = images[ann["image_id"]]
        cam = Camera.default(im["width"], im["height"])
        tg = targets_from_coco(names, ann["keypoints"], camera=cam)
        if len(tg) < 10:                         # people with few labelled keypoints
            continue
        r = fit_pose(SK, cam, tg)
        assert r.rms_px <= 6.0, (im["file_name"], ann["id"])
        fitted += 1
    assert fitted >= 10
