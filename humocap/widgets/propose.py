"""The editor's detector panel (a mixin of :class:`~humocap.widgets.PoseEditor`): proposals and the check.

One job: the buttons of issue 11 in the editor, all driving :mod:`humocap.detect`:

* **Propose** poses the current frame from the tracker's detection of it, the one the check
  measures against: from the stored detections beside the key file
  (:func:`humocap.detect.detections_path`) when they cover the frame, else the tracker
  runs first (over a short clip whole, else the keys' span stretched to the frame, or the
  second before it without keys; kept in the file), then :func:`~humocap.detect.key_from_detections` (the world
  landmarks give the first pose and rank the depth branches).  Not a fresh single-image
  detection: against MediaPipe's own output on the street clip (itself a tracker) a fresh
  detection finds nobody in 14 of 205 frames and another person in 32, and on the same
  person lies a median 8.1 px off where the tracker lies 3.6 px (bench_detect.py).  At
  frame 90, where the wrist moves 70 px in one frame, the fresh one is the nearer (the
  tracker's region, carried from frame 89, leaves the wrist 45 px low, the fresh 21 px);
  either way a proposal from another detection than the check's would be flagged by it;
* **Propose all keys** tracks the person from the first key to the last
  (:func:`~humocap.detect.cached_detections`: the file is written, and reused), with a
  progress bar and **Cancel**, then re-poses every key from its frame's landmarks;
* **Check in-betweens** (:func:`~humocap.detect.check_against_video`) lists its flags;
  picking one goes to its frame, and **Add key here** keys the current frame from the
  stored landmarks.

Each pose is applied with :meth:`PoseSession.apply_pose <humocap.session.PoseSession.apply_pose>`:
one undo step per key, autosaved, the landmarks its pinned targets (the handles stay
editable: a drag refits against the others).  The detector's confidence (the landmarks'
visibility, 0–1) is kept per frame and point in :attr:`EditorProposals.confidence` for the
handles to show.  The work runs on one background thread at a time, as the key-frame search
does (:mod:`humocap.widgets.suggest`: a daemon thread, a progress bar, what went wrong in the
status line, ``wait=True`` for scripts); missing models say the install command, not a
traceback.  Frames are 0-based; pixels are the video's full size.
"""

from __future__ import annotations

import threading
from collections.abc import Callable

import ipywidgets as W
import numpy as np

from ..errors import FileFormatError, HumocapError

__all__ = ["EditorProposals", "MIN_VISIBILITY", "SHORT_CLIP_FRAMES"]

#: A landmark at least this visible becomes a target (the detector's own threshold).
MIN_VISIBILITY = 0.5

#: A clip of at most this many frames is tracked whole on the first Propose (a few seconds),
#: so that the proposals of its other keys, and the check, reuse the file.
SHORT_CLIP_FRAMES = 150


class _Cancelled(Exception):
    """Raised in a background detector job to end it (Cancel, or the editor closing)."""


def _detect():
    """humocap.detect, or a HumocapError saying how to install it (the extra is optional)."""
    try:
        from .. import detect
    except ImportError as exc:
        raise HumocapError(f"the detector needs the detect extra: pip install 'humocap[detect]' ({exc})") from None
    return detect


