"""Specification of :mod:`humocap.io.gltf`: glTF 2.0 export.

Files are read back with ``pygltflib`` and evaluated by this module's own sampler code
(slerp as the glTF spec defines it, without sign flips) and its own 4×4 forward
kinematics, then compared with humocap's ``Motion.joint_positions()``.  Every exported
kind of file goes through the Khronos glTF validator (npm ``gltf-validator``, run by
``tests/gltf_validate.mjs`` under Node), which must report no errors and no warnings.
The validator is required, never skipped: install it with ``npm ci --prefix tests``.
"""

from __future__ import annotations

import base64
import functools
import json
import shutil
import struct
import subprocess
from pathlib import Path

import numpy as np
import pygltflib
import pytest

from humocap import HumocapError, KeyframeSet, Motion, Pose, Skeleton
from humocap.io import bvh, gltf
from humocap.rotations import quat_angle, quat_from_axis_angle, quat_from_euler

TESTS = Path(__file__).resolve().parent
DATA = TESTS.parents[1] / "shared" / "data" / "bvh"
VALIDATOR = TESTS / "node_modules" / "gltf-validator"
INSTALL = "npm ci --prefix tests   (Node.js >= 18: Debian packages nodejs npm)"


# ============================================================================ motions
def humanoid_keys(n_frames: int = 64, fps: float = 30.0) -> KeyframeSet:
    """Keys with large rotations on every joint, a moving root, and one ~175° step.

    The root turns 0° → 100° → 275° about +Y (the second step is 175°, a near half
    turn, which the exporter splits), every other joint has Euler angles up to ±60°.
    """
    sk = Skeleton.humanoid()
    rng = np.random.default_rng(7)
    keys = KeyframeSet(sk, fps, n_frames)
    for frame, yaw in zip((4, 20, 41, 59), (0.0, 100.0, 275.0, 230.0)):
        euler = np.radians(rng.uniform(-60, 60, (len(sk), 3)))
        euler[0] = np.radians([rng.uniform(-20, 20), yaw, rng.uniform(-20, 20)])
        keys.set(frame, Pose.from_euler(sk, sk.offsets[0] + rng.normal(0, 0.3, 3), euler))
    return keys


def stretch_motion() -> Motion:
    """The humanoid with per-frame offsets: the elbows and the skull base translate."""
    sk = Skeleton.humanoid()
    n = 24
    rng = np.random.default_rng(11)
    rot = quat_from_euler(np.radians(rng.uniform(-40, 40, (n, len(sk), 3))), "XYZ")
    offsets = np.broadcast_to(sk.offsets, (n,) + sk.offsets.shape).copy()
    wave = np.sin(np.linspace(0, 2 * np.pi, n))[:, None]
    for name, direction in (("l_elbow", (0, -0.05, 0.02)), ("r_elbow", (0, -0.04, 0)),
                            ("skullbase", (0.01, 0.03, 0))):
        offsets[:, sk.index(name)] += wave * np.array(direction)
    root = sk.offsets[0] + np.linspace([0, 0, 0], [0.5, 0.1, 1.0], n)
    return Motion(root, rot, 24.0, sk, offsets)


@functools.cache
def cmu_walk() -> tuple[Skeleton, Motion]:
    path = DATA / "cmu_131_01_walk.bvh"
    if not path.is_file():
        pytest.fail(f"the shared BVH test file {path} is missing (see ../shared/data/MANIFEST.md)")
    return bvh.load(path)


