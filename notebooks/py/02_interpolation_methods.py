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
# # 02 · Interpolating rotations: five methods side by side
#
# You pose a few **key frames**; humocap fills in the frames between them. For the position of the
# body that is easy (a straight line), but a joint's **orientation** has no straight line: it lives
# on a curved space. This notebook compares the five ways humocap can interpolate it:
#
# | method | what it interpolates linearly | |
# |---|---|---|
# | `euler` | the three Euler angles of the sliders | what a naive curve editor does |
# | `axis_angle` | the rotation vector (axis × angle) | |
# | `nlerp` | the four numbers of the quaternion, then normalised | right path, wrong timing |
# | `slerp` | the angle along the great circle of the quaternion sphere | humocap's default |
# | `spline` | a smooth (C¹) curve through all keys | no speed jumps at keys |
#
# Plan: **1** one joint, two keys · **2** several keys · **3** the double cover and the shortest path ·
# **4** why a turn of more than 180° needs an extra key · **5** gimbal lock on Euler sliders ·
# **6** summary. The plots come from `humocap.plots`; each has a `*_data` twin that returns the numbers
# it draws. Each section keeps its numbers in named variables (`quarter`, `first_segment`, …), and
# `tests/test_notebook_02.py` checks them against closed-form math and the library. Widgets (marked
# *try it*) need a running kernel; everything else reads as it is.
#
# Conventions: quaternions are (w, x, y, z); angles are degrees on screen and radians inside; a
# joint's Euler angles are intrinsic, in the joint's order (X-Y-Z for the built-in humanoid).

# %%
import warnings

import ipywidgets as widgets
import matplotlib.pyplot as plt
import numpy as np
from IPython.display import display

import humocap
import humocap.plots as hp
from humocap.interpolation import METHODS, nlerp, slerp
from humocap.rotations import (euler_from_quat, quat_angle, quat_apply, quat_conjugate, quat_from_axis_angle,
                               quat_from_euler, quat_multiply, rotvec_from_quat)

skeleton = humocap.Skeleton.humanoid()
FPS = 24


def keys_for(joint, *angles_deg, step=48):
    # a KeyframeSet with one key every `step` frames, setting `joint` to Euler angles (degrees)
    keys = humocap.KeyframeSet(skeleton, fps=FPS, n_frames=step * (len(angles_deg) - 1) + 1)
    for k, angles in enumerate(angles_deg):
        keys.set(k * step, humocap.Pose.rest(skeleton).with_joint(skeleton, joint, angles, degrees=True))
    return keys


print("methods:", ", ".join(METHODS))

# %% [markdown]
# ## 1 · One joint, two keys
# The left elbow is straight on frame 0 and bent 90° (about its X axis) on frame 48, two seconds
# later. All five methods agree on the **path**: the rotation about one fixed axis. They differ in the
# **timing**. A quarter of the way, at frame 12, slerp has turned exactly a quarter of 90°; nlerp
# lags behind.

# %%
elbow = keys_for("l_elbow", [0, 0, 0], [-90, 0, 0])
angles = hp.joint_angles_data(elbow, "l_elbow")
quarter = {m: angles.column(m, "angle from rest")[12] for m in METHODS}   # degrees turned by frame 12
for m in METHODS:
    print(f"{m} at t=1/4: {quarter[m]:.3f}°")

# %% [markdown]
# Seen as **angular speed** (the angle turned between consecutive frames, per second), slerp is flat
# at 90° / 2 s = 45°/s. nlerp is slow at the ends and fast in the middle: a character keyed this way
# eases in and out on every segment, whether you wanted it or not.

# %%
fig = hp.plot_angular_speed(elbow, "l_elbow")
elbow_speed = hp.angular_speed_data(elbow, "l_elbow")
slerp_speed = elbow_speed.column("slerp", "angular speed")   # deg/s, frame to frame
nlerp_speed = elbow_speed.column("nlerp", "angular speed")
print(f"slerp speed: {slerp_speed.mean():.3f} deg/s, varies by {np.ptp(slerp_speed):.1e}")
print(f"nlerp speed: {nlerp_speed.min():.3f} to {nlerp_speed.max():.3f} deg/s, "
      f"max/min {nlerp_speed.max() / nlerp_speed.min():.3f}")

