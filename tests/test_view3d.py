"""The free 3D view (``humocap.view3d.interactive_view``), in-process: no browser.

What the browser would get is checked here: the actors sit where forward kinematics puts
the joints, the vtk.js scene carries the same matrices and the posing camera (view angle
included), updates move them from any thread, and building, updating and exporting a
view never creates an OpenGL context.  One test runs in a fresh process with no usable
EGL, a hostile trame configuration (``--host 0.0.0.0`` in ``sys.argv``, ``TRAME_ARGS``
and ``TRAME_DEFAULT_HOST``) and a socket guard: the server still listens on 127.0.0.1
only and nothing tries to reach another machine.  ``tests/browser/test_view3d_browser.py``
shows the view in a real browser.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import threading
import urllib.request

import numpy as np
import pytest

from humocap import Skeleton, forward_kinematics
from humocap.camera import Camera
from humocap.errors import HumocapError
from humocap.overlay import side_colors
from humocap.rotations import quat_from_euler
from humocap.view3d import View3D, interactive_view

try:
    import ipywidgets
    from trame_vtk.modules.vtk.serializers.utils import reference_id
except ImportError as exc:  # pragma: no cover - depends on the environment
    raise ImportError(f"the 3D view tests need the notebook extra ({exc.name} is missing): "
                      "pip install -e '.[test]'") from exc


# ----------------------------------------------------------------------------- helpers
@pytest.fixture(scope="module")
def sk() -> Skeleton:
    return Skeleton.humanoid(1.75)


def pose(sk: Skeleton, seed: int | None, root_shift=(0.0, 0.0, 0.0)) -> tuple[np.ndarray, np.ndarray]:
    """Joint positions (J, 3) and transforms (J, 4, 4): the rest pose (None) or a random one."""
    euler = np.zeros((len(sk), 3))
    if seed is not None:
        rng = np.random.default_rng(seed)
        euler = rng.uniform(-0.8, 0.8, (len(sk), 3))
        euler[0] = [rng.uniform(-0.3, 0.3), rng.uniform(-np.pi, np.pi), rng.uniform(-0.3, 0.3)]
    return forward_kinematics(sk, np.asarray(sk.offsets[0]) + root_shift, quat_from_euler(euler))


@pytest.fixture
def view(sk):
    v = interactive_view(sk, pose(sk, None)[1], camera=Camera.default(640, 360))
    yield v
    v.close()


def actor_matrix(actor) -> np.ndarray:
    m = actor.GetMatrix()           # the user matrix composed with the (identity) prop transform
    return np.array([[m.GetElement(i, j) for j in range(4)] for i in range(4)])


def world_points(actor) -> np.ndarray:
    pts = np.asarray(actor.GetMapper().GetInput().GetPoints().GetData())
    m = actor_matrix(actor)
    return pts @ m[:3, :3].T + m[:3, 3]


def scene_entries(view) -> dict[str, dict]:
    """id -> entry of the vtk.js scene's renderer (camera, actors)."""
    (renderer,) = view.scene_state()["scene"]["dependencies"]
    return {d["id"]: d for d in renderer["dependencies"]}


def listening_addresses(port: int) -> set[str]:
    """Local addresses with a TCP socket listening on ``port`` (from /proc/net/tcp and tcp6)."""
    found = set()
    for table, width in (("/proc/net/tcp", 8), ("/proc/net/tcp6", 32)):
        try:
            with open(table) as f:
                lines = f.read().splitlines()[1:]
        except OSError:
            continue
        for line in lines:
            local, state = line.split()[1], line.split()[3]
            addr, p = local.split(":")
            if state != "0A" or int(p, 16) != port:
                continue
            raw = bytes.fromhex(addr)
            if width == 8:
                found.add(".".join(str(b) for b in raw[::-1]))
            else:
                words = [raw[i:i + 4][::-1] for i in range(0, 16, 4)]
                found.add(":".join(b"".join(words)[i:i + 2].hex() for i in range(0, 16, 2)))
    return found


def assert_no_opengl(view) -> None:
    win = view.plotter.render_window
    assert not win.GetInitialized(), "the 3D view created an OpenGL context in the kernel"


