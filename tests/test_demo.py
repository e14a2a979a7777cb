"""The built-in demo: a plausible walk, its ground truth, and the cached demo clip."""

from __future__ import annotations

import json
import time

import numpy as np
import pytest

from humocap import Skeleton, demo
from humocap.demo import (
    DEMO_FPS,
    DEMO_FRAMES,
    DEMO_SIZE,
    demo_truth,
    demo_video,
    walk_motion,
)
from humocap.errors import HumocapError
from humocap.rotations import euler_from_quat_per_joint, quat_angle, quat_from_matrix
from humocap.video import VideoSource


def lowest_points(motion) -> np.ndarray:
    """Height (F, J) of the lowest point of every drawn capsule, sampled along its core."""
    sk = motion.skeleton
    pos, tf = motion.forward_kinematics()
    drawn = sk.segment_radii > 0
    a, b, r = sk.segment_starts[drawn], sk.segment_ends[drawn], sk.segment_radii[drawn]
    length = np.linalg.norm(b - a, axis=1, keepdims=True)
    w = (b - a) / length
    s = np.minimum(r[:, None], length / 2)
    core = [(a + w * s) + t * ((b - w * s) - (a + w * s)) for t in np.linspace(0, 1, 11)]
    ys = [pos[:, drawn, 1] + np.einsum("fjk,jk->fj", tf[:, drawn, 1, :3], c) for c in core]
    return np.min(ys, axis=0) - r


def test_walk_has_plausible_joint_angles_and_moves_forward():
    motion = walk_motion()
    sk = motion.skeleton
    assert motion.n_frames == DEMO_FRAMES and motion.fps == DEMO_FPS
    euler = euler_from_quat_per_joint(motion.rotations[:, 1:], sk.euler_orders[1:])
    limits = sk.limits[1:]
    assert np.all((euler >= limits[..., 0]) & (euler <= limits[..., 1])), "a joint leaves its range"
    knee = np.degrees(euler[:, sk.index("l_knee") - 1, 0])
    hip = np.degrees(euler[:, sk.index("l_hip") - 1, 0])
    assert 45 < knee.max() < 70 and knee.min() < 10              # swing flexion, near-straight stance
    assert hip.min() < -12 and hip.max() > 3                       # flexion forward, extension back
    left, right = (np.degrees(euler[:, sk.index(n) - 1, 0]) for n in ("l_hip", "r_hip"))
    assert np.corrcoef(left, right)[0, 1] < -0.8                   # the legs alternate
    root = motion.root_positions
    step = np.diff(root[:, 0])
    assert np.all(step > 0), "the root must move forward every frame"
    assert 1.5 < root[-1, 0] - root[0, 0] < 4.0 and abs(root[0, 0] + root[-1, 0]) < 1e-9
    np.testing.assert_array_equal(root[:, 2], 0.0)
    assert 0.01 < np.ptp(root[:, 1]) < 0.08                        # a little vertical bob


def test_walk_keeps_the_feet_on_the_floor_without_sliding():
    motion = walk_motion()
    sk = motion.skeleton
    low = lowest_points(motion)
    assert low.min() > -0.02, f"the body goes {-low.min():.3f} m below the floor"
    np.testing.assert_allclose(low.min(axis=1), 0.0, atol=0.005)   # something touches every frame
    pos = motion.joint_positions()
    feet = [sk.index("l_ankle"), sk.index("r_ankle")]
    drawn = list(np.flatnonzero(sk.segment_radii > 0))
    on_floor = np.argmin(low[:, [drawn.index(f) for f in feet]], axis=1)   # the lower foot
    speed = np.abs(np.diff(pos[:, feet, 0], axis=0))[np.arange(motion.n_frames - 1), on_floor[:-1]]
    assert np.median(speed) * motion.fps < 0.05                    # the standing foot stays put
    assert (pos[:, sk.index("skullbase"), 1] > 1.3).all()          # upright all along


def test_walk_fits_other_skeletons_and_rates():
    small = Skeleton.humanoid(1.4)
    motion = walk_motion(small, n_frames=50, fps=50)
    assert motion.n_frames == 50 and motion.skeleton is small
    assert abs(lowest_points(motion).min()) < 0.005
    with pytest.raises(HumocapError, match="n_frames"):
        walk_motion(n_frames=0)
    with pytest.raises(HumocapError, match="fps"):
        walk_motion(fps=-1)


