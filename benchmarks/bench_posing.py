"""Benchmark: the posing hot path of ``PoseEditor``, against a bare PyVista render.

The hot path is: slider change -> joint quaternion -> forward kinematics -> move the
segment actors -> off-screen render (VTK through EGL, on the editor's one render thread)
-> composite on the cached video frame -> JPEG -> ``ipywidgets.Image``.  Measured, side
by side in one process, at 640x480 and 1280x720:

* **slider -> JPEG ready**: a real ``PoseEditor`` on a clip of that size (a key every
  18 frames, as the 78 keys of 1400 frames in ``bench_interpolation.py``; autosave on),
  posed on a key frame.  The benchmark sets ``editor.sliders["l_elbow.x"].value`` from
  the main thread (as ipykernel does on a comm message) and stamps the moment the new
  JPEG lands in ``editor.image.value`` (a traitlets observer, which runs on the render
  thread right after the assignment).  Between samples it waits until the editor is
  idle (``editor.wait()``: the status line and the autosave are done), outside the
  timing.  Against: a **bare** ``pyvista.Plotter(off_screen=True)`` holding copies of
  the same meshes with the same colours, lights, window size and camera, built and
  driven in its own ``RenderWorker`` thread, so that it pays the same thread hand-off:
  the main thread submits "set the forearm actor's user matrix, ``render()``,
  ``screenshot()``" and the job stamps its end, on the render thread, like the
  observer.  Garbage collection stays on (a latency percentile should include it).
* **where the time goes**: each stage once per round on a render thread of its own
  (the video frame from ``preview`` as the editor gets it, forward kinematics,
  ``set_pose``, the GL render alone,
  ``render_rgba`` and ``composite`` of the whole image, ``render_over`` (the view's path:
  only the model's box read back and blended), ``encode_jpeg``; ``compose`` and
  ``render_frame`` as the editor calls them, in BGR) and the bare ``render()`` + ``screenshot()`` in its thread.
* **diagnostic, autosave off**: the same editor with its session's autosave thread
  detached (``session._autosaver``, private: a what-if, not a supported mode), to show
  what the background JSON write on every slider change costs the render.
* **drag**: a 60 Hz sweep of the slider for 1.5 s (the front end sends a value per
  mouse move), the same sweep for every editor: images shown per second, the main
  thread's time per change, and the settle time from the last change to its image.
* **scrub to a random frame**, per clip (640x480 and 1280x720 written as MPEG-4 by
  ``write_video``, and the real long-GOP H.264 clip
  ``../shared/data/video/openpose_examples_media_video.avi``, 1280x720, 205 frames, key
  frames at 0 and 150): cold ``frame(i)`` (``cache_mb=0``) and cold ``preview(i)``
  (``cache_mb=0``, proxy built) at indices taken from a fresh permutation, and
  ``frame(i)`` / ``preview(i)`` of a cached frame.  End to end in the editor (frame
  slider -> JPEG ready) on the H.264 clip as well, in the mesh and the skeleton view,
  once ``PoseEditor`` has built its proxy: a fresh frame, and a revisited one.
* **export** at 640x480, on a clip of 1400 frames (the reference workload; the real
  clip's frames cycled, MPEG-4, a key every 18 frames):
  ``export_video(view="mesh"/"skeleton", progress=False)`` in frames per second (it overlaps
  decoding, drawing and encoding in three threads),
  the skeleton export with ``codec="h264"`` too (for browsers: its cost, no target), and
  its parts measured apart: sequential decoding alone (``frames()``), the rendering alone
  (``compose`` on frames already in the cache, no encoding), and the MPEG-4 encoding
  alone (``write_video`` of frames held in memory, FFmpeg's encoder on every core through
  PyAV; BGR frames with ``bgr=True`` for the skeleton, as its export does).  The encoding
  alone bounds what a pipelined export can reach; the ratio export / encoding alone is
  reported too.  Beside it, OpenCV's ``cv2.VideoWriter`` (mp4v, one thread: humocap's
  writer before PyAV) on the same skeleton frames.
* **memory**: a fresh child process opens a 1400-frame 1280x720 clip (the real clip's
  frames cycled, MPEG-4) in a ``PoseEditor(path)`` (78 keys), renders 300 random frames
  and 30 slider changes, waits for the end of the editor's proxy build and reports its
  peak resident memory (VmHWM in ``/proc/self/status``); once scrubbing at once (while
  the proxy builds, so early frames come from ``frame()`` and fill the exact cache) and
  once scrubbing after the proxy is built.

Every editor here waits for its own proxy build before it is measured (``PoseEditor``
starts one in the background), so that the build's thread does not run meanwhile.

Contenders run interleaved (every one once per round, in a freshly shuffled order) so
that machine noise hits them alike; tables give medians and 95th percentiles, with
PASS/FAIL against the targets (medians).  Before timing, the bare scene must render the
same pixels as ``HumanoidScene``, the editor's JPEG must match ``render_frame`` of the
same state, ``preview`` must be within 30 dB PSNR of ``frame``, and an export must hold
every frame; otherwise the run stops with exit code 1.

Usage::

    PYTHONPATH=. python benchmarks/bench_posing.py [--quick] [--write] [--rounds N]

``--quick`` is a smoke run (5 rounds, 60-frame clips, a 300-frame memory clip).
``--write`` replaces (or adds) the section ``## Posing hot path`` in
``benchmarks/RESULTS.md``, keeping the other benchmarks' sections.  The exit code is 0
whether or not a target is met (this is a measurement, not a test).
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
import threading
import time
from collections import deque
from collections.abc import Callable, Iterator
from pathlib import Path

import cv2
import numpy as np
import pyvista as pv
from clips import cycled_frames
from results import machine_info as _machine_line
from results import publish
from vtkmodules.vtkCommonMath import vtkMatrix4x4

import humocap
import humocap.render  # first: it selects EGL before VTK makes a window
from humocap import forward_kinematics
from humocap._worker import RenderWorker
from humocap.overlay import composite, encode_jpeg
from humocap.render import HumanoidScene
from humocap.video import VideoSource, write_video
from humocap.widgets import PoseEditor

DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "video"
H264_CLIP = DATA / "openpose_examples_media_video.avi"
SECTION = "## Posing hot path"
RESULTS = Path(__file__).resolve().with_name("RESULTS.md")

SIZES = ((640, 480), (1280, 720))
ROUNDS, QUICK_ROUNDS = 60, 5
CLIP_FRAMES, QUICK_CLIP_FRAMES = 240, 60
EXPORT_ROUNDS, QUICK_EXPORT_ROUNDS = 3, 1
EXPORT_FRAMES, QUICK_EXPORT_FRAMES = 1400, 120   # the reference workload: ~1400 frames
DRAGS, QUICK_DRAGS = 5, 1
DRAG_HZ, DRAG_SECONDS = 60.0, 1.5
SESSION_FRAMES, QUICK_SESSION_FRAMES = 1400, 300
SESSION_SCRUBS, SESSION_SLIDES = 300, 30
KEY_SPACING = 18          # frames per key on average (78 keys in 1400 frames)
FPS = 25.0
SLIDER = "l_elbow.x"
JPEG_QUALITY = 85         # PoseEditor's default
TIMEOUT = 30.0            # s: a render that never shows up

SLIDER_MS, SLIDER_RATIO = 20.0, 1.3
SCRUB_COLD_MS, SCRUB_CACHED_MS = 50.0, 2.0
EXPORT_MESH_FPS, EXPORT_SKELETON_FPS = 50.0, 500.0
MEMORY_MB = 600.0

HAS_PROXY = hasattr(VideoSource, "preview") and hasattr(VideoSource, "start_proxy")


def label(size: tuple[int, int]) -> str:
    return f"{size[0]}x{size[1]}"


def abort(message: str) -> None:
    raise SystemExit(f"benchmark aborted, contenders disagree: {message}")


# ----------------------------------------------------------------------------- clips
def real_frames(count: int, size: tuple[int, int]) -> Iterator[np.ndarray]:
    """`count` RGB frames at `size`: the real clip decoded from the start again and
    again (realistic content for the JPEG and MPEG-4 coders), or, without it, a moving
    synthetic scene."""
    if not H264_CLIP.is_file():
        xx = np.arange(size[0])[None, :]
        base = np.random.default_rng(1).integers(0, 256, (size[1], size[0], 3), np.uint8)
        base = cv2.GaussianBlur(base, (0, 0), 3)
        for k in range(count):
            shade = ((xx + 4 * k) % 256)[..., None].astype(np.uint16)
            yield ((base.astype(np.uint16) + shade) // 2).astype(np.uint8)
        return
    yield from cycled_frames(H264_CLIP, count, size)


def opencv_mp4v(path: Path, frames_bgr: list[np.ndarray], fps: float) -> None:
    """The baseline encoder: OpenCV's FFmpeg writer, mp4v, on the calling thread."""
    height, width = frames_bgr[0].shape[:2]
    writer = cv2.VideoWriter(str(path), cv2.CAP_FFMPEG, cv2.VideoWriter.fourcc(*"mp4v"), fps, (width, height))
    if not writer.isOpened():
        abort("OpenCV cannot open an mp4v writer")
    for frame in frames_bgr:
        writer.write(frame)
    writer.release()


