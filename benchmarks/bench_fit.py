"""Benchmark: the 2D-target fit (``humocap.fit``) on a synthetic oracle from real motion capture,
and the speed of one drag update against scipy's ``least_squares``.

**Oracle.**  Every clip in ``../shared/data/bvh`` is retargeted onto the humanoid
(``humocap.retarget.retarget``); 20 frames each, evenly spaced, at least 0.6 s from the
ends (so that keys 0.6 s before and after exist: the *neighbouring keys*, taken as the
retargeted truth there, as if the user had posed them).  Per frame a random camera:
1920×1080, f uniform in 1000–1500 px, 2.5–6 m from the root, yaw uniform, height
0.3–2.2 m, looking at the root (redrawn until every joint and site is inside the
image).  The truth's joints (16) or joints and sites (28) are projected, Gaussian noise
σ ∈ {0, 2, 5} px added.  Starts: the truth with every Euler angle moved 20° (random sign;
kept inside the limits), the root turned 20° about a random axis and moved 0.1 m.

* **true flips**: fit with ``flips="keep"``; limbs whose depth branch differs from the
  truth's are flipped (``humocap.fit.flip``) and the pose refitted.
* **noise floor**: the same solver started at the truth (true flips).
* **auto flips**: ``flips="auto"`` with the two neighbouring keys.
* **flip ranking**: ``depth_alternatives`` (with the neighbours) on the true-flip fit;
  a limb counts when its two branches put its end more than 30 mm apart.  Two cues on the
  same limbs: the neighbours' times given (``neighbour_times``: compared with the in-between
  at the key's time; the target is checked on this one) and not (their mean directions).
  The true-flip fit is on the true branch of nearly every limb, so a ranking that favoured
  the branch it is given would look right; so each counted limb is also ranked from a fit
  on its *other* branch (flipped, refitted with the branches kept), and the target is
  checked on both starts pooled (the issue: "picks the true branch", whichever branch the
  fit landed on).

Limits: the anatomical table (``humocap.fit.limits``), widened per frame to admit the
retargeted truth where it lies beyond it (the retarget's wrist and ankle twists often
do; the share of frames is reported).  Metrics over the 16 joints: reprojection RMS
(px, over the targets), root-relative MPJPE and PA-MPJPE (mm; Procrustes with scale,
rotation and translation, SVD).  Medians over frames.

**Speed.**  A drag update: from a fitted pose (warm start, ``flips="keep"``, tol 1e-3),
one target (``l_wrist``) moved 15 px; median over rounds, against
``scipy.optimize.least_squares`` (trf, numerical Jacobian) on the same cost (squared
pixels plus the same prior, same parametrisation), interleaved.

The drag update and forward kinematics of 1400 frames are timed in child processes,
alternating with ``--baseline DIR`` (another checkout, e.g. main's before a change) so
that a ratio under the same load is known.

Run:  PYTHONPATH=. python benchmarks/bench_fit.py [--quick] [--frames N] [--baseline DIR] [--write]
      PYTHONPATH=. python benchmarks/bench_fit.py --ranking-only [--frames N]   (the flip ranking alone)
"""

from __future__ import annotations

import argparse
import sys
import time
import warnings
from pathlib import Path

import numpy as np
import scipy
from scipy.optimize import least_squares

sys.path.insert(0, str(Path(__file__).resolve().parent))

from results import machine_info, publish  # noqa: E402

import humocap  # noqa: E402
from humocap import _quat, forward_kinematics  # noqa: E402
from humocap.camera import Camera  # noqa: E402
from humocap.fit import depth_alternatives, fit_pose, flip  # noqa: E402
from humocap.fit.limits import anatomical_limits  # noqa: E402
from humocap.io import bvh  # noqa: E402
from humocap.metrics import pa_mpjpe  # noqa: E402
from humocap.retarget import retarget  # noqa: E402
from humocap.rotations import euler_from_quat_per_joint  # noqa: E402

DATA = Path(__file__).resolve().parents[2] / "shared" / "data"
if not DATA.exists():
    DATA = Path("/work/shared/data")
GAP_S = 0.6
#: neighbour spacings for the flip ranking: 18 frames at 30 fps, and at 50 fps (the street clip)
RANK_GAPS_S = (0.6, 0.36)
W, H = 1920, 1080


def world_points(sk, pose):
    _, tf = forward_kinematics(sk, pose.root_position, pose.rotations)
    return sk.point_positions(tf)


