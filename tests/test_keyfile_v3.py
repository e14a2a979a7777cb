"""Key files, format version 3: the rig (cameras, video references, offsets) and per-view
targets; which version humocap writes; older files opening unchanged; bad input named.

``tests/data/keys-v1.humocap.json`` and ``tests/data/keys-v2.humocap.json`` were written by
humocap before version 3 existed (the v2 one with a camera that has ``focal_y`` and
``distortion``: the script that wrote it set ``focal_y=522.5`` and
``distortion=[-0.12, 0.031, 0.001, -0.0005, 0.002]``).
"""

from __future__ import annotations

import json
from pathlib import Path

import fuzzing
import numpy as np
import pytest

from humocap import KeyframeSet, Pose, Skeleton
from humocap.camera import Camera
from humocap.errors import FileFormatError, HumocapError
from humocap.io import keyframes
from humocap.io._keycheck import Reader
from humocap.io._keyread import read_document
from humocap.io.rigkeys import KeyRig, RigKeyframeSet, RigView
from humocap.session import PoseSession
from humocap.skeleton import forward_kinematics
from humocap.targets import Target

DATA = Path(__file__).parent / "data"
V1, V2 = DATA / "keys-v1.humocap.json", DATA / "keys-v2.humocap.json"
NAMES = ("cam01", "cam02", "cam03", "cam04")


def rig_cameras(distorted=True) -> dict[str, Camera]:
    """Four cameras around the origin, each with its own lens (none of them computed by
    the code under test: the numbers are the test's)."""
    out = {}
    k1 = (-0.21, -0.2, -0.19, -0.18)
    for i, (x, z) in enumerate(((0.0, 4.0), (4.0, 0.5), (-0.3, -4.0), (-4.0, 0.2))):
        lens = dict(focal_y=1510.0 + 3 * i, distortion=[k1[i], 0.05, 0.001, -0.0007, (0.0, 0.01, 0.02, 0.03)[i]]) \
            if distorted else {}
        out[NAMES[i]] = Camera(1088 - 8 * (i < 2), 1920, 1500.0 + i, cx=540.25 + i, cy=958.5, **lens).look_at(
            [x, 1.3, z], [0.0, 1.0, 0.0])
    return out


def rig_keys(distorted=True) -> RigKeyframeSet:
    sk = Skeleton.humanoid(1.8)
    rig = KeyRig.of(rig_cameras(distorted), videos={n: {"path": f"{n}.mp4", "fingerprint": f"f{n}"} for n in NAMES},
                    offsets={"cam02": 3, "cam04": 11}, calibration="Calib.qca.txt")
    keys = RigKeyframeSet(sk, 60.0, 100, notes="four views", editor={"frame": 30}, rig=rig)
    keys.set(0, Pose.rest(sk))
    keys.set(30, Pose.from_euler(sk, [0.1, 0.95, 0.2], np.radians([[5, 20, -3]] * len(sk))))
    keys.set(60, Pose.rest(sk).with_joint(sk, "r_elbow", [-70, 0, 0], degrees=True))
    keys.set_view_target(30, "cam01", "l_wrist", (600.5, 1000.25))
    keys.set_view_target(30, "cam02", "l_wrist", (410.0, 998.0))
    keys.set_view_target(30, "cam02", "skull_vertex_pt", (500.0, 300.0), pinned=False)
    keys.set_view_target(30, "cam04", "r_ankle", (512.0, 1700.5))
    keys.set_view_target(60, "cam03", "r_wrist", (300.0, 1100.0))
    keys.set_branch(30, "l_elbow", "near")
    return keys


def save(keys, tmp_path, name="rig.humocap.json") -> Path:
    path = tmp_path / name
    keyframes.save(keys, path)
    return path


def load_error(tmp_path, doc_or_text) -> FileFormatError:
    path = tmp_path / "bad.humocap.json"
    path.write_text(doc_or_text if isinstance(doc_or_text, str) else json.dumps(doc_or_text), encoding="utf-8")
    with pytest.raises(FileFormatError) as info:
        keyframes.load(path)
    err = info.value
    assert err.path == str(path) and str(path) in str(err)
    assert "Traceback" not in str(err)
    return err


@pytest.fixture
def doc(tmp_path):
    return json.loads(save(rig_keys(), tmp_path).read_text(encoding="utf-8"))


