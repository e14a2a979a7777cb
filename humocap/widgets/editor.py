"""PoseEditor: pose the humanoid over a video in JupyterLab.

Select a frame, drag the joints' handles on the frame to where the person's joints are
(the model follows through the 2D fit, :mod:`humocap.posing`), fine-tune with the
sliders, and the pose is recorded as the key of that frame (auto-key; or press "Set
key").  Set the camera and the subject's size in "Camera & subject"
(:mod:`humocap.widgets.stage`; with Place on, a click on the image moves the model there).
Replay the interpolated motion over the video in real time ("Replay" or Space: an H.264
preview played by the browser, :mod:`humocap.widgets.replay`; the "play" control beside it
still steps through frames in the kernel, a few images a second, as a fallback),
undo/redo, jump between keys.  Everything is saved to the key-frame file on every change
(atomically) and reopening the file restores the session where it was left.

The hot path (DESIGN §5): slider change → one joint's quaternion → forward kinematics →
move the segment actors → off-screen render → composite on the cached video frame →
JPEG → the frame canvas (:mod:`humocap.widgets.canvas`), which draws the handles where
the same pose projects.  A handle drag: the browser moves it at once, the kernel fits
the pose (one move at a time, the latest wins) and renders a draft (:data:`DRAFT_SCALE` of the
view's size, JPEG quality :data:`DRAFT_QUALITY`, stretched by the browser) until the release
renders in full.  All VTK work runs on one render thread
(:class:`humocap._worker.RenderWorker`): JupyterLab 4.6 with ipykernel 7 delivers widget
callbacks on other threads, and a render from a thread that does not own the GL context
silently returns the previous image.  Renders are coalesced: while one is in flight,
newer slider values replace older ones, so the view never lags behind a drag.

Slider values are the source of truth for the joint being edited; they are set from the
pose only when the frame, the keys (undo, delete, copy, a drag's release) or the joint change.  Angles are
in degrees on the sliders, in each joint's own intrinsic Euler order.

The browser's slider (noUiSlider in ipywidgets 8) snaps every value the kernel sets onto
its step grid, shifts it by float rounding, and sends the result back as if the user had
moved it.  So the editor sets sliders to grid values only and ignores a change that lands
within half a step of the value it set: a user's move is always at least a step away.
Without this, merely looking at an interpolated frame would record a key there.
"""

from __future__ import annotations

import os
import threading
import time
from collections.abc import Callable
from html import escape
from pathlib import Path

import numpy as np

from .._worker import RenderWorker
from ..camera import Camera
from ..errors import HumocapError
from ..interpolation import METHODS
from ..io.files import FileStamp
from ..io.keyframes import load_stamped
from ..motion import KeyframeSet
from ..overlay import draw_pose, encode_jpeg
from ..session import PoseSession
from ..skeleton import Skeleton, forward_kinematics
from ..video import VideoSource, resize
from . import owners
from .handles import Handles
from .layout import JOINT_GROUPS, EditorLayout
from .output import EditorOutput
from .propose import EditorProposals
from .replay import EditorReplay
from .stage import EditorStage, LiveScene
from .suggest import KeySuggestions

__all__ = ["PoseEditor", "JOINT_GROUPS"]

#: What an editor says when a newer one (a cell re-run) took its key file over.
REPLACED_NOTICE = owners.REPLACED_NOTICE

#: What a closed editor says over its frame.
CLOSED_NOTICE = "closed: run the cell again"
#: ... and one that a newer editor on the same key file replaced.

#: While a handle is dragged the frame is rendered at this fraction of the view's size and
#: encoded at DRAFT_QUALITY (the release renders it in full): at 1280×720, mesh view, render
#: and encode took 50–84 ms in full and 29–31 ms as a draft (medians of 6, two runs, 2 shared cores).
DRAFT_SCALE = 0.5
DRAFT_QUALITY = 70
#: Views narrower than this are rendered in full during a drag too (already cheap).
DRAFT_MIN_WIDTH = 400

# The open editor of each key file (by resolved path): a new editor on the file closes it.


