"""PoseEditor's camera and subject controls, replay and body-term labels, driven in-process
(what the browser sends), without a browser.

The clip is 320×240 and the editor shows it at 160×120 (``max_width=160``): a click at display
pixel ``(u, v)`` is video pixel ``((u + 0.5) · 2 - 0.5, (v + 0.5) · 2 - 0.5)``.
"""

from __future__ import annotations

import numpy as np
import pytest

from humocap.video import VideoSource


def pelvis_on_display(ed) -> np.ndarray:
    return ed.display_camera.project(np.asarray(ed.session.pose.root_position, float))


def test_the_stage_panel_is_in_the_control_column_and_its_focal_is_the_editors(editor):
    assert editor.stage.widget in editor.stage_box.children
    assert editor.focal is editor.stage.sliders["focal"]
    stack, found = [editor.widget], False
    while stack:
        w = stack.pop()
        found |= w is editor.stage_box
        stack.extend(getattr(w, "children", ()))
    assert found


def test_a_camera_slider_moves_the_display_camera_and_the_image(editor):
    before_cam, before_img = editor.display_camera, editor.image.value
    before_px = pelvis_on_display(editor)
    s = editor.stage.sliders["camera_height"]
    s_before = s.value
    s.value = s.value + 1.0                        # the camera one metre higher
    editor.wait()
    after = editor.display_camera
    assert after.size == before_cam.size == (160, 120)
    assert after.position[1] == pytest.approx(before_cam.position[1] + 1.0, abs=1e-6)
    assert pelvis_on_display(editor)[1] > before_px[1] + 1      # looking down on it: lower in the image
    assert editor.image.value != before_img
    assert editor._render_error is None
    editor.buttons["undo"].click()                 # undoable, and the slider follows
    editor.wait()
    assert editor.display_camera.position[1] == pytest.approx(before_cam.position[1], abs=1e-6)
    assert s.value == pytest.approx(s_before, abs=s.step)     # the slider shows it again


def test_a_placement_click_moves_the_model_there(editor):
    editor.stage.place.value = "pelvis"
    u, v = 40.0, 70.0                              # display pixels, away from the model
    assert np.linalg.norm(pelvis_on_display(editor) - (u, v)) > 10
    depth = editor.camera.depth(np.asarray(editor.session.pose.root_position))
    before = editor.image.value
    editor.image.handle_message({"type": "click", "u": u, "v": v})
    editor.wait()
    # in the video's pixels the pelvis is where the click was: (u + 0.5) * 2 - 0.5
    px = editor.camera.project(np.asarray(editor.session.pose.root_position, float))
    np.testing.assert_allclose(px, [(u + 0.5) * 2 - 0.5, (v + 0.5) * 2 - 0.5], atol=0.05)
    assert editor.camera.depth(np.asarray(editor.session.pose.root_position)) == pytest.approx(depth)
    root = editor.session.pose.root_position
    assert editor.sliders["HumanoidRoot.tx"].value == pytest.approx(root[0], abs=0.003)   # the sliders follow
    assert editor.image.value != before
    assert editor.session.is_key                   # a pose edit (auto key)
    assert editor._handles.last_click is None      # a placement, not a click for the handles


def test_a_click_with_place_off_goes_to_the_handles(editor):
    root = editor.session.pose.root_position.copy()
    editor.image.handle_message({"type": "click", "u": 40.0, "v": 70.0})
    editor.wait()
    assert editor._handles.last_click == pytest.approx(((40 + 0.5) * 2 - 0.5, (70 + 0.5) * 2 - 0.5))
    np.testing.assert_array_equal(editor.session.pose.root_position, root)


def test_a_size_change_rebuilds_the_scene_and_the_model_grows(editor):
    scene = editor._worker.scene
    assert scene.builds == 1
    img0 = editor.image.value
    h0 = editor.skeleton.height
    editor.stage.sliders["subject_height"].value = round(h0 + 0.4, 2)
    editor.wait()
    assert editor.skeleton.height == pytest.approx(h0 + 0.4, abs=0.01)
    assert scene.builds == 2 and scene.scene.skeleton is editor.skeleton
    assert editor._render_error is None
    assert editor.image.value != img0
    # the shaded model covers more of the frame than before (a taller person at the same place)
    frame = editor.compose(editor._worker.scene, editor.session.frame, editor.session.pose, "video", 1.0,
                           editor.display_camera)
    grown = editor._worker.run(lambda sc: editor.compose(sc, editor.session.frame, editor.session.pose,
                                                         "mesh", 1.0, editor.display_camera))
    editor.buttons["undo"].click()
    editor.wait()
    small = editor._worker.run(lambda sc: editor.compose(sc, editor.session.frame, editor.session.pose,
                                                         "mesh", 1.0, editor.display_camera))
    assert editor.skeleton.height == pytest.approx(h0)
    assert editor.stage.sliders["subject_height"].value == pytest.approx(h0, abs=0.01)

    def covered(img):
        return int((np.abs(img.astype(int) - frame.astype(int)).sum(axis=2) > 30).sum())
    assert covered(grown) > covered(small) * 1.1


def test_replay_builds_a_preview_of_every_frame_and_goes_where_it_paused(editor, tmp_path):
    editor.view_picker.value = "skeleton"
    editor.go_to(3)
    editor.sliders["l_elbow.x"].value = -60.0     # a key: something to replay
    editor.replay(wait=True)
    assert editor.replay_error is None
    assert editor.replaying and editor.player.playing and editor.player.frame == 3
    data = editor.player.src
    (tmp_path / "p.mp4").write_bytes(data)
    with VideoSource(tmp_path / "p.mp4") as back:
        assert len(back) == len(editor.video) == 20
        assert back.size == (160, 120)
    editor.player.frame = 14                       # what the page sets when the user pauses
    editor.player.playing = False
    assert editor.session.frame == 14 and editor.frame_slider.value == 14
    assert not editor.replaying and editor.image.layout.display == ""
    editor.replay(wait=True)                       # nothing changed: the same preview
    assert editor.player.src is data and editor.player.frame == 14
    editor.player.playing = False
    editor.sliders["l_elbow.x"].value = -30.0     # an edit: a new preview
    editor.replay(wait=True)
    assert editor.player.src != data


def test_replay_without_a_key_says_so(editor):
    editor.buttons["replay"].click()
    assert "no key yet" in editor.status.value and not editor.replaying


def test_replay_of_the_mesh_runs_on_the_render_thread(editor, tmp_path):
    editor.sliders["r_knee.x"].value = 40.0
    editor.replay(wait=True)
    assert editor.replay_error is None and editor.replaying
    (tmp_path / "m.mp4").write_bytes(editor.player.src)
    with VideoSource(tmp_path / "m.mp4") as back:
        assert len(back) == 20


def test_slider_labels_are_in_body_terms_and_keep_the_technical_name_in_the_tooltip(editor):
    s = editor.sliders["l_elbow.x"]
    assert s.description == "Left elbow · bend −"
    assert "l_elbow" in s.tooltip
    assert editor.sliders["HumanoidRoot.y"].description == "Body · turn (left +)"
    assert editor.sliders["HumanoidRoot.tz"].description == "Body · move toward camera +"
    longest = max(len(sl.description) for sl in editor.sliders.values())
    width = int(s.style.description_width.removesuffix("px"))
    assert width >= 7 * longest                    # ~7 px a character: nothing cut
