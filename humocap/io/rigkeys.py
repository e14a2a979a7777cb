"""Key frames posed on a camera rig: the rig as the key file records it, and the keys with
every view's targets.

One job: the in-memory form of a key file with a rig (format version 3,
:mod:`humocap.io.keyframes`): :class:`RigView` (one camera: its name, calibrated
:class:`~humocap.camera.Camera`, video reference and frame offset), :class:`KeyRig` (the
views in order) and :class:`RigKeyframeSet`, a :class:`~humocap.motion.KeyframeSet` that
also holds, per key, the 2D targets of every view.

Conventions:

* The **first** view is the *reference*: the key set's own ``camera`` and ``video`` are its
  camera and video (kept equal both ways: setting ``keys.camera`` changes the reference
  view's camera), and the key set's own targets (:meth:`~humocap.motion.KeyframeSet.targets`,
  what single-view code sees) are the reference view's.  The other views' targets are
  :meth:`RigKeyframeSet.view_targets`.  So a single-view reader (the editor, the check
  against the video, ``humocap render``) treats a rig key file as the reference view's.
* Targets are in each view's own camera pixels at its video's full size (as
  :mod:`humocap.targets` says for one view); ``pinned`` as there.
* Offsets as :class:`humocap.rig.Rig`'s: the rig's frame ``i`` is frame ``i + offset`` of the
  view's clip, whole frames >= 0; the key set's frames are the rig's.
* Video references are JSON objects, ``{"path": ..., "fingerprint": ...}`` as the editor
  writes them (:attr:`humocap.video.VideoSource.fingerprint`), or None.

:meth:`humocap.rig.Rig.key_rig` makes a :class:`KeyRig` from an open rig, and
:meth:`humocap.rig.Rig.from_key_rig` reopens the videos of one.
"""

from __future__ import annotations

import copy
import numbers
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt

from ..camera import Camera
from ..errors import HumocapError
from ..motion import MAX_VALUE, KeyframeSet, KeySnapshot, KeyWarning, Pose
from ..targets import KeyTargets, Target, TargetResiduals, check_target, target_residuals

__all__ = ["RigView", "KeyRig", "RigKeyframeSet", "RigSnapshot", "MAX_IMAGE_SIDE", "MAX_OFFSET"]

#: The largest image side (pixels) a rig camera may have (a number beyond it is refused
#: before anything sized by it is allocated).
MAX_IMAGE_SIDE = 1 << 16
#: The largest frame offset (frames) of a view.
MAX_OFFSET = int(MAX_VALUE)


def _name(value: object, where: str) -> str:
    if not isinstance(value, str) or not value:
        raise HumocapError(f"{where}: expected a camera name (a non-empty string), got {value!r}")
    return value


@dataclass(frozen=True)
class RigView:
    """One camera of a rig as a key file records it.

    Parameters
    ----------
    name : str
    camera : Camera
        The calibrated camera, at its video's full size.
    video : dict or None
        The video reference (``{"path": ..., "fingerprint": ...}``), JSON-ready.
    offset : int
        The view's clip frame that is the rig's frame 0 (>= 0).
    """

    name: str
    camera: Camera
    video: dict | None = None
    offset: int = 0

    def __post_init__(self) -> None:
        w = f"rig view {self.name!r}"
        _name(self.name, "rig view name")
        if not isinstance(self.camera, Camera):
            raise HumocapError(f"{w}: camera: expected a humocap.camera.Camera, got {type(self.camera).__name__}")
        if max(self.camera.size) > MAX_IMAGE_SIDE:
            raise HumocapError(f"{w}: camera: an image of {self.camera.width}x{self.camera.height} pixels is "
                               f"larger than humocap handles (at most {MAX_IMAGE_SIDE} a side)")
        if self.video is not None and not isinstance(self.video, dict):
            raise HumocapError(f"{w}: video: expected a dict (path, fingerprint) or None, got "
                               f"{type(self.video).__name__}")
        off = self.offset
        if isinstance(off, (bool, np.bool_)) or not isinstance(off, (numbers.Integral, np.integer)) \
                or not 0 <= off <= MAX_OFFSET:
            raise HumocapError(f"{w}: offset: expected a whole number of frames from 0 to {MAX_OFFSET}, got {off!r}")
        object.__setattr__(self, "offset", int(off))
        if self.video is not None:
            object.__setattr__(self, "video", copy.deepcopy(self.video))

    def to_dict(self) -> dict[str, Any]:
        """The JSON-ready entry of ``rig.cameras`` in the key file."""
        return {"name": self.name, "camera": self.camera.to_dict(),
                "video": None if self.video is None else copy.deepcopy(self.video), "offset": self.offset}