def random_camera(rng, root, points):
    for _ in range(200):
        f = rng.uniform(1000, 1500)
        d = rng.uniform(2.5, 6.0)
        yaw = rng.uniform(0, 2 * np.pi)
        eye = np.array([root[0] + d * np.sin(yaw), rng.uniform(0.3, 2.2), root[2] + d * np.cos(yaw)])
        cam = Camera(W, H, f).look_at(eye, root)
        uv = cam.project(points)
        if np.all(np.isfinite(uv)) and np.all((uv > 8) & (uv < [W - 9, H - 9])):
            return cam
    raise RuntimeError("no camera sees the whole body")


def perturbed(sk, pose, rng, deg=20.0, limits=None):
    """The pose with every joint angle moved ``deg`` (random sign), kept inside ``limits``
    (a start a user could pose), the root turned ``deg`` and moved 0.1 m."""
    e = pose.euler_angles(sk).copy()
    e[1:] += np.radians(deg) * rng.choice([-1.0, 1.0], size=e[1:].shape)
    if limits is not None:
        e[1:] = np.clip(e[1:], limits[1:, :, 0], limits[1:, :, 1])
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    q0 = _quat.multiply(_quat.from_rotvec(np.radians(deg) * axis), pose.rotations[0])
    e[0] = humocap.rotations.euler_from_quat(q0, sk.euler_orders[0])
    step = rng.normal(size=3)
    return humocap.Pose.from_euler(sk, pose.root_position + 0.1 * step / np.linalg.norm(step), e)


def truth_branches(sk, cam, pose, limbs_):
    return {n: humocap.fit.branch(sk, cam, pose, n) for n in limbs_}


def true_flip_fit(sk, cam, targets, start, truth, lim, rounds=3):
    r = fit_pose(sk, cam, targets, init=start, limits=lim, flips="keep")
    for _ in range(rounds):
        want = truth_branches(sk, cam, truth, r.branches)
        wrong = [n for n in r.branches if r.branches[n] != want[n]]
        if not wrong:
            break
        pose = r.pose
        for n in wrong:                         # parents first (branches are listed so)
            if humocap.fit.branch(sk, cam, pose, n) != want[n]:
                pose = flip(pose, n, sk, cam, exact=False)
        r = fit_pose(sk, cam, targets, init=pose, limits=lim, flips="keep")
    return r


def metrics(sk, fit, truth_pts, targets_uv, idx):
    x = world_points(sk, fit.pose)[:len(sk)]
    y = truth_pts[:len(sk)]
    mpjpe = np.mean(np.linalg.norm((x - x[0]) - (y - y[0]), axis=1)) * 1000
    return fit.rms_px, mpjpe, pa_mpjpe(x, y) * 1000


#: The issue's key spacing (its scripted operator: "keys every 18 frames"): the neighbouring
#: keys of the ranking's third row are this many frames either side, at every clip's rate
#: (0.6 s at 30 fps, 0.15 s at 120 fps); reported beside the ±0.6 s figure that is checked.
KEY_EVERY = 18
RANK_GAP_KEYS = f"{KEY_EVERY} frames"
#: the ranking's cues: the neighbours' mean bone directions, and the in-between at the key's time
RANK_CUES = ("mean", "in-between")