# ----------------------------------------------------------------------------- the widget
def test_returns_a_displayable_widget_on_127_0_0_1(view):
    assert isinstance(view, ipywidgets.DOMWidget)          # displayable, and usable in a layout
    bundle, _ = view._repr_mimebundle_()
    assert "application/vnd.jupyter.widget-view+json" in bundle
    assert bundle["text/plain"].startswith("View3D(15 segments, 640x360")
    assert view.src == view.url
    scheme, _, rest = view.url.partition("://")
    host_port, _, query = rest.partition("/index.html?")
    assert (scheme, host_port.split(":")[0]) == ("http", "127.0.0.1")
    assert "secret=" in query and f"ui={view.plotter._id_name}" in query
    assert "aspect-ratio: 640 / 360" in view.frame_style
    port = int(host_port.split(":")[1])
    assert listening_addresses(port) == {"127.0.0.1"}
    opener = urllib.request.build_opener(urllib.request.ProxyHandler({}))
    with opener.open(f"http://127.0.0.1:{port}/index.html", timeout=10) as resp:
        assert resp.status == 200 and b"<html" in resp.read(2000).lower()
    assert_no_opengl(view)


def test_view3d_is_a_plain_class_that_builds_the_view_itself(sk):
    assert View3D.__module__ == "humocap.view3d" and View3D.__qualname__ == "View3D"
    _, tf = pose(sk, 5)
    v = View3D(sk, tf, size=(320, 200), ground=False)
    try:
        assert isinstance(v, ipywidgets.DOMWidget) and isinstance(v, View3D)   # (anywidget subclasses it per view)
        assert v.size == (320, 200) and v.ground_actors == [] and v.plotter is v.scene.plotter
        np.testing.assert_array_equal(v.transforms, tf)
        assert_no_opengl(v)
    finally:
        v.close()


@pytest.mark.parametrize("seed", [None, 1, 2])
def test_actors_sit_where_forward_kinematics_puts_the_joints(sk, seed):
    positions, tf = pose(sk, seed, root_shift=(0.4, 0.0, -0.7))
    v = interactive_view(sk, tf)
    try:
        assert len(v.marker_actors) == len(sk)
        assert v.segment_joints == tuple(int(j) for j in np.flatnonzero(sk.segment_radii > 0))
        for j, actor in enumerate(v.marker_actors):            # joint spheres: centred on the joint
            b = np.reshape(actor.bounds, (3, 2))
            np.testing.assert_allclose(b.mean(axis=1), positions[j], atol=1e-9, err_msg=sk.joint_names[j])
        for j, actor in zip(v.segment_joints, v.segment_actors):
            pts = world_points(actor)
            # VTK's actor bounds: the mesh's box, its corners moved by the actor's matrix
            box = np.reshape(actor.GetMapper().GetInput().GetBounds(), (3, 2))
            corners = np.stack(np.meshgrid(*box, indexing="ij"), -1).reshape(-1, 3)
            corners = corners @ actor_matrix(actor)[:3, :3].T + actor_matrix(actor)[:3, 3]
            np.testing.assert_allclose(np.reshape(actor.bounds, (3, 2)),
                                       np.stack([corners.min(0), corners.max(0)], 1), atol=1e-9)
            # the capsule reaches its start and end, carried by the joint's frame
            start = tf[j, :3, :3] @ sk.segment_starts[j] + tf[j, :3, 3]
            end = tf[j, :3, :3] @ sk.segment_ends[j] + tf[j, :3, 3]
            axis = (end - start) / np.linalg.norm(end - start)
            along = pts @ axis
            np.testing.assert_allclose([along.min(), along.max()], [start @ axis, end @ axis], atol=1e-9)
            # a capsule: every point at the segment's radius from its core (the axis, shortened
            # by the radius at both ends, so that the rounded ends reach start and end)
            r = float(sk.segment_radii[j])
            shrink = min(r, np.linalg.norm(end - start) / 2)
            core0, core1 = start + shrink * axis, end - shrink * axis
            t = np.clip((pts - core0) @ axis / max(np.linalg.norm(core1 - core0), 1e-12), 0, 1)
            nearest = core0 + t[:, None] * (core1 - core0)
            np.testing.assert_allclose(np.linalg.norm(pts - nearest, axis=1), r, rtol=1e-9)
        # the colours are the posing scene's: side-tinted segments, darker joint spheres
        colors = side_colors(sk, (0.85, 0.55, 0.35))
        for j, actor in zip(v.segment_joints, v.segment_actors):
            np.testing.assert_allclose(actor.prop.color.float_rgb, colors[j], atol=0.5 / 255)
        np.testing.assert_allclose(v.marker_actors[sk.index("l_wrist")].prop.color.float_rgb,
                                   colors[sk.index("l_wrist")] * 0.55, atol=0.5 / 255)
        assert_no_opengl(v)
    finally:
        v.close()


