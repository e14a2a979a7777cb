"""Frame-accurate decoding of one video file (OpenCV) or one folder of numbered images.

:class:`VideoFile` returns exactly the frame that sequential decoding yields at an index:
it seeks with ``CAP_PROP_POS_FRAMES``, tells which frame the seek landed on from its
timestamp (the :class:`~humocap.video.count.FrameTable`), and seeks further back and
decodes forward when the seek landed elsewhere.  :class:`ImageFolder` reads one image
file per frame, in natural order.  Neither caches nor locks: the
:class:`~humocap.video.VideoSource` over them does.
"""

from __future__ import annotations

import copy
import math
import re
from collections.abc import Iterator
from pathlib import Path

import cv2
import numpy as np

from humocap.errors import FileFormatError, HumocapError

from . import count
from .count import FrameTable

__all__ = ["IMAGE_SUFFIXES", "ImageFolder", "VideoFile", "check_fps", "natural_key",
           "range_error"]

#: File suffixes read as frames of an image folder (case-insensitive).
IMAGE_SUFFIXES = frozenset({".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".webp"})

_FINGERPRINT_CHUNK = 1 << 20  # bytes hashed at each end of a video file
# OpenCV's FFmpeg seek to frame i starts decoding at the key frame before i - 16.
_OPENCV_SEEK_DELTA = 16


def range_error(path: Path, i: int, n: int) -> IndexError:
    """The error for a frame index outside ``0 .. n - 1``."""
    return IndexError(f"{path}: frame {i} is out of range; valid frames are 0..{n - 1}")


def check_fps(fps: float) -> None:
    if not (isinstance(fps, (int, float)) and not isinstance(fps, bool) and 0 < fps < math.inf):
        raise HumocapError(f"fps: expected a number > 0, got {fps!r}")


def natural_key(name: str) -> list[str | int]:
    """Sort key putting ``frame2.png`` before ``frame10.png``."""
    return [int(part) if part.isdigit() else part.lower()
            for part in re.split(r"(\d+)", name)]


class VideoFile:
    """Frame-accurate reading of a video file through one ``cv2.VideoCapture``.

    Opening reads the first frame (its size) and the frame table from the container's
    index (:mod:`humocap.video.count`); if OpenCV does not report the index's times for
    frames 0 and 1, or the index is not exact, the frames are counted by decoding: now for
    a short file (at most :data:`~humocap.video.count.INLINE_SCAN_FRAMES`, or when the
    frame rate must come from the times), in the background otherwise.
    """

    def __init__(self, path: Path):
        self.path = path
        self.backend = (cv2.CAP_FFMPEG if cv2.videoio_registry.hasBackend(cv2.CAP_FFMPEG)
                        else cv2.CAP_ANY)
        self._cap = self._open()
        self.closed = False
        self._owner = True  # stops the table's scan on close (a twin does not)
        ok, bgr = self._cap.read()
        if not ok:
            self.close()
            raise FileFormatError(path, "the video has no decodable frame")
        self.size = (bgr.shape[1], bgr.shape[0])
        self._next = 1  # the index the next grab() decodes; -1 if unknown
        table = FrameTable.open(path, self._cap.get(cv2.CAP_PROP_FRAME_COUNT))
        if table.final and table.n_frames > 1:
            # the index's times must be the decoder's: frame 1 is where the index says
            grabbed = self._cap.grab()
            self._next = 2 if grabbed else -1
            if not (grabbed and table.lookup(self._cap.get(cv2.CAP_PROP_POS_MSEC)) == 1):
                table.distrust()
        fps = self._cap.get(cv2.CAP_PROP_FPS)
        if not table.final:
            if table.estimate is None or table.estimate <= count.INLINE_SCAN_FRAMES or not 0 < fps < math.inf:
                table.scan(self.backend)
            else:
                table.start_scan(self.backend)
        self.table = table
        n, stamps = table.n_frames, table.stamps
        if not 0 < fps < math.inf and table.stamped and n > 1:
            fps = 1000 * (n - 1) / (stamps[n - 1] - stamps[0])
        self.fps = fps if 0 < fps < math.inf else None

    @property
    def n_frames(self) -> int:
        return self.table.n_frames

    def _open(self) -> cv2.VideoCapture:
        cap = cv2.VideoCapture(str(self.path), self.backend)
        if not cap.isOpened():
            raise FileFormatError(self.path, "OpenCV cannot open this file as a video "
                                  "(not a video, an unsupported codec, or truncated)")
        return cap

    def twin(self) -> VideoFile:
        """The same file on a capture of its own that decodes on one thread (the frame
        table is shared, not measured again)."""
        twin = copy.copy(self)
        threads = getattr(cv2, "CAP_PROP_N_THREADS", None)
        twin._cap = cv2.VideoCapture(str(self.path), self.backend,
                                     [threads, 1] if threads is not None else [])
        if not twin._cap.isOpened():
            raise FileFormatError(self.path, "OpenCV cannot open this file again (was it "
                                  "moved or deleted?)")
        twin._next, twin.closed, twin._owner = 0, False, False
        return twin

    def has_frame(self, i: int) -> bool:
        """Whether frame `i` exists, waiting for the count's decoding pass to get there
        if it runs (InterruptedError if it is stopped first)."""
        return self.table.wait_for(i)

    def read(self, i: int, bgr: bool = False) -> np.ndarray:
        if not self.has_frame(i):
            raise range_error(self.path, i, self.n_frames)
        self._grab(i)
        ok, image = self._cap.retrieve()
        if not ok:
            self._next = -1
            raise FileFormatError(self.path, f"frame {i} could not be decoded")
        return image if bgr else cv2.cvtColor(image, cv2.COLOR_BGR2RGB)

    def _seek_start(self, i: int) -> int:
        """The frame a seek to `i` starts decoding at (an estimate if key frames are
        unknown)."""
        j = max(i - _OPENCV_SEEK_DELTA, 0)
        keys = self.table.keys
        if keys is None:
            return j
        k = int(np.searchsorted(keys, j, side="right")) - 1
        return int(keys[max(k, 0)])

    def _grab(self, i: int) -> None:
        """Make frame `i` the last grabbed frame, exactly as sequential decoding has it."""
        if self._seek_start(i) <= self._next <= i and self._grab_until(i):
            return  # decoding on from here is no slower than a seek
        back = 0
        while True:  # seek to i, then further back until we land at or before i
            start = max(i - back, 0)
            self._cap.set(cv2.CAP_PROP_POS_FRAMES, start)
            k = self._decoded_index() if self._cap.grab() else None
            if k is not None and k <= i:
                self._next = k + 1
                if self._grab_until(i):
                    return
            if start == 0 or not self.table.stamped:
                break
            back = max(2 * back, 2 * _OPENCV_SEEK_DELTA)
        # Last resort, exact by definition: decode from the start.
        self._cap.release()
        self._cap = self._open()
        self._next = 0
        if not self._grab_until(i):
            raise FileFormatError(self.path, f"frame {i} could not be decoded")

    def _decoded_index(self) -> int | None:
        """Index of the frame just grabbed, or None if it cannot be told."""
        if self.table.stamped:
            return self.table.lookup(self._cap.get(cv2.CAP_PROP_POS_MSEC))
        return int(self._cap.get(cv2.CAP_PROP_POS_FRAMES)) - 1  # OpenCV's own count

    def _grab_until(self, i: int) -> bool:
        """Decode on from the current position until frame `i` has been grabbed."""
        while self._next <= i:
            if not self._cap.grab():
                break
            self._next += 1
        else:
            if self._decoded_index() == i:
                return True
        self._next = -1  # position unknown
        return False

    def fingerprint_data(self) -> Iterator[bytes]:
        size = self.path.stat().st_size
        yield b"humocap video file v1\0" + size.to_bytes(8, "little")
        with open(self.path, "rb") as f:
            yield f.read(_FINGERPRINT_CHUNK)
            if size > _FINGERPRINT_CHUNK:
                f.seek(max(size - _FINGERPRINT_CHUNK, _FINGERPRINT_CHUNK))
                yield f.read()

    def interrupt(self) -> None:
        """Stop the count's background pass now (readers waiting for it get
        InterruptedError); :meth:`close` then waits for its thread."""
        table = getattr(self, "table", None)
        if self._owner and table is not None:
            table.stop(wait=False)

    def close(self) -> None:
        table = getattr(self, "table", None)  # None if opening failed
        if self._owner and table is not None:
            table.stop(wait=True)
        self._cap.release()
        self.closed = True


class ImageFolder:
    """A folder of numbered images, read one file per frame."""

    def __init__(self, path: Path):
        self.path = path
        self.fps = 25.0
        self.closed = False
        self._files = sorted((p for p in path.iterdir()
                              if p.suffix.lower() in IMAGE_SUFFIXES and p.is_file()
                              and not p.name.startswith(".")),
                             key=lambda p: natural_key(p.name))
        if not self._files:
            raise FileFormatError(path, "the folder holds no images (expected files "
                                  f"ending in {', '.join(sorted(IMAGE_SUFFIXES))})")
        self.n_frames = len(self._files)
        first = self._imread(self._files[0])
        self.size = (first.shape[1], first.shape[0])

    def has_frame(self, i: int) -> bool:
        return 0 <= i < self.n_frames

    def interrupt(self) -> None:
        """Nothing runs in the background for a folder."""

    def read(self, i: int, bgr: bool = False) -> np.ndarray:
        file = self._files[i]
        image = self._imread(file)
        size = (image.shape[1], image.shape[0])
        if size != self.size:
            raise FileFormatError(file, f"image is {size[0]}x{size[1]}, but the folder's "
                                  f"first image {self._files[0].name} is "
                                  f"{self.size[0]}x{self.size[1]}; all frames must have "
                                  "one size")
        return image if bgr else cv2.cvtColor(image, cv2.COLOR_BGR2RGB)

    @staticmethod
    def _imread(file: Path) -> np.ndarray:
        # imdecode of the bytes, not imread: imread cannot open non-ASCII paths on Windows.
        bgr = cv2.imdecode(np.fromfile(file, dtype=np.uint8), cv2.IMREAD_COLOR)
        if bgr is None:
            raise FileFormatError(file, "OpenCV cannot decode this image")
        return bgr

    def fingerprint_data(self) -> Iterator[bytes]:
        yield b"humocap image folder v1\0"
        for file in self._files:
            yield f"{file.name}\0{file.stat().st_size}\0".encode()

    def close(self) -> None:
        self.closed = True
