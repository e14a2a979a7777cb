"""Specification of :mod:`humocap.io.table`: motion as CSV.

Files are read back both by :func:`load_csv` (exact round trips) and by the standard
library's ``csv`` module the way a spreadsheet or script would, by column name.
"""

from __future__ import annotations

import csv
import warnings
from pathlib import Path

import numpy as np
import pytest
from test_gltf import cmu_walk, humanoid_keys, stretch_motion

import humocap.motion
from humocap import FileFormatError, HumocapError, Motion, Skeleton
from humocap.io import table
from humocap.rotations import euler_from_quat, quat_from_axis_angle, quat_from_euler


def rows(path: Path) -> list[dict[str, str]]:
    with open(path, newline="", encoding="utf-8") as f:
        return list(csv.DictReader(f))


def assert_same_motion(a: Motion, b: Motion) -> None:
    np.testing.assert_array_equal(a.root_positions, b.root_positions)
    np.testing.assert_array_equal(a.rotations, b.rotations)
    assert a.fps == b.fps and a.skeleton == b.skeleton
    if a.offsets is None:
        assert b.offsets is None
    else:
        np.testing.assert_array_equal(a.offsets, b.offsets)


def small_motion(fps: float = 30.0, n: int = 5) -> Motion:
    sk = Skeleton.humanoid()
    rng = np.random.default_rng(7)
    rot = quat_from_euler(rng.uniform(-1, 1, (n, len(sk), 3)), "XYZ")
    return Motion(sk.offsets[0] + rng.normal(0, 0.1, (n, 3)), rot, fps, sk)


# ============================================================================ round trips
@pytest.mark.parametrize("case", ["humanoid", "stretch", "cmu_walk"])
@pytest.mark.parametrize("degrees", [True, False])
def test_save_then_load_gives_back_the_same_floats(tmp_path, case, degrees):
    sk, motion = {"humanoid": lambda: (Skeleton.humanoid(), humanoid_keys().interpolate("slerp")),
                  "stretch": lambda: (Skeleton.humanoid(), stretch_motion()),
                  "cmu_walk": cmu_walk}[case]()
    path = tmp_path / "m.csv"
    table.save_csv(path, motion, degrees=degrees)
    assert_same_motion(motion, table.load_csv(path, sk))


@pytest.mark.parametrize("fps", [30000 / 1001, 59.94, 7.3, 120.0, 24.0, 60000 / 1001])
def test_the_frame_rate_comes_back_exactly_from_time_s(tmp_path, fps):
    motion = small_motion(fps, n=200)
    table.save_csv(tmp_path / "m.csv", motion)
    assert table.load_csv(tmp_path / "m.csv", motion.skeleton).fps == fps


# ============================================================================ the columns
def test_columns_are_named_joint_dot_quantity(tmp_path):
    motion = small_motion()
    table.save_csv(tmp_path / "m.csv", motion)
    header = (tmp_path / "m.csv").read_text().splitlines()[0].split(",")
    assert header[:5] == ["frame", "time_s", "HumanoidRoot.x_m", "HumanoidRoot.y_m", "HumanoidRoot.z_m"]
    assert header[5:15] == ["HumanoidRoot.qw", "HumanoidRoot.qx", "HumanoidRoot.qy", "HumanoidRoot.qz",
                            "HumanoidRoot.ry_deg", "HumanoidRoot.rx_deg", "HumanoidRoot.rz_deg",  # YXZ
                            "sacroiliac.qw", "sacroiliac.qx", "sacroiliac.qy"]
    assert "l_elbow.rx_deg" in header and len(header) == 5 + 7 * len(motion.skeleton)


