"""sizing: the subject's height and per-segment scales with symmetry, on the floor."""

from __future__ import annotations

import math

import numpy as np
import pytest

from humocap import Pose, Skeleton, forward_kinematics
from humocap.errors import HumocapError
from humocap.sizing import (
    SIZE_JOINTS,
    nominal_height,
    segment_scales,
    size_controls,
    standing_on_floor,
    with_segment_scales,
)

SK = Skeleton.humanoid(1.75)


def rest_points(sk: Skeleton) -> np.ndarray:
    p = Pose.rest(sk)
    _, tf = forward_kinematics(sk, p.root_position, p.rotations)
    return sk.point_positions(tf)


def sole_height(sk: Skeleton, side: str) -> float:
    """The lowest point of a foot's capsule at rest: its ends pushed down by its radius (the
    foot is level at rest, so that is the sole)."""
    j = sk.index(f"{side}_ankle")
    p = Pose.rest(sk)
    pos, tf = forward_kinematics(sk, p.root_position, p.rotations)
    ends = pos[j][:, None] + tf[j, :3, :3] @ np.array([sk.segment_starts[j], sk.segment_ends[j]]).T
    return float(ends[1].min() - sk.segment_radii[j])


def test_the_built_in_humanoid_has_every_scale_one_at_any_height():
    for h in (1.2, 1.75, 2.05):
        sk = Skeleton.humanoid(h)
        assert nominal_height(sk) == pytest.approx(h, rel=1e-12)
        assert set(segment_scales(sk)) == set(SIZE_JOINTS)
        assert all(v == pytest.approx(1.0, rel=1e-12) for v in segment_scales(sk).values())
    # the segments a scale resizes are the drawn ones with a length: not the root
    assert "HumanoidRoot" not in SIZE_JOINTS and len(SIZE_JOINTS) == 15


def test_a_symmetric_scale_resizes_both_sides_and_nothing_else():
    sk = with_segment_scales(SK, {"l_elbow": 1.2})
    for name in SK.joint_names:
        factor = 1.2 if name in ("l_elbow", "r_elbow") else 1.0
        assert sk.segment_length(name) == pytest.approx(factor * SK.segment_length(name), rel=1e-12), name
    # the wrists moved down the forearms: 20 % of a forearm further from the elbows
    pts, rest = rest_points(sk), rest_points(SK)
    for side in "lr":
        w, e = SK.point_index(f"{side}_wrist"), SK.point_index(f"{side}_elbow")
        assert np.linalg.norm(pts[w] - pts[e]) == pytest.approx(1.2 * np.linalg.norm(rest[w] - rest[e]))
    assert sk.height == pytest.approx(SK.height)                   # arms hang inside the height


def test_a_longer_shin_lifts_the_body_and_keeps_the_feet_on_the_floor():
    sk = with_segment_scales(SK, {"r_knee": 1.1})
    growth = 0.1 * SK.segment_length("r_knee")
    for side in "lr":
        assert sole_height(sk, side) == pytest.approx(0.0, abs=1e-12)
    crown = SK.point_index("skull_vertex_pt")
    assert rest_points(sk)[crown, 1] == pytest.approx(rest_points(SK)[crown, 1] + growth, abs=1e-12)
    assert sk.height == pytest.approx(SK.height + growth, abs=1e-12)
    assert nominal_height(sk) == pytest.approx(1.75)               # resizing a segment is not rescaling


def test_asymmetric_legs_stand_on_the_longer_one():
    sk = with_segment_scales(SK, {"l_hip": 1.1}, symmetric=False)
    assert segment_scales(sk)["l_hip"] == pytest.approx(1.1) and segment_scales(sk)["r_hip"] == pytest.approx(1.0)
    assert sole_height(sk, "l") == pytest.approx(0.0, abs=1e-12)
    assert sole_height(sk, "r") == pytest.approx(0.1 * SK.segment_length("l_hip"), abs=1e-12)
    assert sk.symmetric is False


def test_scales_round_trip_and_survive_a_change_of_height(rng):
    scales = {n: float(rng.uniform(0.7, 1.4)) for n in SIZE_JOINTS}
    sk = with_segment_scales(SK, scales, symmetric=False)
    back = segment_scales(sk)
    for n in SIZE_JOINTS:
        assert back[n] == pytest.approx(scales[n], rel=1e-12), n
    taller = sk.resized(height=sk.height * 1.1)
    for n, v in segment_scales(taller).items():
        assert v == pytest.approx(scales[n], rel=1e-12), n
    assert nominal_height(taller) == pytest.approx(1.75 * 1.1)
    assert sole_height(taller, "l") == pytest.approx(1.1 * sole_height(sk, "l"), abs=1e-12)


def test_standing_on_floor_moves_only_the_root_height():
    lifted = Skeleton(SK.joint_names, SK.parents, SK.offsets + [0.0, 0.3, 0.0] * np.eye(len(SK), 1),
                      SK.euler_orders, SK.limits, SK.segment_names, SK.segment_starts, SK.segment_ends,
                      SK.segment_radii, SK.symmetric, SK.site_names, SK.site_joints, SK.site_offsets)
    fixed = standing_on_floor(lifted)
    assert sole_height(fixed, "l") == pytest.approx(0.0, abs=1e-12)
    np.testing.assert_allclose(fixed.offsets[1:], lifted.offsets[1:])
    assert standing_on_floor(SK) == SK
    bare = Skeleton(("a", "b"), np.array([-1, 0]), [[0, 2.0, 0], [0, -1.5, 0]])   # nothing drawn: joints
    assert standing_on_floor(bare).offsets[0, 1] == pytest.approx(1.5)


def test_size_controls_one_per_pair_with_symmetry():
    sym = size_controls(SK)
    assert len(sym) == 9 and all(not j.startswith("r_") for j, _ in sym)
    assert dict(sym)["l_elbow"] == "Forearm (both)" and dict(sym)["vl5"] == "Torso"
    apart = size_controls(SK, symmetric=False)
    assert len(apart) == 15 and dict(apart)["r_elbow"] == "Right forearm"
    for controls in (sym, apart):
        labels = [label for _, label in controls]
        assert len(set(labels)) == len(labels)


@pytest.mark.parametrize("call, match", [
    (lambda: with_segment_scales(SK, {"l_toe": 1.1}), "scales.*'l_toe'"),
    (lambda: with_segment_scales(SK, {"HumanoidRoot": 1.1}), "scales"),
    (lambda: with_segment_scales(SK, {"l_knee": 0.0}), r"scales\['l_knee'\]"),
    (lambda: with_segment_scales(SK, {"l_knee": -1.0}), r"scales\['l_knee'\]"),
    (lambda: with_segment_scales(SK, {"l_knee": math.nan}), r"scales\['l_knee'\]"),
    (lambda: with_segment_scales(SK, {"l_knee": "big"}), r"scales\['l_knee'\]"),
    (lambda: with_segment_scales(SK, {"l_knee": 1.1, "r_knee": 1.2}), "symmetric"),
    (lambda: with_segment_scales(SK, [("l_knee", 1.1)]), "scales"),
    (lambda: segment_scales(Skeleton(("Hips",), np.array([-1]), [[0, 1, 0]])), "skeleton.*built-in"),
    (lambda: nominal_height("humanoid"), "skeleton"),
    (lambda: standing_on_floor(None), "skeleton"),
])
def test_bad_input_names_the_argument(call, match):
    with pytest.raises(HumocapError, match=match):
        call()
