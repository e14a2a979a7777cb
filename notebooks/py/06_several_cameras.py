# ---
# jupyter:
#   jupytext:
#     notebook_metadata_filter: kernelspec,-jupytext.text_representation.jupytext_version
#     text_representation:
#       extension: .py
#       format_name: percent
#       format_version: '1.3'
#   kernelspec:
#     display_name: Python 3
#     language: python
#     name: python3
# ---

# %% [markdown]
# # 06 · Several cameras: a calibrated rig, detections in four views, triangulated markers
#
# One camera leaves the depth of every joint open. Two or more **calibrated** cameras that film
# the same moment close it: a joint seen in two images lies where the two rays meet. This
# notebook takes the four-camera take of Pose2Sim's demo (`../shared/data/video/
# pose2sim_single_person`: four portrait views at 60 fps, 100 frames, a Qualisys calibration)
# and
#
# 1. opens the **rig**: the calibration's four cameras with their videos (`humocap.rig.Rig`);
# 2. runs the **detector** (BlazePose, `Rig.track`) in every view and draws its landmarks;
# 3. **triangulates** the humanoid's points from the four views (`humocap.triangulation`): a
#    DLT weighted by the detector's visibility, a view left out where it is more than 15 px
#    off (Pose2Sim's rule), one view's left/right swaps undone;
# 4. shows the **reprojection error** of each view, the check of the whole chain;
# 5. fits **one key of the humanoid on one, two and four views** (`humocap.fit.fit_pose` with
#    views) and compares each with the triangulated markers;
# 6. writes the markers as an OpenSim **`.trc`** file (`humocap.io.trc`).
#
# It needs the shared data and the detector's models (`humocap models install`). The
# detection takes about a minute and a half on a busy 2-core machine.

# %%
import tempfile
import time
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

import humocap
from humocap import calibration, forward_kinematics
from humocap.body_terms import SIDE_COLORS, side_of
from humocap.detect import LANDMARK_NAMES
from humocap.fit.landmarks import MEDIAPIPE_TO_HANIM
from humocap.io import trc
from humocap.metrics import pa_mpjpe
from humocap.rig import Rig
from humocap.triangulation import triangulate_landmarks

CLIP = Path("../../shared/data/video/pose2sim_single_person")
if not (CLIP / "Calib.qca.txt").exists():
    raise FileNotFoundError(f"this notebook needs the shared four-camera clip at {CLIP.resolve()}")
NAMES = ["cam01", "cam02", "cam03", "cam04"]

# %% [markdown]
# ## The rig
#
# The Qualisys file gives each camera's lens (focal lengths, principal point, distortion) and
# pose. cam01 and cam02 were re-encoded at 1080 × 1920 from a 1088 × 1920 calibration:
# `fit="letterbox"` takes their videos as the calibrated image scaled to fit. The clips start
# together (no frame offsets). The calibration's world is +Z up in metres; `calibration.y_up`
# turns it into humocap's (and OpenSim's) +Y up, which changes no image.

# %%
rig = Rig(CLIP / "Calib.qca.txt", {n: CLIP / f"{n}.mp4" for n in NAMES}, fit="letterbox")
cameras = calibration.y_up(rig.cameras)
print(rig)
for name, cam in cameras.items():
    print(f"  {name}: {cam}")

# %% [markdown]
# ## Detections in four views
#
# `Rig.track` runs BlazePose's tracker through every view: `(frames, 33, 3)` per camera,
# `(u, v, visibility)` in that camera's pixels. Below, frame 50 in each view, the humanoid's
# 20 mapped points in the legend's colours (the person's left blue, right orange).

# %%
start = time.perf_counter()
landmarks = rig.track()
detect_seconds = time.perf_counter() - start
print(f"detected {len(rig)} frames x {len(NAMES)} views in {detect_seconds:.0f} s")

FRAME = 50
index = [LANDMARK_NAMES.index(k) for k in MEDIAPIPE_TO_HANIM]
points = list(MEDIAPIPE_TO_HANIM.values())
colours = [SIDE_COLORS[side_of(p)] for p in points]
fig, axes = plt.subplots(1, 4, figsize=(14, 6.5))
for ax, name in zip(axes, NAMES):
    ax.imshow(rig.frame(name, FRAME))
    uv = landmarks[name][FRAME, index]
    ax.scatter(uv[:, 0], uv[:, 1], s=14, c=colours, edgecolors="k", linewidths=0.4)
    ax.set_title(name)
    ax.axis("off")
fig.suptitle(f"BlazePose in every view, frame {FRAME}")
plt.show()

