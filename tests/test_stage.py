"""The editor's camera and subject controls (humocap.widgets.stage), without a browser: each
slider does what its label says, measured on the session's camera and model, and is one
undoable, saved edit."""

from __future__ import annotations

import math

import numpy as np
import pytest

from humocap import KeyframeSet, Pose, Skeleton, forward_kinematics
from humocap.camera import Camera, Placement
from humocap.session import PoseSession
from humocap.widgets.stage import StagePanel


@pytest.fixture
def stage(tmp_path):
    sk = Skeleton.humanoid(1.75)
    cam = Camera.default(1280, 720)
    keys = KeyframeSet(sk, 25, 100, camera=cam.to_dict())
    keys.set(0, Pose.from_euler(sk, [0.2, 0.93, -0.3], np.radians(np.full((len(sk), 3), 8.0))))
    session = PoseSession(keys, tmp_path / "stage.humocap.json")
    changes: list[str] = []
    panel = StagePanel(session, on_change=changes.append)
    yield panel, session, changes
    session.close()


def move(panel: StagePanel, key: str, value: float) -> None:
    panel.sliders[key].value = value            # as the browser sets it


def pelvis_pixel(session: PoseSession) -> np.ndarray:
    return session.camera.project(np.asarray(session.pose.root_position))


@pytest.mark.parametrize("key, field, value", [("camera_height", "height", 2.4), ("camera_distance", "distance", 6.5),
                                               ("camera_tilt", "tilt", 20.0)])
def test_camera_height_distance_and_tilt_place_the_camera(stage, key, field, value):
    panel, session, changes = stage
    move(panel, key, value)
    got = getattr(Placement.from_camera(session.camera, session.pose.root_position), field)
    assert (math.degrees(got) if field == "tilt" else got) == pytest.approx(value, abs=1e-9)
    assert changes == ["camera"]
    # measured independently: the camera centre's height, its horizontal distance, its pitch
    c = session.camera.position
    root = np.asarray(session.pose.root_position)
    if field == "height":
        assert c[1] == pytest.approx(value)
    if field == "distance":
        assert np.hypot(c[0] - root[0], c[2] - root[2]) == pytest.approx(value)
    if field == "tilt":
        axis = np.asarray(session.camera.rotation)[2]            # optical axis in the world
        assert math.degrees(math.asin(-axis[1])) == pytest.approx(value)
    session.undo()
    assert session.camera == Camera.default(1280, 720)


def test_focal_zooms_about_the_model(stage):
    panel, session, _ = stage
    before = pelvis_pixel(session)
    head = session.skeleton.index("skullbase")
    tf = forward_kinematics(session.skeleton, session.pose.root_position, session.pose.rotations)[0]
    size = np.linalg.norm(session.camera.project(tf[head]) - before)
    move(panel, "focal", session.camera.focal * 1.5)
    np.testing.assert_allclose(pelvis_pixel(session), before, atol=1e-6)      # stays where it is
    grown = np.linalg.norm(session.camera.project(tf[head]) - pelvis_pixel(session))
    assert grown / size == pytest.approx(1.5, rel=0.02)                        # and grows


def test_depth_changes_size_not_place(stage):
    panel, session, changes = stage
    before = pelvis_pixel(session)
    move(panel, "depth", 7.0)
    np.testing.assert_allclose(pelvis_pixel(session), before, atol=1e-6)
    assert float(session.camera.depth(session.pose.root_position)) == pytest.approx(7.0)
    assert changes == ["pose"]


def test_subject_height_and_a_segment_scale_resize_the_model_and_undo(stage, tmp_path):
    panel, session, changes = stage
    rotations = session.keys[0].rotations.copy()
    move(panel, "subject_height", 1.60)
    assert session.skeleton.height == pytest.approx(1.60, abs=0.005)
    move(panel, "scale:l_elbow", 1.2)                     # the forearm, both sides (left = right)
    sk = session.skeleton
    assert sk.segment_length("l_elbow") == pytest.approx(sk.segment_length("r_elbow"))
    assert np.array_equal(session.keys[0].rotations, rotations)
    assert changes == ["skeleton", "skeleton"]
    session.save()
    assert KeyframeSet.load(session.path).skeleton == sk
    session.undo()
    assert session.skeleton.height == pytest.approx(1.75, abs=0.005)


def test_place_puts_the_pelvis_or_the_feet_on_the_click(stage):
    panel, session, _ = stage
    assert not panel.click((300.0, 400.0))                # place is off: the click is not ours
    panel.place.value = "pelvis"
    depth = float(session.camera.depth(session.pose.root_position))
    assert panel.click((300.0, 400.0))
    np.testing.assert_allclose(pelvis_pixel(session), (300.0, 400.0), atol=1e-6)
    assert float(session.camera.depth(session.pose.root_position)) == pytest.approx(depth)
    panel.place.value = "feet"
    assert panel.click((700.0, 650.0))
    sk, pose = session.skeleton, session.pose
    pts = sk.point_positions(forward_kinematics(sk, pose.root_position, pose.rotations)[1])
    heels = pts[[sk.point_names.index("l_calcaneus_posterior_pt"), sk.point_names.index("r_calcaneus_posterior_pt")]]
    np.testing.assert_allclose(session.camera.project(heels.mean(axis=0)), (700.0, 650.0), atol=1e-6)
    panel.click((700.0, 10.0))                            # above the horizon: told, nothing moves
    assert "floor" in panel.notice.value or "horizon" in panel.notice.value


def test_a_value_echoed_by_the_browser_is_not_an_edit(stage):
    panel, session, changes = stage
    s = panel.sliders["camera_height"]
    s.value = s.value + s.step / 4
    assert changes == [] and not session.can_undo
