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

The package, one job per module:

* :mod:`~humocap.flow.types`: :class:`MotionProfile`, :class:`KeyCandidate`, the kinds
  and their colours (numpy only);
* :mod:`~humocap.flow.measure`: :func:`motion_profile`, the optical flow (OpenCV), and
  :func:`find_video_keys`, measuring then deciding in one call;
* :mod:`~humocap.flow.suggest`: :func:`suggest_video_keys`, deciding from a profile
  (numpy and scipy only: testable on profiles made of numbers);
* :mod:`~humocap.flow.sheet`: :func:`thumbnails`, :func:`contact_sheet` (OpenCV).

The OpenCV modules load when one of their names is first used, so
``import humocap.flow.suggest`` needs neither OpenCV nor the video code.  The profile plot
is :func:`humocap.plots.plot_profile` and the notebook picker
:func:`humocap.widgets.picker.key_picker`; ``humocap.flow.plot_profile`` and
``humocap.flow.key_picker`` still work for one release, with a DeprecationWarning.

Conventions as everywhere in humocap: frames are 0-based indices of the video, time is
``frame / fps``; image axes x right, y down; sizes are ``(width, height)``; speeds are
pixels per second at the analysis size (320 pixels wide by default).
"""

from __future__ import annotations

import importlib
import warnings
from typing import TYPE_CHECKING

from .suggest import (
    CAMERA_ON,
    CAMERA_SMOOTH_S,
    EXTREME_RATIO,
    MIN_MOVE_S,
    MIN_STILL_S,
    MOTION_ON,
    NOISE_FACTOR,
    OFF_RATIO,
    SMOOTH_S,
    suggest_video_keys,
)
from .types import KIND_COLOURS, KINDS, KeyCandidate, MotionProfile

if TYPE_CHECKING:  # loaded lazily below: they need OpenCV
    from .measure import ProgressCallback, find_video_keys, motion_profile
    from .sheet import contact_sheet, contact_sheet_png, thumbnails

__all__ = [
    "CAMERA_ON",
    "CAMERA_SMOOTH_S",
    "EXTREME_RATIO",
    "KINDS",
    "KIND_COLOURS",
    "MIN_MOVE_S",
    "MIN_STILL_S",
    "MOTION_ON",
    "NOISE_FACTOR",
    "OFF_RATIO",
    "SMOOTH_S",
    "KeyCandidate",
    "MotionProfile",
    "ProgressCallback",
    "contact_sheet",
    "contact_sheet_png",
    "find_video_keys",
    "motion_profile",
    "suggest_video_keys",
    "thumbnails",
]

# name -> the submodule that defines it (imported on first use: OpenCV)
_LAZY = {"motion_profile": "measure", "ProgressCallback": "measure",
         "find_video_keys": "measure", "contact_sheet": "sheet", "contact_sheet_png": "sheet",
         "thumbnails": "sheet"}
# old names of this module that moved out of the package, for one release
_MOVED = {"plot_profile": "humocap.plots", "key_picker": "humocap.widgets.picker"}


def __getattr__(name: str):
    if name in _LAZY:
        value = getattr(importlib.import_module(f"{__name__}.{_LAZY[name]}"), name)
        globals()[name] = value
        return value
    if name in _MOVED:
        home = _MOVED[name]
        warnings.warn(f"humocap.flow.{name} moved to {home}.{name}; the old name goes in the "
                      "next release", DeprecationWarning, stacklevel=2)
        return getattr(importlib.import_module(home), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
