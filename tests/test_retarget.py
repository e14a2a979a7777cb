"""Retargeting real motion capture onto the humanoid, and key frames from a motion.

Bone directions are checked independently of humocap.retarget: source and humanoid
joint positions come from forward kinematics, the bones are listed here, and the
source points of the ``<leaf>_end`` keys follow the documented rule (the mapped joint,
else the source joint's segment end).
"""

from __future__ import annotations

import functools

import numpy as np
import pytest
from conftest import SHARED_DATA, assert_quat_equal

from humocap import HumocapError, Motion, Skeleton, forward_kinematics
from humocap.io import bvh
from humocap.retarget import FAMILIES, guess_family, guess_mapping, keys_from_motion, retarget
from humocap.rotations import matrix_from_quat, quat_from_axis_angle

#: (file, up axis, family) of every real clip
CLIPS = {
    "walk": ("cmu_131_01_walk.bvh", "y", "cmu"),
    "hop": ("cmu_131_03_hop.bvh", "y", "cmu"),
    "playground": ("cmu_01_01_original_cgspeed.bvh", "y", "cmu"),
    "jumping_jacks": ("ad_cmu1_jumping_jacks_30fps.bvh", "y", "cmu"),
    "cartwheel": ("ad_cartwheel_clean.bvh", "z", "asf"),
    "dab": ("ad_fair1_dab_30fps.bvh", "z", "mixamo"),
}

#: the humanoid's bones, as (start, end) points: joints or ends of leaf segments
BONES = [
    ("HumanoidRoot", "vl5"), ("r_hip", "l_hip"), ("vl5", "skullbase"),
    ("skullbase", "skullbase_end"),
    *[(f"{s}_{a}", f"{s}_{b}") for s in "lr" for a, b in (
        ("hip", "knee"), ("knee", "ankle"), ("ankle", "ankle_end"),
        ("shoulder", "elbow"), ("elbow", "wrist"), ("wrist", "wrist_end"))],
]
LEAVES = ("l_ankle", "r_ankle", "skullbase", "l_wrist", "r_wrist")
# the built-in humanoid's rest axes
X, Y, Z = np.eye(3)


@functools.cache
def clip(name: str) -> tuple[Skeleton, Motion]:
    file, up, _ = CLIPS[name]
    return bvh.load(SHARED_DATA / "bvh" / file, up_axis=up)


@functools.cache
def retargeted(name: str) -> Motion:
    return retarget(clip(name)[1])


def segment_point(positions, transforms, j, offset):
    return positions[:, j] + np.einsum("fab,b->fa", transforms[:, j, :3, :3], offset)


def source_points(motion: Motion, mapping: dict) -> dict[str, np.ndarray]:
    """World positions (F, 3) of every mapping key on the source, ends included."""
    sk = motion.skeleton
    pos, tf = motion.forward_kinematics()
    points = {k: pos[:, sk.index(v)] for k, v in mapping.items()}
    for leaf in LEAVES:
        if leaf in mapping and leaf + "_end" not in mapping:
            j = sk.index(mapping[leaf])
            if np.linalg.norm(sk.segment_ends[j]) >= 1e-3:
                points[leaf + "_end"] = segment_point(pos, tf, j, sk.segment_ends[j])
    return points


def humanoid_points(motion: Motion) -> dict[str, np.ndarray]:
    sk = motion.skeleton
    pos, tf = forward_kinematics(sk, motion.root_positions, motion.rotations)
    points = {name: pos[:, i] for i, name in enumerate(sk.joint_names)}
    for leaf in LEAVES:
        j = sk.index(leaf)
        points[leaf + "_end"] = segment_point(pos, tf, j, sk.segment_ends[j])
    return points


