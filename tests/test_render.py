"""Rendering: the 3D scene agrees with the camera model, poses move actors, threads are safe.

(The 2D image operations, ``humocap.overlay``, are tested in ``test_overlay.py``; the
render thread, ``humocap._worker.RenderWorker``, here, with the scene it exists for.)

These tests need an off-screen OpenGL (EGL with Mesa on Linux: ``libegl1`` and
``libgl1-mesa-dri``).  Without one they fail, naming what is missing; they never skip.

The composite reference image ``tests/data/render_composite.png`` is regenerated with::

    HUMOCAP_REGENERATE_REFERENCES=1 .venv/bin/python -m pytest tests/test_render.py -k reference

(then look at it before committing it).
"""

from __future__ import annotations

import os
import subprocess
import sys
import threading
from pathlib import Path

import cv2
import numpy as np
import pytest

from humocap import Skeleton, forward_kinematics
from humocap._worker import RenderWorker
from humocap.camera import Camera
from humocap.errors import HumocapError
from humocap.overlay import composite, side_colors
from humocap.render import ClientScene, HumanoidScene
from humocap.rotations import quat_from_euler

REFERENCE = Path(__file__).parent / "data" / "render_composite.png"
REGENERATE = os.environ.get("HUMOCAP_REGENERATE_REFERENCES") == "1"


# ----------------------------------------------------------------------------- helpers
@pytest.fixture(scope="module")
def sk() -> Skeleton:
    return Skeleton.humanoid(1.75)


def make_scene(sk: Skeleton, camera: Camera, **kwargs) -> HumanoidScene:
    try:
        return HumanoidScene(sk, camera, **kwargs)
    except RuntimeError as exc:
        pytest.fail(f"off-screen OpenGL is not available, so nothing can be rendered: {exc}")


@pytest.fixture
def scene(sk):
    s = make_scene(sk, Camera.default(320, 240))
    yield s
    s.close()


def pose(sk: Skeleton, seed: int | None) -> tuple[np.ndarray, np.ndarray]:
    """Joint positions (J, 3) and transforms (J, 4, 4): the rest pose (None) or a random one."""
    euler = np.zeros((len(sk), 3))
    root = np.array(sk.offsets[0])
    if seed is not None:
        rng = np.random.default_rng(seed)
        euler = rng.uniform(-0.6, 0.6, (len(sk), 3))
        euler[0] = [rng.uniform(-0.2, 0.2), rng.uniform(-np.pi, np.pi), rng.uniform(-0.2, 0.2)]
        root += [rng.uniform(-0.3, 0.3), rng.uniform(-0.1, 0.1), rng.uniform(-0.3, 0.3)]
    return forward_kinematics(sk, root, quat_from_euler(euler))


def render_pose(scene: HumanoidScene, transforms: np.ndarray) -> np.ndarray:
    scene.set_pose(transforms)
    return scene.render_rgba()


# ----------------------------------------------------------------------------- geometry
CAMERAS = {
    "default": Camera.default(640, 480),
    "off-centre principal point, long lens": Camera(640, 480, 900.0, 250.3, 300.7).look_at(
        [0.8, 1.3, 4.2], [0.1, 0.9, 0.0]),
    "small, wide, from above": Camera(320, 200, 180.0, 170.2, 90.6).look_at([-1.5, 2.6, 2.2], [0, 0.8, 0]),
    "portrait, zoomed": Camera.default(360, 640).with_focal(700.0),
}


@pytest.mark.parametrize("name", list(CAMERAS))
def test_rendered_joints_land_on_their_projection(sk, name):
    camera = CAMERAS[name]
    scene = make_scene(sk, Camera.default(64, 48))    # set_camera below must resize the window
    scene.set_camera(camera)
    scene.set_appearance(segments=False)
    errors = []
    for seed in (None, 1, 2):
        positions, transforms = pose(sk, seed)
        scene.set_pose(transforms)
        expected = camera.project(positions)
        for j in range(len(sk)):
            scene.set_appearance(joint_markers=[j])
            mask = scene.render_rgba()[..., 3] > 0
            rows, cols = np.nonzero(mask)
            if rows.size == 0 or mask[[0, -1]].any() or mask[:, [0, -1]].any():
                continue                                 # off the image or cut by its edge
            errors.append(np.hypot(cols.mean() - expected[j, 0], rows.mean() - expected[j, 1]))
    scene.close()
    assert len(errors) >= 30, f"only {len(errors)} joint spheres were fully in view"
    assert max(errors) < 1.0, f"rendered joints are up to {max(errors):.2f} px from Camera.project"
    assert np.median(errors) < 0.3


