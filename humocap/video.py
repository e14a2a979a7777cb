"""Frames of a video file or an image folder, with frame-accurate random access.

:class:`VideoSource` reads anything OpenCV's FFmpeg backend decodes (mp4/H.264, avi,
mov, VP9, ...) or a folder of numbered images; :func:`write_video` writes frames to an
.mp4 (MPEG-4 Part 2, or H.264) or .avi (Motion JPEG) file through PyAV.

Two ways to get a frame: ``frame(i)`` is exact (what sequential decoding yields) and
may cost a seek; ``preview(i)`` is for scrubbing: once the *proxy* is built (every frame
JPEG-encoded in memory by a background thread, as video editors do), any frame comes
back in a few milliseconds, with JPEG's small losses.

Conventions (as everywhere in humocap):

- a frame is a 0-based integer index; its time is ``index / fps`` seconds;
- frame ``i`` is the ``i``-th frame that sequential decoding of the file yields, whatever
  the container's header says about counts or timestamps;
- frames are RGB ``uint8`` arrays of shape ``(height, width, 3)``; OpenCV's BGR order
  only where a caller asks for it with ``bgr=True`` (a pipeline from the decoder to an
  OpenCV or FFmpeg encoder, with no conversion on the way);
- sizes are ``(width, height)``, in pixels.

OpenCV is needed (``pip install 'humocap[video]'``); video.py, render.py and flow.py are the modules that import it.
:func:`write_video` also needs PyAV (FFmpeg's encoders with their threads), in the same extra.
"""

from __future__ import annotations

import hashlib
import math
import operator
import os
import re
import sys
import atexit
import contextlib
import copy
import threading
import time
import weakref
from collections import OrderedDict, deque
from concurrent.futures import ThreadPoolExecutor
from collections.abc import Callable, Iterable, Iterator
from fractions import Fraction
from pathlib import Path
from typing import NamedTuple

import numpy as np

from humocap._validation import check_frame
from humocap.errors import FileFormatError, HumocapError
from humocap.io.files import atomic_replace

try:
    import cv2
except ImportError as exc:  # pragma: no cover - depends on the environment
    raise ImportError("humocap.video needs OpenCV: pip install 'humocap[video]'") from exc

__all__ = ["IMAGE_SUFFIXES", "CacheInfo", "ProxyInfo", "VideoSource", "resize", "write_video"]

