"""The humanoid as a PyVista scene: meshes, colours, off-screen renders over video frames.

The posing loop (DESIGN.md §5) is: move the segment actors → render off-screen with a
transparent background → alpha-composite on the video frame.  This module gives the 3D
part of it:

* :class:`HumanoidScene` — one capsule mesh per drawn segment and a small sphere per
  joint, built once; :meth:`~HumanoidScene.set_pose` only rewrites the actors' 4×4
  matrices; :meth:`~HumanoidScene.render_rgba` returns an RGBA image whose alpha is 0
  away from the body; :meth:`~HumanoidScene.render_over` renders straight onto a frame,
  reading back only the model's box on the screen (the posing view's hot path).
* :class:`ClientScene` — the same humanoid (and a ground grid) in a plotter that is never
  rendered here, for a client that renders it itself (:mod:`humocap.view3d`: vtk.js).
* :func:`check_transforms`, :func:`check_colors` and :data:`BODY_COLOR`, shared by both.

Where the rest went: the 2D image operations (:func:`~humocap.overlay.composite`,
:func:`~humocap.overlay.draw_skeleton`, :func:`~humocap.overlay.encode_jpeg`,
:func:`~humocap.overlay.side_colors`, ...) are in :mod:`humocap.overlay`, the render thread
:class:`RenderWorker` in :mod:`humocap._worker`, and the notebook's 3D view
(``interactive_view``, ``View3D``) in :mod:`humocap.view3d`.  Their old names here keep
working for one release (``interactive_view`` and ``View3D`` load :mod:`humocap.view3d`,
and so trame and anywidget, when first used).

Conventions:

* The camera is a :class:`humocap.camera.Camera` (OpenCV axes, pixel centres at
  integer coordinates); the scene maps it onto VTK's camera exactly, so a rendered
  joint lands where :meth:`Camera.project` puts it (to a fraction of a pixel).
* Images are ``uint8``, rows top to bottom, as in :mod:`humocap.overlay`: RGB
  ``(H, W, 3)`` frames (BGR where a method takes ``bgr=True``), RGBA ``(H, W, 4)``
  renders with *straight* (not premultiplied) alpha.
* Colours are RGB floats in ``[0, 1]``.
* **Threads**: an OpenGL context belongs to the thread that created it, and VTK
  rendering from any other thread silently returns the previous image (JupyterLab 4
  with ipykernel 7 runs widget callbacks on other threads).  A scene therefore refuses
  calls from a thread other than the one that built it; in a notebook build it inside a
  :class:`humocap._worker.RenderWorker` and talk to it through its ``run`` and ``submit``.
* Linux without a display renders through EGL: importing this module sets
  ``VTK_DEFAULT_OPENGL_WINDOW=vtkEGLRenderWindow`` unless it is already set (VTK reads
  it whenever it creates a render window).  Debian/Ubuntu need ``libegl1`` and
  ``libgl1-mesa-dri`` (Mesa's llvmpipe renders on the CPU).

This is the only humocap module that imports PyVista/VTK (``pip install 'humocap[render]'``).
"""

from __future__ import annotations

import os
import sys
import threading
from collections.abc import Iterable
from typing import Any

import numpy as np
import numpy.typing as npt

from ._validation import check_array, check_frame
from ._worker import RenderWorker  # noqa: F401 - its old home (one release)
from .camera import Camera
from .errors import HumocapError
from .overlay import (  # noqa: F401 - composite ... resize: their old home (one release)
    SKELETON_COLOR,
    check_opacity,
    composite,
    draw_skeleton,
    encode_jpeg,
    resize,
    side_colors,
)
from .skeleton import Skeleton, forward_kinematics

if sys.platform.startswith("linux") and not os.environ.get("DISPLAY"):
    os.environ.setdefault("VTK_DEFAULT_OPENGL_WINDOW", "vtkEGLRenderWindow")

try:
    import pyvista as pv
    from vtkmodules.util.numpy_support import numpy_to_vtk, vtk_to_numpy
    from vtkmodules.vtkCommonCore import vtkUnsignedCharArray
    from vtkmodules.vtkCommonMath import vtkMatrix4x4
