"""The notebook's free 3D view of a pose: trame serves the scene, vtk.js renders it in the browser.

:func:`interactive_view` (or :class:`View3D` itself) makes an ipywidgets-compatible
(anywidget) widget showing the humanoid of :class:`humocap.render.HumanoidScene` in a
pose, over a ground grid, to orbit, pan and zoom.  The scene is a
:class:`humocap.render.ClientScene`: never rendered in the kernel (no OpenGL context),
only described to the browser by trame-vtk, over a trame server on 127.0.0.1.

Threads: one trame server per kernel, on an asyncio loop of its own (thread
``humocap-view3d``); every trame and VTK call of a view runs there (:class:`_TrameHost`).
Views may be updated from any thread.  Errors of background updates are logged on the
``humocap.view3d`` channel.

Dependencies: trame, trame-vtk, trame-pyvista and anywidget (``pip install
'humocap[notebook]'``); this is the only humocap module that imports them.  The few
places that reach into trame-vtk's or trame-server's internals are marked
``TRAME WORKAROUND`` with the versions they were checked against.
"""

from __future__ import annotations

import asyncio
import atexit
import concurrent.futures
import importlib
import json
import logging
import secrets
import threading
from collections.abc import Callable
from typing import Any

import numpy as np
import numpy.typing as npt

from .camera import Camera
from .errors import HumocapError
from .render import BODY_COLOR, ClientScene, check_colors, check_transforms  # first: EGL before any VTK window
from .skeleton import Skeleton

try:
    import anywidget
    import traitlets
    from trame.widgets import html as trame_html
    from trame.widgets import vtk as trame_vtk
    from trame.widgets import vuetify3 as trame_vuetify3
    from trame_pyvista import ui as trame_pyvista_ui
    from trame_pyvista.jupyter import build_url
    from trame_pyvista.jupyter import initialize as trame_initialize
    from trame_pyvista.widgets import get_server
    from trame_vtk.modules.vtk.serializers.registry import SERIALIZERS, register_instance_serializer
    from trame_vtk.modules.vtk.serializers.render_windows import camera_serializer
    from trame_vtk.modules.vtk.serializers.utils import reference_id
except ImportError as exc:  # pragma: no cover - depends on the environment
    raise ImportError(f"humocap.view3d needs anywidget and trame-pyvista ({exc.name} is missing): "
                      "pip install 'humocap[notebook]'") from exc

# the module, not the function of the same name that its package exports
trame_serialize = importlib.import_module("trame_vtk.modules.vtk.serializers.serialize")

__all__ = ["VIEW3D_BACKENDS", "VIEW3D_HOST", "View3D", "interactive_view"]

log = logging.getLogger(__name__)

#: Every 3D view is served by one trame server per process, on this host.
VIEW3D_HOST = "127.0.0.1"
VIEW3D_BACKENDS = ("client",)
_VIEW3D_SERVER = "humocap-view3d"
_VIEW3D_TIMEOUT = 30.0
_VIEW3D_WIDTH = 640


# ----------------------------------------------------------------------------- TRAME WORKAROUNDS
# Checked against trame 4.0.0, trame-vtk 2.11.17, trame-pyvista 0.3.6, trame-server 4.1.0
# and VTK 9.7.2 (trame-client 4.1.4, wslink 2.6.0).  Each reaches into internals of these
# packages: check them again when any of them changes (tests/test_view3d.py does).

def _camera_with_view_angle(parent: Any, instance: Any, obj_id: str, context: Any, depth: int) -> dict:
    """trame-vtk's camera serializer, plus the view angle (which it leaves out)."""
    out = camera_serializer(parent, instance, obj_id, context, depth)
    out["properties"]["viewAngle"] = instance.GetViewAngle()
    return out


def _patch_camera_serializer() -> None:
    """TRAME WORKAROUND (trame-vtk's serializer registry): send each camera's view angle.

    trame-vtk 2.11.17 serializes a camera's position, focal point, view-up and clipping
    range only, so vtk.js would use its default 30° whatever the camera.  Its serializer
    registry is global and is reset whenever a trame-vtk protocol starts (e.g. pyvista's
    own Jupyter server): this is called before every scene is built or sent.  Sending
    the angle is right for any VTK camera, so other trame views of the kernel only gain.
    """
    for name in ("vtkCamera", "vtkOpenGLCamera"):
        if SERIALIZERS.get(name) is not _camera_with_view_angle:
            register_instance_serializer(name, _camera_with_view_angle)