def test_euler_columns_follow_each_joints_order(tmp_path):
    """CMU joints are Z-Y-X or Z-X-Y; a proper Euler order repeats an axis as r<axis>2."""
    sk, motion = cmu_walk()
    table.save_csv(tmp_path / "m.csv", Motion(motion.root_positions[:3], motion.rotations[:3],
                                              motion.fps, sk))
    header = (tmp_path / "m.csv").read_text().splitlines()[0].split(",")
    for j, name in enumerate(sk.joint_names):
        cols = [c.split(".")[1] for c in header if c.startswith(name + ".r")]
        assert cols == [f"r{a.lower()}_deg" for a in sk.euler_orders[j]]
    ball = Skeleton(("a", "b"), np.array([-1, 0]), np.zeros((2, 3)), ("ZXZ", "XYZ"))
    m = Motion(np.zeros((2, 3)), quat_from_euler(np.radians([[[10, 20, 30], [1, 2, 3]]] * 2), "ZXZ"), 5, ball)
    table.save_csv(tmp_path / "zxz.csv", m)
    header = (tmp_path / "zxz.csv").read_text().splitlines()[0].split(",")
    assert header[9:12] == ["a.rz_deg", "a.rx_deg", "a.rz2_deg"]
    assert [float(rows(tmp_path / "zxz.csv")[0][c]) for c in header[9:12]] == pytest.approx([10, 20, 30])
    assert_same_motion(m, table.load_csv(tmp_path / "zxz.csv", ball))


def test_a_spreadsheet_reads_plain_numbers_by_column_name(tmp_path):
    motion = small_motion(fps=25.0)
    sk = motion.skeleton
    path = tmp_path / "m.csv"
    table.save_csv(path, motion)
    raw = path.read_bytes()
    assert b"\r" not in raw and raw.endswith(b"\n") and b";" not in raw
    got = rows(path)
    assert len(got) == len(motion)
    for f, row in enumerate(got):
        assert row["frame"] == str(f) and float(row["time_s"]) == f / 25.0
        np.testing.assert_array_equal([float(row[f"HumanoidRoot.{a}_m"]) for a in "xyz"],
                                      motion.root_positions[f])
        j = sk.index("l_elbow")
        np.testing.assert_array_equal([float(row[f"l_elbow.q{c}"]) for c in "wxyz"], motion.rotations[f, j])
        np.testing.assert_allclose([float(row[f"l_elbow.r{a}_deg"]) for a in "xyz"],
                                   euler_from_quat(motion.rotations[f, j], "XYZ", degrees=True),
                                   atol=1e-9)


def test_positions_of_translating_joints_are_local_offsets(tmp_path):
    motion = stretch_motion()
    sk = motion.skeleton
    table.save_csv(tmp_path / "m.csv", motion)
    header = (tmp_path / "m.csv").read_text().splitlines()[0].split(",")
    # the root's world position first, then the moving joints' offsets in skeleton order
    assert [c for c in header if c.endswith("_m")] == [
        f"{j}.{a}_m" for j in ("HumanoidRoot", "skullbase", "l_elbow", "r_elbow") for a in "xyz"]
    row = rows(tmp_path / "m.csv")[5]
    assert float(row["l_elbow.y_m"]) == motion.offsets[5, sk.index("l_elbow"), 1]


def test_angles_are_continuous_over_frames(tmp_path):
    """A joint spinning 720° about z gives angles that keep growing, no ±360° jumps."""
    sk = Skeleton.humanoid()
    n = 73
    rot = np.tile([1.0, 0, 0, 0], (n, len(sk), 1))
    rot[:, sk.index("skullbase")] = quat_from_axis_angle([0, 0, 1], np.radians(np.linspace(0, 720, n)))
    table.save_csv(tmp_path / "spin.csv", Motion(np.zeros((n, 3)), rot, 24, sk))
    rz = np.array([float(r["skullbase.rz_deg"]) for r in rows(tmp_path / "spin.csv")])
    np.testing.assert_allclose(rz, np.linspace(0, 720, n), atol=1e-9)


def test_gimbal_lock_warns_but_the_angles_stay_exact(tmp_path):
    sk = Skeleton.humanoid()
    rot = np.tile([1.0, 0, 0, 0], (2, len(sk), 1))
    rot[:, 3] = quat_from_euler(np.radians([10, 90, 0]), "XYZ")
    with pytest.warns(UserWarning, match="gimbal lock in the Euler angles of l_knee"):
        table.save_csv(tmp_path / "g.csv", Motion(np.zeros((2, 3)), rot, 10, sk))
    assert table.load_csv(tmp_path / "g.csv", sk).rotations[0, 3] == pytest.approx(rot[0, 3])


