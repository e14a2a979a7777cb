"""The humanoid as a PyVista scene, rendered off-screen and composited on video frames.

The posing loop (DESIGN.md §5) is: move the segment actors → render off-screen
with a transparent background → alpha-composite on the video frame.  This module gives
each step:

* :class:`HumanoidScene` — one capsule mesh per drawn segment and a small sphere per
  joint, built once; :meth:`~HumanoidScene.set_pose` only rewrites the actors' 4×4
  matrices; :meth:`~HumanoidScene.render_rgba` returns an RGBA image whose alpha is 0
  away from the body; :meth:`~HumanoidScene.render_over` renders straight onto a frame,
  reading back only the model's box on the screen (the posing view's hot path).
* :func:`composite` — alpha-blend such an image on an RGB frame.
* :func:`draw_skeleton` — a fast 2D stick figure (OpenCV lines), for scrubbing, replay
  and export without any 3D rendering; :func:`resize` and :func:`encode_jpeg` for the
  image widget.
* :class:`RenderWorker` — the one thread that owns the OpenGL context and runs every
  VTK call, with coalesced (latest wins) submissions.
* :func:`interactive_view` — a free 3D view of a pose for the notebook (trame, vtk.js in
  the browser): its own plotter, never rendered in the kernel, served from its own thread.

Conventions:

* The camera is a :class:`humocap.camera.Camera` (OpenCV axes, pixel centres at
  integer coordinates); the scene maps it onto VTK's camera exactly, so a rendered
  joint lands where :meth:`Camera.project` puts it (to a fraction of a pixel).
* Images are ``uint8``, rows top to bottom: RGB ``(H, W, 3)`` frames, RGBA
  ``(H, W, 4)`` renders with *straight* (not premultiplied) alpha.  Where a function
  takes ``bgr=True`` the frame (and its result) is in OpenCV's BGR order instead, for a
  pipeline that ends in OpenCV's JPEG or in ``write_video(..., bgr=True)``.
* Colours are RGB floats in ``[0, 1]`` for the 3D scene, ``uint8`` triples for the 2D
  overlay (:func:`draw_skeleton`).
* **Threads**: an OpenGL context belongs to the thread that created it, and VTK
  rendering from any other thread silently returns the previous image (JupyterLab 4
  with ipykernel 7 runs widget callbacks on other threads).  A scene therefore refuses
  calls from a thread other than the one that built it; in a notebook build it inside a
  :class:`RenderWorker` and talk to it through :meth:`RenderWorker.run` and
  :meth:`RenderWorker.submit`.
* Linux without a display renders through EGL: importing this module sets
  ``VTK_DEFAULT_OPENGL_WINDOW=vtkEGLRenderWindow`` unless it is already set (VTK reads
  it whenever it creates a render window).  Debian/Ubuntu need ``libegl1`` and
  ``libgl1-mesa-dri`` (Mesa's llvmpipe renders on the CPU).

This is the only humocap module that imports PyVista/VTK (``pip install 'humocap[render]'``).
"""

from __future__ import annotations

import atexit
import collections
import concurrent.futures
import logging
import numbers
import os
import sys
import threading
from collections.abc import Callable, Iterable
from typing import Any

import numpy as np
import numpy.typing as npt

from ._validation import check_array, check_frame
from .camera import Camera
from .errors import HumocapError
from .skeleton import Skeleton, forward_kinematics
from .video import resize

if sys.platform.startswith("linux") and not os.environ.get("DISPLAY"):
    os.environ.setdefault("VTK_DEFAULT_OPENGL_WINDOW", "vtkEGLRenderWindow")

try:
    import cv2
    import pyvista as pv
    from vtkmodules.util.numpy_support import numpy_to_vtk, vtk_to_numpy
    from vtkmodules.vtkCommonCore import vtkUnsignedCharArray
    from vtkmodules.vtkCommonMath import vtkMatrix4x4
except ImportError as exc:  # pragma: no cover - depends on the environment
    raise ImportError(f"humocap.render needs PyVista and OpenCV ({exc.name} is missing): "
                      "pip install 'humocap[render]'") from exc

__all__ = ["SKELETON_COLOR", "HumanoidScene", "RenderWorker", "composite", "draw_skeleton", "encode_jpeg",
           "interactive_view", "resize", "side_colors"]

log = logging.getLogger(__name__)

