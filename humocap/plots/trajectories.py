"""The arrays the interpolation figures draw: one joint's orientation at every frame per
method (:class:`Trajectories`), and from it the curves, sphere paths, the 4D slice of
nlerp and slerp, and the table of path lengths and speed ratios.

numpy only (no drawing): every figure of :mod:`humocap.plots.interpolation` draws exactly
what a ``*_data`` function here returns, so the numbers a figure teaches can be checked
without pixels.

A *source* is

* a :class:`~humocap.motion.KeyframeSet`: each method of
  :data:`~humocap.interpolation.METHODS` rebuilds every frame from the keys
  (:meth:`~humocap.motion.KeyframeSet.interpolate`);
* a :class:`~humocap.motion.Motion`: drawn as it is (label ``"motion"``), or, given
  ``key_frames``, re-keyed at those frames and interpolated by each method, with the motion
  itself kept as the reference (e.g. motion capture against its key-framed imitation).

Units: frames (0-based video frames), degrees and degrees per second; quaternions
(w, x, y, z) as everywhere in humocap.  Euler components are each joint's own order
(``Skeleton.euler_orders``), decomposed from the orientations and unwrapped over the
frames, so they stay continuous past ±180°.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from itertools import pairwise

import numpy as np
import numpy.typing as npt

from .. import _quat
from .._validation import check_quat
from ..errors import HumocapError
from ..interpolation import METHODS, angular_speed
from ..motion import KeyframeSet, Motion
from ..rotations import continuous_euler, quat_angle
from ..skeleton import Skeleton

__all__ = [
    "MOTION", "Curves", "InterpolationTable", "JointLike", "QuaternionSlice", "Source",
    "SpherePath", "Trajectories", "angular_speed_data", "interpolation_table",
    "joint_angles_data", "joint_trajectories", "quaternion_slice_data", "sphere_path_data",
    "trajectories",
]

Source = KeyframeSet | Motion
JointLike = str | int

#: Label of a Motion drawn as it is (not rebuilt by a method).
MOTION = "motion"


# ----------------------------------------------------------------------------- the data
@dataclass(frozen=True)
class Trajectories:
    """One joint's orientation at every frame, per method: what every plot starts from.

    Attributes
    ----------
    joint : str
        Joint name.
    order : str
        The joint's Euler order (intrinsic, as its sliders use).
    fps : float
        Frames per second.
    frames : ndarray of int, shape (F,)
        Every frame, ``0 .. F - 1``.
    key_frames : ndarray of int, shape (K,)
        The key frames (empty for a Motion drawn without keys).
    quats : dict of str to ndarray, shape (F, 4)
        Local joint rotations (w, x, y, z) per label (a method, or ``"motion"``).
    bone : ndarray, shape (3,)
        Unit direction of the joint's segment in the rest pose, in the parent's frame.
    key_euler : ndarray, shape (K, 3) or None
        The Euler angles (radians) of the keys, as entered where kept.
    """

    joint: str
    order: str
    fps: float
    frames: np.ndarray
    key_frames: np.ndarray
    quats: dict[str, np.ndarray]
    bone: np.ndarray
    key_euler: np.ndarray | None = None

    @property
    def labels(self) -> tuple[str, ...]:
        return tuple(self.quats)

    def euler(self, label: str) -> np.ndarray:
        """Euler angles (F, 3), radians, in :attr:`order`, continuous over the frames.

        See :func:`humocap.rotations.continuous_euler`; the chain starts from the first key's angles as
        entered, so a dialled 0° → 270° reads 0 … 270.
        """
        start = None if self.key_euler is None or not len(self.key_euler) else self.key_euler[0]
        return continuous_euler(self.quats[label], self.order, start)

    def angle_from_rest(self, label: str) -> np.ndarray:
        """Geodesic angle (F,), radians, from the rest pose (the identity)."""
        return quat_angle(self.quats[label])

    def speed(self, label: str) -> np.ndarray:
        """Angular speed (F - 1,), radians per second, between consecutive frames."""
        return angular_speed(self.quats[label], dt=1.0 / self.fps)

    def bone_directions(self, label: str) -> np.ndarray:
        """Unit directions (F, 3) of the joint's segment, in the parent's frame."""
        return _quat.apply(self.quats[label], np.broadcast_to(self.bone, (len(self.frames), 3)))

    def angle_curves(self) -> Curves:
        """What :func:`joint_angles_data` returns for this joint."""
        return _angles_curves(self)

    def speed_curves(self) -> Curves:
        """What :func:`angular_speed_data` returns for this joint."""
        return _speed_curves(self)

    def sphere_path(self) -> SpherePath:
        """What :func:`sphere_path_data` returns for this joint."""
        return _sphere_path(self)


@dataclass(frozen=True)
class Curves:
    """The curves of a 2D plot: per label, y values over x, one column per panel.

    Attributes
    ----------
    joint : str
    x : ndarray, shape (N,)
        Frames (or mid-frames, between the two frames a speed is measured over).
    y : dict of str to ndarray, shape (N, P)
        Per label, one column per panel.
    panels : tuple of str
        Panel names, e.g. ``("X", "Y", "Z", "angle from rest")``.
    ylabel, xlabel : str
        Axis labels with units.
    key_frames : ndarray of int, shape (K,)
    ymin : float, optional
        Lower end of the y axes (0 for speeds, so that unevenness is not exaggerated).
    """

    joint: str
    x: np.ndarray
    y: dict[str, np.ndarray]
    panels: tuple[str, ...]
    ylabel: str
    xlabel: str
    key_frames: np.ndarray
    ymin: float | None = None

    def column(self, label: str, panel: str) -> np.ndarray:
        """The values (N,) that ``label`` draws in panel ``panel``."""
        return self.y[label][:, self.panels.index(panel)]


@dataclass(frozen=True)
class SpherePath:
    """A bone's direction on the unit sphere at every frame, per label.

    Attributes
    ----------
    joint : str
    bone : ndarray, shape (3,)
        Its rest direction (parent frame).
    key_frames : ndarray of int, shape (K,)
    points : dict of str to ndarray, shape (F, 3)
        Unit directions per label, parent frame (x left, y up, z forward at rest).
    keys : ndarray, shape (K, 3)
        The directions at the keys.
    """

    joint: str
    bone: np.ndarray
    key_frames: np.ndarray
    points: dict[str, np.ndarray]
    keys: np.ndarray

    def length_deg(self, label: str) -> float:
        """Length of the path on the sphere, degrees (sum of the arcs between frames)."""
        p = self.points[label]
        dots = np.clip(np.sum(p[1:] * p[:-1], axis=-1), -1.0, 1.0)
        return float(np.degrees(np.sum(np.arccos(dots))))


@dataclass(frozen=True)
class QuaternionSlice:
    """The plane of R^4 through the origin, ``q0`` and ``q1``, in orthonormal coordinates.

    ``q0`` is at (1, 0), ``q1`` (or ``-q1``, see :attr:`flipped`) at (cos Ω, sin Ω).
    Distances and angles in this plane are those of R^4.

    Attributes
    ----------
    t : ndarray, shape (N,)
        The interpolation parameters sampled.
    omega : float
        Ω, the angle between the two quaternions in R^4, radians: half the rotation angle.
    flipped : bool
        Whether ``-q1`` was used (shortest path: the two within 90° in R^4).
    chord : ndarray, shape (N, 2)
        ``(1 - t) q0 + t q1``: nlerp before normalising, on the straight chord.
    nlerp, slerp : ndarray, shape (N, 2)
        nlerp (the chord points pushed out to the unit circle) and slerp (equal arcs).
    nlerp_deg, slerp_deg : ndarray, shape (N,)
        Rotation angle from ``q0`` at each ``t``, degrees (twice the angle in the plane).
    """

    t: np.ndarray
    omega: float
    flipped: bool
    chord: np.ndarray
    nlerp: np.ndarray
    slerp: np.ndarray
    nlerp_deg: np.ndarray
    slerp_deg: np.ndarray


@dataclass(frozen=True)
class InterpolationTable:
    """Per key segment and method: the path turned against the geodesic, and speed evenness.

    Each row is a dict: ``joint``, ``start`` and ``end`` (the segment's key frames),
    ``method`` (or ``"motion"``), ``geodesic_deg`` (the angle between the two keys),
    ``path_deg`` (the angle turned along the way), ``speed_ratio`` (fastest over slowest
    frame-to-frame speed in the segment: 1 is even; ``nan`` if the joint does not move,
    ``inf`` if it stops on the way).
    """

    rows: tuple[dict, ...]

    COLUMNS = ("joint", "start", "end", "method", "geodesic_deg", "path_deg", "speed_ratio")
    _HEADERS = ("joint", "keys", "method", "geodesic (deg)", "path (deg)", "max/min speed")

    def __len__(self) -> int:
        return len(self.rows)

    def __iter__(self) -> Iterator[dict]:
        return iter(self.rows)

    def __getitem__(self, i: int) -> dict:
        return self.rows[i]

    def where(self, **match) -> InterpolationTable:
        """The rows whose columns equal the given values, e.g. ``where(method="nlerp")``."""
        unknown = set(match) - set(self.COLUMNS)
        if unknown:
            raise HumocapError(f"where: unknown column(s) {sorted(unknown)}; columns are "
                               f"{', '.join(self.COLUMNS)}")
        return InterpolationTable(tuple(r for r in self.rows
                                        if all(r[k] == v for k, v in match.items())))

    def to_markdown(self, digits: int = 3) -> str:
        """A Markdown table (GitHub style), numbers rounded to ``digits`` decimals."""
        def num(v: float) -> str:
            return "–" if np.isnan(v) else "∞" if np.isinf(v) else f"{v:.{digits}f}"
        lines = ["| " + " | ".join(self._HEADERS) + " |",
                 "|" + "|".join(["---"] * 3 + ["---:"] * 3) + "|"]
        for r in self.rows:
            cells = [r["joint"], f"{r['start']}–{r['end']}", r["method"],
                     num(r["geodesic_deg"]), num(r["path_deg"]), num(r["speed_ratio"])]
            lines.append("| " + " | ".join(cells) + " |")
        return "\n".join(lines)

    def _repr_markdown_(self) -> str:
        return self.to_markdown()


# ----------------------------------------------------------------------------- one helper
def _joint_list(skeleton: Skeleton, joint) -> list[int]:
    """Indices of one joint or of a sequence of joints."""
    if isinstance(joint, (str, int, np.integer)):
        return [skeleton.joint_index(joint)]
    try:
        joints = [skeleton.joint_index(j) for j in joint]
    except TypeError:
        raise HumocapError(f"joint: expected a joint name, an index or a list of them, got {joint!r}") from None
    if not joints:
        raise HumocapError("joint: no joints given")
    return joints


def _method_list(methods) -> list[str]:
    if methods is None:
        return list(METHODS)
    methods = [methods] if isinstance(methods, str) else list(methods)
    unknown = [m for m in methods if m not in METHODS]
    if unknown or not methods:
        raise HumocapError(f"methods: expected some of {', '.join(METHODS)}, got {methods!r}")
    return list(dict.fromkeys(methods))


def _bone(skeleton: Skeleton, j: int) -> np.ndarray:
    """Rest direction of the segment joint ``j`` moves: drawn segment, else first child, else +Z."""
    candidates = [skeleton.segment_ends[j] - skeleton.segment_starts[j]]
    candidates += [skeleton.offsets[c] for c in skeleton.children(j)[:1]]
    for v in candidates:
        n = np.linalg.norm(v)
        if n > 1e-9:
            return v / n
    return np.array([0.0, 0.0, 1.0])  # facing forward: the root's "bone"


def _rekeyed(motion: Motion, key_frames) -> KeyframeSet:
    frames = np.asarray(key_frames)
    if frames.ndim != 1 or len(frames) < 2 or not np.issubdtype(frames.dtype, np.integer):
        raise HumocapError(f"key_frames: expected at least two whole frame indices, got {key_frames!r}")
    keys = KeyframeSet(motion.skeleton, motion.fps, len(motion))
    for f in np.unique(frames):
        keys.set(int(f), motion.pose(int(f)))
    return keys


def _trajectories(source: Source, joints: list[int] | None, methods, key_frames) -> list[Trajectories]:
    """Per-label orientations of each joint (default all): one interpolation per method."""
    if isinstance(source, Motion):
        if methods is None and key_frames is None:
            keys, motions = None, {MOTION: source}
        else:
            if key_frames is None:
                raise HumocapError("key_frames: a Motion has no keys; pass key_frames= to compare "
                                   "methods between its poses at those frames, or methods=None to "
                                   "draw it as it is")
            keys = _rekeyed(source, key_frames)
            motions = {MOTION: source}
    else:
        if key_frames is not None:
            raise HumocapError("key_frames: a KeyframeSet has its own keys (key_frames is for a Motion)")
        keys, motions = source, {}
    sk = source.skeleton
    joints = list(range(len(sk))) if joints is None else joints
    if keys is not None:
        motions.update({m: keys.interpolate(m) for m in _method_list(methods)})
        key_frames = np.array(keys.frames, dtype=np.intp)
        key_euler = np.stack([keys[f].euler_angles(sk) for f in keys.frames])
    else:
        key_frames, key_euler = np.zeros(0, dtype=np.intp), None
    n_frames = len(next(iter(motions.values())))
    return [Trajectories(
        joint=sk.joint_names[j], order=sk.euler_orders[j], fps=source.fps,
        frames=np.arange(n_frames), key_frames=key_frames,
        quats={label: m.rotations[:, j] for label, m in motions.items()},
        bone=_bone(sk, j), key_euler=None if key_euler is None else key_euler[:, j])
        for j in joints]


def trajectories(source: Source, joint: JointLike, methods: Sequence[str] | str | None = None, *,
                 key_frames: npt.ArrayLike | None = None) -> Trajectories:
    """One joint's orientation at every frame, for each method.

    Parameters
    ----------
    source : KeyframeSet or Motion
        See the module documentation.
    joint : str or int
        Joint name (e.g. ``"l_elbow"``) or index.
    methods : str or sequence of str, optional
        Methods of :data:`~humocap.interpolation.METHODS`, default all of them; for a Motion
        without ``key_frames``, none: the motion as it is.
    key_frames : sequence of int, optional
        For a Motion only: re-key it at these frames (at least two) and interpolate between
        them by each method; the motion itself is kept as the ``"motion"`` reference.

    Returns
    -------
    Trajectories

    Raises
    ------
    HumocapError
        An unknown joint or method, a source of another type, a KeyframeSet without keys,
        methods for a Motion without ``key_frames``.
    """
    return _trajectories(source, [_skeleton(source).joint_index(joint)], methods, key_frames)[0]


def _skeleton(source) -> Skeleton:
    if not isinstance(source, (KeyframeSet, Motion)):
        raise HumocapError(f"source: expected a KeyframeSet or a Motion, got {type(source).__name__}")
    return source.skeleton


def joint_trajectories(source: Source, joint, methods: Sequence[str] | str | None = None, *,
                       key_frames: npt.ArrayLike | None = None) -> list[Trajectories]:
    """:func:`trajectories` of one joint or of each of a sequence of joints (names or indices)."""
    return _trajectories(source, _joint_list(_skeleton(source), joint), methods, key_frames)


# ----------------------------------------------------------------------------- data functions
def _angles_curves(tr: Trajectories) -> Curves:
    y = {label: np.degrees(np.column_stack([tr.euler(label), tr.angle_from_rest(label)]))
         for label in tr.labels}
    return Curves(tr.joint, tr.frames.astype(float), y, tuple(tr.order) + ("angle from rest",),
                  "angle (deg)", "frame", tr.key_frames)


def _speed_curves(tr: Trajectories) -> Curves:
    y = {label: np.degrees(tr.speed(label))[:, None] for label in tr.labels}
    return Curves(tr.joint, tr.frames[:-1] + 0.5, y, ("angular speed",), "speed (deg/s)", "frame",
                  tr.key_frames, ymin=0.0)


def _sphere_path(tr: Trajectories) -> SpherePath:
    points = {label: tr.bone_directions(label) for label in tr.labels}
    first = next(iter(points.values()))
    return SpherePath(tr.joint, tr.bone, tr.key_frames, points, first[tr.key_frames])


def joint_angles_data(source: Source, joint: JointLike, methods: Sequence[str] | str | None = None,
                      *, key_frames: npt.ArrayLike | None = None) -> Curves:
    """The curves of :func:`plot_joint_angles` for one joint.

    Parameters are those of :func:`trajectories`.

    Returns
    -------
    Curves
        ``x`` the frames; per label, columns: the three Euler angles in the joint's order
        (panels named by their axes, e.g. ``"X"``) and the geodesic angle from the rest pose
        (``"angle from rest"``), degrees.
    """
    return _angles_curves(trajectories(source, joint, methods, key_frames=key_frames))


def angular_speed_data(source: Source, joint: JointLike, methods: Sequence[str] | str | None = None,
                       *, key_frames: npt.ArrayLike | None = None) -> Curves:
    """The curves of :func:`plot_angular_speed` for one joint.

    Parameters are those of :func:`trajectories`.

    Returns
    -------
    Curves
        ``x`` the mid-frames ``f + 0.5``; per label one column (panel ``"angular speed"``):
        the geodesic angle between frames ``f`` and ``f + 1`` times the frame rate, deg/s.
    """
    return _speed_curves(trajectories(source, joint, methods, key_frames=key_frames))


def sphere_path_data(source: Source, joint: JointLike, methods: Sequence[str] | str | None = None,
                     *, key_frames: npt.ArrayLike | None = None) -> SpherePath:
    """The paths of :func:`plot_sphere_path`: the joint's segment direction at every frame.

    Parameters are those of :func:`trajectories`.  The segment is the drawn one (e.g. the
    forearm for ``"l_elbow"``), else the way to the first child, else forward (+Z).  A
    direction does not show a twist about the segment itself.
    """
    return _sphere_path(trajectories(source, joint, methods, key_frames=key_frames))


def quaternion_slice_data(q0: npt.ArrayLike, q1: npt.ArrayLike, t: npt.ArrayLike | None = None, *,
                          shortest_path: bool = True) -> QuaternionSlice:
    """nlerp and slerp between two quaternions, in the plane through them and the origin.

    Parameters
    ----------
    q0, q1 : array_like, shape (4,)
        Unit quaternions (w, x, y, z).
    t : array_like, shape (N,), optional
        Parameters to sample, default ``0, 1/8, ..., 1``.
    shortest_path : bool
        Use ``-q1`` if it is nearer ``q0`` (what humocap's interpolation does).

    Returns
    -------
    QuaternionSlice

    Raises
    ------
    HumocapError
        If ``q0`` and ``q1`` are the same rotation (no plane), or not single quaternions.

    Examples
    --------
    >>> from humocap.rotations import quat_from_axis_angle
    >>> s = quaternion_slice_data([1, 0, 0, 0], quat_from_axis_angle([0, 0, 1], np.pi / 2), [0.25])
    >>> round(float(s.nlerp_deg[0]), 3), round(float(s.slerp_deg[0]), 3)
    (21.598, 22.5)
    """
    q0, q1 = check_quat(q0, "q0"), check_quat(q1, "q1")
    if q0.shape != (4,) or q1.shape != (4,):
        raise HumocapError(f"q0, q1: expected single quaternions (4,), got {q0.shape} and {q1.shape}")
    t = np.linspace(0.0, 1.0, 9) if t is None else np.atleast_1d(np.asarray(t, dtype=float))
    flipped = bool(shortest_path and q0 @ q1 < 0)
    q1 = -q1 if flipped else q1
    d = float(q0 @ q1)
    perp = q1 - d * q0
    s = float(np.linalg.norm(perp))
    if s < 1e-12:
        raise HumocapError("q0, q1: the same rotation (q1 = ±q0): there is no plane to draw")
    omega = float(np.arctan2(s, d))
    p1 = np.array([np.cos(omega), np.sin(omega)])
    chord = (1 - t)[:, None] * np.array([1.0, 0.0]) + t[:, None] * p1
    nl = chord / np.linalg.norm(chord, axis=1, keepdims=True)
    sl = np.column_stack([np.cos(t * omega), np.sin(t * omega)])
    return QuaternionSlice(t, omega, flipped, chord, nl, sl, _rotation_deg(nl), _rotation_deg(sl))


def _rotation_deg(points: np.ndarray) -> np.ndarray:
    """Rotation angle from q0 (degrees) of points (N, 2) of the slice's circle: twice their angle."""
    return np.degrees(2 * np.arctan2(points[:, 1], points[:, 0]))


def interpolation_table(source: Source, joint=None, methods: Sequence[str] | str | None = None, *,
                        key_frames: npt.ArrayLike | None = None) -> InterpolationTable:
    """Path length against geodesic angle and speed evenness, per key segment and method.

    Parameters
    ----------
    source : KeyframeSet or Motion
    joint : str, int or sequence of them, optional
        Default: every joint that turns between some pair of keys.
    methods, key_frames
        As for :func:`trajectories`.  A Motion without keys is one segment, first to last frame.

    Returns
    -------
    InterpolationTable
        Rows in joint, segment, method order (see :class:`InterpolationTable`).
    """
    skeleton = _skeleton(source)
    joints = None if joint is None else _joint_list(skeleton, joint)
    rows = []
    for tr in _trajectories(source, joints, methods, key_frames):
        bounds = tr.key_frames if len(tr.key_frames) > 1 else np.array([0, len(tr.frames) - 1])
        segment_rows = []
        for a, b in pairwise(bounds):
            for label in tr.labels:
                q = tr.quats[label][a:b + 1]
                speed = tr.speed(label)[a:b]
                fastest, slowest = speed.max(), speed.min()
                ratio = np.nan if fastest < 1e-12 else (np.inf if slowest < 1e-12 else fastest / slowest)
                segment_rows.append({
                    "joint": tr.joint, "start": int(a), "end": int(b), "method": label,
                    "geodesic_deg": float(np.degrees(_quat.angle(q[0], q[-1]))),
                    "path_deg": float(np.degrees(np.sum(speed) / tr.fps)), "speed_ratio": float(ratio)})
        moves = any(r["path_deg"] > 1e-9 for r in segment_rows)
        if joint is not None or moves:
            rows.extend(segment_rows)
    return InterpolationTable(tuple(rows))


