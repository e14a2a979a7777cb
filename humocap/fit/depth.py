"""Depth ambiguity: the mirror solutions of limbs that project to the same pixels.

One job: list, rank and apply the depth alternatives of a fitted pose.

A **limb** is a joint that moves one segment with one end point: a joint with a single
child joint (hip → knee, knee → ankle, shoulder → elbow, elbow → wrist), or a joint
without child joints whose segment carries sites (ankle → toe, wrist → finger tip,
skullbase → top of the head: the site farthest from the joint).  Seen from the camera
centre C, the end point B lies on its camera ray ``C + s d``; the sphere of the
segment's length about the joint's centre A meets that ray twice, at ``s_B`` and at
``2 s_A - s_B`` (``s_A = (A - C)·d``, the foot of the perpendicular from A).  The
limb's **branch** is ``"far"`` when its end is farther along the ray than that foot
(``s_B > s_A``), else ``"near"``.  A **flip** moves the end to the other intersection by
the smallest rotation of the joint, and carries the limbs below along keeping their own
branches (each next end is put back on its ray at its segment's length from the moved
joint).  So the joints and the chain's end points keep their pixels exactly; other sites
of a segment (the heel, a knuckle, the ears) turn with it and move slightly; when a
lower segment cannot reach its ray any more the flip is marked ``exact=False``.
"""

from __future__ import annotations

import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from .. import _quat
from ..errors import GimbalLockWarning, HumocapError
from ..motion import Pose
from ..rotations import continuous_euler, quat_from_matrix
from . import _legal, _setup
from ._lm import State, evaluate, solve
from ._model import Model

__all__ = ["DepthAlternative", "limbs", "branch", "flip", "depth_alternatives",
           "flip_state", "branches_of_state", "choose_flips", "chains", "score_terms",
           "neighbour_directions", "inbetween",
           "KAPPA_LIMIT", "KAPPA_PRIOR", "KAPPA_NEIGHBOURS"]

#: Ranking weights (px² per rad²) of a branch's limit violation (what is left beyond the
#: limits once the flip is brought inside them where the same points allow it), its
#: distance to the prior pose and its bone directions' distance to the neighbouring keys.
#: Both branches of a limb are scored alike: the pose's own as it is, the other as its
#: flip kept inside the limits and refitted inside them (a raw flip's excess, against a
#: pose fitted inside the limits, favoured whichever branch the pose was on: from a fit on
#: the wrong branch the truth came first on 66 % of limbs, against 92 % from the true
#: one, bench_fit's oracle).
KAPPA_LIMIT = 2000.0
KAPPA_PRIOR = 100.0
KAPPA_NEIGHBOURS = 2000.0

#: Solver iterations that refit each flipped pose before it is scored.
REFIT_ITER = 25

#: How much better (px², in the ranking's score) another branch must be for a fit from the
#: user's pose (``init``) to take it instead of the pose's own: the neighbouring keys'
#: direction 10° nearer.  Below it the branches are a near tie, and a limb that flipped on
#: one release and back on the next would jump in 3D with no new evidence about it.
KEEP_MARGIN = KAPPA_NEIGHBOURS * np.radians(10.0) ** 2


@dataclass(frozen=True)
class DepthAlternative:
    """One depth branch of one limb, with the costs that rank it.

    Attributes
    ----------
    limb : str
        The joint that moves the limb's segment.
    end : str
        The end point (joint or site) whose depth is ambiguous.
    branch : str
        ``"near"`` or ``"far"``: the end nearer or farther along its camera ray than the
        foot of the perpendicular from the joint (see the module documentation).
    pose : Pose
        The whole pose with this branch (refitted to the targets when ranked with
        ``refit=True``).
    current : bool
        Whether this is the branch of the pose that was given.
    rms_px : float
        Reprojection RMS of this pose over the targets.
    limit_deg : float
        How far (degrees, summed over angles) this branch lies beyond the joint limits:
        the pose's own as given; the other branch's flip once brought inside the limits
        where the same points allow it (another Euler triple, a turn of a segment about
        its bone), before the refit.
    prior_deg : float
        Geodesic angle (degrees, summed over the limb's joints) from the prior pose.
    neighbours_deg : float
        Mean angle (degrees) between the limb's bone directions and the neighbouring keys'
        mean directions, in the frame of the joint above (for hips and shoulders: a frame
        from the hip or shoulder line and the vertical); NaN without neighbours.
    score : float
        The ranking cost (lower is better; px²): the fit's cost plus the weighted squares
        of the three angles above.
    exact : bool
        Whether the flip keeps every joint's and chain end's projection.
    """

    limb: str
    end: str
    branch: str
    pose: Pose = field(repr=False)
    current: bool
    rms_px: float
    limit_deg: float
    prior_deg: float
    neighbours_deg: float
    score: float
    exact: bool = True


