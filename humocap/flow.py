"""Candidate key frames from a video, by optical flow.

The method puts keys at the start and the end of every movement, and where the camera
starts (or stops) moving.  :func:`motion_profile` measures, in one sequential pass over
the video, how much the camera moves and how much the rest (the body) moves relative to
it; :func:`suggest_video_keys` turns that into a short, sorted list of
:class:`KeyCandidate` frames to jump to; :func:`contact_sheet` draws them for a look.

>>> from humocap.video import VideoSource
>>> with VideoSource("street.avi") as video:                 # doctest: +SKIP
...     profile = motion_profile(video)                      # ~3 s for 205 HD frames
...     keys = suggest_video_keys(profile)
...     sheet = contact_sheet(video, keys)                   # RGB image for the notebook
>>> [(k.frame, k.kind) for k in keys]                        # doctest: +SKIP
[(0, 'first'), (20, 'camera_stop'), (43, 'camera_start'), (66, 'camera_stop'),
 (88, 'camera_start'), (116, 'extreme'), (165, 'camera_stop'), (183, 'camera_start'),
 (204, 'last')]

In a notebook beside a :class:`humocap.widgets.PoseEditor`, :func:`key_picker` does all
of it and shows the list; picking an entry moves the editor to that frame.

How it measures (per pair of consecutive analysed frames, at the *analysis size*: the
frame scaled down to at most `max_width` pixels wide, grayscale):

1. dense optical flow, Farnebäck (``cv2.calcOpticalFlowFarneback``; about 10 ms of CPU
   per 320x180 pair);
2. the **camera (global) motion**: a 4-parameter similarity (shift, rotation, zoom) fitted
   by RANSAC (``cv2.estimateAffinePartial2D``) to the flow on a grid of textured points;
   a static scene seen by a turning, tilting or zooming camera moves this way (up to
   parallax);
3. the **body (residual) motion**: the flow minus the camera's (a RANSAC homography here,
   which also takes up perspective and rolling-shutter skew), per pixel, summarised by
   its 99th percentile over the frame (so it measures the fastest 1% of the picture: a
   whole person covers more than that at any usable size; a hand moving alone may not),
   and the frame's flow *noise*, the median residual (most of the picture is still
   background; compression, blur and parallax raise it).

All speeds are in **pixels per second at the analysis size** (px/s; a 320-pixel-wide
frame by default), whatever the video's resolution and frame rate: 32 px/s at width 320
is a tenth of the frame's width per second.

How it decides (:func:`suggest_video_keys`, thresholds documented there): a movement is a
stretch where the smoothed body speed rises above a threshold that adapts to the noise
(hysteresis: it ends when the speed falls below half of that), and the camera moves where
its *drift* (the fitted motion averaged over ~0.3 s, so that hand-held shake and a walking
operator's bob, which go back and forth, cancel, while a pan, tilt or zoom adds up)
exceeds a threshold.

Conventions as everywhere in humocap: frames are 0-based indices of the video, time is
``frame / fps``; image axes x right, y down; sizes are ``(width, height)``.
"""

from __future__ import annotations

import contextlib
import math
import os
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import numpy.typing as npt

from humocap.errors import HumocapError
from humocap.video import VideoSource

try:
    import cv2
except ImportError as exc:  # pragma: no cover - depends on the environment
    raise ImportError("humocap.flow needs OpenCV: pip install 'humocap[video]'") from exc

__all__ = [
    "KINDS",
    "KIND_COLOURS",
    "KeyCandidate",
    "MotionProfile",
    "contact_sheet",
    "find_video_keys",
    "key_picker",
    "motion_profile",
    "plot_profile",
    "suggest_video_keys",
    "thumbnails",
]

#: Kinds of :class:`KeyCandidate`, in the order of their priority when two are too close.
KINDS = ("first", "last", "camera_start", "camera_stop", "motion_start", "motion_stop",
         "extreme")
_PRIORITY = {"first": 3, "last": 3, "camera_start": 2, "camera_stop": 2,
             "motion_start": 2, "motion_stop": 2, "extreme": 1}
#: RGB colour of each kind in :func:`contact_sheet` and :func:`plot_profile`.
KIND_COLOURS = {"first": (90, 90, 90), "last": (90, 90, 90),
                "motion_start": (0, 150, 0), "motion_stop": (200, 0, 0),
                "camera_start": (0, 90, 220), "camera_stop": (150, 0, 200),
                "extreme": (215, 130, 0)}

# Farnebäck: pyramid scale, levels, window, iterations, poly_n, poly_sigma, flags.
_FARNEBACK = (0.5, 3, 15, 3, 5, 1.2, 0)
_GRID = 6                 # px between the points the similarity is fitted to
_RANSAC_PX = 0.3          # px (analysis size): a point fits the camera motion within this
_HOMOGRAPHY_PX = 1.0      # px: the same for the homography the residual is taken against
_MARGIN = 8               # px left out at the borders (flow is unreliable there)
_PERCENTILE = 99.0        # body speed = this percentile of the residual speed
_AREA_FACTOR = 3.0        # body_area: pixels faster than this times the noise...
_AREA_MIN = 10.0          # ...and than this many px/s
_PROGRESS_INTERVAL = 0.05  # s: progress is reported at most 20 times a second

ProgressCallback = Callable[[int, int], object]


class KeyCandidate(NamedTuple):
    """A frame worth a key, and why.

    Attributes
    ----------
    frame : int
        0-based frame index of the video.
    kind : str
        One of :data:`KINDS`: ``"first"`` / ``"last"`` (the clip's ends, always there),
        ``"motion_start"`` (the last still frame before a movement), ``"motion_stop"``
        (the first still frame after one), ``"camera_start"`` / ``"camera_stop"`` (the
        same for the camera), ``"extreme"`` (a turning point inside a movement: the body
        slows down to change direction, so the pose is an extreme one).
    reason : str
        Human-readable: what the signal did there (and which nearby candidates this one
        stands for, after de-duplication).
    score : float
        Strength, 0..1: for starts and stops ``1 - threshold / peak`` (how far above its
        threshold the movement that starts or stops goes), for extremes ``1 - dip / peak``
        (how deep the slow-down is), 1 for the first and last frame.
    """

    frame: int
    kind: str
    reason: str
    score: float

    def to_json(self) -> list:
        """``[frame, kind, reason, score]``: how a key file keeps it (score to 1e-4)."""
        return [int(self.frame), self.kind, self.reason, round(float(self.score), 4)]

    @classmethod
    def from_json(cls, entry: object, n_frames: int) -> KeyCandidate:
        """The candidate :meth:`to_json` gave, of a video of `n_frames` frames.

        Raises ValueError, saying what was expected, for anything else."""
        ok = isinstance(entry, list) and len(entry) == 4
        if ok:
            frame, kind, reason, score = entry
            ok = (type(frame) is int and 0 <= frame < n_frames and kind in KINDS
                  and isinstance(reason, str) and type(score) in (int, float) and 0 <= score <= 1)
        if not ok:
            raise ValueError(f"expected [frame, kind, reason, score] with a frame 0..{n_frames - 1}, "
                             f"a kind of {', '.join(KINDS)} and a score 0..1, got {entry!r}")
        return cls(frame, kind, reason, float(score))


