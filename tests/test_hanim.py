"""Specification of :mod:`humocap.io.hanim`: H-Anim X3D / VRML97 export and X3D import.

The written files are checked by an **independent evaluator** in this file: its own readers
(``xml.etree`` for X3D, a small tokenizer for VRML), its own interpolation (scipy's
``Slerp``: the shortest arc, as X3D's OrientationInterpolator) and its own transform
composition (4×4 matrices, ``T · C · R · -C`` down the Joint tree), compared with
:func:`humocap.forward_kinematics`.  A real X3D/VRML browser's converter, ``tovrmlx3d``
(Debian package ``view3dscene``), must read every exported file without a warning; it is
required, never skipped.  Real files come from ``../shared/data/hanim/`` (MANIFEST.md).
"""

from __future__ import annotations

import functools
import re
import shutil
import subprocess
import tempfile
import time
import warnings
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pytest
from conftest import SHARED_DATA, assert_quat_equal, random_quats, time_limit
from scipy.spatial.transform import Rotation, Slerp

from humocap import (
    FileFormatError,
    HumocapError,
    KeyframeSet,
    Motion,
    Pose,
    Skeleton,
    forward_kinematics,
)
from humocap.io import bvh, hanim
from humocap.rotations import quat_from_axis_angle, quat_multiply

DATA = SHARED_DATA / "hanim"
LOA1 = "LOA1_WalkAnimation.x3d"
DIAMOND = "DiamondManLOA_1.x3d"


def data_file(name: str) -> Path:
    path = DATA / name
    if not path.is_file():
        pytest.fail(f"the shared H-Anim test file {path} is missing (see ../shared/data/MANIFEST.md)")
    return path


# ============================================================================ independent reader
@dataclass(eq=False)
class N:
    """A node as the test reads it: type (H-Anim nodes by their PROTO names), DEF, raw field
    text and child nodes by field."""

    type: str
    DEF: str | None = None
    fields: dict[str, str] = field(default_factory=dict)
    kids: dict[str, list[N]] = field(default_factory=dict)


@dataclass
class Scene:
    nodes: list[N]
    defs: dict[str, N]
    routes: list[tuple[str, str, str, str]]
    protos: dict[str, str] = field(default_factory=dict)   # VRML: PROTO name -> its interface


def nums(text: str) -> np.ndarray:
    return np.array(text.replace(",", " ").split(), dtype=float)


_X3D_DEFAULT_CONTAINER = {"Appearance": "appearance", "Material": "material", "Sphere": "geometry",
                          "Cylinder": "geometry", "Box": "geometry", "IndexedFaceSet": "geometry",
                          "Coordinate": "coord"}


def read_x3d_scene(path: Path) -> Scene:
    root = ET.parse(path).getroot()
    defs: dict[str, N] = {}

    def node(el) -> N:
        if "USE" in el.attrib:
            return defs[el.attrib["USE"]]
        n = N(el.tag.removeprefix("HAnim"), el.attrib.get("DEF"),
              {k: v for k, v in el.attrib.items() if k not in ("DEF", "USE", "containerField")})
        if n.DEF:
            defs[n.DEF] = n
        for child in el:
            container = child.attrib.get("containerField",
                                         _X3D_DEFAULT_CONTAINER.get(child.tag, "children"))
            n.kids.setdefault(container, []).append(node(child))
        return n

    scene = root.find("Scene")
    nodes = [node(el) for el in scene if el.tag not in ("ROUTE", "ProtoDeclare")]
    routes = [(r.attrib["fromNode"], r.attrib["fromField"], r.attrib["toNode"], r.attrib["toField"])
              for r in scene.iter("ROUTE")]
    return Scene(nodes, defs, routes)


_VRML_TOKEN = re.compile(r'"(?:[^"\\]|\\.)*"|[\[\]{}]|#[^\n]*|[^\s\[\]{},"#]+')
_IDENT = re.compile(r"[A-Za-z_][\w\-]*")


def read_vrml_scene(path: Path) -> Scene:
    text = path.read_text(encoding="utf-8")
    assert text.startswith("#VRML V2.0 utf8\n")
    toks = [t for t in _VRML_TOKEN.findall(text) if not t.startswith("#")]
    pos = 0
    defs: dict[str, N] = {}
    protos: dict[str, str] = {}

    def take() -> str:
        nonlocal pos
        pos += 1
        return toks[pos - 1]

    def skip_block(opening: str, closing: str) -> None:
        assert take() == opening
        depth = 1
        while depth:
            t = take()
            depth += (t == opening) - (t == closing)

    def is_node_start(k: int) -> bool:
        return toks[k] in ("DEF", "USE") or (bool(_IDENT.fullmatch(toks[k])) and toks[k + 1] == "{")

    def node() -> N:
        t = take()
        if t == "USE":
            return defs[take()]
        name = take() if t == "DEF" else None
        n = N(take() if t == "DEF" else t, name)
        if name:
            defs[name] = n
        assert take() == "{"
        while toks[pos] != "}":
            f = take()
            if toks[pos] == "[":
                take()
                items = []
                while toks[pos] != "]":
                    items.append(node() if is_node_start(pos) else take())
                take()
                if items and isinstance(items[0], N):
                    n.kids[f] = items
                else:
                    n.fields[f] = " ".join(items)
            elif is_node_start(pos):
                n.kids[f] = [node()]
            else:
                raw = []
                while toks[pos] != "}" and not (_IDENT.fullmatch(toks[pos])
                                                and toks[pos] not in ("TRUE", "FALSE", "NULL")):
                    raw.append(take())
                n.fields[f] = " ".join(raw)
        take()
        for k, v in n.fields.items():                 # SFString: without its quotes
            if v.startswith('"') and v.count('"') == 2:
                n.fields[k] = v[1:-1]
        return n

    nodes, routes = [], []
    while pos < len(toks):
        if toks[pos] == "PROTO":
            take()
            name = take()
            start = pos
            skip_block("[", "]")
            protos[name] = " ".join(toks[start:pos])
            skip_block("{", "}")
        elif toks[pos] == "ROUTE":
            take()
            a, _, b = take(), take(), take()
            routes.append((*a.split("."), *b.split(".")))
        else:
            nodes.append(node())
    return Scene(nodes, defs, routes, protos)


def read_scene(path: Path) -> Scene:
    return read_vrml_scene(path) if path.suffix == ".wrl" else read_x3d_scene(path)


# ============================================================================ independent evaluator
def rotation_matrices(sfrotations: np.ndarray) -> Rotation:
    v = sfrotations.reshape(-1, 4)
    axis = v[:, :3] / np.linalg.norm(v[:, :3], axis=1, keepdims=True)
    return Rotation.from_rotvec(axis * v[:, 3:])


def play(interp: N, fractions: np.ndarray, rotation: bool) -> np.ndarray:
    """What the interpolator outputs at ``fractions``: (F, 3, 3) matrices or (F, 3) vectors."""
    key = nums(interp.fields["key"])
    values = nums(interp.fields["keyValue"]).reshape(len(key), -1)
    t = np.clip(fractions, key[0], key[-1])
    if rotation:
        rots = rotation_matrices(values)
        if len(key) == 1:
            return np.repeat(rots.as_matrix(), len(t), axis=0)
        return Slerp(key, rots)(t).as_matrix()
    return np.stack([np.interp(t, key, values[:, c]) for c in range(3)], axis=-1)


def translate(v: np.ndarray) -> np.ndarray:
    m = np.zeros(v.shape[:-1] + (4, 4))
    m[..., :3, :3] = np.eye(3)
    m[..., :3, 3] = v
    m[..., 3, 3] = 1
    return m


