"""Key-frame advice: where to put the fewest keys so that interpolation stays within a bound.

:func:`suggest_keys` answers "which frames of this motion should I pose?" for a motion
that exists (motion capture, or a dense rough fit), for a chosen interpolation method and
an error bound.  :func:`rebuild` and :func:`rotation_errors` are the measuring tools it is
checked with (also used by :mod:`humocap.study`).

Error measure: the **geodesic angle** between a joint's rebuilt and original *local*
rotation (:func:`humocap.rotations.quat_angle`), per joint and frame; and optionally the
distance between the rebuilt and original root position.  Rebuilding is exactly what
:meth:`humocap.KeyframeSet.interpolate` does with keys taken from the motion (keys without
entered Euler angles: decomposed in each joint's order and unwrapped; root translation
linear, cubic with ``"spline"``).
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence

import numpy as np

from . import _quat
from ._validation import check_positive
from .errors import GimbalLockWarning, HumocapError
from .interpolation import Method, check_method, interpolate_rotations
from .motion import Motion, interpolate_positions
from .rotations import euler_from_quat_per_joint, make_continuous

__all__ = ["rebuild", "rebuild_rotations", "rotation_errors", "suggest_keys", "uniform_keys"]

#: Elements (segments x interior frames x joints) evaluated per vectorised block.
_BLOCK = 1_000_000


# ----------------------------------------------------------------------------- helpers
def uniform_keys(n_frames: int, every: int) -> np.ndarray:
    """One key every ``every`` frames from frame 0, plus the last frame: ``[0, N, 2N, ..., F-1]``."""
    if isinstance(every, bool) or int(every) != every or every < 1:
        raise HumocapError(f"every: expected a whole number of frames >= 1, got {every!r}")
    if n_frames < 1:
        raise HumocapError(f"n_frames: expected at least one frame, got {n_frames!r}")
    keys = np.arange(0, n_frames, int(every))
    return keys if keys[-1] == n_frames - 1 else np.append(keys, n_frames - 1)


def rebuild(motion: Motion, keys: Sequence[int], method: Method = "slerp") -> Motion:
    """The motion rebuilt at every frame from its own poses at ``keys`` by ``method``.

    The same as building a :class:`humocap.KeyframeSet` from ``motion.pose(k)`` for each key
    and calling ``interpolate(method)`` (keys without entered Euler angles), but without
    the per-key objects.  Per-frame joint ``offsets`` (BVH joints with position channels),
    which key frames do not carry, are kept from ``motion``.
    """
    keys = _check_keys(keys, len(motion))
    method = check_method(method)
    kt = keys.astype(float)
    t = np.arange(len(motion), dtype=float)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", GimbalLockWarning)   # of an Euler decomposition
        rot = interpolate_rotations(kt, motion.rotations[keys], t, method,
                                    order=list(motion.skeleton.euler_orders), extrapolate="hold")
    root = interpolate_positions(kt, motion.root_positions[keys], t, cubic=method == "spline")
    return Motion(root, rot, motion.fps, motion.skeleton, motion.offsets)


def rebuild_rotations(motion: Motion, keys: Sequence[int], method: Method,
                      joints: Sequence[int | str]) -> np.ndarray:
    """Rotations (F, len(joints), 4) of :func:`rebuild` for some joints only (the cheap way
    to measure a few joints of a long clip)."""
    keys = _check_keys(keys, len(motion))
    method = check_method(method)
    joints = np.array([motion.skeleton.joint_index(j) for j in joints], dtype=np.intp)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", GimbalLockWarning)
        return interpolate_rotations(keys.astype(float), motion.rotations[keys][:, joints],
                                     np.arange(len(motion), dtype=float), method,
                                     order=[motion.skeleton.euler_orders[j] for j in joints],
                                     extrapolate="hold")


def rotation_errors(a: Motion | np.ndarray, b: Motion | np.ndarray) -> np.ndarray:
    """Geodesic angle (radians, ``(F, J)``) between two motions' local joint rotations."""
    qa = a.rotations if isinstance(a, Motion) else np.asarray(a, float)
    qb = b.rotations if isinstance(b, Motion) else np.asarray(b, float)
    if qa.shape != qb.shape:
        raise HumocapError(f"motions differ in shape: {qa.shape} and {qb.shape}")
    return _quat.angle(qa, qb)


