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
# # 01 · Pose a video
#
# The main job of humocap: turn an ordinary video of a person into 3D motion by posing the
# humanoid on a few **key frames**. No markers, no special clothing, no camera calibration.
#
# 1. open a video (here the built-in demo clip, made by humocap itself on first use),
# 2. pose the model on key frames: **Propose** first (the offline detector puts the humanoid
#    on the person), the **handles** to correct what it got wrong, the **sliders** for fine
#    tuning (each key is recorded and autosaved),
# 3. save, close and reopen: the session comes back as it was,
# 4. replay the interpolated motion over the video,
# 5. export an overlay video.
#
# **How to pose a key.** Pick a frame where a movement starts or ends (the method's rule) and
# press **Propose**: BlazePose (run offline, `humocap models install` fetches its two models
# once) finds the person, the humanoid lands on its landmarks, and every landmark becomes a
# handle's target. Where a handle is off the person, drag it there: the model follows through a
# fit. Then fine-tune with the sliders, in body terms ("Left elbow · bend −"), and check depth in
# the 3D view at the end. Add keys where the motion changes, and an extra key wherever a joint
# turns more than half a turn between two keys: the status line warns you. **Check
# in-betweens** then lists the frames where the interpolated model leaves the person (notebook
# 05). Without the detector, pose from the rest pose with the handles and sliders (notebook 04).

# %%
from pathlib import Path

import numpy as np
from IPython.display import display

import humocap
from humocap.demo import demo_video
from humocap.video import VideoSource
from humocap.widgets import PoseEditor

clip = demo_video()                      # made once, then cached
video = VideoSource(clip)
print(f"demo clip: {len(video)} frames, {video.size[0]}x{video.size[1]} px, {video.fps:g} fps")

# %% [markdown]
# ## The editor
# Run the next cell and the editor appears: the video frame with the model on top, the frame
# slider and play button, the key buttons, the status line (key count, autosave, warnings) and
# the joint sliders grouped by body part, labelled in body terms with their sign ("Left elbow ·
# bend −"; degrees, in each joint's Euler order; hover a label for the H-Anim joint and axis; the
# *Body* group also moves the whole body, in metres). *Camera & subject* sets the camera's height,
# distance, tilt and focal (about the model), the person's height and segment lengths, and the
# body's depth; with *Place* on, a click on the frame moves the model there.

# %%
KEYS = Path("demo.humocap.json")
KEYS.unlink(missing_ok=True)             # start this walkthrough from scratch
editor = PoseEditor(video, KEYS)
editor

# %% [markdown]
# ## Posing a few keys: Propose, then handles, then sliders
# In the editor you press the buttons and drag with the mouse. So that this notebook also runs
# on its own, the next cells do what a user would do, on sixteen frames (about four keys per
# step cycle). **1. Propose** on each: the first press runs the detector's tracker over the
# clip (a few seconds; the detections are kept beside the key file, and the check of the
# in-betweens uses the same ones), then every key is fitted to its frame's landmarks, the
# detector's world landmarks giving the first 3D pose and choosing each limb's depth.

# %%
KEY_FRAMES = [*range(0, 120, 8), 119]
for frame in KEY_FRAMES:
    editor.go_to(frame)
    editor.propose(wait=True)             # what the "Propose" button does
print(editor.notice)
print("keys at frames", editor.keys.frames)
editor.go_to(0)
print(f"proposed: {len(editor.session.targets)} landmarks as targets on frame 0, "
      f"RMS {editor.session.residuals().rms_px:.1f} px")

# %% [markdown]
# **2. The handles.** The detector is not always right: on this clip it puts the far (right)
# hand, half hidden behind the body, 10–40 px away from where it is. A user sees that and drags
# the handle onto the hand. Here the "user" knows where the person's points are (the demo clip
# was rendered from a known motion, `demo_truth`): on every key the two handles farthest from
# the person are dragged there. Each drag is one undo step; the other targets hold the rest of
# the body in place.

# %%
from humocap.demo import demo_truth
from humocap.skeleton import forward_kinematics

truth = demo_truth()                     # the motion the demo clip was made from, its cameras
sk = editor.skeleton


def points_at(pose, camera):
    _, tf = forward_kinematics(sk, pose.root_position, pose.rotations)
    return dict(zip(sk.point_names, camera.project(sk.point_positions(tf))))


drags = []
for frame in KEY_FRAMES:
    editor.go_to(frame)
    s = editor.session
    person = points_at(truth.motion.pose(frame), truth.cameras[frame])   # where she is
    model = points_at(s.pose, editor.camera)
    off = {p: float(np.hypot(*(model[p] - person[p]))) for p in s.targets}
    for point in sorted(off, key=off.get, reverse=True)[:2]:
        s.drag(point, tuple(person[point]), final=True)                 # a drag, released there
        drags.append((frame, point, off[point]))
editor.go_to(0)
print(f"{len(drags)} drags; the handles were {np.median([d for *_, d in drags]):.1f} px off (median), "
      f"most often {max(set(p for _, p, _ in drags), key=[p for _, p, _ in drags].count)}")

# %% [markdown]
# How close are proposed and corrected keys to the truth? The demo clip's motion is known, so
# we measure the joint positions of the slerp in-betweens on every frame: absolute (the depth
# of the whole body from one camera is the least certain) and relative to the pelvis.

# %%
def joint_errors(keys):
    motion = keys.interpolate("slerp")
    ours, true = motion.joint_positions(), truth.motion.joint_positions()
    absolute = np.linalg.norm(ours - true, axis=-1)
    relative = np.linalg.norm((ours - ours[:, :1]) - (true - true[:, :1]), axis=-1)
    return 1000 * absolute.mean(), 1000 * relative.mean()


