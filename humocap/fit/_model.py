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
``6 + 3 (j - 1) + k`` is angle ``k`` of joint ``j`` (columns 3–5, ``w``, are the root's
three "angles" about the world axes).

The solver's kernel works in the **camera frame**: :meth:`Model.frames` composes 4×4
transforms from the camera's world-to-camera transform down the tree (one product per
tree level), so the points come out in camera coordinates.  Derivatives: a point X
moved by joint j's angle k turns about the axis ``a = A_jk`` (:meth:`Model.axes`)
through the joint's centre ``P_j``; with ``g`` a row of the pinhole's ``du/dX``
(``u = f x/z + cx``: ``g_u = f/z (1, 0, -x/z)``) and ``m = X × g``, the pixel moves by
``g · (a × (X - P_j)) = m · a + g · (P_j × a)``, and by ``g · R_c`` for the translation.
So the whole Jacobian is one product ``[g | m] (2 n, 6) @ Q (6, N)`` masked to the
joints that move each point (:meth:`Model.pixel_jacobian`).  Several cameras
(:class:`ViewRows`, :meth:`Model.views_jacobian`): the kinematics in the world frame
once, each row's point then seen by its own camera; the same product with
``g = (du/dXc) R_v`` and world-frame ``Q``.  Focal lengths fx and fy may differ.
:meth:`Model.fk` and
:meth:`Model.points` give the same in the world frame for the rest of the package.
Everything trusts its input (checked by the public functions).
"""

from __future__ import annotations

import numpy as np

from .. import _quat
from ..skeleton import Skeleton

__all__ = ["Model", "ViewRows", "model_for", "N_ROOT", "project", "camera_base", "quat_matrix", "rotations_from_euler"]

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
        self.point_lookup = {n: i for i, n in enumerate(self.point_names)}
        self.anatomical: np.ndarray | None = None            # humocap.fit._setup's cache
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
        self.slot_perp = _EYE - self.slot_outer                      # R(a, θ) = aaᵀ + cos θ (I - aaᵀ) + sin θ [a]×
        self.point_h = np.concatenate([self.point_offsets, np.ones((self.n_points, 1))], axis=1)
        self._masks: dict[bytes, np.ndarray] = {}
        self.root_order = skeleton.euler_orders[0]
        self.level_parents = [(js, self.parents[js]) for js in self.levels]
        self.parent0 = np.maximum(self.parents, 0)

    # ------------------------------------------------------------------ kinematics
    def frames(self, t: np.ndarray, q: np.ndarray, e: np.ndarray, base: np.ndarray | None = None):
        """Joint transforms ``T`` (B, J, 4, 4) in the frame that ``base`` (4, 4) maps the
        world to (default: the world), and the slot rotations ``R`` (B, J, 3, 3, 3) and
        first two slots' product ``M2`` (B, J, 3, 3) that :meth:`axes` needs."""
        B, J = e.shape[0], self.n_joints
        c, s = np.cos(e)[..., None, None], np.sin(e)[..., None, None]   # (B, J, 3, 1, 1)
        R = self.slot_outer + c * self.slot_perp + s * self.slot_skew   # Rodrigues, per slot
        M2 = R[:, :, 0] @ R[:, :, 1]
        L = np.empty((B, J, 4, 4))
        np.matmul(M2, R[:, :, 2], out=L[:, :, :3, :3])                  # the local rotations
        L[:, :, :3, 3] = self.offsets
        L[:, :, 3] = _BOTTOM
        T = np.empty((B, J, 4, 4))
        root = np.empty((B, 4, 4))
        root[:, :3, :3] = quat_matrix(q)
        root[:, :3, 3] = t
        root[:, 3] = _BOTTOM
        T[:, 0] = root if base is None else base @ root
        for js, ps in self.level_parents:
            T[:, js] = T[:, ps] @ L[:, js]
        return T, R, M2

    def axes(self, T: np.ndarray, R: np.ndarray, M2: np.ndarray, base: np.ndarray | None = None) -> np.ndarray:
        """The rotation axes ``A`` (B, J, 3 slots, 3) of every joint's angles, in the frame of
        ``T`` (see :meth:`frames`, same ``base``); the root's are the world axes (the solver
        turns the body by a world-frame rotation vector), seen in that frame."""
        # each slot's axis in the parent's frame: e_1, R1 e_2, R1 R2 e_3
        V = np.empty(R.shape[:2] + (3, 3))                              # (B, J, 3, 3 slots)
        V[..., 0] = self.slot_axes[:, 0]
        V[..., 1:2] = R[:, :, 0] @ self.slot_axes[:, 1, :, None]
        V[..., 2:3] = M2 @ self.slot_axes[:, 2, :, None]
        A = (T[:, self.parent0, :3, :3] @ V).swapaxes(-1, -2)
        A[:, 0] = _EYE if base is None else base[:3, :3].T
        return A

    def fk(self, t: np.ndarray, q: np.ndarray, e: np.ndarray):
        """World joint centres P (B, J, 3), rotations W (B, J, 3, 3), slot axes A (B, J, 3, 3)."""
        T, R, M2 = self.frames(t, q, e)
        return T[..., :3, 3], T[..., :3, :3], self.axes(T, R, M2)

    def points(self, P: np.ndarray, W: np.ndarray, idx: np.ndarray | None = None) -> np.ndarray:
        """World positions (B, n, 3) of the points ``idx`` (default all)."""
        idx = np.arange(self.n_points) if idx is None else idx
        car = self.carrier[idx]
        return P[:, car] + (W[:, car] @ self.point_offsets[idx, :, None])[..., 0]

    def points_of(self, T: np.ndarray, idx: np.ndarray) -> np.ndarray:
        """Positions (B, n, 3) of the points ``idx`` in the frame of ``T`` (:meth:`frames`)."""
        return (T[:, self.carrier[idx]] @ self.point_h[idx, :, None])[..., :3, 0]

    def moves_mask(self, idx: np.ndarray) -> np.ndarray:
        """(2 n, N) 1.0 where a parameter moves a targeted point's pixel row (cached)."""
        key = idx.tobytes()
        mask = self._masks.get(key)
        if mask is None:
            mv = self.moves[:, idx].T.astype(float)                     # (n, J): joint j moves point p
            mask = np.ones((len(idx), 2, self.n_params))
            mask[:, :, N_ROOT:] = np.repeat(mv[:, 1:], 3, axis=1)[:, None, :]
            mask = mask.reshape(2 * len(idx), self.n_params)
            if len(self._masks) > 64:
                self._masks.clear()
            self._masks[key] = mask
        return mask

    def pixel_jacobian(self, focal: float, Xc: np.ndarray, T: np.ndarray, A: np.ndarray,
                       cam_rotation: np.ndarray, idx: np.ndarray, focal_y: float | None = None) -> np.ndarray:
        """d(u, v)/dparams (B, 2 n, N) of the points ``idx`` at camera-frame positions Xc
        (B, n, 3), from camera-frame transforms ``T`` and axes ``A`` (:meth:`frames` and
        :meth:`axes` with ``base`` the camera's world-to-camera transform); ``focal`` is fx,
        ``focal_y`` fy (default fx).

        With ``g`` a row of the pinhole's derivative ``du/dX`` and ``m = X × g`` (both
        (2, 3) per point), a rotation about axis ``a`` through ``P`` moves the pixel by
        ``g · (a × (X - P)) = m · a + g · (P × a)``, and a translation by ``g · R_c``.  So
        the Jacobian is one product ``[g | m] @ Q`` with ``Q`` (6, N) holding ``R_c`` and,
        per angle, ``(P × a; a)``, masked to the joints that move each point.
        """
        B, n = Xc.shape[:2]
        x, y, z = Xc[..., 0], Xc[..., 1], Xc[..., 2]
        fy = focal if focal_y is None else focal_y
        a = focal / z
        b = a if focal_y is None else fy / z
        ax, ay = a * x / z, b * y / z
        G = np.zeros((B, n, 2, 6))
        G[..., 0, 0] = a
        G[..., 0, 2] = -ax
        G[..., 0, 3] = -y * ax
        G[..., 0, 4] = focal + x * ax
        G[..., 0, 5] = -a * y
        G[..., 1, 1] = b
        G[..., 1, 2] = -ay
        G[..., 1, 3] = -(fy + y * ay)
        G[..., 1, 4] = x * ay
        G[..., 1, 5] = b * x
        J = self.n_joints
        Q = np.empty((B, 6, self.n_params))
        Q[:, :3, :3] = cam_rotation
        Q[:, 3:, :3] = 0.0
        Af = A.reshape(B, 3 * J, 3)
        Q[:, :3, 3:] = _cross(np.repeat(T[:, :, :3, 3], 3, axis=1), Af).swapaxes(-1, -2)
        Q[:, 3:, 3:] = Af.swapaxes(-1, -2)
        return (G.reshape(B, 2 * n, 6) @ Q) * self.moves_mask(idx)

    def views_jacobian(self, rows: ViewRows, Xc: np.ndarray, Xw: np.ndarray, T: np.ndarray,
                       A: np.ndarray) -> np.ndarray:
        """d(u, v)/dparams (B, 2 n, N) of the rows of several cameras (:class:`ViewRows`):
        world-frame transforms ``T`` and axes ``A`` (:meth:`frames`, :meth:`axes` without
        ``base``), each row's point at ``Xw`` (B, n, 3) in the world and ``Xc`` in its
        camera.  The same product as :meth:`pixel_jacobian` in the world frame: the row of
        the pinhole's derivative is ``g = (du/dXc) R_v`` for the row's camera rotation
        ``R_v``, ``m = Xw × g``, and ``Q`` holds the identity for the translation and, per
        angle, ``(P × a; a)`` with world centres and axes (shared by every camera)."""
        B, n = Xc.shape[:2]
        x, y, z = Xc[..., 0], Xc[..., 1], Xc[..., 2]
        a = rows.f[:, 0] / z
        b = rows.f[:, 1] / z
        Gc = np.zeros((B, n, 2, 3))
        Gc[..., 0, 0] = a
        Gc[..., 0, 2] = -a * x / z
        Gc[..., 1, 1] = b
        Gc[..., 1, 2] = -b * y / z
        G = np.empty((B, n, 2, 6))
        G[..., :3] = Gc @ rows.R                                        # (n, 3, 3) per row
        G[..., 3:] = _cross(Xw[:, :, None, :], G[..., :3])
        J = self.n_joints
        Q = np.empty((B, 6, self.n_params))
        Q[:, :3, :3] = _EYE
        Q[:, 3:, :3] = 0.0
        Af = A.reshape(B, 3 * J, 3)
        Q[:, :3, 3:] = _cross(np.repeat(T[:, :, :3, 3], 3, axis=1), Af).swapaxes(-1, -2)
        Q[:, 3:, 3:] = Af.swapaxes(-1, -2)
        return (G.reshape(B, 2 * n, 6) @ Q) * self.moves_mask(rows.idx)


