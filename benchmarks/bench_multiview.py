"""Benchmark: one pose fitted on several calibrated cameras (``humocap.fit.fit_pose`` with views,
``humocap.fit.views``), on a synthetic oracle and on the four-camera clip.

**Synthetic.**  Every clip in ``../shared/data/bvh`` retargeted onto the humanoid
(``benchmarks/clips.py``, as ``bench_fit.py`` does); ``--frames`` frames each, evenly
spaced.  Per frame 2, 3 or 4 random calibrated cameras around the subject: 1920×1080, fx
uniform 1000–1500 px, fy within ±1 % of it, principal point within ±20 px of the centre,
OpenCV distortion k1 ∈ [−0.25, 0.05], k2 ∈ [−0.05, 0.1], p1, p2 ∈ [−1e-3, 1e-3], k3 ∈
[−0.02, 0.02], 3–6 m from the root at random headings at least 30° apart, 0.5–2.5 m high,
looking at the root (redrawn until every point is inside every image).  The truth's 28
joints and sites are projected through each lens and Gaussian noise σ = 2 px per axis is
added.  The fit starts from the rest pose (``init=None``) with the anatomical limits
widened to admit the truth.  Three cases:

* **clean**: the cameras as they are;
* **swap**: one view's left and right labels exchanged (every l_/r_ pair);
* **camera 10 cm off**: the fit is given one camera moved 10 cm in a random direction.

Metrics per frame: each view's mean reprojection error (px, in that camera's distorted
image) against its noisy targets (the correct labels in the swap case) and against the
noise-free projections; PA-MPJPE over the 16 joints (mm; similarity Procrustes); the mean
over the 15 joints below the root of the angle between the fitted and the true local
rotation (degrees, reported, not judged: the split of a twist between neighbouring joints,
e.g. shoulder and elbow, moves no point, so no image shows it) and the **joint angle**,
the angle at each joint between its two segments (three points: every joint below the
root with segments longer than 2 cm), its mean absolute error in degrees.  Medians over
frames.  The pixel figure is judged against the noise-free projections: a 2D Gaussian of
σ = 2 px per axis is 2.5 px from its mean on average, so the error against the noisy
targets is bounded below by about ``2.5 sqrt(1 - 48 / (2 · 28 · V))`` (the fit absorbs 48
of the 56 V numbers), 1.9 px for 2 views and 2.2 px for 4, whatever the solver does.

**Four-camera clip** (``../shared/data/video/pose2sim_single_person``, Qualisys
calibration, ``humocap.rig.Rig``): BlazePose's landmarks in every view (``Rig.track``,
cached in ``--cache``), triangulated (``humocap.triangulation.triangulate_landmarks``) as
the reference; one key (``--key``) fitted on cam01 alone, cam01 + cam03 and all four,
from the rest pose, targets the landmarks of each view weighted by visibility.  PA-MPJPE
against the triangulated points, RMS px per view (of every view, fitted or not).

**Speed.**  One drag update on 4 views (``MultiViewDragFit.move``, 28 targets per view,
one target moved 15 px, warm start), median over rounds.

Run:  PYTHONPATH=. python benchmarks/bench_multiview.py [--quick] [--frames N] [--skip-clip] [--write]
"""

from __future__ import annotations

import argparse
import sys
import time
import warnings
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from clips import DATA, H, W, clip_limits, mocap_paths, retargeted, truth_pose, world_points  # noqa: E402
from results import machine_info, publish  # noqa: E402

import humocap  # noqa: E402
from humocap.camera import Camera  # noqa: E402
from humocap.fit import MultiViewDragFit, fit_pose  # noqa: E402
from humocap.metrics import pa_mpjpe  # noqa: E402

SIGMA = 2.0
HEADING = "## Several views: one pose on 2–4 calibrated cameras (bench_multiview.py)"
CLIP = DATA / "video" / "pose2sim_single_person"