# %% [markdown]
# ### The 4D picture
# Why? Unit quaternions are the points of the unit sphere in 4D. The two keys `q0` and `q1` and the
# origin span a plane, and in that plane the sphere is the unit circle: the picture below is exact,
# not a projection. Two quaternions 45° apart in 4D are a 90° rotation (angles halve).
#
# * **slerp** walks the **arc** in equal steps of angle;
# * **nlerp** walks the straight **chord** in equal steps, `(1 − t)·q0 + t·q1`, then pushes each point
#   out to the circle (dotted rays). Equal steps on the chord are *not* equal steps on the arc: they
#   crowd at the ends — compare the ticks outside the circle (slerp) with those inside (nlerp).

# %%
q0, q1 = elbow[0].rotations[skeleton.index("l_elbow")], elbow[48].rotations[skeleton.index("l_elbow")]
fig = hp.plot_quaternion_slice(q0, q1)
elbow_slice = hp.quaternion_slice_data(q0, q1, [0.25, 0.5, 0.75])
print("t      :", "    ".join(f"{t:.2f}" for t in elbow_slice.t))
print("nlerp  :", "  ".join(f"{a:.3f}°" for a in elbow_slice.nlerp_deg))
print("slerp  :", "  ".join(f"{a:.3f}°" for a in elbow_slice.slerp_deg))


# %% [markdown]
# *Try it* — the bigger the turn between two keys, the more nlerp's chord sags below the arc and the
# more uneven its speed. (nlerp and slerp take the shorter way, so past 180° the picture jumps to −q1:
# section 3.)

# %%
def slice_for(turn=90):
    q = quat_from_axis_angle([1, 0, 0], np.radians(turn))
    hp.plot_quaternion_slice([1, 0, 0, 0], q, full_circle=True)
    plt.show()
    lag = hp.quaternion_slice_data([1, 0, 0, 0], q, [0.25])
    print(f"at t=1/4: nlerp {lag.nlerp_deg[0]:.3f}°, slerp {lag.slerp_deg[0]:.3f}°")


widgets.interact(slice_for, turn=widgets.IntSlider(value=90, min=10, max=350, step=10,
                                                   description="key turn (°)"));

# %% [markdown]
# ## 2 · Several keys, three axes at once
# Now the left shoulder swings through four keys, each a rotation about all three axes. The
# differences are no longer only timing: **Euler lerp** and **axis-angle lerp** leave the shortest path
# (the geodesic), so the arm turns further than it needs to. The table gives, for every segment
# between keys, the angle between the keys (the geodesic), the angle actually turned along the way
# (the path) and how uneven the speed is (fastest over slowest frame).

# %%
shoulder = keys_for("l_shoulder", [0, 0, 0], [-60, 20, 70], [-120, 40, 10], [-30, -10, 40], step=24)
table = hp.interpolation_table(shoulder)
display(table)
first_segment = {row["method"]: row for row in table.where(start=0)}   # frames 0–24, by method
for row in first_segment.values():
    print(f"frames 0–24, {row['method']}: path {row['path_deg']:.3f}° vs geodesic {row['geodesic_deg']:.3f}°, "
          f"speed max/min {row['speed_ratio']:.3f}")

# %% [markdown]
# The joint angles show why: **Euler lerp** is a straight line in each Euler panel (it is linear in
# them), and that is exactly what makes it bend away from the geodesic. The quaternion methods curve
# in the Euler panels, but take the short way round in the last panel (the angle from the rest pose).

# %%
fig = hp.plot_joint_angles(shoulder, "l_shoulder")

# %% [markdown]
# In speed, **slerp** is constant on each segment and **jumps at every key** (each segment has its own
# speed): a visible jerk when the keys are far apart. The **spline** passes through the same keys with
# a continuous speed: it changes gradually, and at a key no more than anywhere else. The price is
# that its speed varies within segments (it eases into and out of sharp turns) and its path is a
# little longer than the geodesic.

# %%
fig = hp.plot_angular_speed(shoulder, "l_shoulder")
shoulder_speed = hp.angular_speed_data(shoulder, "l_shoulder", ["slerp", "spline"])
key_jumps = {}   # key frame → method → change of speed across the key, deg/s
for f in shoulder.frames[1:-1]:
    by_method = {m: shoulder_speed.column(m, "angular speed") for m in shoulder_speed.y}
    key_jumps[f] = {m: abs(s[f] - s[f - 1]) for m, s in by_method.items()}
    print(f"speed change at key {f}: slerp {key_jumps[f]['slerp']:.3f} deg/s, "
          f"spline {key_jumps[f]['spline']:.3f} deg/s")
