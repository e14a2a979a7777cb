"""Assisted posing in a session: drag a joint or a site on the frame and the humanoid follows.

One job: the editing model of issue 10 that :class:`humocap.session.PoseSession` mixes in
(:class:`AssistedPosing`), so that the editor only forwards canvas events and everything
is testable without a browser.  The math is :mod:`humocap.fit`'s; the targets are
:mod:`humocap.targets`'.

Conventions: targets, drags and residuals are in the pixels of the session's
:attr:`~AssistedPosing.camera`: the key file's camera, at the **video's full resolution**
(a view that shows a smaller copy converts its pointer positions first, with
:func:`humocap.targets.scale_pixels`).  A drag:

* ``drag(point, uv)`` while the pointer moves: the pose follows, fitted to the key's
  pinned targets plus this point at ``uv``, started from (and held towards) the pose
  before the drag, on the same depth branches (``flips="keep"``, loose tolerance: the
  fast path).  Only :attr:`pose` changes: no key, no undo step, no autosave yet.
* ``drag(point, uv, final=True)`` on release: the point's target is set (pinned) on the
  key, the key is made by the auto-key rules, and the pose is refitted from the pose at
  the release with the neighbouring keys deciding the depth branches, the key's pinned
  branches kept and the alternatives ranked.  The whole drag is one undo step.

``apply_pose(pose, targets=...)`` makes a whole pose (e.g. a detector's proposal) the key,
its landmarks the key's pinned targets, in one undo step.

With ``auto_key`` off, target and branch edits stay pending with the pose until
``set_key`` (moving to another frame discards them), as pose edits do.
"""

from __future__ import annotations

import threading
from collections.abc import Hashable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from . import fit
from .camera import Camera
from .errors import HumocapError
from .motion import KeyframeSet, Pose
from .targets import Target, TargetResiduals, check_branch, check_point, check_uv, target_residuals

__all__ = ["AssistedPosing", "DRAG_TOL", "DRAG_MAX_ITER", "RESTART_PX", "RESTART_TARGETS"]

#: Relative cost decrease at which a fit during a drag stops (the fast path).
DRAG_TOL = 1e-3
#: Solver iterations per stage of a fit during a drag.  The release refits in full, so a
#: move only has to put the point under the pointer: the browser test's moves (a quarter
#: of the way to the landmark each) never met DRAG_TOL and always ran every iteration; at
#: 10 instead of 30 a move costs 2.7x less CPU (11.8 vs 31.5 ms, loaded machine) and the
#: dragged point ends within 0.2 px of the pointer (benchmarks/RESULTS.md, "handle drag
#: latency, profiled").
DRAG_MAX_ITER = 10
#: A release whose fit stays further than this from its targets (RMS px), with at least
#: RESTART_TARGETS of them, is fitted again from the default start, and the closer fit kept
#: (:func:`humocap.fit.release_fit`, whose numbers these are).
RESTART_PX = fit.solve.RESTART_PX
RESTART_TARGETS = fit.solve.RESTART_TARGETS


@dataclass
class _Drag:
    point: str
    frame: int
    start: Pose                     # the pose before the drag: the fit's start and prior
    solver: fit.DragFit | None = None   # the moves' fit, its problem kept between pointer moves