# %% [markdown]
# ## Triangulated markers and their reprojection errors
#
# `triangulate_landmarks` maps the 33 landmarks to the humanoid's points, undoes left/right
# swaps view by view (where exchanging a view's left and right lowers the reprojection error
# most), and triangulates with the visibility as confidence. A view more than 15 px from the
# triangulated point is left out of it. The median error over the views used is the figure
# Pose2Sim reports (its acceptance threshold is 15 px; on this take it publishes 8–18 px per
# view).

# %%
start = time.perf_counter()
markers = triangulate_landmarks(cameras, landmarks, LANDMARK_NAMES, MEDIAPIPE_TO_HANIM)
triangulate_seconds = time.perf_counter() - start
tri = markers.triangulation
median_px = tri.median_px()
per_view = markers.per_view_median_px()
per_view_all = markers.per_view_median_px(used_only=False)
used_share = {n: float(tri.used[n].mean()) for n in NAMES}
swapped = {n: int(s.sum()) for n, s in markers.swapped.items()}
print(f"triangulated in {triangulate_seconds:.2f} s; median reprojection error {median_px:.1f} px")
print("view    median (used)  median (all seen)  used  frames swapped")
for n in NAMES:
    print(f"{n}   {per_view[n]:8.1f} px  {per_view_all[n]:11.1f} px   {used_share[n]:5.0%}  {swapped[n]:5d}")

# %% [markdown]
# cam03 films the person side-on: its right-side landmarks are hidden and guessed 25–40 px off,
# so the 15 px rule leaves them out in about half the frames (its median over every point it
# saw is far above the others'). The other views agree to a few pixels.

# %%
fig, (ax0, ax1) = plt.subplots(1, 2, figsize=(13, 4))
for n in NAMES:
    e = np.where(tri.used[n], tri.reprojection_px[n], np.nan)
    ax0.plot(np.nanmedian(e, axis=1), label=n)
ax0.axhline(15, color="k", lw=0.8, ls="--", label="15 px")
ax0.set(xlabel="frame", ylabel="median error of the used points (px)", title="Reprojection error per view")
ax0.legend()
p = markers.points[FRAME]
ax1.scatter(p[:, 0], p[:, 1], c=colours, edgecolors="k")
ax1.set(aspect="equal", xlabel="x (m)", ylabel="y (m, up)", title=f"Triangulated points, frame {FRAME} (front)")
plt.show()

# %% [markdown]
# A check of the 3D itself, independent of the images: a bone's length should stay the same
# through the take.

# %%
at = {name: k for k, name in enumerate(markers.names)}
for a, b in (("l_hip", "l_knee"), ("r_hip", "r_knee"), ("l_shoulder", "l_elbow"), ("r_shoulder", "r_elbow")):
    d = np.linalg.norm(markers.points[:, at[a]] - markers.points[:, at[b]], axis=-1)
    print(f"{a:>10} - {b:<8} {np.nanmedian(d) * 100:5.1f} cm  (10-90 %: {np.nanpercentile(d, 10) * 100:.1f}"
          f"-{np.nanpercentile(d, 90) * 100:.1f} cm)")

# %% [markdown]
# ## One key on one, two and four views
#
# `fit_pose(skeleton, views)` fits **one** humanoid to the targets of several calibrated
# cameras at once: `views` maps a camera name to `(camera, targets[, weights])`
# (`Rig.views` builds it from a rig's own cameras). Each view's targets are in its own pixels, lens and all; the fit
# undoes each lens on the targets and reports every view's residuals in that camera's own
# image. With two views or more no depth branch needs choosing (`.alternatives` says so),
# and the fit checks each view's left/right labels, leaves out targets far from the body
# (`.excluded`) and, with three views or more, notices a camera that seems to have moved
# (`.adjusted`).
#
# The humanoid is first sized to the triangulated points (`Markers.humanoid`: its height and
# segment scales by least squares; the detector's hips sit wider than hip joints). The key
# (frame 50, then 20 and 80) is fitted from the rest pose on cam01 alone, on cam01 + cam03
# and on all four views, the targets being BlazePose's landmarks of visibility ≥ 0.5,
# weighted by it. The figure of merit is PA-MPJPE against the triangulated markers (mm,
# after the best similarity) and the RMS in every view, fitted or not.

# %%
subject = markers.humanoid()
print(f"humanoid sized to the markers: {subject.height:.2f} m")
used = tri.used
model_index = [subject.point_names.index(p) for p in markers.names]


