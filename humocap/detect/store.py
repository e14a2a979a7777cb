"""The detector's per-frame output of one video, kept beside the key file.

One job: :class:`Detections` (BlazePose's landmarks and visibility for a run of frames),
:func:`track_video` (the tracker over those frames, with progress and cancel), and the
detections file: :func:`save_detections`, :func:`load_detections`, and
:func:`cached_detections`, which reopens the file instead of rerunning the detector.

**The file** (``NAME.humocap.json`` → ``NAME.humocap-detections.npz``,
:func:`detections_path`) is a NumPy ``.npz`` with no object arrays (read with
``allow_pickle=False``), written atomically (:mod:`humocap.io.files`):

* ``meta``: a 0-d unicode array holding a JSON object: ``format`` =
  ``"humocap-detections"``, ``version`` (:data:`VERSION`), ``fingerprint`` (the video's,
  :attr:`humocap.video.VideoSource.fingerprint`), ``n_frames`` (the video's), ``size``
  (``[width, height]`` px), ``fps`` (the tracker's time step), ``smooth`` (its One-Euro
  smoothing), ``landmark_names`` (BlazePose's order);
* ``frames``: ``(N,)`` int64, increasing, each in ``0 <= frame < n_frames``;
* ``landmarks``: ``(N, 33, 2)`` float64, pixels (camera.py's pixel centres), NaN where
  the tracker found no person;
* ``visibility``: ``(N, 33)`` float64 in [0, 1], 0 where it found none;
* ``score``: ``(N,)`` float64, the pose's presence score, 0 where it found none;
* ``world``: ``(N, 33, 3)`` float64, the world landmarks (metres, hip-centred, the
  detector's camera axes: :mod:`humocap.detect.blazepose`), NaN where it found none or
  they are not known (version 2; they give a proposal its first 3D pose and rank its depth branches).

A file of another version, or of another video (fingerprint), is not an error of the file:
:func:`cached_detections` says why it reruns the detector and overwrites it.  A file that
is not such an ``.npz`` at all, or whose fields are wrong, raises
:class:`~humocap.errors.FileFormatError` naming the file and the field.
"""

from __future__ import annotations

import io
import json
import math
import os
import zipfile
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import FileFormatError, HumocapError
from ..io.files import atomic_write_bytes
from .blazepose import LANDMARK_NAMES

__all__ = ["Detections", "DetectionsCancelled", "FORMAT", "VERSION", "track_video", "detections_path",
           "save_detections", "load_detections", "cached_detections", "StaleDetections"]

FORMAT = "humocap-detections"
#: The detections file's version; a file of another version is rerun, not read.
VERSION = 2
_N = len(LANDMARK_NAMES)

#: ``progress(done, total)``; returning ``False`` stops the run.
Progress = Callable[[int, int], object]


class DetectionsCancelled(HumocapError):
    """The progress callback returned False: the run stopped.  ``.done`` frames were
    tracked; ``.partial`` holds their :class:`Detections`."""

    def __init__(self, message: str, partial: Detections):
        super().__init__(message)
        self.partial = partial
        self.done = len(partial)


class StaleDetections(HumocapError):
    """A detections file of another version or another video (not a malformed one)."""


