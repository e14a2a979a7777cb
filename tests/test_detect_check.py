"""humocap.detect.check and humocap.detect.store: the in-betweens against the video's detections.

The street clip's detections are computed once for the module (the tracker over its 205
frames), stored in a temporary detections file, and reopened from it by every test that
needs them.  The evidence (issue 11, item 3): with uniform keys every 18 frames fitted to
the detections, the check flags in-between frames; keys added at the flagged frames lower
the median per-frame error.
"""

from __future__ import annotations

import io
import json
import zipfile

import numpy as np
import pytest

from humocap import KeyframeSet, Skeleton
from humocap.camera import Camera
from humocap.detect.blazepose import LANDMARK_NAMES
from humocap.detect.check import CHECKED_POINTS, Check, check_against_video, key_from_detections
from humocap.detect.store import (
    Detections,
    DetectionsCancelled,
    StaleDetections,
    cached_detections,
    detections_path,
    load_detections,
    save_detections,
    track_video,
)
from humocap.errors import FileFormatError, HumocapError
from humocap.skeleton import forward_kinematics
from humocap.video import VideoSource

CLIP = "openpose_examples_media_video.avi"
EVERY = 18


@pytest.fixture(scope="module")
def video(shared_data):
    with VideoSource(shared_data / "video" / CLIP) as v:
        yield v


@pytest.fixture(scope="module")
def stored(video, tmp_path_factory):
    """The detections file of the whole clip (the tracker runs once) and what was written."""
    path = detections_path(tmp_path_factory.mktemp("check") / "street.humocap.json")
    calls = []
    fresh = cached_detections(video, path, fps=video.fps, progress=lambda d, t: calls.append((d, t)))
    assert calls[-1] == (len(video), len(video)) and len(calls) == len(video)
    return path, fresh


@pytest.fixture(scope="module")
def detections(stored, video):
    path, _ = stored
    return load_detections(path, fingerprint=video.fingerprint)


@pytest.fixture(scope="module")
def scene():
    return Skeleton.humanoid(1.65), Camera.default(1280, 720)


@pytest.fixture(scope="module")
def uniform(detections, scene, video):
    """Keys every 18 frames, each fitted to the stored landmarks from the key before."""
    skeleton, camera = scene
    keys = KeyframeSet(skeleton, video.fps, len(video), camera=camera.to_dict(),
                       video={"fingerprint": video.fingerprint})
    previous = None
    for f in range(0, len(video), EVERY):
        fit = key_from_detections(keys, detections, f, init=previous)
        keys.set(f, fit.pose)
        previous = fit.pose
    return keys


# ----------------------------------------------------------------------------- the file
def test_the_file_is_reopened_not_rerun(stored, video):
    path, fresh = stored
    said = []
    again = cached_detections(video, path, fps=video.fps, say=said.append,
                              progress=lambda d, t: pytest.fail("the detector ran again"))
    assert not said
    assert np.array_equal(again.landmarks, fresh.landmarks)       # NaN-free: a person in every frame
    assert np.array_equal(again.visibility, fresh.visibility)
    assert np.array_equal(again.world, fresh.world)               # the world landmarks too (version 2)
    assert np.isfinite(fresh.world).all() and np.abs(fresh.world).max() < 2.0   # metres about the hips
    assert again.fingerprint == video.fingerprint and again.size == (1280, 720)
    assert fresh.found.all() and len(fresh) == 205


def test_the_file_holds_no_object_arrays(stored):
    path, _ = stored
    with zipfile.ZipFile(path) as z:
        assert sorted(z.namelist()) == ["frames.npy", "landmarks.npy", "meta.npy", "score.npy", "visibility.npy",
                                        "world.npy"]
    with np.load(path, allow_pickle=False) as a:
        assert all(a[k].dtype != object for k in a.files)
        meta = json.loads(str(a["meta"]))
    assert meta["format"] == "humocap-detections" and meta["version"] == 2


class FewFrames:
    """A video of a few of the clip's frames, under another fingerprint."""

    def __init__(self, video, n, fingerprint):
        self._frames = [video.frame(i) for i in range(n)]
        self.fingerprint = fingerprint

    def __len__(self):
        return len(self._frames)

    def frames(self, indices):
        return (self._frames[i] for i in indices)