def oracle(n_frames: int, seed: int = 7, ranking_only: bool = False):
    """The oracle's rows and ranking; ``ranking_only``: only the fits that the flip ranking
    needs and the auto-flip fit (σ = 2 px, joints+sites), on the same sample (the same
    random draws)."""
    warnings.simplefilter("ignore", humocap.errors.GimbalLockWarning)   # the truth's decomposition
    rng = np.random.default_rng(seed)
    rows = []            # (clip, sigma, points, kind, rms, mpjpe, pa)
    ranking = []         # (gap s, cue, correct, distinct)
    widened = []
    clips = sorted((DATA / "bvh").glob("*.bvh"))
    for path in clips:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            motion = retarget(bvh.load(path)[1])
        sk = motion.skeleton
        gap = int(round(GAP_S * motion.fps))
        frames = np.linspace(gap, len(motion) - 1 - gap, n_frames).astype(int)
        base = anatomical_limits(sk)
        for f in frames:
            truth = humocap.Pose.from_euler(sk, motion.root_positions[f], euler_from_quat_per_joint(
                motion.rotations[f], sk.euler_orders))
            nbrs = [humocap.Pose.from_euler(sk, motion.root_positions[g], euler_from_quat_per_joint(
                motion.rotations[g], sk.euler_orders)) for g in (f - gap, f + gap)]
            pts = world_points(sk, truth)
            cam = random_camera(rng, motion.root_positions[f], pts)
            e = truth.euler
            lim = base.copy()
            lim[..., 0] = np.minimum(lim[..., 0], e - 1e-9)
            lim[..., 1] = np.maximum(lim[..., 1], e + 1e-9)
            widened.append(bool(np.any(lim != base)))
            start = perturbed(sk, truth, rng, limits=lim)
            uv_true = cam.project(pts)
            for sigma in (0.0, 2.0, 5.0):
                noisy = uv_true + rng.normal(0, sigma, uv_true.shape)
                noisy = np.clip(noisy, 0, [W - 1, H - 1])
                for label, n_pts in (("joints", len(sk)), ("joints+sites", len(pts))):
                    if ranking_only and not (sigma == 2.0 and label == "joints+sites"):
                        continue
                    tg = np.full_like(noisy, np.nan)
                    tg[:n_pts] = noisy[:n_pts]
                    fit = true_flip_fit(sk, cam, tg, start, truth, lim)
                    rows.append((path.stem, sigma, label, "true flips", *metrics(sk, fit, pts, tg, n_pts)))
                    if ranking_only:
                        ranking += flip_ranking(sk, cam, motion, f, fit, tg, truth, lim)
                        auto = fit_pose(sk, cam, tg, init=start, limits=lim, flips="auto", neighbours=nbrs)
                        rows.append((path.stem, sigma, label, "auto flips", *metrics(sk, auto, pts, tg, n_pts)))
                        continue
                    floor = true_flip_fit(sk, cam, tg, truth, truth, lim)
                    rows.append((path.stem, sigma, label, "noise floor", *metrics(sk, floor, pts, tg, n_pts)))
                    if sigma == 2.0 and label == "joints+sites":
                        auto = fit_pose(sk, cam, tg, init=start, limits=lim, flips="auto", neighbours=nbrs)
                        rows.append((path.stem, sigma, label, "auto flips", *metrics(sk, auto, pts, tg, n_pts)))
                        ranking += flip_ranking(sk, cam, motion, f, fit, tg, truth, lim)
        print(f"  {path.stem}: done", flush=True)
    return rows, ranking, widened


def flip_ranking(sk, cam, motion, f, fit, tg, truth, lim):
    """(gap s, cue, true branch first, branches > 30 mm apart) of every limb ranked by
    ``depth_alternatives`` on the true-flip fit, with the keys ±gap (the retargeted truth)
    as the neighbours, for each gap and cue (:data:`RANK_CUES`); and, for the checked cue
    at the first gap, each distinct limb ranked again from a fit on its *other* branch
    (cue ``"in-between, from the other branch"``): the fit the ranking starts from is
    otherwise on the true branch, so a ranking that favoured the pose it was given would
    look right there."""
    out = []
    rest = humocap.Pose.rest(sk)                 # a neutral prior
    gaps = [(gap_s, int(round(gap_s * motion.fps))) for gap_s in RANK_GAPS_S] + [(RANK_GAP_KEYS, KEY_EVERY)]
    for gap_s, g in gaps:
        near = [humocap.Pose.from_euler(sk, motion.root_positions[k], euler_from_quat_per_joint(
            motion.rotations[k], sk.euler_orders)) for k in (f - g, f + g)]
        for cue in (RANK_CUES if gap_s != RANK_GAP_KEYS else ("in-between",)):
            times = (-g / motion.fps, g / motion.fps) if cue == "in-between" else None
            alts = depth_alternatives(sk, cam, fit.pose, tg, neighbours=near, neighbour_times=times, limits=lim,
                                      init=rest)
            want = truth_branches(sk, cam, truth, alts)
            for limb, pair in alts.items():
                if len(pair) < 2:
                    continue
                ends = [world_points(sk, a.pose)[sk.point_names.index(a.end)] for a in pair]
                distinct = np.linalg.norm(ends[0] - ends[1]) > 0.03
                out.append((gap_s, cue, pair[0].branch == want[limb], distinct))
                if cue == "in-between" and gap_s == RANK_GAPS_S[0] and distinct:
                    other = ranked_from_other_branch(sk, cam, fit.pose, tg, limb, near, times, lim, rest)
                    if other is not None:
                        out.append((gap_s, OTHER_CUE, other == want[limb], True))
    return out


#: The cue of the ranking started from a fit on the other branch (see :func:`flip_ranking`).
OTHER_CUE = "in-between, from the other branch"


