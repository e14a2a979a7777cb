"""Benchmark: frame access of ``humocap.video.VideoSource`` against plain OpenCV, with
and without the scrubbing proxy.

Workloads (all H.264 with long GOPs, the case that makes seeks slow):

* ``real`` - ``../shared/data/video/openpose_examples_media_video.avi`` (an MP4, 1280x720,
  205 frames at 50 fps, key frames at 0 and 150 only);
* ``portrait`` - ``../shared/data/video/pose2sim_single_person/cam03.mp4`` (1088x1920,
  100 frames at 60 fps);
* ``long`` - 1435 frames of 1280x720 H.264: the real clip's packets repeated 7 times,
  remuxed without re-encoding by OpenCV's raw-video writer (``VIDEOWRITER_PROP_RAW_VIDEO``)
  into a temporary .mp4.  This OpenCV build has no H.264 *encoder* (only mp4v, MJPG, FFV1,
  VP8/9, MPEG-1/2), so this is the only way to a long H.264 file here.  Sequential decoding
  of it is bit-exact to the real clip's frames, but OpenCV's own seek is 3-10x slower on
  it than on the original file (its frame-number search around the B-frame timestamps
  retries); its cold ``frame(i)`` figures are a worst case, not a typical one.

Contenders, per clip and per round, at one random index ``i``:

* ``VideoSource(cache_mb=0).frame(i)`` (a cold, frame-accurate seek) against
  ``cv2.VideoCapture.set(CAP_PROP_POS_FRAMES, i)`` + ``read()`` + BGR->RGB;
* ``VideoSource(cache_mb=0).preview(i)`` once the proxy is built (a cold scrub: one JPEG
  decoded);
* ``frame(i)`` and ``preview(i)`` of a cached frame;
* on the real clip also, as before: reading on (``i + 1`` after ``i``), scrubbing ahead
  (``i + 10`` after ``i``), opening a file, and ``fingerprint`` of a 100 MB file.

Contenders run interleaved, in a shuffled order each round, so that machine noise hits
them alike; tables give the median and 90th percentile in milliseconds.  Frames are checked
before anything is timed: ``frame(i)`` must equal OpenCV's frame, and every ``preview(i)``
must be within 30 dB PSNR of sequential decoding.

Proxy builds are timed once per clip (each its own process state: the build of the long
clip takes ~10 s).  Resident memory is measured in fresh child processes that open a
1400-frame 1280x720 video (the real clip's frames written 7 times over as MPEG-4 by
``write_video``, and the long H.264 clip), build the proxy, fill the default frame cache
with ``frame()`` and scrub 300 frames with ``preview()``: VmRSS and its peak VmHWM from
``/proc/self/status``.

Usage::

    PYTHONPATH=. python benchmarks/bench_video.py [--rounds N] [--quick] [--write]

``--write`` replaces (or adds) the section ``## Video access`` in ``benchmarks/RESULTS.md``,
keeping the other benchmarks' sections.  The exit code is 0 whether or not a target is met
(this is a measurement, not a test); it is 1 only when the contenders disagree on a frame.
"""

from __future__ import annotations

import argparse
import datetime
import functools
import json
import os
import re
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Iterator
from pathlib import Path

# Before cv2 opens anything: seeks in the remuxed clip make libavcodec print "Missing
# reference picture" by the hundred.
os.environ.setdefault("OPENCV_FFMPEG_LOGLEVEL", "-8")

import cv2
import numpy as np
from clips import cycled_frames
from results import machine_info as _machine_line
from results import publish

from humocap.video import VideoSource, write_video

DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "video"
CLIP = DATA / "openpose_examples_media_video.avi"
PORTRAIT = DATA / "pose2sim_single_person" / "cam03.mp4"
SECTION = "## Video access"
RESULTS = Path(__file__).resolve().with_name("RESULTS.md")
ROUNDS, QUICK_ROUNDS = 40, 5
SESSION_FRAMES, SESSION_BUDGET_MB = 1400, 600
SCRUB_TARGET_MS, CACHED_TARGET_MS = 50.0, 2.0


