"""humocap.video: VideoSource (frame-accurate random access, LRU cache, scrubbing proxy,
fingerprint) and write_video.

Synthetic clips carry their frame index as a row of eight black/white 16x16 blocks (one
bit each), big enough to survive MPEG-4 and Motion JPEG compression, so a test can tell which
frame it got.  Real footage comes from ../shared/data (see its MANIFEST.md).
"""

from __future__ import annotations

import contextlib
import functools
import gc
import math
import os
import re
import shutil
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import cv2
import numpy as np
import pytest

from humocap.errors import FileFormatError, HumocapError
from humocap.video import VideoSource, write_video
from humocap.video import count as video_count
from humocap.video import proxy as video_proxy
from humocap.video.proxy import default_proxy_mb

REAL_CAPTURE = cv2.VideoCapture  # before any test replaces it
DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data"
N_FRAMES, WIDTH, HEIGHT, FPS = 40, 128, 96, 20.0
KINDS = ["mp4", "avi", "folder"]


def real_video(name: str) -> Path:
    """A file of the shared real data; fails (never skips) if it is missing."""
    path = DATA / "video" / name
    if not path.is_file():
        pytest.fail(f"real test data missing: {path} (see ../shared/data/MANIFEST.md)")
    return path


def synthetic_frame(i: int) -> np.ndarray:
    """Frame `i`: its index in binary blocks on top, a red square moving below."""
    rgb = np.full((HEIGHT, WIDTH, 3), 60, np.uint8)
    for bit in range(8):
        rgb[:16, 16 * bit:16 * bit + 16] = 255 if i >> bit & 1 else 0
    x = 2 * i
    rgb[40:72, x:x + 32] = (255, 0, 0)
    return rgb


def index_of(rgb: np.ndarray) -> int:
    """The frame index a synthetic frame carries."""
    bits = [rgb[4:12, 16 * bit + 4:16 * bit + 12].mean() > 127 for bit in range(8)]
    return sum(int(b) << bit for bit, b in enumerate(bits))


def write_clip(path: Path, kind: str, frames: list[np.ndarray]) -> Path:
    if kind == "folder":
        path.mkdir()
        for i, rgb in enumerate(frames):  # unpadded names: only a natural sort is right
            cv2.imwrite(str(path / f"frame{i}.png"), cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
        (path / "notes.txt").write_text("not a frame")
        return path
    path = path.with_suffix("." + kind)
    write_video(path, frames, FPS)
    return path


@pytest.fixture(scope="module", params=KINDS)
def clip(request, tmp_path_factory) -> Path:
    frames = [synthetic_frame(i) for i in range(N_FRAMES)]
    return write_clip(tmp_path_factory.mktemp("clip") / "clip", request.param, frames)


def decode_sequentially(path: Path) -> Iterator[np.ndarray]:
    """Every frame by plain sequential decoding with OpenCV (the reference), RGB."""
    if path.is_dir():
        files = sorted(path.glob("*.png"), key=lambda p: int(p.stem[len("frame"):]))
        yield from (cv2.cvtColor(cv2.imread(str(p)), cv2.COLOR_BGR2RGB) for p in files)
        return
    cap = REAL_CAPTURE(str(path))
    while True:
        ok, bgr = cap.read()
        if not ok:
            return
        yield cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)


def access_order(n: int, rng: np.random.Generator, k: int) -> list[int]:
    """`k` shuffled indices, then a backward step, a repeat and a short forward run."""
    order = [int(i) for i in rng.permutation(n)[:k]]
    last = order[-1]
    return [*order, max(last - 1, 0), max(last - 1, 0), *range(n - 5, n)]


class FaultyCapture:
    """A cv2.VideoCapture whose frame seeks land `offset` frames off, optionally without
    timestamps or frame rate, like files with a bad index or no pts."""

    def __init__(self, *args, offset: int = 0, timestamps: bool = True,
                 fps: bool = True, on_seek=None):
        self._cap = REAL_CAPTURE(*args)
        self._offset, self._on_seek = offset, on_seek
        self._hidden = {prop for prop, shown in [(cv2.CAP_PROP_POS_MSEC, timestamps),
                                                 (cv2.CAP_PROP_FPS, fps)] if not shown}

    def set(self, prop: int, value: float) -> bool:
        if prop == cv2.CAP_PROP_POS_FRAMES:
            if self._on_seek:
                self._on_seek(int(value))
            value = max(value + self._offset, 0)
        return self._cap.set(prop, value)

    def get(self, prop: int) -> float:
        return 0.0 if prop in self._hidden else self._cap.get(prop)

    def __getattr__(self, name: str):
        return getattr(self._cap, name)


# --- reading back ---------------------------------------------------------------------

def test_reads_back_length_fps_size_and_every_frame_in_order(clip):
    fps = 25.0 if clip.is_dir() else FPS  # an image folder has no frame rate of its own
    with VideoSource(clip) as src:
        assert (len(src), src.n_frames, src.fps, src.size) == (N_FRAMES, N_FRAMES, fps,
                                                               (WIDTH, HEIGHT))
        assert src.path == clip
        assert f"{clip.name}', {N_FRAMES} frames, {WIDTH}x{HEIGHT}" in repr(src)
        frames = list(src)
    assert all(f.shape == (HEIGHT, WIDTH, 3) and f.dtype == np.uint8 for f in frames)
    assert [index_of(f) for f in frames] == list(range(N_FRAMES))


@pytest.mark.parametrize("kind", KINDS)
def test_frames_are_rgb(tmp_path, kind):
    colours = [(255, 0, 0), (0, 255, 0), (0, 0, 255)]
    frames = [np.full((HEIGHT, WIDTH, 3), c, np.uint8) for c in colours for _ in range(4)]
    with VideoSource(write_clip(tmp_path / "rgb", kind, frames)) as src:
        means = [src.frame(i).reshape(-1, 3).mean(axis=0) for i in (0, 4, 8)]
    np.testing.assert_allclose(means, colours, atol=8)


def test_image_folder_frame_rate_defaults_to_25_and_can_be_set(tmp_path):
    folder = write_clip(tmp_path / "f", "folder", [synthetic_frame(i) for i in range(3)])
    assert VideoSource(folder).fps == 25.0
    assert VideoSource(folder, fps=29.97).fps == 29.97
    with pytest.raises(HumocapError, match="fps"):
        VideoSource(folder, fps=0)


# --- frame-accurate random access -----------------------------------------------------

def test_random_access_equals_sequential_decoding(clip, rng):
    reference = list(decode_sequentially(clip))
    with VideoSource(clip, cache_mb=0) as src:
        for i in access_order(N_FRAMES, rng, N_FRAMES):
            rgb = src.frame(i)
            assert index_of(rgb) == i
            assert np.array_equal(rgb, reference[i]), f"frame {i}"


@pytest.mark.parametrize("name, k", [("openpose_examples_media_video.avi", 50),
                                     ("pose2sim_single_person/cam01.mp4", 20),
                                     ("pose2sim_single_person/cam02.mp4", 20)])
def test_random_access_equals_sequential_decoding_on_real_video(name, k, rng):
    """Long-GOP H.264 (the .avi, cam01) and VP9 (cam02) from real cameras."""
    path = real_video(name)
    with VideoSource(path, cache_mb=0) as src:
        order = access_order(len(src), rng, k)
        reference, n = {}, 0  # only the frames needed: all of them take 0.6 GB
        for n, rgb in enumerate(decode_sequentially(path), 1):
            if n - 1 in order:
                reference[n - 1] = rgb
        assert len(src) == n
        for i in order:
            assert np.array_equal(src.frame(i), reference[i]), f"{name} frame {i}"


