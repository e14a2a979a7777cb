"""Benchmark: rotation interpolation and forward kinematics, side by side in one process.

The reference workload is one clip of the built-in humanoid: 1400 frames, 78 key frames
(uneven spacing), 16 joints.  Contenders:

* ``humocap.interpolate_rotations(key_times, key_quats (K, J, 4), times, method)`` for
  each of the five methods, one call for all joints;
* scipy's ``Slerp(key_times, rotations)(times)`` and ``RotationSpline(...)(times)``
  looped over the joints (construction and evaluation both timed, as a user pays both);
* ``humocap.forward_kinematics`` of the 1400 interpolated poses against a
  straightforward per-frame, per-joint Python loop written here.

The contenders run interleaved (every one once per round, in a shuffled order) so that
machine noise hits all of them alike; the table gives the median and 90th percentile per
contender and the ratios of medians, with PASS/FAIL against the targets.  Results are
checked for agreement before anything is timed.

Usage::

    PYTHONPATH=. python benchmarks/bench_interpolation.py [--quick] [--write] [--rounds N]

``--write`` replaces (or adds) the section below in ``benchmarks/RESULTS.md``, keeping
the other benchmarks' sections.  The exit code is 0 whether or not a target is met (this
is a measurement, not a test); it is 1 only when the contenders disagree.
"""

from __future__ import annotations

import argparse
import datetime
import gc
import os
import resource
import sys
import time
from pathlib import Path

import numpy as np
import scipy
from results import machine_info as _machine_line
from results import publish
from scipy.spatial.transform import RotationSpline, Slerp

from humocap import METHODS, Skeleton, forward_kinematics, interpolate_rotations
from humocap.rotations import quat_angle, quat_from_rotation, quat_from_rotvec, rotation_from_quat

N_FRAMES, N_KEYS = 1400, 78
MAX_KEY_ANGLE = np.radians(60.0)
ROUNDS, QUICK_ROUNDS = 40, 5
SECTION = "## Interpolation and forward kinematics"
RESULTS = Path(__file__).resolve().with_name("RESULTS.md")

# (label, numerator, denominator, target, "min" = ratio must reach it / "max" = must not exceed it)
RATIOS = [
    ("scipy Slerp per joint / humocap slerp", "scipy Slerp (per joint)", "humocap slerp", 5.0, "min"),
    ("scipy RotationSpline per joint / humocap spline", "scipy RotationSpline (per joint)",
     "humocap spline", 5.0, "min"),
    ("humocap slerp / humocap nlerp", "humocap slerp", "humocap nlerp", 2.5, "max"),
    ("per-frame FK loop / vectorised FK", "FK per-frame loop", "humocap forward_kinematics", None, None),
]


# ----------------------------------------------------------------------------- workload
def workload():
    """Skeleton, key times (K,), key quaternions (K, J, 4), query times (T,), root path (T, 3)."""
    skeleton = Skeleton.humanoid()
    rng = np.random.default_rng(7)
    inner = rng.choice(np.arange(1, N_FRAMES - 1), N_KEYS - 2, replace=False)
    key_times = np.sort(np.concatenate([[0, N_FRAMES - 1], inner])).astype(float)
    # smooth-ish: each joint's rotation vector follows random sinusoids (periods of 150 to 600
    # frames) within 60° of rest, sampled at the keys; keys a frame apart are then close, as
    # in real motion (independent random keys a frame apart make any spline overshoot wildly)
    shape = (len(skeleton), 3)
    period, phase = rng.uniform(150, 600, shape), rng.uniform(0, 2 * np.pi, shape)
    amplitude = rng.uniform(0.3, 1.0, shape) * MAX_KEY_ANGLE / np.sqrt(3)
    key_quats = quat_from_rotvec(amplitude * np.sin(2 * np.pi * key_times[:, None, None] / period + phase))
    times = np.arange(N_FRAMES, dtype=float)
    walk = np.column_stack([0.3 * np.sin(times / 200), 0.02 * np.sin(times / 15), times / 700])
    return skeleton, key_times, key_quats, times, skeleton.offsets[0] + walk


def _matrix(q):
    w, x, y, z = q
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


