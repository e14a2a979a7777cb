"""A posing session: the key frames being edited, the current frame and pose, undo/redo, autosave.

This is the editor's state without any user interface, so that scripts and tests can
drive it and :class:`humocap.widgets.PoseEditor` only draws it.  Every change of the keys
is written to the key-frame file atomically, on a background thread that always writes
the newest state: a burst of slider moves is written when it pauses (0.3 s) and at least
every 2 s while it lasts, so the writes do not slow the drag; :meth:`PoseSession.flush`,
closing the session and the end of the interpreter write at once.

Editing rules (what a user of an animation tool expects):

* On a key frame the pose is the key's; elsewhere it is interpolated from the keys with
  the session's ``method`` (before the first key and after the last, the end keys hold).
* With ``auto_key`` on (the default) every edit records the pose as the key of the
  current frame, so no adjustment is ever lost; with it off, edits stay pending until
  :meth:`set_key`, and moving to another frame discards them.
* Consecutive edits of the same control on the same frame (a slider drag) are one undo
  step.  Undo and redo restore the keys and the frame the change was made on.
* Joint angles are the Euler angles as entered (radians, each joint's order); they are
  recomputed from the quaternion only when the frame or the keys change, never while
  one is being edited (that is what makes Euler sliders jump near gimbal lock).
"""

from __future__ import annotations

import atexit
import os
import threading
import time
import weakref
from pathlib import Path
from typing import Callable, Hashable

import numpy as np
import numpy.typing as npt

from .errors import HumocapError
from .interpolation import METHODS, Method
from .motion import KeyframeSet, Motion, Pose

__all__ = ["PoseSession"]


class _Autosaver:
    """A thread that writes the newest requested state; requests never queue up.

    A burst of requests (a slider drag) is written once it pauses for ``quiet`` seconds,
    or after ``patience`` seconds at the latest, so the write does not compete with the
    renders of the drag; :meth:`flush` (and closing, and interpreter exit) writes at once.
    """

    def __init__(self, write: Callable[[], None], quiet: float = 0.3, patience: float = 2.0):
        self._write = write
        self._quiet, self._patience = quiet, patience
        self._cond = threading.Condition()
        self._pending = 0          # requests not yet written
        self._last = 0.0           # time of the newest request
        self._busy = False
        self._urgent = False
        self._closed = False
        self.error: BaseException | None = None
        self.saved_at: float | None = None
        self.on_saved: Callable[[], None] | None = None   # called after each write (or failure)
        self._thread = threading.Thread(target=self._loop, name="humocap-autosave", daemon=True)
        self._thread.start()

    def request(self) -> None:
        with self._cond:
            self._pending += 1
            self._last = time.monotonic()
            self._cond.notify_all()

    def _loop(self) -> None:
        while True:
            with self._cond:
                while not self._pending and not self._closed:
                    self._cond.wait()
                if not self._pending and self._closed:
                    return
                first = time.monotonic()
                while not (self._urgent or self._closed):       # let a burst settle
                    now = time.monotonic()
                    left = min(self._last + self._quiet, first + self._patience) - now
                    if left <= 0:
                        break
                    self._cond.wait(left)
                self._pending = 0
                self._urgent = False
                self._busy = True
            try:
                self._write()
                self.error = None
                self.saved_at = time.time()
            except BaseException as exc:  # reported in the status line, retried on the next change
                self.error = exc
            if self.on_saved is not None:
                try:
                    self.on_saved()
                except Exception:  # a view's refresh must not stop the saving
                    pass
            with self._cond:
                self._busy = False
                self._cond.notify_all()

    def flush(self, timeout: float = 30.0) -> None:
        deadline = time.monotonic() + timeout
        with self._cond:
            self._urgent = True
            self._cond.notify_all()
            while self._pending or self._busy:
                left = deadline - time.monotonic()
                if left <= 0:
                    raise TimeoutError("autosave did not finish in time")
                self._cond.wait(left)
            self._urgent = False
        if self.error is not None:
            raise self.error

    def close(self) -> None:
        with self._cond:
            self._closed = True
            self._cond.notify_all()
        self._thread.join(timeout=30)


_OPEN: "weakref.WeakSet[PoseSession]" = weakref.WeakSet()


@atexit.register
def _save_open_sessions() -> None:
    """At interpreter exit (a kernel restart, the end of a script) write what is pending."""
    for session in list(_OPEN):
        try:
            session.close()
        except Exception:  # nothing more can be done at exit; the last complete file stays
            pass


