"""Pose errors: how far one set of 3D points is from another.

One job: the field's two measures of a 3D pose's error, **MPJPE** (mean per-joint position
error) and **PA-MPJPE** (the same after the Procrustes alignment: the scale, rotation and
translation that best map the estimate onto the reference, Umeyama's closed form), used by
the benchmarks, the notebooks and the tests.

Conventions: two arrays ``(N, 3)`` of the same points in the same order and units (metres in
humocap); a row with a NaN in either array is left out of both.  The results are in those
units.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from .errors import HumocapError

__all__ = ["mpjpe", "pa_mpjpe", "procrustes_align"]


def _pair(x: npt.ArrayLike, y: npt.ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    a, b = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    if a.ndim != 2 or a.shape[1] != 3 or a.shape != b.shape:
        raise HumocapError(f"points: expected two arrays of the same shape (N, 3), got {a.shape} and {b.shape}")
    ok = np.isfinite(a).all(axis=1) & np.isfinite(b).all(axis=1)
    if ok.sum() < 3:
        raise HumocapError(f"points: {int(ok.sum())} points are finite in both arrays; at least 3 are needed")
    return a[ok], b[ok]


def procrustes_align(x: npt.ArrayLike, y: npt.ArrayLike) -> np.ndarray:
    """``x`` (its finite rows) moved by the similarity that best maps it onto ``y``: the
    least-squares scale ``s``, rotation ``R`` (a proper one, det +1) and translation
    ``t`` of ``s R x + t`` (Umeyama 1991: ``R`` from the SVD of the cross-covariance, the
    sign of its last singular direction fixed so that no reflection is taken)."""
    a, b = _pair(x, y)
    ma, mb = a.mean(axis=0), b.mean(axis=0)
    a0, b0 = a - ma, b - mb
    u, s, vt = np.linalg.svd(a0.T @ b0)
    d = np.ones(3)
    d[2] = np.sign(np.linalg.det(u @ vt)) or 1.0
    r = (u * d) @ vt                                  # maps a0's rows onto b0's: a0 @ r
    denom = float(np.sum(a0 * a0))
    scale = float((s * d).sum()) / denom if denom > 0 else 1.0
    return scale * a0 @ r + mb


def mpjpe(x: npt.ArrayLike, y: npt.ArrayLike) -> float:
    """Mean distance between corresponding points (no alignment)."""
    a, b = _pair(x, y)
    return float(np.mean(np.linalg.norm(a - b, axis=1)))


def pa_mpjpe(x: npt.ArrayLike, y: npt.ArrayLike) -> float:
    """Mean distance between corresponding points after :func:`procrustes_align` of ``x``
    onto ``y``."""
    _, b = _pair(x, y)
    return float(np.mean(np.linalg.norm(procrustes_align(x, y) - b, axis=1)))