# ============================================================================ files
def test_the_file_is_replaced_atomically(tmp_path):
    motion = small_motion()
    path = tmp_path / "m.csv"
    path.write_text("old")
    table.save_csv(path, motion)
    assert path.read_text().startswith("frame,time_s,")
    with pytest.raises(HumocapError, match="expected a humocap Motion"):
        table.save_csv(path, motion.rotations)
    assert path.read_text().startswith("frame,time_s,")
    assert [p.name for p in tmp_path.iterdir()] == ["m.csv"]


def test_a_spreadsheets_bom_crlf_and_blank_lines_are_fine(tmp_path):
    motion = small_motion()
    table.save_csv(tmp_path / "m.csv", motion)
    text = (tmp_path / "m.csv").read_text()
    edited = tmp_path / "edited.csv"
    edited.write_bytes(b"\xef\xbb\xbf" + text.replace("\n", "\r\n").encode() + b"\r\n")
    assert_same_motion(motion, table.load_csv(edited, motion.skeleton))


def test_euler_columns_may_be_dropped(tmp_path):
    motion = small_motion()
    table.save_csv(tmp_path / "m.csv", motion)
    text = (tmp_path / "m.csv").read_text().splitlines()
    kept = [i for i, c in enumerate(text[0].split(",")) if "_deg" not in c]
    lines = [",".join(np.array(line.split(","))[kept]) for line in text]
    (tmp_path / "q.csv").write_text("\n".join(lines) + "\n")
    assert_same_motion(motion, table.load_csv(tmp_path / "q.csv", motion.skeleton))


def test_one_frame_needs_fps(tmp_path):
    motion = small_motion(n=1)
    table.save_csv(tmp_path / "one.csv", motion)
    with pytest.raises(FileFormatError, match="pass fps="):
        table.load_csv(tmp_path / "one.csv", motion.skeleton)
    assert table.load_csv(tmp_path / "one.csv", motion.skeleton, fps=30).fps == 30.0


# ============================================================================ errors
def edit(tmp_path: Path, change) -> Path:
    """A saved small motion with its lines (header first) passed through ``change``."""
    table.save_csv(tmp_path / "m.csv", small_motion())
    lines = (tmp_path / "m.csv").read_text().splitlines()
    (tmp_path / "bad.csv").write_text("\n".join(change(lines)) + "\n")
    return tmp_path / "bad.csv"


def replace_cell(lines, line, column, value):
    cells = lines[line - 1].split(",")
    cells[lines[0].split(",").index(column)] = value
    return lines[:line - 1] + [",".join(cells)] + lines[line:]