class ViewRows:
    """The targeted points of several cameras as one list of rows (see
    :func:`humocap.fit._lm.residuals`): row ``i`` is point ``idx[i]`` seen by camera
    ``view[i]``, whose world→camera rotation ``R[i]`` (3, 3), translation ``t[i]`` (3,),
    focal lengths ``f[i] = (fx, fy)`` and principal point ``c[i]`` (2,) it carries (ideal
    pinhole cameras: the lens is undone on the targets).  ``unique`` are the distinct
    points and ``inverse`` maps each row to its place in ``unique``: forward kinematics
    gives every point once, each camera then sees it."""

    def __init__(self, view: np.ndarray, idx: np.ndarray, cameras):
        self.view = np.asarray(view, dtype=np.intp)
        self.idx = np.asarray(idx, dtype=np.intp)
        R = np.stack([np.asarray(c.rotation, float) for c in cameras])
        t = np.stack([np.asarray(c.translation, float) for c in cameras])
        f = np.array([[c.focal, c.focal_y] for c in cameras], dtype=float)
        cc = np.array([[c.cx, c.cy] for c in cameras], dtype=float)
        self.R, self.t, self.f, self.c = R[self.view], t[self.view], f[self.view], cc[self.view]
        self.unique, self.inverse = np.unique(self.idx, return_inverse=True)
        self.n_views = len(cameras)

    def __len__(self) -> int:
        return len(self.idx)

    def to_cameras(self, model: Model, T: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """World positions ``Xw`` (B, n, 3) of every row's point from world-frame transforms
        ``T`` (:meth:`Model.frames`), and the same in each row's camera ``Xc`` (B, n, 3)."""
        Xw = model.points_of(T, self.unique)[:, self.inverse]
        Xc = (self.R @ Xw[..., None])[..., 0] + self.t
        return Xw, Xc


_BOTTOM = np.array([0.0, 0.0, 0.0, 1.0])
#: q q^T (flattened, w x y z) → the rotation matrix's 9 entries, for unit quaternions
_QQ_TO_MATRIX = np.zeros((16, 9))
for _i, _entries in enumerate((
        {"ww": 1, "xx": 1, "yy": -1, "zz": -1}, {"xy": 2, "wz": -2}, {"xz": 2, "wy": 2},
        {"xy": 2, "wz": 2}, {"ww": 1, "xx": -1, "yy": 1, "zz": -1}, {"yz": 2, "wx": -2},
        {"xz": 2, "wy": -2}, {"yz": 2, "wx": 2}, {"ww": 1, "xx": -1, "yy": -1, "zz": 1})):
    for _pair, _v in _entries.items():
        _a, _b = "wxyz".index(_pair[0]), "wxyz".index(_pair[1])
        if _a == _b:
            _QQ_TO_MATRIX[4 * _a + _b, _i] = _v
        else:                                   # split over the two symmetric entries
            _QQ_TO_MATRIX[4 * _a + _b, _i] = _v / 2
            _QQ_TO_MATRIX[4 * _b + _a, _i] = _v / 2


def quat_matrix(q: np.ndarray) -> np.ndarray:
    """Rotation matrices (B, 3, 3) of unit quaternions (B, 4): one product, for small B."""
    return ((q[:, :, None] * q[:, None, :]).reshape(len(q), 16) @ _QQ_TO_MATRIX).reshape(len(q), 3, 3)


def project(camera, X: np.ndarray):
    """Pixels (B, n, 2), camera-frame points (B, n, 3) of world points X."""
    Xc = X @ camera.rotation.T + camera.translation
    z = Xc[..., 2:3]
    zs = np.where(z > 1e-6, z, 1e-6)
    uv = camera.focal * Xc[..., :2] / zs + np.array([camera.cx, camera.cy])
    return uv, Xc


def camera_base(camera) -> np.ndarray:
    """The world-to-camera transform (4, 4) of a camera."""
    base = np.eye(4)
    base[:3, :3] = camera.rotation
    base[:3, 3] = camera.translation
    return base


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