RENDER_OVER_CAMERAS = dict(CAMERAS, **{
    "inside the body (part of it behind the camera)": Camera.default(320, 240).look_at(
        [0.0, 1.3, 0.0], [0.0, 1.3, 3.0]),
    "looking away (nothing on the screen)": Camera.default(320, 240).look_at(
        [0.0, 1.0, 3.0], [0.0, 1.0, 6.0]),
})


@pytest.mark.parametrize("name", list(RENDER_OVER_CAMERAS))
def test_render_over_is_composite_of_render_rgba_to_the_bit(sk, name):
    """The posing view's fast path (only the model's screen box read back and blended)
    gives the very pixels of the full render composited, for any camera and pose."""
    camera = RENDER_OVER_CAMERAS[name]
    frame = np.random.default_rng(3).integers(0, 256, (camera.height, camera.width, 3), np.uint8)
    kept = frame.copy()
    for kwargs in ({}, {"anti_aliasing": "fxaa", "opacity": 0.7}, {"anti_aliasing": "msaa"}):
        scene = make_scene(sk, camera, **kwargs)
        try:
            for seed, shift in ((None, 0.0), (1, 0.0), (2, -1.4), (4, 2.5)):   # shifted: cut by an edge
                _, transforms = pose(sk, seed)
                transforms[:, 0, 3] += shift
                scene.set_pose(transforms)
                for opacity, bgr in ((1.0, False), (0.55, True)):
                    image = frame[..., ::-1] if bgr else frame
                    fast = scene.render_over(image, opacity, bgr=bgr)
                    full = composite(image, scene.render_rgba(), opacity, bgr=bgr)
                    np.testing.assert_array_equal(fast, full, err_msg=f"{name} {kwargs} seed {seed}")
        finally:
            scene.close()
    np.testing.assert_array_equal(frame, kept)


def test_render_over_reads_back_only_the_model_and_checks_the_frame(sk, scene):
    _, transforms = pose(sk, None)
    scene.set_pose(transforms)
    x, y, w, h = scene._screen_box()
    assert w * h < 0.25 * scene.camera.width * scene.camera.height     # the fast path is taken
    with pytest.raises(HumocapError, match=r"frame_rgb: expected 320x240 \(the camera's size\), got 160x120"):
        scene.render_over(np.zeros((120, 160, 3), np.uint8))
    transforms[:, 0, 3] += 5.0                                         # in front, off the image
    scene.set_pose(transforms)
    assert scene._screen_box() is None
    frame = np.full((240, 320, 3), 7, np.uint8)
    assert np.array_equal(scene.render_over(frame), frame)
    with pytest.raises(HumocapError, match="opacity"):                 # refused all the same
        scene.render_over(frame, opacity=2.0)


def test_set_camera_resizes_and_keeps_the_transparent_background(sk, scene):
    _, transforms = pose(sk, None)
    scene.set_pose(transforms)
    for camera in (Camera.default(200, 150), Camera.default(333, 517)):
        scene.set_camera(camera)
        rgba = scene.render_rgba()
        assert rgba.shape == (camera.height, camera.width, 4) and rgba.dtype == np.uint8


def test_background_is_transparent_and_the_body_opaque(sk, scene):
    positions, transforms = pose(sk, None)
    rgba = render_pose(scene, transforms)
    alpha = rgba[..., 3]
    uv = scene.camera.project(positions)
    ends = positions + np.einsum("jab,jb->ja", transforms[:, :3, :3], sk.segment_ends)
    body = scene.camera.project(np.concatenate([positions, ends]))
    margin = 0.15 * scene.camera.focal / scene.camera.depth(positions).min()   # > any radius
    x0, y0 = np.floor(body.min(axis=0) - margin).astype(int)
    x1, y1 = np.ceil(body.max(axis=0) + margin).astype(int)
    outside = np.ones_like(alpha, dtype=bool)
    outside[max(y0, 0):y1, max(x0, 0):x1] = False
    assert outside.sum() > 0.3 * alpha.size
    assert not alpha[outside].any(), "alpha is not 0 away from the body"
    assert not rgba[alpha == 0, :3].any()
    pelvis = np.round(uv[sk.index("sacroiliac")]).astype(int)
    assert alpha[pelvis[1], pelvis[0]] == 255
    assert set(np.unique(alpha)) == {0, 255}            # no anti-aliasing: hard edges
    scene.set_appearance(opacity=0.5)
    assert set(np.unique(scene.render_rgba()[..., 3])) == {0, 128}


