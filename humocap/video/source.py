"""The public reader: :class:`VideoSource`, the frames of a video file or an image folder.

It puts the package's pieces together: a decoder (:mod:`~humocap.video.decode`) behind a
lock, the frame table (:mod:`~humocap.video.count`), the frame cache
(:mod:`~humocap.video.cache`) and the scrubbing proxy (:mod:`~humocap.video.proxy`).
Conventions are the package's (:mod:`humocap.video`): 0-based integer frame indices, RGB
``uint8`` frames ``(height, width, 3)``, sizes ``(width, height)``.
"""

from __future__ import annotations

import hashlib
import math
import os
import threading
import weakref
from collections.abc import Iterable, Iterator
from numbers import Integral
from pathlib import Path

import cv2
import numpy as np

from humocap.errors import FileFormatError, HumocapError

from .cache import CacheInfo, FrameCache
from .count import CountInfo
from .decode import ImageFolder, VideoFile, check_fps, range_error
from .image import check_size, resize
from .proxy import ProgressCallback, Proxy, ProxyInfo, check_callback, default_proxy_mb
from .threads import pipelined

__all__ = ["FrameIndexError", "VideoSource"]

# Decode JPEG straight to RGB where OpenCV can (4.11+), else BGR + one conversion.
_IMREAD_RGB = getattr(cv2, "IMREAD_COLOR_RGB", None)


class FrameIndexError(HumocapError, TypeError):
    """A frame index that is not an integer (a float, a bool, a string...).

    A :class:`~humocap.errors.HumocapError`, and a ``TypeError`` as before.
    """