def angle_deg(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    return np.degrees(np.arctan2(np.linalg.norm(np.cross(u, v), axis=-1), np.sum(u * v, axis=-1)))


def bone_errors(source: Motion, result: Motion, mapping: dict) -> dict[str, float]:
    """Largest angle (degrees, over frames) between each humanoid bone and its source bone,
    for the bones whose both ends are on the source."""
    src, tgt = source_points(source, mapping), humanoid_points(result)
    return {f"{a}->{b}": float(angle_deg(src[b] - src[a], tgt[b] - tgt[a]).max())
            for a, b in BONES if a in src and b in src}


def world_rotations(motion: Motion) -> np.ndarray:
    return forward_kinematics(motion.skeleton, motion.root_positions, motion.rotations,
                              motion.offsets)[1][..., :3, :3]


# ============================================================================ bone directions
@pytest.mark.parametrize("name", list(CLIPS))
def test_bone_directions_match_on_every_frame(name):
    skeleton, motion = clip(name)
    result = retargeted(name)
    errors = bone_errors(motion, result, guess_mapping(skeleton))
    worst = max(errors, key=errors.get)
    assert errors[worst] < 2.0, f"{name}: {worst} is {errors[worst]:.3g}° off"
    # every bone is checked where the source has it: the cartwheel BVH has no End Sites,
    # so its hands and head have no bone (they copy orientations instead, tested below)
    assert len(errors) == (13 if name == "cartwheel" else 16)
    assert result.skeleton == Skeleton.humanoid()
    assert result.rotations.shape == (len(motion), 16, 4) and result.fps == motion.fps


def test_jumping_jacks_swing_the_arms_overhead():
    """Large shoulder motion: the upper arms go from hanging down to above horizontal."""
    pts = humanoid_points(retargeted("jumping_jacks"))
    for s in "lr":
        raised = angle_deg(pts[f"{s}_elbow"] - pts[f"{s}_shoulder"], -Y)
        assert raised.min() < 30 and raised.max() > 110


def test_cartwheel_faces_x_and_goes_upside_down():
    skeleton = clip("cartwheel")[0]
    rest = Motion(skeleton.offsets[:1], np.tile([1.0, 0, 0, 0], (1, len(skeleton), 1)), 120.0,
                  skeleton)
    world = world_rotations(retarget(rest))[0]
    pelvis = world[Skeleton.humanoid().index("sacroiliac")]
    forward = world[0] @ Z
    # the file's figure faces +X, so the humanoid does: its left along -Z
    assert angle_deg(pelvis @ X, -Z) < 1e-6
    assert angle_deg(np.array([forward[0], 0, forward[2]]), X) < 1e-6
    spine = humanoid_points(retargeted("cartwheel"))
    up = spine["vl5"] - spine["HumanoidRoot"]
    assert angle_deg(up, -Y).min() < 30           # upside down mid-cartwheel


def test_joints_without_a_bone_take_the_source_orientation():
    """The cartwheel's hands and head (no End Sites) turn as the source joints do."""
    skeleton, motion = clip("cartwheel")
    src_world = world_rotations(motion)
    tgt_world = world_rotations(retargeted("cartwheel"))
    target = Skeleton.humanoid()
    # the rest alignment: humanoid left/up/forward -> the file's left (-Z), up, forward (+X)
    alignment = np.stack([-Z, Y, X], axis=-1)
    for humanoid_joint, source_joint in (("skullbase", "Neck"), ("l_wrist", "lhand"),
                                         ("r_wrist", "rhand")):
        expected = src_world[:, skeleton.index(source_joint)] @ alignment
        np.testing.assert_allclose(tgt_world[:, target.index(humanoid_joint)], expected, atol=1e-9)


# ============================================================================ twist choices
def local_child_directions(result: Motion, joint: str) -> np.ndarray:
    """The child bone's direction in its parent's frame, for a joint whose rest bone is -y."""
    q = result.rotations[:, result.skeleton.index(joint)]
    return matrix_from_quat(q) @ -Y


@pytest.mark.parametrize("name", ["walk", "jumping_jacks", "dab"])
def test_knees_and_elbows_bend_about_their_hinge(name):
    """The bend plane sets the thigh's and upper arm's twist: a bent knee or elbow only
    rotates about its own x axis, the knee backwards and the elbow forwards."""
    result = retargeted(name)
    for joint, sign in (("l_knee", -1), ("r_knee", -1), ("l_elbow", 1), ("r_elbow", 1)):
        d = local_child_directions(result, joint)
        bent = angle_deg(d, -Y) > 20
        assert bent.sum() > 10, joint
        np.testing.assert_allclose(d[bent, 0], 0.0, atol=1e-9)
        assert np.all(sign * d[bent, 2] > 0), joint


def rest_forward(skeleton: Skeleton, mapping: dict) -> np.ndarray:
    """The source's rest-pose forward as documented: up × left, the left from the hip and
    shoulder lines, made horizontal."""
    rest = forward_kinematics(skeleton, skeleton.offsets[0],
                              np.tile([1.0, 0, 0, 0], (len(skeleton), 1)))[0]
    left = sum((v / np.linalg.norm(v)) for v in (
        rest[skeleton.index(mapping[f"l_{j}"])] - rest[skeleton.index(mapping[f"r_{j}"])]
        for j in ("hip", "shoulder")))
    left[1] = 0
    return np.cross(left / np.linalg.norm(left), Y)


def test_the_head_looks_where_the_source_head_looks():
    skeleton, motion = clip("walk")
    forward = rest_forward(skeleton, guess_mapping(skeleton))
    assert angle_deg(forward, Z) < 2                                 # CMU faces +Z at rest
    src = world_rotations(motion)[:, skeleton.index("Head")] @ forward
    tgt_world = world_rotations(retargeted("walk"))[:, Skeleton.humanoid().index("skullbase")]
    pts = humanoid_points(retargeted("walk"))
    bone = pts["skullbase_end"] - pts["skullbase"]
    bone /= np.linalg.norm(bone, axis=-1, keepdims=True)

    def across(v):
        return v - np.sum(v * bone, axis=-1, keepdims=True) * bone
    # the twist is carried by the smallest swing from the source head's rest bone (straight
    # up) onto the humanoid's (4° forward), which agrees with this projection to 2nd order
    assert angle_deg(across(tgt_world @ Z), across(src)).max() < 0.05


def test_t_pose_source_puts_the_arms_out_sideways():
    """A T-pose skeleton standing in its rest pose becomes the humanoid with its arms
    horizontal: shoulders turned ±90° about z, every other joint at rest."""
    motion = t_pose_source()
    result = retarget(motion)
    target = Skeleton.humanoid()
    pts = humanoid_points(result)
    for s, side in (("l", X), ("r", -X)):
        for a, b in (("shoulder", "elbow"), ("elbow", "wrist"), ("wrist", "wrist_end")):
            assert angle_deg(pts[f"{s}_{b}"] - pts[f"{s}_{a}"], side).max() < 1e-6
    expected = np.tile([1.0, 0, 0, 0], (len(motion), len(target), 1))
    expected[:, target.index("l_shoulder")] = quat_from_axis_angle(Z, np.pi / 2)
    expected[:, target.index("r_shoulder")] = quat_from_axis_angle(Z, -np.pi / 2)
    assert_quat_equal(result.rotations, expected, atol=1e-9)
    np.testing.assert_allclose(result.root_positions, target.offsets[:1].repeat(len(motion), 0),
                               atol=1e-12)


def test_t_pose_source_facing_x():
    """The same T-pose turned to face +X: the humanoid faces +X with its arms along ∓Z."""
    turn = quat_from_axis_angle(Y, np.pi / 2)
    motion = t_pose_source(matrix_from_quat(turn))
    result = retarget(motion)
    target = Skeleton.humanoid()
    pts = humanoid_points(result)
    assert angle_deg(pts["l_elbow"] - pts["l_shoulder"], -Z).max() < 1e-6
    assert angle_deg(pts["r_wrist_end"] - pts["r_wrist"], Z).max() < 1e-6
    assert_quat_equal(result.rotations[:, 0], np.broadcast_to(turn, (len(motion), 4)), atol=1e-9)
    assert_quat_equal(result.rotations[:, target.index("l_shoulder")],
                      np.broadcast_to(quat_from_axis_angle(Z, np.pi / 2), (len(motion), 4)),
                      atol=1e-9)


@pytest.mark.parametrize("degrees", [-25, -10, -3, 0, 3, 12, 40, 90])
def test_knee_bend_keeps_the_thigh_untwisted(degrees):
    """A knee bent (positive) or hyper-extended (negative) about its hinge comes out as the
    same hinge rotation of the humanoid's knee, with no twist of the thigh: the bend
    plane's side follows the thigh's own twist, and straight knees blend into it."""
    motion = t_pose_source()
    knee = quat_from_axis_angle(X, np.radians(degrees))
    rotations = motion.rotations.copy()
    rotations[:, motion.skeleton.index("LeftLeg")] = knee
    result = retarget(Motion(motion.root_positions, rotations, motion.fps, motion.skeleton))
    target = Skeleton.humanoid()
    assert_quat_equal(result.rotations[:, target.index("l_hip")],
                      np.broadcast_to([1.0, 0, 0, 0], (len(motion), 4)), atol=1e-9)
    assert_quat_equal(result.rotations[:, target.index("l_knee")],
                      np.broadcast_to(knee, (len(motion), 4)), atol=1e-9)


def t_pose_source(turn: np.ndarray | None = None) -> Motion:
    """A Mixamo-named skeleton with the humanoid's proportions but arms out sideways (a
    T-pose), optionally turned; its motion is its rest pose (3 frames)."""
    h = Skeleton.humanoid()
    rest = forward_kinematics(h, h.offsets[0], np.tile([1.0, 0, 0, 0], (len(h), 1)))[0]
    at = {name: rest[i] for i, name in enumerate(h.joint_names)}
    end = {leaf: at[leaf] + h.segment_ends[h.index(leaf)] for leaf in LEAVES}
    joints = [("Hips", None, at["HumanoidRoot"]), ("Spine", "Hips", at["vl5"]),
              ("Head", "Spine", at["skullbase"]), ("HeadTop_End", "Head", end["skullbase"])]
    for s, side, sign in (("l", "Left", 1), ("r", "Right", -1)):
        shoulder = at[f"{s}_shoulder"]
        upper, lower = (np.linalg.norm(at[f"{s}_{b}"] - at[f"{s}_{a}"])
                        for a, b in (("shoulder", "elbow"), ("elbow", "wrist")))
        hand = np.linalg.norm(end[f"{s}_wrist"] - at[f"{s}_wrist"])
        out = np.array([sign, 0.0, 0.0])
        joints += [(f"{side}Arm", "Spine", shoulder),
                   (f"{side}ForeArm", f"{side}Arm", shoulder + upper * out),
                   (f"{side}Hand", f"{side}ForeArm", shoulder + (upper + lower) * out),
                   (f"{side}HandEnd", f"{side}Hand", shoulder + (upper + lower + hand) * out),
                   (f"{side}UpLeg", "Hips", at[f"{s}_hip"]),
                   (f"{side}Leg", f"{side}UpLeg", at[f"{s}_knee"]),
                   (f"{side}Foot", f"{side}Leg", at[f"{s}_ankle"]),
                   (f"{side}ToeBase", f"{side}Foot", end[f"{s}_ankle"])]
    names = [n for n, _, _ in joints]
    parents = [-1] + [names.index(p) for _, p, _ in joints[1:]]
    world = np.array([p for _, _, p in joints]) @ (np.eye(3) if turn is None else turn).T
    offsets = np.array([world[0]] + [world[i] - world[parents[i]] for i in range(1, len(names))])
    skeleton = Skeleton(tuple(names), np.array(parents), offsets, symmetric=False)
    motion = Motion(np.repeat(world[:1], 3, 0), np.tile([1.0, 0, 0, 0], (3, len(names), 1)), 30.0,
                    skeleton)
    return motion


# ============================================================================ root translation
def test_feet_stay_near_the_floor():
    """Walking, the humanoid's soles touch the floor (y = 0) within a few centimetres."""
    result = retargeted("walk")
    pts = humanoid_points(result)
    sole_radius = Skeleton.humanoid().segment_radii[Skeleton.humanoid().index("l_ankle")]
    lowest = np.minimum(pts["l_ankle_end"][:, 1], pts["r_ankle_end"][:, 1]) - sole_radius
    assert abs(np.percentile(lowest, 5)) < 0.03
    assert lowest.min() > -0.03


def test_root_trajectory_scales_with_leg_length():
    motion = clip("walk")[1]
    small = retarget(motion, Skeleton.humanoid(1.5))
    np.testing.assert_allclose(small.root_positions, retargeted("walk").root_positions * 1.5 / 1.75,
                               rtol=1e-12)
    assert_quat_equal(small.rotations, retargeted("walk").rotations, atol=1e-9)
    unscaled = retarget(motion, scale_root=False)
    np.testing.assert_allclose(unscaled.root_positions, motion.root_positions, atol=1e-12)


# ============================================================================ frames
def test_frames_are_independent():
    """Vectorised over frames: retargeting a slice gives the slice of the whole."""
    skeleton, motion = clip("hop")
    part = Motion(motion.root_positions[500:520], motion.rotations[500:520], motion.fps, skeleton)
    whole = retargeted("hop")
    one = retarget(part)
    assert_quat_equal(one.rotations, whole.rotations[500:520], atol=1e-9)
    np.testing.assert_allclose(one.root_positions, whole.root_positions[500:520], atol=1e-12)


def test_rotations_are_continuous():
    q = retargeted("playground").rotations
    assert np.all(np.sum(q[1:] * q[:-1], axis=-1) >= 0)


# ============================================================================ mappings
@pytest.mark.parametrize("name", list(CLIPS))
def test_guess_family_of_real_files(name):
    skeleton, _ = clip(name)
    assert guess_family(skeleton) == CLIPS[name][2]


def test_guess_mapping_skips_zero_length_bones():
    mapping = guess_mapping(clip("walk")[0])
    assert mapping["vl5"] == "Chest"          # lowerback sits on Hips
    assert mapping["l_wrist_end"] == "LFingers"  # lhand sits on LeftWrist
    assert mapping["l_shoulder"] == "LeftShoulder" and mapping["r_knee"] == "RightKnee"
    cartwheel = guess_mapping(clip("cartwheel")[0])
    assert cartwheel["skullbase"] == "Neck" and cartwheel["l_wrist"] == "lhand"
    assert "l_wrist_end" not in cartwheel


def renamed(name: str, rename) -> Motion:
    skeleton, motion = clip(name)
    sk = Skeleton(tuple(rename(n) for n in skeleton.joint_names), skeleton.parents,
                  skeleton.offsets, skeleton.euler_orders, segment_ends=skeleton.segment_ends,
                  symmetric=False)
    return Motion(motion.root_positions, motion.rotations, motion.fps, sk, motion.offsets)


#: the CMU skeleton of the real files in the cgspeed ("MotionBuilder-friendly") names
CGSPEED = {"LHipJoint": "LHipJoint", "LeftHip": "LeftUpLeg", "LeftKnee": "LeftLeg",
           "LeftAnkle": "LeftFoot", "LeftToe": "LeftToeBase", "lowerback": "LowerBack",
           "Chest": "Spine", "Chest2": "Spine1", "lowerneck": "Neck", "Neck": "Neck1",
           "LeftCollar": "LeftShoulder", "LeftShoulder": "LeftArm", "LeftElbow": "LeftForeArm",
           "LeftWrist": "LeftHand", "lhand": "LeftFingerBase", "LFingers": "LeftHandIndex1",
           "RightHip": "RightUpLeg", "RightKnee": "RightLeg", "RightAnkle": "RightFoot",
           "RightToe": "RightToeBase", "RightCollar": "RightShoulder",
           "RightShoulder": "RightArm", "RightElbow": "RightForeArm", "RightWrist": "RightHand",
           "rhand": "RightFingerBase", "RFingers": "RightHandIndex1"}


@pytest.mark.parametrize("name, rename, family", [
    ("walk", lambda n: CGSPEED.get(n, n), "cgspeed"),
    ("dab", lambda n: "mixamorig:" + n, "mixamo"),
    ("walk", str.upper, "cmu"),                     # case does not matter
])
def test_other_naming_gives_the_same_motion(name, rename, family):
    motion = renamed(name, rename)
    assert guess_family(motion.skeleton) == family
    result = retarget(motion)
    assert_quat_equal(result.rotations, retargeted(name).rotations, atol=1e-9)
    np.testing.assert_allclose(result.root_positions, retargeted(name).root_positions, atol=1e-12)


def test_missing_joint_is_named():
    motion = renamed("walk", lambda n: {"LeftKnee": "KneeL"}.get(n, n))
    with pytest.raises(HumocapError, match=r"closest, 'cmu', lacks joints for l_knee \(LeftKnee\)"):
        retarget(motion)
    with pytest.raises(HumocapError, match="fit no built-in family"):
        guess_family(Skeleton(("a", "b"), np.array([-1, 0]), np.eye(3)[:2]))
    with pytest.raises(HumocapError, match="family: expected one of"):
        guess_mapping(clip("walk")[0], family="bvh")
    assert set(FAMILIES) == {"cmu", "cgspeed", "mixamo", "asf"}


def test_user_mapping():
    secret = {n: f"j{i}" for i, n in enumerate(clip("walk")[0].joint_names)}
    motion = renamed("walk", secret.get)
    mapping = {k: secret[v] for k, v in guess_mapping(clip("walk")[0]).items()}
    result = retarget(motion, mapping=mapping)
    assert_quat_equal(result.rotations, retargeted("walk").rotations, atol=1e-9)
    # a partial mapping: unmapped joints keep their rest rotation relative to the parent
    legs = {k: v for k, v in mapping.items() if not k.startswith(("l_s", "l_e", "l_w", "r_s",
                                                                      "r_e", "r_w"))}
    partial = retarget(motion, mapping=legs)
    target = Skeleton.humanoid()
    arms = [target.index(f"{s}_{j}") for s in "lr" for j in ("shoulder", "elbow", "wrist")]
    assert_quat_equal(partial.rotations[:, arms], np.broadcast_to([1.0, 0, 0, 0], (len(motion), 6, 4)))
    errors = bone_errors(motion, partial, legs)
    assert len(errors) == 10 and max(errors.values()) < 2.0


def test_bad_mappings_and_targets():
    skeleton, motion = clip("walk")
    with pytest.raises(HumocapError, match="unknown humanoid joints 'l_toe'"):
        retarget(motion, mapping={"HumanoidRoot": "Hips", "l_toe": "LeftToe"})
    with pytest.raises(HumocapError, match="has no joints l_knee: 'Knee'"):
        retarget(motion, mapping={"HumanoidRoot": "Hips", "l_knee": "Knee"})
    with pytest.raises(HumocapError, match="must map 'HumanoidRoot'"):
        retarget(motion, mapping={"l_knee": "LeftKnee"})
    with pytest.raises(HumocapError, match="scale_root: needs the legs mapped"):
        retarget(motion, mapping={"HumanoidRoot": "Hips"})
    only_root = retarget(motion, mapping={"HumanoidRoot": "Hips"}, scale_root=False)
    assert_quat_equal(only_root.rotations[:, 1:], np.broadcast_to([1.0, 0, 0, 0], (len(motion), 15, 4)))
    with pytest.raises(HumocapError, match="expected a dict"):
        retarget(motion, mapping=[("HumanoidRoot", "Hips")])
    with pytest.raises(HumocapError, match="target_skeleton: expected the H-Anim humanoid"):
        retarget(motion, skeleton)
    with pytest.raises(HumocapError, match="motion: expected a humocap Motion"):
        retarget(skeleton)


# ============================================================================ key frames
def test_keys_from_motion_count_and_slerp_hits_the_keys():
    full = retargeted("playground")
    motion = Motion(full.root_positions[:1400], full.rotations[:1400], full.fps, full.skeleton)
    keys = keys_from_motion(motion)                  # every 18th frame, plus the last
    # 0, 18, ..., 1386 is 78 keys; the last frame, 1399, makes 79
    assert keys.frames == list(range(0, 1400, 18)) + [1399] and len(keys) == 79
    rebuilt = keys.interpolate("slerp")
    at = keys.frames
    assert_quat_equal(rebuilt.rotations[at], motion.rotations[at], atol=1e-12)
    np.testing.assert_allclose(rebuilt.root_positions[at], motion.root_positions[at], atol=1e-12)
    assert keys.fps == motion.fps and keys.n_frames == 1400 and keys.skeleton == motion.skeleton


def test_keys_from_motion_every_and_first():
    motion = retargeted("jumping_jacks")                          # 125 frames
    assert keys_from_motion(motion, 50).frames == [0, 50, 100, 124]
    assert keys_from_motion(motion, 62, first=1).frames == [1, 63, 124]
    assert keys_from_motion(motion, 200).frames == [0, 124]
    assert len(keys_from_motion(motion, 1)) == 125
    for bad in (0, -3, 2.5, True):
        with pytest.raises(HumocapError, match="every: expected a whole number"):
            keys_from_motion(motion, bad)
    with pytest.raises(HumocapError, match="first: frame 125 is outside"):
        keys_from_motion(motion, first=125)


def test_keys_refuse_translating_joints():
    skeleton, motion = clip("walk")
    offsets = np.repeat(skeleton.offsets[None], len(motion), 0)
    offsets[:, 3, 1] += 0.01
    moving = Motion(motion.root_positions, motion.rotations, motion.fps, skeleton, offsets)
    with pytest.raises(HumocapError, match="some joints translate"):
        keys_from_motion(moving)
    assert len(keys_from_motion(motion, 100)) == 11   # BVH joints without position channels
