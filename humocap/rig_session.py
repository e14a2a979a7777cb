"""Posing one humanoid on several synchronised cameras: the editor's state without UI.

One job: :class:`RigSession`, a :class:`~humocap.session.PoseSession` on a
:class:`~humocap.io.rigkeys.RigKeyframeSet` (a key file of format version 3, with the rig's
cameras and every view's 2D targets).  A target set in any view constrains the one pose:
a drag in a view fits the humanoid to the pinned targets of every view at once
(:func:`humocap.fit.fit_pose` with a list of views), so the model moves in all of them.
Undo, autosave, second-editor detection and reload are the session's, and cover every
view's targets (the key set's snapshots hold them).

Conventions: as :mod:`humocap.io.rigkeys` — the first view is the *reference* (its targets
are the key set's own, what single-view code sees); each view's targets are in that
camera's own pixels at its video's full size, lens distortion included (as recorded).
Frames are the rig's (:class:`humocap.rig.Rig`: the rig's frame ``i`` is frame
``i + offset`` of each view's clip).  A drag always records the key of its frame (a
target belongs to a key), whatever ``auto_key`` says.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np

from . import fit
from .camera import Camera
from .errors import HumocapError
from .fit.views import MultiViewDragFit, MultiViewFit
from .io.rigkeys import RigKeyframeSet
from .session import PoseSession
from .skeleton import forward_kinematics
from .targets import Target, check_uv

__all__ = ["RigSession", "DRAG_TOL", "DRAG_MAX_ITER"]

#: The solver's stop and iteration limit for one pointer move (an interactive update's;
#: the release refits to convergence).
DRAG_TOL = 1e-3
DRAG_MAX_ITER = 10


@dataclass
class _ViewDrag:
    view: str
    point: str
    frame: int
    start: object                       # the pose before the drag (a Pose)
    solver: MultiViewDragFit | None = None


class RigSession(PoseSession):
    """Edit the key frames of one humanoid seen by the cameras of a rig.

    Parameters
    ----------
    keys : RigKeyframeSet
        The keys with the rig (edited in place).
    path, method, auto_key, autosave, stamp
        As for :class:`~humocap.session.PoseSession`.

    Examples
    --------
    >>> import humocap
    >>> from humocap.camera import Camera
    >>> from humocap.io.rigkeys import KeyRig, RigKeyframeSet
    >>> sk = humocap.Skeleton.humanoid(1.75)
    >>> cams = {n: Camera.default(640, 360).look_at([x, 1.0, 3.5], [0, 1.0, 0]) for n, x in (("a", -2), ("b", 2))}
    >>> s = RigSession(RigKeyframeSet(sk, 25, 50, rig=KeyRig.of(cams)), autosave=False)
    >>> s.view_names
    ('a', 'b')
    """

    def __init__(self, keys: RigKeyframeSet, path: str | os.PathLike | None = None, **kwargs):
        if not isinstance(keys, RigKeyframeSet):
            raise HumocapError(f"keys: expected a humocap.io.rigkeys.RigKeyframeSet (a key set with a rig), got "
                               f"{type(keys).__name__}; for one camera use humocap.session.PoseSession")
        if "camera" in kwargs:
            raise HumocapError("camera: a rig session's cameras are its rig's (keys.rig); leave camera out")
        self._view_drag: _ViewDrag | None = None
        super().__init__(keys, path, **kwargs)

    @classmethod
    def open(cls, path: str | os.PathLike, **kwargs) -> RigSession:
        """A session on the rig key file ``path`` (format version 3, read and validated)."""
        from .io import keyframes

        keys, stamp = keyframes.load_stamped(path)
        if not isinstance(keys, RigKeyframeSet):
            raise HumocapError(f"{path}: this key file has no rig (format version {keys_version(path)}); open it "
                               "with humocap.session.PoseSession, or start a rig key set (RigKeyframeSet)")
        return cls(keys, path, stamp=stamp, **kwargs)

    # ------------------------------------------------------------------ reading
    @property
    def view_names(self) -> tuple[str, ...]:
        """The rig's views, the reference first."""
        return tuple(v.name for v in self.keys.rig.views)

    def _view(self, view: object) -> str:
        names = self.view_names
        if view not in names:
            raise HumocapError(f"view: unknown view {view!r}; the rig's views are {', '.join(map(repr, names))}")
        return str(view)

    def view_camera(self, view: str) -> Camera:
        """The calibrated camera of ``view`` (at its video's full size, lens included)."""
        name = self._view(view)
        return next(v.camera for v in self.keys.rig.views if v.name == name)

    def view_targets(self, view: str, frame: int | None = None) -> dict[str, Target]:
        """``view``'s targets on ``frame`` (default the current one): point → Target, in that
        camera's pixels; {} when the frame is not a key."""
        name = self._view(view)
        f = self.frame if frame is None else frame
        with self._lock:
            if f not in self.keys:
                return {}
            return dict(self.keys.view_targets(f).get(name, {}))

    def project(self, view: str, pose=None) -> np.ndarray:
        """Pixels ``(P, 2)`` of every point (joints, then sites) of ``pose`` (default the
        current one) in ``view``'s camera, lens included; NaN behind the camera."""
        cam = self.view_camera(view)
        pose = self.pose if pose is None else pose
        _, tf = forward_kinematics(self.skeleton, pose.root_position, pose.rotations)
        return cam.project(self.skeleton.point_positions(tf))

    def residuals_by_view(self, pose=None) -> dict[str, np.ndarray]:
        """view → ``(P,)`` pixel distance of each point of ``pose`` (default the current one)
        from that view's pinned target on the current frame (NaN without one)."""
        names = self.skeleton.point_names
        out = {}
        for view in self.view_names:
            uv = self.project(view, pose)
            res = np.full(len(names), np.nan)
            for point, t in self.view_targets(view).items():
                if t.pinned:
                    i = names.index(point)
                    res[i] = float(np.hypot(*(uv[i] - t.uv)))
            out[view] = res
        return out

    def rms_by_view(self, pose=None) -> dict[str, float]:
        """view → RMS (px) over its pinned targets on the current frame (NaN: none)."""
        out = {}
        for view, res in self.residuals_by_view(pose).items():
            ok = np.isfinite(res)
            out[view] = float(np.sqrt(np.mean(res[ok] ** 2))) if ok.any() else float("nan")
        return out

    # ------------------------------------------------------------------ fitting
    def _check_in_view(self, view: str, point: str, uv: object) -> tuple[float, float]:
        u, v = check_uv(uv, f"frame {self.frame}, view {view!r}, point {point}")
        cam = self.view_camera(view)
        if not (-0.5 <= u <= cam.width - 0.5 and -0.5 <= v <= cam.height - 0.5):
            raise HumocapError(f"frame {self.frame}, view {view!r}, point {point}: ({u:.1f}, {v:.1f}) is outside "
                               f"that camera's {cam.width}×{cam.height} image; targets are in each view's "
                               "video pixels")
        return u, v

    def _views_for_fit(self, extra: tuple[str, str, tuple[float, float]] | None = None) -> dict:
        """view → (camera, {point: uv}) of the pinned targets of every view on this frame,
        with ``extra`` (view, point, uv) set; views without a target are left out."""
        out = {}
        for view in self.view_names:
            uv = {p: t.uv for p, t in self.view_targets(view).items() if t.pinned}
            if extra is not None and extra[0] == view:
                uv[extra[1]] = extra[2]
            if uv:
                out[view] = (self.view_camera(view), uv)
        return out

    def drag_in(self, view: str, point: str, uv, *, final: bool = False) -> MultiViewFit:
        """Move ``point`` (a joint or site) to ``uv`` (pixels of ``view``'s camera) and fit
        the one pose to every view's pinned targets.

        Call it for every pointer move (``final=False``: the fast update, only :attr:`pose`
        changes) and once on release (``final=True``: the target is set on the key of this
        frame in that view, the pose refitted to convergence, one undo step for the drag).
        Raises :class:`HumocapError` naming the frame, the view and the point for a position
        outside that view's image, not finite, an unknown view or point; the drag goes on
        from where it was.
        """
        with self._lock:
            name = self._view(view)
            point = self._point(point)
            u, v = self._check_in_view(name, point, uv)
            d = self._view_drag
            if d is None or (d.view, d.point, d.frame) != (name, point, self.frame):
                start = self.pose if d is None or d.frame != self.frame else d.start
                d = self._view_drag = _ViewDrag(name, point, self.frame, start)
            views = self._views_for_fit((name, point, (u, v)))
            if not final:
                if d.solver is None:
                    d.solver = MultiViewDragFit(self.skeleton, views, init=d.start, tol=DRAG_TOL,
                                                    max_iter=DRAG_MAX_ITER)
                result = d.solver.move(name, point, (u, v))
                self.pose = result.pose
                return result
            result = fit.fit_pose(self.skeleton, views, None, init=self.pose, flips="keep")
            self._view_drag = None
            self._drag = None
            self._checkpoint(("view-drag", name, point, self.frame), merge=False)
            self.pose = result.pose
            self.keys.set(self.frame, result.pose)
            self.keys.set_view_target(self.frame, name, point, (u, v))
            self._pending_edit = False
            self._changed()
            return result

    def refit_views(self) -> MultiViewFit:
        """Fit the current pose to every view's pinned targets on this frame, as a drag's
        release does; one undo step.  E.g. after a slider move or unpinning a target."""
        with self._lock:
            views = self._views_for_fit()
            if not views:
                raise HumocapError(f"frame {self.frame}: no view has a pinned target to fit")
            result = fit.fit_pose(self.skeleton, views, None, init=self.pose, flips="keep")
            self._view_drag = None
            self._checkpoint(("view-refit", self.frame), merge=False)
            self.pose = result.pose
            self.keys.set(self.frame, result.pose)
            self._pending_edit = False
            self._changed()
            return result

    def apply_views(self, pose, targets: dict, *, label: str = "propose") -> None:
        """Make ``pose`` this frame's key and ``targets`` (view → {point: (u, v)}, each in its
        camera's pixels) the pinned targets of those views, in one undo step (the views not
        named keep theirs): e.g. a detector's proposal in every view."""
        with self._lock:
            checked = {}
            for view, points in dict(targets).items():
                name = self._view(view)
                checked[name] = {}
                for point, uv in dict(points).items():
                    p = self._point(point)
                    checked[name][p] = Target(*self._check_in_view(name, p, uv), True)
            if np.shape(pose.rotations) != (len(self.skeleton), 4):
                raise HumocapError(f"frame {self.frame}: apply_views: the pose has {np.shape(pose.rotations)[0]} "
                                   f"joints, the session's skeleton {len(self.skeleton)}")
            self._view_drag = None
            self._drag = None
            self._checkpoint((str(label), self.frame), merge=False)
            self.pose = pose
            self.keys.set(self.frame, pose)
            for name, points in checked.items():
                self.keys.set_view_targets(self.frame, name, points)
            self._pending_edit = False
            self._changed()

    def clear_view_target(self, view: str, point: str) -> None:
        """Remove ``point``'s target in ``view`` on the current key; one undo step."""
        with self._lock:
            name, point = self._view(view), self._point(point)
            if point not in self.view_targets(name):
                return
            targets = self.view_targets(name)
            del targets[point]
            self._checkpoint(("view-clear", name, point, self.frame), merge=False)
            self.keys.set_view_targets(self.frame, name, targets)
            self._changed()

    def _forget_marks(self) -> None:
        super()._forget_marks()
        self._view_drag = None


def keys_version(path: str | os.PathLike) -> object:
    """The ``version`` field of the key file at ``path`` (for messages), or "unknown"."""
    import json

    try:
        with open(path, "rb") as f:
            return json.loads(f.read()).get("version", "unknown")
    except (OSError, ValueError, AttributeError):
        return "unknown"