def fk_per_frame(skeleton, root_positions, rotations):
    """The straightforward way: per frame, per joint, ``T_j = T_parent · Translate(offset_j) · R(q_j)``."""
    n_frames, n_joints = rotations.shape[:2]
    transforms = np.empty((n_frames, n_joints, 4, 4))
    for f in range(n_frames):
        for j in range(n_joints):
            local = np.eye(4)
            local[:3, :3] = _matrix(rotations[f, j])
            p = skeleton.parents[j]
            if p < 0:
                local[:3, 3] = root_positions[f]
                transforms[f, j] = local
            else:
                local[:3, 3] = skeleton.offsets[j]
                transforms[f, j] = transforms[f, p] @ local
    return transforms[..., :3, 3], transforms


# ----------------------------------------------------------------------------- checks
def check_agreement(skeleton, key_times, key_quats, times, root, rotations_scipy, ours):
    """Exit (code 1) if the contenders do not compute the same thing; return notes.

    ``ours`` is humocap's slerp at ``times``; ``rotations_scipy`` the keys, one scipy
    ``Rotation`` of K keys per joint.
    """
    def fail(msg):
        raise SystemExit(f"benchmark aborted, contenders disagree: {msg}")

    theirs = np.stack([quat_from_rotation(Slerp(key_times, r)(times)) for r in rotations_scipy], axis=1)
    err = quat_angle(ours, theirs).max()
    if not err < 1e-9:
        fail(f"humocap slerp vs scipy Slerp: max angle {err:.3g} rad")
    for method in METHODS:  # every method passes through its keys (the spline's only check)
        at_keys = quat_angle(interpolate_rotations(key_times, key_quats, key_times, method), key_quats).max()
        if not at_keys < 1e-9:
            fail(f"humocap {method} misses its keys by {at_keys:.3g} rad")
    spline = interpolate_rotations(key_times, key_quats, times, "spline")
    scipy_spline = np.stack([quat_from_rotation(RotationSpline(key_times, r)(times))
                             for r in rotations_scipy], axis=1)
    pos, tf = forward_kinematics(skeleton, root, ours)
    pos_loop, tf_loop = fk_per_frame(skeleton, root, ours)
    fk_err = max(np.abs(pos - pos_loop).max(), np.abs(tf - tf_loop).max())
    if not fk_err < 1e-12:
        fail(f"forward_kinematics vs per-frame loop: max difference {fk_err:.3g}")
    return [f"humocap slerp = scipy Slerp to {err:.1e} rad; all five methods hit the keys to 1e-9 rad; "
            f"vectorised FK = per-frame FK to {fk_err:.1e} m.",
            f"humocap spline (C1 cubic) vs scipy RotationSpline (C2): different curves through the "
            f"same keys, up to {np.degrees(quat_angle(spline, scipy_spline).max()):.2f}° apart."]


# ----------------------------------------------------------------------------- timing
def time_interleaved(contenders, rounds, seed=0):
    """Seconds and minor page faults per call, two ``{name: (rounds,) array}``.

    Each round runs every contender once, in a freshly shuffled order; one warm-up call
    each first; garbage collection off (as timeit).  Page faults are counted because
    large temporaries whose memory the allocator hands back to the OS after each call
    are faulted in again on the next, which can cost as much as the arithmetic.
    """
    names = list(contenders)
    order_rng = np.random.default_rng(seed)
    samples = {name: np.empty(rounds) for name in names}
    faults = {name: np.empty(rounds) for name in names}
    for fn in contenders.values():
        fn()
    gc_was_enabled = gc.isenabled()
    gc.disable()
    try:
        for r in range(rounds):
            for i in order_rng.permutation(len(names)):
                fn = contenders[names[i]]
                faults_before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
                start = time.perf_counter()
                fn()
                samples[names[i]][r] = time.perf_counter() - start
                faults[names[i]][r] = resource.getrusage(resource.RUSAGE_SELF).ru_minflt - faults_before
    finally:
        if gc_was_enabled:
            gc.enable()
    return samples, faults