#: File suffixes read as frames of an image folder (case-insensitive).
IMAGE_SUFFIXES = frozenset({".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".webp"})

_FINGERPRINT_CHUNK = 1 << 20  # bytes hashed at each end of a video file
# OpenCV's FFmpeg seek to frame i starts decoding at the key frame before i - 16.
_OPENCV_SEEK_DELTA = 16
# write_video's codecs: name -> (FFmpeg encoder, pixel format, suffixes, bits per pixel
# of a frame (None: the encoder's constant quality), encoder options).
_CODECS = {
    "mpeg4": ("mpeg4", "yuv420p", (".mp4", ".avi"), 0.33, {}),
    "h264": ("libx264", "yuv420p", (".mp4",), None, {"preset": "ultrafast", "crf": "23"}),
    "mjpeg": ("mjpeg", "yuvj420p", (".avi",), 1.5, {}),
}
_DEFAULT_CODEC = {".mp4": "mpeg4", ".avi": "mjpeg"}
_PROGRESS_INTERVAL = 0.05  # s: on_progress is called at most 20 times a second
_AHEAD = 8  # frames a background decoder or encoder may run ahead of its caller
_PROXY_NICE = 10  # the proxy thread's nice increment (Linux), so interaction comes first
# Decode JPEG straight to RGB where OpenCV can (4.11+), else BGR + one conversion.
_IMREAD_RGB = getattr(cv2, "IMREAD_COLOR_RGB", None)

ProgressCallback = Callable[[int, int], object]


class CacheInfo(NamedTuple):
    """Statistics of a :class:`VideoSource` frame cache (like ``functools.lru_cache``)."""

    hits: int
    misses: int
    frames: int
    nbytes: int
    max_nbytes: int


class ProxyInfo(NamedTuple):
    """State and memory use of a :class:`VideoSource` scrubbing proxy."""

    #: Frames encoded so far: frames ``0 .. done - 1`` are in the proxy.
    done: int
    #: Frames of the video (``len(src)``).
    total: int
    #: Bytes of the JPEG-encoded frames held in memory.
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


_BUILDS: "weakref.WeakSet[_Proxy]" = weakref.WeakSet()


@atexit.register
def _stop_proxy_builds() -> None:
    """Stop running proxy builds before the interpreter tears down: a decoder thread still
    running at exit aborts the process (SIGABRT in FFmpeg's thread shutdown)."""
    for proxy in list(_BUILDS):
        proxy.stop(wait=True)


class VideoSource:
    """The frames of a video file or of a folder of numbered images.

    Parameters
    ----------
    path : str or os.PathLike
        A video file, or a folder whose image files (see :data:`IMAGE_SUFFIXES`) are the
        frames in natural order (``img2.png`` before ``img10.png``).
    cache_mb : float, default 128
        Bound of the cache of decoded frames in MiB, counting the frames' bytes; the least
        recently used frames are evicted first.  0 disables the cache.  128 MiB hold 48
        frames of 1280x720; with the proxy of a 1400-frame 1280x720 video (~165 MiB) the
        process then stays around 450 MB resident.
    fps : float, optional
        Frame rate.  Default: the video's own; 25 for an image folder.
    proxy : bool, default False
        Start building the scrubbing proxy at once (see :meth:`start_proxy`).
    proxy_quality : int, default 90
        JPEG quality of the proxy's frames, 1-100.
    proxy_max_side : int or None, default 1280
        The proxy stores frames scaled down (never up) so that their longer side is at
        most this many pixels, which bounds its memory whatever the video's resolution;
        a 1280x720 video is stored at full size.  None: always full size.
    on_progress : callable, optional
        ``on_progress(done, total)`` while the proxy builds (see :meth:`start_proxy`).

    Attributes
    ----------
    path : pathlib.Path
        The file or folder.
    n_frames : int
        Number of frames (also ``len(src)``): for a video file, the frames that decode,
        counted once when the file is opened.
    fps : float
        Frames per second.
    size : tuple of int
        ``(width, height)`` of every frame, in pixels.

    Raises
    ------
    FileNotFoundError
        If `path` does not exist.
    humocap.errors.FileFormatError
        If `path` is not a video OpenCV can decode, has no decodable frame, or is a folder
        without images.

    Notes
    -----
    ``frame(i)`` returns exactly the frame that sequential decoding yields at index ``i``.
    Opening a video decodes it once with ``grab()`` (about 2-3 ms per HD frame) to count
    its frames and record their timestamps, because ``CAP_PROP_FRAME_COUNT`` is an
    estimate from the header (a truncated file still reports its full length), and reads
    its packets once, undecoded, to find the key frames.  A random access seeks with
    ``CAP_PROP_POS_FRAMES`` and checks the timestamp of the decoded frame against the
    recorded one; if the seek landed elsewhere, it seeks further back and decodes
    forward.  Reading ``i, i + 1, ...`` decodes on without seeking, and so does a jump
    ahead that a seek would not shorten (OpenCV's seek to ``i`` decodes from the key
    frame before ``i - 16``).  A seek on long-GOP H.264 costs the decoding of every frame
    from that key frame (120-190 ms at 1280x720 on a 2-core machine): keep `cache_mb`
    large enough for the frames you go back to, and scrub with :meth:`preview`.

    The *proxy* is a lossy intra-frame copy for scrubbing: a background thread with its
    own decoder reads the video once from start to end (4-10 ms per 1280x720 frame) and
    keeps every frame JPEG-encoded in memory (about 120 KB per 1280x720 frame at quality
    90, so 170 MB for 1400 frames); ``preview(i)`` then decodes one JPEG (2-3 ms) instead
    of seeking.  The thread runs at a lower priority (on Linux) so that
    interactive ``frame()`` calls come first, and stops when the source is closed.
    An image folder needs no proxy: its ``preview`` is ``frame``.

    Returned frames are read-only (they may be shared with the cache): ``.copy()`` one to
    draw on it.  A `VideoSource` may be used from several threads; frames are decoded one
    at a time (the proxy's thread decodes beside them, with its own decoder).

    Examples
    --------
    >>> with VideoSource("walk.mp4") as src:            # doctest: +SKIP
    ...     print(len(src), src.fps, src.size)
    ...     rgb = src.frame(100)                         # (height, width, 3) uint8
    205 50.0 (1280, 720)

    Scrubbing:

    >>> src = VideoSource("walk.mp4", proxy=True,       # doctest: +SKIP
    ...                   on_progress=lambda done, total: print(f"{done}/{total}"))
    >>> src.wait_proxy()                                 # doctest: +SKIP
    True
    >>> rgb = src.preview(100)                  # doctest: +SKIP (~3 ms, ~ src.frame(100))
    """

    def __init__(self, path: str | os.PathLike, cache_mb: float = 128, *,
                 fps: float | None = None, proxy: bool = False, proxy_quality: int = 90,
                 proxy_max_side: int | None = 1280,
                 on_progress: ProgressCallback | None = None):
        self.path = Path(path)
        if not self.path.exists():
            raise FileNotFoundError(f"{self.path}: no such video file or image folder")
        if not (isinstance(cache_mb, (int, float)) and 0 <= cache_mb < math.inf):
            raise HumocapError(f"cache_mb: expected a number >= 0, got {cache_mb!r}")
        if fps is not None:
            _check_fps(fps)
        if not (isinstance(proxy_quality, int) and 1 <= proxy_quality <= 100):
            raise HumocapError(f"proxy_quality: expected an integer 1..100, got "
                               f"{proxy_quality!r}")
        if proxy_max_side is not None and not (isinstance(proxy_max_side, int)
                                               and proxy_max_side >= 16):
            raise HumocapError(f"proxy_max_side: expected None or an integer >= 16, got "
                               f"{proxy_max_side!r}")
        _check_callback(on_progress)
        if self.path.is_dir():
            self._reader: _VideoFile | _ImageFolder = _ImageFolder(self.path)
        else:
            self._reader = _VideoFile(self.path)
        if fps is None:
            fps = self._reader.fps
        if fps is None:
            self._reader.close()
            raise FileFormatError(self.path, "the video does not tell its frame rate; "
                                  "pass fps=")
        self.fps = float(fps)
        self.n_frames = self._reader.n_frames
        self.size = self._reader.size
        self._cache = _FrameCache(int(cache_mb * 2**20))
        self._lock = threading.Lock()  # the decoder: one frame at a time
        self._cache_lock = threading.Lock()  # the cache: held briefly, never while decoding
        self._closed = False
        self._fingerprint: str | None = None
        self._proxy: _Proxy | None = None
        self._proxy_quality = proxy_quality
        self._proxy_max_side = proxy_max_side
        self._on_progress = on_progress
        if proxy:
            self.start_proxy(on_progress)

    def frame(self, i: int) -> np.ndarray:
        """The frame at index `i`.

        Parameters
        ----------
        i : int
            0-based frame index, ``0 <= i < len(self)`` (negative indices are not
            counted from the end).

        Returns
        -------
        numpy.ndarray
            Shape ``(height, width, 3)``, RGB, ``uint8``, read-only.

        Raises
        ------
        IndexError
            If `i` is out of range.
        humocap.errors.FileFormatError
            If the frame cannot be decoded, or an image folder's image has another size
            than the first image.
        """
        i = self._index(i)
        with self._cache_lock:
            self._check_open()
            rgb = self._cache.get(i)
        if rgb is not None:
            return rgb
        with self._lock:
            if self._reader.closed:
                raise HumocapError(f"{self.path}: the VideoSource is closed")
            with self._cache_lock:
                rgb = self._cache.peek(i)  # decoded by another thread while we waited?
            if rgb is None:
                rgb = self._decode(i)
                rgb.setflags(write=False)
                with self._cache_lock:
                    self._cache.put(i, rgb)
            return rgb

    def preview(self, i: int, *, bgr: bool = False) -> np.ndarray:
        """Frame `i` for scrubbing: fast once the proxy is built, exact if cached.

        Returns, in this order of preference:

        1. the exact frame, if it is in the frame cache (``frame(i)`` or an earlier
           ``preview(i)`` decoded it, and it has not been evicted);
        2. the proxy's frame, if the proxy has it (see :meth:`start_proxy`): decoded
           from JPEG, scaled back up to :attr:`size` if the proxy stores it smaller,
           close to the exact frame but not equal to it (PSNR about 43 dB on real
           1280x720 footage at quality 90); it is not put in the cache;
        3. otherwise ``frame(i)``: exact, decoded now and cached.

        So for one index the pixels change only between the exact frame and the proxy's
        (exact while cached, the proxy's after eviction, exact again after a
        ``frame(i)``), never between two different proxy frames.  For an image folder
        ``preview`` is :meth:`frame`.

        Parameters
        ----------
        i : int
            0-based frame index, ``0 <= i < len(self)``.
        bgr : bool
            Return OpenCV's BGR channel order (a new array from the cache; the proxy's
            JPEG decodes to it directly), for drawing that ends in OpenCV's encoders.

        Returns
        -------
        numpy.ndarray
            Shape ``(height, width, 3)``, RGB (or BGR), ``uint8``, read-only.

        Raises
        ------
        IndexError, humocap.errors.FileFormatError
            As :meth:`frame`.
        """
        i = self._index(i)
        with self._cache_lock:
            self._check_open()
            rgb = self._cache.get(i, count_miss=False)
        if rgb is None:
            proxy = self._proxy
            frames = proxy.frames if proxy is not None else ()
            jpeg = frames[i] if i < len(frames) else None
            if jpeg is not None:
                return self._decode_proxy(jpeg, bgr)
            rgb = self.frame(i)
        if not bgr:
            return rgb
        image = cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR)
        image.setflags(write=False)
        return image

    def _decode_proxy(self, jpeg: np.ndarray, bgr: bool = False) -> np.ndarray:
        if bgr:
            image = cv2.imdecode(jpeg, cv2.IMREAD_COLOR)
        elif _IMREAD_RGB is not None:
            image = cv2.imdecode(jpeg, _IMREAD_RGB)
        else:  # pragma: no cover - OpenCV < 4.11
            image = cv2.cvtColor(cv2.imdecode(jpeg, cv2.IMREAD_COLOR), cv2.COLOR_BGR2RGB)
        if (image.shape[1], image.shape[0]) != self.size:
            image = cv2.resize(image, self.size, interpolation=cv2.INTER_LINEAR)
        image.setflags(write=False)
        return image

    def _decode(self, i: int, bgr: bool = False) -> np.ndarray:
        """Decode frame `i` (no cache); the single place where decoding happens."""
        return self._reader.read(i, bgr)

    def _index(self, i: int) -> int:
        i = operator.index(i)
        if not 0 <= i < self.n_frames:
            raise IndexError(f"{self.path}: frame {i} is out of range; valid frames are "
                             f"0..{self.n_frames - 1}")
        return i

    def _check_open(self) -> None:
        if self._closed:
            raise HumocapError(f"{self.path}: the VideoSource is closed")

    # --- proxy -------------------------------------------------------------------------

    def start_proxy(self, on_progress: ProgressCallback | None = None) -> None:
        """Start building the scrubbing proxy in a background thread (idempotent).

        The thread opens its own decoder, so it neither waits for nor disturbs
        ``frame()`` calls, reads every frame in order and keeps it JPEG-encoded in
        memory; :meth:`preview` uses each frame as soon as it is encoded.  Calling this
        again while the build runs or after it has ended starts nothing (a build that
        ended with an error is not retried: see :meth:`proxy_info`).  For an image
        folder it does nothing (no proxy is needed).

        Parameters
        ----------
        on_progress : callable, optional
            ``on_progress(done, total)``, called from the proxy thread with ``(0, total)``
            first, then at most 20 times a second, and once more when the build has
            ended (``done == total`` unless it failed); not after :meth:`close`.  It
            replaces the callback given before, if any.  Registered after the build has
            ended (or for an image folder), it is called once, at once, from the calling
            thread.  Keep it short: it delays the build.  If it raises, it is no longer
            called, the build goes on, and the exception is in ``proxy_info().error``.

        Raises
        ------
        humocap.errors.HumocapError
            If the source is closed.
        """
        _check_callback(on_progress)
        with self._cache_lock:
            self._check_open()
            if on_progress is not None:
                self._on_progress = on_progress
            proxy = self._proxy
            if proxy is None and isinstance(self._reader, _VideoFile):
                self._proxy = _Proxy(self._reader, self._proxy_size(), self._proxy_quality,
                                     self._on_progress)
                weakref.finalize(self, self._proxy.stop, wait=False)
                _BUILDS.add(self._proxy)
                return
        if on_progress is None:
            return
        if proxy is None:  # an image folder
            on_progress(self.n_frames, self.n_frames)
        else:
            proxy.set_callback(on_progress)

    @property
    def proxy_progress(self) -> tuple[int, int]:
        """``(done, total)``: frames in the proxy so far and frames of the video;
        ``(0, total)`` before :meth:`start_proxy`, ``(total, total)`` for a folder."""
        info = self.proxy_info()
        return info.done, info.total

    @property
    def proxy_ready(self) -> bool:
        """True once the proxy holds every frame (always for an image folder)."""
        done, total = self.proxy_progress
        return done == total

    def wait_proxy(self, timeout: float | None = None) -> bool:
        """Wait until the proxy build has ended, at most `timeout` seconds.

        Returns
        -------
        bool
            :attr:`proxy_ready`: False if the time ran out, or if the build ended early
            (closed, or an error: see :meth:`proxy_info`).

        Raises
        ------
        humocap.errors.HumocapError
            If no proxy build was started (call :meth:`start_proxy` first).
        """
        proxy = self._proxy
        if proxy is None:
            if isinstance(self._reader, _ImageFolder):
                return True
            raise HumocapError(f"{self.path}: no proxy is being built; call "
                               "start_proxy() first")
        proxy.finished.wait(timeout)
        return self.proxy_ready

    def proxy_info(self) -> ProxyInfo:
        """Progress, memory use, build time and error of the proxy."""
        proxy = self._proxy
        n = self.n_frames
        if proxy is not None:
            return proxy.info()
        if isinstance(self._reader, _ImageFolder):
            return ProxyInfo(n, n, 0, self.size, None, 0.0, None)
        return ProxyInfo(0, n, 0, self._proxy_size(), self._proxy_quality, 0.0, None)

    def _proxy_size(self) -> tuple[int, int]:
        """The size the proxy stores frames at: :attr:`size` fitted in
        ``proxy_max_side`` (never enlarged)."""
        w, h = self.size
        side = self._proxy_max_side
        if side is None or max(w, h) <= side:
            return self.size
        scale = side / max(w, h)
        return max(round(w * scale), 1), max(round(h * scale), 1)

    # -----------------------------------------------------------------------------------

    @property
    def fingerprint(self) -> str:
        """A short hex string identifying the content, stable across machines.

        For a video file, a SHA-256 over the file's size and its first and last MiB; for
        an image folder, over the image files' names and sizes.  It tells a different
        video from this one (it is stored in key-frame files for that); it is not a
        checksum of every byte of a large file.
        """
        if self._fingerprint is None:
            digest = hashlib.sha256()
            for data in self._reader.fingerprint_data():
                digest.update(data)
            self._fingerprint = digest.hexdigest()[:16]
        return self._fingerprint

    def cache_info(self) -> CacheInfo:
        """Hits, misses and memory use of the frame cache (the exact frames; the proxy's
        memory is in :meth:`proxy_info`)."""
        with self._cache_lock:
            return self._cache.info()

    def close(self) -> None:
        """Stop the proxy build, release the decoder, the cached frames and the proxy;
        further ``frame()`` and ``preview()`` calls fail."""
        with self._cache_lock:  # from now on no call starts a proxy or reads a frame
            self._closed = True
            proxy = self._proxy
        if proxy is not None:
            proxy.stop()  # waits for the thread (a frame's work) unless called from it
        with self._lock:  # after a frame() being decoded
            self._reader.close()
            with self._cache_lock:
                self._cache.clear()
                if proxy is not None:
                    proxy.release()

    def __len__(self) -> int:
        return self.n_frames

    def __getitem__(self, i: int) -> np.ndarray:
        return self.frame(i)

    def __iter__(self) -> Iterator[np.ndarray]:
        return self.frames()

    def frames(self, indices: Iterable[int] | None = None, *,
               size: tuple[int, int] | None = None, bgr: bool = False) -> Iterator[np.ndarray]:
        """Exact frames, in order, decoded ahead in a background thread.

        For one pass over the video (export, analysis): decoding runs on while the
        caller works on earlier frames, on a decoder of its own (``frame`` and ``preview``
        stay as fast meanwhile, and the frame cache is left alone).

        Parameters
        ----------
        indices : iterable of int, optional
            0-based frame indices, e.g. ``range(0, len(video), 5)``; default: every frame.
            Increasing indices close together decode on without seeking, the fast way;
            any others are reached by exact seeks, as :meth:`frame` does.
        size : (width, height), optional
            Scale the frames to this size (see :func:`resize`).
        bgr : bool
            Yield OpenCV's BGR channel order instead of RGB: for a pass that ends in
            ``write_video(..., bgr=True)``, with no colour conversion either way.

        Yields
        ------
        numpy.ndarray
            Shape ``(height, width, 3)``, RGB (or BGR), ``uint8``.

        Raises
        ------
        IndexError
            At once, if an index is out of range.
        """
        order = range(self.n_frames) if indices is None else [self._index(i) for i in indices]
        if size is not None:
            _check_size(size)                               # now, not in the thread

        self._check_open()
        scale = size is not None and tuple(size) != self.size

        def stream() -> Iterator[np.ndarray]:
            # A video file gets a capture of its own, decoding on one thread: the shared
            # one stays free for scrubbing, and a core for the caller's work.
            reader = self._reader.twin() if isinstance(self._reader, _VideoFile) else None

            def exact(i: int) -> np.ndarray:
                if reader is not None:
                    self._check_open()              # closing the source ends the pass
                    image = reader.read(i, bgr)
                else:
                    with self._lock:
                        self._check_open()
                        image = self._decode(i, bgr)
                return resize(image, size) if scale else image

            try:
                yield from _pipelined(exact, order)
            finally:
                if reader is not None:
                    reader.close()

        return stream()

    def __enter__(self) -> VideoSource:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()

    def __repr__(self) -> str:
        width, height = self.size
        return (f"VideoSource({str(self.path)!r}, {self.n_frames} frames, "
                f"{width}x{height}, {self.fps:g} fps)")


class _Proxy:
    """The scrubbing proxy of a video file: a thread with its own ``cv2.VideoCapture``
    decodes the file once, in order, and keeps every frame JPEG-encoded.

    ``frames[k]`` is frame k's JPEG (BGR, 1-D ``uint8``) or None until encoded; the
    thread only ever fills empty slots, so readers need no lock.  The thread holds no
    reference to the :class:`VideoSource`, which can therefore be garbage-collected (a
    finalizer then stops the build).
    """

    def __init__(self, video: _VideoFile, size: tuple[int, int], quality: int,
                 on_progress: ProgressCallback | None):
        self.path = video.path
        self.total = video.n_frames
        self.size = size
        self.quality = quality
        self.frames: list[np.ndarray | None] = [None] * self.total
        self.done = 0
        self.nbytes = 0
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
            args=(video.backend, video.stamps if video.stamped else None, video.size))
        self._thread.start()

    def info(self) -> ProxyInfo:
        end = self._ended if self._ended is not None else time.perf_counter()
        return ProxyInfo(self.done, self.total, self.nbytes, self.size, self.quality,
                         end - self._started, self.error)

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
        self.frames = []
        self.nbytes = 0

    def _run(self, backend: int, stamps: np.ndarray | None, full_size: tuple[int, int]):
        frames = self.frames
        try:
            _lower_thread_priority()  # before opening: FFmpeg's threads inherit it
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
                for k in range(self.total):
                    if self._stopping.is_set():
                        return
                    ok, bgr = cap.read()
                    if not ok:
                        raise FileFormatError(self.path, f"the proxy build decoded {k} "
                                              f"of {self.total} frames (has the file "
                                              "changed since it was opened?)")
                    if stamps is not None and cap.get(cv2.CAP_PROP_POS_MSEC) != stamps[k]:
                        raise FileFormatError(self.path, f"frame {k} has another timestamp "
                                              "than when the file was opened (has the "
                                              "file changed?)")
                    if self.size != full_size:
                        bgr = cv2.resize(bgr, self.size, interpolation=interpolation)
                    ok, jpeg = cv2.imencode(".jpg", bgr, params)
                    if not ok:  # pragma: no cover - OpenCV built without JPEG
                        raise HumocapError(f"{self.path}: OpenCV cannot encode JPEG")
                    frames[k] = jpeg
                    self.nbytes += jpeg.nbytes
                    self.done = k + 1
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