ANTI_ALIASING = (None, "fxaa", "msaa")
_MSAA_SAMPLES = 8
_LEFT_TINT, _RIGHT_TINT = np.array([0.25, 0.45, 0.95]), np.array([0.95, 0.30, 0.25])
_TINT_AMOUNT = 0.3
_MARKER_SHADE = 0.55   # default joint sphere colour: the segment colour, darker
_KEEP: Any = type("_Keep", (), {"__repr__": lambda self: "<unchanged>"})()


# ----------------------------------------------------------------------------- colours
def side_colors(skeleton: Skeleton, color: npt.ArrayLike) -> np.ndarray:
    """Per-joint colours ``(J, 3)``: ``color`` tinted blue on the left, red on the right.

    Left joints are the ``l_*`` ones and right the ``r_*`` ones (H-Anim names); midline
    joints keep ``color``.  Works for RGB floats in ``[0, 1]`` and ``uint8`` triples alike.
    """
    base = np.asarray(color, dtype=float)
    scale = 255.0 if base.max(initial=0) > 1 else 1.0
    out = np.tile(base, (len(skeleton), 1))
    for j, name in enumerate(skeleton.joint_names):
        tint = _LEFT_TINT if name.startswith("l_") else _RIGHT_TINT if name.startswith("r_") else None
        if tint is not None:
            out[j] = (1 - _TINT_AMOUNT) * base + _TINT_AMOUNT * tint * scale
    return out


def _check_colors(color: npt.ArrayLike, skeleton: Skeleton, name: str) -> np.ndarray:
    """``(3,)`` → side-tinted ``(J, 3)``; ``(J, 3)`` used as given.  RGB floats in [0, 1]."""
    c = check_array(color, name, 3)
    if c.shape not in ((3,), (len(skeleton), 3)):
        raise HumocapError(f"{name}: expected one RGB colour (3,) or one per joint "
                           f"({len(skeleton)}, 3), got shape {c.shape}")
    if c.min() < 0 or c.max() > 1:
        raise HumocapError(f"{name}: expected RGB floats in [0, 1], got values up to {c.max():g}")
    return side_colors(skeleton, c) if c.shape == (3,) else c


def _check_opacity(opacity: object) -> float:
    if isinstance(opacity, bool) or not isinstance(opacity, numbers.Real) or not 0 <= opacity <= 1:
        raise HumocapError(f"opacity: expected a number in [0, 1], got {opacity!r}")
    return float(opacity)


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


def _check_transforms(transforms: npt.ArrayLike, n: int) -> np.ndarray:
    tf = np.asarray(transforms, dtype=np.float64)
    if tf.shape != (n, 4, 4) or not np.all(np.isfinite(tf)):
        raise HumocapError(f"transforms: expected finite joint transforms of shape ({n}, 4, 4), got {tf.shape}")
    return tf


#: The body's surface, in the posing render and in the 3D view alike.
_SHADING = {"interpolation": "gouraud", "specular": 0.15, "specular_power": 20.0}