@dataclass(frozen=True, eq=False)
class Detections:
    """BlazePose's landmarks for a run of a video's frames (see the module documentation
    for the arrays).  ``fingerprint``, ``n_frames`` and ``size`` describe the video."""

    frames: np.ndarray
    landmarks: np.ndarray
    visibility: np.ndarray
    score: np.ndarray
    fingerprint: str | None = None
    n_frames: int | None = None
    size: tuple[int, int] | None = None
    fps: float = 30.0
    smooth: bool = True
    world: np.ndarray | None = None

    def __post_init__(self) -> None:
        frames = np.asarray(self.frames)
        n = frames.shape[0] if frames.ndim == 1 else -1
        if self.world is None:
            object.__setattr__(self, "world", np.full((max(n, 0), _N, 3), np.nan))
        checks = (("frames", frames, (n,)), ("landmarks", self.landmarks, (n, _N, 2)),
                  ("visibility", self.visibility, (n, _N)), ("score", self.score, (n,)),
                  ("world", self.world, (n, _N, 3)))
        for name, a, shape in checks:
            if np.shape(a) != shape:
                raise HumocapError(f"{name}: expected shape {shape}, got {np.shape(a)}")
        if frames.size and (not np.issubdtype(frames.dtype, np.integer) or np.any(np.diff(frames) <= 0)
                            or frames[0] < 0):
            raise HumocapError("frames: expected increasing frame indices >= 0")
        for name in ("frames", "landmarks", "visibility", "score", "world"):
            a = np.array(getattr(self, name), dtype=np.int64 if name == "frames" else np.float64)
            a.setflags(write=False)
            object.__setattr__(self, name, a)

    def __len__(self) -> int:
        return len(self.frames)

    @property
    def found(self) -> np.ndarray:
        """``(N,)`` bool: a person was found in the frame."""
        return np.isfinite(self.landmarks).all(axis=(1, 2))

    def index(self, frame: int) -> int | None:
        """The row of ``frame``, or None when it was not tracked."""
        i = int(np.searchsorted(self.frames, frame))
        return i if i < len(self.frames) and self.frames[i] == frame else None

    def covers(self, frames: Iterable[int]) -> bool:
        return all(self.index(int(f)) is not None for f in frames)

    def to_dict(self) -> dict:
        """The file's ``meta`` object."""
        return {"format": FORMAT, "version": VERSION, "fingerprint": self.fingerprint,
                "n_frames": self.n_frames, "size": None if self.size is None else list(self.size),
                "fps": self.fps, "smooth": self.smooth, "landmark_names": list(LANDMARK_NAMES)}


# ----------------------------------------------------------------------------- running
def _video_fingerprint(video) -> str | None:
    fp = getattr(video, "fingerprint", None)
    return fp() if callable(fp) else fp


def track_video(video, frames: Iterable[int] | None = None, *, fps: float = 30.0, smooth: bool = True,
                progress: Progress | None = None, tracker=None, models=None) -> Detections:
    """The tracker (:class:`humocap.detect.PoseTracker`) over ``frames`` of ``video`` (a
    :class:`humocap.video.VideoSource`, or anything with ``frames(indices)``, ``len`` and
    ``fingerprint``), in order; default every frame.  ``fps``: the tracker's time step
    (its One-Euro filter depends on it).

    ``progress(done, total)`` is called after each frame; when it returns ``False`` the run
    stops with :class:`DetectionsCancelled` (holding the frames done).  ``models``: the folder
    of the model files (default :func:`humocap.detect.models_dir`)."""
    if progress is not None and not callable(progress):
        raise HumocapError(f"progress: expected a callable or None, got {progress!r}")
    n_video = len(video)
    order = list(range(n_video)) if frames is None else sorted({int(f) for f in frames})
    if order and (order[0] < 0 or order[-1] >= n_video):
        raise HumocapError(f"frames: expected frames 0 to {n_video - 1} of the video, got {order[0]}–{order[-1]}")
    if tracker is None:
        from .track import PoseTracker
        tracker = PoseTracker(fps=fps, smooth=smooth, models_dir=models)
    total = len(order)
    landmarks = np.full((total, _N, 2), np.nan)
    visibility = np.zeros((total, _N))
    score = np.zeros(total)
    world = np.full((total, _N, 3), np.nan)
    size = None
    fingerprint = _video_fingerprint(video)

    def result(n: int) -> Detections:
        return Detections(np.array(order[:n], dtype=np.int64), landmarks[:n], visibility[:n], score[:n],
                          fingerprint, n_video, size, float(fps), bool(smooth), world[:n])

    previous = None
    for done, (f, image) in enumerate(zip(order, video.frames(order)), start=1):
        if size is None:
            size = (int(image.shape[1]), int(image.shape[0]))
        if previous is not None and f != previous + 1:
            tracker.reset()                    # a gap: the region of the last frame is no guide
        previous = f
        found = tracker(image, f / fps)
        if found is not None:
            landmarks[done - 1] = found.landmarks
            visibility[done - 1] = found.visibility
            score[done - 1] = found.score
            world[done - 1] = found.world
        if progress is not None and progress(done, total) is False:
            raise DetectionsCancelled(f"stopped after {done} of {total} frames", result(done))
    return result(total)