def _lower_thread_priority() -> None:
    """Raise the calling thread's nice value by :data:`_PROXY_NICE` (Linux only, where
    the nice value belongs to a thread; elsewhere it would apply to the process)."""
    if not sys.platform.startswith("linux"):
        return
    try:
        tid = threading.get_native_id()
        os.setpriority(os.PRIO_PROCESS, tid,
                       min(os.getpriority(os.PRIO_PROCESS, tid) + _PROXY_NICE, 19))
    except OSError:  # pragma: no cover - e.g. a sandbox forbidding it: run at full speed
        pass


def _check_callback(on_progress: object) -> None:
    if on_progress is not None and not callable(on_progress):
        raise HumocapError(f"on_progress: expected a callable or None, got {on_progress!r}")


class _FrameCache:
    """LRU cache of frames, bounded by the frames' total bytes (not thread-safe: the
    caller holds a lock)."""

    def __init__(self, max_nbytes: int):
        self.max_nbytes = max_nbytes
        self.nbytes = 0
        self.hits = self.misses = 0
        self._frames: OrderedDict[int, np.ndarray] = OrderedDict()

    def get(self, i: int, count_miss: bool = True) -> np.ndarray | None:
        rgb = self._frames.get(i)
        if rgb is None:
            self.misses += count_miss
        else:
            self.hits += 1
            self._frames.move_to_end(i)
        return rgb

    def peek(self, i: int) -> np.ndarray | None:
        """Frame `i` if cached, without counting or reordering."""
        return self._frames.get(i)

    def put(self, i: int, rgb: np.ndarray) -> None:
        if rgb.nbytes > self.max_nbytes:
            return
        self._frames[i] = rgb
        self.nbytes += rgb.nbytes
        while self.nbytes > self.max_nbytes:
            self.nbytes -= self._frames.popitem(last=False)[1].nbytes

    def clear(self) -> None:
        self._frames.clear()
        self.nbytes = 0

    def info(self) -> CacheInfo:
        return CacheInfo(self.hits, self.misses, len(self._frames), self.nbytes,
                         self.max_nbytes)


