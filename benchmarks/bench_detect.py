"""Benchmark: humocap.detect (BlazePose) on real data: agreement with MediaPipe, accuracy, speed.

**Street clip.**  ``../shared/data/video/openpose_examples_media_video.avi`` (1280×720, 205
frames) through :class:`humocap.detect.PoseTracker` with frames 1/30 s apart, as MediaPipe's
Python solution feeds them, against ``openpose_examples_media_video_mediapipe.json``
(MediaPipe 0.10.21's own output, ``model_complexity=1``): frames with a person, the median
distance per landmark over all frames, per landmark, and in three parts of the clip (the two
women overlap in frames 136–170).  The same with ``smooth=False`` (raw landmarks).

**COCO.**  ``../shared/data/images/coco_gt``: PCK@0.1 and @0.2 (share of labelled keypoints
within α × the longer side of the person's box) per annotated person, for the detector's own
choice (matched to the person it suits best; people it does not find count 0) and for the
person's box given (``detect_pose(image, box=...)``).

**Speed.**  Per frame of the clip at 1280×720, tracking (the landmark model on the previous
frame's region, smoothing on), medians over the frames after the first: wall time and the
process's CPU time, for the interpreter on 1 and 2 threads; and the stages (the crop's
resampling, the landmark model, the detector's whole stage).  The machine's load average is
printed beside them: on a shared machine, wall time measures the load as much as the code.

**Proposals in 3D.**  The four-camera clip (``../shared/data/video/pose2sim_single_person``):
the tracker in all four views, triangulated (:func:`humocap.triangulation.triangulate_landmarks`)
is the 3D reference.  :func:`humocap.detect.propose` on cam01's frames (every 5th) with the
world landmarks ranking the depth branches and without (the fit's own ranking), and with
the fit's drag prior (0.03) instead of :data:`~humocap.detect.propose.PROPOSAL_PRIOR`: the
share of limbs (thighs, shanks, upper arms, forearms, feet) on the reference's depth branch
(the end farther along its camera ray than the joint, or nearer; also over the limbs at
least 15° out of the image plane, where the branch is not a coin toss), PA-MPJPE (mm, the
20 mapped points, similarity-aligned) and the reprojection RMS.  The humanoid is sized
to the reference's limb lengths.  The reference shares cam01's detections with the
proposals (one of its four views).  Then the street clip's proposals (every 10th frame):
their reprojection RMS against the shared MediaPipe landmarks.

Run:  PYTHONPATH=. python benchmarks/bench_detect.py [--frames N] [--only proposals] [--write]
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import cv2
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from results import machine_info, publish  # noqa: E402

from humocap.detect import COCO_FROM_BLAZEPOSE, LANDMARK_NAMES, PoseTracker, detect_pose, detect_poses  # noqa: E402
from humocap.detect.blazepose import LANDMARK_SIZE, BlazePose  # noqa: E402
from humocap.metrics import pa_mpjpe  # noqa: E402
from humocap.video import VideoSource  # noqa: E402

DATA = Path(__file__).resolve().parents[2] / "shared" / "data"
CLIP = DATA / "video" / "openpose_examples_media_video.avi"
REFERENCE = DATA / "video" / "openpose_examples_media_video_mediapipe.json"
COCO = DATA / "images" / "coco_gt"
HEADING = "## Detector: BlazePose against MediaPipe 0.10.21, COCO PCK, speed (bench_detect.py)"
PROPOSALS_HEADING = "## Detector: proposals in 3D and on the street clip (bench_detect.py)"


def load() -> str:
    one, five, _ = os.getloadavg()
    return f"load average {one:.1f} (1 min), {five:.1f} (5 min) on {os.cpu_count()} CPUs"


def track(frames, pipeline, smooth=True):
    tracker = PoseTracker(fps=30.0, smooth=smooth, pipeline=pipeline)
    wall, cpu, poses = [], [], []
    for frame in frames:
        t, c = time.perf_counter(), time.process_time()
        poses.append(tracker(frame))
        wall.append(time.perf_counter() - t)
        cpu.append(time.process_time() - c)
    return tracker, poses, np.array(wall[1:]) * 1e3, np.array(cpu[1:]) * 1e3


def street(frames, reference, pipeline, body, failed):
    tracker, poses, _, _ = track(frames, pipeline)
    found = sum(p is not None for p in poses)
    ours = np.stack([p.landmarks if p is not None else np.full((33, 2), np.nan) for p in poses])
    err = np.linalg.norm(ours - reference[:, :, :2], axis=2)
    med = float(np.nanmedian(err))
    _, raw, _, _ = track(frames, pipeline, smooth=False)
    raw_found = sum(p is not None for p in raw)
    raw_xy = np.stack([p.landmarks if p is not None else np.full((33, 2), np.nan) for p in raw])
    raw_err = np.linalg.norm(raw_xy - reference[:, :, :2], axis=2)
    n = len(frames)
    parts = [(0, min(136, n)), (136, min(171, n)), (171, n)]
    body += ["### Street clip against MediaPipe 0.10.21's own output", "",
             "| | smoothing on | smoothing off |", "|---|---|---|",
             f"| frames with a person | {found}/{n} | {raw_found}/{n} |",
             f"| detector runs | {tracker.detections} | |",
             f"| median distance, all landmarks × frames | **{med:.2f} px** | {np.nanmedian(raw_err):.2f} px |"]
    for a, b in parts:
        if b > a:
            body.append(f"| … frames {a}–{b - 1} | {np.nanmedian(err[a:b]):.2f} px "
                        f"| {np.nanmedian(raw_err[a:b]):.2f} px |")
    body += ["", "Median per landmark (px, smoothing on):", "",
             "| landmark | px | landmark | px | landmark | px |", "|---|---|---|---|---|---|"]
    per = np.nanmedian(err, axis=0)
    cells = [f"{LANDMARK_NAMES[i].lower()} | {per[i]:.1f}" for i in range(33)]
    cells += [" | "] * (-len(cells) % 3)
    body += ["| " + " | ".join(cells[i:i + 3]) + " |" for i in range(0, len(cells), 3)]
    body.append("")
    if found < n:
        failed.append(f"street clip: a person in {found}/{n} frames (target all)")
    if med > 4.0:
        failed.append(f"street clip: median {med:.2f} px from MediaPipe's output (target <= 4)")


def pck(landmarks, annotation, alpha):
    truth = np.asarray(annotation["keypoints"], float).reshape(17, 3)
    lab = truth[:, 2] > 0
    e = np.linalg.norm(landmarks[list(COCO_FROM_BLAZEPOSE)] - truth[:, :2], axis=1)[lab]
    return float(np.mean(e <= alpha * max(annotation["bbox"][2], annotation["bbox"][3])))


def coco(body, failed):
    data = json.loads((COCO / "test_coco.json").read_text())
    body += ["### COCO photos (ground-truth keypoints)", "",
             "| photo | person (box px) | detector: PCK@0.1 | @0.2 | box given: PCK@0.1 | @0.2 |",
             "|---|---|---|---|---|---|"]
    for im in data["images"]:
        image = cv2.cvtColor(cv2.imread(str(COCO / im["file_name"])), cv2.COLOR_BGR2RGB)
        people = [a for a in data["annotations"] if a["image_id"] == im["id"] and a["num_keypoints"] > 0]
        poses = detect_poses(image)
        for a in people:
            x, y, w, h = a["bbox"]
            det = [max((pck(p.landmarks, a, al) for p in poses), default=0.0) for al in (0.1, 0.2)]
            given = detect_pose(image, box=(x, y, x + w, y + h))
            box = [pck(given.landmarks, a, al) if given is not None else 0.0 for al in (0.1, 0.2)]
            body.append(f"| {im['file_name']}{' (single person)' if len(people) == 1 else ''} | "
                        f"{w:.0f}×{h:.0f} at ({x:.0f}, {y:.0f}) | {det[0]:.2f} | {det[1]:.2f} "
                        f"| {box[0]:.2f} | {box[1]:.2f} |")
            if len(people) == 1 and det[1] < 0.9:
                failed.append(f"COCO {im['file_name']}: single person PCK@0.2 {det[1]:.2f} (target >= 0.9)")
    body.append("")


def speed(frames, body, failed):
    body += ["### Speed per frame at 1280×720 (tracking; medians over the frames after the first)", "",
             "| interpreter threads | wall ms | CPU ms (process) | load while measured |", "|---|---|---|---|"]
    best = None
    for threads in (1, 2):
        pipeline = BlazePose(num_threads=threads)
        _, _, wall, cpu = track(frames, pipeline)
        body.append(f"| {threads} | {np.median(wall):.1f} | {np.median(cpu):.1f} | {load()} |")
        best = np.median(wall) if best is None else min(best, np.median(wall))
    pipeline = BlazePose(num_threads=2)
    region = pipeline.landmarks(frames[0], pipeline.detect(frames[0])[0].region()).next_region()
    stages = {"crop resampling (256×256)": lambda: region.sample(frames[1], LANDMARK_SIZE, zero_border=False),
              "landmark stage (crop + model + decoding)": lambda: pipeline.landmarks(frames[1], region),
              "detector stage (letterbox + model + NMS)": lambda: pipeline.detect(frames[1])}
    body += ["", "| stage (2 threads) | wall ms | CPU ms |", "|---|---|---|"]
    for name, fn in stages.items():
        wall, cpu = [], []
        for _ in range(15):
            t, c = time.perf_counter(), time.process_time()
            fn()
            wall.append(time.perf_counter() - t)
            cpu.append(time.process_time() - c)
        body.append(f"| {name} | {np.median(wall) * 1e3:.1f} | {np.median(cpu) * 1e3:.1f} |")
    body.append("")
    if best > 20.0:
        failed.append(f"speed: {best:.1f} ms per frame at 1280×720 (target <= 20 ms on 2 cores; {load()})")


LIMBS = (("l_hip", "l_knee"), ("l_knee", "l_ankle"), ("r_hip", "r_knee"), ("r_knee", "r_ankle"),
         ("l_shoulder", "l_elbow"), ("l_elbow", "l_wrist"), ("r_shoulder", "r_elbow"), ("r_elbow", "r_wrist"),
         ("l_ankle", "l_digit2_pt"), ("r_ankle", "r_digit2_pt"))


def _far(points, a, b, centre):
    """(end farther along its ray than the joint, |cos| of the segment to the ray)."""
    d = points[b] - centre
    d = d / np.linalg.norm(d)
    seg = points[b] - points[a]
    return bool(seg @ d > 0), float(abs(seg @ d) / np.linalg.norm(seg))


def proposals(body, failed, step=5):
    from humocap import Skeleton, calibration
    from humocap.detect import default_pipeline, propose
    from humocap.fit.landmarks import MEDIAPIPE_TO_HANIM
    from humocap.motion import Pose
    from humocap.rig import Rig
    from humocap.skeleton import forward_kinematics
    from humocap.triangulation import triangulate_landmarks

    clip = DATA / "video" / "pose2sim_single_person"
    names = ["cam01", "cam02", "cam03", "cam04"]
    rig = Rig(clip / "Calib.qca.txt", {n: clip / f"{n}.mp4" for n in names}, fit="letterbox")
    cameras = calibration.y_up(rig.cameras)
    markers = triangulate_landmarks(cameras, rig.track(), LANDMARK_NAMES, MEDIAPIPE_TO_HANIM)
    truth, points = markers.points, list(markers.names)
    at = {n: i for i, n in enumerate(points)}
    rest = Skeleton.humanoid(1.75)
    _, tf = forward_kinematics(rest, np.zeros(3), Pose.rest(rest).rotations)
    p0 = rest.point_positions(tf)
    length = sum(np.linalg.norm(p0[rest.point_names.index(a)] - p0[rest.point_names.index(b)]) for a, b in LIMBS[:8])
    measured = sum(np.nanmedian(np.linalg.norm(truth[:, at[a]] - truth[:, at[b]], axis=1)) for a, b in LIMBS[:8])
    height = 1.75 * measured / length
    skeleton = Skeleton.humanoid(round(height, 2))
    camera = cameras["cam01"]
    pipeline = default_pipeline()
    variants = {"world landmarks rank, prior 1.0 (the default)": dict(),
                "the fit's own ranking (limits, prior), prior 1.0": dict(rank_by_world=False),
                "world landmarks rank, drag prior 0.03": dict(prior=0.03),
                "the fit's own ranking, drag prior 0.03 (before)": dict(rank_by_world=False, prior=0.03)}
    rows = {k: [] for k in variants}
    start_pa = []
    for f in range(0, len(rig), step):
        image = rig.frame("cam01", f)
        ref = {n: truth[f, at[n]] for n in points}
        for name, kw in variants.items():
            got = propose(skeleton, camera, image, pipeline=pipeline, **kw)
            for pose, keep in ((got.fit.pose, True), (got.start, name.endswith("(the default)"))):
                if not keep:
                    continue
                _, tf = forward_kinematics(skeleton, pose.root_position, pose.rotations)
                pts = skeleton.point_positions(tf)
                ours = {n: pts[skeleton.point_names.index(n)] for n in points}
                pa = pa_mpjpe(np.array([ours[n] for n in points]), np.array([ref[n] for n in points])) * 1e3
                if pose is got.start:
                    start_pa.append(pa)
                    continue
                right = total = right_clear = clear = 0
                for a, b in LIMBS:
                    if not (np.isfinite(ref[a]).all() and np.isfinite(ref[b]).all()):
                        continue
                    true_far, cos = _far(ref, a, b, camera.position)
                    ours_far, _ = _far(ours, a, b, camera.position)
                    total += 1
                    right += true_far == ours_far
                    if cos > np.sin(np.radians(15)):
                        clear += 1
                        right_clear += true_far == ours_far
                rows[name].append((right, total, right_clear, clear, pa, got.fit.rms_px))
    n = len(range(0, len(rig), step))
    body += ["### Proposals in 3D: the four-camera clip, cam01, against the triangulated reference", "",
             f"{n} frames (every {step}th of {len(rig)}), humanoid of {round(height, 2)} m "
             f"(sized to the reference's limbs); the reference reprojects to a median of "
             f"{markers.triangulation.median_px():.1f} px.", "",
             "| proposal | limbs on the true branch | … of those ≥ 15° out of the image plane | "
             "PA-MPJPE median (mean) | reprojection RMS median |", "|---|---|---|---|---|"]
    for name, r in rows.items():
        a = np.array(r, float)
        body.append(f"| {name} | {a[:, 0].sum() / a[:, 1].sum():.1%} ({int(a[:, 0].sum())}/{int(a[:, 1].sum())}) "
                    f"| {a[:, 2].sum() / a[:, 3].sum():.1%} ({int(a[:, 2].sum())}/{int(a[:, 3].sum())}) "
                    f"| {np.median(a[:, 4]):.0f} mm ({a[:, 4].mean():.0f}) | {np.median(a[:, 5]):.2f} px |")
    body += [f"| the first pose alone (world landmarks by bone directions, no fit) | | | "
             f"{np.median(start_pa):.0f} mm ({np.mean(start_pa):.0f}) | |", ""]
    street_proposals(body, pipeline)


def _rms_to(skeleton, camera, pose, rows) -> float:
    """RMS px of the pose's mapped points to landmark rows (33, ≥4: u, v, ..., visibility ≥ 0.5)."""
    from humocap.fit.landmarks import MEDIAPIPE_TO_HANIM
    from humocap.skeleton import forward_kinematics

    _, tf = forward_kinematics(skeleton, pose.root_position, pose.rotations)
    uv = camera.project(skeleton.point_positions(tf))
    e = [np.linalg.norm(uv[skeleton.point_names.index(p)] - rows[LANDMARK_NAMES.index(k), :2])
         for k, p in MEDIAPIPE_TO_HANIM.items() if rows[LANDMARK_NAMES.index(k), -1] >= 0.5]
    return float(np.sqrt(np.mean(np.square(e))))


