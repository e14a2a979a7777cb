"""One pose fitted to the targets of several calibrated cameras at once (issue 12).

One job: :func:`fit_views` (what ``fit_pose(skeleton, views)`` runs), its drag update
:class:`MultiViewDragFit` and its result :class:`MultiViewFit`; and :func:`fit_pose`, the
public ``humocap.fit.fit_pose``: the one-camera fit of :mod:`humocap.fit.solve` for one
camera without lens distortion, :func:`fit_views` for several views or a distorted camera.

**Views.**  ``views`` is a mapping camera name → ``(camera, targets)`` (or ``(camera,
targets, weights)`` or a :class:`View`), e.g. built by :meth:`humocap.rig.Rig.views`, or a
sequence of those, named 0, 1, …  Each view's targets are in that camera's own pixels, of
the image as recorded (its lens distortion included), as for a one-camera
:func:`~humocap.fit.fit_pose`: point name → ``(u, v)`` or an array ``(P, 2)`` with NaN rows.

**Lens.**  Every view's targets are undistorted once to the pixels of that camera's ideal
pinhole (:meth:`humocap.camera.Camera.undistort`: same K, no lens), and the solver fits
those (fx and fy as given): one state — root translation, root rotation, joint Euler
angles — shared by every camera, each with its own world→camera transform, focal lengths,
targets and weights (:class:`humocap.fit._model.ViewRows`; the kinematics is computed
once in the world frame).  Residuals are reported in each camera's *distorted* pixels,
against the targets as given: :meth:`Camera.project` of the fitted points, which is
``cv2.projectPoints``.  A single camera with distortion goes the same way (the
one-camera fit on the ideal pinhole, depth branches and all).

**No depth choice.**  With two or more views the depth of every limb is seen, so there
is no flip to choose: :attr:`MultiViewFit.alternatives` is a :class:`NoDepthChoice`
(an empty mapping that says why), and ``neighbours``, ``neighbour_times`` and ``pinned``
are accepted and not needed.  ``flips="auto"`` (default) instead chooses every view's
*labelling*: a detector may swap a person's left and right in one view; each view's
left/right labels (all, legs only, arms only) are exchanged in turn, refitted, and a
labelling whose cost falls by :data:`SWAP_GAIN` is kept (:attr:`MultiViewFit.swapped`);
``flips="keep"`` (the drag) trusts the labels.  ``"auto"`` also leaves out targets far
from the fitted body (:data:`OUTLIER_PX`: a detector's wrong point or view,
:attr:`MultiViewFit.excluded`) and, with three views or more, re-poses a camera whose view
stands out in a way a moved camera explains (:data:`OFF_VIEW_PX`, :attr:`MultiViewFit.adjusted`).
"""

from __future__ import annotations

import functools
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from .. import _quat
from ..camera import Camera
from ..errors import HumocapError
from ..motion import Pose
from ..skeleton import Skeleton
from . import _setup
from . import solve as _solve
from ._lm import State, evaluate, solve
from ._model import N_ROOT, Model, ViewRows
from .depth import branches_of_state, limbs
from .solve import MIN_TARGETS_FROM_REST, RELAXED_START_DEG, START_HEADINGS_DEG, TORSO, PoseFit

__all__ = ["fit_pose", "View", "MultiViewFit", "NoDepthChoice", "MultiViewDragFit", "fit_views", "is_views",
           "SWAP_GAIN", "SWAP_GROUPS"]

#: Relative cost decrease for which a view's exchanged left/right labels are kept.
SWAP_GAIN = 0.2

#: The groups of points whose left/right labels a view may have exchanged (besides all of them).
SWAP_GROUPS = {
    "legs": ("hip", "knee", "ankle", "calcaneus", "digit2"),
    "arms": ("shoulder", "elbow", "wrist", "dactylion", "metacarpal"),
}

#: Labellings whose views disagree (:func:`_disagreement`) within this fraction of the
#: best one's are all fitted, and the fit decides (two views that disagree tie: exchanging
#: either one's labels makes them agree, one with the person, one with its mirror image).
SWAP_TIE = 0.25

#: A wrong label costs at most this many pixels (squared) in the views' disagreement.
CONSISTENCY_CAP_PX = 40.0

#: A view whose RMS is above :data:`OFF_VIEW_PX` (px) and :data:`OFF_RATIO` times the
#: other views' median may have a camera that moved since its calibration: its pose is
#: re-estimated from the fitted body, and kept when that view's RMS falls to
#: :data:`OFF_GAIN` of what it was (noise alone gives about 0.95) and the RMS over every
#: view falls too (:attr:`MultiViewFit.adjusted`).  A side view whose detector guesses its
#: hidden side stands out less than that.
OFF_VIEW_PX = 3.0
OFF_RATIO = 2.0
OFF_GAIN = 0.6
#: Most rounds of re-posing that camera and refitting the body.
OFF_ROUNDS = 6
#: Farthest (m) a re-posed camera may move: beyond, the view is more likely wrong than moved.
OFF_MAX_M = 0.25

#: A target farther than this (px), and :data:`OUTLIER_FACTOR` times the median residual,
#: from the fitted point is left out and the pose refitted (``flips="auto"``; up to
#: :data:`OUTLIER_ROUNDS` times): a detector's wrong point, or a whole wrong view, no longer
#: pulls the others (:attr:`MultiViewFit.excluded`).
OUTLIER_PX = 40.0
OUTLIER_FACTOR = 4.0
OUTLIER_ROUNDS = 3


