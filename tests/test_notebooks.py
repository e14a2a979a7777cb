"""The notebooks run headless, top to bottom; notebook 00's numbers are right.

Notebook 00's tests read its own variables (through the live kernel, :mod:`notebook_run`) and
compare them with values computed here: closed-form math, scipy's rotations, and the
library's public API on the same key poses.  Notebook 01's tests still read its printout
(:func:`run_notebook`), as do notebook 03's.
"""

from __future__ import annotations

import re

import numpy as np
import pytest
from conftest import assert_quat_equal, opencv_projection
from notebook_run import NOTEBOOKS, execute_notebook
from pytest import approx
from scipy.spatial.transform import Rotation
from test_notebook_02 import nlerp_turn_deg

import humocap
from humocap.interpolation import METHODS


def run_notebook(name: str) -> str:
    """Execute a notebook in a fresh kernel; return everything it printed."""
    with execute_notebook(name, inline_figures=False) as run:
        return run.stdout


@pytest.fixture(scope="module")
def quickstart():
    """Notebook 00, executed once; its kernel stays up for the module's tests."""
    with execute_notebook("00_quickstart.ipynb") as run:
        yield run


@pytest.fixture(scope="module")
def posing() -> str:
    return run_notebook("01_pose_a_video.ipynb")


def test_every_notebook_is_tested():
    tested = {"00_quickstart.ipynb", "01_pose_a_video.ipynb", "02_interpolation_methods.ipynb",
              "03_keyframe_study.ipynb", "04_assisted_posing.ipynb", "05_detect_and_check.ipynb",
              "06_several_cameras.ipynb", "07_batch.ipynb"}
    assert {p.name for p in NOTEBOOKS.glob("*.ipynb")} <= tested


# ----------------------------------------------------------------------------- notebook 00
#: the quick start's second key (frame 48): joint → Euler angles (degrees, the joint's order)
KEY_48 = {"l_elbow": [-90, 0, 0], "l_shoulder": [0, 0, 60], "HumanoidRoot": [30, 0, 0]}
ROOT_SHIFT_48 = [0.3, 0.0, 0.0]


def quickstart_keys(skeleton: humocap.Skeleton) -> dict[int, tuple[np.ndarray, np.ndarray]]:
    """frame → (root position, local rotations (J, 4)) of the quick start's keys, from scipy."""
    rest = np.tile([1.0, 0.0, 0.0, 0.0], (len(skeleton), 1))
    bent = rest.copy()
    for joint, angles in KEY_48.items():
        j = skeleton.index(joint)
        bent[j] = Rotation.from_euler(skeleton.euler_orders[j], angles, degrees=True).as_quat(scalar_first=True)
    root = np.asarray(skeleton.offsets[0], dtype=float)
    return {0: (root, rest), 48: (root + ROOT_SHIFT_48, bent)}


def test_quickstart_runs_and_draws_its_figures(quickstart):
    assert quickstart.kernel_seconds < 300, f"cells took {quickstart.kernel_seconds:.0f} s"   # a hang guard
    assert len(quickstart.images) == 2                  # the elbow's curves and the front view
    assert not quickstart.errors
    assert not quickstart.stderr, quickstart.stderr


def test_quickstart_builds_the_humanoid(quickstart):
    joints, height = quickstart.values("skeleton.joint_names", "skeleton.height")
    assert len(joints) == 16                            # a root and 15 joints, as the notebook says
    assert joints == list(humocap.Skeleton.humanoid().joint_names)
    assert height == approx(1.75, abs=1e-9)             # the height asked for


def test_quickstart_keys_round_trip_through_the_file(quickstart):
    skeleton = humocap.Skeleton.humanoid(height=1.75)
    expected = quickstart_keys(skeleton)
    assert quickstart.value("keys.frames") == [0, 48]
    assert quickstart.value("reopened.frames") == [0, 48]
    assert quickstart.value("identical") is True
    for f, (root, rotations) in expected.items():
        assert np.array(quickstart.value(f"reopened[{f}].root_position")) == approx(root, abs=1e-12)
        assert_quat_equal(np.array(quickstart.value(f"reopened[{f}].rotations")), rotations, atol=1e-12)
    # nothing to warn about: the library's check on the same keys, built here, agrees
    keys = humocap.KeyframeSet(skeleton, fps=24.0, n_frames=49)
    for f, (root, rotations) in expected.items():
        keys.set(f, humocap.Pose(root, rotations))
    assert quickstart.value("[str(w) for w in key_warnings]") == [] == keys.check()


def test_quickstart_shows_nlerp_behind_slerp_at_a_quarter(quickstart):
    turned = quickstart.value("turned_at_quarter")
    assert set(turned) == set(METHODS)
    # the elbow bends 90° about one axis: a quarter of the way, every method but nlerp has
    # turned exactly a quarter of it
    assert turned == approx({m: 22.5 for m in METHODS} | {"nlerp": nlerp_turn_deg(90, 0.25)}, abs=1e-7)
    assert turned["nlerp"] == approx(21.6, abs=0.05)    # the number the text quotes