# ---------------------------------------------------------------------------- limbs
def limbs(model: Model) -> list[tuple[int, int]]:
    """(joint, end point) of every limb, parents before children (cached on the model)."""
    cached = getattr(model, "limbs", None)
    if cached is not None:
        return cached
    out = []
    J = model.n_joints
    for j in range(1, J):
        kids = [int(c) for c in np.flatnonzero(model.parents == j)]
        if len(kids) == 1:
            out.append((j, kids[0]))
        elif not kids:
            sites = [p for p in range(J, model.n_points) if model.carrier[p] == j]
            if sites:
                far = max(sites, key=lambda p: float(np.linalg.norm(model.point_offsets[p])))
                out.append((j, far))
    model.limbs = out
    return out


def _limb_index(model: Model, limb) -> tuple[int, int]:
    names = model.skeleton.joint_names
    if isinstance(limb, DepthAlternative):
        limb = limb.limb
    if not isinstance(limb, str) or limb not in names:
        raise HumocapError(f"limb: expected a joint name, got {limb!r}")
    j = names.index(limb)
    for jj, p in limbs(model):
        if jj == j:
            return jj, p
    raise HumocapError(f"limb: {limb} does not move a single segment with one end "
                       f"(limbs are {', '.join(names[a] for a, _ in limbs(model))})")


def _subtree(model: Model, j: int) -> np.ndarray:
    return np.flatnonzero(model.ancestor[:, j])


