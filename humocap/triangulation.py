"""Triangulation: 3D points from the 2D points of several calibrated cameras.

One job: a confidence-weighted DLT on undistorted normalised coordinates, with the views
that disagree left out, and a detector's left/right swaps undone view by view.

* :func:`triangulate`: a view whose reprojection error exceeds ``threshold_px`` (15 px,
  Pose2Sim's) is left out, trying every subset of the views from the largest down to two;
  a point seen by fewer than two views that agree has no 3D position (NaN).
* :func:`fix_swaps`: per view and frame, exchange the left and right keypoints when that
  lowers the triangulation's score.
* :func:`triangulate_landmarks`: a detector's landmarks in every view (``(u, v,
  visibility)``) mapped to the humanoid's points, swaps undone, triangulated with the
  visibility as confidence: :class:`Markers`.

Conventions: :mod:`humocap.camera`'s (OpenCV camera axes, pixel centres, lens model); the
3D points are in the cameras' world, metres.  These were in :mod:`humocap.calibration`,
which still exports them.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from .camera import Camera
from .errors import HumocapError
from .skeleton import Skeleton, forward_kinematics

__all__ = ["THRESHOLD_PX", "SIZE_PAIRS", "Markers", "Triangulation", "check_cameras", "fix_swaps", "lr_pairs",
           "triangulate", "triangulate_landmarks"]

#: Pose2Sim's reprojection threshold: a view further than this from the point is left out
THRESHOLD_PX = 15.0


def check_cameras(cameras: object) -> dict[str, Camera]:
    """``cameras`` as a dict of camera name to :class:`~humocap.camera.Camera`, checked
    (a non-empty mapping, names non-empty strings); raises :class:`HumocapError` naming the entry."""
    if not isinstance(cameras, Mapping) or not cameras:
        raise HumocapError("cameras: expected a non-empty dict of camera name to Camera")
    for name, cam in cameras.items():
        if not isinstance(name, str) or not name:
            raise HumocapError(f"cameras: expected camera names as strings, got {name!r}")
        if not isinstance(cam, Camera):
            raise HumocapError(f"cameras[{name!r}]: expected a Camera, got {type(cam).__name__}")
    return dict(cameras)


# ----------------------------------------------------------------------------- triangulation
@dataclass(frozen=True)
class Triangulation:
    """The result of :func:`triangulate`.

    Attributes
    ----------
    points : ndarray, shape (..., 3)
        World points (metres), NaN where fewer than two views agree.
    reprojection_px : dict of str to ndarray, shape (...)
        Per camera, the distance in pixels between its 2D point and the 3D point's image,
        for every view that saw the point (also the views left out, to show how far off
        they were); NaN where the camera had no point or there is no 3D point.
    used : dict of str to ndarray of bool, shape (...)
        Per camera, whether its view went into the point.
    n_views : ndarray of int, shape (...)
        How many views the point was triangulated from: 0 (no 3D point, and fewer than two
        views saw it) or 1 (no 3D point: only one view saw it, or no two views agreed; the
        view that remains is in ``used``, whose ray ``cameras[name].ray(uv)`` a single-view
        fit can take), else 2 or more.
    """

    points: np.ndarray
    reprojection_px: dict[str, np.ndarray]
    used: dict[str, np.ndarray]
    n_views: np.ndarray

    def median_px(self) -> float:
        """The median reprojection error over every used view of every point (px)."""
        errs = np.concatenate([e[u].ravel() for e, u in zip(self.reprojection_px.values(), self.used.values())])
        errs = errs[np.isfinite(errs)]
        return float(np.median(errs)) if errs.size else math.nan


def _dlt(P: np.ndarray, xy: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Weighted DLT: ``P`` (V, 3, 4) world→normalised camera, ``xy`` (N, V, 2), ``w`` (N, V)
    (0 leaves a view out).  Homogeneous least squares via the 4 × 4 normal matrix."""
    rows = np.concatenate([xy[..., 0, None] * P[None, :, 2] - P[None, :, 0],
                           xy[..., 1, None] * P[None, :, 2] - P[None, :, 1]], axis=1)      # (N, 2V, 4)
    rows = rows * np.concatenate([w, w], axis=1)[..., None]
    _, vecs = np.linalg.eigh(np.einsum("nri,nrj->nij", rows, rows))
    X = vecs[..., 0]
    with np.errstate(divide="ignore", invalid="ignore"):
        return X[..., :3] / X[..., 3:]