def humanoid_of(scene: Scene) -> N:
    return next(n for n in scene.nodes if n.type == "Humanoid")


def evaluate(scene: Scene, fractions: np.ndarray) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
    """World joint centres (F, 3) and local rotation matrices (F, 3, 3) by joint name."""
    driven = {}
    for a, fa, b, fb in scene.routes:
        if fa == "value_changed" and fb in ("set_rotation", "set_translation"):
            driven[b, fb[4:]] = scene.defs[a]
    humanoid = humanoid_of(scene)
    root = (humanoid.kids.get("skeleton") or humanoid.kids["humanoidBody"])[0]
    F = len(fractions)
    positions, local = {}, {}
    stack = [(root, np.broadcast_to(np.eye(4), (F, 4, 4)))]
    while stack:
        joint, parent = stack.pop()
        c = nums(joint.fields.get("center", "0 0 0"))
        if (joint.DEF, "rotation") in driven:
            r = play(driven[joint.DEF, "rotation"], fractions, True)
        else:
            r = np.broadcast_to(rotation_matrices(nums(joint.fields.get("rotation", "0 0 1 0"))).as_matrix(),
                                (F, 3, 3))
        if (joint.DEF, "translation") in driven:
            t = play(driven[joint.DEF, "translation"], fractions, False)
        else:
            t = np.broadcast_to(nums(joint.fields.get("translation", "0 0 0")), (F, 3))
        rot4 = np.zeros((F, 4, 4))
        rot4[:, :3, :3] = r
        rot4[:, 3, 3] = 1
        m = parent @ translate(t) @ translate(c) @ rot4 @ translate(-c)       # T · C · R · -C
        name = joint.fields["name"]
        positions[name] = (m @ np.append(c, 1.0))[:, :3]
        local[name] = r
        stack += [(k, m) for k in joint.kids.get("children", []) if k.type == "Joint"]
    return positions, local


def fractions_of(n_frames: int) -> np.ndarray:
    return np.arange(n_frames) / max(n_frames - 1, 1)


def assert_replays(path: Path, motion: Motion, atol: float = 1e-9) -> None:
    """The file's joints, evaluated independently at every frame, are where humocap puts them."""
    pos, _ = evaluate(read_scene(path), fractions_of(len(motion)))
    expected = motion.joint_positions()
    for j, name in enumerate(motion.skeleton.joint_names):
        np.testing.assert_allclose(pos[name], expected[:, j], rtol=0, atol=atol, err_msg=name)


def interpolator_of(scene: Scene, joint: str, kind: str = "rotation") -> N:
    target = "hanim_" + joint
    (a,) = [a for a, fa, b, fb in scene.routes if b == target and fb == "set_" + kind]
    return scene.defs[a]


def key_frames(scene: Scene, joint: str, n_frames: int, kind: str = "rotation") -> np.ndarray:
    return nums(interpolator_of(scene, joint, kind).fields["key"]) * (n_frames - 1)


# ============================================================================ fixtures
SK = Skeleton.humanoid()


def posed_keys(rng, frames=(0, 7, 30, 31, 64, 99), n_frames=100, fps=25.0, step_deg=150) -> KeyframeSet:
    """Random keys whose consecutive rotations differ by less than ``step_deg`` per joint."""
    keys = KeyframeSet(SK, fps=fps, n_frames=n_frames)
    q = random_quats(rng, len(SK))
    root = SK.offsets[0].copy()
    for f in frames:
        keys.set(f, Pose(root, q))
        axis = rng.normal(size=(len(SK), 3))
        step = quat_from_axis_angle(axis, np.radians(rng.uniform(0, step_deg, len(SK))))
        q = quat_multiply(q, step)
        root = root + rng.normal(scale=0.3, size=3)
    return keys


@pytest.fixture
def keys(rng) -> KeyframeSet:
    return posed_keys(rng)


@functools.cache
def jumping_jacks() -> tuple[Skeleton, Motion]:
    path = SHARED_DATA / "bvh" / "ad_cmu1_jumping_jacks_30fps.bvh"
    if not path.is_file():
        pytest.fail(f"the shared BVH test file {path} is missing (see ../shared/data/MANIFEST.md)")
    return bvh.load(path)


SAVERS = {".x3d": hanim.save_x3d, ".wrl": hanim.save_vrml}


# ============================================================================ export: transforms
@pytest.mark.parametrize("suffix", SAVERS)
def test_exported_keys_replay_humocaps_forward_kinematics_at_every_frame(tmp_path, keys, suffix):
    path = tmp_path / f"keys{suffix}"
    SAVERS[suffix](path, SK, keys=keys)
    assert_replays(path, keys.interpolate("slerp"))


@pytest.mark.parametrize("suffix", SAVERS)
def test_an_exported_motion_of_a_real_bvh_skeleton_replays_every_frame(tmp_path, suffix):
    skeleton, motion = jumping_jacks()                    # 31 joints, names like LeftHip
    path = tmp_path / f"jacks{suffix}"
    SAVERS[suffix](path, skeleton, motion)
    scene = read_scene(path)
    assert_replays(path, motion, atol=1e-9)
    assert len(nums(interpolator_of(scene, "LeftKnee").fields["key"])) == len(motion)


def test_rest_pose_joint_centres_are_the_rest_positions_and_rotations_are_local(tmp_path, rng):
    keys = posed_keys(rng, frames=(0, 10), n_frames=11)
    path = tmp_path / "k.x3d"
    hanim.save_x3d(path, SK, keys=keys)
    scene = read_scene(path)
    rest, _ = forward_kinematics(SK, SK.offsets[0], np.tile([1.0, 0, 0, 0], (len(SK), 1)))
    _, local = evaluate(scene, fractions_of(11))
    for j, name in enumerate(SK.joint_names):
        joint = scene.defs["hanim_" + name]
        np.testing.assert_allclose(nums(joint.fields["center"]), rest[j], atol=1e-15)
        for f in (0, 10):                                 # the key's own local rotation, as written
            want = Rotation.from_quat(keys[f].rotations[j][[1, 2, 3, 0]]).as_matrix()
            np.testing.assert_allclose(local[name][f], want, atol=1e-12)


def test_root_translation_is_position_minus_rest_position(tmp_path, keys):
    path = tmp_path / "k.x3d"
    hanim.save_x3d(path, SK, keys=keys)
    scene = read_scene(path)
    interp = interpolator_of(scene, "HumanoidRoot", "translation")
    values = nums(interp.fields["keyValue"]).reshape(-1, 3)
    np.testing.assert_allclose(values, [keys[f].root_position - SK.offsets[0] for f in keys.frames],
                               atol=1e-15)


def test_the_humanoid_has_segments_sites_and_use_lists(tmp_path, keys):
    path = tmp_path / "k.x3d"
    hanim.save_x3d(path, SK, keys=keys)
    scene = read_scene(path)
    humanoid = humanoid_of(scene)
    assert humanoid.fields["name"] == "humocap" and humanoid.fields["version"] == "1.1"
    assert [j.fields["name"] for j in humanoid.kids["joints"]] == list(SK.joint_names)
    drawn = [SK.segment_names[j] for j in range(len(SK)) if SK.segment_radii[j] > 0]
    assert [s.fields["name"] for s in humanoid.kids["segments"]] == drawn
    assert sorted(s.fields["name"] for s in humanoid.kids["sites"]) == [
        "l_hand_tip", "l_hindfoot_tip", "r_hand_tip", "r_hindfoot_tip", "skull_tip"]
    assert all(n is scene.defs[n.DEF] for n in humanoid.kids["joints"])      # USE of the tree's joints


