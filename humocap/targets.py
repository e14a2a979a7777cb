"""2D targets on key frames: where the user dropped a joint or a site on the video frame.

One job: the target value (:class:`Target`), its checks, the per-key store that
:class:`humocap.motion.KeyframeSet` mixes in (:class:`KeyTargets`), and the residuals of a
pose against its targets (:func:`target_residuals`).

Conventions: a target is in the pixels of the key file's camera (:mod:`humocap.camera`:
u right, v down, pixel centres at integer coordinates), i.e. the **video's full
resolution**, not a display copy's (:func:`scale_pixels` converts).  A **pinned** target is
used by the fit; an unpinned one is kept and shown, not used.  A point is a name of
``Skeleton.point_names`` (the joints, then the H-Anim sites).  A **limb** is a joint that
moves one segment with one end point (:func:`limb_names`; the depth ambiguity of
:mod:`humocap.fit.depth`), and its pinned **branch** is ``"near"`` or ``"far"``.
Targets and branches belong to a key: deleting the key drops them, moving it moves them,
a new pose for it (a slider move) keeps them.
"""

from __future__ import annotations

import difflib
import math
import numbers
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

from ._validation import check_positive
from .camera import Camera
from .errors import HumocapError
from .skeleton import Skeleton, forward_kinematics

__all__ = ["Target", "TargetResiduals", "BRANCHES", "KeyTargets", "limb_names", "check_point",
           "check_uv", "check_target", "check_branch", "target_residuals", "scale_pixels"]

#: The two depth branches of a limb (see :mod:`humocap.fit.depth`).
BRANCHES = ("near", "far")


@dataclass(frozen=True)
class Target:
    """Where a point should project: ``(u, v)`` pixels, and whether the fit uses it.

    >>> Target(320.0, 180.5)
    Target(u=320.0, v=180.5, pinned=True)
    """

    u: float
    v: float
    pinned: bool = True

    def __post_init__(self) -> None:
        for name in ("u", "v"):
            value = getattr(self, name)
            if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Real) \
                    or not math.isfinite(value):
                raise HumocapError(f"{name}: expected a finite number of pixels, got {value!r}")
            object.__setattr__(self, name, float(value))
        if not isinstance(self.pinned, (bool, np.bool_)):
            raise HumocapError(f"pinned: expected True or False, got {self.pinned!r}")
        object.__setattr__(self, "pinned", bool(self.pinned))

    @property
    def uv(self) -> tuple[float, float]:
        return self.u, self.v


def limb_names(skeleton: Skeleton) -> tuple[str, ...]:
    """The limbs of ``skeleton``: joints (not the root) with a single child joint, or with
    no child joint and a segment that carries sites (the rule of :func:`humocap.fit.depth.limbs`)."""
    parents = np.asarray(skeleton.parents)
    carried = set(np.asarray(skeleton.site_joints).tolist())
    out = []
    for j in range(1, len(skeleton)):
        kids = int(np.count_nonzero(parents == j))
        if kids == 1 or (kids == 0 and j in carried):
            out.append(skeleton.joint_names[j])
    return tuple(out)


def _did_you_mean(names: tuple[str, ...], wrong: object) -> str:
    close = difflib.get_close_matches(wrong, names, n=1) if isinstance(wrong, str) else []
    return f" (did you mean {close[0]!r}?)" if close else ""


def check_point(skeleton: Skeleton, point: object, where: str) -> str:
    """``point`` if it names a joint or site of ``skeleton``; else an error that says
    ``where`` (e.g. ``"frame 40"``) and lists the points briefly."""
    names = skeleton.point_names
    if isinstance(point, str) and point in names:
        return point
    shown = ", ".join(skeleton.joint_names[:4]) + ", ..."
    sites = f" and {len(skeleton.site_names)} sites ({', '.join(skeleton.site_names[:2])}, ...)" \
        if skeleton.site_names else ""
    raise HumocapError(f"{where}: unknown point {point!r}{_did_you_mean(names, point)}; a target names one of "
                       f"the {len(skeleton)} joints ({shown}){sites}: see Skeleton.point_names")