def test_truth_cameras_shake_a_little_about_a_fixed_centre():
    truth = demo_truth()
    assert len(truth.cameras) == DEMO_FRAMES and truth.camera.size == DEMO_SIZE
    turns = np.array([quat_angle(quat_from_matrix(c.rotation @ truth.camera.rotation.T)) for c in truth.cameras])
    assert 0.05 < np.degrees(turns).max() < 1.0
    assert np.degrees(np.abs(np.diff(turns))).max() < 0.2          # smooth, not jumpy
    for c in truth.cameras[::17]:
        np.testing.assert_allclose(c.position, truth.camera.position, atol=1e-12)
        assert (c.focal, c.cx, c.cy) == (truth.camera.focal, truth.camera.cx, truth.camera.cy)
    # the walker stays in view, whole, in every frame
    pos = truth.motion.joint_positions()
    uv = np.stack([c.project(p) for c, p in zip(truth.cameras, pos)])
    assert np.all((uv > 20) & (uv < np.array(DEMO_SIZE) - 20))
    assert uv[-1, :, 0].mean() - uv[0, :, 0].mean() > 0.5 * DEMO_SIZE[0]   # across the view


def _must_not_render(*args, **kwargs):
    raise AssertionError("the cached demo clip was rendered again")


@pytest.fixture(scope="module")
def generated(tmp_path_factory):
    """The demo clip made once in a fresh cache folder, and how long that took."""
    cache = tmp_path_factory.mktemp("cache")
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("XDG_CACHE_HOME", str(cache))
        t = time.perf_counter()
        path = demo_video()
        return cache, path, time.perf_counter() - t


def test_demo_video_is_a_readable_clip_of_the_documented_size(generated):
    cache, path, seconds = generated
    assert path == cache / "humocap" / "demo-walk-v1.mp4"
    assert seconds < 600, f"making the demo clip took {seconds:.1f} s (a hang guard; its speed is benchmarked)"
    assert sorted(p.name for p in path.parent.iterdir()) == ["demo-walk-v1.json", "demo-walk-v1.mp4"]
    truth = demo_truth()
    with VideoSource(path) as video:
        assert len(video) == DEMO_FRAMES and video.fps == pytest.approx(DEMO_FPS)
        assert video.size == DEMO_SIZE
        for i in (0, 60, 119):
            frame = video.frame(i).astype(int)
            cam, motion = truth.cameras[i], truth.motion
            joints = motion.joint_positions()[i, [motion.skeleton.index("vl5"), motion.skeleton.index("skullbase")]]
            chest = np.round(cam.project(joints.mean(axis=0))).astype(int)
            r, g, b = frame[chest[1] - 1:chest[1] + 2, chest[0] - 1:chest[0] + 2].reshape(-1, 3).mean(axis=0)
            assert r > g + 25 and r > b + 25, f"frame {i}: no humanoid at its chest ({r:.0f}, {g:.0f}, {b:.0f})"
            sky = frame[5, chest[0]]
            assert sky[2] > sky[0] + 20                                # blue sky above


def test_demo_video_is_cached_and_made_again_when_missing_or_stale(generated, monkeypatch):
    cache, path, _ = generated
    monkeypatch.setenv("XDG_CACHE_HOME", str(cache))
    stamp = path.stat().st_mtime_ns
    with monkeypatch.context() as m:                              # reopening renders nothing
        m.setattr(demo, "_frames", _must_not_render)
        assert demo_video() == path
    assert path.stat().st_mtime_ns == stamp

    made = []

    def tiny_frames(truth):                                           # a quick stand-in clip
        made.append(truth)
        return (np.full((DEMO_SIZE[1], DEMO_SIZE[0], 3), 40 * k, np.uint8) for k in range(3))

    monkeypatch.setattr(demo, "_frames", tiny_frames)
    meta = path.with_suffix(".json")
    meta.write_text(json.dumps({**json.loads(meta.read_text()), "content_version": 0}))
    assert demo_video() == path and len(made) == 1                    # stale: made again
    assert json.loads(meta.read_text())["content_version"] == demo._CONTENT_VERSION
    path.unlink()
    assert demo_video() == path and path.is_file() and len(made) == 2  # deleted: made again
    assert demo_video() == path and len(made) == 2                    # and cached again
    with VideoSource(path) as video:
        assert len(video) == 3


def test_demo_video_default_folder_and_explicit_paths(tmp_path, monkeypatch):
    monkeypatch.delenv("XDG_CACHE_HOME", raising=False)
    monkeypatch.setenv("HOME", str(tmp_path))
    assert demo._cache_dir() == tmp_path / ".cache" / "humocap"
    monkeypatch.setattr(demo, "_frames", lambda truth: iter([np.zeros((36, 64, 3), np.uint8)] * 2))
    target = tmp_path / "elsewhere" / "walk.mp4"
    assert demo_video(target) == target and target.with_suffix(".json").is_file()
    with pytest.raises(HumocapError, match="mp4"):
        demo_video(tmp_path / "walk.avi")


def test_a_failed_generation_leaves_nothing_behind(tmp_path, monkeypatch):
    def broken(truth):
        yield np.zeros((36, 64, 3), np.uint8)
        raise RuntimeError("renderer died")

    monkeypatch.setattr(demo, "_frames", broken)
    with pytest.raises(RuntimeError, match="renderer died"):
        demo_video(tmp_path / "walk.mp4")
    assert list(tmp_path.iterdir()) == []