class AssistedPosing:
    """Targets, drags, depth flips and residuals of a :class:`~humocap.session.PoseSession`.

    The host provides ``keys``, ``frame``, ``pose``, ``skeleton``, ``auto_key``, ``_lock``,
    ``_pending_edit``, ``previous_key``/``next_key``, ``_checkpoint(group, merge)`` and
    ``_changed()``, and calls :meth:`_init_posing` once, :meth:`_commit_marks` after it
    records a key and :meth:`_forget_marks` when the frame or the keys are replaced.
    """

    if TYPE_CHECKING:
        keys: KeyframeSet
        frame: int
        pose: Pose
        auto_key: bool
        _lock: threading.RLock
        _pending_edit: bool

        @property
        def skeleton(self) -> Any: ...

        def previous_key(self) -> int | None: ...

        def next_key(self) -> int | None: ...

        def _checkpoint(self, group: Hashable, merge: bool) -> None: ...

        def _changed(self) -> None: ...

    _drag: _Drag | None

    def _end_drag(self) -> None:
        """Another edit: a drag not released yet ends (its next move starts a new one)."""
        self._drag = None

    def _init_posing(self, camera: Camera | None) -> None:
        if camera is not None and not isinstance(camera, Camera):
            raise HumocapError(f"camera: expected a humocap.camera.Camera, got {type(camera).__name__}")
        self._default_camera = camera
        self._camera_memo: tuple[str, Camera] | None = None
        self._marks: tuple[dict[str, Target], dict[str, str]] | None = None   # pending (auto_key off)
        self._drag = None
        # the last fit and the ranked alternatives, with the frame, pose and targets they are of
        self._fit: tuple[tuple, fit.PoseFit] | None = None
        self._alternatives: tuple[tuple, dict] | None = None

    # ------------------------------------------------------------------ reading
    @property
    def camera(self) -> Camera:
        """The camera the targets are in: the key file's (``keys.camera``, full video size),
        else the ``camera=`` the session was made with."""
        d = self.keys.camera
        if d is None:
            if self._default_camera is None:
                raise HumocapError("camera: this session has none: the key file has no camera and none was "
                                   "given (PoseSession(camera=...) or set_camera(Camera.to_dict()))")
            return self._default_camera
        key = repr(d)
        if self._camera_memo is None or self._camera_memo[0] != key:
            try:
                self._camera_memo = (key, Camera.from_dict(d))
            except HumocapError as exc:
                raise HumocapError(f"camera: the key file's camera is not usable: {exc}") from None
        return self._camera_memo[1]

    @property
    def targets(self) -> dict[str, Target]:
        """The current frame's targets (point → :class:`~humocap.targets.Target`): the
        key's, or those pending with the pose (``auto_key`` off)."""
        with self._lock:
            if self._marks is not None:
                return dict(self._marks[0])
            return self.keys.targets(self.frame) if self.frame in self.keys else {}

    @property
    def branches(self) -> dict[str, str]:
        """The current frame's pinned depth branches (limb → ``"near"``/``"far"``)."""
        with self._lock:
            if self._marks is not None:
                return dict(self._marks[1])
            return self.keys.branches(self.frame) if self.frame in self.keys else {}

    @property
    def dragging(self) -> str | None:
        """The point being dragged (between the first :meth:`drag` and its release), or None."""
        return None if self._drag is None else self._drag.point

    @property
    def last_fit(self) -> fit.PoseFit | None:
        """The newest fit (a drag's or :meth:`refit`'s) since the frame or the keys were last
        replaced (moving, undo, redo, reload), or None."""
        f = self._fit
        return f[1] if f is not None and f[0][0] == self.frame else None

    def residuals(self) -> TargetResiduals:
        """How far the current pose projects from the current frame's targets: per point
        (px, and mm at the point's depth), RMS over the pinned ones.  After a slider move it
        shows what the move did to the fit."""
        with self._lock:
            return target_residuals(self.skeleton, self.camera, self.pose, self.targets)

    def alternatives(self) -> dict[str, list[fit.DepthAlternative]]:
        """The depth alternatives of the current pose: limb → its two
        :class:`~humocap.fit.DepthAlternative`, best first (the last fit's when it made this
        pose, else ranked now with the neighbouring keys); ``{}`` without pinned targets."""
        with self._lock:
            uv = self._pinned_uv()
            now = self._state(uv)
            last, ranked = self._fit, self._alternatives
            if last is not None and last[1].alternatives and _same_state(last[0], now):
                return last[1].alternatives
            if ranked is not None and _same_state(ranked[0], now):
                return ranked[1]
            neighbours, times = self._neighbours()
            alts = {} if not uv else fit.depth_alternatives(
                self.skeleton, self.camera, self.pose, uv, neighbours=neighbours, neighbour_times=times)
            self._alternatives = (now, alts)
            return alts

    # ------------------------------------------------------------------ targets
    def _check_inside(self, point: str, uv: object) -> tuple[float, float]:
        u, v = check_uv(uv, f"frame {self.frame}, point {point}")
        cam = self.camera
        if not (-0.5 <= u <= cam.width - 0.5 and -0.5 <= v <= cam.height - 0.5):
            raise HumocapError(f"frame {self.frame}, point {point}: ({u:.1f}, {v:.1f}) is outside the "
                               f"{cam.width}×{cam.height} image of the camera (u in -0.5..{cam.width - 0.5}, "
                               f"v in -0.5..{cam.height - 0.5}); targets are in the video's pixels")
        return u, v

    def _point(self, point: object) -> str:
        return check_point(self.skeleton, point, f"frame {self.frame}")

    def set_target(self, point: str, uv, *, pinned: bool = True) -> None:
        """Set the target of ``point`` on the current key (making the key by the auto-key
        rules); one undo step.  The pose does not move (see :meth:`refit`)."""
        with self._lock:
            name = self._point(point)
            u, v = self._check_inside(name, uv)
            targets = self.targets
            targets[name] = Target(u, v, pinned)
            self._set_marks(targets, self.branches, ("target", name))

    def pin(self, point: str) -> None:
        """Let the fit use ``point``'s target again (one undo step)."""
        self._set_pinned(point, True)

    def unpin(self, point: str) -> None:
        """Keep ``point``'s target (shown) but leave it out of the fit (one undo step)."""
        self._set_pinned(point, False)

    def _set_pinned(self, point: str, pinned: bool) -> None:
        with self._lock:
            name = self._point(point)
            targets = self.targets
            if name not in targets:
                raise HumocapError(f"frame {self.frame}, point {name}: there is no target to "
                                   f"{'pin' if pinned else 'unpin'}")
            if targets[name].pinned == pinned:
                return
            targets[name] = Target(targets[name].u, targets[name].v, pinned)
            self._set_marks(targets, self.branches, ("pin", name))

    def clear_target(self, point: str) -> None:
        """Remove ``point``'s target (one undo step; nothing happens if it has none)."""
        with self._lock:
            name = self._point(point)
            targets = self.targets
            if targets.pop(name, None) is not None:
                self._set_marks(targets, self.branches, ("clear", name))

    def clear_targets(self) -> None:
        """Remove every target of the current frame (one undo step)."""
        with self._lock:
            if self.targets:
                self._set_marks({}, self.branches, ("clear",))

    def set_branch(self, limb: str, side: str | None) -> None:
        """Pin (``"near"``/``"far"``) or unpin (None) a limb's depth branch without moving it."""
        with self._lock:
            limb, side = check_branch(self.skeleton, limb, side, f"frame {self.frame}")
            branches = self.branches
            if side is None:
                branches.pop(limb, None)
            else:
                branches[limb] = side
            self._set_marks(self.targets, branches, ("branch", limb))

    # ------------------------------------------------------------------ fitting
    def drag(self, point: str, uv, *, final: bool = False) -> fit.PoseFit:
        """Move ``point`` (a joint or site) to ``uv`` (pixels of :attr:`camera`) and fit.

        Call it for every pointer move (``final=False``: the fast fit, only :attr:`pose`
        changes) and once on release (``final=True``: the target is set on the key and the
        pose refitted with the neighbouring keys; one undo step for the whole drag).
        Raises :class:`HumocapError` naming the frame and the point for a position outside
        the image or not finite, or an unknown point; the drag then goes on from where it was.
        """
        with self._lock:
            name = self._point(point)
            u, v = self._check_inside(name, uv)
            d = self._drag
            if d is None or d.point != name or d.frame != self.frame:
                start = self.pose if d is None or d.frame != self.frame else d.start   # another point: restart
                d = self._drag = _Drag(name, self.frame, start)
            uv_fit = {p: t.uv for p, t in self.targets.items() if t.pinned and p != name}
            uv_fit[name] = (u, v)
            if not final:
                if d.solver is None:        # the first move: checks and the solver's problem, once
                    d.solver = fit.DragFit(self.skeleton, self.camera, uv_fit, init=d.start, tol=DRAG_TOL,
                                           max_iter=DRAG_MAX_ITER)
                result = d.solver.move(name, (u, v))
                self.pose = result.pose
                self._fit = (self._state(uv_fit), result)
                return result
            # from the pose at the release (the last move's fit, held towards the start): 2-3x
            # faster than from the start, and what the user saw
            result = self._full_fit(uv_fit, self.pose)
            self._drag = None
            targets = self.targets
            targets[name] = Target(u, v, True)
            self._set_marks(targets, self.branches, ("drag", name), pose=result.pose)
            self._fit = (self._state(uv_fit), result)
            return result

    def cancel_drag(self) -> None:
        """Abandon a drag before its release: the pose returns to where it was."""
        with self._lock:
            if self._drag is not None and self._drag.frame == self.frame:
                self.pose = self._drag.start
            self._drag = None

    def refit(self) -> fit.PoseFit:
        """Fit the current pose to the current frame's pinned targets, as a drag's release
        does (neighbouring keys, pinned branches, alternatives); one undo step.  E.g. after
        pinning or unpinning a target, or a slider move."""
        with self._lock:
            uv = self._pinned_uv()
            if not uv:
                raise HumocapError(f"frame {self.frame}: there are no pinned targets to fit")
            self._drag = None
            result = self._full_fit(uv, self.pose)
            self._set_marks(self.targets, self.branches, ("refit",), pose=result.pose)
            self._fit = (self._state(uv), result)
            return result

    def apply_pose(self, pose: Pose, *, label: str = "propose",
                   targets: dict[str, tuple[float, float]] | None = None, frame: int | None = None) -> Pose:
        """Make ``pose`` the current frame's key in one undo step, autosaved, as a drag's
        release does: e.g. a detector's proposal (:func:`humocap.detect.propose`).

        The key is made whatever ``auto_key`` says (applying a pose is asking for a key).
        ``targets`` (point → ``(u, v)``, pixels of :attr:`camera`): the key's targets become
        these, pinned (the proposal's landmarks: its handles stay editable, a drag refits
        against the others); None keeps the key's targets.  ``label`` names the undo step.
        ``frame``: the frame the pose is of (e.g. a proposal computed in the background): if
        another frame is current by now, nothing changes and HumocapError says so.
        """
        with self._lock:
            if frame is not None and frame != self.frame:
                raise HumocapError(f"frame {frame}: the pose is of frame {frame}, but frame {self.frame} is "
                                   "current now; nothing was applied (go back and try again)")
            if not isinstance(pose, Pose):
                raise HumocapError(f"frame {self.frame}: apply_pose: expected a Pose, got {type(pose).__name__}")
            n = len(self.skeleton)
            if np.shape(pose.rotations) != (n, 4):
                raise HumocapError(f"frame {self.frame}: apply_pose: the pose has {np.shape(pose.rotations)[0]} "
                                   f"joints, the session's skeleton {n}")
            marks = None
            if targets is not None:
                marks = {}
                for point, uv in dict(targets).items():
                    name = self._point(point)
                    marks[name] = Target(*self._check_inside(name, uv), True)
            self._drag = None
            self._checkpoint((str(label), self.frame), merge=False)
            self.pose = pose
            self.keys.set(self.frame, pose)
            self._commit_marks()                  # pending marks (auto_key off) go with the key
            if marks is not None:
                self.keys.set_targets(self.frame, marks)
            self._pending_edit = False
            self._fit = None
            self._changed()
            return self.pose

    def flip(self, limb: str) -> Pose:
        """Put ``limb`` on its other depth branch (its joints keep their pixels) and pin that
        branch on the key; one undo step.  Returns the new pose."""
        with self._lock:
            limb, _ = check_branch(self.skeleton, limb, None, f"frame {self.frame}")
            cam = self.camera
            self._drag = None
            try:
                pose = fit.flip(self.pose, limb, self.skeleton, cam)
            except HumocapError as exc:
                raise HumocapError(f"frame {self.frame}: {exc}") from None
            branches = self.branches
            branches[limb] = fit.branch(self.skeleton, cam, pose, limb)
            self._set_marks(self.targets, branches, ("flip", limb), pose=pose)
            return pose

    def _pinned_uv(self) -> dict[str, tuple[float, float]]:
        return {p: t.uv for p, t in self.targets.items() if t.pinned}

    def _state(self, uv: dict) -> tuple:
        """What a fit or a ranking is of: the frame, the pose (by identity) and the targets."""
        return self.frame, self.pose, uv

    def _neighbours(self) -> tuple[list[Pose] | None, list[float] | None]:
        """The keys before and after this frame, and their times relative to it (seconds):
        the depth branches are ranked against the in-between they imply here."""
        frames = [f for f in (self.previous_key(), self.next_key()) if f is not None]
        if not frames:
            return None, None
        return [self.keys[f] for f in frames], [(f - self.frame) / self.keys.fps for f in frames]

    def _full_fit(self, uv: dict, init: Pose) -> fit.PoseFit:
        (neighbours, times), pinned = self._neighbours(), self.branches or None
        return fit.release_fit(self.skeleton, self.camera, uv, init=init, neighbours=neighbours,
                               neighbour_times=times, pinned=pinned)

    # ------------------------------------------------------------------ recording
    def _set_marks(self, targets: dict[str, Target], branches: dict[str, str], group: tuple,
                   pose: Pose | None = None) -> None:
        """One undo step: the current frame's targets and branches (and pose) become these;
        recorded on the key with ``auto_key`` (making it), else pending with the pose."""
        self._checkpoint(group + (self.frame,), merge=False)
        if pose is not None:
            self.pose = pose
        if not self.auto_key:
            self._marks = (targets, branches)
            self._pending_edit = True
            return
        if pose is not None or self.frame not in self.keys:
            self.keys.set(self.frame, self.pose)
        self.keys.set_targets(self.frame, targets)
        self.keys.set_branches(self.frame, branches)
        self._pending_edit = False
        self._changed()

    def _commit_marks(self) -> None:
        """After the host recorded the current pose as the key: the pending marks go with it."""
        if self._marks is not None:
            self.keys.set_targets(self.frame, self._marks[0])
            self.keys.set_branches(self.frame, self._marks[1])
            self._marks = None

    def _forget_marks(self) -> None:
        """The frame or the keys were replaced: pending marks, a drag in progress and the
        last fit go."""
        self._marks = None
        self._drag = None
        self._fit = None


def _same_state(a: tuple, b: tuple) -> bool:
    return a[0] == b[0] and a[1] is b[1] and a[2] == b[2]