def random_rig(rng, root: np.ndarray, points: np.ndarray, n: int) -> list[Camera]:
    """``n`` distorted cameras around ``root`` that see every point (see the module doc)."""
    for _ in range(1000):
        yaws = rng.uniform(0, 2 * np.pi, n)
        gaps = np.abs((yaws[:, None] - yaws[None] + np.pi) % (2 * np.pi) - np.pi) + np.eye(n) * 9
        if gaps.min() < np.radians(30):
            continue
        cams = []
        for yaw in yaws:
            f = rng.uniform(1000, 1500)
            d = rng.uniform(3.0, 6.0)
            eye = np.array([root[0] + d * np.sin(yaw), rng.uniform(0.5, 2.5), root[2] + d * np.cos(yaw)])
            dist = [rng.uniform(-0.25, 0.05), rng.uniform(-0.05, 0.1), rng.uniform(-1e-3, 1e-3),
                    rng.uniform(-1e-3, 1e-3), rng.uniform(-0.02, 0.02)]
            cam = Camera(W, H, f, (W - 1) / 2 + rng.uniform(-20, 20), (H - 1) / 2 + rng.uniform(-20, 20),
                         focal_y=f * rng.uniform(0.99, 1.01), distortion=dist).look_at(eye, root)
            uv = cam.project(points)
            if not (np.all(np.isfinite(uv)) and np.all((uv > 8) & (uv < [W - 9, H - 9]))):
                break
            cams.append(cam)
        else:
            return cams
    raise RuntimeError("no rig sees the whole body")


def swapped_labels(names, uv: np.ndarray) -> np.ndarray:
    out = uv.copy()
    for i, n in enumerate(names):
        if n.startswith("l_") and "r_" + n[2:] in names:
            j = names.index("r_" + n[2:])
            out[[i, j]] = uv[[j, i]]
    return out


def moved(cam: Camera, rng, metres: float = 0.1) -> Camera:
    """The camera with its centre moved ``metres`` in a random direction (same orientation)."""
    step = rng.normal(size=3)
    step *= metres / np.linalg.norm(step)
    return cam.with_pose(cam.rotation, cam.translation - cam.rotation @ step)


def angle_triples(sk) -> list[tuple[int, int, int]]:
    """(parent point, joint, child point) of every joint below the root whose two segments
    are longer than 2 cm: the joint angle is the angle at the joint between them."""
    P = world_points(sk, humocap.Pose.rest(sk))
    carrier = list(range(len(sk))) + list(np.asarray(sk.site_joints))
    out = []
    for j in range(1, len(sk)):
        p = sk.parents[j]
        kids = [c for c in range(len(sk)) if sk.parents[c] == j] + \
               [len(sk) + i for i in range(len(sk.site_names)) if carrier[len(sk) + i] == j]
        for c in kids:
            if np.linalg.norm(P[p] - P[j]) > 0.02 and np.linalg.norm(P[c] - P[j]) > 0.02:
                out.append((p, j, c))
    return out


def joint_angles(X: np.ndarray, triples) -> np.ndarray:
    a = np.array([X[p] - X[j] for p, j, _ in triples])
    b = np.array([X[c] - X[j] for _, j, c in triples])
    cos = np.sum(a * b, -1) / np.linalg.norm(a, axis=-1) / np.linalg.norm(b, axis=-1)
    return np.degrees(np.arccos(np.clip(cos, -1, 1)))


def rotation_deg(a, b) -> float:
    """Mean geodesic angle (degrees) between two poses' local rotations below the root (the
    splits of a twist between neighbouring joints included, which no point shows)."""
    dots = np.abs(np.sum(a.rotations[1:] * b.rotations[1:], axis=-1)).clip(0, 1)
    return float(np.degrees(np.mean(2 * np.arccos(dots))))


