"""A camera rig: named calibrated cameras and their synchronised videos.

One job: put a calibration (:mod:`humocap.calibration`) and one :class:`~humocap.video.
VideoSource` per camera together, with a per-camera frame offset for clips that start
apart, and check that they fit: every camera has a video and every video a camera, the
same frame rate, the same number of frames once offset, and images of the calibrated size.

Conventions: the rig's frame ``i`` is frame ``i + offsets[name]`` of each camera's clip
(offsets are whole frames >= 0, so a clip that started earlier has the larger offset);
frames are RGB ``uint8`` ``(height, width, 3)`` as :mod:`humocap.video` gives them.

The offsets are given, or estimated from the views' detections by :func:`estimate_offsets`
(:meth:`Rig.estimate_offsets`): **motion cross-correlation**.  Per view, the vertical image
speed of every landmark (``dv/dt``, pixels per frame; landmarks below a visibility are
left out) is centred per landmark and scaled by the view's RMS speed, so that a near and a
far camera weigh alike; then for each whole lag within ``max_lag`` the normalised
correlation of the view with the reference view is summed over every landmark and frame
both saw, and the best lag wins (optionally refined to a fraction of a frame by a parabola
through the peak).  It needs upright cameras (the image's up is roughly the world's up in
every view, so a body rising moves up in all of them; not for a camera rolled by 90° or
more) and motion with vertical changes (a walk, a jump, a squat; not a person standing
still).  The audio is not used (the shared clips have none, and a clap needs one).  On the
shared four-camera clip the views come out within 2 frames of each other, as the head's
height does (tests/test_rig.py, tests/test_rig_offsets.py).
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping
from dataclasses import dataclass
from numbers import Integral
from pathlib import Path
from typing import Any

import numpy as np

from . import calibration
from .camera import Camera
from .errors import FileFormatError, HumocapError
from .io.rigkeys import KeyRig, RigKeyframeSet
from .video import VideoSource

__all__ = ["Rig", "OffsetEstimate", "estimate_offsets"]

_FITS = ("exact", "letterbox")
_FPS_RTOL = 1e-6


class Rig:
    """Named cameras with their synchronised videos.

    Parameters
    ----------
    cameras : dict of str to Camera, or a path
        The calibration, or a calibration file for :func:`humocap.calibration.load`.
    videos : dict of str to path or VideoSource
        Per camera name, its clip (a file or an image folder) or an open source.  Sources
        opened here are closed by :meth:`close`; sources passed in are the caller's.
    offsets : dict of str to int, optional
        Per camera, the clip's frame that is the rig's frame 0 (default 0 for each).
    fit : {"exact", "letterbox"}
        What to do when a video's size differs from its camera's: ``"exact"`` (default)
        refuses; ``"letterbox"`` takes the video as the calibrated image scaled to fit and
        centred between black bars (:meth:`~humocap.camera.Camera.letterboxed`), as in the
        shared Pose2Sim clip, whose cam01 and cam02 were re-encoded at 1080 × 1920 from a
        1088 × 1920 calibration.
    strict : bool
        Refuse clips whose lengths differ once offset (default); False keeps the frames all
        of them have.

    Attributes
    ----------
    cameras : dict of str to Camera
        Fitted to the videos' sizes, in the videos' order.
    videos : dict of str to VideoSource
    offsets : dict of str to int
    fps : float
    calibration_path : pathlib.Path or None

    Raises
    ------
    humocap.errors.FileFormatError
        Naming the video file and the camera: another frame rate, another length, another
        image size; or naming the calibration file and the camera it lacks.
    humocap.errors.HumocapError
        For a bad offset or argument.
    """

    def __init__(self, cameras: Mapping[str, Camera] | str | os.PathLike,
                 videos: Mapping[str, str | os.PathLike | VideoSource],
                 offsets: Mapping[str, int] | None = None, *, fit: str = "exact", strict: bool = True):
        if fit not in _FITS:
            raise HumocapError(f"fit: expected one of {', '.join(_FITS)}, got {fit!r}")
        if not isinstance(videos, Mapping) or not videos:
            raise HumocapError("videos: expected a non-empty dict of camera name to video")
        names = list(videos)
        self.calibration_path: Path | None = None
        if isinstance(cameras, (str, os.PathLike)):
            self.calibration_path = Path(cameras)
            cams = calibration.load(self.calibration_path, expect=names)
        elif isinstance(cameras, Mapping):
            cams = dict(cameras)
            for name in names:
                if name not in cams:
                    raise HumocapError(f"cameras: no camera {name!r} for its video (the calibration has "
                                       f"{', '.join(map(str, cams)) or 'none'})")
        else:
            raise HumocapError(f"cameras: expected a dict of Camera or a calibration file, got "
                               f"{type(cameras).__name__}")
        self.offsets = self._offsets(offsets, names)
        self._owned: list[VideoSource] = []
        self.videos: dict[str, VideoSource] = {}
        try:
            for name in names:
                self.videos[name] = self._open(name, videos[name])
            self.cameras = {name: self._fit(name, cams[name], fit) for name in names}
            self.fps = self._check_fps(names)
            self._length = self._check_lengths(names, strict)
        except BaseException:
            self.close()
            raise

    # --------------------------------------------------------------- checks
    @staticmethod
    def _offsets(offsets: Mapping[str, int] | None, names: list[str]) -> dict[str, int]:
        out = {name: 0 for name in names}
        for name, value in (offsets or {}).items():
            if name not in out:
                raise HumocapError(f"offsets: {name!r} is not one of the rig's cameras ({', '.join(names)})")
            if isinstance(value, bool) or not isinstance(value, (Integral, np.integer)) or value < 0:
                raise HumocapError(f"offsets[{name!r}]: expected a whole number of frames >= 0, got {value!r}")
            out[name] = int(value)
        return out

    def _open(self, name: str, video: str | os.PathLike | VideoSource) -> VideoSource:
        if isinstance(video, VideoSource):
            return video
        if not isinstance(video, (str, os.PathLike)):
            raise HumocapError(f"videos[{name!r}]: expected a path or a VideoSource, got {type(video).__name__}")
        try:
            src = VideoSource(video)
        except FileNotFoundError as exc:
            raise FileNotFoundError(f"camera {name!r}: {exc}") from None
        except FileFormatError as exc:
            raise FileFormatError(exc.path, f"camera {name!r}: {exc.reason}", field=name) from None
        self._owned.append(src)
        return src

    def _fit(self, name: str, camera: Camera, fit: str) -> Camera:
        if not isinstance(camera, Camera):
            raise HumocapError(f"cameras[{name!r}]: expected a Camera, got {type(camera).__name__}")
        src = self.videos[name]
        if camera.size == src.size:
            return camera
        if fit == "letterbox":
            return camera.letterboxed(*src.size)
        where = f" in {self.calibration_path}" if self.calibration_path else ""
        raise FileFormatError(src.path, f"camera {name!r}: mismatched image sizes: the video is "
                              f"{src.size[0]}x{src.size[1]} but the calibration{where} is {camera.width}x"
                              f"{camera.height} (fit='letterbox' takes a scaled, letterboxed copy)", field=name)

    def _check_fps(self, names: list[str]) -> float:
        first = self.videos[names[0]]
        for name in names[1:]:
            src = self.videos[name]
            if not math.isclose(src.fps, first.fps, rel_tol=_FPS_RTOL):
                raise FileFormatError(src.path, f"camera {name!r}: {src.fps:g} frames/s, but camera "
                                      f"{names[0]!r} ({first.path.name}) has {first.fps:g}", field=name)
        return float(first.fps)

    def _check_lengths(self, names: list[str], strict: bool) -> int:
        usable = {}
        for name in names:
            src = self.videos[name]
            src.wait_count()
            usable[name] = len(src) - self.offsets[name]
            if usable[name] < 1:
                raise FileFormatError(src.path, f"camera {name!r}: offset {self.offsets[name]} is past the clip's "
                                      f"{len(src)} frames", field=name)
        first = names[0]
        if strict:
            for name in names[1:]:
                if usable[name] != usable[first]:
                    src = self.videos[name]
                    raise FileFormatError(src.path, f"camera {name!r}: {usable[name]} frames from offset "
                                          f"{self.offsets[name]} ({len(src)} in all), but camera {first!r} "
                                          f"({self.videos[first].path.name}) has {usable[first]} from offset "
                                          f"{self.offsets[first]} (strict=False keeps the frames all have)",
                                          field=name)
        return min(usable.values())

    # --------------------------------------------------------------- key files
    def key_rig(self) -> KeyRig:
        """This rig as a key file records it (:class:`humocap.io.rigkeys.KeyRig`): each
        camera (fitted to its video), its video (``{"path", "fingerprint"}``) and offset,
        and the calibration file's path.  ``RigKeyframeSet(skeleton, rig.fps, len(rig),
        rig=rig.key_rig())`` starts keys on it."""
        return KeyRig.of(self.cameras, {n: {"path": str(src.path), "fingerprint": src.fingerprint}
                                        for n, src in self.videos.items()}, self.offsets,
                         None if self.calibration_path is None else str(self.calibration_path))

    @classmethod
    def from_key_rig(cls, rig: KeyRig, *, root: str | os.PathLike | None = None,
                     videos: Mapping[str, str | os.PathLike | VideoSource] | None = None,
                     strict: bool = True, check_fingerprints: bool = True) -> Rig:
        """Reopen the videos of a key file's rig (:attr:`RigKeyframeSet.rig`).

        Each camera's video is ``videos[name]`` if given, else the path the key file
        recorded: a relative one is looked for beside the key file (``root``, its folder)
        first, then from the current folder.  The cameras and offsets are the file's.

        Raises
        ------
        humocap.errors.FileFormatError
            Naming the video file and the camera: no video recorded for it, another video
            than the one recorded (its fingerprint; ``check_fingerprints=False`` skips this),
            another image size than its camera's, frame rate or length (as :class:`Rig`).
        FileNotFoundError
            Naming the camera, for a video that is not there.
        """
        if not isinstance(rig, KeyRig):
            raise HumocapError(f"rig: expected a humocap.io.rigkeys.KeyRig, got {type(rig).__name__}")
        given = dict(videos or {})
        unknown = [n for n in given if n not in rig.names]
        if unknown:
            raise HumocapError(f"videos: {unknown[0]!r} is not one of the rig's cameras ({', '.join(rig.names)})")
        chosen: dict[str, str | os.PathLike | VideoSource] = {}
        for view in rig.views:
            if view.name in given:
                chosen[view.name] = given[view.name]
                continue
            path = (view.video or {}).get("path")
            if not isinstance(path, str) or not path:
                raise FileFormatError(root or "<key file>", f"camera {view.name!r}: the key file records no video for "
                                      "it; pass videos={name: path}", field=view.name)
            p = Path(path)
            if not p.is_absolute() and root is not None and (Path(root) / p).exists():
                p = Path(root) / p
            chosen[view.name] = p
        out = cls(rig.cameras, chosen, rig.offsets, strict=strict)
        try:
            if check_fingerprints:
                for view in rig.views:
                    want = (view.video or {}).get("fingerprint")
                    src = out.videos[view.name]
                    if want and view.name not in given and src.fingerprint != want:
                        raise FileFormatError(src.path, f"camera {view.name!r}: another video than the key file's "
                                              f"(fingerprint {src.fingerprint}, the file recorded {want}); "
                                              "check_fingerprints=False opens it anyway", field=view.name)
        except BaseException:
            out.close()
            raise
        return out

    @classmethod
    def from_keys(cls, keys: RigKeyframeSet, path: str | os.PathLike | None = None, **kwargs) -> Rig:
        """The rig of a rig key file's keys (``path``: the key file, whose folder relative
        video paths are looked for in), checked against the keys' frame rate; ``kwargs`` as
        :meth:`from_key_rig`."""
        if not isinstance(keys, RigKeyframeSet):
            raise HumocapError(f"keys: expected the keys of a key file with a rig (a RigKeyframeSet), got "
                               f"{type(keys).__name__}")
        root = None if path is None else Path(path).parent
        out = cls.from_key_rig(keys.rig, root=root, **kwargs)
        if not math.isclose(out.fps, keys.fps, rel_tol=_FPS_RTOL):
            name = out.names[0]
            src = out.videos[name]
            out.close()
            raise FileFormatError(src.path, f"camera {name!r}: {src.fps:g} frames/s, but the key file "
                                  f"{path or ''} has {keys.fps:g}", field=name)
        return out

    # --------------------------------------------------------------- frames
    @property
    def names(self) -> list[str]:
        """The cameras' names, in order."""
        return list(self.videos)

    def __len__(self) -> int:
        return self._length

    def clip_frame(self, name: str, i: int) -> int:
        """The frame of camera ``name``'s clip that is the rig's frame ``i``."""
        if name not in self.videos:
            raise HumocapError(f"name: {name!r} is not one of the rig's cameras ({', '.join(self.names)})")
        if isinstance(i, bool) or not isinstance(i, (Integral, np.integer)):
            raise HumocapError(f"frame: expected an integer index, got {i!r}")
        if not 0 <= i < self._length:
            raise IndexError(f"frame {i} is out of range: the rig has {self._length} frames")
        return int(i) + self.offsets[name]

    def frame(self, name: str, i: int) -> np.ndarray:
        """Camera ``name``'s image at the rig's frame ``i`` (RGB, read-only)."""
        k = self.clip_frame(name, i)
        return self.videos[name].frame(k)

    def frames(self, i: int) -> dict[str, np.ndarray]:
        """Every camera's image at the rig's frame ``i``."""
        return {name: self.frame(name, i) for name in self.videos}

    def views(self, targets: Mapping[str, object], weights: Mapping[str, object] | None = None) -> dict:
        """The cameras with their targets for one pose on several views:
        ``humocap.fit.fit_pose(skeleton, rig.views({"cam01": t1, "cam03": t3}))``.

        ``targets`` maps camera name → that view's targets (its own pixels, as
        :func:`~humocap.fit.fit_pose` takes them); ``weights`` likewise, optional.  Returns
        name → ``(camera, targets)`` or ``(camera, targets, weights)``, in the rig's order
        (cameras without targets left out).  Raises :class:`HumocapError` naming an
        unknown camera."""
        if not isinstance(targets, Mapping):
            raise HumocapError(f"targets: expected a dict of camera name to targets, got {type(targets).__name__}")
        weights = {} if weights is None else weights
        for what, given in (("targets", targets), ("weights", weights)):
            for n in given:
                if n not in self.cameras:
                    raise HumocapError(f"{what}: {n!r} is not one of the rig's cameras ({', '.join(self.names)})")
        return {n: (self.cameras[n], targets[n]) + ((weights[n],) if n in weights else ())
                for n in self.names if n in targets}

    # --------------------------------------------------------------- detection
    def track(self, *, smooth: bool = True, models_dir: str | os.PathLike | None = None,
              names: list[str] | None = None) -> dict[str, np.ndarray]:
        """BlazePose's landmarks in every view, frame by frame (:class:`humocap.detect.PoseTracker`,
        one per camera; needs the ``detect`` extra and its models).

        Returns, per camera (``names``, default all), an array ``(frames, 33, 3)`` of
        ``(u, v, visibility)`` in that camera's pixels and :data:`humocap.detect.LANDMARK_NAMES`
        order, NaN where the tracker found no one: the input of
        :func:`humocap.triangulation.triangulate_landmarks`.  About 0.2 s a frame and view on
        one core."""
        from .detect import LANDMARK_NAMES, PoseTracker  # the detector is an optional extra

        wanted = self.names if names is None else list(names)
        for n in wanted:
            if n not in self.videos:
                raise HumocapError(f"names: {n!r} is not one of the rig's cameras ({', '.join(self.names)})")
        out = {}
        for n in wanted:
            tracker = PoseTracker(fps=self.fps, smooth=smooth, models_dir=models_dir)
            rows = np.full((len(self), len(LANDMARK_NAMES), 3), np.nan)
            for i in range(len(self)):
                found = tracker(self.frame(n, i))
                if found is not None:
                    rows[i, :, :2], rows[i, :, 2] = found.landmarks, found.visibility
            out[n] = rows
        return out

    def estimate_offsets(self, points: Mapping[str, Any] | None = None, **options: Any) -> OffsetEstimate:
        """The offsets that line this rig's clips up (:func:`estimate_offsets`), from
        ``points`` per camera in the rig's frames (default :meth:`track`: BlazePose in every
        view, slow), added to the rig's own: ``Rig(cameras, videos, estimate.offsets)``
        is the rig lined up."""
        if points is None:
            points = self.track()
        unknown = [n for n in points if n not in self.videos]
        if unknown:
            raise HumocapError(f"points: {unknown[0]!r} is not one of the rig's cameras ({', '.join(self.names)})")
        found = estimate_offsets(points, **options)
        total = {n: self.offsets[n] + found.offsets[n] for n in found.offsets}
        low = min(total.values())
        return OffsetEstimate({n: v - low for n, v in total.items()}, found.lags, found.correlation,
                              found.reference, found.frames)

    def close(self) -> None:
        """Close the sources the rig opened."""
        for src in self._owned:
            src.close()
        self._owned.clear()

    def __enter__(self) -> Rig:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __repr__(self) -> str:
        return f"Rig({', '.join(self.names)}; {len(self)} frames at {self.fps:g} fps)"