def key_targets(frame):
    """Per view, the frame's mapped landmarks (visibility >= 0.5) and their visibilities."""
    targets, weights = {}, {}
    for name in NAMES:
        rows = landmarks[name][frame, index]
        keep = (rows[:, 2] >= 0.5) & np.isfinite(rows[:, 0])
        targets[name] = {p: tuple(rows[k, :2]) for k, p in enumerate(points) if keep[k]}
        weights[name] = {p: float(rows[k, 2]) for k, p in enumerate(points) if keep[k]}
    return targets, weights


SUBSETS = {"cam01 alone": ["cam01"], "cam01 + cam03": ["cam01", "cam03"], "all four": NAMES}
table = []
for frame in (FRAME, 20, 80):
    targets, weights = key_targets(frame)
    views = {n: (cameras[n], targets[n], weights[n]) for n in NAMES}    # the +Y-up world of the markers
    ref = markers.points[frame]
    seen = np.all(np.isfinite(ref), axis=1)
    for label, subset in SUBSETS.items():
        fit = humocap.fit.fit_pose(subject, {n: views[n] for n in subset})
        _, tf = forward_kinematics(subject, fit.pose.root_position, fit.pose.rotations)
        X = subject.point_positions(tf)
        rms = {}
        for n in NAMES:
            pts = list(targets[n])
            err = np.linalg.norm(cameras[n].project(X[[subject.point_names.index(p) for p in pts]])
                                 - np.array([targets[n][p] for p in pts]), axis=1)
            kept = np.array([used[n][frame, markers.names.index(p)] for p in pts])
            rms[n] = (float(np.sqrt(np.mean(err ** 2))), float(np.sqrt(np.mean(err[kept] ** 2))))
        table.append((frame, label, pa_mpjpe(X[model_index][seen], ref[seen]) * 1000, rms, fit))

print("RMS px per view: over all its targets / over the points the triangulation kept there")
print(f"{'frame':>5} {'fitted on':<14} {'PA-MPJPE':>9}  " + "  ".join(f"{n:>13}" for n in NAMES))
for frame, label, pa, rms, _ in table:
    print(f"{frame:>5} {label:<14} {pa:7.1f} mm  " + "  ".join(f"{rms[n][0]:5.1f} / {rms[n][1]:5.1f}" for n in NAMES))
four = [row for row in table if row[1] == "all four"]
four_view_rms = {n: max(row[3][n][1] for row in four) for n in NAMES}
print("four-view keys, worst RMS per view over the triangulation's points:",
      {n: round(v, 1) for n, v in four_view_rms.items()})
print("no depth choice:", four[0][4].alternatives.reason)

# %% [markdown]
# One view leaves the depth open: cam01's own residuals are small, but the body it implies is
# far from the triangulated one (and projects hundreds of pixels off in the other views).
# Two views close most of it; four reach the triangulation within a few centimetres. The
# remaining pixels are mostly the humanoid's shape against the detector's: BlazePose's points
# are not joint centres, and side-on cam03 guesses its hidden side.

# %% [markdown]
# ## Posing on the views yourself
#
# `RigEditor` shows the views side by side, the humanoid drawn through each calibrated camera
# (lens included) and a handle on every joint and site in every view. **Propose** runs the
# detector in every view and fits the one pose to all of them; a handle dragged in any view sets
# that point's target there, and the model follows in every view. Each view's title gives its
# RMS; there is no depth to flip. The key file keeps the rig's cameras and every view's targets
# (format version 3). Here cam01 and cam03, the humanoid sized to the triangulated markers,
# frame 50 proposed.

# %%
from humocap.widgets.rig_editor import RigEditor

editor_path = Path(tempfile.mkdtemp()) / "pose2sim.humocap.json"
editor = RigEditor(rig, editor_path, views=["cam01", "cam03"], cameras=cameras, skeleton=subject, view_width=270)
editor.go_to(50)
editor.propose()
editor_rms = editor.session.rms_by_view()
print("proposed on frame 50, RMS per view:", {n: round(v, 1) for n, v in editor_rms.items()})
editor

# %% [markdown]
# ## The markers for OpenSim
#
# `trc.write` writes OpenSim's marker file (millimetres, +Y up, NaN where a marker has no 3D
# position); `trc.read` reads it back.

# %%
trc_path = Path(tempfile.mkdtemp()) / "pose2sim_single_person.trc"
trc.write(trc_path, markers.names, markers.points, rig.fps)
print("\n".join(trc_path.read_text().splitlines()[:5]))
back = trc.read(trc_path)
print(f"... {len(back.points)} frames of {len(back.markers)} markers read back, "
      f"largest difference {np.nanmax(np.abs(back.points - markers.points)):.1e} m")
rig.close()
