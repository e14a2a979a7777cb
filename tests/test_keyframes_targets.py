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

from humocap import FileFormatError, KeyframeSet, Skeleton, Target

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


# ----------------------------------------------------------------------------- version 2
def with_targets() -> KeyframeSet:
    ks = KeyframeSet.load(V1)
    ks.set_target(10, "l_wrist", (301.25, 200.0))
    ks.set_target(10, "skull_vertex_pt", (310.0, 0.1 + 0.2), pinned=False)   # 0.30000000000000004
    ks.set_branch(10, "l_elbow", "far")
    ks.set_branch(40, "r_knee", "near")
    return ks


def test_targets_and_branches_round_trip_exactly(tmp_path):
    ks = with_targets()
    path = tmp_path / "k.humocap.json"
    ks.save(path)
    back = KeyframeSet.load(path)
    assert back.targets(10) == {"l_wrist": Target(301.25, 200.0),
                                "skull_vertex_pt": Target(310.0, 0.30000000000000004, pinned=False)}
    assert back.branches(10) == {"l_elbow": "far"} and back.branches(40) == {"r_knee": "near"}
    assert back.targets(0) == {} and back.targets(40) == {}
    assert all(back.same_key(f, ks) for f in ks.frames)
    again = tmp_path / "again.humocap.json"
    back.save(again)
    assert again.read_bytes() == path.read_bytes()


def test_the_file_has_targets_and_branches_on_the_key_line(tmp_path):
    path = tmp_path / "k.humocap.json"
    with_targets().save(path)
    text = path.read_text(encoding="utf-8")
    doc = json.loads(text)
    assert doc["version"] == 2
    k10 = doc["keys"][1]
    assert k10["frame"] == 10
    assert k10["targets"] == {"l_wrist": {"uv": [301.25, 200.0], "pinned": True},
                              "skull_vertex_pt": {"uv": [310.0, 0.30000000000000004], "pinned": False}}
    assert k10["branches"] == {"l_elbow": "far"}
    assert "targets" not in doc["keys"][0] and "branches" not in doc["keys"][0]
    line = next(x for x in text.splitlines() if x.lstrip().startswith('{"frame": 10,'))
    assert '"targets": {"l_wrist"' in line and '"branches": {"l_elbow": "far"}' in line   # one line per key


@pytest.fixture
def doc(tmp_path):
    path = tmp_path / "good.humocap.json"
    with_targets().save(path)
    return json.loads(path.read_text(encoding="utf-8"))


def load_error(tmp_path, doc) -> FileFormatError:
    path = tmp_path / "bad.humocap.json"
    path.write_text(json.dumps(doc), encoding="utf-8")
    with pytest.raises(FileFormatError) as info:
        KeyframeSet.load(path)
    assert str(path) in str(info.value)
    return info.value


def _set(doc, path, value):
    *parents, last = path
    for p in parents:
        doc = doc[p]
    doc[last] = value


T = ("keys", 1, "targets")
B = ("keys", 1, "branches")


@pytest.mark.parametrize("where, value, field, words", [
    (T + ("l_wrst",), {"uv": [1, 2], "pinned": True}, "keys[1].targets.l_wrst",
     "key at frame 10: unknown point 'l_wrst'"),
    (T + ("l_wrist", "uv"), [1, 2, 3], "keys[1].targets.l_wrist.uv", "list of 2 pixel coordinates"),
    (T + ("l_wrist", "uv"), [1, "2"], "keys[1].targets.l_wrist.uv[1]", "a number"),
    (T + ("l_wrist", "uv"), [1, float("nan")], "keys[1].targets.l_wrist.uv[1]", "finite"),
    (T + ("l_wrist", "uv"), [1, float("inf")], "keys[1].targets.l_wrist.uv[1]", "finite"),
    (T + ("l_wrist", "uv"), [1, 10 ** 30], "keys[1].targets.l_wrist.uv[1]", "a number"),
    (T + ("l_wrist", "uv"), [1e10, 2], "keys[1].targets.l_wrist.uv[0]", "pixels within ±1e+09, got 1e+10"),
    (T + ("l_wrist", "uv"), [1, 10 ** 20], "keys[1].targets.l_wrist.uv[1]", "a number"),   # orjson: a float
    (T + ("l_wrist", "pinned"), 1, "keys[1].targets.l_wrist.pinned", "expected true or false"),
    (T + ("l_wrist",), [1, 2], "keys[1].targets.l_wrist", '{"uv": [u, v], "pinned": true/false}'),
    (T + ("l_wrist",), {"uv": [1, 2]}, "keys[1].targets.l_wrist", "got the fields uv"),
    (T + ("l_wrist",), {"uv": [1, 2], "pinned": True, "weight": 2}, "keys[1].targets.l_wrist",
     "got the fields pinned, uv, weight"),
    (T, [["l_wrist", 1, 2]], "keys[1].targets", "expected an object of point name"),
    (B + ("l_elbw",), "near", "keys[1].branches.l_elbw", "'l_elbw' is not a limb; limbs are l_hip"),
    (B + ("l_elbow",), "left", "keys[1].branches.l_elbow", "expected \"near\" or \"far\", got 'left'"),
    (B + ("l_elbow",), None, "keys[1].branches.l_elbow", "expected \"near\" or \"far\", got null"),
    (B, "near", "keys[1].branches", "expected an object of limb"),
])
def test_bad_targets_and_branches_name_the_file_and_the_field(tmp_path, doc, where, value, field, words):
    _set(doc, where, value)
    err = load_error(tmp_path, doc)
    assert err.field == field, str(err)
    assert words in str(err), str(err)