def test_quickstart_front_view_is_the_key_pose_at_frame_48(quickstart):
    skeleton = humocap.Skeleton.humanoid(height=1.75)
    root, rotations = quickstart_keys(skeleton)[48]
    positions, _ = humocap.forward_kinematics(skeleton, root, rotations)
    wrist = np.array(quickstart.value("left_wrist_48"))
    assert wrist == approx(positions[skeleton.index("l_wrist")], abs=1e-9)


# ----------------------------------------------------------------------------- notebook 01
def test_posing_notebook_poses_saves_reopens_replays_and_exports(posing):
    assert "demo clip: 120 frames, 640x360 px, 25 fps" in posing
    keys = "[0, 8, 16, 24, 32, 40, 48, 56, 64, 72, 80, 88, 96, 104, 112, 119]"
    assert f"keys at frames {keys}" in posing
    errors = {m: (float(mean), float(mx)) for m, mean, mx in re.findall(
        r"(\w+): joint position error mean ([\d.]+) mm, max ([\d.]+) mm", posing)}
    assert set(errors) == {"slerp", "euler", "spline"}
    assert errors["slerp"][0] < 20.0            # sixteen keys recover the walk to 1–2 cm on average
    assert errors["spline"][1] < errors["slerp"][1]   # the C¹ curve follows the swing foot better
    assert f"reopened at frame 45 with keys {keys}" in posing
    assert "same keys: True" in posing
    assert re.search(r"wrote demo_overlay.mp4 \(\d+ KiB\)", posing)


def test_posing_notebook_suggests_key_frames_on_the_real_clip(posing, shared_data):
    """Video key suggestions on the OpenPose street clip, shown with thumbnails."""
    found = re.findall(r"key candidate: frame +(\d+) +(\w+)", posing)
    frames = [int(f) for f, _ in found]
    kinds = {k for _, k in found}
    assert frames[0] == 0 and frames[-1] == 204 and frames == sorted(set(frames))   # the 205-frame clip
    assert 3 <= len(frames) <= 30
    assert {"camera_start", "camera_stop"} <= kinds
    listed = re.search(r"go to: \[(.*)\] \.\.\.", posing).group(1)    # the editor's jump list
    assert re.findall(r"◆ +(\d+) ·", listed) == [str(f) for f in frames[:4]]


# ----------------------------------------------------------------------------- notebook 04
def test_assisted_posing_notebook_poses_the_street_frame_by_drags(shared_data, tmp_path):
    """Notebook 04 drags a dozen points of a street-clip frame onto its MediaPipe landmarks.
    The saved key is checked here, from the file, through OpenCV's projection and the
    landmarks read here: every landmark (dragged or not) within 6 px on average."""
    import json

    from humocap.fit.landmarks import targets_from_mediapipe

    with execute_notebook("04_assisted_posing.ipynb") as run:
        frame, dragged, moved, path = run.values("FRAME", "dragged", "moved", "str(keys_path.resolve())")
        assert not [e for e in run.stderr if "Error" in e or "Traceback" in e], run.stderr
    assert 12 <= len(dragged) <= 16
    assert moved < 1e-6                                  # a flip keeps every joint's pixels
    keys = humocap.KeyframeSet.load(path)
    assert set(keys.targets(frame)) == set(dragged)
    camera = humocap.camera.Camera.from_dict(keys.camera)
    marks = json.loads((shared_data / "video" / "openpose_examples_media_video_mediapipe.json").read_text())
    user = targets_from_mediapipe(marks["landmark_names"], marks["frames"][frame], camera=camera)
    sk = keys.skeleton
    pose = keys[frame]
    _, transforms = humocap.forward_kinematics(sk, pose.root_position, pose.rotations)
    uv = opencv_projection(camera, sk.point_positions(transforms))
    index = {n: i for i, n in enumerate(sk.point_names)}
    error = [np.hypot(*(uv[index[p]] - np.asarray(t))) for p, t in user.items()]
    assert len(error) >= 16 and np.mean(error) <= 6.0, sorted(zip(error, user))[-4:]