def test_the_browser_gets_the_pose_and_the_posing_camera(sk):
    positions, tf = pose(sk, 3)
    cam = Camera.default(1280, 720).look_at([1.5, 1.3, 3.0], [0.0, 0.9, 0.0])
    v = interactive_view(sk, tf, camera=cam)
    try:
        entries = scene_entries(v)
        for j, actor in enumerate(v.marker_actors):
            sent = np.array(entries[reference_id(actor)]["properties"]["userMatrix"])
            np.testing.assert_allclose(sent.reshape(4, 4).T, tf[j], atol=1e-12)   # column-major
        (camera,) = [e for e in entries.values() if e["type"].endswith("Camera")]
        p = camera["properties"]
        np.testing.assert_allclose(p["position"], cam.position, atol=1e-9)
        look = np.subtract(p["focalPoint"], p["position"])
        np.testing.assert_allclose(look / np.linalg.norm(look), cam.rotation[2], atol=1e-9)
        np.testing.assert_allclose(np.linalg.norm(look), cam.depth(positions.mean(0)), atol=1e-9)
        np.testing.assert_allclose(p["viewUp"], -cam.rotation[1], atol=1e-9)
        assert p["viewAngle"] == pytest.approx(cam.fov_deg[1])          # vtk.js's default is 30
        assert v.size == (640, 360)                                      # the camera's aspect
        assert_no_opengl(v)
    finally:
        v.close()


def test_without_a_camera_it_looks_at_the_body_wherever_it_stands(sk):
    _, tf = pose(sk, None, root_shift=(2.0, 0.0, -1.5))
    v = interactive_view(sk, tf, size=(400, 300))
    try:
        cam = v.plotter.camera
        assert v.size == (400, 300)
        np.testing.assert_allclose(np.array(cam.focal_point)[[0, 2]], [2.0, -1.5], atol=0.05)
        assert np.array(cam.position)[2] > -1.5 + 1.0                   # in front of it (+Z)
        floor, grid = v.ground_actors
        for actor in (floor, grid):
            b = np.reshape(actor.bounds, (3, 2))
            assert abs(b[1]).max() < 0.01                                # the ground is y = 0
            assert b[0, 0] < 2.0 - 2 < 2.0 + 2 < b[0, 1] and b[2, 0] < -1.5 - 2 < -1.5 + 2 < b[2, 1]
        assert grid.prop.style == "Wireframe"
    finally:
        v.close()
    bare = interactive_view(sk, tf, ground=False, joint_markers=False)
    try:
        assert bare.ground_actors == [] and bare.marker_actors == [] and len(bare.segment_actors) == 15
    finally:
        bare.close()


def test_update_moves_the_actors_and_the_scene_from_any_thread(sk, view):
    positions, tf = pose(sk, 4)
    errors = []

    def from_a_callback_thread():
        try:
            view.update(tf)
        except BaseException as exc:  # noqa: BLE001
            errors.append(exc)

    t = threading.Thread(target=from_a_callback_thread, name="widget-callback")
    t.start()
    t.join(30)
    assert not t.is_alive() and errors == []
    np.testing.assert_array_equal(view.transforms, tf)
    for j, actor in enumerate(view.marker_actors):
        np.testing.assert_allclose(np.reshape(actor.bounds, (3, 2)).mean(1), positions[j], atol=1e-9)
    entries = scene_entries(view)
    for j, actor in zip(view.segment_joints, view.segment_actors):
        sent = np.array(entries[reference_id(actor)]["properties"]["userMatrix"]).reshape(4, 4).T
        np.testing.assert_allclose(sent, tf[j], atol=1e-12)
    view.update(pose(sk, None)[1])                                       # and from this thread
    # a stream of poses (a slider drag): queued without waiting, the latest wins
    stream = [pose(sk, 10 + k)[1] for k in range(20)]
    for tf_k in stream:
        view.update(tf_k, wait=False)
    view.update(stream[-1])
    np.testing.assert_array_equal(view.transforms, stream[-1])
    entries = scene_entries(view)
    for j, actor in enumerate(view.marker_actors):
        sent = np.array(entries[reference_id(actor)]["properties"]["userMatrix"]).reshape(4, 4).T
        np.testing.assert_allclose(sent, stream[-1][j], atol=1e-12)
    assert_no_opengl(view)
    with pytest.raises(HumocapError, match=r"transforms: expected finite joint transforms of shape \(16, 4, 4\)"):
        view.update(tf[:-1])


