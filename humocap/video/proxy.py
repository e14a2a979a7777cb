"""The scrubbing proxy: every frame of a video file JPEG-encoded once, for fast previews.

A background thread (:class:`Proxy`) with its own decoder reads the file once, in order,
and appends each frame's JPEG to a :class:`JpegStore`: an unlinked temporary file (the
operating system deletes it when it is closed or the process ends, even by a kill), with
the most recently used JPEGs also in memory up to a byte cap.  Memory therefore stays
bounded whatever the video's length (about 120 KB a 1280x720 frame at quality 90 goes to
disk instead: 3.6 GB for 20 minutes at 25 fps), and a frame not in memory is read back from
the file (the page cache, usually: tens of microseconds) before its JPEG is decoded.
"""

from __future__ import annotations

import math
import os
import shutil
import tempfile
import threading
import time
from collections import OrderedDict
from collections.abc import Callable
from pathlib import Path
from typing import NamedTuple

import cv2
import numpy as np

from humocap.errors import FileFormatError, HumocapError

from .decode import VideoFile
from .threads import lower_thread_priority, stop_at_exit

__all__ = ["DEFAULT_PROXY_MB", "JpegStore", "ProgressCallback", "Proxy", "ProxyInfo", "check_callback",
           "default_proxy_mb"]

ProgressCallback = Callable[[int, int], object]

_PROGRESS_INTERVAL = 0.05  # s: on_progress is called at most 20 times a second
# JPEG bytes per pixel, generously (measured: 0.13 on real 720p footage at quality 90)
_JPEG_BYTES_PER_PIXEL = {90: 0.2, 100: 0.6}
#: The most memory the proxy's JPEGs take by default (MiB); less on a small machine.
DEFAULT_PROXY_MB = 64