print("proposed and corrected keys, slerp — joint position error mean {:.0f} mm, "
      "{:.0f} mm relative to the pelvis".format(*joint_errors(editor.keys)))

# %% [markdown]
# **3. The sliders, for fine tuning.** What one image leaves open (the depth of the whole body,
# a twist about a bone) is set with the sliders, in body terms; the targets stay and the
# status line shows the residual a slider move causes. Here the "user" sets them to the values
# read off the clip, to the sliders' precision (5 mm, 0.5°); each change is recorded as the
# key of that frame and written to the key file at once. The key-frame check may then warn
# that a key lies several pixels from its pinned targets: the detector's landmarks are not
# quite the humanoid's joint centres, and the sliders went past them to the truth. That is the
# warning's job; in the editor you would unpin or clear those targets (or drag them again).

# %%
for frame in KEY_FRAMES:
    editor.go_to(frame)
    euler = np.degrees(truth.motion.pose(frame).euler_angles(sk))
    for axis, value in zip("xyz", truth.motion.root_positions[frame]):
        editor.sliders[f"HumanoidRoot.t{axis}"].value = round(float(value), 3)   # 5 mm steps
    for j, joint in enumerate(sk.joint_names):
        for k, axis in enumerate(sk.euler_orders[j].lower()):
            editor.sliders[f"{joint}.{axis}"].value = round(float(euler[j, k]) * 2) / 2  # 0.5° steps
editor.wait()
print("keys at frames", editor.keys.frames)
print("warnings:", [str(w) for w in editor.keys.check()] or "none")
print("fine-tuned keys, slerp — joint position error mean {:.0f} mm, "
      "{:.0f} mm relative to the pelvis".format(*joint_errors(editor.keys)))

# %% [markdown]
# ## How close are the keys to the truth?
# What posing on sixteen key frames (one every 8, about four per step) recovers, by the method
# of the in-betweens: the joint positions of the interpolated motion against the truth, on
# every frame.

# %%
for method in ("slerp", "euler", "spline"):
    motion = editor.keys.interpolate(method)
    err = np.linalg.norm(motion.joint_positions() - truth.motion.joint_positions(), axis=-1)
    print(f"{method:>7}: joint position error mean {1000 * err.mean():.1f} mm, max {1000 * err.max():.1f} mm")

# %% [markdown]
# ## Save, close, reopen
# The key file is written atomically on every change. Reopening restores the keys, the camera,
# the frame you were on and the view settings.

# %%
editor.go_to(45)
editor.close()
again = PoseEditor(video, KEYS)
print("reopened at frame", again.session.frame, "with keys", again.keys.frames)
print("same keys:", all(again.keys[f] == editor.keys[f] for f in editor.keys.frames))
again

# %% [markdown]
# ## Replay and export
# Press *Replay* in the editor (or Space on the frame) to replay the interpolated motion over the
# video at the clip's frame rate (the *between keys* menu picks the interpolation): it is encoded
# once in the background, then played by the browser; pause it and the editor is on that frame.
# To share it, export an overlay video: the shaded model, or the fast stick figure. The default
# `.mp4` codec (MPEG-4 Part 2) is the fastest and plays in desktop players; `codec="h264"` makes
# a file that also plays in the browser, here below.

# %%
from IPython.display import Video

out = again.export_video("demo_overlay.mp4", view="skeleton", codec="h264")
print(f"wrote {out} ({out.stat().st_size // 1024} KiB)")
Video(str(out), width=640)

# %% [markdown]
# ## Check depth in 3D
# The video only shows two dimensions. The 3D view (PyVista with the trame backend, in the
# browser) lets you orbit the current pose to check that arms and legs are at the right depth.

# %%
again.view_3d()

# %% [markdown]
# ## Your own video
# Point the editor at any clip OpenCV reads (mp4, mov, avi, a folder of numbered images). Keys
# go to a `.humocap.json` file next to it. For long phone clips the first scrub may be slow:
# humocap builds a fast preview copy in the background.

# %%
mine = Path("../../shared/data/video/openpose_examples_media_video.avi")   # or your own file
if mine.exists():
    own = PoseEditor(mine, "my_video.humocap.json", max_width=960)   # a 1280 px frame, shown 960 wide
    display(own)
else:
    print("put a video path in `mine` to pose your own clip")

# %% [markdown]
# ## Which frames to key?
# The method's rules: a key where a movement starts or stops, and where the camera starts or
# stops moving. humocap finds candidates with optical flow, separating the camera's motion
# (a fitted global motion) from the body's (what is left). In the editor, **Suggest key
# frames** does this in the background and lists the candidates under *go to*, next to the
# key-frame warnings (such as the frame for an extra key where a joint turns more than 180°
# between keys): pick one and the editor goes there. The next cell does the same from code
# and shows the candidates as thumbnails.

# %%
import matplotlib.pyplot as plt
from humocap.flow import contact_sheet

target = own if mine.exists() else again
target.find_video_keys(wait=True)        # what the "Suggest key frames" button does
candidates = target.video_keys
for c in candidates:
    print(f"key candidate: frame {c.frame:4d}  {c.kind:13s} {c.reason}")
print("go to:", [label for label, _ in target.jump.options][:4], "...")
fig, ax = plt.subplots(figsize=(12, 5))
ax.imshow(contact_sheet(target.video, candidates, columns=5))
ax.set_axis_off()
ax.set_title(f"Key-frame candidates in {Path(target.video.path).name}")
plt.show()