def test_segment_capsules_reach_the_skeletons_segment_ends(tmp_path):
    path = tmp_path / "rest.x3d"
    hanim.save_x3d(path, SK)                              # the humanoid only, no animation
    scene = read_scene(path)
    assert not any(n.type == "TimeSensor" for n in scene.nodes) and not scene.routes
    rest, _ = forward_kinematics(SK, SK.offsets[0], np.tile([1.0, 0, 0, 0], (len(SK), 1)))
    for j, _name in enumerate(SK.joint_names):
        if SK.segment_radii[j] == 0:
            continue
        seg = scene.defs["hanim_" + SK.segment_names[j]]
        (capsule,) = [k for k in seg.kids["children"] if k.type == "Transform"]
        r = float(SK.segment_radii[j])
        a, b = rest[j] + SK.segment_starts[j], rest[j] + SK.segment_ends[j]
        middle = nums(capsule.fields["translation"])
        np.testing.assert_allclose(middle, (a + b) / 2, atol=1e-12)
        parts = capsule.kids["children"]
        geometry = {p.kids["geometry"][0].type for p in parts if p.type == "Shape"}
        if len(parts) == 1:                               # shorter than its diameter: a sphere
            assert geometry == {"Sphere"} and np.linalg.norm(b - a) <= 2 * r + 1e-12
            continue
        cylinder = parts[0].kids["geometry"][0]
        assert cylinder.type == "Cylinder" and float(cylinder.fields["radius"]) == pytest.approx(r)
        turn = rotation_matrices(nums(capsule.fields["rotation"])).as_matrix()[0]
        half = float(cylinder.fields["height"]) / 2 + r   # core half length + the cap
        np.testing.assert_allclose(middle + turn @ [0, half, 0], b, atol=1e-12)
        np.testing.assert_allclose(middle - turn @ [0, half, 0], a, atol=1e-12)


def test_the_vrml_file_declares_the_hanim_1_1_protos(tmp_path, keys):
    path = tmp_path / "k.wrl"
    hanim.save_vrml(path, SK, keys=keys)
    protos = read_vrml_scene(path).protos
    assert set(protos) == {"Joint", "Segment", "Site", "Humanoid"}
    interface = {name: set(re.findall(r"(exposedField|field|eventIn)\s+(\w+)\s+(\w+)", text))
                 for name, text in protos.items()}
    # exactly as declared in nancy_hanim1.1.wrl (HANIM_NOTES.md); Site from NancyPrototypes
    assert interface["Joint"] == {("exposedField", t, n) for t, n in [
        ("SFVec3f", "center"), ("MFNode", "children"), ("MFFloat", "llimit"),
        ("SFRotation", "limitOrientation"), ("SFString", "name"), ("SFRotation", "rotation"),
        ("SFVec3f", "scale"), ("SFRotation", "scaleOrientation"), ("MFFloat", "stiffness"),
        ("SFVec3f", "translation"), ("MFFloat", "ulimit")]}
    assert {(n, t) for _, t, n in interface["Humanoid"]} == {
        ("bboxCenter", "SFVec3f"), ("bboxSize", "SFVec3f"), ("center", "SFVec3f"),
        ("humanoidBody", "MFNode"), ("info", "MFString"), ("joints", "MFNode"), ("name", "SFString"),
        ("rotation", "SFRotation"), ("scale", "SFVec3f"), ("scaleOrientation", "SFRotation"),
        ("segments", "MFNode"), ("sites", "MFNode"), ("translation", "SFVec3f"),
        ("version", "SFString"), ("viewpoints", "MFNode")}
    assert {n for _, _, n in interface["Segment"]} == {
        "bboxCenter", "bboxSize", "centerOfMass", "children", "coord", "displacers", "mass",
        "momentsOfInertia", "name", "addChildren", "removeChildren"}
    assert {n for _, _, n in interface["Site"]} == {
        "addChildren", "removeChildren", "bboxCenter", "bboxSize", "center", "children", "name",
        "rotation", "scale", "scaleOrientation", "translation"}


def test_x3d_and_vrml_hold_the_same_scene(tmp_path, keys):
    hanim.save_x3d(tmp_path / "k.x3d", SK, keys=keys)
    hanim.save_vrml(tmp_path / "k.wrl", SK, keys=keys)
    a, b = read_scene(tmp_path / "k.x3d"), read_scene(tmp_path / "k.wrl")
    assert set(a.defs) == set(b.defs) and a.routes == b.routes
    for name, node in a.defs.items():
        assert node.type == b.defs[name].type
        for f, v in node.fields.items():
            w = b.defs[name].fields[f]
            if re.fullmatch(r"[-+0-9.eE, ]+", v):
                np.testing.assert_array_equal(nums(v), nums(w))
            elif v in ("true", "false"):                    # SFBool: TRUE/FALSE in VRML
                assert w == v.upper(), (name, f)
            elif f not in ("info", "type"):                  # MFStrings: quoted alike, bracketed in VRML
                assert v == w, (name, f)


# ============================================================================ export: keys
def test_each_joint_keeps_the_key_frames_and_a_half_turn_gets_a_key_of_its_own(tmp_path):
    keys = KeyframeSet(SK, fps=30, n_frames=61)
    keys.set(0, Pose.rest(SK))
    pose = Pose.rest(SK).with_joint(SK, "l_elbow", [-180, 0, 0], degrees=True)     # exactly 180°
    pose = pose.with_joint(SK, "r_shoulder", [0, 0, 100], degrees=True)
    keys.set(60, pose)
    for suffix, save in SAVERS.items():
        path = tmp_path / f"half{suffix}"
        save(path, SK, keys=keys)
        scene = read_scene(path)
        np.testing.assert_allclose(key_frames(scene, "l_elbow", 61), [0, 30, 60], atol=1e-12)
        for name in SK.joint_names:
            if name != "l_elbow":
                np.testing.assert_allclose(key_frames(scene, name, 61), [0, 60], atol=1e-12)
        assert_replays(path, keys.interpolate("slerp"))


def test_a_half_turn_between_adjacent_frames_gets_a_half_frame_key(tmp_path):
    keys = KeyframeSet(SK, fps=30, n_frames=30)
    keys.set(10, Pose.rest(SK))
    keys.set(11, Pose.rest(SK).with_joint(SK, "skullbase", [0, 180, 0], degrees=True))
    path = tmp_path / "adjacent.x3d"
    hanim.save_x3d(path, SK, keys=keys)
    scene = read_scene(path)
    np.testing.assert_allclose(key_frames(scene, "skullbase", 30), [10, 10.5, 11], atol=1e-12)
    _, local = evaluate(scene, np.array([10.5 / 29]))
    want = keys.interpolate("slerp", frames=[10.5]).rotations[0, SK.index("skullbase")]
    np.testing.assert_allclose(local["skullbase"][0], Rotation.from_quat(want[[1, 2, 3, 0]]).as_matrix(),
                               atol=1e-12)