def check_uv(uv: object, where: str) -> tuple[float, float]:
    """``uv`` as two finite floats (a list, tuple or array of two real numbers), else an
    error naming ``where``."""
    items: list | None = None
    if isinstance(uv, np.ndarray) and uv.shape == (2,):
        items = list(uv)
    elif isinstance(uv, (list, tuple)) and len(uv) == 2:
        items = list(uv)
    if items is None or any(isinstance(x, (bool, np.bool_)) or not isinstance(x, numbers.Real) for x in items):
        raise HumocapError(f"{where}: expected a pair (u, v) of pixels, got {uv!r}")
    u, v = float(items[0]), float(items[1])
    if not (math.isfinite(u) and math.isfinite(v)):
        raise HumocapError(f"{where}: expected finite pixel coordinates, got ({u}, {v})")
    return u, v


def check_target(skeleton: Skeleton, point: object, value: object, where: str,
                 pinned: bool = True) -> tuple[str, Target]:
    """(point, Target) from a point name and a :class:`Target` or a pair ``(u, v)``
    (then with ``pinned``), every part checked; errors say ``where`` and the point."""
    name = check_point(skeleton, point, where)
    if isinstance(value, Target):
        return name, value
    u, v = check_uv(value, f"{where}, point {name}")
    try:
        return name, Target(u, v, pinned)
    except HumocapError as exc:
        raise HumocapError(f"{where}, point {name}: {exc}") from None


def check_branch(skeleton: Skeleton, limb: object, side: object, where: str) -> tuple[str, str | None]:
    """(limb, side) if ``limb`` is a limb of ``skeleton`` and ``side`` is ``"near"``,
    ``"far"`` or None (no pinned branch); else an error naming ``where`` and the limb."""
    limbs = limb_names(skeleton)
    if not (isinstance(limb, str) and limb in limbs):
        raise HumocapError(f"{where}: {limb!r} is not a limb{_did_you_mean(limbs, limb)}; limbs are "
                           f"{', '.join(limbs)}")
    if side is not None and side not in BRANCHES:
        raise HumocapError(f"{where}, limb {limb}: expected 'near', 'far' or None, got {side!r}")
    return limb, side