def ranked_from_other_branch(sk, cam, pose, tg, limb, near, times, lim, prior_pose):
    """The branch ``depth_alternatives`` ranks first for ``limb`` when the fit it is given
    is on the limb's other branch (``pose`` flipped there and refitted, branches kept), or
    None when the refit does not stay there."""
    try:
        flipped = flip(pose, limb, sk, cam, exact=False, limits=lim)
        r = fit_pose(sk, cam, tg, init=flipped, limits=lim, flips="keep", tol=1e-6, max_iter=40)
    except humocap.errors.HumocapError:
        return None
    if humocap.fit.branch(sk, cam, r.pose, limb) != humocap.fit.branch(sk, cam, flipped, limb):
        return None
    alts = depth_alternatives(sk, cam, r.pose, tg, neighbours=near, neighbour_times=times, limits=lim,
                              init=prior_pose)
    return alts[limb][0].branch


#: The drag update and forward kinematics, timed in a child process (so that another
#: checkout of humocap, e.g. main's before a change, runs the same code side by side):
#: argv = rounds; prints JSON {"drag": [s...], "fk": [s...], "drag_cpu", "fk_cpu" (the process's CPU
#: seconds of each call: what the load does not inflate), "rms": px, "iterations": n}.
TIMING_SCRIPT = r"""
import json, sys, time
import numpy as np
import humocap
from humocap import forward_kinematics
from humocap.camera import Camera
from humocap.fit import fit_pose
rounds = int(sys.argv[1])
sk = humocap.Skeleton.humanoid()
cam = Camera.default(1920, 1080)
pose = humocap.Pose.rest(sk).with_joint(sk, "l_elbow", [-60, 0, 0], degrees=True) \
    .with_joint(sk, "r_shoulder", [-30, 0, -20], degrees=True)
_, tf = forward_kinematics(sk, pose.root_position, pose.rotations)
uv = cam.project(sk.point_positions(tf))
base = fit_pose(sk, cam, uv, init=pose, flips="keep")
moved = uv.copy()
moved[sk.index("l_wrist")] += [15.0, -10.0]
rng = np.random.default_rng(3)
q = rng.normal(size=(1400, len(sk), 4))
q /= np.linalg.norm(q, axis=-1, keepdims=True)
root = rng.normal(size=(1400, 3))
drag, fk, drag_cpu, fk_cpu = [], [], [], []
r = fit_pose(sk, cam, moved, init=base.pose, flips="keep", tol=1e-3)      # warm: first calls build caches
forward_kinematics(sk, root, q)
for _ in range(rounds):
    t, c = time.perf_counter(), time.process_time()
    r = fit_pose(sk, cam, moved, init=base.pose, flips="keep", tol=1e-3)
    drag.append(time.perf_counter() - t)
    drag_cpu.append(time.process_time() - c)
for _ in range(rounds):
    t, c = time.perf_counter(), time.process_time()
    forward_kinematics(sk, root, q)
    fk.append(time.perf_counter() - t)
    fk_cpu.append(time.process_time() - c)
session = []
try:
    from humocap.fit import DragFit        # the reusable drag solver (not in older checkouts)
except ImportError:
    DragFit = None
if DragFit is not None:
    for _ in range(rounds):
        d = DragFit(sk, cam, uv, init=base.pose)
        t = time.perf_counter()
        d.move("l_wrist", moved[sk.index("l_wrist")])
        session.append(time.perf_counter() - t)
print(json.dumps({"drag": drag, "fk": fk, "drag_cpu": drag_cpu, "fk_cpu": fk_cpu, "session": session,
                  "rms": r.rms_px, "iterations": r.iterations}))
"""


def side_by_side(baseline: str | None, rounds: int, blocks: int = 12):
    """Drag-update and FK timings of this checkout and of ``baseline`` (a directory to put
    on PYTHONPATH, or None), in alternating child processes: ``blocks`` runs of ``rounds``
    each, so both see the same load."""
    import json
    import os
    import subprocess
    here = str(Path(__file__).resolve().parents[1])
    runs = {"ours": [], "baseline": []}
    for _ in range(blocks):
        for label, path in (("ours", here), ("baseline", baseline)):
            if path is None:
                continue
            env = dict(os.environ, PYTHONPATH=path)
            out = subprocess.run([sys.executable, "-c", TIMING_SCRIPT, str(rounds)], env=env, check=True,
                                 capture_output=True, text=True, cwd=path).stdout
            runs[label].append(json.loads(out.strip().splitlines()[-1]))
    merged = {}
    if runs["baseline"]:                       # per pair of adjacent blocks: the load drifts between pairs
        merged["pair_ratios"] = {k: np.array([np.median(b[k]) / np.median(o[k])
                                              for o, b in zip(runs["ours"], runs["baseline"])])
                                 for k in ("drag", "fk", "drag_cpu", "fk_cpu")}
    for label, rs in runs.items():
        if rs:
            merged[label] = {k: np.concatenate([r.get(k, []) for r in rs])
                             for k in ("drag", "fk", "drag_cpu", "fk_cpu", "session")}
            merged[label].update(rms=rs[-1]["rms"], iterations=rs[-1]["iterations"])
    return merged