@dataclass(frozen=True)
class KeyRig:
    """The cameras a set of keys was posed on, in order (the first is the reference).

    Parameters
    ----------
    views : iterable of RigView
        At least one, names unique.
    calibration : str or None
        Where the cameras came from (e.g. the calibration file's path), informative: the
        key file keeps the cameras themselves and never rereads it.
    """

    views: tuple[RigView, ...]
    calibration: str | None = None

    def __post_init__(self) -> None:
        views = tuple(self.views) if isinstance(self.views, Iterable) else self.views
        if not isinstance(views, tuple) or not views or not all(isinstance(v, RigView) for v in views):
            raise HumocapError("views: expected one or more RigView")
        names = [v.name for v in views]
        twice = sorted({n for n in names if names.count(n) > 1})
        if twice:
            raise HumocapError(f"views: two cameras are named {twice[0]!r}")
        if self.calibration is not None and not isinstance(self.calibration, str):
            raise HumocapError(f"calibration: expected a string or None, got {type(self.calibration).__name__}")
        object.__setattr__(self, "views", views)

    @classmethod
    def of(cls, cameras: Mapping[str, Camera], videos: Mapping[str, dict | None] | None = None,
           offsets: Mapping[str, int] | None = None, calibration: str | None = None) -> KeyRig:
        """The rig of ``cameras`` (name → Camera, in order), with optional per-camera video
        references and offsets (names not among the cameras are refused)."""
        if not isinstance(cameras, Mapping) or not cameras:
            raise HumocapError("cameras: expected a non-empty dict of camera name to Camera")
        for what, extra in (("videos", videos), ("offsets", offsets)):
            unknown = [n for n in (extra or {}) if n not in cameras]
            if unknown:
                raise HumocapError(f"{what}: {unknown[0]!r} is not one of the cameras ({', '.join(cameras)})")
        return cls(tuple(RigView(n, c, (videos or {}).get(n), (offsets or {}).get(n, 0))
                         for n, c in cameras.items()), calibration)

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(v.name for v in self.views)

    @property
    def reference(self) -> str:
        """The first camera's name: the view of the key set's own camera and targets."""
        return self.views[0].name

    @property
    def cameras(self) -> dict[str, Camera]:
        return {v.name: v.camera for v in self.views}

    @property
    def videos(self) -> dict[str, dict | None]:
        return {v.name: copy.deepcopy(v.video) for v in self.views}

    @property
    def offsets(self) -> dict[str, int]:
        return {v.name: v.offset for v in self.views}

    def view(self, name: str) -> RigView:
        for v in self.views:
            if v.name == name:
                return v
        raise HumocapError(f"camera: {name!r} is not one of the rig's cameras ({', '.join(self.names)})")

    def replaced(self, name: str, **changes: Any) -> KeyRig:
        """The same rig with view ``name``'s ``camera``, ``video`` or ``offset`` changed."""
        self.view(name)
        return KeyRig(tuple(RigView(v.name, changes.get("camera", v.camera), changes.get("video", v.video),
                                    changes.get("offset", v.offset)) if v.name == name else v
                            for v in self.views), self.calibration)

    def to_dict(self) -> dict[str, Any]:
        """The JSON-ready ``rig`` field of the key file."""
        return {"calibration": self.calibration, "cameras": [v.to_dict() for v in self.views]}

    def __len__(self) -> int:
        return len(self.views)


@dataclass(frozen=True, eq=False)
class RigSnapshot(KeySnapshot):
    """A :class:`~humocap.motion.KeySnapshot` of a :class:`RigKeyframeSet`, with the other
    views' targets: ``views`` as ``(frame, {camera: {point: Target}})`` pairs."""

    views: tuple[tuple[int, dict[str, dict[str, Target]]], ...] = ()

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, KeySnapshot):
            return NotImplemented
        return KeySnapshot.__eq__(self, other) is True and self.views == getattr(other, "views", ())

    __hash__ = None