def test_pose_updates_move_actors_without_rebuilding_meshes(sk, scene):
    actors = scene.segment_actors + scene.marker_actors
    meshes = [a.GetMapper().GetInput() for a in actors]
    before = [(m.GetMTime(), m.GetNumberOfPoints()) for m in meshes]
    matrices = [a.GetUserMatrix() for a in actors]
    images = [render_pose(scene, pose(sk, seed)[1]) for seed in (None, 3, 4, 4)]
    assert all(a.GetMapper().GetInput() is m for a, m in zip(actors, meshes))
    assert [(m.GetMTime(), m.GetNumberOfPoints()) for m in meshes] == before
    assert all(a.GetUserMatrix() is m for a, m in zip(actors, matrices))
    assert (images[0] != images[1]).any() and (images[1] != images[2]).any()
    np.testing.assert_array_equal(images[2], images[3])     # same pose, same image
    _, tf = pose(sk, 4)
    j = scene.segment_joints[3]
    got = np.array([[matrices[3].GetElement(r, c) for c in range(4)] for r in range(4)])
    np.testing.assert_allclose(got, tf[j])


def test_set_pose_rejects_the_wrong_shape(sk, scene):
    with pytest.raises(HumocapError, match=r"transforms: expected .*\(16, 4, 4\)"):
        scene.set_pose(np.eye(4))
    with pytest.raises(HumocapError, match="anti_aliasing"):
        HumanoidScene(sk, scene.camera, anti_aliasing="ssaa")


def test_appearance_colours_sides_texture_and_visibility(sk, scene):
    positions, transforms = pose(sk, None)
    scene.set_pose(transforms)
    uv = scene.camera.project(positions)

    def colour_at(rgba, joint_a, joint_b):
        u, v = np.round((uv[sk.index(joint_a)] + uv[sk.index(joint_b)]) / 2).astype(int)
        return rgba[v - 1:v + 2, u - 1:u + 2, :3].reshape(-1, 3).mean(axis=0)

    plain = scene.render_rgba()
    left, right = colour_at(plain, "l_hip", "l_knee"), colour_at(plain, "r_hip", "r_knee")
    assert left[2] / left[0] > 1.2 * right[2] / right[0]     # the left thigh is bluer
    np.testing.assert_allclose(side_colors(sk, (0.5, 0.5, 0.5))[sk.index("sacroiliac")], 0.5)

    scene.set_appearance(color=np.tile([0.2, 0.9, 0.2], (len(sk), 1)))
    green = colour_at(scene.render_rgba(), "l_hip", "l_knee")
    assert green[1] > 2 * green[0] and green[1] > 2 * green[2]

    stripes = np.zeros((32, 32, 3), np.uint8)
    stripes[::4] = 255
    scene.set_appearance(texture=stripes)
    textured = scene.render_rgba()
    hip_v, knee_v = uv[sk.index("l_hip"), 1], uv[sk.index("l_knee"), 1]
    thigh = slice(int(hip_v + 0.3 * (knee_v - hip_v)), int(knee_v - 0.2 * (knee_v - hip_v)))
    column = textured[thigh, round(uv[sk.index("l_knee"), 0]), 1].astype(float)
    assert column.std() > 20                                  # stripes along the thigh
    scene.set_appearance(texture=None)
    assert render_pose(scene, transforms)[thigh, round(uv[sk.index("l_knee"), 0]), 1].std() < 10

    scene.set_appearance(segments=False, joint_markers=["l_knee", 0], marker_color=(0.1, 0.2, 0.95))
    rgba = scene.render_rgba()
    alpha = rgba[..., 3] > 0
    r, g, b = rgba[alpha, :3].astype(float).mean(axis=0)
    assert b > 2 * r and b > 2 * g                            # the markers took their colour
    n_labels, _ = cv2.connectedComponents(alpha.astype(np.uint8))
    assert n_labels - 1 == 2                                  # two spheres, nothing else
    scene.set_appearance(segments=True, joint_markers=False)
    with pytest.raises(HumocapError, match="color"):
        scene.set_appearance(color=(255, 0, 0))
    with pytest.raises(HumocapError, match="texture"):
        scene.set_appearance(texture=np.zeros((4, 4), np.uint8))
    with pytest.raises(HumocapError, match="unknown joint"):
        scene.set_appearance(joint_markers=["l_knuckle"])


