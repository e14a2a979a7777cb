"""suggest_keys: the bound holds for every method on real clips, known answers on synthetic
motion, the minimum against brute force, and fewer keys than uniform spacing."""

from __future__ import annotations

import itertools
from pathlib import Path

import numpy as np
import pytest

import humocap
from humocap.advice import rebuild, suggest_keys, uniform_keys
from humocap.errors import HumocapError
from humocap.interpolation import METHODS
from humocap.rotations import quat_angle, quat_from_axis_angle, quat_from_euler
from humocap.study import best_uniform_every, glitch_joints, load_clip, resample

BVH = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "bvh"


# ----------------------------------------------------------------------------- helpers
def chain_skeleton(n: int = 3) -> humocap.Skeleton:
    """Root and a chain of unit-length segments straight up (+Y)."""
    names = ["root"] + [f"j{i}" for i in range(1, n)]
    offsets = np.array([[0.0, 1.0, 0.0]] * n)
    return humocap.Skeleton(names, np.arange(-1, n - 1), offsets, symmetric=False)


def one_joint_motion(angles: np.ndarray, axis=(0.0, 0.0, 1.0), joint: int = 1, n: int = 3,
                     fps: float = 30.0) -> humocap.Motion:
    """Every joint still except ``joint``, which turns about ``axis`` by ``angles`` (rad)."""
    sk = chain_skeleton(n)
    q = np.tile([1.0, 0.0, 0.0, 0.0], (len(angles), n, 1))
    q[:, joint] = quat_from_axis_angle(np.asarray(axis, float), np.asarray(angles, float))
    return humocap.Motion(np.zeros((len(angles), 3)), q, fps, sk)


def keyframe_errors(motion: humocap.Motion, keys, method: str) -> tuple[np.ndarray, np.ndarray]:
    """Rotation (deg, (F, J)) and root position (m, (F,)) errors of the *public* path:
    a KeyframeSet with the motion's poses at ``keys``, interpolated by ``method``."""
    ks = humocap.KeyframeSet(motion.skeleton, fps=motion.fps, n_frames=len(motion))
    for k in keys:
        ks.set(int(k), motion.pose(int(k)))
    rebuilt = ks.interpolate(method)
    rot = np.degrees(quat_angle(rebuilt.rotations, motion.rotations))
    pos = np.linalg.norm(rebuilt.root_positions - motion.root_positions, axis=1)
    return rot, pos


@pytest.fixture(scope="module")
def clips():
    """Three real clips at video rate: a native 30 fps dab, and a cartwheel and a walk
    resampled from ~120 fps; with the walk's glitchy thumb left out."""
    out = {}
    _, dab = load_clip(BVH / "ad_fair1_dab_30fps.bvh")
    out["dab"] = (dab, None)
    _, cart = load_clip(BVH / "ad_cartwheel_clean.bvh")
    out["cartwheel@30"] = (resample(cart, 30.0), None)
    _, walk = load_clip(BVH / "cmu_131_01_walk.bvh")
    bad = glitch_joints(walk)
    assert [walk.skeleton.joint_names[j] for j in bad] == ["RThumb"]
    keep = [j for j in range(len(walk.skeleton)) if j not in bad]
    out["walk@30"] = (resample(walk, 30.0), keep)
    return out


# ----------------------------------------------------------------------------- the bound
@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("clip", ["dab", "cartwheel@30", "walk@30"])
def test_bound_holds_on_real_clips_for_every_method(clips, clip, method):
    motion, joints = clips[clip]
    bound = 5.0
    keys = suggest_keys(motion, bound, method, joints=joints)
    assert keys[0] == 0 and keys[-1] == len(motion) - 1
    assert keys == sorted(set(keys))
    rot, _ = keyframe_errors(motion, keys, method)
    cols = slice(None) if joints is None else joints
    assert rot[:, cols].max() <= bound + 1e-9
    # and it is not trivially every frame
    assert len(keys) < 0.75 * len(motion)


@pytest.mark.parametrize("method", ["slerp", "spline", "euler"])
def test_bound_holds_at_120fps_with_a_position_bound(method):
    _, motion = load_clip(BVH / "ad_cartwheel_clean.bvh")
    keys = suggest_keys(motion, 3.0, method, max_position_m=0.01)
    rot, pos = keyframe_errors(motion, keys, method)
    assert rot.max() <= 3.0 + 1e-9
    assert pos.max() <= 0.01 + 1e-12
    if method != "spline":
        # a minimum under one more constraint is no smaller (the spline's keys come from a
        # heuristic repair, which has no such guarantee)
        assert len(suggest_keys(motion, 3.0, method)) <= len(keys)