class _VideoFile:
    """Frame-accurate reading of a video file through one ``cv2.VideoCapture``."""

    def __init__(self, path: Path):
        self.path = path
        self.backend = (cv2.CAP_FFMPEG if cv2.videoio_registry.hasBackend(cv2.CAP_FFMPEG)
                         else cv2.CAP_ANY)
        self._cap = self._open()
        self.closed = False
        ok, bgr = self._cap.read()
        if not ok:
            self.close()
            raise FileFormatError(path, "the video has no decodable frame")
        self.size = (bgr.shape[1], bgr.shape[0])
        # The one sequential pass: the true frame count and every frame's timestamp.
        stamps = [self._cap.get(cv2.CAP_PROP_POS_MSEC)]
        while self._cap.grab():
            stamps.append(self._cap.get(cv2.CAP_PROP_POS_MSEC))
        self.n_frames = len(stamps)
        self.stamps = np.array(stamps)
        # Timestamps identify frames only if they are distinct and increasing.
        self.stamped = bool(np.all(np.diff(self.stamps) > 0))
        self._next = self.n_frames  # the index the next grab() decodes; -1 if unknown
        fps = self._cap.get(cv2.CAP_PROP_FPS)
        if not 0 < fps < math.inf and self.stamped and self.n_frames > 1:
            fps = 1000 * (self.n_frames - 1) / (stamps[-1] - stamps[0])
        self.fps = fps if 0 < fps < math.inf else None
        self._keys = self._key_frames()

    def _open(self) -> cv2.VideoCapture:
        cap = cv2.VideoCapture(str(self.path), self.backend)
        if not cap.isOpened():
            raise FileFormatError(self.path, "OpenCV cannot open this file as a video "
                                  "(not a video, an unsupported codec, or truncated)")
        return cap

    def twin(self) -> _VideoFile:
        """The same file on a capture of its own that decodes on one thread (the frame
        count, timestamps and key frames are shared, not measured again)."""
        twin = copy.copy(self)
        threads = getattr(cv2, "CAP_PROP_N_THREADS", None)
        twin._cap = cv2.VideoCapture(str(self.path), self.backend,
                                     [threads, 1] if threads is not None else [])
        if not twin._cap.isOpened():
            raise FileFormatError(self.path, "OpenCV cannot open this file again (was it "
                                  "moved or deleted?)")
        twin._next, twin.closed = 0, False
        return twin

    def read(self, i: int, bgr: bool = False) -> np.ndarray:
        self._grab(i)
        ok, image = self._cap.retrieve()
        if not ok:
            self._next = -1
            raise FileFormatError(self.path, f"frame {i} could not be decoded")
        return image if bgr else cv2.cvtColor(image, cv2.COLOR_BGR2RGB)

    def _key_frames(self) -> np.ndarray | None:
        """Sorted indices of the key frames, from the packets (not decoded); None if
        OpenCV cannot tell."""
        flag = getattr(cv2, "CAP_PROP_LRF_HAS_KEY_FRAME", None)
        if self.backend != cv2.CAP_FFMPEG or flag is None:
            return None
        raw = cv2.VideoCapture(str(self.path), cv2.CAP_FFMPEG, [cv2.CAP_PROP_FORMAT, -1])
        places = []
        while raw.grab():  # packets come in decoding order: place them by timestamp
            if raw.get(flag):
                places.append(raw.get(cv2.CAP_PROP_POS_MSEC) if self.stamped
                              else raw.get(cv2.CAP_PROP_POS_FRAMES) - 1)
        raw.release()
        table = self.stamps if self.stamped else np.arange(self.n_frames)
        keys = np.searchsorted(table, np.intersect1d(table, places))
        return keys if len(keys) else None

    def _seek_start(self, i: int) -> int:
        """The frame a seek to `i` starts decoding at (an estimate if key frames are
        unknown)."""
        j = max(i - _OPENCV_SEEK_DELTA, 0)
        if self._keys is None:
            return j
        k = int(np.searchsorted(self._keys, j, side="right")) - 1
        return int(self._keys[max(k, 0)])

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
            if start == 0 or not self.stamped:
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
        if self.stamped:
            t = self._cap.get(cv2.CAP_PROP_POS_MSEC)
            k = int(np.searchsorted(self.stamps, t))
            return k if k < self.n_frames and self.stamps[k] == t else None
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

    def close(self) -> None:
        self._cap.release()
        self.closed = True