class EditorProposals:
    """Mixed into :class:`~humocap.widgets.PoseEditor` (which provides the video, the
    session, ``camera``, ``_closed``, ``_closing``, ``go_to``, ``_after_keys_changed``,
    ``_update_status`` and ``notice``).

    Attributes
    ----------
    confidence : dict[int, dict[str, float]]
        frame → point → the detector's visibility of that point's landmark, for the frames
        posed from the detector.
    check : humocap.detect.Check or None
        The last check of the in-betweens.
    detect_error : BaseException or None
        What the last detector job raised (also in the status line).
    detect_models : str, os.PathLike or None
        The folder of the model files (default :func:`humocap.detect.models_dir`).
    """

    def _build_proposals(self, button) -> W.Widget:
        """The panel (``button`` makes the editor's buttons)."""
        self.confidence: dict[int, dict[str, float]] = {}
        self.check = None
        self.detect_error: BaseException | None = None
        self.detect_models = None
        self._detect_thread: threading.Thread | None = None
        self._detect_cancel = threading.Event()
        self.detect_progress = W.IntProgress(value=0, min=0, max=1, description="detector",
                                             style={"description_width": "initial"},
                                             layout=W.Layout(display="none"))
        self.flag_list = W.Select(options=[], value=None, rows=4, description="check",
                                  layout=W.Layout(width="100%", display="none"))
        self.flag_list.observe(lambda ch: self._on_flag(ch["new"]), "value")
        propose = button("propose", "Propose", "magic", "pose this frame from the detector (its landmarks "
                         "become the key's targets; drag a handle to correct it; undo goes back)",
                         self.propose)
        every = button("propose_all", "Propose all keys", "magic", "track the person from the first key to "
                       "the last (kept beside the key file) and re-pose every key from it, one undo step each",
                       self.propose_all_keys)
        cancel = button("cancel_detect", "Cancel", "stop", "stop the detector", self.cancel_detection)
        cancel.layout.display = "none"
        check = button("check", "Check in-betweens", "crosshairs", "where the in-betweens leave the person: "
                       "the frames that want a key, listed below", self.check_in_betweens)
        add = button("add_key_here", "Add key here", "plus", "key this frame from the stored landmarks",
                     self.add_key_here)
        return W.VBox([W.HBox([propose, every, cancel], layout=W.Layout(flex_flow="row wrap")),
                       self.detect_progress, W.HBox([check, add]), self.flag_list])

    # ------------------------------------------------------------------ the buttons
    def propose(self, wait: bool = False) -> None:
        """Pose the current frame from the detector (see the module documentation)."""
        frame = self.session.frame
        self._start_detection("proposing", lambda: self._propose_frame(frame, run_detector=True), wait)

    def add_key_here(self, wait: bool = False) -> None:
        """Key the current frame from the stored landmarks (the check's "add a key here")."""
        frame = self.session.frame
        self._start_detection("keying", lambda: self._propose_frame(frame, run_detector=False), wait)

    def propose_all_keys(self, wait: bool = False) -> None:
        """Track the person over the keys' span, then re-pose every key from its landmarks."""
        if not len(self.keys):
            raise HumocapError("propose all keys: no keys yet; set a key (or Propose one frame) first")
        self._start_detection("proposing every key", self._propose_all, wait)

    def check_in_betweens(self, wait: bool = False) -> None:
        """Run the check of the in-betweens and list its flags under the panel."""
        if not len(self.keys):
            raise HumocapError("check: no keys yet; set some first")
        self._start_detection("checking", self._check, wait)

    def cancel_detection(self) -> None:
        """Stop the running detector job at its next frame (what was applied stays)."""
        self._detect_cancel.set()

    @property
    def detecting(self) -> bool:
        return self._detect_thread is not None and self._detect_thread.is_alive()

    # ------------------------------------------------------------------ the thread
    def _start_detection(self, what: str, job: Callable[[], str], wait: bool) -> None:
        if self._closed:
            return
        if self.detecting:
            raise HumocapError("the detector is busy; wait for it or press Cancel")
        self._detect_cancel.clear()
        self.detect_error = None
        self.notice = f"{what}…"
        for name in ("propose", "propose_all", "check", "add_key_here"):
            self.buttons[name].disabled = True
        self.buttons["cancel_detect"].layout.display = ""

        def run() -> None:
            try:
                note = job()
            except _Cancelled:
                note = f"{what}: cancelled"
            except HumocapError as exc:       # ModelError too: its message has the install command
                self.detect_error = exc
                note = str(exc)
            except BaseException as exc:  # noqa: BLE001 - shown in the status line; raised by wait=True
                self.detect_error = exc
                note = f"{what} failed: {exc!r}"
            self.detect_progress.layout.display = "none"
            self.buttons["cancel_detect"].layout.display = "none"
            for name in ("propose", "propose_all", "check", "add_key_here"):
                self.buttons[name].disabled = False
            if not self._closing.is_set():
                self.notice = note
                self._after_keys_changed()

        self._detect_thread = threading.Thread(target=run, name="humocap-detect", daemon=True)
        self._detect_thread.start()
        if wait:
            self._detect_thread.join()
            if self.detect_error is not None:
                raise self.detect_error

    def _progress(self, label: str) -> Callable[[int, int], bool]:
        bar = self.detect_progress
        bar.description, bar.value, bar.bar_style, bar.layout.display = label, 0, "", ""

        def progress(done: int, total: int) -> bool:
            bar.max, bar.value = max(total, 1), done
            return not (self._detect_cancel.is_set() or self._closing.is_set())
        return progress

    def _stopping(self) -> None:
        if self._detect_cancel.is_set() or self._closing.is_set():
            raise _Cancelled

    # ------------------------------------------------------------------ the detections
    def _detections_file(self):
        return _detect().detections_path(self.keys_path)

    def _stored(self, frame: int | None = None):
        """The detections file's contents when they are of this video (and cover ``frame``), else None."""
        detect = _detect()
        path = self._detections_file()
        if not path.exists():
            return None
        try:
            found = detect.load_detections(path, fingerprint=self.video.fingerprint)
        except (FileFormatError, HumocapError):
            return None                             # another video or version: the detector reruns
        if frame is not None:
            row = found.index(frame)
            if row is None or not np.isfinite(found.landmarks[row]).all():
                return None
        return found

    def _tracked(self, frames: list[int]):
        """The detections of ``frames``, from the file or tracked now (and saved), with progress."""
        detect = _detect()
        notes = []
        try:
            return detect.cached_detections(self.video, self._detections_file(), frames, fps=float(self.keys.fps),
                                            progress=self._progress("detecting"), say=notes.append,
                                            models=self.detect_models)
        except detect.DetectionsCancelled as exc:
            raise _Cancelled from exc

    def _span(self) -> list[int]:
        frames = [f for f in self.keys.frames if f < len(self.video)]
        if not frames:
            raise HumocapError("no keys inside the video to propose from")
        return list(range(frames[0], frames[-1] + 1))

    def _marks(self, landmarks: np.ndarray, visibility: np.ndarray) -> tuple[dict, dict]:
        """(targets, confidence) of one frame's landmarks: point → (u, v) for the visible ones
        inside the image, point → visibility for every mapped one."""
        from ..detect.check import CHECKED_POINTS
        w, h = self.camera.size
        targets, confidence = {}, {}
        for i, point in CHECKED_POINTS:
            u, v = (float(x) for x in landmarks[i])
            vis = float(visibility[i])
            confidence[point] = vis
            if vis >= MIN_VISIBILITY and np.isfinite([u, v]).all() and -0.5 <= u <= w - 0.5 and -0.5 <= v <= h - 0.5:
                targets[point] = (u, v)
        return targets, confidence

    # ------------------------------------------------------------------ the jobs
    def _propose_span(self, frame: int) -> list[int]:
        """The frames to track for a proposal at ``frame``: a short clip whole
        (:data:`SHORT_CLIP_FRAMES`); else the keys' span stretched to it (what the check
        tracks, so the two see the same detection), or without keys the second before it
        (the tracker's region and smoothing settle on the person)."""
        if len(self.video) <= SHORT_CLIP_FRAMES:
            return list(range(len(self.video)))
        keys = [f for f in self.keys.frames if f < len(self.video)]
        if keys:
            return list(range(min(keys[0], frame), max(keys[-1], frame) + 1))
        warm_up = max(int(round(float(self.keys.fps))), 1)
        return list(range(max(frame - warm_up, 0), frame + 1))

    def _propose_frame(self, frame: int, *, run_detector: bool) -> str:
        detect = _detect()
        s = self.session
        stored = self._stored(frame)
        how = "from the stored detections"
        if stored is None and run_detector:
            stored = self._tracked(self._propose_span(frame))
            how = "tracked now, kept beside the key file"
        if stored is None or stored.index(frame) is None or not stored.found[stored.index(frame)]:
            if run_detector:
                raise HumocapError(f"frame {frame}: no person found there by the tracker; pose this key by hand")
            raise HumocapError(f"frame {frame}: no stored detection here; run Check in-betweens or "
                               "Propose all keys first (or Propose, which runs the detector on this frame)")
        fit = detect.key_from_detections(self.keys, stored, frame, method=s.method, init=s.pose,
                                         min_visibility=MIN_VISIBILITY)
        row = stored.index(frame)
        targets, confidence = self._marks(stored.landmarks[row], stored.visibility[row])
        self._apply(frame, fit.pose, targets, confidence)
        return (f"frame {frame}: proposed ({how}), {len(targets)} landmarks as targets, RMS {fit.rms_px:.1f} px; "
                "drag a handle to correct it, undo to go back")

    def _apply(self, frame: int, pose, targets: dict, confidence: dict) -> None:
        self.session.apply_pose(pose, label="propose", targets=targets, frame=frame)
        self.confidence[frame] = confidence

    def _propose_all(self) -> str:
        detect = _detect()
        stored = self._tracked(self._span())
        keys = [f for f in self.keys.frames if stored.index(f) is not None]
        bar = self._progress("posing keys")
        back, done, skipped = self.session.frame, [], []
        for n, frame in enumerate(keys, start=1):
            self._stopping()
            try:
                fit = detect.key_from_detections(self.keys, stored, frame, method=self.session.method,
                                                 init=self.keys[frame], min_visibility=MIN_VISIBILITY)
            except HumocapError:                    # nobody there, or too little of them visible
                skipped.append(frame)
                continue
            row = stored.index(frame)
            targets, confidence = self._marks(stored.landmarks[row], stored.visibility[row])
            self.session.go_to(frame)
            self._apply(frame, fit.pose, targets, confidence)
            done.append(frame)
            bar(n, len(keys))
        self.session.go_to(back)
        note = f"proposed {len(done)} keys from the detector (one undo step each)"
        if skipped:
            note += f"; no usable detection at {', '.join(map(str, skipped))}"
        return note

    def _check(self) -> str:
        detect = _detect()
        stored = self._tracked(self._span())
        self._stopping()
        self.check = detect.check_against_video(self.keys, detections=stored, method=self.session.method,
                                                camera=self.camera)
        self._show_flags()
        flags = self.check.flags
        return (f"check: {len(flags)} frame{'' if len(flags) == 1 else 's'} to look at (see “check”); "
                f"median in-between error {self.check.median_error():.1f} px")

    # ------------------------------------------------------------------ the go-to list
    def _show_flags(self) -> None:
        flags = self.check.flags if self.check is not None else []
        self._refilling_flags = True
        try:
            self.flag_list.options = [(f.message, n) for n, f in enumerate(flags)]
            self.flag_list.value = None
        finally:
            self._refilling_flags = False
        self.flag_list.layout.display = "" if flags else "none"

    def _on_flag(self, value: int | None) -> None:
        if self._closed or value is None or getattr(self, "_refilling_flags", False) or self.check is None:
            return
        self.go_to(self.check.flags[value].frame)

    # ------------------------------------------------------------------ the handles
    def confidence_here(self) -> dict[str, float]:
        """The detector's confidence of the current frame's points ({} if not proposed)."""
        return dict(self.confidence.get(self.session.frame, {})) if self.session.is_key else {}

    def _stop_detection(self) -> None:
        """On close: stop the detector job and wait a little for it."""
        self._detect_cancel.set()
        if self._detect_thread is not None:
            self._detect_thread.join(5.0)
