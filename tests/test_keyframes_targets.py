"""Key files, format version 2: targets and depth branches per key; version-1 files open unchanged.

``tests/data/keys-v1.humocap.json`` was written by humocap before version 2 existed (three
keys on the humanoid, a camera, entered Euler angles); the numbers below are the ones it
was written with, typed in, not read back through the code under test.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from humocap import KeyframeSet, Skeleton

V1 = Path(__file__).parent / "data" / "keys-v1.humocap.json"

C45 = 0.7071067811865476          # cos 45°


def test_the_version_1_fixture_opens_with_the_poses_it_was_written_with():
    assert json.loads(V1.read_text(encoding="utf-8"))["version"] == 1
    ks = KeyframeSet.load(V1)
    assert ks.frames == [0, 10, 40]
    assert (ks.fps, ks.n_frames) == (25.0, 120)
    assert ks.skeleton == Skeleton.humanoid()
    assert ks.camera["focal"] == 554.2562584220408 and (ks.camera["width"], ks.camera["height"]) == (640, 360)
    assert ks.video == {"path": "demo-walk-v1.mp4", "fingerprint": "fixture"}
    assert ks.editor == {"frame": 10, "joint": "l_elbow"}
    names = ks.skeleton.joint_names
    # frame 0: the rest pose at (0, 0.95, 3)
    np.testing.assert_array_equal(ks[0].root_position, [0.0, 0.95, 3.0])
    np.testing.assert_array_equal(ks[0].rotations, np.tile([1.0, 0, 0, 0], (16, 1)))
    np.testing.assert_array_equal(ks[0].euler, np.zeros((16, 3)))
    # frame 10: root yaw 90°, left knee 30° about X, left elbow -45° about X
    k10 = ks[10]
    np.testing.assert_array_equal(k10.root_position, [0.1, 0.95, 3.0])
    np.testing.assert_allclose(k10.rotations[0], [C45, 0, C45, 0], atol=1e-15)
    np.testing.assert_allclose(k10.rotations[names.index("l_knee")],
                               [0.9659258262890683, 0.25881904510252074, 0, 0], atol=1e-15)
    np.testing.assert_allclose(k10.euler[0], [np.pi / 2, 0, 0], atol=1e-15)
    np.testing.assert_allclose(k10.euler[names.index("l_elbow")], [-np.pi / 4, 0, 0], atol=1e-15)
    # frame 40: root yaw 270° as entered (not 270 - 360), right elbow -90° X, left shoulder 60° Z
    k40 = ks[40]
    np.testing.assert_array_equal(k40.root_position, [0.25, 0.9, 3.5])
    np.testing.assert_allclose(k40.euler[0], [4.71238898038469, 0, 0], atol=1e-14)
    np.testing.assert_allclose(k40.rotations[0], [-C45, 0, C45, 0], atol=1e-15)
    np.testing.assert_allclose(k40.rotations[names.index("r_elbow")], [C45, -C45, 0, 0], atol=1e-15)
    np.testing.assert_allclose(k40.rotations[names.index("l_shoulder")], [0.8660254037844387, 0, 0, 0.5],
                               atol=1e-15)
    # a version-1 file has no targets and no pinned branches
    assert all(ks.targets(f) == {} and ks.branches(f) == {} for f in ks.frames)


def test_a_version_1_file_saved_again_is_version_2_with_the_same_keys(tmp_path):
    ks = KeyframeSet.load(V1)
    out = tmp_path / "again.humocap.json"
    ks.save(out)
    assert json.loads(out.read_text(encoding="utf-8"))["version"] == 2
    back = KeyframeSet.load(out)
    assert back.frames == ks.frames and all(back[f] == ks[f] for f in ks.frames)
