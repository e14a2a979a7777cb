"""Benchmark: a scripted operator posing keys with handles (``humocap.fit``) against one
posing them with sliders, on real motion capture (issue 10, "Scripted operator").

**Material.**  Every clip of ``../shared/data/bvh`` retargeted onto the humanoid
(``benchmarks/clips.py``); a key every 18 frames from frame 0.  One camera per clip, drawn
as in the synthetic oracle of ``bench_fit.py`` (seeded per clip, so that ``--clips`` repeats a
clip of the full run): 1920×1080, f uniform in
1000–1500 px, the subject 2.5–6 m away, yaw uniform, height 0.3–2.2 m; it *follows* the
subject (a tracking shot: at each key it sits at that offset from the root and looks at
the root), redrawn until every joint and site of every key is inside the image.  The
truth of a key is the retargeted frame: its 28 points (16 joints, 12 H-Anim sites)
projected are what the operator sees in the video.

**Limits.**  The anatomical table (``humocap.fit.anatomical_limits``), widened per clip
just enough to admit the truth of every key of the clip (the retarget's wrist and ankle
twists lie beyond it); the fit, the sliders' ranges and the acceptance use that box.

**Acceptance** (both operators): RMS over all 28 points of the pose's projection against
the true pixels ≤ 3 px, root-relative MPJPE over the 16 joints ≤ 30 mm, and no Euler angle
beyond the limits.

**Starts.**  Each operator poses the keys of a clip in order, each key from its own
previous key's final pose (accepted or not).  The first key starts from the rest pose
turned to the truth's orientation rounded to right angles in the camera's upright frame
(vertical, and the horizontal direction to the camera): facing the camera, its left, away
or its right, standing, upside down or lying on a side, what one sees in the video (two
of the clips, ``ad_cartwheel_clean`` and ``ad_fair1_dab_30fps``, come out of the retarget
with the body's up along world +Z: lying, to this camera).  It is placed
with its root on the camera ray through the root's true pixel, at the depth where its
size in the image (RMS spread of its points about their mean) matches the person's.
That placement is not counted as an action (it is the same for both operators).

**Handle operator.**  One action is one of:

* a *flip*: when a limb whose end has a target is on another depth branch than the
  truth (what one sees comparing the 3D view with the video) and flipping it
  (``humocap.fit.flip(pose, limb, sk, cam, limits=clip_limits)``, the editor's flip
  control: exact flips only, kept inside the limits where the same points allow it)
  lowers the MPJPE by more than :data:`FLIP_GAIN_MM`; the branch is then pinned
  (``pinned=`` of the later fits), as the editor pins a flipped limb.  Largest gain
  first; flips come before drags.
* else a *drag*: the point (joint or site) with the worst residual to its true pixel gets
  that pixel as its target, and the pose is fitted as the editor fits on release
  (``humocap.posing`` calls the same function): ``release_fit(sk, cam, targets_so_far,
  init=pose_before, neighbours=[previous key], pinned=flipped, limits=clip_limits)``
  (``fit_pose`` with the alternatives ranked and automatic flips for the limbs not pinned,
  refitted from the default start when it stays > 3 px from ≥ 6 targets).  The only neighbouring key an operator
  honestly has in one pass is its own previous posed key (the next is not posed yet); the
  first key of a clip has none.

The operator gives up a key (*stuck*) when the worst point is the one it just dragged and
that drag changed neither the RMS (by 0.01 px) nor the MPJPE (by 0.1 mm).  Drops are
exact (σ = 0; ``--drop-noise`` adds Gaussian pixel noise to each drop).  At most
:data:`HANDLE_CAP` actions per key.

**Slider operator.**  51 sliders: 3 root translation axes (current ± 1.5 m), 3 root Euler
angles (current ± 180°), 3 Euler angles of each of the 15 other joints (their limits).  One
action sets the one slider whose 1D optimum lowers the measure most; the measure is
``(RMS / 3 px)² + (MPJPE / 30 mm)²`` (the acceptance's two figures, with the 3D truth: more
than a human has, so the slider count is a lower bound on a person's).  Each slider's 1D
optimum: a grid of :data:`SLIDER_GRID` values over its range, then a golden-section search
in the grid cells either side of the best (to 1e-4 of the range), all sliders at once
(vectorised).  At most :data:`SLIDER_CAP` actions per key; it stops early when no slider
lowers the measure (a *stall*).

**Figures.**  Per clip and overall: the median actions per key of each operator, a key
not accepted counting as its operator's cap; the ratio of the medians; keys accepted; the
same on the keys both operators accepted; the handle operator's actions until RMS and
MPJPE were met (limits aside); wall-clock time per key and per release fit (this
shared machine).  By default the first :data:`DEFAULT_KEYS` keys of each clip
(``--max-keys 0``: all 332 keys, one to two hours here at 14 s (handles) and 5 s (sliders) per key).

Run:  PYTHONPATH=. python benchmarks/bench_assist.py [--quick] [--clips NAME ...] [--write]
"""

