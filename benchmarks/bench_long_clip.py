"""Benchmark: a long clip (20 minutes of 1280x720) opened and scrubbed, against the code
before the video package (``humocap/video.py``, which decoded every frame to count them
and kept every proxy frame in memory).

The clip is made once and cached in ``<tempdir>/humocap-bench/`` (reruns reuse it): a
synthetic scene (a gradient, a bouncing box, a ball, the frame number in blocks) at
25 fps, 500 frames written as MPEG-4 Part 2 by ``write_video`` (the cheapest codec here),
then repeated by copying their packets (PyAV, no re-encoding) to the full length.  An MP4
written so has an index that lists every frame; a frame shows its index modulo 500.

Measured:

* *open*: ``VideoSource(path)``, the median of several opens in this process (each then
  closed); the code before opens it once, in a child process (it decodes every frame);
* *first frame*: ``VideoSource(path).frame(0)`` and then ``frame(n // 2)``, from a fresh
  open;
* *scrubbing*: in a fresh child process per contender, what ``PoseEditor`` does:
  ``VideoSource(path, cache_mb=32, proxy_quality=80)`` and ``start_proxy()``, then
  ``preview(i)`` at random frames for ~30 s while the proxy builds; resident memory
  sampled after every preview (psutil if installed, else ``/proc/self/status``) and the
  peak (VmHWM) at the end.  The code before keeps every JPEG in memory: its memory at the
  end of the clip is extrapolated from the bytes per frame so far;
* *scrubbing past the cap* (not with ``--quick``): the same session now with a 16 MiB
  proxy cap, scrubbing on until the proxy has stored twice its cap, so that the cap is
  seen to hold (the default, 64 MiB, takes ~10 minutes to pass on a busy 2-core machine;
  the RSS at the default cap is this one plus the difference of the caps).

Usage::

    PYTHONPATH=. python benchmarks/bench_long_clip.py [--quick] [--write] [--minutes M]

``--write`` replaces (or adds) the section ``## Long clip`` in ``benchmarks/RESULTS.md``.
``--quick``: a 2-minute clip, 10 s of scrubbing, 3 opens.  The exit code is 0 whether or
not a target is met (a measurement, not a test); 1 if a frame read back is wrong.
"""

from __future__ import annotations

import argparse
import datetime
import importlib.util
import json
import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np
from results import machine_info as _machine_line
from results import publish

ROOT = Path(__file__).resolve().parents[1]
SECTION = "## Long clip"
SIZE, FPS = (1280, 720), 25
OPEN_TARGET_S, RSS_TARGET_MB = 1.0, 400.0
CACHE = Path(tempfile.gettempdir()) / "humocap-bench"
SEGMENT = 500  # frames encoded; the clip repeats them
LONG_SCRUB_S = 600  # at most, scrubbing until the proxy has stored twice its memory cap
SMALL_CAP_MB = 16   # the cap of that run: 64 MiB would take ~10 min to pass on a busy machine