def triangulate(cameras: Mapping[str, Camera], points_2d: Mapping[str, npt.ArrayLike],
                confidence: Mapping[str, npt.ArrayLike] | None = None, *,
                threshold_px: float = THRESHOLD_PX) -> Triangulation:
    """3D points from the 2D points of several calibrated cameras.

    Parameters
    ----------
    cameras : dict of str to Camera
        The calibration (:func:`load`), with lens distortion.
    points_2d : dict of str to array_like, shape (..., 2)
        Per camera (a name of ``cameras``), the pixels of the same points in its image,
        all with the same shape; NaN where the camera does not see a point.
    confidence : dict of str to array_like, shape (...), optional
        Per camera, a weight >= 0 of each point (a detector's score); 0 or NaN leaves the
        point of that view out.  Default 1 everywhere.
    threshold_px : float
        A view whose reprojection error exceeds this is left out (Pose2Sim's 15 px).

    Returns
    -------
    Triangulation
        ``points`` (..., 3) in the calibration's world, metres.

    Notes
    -----
    Every point is first triangulated from all its views (a DLT on undistorted normalised
    coordinates, rows weighted by confidence).  If a used view reprojects further than
    ``threshold_px`` (or the point is behind one of them), every subset of its views with
    one view fewer is tried, then two fewer..., down to two views: the subset kept is the
    largest one whose views all reproject within the threshold, and among those the one
    with the smallest mean error.  If not even two views agree, the point has no 3D
    position: ``points`` is NaN and ``n_views`` 1 (``used`` names the view with the
    highest confidence) or 0.

    Examples
    --------
    >>> cams = {"left": Camera(640, 480, 500.0).look_at([-2, 1, 3], [0, 1, 0]),
    ...         "right": Camera(640, 480, 500.0).look_at([2, 1, 3], [0, 1, 0])}
    >>> p = np.array([0.1, 1.2, 0.0])
    >>> t = triangulate(cams, {name: cam.project(p) for name, cam in cams.items()})
    >>> np.round(t.points, 9) + 0.0, int(t.n_views)
    (array([0.1, 1.2, 0. ]), 2)
    >>> alone = triangulate(cams, {"left": cams["left"].project(p), "right": [np.nan, np.nan]})
    >>> alone.points, int(alone.n_views), bool(alone.used["left"])
    (array([nan, nan, nan]), 1, True)
    """
    cams = check_cameras(cameras)
    if not isinstance(points_2d, Mapping) or not points_2d:
        raise HumocapError("points_2d: expected a non-empty dict of camera name to (..., 2) pixels")
    names = list(points_2d)
    for n in names:
        if n not in cams:
            raise HumocapError(f"points_2d: camera {n!r} is not in the calibration ({', '.join(cams)})")
    uv = []
    for n in names:
        a = np.asarray(points_2d[n], dtype=np.float64)
        if a.ndim < 1 or a.shape[-1] != 2:
            raise HumocapError(f"points_2d[{n!r}]: expected shape (..., 2), got {a.shape}")
        if np.any(np.isinf(a)):
            raise HumocapError(f"points_2d[{n!r}]: infinite pixels (NaN marks a missing point)")
        uv.append(a)
    shape = uv[0].shape[:-1]
    for n, a in zip(names, uv):
        if a.shape[:-1] != shape:
            raise HumocapError(f"points_2d[{n!r}]: shape {a.shape} differs from {names[0]!r}'s {uv[0].shape}")
    thr = float(threshold_px)
    if not thr > 0:
        raise HumocapError(f"threshold_px: expected a number of pixels > 0, got {threshold_px!r}")
    V = len(names)
    UV = np.stack([a.reshape(-1, 2) for a in uv], axis=1)                    # (N, V, 2)
    W = np.ones(UV.shape[:2])
    if confidence is not None:
        for j, n in enumerate(names):
            if n in confidence:
                c = np.asarray(confidence[n], dtype=np.float64)
                if c.shape != shape:
                    raise HumocapError(f"confidence[{n!r}]: expected shape {shape}, got {c.shape}")
                if np.any(c < 0):
                    raise HumocapError(f"confidence[{n!r}]: expected weights >= 0")
                W[:, j] = np.nan_to_num(c.reshape(-1), nan=0.0, posinf=0.0)
    seen = np.all(np.isfinite(UV), axis=-1) & (W > 0)
    W = np.where(seen, W, 0.0)
    xy = np.stack([cams[n].normalized(np.where(seen[:, j, None], UV[:, j], 0.0)) for j, n in enumerate(names)],
                  axis=1)
    seen &= np.all(np.isfinite(xy), axis=-1)
    xy = np.where(seen[..., None], xy, 0.0)
    P = np.stack([np.hstack([cams[n].rotation, cams[n].translation[:, None]]) for n in names])

    def reproject(X: np.ndarray, idx: np.ndarray | slice = slice(None)) -> tuple[np.ndarray, np.ndarray]:
        err = np.stack([np.linalg.norm(cams[n].project(X) - UV[idx, j], axis=-1) for j, n in enumerate(names)], 1)
        depth = np.stack([cams[n].depth(X) for n in names], axis=1)
        return err, depth

    N = UV.shape[0]
    best_X = np.full((N, 3), np.nan)
    best_used = np.zeros((N, V), bool)
    best_size = np.zeros(N, int)
    best_err = np.full(N, np.inf)
    for size in range(V, 1, -1):
        todo = best_size == 0
        if not todo.any():
            break
        for subset in itertools.combinations(range(V), size):
            mask = np.zeros(V, bool)
            mask[list(subset)] = True
            cand = todo & np.all(seen[:, mask], axis=1)
            if not cand.any():
                continue
            idx = np.flatnonzero(cand)
            X = _dlt(P, xy[idx], W[idx] * mask)
            err, depth = reproject(X, idx)
            sub_err, sub_depth = err[:, mask], depth[:, mask]
            ok = np.all(np.isfinite(X), axis=1) & np.all(sub_depth > 0, axis=1) & np.all(sub_err <= thr, axis=1)
            mean = sub_err.mean(axis=1)
            better = ok & (mean < best_err[idx])
            k = idx[better]
            best_X[k], best_err[k] = X[better], mean[better]
            best_used[k] = mask
        best_size[todo & np.isfinite(best_err)] = size
    single = (best_size == 0) & seen.any(axis=1)
    if single.any():
        best_used[single, np.argmax(np.where(seen[single], W[single], -1.0), axis=1)] = True
    n_views = np.where(best_size > 0, best_size, single.astype(int))
    err = np.full((N, V), np.nan)
    has = np.all(np.isfinite(best_X), axis=1)
    err[has] = reproject(best_X[has], np.flatnonzero(has))[0]
    err = np.where(seen, err, np.nan)
    return Triangulation(points=best_X.reshape(shape + (3,)),
                         reprojection_px={n: err[:, j].reshape(shape) for j, n in enumerate(names)},
                         used={n: best_used[:, j].reshape(shape) for j, n in enumerate(names)},
                         n_views=n_views.reshape(shape))