class _ImageFolder:
    """A folder of numbered images, read one file per frame."""

    def __init__(self, path: Path):
        self.path = path
        self.fps = 25.0
        self.closed = False
        self._files = sorted((p for p in path.iterdir()
                              if p.suffix.lower() in IMAGE_SUFFIXES and p.is_file()
                              and not p.name.startswith(".")),
                             key=lambda p: _natural_key(p.name))
        if not self._files:
            raise FileFormatError(path, "the folder holds no images (expected files "
                                  f"ending in {', '.join(sorted(IMAGE_SUFFIXES))})")
        self.n_frames = len(self._files)
        first = self._imread(self._files[0])
        self.size = (first.shape[1], first.shape[0])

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


def _check_fps(fps: float) -> None:
    if not (isinstance(fps, (int, float)) and 0 < fps < math.inf):
        raise HumocapError(f"fps: expected a number > 0, got {fps!r}")


def _natural_key(name: str) -> list[str | int]:
    """Sort key putting ``frame2.png`` before ``frame10.png``."""
    return [int(part) if part.isdigit() else part.lower()
            for part in re.split(r"(\d+)", name)]


def write_video(path: str | os.PathLike, frames: Iterable[np.ndarray], fps: float, *,
                bgr: bool = False, codec: str | None = None) -> None:
    """Write RGB frames to a video file.

    Encoding runs in a background thread (FFmpeg's encoder on every core, through
    PyAV) while the caller makes the next frames.

    Parameters
    ----------
    path : str or os.PathLike
        Output file, ``.mp4`` or ``.avi``.  It is replaced atomically when the last frame
        is written: on an error, or if the process dies, an existing file is left as it was.
    frames : iterable of numpy.ndarray
        RGB ``uint8`` frames of shape ``(height, width, 3)``, all of one size.
    fps : float
        Frames per second, > 0.
    bgr : bool
        The frames are in OpenCV's BGR order (as ``VideoSource.frames(bgr=True)`` yields
        them), not RGB.
    codec : {"mpeg4", "h264", "mjpeg"}, optional
        ``"mpeg4"`` (MPEG-4 Part 2, the default for .mp4: the fastest; desktop players,
        not browsers), ``"h264"`` (.mp4 only, even sizes only: plays in browsers and
        JupyterLab; about half as fast) or ``"mjpeg"`` (the default for .avi: every
        frame a JPEG, for editing software).  MPEG-4 gets 0.33 bits per pixel of a frame
        (3 Mbit/s at 640x480, 30 fps), H.264 x264's constant quality 23 (preset
        ultrafast), Motion JPEG 1.5 bits per pixel.

    Raises
    ------
    humocap.errors.HumocapError
        For another suffix or codec, no frames, a frame of the wrong shape, dtype or size,
        or if the file cannot be written.

    Examples
    --------
    >>> frames = [np.full((64, 96, 3), 10 * i, np.uint8) for i in range(20)]
    >>> write_video("ramp.mp4", frames, fps=25)          # doctest: +SKIP
    """
    path = Path(path)
    codec = _output_codec(path, codec)
    _check_fps(fps)
    if not path.parent.is_dir():
        raise HumocapError(f"{path}: the folder {path.parent} does not exist")
    try:
        import av
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise ImportError("write_video needs PyAV: pip install 'humocap[video]'") from exc
    try:
        with atomic_replace(path, suffix=path.suffix) as tmp:
            _write_frames(av, tmp, frames, fps, codec, bgr, shown=path)
    except OSError as exc:   # a folder we may not write to, a full disk
        raise HumocapError(f"{path}: cannot write the video: {exc.strerror or exc}") from exc
    except av.FFmpegError as exc:
        raise HumocapError(f"{path}: FFmpeg cannot write the video: {exc}") from exc


