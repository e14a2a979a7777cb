"""The model over video frames (``humocap.overlay``): compositing, the stick figure, JPEG,
and the overlay video export, on real frames.

The export tests run on the first 30 frames of ``../shared/data/video/
openpose_examples_media_video.avi`` (real footage, H.264), scaled to 320x180, and a walk
from :func:`humocap.demo.walk_motion`.  Where the drawing must land is computed
independently, with ``cv2.projectPoints``.  One test exports in a fresh process in which
ipywidgets, anywidget and trame (and, for the stick figure, PyVista) cannot be imported.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time

import cv2
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from humocap import Motion, Skeleton, forward_kinematics
from humocap.camera import Camera
from humocap.demo import walk_motion
from humocap.errors import HumocapError
from humocap.overlay import (
    composite,
    draw_pose,
    draw_skeleton,
    encode_jpeg,
    export_overlay,
    resize,
    side_colors,
)
from humocap.rotations import quat_from_euler
from humocap.video import VideoSource, write_video

N_FRAMES, SIZE = 30, (320, 180)


# ----------------------------------------------------------------------------- helpers
@pytest.fixture(scope="module")
def sk() -> Skeleton:
    return Skeleton.humanoid(1.75)


@pytest.fixture(scope="module")
def real_clip(tmp_path_factory, shared_data):
    """30 real frames (people in a room, H.264 decoded), 320x180, 50 fps, as an .mp4."""
    source = shared_data / "video" / "openpose_examples_media_video.avi"
    if not source.is_file():
        pytest.fail(f"real test data missing: {source}")
    with VideoSource(source, cache_mb=0) as video:
        frames = list(video.frames(range(N_FRAMES), size=SIZE))
        fps = video.fps
    path = tmp_path_factory.mktemp("clip") / "real.mp4"
    write_video(path, frames, fps)
    return path


@pytest.fixture(scope="module")
def walk() -> Motion:
    return walk_motion(n_frames=N_FRAMES)


@pytest.fixture(scope="module")
def camera() -> Camera:
    return Camera.default(*SIZE)


def opencv_projection(camera: Camera, points: np.ndarray) -> np.ndarray:
    """Pixels of world points by OpenCV's own pinhole model (no distortion)."""
    rvec, _ = cv2.Rodrigues(np.asarray(camera.rotation))
    uv, _ = cv2.projectPoints(np.asarray(points, np.float64).reshape(-1, 1, 3), rvec,
                              np.asarray(camera.translation, np.float64), camera.intrinsic_matrix, None)
    return uv.reshape(-1, 2)


def decoded(path) -> tuple[list[np.ndarray], float, tuple[int, int]]:
    with VideoSource(path, cache_mb=0) as video:
        return list(video.frames()), video.fps, video.size


def pose_of(sk: Skeleton, seed: int) -> np.ndarray:
    """Joint positions (J, 3) of a random pose."""
    rng = np.random.default_rng(seed)
    euler = rng.uniform(-0.6, 0.6, (len(sk), 3))
    euler[0] = [0.0, rng.uniform(-np.pi, np.pi), 0.0]
    return forward_kinematics(sk, sk.offsets[0], quat_from_euler(euler))[0]