# ----------------------------------------------------------------------------- clips
def remux_repeated(src: Path, dst: Path, repeats: int) -> bool:
    """Write `src`'s H.264 packets `repeats` times into `dst` without re-encoding; False
    if this OpenCV cannot."""
    if not hasattr(cv2, "VIDEOWRITER_PROP_RAW_VIDEO"):
        return False
    raw = cv2.VideoCapture(str(src), cv2.CAP_FFMPEG, [cv2.CAP_PROP_FORMAT, -1])
    fps, fourcc = raw.get(cv2.CAP_PROP_FPS), int(raw.get(cv2.CAP_PROP_FOURCC))
    size = (int(raw.get(cv2.CAP_PROP_FRAME_WIDTH)), int(raw.get(cv2.CAP_PROP_FRAME_HEIGHT)))
    packets = []
    while True:
        ok, packet = raw.read()
        if not ok:
            break
        packets.append((packet.copy(), raw.get(cv2.CAP_PROP_PTS),
                        raw.get(cv2.CAP_PROP_LRF_HAS_KEY_FRAME)))
    raw.release()
    n = len(packets)
    # B-frames: a packet is presented up to `delay` frames before it is decoded
    delay = max(k - pts for k, (_, pts, _) in enumerate(packets))
    writer = cv2.VideoWriter(str(dst), cv2.CAP_FFMPEG, fourcc, fps, size,
                             [cv2.VIDEOWRITER_PROP_RAW_VIDEO, 1,
                              cv2.VIDEOWRITER_PROP_KEY_INTERVAL, 0])
    if not writer.isOpened():
        return False
    writer.set(cv2.VIDEOWRITER_PROP_DTS_DELAY, delay)
    for r in range(repeats):
        for packet, pts, key in packets:
            writer.set(cv2.VIDEOWRITER_PROP_KEY_FLAG, 1 if key else 0)
            writer.set(cv2.VIDEOWRITER_PROP_PTS, pts + r * n)
            writer.write(packet)
    writer.release()
    return dst.is_file() and dst.stat().st_size > 0


def decode_sequentially(path: Path) -> Iterator[np.ndarray]:
    cap = cv2.VideoCapture(str(path), cv2.CAP_FFMPEG)
    while True:
        ok, bgr = cap.read()
        if not ok:
            return
        yield cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)


# ----------------------------------------------------------------------------- helpers
def opencv_frame(cap: cv2.VideoCapture, i: int | None = None) -> np.ndarray:
    """Frame `i` (or the next one) the plain way: seek, read, BGR -> RGB."""
    if i is not None:
        cap.set(cv2.CAP_PROP_POS_FRAMES, i)
    ok, bgr = cap.read()
    if not ok:
        raise RuntimeError(f"OpenCV could not read frame {i}")
    return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)


def fresh_fingerprint(src: VideoSource) -> str:
    src._fingerprint = None  # computed once per source and kept: forget it to time it
    return src.fingerprint


def timed(fn: Callable[[], object]) -> float:
    start = time.perf_counter()
    fn()
    return (time.perf_counter() - start) * 1e3


def psnr(a: np.ndarray, b: np.ndarray) -> float:
    mse = np.mean((a.astype(np.float64) - b) ** 2)
    return float("inf") if mse == 0 else 10 * np.log10(255**2 / mse)


def proc_status_mb() -> dict[str, float]:
    text = Path("/proc/self/status").read_text()
    return {key: int(re.search(rf"^{key}:\s+(\d+) kB", text, re.MULTILINE).group(1)) / 1024
            for key in ("VmRSS", "VmHWM")}


# ----------------------------------------------------------------------------- memory
def rss_child(path: str) -> None:
    """In a fresh process: open `path` with the defaults, build the proxy, fill the
    frame cache, scrub; print the memory figures as one JSON line."""
    before = proc_status_mb()["VmRSS"]  # cv2, numpy and humocap are imported already
    src = VideoSource(path, proxy=True)
    opened = proc_status_mb()["VmRSS"]
    src.wait_proxy()
    built = proc_status_mb()["VmRSS"]
    rng = np.random.default_rng(0)
    max_frames = src.cache_info().max_nbytes // (src.size[0] * src.size[1] * 3)
    for i in range(min(max_frames + 20, len(src))):  # in order: no slow seeks needed
        src.frame(i)
    for i in rng.permutation(len(src))[:300]:
        src.preview(int(i))
    end = proc_status_mb()
    proxy, cache = src.proxy_info(), src.cache_info()
    print(json.dumps({"frames": len(src), "size": src.size, "imported": before,
                      "opened": opened, "built": built, "filled": end["VmRSS"],
                      "peak": end["VmHWM"], "proxy_mib": proxy.nbytes / 2**20,
                      "cache_mib": cache.nbytes / 2**20, "cache_frames": cache.frames,
                      "cache_max_mib": cache.max_nbytes / 2**20,
                      "build_s": proxy.seconds}))
    src.close()


