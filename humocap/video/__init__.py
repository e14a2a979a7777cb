"""Frames of a video file or an image folder, with frame-accurate random access.

:class:`VideoSource` reads anything OpenCV's FFmpeg backend decodes (mp4/H.264, avi,
mov, VP9, ...) or a folder of numbered images; :func:`write_video` writes frames to an
.mp4 (MPEG-4 Part 2, or H.264) or .avi (Motion JPEG) file through PyAV.

Two ways to get a frame: ``frame(i)`` is exact (what sequential decoding yields) and
may cost a seek; ``preview(i)`` is for scrubbing: once the *proxy* is built (every frame
JPEG-encoded by a background thread, as video editors do, in a temporary file with the
most recently used frames also in memory up to a byte cap), any frame comes back in a few
milliseconds, with JPEG's small losses.

Conventions (as everywhere in humocap):

- a frame is a 0-based integer index (an ``int`` or a NumPy integer, never a float or a
  bool); its time is ``index / fps`` seconds;
- frame ``i`` is the ``i``-th frame that sequential decoding of the file yields, whatever
  the container's header says about counts or timestamps;
- frames are RGB ``uint8`` arrays of shape ``(height, width, 3)``; OpenCV's BGR order
  only where a caller asks for it with ``bgr=True`` (a pipeline from the decoder to an
  OpenCV or FFmpeg encoder, with no conversion on the way);
- sizes are ``(width, height)``, in pixels.

The package, one job per module (imports go down this list, never up):

- :mod:`~humocap.video.threads`: the background threads (decode/encode pipelines, low
  priority builders, stopping them before the interpreter exits);
- :mod:`~humocap.video.image`: :func:`resize` and size checks;
- :mod:`~humocap.video.count`: how many frames a file has and when each is shown, from
  the container's index (PyAV) where that is exact, else by a decoding pass;
- :mod:`~humocap.video.decode`: frame-accurate decoding of one file (OpenCV) or an image
  folder;
- :mod:`~humocap.video.cache`: the LRU cache of decoded frames, bounded by bytes;
- :mod:`~humocap.video.proxy`: the scrubbing proxy (JPEG frames on disk, an LRU of them
  in memory);
- :mod:`~humocap.video.source`: :class:`VideoSource`, the public reader over all of that;
- :mod:`~humocap.video.write`: :func:`write_video` and :func:`check_output` (PyAV).

OpenCV is needed (``pip install 'humocap[video]'``).  PyAV (FFmpeg's encoders with their
threads, and the container index that lets a long file open at once) is in the same
extra; without it a video file is counted by decoding it.
"""

from __future__ import annotations

try:
    import cv2  # noqa: F401  (the one place that says which extra is missing)
except ImportError as exc:  # pragma: no cover - depends on the environment
    raise ImportError("humocap.video needs OpenCV: pip install 'humocap[video]'") from exc

from .cache import CacheInfo
from .count import CountInfo
from .decode import IMAGE_SUFFIXES
from .image import resize
from .proxy import ProxyInfo
from .source import FrameIndexError, VideoSource
from .write import check_output, write_video

# Deprecated alias of check_output (positional size), for one release: widgets.py uses it.
from .write import output_codec as _output_codec  # noqa: F401

__all__ = ["IMAGE_SUFFIXES", "CacheInfo", "CountInfo", "FrameIndexError", "ProxyInfo",
           "VideoSource", "check_output", "resize", "write_video"]