def _forget_serialized(plotter: Any, view: Any) -> None:
    """TRAME WORKAROUND (trame-vtk's object cache): forget a scene in trame-vtk, on the loop thread.

    trame-vtk puts a Python ``DeleteEvent`` observer on every VTK object it serializes.
    When such objects die on two threads at once -- this one and a garbage collection on
    the kernel's thread -- the observers deadlock or crash the interpreter (seen with
    VTK 9.7 / trame-vtk 2.11), so they are removed here, with the cache entries they
    would have removed, before any object of the scene can die.  trame-vtk also knows
    the render window by its id in the web application's object map, which holds a
    reference to it (and so to the whole scene): it is freed there too.
    """
    objects = _scene_objects(plotter)
    id_map = getattr(getattr(getattr(view, "_helper", None), "_vtk_core", None), "GetObjectIdMap", None)
    if id_map is not None and plotter.render_window is not None:
        id_map = id_map()
        objects.append((plotter.render_window, id_map.GetGlobalId(plotter.render_window)))  # an int
    for obj, obj_id in objects:
        obj.RemoveObservers("DeleteEvent")
        if obj_id in trame_serialize.DELETE_CALLBACKS:
            trame_serialize.remove(obj_id)
    if id_map is not None and plotter.render_window is not None:
        id_map.FreeObject(plotter.render_window)


def _scene_objects(plotter: Any) -> list[tuple[Any, str]]:
    """Every VTK object of the plotter that trame-vtk may have serialized, with its scene id."""
    out = []

    def add(obj: Any, obj_id: str | None = None) -> None:
        if obj is not None:
            out.append((obj, obj_id or reference_id(obj)))

    win = plotter.render_window
    if win is None:
        return out
    add(win)
    renderers = win.GetRenderers()
    for i in range(renderers.GetNumberOfItems()):
        ren = renderers.GetItemAsObject(i)
        add(ren)
        add(ren.GetActiveCamera())
        lights = ren.GetLights()
        for k in range(lights.GetNumberOfItems()):
            add(lights.GetItemAsObject(k))
        props = ren.GetViewProps()
        for k in range(props.GetNumberOfItems()):
            prop = props.GetItemAsObject(k)
            add(prop)
            for getter in ("GetProperty", "GetTexture"):
                if hasattr(prop, getter):
                    add(getattr(prop, getter)())
            mapper = prop.GetMapper() if hasattr(prop, "GetMapper") else None
            if mapper is not None:
                mapper_id = reference_id(mapper)
                add(mapper, mapper_id)
                add(mapper.GetInputDataObject(0, 0), f"{mapper_id}-dataset")
                add(mapper.GetLookupTable())
    return out


def _only_these_arguments(server: Any, fixed: list[str]) -> None:
    """TRAME WORKAROUND (trame-server's command line): parse ``args``, never ``sys.argv``.

    trame-server 4.1.0 reads its options (host, port, ...) with ``server.cli.parse_known_args()``
    from ``sys.argv`` (or ``TRAME_ARGS``, or ``--trame-args``), and a kernel's or pytest's
    arguments are not meant for it; given explicit arguments it parses those alone.
    """
    parser = server.cli
    parser.parse_known_args = (lambda args=None, namespace=None, _p=parser, _a=tuple(fixed):
                               type(_p).parse_known_args(_p, list(_a), namespace))