# ----------------------------------------------------------------------------- round trips
def test_a_rig_key_file_round_trips_exactly(tmp_path):
    keys = rig_keys()
    path = save(keys, tmp_path)
    back = keyframes.load(path)
    assert type(back) is RigKeyframeSet
    assert back.rig.names == NAMES and back.rig.reference == "cam01" and back.rig.calibration == "Calib.qca.txt"
    want = rig_cameras()
    for n in NAMES:                                          # K, fy, distortion, R, t to the last bit
        assert back.rig.cameras[n] == want[n], n
        assert np.array_equal(back.rig.cameras[n].distortion, want[n].distortion)
    assert back.rig.offsets == {"cam01": 0, "cam02": 3, "cam03": 0, "cam04": 11}
    assert back.rig.videos["cam03"] == {"path": "cam03.mp4", "fingerprint": "fcam03"}
    assert back.camera == want["cam01"].to_dict() and back.video == {"path": "cam01.mp4", "fingerprint": "fcam01"}
    assert back.view_targets(30) == {
        "cam01": {"l_wrist": Target(600.5, 1000.25)},
        "cam02": {"l_wrist": Target(410.0, 998.0), "skull_vertex_pt": Target(500.0, 300.0, False)},
        "cam04": {"r_ankle": Target(512.0, 1700.5)}}
    assert back.targets(30) == {"l_wrist": Target(600.5, 1000.25)}     # single-view code sees cam01
    assert back.view_targets(60, "cam03") == {"r_wrist": Target(300.0, 1100.0)} and back.view_targets(0) == {}
    assert back.branches(30) == {"l_elbow": "near"}
    for f in keys.frames:
        assert back[f] == keys[f]
    assert back.snapshot() == keys.snapshot()
    again = save(back, tmp_path, "again.humocap.json")
    assert again.read_bytes() == path.read_bytes()


def test_the_standard_parser_reads_what_orjson_reads(tmp_path):
    path = save(rig_keys(), tmp_path)
    text = path.read_text(encoding="utf-8")
    fast_doc, fast = read_document(text, Reader(path), fast=True)
    slow_doc, slow = read_document(text, Reader(path), fast=False)
    assert fast_doc == slow_doc and fast.marks == slow.marks
    whole = json.loads(text)                                 # not humocap's layout: parsed whole
    whole = {"keys": whole.pop("keys"), **whole}
    back = keyframes.loads(json.dumps(whole), path)
    assert back.view_targets(30) == keyframes.load(path).view_targets(30)


def test_the_file_lays_out_the_rig_one_line_per_camera(tmp_path):
    text = save(rig_keys(), tmp_path).read_text(encoding="utf-8")
    doc = json.loads(text)
    assert doc["version"] == 3 and list(doc)[:7] == ["format", "version", "fps", "n_frames", "video", "camera", "rig"]
    cams = doc["rig"]["cameras"]
    assert [c["name"] for c in cams] == list(NAMES) and set(cams[1]) == {"name", "camera", "video", "offset"}
    assert cams[1]["camera"]["focal_y"] == 1513.0
    assert cams[1]["camera"]["distortion"] == [-0.2, 0.05, 0.001, -0.0007, 0.01]
    assert cams[3]["offset"] == 11
    lines = text.splitlines()
    for n in NAMES:
        assert sum(f'{{"name": "{n}", "camera"' in line for line in lines) == 1
    key30 = doc["keys"][1]
    assert set(key30["views"]) == {"cam02", "cam04"}                  # not the reference: its are "targets"
    assert key30["views"]["cam02"]["skull_vertex_pt"] == {"uv": [500.0, 300.0], "pinned": False}


# ----------------------------------------------------------------------------- versions
def test_the_version_written_is_the_oldest_that_holds_the_file(tmp_path):
    sk = Skeleton.humanoid()
    pinhole = Camera(640, 360, 500.0)
    for camera, want in ((None, 2), (pinhole.to_dict(), 2), ({"focal_px": 900.0}, 2),
                         (Camera(640, 360, 500.0, focal_y=510.0).to_dict(), 3),
                         (Camera(640, 360, 500.0, distortion=[0.1, 0, 0, 0]).to_dict(), 3)):
        keys = KeyframeSet(sk, 25, 10, camera=camera)
        keys.set(0, Pose.rest(sk))
        assert json.loads(keyframes.dumps(keys))["version"] == want, camera
    assert json.loads(keyframes.dumps(rig_keys(distorted=False)))["version"] == 3      # a rig


