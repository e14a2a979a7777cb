"""humocap.rig.Rig: cameras with their synchronised videos, offsets, and the checks."""

from __future__ import annotations

from pathlib import Path

import cv2  # writes the image folders (humocap[video])
import numpy as np
import pytest

from humocap import calibration
from humocap.camera import Camera
from humocap.errors import FileFormatError, HumocapError
from humocap.rig import Rig
from humocap.video import VideoSource

CLIP = Path("video/pose2sim_single_person")


def folder(tmp_path: Path, name: str, n: int, size=(64, 48), start: int = 0) -> Path:
    """An image folder whose frame k shows the number start + k (as its grey level)."""
    d = tmp_path / name
    d.mkdir()
    for k in range(n):
        cv2.imwrite(str(d / f"f{k:03d}.png"), np.full((size[1], size[0], 3), start + k, np.uint8))
    return d


def cams_for(names, size=(64, 48)) -> dict[str, Camera]:
    return {n: Camera(*size, 50.0).look_at([i, 1.0, 3.0], [0, 1, 0]) for i, n in enumerate(names)}


def test_offsets_line_the_clips_up(tmp_path):
    # camera b started 3 frames before camera a: its frame 3 is a's frame 0
    a, b = folder(tmp_path, "a", 10, start=100), folder(tmp_path, "b", 13, start=97)
    with Rig(cams_for("ab"), {"a": a, "b": b}, {"b": 3}) as rig:
        assert len(rig) == 10 and rig.names == ["a", "b"] and rig.fps == 25.0
        for i in (0, 4, 9):
            f = rig.frames(i)
            assert f["a"][0, 0, 0] == f["b"][0, 0, 0] == 100 + i
        assert rig.clip_frame("b", 2) == 5
        with pytest.raises(IndexError, match="10 frames"):
            rig.frame("a", 10)
        with pytest.raises(HumocapError, match="'c' is not one"):
            rig.frame("c", 0)


def test_clips_of_different_length_or_fps_are_named(tmp_path):
    a, b = folder(tmp_path, "a", 10), folder(tmp_path, "b", 12)
    with pytest.raises(FileFormatError, match=r"b, field 'b'.*camera 'b': 12 frames") as info:
        Rig(cams_for("ab"), {"a": a, "b": b})
    assert str(b) in str(info.value)
    with Rig(cams_for("ab"), {"a": a, "b": b}, strict=False) as rig:
        assert len(rig) == 10
    slow = VideoSource(b, fps=24.0)
    with pytest.raises(FileFormatError, match=r"camera 'b': 24 frames/s.*'a'.*25"):
        Rig(cams_for("ab"), {"a": VideoSource(a), "b": slow})
    with pytest.raises(FileFormatError, match=r"offset 20 is past"):
        Rig(cams_for("ab"), {"a": a, "b": b}, {"a": 20}, strict=False)


def test_sizes_and_cameras_are_checked(tmp_path):
    a, b = folder(tmp_path, "a", 5), folder(tmp_path, "b", 5, size=(60, 48))
    with pytest.raises(FileFormatError, match=r"camera 'b': mismatched image sizes: the video is 60x48"):
        Rig(cams_for("ab"), {"a": a, "b": b})
    with Rig(cams_for("ab"), {"a": a, "b": b}, fit="letterbox") as rig:
        assert rig.cameras["b"].size == (60, 48) and rig.cameras["a"] == cams_for("ab")["a"]
    with pytest.raises(HumocapError, match="no camera 'c'"):
        Rig(cams_for("ab"), {"a": a, "c": b})
    calibration.save(tmp_path / "ab.toml", cams_for("ab"))
    with pytest.raises(FileFormatError, match=r"ab\.toml.*camera 'c' is missing"):
        Rig(tmp_path / "ab.toml", {"a": a, "c": b})
    for bad, match in (({"a": -1}, "offsets"), ({"a": 1.0}, "offsets"), ({"z": 1}, "'z' is not one")):
        with pytest.raises(HumocapError, match=match):
            Rig(cams_for("ab"), {"a": a}, bad)
    with pytest.raises(HumocapError, match="fit"):
        Rig(cams_for("ab"), {"a": a}, fit="stretch")


