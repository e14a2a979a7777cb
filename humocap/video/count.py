"""How many frames a video file has, when each is shown, and where its key frames are.

Frame ``i`` is the ``i``-th frame that sequential decoding yields (the package's
convention).  Counting by decoding is exact but reads and decodes the whole file (2-3 ms a
1280x720 frame: 24 s for a minute of 720p on a loaded 2-core machine).  Where the
container's *index* lists every frame, the count, the timestamps and the key frames come
from it in milliseconds, without decoding: :func:`read_index` takes FFmpeg's index of the
stream (``stream.index_entries`` in PyAV, filled from an MP4/MOV sample table or an AVI
``idx1`` chunk when the file is opened, before any frame data is read) as **exact** when
all of these hold:

1. the demuxer is one whose index has one entry per frame (the mov/mp4/3gp family, avi);
2. it has as many entries as the container's own frame count (``stream.frames``), none
   marked discard (an edit list that hides frames) and none empty (an AVI's dropped
   frames);
3. the last frame's data end inside the file (a truncated file whose index is at the
   front fails this: its index still promises every frame);
4. the decode timestamps strictly increase, and either the codec does not reorder frames
   or the timestamps step evenly (then the times frames are shown at are the decode times
   shifted, so frame ``i``'s time is known exactly);
5. and, checked by the reader once its decoder is open (:meth:`FrameTable.distrust` when
   not), OpenCV reports the index's time for frames 0 and 1.

Anything else (Matroska/WebM, MPEG-TS, a truncated or edited MP4, variable frame rate
with B-frames, no PyAV) gives an **estimate**: the index entries whose data are in the
file, else the container's header count, else OpenCV's.  The :class:`FrameTable` is then
completed by :meth:`FrameTable.scan`, the decoding pass (OpenCV ``grab()``, then the
packets once for the key frames), in the calling thread for a short file and in a
low-priority background thread for a long one.  While it runs, the table knows the time of
each frame it has decoded so far; a reader that needs a later frame waits for it.
"""

from __future__ import annotations

import bisect
import math
import threading
import time
from pathlib import Path
from typing import NamedTuple

import cv2
import numpy as np

from .threads import lower_thread_priority, stop_at_exit

__all__ = ["INLINE_SCAN_FRAMES", "CountInfo", "FrameTable", "read_index"]

#: A file whose estimated count is at most this is scanned at once, in the opening thread
#: (under a second at 720p); a longer one in the background.
INLINE_SCAN_FRAMES = 250
#: Demuxers (FFmpeg names) whose index has one entry per frame.
_PER_FRAME_INDEX = {"mov", "mp4", "avi"}
_AVINDEX_KEYFRAME, _AVINDEX_DISCARD_FRAME = 1, 2


class CountInfo(NamedTuple):
    """How a :class:`~humocap.video.VideoSource`'s frame count was found."""

    #: ``len(src)`` now.
    frames: int
    #: ``"index"``: from the container's index, exact (see :mod:`humocap.video.count`);
    #: ``"decoded"``: by decoding every frame; ``"estimate"``: the container's header
    #: while the decoding pass runs; ``"files"``: the images of a folder.
    source: str
    #: True once ``frames`` will not change (``source`` is ``"index"`` or ``"decoded"``).
    final: bool
    #: The frame count the container's header gives, None if it gives none.
    header: int | None
    #: Frames decoded so far by the counting pass (``frames`` once final).
    scanned: int
    #: Seconds the count took (the index: at opening; the decoding pass: all of it).
    seconds: float
    #: The exception that ended the decoding pass early, None if none.
    error: BaseException | None


class IndexResult(NamedTuple):
    frames: int | None           # exact count, or the estimate
    exact: bool
    header: int | None
    stamps: list[float] | None   # ms from the first frame, per frame, if exact
    keys: np.ndarray | None      # key frame indices, if exact
    tolerance: float             # ms within which OpenCV's time identifies a frame