def _rot_between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Smallest rotation matrix taking direction a to direction b."""
    a = a / np.linalg.norm(a)
    b = b / np.linalg.norm(b)
    v = np.cross(a, b)
    c = float(np.dot(a, b))
    s = np.linalg.norm(v)
    if s < 1e-12:
        if c > 0:
            return np.eye(3)
        perp = np.cross(a, [1.0, 0, 0])
        if np.linalg.norm(perp) < 1e-6:
            perp = np.cross(a, [0, 1.0, 0])
        perp /= np.linalg.norm(perp)
        return 2 * np.outer(perp, perp) - np.eye(3)
    k = v / s
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + s * K + (1 - c) * (K @ K)


def _ray(camera, parent: np.ndarray, point: np.ndarray):
    C = camera.position
    d = point - C
    sB = float(np.linalg.norm(d))
    d = d / sB
    sA = float(np.dot(parent - C, d))
    return C, d, sA, sB


def branches_of_state(model: Model, camera, st: State, b: int = 0) -> dict[int, str]:
    """Branch (``"near"``/``"far"``) of every limb of pose ``b``."""
    P, W, _ = model.fk(st.t[b:b + 1], st.q[b:b + 1], st.e[b:b + 1])
    pairs = limbs(model)
    js = np.array([j for j, _ in pairs], dtype=np.intp)
    ps = np.array([p for _, p in pairs], dtype=np.intp)
    X = model.points(P, W, ps)[0]
    C = camera.position
    d = X - C
    sB = np.sqrt(np.sum(d * d, axis=-1))
    sA = np.sum((P[0, js] - C) * d, axis=-1) / sB
    return {j: ("far" if far else "near") for j, far in zip(js.tolist(), (sB > sA).tolist())}


def flip_state(model: Model, camera, st: State, j: int, b: int = 0,
               limits: np.ndarray | None = None) -> tuple[State, bool]:
    """Pose ``b`` of ``st`` with limb ``j`` on its other branch, and whether it is exact.

    With ``limits`` (J, 3, 2), a flip that leaves an angle beyond them is brought back
    where the same points allow it (:mod:`humocap.fit._legal`): the other Euler triple of
    the same rotation, and the twists of the upper arm / forearm / thigh / shank about
    their bones (a mirrored elbow bend as a turned upper arm); no point moves."""
    chain = {jj: p for jj, p in limbs(model)}
    if j not in chain:
        raise HumocapError(f"limb: {model.skeleton.joint_names[j]} is not a limb")
    P, W, _ = model.fk(st.t[b:b + 1], st.q[b:b + 1], st.e[b:b + 1])
    P, W = P[0].copy(), W[0].copy()
    X = model.points(P[None], W[None])[0]
    exact = True
    failed = ""
    # the first segment: to the other intersection of its sphere with the end's ray
    C, d, sA, sB = _ray(camera, P[j], X[chain[j]])
    s_new = 2 * sA - sB
    if s_new <= 1e-6:
        raise HumocapError(f"limb: the other branch of {model.skeleton.joint_names[j]} would put "
                           f"{model.point_names[chain[j]]} behind the camera")
    target = C + s_new * d
    k = j
    old_X = X
    moved = [j]
    while True:
        R = _rot_between(X[chain[k]] - P[k], target - P[k])
        sub = _subtree(model, k)
        P[sub] = P[k] + (P[sub] - P[k]) @ R.T
        W[sub] = R @ W[sub]
        X = model.points(P[None], W[None])[0]
        end = chain[k]
        nxt = end if end < model.n_joints else None
        if nxt is None or nxt not in chain:
            break
        # the next limb keeps its branch: its end back on its own ray
        old_end = old_X[chain[nxt]]
        Pold, _ = _old_parent(model, st, b, nxt)
        _, d2, sA_old, sB_old = _ray(camera, Pold, old_end)
        sign = 1.0 if sB_old > sA_old else -1.0
        length = float(np.linalg.norm(old_end - Pold))
        sA2 = float(np.dot(P[nxt] - C, d2))
        perp2 = float(np.dot(P[nxt] - C, P[nxt] - C)) - sA2 * sA2
        disc = length * length - perp2
        if disc < 0:
            exact = False
            failed = failed or (f"{model.point_names[nxt]}'s segment cannot reach the camera ray of "
                                f"{model.point_names[chain[nxt]]}")
            disc = 0.0
        target = C + (sA2 + sign * np.sqrt(disc)) * d2
        k = nxt
        moved.append(k)
    if limits is not None:
        segs = ([int(model.parents[j])] if chain.get(int(model.parents[j])) == j else []) + moved
        twisted = _legal.legal_twists(model, P, W, segs, limits, st.e[b])
        if twisted is not None:
            W = twisted[0]
    new = _state_from_world(model, st, b, P, W, limits)
    new.reason = failed                     # why the flip is not exact ("" when it is)
    return new, exact


def _old_parent(model: Model, st: State, b: int, j: int):
    P, W, _ = model.fk(st.t[b:b + 1], st.q[b:b + 1], st.e[b:b + 1])
    return P[0, j], W[0, j]


def _state_from_world(model: Model, st: State, b: int, P: np.ndarray, W: np.ndarray,
                      limits: np.ndarray | None = None) -> State:
    """The state of world rotations ``W``: Euler angles continued from pose ``b``'s; with
    ``limits``, an XYZ triple beyond them replaced by the same rotation's triple with the
    least excess (:func:`humocap.fit._legal.equivalent_inside`)."""
    e = st.e[b].copy()
    par = model.parents
    local = np.einsum("jki,jkl->jil", W[np.maximum(par, 0)], W)        # W_parent^T W
    q_local = quat_from_matrix(local[1:])
    orders = model.skeleton.euler_orders
    for j in range(1, model.n_joints):
        start_q = _quat.from_euler(e[j], orders[j])
        if _quat.angle(start_q, q_local[j - 1]) < 1e-12:
            continue
        with warnings.catch_warnings():     # at gimbal lock the split nearest the old angles is kept
            warnings.simplefilter("ignore", GimbalLockWarning)
            e[j] = continuous_euler(np.stack([start_q, q_local[j - 1]]), orders[j], start=e[j])[1]
        if limits is not None and orders[j] == "XYZ" and _legal.excess(e[j], *limits[j].T) > 1e-12:
            e[j] = _legal.equivalent_inside(e[j], limits[j, :, 0], limits[j, :, 1], st.e[b, j])[0]
    return State(st.t[b:b + 1].copy(), st.q[b:b + 1].copy(), e[None])


# ---------------------------------------------------------------------------- ranking
def _body_pair(model: Model, parent: int) -> tuple[int, int] | None:
    """A left/right pair of the parent's children (l_hip, r_hip under the pelvis), or None."""
    names = model.skeleton.joint_names
    kids = [int(c) for c in np.flatnonzero(model.parents == parent)]
    for c in kids:
        if names[c].startswith("l_") and "r_" + names[c][2:] in names:
            return c, names.index("r_" + names[c][2:])
    return None