@dataclass(frozen=True)
class View:
    """One camera and its targets (see the module documentation).

    Attributes
    ----------
    camera : Camera
    targets : mapping or array_like
        Point name → ``(u, v)`` in this camera's pixels, or an array ``(P, 2)`` with NaN rows.
    weights : mapping or array_like, optional
        Per-point weights of this view (default: ``fit_pose``'s ``weights``, else 1).
    name : str or int, optional
        The view's name in the result (default its key or position).
    """

    camera: Camera
    targets: object
    weights: object = None
    name: object = None


class NoDepthChoice(dict):
    """The ``alternatives`` of a fit on two or more views: empty, since every limb's depth
    is seen and there is no flip to choose; :attr:`reason` says so."""

    def __init__(self, n_views: int):
        super().__init__()
        self.n_views = int(n_views)
        self.reason = (f"{n_views} views: every limb's depth is seen, so there is no depth branch "
                       "to choose")

    def __repr__(self) -> str:
        return f"NoDepthChoice({self.reason!r})"


@dataclass(frozen=True, eq=False)
class MultiViewFit(PoseFit):
    """The result of a fit on several views: a :class:`~humocap.fit.PoseFit` whose
    ``residuals_px`` (P,) and :meth:`residual` are the **first** view's (the key file's
    camera), ``rms_px`` the RMS over the targets of **every** view, and ``alternatives`` a
    :class:`NoDepthChoice` (with one view: the one-camera fit's alternatives).

    Attributes
    ----------
    view_names : tuple
        The views, in order.
    residuals_by_view : dict
        view name → ``(P,)`` pixel distances in that camera's image (lens included) from
        its targets (NaN without a target).
    rms_by_view : dict
        view name → RMS (px) over that view's targets.
    swapped : dict
        view name → ``"all"``, ``"legs"`` or ``"arms"``: the views whose left/right labels
        the fit exchanged (``flips="auto"``); their residuals are against the exchanged
        labels.
    adjusted : dict
        view name → :class:`~humocap.camera.Camera`: a view whose camera seemed to have moved
        since its calibration, re-posed on the fitted body (``flips="auto"``); its residuals
        are in that camera (three views or more: with two, either camera could have moved).
    excluded : dict
        view name → the points whose targets the fit left out as outliers
        (:data:`OUTLIER_PX`; ``flips="auto"``); their residuals are still reported, and
        ``rms_by_view`` is over every target of the view, these included.
    """

    view_names: tuple = ()
    residuals_by_view: dict = field(default_factory=dict)
    rms_by_view: dict = field(default_factory=dict)
    swapped: dict = field(default_factory=dict)
    adjusted: dict = field(default_factory=dict)
    excluded: dict = field(default_factory=dict)

    def residual_in(self, view, point: str) -> float:
        """The residual (px) of ``point`` in ``view`` (NaN without a target there)."""
        if view not in self.residuals_by_view:
            raise HumocapError(f"view: unknown view {view!r}; the views are "
                               f"{', '.join(map(repr, self.view_names))}")
        if point not in self.point_names:
            raise HumocapError(f"point: unknown joint or site {point!r}")
        return float(self.residuals_by_view[view][self.point_names.index(point)])


class _Checked:
    """One checked view: its name, camera, targets (its pixels), ideal pixels, weights."""

    def __init__(self, name, camera: Camera, tg: _setup.Targets, ideal: np.ndarray, w: np.ndarray):
        self.name, self.camera, self.tg, self.ideal, self.w = name, camera, tg, ideal, w
        self.pinhole = camera.without_distortion() if camera.has_distortion else camera

    def label(self) -> str:
        return f"views[{self.name!r}]"

    def moved(self, camera: Camera) -> _Checked:
        """The same view seen by ``camera`` (the same lens, another pose)."""
        return _Checked(self.name, camera, self.tg, self.ideal, self.w)

    def without(self, drop: np.ndarray) -> _Checked:
        """The same view with the targets ``drop`` (bool, n) weighted 0."""
        return _Checked(self.name, self.camera, self.tg, self.ideal, np.where(drop, 0.0, self.w))


def is_views(camera) -> bool:
    """Whether ``fit_pose``'s ``camera`` argument is several views rather than one Camera."""
    return isinstance(camera, (Mapping, list, tuple, View))


def _items(views) -> list[tuple[object, object]]:
    if isinstance(views, View):
        views = [views]
    if isinstance(views, Mapping):
        items = list(views.items())
    elif isinstance(views, (list, tuple)):
        items = list(enumerate(views))
    else:
        raise HumocapError(f"views: expected a mapping of camera names to (camera, targets) or a list of "
                           f"(camera, targets), got {type(views).__name__}")
    if not items:
        raise HumocapError("views: no views given")
    return items