def measure_rss(path: Path) -> dict:
    out = subprocess.run([sys.executable, __file__, "--rss-child", str(path)],
                         capture_output=True, text=True, check=True,
                         env={**os.environ, "PYTHONPATH": str(Path(__file__).parents[1])})
    return json.loads(out.stdout.strip().splitlines()[-1])


# ----------------------------------------------------------------------------- timing
def build_proxy(path: Path) -> tuple[VideoSource, float]:
    src = VideoSource(path, cache_mb=0)
    start = time.perf_counter()
    src.start_proxy()
    src.wait_proxy()
    return src, time.perf_counter() - start


def check_clip(label: str, path: Path, cold: VideoSource, proxied: VideoSource,
               cap: cv2.VideoCapture, rng: np.random.Generator) -> tuple[list[str], float,
                                                                         float]:
    """Disagreements, and the min and mean PSNR of every preview against sequential
    decoding."""
    problems = []
    for i in rng.permutation(len(cold))[:8]:
        if not np.array_equal(cold.frame(int(i)), opencv_frame(cap, int(i))):
            problems.append(f"{label}: frame({i}) differs from OpenCV's")
    scores = [psnr(proxied.preview(i), rgb) for i, rgb in enumerate(decode_sequentially(path))]
    if len(scores) != len(proxied) or min(scores) < 30:
        problems.append(f"{label}: previews: {len(scores)} frames, min PSNR "
                        f"{min(scores):.1f} dB")
    return problems, min(scores), float(np.mean(scores))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, help=f"samples per contender ({ROUNDS}; >= 30 "
                        "unless --quick)")
    parser.add_argument("--quick", action="store_true",
                        help=f"{QUICK_ROUNDS} rounds, a smoke run")
    parser.add_argument("--write", action="store_true",
                        help=f"write the results to {RESULTS.name}")
    parser.add_argument("--rss-child", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.rss_child:
        rss_child(args.rss_child)
        return 0
    rounds = QUICK_ROUNDS if args.quick else max(args.rounds or ROUNDS, 30)
    for path in (CLIP, PORTRAIT):
        if not path.is_file():
            sys.exit(f"missing benchmark data: {path}")
    rng = np.random.default_rng(7)
    load_before = os.getloadavg()

    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        long_h264 = tmp / "long_h264.mp4"
        clips = {"real": CLIP, "portrait": PORTRAIT}
        if remux_repeated(CLIP, long_h264, 7):
            clips["long"] = long_h264
        else:
            print("OpenCV cannot remux H.264 here: no long H.264 clip")
        mpeg4 = tmp / f"session_{SESSION_FRAMES}_mpeg4.mp4"
        print(f"writing {mpeg4.name} ({SESSION_FRAMES} frames, MPEG-4) ...", flush=True)
        write_video(mpeg4, cycled_frames(CLIP, SESSION_FRAMES), 50)
        print("resident memory in fresh processes ...", flush=True)
        memory = {f"{SESSION_FRAMES} frames 1280x720 MPEG-4": measure_rss(mpeg4)}
        if "long" in clips:
            memory["1435 frames 1280x720 H.264 (long)"] = measure_rss(long_h264)

        samples: dict[str, list[float]] = {}
        contenders: dict[str, Callable[[int], object]] = {}
        per_clip: dict[str, dict] = {}
        problems: list[str] = []
        keep: list[object] = []
        for label, path in clips.items():
            print(f"{label}: building the proxy and checking frames ...", flush=True)
            cold = VideoSource(path, cache_mb=0)
            proxied, build_s = build_proxy(path)
            cached = VideoSource(path, cache_mb=64)
            cap = cv2.VideoCapture(str(path), cv2.CAP_FFMPEG)
            found, psnr_min, psnr_mean = check_clip(label, path, cold, proxied, cap, rng)
            problems += found
            info = proxied.proxy_info()
            per_clip[label] = {"path": path, "n": len(cold), "size": cold.size,
                               "keys": cold._reader.table.keys, "build_s": build_s,
                               "info": info, "psnr": (psnr_min, psnr_mean)}
            for i in range(8):
                cached.frame(i)
            keep += [cold, proxied, cached, cap]
            contenders |= {
                f"{label}: humocap frame(i), cold": functools.partial(
                    lambda s, i: s.frame(i), cold),
                f"{label}: OpenCV set(POS_FRAMES, i) + read()": functools.partial(
                    lambda c, i: opencv_frame(c, i), cap),
                f"{label}: humocap preview(i), cold, proxy built": functools.partial(
                    lambda s, i: s.preview(i), proxied),
                f"{label}: humocap frame(i), cached": functools.partial(
                    lambda s, i: s.frame(i % 8), cached),
                f"{label}: humocap preview(i), cached": functools.partial(
                    lambda s, i: s.preview(i % 8), cached),
            }
            if label == "real":
                real_cold, real_cap = cold, cap
        if problems:
            print("DISAGREE:\n  " + "\n  ".join(problems))
            return 1

        big = tmp / "padded.avi"
        big.write_bytes(CLIP.read_bytes() + rng.bytes(100 * 2**20 - CLIP.stat().st_size))
        opened = [VideoSource(big, cache_mb=0) for _ in range(3)]
        contenders |= {
            "real: humocap frame(i + 1) after frame(i)": lambda i: real_cold.frame(i + 1),
            "real: OpenCV read() after read()": lambda i: opencv_frame(real_cap),
            "real: humocap frame(i + 10) after frame(i)": lambda i: real_cold.frame(i + 10),
            "real: OpenCV set(i + 10) + read() after read(i)":
                lambda i: opencv_frame(real_cap, i + 10),
            "real: humocap VideoSource(path) (opening)": lambda i: VideoSource(CLIP, cache_mb=0),
            "real: OpenCV VideoCapture(path)": lambda i: cv2.VideoCapture(str(CLIP),
                                                                            cv2.CAP_FFMPEG),
            "real: humocap fingerprint, 100 MB file": lambda i: fresh_fingerprint(
                opened[i % 3]),
        }
        samples = {name: [] for name in contenders}
        print(f"timing {len(contenders)} contenders, {rounds} interleaved rounds ...",
              flush=True)
        for _ in range(rounds):
            index = {label: int(rng.integers(0, c["n"] - 10)) for label, c in per_clip.items()}
            for name in rng.permutation(list(contenders)):
                i = index[name.split(":")[0]]
                if "after" in name:  # position the decoder at i first, untimed
                    (real_cold.frame(i) if "humocap" in name else opencv_frame(real_cap, i))
                samples[name].append(timed(functools.partial(contenders[name], i)))
        for source in opened:
            source.close()
        for thing in keep:
            (thing.release if isinstance(thing, cv2.VideoCapture) else thing.close)()
    load_after = os.getloadavg()

    body, failed = report(samples, per_clip, memory, rounds, load_before, load_after)
    stamp = datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%d %H:%M UTC")
    command = " ".join(["python benchmarks/bench_video.py"]
                       + (argv if argv is not None else sys.argv[1:]))
    body = [f"Run {stamp}{' (quick: fewer than 30 rounds)' if rounds < 30 else ''}: "
            f"`{command}`.", "", f"Machine: {machine_info()}.", ""] + body
    publish(SECTION, body, failed, args.write)
    return 0


# ----------------------------------------------------------------------------- report
def machine_info() -> str:
    return _machine_line(f"numpy {np.__version__}, OpenCV {cv2.__version__}")


def report(samples, per_clip, memory, rounds, load_before, load_after):
    """Markdown lines (printed and written alike) and the list of failed targets."""
    ms = {name: np.array(values) for name, values in samples.items()}
    lines = [f"Load average (1 min) {load_before[0]:.1f} before, {load_after[0]:.1f} after "
             "the run (other processes share the machine: compare ratios, not absolute "
             "times).", "", "Clips:", ""]
    for label, c in per_clip.items():
        keys = c["keys"]
        key_text = ("unknown" if keys is None else ", ".join(map(str, keys[:6]))
                    + (", ..." if len(keys) > 6 else ""))
        name = "the real clip x 7, remuxed" if label == "long" else c["path"].name
        lines.append(f"- `{label}`: {name}, {c['n']} frames, {c['size'][0]}x{c['size'][1]}, "
                     f"key frames {key_text}")
    lines += ["", f"{rounds} interleaved rounds, one random index per clip and round.", "",
              "| contender | median ms | p90 ms | speed-up over the OpenCV seek (medians; "
              "per-round p10–p90) |", "|---|---:|---:|---:|"]
    for name, t in ms.items():
        label = name.split(":")[0]
        seek = ms[f"{label}: OpenCV set(POS_FRAMES, i) + read()"] if ", cold" in name else None
        ratio = ""
        if seek is not None:
            lo, hi = np.percentile(seek / t, [10, 90])  # same round: same machine state
            ratio = f"{np.median(seek) / np.median(t):.2f}× ({lo:.2f}–{hi:.2f}×)"
        lines.append(f"| {name} | {np.median(t):.2f} | {np.percentile(t, 90):.2f} | {ratio} |")

    lines += ["", "Proxy (quality 90, longer side at most 1280 px, `proxy_mb` default: the "
              "defaults), built once per clip on a source not otherwise in use; every JPEG is in "
              "the proxy's temporary file, the most recent up to the cap also in memory:", "",
              "| clip | stored at | build s | frames/s | MiB (on disk) | MiB in memory (cap) "
              "| KB/frame | MiB per 1400 frames | preview PSNR min / mean |",
              "|---|---|---:|---:|---:|---:|---:|---:|---:|"]
    for label, c in per_clip.items():
        info = c["info"]
        stored = getattr(info, "disk_nbytes", 0) or info.nbytes   # before the cap: all in memory
        cap = getattr(info, "max_nbytes", 0)
        lines.append(f"| {label} | {info.size[0]}x{info.size[1]} | {c['build_s']:.2f} | "
                     f"{info.total / c['build_s']:.0f} | {stored / 2**20:.1f} | "
                     f"{info.nbytes / 2**20:.1f} ({cap / 2**20:.0f}) | "
                     f"{stored / info.total / 1e3:.0f} | "
                     f"{stored / info.total * SESSION_FRAMES / 2**20:.0f} | "
                     f"{c['psnr'][0]:.1f} / {c['psnr'][1]:.1f} dB |")

    lines += ["", "Resident memory of a fresh process (defaults: `cache_mb=128`, proxy "
              "quality 90) after opening, building the proxy, filling the frame cache "
              "with `frame()` and scrubbing 300 frames with `preview()`:", "",
              "| video | after import | opened | proxy built | cache filled | peak (VmHWM) "
              "| proxy MiB | cache MiB |", "|---|---:|---:|---:|---:|---:|---:|---:|"]
    for label, m in memory.items():
        lines.append(f"| {label} | {m['imported']:.0f} MB | {m['opened']:.0f} MB | "
                     f"{m['built']:.0f} MB | {m['filled']:.0f} MB | {m['peak']:.0f} MB | "
                     f"{m['proxy_mib']:.0f} | {m['cache_mib']:.0f} ({m['cache_frames']} "
                     "frames) |")

    lines += ["", "| target | measured | result |", "|---|---:|---|"]
    failed = []

    def verdict(label: str, value: float, limit: float, unit: str) -> None:
        ok = value <= limit
        lines.append(f"| {label} ≤ {limit:g} {unit} | {value:.2f} {unit} | "
                     f"{'PASS' if ok else '**FAIL**'} |")
        if not ok:
            failed.append(f"{label} = {value:.2f} {unit}, target ≤ {limit:g}")

    for label in per_clip:
        verdict(f"{label}: cold preview(i) p90", np.percentile(
            ms[f"{label}: humocap preview(i), cold, proxy built"], 90), SCRUB_TARGET_MS, "ms")
    for label in per_clip:
        for what in ("frame", "preview"):
            verdict(f"{label}: cached {what}(i) p90", np.percentile(
                ms[f"{label}: humocap {what}(i), cached"], 90), CACHED_TARGET_MS, "ms")
    for label, m in memory.items():
        verdict(f"RSS peak, {label}", m["peak"], SESSION_BUDGET_MB, "MB")
    return lines, failed


if __name__ == "__main__":
    sys.exit(main())
