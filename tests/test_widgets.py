"""PoseEditor driven in-process: sliders and buttons change the pose, the keys on disk and the image."""

from __future__ import annotations

import json
import threading

import numpy as np
import pytest
from conftest import write_gradient_clip

from humocap import KeyframeSet
from humocap.errors import HumocapError
from humocap.rotations import quat_angle
from humocap.video import VideoSource, write_video
from humocap.widgets import PoseEditor


@pytest.fixture(scope="module")
def clip(tmp_path_factory):
    """A 40-frame 320×240 clip with a gradient that changes per frame."""
    return write_gradient_clip(tmp_path_factory.mktemp("clip") / "clip.mp4", 40)


@pytest.fixture
def editor(clip, tmp_path):
    ed = PoseEditor(clip, tmp_path / "keys.humocap.json")
    ed.wait()
    yield ed
    ed.close()


def saved(ed) -> dict:
    ed.wait()
    return json.loads(ed.keys_path.read_text(encoding="utf-8"))


def test_opens_with_an_image_and_the_sliders_of_every_joint(editor):
    assert editor.image.value[:2] == b"\xff\xd8"                       # a JPEG
    sk = editor.skeleton
    for j, name in enumerate(sk.joint_names):
        for axis in sk.euler_orders[j].lower():
            assert f"{name}.{axis}" in editor.sliders
    assert {"HumanoidRoot.tx", "HumanoidRoot.ty", "HumanoidRoot.tz"} <= set(editor.sliders)
    assert len(editor.sliders) == 3 * len(sk) + 3


def test_a_joint_slider_poses_the_model_records_a_key_and_changes_the_image(editor):
    before = editor.image.value
    editor.sliders["l_elbow.x"].value = -90
    editor.wait()
    elbow = editor.skeleton.index("l_elbow")
    assert np.degrees(quat_angle(editor.session.pose.rotations[elbow])) == pytest.approx(90)
    assert editor.image.value != before
    doc = saved(editor)
    assert [k["frame"] for k in doc["keys"]] == [0]
    assert doc["keys"][0]["euler"]["l_elbow"][0] == pytest.approx(np.radians(-90))
    status = editor.status.value.split("<br>")[0].split(" · ")
    assert status[0] == "1 key" and any(p.startswith("autosaved ") for p in status)   # said once true


def test_body_translation_slider_moves_the_root(editor):
    editor.sliders["HumanoidRoot.tx"].value = 0.4
    editor.wait()
    assert editor.session.pose.root_position[0] == pytest.approx(0.4)
    assert saved(editor)["keys"][0]["root_position"][0] == pytest.approx(0.4)


def test_scrubbing_shows_interpolated_poses_and_sets_the_sliders(editor):
    editor.buttons["set_key"].click()                                  # the rest pose as key 0
    editor.frame_slider.value = 20
    editor.sliders["r_knee.x"].value = 80
    editor.frame_slider.value = 10
    editor.wait()
    assert not editor.session.is_key and "interpolated" in editor.frame_label.value
    assert editor.sliders["r_knee.x"].value == pytest.approx(40, abs=0.01)
    editor.buttons["next_key"].click()
    assert editor.frame_slider.value == 20
    editor.buttons["previous_key"].click()
    assert editor.frame_slider.value == 0


def test_key_buttons_and_undo_redo(editor):
    editor.sliders["l_hip.x"].value = -30                               # key at 0
    editor.frame_slider.value = 15
    editor.buttons["copy_previous"].click()
    assert editor.keys.frames == [0, 15]
    assert editor.sliders["l_hip.x"].value == pytest.approx(-30)
    editor.sliders["r_knee.x"].value = 20                               # the joint last touched
    editor.joint_picker.value = "l_hip"                                 # ... then this one
    editor.buttons["reset_joint"].click()
    assert editor.sliders["l_hip.x"].value == 0
    assert editor.sliders["r_knee.x"].value == 20                       # not the whole body
    assert "reset l_hip" in editor.status.value                         # and it says which
    editor.buttons["undo"].click()
    assert editor.sliders["l_hip.x"].value == pytest.approx(-30)
    editor.buttons["delete_key"].click()
    assert editor.keys.frames == [0]
    editor.buttons["undo"].click()
    editor.buttons["redo"].click()
    assert [k["frame"] for k in saved(editor)["keys"]] == [0]
    editor.buttons["delete_key"].click()                              # no key here now: refused politely
    assert "no key at frame 15" in editor.status.value


