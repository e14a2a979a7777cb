"""humocap.rig.estimate_offsets: the frame offsets of views, by motion cross-correlation.

Measured on the shared four-camera clip (BlazePose in every view, 100 frames at 60 fps,
``smooth=5``; cam01 the reference): lags cam02 −0.63, cam03 +2.42, cam04 +1.17 frames, with
correlations 0.11, 0.70, 0.69.  The head's height (the cap's row, tests/test_rig.py) puts
every pair within 2 frames, so the clips start together to within about 2 frames; cam02's
motion correlates weakly with the others' (its lag is right, its r is low: trust it less).
Cut k frames off the start of one view and its lag moves by exactly k (cam01 and cam03, k = 3
and 7; cam04 was off by one frame at k = 7 and cam02, whose correlation is weak, by 8 at k = 15).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from humocap.camera import Camera
from humocap.errors import HumocapError
from humocap.rig import Rig, estimate_offsets
from humocap.video import VideoSource

CLIP = Path("video/pose2sim_single_person")
NAMES = [f"cam0{i}" for i in range(1, 5)]


def bobbing(n: int, rng, points: int = 5) -> np.ndarray:
    """Image rows (n, points) of points that move up and down together (a body), each
    with its own amplitude, plus a slow drift."""
    t = np.arange(n, dtype=float)
    base = 40 * np.sin(t / 7.0) + 25 * np.sin(t / 2.9 + 1.0) + 10 * np.sin(t / 1.3)
    amp = rng.uniform(0.5, 1.5, points)
    return 500 + base[:, None] * amp + rng.uniform(-200, 200, points) + 0.05 * t[:, None]


def as_points(v: np.ndarray, vis: np.ndarray | None = None) -> np.ndarray:
    u = np.zeros_like(v)
    return np.stack([u, v] if vis is None else [u, v, vis], axis=-1)


# ----------------------------------------------------------------------------- synthetic
def test_known_shifts_scales_and_gaps_are_recovered(rng):
    rows = bobbing(160, rng)
    noisy = rows + rng.normal(0, 1.0, rows.shape)
    # a started 0, b 9 frames before a (9 extra at its start), c 4 frames after a
    a = noisy[20:140]
    b = 0.6 * noisy[11:150] + 30               # farther away: smaller, lower
    c = 1.8 * noisy[24:130]
    c[30:36] = np.nan                          # frames where c lost the person
    est = estimate_offsets({"a": as_points(a), "b": as_points(b), "c": as_points(c)})
    assert est.lags == {"a": 0.0, "b": 9.0, "c": -4.0}
    assert est.offsets == {"a": 4, "b": 13, "c": 0}          # a's frame 0 is b's 9 and c's -4
    assert est.reference == "a" and min(est.correlation.values()) > 0.9
    assert "offset 13" in str(est)
    # another reference gives the same offsets
    assert estimate_offsets({"a": as_points(a), "b": as_points(b), "c": as_points(c)}, reference="c").offsets \
        == est.offsets


def test_low_visibility_points_are_left_out(rng):
    rows = bobbing(120, rng)
    a, b = rows[5:], rows[:-5].copy()
    vis = np.ones_like(b)
    b[:, 0] = rng.uniform(0, 1000, len(b))     # a point that jumps about...
    vis[:, 0] = 0.1                            # ...and says it is not seen
    est = estimate_offsets({"a": as_points(a, np.ones_like(a)), "b": as_points(b, vis)})
    assert est.lags["b"] == 5.0                # b's frame t + 5 is a's t


def test_subframe_lags(rng):
    t = np.arange(200, dtype=float)

    def row(s):
        return 400 + 50 * np.sin((t + s) / 8.0) + 20 * np.sin((t + s) / 3.1)

    est = estimate_offsets({"a": as_points(row(0.0)[:, None]), "b": as_points(row(-3.4)[:, None])},
                           subframe=True, smooth=1)
    assert est.lags["b"] == pytest.approx(3.4, abs=0.15) and est.offsets == {"a": 0, "b": 3}


def test_bad_input_is_named(rng):
    rows = as_points(bobbing(60, rng))
    cases = [
        (dict(points={"a": rows}), "at least two"),
        (dict(points={"a": rows, "b": rows[..., :1]}), r"points\['b'\]: expected shape"),
        (dict(points={"a": rows, "b": "x"}), r"points\['b'\]: expected"),
        (dict(points={"a": rows, "b": rows[:, :3]}), r"points\['b'\]: 3 points a frame"),
        (dict(points={"a": rows, "b": np.full_like(rows, np.nan)}), r"points\['b'\]: fewer than 3"),
        (dict(points={"a": rows, "b": as_points(np.full((60, 5), 3.0))}), r"points\['b'\]: the points do not move"),
        (dict(points={"a": rows, "b": rows}, reference="z"), "reference"),
        (dict(points={"a": rows, "b": rows}, max_lag=0), "max_lag"),
        (dict(points={"a": rows, "b": rows}, max_lag=70), "max_lag: 70"),
        (dict(points={"a": rows, "b": rows}, smooth=4), "smooth"),
        (dict(points={"a": rows, "b": rows}, min_visibility=2), "min_visibility"),
    ]
    for kwargs, match in cases:
        with pytest.raises(HumocapError, match=match):
            estimate_offsets(**kwargs)


def test_the_rig_adds_what_it_finds_to_its_own_offsets(tmp_path, rng):
    import cv2  # writes the image folders (humocap[video])

    for name, n in (("a", 12), ("b", 12)):
        (tmp_path / name).mkdir()
        for k in range(n):
            cv2.imwrite(str(tmp_path / name / f"f{k:03d}.png"), np.zeros((8, 8, 3), np.uint8))
    cams = {n: Camera(8, 8, 10.0) for n in "ab"}
    rows = bobbing(40, rng)
    with Rig(cams, {"a": tmp_path / "a", "b": tmp_path / "b"}, {"a": 2}, strict=False) as rig:
        est = rig.estimate_offsets({"a": as_points(rows[3:33]), "b": as_points(rows[:30])})
        assert est.lags["b"] == 3.0 and est.offsets == {"a": 0, "b": 1}     # a: 2 + 0, b: 0 + 3, less 2
        with pytest.raises(HumocapError, match="'z' is not one"):
            rig.estimate_offsets({"a": rows, "z": rows})


# ----------------------------------------------------------------------------- the real clip
def cap_rows(src: VideoSource) -> np.ndarray:
    """The head's image row per frame (the teal swim cap's centre; as tests/test_rig.py)."""
    from test_rig import cap_heights
    return cap_heights(src)


def test_the_shared_clip_by_the_heads_height(shared_data):
    """Without the detector: the cap's row as the one point of each view."""
    rows = {}
    for n in NAMES:
        with VideoSource(shared_data / CLIP / f"{n}.mp4") as src:
            rows[n] = as_points(cap_rows(src)[:, None])
    est = estimate_offsets(rows)
    assert all(abs(lag) <= 2 for lag in est.lags.values()), est
    assert max(est.offsets.values()) <= 4