# ============================================================================ reading glTF
class GltfFile:
    """A glTF file read with pygltflib, its binary buffer, and accessors as float64 arrays."""

    def __init__(self, path: Path):
        self.path = Path(path)
        self.gltf = pygltflib.GLTF2().load(str(path))
        uri = self.gltf.buffers[0].uri
        if uri is None:
            self.blob = self.gltf.binary_blob()
        else:
            header, _, payload = uri.partition(",")
            assert header == "data:application/octet-stream;base64", header
            self.blob = base64.b64decode(payload)

    def accessor(self, index: int) -> np.ndarray:
        acc = self.gltf.accessors[index]
        view = self.gltf.bufferViews[acc.bufferView]
        dtype = {5126: np.float32, 5123: np.uint16, 5125: np.uint32}[acc.componentType]
        width = {"SCALAR": 1, "VEC3": 3, "VEC4": 4}[acc.type]
        assert view.byteStride in (None, 0), "tightly packed views expected"
        start = view.byteOffset + (acc.byteOffset or 0)
        data = np.frombuffer(self.blob, dtype, acc.count * width, start)
        return data.reshape(acc.count, width).squeeze(-1) if width == 1 else data.reshape(acc.count, width)

    def channels(self) -> dict[tuple[int, str], tuple[np.ndarray, np.ndarray, str]]:
        """(node, path) → (times, values as float64, interpolation)."""
        anim = self.gltf.animations[0]
        out = {}
        for ch in anim.channels:
            s = anim.samplers[ch.sampler]
            out[ch.target.node, ch.target.path] = (self.accessor(s.input).astype(float),
                                                   self.accessor(s.output).astype(float),
                                                   s.interpolation)
        return out


def sample(times: np.ndarray, values: np.ndarray, t: np.ndarray, rule: str) -> np.ndarray:
    """Evaluate a LINEAR sampler at ``t`` (clamped to its range, as glTF specifies).

    ``rule``: ``"lerp"`` (translation), ``"slerp"`` (rotation, the great arc between the
    stored values, no sign flip) or ``"nlerp"`` (componentwise, then normalised).
    """
    if len(times) == 1:
        return np.repeat(values[:1], len(t), axis=0)
    t = np.clip(t, times[0], times[-1])
    k = np.clip(np.searchsorted(times, t, side="right") - 1, 0, len(times) - 2)
    u = ((t - times[k]) / (times[k + 1] - times[k]))[:, None]
    a, b = values[k], values[k + 1]
    if rule == "lerp":
        return (1 - u) * a + u * b
    if rule == "nlerp":
        q = (1 - u) * a + u * b
        return q / np.linalg.norm(q, axis=1, keepdims=True)
    a = a / np.linalg.norm(a, axis=1, keepdims=True)
    b = b / np.linalg.norm(b, axis=1, keepdims=True)
    theta = np.arccos(np.clip(np.sum(a * b, axis=1, keepdims=True), -1, 1))
    small = theta < 1e-6
    s = np.where(small, 1.0, np.sin(theta))
    wa = np.where(small, 1 - u, np.sin((1 - u) * theta) / s)
    wb = np.where(small, u, np.sin(u * theta) / s)
    q = wa * a + wb * b
    return q / np.linalg.norm(q, axis=1, keepdims=True)


def matrix_from_xyzw(q: np.ndarray) -> np.ndarray:
    """Rotation matrices (..., 3, 3) of glTF quaternions (x, y, z, w), written out."""
    x, y, z, w = np.moveaxis(q / np.linalg.norm(q, axis=-1, keepdims=True), -1, 0)
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], -1),
        np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], -1),
        np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], -1),
    ], -2)


def node_positions(f: GltfFile, t: np.ndarray, rotation_rule: str = "slerp") -> np.ndarray:
    """World origins (T, N, 3) of every node at times ``t``: scene graph, 4×4 matrices."""
    nodes = f.gltf.nodes
    channels = f.channels()
    n = len(nodes)
    world = np.zeros((len(t), n, 4, 4))
    stack = [(i, np.broadcast_to(np.eye(4), (len(t), 4, 4))) for i in f.gltf.scenes[0].nodes]
    while stack:
        i, parent = stack.pop()
        node = nodes[i]
        trans = np.broadcast_to(np.array(node.translation or [0.0, 0, 0], float), (len(t), 3))
        quat = np.broadcast_to(np.array(node.rotation or [0.0, 0, 0, 1], float), (len(t), 4))
        if (i, "translation") in channels:
            times, values, _ = channels[i, "translation"]
            trans = sample(times, values, t, "lerp")
        if (i, "rotation") in channels:
            times, values, _ = channels[i, "rotation"]
            quat = sample(times, values, t, rotation_rule)
        local = np.zeros((len(t), 4, 4))
        local[:, :3, :3] = matrix_from_xyzw(quat) * np.array(node.scale or [1.0, 1, 1])[None, None, :]
        local[:, :3, 3] = trans
        local[:, 3, 3] = 1
        world[:, i] = parent @ local
        stack.extend((c, world[:, i]) for c in node.children or [])
    return world[..., :3, 3]