def synthetic(frames_per_clip: int, seed: int = 12):
    """Rows (case, n_views, clip, frame, max view mean px vs targets, vs truth, PA-MPJPE mm,
    angle deg, swap found, seconds)."""
    rng = np.random.default_rng(seed)
    rows = []
    sk = None
    for path in mocap_paths():
        motion = retargeted(path)
        sk = motion.skeleton
        n = len(motion.root_positions)
        frames = np.linspace(0.1 * n, 0.9 * n, frames_per_clip).astype(int)
        truths = [truth_pose(motion, int(f)) for f in frames]
        lim, _ = clip_limits(sk, truths)
        names = sk.point_names
        triples = angle_triples(sk)
        for f, truth in zip(frames, truths):
            X = world_points(sk, truth)
            for V in (2, 3, 4):
                cams = random_rig(rng, truth.root_position, X, V)
                clean = [c.project(X) for c in cams]
                noisy = [u + rng.normal(scale=SIGMA, size=u.shape) for u in clean]
                for case in ("clean", "swap", "camera 10 cm off"):
                    k = int(rng.integers(V))
                    given_cams, given_uv = list(cams), list(noisy)
                    if case == "swap":
                        given_uv[k] = swapped_labels(names, noisy[k])
                    elif case == "camera 10 cm off":
                        given_cams[k] = moved(cams[k], rng)
                    views = {f"c{i}": (c, u) for i, (c, u) in enumerate(zip(given_cams, given_uv))}
                    t = time.perf_counter()
                    with warnings.catch_warnings():
                        warnings.simplefilter("ignore")
                        r = fit_pose(sk, views, limits=lim)
                    dt = time.perf_counter() - t
                    Y = world_points(sk, r.pose)
                    vs_t = max(float(np.mean(np.linalg.norm(c.project(Y) - u, axis=-1)))
                               for c, u in zip(cams, noisy))
                    vs_truth = max(float(np.mean(np.linalg.norm(c.project(Y) - u, axis=-1)))
                                   for c, u in zip(cams, clean))
                    found = (f"c{k}" in r.swapped) if case == "swap" else (not r.swapped)
                    ang = float(np.mean(np.abs(joint_angles(Y, triples) - joint_angles(X, triples))))
                    rows.append((case, V, path.stem, int(f), vs_t, vs_truth, pa_mpjpe(Y[:16], X[:16]) * 1000,
                                 ang, found, dt, rotation_deg(r.pose, truth), f"c{k}" in r.adjusted,
                                 bool(r.adjusted)))
        print(f"  {path.stem}: {len(rows)} fits so far", flush=True)
    return rows