def test_reading_on_does_not_seek(monkeypatch, tmp_path):
    path = write_clip(tmp_path / "clip", "mp4", [synthetic_frame(i) for i in range(30)])
    seeks: list[int] = []
    monkeypatch.setattr(cv2, "VideoCapture", functools.partial(
        FaultyCapture, on_seek=seeks.append))
    with VideoSource(path, cache_mb=0) as src:
        src.frame(20)  # opening leaves the decoder at frame 2: it may decode on to 20
        assert seeks in ([], [20])
        before = list(seeks)
        assert [index_of(src.frame(i)) for i in range(21, 30)] == list(range(21, 30))
        assert seeks == before, "reading on does not seek"
        assert index_of(src.frame(3)) == 3
        assert seeks == [*before, 3], "going back seeks"


def test_a_jump_ahead_decodes_on_when_that_is_cheaper_than_a_seek(monkeypatch):
    """The real .avi has key frames at 0 and 150 only, and OpenCV's seek to frame i
    decodes from the key frame before i - 16: after frame 100, frame 160 is nearer by
    decoding on (a seek would decode from frame 0); after frame 5, frame 190 is nearer by
    a seek (decoding from 150)."""
    path = real_video("openpose_examples_media_video.avi")
    reference = {i: rgb for i, rgb in enumerate(decode_sequentially(path)) if i in (160, 190)}
    seeks: list[int] = []
    monkeypatch.setattr(cv2, "VideoCapture", functools.partial(
        FaultyCapture, on_seek=seeks.append))
    with VideoSource(path, cache_mb=0) as src:
        src.frame(100)  # from frame 2, where opening leaves the decoder: a seek or not
        before = list(seeks)
        assert before in ([], [100])
        assert np.array_equal(src.frame(160), reference[160])
        assert seeks == before
        src.frame(5)
        assert np.array_equal(src.frame(190), reference[190])
        assert seeks == [*before, 5, 190]


def test_frames_can_be_read_from_several_threads(tmp_path, rng):
    """Widget callbacks and the render thread share one source.  (Without the lock,
    libavcodec aborts the process: "Assertion fctx->async_lock failed".)"""
    path = write_clip(tmp_path / "clip", "mp4", [synthetic_frame(i) for i in range(N_FRAMES)])
    got: dict[int, list[tuple[int, int]]] = {}

    def read(thread: int, indices: np.ndarray) -> None:
        got[thread] = [(int(i), index_of(src.frame(int(i)))) for i in indices]

    with VideoSource(path, cache_mb=0) as src:
        threads = [threading.Thread(target=read, args=(t, rng.integers(0, N_FRAMES, 40)))
                   for t in range(4)]
        for thread in threads:
            thread.start()
        for thread in threads:
            thread.join()
    assert sorted(got) == [0, 1, 2, 3]
    assert all(wanted == decoded for pairs in got.values() for wanted, decoded in pairs)


@pytest.mark.parametrize("offset", [3, -3, 50])
@pytest.mark.parametrize("timestamps", [True, False], ids=["pts", "no-pts"])
def test_random_access_recovers_from_inexact_seeks(monkeypatch, tmp_path, rng, offset,
                                                   timestamps):
    path = write_clip(tmp_path / "clip", "mp4", [synthetic_frame(i) for i in range(N_FRAMES)])
    reference = list(decode_sequentially(path))
    monkeypatch.setattr(cv2, "VideoCapture", functools.partial(
        FaultyCapture, offset=offset, timestamps=timestamps))
    with VideoSource(path, cache_mb=0) as src:
        assert len(src) == N_FRAMES
        for i in access_order(N_FRAMES, rng, 25):
            assert np.array_equal(src.frame(i), reference[i]), f"frame {i}"


@pytest.mark.parametrize("kind", ["mp4", "avi"])
def test_frame_rate_comes_from_timestamps_if_the_header_lacks_it(monkeypatch, tmp_path,
                                                                  kind):
    clip = write_clip(tmp_path / "clip", kind, [synthetic_frame(i) for i in range(10)])
    monkeypatch.setattr(cv2, "VideoCapture", functools.partial(FaultyCapture, fps=False))
    assert VideoSource(clip).fps == pytest.approx(FPS)
    monkeypatch.setattr(cv2, "VideoCapture", functools.partial(
        FaultyCapture, fps=False, timestamps=False))
    with pytest.raises(FileFormatError, match=rf"{re.escape(clip.name)}.*frame rate.*fps="):
        VideoSource(clip)
    assert VideoSource(clip, fps=12.5).fps == 12.5


# --- truncated and broken files -------------------------------------------------------

def truncated_copy(src: Path, dst: Path, fraction: float) -> Path:
    data = src.read_bytes()
    dst.write_bytes(data[:int(len(data) * fraction)])
    return dst