# ----------------------------------------------------------------------------- the server
class _TrameHost:
    """The trame server behind every 3D view: one per process, on a thread of its own.

    trame and wslink send their websocket messages on "the current thread's event loop".
    Called from the kernel's main thread or from a widget callback's thread (JupyterLab
    4.6 + ipykernel 7), that is not the server's loop, and the messages are lost or sent
    from the wrong loop.  So the server runs on a dedicated asyncio loop (thread
    ``humocap-view3d``) and every trame or VTK call of a 3D view runs there, through
    :meth:`call`.

    The server listens on :data:`VIEW3D_HOST` (127.0.0.1) on a free port, whatever
    ``sys.argv``, ``TRAME_ARGS`` or ``TRAME_DEFAULT_HOST`` say, and its websocket wants a
    random secret that only the views' URLs carry.  Only the trame modules the client
    view needs are loaded: not trame-vtklocal, whose set-up downloads VTK's WebAssembly
    build from the internet.
    """

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self.loop: Any = None
        self.thread: threading.Thread | None = None
        self.server: Any = None
        self.secret = ""
        self.views: dict[int, dict] = {}      # the scenes of the views not closed yet, by id

    def start(self) -> _TrameHost:
        """Start the server once (later calls return at once); raise ``RuntimeError`` if it fails."""
        with self._lock:
            if self.server is not None and self.server.running:
                return self
            if self.loop is None:
                self.loop = asyncio.new_event_loop()
                self.thread = threading.Thread(target=self.loop.run_forever, name="humocap-view3d", daemon=True)
                self.thread.start()
                atexit.register(self.shutdown)
            secret = secrets.token_hex(24)   # never starts with "-" (argparse would take it for an option)
            server = get_server(_VIEW3D_SERVER, client_type="vue3")
            _only_these_arguments(server, ["--host", VIEW3D_HOST, "--port", "0", f"--authKey={secret}"])

            async def launch() -> None:
                for module in (trame_html, trame_vtk, trame_vuetify3):
                    module.initialize(server)
                server.start(exec_mode="task", host=VIEW3D_HOST, port=0, open_browser=False,
                             show_connection_info=False, disable_logging=True, timeout=0,
                             backend="aiohttp", thread=True)
                await server.ready

            try:
                asyncio.run_coroutine_threadsafe(launch(), self.loop).result(_VIEW3D_TIMEOUT)
            except Exception as exc:
                raise RuntimeError(f"interactive_view: the trame server did not start ({exc!r})") from exc
            host = getattr(server.server_options, "host", None)
            if host != VIEW3D_HOST:  # pragma: no cover - guarded by the fixed arguments above
                asyncio.run_coroutine_threadsafe(server.stop(), self.loop).result(_VIEW3D_TIMEOUT)
                raise RuntimeError(f"interactive_view: the trame server bound to {host!r}, not {VIEW3D_HOST}")
            self.server, self.secret = server, secret
            return self

    @property
    def port(self) -> int:
        """The server's TCP port (on :data:`VIEW3D_HOST`)."""
        return int(self.server.port)

    def call(self, fn: Callable[[], Any], timeout: float = _VIEW3D_TIMEOUT) -> Any:
        """Run ``fn()`` on the server's loop thread and return its result (re-raising its error)."""
        if threading.current_thread() is self.thread:
            return fn()
        future: concurrent.futures.Future = concurrent.futures.Future()

        def run() -> None:
            if future.set_running_or_notify_cancel():
                try:
                    future.set_result(fn())
                except BaseException as exc:  # noqa: BLE001 - handed to the caller
                    future.set_exception(exc)

        self.loop.call_soon_threadsafe(run)
        try:
            return future.result(timeout)
        except concurrent.futures.TimeoutError:
            future.cancel()
            raise RuntimeError(f"interactive_view: the trame thread did not answer within {timeout:g} s") from None

    def post(self, fn: Callable[[], Any]) -> None:
        """Run ``fn()`` on the server's loop thread soon, without waiting (its errors are logged)."""
        def run() -> None:
            try:
                fn()
            except Exception:
                log.exception("interactive_view: a background update failed")

        if threading.current_thread() is self.thread:
            run()
        else:
            self.loop.call_soon_threadsafe(run)

    def shutdown(self) -> None:
        """Free every open view's scene on the loop thread and stop the loop (at interpreter exit)."""
        if self.loop is None or not self.loop.is_running():
            return
        try:
            self.call(lambda: [_release_scene(state) for state in list(self.views.values())], timeout=10.0)
        except Exception:  # pragma: no cover - best effort at exit
            log.exception("interactive_view: freeing the 3D views at exit failed")
        self.loop.call_soon_threadsafe(self.loop.stop)


_TRAME = _TrameHost()


def _release_scene(state: dict) -> None:
    """On the loop thread: forget a view's scene in trame and close its plotter (idempotent)."""
    if state.get("released"):
        return
    state["released"] = True
    _TRAME.views.pop(id(state), None)
    scene, view, server = state["scene"], state["view"], state["server"]
    name = scene.plotter._id_name
    _forget_serialized(scene.plotter, view)
    view.release_resources()
    viewer = state["viewer"]
    # the viewer stays referenced by the server's callbacks (its toolbar's): drop what it holds
    viewer.plotter, viewer.layout, viewer.menu = None, None, None
    viewer.views.clear()
    trame_pyvista_ui._VIEWERS.pop(name, None)
    with server.state:                  # the scene description the server keeps for new clients
        for key in (f"scene_view_{name}", f"trame__template_{name}"):
            if server.state.has(key):
                server.state[key] = None
    scene.close()


