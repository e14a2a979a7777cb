"""Interpolating rotations between key frames: the five methods and the metrics that compare them.

Quaternions are (w, x, y, z), unit, shape ``(..., 4)``; angles are radians (see
:mod:`humocap.rotations`).  Key arrays have the keys first: ``key_quats`` is
``(K, ..., 4)`` for ``K`` key times, and results are ``(T, ..., 4)`` for ``T`` query times.

The methods of :func:`interpolate_rotations`:

``"euler"``
    linear in each key's Euler angles (per-joint order), the naive way of a curve editor.
    Angles decomposed from the keys are unwrapped by multiples of 2*pi to the nearest
    value of the previous key's, so the detour that remains is Euler lerp's own, not a
    wrap-around; angles given as ``key_euler`` (as a user entered them) are used as is.
``"axis_angle"``
    linear in rotation vectors (``axis * angle`` with the angle in [0, pi]).
``"nlerp"``
    linear in the quaternion's four components, then normalised (equation 2 of the
    method): the right path, but uneven angular speed (slow at the ends, fast in the middle).
``"slerp"``
    spherical linear interpolation (equation 3): the great-circle arc at constant speed,
    ``q(t) = sin((1-t)θ)/sin θ · q0 + sin(tθ)/sin θ · q1``.
``"spline"``
    a C¹ cubic quaternion curve through all keys (Kim, Kim & Shin 1995, the cumulative
    cubic Bézier form), with Catmull-Rom style angular velocities at the keys that
    account for uneven key spacing.  It reduces to slerp for a rotation about a fixed
    axis at constant speed.

The **double cover**: ``q`` and ``-q`` are the same orientation.  ``nlerp``, ``slerp`` and
``spline`` take the *shortest path* between consecutive keys (the sign of the second key
is chosen so the two lie within 90° in R^4, i.e. the rotation between them is at most 180°).
Two keys a half-turn (180°) apart are ambiguous: which way round is decided by rounding.
A turn of more than 180° between keys therefore needs an extra key (the method's rule;
:meth:`humocap.KeyframeSet.check` reports it).
"""

from __future__ import annotations

from typing import Literal

import numpy as np
import numpy.typing as npt

from . import _quat
from ._validation import check_array, check_quat, check_times
from .errors import HumocapError
from .rotations import euler_from_quat_per_joint, make_continuous, quat_from_euler_per_joint

__all__ = ["METHODS", "check_method", "slerp", "nlerp", "interpolate_rotations", "angular_speed", "path_length"]

METHODS = ("euler", "axis_angle", "nlerp", "slerp", "spline")

Method = Literal["euler", "axis_angle", "nlerp", "slerp", "spline"]


def check_method(method: object, name: str = "method", *, allowed: tuple[str, ...] = METHODS) -> Method:
    """``method`` if it is one of ``allowed`` (default :data:`METHODS`), else a clear error.

    >>> check_method("slerp")
    'slerp'
    >>> check_method("lerp")
    Traceback (most recent call last):
    ...
    humocap.errors.HumocapError: method: expected one of euler, axis_angle, nlerp, slerp, spline, got 'lerp'
    """
    if not isinstance(method, str) or method not in allowed:
        raise HumocapError(f"{name}: expected one of {', '.join(allowed)}, got {method!r}")
    return method  # type: ignore[return-value]


# ----------------------------------------------------------------------------- two-key rules
def _two_key(rule, q0, q1, t, shortest_path: bool) -> np.ndarray:
    q0 = check_quat(q0, "q0")
    q1 = check_quat(q1, "q1")
    t = check_array(t, "t")
    if shortest_path:
        q1 = _quat.shortest(q0, q1)
    elif np.any(np.sum(q0 * q1, axis=-1) < -1 + 1e-12):
        raise HumocapError("q0, q1: opposite quaternions (a 360° turn) have no unique "
                           f"{'slerp' if rule is _quat.slerp else 'nlerp'} path")
    shape = np.broadcast_shapes(q0.shape[:-1], q1.shape[:-1], t.shape)
    return rule(np.broadcast_to(q0, shape + (4,)), np.broadcast_to(q1, shape + (4,)),
                np.broadcast_to(t, shape))


