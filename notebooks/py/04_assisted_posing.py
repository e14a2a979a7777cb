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
# # 04 · Assisted posing: drag joints onto the person, the humanoid follows
#
# Posing a key with 51 sliders, judged by eye, took a new user 23 slider changes and 5 minutes
# on the street clip, and the key still ended 35 px (mean) from the person's joints. With
# **handles** you drag a joint (or an H-Anim site: head top, heels, toes, finger tips) to where
# the person's joint is in the frame; the humanoid follows through a fit (`humocap.fit`), and on
# release the point's 2D **target** is stored on the key. A dozen drags pose a key, and every
# key says how far it is from its targets, in pixels and in millimetres.
#
# In the editor you drag with the mouse. Here the "user" is scripted: the positions are the
# MediaPipe Pose landmarks of a frame of the real street clip (`../shared/data/video`), and each
# drag is the call the editor makes on release, `session.drag(point, (u, v), final=True)`.
# Without the shared data the notebook poses the built-in demo clip, whose true pose it knows.
#
# A single image allows several poses: each limb can bend towards the camera or away from it
# and project to the same pixels (the **depth ambiguity**). The fit ranks both branches of
# every limb, and the neighbouring keys decide; you can flip a limb and see both in 3D.

# %%
import json
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

import humocap
from humocap.camera import Camera
from humocap.fit.landmarks import targets_from_mediapipe
from humocap.overlay import draw_pose
from humocap.session import PoseSession
from humocap.video import VideoSource

SHARED = Path("../../shared/data/video")
STREET = SHARED / "openpose_examples_media_video.avi"
LANDMARKS = SHARED / "openpose_examples_media_video_mediapipe.json"
sk = humocap.Skeleton.humanoid()

if STREET.exists() and LANDMARKS.exists():
    video = VideoSource(STREET)
    FRAME = 96
    camera = Camera.default(*video.size)           # uncalibrated: a 60° lens, as for any clip
    marks = json.loads(LANDMARKS.read_text())
    user = targets_from_mediapipe(marks["landmark_names"], marks["frames"][FRAME], camera=camera)
    source = "the street clip's MediaPipe landmarks"
else:                                              # no shared data: the demo clip and its true pose
    from humocap.demo import demo_truth, demo_video
    video = VideoSource(demo_video())
    FRAME = 40
    truth = demo_truth()
    camera = truth.cameras[FRAME]
    pose = truth.motion.pose(FRAME)
    uv = camera.project(sk.point_positions(humocap.forward_kinematics(sk, pose.root_position, pose.rotations)[1]))
    user = {name: tuple(p) for name, p in zip(sk.point_names, uv, strict=True)}
    source = "the demo's true pose, projected"
print(f"{video.path.name}: {video.size[0]}x{video.size[1]}, {video.fps:g} fps; frame {FRAME}; "
      f"{len(user)} target points from {source}")

# %% [markdown]
# ## Drag about twelve points
# A key file and a session on it, with the clip's camera. The order is what a user would do:
# the pelvis and the torso first, then outwards to the ankles, hands and head. Each drag is
# one undo step.

# %%
keys_path = Path("assisted.humocap.json")
keys_path.unlink(missing_ok=True)
keys = humocap.KeyframeSet(sk, video.fps, len(video), camera=camera.to_dict())
session = PoseSession(keys, keys_path, camera=camera)
session.go_to(FRAME)

ORDER = ["l_hip", "r_hip", "l_shoulder", "r_shoulder", "l_knee", "r_knee", "l_ankle", "r_ankle",
         "l_elbow", "r_elbow", "l_wrist", "r_wrist", "l_tragion_pt", "r_tragion_pt",
         "l_digit2_pt", "r_digit2_pt", "l_calcaneus_posterior_pt", "r_calcaneus_posterior_pt"]
dragged = [p for p in ORDER if p in user][:12]
history = []
for k, point in enumerate(dragged, 1):
    result = session.drag(point, user[point], final=True)
    r = session.residuals()
    history.append((point, r.rms_px))
    print(f"{k:2d}. {point:26s} → key RMS {r.rms_px:6.2f} px over {len(session.targets)} targets")

# %% [markdown]
# ## Residuals: how far the model is from each target
# Per point, in pixels and, from the point's depth and the focal length, in millimetres.
# The other landmarks (not dragged) are a check: the model lands near them too.

# %%
r = session.residuals()
print(f"key: {r.rms_px:.2f} px RMS ({r.rms_mm:.0f} mm at the subject's depth) over {len(session.targets)} targets")
for point, px in r.worst(12):
    print(f"  {point:26s} {px:6.2f} px  {r.mm[sk.point_names.index(point)]:6.1f} mm")
others = {p: uv for p, uv in user.items() if p not in session.targets}
check = humocap.targets.target_residuals(sk, camera, session.pose, {p: humocap.Target(*uv) for p, uv in others.items()})
if others:
    print(f"points not dragged ({len(others)}): {check.rms_px:.2f} px RMS")

# %% [markdown]
# The feet and the head can still turn about the dragged joints: a user sees a foot off and
# drags its toe. Two more drags, each of the landmark furthest from the model:

# %%
for _ in range(2):
    off = humocap.targets.target_residuals(sk, camera, session.pose,
                                           {p: humocap.Target(*uv) for p, uv in user.items() if p not in session.targets})
    if not off.worst(1):
        break
    point, px = off.worst(1)[0]
    session.drag(point, user[point], final=True)
    dragged.append(point)
    print(f"{len(dragged):2d}. {point:26s} (was {px:.1f} px off) → key RMS {session.residuals().rms_px:.2f} px")
others = {p: uv for p, uv in user.items() if p not in session.targets}
check = humocap.targets.target_residuals(sk, camera, session.pose, {p: humocap.Target(*uv) for p, uv in others.items()})
r = session.residuals()
if others:
    print(f"points still not dragged ({len(others)}): {check.rms_px:.2f} px RMS")

# %%
frame = video.frame(FRAME)
posed = draw_pose(frame, "skeleton", camera, sk, *humocap.forward_kinematics(
    sk, session.pose.root_position, session.pose.rotations))
fig, ax = plt.subplots(figsize=(10, 6))
ax.imshow(posed)
t = np.array([tg.uv for tg in session.targets.values()])
ax.scatter(t[:, 0], t[:, 1], marker="+", s=120, c="w", linewidths=1.5, label="targets (dropped)")
if others:
    o = np.array(list(others.values()))
    ax.scatter(o[:, 0], o[:, 1], marker="x", s=40, c="k", label="landmarks not dragged")
ax.set_title(f"frame {FRAME}: {len(dragged)} drags, {r.rms_px:.1f} px RMS")
ax.legend(loc="lower right")
ax.set_axis_off()
plt.show()

# %% [markdown]
# ## Depth: flip a limb and look from the side
# Both branches of a limb project to the same pixels. `session.alternatives()` lists them per
# limb with their costs (reprojection, joint limits, distance from the neighbouring keys);
# `session.flip(limb)` takes the other one (undoable, and remembered on the key).

# %%
alts = session.alternatives()
for limb, options in alts.items():
    line = ", ".join(f"{a.branch}{' (now)' if a.current else ''}: score {a.score:.1f}, limits {a.limit_deg:.0f}°"
                     for a in options)
    print(f"{limb:12s} {line}")
LIMB = "l_elbow" if "l_elbow" in alts else next(iter(alts))
before = session.pose
session.flip(LIMB)
after = session.pose
moved = np.abs(camera.project(humocap.forward_kinematics(sk, before.root_position, before.rotations)[0])
               - camera.project(humocap.forward_kinematics(sk, after.root_position, after.rotations)[0])).max()
print(f"flipped {LIMB}: the joints' pixels moved by at most {moved:.2e} px")

# %%
fig, axes = plt.subplots(1, 2, figsize=(10, 5), sharey=True)
for ax, (name, pose) in zip(axes, [("before the flip", before), (f"{LIMB} flipped", after)], strict=True):
    pos = camera.to_camera(humocap.forward_kinematics(sk, pose.root_position, pose.rotations)[0])
    for j, p in enumerate(sk.parents):     # camera frame: x right, y down, z along the view
        if p >= 0:
            side = sk.joint_names[j][:2]
            ax.plot(pos[[p, j], 2], -pos[[p, j], 1], c={"l_": "tab:blue", "r_": "tab:red"}.get(side, "goldenrod"),
                    lw=2)
    ax.set_title(f"{name}: seen from the side")
    ax.set_xlabel("depth from the camera (m)")
    ax.set_aspect("equal")
axes[0].set_ylabel("up (m, camera frame)")
plt.show()

# %% [markdown]
# The same two poses in the 3D view (drag to orbit): the flipped limb changes depth only.

# %%
import ipywidgets as W

from humocap.view3d import interactive_view

views = [interactive_view(sk, humocap.forward_kinematics(sk, p.root_position, p.rotations)[1], camera=camera,
                          size=(400, 300)) for p in (before, after)]
W.HBox(views)

# %% [markdown]
# ## Compared with slider posing
# Undo the flip if the ranking was right (here the neighbouring keys are missing, so the prior
# and the limits decided). Then compare: the same key posed with sliders by a new user took
# 23 slider changes and about 5 minutes, and ended 35 px (mean) from the landmarks.

# %%
session.undo()                                      # back to the fitted branch
every = humocap.targets.target_residuals(sk, camera, session.pose, {p: humocap.Target(*uv) for p, uv in user.items()})
mean_px = float(np.nanmean(every.px))
print(f"handles: {len(dragged)} drags → {session.residuals().rms_px:.1f} px RMS over the dragged points; "
      f"{mean_px:.1f} px mean over all {len(user)} landmarks")
print("sliders (a new user, measured in issue 10): 23 slider changes, 5 min → 35 px mean")
session.save()
again = humocap.KeyframeSet.load(keys_path)
print(f"saved: the key at frame {FRAME} has {len(again.targets(FRAME))} targets in {keys_path}")
session.close()

# %% [markdown]
# ## In the editor
# `PoseEditor` draws every joint and site as a handle on the frame: drag one and the model
# follows; right-click a handle to pin, unpin or clear its target; each limb has a flip button.
# Sliders stay for fine tuning: a slider move keeps the targets and shows the residual it
# causes.

# %%
from humocap.widgets import PoseEditor

editor = PoseEditor(video, keys_path)
editor.go_to(FRAME)
editor
