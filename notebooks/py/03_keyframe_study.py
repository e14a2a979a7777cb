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
# # 03 · Key-frame study: how few keys, and which interpolation?
#
# The method humocap follows poses a key every ~18 frames (78 keys for ~1400 frames) and
# interpolates by **slerp**, claiming that so few keys suffice and that slerp beats Euler-angle,
# axis-angle and normalised-quaternion (**nlerp**) interpolation. Here we measure it on real motion
# capture (`../shared/data/bvh`: CMU clips at 120 fps, a cartwheel at 119.88 fps, a dab and jumping
# jacks at 30 fps):
#
# 1. take the captured pose every N frames (and the last frame) as the keys,
# 2. rebuild every frame from them with each method, exactly as `KeyframeSet.interpolate` does,
# 3. compare with the capture: joint rotation error (geodesic angle, degrees), joint position error
#    (mm, forward kinematics on the file's skeleton) and smoothness (RMS angular acceleration).
#
# Video is ~30 fps and fast motion is where methods differ, so each 120 fps clip is also studied
# resampled to 30 fps. Finally `humocap.advice.suggest_keys` places the fewest keys for an error
# bound, against uniform spacing. The same study, as a command, writes
# [`docs/keyframe_study.md`](../docs/keyframe_study.md): `humocap study ../shared/data/bvh --out docs/keyframe_study.md`.

# %%
import time
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
from IPython.display import Markdown, display

import humocap.plots as hp
from humocap import study
from humocap.advice import suggest_keys, uniform_keys, rebuild, rotation_errors

DATA = Path("../../shared/data/bvh")           # the shared test data beside the repository
paths = sorted(DATA.glob("*.bvh"))
print(f"{len(paths)} clips:", ", ".join(p.stem for p in paths))

t0 = time.perf_counter()
result = study.run_study(paths, everys=(6, 12, 18, 24, 36), bounds_deg=(5.0,), workers=2,
                         progress=lambda done, total, cs: print(f"  [{done}/{total}] {cs[0].name}"))
print(f"study: {len(result.clips)} clip studies in {time.perf_counter() - t0:.1f} s "
      f"({result.cpu_seconds:.1f} s of CPU time on {result.workers} workers)")

# %% [markdown]
# ## One key every 18 frames
#
# Mean / worst rotation error over all joints and frames, per method (the worst in bold). Joints
# whose capture flips by more than 90° from one frame to the next (the right thumb of the two
# CMU subject-131 clips) are left out: no key spacing can follow capture noise.

# %%
N = result.headline_every
display(Markdown(study.headline_table(result)))
for c in result.clips:
    r = c.by_every[N]
    for m in result.methods:
        x = r[m]
        print(f"N={N} {c.name} {m}: mean {x.mean_rot_deg:.3f} deg, worst {x.max_rot_deg:.2f} deg, "
              f"p99 {x.p99_rot_deg:.2f} deg, worst position {x.max_pos_mm:.0f} mm, "
              f"rms acc {x.rms_acc_deg_s2:.0f} deg/s2")

# %% [markdown]
# The same keys, 120 fps against 30 fps: N frames is N/120 s in one case and N/30 s in the other, and
# the error follows the time between keys.

# %%
rate = {c.name: fps for fps, group in study.rate_groups(result).items() for c in group}
for c in result.clips:
    low = result.resampled_of(c)                 # the same clip resampled to 30 fps
    if low is not None:
        a, b = c.by_every[N]["slerp"], low.by_every[N]["slerp"]
        print(f"{rate[c.name]:g} vs {rate[low.name]:g} fps, {c.name}: slerp mean {a.mean_rot_deg:.2f} -> {b.mean_rot_deg:.2f} deg "
              f"({b.mean_rot_deg / a.mean_rot_deg:.1f}x), worst {a.max_rot_deg:.1f} -> {b.max_rot_deg:.1f} deg")

# %% [markdown]
# ## Error against the key spacing N
#
# One panel per clip, one line per method; the grey line is N = 18. Mean error first, then the worst.