except ImportError as exc:  # pragma: no cover - depends on the environment
    raise ImportError(f"humocap.render needs PyVista ({exc.name} is missing): "
                      "pip install 'humocap[render]'") from exc

__all__ = ["ANTI_ALIASING", "BODY_COLOR", "ClientScene", "HumanoidScene", "check_colors", "check_transforms"]

ANTI_ALIASING = (None, "fxaa", "msaa")
_MSAA_SAMPLES = 8
#: The humanoid's default colour, RGB floats (tinted blue on the left, red on the right).
BODY_COLOR = (0.85, 0.55, 0.35)
_MARKER_SHADE = 0.55   # default joint sphere colour: the segment colour, darker
_KEEP: Any = type("_Keep", (), {"__repr__": lambda self: "<unchanged>"})()


# ----------------------------------------------------------------------------- colours
def check_colors(color: npt.ArrayLike, skeleton: Skeleton, name: str = "color") -> np.ndarray:
    """Colours of the joints' meshes, ``(J, 3)``: one RGB colour ``(3,)`` tinted left and
    right (:func:`~humocap.overlay.side_colors`), or one per joint ``(J, 3)`` used as given.
    RGB floats in [0, 1]; anything else raises :class:`HumocapError` naming ``name``."""
    c = check_array(color, name, 3)
    if c.shape not in ((3,), (len(skeleton), 3)):
        raise HumocapError(f"{name}: expected one RGB colour (3,) or one per joint "
                           f"({len(skeleton)}, 3), got shape {c.shape}")
    if c.min() < 0 or c.max() > 1:
        raise HumocapError(f"{name}: expected RGB floats in [0, 1], got values up to {c.max():g}")
    return side_colors(skeleton, c) if c.shape == (3,) else c


def _check_texture(texture: npt.ArrayLike | None) -> np.ndarray | None:
    if texture is None:
        return None
    t = np.asarray(texture)
    if t.dtype != np.uint8 or t.ndim != 3 or t.shape[2] != 3 or min(t.shape[:2]) < 1:
        raise HumocapError(f"texture: expected an RGB uint8 image (h, w, 3), got {t.dtype} {t.shape}")
    return t


# ----------------------------------------------------------------------------- meshes
def _capsule(start: np.ndarray, end: np.ndarray, radius: float, around: int = 24,
             cap_rings: int = 6) -> pv.PolyData:
    """A capsule whose rounded ends reach ``start`` and ``end``, with normals and UVs.

    The core segment is shortened by ``min(radius, length / 2)`` at each end (as
    :attr:`Skeleton.height` measures it).  Texture coordinates: u around the axis,
    v along it (0 at ``start``, 1 at ``end``), so one image wraps every segment.
    """
    axis = end - start
    length = float(np.linalg.norm(axis))
    w = axis / length if length > 1e-12 else np.array([0.0, 1.0, 0.0])
    helper = np.array([1.0, 0.0, 0.0]) if abs(w[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    u = np.cross(w, helper)
    u /= np.linalg.norm(u)
    v = np.cross(w, u)
    shrink = min(radius, length / 2)
    core0, core1 = start + w * shrink, end - w * shrink
    # rings from the start pole to the end pole: polar angle 0..pi over the two caps
    polar = np.concatenate([np.linspace(0, np.pi / 2, cap_rings + 1),
                            np.linspace(np.pi / 2, np.pi, cap_rings + 1)])
    centre = np.where((np.arange(polar.size) <= cap_rings)[:, None], core0, core1)
    theta = np.linspace(0, 2 * np.pi, around + 1)      # seam duplicated for the texture
    radial = np.cos(theta)[:, None] * u + np.sin(theta)[:, None] * v      # (A+1, 3)
    normals = (-np.cos(polar)[:, None, None] * w
               + np.sin(polar)[:, None, None] * radial[None])          # (R, A+1, 3)
    points = centre[:, None, :] + radius * normals
    # v coordinate: arc length along the profile, normalised
    profile = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(points[:, 0], axis=0), axis=1))])
    tcoords = np.stack(np.broadcast_arrays(theta[None, :] / (2 * np.pi),
                                           profile[:, None] / max(profile[-1], 1e-12)), axis=-1)
    rings, cols = points.shape[:2]
    idx = np.arange(rings * cols).reshape(rings, cols)
    a, b, c, d = idx[:-1, :-1], idx[:-1, 1:], idx[1:, 1:], idx[1:, :-1]
    # counter-clockwise seen from outside: normals and winding agree
    tris = np.concatenate([np.stack([a, b, c], -1).reshape(-1, 3), np.stack([a, c, d], -1).reshape(-1, 3)])
    mesh = pv.PolyData(points.reshape(-1, 3), np.hstack([np.full((len(tris), 1), 3), tris]).ravel())
    mesh.GetPointData().SetNormals(numpy_to_vtk(normals.reshape(-1, 3), deep=True))
    mesh.active_texture_coordinates = tcoords.reshape(-1, 2)
    return mesh