def fix_swaps(cameras: Mapping[str, Camera], points_2d: Mapping[str, npt.ArrayLike],
              pairs: Iterable[tuple[int, int]], confidence: Mapping[str, npt.ArrayLike] | None = None, *,
              threshold_px: float = THRESHOLD_PX) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
    """Undo a detector's left/right swaps, the most telling view first.

    ``points_2d[name]`` is ``(..., K, 2)``: K keypoints per frame; ``pairs`` lists the
    (left, right) keypoint indices.  A frame's score is the sum over the paired keypoints of
    the mean reprojection error of the views used, plus ``threshold_px`` for every view left
    out (:func:`triangulate`'s rule).  Per frame, the one view whose left and right keypoints
    exchanged lower the score most is exchanged, and again with the views not yet exchanged,
    while the score drops (so a view that is wrong is found first, before a view that is right
    but disagrees with it).  Returns the
    corrected points (new arrays) and, per camera, the frames ``(...)`` where its view was
    swapped (exchange that view's confidences the same way before :func:`triangulate`).
    """
    names = list(points_2d)
    pts = {n: np.array(points_2d[n], dtype=np.float64) for n in names}
    idx = [(int(a), int(b)) for a, b in pairs]
    if not idx:
        raise HumocapError("pairs: expected (left, right) keypoint indices")
    k = pts[names[0]].shape[-2] if pts[names[0]].ndim >= 2 else 0
    if any(not (0 <= a < k and 0 <= b < k and a != b) for a, b in idx):
        raise HumocapError(f"pairs: expected pairs of distinct keypoint indices below {k}, got {idx}")
    left, right = [a for a, _ in idx], [b for _, b in idx]
    order = np.arange(k)
    order[left], order[right] = right, left
    conf = None if confidence is None else {n: np.asarray(c, dtype=np.float64) for n, c in confidence.items()}
    paired = left + right

    def score(p: dict[str, np.ndarray], c: dict[str, np.ndarray] | None) -> np.ndarray:
        sub = {n: p[n][..., paired, :] for n in names}
        csub = None if c is None else {n: v[..., paired] for n, v in c.items()}
        t = triangulate(cameras, sub, csub, threshold_px=threshold_px)
        err = np.stack([np.where(t.used[n], t.reprojection_px[n], 0.0) for n in names], -1).sum(-1)
        err = err / np.maximum(t.n_views, 1)
        seen = np.stack([np.all(np.isfinite(sub[n]), -1) for n in names], -1).sum(-1)
        return (err + threshold_px * (seen - t.n_views)).sum(-1)

    lead = pts[names[0]].shape[:-2]
    flat = {n: p.reshape(-1, *p.shape[-2:]).copy() for n, p in pts.items()}
    fconf = None if conf is None else {n: c.reshape(-1, c.shape[-1]).copy() for n, c in conf.items()}
    swapped = {n: np.zeros(flat[names[0]].shape[0], bool) for n in names}
    best = score(flat, fconf)
    rows = np.arange(best.shape[0])                 # the frames still to look at
    for _ in range(len(names)):                     # at most one exchange per view and frame
        sub = {n: flat[n][rows] for n in names}
        csub = None if fconf is None else {n: c[rows] for n, c in fconf.items()}
        scores = np.full((rows.size, len(names)), np.inf)
        for j, n in enumerate(names):
            trial = dict(sub)
            trial[n] = sub[n][:, order]
            tconf = None
            if csub is not None:
                tconf = dict(csub)
                if n in csub:
                    tconf[n] = csub[n][:, order]
            scores[:, j] = np.where(swapped[n][rows], np.inf, score(trial, tconf))
        pick = np.argmin(scores, -1)
        top = scores[np.arange(rows.size), pick]
        gain = top < best[rows]
        if not gain.any():
            break
        for j, n in enumerate(names):
            k = rows[gain & (pick == j)]
            flat[n][k] = flat[n][k][:, order]
            if fconf is not None and n in fconf:
                fconf[n][k] = fconf[n][k][:, order]
            swapped[n][k] = True
        best[rows[gain]] = top[gain]
        rows = rows[gain]                           # a frame that did not change will not
    out = {n: flat[n].reshape(pts[n].shape) for n in names}
    return out, {n: v.reshape(lead) for n, v in swapped.items()}


