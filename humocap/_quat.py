"""Unchecked quaternion kernels: the hot-path arithmetic behind :mod:`humocap.rotations`
and :mod:`humocap.interpolation`.

The conventions are those of :mod:`humocap.rotations` (Hamilton quaternions (w, x, y, z),
active rotations of column vectors, radians, intrinsic upper-case Euler orders).  These
functions trust their input: float64 arrays of unit quaternions ``(..., 4)``, vectors
``(..., 3)``, valid orders.  They never validate, never copy needlessly and never warn.
The public functions of :mod:`humocap.rotations` and :mod:`humocap.interpolation` check
their arguments and then call these (the ``*_impl`` idea of pytransform3d); modules of
humocap that have already checked their data call them directly.
"""

from __future__ import annotations

import numpy as np

__all__ = ["multiply", "conjugate", "apply", "matrix", "from_rotvec", "rotvec", "angle",
           "from_euler", "shortest", "slerp_basis", "slerp_eval", "slerp", "nlerp"]

_CONJ = np.array([1.0, -1.0, -1.0, -1.0])


def multiply(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Hamilton product ``p * q`` (rotate by ``q``, then by ``p``)."""
    pw, px, py, pz = np.moveaxis(p, -1, 0)
    qw, qx, qy, qz = np.moveaxis(q, -1, 0)
    return np.stack([
        pw * qw - px * qx - py * qy - pz * qz,
        pw * qx + px * qw + py * qz - pz * qy,
        pw * qy - px * qz + py * qw + pz * qx,
        pw * qz + px * qy - py * qx + pz * qw,
    ], axis=-1)


def conjugate(q: np.ndarray) -> np.ndarray:
    """The conjugate: the inverse rotation of a unit quaternion."""
    return q * _CONJ


def apply(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """``q`` applied to vectors ``v`` (..., 3): ``R(q) @ v``."""
    w = q[..., :1]
    u = q[..., 1:]
    t = 2.0 * np.cross(u, v)
    return v + w * t + np.cross(u, t)


def matrix(q: np.ndarray) -> np.ndarray:
    """Rotation matrices (..., 3, 3)."""
    w, x, y, z = np.moveaxis(q, -1, 0)
    xx, yy, zz = x * x, y * y, z * z
    xy, xz, yz = x * y, x * z, y * z
    wx, wy, wz = w * x, w * y, w * z
    m = np.stack([
        1 - 2 * (yy + zz), 2 * (xy - wz), 2 * (xz + wy),
        2 * (xy + wz), 1 - 2 * (xx + zz), 2 * (yz - wx),
        2 * (xz - wy), 2 * (yz + wx), 1 - 2 * (xx + yy),
    ], axis=-1)
    return m.reshape(q.shape[:-1] + (3, 3))


def from_rotvec(v: np.ndarray) -> np.ndarray:
    """Quaternions from rotation vectors ``axis * angle``."""
    angle = np.linalg.norm(v, axis=-1, keepdims=True)
    # sin(angle/2)/angle, written with sinc so it is exact at angle = 0
    scale = 0.5 * np.sinc(angle / (2 * np.pi))
    return np.concatenate([np.cos(angle / 2), v * scale], axis=-1)


def rotvec(q: np.ndarray) -> np.ndarray:
    """Rotation vectors with the angle in [0, pi]."""
    q = np.where(q[..., :1] < 0, -q, q)  # w >= 0: angle in [0, pi]
    w = q[..., :1]
    u = q[..., 1:]
    s = np.linalg.norm(u, axis=-1, keepdims=True)
    small = s < 1e-8
    # angle / s with angle = 2 atan2(s, w); series 2/w (1 - s^2 / 3w^2) for tiny s
    with np.errstate(all="ignore"):  # np.where evaluates both branches
        factor = np.where(small, (2.0 / w) * (1.0 - (s / w) ** 2 / 3.0),
                          2.0 * np.arctan2(s, w) / np.where(small, 1.0, s))
    return u * factor


def angle(q0: np.ndarray, q1: np.ndarray) -> np.ndarray:
    """Geodesic angle in [0, pi] from ``q0`` to ``q1`` (double-cover aware)."""
    r = multiply(conjugate(q0), q1)
    return 2.0 * np.arctan2(np.linalg.norm(r[..., 1:], axis=-1), np.abs(r[..., 0]))


def from_euler(angles: np.ndarray, order: str) -> np.ndarray:
    """Quaternions from intrinsic Euler angles (..., 3) in ``order``: q = q1(a) q2(b) q3(c)."""
    out = None
    for k, axis in enumerate(order):
        half = angles[..., k] / 2
        q = np.zeros(angles.shape[:-1] + (4,))
        q[..., 0] = np.cos(half)
        q[..., 1 + "XYZ".index(axis)] = np.sin(half)
        out = q if out is None else multiply(out, q)
    assert out is not None
    return out


def shortest(q0: np.ndarray, q1: np.ndarray) -> np.ndarray:
    """``q1`` or ``-q1``, whichever is within 90° of ``q0`` in R^4 (the shortest turn)."""
    return np.where(np.sum(q0 * q1, axis=-1, keepdims=True) < 0, -q1, q1)


def slerp_basis(q0: np.ndarray, q1: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Angle θ (...) from q0 to q1 in R^4 and the unit quaternion (..., 4) ⟂ q0 towards q1.

    With ``q1 = cos θ · q0 + sin θ · p``, slerp (equation 3 of the method),
    ``sin((1-t)θ)/sin θ · q0 + sin(tθ)/sin θ · q1``, is the same as ``cos(tθ) q0 + sin(tθ) p``:
    no division by sin θ, so it is exact at θ = 0 and unit without renormalising.
    """
    d = np.sum(q0 * q1, axis=-1, keepdims=True)
    p = q1 - d * q0
    s = np.linalg.norm(p, axis=-1, keepdims=True)
    theta = np.arctan2(s, d)[..., 0]          # accurate near 0, unlike arccos(d)
    return theta, np.divide(p, s, out=np.zeros_like(p), where=s > 0)


def slerp_eval(q0: np.ndarray, theta: np.ndarray, p: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Slerp at ``t`` from a :func:`slerp_basis`."""
    a = t * theta
    return np.cos(a)[..., None] * q0 + np.sin(a)[..., None] * p


def slerp(q0: np.ndarray, q1: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Slerp of unit quaternions with the signs as given (no shortest-path choice)."""
    theta, p = slerp_basis(q0, q1)
    return slerp_eval(q0, theta, p, t)


def nlerp(q0: np.ndarray, q1: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Normalised lerp of unit quaternions with the signs as given."""
    out = (1 - t)[..., None] * q0 + t[..., None] * q1
    return out / np.linalg.norm(out, axis=-1, keepdims=True)
