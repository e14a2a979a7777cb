"""The fit's kinematic kernel: points, forward kinematics and the analytic Jacobian, batched.

One job: for a batch of B poses in the fit's parametrisation, the world positions of the
skeleton's points (joints, then H-Anim sites when the skeleton has them), their pixels in
a camera and the derivative of those pixels with respect to every parameter.

Parametrisation (see :mod:`humocap.fit.solve`):

* ``t`` (B, 3): the root's world position, metres;
* ``q`` (B, 4): the root's (whole body's) rotation, a unit quaternion; the solver moves it
  by a world-frame rotation vector ``w``: ``q ← exp(w) q`` (no singularity, any heading);
* ``e`` (B, J, 3): every other joint's Euler angles in its own order (radians), the
  sliders' numbers, so that box limits are per Euler angle.  Row 0 (the root) is unused.

The parameter vector of one pose is ``[t (3), w (3), e[1:] (3 (J - 1))]``; column
``6 + 3 (j - 1) + k`` is angle ``k`` of joint ``j``.  Derivatives: a point X moved by
joint j's angle k turns about the world axis ``A_jk`` through the joint's centre, so
``dX/de_jk = A_jk × (X - P_j)``; ``dX/dw = -[X - t]×``; ``dX/dt = I``; and the pinhole
``u = f x/z + cx`` gives ``du/dX = f/z (r0 - x/z r2)`` with ``r0, r2`` rows of the camera
rotation.  Everything trusts its input (checked by the public functions).
"""

from __future__ import annotations

import numpy as np

from .. import _quat
from ..skeleton import Skeleton

__all__ = ["Model", "model_for", "N_ROOT", "project", "projection_jacobian", "rotations_from_euler"]

#: Columns of the root: translation (3) and rotation vector (3).
N_ROOT = 6

_AXES = {"X": 0, "Y": 1, "Z": 2}
_EYE = np.eye(3)


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a × b over the last axis (broadcast), without np.cross's axis handling."""
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    out = np.empty(np.broadcast_shapes(a.shape, b.shape))
    out[..., 0] = a1 * b2 - a2 * b1
    out[..., 1] = a2 * b0 - a0 * b2
    out[..., 2] = a0 * b1 - a1 * b0
    return out


def _skew(v: np.ndarray) -> np.ndarray:
    x, y, z = np.moveaxis(v, -1, 0)
    o = np.zeros_like(x)
    return np.stack([o, -z, y, z, o, -x, -y, x, o], axis=-1).reshape(v.shape[:-1] + (3, 3))


