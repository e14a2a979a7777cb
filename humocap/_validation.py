"""Input checks shared by the public functions.

Public functions validate what they are given and return clean float64 arrays;
private helpers (``_name``) trust their inputs.  Every check raises
:class:`humocap.errors.HumocapError` (a ``ValueError``) naming the argument.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from .errors import HumocapError

# A quaternion whose norm is this close to 1 is left untouched, so that normalising
# is idempotent and saved keys round-trip bit for bit.
_UNIT_TOL = 1e-12


def check_array(a: npt.ArrayLike, name: str, last: int | tuple[int, ...] | None = None,
                *, min_ndim: int = 0) -> np.ndarray:
    """Return ``a`` as a finite float64 array whose trailing shape is ``last``."""
    try:
        arr = np.asarray(a, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise HumocapError(f"{name}: expected an array of numbers, got {type(a).__name__}") from exc
    if last is not None:
        tail = (last,) if isinstance(last, int) else tuple(last)
        if arr.ndim < len(tail) or arr.shape[arr.ndim - len(tail):] != tail:
            want = "(..., " + ", ".join(map(str, tail)) + ")"
            raise HumocapError(f"{name}: expected shape {want}, got {arr.shape}")
    if arr.ndim < min_ndim:
        raise HumocapError(f"{name}: expected at least {min_ndim} dimensions, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise HumocapError(f"{name}: contains NaN or infinite values")
    return arr


def check_quat(q: npt.ArrayLike, name: str = "q") -> np.ndarray:
    """Return ``q`` (shape ``(..., 4)``, w-x-y-z) as float64 unit quaternions.

    Raises if a quaternion has (near) zero norm.  Quaternions already unit to
    within 1e-12 are returned unchanged.
    """
    arr = check_array(q, name, 4)
    norm = np.linalg.norm(arr, axis=-1, keepdims=True)
    if np.any(norm < 1e-9):
        raise HumocapError(f"{name}: a quaternion has zero norm and is not a rotation")
    off = np.abs(norm - 1.0) > _UNIT_TOL
    if np.any(off):
        arr = np.where(off, arr / norm, arr)
    return arr


def check_positive(value: object, name: str, what: str = "number") -> float:
    """``value`` as a float if it is a finite real number > 0 (not a bool, not a string)."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.integer, np.floating)) \
            or not np.isfinite(value) or value <= 0:
        raise HumocapError(f"{name}: expected a positive {what}, got {value!r}")
    return float(value)


def check_times(t: npt.ArrayLike, name: str = "times", *, increasing: bool = False) -> np.ndarray:
    """Return a 1-D float64 array of times; with ``increasing``, strictly increasing."""
    arr = check_array(t, name)
    if arr.ndim != 1:
        raise HumocapError(f"{name}: expected a 1-D array of times, got shape {arr.shape}")
    if increasing:
        bad = np.flatnonzero(np.diff(arr) <= 0)
        if bad.size:
            i = int(bad[0])
            raise HumocapError(
                f"{name}: must be strictly increasing, but {name}[{i}] = {arr[i]:g} "
                f"and {name}[{i + 1}] = {arr[i + 1]:g}")
    return arr


def check_frame(frame: npt.ArrayLike, name: str = "frame_rgb") -> np.ndarray:
    """An image of shape ``(H, W, 3)``, ``uint8`` (RGB, or BGR where a caller says so)."""
    out = np.asarray(frame)
    if out.dtype != np.uint8 or out.ndim != 3 or out.shape[2] != 3:
        raise HumocapError(f"{name}: expected an RGB uint8 image (H, W, 3), got {out.dtype} {out.shape}")
    return out