def read_index(path: Path) -> IndexResult:
    """The frame count, times and key frames of `path`'s first video stream from the
    container's index, and whether they are exact (the module docs give the rules, 1-4)."""
    try:
        import av
    except ImportError:  # pragma: no cover - depends on the environment
        return IndexResult(None, False, None, None, None, 0.0)
    try:
        with av.open(str(path)) as container:
            cover = int(getattr(getattr(av.stream, "Disposition", None), "attached_pic", 0))
            streams = [s for s in container.streams.video if not int(s.disposition) & cover]
            if not streams:
                return IndexResult(None, False, None, None, None, 0.0)
            stream = streams[0]
            header = stream.frames or None
            rows = np.array([(e.timestamp, e.pos, e.size, e.flags)
                             for e in stream.index_entries], np.int64).reshape(-1, 4)
            demuxers = set(container.format.name.split(","))
            tb = stream.time_base
            reorders = bool(stream.codec_context.has_b_frames)
    except (av.FFmpegError, OSError, ValueError, TypeError, AttributeError):
        return IndexResult(None, False, None, None, None, 0.0)
    dts, pos, size, flags = rows.T
    fits = (pos + size <= path.stat().st_size) & (flags & _AVINDEX_DISCARD_FRAME == 0)
    estimate = int(fits.sum()) if len(rows) else header
    steps = np.diff(dts)
    exact = (bool(demuxers & _PER_FRAME_INDEX) and tb is not None and len(rows) > 0
             and len(rows) == header and bool(fits.all()) and bool((size > 0).all())
             and bool((steps > 0).all()) and (not reorders or len(set(steps.tolist())) <= 1))
    if not exact:
        return IndexResult(estimate, False, header, None, None, 0.0)
    # OpenCV's CAP_PROP_POS_MSEC: (pts - start) * time_base * 1000, in doubles
    stamps = ((dts - dts[0]).astype(np.float64) * (tb.numerator / tb.denominator) * 1000)
    gap = float(np.diff(stamps).min()) if len(stamps) > 1 else 1.0
    keys = np.flatnonzero(flags & _AVINDEX_KEYFRAME)
    return IndexResult(len(rows), True, header, stamps.tolist(), keys if len(keys) else None,
                       gap / 4)