@dataclass(eq=False)
class RigKeyframeSet(KeyframeSet):
    """A :class:`~humocap.motion.KeyframeSet` posed on a rig: ``rig`` (a :class:`KeyRig`)
    and per key the targets of every view (see the module's conventions: the reference
    view's targets are the key set's own).

    ``camera`` and ``video`` may be left out: they are the reference view's.  Given, they
    must be it.  Removing a key drops every view's targets, moving it moves them, a new
    pose keeps them; :meth:`snapshot` / :meth:`restore` (undo) and :meth:`same_key` /
    :meth:`take` (a merge) cover them.

    Examples
    --------
    >>> import humocap
    >>> from humocap.camera import Camera
    >>> sk = humocap.Skeleton.humanoid(1.75)
    >>> cams = {n: Camera.default(640, 360).look_at([x, 1.2, 3.0], [0, 1, 0]) for n, x in (("a", -1), ("b", 1))}
    >>> keys = RigKeyframeSet(sk, 25, 100, rig=KeyRig.of(cams))
    >>> keys.set(10, humocap.Pose.rest(sk))
    >>> keys.set_view_target(10, "b", "l_wrist", (300.0, 200.0))
    >>> keys.set_view_target(10, "a", "l_wrist", (340.0, 201.5))   # the reference view: keys.targets(10)
    >>> sorted(keys.view_targets(10)), keys.targets(10)["l_wrist"].u
    (['a', 'b'], 340.0)
    """

    rig: KeyRig = None  # type: ignore[assignment]   # required: checked in __post_init__
    _views: dict[int, dict[str, dict[str, Target]]] = field(default_factory=dict, repr=False)

    def __post_init__(self) -> None:
        if not isinstance(self.rig, KeyRig):
            raise HumocapError(f"rig: expected a humocap.io.rigkeys.KeyRig, got {type(self.rig).__name__}")
        super().__post_init__()
        ref = self.rig.views[0]
        if self.camera is None:
            object.__setattr__(self, "camera", ref.camera.to_dict())
        elif _camera_of(self.camera, "camera") != ref.camera:
            raise HumocapError(f"camera: differs from the rig's reference camera {ref.name!r}; a rig key set's "
                               "camera is its first view's (leave it out)")
        if self.video is None:
            object.__setattr__(self, "video", copy.deepcopy(ref.video))
        elif ref.video is not None and self.video != ref.video:
            raise HumocapError(f"video: differs from the rig's reference view {ref.name!r}'s video; leave it out")
        else:
            object.__setattr__(self, "rig", self.rig.replaced(ref.name, video=self.video))
        views, self._views = dict(self._views), {}
        for f, per_view in views.items():
            for name, targets in per_view.items():
                self.set_view_targets(f, name, targets)

    def __setattr__(self, name: str, value: object) -> None:
        rig = self.__dict__.get("rig")
        if isinstance(rig, KeyRig) and "_views" in self.__dict__:        # after __init__: keep both in step
            ref = rig.reference
            if name == "camera":
                value = _camera_of(value, "camera").to_dict()
                object.__setattr__(self, "rig", rig.replaced(ref, camera=Camera.from_dict(value)))
            elif name == "video":
                if value is not None and not isinstance(value, dict):
                    raise HumocapError(f"video: expected a dict or None, got {type(value).__name__}")
                object.__setattr__(self, "rig", rig.replaced(ref, video=value))
            elif name == "rig":
                value = self._checked_rig(value)
                super().__setattr__("camera", value.views[0].camera.to_dict())
                super().__setattr__("video", copy.deepcopy(value.views[0].video))
        super().__setattr__(name, value)

    def _checked_rig(self, rig: object) -> KeyRig:
        if not isinstance(rig, KeyRig):
            raise HumocapError(f"rig: expected a humocap.io.rigkeys.KeyRig, got {type(rig).__name__}")
        if rig.names != self.rig.names:
            raise HumocapError(f"rig: expected the cameras {', '.join(self.rig.names)} in that order (the keys' "
                               f"targets are theirs), got {', '.join(rig.names)}")
        return rig

    @classmethod
    def from_keys(cls, keys: KeyframeSet, rig: KeyRig) -> RigKeyframeSet:
        """``keys`` (a single-view set) posed on ``rig``: the same poses, its targets and
        branches become the reference view's, its camera and video the rig's first."""
        if not isinstance(keys, KeyframeSet):
            raise HumocapError(f"keys: expected a KeyframeSet, got {type(keys).__name__}")
        out = cls(keys.skeleton, keys.fps, keys.n_frames, notes=keys.notes,
                  editor=copy.deepcopy(keys.editor), rig=rig)
        out.update(keys.items())
        for f in keys.frames:
            out.set_targets(f, keys.targets(f))
            out.set_branches(f, keys.branches(f))
        if isinstance(keys, RigKeyframeSet) and keys.rig.names == rig.names:
            out._views = {f: dict(v) for f, v in keys._views.items()}
        return out

    # --------------------------------------------------------------- the views' targets
    def _view(self, camera: object) -> str:
        if not isinstance(camera, str) or camera not in self.rig.names:
            raise HumocapError(f"camera: {camera!r} is not one of the rig's cameras ({', '.join(self.rig.names)})")
        return camera

    def view_targets(self, frame: int, camera: str | None = None) -> dict:
        """The targets of the key at ``frame`` in view ``camera`` (point → Target; ``{}`` if
        none), or with ``camera=None`` every view that has any: camera → point → Target
        (the reference view's are :meth:`targets`)."""
        if camera is None:
            out = {name: self.view_targets(frame, name) for name in self.rig.names}
            return {name: t for name, t in out.items() if t}
        if self._view(camera) == self.rig.reference:
            return self.targets(frame)
        return dict(self._views.get(frame, {}).get(camera, {}))

    def set_view_target(self, frame: int, camera: str, point: str, uv: npt.ArrayLike | Target | None, *,
                        pinned: bool = True) -> None:
        """Set (``uv=None``: clear) ``point``'s target on the key at ``frame`` in view
        ``camera`` (its pixels at its video's full size), as :meth:`set_target` does for the
        reference view."""
        if self._view(camera) == self.rig.reference:
            self.set_target(frame, point, uv, pinned=pinned)
            return
        f = self._keyed(frame, "a target")
        targets = self.view_targets(f, camera)
        if uv is None:
            targets.pop(point, None)
        else:
            name, target = check_target(self.skeleton, point, uv, f"frame {f}, camera {camera}", pinned)
            targets[name] = target
        self._put_view(f, camera, targets)

    def set_view_targets(self, frame: int, camera: str, targets: Mapping[str, Any] | None) -> None:
        """Replace every target of the key at ``frame`` in view ``camera`` (point → Target or
        ``(u, v)``, pinned; None or ``{}`` clears): all or none."""
        if self._view(camera) == self.rig.reference:
            self.set_targets(frame, targets)
            return
        f = self._keyed(frame, "a target")
        if targets is not None and not isinstance(targets, Mapping):
            raise HumocapError(f"frame {f}, camera {camera}: expected targets as a mapping of point name → "
                               f"(u, v) or Target, got {type(targets).__name__}")
        checked = dict(check_target(self.skeleton, p, v, f"frame {f}, camera {camera}")
                       for p, v in (targets or {}).items())
        self._put_view(f, camera, checked)

    def _put_view(self, frame: int, camera: str, targets: dict[str, Target]) -> None:
        per_view = dict(self._views.get(frame, {}))             # never changed in place: snapshots share it
        if targets:
            per_view[camera] = targets
        else:
            per_view.pop(camera, None)
        if per_view:
            self._views[frame] = per_view
        else:
            self._views.pop(frame, None)

    def views_for_fit(self, frame: int, *,
                      pinned_only: bool = True) -> list[tuple[Camera, dict[str, tuple[float, float]]]]:
        """The key at ``frame``'s targets as ``fit_pose``'s multi-view input: one
        ``(camera, {point: (u, v)})`` per view with (pinned) targets, in the rig's order."""
        out = []
        for view in self.rig.views:
            uv = {p: t.uv for p, t in self.view_targets(frame, view.name).items() if t.pinned or not pinned_only}
            if uv:
                out.append((view.camera, uv))
        return out

    def view_residuals(self, frame: int, pose: Pose | None = None) -> dict[str, TargetResiduals]:
        """How far ``pose`` (default the key's) projects from the key at ``frame``'s targets,
        in every view that has targets (:func:`humocap.targets.target_residuals` through
        each view's camera)."""
        f = self._keyed(frame, "residuals")
        pose = self[f] if pose is None else pose
        out = {}
        for view in self.rig.views:
            targets = self.view_targets(f, view.name)
            if targets:
                out[view.name] = target_residuals(self.skeleton, view.camera, pose, targets)
        return out

    def check(self, video_frames: int | None = None, *, residual_px: float = 8.0,
              camera: Camera | None = None) -> list[KeyWarning]:
        """:meth:`KeyframeSet.check`, and ``"high_residual"`` for every view: a key whose
        pose projects farther than ``residual_px`` (RMS) from its pinned targets in a view
        other than the reference (whose targets the base check covers) is reported with
        that camera's name."""
        out = super().check(video_frames, residual_px=residual_px, camera=camera)
        for f in sorted(self._views):
            for name, res in self.view_residuals(f).items():
                if name == self.rig.reference or not res.rms_px > residual_px:
                    continue
                worst = res.worst(3)
                n = int(res.pinned.sum())
                out.append(KeyWarning(
                    "high_residual", f"frame {f}, camera {name}: the pose is {res.rms_px:.1f} px RMS from its {n} "
                    f"pinned target{'s' if n != 1 else ''} in that view (more than {residual_px:g} px); worst: "
                    + ", ".join(f"{p} {d:.1f} px" for p, d in worst)
                    + ". Drag those points again in that view, unpin a wrong target, or refit.", f, worst[0][0]))
        out.sort(key=lambda w: w.frame)
        return out

    # --------------------------------------------------------------- keys, undo, merge
    def remove(self, frame: int):
        pose = super().remove(frame)
        self._views.pop(frame, None)
        return pose

    def move(self, frame: int, to: int) -> None:
        super().move(frame, to)
        if to != frame and frame in self._views:
            self._views[int(to)] = self._views.pop(frame)

    def snapshot(self) -> RigSnapshot:
        base = super().snapshot()
        return RigSnapshot(base.keys, base.n_frames, base.camera, base.targets, base.branches, base.skeleton,
                           tuple(sorted(self._views.items())))

    def restore(self, snapshot: KeySnapshot) -> None:
        views = dict(getattr(snapshot, "views", ()))
        have = {f for f, _ in snapshot.keys}
        loose = [f for f in views if f not in have]
        if loose:
            raise HumocapError(f"snapshot: it has view targets at frames {loose[:5]} without a key; "
                               "it is not a snapshot of a RigKeyframeSet")
        unknown = sorted({c for per_view in views.values() for c in per_view} - set(self.rig.names[1:]))
        if unknown:
            raise HumocapError(f"snapshot: it has targets in camera {unknown[0]!r}, which this rig's other views "
                               f"({', '.join(self.rig.names[1:]) or 'none'}) do not include")
        if snapshot.camera is not None:
            _camera_of(snapshot.camera, "snapshot.camera")        # before anything changes
        else:
            snapshot = RigSnapshot(snapshot.keys, snapshot.n_frames, self.camera, snapshot.targets,
                                   snapshot.branches, snapshot.skeleton, tuple(views.items()))
        super().restore(snapshot)
        self._views = views

    def same_key(self, frame: int, other: KeyTargets) -> bool:
        """Also the other views' targets (False against a set without a rig that has
        none where this one has some)."""
        theirs = other._views.get(frame, {}) if isinstance(other, RigKeyframeSet) else {}
        return super().same_key(frame, other) and self._views.get(frame, {}) == theirs

    def take(self, other: KeyTargets, frames: Iterable[int]) -> None:
        """As :meth:`KeyframeSet.take`, with every view's targets; ``other`` must have the
        same cameras (or no rig: the taken keys then have only reference targets)."""
        if isinstance(other, RigKeyframeSet) and other.rig.names != self.rig.names:
            raise HumocapError(f"other: its rig has the cameras {', '.join(other.rig.names)}, this one "
                               f"{', '.join(self.rig.names)}: their targets cannot be merged")
        frames = list(frames)
        super().take(other, frames)
        for f in frames:
            views = other._views.get(f) if isinstance(other, RigKeyframeSet) else None
            if views:
                self._views[int(f)] = dict(views)
            else:
                self._views.pop(int(f), None)

    def marks_of_views(self) -> dict[int, dict[str, dict[str, Target]]]:
        """Every key's targets in the views other than the reference: frame → camera →
        point → Target (what the key file's ``views`` fields hold)."""
        return {f: {c: dict(t) for c, t in v.items()} for f, v in sorted(self._views.items())}


def _camera_of(value: object, where: str) -> Camera:
    """The camera a rig key set's ``camera`` dict describes (it must be one)."""
    if isinstance(value, Camera):
        return value
    try:
        return Camera.from_dict(value)  # type: ignore[arg-type]
    except HumocapError as exc:
        raise HumocapError(f"{where}: a rig key set's camera must be a Camera's dict (Camera.to_dict()): {exc}") \
            from None