# ----------------------------------------------------------------------------- offsets
@dataclass(frozen=True)
class OffsetEstimate:
    """What :func:`estimate_offsets` found.

    Attributes
    ----------
    offsets : dict of str to int
        Per camera, whole frames >= 0 for :class:`Rig` (the smallest is 0).
    lags : dict of str to float
        Per camera, how many frames its clip runs behind the reference's: its frame
        ``t + lag`` shows the reference's frame ``t`` (0 for the reference; a fraction with
        ``subframe=True``).
    correlation : dict of str to float
        The normalised correlation at the chosen lag (1 for the reference): near 1, the
        views' motion agrees; below about 0.3, the estimate is not to be trusted.
    reference : str
    frames : dict of str to int
        Per camera, the frames whose points were used (seen at both ends of a step).
    """

    offsets: dict[str, int]
    lags: dict[str, float]
    correlation: dict[str, float]
    reference: str
    frames: dict[str, int]

    def __str__(self) -> str:
        return "; ".join(f"{n}: offset {self.offsets[n]} (lag {self.lags[n]:+.2f}, r = {self.correlation[n]:.2f})"
                         for n in self.offsets)


def _track_array(name: str, value: Any, min_visibility: float) -> np.ndarray:
    """One view's points as ``(frames, points)`` vertical pixels, NaN where not seen."""
    if hasattr(value, "landmarks") and hasattr(value, "frames"):        # humocap.detect.Detections
        frames = np.asarray(value.frames, dtype=np.int64)
        n = int(frames.max()) + 1 if frames.size else 0
        a = np.full((n,) + np.shape(value.landmarks)[1:-1] + (3,), np.nan)
        a[frames, ..., :2] = value.landmarks
        a[frames, ..., 2] = value.visibility
    else:
        try:
            a = np.array(value, dtype=np.float64)
        except (TypeError, ValueError):
            raise HumocapError(f"points[{name!r}]: expected an array (frames, points, 2 or 3) of pixels "
                               f"(u, v[, visibility]) or Detections, got {type(value).__name__}") from None
    if a.ndim == 2 and a.shape[-1] in (2, 3):
        a = a[:, None, :]                                              # one point per frame
    if a.ndim != 3 or a.shape[-1] not in (2, 3):
        raise HumocapError(f"points[{name!r}]: expected shape (frames, points, 2 or 3), got {a.shape}")
    v = a[..., 1].copy()
    if a.shape[-1] == 3:
        with np.errstate(invalid="ignore"):
            v[~(a[..., 2] >= min_visibility)] = np.nan
    v[~np.isfinite(v)] = np.nan
    return v


