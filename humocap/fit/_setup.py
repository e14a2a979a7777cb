"""The fit's boundary: checking what the user gives and turning it into a solver problem.

One job: clean targets, weights, limits and poses (every bad input raises
:class:`~humocap.errors.HumocapError` naming the joint or site), and the conversions
between a :class:`~humocap.motion.Pose` and the solver's state (see
:mod:`humocap.fit._model` for the parametrisation).
"""

from __future__ import annotations

import warnings
from collections.abc import Mapping

import numpy as np

from ..camera import Camera
from ..errors import GimbalLockWarning, HumocapError
from ..motion import Pose
from ..rotations import euler_from_quat
from ..skeleton import Skeleton
from ._legal import equivalent_inside, excess
from ._lm import LOSSES, Problem, State
from ._model import Model, model_for
from .limits import anatomical_limits

__all__ = ["check_skeleton", "check_camera", "check_uv", "check_targets", "check_weights", "check_limits",
           "check_pose", "state_from_pose", "pose_from_state", "build_problem", "Targets"]


#: The root's prior relative to a joint angle's (per metre, per radian): a drag bends the
#: joints near the point rather than sliding (1 cm costs as much as 11° of a joint) or
#: turning the whole body.
ROOT_T_PRIOR = 20.0
ROOT_R_PRIOR = 3.0


class Targets:
    """Checked targets: point indices ``idx`` (n,), pixels ``uv`` (n, 2), ``names``."""

    def __init__(self, idx: np.ndarray, uv: np.ndarray, names: tuple[str, ...]):
        self.idx, self.uv, self.names = idx, uv, names

    def __len__(self) -> int:
        return len(self.idx)


def check_skeleton(skeleton) -> Model:
    if not isinstance(skeleton, Skeleton):
        raise HumocapError(f"skeleton: expected a humocap.Skeleton, got {type(skeleton).__name__}")
    return model_for(skeleton)


def check_camera(camera) -> Camera:
    if not isinstance(camera, Camera):
        raise HumocapError(f"camera: expected a humocap.camera.Camera, got {type(camera).__name__}")
    return camera


def check_uv(name: str, value, camera: Camera, field: str) -> np.ndarray:
    """(2,) finite pixels inside the image."""
    try:
        uv = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise HumocapError(f"{field}: expected (u, v) pixels for {name}, got {value!r}") from None
    if uv.shape != (2,):
        raise HumocapError(f"{field}: expected (u, v) pixels for {name}, got shape {uv.shape}")
    if not np.all(np.isfinite(uv)):
        raise HumocapError(f"{field}: the target of {name} is not finite: ({uv[0]}, {uv[1]})")
    u, v = uv
    if not (-0.5 <= u <= camera.width - 0.5 and -0.5 <= v <= camera.height - 0.5):
        raise HumocapError(
            f"{field}: the target of {name}, ({u:.1f}, {v:.1f}), is outside the {camera.width}×{camera.height} "
            f"image (u in -0.5..{camera.width - 0.5}, v in -0.5..{camera.height - 0.5})")
    return uv


def _inside(camera: Camera, uv: np.ndarray) -> bool:
    """Whether every row of ``uv`` (n, 2) is finite and inside the image (as :func:`check_uv`)."""
    with np.errstate(invalid="ignore"):
        return bool(np.all((uv[:, 0] >= -0.5) & (uv[:, 0] <= camera.width - 0.5)
                           & (uv[:, 1] >= -0.5) & (uv[:, 1] <= camera.height - 0.5)))


