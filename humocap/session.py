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
* Assisted posing (:mod:`humocap.posing`, mixed in): drag a joint or a site on the frame
  (:meth:`~humocap.posing.AssistedPosing.drag`, one undo step per drag), 2D targets that
  can be pinned, unpinned or cleared, depth flips, residuals; a whole pose applied as the
  key with its targets (:meth:`~humocap.posing.AssistedPosing.apply_pose`, e.g. a detector's
  proposal, one undo step).  A slider move keeps the
  key's targets; :meth:`~humocap.posing.AssistedPosing.residuals` then shows what it did.

Another editor of the same file (a second session, editor or process): the session
remembers the file's :class:`~humocap.io.files.FileStamp` (mtime, size, SHA-256) from
when it read or last wrote it, and every write checks it under the file's lock.  If the
file changed meanwhile nothing is overwritten: :attr:`PoseSession.conflict` holds the
:class:`~humocap.io.files.WriteConflict` (also the autosave error, for a status line)
until :meth:`~PoseSession.reload`, :meth:`~PoseSession.merge` or
:meth:`~PoseSession.save_as` resolves it.  A key file posed on a rig (format 3) opens as a
:class:`~humocap.io.rigkeys.RigKeyframeSet`: its cameras and every view's targets are
autosaved, undone, reloaded and merged with the keys (a merge with a file of other
cameras is refused).  A failed autosave that is still failing when
the interpreter exits is reported on stderr (file, unsaved changes, reason), and the
keys are rescued to a file beside it.
"""

from __future__ import annotations

import atexit
import os
import sys
import tempfile
import threading
import time
import weakref
from collections.abc import Callable, Hashable, Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import numpy as np
import numpy.typing as npt

from .camera import Camera
from .errors import HumocapError
from .interpolation import METHODS, Method
from .io import files, keyframes
from .io.files import FileStamp, WriteConflict
from .io.rigkeys import RigKeyframeSet
from .motion import KeyframeSet, KeySnapshot, Motion, Pose
from .posing import AssistedPosing
from .skeleton import Skeleton

__all__ = ["PoseSession", "Merge", "WriteConflict"]

_ON_DISK = object()


@dataclass(frozen=True)
class Merge:
    """What :meth:`PoseSession.merge` did (or, with ``apply=False``, would do).

    Attributes
    ----------
    path : Path
        The key file merged with.
    added : tuple of int
        Key frames only the file had: taken into the session.
    conflicts : tuple of int
        Key frames both have with different keys (pose, targets or pinned branches).
    taken_from_theirs : tuple of int
        The conflicting frames where the file's pose was taken (the others kept this
        session's pose).
    applied : bool
    """

    path: Path
    added: tuple[int, ...]
    conflicts: tuple[int, ...]
    taken_from_theirs: tuple[int, ...]
    applied: bool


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


_OPEN: weakref.WeakSet[PoseSession] = weakref.WeakSet()


@atexit.register
def _save_open_sessions() -> None:
    """At interpreter exit (a kernel restart, the end of a script) write what is pending;
    a write that fails is reported loudly on stderr and the keys are rescued."""
    for session in list(_OPEN):
        try:
            session.close()
        except BaseException as exc:  # noqa: BLE001 - at exit: report, never raise
            _report_at_exit(session, exc)


def _report_at_exit(session: PoseSession, exc: BaseException) -> None:
    n = session.unsaved_changes
    lines = [f"humocap: AUTOSAVE FAILED: {n} unsaved change{'' if n == 1 else 's'} to the key frames of "
             f"{session.path} {'were' if n != 1 else 'was'} NOT written to it: {type(exc).__name__}: {exc}"]
    if n:
        try:
            lines.append(f"humocap: the session's keys were rescued to {session.rescue()}")
        except BaseException as err:  # noqa: BLE001
            lines.append(f"humocap: the keys could not be rescued either ({type(err).__name__}: {err})")
    bar = "!" * 78
    try:
        print("\n".join([bar, *lines, bar]), file=sys.stderr, flush=True)
    except Exception:  # stderr closed
        pass


class PoseSession(AssistedPosing):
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
    stamp : humocap.io.files.FileStamp or None, optional
        What the file at ``path`` was when ``keys`` were read from it (from
        :func:`humocap.io.keyframes.load_stamped`; None: there was no file).  By default
        the file as it is now; :meth:`open` passes the stamp of the bytes it read.
    camera : humocap.camera.Camera, optional
        The camera of targets and drags while the key file has none (``keys.camera``, at
        the video's full size, is used when set): e.g. ``Camera.default(*video.size)``.

    Attributes
    ----------
    conflict : humocap.io.files.WriteConflict or None
        Set when a write found that the file had changed on disk (another editor):
        nothing is written until :meth:`reload`, :meth:`merge` or :meth:`save_as`.
    """

    def __init__(self, keys: KeyframeSet, path: str | os.PathLike | None = None, *,
                 method: Method = "slerp", auto_key: bool = True, autosave: bool = True,
                 stamp: FileStamp | None | object = _ON_DISK, camera: Camera | None = None):
        self._init_posing(camera)
        self.keys = keys
        self.path = None if path is None else Path(path)
        self.auto_key = auto_key
        self._lock = threading.RLock()
        self._write_lock = threading.Lock()    # one write (check, write, new stamp) at a time
        self._method: str = "slerp"
        self.method = method
        self._version = 0                      # bumps on every change of the keys
        self._saved_version = 0                # the version the file holds
        self._unsaved_extra = 0                # metadata changes since the last write
        self._motion_cache: dict[str, tuple[tuple[int, int], Motion]] = {}
        self._undo: list[tuple[KeySnapshot, int, Hashable]] = []
        self._redo: list[tuple[KeySnapshot, int]] = []
        self._pending_edit = False
        self.conflict: WriteConflict | None = None
        if self.path is None:
            self._stamp: FileStamp | None = None
        else:
            self._stamp = FileStamp.of(self.path) if stamp is _ON_DISK else stamp  # type: ignore[assignment]
        self.frame = 0
        self.pose = self.pose_at(0)
        self._autosaver = _Autosaver(self._save_now) if (autosave and self.path is not None) else None
        _OPEN.add(self)

    @classmethod
    def open(cls, path: str | os.PathLike, **kwargs) -> PoseSession:
        """A session on the key file ``path`` (read and validated), watching it for other writers."""
        keys, stamp = keyframes.load_stamped(path)
        return cls(keys, path, stamp=stamp, **kwargs)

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
            state = (self._version, self.keys.n_frames)
            cached = self._motion_cache.get(method)
            if cached is not None and cached[0] == state:
                return cached[1]
            motion = self.keys.interpolate(method)
            self._motion_cache[method] = (state, motion)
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
        frame = self.keys.check_frame(frame)
        with self._lock:
            self.frame = frame
            self._pending_edit = False
            self._forget_marks()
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
            self.keys.remove(self.frame)                # with its targets
            self._forget_marks()
            self._changed()
            self.pose = self.pose_at(self.frame)

    def move_key(self, to: int) -> None:
        """Move the key at the current frame to frame ``to`` (free, inside the video) and go
        there; one undo step.  E.g. a key left outside a shorter video, moved back in."""
        with self._lock:
            if self.frame not in self.keys:
                raise HumocapError(f"there is no key at frame {self.frame} to move")
            if to != self.frame and to in self.keys:
                raise HumocapError(f"to: frame {to} already has a key; delete it first")
            self._checkpoint(("move",), merge=False)
            try:
                self.keys.move(self.frame, to)
            except BaseException:
                self._undo.pop()
                raise
            self.frame = int(to)
            self._forget_marks()
            self._changed()
            self.pose = self.pose_at(self.frame)

    def set_camera(self, camera: dict | None) -> None:
        """Record the camera (JSON-ready, e.g. ``Camera.to_dict()``) in the keys' metadata:
        autosaved and undoable (a run of camera changes, e.g. a focal-length drag, is one
        step), without counting as a change of the keys (the interpolated motions stay)."""
        with self._lock:
            self._checkpoint(("camera",), merge=True)
            self.keys.camera = None if camera is None else dict(camera)
        self.metadata_changed()

    def set_skeleton(self, skeleton) -> None:
        """Make the subject's size ``skeleton`` (the same joints, other lengths: e.g.
        ``skeleton.resized(height=1.62)`` or :func:`humocap.sizing.with_segment_scales`):
        every key keeps its angles, the model changes size; undoable (a run of size
        changes, e.g. a slider drag, is one step) and saved with the keys."""
        with self._lock:
            if not isinstance(skeleton, Skeleton) or skeleton.joint_names != self.skeleton.joint_names:
                raise HumocapError("skeleton: expected a Skeleton with the same joints as the keys' "
                                   f"({len(self.skeleton)} joints: {', '.join(self.skeleton.joint_names[:4])}, ...)")
            if skeleton == self.keys.skeleton:
                return
            self._checkpoint(("skeleton",), merge=True)
            self.keys.skeleton = skeleton
            self._forget_marks()                  # fits and rankings were of the old size
            self._changed()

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
        self._end_drag()
        self._checkpoint(group + (self.frame,), merge=merge)
        self.pose = pose
        if self.auto_key:
            self._record()
        else:
            self._pending_edit = True
        return pose

    def _record(self) -> None:
        self.keys.set(self.frame, self.pose)           # the key's targets stay
        self._commit_marks()
        self._pending_edit = False
        self._changed()

    # ------------------------------------------------------------------ undo
    def _checkpoint(self, group: Hashable, merge: bool) -> None:
        if merge and self._undo and self._undo[-1][2] == group:
            return                              # same control, same frame: one step
        self._undo.append((self.keys.snapshot(), self.frame, group if merge else None))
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
            self._redo.append((self.keys.snapshot(), self.frame))
            self._restore(keys, frame)

    def redo(self) -> None:
        with self._lock:
            if not self._redo:
                raise HumocapError("nothing to redo")
            keys, frame = self._redo.pop()
            self._undo.append((self.keys.snapshot(), self.frame, None))
            self._restore(keys, frame)

    def _restore(self, keys: KeySnapshot, frame: int) -> None:
        self.keys.restore(keys)
        self.frame = frame
        self._pending_edit = False
        self._forget_marks()
        self._changed()
        self.pose = self.pose_at(frame)

    # ------------------------------------------------------------------ files
    def _changed(self) -> None:
        self._version += 1
        if self._autosaver is not None:
            self._autosaver.request()

    def metadata_changed(self) -> None:
        """The KeyframeSet's metadata (camera, notes, n_frames, video) changed, not its keys:
        autosave it and count it as an unsaved change, without a new key version (the
        cached motions stay, unless ``n_frames`` changed) or an undo step."""
        with self._lock:
            self._unsaved_extra += 1
        if self._autosaver is not None:
            self._autosaver.request()

    @property
    def unsaved_changes(self) -> int:
        """Changes (of keys and metadata) made since the file was last written."""
        return self._version - self._saved_version + self._unsaved_extra

    def _save_now(self) -> None:
        with self._write_lock:
            with self._lock:                    # a consistent snapshot; the write is outside
                if self.conflict is not None:     # never overwrite the other editor's file
                    raise self.conflict.with_traceback(None)
                path, expect = self.path, self._stamp
                version, extra = self._version, self._unsaved_extra
                text = keyframes.dumps(self.keys, path)
            try:
                stamp = files.atomic_write_text(path, text, expect=expect)
            except WriteConflict as exc:
                self.conflict = exc
                raise
            with self._lock:
                self._stamp = stamp
                self._saved_version = max(self._saved_version, version)
                self._unsaved_extra -= min(extra, self._unsaved_extra)

    def save(self, path: str | os.PathLike | None = None) -> None:
        """Write the keys now (to ``path`` or the session's file) and wait for it.

        A ``path`` other than the session's file gets a copy (the session stays on its
        file; see :meth:`save_as`).  Raises :class:`WriteConflict` if the session's file
        was changed by another editor.
        """
        if path is not None and (self.path is None or Path(path) != self.path):
            with self._lock:
                text = keyframes.dumps(self.keys, path)
            files.atomic_write_text(path, text)
            return
        if self.path is None:
            raise HumocapError("this session has no file: pass a path")
        if self._autosaver is not None:
            self._autosaver.request()
            self._autosaver.flush()
        else:
            self._save_now()

    def save_as(self, path: str | os.PathLike, *, overwrite: bool = False) -> None:
        """Write the keys to ``path`` and continue the session (and its autosave) there.

        The way out of a :attr:`conflict` that keeps both files as they are.  An existing
        ``path`` is refused unless ``overwrite`` (which also lets this session's keys
        replace the other editor's in its own file: "keep mine").
        """
        path = Path(path)
        if path.exists() and not overwrite and path != self.path:
            raise HumocapError(f"{path}: the file exists; choose another name or pass overwrite=True")
        with self._write_lock:
            with self._lock:
                version, extra = self._version, self._unsaved_extra
                text = keyframes.dumps(self.keys, path)
                expect = self._stamp if path == self.path else None
            if overwrite:
                stamp = files.atomic_write_text(path, text)
            else:                                   # not changed (or created) by another meanwhile
                stamp = files.atomic_write_text(path, text, expect=expect)
            with self._lock:
                self.path, self._stamp, self.conflict = path, stamp, None
                self._saved_version = max(self._saved_version, version)
                self._unsaved_extra -= min(extra, self._unsaved_extra)
        if self._autosaver is not None:
            self._autosaver.error = None

    def reload(self) -> None:
        """Replace the session's keys by the file's (one undo step: undo brings them back).

        The way out of a :attr:`conflict` that takes the other editor's keys.
        """
        if self.path is None:
            raise HumocapError("this session has no file to reload")
        with self._write_lock:
            theirs, stamp = keyframes.load_stamped(self.path)
            with self._lock:
                same = theirs.skeleton == self.keys.skeleton
                self._checkpoint(("reload",), merge=False)
                if not same:                     # poses of another skeleton: no undo across it
                    self._undo.clear()
                    self._redo.clear()
                self.keys = theirs
                self._stamp, self.conflict = stamp, None
                self._after_file_change()
                self._saved_version = self._version
                self._unsaved_extra = 0
        if self._autosaver is not None:
            self._autosaver.error = None

    def merge(self, prefer: Literal["mine", "theirs"] = "mine", *, take_theirs: Iterable[int] = (),
              apply: bool = True) -> Merge:
        """Merge the keys in the file (another editor's) with the session's.

        A key is its pose with its targets (in every view of a rig key file) and pinned
        branches: one unit.  Key frames only
        one side has are kept; on a frame both have with different keys
        (:attr:`Merge.conflicts`) ``prefer`` decides, except for the frames in
        ``take_theirs``, which take the file's pose.  With ``apply=False`` nothing changes
        (a preview).  Applied, the merge is one undo step and is autosaved over the file.
        The way out of a :attr:`conflict` that keeps the keys of both.

        Raises
        ------
        HumocapError
            If the file's skeleton differs, its rig has other cameras (or one has a rig and
            the other none), or it has keys outside this session's video.
        """
        if prefer not in ("mine", "theirs"):
            raise HumocapError(f"prefer: expected 'mine' or 'theirs', got {prefer!r}")
        if self.path is None:
            raise HumocapError("this session has no file to merge with")
        take = {int(f) for f in take_theirs}
        with self._write_lock:
            theirs, stamp = keyframes.load_stamped(self.path)
            with self._lock:
                mine = self.keys
                if (theirs.skeleton.joint_names, theirs.skeleton.euler_orders) != \
                        (mine.skeleton.joint_names, mine.skeleton.euler_orders):
                    raise HumocapError(f"{self.path}: the file's skeleton differs from this session's: "
                                       "its keys cannot be merged; reload it or save as another file")
                ours, other = (k.rig.names if isinstance(k, RigKeyframeSet) else () for k in (mine, theirs))
                if ours != other:                  # a view's targets need that view
                    raise HumocapError(f"{self.path}: the file's cameras ({', '.join(other) or 'no rig'}) differ "
                                       f"from this session's ({', '.join(ours) or 'no rig'}): its keys cannot be "
                                       "merged; reload it or save as another file")
                added = tuple(f for f in theirs.frames if f not in mine)
                conflicts = tuple(f for f in theirs.frames if f in mine and not mine.same_key(f, theirs))
                outside = [f for f in added if f >= mine.n_frames]
                if outside:
                    raise HumocapError(f"{self.path}: the file has keys at frames "
                                       f"{', '.join(map(str, outside[:10]))} outside this video "
                                       f"(frames 0 to {mine.n_frames - 1}); reload it or save as another file")
                from_theirs = tuple(f for f in conflicts if prefer == "theirs" or f in take)
                result = Merge(self.path, added, conflicts, from_theirs, apply)
                if not apply:
                    return result
                self._checkpoint(("merge",), merge=False)
                try:
                    mine.take(theirs, added + from_theirs)     # poses with their targets; all or none
                except BaseException:
                    self._undo.pop()
                    raise
                self._stamp, self.conflict = stamp, None
                self._after_file_change()
        if self._autosaver is not None:
            self._autosaver.error = None
        return result

    def _after_file_change(self) -> None:
        self.frame = min(self.frame, self.keys.n_frames - 1)
        self._pending_edit = False
        self._forget_marks()
        self._changed()
        self.pose = self.pose_at(self.frame)

    def rescue(self) -> Path:
        """Write the keys to a new file beside the session's file (or in the temp folder):
        ``NAME.unsaved-YYYYmmdd-HHMMSS.humocap.json``.  Used at exit when the autosave
        failed; written even if :func:`humocap.io.keyframes.load` would refuse it."""
        with self._lock:
            try:
                text = keyframes.dumps(self.keys)
            except HumocapError:
                text = keyframes.dumps(self.keys, check=False)
        base = self.path if self.path is not None else Path("keys.humocap.json")
        stem = base.name[:-len(".humocap.json")] if base.name.endswith(".humocap.json") else base.stem
        name = f"{stem}.unsaved-{time.strftime('%Y%m%d-%H%M%S')}-{os.getpid()}.humocap.json"
        errors = []
        for folder in (base.parent, Path(tempfile.gettempdir())):
            try:
                files.atomic_write_text(folder / name, text, expect=None)
                return folder / name
            except (OSError, HumocapError) as exc:
                errors.append(exc)
        raise errors[-1]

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
        if self._autosaver is None:
            return self.conflict
        return self._autosaver.error

    @property
    def saved_at(self) -> float | None:
        return None if self._autosaver is None else self._autosaver.saved_at

    def close(self) -> None:
        """Write what is pending and stop the autosave thread (re-raises a failed write)."""
        if self._autosaver is not None:
            try:
                self._autosaver.flush()
            finally:
                self._autosaver.close()
                self._autosaver = None
                _OPEN.discard(self)
