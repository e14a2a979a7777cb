"""humocap.flow: camera and body motion from optical flow, and candidate key frames.

The decisions (humocap.flow.suggest) are also tested alone, on profiles made of numbers
whose candidates are worked out by hand below.

Synthetic clips (written with humocap.video.write_video) have a known truth: a textured
square that is still, moves, then stops; a pan of the whole picture; a zoom and a roll.
The demo clip's truth (demo_truth) gives its camera shake exactly.  Real footage comes
from ../shared/data (MANIFEST.md): the OpenPose street clip, a hand-held camera.
"""

from __future__ import annotations

import itertools
import json
import re
import subprocess
import sys
import time
from pathlib import Path

import cv2
import numpy as np
import pytest

from humocap.errors import HumocapError
from humocap.flow import (
    KIND_COLOURS,
    KINDS,
    KeyCandidate,
    MotionProfile,
    contact_sheet,
    contact_sheet_png,
    find_video_keys,
    motion_profile,
    suggest_video_keys,
    thumbnails,
)
from humocap.flow.suggest import DEFAULTS, decision_signals
from humocap.video import VideoSource, write_video

DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data"
W, H, FPS, N = 640, 360, 25.0, 90          # synthetic clips; analysed at 320x180
STILL_UNTIL, MOVE_UNTIL = 30, 60            # the square: still 0..30, moves, still 60..
PAN_FROM, PAN_UNTIL, PAN_PX = 30, 70, 5     # the pan: 5 px/frame from frame 30 to 70
TOL = 3                                     # frames


def real_video(name: str) -> Path:
    path = DATA / "video" / name
    if not path.is_file():
        pytest.fail(f"real test data missing: {path} (the tests need ../shared/data beside "
                    "the repository; CI provides it)")
    return path