# ----------------------------------------------------------------------------- the widget
# The widget's front end: an iframe on the trame app (anywidget runs this module in the page).
_VIEW3D_ESM = """
function render({ model, el }) {
  const frame = document.createElement('iframe');
  frame.className = 'humocap-view3d';
  frame.title = '3D view of the pose';
  frame.setAttribute('scrolling', 'no');
  let shown = null;
  const update = () => {
    frame.style.cssText = model.get('frame_style');
    const src = model.get('src');
    if (src !== shown) { shown = src; frame.src = src; }
  };
  update();
  model.on('change', update);
  el.appendChild(frame);
  return () => model.off('change', update);
}
export default { render };
"""


def _view3d_size(size: tuple[int, int] | None, camera: Camera | None) -> tuple[int, int]:
    if size is None:
        if camera is None:
            return _VIEW3D_WIDTH, _VIEW3D_WIDTH * 3 // 4
        return _VIEW3D_WIDTH, max(1, round(_VIEW3D_WIDTH * camera.height / camera.width))
    try:
        w, h = (int(v) for v in size)
    except (TypeError, ValueError):
        raise HumocapError(f"size: expected (width, height) in pixels, got {size!r}") from None
    if w < 16 or h < 16:
        raise HumocapError(f"size: expected (width, height) of at least 16 pixels, got {size!r}")
    return w, h


def _view3d_camera(camera: Camera | None, skeleton: Skeleton, tf: np.ndarray,
                   size: tuple[int, int]) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """VTK camera ``(position, focal point, view up, vertical view angle)`` for the 3D view.

    Through ``camera`` if given (its centre, optical axis and image-up; its vertical
    field of view), else :meth:`Camera.default`'s view following the root over the
    ground.  The focal point -- the centre the user orbits around -- is on the optical
    axis at the depth of the joints' centroid (3 m ahead if that is behind the camera).
    """
    joints = tf[:, :3, 3]
    if camera is None:
        shift = np.array([joints[0, 0], 0.0, joints[0, 2]])
        cam = Camera.default(*size, subject_height=skeleton.height)
        camera = cam.look_at(cam.position + shift, np.array([0.0, skeleton.height / 2, 0.0]) + shift)
    axis = camera.rotation[2]
    depth = float(camera.depth(joints.mean(axis=0)))
    if not depth > 0.1:
        depth = 3.0
    position = camera.position
    angle = float(np.degrees(2 * np.arctan(camera.height / (2 * camera.focal))))
    return position, position + depth * axis, -camera.rotation[1], angle