def test_a_dialled_turn_over_half_a_turn_replays_as_humocap_interpolates_it(tmp_path):
    keys = KeyframeSet(SK, fps=25, n_frames=100)
    keys.set(0, Pose.rest(SK))
    e = np.zeros((len(SK), 3))
    e[0] = [250, 0, 0]                                  # the whole body turns 250° about +Y (YXZ)
    keys.set(60, Pose.from_euler(SK, SK.offsets[0], e, degrees=True))
    assert [w.kind for w in keys.check()] == ["over_half_turn"]
    # slerp (humocap's and X3D's) takes the short way, 110° the other way: the same file replays it
    path = tmp_path / "slerp.x3d"
    hanim.save_x3d(path, SK, keys=keys)
    assert_replays(path, keys.interpolate("slerp"))
    np.testing.assert_allclose(key_frames(read_scene(path), "HumanoidRoot", 100), [0, 60], atol=1e-12)
    # Euler lerp follows the dialled 250°: the root gets the keys it needs, no other joint does
    path = tmp_path / "euler.x3d"
    hanim.save_x3d(path, SK, keys=keys, method="euler", angle_tolerance=1e-3)
    scene = read_scene(path)
    motion = keys.interpolate("euler")
    _, local = evaluate(scene, fractions_of(100))
    want = Rotation.from_quat(motion.rotations[:, 0][:, [1, 2, 3, 0]])
    err = (Rotation.from_matrix(local["HumanoidRoot"]) * want.inv()).magnitude()
    assert err.max() <= 1e-3
    turned = np.degrees(np.abs(np.diff(np.unwrap(
        Rotation.from_matrix(local["HumanoidRoot"]).as_euler("YXZ")[:, 0]))).sum())
    assert turned > 180                                  # the long way round, as dialled
    assert len(key_frames(scene, "HumanoidRoot", 100)) > 2
    assert all(len(key_frames(scene, n, 100)) == 2 for n in SK.joint_names[1:])


@pytest.mark.parametrize("method", ["spline", "nlerp", "axis_angle"])
def test_other_methods_replay_within_tolerance_with_extra_keys_only_where_needed(tmp_path, rng, method):
    keys = posed_keys(rng, frames=(0, 20, 45, 70), n_frames=80, step_deg=90)
    path = tmp_path / f"{method}.x3d"
    hanim.save_x3d(path, SK, keys=keys, method=method, angle_tolerance=2e-3, position_tolerance=1e-4)
    scene = read_scene(path)
    motion = keys.interpolate(method)
    _, local = evaluate(scene, fractions_of(80))
    for j, name in enumerate(SK.joint_names):
        got = Rotation.from_matrix(local[name])
        err = (got * Rotation.from_quat(motion.rotations[:, j][:, [1, 2, 3, 0]]).inv()).magnitude()
        assert err.max() <= 2e-3, name
        assert set(keys.frames) <= set(np.rint(key_frames(scene, name, 80)).astype(int))
    root = play(interpolator_of(scene, "HumanoidRoot", "translation"), fractions_of(80), False)
    assert np.abs(root + SK.offsets[0] - motion.root_positions).max() <= 1e-4
    n_keys = sum(len(key_frames(scene, n, 80)) for n in SK.joint_names)
    assert 4 * len(SK) < n_keys < 80 * len(SK)           # densified, but not every frame


# ============================================================================ export: arguments
def test_bad_export_arguments_are_refused(tmp_path, keys):
    motion = keys.interpolate()
    with pytest.raises(HumocapError, match="not both"):
        hanim.save_x3d(tmp_path / "a.x3d", SK, motion, keys=keys)
    with pytest.raises(HumocapError, match="motion: expected a humocap Motion, got KeyframeSet"):
        hanim.save_x3d(tmp_path / "a.x3d", SK, keys)
    with pytest.raises(HumocapError, match="method"):
        hanim.save_x3d(tmp_path / "a.x3d", SK, keys=keys, method="cubic")
    with pytest.raises(HumocapError, match="angle_tolerance"):
        hanim.save_x3d(tmp_path / "a.x3d", SK, keys=keys, method="euler", angle_tolerance=0)
    with pytest.raises(HumocapError, match="no keys"):
        hanim.save_vrml(tmp_path / "a.wrl", SK, keys=KeyframeSet(SK, 30, 10))
    _, jacks = jumping_jacks()
    with pytest.raises(HumocapError, match="differ"):
        hanim.save_x3d(tmp_path / "a.x3d", SK, jacks)
    with pytest.raises(HumocapError, match="keys: expected a humocap KeyframeSet"):
        hanim.save_x3d(tmp_path / "a.x3d", SK, keys=motion)
    with pytest.raises(HumocapError, match="Skeleton"):
        hanim.save_x3d(tmp_path / "a.x3d", "humanoid", keys=keys)
    assert not list(tmp_path.iterdir())


# ============================================================================ tovrmlx3d
def tovrmlx3d(path: Path, encoding: str) -> subprocess.CompletedProcess:
    exe = shutil.which("tovrmlx3d")
    if exe is None:
        pytest.fail("tovrmlx3d (the X3D/VRML converter of the view3dscene browser) is not installed: "
                    "apt-get install view3dscene")
    return subprocess.run([exe, str(path), f"--encoding={encoding}"], capture_output=True, text=True,
                          timeout=60, check=False)


@functools.cache
def exports(directory: str) -> dict[str, Path]:
    """Every kind of export, once per session."""
    d = Path(directory)
    rng = np.random.default_rng(7)
    keys = posed_keys(rng)
    half = KeyframeSet(SK, fps=30, n_frames=61)
    half.set(0, Pose.rest(SK))
    half.set(60, Pose.rest(SK).with_joint(SK, "l_elbow", [-180, 0, 0], degrees=True))
    skeleton, jacks = jumping_jacks()
    out = {}
    for suffix, save in SAVERS.items():
        for name, kwargs in (("keys", {"keys": keys}), ("euler", {"keys": keys, "method": "euler"}),
                             ("half_turn", {"keys": half}), ("rest", {})):
            out[name + suffix] = d / f"{name}{suffix}"
            save(out[name + suffix], SK, **kwargs)
        out["bvh_motion" + suffix] = d / f"bvh_motion{suffix}"
        save(out["bvh_motion" + suffix], skeleton, jacks)
    return out


@pytest.fixture(scope="module")
def exported(tmp_path_factory) -> dict[str, Path]:
    return exports(str(tmp_path_factory.mktemp("exports")))


EXPORTS = [f"{n}{s}" for s in SAVERS for n in ("keys", "euler", "half_turn", "rest", "bvh_motion")]


@pytest.mark.parametrize("encoding", ["classic", "xml"])
@pytest.mark.parametrize("name", EXPORTS)
def test_tovrmlx3d_reads_every_export_without_a_warning(exported, name, encoding):
    path = exported[name]
    out = tovrmlx3d(path, encoding)
    assert out.returncode == 0, out.stderr
    assert out.stderr == "", f"tovrmlx3d {path.name} --encoding={encoding}:\n{out.stderr}"
    scene = read_scene(path)
    for def_ in scene.defs:                               # everything came through
        assert def_ in out.stdout, def_
    assert out.stdout.count("ROUTE") >= len(scene.routes)


def test_tovrmlx3d_does_warn_about_unknown_nodes_and_fields(tmp_path):
    # the control for the test above: the tool does report what it does not know
    path = tmp_path / "bad.x3d"
    text = own_export_text()
    path.write_text(text.replace("<HAnimJoint DEF='hanim_l_hip'", "<HAnimJoint bogus='1' DEF='hanim_l_hip'")
                    .replace("<NavigationInfo", "<NoSuchNode/><NavigationInfo"))
    out = tovrmlx3d(path, "classic")
    assert out.returncode == 0
    assert 'Unknown X3D field name (unhandled X3D XML attribute) "bogus"' in out.stderr
    assert 'Unknown X3D node type "NoSuchNode"' in out.stderr


def test_the_vrml_file_as_re_encoded_by_tovrmlx3d_imports_to_the_same_keys(tmp_path, exported):
    out = tovrmlx3d(exported["keys.wrl"], "xml")          # Joints become ProtoInstances there
    path = tmp_path / "reencoded.x3d"
    path.write_text(out.stdout)
    back, ours = hanim.load_x3d(path), hanim.load_x3d(exported["keys.x3d"])
    assert back.frames == ours.frames and (back.fps, back.n_frames) == (ours.fps, ours.n_frames)
    for f in ours.frames:                                 # tovrmlx3d writes float32
        assert_quat_equal(back[f].rotations, ours[f].rotations, atol=1e-6)
        np.testing.assert_allclose(back[f].root_position, ours[f].root_position, atol=1e-6)