def test_status_shows_key_count_and_the_over_half_turn_warning(editor):
    editor.buttons["set_key"].click()
    editor.frame_slider.value = 30
    editor.sliders["HumanoidRoot.y"].value = 270
    editor.wait()
    assert "2 keys" in editor.status.value
    assert "more than half a turn" in editor.status.value and "frame 15" in editor.status.value


def test_the_go_to_list_takes_you_to_the_frame_for_the_extra_key(editor):
    assert editor.jump.layout.display == "none"                      # nothing to list yet
    editor.buttons["set_key"].click()
    editor.frame_slider.value = 30
    editor.sliders["HumanoidRoot.y"].value = 270
    editor.wait()
    labels = [label for label, _ in editor.jump.options]
    assert labels == ["⚠    15 · over half turn · HumanoidRoot"] and editor.jump.layout.display is None
    assert editor.jump.value is None                                 # listing does not jump
    entry = editor.jump.options[0][1]
    editor.jump.value = entry
    assert editor.session.frame == 15 and editor.jump.value is None  # cleared: pick it again
    editor.frame_slider.value = 3
    editor.jump.value = entry
    assert editor.session.frame == 15
    editor.sliders["HumanoidRoot.y"].value = 135                      # the extra key: halfway
    editor.wait()
    assert 15 in editor.keys.frames and editor.jump.options == ()


def test_sliders_are_not_recomputed_while_dragging(editor):
    # at gimbal lock a decomposition would give other angles; the entered ones stay
    editor.sliders["l_shoulder.y"].value = 90
    editor.sliders["l_shoulder.x"].value = 30
    editor.sliders["l_shoulder.z"].value = 20
    editor.wait()
    assert [editor.sliders[f"l_shoulder.{a}"].value for a in "xyz"] == [30, 90, 20]


def test_views_and_opacity_change_the_image(editor):
    editor.sliders["l_knee.x"].value = 45
    editor.wait()
    images = {}
    for view in ("mesh", "skeleton", "video"):
        editor.view_picker.value = view
        editor.wait()
        images[view] = editor.image.value
    assert len(set(images.values())) == 3
    editor.view_picker.value = "mesh"
    editor.opacity.value = 0.2
    editor.wait()
    assert editor.image.value != images["mesh"]


def test_slider_events_from_other_threads_all_land(editor):
    """JupyterLab 4.6 + ipykernel 7 deliver widget callbacks on a subshell thread."""
    seen = []
    for angle in range(-10, -101, -10):
        t = threading.Thread(target=lambda a=angle: setattr(editor.sliders["r_elbow.x"], "value", a))
        t.start()
        t.join()
        editor.wait()
        seen.append(editor.image.value)
    assert len(set(seen)) == len(seen)                                  # every move drew a new image
    assert editor.sliders["r_elbow.x"].value == -100


def test_reopening_restores_the_session(clip, tmp_path):
    path = tmp_path / "k.humocap.json"
    ed = PoseEditor(clip, path)
    ed.sliders["skullbase.y"].value = 25
    ed.frame_slider.value = 12
    ed.sliders["skullbase.y"].value = -25
    ed.method_picker.value = "spline"
    ed.view_picker.value = "skeleton"
    ed.joint_picker.value = "skullbase"
    ed.opacity.value = 0.5
    ed.frame_slider.value = 7
    ed.close()
    again = PoseEditor(clip, path)
    try:
        assert again.keys.frames == [0, 12]
        assert (again.session.frame, again.method_picker.value, again.view_picker.value,
                again.joint_picker.value, again.opacity.value) == (7, "spline", "skeleton", "skullbase", 0.5)
        assert again.keys[12] == KeyframeSet.load(path)[12]
    finally:
        again.close()


