"""Specification of :mod:`humocap.io.bvh`: reading and writing BVH motion capture.

Real files come from ``../shared/data/bvh/`` (see its MANIFEST.md); they are required,
never skipped.  Joint world positions are checked against ``bvh_reference``, a separate
reader with its own tokenizer and 4×4-matrix forward kinematics.  Synthetic files are
written to ``tmp_path``.
"""

from __future__ import annotations

import functools
import tempfile
import time
import warnings
from dataclasses import dataclass, field, replace
from pathlib import Path

import bvh_reference  # tests/ is on sys.path (pytest's rootdir-relative import)
import numpy as np
import pytest
from conftest import time_limit
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import humocap.motion
from humocap import FileFormatError, HumocapError, Motion, Skeleton, forward_kinematics
from humocap.io import bvh
from humocap.rotations import quat_angle, quat_from_euler

DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "bvh"

# Every file of DATA with its up axis (MANIFEST.md), the unit the loader should guess
# from its rest height and the frame rate it should settle on.
REAL = {
    "cmu_131_01_walk.bvh": ("y", "CMU units", 120.0),
    "cmu_131_03_hop.bvh": ("y", "CMU units", 120.0),
    "cmu_01_01_original_cgspeed.bvh": ("y", "CMU units", 120.0),
    "ad_cartwheel_clean.bvh": ("z", "inches", 120000 / 1001),     # Frame Time 0.008342
    "ad_fair1_dab_30fps.bvh": ("z", "inches", 30.0),
    "ad_cmu1_jumping_jacks_30fps.bvh": ("y", "CMU units", 30.0),  # Frame Time .03333
}
LARGEST = "cmu_01_01_original_cgspeed.bvh"  # 2751 frames


def data_file(name: str) -> Path:
    if not DATA.is_dir():
        pytest.fail(f"the shared BVH test data is missing: expected the directory {DATA} "
                    "(../shared/data/bvh next to the repository, see MANIFEST.md)")
    path = DATA / name
    if not path.is_file():
        pytest.fail(f"the shared BVH test file {path} is missing (see ../shared/data/MANIFEST.md)")
    return path


@functools.cache
def read_real(name: str) -> bvh.BvhFile:
    return bvh.read(data_file(name), up_axis=REAL[name][0])


# ----------------------------------------------------------------------------- helpers
def humocap_world(points: np.ndarray, scale: float, up_axis: str) -> np.ndarray:
    """File-unit points (..., 3) in humocap's world: metres, and Z-up (x, y, z) → (x, z, -y)."""
    p = np.asarray(points) * scale
    return p[..., [0, 2, 1]] * [1, 1, -1] if up_axis == "z" else p


def rest_size(ref: bvh_reference.ReferenceBVH, scale: float) -> float:
    """The skeleton's size: the largest extent of its rest pose, metres."""
    return float(np.ptp(ref.rest_points(), axis=0).max()) * scale


def assert_matches_reference(path: Path, **kwargs) -> bvh.BvhFile:
    """Load ``path``; its joint positions must equal the reference reader's, every frame."""
    loaded = bvh.read(path, **kwargs)
    info = loaded.info
    ref = bvh_reference.read(path)
    expected = humocap_world(ref.world_positions(), info.scale, info.up_axis)
    np.testing.assert_allclose(loaded.motion.joint_positions(), expected, rtol=0,
                               atol=1e-6 * rest_size(ref, info.scale))
    assert loaded.skeleton.joint_names == tuple(ref.names)
    assert list(loaded.skeleton.parents) == ref.parents
    np.testing.assert_allclose(loaded.skeleton.offsets,
                               humocap_world(ref.offsets, info.scale, info.up_axis), atol=1e-12)
    return loaded


def written_tolerance(skeleton: Skeleton, precision: int) -> float:
    """Bound on joint-position differences caused by rounding values to ``precision`` decimals.

    Each value is off by at most h = 0.5e-precision: a translation by sqrt(3) h per
    translating joint (at most the whole chain), and each of the 3 angles of every
    ancestor by h degrees, which moves the joint by h * pi / 180 * lever arm (at most
    the chain's length).
    """
    depth = np.zeros(len(skeleton), int)
    reach = np.zeros(len(skeleton))          # length of the chain from the root
    for j in range(1, len(skeleton)):
        depth[j] = depth[skeleton.parents[j]] + 1
        reach[j] = reach[skeleton.parents[j]] + np.linalg.norm(skeleton.offsets[j])
    lever = reach.max() + 1.0                # + 1 m for joints that translate
    h = 0.5 * 10.0 ** -precision
    return float(h * (depth.max() + 1) * (np.sqrt(3) + 3 * np.pi / 180 * lever))


def saved_and_reloaded(tmp_path, skeleton, motion):
    """Save with the defaults; the file must load back to the same skeleton and joint
    positions (to the written precision).  Returns the reference reader's view of it."""
    copy = tmp_path / "copy.bvh"
    bvh.save(copy, skeleton, motion)
    again, motion2 = bvh.load(copy)
    assert again == skeleton
    np.testing.assert_allclose(motion2.joint_positions(), motion.joint_positions(), rtol=0,
                               atol=written_tolerance(skeleton, 6))
    return bvh_reference.read(copy)


def skeleton_rest(skeleton: Skeleton):
    """Rest-pose joint positions and transforms."""
    return forward_kinematics(skeleton, skeleton.offsets[0], np.tile([1.0, 0, 0, 0], (len(skeleton), 1)))