@dataclass(frozen=True, eq=False)
class MotionProfile:
    """Camera and body motion of a video, per analysed frame (see :func:`motion_profile`).

    Every array has one entry per analysed frame: entry ``k`` is the motion from frame
    ``frames[k - 1]`` to frame ``frames[k]``, per second; entry 0, which has no frame
    before it, repeats entry 1.  Speeds are px/s at :attr:`size`.

    Attributes
    ----------
    frames : numpy.ndarray
        ``(K,)`` int: the analysed frame indices, ``0, step, 2 * step, ...`` and always the
        last frame.
    fps : float
        The video's frame rate.
    n_frames : int
        The video's length in frames.
    size : tuple of int
        ``(width, height)`` of the analysis frames.
    video_size : tuple of int
        ``(width, height)`` of the video.
    camera_shift : numpy.ndarray
        ``(K, 2)`` px/s: how the picture's centre moves (x right, y down).  The camera
        turns the other way: content moving left (negative x) is a pan to the right.
    camera_rotation : numpy.ndarray
        ``(K,)`` rad/s: how the picture turns, positive clockwise on the screen.
    camera_zoom : numpy.ndarray
        ``(K,)`` 1/s: rate of change of the log of the picture's scale, positive when it
        grows (zooming in, or moving towards the scene).
    camera_speed : numpy.ndarray
        ``(K,)`` px/s: root mean square over the frame of the fitted camera motion.
    camera_inliers : numpy.ndarray
        ``(K,)`` fraction of the fitted points that agree with the camera motion (low:
        the fit is unsure, e.g. a big moving object or a textureless picture).
    body_speed : numpy.ndarray
        ``(K,)`` px/s: the 99th percentile over the frame (borders excluded) of the
        speed of the picture relative to the camera motion (the flow minus a RANSAC
        homography fitted to it).  Everything that moves counts, other people too, unless
        a `subject` box was given for that frame (see :attr:`on_subject`).
    body_area : numpy.ndarray
        ``(K,)`` fraction of the frame moving relative to the camera (faster than 3 times
        the noise and than 10 px/s).
    noise : numpy.ndarray
        ``(K,)`` px/s: the median residual speed, the flow's noise level in that frame
        (over the whole frame).
    seconds : float
        Wall-clock time the pass took.
    on_subject : numpy.ndarray or None
        ``(K,)`` bool: the body speed was measured in the subject's box; None if no
        `subject` was given.
    """

    frames: np.ndarray
    fps: float
    n_frames: int
    size: tuple[int, int]
    video_size: tuple[int, int]
    camera_shift: np.ndarray
    camera_rotation: np.ndarray
    camera_zoom: np.ndarray
    camera_speed: np.ndarray
    camera_inliers: np.ndarray
    body_speed: np.ndarray
    body_area: np.ndarray
    noise: np.ndarray
    seconds: float
    on_subject: np.ndarray | None = None

    @property
    def times(self) -> np.ndarray:
        """``(K,)`` seconds of the analysed frames (``frames / fps``)."""
        return self.frames / self.fps

    @property
    def step(self) -> int:
        """Frames between analysed frames (the last interval may be shorter)."""
        return int(self.frames[1] - self.frames[0]) if len(self.frames) > 1 else 1

    def __repr__(self) -> str:
        return (f"MotionProfile({len(self.frames)} of {self.n_frames} frames, "
                f"{self.fps:g} fps, analysed at {self.size[0]}x{self.size[1]}, "
                f"body median {np.median(self.body_speed):.1f} px/s, camera median "
                f"{np.median(self.camera_speed):.1f} px/s, {self.seconds:.2f} s)")