def test_reopening_against_another_video_is_detected(clip, tmp_path):
    path = tmp_path / "k.humocap.json"
    ed = PoseEditor(clip, path)
    ed.sliders["vl5.x"].value = 10
    ed.close()
    other = tmp_path / "other.mp4"
    write_video(other, [np.full((240, 320, 3), 90, np.uint8)] * 40, fps=20)
    again = PoseEditor(VideoSource(other), path)
    try:
        assert "another video" in again.status.value
    finally:
        again.close()


def test_export_overlay_video_is_the_interpolated_motion_drawn_on_every_frame(editor, tmp_path):
    editor.sliders["l_knee.x"].value = 60
    editor.frame_slider.value = 30
    editor.sliders["l_elbow.x"].value = -90
    editor.wait()
    motion = editor.session.motion()
    for view, codec in (("skeleton", None), ("mesh", None), ("mesh", "h264")):
        out = editor.export_video(tmp_path / f"overlay_{view}_{codec}.mp4", view=view, opacity=1.0,
                                  progress=False, codec=codec)
        with VideoSource(out, cache_mb=0) as v:
            assert (len(v), v.size) == (40, (320, 240))
            for f in (0, 17, 30, 39):
                want = editor._worker.run(lambda scene, f=f, view=view: editor.compose(
                    scene, f, motion.pose(f), view, 1.0, editor.camera))
                plain = editor.video.frame(f).astype(int)
                drawn = np.abs(want.astype(int) - plain).max(axis=-1) > 60   # the model's pixels
                assert drawn.sum() > 150
                got = v.frame(f).astype(int)
                # MPEG-4 is lossy, but the model's colours (not channel-swapped) are where they should be
                assert np.abs(got - want)[drawn].mean() < 25, (view, f)
                assert np.abs(got - plain).max(axis=-1)[drawn].mean() > 45, (view, f)


def test_browser_echoes_of_slider_values_are_not_edits(editor):
    """The browser snaps values onto the slider grid and sends them back (ipywidgets 8)."""
    editor.buttons["set_key"].click()
    editor.frame_slider.value = 30
    editor.sliders["l_elbow.x"].value = -23.5
    editor.frame_slider.value = 11                                     # an interpolated, off-grid pose
    shown = editor.sliders["l_elbow.x"].value
    assert shown % 0.5 == 0                                            # set on the grid
    for key in ("l_elbow.x", "HumanoidRoot.tx"):
        editor.sliders[key].value = editor.sliders[key].value + 3.55e-15  # the echo
    editor.wait()
    assert editor.keys.frames == [0, 30]                               # looking changed nothing
    editor.sliders["l_elbow.x"].value = shown - 0.5                    # one real step
    editor.wait()
    assert editor.keys.frames == [0, 11, 30]


def test_view_state_is_saved_without_a_key_change(editor):
    editor.sliders["l_knee.x"].value = 10
    editor.wait()
    editor.frame_slider.value = 25
    editor.method_picker.value = "nlerp"
    assert saved(editor)["editor"]["frame"] == 25 and saved(editor)["editor"]["method"] == "nlerp"
    assert [k["frame"] for k in saved(editor)["keys"]] == [0]


def test_export_refuses_to_overwrite_the_video(editor):
    editor.buttons["set_key"].click()                                  # something to export
    before = editor.video.path.read_bytes()
    with pytest.raises(HumocapError, match="that is the input video"):
        editor.export_video(editor.video.path, progress=False)
    assert editor.video.path.read_bytes() == before


def test_export_refuses_a_codec_before_any_work(editor, tmp_path):
    editor.buttons["set_key"].click()
    with pytest.raises(HumocapError, match=r"overlay\.avi: codec: expected one of .* got 'h264'"):
        editor.export_video(tmp_path / "overlay.avi", codec="h264")     # progress bar: not shown
    assert list(tmp_path.glob("*overlay*")) == []