def _spread(r: np.ndarray) -> str:
    """Median and range of per-block ratios."""
    return f"median {np.median(r):.2f}×, {r.min():.2f}–{r.max():.2f}× over {len(r)} pairs"


def drag_speed(rounds: int):
    sk = humocap.Skeleton.humanoid()
    cam = Camera.default(1920, 1080)
    pose = humocap.Pose.rest(sk).with_joint(sk, "l_elbow", [-60, 0, 0], degrees=True) \
        .with_joint(sk, "r_shoulder", [-30, 0, -20], degrees=True)
    uv = cam.project(world_points(sk, pose))
    base = fit_pose(sk, cam, uv, init=pose, flips="keep")
    moved = uv.copy()
    moved[sk.index("l_wrist")] += [15.0, -10.0]

    from humocap.fit import _setup
    from humocap.fit._model import model_for, project
    model = model_for(sk)
    lim = anatomical_limits(sk)
    st0 = _setup.state_from_pose(model, base.pose)
    idx = np.arange(model.n_points)
    prior = 0.1

    def residuals(x):
        t = x[:3][None]
        q = _quat.multiply(_quat.from_rotvec(x[3:6]), st0.q[0])[None]
        e = st0.e.copy()
        e[0, 1:] = x[6:].reshape(-1, 3)
        P, Wr, _ = model.fk(t, q, e)
        r = project(cam, model.points(P, Wr, idx))[0][0] - moved
        return np.concatenate([r.ravel(), prior * (x[:3] - st0.t[0]), prior * x[3:6],
                               prior * (x[6:] - st0.e[0, 1:].ravel())])

    x0 = np.concatenate([st0.t[0], np.zeros(3), st0.e[0, 1:].ravel()])
    lo = np.concatenate([np.full(6, -np.inf), np.minimum(lim[1:, :, 0].ravel(), x0[6:])])
    hi = np.concatenate([np.full(6, np.inf), np.maximum(lim[1:, :, 1].ravel(), x0[6:])])
    ours, theirs = [], []
    r_ours = r_theirs = None
    for _ in range(rounds):
        t = time.perf_counter()
        r_ours = fit_pose(sk, cam, moved, init=base.pose, flips="keep", tol=1e-3)
        ours.append(time.perf_counter() - t)
        t = time.perf_counter()
        r_theirs = least_squares(residuals, x0, bounds=(lo, hi), method="trf")
        theirs.append(time.perf_counter() - t)
    rms_theirs = float(np.sqrt(np.mean(np.sum(residuals(r_theirs.x)[:2 * len(idx)].reshape(-1, 2) ** 2, -1))))
    return np.array(ours), np.array(theirs), r_ours, rms_theirs, r_theirs.nfev


def real_frames(quick: bool):
    """MediaPipe landmarks of the street clip (20 frames) and COCO ground truth, from the rest pose."""
    import json

    from humocap.fit.landmarks import targets_from_coco, targets_from_mediapipe
    sk = humocap.Skeleton.humanoid()
    data = json.loads((DATA / "video" / "openpose_examples_media_video_mediapipe.json").read_text())
    cam = Camera.default(1280, 720)
    frames = np.linspace(0, len(data["frames"]) - 1, 5 if quick else 20).astype(int)
    mp = []
    for f in frames:
        tg = targets_from_mediapipe(data["landmark_names"], data["frames"][f], camera=cam)
        t = time.perf_counter()
        r = fit_pose(sk, cam, tg)
        mp.append((int(f), len(tg), r.rms_px, time.perf_counter() - t))
    coco = json.loads((DATA / "images" / "coco_gt" / "test_coco.json").read_text())
    names = coco["categories"][0]["keypoints"]
    images = {im["id"]: im for im in coco["images"]}
    cc = []
    for ann in coco["annotations"]:
        im = images[ann["image_id"]]
        c = Camera.default(im["width"], im["height"])
        tg = targets_from_coco(names, ann["keypoints"], camera=c)
        if len(tg) < 10:
            continue
        r = fit_pose(sk, c, tg)
        cc.append((im["file_name"], len(tg), r.rms_px))
    return mp, cc