def test_truncated_video_gives_the_frames_that_decode(tmp_path):
    """cam02.mp4 has its index (moov) first: cut at 60 %, 60 of its 100 frames decode,
    though OpenCV's CAP_PROP_FRAME_COUNT still says 100."""
    path = truncated_copy(real_video("pose2sim_single_person/cam02.mp4"),
                          tmp_path / "cut.mp4", 0.6)
    assert REAL_CAPTURE(str(path)).get(cv2.CAP_PROP_FRAME_COUNT) == 100
    reference = list(decode_sequentially(path))
    with VideoSource(path, cache_mb=0) as src:
        assert 0 < len(src) == len(reference) < 100
        for i in (len(src) - 1, 0, len(src) // 2):
            assert np.array_equal(src.frame(i), reference[i])


def test_truncated_video_without_its_index_is_an_error(tmp_path):
    """cam01.mp4 keeps its index (moov) at the end: cut at 60 % it cannot be opened."""
    path = truncated_copy(real_video("pose2sim_single_person/cam01.mp4"),
                          tmp_path / "cut.mp4", 0.6)
    with pytest.raises(FileFormatError, match=r"cut\.mp4.*cannot open"):
        VideoSource(path)


def test_video_with_no_decodable_frame_is_an_error(tmp_path):
    """The header of a real mp4 and a few bytes of its data: it opens, nothing decodes."""
    path = truncated_copy(real_video("openpose_examples_media_video.avi"),
                          tmp_path / "header.avi", 0.004)
    with pytest.raises(FileFormatError, match=r"header\.avi.*no decodable frame"):
        VideoSource(path)


@pytest.mark.parametrize("content", [b"", b"this is not a video\n" * 50],
                         ids=["zero-bytes", "text"])
def test_a_file_that_is_not_a_video_is_an_error(tmp_path, content):
    path = tmp_path / "fake.mp4"
    path.write_bytes(content)
    with pytest.raises(FileFormatError, match=r"fake\.mp4"):
        VideoSource(path)


def test_missing_path_is_file_not_found(tmp_path):
    with pytest.raises(FileNotFoundError, match=r"nowhere\.mp4"):
        VideoSource(tmp_path / "nowhere.mp4")


def test_folder_without_images_is_an_error(tmp_path):
    (tmp_path / "empty").mkdir()
    (tmp_path / "empty" / "readme.txt").write_text("no frames here")
    with pytest.raises(FileFormatError, match=r"empty.*no images"):
        VideoSource(tmp_path / "empty")


def test_images_of_another_size_are_an_error(tmp_path):
    folder = write_clip(tmp_path / "mixed", "folder", [synthetic_frame(i) for i in range(3)])
    cv2.imwrite(str(folder / "frame3.png"), np.zeros((50, 60, 3), np.uint8))
    with VideoSource(folder) as src:
        assert len(src) == 4
        src.frame(2)
        with pytest.raises(FileFormatError, match=r"frame3\.png.*60x50.*128x96"):
            src.frame(3)


def test_undecodable_image_is_an_error(tmp_path):
    folder = write_clip(tmp_path / "bad", "folder", [synthetic_frame(i) for i in range(3)])
    (folder / "frame1.png").write_bytes(b"not a png")
    with VideoSource(folder) as src, pytest.raises(FileFormatError,
                                                   match=r"frame1\.png.*cannot decode"):
        src.frame(1)


@pytest.mark.parametrize("i", [-1, N_FRAMES, 10**9])
def test_index_out_of_range_names_the_file_and_the_valid_range(clip, i):
    message = rf"{re.escape(clip.name)}: frame {i} is out of range.* 0\.\.{N_FRAMES - 1}"
    with VideoSource(clip) as src, pytest.raises(IndexError, match=message):
        src[i]


def test_index_must_be_an_integer(clip):
    with VideoSource(clip) as src:
        assert index_of(src[np.int64(3)]) == 3
        with pytest.raises(TypeError):
            src.frame(2.0)


@pytest.mark.parametrize("bad", [1.0, True, np.True_, "3", np.float64(2.0), None],
                         ids=repr)
def test_a_frame_index_that_is_not_an_integer_is_a_clear_error(clip, bad):
    """frame(1.0) used to give a bare TypeError from operator.index, and frame(True) was
    frame 1.  Every entry point that takes a frame index refuses them, naming the file
    and the value."""
    message = rf"{re.escape(clip.name)}: frame: expected an integer index, got {re.escape(repr(bad))}"
    with VideoSource(clip) as src:
        for call in (src.frame, src.preview, src.__getitem__, lambda i: src.frames([0, i])):
            with pytest.raises(HumocapError, match=message) as caught:
                call(bad)
            assert isinstance(caught.value, TypeError), "still a TypeError, as before"
        assert index_of(src.frame(1)) == 1, "the source still works"


def test_closed_source_refuses_frames(clip):
    src = VideoSource(clip)
    src.close()
    with pytest.raises(HumocapError, match="closed"):
        src.frame(0)
    with pytest.raises(HumocapError, match="closed"):
        src.preview(0)
    with pytest.raises(HumocapError, match="closed"):
        src.start_proxy()


# --- cache ----------------------------------------------------------------------------

FRAME_NBYTES = HEIGHT * WIDTH * 3


def counting_decodes(src: VideoSource) -> list[int]:
    """Record every index `src` really decodes."""
    decoded: list[int] = []
    decode = src._decode

    def hook(i: int) -> np.ndarray:
        decoded.append(i)
        return decode(i)

    src._decode = hook
    return decoded


def test_cache_memory_bound_holds(clip):
    with VideoSource(clip, cache_mb=3.5 * FRAME_NBYTES / 2**20) as src:
        for i in range(10):
            src.frame(i)
        info = src.cache_info()
    assert info.nbytes == 3 * FRAME_NBYTES <= info.max_nbytes
    assert (info.frames, info.misses, info.hits) == (3, 10, 0)


def test_cached_frame_is_returned_without_decoding(clip):
    with VideoSource(clip) as src:
        decoded = counting_decodes(src)
        first = src.frame(7)
        again = src.frame(7)
    assert again is first
    assert decoded == [7]


def test_cache_evicts_the_least_recently_used_frame(clip):
    with VideoSource(clip, cache_mb=3 * FRAME_NBYTES / 2**20) as src:
        decoded = counting_decodes(src)
        for i in (0, 1, 2, 0, 3):  # 0 is used again, so 1 is the least recent when 3 comes
            src.frame(i)
        assert decoded == [0, 1, 2, 3]
        for i in (0, 2, 3, 1):
            src.frame(i)
    assert decoded == [0, 1, 2, 3, 1]


def test_cache_mb_0_decodes_every_time(clip):
    with VideoSource(clip, cache_mb=0) as src:
        decoded = counting_decodes(src)
        src.frame(5)
        src.frame(5)
        assert src.cache_info().frames == 0
    assert decoded == [5, 5]


def test_frames_are_read_only(clip):
    with VideoSource(clip) as src, pytest.raises(ValueError, match="read-only"):
        src.frame(0)[0, 0, 0] = 1


def test_negative_cache_size_is_an_error(clip):
    with pytest.raises(HumocapError, match="cache_mb"):
        VideoSource(clip, cache_mb=-1)


# --- scrubbing proxy ------------------------------------------------------------------

REAL_CLIP = "openpose_examples_media_video.avi"  # 1280x720 H.264, key frames 0 and 150
SESSION_FRAMES, SESSION_BUDGET_MB = 1400, 600  # the product's memory target


def psnr(a: np.ndarray, b: np.ndarray) -> float:
    mse = np.mean((a.astype(np.float64) - b) ** 2)
    return math.inf if mse == 0 else 10 * math.log10(255**2 / mse)


def is_proxy_thread() -> bool:
    return threading.current_thread().name.startswith("humocap proxy")


class EncodeGate:
    """Holds the proxy thread before each JPEG encode until `allow` lets frames through,
    so that a test sees the build in a known state.  (Waits time out after 20 s so that
    a failing test cannot hang.)"""

    def __init__(self, monkeypatch):
        self._tickets = threading.Semaphore(0)
        self._open = False
        self._delay = 0.0
        encode = cv2.imencode

        def gated(*args, **kwargs):
            if is_proxy_thread():
                deadline = time.monotonic() + 20
                while not (self._open or self._tickets.acquire(timeout=0.005)
                           or time.monotonic() > deadline):
                    pass
                time.sleep(self._delay)
            return encode(*args, **kwargs)

        monkeypatch.setattr(cv2, "imencode", gated)

    def allow(self, n: int) -> None:
        for _ in range(n):
            self._tickets.release()

    def open(self, delay: float = 0.0) -> None:
        """Let every frame through, `delay` seconds each."""
        self._delay = delay
        self._open = True

    def __enter__(self) -> EncodeGate:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.open()


def wait_for(condition, timeout: float = 20.0) -> None:
    deadline = time.monotonic() + timeout
    while not condition():
        assert time.monotonic() < deadline, "timed out"
        time.sleep(0.002)


@pytest.fixture(scope="module")
def real_proxy():
    """The real clip with its proxy built, and every on_progress call (time, done, total,
    thread name)."""
    calls: list[tuple[float, int, int, str]] = []
    src = VideoSource(real_video(REAL_CLIP), cache_mb=0, proxy=True,
                      on_progress=lambda done, total: calls.append(
                          (time.monotonic(), done, total, threading.current_thread().name)))
    assert src.wait_proxy(timeout=120)
    yield src, calls
    src.close()


def test_proxy_of_the_real_clip_is_close_to_the_exact_frames(real_proxy):
    src, _ = real_proxy
    decoded = counting_decodes(src)
    scores = [psnr(src.preview(i), rgb)
              for i, rgb in enumerate(decode_sequentially(src.path))]
    assert len(scores) == len(src) == 205
    assert decoded == [], "every preview came from the proxy"
    assert min(scores) > 38, f"PSNR {min(scores):.1f} dB"  # measured: 43.5 dB minimum
    assert src.preview(7).shape == (720, 1280, 3) and src.preview(7).dtype == np.uint8
    assert not src.preview(7).flags.writeable
    assert np.array_equal(src.preview(7), src.preview(7)), "the same pixels every time"
    assert np.array_equal(src.preview(7, bgr=True), src.preview(7)[..., ::-1]), "BGR: the same pixels"
    assert not src.preview(7, bgr=True).flags.writeable


def test_proxy_memory_fits_the_session_budget(real_proxy):
    """~121 KB per 1280x720 frame at quality 90: 170 MB for a 1400-frame video; with a
    full default frame cache (128 MiB) that leaves ~300 MB of the 600 MB target for the
    interpreter, OpenCV and the decoders (~140 MB measured, see
    benchmarks/RESULTS.md)."""
    src, _ = real_proxy
    info = src.proxy_info()
    assert (info.done, info.total, info.size, info.quality) == (205, 205, (1280, 720), 90)
    per_frame = info.disk_nbytes / info.done
    assert 60e3 < per_frame < 160e3, per_frame
    assert info.nbytes <= info.max_nbytes == int(default_proxy_mb() * 2**20)
    # memory: the proxy's cap, whatever the length, and a full frame cache
    session_mb = (min(SESSION_FRAMES * per_frame, info.max_nbytes)
                  + VideoSource(src.path).cache_info().max_nbytes) / 2**20
    assert session_mb < 0.6 * SESSION_BUDGET_MB, f"{session_mb:.0f} MiB"
    assert src.cache_info().nbytes == 0, "the proxy is not in the frame cache"


def test_on_progress_reports_the_build_at_most_20_times_a_second(real_proxy):
    src, calls = real_proxy
    assert src.proxy_progress == (205, 205) and src.proxy_ready
    _, done, total, threads = zip(*calls)
    assert done[0] == 0 and done[-1] == 205 and set(total) == {205}
    assert list(done) == sorted(done)
    # at most 20 a second, then the last one at once: counted over the build, not timed
    # call by call (a callback's own clock reading comes late on a loaded machine)
    assert len(calls) <= src.proxy_info().seconds / 0.05 + 2, len(calls)
    assert set(threads) == {f"humocap proxy {REAL_CLIP}"}
    assert src.proxy_info().error is None
    late: list[tuple[int, int]] = []
    src.start_proxy(on_progress=lambda *progress: late.append(progress))  # idempotent
    assert late == [(205, 205)], "registered after the end: called once, at once"
    assert src.proxy_info().done == 205


@pytest.mark.parametrize("kind", ["mp4", "avi"])
def test_preview_of_every_frame_before_during_and_after_the_build(monkeypatch, tmp_path,
                                                                   kind):
    path = write_clip(tmp_path / "clip", kind, [synthetic_frame(i) for i in range(N_FRAMES)])
    reference = list(decode_sequentially(path))
    with VideoSource(path, cache_mb=0) as src, EncodeGate(monkeypatch) as gate:
        decoded = counting_decodes(src)
        assert src.proxy_progress == (0, N_FRAMES) and not src.proxy_ready
        for i in range(N_FRAMES):  # before: the exact frames
            assert np.array_equal(src.preview(i), reference[i])
        assert decoded == list(range(N_FRAMES))
        assert np.array_equal(src.preview(0, bgr=True), reference[0][..., ::-1]), "BGR, exact"

        src.start_proxy()
        gate.allow(15)
        wait_for(lambda: src.proxy_progress == (15, N_FRAMES))
        decoded.clear()
        for i in range(N_FRAMES):  # during: frames 0..14 from the proxy, the rest exact
            rgb = src.preview(i)
            assert index_of(rgb) == i
            if i < 15:
                assert psnr(rgb, reference[i]) > 35, f"frame {i}"
            else:
                assert np.array_equal(rgb, reference[i])
        assert decoded == list(range(15, N_FRAMES))
        assert not src.proxy_ready and src.wait_proxy(timeout=0.05) is False

        gate.open()
        assert src.wait_proxy(timeout=60)
        assert src.proxy_progress == (N_FRAMES, N_FRAMES)
        decoded.clear()
        for i in range(N_FRAMES):  # after: all from the proxy
            rgb = src.preview(i)
            assert index_of(rgb) == i and psnr(rgb, reference[i]) > 35, f"frame {i}"
        assert decoded == []


def test_preview_is_the_exact_frame_while_cached_else_the_proxy(tmp_path):
    path = write_clip(tmp_path / "clip", "mp4", [synthetic_frame(i) for i in range(N_FRAMES)])
    with VideoSource(path, cache_mb=2 * FRAME_NBYTES / 2**20, proxy=True) as src:
        assert src.wait_proxy(timeout=60)
        decoded = counting_decodes(src)
        proxy_3 = src.preview(3)
        assert np.array_equal(src.preview(3), proxy_3), "deterministic"
        assert src.cache_info()[:3] == (0, 0, 0), "proxy previews neither hit nor miss"
        exact_3 = src.frame(3)
        assert not np.array_equal(exact_3, proxy_3), "JPEG is lossy"
        assert src.preview(3) is exact_3, "cached: the exact frame"
        assert np.array_equal(src.preview(3, bgr=True), exact_3[..., ::-1]), "cached, in BGR"
        src.frame(4)
        src.frame(5)  # evicts frame 3
        assert np.array_equal(src.preview(3), proxy_3), "evicted: the proxy's again"
        assert decoded == [3, 4, 5]
        assert src.cache_info()[:2] == (2, 3)


def test_image_folder_needs_no_proxy(tmp_path):
    folder = write_clip(tmp_path / "f", "folder", [synthetic_frame(i) for i in range(5)])
    calls: list[tuple[int, int]] = []
    with VideoSource(folder, proxy=True, on_progress=lambda *p: calls.append(p)) as src:
        assert src.proxy_ready and src.proxy_progress == (5, 5) and src.wait_proxy()
        assert calls == [(5, 5)], "called once, at once"
        src.start_proxy(on_progress=lambda *p: calls.append(p))
        src.start_proxy()
        assert calls == [(5, 5), (5, 5)]
        assert src.preview(2) is src.frame(2)
        assert src.proxy_info() == (5, 5, 0, (WIDTH, HEIGHT), None, 0.0, None, 0, 0)
        assert not any(t.name.startswith("humocap proxy") for t in threading.enumerate())


def test_close_during_the_build_stops_it_quickly(monkeypatch):
    calls: list[tuple[int, int]] = []
    src = VideoSource(real_video(REAL_CLIP), cache_mb=0)
    with EncodeGate(monkeypatch) as gate:
        src.start_proxy(on_progress=lambda *p: calls.append(p))
        gate.allow(20)
        wait_for(lambda: src.proxy_progress[0] == 20)
        thread = src._proxy._thread
        gate.open(delay=0.02)  # the rest of the build would now take 185 x 20 ms
        start = time.perf_counter()
        src.close()
        took = time.perf_counter() - start
    assert took < 0.5, f"close() took {took:.2f} s"
    assert not thread.is_alive()
    done, total = src.proxy_progress
    assert 20 <= done < total == 205 and not src.proxy_ready
    assert src.proxy_info().nbytes == 0, "the proxy's memory is released"
    n_calls = len(calls)
    time.sleep(0.1)
    assert len(calls) == n_calls and calls[-1][0] < 205, "no call after close()"
    assert src.wait_proxy(timeout=1) is False
    with pytest.raises(HumocapError, match="closed"):
        src.preview(0)


def test_frames_stay_exact_while_the_proxy_builds(monkeypatch, rng):
    """The proxy thread decodes long-GOP H.264 with its own VideoCapture while the main
    thread seeks with the interactive one (two libavcodec decoders on two threads)."""
    path = real_video(REAL_CLIP)
    wanted = [int(i) for i in rng.permutation(205)[:40]]
    reference = {i: rgb for i, rgb in enumerate(decode_sequentially(path)) if i in wanted}
    with VideoSource(path, cache_mb=0) as src, EncodeGate(monkeypatch) as gate:
        decoded = counting_decodes(src)
        gate.open(delay=0.01)  # a build of at least 2 s, whatever the machine
        src.start_proxy()
        during = 0
        for i in wanted:
            building = not src.proxy_ready
            assert np.array_equal(src.frame(i), reference[i]), f"frame {i}"
            during += building
        assert during >= 3, "frame() ran while the proxy was being built"
        assert decoded == wanted, "frame() never returns the proxy's pixels"
        assert src.wait_proxy(timeout=120)
        assert all(np.array_equal(src.frame(i), reference[i]) for i in wanted[:5])


def test_several_threads_read_frames_and_previews_while_the_proxy_builds(tmp_path, rng):
    path = write_clip(tmp_path / "clip", "mp4", [synthetic_frame(i) for i in range(N_FRAMES)])
    reference = list(decode_sequentially(path))
    errors: list[str] = []

    def read(indices: np.ndarray, how: str) -> None:
        for i in map(int, indices):
            rgb = getattr(src, how)(i)
            if index_of(rgb) != i or (how == "frame" and not np.array_equal(rgb,
                                                                            reference[i])):
                errors.append(f"{how}({i})")

    with VideoSource(path, cache_mb=FRAME_NBYTES * 5 / 2**20, proxy=True) as src:
        threads = [threading.Thread(target=read, args=(rng.integers(0, N_FRAMES, 60), how))
                   for how in ("frame", "preview", "frame", "preview")]
        for thread in threads:
            thread.start()
        for thread in threads:
            thread.join()
        assert src.wait_proxy(timeout=60)
    assert errors == []


def test_a_failed_build_leaves_previews_exact(monkeypatch, tmp_path):
    """A file that decodes fewer frames than when it was opened (it changed): the build
    stops with an error and preview() falls back to frame() for the missing frames."""
    path = write_clip(tmp_path / "clip", "mp4", [synthetic_frame(i) for i in range(N_FRAMES)])
    src = VideoSource(path, cache_mb=0)

    class ShortCapture(FaultyCapture):
        reads = 0

        def read(self):
            ShortCapture.reads += 1
            return self._cap.read() if ShortCapture.reads <= 25 else (False, None)

    monkeypatch.setattr(cv2, "VideoCapture", ShortCapture)  # only the proxy opens one now
    calls: list[tuple[int, int]] = []
    with src:
        src.start_proxy(on_progress=lambda *p: calls.append(p))
        assert src.wait_proxy(timeout=60) is False
        info = src.proxy_info()
        assert (info.done, info.total) == (25, N_FRAMES) and not src.proxy_ready
        assert isinstance(info.error, FileFormatError)
        assert re.search(r"clip\.mp4.*decoded 25 of 40 frames", str(info.error))
        assert calls[-1] == (25, N_FRAMES), "the final call tells where it stopped"
        assert [index_of(src.preview(i)) for i in range(N_FRAMES)] == list(range(N_FRAMES))
        src.start_proxy()  # not retried
        assert src.proxy_info().error is info.error


def test_on_progress_that_raises_is_dropped_and_the_build_goes_on(tmp_path):
    path = write_clip(tmp_path / "clip", "avi", [synthetic_frame(i) for i in range(N_FRAMES)])
    calls: list[tuple[int, int]] = []

    def broken(done: int, total: int) -> None:
        calls.append((done, total))
        raise ValueError("widget gone")

    with VideoSource(path, proxy=True, on_progress=broken) as src:
        assert src.wait_proxy(timeout=60)
        assert calls == [(0, N_FRAMES)]
        assert isinstance(src.proxy_info().error, ValueError)


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="per-thread nice: Linux")
def test_the_proxy_thread_runs_at_a_lower_priority(monkeypatch, tmp_path):
    path = write_clip(tmp_path / "clip", "mp4", [synthetic_frame(i) for i in range(N_FRAMES)])
    own = os.getpriority(os.PRIO_PROCESS, threading.get_native_id())
    with VideoSource(path) as src, EncodeGate(monkeypatch) as gate:
        src.start_proxy()
        gate.allow(1)
        wait_for(lambda: src.proxy_progress[0] == 1)
        proxy_tid = src._proxy._thread.native_id
        assert os.getpriority(os.PRIO_PROCESS, proxy_tid) == min(own + 10, 19)
        assert os.getpriority(os.PRIO_PROCESS, threading.get_native_id()) == own
        assert os.getpriority(os.PRIO_PROCESS, 0) == own, "the process keeps its priority"