class PoseSession:
    """Edit the key frames of one video.

    Parameters
    ----------
    keys : KeyframeSet
        The keys to edit (edited in place).
    path : str or os.PathLike, optional
        The key-frame file; with ``autosave`` every change is written there atomically.
    method : str
        Interpolation used for frames between keys (one of ``METHODS``).
    auto_key : bool
        Record every edit as the key of the current frame.
    autosave : bool
    """

    def __init__(self, keys: KeyframeSet, path: str | os.PathLike | None = None, *,
                 method: Method = "slerp", auto_key: bool = True, autosave: bool = True):
        self.keys = keys
        self.path = None if path is None else Path(path)
        self.auto_key = auto_key
        self._lock = threading.RLock()
        self._method: str = "slerp"
        self.method = method
        self._version = 0                      # bumps on every change of the keys
        self._motion_cache: dict[str, tuple[int, Motion]] = {}
        self._undo: list[tuple[dict[int, Pose], int, Hashable]] = []
        self._redo: list[tuple[dict[int, Pose], int]] = []
        self._pending_edit = False
        self.frame = 0
        self.pose = self.pose_at(0)
        self._autosaver = _Autosaver(self._save_now) if (autosave and self.path is not None) else None
        _OPEN.add(self)

    # ------------------------------------------------------------------ reading
    @property
    def skeleton(self):
        return self.keys.skeleton

    @property
    def method(self) -> str:
        return self._method

    @method.setter
    def method(self, value: str) -> None:
        if value not in METHODS:
            raise HumocapError(f"method: expected one of {', '.join(METHODS)}, got {value!r}")
        self._method = value

    @property
    def version(self) -> int:
        """Increases whenever the keys change (for caches and views)."""
        return self._version

    def motion(self, method: str | None = None) -> Motion:
        """The interpolated motion over every frame (cached until the keys change)."""
        method = method or self._method
        with self._lock:
            cached = self._motion_cache.get(method)
            if cached is not None and cached[0] == self._version:
                return cached[1]
            motion = self.keys.interpolate(method)
            self._motion_cache[method] = (self._version, motion)
            return motion

    def pose_at(self, frame: int, method: str | None = None) -> Pose:
        """The key's pose on a key frame, else the interpolated pose (rest pose if no keys)."""
        with self._lock:
            if frame in self.keys:
                return self.keys[frame]
            if not len(self.keys):
                return Pose.rest(self.skeleton)
            m = self.motion(method)
            return Pose(m.root_positions[frame], m.rotations[frame])

    @property
    def is_key(self) -> bool:
        return self.frame in self.keys

    @property
    def has_pending_edit(self) -> bool:
        """An edit not yet recorded as a key (only with ``auto_key`` off)."""
        return self._pending_edit

    @property
    def euler(self) -> np.ndarray:
        """The current pose's Euler angles (J, 3), radians: as entered, or decomposed."""
        return self.pose.euler_angles(self.skeleton)

    # ------------------------------------------------------------------ navigation
    def go_to(self, frame: int) -> Pose:
        """Make ``frame`` current (discarding a pending edit) and return its pose."""
        frame = self.keys._frame(frame)
        with self._lock:
            self.frame = frame
            self._pending_edit = False
            self._close_undo_group()
            self.pose = self.pose_at(frame)
            return self.pose

    def next_key(self) -> int | None:
        later = [f for f in self.keys.frames if f > self.frame]
        return later[0] if later else None

    def previous_key(self) -> int | None:
        earlier = [f for f in self.keys.frames if f < self.frame]
        return earlier[-1] if earlier else None

    # ------------------------------------------------------------------ editing
    def set_joint(self, joint: int | str, euler: npt.ArrayLike, *, degrees: bool = False) -> Pose:
        """Set one joint's Euler angles (3,) in its own order."""
        j = self.skeleton.index(joint) if isinstance(joint, str) else int(joint)
        with self._lock:
            return self._edit(self.pose.with_joint(self.skeleton, j, euler, degrees=degrees), ("joint", j))

    def set_root_position(self, position: npt.ArrayLike) -> Pose:
        """Set the whole body's position (metres)."""
        with self._lock:
            p = self.pose
            if p.euler is None:                                # an interpolated pose
                p = Pose(p.root_position, p.rotations, p.euler_angles(self.skeleton), self.skeleton.euler_orders)
            return self._edit(p.with_root_position(position), ("root",))

    def reset_joint(self, joint: int | str) -> Pose:
        """Return a joint to its rest orientation (the root also to its rest position)."""
        j = self.skeleton.index(joint) if isinstance(joint, str) else int(joint)
        with self._lock:
            pose = self.pose.with_joint(self.skeleton, j, np.zeros(3))
            if j == 0:
                pose = pose.with_root_position(self.skeleton.offsets[0])
            return self._edit(pose, ("reset", j), merge=False)

    def set_key(self) -> None:
        """Record the current pose as the key of the current frame."""
        with self._lock:
            self._checkpoint(("set_key",), merge=False)
            self._record()

    def delete_key(self) -> None:
        """Delete the key at the current frame (the pose becomes the interpolated one)."""
        with self._lock:
            if self.frame not in self.keys:
                raise HumocapError(f"there is no key at frame {self.frame} to delete")
            self._checkpoint(("delete",), merge=False)
            self.keys.remove(self.frame)
            self._changed()
            self.pose = self.pose_at(self.frame)

    def copy_previous_key(self) -> None:
        """Copy the nearest earlier key's pose to the current frame (as a key)."""
        with self._lock:
            prev = self.previous_key()
            if prev is None:
                raise HumocapError(f"there is no key before frame {self.frame} to copy")
            self._checkpoint(("copy",), merge=False)
            self.pose = self.keys[prev]
            self._record()

    def _edit(self, pose: Pose, group: Hashable, merge: bool = True) -> Pose:
        self._checkpoint(group + (self.frame,), merge=merge)
        self.pose = pose
        if self.auto_key:
            self._record()
        else:
            self._pending_edit = True
        return pose

    def _record(self) -> None:
        self.keys.set(self.frame, self.pose)
        self._pending_edit = False
        self._changed()

    # ------------------------------------------------------------------ undo
    def _checkpoint(self, group: Hashable, merge: bool) -> None:
        if merge and self._undo and self._undo[-1][2] == group:
            return                              # same control, same frame: one step
        self._undo.append((dict(self.keys._keys), self.frame, group if merge else None))
        del self._undo[:-200]                   # bounded history
        self._redo.clear()

    def _close_undo_group(self) -> None:
        if self._undo:
            keys, frame, _ = self._undo[-1]
            self._undo[-1] = (keys, frame, None)

    @property
    def can_undo(self) -> bool:
        return bool(self._undo)

    @property
    def can_redo(self) -> bool:
        return bool(self._redo)

    def undo(self) -> None:
        with self._lock:
            if not self._undo:
                raise HumocapError("nothing to undo")
            keys, frame, _ = self._undo.pop()
            self._redo.append((dict(self.keys._keys), self.frame))
            self._restore(keys, frame)

    def redo(self) -> None:
        with self._lock:
            if not self._redo:
                raise HumocapError("nothing to redo")
            keys, frame = self._redo.pop()
            self._undo.append((dict(self.keys._keys), self.frame, None))
            self._restore(keys, frame)

    def _restore(self, keys: dict[int, Pose], frame: int) -> None:
        self.keys._keys = dict(keys)
        self.frame = frame
        self._pending_edit = False
        self._changed()
        self.pose = self.pose_at(frame)

    # ------------------------------------------------------------------ files
    def _changed(self) -> None:
        self._version += 1
        if self._autosaver is not None:
            self._autosaver.request()

    def _save_now(self) -> None:
        from .io.keyframes import _format, atomic_write_text, to_dict
        with self._lock:                        # a consistent snapshot; the write is outside
            text = _format(to_dict(self.keys)) + "\n"
        atomic_write_text(self.path, text)

    def save(self, path: str | os.PathLike | None = None) -> None:
        """Write the keys now (to ``path`` or the session's file) and wait for it."""
        if path is not None and (self.path is None or Path(path) != self.path):
            with self._lock:
                self.keys.save(path)
            return
        if self.path is None:
            raise HumocapError("this session has no file: pass a path")
        if self._autosaver is not None:
            self._autosaver.request()
            self._autosaver.flush()
        else:
            self._save_now()

    def save_soon(self) -> None:
        """Autosave without counting as a change of the keys (e.g. the editor's view state)."""
        if self._autosaver is not None:
            self._autosaver.request()

    def flush(self, timeout: float = 30.0) -> None:
        """Wait until every change so far is on disk (re-raises a failed write)."""
        if self._autosaver is not None:
            self._autosaver.flush(timeout)

    def on_saved(self, callback: Callable[[], None] | None) -> None:
        """Call ``callback()`` (on the autosave thread) after every write, e.g. to refresh a view."""
        if self._autosaver is not None:
            self._autosaver.on_saved = callback

    @property
    def autosave_error(self) -> BaseException | None:
        return None if self._autosaver is None else self._autosaver.error

    @property
    def saved_at(self) -> float | None:
        return None if self._autosaver is None else self._autosaver.saved_at

    def close(self) -> None:
        """Write what is pending and stop the autosave thread."""
        if self._autosaver is not None:
            try:
                self._autosaver.flush()
            finally:
                self._autosaver.close()
                self._autosaver = None