@pytest.mark.parametrize("mode", ["msaa", "fxaa"])
def test_anti_aliasing(sk, mode):
    scene = make_scene(sk, Camera.default(320, 240), anti_aliasing=mode)
    for actor in scene.segment_actors + scene.marker_actors:      # flat colour: no shading
        actor.prop.ambient, actor.prop.diffuse, actor.prop.specular = 1.0, 0.0, 0.0
    scene.set_appearance(color=np.tile([0.2, 0.8, 0.4], (len(sk), 1)),
                         marker_color=np.tile([0.2, 0.8, 0.4], (len(sk), 1)))
    rgba = render_pose(scene, pose(sk, 5)[1])
    scene.close()
    alpha = rgba[..., 3]
    if mode == "msaa":
        edge = (alpha >= 64) & (alpha < 255)
        assert edge.sum() > 100, "MSAA left no partly covered pixels"
        # straight alpha: edge colours are the surface colour, not darkened by coverage
        np.testing.assert_allclose(rgba[edge, :3].mean(axis=0), [51, 204, 102], atol=6)
    else:
        assert set(np.unique(alpha)) == {0, 255}                 # FXAA smooths colour only
        assert len(np.unique(rgba[alpha == 255, 1])) > 5


# ----------------------------------------------------------------------------- client scene
def test_client_scene_poses_the_same_body_without_an_opengl_context(sk):
    positions, tf = pose(sk, 8)
    scene = ClientScene(sk, pose(sk, None)[1], size=(320, 240), color=(0.2, 0.4, 0.6),
                        view=([0.0, 1.0, 4.0], [0.0, 1.0, 0.0], [0.0, 1.0, 0.0], 35.0))
    try:
        assert not scene.plotter.render_window.GetInitialized()
        assert scene.segment_joints == tuple(int(j) for j in np.flatnonzero(sk.segment_radii > 0))
        assert (len(scene.marker_actors), len(scene.ground_actors)) == (len(sk), 2)
        assert scene.plotter.camera.view_angle == pytest.approx(35.0)
        meshes = [a.GetMapper().GetInput() for a in scene.segment_actors]
        before = [m.GetMTime() for m in meshes]
        scene.set_pose(tf)
        np.testing.assert_array_equal(scene.transforms, tf)
        for j, actor in enumerate(scene.marker_actors):            # spheres centred on the joints
            np.testing.assert_allclose(np.reshape(actor.bounds, (3, 2)).mean(axis=1), positions[j], atol=1e-9)
        assert [m.GetMTime() for m in meshes] == before             # no mesh rebuilt
        left = scene.segment_actors[scene.segment_joints.index(sk.index("l_knee"))].prop.color.float_rgb
        np.testing.assert_allclose(left, side_colors(sk, (0.2, 0.4, 0.6))[sk.index("l_knee")], atol=0.5 / 255)
        with pytest.raises(HumocapError, match=r"transforms: expected finite joint transforms of shape \(16, 4, 4\)"):
            scene.set_pose(tf[:3])
        assert not scene.plotter.render_window.GetInitialized()
    finally:
        scene.close()
    bare = ClientScene(sk, tf, size=(64, 48), joint_markers=False, ground=False)
    assert (bare.marker_actors, bare.ground_actors) == ([], [])
    bare.close()
    with pytest.raises(HumocapError, match=r"color: expected RGB floats in \[0, 1\]"):
        ClientScene(sk, tf, size=(64, 48), color=(255, 0, 0))


