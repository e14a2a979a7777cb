"""The check of the in-betweens against the video: where the interpolated model leaves the person.

One job: :func:`check_against_video` measures, at every frame from the first key to the
last, how far the interpolated model's projection (the keys' camera) lies from the
detector's landmarks (:mod:`humocap.detect.store`), per humanoid point; frames where a
point is farther than a threshold become :class:`Flag` entries ("add a key here: l_wrist
is 41 px off"), a plain list the editor's "go to" list shows.  :func:`key_from_detections`
poses a key the check asks for, fitted to the stored landmarks.

Conventions:

* the points are the humanoid's joints and sites that BlazePose's landmarks map to (the
  one mapping, :data:`humocap.fit.landmarks.MEDIAPIPE_TO_HANIM`);
* a point counts on a frame when its landmark's visibility is at least ``min_visibility``
  and the landmark lies inside the image (and the model's point in front of the camera);
  others are NaN in :attr:`Check.error_px`.  Per frame, :attr:`Check.frame_error` is the
  mean over the points that count, weighted by their visibility;
* a **run** is consecutive in-between frames where some point is over the threshold; each
  run gives one flag, at its worst frame (adding a key there is what the run asks for).  A
  key frame over the threshold is flagged ``"key_off"``: the key itself misses the person.
* pixels as in :mod:`humocap.camera`, at the video's full size (the key file's camera,
  :mod:`humocap.targets`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ..camera import Camera
from ..errors import HumocapError
from ..fit import PoseFit
from ..fit.landmarks import MEDIAPIPE_TO_HANIM
from ..interpolation import check_method
from ..motion import KeyframeSet, Pose
from ..skeleton import forward_kinematics
from .blazepose import LANDMARK_NAMES
from .propose import fit_landmarks
from .store import Detections, Progress, track_video

__all__ = ["Check", "Flag", "check_against_video", "key_from_detections", "BODY_PARTS",
           "DEFAULT_THRESHOLD_PX", "CHECKED_POINTS"]

#: A point farther than this from its landmark flags the frame (px at the video's full size).
DEFAULT_THRESHOLD_PX = 30.0

#: (landmark index, humanoid point) of every mapped landmark, in BlazePose's order.
CHECKED_POINTS: tuple[tuple[int, str], ...] = tuple(
    (i, MEDIAPIPE_TO_HANIM[n]) for i, n in enumerate(LANDMARK_NAMES) if n in MEDIAPIPE_TO_HANIM)

#: Body part → its checked points (the plot's curves).
BODY_PARTS: dict[str, tuple[str, ...]] = {
    "head": ("l_tragion_pt", "r_tragion_pt"),
    "torso": ("l_shoulder", "r_shoulder", "l_hip", "r_hip"),
    "left arm": ("l_elbow", "l_wrist", "l_metacarpal_phalanx_2_pt"),
    "right arm": ("r_elbow", "r_wrist", "r_metacarpal_phalanx_2_pt"),
    "left leg": ("l_knee", "l_ankle", "l_calcaneus_posterior_pt", "l_digit2_pt"),
    "right leg": ("r_knee", "r_ankle", "r_calcaneus_posterior_pt", "r_digit2_pt"),
}


@dataclass(frozen=True)
class Flag:
    """One entry of the "go to" list.

    ``kind``: ``"add_key"`` (in-between frames ``start``–``end`` leave the person; ``frame``
    is the worst of them) or ``"key_off"`` (the key at ``frame`` misses the person).
    ``point``: the humanoid point farthest off there, ``error_px`` its distance."""

    kind: str
    frame: int
    point: str
    error_px: float
    start: int
    end: int

    @property
    def message(self) -> str:
        if self.kind == "key_off":
            return (f"frame {self.frame}: the key is off the person: {self.point} is "
                    f"{self.error_px:.0f} px off (re-pose it, or Propose)")
        span = f" (frames {self.start}–{self.end})" if self.end > self.start else ""
        return f"frame {self.frame}: add a key here: {self.point} is {self.error_px:.0f} px off{span}"

    def __str__(self) -> str:
        return self.message

    def to_dict(self) -> dict:
        """JSON-ready: the fields and the message (what a go-to list shows)."""
        return {"kind": self.kind, "frame": self.frame, "point": self.point, "error_px": self.error_px,
                "start": self.start, "end": self.end, "message": self.message}


@dataclass(frozen=True, eq=False)
class Check:
    """What :func:`check_against_video` measured.

    Attributes
    ----------
    frames : (F,) int
        The frames checked (first key to last key, those with detections).
    points : tuple of str
        The humanoid points checked (:data:`CHECKED_POINTS`), P of them.
    error_px : (F, P) float
        Distance of each point's projection from its landmark; NaN where it does not count.
    weights : (F, P) float
        The landmarks' visibility where the point counts, else 0.
    key_frames : tuple of int
    method : str
    threshold_px : float
    flags : list of Flag
        The go-to list, in frame order.
    """

    frames: np.ndarray
    points: tuple[str, ...]
    error_px: np.ndarray
    weights: np.ndarray
    key_frames: tuple[int, ...]
    method: str
    threshold_px: float
    flags: list[Flag]

    @property
    def frame_error(self) -> np.ndarray:
        """``(F,)`` px: the visibility-weighted mean distance per frame (NaN: nothing counts)."""
        return _weighted_mean(self.error_px, self.weights)

    @property
    def worst(self) -> tuple[np.ndarray, list[str | None]]:
        """``(F,)`` px, the largest distance per frame, and the point it is (None: nothing counts)."""
        counted = np.isfinite(self.error_px).any(axis=1)
        e = np.where(np.isfinite(self.error_px), self.error_px, -1.0)
        j = e.argmax(axis=1)
        worst = np.where(counted, e[np.arange(len(j)), j], np.nan)
        return worst, [self.points[k] if c else None for k, c in zip(j, counted)]

    def part_error(self, part: str) -> np.ndarray:
        """``(F,)`` px: the weighted mean distance of one of :data:`BODY_PARTS`."""
        if part not in BODY_PARTS:
            raise HumocapError(f"part: expected one of {', '.join(BODY_PARTS)}, got {part!r}")
        cols = [self.points.index(p) for p in BODY_PARTS[part] if p in self.points]
        return _weighted_mean(self.error_px[:, cols], self.weights[:, cols])

    @property
    def in_between(self) -> np.ndarray:
        """``(F,)`` bool: the frame is not a key."""
        return ~np.isin(self.frames, self.key_frames)

    def median_error(self, in_between_only: bool = True) -> float:
        """The median of :attr:`frame_error` over the in-between frames (or every frame)."""
        e = self.frame_error[self.in_between] if in_between_only else self.frame_error
        e = e[np.isfinite(e)]
        return float(np.median(e)) if e.size else float("nan")

    @property
    def suggested_keys(self) -> list[int]:
        """The frames the ``"add_key"`` flags ask a key at."""
        return [f.frame for f in self.flags if f.kind == "add_key"]

    def summary(self) -> str:
        n_add = len(self.suggested_keys)
        return (f"{len(self.frames)} frames checked against the detections ({self.method}, "
                f"{len(self.key_frames)} keys): median {self.median_error():.1f} px per in-between frame; "
                f"{n_add} key{'s' if n_add != 1 else ''} to add, "
                f"{len(self.flags) - n_add} key{'s' if len(self.flags) - n_add != 1 else ''} off "
                f"(threshold {self.threshold_px:g} px)")


def _weighted_mean(error: np.ndarray, weights: np.ndarray) -> np.ndarray:
    ok = np.isfinite(error) & (weights > 0)
    w = np.where(ok, weights, 0.0)
    total = w.sum(axis=1)
    s = np.where(ok, error, 0.0) * w
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(total > 0, s.sum(axis=1) / np.where(total > 0, total, 1.0), np.nan)


def _camera(keys: KeyframeSet, camera: Camera | None) -> Camera:
    if camera is not None:
        if not isinstance(camera, Camera):
            raise HumocapError(f"camera: expected a Camera, got {type(camera).__name__}")
        return camera
    if keys.camera is None:
        raise HumocapError("camera: the keys have no camera (keys.camera); pass camera=")
    return Camera.from_dict(keys.camera)


def _flags(frames: np.ndarray, keys: Sequence[int], worst: np.ndarray, names: list[str | None],
           threshold: float) -> list[Flag]:
    over = np.isfinite(worst) & (worst > threshold)
    is_key = np.isin(frames, keys)
    out: list[Flag] = []
    for i in np.flatnonzero(over & is_key):
        f = int(frames[i])
        out.append(Flag("key_off", f, str(names[i]), float(worst[i]), f, f))
    i, n = 0, len(frames)
    while i < n:
        if not over[i] or is_key[i]:
            i += 1
            continue
        j = i
        while j + 1 < n and over[j + 1] and not is_key[j + 1] and frames[j + 1] == frames[j] + 1:
            j += 1
        peak = i + int(np.argmax(worst[i:j + 1]))
        out.append(Flag("add_key", int(frames[peak]), str(names[peak]), float(worst[peak]),
                        int(frames[i]), int(frames[j])))
        i = j + 1
    out.sort(key=lambda fl: fl.frame)
    return out


def project_points(keys: KeyframeSet, frames: np.ndarray, camera: Camera, method: str = "slerp"):
    """The interpolated model's checked points at ``frames``: ``(F, P, 2)`` px and
    ``(F, P)`` in front of the camera."""
    skeleton = keys.skeleton
    motion = keys.interpolate(method, frames=np.asarray(frames, dtype=float))
    _, tf = forward_kinematics(skeleton, motion.root_positions, motion.rotations)
    cols = [skeleton.point_names.index(p) for _, p in CHECKED_POINTS]
    pts = skeleton.point_positions(tf)[:, cols]                  # (F, P, 3)
    front = camera.depth(pts.reshape(-1, 3)).reshape(pts.shape[:2]) > 0
    uv = camera.project(pts.reshape(-1, 3)).reshape(pts.shape[:2] + (2,))
    return uv, front


def check_against_video(keys: KeyframeSet, video=None, method: str = "slerp", *,
                        detections: Detections | None = None, threshold_px: float = DEFAULT_THRESHOLD_PX,
                        min_visibility: float = 0.5, camera: Camera | None = None,
                        progress: Progress | None = None) -> Check:
    """Where ``keys``' in-betweens (by ``method``) leave the person in ``video``.

    The tracker runs over the frames from the first key to the last
    (:func:`humocap.detect.store.track_video`, ``progress(done, total)``; returning False
    cancels) unless ``detections`` holds them (e.g. :func:`~humocap.detect.store.cached_detections`,
    which reopens the file beside the key file).  ``camera``: default the keys' own
    (``keys.camera``).  See the module documentation for what counts and what is flagged."""
    if not isinstance(keys, KeyframeSet):
        raise HumocapError(f"keys: expected a KeyframeSet, got {type(keys).__name__}")
    method = check_method(method)
    if isinstance(threshold_px, bool) or not isinstance(threshold_px, (int, float)) or not threshold_px > 0:
        raise HumocapError(f"threshold_px: expected a positive number of pixels, got {threshold_px!r}")
    if isinstance(min_visibility, bool) or not isinstance(min_visibility, (int, float)) \
            or not 0 <= min_visibility <= 1:
        raise HumocapError(f"min_visibility: expected a number in [0, 1], got {min_visibility!r}")
    if not keys.frames:
        raise HumocapError("keys: no keys to check; set some first")
    cam = _camera(keys, camera)
    key_frames = tuple(keys.frames)
    wanted = np.arange(key_frames[0], key_frames[-1] + 1)
    if detections is None:
        if video is None:
            raise HumocapError("video: expected the video (or detections=) to check against")
        detections = track_video(video, wanted, fps=keys.fps, progress=progress)
    elif not isinstance(detections, Detections):
        raise HumocapError(f"detections: expected Detections, got {type(detections).__name__}")
    expected = (keys.video or {}).get("fingerprint")
    if expected and detections.fingerprint and expected != detections.fingerprint:
        raise HumocapError(f"detections: of another video (fingerprint {detections.fingerprint}, the keys' "
                           f"video is {expected}); run the detector on this one")
    if detections.size is not None and tuple(detections.size) != cam.size:
        raise HumocapError(f"camera: {cam.size[0]}×{cam.size[1]} px, but the detections are of "
                           f"{detections.size[0]}×{detections.size[1]} frames; the keys' camera is at the "
                           "video's full size (Camera.scaled)")
    rows = np.array([detections.index(int(f)) for f in wanted], dtype=object)
    have = np.array([r is not None for r in rows], dtype=bool)
    if not have.any():
        raise HumocapError(f"detections: none of frames {wanted[0]}–{wanted[-1]} were tracked")
    frames = wanted[have]
    rows = rows[have].astype(np.int64)
    lm_idx = [i for i, _ in CHECKED_POINTS]
    landmarks = detections.landmarks[rows][:, lm_idx]             # (F, P, 2)
    visibility = detections.visibility[rows][:, lm_idx]           # (F, P)
    uv, front = project_points(keys, frames, cam, method)
    w, h = cam.size
    inside = ((landmarks[..., 0] >= -0.5) & (landmarks[..., 0] <= w - 0.5)
              & (landmarks[..., 1] >= -0.5) & (landmarks[..., 1] <= h - 0.5))
    counts = np.isfinite(landmarks).all(axis=2) & inside & front & (visibility >= min_visibility)
    with np.errstate(invalid="ignore"):
        error = np.where(counts, np.linalg.norm(uv - landmarks, axis=2), np.nan)
    weights = np.where(counts, visibility, 0.0)
    points = tuple(p for _, p in CHECKED_POINTS)
    check = Check(frames, points, error, weights, key_frames, method, float(threshold_px), [])
    worst, names = check.worst
    object.__setattr__(check, "flags", _flags(frames, key_frames, worst, names, float(threshold_px)))
    return check


def key_from_detections(keys: KeyframeSet, detections: Detections, frame: int, *, method: str = "slerp",
                        camera: Camera | None = None, min_visibility: float = 0.5,
                        init: Pose | None = None, rank_by_world: bool = True) -> PoseFit:
    """A pose for a key at ``frame`` from the stored detection there (the detector does not
    run again), as :func:`humocap.detect.propose` poses one
    (:func:`humocap.detect.propose.fit_landmarks`): with the frame's world landmarks (stored
    since the detections file's version 2), the first pose from them, which also ranks the
    depth branches; the landmarks weighted by visibility.  Without world landmarks (or
    with ``rank_by_world=False``), the fit starts from ``init`` (default: the interpolated
    pose there; with no keys yet, fit_pose's own start) and the neighbouring keys, at their
    times, rank the depth alternatives."""
    frame = keys.check_frame(frame)
    cam = _camera(keys, camera)
    row = detections.index(frame)
    if row is None or not np.isfinite(detections.landmarks[row]).all():
        raise HumocapError(f"frame {frame}: no detection stored there (no person found, or not tracked)")
    world = detections.world[row]
    world = world if np.isfinite(world).all() else None
    if init is None and keys.frames and (world is None or not rank_by_world):
        init = keys.interpolate(check_method(method), frames=[frame]).pose(0)
    before = [f for f in keys.frames if f < frame][-1:]
    after = [f for f in keys.frames if f > frame][:1]
    neighbours = [keys[f] for f in before + after]
    times = [(f - frame) / keys.fps for f in before + after]
    try:
        fit, _, _ = fit_landmarks(keys.skeleton, cam, detections.landmarks[row], detections.visibility[row], world,
                                  init=init, neighbours=neighbours or None, neighbour_times=times or None,
                                  rank_by_world=rank_by_world, min_visibility=min_visibility)
    except HumocapError as exc:
        raise HumocapError(f"frame {frame}: {exc}") from None
    return fit