def texture(h: int, w: int, seed: int) -> np.ndarray:
    """Smooth random texture at three scales (something for optical flow everywhere)."""
    rng = np.random.default_rng(seed)
    t = np.zeros((h, w, 3), np.float32)
    for s in (2, 6, 18):
        n = rng.random((h // s + 2, w // s + 2, 3)).astype(np.float32)
        t += cv2.resize(n, ((w // s + 2) * s, (h // s + 2) * s),
                        interpolation=cv2.INTER_CUBIC)[:h, :w]
    t = (t - t.min()) / (t.max() - t.min()) * 200 + 25
    return t.astype(np.uint8)


BACKGROUND = texture(H, W + PAN_PX * (PAN_UNTIL - PAN_FROM) + 8, seed=1)
SQUARE = texture(60, 60, seed=5)
SQUARE[::10] = 255
SQUARE[:, ::10] = 0


def square_x(i: int) -> int:
    return 100 + 4 * int(np.clip(i - STILL_UNTIL, 0, MOVE_UNTIL - STILL_UNTIL))


def square_frames(noise: float = 0.0, move: bool = True):
    rng = np.random.default_rng(3)
    for i in range(N):
        f = BACKGROUND[:, :W].copy()
        x = square_x(i) if move else square_x(0)
        f[150:210, x:x + 60] = SQUARE
        if noise:
            f = np.clip(f + rng.normal(0, noise, f.shape), 0, 255).astype(np.uint8)
        yield f


def pan_frames():
    for i in range(N):
        o = PAN_PX * int(np.clip(i - PAN_FROM, 0, PAN_UNTIL - PAN_FROM))
        yield BACKGROUND[:, o:o + W].copy()


def warp_frames(kind: str, n: int = 40, start: int = 15):
    """A zoom in (1%/frame) or a clockwise roll (0.5 deg/frame) from frame `start`."""
    base = BACKGROUND[:, :W]
    for i in range(n):
        k = max(0, i - start)
        angle, scale = (0.0, 1.01 ** k) if kind == "zoom" else (-0.5 * k, 1.0)
        m = cv2.getRotationMatrix2D(((W - 1) / 2, (H - 1) / 2), angle, scale)
        yield cv2.warpAffine(base, m, (W, H), flags=cv2.INTER_LINEAR,
                             borderMode=cv2.BORDER_REFLECT)


@pytest.fixture(scope="module")
def clips(tmp_path_factory) -> dict[str, Path]:
    d = tmp_path_factory.mktemp("flow")
    out = {}
    for name, frames in (("square", square_frames()), ("pan", pan_frames()),
                         ("still_noisy", square_frames(noise=4.0, move=False)),
                         ("zoom", warp_frames("zoom")), ("roll", warp_frames("roll"))):
        out[name] = d / f"{name}.mp4"
        write_video(out[name], frames, FPS)
    return out


@pytest.fixture(scope="module")
def profiles(clips) -> dict[str, MotionProfile]:
    return {name: motion_profile(path) for name, path in clips.items()}


def kinds_at(keys: list[KeyCandidate], kind: str) -> list[int]:
    return [k.frame for k in keys if k.kind == kind]


def check_list(keys: list[KeyCandidate], n_frames: int, fps: float, min_gap_s: float = 0.3):
    frames = [k.frame for k in keys]
    assert frames == sorted(frames) and len(set(frames)) == len(frames)
    assert frames[0] == 0 and keys[0].kind == "first"
    assert frames[-1] == n_frames - 1 and keys[-1].kind == "last"
    assert all(k.kind in KINDS for k in keys)
    assert all(0 <= k.score <= 1 and k.reason for k in keys)
    assert all(isinstance(k.frame, int) for k in keys)
    gaps = np.diff(frames)
    assert np.all(gaps >= min_gap_s * fps - 1e-9), gaps


# ----------------------------------------------------------------------------- synthetic
def test_profile_shape_units_and_still_camera(profiles):
    p = profiles["square"]
    assert p.fps == FPS and p.n_frames == N and p.video_size == (W, H)
    assert p.size == (320, 180) and p.step == 1
    assert np.array_equal(p.frames, np.arange(N))
    assert np.allclose(p.times, np.arange(N) / FPS)
    for a in (p.camera_rotation, p.camera_zoom, p.camera_speed, p.camera_inliers,
              p.body_speed, p.body_area, p.noise):
        assert a.shape == (N,) and np.all(np.isfinite(a)) and not a.flags.writeable
    assert p.camera_shift.shape == (N, 2)
    assert p.camera_speed.max() < 2.0            # px/s: the camera never moves
    # the square moves 4 px/frame at 640 wide = 2 px/frame at 320 = 50 px/s
    moving = p.body_speed[STILL_UNTIL + 2:MOVE_UNTIL - 1]
    assert np.all(np.abs(moving - 50) < 10), moving
    still = np.r_[p.body_speed[1:STILL_UNTIL], p.body_speed[MOVE_UNTIL + 1:]]
    assert still.max() < 3.0
    assert 0.005 < np.median(p.body_area[STILL_UNTIL + 2:MOVE_UNTIL - 1]) < 0.1
    assert "MotionProfile(90 of 90 frames" in repr(p)


def test_square_still_moves_stops(profiles):
    keys = suggest_video_keys(profiles["square"])
    check_list(keys, N, FPS)
    starts, stops = kinds_at(keys, "motion_start"), kinds_at(keys, "motion_stop")
    assert len(starts) == 1 and abs(starts[0] - STILL_UNTIL) <= TOL, keys
    assert len(stops) == 1 and abs(stops[0] - MOVE_UNTIL) <= TOL, keys
    assert not [k for k in keys if k.kind.startswith("camera")]
    assert not kinds_at(keys, "extreme")         # a constant speed has no turning point
    assert [k.kind for k in keys] == ["first", "motion_start", "motion_stop", "last"]
    start = next(k for k in keys if k.kind == "motion_start")
    assert start.score > 0.5 and "px/s" in start.reason
    assert "body still" in keys[0].reason and "camera still" in keys[0].reason


def test_pan_is_camera_motion_not_body_motion(profiles):
    p = profiles["pan"]
    keys = suggest_video_keys(p)
    check_list(keys, N, FPS)
    starts, stops = kinds_at(keys, "camera_start"), kinds_at(keys, "camera_stop")
    assert len(starts) == 1 and abs(starts[0] - PAN_FROM) <= TOL, keys
    assert len(stops) == 1 and abs(stops[0] - PAN_UNTIL) <= TOL, keys
    assert not [k for k in keys if k.kind.startswith("motion")], keys
    # content moves left by 5 px/frame at 640 = 2.5 px/frame at 320 = 62.5 px/s
    during = slice(PAN_FROM + 2, PAN_UNTIL - 1)
    assert np.allclose(p.camera_shift[during, 0], -62.5, atol=2.0)
    assert np.allclose(p.camera_shift[during, 1], 0.0, atol=1.0)
    assert np.allclose(p.camera_speed[during], 62.5, atol=2.0)
    assert np.abs(p.camera_rotation[during]).max() < 0.01
    assert np.abs(p.camera_zoom[during]).max() < 0.01
    assert p.body_speed.max() < 5.0              # the pan is removed: nothing else moves
    assert "pan right" in next(k for k in keys if k.kind == "camera_start").reason


@pytest.mark.parametrize("kind", ["zoom", "roll"])
def test_zoom_and_roll_are_camera_motion(profiles, kind):
    p = profiles[kind]
    keys = suggest_video_keys(p)
    assert [k.kind for k in keys] == ["first", "camera_start", "last"], keys
    assert abs(kinds_at(keys, "camera_start")[0] - 15) <= TOL
    during = slice(18, 39)
    if kind == "zoom":   # 1% per frame: d log(scale)/dt = 25 * log(1.01) = 0.249 /s
        assert np.allclose(p.camera_zoom[during], 25 * np.log(1.01), rtol=0.1)
        assert "zoom in" in keys[1].reason
    else:                # clockwise on the screen, 0.5 deg per frame = 0.218 rad/s
        assert np.allclose(p.camera_rotation[during], np.radians(0.5) * 25, rtol=0.1)
        assert "roll" in keys[1].reason
    assert not [k for k in keys if k.kind.startswith("motion")]


def test_still_noisy_clip_has_only_its_ends(profiles):
    """Sensor noise (sigma 4 grey levels per frame) on a still scene is not motion."""
    p = profiles["still_noisy"]
    assert [k.kind for k in suggest_video_keys(p)] == ["first", "last"]
    assert p.noise.max() > 0.5  # the noise is there, and measured


def test_step_two_is_within_a_step(clips):
    p = motion_profile(clips["square"], step=2)
    assert p.step == 2 and p.frames[-1] == N - 1 and len(p.frames) == 46
    keys = suggest_video_keys(p)
    assert abs(kinds_at(keys, "motion_start")[0] - STILL_UNTIL) <= TOL + 1
    assert abs(kinds_at(keys, "motion_stop")[0] - MOVE_UNTIL) <= TOL + 1
    # speeds are per second whatever the step
    assert abs(np.median(p.body_speed[18:29]) - 50) < 10


def test_thresholds_are_the_knobs(profiles):
    p = profiles["square"]
    # a threshold above the square's 50 px/s: nothing moves
    assert [k.kind for k in suggest_video_keys(p, motion_on=80)] == ["first", "last"]
    # the pan at 62.5 px/s is not a camera move for a 100 px/s threshold
    assert [k.kind for k in suggest_video_keys(profiles["pan"], camera_on=100)] == \
        ["first", "last"]
    # a huge gap keeps the two ends only, and says what they stand for
    keys = suggest_video_keys(p, min_gap_s=10)
    assert [k.frame for k in keys] == [0, N - 1]
    assert "also near" in keys[0].reason + keys[1].reason


def test_progress_and_paths(clips):
    calls = []
    p = motion_profile(str(clips["pan"]), step=3, max_width=160,
                       progress=lambda d, t: calls.append((d, t)))
    assert p.size == (160, 90)
    assert calls[0] == (0, 31) and calls[-1] == (31, 31)
    assert all(a[0] <= b[0] for a, b in itertools.pairwise(calls))
    # a VideoSource is read, not closed
    with VideoSource(clips["pan"]) as src:
        motion_profile(src, max_width=64)
        assert src.frame(3).shape == (H, W, 3)


def test_never_scales_up(tmp_path):
    path = tmp_path / "small.avi"
    write_video(path, (texture(48, 64, seed=i) for i in range(4)), 10)
    p = motion_profile(path)
    assert p.size == (64, 48)


def test_one_and_two_frame_videos(tmp_path):
    for n in (1, 2):
        folder = tmp_path / f"f{n}"
        folder.mkdir()
        for i in range(n):
            cv2.imwrite(str(folder / f"{i}.png"), texture(60, 80, seed=i))
        p = motion_profile(folder)
        assert len(p.frames) == n and p.body_speed.shape == (n,)
        keys = suggest_video_keys(p)
        assert [k.frame for k in keys] == list(range(n))
        assert keys[0].kind == "first" and (n == 1 or keys[1].kind == "last")


def test_bad_arguments(profiles, clips):
    for kw in ({"step": 0}, {"step": 1.5}, {"max_width": 8}, {"progress": 3}):
        with pytest.raises(HumocapError):
            motion_profile(clips["pan"], **kw)
    p = profiles["pan"]
    for kw in ({"min_gap_s": -1}, {"motion_on": float("nan")}, {"off_ratio": 0},
               {"off_ratio": 1.5}, {"extreme_ratio": 2}, {"camera_on": "fast"}):
        with pytest.raises(HumocapError):
            suggest_video_keys(p, **kw)
    with pytest.raises(HumocapError):
        suggest_video_keys("not a profile")
    with pytest.raises(TypeError):
        suggest_video_keys(p, nonsense=1)
    with pytest.raises(FileNotFoundError):
        motion_profile(clips["pan"].with_name("missing.mp4"))


def made_profile(body, noise=None, shift=None, fps=25.0) -> MotionProfile:
    """A MotionProfile with given signals (px/s), to test the decisions alone."""
    body = np.asarray(body, float)
    n = len(body)
    zeros = np.zeros(n)
    return MotionProfile(
        frames=np.arange(n), fps=fps, n_frames=n, size=(320, 180), video_size=(640, 360),
        camera_shift=np.zeros((n, 2)) if shift is None else np.asarray(shift, float),
        camera_rotation=zeros, camera_zoom=zeros, camera_speed=zeros if shift is None
        else np.linalg.norm(shift, axis=1), camera_inliers=zeros + 1, body_speed=body,
        body_area=zeros, noise=np.full(n, 0.5) if noise is None else np.asarray(noise, float),
        seconds=0.0)


def test_extreme_is_the_turning_point():
    # a movement that slows to 10 px/s at frame 50 between two peaks of 80 px/s
    t = np.arange(100)
    body = np.where((t > 20) & (t < 80), 80 * np.abs(np.sin(np.pi * (t - 20) / 60 * 2)), 0.5)
    body[48:53] = np.maximum(body[48:53], 10)
    keys = suggest_video_keys(made_profile(body))
    assert [k.kind for k in keys] == ["first", "motion_start", "extreme", "motion_stop",
                                      "last"], keys
    extreme = keys[2]
    assert abs(extreme.frame - 50) <= 1 and extreme.score > 0.8
    assert abs(keys[1].frame - 20) <= TOL and abs(keys[3].frame - 80) <= TOL
    assert not [k for k in suggest_video_keys(made_profile(body), extremes=False)
                if k.kind == "extreme"]


def test_edge_hidden_by_noise_says_so():
    # the body "starts" at 40 right after a burst of flow noise (a whip pan, blur)
    body = np.r_[np.full(40, 30.0), np.full(60, 60.0)]
    noise = np.r_[np.full(38, 25.0), np.full(62, 2.0)]
    keys = suggest_video_keys(made_profile(body, noise))
    start = next(k for k in keys if k.kind == "motion_start")
    assert "noisy" in start.reason and start.score < 0.5
    clean = suggest_video_keys(made_profile(np.r_[np.full(40, 1.0), np.full(60, 60.0)]))
    start = next(k for k in clean if k.kind == "motion_start")
    assert "noisy" not in start.reason and abs(start.frame - 39) <= 1


def test_camera_jitter_is_not_drift():
    # hand-held bob: +-40 px/s at 2.5 Hz cancels out; a 30 px/s pan does not
    t = np.arange(200) / 25.0
    shift = np.zeros((200, 2))
    shift[:, 0] = 40 * np.sin(2 * np.pi * 2.5 * t)
    keys = suggest_video_keys(made_profile(np.ones(200), shift=shift))
    assert [k.kind for k in keys] == ["first", "last"]
    shift[100:, 1] += 30
    keys = suggest_video_keys(made_profile(np.ones(200), shift=shift))
    assert [k.kind for k in keys] == ["first", "camera_start", "last"]
    assert abs(keys[1].frame - 99) <= 5 and "tilt up" in keys[1].reason


# ----------------------------------------------------------------------------- decisions alone
# Profiles made of numbers (25 fps, noise 0.5 px/s), with the candidates worked out by hand
# from the rules in humocap.flow.suggest:
#
# * the body threshold is max(motion_on, 3 x noise) = max(12, 1.5) = 12 px/s, the off level
#   half of it, 6 px/s;
# * the body speed is smoothed by a Gaussian of sigma 0.06 s = 1.5 entries: a step from 0.5 to
#   v at entry s reads 0.5 + (v - 0.5) Phi((k - s + 0.5) / 1.5), so it passes 6 px/s about 2
#   entries early (v = 60: Phi >= 5.5 / 59.5 at k >= s - 2.49, i.e. k = s - 2; v = 90: at
#   k >= s - 2.81) and as late after a fall; a segment's edges then move inwards, by at most
#   3 entries, to where the unsmoothed speed itself passes 6 px/s: exactly s and the last
#   moving entry e;
# * entry k is the motion from frame k - 1 to frame k, so a movement on entries s..e starts
#   after frame s - 1 (the last still frame) and stops at frame e (the first still one);
# * the score of a start or stop is 1 - threshold / peak.
def boxes_of(n: int, *moves: tuple[int, int, float]) -> np.ndarray:
    """Body speed 0.5 px/s, and v px/s on entries s..e (inclusive) for each (s, e, v)."""
    body = np.full(n, 0.5)
    for s, e, v in moves:
        body[s:e + 1] = v
    return body


def test_the_suggest_module_needs_neither_opencv_nor_the_video_code():
    code = ("import sys, humocap.flow.suggest, humocap.flow.types; "
            "print('cv2' in sys.modules, 'humocap.video' in sys.modules, "
            "'humocap.flow.measure' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["False", "False", "False"]


def test_one_movement_by_hand():
    """Moving at 60 px/s on entries 30..59: still up to frame 29, still again from frame 59."""
    keys = suggest_video_keys(made_profile(boxes_of(90, (30, 59, 60.0))))
    assert [(k.frame, k.kind) for k in keys] == [(0, "first"), (29, "motion_start"),
                                                  (59, "motion_stop"), (89, "last")]
    assert keys[1].score == pytest.approx(1 - 12 / 60, abs=1e-6)
    assert keys[2].score == pytest.approx(1 - 12 / 60, abs=1e-6)
    assert "peaks at 60 px/s (threshold 12)" in keys[1].reason
    assert "after 1.16 s" in keys[1].reason and "at 2.36 s" in keys[2].reason   # 29/25, 59/25
    assert "body still" in keys[0].reason and "body still" in keys[-1].reason
    sig = decision_signals(made_profile(boxes_of(90, (30, 59, 60.0))))
    assert [seg[:2] for seg in sig.body_segments] == [(30, 59)]
    assert sig.camera_segments == []
    np.testing.assert_allclose(sig.body_on, 12.0)


def test_a_noisy_flow_raises_the_threshold_by_hand():
    """Noise 5 px/s: the threshold is 3 x 5 = 15 px/s, so a 14 px/s movement is not one
    (it is one at the default noise, where the threshold is 12)."""
    body = boxes_of(90, (30, 59, 14.0))
    assert [k.kind for k in suggest_video_keys(made_profile(body, noise=np.full(90, 5.0)))] == \
        ["first", "last"]
    np.testing.assert_allclose(decision_signals(made_profile(body, noise=np.full(90, 5.0))).body_on,
                               15.0)
    assert [k.kind for k in suggest_video_keys(made_profile(body))] == \
        ["first", "motion_start", "motion_stop", "last"]


def test_close_candidates_merge_into_the_stronger_by_hand():
    """60 px/s on entries 30..59, 90 px/s on 72..99, 130 entries.  The candidates are frames
    0, 29 (start, score 0.8), 59 (stop, 0.8), 71 (start, 1 - 12/90), 99 (stop, 1 - 12/90)
    and 129.  With min_gap_s = 0.6 (15 frames) only 59 and 71 are too close: both are starts
    and stops (priority 2) and 71 scores higher, so 71 stays and names 59."""
    body = boxes_of(130, (30, 59, 60.0), (72, 99, 90.0))
    expected = [(0, "first"), (29, "motion_start"), (59, "motion_stop"), (71, "motion_start"),
                (99, "motion_stop"), (129, "last")]
    assert [(k.frame, k.kind) for k in suggest_video_keys(made_profile(body))] == expected
    keys = suggest_video_keys(made_profile(body), min_gap_s=0.6)
    del expected[2]
    assert [(k.frame, k.kind) for k in keys] == expected
    assert keys[2].score == pytest.approx(1 - 12 / 90, abs=1e-6)
    assert keys[2].reason.endswith("[also near: motion_stop at 59]")
    assert "also near" not in keys[1].reason + keys[3].reason


def test_a_pause_shorter_than_min_still_does_not_split_a_movement_by_hand():
    """60 px/s on entries 30..49 and 58..70, 100 entries.  The smoothed speed is below the
    off level (6 px/s) on the 4 entries 52..55 only (entry 51 reads 0.5 + 59.5 Phi(-1) = 9.9,
    entry 52 0.5 + 59.5 Phi(-1.67) = 3.3), fewer than min_still_s = 0.2 s = 5 entries: one
    movement, from frame 29 to 70, which slows down to 0.5 + 59.5 (Phi(-2.33) + Phi(-3)) =
    1.2 px/s at entry 53 (the speed at a frame is the mean of the entries either side, so
    the slowest frame is 53, between the two equally slow entries 53 and 54): an extreme of
    score 1 - 1.2 / 60.  With min_still_s = 0 the pause splits it: a stop at frame 49 (the
    last moving entry) and a start after frame 57, 8 frames apart (min_gap 7.5)."""
    body = boxes_of(100, (30, 49, 60.0), (58, 70, 60.0))
    keys = suggest_video_keys(made_profile(body))
    assert [(k.frame, k.kind) for k in keys] == \
        [(0, "first"), (29, "motion_start"), (53, "extreme"), (70, "motion_stop"), (99, "last")]
    assert keys[2].score == pytest.approx(1 - 1.165 / 60, abs=0.005)
    keys = suggest_video_keys(made_profile(body), min_still_s=0, extremes=False)
    assert [(k.frame, k.kind) for k in keys] == \
        [(0, "first"), (29, "motion_start"), (49, "motion_stop"), (57, "motion_start"),
         (70, "motion_stop"), (99, "last")]


def test_a_pan_by_hand():
    """The picture moves left at 40 px/s on entries 50..99 of 150: a pan right.  The drift is
    the shift smoothed over sigma 0.15 s = 3.75 entries (above the 10 px/s off level from
    about entry 47 to 102), its edges moved in (by at most 8 entries) to where the camera speed
    itself passes 10 px/s: 50 and 99.  Score 1 - 20 / 40."""
    shift = np.zeros((150, 2))
    shift[50:100, 0] = -40.0
    keys = suggest_video_keys(made_profile(np.ones(150), shift=shift))
    assert [(k.frame, k.kind) for k in keys] == [(0, "first"), (49, "camera_start"),
                                                  (99, "camera_stop"), (149, "last")]
    assert all("pan right" in k.reason for k in keys[1:3])
    assert keys[1].score == pytest.approx(0.5, abs=1e-6)
    assert "camera still" in keys[0].reason


def test_decision_signals_refuses_what_it_does_not_know():
    p = made_profile(np.ones(20))
    assert set(DEFAULTS) == {"motion_on", "noise_factor", "camera_on", "off_ratio", "smooth_s",
                             "camera_smooth_s", "min_move_s", "min_still_s"}
    with pytest.raises(HumocapError, match="motion_onn"):
        decision_signals(p, motion_onn=3)
    with pytest.raises(HumocapError, match="smooth_s: expected a number >= 0"):
        decision_signals(p, smooth_s=-1)
    with pytest.raises(HumocapError, match="profile: expected a MotionProfile"):
        decision_signals(np.ones(20))


# ----------------------------------------------------------------------------- pictures
def test_thumbnails_keep_order_and_aspect(clips):
    with VideoSource(clips["square"]) as src:
        thumbs = thumbnails(src, [50, 3, 50, 0], width=160)
        assert [t.shape for t in thumbs] == [(90, 160, 3)] * 4
        assert all(t.dtype == np.uint8 and t.flags.writeable for t in thumbs)
        assert np.array_equal(thumbs[0], thumbs[2])
        small = cv2.resize(src.frame(3), (160, 90), interpolation=cv2.INTER_AREA)
        assert np.array_equal(thumbs[1], small)
    with pytest.raises(HumocapError):
        thumbnails(clips["square"], [0], width=2)


def test_contact_sheet_labels_and_colours(profiles, clips):
    keys = suggest_video_keys(profiles["square"])
    sheet = contact_sheet(clips["square"], keys, columns=3)
    # 4 cells of (160 + 6) x (90 + 6 + 30) in 2 rows of 3, with 6 px padding
    assert sheet.shape == (6 + 2 * (126 + 6), 6 + 3 * (166 + 6), 3)
    assert sheet.dtype == np.uint8
    # the frame of the second cell is the motion_start colour
    assert tuple(sheet[6 + 1, 6 + 172 + 80]) == KIND_COLOURS["motion_start"]
    # labels are drawn: the label strip under a thumbnail is not blank
    strip = sheet[6 + 96:6 + 126, 6:6 + 166]
    assert (strip < 128).any()
    plain = contact_sheet(clips["square"], [0, 10])
    assert plain.shape[1] == 6 + 2 * (166 + 6)
    with pytest.raises(HumocapError):
        contact_sheet(clips["square"], [])


def test_contact_sheet_png_is_the_sheet(clips):
    png = contact_sheet_png(clips["square"], [0, 10], columns=2)
    assert png[:4] == b"\x89PNG"
    decoded = cv2.cvtColor(cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_COLOR),
                           cv2.COLOR_BGR2RGB)
    assert np.array_equal(decoded, contact_sheet(clips["square"], [0, 10], columns=2))


def test_plot_profile(profiles):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from humocap.plots import plot_profile

    p = profiles["square"]
    keys = suggest_video_keys(p)
    fig = plot_profile(p, keys, motion_on=20)
    body, camera = fig.axes
    lines = {line.get_label(): line for line in body.lines}
    # the threshold drawn is the one decided on: max(motion_on, 3 x smoothed noise)
    sig = decision_signals(p, motion_on=20)
    np.testing.assert_array_equal(lines["threshold"].get_ydata(), sig.body_on)
    assert np.all(sig.body_on >= 20)
    # one vertical line per candidate in each panel, at its frame
    verticals = [line.get_xdata()[0] for line in camera.lines if line.get_label().startswith("_")]
    assert sorted(verticals) == [k.frame for k in keys]
    plt.close(fig)
    with pytest.raises(HumocapError, match="wrong"):
        plot_profile(p, wrong=1)
    with pytest.raises(HumocapError, match="off_ratio"):
        plot_profile(p, off_ratio=2)
    # the old name still works for one release, with a warning
    import humocap.flow
    with pytest.warns(DeprecationWarning, match="humocap.plots.plot_profile"):
        assert humocap.flow.plot_profile is plot_profile


def crowd_frames():
    """The square's clip with a second square swaying below it all the time."""
    for i, f in enumerate(square_frames()):
        x = 420 + round(50 * np.sin(2 * np.pi * i / 30))
        f[270:330, x:x + 60] = SQUARE[::-1]
        yield f


def test_a_subject_box_keeps_other_movers_out_of_the_body_motion(tmp_path):
    path = tmp_path / "crowd.mp4"
    write_video(path, crowd_frames(), FPS)
    whole, _ = find_video_keys(path)
    # the swaying square keeps the whole frame moving: the subject's start and stop are lost
    assert not any(k.kind == "motion_start" and abs(k.frame - STILL_UNTIL) <= TOL for k in whole)
    boxes = np.tile([90.0, 140.0, 290.0, 220.0], (N, 1))        # around the square's path
    boxes[:5] = np.nan                                           # unknown there: whole frame
    keys, profile = find_video_keys(path, subject=boxes)
    starts = [k.frame for k in keys if k.kind == "motion_start"]
    stops = [k.frame for k in keys if k.kind == "motion_stop"]
    assert len(starts) == 1 and abs(starts[0] - STILL_UNTIL) <= TOL, keys
    assert len(stops) == 1 and abs(stops[0] - MOVE_UNTIL) <= TOL, keys
    assert profile.on_subject.tolist() == [k >= 6 for k in range(N)]
    assert motion_profile(path, step=3).on_subject is None
    with pytest.raises(HumocapError, match=r"subject: expected \(90, 4\)"):
        motion_profile(path, subject=boxes[:10])
    boxes[40, 2] = 10
    with pytest.raises(HumocapError, match="subject: frame 40: box .* is empty"):
        motion_profile(path, subject=boxes)


def test_the_editor_lists_the_video_key_candidates_to_jump_to(clips, tmp_path):
    from humocap.widgets import PoseEditor
    expected, _ = find_video_keys(clips["square"])
    editor = PoseEditor(clips["square"], tmp_path / "square.humocap.json")
    try:
        assert editor.video_keys is None
        editor.buttons["find_keys"].click()                  # runs in the background
        editor.wait()
        assert editor.video_keys == expected
        assert "4 suggested key frames" in editor.status.value
        labels = [label for label, _ in editor.jump.options]
        assert [label.split(" · ")[-1] for label in labels] == ["first", "motion start", "motion stop",
                                                                 "last"]
        editor.jump.value = editor.jump.options[2][1]
        assert editor.session.frame == expected[2].frame
        editor.buttons["set_key"].click()
        editor.wait()
        assert editor.jump.options[2][0].endswith("motion stop · keyed")
        assert editor.jump.value is None and editor.session.frame == expected[2].frame
        with pytest.raises(HumocapError, match="motion_onn"):
            editor.find_video_keys(motion_onn=3)             # a misspelt threshold: at once
        with pytest.raises(HumocapError, match="min_gap_s"):
            editor.find_video_keys(wait=True, min_gap_s=-1)  # refused in the thread, raised here
        assert "finding key frames failed" in editor.status.value
        assert editor.video_keys == expected                 # the last good list stays
        assert editor.video.cache_info().frames <= 2         # the pass left the frame cache alone
        boxes = editor.subject_boxes()                       # from the key: around the model
        assert boxes.shape == (len(editor.video), 4)
        pelvis = editor.camera.project(editor.session.motion().joint_positions()[:, 0])
        assert np.all((boxes[:, :2] < pelvis) & (pelvis < boxes[:, 2:]))
    finally:
        editor.close()


def test_suggested_key_frames_are_saved_with_the_session_and_reopened(clips, tmp_path):
    """A search of a long video takes a while: its result is kept in the key file."""
    from humocap.widgets import PoseEditor

    path = tmp_path / "square.humocap.json"
    editor = PoseEditor(clips["square"], path)
    try:
        editor.find_video_keys(wait=True)
        found = editor.video_keys
    finally:
        editor.close()                                        # saves
    doc = json.loads(path.read_text())
    saved = doc["editor"]["suggested"]
    assert [c[:3] for c in saved["candidates"]] == [[k.frame, k.kind, k.reason] for k in found]

    def reopened(video: Path) -> tuple[list | None, str, list]:
        again = PoseEditor(video, path)
        try:
            return again.video_keys, again.status.value, [label for label, _ in again.jump.options]
        finally:
            again.close()

    keys, status, labels = reopened(clips["square"])
    assert [k[:3] for k in keys] == [k[:3] for k in found]
    assert [k.score for k in keys] == pytest.approx([k.score for k in found], abs=1e-4)
    assert [label.split(" · ")[-1] for label in labels] == ["first", "motion start", "motion stop", "last"]
    keys, status, _ = reopened(clips["pan"])                  # the file on another video: not its frames
    assert keys is None and "another video" in status
    doc["editor"]["suggested"]["candidates"][2] = [10**6, "<img src=x onerror=alert(1)>", "", 1]  # by hand
    path.write_text(json.dumps(doc))
    keys, status, _ = reopened(clips["square"])
    assert keys is None
    assert re.search(r"square\.humocap\.json: editor\.suggested\.candidates\[2\]: expected \[frame, kind, "
                     r"reason, score\].*1000000", status), status
    assert "&lt;img src=x" in status and "<img" not in status  # what a file says is text, not markup


def test_key_picker_moves_the_editor(clips):
    from humocap.widgets.picker import key_picker

    class Editor:
        def __init__(self, video):
            self.video, self.visited = video, []

        def go_to(self, frame):
            self.visited.append(frame)

    with VideoSource(clips["square"]) as src:
        editor = Editor(src)
        box = key_picker(editor)
        assert [k.kind for k in box.candidates] == \
            ["first", "motion_start", "motion_stop", "last"]
        assert isinstance(box.profile, MotionProfile)
        select, reason, image = box.children
        assert len(select.options) == 4 and image.value[:4] == b"\x89PNG"
        select.value = 2
        assert editor.visited == [box.candidates[2].frame]
        assert "motion_stop" in reason.value
        given = key_picker(editor, [KeyCandidate(7, "extreme", "a <test>", 0.5)], sheet=False)
        assert given.profile is None and len(given.children) == 2
        given.children[0].value = 0
        assert editor.visited[-1] == 7 and "&lt;test&gt;" in given.children[1].value
    with pytest.raises(HumocapError):
        key_picker(object())
    import humocap.flow
    with pytest.warns(DeprecationWarning, match="humocap.widgets.picker.key_picker"):
        assert humocap.flow.key_picker is key_picker


# ----------------------------------------------------------------------------- demo clip
def test_demo_clip_walker_moves_throughout_and_shake_is_not_a_camera_move():
    from humocap.demo import demo_truth, demo_video

    keys, p = find_video_keys(demo_video())
    check_list(keys, p.n_frames, p.fps)
    # the walker never stops: no motion start or stop; the shake is not a camera move
    assert not [k for k in keys if k.kind not in ("first", "last", "extreme")], keys
    assert "body moving" in keys[0].reason and "camera still" in keys[0].reason
    # the camera's motion, against the truth: the shake turns the camera about its centre
    truth = demo_truth()
    k_mat = truth.camera.intrinsic_matrix
    centre = np.array([truth.camera.cx, truth.camera.cy, 1.0])
    scale = p.size[0] / truth.camera.width
    true_shift = np.zeros((p.n_frames, 2))
    for i in range(1, p.n_frames):
        hom = k_mat @ truth.cameras[i].rotation @ truth.cameras[i - 1].rotation.T \
            @ np.linalg.inv(k_mat)
        q = hom @ centre
        true_shift[i] = (q[:2] / q[2] - centre[:2]) * scale * p.fps
    err = p.camera_shift[1:] - true_shift[1:]
    true_rms = np.sqrt((true_shift[1:] ** 2).sum(1).mean())
    err_rms = np.sqrt((err ** 2).sum(1).mean())
    assert 2.0 < true_rms < 8.0                  # px/s: a small shake, really there
    assert err_rms < 0.4 * true_rms, (err_rms, true_rms)
    assert np.abs(err.mean(0)).max() < 0.5       # no bias from the walking body
    assert p.body_speed.min() > 3 * 12           # the walker: well above the threshold


# ----------------------------------------------------------------------------- real clip
def test_real_openpose_clip():
    """A hand-held camera follows a woman on a street: 1280x720 H.264, 50 fps, 205 frames.

    Looked at (contact sheet): the clip opens with a quick pan and tilt that centres her,
    which ends near frame 20; the camera then re-frames slowly, following her; she stands,
    turns, and walks towards the camera from about frame 110, among other walkers.
    """
    path = real_video("openpose_examples_media_video.avi")
    with VideoSource(path) as src:
        wall, cpu = time.perf_counter(), time.process_time()
        keys, p = find_video_keys(src)
        wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
        # ~3-4 s on 2 idle cores; generous bounds, as CI machines are shared
        assert cpu < 12.0 and wall < 60.0, (cpu, wall)
        assert p.size == (320, 180) and p.fps == 50 and len(p.frames) == 205
        check_list(keys, 205, 50.0)
        assert 3 <= len(keys) <= 30
        # the opening pan is seen, and its end is a camera_stop within its last frames
        assert p.camera_speed[2:8].min() > 100
        assert any(10 <= k.frame <= 30 for k in keys if k.kind == "camera_stop"), keys
        sheet = contact_sheet(src, keys)
        rows = -(-len(keys) // 6)
        assert sheet.shape == (6 + rows * (96 + 30 + 6), 6 + min(6, len(keys)) * 172, 3)
        step2 = suggest_video_keys(motion_profile(src, step=2))
        assert 3 <= len(step2) <= 30