# ----------------------------------------------------------------------------- compositing
def test_composite_blends_inside_the_alpha_box_and_leaves_the_frame_alone(rng):
    frame = rng.integers(0, 256, (60, 80, 3), dtype=np.uint8)
    keep = frame.copy()
    rgba = np.zeros((60, 80, 4), np.uint8)
    rgba[10:20, 30:50, :3] = [200, 100, 0]
    rgba[10:20, 30:40, 3] = 255
    rgba[10:20, 40:50, 3] = 128
    out = composite(frame, rgba)
    np.testing.assert_array_equal(frame, keep)
    assert out is not frame and out.dtype == np.uint8
    np.testing.assert_array_equal(out[10:20, 30:40], np.broadcast_to([200, 100, 0], (10, 10, 3)))
    expected = frame[10:20, 40:50] + (np.array([200, 100, 0]) - frame[10:20, 40:50]) * (128 / 255)
    np.testing.assert_allclose(out[10:20, 40:50], expected, atol=0.5 + 1e-6)
    outside = np.ones((60, 80), bool)
    outside[10:20, 30:50] = False
    np.testing.assert_array_equal(out[outside], frame[outside])
    half = composite(frame, rgba, opacity=0.5)
    np.testing.assert_allclose(half[10:20, 30:40], frame[10:20, 30:40] + (np.array([200, 100, 0])
                               - frame[10:20, 30:40]) * 0.5, atol=0.5 + 1e-6)
    np.testing.assert_array_equal(composite(frame, np.zeros_like(rgba)), frame)
    for h, w in ((1, 1), (4, 1), (1, 3)):          # boxes of 1 to 4 pixels (not OpenCV scalars)
        dot = np.zeros_like(rgba)
        dot[5:5 + h, 7:7 + w] = [200, 100, 0, 51]
        np.testing.assert_allclose(composite(frame, dot)[5:5 + h, 7:7 + w],
                                   frame[5:5 + h, 7:7 + w] * 0.8 + np.array([200, 100, 0]) * 0.2,
                                   atol=0.5 + 1e-6)
    with pytest.raises(HumocapError, match="rgba"):
        composite(frame, rgba[:, :40])
    with pytest.raises(HumocapError, match="frame_rgb"):
        composite(frame.astype(float), rgba)
    with pytest.raises(HumocapError, match=r"rgba: expected a uint8 \(h, w, 4\) patch that fits in the 80x60 frame"):
        composite(frame, rgba[:20, :20], at=(70, 5))
    with pytest.raises(HumocapError, match="opacity"):
        composite(frame, rgba, opacity=1.5)


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), opacity=st.floats(0, 1), strided=st.booleans(), patch=st.booleans())
def test_composite_is_the_straight_alpha_formula_rounded(seed, opacity, strided, patch):
    rng = np.random.default_rng(seed)
    h, w = rng.integers(1, 40, 2)
    frame = rng.integers(0, 256, (h, w, 3), dtype=np.uint8)
    rgba = rng.integers(0, 256, (h, w, 4), dtype=np.uint8)
    rgba[..., 3] *= rng.random((h, w)) < 0.7                      # some pixels off the body
    if strided:                                                  # views, not contiguous arrays
        frame = np.ascontiguousarray(np.repeat(frame, 2, axis=1))[:, ::2]
        rgba = np.ascontiguousarray(np.repeat(rgba, 2, axis=1))[:, ::2]
    a = rgba[..., 3:].astype(np.float64) / 255 * opacity
    expected = frame + (rgba[..., :3].astype(np.float64) - frame) * a
    if patch:                      # the same blend given as a patch of it, placed at (x, y)
        y0, x0 = rng.integers(0, h), rng.integers(0, w)
        y1, x1 = rng.integers(y0 + 1, h + 1), rng.integers(x0 + 1, w + 1)
        rgba, keep = rgba[y0:y1, x0:x1], np.zeros((h, w), bool)
        keep[y0:y1, x0:x1] = True
        expected = np.where(keep[..., None], expected, frame)
        out = composite(frame, rgba, opacity, at=(x0, y0))
    else:
        out = composite(frame, rgba, opacity)
        np.testing.assert_array_equal(out[rgba[..., 3] == 0], frame[rgba[..., 3] == 0])
    assert out.shape == frame.shape and out.dtype == np.uint8
    np.testing.assert_allclose(out, expected, atol=0.5 + 0.01)   # rounded (blendLinear: float32)
    # the same blend on a BGR frame, for OpenCV's encoders: the same pixels, channels reversed
    at = (x0, y0) if patch else None
    np.testing.assert_array_equal(composite(frame[..., ::-1], rgba, opacity, bgr=True, at=at), out[..., ::-1])


