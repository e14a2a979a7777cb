"""body_terms: every label of the humanoid's sliders says what the motion does.

The labels are checked against forward kinematics, not against the module's table: each
label is parsed into (body part, action, sign), and the action's meaning is written here
once, as a rule about how real points of the model move (its joints and H-Anim sites) in
the subject's own directions.  "Left elbow · bend −" must make the left wrist come forward
and up for negative angles; "Body · turn (left +)" must turn the body's front to its left.
"""

from __future__ import annotations

import math
import re

import numpy as np
import pytest

from humocap import Pose, Skeleton, forward_kinematics
from humocap.body_terms import (
    COLOR_LEGEND,
    SIDE_COLORS,
    SIDES,
    AxisTerm,
    axis_term,
    axis_terms,
    joint_label,
    point_sides,
    segment_label,
    side_of,
    side_rgb,
)
from humocap.camera import Camera, Placement
from humocap.errors import HumocapError

SK = Skeleton.humanoid(1.75)
TERMS = axis_terms(SK)
ROTATIONS = sorted(k for k in TERMS if not k.split(".")[1].startswith("t"))

# The subject's directions in the rest pose (skeleton.py: +Y up, faces +Z, its left is +X).
FORWARD, BACK = np.array([0.0, 0, 1]), np.array([0.0, 0, -1])
UP, DOWN = np.array([0.0, 1, 0]), np.array([0.0, -1, 0])
LEFT, RIGHT = np.array([1.0, 0, 0]), np.array([-1.0, 0, 0])

# The body-part words and the H-Anim joint each must name (the check of the part words).
PART_NOUNS = {"Body": "HumanoidRoot", "Pelvis": "sacroiliac", "Torso": "vl5", "Head": "skullbase"}
LIMB_NOUNS = ("shoulder", "elbow", "wrist", "hip", "knee", "ankle")

LABEL = re.compile(r"^(?P<part>[A-Z][a-z]+(?: [a-z]+)?) · (?:(?P<verb>turn) \((?P<dir>left|right) "
                   r"(?P<s1>[+\u2212])\)|(?P<action>[a-z ]+) (?P<s2>[+\u2212]))$")


def parse(label: str) -> tuple[str, str, int]:
    """(part, action, sign) of a label; fails the test if the label has another shape."""
    m = LABEL.match(label)
    assert m, f"label {label!r} is not 'Part · action ±' or 'Part · turn (dir ±)'"
    if m["verb"]:
        return m["part"], f"turn {m['dir']}", 1 if m["s1"] == "+" else -1
    return m["part"], m["action"], 1 if m["s2"] == "+" else -1


def joint_of_part(part: str) -> str:
    if part in PART_NOUNS:
        return PART_NOUNS[part]
    side, _, noun = part.partition(" ")
    assert side in ("Left", "Right") and noun in LIMB_NOUNS, part
    return f"{side[0].lower()}_{noun}"


def moved_points(joint: int) -> np.ndarray:
    """Indices in point_names of the joints and sites that joint `joint` moves (not itself)."""
    below = {joint}
    for j in range(joint + 1, len(SK)):
        if SK.parents[j] in below:
            below.add(j)
    joints = sorted(below - {joint})
    sites = [len(SK) + k for k, j in enumerate(SK.site_joints) if j in below]
    return np.array(joints + sites, dtype=int)


def points_of(pose: Pose) -> np.ndarray:
    _, tf = forward_kinematics(SK, pose.root_position, pose.rotations)
    return SK.point_positions(tf)


def probe(joint: int, kind: str) -> int | None:
    """A real point that `joint` moves, chosen by its place at rest (None if there is none):

    * end: the farthest joint down the chain (the wrist for an elbow), else the farthest site;
    * top / bottom: the highest / lowest point at least 2 cm above / below the joint;
    * front: the point farthest forward of the joint.
    """
    rest = points_of(Pose.rest(SK))
    centre = rest[joint]
    idx = moved_points(joint)
    rel = rest[idx] - centre
    if kind == "end":
        joints = idx < len(SK)
        pool = idx[joints] if joints.any() else idx
        d = np.linalg.norm(rest[pool] - centre, axis=1)
        return int(pool[np.argmax(d)])
    if kind == "top":
        k = int(np.argmax(rel[:, 1]))
        return int(idx[k]) if rel[k, 1] > 0.02 else None
    if kind == "bottom":
        k = int(np.argmin(rel[:, 1]))
        return int(idx[k]) if rel[k, 1] < -0.02 else None
    if kind == "front":
        k = int(np.argmax(rel[:, 2]))
        return int(idx[k]) if rel[k, 2] > 0.01 else None
    raise AssertionError(kind)