def _output_codec(path: Path, codec: str | None, size: tuple[int, int] | None = None) -> str:
    """The codec `write_video` uses for `path` (the suffix's default if None); refuses a
    codec the file cannot hold, or (given the frames' ``(width, height)``) cannot encode."""
    suffix = path.suffix.lower()
    if suffix not in _DEFAULT_CODEC:
        raise HumocapError(f"{path}: cannot write {path.suffix!r} videos; use "
                           f"{' or '.join(_DEFAULT_CODEC)}")
    codec = _DEFAULT_CODEC[suffix] if codec is None else codec
    if not isinstance(codec, str) or codec not in _CODECS or suffix not in _CODECS[codec][2]:
        fits = [name for name, spec in _CODECS.items() if suffix in spec[2]]
        raise HumocapError(f"{path}: codec: expected one of {fits} for a {suffix} file, got {codec!r}")
    if size is not None and codec == "h264" and (size[0] % 2 or size[1] % 2):
        raise HumocapError(f"{path}: H.264 needs an even width and height, the frames are "
                           f"{size[0]}x{size[1]}; use codec='mpeg4'")
    return codec


def _time_base(fps: float) -> Fraction:
    """``1 / fps`` as a fraction with a denominator of at most 65535 (MPEG-4's limit), exact
    for the usual rates (25, 30000/1001, 60000/1001...)."""
    return (1 / Fraction(fps)).limit_denominator(65535)