def test_the_version_1_and_2_fixtures_open_unchanged(tmp_path):
    v1 = keyframes.load(V1)
    assert type(v1) is KeyframeSet and json.loads(V1.read_text(encoding="utf-8"))["version"] == 1
    assert json.loads(keyframes.dumps(v1))["version"] == 2                   # no new content: still 2
    v2 = keyframes.load(V2)
    assert type(v2) is KeyframeSet and json.loads(V2.read_text(encoding="utf-8"))["version"] == 2
    assert v2.frames == [0, 20, 40] and v2.fps == 25.0 and v2.n_frames == 60
    assert v2.targets(20) == {"l_wrist": Target(402.5, 210.25), "skull_vertex_pt": Target(330.0, 40.5, False)}
    assert v2.targets(40) == {"r_ankle": Target(300.125, 330.0)} and v2.branches(20) == {"l_elbow": "far"}
    cam = Camera.from_dict(v2.camera)
    assert (cam.size, cam.focal, cam.focal_y, cam.cx, cam.cy) == ((640, 360), 520.0, 522.5, 318.25, 181.5)
    assert cam.distortion_coefficients().tolist() == [-0.12, 0.031, 0.001, -0.0005, 0.002]
    assert v2.video == {"path": "clip.mp4", "fingerprint": "0123456789abcdef"}
    # saved again, its distorted camera makes it version 3: an older humocap refuses it
    out = save(v2, tmp_path, "v2-again.humocap.json")
    assert json.loads(out.read_text(encoding="utf-8"))["version"] == 3
    assert keyframes.load(out).targets(20) == v2.targets(20)


def test_a_newer_version_than_3_is_refused_saying_so(tmp_path, doc):
    doc["version"] = 4
    err = load_error(tmp_path, doc)
    assert err.field == "version" and "format version 4, written by a newer humocap" in str(err)
    assert "reads versions up to 3" in str(err) and "Upgrade" in str(err)


# ----------------------------------------------------------------------------- the key set
def test_the_reference_view_is_the_key_sets_camera_both_ways():
    keys = rig_keys()
    wider = Camera.from_dict(keys.camera).with_focal(1400.0)
    keys.camera = wider.to_dict()                    # e.g. the single-view editor's focal control
    assert keys.rig.cameras["cam01"] == wider and keys.rig.cameras["cam02"] == rig_cameras()["cam02"]
    keys.video = {"path": "other.mp4", "fingerprint": "zz"}
    assert keys.rig.videos["cam01"] == {"path": "other.mp4", "fingerprint": "zz"}
    with pytest.raises(HumocapError, match="must be a Camera's dict"):
        keys.camera = None
    with pytest.raises(HumocapError, match="must be a Camera's dict"):
        keys.camera = {"focal_px": 900.0}
    moved = keys.rig.replaced("cam03", offset=7)
    keys.rig = moved
    assert keys.rig.offsets["cam03"] == 7
    swapped = KeyRig(tuple(reversed(keys.rig.views)))
    with pytest.raises(HumocapError, match="in that order"):
        keys.rig = swapped
    with pytest.raises(HumocapError, match="differs from the rig's reference camera"):
        RigKeyframeSet(keys.skeleton, 60, 100, camera=Camera(640, 360, 500.0).to_dict(), rig=keys.rig)


def test_view_targets_follow_their_key_and_undo():
    keys = rig_keys()
    before = keys.snapshot()
    keys.move(30, 31)
    assert keys.view_targets(31, "cam02") and not keys.view_targets(30)
    keys.remove(31)
    assert keys.view_targets(31) == {}
    keys.set(31, Pose.rest(keys.skeleton))
    assert keys.view_targets(31) == {}                                   # a new key has none
    keys.restore(before)
    assert keys.view_targets(30, "cam04") == {"r_ankle": Target(512.0, 1700.5)} and 31 not in keys
    keys.set_view_target(30, "cam04", "r_ankle", None)
    assert "cam04" not in keys.view_targets(30) and keys.snapshot() != before
    keys.set_view_targets(30, "cam02", None)
    assert set(keys.view_targets(30)) == {"cam01"}
    assert [len(t) for _, t in keys.views_for_fit(30)] == [1]
    for bad, match in ((("cam09", "l_wrist", (1, 2)), "'cam09' is not one of the rig's cameras"),
                       (("cam02", "l_wirst", (1, 2)), "unknown point 'l_wirst'"),
                       (("cam02", "l_wrist", (np.nan, 2)), "finite")):
        with pytest.raises(HumocapError, match=match):
            keys.set_view_target(30, *bad)
    with pytest.raises(HumocapError, match="no key here"):
        keys.set_view_target(5, "cam02", "l_wrist", (1.0, 2.0))


