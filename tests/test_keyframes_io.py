"""Key-frame files: exact round trips, clear errors naming the field, the atomic writer
(kill -9 during saves: tests/test_kill.py)."""

from __future__ import annotations

import json
import os
import stat
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from humocap import FileFormatError, KeyframeSet, Pose, Skeleton
from humocap.io import _keyread as kread
from humocap.io import keyframes as kio


def make_session(n_keys=78, n_frames=1400, seed=7, height=1.75) -> KeyframeSet:
    """The reference workload: 78 keys over 1400 frames, entered as Euler angles."""
    rng = np.random.default_rng(seed)
    sk = Skeleton.humanoid(height).resized(lengths={"l_thigh": 0.44})
    ks = KeyframeSet(sk, fps=29.97, n_frames=n_frames,
                     video={"path": "clip.mp4", "fingerprint": "ab12"},
                     camera={"focal_px": 1000.0, "size": [1280, 720]}, notes="ünïcode ✓",
                     editor={"frame": 12, "joint": "l_elbow"})
    frames = np.unique(np.r_[0, rng.choice(np.arange(1, n_frames - 1), n_keys - 2, replace=False), n_frames - 1])
    for f in frames:
        e = rng.uniform(-170, 170, (len(sk), 3))
        ks.set(int(f), Pose.from_euler(sk, rng.normal(size=3), e, degrees=True))
    ks.set(5, Pose(rng.normal(size=3), Pose.rest(sk).rotations)) if 5 not in ks else None  # a key without Euler
    return ks


def test_78_keys_round_trip_exactly(tmp_path):
    ks = make_session()
    path = tmp_path / "session.humocap.json"
    ks.save(path)
    back = KeyframeSet.load(path)
    assert back.frames == ks.frames and len(back) >= 78
    for f in ks.frames:
        assert back[f] == ks[f], f          # bit-exact root, quaternions and entered Euler angles
    assert back.skeleton == ks.skeleton
    assert (back.fps, back.n_frames, back.video, back.camera, back.notes, back.editor) == \
        (ks.fps, ks.n_frames, ks.video, ks.camera, ks.notes, ks.editor)
    # saving again gives the same bytes
    again = tmp_path / "again.humocap.json"
    back.save(again)
    assert again.read_bytes() == path.read_bytes()


def test_file_is_readable_json_with_the_documented_header(tmp_path):
    path = tmp_path / "k.humocap.json"
    make_session(n_keys=3, n_frames=10).save(path)
    doc = json.loads(path.read_text(encoding="utf-8"))
    assert doc["format"] == "humocap-keyframes" and doc["version"] == 2
    key = doc["keys"][0]
    assert set(key["rotations"]) == set(Skeleton.humanoid().joint_names)
    assert len(key["rotations"]["l_elbow"]) == 4 and len(key["euler"]["l_elbow"]) == 3
    assert doc["skeleton"]["joints"][0]["parent"] is None


# ----------------------------------------------------------------------------- bad files
@pytest.fixture
def good_doc(tmp_path):
    path = tmp_path / "k.humocap.json"
    make_session(n_keys=4, n_frames=50).save(path)
    return json.loads(path.read_text(encoding="utf-8"))


def write(tmp_path, doc_or_text) -> Path:
    path = tmp_path / "bad.humocap.json"
    text = doc_or_text if isinstance(doc_or_text, str) else json.dumps(doc_or_text)
    path.write_text(text, encoding="utf-8")
    return path


def load_error(path) -> FileFormatError:
    with pytest.raises(FileFormatError) as info:
        KeyframeSet.load(path)
    assert str(path) in str(info.value)
    return info.value