def test_a_forgotten_source_stops_its_proxy(monkeypatch, tmp_path):
    path = write_clip(tmp_path / "clip", "mp4", [synthetic_frame(i) for i in range(N_FRAMES)])
    with EncodeGate(monkeypatch) as gate:
        src = VideoSource(path, proxy=True)
        proxy = src._proxy  # not the source: the build's own state
        gate.allow(2)
        wait_for(lambda: proxy.done == 2)
        del src
        gc.collect()
        gate.open()
        proxy._thread.join(timeout=5)
    assert not proxy._thread.is_alive()
    assert proxy.done < N_FRAMES, "stopped, not finished"


def test_proxy_max_side_bounds_the_stored_size_and_preview_is_full_size():
    """cam03 is portrait 1088x1920 H.264: stored at 725x1280 by default (167 KB a frame
    instead of 318 KB), previews scaled back up to 1088x1920."""
    path = real_video("pose2sim_single_person/cam03.mp4")
    with VideoSource(path, cache_mb=0) as small, \
            VideoSource(path, cache_mb=0, proxy_max_side=None) as full:
        assert small.proxy_info().size == (725, 1280), "known before the build"
        small.start_proxy()
        full.start_proxy()
        assert small.wait_proxy(timeout=120) and full.wait_proxy(timeout=120)
        assert (small.proxy_info().size, full.proxy_info().size) == ((725, 1280),
                                                                     (1088, 1920))
        assert small.proxy_info().nbytes < 0.7 * full.proxy_info().nbytes
        for i, rgb in enumerate(decode_sequentially(path)):
            if i % 5 == 0:
                a, b = small.preview(i), full.preview(i)
                assert a.shape == b.shape == (1920, 1088, 3)
                assert psnr(a, rgb) > 28 and psnr(b, rgb) > 38, f"frame {i}"  # 32, 41 dB