def rules(part: str, action: str) -> tuple[list[tuple[str, np.ndarray]], bool]:
    """What an action means: (probe, direction it moves) clauses, and whether the end rises.

    Written from anatomy, for the subject's own directions; "outward" is away from the
    midline on the part's side.
    """
    out = LEFT if part.startswith("Left") else RIGHT
    tips = {"forward": FORWARD, "right": RIGHT}
    m = re.fullmatch(r"(lean|bend|nod|tilt) (forward|right)", action)
    if m:                                      # the top tips that way: points above go, points below swing back
        return [("top", tips[m[2]]), ("bottom", -tips[m[2]])], False
    table = {
        "turn left": ([("front", LEFT)], False),
        "raise forward": ([("end", FORWARD)], True),
        "raise sideways": ([("end", out)], True),
        "twist outward": ([("front", out)], False),
        "bend outward": ([("end", out)], False),
        "bend backward": ([("end", BACK)], False),
        "toes down": ([("end", DOWN)], False),
        "toes out": ([("end", out)], False),
        "sole out": ([("bottom", out)], False),
    }
    if action == "bend":                       # a hinge folds: the elbow forward, the knee back
        noun = part.split()[-1]
        assert noun in ("elbow", "knee"), f"'bend' of a {noun}: no rule"
        return [("end", FORWARD if noun == "elbow" else BACK)], True
    assert action in table, f"no rule for the action {action!r} ({part})"
    return table[action]


@pytest.mark.parametrize("key", ROTATIONS)
def test_every_rotation_label_says_what_the_motion_does(key):
    name, axis = key.split(".")
    term = TERMS[key]
    part, action, sign = parse(term.label)
    assert joint_of_part(part) == name, f"{term.label!r} is on {name}"
    j = SK.index(name)
    clauses, rises = rules(part, action)
    rest = points_of(Pose.rest(SK))
    euler = np.zeros(3)
    euler[SK.euler_orders[j].lower().index(axis)] = sign * math.radians(20)
    moved = points_of(Pose.rest(SK).with_joint(SK, j, euler))
    checked = 0
    for kind, direction in clauses:
        k = probe(j, kind)
        if k is None:
            continue
        d = moved[k] - rest[k]
        assert np.linalg.norm(d) > 1e-3, f"{term.label}: {SK.point_names[k]} does not move"
        along = float(d @ direction / np.linalg.norm(d))
        assert along > 0.7, (f"{term.label}: {SK.point_names[k]} moves {np.round(d, 3)}, "
                             f"not {direction} ({along:.2f})")
        checked += 1
        if rises:
            assert d[1] > 0, f"{term.label}: {SK.point_names[k]} does not rise"
    assert checked, f"{term.label}: no point to check"
    # the other sign does the opposite
    moved_back = points_of(Pose.rest(SK).with_joint(SK, j, -euler))
    k = probe(j, clauses[0][0]) or probe(j, clauses[-1][0])
    assert (moved_back[k] - rest[k]) @ (moved[k] - rest[k]) < 0


# --- the brief's examples, by hand, on named points --------------------------------------
def term_for(part: str, action: str) -> AxisTerm:
    found = [t for t in TERMS.values() if parse(t.label)[:2] == (part, action)]
    assert len(found) == 1, (part, action, [t.label for t in found])
    return found[0]


def posed(term: AxisTerm, degrees: float) -> np.ndarray:
    j = SK.index(term.joint)
    e = np.zeros(3)
    e[SK.euler_orders[j].lower().index(term.axis)] = term.sign * math.radians(degrees)
    return points_of(Pose.rest(SK).with_joint(SK, j, e))


