"""The fit's solver kernel: a batched, bounded Levenberg–Marquardt in plain numpy.

One job: minimise, for B poses at once (several starts or alternatives),

    C = Σ_p w_p ρ(|uv_p - target_p|) + ½ λ_t² |t - t₀|² + ½ λ_r² |log(q q₀⁻¹)|²
        + ½ Σ_jk λ_e² (e_jk - e₀_jk)²

over the root position ``t``, the root rotation ``q`` and the joints' Euler angles ``e``
(the parametrisation of :mod:`humocap.fit._model`), with ``lo <= e <= hi``.  ρ is the
squared loss ``s²/2``, Huber (``s²/2`` up to ``scale``, then linear) or Cauchy
(``scale²/2 · log(1 + s²/scale²)``), solved by iteratively reweighted Gauss–Newton steps
damped by Marquardt's ``μ · diag(H)``.  Box limits: an angle at its bound whose step would
leave the box is held there for that step (an active set), the rest of the step is
re-solved, and the result is clipped into the box.  A trial step costs one evaluation
without derivatives (:func:`residuals`); the normal equations (:func:`normal_equations`)
are formed only where the step is taken.  With ``Problem.views`` the targets are the rows
of several cameras (:class:`humocap.fit._model.ViewRows`) sharing the one state; targets
and weights may also differ per pose of the batch ((B, n, 2), (B, n)).  Everything trusts
its input.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import _quat
from ._model import N_ROOT, Model, ViewRows, camera_base

__all__ = ["Problem", "State", "Evaluation", "evaluate", "residuals", "normal_equations", "solve", "LOSSES"]

LOSSES = ("squared", "huber", "cauchy")

#: Damping of a parameter is at least this fraction of the mean curvature (directions
#: the targets hardly see do not get huge steps).
DAMPING_FLOOR = 1e-3
#: Largest step of one iteration: metres of root translation, radians of any angle.
MAX_STEP_M = 0.5
MAX_STEP_RAD = 0.3


@dataclass
class Problem:
    """What one batch is fitted to (shared by its B poses, except the prior's reference)."""

    model: Model
    camera: object             # None with ``views``
    idx: np.ndarray            # (n,) targeted points (with ``views``: each row's point)
    targets: np.ndarray        # (n, 2) pixels, or (B, n, 2): one set per pose of the batch
    weights: np.ndarray        # (n,) or (B, n)
    lo: np.ndarray             # (B, J, 3) radians (row 0 unused)
    hi: np.ndarray
    t_ref: np.ndarray          # (B, 3)
    q_ref: np.ndarray          # (B, 4)
    e_ref: np.ndarray          # (B, J, 3)
    prior_t: float = 1.0       # px per metre
    prior_r: float = 1.0       # px per radian
    prior_e: float = 1.0       # px per radian
    loss: str = "huber"
    scale: float = 10.0        # px
    free: np.ndarray | None = None   # (N,) bool: parameters the solver may move
    views: ViewRows | None = None    # several cameras (ideal pinholes): the rows of idx/targets


@dataclass
class State:
    t: np.ndarray              # (B, 3)
    q: np.ndarray              # (B, 4)
    e: np.ndarray              # (B, J, 3)
    reason: str = ""           # why a flipped state is not exact (humocap.fit.depth)

    def take(self, mask: np.ndarray, other: State) -> State:
        m = mask[:, None]
        return State(np.where(m, other.t, self.t), np.where(m, other.q, self.q),
                     np.where(m[:, :, None], other.e, self.e))


def _robust(loss: str, s: np.ndarray, c: float):
    """(ρ(s), IRLS weight ρ'(s)/s)."""
    if loss == "squared":
        return 0.5 * s * s, np.ones_like(s)
    if loss == "huber":
        inside = s <= c
        return np.where(inside, 0.5 * s * s, c * (s - 0.5 * c)), np.where(inside, 1.0, c / np.maximum(s, 1e-300))
    u = (s / c) ** 2
    return 0.5 * c * c * np.log1p(u), 1.0 / (1.0 + u)


_RIGHT_IDX = np.array([[0, 1, 2, 3], [1, 0, 3, 2], [2, 3, 0, 1], [3, 2, 1, 0]])
_RIGHT_SIGN = np.array([[1.0, -1, -1, -1], [1, 1, 1, -1], [1, -1, 1, 1], [1, 1, -1, 1]])


def _right_product(p: np.ndarray) -> np.ndarray:
    """Matrices (B, 4, 4) with ``M @ q = q * p`` (Hamilton product) for quaternions p (B, 4)."""
    return p[:, _RIGHT_IDX] * _RIGHT_SIGN


def _turn(q: np.ndarray, w: np.ndarray) -> np.ndarray:
    """``exp(w) * q`` (B, 4), renormalised: ``q`` turned by the world-frame rotation vectors w."""
    a = np.sqrt(np.sum(w * w, axis=-1))
    dq = np.empty((len(q), 4))
    dq[:, 0] = np.cos(a / 2)
    dq[:, 1:] = w * (0.5 * np.sinc(a / (2 * np.pi)))[:, None]    # sin(a/2)/a, exact at a = 0
    out = (_right_product(q) @ dq[..., None])[..., 0]
    return out / np.sqrt(np.sum(out * out, axis=-1, keepdims=True))


def _root_delta(q: np.ndarray, to_ref: np.ndarray) -> np.ndarray:
    """Rotation vectors (B, 3) of ``q * q_ref⁻¹``, with ``to_ref = _right_product(q_ref⁻¹)``."""
    r = (to_ref @ q[..., None])[..., 0]
    r = np.where(r[:, :1] < 0, -r, r)                 # w >= 0: the angle in [0, π]
    s = np.sqrt(np.sum(r[:, 1:] * r[:, 1:], axis=-1))
    w = r[:, 0]
    factor = np.where(s > 1e-8, 2.0 * np.arctan2(s, w) / np.maximum(s, 1e-300), 2.0 / np.maximum(w, 1e-300))
    return r[:, 1:] * factor[:, None]


class _Prepared:
    """What a problem's evaluations share (built once per problem and reference)."""

    def __init__(self, pb: Problem):
        m = pb.model
        N = m.n_params
        self.q_ref = pb.q_ref
        self.to_ref = _right_product(_quat.conjugate(pb.q_ref))
        if pb.views is None:
            cam = pb.camera
            self.base = camera_base(cam)
            self.centre = np.array([cam.cx, cam.cy])
            fy = getattr(cam, "focal_y", cam.focal)
            self.f = cam.focal if fy == cam.focal else np.array([cam.focal, fy])
            self.focal_y = None if fy == cam.focal else fy
        else:                          # several cameras: the kinematics in the world frame
            self.base = None
            self.centre = pb.views.c
            self.f = pb.views.f
        diag = np.empty(N)
        diag[0:3] = pb.prior_t ** 2
        diag[3:6] = pb.prior_r ** 2
        diag[6:] = pb.prior_e ** 2
        self.diag = diag
        self.mask = m.moves_mask(pb.idx)


def _prepared(pb: Problem) -> _Prepared:
    prep = pb.__dict__.get("_prep")
    if prep is None or prep.q_ref is not pb.q_ref:
        prep = _Prepared(pb)
        pb.__dict__["_prep"] = prep
    return prep


class Evaluation:
    """One evaluation of a batch: cost (B,), pixels (B, n, 2) and what the normal
    equations reuse (:func:`normal_equations`)."""

    __slots__ = ("cost", "uv", "r", "omega", "Xc", "Xw", "frames", "dt", "dr", "de")


def residuals(pb: Problem, st: State) -> Evaluation:
    """Cost and pixels of every pose of ``st`` (no derivatives)."""
    m = pb.model
    prep = _prepared(pb)
    T, R, M2 = m.frames(st.t, st.q, st.e, prep.base)              # camera-frame transforms
    if pb.views is None:
        Xw, Xc = None, m.points_of(T, pb.idx)
    else:                                                        # world frame, then each row's camera
        Xw, Xc = pb.views.to_cameras(m, T)
    z = Xc[..., 2:3]
    uv = prep.f * Xc[..., :2] / np.where(z > 1e-6, z, 1e-6) + prep.centre
    r = uv - pb.targets
    s = np.sqrt(np.sum(r * r, axis=-1))
    rho, omega = _robust(pb.loss, s, pb.scale)
    dt = st.t - pb.t_ref
    dr = _root_delta(st.q, prep.to_ref)
    de = (st.e - pb.e_ref)[:, 1:].reshape(len(st.e), -1)
    cost = (np.sum(pb.weights * rho, axis=-1) + 0.5 * pb.prior_t ** 2 * np.sum(dt * dt, -1)
            + 0.5 * pb.prior_r ** 2 * np.sum(dr * dr, -1) + 0.5 * pb.prior_e ** 2 * np.sum(de * de, -1))
    behind = np.any(z[..., 0] <= 1e-6, axis=-1)
    ev = Evaluation()
    ev.cost = np.where(behind, np.inf, cost)
    ev.uv, ev.r, ev.omega, ev.Xc, ev.frames, ev.dt, ev.dr, ev.de = uv, r, omega, Xc, (T, R, M2), dt, dr, de
    ev.Xw = Xw
    return ev


def normal_equations(pb: Problem, ev: Evaluation):
    """H (B, N, N), g (B, N) of the reweighted problem (prior included) at ``ev``."""
    m = pb.model
    prep = _prepared(pb)
    B = len(ev.cost)
    T, R, M2 = ev.frames
    A = m.axes(T, R, M2, prep.base)
    if pb.views is None:
        Ju = m.pixel_jacobian(pb.camera.focal, ev.Xc, T, A, pb.camera.rotation, pb.idx,
                              prep.focal_y)                             # (B, 2n, N)
    else:
        Ju = m.views_jacobian(pb.views, ev.Xc, ev.Xw, T, A)
    sw = np.sqrt(pb.weights * ev.omega)                                 # (B, n)
    sw2 = np.repeat(sw, 2, axis=1)                                      # (B, 2n)
    Jw = Ju * sw2[..., None]
    rw = ev.r.reshape(B, -1) * sw2
    JwT = Jw.swapaxes(-1, -2)
    H = JwT @ Jw
    g = (JwT @ rw[..., None])[..., 0]
    N = m.n_params
    H.reshape(B, N * N)[:, ::N + 1] += prep.diag
    g[:, 0:3] += pb.prior_t ** 2 * ev.dt
    g[:, 3:6] += pb.prior_r ** 2 * ev.dr
    g[:, 6:] += pb.prior_e ** 2 * ev.de
    return H, g


def evaluate(pb: Problem, st: State, jacobian: bool = True):
    """Cost (B,), pixels (B, n, 2), and with ``jacobian`` the normal equations H (B, N, N),
    g (B, N) of the reweighted problem (prior included)."""
    ev = residuals(pb, st)
    if not jacobian:
        return ev.cost, ev.uv, None, None
    H, g = normal_equations(pb, ev)
    return ev.cost, ev.uv, H, g


def _step(H, g, mu, hold):
    """Damped step -(H + μ diag H)⁻¹ g with the parameters in ``hold`` (B, N) kept still."""
    B, N = g.shape
    d = H.reshape(B, N * N)[:, ::N + 1]
    d = np.maximum(d, DAMPING_FLOOR * d.mean(axis=-1, keepdims=True))
    A = H.copy()
    A.reshape(B, N * N)[:, ::N + 1] += mu[:, None] * d
    if hold is not None and hold.any():
        keep = ~hold
        A *= keep[:, :, None] & keep[:, None, :]
        A.reshape(B, N * N)[:, ::N + 1] += hold
        g = g * keep
    step = -np.linalg.solve(A, g[..., None])[..., 0]
    a = np.abs(step)
    big = np.maximum(a[:, :3].max(-1) / MAX_STEP_M, a[:, 3:].max(-1) / MAX_STEP_RAD)
    return step / np.maximum(big, 1.0)[:, None]


def solve(pb: Problem, st: State, max_iter: int = 50, tol: float = 1e-10, mu0: float = 1):
    """Minimise from ``st`` (its angles first clipped into the box): (state, cost (B,),
    iterations (B,), converged (B,))."""
    m = pb.model
    B = len(st.e)
    e_in = st.e.copy()
    e_in[:, 1:] = np.clip(st.e[:, 1:], pb.lo[:, 1:], pb.hi[:, 1:])
    if not np.array_equal(e_in, st.e):
        st = State(st.t, st.q, e_in)
    cost, _, H, g = evaluate(pb, st)
    mu = np.full(B, mu0)
    done = np.zeros(B, bool)
    iters = np.zeros(B, int)
    lo = pb.lo[:, 1:].reshape(B, -1)
    hi = pb.hi[:, 1:].reshape(B, -1)
    fixed = np.zeros((B, m.n_params), bool)
    if pb.free is not None:
        fixed[:] = ~pb.free
    for _ in range(max_iter):
        if done.all():
            break
        step = _step(H, g, mu, fixed)
        x = st.e[:, 1:].reshape(B, -1)
        se = step[:, N_ROOT:]
        out = ((x <= lo + 1e-12) & (se < 0)) | ((x >= hi - 1e-12) & (se > 0))
        if out.any():
            hold = fixed.copy()
            hold[:, N_ROOT:] |= out
            step = _step(H, g, mu, hold)
            se = step[:, N_ROOT:]
        e_new = st.e.copy()
        e_new[:, 1:] = np.clip(x + se, lo, hi).reshape(B, -1, 3)
        q_new = _turn(st.q, step[:, 3:6])
        trial = State(st.t + step[:, 0:3], q_new, e_new)
        ev = residuals(pb, trial)
        c_new = ev.cost
        better = (c_new < cost) & ~done
        gain = cost - c_new
        small_step = np.max(np.abs(step), axis=-1) < 1e-9
        iters += ~done
        if better.all():                       # the usual case: no rejected pose to keep
            st = trial
            H, g = normal_equations(pb, ev)
        elif better.any():                     # derivatives only where a step is taken
            st = st.take(better, trial)
            H_new, g_new = normal_equations(pb, ev)
            H = np.where(better[:, None, None], H_new, H)
            g = np.where(better[:, None], g_new, g)
        finished = (better & (gain <= tol * np.maximum(cost, 1e-12) + 1e-14)) | small_step | (mu > 1e12)
        cost = np.where(better, c_new, cost)
        mu = np.where(better, mu / 3.0, mu * 4.0)
        done |= finished
    return st, cost, iters, done