def test_another_video_or_version_is_said_and_rerun(stored, video, tmp_path):
    path, _ = stored
    copy = tmp_path / "copy.humocap-detections.npz"
    copy.write_bytes(path.read_bytes())
    other = FewFrames(video, 3, "0123456789abcdef")
    said = []
    fresh = cached_detections(other, copy, fps=video.fps, say=said.append)
    assert len(said) == 1 and "another video" in said[0] and "0123456789abcdef" in said[0]
    assert len(fresh) == 3 and load_detections(copy).fingerprint == "0123456789abcdef"
    # another version
    with np.load(copy, allow_pickle=False) as a:
        arrays = {k: a[k] for k in a.files}
    meta = json.loads(str(arrays["meta"]))
    meta["version"] = 99
    arrays["meta"] = np.array(json.dumps(meta))
    np.savez(copy, **arrays)
    with pytest.raises(StaleDetections, match="version 99"):
        load_detections(copy)
    said.clear()
    cached_detections(other, copy, fps=video.fps, say=said.append)
    assert len(said) == 1 and "version 99" in said[0]
    assert json.loads(str(np.load(copy)["meta"]))["version"] == 2
    # a version-1 file (no world landmarks) is stale too: rerun, not misread
    meta["version"] = 1
    arrays["meta"] = np.array(json.dumps(meta))
    del arrays["world"]
    np.savez(copy, **arrays)
    with pytest.raises(StaleDetections, match="version 1"):
        load_detections(copy)


def _write(path, **arrays):
    buffer = io.BytesIO()
    np.savez(buffer, **arrays)
    path.write_bytes(buffer.getvalue())


def _good_arrays(n=2):
    meta = {"format": "humocap-detections", "version": 2, "fingerprint": "x", "n_frames": 10, "size": [64, 48],
            "fps": 30.0, "smooth": True, "landmark_names": list(LANDMARK_NAMES)}
    return {"meta": np.array(json.dumps(meta)), "frames": np.arange(n), "landmarks": np.zeros((n, 33, 2)),
            "visibility": np.ones((n, 33)), "score": np.ones(n), "world": np.zeros((n, 33, 3))}


@pytest.mark.parametrize("change, field", [
    ({"landmarks": np.zeros((2, 17, 2))}, "landmarks"),
    ({"visibility": np.full((2, 33), 2.0)}, "visibility"),
    ({"frames": np.array([3, 1])}, "frames"),
    ({"score": np.array(["a", "b"])}, "score"),
    ({"landmarks": np.array([[[1.0, np.nan]] * 33] * 2)}, "landmarks"),
    ({"world": np.zeros((2, 33, 2))}, "world"),
    ({"world": np.array([[[0.0, 0.0, np.nan]] * 33] * 2)}, "world"),
    ({"meta": np.array("{not json")}, "meta"),
    ({"meta": np.array(json.dumps({"format": "other", "version": 1}))}, "meta.format"),
])
def test_a_malformed_file_names_the_file_and_field(tmp_path, change, field):
    path = tmp_path / "bad.humocap-detections.npz"
    _write(path, **{**_good_arrays(), **change})
    with pytest.raises(FileFormatError) as info:
        load_detections(path)
    assert info.value.field == field and info.value.path == str(path)


def test_a_missing_field_and_an_object_array_and_not_an_npz(tmp_path):
    path = tmp_path / "bad.npz"
    arrays = _good_arrays()
    del arrays["score"]
    _write(path, **arrays)
    with pytest.raises(FileFormatError, match="missing") as info:
        load_detections(path)
    assert info.value.field == "score"
    _write(path, **{**_good_arrays(), "score": np.array([None, 1], dtype=object)})
    with pytest.raises(FileFormatError) as info:
        load_detections(path)
    assert info.value.field == "score"
    path.write_text("{}")
    with pytest.raises(FileFormatError, match="npz"):
        load_detections(path)
    ok = tmp_path / "ok.npz"
    _write(ok, **_good_arrays())
    assert len(load_detections(ok)) == 2