class KeyTargets:
    """The targets and pinned branches of the keys, mixed into :class:`~humocap.motion.KeyframeSet`.

    Stored as ``_targets: {frame: {point: Target}}`` and ``_branches: {frame: {limb: side}}``
    (frames with none are absent).  A frame's inner dict is never changed in place (an edit
    makes a new one), so snapshots share them.  The host provides ``skeleton``, ``camera``
    (a JSON-ready dict or None), ``_keys`` (frame → Pose), ``check_frame``, ``__contains__``
    and ``_accept`` (a pose checked as a key of the set).
    """

    skeleton: Skeleton
    camera: dict | None
    _keys: dict[int, Any]
    _targets: dict[int, dict[str, Target]]
    _branches: dict[int, dict[str, str]]

    if TYPE_CHECKING:                                    # provided by the host class
        def check_frame(self, frame: object, name: str = "frame") -> int: ...

        def __contains__(self, frame: object) -> bool: ...

        def _accept(self, pose: Any, name: str = "pose") -> Any: ...

    def _keyed(self, frame: object, what: str) -> int:
        f = self.check_frame(frame)
        if f not in self:
            raise HumocapError(f"frame {f}: there is no key here, and {what} belongs to a key; "
                               "set the key's pose first (KeyframeSet.set)")
        return f

    def targets(self, frame: int) -> dict[str, Target]:
        """The targets of the key at ``frame`` (point → :class:`Target`; ``{}`` if none)."""
        return dict(self._targets.get(frame, {}))

    def set_target(self, frame: int, point: str, uv: npt.ArrayLike | Target | None, *,
                   pinned: bool = True) -> None:
        """Set (or with ``uv=None`` clear) the target of ``point`` on the key at ``frame``.

        ``uv``: ``(u, v)`` pixels of the key file's camera (or a :class:`Target`, whose
        ``pinned`` is kept).  Raises :class:`HumocapError` naming the frame and the point
        for an unknown point, a value that is not two finite numbers, or no key at ``frame``.
        """
        f = self._keyed(frame, "a target")
        where = f"frame {f}"
        new = dict(self._targets.get(f, {}))
        if uv is None:
            new.pop(check_point(self.skeleton, point, where), None)
        else:
            name, target = check_target(self.skeleton, point, uv, where, pinned)
            new[name] = target
        self._put(self._targets, f, new)

    def set_targets(self, frame: int, targets: Mapping[str, Any] | None) -> None:
        """Replace all the targets of the key at ``frame``: point → :class:`Target` or
        ``(u, v)`` (pinned); None or ``{}`` clears them.  All or none."""
        f = self._keyed(frame, "a target")
        self._put(self._targets, f, _checked_targets(self.skeleton, targets, f"frame {f}"))

    def branches(self, frame: int) -> dict[str, str]:
        """The user's pinned depth branches of the key at ``frame``: limb → ``"near"``/``"far"``."""
        return dict(self._branches.get(frame, {}))

    def set_branch(self, frame: int, limb: str, side: str | None) -> None:
        """Pin ``limb``'s depth branch on the key at ``frame`` (``"near"``/``"far"``), or
        unpin it (None)."""
        f = self._keyed(frame, "a pinned branch")
        limb, side = check_branch(self.skeleton, limb, side, f"frame {f}")
        new = dict(self._branches.get(f, {}))
        if side is None:
            new.pop(limb, None)
        else:
            new[limb] = side
        self._put(self._branches, f, new)

    def set_branches(self, frame: int, branches: Mapping[str, str] | None) -> None:
        """Replace the pinned branches of the key at ``frame`` (None or ``{}`` clears)."""
        f = self._keyed(frame, "a pinned branch")
        self._put(self._branches, f, _checked_branches(self.skeleton, branches, f"frame {f}"))

    @staticmethod
    def _put(store: dict, frame: int, value: dict) -> None:
        if value:
            store[frame] = value
        else:
            store.pop(frame, None)

    def same_key(self, frame: int, other: KeyTargets) -> bool:
        """Whether ``other`` has the same key at ``frame``: pose, targets and pinned branches
        (False if either has no key there)."""
        if not isinstance(other, KeyTargets):
            raise HumocapError(f"other: expected a KeyframeSet, got {type(other).__name__}")
        return (frame in self._keys and frame in other._keys and self._keys[frame] == other._keys[frame]
                and self._targets.get(frame, {}) == other._targets.get(frame, {})
                and self._branches.get(frame, {}) == other._branches.get(frame, {}))

    def take(self, other: KeyTargets, frames: Iterable[int]) -> None:
        """Copy the keys at ``frames`` from ``other`` (a KeyframeSet of the same skeleton
        joints), each with its targets and branches, replacing this set's keys there: all or
        none (a merge)."""
        if not isinstance(other, KeyTargets):
            raise HumocapError(f"other: expected a KeyframeSet, got {type(other).__name__}")
        frames = list(frames)
        missing = [f for f in frames if f not in other._keys]
        if missing:
            raise HumocapError(f"frames: the other set has no key at frames {missing[:10]}")
        checked = {}
        for i, f in enumerate(frames):
            f = self.check_frame(f, f"frames[{i}]")
            pose = self._accept(other._keys[f], f"keys[{f}]")
            targets = _checked_targets(self.skeleton, other._targets.get(f), f"frame {f}")
            branches = _checked_branches(self.skeleton, other._branches.get(f), f"frame {f}")
            checked[f] = (pose, targets, branches)
        for f, (pose, targets, branches) in checked.items():
            self._keys[f] = pose
            self._put(self._targets, f, targets)
            self._put(self._branches, f, branches)

    def _residual_problems(self, residual_px: float, camera: Camera | None) -> list[tuple[int, str, str]]:
        """(frame, worst point, message) of each key whose pose projects more than
        ``residual_px`` RMS from its pinned targets (see ``KeyframeSet.check``)."""
        limit = check_positive(residual_px, "residual_px", "number of pixels")
        if camera is None and self.camera is not None and self._targets:
            try:
                camera = Camera.from_dict(self.camera)
            except HumocapError as exc:
                raise HumocapError(f"camera: the key set's camera cannot be used to check the targets: "
                                   f"{exc}") from None
        if camera is None:
            return []
        if not isinstance(camera, Camera):
            raise HumocapError(f"camera: expected a humocap.camera.Camera, got {type(camera).__name__}")
        frames = sorted(self._targets)
        if not frames:
            return []
        names = self.skeleton.point_names
        index = {n: i for i, n in enumerate(names)}
        # every targeted key at once: one batched forward kinematics and projection
        want = np.full((len(frames), len(names), 2), np.nan)
        pinned = np.zeros((len(frames), len(names)), bool)
        for k, f in enumerate(frames):
            for p, t in self._targets[f].items():
                want[k, index[p]] = t.uv
                pinned[k, index[p]] = t.pinned
        poses = [self._keys[f] for f in frames]
        _, tf = forward_kinematics(self.skeleton, np.stack([q.root_position for q in poses]),
                                   np.stack([q.rotations for q in poses]))
        uv = camera.project(self.skeleton.point_positions(tf))                  # (K, P, 2), NaN behind
        with np.errstate(invalid="ignore"):
            d = np.linalg.norm(uv - want, axis=-1)
        d = np.where(pinned & ~np.isfinite(d), np.inf, d)                       # no image: infinitely off
        n = pinned.sum(axis=1)
        with np.errstate(invalid="ignore", divide="ignore"):
            rms = np.sqrt((np.where(pinned, d, 0.0) ** 2).sum(axis=1) / n)     # NaN without pinned
        out = []
        for k in np.flatnonzero(rms > limit).tolist():                          # NaN is never over
            f = frames[k]
            order = [int(i) for i in np.argsort(-np.where(pinned[k], d[k], -np.inf), kind="stable")[:3]
                     if pinned[k, i]]
            worst = ", ".join(f"{names[i]} {d[k, i]:.1f} px" for i in order)
            m = int(n[k])
            out.append((f, names[order[0]],
                        f"frame {f}: the pose is {rms[k]:.1f} px RMS from its {m} pinned target"
                        f"{'s' if m != 1 else ''} (more than {limit:g} px); worst: {worst}. "
                        "Drag those points again, unpin a wrong target, or refit."))
        return out

    def _drop_marks(self, frame: int) -> None:
        self._targets.pop(frame, None)
        self._branches.pop(frame, None)

    def _move_marks(self, frame: int, to: int) -> None:
        if frame in self._targets:
            self._targets[to] = self._targets.pop(frame)
        if frame in self._branches:
            self._branches[to] = self._branches.pop(frame)