def test_views_for_fit_gives_each_views_camera_and_pinned_pixels():
    keys = rig_keys()
    views = keys.views_for_fit(30)
    cams = rig_cameras()
    assert [c for c, _ in views] == [cams["cam01"], cams["cam02"], cams["cam04"]]
    assert [uv for _, uv in views] == [{"l_wrist": (600.5, 1000.25)}, {"l_wrist": (410.0, 998.0)},
                                       {"r_ankle": (512.0, 1700.5)}]
    assert len(keys.views_for_fit(30, pinned_only=False)[1][1]) == 2


def test_same_key_and_take_cover_every_view():
    mine, theirs = rig_keys(), rig_keys()
    theirs.set_view_target(60, "cam02", "l_knee", (222.0, 1333.0))
    assert mine.same_key(30, theirs) and not mine.same_key(60, theirs)
    mine.take(theirs, [60])
    assert mine.view_targets(60, "cam02") == {"l_knee": Target(222.0, 1333.0)} and mine.same_key(60, theirs)
    other = RigKeyframeSet(mine.skeleton, 60, 100, rig=KeyRig.of({"a": Camera(64, 48, 50.0)}))
    other.set(60, Pose.rest(mine.skeleton))
    with pytest.raises(HumocapError, match="cannot be merged"):
        mine.take(other, [60])
    plain = KeyframeSet.load(V1)
    assert not mine.same_key(0, plain) or mine.view_targets(0) == {}


def test_a_single_view_set_goes_onto_a_rig():
    v2 = keyframes.load(V2)
    rig = KeyRig.of({"front": Camera(640, 360, 520.0), "side": Camera(640, 360, 400.0)})
    keys = RigKeyframeSet.from_keys(v2, rig)
    assert keys.frames == v2.frames and keys.targets(20) == v2.targets(20) and keys.branches(20) == {"l_elbow": "far"}
    assert keys.camera == Camera(640, 360, 520.0).to_dict() and keys.view_targets(20, "side") == {}


def test_rig_values_are_checked_when_made():
    cam = Camera(64, 48, 50.0)
    for args, match in (((" ", cam, None, -1), "offset"), (("a", cam, None, 1.5), "offset"),
                        (("a", "cam", None, 0), "expected a humocap.camera.Camera"),
                        (("a", Camera(70000, 48, 50.0), None, 0), "at most 65536"),
                        (("a", cam, "v.mp4", 0), "video"), (("", cam), "non-empty")):
        with pytest.raises(HumocapError, match=match):
            RigView(*args)
    with pytest.raises(HumocapError, match="two cameras are named 'a'"):
        KeyRig((RigView("a", cam), RigView("a", cam)))
    with pytest.raises(HumocapError, match="'z' is not one of the cameras"):
        KeyRig.of({"a": cam}, offsets={"z": 1})
    with pytest.raises(HumocapError, match="rig: expected"):
        RigKeyframeSet(Skeleton.humanoid(), 25, 10)


# ----------------------------------------------------------------------------- bad files
def _set(doc, path, value):
    *head, last = path
    target = doc
    for p in head:
        target = target[p]
    if value is _DELETE:
        del target[last]
    else:
        target[last] = value