def _check_one(model: Model, key, spec, weights) -> _Checked:
    label = f"views[{key!r}]"
    if isinstance(spec, View):
        name = key if spec.name is None else spec.name
        cam, targets, w = spec.camera, spec.targets, spec.weights
    elif isinstance(spec, (list, tuple)) and len(spec) in (2, 3):
        name, cam, targets = key, spec[0], spec[1]
        w = spec[2] if len(spec) == 3 else None
    else:
        raise HumocapError(f"{label}: expected (camera, targets), (camera, targets, weights) or a "
                           f"humocap.fit.views.View, got {type(spec).__name__}")
    if not isinstance(cam, Camera):
        raise HumocapError(f"{label}: expected a humocap.camera.Camera first, got {type(cam).__name__}")
    tg = _setup.check_targets(model, cam, targets, name=f"{label}.targets")
    try:
        wv = _setup.check_weights(model, tg, weights if w is None else w)
    except HumocapError as exc:
        raise HumocapError(f"{label}: {exc}") from None
    ideal = cam.undistort(tg.uv) if cam.has_distortion else tg.uv
    bad = np.flatnonzero(~np.all(np.isfinite(ideal), axis=-1))
    if len(bad):
        raise HumocapError(f"{label}.targets[{tg.names[bad[0]]!r}]: the lens model cannot be undone at "
                           f"({tg.uv[bad[0], 0]:.1f}, {tg.uv[bad[0], 1]:.1f}) (outside the calibrated image?)")
    return _Checked(name, cam, tg, np.asarray(ideal, float), wv)


def check_views(model: Model, views, weights=None) -> list[_Checked]:
    """Each view checked (naming the view, and the joint or site), its targets undistorted."""
    out = [_check_one(model, key, spec, weights) for key, spec in _items(views)]
    names = [v.name for v in out]
    if len(set(map(repr, names))) != len(names):
        raise HumocapError(f"views: two views have the same name ({', '.join(map(repr, names))})")
    return out


def _rows(checked: list[_Checked], targets: list[np.ndarray] | None = None):
    """The solver's rows of every view: (ViewRows, targets (n, 2), weights (n,))."""
    view = np.concatenate([np.full(len(v.tg), k) for k, v in enumerate(checked)])
    idx = np.concatenate([v.tg.idx for v in checked])
    uv = np.concatenate(targets if targets is not None else [v.ideal for v in checked])
    w = np.concatenate([v.w for v in checked])
    return ViewRows(view, idx, [v.pinhole for v in checked]), uv, w


def _problem(model, rows, uv, w, lim, ref: State, start: State, prior, loss, scale):
    """A one-camera problem builder's result, turned into the several cameras' problem."""
    tg = _setup.Targets(rows.idx, uv, ())
    pb = _setup.build_problem(model, None, tg, w, lim, ref, start, prior=prior, loss=loss, scale_px=scale)
    pb.views = rows
    return pb


def _check_in_front(model: Model, checked: list[_Checked], st: State, what: str) -> None:
    P, W, _ = model.fk(st.t, st.q, st.e)
    X = model.points(P, W)[0]
    for v in checked:
        z = v.camera.depth(X[v.tg.idx])
        bad = np.flatnonzero(z <= 1e-6)
        if len(bad):
            p = bad[0]
            raise HumocapError(f"{v.label()}: {what}'s {v.tg.names[p]} is behind that camera (depth "
                               f"{z[p]:.3f} m), so its target cannot be reached; check the view's camera (at "
                               f"{np.round(v.camera.position, 3).tolist()}) or the pose")


def _check_enough(model: Model, checked: list[_Checked]) -> None:
    names = set().union(*(v.tg.names for v in checked))
    torso = [n for n in TORSO if n in model.point_names]
    if len(names) < MIN_TARGETS_FROM_REST or len(names & set(torso)) < 2:
        raise HumocapError(
            f"views: a fit from the rest pose (init=None) needs at least {MIN_TARGETS_FROM_REST} points with "
            f"targets, 2 of them on the torso ({', '.join(torso[:4])}, ...), over all views; got "
            f"{', '.join(sorted(names))}")


def _triangulated(checked: list[_Checked]) -> dict[int, np.ndarray]:
    """Point index → world position (3,) of every point targeted in two views or more: the
    point nearest every view's ray through its target (least squares)."""
    rays: dict[int, list[tuple[np.ndarray, np.ndarray]]] = {}
    for v in checked:
        d = v.camera.ray(v.tg.uv)
        C = v.camera.position
        for p, dp in zip(v.tg.idx.tolist(), d):
            rays.setdefault(p, []).append((C, dp))
    out = {}
    for p, rs in rays.items():
        if len(rs) < 2:
            continue
        A = np.zeros((3, 3))
        b = np.zeros(3)
        for C, d in rs:
            M = np.eye(3) - np.outer(d, d)
            A += M
            b += M @ C
        if np.linalg.cond(A) < 1e8:
            out[p] = np.linalg.solve(A, b)
    return out