@pytest.mark.parametrize("change, match, line", [
    (lambda ls: [], "empty", 1),
    (lambda ls: ls[:1], "no rows", 2),
    (lambda ls: [ls[0].replace(",", ";")] + [x.replace(",", ";") for x in ls[1:]], "';'", 1),
    (lambda ls: [ls[0].replace("l_knee.qx", "l_knie.qx")] + ls[1:],
     "unknown column 'l_knie.qx'.*no joint", 1),
    (lambda ls: [ls[0].replace("l_knee.qx", "l_knee.qq")] + ls[1:], "unknown column 'l_knee.qq'", 1),
    (lambda ls: [ls[0].replace("l_knee.qx", "l_knee.qw")] + ls[1:], "'l_knee.qw' appears twice", 1),
    (lambda ls: [",".join(ls[0].split(",")[:-7])] + [",".join(x.split(",")[:-7]) for x in ls[1:]],
     "missing column 'r_wrist.qw'", 1),
    (lambda ls: ls[:3] + [ls[3] + ",1"] + ls[4:], "expected 117 values", 4),
    (lambda ls: replace_cell(ls, 3, "l_hip.qy", "zero"), "expected a number, got 'zero'", 3),
    (lambda ls: replace_cell(ls, 4, "l_hip.qy", "nan"), "NaN", 4),
    # issue 13: 1e308 was reported as "a quaternion has zero norm"
    (lambda ls: replace_cell(ls, 4, "l_hip.qy", "1e308"),
     r"column 'l_hip.qy': 1e308 is out of range \(expected at most 1e\+09", 4),
    (lambda ls: replace_cell(ls, 3, "HumanoidRoot.x_m", "-2e9"), "column 'HumanoidRoot.x_m': -2e9 is out of range", 3),
    (lambda ls: replace_cell(ls, 3, "l_hip.qy", "1" * 5000), "column 'l_hip.qy': 1111.* is out of range", 3),
    (lambda ls: replace_cell(ls, 4, "frame", "7"), "column 'frame': expected 2, got 7", 4),
    (lambda ls: replace_cell(ls, 4, "time_s", "0.5"), "column 'time_s'", 4),
    (lambda ls: replace_cell(ls, 5, "l_hip.rx_deg", "12.5"), "l_hip: the Euler angles and the quaternion", 5),
    (lambda ls: [",".join(c for c in ls[0].split(",") if c != "l_hip.ry_deg")]
     + [",".join(v for v, c in zip(x.split(","), ls[0].split(",")) if c != "l_hip.ry_deg") for x in ls[1:]],
     "missing column 'l_hip.ry_deg'", 1),
    (lambda ls: replace_cell(replace_cell(replace_cell(replace_cell(
        ls, 2, "vl5.qw", "0"), 2, "vl5.qx", "0"), 2, "vl5.qy", "0"), 2, "vl5.qz", "0"),
     "quaternion is zero", 2),
])
def test_bad_files_name_the_line_and_the_problem(tmp_path, change, match, line):
    path = edit(tmp_path, change)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        with pytest.raises(FileFormatError, match=match) as err:
            table.load_csv(path, Skeleton.humanoid())
    assert err.value.line == line and err.value.path == str(path)


def test_bad_arguments():
    with pytest.raises(HumocapError, match="expected a humocap Skeleton"):
        table.load_csv("m.csv", None)
    with pytest.raises(HumocapError, match="fps: expected a positive"):
        table.load_csv("m.csv", Skeleton.humanoid(), fps=0)
    with pytest.raises(FileNotFoundError):
        table.load_csv("/nonexistent/m.csv", Skeleton.humanoid())


def test_text_that_is_not_utf8_names_the_file_and_line(tmp_path):
    """Issue 13: a Latin-1 cell gave a raw UnicodeDecodeError."""
    path = tmp_path / "m.csv"
    table.save_csv(path, small_motion())
    lines = path.read_bytes().split(b"\n")
    lines[3] = lines[3] + b"\xe9"                          # 'é' in Latin-1
    path.write_bytes(b"\n".join(lines))
    with pytest.raises(FileFormatError, match=r"not UTF-8 text: byte 0xe9") as err:
        table.load_csv(path, small_motion().skeleton)
    assert err.value.path == str(path) and err.value.line == 4


def test_a_cell_over_the_csv_field_limit_is_a_file_format_error(tmp_path):
    path = tmp_path / "m.csv"
    table.save_csv(path, small_motion())
    path.write_bytes(path.read_bytes().replace(b"\n1,", b"\n" + b"1" * 200_000 + b",", 1))
    with pytest.raises(FileFormatError, match="not a CSV row: field larger than field limit") as err:
        table.load_csv(path, small_motion().skeleton)
    assert err.value.line == 3


def test_a_folder_is_a_file_format_error(tmp_path):
    with pytest.raises(FileFormatError, match="is a folder, expected a .csv file"):
        table.load_csv(tmp_path, Skeleton.humanoid())


def test_rows_beyond_the_frame_limit_are_refused_while_reading(tmp_path, monkeypatch):
    """frames × joints × 32 bytes ≤ bvh.MAX_MOTION_BYTES: the limit is named, with the line."""
    motion = small_motion(n=5)
    path = tmp_path / "m.csv"
    table.save_csv(path, motion)
    monkeypatch.setattr(humocap.motion, "MAX_MOTION_BYTES", 32 * len(motion.skeleton) * 3)    # 3 frames
    with pytest.raises(FileFormatError, match=r"more than the limit of 3 rows .*MAX_MOTION_BYTES") as err:
        table.load_csv(path, motion.skeleton)
    assert err.value.line == 5                               # the 4th row of values