def _checked_targets(skeleton: Skeleton, targets: Mapping[str, Any] | None, where: str) -> dict[str, Target]:
    if targets is None:
        return {}
    if not isinstance(targets, Mapping):
        raise HumocapError(f"{where}: expected targets as a mapping of point name → (u, v) or Target, "
                           f"got {type(targets).__name__}")
    return dict(check_target(skeleton, p, value, where) for p, value in targets.items())


def _checked_branches(skeleton: Skeleton, branches: Mapping[str, str] | None, where: str) -> dict[str, str]:
    if branches is None:
        return {}
    if not isinstance(branches, Mapping):
        raise HumocapError(f"{where}: expected branches as a mapping of limb → 'near' or 'far', "
                           f"got {type(branches).__name__}")
    out = {}
    for name, value in branches.items():
        limb, side = check_branch(skeleton, name, value, where)
        if side is None:
            raise HumocapError(f"{where}, limb {limb}: expected 'near' or 'far', got None")
        out[limb] = side
    return out


@dataclass(frozen=True, eq=False)
class TargetResiduals:
    """How far a pose's points project from their targets (:func:`target_residuals`).

    Attributes
    ----------
    point_names : tuple of str
        ``Skeleton.point_names``: the joints, then the sites.
    px : ndarray, shape (P,)
        Pixel distance of each point from its target (pinned or not); NaN without one.
    mm : ndarray, shape (P,)
        The same as a distance at the point's depth: ``px × depth / focal`` millimetres
        (an estimate: the image cannot tell depth); NaN without a target.
    pinned : ndarray of bool, shape (P,)
        Which points have a pinned target.
    rms_px, rms_mm : float
        Root mean square over the pinned targets (NaN without any).
    """

    point_names: tuple[str, ...]
    px: np.ndarray
    mm: np.ndarray
    pinned: np.ndarray
    rms_px: float
    rms_mm: float

    def __getitem__(self, point: str) -> float:
        """The residual (px) of one point by name (NaN without a target)."""
        if point not in self.point_names:
            raise HumocapError(f"point: unknown joint or site {point!r}")
        return float(self.px[self.point_names.index(point)])

    def worst(self, n: int = 3, *, pinned_only: bool = True) -> list[tuple[str, float]]:
        """The ``n`` points farthest from their targets, (name, px), worst first."""
        use = self.pinned if pinned_only else np.isfinite(self.px)
        order = [int(i) for i in np.argsort(-np.where(use, self.px, -np.inf)) if use[i]]
        return [(self.point_names[i], float(self.px[i])) for i in order[:n]]


