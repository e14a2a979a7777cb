"""Rotations as unit quaternions, batched over leading dimensions.

Conventions (the one place they are written; everything in humocap follows them):

* **Quaternions** are Hamilton quaternions stored **(w, x, y, z)**, scalar first
  (the ``[s, v]`` of the method), unit norm, shape ``(..., 4)``.  ``q`` and ``-q`` are
  the same rotation (the double cover); :func:`canonical` picks ``w >= 0``.
* Rotations are **active** and act on **column vectors**: ``v' = R @ v`` and
  ``quat_apply(q, v) == matrix_from_quat(q) @ v``.  ``quat_multiply(p, q)`` is the
  rotation ``q`` followed by ``p`` (as ``R_p @ R_q``).
* **Angles** are radians unless a function takes ``degrees=True``.
* **Euler angles** use the 12 **intrinsic** orders written in upper case, as in
  :class:`scipy.spatial.transform.Rotation`: ``"XYZ"`` rotates about x, then about the
  new y, then about the newest z, so ``R = Rx(a) @ Ry(b) @ Rz(c)``.  Angles are given in
  the order of the letters.  Decompositions warn near gimbal lock.
* **Axis-angle** is an axis (any non-zero length, normalised here) and an angle;
  a **rotation vector** is ``axis * angle``.
* scipy stores quaternions x-y-z-w: convert only through :func:`rotation_from_quat`
  and :func:`quat_from_rotation`.

Every public function validates its input and raises
:class:`humocap.errors.HumocapError` naming the argument; private ``_`` helpers trust
their input and are used on hot paths.
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence

import numpy as np
import numpy.typing as npt
from scipy.spatial.transform import Rotation

from . import _quat
from ._validation import check_array, check_quat
from .errors import GimbalLockWarning, HumocapError

__all__ = [
    "QUAT_IDENTITY", "EULER_ORDERS",
    "quat_multiply", "quat_conjugate", "quat_apply",
    "matrix_from_quat", "quat_from_matrix",
    "quat_from_axis_angle", "axis_angle_from_quat",
    "quat_from_rotvec", "rotvec_from_quat",
    "quat_from_euler", "euler_from_quat", "quat_from_euler_per_joint", "euler_from_quat_per_joint",
    "continuous_euler", "quat_angle", "canonical", "make_continuous",
    "rotation_from_quat", "quat_from_rotation",
]

QUAT_IDENTITY = np.array([1.0, 0.0, 0.0, 0.0])
QUAT_IDENTITY.setflags(write=False)

#: |cos b| (Tait-Bryan orders) or |sin b| (proper Euler orders) of the middle angle b below
#: which a decomposition is at gimbal lock (:class:`humocap.errors.GimbalLockWarning`).
GIMBAL_LOCK_TOL = 1e-7

#: The 12 intrinsic Euler orders: 6 Tait-Bryan (three different axes), 6 proper Euler.
EULER_ORDERS = ("XYZ", "XZY", "YXZ", "YZX", "ZXY", "ZYX",
                "XYX", "XZX", "YXY", "YZY", "ZXZ", "ZYZ")


# ----------------------------------------------------------------------------- public
def quat_multiply(p: npt.ArrayLike, q: npt.ArrayLike) -> np.ndarray:
    """Hamilton product ``p * q``: rotate by ``q`` first, then by ``p``.

    Parameters
    ----------
    p, q : array_like, shape (..., 4)
        Unit quaternions (w, x, y, z); leading dimensions broadcast.

    Returns
    -------
    ndarray, shape (..., 4)

    Examples
    --------
    >>> qz = quat_from_axis_angle([0, 0, 1], np.pi / 2)
    >>> np.round(quat_apply(quat_multiply(qz, qz), [1.0, 0, 0]), 12)
    array([-1.,  0.,  0.])
    """
    return _quat.multiply(check_quat(p, "p"), check_quat(q, "q"))


def quat_conjugate(q: npt.ArrayLike) -> np.ndarray:
    """Conjugate (the inverse of a unit quaternion), shape (..., 4)."""
    return _quat.conjugate(check_quat(q))


def quat_apply(q: npt.ArrayLike, v: npt.ArrayLike) -> np.ndarray:
    """Rotate vectors: ``quat_apply(q, v) == matrix_from_quat(q) @ v``.

    Parameters
    ----------
    q : array_like, shape (..., 4)
    v : array_like, shape (..., 3)
        Leading dimensions broadcast against ``q``'s.
    """
    return _quat.apply(check_quat(q), check_array(v, "v", 3))


def matrix_from_quat(q: npt.ArrayLike) -> np.ndarray:
    """Rotation matrices, shape (..., 3, 3), from quaternions (..., 4)."""
    return _quat.matrix(check_quat(q))


def quat_from_matrix(m: npt.ArrayLike) -> np.ndarray:
    """Quaternions (..., 4), canonical (w >= 0), from rotation matrices (..., 3, 3).

    Raises if a matrix is not a rotation (orthonormal with determinant +1) to 1e-6.
    """
    m = check_array(m, "m", (3, 3))
    eye = np.eye(3)
    ortho = np.abs(np.swapaxes(m, -1, -2) @ m - eye).max(axis=(-1, -2), initial=0.0)
    if np.any(ortho > 1e-6) or np.any(np.linalg.det(m) < 0):
        raise HumocapError("m: expected rotation matrices (orthonormal, determinant +1)")
    flat = m.reshape(-1, 3, 3)
    if flat.shape[0] == 0:
        return np.zeros(m.shape[:-2] + (4,))
    return canonical(quat_from_rotation(Rotation.from_matrix(flat))).reshape(m.shape[:-2] + (4,))


def quat_from_axis_angle(axis: npt.ArrayLike, angle: npt.ArrayLike) -> np.ndarray:
    """Quaternion for a rotation by ``angle`` (radians) about ``axis``.

    Parameters
    ----------
    axis : array_like, shape (..., 3)
        Rotation axis; normalised here, must not be zero.
    angle : array_like, shape (...)
        Broadcasts against ``axis[..., 0]``.

    Examples
    --------
    >>> np.round(quat_from_axis_angle([0, 0, 2], np.pi), 12)
    array([0., 0., 0., 1.])
    """
    axis = check_array(axis, "axis", 3)
    angle = check_array(angle, "angle")
    n = np.linalg.norm(axis, axis=-1, keepdims=True)
    if np.any(n < 1e-12):
        raise HumocapError("axis: a rotation axis has zero length")
    half = angle[..., None] / 2
    w, v = np.cos(half), np.sin(half) * (axis / n)
    lead = np.broadcast_shapes(w.shape[:-1], v.shape[:-1])
    return np.concatenate([np.broadcast_to(w, lead + (1,)), np.broadcast_to(v, lead + (3,))], axis=-1)


def axis_angle_from_quat(q: npt.ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    """Unit axis (..., 3) and angle in [0, pi] (...) of quaternions (..., 4).

    The identity has angle 0 and, by convention, axis (1, 0, 0).
    """
    v = _quat.rotvec(check_quat(q))
    angle = np.linalg.norm(v, axis=-1)
    axis = np.where(angle[..., None] > 0, v / np.where(angle > 0, angle, 1.0)[..., None],
                    np.array([1.0, 0.0, 0.0]))
    return axis, angle


def quat_from_rotvec(v: npt.ArrayLike) -> np.ndarray:
    """Quaternions (..., 4) from rotation vectors ``axis * angle`` (..., 3), radians."""
    return _quat.from_rotvec(check_array(v, "v", 3))


def rotvec_from_quat(q: npt.ArrayLike) -> np.ndarray:
    """Rotation vectors (..., 3), angle in [0, pi], from quaternions (..., 4)."""
    return _quat.rotvec(check_quat(q))


def _check_order(order: str) -> str:
    if not isinstance(order, str) or order not in EULER_ORDERS:
        raise HumocapError(
            f"order: expected one of the 12 intrinsic Euler orders {', '.join(EULER_ORDERS)} "
            f"(upper case), got {order!r}")
    return order


def rotation_from_quat(q: npt.ArrayLike) -> Rotation:
    """scipy ``Rotation`` from humocap quaternions (w, x, y, z): the only w-x-y-z → x-y-z-w door."""
    q = check_quat(q)
    return Rotation.from_quat(q.reshape(-1, 4)[:, [1, 2, 3, 0]]) if q.ndim != 1 \
        else Rotation.from_quat(q[[1, 2, 3, 0]])


def quat_from_rotation(rot: Rotation) -> np.ndarray:
    """Quaternions (w, x, y, z) from a scipy ``Rotation``: the only x-y-z-w → w-x-y-z door."""
    return np.asarray(rot.as_quat())[..., [3, 0, 1, 2]]


def quat_from_euler(angles: npt.ArrayLike, order: str = "XYZ", degrees: bool = False) -> np.ndarray:
    """Quaternions (..., 4) from intrinsic Euler angles (..., 3).

    Parameters
    ----------
    angles : array_like, shape (..., 3)
        Angles in the order of the letters of ``order``.
    order : str
        One of :data:`EULER_ORDERS` (intrinsic, upper case), e.g. ``"ZXY"``.
    degrees : bool
        Angles in degrees instead of radians.

    Examples
    --------
    >>> np.round(quat_from_euler([0, 0, 90], "XYZ", degrees=True), 6)
    array([0.707107, 0.      , 0.      , 0.707107])
    """
    order = _check_order(order)
    angles = check_array(angles, "angles", 3)
    if degrees:
        angles = np.deg2rad(angles)
    return _quat.from_euler(angles, order)


def euler_from_quat(q: npt.ArrayLike, order: str = "XYZ", degrees: bool = False) -> np.ndarray:
    """Intrinsic Euler angles (..., 3) of quaternions (..., 4).

    The first and third angles are in (-pi, pi]; the second in [-pi/2, pi/2] for
    Tait-Bryan orders and [0, pi] for proper Euler orders.

    Warns
    -----
    GimbalLockWarning
        Near gimbal lock, where the first and third axes line up and only their sum
        (or difference) is determined; the third angle is then set to zero.
    """
    order = _check_order(order)
    q = check_quat(q)
    flat = q.reshape(-1, 4)
    if not len(flat):
        return np.zeros(q.shape[:-1] + (3,))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)      # scipy's own; ours is below
        angles = rotation_from_quat(flat).as_euler(order)
    middle = angles[:, 1]
    # the first and third axes line up where cos(b) = 0 (Tait-Bryan) or sin(b) = 0 (proper)
    lock = np.abs(np.sin(middle) if order[0] == order[2] else np.cos(middle)) < GIMBAL_LOCK_TOL
    if np.any(lock):
        warnings.warn(
            f"gimbal lock in Euler order {order}: the first and third axes line up, so only "
            "their combined angle is defined; the third angle is set to zero", GimbalLockWarning,
            stacklevel=2)
    if degrees:
        angles = np.degrees(angles)
    return angles.reshape(q.shape[:-1] + (3,))


def _per_order(fn, values: np.ndarray, orders, width: int) -> np.ndarray:
    orders = list(orders)
    if values.ndim < 2 or values.shape[-2] != len(orders):
        raise HumocapError(f"orders: expected one Euler order per joint ({values.shape[-2:-1]} joints), "
                           f"got {len(orders)}")
    out = np.empty(values.shape[:-1] + (width,))
    for order in set(orders):                  # at most 12 distinct orders: vectorised per order
        cols = [i for i, o in enumerate(orders) if o == order]
        out[..., cols, :] = fn(values[..., cols, :], order)
    return out


def quat_from_euler_per_joint(angles: npt.ArrayLike, orders, degrees: bool = False) -> np.ndarray:
    """Quaternions (..., J, 4) from Euler angles (..., J, 3), joint j in order ``orders[j]``."""
    angles = check_array(angles, "angles", 3)
    if degrees:
        angles = np.deg2rad(angles)
    return _per_order(quat_from_euler, angles, orders, 4)


def euler_from_quat_per_joint(q: npt.ArrayLike, orders, degrees: bool = False) -> np.ndarray:
    """Euler angles (..., J, 3) of quaternions (..., J, 4), joint j in order ``orders[j]``."""
    return _per_order(lambda v, o: euler_from_quat(v, o, degrees), check_quat(q), orders, 3)


def _wrap(a: np.ndarray) -> np.ndarray:
    """Angles wrapped into [-π, π)."""
    return (a + np.pi) % (2 * np.pi) - np.pi


def continuous_euler(q: npt.ArrayLike, orders: str | Sequence[str], start: npt.ArrayLike | None = None,
                     degrees: bool = False) -> np.ndarray:
    """Euler angles of a path of rotations that change continuously: no 2π or branch jumps.

    Parameters
    ----------
    q : array_like, shape (F, 4) or (F, J, 4)
        A path of F orientations (of J joints).
    orders : str or sequence of str
        The Euler order (one for (F, 4); one per joint, or one for all, for (F, J, 4)).
    start : array_like, shape (3,) or (J, 3), optional
        Angles (radians) to continue from, e.g. the angles a user entered at the first
        frame; by default the first frame's principal decomposition.
    degrees : bool
        Return degrees.

    Returns
    -------
    ndarray, shape (F, 3) or (F, J, 3)

    Every rotation has two Euler triples (mod 2π): ``(a, b, c)`` and ``(a + π, π - b, c + π)``
    for three different axes (``(a + π, -b, c + π)`` when the first and last are the same).
    A decomposition returns the one with the middle angle in its principal range, so a path
    through ``b = ±90°`` jumps by 180° in ``a`` and ``c``.  Here each frame takes the triple
    (continued without 2π jumps) nearest to where the angles would be if they kept their
    rate (or nearest the last frame's after a jump of over 30° in one sample, as noisy
    capture has: a rate is not extrapolated from a glitch).  At gimbal lock only ``a + σc``
    (σ = ±1) is defined: the decomposition warns
    (:class:`~humocap.errors.GimbalLockWarning`), and the frame takes the split nearest that
    prediction, so a lerp of Euler angles through gimbal lock comes back exactly.

    Examples
    --------
    >>> turn = quat_from_euler(np.radians([[170, 0, 0], [-170, 0, 0]]), "XYZ")
    >>> np.round(np.degrees(continuous_euler(turn, "XYZ")[:, 0]), 6)
    array([170., 190.])
    """
    q = check_quat(q)
    if q.ndim not in (2, 3):
        raise HumocapError(f"q: expected a path of rotations (F, 4) or (F, J, 4), got shape {q.shape}")
    single = q.ndim == 2
    qj = q[:, None] if single else q
    n_joints = qj.shape[1]
    order_list = [orders] * n_joints if isinstance(orders, str) else list(orders)
    if len(order_list) == 1 and n_joints > 1:
        order_list *= n_joints
    if len(order_list) != n_joints:
        raise HumocapError(f"orders: expected one Euler order per joint ({n_joints}), got {len(order_list)}")
    st = None
    if start is not None:
        st = check_array(start, "start", 3).reshape(-1, 3)
        if st.shape[0] != n_joints:
            raise HumocapError(f"start: expected shape {(3,) if single else (n_joints, 3)}, "
                               f"got {np.shape(start)}")
    out = np.empty(qj.shape[:-1] + (3,))
    for order in set(order_list):
        cols = [j for j, o in enumerate(order_list) if o == order]
        out[:, cols] = _continuous(qj[:, cols], _check_order(order), None if st is None else st[cols])
    if degrees:
        out = np.degrees(out)
    return out[:, 0] if single else out


#: Change of an Euler angle per sample (radians) above which :func:`continuous_euler` stops
#: predicting by the rate (a jump in noisy data, not a smooth turn).
_MAX_RATE = np.radians(30.0)


def _continuous(q: np.ndarray, order: str, start: np.ndarray | None) -> np.ndarray:
    """:func:`continuous_euler` for (F, J, 4) rotations in one order."""
    if not len(q):
        return np.zeros(q.shape[:-1] + (3,))
    e = euler_from_quat(q, order)       # (F, J, 3); warns at gimbal lock, where the split is a guess
    proper = order[0] == order[2]
    alt = e + np.pi
    alt[..., 1] = -e[..., 1] if proper else np.pi - e[..., 1]
    locked = np.abs(np.sin(e[..., 1]) if proper else np.cos(e[..., 1])) < GIMBAL_LOCK_TOL
    # at lock, the sign σ with which the third angle adds to the first
    probe = _quat.from_euler(e + np.array([-0.1, 0.0, 0.1]), order)
    sigma = np.where(_quat.angle(probe, _quat.from_euler(e, order)) < 1e-6, 1.0, -1.0)
    out = np.empty_like(e)
    prev = e[0] if start is None else np.asarray(start, dtype=float)
    rate = np.zeros_like(prev)
    for i in range(len(e)):                  # sequential: each frame depends on the last ones
        ref = prev + rate
        near = ref + _wrap(np.stack([e[i], alt[i]]) - ref)          # (2, J, 3): both, continued
        pick = np.argmin(np.sum((near - ref) ** 2, axis=-1), axis=0)
        cur = np.where((pick == 0)[:, None], near[0], near[1])
        if np.any(locked[i]):
            s = sigma[i]
            w = _wrap(e[i, :, 0] + s * e[i, :, 2] - ref[:, 0] - s * ref[:, 2])
            at_lock = ref + np.stack([w / 2, _wrap(e[i, :, 1] - ref[:, 1]), s * w / 2], axis=-1)
            cur = np.where(locked[i][:, None], at_lock, cur)
        out[i] = cur
        if i:
            rate = cur - prev
            # a smooth path keeps its rate; a jump (noisy capture, a glitch) must not be
            # extrapolated, or the angles run away: continue from the last frame instead
            rate = np.where(np.abs(rate).max(axis=-1, keepdims=True) > _MAX_RATE, 0.0, rate)
        prev = cur
    return out


def quat_angle(q0: npt.ArrayLike, q1: npt.ArrayLike | None = None) -> np.ndarray:
    """Geodesic angle in [0, pi] between orientations (double-cover aware).

    ``quat_angle(q)`` is the rotation angle of ``q`` itself (its angle from the identity);
    ``quat_angle(q0, q1)`` is the angle of the rotation taking ``q0`` to ``q1``.
    ``q`` and ``-q`` are at angle 0.
    """
    q0 = check_quat(q0, "q0")
    q1 = np.broadcast_to(QUAT_IDENTITY, q0.shape) if q1 is None else check_quat(q1, "q1")
    return _quat.angle(q0, q1)


def canonical(q: npt.ArrayLike) -> np.ndarray:
    """The representative of each rotation with ``w > 0`` (ties at ``w = 0`` broken by x, y, z)."""
    q = check_quat(q)
    sign = np.zeros(q.shape[:-1])
    for c in range(4):  # first non-zero component decides
        sign = np.where(sign == 0, np.sign(q[..., c]), sign)
    return q * sign[..., None]


def make_continuous(q: npt.ArrayLike, axis: int = 0) -> np.ndarray:
    """Flip signs along ``axis`` so that neighbours lie in the same hemisphere (dot >= 0).

    Use before anything that treats quaternions as points of R^4 (lerp, splines,
    finite differences) on a sequence whose signs may jump, e.g. after
    :func:`canonical` or a conversion from matrices.
    """
    q = check_quat(q)
    if q.ndim < 2:
        raise HumocapError(f"q: expected a sequence of quaternions (n, ..., 4), got shape {q.shape}")
    ax = axis % (q.ndim - 1)  # an axis of the batch dimensions, never the (w, x, y, z) one
    q = np.moveaxis(q, ax, 0)
    dots = np.sum(q[1:] * q[:-1], axis=-1)
    flips = np.cumprod(np.where(dots < 0, -1.0, 1.0), axis=0)
    out = np.concatenate([q[:1], q[1:] * flips[..., None]], axis=0)
    return np.moveaxis(out, 0, ax)