def _marker_radii(skeleton: Skeleton) -> np.ndarray:
    """Ball-joint radius per joint: a little wider than the segment it moves."""
    fallback = 0.02 * skeleton.height
    r = np.where(skeleton.segment_radii > 0, 1.15 * skeleton.segment_radii, fallback)
    return np.minimum(r, 0.045 * skeleton.height)


def check_transforms(transforms: npt.ArrayLike, n: int) -> np.ndarray:
    """Joint world transforms as finite float64 ``(n, 4, 4)`` (:func:`humocap.forward_kinematics`'s)."""
    tf = np.asarray(transforms, dtype=np.float64)
    if tf.shape != (n, 4, 4) or not np.all(np.isfinite(tf)):
        raise HumocapError(f"transforms: expected finite joint transforms of shape ({n}, 4, 4), got {tf.shape}")
    return tf


#: The body's surface, in the posing render and in the 3D view alike.
_SHADING = {"interpolation": "gouraud", "specular": 0.15, "specular_power": 20.0}


def _body_meshes(skeleton: Skeleton) -> tuple[tuple[int, ...], list[pv.PolyData], list[pv.PolyData]]:
    """The joints with a drawn segment, their capsules (in the joint's frame) and one
    sphere per joint centre: the humanoid of :class:`HumanoidScene` and :class:`ClientScene`."""
    joints = tuple(int(j) for j in np.flatnonzero(skeleton.segment_radii > 0))
    capsules = [_capsule(skeleton.segment_starts[j], skeleton.segment_ends[j], float(skeleton.segment_radii[j]))
                for j in joints]
    spheres = [pv.Sphere(radius=float(r), theta_resolution=16, phi_resolution=10) for r in _marker_radii(skeleton)]
    return joints, capsules, spheres