# A synthetic file: a joint tree, written by `text`, values generated per channel.
@dataclass
class J:
    name: str
    offset: tuple[float, float, float]
    channels: tuple[str, ...]
    children: list[J] = field(default_factory=list)
    end_site: tuple[float, float, float] | None = None

    def walk(self):
        yield self
        for c in self.children:
            yield from c.walk()


def rot(order: str) -> tuple[str, ...]:
    return tuple(f"{a}rotation" for a in order)


POS = ("Xposition", "Yposition", "Zposition")


def figure() -> J:
    """A 1.8 m tall figure in metres, Y-up, facing +Z; a different rotation order per joint."""
    return J("Hips", (0.0, 0.95, 0.0), POS + rot("ZXY"), [
        J("Spine", (0.0, 0.1, 0.0), rot("ZYX"), [
            J("Neck", (0.0, 0.45, 0.0), rot("YZX"), [
                J("Head", (0.0, 0.1, 0.02), rot("XYZ"), end_site=(0.0, 0.2, 0.0))]),
            J("LeftArm", (0.2, 0.4, 0.0), rot("YXZ"), end_site=(0.55, 0.0, 0.0))]),
        J("LeftUpLeg", (0.1, -0.05, 0.0), rot("XZY"), [
            J("LeftLeg", (0.0, -0.45, 0.0), rot("ZXY"), end_site=(0.0, -0.45, 0.08))]),
        J("RightUpLeg", (-0.1, -0.05, 0.0), rot("ZYX"), end_site=(0.0, -0.9, 0.0)),
    ])


def motion_values(root: J, n_frames: int = 40, seed: int = 7) -> np.ndarray:
    """Smooth random values, one column per channel: angles within ±170°, positions
    moving around the joint's offset."""
    rng = np.random.default_rng(seed)
    t = np.linspace(0, 1, n_frames)[:, None]
    cols = []
    for j in root.walk():
        for c in j.channels:
            a, b = rng.uniform(-1, 1, 2)
            wave = a * np.sin(2 * np.pi * (t + b))[:, 0]
            cols.append(170 * wave if c.endswith("rotation")
                        else j.offset["XYZ".index(c[0])] + 0.2 * wave)
    return np.stack(cols, axis=1)


def text(root: J, values: np.ndarray, frame_time: str = "0.0333333", *, nl: str = "\n",
         indent: str = "\t", trail: str = "", blank: bool = False) -> str:
    """The BVH text of a tree and its values (F, C), with the given layout quirks."""
    lines = ["HIERARCHY"]

    def block(j: J, depth: int, kind: str):
        pad = indent * depth
        lines.extend([f"{pad}{kind} {j.name}", pad + "{", f"{pad}{indent}OFFSET " + fmt(j.offset),
                      f"{pad}{indent}CHANNELS {len(j.channels)} {' '.join(j.channels)}".rstrip()])
        for c in j.children:
            block(c, depth + 1, "JOINT")
        if j.end_site is not None:
            lines.extend([f"{pad}{indent}End Site", f"{pad}{indent}{{",
                          f"{pad}{indent * 2}OFFSET " + fmt(j.end_site), f"{pad}{indent}}}"])
        lines.append(pad + "}")

    block(root, 0, "ROOT")
    lines += ["MOTION", f"Frames: {len(values)}", f"Frame Time: {frame_time}"]
    lines += [fmt(row) for row in values]
    if blank:
        lines = [x for line in lines for x in (line, "")]
    return nl.join(line + trail for line in lines) + nl


def fmt(values) -> str:
    return " ".join(repr(float(v)) for v in values)


def write(tmp_path: Path, name: str, content: str) -> Path:
    path = tmp_path / name
    path.write_bytes(content.encode())
    return path


def map_tree(root: J, f_offset, f_channel=None) -> J:
    """A copy of the tree with offsets (and channel names) mapped."""
    return replace(root, offset=f_offset(root.offset),
                   end_site=None if root.end_site is None else f_offset(root.end_site),
                   channels=tuple(map(f_channel, root.channels)) if f_channel else root.channels,
                   children=[map_tree(c, f_offset, f_channel) for c in root.children])


# ============================================================================ real files
def test_the_shared_data_directory_holds_exactly_the_known_files():
    """Every BVH file there is tested below; a new one needs its row in REAL."""
    if not DATA.is_dir():
        pytest.fail(f"the shared BVH test data is missing: expected the directory {DATA}")
    assert sorted(p.name for p in DATA.glob("*.bvh")) == sorted(REAL)


@pytest.mark.parametrize("name", sorted(REAL))
def test_real_file_gives_the_reference_joint_positions_every_frame(name):
    loaded = assert_matches_reference(data_file(name), up_axis=REAL[name][0])
    ref = bvh_reference.read(data_file(name))
    assert len(loaded.motion) == len(ref.values)
    assert loaded.motion.skeleton is loaded.skeleton


@pytest.mark.parametrize("name", sorted(REAL))
def test_real_file_unit_and_frame_rate_are_guessed(name):
    _, motion, info = read_real(name)
    up, unit, fps = REAL[name]
    assert (info.unit, info.up_axis) == (unit, up)
    assert info.scale == {"CMU units": 0.0254 / 0.45, "inches": 0.0254}[unit]
    assert motion.fps == info.fps == fps
    # a person of plausible size: rest pose joint extent 1–2 m
    rest, _ = skeleton_rest(read_real(name).skeleton)
    assert 1.0 < np.ptp(rest[:, 1]) < 2.0