# ----------------------------------------------------------------------------- detector landmarks
@dataclass(frozen=True)
class Markers:
    """The humanoid's points triangulated from a detector's landmarks in several views
    (:func:`triangulate_landmarks`).

    Attributes
    ----------
    names : tuple of str
        The humanoid's point names (``Skeleton.point_names``), one per marker.
    triangulation : Triangulation
        ``points`` ``(frames, markers, 3)`` in the cameras' world, metres, and the
        reprojection errors per view.
    points_2d, confidence : dict of str to ndarray
        Per camera, the pixels ``(frames, markers, 2)`` and weights ``(frames, markers)``
        that were triangulated (after the left/right swaps were undone).
    swapped : dict of str to ndarray of bool, shape (frames,)
        Per camera, the frames whose left and right were exchanged.
    """

    names: tuple[str, ...]
    triangulation: Triangulation
    points_2d: dict[str, np.ndarray]
    confidence: dict[str, np.ndarray]
    swapped: dict[str, np.ndarray]

    @property
    def points(self) -> np.ndarray:
        """The 3D markers ``(frames, markers, 3)``, metres, NaN where fewer than two views agree."""
        return self.triangulation.points

    def per_view_median_px(self, *, used_only: bool = True) -> dict[str, float]:
        """Per camera, the median reprojection error (px) of the points its view went into
        (``used_only``, the figure Pose2Sim reports) or of every point it saw."""
        t = self.triangulation
        out = {}
        for n, e in t.reprojection_px.items():
            sel = e[t.used[n]] if used_only else e
            sel = sel[np.isfinite(sel)]
            out[n] = float(np.median(sel)) if sel.size else math.nan
        return out


    def humanoid(self, rounds: int = 8) -> Skeleton:
        """The built-in humanoid sized to these markers: its height and segment scales
        (:mod:`humocap.sizing`, left and right alike) chosen so that the distances of its
        rest pose between the points of :data:`SIZE_PAIRS` match the markers' median
        distances through the take (least squares on the logarithms, Gauss–Newton).  A
        detector's landmarks are not joint centres (its hips sit wider than the hip joints),
        so this is the humanoid whose points best match *those* points."""
        from .sizing import SIZE_JOINTS, with_segment_scales

        at = {n: k for k, n in enumerate(self.names)}
        pairs = [(a, b) for a, b in SIZE_PAIRS if a in at and b in at]
        want = []
        for a, b in pairs:
            with np.errstate(invalid="ignore"):
                d = np.linalg.norm(self.points[:, at[a]] - self.points[:, at[b]], axis=-1)
            want.append(np.nanmedian(d) if np.any(np.isfinite(d)) else np.nan)
        want = np.log(np.array(want))
        ok = np.isfinite(want)
        if ok.sum() < 3:
            raise HumocapError("markers: fewer than 3 point distances are known; cannot size a humanoid")
        joints = [j for j in SIZE_JOINTS if not j.startswith("r_")]

        def skeleton(x: np.ndarray) -> Skeleton:
            sk = Skeleton.humanoid(1.75 * float(np.exp(x[0])))
            return with_segment_scales(sk, {j: float(np.exp(v)) for j, v in zip(joints, x[1:])}, symmetric=True)

        def logs(x: np.ndarray) -> np.ndarray:
            sk = skeleton(x)
            pts = sk.point_positions(forward_kinematics(sk, np.zeros(3), np.tile([1.0, 0, 0, 0], (len(sk), 1)))[1])
            names = sk.point_names
            return np.log([np.linalg.norm(pts[names.index(a)] - pts[names.index(b)]) for a, b in pairs])

        x = np.zeros(1 + len(joints))
        for _ in range(rounds):
            r = (logs(x) - want)[ok]
            J = np.stack([((logs(x + h) - want)[ok] - r) / 1e-6 for h in np.eye(len(x)) * 1e-6], axis=1)
            lam = 1e-4                                   # a little ridge: unseen segments stay at 1
            step = np.linalg.solve(J.T @ J + lam * np.eye(len(x)), -(J.T @ r) - lam * x)
            x = x + np.clip(step, -0.3, 0.3)
            if np.abs(step).max() < 1e-6:
                break
        return skeleton(x)