# ----------------------------------------------------------------------------- scene
class HumanoidScene:
    """An off-screen PyVista scene of a skeleton's segments, posed by 4×4 matrices.

    Parameters
    ----------
    skeleton : Skeleton
        Drawn as one capsule per joint with ``segment_radii > 0`` (in the joint's frame)
        and one sphere per joint centre.
    camera : Camera
        The view; the render window takes its size.
    color : array_like, shape (3,) or (J, 3)
        RGB floats in [0, 1]: one colour (tinted blue on the left and red on the right,
        see :func:`~humocap.overlay.side_colors`) or one per joint (used as given).
    opacity : float
        0..1, applied uniformly to the rendered image's alpha (overlapping segments do
        not show through one another).
    texture : ndarray, shape (h, w, 3), uint8, optional
        An RGB image wrapped around every segment (u around the axis, v along it),
        multiplied by the segment's colour (pass ``color=np.ones((J, 3))`` to see it
        unchanged: a single white would still be tinted left and right).
    joint_markers : bool or iterable of int or str
        Draw the joint spheres: all, none, or only the given joints (indices or names).
    anti_aliasing : {None, "fxaa", "msaa"}
        None is fastest (interactive posing); ``"fxaa"`` about doubles the cost on a
        software renderer, ``"msaa"`` (8 samples) about triples it (for exports).

    Attributes
    ----------
    plotter : pyvista.Plotter
        The off-screen plotter (for extra actors; mind the thread rule below).
    segment_joints : tuple of int
        The joint of each segment actor.
    segment_actors, marker_actors : list of pyvista.Actor
        One actor per drawn segment, and one joint sphere per joint.
    gl_renderer : str
        The OpenGL renderer, e.g. ``"llvmpipe (LLVM 15.0.6, 256 bits)"`` (Mesa, on the CPU).

    Raises
    ------
    RuntimeError
        If no OpenGL context can be created (the message says what to install).

    Notes
    -----
    Every method must be called on the thread that created the scene (see the module
    documentation); others raise ``RuntimeError``.  Use a render thread when
    callbacks arrive on other threads (:class:`humocap._worker.RenderWorker`).  The scene
    starts in the rest pose.

    Examples
    --------
    >>> sk = Skeleton.humanoid()                                  # doctest: +SKIP
    >>> scene = HumanoidScene(sk, Camera.default(640, 480))       # doctest: +SKIP
    >>> _, tf = forward_kinematics(sk, sk.offsets[0], rest_quats)  # doctest: +SKIP
    >>> scene.set_pose(tf)                                        # doctest: +SKIP
    >>> rgb = composite(frame, scene.render_rgba())               # doctest: +SKIP
    """

    def __init__(self, skeleton: Skeleton, camera: Camera, *,
                 color: npt.ArrayLike = BODY_COLOR, opacity: float = 1.0,
                 texture: npt.ArrayLike | None = None, joint_markers: bool | Iterable[int | str] = True,
                 anti_aliasing: str | None = None):
        if not isinstance(skeleton, Skeleton):
            raise HumocapError(f"skeleton: expected a Skeleton, got {type(skeleton).__name__}")
        if anti_aliasing not in ANTI_ALIASING:
            raise HumocapError(f"anti_aliasing: expected one of {ANTI_ALIASING}, got {anti_aliasing!r}")
        self._thread = threading.get_ident()
        self._closed = False
        self.skeleton = skeleton
        self.anti_aliasing = anti_aliasing
        theme = pv.themes.DocumentTheme()
        theme.anti_aliasing = None
        theme.multi_samples = 0
        self.plotter = pv.Plotter(off_screen=True, window_size=list(camera.size), theme=theme,
                                  lighting="light kit")
        win = self.plotter.render_window
        win.SetAlphaBitPlanes(1)
        if anti_aliasing == "msaa":
            win.SetMultiSamples(_MSAA_SAMPLES)
        win.Initialize()          # without a GL context, VTK's first Render() would crash
        if not win.GetInitialized():
            self.plotter.close()
            raise RuntimeError(
                f"HumanoidScene: no off-screen OpenGL ({win.GetClassName()} could not create a "
                "context). On Linux without a display humocap renders through EGL: install "
                "libegl1 and libgl1-mesa-dri (Debian/Ubuntu; scripts/setup.sh does it) and keep "
                "VTK_DEFAULT_OPENGL_WINDOW=vtkEGLRenderWindow (humocap.render sets it by default)")
        self.gl_renderer = next((line.split(":", 1)[1].strip() for line in win.ReportCapabilities().splitlines()
                                 if line.startswith("OpenGL renderer string")), "unknown")
        self._renderer = self.plotter.renderer
        self._renderer.SetBackground(0.0, 0.0, 0.0)
        self._renderer.SetBackgroundAlpha(0.0)
        self._renderer.SetUseFXAA(anti_aliasing == "fxaa")
        self._pixels = vtkUnsignedCharArray()
        self._matrices = [vtkMatrix4x4() for _ in range(len(skeleton))]
        self.segment_joints, capsules, spheres = _body_meshes(skeleton)
        self.segment_actors = [self._add(mesh, j) for j, mesh in zip(self.segment_joints, capsules)]
        self.marker_actors = [self._add(mesh, j) for j, mesh in enumerate(spheres)]
        self._texture = None
        self._marker_colors = None     # None: follow the segment colours
        self.opacity = 1.0
        self.set_appearance(color=color, opacity=opacity, texture=texture, joint_markers=joint_markers)
        self.set_camera(camera)
        rest = np.tile([1.0, 0.0, 0.0, 0.0], (len(skeleton), 1))
        self.set_pose(forward_kinematics(skeleton, skeleton.offsets[0], rest)[1])

    def _add(self, mesh: pv.PolyData, joint: int) -> pv.Actor:
        actor = self.plotter.add_mesh(mesh, scalars=None, show_scalar_bar=False, reset_camera=False,
                                      render=False, **_SHADING)
        actor.SetUserMatrix(self._matrices[joint])
        return actor

    def _check_thread(self) -> None:
        if self._closed:
            raise RuntimeError("HumanoidScene: the scene is closed")
        if threading.get_ident() != self._thread:
            raise RuntimeError(
                "HumanoidScene: called from a thread that does not own its OpenGL context "
                "(the render would silently return a stale image); run every scene call on "
                "the thread that created it, e.g. through RenderWorker.run/submit")

    # --------------------------------------------------------------- updates
    def set_pose(self, transforms: npt.ArrayLike) -> None:
        """Move every segment and joint sphere to the world transforms ``(J, 4, 4)``.

        ``transforms`` are :func:`humocap.forward_kinematics`'s (joint frames in the
        world).  Only the actors' existing matrices are rewritten; no mesh is rebuilt.
        """
        self._check_thread()
        tf = check_transforms(transforms, len(self.skeleton))
        for matrix, t in zip(self._matrices, tf.reshape(-1, 16).tolist()):
            matrix.DeepCopy(t)

    def set_camera(self, camera: Camera) -> None:
        """View through ``camera`` (resizing the render window to its image size).

        The OpenCV pinhole maps exactly onto VTK's camera: VTK's camera sits at the
        centre, looks along the optical axis with image-up ``-y``, has the vertical
        view angle ``2 atan(H / 2f)`` and its window centre shifted to the principal
        point, ``(1 - 2 (cx + 0.5) / W, 2 (cy + 0.5) / H - 1)``.
        """
        self._check_thread()
        if not isinstance(camera, Camera):
            raise HumocapError(f"camera: expected a Camera, got {type(camera).__name__}")
        if tuple(self.plotter.window_size) != camera.size:
            self.plotter.window_size = list(camera.size)
        cam2world = camera.rotation.T
        centre = camera.position
        vtk_cam = self._renderer.GetActiveCamera()
        vtk_cam.SetPosition(*centre)
        vtk_cam.SetFocalPoint(*(centre + cam2world[:, 2]))
        vtk_cam.SetViewUp(*(-cam2world[:, 1]))
        vtk_cam.SetViewAngle(np.degrees(2 * np.arctan(camera.height / (2 * camera.focal))))
        vtk_cam.SetWindowCenter(1 - 2 * (camera.cx + 0.5) / camera.width,
                                2 * (camera.cy + 0.5) / camera.height - 1)
        self.camera = camera

    def set_appearance(self, *, color: npt.ArrayLike = _KEEP, opacity: float = _KEEP,
                       texture: npt.ArrayLike | None = _KEEP, joint_markers: bool | Iterable[int | str] = _KEEP,
                       marker_color: npt.ArrayLike = _KEEP, segments: bool = _KEEP) -> None:
        """Change how the humanoid looks; arguments left out stay as they are.

        Parameters
        ----------
        color : array_like, shape (3,) or (J, 3)
            Segment colours (see the class parameters).
        opacity : float
            0..1, uniform over the whole humanoid.
        texture : ndarray (h, w, 3) uint8 or None
            Image wrapped around every segment; None removes it.
        joint_markers : bool or iterable of int or str
            Show all joint spheres, none, or only these joints (e.g. the one being edited).
        marker_color : array_like, shape (3,) or (J, 3)
            Joint sphere colours; by default a darker shade of the segment colours.
        segments : bool
            Show the segments (False leaves only the joint spheres).
        """
        self._check_thread()
        n = len(self.skeleton)
        if color is not _KEEP:
            colors = check_colors(color, self.skeleton, "color")
            for actor, j in zip(self.segment_actors, self.segment_joints):
                actor.prop.color = tuple(colors[j])
            if marker_color is _KEEP and self._marker_colors is None:
                self._set_marker_colors(colors * _MARKER_SHADE)
        if marker_color is not _KEEP:
            self._marker_colors = check_colors(marker_color, self.skeleton, "marker_color")
            self._set_marker_colors(self._marker_colors)
        if opacity is not _KEEP:
            self.opacity = check_opacity(opacity)
        if texture is not _KEEP:
            image = _check_texture(texture)
            if image is not None or self._texture is not None:
                # VTK 9.7 keeps drawing a removed texture's shader (the surface turns black):
                # once textured, "no texture" is a white 1x1 one, which renders identically
                image = np.full((1, 1, 3), 255, np.uint8) if image is None else image
                self._texture = pv.Texture(np.ascontiguousarray(image))
                for actor in self.segment_actors:
                    actor.texture = self._texture
        if joint_markers is not _KEEP:
            shown = self._joint_set(joint_markers, n)
            for j, actor in enumerate(self.marker_actors):
                actor.visibility = j in shown
        if segments is not _KEEP:
            for actor in self.segment_actors:
                actor.visibility = bool(segments)

    def _set_marker_colors(self, colors: np.ndarray) -> None:
        for actor, c in zip(self.marker_actors, colors):
            actor.prop.color = tuple(c)

    def _joint_set(self, joints: bool | Iterable[int | str], n: int) -> set[int]:
        if isinstance(joints, (bool, np.bool_)):
            return set(range(n)) if joints else set()
        out = set()
        for j in joints:
            k = self.skeleton.index(j) if isinstance(j, str) else int(j)
            if not 0 <= k < n:
                raise HumocapError(f"joint_markers: joint index {j} out of range for {n} joints")
            out.add(k)
        return out

    # --------------------------------------------------------------- output
    def render_rgba(self) -> np.ndarray:
        """Render off-screen: an ``(H, W, 4)`` uint8 RGBA image, alpha 0 off the body.

        The alpha is straight (colours are not premultiplied) and includes the scene's
        opacity, ready for :func:`~humocap.overlay.composite`.
        """
        self._check_thread()
        self._render()
        return self._read(0, 0, *self.camera.size)

    def render_over(self, frame_rgb: npt.ArrayLike, opacity: float = 1.0, *,
                    bgr: bool = False) -> np.ndarray:
        """Render and blend the model over a frame of the camera's size: the image
        ``composite(frame_rgb, self.render_rgba(), opacity, bgr=bgr)``, to the bit.

        Only the model's box on the screen (its bounds projected by the camera, with a
        margin) is read back from OpenGL and blended, not the whole image (about 0.5 ms
        less at 1280x720, no measurable gain at 640x480: see benchmarks/RESULTS.md); a
        model reaching behind the camera falls back to the whole image.  The posing
        view's hot path.
        """
        self._check_thread()
        frame = check_frame(frame_rgb)
        if frame.shape[:2] != self.camera.size[::-1]:
            raise HumocapError(f"frame_rgb: expected {self.camera.width}x{self.camera.height} "
                               f"(the camera's size), got {frame.shape[1]}x{frame.shape[0]}")
        check_opacity(opacity)
        self._render()
        box = self._screen_box()
        if box is None:
            return frame.copy()                 # the model is off the screen
        x, y, w, h = box
        return composite(frame, self._read(x, y, w, h), opacity, bgr=bgr, at=(x, y))

    def _render(self) -> None:
        self._renderer.ResetCameraClippingRange()
        self.plotter.render_window.Render()

    def _read(self, x: int, y: int, w: int, h: int) -> np.ndarray:
        """The rendered RGBA of the pixels ``[y:y+h, x:x+w]`` (rows from the top), straight
        alpha with the scene's opacity."""
        bottom = self.camera.height - y - h            # OpenGL counts rows from the bottom
        self.plotter.render_window.GetRGBACharPixelData(x, bottom, x + w - 1, bottom + h - 1, 0,
                                                        self._pixels)
        rgba = vtk_to_numpy(self._pixels).reshape(h, w, 4)[::-1].copy()
        if self.anti_aliasing is not None:
            _unpremultiply(rgba)
        if self.opacity < 1.0:
            rgba[..., 3] = (rgba[..., 3] * self.opacity + 0.5).astype(np.uint8)
        return rgba

    def _screen_box(self) -> tuple[int, int, int, int] | None:
        """``(x, y, w, h)`` holding every pixel the visible actors can cover (the whole
        image if part of them is behind the camera); None if none is on the screen."""
        W, H = self.camera.size
        x0, x1, y0, y1, z0, z1 = self._renderer.ComputeVisiblePropBounds()
        if not x0 <= x1:                                  # nothing visible
            return None
        corners = np.array(np.meshgrid([x0, x1], [y0, y1], [z0, z1])).reshape(3, -1).T
        uv = self.camera.project(corners)
        if not np.isfinite(uv).all():                     # behind the camera, or at it
            return 0, 0, W, H
        margin = 2                                        # rasterisation, anti-aliasing
        left, top = np.floor(uv.min(axis=0)).astype(int) - margin
        right, bottom = np.ceil(uv.max(axis=0)).astype(int) + margin
        left, top = max(int(left), 0), max(int(top), 0)
        right, bottom = min(int(right), W - 1), min(int(bottom), H - 1)
        if left > right or top > bottom:
            return None
        return left, top, right - left + 1, bottom - top + 1

    def close(self) -> None:
        """Free the render window and its OpenGL context (idempotent)."""
        if self._closed:
            return
        self._check_thread()
        self._closed = True
        self.plotter.close()

    def __enter__(self) -> HumanoidScene:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()

    def __repr__(self) -> str:
        state = "closed" if self._closed else f"{self.camera.width}x{self.camera.height}"
        return f"HumanoidScene({len(self.segment_actors)} segments, {state})"