from __future__ import annotations

import argparse
import collections
import sys
import time
import warnings
import zlib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import scipy

sys.path.insert(0, str(Path(__file__).resolve().parent))

from clips import H, W, clip_limits, mocap_paths, placed_rest, retargeted, tracking_cameras, truth_pose, world_points  # noqa: E402
from results import machine_info, publish  # noqa: E402

import humocap  # noqa: E402
from humocap import forward_kinematics  # noqa: E402
from humocap.camera import Camera  # noqa: E402
from humocap.errors import GimbalLockWarning, HumocapError  # noqa: E402
from humocap.fit import branch, flip, release_fit  # noqa: E402
from humocap.rotations import (  # noqa: E402
    matrix_from_quat,
    quat_from_euler,
    quat_from_euler_per_joint,
)

HEADING = "## Assisted posing: scripted operator (bench_assist.py)"
KEY_EVERY = 18
ACCEPT_RMS_PX = 3.0
ACCEPT_MPJPE_MM = 30.0
#: A flip is taken when the other branch is better by more than this (MPJPE, mm).
FLIP_GAIN_MM = 10.0
HANDLE_CAP = 40
SLIDER_CAP = 200
SLIDER_GRID = 17
#: Keys per clip by default (from frame 0): the run fits in about 15 minutes here.
DEFAULT_KEYS = 5
ROOT_RANGE_M = 1.5
#: Done-when figures of issue 10.
TARGET_MEDIAN_ACTIONS = 8
TARGET_RATIO = 5.0
GOLDEN = (np.sqrt(5) - 1) / 2


# ---------------------------------------------------------------------------- the judge
class Judge:
    """The acceptance measure of one key against its truth."""

    def __init__(self, sk, cam: Camera, truth_pose, truth_pts: np.ndarray, lim: np.ndarray):
        self.sk, self.cam, self.lim, self.truth_pose = sk, cam, lim, truth_pose
        self.J = len(sk)
        self.uv = cam.project(truth_pts)
        self.rel = truth_pts[:self.J] - truth_pts[0]

    def of_points(self, X: np.ndarray):
        """RMS px (over all points) and MPJPE mm for points (B, P, 3)."""
        Xc = X @ self.cam.rotation.T + self.cam.translation
        z = Xc[..., 2:]
        with np.errstate(divide="ignore", invalid="ignore"):
            uv = np.where(z > 0, self.cam.focal * Xc[..., :2] / z + [self.cam.cx, self.cam.cy], np.nan)
        d2 = np.sum((uv - self.uv) ** 2, -1)
        rms = np.sqrt(np.mean(d2, -1))
        rms = np.where(np.isfinite(rms), rms, 1e6)             # a point behind the camera
        mp = np.mean(np.linalg.norm(X[:, :self.J] - X[:, :1] - self.rel, axis=-1), -1) * 1000
        return rms, mp

    def of_state(self, t: np.ndarray, e: np.ndarray):
        """(RMS, MPJPE) for root positions (B, 3) and Euler angles (B, J, 3)."""
        q = quat_from_euler_per_joint(e, self.sk.euler_orders)
        _, tf = forward_kinematics(self.sk, t, q)
        return self.of_points(self.sk.point_positions(tf))

    def violations(self, e: np.ndarray) -> list[str]:
        """The Euler angles beyond the limits, as ``joint.axis degrees-beyond``."""
        over = np.maximum(self.lim[..., 0] - e, e - self.lim[..., 1])
        bad = np.argwhere(over > 1e-6)
        return [f"{self.sk.joint_names[j]}.{'xyz'[k]} {np.degrees(over[j, k]):.1f}°" for j, k in bad if j > 0]

    def pose(self, pose):
        rms, mp = self.of_points(world_points(self.sk, pose)[None])
        return float(rms[0]), float(mp[0]), self.violations(pose.euler_angles(self.sk))

    def accepts(self, rms, mp, bad) -> bool:
        return rms <= ACCEPT_RMS_PX and mp <= ACCEPT_MPJPE_MM and not bad


@dataclass
class KeyResult:
    clip: str
    frame: int
    actions: int = 0
    accepted: bool = False
    capped: bool = False
    stalled: bool = False                           # sliders: no slider lowers the measure
    stuck: bool = False                             # handles: the same drag again changed nothing
    met_at: int = -1                                # actions when RMS and MPJPE were met (limits aside)
    rms: float = float("nan")
    mpjpe: float = float("nan")
    violated: list = field(default_factory=list)
    seconds: float = 0.0
    flips: int = 0
    dragged: list = field(default_factory=list)     # point names, in order
    fit_seconds: list = field(default_factory=list)
    errors: list = field(default_factory=list)
    new_violations: list = field(default_factory=list)   # per action: (kind, angles it put beyond the limits)
    drag_log: list = field(default_factory=list)   # per drag: RMS before, after, root moved mm, others moved px
    worst_joint: str = ""                           # the joint farthest from the truth (3D)
    pose: object = None