def real_tables(mp, cc, failed):
    rms = np.array([m[2] for m in mp])
    out = ["**Real frames**, from the rest pose (`init=None`, four headings, automatic flips), "
           "`Camera.default` (60° lens) for the image size:", "",
           f"- street clip, MediaPipe Pose landmarks mapped to joints and sites "
           f"(`humocap.fit.landmarks`), {len(mp)} frames, {int(np.median([m[1] for m in mp]))} targets (median): "
           f"RMS median {np.median(rms):.2f} px, max {rms.max():.2f} px, "
           f"{np.sum(rms <= 6)}/{len(rms)} frames ≤ 6 px; fit time median {np.median([m[3] for m in mp]):.2f} s",
           f"  (per frame: {', '.join(f'{m[0]}: {m[2]:.1f}' for m in mp)})"]
    crms = np.array([c[2] for c in cc])
    out += [f"- COCO ground truth (mmpose test images), {len(cc)} people with ≥ 10 labelled keypoints: "
            f"RMS median {np.median(crms):.2f} px, max {crms.max():.2f} px", ""]
    if rms.max() > 6:
        failed.append(f"street clip: {np.sum(rms > 6)} frames above 6 px RMS (max {rms.max():.2f})")
    if crms.max() > 6:
        failed.append(f"COCO: max RMS {crms.max():.2f} px > 6")
    return out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--write", action="store_true")
    ap.add_argument("--skip-oracle", action="store_true")
    ap.add_argument("--frames", type=int, default=20, help="oracle frames per clip (--quick: 3)")
    ap.add_argument("--ranking-only", action="store_true",
                    help="only the flip ranking and the auto-flip fit of the oracle (σ = 2 px, joints+sites; the "
                         "same sample), printed, never written")
    ap.add_argument("--baseline", default=None,
                    help="another humocap checkout (a directory for PYTHONPATH, e.g. /work/main) whose drag "
                         "update and forward kinematics are timed side by side with this one")
    args = ap.parse_args()
    failed: list[str] = []
    if args.ranking_only:
        t0 = time.perf_counter()
        rows, ranking, _ = oracle(3 if args.quick else args.frames, ranking_only=True)
        print("\n".join(ranking_lines(ranking, failed)))
        for kind in ("true flips", "auto flips"):
            pa = [r[6] for r in rows if r[3] == kind]
            print(f"σ = 2 px, joints+sites, {kind}: median PA-MPJPE {np.median(pa):.1f} mm over {len(pa)} frames "
                  f"(mean {np.mean(pa):.1f})")
        print(f"ranking run time {(time.perf_counter() - t0) / 60:.1f} min; load average "
              f"{open('/proc/loadavg').read().split()[0]}; failed: {failed or 'none'}")
        return
    load = open("/proc/loadavg").read().split()[0]
    body = [f"{time.strftime('%Y-%m-%d %H:%M')}; {machine_info(f'numpy {np.__version__}, scipy {scipy.__version__}')}; "
            f"load average {load} at the start (a shared machine: timings scale with it)", ""]
    timing = side_by_side(args.baseline, 5 if args.quick else 8, blocks=2 if args.quick else 12)
    ours, theirs, r_ours, rms_theirs, nfev = drag_speed(2 if args.quick else 5)
    load_after = open("/proc/loadavg").read().split()[0]
    mine = timing["ours"]
    med = np.median(mine["drag"]) * 1000
    base = timing.get("baseline")
    body += ["**Drag update** (warm start, one target moved 15 px, 28 targets, `flips=\"keep\"`, tol 1e-3) and "
             "**forward kinematics** of 1400 frames (`humocap.forward_kinematics`, positions and transforms); "
             f"this checkout{' and the baseline `' + args.baseline + '`' if base else ''} timed in alternating "
             f"child processes ({len(mine['drag'])} rounds each, in {len(timing['pair_ratios']['drag']) if base else 1}"
             f" blocks), load average {load} before, {load_after} after", "",
             "| contender | median ms | p90 ms | CPU median ms | RMS px | iterations |", "|---|---|---|---|---|---|"]

    def row(label, t):
        return (f"| {label} | {np.median(t['drag']) * 1000:.1f} | {np.percentile(t['drag'], 90) * 1000:.1f} | "
                f"{np.median(t['drag_cpu']) * 1000:.1f} | {t['rms']:.2f} | {t['iterations']} |")

    body.append(row("drag: `fit_pose` (LM, analytic Jacobian), this checkout", mine))
    if base:
        body.append(row("drag: `fit_pose`, baseline", base))
    if len(mine["session"]):
        body.append(f"| drag: `DragFit.move` (the same update, problem kept between moves), this checkout | "
                    f"{np.median(mine['session']) * 1000:.1f} | {np.percentile(mine['session'], 90) * 1000:.1f} | | "
                    f"{mine['rms']:.2f} | |")
    body.append(f"| drag: scipy `least_squares` (trf, numeric Jacobian, {nfev} evaluations; {len(theirs)} rounds "
                f"in this process) | {np.median(theirs) * 1000:.1f} | {np.percentile(theirs, 90) * 1000:.1f} | | "
                f"{rms_theirs:.2f} | |")
    for label, t in (("this checkout", mine), ("baseline", base)):
        if t:
            body.append(f"| forward kinematics, 1400 frames, {label} | {np.median(t['fk']) * 1000:.2f} | "
                        f"{np.percentile(t['fk'], 90) * 1000:.2f} | {np.median(t['fk_cpu']) * 1000:.2f} | | |")
    body.append("")
    fk_med = np.median(mine["fk"]) * 1000
    lines = [f"drag update median {med:.1f} ms: target ≤ 20 ms (goal 10 ms): {'PASS' if med <= 20 else 'FAIL'}"
             + (f"; baseline / this checkout {np.median(base['drag']) / np.median(mine['drag']):.2f}× "
                f"(CPU {np.median(base['drag_cpu']) / np.median(mine['drag_cpu']):.2f}×; per pair of adjacent "
                f"blocks {_spread(timing['pair_ratios']['drag'])})" if base else "")
             + f"; scipy / this checkout {np.median(theirs) / np.median(mine['drag']):.0f}×",
             f"forward kinematics, 1400 frames: median {fk_med:.2f} ms (CPU {np.median(mine['fk_cpu']) * 1000:.2f} ms)"
             + (f"; baseline / this checkout {np.median(base['fk']) / np.median(mine['fk']):.2f}× "
                f"(CPU {np.median(base['fk_cpu']) / np.median(mine['fk_cpu']):.2f}×; per pair of adjacent "
                f"blocks {_spread(timing['pair_ratios']['fk'])})" if base else "")
             + f": target ≤ 2 ms: {'PASS' if fk_med <= 2 else 'FAIL'}"]
    body += ["- " + x for x in lines] + [""]
    if med > 20:
        failed.append(f"drag update median {med:.1f} ms > 20 ms")
    if fk_med > 2:
        failed.append(f"forward kinematics of 1400 frames: median {fk_med:.2f} ms > 2 ms")
    mp, cc = real_frames(args.quick)
    body += real_tables(mp, cc, failed)
    if not args.skip_oracle:
        t0 = time.perf_counter()
        rows, ranking, widened = oracle(3 if args.quick else args.frames)
        body += oracle_tables(rows, ranking, widened, failed)
        body += [f"Oracle run time: {(time.perf_counter() - t0) / 60:.1f} min (load average "
                 f"{open('/proc/loadavg').read().split()[0]} at its end).", ""]
    publish("## Assisted posing: 2D-target fit (bench_fit.py)", body, failed, args.write)


