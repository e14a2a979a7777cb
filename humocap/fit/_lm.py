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
re-solved, and the result is clipped into the box.  Everything trusts its input.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import _quat
from ._model import N_ROOT, Model, project, projection_jacobian

__all__ = ["Problem", "State", "evaluate", "solve", "LOSSES"]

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
    camera: object
    idx: np.ndarray            # (n,) targeted points
    targets: np.ndarray        # (n, 2) pixels
    weights: np.ndarray        # (n,)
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


def _root_delta(q: np.ndarray, q_ref: np.ndarray) -> np.ndarray:
    return _quat.rotvec(_quat.multiply(q, _quat.conjugate(q_ref)))


def evaluate(pb: Problem, st: State, jacobian: bool = True):
    """Cost (B,), pixels (B, n, 2), and with ``jacobian`` the normal equations H (B, N, N),
    g (B, N) of the reweighted problem (prior included)."""
    m = pb.model
    P, W, A = m.fk(st.t, st.q, st.e)
    X = m.points(P, W, pb.idx)
    uv, Xc = project(pb.camera, X)
    r = uv - pb.targets
    s = np.sqrt(np.sum(r * r, axis=-1))
    rho, omega = _robust(pb.loss, s, pb.scale)
    dt = st.t - pb.t_ref
    dr = _root_delta(st.q, pb.q_ref)
    de = (st.e - pb.e_ref)[:, 1:].reshape(len(st.e), -1)
    cost = (np.sum(pb.weights * rho, axis=-1) + 0.5 * pb.prior_t ** 2 * np.sum(dt * dt, -1)
            + 0.5 * pb.prior_r ** 2 * np.sum(dr * dr, -1) + 0.5 * pb.prior_e ** 2 * np.sum(de * de, -1))
    behind = np.any(Xc[..., 2] <= 1e-6, axis=-1)
    cost = np.where(behind, np.inf, cost)
    if not jacobian:
        return cost, uv, None, None
    Jx = m.point_jacobian(st.t, P, A, X, pb.idx)
    Ju = projection_jacobian(pb.camera, Xc) @ Jx                                  # (B, n, 2, N)
    w = (pb.weights * omega)[..., None, None]
    Jw = (Ju * np.sqrt(w)).reshape(len(st.e), -1, m.n_params)
    rw = (r * np.sqrt(w[..., 0])).reshape(len(st.e), -1)
    JwT = Jw.transpose(0, 2, 1)
    H = JwT @ Jw
    g = (JwT @ rw[..., None])[..., 0]
    N = m.n_params
    diag = np.empty(N)
    diag[0:3] = pb.prior_t ** 2
    diag[3:6] = pb.prior_r ** 2
    diag[6:] = pb.prior_e ** 2
    H[:, np.arange(N), np.arange(N)] += diag
    g[:, 0:3] += pb.prior_t ** 2 * dt
    g[:, 3:6] += pb.prior_r ** 2 * dr
    g[:, 6:] += pb.prior_e ** 2 * de
    return cost, uv, H, g


def _step(H, g, mu, hold):
    """Damped step -(H + μ diag H)⁻¹ g with the parameters in ``hold`` (B, N) kept still."""
    N = H.shape[-1]
    d = H[:, np.arange(N), np.arange(N)]
    d = np.maximum(d, DAMPING_FLOOR * d.mean(axis=-1, keepdims=True))
    A = H + (mu[:, None] * d)[:, :, None] * np.eye(N)
    if hold is not None and hold.any():
        keep = ~hold
        A = A * keep[:, :, None] * keep[:, None, :] + hold[:, :, None] * np.eye(N)
        g = g * keep
    step = -np.linalg.solve(A, g[..., None])[..., 0]
    big = np.maximum(np.max(np.abs(step[:, :3]), -1) / MAX_STEP_M, np.max(np.abs(step[:, 3:]), -1) / MAX_STEP_RAD)
    return step / np.maximum(big, 1.0)[:, None]


def solve(pb: Problem, st: State, max_iter: int = 50, tol: float = 1e-10, mu0: float = 1):
    """Minimise from ``st``: (state, cost (B,), iterations (B,), converged (B,))."""
    m = pb.model
    B = len(st.e)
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
        q_new = _quat.multiply(_quat.from_rotvec(step[:, 3:6]), st.q)
        q_new /= np.linalg.norm(q_new, axis=-1, keepdims=True)
        trial = State(st.t + step[:, 0:3], q_new, e_new)
        c_new, _, H_new, g_new = evaluate(pb, trial)
        better = (c_new < cost) & ~done
        gain = cost - c_new
        small_step = np.max(np.abs(step), axis=-1) < 1e-9
        iters += ~done
        st = st.take(better, trial)
        H = np.where(better[:, None, None], H_new, H)
        g = np.where(better[:, None], g_new, g)
        finished = (better & (gain <= tol * np.maximum(cost, 1e-12) + 1e-14)) | small_step | (mu > 1e12)
        cost = np.where(better, c_new, cost)
        mu = np.where(better, mu / 3.0, mu * 4.0)
        done |= finished
    return st, cost, iters, done
