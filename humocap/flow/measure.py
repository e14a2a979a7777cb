"""Measuring: the camera's and the body's motion through a video, by optical flow
(:func:`motion_profile` → :class:`~humocap.flow.types.MotionProfile`), and
:func:`find_video_keys`, which then decides on it (:mod:`~humocap.flow.suggest`).

The only OpenCV user of the flow package besides :mod:`~humocap.flow.sheet`.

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
is a tenth of the frame's width per second.  Frames are 0-based indices of the video;
image axes x right, y down; sizes are ``(width, height)``.
"""

from __future__ import annotations

import contextlib
import math
import os
import time
from collections.abc import Callable

import numpy as np
import numpy.typing as npt

from humocap.errors import HumocapError
from humocap.video import VideoSource

from .suggest import suggest_video_keys
from .types import KeyCandidate, MotionProfile

try:
    import cv2
except ImportError as exc:  # pragma: no cover - depends on the environment
    raise ImportError("humocap.flow needs OpenCV: pip install 'humocap[video]'") from exc

__all__ = ["ProgressCallback", "find_video_keys", "motion_profile"]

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