def check_targets(model: Model, camera: Camera, targets, name: str = "targets") -> Targets:
    """Targets as a mapping point name → (u, v), or an array (P, 2) (or (J, 2), joints
    only) with NaN rows for points without a target.  Checked in one vectorised pass; a
    bad target is then named by the per-target checks."""
    names = model.point_names
    if isinstance(targets, Mapping):
        lookup = model.point_lookup
        try:
            idx = [lookup[key] for key in targets]
            uvs = np.array(list(targets.values()), dtype=float)
            fast = uvs.shape == (len(idx), 2) and len(idx) > 0 and _inside(camera, uvs)
        except (KeyError, TypeError, ValueError):
            fast = False
        if not fast:
            idx, rows = [], []
            for key, value in targets.items():
                if key not in names:
                    raise HumocapError(f"{name}: unknown joint or site {key!r}; the points are "
                                       f"{', '.join(names)}")
                rows.append(check_uv(repr(key), value, camera, f"{name}[{key!r}]"))
                idx.append(names.index(key))
            uvs = np.asarray(rows, dtype=float).reshape(-1, 2)
    else:
        try:
            arr = np.asarray(targets, dtype=float)
        except (TypeError, ValueError):
            raise HumocapError(f"{name}: expected a mapping of point names to (u, v) or an array "
                               f"({len(names)}, 2), got {type(targets).__name__}") from None
        if arr.ndim != 2 or arr.shape[1] != 2 or arr.shape[0] not in (len(names), model.n_joints):
            raise HumocapError(f"{name}: expected shape ({len(names)}, 2) (joints then sites) or "
                               f"({model.n_joints}, 2) (joints), with NaN rows for no target; got {arr.shape}")
        given = ~np.all(np.isnan(arr), axis=1)
        idx = np.flatnonzero(given).tolist()
        uvs = arr[given]
        if not _inside(camera, uvs):
            for p in idx:
                check_uv(names[p], arr[p], camera, f"{name}[{p}]")
    if not idx:
        raise HumocapError(f"{name}: no targets given (every point is missing)")
    order = np.argsort(idx)
    idx_a = np.asarray(idx, dtype=np.intp)[order]
    if len(np.unique(idx_a)) != len(idx_a):
        raise HumocapError(f"{name}: a point is given twice")
    return Targets(idx_a, uvs[order], tuple(names[i] for i in idx_a))


def check_weights(model: Model, tg: Targets, weights) -> np.ndarray:
    if weights is None:
        return np.ones(len(tg))
    names = model.point_names
    if isinstance(weights, Mapping):
        w = np.ones(len(tg))
        for key, value in weights.items():
            if key not in names:
                raise HumocapError(f"weights: unknown joint or site {key!r}")
            if key in tg.names:
                w[tg.names.index(key)] = _weight(key, value)
        return w
    arr = np.asarray(weights, dtype=float)
    if arr.shape not in ((len(names),), (model.n_joints,)):
        raise HumocapError(f"weights: expected shape ({len(names)},), got {arr.shape}")
    return np.array([_weight(names[p], arr[p]) if p < len(arr) else 1.0 for p in tg.idx])


def _weight(name: str, value) -> float:
    try:
        w = float(value)
    except (TypeError, ValueError):
        raise HumocapError(f"weights[{name!r}]: expected a number >= 0, got {value!r}") from None
    if not np.isfinite(w) or w < 0:
        raise HumocapError(f"weights[{name!r}]: expected a finite number >= 0, got {value!r}")
    return w


def check_limits(model: Model, limits) -> np.ndarray:
    """(J, 3, 2) radians: ``"anatomical"`` (:func:`~humocap.fit.limits.anatomical_limits`),
    ``"skeleton"`` (the skeleton's own), ``None`` (none) or an array."""
    sk = model.skeleton
    if isinstance(limits, str):
        if limits == "anatomical":
            if model.anatomical is None:                # the same table every call: kept
                lim = anatomical_limits(sk)
                lim.setflags(write=False)
                model.anatomical = lim
            return model.anatomical
        if limits == "skeleton":
            return np.array(sk.limits, dtype=float)
        raise HumocapError(f"limits: expected 'anatomical', 'skeleton', None or an array, got {limits!r}")
    if limits is None:
        return np.tile([-np.inf, np.inf], (len(sk), 3, 1))
    arr = np.asarray(limits, dtype=float)
    if arr.shape != (len(sk), 3, 2) or np.any(np.isnan(arr)) or np.any(arr[..., 0] > arr[..., 1]):
        raise HumocapError(f"limits: expected shape ({len(sk)}, 3, 2) radians with low <= high, got {arr.shape}")
    return arr