# ============================================================================ import: own files
@pytest.mark.parametrize("fps", [25.0, 29.97])
def test_reimporting_an_export_gives_back_the_key_frames(tmp_path, rng, fps):
    keys = posed_keys(rng, fps=fps)
    path = tmp_path / "k.x3d"
    hanim.save_x3d(path, SK, keys=keys)
    back, info = hanim.read_x3d(path)
    assert (back.fps, back.n_frames, back.frames) == (keys.fps, keys.n_frames, keys.frames)
    for f in keys.frames:
        assert_quat_equal(back[f].rotations, keys[f].rotations, atol=1e-9)
        np.testing.assert_allclose(back[f].root_position, keys[f].root_position, rtol=0, atol=1e-12)
    assert info.matched == SK.joint_names and info.dropped == () and info.unmatched == ()
    assert info.rounding < 1e-9 and info.merged == ()
    assert set(info.key_counts.values()) == {len(keys)}


def test_reimporting_with_a_half_turn_keeps_the_inserted_key(tmp_path):
    keys = KeyframeSet(SK, fps=30, n_frames=61)
    keys.set(0, Pose.rest(SK))
    keys.set(60, Pose.rest(SK).with_joint(SK, "l_elbow", [-180, 0, 0], degrees=True))
    path = tmp_path / "half.x3d"
    hanim.save_x3d(path, SK, keys=keys)
    back = hanim.load_x3d(path)
    assert back.frames == [0, 30, 60]
    a, b = back.interpolate("slerp"), keys.interpolate("slerp")
    np.testing.assert_allclose(a.joint_positions(), b.joint_positions(), atol=1e-9)


def test_reimporting_a_motion_export_gives_every_frame(tmp_path):
    skeleton, motion = jumping_jacks()
    path = tmp_path / "jacks.x3d"
    hanim.save_x3d(path, skeleton, motion)
    back = hanim.load_x3d(path, skeleton=skeleton)
    assert back.frames == list(range(len(motion))) and back.fps == motion.fps
    again = back.interpolate("slerp")
    assert_quat_equal(again.rotations, motion.rotations, atol=1e-9)
    np.testing.assert_allclose(again.root_positions, motion.root_positions, atol=1e-12)


def test_joint_name_variants_are_recognised(tmp_path, keys):
    path = tmp_path / "k.x3d"
    hanim.save_x3d(path, SK, keys=keys)
    text = path.read_text()
    for old, new in (("HumanoidRoot", "humanoid_root"), ("l_ankle", "l_talocrural"),
                     ("r_wrist", "r_radiocarpal"), ("'l_hip'", "'L_Hip'")):
        text = text.replace(old, new)
    path.write_text(text)
    back = hanim.load_x3d(path)
    assert back.frames == keys.frames
    for f in keys.frames:
        assert_quat_equal(back[f].rotations, keys[f].rotations, atol=1e-9)
        np.testing.assert_allclose(back[f].root_position, keys[f].root_position, atol=1e-12)


def test_a_skeleton_without_some_joints_drops_them_and_says_so(tmp_path, keys):
    names = [n for n in SK.joint_names if not n.endswith(("wrist", "ankle"))]
    idx = [SK.index(n) for n in names]
    legs = Skeleton(tuple(names), np.array([names.index(SK.joint_names[SK.parents[i]]) if i else -1
                                            for i in idx]), SK.offsets[idx])
    path = tmp_path / "k.x3d"
    hanim.save_x3d(path, SK, keys=keys)
    with pytest.warns(UserWarning, match="no joint l_ankle, r_ankle, l_wrist, r_wrist"):
        back, info = hanim.read_x3d(path, skeleton=legs)
    assert set(info.dropped) == {"l_ankle", "r_ankle", "l_wrist", "r_wrist"}
    for f in keys.frames:
        assert_quat_equal(back[f].rotations, keys[f].rotations[idx], atol=1e-9)
    assert "dropped" in back.notes


# ============================================================================ import: real files
def loa1_interpolators() -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """The walk's interpolators, read independently: joint -> (fractions, SFRotations), and
    'HumanoidRoot.translation' -> (fractions, vectors).  cycleInterval is the prototype's 2 s."""
    root = ET.parse(data_file(LOA1)).getroot()
    (cycle,) = [f.attrib["value"] for f in root.iter("field") if f.attrib["name"] == "cycleInterval"]
    assert float(cycle) == 2.0
    out = {}
    for el in root.iter():
        if el.tag in ("OrientationInterpolator", "PositionInterpolator"):
            name = el.attrib["DEF"].removesuffix("_ANIMATOR").lower()
            name = {"humanoidroot": "HumanoidRoot", "humanoidroot_position": "HumanoidRoot.translation"
                    }.get(name, name)
            key = nums(el.attrib["key"])
            out[name] = (key, nums(el.attrib["keyValue"]).reshape(len(key), -1))
    return out


def read_loa1(**kwargs) -> hanim.HanimFile:
    with pytest.warns(UserWarning, match="no joint l_midtarsal, r_midtarsal; their animation is dropped"):
        return hanim.read_x3d(data_file(LOA1), **kwargs)


def test_loa1_walk_imports_its_16_joints_and_drops_the_midtarsals():
    with pytest.warns(UserWarning, match="no joint l_midtarsal, r_midtarsal"):
        keys, info = hanim.read_x3d(data_file(LOA1), fps=12)
    file = loa1_interpolators()
    assert info.matched == SK.joint_names
    assert info.dropped == ("l_midtarsal", "r_midtarsal") and info.unmatched == ()
    assert info.key_counts == {name: len(k) for name, (k, _) in file.items() if "midtarsal" not in name}
    assert info.cycle_interval == 2.0 and keys.n_frames == 25 and keys.fps == 12
    # keys in 24ths of the 2 s cycle, written with 4 digits: 12 fps frames hold them all
    union = np.unique(np.concatenate([k for n, (k, _) in file.items() if "midtarsal" not in n]))
    assert keys.frames == sorted(set(np.rint(union * 24).astype(int)))
    assert info.rounding < 0.0025 and info.merged == ()


def test_loa1_walk_interpolates_as_the_files_own_interpolators(rng):
    keys, info = read_loa1(fps=12)
    file = loa1_interpolators()
    fractions = np.concatenate([rng.uniform(0, 1, 400), [0, 1], *[k for k, _ in file.values()]])
    # the frame position of a time: linear between the key times and their (rounded) frames
    frames = np.interp(fractions * 2.0, info.key_times, info.frames)
    motion = keys.interpolate("slerp", frames=frames)
    worst = 0.0
    for name, (key, values) in file.items():
        if name == "HumanoidRoot.translation":
            want = np.stack([np.interp(fractions, key, values[:, c]) for c in range(3)], axis=-1)
            np.testing.assert_allclose(motion.root_positions, SK.offsets[0] + want, rtol=0, atol=1e-12)
            continue
        if "midtarsal" in name:
            continue
        want = Slerp(key, rotation_matrices(values))(fractions)
        got = Rotation.from_quat(motion.rotations[:, SK.index(name)][:, [1, 2, 3, 0]])
        err = (got * want.inv()).magnitude()
        worst = max(worst, err.max())
    assert worst < 1e-12, f"{np.degrees(worst):.3g}°"