class View3D(anywidget.AnyWidget):
    """A free 3D view of a pose in the notebook: vtk.js in the browser, served by trame.

    Made by :func:`interactive_view` (the same parameters; see there for the details);
    display it (last expression of a cell, or ``IPython.display.display``) or put it in
    an ipywidgets layout.  Drag to orbit (left button), pan (shift + left or middle),
    zoom (wheel or right button); the ⋮ button opens pyvista's toolbar (reset camera,
    axis views, export as HTML).

    Attributes
    ----------
    skeleton : Skeleton
    scene : humocap.render.ClientScene
        What is shown (never rendered in the kernel: vtk.js renders it in the browser).
    plotter : pyvista.Plotter
        The scene's plotter.
    segment_joints : tuple of int
        The joint of each segment actor.
    segment_actors, marker_actors : list of pyvista.Actor
        One capsule per drawn segment, one sphere per joint; their user matrices
        are the joints' world transforms.
    ground_actors : list of pyvista.Actor
        The floor and its grid lines (empty with ``ground=False``).
    url : str
        The trame page the widget's iframe shows (on 127.0.0.1; with the secret).
    size : (int, int)
        Width and height of the view, CSS pixels.
    transforms : ndarray, shape (J, 4, 4)
        The pose shown.
    """

    _esm = _VIEW3D_ESM
    src = traitlets.Unicode("").tag(sync=True)
    frame_style = traitlets.Unicode("").tag(sync=True)

    def __init__(self, skeleton: Skeleton, transforms: npt.ArrayLike, *, camera: Camera | None = None,
                 color: npt.ArrayLike = BODY_COLOR, backend: str = "client",
                 size: tuple[int, int] | None = None, joint_markers: bool = True, ground: bool = True):
        self._released = True                     # until there is a scene to free
        if not isinstance(skeleton, Skeleton):
            raise HumocapError(f"skeleton: expected a Skeleton, got {type(skeleton).__name__}")
        tf = check_transforms(transforms, len(skeleton)).copy()
        if camera is not None and not isinstance(camera, Camera):
            raise HumocapError(f"camera: expected a Camera or None, got {type(camera).__name__}")
        if backend not in VIEW3D_BACKENDS:
            raise HumocapError(f"backend: expected one of {VIEW3D_BACKENDS}, got {backend!r}")
        colors = check_colors(color, skeleton, "color")
        view_size = _view3d_size(size, camera)
        view = _view3d_camera(camera, skeleton, tf, view_size)
        host = _TRAME.start()

        def build() -> dict:
            scene = ClientScene(skeleton, tf, size=view_size, color=colors, joint_markers=joint_markers,
                                ground=ground, view=view)
            _patch_camera_serializer()
            viewer = trame_initialize(host.server, scene.plotter, mode="client", default_server_rendering=False,
                                      collapse_menu=True)
            (trame_view,) = viewer.views
            url = build_url(host.server, ui=scene.plotter._id_name, host=VIEW3D_HOST) + f"&secret={host.secret}"
            state = {"scene": scene, "server": host.server, "viewer": viewer, "view": trame_view, "url": url}
            host.views[id(state)] = state
            return state

        state = host.call(build)
        w, h = view_size
        style = (f"width: 100%; max-width: {w}px; height: auto; aspect-ratio: {w} / {h}; "
                 "box-sizing: border-box; display: block; border: 1px solid rgb(221, 221, 221);")
        try:
            super().__init__(src=state["url"], frame_style=style)
        except BaseException:
            host.call(lambda: _release_scene(state))
            raise
        self._state = state
        self._released = False
        self._lock = threading.Lock()
        self._pending: np.ndarray | None = None     # the latest pose not shown yet
        self._scheduled = False                     # a job to show it is queued
        self.url: str = state["url"]
        self.size = view_size
        self.skeleton = skeleton
        self.scene: ClientScene = state["scene"]
        self.plotter = self.scene.plotter
        self.segment_joints: tuple[int, ...] = self.scene.segment_joints
        self.segment_actors: list = self.scene.segment_actors
        self.marker_actors: list = self.scene.marker_actors
        self.ground_actors: list = self.scene.ground_actors

    @property
    def transforms(self) -> np.ndarray:
        return self.scene.transforms

    def update(self, transforms: npt.ArrayLike, *, wait: bool = True, timeout: float = _VIEW3D_TIMEOUT) -> None:
        """Show another pose: move the actors and push the change to the browser.

        Only the actors' matrices change (a small delta goes over the websocket);
        the meshes stay, and so does the camera the user has orbited to.  Safe to
        call from any thread (e.g. a widget callback).

        Parameters
        ----------
        transforms : array_like, shape (J, 4, 4)
            World transforms of the joints, as for :func:`interactive_view`.
        wait : bool
            True: return once the change is queued on the websocket (raising what
            went wrong).  False: return at once; updates that pile up while one is
            being sent are coalesced (the latest wins), for a stream of poses such
            as a slider drag.  Errors are then logged (``humocap.view3d``).
        timeout : float
            Seconds to wait for the server thread (``wait=True``).
        """
        if self._released:
            raise RuntimeError("View3D: the view is closed")
        tf = check_transforms(transforms, len(self.skeleton)).copy()
        with self._lock:
            self._pending = tf
            if self._scheduled and not wait:
                return                      # the job already queued will show it
            self._scheduled = True

        def apply() -> None:
            with self._lock:
                latest, self._pending, self._scheduled = self._pending, None, False
            if latest is None:              # a coalesced job already showed it
                return
            if self._state.get("released"):
                raise RuntimeError("View3D: the view is closed")
            self.scene.set_pose(latest)
            _patch_camera_serializer()
            with self._state["server"].state:
                self._state["view"].update()

        if wait:
            _TRAME.call(apply, timeout)
        else:
            _TRAME.post(apply)

    def scene_state(self) -> dict:
        """The scene as the browser gets it: trame-vtk's vtk.js scene description.

        A dict with ``"scene"`` (render window → renderer → camera, lights and
        actors, each actor with its ``userMatrix``, column-major) and ``"hashes"``
        (the mesh arrays, by hash).  For checks and debugging; nothing is rendered.
        """
        if self._released:
            raise RuntimeError("View3D: the view is closed")

        def export() -> bytes:
            if self._state.get("released"):
                raise RuntimeError("View3D: the view is closed")
            _patch_camera_serializer()
            return self._state["view"].export(format="json")

        return json.loads(_TRAME.call(export))

    def close(self) -> None:
        """Free the scene on the server and close the widget (idempotent)."""
        try:
            if not getattr(self, "_released", True):
                self._released = True
                state = self._state
                _TRAME.call(lambda: _release_scene(state))
        finally:
            super().close()

    def __repr__(self) -> str:
        state = "closed" if self._released else self.url.split("?", 1)[0]
        return f"View3D({len(self.segment_actors)} segments, {self.size[0]}x{self.size[1]}, {state})"