# ----------------------------------------------------------------------------- the clip
def scene(i: int, background: np.ndarray) -> np.ndarray:
    """Frame `i` of the synthetic scene, RGB; its index in 16 blocks of 40x40 on top."""
    w, h = SIZE
    rgb = background.copy()
    x = int(abs((7 * i) % (2 * (w - 200)) - (w - 200)))
    y = int(abs((5 * i) % (2 * (h - 260)) - (h - 260))) + 60
    cv2.rectangle(rgb, (x, y), (x + 200, y + 200), (230, 120, 20), -1)
    cv2.circle(rgb, (w - 1 - x // 2, h - 1 - y // 3), 60, (40, 200, 90), -1)
    for bit in range(16):
        rgb[:40, 40 * bit:40 * bit + 40] = 255 if i >> bit & 1 else 0
    return rgb


def index_of(rgb: np.ndarray) -> int:
    return sum(int(rgb[10:30, 40 * bit + 10:40 * bit + 30].mean() > 127) << bit
               for bit in range(16))


def make_clip(minutes: float) -> Path:
    """The cached clip of `minutes` minutes, made if missing: :data:`SEGMENT` frames of
    the scene encoded once by ``write_video``, then their packets repeated (each segment
    starts with a key frame) with shifted timestamps into one MP4, without re-encoding.
    (Encoding 30,000 frames of 720p took over half an hour on this shared machine.)"""
    import av

    from humocap.io.files import atomic_replace
    from humocap.video import write_video
    n = round(minutes * 60 * FPS)
    path = CACHE / f"long_{n}f_{SIZE[0]}x{SIZE[1]}_{FPS}fps_mpeg4.mp4"
    if path.is_file():
        return path
    CACHE.mkdir(parents=True, exist_ok=True)
    w, h = SIZE
    ramp = np.linspace(40, 160, w, dtype=np.float32)
    background = np.empty((h, w, 3), np.uint8)
    background[...] = np.stack([ramp, ramp[::-1], np.full(w, 90, np.float32)], -1)[None].astype(np.uint8)
    # a texture, so that frames cost about what real footage costs (JPEG ~100 KB at 720p)
    noise = np.random.default_rng(7).integers(0, 256, (h, w, 3), dtype=np.uint8)
    background = cv2.addWeighted(background, 0.75, cv2.GaussianBlur(noise, (0, 0), 1.5), 0.25, 0)
    print(f"making {path} ({n} frames; once, then cached) ...", flush=True)
    start = time.perf_counter()
    segment = CACHE / f"segment_{SEGMENT}f_{SIZE[0]}x{SIZE[1]}_{FPS}fps_mpeg4.mp4"
    if not segment.is_file():
        write_video(segment, (scene(i, background) for i in range(SEGMENT)), FPS)   # atomic
    with av.open(str(segment)) as seg:
        packets = [(p.pts, p.dts, p.is_keyframe, bytes(p)) for p in seg.demux(seg.streams.video[0])
                   if p.size]
        template = seg.streams.video[0]
        step = packets[1][0] - packets[0][0]
        with atomic_replace(path, suffix=".mp4") as tmp, av.open(str(tmp), "w") as out:
            stream = out.add_stream_from_template(template)
            for k in range(n):
                pts, dts, key, data = packets[k % SEGMENT]
                packet = av.Packet(data)
                shift = (k // SEGMENT) * SEGMENT * step
                packet.pts, packet.dts = pts + shift, dts + shift
                packet.is_keyframe = key
                packet.time_base = template.time_base
                packet.stream = stream
                out.mux(packet)
    print(f"  {time.perf_counter() - start:.0f} s, {path.stat().st_size / 2**20:.0f} MiB", flush=True)
    return path


# ----------------------------------------------------------------------------- contenders
def before_source() -> str:
    """humocap/video.py as it was before the package (from git)."""
    def git(*args: str) -> str:
        return subprocess.run(["git", *args], cwd=ROOT, capture_output=True, text=True,
                              check=True).stdout
    try:
        return git("show", "HEAD:humocap/video.py")            # not split here yet
    except subprocess.CalledProcessError:
        gone = git("log", "--diff-filter=D", "-1", "--format=%H", "--", "humocap/video.py").strip()
        return git("show", f"{gone}^:humocap/video.py")


def load(which: str):
    """The module whose VideoSource is measured: ``after`` (humocap.video) or ``before``."""
    if which == "after":
        import humocap.video
        return humocap.video
    with tempfile.TemporaryDirectory(prefix="humocap-before-") as folder:
        file = Path(folder) / "humocap_video_before.py"
        file.write_text(before_source())
        spec = importlib.util.spec_from_file_location("humocap_video_before", file)
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
    return module


def rss_mb() -> float:
    try:
        import psutil
        return psutil.Process().memory_info().rss / 2**20
    except ImportError:
        return status_mb("VmRSS")


def status_mb(key: str) -> float:
    text = Path("/proc/self/status").read_text()
    return int(re.search(rf"^{key}:\s+(\d+) kB", text, re.MULTILINE).group(1)) / 1024


def child(which: str, task: str, path: str, seconds: float) -> dict:
    """One measurement in this (fresh) process; returns what is printed as JSON.
    ``seconds < 0``: scrub with a proxy capped at :data:`SMALL_CAP_MB` until its file holds
    twice that, at most ``-seconds`` seconds."""
    module = load(which)
    imported = rss_mb()
    start = time.perf_counter()
    small = {"proxy_mb": SMALL_CAP_MB} if seconds < 0 else {}
    src = module.VideoSource(path, cache_mb=32, proxy_quality=80, **small)
    opened = time.perf_counter() - start
    out = {"which": which, "frames": len(src), "open_s": opened, "imported_mb": imported}
    if task == "open":
        start = time.perf_counter()
        first = src.frame(0)
        out["first_frame_s"] = time.perf_counter() - start
        start = time.perf_counter()
        middle = src.frame(len(src) // 2)
        out["middle_frame_s"] = time.perf_counter() - start
        out["ok"] = index_of(first) == 0 and index_of(middle) == (len(src) // 2) % SEGMENT
    else:
        src.start_proxy()
        rng = np.random.default_rng(7)
        peak, latencies, wrong = rss_mb(), [], 0
        # seconds < 0: until the proxy has stored twice its memory cap (at most -seconds s)
        end = time.monotonic() + abs(seconds)
        past_cap = seconds < 0
        while time.monotonic() < end:
            if past_cap:
                info = src.proxy_info()
                if info.disk_nbytes > 2 * info.max_nbytes or info.done == info.total:
                    break
            i = int(rng.integers(len(src)))
            t = time.perf_counter()
            rgb = src.preview(i)
            latencies.append(time.perf_counter() - t)
            wrong += index_of(rgb) != i % SEGMENT
            peak = max(peak, rss_mb())
        info = src.proxy_info()
        disk = info[8] if len(info) > 8 else 0
        out |= {"previews": len(latencies), "wrong": wrong, "seconds": time.monotonic() - end + abs(seconds),
                "preview_ms_median": 1e3 * float(np.median(latencies)),
                "preview_ms_p90": 1e3 * float(np.percentile(latencies, 90)),
                "rss_end_mb": rss_mb(), "rss_peak_mb": peak, "hwm_mb": status_mb("VmHWM"),
                "proxy_done": info.done, "proxy_mem_mb": info.nbytes / 2**20,
                "proxy_cap_mb": (info[7] if len(info) > 7 else float("inf")) / 2**20,
                "proxy_disk_mb": disk / 2**20,
                "proxy_bytes_per_frame": (disk or info.nbytes) / max(info.done, 1)}
    src.close()
    return out


def run_child(which: str, task: str, path: Path, seconds: float = 0) -> dict:
    done = subprocess.run([sys.executable, __file__, "--child", which, task, str(path), str(seconds)],
                          capture_output=True, text=True, env={**os.environ, "PYTHONPATH": str(ROOT)})
    if done.returncode:
        raise RuntimeError(f"child {which} {task} failed:\n{done.stderr[-2000:]}")
    return json.loads(done.stdout.strip().splitlines()[-1])


def busy_processes() -> str:
    """The other busy processes (other engineers' tests share this machine)."""
    try:
        lines = subprocess.run(["ps", "-eo", "pcpu,comm", "--sort=-pcpu", "--no-headers"],
                               capture_output=True, text=True, timeout=10).stdout.splitlines()
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    busy = [line.split(None, 1) for line in lines]
    busy = [f"{name} {cpu}%" for cpu, name in (b for b in busy if len(b) == 2)
            if float(cpu) >= 5 and name not in ("ps",)]
    return ", ".join(busy[:8]) or "none over 5 % CPU"


# ----------------------------------------------------------------------------- main
def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="a 2-minute clip, 10 s scrubs, 3 opens")
    parser.add_argument("--minutes", type=float, help="clip length (default 20, 2 with --quick)")
    parser.add_argument("--scrub-seconds", type=float, help="scrubbing time per contender (30)")
    parser.add_argument("--write", action="store_true", help="write the results to RESULTS.md")
    parser.add_argument("--child", nargs=4, help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.child:
        which, task, path, seconds = args.child
        print(json.dumps(child(which, task, path, float(seconds))))
        return 0
    minutes = args.minutes or (2 if args.quick else 20)
    scrub_s = args.scrub_seconds or (10 if args.quick else 30)
    opens = 3 if args.quick else 7
    load_before, busy_before = os.getloadavg(), busy_processes()
    path = make_clip(minutes)

    from humocap.video import VideoSource
    times = []
    for _ in range(opens):
        start = time.perf_counter()
        src = VideoSource(path)
        times.append(time.perf_counter() - start)
        info = src.count_info()
        src.close()
    print(f"after: open {np.median(times):.3f} s (median of {opens}), count {info}", flush=True)
    after_open = run_child("after", "open", path)
    print(f"after: {after_open}", flush=True)
    after_scrub = run_child("after", "scrub", path, scrub_s)
    print(f"after: {after_scrub}", flush=True)
    after_long = run_child("after", "scrub", path, -LONG_SCRUB_S) if not args.quick else None
    print(f"after, scrubbing until the proxy is past its memory cap: {after_long}", flush=True)
    print("before: opening decodes every frame, this takes a while ...", flush=True)
    before_open = run_child("before", "open", path)
    print(f"before: {before_open}", flush=True)
    before_scrub = run_child("before", "scrub", path, scrub_s)
    print(f"before: {before_scrub}", flush=True)
    load_after, busy_after = os.getloadavg(), busy_processes()
    problems = [f"{r['which']} {task}: a frame read back is wrong"
                for task, r in [("open", after_open), ("open", before_open)] if not r["ok"]]
    problems += [f"{r['which']} scrub: {r['wrong']} previews were other frames"
                 for r in (after_scrub, before_scrub) if r["wrong"]]
    if len({r["frames"] for r in (after_open, before_open, after_scrub, before_scrub)}) != 1:
        problems.append("the contenders count different numbers of frames")
    if problems:
        print("DISAGREE:\n  " + "\n  ".join(problems))
        return 1

    n = after_open["frames"]
    open_s = float(np.median(times))
    before_full_mb = before_scrub["proxy_bytes_per_frame"] * n / 2**20
    size_mb = path.stat().st_size / 2**20
    # the code before adds each frame's JPEG to memory; now memory stops at the cap
    before_rss_full = before_scrub["rss_end_mb"] + (n - before_scrub["proxy_done"]) * \
        before_scrub["proxy_bytes_per_frame"] / 2**20
    after_rss_full = after_scrub["rss_end_mb"] + max(after_scrub["proxy_cap_mb"] - after_scrub["proxy_mem_mb"], 0)
    lines = [
        f"Run {datetime.datetime.now(datetime.UTC):%Y-%m-%d %H:%M UTC}: "
        f"`python benchmarks/bench_long_clip.py{' ' + ' '.join(argv if argv is not None else sys.argv[1:])}`.",
        "", f"Machine: {_machine_line(f'numpy {np.__version__}, OpenCV {cv2.__version__}')}.", "",
        f"Load average (1 min) {load_before[0]:.1f} before, {load_after[0]:.1f} after; other "
        f"busy processes before: {busy_before}; after: {busy_after} (other engineers run "
        "tests on this machine: compare ratios, not absolute times).", "",
        f"Clip: {minutes:g} minutes, {n} frames of {SIZE[0]}x{SIZE[1]} at {FPS} fps, MPEG-4 "
        f"Part 2 by `write_video`, {size_mb:.0f} MiB (a synthetic scene; cached in {CACHE}). "
        f"Frame count: `{info.source}` (final: {info.final}).", "",
        "| | before (`video.py`) | after (`video/`) | before / after |", "|---|---:|---:|---:|",
        f"| open `VideoSource(path)` | {before_open['open_s']:.2f} s (one open) | "
        f"{open_s:.3f} s (median of {opens}; {min(times):.3f}–{max(times):.3f}) | "
        f"{before_open['open_s'] / open_s:.0f}× |",
        f"| open + `frame(0)` in a fresh process | {before_open['open_s'] + before_open['first_frame_s']:.2f} s | "
        f"{after_open['open_s'] + after_open['first_frame_s']:.3f} s | "
        f"{(before_open['open_s'] + before_open['first_frame_s'])
           / (after_open['open_s'] + after_open['first_frame_s']):.0f}× |",
        f"| then `frame(n // 2)` (a seek) | {1e3 * before_open['middle_frame_s']:.0f} ms | "
        f"{1e3 * after_open['middle_frame_s']:.0f} ms | |",
        f"| scrubbing {scrub_s:g} s (`preview`, proxy building): previews | {before_scrub['previews']} | "
        f"{after_scrub['previews']} | |",
        f"| preview median / p90 | {before_scrub['preview_ms_median']:.1f} / {before_scrub['preview_ms_p90']:.1f} ms | "
        f"{after_scrub['preview_ms_median']:.1f} / {after_scrub['preview_ms_p90']:.1f} ms | |",
        f"| proxy frames built meanwhile | {before_scrub['proxy_done']} | {after_scrub['proxy_done']} | |",
        f"| proxy in memory at the end | {before_scrub['proxy_mem_mb']:.0f} MiB | "
        f"{after_scrub['proxy_mem_mb']:.0f} MiB (cap {after_scrub['proxy_cap_mb']:.0f} MiB; "
        f"{after_scrub['proxy_disk_mb']:.0f} MiB in its file) | |",
        f"| RSS peak while scrubbing (sampled; VmHWM) | {before_scrub['rss_peak_mb']:.0f} MB "
        f"({before_scrub['hwm_mb']:.0f}) | "
        f"{after_scrub['rss_peak_mb']:.0f} MB ({after_scrub['hwm_mb']:.0f}) | "
        f"{before_scrub['hwm_mb'] / after_scrub['hwm_mb']:.1f}× |",
        f"| proxy memory once built, whole clip | {before_full_mb:,.0f} MiB (extrapolated: "
        f"{before_scrub['proxy_bytes_per_frame'] / 1e3:.0f} KB × {n} frames) | ≤ the cap "
        f"({after_scrub['proxy_cap_mb']:.0f} MiB) | |",
        f"| RSS once the proxy holds the whole clip (extrapolated from the end of the scrub) | "
        f"{before_rss_full:,.0f} MB | ≤ {after_rss_full:.0f} MB | {before_rss_full / after_rss_full:.1f}× |",
        ""]
    if after_long is not None:
        lines += [
            f"After, with `proxy_mb={SMALL_CAP_MB}` (the default is {after_scrub['proxy_cap_mb']:.0f} MiB "
            "here; passing it takes ~10 minutes of building on this busy machine), scrubbing on until the "
            f"proxy's file held twice the cap: {after_long['previews']} previews in "
            f"{after_long['seconds']:.0f} s (median {after_long['preview_ms_median']:.1f} ms, p90 "
            f"{after_long['preview_ms_p90']:.1f} ms), {after_long['proxy_done']} frames built, "
            f"{after_long['proxy_disk_mb']:.0f} MiB on disk, {after_long['proxy_mem_mb']:.0f} MiB in memory; "
            f"RSS peak {after_long['rss_peak_mb']:.0f} MB (VmHWM {after_long['hwm_mb']:.0f} MB); with "
            "the default cap that is at most "
            f"{after_long['hwm_mb'] - SMALL_CAP_MB + after_scrub['proxy_cap_mb']:.0f} MB "
            "(the cap's difference added).", ""]
    lines += ["| target | measured | result |", "|---|---:|---|"]
    failed = []

    def verdict(label: str, value: float, limit: float, unit: str) -> None:
        ok = value <= limit
        lines.append(f"| {label} ≤ {limit:g} {unit} | {value:.3g} {unit} | {'PASS' if ok else '**FAIL**'} |")
        if not ok:
            failed.append(f"{label} = {value:.3g} {unit}, target ≤ {limit:g}")

    verdict(f"open a {minutes:g}-minute 720p clip (median)", open_s, OPEN_TARGET_S, "s")
    verdict("RSS peak (VmHWM) of a scrubbing session", after_scrub["hwm_mb"], RSS_TARGET_MB, "MB")
    if after_long is not None:
        verdict("RSS peak (VmHWM) past the proxy's cap, at the default cap",
                after_long["hwm_mb"] - SMALL_CAP_MB + after_scrub["proxy_cap_mb"], RSS_TARGET_MB, "MB")
    publish(SECTION, lines, failed, args.write)
    return 0


if __name__ == "__main__":
    sys.exit(main())