def test_loa1_walk_at_30_fps_matches_at_the_key_times_and_is_close_between(rng):
    keys, info = read_loa1()                             # default 30 fps: keys move up to half a frame
    assert keys.fps == 30 and keys.n_frames == 61 and 0.4 < info.rounding <= 0.5
    file = loa1_interpolators()
    for name in ("l_hip", "r_knee", "skullbase"):
        key, values = file[name]
        want = Slerp(key, rotation_matrices(values))(key).as_matrix()
        got = keys.interpolate("slerp", frames=np.floor(key * 60 + 0.5)).rotations[:, SK.index(name)]
        np.testing.assert_allclose(Rotation.from_quat(got[:, [1, 2, 3, 0]]).as_matrix(), want, atol=1e-12)
        # at plain frame times t = f / fps the shift of the keys shows, a little
        f = np.arange(61)
        plain = Slerp(key, rotation_matrices(values))(f / 60)
        got = Rotation.from_quat(keys.interpolate("slerp").rotations[:, SK.index(name)][:, [1, 2, 3, 0]])
        assert np.degrees((got * plain.inv()).magnitude().max()) < 3.0


def test_too_few_frames_for_the_key_times_merges_them_with_a_warning():
    with pytest.warns(UserWarning, match="fall on the frame of another"):
        keys, info = read_loa1(fps=5)
    assert len(info.merged) > 0 and len(keys) + len(info.merged) == len(info.key_times)


def test_diamond_man_is_a_standing_template_one_rest_key(recwarn):
    keys, info = hanim.read_x3d(data_file(DIAMOND))
    assert not [w for w in recwarn if "no joint" in str(w.message)]     # nothing animated is lost
    assert keys.frames == [0] and keys.n_frames == 1 and info.matched == ()
    assert set(info.dropped) == {"vl1", "vc4", "l_midtarsal", "r_midtarsal"}
    assert len(info.centers) == 20
    np.testing.assert_allclose(info.centers["l_knee"], [0.1040, 0.4867, 0.0308])
    assert keys[0] == Pose(SK.offsets[0], np.tile([1.0, 0, 0, 0], (len(SK), 1)))


def test_static_joint_rotations_are_the_pose_when_nothing_animates_them(tmp_path):
    text = data_file(DIAMOND).read_text().replace(
        "name='l_elbow'", "name='l_elbow' rotation='1 0 0 -1.2'")
    path = tmp_path / "bent.x3d"
    path.write_text(text)
    keys = hanim.load_x3d(path)
    assert_quat_equal(keys[0].rotations[SK.index("l_elbow")], quat_from_axis_angle([1, 0, 0], -1.2))


def test_the_walk_plays_on_diamond_man_from_one_file(tmp_path):
    # an animation routed to a humanoid in the same file: the ROUTEs name the joints
    walk = ET.parse(data_file(LOA1)).getroot()
    body = data_file(DIAMOND).read_text()
    interps = []
    for el in walk.iter():
        if el.tag in ("OrientationInterpolator", "PositionInterpolator"):
            joint = el.attrib["DEF"].removesuffix("_ANIMATOR").lower().removesuffix("_position")
            joint = "HumanoidRoot" if joint == "humanoidroot" else joint
            kind = "translation" if el.tag == "PositionInterpolator" else "rotation"
            interps.append(f"<{el.tag} DEF='{el.attrib['DEF']}' key='{el.attrib['key']}' "
                           f"keyValue='{el.attrib['keyValue']}'/>"
                           f"<ROUTE fromNode='T' fromField='fraction_changed' toNode='{el.attrib['DEF']}' "
                           "toField='set_fraction'/>"
                           f"<ROUTE fromNode='{el.attrib['DEF']}' fromField='value_changed' "
                           f"toNode='hanim_{joint}' toField='set_{kind}'/>")
    path = tmp_path / "walking_diamond.x3d"
    path.write_text(body.replace("</Scene>", "<TimeSensor DEF='T' cycleInterval='2' loop='true'/>"
                                 + "".join(interps) + "</Scene>"))
    with pytest.warns(UserWarning, match="no joint l_midtarsal, r_midtarsal"):
        keys, info = hanim.read_x3d(path, fps=12)
    reference, _ = read_loa1(fps=12)
    assert keys.frames == reference.frames and info.matched == SK.joint_names
    for f in keys.frames:
        assert_quat_equal(keys[f].rotations, reference[f].rotations, atol=1e-15)


def test_the_prototype_instance_sets_the_cycle_interval(tmp_path):
    path = tmp_path / "slow_walk.x3d"
    path.write_text(data_file(LOA1).read_text().replace("</Scene>", (
        "<ProtoInstance name='LOA1_WalkAnimation'><fieldValue name='cycleInterval' value='4'/>"
        "</ProtoInstance></Scene>")))
    with pytest.warns(UserWarning, match="midtarsal"):
        keys, info = hanim.read_x3d(path, fps=6)           # 4 s: the 24ths are 1/6 s apart
    reference, _ = read_loa1(fps=12)
    assert info.cycle_interval == 4.0 and keys.n_frames == 25 and keys.frames == reference.frames


def small_file(tmp_path: Path, key: str, key_value: str, extra: str = "") -> Path:
    path = tmp_path / "small.x3d"
    path.write_text(f"""<?xml version='1.0' encoding='UTF-8'?>
<X3D profile='Immersive' version='3.3'><Scene>
<HAnimHumanoid><HAnimJoint DEF='hanim_l_elbow' name='l_elbow' containerField='skeleton'/></HAnimHumanoid>
<Transform DEF='box'/>
<TimeSensor DEF='clock' cycleInterval='2' loop='true'/>
<OrientationInterpolator DEF='bend' key='{key}' keyValue='{key_value}'/>
<ROUTE fromNode='clock' fromField='fraction_changed' toNode='bend' toField='set_fraction'/>
<ROUTE fromNode='bend' fromField='value_changed' toNode='hanim_l_elbow' toField='set_rotation'/>
{extra}</Scene></X3D>
""")
    return path


def test_keys_beyond_the_cycle_act_at_its_ends_and_repeated_keys_jump(tmp_path):
    path = small_file(tmp_path, "-0.5 0.25 0.25 1.5", "1 0 0 -1  1 0 0 0.2  1 0 0 0.6  1 0 0 2")
    keys, info = hanim.read_x3d(path, fps=10)            # 2 s: fraction 0.25 is frame 5
    assert keys.frames == [0, 4, 5, 20] and keys.n_frames == 21 and info.key_counts == {"l_elbow": 4}

    def file_angle(fraction):                             # the file's own meaning, by hand
        if fraction < 0.25:
            return -1 + 1.2 * (fraction + 0.5) / 0.75     # from -1 (at -0.5) to 0.2 (at 0.25)
        return 0.6 + 1.4 * (fraction - 0.25) / 1.25       # from 0.6 (at 0.25) to 2 (at 1.5)

    q = keys.interpolate("slerp").rotations[:, SK.index("l_elbow")]
    angle = 2 * np.arctan2(q[:, 1], q[:, 0])             # about +x, signed
    np.testing.assert_allclose(angle, [file_angle(f / 20) for f in range(21)], atol=1e-12)


def test_interpolators_that_drive_no_joint_rotation_are_listed(tmp_path):
    extra = ("<OrientationInterpolator DEF='spin' key='0 1' keyValue='0 1 0 0 0 1 0 3'/>"
             "<ROUTE fromNode='spin' fromField='value_changed' toNode='box' toField='set_rotation'/>"
             "<PositionInterpolator DEF='lift' key='0 1' keyValue='0 0 0 0 1 0'/>"
             "<ROUTE fromNode='lift' fromField='value_changed' toNode='hanim_l_elbow' "
             "toField='set_translation'/>")
    with pytest.warns(UserWarning, match="interpolators not used: spin: drives no joint rotation"):
        _, info = hanim.read_x3d(small_file(tmp_path, "0 1", "1 0 0 0 1 0 0 1", extra))
    assert info.matched == ("l_elbow",)
    assert info.unmatched == ("spin: drives no joint rotation that could be identified",
                              "lift: translation of l_elbow (only the root translates in humocap)")


