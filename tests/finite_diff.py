"""The fit's state nudged along one parameter, for finite-difference checks of its analytic
Jacobians (tests/test_fit.py, tests/test_fit_views.py)."""

from __future__ import annotations

import numpy as np

from humocap import _quat


def nudged(t: np.ndarray, q: np.ndarray, e: np.ndarray, k: int, h: float):
    """``(t, q, e)`` of a batch with parameter ``k`` moved by ``h``, in the solver's order:
    0–2 the root translation, 3–5 a small root rotation (about world axes, applied on the
    left), then the joints' Euler angles (joint 1 onwards, three each)."""
    tt, qq, ee = t.copy(), q.copy(), e.copy()
    if k < 3:
        tt[:, k] += h
    elif k < 6:
        w = np.zeros((len(q), 3))
        w[:, k - 3] = h
        qq = _quat.multiply(_quat.from_rotvec(w), q)
    else:
        ee[:, (k - 6) // 3 + 1, (k - 6) % 3] += h
    return tt, qq, ee