def point(p: np.ndarray, name: str) -> np.ndarray:
    return p[SK.point_index(name)]


def test_named_examples():
    rest = points_of(Pose.rest(SK))
    p = posed(term_for("Left elbow", "bend"), 90)
    assert point(p, "l_wrist")[2] - point(rest, "l_wrist")[2] > 0.2        # the wrist comes forward
    p = posed(term_for("Body", "turn left"), 90)
    nose = point(p, "sellion_pt") - point(p, "HumanoidRoot")
    assert nose[0] > 0.05 and abs(nose[2]) < 1e-9                          # the face looks to its left (+X)
    p = posed(term_for("Body", "lean forward"), 30)
    assert point(p, "skull_vertex_pt")[2] > 0.3                            # the head goes forward
    p = posed(term_for("Left shoulder", "raise sideways"), 90)
    assert point(p, "l_dactylion_pt")[1] > point(rest, "l_shoulder")[1] - 0.01   # the hand up to shoulder height
    p = posed(term_for("Right shoulder", "raise sideways"), 90)
    assert point(p, "r_dactylion_pt")[0] < point(rest, "r_shoulder")[0] - 0.5     # out to its right (-X)
    p = posed(term_for("Head", "tilt right"), 30)
    assert point(p, "skull_vertex_pt")[0] < -0.1                            # to its right
    p = posed(term_for("Left hip", "twist outward"), 30)
    assert point(p, "l_digit2_pt")[0] > point(rest, "l_digit2_pt")[0] + 0.05     # the toes turn out
    p = posed(term_for("Right knee", "bend"), 90)
    assert point(p, "r_ankle")[2] < -0.3 and point(p, "r_ankle")[1] > 0.4  # the foot back and up


def test_translation_labels_say_where_the_camera_sees_the_body_move():
    rest = Pose.rest(SK)
    placed = Placement(1.4, 4.0, math.radians(8)).camera(Camera.default(640, 360), [0.0, 0.0, 0.0])
    for cam in (Camera.default(640, 360), placed):
        pts = points_of(rest)
        uv = cam.project(pts)

        def moved(key, amount=0.1, cam=cam, pts=pts):
            t = TERMS[key]
            _, action, sign = parse(t.label)
            d = np.zeros(3)
            d["xyz".index(t.axis[1])] = sign * amount
            return action, cam.project(pts + d), cam.depth(pts + d)

        action, uv2, _ = moved("HumanoidRoot.tx")
        assert action == "move right" and np.all(uv2[:, 0] > uv[:, 0] + 1) and np.allclose(uv2[:, 1], uv[:, 1], atol=2)
        action, uv2, _ = moved("HumanoidRoot.ty")
        assert action == "move up" and np.all(uv2[:, 1] < uv[:, 1] - 1)
        action, uv2, z2 = moved("HumanoidRoot.tz", 0.5)
        assert action == "move toward camera" and np.all(z2 < cam.depth(pts))
        assert np.ptp(uv2[:, 1]) > np.ptp(uv[:, 1]) * 1.1                 # and looks bigger


# --- completeness and the format ------------------------------------------------------
def test_every_slider_of_the_humanoid_has_one_distinct_label_and_a_tooltip():
    expected = {f"{n}.{a}" for n, o in zip(SK.joint_names, SK.euler_orders) for a in o.lower()}
    expected |= {"HumanoidRoot.tx", "HumanoidRoot.ty", "HumanoidRoot.tz"}
    assert set(TERMS) == expected
    labels = [t.label for t in TERMS.values()]
    assert len(set(labels)) == len(labels)
    for key, t in TERMS.items():
        name, axis = key.split(".")
        assert (t.joint, t.axis) == (name, axis) and t.sign in (1, -1)
        assert name in t.tooltip and "null" not in t.tooltip and "None" not in t.tooltip
        if not axis.startswith("t"):
            assert f"Euler angle {axis} of {SK.euler_orders[SK.index(name)]}" in t.tooltip
            assert t.tooltip.split(". ")[1].startswith("Positive" if t.sign > 0 else "Negative")
        assert t.label.startswith(t.part + " · ") and t.label.endswith(("+", "\u2212", "+)", "\u2212)"))
        assert len(t.label) <= 40                                   # short enough not to truncate at 300 px