def test_frame_rate_keeps_the_raw_value_when_no_nice_rate_is_near(tmp_path):
    path = write(tmp_path, "odd.bvh", text(figure(), motion_values(figure(), 3), ".0091"))
    _, motion, info = bvh.read(path)
    assert info.frame_time == 0.0091 and motion.fps == 1 / 0.0091


@pytest.mark.parametrize("name", sorted(REAL))
def test_real_file_round_trips_through_save(name, tmp_path):
    skeleton, motion, _ = read_real(name)
    path = tmp_path / "copy.bvh"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)        # gimbal lock, tested below
        bvh.save(path, skeleton, motion)
    again, motion2, info = bvh.read(path)
    assert info.unit == "metres" and info.up_axis == "y"
    assert again == skeleton                                 # exact: OFFSETs are written exactly
    assert motion2.fps == motion.fps
    np.testing.assert_allclose(motion2.joint_positions(), motion.joint_positions(), rtol=0,
                               atol=written_tolerance(skeleton, 6))
    assert np.degrees(quat_angle(motion2.rotations, motion.rotations)).max() < 1e-5
    # the written angle curves are continuous: no ±360° jumps between frames
    values = bvh_reference.read(path).values
    rotation_cols = [k for k, c in enumerate(c for ch in bvh_reference.read(path).channels for c in ch)
                     if c.endswith("rotation")]
    assert np.abs(np.diff(values[:, rotation_cols], axis=0)).max() <= 180.0 + 1e-6


def test_saved_file_is_blender_style_text(tmp_path):
    skeleton, motion, _ = read_real("ad_fair1_dab_30fps.bvh")
    path = tmp_path / "dab.bvh"
    bvh.save(path, skeleton, motion)
    raw = path.read_bytes()
    assert b"\r" not in raw and raw.endswith(b"\n")
    lines = raw.decode().split("\n")
    assert lines[:3] == ["HIERARCHY", f"ROOT {skeleton.joint_names[0]}", "{"]
    assert lines[4] == "\tCHANNELS 6 Xposition Yposition Zposition " + " ".join(
        f"{a}rotation" for a in skeleton.euler_orders[0])
    motion_at = lines.index("MOTION")
    assert lines[motion_at + 1] == f"Frames: {len(motion)}"
    assert lines[motion_at + 2] == "Frame Time: 0.03333333333333333"
    assert sum(line.strip() == "End Site" for line in lines) == 7     # one per leaf joint
    assert [p.name for p in tmp_path.iterdir()] == ["dab.bvh"]         # no temporary file left


def test_loading_the_largest_file_takes_well_under_a_second():
    path = data_file(LARGEST)
    best = min(_timed(bvh.load, path) for _ in range(3))
    assert best < 1.0, f"loading {LARGEST} took {best:.2f} s"


def _timed(f, *args) -> float:
    start = time.perf_counter()
    f(*args)
    return time.perf_counter() - start


# ============================================================================ synthetic files
def test_each_joint_keeps_its_own_rotation_order_through_a_round_trip(tmp_path):
    root = figure()
    path = write(tmp_path, "mixed.bvh", text(root, motion_values(root)))
    skeleton, motion, _ = assert_matches_reference(path)
    orders = tuple("".join(c[0] for c in j.channels if c.endswith("rotation")) for j in root.walk())
    assert skeleton.euler_orders == orders
    # channel order ZXY means R = Rz Rx Ry with the angles as listed
    q = quat_from_euler(motion_values(root)[:, 3:6], "ZXY", degrees=True)
    assert quat_angle(motion.rotations[:, 0], q).max() < 1e-12

    saved = saved_and_reloaded(tmp_path, skeleton, motion)
    assert saved.channels == [list(j.channels) for j in root.walk()]


def test_channel_orders_can_be_chosen_when_saving(tmp_path):
    root = figure()
    skeleton, motion = bvh.load(write(tmp_path, "a.bvh", text(root, motion_values(root))))
    bvh.save(tmp_path / "b.bvh", skeleton, motion, channel_orders={"Head": "ZXY"}, precision=9)
    again, motion2 = bvh.load(tmp_path / "b.bvh")
    assert again.euler_orders[3] == "ZXY"
    assert again.euler_orders[:3] == skeleton.euler_orders[:3]
    np.testing.assert_allclose(motion2.joint_positions(), motion.joint_positions(), rtol=0,
                               atol=written_tolerance(skeleton, 9))
    bvh.save(tmp_path / "c.bvh", skeleton, motion, channel_orders="XYZ")
    assert set(bvh.load(tmp_path / "c.bvh")[0].euler_orders) == {"XYZ"}


def test_crlf_tabs_trailing_spaces_and_blank_lines_read_like_a_clean_file(tmp_path):
    root = figure()
    values = motion_values(root)
    clean_sk, clean = bvh.load(write(tmp_path, "clean.bvh", text(root, values)))
    messy = write(tmp_path, "messy.bvh", text(root, values, nl="\r\n", indent="\t \t",
                                              trail=" \t ", blank=True))
    skeleton, motion, _ = assert_matches_reference(messy)
    assert skeleton == clean_sk
    np.testing.assert_array_equal(motion.joint_positions(), clean.joint_positions())


def test_frame_time_without_leading_zero_gives_a_nice_frame_rate(tmp_path):
    root = figure()
    path = write(tmp_path, "120.bvh", text(root, motion_values(root, 5), ".0083333"))
    _, motion, info = bvh.read(path)
    assert info.frame_time == 0.0083333
    assert motion.fps == 120.0