def test_the_old_names_in_humocap_render_still_work():
    """Moved to humocap.overlay, humocap._worker and humocap.view3d; one release here too."""
    import humocap._worker
    import humocap.overlay
    import humocap.render
    import humocap.view3d
    for name in ("composite", "draw_skeleton", "encode_jpeg", "resize", "side_colors", "SKELETON_COLOR"):
        assert getattr(humocap.render, name) is getattr(humocap.overlay, name), name
    assert humocap.render.RenderWorker is humocap._worker.RenderWorker
    for name in ("interactive_view", "View3D", "VIEW3D_HOST", "VIEW3D_BACKENDS"):
        assert getattr(humocap.render, name) is getattr(humocap.view3d, name), name
    with pytest.raises(AttributeError, match="no attribute 'View4D'"):
        humocap.render.View4D  # noqa: B018


# ----------------------------------------------------------------------------- reference image
def reference_frame(sk: Skeleton) -> np.ndarray:
    """A fixed pose, textured and with joint spheres, over a procedural background."""
    camera = Camera.default(320, 240).with_focal(300.0)
    v, u = np.mgrid[0:240, 0:320]
    background = np.stack([60 + v * 0.6, 90 + v * 0.4, 160 - v * 0.3], axis=-1)
    background[((u // 20 + v // 20) % 2 == 0) & (v > 150)] *= 0.7
    stripes = np.full((16, 16, 3), 255, np.uint8)
    stripes[::4] = [90, 90, 200]
    euler = np.zeros((len(sk), 3))
    for name, angles in {"HumanoidRoot": (0, 0.6, 0), "l_shoulder": (-1.2, 0, 0.4), "l_elbow": (-1.0, 0, 0),
                         "r_shoulder": (0.3, 0, -0.9), "l_hip": (-0.7, 0, 0.1), "l_knee": (1.1, 0, 0),
                         "vl5": (0.2, 0.3, 0), "skullbase": (-0.2, -0.5, 0)}.items():
        euler[sk.index(name)] = angles
    _, transforms = forward_kinematics(sk, sk.offsets[0], quat_from_euler(euler))
    scene = make_scene(sk, camera, texture=stripes)
    try:
        rgba = render_pose(scene, transforms)
    finally:
        scene.close()
    return composite(background.astype(np.uint8), rgba, opacity=0.9)


def test_composite_matches_the_reference_image(sk):
    frame = reference_frame(sk)
    if REGENERATE:
        REFERENCE.parent.mkdir(exist_ok=True)
        cv2.imwrite(str(REFERENCE), cv2.cvtColor(frame, cv2.COLOR_RGB2BGR))
    if not REFERENCE.is_file():
        pytest.fail(f"{REFERENCE} is missing: regenerate it (see this module's docstring)")
    reference = cv2.cvtColor(cv2.imread(str(REFERENCE)), cv2.COLOR_BGR2RGB)
    assert reference.shape == frame.shape
    diff = np.abs(frame.astype(int) - reference).max(axis=-1)
    assert diff.mean() < 2 and np.percentile(diff, 99) < 30, (
        f"composite differs from {REFERENCE.name}: mean {diff.mean():.2f}, "
        f"99th percentile {np.percentile(diff, 99):.1f} levels")


# ----------------------------------------------------------------------------- threads
def test_a_missing_opengl_is_an_error_not_a_crash(tmp_path):
    """Without a usable EGL, VTK falls back to OSMesa and its first render segfaults."""
    code = ("from humocap import Skeleton\nfrom humocap.camera import Camera\n"
            "from humocap.render import HumanoidScene\n"
            "try:\n    HumanoidScene(Skeleton.humanoid(), Camera.default(64, 48)).render_rgba()\n"
            "except RuntimeError as exc:\n    print('error:', exc)\nelse:\n    print('rendered')\n")
    env = {**os.environ, "__EGL_VENDOR_LIBRARY_FILENAMES": str(tmp_path / "no-such-vendor.json")}
    env.pop("DISPLAY", None)
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=120,
                         check=False)
    assert out.returncode == 0, f"the process died ({out.returncode}): {out.stderr[-500:]}"
    assert out.stdout.startswith(("error: HumanoidScene: no off-screen OpenGL", "rendered")), out.stdout
    if out.stdout.startswith("error"):
        assert "libegl1" in out.stdout                           # says what to install


def test_scene_refuses_calls_from_another_thread(sk, scene):
    caught = []
    thread = threading.Thread(target=lambda: caught.append(_raises(scene.render_rgba)))
    thread.start()
    thread.join()
    assert isinstance(caught[0], RuntimeError) and "thread" in str(caught[0])


def _raises(fn):
    try:
        fn()
    except Exception as exc:  # noqa: BLE001
        return exc
    return None


def _render_job(transforms):
    def job(scene):
        scene.set_pose(transforms)
        return scene.render_rgba()
    return job


def test_worker_renders_for_many_threads(sk):
    """The JupyterLab trap: callbacks on other threads than the one owning the GL context."""
    made = {}

    def make():
        try:
            made["worker"] = RenderWorker(lambda: make_scene(sk, Camera.default(240, 180)))
        except BaseException as exc:  # noqa: BLE001 - re-raised on the test's thread
            made["error"] = exc

    maker = threading.Thread(target=make)
    maker.start()
    maker.join()
    if "error" in made:
        raise made["error"]
    worker = made["worker"]
    poses = [pose(sk, 100 + i)[1] for i in range(20)]
    images: dict[int, np.ndarray] = {}

    def client(indices):
        for i in indices:
            images[i] = worker.run(_render_job(poses[i]))

    clients = [threading.Thread(target=client, args=(range(k, 20, 4),)) for k in range(4)]
    for c in clients:
        c.start()
    for c in clients:
        c.join()
    try:
        assert sorted(images) == list(range(20))
        flat = {images[i].tobytes() for i in range(20)}
        assert len(flat) == 20, "threaded renders returned repeated (stale) images"
        for i in (0, 7, 19):                                     # and each is its own pose
            np.testing.assert_array_equal(images[i], worker.run(_render_job(poses[i])))
        # submissions from several threads: whatever ran, ran with its own pose
        results: dict[int, np.ndarray] = {}
        futures = []
        lock = threading.Lock()

        def submitter(i):
            f = worker.submit(_render_job(poses[i]), callback=lambda img, i=i: results.__setitem__(i, img))
            with lock:
                futures.append(f)

        threads = [threading.Thread(target=submitter, args=(i,)) for i in range(10)]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
        worker.run(lambda scene: None)                          # everything before it is done
        assert results, "no submitted render ran"
        assert sum(not f.cancelled() for f in futures) == len(results)
        for i, img in results.items():
            np.testing.assert_array_equal(img, images[i])
    finally:
        worker.close()
    assert worker.scene._closed


def test_submit_coalesces_while_a_render_is_in_flight():
    started, release = threading.Event(), threading.Event()
    ran, called = [], []
    worker = RenderWorker(lambda: "scene")

    def slow(scene):
        started.set()
        release.wait(10)
        ran.append("slow")
        return "slow"

    first = worker.submit(slow, callback=called.append)
    assert started.wait(10)
    later = [worker.submit(lambda scene, i=i: ran.append(i) or i, callback=called.append) for i in range(10)]
    release.set()
    assert later[-1].result(10) == 9
    worker.close()
    assert ran == ["slow", 9] and called == ["slow", 9]
    assert first.result() == "slow"
    assert all(f.cancelled() for f in later[:-1])


def test_worker_run_reraises_and_keeps_going():
    worker = RenderWorker(lambda: {"n": 0})
    with pytest.raises(ZeroDivisionError):
        worker.run(lambda scene: 1 / 0)
    failed = worker.submit(lambda scene: 1 / 0, callback=lambda r: pytest.fail("callback after error"))
    assert isinstance(failed.exception(10), ZeroDivisionError)
    assert worker.run(lambda scene: scene.__setitem__("n", 1) or scene["n"]) == 1
    assert worker.run(lambda scene: worker.run(lambda s: "nested")) == "nested"
    worker.close()
    with pytest.raises(RuntimeError, match="closed"):
        worker.run(lambda scene: None)
    with pytest.raises(RuntimeError, match="closed"):
        worker.submit(lambda scene: None)


def test_worker_factory_errors_reach_the_caller():
    def broken():
        raise ValueError("no GL here")

    with pytest.raises(ValueError, match="no GL here"):
        RenderWorker(broken)