def _rest_starts(model: Model, checked: list[_Checked]) -> State:
    """Rest poses (limbs a little bent) at the four headings of :data:`START_HEADINGS_DEG`
    about the heading the triangulated hips and shoulders give (else facing the first
    camera), placed on the triangulated points (else on the first view's targets at the
    depth their spread gives)."""
    sk = model.skeleton
    names = model.point_names
    pts = _triangulated(checked)
    yaw0 = None
    left = np.zeros(3)
    for a, b in (("l_hip", "r_hip"), ("l_shoulder", "r_shoulder")):
        ia, ib = names.index(a), names.index(b)
        if ia in pts and ib in pts:
            left += pts[ia] - pts[ib]
    if np.hypot(left[0], left[2]) > 1e-3:
        yaw0 = np.arctan2(-left[2], left[0])             # R_y(yaw) takes the body's +X (left) there
    cam0 = checked[0].camera
    if yaw0 is None:
        fwd = cam0.rotation[2]
        toward = -np.array([fwd[0], 0.0, fwd[2]])
        yaw0 = np.arctan2(toward[0], toward[2]) if np.linalg.norm(toward) > 1e-6 else 0.0
    B = len(START_HEADINGS_DEG)
    e = np.zeros((B, model.n_joints, 3))
    for name, angles in RELAXED_START_DEG.items():
        if name in sk.joint_names:
            e[:, sk.joint_names.index(name)] = np.radians(angles)
    yaw = yaw0 + np.radians(np.asarray(START_HEADINGS_DEG, float))
    q = np.zeros((B, 4))
    q[:, 0], q[:, 2] = np.cos(yaw / 2), np.sin(yaw / 2)
    P, W, _ = model.fk(np.zeros((B, 3)), q, e)
    if len(pts) >= 2:
        idx = np.array(sorted(pts))
        Y = model.points(P, W, idx)                              # (B, n, 3) about the root
        t = np.mean([pts[p] for p in idx], axis=0) - Y.mean(axis=1)
        return State(t, q, e)
    v = max(checked, key=lambda c: len(c.tg))                  # one view sees enough: its size
    cam = v.pinhole
    Y = model.points(P, W, v.tg.idx)
    Yc = Y @ cam.rotation.T
    uv_c = v.ideal.mean(axis=0)
    spread_img = np.sqrt(np.mean(np.sum((v.ideal - uv_c) ** 2, -1)))
    spread_mod = np.sqrt(np.mean(np.sum((Yc[..., :2] - Yc[..., :2].mean(1, keepdims=True)) ** 2, -1), -1))
    depth = cam.focal * np.maximum(spread_mod, 1e-3) / max(spread_img, 1.0)
    ray = np.array([(uv_c[0] - cam.cx) / cam.focal, (uv_c[1] - cam.cy) / cam.focal_y, 1.0])
    centre = (depth[:, None] * ray - cam.translation) @ cam.rotation
    return State(centre - Y.mean(axis=1), q, e)


def _mirror(checked: list[_Checked], k: int, group: str | None) -> np.ndarray | None:
    """The order of view ``k``'s targets with its left/right labels exchanged (all points, or
    ``group``'s; pairs with both targets), or None when that view has no such pair."""
    names = checked[k].tg.names
    where = {n: i for i, n in enumerate(names)}
    perm = np.arange(len(names))
    for i, n in enumerate(names):
        other = "r_" + n[2:]
        if n.startswith("l_") and other in where and (group is None or any(g in n for g in SWAP_GROUPS[group])):
            j = where[other]
            perm[i], perm[j] = j, i
    return None if np.array_equal(perm, np.arange(len(names))) else perm


def _relabelled(v: _Checked, perm: np.ndarray) -> _Checked:
    return _Checked(v.name, v.camera, _setup.Targets(v.tg.idx, v.tg.uv[perm], v.tg.names), v.ideal[perm], v.w[perm])


def _one(st: State, b: int) -> State:
    return State(st.t[b:b + 1], st.q[b:b + 1], st.e[b:b + 1])


def _disagreement(checked: list[_Checked]) -> float:
    """How badly the views' targets agree: every point targeted in two views or more is
    triangulated (:func:`_triangulated`) and projected back into each view; the sum of the
    squared pixel errors, each capped at :data:`CONSISTENCY_CAP_PX` (a wrong label costs the
    cap, noise its square)."""
    pts = _triangulated(checked)
    total = 0.0
    for v in checked:
        sel = [i for i, p in enumerate(v.tg.idx.tolist()) if p in pts]
        if not sel:
            continue
        X = np.array([pts[v.tg.idx[i]] for i in sel])
        e = np.sum((v.camera.project(X) - v.tg.uv[sel]) ** 2, axis=-1)
        total += float(np.sum(np.minimum(np.nan_to_num(e, nan=np.inf), CONSISTENCY_CAP_PX ** 2)))
    return total


def _labellings(checked: list[_Checked]) -> list[tuple[dict, list[_Checked]]]:
    """The labellings worth fitting: as given, and each view's left/right labels exchanged
    (all, legs, arms), kept when their views agree (:func:`_disagreement`) within
    :data:`SWAP_TIE` of the best; (swapped, views) each, as given first when kept."""
    cands = [({}, checked)]
    for k in range(len(checked)):
        seen: list[np.ndarray] = []
        for group in (None, "legs", "arms"):
            perm = _mirror(checked, k, group)
            if perm is None or any(np.array_equal(perm, q) for q in seen):
                continue
            seen.append(perm)
            cands.append(({checked[k].name: group or "all"},
                          [_relabelled(v, perm) if i == k else v for i, v in enumerate(checked)]))
    score = np.array([_disagreement(c) for _, c in cands])
    keep = score <= score.min() * (1 + SWAP_TIE) + 1e-9
    return [c for c, ok in zip(cands, keep) if ok]