def test_a_motion_whose_joints_translate_writes_their_translation(tmp_path, rng):
    frames = 12
    rotations = random_quats(rng, frames, len(SK))
    offsets = np.broadcast_to(SK.offsets, (frames, len(SK), 3)).copy()
    offsets[:, SK.index("l_elbow"), 1] -= np.linspace(0, 0.05, frames)     # the forearm stretches
    motion = Motion(SK.offsets[0] + rng.normal(size=(frames, 3)), rotations, 30.0, SK, offsets)
    for suffix, save in SAVERS.items():
        path = tmp_path / f"stretch{suffix}"
        save(path, SK, motion)
        assert_replays(path, motion)
        scene = read_scene(path)
        assert {b for _, _, b, fb in scene.routes if fb == "set_translation"} == {
            "hanim_HumanoidRoot", "hanim_l_elbow"}


# ============================================================================ import: errors and safety
@functools.cache
def own_export_text() -> str:
    """humocap's X3D export of ``posed_keys(default_rng(7))``."""
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "keys.x3d"
        hanim.save_x3d(path, SK, keys=posed_keys(np.random.default_rng(7)))
        return path.read_text()


def own_export(tmp_path: Path) -> str:
    return own_export_text()


def sub(text: str, pattern: str, replacement: str) -> str:
    out, n = re.subn(pattern, replacement, text, count=1)
    assert n == 1, pattern
    return out