def test_targets_in_a_version_1_file_are_refused(tmp_path, doc):
    doc["version"] = 1
    err = load_error(tmp_path, doc)
    assert err.field == "keys[1].targets" and "new in format version 2" in str(err) and "says version 1" in str(err)
    del doc["keys"][1]["targets"]
    err = load_error(tmp_path, doc)
    assert err.field == "keys[1].branches"


def test_a_newer_version_is_refused_with_a_clear_error(tmp_path, doc):
    doc["version"] = 4                       # this humocap reads up to 3 (a rig: tests/test_keyframe_rig.py)
    err = load_error(tmp_path, doc)
    assert err.field == "version" and "format version 4, written by a newer humocap" in str(err)
    assert "reads versions up to 3" in str(err)


def test_null_targets_mean_none(tmp_path, doc):
    doc["keys"][0]["targets"] = None
    doc["keys"][0]["branches"] = None
    path = tmp_path / "k.humocap.json"
    path.write_text(json.dumps(doc), encoding="utf-8")
    assert KeyframeSet.load(path).targets(0) == {}


def test_saving_checks_the_targets_like_loading(tmp_path):
    ks = with_targets()
    ks._targets[10] = {"l_wrist": Target(1, 2), "no_such_point": Target(1, 2)}   # forced past the API
    with pytest.raises(FileFormatError, match="not saved.*unknown point 'no_such_point'"):
        ks.save(tmp_path / "x.humocap.json")
    assert not (tmp_path / "x.humocap.json").exists()


def test_many_keys_with_targets_stream_and_load(tmp_path):
    # more keys than one parse chunk (2048), every one with a target: the chunks' marks join
    ks = KeyframeSet(Skeleton.humanoid(), 25.0, 5000)
    rest = KeyframeSet.load(V1)[0]
    for f in range(0, 5000, 2):
        ks.set(f, rest)
        ks.set_target(f, "l_wrist", (f / 10, 1.0))
    ks.set_branch(4998, "l_knee", "far")
    path = tmp_path / "many.humocap.json"
    ks.save(path)
    back = KeyframeSet.load(path)
    assert back.targets(4000) == {"l_wrist": Target(400.0, 1.0)} and back.targets(4001) == {}
    assert back.targets(4998) == {"l_wrist": Target(499.8, 1.0)} and back.branches(4998) == {"l_knee": "far"}
    assert sum(1 for f in back.frames if back.targets(f)) == 2500


@pytest.mark.parametrize("reader", ["orjson pieces", "standard scanner", "whole document"])
def test_every_parser_reads_the_same_targets(monkeypatch, reader):
    from humocap.io import keyframes as kio
    ks = with_targets()
    text = kio.dumps(ks)
    if reader == "standard scanner":
        monkeypatch.setattr(kio, "orjson", None)
    back = kio.from_dict(json.loads(text)) if reader == "whole document" else kio.loads(text)
    assert all(back.same_key(f, ks) for f in ks.frames) and back.targets(10) == ks.targets(10)