def interactive_view(skeleton: Skeleton, transforms: npt.ArrayLike, *, camera: Camera | None = None,
                     color: npt.ArrayLike = BODY_COLOR, backend: str = "client",
                     size: tuple[int, int] | None = None, joint_markers: bool = True,
                     ground: bool = True) -> View3D:
    """A free 3D view of a pose, for the notebook: orbit, pan and zoom in the browser.

    The humanoid of :class:`~humocap.render.HumanoidScene` (one capsule per segment, one
    sphere per joint, the same colours and lighting) in the pose ``transforms``, over a
    ground grid at y = 0, first seen through ``camera`` (the posing view) and then from
    wherever the user drags it.  Rendered by vtk.js (WebGL) in the browser; the kernel
    only sends the scene (trame, PyVista's Jupyter backend, in ``client`` mode).

    Parameters
    ----------
    skeleton : Skeleton
    transforms : array_like, shape (J, 4, 4)
        World transforms of the joints (:func:`humocap.forward_kinematics`; metres, +Y up).
    camera : Camera, optional
        The initial view: its centre, optical axis, image-up and vertical field of view
        (the principal point is taken as the image centre).  Default: the view of
        :meth:`Camera.default`, following the root over the ground.  The user orbits
        around the point of the optical axis at the depth of the body.
    color : array_like, shape (3,) or (J, 3)
        RGB floats in [0, 1], as for :class:`~humocap.render.HumanoidScene` (one colour is
        tinted blue on the left and red on the right); the joint spheres are a darker shade.
    backend : {"client"}
        ``"client"``: vtk.js in the browser, no rendering (and no OpenGL) in the kernel.
    size : (int, int), optional
        Width and height of the view in CSS pixels (it shrinks to fit the notebook
        column); default 640 wide with the camera's aspect ratio (4:3 without one).
    joint_markers : bool
        Draw the joint spheres.
    ground : bool
        Draw the floor and its grid (0.5 m squares).

    Returns
    -------
    View3D
        An ipywidgets (anywidget) widget: display it or put it in a layout.  It shows
        the pose it was given: call its ``update(transforms)`` to show another one (the
        camera stays where the user left it), or make a new view.  ``close()`` frees it.

    Raises
    ------
    humocap.errors.HumocapError
        For a bad argument (naming it).
    RuntimeError
        If the trame server does not start.

    Notes
    -----
    The first call starts one trame server for the whole kernel, on 127.0.0.1 on a free
    port, on a thread of its own; every view is served by it and every trame and VTK
    call of a view runs on that thread (see :class:`_TrameHost`).  The scene's plotter
    is a new ``pyvista.Plotter``, separate from any :class:`~humocap.render.HumanoidScene`
    (whose OpenGL context stays on its render thread), and is never rendered in the
    kernel.  The widget's iframe loads ``http://127.0.0.1:PORT``, so the browser must run
    on the kernel's machine (a remote Jupyter would need ``jupyter-server-proxy`` and
    ``pyvista.global_theme.trame.server_proxy_enabled = True``, which the URL honours but
    which is not tested here).  Nothing is downloaded: the page and vtk.js come from the
    installed trame packages.

    Examples
    --------
    >>> sk = Skeleton.humanoid()                                         # doctest: +SKIP
    >>> _, tf = forward_kinematics(sk, sk.offsets[0], rest_quats)         # doctest: +SKIP
    >>> view = interactive_view(sk, tf, camera=Camera.default(1280, 720))  # doctest: +SKIP
    >>> view                                 # in a notebook cell: the 3D view  # doctest: +SKIP
    >>> view.update(new_tf)                  # move to another pose           # doctest: +SKIP
    """
    return View3D(skeleton, transforms, camera=camera, color=color, backend=backend, size=size,
                  joint_markers=joint_markers, ground=ground)
