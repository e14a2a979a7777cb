"""A camera rig: named calibrated cameras and their synchronised videos.

One job: put a calibration (:mod:`humocap.calibration`) and one :class:`~humocap.video.
VideoSource` per camera together, with a per-camera frame offset for clips that start
apart, and check that they fit: every camera has a video and every video a camera, the
same frame rate, the same number of frames once offset, and images of the calibrated size.

Conventions: the rig's frame ``i`` is frame ``i + offsets[name]`` of each camera's clip
(offsets are whole frames >= 0, so a clip that started earlier has the larger offset);
frames are RGB ``uint8`` ``(height, width, 3)`` as :mod:`humocap.video` gives them.

The offsets are given, not estimated: a clap in the audio or a sharp movement seen by every
camera gives them (cross-correlating the audio tracks, or the per-view speed of a
triangulated point, is the way to estimate them; not done here).
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping
from numbers import Integral
from pathlib import Path

import numpy as np

from . import calibration
from .camera import Camera
from .errors import FileFormatError, HumocapError
from .video import VideoSource

__all__ = ["Rig"]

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
        src = VideoSource(video)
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
