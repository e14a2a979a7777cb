"""The data the flow package passes along: :class:`MotionProfile` (what
:mod:`~humocap.flow.measure` measures), :class:`KeyCandidate` (what
:mod:`~humocap.flow.suggest` decides), and the kinds of candidate with their colours.

numpy only: no OpenCV, no video code, so that deciding, drawing and storing candidates
work (and are tested) without either.  Conventions as in :mod:`humocap.flow`: frames are
0-based video indices, speeds are px/s at the analysis size, sizes ``(width, height)``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

__all__ = ["KINDS", "KIND_COLOURS", "PRIORITY", "KeyCandidate", "MotionProfile"]

#: Kinds of :class:`KeyCandidate`.
KINDS = ("first", "last", "camera_start", "camera_stop", "motion_start", "motion_stop",
         "extreme")
#: Priority of each kind when two candidates are too close (higher is kept).
PRIORITY = {"first": 3, "last": 3, "camera_start": 2, "camera_stop": 2,
            "motion_start": 2, "motion_stop": 2, "extreme": 1}
#: RGB colour of each kind in :func:`humocap.flow.contact_sheet` and
#: :func:`humocap.plots.plot_profile`.
KIND_COLOURS = {"first": (90, 90, 90), "last": (90, 90, 90),
                "motion_start": (0, 150, 0), "motion_stop": (200, 0, 0),
                "camera_start": (0, 90, 220), "camera_stop": (150, 0, 200),
                "extreme": (215, 130, 0)}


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
    """Camera and body motion of a video, per analysed frame (see :func:`humocap.flow.motion_profile`).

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