def test_labels_do_not_depend_on_the_euler_order_given():
    for key in ROTATIONS:
        name, axis = key.split(".")
        for order in ("XYZ", "ZXY", "YXZ"):
            assert axis_term(name, axis, order).label == TERMS[key].label


def test_unknown_joints_get_a_plain_label_that_claims_nothing():
    t = axis_term("Hips", "x", "ZXY")
    assert (t.label, t.sign, t.part) == ("Hips · x", 0, "Hips")
    assert "Hips" in t.tooltip and "ZXY" in t.tooltip
    assert joint_label("l_midtarsal") == "l_midtarsal" and segment_label("Hips") == "Hips"
    bvh = Skeleton(("Hips", "Spine"), np.array([-1, 0]), [[0, 1, 0], [0, 0.2, 0]])
    terms = axis_terms(bvh)
    assert terms["Hips.tx"].label == "Hips · tx" and terms["Spine.z"].label == "Spine · z"


def test_part_and_segment_words():
    assert [joint_label(n) for n in ("HumanoidRoot", "l_elbow", "r_elbow", "vl5")] == \
        ["Body", "Left elbow", "Right elbow", "Torso"]
    for name in SK.joint_names[1:]:
        seg = segment_label(name)
        assert seg and seg != name
        assert seg.startswith("Left") == name.startswith("l_") and seg.startswith("Right") == name.startswith("r_")


@pytest.mark.parametrize("call, match", [
    (lambda: axis_term("l_elbow", "w"), "axis"),
    (lambda: axis_term("l_elbow", "tx"), "axis.*only HumanoidRoot"),
    (lambda: axis_term("l_elbow", "x", "XYX "), "order"),
    (lambda: axis_term("", "x"), "joint"),
    (lambda: axis_term(3, "x"), "joint"),
    (lambda: axis_terms("humanoid"), "skeleton"),
    (lambda: point_sides(None), "skeleton"),
    (lambda: side_of(None), "name"),
])
def test_bad_input_names_the_argument(call, match):
    with pytest.raises(HumocapError, match=match):
        call()


# --- sides and colours -----------------------------------------------------------------
def test_sides_agree_with_where_the_points_are_at_rest():
    rest = points_of(Pose.rest(SK))
    sides = point_sides(SK)
    assert len(sides) == len(SK.point_names)
    for name, side, x in zip(SK.point_names, sides, rest[:, 0]):
        expected = "left" if x > 1e-3 else "right" if x < -1e-3 else "centre"
        assert side == expected, (name, side, x)
        assert side_of(name) == side


def test_side_colours_for_joints_and_sites():
    rgb = side_rgb(SK)
    assert rgb.shape == (len(SK), 3) and rgb.dtype == np.float64
    full = side_rgb(SK, sites=True, uint8=True)
    assert full.shape == (len(SK.point_names), 3) and full.dtype == np.uint8
    for i, side in enumerate(point_sides(SK)):
        np.testing.assert_allclose(full[i] / 255, SIDE_COLORS[side], atol=0.5 / 255)


def test_the_legend_is_three_distinct_colours_in_one_place():
    assert [e.side for e in COLOR_LEGEND] == list(SIDES) == list(SIDE_COLORS)
    for e in COLOR_LEGEND:
        assert e.rgb == SIDE_COLORS[e.side] and all(0 <= c <= 1 for c in e.rgb)
        assert re.fullmatch(r"#[0-9a-f]{6}", e.hex)
        assert tuple(int(e.hex[i:i + 2], 16) for i in (1, 3, 5)) == tuple(round(c * 255) for c in e.rgb)
    cols = np.array([SIDE_COLORS[s] for s in SIDES])
    gaps = [np.linalg.norm(cols[a] - cols[b]) for a in range(3) for b in range(a + 1, 3)]
    assert min(gaps) > 0.4
    with pytest.raises(TypeError):
        SIDE_COLORS["left"] = (0, 0, 0)  # type: ignore[index]