# ----------------------------------------------------------------------------- drawing
def test_draw_skeleton_draws_lines_where_the_joints_project(sk):
    camera = Camera.default(640, 480)
    positions = pose_of(sk, 6)
    uv = opencv_projection(camera, positions)
    frame = np.zeros((480, 640, 3), np.uint8)
    out = draw_skeleton(frame, camera.project(positions), sk.parents, color=(255, 0, 0), thickness=3,
                        joint_radius=0)
    assert not frame.any()
    red = out[..., 0]
    for j, p in enumerate(sk.parents):
        if p >= 0 and np.linalg.norm(uv[j] - uv[p]) > 4:
            for t in (0.25, 0.5, 0.75):
                x, y = np.round(uv[p] + t * (uv[j] - uv[p])).astype(int)
                assert red[y, x] > 128, f"no line between {sk.joint_names[p]} and {sk.joint_names[j]}"
    # nothing more than a few pixels from any bone
    bones = np.zeros((480, 640), np.uint8)
    for j, p in enumerate(sk.parents):
        if p >= 0:
            cv2.line(bones, tuple(np.round(uv[p]).astype(int)), tuple(np.round(uv[j]).astype(int)), 1, 9)
    assert not red[bones == 0].any()
    assert not out[..., 1:].any()
    # a joint without a projection takes its bones with it
    hidden = camera.project(positions)
    hidden[sk.index("l_wrist")] = np.nan
    forearm = np.round((uv[sk.index("l_elbow")] + uv[sk.index("l_wrist")]) / 2).astype(int)
    out = draw_skeleton(frame, hidden, sk.parents, color=(255, 0, 0), thickness=3, joint_radius=0)
    assert out[forearm[1], forearm[0], 0] == 0 or np.linalg.norm(
        uv[sk.index("l_elbow")] - uv[sk.index("l_wrist")]) < 4
    # per-joint colours and dots
    dots = draw_skeleton(frame, uv, sk.parents, color=side_colors(sk, (200, 200, 200)), joint_radius=4)
    x, y = np.round(uv[sk.index("l_knee")]).astype(int)
    assert dots[y, x, 2] > dots[y, x, 0]                       # the left is bluer
    np.testing.assert_allclose(side_colors(sk, (0.5, 0.5, 0.5))[sk.index("sacroiliac")], 0.5)
    with pytest.raises(HumocapError, match="points_2d"):
        draw_skeleton(frame, uv[:, :1], sk.parents)


def test_draw_skeleton_does_not_hang(sk):
    """A hang guard only: its speed is measured in benchmarks/bench_posing.py (the export)."""
    uv = Camera.default(640, 480).project(pose_of(sk, 7))
    frame = np.zeros((480, 640, 3), np.uint8)
    start = time.perf_counter()
    for _ in range(50):
        draw_skeleton(frame, uv, sk.parents)
    assert time.perf_counter() - start < 5.0


