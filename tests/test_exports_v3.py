"""The multi-view result through every exporter: a key file with a rig (format 3) is still
one humanoid's motion.  BVH, H-Anim X3D/VRML and CSV ignore the rig (the same bytes as the
same keys without one); glTF adds the rig's cameras as camera nodes (and passes the Khronos
validator); the triangulated markers' ``.trc`` is laid out as OpenSim reads it."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from test_gltf import run_validator
from test_keyfile_v3 import NAMES, rig_cameras, rig_keys
from test_rig_offsets import clip_detections

from humocap import KeyframeSet, calibration
from humocap.camera import Camera
from humocap.cli import main
from humocap.errors import HumocapError
from humocap.io import gltf, keyframes, trc
from humocap.rotations import matrix_from_quat

#: where rig_cameras() put each camera (its eye) and what it looks at
EYES = {"cam01": (0.0, 1.3, 4.0), "cam02": (4.0, 1.3, 0.5), "cam03": (-0.3, 1.3, -4.0), "cam04": (-4.0, 1.3, 0.2)}
TARGET = (0.0, 1.0, 0.0)


def plain_copy(keys) -> KeyframeSet:
    """The same keys without the rig (the reference view's camera, targets and branches)."""
    out = KeyframeSet(keys.skeleton, keys.fps, keys.n_frames, video=keys.video, camera=keys.camera,
                      notes=keys.notes, editor=keys.editor)
    out.update(keys.items())
    for f in keys.frames:
        out.set_targets(f, keys.targets(f))
        out.set_branches(f, keys.branches(f))
    return out


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    folder = tmp_path_factory.mktemp("v3")
    keys = rig_keys()
    (folder / "rig").mkdir()
    (folder / "plain").mkdir()
    rig, plain = folder / "rig" / "keys.humocap.json", folder / "plain" / "keys.humocap.json"   # one name
    keyframes.save(keys, rig)
    keyframes.save(plain_copy(keys), plain)
    assert json.loads(rig.read_text())["version"] == 3 and "rig" not in json.loads(plain.read_text())
    return folder, rig, plain


@pytest.mark.parametrize("suffix", [".bvh", ".csv", ".x3d", ".wrl"])
def test_the_rig_changes_nothing_in_the_formats_without_cameras(files, suffix):
    folder, rig, plain = files
    a, b = folder / "rig" / f"out{suffix}", folder / "plain" / f"out{suffix}"
    assert main(["export", str(rig), "--to", str(a)]) == 0
    assert main(["export", str(plain), "--to", str(b)]) == 0
    assert a.read_bytes() == b.read_bytes() and a.stat().st_size > 1000


@pytest.mark.parametrize("suffix", [".glb", ".gltf"])
def test_gltf_has_the_humanoid_and_the_rigs_cameras(files, suffix):
    folder, rig, plain = files
    a, b = folder / "rig" / f"out{suffix}", folder / "plain" / f"out{suffix}"
    assert main(["export", str(rig), "--to", str(a)]) == 0
    assert main(["export", str(plain), "--to", str(b)]) == 0
    doc, base = _json(a), _json(b)
    cams = rig_cameras()
    n_joints = len(base["nodes"])
    assert [c["name"] for c in doc["cameras"]] == list(NAMES)
    assert doc["scenes"][0]["nodes"] == [0] + list(range(n_joints, n_joints + 4))
    for i, name in enumerate(NAMES):
        node, cam, want = doc["nodes"][n_joints + i], doc["cameras"][i], cams[name]
        assert node["name"] == name and node["camera"] == i
        np.testing.assert_allclose(node["translation"], EYES[name], atol=1e-12)
        x, y, z, w = node["rotation"]
        r = matrix_from_quat(np.array([w, x, y, z]))
        forward = np.subtract(TARGET, EYES[name])
        np.testing.assert_allclose(r @ [0, 0, -1.0], forward / np.linalg.norm(forward), atol=1e-12)
        assert (r @ [0, 1.0, 0])[1] > 0.9                               # the image's up is the world's up
        fx, fy, w_px, h_px = 1500.0 + i, 1510.0 + 3 * i, 1088 - 8 * (i < 2), 1920
        assert cam["perspective"]["yfov"] == pytest.approx(2 * math.atan(h_px / 2 / fy), rel=1e-12)
        assert cam["perspective"]["aspectRatio"] == pytest.approx((w_px / fx) / (h_px / fy), rel=1e-12)
        assert Camera.from_dict(node["extras"]["humocap_camera"]) == want
    # everything else is the export without the rig
    doc["nodes"] = doc["nodes"][:n_joints]
    doc["scenes"][0]["nodes"] = [0]
    del doc["cameras"]
    assert doc == base
    report = run_validator([a])[0]
    assert (report["numErrors"], report["numWarnings"], report["numInfos"], report["numHints"]) == (0, 0, 0, 0), \
        report["messages"]


def _json(path: Path) -> dict:
    data = path.read_bytes()
    if data[:4] == b"glTF":
        length = int.from_bytes(data[12:16], "little")
        return json.loads(data[20:20 + length])
    doc = json.loads(data)
    del doc["buffers"][0]["uri"]
    return doc


def test_the_camera_nodes_are_a_choice(tmp_path):
    keys = rig_keys()
    gltf.save(tmp_path / "none.gltf", keys.skeleton, keys, cameras=False)
    assert "cameras" not in _json(tmp_path / "none.gltf")
    one = {"front": Camera(640, 360, 500.0).look_at([0, 1.5, 3.0], [0, 1, 0])}
    plain = plain_copy(keys)
    gltf.save(tmp_path / "one.gltf", plain.skeleton, plain, cameras=one)
    assert [n["name"] for n in _json(tmp_path / "one.gltf")["nodes"][-1:]] == ["front"]
    with pytest.raises(HumocapError, match="no rig"):
        gltf.save(tmp_path / "x.gltf", plain.skeleton, plain, cameras=True)
    with pytest.raises(HumocapError, match="cameras: expected a dict"):
        gltf.save(tmp_path / "x.gltf", plain.skeleton, plain, cameras={"a": 3})
    gltf.save(tmp_path / "motion.glb", keys.skeleton, keys.interpolate("slerp"), cameras=keys.rig.cameras)
    assert len(_json(tmp_path / "motion.glb")["cameras"]) == 4


def test_check_reads_a_rig_key_file(files, capsys):
    _, rig, _ = files
    main(["check", str(rig)])
    assert "Traceback" not in capsys.readouterr().err


# ----------------------------------------------------------------------------- .trc for OpenSim
def opensim_trc(path: Path) -> tuple[dict[str, str], list[str], np.ndarray]:
    """Read a .trc the way OpenSim's TRCFileAdapter does (its documented rules, written
    here on their own): tab-separated; line 1 PathFileType 4 (X/Y/Z); lines 2-3 the header
    keys and values; line 4 Frame#, Time and each marker's label in the first of its
    three columns; line 5 X1 Y1 Z1 ...; blank lines skipped; then per row the frame
    number, the time and 3 numbers per marker.  NumFrames and NumMarkers must match."""
    lines = path.read_text(encoding="utf-8").split("\n")
    first = lines[0].split("\t")
    assert first[:3] == ["PathFileType", "4", "(X/Y/Z)"], first
    header = dict(zip(lines[1].split("\t"), lines[2].split("\t")))
    labels = lines[3].rstrip("\t").split("\t")
    assert labels[:2] == ["Frame#", "Time"]
    markers = [m for m in labels[2:] if m]
    xyz = lines[4].split("\t")
    assert xyz[2:] == [f"{a}{i}" for i in range(1, len(markers) + 1) for a in "XYZ"]
    rows = [line.split("\t") for line in lines[5:] if line.strip()]
    assert int(header["NumMarkers"]) == len(markers) and int(header["NumFrames"]) == len(rows)
    assert all(len(r) == 2 + 3 * len(markers) for r in rows)
    data = np.array([[float(v) for v in r] for r in rows])
    return header, markers, data


def test_a_trc_opens_as_opensim_reads_it(tmp_path, rng):
    names = ["skull_vertex_pt", "l_wrist", "r_ankle"]
    pts = rng.uniform(-1, 2, (5, 3, 3))
    pts[2, 1] = np.nan                                     # a marker not seen in one frame
    path = tmp_path / "take.trc"
    trc.write(path, names, pts, 60.0)
    header, markers, data = opensim_trc(path)
    assert markers == names
    assert header["Units"] == "mm" and float(header["DataRate"]) == 60.0 and header["OrigDataStartFrame"] == "1"
    np.testing.assert_array_equal(data[:, 0], [1, 2, 3, 4, 5])
    np.testing.assert_allclose(data[:, 1], np.arange(5) / 60.0, atol=1e-12)
    np.testing.assert_allclose(data[:, 2:].reshape(5, 3, 3), pts * 1000.0, rtol=1e-12, equal_nan=True)


def test_the_shared_clips_triangulated_markers_are_an_opensim_trc(shared_data, tmp_path, detections):
    """The four-camera clip's BlazePose landmarks, triangulated in humocap's +Y-up world
    (calibration.y_up) and written as a .trc: OpenSim's layout, millimetres, +Y up (the ear
    1.1-1.9 m above the ankle; measured 1.30 m), 100 frames at 60 Hz, the humanoid's point names."""
    from humocap.detect import LANDMARK_NAMES
    from humocap.fit.landmarks import MEDIAPIPE_TO_HANIM
    from humocap.rig import Rig
    from humocap.triangulation import triangulate_landmarks

    clip = shared_data / "video" / "pose2sim_single_person"
    videos = {n: clip / f"{n}.mp4" for n in NAMES}
    with Rig(clip / "Calib.qca.txt", videos, fit="letterbox") as rig:
        cameras, fps = calibration.y_up(rig.cameras), rig.fps
    markers = triangulate_landmarks(cameras, detections, LANDMARK_NAMES, MEDIAPIPE_TO_HANIM)
    path = tmp_path / "pose2sim_single_person.trc"
    trc.write(path, markers.names, markers.points, fps)
    header, names, data = opensim_trc(path)
    assert names == list(markers.names) and header["Units"] == "mm" and float(header["DataRate"]) == 60.0
    assert int(header["NumFrames"]) == 100
    xyz = data[:, 2:].reshape(100, len(names), 3)
    ear, ankle = xyz[:, names.index("l_tragion_pt")], xyz[:, names.index("l_ankle")]
    rise = np.nanmedian(ear[:, 1] - ankle[:, 1])
    assert 1100 < rise < 1900, rise                          # mm, along +Y: the ear above the ankle (1.30 m)
    np.testing.assert_allclose(xyz, markers.points * 1000.0, rtol=1e-12, equal_nan=True)


@pytest.fixture(scope="module")
def detections(shared_data, tmp_path_factory):
    return clip_detections(shared_data, tmp_path_factory)       # cached per session (test_rig_offsets)