def oracle_tables(rows, ranking, widened, failed):
    import collections
    out = [f"**Synthetic oracle**: {len(set(r[0] for r in rows))} clips, "
           f"{sum(1 for r in rows if r[1] == 0 and r[2] == 'joints' and r[3] == 'true flips')} frames; "
           f"limits widened to admit the truth on {np.mean(widened) * 100:.0f} % of frames. "
           "Medians over frames; noise floor = the solver started at the truth.", "",
           "| σ px | targets | start | RMS px | MPJPE mm | PA-MPJPE mm | floor RMS px | floor MPJPE mm "
           "| floor PA-MPJPE mm | PA / floor |",
           "|---|---|---|---|---|---|---|---|---|---|"]
    group = collections.defaultdict(list)
    for r in rows:
        group[(r[1], r[2], r[3])].append(r[4:])
    for sigma in (0.0, 2.0, 5.0):
        for label in ("joints", "joints+sites"):
            floor = np.median(np.array(group[(sigma, label, "noise floor")]), axis=0)
            for kind in ("true flips", "auto flips"):
                if (sigma, label, kind) not in group:
                    continue
                m = np.median(np.array(group[(sigma, label, kind)]), axis=0)
                ratio = m[2] / floor[2] if floor[2] > 0.5 else float("nan")
                out.append(f"| {sigma:g} | {label} | {kind} | {m[0]:.2f} | {m[1]:.1f} | {m[2]:.1f} | {floor[0]:.2f} | "
                           f"{floor[1]:.1f} | {floor[2]:.1f} | {'–' if np.isnan(ratio) else f'{ratio:.2f}'} |")
                if sigma == 0 and kind == "true flips" and m[1] >= 1.0:
                    failed.append(f"σ=0 true flips ({label}): MPJPE {m[1]:.2f} mm ≥ 1 mm")
                if sigma == 2 and kind == "true flips":
                    if m[0] > 2.5:
                        failed.append(f"σ=2 ({label}): RMS {m[0]:.2f} px > 2.5")
                    if m[2] > 30 or ratio > 1.25:
                        failed.append(f"σ=2 ({label}): PA-MPJPE {m[2]:.1f} mm (floor {floor[2]:.1f}, ×{ratio:.2f}); "
                                      "target ≤ 30 mm and ≤ 1.25× floor")
                if sigma == 2 and kind == "auto flips" and m[2] > 40:
                    failed.append(f"σ=2 auto flips: PA-MPJPE {m[2]:.1f} mm > 40")
    out.append("")
    out.append("Per clip, σ = 2 px, joints+sites (median PA-MPJPE mm: true flips / noise floor / auto flips):")
    out.append("")
    for clip in sorted(set(r[0] for r in rows)):
        vals = []
        for kind in ("true flips", "noise floor", "auto flips"):
            v = [r[6] for r in rows if r[0] == clip and r[1] == 2.0 and r[2] == "joints+sites" and r[3] == kind]
            vals.append(f"{np.median(v):.1f}" if v else "–")
        out.append(f"- {clip}: {' / '.join(vals)}")
    out.append("")
    out += ranking_lines(ranking, failed)
    return out