def _rms_by_view(model: Model, checked: list[_Checked], st: State) -> np.ndarray:
    P, W, _ = model.fk(st.t, st.q, st.e)
    X = model.points(P, W)[0]
    return np.array([np.sqrt(np.mean(np.sum((v.camera.project(X[v.tg.idx]) - v.tg.uv) ** 2, -1)))
                     for v in checked])


def _camera_pose(v: _Checked, X: np.ndarray, rounds: int = 15) -> Camera:
    """View ``v``'s camera re-posed (rotation and translation; Gauss–Newton, numeric
    derivatives) so that the points ``X`` (n, 3) of its targets project onto them in its
    ideal pinhole (the lens undone on the targets)."""
    cam = v.pinhole
    R, t = np.array(cam.rotation), np.array(cam.translation)
    f = np.array([cam.focal, cam.focal_y])
    c = np.array([cam.cx, cam.cy])

    def res(x):
        Rx = _quat.matrix(_quat.from_rotvec(x[:3])) @ R
        Xc = X @ Rx.T + (t + x[3:])
        return (f * Xc[:, :2] / Xc[:, 2:3] + c - v.ideal).ravel()

    x = np.zeros(6)
    for _ in range(rounds):
        r0 = res(x)
        Jn = np.stack([(res(x + h) - r0) / 1e-6 for h in np.eye(6) * 1e-6], axis=1)
        step = np.linalg.lstsq(Jn, -r0, rcond=None)[0]
        x = x + step
        if np.abs(step).max() < 1e-10:
            break
    Rx = _quat.matrix(_quat.from_rotvec(x[:3])) @ R
    return v.camera.with_pose(Rx, t + x[3:])


def _residuals(model: Model, checked: list[_Checked], st: State) -> list[np.ndarray]:
    """Each view's target distances (n_v,) in its own (distorted) pixels."""
    P, W, _ = model.fk(st.t, st.q, st.e)
    X = model.points(P, W)[0]
    return [np.linalg.norm(v.camera.project(X[v.tg.idx]) - v.tg.uv, axis=-1) for v in checked]


def _drop_outliers(model, checked, lim, ref, st, cost, conv, opts, max_iter, tol):
    """Leave out the targets beyond :data:`OUTLIER_PX` and :data:`OUTLIER_FACTOR` times the
    median residual, refit, up to :data:`OUTLIER_ROUNDS` times.  Returns (checked, state,
    cost, converged, iterations, excluded)."""
    n = 0
    for _ in range(OUTLIER_ROUNDS):
        res = _residuals(model, checked, st)
        used = np.concatenate([r[v.w > 0] for r, v in zip(res, checked)])
        if not used.size:
            break
        limit = max(OUTLIER_PX, OUTLIER_FACTOR * float(np.median(used)))
        drops = [(r > limit) & (v.w > 0) for r, v in zip(res, checked)]
        if not any(d.any() for d in drops):
            break
        checked = [v.without(d) for v, d in zip(checked, drops)]
        rows, uv, w = _rows(checked)
        st, c, it, cv = solve(_problem(model, rows, uv, w, lim, ref, st, **opts), st, max_iter=max_iter, tol=tol)
        cost, conv, n = float(c[0]), bool(cv[0]), n + int(it.sum())
    excluded = {}
    for v, w0 in zip(checked, (v.w for v in checked)):
        names = tuple(nm for nm, wt in zip(v.tg.names, w0) if wt == 0)
        if names:
            excluded[v.name] = names
    return checked, st, cost, conv, n, excluded


def _adjust_cameras(model, checked, lim, ref, st, cost, conv, opts, max_iter, tol):
    """Each of the (up to two) worst views above :data:`OFF_VIEW_PX` and :data:`OFF_RATIO`
    times the others' median in turn: its camera
    re-posed on the fitted body and the body refitted, up to :data:`OFF_ROUNDS` times
    (while that view's RMS falls); the best kept when that view's
    RMS falls to :data:`OFF_GAIN` of what it was, the RMS over every view falls too and the
    camera moved at most :data:`OFF_MAX_M`.  Returns (checked, state,
    cost, converged, iterations, adjusted)."""
    rms = _rms_by_view(model, checked, st)
    before = float(np.sqrt(np.mean(rms ** 2)))
    best, n = None, 0
    for k in np.argsort(-rms)[:2]:
        if len(checked) < 2 or not (rms[k] > OFF_VIEW_PX and rms[k] > OFF_RATIO * np.median(np.delete(rms, k))):
            break
        new, one, last = list(checked), st, rms[k]
        for _ in range(OFF_ROUNDS):
            P, W, _ = model.fk(one.t, one.q, one.e)
            X = model.points(P, W)[0]
            new[k] = checked[k].moved(_camera_pose(new[k], X[new[k].tg.idx]))
            rows, uv, w = _rows(new)
            one, c1, it, cv = solve(_problem(model, rows, uv, w, lim, ref, one, **opts), one, max_iter=max_iter,
                                    tol=tol)
            n += int(it.sum())
            rms_new = _rms_by_view(model, new, one)
            if rms_new[k] > 0.95 * last:            # no longer falling
                break
            last = rms_new[k]
        after = float(np.sqrt(np.mean(rms_new ** 2)))
        shift = float(np.linalg.norm(new[k].camera.position - checked[k].camera.position))
        if (rms_new[k] < OFF_GAIN * rms[k] and after < before and shift <= OFF_MAX_M
                and (best is None or after < best[0])):
            best = (after, new, one, float(c1[0]), bool(cv[0]), {checked[k].name: new[k].camera})
    if best is None:
        return checked, st, cost, conv, n, {}
    return best[1], best[2], best[3], best[4], n, best[5]