def test_arguments_are_checked(sk):
    tf = pose(sk, None)[1]
    bad_tf = tf.copy()
    bad_tf[3, 0, 3] = np.nan
    cases = [
        ({"skeleton": "humanoid"}, "skeleton: expected a Skeleton"),
        ({"transforms": tf[:, :3]}, r"transforms: expected finite joint transforms of shape \(16, 4, 4\)"),
        ({"transforms": bad_tf}, "transforms: expected finite"),
        ({"camera": "front"}, "camera: expected a Camera or None"),
        ({"backend": "server"}, r"backend: expected one of \('client',\)"),
        ({"size": (8, 8)}, "size: expected .* at least 16 pixels"),
        ({"size": "big"}, r"size: expected \(width, height\)"),
        ({"color": (1.0, 2.0, 0.0)}, r"color: expected RGB floats in \[0, 1\]"),
    ]
    for change, message in cases:
        args = {"skeleton": sk, "transforms": tf, **change}
        with pytest.raises(HumocapError, match=message):
            interactive_view(args.pop("skeleton"), args.pop("transforms"), **args)


def test_close_frees_the_scene_and_is_idempotent(sk):
    import importlib

    from vtkmodules.vtkCommonCore import vtkCommand

    serialize = importlib.import_module("trame_vtk.modules.vtk.serializers.serialize")
    v = interactive_view(sk, pose(sk, None)[1])
    plotter, actors = v.plotter, v.segment_actors + v.marker_actors + v.ground_actors
    state = v.scene_state()
    ids = {d["id"] for d in state["scene"]["dependencies"][0]["dependencies"]} | {state["scene"]["id"]}
    assert ids & set(serialize.DELETE_CALLBACKS) and all(a.HasObserver(vtkCommand.DeleteEvent) for a in actors)
    v.close()
    v.close()
    assert "closed" in repr(v)
    with pytest.raises(RuntimeError, match="closed"):
        v.update(pose(sk, 1)[1])
    with pytest.raises(RuntimeError, match="closed"):
        v.scene_state()
    assert plotter.render_window is None
    # trame-vtk forgets the scene, and no Python observer is left to run when its objects die
    # (on two threads at once those deadlock or crash: see the test below)
    assert not ids & set(serialize.DELETE_CALLBACKS)
    assert not any(a.HasObserver(vtkCommand.DeleteEvent) for a in actors)


_GC_STRESS = r"""
import faulthandler, gc, threading
import numpy as np
faulthandler.enable()
from humocap import Skeleton, forward_kinematics
from humocap.view3d import interactive_view
sk = Skeleton.humanoid()
_, tf = forward_kinematics(sk, sk.offsets[0], np.tile([1.0, 0, 0, 0], (len(sk), 1)))
live = interactive_view(sk, tf)
stop = False
def updates():
    while not stop:
        live.update(tf)
t = threading.Thread(target=updates)
t.start()
def view_in_a_cycle():
    v = interactive_view(sk, tf)
    actors = v.segment_actors
    try:
        raise ValueError("a failing cell keeps its locals in a reference cycle")
    finally:
        v.close()
kept = []
for i in range(12):
    try:
        view_in_a_cycle()
    except ValueError as exc:
        kept.append(exc)
    if len(kept) > 2:
        kept.clear()
        gc.collect()             # the closed views' VTK objects die here, on this thread
stop = True
t.join()
open_at_exit = interactive_view(sk, tf)    # never closed: freed at interpreter exit
print("done")
"""