# ============================================================================ the validator
def run_validator(paths: list[Path]) -> list[dict]:
    """Reports of the Khronos validator for ``paths`` (fails clearly if it is not installed)."""
    node = shutil.which("node")
    if node is None:
        pytest.fail(f"node (Node.js) is not on PATH: the glTF tests need it; install: {INSTALL}")
    if not (VALIDATOR / "package.json").is_file():
        pytest.fail(f"the Khronos glTF validator is not installed at {VALIDATOR}; install: {INSTALL}")
    run = subprocess.run([node, str(TESTS / "gltf_validate.mjs"), *map(str, paths)],
                         capture_output=True, text=True, timeout=120)
    if run.returncode != 0:
        pytest.fail(f"gltf_validate.mjs failed ({run.returncode}):\n{run.stderr}")
    return json.loads(run.stdout)


def exports(folder: Path) -> dict[str, Path]:
    """Every kind of file the exporter writes, by case name."""
    sk = Skeleton.humanoid()
    keys = humanoid_keys()
    cmu_sk, cmu = cmu_walk()
    single = KeyframeSet(sk, 25, 10)
    single.set(3, Pose.rest(sk))
    ball = Skeleton(("root", "head"), np.array([-1, 0]), [[0, 1, 0], [0, 0.5, 0]],
                    segment_ends=[[0, 0.5, 0], [0, 0, 0]], segment_radii=[0.05, 0.1])  # a sphere
    cases = {
        "humanoid.glb": (sk, keys.interpolate("slerp")),
        "humanoid.gltf": (sk, keys.interpolate("slerp")),
        "keys.glb": (sk, keys),
        "keys.gltf": (sk, keys),
        "keys_spline.glb": (sk, keys, "spline"),
        "one_key.glb": (sk, single),
        "stretch.gltf": (sk, stretch_motion()),
        "cmu_walk.glb": (cmu_sk, cmu),
        # a sampled motion with the method humocap export passes (the CLI's default)
        "cmu_walk_method.gltf": (cmu_sk, cmu, "slerp"),
        "cmu_walk_spline.glb": (cmu_sk, cmu, "spline"),
        "sphere.glb": (ball, Motion(np.zeros((2, 3)), np.tile([1.0, 0, 0, 0], (2, 2, 1)), 10, ball)),
    }
    out = {}
    for name, (skeleton, motion, *method) in cases.items():
        gltf.save(folder / name, skeleton, motion, method=method[0] if method else None)
        out[name] = folder / name
    return out


@pytest.fixture(scope="module")
def exported(tmp_path_factory) -> dict[str, Path]:
    return exports(tmp_path_factory.mktemp("gltf"))


@pytest.fixture(scope="module")
def validation(exported) -> dict[str, dict]:
    reports = run_validator(list(exported.values()))
    return {Path(r["file"]).name: r for r in reports}


@pytest.mark.parametrize("name", ["humanoid.glb", "humanoid.gltf", "keys.glb", "keys.gltf",
                                  "keys_spline.glb", "one_key.glb", "stretch.gltf",
                                  "cmu_walk.glb", "cmu_walk_method.gltf", "cmu_walk_spline.glb",
                                  "sphere.glb"])