def slerp(q0: npt.ArrayLike, q1: npt.ArrayLike, t: npt.ArrayLike, *,
          shortest_path: bool = True) -> np.ndarray:
    """Spherical linear interpolation from ``q0`` (t = 0) to ``q1`` (t = 1).

    Parameters
    ----------
    q0, q1 : array_like, shape (..., 4)
        Unit quaternions (w, x, y, z).
    t : array_like, shape (...)
        Interpolation parameter; broadcasts with the quaternions' leading dimensions.
        Values outside [0, 1] extrapolate along the same great circle.
    shortest_path : bool
        Use ``-q1`` where it is closer, so the rotation is at most 180° (default).
        With ``False`` the path follows the given signs (a turn of up to 360°).

    Returns
    -------
    ndarray, shape (..., 4)
        Constant angular speed: the angle from ``q0`` is ``t`` times the angle to ``q1``.

    Examples
    --------
    >>> from humocap.rotations import quat_from_axis_angle, quat_angle
    >>> q = slerp([1, 0, 0, 0], quat_from_axis_angle([0, 0, 1], np.pi / 2), 0.25)
    >>> round(float(np.degrees(quat_angle(q))), 9)
    22.5
    """
    return _two_key(_quat.slerp, q0, q1, t, shortest_path)


def nlerp(q0: npt.ArrayLike, q1: npt.ArrayLike, t: npt.ArrayLike, *,
          shortest_path: bool = True) -> np.ndarray:
    """Normalised linear interpolation: ``normalise((1 - t) q0 + t q1)``.

    Same arguments as :func:`slerp`.  The path is slerp's great circle, traversed with
    uneven speed: for a 90° pair, t = 1/4, 1/2, 3/4 give 21.598°, 45°, 68.402°.
    """
    return _two_key(_quat.nlerp, q0, q1, t, shortest_path)