class Model:
    """Precomputed structure of one skeleton for the fit (see the module documentation)."""

    def __init__(self, skeleton: Skeleton):
        self.skeleton = skeleton
        J = len(skeleton)
        self.n_joints = J
        self.parents = np.asarray(skeleton.parents)
        self.offsets = np.asarray(skeleton.offsets, dtype=float)
        site_names = tuple(getattr(skeleton, "site_names", ()) or ())
        site_joints = np.asarray(getattr(skeleton, "site_joints", np.zeros(0, int)), dtype=np.intp).reshape(-1)
        site_offsets = np.asarray(getattr(skeleton, "site_offsets", np.zeros((0, 3))), dtype=float).reshape(-1, 3)
        self.point_names = tuple(skeleton.joint_names) + site_names
        self.n_points = len(self.point_names)
        self.carrier = np.concatenate([np.arange(J), site_joints]).astype(np.intp)
        self.point_offsets = np.concatenate([np.zeros((J, 3)), site_offsets])
        self.n_params = N_ROOT + 3 * (J - 1)
        # depth levels below the root, for a tree walk vectorised over the joints of a level
        depth = np.zeros(J, dtype=int)
        for j in range(1, J):
            depth[j] = depth[self.parents[j]] + 1
        self.levels = [np.flatnonzero(depth == d) for d in range(1, depth.max() + 1)] if J > 1 else []
        # ancestors-or-self of each joint
        anc = np.zeros((J, J), dtype=bool)
        for j in range(J):
            k = j
            while k >= 0:
                anc[j, k] = True
                k = self.parents[k]
        self.ancestor = anc                                  # anc[j, k]: k is j or above j
        # moves[j, p]: joint j's rotation moves point p (j carries it or is above its carrier)
        self.moves = anc[self.carrier].T.copy()
        axes = np.zeros((J, 3, 3))
        for j, order in enumerate(skeleton.euler_orders):
            for k, a in enumerate(order):
                axes[j, k, _AXES[a]] = 1.0
        self.slot_axes = axes                                # (J, 3 slots, 3)
        self.slot_skew = _skew(axes)                         # (J, 3, 3, 3)
        self.slot_outer = axes[..., :, None] * axes[..., None, :]
        self.root_order = skeleton.euler_orders[0]
        self._pairs: dict[bytes, tuple] = {}
        self.level_parents = [(js, self.parents[js]) for js in self.levels]
        self.parent0 = np.maximum(self.parents, 0)

    # ------------------------------------------------------------------ kinematics
    def fk(self, t: np.ndarray, q: np.ndarray, e: np.ndarray):
        """World joint centres P (B, J, 3), rotations W (B, J, 3, 3), slot axes A (B, J, 3, 3)."""
        B, J = e.shape[0], self.n_joints
        c, s = np.cos(e), np.sin(e)                          # (B, J, 3)
        R = (c[..., None, None] * _EYE + s[..., None, None] * self.slot_skew
             + (1.0 - c)[..., None, None] * self.slot_outer)  # (B, J, 3 slots, 3, 3)
        M1 = R[:, :, 0]
        M2 = M1 @ R[:, :, 1]
        local = M2 @ R[:, :, 2]                              # (B, J, 3, 3)
        # the slot axes in the parent's frame: e_1, R1 e_2, R1 R2 e_3
        V = np.stack([np.broadcast_to(self.slot_axes[:, 0], (B, J, 3)),
                      (M1 @ self.slot_axes[:, 1, :, None])[..., 0],
                      (M2 @ self.slot_axes[:, 2, :, None])[..., 0]], axis=-1)   # (B, J, 3, 3 slots)
        W = np.empty((B, J, 3, 3))
        P = np.empty((B, J, 3))
        W[:, 0] = _quat.matrix(q)
        P[:, 0] = t
        for js, ps in self.level_parents:
            Wp = W[:, ps]
            W[:, js] = Wp @ local[:, js]
            P[:, js] = P[:, ps] + (Wp @ self.offsets[js, :, None])[..., 0]
        A = (W[:, self.parent0] @ V).swapaxes(-1, -2)        # (B, J, 3 slots, 3)
        A[:, 0] = 0.0
        return P, W, A

    def points(self, P: np.ndarray, W: np.ndarray, idx: np.ndarray | None = None) -> np.ndarray:
        """World positions (B, n, 3) of the points ``idx`` (default all)."""
        idx = np.arange(self.n_points) if idx is None else idx
        car = self.carrier[idx]
        return P[:, car] + (W[:, car] @ self.point_offsets[idx, :, None])[..., 0]

    def point_jacobian(self, t, P, A, X, idx):
        """dX/dparams, shape (B, n, 3, N), for the points ``idx`` at positions X (B, n, 3)."""
        B, n = X.shape[:2]
        out = np.zeros((B, n, 3, self.n_params))
        out[:, :, :, 0:3] = np.eye(3)
        out[:, :, :, 3:6] = -_skew(X - t[:, None, :])
        key = idx.tobytes()
        pairs = self._pairs.get(key)
        if pairs is None:                     # (joint, point) pairs where the joint moves the point
            jj, pp = np.nonzero(self.moves[1:, idx])
            cols = 6 + 3 * jj[:, None] + np.arange(3)                   # (k, 3)
            pairs = (jj + 1, pp, cols)
            if len(self._pairs) > 64:
                self._pairs.clear()
            self._pairs[key] = pairs
        jj, pp, cols = pairs
        D = X[:, pp] - P[:, jj]                                          # (B, k, 3)
        cr = _cross(A[:, jj], D[:, :, None, :])                          # (B, k, 3 slots, 3)
        out[:, pp[:, None], :, cols] = cr.transpose(1, 2, 0, 3)
        return out


def project(camera, X: np.ndarray):
    """Pixels (B, n, 2), camera-frame points (B, n, 3) of world points X."""
    Xc = X @ camera.rotation.T + camera.translation
    z = Xc[..., 2:3]
    zs = np.where(z > 1e-6, z, 1e-6)
    uv = camera.focal * Xc[..., :2] / zs + np.array([camera.cx, camera.cy])
    return uv, Xc


def projection_jacobian(camera, Xc: np.ndarray) -> np.ndarray:
    """d(u, v)/dX (B, n, 2, 3) at camera-frame points Xc."""
    z = np.maximum(Xc[..., 2], 1e-6)
    f = camera.focal / z
    xz, yz = Xc[..., 0] / z, Xc[..., 1] / z
    Rc = camera.rotation
    ju = f[..., None] * (Rc[0] - xz[..., None] * Rc[2])
    jv = f[..., None] * (Rc[1] - yz[..., None] * Rc[2])
    return np.stack([ju, jv], axis=-2)


def rotations_from_euler(model: Model, q_root: np.ndarray, e: np.ndarray) -> np.ndarray:
    """Local quaternions (B, J, 4) from the root quaternion and the joints' Euler angles."""
    B, J = e.shape[:2]
    out = np.empty((B, J, 4))
    out[:, 0] = q_root
    orders = model.skeleton.euler_orders
    for order in set(orders[1:]):
        cols = [j for j in range(1, J) if orders[j] == order]
        out[:, cols] = _quat.from_euler(e[:, cols], order)
    return out


_CACHE: dict[int, tuple[Skeleton, Model]] = {}


def model_for(skeleton: Skeleton) -> Model:
    """The (cached) model of ``skeleton``."""
    hit = _CACHE.get(id(skeleton))
    if hit is not None and hit[0] is skeleton:
        return hit[1]
    m = Model(skeleton)
    if len(_CACHE) > 32:
        _CACHE.clear()
    _CACHE[id(skeleton)] = (skeleton, m)
    return m