#: Point pairs whose distances :meth:`Markers.humanoid` matches (widths, bones, feet, hands, head).
SIZE_PAIRS = (("l_hip", "r_hip"), ("l_shoulder", "r_shoulder"), ("l_hip", "l_shoulder"), ("r_hip", "r_shoulder"),
              ("l_hip", "l_knee"), ("r_hip", "r_knee"), ("l_knee", "l_ankle"), ("r_knee", "r_ankle"),
              ("l_shoulder", "l_elbow"), ("r_shoulder", "r_elbow"), ("l_elbow", "l_wrist"), ("r_elbow", "r_wrist"),
              ("l_ankle", "l_digit2_pt"), ("r_ankle", "r_digit2_pt"), ("l_ankle", "l_calcaneus_posterior_pt"),
              ("r_ankle", "r_calcaneus_posterior_pt"), ("l_wrist", "l_metacarpal_phalanx_2_pt"),
              ("r_wrist", "r_metacarpal_phalanx_2_pt"), ("l_tragion_pt", "r_tragion_pt"),
              ("l_shoulder", "l_tragion_pt"), ("r_shoulder", "r_tragion_pt"))


def lr_pairs(names: Iterable[str]) -> list[tuple[int, int]]:
    """The (left, right) index pairs of ``names`` by H-Anim's ``l_`` / ``r_`` prefixes."""
    names = list(names)
    return [(i, names.index("r_" + n[2:])) for i, n in enumerate(names)
            if n.startswith("l_") and "r_" + n[2:] in names]