def check_pose(model: Model, pose, name: str = "init") -> Pose:
    if not isinstance(pose, Pose):
        raise HumocapError(f"{name}: expected a humocap.Pose, got {type(pose).__name__}")
    if pose.rotations.shape[0] != model.n_joints:
        raise HumocapError(f"{name}: has {pose.rotations.shape[0]} joints, the skeleton has {model.n_joints}")
    return pose


def state_from_pose(model: Model, pose: Pose, limits: np.ndarray | None = None) -> State:
    """The solver's state of ``pose``; with ``limits``, an XYZ joint whose Euler triple lies
    beyond them takes the same rotation's triple with the least excess
    (:func:`humocap.fit._legal.equivalent_inside`: nothing moves)."""
    with warnings.catch_warnings():       # a start at gimbal lock: any triple of its rotation will do
        warnings.simplefilter("ignore", GimbalLockWarning)
        e = np.array(pose.euler_angles(model.skeleton), dtype=float)
    if limits is not None:
        xyz = np.array([o == "XYZ" for o in model.skeleton.euler_orders])
        xyz[0] = False
        over = xyz & (excess(e, limits[..., 0], limits[..., 1]) > 1e-12)
        if over.any():
            e[over] = equivalent_inside(e[over], limits[over, :, 0], limits[over, :, 1])[0]
    q_root = np.array(pose.rotations[0], dtype=float)
    return State(np.array(pose.root_position, dtype=float)[None], q_root[None], e[None])


def pose_from_state(model: Model, st: State, b: int = 0, root_euler_near: np.ndarray | None = None) -> Pose:
    """Pose ``b`` of a state, with Euler angles (the root's continued from ``root_euler_near``)."""
    e = np.array(st.e[b])
    q0 = st.q[b] / np.linalg.norm(st.q[b])
    e[0] = _root_euler(q0, model.root_order, root_euler_near)
    return Pose.from_euler(model.skeleton, st.t[b].copy(), e)


def _root_euler(q: np.ndarray, order: str, near: np.ndarray | None) -> np.ndarray:
    """Euler angles of ``q`` in ``order``: of its two triples (each wrapped by 2π), the one
    nearest ``near`` (sliders continue where they were)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", GimbalLockWarning)   # either split is the same rotation
        a = euler_from_quat(q, order)
    if near is None:
        return a
    near = np.asarray(near, float)
    b = np.array([a[0] + np.pi, np.pi - a[1], a[2] + np.pi])
    best = None
    for cand in (a, b):
        c = near + (cand - near + np.pi) % (2 * np.pi) - np.pi
        if best is None or np.sum((c - near) ** 2) < np.sum((best - near) ** 2):
            best = c
    return best


def build_problem(model: Model, camera: Camera, tg: Targets, weights: np.ndarray, limits: np.ndarray,
                  ref: State, start: State, *, prior: float, loss: str, scale_px: float,
                  admit_start: bool = False) -> Problem:
    """A problem for a batch of starts ``start`` with the prior towards ``ref`` (broadcast).
    The box is the limits: a start beyond them is brought inside by the solver's first
    step (:func:`humocap.fit._lm.solve` clips it), the prior still towards ``ref``.
    ``admit_start``: the box of each start widens to admit its own angles instead (the
    short refits that rank a raw depth flip, whose excess over the limits is scored)."""
    if loss not in LOSSES:
        raise HumocapError(f"loss: expected one of {', '.join(LOSSES)}, got {loss!r}")
    B = len(start.e)
    lo = np.broadcast_to(limits[..., 0], start.e.shape).copy()
    hi = np.broadcast_to(limits[..., 1], start.e.shape).copy()
    if admit_start:
        lo, hi = np.minimum(lo, start.e), np.maximum(hi, start.e)
    rt = np.broadcast_to(ref.t, (B, 3)).copy()
    rq = np.broadcast_to(ref.q, (B, 4)).copy()
    re = np.broadcast_to(ref.e, start.e.shape).copy()
    return Problem(model, camera, tg.idx, tg.uv, weights, lo, hi, rt, rq, re,
                   prior_t=prior * ROOT_T_PRIOR, prior_r=prior * ROOT_R_PRIOR, prior_e=prior, loss=loss,
                   scale=scale_px)
