"""The model drawn over video frames: 2D image operations and the overlay video export.

One job: put the humanoid on the pictures of a video.  :func:`composite` alpha-blends a
rendered RGBA image (or a patch of one) on a frame; :func:`draw_skeleton` draws a fast
stick figure with OpenCV (no 3D rendering); :func:`draw_pose` draws one posed frame of
either view; :func:`encode_jpeg` makes the bytes of the notebook's image widget;
:func:`export_overlay` writes a whole motion drawn over a video as a new video file.

Conventions:

* Images are ``uint8``, rows top to bottom: RGB ``(H, W, 3)`` frames, RGBA ``(H, W, 4)``
  renders with *straight* (not premultiplied) alpha.  Where a function takes
  ``bgr=True`` the frame (and its result) is in OpenCV's BGR order instead, for a
  pipeline that ends in OpenCV's JPEG or in ``write_video(..., bgr=True)``.
* 2D colours are ``uint8`` RGB triples (:data:`SKELETON_COLOR`), in the frame's channel
  order; :func:`side_colors` also takes the RGB floats of the 3D scene.
* Pixel coordinates are :class:`humocap.camera.Camera`'s: ``u`` right, ``v`` down, pixel
  centres at integer coordinates.

Dependencies: OpenCV and numpy (``pip install 'humocap[video]'``); :func:`export_overlay`
also needs PyAV (the same extra) and, for ``view="mesh"`` only, PyVista with an
off-screen OpenGL (``humocap[render]``, loaded on demand from :mod:`humocap.render`).
Nothing here needs ipywidgets.  :func:`resize` is :func:`humocap.video.resize`.
"""

from __future__ import annotations

import contextlib
import numbers
import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from ._validation import check_frame
from .body_terms import side_rgb
from .camera import Camera
from .errors import HumocapError
from .motion import Motion
from .skeleton import Skeleton
from .video import VideoSource, check_output, resize, write_video

try:
    import cv2
except ImportError as exc:  # pragma: no cover - depends on the environment
    raise ImportError("humocap.overlay needs OpenCV: pip install 'humocap[video]'") from exc

__all__ = ["OVERLAY_VIEWS", "SKELETON_COLOR", "check_opacity", "composite", "draw_pose", "draw_skeleton",
           "encode_jpeg", "export_overlay", "figure_colors", "resize", "side_colors"]

#: :func:`draw_skeleton`'s default colour, RGB (the editor and exports draw in :func:`figure_colors`).
SKELETON_COLOR = (255, 200, 0)
#: What :func:`draw_pose` and :func:`export_overlay` can draw: the stick figure or the shaded model.
OVERLAY_VIEWS = ("skeleton", "mesh")

_LEFT_TINT, _RIGHT_TINT = np.array([0.25, 0.45, 0.95]), np.array([0.95, 0.30, 0.25])
_TINT_AMOUNT = 0.3
_PROGRESS_EVERY = 10     # frames between two progress reports of an export


# ----------------------------------------------------------------------------- colours
def side_colors(skeleton: Skeleton, color: npt.ArrayLike) -> np.ndarray:
    """Per-joint colours ``(J, 3)``: ``color`` tinted blue on the left, red on the right.

    Left joints are the ``l_*`` ones and right the ``r_*`` ones (H-Anim names); midline
    joints keep ``color``.  Works for RGB floats in ``[0, 1]`` and ``uint8`` triples alike
    (e.g. ``draw_skeleton(..., color=side_colors(sk, SKELETON_COLOR))``).
    """
    base = np.asarray(color, dtype=float)
    scale = 255.0 if base.max(initial=0) > 1 else 1.0
    out = np.tile(base, (len(skeleton), 1))
    for j, name in enumerate(skeleton.joint_names):
        tint = _LEFT_TINT if name.startswith("l_") else _RIGHT_TINT if name.startswith("r_") else None
        if tint is not None:
            out[j] = (1 - _TINT_AMOUNT) * base + _TINT_AMOUNT * tint * scale
    return out