def _frames(model: Model, P: np.ndarray, W: np.ndarray, j: int) -> np.ndarray:
    """The frame (B, 3, 3) a limb's direction is compared in: its parent joint's, or, when
    the parent carries a left/right pair (the pelvis the hips, the trunk the shoulders), a
    frame built from that pair and the vertical, since the parent's own rotation about
    that line is not seen in the image."""
    par = int(model.parents[j])
    chain = dict(limbs(model))
    if chain.get(par) == j and par > 0:     # the parent segment's turn about its bone is not seen
        return _swing_frame(model, P, W, par, j)
    pair = None if par in chain else _body_pair(model, par)
    if pair is None:
        return W[:, par]
    x = P[:, pair[0]] - P[:, pair[1]]
    x = x / np.maximum(np.linalg.norm(x, axis=-1, keepdims=True), 1e-12)
    up = np.broadcast_to([0.0, 1.0, 0.0], x.shape)
    z = np.cross(x, up)
    z = z / np.maximum(np.linalg.norm(z, axis=-1, keepdims=True), 1e-12)
    y = np.cross(z, x)
    return np.stack([x, y, z], axis=-1)                                      # columns


def _swing_frame(model: Model, P: np.ndarray, W: np.ndarray, par: int, j: int) -> np.ndarray:
    """The frame (B, 3, 3) of joint ``par`` without its turn about its bone (towards ``j``):
    the frame above it turned by the smallest rotation that takes the bone's rest direction
    to its direction.  A flip that twists the upper arm or thigh (:mod:`humocap.fit._legal`)
    leaves the forearm's or shank's direction in it unchanged."""
    G = W[:, int(model.parents[par])]
    a = G @ model.offsets[j]
    b = P[:, j] - P[:, par]
    a = a / np.maximum(np.linalg.norm(a, axis=-1, keepdims=True), 1e-12)
    b = b / np.maximum(np.linalg.norm(b, axis=-1, keepdims=True), 1e-12)
    v = np.cross(a, b)
    c = np.sum(a * b, axis=-1)[:, None, None]
    K = np.zeros(v.shape[:-1] + (3, 3))
    K[..., 0, 1], K[..., 0, 2], K[..., 1, 2] = -v[..., 2], v[..., 1], -v[..., 0]
    K = K - K.swapaxes(-1, -2)
    R = np.eye(3) + K + (K @ K) / np.maximum(1.0 + c, 1e-9)              # a → b (not for b = -a)
    return R @ G