def _check_keys(keys, n_frames: int) -> np.ndarray:
    k = np.asarray(keys)
    if k.ndim != 1 or k.size == 0 or not np.issubdtype(k.dtype, np.integer):
        raise HumocapError("keys: expected a non-empty list of whole frame indices")
    if np.any(np.diff(k) <= 0) or k[0] < 0 or k[-1] >= n_frames:
        raise HumocapError(f"keys: expected increasing frame indices within 0..{n_frames - 1}")
    return k.astype(np.intp)


def _joint_indices(motion: Motion, joints) -> np.ndarray:
    if joints is None:
        return np.arange(len(motion.skeleton))
    out = []
    for j in joints:
        if isinstance(j, str):
            out.append(motion.skeleton.index(j))
        elif isinstance(j, (int, np.integer)) and not isinstance(j, bool) and 0 <= j < len(motion.skeleton):
            out.append(int(j))
        else:
            raise HumocapError(f"joints: {j!r} is not a joint name or index of this skeleton")
    if not out:
        raise HumocapError("joints: expected at least one joint")
    return np.array(sorted(set(out)), dtype=np.intp)


# ----------------------------------------------------------------------------- segment tests
def _active_joints(q: np.ndarray, joints: np.ndarray, method: str, eps: float) -> np.ndarray:
    """The joints that can break the bound at all.

    A joint that never moves (every frame the same rotation) is rebuilt exactly by any
    method.  For slerp and nlerp, which follow the great-circle arc between two keys, so
    is a joint whose rotations all lie within ``eps / 2`` of one rotation ``c``: the arc
    between two of them stays in that ball (a cap of S³ narrower than a hemisphere is
    geodesically convex), so every rebuilt frame is within ``eps / 2 + eps / 2`` of the
    captured one.  (CMU skeletons have 8 such joints of 31: collars, hip joints, hands.)
    """
    qj = make_continuous(q[:, joints], axis=0)
    c = qj.mean(axis=0)
    norm = np.linalg.norm(c, axis=-1, keepdims=True)
    c = np.divide(c, norm, out=np.tile([1.0, 0.0, 0.0, 0.0], (len(joints), 1)), where=norm > 1e-9)
    spread = _quat.angle(qj, c[None]).max(axis=0)
    free = eps / 2 if method in ("slerp", "nlerp") else 1e-12
    moving = joints[spread > free]
    return moving if moving.size else joints[:1]