def target_residuals(skeleton: Skeleton, camera: Camera, pose: Any,
                     targets: Mapping[str, Target]) -> TargetResiduals:
    """The residuals of ``pose`` (a :class:`~humocap.motion.Pose`) projected through
    ``camera`` against ``targets`` (point → :class:`Target`, as :meth:`KeyTargets.targets`).

    A point at or behind the camera has an infinite residual (it has no image).
    """
    if not isinstance(camera, Camera):
        raise HumocapError(f"camera: expected a humocap.camera.Camera, got {type(camera).__name__}")
    names = skeleton.point_names
    px = np.full(len(names), np.nan)
    mm = np.full(len(names), np.nan)
    pinned = np.zeros(len(names), bool)
    if targets:
        idx = np.array([names.index(check_point(skeleton, p, "targets")) for p in targets])
        uv_t = np.array([t.uv for t in targets.values()])
        _, tf = forward_kinematics(skeleton, pose.root_position, pose.rotations)
        world = skeleton.point_positions(tf)[idx]
        depth = camera.depth(world)
        uv = camera.project(world)
        d = np.linalg.norm(uv - uv_t, axis=-1)
        d = np.where(np.isfinite(d), d, np.inf)
        px[idx] = d
        mm[idx] = np.where(depth > 0, d * depth / camera.focal * 1000.0, np.inf)
        pinned[idx] = [t.pinned for t in targets.values()]
    for a in (px, mm, pinned):
        a.setflags(write=False)
    return TargetResiduals(names, px, mm, pinned, _rms(px[pinned]), _rms(mm[pinned]))


def _rms(values: np.ndarray) -> float:
    return float(np.sqrt(np.mean(values ** 2))) if len(values) else float("nan")


def scale_pixels(uv: npt.ArrayLike, from_size: tuple[int, int], to_size: tuple[int, int]) -> np.ndarray:
    """Pixel coordinates ``(..., 2)`` on an image of ``from_size`` (width, height) moved to
    the same place on an image of ``to_size``: ``u' = (u + 0.5) · W' / W - 0.5`` (the
    mapping of :meth:`humocap.camera.Camera.scaled`), e.g. a display copy's pointer
    position to the video's pixels, where targets live.

    >>> scale_pixels([159.5, 89.5], (320, 180), (640, 360))
    array([319.5, 179.5])
    """
    p = np.asarray(uv, dtype=np.float64)
    if p.shape[-1:] != (2,) or not np.isfinite(p).all():
        raise HumocapError(f"uv: expected finite pixel coordinates of shape (..., 2), got {p.shape}")
    try:
        (w0, h0), (w1, h1) = from_size, to_size
        s = np.array([float(w1) / float(w0), float(h1) / float(h0)])
    except (TypeError, ValueError, ZeroDivisionError):
        raise HumocapError(f"sizes: expected (width, height) pairs of pixels, got {from_size!r} and "
                           f"{to_size!r}") from None
    if not (np.isfinite(s).all() and (s > 0).all()):
        raise HumocapError(f"sizes: expected positive (width, height), got {from_size!r} and {to_size!r}")
    return (p + 0.5) * s - 0.5