def test_files_without_end_sites_load(tmp_path):
    def strip(j: J) -> J:
        return replace(j, end_site=None, children=[strip(c) for c in j.children])
    root = strip(figure())
    path = write(tmp_path, "no_ends.bvh", text(root, motion_values(root)))
    assert "End Site" not in path.read_text()
    skeleton, _, _ = assert_matches_reference(path)
    leaves = [i for i in range(len(skeleton)) if not skeleton.children(i)]
    assert np.all(skeleton.segment_ends[leaves] == 0)
    # an End Site, where present, is the segment end of its joint, not a joint
    with_ends, _ = bvh.load(write(tmp_path, "ends.bvh", text(figure(), motion_values(figure()))))
    assert len(with_ends) == len(skeleton)
    np.testing.assert_array_equal(with_ends.segment_ends[with_ends.index("Head")], [0, 0.2, 0])


def test_position_channels_on_a_non_root_joint_in_any_order_are_per_frame_offsets(tmp_path):
    root = figure()
    spine = root.children[0]
    spine.channels = ("Zrotation", "Yposition", "Xrotation", "Zposition", "Xposition", "Yrotation")
    values = motion_values(root)
    path = write(tmp_path, "stretchy.bvh", text(root, values))
    skeleton, motion, _ = assert_matches_reference(path)
    assert skeleton.euler_orders[1] == "ZXY"
    assert motion.offsets is not None
    # the channels replace the OFFSET (as in Blender); columns 6.. belong to Spine
    np.testing.assert_array_equal(motion.offsets[:, 1], values[:, [10, 7, 9]])
    np.testing.assert_array_equal(skeleton.offsets[1], spine.offset)
    np.testing.assert_array_equal(motion.offsets[:, 2:], np.broadcast_to(skeleton.offsets[2:],
                                                                         motion.offsets[:, 2:].shape))
    saved = saved_and_reloaded(tmp_path, skeleton, motion)
    assert saved.channels[1] == list(POS) + ["Zrotation", "Xrotation", "Yrotation"]


def test_root_position_channels_are_its_world_position_and_its_offset_the_rest_position(tmp_path):
    """As Blender's importer does: the root OFFSET is not added to the position channels."""
    root = figure()
    root.offset = (5.0, 1.0, -3.0)
    values = motion_values(root)
    skeleton, motion = bvh.load(write(tmp_path, "root.bvh", text(root, values)))
    np.testing.assert_array_equal(motion.root_positions, values[:, :3])
    np.testing.assert_array_equal(motion.joint_positions()[:, 0], values[:, :3])
    np.testing.assert_array_equal(skeleton.offsets[0], root.offset)
    # a root without position channels stays at its OFFSET
    root.channels = rot("ZXY")
    _, fixed = bvh.load(write(tmp_path, "fixed.bvh", text(root, motion_values(root))))
    np.testing.assert_array_equal(fixed.joint_positions()[:, 0], np.broadcast_to(root.offset, (40, 3)))


def test_joints_with_no_channels_are_fixed(tmp_path):
    root = figure()
    root.children[0].channels = ()                           # "CHANNELS 0"
    root.children[0].children[0].channels = rot("Z")         # one rotation channel
    path = write(tmp_path, "fixed.bvh", text(root, motion_values(root)))
    assert "CHANNELS 0\n" in path.read_text()
    skeleton, motion, info = assert_matches_reference(path)
    assert info.channels[1] == ()
    assert np.all(motion.rotations[:, 1] == [1, 0, 0, 0])
    assert skeleton.euler_orders[1:3] == ("XYZ", "ZXY")
    no_line = path.read_text().replace("\t\tCHANNELS 0\n", "")  # a missing CHANNELS line too
    assert_matches_reference(write(tmp_path, "no_line.bvh", no_line))


def test_a_z_up_file_gives_the_same_y_up_positions_as_its_y_up_twin(tmp_path):
    root = figure()
    root.children[0].channels = ("Xposition",) + rot("ZXY")  # a translating joint, too
    values = motion_values(root)
    y_path = write(tmp_path, "y_up.bvh", text(root, values))
    # the twin: (x, y, z)_yup = (x, z, -y)_zup, so Y-up y is Z-up z and Y-up z is Z-up -y;
    # likewise for the channels: Y → Z, Z → Y with the sign flipped
    axis = {"X": ("X", 1.0), "Y": ("Z", 1.0), "Z": ("Y", -1.0)}
    twin = map_tree(root, lambda o: (o[0], -o[2], o[1]), lambda c: axis[c[0]][0] + c[1:])
    signs = np.array([axis[c[0]][1] for j in root.walk() for c in j.channels])
    z_path = write(tmp_path, "z_up.bvh", text(twin, values * signs))
    y_sk, y_motion = bvh.load(y_path)
    z_sk, z_motion, info = assert_matches_reference(z_path, up_axis="z")
    assert info.up_axis == "z"
    np.testing.assert_allclose(z_motion.joint_positions(), y_motion.joint_positions(), atol=1e-12)
    assert z_sk.euler_orders == y_sk.euler_orders
    np.testing.assert_allclose(z_sk.offsets, y_sk.offsets, atol=1e-15)
    np.testing.assert_allclose(z_sk.segment_ends, y_sk.segment_ends, atol=1e-15)
    assert quat_angle(z_motion.rotations, y_motion.rotations).max() < 1e-12


@pytest.mark.parametrize("unit, metres", [("centimetres", 0.01), ("millimetres", 0.001),
                                          ("inches", 0.0254), ("CMU units", 0.0254 / 0.45)])