# ----------------------------------------------------------------------------- many keys
def _segments(key_times: np.ndarray, times: np.ndarray,
              extrapolate: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Segment index and local parameter in [0, 1] for each query time."""
    lo, hi = key_times[0], key_times[-1]
    if extrapolate == "raise":
        out = (times < lo) | (times > hi)
        if np.any(out):
            bad = times[out][0]
            raise HumocapError(
                f"times: {bad:g} is outside the key range [{lo:g}, {hi:g}]; pass "
                "extrapolate='hold' to hold the first and last key poses")
    elif extrapolate != "hold":
        raise HumocapError(f"extrapolate: expected 'raise' or 'hold', got {extrapolate!r}")
    times = np.clip(times, lo, hi)
    if len(key_times) == 1:
        return np.zeros(len(times), dtype=np.intp), np.zeros(len(times)), times
    seg = np.clip(np.searchsorted(key_times, times, side="right") - 1, 0, len(key_times) - 2)
    h = key_times[seg + 1] - key_times[seg]
    return seg, (times - key_times[seg]) / h, times


def _orders(order: str | list[str], batch: tuple[int, ...]) -> list[str]:
    """One Euler order per element of the batch dimensions."""
    n = int(np.prod(batch)) if batch else 1
    orders = [order] * n if isinstance(order, str) else list(order)
    if len(orders) != n:
        raise HumocapError(f"order: expected one Euler order or {n} (one per joint), got {len(orders)}")
    return orders


def _unwrap_keys(angles: np.ndarray) -> np.ndarray:
    """Shift each key's angles by multiples of 2π to be nearest the previous key's."""
    steps = np.diff(angles, axis=0)
    steps -= 2 * np.pi * np.round(steps / (2 * np.pi))
    return np.concatenate([angles[:1], angles[:1] + np.cumsum(steps, axis=0)], axis=0)


def _spline_tangents(key_times: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Body-frame angular velocity (K, ..., 3), rad per time unit, at each key."""
    h = np.diff(key_times).reshape((-1,) + (1,) * (q.ndim - 1))
    # mean angular velocity over each segment, in the frame of either end (the axis of a
    # relative rotation is the same vector in both frames)
    v = _quat.rotvec(_quat.multiply(_quat.conjugate(q[:-1]), q[1:])) / h
    if len(v) == 1:
        return np.concatenate([v, v], axis=0)
    inner = (h[1:] * v[:-1] + h[:-1] * v[1:]) / (h[:-1] + h[1:])
    return np.concatenate([v[:1], inner, v[-1:]], axis=0)


def _spline(key_times: np.ndarray, q: np.ndarray, seg: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Cumulative cubic Bézier quaternion curve (Kim, Kim & Shin 1995), C¹ at the keys.

    On segment i with duration h and key angular velocities w_i, w_{i+1} (rotation
    vectors per unit time), the control rotations are a = q_i exp(w_i h / 3) and
    b = q_{i+1} exp(-w_{i+1} h / 3) (exp of a rotation vector), and
    q(u) = q_i exp(r1 β1(u)) exp(r2 β2(u)) exp(r3 β3(u)) with r1, r2, r3 the rotation
    vectors of q_i⁻¹ a, a⁻¹ b and b⁻¹ q_{i+1}, and the cumulative Bernstein bases
    β1 = 1 - (1-u)³, β2 = 3u² - 2u³, β3 = u³.  The body angular velocity leaving and
    entering each key is w_i on both sides: C¹.
    """
    w = _spline_tangents(key_times, q)
    h = np.diff(key_times).reshape((-1,) + (1,) * (q.ndim - 1))
    r1 = w[:-1] * (h / 3)           # rotation vectors (= 2 log) of the three factors
    r3 = w[1:] * (h / 3)
    a = _quat.multiply(q[:-1], _quat.from_rotvec(r1))
    b = _quat.multiply(q[1:], _quat.from_rotvec(-r3))
    r2 = _quat.rotvec(_quat.multiply(_quat.conjugate(a), b))
    uu = u[..., None]
    out = q[:-1][seg]
    for r, beta in ((r1, 1 - (1 - uu) ** 3), (r2, uu * uu * (3 - 2 * uu)), (r3, uu ** 3)):
        axis, angle = _axis_and_angle(r)                 # once per segment
        half = angle[seg] * beta / 2                     # exp(β r) = (cos(β|r|/2), sin(β|r|/2) r̂)
        out = _quat.multiply(out, np.concatenate([np.cos(half), np.sin(half) * axis[seg]], axis=-1))
    return out


def _axis_and_angle(r: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unit axes (..., 3) (zero for no rotation) and angles (..., 1) of rotation vectors."""
    angle = np.linalg.norm(r, axis=-1, keepdims=True)
    return np.divide(r, angle, out=np.zeros_like(r), where=angle > 0), angle


def interpolate_rotations(key_times: npt.ArrayLike, key_quats: npt.ArrayLike,
                          times: npt.ArrayLike, method: Method = "slerp", *,
                          order: str | list[str] = "XYZ",
                          key_euler: npt.ArrayLike | None = None,
                          extrapolate: Literal["raise", "hold"] = "raise") -> np.ndarray:
    """Orientations at ``times`` from key orientations, by one of :data:`METHODS`.

    Parameters
    ----------
    key_times : array_like, shape (K,)
        Strictly increasing key times (any unit, e.g. frame indices).
    key_quats : array_like, shape (K, ..., 4)
        Key orientations (w, x, y, z); e.g. ``(K, J, 4)`` for J joints.
    times : array_like, shape (T,)
        Query times.
    method : {"euler", "axis_angle", "nlerp", "slerp", "spline"}
        See the module documentation.
    order : str or list of str
        Intrinsic Euler order for ``"euler"``: one for all, or one per element of the
        batch dimensions (per joint).
    key_euler : array_like, shape (K, ..., 3), optional
        For ``"euler"``: the Euler angles (radians) as the user entered them, used instead
        of decomposing the keys (they may lie on another branch, e.g. beyond ±180°).
    extrapolate : {"raise", "hold"}
        Times outside the key range raise, or hold the first/last key pose.

    Returns
    -------
    ndarray, shape (T, ..., 4)
        Unit quaternions.  Sign follows the computation (not canonicalised).

    Raises
    ------
    HumocapError
        Non-increasing key times, mismatched shapes, unknown method, times out of range.
    """
    key_times = check_times(key_times, "key_times", increasing=True)
    q = check_quat(key_quats, "key_quats")
    times = check_times(times, "times")
    if q.ndim < 2 or len(q) != len(key_times):
        raise HumocapError(f"key_quats: expected shape ({len(key_times)}, ..., 4) for "
                           f"{len(key_times)} key times, got {q.shape}")
    if len(key_times) == 0:
        raise HumocapError("key_times: at least one key is needed")
    method = check_method(method)
    seg, u, times = _segments(key_times, times, extrapolate)
    if len(key_times) == 1:
        return np.broadcast_to(q[0], (len(times),) + q.shape[1:]).copy()
    u = u.reshape((-1,) + (1,) * (q.ndim - 2))  # (T, 1, ...): broadcasts over the batch dims

    if method == "euler":
        orders = _orders(order, q.shape[1:-1])
        flat = q.reshape(len(q), len(orders), 4)
        if key_euler is None:
            angles = _unwrap_keys(euler_from_quat_per_joint(flat, orders))
        else:
            angles = check_array(key_euler, "key_euler", 3)
            if angles.shape[:-1] != q.shape[:-1]:
                raise HumocapError(f"key_euler: expected shape {q.shape[:-1] + (3,)}, got {angles.shape}")
            angles = angles.reshape(flat.shape[:-1] + (3,))
        w = u.reshape(-1, 1, 1)
        e = (1 - w) * angles[seg] + w * angles[seg + 1]
        return quat_from_euler_per_joint(e, orders).reshape((len(times),) + q.shape[1:])
    if method == "axis_angle":
        v = _quat.rotvec(q)
        return _quat.from_rotvec((1 - u[..., None]) * v[seg] + u[..., None] * v[seg + 1])
    # quaternion methods: put every key on the hemisphere of the previous one (shortest path)
    q = make_continuous(q, axis=0)
    if method == "nlerp":
        return _quat.nlerp(q[seg], q[seg + 1], u)
    if method == "slerp":
        theta, p = _quat.slerp_basis(q[:-1], q[1:])          # once per segment, not per frame
        return _quat.slerp_eval(q[:-1][seg], theta[seg], p[seg], u)
    return _spline(key_times, q, seg, u)


# ----------------------------------------------------------------------------- metrics
def angular_speed(quats: npt.ArrayLike, dt: float = 1.0) -> np.ndarray:
    """Angular speed between consecutive samples, radians per unit of ``dt``.

    Parameters
    ----------
    quats : array_like, shape (T, ..., 4)
        Orientations sampled every ``dt``.
    dt : float
        Sample spacing (e.g. ``1 / fps`` for radians per second, 1 for per frame).

    Returns
    -------
    ndarray, shape (T - 1, ...)
        ``quat_angle(q[i], q[i + 1]) / dt``: the geodesic angle, so the sign of each
        sample does not matter.
    """
    q = check_quat(quats, "quats")
    if q.ndim < 2:
        raise HumocapError(f"quats: expected a sequence (T, ..., 4), got shape {q.shape}")
    if not np.isfinite(dt) or dt <= 0:
        raise HumocapError(f"dt: expected a positive time step, got {dt!r}")
    return _quat.angle(q[:-1], q[1:]) / dt


def path_length(quats: npt.ArrayLike) -> np.ndarray:
    """Total angle turned along a sampled path (radians), shape (...).

    Compare with the geodesic ``quat_angle(quats[0], quats[-1])``: equal for slerp and
    nlerp, longer for Euler and axis-angle lerp when the keys differ about several axes.
    """
    return np.sum(angular_speed(quats, 1.0), axis=0)
