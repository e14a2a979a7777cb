"""Fit a pose to 2D targets: the humanoid follows the joints (and sites) a user drags.

One job: :func:`fit_pose`, the robust, bounded least-squares fit of root translation,
root rotation and joint rotations to pixel targets in one camera, and its result
:class:`PoseFit`.

Conventions: pixels as :mod:`humocap.camera` (OpenCV axes, pixel centres at integer
coordinates, u right, v down); the skeleton's (metres, +Y up, local joint rotations,
Euler angles in each joint's order: the returned pose keeps Euler angles so that sliders
continue from it).  A target is a point name (joint or H-Anim site, see
``Skeleton.point_names``) → ``(u, v)``, or an array ``(P, 2)`` with NaN rows.

The algorithm (details in :mod:`humocap.fit._lm` and :mod:`humocap.fit._model`): a
Levenberg–Marquardt in numpy with an analytic Jacobian, batched over several starts;
Huber loss (Cauchy or squared on request) on the pixel distance of each target; box
limits per Euler angle (anatomical by default, :mod:`humocap.fit.limits`); a weak prior
towards ``init`` (joints without targets, and twists about a bone that the image cannot
see, stay where they were).  ``init=None`` starts from the rest pose placed in front of
the camera at four headings (facing the camera, its left, away, its right), each first
fitted rigidly, and keeps the best.  Depth branches (:mod:`humocap.fit.depth`) are then
chosen limb by limb unless ``flips="keep"``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from ..camera import Camera
from ..errors import HumocapError
from ..motion import Pose
from ..skeleton import Skeleton
from . import _setup
from ._lm import State, evaluate, solve
from ._model import N_ROOT, Model, camera_base
from .depth import (
    KEEP_MARGIN,
    branches_of_state,
    choose_flips,
    depth_alternatives,
    flip_state,
    limbs,
    neighbour_directions,
)

__all__ = ["PoseFit", "fit_pose", "release_fit", "DragFit", "TORSO", "START_HEADINGS_DEG", "RESTART_PX",
           "RESTART_TARGETS"]

#: Points that hold the body's position and orientation: a fit from the rest pose needs
#: two of them.
TORSO = ("l_hip", "r_hip", "l_shoulder", "r_shoulder", "sacroiliac", "vl5", "skullbase", "HumanoidRoot")

#: Headings (degrees about the vertical, 0 = facing the camera) of the rest-pose starts.
START_HEADINGS_DEG = (0.0, 90.0, 180.0, 270.0)

#: The rest-pose start bends elbows and knees a little the way they bend (degrees, in
#: the joints' Euler orders): from straight limbs the image cannot tell which way to bend.
RELAXED_START_DEG = {"l_elbow": (-20, 0, 0), "r_elbow": (-20, 0, 0), "l_knee": (20, 0, 0),
                     "r_knee": (20, 0, 0), "l_hip": (-10, 0, 0), "r_hip": (-10, 0, 0)}

#: RMS (px) below which the targets count as met and the prior is re-centred (see _polish).
POLISH_BELOW_PX = 0.5

#: Relative cost decrease for which a fit from the rest pose without neighbouring keys
#: takes another branch (:func:`_branch_search`), and the refit iterations it spends.
BRANCH_GAIN = 0.02
BRANCH_ITER = 30

#: Fewest targets a fit from the rest pose needs.
MIN_TARGETS_FROM_REST = 4

#: A release fit (:func:`release_fit`) that stays further than this from its targets (RMS
#: px), with at least RESTART_TARGETS of them, is fitted again from the default start,
#: and the closer fit kept.
RESTART_PX = 3.0
RESTART_TARGETS = 6


@dataclass(frozen=True, eq=False)
class PoseFit:
    """The result of :func:`fit_pose`.

    Attributes
    ----------
    pose : Pose
        The fitted pose, with Euler angles in the skeleton's orders.
    residuals_px : ndarray, shape (P,)
        Pixel distance of each point (joints, then sites) from its target; NaN where
        there is no target.
    rms_px : float
        Root mean square of the residuals over the targets.
    converged : bool
        Whether the solver stopped because the cost stopped falling (not at the
        iteration limit).
    iterations : int
        Solver iterations, every start and refit included.
    alternatives : dict
        limb → its two :class:`~humocap.fit.depth.DepthAlternative`, best first (only with
        ``alternatives=True``; else empty).
    branches : dict
        limb → ``"near"`` / ``"far"``, the fitted pose's depth branch of each limb whose
        end has a target.
    point_names : tuple of str
    cost : float
        The solver's objective (robust pixel cost plus prior), px².
    """

    pose: Pose
    residuals_px: np.ndarray
    rms_px: float
    converged: bool
    iterations: int
    alternatives: dict = field(default_factory=dict)
    branches: dict = field(default_factory=dict)
    point_names: tuple = ()
    cost: float = float("nan")

    def residual(self, point: str) -> float:
        """The residual (px) of one point by name (NaN without a target)."""
        if point not in self.point_names:
            raise HumocapError(f"point: unknown joint or site {point!r}")
        return float(self.residuals_px[self.point_names.index(point)])


def _check_enough(model: Model, tg: _setup.Targets, from_rest: bool) -> None:
    if not from_rest:
        return
    torso = [n for n in TORSO if n in model.point_names]
    have = [n for n in tg.names if n in torso]
    if len(tg) < MIN_TARGETS_FROM_REST or len(have) < 2:
        missing = [n for n in torso if n not in tg.names]
        raise HumocapError(
            f"targets: a fit from the rest pose (init=None) needs at least {MIN_TARGETS_FROM_REST} targets, "
            f"2 of them on the torso ({', '.join(torso[:4])}, ...); got {len(tg)}: "
            f"{', '.join(tg.names)}; missing torso points: {', '.join(missing)}")


def _check_in_front(model: Model, camera: Camera, st: State, tg: _setup.Targets) -> None:
    T, _, _ = model.frames(st.t, st.q, st.e, camera_base(camera))
    z = model.points_of(T, tg.idx)[0, :, 2]                 # camera-frame depth
    bad = np.flatnonzero(z <= 1e-6)
    if len(bad):
        p = bad[0]
        raise HumocapError(f"init: {tg.names[p]} is behind the camera (depth {z[p]:.3f} m), so its target "
                           f"cannot be reached; place the pose in front of the camera (camera at "
                           f"{np.round(camera.position, 3).tolist()})")


def _rest_starts(model: Model, camera: Camera, tg: _setup.Targets, headings_deg) -> State:
    """Rest poses facing ``headings_deg`` from the camera, sized and placed on the targets."""
    sk = model.skeleton
    fwd = camera.rotation[2]                                  # the camera's viewing direction
    toward = -np.array([fwd[0], 0.0, fwd[2]])
    if np.linalg.norm(toward) < 1e-6:                         # looking straight down or up
        toward = np.array([camera.rotation[1][0], 0.0, camera.rotation[1][2]])
    yaw0 = np.arctan2(toward[0], toward[2])                   # body +Z faces the camera
    B = len(headings_deg)
    e = np.zeros((B, model.n_joints, 3))
    names = sk.joint_names
    for name, angles in RELAXED_START_DEG.items():   # limbs a little bent: no straight-limb saddle
        if name in names:
            e[:, names.index(name)] = np.radians(angles)
    yaw = yaw0 + np.radians(np.asarray(headings_deg, float))
    q = np.zeros((B, 4))
    q[:, 0] = np.cos(yaw / 2)
    q[:, 2] = np.sin(yaw / 2)
    t = np.broadcast_to(np.asarray(sk.offsets[0], float), (B, 3)).copy()
    P, W, _ = model.fk(np.zeros((B, 3)), q, e)
    Y = model.points(P, W, tg.idx)                           # (B, n, 3) relative to the root
    Yc = Y @ camera.rotation.T                                # camera axes, origin at the root
    uv_c = tg.uv.mean(axis=0)
    spread_img = np.sqrt(np.mean(np.sum((tg.uv - uv_c) ** 2, -1)))
    spread_mod = np.sqrt(np.mean(np.sum((Yc[..., :2] - Yc[..., :2].mean(1, keepdims=True)) ** 2, -1), -1))
    depth = camera.focal * np.maximum(spread_mod, 1e-3) / max(spread_img, 1.0)        # (B,)
    ray = np.array([(uv_c[0] - camera.cx) / camera.focal, (uv_c[1] - camera.cy) / camera.focal, 1.0])
    centre_cam = depth[:, None] * ray                         # model centroid in camera coords
    centre_world = (centre_cam - camera.translation) @ camera.rotation   # R^T (x - t)
    t = centre_world - Y.mean(axis=1)
    return State(t, q, e)


def fit_pose(skeleton: Skeleton, camera: Camera, targets, *, init: Pose | None = None, weights=None,
             limits="anatomical", prior: float = 0.03, loss: str = "huber", loss_scale_px: float = 10.0,
             flips: str = "auto", pinned: Mapping[str, str] | None = None,
             neighbours: Sequence[Pose] | None = None, neighbour_times: Sequence[float] | None = None,
             alternatives: bool = False, max_iter: int = 100, tol: float = 1e-10) -> PoseFit:
    """Fit ``skeleton``'s pose so that its points project onto ``targets`` in ``camera``.

    Parameters
    ----------
    skeleton : Skeleton
    camera : Camera
    targets : mapping or array_like
        Point name (a joint or a site of ``skeleton.point_names``) → ``(u, v)`` pixels, or
        an array ``(P, 2)`` (joints then sites; ``(J, 2)`` for joints only) with NaN rows
        for points without a target.  Every target must lie in the image.
    init : Pose, optional
        The start and the prior (e.g. the pose before a drag).  Default: the rest pose,
        placed in front of the camera on the targets, at the four headings of
        :data:`START_HEADINGS_DEG`, the best one kept.
    weights : mapping or array_like, optional
        Per-point weights (default 1).
    limits : ``"anatomical"``, ``"skeleton"``, None or array (J, 3, 2)
        Box limits per Euler angle, radians for an array.  The fit keeps to them: an
        ``init`` beyond them is first expressed by the same rotations' Euler triples
        nearest the box, then brought inside (the prior still towards ``init``); None
        for no limits.
    prior : float
        Weight of the prior towards ``init`` (px per radian, px per metre for the root
        position): small, so that it only holds what the targets leave open.
    loss, loss_scale_px : str, float
        ``"huber"`` (default), ``"cauchy"`` or ``"squared"``; the robust scale in pixels.
    flips : ``"auto"`` or ``"keep"``
        ``"auto"``: choose every limb's depth branch (parents first) by the ranking of
        :func:`~humocap.fit.depth.depth_alternatives` (neighbours, prior, limits);
        ``"keep"``: stay on the branches of the start (the fast path while dragging).
    pinned : mapping, optional
        limb → ``"near"`` / ``"far"``: branches the user chose; kept in any case.
    neighbours : sequence of Pose, optional
        The neighbouring keys, to decide the branches.
    neighbour_times : sequence of float, optional
        Each neighbour's time relative to this key (seconds, negative before): the branches
        are then compared with the in-between at this key's time
        (:func:`~humocap.fit.depth.inbetween`) rather than with the neighbours' mean.
    alternatives : bool
        Also rank both branches of every targeted limb of the result (``.alternatives``).
    max_iter, tol : int, float
        Solver iteration limit per stage; relative cost decrease at which it stops.

    Returns
    -------
    PoseFit

    Raises
    ------
    HumocapError
        Naming the joint or site: a target outside the image, not finite, an unknown
        point, too few targets for a fit from the rest pose (saying which are missing),
        a targeted point of ``init`` behind the camera; or a bad argument.
    """
    model = _setup.check_skeleton(skeleton)
    camera = _setup.check_camera(camera)
    tg = _setup.check_targets(model, camera, targets)
    w = _setup.check_weights(model, tg, weights)
    lim = _setup.check_limits(model, limits)
    if flips not in ("auto", "keep"):
        raise HumocapError(f"flips: expected 'auto' or 'keep', got {flips!r}")
    if not np.isfinite(prior) or prior <= 0:
        raise HumocapError(f"prior: expected a weight > 0, got {prior!r}")
    if not np.isfinite(loss_scale_px) or loss_scale_px <= 0:
        raise HumocapError(f"loss_scale_px: expected a scale > 0 pixels, got {loss_scale_px!r}")
    pins = _check_pins(model, pinned)
    from_rest = init is None
    _check_enough(model, tg, from_rest)
    nbd = neighbour_directions(model, neighbours, neighbour_times)

    iterations = 0
    if from_rest:
        starts = _rest_starts(model, camera, tg, START_HEADINGS_DEG)
        ref = starts
        root_only = np.zeros(model.n_params, bool)
        root_only[:N_ROOT] = True
        pb = _setup.build_problem(model, camera, tg, w, lim, ref, starts, prior=prior, loss=loss,
                                  scale_px=loss_scale_px)
        pb.free = root_only
        st, _, it, _ = solve(pb, starts, max_iter=30, tol=1e-6)
        iterations += int(it.sum())
        pb.free = None
        st, cost, it, conv = solve(pb, st, max_iter=min(max_iter, 40), tol=max(tol, 1e-6))
        iterations += int(it.sum())
        order = np.argsort(cost)
        keep = order[: 2 if flips == "auto" else 1]
        best = None
        for b in keep:
            one = State(st.t[b:b + 1], st.q[b:b + 1], st.e[b:b + 1])
            ref_b = State(starts.t[b:b + 1], starts.q[b:b + 1], starts.e[b:b + 1])
            one, c, n_it, ok = _finish(model, camera, tg, w, lim, ref_b, one, prior, loss, loss_scale_px,
                                       flips, pins, nbd, max_iter, tol)
            iterations += n_it
            if best is None or c < best[1]:
                best = (one, c, ok, ref_b)
        st, cost_best, converged, ref = best
        if flips == "auto" and nbd is None:        # no neighbours: the branches that fit best
            st, cost_best, converged, n_it = _branch_search(model, camera, tg, w, lim, ref, st, cost_best,
                                                            converged, prior, loss, loss_scale_px, pins,
                                                            max_iter, tol)
            iterations += n_it
        root_near = None
    else:
        pose0 = _setup.check_pose(model, init)
        ref = _setup.state_from_pose(model, pose0, lim)
        _check_in_front(model, camera, ref, tg)
        st, cost_best, n_it, converged = _finish(model, camera, tg, w, lim, ref, ref, prior, loss,
                                                 loss_scale_px, flips, pins, nbd, max_iter, tol,
                                                 margin=KEEP_MARGIN)
        iterations += n_it
        root_near = ref.e[0, 0]

    pb = _setup.build_problem(model, camera, tg, w, lim, ref, st, prior=prior, loss=loss, scale_px=loss_scale_px)
    out = _result(model, camera, tg, pb, st, bool(converged), iterations, root_near)
    if alternatives:
        alts = depth_alternatives(skeleton, camera, out.pose, targets, neighbours=neighbours,
                                  neighbour_times=neighbour_times, init=init, weights=weights, limits=limits,
                                  prior=prior, loss=loss, loss_scale_px=loss_scale_px)
        out = PoseFit(out.pose, out.residuals_px, out.rms_px, out.converged, out.iterations, alts,
                      out.branches, out.point_names, out.cost)
    return out


def release_fit(skeleton: Skeleton, camera: Camera, targets, *, init: Pose,
                neighbours: Sequence[Pose] | None = None, neighbour_times: Sequence[float] | None = None,
                pinned: Mapping[str, str] | None = None, limits="anatomical", weights=None) -> PoseFit:
    """The fit of a drag's release in the editor (:mod:`humocap.posing`; the scripted
    operator of ``benchmarks/bench_assist.py`` calls it too): :func:`fit_pose` from
    ``init`` (the pose at the release) with the neighbouring keys deciding the depth
    branches, the pinned branches kept and the alternatives ranked.  When that fit stays
    further than :data:`RESTART_PX` from its targets with at least
    :data:`RESTART_TARGETS` of them (a local minimum the start led into), the targets are
    also fitted from the default start (the rest pose at several headings) and the closer
    fit is kept.  Arguments and errors as :func:`fit_pose`."""
    result = fit_pose(skeleton, camera, targets, init=init, weights=weights, limits=limits, pinned=pinned,
                      neighbours=neighbours, neighbour_times=neighbour_times, alternatives=True)
    n = len(_setup.check_targets(_setup.check_skeleton(skeleton), camera, targets))
    if result.rms_px > RESTART_PX and n >= RESTART_TARGETS:
        try:
            fresh = fit_pose(skeleton, camera, targets, weights=weights, limits=limits, pinned=pinned,
                             neighbours=neighbours, neighbour_times=neighbour_times, alternatives=True)
        except HumocapError:                      # the default start cannot take these targets
            return result
        if fresh.rms_px < result.rms_px:
            result = fresh
    return result


def _result(model: Model, camera: Camera, tg: _setup.Targets, pb, st: State, converged: bool, iterations: int,
            root_near) -> PoseFit:
    """The :class:`PoseFit` of state ``st`` (its cost under ``pb``), without alternatives."""
    pose = _setup.pose_from_state(model, st, root_euler_near=root_near)
    cost, uv, _, _ = evaluate(pb, st, jacobian=False)
    res = np.full(model.n_points, np.nan)
    res[tg.idx] = np.linalg.norm(uv[0] - tg.uv, axis=-1)
    rms = float(np.sqrt(np.mean(res[tg.idx] ** 2)))
    names = model.skeleton.joint_names
    targeted = set(tg.idx.tolist())
    ends = dict(limbs(model))
    br = {names[j]: b for j, b in branches_of_state(model, camera, st).items() if ends[j] in targeted}
    return PoseFit(pose, res, rms, converged, iterations, {}, br, model.point_names, float(cost[0]))


class DragFit:
    """The fit of one drag, kept between pointer moves: :meth:`move` is the update.

    ``DragFit(skeleton, camera, targets, init=key_pose, ...)`` checks the targets, the
    limits and the pose once and keeps the solver's problem; each :meth:`move` changes
    one point's target and refits from the previous move's result (a warm start: the
    pose follows the pointer continuously), with the prior still towards ``init`` and
    the depth branches of the start kept (as ``fit_pose(..., flips="keep")``).  On
    release, call :func:`fit_pose` with ``neighbours=`` and ``alternatives=True`` on
    :attr:`targets` to rank the branches.

    Parameters
    ----------
    skeleton, camera, targets, init, weights, limits, prior, loss, loss_scale_px
        As for :func:`fit_pose`; ``init`` (the key's pose before the drag) is required.
    tol, max_iter : float, int
        The solver's relative cost decrease to stop at and its iteration limit per move
        (defaults: an interactive update's).

    Raises
    ------
    HumocapError
        As :func:`fit_pose` for bad input; :meth:`move` for an unknown point or a pixel
        outside the image.
    """

    def __init__(self, skeleton: Skeleton, camera: Camera, targets, *, init: Pose, weights=None,
                 limits="anatomical", prior: float = 0.03, loss: str = "huber", loss_scale_px: float = 10.0,
                 tol: float = 1e-3, max_iter: int = 100):
        model = _setup.check_skeleton(skeleton)
        camera = _setup.check_camera(camera)
        self._tg = _setup.check_targets(model, camera, targets)
        self._w = _setup.check_weights(model, self._tg, weights)
        self._lim = _setup.check_limits(model, limits)
        if not np.isfinite(prior) or prior <= 0:
            raise HumocapError(f"prior: expected a weight > 0, got {prior!r}")
        if not np.isfinite(loss_scale_px) or loss_scale_px <= 0:
            raise HumocapError(f"loss_scale_px: expected a scale > 0 pixels, got {loss_scale_px!r}")
        self._ref = _setup.state_from_pose(model, _setup.check_pose(model, init), self._lim)
        _check_in_front(model, camera, self._ref, self._tg)
        self._model, self._camera = model, camera
        self._opts = dict(prior=prior, loss=loss, scale_px=loss_scale_px)
        self._pb = self._problem()
        self._st = self._ref
        self.tol, self.max_iter = float(tol), int(max_iter)

    def _problem(self):
        return _setup.build_problem(self._model, self._camera, self._tg, self._w, self._lim, self._ref,
                                    self._ref, **self._opts)

    @property
    def targets(self) -> dict[str, tuple[float, float]]:
        """The current targets, point name → (u, v)."""
        return {n: (float(u), float(v)) for n, (u, v) in zip(self._tg.names, self._tg.uv)}

    def move(self, point: str, uv) -> PoseFit:
        """Set ``point``'s target (a joint or site; added if it had none) to ``uv`` pixels
        and refit: the :class:`PoseFit` of the new pose."""
        model = self._model
        p = model.point_lookup.get(point) if isinstance(point, str) else None
        if p is None:
            raise HumocapError(f"point: unknown joint or site {point!r}; the points are "
                               f"{', '.join(model.point_names)}")
        value = _setup.check_uv(repr(point), uv, self._camera, f"move({point!r})")
        tg = self._tg
        hit = np.flatnonzero(tg.idx == p)
        if len(hit):
            new_uv = tg.uv.copy()
            new_uv[hit[0]] = value
            self._tg = _setup.Targets(tg.idx, new_uv, tg.names)
            self._pb.targets = new_uv
        else:                                      # a new target: the problem is rebuilt
            self._tg = _setup.check_targets(model, self._camera, {**self.targets, point: tuple(value)})
            self._w = np.append(self._w, 1.0)[np.argsort(np.append(tg.idx, p))]
            self._pb = self._problem()
        st, _, it, conv = solve(self._pb, self._st, max_iter=self.max_iter, tol=self.tol, mu0=1e-3)
        self._st = st
        return _result(model, self._camera, self._tg, self._pb, st, bool(conv[0]), int(it.sum()),
                       self._ref.e[0, 0])


def _finish(model, camera, tg, w, lim, ref, st, prior, loss, scale, flips, pins, nbd, max_iter, tol,
            margin: float = 0.0):
    """Full fit of one start, then the depth branches; (state, cost, iterations, converged).
    ``margin``: see :func:`~humocap.fit.depth.choose_flips` (a start the user posed keeps
    its branches on near ties)."""
    def factory(start, admit=False):
        return _setup.build_problem(model, camera, tg, w, lim, ref, start, prior=prior, loss=loss,
                                    scale_px=scale, admit_start=admit)

    pb = factory(st)
    # a loose tolerance is an interactive update from a nearby pose: little damping at first
    st, cost, it, conv = solve(pb, st, max_iter=max_iter, tol=tol, mu0=1e-3 if tol > 1e-6 else 1.0)
    n = int(it.sum())
    if flips == "auto" or pins:
        targeted = set(tg.idx.tolist()) if flips == "auto" else set()
        st, spent = choose_flips(model, camera, factory, st, ref, lim, nbd, targeted, pins, margin=margin)
        n += spent
        pb = factory(st)
        st, cost, it, conv = solve(pb, st, max_iter=max_iter, tol=tol)
        n += int(it.sum())
    st, cost, n_polish, conv = _polish(factory, st, cost, conv, max_iter, tol)
    n += n_polish
    return st, float(cost[0]), n, bool(conv[0])


def _branch_search(model, camera, tg, w, lim, ref, st, cost, converged, prior, loss, scale, pins,
                   max_iter, tol, rounds: int = 2):
    """Without neighbouring keys, the image and the limits are all that decide a branch:
    flip each targeted limb in turn (not the pinned ones), put the flipped pose's angles
    back inside the limits, refit all of them at once, and keep the best when its cost is
    lower (by :data:`BRANCH_GAIN`); up to ``rounds`` times.  The ranking of
    :func:`~humocap.fit.depth.choose_flips` keeps a raw flip's limit violation in its
    score: a limb whose mirror lies beyond the limits is not tried *within* them there."""
    def factory(start):
        return _setup.build_problem(model, camera, tg, w, lim, ref, start, prior=prior, loss=loss, scale_px=scale)

    n = 0
    targeted = set(tg.idx.tolist())
    for _ in range(rounds):
        cands = []
        for j, p in limbs(model):
            if p not in targeted or j in pins:
                continue
            try:
                raw, _ = flip_state(model, camera, st, j, limits=lim)
            except HumocapError:
                continue
            e = raw.e.copy()
            e[:, 1:] = np.clip(e[:, 1:], lim[1:, :, 0], lim[1:, :, 1])
            cands.append(State(raw.t, raw.q, e))
        if not cands:
            break
        batch = State(np.concatenate([c.t for c in cands]), np.concatenate([c.q for c in cands]),
                      np.concatenate([c.e for c in cands]))
        fit, c_fit, it, _ = solve(factory(batch), batch, max_iter=BRANCH_ITER)
        n += int(it.max())
        b = int(np.argmin(c_fit))
        if not c_fit[b] < cost * (1.0 - BRANCH_GAIN):
            break
        one = State(fit.t[b:b + 1], fit.q[b:b + 1], fit.e[b:b + 1])
        one, c_new, it, conv = solve(factory(one), one, max_iter=max_iter, tol=tol)
        n += int(it.sum())
        one, c_new, n_polish, conv = _polish(factory, one, c_new, conv, max_iter, tol)
        n += n_polish
        if not c_new[0] < cost:
            break
        st, cost, converged = one, float(c_new[0]), bool(conv[0])
    return st, cost, converged, n


def _polish(factory, st, cost, conv, max_iter, tol, rounds: int = 1):
    """When the targets are met (RMS below :data:`POLISH_BELOW_PX`), re-centre the prior on
    the solution and solve again: the prior then only holds what the targets leave open
    (joints without targets, twists the image cannot see) and no longer pulls weakly seen
    directions towards the start.  With noisy targets the prior keeps them near the user's
    pose.  Skipped for loose tolerances (a drag update)."""
    n = 0
    if tol > 1e-6:
        return st, cost, n, conv
    pb = factory(st)
    _, uv, _, _ = evaluate(pb, st, jacobian=False)
    if np.sqrt(np.mean(np.sum((uv[0] - pb.targets) ** 2, -1))) > POLISH_BELOW_PX:
        return st, cost, n, conv          # targets not met: the prior keeps its say
    for _ in range(rounds):
        pb = factory(st)
        pb.t_ref, pb.q_ref, pb.e_ref = st.t.copy(), st.q.copy(), st.e.copy()
        st, cost, it, conv = solve(pb, st, max_iter=min(max_iter, 50), tol=tol, mu0=1e-2)
        n += int(it.sum())
    return st, cost, n, conv


def _check_pins(model: Model, pinned) -> dict[int, str]:
    if pinned is None:
        return {}
    if not isinstance(pinned, Mapping):
        raise HumocapError(f"pinned: expected a mapping of limb names to 'near' or 'far', got {pinned!r}")
    names = model.skeleton.joint_names
    ok = {j for j, _ in limbs(model)}
    out = {}
    for k, v in pinned.items():
        if k not in names or names.index(k) not in ok:
            raise HumocapError(f"pinned: {k!r} is not a limb (limbs are {', '.join(names[j] for j in sorted(ok))})")
        if v not in ("near", "far"):
            raise HumocapError(f"pinned[{k!r}]: expected 'near' or 'far', got {v!r}")
        out[names.index(k)] = v
    return out