def make_clip(path: Path, count: int, size: tuple[int, int]) -> Path:
    write_video(path, real_frames(count, size), FPS)
    return path


# ----------------------------------------------------------------------------- editors
def add_keys(editor: PoseEditor, rng: np.random.Generator) -> list[int]:
    """Keys every KEY_SPACING frames on average (frame 0 included), each with random
    angles within 40 % of the joint limits on the limbs and the torso; returns them."""
    session, sk = editor.session, editor.skeleton
    n = len(editor.video)
    count = max(2, n // KEY_SPACING)
    frames = sorted({0, *rng.choice(np.arange(1, n), count - 1, replace=False).tolist()})
    joints = [sk.index(name) for name in ("vl5", "l_shoulder", "l_elbow", "r_shoulder", "r_elbow",
                                          "l_hip", "l_knee", "r_hip", "r_knee")]
    lo, hi = np.degrees(sk.limits[..., 0]), np.degrees(sk.limits[..., 1])
    lo, hi = np.where(np.isfinite(lo), lo, -30.0), np.where(np.isfinite(hi), hi, 30.0)
    mid, half = (lo + hi) / 2, 0.4 * (hi - lo) / 2
    for f in frames:
        session.go_to(int(f))
        for j in joints:
            session.set_joint(j, mid[j] + rng.uniform(-1, 1, 3) * half[j], degrees=True)
    return frames


def wait_proxy(video: VideoSource) -> float | None:
    """Wait for `video`'s proxy build if one was started; its build time (s) or None."""
    if not HAS_PROXY:
        return None
    try:
        if not video.wait_proxy(600):
            raise RuntimeError(f"{video.path}: proxy build failed: {video.proxy_info().error!r}")
    except humocap.HumocapError:        # no proxy was started
        return None
    return video.proxy_info().seconds


class Shown:
    """Stamps every new JPEG of an editor's image (the observer runs on the thread that
    assigns ``image.value``: the render thread)."""

    def __init__(self, editor: PoseEditor):
        self.event = threading.Event()
        self.stamp = 0.0
        self.count = 0
        editor.image.observe(self._on_value, "value")

    def _on_value(self, change: dict) -> None:
        self.stamp = time.perf_counter()
        self.count += 1
        self.event.set()


class Posing:
    """A PoseEditor with keys, a render observer and the slider under test."""

    def __init__(self, video: Path | VideoSource, keys_path: Path, rng: np.random.Generator | None,
                 wait_for_proxy: bool = True):
        """New keys from `rng`, or (None) the keys already in `keys_path`; then wait
        until the scrubbing proxy the editor builds in the background (if it does) is
        done, so that its thread does not run during the measurements."""
        self.editor = PoseEditor(video, keys_path, jpeg_quality=JPEG_QUALITY)
        self.keys = add_keys(self.editor, rng) if rng is not None else self.editor.keys.frames
        self.proxy_seconds = None
        if wait_for_proxy:
            self.proxy_seconds = wait_proxy(self.editor.video)
        self.frame = self.keys[len(self.keys) // 2]
        self.editor.go_to(self.frame)
        self.editor.wait()
        self.shown = Shown(self.editor)
        self.slider = self.editor.sliders[SLIDER]
        self.values = np.arange(self.slider.min, self.slider.max + 1e-9, self.slider.step)

    def fresh_value(self, rng: np.random.Generator) -> float:
        """A slider value at least 5 degrees from the current one (the image changes)."""
        far = self.values[np.abs(self.values - self.slider.value) >= 5.0]
        return float(rng.choice(far))

    def change(self, set_value: Callable[[], None]) -> tuple[float, float]:
        """(seconds until the new JPEG is shown, seconds the main thread spent)."""
        self.shown.event.clear()
        start = time.perf_counter()
        set_value()
        main = time.perf_counter() - start
        if not self.shown.event.wait(TIMEOUT):
            raise RuntimeError(f"no new image within {TIMEOUT:.0f} s "
                               f"(render error: {self.editor._render_error!r})")
        latency = self.shown.stamp - start
        self.editor.wait()          # idle again (status line, autosave): not timed
        return latency, main

    def slide(self, value: float) -> tuple[float, float]:
        return self.change(lambda: setattr(self.slider, "value", value))

    def scrub(self, frame: int) -> tuple[float, float]:
        return self.change(lambda: setattr(self.editor.frame_slider, "value", frame))

    def pose_with(self, value: float):
        """The current pose with the slider's joint axis at `value` degrees."""
        sk = self.editor.skeleton
        name, axis = SLIDER.split(".")
        j = sk.index(name)
        euler = np.degrees(self.editor.session.euler[j])
        euler[sk.euler_orders[j].lower().index(axis)] = value
        return self.editor.session.pose.with_joint(sk, j, euler, degrees=True)

    def close(self) -> None:
        self.editor.close()


# ----------------------------------------------------------------------------- bare
class BareScene:
    """The editor's scene rebuilt in a plain ``pyvista.Plotter(off_screen=True)``:
    copies of the same meshes, colours, visibility, matrices and camera, the same
    theme (no anti-aliasing), lights and window size; no humocap in the loop.

    Built on a render thread (a ``RenderWorker`` factory); ``self.agreement`` holds the
    largest colour difference against ``HumanoidScene.render_rgba`` where that is opaque
    and how many pixels differ in coverage.
    """

    def __init__(self, skeleton, camera, transforms: np.ndarray):
        ref = HumanoidScene(skeleton, camera)
        try:
            ref.set_pose(transforms)
            theme = pv.themes.DocumentTheme()
            theme.anti_aliasing = None
            theme.multi_samples = 0
            self.plotter = pv.Plotter(off_screen=True, window_size=list(camera.size), theme=theme,
                                      lighting="light kit")
            actors = []
            for actor in ref.segment_actors + ref.marker_actors:
                copy = self.plotter.add_mesh(actor.mapper.dataset.copy(), color=actor.prop.color,
                                             interpolation="gouraud", specular=0.15, specular_power=20.0,
                                             scalars=None, show_scalar_bar=False, reset_camera=False,
                                             render=False)
                matrix = vtkMatrix4x4()
                matrix.DeepCopy(actor.GetUserMatrix())
                copy.SetUserMatrix(matrix)
                copy.visibility = actor.visibility
                actors.append(copy)
            self.forearm = actors[ref.segment_joints.index(skeleton.index(SLIDER.split(".")[0]))]
            self.plotter.screenshot()          # the first render sets PyVista up (and its camera)
            self.plotter.renderer.GetActiveCamera().DeepCopy(ref.plotter.renderer.GetActiveCamera())
            self.plotter.renderer.ResetCameraClippingRange()
            self.plotter.render()              # screenshot() itself renders only the first time
            bare = np.asarray(self.plotter.screenshot())
            rgba = ref.render_rgba()
            opaque = rgba[..., 3] == 255
            background = np.all(bare == bare[0, 0], axis=-1)
            self.agreement = (int(np.abs(bare[opaque].astype(int) - rgba[opaque][:, :3]).max()),
                              int(np.count_nonzero(opaque == background)), int(opaque.sum()))
        finally:
            ref.close()

    def move(self, matrix: vtkMatrix4x4) -> float:
        """Move the forearm, render, read the image back; the time it is done."""
        self.forearm.SetUserMatrix(matrix)
        self.plotter.renderer.ResetCameraClippingRange()
        self.plotter.render()
        self.plotter.screenshot(return_img=True)
        return time.perf_counter()

    def close(self) -> None:
        self.plotter.close()


def bare_matrix(posing: Posing, value: float) -> vtkMatrix4x4:
    """The forearm's world matrix with the slider at `value` (computed before timing)."""
    pose = posing.pose_with(value)
    _, tf = forward_kinematics(posing.editor.skeleton, pose.root_position, pose.rotations)
    matrix = vtkMatrix4x4()
    matrix.DeepCopy(tf[posing.editor.skeleton.index(SLIDER.split(".")[0])].ravel().tolist())
    return matrix


# ----------------------------------------------------------------------------- checks
def psnr(a: np.ndarray, b: np.ndarray) -> float:
    mse = np.mean((a.astype(np.float64) - b) ** 2)
    return float("inf") if mse == 0 else float(10 * np.log10(255**2 / mse))


def decode_jpeg(data: bytes) -> np.ndarray:
    return cv2.cvtColor(cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR), cv2.COLOR_BGR2RGB)


def check_editor(posing: Posing, stage_worker: RenderWorker) -> float:
    """The editor's JPEG against ``render_frame`` of the same state: PSNR (dB)."""
    ed = posing.editor
    session = ed.session
    pose, frame, camera = session.pose, session.frame, ed.display_camera
    opacity = float(ed.opacity.value)
    ours = stage_worker.run(lambda scene: ed.compose(scene, frame, pose, "mesh", opacity, camera))
    shown = decode_jpeg(ed.image.value)
    if shown.shape != ours.shape:
        abort(f"editor image is {shown.shape}, compose gives {ours.shape}")
    score = psnr(shown, ours)
    if score < 30:
        abort(f"editor image vs compose of the same state: PSNR {score:.1f} dB")
    euler = np.degrees(session.euler[ed.skeleton.index(SLIDER.split(".")[0])])
    if not np.isclose(euler[0], posing.slider.value):
        abort(f"slider {SLIDER} = {posing.slider.value}, the session has {euler[0]}")
    return score


# ----------------------------------------------------------------------------- timing
def interleave(contenders: dict[str, Callable[[], float]], rounds: int, seed: int,
               progress: str = "") -> dict[str, np.ndarray]:
    """Seconds per sample: each round runs every contender once, in a shuffled order.

    A contender returns its own measurement (seconds), so that it can time exactly the
    span it means (e.g. until an observer fired on another thread)."""
    names = list(contenders)
    order = np.random.default_rng(seed)
    samples = {name: np.empty(rounds) for name in names}
    for r in range(rounds):
        for i in order.permutation(len(names)):
            samples[names[i]][r] = contenders[names[i]]()
        if progress and (r + 1) % max(1, rounds // 4) == 0:
            print(f"  {progress}: round {r + 1}/{rounds}", flush=True)
    return samples


def timed(fn: Callable[[], object]) -> float:
    start = time.perf_counter()
    fn()
    return time.perf_counter() - start


def stage_contenders(posing: Posing, worker: RenderWorker) -> dict[str, Callable[[], float]]:
    """Each stage of ``compose`` + JPEG, timed on `worker`'s thread (its own scene, the
    editor's configuration); plus the main thread's round trip to it."""
    ed = posing.editor
    pose, frame, camera = ed.session.pose, posing.frame, ed.display_camera
    opacity = float(ed.opacity.value)
    sk = ed.skeleton
    preview = getattr(ed.video, "preview", ed.video.frame)
    rgb = preview(frame)
    _, tf = forward_kinematics(sk, pose.root_position, pose.rotations)
    worker.run(lambda scene: (scene.set_camera(camera), scene.set_pose(tf)))
    rgba = worker.run(lambda scene: scene.render_rgba())
    out = composite(rgb, rgba, opacity)
    bgr = np.ascontiguousarray(rgb[..., ::-1])
    out_bgr = np.ascontiguousarray(out[..., ::-1])

    def on_worker(fn):
        return lambda: worker.run(lambda scene: timed(lambda: fn(scene)))

    return {
        "video frame as the editor gets it (`preview`: exact if cached, else the proxy's JPEG)":
            on_worker(lambda s: preview(frame)),
        "forward_kinematics": on_worker(lambda s: forward_kinematics(sk, pose.root_position, pose.rotations)),
        "set_pose (31 actor matrices)": on_worker(lambda s: s.set_pose(tf)),
        "GL render alone (`Render()`, no read back)": on_worker(lambda s: s.plotter.render_window.Render()),
        "render_rgba (render + read back + flip, the whole image)": on_worker(lambda s: s.render_rgba()),
        "composite (of the whole image)": on_worker(lambda s: composite(rgb, rgba, opacity)),
        "render_over, BGR (render + read back + blend of the model's box: the view's path)":
            on_worker(lambda s: s.render_over(bgr, opacity, bgr=True)),
        "encode_jpeg (q 85), BGR": on_worker(lambda s: encode_jpeg(out_bgr, JPEG_QUALITY, bgr=True)),
        "compose, BGR (frame + FK + render_over)":
            on_worker(lambda s: ed.compose(s, frame, pose, "mesh", opacity, camera, bgr=True)),
        "render_frame (compose + JPEG)":
            on_worker(lambda s: ed.render_frame(s, frame, pose, "mesh", opacity, camera)),
        "keys.check() (status line, after the image)": on_worker(lambda s: ed.keys.check()),
        "main -> render thread round trip (no-op job)": lambda: timed(lambda: worker.run(lambda s: None)),
    }


def drag(posing: Posing, rng: np.random.Generator) -> tuple[float, float, float]:
    """A DRAG_HZ sweep over part of the slider's range: (images per second, settle
    seconds from the last change to its image, median main-thread seconds per change)."""
    n = int(DRAG_HZ * DRAG_SECONDS)
    lo, hi = posing.slider.min, posing.slider.max
    start_value = rng.uniform(lo, lo + 0.2 * (hi - lo))
    sweep = start_value + 0.6 * (hi - lo) * np.sin(np.linspace(0, np.pi, n))
    values = np.round(sweep / posing.slider.step) * posing.slider.step
    values = values[np.concatenate([[True], np.diff(values) != 0])]
    if values[0] == posing.slider.value:
        values = values[1:]
    count = posing.shown.count
    main = []
    begin = time.perf_counter()
    for k, v in enumerate(values):
        delay = begin + k / DRAG_HZ - time.perf_counter()
        if delay > 0:
            time.sleep(delay)
        t = time.perf_counter()
        posing.slider.value = float(v)
        main.append(time.perf_counter() - t)
    last = t
    posing.editor.wait()
    images = posing.shown.count - count
    return images / (last - begin), posing.shown.stamp - last, float(np.median(main))


class ColdIndices:
    """Indices from a fresh permutation of the clip (never one seen before while any
    is left)."""

    def __init__(self, n: int, rng: np.random.Generator):
        self.n, self.rng, self.left = n, rng, []

    def __call__(self) -> int:
        if not self.left:
            self.left = self.rng.permutation(self.n).tolist()
        return int(self.left.pop())


# ----------------------------------------------------------------------------- memory
def proc_status_mb() -> dict[str, float]:
    text = Path("/proc/self/status").read_text()
    return {key: int(re.search(rf"^{key}:\s+(\d+) kB", text, re.M).group(1)) / 1024
            for key in ("VmRSS", "VmHWM", "RssAnon", "RssFile")}


def memory_child(path: str, wait_first: bool, scrubs: int) -> None:
    """In a fresh process: a ``PoseEditor(path)`` session (a key every KEY_SPACING
    frames), `scrubs` random frames rendered and SESSION_SLIDES slider changes, started
    at once (while the editor's proxy builds) or after the proxy is built
    (`wait_first`); at the end the proxy is complete either way.  One JSON line."""
    tmp = Path(tempfile.mkdtemp(prefix="humocap-mem-"))
    try:
        before = proc_status_mb()["VmRSS"]
        rng = np.random.default_rng(3)
        posing = Posing(Path(path), tmp / "keys.humocap.json", rng, wait_for_proxy=wait_first)
        ed = posing.editor
        opened = proc_status_mb()["VmRSS"]
        cold = ColdIndices(len(ed.video), rng)
        for _ in range(scrubs):
            i = cold()
            if i != ed.frame_slider.value:
                posing.scrub(i)
        for _ in range(SESSION_SLIDES):
            posing.slide(posing.fresh_value(rng))
        wait_proxy(ed.video)
        end = proc_status_mb()
        cache = ed.video.cache_info()
        proxy_mib = ed.video.proxy_info().nbytes / 2**20 if HAS_PROXY else 0.0
        print(json.dumps({"frames": len(ed.video), "size": list(ed.video.size),
                          "keys": len(ed.keys), "imported": before, "opened": opened,
                          "end": end["VmRSS"], "peak": end["VmHWM"],
                          "anon": end["RssAnon"], "file": end["RssFile"],
                          "proxy_mib": proxy_mib, "cache_mib": cache.nbytes / 2**20,
                          "renders": posing.shown.count}))
        posing.close()
        ed.video.close()
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def measure_memory(path: Path, wait_first: bool, scrubs: int) -> dict:
    args = [sys.executable, __file__, "--memory-child", str(path), "--scrubs", str(scrubs)]
    out = subprocess.run(args + (["--wait-proxy"] if wait_first else []), capture_output=True, text=True, check=False,
                         env={**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[1])})
    if out.returncode != 0:
        raise RuntimeError(f"memory child failed ({out.returncode}):\n{out.stderr[-3000:]}")
    return json.loads(out.stdout.strip().splitlines()[-1])


# ----------------------------------------------------------------------------- report
def machine_info() -> str:
    import ipywidgets
    import vtkmodules
    return _machine_line(f"numpy {np.__version__}, OpenCV {cv2.__version__}, PyVista {pv.__version__}, "
                         f"VTK {vtkmodules.__version__}, ipywidgets {ipywidgets.__version__}")


def ms(a: np.ndarray) -> tuple[float, float]:
    return float(np.median(a) * 1e3), float(np.percentile(a, 95) * 1e3)


class Verdicts:
    def __init__(self):
        self.rows: list[str] = []
        self.failed: list[str] = []

    def add(self, what: str, value: float, unit: str, target: float, kind: str, note: str = "") -> None:
        ok = value <= target if kind == "max" else value >= target
        want = f"{'≤' if kind == 'max' else '≥'} {target:g} {unit}"
        shown = f"{value:.2f} {unit}" if value < 100 else f"{value:.0f} {unit}"
        self.rows.append(f"| {what} | {shown} | {want} | {'PASS' if ok else '**FAIL**'} |"
                         + (f" {note} |" if note else " |"))
        if not ok:
            self.failed.append(f"{what} = {shown}, target {want}")


def report(res: dict) -> tuple[list[str], list[str]]:
    v = Verdicts()
    lines = [f"Workload: clips of {res['clip_frames']} frames at 640x480 and 1280x720 (the real clip's "
             f"frames, MPEG-4), {res['keys']} keys each, slider `{SLIDER}` moved on a key frame "
             f"(autosave on), JPEG quality {JPEG_QUALITY}; {res['rounds']} interleaved rounds; renderer "
             f"{res['gl']}; load average {res['load_before']} before, {res['load_after']} after.", "",
             "**Slider -> JPEG ready** (each sample from an idle editor; bare: same scene, own render "
             "thread, forearm moved, `render()` + `screenshot()`):", "",
             "| contender | size | median ms | p95 ms | main thread ms |", "|---|---|---:|---:|---:|"]
    slider = res["slider"]
    for size in res["sizes"]:
        lat, main = slider[f"editor {size}"], slider[f"editor {size} main"]
        lines.append(f"| PoseEditor slider -> `image.value` | {size} | {ms(lat)[0]:.1f} | {ms(lat)[1]:.1f} "
                     f"| {np.median(main) * 1e3:.2f} |")
        bare = slider[f"bare {size}"]
        lines.append(f"| bare PyVista render + screenshot | {size} | {ms(bare)[0]:.1f} | {ms(bare)[1]:.1f} | — |")
        quiet = slider.get(f"editor {size} autosave off")
        if quiet is not None:
            lines.append(f"| *diagnostic*: PoseEditor, autosave thread detached | {size} | {ms(quiet)[0]:.1f} "
                         f"| {ms(quiet)[1]:.1f} | {np.median(slider[f'editor {size} autosave off main']) * 1e3:.2f} |")
    lines += ["", "| ratio of medians | ratio | per-round p10–p90 |", "|---|---:|---:|"]
    for size in res["sizes"]:
        lat, bare = slider[f"editor {size}"], slider[f"bare {size}"]
        ratio = np.median(lat) / np.median(bare)
        lo, hi = np.percentile(lat / bare, [10, 90])
        lines.append(f"| editor / bare, {size} | {ratio:.2f}× | {lo:.2f}–{hi:.2f}× |")
        quiet = slider.get(f"editor {size} autosave off")
        if quiet is not None:
            lo, hi = np.percentile(lat / quiet, [10, 90])
            lines.append(f"| editor / editor without autosave, {size} | {np.median(lat) / np.median(quiet):.2f}× "
                         f"| {lo:.2f}–{hi:.2f}× |")
    lines += ["", "**Where the time goes** (median ms, each stage on a render thread of its own; the "
              "editor runs compose → JPEG → `image.value`, then the status line if the keys changed):", "",
              "| stage | " + " | ".join(res["sizes"]) + " |", "|---|" + "---:|" * len(res["sizes"])]
    for stage in res["stages"][res["sizes"][0]]:
        lines.append(f"| {stage} | " + " | ".join(f"{np.median(res['stages'][s][stage]) * 1e3:.2f}"
                                                 for s in res["sizes"]) + " |")
    lines += ["", f"**Drag** ({DRAG_HZ:.0f} Hz slider changes for {DRAG_SECONDS:g} s, {res['drags']} drags "
              "per size, medians):", "", "| size | images shown / s | settle ms (last change → its image) "
              "| main thread ms per change |", "|---|---:|---:|---:|"]
    for size, runs in res["drag"].items():
        d = np.array(runs)
        lines.append(f"| {size} | {np.median(d[:, 0]):.1f} | {np.median(d[:, 1]) * 1e3:.1f} "
                     f"| {np.median(d[:, 2]) * 1e3:.2f} |")

    lines += ["", "**Scrub to a random frame** (`VideoSource`; cold: fresh indices, `cache_mb=0`; "
              "cached: a frame in the default 128 MiB cache):", "",
              "| clip | access | median ms | p95 ms |", "|---|---|---:|---:|"]
    for clip, rows in res["scrub"].items():
        for access, t in rows.items():
            lines.append(f"| {clip} | {access} | {ms(t)[0]:.2f} | {ms(t)[1]:.2f} |")
    if res["editor_scrub"]:
        lines += ["", "**Scrub in the editor** (frame slider → JPEG ready, the H.264 clip at 1280x720; a fresh "
                  "frame comes from the proxy, a revisited one from the exact-frame cache):",
                  "", "| editor | frame | median ms | p95 ms | main thread ms |", "|---|---|---:|---:|---:|"]
        for name, (lat, main) in res["editor_scrub"].items():
            editor, _, frame = name.partition(": ")
            lines.append(f"| {editor} | {frame} | {ms(lat)[0]:.1f} | {ms(lat)[1]:.1f} "
                         f"| {np.median(main) * 1e3:.2f} |")

    n = res["export_frames"]
    lines += ["", f"**Export** at 640x480, {n} frames, {res['export_rounds']} interleaved rounds (median):", "",
              "| what | frames/s | ms per frame |", "|---|---:|---:|"]
    for name, t in res["export"].items():
        sec = float(np.median(t))
        lines.append(f"| {name} | {n / sec:.1f} | {sec / n * 1e3:.2f} |")
    enc = next(t for name, t in res["export"].items() if name.startswith("… MPEG-4 encode alone, skeleton"))
    exp = res["export"]["`export_video(view='skeleton')`"]
    lines += ["", (f"Skeleton export / its MPEG-4 encoding alone: {np.median(enc) / np.median(exp):.2f}× "
                   "the frame rate (1.00× = the encoder is the only limit).")]
    cv = next(t for name, t in res["export"].items() if name.startswith("… OpenCV's mp4v writer alone"))
    lines += ["", (f"`write_video` (MPEG-4, PyAV) / OpenCV's mp4v writer, same skeleton frames: "
                   f"{np.median(cv) / np.median(enc):.2f}× the frame rate.")]

    lines += ["", "**Memory** (fresh process; 1280x720 MPEG-4 clip; peak = VmHWM):", "",
              "| session | frames | keys | after import MB | editor open MB | end MB "
              "| peak MB | at the end: anonymous / file-backed MB | proxy MiB | frame cache MiB |",
              "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for name, m in res["memory"].items():
        lines.append(f"| {name} | {m['frames']} | {m['keys']} | {m['imported']:.0f} | {m['opened']:.0f} "
                     f"| {m['end']:.0f} | {m['peak']:.0f} | {m['anon']:.0f} / {m['file']:.0f} "
                     f"| {m['proxy_mib']:.0f} | {m['cache_mib']:.0f} |")

    first = res["sizes"][0]
    v.add(f"slider → JPEG median, {first}", ms(slider[f"editor {first}"])[0], "ms", SLIDER_MS, "max")
    for size in res["sizes"]:
        ratio = np.median(slider[f"editor {size}"]) / np.median(slider[f"bare {size}"])
        v.add(f"slider → JPEG / bare render, {size}", ratio, "×", SLIDER_RATIO, "max")
    for clip, rows in res["scrub"].items():
        cold = {a: float(np.median(t) * 1e3) for a, t in rows.items() if "cold" in a}
        best = min(cold, key=cold.get)
        v.add(f"cold scrub, {clip}", cold[best], "ms", SCRUB_COLD_MS, "max", f"best: {best}")
        cached = {a: float(np.median(t) * 1e3) for a, t in rows.items() if "cached" in a}
        worst = max(cached, key=cached.get)
        v.add(f"cached scrub, {clip}", cached[worst], "ms", SCRUB_CACHED_MS, "max", f"worst: {worst}")
    for view, target in (("mesh", EXPORT_MESH_FPS), ("skeleton", EXPORT_SKELETON_FPS)):
        t = res["export"][f"`export_video(view={view!r})`"]
        v.add(f"export, {view}, 640x480", n / float(np.median(t)), "frames/s", target, "min")
    for name, m in res["memory"].items():
        v.add(f"peak memory, {name}, {m['frames']} frames", m["peak"], "MB", MEMORY_MB, "max")
    lines += ["", "| what | measured | target | result | note |", "|---|---:|---:|---|---|"] + v.rows
    lines += [""] + [f"- {note}" for note in res["notes"]]
    return lines, v.failed


def run(args, tmp: Path) -> dict:
    quick = args.quick
    rounds = args.rounds if args.rounds is not None else QUICK_ROUNDS if quick else ROUNDS
    n_frames = QUICK_CLIP_FRAMES if quick else CLIP_FRAMES
    rng = np.random.default_rng(11)
    res: dict = {"rounds": rounds, "clip_frames": n_frames, "sizes": [label(s) for s in SIZES],
                 "load_before": " ".join(f"{x:.1f}" for x in os.getloadavg()), "notes": []}
    notes = res["notes"]
    if not H264_CLIP.is_file():
        notes.append(f"{H264_CLIP} is missing: synthetic clip content, no H.264 rows.")
    if not HAS_PROXY:
        notes.append("this `VideoSource` has no `preview`/proxy: `frame` only.")

    print(f"making {n_frames}-frame clips ...", flush=True)
    clips = {label(s): make_clip(tmp / f"clip-{label(s)}.mp4", n_frames, s) for s in SIZES}
    session_frames = QUICK_SESSION_FRAMES if quick else SESSION_FRAMES
    session_clip = make_clip(tmp / f"session-{session_frames}.mp4", session_frames, SIZES[1])

    closers: list[Callable[[], None]] = []
    try:
        # ------------------------------------------------------------- slider
        posings, bares, stage_workers = {}, {}, {}
        for size in SIZES:
            name = label(size)
            posing = Posing(clips[name], tmp / f"slider-{name}.humocap.json", rng)
            closers.append(posing.close)
            posings[name] = posing
            ed = posing.editor
            pose = ed.session.pose
            _, tf = forward_kinematics(ed.skeleton, pose.root_position, pose.rotations)
            cam = ed.display_camera
            bares[name] = RenderWorker(lambda cam=cam, tf=tf, sk=ed.skeleton: BareScene(sk, cam, tf),
                                       name=f"bare {name}")
            closers.append(bares[name].close)
            diff, coverage, opaque = bares[name].scene.agreement
            if diff > 2 or coverage > 0.002 * opaque:
                abort(f"bare scene {name}: colours differ by up to {diff}, coverage of {coverage} of "
                      f"{opaque} body pixels")
            notes.append(f"bare scene = HumanoidScene at {name}: colours within {diff} levels on "
                         f"{opaque} body pixels, {coverage} pixels of different coverage.")
            stage_workers[name] = RenderWorker(lambda ed=ed: HumanoidScene(ed.skeleton, ed.display_camera),
                                               name=f"stages {name}")
            closers.append(stage_workers[name].close)
            res["keys"] = len(ed.keys)
        res["gl"] = bares[label(SIZES[0])].run(lambda s: s.plotter.render_window.ReportCapabilities()
                                              .split("OpenGL renderer string:")[1].splitlines()[0].strip())

        # the same slider values for the editor and the bare scene of one size, per round
        plans = {}
        for name, posing in posings.items():
            values, current = [], posing.slider.value
            for _ in range(rounds):
                far = posing.values[np.abs(posing.values - current) >= 5.0]
                current = float(rng.choice(far))
                values.append(current)
            plans[name] = (values, [bare_matrix(posing, val) for val in values])
        # diagnostic: the same editors without the autosave thread (private attribute)
        quiet = {}
        for name in posings:
            posings[name].editor.wait()
            copy = tmp / f"quiet-{name}.humocap.json"
            shutil.copy(posings[name].editor.keys_path, copy)
            posing = Posing(clips[name], copy, None)     # the same keys, frame and pose
            closers.append(posing.close)
            saver = getattr(posing.editor.session, "_autosaver", None)
            if saver is not None:
                posing.editor.session._autosaver = None
                saver.close()
                quiet[name] = posing
        contenders = {}
        main_times: dict[str, list[float]] = {}

        def editor_sample_fn(posing, values, key):
            it = iter(values)
            main_times[key] = []

            def sample():
                latency, main = posing.slide(next(it))
                main_times[key].append(main)
                return latency
            return sample

        for name, posing in posings.items():
            values, matrices = plans[name]
            it_bare = iter(matrices)
            editor_sample = editor_sample_fn(posing, values, f"editor {name}")
            if name in quiet:
                contenders[f"editor {name} autosave off"] = editor_sample_fn(
                    quiet[name], values, f"editor {name} autosave off")

            def bare_sample(worker=bares[name], it=it_bare):
                matrix = next(it)
                start = time.perf_counter()
                return worker.run(lambda scene: scene.move(matrix)) - start

            contenders[f"editor {name}"] = editor_sample
            contenders[f"bare {name}"] = bare_sample
        print("slider -> JPEG ...", flush=True)
        slider = interleave(contenders, rounds, seed=1, progress="slider")
        for key, times in main_times.items():
            slider[f"{key} main"] = np.array(times)
        for name in posings:
            score = check_editor(posings[name], stage_workers[name])
            if name in quiet:
                ours, theirs = (p.editor for p in (posings[name], quiet[name]))
                same = psnr(decode_jpeg(ours.image.value), decode_jpeg(theirs.image.value))
                if ours.session.pose != theirs.session.pose or same < 30:
                    abort(f"{name}: the editor without autosave ends in another state or image "
                          f"({same:.1f} dB) after the same changes")
            notes.append(f"editor JPEG = `compose` of the same state at {name}: PSNR {score:.1f} dB "
                         f"(the JPEG's loss).")
        res["slider"] = slider

        print("stages ...", flush=True)
        stage_c = {}
        for name, posing in posings.items():
            for stage, fn in stage_contenders(posing, stage_workers[name]).items():
                stage_c[(name, stage)] = fn

            def bare_in_thread(worker=bares[name], matrix=plans[name][1][0]):
                return worker.run(lambda s: -time.perf_counter() + s.move(matrix))

            stage_c[(name, "bare render() + screenshot() (in its thread)")] = bare_in_thread
        flat = interleave({f"{n}|{s}": fn for (n, s), fn in stage_c.items()}, rounds, seed=2)
        res["stages"] = {name: {} for name in posings}
        for key, t in flat.items():
            name, stage = key.split("|", 1)
            res["stages"][name][stage] = t

        print("drag ...", flush=True)
        res["drags"] = QUICK_DRAGS if quick else DRAGS
        draggers = {**{name: p for name, p in posings.items()},
                    **{f"{name}, autosave off (diagnostic)": p for name, p in quiet.items()}}
        res["drag"] = {name: [] for name in draggers}
        for k in range(res["drags"]):
            for name in np.random.default_rng(40 + k).permutation(list(draggers)):
                res["drag"][name].append(drag(draggers[name], np.random.default_rng(50 + k)))

        # ------------------------------------------------------------- scrub
        print("scrub ...", flush=True)
        scrub_clips = {f"{name} MPEG-4": path for name, path in clips.items()}
        if H264_CLIP.is_file():
            scrub_clips["1280x720 H.264 (long GOP)"] = H264_CLIP
        scrub_c, res["scrub"] = {}, {}
        for clip, path in scrub_clips.items():
            cold = VideoSource(path, cache_mb=0)
            cached = VideoSource(path)
            closers += [cold.close, cached.close]
            n = len(cold)
            per_frame = cached.size[0] * cached.size[1] * 3
            keep = rng.permutation(n)[:max(1, min(24, cached.cache_info().max_nbytes // per_frame - 2))]
            for i in keep:
                cached.frame(int(i))
            if np.any([not np.array_equal(cold.frame(int(i)), cached.frame(int(i))) for i in keep[:3]]):
                abort(f"{clip}: frame() differs with and without the cache")
            idx = ColdIndices(n, np.random.default_rng(5))
            scrub_c[(clip, "`frame(i)`, cold")] = lambda s=cold, idx=idx: timed(lambda: s.frame(idx()))
            pick = np.random.default_rng(6)
            scrub_c[(clip, "`frame(i)`, cached")] = lambda s=cached, k=keep, p=pick: timed(
                lambda: s.frame(int(p.choice(k))))
            if HAS_PROXY:
                proxied = VideoSource(path, cache_mb=0, proxy=True)
                closers.append(proxied.close)
                if not proxied.wait_proxy(600):
                    raise RuntimeError(f"{clip}: proxy build failed: {proxied.proxy_info().error!r}")
                info = proxied.proxy_info()
                worst = min(psnr(proxied.preview(int(i)), cold.frame(int(i))) for i in keep[:6])
                if worst < 30:
                    abort(f"{clip}: preview vs frame PSNR {worst:.1f} dB")
                notes.append(f"{clip}: proxy built in {info.seconds:.1f} s, {info.nbytes / 2**20:.0f} MiB "
                             f"for {n} frames; preview vs frame at least {worst:.1f} dB PSNR.")
                idx2 = ColdIndices(n, np.random.default_rng(7))
                scrub_c[(clip, "`preview(i)`, cold (proxy built)")] = lambda s=proxied, idx=idx2: timed(
                    lambda: s.preview(idx()))
                pick2 = np.random.default_rng(8)
                scrub_c[(clip, "`preview(i)`, cached")] = lambda s=cached, k=keep, p=pick2: timed(
                    lambda: s.preview(int(p.choice(k))))
        flat = interleave({f"{c}|{a}": fn for (c, a), fn in scrub_c.items()}, rounds, seed=3, progress="scrub")
        for key, t in flat.items():
            clip, access = key.split("|", 1)
            res["scrub"].setdefault(clip, {})[access] = t

        # ------------------------------------------------------------- scrub in the editor
        res["editor_scrub"] = {}
        if H264_CLIP.is_file():
            print("scrub in the editor ...", flush=True)
            ec = {}
            for k, view in enumerate(("mesh", "skeleton")):
                posing = Posing(H264_CLIP, tmp / f"scrub-{view}.humocap.json", rng)
                closers.append(posing.close)
                closers.append(posing.editor.video.close)
                ed = posing.editor
                if view != ed.view_picker.value:
                    ed.view_picker.value = view
                    ed.wait()
                if HAS_PROXY:
                    info = ed.video.proxy_info()
                    proxied = f"its proxy built ({info.done}/{info.total} frames)"
                else:
                    proxied = "no proxy"
                name = f"`PoseEditor(path)`, {view} view, {proxied}"
                fresh = ColdIndices(len(ed.video), np.random.default_rng(20 + k))
                seen: list[int] = []

                def fresh_sample(p=posing, fresh=fresh, seen=seen):
                    i = fresh()
                    while i == p.editor.frame_slider.value:
                        i = fresh()
                    seen.append(i)
                    return p.scrub(i)

                def cached_sample(p=posing, seen=seen, pick=np.random.default_rng(30 + k)):  # noqa: B008
                    recent = [i for i in seen[-12:] if i != p.editor.frame_slider.value]
                    return p.scrub(int(pick.choice(recent)))

                ec[f"{name}: fresh"] = fresh_sample
                ec[f"{name}: revisited (exact frame in the cache)"] = cached_sample
            mains: dict[str, list[float]] = {name: [] for name in ec}

            def keep_main(name, fn):
                def sample():
                    latency, main = fn()
                    mains[name].append(main)
                    return latency
                return sample

            names = list(ec)
            # fresh ones first, so that "revisited" has frames to revisit
            interleave({nm: keep_main(nm, ec[nm]) for nm in names if nm.endswith("fresh")}, 2, seed=4)
            rest = interleave({nm: keep_main(nm, ec[nm]) for nm in names}, rounds, seed=5, progress="editor scrub")
            for nm in names:
                res["editor_scrub"][nm] = (rest[nm], np.array(mains[nm][-rounds:]))

        # ------------------------------------------------------------- export
        print("export ...", flush=True)
        export_clip = make_clip(tmp / "export-640x480.mp4",
                                QUICK_EXPORT_FRAMES if quick else EXPORT_FRAMES, SIZES[0])
        full = Posing(export_clip, tmp / "export.humocap.json", np.random.default_rng(5))
        closers.append(full.editor.close)
        full.editor.wait()
        keys_copy = tmp / "export-cached.humocap.json"
        shutil.copy(full.editor.keys_path, keys_copy)
        cached_video = VideoSource(export_clip, cache_mb=8192)
        closers.append(cached_video.close)
        for i in range(len(cached_video)):
            cached_video.frame(i)
        warm = PoseEditor(cached_video, keys_copy, jpeg_quality=JPEG_QUALITY)
        closers.append(warm.close)
        wait_proxy(warm.video)
        motion = warm.session.motion()
        camera, alpha = warm.camera, float(warm.opacity.value)
        n = len(cached_video)
        res["export_frames"] = n
        render_worker = RenderWorker(lambda: HumanoidScene(warm.skeleton, camera), name="export render")
        closers.append(render_worker.close)
        decoder = VideoSource(export_clip, cache_mb=0)
        closers.append(decoder.close)
        rendered: dict[str, list[np.ndarray]] = {}

        def render_all(view):
            out = [render_worker.run(lambda s, f=f: warm.compose(s, f, motion.pose(f), view, alpha, camera))
                   for f in range(n)]
            rendered.setdefault(view, out)

        def export(view, codec=None):
            path = tmp / f"export-{view}-{codec}.mp4"
            full.editor.export_video(path, view=view, progress=False, codec=codec)
            return path

        for view in ("mesh", "skeleton"):  # outside timing: check it holds every frame
            with VideoSource(export(view), cache_mb=0) as out:
                if len(out) != n or out.size != full.editor.video.size:
                    abort(f"export {view}: {len(out)} frames of {out.size}, expected {n} of "
                          f"{full.editor.video.size}")
            render_all(view)
        rendered["skeleton_bgr"] = [np.ascontiguousarray(f[..., ::-1]) for f in rendered["skeleton"]]
        export_c = {
            "`export_video(view='mesh')`": lambda: timed(lambda: export("mesh")),
            "`export_video(view='skeleton')`": lambda: timed(lambda: export("skeleton")),
            "`export_video(view='skeleton', codec='h264')` (plays in browsers; no target)":
                lambda: timed(lambda: export("skeleton", "h264")),
            "… decode alone (`frames()`, sequential, read ahead)": lambda: timed(
                lambda: deque(decoder.frames(), maxlen=0)),
            "… render alone, mesh (`compose` on cached frames)": lambda: timed(lambda: render_all("mesh")),
            "… render alone, skeleton (`compose` on cached frames)": lambda: timed(lambda: render_all("skeleton")),
            "… MPEG-4 encode alone, mesh frames (`write_video`)": lambda: timed(
                lambda: write_video(tmp / "encode-mesh.mp4", rendered["mesh"], FPS)),
            "… MPEG-4 encode alone, skeleton frames (`write_video(bgr=True)`)": lambda: timed(
                lambda: write_video(tmp / "encode-skeleton.mp4", rendered["skeleton_bgr"], FPS, bgr=True)),
            "… OpenCV's mp4v writer alone, skeleton frames (`cv2.VideoWriter`, one thread)": lambda: timed(
                lambda: opencv_mp4v(tmp / "opencv-skeleton.mp4", rendered["skeleton_bgr"], FPS)),
        }
        res["export_rounds"] = QUICK_EXPORT_ROUNDS if quick else EXPORT_ROUNDS
        res["export"] = interleave(export_c, res["export_rounds"], seed=6, progress="export")
        rendered.clear()
    finally:
        for close in reversed(closers):
            try:
                close()
            except Exception as exc:  # noqa: BLE001 - report and go on closing
                print(f"warning: closing failed: {exc!r}", file=sys.stderr)

    # ------------------------------------------------------------- memory
    print("memory (child processes) ...", flush=True)
    scrubs = min(SESSION_SCRUBS, session_frames // 4) if quick else SESSION_SCRUBS
    res["memory"] = {"`PoseEditor(path)`, scrubbing at once": measure_memory(session_clip, False, scrubs)}
    if HAS_PROXY:
        res["memory"]["`PoseEditor(path)`, scrubbing once its proxy is built"] = measure_memory(
            session_clip, True, scrubs)
    notes.append(f"memory sessions: {scrubs} random frames rendered (mesh view), then {SESSION_SLIDES} "
                 "slider changes, each waited for; then the end of the proxy build.")
    res["load_after"] = " ".join(f"{x:.1f}" for x in os.getloadavg())
    return res


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true",
                        help=f"{QUICK_ROUNDS} rounds, {QUICK_CLIP_FRAMES}-frame clips, a "
                             f"{QUICK_SESSION_FRAMES}-frame memory clip")
    parser.add_argument("--write", action="store_true", help=f"write the results to {RESULTS.name}")
    parser.add_argument("--rounds", type=int, help="interleaved rounds (overrides --quick)")
    parser.add_argument("--memory-child", metavar="PATH", help=argparse.SUPPRESS)
    parser.add_argument("--wait-proxy", action="store_true", help=argparse.SUPPRESS)
    parser.add_argument("--scrubs", type=int, default=SESSION_SCRUBS, help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.memory_child:
        memory_child(args.memory_child, args.wait_proxy, args.scrubs)
        return 0
    if args.rounds is not None and args.rounds < 1:
        parser.error("--rounds: expected at least 1")

    with tempfile.TemporaryDirectory(prefix="humocap-bench-posing-") as tmp:
        res = run(args, Path(tmp))
    body, failed = report(res)
    stamp = datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%d %H:%M UTC")
    command = " ".join(["python benchmarks/bench_posing.py"] + (argv if argv is not None else sys.argv[1:]))
    body = [f"Run {stamp}{' (quick: a smoke run, not a measurement)' if args.quick or res['rounds'] < 30 else ''}"
            f": `{command}`.", "", f"Machine: {machine_info()}.", ""] + body
    publish(SECTION, body, failed, args.write)
    return 0


if __name__ == "__main__":
    sys.exit(main())