@pytest.fixture(scope="module")
def detections(shared_data, tmp_path_factory):
    return clip_detections(shared_data, tmp_path_factory)


def clip_detections(shared_data, tmp_path_factory) -> dict[str, np.ndarray]:
    """BlazePose in every view (100, 33, 3), once per session (as tests/test_multiview_data.py,
    the same cache file in the session's tmp folder)."""
    cache = tmp_path_factory.getbasetemp() / "pose2sim_single_person_blazepose.npz"
    if not cache.exists():
        videos = {n: shared_data / CLIP / f"{n}.mp4" for n in NAMES}
        with Rig(shared_data / CLIP / "Calib.qca.txt", videos, fit="letterbox") as rig:
            np.savez(cache, **rig.track())
    with np.load(cache, allow_pickle=False) as data:
        return {n: data[n] for n in NAMES}


def test_the_shared_clip_starts_together_by_its_detections(detections):
    est = estimate_offsets(detections, subframe=True)
    assert all(abs(lag) <= 3 for lag in est.lags.values()), est
    assert est.correlation["cam03"] > 0.5 and est.correlation["cam04"] > 0.5, est
    assert max(est.offsets.values()) <= 3


@pytest.mark.parametrize("view", ["cam01", "cam03"])
@pytest.mark.parametrize("k", [3, 7])
def test_one_view_cut_by_k_frames_moves_its_lag_by_k(detections, view, k):
    before = estimate_offsets(detections)
    cut = dict(detections)
    cut[view] = detections[view][k:]           # that camera started k frames later
    after = estimate_offsets(cut)
    moved = {n: after.lags[n] - before.lags[n] for n in NAMES}
    if view == "cam01":                        # the reference: the others move by +k
        assert moved["cam03"] == k and moved["cam04"] == k, moved
    else:
        assert moved[view] == -k and moved["cam04"] == 0, moved