class PoseEditor(EditorLayout, EditorStage, EditorReplay, KeySuggestions, EditorProposals, EditorOutput):
    """Pose the humanoid over a video; keys are autosaved to ``keys_path``.

    Parameters
    ----------
    video : str, os.PathLike or VideoSource
        The video (any file OpenCV reads, or a folder of numbered images).
    keys_path : str or os.PathLike
        The key-frame file (``*.humocap.json``).  An existing file is reopened, with
        its skeleton, camera and view state; otherwise a new session starts.
    skeleton : Skeleton, optional
        For a new session (default ``Skeleton.humanoid()``).
    camera : Camera, optional
        For a new session (default: :meth:`Camera.default` for the video's size).
    max_width : int
        The view is rendered at most this wide (the camera is scaled to match).
    auto_key : bool
        Every edit records the key of the current frame.

    Attributes
    ----------
    session : humocap.session.PoseSession
        The editing state (keys, frame, pose, undo/redo, autosave).
    sliders : dict[str, ipywidgets.FloatSlider]
        ``"l_elbow.x"`` … per joint and Euler axis (degrees), ``"HumanoidRoot.tx"`` …
        for the whole body's position (metres).
    buttons : dict[str, ipywidgets.Button]
        ``set_key``, ``delete_key``, ``copy_previous``, ``reset_joint`` (the joint last
        touched: slider, handle or the joint list), ``undo``, ``redo``, ``previous_key``,
        ``next_key``, ``find_keys``, ``flip`` (the limb picked beside it), ``clear_targets``,
        and the detector's (:mod:`humocap.widgets.propose`): ``propose``, ``propose_all``,
        ``cancel_detect``, ``check``, ``add_key_here``.
    group_boxes : dict[str, ipywidgets.Accordion]
        The slider groups by title, each opening on its own.
    jump : ipywidgets.Select
        Frames worth a look; picking one goes there: the key-frame warnings (a turn over
        180° between keys lists the frame for the extra key) and, after "Suggest key
        frames" (:meth:`find_video_keys`), the video's candidate key frames.
    video_keys : list of humocap.flow.KeyCandidate or None
        The candidates found in the video, once :meth:`find_video_keys` has run; kept in
        the key file (the editor's state) and listed again when it is reopened on the
        same video.
    image : humocap.widgets.canvas.FrameCanvas
        The composited view (JPEG, ``image.value``) with a handle per joint and site:
        drag one and the model follows through the fit (:meth:`PoseSession.drag
        <humocap.session.PoseSession.drag>`); on release that point's target is set on
        the key.  Right-click a handle to pin, unpin or clear its target; with the frame
        focused, keys step frames and keys, set keys, undo, redo and play (the ``?``
        under the frame lists them).
    closed : bool
        After :meth:`close` (or a newer editor on the same key file): greyed out, input
        ignored.
    """

    def __init__(self, video: str | os.PathLike | VideoSource, keys_path: str | os.PathLike,
                 skeleton: Skeleton | None = None, *, camera: Camera | None = None,
                 max_width: int = 1280, auto_key: bool = True, jpeg_quality: int = 85):
        self.keys_path = Path(keys_path)
        self._closed = False
        self._ready = False
        # an editor still open on this key file (a notebook cell run again) saves and closes
        # first: this one then reads what it saved, and the old one says it is closed
        self._take_over_key_file()
        # a small exact-frame cache: scrubbing is served by the proxy (memory budget)
        self.video = video if isinstance(video, VideoSource) else VideoSource(video, cache_mb=32,
                                                                               proxy_quality=80)
        # a fast intra-frame copy for scrubbing long-GOP video, built in the background
        self.video.start_proxy(on_progress=self._on_proxy_progress)
        self.notice = ""
        self._camera_memo = None
        keys, stamp = self._open_keys(skeleton, camera)
        state = keys.editor or {}
        # the stamp of the bytes read: a second editor that writes the file after this one
        # read it is detected before this one's next save (session.conflict)
        self.session = PoseSession(keys, self.keys_path, method=state.get("method", "slerp")
                                   if state.get("method") in METHODS else "slerp", auto_key=auto_key,
                                   stamp=stamp, camera=Camera.default(*self.video.size))
        self._jpeg_quality = int(jpeg_quality)
        w, h = self.video.size
        s = min(1.0, max_width / w)
        self._display_size = (max(1, round(w * s)), max(1, round(h * s)))
        self._syncing = False
        self._playing = False
        self._renders = 0
        self._status_version = -1
        self._status_residuals = None            # the handles' residuals the status line shows
        self._frame_memo = None
        self._render_error: BaseException | None = None
        self.video_keys = None
        self._finder: threading.Thread | None = None
        self._finder_note = ""
        self._finder_error: BaseException | None = None
        self._closing = threading.Event()
        self._local = threading.local()                  # per thread: refilling the "go to" list
        self._jump_lock = threading.RLock()
        self._view_lock = threading.Lock()
        self._restore_suggestions(state.get("suggested"))
        self._handles = Handles(self)
        self._build_widgets(state)
        self.session.on_saved(self._update_status)      # "autosaved HH:MM:SS" as soon as it is true
        cam = self.display_camera
        # rebuilt on its thread when the model's size changes (the stage's subject controls)
        self._worker = RenderWorker(lambda: LiveScene(self.skeleton, cam))
        start = state.get("frame", 0)
        self.go_to(start if isinstance(start, int) and 0 <= start < len(self.video) else 0)
        self._ready = True

    # ------------------------------------------------------------------ set-up
    def _take_over_key_file(self) -> None:
        owners.take_over(self.keys_path, self)

    @property
    def closed(self) -> bool:
        """Whether :meth:`close` ran (the editor then ignores input and says so)."""
        return self._closed

    def _open_keys(self, skeleton: Skeleton | None, camera: Camera | None) -> tuple[KeyframeSet, FileStamp | None]:
        ref = {"path": str(self.video.path), "fingerprint": self.video.fingerprint}
        if self.keys_path.exists():
            keys, stamp = load_stamped(self.keys_path)
            old = (keys.video or {}).get("fingerprint")
            if old and old != ref["fingerprint"]:
                self.notice = (f"This key file was made on another video ({(keys.video or {}).get('path')}, "
                               f"fingerprint {old}); this one is {ref['fingerprint']}. Keys may not line up.")
            n_video = len(self.video)
            if keys.n_frames < n_video:                  # a longer video: room for more keys
                keys.n_frames = n_video
            elif keys.n_frames > n_video:                # a shorter one: no key is dropped
                past = [f for f in keys.frames if f >= n_video]
                self.notice += (f" The file expects {keys.n_frames} frames, the video has {n_video}"
                                + (f": the keys at frames {', '.join(map(str, past))} lie past its end. They "
                                   "stay in the file; move or remove them (they are in the go-to list)."
                                   if past else "."))
            keys.video = ref
            return keys, stamp
        sk = skeleton or Skeleton.humanoid()
        cam = camera or Camera.default(*self.video.size)
        return KeyframeSet(sk, self.video.fps, len(self.video), video=ref, camera=cam.to_dict()), None

    @property
    def skeleton(self) -> Skeleton:
        return self.session.skeleton

    @property
    def keys(self) -> KeyframeSet:
        return self.session.keys

    @property
    def camera(self) -> Camera:
        """The posing camera at the video's full size."""
        return self._cameras()[0]

    @property
    def display_camera(self) -> Camera:
        """The posing camera at the view's size."""
        return self._cameras()[1]

    def _cameras(self) -> tuple[Camera, Camera]:
        # made again only when the key file's camera changes (not on every slider move)
        key = (repr(self.keys.camera), self._display_size)
        if self._camera_memo is None or self._camera_memo[0] != key:
            full = (Camera.from_dict(self.keys.camera) if self.keys.camera
                    else Camera.default(*self.video.size))
            self._camera_memo = (key, (full, full.scaled(*self._display_size)))
        return self._camera_memo[1]

    def _merge(self) -> None:
        result = self.session.merge("mine")
        self.notice = (f"merged: {len(result.conflicts)} frames had both sides' poses, yours kept "
                       f"({', '.join(map(str, result.conflicts[:10]))})" if result.conflicts else
                       "merged: no frame had different poses on both sides")

    def _save_mine_as(self) -> None:
        stem = self.keys_path.name.replace(".humocap.json", "")
        target = self.keys_path.with_name(f"{stem}.mine.humocap.json")
        n = 2
        while target.exists():                 # a second conflict: a new copy, never a refusal
            target = self.keys_path.with_name(f"{stem}.mine-{n}.humocap.json")
            n += 1
        self.session.save_as(target)
        self._forget_key_file()
        self.keys_path = self.session.path
        self._take_over_key_file()
        self.notice = f"your keys are in {target.name}; the other editor's stay in the original file"

    # ------------------------------------------------------------------ the handles
    def _on_drag(self, point: str, u: float, v: float, final: bool) -> None:
        """A handle dragged to display pixels ``(u, v)``; the model follows through the fit."""
        if self._closed:
            return
        self._clear_notice()
        self._touch(self._handles.joint_of(point))
        try:
            self._handles.drag(point, u, v, final)
        except HumocapError as exc:
            self.notice = str(exc)
            if final:                             # let go there: the drag is abandoned
                self.session.cancel_drag()
                self.notice += "; the drag is undone"
                self._after_keys_changed()
            else:
                self._update_status()
            return
        if final:
            self._after_keys_changed()            # the sliders follow once, on release
        else:
            self._refresh(status=False)

    def _on_click(self, u: float, v: float) -> None:
        if self._closed:
            return
        self._clear_notice()
        if not self._place_click(u, v):          # Place on: the model moves there
            self._handles.click(u, v)

    def _on_action(self, action: str, point: str) -> None:
        if self._closed:
            return
        if point:
            self._touch(self._handles.joint_of(point))
        self._run(lambda: self._handles.act(action, point))

    def _on_selected(self, point: str) -> None:
        if self._closed or not point:
            return
        self._touch(self._handles.joint_of(point))
        self._handles.select(point)

    def _ipython_display_(self) -> None:
        from IPython.display import display
        display(self.widget)

    # ------------------------------------------------------------------ events
    def _run(self, action: Callable[[], object]) -> None:
        """Run a button's action; a refused action is shown in the status line, not raised.
        The previous notice goes (the action may leave a new one).  A closed editor ignores it."""
        if self._closed:
            return
        self.notice = ""
        try:
            action()
        except HumocapError as exc:
            self.notice = str(exc)
        self._after_keys_changed()

    def _clear_notice(self) -> None:
        """A notice lasts until the next action (not on the editor's own first showing)."""
        if self.notice and self._ready:
            self.notice = ""
            self._update_status()

    def _touch(self, joint: str) -> None:
        """The joint the user last touched (slider, handle or joint list): what Reset joint resets."""
        self._touched = joint
        self.buttons["reset_joint"].tooltip = f"{joint} back to rest (the joint last touched)"

    def _reset_joint(self) -> None:
        joint = self._touched
        self.session.reset_joint(joint)
        self.notice = f"reset {joint} to rest (the joint last touched)"

    def _on_command(self, command: str) -> None:
        """A keyboard shortcut pressed on the frame (:data:`humocap.widgets.canvas.SHORTCUTS`)."""
        if self._closed:
            return
        last = len(self.video) - 1
        if command == "next_frame":
            self._clear_notice()
            self.go_to(min(self.session.frame + 1, last))
        elif command == "previous_frame":
            self._clear_notice()
            self.go_to(max(self.session.frame - 1, 0))
        elif command == "play":                   # the real-time replay (the preview)
            self._toggle_replay()
        elif command in ("pin", "unpin", "clear_target", "flip"):
            self._on_action(command, self.image.selected)
        else:
            self._run({"next_key": self._next_key, "previous_key": self._previous_key,
                       "set_key": self.session.set_key, "undo": self.session.undo,
                       "redo": self.session.redo}[command])

    def _previous_key(self) -> None:
        f = self.session.previous_key()
        if f is None:
            raise HumocapError("no key before this frame")
        self.frame_slider.value = f

    def _next_key(self) -> None:
        f = self.session.next_key()
        if f is None:
            raise HumocapError("no key after this frame")
        self.frame_slider.value = f

    def go_to(self, frame: int) -> None:
        """Show ``frame`` (its key's pose, or the interpolated pose); a closed editor stays
        where it is."""
        if self._closed:
            return
        if self.frame_slider.value != frame:
            self.frame_slider.value = frame      # → _on_frame
        else:
            self._on_frame(frame)

    def _on_frame(self, frame: int) -> None:
        if self._closed or self._syncing:      # the slider follows the session (undo, a job): no go_to
            return
        self._clear_notice()
        self.session.go_to(int(frame))
        self._sync_sliders()
        self._remember_view()
        self._refresh()

    def _on_playing(self, playing: bool) -> None:
        self._playing = bool(playing)
        if not playing:
            self._remember_view()

    def _on_method(self, method: str) -> None:
        if self._closed:
            return
        self.session.method = method
        self.session.go_to(self.session.frame)
        self._sync_sliders()
        self._remember_view()
        self._refresh()

    def _on_view(self) -> None:
        if self._closed:
            return
        self._remember_view()
        self._request_render()

    def _on_joint_picked(self, name: str) -> None:
        if self._closed:
            return
        self._clear_notice()
        self._open_group(self._group_of.get(name))
        self._touch(name)
        self._remember_view()

    def _is_echo(self, key: str, value: float) -> bool:
        """The browser sending back (snapped) a value the kernel set, not a user's move."""
        if abs(value - self._shown[key]) <= self.sliders[key].step / 2 + 1e-9:
            return True
        self._shown[key] = value
        return False

    def _on_joint_slider(self, j: int, key: str, value: float) -> None:
        if self._closed or self._syncing or self._is_echo(key, value):
            return
        name = self.skeleton.joint_names[j]
        self._clear_notice()
        self._touch(name)
        order = self.skeleton.euler_orders[j].lower()
        self.session.set_joint(j, [self.sliders[f"{name}.{a}"].value for a in order], degrees=True)
        self._refresh(status=False)

    def _on_root_slider(self, key: str, value: float) -> None:
        if self._closed or self._syncing or self._is_echo(key, value):
            return
        name = self.skeleton.joint_names[0]
        self._clear_notice()
        self._touch(name)
        self.session.set_root_position([self.sliders[f"{name}.t{a}"].value for a in "xyz"])
        self._refresh(status=False)

    def _after_keys_changed(self) -> None:
        if self.frame_slider.value != self.session.frame:   # undo/redo may change the frame
            self._syncing = True
            try:
                self.frame_slider.value = self.session.frame
            finally:
                self._syncing = False
        self._sync_sliders()
        self._refresh()

    def _sync_sliders(self) -> None:
        """Set the sliders from the current pose (only on frame/key changes, never mid-drag)."""
        sk = self.skeleton
        euler = np.degrees(self.session.euler)
        root = self.session.pose.root_position
        values = {f"{name}.{axis}": euler[j, k] for j, name in enumerate(sk.joint_names)
                  for k, axis in enumerate(sk.euler_orders[j].lower())}
        values.update({f"{sk.joint_names[0]}.t{axis}": v for axis, v in zip("xyz", root)})
        self._syncing = True
        try:
            for key, value in values.items():
                s = self.sliders.get(key)
                if s is not None:
                    # on the slider's grid, so that the browser's snapping changes nothing
                    grid = s.min + round((float(value) - s.min) / s.step) * s.step
                    self._shown[key] = float(np.clip(grid, s.min, s.max))
                    s.value = self._shown[key]
            self.stage.sync()                             # the camera and size are undoable too
        finally:
            self._syncing = False

    def _remember_view(self) -> None:
        if self._playing:
            return
        with self._view_lock:                  # the UI's thread and a key-frame search's
            state = {"frame": self.session.frame, "joint": self.joint_picker.value,
                     "method": self.session.method, "view": self.view_picker.value,
                     "opacity": round(float(self.opacity.value), 3)}
            if self.video_keys is not None:    # found again on reopening only if the video changed
                state["suggested"] = {"fingerprint": self.video.fingerprint,
                                      "candidates": [c.to_json() for c in self.video_keys]}
            if state != self.keys.editor:
                self.keys.editor = state
                self.session.save_soon()       # reopening finds the session where it was left

    # ------------------------------------------------------------------ drawing
    def _refresh(self, status: bool = True) -> None:
        if status:
            self._update_status()
        else:
            self._update_frame_label()
        self._request_render()

    def _update_frame_label(self) -> None:
        s = self.session
        kind = "<b>key</b>" if s.is_key else ("edited" if s.has_pending_edit else "interpolated")
        self.frame_label.value = (f"{s.frame} / {len(self.video) - 1} · {s.frame / self.video.fps:.2f} s · {kind}")

    def _on_proxy_progress(self, done: int, total: int) -> None:
        if done >= total and getattr(self, "_ready", False):
            self._update_status()

    def _update_status(self) -> None:
        if self._closed:                          # it says so, and stays so
            return
        self._update_frame_label()
        s = self.session
        self._status_version = s.version
        self._status_residuals = self._handles.residuals
        parts = [f"{len(s.keys)} key" + ("" if len(s.keys) == 1 else "s")]
        fitted = self._handles.status()
        if fitted:
            parts.append(fitted)
        done, total = self.video.proxy_progress
        if done < total:
            parts.append(f"preparing fast scrubbing {100 * done // max(total, 1)}%")
        if s.saved_at is not None:
            parts.append("autosaved " + time.strftime("%H:%M:%S", time.localtime(s.saved_at)))
        if s.conflict is not None:
            parts.append(f"<span style='color:#b00'>NOT SAVED: another editor changed the key file "
                         f"({escape(str(s.conflict))}). Reload theirs, merge, or save yours as a copy.</span>")
        elif s.autosave_error is not None:
            parts.append(f"<span style='color:#b00'>AUTOSAVE FAILED: {escape(str(s.autosave_error))}</span>")
        self.conflict_row.layout.display = "" if s.conflict is not None else "none"
        lines = [" · ".join(parts)]
        warnings = self.keys.check(video_frames=len(self.video))
        for w in warnings[:8]:
            lines.append(f"⚠ {escape(str(w))}")
        if len(warnings) > 8:
            lines.append(f"… and {len(warnings) - 8} more warnings")
        for note in (self.notice, self._finder_note):
            if note:
                lines.append(f"<i>{escape(note)}</i>")    # texts from files: never markup
        if self._render_error is not None:
            lines.append(f"<span style='color:#b00'>render failed: {escape(repr(self._render_error))}</span>")
        self.status.value = "<br>".join(lines)
        self.warnings = warnings
        self._update_jump(warnings)

    def _request_render(self) -> None:
        """Queue a render of the current state; a newer request replaces a queued one."""
        if self._closed or not hasattr(self, "_worker"):
            return
        s = self.session
        pose, frame = s.pose, s.frame
        view, opacity = self.view_picker.value, float(self.opacity.value)
        camera = self.display_camera
        seq = self.image.drag_seq                # the handle moves this image answers
        draft = s.dragging is not None           # mid-drag: the cheaper image (DRAFT_SCALE)
        self._worker.submit(lambda scene: self._render_job(scene, frame, pose, view, opacity, camera, seq,
                                                           draft=draft))

    def _render_job(self, scene, frame, pose, view, opacity, camera, seq=-1, *, draft: bool = False) -> None:
        try:
            data = self.render_frame(scene, frame, pose, view, opacity, camera, draft=draft)
        except BaseException as exc:  # shown in the status line; the render thread lives on
            self._render_error = exc
            return
        self._render_error = None
        with self.image.hold_sync():             # one message: the image, its handles, the top view
            self.image.value = data
            try:                                 # the handles where this image has the joints
                self._handles.show(pose, camera, seq)
            except HumocapError as exc:
                self._render_error = exc
        self._follow_in_3d(pose)
        self._renders += 1
        # off the hot path: after the image.  Also when the residuals are newer than the status
        # line's (a release's status can run on the UI's thread before its image's residuals;
        # drafts leave it until the release's full image)
        if (self._status_version != self.session.version
                or (not draft and self._status_residuals is not self._handles.residuals)):
            self._update_status()

    def render_frame(self, scene, frame, pose, view, opacity, camera, *, draft: bool = False) -> bytes:
        """On the render thread: the composited frame as JPEG bytes.  ``draft`` (while a
        handle is dragged): rendered at :data:`DRAFT_SCALE` of ``camera``'s size and encoded
        at :data:`DRAFT_QUALITY`; the browser stretches it over the frame (the canvas shows
        any image at the frame's size) until the full image of the release replaces it."""
        quality = self._jpeg_quality
        if draft and camera.size[0] >= DRAFT_MIN_WIDTH:
            w, h = camera.size
            camera = camera.scaled(max(2, round(w * DRAFT_SCALE)), max(2, round(h * DRAFT_SCALE)))
            quality = min(quality, DRAFT_QUALITY)
        # drawn in BGR, the JPEG encoder's order: no conversion per slider move
        image = self.compose(scene, frame, pose, view, opacity, camera, bgr=True)
        return encode_jpeg(image, quality, bgr=True)

    def compose(self, scene, frame, pose, view, opacity, camera, *, bgr: bool = False) -> np.ndarray:
        """On the render thread: the video frame with the model (``view``) drawn on it, RGB
        (BGR if `bgr`)."""
        image = self._view_frame(frame, camera.size, bgr)
        if view == "video":
            return image
        if view == "mesh":
            scene = self._scene(scene, camera)
        pos, tf = forward_kinematics(self.skeleton, pose.root_position, pose.rotations)
        return self._draw(scene, image, pos, tf, view, opacity, camera, bgr=bgr)

    def _draw(self, scene, image, positions, transforms, view, opacity, camera,
              bgr: bool = False) -> np.ndarray:
        """The model posed by forward kinematics drawn over `image` (RGB, or BGR if `bgr`):
        the stick figure (any thread) or the composited render (`scene`'s thread)."""
        return draw_pose(image, view, camera, self.skeleton, positions, transforms, scene=scene,
                         opacity=opacity, bgr=bgr)

    def _view_frame(self, frame: int, size: tuple[int, int], bgr: bool) -> np.ndarray:
        """The video frame at the view's size, RGB or BGR; the last one is kept (slider
        moves reuse it).  Callers must not change it."""
        key = (frame, tuple(size), bgr)
        memo = self._frame_memo
        if memo is not None and memo[0] == key:
            return memo[1]
        image = self.video.preview(frame, bgr=bgr)
        if (image.shape[1], image.shape[0]) != tuple(size):
            image = resize(image, size)
        self._frame_memo = (key, image)
        return image

    # ------------------------------------------------------------------ scripting
    def wait(self, timeout: float = 30.0) -> None:
        """Wait until a key-frame search (:meth:`find_video_keys`) and a replay's preview
        (:meth:`replay`) have finished, queued
        renders are shown and every change is saved (each at most `timeout` seconds).
        A closed editor has nothing to wait for."""
        if self._finder is not None:                    # suggesting key frames
            self._finder.join(timeout)
        if self._replay_thread is not None:             # building a replay's preview
            self._replay_thread.join(timeout)
        if self._detect_thread is not None:             # the detector panel's job
            self._detect_thread.join(timeout)
        if self._closed:
            return
        self._worker.run(lambda scene: None)
        self.session.flush(timeout)

    def close(self, *, notice: str = CLOSED_NOTICE) -> None:
        """Save, stop a key-frame search and the render thread (the video stays open: it
        may be shared).  The editor on screen greys out, shows `notice` and ignores input
        from then on.  Closing again does nothing."""
        if self._closed:
            return
        self._closed = True
        self._closing.set()
        self._stop_replay()
        try:
            self._stop_detection()
            if self._finder is not None:
                self._finder.join(5.0)                  # it stops at its next progress step
            self.session.close()
        finally:
            self._worker.close()
            self._show_closed(notice)
            self._forget_key_file()

    def _forget_key_file(self) -> None:
        owners.release(self.keys_path, self)

    def _show_closed(self, notice: str) -> None:
        """Grey the widgets out (disabled) and say why, over the frame and in the status line."""
        if not hasattr(self, "widget"):
            return
        self.image.close_view(notice)
        stack = [self.widget]
        while stack:
            w = stack.pop()
            stack.extend(getattr(w, "children", ()))
            if hasattr(w, "disabled") and w is not self.image:
                w.disabled = True
        self.play.playing = False
        self.status.value = f"<b style='color:#b00'>{escape(notice)}</b>"
        self.conflict_row.layout.display = "none"