def test_a_file_cut_short(tmp_path):
    full = tmp_path / "k.humocap.json"
    make_session(n_keys=10, n_frames=100).save(full)
    text = full.read_text(encoding="utf-8")
    for cut in (len(text) // 3, len(text) - 5):
        err = load_error(write(tmp_path, text[:cut]))
        assert "not valid JSON" in str(err) and "cut short" in str(err) and err.line is not None


def test_an_empty_file(tmp_path):
    assert "empty" in str(load_error(write(tmp_path, "")))


def mutate(doc, path, value):
    *parents, last = path
    for p in parents:
        doc = doc[p]
    if value is KeyError:
        del doc[last]
    else:
        doc[last] = value


@pytest.mark.parametrize("where, value, field, words", [
    (("keys", 1, "rotations", "l_elbow"), [1, 0, 0], "keys[1].rotations.l_elbow", "list of 4"),
    (("keys", 1, "rotations", "l_elbow"), "up", "keys[1].rotations.l_elbow", "a string"),
    (("keys", 2, "rotations", "l_elbow", 2), float("nan"), "keys[2].rotations.l_elbow[2]", "finite"),
    (("keys", 0, "root_position", 0), float("inf"), "keys[0].root_position[0]", "finite"),
    (("keys", 0, "rotations", "l_elbow"), [2, 0, 0, 0], "keys[0].rotations.l_elbow", "unit quaternion"),
    (("keys", 0, "frame"), 1.5, "keys[0].frame", "whole frame"),
    (("keys", 0, "frame"), 50, "keys[0].frame", "outside the video"),
    (("keys", 0, "root_position"), KeyError, "keys[0].root_position", "missing"),
    (("fps",), KeyError, "fps", "missing"),
    (("fps",), "fast", "fps", "number"),
    (("n_frames",), -3, "n_frames", "positive"),
    (("skeleton", "joints", 3, "parent"), "tail", "skeleton.joints[3].parent", "not a joint"),
    (("skeleton", "joints", 2, "offset"), [0, 0], "skeleton.joints[2].offset", "list of 3"),
    (("skeleton", "joints", 2, "euler_order"), "xyz", "skeleton.joints[2].euler_order", "intrinsic orders"),
    (("format",), "something-else", "format", "not a humocap key-frame file"),
])
def test_wrong_values_name_the_field(tmp_path, good_doc, where, value, field, words):
    mutate(good_doc, where, value)
    err = load_error(write(tmp_path, good_doc))
    assert err.field == field, str(err)
    assert words in str(err)


def test_an_unknown_joint_is_named(tmp_path, good_doc):
    good_doc["keys"][1]["rotations"]["l_tail"] = [1, 0, 0, 0]
    err = load_error(write(tmp_path, good_doc))
    assert err.field == "keys[1].rotations.l_tail" and "unknown joint 'l_tail'" in str(err)


def test_a_missing_joint_is_named(tmp_path, good_doc):
    del good_doc["keys"][-1]["euler"]["r_knee"]
    err = load_error(write(tmp_path, good_doc))
    assert err.field == f"keys[{len(good_doc['keys']) - 1}].euler.r_knee" and "missing joint" in str(err)


def test_duplicate_keys_are_refused(tmp_path, good_doc):
    good_doc["keys"][1]["frame"] = good_doc["keys"][0]["frame"]
    assert "second key" in str(load_error(write(tmp_path, good_doc)))


def test_a_newer_version_is_refused_clearly(tmp_path, good_doc):
    good_doc["version"] = 4                  # version 3 (a rig) is read since format 3
    err = load_error(write(tmp_path, good_doc))
    assert err.field == "version" and "newer humocap" in str(err) and "Upgrade" in str(err)


def test_missing_file():
    with pytest.raises(FileNotFoundError, match="nowhere.humocap.json"):
        KeyframeSet.load("nowhere.humocap.json")


# ----------------------------------------------------------------------------- atomic writes
# Kills during saves: tests/test_kill.py (200 SIGKILLs of forked writers, plain saves too).


def test_a_failed_save_keeps_the_previous_file(tmp_path, monkeypatch):
    path = tmp_path / "k.humocap.json"
    make_session(n_keys=3, n_frames=10).save(path)
    before = path.read_bytes()

    def boom(*args):
        raise OSError("disk full")

    monkeypatch.setattr(kio.os, "fsync", boom)
    with pytest.raises(OSError, match="disk full"):
        make_session(n_keys=5, n_frames=10).save(path)
    assert path.read_bytes() == before
    assert [p.name for p in tmp_path.iterdir()] == ["k.humocap.json"]   # temp file cleaned up


# ----------------------------------------------------------------------------- save checks what load checks
@pytest.mark.parametrize("attr, value, field, words", [
    ("fps", -25.0, "fps", "positive frame rate"),
    ("notes", 5, "notes", "expected a string"),
    ("editor", {"frame": 10 ** 30}, "editor.frame", "at most 18 digits"),
])
def test_save_refuses_a_file_that_load_would_refuse(tmp_path, attr, value, field, words):
    sk = Skeleton.humanoid()
    keys = KeyframeSet(sk, 25, 200)
    keys.set(150, Pose.rest(sk))
    path = tmp_path / "d1.humocap.json"
    keys.save(path)
    before = path.read_bytes()
    setattr(keys, attr, value)                        # a state the file format cannot hold
    with pytest.raises(FileFormatError, match=words) as info:
        keys.save(path)
    assert info.value.field == field and str(path) in str(info.value) and "not saved" in str(info.value)
    assert path.read_bytes() == before and len(KeyframeSet.load(path)) == 1


@pytest.mark.parametrize("attr, value, field, words", [
    ("fps", float("nan"), "fps", "finite"),
    ("editor", {"frame": float("inf")}, "editor.frame", "finite"),
    ("camera", {"size": [1280, Path("x")]}, "camera.size[1]", "JSON value"),
])
def test_save_names_a_field_load_would_refuse(tmp_path, attr, value, field, words):
    keys = make_session(n_keys=3, n_frames=10)
    setattr(keys, attr, value)
    with pytest.raises(FileFormatError, match=words) as info:
        kio.dumps(keys, tmp_path / "k.humocap.json")
    assert info.value.field == field


# ----------------------------------------------------------------------------- hostile numbers
def test_huge_numbers_are_format_errors_naming_the_field(tmp_path, good_doc):
    text = json.dumps(good_doc)
    cases = [
        (text.replace('"fps": 29.97', '"fps": 1' + "0" * 400), "fps"),
        (text.replace('"n_frames": 50', '"n_frames": ' + "9" * 5000), "n_frames"),
        (text.replace('"version": 2', '"version": ' + "1" * 5000), "version"),
        (text.replace('"frame": 12', '"frame": ' + "7" * 5000), "editor.frame"),
    ]
    root0 = json.dumps(good_doc["keys"][0]["root_position"][0])
    cases.append((text.replace(root0, "-" + "3" * 5000, 1), "keys[0].root_position[0]"))
    for bad, field in cases:
        assert bad != text
        err = load_error(write(tmp_path, bad))
        assert err.field == field, str(err)
        assert "digit" in str(err) or "number" in str(err)


def test_n_frames_beyond_the_memory_budget_is_refused(tmp_path, good_doc):
    good_doc["n_frames"] = 10 ** 9
    err = load_error(write(tmp_path, good_doc))
    limit = kio.MAX_MOTION_BYTES // (16 * 4 * 8)                  # the budget of (F, 16, 4) float64
    assert limit == 2 ** 20                                        # 512 MiB
    assert err.field == "n_frames" and f"at most {limit} frames" in str(err) and "477 GiB" in str(err)
    assert "MAX_MOTION_BYTES" in str(err)
    good_doc["n_frames"] = limit                          # the limit itself is fine
    assert KeyframeSet.load(write(tmp_path, good_doc)).n_frames == limit


def test_euler_angles_that_disagree_with_the_quaternion_name_file_key_and_field(tmp_path, good_doc):
    key = good_doc["keys"][2]
    key["euler"]["l_knee"][0] += 0.5
    err = load_error(write(tmp_path, good_doc))
    assert err.field == "keys[2].euler.l_knee"
    assert f"frame {key['frame']}" in str(err) and "another rotation" in str(err)


@pytest.mark.parametrize("chunk", [64, 4096])
def test_wrong_leaves_anywhere_among_many_keys_are_named(tmp_path, monkeypatch, chunk):
    monkeypatch.setattr(kread, "CHUNK", chunk)          # keys are parsed a chunk at a time
    path = tmp_path / "k.humocap.json"
    make_session(n_keys=300, n_frames=2000).save(path)
    doc = json.loads(path.read_text(encoding="utf-8"))
    for where, value, field in [
        (("keys", 250, "rotations", "r_wrist", 1), True, "keys[250].rotations.r_wrist[1]"),
        (("keys", 251, "euler", "vl5", 2), None, "keys[251].euler.vl5[2]"),
        (("keys", 252, "root_position", 1), "1.0", "keys[252].root_position[1]"),
        (("keys", 253, "rotations", "l_hip"), [1, 0, 0, 0, 0], "keys[253].rotations.l_hip"),
        (("keys", 254, "frame"), True, "keys[254].frame"),
        (("keys", 255), [], "keys[255]"),
        (("keys", 256, "frame"), 3, "keys[256].frame"),          # a second key at frame 3? see below
    ]:
        bad = json.loads(json.dumps(doc))
        if field == "keys[256].frame":
            bad["keys"][256]["frame"] = bad["keys"][10]["frame"]
        else:
            mutate(bad, where, value)
        err = load_error(write(tmp_path, bad))
        assert err.field == field, str(err)


def test_any_member_order_and_layout_loads_the_same(tmp_path, monkeypatch):
    monkeypatch.setattr(kread, "CHUNK", 16)
    path = tmp_path / "k.humocap.json"
    keys = make_session(n_keys=100, n_frames=500)
    keys.save(path)
    doc = json.loads(path.read_text(encoding="utf-8"))
    reordered = {"keys": doc["keys"], **{k: v for k, v in doc.items() if k != "keys"}}
    for text in (json.dumps(reordered), json.dumps(doc, indent=3), json.dumps(doc, separators=(",", ":"))):
        back = KeyframeSet.load(write(tmp_path, text))
        assert back.frames == keys.frames and all(back[f] == keys[f] for f in keys.frames)
    doc["keys"] = []
    assert len(KeyframeSet.load(write(tmp_path, doc))) == 0
    err = load_error(write(tmp_path, path.read_text(encoding="utf-8") + "{}"))
    assert "not valid JSON: Extra data" in str(err)


def test_ten_thousand_keys_load_without_hanging(tmp_path):
    """A hang guard (the timing is benchmarks/bench_kill.py's): the per-key checks are bulk."""
    sk = Skeleton.humanoid()
    rng = np.random.default_rng(7)
    keys = KeyframeSet(sk, 30, 10_000)
    for f in range(10_000):
        keys.set(f, Pose(rng.normal(size=3), Pose.rest(sk).rotations))
    path = tmp_path / "many.humocap.json"
    keys.save(path)
    t = time.perf_counter()
    back = KeyframeSet.load(path)
    assert time.perf_counter() - t < 20
    assert back.frames == keys.frames and back[9_999] == keys[9_999]


# ----------------------------------------------------------------------------- the atomic writer
def dead_pid() -> int:
    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    proc.wait()
    return proc.pid


def test_temp_files_of_a_killed_writer_are_removed_on_the_next_open(tmp_path):
    path = tmp_path / "k.humocap.json"
    make_session(n_keys=3, n_frames=10).save(path)
    dead = tmp_path / f".k.humocap.json.humocap-tmp-{dead_pid()}-0a1b2c3d.tmp"
    live = tmp_path / f".k.humocap.json.humocap-tmp-{os.getpid()}-0a1b2c3d.tmp"   # a write in flight
    legacy = tmp_path / ".k.humocap.json.ab_cd123.tmp"                          # humocap 0.1's names
    other = tmp_path / ".other.json.humocap-tmp-1-00.tmp"                       # another file's
    for p in (dead, live, legacy, other):
        p.write_text("{")
    old = time.time() - 2 * 3600
    os.utime(legacy, (old, old))
    KeyframeSet.load(path)
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted([path.name, live.name, other.name])


def test_a_read_only_key_file_is_not_replaced(tmp_path):
    path = tmp_path / "k.humocap.json"
    make_session(n_keys=3, n_frames=10).save(path)
    before = path.read_bytes()
    path.chmod(0o444)
    with pytest.raises(PermissionError, match="read-only") as info:
        make_session(n_keys=5, n_frames=10).save(path)
    assert info.value.filename == str(path)
    assert path.read_bytes() == before and stat.S_IMODE(path.stat().st_mode) == 0o444
    assert [p.name for p in tmp_path.iterdir()] == ["k.humocap.json"]


def test_a_symlink_is_written_through_to_its_target(tmp_path):
    target = tmp_path / "real" / "k.humocap.json"
    target.parent.mkdir()
    make_session(n_keys=3, n_frames=10).save(target)
    target.chmod(0o600)
    link = tmp_path / "link.humocap.json"
    link.symlink_to(target)
    new = make_session(n_keys=5, n_frames=10, seed=3)
    new.save(link)
    assert link.is_symlink() and os.readlink(link) == str(target)
    assert KeyframeSet.load(target).frames == new.frames and stat.S_IMODE(target.stat().st_mode) == 0o600
    assert sorted(p.name for p in tmp_path.iterdir()) == ["link.humocap.json", "real"]
    assert [p.name for p in target.parent.iterdir()] == ["k.humocap.json"]


@pytest.mark.parametrize("fail", ["fsync", "replace"])
def test_write_errors_name_the_destination_not_the_temp_file(tmp_path, monkeypatch, fail):
    import errno

    from humocap.io import files
    path = tmp_path / "k.humocap.json"
    make_session(n_keys=3, n_frames=10).save(path)

    def disk_full(fd):
        raise OSError(errno.ENOSPC, "No space left on device")

    def cross_device(src, dst):
        raise OSError(errno.EXDEV, "Invalid cross-device link", src)

    if fail == "fsync":
        monkeypatch.setattr(files.os, "fsync", disk_full)
    else:
        monkeypatch.setattr(files.os, "replace", cross_device)
    with pytest.raises(OSError) as info:
        make_session(n_keys=5, n_frames=10).save(path)
    assert info.value.filename == str(path) and "humocap-tmp" not in str(info.value)
    assert info.value.errno == (errno.ENOSPC if fail == "fsync" else errno.EXDEV)
    assert [p.name for p in tmp_path.iterdir()] == ["k.humocap.json"]


def test_a_stamped_write_refuses_a_changed_file(tmp_path):
    from humocap.io import files
    path = tmp_path / "k.json"
    stamp = files.atomic_write_text(path, "one\n")
    assert stamp == files.FileStamp.of(path)
    assert files.atomic_write_text(path, "two\n", expect=stamp).size == 4
    with pytest.raises(files.WriteConflict, match="NOT overwritten"):
        files.atomic_write_text(path, "three\n", expect=stamp)
    with pytest.raises(files.WriteConflict, match="created by another"):
        files.atomic_write_text(path, "four\n", expect=None)
    assert path.read_text() == "two\n"
    os.utime(path, ns=(1, 1))                          # touched, same bytes: not a conflict
    files.atomic_write_text(path, "five\n", expect=files.FileStamp.of_bytes(b"two\n", 0))
    assert path.read_text() == "five\n" and [p.name for p in tmp_path.iterdir()] == ["k.json"]


def test_unreadable_text_names_the_line(tmp_path, good_doc):
    text = json.dumps(good_doc, indent=1)
    lines = text.split("\n")
    path = tmp_path / "bad.humocap.json"
    path.write_bytes("\n".join(lines[:5]).encode() + b"\n\xff\xfe" + "\n".join(lines[5:]).encode())
    err = load_error(path)
    assert "not UTF-8" in str(err) and err.line == 6
    err = load_error(write(tmp_path, '{"a": "[[[\\"", "b":\n' + "[" * 5000 + "]" * 5000 + "}"))
    assert "nested more than" in str(err) and err.line == 2
    assert load_error(write(tmp_path, " \n ")).line == 1