def _body_meshes(skeleton: Skeleton) -> tuple[tuple[int, ...], list[pv.PolyData], list[pv.PolyData]]:
    """The joints with a drawn segment, their capsules (in the joint's frame) and one
    sphere per joint centre: the humanoid of :class:`HumanoidScene` and
    :func:`interactive_view`."""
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
        see :func:`side_colors`) or one per joint (used as given).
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
    documentation); others raise ``RuntimeError``.  Use :class:`RenderWorker` when
    callbacks arrive on other threads.  The scene starts in the rest pose.

    Examples
    --------
    >>> sk = Skeleton.humanoid()                                  # doctest: +SKIP
    >>> scene = HumanoidScene(sk, Camera.default(640, 480))       # doctest: +SKIP
    >>> _, tf = forward_kinematics(sk, sk.offsets[0], rest_quats)  # doctest: +SKIP
    >>> scene.set_pose(tf)                                        # doctest: +SKIP
    >>> rgb = composite(frame, scene.render_rgba())               # doctest: +SKIP
    """

    def __init__(self, skeleton: Skeleton, camera: Camera, *,
                 color: npt.ArrayLike = (0.85, 0.55, 0.35), opacity: float = 1.0,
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
        tf = _check_transforms(transforms, len(self.skeleton))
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
            colors = _check_colors(color, self.skeleton, "color")
            for actor, j in zip(self.segment_actors, self.segment_joints):
                actor.prop.color = tuple(colors[j])
            if marker_color is _KEEP and self._marker_colors is None:
                self._set_marker_colors(colors * _MARKER_SHADE)
        if marker_color is not _KEEP:
            self._marker_colors = _check_colors(marker_color, self.skeleton, "marker_color")
            self._set_marker_colors(self._marker_colors)
        if opacity is not _KEEP:
            self.opacity = _check_opacity(opacity)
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
        opacity, ready for :func:`composite`.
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
        _check_opacity(opacity)
        self._render()
        box = self._screen_box()
        if box is None:
            return frame.copy()                 # the model is off the screen
        x, y, w, h = box
        return _blend(frame, self._read(x, y, w, h), x, y, opacity, bgr)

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


# ----------------------------------------------------------------------------- 2D
#: The stick figure's default colour, RGB.
SKELETON_COLOR = (255, 200, 0)


def composite(frame_rgb: npt.ArrayLike, rgba: npt.ArrayLike, opacity: float = 1.0, *,
              bgr: bool = False) -> np.ndarray:
    """Alpha-blend a rendered RGBA image over an RGB frame: a new ``(H, W, 3)`` uint8 image.

    ``out = frame + (rgb - frame) · alpha · opacity``, with straight alpha (as
    :meth:`HumanoidScene.render_rgba` returns).  Only the bounding box of the non-zero
    alpha is blended; the rest is a copy of the frame, which is left untouched.

    Parameters
    ----------
    frame_rgb : ndarray, shape (H, W, 3), uint8
    rgba : ndarray, shape (H, W, 4), uint8
        RGBA (as rendered) in either case.
    opacity : float
        Extra factor on the alpha, 0..1.
    bgr : bool
        The frame, and so the result, is in OpenCV's BGR order (for ``encode_jpeg(...,
        bgr=True)`` or ``write_video(..., bgr=True)``, with no conversion on the way).
    """
    frame = check_frame(frame_rgb)
    over = np.asarray(rgba)
    if over.dtype != np.uint8 or over.shape != frame.shape[:2] + (4,):
        raise HumocapError(f"rgba: expected a uint8 image of shape {frame.shape[:2] + (4,)} to match "
                           f"the frame, got {over.dtype} {over.shape}")
    return _blend(frame, over, 0, 0, opacity, bgr)


def _blend(frame: np.ndarray, over: np.ndarray, x: int, y: int, opacity: float,
           bgr: bool) -> np.ndarray:
    """`composite`'s blend of an RGBA patch whose top left is pixel ``(x, y)`` of `frame`."""
    opacity = _check_opacity(opacity)
    out = frame.copy()
    alpha = cv2.extractChannel(over, 3)
    bx, by, w, h = cv2.boundingRect(alpha)        # of the non-zero alpha
    if w == 0 or opacity == 0:
        return out
    patch = (slice(by, by + h), slice(bx, bx + w))
    box = (slice(y + by, y + by + h), slice(x + bx, x + bx + w))
    a = alpha[patch] * np.float32(opacity / 255.0)    # numpy: cv2 takes tiny arrays for scalars
    rgb = cv2.cvtColor(over[patch], cv2.COLOR_RGBA2BGR if bgr else cv2.COLOR_RGBA2RGB)
    out[box] = cv2.blendLinear(rgb, out[box], a, 1.0 - a)   # rgb·a + frame·(1 − a), rounded
    return out


def draw_skeleton(frame_rgb: npt.ArrayLike, points_2d: npt.ArrayLike, parents: npt.ArrayLike, *,
                  color: npt.ArrayLike = SKELETON_COLOR, thickness: int = 2,
                  joint_radius: int = 3) -> np.ndarray:
    """A stick figure over a frame: a new RGB image, bones as anti-aliased lines.

    Fast enough for scrubbing, replay and export (thousands of frames a second at
    640×480: no 3D rendering).

    Parameters
    ----------
    frame_rgb : ndarray, shape (H, W, 3), uint8
        Left untouched.
    points_2d : array_like, shape (J, 2)
        Joint pixels (u right, v down; e.g. :meth:`Camera.project`).  Joints with NaN
        coordinates (behind the camera) and their bones are left out.
    parents : array_like of int, shape (J,)
        ``Skeleton.parents``; a line joins every joint to its parent.
    color : array_like, shape (3,) or (J, 3)
        ``uint8`` RGB (in the frame's channel order: reverse it for a BGR frame), one for
        all or one per joint (the bone to its parent takes the
        joint's colour; :func:`side_colors` tints left and right).
    thickness : int
        Line width, pixels.
    joint_radius : int
        Radius of the dot drawn on every joint, pixels; 0 draws none.
    """
    out = check_frame(frame_rgb).copy()
    pts = np.asarray(points_2d, dtype=np.float64)
    par = np.asarray(parents)
    if pts.ndim != 2 or pts.shape[1] != 2:
        raise HumocapError(f"points_2d: expected shape (J, 2), got {pts.shape}")
    if par.shape != (len(pts),) or not np.issubdtype(par.dtype, np.integer):
        raise HumocapError(f"parents: expected {len(pts)} integer parent indices, got {par!r}")
    colors = np.asarray(color, dtype=np.float64)
    if colors.shape == (3,):
        colors = np.tile(colors, (len(pts), 1))
    if colors.shape != (len(pts), 3):
        raise HumocapError(f"color: expected an RGB triple or ({len(pts)}, 3), got shape {colors.shape}")
    shift = 4                                    # sub-pixel coordinates: 1/16 px
    ok = np.all(np.isfinite(pts), axis=1)
    fixed = np.round(np.clip(np.where(ok[:, None], pts, 0), -1e5, 1e5) * (1 << shift)).astype(np.int64)
    p = [tuple(map(int, xy)) for xy in fixed]
    c = [tuple(map(float, rgb)) for rgb in colors]
    for j, pj in enumerate(par.tolist()):
        if pj >= 0 and ok[j] and ok[pj]:
            cv2.line(out, p[pj], p[j], c[j], int(thickness), cv2.LINE_AA, shift)
    if joint_radius > 0:
        for j in np.flatnonzero(ok):
            cv2.circle(out, p[j], int(joint_radius) << shift, c[j], -1, cv2.LINE_AA, shift)
    return out