def test_draw_pose_draws_either_view_in_either_channel_order(sk):
    camera = Camera.default(320, 240)
    positions = pose_of(sk, 9)
    pelvis = np.round(opencv_projection(camera, positions)[sk.index("sacroiliac")]).astype(int)
    frame = np.zeros((240, 320, 3), np.uint8)
    rgb = draw_pose(frame, "skeleton", camera, sk, positions)
    bgr = draw_pose(frame, "skeleton", camera, sk, positions, bgr=True)
    np.testing.assert_array_equal(rgb[pelvis[1], pelvis[0]], (240, 228, 66))     # the midline's dot (Okabe-Ito yellow)
    np.testing.assert_array_equal(bgr[..., ::-1], rgb)
    assert not frame.any()

    class Scene:                                  # what draw_pose asks of a HumanoidScene
        def __init__(self):
            self.camera, self.calls = Camera.default(64, 48), []

        def set_camera(self, cam):
            self.calls.append("set_camera")
            self.camera = cam

        def set_pose(self, tf):
            self.calls.append(("set_pose", tf))

        def render_over(self, image, opacity, *, bgr):
            self.calls.append(("render_over", opacity, bgr))
            return image + 1

    scene, tf = Scene(), np.eye(4)
    out = draw_pose(frame, "mesh", camera, sk, positions, tf, scene=scene, opacity=0.3, bgr=True)
    assert scene.calls == ["set_camera", ("set_pose", tf), ("render_over", 0.3, True)] and out.max() == 1
    draw_pose(frame, "mesh", camera, sk, positions, tf, scene=scene)
    assert scene.calls[3:] == [("set_pose", tf), ("render_over", 1.0, False)]    # same camera: kept
    with pytest.raises(HumocapError, match=r"view: expected one of \('skeleton', 'mesh'\), got 'wire'"):
        draw_pose(frame, "wire", camera, sk, positions)


def test_resize_and_jpeg_for_the_image_widget(rng):
    frame = np.zeros((120, 160, 3), np.uint8)
    frame[:, 80:] = [250, 20, 10]
    small = resize(frame, (80, 60))
    assert small.shape == (60, 80, 3)
    np.testing.assert_array_equal(small[:, 45:], np.broadcast_to([250, 20, 10], (60, 35, 3)))
    assert resize(frame, (320, 240)).shape == (240, 320, 3)
    same = resize(frame, (160, 120))
    assert same is not frame and np.array_equal(same, frame)
    data = encode_jpeg(frame, quality=95)
    assert data[:2] == b"\xff\xd8"                              # a JPEG
    decoded_rgb = cv2.cvtColor(cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR), cv2.COLOR_BGR2RGB)
    assert np.abs(decoded_rgb[:, 100:].astype(int) - [250, 20, 10]).max() < 12   # RGB order kept
    assert encode_jpeg(frame[..., ::-1], quality=95, bgr=True) == data      # BGR in: no conversion
    assert len(encode_jpeg(rng.integers(0, 256, (120, 160, 3), dtype=np.uint8), quality=20)) < len(
        encode_jpeg(rng.integers(0, 256, (120, 160, 3), dtype=np.uint8), quality=95))
    with pytest.raises(HumocapError, match="quality"):
        encode_jpeg(frame, quality=0)
    with pytest.raises(HumocapError, match="size"):
        resize(frame, (0, 10))


# ----------------------------------------------------------------------------- export
def test_skeleton_export_draws_the_motion_where_opencv_projects_it(real_clip, walk, camera, tmp_path):
    calls = []
    out = export_overlay(real_clip, walk, camera, tmp_path / "skeleton.avi", codec="mjpeg",
                         progress=lambda done, total: calls.append((done, total)))
    assert out == tmp_path / "skeleton.avi"
    assert calls == [(0, 30), (10, 30), (20, 30), (30, 30)]
    frames, fps, size = decoded(out)
    source, source_fps, _ = decoded(real_clip)
    assert (len(frames), size, fps) == (N_FRAMES, SIZE, pytest.approx(source_fps))
    positions = walk.joint_positions()
    checked, sides_seen = 0, set()
    for f in (0, 13, 29):
        uv = opencv_projection(camera, positions[f])
        got, plain = frames[f].astype(int), source[f].astype(int)
        names = walk.skeleton.joint_names
        side = [n[0] if n[:2] in ("l_", "r_") else "c" for n in names]
        for j, (u, v) in enumerate(np.round(uv).astype(int)):
            # a dot within 8 px of another side's joint may be overdrawn by its dot or bone
            crowded = any(side[k] != side[j] and np.hypot(*(uv[k] - uv[j])) < 8 for k in range(len(names)))
            if 3 <= u < SIZE[0] - 3 and 3 <= v < SIZE[1] - 3 and not crowded:
                dot = got[v - 1:v + 2, u - 1:u + 2].reshape(-1, 3).mean(axis=0)   # the joint's dot
                want = {"l": (86, 180, 233), "r": (213, 94, 0)}.get(side[j], (240, 228, 66))
                assert np.abs(dot - want).max() < 40, (f, walk.skeleton.joint_names[j], dot)
                checked += 1
                sides_seen.add(side[j])
        # away from the figure (bones and dots grown by 10 px: JPEG's 8x8 blocks) the frame is the video's
        near = np.zeros(SIZE[::-1], np.uint8)
        for j, p in enumerate(walk.skeleton.parents):
            if p >= 0:
                cv2.line(near, tuple(np.round(uv[p]).astype(int)), tuple(np.round(uv[j]).astype(int)), 1, 20)
        changed = np.abs(got - plain).max(axis=-1) > 60
        assert changed[near == 1].sum() > 200                          # the figure is there...
        assert changed[near == 0].mean() < 0.002                       # ...and nowhere else
        assert np.abs(got - plain)[near == 0].mean() < 4
    assert checked >= 12 and {"l", "r"} <= sides_seen     # both sides; the midline: test_draw_pose_...