def test_a_frame_without_a_person_round_trips(tmp_path):
    lm = np.zeros((3, 33, 2))
    lm[1] = np.nan                                   # nobody found in frame 11
    vis = np.full((3, 33), 0.5)
    vis[1] = 0.0
    det = Detections(np.array([10, 11, 12]), lm, vis, np.array([0.9, 0.0, 0.8]), "abc", 20, (64, 48), 25.0, False)
    path = save_detections(det, tmp_path / "d.npz")
    back = load_detections(path, fingerprint="abc")
    assert back.found.tolist() == [True, False, True]
    assert back.index(11) == 1 and back.index(13) is None and back.covers([10, 12]) and not back.covers([9])
    assert (back.fps, back.smooth, back.size, back.n_frames) == (25.0, False, (64, 48), 20)
    with pytest.raises(StaleDetections, match="another video"):
        load_detections(path, fingerprint="abd")


def test_progress_can_cancel(video):
    small = FewFrames(video, 4, "f")
    with pytest.raises(DetectionsCancelled) as info:
        track_video(small, fps=video.fps, progress=lambda done, total: done < 2)
    assert info.value.done == 2 and len(info.value.partial) == 2 and info.value.partial.found.all()


# ----------------------------------------------------------------------------- the check, exactly
def _exact_detections(keys, camera, frames):
    """Landmarks exactly where the interpolated model's points project."""
    sk = keys.skeleton
    motion = keys.interpolate("slerp", frames=frames)
    _, tf = forward_kinematics(sk, motion.root_positions, motion.rotations)
    uv = camera.project(sk.point_positions(tf).reshape(-1, 3)).reshape(len(frames), -1, 2)
    lm = np.full((len(frames), 33, 2), 5.0)
    vis = np.zeros((len(frames), 33))
    for i, point in CHECKED_POINTS:
        lm[:, i] = uv[:, sk.point_names.index(point)]
        vis[:, i] = 0.9
    return lm, vis


def test_the_check_measures_what_was_moved(scene, uniform):
    skeleton, camera = scene
    keys = KeyframeSet(skeleton, 50.0, 40, camera=camera.to_dict())
    keys.set(0, uniform[0])
    keys.set(18, uniform[18])
    frames = np.arange(0, 19)
    lm, vis = _exact_detections(keys, camera, frames)
    wrist = LANDMARK_NAMES.index("LEFT_WRIST")
    lm[7, wrist] += (30.0, 40.0)                 # 50 px off at frame 7
    vis[9, wrist] = 0.2                          # not visible enough at 9: does not count
    lm[9, wrist] += (300.0, 0.0)
    det = Detections(frames, lm, vis, np.ones(len(frames)), size=(1280, 720))
    check = check_against_video(keys, detections=det, threshold_px=20)
    assert isinstance(check, Check) and check.frames.tolist() == list(range(19))
    assert np.nanmax(np.delete(check.error_px, 7, axis=0)) < 1e-6
    col = check.points.index("l_wrist")
    assert check.error_px[7, col] == pytest.approx(50.0, abs=1e-6)
    assert np.isnan(check.error_px[9, col]) and check.weights[9, col] == 0
    assert len(check.flags) == 1
    flag = check.flags[0]
    assert (flag.kind, flag.frame, flag.point, flag.start, flag.end) == ("add_key", 7, "l_wrist", 7, 7)
    assert flag.message == "frame 7: add a key here: l_wrist is 50 px off"
    assert check.suggested_keys == [7]
    assert json.loads(json.dumps(flag.to_dict())) == {"kind": "add_key", "frame": 7, "point": "l_wrist",
                                                      "error_px": pytest.approx(50.0), "start": 7, "end": 7,
                                                      "message": flag.message}
    # another method interpolates the same two keys otherwise: the exact landmarks are now off
    assert np.nanmax(check_against_video(keys, detections=det, method="nlerp", threshold_px=20).error_px) > 1e-3
    # the weighted mean at frame 7: 50 px on one point of weight 0.9 among 20 of weight 0.9
    assert check.frame_error[7] == pytest.approx(50.0 / 20, abs=1e-6)
    # a key off the person is a "key_off" entry, not "add a key"
    lm[18, wrist] += (0.0, 60.0)
    det = Detections(frames, lm, vis, np.ones(len(frames)), size=(1280, 720))
    flags = check_against_video(keys, detections=det, threshold_px=20).flags
    assert [(f.kind, f.frame) for f in flags] == [("add_key", 7), ("key_off", 18)]
    assert "the key is off the person: l_wrist is 60 px off" in flags[1].message