def encode_jpeg(frame_rgb: npt.ArrayLike, quality: int = 90, *, bgr: bool = False) -> bytes:
    """JPEG bytes of an RGB frame (e.g. for ``ipywidgets.Image(format="jpeg")``), quality
    1..100; ``bgr=True`` takes a frame in OpenCV's BGR order, with no conversion."""
    frame = check_frame(frame_rgb)
    if isinstance(quality, bool) or not isinstance(quality, numbers.Integral) or not 1 <= quality <= 100:
        raise HumocapError(f"quality: expected a whole number 1..100, got {quality!r}")
    ok, data = cv2.imencode(".jpg", frame if bgr else cv2.cvtColor(frame, cv2.COLOR_RGB2BGR),
                            [cv2.IMWRITE_JPEG_QUALITY, int(quality)])
    if not ok:  # pragma: no cover - OpenCV encodes any uint8 image
        raise HumocapError("frame_rgb: OpenCV could not encode it as JPEG")
    return data.tobytes()


# ----------------------------------------------------------------------------- thread
class _Job:
    __slots__ = ("callback", "fn", "future")

    def __init__(self, fn: Callable[[Any], Any] | None, callback: Callable[[Any], Any] | None = None):
        self.fn, self.callback = fn, callback
        self.future: concurrent.futures.Future = concurrent.futures.Future()