@pytest.mark.parametrize("kwargs, match", [
    ({"proxy_quality": 0}, "proxy_quality"), ({"proxy_quality": 90.0}, "proxy_quality"),
    ({"proxy_max_side": 8}, "proxy_max_side"), ({"on_progress": 3}, "on_progress"),
    ({"proxy_mb": -1}, "proxy_mb"), ({"proxy_mb": True}, "proxy_mb"),
    ({"proxy_dir": "/no/such/folder"}, "proxy_dir: /no/such/folder")])
def test_bad_proxy_arguments_are_errors(clip, kwargs, match):
    with pytest.raises(HumocapError, match=match):
        VideoSource(clip, **kwargs)


def test_wait_proxy_before_start_proxy_is_an_error(tmp_path):
    path = write_clip(tmp_path / "clip", "avi", [synthetic_frame(i) for i in range(3)])
    with VideoSource(path) as src, pytest.raises(HumocapError, match="start_proxy"):
        src.wait_proxy()


# --- opening: the frame count --------------------------------------------------------

def in_count_thread() -> bool:
    return threading.current_thread().name.startswith("humocap count")


class CountingCapture(FaultyCapture):
    """A capture that counts the frames it decodes (``grab`` and ``read``) across all
    captures; in the counting pass's thread it can wait for `gate` before each frame and
    stop decoding after `limit` frames (a file shorter than its header says)."""

    decoded = 0
    gate: threading.Event | None = None
    limit: int | None = None

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self._mine = 0

    def _allow(self) -> bool:
        if in_count_thread():
            if self.gate is not None:
                self.gate.wait(20)          # hang guard: a failing test cannot hang
            if self.limit is not None and self._mine >= self.limit:
                return False
            self._mine += 1
        type(self).decoded += 1
        return True

    def grab(self):
        return self._allow() and self._cap.grab()

    def read(self):
        return self._cap.read() if self._allow() else (False, None)