def figure_colors(skeleton: Skeleton, bgr: bool = False) -> np.ndarray:
    """The stick figure's colours of :func:`draw_pose` and :func:`export_overlay`, ``(J, 3)``
    uint8: the legend's left / right / midline colours (:data:`humocap.body_terms.SIDE_COLORS`),
    in BGR order with ``bgr=True``."""
    rgb = side_rgb(skeleton, uint8=True)
    return np.ascontiguousarray(rgb[:, ::-1]) if bgr else rgb


def check_opacity(opacity: object) -> float:
    """``opacity`` as a float in [0, 1]; anything else raises :class:`HumocapError`."""
    if isinstance(opacity, bool) or not isinstance(opacity, numbers.Real) or not 0 <= opacity <= 1:
        raise HumocapError(f"opacity: expected a number in [0, 1], got {opacity!r}")
    return float(opacity)


# ----------------------------------------------------------------------------- compositing
def composite(frame_rgb: npt.ArrayLike, rgba: npt.ArrayLike, opacity: float = 1.0, *,
              bgr: bool = False, at: tuple[int, int] | None = None) -> np.ndarray:
    """Alpha-blend a rendered RGBA image over an RGB frame: a new ``(H, W, 3)`` uint8 image.

    ``out = frame + (rgb - frame) · alpha · opacity``, with straight alpha (as
    :meth:`humocap.render.HumanoidScene.render_rgba` returns).  Only the bounding box of
    the non-zero alpha is blended; the rest is a copy of the frame, which is left untouched.

    Parameters
    ----------
    frame_rgb : ndarray, shape (H, W, 3), uint8
    rgba : ndarray, shape (H, W, 4) or (h, w, 4), uint8
        RGBA (as rendered) in either case: the frame's size, or a patch of it (``at``).
    opacity : float
        Extra factor on the alpha, 0..1.
    bgr : bool
        The frame, and so the result, is in OpenCV's BGR order (for ``encode_jpeg(...,
        bgr=True)`` or ``write_video(..., bgr=True)``, with no conversion on the way).
    at : (int, int), optional
        ``(x, y)``: ``rgba`` is a patch whose top-left pixel lands on pixel ``(x, y)`` of
        the frame, and must fit inside it (e.g. the model's box on the screen, as
        :meth:`~humocap.render.HumanoidScene.render_over` reads it back).
    """
    frame = check_frame(frame_rgb)
    over = np.asarray(rgba)
    if at is None:
        x = y = 0
        if over.dtype != np.uint8 or over.shape != frame.shape[:2] + (4,):
            raise HumocapError(f"rgba: expected a uint8 image of shape {frame.shape[:2] + (4,)} to match "
                               f"the frame, got {over.dtype} {over.shape}")
    else:
        x, y = int(at[0]), int(at[1])
        h, w = frame.shape[:2]
        if (over.dtype != np.uint8 or over.ndim != 3 or over.shape[2] != 4 or x < 0 or y < 0
                or x + over.shape[1] > w or y + over.shape[0] > h):
            raise HumocapError(f"rgba: expected a uint8 (h, w, 4) patch that fits in the {w}x{h} frame "
                               f"at {(x, y)}, got {over.dtype} {over.shape}")
    opacity = check_opacity(opacity)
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


# ----------------------------------------------------------------------------- drawing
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
    _StickFigure(par, colors, thickness, joint_radius).draw(out, pts)
    return out


class _StickFigure:
    """The drawing of :func:`draw_skeleton`, its arguments checked and converted once (an
    export draws thousands of frames with the same bones and colours), drawn in place."""

    SHIFT = 4                                    # sub-pixel coordinates: 1/16 px

    def __init__(self, parents: np.ndarray, colors: np.ndarray, thickness: int, joint_radius: int):
        par = parents.tolist()
        self.bones = [(pj, j) for j, pj in enumerate(par) if pj >= 0]
        self.colors = [tuple(map(float, rgb)) for rgb in colors]
        self.thickness, self.radius = int(thickness), int(joint_radius) << self.SHIFT

    def draw(self, image: np.ndarray, points: np.ndarray) -> None:
        """Draw on ``image`` (changed) the figure of ``points`` (J, 2); NaN rows left out."""
        shift, c = self.SHIFT, self.colors
        ok = np.isfinite(points).all(axis=1)
        fixed = np.round(np.clip(np.where(ok[:, None], points, 0), -1e5, 1e5) * (1 << shift)).astype(np.int64)
        p = list(map(tuple, fixed.tolist()))
        okl = ok.tolist()
        for pj, j in self.bones:
            if okl[j] and okl[pj]:
                cv2.line(image, p[pj], p[j], c[j], self.thickness, cv2.LINE_AA, shift)
        if self.radius > 0:
            for j, good in enumerate(okl):
                if good:
                    cv2.circle(image, p[j], self.radius, c[j], -1, cv2.LINE_AA, shift)