spline_largest_change = np.abs(np.diff(shoulder_speed.column("spline", "angular speed"))).max()
print(f"spline's largest change from one frame to the next, anywhere: {spline_largest_change:.3f} deg/s")

# %% [markdown]
# On the sphere: the direction the upper arm points (in the shoulder's parent frame) at every frame,
# one dot per frame. Crowded dots mean slow. The legend gives each path's length on the sphere.

# %%
fig = hp.plot_sphere_path(shoulder, "l_shoulder")
arm_path = hp.sphere_path_data(shoulder, "l_shoulder")
arm_path_deg = {m: arm_path.length_deg(m) for m in METHODS}
for m in METHODS:
    print(f"upper-arm direction, {m}: {arm_path_deg[m]:.3f}° on the sphere")


# %% [markdown]
# *Try it* — pick the methods to compare.

# %%
def compare(methods=("nlerp", "slerp", "spline")):
    if methods:
        hp.plot_angular_speed(shoulder, "l_shoulder", list(methods))
        plt.show()


widgets.interact(compare, methods=widgets.SelectMultiple(options=METHODS, value=("nlerp", "slerp", "spline"),
                                                         description="methods"));

# %% [markdown]
# ## 3 · The double cover and the shortest path
# A quaternion `q` and its negative `−q` are **the same rotation** (the double cover): every rotation
# appears twice on the 4D sphere, at opposite points.

# %%
q = quat_from_axis_angle([0, 1, 0], np.radians(70))
v = np.array([0.0, 0.0, 1.0])
z_by_q, z_by_minus_q = quat_apply(q, v), quat_apply(-q, v)
twin_angle = np.degrees(quat_angle(q, -q))
print("q  =", np.round(q, 4), "rotates +z to", np.round(z_by_q, 4))
print("-q =", np.round(-q, 4), "rotates +z to", np.round(z_by_minus_q, 4))
print(f"angle between q and -q: {twin_angle:.3f}°")


# %% [markdown]
# Between two keys, `q1` and `−q1` give two ways round: one at most 180°, one at least 180°. The
# quaternion methods take the **shortest path**: they use whichever of `q1`, `−q1` is nearer `q0`.
# So keys at 0° and 270° about one axis meet at **−45°** (the 90° way back), not at 135°; and just
# under and just over half a turn go opposite ways.

# %%
def midpoint(turn_deg):
    # signed angle about z of the slerp midpoint between 0° and turn_deg about z
    q_end = quat_from_axis_angle([0, 0, 1], np.radians(turn_deg))
    return np.degrees(rotvec_from_quat(slerp([1, 0, 0, 0], q_end, 0.5))[2])


midpoints = {turn: midpoint(turn) for turn in (90, 179, 181, 270)}
for turn, mid in midpoints.items():
    print(f"midpoint of 0° and {turn}°: {mid:+.3f}°")
fig = hp.plot_quaternion_slice([1, 0, 0, 0], quat_from_axis_angle([0, 0, 1], np.radians(270)), full_circle=True)

# %% [markdown]
# In the picture, the 270° key as given, `q1`, is the hollow dot: 135° from `q0` in 4D. Its twin
# `−q1` (the same rotation) is only 45° away, and the arc goes there: a 90° turn the other way.

# %% [markdown]
# ## 4 · A turn of more than 180° needs an extra key
# Say the actor spins round by 270° between frames 0 and 48, and you dial the body's Y slider from 0°
# to 270°. Two keys cannot say *which way round* or *how many times*: as orientations, +270° and −90°
# are the same. Slerp takes the short way (90° backwards). Euler lerp follows the dialled numbers,
# but only because the slider values are kept; the orientations alone could not tell.
# `KeyframeSet.check()` spots it and says where to add a key:

# %%
root_order = skeleton.euler_orders[skeleton.index("HumanoidRoot")]


def heading(deg):
    # the body's Euler angles (in its own order) for a turn of `deg` about the vertical Y axis
    angles = [0, 0, 0]
    angles[root_order.index("Y")] = deg
    return angles


spin = keys_for("HumanoidRoot", [0, 0, 0], heading(270))
advice = spin.check()
for w in advice:
    print(f"{w.kind}: {w}")
