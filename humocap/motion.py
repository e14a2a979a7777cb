"""Poses, motions and the key frames a user records.

Conventions: frames are 0-based integer indices of the video and ``time = frame / fps``;
positions in metres; quaternions (w, x, y, z) (see :mod:`humocap.rotations`); Euler
angles in radians in the API, in the joint's own order (``Skeleton.euler_orders``).
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from typing import Iterator

import numpy as np
import numpy.typing as npt

from ._validation import check_array, check_quat
from .errors import HumocapError
from .interpolation import METHODS, Method, _angle, interpolate_rotations
from .rotations import euler_from_quat_per_joint, quat_from_euler, quat_from_euler_per_joint
from .skeleton import Skeleton, forward_kinematics

__all__ = ["Pose", "Motion", "KeyframeSet", "KeyWarning"]

# Two keys whose rotation differs by more than this (and at most 180°) are "near 180°":
# a small change of either flips which way slerp turns.
NEAR_HALF_TURN = np.radians(170.0)


@dataclass(frozen=True, eq=False)
class Pose:
    """One pose of a skeleton: root position and local joint rotations.

    Parameters
    ----------
    root_position : array_like, shape (3,)
        World position of the root joint, metres.
    rotations : array_like, shape (J, 4)
        Local rotations (w, x, y, z); index 0 is the whole body's orientation.
    euler : array_like, shape (J, 3), optional
        The Euler angles (radians, each joint's own order) the user entered; kept so that
        sliders reopen where they were left (angles beyond ±180° or on the other branch
        of a decomposition are not recoverable from quaternions).  Must describe the
        same rotations.
    """

    root_position: np.ndarray
    rotations: np.ndarray
    euler: np.ndarray | None = None

    def __post_init__(self) -> None:
        root = check_array(self.root_position, "root_position", 3)
        q = check_quat(self.rotations, "rotations")
        if root.shape != (3,):
            raise HumocapError(f"root_position: expected shape (3,), got {root.shape}")
        if q.ndim != 2:
            raise HumocapError(f"rotations: expected shape (J, 4), got {q.shape}")
        object.__setattr__(self, "root_position", _frozen(root))
        object.__setattr__(self, "rotations", _frozen(q))
        if self.euler is not None:
            e = check_array(self.euler, "euler", 3)
            if e.shape != q.shape[:-1] + (3,):
                raise HumocapError(f"euler: expected shape {q.shape[:-1] + (3,)}, got {e.shape}")
            object.__setattr__(self, "euler", _frozen(e))

    @classmethod
    def rest(cls, skeleton: Skeleton) -> "Pose":
        """The rest pose: root at its rest position, every rotation the identity."""
        n = len(skeleton)
        return cls(skeleton.offsets[0], np.tile([1.0, 0.0, 0.0, 0.0], (n, 1)),
                   np.zeros((n, 3)))._agreeing(skeleton)

    def _agreeing(self, skeleton: Skeleton) -> Pose:
        """This pose, marked as one whose Euler angles describe its rotations in
        `skeleton`'s Euler orders (by construction, or checked): recording it as a key of
        that skeleton skips the check (a slider move makes one; the check costs more)."""
        object.__setattr__(self, "_agrees", tuple(skeleton.euler_orders))
        return self

    def _agrees_with(self, skeleton: Skeleton) -> bool:
        return self.__dict__.get("_agrees") == tuple(skeleton.euler_orders)

    @classmethod
    def from_euler(cls, skeleton: Skeleton, root_position: npt.ArrayLike, euler: npt.ArrayLike,
                   degrees: bool = False) -> "Pose":
        """A pose from per-joint Euler angles (J, 3) in each joint's order; keeps the angles."""
        e = check_array(euler, "euler", 3)
        if e.shape != (len(skeleton), 3):
            raise HumocapError(f"euler: expected shape ({len(skeleton)}, 3), got {e.shape}")
        if degrees:
            e = np.radians(e)
        return cls(root_position, _quats_from_euler(skeleton, e), e)._agreeing(skeleton)

    def with_joint(self, skeleton: Skeleton, joint: int | str, euler: npt.ArrayLike,
                   degrees: bool = False) -> "Pose":
        """A copy with one joint set from Euler angles (3,) in that joint's order."""
        j = skeleton.index(joint) if isinstance(joint, str) else int(joint)
        e3 = check_array(euler, "euler", 3)
        if degrees:
            e3 = np.radians(e3)
        eul = self.euler_angles(skeleton).copy()
        eul[j] = e3
        q = self.rotations.copy()
        q[j] = quat_from_euler(e3, skeleton.euler_orders[j])
        pose = Pose(self.root_position, q, eul)
        if self.euler is None or self._agrees_with(skeleton):   # decomposed, or known to agree
            pose._agreeing(skeleton)
        return pose

    def with_root_position(self, position: npt.ArrayLike) -> Pose:
        """A copy with the whole body moved to `position` (metres)."""
        pose = Pose(position, self.rotations, self.euler)
        if "_agrees" in self.__dict__:
            object.__setattr__(pose, "_agrees", self.__dict__["_agrees"])
        return pose

    def euler_angles(self, skeleton: Skeleton) -> np.ndarray:
        """Euler angles (J, 3), radians: the entered ones if kept, else decomposed."""
        if self.euler is not None:
            return np.array(self.euler)
        return _euler_from_quats(skeleton, self.rotations)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Pose):
            return NotImplemented
        same_euler = (self.euler is None and other.euler is None) or (
            self.euler is not None and other.euler is not None and np.array_equal(self.euler, other.euler))
        return (np.array_equal(self.root_position, other.root_position)
                and np.array_equal(self.rotations, other.rotations) and same_euler)

    __hash__ = None  # type: ignore[assignment]