# ----------------------------------------------------------------------------- the file
def detections_path(key_path: str | os.PathLike) -> Path:
    """The detections file beside key file ``key_path``: ``NAME.humocap.json`` →
    ``NAME.humocap-detections.npz`` (any other name: ``+ .detections.npz``)."""
    p = Path(key_path)
    if p.name.endswith(".humocap.json"):
        return p.with_name(p.name[: -len(".humocap.json")] + ".humocap-detections.npz")
    return p.with_name(p.name + ".detections.npz")


def save_detections(detections: Detections, path: str | os.PathLike) -> Path:
    """Write ``detections`` to ``path`` atomically (the module's format); returns the path."""
    if not isinstance(detections, Detections):
        raise HumocapError(f"detections: expected Detections, got {type(detections).__name__}")
    buffer = io.BytesIO()
    np.savez(buffer, meta=np.array(json.dumps(detections.to_dict())), frames=detections.frames,
             landmarks=detections.landmarks, visibility=detections.visibility, score=detections.score,
             world=detections.world)
    atomic_write_bytes(path, buffer.getvalue())
    return Path(path)


def _meta(path: Path, archive) -> dict:
    if "meta" not in archive.files:
        raise FileFormatError(path, "expected a 'meta' array (is this a humocap detections file?)", field="meta")
    raw = archive["meta"]
    if raw.shape != () or raw.dtype.kind != "U":
        raise FileFormatError(path, f"expected a 0-d text array, got {raw.dtype} of shape {raw.shape}", field="meta")
    try:
        meta = json.loads(str(raw))
    except json.JSONDecodeError as exc:
        raise FileFormatError(path, f"expected a JSON object: {exc}", field="meta") from None
    if not isinstance(meta, dict):
        raise FileFormatError(path, f"expected a JSON object, got {type(meta).__name__}", field="meta")
    if meta.get("format") != FORMAT:
        raise FileFormatError(path, f"expected {FORMAT!r}, got {meta.get('format')!r}", field="meta.format")
    version = meta.get("version")
    if isinstance(version, bool) or not isinstance(version, int):
        raise FileFormatError(path, f"expected a whole number, got {version!r}", field="meta.version")
    return meta


def _array(path: Path, archive, name: str, shape: tuple, kind: str) -> np.ndarray:
    if name not in archive.files:
        raise FileFormatError(path, f"expected an array of shape {shape}, missing", field=name)
    try:
        a = archive[name]
    except ValueError as exc:          # an object array (allow_pickle=False) or a torn one
        raise FileFormatError(path, f"expected a numeric array, not readable: {exc}", field=name) from None
    if a.dtype.kind not in kind:
        raise FileFormatError(path, f"expected a numeric array of kind {kind!r}, got {a.dtype}", field=name)
    if a.shape != shape:
        raise FileFormatError(path, f"expected shape {shape}, got {a.shape}", field=name)
    return a