def fit_views(skeleton: Skeleton, views, targets=None, *, init: Pose | None = None, weights=None,
              limits="anatomical", prior: float = 0.03, loss: str = "huber", loss_scale_px: float = 10.0,
              flips: str = "auto", pinned=None, neighbours=None, neighbour_times=None,
              alternatives: bool = False, max_iter: int = 100, tol: float = 1e-10) -> MultiViewFit:
    """Fit ``skeleton``'s pose to the targets of several cameras: ``fit_pose(skeleton,
    views)`` (see the module documentation for ``views``).

    Parameters are :func:`~humocap.fit.fit_pose`'s, except: ``targets`` must be None (each
    view carries its own); ``weights`` applies to every view without weights of its own;
    with two views or more ``flips="auto"`` chooses each view's left/right labelling
    (``"keep"`` trusts them), and ``pinned``, ``neighbours``, ``neighbour_times`` and
    ``alternatives`` are not needed (the depth is seen).  One view goes to the one-camera
    fit on its ideal pinhole (its lens undone on the targets), with all of its options.

    Returns
    -------
    MultiViewFit

    Raises
    ------
    HumocapError
        Naming the view (``views['cam02']`` or ``views[1]``) and the joint or site: a bad
        view, camera or target, a target the lens model cannot undo, too few targets over
        all views for a fit from the rest pose, a targeted point of ``init`` behind a
        view's camera; or a bad argument.
    """
    model = _setup.check_skeleton(skeleton)
    if targets is not None:
        raise HumocapError("targets: with several views each view carries its targets, (camera, targets); "
                           "give targets=None")
    if flips not in ("auto", "keep"):
        raise HumocapError(f"flips: expected 'auto' or 'keep', got {flips!r}")
    checked = check_views(model, views, weights)
    if len(checked) == 1:
        return _single(skeleton, checked[0], init=init, limits=limits, prior=prior, loss=loss,
                       loss_scale_px=loss_scale_px, flips=flips, pinned=pinned, neighbours=neighbours,
                       neighbour_times=neighbour_times, alternatives=alternatives, max_iter=max_iter, tol=tol)
    lim = _setup.check_limits(model, limits)
    if not np.isfinite(prior) or prior <= 0:
        raise HumocapError(f"prior: expected a weight > 0, got {prior!r}")
    if not np.isfinite(loss_scale_px) or loss_scale_px <= 0:
        raise HumocapError(f"loss_scale_px: expected a scale > 0 pixels, got {loss_scale_px!r}")
    opts = dict(prior=prior, loss=loss, scale=loss_scale_px)
    if init is None:
        _check_enough(model, checked)
        ref0 = None
    else:
        ref0 = _setup.state_from_pose(model, _setup.check_pose(model, init), lim)
        _check_in_front(model, checked, ref0, "init")
    options = _labellings(checked) if flips == "auto" else [({}, checked)]
    iterations = 0
    fits = []
    for swapped, labelled in options:
        st, ref, cost, conv, n = _fit_once(model, labelled, lim, ref0, opts, max_iter, tol)
        iterations += n
        fits.append((swapped, labelled, st, cost, conv, ref))
    best = min(fits, key=lambda f: f[3])
    if best[0] and not fits[0][0] and not best[3] < (1.0 - SWAP_GAIN) * fits[0][3]:
        best = fits[0]                   # the labels as given, unless another labelling is clearly better
    swapped, checked, st, cost, conv, ref = best
    adjusted: dict = {}
    excluded: dict = {}
    if flips == "auto":
        given_zero = {v.name: set(nm for nm, wt in zip(v.tg.names, v.w) if wt == 0) for v in checked}
        checked, st, cost, conv, n, excluded = _drop_outliers(model, checked, lim, ref, st, cost, conv, opts,
                                                              max_iter, tol)
        excluded = {k: tuple(p for p in names if p not in given_zero[k]) for k, names in excluded.items()}
        excluded = {k: names for k, names in excluded.items() if names}
        iterations += n
        if len(checked) >= 3:
            checked, st, cost, conv, n, adjusted = _adjust_cameras(model, checked, lim, ref, st, cost, conv, opts,
                                                                   max_iter, tol)
            iterations += n
    rows, uv, w = _rows(checked)
    pb = _problem(model, rows, uv, w, lim, ref, st, **opts)
    return _result(model, checked, pb, st, conv, iterations, None if ref0 is None else ref0.e[0, 0], swapped,
                   adjusted, excluded)