def counting_capture(monkeypatch, **attrs) -> type[CountingCapture]:
    cls = type("Counting", (CountingCapture,), {"decoded": 0, **attrs})
    monkeypatch.setattr(cv2, "VideoCapture", cls)
    return cls


@pytest.mark.parametrize("kind", ["mp4", "avi"])
def test_opening_reads_the_index_not_every_frame(monkeypatch, tmp_path, kind):
    """VideoSource() used to decode the whole file to count its frames (24 s for a minute
    of 720p).  An MP4 or AVI whose index lists every frame opens after decoding two."""
    n = 300
    path = write_clip(tmp_path / "clip", kind, [synthetic_frame(i % 256) for i in range(n)])
    capture = counting_capture(monkeypatch)
    with VideoSource(path, cache_mb=0) as src:
        assert capture.decoded <= 2, f"opening decoded {capture.decoded} frames"
        info = src.count_info()
        assert (len(src), info.frames, info.source, info.final, info.header) == (
            n, n, "index", True, n)
        assert src.wait_count(timeout=0) is True
        assert index_of(src.frame(n - 1)) == (n - 1) % 256
        assert index_of(src.frame(137)) == 137
    assert not any(t.name.startswith("humocap count") for t in threading.enumerate())


def test_a_file_without_an_exact_index_is_counted_in_the_background(monkeypatch, tmp_path):
    """cam02.mp4 cut at 60 %: its index (at the front) still promises 100 frames, so the
    count is an estimate until a decoding pass in the background has counted them; a frame
    it has not reached yet waits for it."""
    path = truncated_copy(real_video("pose2sim_single_person/cam02.mp4"),
                          tmp_path / "cut.mp4", 0.6)
    reference = list(decode_sequentially(path))
    monkeypatch.setattr(video_count, "INLINE_SCAN_FRAMES", 0)  # as for a long file
    gate = threading.Event()
    capture = counting_capture(monkeypatch, gate=gate)
    with VideoSource(path, cache_mb=0) as src:
        info = src.count_info()
        assert (info.source, info.final, info.header, info.scanned) == ("estimate", False, 100, 0)
        assert 0 < len(src) <= 100
        assert src.wait_count(timeout=0.05) is False
        got: list[np.ndarray] = []
        reader = threading.Thread(target=lambda: got.append(src.frame(3)))
        reader.start()
        reader.join(timeout=0.3)
        assert reader.is_alive() and not got, "frame(3) waits for the count to get there"
        gate.set()
        reader.join(timeout=20)
        assert np.array_equal(got[0], reference[3])
        assert src.wait_count(timeout=60)
        info = src.count_info()
        assert (len(src), info.frames, info.source, info.final, info.scanned, info.error) == (
            len(reference), len(reference), "decoded", True, len(reference), None)
        assert capture.decoded > len(reference), "the pass decoded every frame"
        last = len(src) - 1
        assert np.array_equal(src.frame(last), reference[last])


def test_when_the_count_finds_fewer_frames_than_the_estimate_len_shrinks(monkeypatch,
                                                                        tmp_path):
    """A file whose container promises 40 frames of which 25 decode (the decoder's times
    disagree with the index, so it is counted): len() is 40 until the pass ends, then 25,
    and frame 30 is out of range."""
    path = write_clip(tmp_path / "clip", "mp4", [synthetic_frame(i) for i in range(N_FRAMES)])
    monkeypatch.setattr(video_count, "INLINE_SCAN_FRAMES", 0)
    gate = threading.Event()
    counting_capture(monkeypatch, gate=gate, limit=25)
    monkeypatch.setattr(FaultyCapture, "get", lambda self, prop: 0.0 if prop == cv2.CAP_PROP_POS_MSEC
                        else self._cap.get(prop))   # no timestamps: the index is not trusted
    with VideoSource(path, cache_mb=0) as src:
        assert (len(src), src.count_info().final) == (N_FRAMES, False)
        gate.set()
        with pytest.raises(IndexError, match=r"clip\.mp4: frame 30 is out of range; valid frames are 0\.\.24"):
            src.frame(30)
        assert src.wait_count(timeout=20) and len(src) == 25
        assert src.count_info().source == "decoded"
        assert [index_of(f) for f in src] == list(range(25)), "iteration follows the count"
        with pytest.raises(IndexError, match="frame 30"):
            src.frame(30)


def test_closing_stops_the_background_count_and_frees_a_waiting_reader(monkeypatch, tmp_path):
    path = write_clip(tmp_path / "clip", "mp4", [synthetic_frame(i) for i in range(N_FRAMES)])
    monkeypatch.setattr(video_count, "INLINE_SCAN_FRAMES", 0)
    gate = threading.Event()
    counting_capture(monkeypatch, gate=gate)
    monkeypatch.setattr(FaultyCapture, "get", lambda self, prop: 0.0 if prop == cv2.CAP_PROP_POS_MSEC
                        else self._cap.get(prop))
    src = VideoSource(path, cache_mb=0)
    errors: list[BaseException] = []

    def read() -> None:
        try:
            src.frame(5)
        except BaseException as exc:  # noqa: BLE001 - the test looks at it
            errors.append(exc)

    reader = threading.Thread(target=read)
    reader.start()
    time.sleep(0.1)
    closer = threading.Thread(target=src.close)
    closer.start()
    gate.set()        # the pass's current frame may finish; then it stops
    closer.join(timeout=20)
    reader.join(timeout=20)
    assert not closer.is_alive() and not reader.is_alive(), "no hang"
    assert len(errors) == 1 and isinstance(errors[0], HumocapError) and "closed" in str(errors[0])
    assert not any(t.name.startswith("humocap count") for t in threading.enumerate())


# --- proxy memory cap -----------------------------------------------------------------

def proxy_files(folder: Path) -> list[str]:
    """Open files of this process in `folder` (the proxy's unlinked temporary file)."""
    fds = Path("/proc/self/fd")
    links = []
    for fd in fds.iterdir():
        with contextlib.suppress(OSError):
            links.append(os.readlink(fd))
    return [link for link in links if link.startswith(str(folder))]


@pytest.mark.parametrize("frames_in_memory", [5, 0])
def test_proxy_memory_is_capped_and_the_rest_is_read_from_its_temporary_file(
        tmp_path, frames_in_memory):
    """The proxy used to keep every frame's JPEG in memory (238 MB for a minute of 720p).
    Now at most proxy_mb stays in memory; all frames are in an unlinked temporary file in
    proxy_dir, which is gone when the source is closed."""
    path = write_clip(tmp_path / "clip", "mp4", [synthetic_frame(i) for i in range(N_FRAMES)])
    reference = list(decode_sequentially(path))
    folder = tmp_path / "proxy"
    folder.mkdir()
    with VideoSource(path, cache_mb=0) as probe:      # the size of one frame's JPEG
        probe.start_proxy()
        assert probe.wait_proxy(timeout=60)
        per_frame = probe.proxy_info().disk_nbytes / N_FRAMES
    cap = int(frames_in_memory * per_frame)
    seen: list[tuple[int, int]] = []
    src = VideoSource(path, cache_mb=0, proxy_mb=cap / 2**20, proxy_dir=folder)
    src.start_proxy(on_progress=lambda *_: seen.append(src.proxy_info()[2::6]))
    assert src.wait_proxy(timeout=60)
    info = src.proxy_info()
    assert info.max_nbytes == cap
    assert info.disk_nbytes > 2 * cap, "most of it on disk"
    decoded = counting_decodes(src)
    for i in [*range(N_FRAMES), *range(N_FRAMES - 1, -1, -1)]:
        rgb = src.preview(i)
        assert index_of(rgb) == i and psnr(rgb, reference[i]) > 35, f"frame {i}"
        assert src.proxy_info().nbytes <= cap
    assert decoded == [], "every preview came from the proxy"
    assert all(nbytes <= max_nbytes for nbytes, max_nbytes in seen)
    assert list(folder.iterdir()) == [], "the file has no name: nothing to clean up"
    if sys.platform.startswith("linux"):
        assert len(proxy_files(folder)) == 1
    src.close()
    if sys.platform.startswith("linux"):
        assert proxy_files(folder) == [], "closing deletes the file"
    assert src.proxy_info()[2] == 0