def _bone_dirs(model: Model, st: State, chain_joints: list[tuple[int, int]]) -> np.ndarray:
    """Unit directions (B, k, 3) of the chain's segments in the frame of the joint above
    (see :func:`_frames`): the body turning between keys does not count, and a limb's
    direction does not depend on the branch of the limb above it."""
    P, W, _ = model.fk(st.t, st.q, st.e)
    X = model.points(P, W)
    d = np.stack([np.einsum("bji,bj->bi", _frames(model, P, W, j), X[:, p] - P[:, j])
                  for j, p in chain_joints], axis=1)                          # (B, k, 3)
    return d / np.linalg.norm(d, axis=-1, keepdims=True)


def _chain_below(model: Model, j: int) -> list[tuple[int, int]]:
    sub = set(_subtree(model, j).tolist())
    return [(jj, p) for jj, p in limbs(model) if jj in sub]


def score_terms(model: Model, st: State, j: int, limits: np.ndarray, ref: State,
                neighbour_dirs: dict[int, np.ndarray] | None, raw: State | None = None):
    """(limit rad, prior rad, neighbours rad) of limb ``j`` for each pose of ``st`` (B,)."""
    raw = st if raw is None else raw
    sub = _subtree(model, j)
    e = raw.e[:, sub]
    over = np.maximum(e - limits[sub, :, 1], limits[sub, :, 0] - e)
    limit = np.sum(np.maximum(over, 0.0), axis=(1, 2))
    orders = model.skeleton.euler_orders
    prior = np.zeros(len(st.e))
    for k in sub:
        qa = _quat.from_euler(st.e[:, k], orders[k])
        qb = _quat.from_euler(np.broadcast_to(ref.e[:, k], st.e[:, k].shape), orders[k])
        prior += _quat.angle(qa, qb)
    nb = np.full(len(st.e), np.nan)
    if neighbour_dirs is not None and j in neighbour_dirs:
        chain = _chain_below(model, j)
        d = _bone_dirs(model, st, chain)
        ref_d = neighbour_dirs[j]
        nb = np.mean(np.arccos(np.clip(np.sum(d * ref_d, -1), -1.0, 1.0)), axis=-1)
    return limit, prior, nb


def neighbour_directions(model: Model, neighbours: Sequence[Pose] | None,
                         times: Sequence[float] | None = None) -> dict[int, np.ndarray] | None:
    """The bone directions (k, 3) of each limb's chain that the neighbouring keys expect.

    Without ``times``: the mean over the neighbours.  With ``times`` (seconds of each
    neighbour relative to this key: negative before, positive after), the directions of
    the in-between at this key's time (:func:`inbetween`): what slerp of the neighbours
    would show here, which for fast motion is far nearer the truth than the mean."""
    if not neighbours:
        return None
    poses = [_setup.check_pose(model, p, f"neighbours[{i}]") for i, p in enumerate(neighbours)]
    if times is not None:
        poses = [inbetween(poses, times)]
    sts = [_setup.state_from_pose(model, p) for p in poses]
    st = _stack(sts)
    out = {}
    for j, _ in limbs(model):
        d = _bone_dirs(model, st, _chain_below(model, j)).mean(axis=0)
        out[j] = d / np.maximum(np.linalg.norm(d, axis=-1, keepdims=True), 1e-12)
    return out


def _check_times(times, n: int) -> np.ndarray:
    try:
        t = np.asarray(times, dtype=float)
    except (TypeError, ValueError):
        raise HumocapError(f"neighbour_times: expected {n} numbers (seconds from this key), got {times!r}") from None
    if t.shape != (n,):
        raise HumocapError(f"neighbour_times: expected {n} times (one per neighbour), got shape {t.shape}")
    if not np.all(np.isfinite(t)) or np.any(t == 0):
        raise HumocapError(f"neighbour_times: expected finite non-zero seconds from this key, got {t.tolist()}")
    return t