@pytest.mark.parametrize("clip", ["dab", "cartwheel@30", "walk@30"])
def test_fewer_keys_than_uniform_spacing_for_the_same_bound(clips, clip):
    motion, joints = clips[clip]
    for bound in (5.0, 15.0):
        keys = suggest_keys(motion, bound, "slerp", joints=joints)
        every = best_uniform_every(motion, bound, "slerp", joints=joints)
        uniform = uniform_keys(len(motion), every)
        # the best uniform spacing (every spacing tried, longest first) meets the bound,
        # checked independently, with more keys than suggested
        rot, _ = keyframe_errors(motion, uniform, "slerp")
        cols = slice(None) if joints is None else joints
        assert rot[:, cols].max() <= bound + 1e-9
        assert len(keys) < len(uniform), (bound, len(keys), len(uniform), every)


# ----------------------------------------------------------------------------- known answers
def test_constant_speed_about_one_axis_needs_only_the_ends_with_slerp_not_nlerp():
    f = 61
    motion = one_joint_motion(np.radians(np.linspace(0.0, 150.0, f)))     # 2.5° per frame
    for method in ("slerp", "spline", "axis_angle", "euler"):
        # slerp and the spline (which reduces to it) follow a constant-speed turn exactly;
        # about a coordinate axis from the rest pose, so do axis-angle and Euler lerp
        assert suggest_keys(motion, 0.01, method) == [0, f - 1], method
    keys = suggest_keys(motion, 0.01, "nlerp")
    assert len(keys) > 2                                # nlerp lags, then hurries
    rot, _ = keyframe_errors(motion, keys, "nlerp")
    assert rot.max() <= 0.01 + 1e-9
    # nlerp over the whole 150° turn is off by up to 4.51° (near t = 0.2 and 0.8)
    assert suggest_keys(motion, 4.6, "nlerp") == [0, f - 1]
    assert len(suggest_keys(motion, 4.4, "nlerp")) > 2


def test_constant_speed_about_a_tilted_axis_defeats_euler_lerp_only():
    f = 41
    axis = np.array([1.0, 1.0, 1.0])
    motion = one_joint_motion(np.radians(np.linspace(0.0, 120.0, f)), axis=axis)
    assert suggest_keys(motion, 0.01, "slerp") == [0, f - 1]
    assert suggest_keys(motion, 0.01, "axis_angle") == [0, f - 1]   # from the rest pose: exact
    assert len(suggest_keys(motion, 0.5, "euler")) > 2


def test_a_still_motion_needs_two_keys_and_tiny_motions_one_frame_apart_are_handled():
    sk = chain_skeleton()
    still = humocap.Motion(np.zeros((50, 3)), np.tile([1.0, 0, 0, 0], (50, 3, 1)), 30, sk)
    for method in METHODS:
        assert suggest_keys(still, 1e-6, method) == [0, 49]
    assert suggest_keys(humocap.Motion(np.zeros((1, 3)), np.tile([1.0, 0, 0, 0], (1, 3, 1)), 30, sk),
                        1.0) == [0]
    assert suggest_keys(humocap.Motion(np.zeros((2, 3)), np.tile([1.0, 0, 0, 0], (2, 3, 1)), 30, sk),
                        1.0) == [0, 1]


def test_a_quadratic_turn_needs_keys_where_the_error_would_pass_the_bound():
    # angle c t²: a slerp segment of n frames is off by c n² / 4 in its middle, so a bound
    # of B allows segments of up to 2 sqrt(B / c) frames wherever they are
    c = np.radians(0.02)                                    # rad per frame²
    f = 81
    motion = one_joint_motion(c * np.arange(f) ** 2)
    bound = 2.1
    keys = suggest_keys(motion, bound, "slerp")
    longest = 2 * np.sqrt(np.radians(bound) / c)           # 20.5: segments of 20 frames
    assert np.diff(keys).max() <= longest + 1e-9
    assert len(keys) == int(np.ceil((f - 1) / np.floor(longest))) + 1   # 4 segments of 20


def test_a_flip_forces_keys_on_both_sides_unless_the_joint_is_left_out():
    f = 40
    angles = np.radians(np.linspace(0.0, 30.0, f))
    motion = one_joint_motion(angles)
    q = motion.rotations.copy()
    q[20:, 2] = quat_from_axis_angle([1.0, 0.0, 0.0], np.pi * 0.95)     # joint 2 flips at 20
    flipped = humocap.Motion(motion.root_positions, q, motion.fps, motion.skeleton)
    assert glitch_joints(flipped) == [2]
    keys = suggest_keys(flipped, 1.0, "slerp")
    assert {19, 20} <= set(keys)
    assert suggest_keys(flipped, 1.0, "slerp", joints=["root", "j1"]) == [0, f - 1]


def test_max_gap_is_respected():
    motion = one_joint_motion(np.radians(np.linspace(0.0, 60.0, 100)))
    keys = suggest_keys(motion, 1.0, "slerp", max_gap=30)
    assert np.diff(keys).max() <= 30
    assert len(keys) == 5                                    # 99 frames in gaps of <= 30