def draw_pose(frame: np.ndarray, view: str, camera: Camera, skeleton: Skeleton, positions: np.ndarray,
              transforms: np.ndarray | None = None, *, scene: Any = None, opacity: float = 1.0,
              bgr: bool = False) -> np.ndarray:
    """One frame of the overlay: the posed model drawn over ``frame`` (a new image).

    Parameters
    ----------
    frame : ndarray, shape (H, W, 3), uint8
        RGB (BGR with ``bgr=True``), of ``camera``'s size.
    view : {"skeleton", "mesh"}
        The stick figure in :func:`figure_colors` (OpenCV; any thread), or the shaded
        model rendered by ``scene`` (on the scene's thread).
    camera : Camera
        The view the model is drawn through.
    skeleton : Skeleton
    positions, transforms : ndarray, shapes (J, 3) and (J, 4, 4)
        The pose's joint positions and world transforms
        (:func:`humocap.forward_kinematics`); ``transforms`` is used by the mesh only.
    scene : humocap.render.HumanoidScene
        For ``view="mesh"``: moved to ``camera`` if it looks through another one, posed
        and rendered over the frame (:meth:`~humocap.render.HumanoidScene.render_over`).
    opacity : float
        Of the mesh, 0..1 (the stick figure is opaque).
    bgr : bool
        The frame, and so the result, is in OpenCV's BGR order.
    """
    if view == "skeleton":
        return draw_skeleton(frame, camera.project(positions), skeleton.parents, color=figure_colors(skeleton, bgr))
    if view != "mesh":
        raise HumocapError(f"view: expected one of {OVERLAY_VIEWS}, got {view!r}")
    if scene.camera != camera:
        scene.set_camera(camera)
    scene.set_pose(transforms)
    return scene.render_over(frame, opacity, bgr=bgr)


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