def test_unit_is_guessed_from_the_rest_height(tmp_path, unit, metres):
    root = figure()
    values = motion_values(root)
    per_unit = np.array([1 / metres if c.endswith("position") else 1.0
                         for j in root.walk() for c in j.channels])
    scaled = map_tree(root, lambda o: tuple(x / metres for x in o))
    _, in_metres, m_info = bvh.read(write(tmp_path, "m.bvh", text(root, values)))
    _, motion, info = bvh.read(write(tmp_path, "u.bvh", text(scaled, values * per_unit)))
    assert (m_info.unit, m_info.scale) == ("metres", 1.0)
    assert (info.unit, info.scale) == (unit, metres)
    np.testing.assert_allclose(info.rest_height * metres, m_info.rest_height, rtol=1e-12)
    np.testing.assert_allclose(motion.joint_positions(), in_metres.joint_positions(), atol=1e-9)


def test_an_explicit_scale_overrides_the_guess_and_an_odd_height_warns(tmp_path):
    root = figure()
    path = write(tmp_path, "m.bvh", text(root, motion_values(root)))
    skeleton, _, info = bvh.read(path, scale=2.0)
    assert (info.unit, info.scale) == ("given", 2.0)
    np.testing.assert_allclose(skeleton.offsets[1], [0, 0.2, 0])
    tiny = map_tree(root, lambda o: tuple(x / 10 for x in o))
    with pytest.warns(UserWarning, match="cannot tell the unit .* reading it as metres"):
        _, _, info = bvh.read(write(tmp_path, "tiny.bvh", text(tiny, motion_values(root))))
    assert (info.unit, info.scale) == ("metres", 1.0)


def test_saving_any_skeleton_round_trips_positions_even_if_not_depth_first(tmp_path):
    rng = np.random.default_rng(7)
    humanoid = Skeleton.humanoid(1.75)
    # parents [-1, 0, 0, 1, 2]: breadth-first, so written depth-first as 0, 1, 3, 2, 4
    bushy = Skeleton(("r", "a", "b", "a1", "b1"), np.array([-1, 0, 0, 1, 2]),
                     rng.normal(size=(5, 3)), ("XYZ", "ZXY", "YZX", "XZY", "ZYX"))
    for skeleton in (humanoid, bushy):
        n = len(skeleton)
        motion = Motion(rng.normal(size=(30, 3)),
                        quat_from_euler(rng.uniform(-180, 180, (30, n, 3)), "XYZ", degrees=True),
                        50.0, skeleton)
        path = tmp_path / "any.bvh"
        bvh.save(path, skeleton, motion)
        again, motion2 = bvh.load(path)
        order = [again.index(name) for name in skeleton.joint_names]
        assert [skeleton.euler_orders[i] for i in range(n)] == [again.euler_orders[k] for k in order]
        np.testing.assert_allclose(motion2.joint_positions()[:, order], motion.joint_positions(),
                                   rtol=0, atol=written_tolerance(skeleton, 6))
    assert again.joint_names == ("r", "a", "a1", "b", "b1")


def test_gimbal_lock_warns_but_the_rotations_are_written_exactly(tmp_path):
    skeleton = Skeleton(("root", "arm"), np.array([-1, 0]), [[0, 1, 0], [0, 0.5, 0]],
                        ("XYZ", "ZXY"))
    angles = np.zeros((3, 2, 3))
    angles[:, 1] = [[30, 90, 40], [10, -90, 5], [0, 45, 0]]    # ZXY locks at X = ±90°
    motion = Motion(np.zeros((3, 3)), quat_from_euler(angles, "ZXY", degrees=True), 30, skeleton)
    with pytest.warns(UserWarning, match="gimbal lock in the Euler angles of arm"):
        bvh.save(tmp_path / "lock.bvh", skeleton, motion, precision=9)
    _, motion2 = bvh.load(tmp_path / "lock.bvh")
    assert np.degrees(quat_angle(motion2.rotations, motion.rotations)).max() < 1e-7


def test_save_rejects_what_bvh_cannot_hold(tmp_path):
    skeleton = Skeleton(("root", "arm"), np.array([-1, 0]), [[0, 1, 0], [0, 0.5, 0]], ("XYZ", "ZXZ"))
    motion = Motion(np.zeros((2, 3)), np.tile([1.0, 0, 0, 0], (2, 2, 1)), 30, skeleton)
    with pytest.raises(HumocapError, match="arm has order 'ZXZ'; BVH needs a permutation"):
        bvh.save(tmp_path / "x.bvh", skeleton, motion)
    bvh.save(tmp_path / "x.bvh", skeleton, motion, channel_orders={"arm": "ZXY"})
    with pytest.raises(HumocapError, match="unknown joint 'leg'"):
        bvh.save(tmp_path / "x.bvh", skeleton, motion, channel_orders={"leg": "ZXY"})
    with pytest.raises(HumocapError, match="expected 2 orders"):
        bvh.save(tmp_path / "x.bvh", skeleton, motion, channel_orders=["XYZ"])
    spaced = Skeleton(("root", "left arm"), np.array([-1, 0]), [[0, 1, 0], [0, 0.5, 0]])
    with pytest.raises(HumocapError, match="'left arm' cannot be written"):
        bvh.save(tmp_path / "x.bvh", spaced, Motion(np.zeros((2, 3)), motion.rotations, 30, spaced))
    with pytest.raises(HumocapError, match="motion: has 2 joints, the skeleton has 16"):
        bvh.save(tmp_path / "x.bvh", Skeleton.humanoid(), motion)
    with pytest.raises(HumocapError, match="precision"):
        bvh.save(tmp_path / "x.bvh", skeleton, motion, channel_orders="XYZ", precision=-1)