# %%
fig = hp.plot_error_vs_n(result, "mean_rot_deg")
fig = hp.plot_error_vs_n(result, "max_rot_deg")
for c in result.clips:
    curve = ", ".join(f"N={e}: {c.by_every[e]['slerp'].mean_rot_deg:.2f}" for e in result.everys)
    print(f"slerp mean error vs N, {c.name}: {curve}")

# %% [markdown]
# ## Where does the worst error come from?
#
# For each method at N = 18, the worst joint and frame, the angle between the two keys around it,
# and how far the captured joint actually turns between those keys (sum of frame-to-frame angles).
# A path much longer than the turn means the joint does not move along one great-circle arc
# between the keys, and no interpolation of two keys can follow it.

# %%
for c in result.clips:
    r = c.by_every[N]
    for m in ("euler", "slerp"):
        x = r[m]
        print(f"worst N={N} {c.name} {m}: {x.max_rot_deg:.1f} deg at {x.max_rot_joint} frame "
              f"{x.max_rot_frame}; keys {x.worst_turn_deg:.0f} deg apart, captured path "
              f"{x.worst_path_deg:.0f} deg")

# %% [markdown]
# ## `suggest_keys` against uniform spacing
#
# For a bound of 5° on every joint and frame, `suggest_keys` (a dynamic programme over the segments
# that stay within the bound; see `humocap.advice`) against the longest uniform spacing that also
# meets it, and against uniform keys no more numerous than the suggested ones.

# %%
for c in result.clips:
    for a in c.advice:
        print(f"advice {c.name} {a.method} {a.bound_deg:g} deg: suggested {a.suggested_keys} keys "
              f"(longest gap {a.suggested_max_gap}), uniform {a.uniform_keys} keys (N={a.uniform_every}); "
              f"uniform with {a.same_keys} keys: worst {a.same_keys_max_deg:.1f} deg")

# %% [markdown]
# What the suggestion looks like on the dab (30 fps): the angular speed of the fastest joint, the
# suggested keys (slerp, 5°) and one key every 18 frames, and the worst joint error of each rebuild.
# The suggestion is dense in the fast twists and sparse in the still stretches.

# %%
_, dab = study.load_clip(DATA / "ad_fair1_dab_30fps.bvh")
keys = suggest_keys(dab, 5.0, "slerp")
uniform = uniform_keys(len(dab), N)
speed = np.degrees(rotation_errors(dab.rotations[:-1], dab.rotations[1:])) * dab.fps
fastest = int(np.argmax(speed.max(axis=0)))
err_s = np.degrees(rotation_errors(rebuild(dab, keys, "slerp"), dab)).max(axis=1)
err_u = np.degrees(rotation_errors(rebuild(dab, uniform, "slerp"), dab)).max(axis=1)

fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(11, 5.5), sharex=True)
ax1.plot(np.arange(1, len(dab)) - 0.5, speed[:, fastest], color="0.3")
ax1.vlines(keys, 0, speed.max() * 0.15, color="tab:green", lw=0.8, label=f"suggested ({len(keys)} keys)")
ax1.vlines(uniform, speed.max() * 0.85, speed.max(), color="tab:red", lw=1.5, label=f"every {N} ({len(uniform)} keys)")
ax1.set(ylabel="deg/s", title=f"dab: angular speed of {dab.skeleton.joint_names[fastest]}")
ax1.legend(loc="upper left", fontsize=8)
ax2.plot(err_u, color="tab:red", label=f"every {N} frames")
ax2.plot(err_s, color="tab:green", label="suggested, 5°")
ax2.set(xlabel="frame (30 fps)", ylabel="worst joint error (deg)", yscale="log")
ax2.legend(fontsize=8)
fig.tight_layout()
print(f"dab: suggested {len(keys)} keys, worst {err_s.max():.2f} deg; every {N} frames: "
      f"{len(uniform)} keys, worst {err_u.max():.1f} deg")

# %% [markdown]
# ## Conclusion
#
# Generated from the numbers above (`humocap.study.conclusion`), so it says what the data says —
# also where that is not what the method claims.

# %%
text = study.conclusion(result)
display(Markdown(text))
print("CONCLUSION")
print(text)