def load_detections(path: str | os.PathLike, *, fingerprint: str | None = None) -> Detections:
    """Read a detections file.  :class:`StaleDetections` when it is of another
    :data:`VERSION` or (given ``fingerprint``) another video; FileFormatError naming the
    field when it is malformed."""
    path = Path(path)
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise HumocapError(f"{path}: no detections file here") from None
    try:
        archive = np.load(io.BytesIO(data), allow_pickle=False)
    except (ValueError, OSError, zipfile.BadZipFile, EOFError) as exc:
        raise FileFormatError(path, f"expected a NumPy .npz archive: {exc}") from None
    if not isinstance(archive, np.lib.npyio.NpzFile):
        raise FileFormatError(path, "expected a NumPy .npz archive, got a single array")
    with archive:
        try:
            meta = _meta(path, archive)
            if meta["version"] != VERSION:
                raise StaleDetections(f"{path}: detections file version {meta['version']}, this humocap "
                                      f"reads version {VERSION}")
            if fingerprint is not None and meta.get("fingerprint") != fingerprint:
                raise StaleDetections(f"{path}: the detections are of another video (fingerprint "
                                      f"{meta.get('fingerprint')}, this video's is {fingerprint})")
            if meta.get("landmark_names") != list(LANDMARK_NAMES):
                raise FileFormatError(path, f"expected BlazePose's {_N} landmark names in order",
                                      field="meta.landmark_names")
            n_video = meta.get("n_frames")
            if n_video is not None and (isinstance(n_video, bool) or not isinstance(n_video, int) or n_video < 1):
                raise FileFormatError(path, f"expected a positive whole number or null, got {n_video!r}",
                                      field="meta.n_frames")
            size = meta.get("size")
            if size is not None and not (isinstance(size, list) and len(size) == 2
                                         and all(isinstance(s, int) and s > 0 for s in size)):
                raise FileFormatError(path, f"expected [width, height] px or null, got {size!r}", field="meta.size")
            fps = meta.get("fps")
            if isinstance(fps, bool) or not isinstance(fps, (int, float)) or not math.isfinite(fps) or fps <= 0:
                raise FileFormatError(path, f"expected a positive number, got {fps!r}", field="meta.fps")
            if not isinstance(meta.get("smooth"), bool):
                raise FileFormatError(path, f"expected true or false, got {meta.get('smooth')!r}", field="meta.smooth")
            if "frames" not in archive.files:
                raise FileFormatError(path, "expected an array of frame indices, missing", field="frames")
            n = archive["frames"].shape[0] if archive["frames"].ndim == 1 else -1
            frames = _array(path, archive, "frames", (n,), "iu")
            landmarks = _array(path, archive, "landmarks", (n, _N, 2), "f")
            visibility = _array(path, archive, "visibility", (n, _N), "f")
            score = _array(path, archive, "score", (n,), "f")
            world = _array(path, archive, "world", (n, _N, 3), "f")
        except (ValueError, zipfile.BadZipFile, OSError) as exc:
            if isinstance(exc, HumocapError):
                raise
            raise FileFormatError(path, f"expected a readable .npz archive: {exc}") from None
    if n and (np.any(np.diff(frames) <= 0) or frames[0] < 0 or (n_video is not None and frames[-1] >= n_video)):
        raise FileFormatError(path, "expected increasing frame indices within the video", field="frames")
    found = np.isfinite(landmarks).all(axis=(1, 2))
    if np.any(~found & np.isfinite(landmarks).any(axis=(1, 2))):
        raise FileFormatError(path, "expected each frame's landmarks all finite, or all NaN (no person)",
                              field="landmarks")
    if not (np.all((visibility >= 0) & (visibility <= 1))):
        raise FileFormatError(path, "expected values in [0, 1]", field="visibility")
    if not np.all(np.isfinite(score)):
        raise FileFormatError(path, "expected finite values", field="score")
    known = np.isfinite(world).all(axis=(1, 2))
    if np.any(~known & np.isfinite(world).any(axis=(1, 2))) or np.any(known & ~found):
        raise FileFormatError(path, "expected each frame's world landmarks all finite or all NaN, and NaN "
                              "where the frame has no landmarks", field="world")
    return Detections(frames.astype(np.int64), landmarks, visibility, score, meta.get("fingerprint"), n_video,
                      None if size is None else (size[0], size[1]), float(fps), meta["smooth"], world)


def cached_detections(video, path: str | os.PathLike, frames: Iterable[int] | None = None, *,
                      fps: float = 30.0, smooth: bool = True, progress: Progress | None = None,
                      say: Callable[[str], object] | None = print, models=None) -> Detections:
    """The detections of ``frames`` of ``video`` from the file at ``path`` when it holds
    them for this video (same fingerprint and version, the frames covered, the same tracker
    settings); otherwise the tracker runs (:func:`track_video`) and the file is written.

    ``say(message)`` is told why the detector reruns (another version, another video, frames
    not covered); None keeps quiet.  A malformed file raises FileFormatError (delete it to
    rerun).  ``path``: the detections file (:func:`detections_path` of the key file);
    ``models``: the model files' folder for the tracker."""
    path = Path(path)
    wanted = list(range(len(video))) if frames is None else sorted({int(f) for f in frames})
    fingerprint = _video_fingerprint(video)
    why = None
    if path.exists():
        try:
            found = load_detections(path, fingerprint=fingerprint)
        except StaleDetections as exc:
            why = f"{exc}: running the detector again"
        else:
            if not found.covers(wanted):
                why = f"{path}: the detections do not cover frames {wanted[0]}–{wanted[-1]}: running the detector again"
            elif found.fps != float(fps) or found.smooth != bool(smooth):
                why = f"{path}: the detections were made with other tracker settings: running the detector again"
            else:
                return found
    if why is not None and say is not None:
        say(why)
    fresh = track_video(video, wanted, fps=fps, smooth=smooth, progress=progress, models=models)
    save_detections(fresh, path)
    return fresh