# ----------------------------------------------------------------------------- optimality
def _brute_force_minimum(motion, bound, method):
    """Fewest keys by trying every subset, fewest first (small clips only)."""
    f = len(motion)
    for k in range(2, f + 1):
        for inner in itertools.combinations(range(1, f - 1), k - 2):
            keys = [0, *inner, f - 1]
            rot = np.degrees(quat_angle(rebuild(motion, keys, method).rotations, motion.rotations))
            if rot.max() <= bound:
                return k
    raise AssertionError("unreachable: every frame a key is exact")


@pytest.mark.parametrize("method", ["slerp", "nlerp", "euler", "axis_angle"])
@pytest.mark.parametrize("seed", [1, 2, 3])
def test_the_dp_finds_the_minimum_found_by_brute_force(method, seed):
    rng = np.random.default_rng(seed)
    f = 11
    sk = chain_skeleton(3)
    # a smooth random wander of every joint: cumulative random angular velocities
    eul = np.cumsum(np.cumsum(rng.normal(0, 0.04, (f, 3, 3)), axis=0), axis=0)
    q = quat_from_euler(eul, "XYZ")
    motion = humocap.Motion(np.zeros((f, 3)), q, 30.0, sk)
    ends_only = np.degrees(quat_angle(rebuild(motion, [0, f - 1], method).rotations, q)).max()
    bound = max(1.0, ends_only / 3)                       # something between 2 keys and all
    keys = suggest_keys(motion, bound, method)
    rot, _ = keyframe_errors(motion, keys, method)
    assert rot.max() <= bound + 1e-9
    assert len(keys) == _brute_force_minimum(motion, bound, method)


def test_no_more_keys_than_greedy_on_a_real_clip(clips):
    """Greedy: from each key, extend the segment frame by frame while it stays within the
    bound (slerp computed here independently, by humocap.interpolation.slerp)."""
    motion, _ = clips["dab"]
    bound = np.radians(5.0)
    q = motion.rotations
    greedy, a, f = [0], 0, len(motion)
    while a < f - 1:
        b = a + 1
        while b + 1 < f:
            u = (np.arange(a + 1, b + 1) - a) / (b + 1 - a)
            mid = humocap.interpolation.slerp(q[a][None], q[b + 1][None], u[:, None])
            if quat_angle(mid, q[a + 1:b + 1]).max() > bound:
                break
            b += 1
        greedy.append(b)
        a = b
    keys = suggest_keys(motion, 5.0, "slerp")
    assert len(keys) <= len(greedy)


# ----------------------------------------------------------------------------- errors
def test_bad_arguments_are_refused_with_clear_messages():
    motion = one_joint_motion(np.zeros(10))
    with pytest.raises(HumocapError, match="max_error_deg"):
        suggest_keys(motion, 0.0)
    with pytest.raises(HumocapError, match="max_error_deg"):
        suggest_keys(motion, float("nan"))
    with pytest.raises(HumocapError, match="method"):
        suggest_keys(motion, 1.0, "lerp")
    with pytest.raises(HumocapError, match="motion"):
        suggest_keys(np.zeros((10, 3, 4)), 1.0)
    with pytest.raises(HumocapError, match="max_position_m"):
        suggest_keys(motion, 1.0, max_position_m=-1)
    with pytest.raises(HumocapError, match="max_gap"):
        suggest_keys(motion, 1.0, max_gap=0)
    with pytest.raises(HumocapError, match="joints"):
        suggest_keys(motion, 1.0, joints=[7])
    with pytest.raises(HumocapError):
        suggest_keys(motion, 1.0, joints=["nope"])
    with pytest.raises(HumocapError, match="every"):
        uniform_keys(10, 0)
    with pytest.raises(HumocapError, match="keys"):
        rebuild(motion, [3, 1])


def test_rebuild_is_what_a_keyframe_set_interpolates(clips):
    motion, _ = clips["cartwheel@30"]
    keys = uniform_keys(len(motion), 7)
    for method in METHODS:
        ours = rebuild(motion, keys, method)
        ks = humocap.KeyframeSet(motion.skeleton, fps=motion.fps, n_frames=len(motion))
        for k in keys:
            ks.set(int(k), motion.pose(int(k)))
        theirs = ks.interpolate(method)
        assert np.degrees(quat_angle(ours.rotations, theirs.rotations)).max() < 1e-9, method
        np.testing.assert_allclose(ours.root_positions, theirs.root_positions, atol=1e-12)


def test_suggest_keys_bounds_must_be_numbers():
    # before: suggest_keys(motion, "5") raised a numpy TypeError
    sk = humocap.Skeleton.humanoid()
    motion = humocap.Motion(np.zeros((10, 3)), np.tile([1.0, 0, 0, 0], (10, len(sk), 1)), 30.0, sk)
    for bad in ("5", None, True, -1.0, float("nan")):
        with pytest.raises(HumocapError, match="max_error_deg: expected a positive angle in degrees"):
            suggest_keys(motion, bad)
    with pytest.raises(HumocapError, match="max_position_m"):
        suggest_keys(motion, 5.0, max_position_m="0.1")
