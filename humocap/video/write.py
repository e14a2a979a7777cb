"""Writing frames to a video file through PyAV: :func:`write_video` and :func:`check_output`.

Codecs: MPEG-4 Part 2 (``.mp4``/``.avi``, the fastest), H.264 (``.mp4``, for browsers)
and Motion JPEG (``.avi``).  Colours are BT.601, said in the file.  Every write is atomic
(:func:`humocap.io.files.atomic_replace`): on an error an existing file is left as it was.
"""

from __future__ import annotations

import contextlib
import os
from collections import deque
from collections.abc import Iterable, Iterator
from fractions import Fraction
from pathlib import Path

import cv2
import numpy as np

from humocap._validation import check_frame
from humocap.errors import HumocapError
from humocap.io.files import atomic_replace

from .decode import check_fps
from .threads import pipelined

__all__ = ["CODECS", "check_output", "output_codec", "time_base", "write_video"]

#: write_video's codecs: name -> (FFmpeg encoder, pixel format, suffixes, bits per pixel
#: of a frame (None: the encoder's constant quality), encoder options).
CODECS = {
    "mpeg4": ("mpeg4", "yuv420p", (".mp4", ".avi"), 0.33, {}),
    "h264": ("libx264", "yuv420p", (".mp4",), None, {"preset": "ultrafast", "crf": "23"}),
    "mjpeg": ("mjpeg", "yuvj420p", (".avi",), 1.5, {}),
}
_DEFAULT_CODEC = {".mp4": "mpeg4", ".avi": "mjpeg"}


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

    See Also
    --------
    check_output : the same checks of the path and codec, before any work.

    Examples
    --------
    >>> frames = [np.full((64, 96, 3), 10 * i, np.uint8) for i in range(20)]
    >>> write_video("ramp.mp4", frames, fps=25)          # doctest: +SKIP
    """
    path = Path(path)
    codec = check_output(path, codec)
    check_fps(fps)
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


def check_output(path: str | os.PathLike, codec: str | None = None, *,
                 size: tuple[int, int] | None = None) -> str:
    """The codec :func:`write_video` would use for `path`, or a HumocapError now.

    For checking an export before its work starts (rendering every frame only to find
    that the suffix was wrong).

    Parameters
    ----------
    path : str or os.PathLike
        The output file; its suffix (``.mp4`` or ``.avi``) picks the default codec.
    codec : {"mpeg4", "h264", "mjpeg"}, optional
        See :func:`write_video`; None: the suffix's default.
    size : (width, height), optional
        The frames' size, if known: H.264 needs even sizes.

    Returns
    -------
    str
        The codec's name.

    Raises
    ------
    humocap.errors.HumocapError
        For another suffix, a codec the file cannot hold, or a size the codec cannot
        encode; the message names the file.

    Examples
    --------
    >>> check_output("walk.mp4")
    'mpeg4'
    >>> check_output("walk.avi", "h264")
    Traceback (most recent call last):
    ...
    humocap.errors.HumocapError: walk.avi: codec: expected one of ['mpeg4', 'mjpeg'] for a .avi file, got 'h264'
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in _DEFAULT_CODEC:
        raise HumocapError(f"{path}: cannot write {path.suffix!r} videos; use "
                           f"{' or '.join(_DEFAULT_CODEC)}")
    codec = _DEFAULT_CODEC[suffix] if codec is None else codec
    if not isinstance(codec, str) or codec not in CODECS or suffix not in CODECS[codec][2]:
        fits = [name for name, spec in CODECS.items() if suffix in spec[2]]
        raise HumocapError(f"{path}: codec: expected one of {fits} for a {suffix} file, got {codec!r}")
    if size is not None and codec == "h264" and (size[0] % 2 or size[1] % 2):
        raise HumocapError(f"{path}: H.264 needs an even width and height, the frames are "
                           f"{size[0]}x{size[1]}; use codec='mpeg4'")
    return codec


def output_codec(path: Path, codec: str | None, size: tuple[int, int] | None = None) -> str:
    """Deprecated: :func:`check_output` with a positional `size` (the old private
    ``humocap.video._output_codec``, kept for one release)."""
    return check_output(path, codec, size=size)


def time_base(fps: float) -> Fraction:
    """``1 / fps`` as a fraction with a denominator of at most 65535 (MPEG-4's limit), exact
    for the usual rates (25, 30000/1001, 60000/1001...)."""
    return (1 / Fraction(fps)).limit_denominator(65535)


def _write_frames(av, file: Path, frames: Iterable[np.ndarray], fps: float, codec: str,
                  bgr: bool, shown: Path) -> None:
    """Encode `frames` into `file`; errors name `shown`, the file the user asked for."""
    encoder, pix_fmt, _, bits_per_pixel, options = CODECS[codec]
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
                check_output(shown, codec, size=(width, height))
                try:
                    stream = out.add_stream(encoder, rate=1 / time_base(fps), options=options)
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
        deque(pipelined(encode, checked()), maxlen=0)
        out.mux(stream.encode(None))                            # flush the encoder
    except BaseException:
        with contextlib.suppress(av.FFmpegError, OSError):      # keep the first error
            out.close()
        raise
    out.close()