# ----------------------------------------------------------------------------- notebook 05
def test_detect_and_check_notebook_adds_the_keys_the_check_asks_for(shared_data):
    """Notebook 05 proposes keys every 18 frames of the street clip, corrects one by a drag,
    checks the in-betweens against the stored detections and adds the keys the check asks
    for.  Here, from the files it wrote: the added keys are in the key file, the corrected
    key carries its target, and the in-betweens' error (measured here through OpenCV's
    projection against the stored landmarks) drops."""
    from humocap.detect.check import CHECKED_POINTS
    from humocap.detect.store import detections_path, load_detections

    with execute_notebook("05_detect_and_check.ipynb") as run:
        path, asked, fixed, point, uv, before, after, first_keys = run.values(
            "str(keys_path.resolve())", "asked", "fixed.frame", "fixed.point", "uv", "before_px", "after_px",
            "list(corrected.key_frames)")
        assert not [e for e in run.stderr if "Error" in e or "Traceback" in e], run.stderr
        assert len(run.images) == 2
        seconds = run.kernel_seconds
    assert seconds < 240, f"cells took {seconds:.0f} s"       # ~2 min on 2 loaded cores
    assert first_keys == list(range(0, 145, 18))
    keys = humocap.KeyframeSet.load(path)
    assert len(asked) >= 3 and set(keys.frames) == set(first_keys) | set(asked)
    assert keys.targets(fixed)[point].uv == pytest.approx(uv)
    det = load_detections(detections_path(path))
    sk, camera = keys.skeleton, humocap.camera.Camera.from_dict(keys.camera)
    cols = [sk.point_names.index(p) for _, p in CHECKED_POINTS]
    rows = [i for i, _ in CHECKED_POINTS]

    def median_error(frames_keys):
        errors = []
        for f in range(145):
            if f in frames_keys:
                continue
            pose = frames_keys.interpolate(frames=[f]).pose(0)
            _, tf = humocap.forward_kinematics(sk, pose.root_position, pose.rotations)
            uv_model = opencv_projection(camera, sk.point_positions(tf)[cols])
            i = det.index(f)
            seen = det.visibility[i, rows] >= 0.5
            d = np.hypot(*(uv_model - det.landmarks[i, rows]).T)
            errors.append(np.average(d[seen], weights=det.visibility[i, rows][seen]))
        return float(np.median(errors))

    fewer = humocap.KeyframeSet(sk, keys.fps, keys.n_frames, camera=keys.camera)
    fewer.update((f, keys[f]) for f in first_keys)
    assert median_error(fewer) == pytest.approx(before, abs=0.5)
    assert median_error(keys) == pytest.approx(after, abs=0.5)
    assert after < 0.8 * before, (before, after)


# ----------------------------------------------------------------------------- notebook 07
def test_batch_notebook_studies_every_clip_though_a_worker_is_killed(shared_data):
    """Notebook 07 runs the study job over every shared clip on 2 worker processes and kills
    one mid-run: every clip is studied (at 30 fps too if faster), once, and a rerun skips all."""
    clips = sorted((shared_data / "bvh").glob("*.bvh"))
    with execute_notebook("07_batch.ipynb", inline_figures=False) as run:
        done, failed, killed, studied, again, workers, written = run.values(
            "result.done", "len(result.failed)", "killed", "studied", "[again.done, again.skipped]",
            "workers_now", "written")
        assert not [e for e in run.stderr if "Traceback" in e], run.stderr
    assert len(killed) == 1 and workers == 2
    assert (done, failed) == (len(clips), 0)
    assert sorted(studied) == [p.stem for p in clips]
    assert len(written) == len(clips) == len({w.split(".")[0] for w in written})
    for clip, names in studied.items():
        assert names[0] == clip and all(n == clip or n == f"{clip}@30fps" for n in names)
    assert sum(len(n) for n in studied.values()) == 10          # the four 120 fps clips twice
    assert again == [0, len(clips)]
# ----------------------------------------------------------------------------- notebook 06
def test_several_cameras_notebook_triangulates_the_four_views(shared_data):
    """Notebook 06 detects, triangulates and writes a .trc of the four-camera clip.  Its
    figures are checked against the issue's (median <= 15 px over the views, Pose2Sim's
    threshold), and its .trc is read here by its header's documented layout."""
    from humocap.io import trc

    with execute_notebook("06_several_cameras.ipynb") as run:
        median, per_view, path, names, seconds, table, editor_rms, editor_views = run.values(
            "median_px", "per_view", "str(trc_path)", "list(markers.names)", "detect_seconds",
            "[(f, label, pa) for f, label, pa, _, _ in table]", "editor_rms",
            "{n: len(editor.session.view_targets(n)) for n in editor.views}")
        assert not [e for e in run.stderr if "Error" in e or "Traceback" in e], run.stderr
        assert len(run.images) == 2                      # the four views, the errors + the points
    assert median <= 15.0 and all(v <= 15.0 for v in per_view.values()), per_view
    assert sorted(per_view) == ["cam01", "cam02", "cam03", "cam04"]
    lines = open(path, encoding="utf-8").read().split("\n")
    assert lines[1].split("\t") == list(trc.HEADER_KEYS)
    assert lines[2].split("\t")[:5] == ["60.0", "60.0", "100", str(len(names)), "mm"]
    back = trc.read(path)
    assert list(back.markers) == names == list(dict.fromkeys(names)) and back.points.shape == (100, 20, 3)
    assert seconds < 600                                 # a hang guard
    # one view leaves the depth open; four views close it (PA-MPJPE against the triangulation)
    for frame in {f for f, _, _ in table}:
        pa = {label: v for f, label, v in table if f == frame}
        assert pa["all four"] < pa["cam01 alone"], (frame, pa)
    # the rig editor's Propose: both views' landmarks became targets, the pose near them
    assert sorted(editor_views) == ["cam01", "cam03"] and min(editor_views.values()) >= 12, editor_views
    assert all(v < 40.0 for v in editor_rms.values()), editor_rms