def test_closed_views_die_safely_on_any_thread():
    """Closed views garbage-collected on the kernel's thread while the trame thread works.

    Before ``close`` removed trame-vtk's ``DeleteEvent`` observers this deadlocked or
    segfaulted in about one run in three (and an open view could hang the exit).
    """
    try:
        # 45-75 s on a loaded 2-core machine (less when it is quiet); a deadlock never ends
        out = subprocess.run([sys.executable, "-X", "faulthandler", "-c", _GC_STRESS], capture_output=True,
                             text=True, timeout=180, check=False)
    except subprocess.TimeoutExpired as exc:
        pytest.fail(f"deadlocked (no end within 180 s): {exc.stdout!r} {exc.stderr!r}")
    assert out.returncode == 0 and out.stdout.strip() == "done", (
        f"exit {out.returncode}: {out.stdout[-500:]} {out.stderr[-3000:]}")


# ----------------------------------------------------------------------------- a fresh kernel
_FRESH = r"""
import json, socket, sys
attempts = []
_connect, _getaddrinfo = socket.socket.connect, socket.getaddrinfo
LOCAL = ("127.0.0.1", "::1", "localhost")
def connect(self, address):
    if self.family in (socket.AF_INET, socket.AF_INET6) and address[0] not in LOCAL:
        attempts.append(f"connect {address}")
        raise OSError(f"blocked by the test: {address}")
    return _connect(self, address)
def getaddrinfo(host, *args, **kwargs):
    if host not in LOCAL and host is not None:
        attempts.append(f"resolve {host}")
        raise socket.gaierror(f"blocked by the test: {host}")
    return _getaddrinfo(host, *args, **kwargs)
socket.socket.connect, socket.getaddrinfo = connect, getaddrinfo

import numpy as np
from humocap import Skeleton, forward_kinematics
from humocap.camera import Camera
from humocap.render import HumanoidScene
from humocap.view3d import interactive_view

sk = Skeleton.humanoid()
_, tf = forward_kinematics(sk, sk.offsets[0], np.tile([1.0, 0, 0, 0], (len(sk), 1)))
view = interactive_view(sk, tf, camera=Camera.default(640, 360))
view.update(tf)
scene = view.scene_state()
try:
    HumanoidScene(sk, Camera.default(64, 48)).render_rgba()
    gl = "available"
except RuntimeError:
    gl = "unavailable"
wasm = sys.modules.get("trame_vtklocal.module.wasm")
print(json.dumps({"url": view.url, "gl_in_this_process": gl, "attempts": attempts,
                  "context": bool(view.plotter.render_window.GetInitialized()),
                  "actors": sum(d["type"].endswith("Actor") for d in scene["scene"]["dependencies"][0]["dependencies"]),
                  "wasm_downloads": len(wasm.WASM_DOWNLOADING) if wasm else 0}))
"""


def test_in_a_fresh_process_without_opengl_with_a_hostile_trame_configuration(tmp_path):
    """No EGL, ``--host 0.0.0.0`` everywhere trame looks, a socket guard: 127.0.0.1, no traffic."""
    env = {**os.environ,
           "__EGL_VENDOR_LIBRARY_FILENAMES": str(tmp_path / "no-such-vendor.json"),   # no EGL at all
           "TRAME_DEFAULT_HOST": "0.0.0.0", "TRAME_ARGS": "--host 0.0.0.0 --port 8123"}
    env.pop("DISPLAY", None)
    code = _FRESH + "sys.stdout.flush()\nsys.stdin.read()\n"          # keep serving until told
    proc = subprocess.Popen([sys.executable, "-c", code, "--host", "0.0.0.0", "--port", "8124"], env=env,
                            stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        line = proc.stdout.readline()
        if not line:
            proc.wait(10)
            pytest.fail(f"the process failed ({proc.returncode}): {proc.stderr.read()[-3000:]}")
        result = json.loads(line)
        port = int(result["url"].split("://127.0.0.1:")[1].split("/")[0])
        assert port not in (8123, 8124)
        assert listening_addresses(port) == {"127.0.0.1"}, "the trame server listens beyond 127.0.0.1"
    finally:
        proc.kill()
        proc.wait(10)
    assert result["attempts"] == [], "the 3D view tried to reach another machine"
    assert result["wasm_downloads"] == 0
    assert result["context"] is False
    assert result["actors"] == 15 + 16 + 2
    # With glvnd (Debian) the vendor override leaves no EGL at all: the posing scene cannot
    # render in that process, and the 3D view still builds, updates and exports its scene.
    assert result["gl_in_this_process"] == "unavailable", (
        "this machine rendered without an EGL vendor: the test could not take OpenGL away")