def _fit_once(model: Model, checked: list[_Checked], lim, ref0: State | None, opts: dict, max_iter: int,
              tol: float):
    """One labelling's fit: from ``ref0`` or from the rest-pose starts (rigidly first, the
    best start kept).  Returns (state, prior's reference, cost, converged, iterations)."""
    rows, uv, w = _rows(checked)
    n = 0
    if ref0 is None:
        starts = _rest_starts(model, checked)
        pb = _problem(model, rows, uv, w, lim, starts, starts, **opts)
        pb.free = np.zeros(model.n_params, bool)
        pb.free[:N_ROOT] = True
        st, _, it, _ = solve(pb, starts, max_iter=30, tol=1e-6)
        n += int(it.sum())
        pb.free = None
        st, cost, it, _ = solve(pb, st, max_iter=min(max_iter, 40), tol=max(tol, 1e-6))
        n += int(it.sum())
        b = int(np.argmin(cost))
        if not np.isfinite(cost[b]):
            _check_in_front(model, checked, _one(starts, b), "the rest-pose start")
        ref, st = _one(starts, b), _one(st, b)
    else:
        ref = st = ref0
    pb = _problem(model, rows, uv, w, lim, ref, st, **opts)
    st, cost, it, conv = solve(pb, st, max_iter=max_iter, tol=tol, mu0=1e-3 if tol > 1e-6 else 1.0)
    return st, ref, float(cost[0]), bool(conv[0]), n + int(it.sum())


def _result(model: Model, checked: list[_Checked], pb, st: State, converged: bool, iterations: int,
            root_near, swapped: dict, adjusted: dict | None = None, excluded: dict | None = None) -> MultiViewFit:
    """The :class:`MultiViewFit` of state ``st``: residuals in every camera's own pixels."""
    pose = _setup.pose_from_state(model, st, root_euler_near=root_near)
    cost = evaluate(pb, st, jacobian=False)[0]
    P, W, _ = model.fk(st.t, st.q, st.e)
    X = model.points(P, W)[0]
    by_view, rms_view, sq = {}, {}, []
    for v in checked:
        res = np.full(model.n_points, np.nan)
        res[v.tg.idx] = np.linalg.norm(v.camera.project(X[v.tg.idx]) - v.tg.uv, axis=-1)
        by_view[v.name] = res
        rms_view[v.name] = float(np.sqrt(np.mean(res[v.tg.idx] ** 2)))
        sq.append(res[v.tg.idx] ** 2)
    names = model.skeleton.joint_names
    targeted = set(np.concatenate([v.tg.idx for v in checked]).tolist())
    ends = dict(limbs(model))
    br = {names[j]: b for j, b in branches_of_state(model, checked[0].camera, st).items() if ends[j] in targeted}
    first = checked[0].name
    return MultiViewFit(pose, by_view[first], float(np.sqrt(np.mean(np.concatenate(sq)))), converged, iterations,
                        NoDepthChoice(len(checked)), br, model.point_names, float(cost[0]),
                        tuple(v.name for v in checked), by_view, rms_view, swapped, adjusted or {}, excluded or {})


def _single(skeleton: Skeleton, v: _Checked, **options) -> MultiViewFit:
    """One view: the one-camera fit on the view's ideal pinhole and undistorted targets
    (its canvas widened when the lens moves a target beyond the image: a shift of the
    principal point, nothing else), residuals back in the camera's own pixels."""
    model = _setup.check_skeleton(skeleton)
    cam, uv = v.pinhole, v.ideal
    lo = np.minimum(uv.min(axis=0), 0.0)
    hi = np.maximum(uv.max(axis=0) - [cam.width - 1, cam.height - 1], 0.0)
    pad = int(np.ceil(max(-lo.min(), hi.max())))
    if pad:
        cam = Camera(cam.width + 2 * pad, cam.height + 2 * pad, cam.focal, cam.cx + pad, cam.cy + pad,
                     cam.rotation, cam.translation, focal_y=cam.focal_y)
        uv = uv + pad
    full = np.full((model.n_points, 2), np.nan)
    full[v.tg.idx] = uv
    wts = np.ones(model.n_points)
    wts[v.tg.idx] = v.w
    r = _solve.fit_pose(skeleton, cam, full, weights=wts, **options)
    st = _setup.state_from_pose(model, r.pose)
    P, W, _ = model.fk(st.t, st.q, st.e)
    X = model.points(P, W)[0]
    res = np.full(model.n_points, np.nan)
    res[v.tg.idx] = np.linalg.norm(v.camera.project(X[v.tg.idx]) - v.tg.uv, axis=-1)
    rms = float(np.sqrt(np.mean(res[v.tg.idx] ** 2)))
    return MultiViewFit(r.pose, res, rms, r.converged, r.iterations, r.alternatives, r.branches, r.point_names,
                        r.cost, (v.name,), {v.name: res}, {v.name: rms}, {})