def default_proxy_mb() -> float:
    """The default memory cap of a proxy in MiB: :data:`DEFAULT_PROXY_MB`, or 1/128 of the
    machine's physical memory if that is less (32 MiB on a 4 GiB machine), at least 8."""
    try:
        ram_mb = os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE") / 2**20
    except (AttributeError, ValueError, OSError):  # pragma: no cover - not POSIX
        return float(DEFAULT_PROXY_MB)
    return float(max(8, min(DEFAULT_PROXY_MB, ram_mb // 128)))


class ProxyInfo(NamedTuple):
    """State and memory use of a :class:`~humocap.video.VideoSource` scrubbing proxy."""

    #: Frames encoded so far: frames ``0 .. done - 1`` are in the proxy.
    done: int
    #: Frames of the video (``len(src)``).
    total: int
    #: Bytes of JPEG-encoded frames held in memory (at most ``max_nbytes``).
    nbytes: int
    #: ``(width, height)`` the proxy stores frames at (``preview`` returns full size).
    size: tuple[int, int]
    #: JPEG quality (1-100), None for an image folder.
    quality: int | None
    #: Seconds the build has taken so far (all of it once it has ended).
    seconds: float
    #: The exception that ended the build early, or that ``on_progress`` raised (the
    #: callback is then no longer called, and the build goes on); None if neither.
    error: BaseException | None
    #: The cap on ``nbytes`` (``proxy_mb``).
    max_nbytes: int = 0
    #: Bytes of every encoded frame, in the proxy's temporary file.
    disk_nbytes: int = 0


def check_callback(on_progress: object) -> None:
    if on_progress is not None and not callable(on_progress):
        raise HumocapError(f"on_progress: expected a callable or None, got {on_progress!r}")


class JpegStore:
    """JPEGs of frames ``0 .. count - 1``, appended in order by one thread, read by any.

    Every JPEG is in an unlinked temporary file in `folder`; the most recently written or
    read ones, up to `max_nbytes` in all, are also kept in memory (LRU).
    """

    def __init__(self, max_nbytes: int, folder: Path | None, shown: Path):
        self.folder = Path(folder or tempfile.gettempdir())
        self.max_nbytes = max_nbytes
        self.nbytes = 0
        self.count = 0
        self._shown = shown
        try:
            self._file = tempfile.TemporaryFile(prefix="humocap-proxy-", dir=folder)
        except OSError as exc:
            raise HumocapError(f"{shown}: cannot make the proxy's temporary file in "
                               f"{folder or tempfile.gettempdir()}: {exc.strerror or exc}") from exc
        self._offsets = [0]
        self._memory: OrderedDict[int, np.ndarray] = OrderedDict()
        self._lock = threading.Lock()

    @property
    def disk_nbytes(self) -> int:
        return self._offsets[self.count]

    def append(self, jpeg: np.ndarray) -> None:
        """Store the JPEG of frame ``count`` (the build thread only)."""
        k = self.count
        start = self._offsets[k]
        with self._lock:
            if self._file.closed:
                return
            try:
                self._file.seek(start)
                self._file.write(jpeg.data)
            except OSError as exc:  # a full disk
                raise HumocapError(f"{self._shown}: the proxy cannot write frame {k} to its "
                                   f"temporary file: {exc.strerror or exc}") from exc
            self._offsets.append(start + jpeg.nbytes)
            self._remember(k, jpeg)
        self.count = k + 1  # published last: readers see only complete frames

    def get(self, k: int) -> np.ndarray | None:
        """Frame `k`'s JPEG (1-D ``uint8``), None if it is not stored (yet, or any more)."""
        if not 0 <= k < self.count:
            return None
        with self._lock:
            jpeg = self._memory.get(k)
            if jpeg is not None:
                self._memory.move_to_end(k)
                return jpeg
            if self._file.closed:
                return None
            start, end = self._offsets[k], self._offsets[k + 1]
            self._file.seek(start)
            jpeg = np.frombuffer(self._file.read(end - start), np.uint8)
            self._remember(k, jpeg)
        return jpeg

    def _remember(self, k: int, jpeg: np.ndarray) -> None:
        """Keep `jpeg` in memory, forgetting the least recently used beyond the cap (the
        caller holds the lock)."""
        if jpeg.nbytes > self.max_nbytes:
            return
        self._memory[k] = jpeg
        self.nbytes += jpeg.nbytes
        while self.nbytes > self.max_nbytes:
            self.nbytes -= self._memory.popitem(last=False)[1].nbytes

    def close(self) -> None:
        """Free the memory and delete the file; later ``get`` calls return None."""
        with self._lock:
            self._memory.clear()
            self.nbytes = 0
            self._file.close()


class Proxy:
    """The scrubbing proxy of a video file: a thread with its own ``cv2.VideoCapture``
    decodes the file once, in order, and stores every frame JPEG-encoded.

    The thread holds no reference to the :class:`~humocap.video.VideoSource`, which can
    therefore be garbage-collected (a finalizer then stops the build).  If the frame count
    is still being found by decoding (see :mod:`humocap.video.count`), the build waits for
    it first.
    """

    def __init__(self, video: VideoFile, size: tuple[int, int], quality: int,
                 max_nbytes: int, folder: Path | None, on_progress: ProgressCallback | None):
        self.path = video.path
        self.table = video.table
        self.size = size
        self.quality = quality
        self.store = JpegStore(max_nbytes, folder, video.path)
        self.error: BaseException | None = None
        self.finished = threading.Event()
        self._stopping = threading.Event()
        self._callback = on_progress
        self._callback_lock = threading.Lock()
        self._last_report = -math.inf
        self._started = time.perf_counter()
        self._ended: float | None = None
        self._thread = threading.Thread(
            target=self._run, name=f"humocap proxy {self.path.name}", daemon=True,
            args=(video.backend, video.size))
        stop_at_exit(self)
        self._thread.start()

    @property
    def done(self) -> int:
        return self.store.count

    @property
    def total(self) -> int:
        return self.table.n_frames

    def info(self) -> ProxyInfo:
        end = self._ended if self._ended is not None else time.perf_counter()
        store = self.store
        return ProxyInfo(store.count, self.total, store.nbytes, self.size, self.quality,
                         end - self._started, self.error, store.max_nbytes, store.disk_nbytes)

    def set_callback(self, on_progress: ProgressCallback) -> None:
        with self._callback_lock:
            self._callback = on_progress
            ended = self.finished.is_set()
        if ended and not self._stopping.is_set():
            self._call(on_progress)

    def stop(self, wait: bool = True) -> None:
        self._stopping.set()
        if wait and self._thread is not threading.current_thread():
            self._thread.join()

    def release(self) -> None:
        self.store.close()

    def _run(self, backend: int, full_size: tuple[int, int]) -> None:
        table, store = self.table, self.store
        try:
            lower_thread_priority()  # before opening: FFmpeg's threads inherit it
            while not table.wait_final(0.1):  # the count is still being decoded
                if self._stopping.is_set():
                    return
                if table.stopped:
                    raise HumocapError(f"{self.path}: the frame count was stopped")
            total, stamps = table.n_frames, table.stamps if table.stamped else None
            self._check_disk(total)
            cap = cv2.VideoCapture(str(self.path), backend)
            try:
                if not cap.isOpened():
                    raise FileFormatError(self.path, "the proxy thread cannot open the "
                                          "video any more")
                params = [cv2.IMWRITE_JPEG_QUALITY, self.quality]
                # INTER_AREA is the right filter for shrinking but costs 7 ms a 1088x1920
                # frame at a non-integer ratio; down to half size bilinear is alias-free
                # enough (0.8 ms).
                interpolation = (cv2.INTER_LINEAR if 2 * self.size[0] >= full_size[0]
                                 else cv2.INTER_AREA)
                self._report()
                for k in range(total):
                    if self._stopping.is_set():
                        return
                    ok, bgr = cap.read()
                    if not ok:
                        raise FileFormatError(self.path, f"the proxy build decoded {k} "
                                              f"of {total} frames (has the file "
                                              "changed since it was opened?)")
                    if stamps is not None and abs(cap.get(cv2.CAP_PROP_POS_MSEC)
                                                  - stamps[k]) > table.tolerance:
                        raise FileFormatError(self.path, f"frame {k} has another timestamp "
                                              "than when the file was opened (has the "
                                              "file changed?)")
                    if self.size != full_size:
                        bgr = cv2.resize(bgr, self.size, interpolation=interpolation)
                    ok, jpeg = cv2.imencode(".jpg", bgr, params)
                    if not ok:  # pragma: no cover - OpenCV built without JPEG
                        raise HumocapError(f"{self.path}: OpenCV cannot encode JPEG")
                    store.append(jpeg.reshape(-1))
                    self._report()
            finally:
                cap.release()
        except Exception as exc:  # kept for proxy_info(); preview() falls back to frame()
            self.error = exc
        finally:
            self._ended = time.perf_counter()
            self.finished.set()
            if not self._stopping.is_set():
                self._report(final=True)

    def _check_disk(self, total: int) -> None:
        """Refuse to start a build that would fill the disk (an estimate, generous)."""
        per_pixel = _JPEG_BYTES_PER_PIXEL[90 if self.quality <= 90 else 100]
        need = total * self.size[0] * self.size[1] * per_pixel
        folder = self.store.folder
        free = shutil.disk_usage(folder).free
        if need > free:
            raise HumocapError(f"{self.path}: the proxy of {total} frames needs about "
                               f"{need / 1e9:.1f} GB in {folder}, which has {free / 1e9:.1f} GB "
                               "free; pass proxy_dir= a folder on a bigger disk (previews "
                               "decode exact frames meanwhile)")

    def _report(self, final: bool = False) -> None:
        now = time.monotonic()
        if final or now - self._last_report >= _PROGRESS_INTERVAL:
            self._last_report = now
            with self._callback_lock:
                callback = self._callback
            if callback is not None:
                self._call(callback)

    def _call(self, callback: ProgressCallback) -> None:
        try:
            callback(self.done, self.total)
        except Exception as exc:  # the library does not print: keep it for proxy_info()
            with self._callback_lock:
                if self._callback is callback:
                    self._callback = None
            if self.error is None:
                self.error = exc