def test_bad_arguments_to_load_are_humocap_errors(tmp_path):
    path = write(tmp_path, "a.bvh", text(figure(), motion_values(figure(), 2)))
    with pytest.raises(HumocapError, match="up_axis: expected 'y' or 'z'"):
        bvh.load(path, up_axis="x")
    with pytest.raises(HumocapError, match="scale: expected a positive number"):
        bvh.load(path, scale=0)
    with pytest.raises(FileNotFoundError, match="no such BVH file"):
        bvh.load(tmp_path / "missing.bvh")
    with pytest.raises(FileFormatError, match="is a folder, expected a .bvh file"):
        bvh.load(tmp_path)


def test_more_joints_than_max_joints_are_refused_quickly(tmp_path):
    """Found by tests/test_fuzz.py: 200,000 nested joints took 30 s to read."""
    n = bvh.MAX_JOINTS + 1
    body = "".join(f"JOINT n{k}\n{{\nOFFSET 0 1 0\n" for k in range(n - 1)) + "}\n" * (n - 1)
    lines = SMALL[:5] + body.splitlines() + SMALL[5:]
    path = write(tmp_path, "many.bvh", "\n".join(lines) + "\n")
    with time_limit(5.0), pytest.raises(FileFormatError, match="more than the limit of 4096 joints") as caught:
        bvh.load(path)
    assert caught.value.line == 5 + 3 * bvh.MAX_JOINTS - 2       # the JOINT line of joint 4097


def test_the_frame_limit_follows_from_the_memory_budget(tmp_path, monkeypatch):
    """frames × joints × 32 bytes ≤ MAX_MOTION_BYTES, checked at 'Frames:' before the values."""
    assert bvh.frame_limit(16) * 16 * 32 == bvh.MAX_MOTION_BYTES == 512 * 2**20
    assert bvh.frame_limit(3) == bvh.MAX_MOTION_BYTES // 96
    monkeypatch.setattr(humocap.motion, "MAX_MOTION_BYTES", 3 * 32 * 2)          # 2 frames of 3 joints
    path = write(tmp_path, "small.bvh", "\n".join(SMALL) + "\n")
    with pytest.raises(FileFormatError, match="'Frames: 3' is more than the limit of 2 frames") as caught:
        bvh.load(path)
    assert caught.value.line == at(SMALL, "Frames:")


# ============================================================================ bad files
SMALL = """\
HIERARCHY
ROOT Hips
{
\tOFFSET 0 0.9 0
\tCHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
\tJOINT Spine
\t{
\t\tOFFSET 0 0.1 0
\t\tCHANNELS 3 Zrotation Xrotation Yrotation
\t\tEnd Site
\t\t{
\t\t\tOFFSET 0 0.7 0
\t\t}
\t}
\tJOINT LeftLeg
\t{
\t\tOFFSET 0.1 0 0
\t\tCHANNELS 3 Zrotation Xrotation Yrotation
\t\tEnd Site
\t\t{
\t\t\tOFFSET 0 -0.9 0
\t\t}
\t}
}
MOTION
Frames: 3
Frame Time: 0.0333333
0 0.9 0 0 0 0 0 0 0 0 0 0
0.1 0.9 0 10 0 0 5 0 0 -5 0 0
0.2 0.9 0 20 0 0 10 0 0 -10 0 0
""".splitlines()


def at(lines: list[str], start: str) -> int:
    """1-based number of the first line that starts with ``start`` (ignoring indents)."""
    return next(i + 1 for i, line in enumerate(lines) if line.strip().startswith(start))


def edit(lines: list[str], start: str, new: str | None) -> list[str]:
    """Replace (or delete, with None) the first line starting with ``start``."""
    k = at(lines, start) - 1
    return lines[:k] + ([] if new is None else [new]) + lines[k + 1:]