before = hp.interpolation_table(spin, "HumanoidRoot", ["euler", "slerp"])
turns_two_keys = {row["method"]: row["path_deg"] for row in before}
for method, turn in turns_two_keys.items():
    print(f"two keys, {method}: turns {turn:.3f}°")

# %%
fixed = keys_for("HumanoidRoot", [0, 0, 0], heading(270))
middle = advice[0].suggested_frame
fixed.set(middle, humocap.Pose.rest(skeleton).with_joint(skeleton, "HumanoidRoot", heading(135), degrees=True))
fixed_advice = fixed.check()
print(f"key added at frame {middle}; warnings: {fixed_advice or 'none'}")
after = hp.interpolation_table(fixed, "HumanoidRoot", ["euler", "slerp"])
turns_three_keys = {m: sum(r["path_deg"] for r in after.where(method=m)) for m in ("euler", "slerp")}
for method, turn in turns_three_keys.items():
    print(f"three keys, {method}: turns {turn:.3f}°")

# %% [markdown]
# The body's facing direction (+Z at rest) on the sphere: with two keys slerp swings back 90°
# (left); with the extra key it goes all the way round (right).

# %%
fig = plt.figure(figsize=(14, 5.5), layout="constrained")
hp.plot_sphere_path(spin, "HumanoidRoot", ["euler", "slerp"], ax=fig.add_subplot(1, 2, 1, projection="3d"))
hp.plot_sphere_path(fixed, "HumanoidRoot", ["euler", "slerp"], ax=fig.add_subplot(1, 2, 2, projection="3d"))
for ax, title in zip(fig.axes, ("two keys: 0° and 270°", "three keys: 0°, 135°, 270°")):
    ax.set_title(title)
    ax.view_init(elev=40, azim=-120)   # the same view for both

# %% [markdown]
# ## 5 · Gimbal lock on Euler sliders
# With the X-Y-Z order, the first slider turns about X, the second about the new Y, the third about
# the newest Z. At **Y = ±90°** the Z axis has been turned onto the X axis: the X and Z sliders now turn
# about the same axis and only their sum matters. One degree of freedom is **lost** — no slider turns
# the joint about the third direction — and the angles cannot be read back uniquely from the pose.

# %%
apart = {}   # Y → degrees between the poses (X, Z) = (30°, 0°) and (0°, 30°)
for y in (60, 90):
    a = quat_from_euler([30, y, 0], "XYZ", degrees=True)
    b = quat_from_euler([0, y, 30], "XYZ", degrees=True)
    apart[y] = np.degrees(quat_angle(a, b))
    print(f"Y = {y}°: (X, Z) = (30°, 0°) and (0°, 30°) are {apart[y]:.3f}° apart")

with warnings.catch_warnings(record=True) as read_back_warnings:
    warnings.simplefilter("always")
    read_back = euler_from_quat(quat_from_euler([30, 90, 0], "XYZ", degrees=True), "XYZ", degrees=True)
print("warning:", read_back_warnings[0].message)
print("read back: X = {:.3f}°, Y = {:.3f}°, Z = {:.3f}°".format(*read_back))


# %% [markdown]
# How much each slider turns the joint, per radian, is the **Jacobian** of the sliders: three columns
# (the axes the sliders turn about). Its singular values measure how many independent directions the
# sliders reach. At Y = 90° the smallest is 0: rank 2, a lost degree of freedom; near it, a small
# turn in the missing direction needs huge slider moves.

# %%
def slider_jacobian(angles_deg, order="XYZ", h=1e-6):
    # columns: the rotation (as a rotation vector, radians) per radian of each slider
    cols = []
    for k in range(3):
        step = np.zeros(3)
        step[k] = np.degrees(h)
        lo = quat_from_euler(np.subtract(angles_deg, step), order, degrees=True)
        hi = quat_from_euler(np.add(angles_deg, step), order, degrees=True)
        cols.append(rotvec_from_quat(quat_multiply(quat_conjugate(lo), hi)) / (2 * h))
    return np.column_stack(cols)


singular_values, ranks = {}, {}   # Y → the sliders' singular values at (30°, Y, 20°), and the rank
for y in (0, 45, 80, 89, 90):
    sv = singular_values[y] = np.linalg.svd(slider_jacobian([30, y, 20]), compute_uv=False)
    ranks[y] = np.sum(sv > 1e-4)
    print(f"Y = {y}°: singular values {sv[0]:.3f} {sv[1]:.3f} {sv[2]:.3f}, rank {ranks[y]}")