def test_khronos_validator_reports_no_errors_and_no_warnings(validation, name):
    report = validation[name]
    summary = (f"{name}: validator {report['validatorVersion']}: {report['numErrors']} errors, "
               f"{report['numWarnings']} warnings, {report['numInfos']} infos, "
               f"{report['numHints']} hints")
    print(summary, *(f"\n  {m}" for m in report["messages"]))
    assert report["numErrors"] == 0 and report["numWarnings"] == 0, \
        summary + "".join(f"\n  {m}" for m in report["messages"])
    assert report["info"]["animationCount"] == 1


def test_the_validator_does_catch_a_broken_file(exported, tmp_path):
    """The harness is live: drop the required min/max of the time input and it complains."""
    doc = json.loads(exported["humanoid.gltf"].read_text())
    time_input = doc["animations"][0]["samplers"][0]["input"]
    del doc["accessors"][time_input]["min"], doc["accessors"][time_input]["max"]
    broken = tmp_path / "broken.gltf"
    broken.write_text(json.dumps(doc))
    report = run_validator([broken])[0]
    assert report["numErrors"] > 0
    assert any(m["code"] == "ACCESSOR_MIN_MAX_REQUIRED" or "min" in m["message"].lower()
               for m in report["messages"])


# ============================================================================ read-back
def frame_times(motion: Motion | KeyframeSet) -> np.ndarray:
    n = motion.n_frames if isinstance(motion, KeyframeSet) else len(motion)
    return np.arange(n) / motion.fps


@pytest.mark.parametrize("name", ["humanoid.glb", "humanoid.gltf", "stretch.gltf", "cmu_walk.glb",
                                  "cmu_walk_method.gltf", "cmu_walk_spline.glb"])
def test_pygltflib_read_back_reproduces_the_motion(exported, name):
    sk, motion = {"cmu_walk.glb": cmu_walk(), "stretch.gltf": (Skeleton.humanoid(), stretch_motion()),
                  "cmu_walk_method.gltf": cmu_walk(), "cmu_walk_spline.glb": cmu_walk(),
                  }.get(name, (Skeleton.humanoid(), humanoid_keys().interpolate("slerp")))
    f = GltfFile(exported[name])
    assert [n.name for n in f.gltf.nodes] == list(sk.joint_names)
    got = node_positions(f, frame_times(motion))
    want = motion.joint_positions()
    err = np.abs(got - want).max()
    print(f"{name}: max joint position error {err:.2e} m over {len(motion)} frames")
    assert err < 1e-5 * sk.height
    # and the rotations themselves, sampled at the frames, equal the motion's (up to sign)
    ch = f.channels()
    for j in range(len(sk)):
        times, q, interpolation = ch[j, "rotation"]
        assert interpolation == "LINEAR"
        np.testing.assert_allclose(times, frame_times(motion), atol=1e-6)
        wxyz = q[:, [3, 0, 1, 2]]
        same = np.minimum(np.abs(wxyz - motion.rotations[:, j]).max(1),
                          np.abs(wxyz + motion.rotations[:, j]).max(1))
        assert same.max() < 1e-6


def test_rotation_signs_are_continuous_so_slerp_takes_the_short_way(exported):
    for name in ("humanoid.glb", "keys.glb", "cmu_walk.glb"):
        for (_, path), (_, values, _) in GltfFile(exported[name]).channels().items():
            if path == "rotation":
                assert np.all(np.sum(values[1:] * values[:-1], axis=1) >= 0), name


@pytest.mark.parametrize("name", ["keys.glb", "keys.gltf"])
def test_sparse_keys_replay_humocap_slerp_at_every_frame(exported, name):
    """glTF's slerp between the written keys is KeyframeSet.interpolate("slerp")."""
    keys = humanoid_keys()
    f = GltfFile(exported[name])
    times = f.accessor(f.gltf.animations[0].samplers[0].input)
    # frames 0 and 63 (hold), the 4 keys, and the midpoint of the 175° root step 20 → 41
    np.testing.assert_allclose(times * keys.fps, [0, 4, 20, 30.5, 41, 59, 63], atol=1e-4)
    t = np.linspace(0, (keys.n_frames - 1) / keys.fps, 4 * keys.n_frames)   # between frames too
    want = keys.interpolate("slerp", frames=t * keys.fps).joint_positions()
    err = np.abs(node_positions(f, t) - want).max()
    assert err < 1e-5 * keys.skeleton.height
    # the root turns more than 170° from key 20 to key 41, but no step between written keys
    # is near the half turn at which float32 rounding could send a player the other way
    assert quat_angle(keys[20].rotations[0], keys[41].rotations[0]) > np.radians(170)
    for (_, path), (_, q, _) in f.channels().items():
        if path == "rotation":
            assert np.all(np.sum(q[1:] * q[:-1], axis=1) > np.cos(np.radians(170) / 2))