LAST = len(SMALL)
ROOT_CLOSE = at(SMALL, "MOTION") - 1      # the root's '}'
END_SITE = at(SMALL, "End Site")          # Spine's End Site, 4 lines with its braces
# name: (the broken file's lines, the line the error must name, what the message says)
BAD_FILES = {
    "more motion lines than Frames": (SMALL + [SMALL[-1]], at(SMALL, "Frames:"),
                                      r"'Frames: 3' disagrees .* expected 3 lines of values, found 4"),
    "fewer motion lines than Frames": (SMALL[:-1], at(SMALL, "Frames:"),
                                       r"expected 3 lines of values, found 2 \(lines 28–29\)"),
    "a motion line with a value missing": (SMALL[:-1] + ["0.2 0.9 0 20 0 0 10 0 0 -10 0"], LAST,
                                           r"expected 12 values on this line .* got 11"),
    "a motion line with a value too many": (SMALL[:-2] + [SMALL[-2] + " 1", SMALL[-1]], LAST - 1,
                                            r"expected 12 values .* got 13"),
    "a non-number in the motion": (SMALL[:-1] + [SMALL[-1].replace("20", "2O")], LAST,
                                   r"expected a number, got '2O'"),
    "NaN in the motion": (SMALL[:-1] + [SMALL[-1].replace("20", "NaN")], LAST,
                          r"got 'NaN': NaN and infinity are not allowed"),
    "infinity in the motion": (SMALL[:-1] + [SMALL[-1].replace("20", "-inf")], LAST,
                               r"got '-inf': NaN and infinity are not allowed"),
    "a value overflowing to infinity": (SMALL[:-1] + [SMALL[-1].replace("20", "1e999")], LAST,
                                        r"got '1e999', which overflows to infinity"),
    "a malformed number": (SMALL[:-1] + [SMALL[-1].replace("20", "2.0.1")], LAST,
                           r"expected a number, got '2.0.1'"),
    "the first bad motion line is the one named": (SMALL[:-2] + [SMALL[-2].replace("10", "1.0.0"),
                                                             SMALL[-1][:-2]], LAST - 1,
                                                   r"expected a number, got '1.0.0'"),
    "a non-number in an OFFSET": (edit(SMALL, "OFFSET 0 0.1 0", "\t\tOFFSET 0 x 0"),
                                  at(SMALL, "OFFSET 0 0.1 0"),
                                  r"expected 3 numbers after OFFSET of Spine, got 'x'"),
    "NaN in an OFFSET": (edit(SMALL, "OFFSET 0 0.1 0", "\t\tOFFSET 0 nan 0"),
                         at(SMALL, "OFFSET 0 0.1 0"), r"NaN and infinity are not allowed"),
    "an OFFSET with two numbers": (edit(SMALL, "OFFSET 0 0.1 0", "\t\tOFFSET 0 0.1"),
                                   at(SMALL, "OFFSET 0 0.1 0") + 1,
                                   r"expected 3 numbers after OFFSET of Spine, got 'CHANNELS'"),
    "missing MOTION": (SMALL[:at(SMALL, "MOTION") - 1], at(SMALL, "MOTION") - 1,
                       r"expected MOTION after the joint hierarchy, but the file ends"),
    "MOTION line deleted": (edit(SMALL, "MOTION", None), at(SMALL, "MOTION"),
                            r"expected MOTION after the joint hierarchy, got 'Frames:'"),
    "an unknown channel": (edit(SMALL, "CHANNELS 3", "\t\tCHANNELS 3 Zrotation Xrot Yrotation"),
                           at(SMALL, "CHANNELS 3"),
                           r"unknown channel name 'Xrot' in Spine; expected one of Xposition"),
    "a channel listed twice": (edit(SMALL, "CHANNELS 3", "\t\tCHANNELS 3 Zrotation Xrotation Zrotation"),
                               at(SMALL, "CHANNELS 3"), r"channel Zrotation listed twice in Spine"),
    "fewer channel names than CHANNELS says": (edit(SMALL, "CHANNELS 3", "\t\tCHANNELS 4 Zrotation "
                                                    "Xrotation Yrotation"), at(SMALL, "CHANNELS 3"),
                                               r"CHANNELS 4 of Spine lists 3 channel names .*expected 4"),
    "more than 6 channels": (edit(SMALL, "CHANNELS 3", "\t\tCHANNELS 7 Zrotation"),
                             at(SMALL, "CHANNELS 3"), r"number of channels from 0 to 6 .* got '7'"),
    "a missing closing brace": (SMALL[:ROOT_CLOSE - 1] + SMALL[ROOT_CLOSE:], ROOT_CLOSE,
                                r"unbalanced braces: MOTION inside Hips .*expected '}' first"),
    "a closing brace too many": (SMALL[:at(SMALL, "MOTION") - 1] + ["}"]
                                 + SMALL[at(SMALL, "MOTION") - 1:], at(SMALL, "MOTION"),
                                 r"unbalanced braces: a '}' too many"),
    "a file cut inside the hierarchy": (SMALL[:9], 9, r"unbalanced braces: the file ends inside Spine"),
    "an empty file": ([], 1, r"the file is empty; expected HIERARCHY"),
    "only blank lines": (["", " \t", ""], 1, r"the file is empty; expected HIERARCHY"),
    "no HIERARCHY": (SMALL[1:], 1, r"expected HIERARCHY at the start of a BVH file, got 'ROOT'"),
    "an unknown keyword": (edit(SMALL, "JOINT LeftLeg", "\tJIONT LeftLeg"), at(SMALL, "JOINT LeftLeg"),
                           r"expected JOINT, End Site or '}' in Hips \(opened on line 2\), got 'JIONT'"),
    "a duplicate joint name": (edit(SMALL, "JOINT LeftLeg", "\tJOINT Spine"), at(SMALL, "JOINT LeftLeg"),
                               r"duplicate joint name 'Spine' \(first on line 6\)"),
    "a joint without a name": (edit(SMALL, "JOINT LeftLeg", "\tJOINT"), at(SMALL, "JOINT LeftLeg"),
                               r"expected a joint name after JOINT"),
    "two End Sites": (SMALL[:END_SITE + 3] + SMALL[END_SITE - 1:END_SITE + 3] + SMALL[END_SITE + 3:],
                      END_SITE + 4, r"a second End Site in Spine \(the first on line 10\)"),
    "missing Frames:": (edit(SMALL, "Frames:", None), at(SMALL, "Frames:"),
                        r"expected 'Frames: \.\.\.', got 'Frame Time: 0.0333333'"),
    "Frames: not a whole number": (edit(SMALL, "Frames:", "Frames: 3.0"), at(SMALL, "Frames:"),
                                   r"expected a whole number of frames after 'Frames:', got '3.0'"),
    "missing Frame Time:": (edit(SMALL, "Frame Time:", None), at(SMALL, "Frame Time:"),
                            r"expected 'Frame Time: \.\.\.', got '0 0.9 0"),
    "a zero Frame Time": (edit(SMALL, "Frame Time:", "Frame Time: 0"), at(SMALL, "Frame Time:"),
                          r"expected a positive frame time"),
    "a second ROOT": (SMALL[:at(SMALL, "MOTION") - 1] + SMALL[1:5] + ["}"]
                      + SMALL[at(SMALL, "MOTION") - 1:], at(SMALL, "MOTION"),
                      r"got a second ROOT \(files with several skeletons are not supported\)"),
    "a binary file": (["HIERARCHY\x00\x01"], 1, r"NUL bytes"),
    # issue 13: int() of 5000 digits raised a raw ValueError (Exceeds the limit (4300 digits))
    "a 5000-digit frame count": (edit(SMALL, "Frames:", "Frames: " + "9" * 5000), at(SMALL, "Frames:"),
                                 r"'Frames: 99999999999999999999…' is more than the limit of 5592405 "
                                 r"frames for 3 joints \(frames × joints × 32 bytes ≤ MAX_MOTION_BYTES"),
    "a frame count over the memory budget": (edit(SMALL, "Frames:", "Frames: 5592406"), at(SMALL, "Frames:"),
                                             r"more than the limit of 5592405 frames for 3 joints"),
    "a 5000-digit channel count": (edit(SMALL, "CHANNELS 3", "\t\tCHANNELS " + "9" * 5000 + " Zrotation"),
                                   at(SMALL, "CHANNELS 3"),
                                   r"number of channels from 0 to 6 after CHANNELS, got '99999999999999999999'…"),
    "a value out of range": (SMALL[:-1] + [SMALL[-1].replace("20", "1e308")], LAST,
                             r"got '1e308', which is out of range \(expected at most 1e\+09"),
}