def _unpremultiply(rgba: np.ndarray) -> None:
    """Turn premultiplied colours (anti-aliased edges over a black, alpha-0 background) straight."""
    a = rgba[..., 3]
    edge = (a > 0) & (a < 255)
    if np.any(edge):
        c = rgba[edge, :3].astype(np.float32) * (255.0 / a[edge, None])
        rgba[edge, :3] = np.minimum(c + 0.5, 255).astype(np.uint8)



# ----------------------------------------------------------------------------- client scene
_GROUND_COLOR, _GRID_COLOR = (0.92, 0.92, 0.89), (0.50, 0.50, 0.50)
_GRID_STEP = 0.5        # metres between ground grid lines


def _ground_meshes(tf: np.ndarray, height: float) -> tuple[pv.PolyData, pv.PolyData]:
    """A light floor at y = 0 and grid lines every :data:`_GRID_STEP` m, centred under the root."""
    root = tf[0, :3, 3]
    half = _GRID_STEP * max(4, int(np.ceil(1.5 * height / _GRID_STEP)))
    centre = np.round(np.array([root[0], 0.0, root[2]]) / _GRID_STEP) * _GRID_STEP
    n = round(2 * half / _GRID_STEP)
    grid = pv.Plane(center=centre, direction=(0, 1, 0), i_size=2 * half, j_size=2 * half,
                    i_resolution=n, j_resolution=n)
    floor = pv.Plane(center=centre - [0.0, 1e-3 * height, 0.0], direction=(0, 1, 0),
                     i_size=2 * half, j_size=2 * half)
    return floor, grid