def test_other_methods_are_baked_at_every_frame(exported):
    keys = humanoid_keys()
    f = GltfFile(exported["keys_spline.glb"])
    motion = keys.interpolate("spline")
    assert f.gltf.accessors[f.gltf.animations[0].samplers[0].input].count == keys.n_frames
    assert np.abs(node_positions(f, frame_times(keys)) - motion.joint_positions()).max() < 1e-5


def test_one_key_holds_for_the_whole_clip(exported):
    f = GltfFile(exported["one_key.glb"])
    times = f.accessor(f.gltf.animations[0].samplers[0].input)
    np.testing.assert_allclose(times, [0, 3 / 25, 9 / 25], rtol=1e-6)
    sk = Skeleton.humanoid()
    rest = Motion(np.tile(sk.offsets[0], (10, 1)), np.tile([1.0, 0, 0, 0], (10, len(sk), 1)), 25, sk)
    assert np.abs(node_positions(f, np.arange(10) / 25) - rest.joint_positions()).max() < 1e-6


def test_translation_channels_exactly_where_offsets_move(exported):
    sk = Skeleton.humanoid()
    f = GltfFile(exported["stretch.gltf"])
    moving = sorted(j for j, path in f.channels() if path == "translation")
    assert moving == sorted([0] + [sk.index(n) for n in ("l_elbow", "r_elbow", "skullbase")])
    f = GltfFile(exported["humanoid.glb"])
    assert [j for j, path in f.channels() if path == "translation"] == [0]


def test_a_motion_with_a_method_is_written_frame_by_frame(exported, tmp_path):
    """``humocap export CLIP.bvh --to OUT.glb`` passes the default method with a Motion:
    the file is the motion's own, every frame (the same bytes as without a method)."""
    sk, motion = cmu_walk()
    for name in ("a.glb", "a.gltf"):
        gltf.save(tmp_path / name, sk, motion)
        for method in ("slerp", "spline"):
            gltf.save(tmp_path / f"{method}_{name}", sk, motion, method=method)
            assert (tmp_path / f"{method}_{name}").read_bytes() == (tmp_path / name).read_bytes()
    f = GltfFile(exported["cmu_walk_method.gltf"])
    assert f.gltf.accessors[f.gltf.animations[0].samplers[0].input].count == len(motion)


# ============================================================================ conventions
def test_quaternions_are_written_x_y_z_w(tmp_path):
    """90° about +X is (w, x, y, z) = (c, s, 0, 0) in humocap and [s, 0, 0, c] in glTF."""
    sk = Skeleton.humanoid()
    rot = np.tile([1.0, 0, 0, 0], (1, len(sk), 1))
    rot[0, sk.index("l_elbow")] = quat_from_axis_angle([1, 0, 0], np.pi / 2)
    gltf.save(tmp_path / "x.gltf", sk, Motion(sk.offsets[:1], rot, 30, sk))
    doc = json.loads((tmp_path / "x.gltf").read_text())
    c = np.cos(np.pi / 4)
    np.testing.assert_allclose(doc["nodes"][sk.index("l_elbow")]["rotation"], [c, 0, 0, c], atol=1e-15)
    # and the forearm, hanging along -Y at rest, then points backwards (-Z): Rx(90°) y → z
    f = GltfFile(tmp_path / "x.gltf")
    p = node_positions(f, np.zeros(1))[0]
    d = p[sk.index("l_wrist")] - p[sk.index("l_elbow")]
    np.testing.assert_allclose(d, [0, 0, -sk.segment_length("l_elbow")], atol=1e-6)