class RenderWorker:
    """A daemon thread that owns a scene and its OpenGL context and runs every call on it.

    Parameters
    ----------
    factory : callable
        Called with no arguments **on the worker thread** to build the scene (e.g.
        ``lambda: HumanoidScene(skeleton, camera)``); its exceptions are re-raised here.
    name : str
        The thread's name.

    Notes
    -----
    Jobs are callables ``fn(scene)`` run one at a time in the order they arrive.
    :meth:`run` waits for its result; :meth:`submit` does not, and *coalesces*: a
    submitted job that has not started yet is replaced by the next :meth:`submit`
    (latest wins), so a burst of slider events costs one render after the one in
    flight.  Callbacks run on the worker thread.

    Examples
    --------
    >>> worker = RenderWorker(lambda: HumanoidScene(sk, cam))      # doctest: +SKIP
    >>> worker.submit(lambda s: (s.set_pose(tf), s.render_rgba())[1],
    ...               callback=show)                              # doctest: +SKIP
    """

    def __init__(self, factory: Callable[[], Any], *, name: str = "humocap-render"):
        self._cv = threading.Condition()
        self._jobs: collections.deque[_Job] = collections.deque()
        self._pending: _Job | None = None        # the submitted job not yet started
        self._closed = False
        ready: concurrent.futures.Future = concurrent.futures.Future()
        self._thread = threading.Thread(target=self._main, args=(factory, ready), name=name, daemon=True)
        self._thread.start()
        #: the scene the factory built (call it only through :meth:`run`/:meth:`submit`)
        self.scene = ready.result()

    def _main(self, factory: Callable[[], Any], ready: concurrent.futures.Future) -> None:
        try:
            scene = factory()
        except BaseException as exc:  # noqa: BLE001 - handed to the creating thread
            ready.set_exception(exc)
            return
        ready.set_result(scene)
        try:
            while True:
                with self._cv:
                    while not self._jobs:
                        self._cv.wait()
                    job = self._jobs.popleft()
                    if job is self._pending:
                        self._pending = None
                if job.fn is None:                  # close()
                    break
                if not job.future.set_running_or_notify_cancel():
                    continue
                try:
                    result = job.fn(scene)
                except BaseException as exc:
                    job.future.set_exception(exc)
                    if job.callback is not None:
                        log.error("RenderWorker: a submitted job failed", exc_info=exc)
                    continue
                job.future.set_result(result)
                if job.callback is not None:
                    try:
                        job.callback(result)
                    except Exception:
                        log.exception("RenderWorker: a callback failed")
        finally:
            close = getattr(scene, "close", None)
            if close is not None:
                close()

    def _put(self, job: _Job, coalesce: bool) -> concurrent.futures.Future:
        with self._cv:
            if self._closed:
                raise RuntimeError("RenderWorker: closed")
            if coalesce:
                if self._pending is not None:
                    self._jobs.remove(self._pending)
                    self._pending.future.cancel()
                self._pending = job
            self._jobs.append(job)
            self._cv.notify()
        return job.future

    def run(self, fn: Callable[[Any], Any]) -> Any:
        """Run ``fn(scene)`` on the worker thread and return its result (re-raising its error).

        Called from the worker thread itself (e.g. inside a job), ``fn`` runs at once.
        """
        if threading.current_thread() is self._thread:
            return fn(self.scene)
        return self._put(_Job(fn), coalesce=False).result()

    def submit(self, fn: Callable[[Any], Any],
               callback: Callable[[Any], Any] | None = None) -> concurrent.futures.Future:
        """Queue ``fn(scene)`` without waiting; a newer :meth:`submit` replaces it until it starts.

        Parameters
        ----------
        fn : callable
            ``fn(scene) -> result``, run on the worker thread.
        callback : callable, optional
            ``callback(result)``, run on the worker thread after ``fn`` succeeds; never
            called for a replaced job.  If ``fn`` raises, the error is logged
            (``logging`` channel ``humocap.render``) and kept in the returned future.

        Returns
        -------
        concurrent.futures.Future
            Cancelled if the job is replaced before it starts.
        """
        return self._put(_Job(fn, callback), coalesce=True)

    def close(self, timeout: float | None = 10.0) -> None:
        """Drop the pending submission, finish queued :meth:`run` jobs, close the scene, stop."""
        with self._cv:
            if self._closed:
                return
            self._closed = True
            if self._pending is not None:
                self._jobs.remove(self._pending)
                self._pending.future.cancel()
                self._pending = None
            self._jobs.append(_Job(None))
            self._cv.notify()
        if threading.current_thread() is not self._thread:
            self._thread.join(timeout)

    def __enter__(self) -> RenderWorker:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()


# ----------------------------------------------------------------------------- 3D view
#: Every :func:`interactive_view` is served by one trame server per process, on this host.
VIEW3D_HOST = "127.0.0.1"
VIEW3D_BACKENDS = ("client",)
_VIEW3D_SERVER = "humocap-view3d"
_VIEW3D_TIMEOUT = 30.0
_VIEW3D_WIDTH = 640
_GROUND_COLOR, _GRID_COLOR = (0.92, 0.92, 0.89), (0.50, 0.50, 0.50)
_GRID_STEP = 0.5        # metres between ground grid lines