class ClientScene:
    """The humanoid of :class:`HumanoidScene` in a plotter that is never rendered here.

    For a client that renders the scene itself from its description (the notebook's 3D
    view, :mod:`humocap.view3d`: trame sends it to vtk.js in the browser).  The same
    meshes, colours and shading as :class:`HumanoidScene`, over an optional ground grid
    at y = 0 (0.5 m squares); no OpenGL context is made.  Not bound to a thread (nothing
    is rendered), but not thread-safe either: call it from one thread at a time.

    Parameters
    ----------
    skeleton : Skeleton
    transforms : array_like, shape (J, 4, 4)
        World transforms of the joints (:func:`humocap.forward_kinematics`).
    size : (int, int)
        The render window's ``(width, height)``, pixels.
    color : array_like, shape (3,) or (J, 3)
        As for :class:`HumanoidScene`; the joint spheres are a darker shade.
    joint_markers : bool
        Add the joint spheres.
    ground : bool
        Add the floor and its grid lines, centred under the root.
    view : (position, focal_point, view_up, view_angle), optional
        VTK's camera: three points or vectors (metres) and the vertical view angle in
        degrees.  Default: PyVista's.

    Attributes
    ----------
    plotter : pyvista.Plotter
    segment_joints : tuple of int
        The joint of each segment actor.
    segment_actors, marker_actors, ground_actors : list of pyvista.Actor
        One capsule per drawn segment, one sphere per joint (none with
        ``joint_markers=False``), and the floor and its grid (none with ``ground=False``).
    transforms : ndarray, shape (J, 4, 4)
        The pose shown.
    """

    def __init__(self, skeleton: Skeleton, transforms: npt.ArrayLike, *, size: tuple[int, int],
                 color: npt.ArrayLike = BODY_COLOR, joint_markers: bool = True, ground: bool = True,
                 view: tuple[Any, Any, Any, float] | None = None):
        if not isinstance(skeleton, Skeleton):
            raise HumocapError(f"skeleton: expected a Skeleton, got {type(skeleton).__name__}")
        tf = check_transforms(transforms, len(skeleton)).copy()
        colors = check_colors(color, skeleton, "color")
        self.skeleton = skeleton
        theme = pv.themes.DocumentTheme()
        theme.anti_aliasing = None
        self.plotter = pv.Plotter(off_screen=True, window_size=list(size), theme=theme, lighting="light kit")
        self._matrices = [vtkMatrix4x4() for _ in range(len(skeleton))]
        for matrix, t in zip(self._matrices, tf.reshape(-1, 16).tolist()):
            matrix.DeepCopy(t)
        self.segment_joints, capsules, spheres = _body_meshes(skeleton)
        self.segment_actors = [self._add(mesh, colors[j], j, **_SHADING)
                               for j, mesh in zip(self.segment_joints, capsules)]
        self.marker_actors = [self._add(mesh, colors[j] * _MARKER_SHADE, j, **_SHADING)
                              for j, mesh in enumerate(spheres)] if joint_markers else []
        self.ground_actors = []
        if ground:
            floor, grid = _ground_meshes(tf, skeleton.height)
            self.ground_actors = [
                self._add(floor, np.array(_GROUND_COLOR), None, ambient=0.3, diffuse=0.7),
                self._add(grid, np.array(_GRID_COLOR), None, style="wireframe", line_width=1.0, lighting=False)]
        if view is not None:
            position, focal_point, view_up, view_angle = view
            self.plotter.camera_position = [tuple(position), tuple(focal_point), tuple(view_up)]
            self.plotter.camera.view_angle = float(view_angle)
        self.plotter.renderer.ResetCameraClippingRange()
        self.transforms = tf

    def _add(self, mesh: pv.PolyData, rgb: np.ndarray, joint: int | None, **kw: Any) -> pv.Actor:
        actor = self.plotter.add_mesh(mesh, color=tuple(float(c) for c in rgb), scalars=None,
                                      show_scalar_bar=False, reset_camera=False, render=False, **kw)
        if joint is not None:
            actor.SetUserMatrix(self._matrices[joint])
        return actor

    def set_pose(self, transforms: npt.ArrayLike) -> None:
        """Move the segments and joint spheres to the world transforms ``(J, 4, 4)``: only the
        actors' matrices change (and their modification times, for the client's next update)."""
        tf = check_transforms(transforms, len(self.skeleton)).copy()
        for matrix, t in zip(self._matrices, tf.reshape(-1, 16).tolist()):
            matrix.DeepCopy(t)
        for actor in self.segment_actors + self.marker_actors:
            actor.Modified()
        self.transforms = tf

    def close(self) -> None:
        """Free the plotter (idempotent)."""
        self.plotter.close()

    def __repr__(self) -> str:
        return f"ClientScene({len(self.segment_actors)} segments, {len(self.ground_actors)} ground actors)"


# ----------------------------------------------------------------------------- old names
_MOVED_TO_VIEW3D = ("View3D", "interactive_view", "VIEW3D_HOST", "VIEW3D_BACKENDS")


def __getattr__(name: str) -> Any:
    # ``humocap.render.interactive_view`` and ``View3D`` (before humocap.view3d, one release):
    # loaded on first use, as trame and anywidget are optional
    if name in _MOVED_TO_VIEW3D:
        from . import view3d
        return getattr(view3d, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
