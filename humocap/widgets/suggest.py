"""The editor's key-frame suggestions and its "go to" list (a mixin of :class:`~humocap.widgets.PoseEditor`).

One job: find candidate key frames in the video in the background
(:func:`humocap.flow.find_video_keys`), keep them with the editor's state in the key file,
and list them -- with the key-frame warnings -- under "go to", where picking one moves the
editor there.  Frames are 0-based video indices.
"""

from __future__ import annotations

import contextlib
import threading
import warnings

import numpy as np

from ..errors import HumocapError

__all__ = ["KeySuggestions"]


class _Stopped(Exception):
    """Raised in a background key-frame search to end it (the editor is closing)."""


class KeySuggestions:
    """Mixed into :class:`~humocap.widgets.PoseEditor` (which provides the video, the
    session, the widgets and ``_closed``, ``_closing``, ``_local``, ``_jump_lock``)."""

    def _on_jump(self, value: tuple[int, int] | None) -> None:
        if self._closed or getattr(self._local, "refilling", False) or value is None:
            return
        self.go_to(value[1])
        with self._changing_jump():                     # clear it, so the entry can be picked again
            self.jump.value = None

    @contextlib.contextmanager
    def _changing_jump(self):
        """Change the "go to" list without that counting as a pick (per thread; status
        updates come from several threads)."""
        with self._jump_lock:
            self._local.refilling = True
            try:
                yield
            finally:
                self._local.refilling = False

    def find_video_keys(self, wait: bool = False, **thresholds) -> None:
        """Find candidate key frames in the video (:func:`humocap.flow.find_video_keys`)
        in a background thread, and list them under "go to" (:attr:`video_keys`).

        Where the person starts or stops moving and where the camera starts or stops
        moving, the method's key-frame rules.  Once there are keys, the person's motion
        is measured around the posed model only (:meth:`subject_boxes`), so that other
        people in the picture do not count.  `thresholds` go to
        :func:`humocap.flow.suggest_video_keys` (checked here, at once).  ``wait=True``
        returns when done and raises what went wrong; otherwise the status line says.
        """
        import inspect

        from ..flow import find_video_keys, suggest_video_keys
        if self._finder is not None and self._finder.is_alive():
            raise HumocapError("already looking for key frames in the video")
        try:
            inspect.signature(suggest_video_keys).bind(None, **thresholds)
        except TypeError as exc:
            raise HumocapError(f"find_video_keys: {exc}") from None
        subject = self.subject_boxes() if len(self.keys) else None
        bar = self.find_progress
        bar.value, bar.bar_style, bar.layout.display = 0, "", None
        self.buttons["find_keys"].disabled = True
        self._finder_error = None

        def progress(done: int, total: int) -> None:
            if self._closing.is_set():
                raise _Stopped
            bar.max, bar.value = max(total, 1), done

        def run() -> None:
            try:
                found, _ = find_video_keys(self.video, progress=progress, subject=subject,
                                           **thresholds)
            except _Stopped:
                return
            except BaseException as exc:  # noqa: BLE001 - shown in the status line; raised by wait=True
                self._finder_error = exc
                self._finder_note = f"finding key frames failed: {exc}"
            else:
                self.video_keys = found
                self._finder_note = f"{len(found)} suggested key frames: see “go to”"
                bar.layout.display = "none"
                self._remember_view()                   # saved with the session
            self.buttons["find_keys"].disabled = False
            self._update_status()

        self._finder = threading.Thread(target=run, name="humocap-find-keys", daemon=True)
        self._finder.start()
        if wait:
            self._finder.join()
            if self._finder_error is not None:
                raise self._finder_error

    def _restore_suggestions(self, saved: object) -> None:
        """The key-frame suggestions the session saved (:meth:`_remember_view`), if they
        are of this video; a damaged entry is reported, not fatal (they can be found again)."""
        if saved is None:
            return
        from ..flow import KeyCandidate
        where = f"{self.keys_path}: editor.suggested"
        if not (isinstance(saved, dict) and isinstance(saved.get("candidates"), list)):
            self.notice += f" {where}: expected {{'fingerprint': ..., 'candidates': [...]}}; ignored."
            return
        if saved.get("fingerprint") != self.video.fingerprint:
            return                                        # of another video
        found = []
        for i, entry in enumerate(saved["candidates"]):
            try:
                found.append(KeyCandidate.from_json(entry, len(self.video)))
            except ValueError as exc:
                self.notice += (f" {where}.candidates[{i}]: {exc}; the suggestions are ignored "
                                "(“Suggest key frames” finds them again).")
                return
        self.video_keys = found

    def subject_boxes(self, margin: float = 0.15) -> np.ndarray:
        """Where the posed model is on every frame: ``(n_frames, 4)`` boxes ``x0, y0, x1,
        y1`` in video pixels, around the interpolated motion's projected joints, grown by
        `margin` times the box's height on each side (joints are centres; limbs and
        clothes are wider).  Needs at least one key; between and beyond keys the box
        follows the interpolation, so it is only as good as the keys are spread.  A row
        is NaN where the model does not project to a box (behind the camera)."""
        motion = self.session.motion()
        uv = self.camera.project(motion.joint_positions())              # (F, J, 2)
        with warnings.catch_warnings():                 # a model wholly behind the camera
            warnings.simplefilter("ignore", RuntimeWarning)
            lo, hi = np.nanmin(uv, axis=1), np.nanmax(uv, axis=1)
        grow = margin * (hi[:, 1:] - lo[:, 1:])
        boxes = np.hstack([lo - grow, hi + grow])
        boxes[~np.all(hi > lo, axis=1)] = np.nan        # no joint, or a single one, in view
        return boxes

    def _update_jump(self, warnings: list) -> None:
        """The "go to" list: the keys' warnings, then the video's candidate key frames.
        Each entry's value is ``(position, frame)``."""
        with self._jump_lock:
            fps = self.video.fps
            entries = []
            for w in warnings:
                frame = w.suggested_frame if w.suggested_frame is not None else w.frame
                if 0 <= frame < len(self.video):
                    entries.append((frame, f"⚠ {frame:>5} · {w.kind.replace('_', ' ')}"
                                           + (f" · {w.joint}" if w.joint else "")))
            keys = set(self.keys.frames)
            for c in self.video_keys or []:
                done = " · keyed" if c.frame in keys else ""
                label = f"◆ {c.frame:>5} · {c.frame / fps:6.2f} s · {c.kind.replace('_', ' ')}{done}"
                entries.append((c.frame, label))
            options = [(label, (n, frame)) for n, (frame, label) in enumerate(entries)]
            if options != [tuple(o) for o in self.jump.options]:
                with self._changing_jump():             # new options move the selection: no jump
                    self.jump.options = options
                    self.jump.value = None
            self.jump.layout.display = None if entries else "none"