class FrameTable:
    """Frame count, per-frame times (ms from the first frame, as OpenCV reports them) and
    key frames of one video file: final from the index, or being found by decoding.

    Shared by the readers of one file (a :class:`~humocap.video.decode.VideoFile` and its
    twins, and the proxy build); thread-safe.  Attributes may be read at any time: while a
    scan runs, ``stamps[:scanned]`` are the decoded frames' times and ``n_frames`` is the
    larger of the estimate and ``scanned``.
    """

    def __init__(self, path: Path, index: IndexResult, estimate: int | None):
        self.path = path
        self.header = index.header
        self.final = index.exact
        self.source = "index" if index.exact else "estimate"
        self.stamps: list[float] = index.stamps if index.exact else []
        self.keys = index.keys
        self.tolerance = index.tolerance
        self.stamped = index.exact  # times identify frames: distinct and increasing
        self.estimate = index.frames if index.frames else estimate
        self.n_frames = len(self.stamps) if index.exact else max(self.estimate or 1, 1)
        self.scanned = len(self.stamps)
        self.error: BaseException | None = None
        self.seconds = 0.0
        self._cond = threading.Condition()
        self._stopping = threading.Event()
        self._thread: threading.Thread | None = None

    @classmethod
    def open(cls, path: Path, opencv_count: float) -> FrameTable:
        """The table from `path`'s index; `opencv_count` (``CAP_PROP_FRAME_COUNT``) is the
        estimate of last resort."""
        start = time.perf_counter()
        table = cls(path, read_index(path),
                    int(opencv_count) if 0 < opencv_count < math.inf else None)
        table.seconds = time.perf_counter() - start
        return table

    def distrust(self) -> None:
        """The decoder disagrees with the index's times: make the count an estimate (to be
        found by :meth:`scan`)."""
        with self._cond:
            self.final, self.source, self.stamped = False, "estimate", False
            self.estimate, self.stamps, self.scanned, self.keys = self.n_frames, [], 0, None

    # --- lookups --------------------------------------------------------------------

    def lookup(self, ms: float) -> int | None:
        """The frame OpenCV reports at time `ms`, or None if no known frame has it."""
        stamps, n, tol = self.stamps, self.scanned, self.tolerance
        k = bisect.bisect_left(stamps, ms - tol, 0, n)
        return k if k < n and abs(stamps[k] - ms) <= tol else None

    def wait_for(self, i: int) -> bool:
        """Wait until frame `i`'s time is known; False if the final count has no frame `i`.

        Raises
        ------
        InterruptedError
            If the scan was stopped (the source closed) before it got there.
        """
        if i < self.scanned:
            return True
        with self._cond:
            while i >= self.scanned and not self.final:
                if self._stopping.is_set() or self._thread is None:
                    raise InterruptedError(f"{self.path}: the frame count was stopped")
                self._cond.wait(0.1)
            return i < self.scanned

    def wait_final(self, timeout: float | None = None) -> bool:
        """Wait until the count is final, at most `timeout` seconds; True if it is."""
        deadline = None if timeout is None else time.monotonic() + timeout
        with self._cond:
            while not self.final and self._thread is not None and not self._stopping.is_set():
                left = None if deadline is None else deadline - time.monotonic()
                if left is not None and left <= 0:
                    break
                self._cond.wait(0.1 if left is None else min(left, 0.1))
            return self.final

    @property
    def stopped(self) -> bool:
        """True if the count will not become final: its decoding pass was stopped."""
        return not self.final and (self._stopping.is_set() or self._thread is None)

    def info(self) -> CountInfo:
        return CountInfo(self.n_frames, self.source, self.final, self.header, self.scanned,
                         self.seconds, self.error)

    # --- the decoding pass ----------------------------------------------------------

    def start_scan(self, backend: int) -> None:
        """Run :meth:`scan` in a low-priority background thread."""
        self._thread = threading.Thread(target=self.scan, args=(backend, True), daemon=True,
                                        name=f"humocap count {self.path.name}")
        stop_at_exit(self)
        self._thread.start()

    def scan(self, backend: int, background: bool = False) -> None:
        """Count the frames by decoding them all (what sequential decoding yields), record
        their times, then find the key frames from the packets; the table is then final.
        A failure ends the count at the frames decoded so far (``error`` says why)."""
        start = time.perf_counter()
        if background:
            lower_thread_priority()  # before opening: FFmpeg's threads inherit it
        else:
            self._thread = threading.current_thread()
        stamps: list[float] = []
        increasing = True
        try:
            cap = cv2.VideoCapture(str(self.path), backend)
            try:
                with self._cond:
                    self.stamps, self.scanned = stamps, 0
                while not self._stopping.is_set() and cap.grab():
                    t = cap.get(cv2.CAP_PROP_POS_MSEC)
                    increasing = increasing and (not stamps or t > stamps[-1])
                    with self._cond:
                        stamps.append(t)
                        self.scanned = len(stamps)
                        self.n_frames = max(self.n_frames, self.scanned)
                        self.stamped = increasing and len(stamps) > 1
                        self._cond.notify_all()
            finally:
                cap.release()
            if self._stopping.is_set():
                return
            keys = self._key_frames(backend, stamps, increasing)
        except Exception as exc:  # kept for count_info(); the frames decoded so far stand
            self.error, keys = exc, None
        with self._cond:
            if not self._stopping.is_set():
                self.n_frames = max(len(stamps), 1)
                self.stamped = increasing and len(stamps) > 1
                self.keys, self.final, self.source = keys, True, "decoded"
                self.tolerance = 0.0
            self.seconds = time.perf_counter() - start
            self._cond.notify_all()

    def _key_frames(self, backend: int, stamps: list[float], stamped: bool) -> np.ndarray | None:
        """Sorted indices of the key frames, from the packets (not decoded); None if
        OpenCV cannot tell."""
        flag = getattr(cv2, "CAP_PROP_LRF_HAS_KEY_FRAME", None)
        if backend != cv2.CAP_FFMPEG or flag is None:
            return None
        raw = cv2.VideoCapture(str(self.path), cv2.CAP_FFMPEG, [cv2.CAP_PROP_FORMAT, -1])
        places = []
        try:
            while not self._stopping.is_set() and raw.grab():
                # packets come in decoding order: place them by timestamp
                if raw.get(flag):
                    places.append(raw.get(cv2.CAP_PROP_POS_MSEC) if stamped
                                  else raw.get(cv2.CAP_PROP_POS_FRAMES) - 1)
        finally:
            raw.release()
        table = np.array(stamps) if stamped else np.arange(len(stamps))
        keys = np.searchsorted(table, np.intersect1d(table, places))
        return keys if len(keys) else None

    def stop(self, wait: bool = True) -> None:
        """Stop a background scan (the count stays an estimate)."""
        self._stopping.set()
        thread = self._thread
        with self._cond:
            self._cond.notify_all()
        if wait and thread is not None and thread is not threading.current_thread():
            thread.join()