# ----------------------------------------------------------------------------- report
def machine_info() -> str:
    return (_machine_line(f"numpy {np.__version__}, scipy {scipy.__version__}")
            + f"; OPENBLAS_CORETYPE={os.environ.get('OPENBLAS_CORETYPE', '(not set)')}")


def report(samples, faults, rounds, notes):
    """Markdown lines (printed and written alike) and the list of failed targets."""
    ms = {name: s * 1e3 for name, s in samples.items()}
    lines = [f"Workload: {N_FRAMES} frames, {N_KEYS} keys (uneven, seed 7), {len(Skeleton.humanoid())} "
             f"joints (`Skeleton.humanoid()`), key rotations within {np.degrees(MAX_KEY_ANGLE):.0f}° of rest; "
             f"{rounds} interleaved rounds.", "",
             "| contender | median ms | p90 ms | page faults per call |", "|---|---:|---:|---:|"]
    lines += [f"| {name} | {np.median(t):.3f} | {np.percentile(t, 90):.3f} | {np.median(faults[name]):.0f} |"
              for name, t in ms.items()]
    lines += ["", "| ratio of medians | ratio | per-round p10–p90 | target | result |",
              "|---|---:|---:|---:|---|"]
    failed = []
    for label, num, den, target, kind in RATIOS:
        ratio = np.median(ms[num]) / np.median(ms[den])
        lo, hi = np.percentile(ms[num] / ms[den], [10, 90])  # same round: same machine state
        if target is None:
            want, verdict = "—", "(info)"
        else:
            ok = ratio >= target if kind == "min" else ratio <= target
            want, verdict = f"{'≥' if kind == 'min' else '≤'} {target:g}×", "PASS" if ok else "**FAIL**"
            if not ok:
                failed.append(f"{label} = {ratio:.2f}×, target {want}")
        lines.append(f"| {label} | {ratio:.2f}× | {lo:.2f}–{hi:.2f}× | {want} | {verdict} |")
    return lines + [""] + [f"- {n}" for n in notes], failed


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help=f"{QUICK_ROUNDS} rounds instead of {ROUNDS}")
    parser.add_argument("--write", action="store_true", help=f"write the results to {RESULTS.name}")
    parser.add_argument("--rounds", type=int, help="number of interleaved rounds (overrides --quick)")
    args = parser.parse_args(argv)
    rounds = args.rounds if args.rounds is not None else QUICK_ROUNDS if args.quick else ROUNDS
    if rounds < 1:
        parser.error("--rounds: expected at least 1")

    skeleton, key_times, key_quats, times, root = workload()
    rotations_scipy = [rotation_from_quat(key_quats[:, j]) for j in range(len(skeleton))]  # outside timing
    poses = interpolate_rotations(key_times, key_quats, times, "slerp")
    notes = check_agreement(skeleton, key_times, key_quats, times, root, rotations_scipy, poses)

    def humocap_method(method):
        return lambda: interpolate_rotations(key_times, key_quats, times, method)

    contenders = {f"humocap {m}": humocap_method(m) for m in METHODS}
    contenders["scipy Slerp (per joint)"] = lambda: [Slerp(key_times, r)(times) for r in rotations_scipy]
    contenders["scipy RotationSpline (per joint)"] = lambda: [RotationSpline(key_times, r)(times)
                                                              for r in rotations_scipy]
    contenders["humocap forward_kinematics"] = lambda: forward_kinematics(skeleton, root, poses)
    contenders["FK per-frame loop"] = lambda: fk_per_frame(skeleton, root, poses)

    print(f"timing {len(contenders)} contenders, {rounds} interleaved rounds ...", flush=True)
    samples, faults = time_interleaved(contenders, rounds)
    body, failed = report(samples, faults, rounds, notes)
    stamp = datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%d %H:%M UTC")
    command = " ".join(["python benchmarks/bench_interpolation.py"] + (argv if argv is not None else sys.argv[1:]))
    body = [f"Run {stamp}{' (quick: fewer than 30 rounds)' if rounds < 30 else ''}: `{command}`.",
            "", f"Machine: {machine_info()}.", ""] + body
    publish(SECTION, body, failed, args.write)
    return 0


if __name__ == "__main__":
    sys.exit(main())