def test_mesh_export_renders_the_motion_through_the_camera(real_clip, walk, camera, tmp_path):
    from humocap.render import HumanoidScene

    out = export_overlay(VideoSource(real_clip, cache_mb=0), walk, camera, tmp_path / "mesh.avi",
                         view="mesh", opacity=1.0, codec="mjpeg")
    frames, _, size = decoded(out)
    source, _, _ = decoded(real_clip)
    assert (len(frames), size) == (N_FRAMES, SIZE)
    positions, transforms = walk.forward_kinematics()
    scene = HumanoidScene(walk.skeleton, camera)
    try:
        for f in (0, 29):
            scene.set_pose(transforms[f])
            body = scene.render_rgba()[..., 3] > 0
            got, plain = frames[f].astype(int), source[f].astype(int)
            # the model is where OpenCV projects its joints...
            uv = np.round(opencv_projection(camera, positions[f])).astype(int)
            assert body[uv[:, 1], uv[:, 0]].all()
            # ...drawn in its own colours (orange: red over blue, so not channel-swapped) ...
            r, g, b = got[body].mean(axis=0)
            assert r > b + 40
            assert np.abs(got - plain).max(axis=-1)[body].mean() > 30
            # ...as a scene through this camera renders it over this frame (JPEG's losses aside)...
            want = scene.render_over(source[f]).astype(int)
            assert np.abs(got - want)[body].mean() < 12
            changed = np.abs(got - plain).max(axis=-1) > 50
            grown = cv2.dilate(body.astype(np.uint8), np.ones((5, 5), np.uint8)) == 1
            assert changed[~grown].sum() < 0.02 * changed.sum()
            # ...and the rest of the frame is the video's
            rest = cv2.erode((~body).astype(np.uint8), np.ones((9, 9), np.uint8)) == 1
            assert (np.abs(got - plain).max(axis=-1)[rest] > 60).mean() < 0.002
            assert np.abs(got - plain)[rest].mean() < 6
    finally:
        scene.close()