class MultiViewDragFit:
    """The fit of one drag on several views, kept between pointer moves (as
    :class:`~humocap.fit.DragFit` for one camera): :meth:`move` sets one point's target in
    one view and refits from the previous move's result, the prior towards ``init``, the
    labels kept.  On release call ``fit_pose(skeleton, views, init=...)`` on
    :attr:`targets`.

    Parameters
    ----------
    skeleton, views, init, weights, limits, prior, loss, loss_scale_px
        As for :func:`fit_views`; ``init`` (the key's pose before the drag) is required.
    tol, max_iter : float, int
        The solver's stop and iteration limit per move (an interactive update's).
    """

    def __init__(self, skeleton: Skeleton, views, *, init: Pose, weights=None, limits="anatomical",
                 prior: float = 0.03, loss: str = "huber", loss_scale_px: float = 10.0, tol: float = 1e-3,
                 max_iter: int = 100):
        model = _setup.check_skeleton(skeleton)
        self._model = model
        self._checked = check_views(model, views, weights)
        self._lim = _setup.check_limits(model, limits)
        if not np.isfinite(prior) or prior <= 0:
            raise HumocapError(f"prior: expected a weight > 0, got {prior!r}")
        if not np.isfinite(loss_scale_px) or loss_scale_px <= 0:
            raise HumocapError(f"loss_scale_px: expected a scale > 0 pixels, got {loss_scale_px!r}")
        self._ref = _setup.state_from_pose(model, _setup.check_pose(model, init), self._lim)
        _check_in_front(model, self._checked, self._ref, "init")
        self._opts = dict(prior=prior, loss=loss, scale=loss_scale_px)
        self._st = self._ref
        self._build()
        self.tol, self.max_iter = float(tol), int(max_iter)

    def _build(self) -> None:
        self._rows, uv, w = _rows(self._checked)
        self._pb = _problem(self._model, self._rows, uv, w, self._lim, self._ref, self._ref, **self._opts)
        self._start = np.cumsum([0] + [len(v.tg) for v in self._checked])

    @property
    def view_names(self) -> tuple:
        return tuple(v.name for v in self._checked)

    @property
    def targets(self) -> dict:
        """The current targets: view name → {point name → (u, v)} (the view's own pixels)."""
        return {v.name: {n: (float(u), float(w)) for n, (u, w) in zip(v.tg.names, v.tg.uv)}
                for v in self._checked}

    def views(self) -> dict:
        """The current views, name → (camera, targets), for the release's ``fit_pose``."""
        return {v.name: (v.camera, dict(t)) for v, t in zip(self._checked, self.targets.values())}

    def move(self, view, point: str, uv) -> MultiViewFit:
        """Set ``point``'s target in ``view`` (added if it had none) to ``uv`` (that camera's
        pixels) and refit."""
        names = [v.name for v in self._checked]
        if view not in names:
            raise HumocapError(f"view: unknown view {view!r}; the views are {', '.join(map(repr, names))}")
        k = names.index(view)
        v = self._checked[k]
        model = self._model
        p = model.point_lookup.get(point) if isinstance(point, str) else None
        if p is None:
            raise HumocapError(f"point: unknown joint or site {point!r}; the points are "
                               f"{', '.join(model.point_names)}")
        value = _setup.check_uv(repr(point), uv, v.camera, f"move({view!r}, {point!r})")
        ideal = v.camera.undistort(value) if v.camera.has_distortion else value
        if not np.all(np.isfinite(ideal)):
            raise HumocapError(f"move({view!r}, {point!r}): the lens model cannot be undone at {tuple(value)}")
        hit = np.flatnonzero(v.tg.idx == p)
        if len(hit):
            i = hit[0]
            tuv, iuv = v.tg.uv.copy(), v.ideal.copy()
            tuv[i], iuv[i] = value, ideal
            self._checked[k] = _Checked(v.name, v.camera, _setup.Targets(v.tg.idx, tuv, v.tg.names), iuv, v.w)
            targets = self._pb.targets.copy()
            targets[self._start[k] + i] = ideal
            self._pb.targets = targets
        else:                                    # a new target: that view's rows are rebuilt
            order = np.argsort(np.append(v.tg.idx, p))
            idx = np.append(v.tg.idx, p)[order]
            tg = _setup.Targets(idx, np.vstack([v.tg.uv, value])[order], tuple(model.point_names[i] for i in idx))
            self._checked[k] = _Checked(v.name, v.camera, tg, np.vstack([v.ideal, ideal])[order],
                                        np.append(v.w, 1.0)[order])
            self._build()
        st, _, it, conv = solve(self._pb, self._st, max_iter=self.max_iter, tol=self.tol, mu0=1e-3)
        self._st = st
        return _result(model, self._checked, self._pb, st, bool(conv[0]), int(it.sum()), self._ref.e[0, 0], {})


@functools.wraps(_solve.fit_pose)
def fit_pose(skeleton: Skeleton, camera, targets=None, **options) -> PoseFit:
    if isinstance(camera, Camera) and not camera.has_distortion:
        return _solve.fit_pose(skeleton, camera, targets, **options)       # the one-camera fit, as it was
    if isinstance(camera, Camera):
        if targets is None:
            raise HumocapError("targets: expected a mapping of point names to (u, v) or an array (P, 2), got None "
                               "(several views: give camera=[(camera, targets), ...])")
        camera, targets = [(camera, targets)], None
    elif not is_views(camera):
        raise HumocapError(f"camera: expected a humocap.camera.Camera (with targets) or views, a mapping of camera "
                           f"names to (camera, targets), got {type(camera).__name__}")
    return fit_views(skeleton, camera, targets, **options)


fit_pose.__doc__ = (_solve.fit_pose.__doc__ or "") + """
    Several views
    -------------
    ``camera`` may instead be several calibrated cameras: a mapping camera name →
    ``(camera, targets[, weights])`` (e.g. :meth:`humocap.rig.Rig.views`) or a list of
    those, with ``targets=None``: one pose seen by all of them, each camera's lens
    distortion included (:func:`humocap.fit.views.fit_views`, a
    :class:`~humocap.fit.views.MultiViewFit`).  One camera with lens distortion goes there
    too (its lens undone on the targets).
"""