def test_a_proxy_that_would_fill_the_disk_is_not_built(monkeypatch, tmp_path):
    """The proxy's file grows with the video (3.6 GB for 20 minutes of 720p): a build that
    would not fit refuses to start, says how much it needs and where, and previews stay
    exact."""
    path = write_clip(tmp_path / "clip", "mp4", [synthetic_frame(i) for i in range(N_FRAMES)])
    monkeypatch.setattr(video_proxy.shutil, "disk_usage",
                        lambda folder: shutil._ntuple_diskusage(10**9, 10**9 - 1000, 1000))
    with VideoSource(path, cache_mb=0, proxy_dir=tmp_path) as src:
        src.start_proxy()
        assert src.wait_proxy(timeout=20) is False
        error = src.proxy_info().error
        assert isinstance(error, HumocapError)
        assert re.search(rf"clip\.mp4: the proxy of 40 frames needs about 0\.0 GB in "
                         rf"{re.escape(str(tmp_path))}, which has 0\.0 GB free; pass proxy_dir=",
                         str(error)), str(error)
        assert [index_of(src.preview(i)) for i in range(3)] == [0, 1, 2]


# --- fingerprint ----------------------------------------------------------------------

def fingerprint(path: Path) -> str:
    with VideoSource(path) as src:
        return src.fingerprint


def test_fingerprint_is_stable_across_machines():
    """Key-frame files store this value: changing the algorithm orphans them."""
    assert fingerprint(real_video("openpose_examples_media_video.avi")) == "bccce2ee5726d690"


def test_fingerprint_identifies_the_content(tmp_path):
    real = real_video("openpose_examples_media_video.avi")  # 1.4 MB: head and tail hashed
    copy = tmp_path / "copy.avi"
    shutil.copy(real, copy)
    original = fingerprint(real)
    assert original == fingerprint(real) == fingerprint(copy)
    assert original != fingerprint(real_video("pose2sim_single_person/cam01.mp4"))
    data = bytearray(real.read_bytes())
    for offset in (100_000, len(data) - 100_000):
        changed = data.copy()
        changed[offset] ^= 0xFF
        path = tmp_path / f"changed{offset}.avi"
        path.write_bytes(changed)
        assert fingerprint(path) != original, f"byte {offset}"


def test_fingerprint_of_an_image_folder_follows_names_and_sizes(tmp_path):
    folder = write_clip(tmp_path / "a", "folder", [synthetic_frame(i) for i in range(4)])
    copy = shutil.copytree(folder, tmp_path / "b")
    assert fingerprint(folder) == fingerprint(copy)
    (copy / "frame3.png").rename(copy / "frame9.png")
    assert fingerprint(copy) != fingerprint(folder)


# --- write_video ----------------------------------------------------------------------

@pytest.mark.parametrize("frames, match", [
    ([], "no frames"),
    ([np.zeros((8, 8, 3), np.float32)], "frame 0.*uint8"),
    ([np.zeros((8, 8), np.uint8)], r"frame 0.*\(8, 8\)"),
    ([np.zeros((16, 16, 3), np.uint8), np.zeros((16, 32, 3), np.uint8)],
     "frame 1 is 32x16, frame 0 was 16x16"),
])
def test_write_video_refuses_bad_frames(tmp_path, frames, match):
    with pytest.raises(HumocapError, match=match):
        write_video(tmp_path / "out.mp4", frames, 25)


def test_write_video_refuses_unknown_suffix_and_unwritable_path(tmp_path):
    frames = [np.zeros((16, 16, 3), np.uint8)]
    with pytest.raises(HumocapError, match=r"out\.mkv.*\.mp4 or \.avi"):
        write_video(tmp_path / "out.mkv", frames, 25)
    with pytest.raises(HumocapError, match=r"missing.*does not exist"):
        write_video(tmp_path / "missing" / "out.mp4", frames, 25)
    with pytest.raises(HumocapError, match="fps"):
        write_video(tmp_path / "out.mp4", frames, -1)