def _write_frames(av, file: Path, frames: Iterable[np.ndarray], fps: float, codec: str,
                  bgr: bool, shown: Path) -> None:
    """Encode `frames` into `file`; errors name `shown`, the file the user asked for."""
    encoder, pix_fmt, _, bits_per_pixel, options = _CODECS[codec]
    # .mp4: the index (moov) ahead of the frames, so that a browser plays while it loads
    out = av.open(str(file), "w", options={"movflags": "+faststart"} if file.suffix.lower() == ".mp4" else {})
    stream = None
    width = height = 0
    planar = False          # feed I420 made here (cheap, parallel) instead of FFmpeg's swscale

    def checked() -> Iterator[tuple[int, np.ndarray]]:
        nonlocal stream, width, height, planar
        for n, image in enumerate(frames):
            image = check_frame(image, f"{shown}: frame {n}")
            if stream is None:
                height, width = image.shape[:2]
                _output_codec(shown, codec, (width, height))
                try:
                    stream = out.add_stream(encoder, rate=1 / _time_base(fps), options=options)
                except ValueError as exc:                   # av.codec.codec.UnknownCodecError
                    raise HumocapError(f"{shown}: this FFmpeg (PyAV's) has no {encoder} encoder; "
                                       "use codec='mpeg4'") from exc
                stream.width, stream.height, stream.pix_fmt = width, height, pix_fmt
                cc = stream.codec_context
                if bits_per_pixel is not None:
                    stream.bit_rate = round(bits_per_pixel * width * height * fps)
                    # a second's worth of slack, as OpenCV's writer gives: with FFmpeg's
                    # default, frames of a pan after a still shot are starved of bits
                    cc.bit_rate_tolerance = stream.bit_rate
                # BT.601 colours (what OpenCV's and FFmpeg's RGB -> YUV conversions use),
                # said in an .mp4 file: players would take BT.709 for HD otherwise
                cc.colorspace = cc.color_primaries = cc.color_trc = 6      # SMPTE 170M
                cc.color_range = 2 if pix_fmt == "yuvj420p" else 1        # full (JPEG) or video
                cc.thread_count = 0                             # one per core
                if encoder != "libx264":                        # x264 threads by itself
                    cc.thread_type = "SLICE"
                planar = pix_fmt == "yuv420p" and width % 2 == 0 and height % 2 == 0
            elif image.shape[:2] != (height, width):
                raise HumocapError(f"{shown}: frame {n} is {image.shape[1]}x{image.shape[0]}, "
                                   f"frame 0 was {width}x{height}")
            # a new array either way: `frames` may reuse its arrays while this one is encoded
            if planar:
                yield n, cv2.cvtColor(image, cv2.COLOR_BGR2YUV_I420 if bgr else cv2.COLOR_RGB2YUV_I420)
            else:
                yield n, image.copy()
        if stream is None:
            raise HumocapError(f"{shown}: no frames to write")

    def encode(item: tuple[int, np.ndarray]) -> None:
        n, data = item
        frame = av.VideoFrame.from_ndarray(data, format="yuv420p" if planar else
                                           ("bgr24" if bgr else "rgb24"))
        frame.pts = n
        out.mux(stream.encode(frame))

    try:
        # Encoding (a background thread) overlaps with making the next frames (here).
        deque(_pipelined(encode, checked()), maxlen=0)
        out.mux(stream.encode(None))                            # flush the encoder
    except BaseException:
        with contextlib.suppress(av.FFmpegError, OSError):      # keep the first error
            out.close()
        raise
    out.close()