def test_the_shared_four_camera_clip(shared_data):
    videos = {f"cam0{i}": shared_data / CLIP / f"cam0{i}.mp4" for i in range(1, 5)}
    with pytest.raises(FileFormatError, match=r"cam01\.mp4.*camera 'cam01': mismatched image sizes.*1080x1920"):
        Rig(shared_data / CLIP / "Calib.qca.txt", videos)
    with Rig(shared_data / CLIP / "Calib.qca.txt", videos, fit="letterbox") as rig:
        assert len(rig) == 100 and rig.fps == 60.0
        assert {n: c.size for n, c in rig.cameras.items()} == {
            "cam01": (1080, 1920), "cam02": (1080, 1920), "cam03": (1088, 1920), "cam04": (1088, 1920)}
        frames = rig.frames(50)
        assert {n: f.shape for n, f in frames.items()} == {n: (c.height, c.width, 3) for n, c in rig.cameras.items()}


def cap_heights(src: VideoSource) -> np.ndarray:
    """Per frame, the image row (v) of the centre of the person's teal swim cap."""
    v = np.full(len(src), np.nan)
    for i in range(len(src)):
        # the cap is in rows 250-900 of every view
        hsv = cv2.cvtColor(np.ascontiguousarray(src.frame(i)[250:900]), cv2.COLOR_RGB2HSV)
        mask = cv2.inRange(hsv, (85, 121, 91), (100, 255, 255))
        n, _, stats, centres = cv2.connectedComponentsWithStats(mask)
        if n > 1:
            v[i] = 250 + centres[1 + np.argmax(stats[1:, cv2.CC_STAT_AREA]), 1]
    return v


def best_lag(a: np.ndarray, b: np.ndarray, max_lag: int = 12) -> int:
    """The lag (frames) at which b's vertical speed best matches a's: b's frame i + lag is a's i."""
    da, db = np.gradient(a), np.gradient(b)
    score = [np.corrcoef(da[max(0, -k):len(da) - max(0, k)], db[max(0, k):len(db) - max(0, -k)])[0, 1]
             for k in range(-max_lag, max_lag + 1)]
    return int(np.argmax(score)) - max_lag


def test_the_shared_clips_start_together(shared_data):
    """The head's vertical speed (the cap's row, which every upright camera sees go up and
    down at the same moments) lines the four clips up at the same frame to within 2 frames
    (33 ms): measured lags -2 to +2 frames between pairs, with no consistent offset (the
    correlation at lag 0 is within 0.03 of the best).  So the clips need no offsets."""
    heights = {}
    for i in range(1, 5):
        with VideoSource(shared_data / CLIP / f"cam0{i}.mp4") as src:
            heights[i] = cap_heights(src)
    assert all(np.isfinite(h).all() for h in heights.values())
    lags = {(i, j): best_lag(heights[i], heights[j]) for i in range(1, 5) for j in range(i + 1, 5)}
    assert all(abs(lag) <= 2 for lag in lags.values()), lags
    # and the measure sees an offset: cam01 against itself 6 frames later
    assert best_lag(heights[1][6:], heights[1][:-6]) == 6
    assert best_lag(heights[3][:-4], heights[3][4:]) == -4


def test_views_pair_the_rig_cameras_with_targets_for_the_fit(tmp_path):
    a, b, c = (folder(tmp_path, n, 5) for n in "abc")
    cams = cams_for("abc")
    with Rig(cams, {"a": a, "b": b, "c": c}) as rig:
        t_a, t_c, w_c = {"l_wrist": (10.0, 20.0)}, {"l_knee": (30.0, 5.0)}, {"l_knee": 0.7}
        views = rig.views({"c": t_c, "a": t_a}, {"c": w_c})
        assert list(views) == ["a", "c"]                          # the rig's order, b left out
        assert views["a"] == (rig.cameras["a"], t_a) and views["c"] == (rig.cameras["c"], t_c, w_c)
        with pytest.raises(HumocapError, match=r"targets: 'z' is not one of the rig's cameras \(a, b, c\)"):
            rig.views({"z": t_a})
        with pytest.raises(HumocapError, match=r"weights: 'z' is not one"):
            rig.views({"a": t_a}, {"z": w_c})
        with pytest.raises(HumocapError, match="targets: expected a dict"):
            rig.views([t_a])