def _names(violations: list[str]) -> set[str]:
    return {v.split()[0] for v in violations}


def _worst_joint(sk, judge: Judge, pose) -> str:
    X = world_points(sk, pose)[:judge.J]
    d = np.linalg.norm(X - X[0] - judge.rel, axis=-1) * 1000
    j = int(np.argmax(d))
    return f"{sk.joint_names[j]} {d[j]:.0f} mm"


# ---------------------------------------------------------------------------- handles
def handle_operator(sk, cam, judge: Judge, start, prev_key, lim, rng, drop_noise: float,
                    clip: str, frame: int) -> KeyResult:
    t0 = time.perf_counter()
    out = KeyResult(clip, frame)
    P = len(sk.point_names)
    targets = np.full((P, 2), np.nan)
    nbrs = [prev_key] if prev_key is not None else None
    pose, limbs_seen = start, []
    pins: dict[str, str] = {}                      # limbs the operator flipped: the editor pins them
    truth_branch: dict[str, str] = {}
    last = None                                    # (point dragged, RMS, MPJPE before) of the last drag
    while True:
        rms, mp, bad = judge.pose(pose)
        if rms <= ACCEPT_RMS_PX and mp <= ACCEPT_MPJPE_MM and out.met_at < 0:
            out.met_at = out.actions
        if judge.accepts(rms, mp, bad):
            out.accepted = True
            break
        if out.actions >= HANDLE_CAP:
            out.capped = True
            break
        best = None
        for limb in limbs_seen:                    # the limbs whose end has a target
            if limb not in truth_branch:
                truth_branch[limb] = branch(sk, cam, judge.truth_pose, limb)
            if branch(sk, cam, pose, limb) == truth_branch[limb]:
                continue
            try:                                   # the editor's flip control (exact flips only)
                flipped = flip(pose, limb, sk, cam, limits=lim)
            except HumocapError:
                continue
            gain = mp - judge.pose(flipped)[1]
            if gain > FLIP_GAIN_MM and (best is None or gain > best[0]):
                best = (gain, limb, flipped)
        if best is not None:
            out.actions += 1
            new = _names(judge.violations(best[2].euler_angles(sk))) - _names(bad)
            out.new_violations.append(("flip", sorted(new)))
            pose = best[2]
            pins[best[1]] = truth_branch[best[1]]  # the editor pins a flipped limb's branch
            out.flips += 1
            last = None
            continue
        res = np.linalg.norm(cam.project(world_points(sk, pose)) - judge.uv, axis=-1)
        p = int(np.argmax(res))
        if last is not None and last[0] == p and abs(last[1] - rms) < 0.01 and abs(last[2] - mp) < 0.1:
            out.stuck = True                       # that drag changed nothing and is next again: give up
            break
        out.actions += 1
        drop = judge.uv[p] + (rng.normal(0, drop_noise, 2) if drop_noise > 0 else 0.0)
        targets[p] = np.clip(drop, 0, [W - 1, H - 1])
        out.dragged.append(sk.point_names[p])
        t = time.perf_counter()
        try:
            fit = release_fit(sk, cam, targets, init=pose, neighbours=nbrs, limits=lim, pinned=pins or None)
        except HumocapError as exc:                # counted; the pose stays as it was
            out.errors.append(f"{sk.point_names[p]}: {exc}")
            out.fit_seconds.append(time.perf_counter() - t)
            continue
        out.fit_seconds.append(time.perf_counter() - t)
        new = _names(judge.violations(fit.pose.euler_angles(sk))) - _names(bad)
        out.new_violations.append(("drag", sorted(new)))
        moved = np.delete(np.arange(P), np.flatnonzero(~np.isnan(targets[:, 0])))   # points without a target
        before = cam.project(world_points(sk, pose)[moved])
        after = cam.project(world_points(sk, fit.pose)[moved])
        out.drag_log.append((rms, judge.pose(fit.pose)[0],
                             float(np.linalg.norm(fit.pose.root_position - pose.root_position)) * 1000,
                             float(np.median(np.linalg.norm(after - before, axis=-1))) if len(moved) else 0.0))
        pose, limbs_seen = fit.pose, list(fit.alternatives)
        last = (p, rms, mp)
    out.rms, out.mpjpe, out.violated = rms, mp, bad
    out.worst_joint = _worst_joint(sk, judge, pose)
    out.pose = pose
    out.seconds = time.perf_counter() - t0
    return out


# ---------------------------------------------------------------------------- sliders
def _measure(rms, mp):
    return (rms / ACCEPT_RMS_PX) ** 2 + (mp / ACCEPT_MPJPE_MM) ** 2


