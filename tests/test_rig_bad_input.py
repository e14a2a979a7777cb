"""Issue 12's bad input for a rig: a calibration with a camera missing, a non-orthonormal
rotation, mismatched image sizes, clips of different length or fps: each a
FileFormatError naming the file and the camera, in every calibration format; and a key
file's rig reopened against its videos (Rig.key_rig / from_keys)."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
from test_calibration import write_qca
from test_rig import folder

from humocap import Pose, Skeleton, calibration
from humocap.camera import Camera
from humocap.errors import FileFormatError, HumocapError
from humocap.io import keyframes
from humocap.io.rigkeys import RigKeyframeSet
from humocap.rig import Rig
from humocap.video import VideoSource

SIZE = (64, 48)


def cams_for(names, size=SIZE) -> dict[str, Camera]:
    return {n: Camera(*size, 50.0, focal_y=51.0, distortion=[0.01, 0, 0, 0]).look_at([i - 1.0, 1.0, 3.0], [0, 1, 0])
            for i, n in enumerate(names)}


def calibration_file(tmp_path: Path, suffix: str, cams: dict[str, Camera]) -> Path:
    path = tmp_path / f"calib{suffix}"
    if suffix == ".qca.txt":
        write_qca(path, cams)
    else:
        calibration.save(path, cams)
    return path


SUFFIXES = (".toml", ".yml", ".json", ".qca.txt")


@pytest.mark.parametrize("suffix", SUFFIXES)
def test_a_camera_missing_from_the_calibration_names_the_file_and_the_camera(tmp_path, suffix):
    videos = {n: folder(tmp_path, n, 4) for n in ("cam01", "cam02", "cam03")}
    path = calibration_file(tmp_path, suffix, cams_for(["cam01", "cam03"]))
    with pytest.raises(FileFormatError, match=r"camera 'cam02' is missing") as info:
        Rig(path, videos)
    assert str(path) in str(info.value) and info.value.field == "cam02"


def _skewed(text: str, suffix: str) -> str:
    """The calibration's second camera with a rotation that is not orthonormal (its first
    number 10 % larger, written the format's way)."""
    if suffix == ".qca.txt":
        second = text.index('serial="cam02"')
        i = text.index(' r11="', second) + 6
        j = text.index('"', i)
        return text[:i] + repr(float(text[i:j]) * 1.1 + 0.05) + text[j:]
    if suffix == ".toml":        # the writer's rotation vector cannot be skewed: a 3 × 3 matrix
        i = text.index("rotation = ", text.index("[cam_2]"))
        j = text.index("\n", i)
        return text[:i] + "rotation = [[1.1, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]" + text[j:]
    key = "Rot_cam02"
    i = text.index(key)
    m = re.search(r"-?\d+\.\d*(e[-+]?\d+)?", text[i + len(key):])
    assert m is not None
    a, b = i + len(key) + m.start(), i + len(key) + m.end()
    return text[:a] + repr(float(text[a:b]) * 1.1 + 0.05) + text[b:]


@pytest.mark.parametrize("suffix", SUFFIXES)
def test_a_non_orthonormal_rotation_names_the_file_and_the_camera(tmp_path, suffix):
    path = calibration_file(tmp_path, suffix, cams_for(["cam01", "cam02"]))
    path.write_text(_skewed(path.read_text(), suffix))
    videos = {n: folder(tmp_path, n, 4) for n in ("cam01", "cam02")}
    with pytest.raises(FileFormatError, match=r"camera 'cam02': expected a rotation matrix \(orthonormal") as info:
        Rig(path, videos)
    assert str(path) in str(info.value) and "cam" in (info.value.field or "")


@pytest.mark.parametrize("suffix", (".toml", ".qca.txt"))
def test_mismatched_image_sizes_name_the_video_the_camera_and_the_calibration(tmp_path, suffix):
    path = calibration_file(tmp_path, suffix, cams_for(["cam01", "cam02"]))
    videos = {"cam01": folder(tmp_path, "cam01", 4), "cam02": folder(tmp_path, "cam02", 4, size=(60, 48))}
    with pytest.raises(FileFormatError, match=r"camera 'cam02': mismatched image sizes: the video is 60x48 but "
                                              r"the calibration in .*calib.* is 64x48") as info:
        Rig(path, videos)
    assert info.value.path == str(videos["cam02"]) and str(path) in str(info.value)


def test_clips_of_another_length_or_fps_name_the_clip_and_the_camera(tmp_path):
    path = calibration_file(tmp_path, ".toml", cams_for(["cam01", "cam02"]))
    a, b = folder(tmp_path, "cam01", 10), folder(tmp_path, "cam02", 9)
    with pytest.raises(FileFormatError, match=r"camera 'cam02': 9 frames") as info:
        Rig(path, {"cam01": a, "cam02": b})
    assert info.value.path == str(b) and info.value.field == "cam02"
    with pytest.raises(FileFormatError, match=r"camera 'cam02': 30 frames/s, but camera 'cam01'") as info:
        Rig(path, {"cam01": VideoSource(a), "cam02": VideoSource(folder(tmp_path, "c", 10), fps=30.0)})