def _check_size(size: object) -> tuple[int, int]:
    try:
        w, h = (operator.index(v) for v in size)
    except (TypeError, ValueError):
        raise HumocapError(f"size: expected (width, height) in whole pixels, got {size!r}") from None
    if not (1 <= w <= 1 << 15 and 1 <= h <= 1 << 15):
        raise HumocapError(f"size: expected (width, height) of 1 to 32768 pixels, got {size!r}")
    return w, h


def resize(frame_rgb: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """The frame scaled to ``size = (width, height)``: area averaging down, bilinear up."""
    frame = check_frame(frame_rgb)
    w, h = _check_size(size)
    if (w, h) == (frame.shape[1], frame.shape[0]):
        return frame.copy()
    shrink = w < frame.shape[1] and h < frame.shape[0]
    return cv2.resize(frame, (w, h), interpolation=cv2.INTER_AREA if shrink else cv2.INTER_LINEAR)


def _pipelined(fn: Callable, items: Iterable, ahead: int = _AHEAD) -> Iterator:
    """``fn(item)`` for each item, in order, computed by one background thread.

    The items are drawn here, in the caller's thread, at most `ahead` before the result
    being handed out; one worker keeps `fn`'s calls in order (sequential decoding stays
    sequential).  An exception in `fn` is raised here, at its item's turn; closing the
    iterator early cancels the calls not yet started.
    """
    with ThreadPoolExecutor(1, thread_name_prefix="humocap-io") as pool:
        pending: deque = deque()
        try:
            for item in items:
                pending.append(pool.submit(fn, item))
                if len(pending) >= ahead:
                    yield pending.popleft().result()
            while pending:
                yield pending.popleft().result()
        finally:
            pool.shutdown(wait=True, cancel_futures=True)
            close = getattr(items, "close", None)       # a generator feeding us: end it too
            if close is not None:
                close()