def triangulate_landmarks(cameras: Mapping[str, Camera], landmarks: Mapping[str, npt.ArrayLike],
                          landmark_names: Iterable[str], mapping: Mapping[str, str], *,
                          swaps: bool = True, threshold_px: float = THRESHOLD_PX) -> Markers:
    """The humanoid's points from a detector's landmarks in every view.

    Parameters
    ----------
    cameras : dict of str to Camera
    landmarks : dict of str to array_like, shape (frames, L, 3)
        Per camera, each frame's landmarks ``(u, v, visibility)`` in ``landmark_names``
        order (NaN rows where the detector found no one), e.g. :meth:`humocap.rig.Rig.track`.
    landmark_names : iterable of str
        The L landmark names (BlazePose's :data:`humocap.detect.LANDMARK_NAMES`).
    mapping : dict of str to str
        Landmark name → humanoid point name
        (:data:`humocap.fit.landmarks.MEDIAPIPE_TO_HANIM`); landmarks not in it are dropped.
    swaps : bool
        Undo the views' left/right swaps per frame first (:func:`fix_swaps`).  Where two of
        four views are swapped in the same frames the vote is even, and the other two may be
        the ones exchanged: the 3D body is then mirrored in those frames (no prior across
        frames decides it yet).
    threshold_px : float
        :func:`triangulate`'s threshold.

    The visibility is the confidence of :func:`triangulate`.
    """
    lm_names = list(landmark_names)
    missing = [k for k in mapping if k not in lm_names]
    if missing:
        raise HumocapError(f"mapping: landmark {missing[0]!r} is not among the landmark names")
    idx = [lm_names.index(k) for k in mapping]
    names = tuple(mapping.values())
    if not isinstance(landmarks, Mapping) or not landmarks:
        raise HumocapError("landmarks: expected a non-empty dict of camera name to (frames, L, 3) arrays")
    pts, conf = {}, {}
    for n, a in landmarks.items():
        arr = np.asarray(a, dtype=np.float64)
        if arr.ndim != 3 or arr.shape[1:] != (len(lm_names), 3):
            raise HumocapError(f"landmarks[{n!r}]: expected shape (frames, {len(lm_names)}, 3) "
                               f"(u, v, visibility), got {arr.shape}")
        pts[n], conf[n] = arr[:, idx, :2], np.nan_to_num(arr[:, idx, 2], nan=0.0)
    frames = next(iter(pts.values())).shape[0]
    swapped = {n: np.zeros(frames, bool) for n in pts}
    pairs = lr_pairs(names)
    if swaps and pairs:
        order = np.arange(len(names))
        for a, b in pairs:
            order[a], order[b] = b, a
        pts, swapped = fix_swaps(cameras, pts, pairs, conf, threshold_px=threshold_px)
        conf = {n: np.where(swapped[n][:, None], c[:, order], c) for n, c in conf.items()}
    t = triangulate(cameras, pts, conf, threshold_px=threshold_px)
    return Markers(names, t, pts, conf, swapped)