class _TrameHost:
    """The trame server behind :func:`interactive_view`: one per process, on a thread of its own.

    trame and wslink send their websocket messages on "the current thread's event loop".
    Called from the kernel's main thread or from a widget callback's thread (JupyterLab
    4.6 + ipykernel 7), that is not the server's loop, and the messages are lost or sent
    from the wrong loop.  So the server runs on a dedicated asyncio loop (thread
    ``humocap-view3d``) and every trame or VTK call of a 3D view runs there, through
    :meth:`call`.

    The server listens on :data:`VIEW3D_HOST` (127.0.0.1) on a free port, whatever
    ``sys.argv``, ``TRAME_ARGS`` or ``TRAME_DEFAULT_HOST`` say (trame reads its options
    from the command line, and a kernel's or pytest's arguments are not meant for it),
    and its websocket wants a random secret that only the views' URLs carry.  Only the
    trame modules the client view needs are loaded: not trame-vtklocal, whose set-up
    downloads VTK's WebAssembly build from the internet.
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
            import asyncio
            import secrets

            from trame.widgets import html as trame_html
            from trame.widgets import vtk as trame_vtk
            from trame.widgets import vuetify3 as trame_vuetify3
            from trame_pyvista.widgets import get_server

            if self.loop is None:
                self.loop = asyncio.new_event_loop()
                self.thread = threading.Thread(target=self.loop.run_forever, name="humocap-view3d", daemon=True)
                self.thread.start()
                atexit.register(self.shutdown)
            secret = secrets.token_hex(24)   # never starts with "-" (argparse would take it for an option)
            server = get_server(_VIEW3D_SERVER, client_type="vue3")
            parser = server.cli
            fixed = ["--host", VIEW3D_HOST, "--port", "0", f"--authKey={secret}"]
            # trame parses sys.argv (or TRAME_ARGS) for its options: give it ours only
            parser.parse_known_args = (lambda args=None, namespace=None, _p=parser, _a=fixed:
                                       type(_p).parse_known_args(_p, list(_a), namespace))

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


def _scene_objects(plotter: Any) -> list[tuple[Any, str]]:
    """Every VTK object of the plotter that trame-vtk may have serialized, with its scene id."""
    from trame_vtk.modules.vtk.serializers.utils import reference_id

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


def _release_scene(state: dict) -> None:
    """On the loop thread: forget a view's scene in trame and close its plotter.

    trame-vtk puts a Python ``DeleteEvent`` observer on every VTK object it serializes.
    When such objects die on two threads at once -- this one and a garbage collection on
    the kernel's thread -- the observers deadlock or crash the interpreter (seen with
    VTK 9.7 / trame-vtk 2.11), so they are removed here, with the cache entries they
    would have removed, before any object of the scene can die.
    """
    import importlib

    from trame_pyvista import ui as trame_pyvista_ui
    from vtkmodules.vtkCommonCore import vtkCommand

    # the module, not the function of the same name that its package exports
    trame_serialize = importlib.import_module("trame_vtk.modules.vtk.serializers.serialize")

    if state.get("released"):
        return
    state["released"] = True
    _TRAME.views.pop(id(state), None)
    plotter, view, server = state["plotter"], state["view"], state["server"]
    name = plotter._id_name
    objects = _scene_objects(plotter)
    # trame-vtk knows the render window by its id in the web application's object map,
    # which holds a reference to it (and so to the whole scene): forget it there too
    id_map = getattr(getattr(getattr(view, "_helper", None), "_vtk_core", None), "GetObjectIdMap", None)
    if id_map is not None and plotter.render_window is not None:
        id_map = id_map()
        objects.append((plotter.render_window, id_map.GetGlobalId(plotter.render_window)))  # an int
    for obj, obj_id in objects:
        obj.RemoveObservers(vtkCommand.DeleteEvent)
        if obj_id in trame_serialize.DELETE_CALLBACKS:
            trame_serialize.remove(obj_id)
    if id_map is not None and plotter.render_window is not None:
        id_map.FreeObject(plotter.render_window)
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
    plotter.close()


def _camera_with_view_angle(parent: Any, instance: Any, obj_id: str, context: Any, depth: int) -> dict:
    """trame-vtk's camera serializer, plus the view angle (which it leaves out)."""
    from trame_vtk.modules.vtk.serializers.render_windows import camera_serializer

    out = camera_serializer(parent, instance, obj_id, context, depth)
    out["properties"]["viewAngle"] = instance.GetViewAngle()
    return out


def _send_view_angle() -> None:
    """Make trame-vtk send each camera's view angle to vtk.js (the field of view of the view).

    trame-vtk serializes a camera's position, focal point, view-up and clipping range
    only, so vtk.js would use its default 30° whatever the camera.  Its serializer
    registry is global and is reset whenever a trame-vtk protocol starts (e.g. pyvista's
    own Jupyter server): this is called before every scene is built or sent.  Sending
    the angle is right for any VTK camera, so other trame views of the kernel only gain.
    """
    from trame_vtk.modules.vtk.serializers.registry import (
        SERIALIZERS,
        register_instance_serializer,
    )

    for name in ("vtkCamera", "vtkOpenGLCamera"):
        if SERIALIZERS.get(name) is not _camera_with_view_angle:
            register_instance_serializer(name, _camera_with_view_angle)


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


_VIEW3D_CLASS: type | None = None