def test_nodes_follow_the_skeleton_and_axes_are_humocaps(exported):
    sk = Skeleton.humanoid()
    doc = GltfFile(exported["humanoid.glb"]).gltf
    assert doc.scenes[doc.scene].nodes == [0]
    for j, node in enumerate(doc.nodes):
        assert node.name == sk.joint_names[j]
        assert sorted(node.children or []) == sk.children(j)
        if j:
            np.testing.assert_array_equal(node.translation, sk.offsets[j])   # metres, +Y up
    assert doc.animations[0].extras == {"fps": 30.0}
    assert doc.asset.version == "2.0" and doc.asset.generator.startswith("humocap")


def test_a_capsule_mesh_per_drawn_segment(exported):
    sk = Skeleton.humanoid()
    f = GltfFile(exported["humanoid.glb"])
    doc = f.gltf
    materials = [m.name for m in doc.materials]
    drawn = [j for j in range(len(sk)) if sk.segment_radii[j] > 0]
    assert [j for j, n in enumerate(doc.nodes) if n.mesh is not None] == drawn
    for j in drawn:
        prim, = doc.meshes[doc.nodes[j].mesh].primitives
        pos = f.accessor(prim.attributes.POSITION).astype(float)
        nrm = f.accessor(prim.attributes.NORMAL).astype(float)
        tri = f.accessor(prim.indices).reshape(-1, 3)
        acc = doc.accessors[prim.attributes.POSITION]
        np.testing.assert_array_equal(acc.min, pos.min(0).astype(np.float32))
        np.testing.assert_array_equal(acc.max, pos.max(0).astype(np.float32))
        np.testing.assert_allclose(np.linalg.norm(nrm, axis=1), 1, atol=1e-6)
        # the surface is at the radius from the capsule's core; the rounded ends reach
        # start and end (a segment shorter than its diameter is a ball at its middle, as
        # in Skeleton.height: the humanoid's pelvis)
        a, b, r = sk.segment_starts[j], sk.segment_ends[j], sk.segment_radii[j]
        length = np.linalg.norm(b - a)
        axis = (b - a) / length
        along = (pos - a) @ axis
        np.testing.assert_allclose([along.min(), along.max()],
                                   [min(0, length / 2 - r), max(length, length / 2 + r)], atol=1e-6)
        core_a, core_b = a + axis * min(r, length / 2), b - axis * min(r, length / 2)
        span = max(np.sum((core_b - core_a) ** 2), 1e-30)
        u = np.clip((pos - core_a) @ (core_b - core_a) / span, 0, 1)
        closest = core_a + u[:, None] * (core_b - core_a)
        np.testing.assert_allclose(np.linalg.norm(pos - closest, axis=1), r, atol=1e-6)
        np.testing.assert_allclose(nrm, (pos - closest) / r, atol=1e-5)
        # triangles wind counter-clockwise seen from outside (face normal along the normals)
        face = np.cross(pos[tri[:, 1]] - pos[tri[:, 0]], pos[tri[:, 2]] - pos[tri[:, 0]])
        assert np.all(np.einsum("ij,ij->i", face, nrm[tri].sum(1)) > 0)
        side = sk.joint_names[j][:2]
        assert materials[prim.material] == {"l_": "left", "r_": "right"}.get(side, "midline")


def test_glb_layout(exported):
    raw = exported["humanoid.glb"].read_bytes()
    magic, version, length = struct.unpack_from("<4sII", raw)
    assert (magic, version, length) == (b"glTF", 2, len(raw))
    json_len, json_type = struct.unpack_from("<II", raw, 12)
    assert json_type == 0x4E4F534A and json_len % 4 == 0
    doc = json.loads(raw[20:20 + json_len])
    bin_len, bin_type = struct.unpack_from("<II", raw, 20 + json_len)
    assert bin_type == 0x004E4942 and bin_len % 4 == 0
    assert 20 + json_len + 8 + bin_len == len(raw)
    assert "uri" not in doc["buffers"][0] and doc["buffers"][0]["byteLength"] <= bin_len
    assert all(v["byteOffset"] % 4 == 0 for v in doc["bufferViews"])