_DELETE = object()
CAM1 = ("rig", "cameras", 1)
BAD = [
    # (what, where, value, field, words in the message)
    ("rig in version 2", ("version",), 2, "rig", "new in format version 3"),
    ("rig not an object", ("rig",), [1, 2], "rig", "expected an object"),
    ("no cameras", ("rig", "cameras"), [], "rig.cameras", "at least one camera"),
    ("unknown rig field", ("rig", "scale"), 2, "rig.scale", "unknown field"),
    ("camera entry not an object", CAM1, "cam02", "rig.cameras[1]", "expected an object"),
    ("a name twice", CAM1 + ("name",), "cam01", "rig.cameras[1].name", "two cameras are named 'cam01'"),
    ("empty name", CAM1 + ("name",), "", "rig.cameras[1].name", "empty"),
    ("missing focal", CAM1 + ("camera", "focal"), _DELETE, "rig.cameras[1].camera.focal", "missing field"),
    ("unknown camera field", CAM1 + ("camera", "skew"), 0.0, "rig.cameras[1].camera.skew", "camera 'cam02': unknown"),
    ("width 10^17", CAM1 + ("camera", "width"), 10 ** 17, "rig.cameras[1].camera.width", "1 to 65536"),
    ("width 0", CAM1 + ("camera", "width"), 0, "rig.cameras[1].camera.width", "camera 'cam02'"),
    ("width 1.5", CAM1 + ("camera", "width"), 1.5, "rig.cameras[1].camera.width", "whole number of pixels"),
    ("width text", CAM1 + ("camera", "width"), "1080", "rig.cameras[1].camera.width", "got a string"),
    ("negative focal", CAM1 + ("camera", "focal"), -3.0, "rig.cameras[1].camera.focal", "> 0"),
    ("huge focal_y", CAM1 + ("camera", "focal_y"), 1e300, "rig.cameras[1].camera.focal_y", "camera 'cam02'"),
    ("cx null", CAM1 + ("camera", "cx"), None, "rig.cameras[1].camera.cx", "expected a number"),
    ("not orthonormal", CAM1 + ("camera", "rotation"), [[1.0, 0.0, 0.0], [0.0, 1.0, 0.1], [0.0, 0.0, 1.0]],
     "rig.cameras[1].camera.rotation", "camera 'cam02': expected a rotation matrix"),
    ("a reflection", CAM1 + ("camera", "rotation"), [[-1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
     "rig.cameras[1].camera.rotation", "reflection"),
    ("rotation rows", CAM1 + ("camera", "rotation"), [[1.0, 0.0, 0.0]], "rig.cameras[1].camera.rotation", "3 rows"),
    ("rotation row short", CAM1 + ("camera", "rotation", 2), [0.0, 1.0], "rig.cameras[1].camera.rotation[2]",
     "list of 3"),
    ("translation text", CAM1 + ("camera", "translation", 0), "1", "rig.cameras[1].camera.translation[0]",
     "expected a number"),
    ("six coefficients", CAM1 + ("camera", "distortion"), [0.1] * 6, "rig.cameras[1].camera.distortion",
     "4, 5 or 8"),
    ("distortion text", CAM1 + ("camera", "distortion", 2), "x", "rig.cameras[1].camera.distortion[2]",
     "expected a number"),
    ("video a string", CAM1 + ("video",), "cam02.mp4", "rig.cameras[1].video", "camera 'cam02': expected a video"),
    ("video path a number", CAM1 + ("video", "path"), 3, "rig.cameras[1].video.path", "expected a string"),
    ("offset negative", CAM1 + ("offset",), -2, "rig.cameras[1].offset", "camera 'cam02': expected a frame offset"),
    ("offset 1e12", CAM1 + ("offset",), 10 ** 12, "rig.cameras[1].offset", "0 to 1000000000"),
    ("offset fractional", CAM1 + ("offset",), 2.5, "rig.cameras[1].offset", "whole number of frames"),
    ("offset missing", CAM1 + ("offset",), _DELETE, "rig.cameras[1].offset", "missing field"),
    ("calibration a number", ("rig", "calibration"), 7, "rig.calibration", "expected a string"),
    ("camera not the reference", ("camera", "focal"), 999.0, "camera", "first camera 'cam01'"),
    ("camera null", ("camera",), None, "camera", "first camera 'cam01'"),
    ("video not the reference", ("video",), {"path": "x.mp4"}, "video", "'cam01''s video"),
    ("views not an object", ("keys", 1, "views"), [1], "keys[1].views", "camera name → targets"),
    ("views of an unknown camera", ("keys", 1, "views", "cam09"), {}, "keys[1].views.cam09",
     "'cam09' is not one of the rig's cameras"),
    ("views of the reference", ("keys", 1, "views", "cam01"), {}, "keys[1].views.cam01", "reference"),
    ("a view's point unknown", ("keys", 1, "views", "cam02", "l_wirst"), {"uv": [1, 2], "pinned": True},
     "keys[1].views.cam02.l_wirst", "camera 'cam02': unknown point"),
    ("a view's pixels huge", ("keys", 1, "views", "cam02", "l_wrist", "uv"), [1e300, 2],
     "keys[1].views.cam02.l_wrist.uv[0]", "within"),
    ("a view's pinned text", ("keys", 1, "views", "cam02", "l_wrist", "pinned"), "yes",
     "keys[1].views.cam02.l_wrist.pinned", "true or false"),
    ("a view's targets null", ("keys", 1, "views", "cam04"), None, "keys[1].views.cam04", "got null"),
]


@pytest.mark.parametrize("what, where, value, field, words", BAD, ids=[b[0] for b in BAD])
def test_bad_rig_fields_are_named(tmp_path, doc, what, where, value, field, words):
    _set(doc, where, value)
    err = load_error(tmp_path, doc)
    assert err.field == field, (what, str(err))
    assert words in str(err), (what, str(err))


def test_views_without_a_rig_are_refused(tmp_path, doc):
    del doc["rig"]
    doc["camera"], doc["video"] = rig_cameras()["cam01"].to_dict(), None
    err = load_error(tmp_path, doc)
    assert err.field == "keys[1].views" and "need the file's rig" in str(err)


def test_huge_numbers_in_the_text_never_reach_numpy(tmp_path, doc):
    text = json.dumps(doc)
    for old, new, field in (('"offset": 3', '"offset": ' + "9" * 5000, "rig.cameras[1].offset"),
                            ('"width": 1080, "height": 1920, "focal": 1501.0',
                             '"width": 1e400, "height": 1920, "focal": 1501.0', "rig.cameras[1].camera.width"),
                            ('"focal": 1501.0', '"focal": NaN', "rig.cameras[1].camera.focal")):
        assert old in text, old
        err = load_error(tmp_path, text.replace(old, new, 1))
        assert err.field == field, str(err)


def test_saving_refuses_what_loading_would(tmp_path):
    keys = rig_keys()
    object.__setattr__(keys, "camera", {"focal": 1.0})            # behind the set's back
    with pytest.raises(FileFormatError, match="not saved, the file would not load.*first camera 'cam01'"):
        keyframes.save(keys, tmp_path / "x.humocap.json")
    assert not (tmp_path / "x.humocap.json").exists()


def _rig_seed(folder: Path) -> fuzzing.Case:
    path = save(rig_keys(), folder, "rig-seed.humocap.json")
    return fuzzing.Case("rig_seed", path.read_bytes())


def _finite_rig(keys) -> str | None:
    problem = fuzzing.targets()["keys"].check(keys)
    if problem or not isinstance(keys, RigKeyframeSet):
        return problem
    for f in keys.frames:
        for targets in keys.view_targets(f).values():
            if not all(np.isfinite(t.uv).all() for t in targets.values()):
                return f"key {f} has non-finite view targets"
    for cam in keys.rig.cameras.values():
        if max(cam.size) > 65536 or not np.isfinite(cam.distortion).all():
            return "a camera beyond the limits"
    return None


def test_mutated_rig_files_meet_the_fuzz_contract(tmp_path):
    """The harness of tests/test_fuzz.py (a child process under a memory cap: only a
    FileFormatError naming the file and a field or line, no hang, no crash, and what loads
    is finite) on mutants of a rig key file."""
    base = fuzzing.targets()["keys"]
    target = fuzzing.Target("rigkeys", ".json", base.load, _finite_rig, base.nest)
    seed = _rig_seed(tmp_path)
    text = seed.data.decode()
    cases = [fuzzing.Case(f"rig-{name}", data.encode()) for name, data in (
        ("width_5000_digits", text.replace('"width": 1080', '"width": ' + "9" * 5000, 1)),
        ("width_1e17", text.replace('"width": 1080', '"width": 100000000000000000', 1)),
        ("height_1e18_float", text.replace('"height": 1920', '"height": 1e18', 1)),
        ("offset_1e400", text.replace('"offset": 11', '"offset": 1e400', 1)),
        ("distortion_nan", text.replace('"distortion": [-0.2', '"distortion": [NaN', 1)),
        ("views_nested", text.replace('"views": {', '"views": {"cam02": ' + "[" * 5000 + "]" * 5000 + ', ', 1)),
    )]
    cases += fuzzing.mutants(target, [seed], 120, seed=12)
    report = fuzzing.run(target, cases, tmp_path)
    print(report.summary())
    assert report.violations == [], report.summary()


# ----------------------------------------------------------------------------- the session
def test_the_session_autosaves_reloads_and_merges_every_view(tmp_path):
    path = save(rig_keys(), tmp_path)
    a = PoseSession.open(path, autosave=True)
    b = PoseSession.open(path, autosave=True)
    try:
        assert isinstance(a.keys, RigKeyframeSet)
        a.go_to(60)
        a.set_joint("l_elbow", [-0.5, 0.0, 0.0])                    # a slider: the key's targets stay
        a.keys.set_view_target(60, "cam04", "l_hip", (700.0, 1200.0))
        a.flush()
        back = keyframes.load(path)
        assert back.view_targets(60) == {"cam03": {"r_wrist": Target(300.0, 1100.0)},
                                         "cam04": {"l_hip": Target(700.0, 1200.0)}}
        assert back.rig.cameras == rig_cameras() and back.rig.offsets["cam04"] == 11
        # b edits too: its write finds a's and stops (the second editor)
        b.go_to(0)
        b.set_joint("r_knee", [0.4, 0.0, 0.0])
        with pytest.raises(Exception, match="changed"):
            b.flush()
        assert b.conflict is not None
        preview = b.merge(apply=False)
        assert (preview.added, preview.conflicts) == ((), (0, 60))     # 60: a's new view target counts
        b.merge(take_theirs=[60])                                       # a's key 60, b's key 0
        b.flush()
        final = keyframes.load(path)
        assert final.view_targets(60, "cam04") == {"l_hip": Target(700.0, 1200.0)}
        assert final[0] == b.keys[0] and final[0] != Pose.rest(final.skeleton)
        assert final.view_targets(30) == rig_keys().view_targets(30)
        # undo brings back the keys before the merge, every view with them
        b.undo()
        assert b.keys.view_targets(60, "cam04") == {}
        b.reload()
        assert isinstance(b.keys, RigKeyframeSet) and b.keys.view_targets(60, "cam04")
    finally:
        a.close()
        b.close()


def test_merging_a_file_with_other_cameras_is_refused(tmp_path):
    path = save(rig_keys(), tmp_path)
    s = PoseSession.open(path, autosave=False)
    plain = KeyframeSet(s.skeleton, 60.0, 100)                       # another editor saved it without the rig
    plain.set(5, Pose.rest(s.skeleton))
    keyframes.save(plain, path)
    with pytest.raises(HumocapError, match=r"cameras \(no rig\) differ from this session's \(cam01, cam02"):
        s.merge()
    s.close()


# ----------------------------------------------------------------------------- residuals
def test_every_views_residuals_and_check():
    keys = rig_keys()
    pose = keys[30]
    cams = rig_cameras()
    # targets exactly where the pose projects in cam02 (the test projects them), 40 px off in cam04
    _, tf = forward_kinematics(keys.skeleton, pose.root_position, pose.rotations)
    world = keys.skeleton.point_positions(tf)
    names = keys.skeleton.point_names
    on = cams["cam02"].project(world[names.index("l_knee")])
    off = cams["cam04"].project(world[names.index("l_hip")]) + [40.0, 0.0]
    keys.set_view_targets(30, "cam02", {"l_knee": tuple(on)})
    keys.set_view_targets(30, "cam04", {"l_hip": tuple(off)})
    res = keys.view_residuals(30)
    assert set(res) == {"cam01", "cam02", "cam04"}
    assert res["cam02"]["l_knee"] == pytest.approx(0.0, abs=1e-6) and res["cam04"].rms_px == pytest.approx(40.0)
    warnings = [w for w in keys.check(residual_px=20.0) if w.kind == "high_residual"]
    cam04 = [w for w in warnings if "camera cam04" in w.message]
    assert len(cam04) == 1 and cam04[0].frame == 30 and cam04[0].joint == "l_hip" and "40.0 px RMS" in cam04[0].message
    assert not any("camera cam02" in w.message for w in warnings)
    assert [w.frame for w in keys.check()] == sorted(w.frame for w in keys.check())


def test_a_snapshot_without_a_rig_camera_restores_or_changes_nothing():
    from humocap.motion import KeySnapshot
    keys = rig_keys()
    before = keys.snapshot()
    plain = KeySnapshot(before.keys[:1], before.n_frames, None)
    keys.restore(plain)                                         # keys only: the rig's camera stays
    assert keys.frames == [0] and keys.camera == rig_cameras()["cam01"].to_dict() and keys.view_targets(0) == {}
    keys.restore(before)
    bad = KeySnapshot(before.keys[:1], before.n_frames, {"focal_px": 3.0})
    with pytest.raises(HumocapError, match="must be a Camera's dict"):
        keys.restore(bad)
    assert keys.snapshot() == before