# ----------------------------------------------------------------------------- profile
def motion_profile(video: VideoSource | str | os.PathLike, *, step: int = 1,
                   max_width: int = 320, progress: ProgressCallback | None = None,
                   subject: npt.ArrayLike | None = None) -> MotionProfile:
    """Measure camera and body motion through a video, in one sequential pass.

    Parameters
    ----------
    video : VideoSource, str or os.PathLike
        The video (a path is opened and closed here).  Frames are read in order with
        ``video.frames()``, on a decoder of its own (the frame cache is left alone).
    step : int, default 1
        Analyse every `step`-th frame (and the last): flow is measured between frames
        ``step`` apart, so a step of 2 or 3 halves or thirds the flow cost and suits
        high frame rates (50-60 fps) and slow movements; events are then placed to
        within `step` frames.
    max_width : int, default 320
        Frames are scaled down (never up) to at most this width for the analysis; speeds
        are in pixels per second at that size.  16 or more.
    progress : callable, optional
        ``progress(done, total)`` with analysed frames done and in all: called with
        ``(0, total)`` first, at most 20 times a second after that, and with
        ``(total, total)`` at the end.
    subject : array_like, shape (n_frames, 4), optional
        Where the person to pose is, per frame of the video: a box ``x0, y0, x1, y1`` in
        video pixels (a row of NaN where unknown).  The body speed is then measured in
        the box (the two frames' boxes together) instead of over the whole frame, so
        that other people, traffic or trees do not hide the subject's starts and stops.
        The editor makes these boxes from the posed keys
        (:meth:`humocap.widgets.PoseEditor.subject_boxes`).

    Returns
    -------
    MotionProfile

    Raises
    ------
    humocap.errors.HumocapError
        For a bad `step` or `max_width`.

    Notes
    -----
    Per pair of analysed frames: Farnebäck dense flow (pyramid of 3 levels, 15-pixel
    window); a RANSAC similarity fitted to the flow at a 6-pixel grid of textured points
    (``cv2.estimateAffinePartial2D``, 0.3-pixel tolerance, refined on its inliers: a
    looser one lets the halo that the flow smears around a moving body bias the camera
    motion); a RANSAC homography (1-pixel tolerance) that the residual is taken against;
    the residual's 99th percentile and median over the frame, leaving out a border of
    8 pixels plus the camera's displacement (where content enters or leaves the
    picture).  Decoding and scaling run in a reader thread ahead of the flow (OpenCV
    releases the GIL).

    Cost (2-core machine, the 205-frame 1280x720 H.264 50 fps street clip): about 3.7 s
    of CPU, 1.1 s of it decoding and scaling, 10 ms per pair for the flow and 2.5 ms for
    the fits and statistics, so about 3 s wall on idle cores; ``step=2`` 2.0 s of CPU.
    A portrait video analysed at 320 wide has 3 times the pixels of a 16:9 one, and
    costs 3 times as much per frame (``max_width=180`` brings it back).
    """
    if not (isinstance(step, (int, np.integer)) and step >= 1):
        raise HumocapError(f"step: expected an integer >= 1, got {step!r}")
    if not (isinstance(max_width, (int, np.integer)) and max_width >= 16):
        raise HumocapError(f"max_width: expected an integer >= 16, got {max_width!r}")
    if progress is not None and not callable(progress):
        raise HumocapError(f"progress: expected a callable(done, total), got {progress!r}")
    if not isinstance(video, VideoSource):
        with VideoSource(video, cache_mb=0) as src:
            return motion_profile(src, step=step, max_width=max_width, progress=progress,
                                  subject=subject)

    t0 = time.perf_counter()
    n = len(video)
    frames = np.arange(0, n, int(step))
    if frames[-1] != n - 1:
        frames = np.append(frames, n - 1)
    k_total = len(frames)
    vw, vh = video.size
    scale = min(1.0, max_width / vw)
    size = (max(16, round(vw * scale)), max(16, round(vh * scale)))
    fit = _CameraFit(size)
    boxes = None if subject is None else (_check_subject(subject, n)
                                          * np.tile([size[0] / vw, size[1] / vh], 2))

    shift = np.zeros((k_total, 2))
    rotation = np.zeros(k_total)
    zoom = np.zeros(k_total)
    speed = np.zeros(k_total)
    inliers = np.ones(k_total)
    on_subject = np.zeros(k_total, bool)
    body = np.zeros(k_total)
    area = np.zeros(k_total)
    noise = np.zeros(k_total)

    report = _Reporter(progress, k_total)
    prev = None
    with contextlib.closing(_gray_frames(video, frames, size)) as grays:  # ends the decoder on errors
        for k, gray in enumerate(grays):
            if prev is not None:
                per_s = video.fps / float(frames[k] - frames[k - 1])
                flow = cv2.calcOpticalFlowFarneback(prev, gray, None, *_FARNEBACK)
                (tx, ty), rot, logzoom, rms, inl, resid2d, margin = fit(prev, flow)
                resid = resid2d.ravel()
                shift[k] = tx * per_s, ty * per_s
                rotation[k] = rot * per_s
                zoom[k] = logzoom * per_s
                speed[k] = rms * per_s
                inliers[k] = inl
                pct, med = np.percentile(resid, [_PERCENTILE, 50.0])
                if boxes is not None:                   # the subject's box, both frames
                    inside = _crop(resid2d, margin, boxes[frames[k - 1]], boxes[frames[k]])
                    if inside is not None:
                        pct = np.percentile(inside, _PERCENTILE)
                        on_subject[k] = True
                body[k] = pct * per_s
                noise[k] = med * per_s
                moving = max(_AREA_FACTOR * med * per_s, _AREA_MIN) / per_s
                area[k] = np.count_nonzero(resid > moving) / resid.size
            prev = gray
            report(k + 1)
    if k_total > 1:
        for a in (shift, rotation, zoom, speed, inliers, on_subject, body, area, noise):
            a[0] = a[1]
    report.done()
    arrays = {"camera_shift": shift, "camera_rotation": rotation, "camera_zoom": zoom,
              "camera_speed": speed, "camera_inliers": inliers, "body_speed": body,
              "body_area": area, "noise": noise}
    if boxes is not None:
        arrays["on_subject"] = on_subject
    for a in arrays.values():
        a.setflags(write=False)
    frames.setflags(write=False)
    return MotionProfile(frames=frames, fps=float(video.fps), n_frames=n, size=size,
                         video_size=(vw, vh), seconds=time.perf_counter() - t0, **arrays)


def _check_subject(subject: npt.ArrayLike, n: int) -> np.ndarray:
    try:
        boxes = np.array(subject, dtype=np.float64)
    except (TypeError, ValueError):
        raise HumocapError(f"subject: expected ({n}, 4) boxes x0, y0, x1, y1, got "
                           f"{type(subject).__name__}") from None
    if boxes.shape != (n, 4):
        raise HumocapError(f"subject: expected ({n}, 4) boxes x0, y0, x1, y1 (one per frame of "
                           f"the video), got shape {boxes.shape}")
    known = np.all(np.isfinite(boxes), axis=1)
    bad = known & ((boxes[:, 2] <= boxes[:, 0]) | (boxes[:, 3] <= boxes[:, 1]))
    if np.any(bad):
        f = int(np.flatnonzero(bad)[0])
        raise HumocapError(f"subject: frame {f}: box {boxes[f].tolist()} is empty "
                           "(expected x0 < x1 and y0 < y1)")
    boxes[~known] = np.nan
    return boxes


def _crop(resid: np.ndarray, margin: int, *boxes: np.ndarray) -> np.ndarray | None:
    """The residual inside the union of `boxes` (analysis pixels), or None if a box is
    unknown or the union covers under 64 analysed pixels."""
    if not all(np.all(np.isfinite(b)) for b in boxes):
        return None
    x0, y0 = (min(b[i] for b in boxes) - margin for i in (0, 1))
    x1, y1 = (max(b[i] for b in boxes) - margin for i in (2, 3))
    h, w = resid.shape
    r0, r1 = max(0, math.floor(y0)), min(h, math.ceil(y1))
    c0, c1 = max(0, math.floor(x0)), min(w, math.ceil(x1))
    if r1 <= r0 or c1 <= c0 or (r1 - r0) * (c1 - c0) < 64:
        return None
    return resid[r0:r1, c0:c1]