def synthetic_lines(rows, failed: list[str]) -> list[str]:
    out = ["| case | views | frames | worst view's mean px vs targets: median (p90) | vs noise-free | "
           "PA-MPJPE mm: median (p90) | joint angle error °: median (p90) | labels right | camera re-posed | "
           "local rotations ° | s per fit | verdict (px vs noise-free / PA / angle) |",
           "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for case in ("clean", "swap", "camera 10 cm off"):
        for V in (2, 3, 4):
            sel = [r for r in rows if r[0] == case and r[1] == V]
            if not sel:
                continue
            a = np.array([r[4:8] for r in sel])
            med = np.median(a, axis=0)
            p90 = np.percentile(a, 90, axis=0)
            checks = (("px vs noise-free", med[1], 2.0, "px"), ("PA-MPJPE", med[2], 10.0, "mm"),
                      ("joint angle", med[3], 2.0, "°"))
            verdict = " / ".join("PASS" if v <= lim else "FAIL" for _, v, lim, _ in checks)
            for name, v, lim, unit in checks:
                if v > lim:
                    failed.append(f"synthetic {case}, {V} views: median {name} {v:.2f} {unit} > {lim:g} {unit}")
            labels = np.mean([r[8] for r in sel]) * 100
            if case == "camera 10 cm off":
                moved_ = f"{np.mean([r[11] for r in sel]) * 100:.0f} % (the moved one)"
            else:
                moved_ = f"{np.mean([r[12] for r in sel]) * 100:.0f} %"
            out.append(f"| {case} | {V} | {len(sel)} | {med[0]:.2f} ({p90[0]:.2f}) | {med[1]:.2f} ({p90[1]:.2f}) | "
                       f"{med[2]:.1f} ({p90[2]:.1f}) | {med[3]:.2f} ({p90[3]:.2f}) | {labels:.0f} % | {moved_} | "
                       f"{np.median([r[10] for r in sel]):.1f} | {np.median([r[9] for r in sel]):.2f} | {verdict} |")
    return out


def drag_speed(rounds: int) -> tuple[np.ndarray, float]:
    """Median-ready timings (s) of one 4-view drag update, and its last RMS."""
    rng = np.random.default_rng(5)
    sk = humocap.Skeleton.humanoid()
    pose = humocap.Pose.rest(sk).with_joint(sk, "l_elbow", [-60, 0, 0], degrees=True) \
        .with_joint(sk, "r_shoulder", [-30, 0, -20], degrees=True)
    X = world_points(sk, pose)
    cams = random_rig(rng, pose.root_position, X, 4)
    views = {f"c{i}": (c, c.project(X)) for i, c in enumerate(cams)}
    wrist = sk.point_names.index("l_wrist")
    times, cpu, rms = [], [], float("nan")
    d = MultiViewDragFit(sk, views, init=pose)
    d.move("c0", "l_wrist", views["c0"][1][wrist] + [3.0, -2.0])      # warm: caches
    for _ in range(rounds):
        d = MultiViewDragFit(sk, views, init=pose)
        t, c = time.perf_counter(), time.process_time()
        r = d.move("c0", "l_wrist", views["c0"][1][wrist] + [15.0, -10.0])
        times.append(time.perf_counter() - t)
        cpu.append(time.process_time() - c)
        rms = r.rms_px
    return np.array(times), np.array(cpu), rms


def clip_landmarks(rig, cache: Path) -> dict[str, np.ndarray]:
    """BlazePose's landmarks of every view (``Rig.track``), kept in ``cache`` between runs."""
    if cache.exists():
        with np.load(cache) as z:
            if sorted(z.files) == sorted(rig.names):
                return {n: z[n] for n in rig.names}
    out = rig.track()
    np.savez(cache, **out)
    return out


def key_views(cameras, landmarks, frame: int, names) -> dict:
    """name → (camera, targets, weights) of one frame: the mapped landmarks with visibility
    ≥ 0.5 (as ``targets_from_mediapipe``), weighted by visibility."""
    from humocap.detect import LANDMARK_NAMES
    from humocap.fit.landmarks import MEDIAPIPE_TO_HANIM
    out = {}
    for n in names:
        rows = landmarks[n][frame]
        tg, w = {}, {}
        for lm, point in MEDIAPIPE_TO_HANIM.items():
            u, v, vis = rows[LANDMARK_NAMES.index(lm)]
            cam = cameras[n]
            if np.isfinite(u) and vis >= 0.5 and -0.5 <= u <= cam.width - 0.5 and -0.5 <= v <= cam.height - 0.5:
                tg[point], w[point] = (float(u), float(v)), float(vis)
        out[n] = (cameras[n], tg, w)
    return out


def clip_fits(keys, cache: Path):
    """The four-camera clip: per key and subset, (key, subset, PA-MPJPE mm, RMS px per view,
    seconds); and the triangulation's median reprojection px."""
    from humocap import calibration
    from humocap.detect import LANDMARK_NAMES
    from humocap.fit.landmarks import MEDIAPIPE_TO_HANIM
    from humocap.rig import Rig
    from humocap.triangulation import triangulate_landmarks
    names = ["cam01", "cam02", "cam03", "cam04"]
    rig = Rig(CLIP / "Calib.qca.txt", {n: CLIP / f"{n}.mp4" for n in names}, fit="letterbox")
    try:
        cameras = calibration.y_up(rig.cameras)
        landmarks = clip_landmarks(rig, cache)
    finally:
        rig.close()
    markers = triangulate_landmarks(cameras, landmarks, LANDMARK_NAMES, MEDIAPIPE_TO_HANIM)
    sk = markers.humanoid()
    at = [sk.point_names.index(n) for n in markers.names]
    used = markers.triangulation.used
    rows = []
    for key in keys:
        views = key_views(cameras, landmarks, key, names)
        ref = markers.points[key]
        ok = np.all(np.isfinite(ref), axis=-1)
        for subset in (["cam01"], ["cam01", "cam03"], names):
            t = time.perf_counter()
            r = fit_pose(sk, {n: views[n] for n in subset})
            dt = time.perf_counter() - t
            Y = world_points(sk, r.pose)
            rms, rms_used = {}, {}
            for n in names:
                cam, tg, _ = views[n]
                idx = [sk.point_names.index(p) for p in tg]
                if n in r.residuals_by_view and n not in r.adjusted:   # against the labels it kept (a swap undone)
                    e2 = r.residuals_by_view[n][idx] ** 2
                else:
                    e2 = np.sum((cam.project(Y[idx]) - np.array(list(tg.values()))) ** 2, -1)
                rms[n] = float(np.sqrt(np.mean(e2)))
                kept = np.array([bool(used[n][key, markers.names.index(p)]) for p in tg])
                rms_used[n] = float(np.sqrt(np.mean(e2[kept]))) if kept.any() else float("nan")
            rms = {n: (rms[n], rms_used[n]) for n in names}
            rows.append((key, "+".join(subset) if len(subset) < 4 else "all four",
                         pa_mpjpe(Y[at][ok], ref[ok]) * 1000, rms, dt, dict(r.swapped), list(r.adjusted)))
    return rows, markers.triangulation.median_px(), sk.height


def clip_lines(keys, cache: Path, failed: list[str]) -> list[str]:
    rows, tri_px, height = clip_fits(keys, cache)
    names = ["cam01", "cam02", "cam03", "cam04"]
    out = [f"**Four-camera clip** (Pose2Sim's single-person take, Qualisys calibration, BlazePose in every view; "
           f"reference: the triangulated detections, median reprojection {tri_px:.1f} px). The humanoid sized to "
           f"the triangulated points (`Markers.humanoid`: {height:.2f} m, segment scales by least squares); each "
           "key fitted from the rest pose on the views named, targets the mapped landmarks of visibility ≥ 0.5 "
           "weighted by it. RMS px in every view, fitted or not: over all of that view's targets / over those the "
           "triangulation used (the points Pose2Sim's 15 px rule kept in that view); a fitted view against the "
           "labels the fit kept (a left/right swap undone) and in its calibrated camera.", "",
           "| key | fitted on | PA-MPJPE mm vs triangulated | " + " | ".join(f"{n} RMS px" for n in names)
           + " | s | labels exchanged / camera re-posed |",
           "|---|---|---|" + "---|" * len(names) + "---|---|"]
    for key, subset, pa, rms, dt, sw, adj in rows:
        notes = ", ".join([f"{k}: {v}" for k, v in sw.items()] + [f"{k} re-posed" for k in adj]) or "–"
        out.append(f"| {key} | {subset} | {pa:.1f} | " + " | ".join(f"{rms[n][0]:.1f} / {rms[n][1]:.1f}" for n in names)
                   + f" | {dt:.2f} | {notes} |")
    for sub in ("cam01", "cam01+cam03", "all four"):
        sel = [r for r in rows if r[1] == sub]
        out.append(f"| median | {sub} | {np.median([r[2] for r in sel]):.1f} | "
                   + " | ".join(f"{np.median([r[3][n][0] for r in sel]):.1f} / "
                                f"{np.median([r[3][n][1] for r in sel]):.1f}" for n in names) + " | | |")
    four = [r for r in rows if r[1] == "all four"]
    worst = max(max(v[0] for v in r[3].values()) for r in four)
    worst_used = max(max(v[1] for v in r[3].values()) for r in four)
    out += ["", f"A key fitted on four views reprojects to ≤ 15 px RMS in each view: worst view over every key "
                f"{worst:.1f} px over all targets — {'PASS' if worst <= 15 else 'FAIL'}; {worst_used:.1f} px over "
                f"the points the triangulation kept — {'PASS' if worst_used <= 15 else 'FAIL'}.", ""]
    if worst > 15:
        failed.append(f"four-camera clip: a four-view key reprojects to {worst:.1f} px RMS in one view (> 15 px; "
                      f"{worst_used:.1f} px over the triangulation's points)")
    return out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--write", action="store_true")
    ap.add_argument("--frames", type=int, default=5, help="synthetic frames per clip (--quick: 1)")
    ap.add_argument("--skip-clip", action="store_true")
    ap.add_argument("--keys", default="20,50,80", help="the four-camera clip's frames to fit (comma-separated)")
    ap.add_argument("--cache", default="/tmp/humocap_pose2sim_landmarks.npz",
                    help="where the clip's BlazePose landmarks are kept between runs")
    args = ap.parse_args()
    failed: list[str] = []
    load = open("/proc/loadavg").read().split()[0]
    body = [f"{time.strftime('%Y-%m-%d %H:%M')}; {machine_info(f'numpy {np.__version__}')}; load average {load} "
            "at the start (a shared machine: timings scale with it)", ""]
    times, cpu, rms = drag_speed(10 if args.quick else 40)
    med = np.median(times) * 1000
    load_after = open("/proc/loadavg").read().split()[0]
    body += [f"**Drag update on 4 views** (`MultiViewDragFit.move`, 28 targets a view, distorted cameras, one "
             f"target moved 15 px, warm start, tol 1e-3): median {med:.1f} ms wall, p90 "
             f"{np.percentile(times, 90) * 1000:.1f} ms, CPU median {np.median(cpu) * 1000:.1f} ms (what the load "
             f"does not inflate; the process may use 2 threads) over {len(times)} rounds at load {load} → "
             f"{load_after} (RMS {rms:.2f} px over every view's targets). Target ≤ 30 ms: "
             f"{'PASS' if med <= 30 else 'FAIL'}.", ""]
    if med > 30:
        failed.append(f"4-view drag update median {med:.1f} ms > 30 ms")
    t0 = time.perf_counter()
    rows = synthetic(1 if args.quick else args.frames)
    body += [f"**Synthetic** ({len(rows)} fits in {(time.perf_counter() - t0) / 60:.1f} min): the shared BVH clips "
             "retargeted, random distorted cameras, σ = 2 px per axis, from the rest pose (`init=None`), labels "
             "chosen by the fit (`flips=\"auto\"`). Per frame the *worst* view's mean error; medians over frames. "
             "The error against the noisy targets cannot fall much below 1.9 px (2 views) – 2.2 px (4 views): "
             "that is the noise itself (see the script's doc), so the pixel verdict is on the noise-free "
             "projections, the solver's own error. Joint angle: the angle at each joint between its two "
             "segments; \"local rotations\": the angle between fitted and true local rotations, which includes "
             "twist splits between neighbouring joints that no point shows (not judged). \"labels right\": the "
             "swapped view was found (swap case) or no view was relabelled (the others); \"camera re-posed\": "
             "the fit re-estimated a camera (the moved one, in that case).", ""]
    body += synthetic_lines(rows, failed)
    body.append("")
    if not args.skip_clip:
        body += clip_lines([int(k) for k in args.keys.split(",")], Path(args.cache), failed)
    publish(HEADING, body, failed, args.write)


if __name__ == "__main__":
    main()