def _smoothed(v: np.ndarray, window: int) -> np.ndarray:
    """A centred moving average over ``window`` frames (odd); NaN where the window is not
    all seen.  The detector's jitter differs from view to view; the motion does not."""
    if window <= 1:
        return v
    seen = np.isfinite(v)
    zero = np.zeros((1,) + v.shape[1:])
    total = np.cumsum(np.concatenate([zero, np.where(seen, v, 0.0)]), axis=0)
    count = np.cumsum(np.concatenate([zero, seen.astype(float)]), axis=0)
    out = np.full(v.shape, np.nan)
    if len(v) >= window:
        sums, n = total[window:] - total[:-window], count[window:] - count[:-window]
        h = window // 2
        out[h:h + len(sums)] = np.where(n == window, sums / window, np.nan)
    return out


def _speed(name: str, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Vertical speed per frame step, centred per point and scaled by the view's RMS."""
    dv = np.diff(v, axis=0)
    seen = np.isfinite(dv)
    if seen.sum() < 3:
        raise HumocapError(f"points[{name!r}]: fewer than 3 frame steps where a point was seen in both frames; "
                           "nothing to line up")
    with np.errstate(invalid="ignore"):
        counts = seen.sum(axis=0)
        means = np.where(counts > 0, np.nansum(dv, axis=0) / np.maximum(counts, 1), 0.0)
        dv = dv - means
        rms = math.sqrt(float(np.nanmean(dv ** 2)))
    if not rms > 0:
        raise HumocapError(f"points[{name!r}]: the points do not move; nothing to line up")
    return np.where(seen, dv / rms, 0.0), seen


def _correlation(a, sa, b, sb, lag: int, min_steps: int) -> float:
    """Normalised correlation of b's step ``t + lag`` with a's step ``t``."""
    t0, t1 = max(0, -lag), min(len(a), len(b) - lag)
    if t1 - t0 < min_steps:
        return -np.inf
    x, y = a[t0:t1], b[t0 + lag:t1 + lag]
    both = sa[t0:t1] & sb[t0 + lag:t1 + lag]
    if both.any(axis=1).sum() < min_steps:
        return -np.inf
    x, y = np.where(both, x, 0.0), np.where(both, y, 0.0)
    den = math.sqrt(float((x * x).sum()) * float((y * y).sum()))
    return float((x * y).sum()) / den if den > 0 else -np.inf


def estimate_offsets(points: Mapping[str, Any], *, reference: str | None = None, max_lag: int | None = None,
                     subframe: bool = False, min_visibility: float = 0.5, smooth: int = 5) -> OffsetEstimate:
    """The frame offsets of views that saw the same motion, by motion cross-correlation
    (see the module documentation for the method and what it needs).

    Parameters
    ----------
    points : dict of str to array or Detections
        Per camera, its points frame by frame: an array ``(frames, points, 2)`` of pixels
        ``(u, v)`` or ``(frames, points, 3)`` with a visibility (e.g. :meth:`Rig.track`'s
        BlazePose landmarks), NaN where not seen; ``(frames, 2)`` for one point; or a
        :class:`humocap.detect.Detections` (its frames, landmarks and visibility).  The
        points must be the same ones in every view (same order).
    reference : str, optional
        The view the others are measured against (default the first).
    max_lag : int, optional
        The largest lag tried, frames (default a third of the shortest clip).
    subframe : bool
        Also give the lags to a fraction of a frame (a parabola through the peak); the
        offsets stay whole frames.
    min_visibility : float
        Points of lower visibility are left out.
    smooth : int
        The points' image rows are first averaged over this many frames (odd; 1: not),
        which takes out the detector's frame-to-frame jitter: on the shared clip it moves
        cam02's estimate from 17 frames off to within 1.

    Returns
    -------
    OffsetEstimate

    Raises
    ------
    humocap.errors.HumocapError
        Naming the camera: fewer than two views, a shape that is not points, a view whose
        points were never seen in two frames running or do not move, a clip too short
        for ``max_lag``, or points that do not match the reference's.

    Examples
    --------
    >>> t = np.arange(120)
    >>> head = 300 + 40 * np.sin(t / 6.0) + 15 * np.sin(t / 2.3)      # a bobbing head's image row
    >>> est = estimate_offsets({"a": np.c_[0 * t, head][5:], "b": np.c_[0 * t, 2 * head + 7]})
    >>> est.offsets, est.lags["b"]                     # b started 5 frames before a
    ({'a': 0, 'b': 5}, 5.0)
    """
    if not isinstance(points, Mapping) or len(points) < 2:
        raise HumocapError("points: expected a dict of at least two cameras' points")
    names = list(points)
    ref = names[0] if reference is None else reference
    if ref not in points:
        raise HumocapError(f"reference: {ref!r} is not one of the cameras ({', '.join(names)})")
    if isinstance(min_visibility, bool) or not isinstance(min_visibility, (int, float)) \
            or not 0 <= min_visibility <= 1:
        raise HumocapError(f"min_visibility: expected a number from 0 to 1, got {min_visibility!r}")
    if isinstance(smooth, bool) or not isinstance(smooth, (Integral, np.integer)) or smooth < 1 or smooth % 2 == 0:
        raise HumocapError(f"smooth: expected an odd whole number of frames >= 1, got {smooth!r}")
    tracks = {n: _smoothed(_track_array(n, points[n], float(min_visibility)), int(smooth)) for n in names}
    width = tracks[ref].shape[1]
    for n, v in tracks.items():
        if v.shape[1] != width:
            raise HumocapError(f"points[{n!r}]: {v.shape[1]} points a frame, but the reference {ref!r} has {width}: "
                               "the views must give the same points")
    speeds = {n: _speed(n, v) for n, v in tracks.items()}
    shortest = min(len(v) for v in tracks.values()) - 1
    if max_lag is None:
        max_lag = max(1, shortest // 3)
    if isinstance(max_lag, bool) or not isinstance(max_lag, (Integral, np.integer)) or max_lag < 1:
        raise HumocapError(f"max_lag: expected a whole number of frames >= 1, got {max_lag!r}")
    min_steps = max(3, shortest - int(max_lag))
    if shortest - int(max_lag) < 3:
        raise HumocapError(f"max_lag: {max_lag} frames leaves fewer than 3 frames of overlap in the shortest clip "
                           f"({shortest + 1} frames)")
    a, sa = speeds[ref]
    lags: dict[str, float] = {}
    corr: dict[str, float] = {}
    for n in names:
        if n == ref:
            lags[n], corr[n] = 0.0, 1.0
            continue
        b, sb = speeds[n]
        ks = np.arange(-int(max_lag), int(max_lag) + 1)
        score = np.array([_correlation(a, sa, b, sb, int(k), min_steps) for k in ks])
        if not np.isfinite(score).any():
            raise HumocapError(f"points[{n!r}]: too few frames seen together with the reference {ref!r} at every lag "
                               f"up to {max_lag}")
        i = int(np.argmax(score))
        lag = float(ks[i])
        if subframe and 0 < i < len(ks) - 1 and np.isfinite(score[i - 1]) and np.isfinite(score[i + 1]):
            curve = score[i - 1] - 2 * score[i] + score[i + 1]
            if curve < 0:
                lag += 0.5 * (score[i - 1] - score[i + 1]) / curve
        lags[n], corr[n] = lag, float(score[i])
    whole = {n: int(round(lag)) for n, lag in lags.items()}
    low = min(whole.values())
    used = {n: int(speeds[n][1].any(axis=1).sum()) for n in names}
    return OffsetEstimate({n: whole[n] - low for n in names}, lags, corr, ref, used)