# %% [markdown]
# Near gimbal lock, **Euler lerp** wastes motion: two keys 20° apart whose Euler angles differ a lot
# (X from −90° to 90°, Z from 90° to −90°, Y through 90°) make the arm wander three times further than
# it needs to, at a speed that swings by 2.5×. The Euler panels are straight lines (that is all Euler
# lerp knows); the last panel shows the detour. The quaternion methods end on the *other* Euler
# triple of the same key, (−90°, 80°, 90°) instead of the dialled (90°, 100°, −90°): every orientation
# has two, (X + 180°, 180° − Y, Z + 180°) being the same as (X, Y, Z). Reading Euler angles back along
# the Euler-lerp path hits gimbal lock at Y = 90° (frame 36), and says so:

# %%
near_lock = keys_for("l_shoulder", [-90, 60, 90], [90, 100, -90])
with warnings.catch_warnings(record=True) as near_lock_warnings:
    warnings.simplefilter("always")
    fig = hp.plot_joint_angles(near_lock, "l_shoulder", ["euler", "slerp", "spline"])
print("warning:", near_lock_warnings[0].message if near_lock_warnings else "none")
near_lock_table = {r["method"]: r for r in hp.interpolation_table(near_lock, "l_shoulder", ["euler", "slerp"])}
for row in near_lock_table.values():
    print(f"near gimbal lock, {row['method']}: path {row['path_deg']:.3f}° vs geodesic {row['geodesic_deg']:.3f}°, "
          f"speed max/min {row['speed_ratio']:.3f}")


# %% [markdown]
# *Try it* — the Euler sliders of one joint. Each slider is nudged by 10°: near Y = ±90° the X and Z
# nudges do the same thing, and the smallest singular value goes to 0.

# %%
def nudges(X=30.0, Y=60.0, Z=20.0):
    q = quat_from_euler([X, Y, Z], "XYZ", degrees=True)
    turned = []
    for k in range(3):
        e = np.array([X, Y, Z])
        e[k] += 10
        turned.append(quat_from_euler(e, "XYZ", degrees=True))
    print("nudging X, Y, Z by 10° turns the joint by",
          ", ".join(f"{np.degrees(quat_angle(q, t)):.1f}°" for t in turned))
    x_then_z = quat_angle(turned[0], turned[2])
    print(f"the X nudge and the Z nudge end {np.degrees(x_then_z):.1f}° apart (0° = the same axis)")
    print("singular values:", np.round(np.linalg.svd(slider_jacobian([X, Y, Z]), compute_uv=False), 3))


slider = lambda name, lo, hi, v: widgets.FloatSlider(value=v, min=lo, max=hi, step=1, description=name)  # noqa: E731
widgets.interact(nudges, X=slider("X (°)", -180, 180, 30), Y=slider("Y (°)", -90, 90, 60),
                 Z=slider("Z (°)", -180, 180, 20));

# %% [markdown]
# ## 6 · Summary
# nlerp's error grows with the angle between keys; for keys a few degrees apart it is negligible:

# %%
t = np.linspace(0, 1, 201)
nlerp_off = {}   # angle between the keys → degrees nlerp is off slerp, at worst
for turn in (10, 45, 90, 170):
    turn_slice = hp.quaternion_slice_data([1, 0, 0, 0], quat_from_axis_angle([0, 0, 1], np.radians(turn)), t)
    nlerp_off[turn] = np.abs(turn_slice.nlerp_deg - turn_slice.slerp_deg).max()
    print(f"keys {turn}° apart: nlerp is off slerp by up to {nlerp_off[turn]:.3f}°")

# %% [markdown]
# | method | path | speed | use it for |
# |---|---|---|---|
# | `euler` | detours when several axes change; wanders near gimbal lock | uneven | showing why not |
# | `axis_angle` | exact about one axis, off the geodesic otherwise | nearly even | — |
# | `nlerp` | the geodesic | slow–fast–slow, worse for big turns | keys a few degrees apart (cheap) |
# | `slerp` | the geodesic | constant per segment, jumps at keys | humocap's default |
# | `spline` | smooth through all keys | continuous through keys | fluid motion from sparse keys |
#
# Whatever the method: the quaternion methods take the **short way** between two keys, so a turn of
# more than 180° needs a key in between — `KeyframeSet.check()` tells you where.