class _SegmentTester:
    """Vectorised "is segment [a, a + d] within the bound?" for many (a, d) pairs at once.

    Valid only for the *local* methods (euler, axis_angle, nlerp, slerp), whose in-between
    frames depend on the two end keys alone, and for the linear root translation.  A
    rotation error below ``eps`` is tested as ``|<q_interp, q_t>| >= cos(eps / 2)`` (the
    geodesic angle of unit quaternions is ``2 acos |<p, q>|``): no arctan per element.
    The segments may have different lengths: their in-between frames are laid out one
    after the other (ragged) and evaluated in blocks of about ``_BLOCK`` joint-frames.
    """

    def __init__(self, motion: Motion, joints: np.ndarray, method: str, eps: float,
                 max_position: float | None) -> None:
        joints = _active_joints(motion.rotations, joints, method, eps)
        self.q = np.ascontiguousarray(motion.rotations[:, joints])         # (F, J, 4)
        self.F, self.J = self.q.shape[:2]
        self.method = method
        self.cos_half = np.cos(eps / 2)
        self.root = motion.root_positions
        self.max_position = max_position
        if method == "axis_angle":
            self.v = _quat.rotvec(self.q)
        elif method == "euler":
            orders = [motion.skeleton.euler_orders[j] for j in joints]
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", GimbalLockWarning)
                self.e = euler_from_quat_per_joint(self.q, orders)         # (F, J, 3)
            self.groups = [(["XYZ".index(c) for c in o], np.array([i for i, x in enumerate(orders) if x == o]))
                           for o in dict.fromkeys(orders)]

    def ok(self, starts: np.ndarray, lengths: np.ndarray) -> np.ndarray:
        """Boolean per pair: every frame strictly inside [a, a + d] within the bound(s)."""
        starts = np.asarray(starts, dtype=np.intp)
        lengths = np.broadcast_to(np.asarray(lengths, dtype=np.intp), starts.shape)
        out = np.ones(len(starts), dtype=bool)
        inner = np.maximum(lengths - 1, 0)
        # blocks of consecutive pairs with about _BLOCK joint-frames each
        csum = np.cumsum(inner)
        block = np.searchsorted(csum, np.arange(0, csum[-1] if len(csum) else 0,
                                                max(1, _BLOCK // self.J)), side="right")
        edges = np.unique(np.concatenate([[0], block, [len(starts)]]))
        for lo, hi in zip(edges[:-1], edges[1:]):
            a, d, n_in = starts[lo:hi], lengths[lo:hi], inner[lo:hi]
            if not n_in.sum():
                continue
            seg = np.repeat(np.arange(len(a)), n_in)                 # segment of each element
            k = np.arange(len(seg)) - np.repeat(np.cumsum(n_in) - n_in, n_in) + 1
            t = a[seg] + k
            u = k / d[seg]
            bad = self._rot_bad(a, d, seg, t, u)
            if self.max_position is not None:
                p = (1 - u)[:, None] * self.root[a[seg]] + u[:, None] * self.root[(a + d)[seg]]
                bad |= np.linalg.norm(p - self.root[t], axis=-1) > self.max_position
            out[lo:hi] = np.bincount(seg[bad], minlength=len(a)) == 0
        return out

    def _rot_bad(self, a, d, seg, t, u) -> np.ndarray:
        """Per element (in-between frame): some joint is off by more than the bound."""
        b = a + d
        qt = self.q[t]                                               # (E, J, 4)
        uu = u[:, None]                                              # (E, 1)
        if self.method in ("slerp", "nlerp"):
            qa, qb = self.q[a], self.q[b]                            # (n, J, 4)
            c = np.einsum("njc,njc->nj", qa, qb)
            qb = qb * np.where(c < 0, -1.0, 1.0)[..., None]          # shortest path: q_b -> -q_b
            c = np.abs(c)
            g_at = np.einsum("ejc,ejc->ej", qt, qa[seg])             # <q_t, q_a>   (E, J)
            g_tb = np.einsum("ejc,ejc->ej", qt, qb[seg])             # <q_t, q_b'>
            if self.method == "slerp":
                theta = np.arccos(np.minimum(c, 1.0))
                s = np.sin(theta)
                tiny = (s < 1e-9)[seg]
                theta, s = theta[seg], np.where(s < 1e-9, 1.0, s)[seg]
                w0 = np.where(tiny, 1 - uu, np.sin((1 - uu) * theta) / s)
                w1 = np.where(tiny, uu, np.sin(uu * theta) / s)
                val = w0 * g_at + w1 * g_tb
            else:
                norm = np.sqrt((1 - uu) ** 2 + uu ** 2 + 2 * uu * (1 - uu) * c[seg])
                val = ((1 - uu) * g_at + uu * g_tb) / norm
        elif self.method == "axis_angle":
            v = (1 - uu[..., None]) * self.v[a][seg] + uu[..., None] * self.v[b][seg]
            val = np.einsum("ejc,ejc->ej", _quat.from_rotvec(v), qt)
        else:                                                        # euler, unwrapped step a -> b
            step = self.e[b] - self.e[a]
            step -= 2 * np.pi * np.round(step / (2 * np.pi))
            val = np.empty(qt.shape[:2])
            for axes, cols in self.groups:
                half = (self.e[a][:, cols][seg] + uu[..., None] * step[:, cols][seg]) / 2   # (E, Jg, 3)
                cs = [(np.cos(half[..., i]), np.sin(half[..., i])) for i in range(3)]
                qg = qt[:, cols]
                val[:, cols] = _euler_dot(axes, cs, [qg[..., c] for c in range(4)])
        return np.any(np.abs(val) < self.cos_half, axis=1)


def _euler_dot(axes, cs, qt) -> np.ndarray:
    """``<e1(a) e2(b) e3(c), q_t>`` from the half-angle cosines and sines ``cs`` and the
    components of ``q_t``, all (...) arrays; ``axes`` the order as axis numbers 0, 1, 2.

    The product is built one elementary rotation at a time: ``(w + v)(c + s e_l) =
    (wc - s v_l) + (c v + s w e_l + s v x e_l)``, 8 multiplications instead of 16, on
    separate component arrays (the same values as :func:`humocap.rotations.quat_from_euler`).
    """
    c0, s0 = cs[0]
    zero = np.zeros_like(c0)
    w, v = c0, [zero, zero, zero]
    v[axes[0]] = s0
    for (c, s), axis in zip(cs[1:], axes[1:]):
        y, z = (axis + 1) % 3, (axis + 2) % 3              # v x e_a = v_z e_y - v_y e_z (cyclic y, z)
        nv = [vi * c for vi in v]
        nv[axis] = nv[axis] + s * w
        nv[y] = nv[y] + s * v[z]
        nv[z] = nv[z] - s * v[y]
        w, v = w * c - s * v[axis], nv
    return w * qt[0] + v[0] * qt[1] + v[1] * qt[2] + v[2] * qt[3]


def _reach(tester: _SegmentTester, n_frames: int, max_gap: int) -> np.ndarray:
    """R[a]: how far a key at ``a`` may be followed by the next, assuming monotone validity.

    For every start at once: lengths 2, 4, 8, ... until one breaks the bound (or reaches the
    last frame / ``max_gap``), then bisection between the last good and the first bad
    length.  ``R[a]`` is a length that was tested good; if validity is monotone in the
    length (see :func:`suggest_keys`), every shorter one is good too.
    """
    a = np.arange(n_frames - 1)
    limit = np.minimum(n_frames - 1 - a, max_gap)
    lo = np.ones(n_frames - 1, dtype=np.intp)                      # known good (no frame inside)
    hi = limit + 1                                                  # known bad (or out of range)
    grow = np.flatnonzero(lo < limit)
    while grow.size:                                                # doubling
        d = np.minimum(2 * lo[grow], limit[grow])
        good = tester.ok(grow, d)
        lo[grow[good]] = d[good]
        hi[grow[~good]] = d[~good]
        grow = grow[good & (lo[grow] < limit[grow]) & (hi[grow] > limit[grow])]
    split = np.flatnonzero(hi - lo > 1)
    while split.size:                                               # bisection
        mid = (lo[split] + hi[split]) // 2
        good = tester.ok(split, mid)
        lo[split[good]] = mid[good]
        hi[split[~good]] = mid[~good]
        split = split[hi[split] - lo[split] > 1]
    return np.append(lo, 0)


def _fewest(reach: np.ndarray) -> list[int]:
    """Shortest path 0 -> F-1 where a key at a may be followed by any key in (a, a + R[a]]."""
    n = len(reach)
    cost = np.full(n, np.iinfo(np.int64).max)
    pred = np.full(n, -1)
    cost[0] = 1
    for a in range(n - 1):                     # every predecessor of a is < a: cost[a] is final
        lo, hi = a + 1, a + reach[a] + 1
        seg = cost[lo:hi]
        better = seg > cost[a] + 1
        seg[better] = cost[a] + 1
        pred[lo:hi][better] = a
    keys = [n - 1]
    while keys[-1] != 0:
        keys.append(int(pred[keys[-1]]))
    return keys[::-1]


def _violations(motion: Motion, keys: list[int], method: str, joints: np.ndarray, eps: float,
                max_position: float | None) -> np.ndarray:
    """Per frame, the error as a fraction of the bound (rotation or position, the worse)."""
    rot = rebuild_rotations(motion, keys, method, joints)
    ratio = _quat.angle(rot, motion.rotations[:, joints]).max(axis=1) / eps
    if max_position is not None:
        kt = np.asarray(keys, dtype=float)
        root = interpolate_positions(kt, motion.root_positions[np.asarray(keys)],
                                     np.arange(len(motion), dtype=float), cubic=method == "spline")
        ratio = np.maximum(ratio, np.linalg.norm(root - motion.root_positions, axis=1) / max_position)
    return ratio


# ----------------------------------------------------------------------------- public
def suggest_keys(motion: Motion, max_error_deg: float, method: Method = "slerp", *,
                 max_position_m: float | None = None, joints: Sequence[int | str] | None = None,
                 max_gap: int | None = None) -> list[int]:
    """The fewest key frames that rebuild ``motion`` by ``method`` within an error bound.

    Parameters
    ----------
    motion : Motion
        The motion to key (e.g. loaded from BVH, or a dense rough fit).
    max_error_deg : float
        Bound on the geodesic angle between every rebuilt and original local joint
        rotation, on every frame (degrees, > 0).
    method : {"euler", "axis_angle", "nlerp", "slerp", "spline"}
        How the frames between keys are rebuilt (see :func:`rebuild`).
    max_position_m : float, optional
        Also bound the root translation error (metres).
    joints : sequence of int or str, optional
        Bound only these joints (default all), e.g. to leave out joints whose capture
        flips by ~180° from one frame to the next (noise that any key set must key
        around: such a joint forces keys on both sides of every flip).
    max_gap : int, optional
        Longest allowed gap between keys, frames (default: no limit).

    Returns
    -------
    list of int
        Sorted frame indices, the first and last frame included.  Rebuilding with
        ``method`` from the poses at these frames keeps every bounded joint within
        ``max_error_deg`` (and the root within ``max_position_m``) on every frame: this is
        **verified** on the final result, whatever the method.

    Notes
    -----
    **Local methods** (``euler``, ``axis_angle``, ``nlerp``, ``slerp``; root translation
    linear): the frames between two keys ``a < b`` depend on those two keys alone (Euler
    angles are unwrapped step by step, so the step a→b is the same whatever came before).
    A key set is within the bound exactly when each of its segments is, so the fewest keys
    is a shortest path from frame 0 to frame F-1 whose edges are valid segments.

    1. *Segment test*, vectorised over many segments of different lengths at once (their
       in-between frames laid out one after another, all joints): the rotation error is
       tested as ``|<q_interp, q_t>| >= cos(eps / 2)``, a few multiplications per joint and
       frame.  Joints that cannot break the bound are skipped (constant ones; for slerp
       and nlerp, any joint whose whole motion fits in a ball of radius ``eps / 2``).
    2. *Reach*: for every start ``a`` at once, lengths 2, 4, 8, ... then bisection give
       ``R[a]``, a length tested good with ``R[a] + 1`` tested bad (or the end of the clip,
       or ``max_gap``): about ``2 log2(max R)`` vectorised rounds, ``O(F · R log R · J)``
       work, instead of ``O(F · R² · J)`` for testing every length.
    3. *DP*: shortest path over the edges ``a → a + d``, ``d <= R[a]`` (``O(F · max R)``).
       Bisection assumes that shorter is never worse, so the path's segments are then
       tested; a failing one ``a → a + d`` sets ``R[a] = d - 1`` and the DP runs again,
       until every segment of the path has been tested good (1–9 rounds on the real clips).
       So the bound holds by construction.
    4. *Removal pass*: any key whose removal keeps the bound (checked on the real rebuild)
       is dropped; it can only help.

    Optimality: let ``R*[a]`` be the largest length such that *every* segment from ``a``
    up to it is within the bound.  ``R[a] >= R*[a]`` always (``R[a] + 1`` was tested bad,
    and ``R[a]`` only ever drops to just below a length tested bad), so every key set made
    of such prefix-valid segments is a path of the DP's graph, and the result has no more
    keys than the best of them.  When validity is monotone in the length (a segment within
    the bound stays so when shortened from its end: the usual case), every valid key set
    is of that kind and the result is **the minimum**.  When it is not (a joint that swings
    out and back between two keys can make a longer segment fit and a shorter one fail),
    a valid longer segment beyond a failing length may be missed — never a wrong one
    accepted.  ``max_gap`` bounds every segment.

    **Spline**: its tangents come from the neighbouring keys, so a segment's error depends
    on the keys around it and no segment test is exact.  The keys are first chosen as for
    slerp (a spline through two keys is the slerp), then the real spline rebuild is checked
    on every frame; in every segment where the bound is broken a key is added at the worst
    frame, repeated until nothing is broken (this ends: with every frame a key the error is
    zero); then the removal pass (which often removes many: the spline is better than
    slerp where keys are dense).  The result is within the bound, but not guaranteed to be
    the minimum.

    The final result is checked on the real rebuild (:func:`rebuild`, geodesic angles) for
    every method, and repaired the same way if needed (only the rounding edge of the
    dot-product test can need it).

    Examples
    --------
    >>> from humocap.io import bvh
    >>> skeleton, motion = bvh.load("walk.bvh")
    >>> len(motion), motion.fps                                 # a CMU walk at 120 fps
    (994, 120.0)
    >>> keys = suggest_keys(motion, 5.0, "slerp")
    >>> len(keys), keys[:3], keys[-1]
    (157, [0, 3, 9], 993)
    """
    if not isinstance(motion, Motion):
        raise HumocapError(f"motion: expected a humocap Motion, got {type(motion).__name__}")
    method = check_method(method)
    max_error_deg = check_positive(max_error_deg, "max_error_deg", "angle in degrees")
    if max_position_m is not None:
        max_position_m = check_positive(max_position_m, "max_position_m", "distance in metres")
    n = len(motion)
    if max_gap is None:
        max_gap = max(n - 1, 1)
    elif isinstance(max_gap, bool) or int(max_gap) != max_gap or max_gap < 1:
        raise HumocapError(f"max_gap: expected a whole number of frames >= 1, got {max_gap!r}")
    if n <= 2:
        return list(range(n))
    joints_ix = _joint_indices(motion, joints)
    eps = float(np.radians(max_error_deg))
    local = "slerp" if method == "spline" else method
    tester = _SegmentTester(motion, joints_ix, local, eps, max_position_m)
    reach = _reach(tester, n, int(max_gap))
    # shortest path; its segments are tested, and a failing one shrinks its start's reach
    while True:
        keys = _fewest(reach)
        a = np.asarray(keys[:-1])
        d = np.diff(keys)
        good = tester.ok(a, d)
        if good.all():
            break
        reach[a[~good]] = d[~good] - 1
    keys = _repair(motion, keys, method, joints_ix, eps, max_position_m)
    keys = _removal_pass(motion, keys, method, joints_ix, eps, max_position_m, int(max_gap))
    return _repair(motion, keys, method, joints_ix, eps, max_position_m)


def _removal_pass(motion: Motion, keys: list[int], method: str, joints: np.ndarray, eps: float,
                  max_position: float | None, max_gap: int) -> list[int]:
    """Drop every key whose removal keeps the bound, checked on the real rebuild.

    Removing key ``i`` changes the frames between its neighbours (local methods) or
    between the keys two places either side (spline, whose tangents use the neighbouring
    keys); those frames depend on keys ``i - r - 1 .. i + r + 1`` only.  So keys ``r + 1``
    or more places apart (``r`` = 1 or 2) can be tried together: one rebuild tells for each
    of them whether its own frames stay within the bound.  Repeated over the phases
    ``i mod (2r)`` until a full round removes nothing.
    """
    r = 2 if method == "spline" else 1
    spacing = 2 * r
    changed = True
    while changed:
        changed = False
        for phase in range(spacing):
            ka = np.asarray(keys)
            cand = np.arange(1 + phase, len(ka) - 1, spacing)
            cand = cand[ka[cand + 1] - ka[cand - 1] <= max_gap]
            if not cand.size:
                continue
            ratio = _violations(motion, list(np.delete(ka, cand)), method, joints, eps, max_position)
            ok = []
            for i in cand:
                lo = ka[max(i - r, 0)]
                hi = ka[min(i + r, len(ka) - 1)]
                ok.append(ratio[lo:hi + 1].max() <= 1.0)
            ok = np.asarray(ok)
            if ok.any():
                keys = [int(k) for k in np.delete(ka, cand[ok])]
                changed = True
    return keys


def _repair(motion: Motion, keys: list[int], method: str, joints: np.ndarray, eps: float,
            max_position: float | None) -> list[int]:
    """Check the real rebuild on every frame; where a segment breaks the bound, add a key
    at its worst frame; repeat until nothing is broken."""
    n = len(motion)
    while True:
        ratio = _violations(motion, keys, method, joints, eps, max_position)
        bad = ratio > 1.0
        if not bad.any():
            return keys
        seg = np.searchsorted(np.asarray(keys), np.arange(n), side="right") - 1
        extra = []
        for s in np.unique(seg[bad]):
            inside = np.flatnonzero((seg == s) & bad)
            extra.append(int(inside[np.argmax(ratio[inside])]))
        if set(extra) <= set(keys):            # a key frame itself off by rounding: cannot improve
            raise HumocapError("suggest_keys: the bound is below the rounding error of the rebuild")
        keys = sorted(set(keys) | set(extra))