def _frozen(a: np.ndarray) -> np.ndarray:
    a = np.array(a, dtype=np.float64)
    a.setflags(write=False)
    return a


def _quats_from_euler(skeleton: Skeleton, e: np.ndarray) -> np.ndarray:
    return quat_from_euler_per_joint(e, skeleton.euler_orders)


def _euler_from_quats(skeleton: Skeleton, q: np.ndarray) -> np.ndarray:
    return euler_from_quat_per_joint(q, skeleton.euler_orders)


@dataclass(eq=False)
class Motion:
    """A pose for every frame.

    Attributes
    ----------
    root_positions : ndarray, shape (F, 3)
    rotations : ndarray, shape (F, J, 4)
    fps : float
    skeleton : Skeleton
    offsets : ndarray, shape (F, J, 3), optional
        Per-frame local joint offsets, for skeletons whose joints translate too (BVH
        joints with position channels); ``None`` means the skeleton's rest offsets.
    """

    root_positions: np.ndarray
    rotations: np.ndarray
    fps: float
    skeleton: Skeleton
    offsets: np.ndarray | None = None

    def __post_init__(self) -> None:
        self.root_positions = check_array(self.root_positions, "root_positions", 3)
        self.rotations = check_quat(self.rotations, "rotations")
        n = len(self.skeleton)
        if self.rotations.ndim != 3 or self.rotations.shape[1] != n:
            raise HumocapError(f"rotations: expected shape (F, {n}, 4), got {self.rotations.shape}")
        if self.root_positions.shape != (len(self.rotations), 3):
            raise HumocapError(f"root_positions: expected shape ({len(self.rotations)}, 3), "
                               f"got {self.root_positions.shape}")
        if not np.isfinite(self.fps) or self.fps <= 0:
            raise HumocapError(f"fps: expected a positive frame rate, got {self.fps!r}")
        self.fps = float(self.fps)
        if self.offsets is not None:
            self.offsets = check_array(self.offsets, "offsets", 3)
            if self.offsets.shape != (len(self.rotations), n, 3):
                raise HumocapError(f"offsets: expected shape ({len(self.rotations)}, {n}, 3), "
                                   f"got {self.offsets.shape}")

    @property
    def n_frames(self) -> int:
        return len(self.rotations)

    def __len__(self) -> int:
        return len(self.rotations)

    @property
    def times(self) -> np.ndarray:
        """Time of each frame, seconds: ``frame / fps``."""
        return np.arange(len(self)) / self.fps

    def pose(self, frame: int) -> Pose:
        return Pose(self.root_positions[frame], self.rotations[frame])

    def forward_kinematics(self) -> tuple[np.ndarray, np.ndarray]:
        """World positions (F, J, 3) and transforms (F, J, 4, 4) of every joint."""
        return forward_kinematics(self.skeleton, self.root_positions, self.rotations, self.offsets)

    def joint_positions(self) -> np.ndarray:
        """World joint centres, shape (F, J, 3), metres."""
        return self.forward_kinematics()[0]