@pytest.mark.parametrize("case", sorted(BAD_FILES))
def test_a_bad_file_raises_file_format_error_naming_the_line_and_what_was_expected(case, tmp_path):
    lines, line, message = BAD_FILES[case]
    path = write(tmp_path, "bad.bvh", "\n".join(lines) + ("\n" if lines else ""))
    with pytest.raises(FileFormatError, match=message) as caught:
        bvh.load(path)
    assert caught.value.path == str(path)
    assert caught.value.line == line, f"{caught.value} (expected line {line})"
    assert str(caught.value).startswith(f"{path}, line {line}: ")


def test_the_small_file_of_the_error_cases_is_itself_valid(tmp_path):
    assert_matches_reference(write(tmp_path, "small.bvh", "\n".join(SMALL) + "\n"))


# ============================================================================ fuzzing
GARBAGE = ["", "{", "}", "nan", "inf", "-1e999", "1e308", "JOINT", "End", "Site", "ROOT",
           "OFFSET", "CHANNELS", "MOTION", "Frames:", "Frame", "Time:", "7", "-1", "0", "abc",
           "1.2.3", "Xrotation", "Xposition", "\x00", "\u00e9", "1_0", "\uff11"]


@functools.cache
def fuzz_bases() -> tuple[list[str], ...]:
    """Real files, the long ones cut to their hierarchy and 20 frames (fast to load)."""
    bases = []
    for name in ("ad_cmu1_jumping_jacks_30fps.bvh", "ad_fair1_dab_30fps.bvh", "ad_cartwheel_clean.bvh"):
        lines = data_file(name).read_text().splitlines()
        frames = at(lines, "Frames:")
        lines[frames - 1] = "Frames: 20"
        bases.append(lines[:frames + 1 + 20])
    return tuple(bases)


mutation = st.one_of(
    st.tuples(st.just("delete"), st.integers(0, 10_000)),
    st.tuples(st.just("duplicate"), st.integers(0, 10_000)),
    st.tuples(st.just("swap"), st.integers(0, 10_000), st.integers(0, 10_000)),
    st.tuples(st.just("token"), st.integers(0, 10_000), st.integers(0, 100), st.sampled_from(GARBAGE)),
    st.tuples(st.just("truncate"), st.integers(0, 10_000), st.integers(0, 1_000)),
)


def mutate(lines: list[str], op: tuple) -> list[str]:
    lines = list(lines)
    k = op[1] % len(lines)
    if op[0] == "delete":
        del lines[k]
    elif op[0] == "duplicate":
        lines.insert(k, lines[k])
    elif op[0] == "swap":
        m = op[2] % len(lines)
        lines[k], lines[m] = lines[m], lines[k]
    elif op[0] == "token":
        words = lines[k].split() or [""]
        words[op[2] % len(words)] = op[3]
        lines[k] = " ".join(words)
    else:                                   # truncate inside line k
        lines = lines[:k] + [lines[k][:op[2] % (len(lines[k]) + 1)]]
    return lines or [""]


@settings(max_examples=250, deadline=2000, database=None,
          suppress_health_check=[HealthCheck.too_slow])
@given(base=st.integers(0, 2), ops=st.lists(mutation, min_size=1, max_size=4))
def test_mutated_real_files_load_or_raise_file_format_error_only(base, ops):
    lines = fuzz_bases()[base]
    for op in ops:
        lines = mutate(lines, op)
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "fuzzed.bvh"
        path.write_text("\n".join(lines), encoding="utf-8")
        with time_limit(5.0), warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)      # odd unit guesses
            try:
                skeleton, motion = bvh.load(path, up_axis="z" if base else "y")
            except FileFormatError as exc:
                assert exc.line is None or 1 <= exc.line <= max(len(lines), 1)
                return
    assert len(motion.skeleton) == len(skeleton) and np.all(np.isfinite(motion.rotations))