def ranking_lines(ranking, failed):
    """The flip-ranking figure per gap and cue; the target is checked on the in-between cue
    (the neighbours' times given) at the first gap, pooled over the fits on the true branch
    and on the other branch (:func:`flip_ranking`): whichever branch the fit landed on; the
    mean cue is shown beside it on the same limbs."""
    out = []
    for gap_s in RANK_GAPS_S + (RANK_GAP_KEYS,):
        for cue in RANK_CUES + (OTHER_CUE,):
            rk = [(c, d) for g, k, c, d in ranking if g == gap_s and k == cue]
            if not rk:
                continue
            distinct = [c for c, d in rk if d]
            share = np.mean(distinct) * 100 if distinct else float("nan")
            how = {"in-between": "the in-between at the key's time (`neighbour_times`)",
                   "mean": "the neighbours' mean directions (no times)",
                   OTHER_CUE: "the in-between, each limb ranked from a fit on its other branch"}[cue]
            spacing = f"±{gap_s}" if isinstance(gap_s, str) else f"±{gap_s} s"
            out.append(f"**Flip ranking** with neighbouring keys {spacing}, compared with {how}: true branch "
                       f"first on {share:.1f} % of {len(distinct)} limbs whose branches differ by > 30 mm"
                       + (f" ({np.mean([c for c, _ in rk]) * 100:.1f} % of all {len(rk)})" if cue != OTHER_CUE
                          else "") + ".")
            out.append("")
    first = RANK_GAPS_S[0]
    both = [c for g, k, c, d in ranking if g == first and k in ("in-between", OTHER_CUE) and d]
    if both:
        share = np.mean(both) * 100
        out.append(f"**Flip ranking, checked** (±{first} s, the in-between; from the true branch and from the other "
                   f"branch pooled): true branch first on {share:.1f} % of {len(both)}; target ≥ 95 %: "
                   f"{'PASS' if share >= 95 else 'FAIL'}.")
        out.append("")
    if not both or np.mean(both) * 100 < 95:
        failed.append(f"flip ranking (±{first} s, both starts) {np.mean(both) * 100 if both else float('nan'):.1f} % "
                      "< 95 %")
    return out


if __name__ == "__main__":
    main()