@dataclass(frozen=True)
class KeyWarning:
    """A problem :meth:`KeyframeSet.check` found.

    ``kind`` is one of ``"over_half_turn"`` (a joint turns more than 180° between two
    keys: slerp will take the short way round; add the ``suggested_frame`` key),
    ``"near_half_turn"`` (between 170° and 180°: which way it turns is fragile),
    ``"joint_limit"`` and ``"outside_video"``.
    """

    kind: str
    message: str
    frame: int
    joint: str | None = None
    end_frame: int | None = None
    suggested_frame: int | None = None

    def __str__(self) -> str:
        return self.message


@dataclass(eq=False)
class KeyframeSet:
    """Key poses at chosen frames of a video, and everything needed to reopen the session.

    Parameters
    ----------
    skeleton : Skeleton
    fps : float
        Frame rate of the video.
    n_frames : int
        Frames in the video; keys live in ``0 <= frame < n_frames``.
    video : dict, optional
        Reference to the video, e.g. ``{"path": ..., "fingerprint": ...}``.
    camera : dict, optional
        The camera used for posing (JSON-ready).
    notes : str
    editor : dict, optional
        The editor's view state (current frame, joint, method, ...), so that reopening
        a file restores the session where it was left (JSON-ready).
    """

    skeleton: Skeleton
    fps: float
    n_frames: int
    video: dict | None = None
    camera: dict | None = None
    notes: str = ""
    editor: dict | None = None
    _keys: dict[int, Pose] = field(default_factory=dict, repr=False)

    def __post_init__(self) -> None:
        if not np.isfinite(self.fps) or self.fps <= 0:
            raise HumocapError(f"fps: expected a positive frame rate, got {self.fps!r}")
        if isinstance(self.n_frames, bool) or int(self.n_frames) != self.n_frames or self.n_frames < 1:
            raise HumocapError(f"n_frames: expected a positive whole number, got {self.n_frames!r}")
        self.fps = float(self.fps)
        self.n_frames = int(self.n_frames)

    # --------------------------------------------------------------- editing
    def _frame(self, frame: int, name: str = "frame") -> int:
        if isinstance(frame, (bool, np.bool_)) or not isinstance(frame, (int, np.integer)):
            raise HumocapError(f"{name}: expected a whole frame index, got {frame!r}")
        frame = int(frame)
        if not 0 <= frame < self.n_frames:
            raise HumocapError(f"{name}: {frame} is outside the video (frames 0 to {self.n_frames - 1})")
        return frame

    def set(self, frame: int, pose: Pose) -> None:
        """Record ``pose`` as the key at ``frame`` (replacing any key there)."""
        frame = self._frame(frame)
        if not isinstance(pose, Pose):
            raise HumocapError(f"pose: expected a humocap.Pose, got {type(pose).__name__}")
        if pose.rotations.shape[0] != len(self.skeleton):
            raise HumocapError(f"pose: has {pose.rotations.shape[0]} joints, the skeleton has "
                               f"{len(self.skeleton)}")
        if pose.euler is not None and not pose._agrees_with(self.skeleton):
            off = _angle(_quats_from_euler(self.skeleton, pose.euler), pose.rotations)
            if np.any(off > 1e-6):
                j = int(np.argmax(off))
                raise HumocapError(
                    f"pose: the Euler angles of {self.skeleton.joint_names[j]} describe another rotation "
                    f"than its quaternion ({np.degrees(off[j]):.3g}° apart)")
            pose._agreeing(self.skeleton)          # checked once: its edits need no check
        self._keys[frame] = pose

    def remove(self, frame: int) -> Pose:
        """Delete the key at ``frame`` and return it."""
        if frame not in self._keys:
            raise HumocapError(f"frame: there is no key at frame {frame}")
        return self._keys.pop(frame)

    def move(self, frame: int, to: int) -> None:
        """Move the key at ``frame`` to frame ``to`` (which must be free)."""
        to = self._frame(to, "to")
        if frame not in self._keys:
            raise HumocapError(f"frame: there is no key at frame {frame}")
        if to != frame and to in self._keys:
            raise HumocapError(f"to: frame {to} already has a key; remove it first")
        self._keys[to] = self._keys.pop(frame)

    @property
    def frames(self) -> list[int]:
        """Key frame indices, ascending."""
        return sorted(self._keys)

    def __getitem__(self, frame: int) -> Pose:
        try:
            return self._keys[frame]
        except KeyError:
            raise HumocapError(f"there is no key at frame {frame}") from None

    def __contains__(self, frame: object) -> bool:
        return frame in self._keys

    def __len__(self) -> int:
        return len(self._keys)

    def __iter__(self) -> Iterator[int]:
        return iter(self.frames)

    def items(self) -> list[tuple[int, Pose]]:
        return [(f, self._keys[f]) for f in self.frames]

    # --------------------------------------------------------------- evaluation
    def _stacked(self):
        """Key times (K,), roots (K, 3), quaternions (K, J, 4) and Euler angles (K, J, 3).

        The Euler angles are the entered ones where both keys of a step have them (a
        dialled 0° → 270° stays 270°); where either key has none (e.g. keys imported from
        motion capture) the decomposed angles are unwrapped to the nearest 2π multiple.
        """
        frames = self.frames
        if not frames:
            raise HumocapError("this KeyframeSet has no keys yet; set one with .set(frame, pose)")
        poses = [self._keys[f] for f in frames]
        roots = np.stack([p.root_position for p in poses])
        quats = np.stack([p.rotations for p in poses])
        euler = np.stack([p.euler_angles(self.skeleton) for p in poses])
        entered = np.array([p.euler is not None for p in poses])
        if len(poses) > 1 and not entered.all():
            steps = np.diff(euler, axis=0)
            free = ~(entered[:-1] & entered[1:])[:, None, None]
            steps = np.where(free, steps - 2 * np.pi * np.round(steps / (2 * np.pi)), steps)
            euler = np.concatenate([euler[:1], euler[:1] + np.cumsum(steps, axis=0)])
        return np.array(frames, dtype=float), roots, quats, euler

    def interpolate(self, method: Method = "slerp", frames: npt.ArrayLike | None = None) -> Motion:
        """The motion at every frame (or at ``frames``), rebuilt from the keys.

        Rotations by ``method`` (one of :data:`humocap.interpolation.METHODS`); the root
        translation linearly, or by a C¹ cubic with ``"spline"``.  Frames before the first
        key hold the first key's pose, frames after the last hold the last.
        """
        if method not in METHODS:
            raise HumocapError(f"method: expected one of {', '.join(METHODS)}, got {method!r}")
        kt, roots, quats, euler = self._stacked()
        t = np.arange(self.n_frames, dtype=float) if frames is None else np.asarray(frames, dtype=float)
        rot = interpolate_rotations(kt, quats, t, method, order=list(self.skeleton.euler_orders),
                                    key_euler=euler, extrapolate="hold")
        return Motion(interpolate_positions(kt, roots, t, cubic=method == "spline"), rot, self.fps,
                      self.skeleton)

    def check(self) -> list[KeyWarning]:
        """Warnings about the keys, in frame order (see :class:`KeyWarning`)."""
        out: list[KeyWarning] = []
        if not self._keys:
            return out
        names = self.skeleton.joint_names
        kt, _, quats, euler = self._stacked()
        frames = [int(f) for f in kt]
        for f in frames:
            if f >= self.n_frames:
                out.append(KeyWarning("outside_video", f"key at frame {f} is outside the video "
                                      f"(frames 0 to {self.n_frames - 1})", f))
        # joint limits, on the Euler angles as entered
        lim = self.skeleton.limits
        low = euler < lim[None, :, :, 0] - 1e-9
        high = euler > lim[None, :, :, 1] + 1e-9
        for k, j, a in zip(*np.nonzero(low | high)):
            order = self.skeleton.euler_orders[j]
            lo, hi = np.degrees(lim[j, a])
            out.append(KeyWarning(
                "joint_limit", f"frame {frames[k]}: {names[j]} {order[a]} angle "
                f"{np.degrees(euler[k, j, a]):.1f}° is outside its range [{lo:.0f}°, {hi:.0f}°]",
                frames[k], names[j]))
        # turns between consecutive keys
        if len(frames) > 1:
            geo = _angle(quats[:-1], quats[1:])                       # (K-1, J), <= pi
            # the turn the user dialled: the largest unwrapped Euler-angle change
            dialled = np.abs(np.diff(euler, axis=0)).max(axis=-1)    # (K-1, J)
            for s, j in zip(*np.nonzero(dialled > np.pi + 1e-9)):
                a, b = frames[s], frames[s + 1]
                mid = (a + b) // 2
                out.append(KeyWarning(
                    "over_half_turn",
                    f"frames {a}–{b}: {names[j]} turns {np.degrees(dialled[s, j]):.0f}° on one axis, "
                    "more than half a turn; interpolation takes the short way round "
                    f"({np.degrees(geo[s, j]):.0f}°). Add a key in between, e.g. at frame {mid}.",
                    a, names[j], b, mid if a < mid < b else None))
            for s, j in zip(*np.nonzero((geo > NEAR_HALF_TURN) & (dialled <= np.pi + 1e-9))):
                a, b = frames[s], frames[s + 1]
                mid = (a + b) // 2
                out.append(KeyWarning(
                    "near_half_turn",
                    f"frames {a}–{b}: {names[j]} turns {np.degrees(geo[s, j]):.1f}°, close to half a "
                    "turn: which way it turns is ambiguous. Add a key in between, e.g. at frame "
                    f"{mid}.", a, names[j], b, mid if a < mid < b else None))
        out.sort(key=lambda w: (w.frame, w.kind))
        return out

    # --------------------------------------------------------------- files
    def save(self, path: str | os.PathLike) -> None:
        """Write the key-frame file atomically (see :mod:`humocap.io.keyframes`)."""
        from .io.keyframes import save
        save(self, path)

    @classmethod
    def load(cls, path: str | os.PathLike) -> "KeyframeSet":
        """Read a key-frame file, validating every field."""
        from .io.keyframes import load
        return load(path)


def interpolate_positions(key_times: np.ndarray, key_positions: np.ndarray, times: np.ndarray,
                          cubic: bool = False) -> np.ndarray:
    """Positions (T, 3) at ``times``: piecewise linear, or a C¹ cubic Hermite with
    three-point tangents (the translation twin of the ``"spline"`` rotation method).
    Times outside the keys hold the end positions."""
    t = np.clip(times, key_times[0], key_times[-1])
    if len(key_times) == 1:
        return np.repeat(key_positions[:1], len(t), axis=0)
    if not cubic or len(key_times) == 2:
        return np.stack([np.interp(t, key_times, key_positions[:, c]) for c in range(3)], axis=-1)
    from scipy.interpolate import CubicHermiteSpline
    h = np.diff(key_times)[:, None]
    v = np.diff(key_positions, axis=0) / h
    inner = (h[1:] * v[:-1] + h[:-1] * v[1:]) / (h[:-1] + h[1:])
    slopes = np.concatenate([v[:1], inner, v[-1:]])
    return CubicHermiteSpline(key_times, key_positions, slopes, axis=0)(t)