def test_export_refuses_bad_arguments_before_any_work(real_clip, walk, camera, tmp_path):
    calls = []

    def progress(done, total):
        calls.append(done)

    target = tmp_path / "out.mp4"
    cases = [
        ((real_clip, walk, camera, real_clip), {}, "that is the input video"),
        ((real_clip, walk, camera, tmp_path / "out.avi"), {"codec": "h264"},
         r"out\.avi: codec: expected one of .* got 'h264'"),
        ((real_clip, walk, camera, tmp_path / "out.mkv"), {}, r"cannot write '\.mkv' videos"),
        ((real_clip, walk, camera, tmp_path / "no" / "out.mp4"), {}, "does not exist"),
        ((real_clip, walk, camera, target), {"view": "wire"}, r"view: expected one of \('skeleton', 'mesh'\)"),
        ((real_clip, walk, camera, target), {"opacity": 2}, r"opacity: expected a number in \[0, 1\]"),
        ((real_clip, walk, camera, target), {"progress": "yes"}, "progress: expected a callable"),
        ((real_clip, walk_motion(n_frames=12), camera, target), {},
         r"motion: expected one pose per frame .*\(30\), got 12"),
        ((real_clip, "walk", camera, target), {}, "motion: expected a Motion, got str"),
        ((real_clip, walk, camera.to_dict(), target), {}, "camera: expected a Camera, got dict"),
    ]
    for args, kwargs, message in cases:
        with pytest.raises(HumocapError, match=message):
            export_overlay(*args, **{"progress": progress, **kwargs})
    with pytest.raises(FileNotFoundError, match="missing.mp4: no such video file"):   # VideoSource's
        export_overlay(tmp_path / "missing.mp4", walk, camera, target, progress=progress)
    assert calls == [] and list(tmp_path.iterdir()) == []      # no progress, no file, no temporary


def test_a_video_source_given_stays_open_and_a_path_is_closed(real_clip, walk, camera, tmp_path):
    video = VideoSource(real_clip, cache_mb=0)
    export_overlay(video, walk, camera, tmp_path / "a.mp4")
    assert video.frame(3).shape == SIZE[::-1] + (3,)                  # still open
    video.close()
    small = camera.scaled(160, 90)                                   # the camera sets the output size
    export_overlay(real_clip, walk, small, tmp_path / "b.mp4")
    _, _, size = decoded(tmp_path / "b.mp4")
    assert size == (160, 90)


_WITHOUT_NOTEBOOK = r"""
import importlib.abc, json, sys
BLOCKED = tuple(sys.argv[1].split(","))
class Block(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in BLOCKED:
            raise ModuleNotFoundError(f"No module named {name!r} (blocked by the test)", name=name)
        return None
sys.meta_path.insert(0, Block())
import numpy as np
from humocap.camera import Camera
from humocap.demo import walk_motion
from humocap.overlay import export_overlay
from humocap.video import VideoSource
view, clip, out = sys.argv[2:5]
export_overlay(clip, walk_motion(n_frames=30), Camera.default(320, 180), out, view=view)
with VideoSource(out) as v:
    n = len(v)
print(json.dumps({"frames": n, "loaded": sorted({m.split(".")[0] for m in sys.modules} & set(BLOCKED)
                                                 | {m for m in ("pyvista", "vtkmodules") if m in sys.modules})}))
"""


@pytest.mark.parametrize("view, blocked", [
    ("skeleton", "ipywidgets,anywidget,trame,trame_vtk,trame_pyvista,matplotlib,pyvista,vtk,vtkmodules"),
    ("mesh", "ipywidgets,anywidget,trame,trame_vtk,trame_pyvista"),   # PyVista needs matplotlib
])
def test_export_needs_no_notebook_packages(real_clip, tmp_path, view, blocked):
    """The overlay export of a script or the command line: no ipywidgets (nor trame); the
    stick figure needs no PyVista either (OpenCV and PyAV only)."""
    out = tmp_path / f"{view}.mp4"
    env = {k: v for k, v in os.environ.items() if k != "DISPLAY"}
    result = subprocess.run([sys.executable, "-c", _WITHOUT_NOTEBOOK, blocked, view, str(real_clip), str(out)],
                            capture_output=True, text=True, timeout=300, check=False, env=env)
    assert result.returncode == 0, result.stderr[-3000:]
    report = json.loads(result.stdout.strip().splitlines()[-1])
    assert report["frames"] == N_FRAMES
    assert report["loaded"] == ([] if view == "skeleton" else ["pyvista", "vtkmodules"])