def inbetween(neighbours: Sequence[Pose], times: Sequence[float]) -> Pose:
    """The pose the neighbouring keys put at this key's time (time 0).

    ``times``: each neighbour's time (s) relative to this key.  With keys on both sides,
    the nearest before and the nearest after are interpolated at this key's fraction
    between them (slerp of every local rotation, shortest path; lerp of the root), as the
    in-betweens are.  With keys on one side only, the nearest of them: extrapolating the
    two nearest at their rate ranked worse in the oracle (bench_fit, keys 0.3 s and 0.6 s
    before: 83.1 % against 88.8 % for the nearest key and 86.2 % for the two keys' mean
    directions, 356 limbs)."""
    t = _check_times(times, len(neighbours))
    before = np.flatnonzero(t < 0)
    after = np.flatnonzero(t > 0)
    if not (len(before) and len(after)):
        return neighbours[int(np.argmin(np.abs(t)))]
    a = int(before[np.argmax(t[before])])
    b = int(after[np.argmin(t[after])])
    u = -t[a] / (t[b] - t[a])
    qa = np.asarray(neighbours[a].rotations, dtype=float)
    qb = _quat.shortest(qa, np.asarray(neighbours[b].rotations, dtype=float))
    q = _quat.slerp(qa, qb, np.full(len(qa), u))
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    ra = np.asarray(neighbours[a].root_position, dtype=float)
    root = ra + u * (np.asarray(neighbours[b].root_position, dtype=float) - ra)
    return Pose(root, q)


def _score(cost, limit, prior, nb):
    s = cost + KAPPA_LIMIT * limit ** 2 + KAPPA_PRIOR * prior ** 2
    return s + np.where(np.isnan(nb), 0.0, KAPPA_NEIGHBOURS * np.nan_to_num(nb) ** 2)


def _stack(states: list[State]) -> State:
    return State(np.concatenate([s.t for s in states]), np.concatenate([s.q for s in states]),
                 np.concatenate([s.e for s in states]))


def chains(model: Model) -> list[list[int]]:
    """Limbs grouped into chains (hip → knee → ankle, shoulder → elbow → wrist, ...)."""
    ends = dict(limbs(model))
    out: list[list[int]] = []
    for j, _ in limbs(model):
        for c in out:
            if ends[c[-1]] == j:
                c.append(j)
                break
        else:
            out.append([j])
    return out


def choose_flips(model: Model, camera, pb_factory, st: State, ref: State, limits: np.ndarray,
                 neighbour_dirs, targeted: set[int], pinned: Mapping[int, str],
                 refit_iter: int = 25, margin: float = 0.0):
    """Per chain of limbs, the combination of branches with the lowest score; ``pinned``
    limbs keep the branch given.  Every combination of every chain (up to 2³ - 1 per
    chain) is flipped (kept inside the limits where the same points allow it,
    :func:`flip_state`), refitted inside the limits (a batch of the solver) and scored as
    :func:`depth_alternatives` scores; the best of each chain are applied together and
    refitted.  ``pb_factory(start_state)`` builds the refit problem.  ``margin`` (px²): how much lower
    a combination's score must be than the start's branches' to be taken (a fit from the
    user's pose keeps near ties, :data:`KEEP_MARGIN`).  Returns the state and the number
    of solver iterations spent."""
    import itertools

    spent = 0
    br = branches_of_state(model, camera, st)
    for j, want in pinned.items():                 # pinned branches first
        if br.get(j) is not None and br[j] != want:
            st, _ = flip_state(model, camera, st, j, limits=limits)
    if pinned:
        st, _, it, _ = solve(pb_factory(st), st, max_iter=refit_iter * 2)
        spent += int(it.max())
    ends = dict(limbs(model))
    cands, owner = [], []                          # candidate states, (chain, flipped limbs)
    groups = []
    for chain in chains(model):
        free = [j for j in chain if ends[j] in targeted and j not in pinned]
        if not free:
            continue
        groups.append((chain, free))
        for k in range(1, len(free) + 1):
            for combo in itertools.combinations(free, k):
                s_ = st
                try:
                    for j in combo:                # parents first, each inside the limits if it can be
                        s_, _ = flip_state(model, camera, s_, j, limits=limits)
                except HumocapError:
                    continue
                cands.append(s_)
                owner.append((len(groups) - 1, combo))
    if not cands:
        return st, spent
    raw = _stack(cands)
    fit, cost, it, _ = solve(pb_factory(raw), raw, max_iter=refit_iter)
    spent += int(it.max())
    cost0 = evaluate(pb_factory(st), st, jacobian=False)[0]
    best: dict[int, tuple[float, tuple]] = {}
    for g, (chain, _) in enumerate(groups):
        lf, pf, nf = score_terms(model, st, chain[0], limits, ref, neighbour_dirs)
        best[g] = (float(_score(cost0, lf, pf, nf)[0]) - margin, ())
    for n, (g, combo) in enumerate(owner):
        one = State(fit.t[n:n + 1], fit.q[n:n + 1], fit.e[n:n + 1])
        rawn = State(raw.t[n:n + 1], raw.q[n:n + 1], raw.e[n:n + 1])
        lf, pf, nf = score_terms(model, one, groups[g][0][0], limits, ref, neighbour_dirs, raw=rawn)
        sc = float(_score(cost[n], lf, pf, nf)[0])
        if sc < best[g][0]:
            best[g] = (sc, combo)
    chosen = [j for g in best for j in best[g][1]]
    if chosen:
        for j in sorted(chosen, key=lambda j: int(model.ancestor[j].sum())):
            try:
                st, _ = flip_state(model, camera, st, j, limits=limits)
            except HumocapError:
                pass
        st, _, it, _ = solve(pb_factory(st), st, max_iter=refit_iter * 2)
        spent += int(it.max())
    return st, spent


