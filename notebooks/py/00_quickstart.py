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
# # 00 · Quick start: a humanoid, two key frames, and what happens in between
#
# humocap fits an articulated **H-Anim humanoid** (a root with 6 degrees of freedom and 15 joints
# with 3 each) to a person in a video by **key frames**: you pose the model on a few frames, and the
# frames in between are **interpolated**. This notebook does it without a video, to show the pieces:
#
# 1. build the humanoid and look at its size,
# 2. record two key poses,
# 3. save them to a key-frame file and open it again,
# 4. rebuild every frame with each interpolation method and compare them.
#
# Conventions used everywhere: metres, +Y up, the model faces +Z with its left on +X; quaternions
# are (w, x, y, z); joint angles are entered in degrees on sliders and kept in radians inside.

# %%
import tempfile
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

import humocap
from humocap.interpolation import METHODS, angular_speed
from humocap.rotations import quat_angle

skeleton = humocap.Skeleton.humanoid(height=1.75)
print(skeleton)
print("joints:", ", ".join(skeleton.joint_names))

# %% [markdown]
# ## Two key poses
# Frame 0 is the rest pose (standing, arms down). On frame 48 the left elbow is bent 90°, the left
# arm is raised sideways and the whole body has turned a little. Angles are per joint, in the
# joint's Euler order (intrinsic X-Y-Z for the joints, Y-X-Z for the whole body so that its
# heading comes first), in degrees.

# %%
fps, n_frames = 24.0, 49
keys = humocap.KeyframeSet(skeleton, fps=fps, n_frames=n_frames)
keys.set(0, humocap.Pose.rest(skeleton))

angles = np.zeros((len(skeleton), 3))
angles[skeleton.index("l_elbow")] = [-90, 0, 0]      # flex: forearm forward
angles[skeleton.index("l_shoulder")] = [0, 0, 60]    # raise the arm sideways
angles[skeleton.index("HumanoidRoot")] = [30, 0, 0]  # turn the body (order YXZ: heading first)
keys.set(48, humocap.Pose.from_euler(skeleton, skeleton.offsets[0] + [0.3, 0, 0], angles, degrees=True))
print("keys at frames", keys.frames)
key_warnings = keys.check()
print("warnings:", key_warnings or "none")

# %% [markdown]
# ## Save and reopen
# Key frames are days of a user's work: the file is versioned JSON, written atomically (a crash
# never leaves half a file), and checked field by field when it is read back.

# %%
path = Path(tempfile.mkdtemp()) / "quickstart.humocap.json"
keys.save(path)
reopened = humocap.KeyframeSet.load(path)
identical = all(reopened[f] == keys[f] for f in keys.frames)
print(f"saved {path.stat().st_size} bytes; reopened {len(reopened)} keys; identical: {identical}")

# %% [markdown]
# ## Every frame, five ways
# `interpolate(method)` rebuilds all frames. For one joint, the elbow, we look at the angle turned
# from the first key: **slerp** turns at constant speed, **nlerp** (normalised linear interpolation
# of quaternions) follows the same path but slow at the ends and fast in the middle. At a quarter of
# the way, slerp has turned exactly 22.5° of the 90°; nlerp only 21.6°.

# %%
elbow = skeleton.index("l_elbow")
motions = {m: keys.interpolate(m) for m in METHODS}
turned_at_quarter = {}   # method → degrees the elbow has turned by frame 12
for m, motion in motions.items():
    turned_at_quarter[m] = np.degrees(quat_angle(motion.rotations[0, elbow], motion.rotations[12, elbow]))
    print(f"{m:>10}: elbow at frame 12 (t = 1/4) has turned {turned_at_quarter[m]:.3f} deg")

# %%
fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 3.8))
frames = np.arange(n_frames)
for m, motion in motions.items():
    q = motion.rotations[:, elbow]
    ax1.plot(frames, np.degrees(quat_angle(q[0], q)), label=m)
    ax2.plot(frames[1:] - 0.5, np.degrees(angular_speed(q, dt=1 / fps)), label=m)
for f in keys.frames:
    ax1.axvline(f, color="0.8", lw=0.8)
ax1.set(title="Left elbow: angle from the first key", xlabel="frame", ylabel="angle (deg)")
ax2.set(title="Left elbow: angular speed", xlabel="frame", ylabel="speed (deg/s)")
ax2.legend()
fig.tight_layout()

# %% [markdown]
# ## The whole body
# Forward kinematics turns joint rotations into joint positions. Seen from the front (the camera
# looks along −Z at the model's front), here are the two keys and the slerp in-between.

# %%
positions = motions["slerp"].joint_positions()
fig, ax = plt.subplots(figsize=(5, 5))
for f, color in ((0, "0.6"), (24, "tab:blue"), (48, "tab:red")):
    p = positions[f]
    for j, parent in enumerate(skeleton.parents):
        if parent >= 0:
            ax.plot([-p[j, 0], -p[parent, 0]], [p[j, 1], p[parent, 1]], color=color, lw=2)
    ax.plot([], [], color=color, label=f"frame {f}")
ax.set(aspect="equal", title="Front view (slerp)", xlabel="x (m, mirrored: camera view)", ylabel="y (m)")
ax.legend()
left_wrist_48 = positions[48, skeleton.index("l_wrist")]
print("left wrist at frame 48 (m):", np.round(left_wrist_48, 3))