def test_a_video_that_is_not_there_or_not_a_video_names_the_camera(tmp_path):
    cams = cams_for(["cam01", "cam02"])
    a = folder(tmp_path, "cam01", 4)
    with pytest.raises(FileNotFoundError, match=r"camera 'cam02': .*nothere\.mp4"):
        Rig(cams, {"cam01": a, "cam02": tmp_path / "nothere.mp4"})
    junk = tmp_path / "junk.mp4"
    junk.write_bytes(b"not a video")
    with pytest.raises(FileFormatError, match=r"camera 'cam02': OpenCV cannot open") as info:
        Rig(cams, {"cam01": a, "cam02": junk})
    assert info.value.path == str(junk)


# ----------------------------------------------------------------------------- a key file's rig
def rig_key_file(tmp_path: Path) -> tuple[Path, dict[str, Path]]:
    videos = {"cam01": folder(tmp_path, "cam01", 12, start=3), "cam02": folder(tmp_path, "cam02", 14)}
    calib = calibration_file(tmp_path, ".toml", cams_for(["cam01", "cam02"]))
    with Rig(calib, videos, {"cam02": 2}) as rig:
        sk = Skeleton.humanoid()
        keys = RigKeyframeSet(sk, rig.fps, len(rig), rig=rig.key_rig())
        keys.set(4, Pose.rest(sk))
        keys.set_view_target(4, "cam02", "l_wrist", (30.0, 20.0))
    path = tmp_path / "rig.humocap.json"
    keyframes.save(keys, path)
    return path, videos


def test_a_key_files_rig_reopens_its_videos(tmp_path):
    path, videos = rig_key_file(tmp_path)
    keys = keyframes.load(path)
    assert keys.rig.offsets == {"cam01": 0, "cam02": 2} and keys.rig.calibration.endswith("calib.toml")
    assert keys.rig.cameras == calibration.load(tmp_path / "calib.toml")
    with Rig.from_keys(keys, path) as rig:
        assert rig.names == ["cam01", "cam02"] and len(rig) == 12 and rig.offsets == {"cam01": 0, "cam02": 2}
        assert rig.frame("cam01", 0)[0, 0, 0] == 3 and rig.frame("cam02", 0)[0, 0, 0] == 2
        assert rig.cameras == keys.rig.cameras


def test_a_key_files_rig_against_other_videos_names_the_file_and_the_camera(tmp_path):
    path, videos = rig_key_file(tmp_path)
    keys = keyframes.load(path)
    other = folder(tmp_path, "other", 14, start=50)                # same size and length, other pictures
    other_names = folder(tmp_path, "renamed", 14)
    for i, f in enumerate(sorted(other_names.iterdir())):
        f.rename(other_names / f"x{i:03d}.png")
    for bad in (other_names,):
        with pytest.raises(FileFormatError, match=r"camera 'cam02': another video than the key file's") as info:
            Rig.from_key_rig(keys.rig.replaced("cam02", video={"path": str(bad),
                                                             "fingerprint": keys.rig.videos["cam02"]["fingerprint"]}))
        assert info.value.path == str(bad)
    with Rig.from_key_rig(keys.rig, videos={"cam02": other}) as rig:    # a video passed in is the caller's choice
        assert rig.frame("cam02", 0)[0, 0, 0] == 52
    with Rig.from_key_rig(keys.rig.replaced("cam02", video={"path": str(other_names), "fingerprint": "0" * 16}),
                          check_fingerprints=False) as rig:
        assert len(rig) == 12
    with pytest.raises(FileFormatError, match=r"camera 'cam02': the key file records no video"):
        Rig.from_key_rig(keys.rig.replaced("cam02", video=None))
    with pytest.raises(FileNotFoundError, match=r"camera 'cam02'"):
        Rig.from_key_rig(keys.rig.replaced("cam02", video={"path": str(tmp_path / "gone")}))
    keys.fps = 30.0
    with pytest.raises(FileFormatError, match=r"camera 'cam01': 25 frames/s, but the key file .*rig\.humocap\.json "
                                              r"has 30"):
        Rig.from_keys(keys, path)
    with pytest.raises(HumocapError, match="RigKeyframeSet"):
        Rig.from_keys(keyframes.load(Path(__file__).parent / "data" / "keys-v1.humocap.json"))
    with pytest.raises(HumocapError, match="'cam09' is not one"):
        Rig.from_key_rig(keys.rig, videos={"cam09": other})


def test_relative_video_paths_are_found_beside_the_key_file(tmp_path, monkeypatch):
    path, videos = rig_key_file(tmp_path)
    keys = keyframes.load(path)
    rel = keys.rig
    for n in rel.names:
        rel = rel.replaced(n, video={"path": n, "fingerprint": rel.videos[n]["fingerprint"]})
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)
    with Rig.from_key_rig(rel, root=tmp_path) as rig:
        assert rig.videos["cam01"].path == tmp_path / "cam01"