# ---------------------------------------------------------------------------- public API
def branch(skeleton, camera, pose: Pose, limb: str) -> str:
    """The branch (``"near"`` or ``"far"``) of ``limb`` in ``pose`` seen by ``camera``."""
    model = _setup.check_skeleton(skeleton)
    camera = _setup.check_camera(camera)
    pose = _setup.check_pose(model, pose, "pose")
    j, _ = _limb_index(model, limb)
    return branches_of_state(model, camera, _setup.state_from_pose(model, pose))[j]


def flip(pose: Pose, limb, skeleton=None, camera=None, *, exact: bool = True, limits="anatomical") -> Pose:
    """``pose`` with ``limb`` on its other depth branch (see the module documentation).

    ``limb`` is a joint name (then ``skeleton`` and ``camera`` are needed) or a
    :class:`DepthAlternative` (its pose is returned).  The flip keeps the joints' and the
    chain ends' pixels (exactly, when the limbs below can still reach their rays); the
    Euler angles continue from the pose's, so sliders go on from it.

    ``limits`` (as for :func:`~humocap.fit.fit_pose`; ``"anatomical"`` by default): where
    the mirrored limb would leave an angle beyond them, the same points are reached
    inside them if they can be (another Euler triple of the same rotation, the upper arm,
    forearm, thigh or shank turned about its bone); None keeps the smallest rotation.

    Raises :class:`HumocapError` when the other branch puts the end behind the camera,
    and, with ``exact=True``, when a limb below can no longer reach its ray (its segment
    is then nearly square to the ray: the two branches nearly coincide); ``exact=False``
    puts that limb's end at the nearest point of its ray instead (then refit).
    """
    if isinstance(limb, DepthAlternative):
        return limb.pose
    if skeleton is None or camera is None:
        raise HumocapError("flip: give skeleton= and camera= to flip a limb by name")
    model = _setup.check_skeleton(skeleton)
    camera = _setup.check_camera(camera)
    pose = _setup.check_pose(model, pose, "pose")
    j, _ = _limb_index(model, limb)
    lim = None if limits is None else _setup.check_limits(model, limits)
    st = _setup.state_from_pose(model, pose)
    new, ok = flip_state(model, camera, st, j, limits=lim)
    if exact and not ok:
        raise HumocapError(f"limb: {limb} has no exact other branch: {new.reason} "
                           "(use exact=False for the nearest pose)")
    return _setup.pose_from_state(model, new, root_euler_near=st.e[0, 0])