class SliderEvaluator:
    """The measure's two figures for every slider set alone to each of several values.

    A slider moves one joint's local rotation (or the root's position): the points below
    that joint turn rigidly about it, by ``D = W_parent R(e_new) W^T``, and the others stay,
    so one forward kinematics of the current pose serves every slider and value (exactly
    what a full forward kinematics per candidate gives: :func:`check_sliders`)."""

    def __init__(self, sk, judge: Judge):
        self.sk, self.judge = sk, judge
        J = len(sk)
        parents = np.asarray(sk.parents)
        carrier = np.concatenate([np.arange(J), np.asarray(sk.site_joints, np.intp)])
        below = np.zeros((J, len(carrier)), bool)        # below[j, p]: joint j moves point p
        for p, c in enumerate(carrier):
            while c >= 0:
                below[c, p] = True
                c = parents[c]
        self.below, self.parents, self.J = below, parents, J
        self.orders = sk.euler_orders

    def prepare(self, t: np.ndarray, e: np.ndarray) -> None:
        """Take the current pose: root position (3,), Euler angles (J, 3)."""
        q = quat_from_euler_per_joint(e, self.orders)
        P, tf = forward_kinematics(self.sk, t, q)
        self.t, self.e, self.P, self.X, self.W = t, e, P, self.sk.point_positions(tf), tf[:, :3, :3]
        jj = np.arange(3 * self.J) // 3
        par = self.parents[jj]
        self.Wp = np.where((par >= 0)[:, None, None], self.W[np.maximum(par, 0)], np.eye(3))
        self.WjT = np.swapaxes(self.W[jj], -1, -2)
        self.rel = self.X[None] - P[jj][:, None, :]            # (3J, P, 3)

    def __call__(self, values: np.ndarray):
        """(RMS, MPJPE), each (S, n), for slider values (S, n) from the prepared pose: 3 root
        translation axes, then angle k of joint j at row 3 + 3 j + k."""
        J, t, e, P, X = self.J, self.t, self.e, self.P, self.X
        S, n = values.shape
        out = np.broadcast_to(X, (S, n) + X.shape).copy()      # (S, n, P, 3)
        for k in range(3):
            out[k, :, :, k] += values[k][:, None] - t[k]
        jj, kk = np.divmod(np.arange(3 * J), 3)
        trip = np.broadcast_to(e[jj][:, None, :], (3 * J, n, 3)).copy()
        trip[np.arange(3 * J), :, kk] = values[3:]
        R = np.empty((3 * J, n, 3, 3))
        for order in set(self.orders):
            rows = np.flatnonzero(np.asarray(self.orders)[jj] == order)
            R[rows] = matrix_from_quat(quat_from_euler(trip[rows], order))
        D = self.Wp[:, None] @ R @ self.WjT[:, None]                             # (3J, n, 3, 3)
        moved = P[jj][:, None, None, :] + self.rel[:, None] @ np.swapaxes(D, -1, -2)
        mask = self.below[jj][:, None, :, None]
        out[3:] = np.where(mask, moved, out[3:])
        rms, mp = self.judge.of_points(out.reshape(S * n, -1, 3))
        return rms.reshape(S, n), mp.reshape(S, n)