def textured_frame(i: int, size: tuple[int, int]) -> np.ndarray:
    """A smooth random texture sliding right, with a flat orange block (top left)."""
    w, h = size
    noise = np.random.default_rng(7).integers(0, 256, (h, w, 3), dtype=np.uint8)
    rgb = np.roll(cv2.GaussianBlur(noise, (0, 0), 3), 2 * i, axis=1)
    rgb[: h // 2, : w // 2] = (230, 120, 20)
    return rgb


@pytest.mark.parametrize("name, codec, size, bgr", [
    ("out.mp4", None, (160, 120), False),       # default for .mp4: MPEG-4 Part 2
    ("out.mp4", "mpeg4", (161, 121), True),     # odd sizes: FFmpeg converts the colours
    ("out.mp4", "h264", (160, 120), True),
    ("out.avi", None, (160, 120), False),       # default for .avi: Motion JPEG
    ("out.avi", "mjpeg", (161, 121), True),
    ("out.avi", "mpeg4", (160, 120), False),
])
def test_every_codec_writes_what_an_independent_decoder_reads_back(tmp_path, name, codec, size, bgr):
    frames = [textured_frame(i, size) for i in range(30)]
    path = tmp_path / name
    write_video(path, (f[..., ::-1] if bgr else f for f in frames), 29.97, bgr=bgr, codec=codec)
    expected = codec or {".mp4": "mpeg4", ".avi": "mjpeg"}[path.suffix]
    cap = REAL_CAPTURE(str(path), cv2.CAP_FFMPEG)     # OpenCV's own FFmpeg, not PyAV's
    try:
        fourcc = int(cap.get(cv2.CAP_PROP_FOURCC)).to_bytes(4, "little").decode().lower()
        assert fourcc in {"mpeg4": {"mp4v", "fmp4"}, "h264": {"avc1", "h264"},
                          "mjpeg": {"mjpg"}}[expected]
        assert cap.get(cv2.CAP_PROP_FPS) == pytest.approx(29.97, abs=0.01)
        back = []
        while (got := cap.read())[0]:
            back.append(cv2.cvtColor(got[1], cv2.COLOR_BGR2RGB))
    finally:
        cap.release()
    assert len(back) == 30 and back[0].shape == frames[0].shape
    if path.suffix == ".mp4":                         # "fast start": the index before the frames
        data = path.read_bytes()
        assert 0 < data.find(b"moov") < data.find(b"mdat")
    import av
    with av.open(str(path)) as container:             # BT.601 colours, said in the file where it can
        meta = container.streams.video[0].codec_context
        if path.suffix == ".mp4":
            assert (meta.colorspace, meta.color_range) == (6, 1)       # SMPTE 170M, video range
        elif expected == "mjpeg":
            assert (meta.colorspace, meta.color_range) == (5, 2)       # JPEG's own: BT.601, full
    for written, read in zip(frames, back):
        assert psnr(written, read) > 30
        # no shift of colours (RGB order, video range): the flat block comes back as it went
        np.testing.assert_allclose(read[5:size[1] // 2 - 5, 5:size[0] // 2 - 5].mean((0, 1)),
                                   (230, 120, 20), atol=4)


@pytest.mark.parametrize("fps", [29.87654, 12.345678, 30000 / 1001, 0.5])
def test_write_video_takes_any_frame_rate_a_video_can_have(tmp_path, fps):
    """Rates measured from timestamps are not round; MPEG-4 time bases stop at 1/65535."""
    path = tmp_path / "out.mp4"
    write_video(path, [synthetic_frame(i) for i in range(6)], fps)
    with VideoSource(path, cache_mb=0) as back:
        assert len(back) == 6 and back.fps == pytest.approx(fps, rel=1e-4)


def test_write_video_refuses_a_codec_its_file_cannot_hold(tmp_path):
    frames = [np.zeros((16, 16, 3), np.uint8)]
    with pytest.raises(HumocapError, match=r"out\.avi: codec: expected one of \['mpeg4', 'mjpeg'\] for a .avi.*'h264'"):
        write_video(tmp_path / "out.avi", frames, 25, codec="h264")
    for wrong in ("vp9", ["mpeg4"]):
        with pytest.raises(HumocapError, match=r"out\.mp4: codec: .*(vp9|\['mpeg4'\])"):
            write_video(tmp_path / "out.mp4", frames, 25, codec=wrong)
    with pytest.raises(HumocapError, match=r"out\.mp4: H\.264 needs an even width and height.*17x16"):
        write_video(tmp_path / "out.mp4", [np.zeros((16, 17, 3), np.uint8)], 25, codec="h264")
    assert list(tmp_path.iterdir()) == []


def test_write_video_keeps_every_frame_in_order_while_encoding_in_the_background(tmp_path):
    frames = [synthetic_frame(i) for i in range(40)]
    path = tmp_path / "out.mp4"
    write_video(path, iter(frames), FPS)
    with VideoSource(path, cache_mb=0) as back:
        assert len(back) == 40
        got = list(back)
    # MPEG-4 is lossy: each frame must be nearest to the frame written at its index
    for i, rgb in enumerate(got):
        errors = [np.abs(rgb.astype(int) - f).mean() for f in frames]
        assert int(np.argmin(errors)) == i


def test_write_video_copies_each_frame_before_the_caller_reuses_it(tmp_path):
    buffer = np.zeros((48, 64, 3), np.uint8)

    def reused():
        for i in range(12):
            buffer[:] = 20 * i                        # one array, overwritten every frame
            yield buffer

    write_video(tmp_path / "out.avi", reused(), FPS)
    with VideoSource(tmp_path / "out.avi", cache_mb=0) as back:
        means = [f.mean() for f in back]
    np.testing.assert_allclose(means, 20 * np.arange(12), atol=2)


def test_a_failed_write_leaves_the_old_file_and_no_temporary(tmp_path):
    path = tmp_path / "out.mp4"
    write_video(path, [synthetic_frame(i) for i in range(5)], FPS)
    before = path.read_bytes()

    def broken():
        yield from (synthetic_frame(i) for i in range(8))
        raise RuntimeError("the renderer died")

    with pytest.raises(RuntimeError, match="renderer died"):
        write_video(path, broken(), FPS)
    with pytest.raises(HumocapError, match="frame 3 is"):
        write_video(path, [synthetic_frame(0)] * 3 + [np.zeros((8, 8, 3), np.uint8)], FPS)
    assert path.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.mp4"]


def test_frames_is_sequential_decoding_and_leaves_the_cache_alone(tmp_path):
    path = write_clip(tmp_path / "clip", "mp4", [synthetic_frame(i) for i in range(30)])
    with VideoSource(path, cache_mb=64) as video:
        truth = [video.frame(i) for i in range(30)]
    with VideoSource(path, cache_mb=64) as video:
        video.frame(7)
        got = list(video.frames(range(3, 20)))
        assert video.cache_info().frames == 1            # only frame 7, from frame() above
        for i, rgb in zip(range(3, 20), got, strict=True):
            np.testing.assert_array_equal(rgb, truth[i])
        small = next(video.frames([5], size=(32, 24)))
        assert small.shape == (24, 32, 3)
        assert list(video.frames([])) == []
        every_third = list(video.frames(range(0, 30, 3), bgr=True))
        for i, bgr in zip(range(0, 30, 3), every_third, strict=True):
            np.testing.assert_array_equal(bgr[..., ::-1], truth[i])
        with pytest.raises(IndexError, match="frame 30"):
            video.frames(range(25, 31))
        with pytest.raises(HumocapError, match="size"):
            video.frames(size=(0, 5))
        np.testing.assert_array_equal(next(video.frames([29])), truth[29])   # a seek, not 29 decodes
        np.testing.assert_array_equal(np.stack(list(video.frames([9, 2, 2, 25]))),
                                      np.stack([truth[i] for i in (9, 2, 2, 25)]))
        stream = video.frames()
        next(stream)
        stream.close()
        assert not io_threads()                          # the decoder thread has ended
        np.testing.assert_array_equal(next(iter(video)), truth[0])


def io_threads() -> list[str]:
    time.sleep(0.05)
    return [t.name for t in threading.enumerate() if t.name.startswith("humocap-io")]


def test_a_refused_frame_ends_the_decoder_feeding_write_video(tmp_path):
    path = write_clip(tmp_path / "clip", "mp4", [synthetic_frame(i) for i in range(30)])
    with VideoSource(path) as video:
        def shrunk():
            for i, rgb in enumerate(video.frames()):
                yield rgb if i < 3 else rgb[:10]
        with pytest.raises(HumocapError, match="frame 3 is 128x10"):
            write_video(tmp_path / "out.mp4", shrunk(), FPS)
        assert not io_threads()


# --- packaging ------------------------------------------------------------------------

def test_missing_opencv_is_a_clear_import_error():
    code = ("import sys; sys.modules['cv2'] = None\n"
            "try:\n    import humocap.video\n"
            "except ImportError as e:\n    print(e)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         cwd=Path(__file__).resolve().parents[1], check=True).stdout
    assert "pip install 'humocap[video]'" in out


def test_exiting_during_a_proxy_build_is_clean(shared_data):
    """A decoder thread still running at interpreter exit used to abort the process."""
    import subprocess
    import sys
    code = ("import sys, time; from humocap.video import VideoSource; "
            "v = VideoSource(sys.argv[1], proxy=True); time.sleep(0.3)")
    clip = shared_data / "video" / "openpose_examples_media_video.avi"
    for _ in range(3):
        done = subprocess.run([sys.executable, "-c", code, str(clip)], capture_output=True, timeout=120)
        assert done.returncode == 0, done.stderr.decode()[-500:]


def test_exiting_during_a_background_count_is_clean(tmp_path):
    """The counting pass is a decoder thread too: it is stopped before the interpreter
    exits."""
    code = ("import sys, time; import humocap.video.count as c; c.INLINE_SCAN_FRAMES = 0\n"
            "from humocap.video import VideoSource\n"
            "v = VideoSource(sys.argv[1]); assert not v.count_info().final; time.sleep(0.05)")
    clip = truncated_copy(real_video("pose2sim_single_person/cam02.mp4"), tmp_path / "cut.mp4", 0.6)
    for _ in range(2):
        done = subprocess.run([sys.executable, "-c", code, str(clip)], capture_output=True,
                              timeout=120)
        assert done.returncode == 0, done.stderr.decode()[-500:]