def _view3d_class() -> type:
    """The :class:`View3D` widget class, made on first use: importing this module needs no anywidget."""
    global _VIEW3D_CLASS
    if _VIEW3D_CLASS is not None:
        return _VIEW3D_CLASS
    try:
        import anywidget
        import traitlets
    except ImportError as exc:
        raise ImportError("interactive_view needs anywidget and trame-pyvista: "
                          "pip install 'humocap[notebook]'") from exc

    class View3D(anywidget.AnyWidget):
        """A free 3D view of a pose in the notebook: vtk.js in the browser, served by trame.

        Made by :func:`interactive_view`; display it (last expression of a cell, or
        ``IPython.display.display``) or put it in an ipywidgets layout.  Drag to orbit
        (left button), pan (shift + left or middle), zoom (wheel or right button); the
        ⋮ button opens pyvista's toolbar (reset camera, axis views, export as HTML).

        Attributes
        ----------
        skeleton : Skeleton
        plotter : pyvista.Plotter
            The scene (never rendered on the server: vtk.js renders it in the browser).
        segment_joints : tuple of int
            The joint of each segment actor.
        segment_actors, marker_actors : list of pyvista.Actor
            One capsule per drawn segment, one sphere per joint; their user matrices
            are the joints' world transforms.
        ground_actors : list of pyvista.Actor
            The floor and its grid lines (empty with ``ground=False``).
        url : str
            The trame page the widget's iframe shows (on 127.0.0.1; with the secret).
        transforms : ndarray, shape (J, 4, 4)
            The pose shown.
        """

        _esm = _VIEW3D_ESM
        src = traitlets.Unicode("").tag(sync=True)
        frame_style = traitlets.Unicode("").tag(sync=True)

        def __init__(self, *, state: dict, url: str, size: tuple[int, int]):
            w, h = size
            style = (f"width: 100%; max-width: {w}px; height: auto; aspect-ratio: {w} / {h}; "
                     "box-sizing: border-box; display: block; border: 1px solid rgb(221, 221, 221);")
            super().__init__(src=url, frame_style=style)
            self._state = state
            self.url = url
            self.size = size
            self.skeleton: Skeleton = state["skeleton"]
            self.plotter = state["plotter"]
            self.segment_joints: tuple[int, ...] = state["segment_joints"]
            self.segment_actors: list = state["segment_actors"]
            self.marker_actors: list = state["marker_actors"]
            self.ground_actors: list = state["ground_actors"]
            self.transforms: np.ndarray = state["transforms"]
            self._released = False
            self._lock = threading.Lock()
            self._pending: np.ndarray | None = None     # the latest pose not shown yet
            self._scheduled = False                     # a job to show it is queued

        def update(self, transforms: npt.ArrayLike, *, wait: bool = True,
                   timeout: float = _VIEW3D_TIMEOUT) -> None:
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
                as a slider drag.  Errors are then logged (``humocap.render``).
            timeout : float
                Seconds to wait for the server thread (``wait=True``).
            """
            if self._released:
                raise RuntimeError("View3D: the view is closed")
            tf = _check_transforms(transforms, len(self.skeleton)).copy()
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
                for matrix, t in zip(self._state["matrices"], latest.reshape(-1, 16).tolist()):
                    matrix.DeepCopy(t)
                for actor in self.segment_actors + self.marker_actors:
                    actor.Modified()
                _send_view_angle()
                with self._state["server"].state:
                    self._state["view"].update()
                self.transforms = latest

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
            import json

            if self._released:
                raise RuntimeError("View3D: the view is closed")

            def export() -> bytes:
                if self._state.get("released"):
                    raise RuntimeError("View3D: the view is closed")
                _send_view_angle()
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

    View3D.__module__ = __name__
    View3D.__qualname__ = "View3D"
    _VIEW3D_CLASS = View3D
    return View3D


def __getattr__(name: str) -> Any:
    # ``humocap.render.View3D``: the widget class of :func:`interactive_view`, made on first use
    if name == "View3D":
        return _view3d_class()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def interactive_view(skeleton: Skeleton, transforms: npt.ArrayLike, *, camera: Camera | None = None,
                     color: npt.ArrayLike = (0.85, 0.55, 0.35), backend: str = "client",
                     size: tuple[int, int] | None = None, joint_markers: bool = True,
                     ground: bool = True):
    """A free 3D view of a pose, for the notebook: orbit, pan and zoom in the browser.

    The humanoid of :class:`HumanoidScene` (one capsule per segment, one sphere per
    joint, the same colours and lighting) in the pose ``transforms``, over a ground grid
    at y = 0, first seen through ``camera`` (the posing view) and then from wherever the
    user drags it.  Rendered by vtk.js (WebGL) in the browser; the kernel only sends the
    scene (trame, PyVista's Jupyter backend, in ``client`` mode).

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
        RGB floats in [0, 1], as for :class:`HumanoidScene` (one colour is tinted blue on
        the left and red on the right); the joint spheres are a darker shade.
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
    ImportError
        Without anywidget or trame-pyvista (``pip install 'humocap[notebook]'``).
    RuntimeError
        If the trame server does not start.

    Notes
    -----
    The first call starts one trame server for the whole kernel, on 127.0.0.1 on a free
    port, on a thread of its own; every view is served by it and every trame and VTK
    call of a view runs on that thread (see :class:`_TrameHost`).  The scene's plotter
    is a new ``pyvista.Plotter``, separate from any :class:`HumanoidScene` (whose OpenGL
    context stays on its render thread), and is never rendered in the kernel.  The
    widget's iframe loads ``http://127.0.0.1:PORT``, so the browser must run on the
    kernel's machine (a remote Jupyter would need ``jupyter-server-proxy`` and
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
    if not isinstance(skeleton, Skeleton):
        raise HumocapError(f"skeleton: expected a Skeleton, got {type(skeleton).__name__}")
    tf = _check_transforms(transforms, len(skeleton)).copy()
    if camera is not None and not isinstance(camera, Camera):
        raise HumocapError(f"camera: expected a Camera or None, got {type(camera).__name__}")
    if backend not in VIEW3D_BACKENDS:
        raise HumocapError(f"backend: expected one of {VIEW3D_BACKENDS}, got {backend!r}")
    colors = _check_colors(color, skeleton, "color")
    view_size = _view3d_size(size, camera)
    cam_position, cam_focal, cam_up, view_angle = _view3d_camera(camera, skeleton, tf, view_size)
    widget_class = _view3d_class()
    try:
        from trame_pyvista.jupyter import build_url
        from trame_pyvista.jupyter import initialize as trame_initialize
    except ImportError as exc:
        raise ImportError("interactive_view needs trame-pyvista: pip install 'humocap[notebook]'") from exc
    host = _TRAME.start()

    def build() -> dict:
        theme = pv.themes.DocumentTheme()
        theme.anti_aliasing = None
        plotter = pv.Plotter(off_screen=True, window_size=list(view_size), theme=theme, lighting="light kit")
        matrices = [vtkMatrix4x4() for _ in range(len(skeleton))]
        for matrix, t in zip(matrices, tf.reshape(-1, 16).tolist()):
            matrix.DeepCopy(t)

        def add(mesh: pv.PolyData, rgb: np.ndarray, joint: int | None, **kw: Any) -> pv.Actor:
            actor = plotter.add_mesh(mesh, color=tuple(float(c) for c in rgb), scalars=None,
                                     show_scalar_bar=False, reset_camera=False, render=False, **kw)
            if joint is not None:
                actor.SetUserMatrix(matrices[joint])
            return actor

        joints, capsules, spheres = _body_meshes(skeleton)
        segments = [add(mesh, colors[j], j, **_SHADING) for j, mesh in zip(joints, capsules)]
        markers = [add(mesh, colors[j] * _MARKER_SHADE, j, **_SHADING)
                   for j, mesh in enumerate(spheres)] if joint_markers else []
        grounds = []
        if ground:
            floor, grid = _ground_meshes(tf, skeleton.height)
            grounds = [add(floor, np.array(_GROUND_COLOR), None, ambient=0.3, diffuse=0.7),
                       add(grid, np.array(_GRID_COLOR), None, style="wireframe", line_width=1.0, lighting=False)]
        plotter.camera_position = [tuple(cam_position), tuple(cam_focal), tuple(cam_up)]
        plotter.camera.view_angle = view_angle
        plotter.renderer.ResetCameraClippingRange()
        _send_view_angle()
        viewer = trame_initialize(host.server, plotter, mode="client", default_server_rendering=False,
                                  collapse_menu=True)
        (view,) = viewer.views
        url = build_url(host.server, ui=plotter._id_name, host=VIEW3D_HOST) + f"&secret={host.secret}"
        state = {"skeleton": skeleton, "plotter": plotter, "matrices": matrices, "segment_joints": joints,
                 "segment_actors": segments, "marker_actors": markers, "ground_actors": grounds,
                 "transforms": tf, "server": host.server, "viewer": viewer, "view": view, "url": url}
        host.views[id(state)] = state
        return state

    state = host.call(build)
    return widget_class(state=state, url=state["url"], size=view_size)