# ----------------------------------------------------------------------------- export
def export_overlay(video: str | os.PathLike | VideoSource, motion: Motion, camera: Camera,
                   path: str | os.PathLike, *, view: str = "skeleton", opacity: float = 1.0,
                   codec: str | None = None,
                   progress: Callable[[int, int], object] | None = None, scene: Any = None) -> Path:
    """Write a motion drawn over every frame of a video as a new video file.

    Decoding (a thread ahead), drawing (here) and encoding (a thread behind) overlap;
    frames stay in OpenCV's BGR order all the way.

    Parameters
    ----------
    video : str, os.PathLike or VideoSource
        The video drawn on (any file OpenCV reads, or a folder of numbered images).  A
        path is opened and closed here; a :class:`VideoSource` is left open.
    motion : Motion
        One pose per video frame (``motion.n_frames == len(video)``), e.g.
        ``KeyframeSet.interpolate("slerp")`` of keys made on this video.
    camera : Camera
        The view the motion is drawn through.  The output has its size: frames are
        scaled to it (keep the video's aspect ratio, e.g. ``camera.scaled(w, h)``).
    path : str or os.PathLike
        The output, ``.mp4`` or ``.avi`` (see :func:`humocap.video.write_video`), replaced
        atomically once the last frame is written; not the input video.
    view : {"skeleton", "mesh"}
        The stick figure (OpenCV only, thousands of frames a second) or the shaded model
        (PyVista with an off-screen OpenGL: a scene of its own, made and closed here, on
        this thread).
    opacity : float
        Of the mesh, 0..1 (the stick figure is opaque).
    codec : {"mpeg4", "h264", "mjpeg"}, optional
        See :func:`humocap.video.write_video`; ``"h264"`` plays in the browser (even
        frame sizes only).
    progress : callable, optional
        ``progress(done, total)`` in frames: once with ``done = 0`` when the work starts
        (every argument has been checked by then), after every 10th frame and after the last.
    scene : humocap.render.HumanoidScene, optional
        For the mesh view: a scene of this skeleton to draw with, on this thread (e.g. the
        editor's, from its render thread), left open; by default one is made and closed.

    Returns
    -------
    pathlib.Path
        ``path``.

    Raises
    ------
    humocap.errors.HumocapError
        For a bad argument (naming it), before any work: another suffix or codec, the
        input video as output, a motion of another length, a folder that does not exist.
        (:func:`humocap.video.write_video` checks the folder, and the frames as they come.)
    ImportError
        For ``view="mesh"`` without PyVista (``pip install 'humocap[render]'``).
    RuntimeError
        For ``view="mesh"`` without an off-screen OpenGL (the message says what to install).

    Examples
    --------
    >>> keys = KeyframeSet.load("walk.humocap.json")                     # doctest: +SKIP
    >>> export_overlay("walk.mp4", keys.interpolate("slerp"), Camera.from_dict(keys.camera),
    ...                "walk_overlay.mp4", codec="h264")                 # doctest: +SKIP
    """
    if not isinstance(motion, Motion):
        raise HumocapError(f"motion: expected a Motion, got {type(motion).__name__}")
    if not isinstance(camera, Camera):
        raise HumocapError(f"camera: expected a Camera, got {type(camera).__name__}")
    if view not in OVERLAY_VIEWS:
        raise HumocapError(f"view: expected one of {OVERLAY_VIEWS}, got {view!r}")
    alpha = check_opacity(opacity)
    if progress is not None and not callable(progress):
        raise HumocapError(f"progress: expected a callable progress(done, total) or None, got {progress!r}")
    out = Path(path)
    check_output(out, codec, size=camera.size)   # codec, suffix, size: before the work
    scene_class = None
    if view == "mesh" and scene is None:
        from .render import HumanoidScene  # PyVista: only for the shaded model
        scene_class = HumanoidScene
    given = scene if view == "mesh" else None
    with contextlib.ExitStack() as stack:
        source = video if isinstance(video, VideoSource) else stack.enter_context(VideoSource(video, cache_mb=0))
        if out.resolve() == Path(source.path).resolve():
            raise HumocapError(f"{out}: that is the input video; export to another file")
        total = len(source)
        if motion.n_frames != total:
            raise HumocapError(f"motion: expected one pose per frame of {source.path} ({total}), "
                               f"got {motion.n_frames}")
        skeleton = motion.skeleton
        positions, transforms = motion.forward_kinematics()
        figure = points = None
        if view == "skeleton":          # the stick figure of draw_pose, its set-up done once
            figure = _StickFigure(np.asarray(skeleton.parents), figure_colors(skeleton, bgr=True), 2, 3)
            points = camera.project(positions.reshape(-1, 3)).reshape(total, len(skeleton), 2)

        def frames():     # iterated by write_video on this thread, once its own checks have passed
            if progress is not None:
                progress(0, total)
            scene = given if given is not None else (None if scene_class is None else scene_class(skeleton, camera))
            try:
                with contextlib.closing(source.frames(size=camera.size, bgr=True)) as stream:
                    for f, image in enumerate(stream):
                        if figure is not None:      # in place: each decoded frame is a new array
                            if not image.flags.writeable:
                                image = image.copy()
                            figure.draw(image, points[f])
                            yield image
                        else:
                            yield draw_pose(image, view, camera, skeleton, positions[f], transforms[f],
                                            scene=scene, opacity=alpha, bgr=True)
                        if progress is not None and (f % _PROGRESS_EVERY == _PROGRESS_EVERY - 1 or f == total - 1):
                            progress(f + 1, total)
            finally:
                if scene is not None and scene is not given:
                    scene.close()

        with contextlib.closing(frames()) as overlay:   # on an error too: stop the decoder, free the scene
            write_video(out, overlay, source.fps, bgr=True, codec=codec)
    return out
