"""Real-time replay: the interpolated motion drawn over the video, played by the browser.

One job: play a motion at the clip's own frame rate.  Rendering every frame in the kernel and
sending it as a JPEG reaches 4-6 images a second; instead the overlay is encoded once, in the
background, as an H.264 preview (:func:`build_preview`, through
:func:`humocap.overlay.export_overlay`), and the browser's ``<video>`` plays it
(:class:`ReplayPlayer`), dropping frames where it must to keep the clock.  The preview is
rebuilt only when what it shows changes (:func:`preview_key`).

Conventions: frame ``n`` of the preview is frame ``n`` of the video (presentation time
``n / fps``, the video's own rate); the player reports the frame it stopped on from the
presented frame's media time, ``round(mediaTime · fps)``.
"""

from __future__ import annotations

import hashlib
import os
import tempfile
from collections.abc import Callable
from pathlib import Path

try:
    import anywidget
    import traitlets
except ImportError as exc:  # pragma: no cover - depends on the environment
    raise ImportError("humocap.widgets needs anywidget: pip install 'humocap[notebook]'") from exc

from ..camera import Camera
from ..errors import HumocapError

__all__ = ["ReplayPlayer", "build_preview", "even_camera", "preview_key"]

_REPLAY_ESM = r"""
function render({ model, el }) {
  const video = document.createElement("video");
  video.className = "humocap-replay";
  video.muted = true;
  video.playsInline = true;
  video.controls = true;
  video.preload = "auto";
  video.style.maxWidth = "100%";
  el.appendChild(video);
  let url = null;
  let presented = 0, first = null, last = null, mediaFrame = null, started = null;

  function fps() { return model.get("fps") || 25; }
  function load() {
    const data = model.get("src");
    if (url) { URL.revokeObjectURL(url); url = null; }
    if (!data || data.byteLength === 0) { video.removeAttribute("src"); video.load(); return; }
    const bytes = new Uint8Array(data.buffer, data.byteOffset, data.byteLength);
    url = URL.createObjectURL(new Blob([bytes], { type: "video/mp4" }));
    video.src = url;
    video.currentTime = (model.get("frame") + 0.5) / fps();     // the middle of the frame: no rounding down
  }
  function frameCallback(now, meta) {
    const f = Math.round(meta.mediaTime * fps());
    if (f !== mediaFrame) { presented += 1; mediaFrame = f; }  // distinct images shown
    if (first === null) first = now;
    last = now;
    video.requestVideoFrameCallback(frameCallback);
  }
  if (video.requestVideoFrameCallback) video.requestVideoFrameCallback(frameCallback);

  video.addEventListener("play", () => {
    presented = 0; first = null; last = null; started = performance.now();
    el.dataset.playing = "1";
    if (!model.get("playing")) { model.set("playing", true); model.save_changes(); }
  });
  video.addEventListener("pause", () => {
    const wall = (first !== null && last > first) ? (last - first) / 1000 : 0;
    const rate = wall > 0 ? (presented - 1) / wall : 0;
    el.dataset.playing = "0";
    el.dataset.presented = String(presented);
    el.dataset.rate = rate.toFixed(2);
    el.dataset.fps = String(fps());
    const f = mediaFrame !== null ? mediaFrame : Math.floor(video.currentTime * fps());
    model.set("frame", Math.max(0, Math.min(f, model.get("n_frames") - 1)));
    model.set("measured_rate", rate);
    model.set("playing", false);
    model.save_changes();
  });
  model.on("change:src", load);
  model.on("change:playing", () => {
    if (model.get("playing") && video.paused) video.play().catch(() => {});
    if (!model.get("playing") && !video.paused) video.pause();
  });
  model.on("change:frame", () => {
    if (video.paused && url) video.currentTime = (model.get("frame") + 0.5) / fps();
  });
  load();
  return () => { if (url) URL.revokeObjectURL(url); };
}
export default { render };
"""


class ReplayPlayer(anywidget.AnyWidget):
    """The browser's ``<video>`` on a preview (``src``: the bytes of an H.264 ``.mp4``).

    Traits (synced with the page): ``src`` bytes, ``fps`` (the video's rate), ``n_frames``,
    ``frame`` (where it starts; set by the page to the frame it stopped on), ``playing``
    (set it to play or pause; the page sets it when the user does), ``measured_rate`` (the
    distinct images a second the page presented during the last play, from
    ``requestVideoFrameCallback``: the replay's real rate).
    """

    _esm = _REPLAY_ESM
    src = traitlets.Bytes(b"").tag(sync=True)
    fps = traitlets.Float(25.0).tag(sync=True)
    n_frames = traitlets.Int(1).tag(sync=True)
    frame = traitlets.Int(0).tag(sync=True)
    playing = traitlets.Bool(False).tag(sync=True)
    measured_rate = traitlets.Float(0.0).tag(sync=True)


def even_camera(camera: Camera) -> Camera:
    """``camera`` scaled to the nearest even width and height (at most 1 px smaller each way),
    as H.264's 4:2:0 frames need; the same camera if its size is even already."""
    w, h = camera.size
    if w % 2 == 0 and h % 2 == 0:
        return camera
    if w < 2 or h < 2:
        raise HumocapError(f"camera: a preview needs at least 2x2 pixels, got {w}x{h}")
    return camera.scaled(w - w % 2, h - h % 2)


def preview_key(*parts: object) -> str:
    """A digest of what a preview shows (key-set version, method, view, opacity, camera...):
    equal digests, the same preview."""
    return hashlib.sha256(repr(parts).encode()).hexdigest()[:16]


def build_preview(export: Callable[[Path], object]) -> bytes:
    """The bytes of a preview: ``export(path)`` writes it to ``path`` (an ``.mp4`` in a
    private temporary folder, removed afterwards), e.g.
    ``lambda p: export_overlay(video, motion, even_camera(cam), p, codec="h264")``."""
    with tempfile.TemporaryDirectory(prefix="humocap-replay-") as tmp:
        path = Path(tmp) / "preview.mp4"
        export(path)
        if not path.is_file() or os.path.getsize(path) == 0:
            raise HumocapError("build_preview: the export wrote no preview")
        return path.read_bytes()