def test_without_detections_the_tracker_runs_between_the_keys(scene, uniform, video, detections):
    skeleton, camera = scene
    keys = KeyframeSet(skeleton, video.fps, 6, camera=camera.to_dict())
    keys.set(1, uniform[0])
    keys.set(4, uniform[18])
    calls = []
    six = FewFrames(video, 6, video.fingerprint)
    check = check_against_video(keys, six, progress=lambda d, t: calls.append((d, t)))
    assert check.frames.tolist() == [1, 2, 3, 4] and calls == [(1, 4), (2, 4), (3, 4), (4, 4)]
    # the same distances as from the stored detections of those frames (tracked from frame 0 there,
    # so the smoothed landmarks differ by the tracker's noise only)
    again = check_against_video(keys, detections=detections)
    assert np.nanmedian(np.abs(check.error_px - again.error_px)) < 5.0


def test_bad_input(scene, uniform, detections):
    skeleton, camera = scene
    with pytest.raises(HumocapError, match="threshold_px"):
        check_against_video(uniform, detections=detections, threshold_px=-1)
    with pytest.raises(HumocapError, match="method"):
        check_against_video(uniform, detections=detections, method="cubic-ish")
    bare = KeyframeSet(skeleton, 50.0, 205)
    bare.set(0, uniform[0])
    with pytest.raises(HumocapError, match="no camera"):
        check_against_video(bare, detections=detections)
    with pytest.raises(HumocapError, match="no keys"):
        check_against_video(KeyframeSet(skeleton, 50.0, 205, camera=camera.to_dict()), detections=detections)
    other = KeyframeSet(skeleton, 50.0, 205, camera=camera.to_dict(), video={"fingerprint": "feedfacefeedface"})
    other.set(0, uniform[0])
    with pytest.raises(HumocapError, match="another video"):
        check_against_video(other, detections=detections)
    small = KeyframeSet(skeleton, 50.0, 205, camera=Camera.default(640, 360).to_dict())
    small.set(0, uniform[0])
    with pytest.raises(HumocapError, match="full size"):
        check_against_video(small, detections=detections)


# ----------------------------------------------------------------------------- the evidence
#: measured (tracker at the clip's 50 fps): median 19.4 px per in-between frame with 12 uniform
#: keys, 11.1 px after adding the 13 keys the check asked for (8.8 px after a second round).
def test_keys_where_the_check_asks_lower_the_error(uniform, detections, video):
    before = check_against_video(uniform, video, detections=detections)
    asked = before.suggested_keys
    assert len(asked) >= 6                                  # most 18-frame gaps leave the person
    assert not set(asked) & set(uniform.frames)
    assert all(f.kind == "add_key" and f.error_px > before.threshold_px for f in before.flags if f.frame in asked)
    assert all(f.start <= f.frame <= f.end for f in before.flags)
    keys = KeyframeSet(uniform.skeleton, uniform.fps, uniform.n_frames, camera=uniform.camera, video=uniform.video)
    keys.update(uniform.items())
    for f in asked:
        keys.set(f, key_from_detections(keys, detections, f).pose)
    after = check_against_video(keys, video, detections=detections)
    m0, m1 = before.median_error(), after.median_error()
    assert m0 > 15.0, m0
    assert m1 < 0.8 * m0, (m0, m1)
    # the plot of both
    from humocap.plots.check import plot_check
    fig = plot_check(before, after)
    assert len([ax for ax in fig.axes if ax.get_visible()]) == 6
    assert len(fig.axes[0].lines) >= 2 + len(uniform.frames)


# ----------------------------------------------------------------------------- humocap doctor
def test_doctor_says_where_the_models_are_or_how_to_install_them(tmp_path):
    from humocap import doctor
    from humocap.detect.models import MODELS, models_dir

    installed = doctor.models_check()
    assert installed.status == "ok" and str(models_dir()) in installed.value
    empty = doctor.models_check(tmp_path)
    assert empty.status == "warn" and "humocap models install" in empty.hint
    assert all(spec.name in empty.value for spec in MODELS.values())
    for spec in MODELS.values():
        (tmp_path / spec.name).write_bytes(b"not a model")
    corrupt = doctor.models_check(tmp_path)
    assert corrupt.status == "warn" and "wrong digest" in corrupt.value
    assert "detector models" in [c.name for c in doctor.checks(gl=False)]