def test_gltf_is_one_self_contained_file(exported):
    folder = exported["humanoid.gltf"].parent
    doc = json.loads(exported["humanoid.gltf"].read_text())
    uri = doc["buffers"][0]["uri"]
    assert uri.startswith("data:application/octet-stream;base64,")
    assert len(base64.b64decode(uri.partition(",")[2])) == doc["buffers"][0]["byteLength"]
    assert not list(folder.glob("*.bin"))


# ============================================================================ errors, files
def test_errors(tmp_path):
    sk = Skeleton.humanoid()
    keys = humanoid_keys()
    motion = keys.interpolate("slerp")
    walk = tmp_path / "walk.glb"
    with pytest.raises(HumocapError, match=r"\.glb or \.gltf"):
        gltf.save(tmp_path / "walk.fbx", sk, motion)
    with pytest.raises(HumocapError, match="method: expected one of"):
        gltf.save(walk, sk, motion, method="cubic")
    with pytest.raises(HumocapError, match="method: expected one of"):
        gltf.save(walk, sk, keys, method="cubic")
    with pytest.raises(HumocapError, match="has 16 joints, the skeleton has 31"):
        gltf.save(walk, cmu_walk()[0], motion)
    with pytest.raises(HumocapError, match="no keys"):
        gltf.save(walk, sk, KeyframeSet(sk, 30, 10))
    with pytest.raises(HumocapError, match="expected a humocap Motion or KeyframeSet"):
        gltf.save(walk, sk, motion.rotations)
    with pytest.raises(HumocapError, match="expected a humocap Skeleton"):
        gltf.save(walk, None, motion)
    with pytest.raises(HumocapError, match="no frames"):
        gltf.save(walk, sk, Motion(np.zeros((0, 3)), np.zeros((0, 16, 4)), 30, sk))
    assert not list(tmp_path.iterdir())                              # nothing written


def test_files_are_replaced_atomically(tmp_path):
    sk = Skeleton.humanoid()
    motion = humanoid_keys().interpolate("slerp")
    for name in ("a.glb", "a.gltf"):
        target = tmp_path / name
        target.write_bytes(b"old")
        target.chmod(0o600)
        gltf.save(target, sk, motion)
        assert target.read_bytes()[:4] in (b"glTF", b'{\n "') and target.stat().st_mode & 0o777 == 0o600
    with pytest.raises(HumocapError):
        gltf.save(tmp_path / "a.glb", sk, KeyframeSet(sk, 30, 10))
    assert (tmp_path / "a.glb").read_bytes()[:4] == b"glTF"           # untouched by the failure
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.glb", "a.gltf"]   # no temp files


def test_a_motion_sampled_at_chosen_frames_is_written_at_those_times(tmp_path):
    # before: KeyframeSet.interpolate(frames=[10, 20, 30]) said its times were 0, 1/25, 2/25 s
    from humocap import KeyframeSet, Pose, Skeleton
    from humocap.io import bvh, gltf
    sk = Skeleton.humanoid()
    keys = KeyframeSet(sk, 25, 100)
    keys.set(0, Pose.rest(sk))
    keys.set(50, Pose.rest(sk).with_joint(sk, "l_elbow", [-90, 0, 0], degrees=True))
    motion = keys.interpolate("slerp", frames=[10, 20, 30])
    out = tmp_path / "sampled.gltf"
    gltf.save(out, sk, motion)
    doc = json.loads(out.read_text())
    times = doc["accessors"][doc["animations"][0]["samplers"][0]["input"]]
    assert times["min"] == [pytest.approx(0.4)] and times["max"] == [pytest.approx(1.2)]
    with pytest.raises(HumocapError, match="sampled at chosen frames"):
        bvh.save(tmp_path / "x.bvh", sk, motion)