def depth_alternatives(skeleton, camera, pose: Pose, targets, *, neighbours: Sequence[Pose] | None = None,
                       neighbour_times: Sequence[float] | None = None, init: Pose | None = None,
                       weights=None, limits="anatomical", refit: bool = True,
                       prior: float = 0.03, loss: str = "huber", loss_scale_px: float = 10.0,
                       ) -> dict[str, list[DepthAlternative]]:
    """Both depth branches of every limb whose end has a target, ranked per limb.

    Parameters
    ----------
    skeleton, camera, pose, targets
        As for :func:`~humocap.fit.fit_pose` (``pose`` is usually a fit's result).
    neighbours : sequence of Pose, optional
        The neighbouring keys (same skeleton and camera): the branch whose bone
        directions are nearer theirs ranks first (the method's rule).
    neighbour_times : sequence of float, optional
        Each neighbour's time in seconds relative to this key (negative before, positive
        after).  Given, the branches are compared with the in-between the neighbours put
        at this key's time (:func:`inbetween`: slerp between the nearest key before and
        after; with keys on one side only, the nearest) instead of the neighbours' mean
        directions.
    init : Pose, optional
        The prior pose (default ``pose``).
    refit : bool
        Refit each flipped pose to the targets (a few solver iterations) before scoring.

    Returns
    -------
    dict
        limb name → its two :class:`DepthAlternative`, best first.
    """
    model = _setup.check_skeleton(skeleton)
    camera = _setup.check_camera(camera)
    pose = _setup.check_pose(model, pose, "pose")
    tg = _setup.check_targets(model, camera, targets)
    w = _setup.check_weights(model, tg, weights)
    lim = _setup.check_limits(model, limits)
    st = _setup.state_from_pose(model, pose, lim)
    ref = _setup.state_from_pose(model, _setup.check_pose(model, init), lim) if init is not None else st
    nbd = neighbour_directions(model, neighbours, neighbour_times)
    br = branches_of_state(model, camera, st)
    targeted = set(tg.idx.tolist())
    names = model.skeleton.joint_names

    def factory(start):
        return _setup.build_problem(model, camera, tg, w, lim, ref, start, prior=prior, loss=loss,
                                    scale_px=loss_scale_px)

    out: dict[str, list[DepthAlternative]] = {}
    flips = {}                                    # limb → (flip, exact): refitted in one batch
    for j, p in limbs(model):
        if p in targeted:
            try:                                  # inside the limits where the same points allow it
                flips[j] = flip_state(model, camera, st, j, limits=lim)
            except HumocapError:
                pass
    fitted = {}
    if flips and refit:
        raws = _stack([r for r, _ in flips.values()])
        fit_all = solve(factory(raws), raws, max_iter=REFIT_ITER)[0]
        for n, j in enumerate(flips):
            fitted[j] = State(fit_all.t[n:n + 1], fit_all.q[n:n + 1], fit_all.e[n:n + 1])
    for j, p in limbs(model):
        if p not in targeted:
            continue
        options = [(st, st, True, True)]
        if j in flips:
            raw, exact = flips[j]
            options.append((fitted.get(j, raw), raw, False, exact))
        alts = []
        for s_fit, s_raw, current, exact in options:
            cost, uv, _, _ = evaluate(factory(s_fit), s_fit, jacobian=False)
            lim_r, pri_r, nb_r = score_terms(model, s_fit, j, lim, ref, nbd, raw=s_raw)
            res = np.linalg.norm(uv[0] - tg.uv, axis=-1)
            b = br[j] if current else ("near" if br[j] == "far" else "far")
            alts.append(DepthAlternative(
                names[j], model.point_names[p], b,
                _setup.pose_from_state(model, s_fit, root_euler_near=st.e[0, 0]), current,
                float(np.sqrt(np.mean(res ** 2))), float(np.degrees(lim_r[0])), float(np.degrees(pri_r[0])),
                float(np.degrees(nb_r[0])), float(_score(cost, lim_r, pri_r, nb_r)[0]), exact))
        out[names[j]] = sorted(alts, key=lambda a: a.score)
    return out