def street_proposals(body, pipeline, every=10):
    """The street clip: proposals from the tracker's detections (the editor's Propose) and
    from fresh single-image detections, against the shared MediaPipe landmarks; and the
    two detections of each frame against that reference."""
    from humocap import KeyframeSet, Skeleton
    from humocap.camera import Camera
    from humocap.detect import key_from_detections, propose, track_video

    reference = np.array(json.loads(REFERENCE.read_text())["frames"], dtype=float)
    skeleton, camera = Skeleton.humanoid(1.65), Camera.default(1280, 720)
    with VideoSource(CLIP) as video:
        tracked = track_video(video, fps=30.0)
        keys = KeyframeSet(skeleton, 30.0, len(video), camera=camera.to_dict())
        own, to_ref, fresh_ref = [], [], []
        for f in range(0, len(video), every):
            fit = key_from_detections(keys, tracked, f)
            own.append(fit.rms_px)
            to_ref.append(_rms_to(skeleton, camera, fit.pose, reference[f]))
            try:
                got = propose(skeleton, camera, video[f], pipeline=pipeline)
            except Exception:        # noqa: BLE001 - nobody found: counted
                fresh_ref.append(np.nan)
                continue
            fresh_ref.append(_rms_to(skeleton, camera, got.fit.pose, reference[f]))
        # the detections themselves, every frame: the tracker's and a fresh one's
        err_t, err_f, nobody = [], [], 0
        for f in range(len(video)):
            err_t.append(np.linalg.norm(tracked.landmarks[f] - reference[f, :, :2], axis=1))
            people = pipeline.people(video[f])
            if not people:
                nobody += 1
                err_f.append(np.full(33, np.nan))
                continue
            err_f.append(np.linalg.norm(people[0].points[:33, :2] - reference[f, :, :2], axis=1))
    err_t, err_f = np.array(err_t), np.array(err_f)
    other = np.nanmedian(err_f, axis=1) > 30.0
    same = np.isfinite(err_f).all(axis=1) & ~other
    lw = LANDMARK_NAMES.index("LEFT_WRIST")
    fresh_ref = np.array(fresh_ref)
    body += [f"### Proposals on the street clip (every {every}th frame) against the shared MediaPipe landmarks", "",
             "| proposal | RMS to its own landmarks | RMS to MediaPipe's (visibility ≥ 0.5) |", "|---|---|---|",
             f"| from the tracker's detections (the editor's Propose, `key_from_detections`) | median "
             f"{np.median(own):.2f} px (max {np.max(own):.2f}) | median {np.median(to_ref):.2f} px "
             f"(max {np.max(to_ref):.2f}) |",
             f"| from a fresh single-image detection (`propose`, no init) | | median "
             f"{np.nanmedian(fresh_ref):.2f} px; {int(np.sum(fresh_ref > 30))} of {len(fresh_ref)} frames over "
             f"30 px, {int(np.isnan(fresh_ref).sum())} with nobody found |", "",
             "**Tracker or fresh detection** (every frame, distance to MediaPipe 0.10.21's own output, itself a "
             "tracker):", "",
             "| | tracker (region from the previous frame, smoothed) | fresh detection (detector's first person) |",
             "|---|---|---|",
             f"| frames with a person | {int(tracked.found.sum())}/{len(err_t)} | {len(err_t) - nobody}/{len(err_t)} |",
             f"| frames on another person (median > 30 px) | 0 | {int(other.sum())} |",
             f"| median, all landmarks, frames where both are on the person | {np.median(err_t[same]):.2f} px "
             f"| {np.median(err_f[same]):.2f} px |",
             f"| median, left wrist, same frames | {np.median(err_t[same, lw]):.2f} px "
             f"| {np.median(err_f[same, lw]):.2f} px |",
             f"| frame 90, left wrist | {err_t[90, lw]:.1f} px | {err_f[90, lw]:.1f} px |", ""]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--frames", type=int, default=None, help="frames of the clip (default all 205)")
    ap.add_argument("--write", action="store_true", help="write the section of benchmarks/RESULTS.md")
    ap.add_argument("--only", choices=("proposals",), default=None, help="only the proposals' 3D part")
    args = ap.parse_args(argv)
    with VideoSource(CLIP) as video:
        n = len(video) if args.frames is None else min(args.frames, len(video))
        frames = [video[i] for i in range(n)]
    reference = np.array(json.loads(REFERENCE.read_text())["frames"], dtype=float)[:n]
    import ai_edge_litert
    version = getattr(ai_edge_litert, "__version__", "?")
    body = [machine_info(f"ai-edge-litert {version}, numpy {np.__version__}"), "",
            f"At the start: {load()}.", ""]
    failed: list[str] = []
    if args.only is None:
        street(frames, reference, BlazePose(), body, failed)
        coco(body, failed)
        speed(frames, body, failed)
        body.append(f"At the end: {load()}.  Command: `PYTHONPATH=. python benchmarks/bench_detect.py --write`.")
        body += [""] + ([f"**Not met:** {f}." for f in failed] or ["All targets met (a person in every frame, "
                                                                    "median <= 4 px, single-person PCK@0.2 >= 0.9, "
                                                                    "<= 20 ms per frame)."])
        publish(HEADING, body, failed, args.write)
    body = [machine_info(f"ai-edge-litert {version}, numpy {np.__version__}"), "", f"At the start: {load()}.", ""]
    proposals(body, [])
    body.append(f"At the end: {load()}.  Command: `PYTHONPATH=. python benchmarks/bench_detect.py "
                "--only proposals --write` (no target in the issue: a measurement).")
    publish(PROPOSALS_HEADING, body, [], args.write)
    return 0


if __name__ == "__main__":
    sys.exit(main())