BAD = [
    # (how to spoil the file, the message, the field)
    (lambda t: t[:len(t) // 2], "not well-formed", None),
    (lambda t: "#VRML V2.0 utf8\n" + t, "classic", None),
    (lambda t: sub(t, r"<X3D ", "<Y3D ").replace("</X3D>", "</Y3D>"), "root element <X3D>", None),
    (lambda t: sub(t, r"(l_hip_rotation_interpolator' key=')", r"\g<1>0.01 "), "values for",
     "l_hip_rotation_interpolator.keyValue"),
    (lambda t: sub(t, r"(l_hip_rotation_interpolator' key='[^']*' keyValue=')", r"\g<1>nan "),
     "expected numbers", "l_hip_rotation_interpolator.keyValue"),
    (lambda t: sub(t, r"(l_hip_rotation_interpolator' key=')[^ ]+", r"\g<1>0.5"), "must not decrease",
     "l_hip_rotation_interpolator.key"),
    (lambda t: sub(t, r"cycleInterval='[^']*'", "cycleInterval='0'"), "positive time",
     "humocap_clock.cycleInterval"),
    (lambda t: sub(t, r"cycleInterval='[^']*'", "cycleInterval='1e300'"), "out of range",
     "humocap_clock.cycleInterval"),
    # 1e5 s at the file's 30 fps: 3,000,001 frames × 16 joints, over the memory budget
    (lambda t: sub(t, r"cycleInterval='[^']*'", "cycleInterval='1e5'"),
     "more than 1048576 frames are not read (the limit for 16 joints", None),
    (lambda t: sub(t, r"(DEF='hanim_l_hip' name='l_hip' center=')", r"\g<1>1e999 "),
     "too large", "hanim_l_hip.center"),
    (lambda t: sub(t, r"(DEF='hanim_l_hip' name='l_hip' center=')", r"\g<1>1 "),
     "expected 3 numbers, got 4", "hanim_l_hip.center"),
    (lambda t: t.replace("<Scene>", "<Scene>&undefined;"), "&undefined; is not defined", None),
]


@pytest.mark.parametrize("spoil, message, field_", BAD)
def test_bad_files_raise_file_format_error_naming_the_place(tmp_path, spoil, message, field_):
    text = spoil(own_export(tmp_path))
    path = tmp_path / "bad.x3d"
    path.write_text(text)
    with pytest.raises(FileFormatError, match=re.escape(message)) as caught:
        hanim.load_x3d(path)
    assert caught.value.field == field_
    assert caught.value.line is None or 1 <= caught.value.line <= text.count("\n") + 1


LAUGHS = ('<?xml version="1.0"?>\n<!DOCTYPE X3D [\n<!ENTITY a "ha">\n'
          + "".join(f'<!ENTITY {chr(98 + i)} "{("&" + chr(97 + i) + ";") * 10}">\n' for i in range(9))
          + ']>\n<X3D><Scene><WorldInfo title="&j;"/></Scene></X3D>\n')


@pytest.mark.parametrize("text, message", [
    (LAUGHS, "internal subset"),
    (('<?xml version="1.0"?>\n<!DOCTYPE X3D [<!ENTITY x SYSTEM "file:///etc/passwd">]>\n'
      '<X3D><Scene><WorldInfo title="&x;"/></Scene></X3D>'), "internal subset"),
    ('<?xml version="1.0"?>\n<X3D><Scene><WorldInfo title="&x;"/></Scene></X3D>', "undefined entity"),
])
def test_entity_tricks_are_refused_quickly(tmp_path, text, message):
    path = tmp_path / "evil.x3d"
    path.write_text(text)
    start = time.perf_counter()
    with pytest.raises(FileFormatError, match=message):
        hanim.load_x3d(path)
    assert time.perf_counter() - start < 0.5


def test_a_doctype_naming_an_external_dtd_is_read_without_fetching_it(tmp_path):
    path = tmp_path / "dtd.x3d"
    path.write_text(own_export(tmp_path).replace("https://www.web3d.org/specifications/x3d-3.3.dtd",
                                                 "http://127.0.0.1:9/never-fetched.dtd"))
    assert hanim.load_x3d(path).frames == posed_keys(np.random.default_rng(7)).frames


def test_bad_import_arguments(tmp_path):
    with pytest.raises(HumocapError, match="fps"):
        hanim.load_x3d(data_file(LOA1), fps=0)
    with pytest.raises(FileNotFoundError):
        hanim.load_x3d(tmp_path / "missing.x3d")
    with pytest.raises(FileFormatError, match="is a folder, expected an .x3d file") as caught:
        hanim.load_x3d(tmp_path)                           # issue 13: was IsADirectoryError
    assert caught.value.path == str(tmp_path)


def test_elements_nested_deeper_than_max_depth_are_refused(tmp_path):
    text = data_file(LOA1).read_text()
    scene = text.index("<Scene>") + len("<Scene>")
    path = tmp_path / "deep.x3d"
    n = hanim.MAX_DEPTH
    path.write_text(text[:scene] + "<Group>" * n + "</Group>" * n + text[scene:])
    with time_limit(5.0), pytest.raises(FileFormatError, match="nested more than 10000 deep") as caught:
        hanim.load_x3d(path)
    assert caught.value.line == text[:scene].count("\n") + 1


def test_a_prototype_animation_in_a_large_document_is_read_in_one_pass(tmp_path, monkeypatch):
    """Found by tests/test_fuzz.py: every interpolator of a prototype scanned the whole
    document for its instance (LOA1 after 200,000 Groups: 6.5 s, 2.7 s now).  Counted,
    not timed: the elements the reader walks (its element tree's ``iter``) stay within a
    few passes over the document, not one per interpolator."""
    from humocap.io.hanim import read
    text = data_file(LOA1).read_text()
    scene = text.index("<Scene>") + len("<Scene>")
    path = tmp_path / "nested.x3d"
    n = 20_000
    path.write_text(text[:scene] + "<Group/>" * n + text[scene:])
    walked = []
    plain = read._El.iter
    monkeypatch.setattr(read._El, "iter", lambda self: (walked.append(1) or el for el in plain(self)))
    with pytest.warns(UserWarning, match="no joint l_midtarsal"):
        assert hanim.read_x3d(path, fps=12).info.matched == read_loa1().info.matched
    elements = n + text.count("<") - text.count("</") - text.count("<!") - text.count("<?")
    print(f"walked {len(walked)} elements for a document of {elements}")
    assert len(walked) <= 2 * 2 * elements                  # two reads: this file and LOA1's own


@pytest.mark.parametrize("suffix", SAVERS)
def test_a_chain_of_1000_joints_is_written_without_recursion(tmp_path, suffix):
    """Issue 13: the serialisers recursed once per joint level (RecursionError at 1,000)."""
    n = 1000
    chain = Skeleton(tuple(f"j{i}" for i in range(n)), np.arange(n) - 1, np.tile([0, 0.01, 0], (n, 1)))
    bend = np.tile([1.0, 0, 0, 0], (2, n, 1))
    bend[1, :, :] = quat_from_axis_angle([0, 0, 1], np.radians(0.3))
    motion = Motion(np.zeros((2, 3)), bend, 10, chain)
    path = tmp_path / f"chain{suffix}"
    SAVERS[suffix](path, chain, motion)
    text = path.read_text()
    assert text.count("DEF hanim_j999 Joint" if suffix == ".wrl" else "DEF='hanim_j999'") == 1
    assert max(len(line) - len(line.lstrip(" ")) for line in text.splitlines()) <= 2 * 64 + 4
    if suffix == ".x3d":                                   # and it reads back, every joint
        back = hanim.read_x3d(path, skeleton=chain)
        assert len(back.info.matched) == n
        assert_quat_equal(back.keys[1].rotations, bend[1], atol=1e-12)


# ============================================================================ fuzzing
GARBAGE = ["", "nan", "NaN", "inf", "-1e999", "1e308", "1e308 1e308 1e308 1e308", "0 0 0 0", "-1", "0",
           "abc", "1,,2", "1.2.3", "--1", "1e", ".", "\u00e9", "&amp;", "1e-400", "0 1 0 nan", "+.5 -.5e3",
           "1_0", "\uff11", "true", "'", "1 " * 3000, "-0", "0x10", "1e20 1e20 1e20"]
ATTRIBUTE = re.compile(r"""(\w+)=(?:'[^']*'|"[^"]*")""")
NUMBER = re.compile(r"[-+]?\d*\.?\d+(?:[eE][-+]?\d+)?")
INSERTS = ["key='1e308 2e308'", "cycleInterval='1e300'", "<", "&", "]]>", "<!ENTITY a 'b'>", "\x00", "<X3D>",
           "</Scene>", "<!DOCTYPE X3D []>",
           "<ROUTE fromNode='TIMER' fromField='fraction_changed' toNode='L_HIP_ANIMATOR' toField='set_fraction'/>"]


ELEMENT = re.compile(r"<\w+(?:\s+\w+(?::\w+)?=(?:'[^']*'|\"[^\"]*\"))*\s*/>")   # self-closing
# operation: weight (most keep the XML well-formed, so that the X3D reading is exercised)
OPS = {"attribute": 4, "numbers": 4, "no attribute": 1, "element": 2, "element twice": 2,
       "line": 1, "line twice": 1, "swap lines": 1, "truncate": 1, "rename": 1, "insert": 1, "key": 1}
P = np.array(list(OPS.values()), float) / sum(OPS.values())


def pick(rng: np.random.Generator, items: list):
    return items[int(rng.integers(len(items)))] if items else None


def mutate(text: str, rng: np.random.Generator) -> str:
    op = list(OPS)[rng.choice(len(OPS), p=P)]
    if op in ("attribute", "numbers", "no attribute"):
        a = pick(rng, list(ATTRIBUTE.finditer(text)))
        if a is None:
            return text
        if op == "attribute":                             # a garbage value
            new = f"{a.group(1)}='{pick(rng, GARBAGE)}'"
        elif op == "no attribute":
            new = ""
        else:                                             # wrong counts and extreme numbers
            numbers = NUMBER.findall(a.group(0)[len(a.group(1)) + 2:-1]) or ["0"]
            i = int(rng.integers(len(numbers)))
            choice = rng.integers(4)
            if choice == 0:
                del numbers[i]
            elif choice == 1:
                numbers.insert(i, numbers[i])
            else:
                numbers[i] = pick(rng, ["1e308", "-1e-320", "nan", "4e9", "-7", "1e999"])
            new = f"{a.group(1)}='{' '.join(numbers)}'"
        return text[:a.start()] + new + text[a.end():]
    if op in ("element", "element twice"):                # delete or duplicate an element
        e = pick(rng, list(ELEMENT.finditer(text)))
        if e is None:
            return text
        return text[:e.start()] + (e.group(0) * 2 if op == "element twice" else "") + text[e.end():]
    if op == "truncate":
        return text[:int(rng.integers(len(text) + 1))]
    if op == "rename":                                    # one element type becomes unknown
        tag = pick(rng, sorted(set(re.findall(r"<(\w+)", text))))
        return re.sub(rf"<(/?){tag}\b", r"<\1Foo", text) if tag else text
    if op == "insert":
        pos = int(rng.integers(len(text) + 1))
        return text[:pos] + pick(rng, INSERTS) + text[pos:]
    if op == "key":                                       # a key time out of [0, 1] or repeated
        return re.sub(r"key='([^']*)'", lambda m: "key='" + m.group(1).replace(
            "0.5", pick(rng, ["-0.5", "1.5", "0.375", "0.5 0.5"]), 1) + "'", text, count=1)
    lines = text.split("\n")
    k = int(rng.integers(len(lines)))
    if op == "line":
        del lines[k]
    elif op == "line twice":
        lines.insert(k, lines[k])
    else:
        m = int(rng.integers(len(lines)))
        lines[k], lines[m] = lines[m], lines[k]
    return "\n".join(lines)


FUZZ_EXAMPLES = 500       # the bigger, process-isolated campaign: tests/test_fuzz.py, benchmarks/bench_fuzz.py


def test_mutated_files_load_or_raise_file_format_error_only(tmp_path):
    bases = [data_file(LOA1).read_text(), data_file(DIAMOND).read_text(), own_export(tmp_path)]
    rng = np.random.default_rng(7)
    path = tmp_path / "fuzzed.x3d"
    outcomes = {"loaded": 0, "FileFormatError": 0}
    for example in range(FUZZ_EXAMPLES):
        text = bases[example % len(bases)]
        for _ in range(int(rng.integers(1, 4))):
            text = mutate(text, rng)
        path.write_bytes(text.encode("utf-8", "surrogatepass"))
        try:
            with time_limit(2.0), warnings.catch_warnings():
                warnings.simplefilter("ignore", UserWarning)
                keys = hanim.load_x3d(path, fps=12)
        except FileFormatError as exc:
            assert exc.line is None or exc.line >= 1
            outcomes["FileFormatError"] += 1
            continue
        except Exception as exc:                          # pragma: no cover - the failure report
            (tmp_path / "crash.x3d").write_text(text)
            raise AssertionError(f"example {example}: {type(exc).__name__}: {exc} "
                                 f"(file kept at {tmp_path / 'crash.x3d'})") from exc
        outcomes["loaded"] += 1
        motion = keys.interpolate("slerp")
        assert np.all(np.isfinite(motion.rotations)) and np.all(np.isfinite(motion.root_positions))
    assert min(outcomes.values()) > FUZZ_EXAMPLES // 10, outcomes   # both paths well exercised