class _CameraFit:
    """Fit the camera's similarity to a flow field and measure the residual."""

    def __init__(self, size: tuple[int, int]):
        w, h = size
        self.size = size
        m = min(_MARGIN, max(w, h) // 8)
        gy, gx = np.mgrid[m:h - m:_GRID, m:w - m:_GRID]
        self.gx, self.gy = gx.ravel(), gy.ravel()
        self.points = np.stack([self.gx, self.gy], 1).astype(np.float32)
        self.xs = np.arange(w, dtype=np.float32)[None, :]
        self.ys = np.arange(h, dtype=np.float32)[:, None]
        self.centre = np.array([(w - 1) / 2, (h - 1) / 2])
        # mean squared distance of a pixel from the centre
        self.r2 = ((w * w - 1) + (h * h - 1)) / 12.0

    def __call__(self, prev: np.ndarray, flow: np.ndarray):
        gx, gy = self.gx, self.gy
        d = flow[gy, gx]
        texture = cv2.cornerMinEigenVal(prev, 5)[gy, gx]
        use = texture >= 0.05 * np.percentile(texture, 90)
        if np.count_nonzero(use) < 12:
            use[:] = True
        src = self.points[use]
        a = None
        if len(src) >= 3:
            a, mask = cv2.estimateAffinePartial2D(
                src, src + d[use], method=cv2.RANSAC, ransacReprojThreshold=_RANSAC_PX,
                maxIters=500, confidence=0.995, refineIters=10)
        if a is None:  # degenerate: call it a still camera
            a, inl = np.array([[1.0, 0, 0], [0, 1.0, 0]]), 0.0
        else:
            inl = float(np.count_nonzero(mask)) / len(src)
        # displacement field of the similarity: p = (a-1) x - b y + tx, q = b x + (a-1) y + ty
        ca, sb = a[0, 0] - 1.0, a[1, 0]
        tx, ty = a[0, 2], a[1, 2]
        c = self.centre
        centre_shift = (ca * c[0] - sb * c[1] + tx, sb * c[0] + ca * c[1] + ty)
        rms = math.sqrt(centre_shift[0] ** 2 + centre_shift[1] ** 2
                        + (ca * ca + sb * sb) * self.r2)
        rot = math.atan2(sb, 1.0 + ca)
        logzoom = math.log(max(math.hypot(1.0 + ca, sb), 1e-6))
        # The residual is taken against a homography (8 parameters): it also absorbs
        # perspective and rolling-shutter skew, which a similarity leaves over the whole
        # picture during a fast pan; the similarity is kept for reporting.
        hom = None
        if len(src) >= 8:
            hom, _ = cv2.findHomography(src, src + d[use], cv2.RANSAC, _HOMOGRAPHY_PX,
                                        maxIters=500, confidence=0.995)
        if hom is None or not np.all(np.isfinite(hom)) or abs(hom[2, 2]) < 1e-9:
            hom = np.vstack([a, [0.0, 0.0, 1.0]])
        w, h = self.size
        m = _MARGIN + math.ceil(rms * 1.5)  # leave out the border, and what entered
        m = min(m, (min(w, h) - 4) // 2)
        xs, ys = self.xs[:, m:w - m], self.ys[m:h - m]
        hom = hom.astype(np.float32)
        den = hom[2, 0] * xs + hom[2, 1] * ys + hom[2, 2]
        fx = flow[m:h - m, m:w - m, 0] - ((hom[0, 0] * xs + hom[0, 1] * ys + hom[0, 2]) / den
                                          - xs)
        fy = flow[m:h - m, m:w - m, 1] - ((hom[1, 0] * xs + hom[1, 1] * ys + hom[1, 2]) / den
                                          - ys)
        resid = cv2.magnitude(fx, fy)           # (h - 2m, w - 2m): pixel (m + r, m + c)
        return centre_shift, rot, logzoom, rms, inl, resid, m


def _gray_frames(video: VideoSource, frames: np.ndarray, size: tuple[int, int]):
    """Yield the analysis frames (grayscale uint8 at `size`), decoded a few frames ahead."""
    with contextlib.closing(video.frames(frames, size=size)) as stream:
        for rgb in stream:
            yield cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY)


class _Reporter:
    """Calls progress(done, total) at most 20 times a second, first and last always."""

    def __init__(self, progress: ProgressCallback | None, total: int):
        self.progress, self.total, self.last = progress, total, -math.inf
        if progress is not None:
            progress(0, total)
            self.last = time.perf_counter()

    def __call__(self, done: int) -> None:
        if self.progress is not None and done < self.total:
            now = time.perf_counter()
            if now - self.last >= _PROGRESS_INTERVAL:
                self.last = now
                self.progress(done, self.total)

    def done(self) -> None:
        if self.progress is not None:
            self.progress(self.total, self.total)


# ----------------------------------------------------------------------------- keys
#: Defaults of :func:`suggest_video_keys` (speeds in px/s at the analysis size).
MOTION_ON = 12.0          # body speed a movement must exceed (at least)
NOISE_FACTOR = 3.0        # ... and this many times the flow noise
CAMERA_ON = 20.0          # camera drift a camera move must exceed
OFF_RATIO = 0.5           # hysteresis: a movement ends below this fraction of its threshold
SMOOTH_S = 0.06           # s, Gaussian sigma smoothing the body speed
CAMERA_SMOOTH_S = 0.15    # s, Gaussian sigma averaging the camera motion into its drift
MIN_MOVE_S = 0.12         # s, shorter movements are ignored
MIN_STILL_S = 0.2         # s, shorter pauses do not split a movement
EXTREME_RATIO = 0.6       # an extreme slows down to this fraction of both neighbouring peaks
_DEFAULTS = {"motion_on": MOTION_ON, "noise_factor": NOISE_FACTOR, "camera_on": CAMERA_ON,
             "off_ratio": OFF_RATIO, "smooth_s": SMOOTH_S, "camera_smooth_s": CAMERA_SMOOTH_S,
             "min_move_s": MIN_MOVE_S, "min_still_s": MIN_STILL_S}


@dataclass(frozen=True, eq=False)
class _Signals:
    """What :func:`suggest_video_keys` decides on, per analysed frame (for plots)."""

    frames: np.ndarray
    body: np.ndarray          # smoothed body speed, px/s
    body_raw: np.ndarray      # 3-median body speed
    body_on: np.ndarray       # threshold, px/s
    body_on_typical: float    # its median over the clip
    camera: np.ndarray        # camera drift, px/s
    camera_fine: np.ndarray   # 3-median camera speed, for placing the edges
    camera_on: np.ndarray
    drift: np.ndarray         # (K, 4) smoothed shift x, y (px/s), rotation, zoom (px/s at r)
    off_ratio: float
    body_segments: list
    camera_segments: list


def suggest_video_keys(profile: MotionProfile, *, min_gap_s: float = 0.3,
                       motion_on: float = MOTION_ON, noise_factor: float = NOISE_FACTOR,
                       camera_on: float = CAMERA_ON, off_ratio: float = OFF_RATIO,
                       smooth_s: float = SMOOTH_S, camera_smooth_s: float = CAMERA_SMOOTH_S,
                       min_move_s: float = MIN_MOVE_S, min_still_s: float = MIN_STILL_S,
                       extremes: bool = True,
                       extreme_ratio: float = EXTREME_RATIO) -> list[KeyCandidate]:
    """Candidate key frames from a :class:`MotionProfile`.

    Parameters
    ----------
    profile : MotionProfile
        From :func:`motion_profile`.
    min_gap_s : float, default 0.3
        Two candidates closer than this (seconds) are one: the one of higher priority is
        kept (first/last, then starts and stops, then extremes; then the higher score),
        and its reason names the other.  The first and the last frame are always kept
        (even when the clip is shorter than `min_gap_s`).
    motion_on : float, default 12 px/s
        A movement starts where the smoothed body speed exceeds
        ``max(motion_on, noise_factor * noise)`` (the noise smoothed over ~0.5 s) ...
    noise_factor : float, default 3
        ... so the threshold rises with the flow noise (compression, blur, parallax, a
        fast camera move), which keeps a pan or a shaky frame from reading as body motion.
    camera_on : float, default 20 px/s
        The camera moves where its drift exceeds this.  The drift is the fitted camera
        motion (shift, rotation and zoom, the latter two as the speed they give at the
        frame's r.m.s. radius) averaged with a Gaussian of sigma `camera_smooth_s`, then
        its r.m.s. speed over the frame.  20 px/s at width 320 is a pan across the whole
        frame in 16 s.
    off_ratio : float, default 0.5
        Hysteresis: a movement (of the body or the camera) goes on until its speed falls
        below ``off_ratio`` times its threshold.
    smooth_s : float, default 0.06
        Sigma (s) of the Gaussian smoothing the body speed (after a 3-frame median that
        removes one-frame glitches).
    camera_smooth_s : float, default 0.15
        Sigma (s) of the Gaussian averaging the camera motion into the drift: shake and
        a walking operator's bob (2 Hz and faster) are damped by 5 or more.
    min_move_s : float, default 0.12
        Movements shorter than this (s) are ignored.
    min_still_s : float, default 0.2
        Pauses shorter than this (s) do not split a movement.
    extremes : bool, default True
        Also suggest ``"extreme"`` frames: inside a movement, where the smoothed body
        speed dips to at most `extreme_ratio` times both neighbouring peaks.
    extreme_ratio : float, default 0.6

    Returns
    -------
    list of KeyCandidate
        Sorted by frame, no two closer than `min_gap_s`, the first and the last frame of
        the video always included.

    Notes
    -----
    Where a candidate goes: a movement's edges are first found on the smoothed signal,
    then moved inwards (never outwards) to where the 3-frame median of the unsmoothed
    speed (the body's, the camera's) crosses the hysteresis level, by at most two
    sigmas.  ``"motion_start"`` is the last frame before the movement (the still pose it
    starts from), ``"motion_stop"`` the first still frame after it; likewise for the
    camera.  A movement already going at the first frame has no start, one still going
    at the last frame no stop.  With ``profile`` taken at ``step > 1`` all of this is to
    within `step` frames.

    A start or stop whose still side had the body threshold raised by flow noise to more
    than twice its median over the clip (typically during a fast camera move, with motion
    blur) says so in its reason and has its score halved: the body was perhaps hidden in
    the noise rather than still.
    """
    for name, value in (("min_gap_s", min_gap_s), ("motion_on", motion_on),
                        ("noise_factor", noise_factor), ("camera_on", camera_on),
                        ("smooth_s", smooth_s), ("camera_smooth_s", camera_smooth_s),
                        ("min_move_s", min_move_s), ("min_still_s", min_still_s)):
        if not (isinstance(value, (int, float)) and 0 <= value < math.inf):
            raise HumocapError(f"{name}: expected a number >= 0, got {value!r}")
    for name, value in (("off_ratio", off_ratio), ("extreme_ratio", extreme_ratio)):
        if not (isinstance(value, (int, float)) and 0 < value <= 1):
            raise HumocapError(f"{name}: expected a number in (0, 1], got {value!r}")
    if not isinstance(profile, MotionProfile):
        raise HumocapError(f"profile: expected a MotionProfile, got {type(profile).__name__}")
    sig = _signals(profile, motion_on=motion_on, noise_factor=noise_factor,
                   camera_on=camera_on, off_ratio=off_ratio, smooth_s=smooth_s,
                   camera_smooth_s=camera_smooth_s, min_move_s=min_move_s,
                   min_still_s=min_still_s)
    frames, fps = profile.frames, profile.fps
    out: list[KeyCandidate] = []
    last = profile.n_frames - 1

    def t(f: int) -> str:
        return f"{f / fps:.2f} s"

    for (a, b, peak, on_at_peak, kp) in sig.body_segments:
        score = max(0.0, 1.0 - on_at_peak / peak)
        what = (f"body speed peaks at {peak:.0f} px/s (threshold {on_at_peak:.0f}) at "
                f"frame {int(frames[kp])}")
        if a > 0:
            f = int(frames[a - 1])
            note, s = _noisy(sig, a - 1, "before", score)
            out.append(KeyCandidate(f, "motion_start", f"movement starts after {t(f)}: "
                                    f"{what}{note}", s))
        if b < len(frames) - 1:
            f = int(frames[b])
            note, s = _noisy(sig, b + 1, "after", score)
            out.append(KeyCandidate(f, "motion_stop", f"movement stops at {t(f)}: "
                                    f"{what}{note}", s))
    for (a, b, peak, on_at_peak, kp) in sig.camera_segments:
        score = max(0.0, 1.0 - on_at_peak / peak)
        what = (f"{_describe_drift(sig.drift[kp])}, drift peaks at {peak:.0f} px/s "
                f"(threshold {on_at_peak:.0f}) at frame {int(frames[kp])}")
        if a > 0:
            f = int(frames[a - 1])
            out.append(KeyCandidate(f, "camera_start", f"camera starts moving after "
                                    f"{t(f)}: {what}", score))
        if b < len(frames) - 1:
            f = int(frames[b])
            out.append(KeyCandidate(f, "camera_stop", f"camera stops at {t(f)}: {what}",
                                    score))
    if extremes:
        out += _extremes(sig, profile, extreme_ratio)

    def state(k: int) -> str:
        body = any(a <= k <= b for a, b, *_ in sig.body_segments)
        camera = any(a <= k <= b for a, b, *_ in sig.camera_segments)
        return (f"body {'moving' if body else 'still'}, "
                f"camera {'moving' if camera else 'still'}")

    out.append(KeyCandidate(0, "first", f"first frame ({state(0)})", 1.0))
    out.append(KeyCandidate(last, "last", f"last frame ({state(len(frames) - 1)})", 1.0))
    return _deduplicate(out, min_gap_s * fps)


def _noisy(sig: _Signals, k: int, side: str, score: float) -> tuple[str, float]:
    """A note (and a halved score) when the still side of a body movement's edge had a
    threshold raised by flow noise (a fast camera move, blur): the body may not have been
    still there, only hidden."""
    if sig.body_on[k] > 2.0 * sig.body_on_typical:
        note = (f" (but the flow was noisy just {side}, threshold {sig.body_on[k]:.0f} "
                f"px/s: the body may not have been still)")
        return note, 0.5 * score
    return "", score


def _signals(profile: MotionProfile, *, motion_on, noise_factor, camera_on, off_ratio,
             smooth_s, camera_smooth_s, min_move_s, min_still_s) -> _Signals:
    from scipy.ndimage import gaussian_filter1d, median_filter

    frames = profile.frames
    k_n = len(frames)
    dt = np.diff(frames).mean() / profile.fps if k_n > 1 else 1.0 / profile.fps  # s

    def gauss(x, sigma_s):
        sigma = sigma_s / dt
        if sigma <= 0 or len(x) < 2:
            return np.asarray(x, float)
        return gaussian_filter1d(np.asarray(x, float), sigma, axis=0, mode="nearest")

    def median3(x):
        return median_filter(np.asarray(x, float), size=3, mode="nearest") if len(x) > 2 \
            else np.asarray(x, float)

    body_raw = median3(profile.body_speed)
    body = gauss(body_raw, smooth_s)
    noise = gauss(median_filter(profile.noise, size=min(5, k_n), mode="nearest"), 0.25)
    body_on = np.maximum(motion_on, noise_factor * noise)

    w, h = profile.size
    r = math.sqrt(((w * w - 1) + (h * h - 1)) / 12.0)
    motion4 = np.column_stack([profile.camera_shift, profile.camera_rotation * r,
                               profile.camera_zoom * r])
    drift = gauss(motion4, camera_smooth_s)
    camera = np.linalg.norm(drift, axis=1)
    camera_fine = median3(profile.camera_speed)
    camera_thr = np.full(k_n, float(camera_on))

    per_frame = 1.0 / dt
    reach_body = max(1, math.ceil(2 * smooth_s * per_frame))
    reach_cam = max(1, math.ceil(2 * camera_smooth_s * per_frame))
    body_segments = _segments(body, body_raw, body_on, off_ratio, reach_body,
                              min_move_s * per_frame, min_still_s * per_frame)
    camera_segments = _segments(camera, camera_fine, camera_thr, off_ratio, reach_cam,
                                min_move_s * per_frame, min_still_s * per_frame)
    return _Signals(frames, body, body_raw, body_on, float(np.median(body_on)), camera, camera_fine, camera_thr,
                    drift, off_ratio, body_segments, camera_segments)


def _segments(smooth: np.ndarray, fine: np.ndarray, on: np.ndarray, off_ratio: float,
              reach: int, min_len: float, min_gap: float) -> list[tuple]:
    """Hysteresis segments ``(a, b, peak, threshold at peak, index of peak)``: entries
    ``a..b`` (inclusive) of the profile are moving."""
    n = len(smooth)
    off = off_ratio * on
    segs: list[list[int]] = []
    k = 0
    while k < n:
        if smooth[k] >= on[k] and smooth[k] > 0:
            a = k
            while a > 0 and smooth[a - 1] >= off[a - 1]:
                a -= 1
            b = k
            while b + 1 < n and smooth[b + 1] >= off[b + 1]:
                b += 1
            if segs and a <= segs[-1][1] + 1:
                segs[-1][1] = b
            else:
                segs.append([a, b])
            k = b + 1
        else:
            k += 1
    # pauses shorter than min_gap do not split a movement
    merged: list[list[int]] = []
    for a, b in segs:
        if merged and a - merged[-1][1] - 1 < min_gap:
            merged[-1][1] = b
        else:
            merged.append([a, b])
    out = []
    for a, b in merged:
        # The smoothed signal crosses the off level early at a start and late at a stop
        # (by up to ~2 sigmas for a strong movement): move each edge inwards to where
        # the finer signal crosses it, never outwards.
        if a > 0:
            hi = min(b, a + reach)
            above = np.flatnonzero(fine[a:hi + 1] >= off[a:hi + 1])
            if len(above):
                a += int(above[0])
        if b < n - 1:
            lo = max(a, b - reach)
            above = np.flatnonzero(fine[lo:b + 1] >= off[lo:b + 1])
            if len(above):
                b = lo + int(above[-1])
        if b - a + 1 < min_len and 0 < a and b < n - 1:
            continue
        kp = a + int(np.argmax(smooth[a:b + 1]))
        out.append((a, b, float(smooth[kp]), float(on[kp]), kp))
    return out


def _extremes(sig: _Signals, profile: MotionProfile, ratio: float) -> list[KeyCandidate]:
    """Turning points: deep local minima of the body speed inside a movement."""
    frames, fps = profile.frames, profile.fps
    out = []
    # speed at a frame: the mean of the intervals arriving at it and leaving it
    speed = sig.body.copy()
    speed[:-1] = 0.5 * (sig.body[:-1] + sig.body[1:])
    for (a, b, *_rest) in sig.body_segments:
        seg = speed[a:b + 1]
        if len(seg) < 3:
            continue
        for d, peak in _dips(seg):
            low = float(seg[d])
            if peak <= 0 or low > ratio * peak or peak < sig.body_on[a + d]:
                continue
            k = a + int(d)
            f = int(frames[k])
            out.append(KeyCandidate(
                f, "extreme", f"body slows to {low:.0f} px/s between peaks of {peak:.0f} "
                f"px/s or more at {f / fps:.2f} s (a turning point)", 1.0 - low / peak))
    return out


def _dips(x: np.ndarray) -> list[tuple[int, float]]:
    """Local minima of `x` inside it (not at its ends; the middle of a flat bottom), each
    with the lower of the two highest values reached on either side before `x` drops
    below the minimum again (the "peaks" around it, as for a topographic prominence)."""
    out = []
    n = len(x)
    i = 1
    while i < n - 1:
        if x[i] < x[i - 1]:
            j = i
            while j + 1 < n and x[j + 1] == x[i]:
                j += 1
            if j + 1 < n and x[j + 1] > x[i]:
                low = x[i]
                left = i - 1
                while left > 0 and x[left - 1] >= low:
                    left -= 1
                right = j + 1
                while right < n - 1 and x[right + 1] >= low:
                    right += 1
                peak = min(float(x[left:i].max()), float(x[j + 1:right + 1].max()))
                out.append(((i + j) // 2, peak))
            i = j + 1
        else:
            i += 1
    return out


def _describe_drift(d: np.ndarray) -> str:
    """'pan right', 'tilt up', 'zoom in', ... from a drift vector (x, y, rotation, zoom).

    The picture moves against the camera: content moving right (+x) is a pan to the
    left, content moving down (+y) a tilt up, content turning clockwise a roll
    counter-clockwise; a growing picture is a zoom in (or a move forward)."""
    names = (("pan left", "pan right"), ("tilt up", "tilt down"),
             ("roll counter-clockwise", "roll clockwise"), ("zoom in", "zoom out"))
    i = int(np.argmax(np.abs(d)))
    return names[i][0 if d[i] > 0 else 1]


def _deduplicate(cands: list[KeyCandidate], min_gap: float) -> list[KeyCandidate]:
    order = sorted(cands, key=lambda c: (-_PRIORITY[c.kind], -c.score, c.frame))
    kept: list[KeyCandidate] = []
    merged: dict[int, list[KeyCandidate]] = {}
    ends = {"first", "last"}
    for c in order:
        near = [i for i, k in enumerate(kept)
                if (abs(k.frame - c.frame) < min_gap or k.frame == c.frame)
                and not (c.kind in ends and k.kind in ends and k.frame != c.frame)]
        if near:
            i = min(near, key=lambda i: abs(kept[i].frame - c.frame))
            merged.setdefault(i, []).append(c)
        else:
            kept.append(c)
    out = []
    for i, k in enumerate(kept):
        extra = merged.get(i)
        if extra:
            also = "; ".join(f"{c.kind} at {c.frame}" for c in sorted(extra))
            k = k._replace(reason=f"{k.reason} [also near: {also}]")
        out.append(k)
    return sorted(out, key=lambda c: c.frame)


# ----------------------------------------------------------------------------- pictures
def plot_profile(profile: MotionProfile, candidates: Sequence[KeyCandidate] | None = None,
                 *, ax=None, **thresholds):
    """Plot the body speed and the camera drift with their thresholds (matplotlib).

    Parameters
    ----------
    profile : MotionProfile
    candidates : sequence of KeyCandidate, optional
        Drawn as vertical lines in their kind's colour (:data:`KIND_COLOURS`).
    ax : pair of matplotlib Axes, optional
        Where to draw (body, camera); default a new figure with two rows.
    **thresholds
        The keyword arguments given to :func:`suggest_video_keys` (thresholds and
        smoothing), so that the lines drawn are the ones it used.

    Returns
    -------
    matplotlib.figure.Figure
    """
    import matplotlib.pyplot as plt

    unknown = set(thresholds) - set(_DEFAULTS)
    if unknown:
        raise HumocapError(f"plot_profile: unknown keyword(s) {sorted(unknown)}; "
                           f"expected some of {sorted(_DEFAULTS)}")
    params = dict(_DEFAULTS)
    params.update(thresholds)
    sig = _signals(profile, **params)
    if ax is None:
        fig, ax = plt.subplots(2, 1, figsize=(10, 5), sharex=True)
    fig = ax[0].figure
    f = profile.frames
    ax[0].plot(f, profile.body_speed, color="0.75", lw=0.8, label="body speed (p99)")
    ax[0].plot(f, sig.body, color="k", lw=1.2, label="smoothed")
    ax[0].plot(f, sig.body_on, color="tab:red", lw=0.8, ls="--", label="threshold")
    ax[0].plot(f, sig.off_ratio * sig.body_on, color="tab:red", lw=0.6, ls=":",
               label="off level")
    ax[0].plot(f, profile.noise, color="tab:blue", lw=0.8, label="noise (median)")
    ax[0].set_ylabel("px/s")
    ax[1].plot(f, profile.camera_speed, color="0.75", lw=0.8, label="camera speed")
    ax[1].plot(f, sig.camera, color="k", lw=1.2, label="drift")
    ax[1].plot(f, sig.camera_on, color="tab:red", lw=0.8, ls="--", label="threshold")
    ax[1].plot(f, sig.off_ratio * sig.camera_on, color="tab:red", lw=0.6, ls=":",
               label="off level")
    ax[1].set_ylabel("px/s")
    ax[1].set_xlabel("frame")
    for a, segs in ((ax[0], sig.body_segments), (ax[1], sig.camera_segments)):
        for s, e, *_ in segs:
            a.axvspan(f[max(s - 1, 0)], f[e], color="gold", alpha=0.15, lw=0)
    for c in candidates or ():
        colour = np.array(KIND_COLOURS.get(c.kind, (0, 0, 0))) / 255
        for a in ax:
            a.axvline(c.frame, color=colour, lw=1, alpha=0.8)
        ax[0].annotate(c.kind, (c.frame, 1.0), xycoords=("data", "axes fraction"),
                       rotation=90, va="top", ha="right", fontsize=7, color=colour)
    ax[0].set_title(f"body motion ({profile.size[0]}x{profile.size[1]} analysis, "
                    f"{profile.fps:g} fps)", fontsize=9)
    ax[1].set_title("camera motion", fontsize=9)
    for a in ax:
        a.legend(fontsize=7, loc="upper left", ncols=3)
        a.grid(alpha=0.3)
        a.set_ylim(bottom=0)
    fig.tight_layout()
    return fig


def thumbnails(video: VideoSource | str | os.PathLike, frames: Iterable[int],
               width: int = 160) -> list[np.ndarray]:
    """Small RGB copies of some frames.

    Parameters
    ----------
    video : VideoSource, str or os.PathLike
    frames : iterable of int
        Frame indices, in any order, repeats allowed.
    width : int, default 160
        Width of the thumbnails in pixels (height in proportion); frames are never scaled
        up.

    Returns
    -------
    list of numpy.ndarray
        ``(h, w, 3)`` RGB ``uint8`` (writable copies), one per requested frame, in the
        order asked.  The frames are read in increasing order, so that a video decodes on
        instead of seeking back.
    """
    if not (isinstance(width, (int, np.integer)) and width >= 8):
        raise HumocapError(f"width: expected an integer >= 8, got {width!r}")
    if not isinstance(video, VideoSource):
        with VideoSource(video, cache_mb=0) as src:
            return thumbnails(src, frames, width)
    wanted = [int(f) for f in frames]
    vw, vh = video.size
    scale = min(1.0, width / vw)
    size = (max(1, round(vw * scale)), max(1, round(vh * scale)))
    small = {}
    for f in sorted(set(wanted)):
        rgb = video.frame(f)
        small[f] = (cv2.resize(rgb, size, interpolation=cv2.INTER_AREA) if scale < 1
                    else rgb.copy())
    return [small[f].copy() for f in wanted]


def contact_sheet(video: VideoSource | str | os.PathLike,
                  candidates: Sequence[KeyCandidate | int], columns: int = 6, *,
                  width: int = 160) -> np.ndarray:
    """An RGB image of the candidates' frames in a grid, each labelled with its frame
    index, time and kind.

    Parameters
    ----------
    video : VideoSource, str or os.PathLike
    candidates : sequence of KeyCandidate or int
        In the order to show them (plain frame indices get no kind).
    columns : int, default 6
    width : int, default 160
        Width of each thumbnail.

    Returns
    -------
    numpy.ndarray
        ``(H, W, 3)`` RGB ``uint8``: thumbnails framed in their kind's colour
        (:data:`KIND_COLOURS`), with ``"123  2.46 s"`` and the kind under each.  Show it
        with ``PIL.Image.fromarray``, ``plt.imshow`` or save it with ``cv2.imwrite``
        (after ``cv2.cvtColor(sheet, cv2.COLOR_RGB2BGR)``).
    """
    if not (isinstance(columns, (int, np.integer)) and columns >= 1):
        raise HumocapError(f"columns: expected an integer >= 1, got {columns!r}")
    if not isinstance(video, VideoSource):
        with VideoSource(video, cache_mb=0) as src:
            return contact_sheet(src, candidates, columns, width=width)
    cands = [c if isinstance(c, KeyCandidate) else KeyCandidate(int(c), "", "", 0.0)
             for c in candidates]
    if not cands:
        raise HumocapError("candidates: nothing to show")
    thumbs = thumbnails(video, [c.frame for c in cands], width)
    th, tw = thumbs[0].shape[:2]
    border, label_h, pad = 3, 30, 6
    cell_w, cell_h = tw + 2 * border, th + 2 * border + label_h
    rows = math.ceil(len(cands) / columns)
    cols = min(columns, len(cands))
    sheet = np.full((pad + rows * (cell_h + pad), pad + cols * (cell_w + pad), 3), 255,
                    np.uint8)
    font = cv2.FONT_HERSHEY_SIMPLEX
    for n, (c, thumb) in enumerate(zip(cands, thumbs)):
        y0 = pad + (n // columns) * (cell_h + pad)
        x0 = pad + (n % columns) * (cell_w + pad)
        colour = KIND_COLOURS.get(c.kind, (60, 60, 60))
        sheet[y0:y0 + th + 2 * border, x0:x0 + cell_w] = colour
        sheet[y0 + border:y0 + border + th, x0 + border:x0 + border + tw] = thumb
        ty = y0 + th + 2 * border
        cv2.putText(sheet, f"{c.frame}  {c.frame / video.fps:.2f} s", (x0 + 2, ty + 12),
                    font, 0.4, (0, 0, 0), 1, cv2.LINE_AA)
        if c.kind:
            cv2.putText(sheet, c.kind, (x0 + 2, ty + 26), font, 0.4, colour, 1,
                        cv2.LINE_AA)
    return sheet


# ----------------------------------------------------------------------------- notebook
def find_video_keys(video: VideoSource | str | os.PathLike, *, step: int = 1,
                    max_width: int = 320, progress: ProgressCallback | None = None,
                    subject: npt.ArrayLike | None = None,
                    **thresholds) -> tuple[list[KeyCandidate], MotionProfile]:
    """:func:`motion_profile` then :func:`suggest_video_keys`, in one call.

    Parameters
    ----------
    video, step, max_width, progress, subject
        As :func:`motion_profile`.
    **thresholds
        Keyword arguments of :func:`suggest_video_keys` (``min_gap_s``, ``motion_on``,
        ...).

    Returns
    -------
    (list of KeyCandidate, MotionProfile)

    Examples
    --------
    >>> keys, profile = find_video_keys("walk.mp4")            # doctest: +SKIP
    >>> for k in keys:                                          # doctest: +SKIP
    ...     print(k.frame, k.kind, k.reason)
    """
    profile = motion_profile(video, step=step, max_width=max_width, progress=progress,
                             subject=subject)
    return suggest_video_keys(profile, **thresholds), profile


def key_picker(editor, candidates: Sequence[KeyCandidate] | None = None, *,
               sheet: bool = True, step: int = 1, max_width: int = 320, **thresholds):
    """A list of candidate key frames for a notebook; picking one moves the editor there.

    Parameters
    ----------
    editor : PoseEditor, or any object with ``.video`` (a VideoSource) and ``.go_to(frame)``
        E.g. ``humocap.widgets.PoseEditor``.
    candidates : sequence of KeyCandidate, optional
        Default: found now with :func:`find_video_keys` (a progress bar shows while the
        video is read: a few seconds for 200 HD frames).
    sheet : bool, default True
        Show the :func:`contact_sheet` under the list.
    step, max_width, **thresholds
        For :func:`find_video_keys` when `candidates` is not given.

    Returns
    -------
    ipywidgets.VBox
        The list (``ipywidgets.Select``: ``frame · time · kind``), the reason of the picked
        entry, and the sheet.  ``box.candidates`` holds the candidates, ``box.profile`` the
        :class:`MotionProfile` (None if `candidates` was given).

    Examples
    --------
    >>> editor = PoseEditor("walk.mp4", "walk.humocap.json")   # doctest: +SKIP
    >>> display(editor)                                         # doctest: +SKIP
    >>> key_picker(editor)                                      # doctest: +SKIP
    """
    import ipywidgets as W

    video = getattr(editor, "video", None)
    go_to = getattr(editor, "go_to", None)
    if not isinstance(video, VideoSource) or not callable(go_to):
        raise HumocapError("editor: expected an object with .video (a VideoSource) and "
                           f".go_to(frame), such as a PoseEditor; got {editor!r}")
    profile = None
    if candidates is None:
        bar = W.IntProgress(value=0, min=0, max=1, description="Finding keys",
                            style={"description_width": "initial"})
        _display(bar)

        def progress(done: int, total: int) -> None:
            bar.max, bar.value = total, done

        candidates, profile = find_video_keys(video, step=step, max_width=max_width,
                                              progress=progress, **thresholds)
        bar.bar_style = "success"
        bar.layout.display = "none"
    candidates = list(candidates)
    fps = video.fps
    options = [(f"{c.frame:>6} · {c.frame / fps:6.2f} s · {c.kind}", n)
               for n, c in enumerate(candidates)]
    select = W.Select(options=options, value=None, rows=min(12, max(3, len(options))),
                      description="Keys", layout=W.Layout(width="420px"))
    reason = W.HTML()

    def picked(change) -> None:
        n = change["new"]
        if n is None:
            return
        c = candidates[n]
        reason.value = f"<small><b>{c.kind}</b> (score {c.score:.2f}): {_html(c.reason)}</small>"
        go_to(c.frame)

    select.observe(picked, names="value")
    children = [select, reason]
    if sheet and candidates:
        rgb = contact_sheet(video, candidates)
        _, png = cv2.imencode(".png", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
        children.append(W.Image(value=png.tobytes(), format="png"))
    box = W.VBox(children)
    box.candidates = candidates
    box.profile = profile
    return box


def _display(widget) -> None:
    try:
        from IPython import get_ipython
        from IPython.display import display
    except ImportError:  # pragma: no cover - IPython comes with ipywidgets
        return
    if get_ipython() is not None:
        display(widget)


def _html(text: str) -> str:
    return text.replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;")