def test_a_shorter_video_keeps_every_key_and_says_which_lie_past_its_end(clip, tmp_path):
    # before: the editor set keys.n_frames = len(video) and its next autosave wrote a file
    # that KeyframeSet.load refused ("frame 150 is outside the video")
    from humocap import Pose, Skeleton
    sk = Skeleton.humanoid()
    path = tmp_path / "long.humocap.json"
    keys = KeyframeSet(sk, 20, 200)
    keys.set(10, Pose.rest(sk))
    keys.set(150, Pose.rest(sk).with_joint(sk, "l_elbow", [-60, 0, 0], degrees=True))
    keys.save(path)
    ed = PoseEditor(clip, path)                                   # the clip has 40 frames
    try:
        ed.wait()
        assert "keys at frames 150 lie past its end" in ed.notice
        assert any("key at frame 150 is outside the video" in str(w)
                   for w in ed.keys.check(video_frames=len(ed.video)))
        ed.go_to(10)
        ed.session.set_joint("l_knee", np.radians([20.0, 0, 0]))  # an edit: autosaved
        ed.session.flush()
        out = ed.export_video(tmp_path / "over.mp4", view="skeleton", progress=False)   # one pose a frame
        with VideoSource(out) as v:
            assert len(v) == len(ed.video) == 40
    finally:
        ed.close()
    back = KeyframeSet.load(path)                                 # the file still opens...
    assert back.frames == [10, 150] and back.n_frames == 200     # ...with every key


def test_undo_after_a_focal_change_restores_the_focal_not_the_pose(editor):
    # before: the focal change was not in the history, and undo took back the pose edit before it
    editor.go_to(5)
    editor.sliders["l_elbow.x"].value = -45.0
    editor.wait()
    pose_after_edit = editor.session.pose
    focal0 = editor.camera.focal
    motions = editor.session.motion("slerp")                    # cached interpolation
    editor.focal.value = focal0 * 1.5
    editor.wait()
    assert editor.camera.focal == pytest.approx(focal0 * 1.5, rel=1e-3)
    assert editor.session.motion("slerp") is motions            # a camera change is not a key change
    editor.buttons["undo"].click()
    editor.wait()
    assert editor.camera.focal == pytest.approx(focal0)         # the focal comes back...
    assert editor.focal.value == pytest.approx(focal0, rel=1e-3)
    assert editor.session.pose == pose_after_edit               # ...and the pose edit stays
    assert saved(editor)["camera"]["focal"] == pytest.approx(focal0)


def test_a_second_editor_on_the_same_file_is_told_and_offered_the_ways_out(clip, tmp_path):
    # before: both editors said "autosaved" and the last writer's keys silently won.  Another
    # writer is another kernel's editor: here a session of its own (an editor made in this
    # kernel on the same file closes the first one instead, see below)
    from humocap.session import PoseSession

    path = tmp_path / "shared.humocap.json"
    b = PoseEditor(clip, path)
    b.wait()
    b.session.flush()
    a = PoseSession.open(path)
    try:
        a.go_to(3)
        a.set_joint("l_knee", [30.0, 0.0, 0.0], degrees=True)
        a.flush()                                                  # A's key is in the file
        b.go_to(9)
        b.sliders["l_elbow.x"].value = -60.0
        with pytest.raises(HumocapError, match="NOT overwritten"):
            b.wait()                                               # B's write is refused...
        b._update_status()
        assert "NOT SAVED: another editor changed the key file" in b.status.value
        assert b.conflict_row.layout.display == ""                 # ...and the ways out are shown
        assert [k["frame"] for k in json.loads(path.read_text())["keys"]] == [3]   # A's keys are intact
        b.buttons["merge"].click()
        b.session.flush()
        assert [k["frame"] for k in json.loads(path.read_text())["keys"]] == [3, 9]   # both
        b._update_status()
        assert b.conflict_row.layout.display == "none" and "NOT SAVED" not in b.status.value
    finally:
        for ed in (b, a):
            try:
                ed.close()
            except HumocapError:                                   # A is now the stale one
                pass