def check_sliders(sk, judge: Judge, pose, rng) -> float:
    """The largest difference (px or mm) between :class:`SliderEvaluator` and a full forward
    kinematics of every candidate, on random slider values about ``pose``."""
    J = len(sk)
    t, e = np.array(pose.root_position, float), np.array(pose.euler_angles(sk), float)
    values = np.concatenate([t[:, None] + rng.normal(0, 0.3, (3, 4)),
                             e.ravel()[:, None] + rng.normal(0, 1, (3 * J, 4))])
    ev = SliderEvaluator(sk, judge)
    ev.prepare(t, e)
    rms, mp = ev(values)
    S, n = values.shape
    tb = np.broadcast_to(t, (S, n, 3)).copy()
    eb = np.broadcast_to(e, (S, n, J, 3)).copy()
    for s in range(S):
        if s < 3:
            tb[s, :, s] = values[s]
        else:
            eb[s, :, (s - 3) // 3, (s - 3) % 3] = values[s]
    rms2, mp2 = judge.of_state(tb.reshape(-1, 3), eb.reshape(-1, J, 3))
    return float(max(np.max(np.abs(rms - rms2.reshape(S, n))), np.max(np.abs(mp - mp2.reshape(S, n)))))


def slider_operator(sk, judge: Judge, start, lim, clip: str, frame: int) -> KeyResult:
    t0 = time.perf_counter()
    out = KeyResult(clip, frame)
    J = len(sk)
    t = np.array(start.root_position, float)
    e = np.array(start.euler_angles(sk), float)
    S = 3 + 3 * J                        # 3 translations, then (joint, angle) row-major
    K = SLIDER_GRID

    ev = SliderEvaluator(sk, judge)

    def evaluate(values):
        return _measure(*ev(values))

    while True:
        rms, mp = (float(x[0]) for x in judge.of_state(t[None], e[None]))
        bad = judge.violations(e)
        if judge.accepts(rms, mp, bad):
            out.accepted = True
            break
        if out.actions >= SLIDER_CAP:
            out.capped = True
            break
        m0 = _measure(rms, mp)
        ev.prepare(t, e)
        cur = np.concatenate([t, e.ravel()])
        lo = np.concatenate([t - ROOT_RANGE_M, e[0] - np.pi, np.minimum(lim[1:, :, 0].ravel(), e[1:].ravel())])
        hi = np.concatenate([t + ROOT_RANGE_M, e[0] + np.pi, np.maximum(lim[1:, :, 1].ravel(), e[1:].ravel())])
        grid = lo[:, None] + (hi - lo)[:, None] * np.linspace(0, 1, K)
        mg = evaluate(grid)
        k = np.argmin(mg, axis=1)
        a = grid[np.arange(S), np.maximum(k - 1, 0)]
        b = grid[np.arange(S), np.minimum(k + 1, K - 1)]
        c, d = b - GOLDEN * (b - a), a + GOLDEN * (b - a)
        fc, fd = evaluate(np.stack([c, d], 1)).T
        tol = 1e-4 * (hi - lo)
        while np.any(b - a > tol):
            left = fc < fd                       # the minimum is in [a, d]
            b = np.where(left, d, b)
            a = np.where(left, a, c)
            d_new = np.where(left, c, a + GOLDEN * (b - a))
            c_new = np.where(left, b - GOLDEN * (b - a), d)
            fd_new = np.where(left, fc, np.nan)
            fc_new = np.where(left, np.nan, fd)
            x = np.where(left, c_new, d_new)
            fx = evaluate(x[:, None])[:, 0]
            c, d = c_new, d_new
            fc = np.where(left, fx, fc_new)
            fd = np.where(left, fd_new, fx)
        best_x = np.where(fc < fd, c, d)
        best_f = np.minimum(fc, fd)
        gk = mg[np.arange(S), k]                  # the grid's best may beat the refinement
        best_x = np.where(gk < best_f, grid[np.arange(S), k], best_x)
        best_f = np.minimum(gk, best_f)
        s = int(np.argmin(best_f))
        if not best_f[s] < m0 * (1 - 1e-9):
            out.stalled = True
            break
        out.actions += 1
        cur[s] = best_x[s]
        t, e = cur[:3].copy(), cur[3:].reshape(J, 3).copy()
    out.rms, out.mpjpe, out.violated = rms, mp, bad
    out.pose = humocap.Pose.from_euler(sk, t, e)
    out.worst_joint = _worst_joint(sk, judge, out.pose)
    out.seconds = time.perf_counter() - t0
    return out


# ---------------------------------------------------------------------------- the run
def run_clip(path: Path, rng, args, log) -> tuple[list[KeyResult], list[KeyResult], dict]:
    motion = retargeted(path)
    sk = motion.skeleton
    every = max(1, int(round(args.key_seconds * motion.fps))) if args.key_seconds else KEY_EVERY
    frames = np.arange(0, len(motion), every)
    if args.max_keys:
        frames = frames[:args.max_keys]
    truths = [truth_pose(motion, f) for f in frames]
    pts = np.stack([world_points(sk, tp) for tp in truths])
    cams, cam_info = tracking_cameras(rng, motion.root_positions[frames], pts)
    lim, widened = clip_limits(sk, truths)
    info = dict(cam_info, widened=widened, keys=len(frames))
    hand, slide = [], []
    prev_h = prev_s = None
    for i, (f, tp, cam) in enumerate(zip(frames, truths, cams)):
        judge = Judge(sk, cam, tp, pts[i], lim)
        if i == 0:
            start_h = start_s = placed_rest(sk, cam, tp, judge.uv)
            off = check_sliders(sk, judge, start_h, np.random.default_rng(0))
            if not off < 1e-6:                     # the contenders must agree before anything is counted
                print(f"the sliders' evaluator disagrees with forward kinematics by {off:.3g}", file=sys.stderr)
                raise SystemExit(1)
        elif args.from_truth:                      # a diagnosis: as if the previous key were posed exactly
            start_h = start_s = truths[i - 1]
        else:
            start_h, start_s = prev_h.pose, (prev_s.pose if prev_s is not None else None)
        h = handle_operator(sk, cam, judge, start_h, (truths[i - 1] if args.from_truth else prev_h.pose)
                            if i else None, lim, rng, args.drop_noise, path.stem, int(f))
        s = slider_operator(sk, judge, start_s, lim, path.stem, int(f)) if not args.no_sliders else None
        hand.append(h)
        prev_h = h
        if s is not None:
            slide.append(s)
            prev_s = s
        log(f"  {path.stem} key {i} (frame {f}): handles {h.actions} ({h.flips} flips) "
            f"{'ok' if h.accepted else 'NOT accepted'} {h.rms:.2f} px {h.mpjpe:.1f} mm {h.seconds:.1f} s"
            + (f" | sliders {s.actions} {'ok' if s.accepted else ('cap' if s.capped else 'stall')} "
               f"{s.rms:.2f} px {s.mpjpe:.1f} mm {s.seconds:.1f} s" if s is not None else ""))
    return hand, slide, info


def _med(xs):
    return float(np.median(xs)) if len(xs) else float("nan")


def _n(x: float, spec: str = ".0f", unit: str = "") -> str:
    """A figure, or a dash where there is none (NaN)."""
    return "–" if not np.isfinite(x) else f"{x:{spec}}{unit}"


def counted(k: KeyResult, cap: int) -> int:
    """Actions a key counts in the medians: a key not accepted counts as the cap (not done)."""
    return k.actions if k.accepted else cap


def figures(hand: list[KeyResult], slide: list[KeyResult]) -> dict:
    """Medians and counts of one group of keys (a clip, or all)."""
    f = {"keys": len(hand), "h_med": _med([counted(k, HANDLE_CAP) for k in hand]),
         "h_p90": float(np.percentile([counted(k, HANDLE_CAP) for k in hand], 90)),
         "h_ok": sum(k.accepted for k in hand), "h_flips": sum(k.flips for k in hand),
         "h_capped": sum(k.capped for k in hand), "h_stuck": sum(k.stuck for k in hand),
         "h_met": _med([k.met_at if k.met_at >= 0 else HANDLE_CAP for k in hand]),
         "h_met_n": sum(k.met_at >= 0 for k in hand),
         "h_later": _med([counted(k, HANDLE_CAP) for k in hand if k.frame > 0]),
         "h_s": _med([k.seconds for k in hand])}
    fit_t = [x for k in hand for x in k.fit_seconds]
    f["fit_med"] = _med(fit_t) * 1000
    f["fit_p90"] = float(np.percentile(fit_t, 90)) * 1000 if fit_t else float("nan")
    f["fits"] = len(fit_t)
    if slide:
        f.update(s_med=_med([counted(k, SLIDER_CAP) for k in slide]), s_ok=sum(k.accepted for k in slide),
                 s_capped=sum(k.capped for k in slide), s_stalled=sum(k.stalled for k in slide),
                 s_s=_med([k.seconds for k in slide]))
        f["ratio"] = f["s_med"] / f["h_med"] if f["h_med"] > 0 else float("nan")
        both = [(h.actions, s.actions) for h, s in zip(hand, slide) if h.accepted and s.accepted]
        f["both"] = len(both)
        f["both_h"] = _med([b[0] for b in both])
        f["both_s"] = _med([b[1] for b in both])
        f["both_ratio"] = f["both_s"] / f["both_h"] if both and f["both_h"] > 0 else float("nan")
    return f


def tables(groups: dict[str, tuple[list, list]]) -> list[str]:
    sliders = any(s for _, s in groups.values())
    out = ["| clip | keys | handles: median actions | p90 | accepted | flips | stuck | capped "
           "| sliders: median actions | accepted | capped | stalled | ratio |",
           "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for name, (h, s) in groups.items():
        f = figures(h, s)
        row = (f"| {name} | {f['keys']} | {f['h_med']:.0f} | {f['h_p90']:.0f} | {f['h_ok']} | {f['h_flips']} | "
               f"{f['h_stuck']} | {f['h_capped']} | ")
        row += (f"{f['s_med']:.0f} | {f['s_ok']} | {f['s_capped']} | {f['s_stalled']} | {_n(f['ratio'], '.1f', '×')} |"
                if s else "– | – | – | – | – |")
        out.append(row)
    out += ["", "Limits aside, and on the keys both operators accepted; time (wall clock, this machine):", "",
            "| clip | handles: median actions without the first key | to RMS ≤ 3 px and MPJPE ≤ 30 mm "
            "(keys reached) | keys both accepted "
            "| handles / sliders median there | ratio there | s per key: handles / sliders "
            "| release fits | ms per fit: median / p90 |",
            "|---|---|---|---|---|---|---|---|---|"]
    for name, (h, s) in groups.items():
        f = figures(h, s)
        row = f"| {name} | {_n(f['h_later'])} | {f['h_met']:.0f} ({f['h_met_n']}) | "
        row += (f"{f['both']} | {_n(f['both_h'])} / {_n(f['both_s'])} | {_n(f['both_ratio'], '.1f', '×')} | "
                f"{f['h_s']:.1f} / {f['s_s']:.1f} | " if s else f"– | – | – | {f['h_s']:.1f} / – | ")
        row += f"{f['fits']} | {_n(f['fit_med'])} / {_n(f['fit_p90'])} |"
        out.append(row)
    if not sliders:
        out.append("")
        out.append("(sliders not run)")
    return out


def diagnose(hand: list[KeyResult]) -> list[str]:
    """Why the handle operator needed many actions or gave up: per criterion, per joint."""
    out = []
    slow = [k for k in hand if not k.accepted or k.actions > TARGET_MEDIAN_ACTIONS]
    if not slow:
        return out
    why = collections.Counter()
    joints = collections.Counter()
    angles = collections.Counter()
    for k in slow:
        if not k.accepted:
            if k.rms > ACCEPT_RMS_PX:
                why["RMS > 3 px"] += 1
            if k.mpjpe > ACCEPT_MPJPE_MM:
                why["MPJPE > 30 mm"] += 1
                joints[k.worst_joint.split()[0]] += 1
            if k.violated:
                why["a limit violated"] += 1
                for v in k.violated:
                    angles[v.split()[0]] += 1
    drags = collections.Counter(p for k in slow for p in k.dragged)
    out.append(f"**Handle keys over {TARGET_MEDIAN_ACTIONS} actions or not accepted**: {len(slow)} of {len(hand)}.")
    out.append("")
    if why:
        out.append("- Not accepted because: " + ", ".join(f"{w} ({n} keys)" for w, n in why.most_common()) + ".")
    if joints:
        out.append("- The joint farthest from the truth in 3D on the keys left above 30 mm: "
                   + ", ".join(f"{j} ({n})" for j, n in joints.most_common(6)) + ".")
    if angles:
        out.append("- Angles left beyond the limits: "
                   + ", ".join(f"{a} ({n})" for a, n in angles.most_common(8)) + ".")
    out.append("- Points dragged most on those keys: " + ", ".join(f"{p} {n}" for p, n in drags.most_common(8)) + ".")
    log = np.array([d for k in hand for d in k.drag_log])
    if len(log):
        out.append(f"- Over all {len(log)} drags: {np.mean(log[:, 1] > log[:, 0]) * 100:.0f} % raised the RMS over "
                   f"all points; a drag moved the root by {np.median(log[:, 2]):.0f} mm (median; p90 "
                   f"{np.percentile(log[:, 2], 90):.0f} mm) and the points without a target by "
                   f"{np.median(log[:, 3]):.1f} px (median over the drags of their median; p90 "
                   f"{np.percentile(log[:, 3], 90):.1f} px).")
    for kind, what in (("flip", "operator's flips (`flip`)"), ("drag", "fits after a drag (`release_fit`)")):
        acts = [v for k in hand for knd, v in k.new_violations if knd == kind]
        bad = collections.Counter(a for v in acts for a in v)
        if acts:
            out.append(f"- The {what} that put an angle beyond the limits: {sum(bool(v) for v in acts)} of "
                       f"{len(acts)}" + (": " + ", ".join(f"{a} ({n})" for a, n in bad.most_common(6)) if bad else "")
                       + ".")
    limits_only = [k for k in hand if not k.accepted and k.rms <= ACCEPT_RMS_PX and k.mpjpe <= ACCEPT_MPJPE_MM]
    if limits_only:
        out.append(f"- Keys that met RMS and MPJPE but ended with an angle beyond the limits: {len(limits_only)}.")
    errs = [e for k in hand for e in k.errors]
    if errs:
        out.append(f"- `release_fit` raised on {len(errs)} drags, e.g. {errs[0]}")
    out.append("")
    out.append("| clip | frame | actions | flips | accepted | RMS px | MPJPE mm | worst joint (3D) "
               "| beyond the limits |")
    out.append("|---|---|---|---|---|---|---|---|---|")
    worst = sorted(slow, key=lambda k: (k.accepted, -k.actions))[:12]
    for k in worst:
        out.append(f"| {k.clip} | {k.frame} | {k.actions} | {k.flips} | "
                   f"{'yes' if k.accepted else ('stuck' if k.stuck else 'capped')} | "
                   f"{k.rms:.2f} | {k.mpjpe:.1f} | {k.worst_joint} | {', '.join(k.violated[:3]) or '–'} |")
    out.append("")
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="the first 3 keys of each clip")
    ap.add_argument("--clips", nargs="+", metavar="NAME", help="clips whose name contains NAME")
    ap.add_argument("--max-keys", type=int, default=DEFAULT_KEYS,
                    help=f"keys per clip, from frame 0 (default {DEFAULT_KEYS}; 0: all)")
    ap.add_argument("--drop-noise", type=float, default=0.0, help="σ px of each handle drop (default 0)")
    ap.add_argument("--no-sliders", action="store_true", help="the handle operator only")
    ap.add_argument("--key-seconds", type=float, default=0.0,
                    help=f"space the keys by time instead of every {KEY_EVERY} frames (e.g. 0.6: {KEY_EVERY} "
                         "frames at 30 fps; four of the clips are at 120 fps)")
    ap.add_argument("--from-truth", action="store_true",
                    help="a diagnosis: each key after the first starts from (and has as its neighbour) the "
                         "previous key's truth instead of the operator's own pose, so that one failed key "
                         "does not spoil the next")
    ap.add_argument("--seed", type=int, default=10)
    ap.add_argument("--write", action="store_true")
    args = ap.parse_args()
    if args.quick:
        args.max_keys = min(args.max_keys or 3, 3)
    warnings.simplefilter("ignore", GimbalLockWarning)
    load0 = open("/proc/loadavg").read().split()[0]
    t_all = time.perf_counter()
    groups, infos = {}, {}
    for path in mocap_paths(args.clips):
        rng = np.random.default_rng([args.seed, zlib.crc32(path.stem.encode())])   # per clip: --clips repeats it
        h, s, info = run_clip(path, rng, args, lambda m: print(m, flush=True))
        groups[path.stem] = (h, s)
        infos[path.stem] = info
    hand = [k for h, _ in groups.values() for k in h]
    slide = [k for _, s in groups.values() for k in s]
    groups["**all**"] = (hand, slide)
    minutes = (time.perf_counter() - t_all) / 60
    load1 = open("/proc/loadavg").read().split()[0]

    failed: list[str] = []
    body = [f"{time.strftime('%Y-%m-%d %H:%M')}; {machine_info(f'numpy {np.__version__}, scipy {scipy.__version__}')}; "
            f"load average {load0} at the start, {load1} at the end (a shared machine: timings scale with it); "
            f"{minutes:.1f} min in all; run with `{' '.join(['bench_assist.py'] + sys.argv[1:])}`", "",
            (f"A key every {args.key_seconds:g} s" if args.key_seconds else f"A key every {KEY_EVERY} frames")
            + f" of each clip from frame 0 ({'all keys' if not args.max_keys else f'the first {args.max_keys}'} "
            "of each), each from "
            + ("the previous key's truth (`--from-truth`, a diagnosis: as if it had been posed exactly; it is "
               "also the neighbouring key)" if args.from_truth else "the operator's own previous key")
            + " (the first from the rest pose at the truth's orientation rounded to "
            "right angles, placed by size on the root's ray); one tracking camera per clip as in the oracle "
            "(1920×1080, f 1000–1500 px, 2.5–6 m, seeded); limits: anatomical, widened per clip to admit the truth. "
            "Accepted: RMS over the 28 joints and sites ≤ 3 px, root-relative MPJPE ≤ 30 mm, no limit violated. "
            f"Handles: a drag of the worst point to its true pixel (drop σ {args.drop_noise:g} px), then "
            "`release_fit(sk, cam, targets, init=pose_before, neighbours=[previous key], pinned=flipped)`, "
            "the editor's release; or a flip (`flip(pose, limb)`, pinned) when a targeted "
            f"limb is on the wrong branch and the flip is > {FLIP_GAIN_MM:g} mm MPJPE better; the operator gives "
            f"up (*stuck*) when the same drag comes again after it changed nothing; cap {HANDLE_CAP}. Sliders: 51, "
            f"greedy, each action the one slider whose 1D optimum (grid {SLIDER_GRID} + golden section) lowers "
            f"(RMS/3)² + (MPJPE/30)² most; cap {SLIDER_CAP}. A key not accepted counts as the cap in the medians. "
            "Details: the script's docstring.", "",
            "Cameras: " + "; ".join(f"{c} f {i['f']:.0f} px, {i['d']:.1f} m, yaw {i['yaw_deg']:.0f}°, height "
                                    f"{i['height']:.2f} m ({i['widened']} limit bounds widened)"
                                    for c, i in infos.items()) + ".", ""]
    body += tables(groups)
    body.append("")
    f = figures(hand, slide)
    verdict_h = f["h_med"] <= TARGET_MEDIAN_ACTIONS
    verdict_r = bool(slide) and f["ratio"] >= TARGET_RATIO
    body.append(f"**Done-when**: median handle actions per key {f['h_med']:.0f} ≤ {TARGET_MEDIAN_ACTIONS}: "
                f"{'PASS' if verdict_h else 'FAIL'}; sliders / handles "
                + (f"{f['ratio']:.1f}× ≥ {TARGET_RATIO:g}×: {'PASS' if verdict_r else 'FAIL'} "
                   f"(on the {f['both']} keys both accepted: {_n(f['both_ratio'], '.1f', '×')})." if slide
                   else "not measured."))
    body.append("")
    if not verdict_h:
        failed.append(f"median handle actions per key {f['h_med']:.0f} > {TARGET_MEDIAN_ACTIONS}")
    if slide and not verdict_r:
        failed.append(f"sliders / handles {f['ratio']:.1f}× < {TARGET_RATIO:g}×")
    if not slide:
        failed.append("sliders not run (--no-sliders): the ratio is not measured")
    if f["h_ok"] < f["keys"]:
        failed.append(f"{f['keys'] - f['h_ok']} of {f['keys']} keys not accepted with handles")
    body += diagnose(hand)
    publish(HEADING, body, failed, args.write)


if __name__ == "__main__":
    main()