def check_index(i: object, path: Path) -> int:
    """`i` as an int if it is an integer index (``int`` or a NumPy integer, not a bool)."""
    if isinstance(i, (bool, np.bool_)) or not isinstance(i, (Integral, np.integer)):
        hint = " (frame indices are 0-based integers: int(...) a whole number first)" \
            if isinstance(i, (float, np.floating)) else ""
        raise FrameIndexError(f"{path}: frame: expected an integer index, got {i!r} "
                              f"({type(i).__name__}){hint}")
    return int(i)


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
        frames of 1280x720.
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
    proxy_mb : float, optional
        The most memory in MiB the proxy's JPEGs take; the others are read back from its
        temporary file.  Default: 64, or 1/128 of the machine's memory if less
        (:func:`humocap.video.proxy.default_proxy_mb`).  0: every preview reads its JPEG
        from the file (the page cache, usually).
    proxy_dir : str or os.PathLike, optional
        The folder of the proxy's temporary file (default: the system's temporary folder,
        ``tempfile.gettempdir()``).  It needs about 120 KB a 1280x720 frame at quality 90
        (3.6 GB for 20 minutes at 25 fps); the file is deleted when the source is closed
        or the process ends, however it ends.
    on_progress : callable, optional
        ``on_progress(done, total)`` while the proxy builds (see :meth:`start_proxy`).

    Attributes
    ----------
    path : pathlib.Path
        The file or folder.
    n_frames : int
        Number of frames (also ``len(src)``): the frames that sequential decoding yields,
        from the container's index where that is exact, else counted by decoding (see
        *Frame count* below and :meth:`count_info`).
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

    *Frame count.*  Opening a video reads its first frame and the container's index, not
    the frames: an MP4/MOV or AVI whose index lists every frame, all of whose data are in
    the file, opens in milliseconds whatever its length, with ``len()`` final at once
    (``count_info().source == "index"``; the rules are in :mod:`humocap.video.count`).
    ``CAP_PROP_FRAME_COUNT`` alone is not trusted: a truncated file still reports its
    full length.  Any other file (Matroska/WebM, a truncated or edited MP4, variable frame
    rate with B-frames) is counted by decoding it with ``grab()`` (about 2-3 ms a HD
    frame) and reading its packets once for the key frames: at once if the container says
    it has at most 250 frames, otherwise in a low-priority background thread.  Until that
    pass ends, ``len()`` is the container's estimate (``count_info().final`` is False)
    and ``frame(i)`` waits until the pass has decoded frame ``i``; when it ends, ``len()``
    becomes the number of frames that decoded, which may be smaller or larger than the
    estimate: a frame past the end then raises ``IndexError``, and one past the estimate
    was out of range until then.  :meth:`wait_count` waits for the final count.

    *Random access.*  A random access seeks with
    ``CAP_PROP_POS_FRAMES`` and checks the timestamp of the decoded frame against the
    recorded one; if the seek landed elsewhere, it seeks further back and decodes
    forward.  Reading ``i, i + 1, ...`` decodes on without seeking, and so does a jump
    ahead that a seek would not shorten (OpenCV's seek to ``i`` decodes from the key
    frame before ``i - 16``).  A seek on long-GOP H.264 costs the decoding of every frame
    from that key frame (120-190 ms at 1280x720 on a 2-core machine): keep `cache_mb`
    large enough for the frames you go back to, and scrub with :meth:`preview`.

    The *proxy* is a lossy intra-frame copy for scrubbing: a background thread with its
    own decoder reads the video once from start to end (4-10 ms per 1280x720 frame) and
    stores every frame JPEG-encoded (about 120 KB per 1280x720 frame at quality 90) in a
    temporary file, keeping the most recently used ones in memory up to `proxy_mb`;
    ``preview(i)`` then reads and decodes one JPEG (2-3 ms) instead of seeking.  The thread
    runs at a lower priority (on Linux) so that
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
    >>> rgb = src.preview(100)    # ~3 ms, close to src.frame(100)  # doctest: +SKIP
    """

    def __init__(self, path: str | os.PathLike, cache_mb: float = 128, *,
                 fps: float | None = None, proxy: bool = False, proxy_quality: int = 90,
                 proxy_max_side: int | None = 1280, proxy_mb: float | None = None,
                 proxy_dir: str | os.PathLike | None = None,
                 on_progress: ProgressCallback | None = None):
        self.path = Path(path)
        if not self.path.exists():
            raise FileNotFoundError(f"{self.path}: no such video file or image folder")
        if not (isinstance(cache_mb, (int, float)) and 0 <= cache_mb < math.inf):
            raise HumocapError(f"cache_mb: expected a number >= 0, got {cache_mb!r}")
        if fps is not None:
            check_fps(fps)
        if not (isinstance(proxy_quality, int) and 1 <= proxy_quality <= 100):
            raise HumocapError(f"proxy_quality: expected an integer 1..100, got "
                               f"{proxy_quality!r}")
        if proxy_max_side is not None and not (isinstance(proxy_max_side, int)
                                               and proxy_max_side >= 16):
            raise HumocapError(f"proxy_max_side: expected None or an integer >= 16, got "
                               f"{proxy_max_side!r}")
        if proxy_mb is None:
            proxy_mb = default_proxy_mb()
        if not (isinstance(proxy_mb, (int, float)) and not isinstance(proxy_mb, bool)
                and 0 <= proxy_mb < math.inf):
            raise HumocapError(f"proxy_mb: expected None or a number >= 0, got {proxy_mb!r}")
        if proxy_dir is not None and not Path(proxy_dir).is_dir():
            raise HumocapError(f"proxy_dir: {proxy_dir} is not a folder")
        check_callback(on_progress)
        if self.path.is_dir():
            self._reader: VideoFile | ImageFolder = ImageFolder(self.path)
        else:
            self._reader = VideoFile(self.path)
        if fps is None:
            fps = self._reader.fps
        if fps is None:
            self._reader.close()
            raise FileFormatError(self.path, "the video does not tell its frame rate; "
                                  "pass fps=")
        self.fps = float(fps)
        self.size = self._reader.size
        weakref.finalize(self, self._reader.interrupt)  # a forgotten source stops its count
        self._cache = FrameCache(int(cache_mb * 2**20))
        self._lock = threading.Lock()  # the decoder: one frame at a time
        self._cache_lock = threading.Lock()  # the cache: held briefly, never while decoding
        self._closed = False
        self._fingerprint: str | None = None
        self._proxy: Proxy | None = None
        self._proxy_quality = proxy_quality
        self._proxy_max_side = proxy_max_side
        self._proxy_nbytes = int(proxy_mb * 2**20)
        self._proxy_dir = None if proxy_dir is None else Path(proxy_dir)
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
        FrameIndexError
            If `i` is not an integer (``1.0``, ``True``, ``"3"``): a HumocapError and a
            TypeError.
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
        IndexError, FrameIndexError, humocap.errors.FileFormatError
            As :meth:`frame`.
        """
        i = self._index(i)
        with self._cache_lock:
            self._check_open()
            rgb = self._cache.get(i, count_miss=False)
        if rgb is None:
            proxy = self._proxy
            jpeg = proxy.store.get(i) if proxy is not None else None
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
        try:
            return self._reader.read(i, bgr)
        except InterruptedError:  # the count's decoding pass was stopped: closed
            raise HumocapError(f"{self.path}: the VideoSource is closed") from None

    def _index(self, i: int) -> int:
        i = check_index(i, self.path)
        if not 0 <= i < self.n_frames:
            raise range_error(self.path, i, self.n_frames)
        return i

    @property
    def n_frames(self) -> int:
        """Number of frames, ``len(self)``: see :meth:`count_info` for how it was found."""
        return self._reader.n_frames

    def _check_open(self) -> None:
        if self._closed:
            raise HumocapError(f"{self.path}: the VideoSource is closed")

    # --- proxy -------------------------------------------------------------------------

    def start_proxy(self, on_progress: ProgressCallback | None = None) -> None:
        """Start building the scrubbing proxy in a background thread (idempotent).

        The thread opens its own decoder, so it neither waits for nor disturbs
        ``frame()`` calls, reads every frame in order and stores it JPEG-encoded (on
        disk, the most recent in memory up to `proxy_mb`); :meth:`preview` uses each
        frame as soon as it is encoded.  If the frame count is still being decoded (see
        :meth:`count_info`), the build starts when it is final.  Calling this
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
        check_callback(on_progress)
        with self._cache_lock:
            self._check_open()
            if on_progress is not None:
                self._on_progress = on_progress
            proxy = self._proxy
            if proxy is None and isinstance(self._reader, VideoFile):
                self._proxy = Proxy(self._reader, self._proxy_size(), self._proxy_quality,
                                    self._proxy_nbytes, self._proxy_dir, self._on_progress)
                weakref.finalize(self, self._proxy.stop, wait=False)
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
            if isinstance(self._reader, ImageFolder):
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
        if isinstance(self._reader, ImageFolder):
            return ProxyInfo(n, n, 0, self.size, None, 0.0, None, 0, 0)
        return ProxyInfo(0, n, 0, self._proxy_size(), self._proxy_quality, 0.0, None,
                         self._proxy_nbytes, 0)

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

    def count_info(self) -> CountInfo:
        """How :attr:`n_frames` (``len(self)``) was found, and whether it is final.

        For an image folder: the files, final.  For a video file see the class notes:
        ``source`` is ``"index"`` (exact, from the container), ``"decoded"`` (counted by
        decoding) or ``"estimate"`` (the container's header while a background pass
        decodes the file to count it).
        """
        reader = self._reader
        if isinstance(reader, ImageFolder):
            n = reader.n_frames
            return CountInfo(n, "files", True, None, n, 0.0, None)
        return reader.table.info()

    def wait_count(self, timeout: float | None = None) -> bool:
        """Wait until the frame count is final (see :meth:`count_info`), at most
        `timeout` seconds; True if it is.  Returns at once when it is already."""
        reader = self._reader
        return isinstance(reader, ImageFolder) or reader.table.wait_final(timeout)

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
        self._reader.interrupt()  # a frame() waiting for the count gives up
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
        FrameIndexError
            At once, if an index is not an integer.
        """
        order = self._every_frame() if indices is None else [self._index(i) for i in indices]
        if size is not None:
            check_size(size)                               # now, not in the thread

        self._check_open()
        scale = size is not None and tuple(size) != self.size

        def stream() -> Iterator[np.ndarray]:
            # A video file gets a capture of its own, decoding on one thread: the shared
            # one stays free for scrubbing, and a core for the caller's work.
            reader = self._reader.twin() if isinstance(self._reader, VideoFile) else None

            def exact(i: int) -> np.ndarray:
                if reader is not None:
                    self._check_open()              # closing the source ends the pass
                    try:
                        image = reader.read(i, bgr)
                    except InterruptedError:        # the count was stopped: closed
                        raise HumocapError(f"{self.path}: the VideoSource is closed") from None
                else:
                    with self._lock:
                        self._check_open()
                        image = self._decode(i, bgr)
                return resize(image, size) if scale else image

            try:
                yield from pipelined(exact, order)
            finally:
                if reader is not None:
                    reader.close()

        return stream()

    def _every_frame(self) -> Iterator[int]:
        """0, 1, ... up to the last frame, as far as the count finds frames."""
        k = 0
        try:
            while k < self.n_frames and self._reader.has_frame(k):
                yield k
                k += 1
        except InterruptedError:                    # the count was stopped: closed
            raise HumocapError(f"{self.path}: the VideoSource is closed") from None

    def __enter__(self) -> VideoSource:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()

    def __repr__(self) -> str:
        width, height = self.size
        return (f"VideoSource({str(self.path)!r}, {self.n_frames} frames, "
                f"{width}x{height}, {self.fps:g} fps)")
