"""Camera and subject controls: focal about the model, Placement (height, distance, tilt ...)
to and from a camera's pose, and placing the subject on a pixel, on the floor, at a depth.

Expected values come from the old camera's own projections or from geometry written
here, never from the function under test.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import quats
from hypothesis import assume, given
from hypothesis import strategies as st

from humocap.camera import Camera, Placement, move_to_depth, place_at_pixel, place_on_floor
from humocap.errors import HumocapError
from humocap.rotations import matrix_from_quat

focals = st.floats(50, 5000)
depths = st.floats(0.5, 30)
slopes = st.floats(-1.2, 1.2)                 # x/z and y/z of a point in view (about ±50°)
angles = st.floats(-math.pi + 1e-3, math.pi - 1e-3)
coords = st.floats(-20, 20)


@st.composite
def cameras(draw) -> Camera:
    q = draw(quats)
    t = [draw(coords) for _ in range(3)]
    w, h = draw(st.integers(64, 2000)), draw(st.integers(64, 2000))
    return Camera(w, h, draw(focals), draw(st.floats(0, w)), draw(st.floats(0, h)), matrix_from_quat(q), t)


@st.composite
def in_view(draw, cam: Camera) -> np.ndarray:
    """A world point in front of `cam` (depth 0.5 to 30 m, within about 50° of its axis)."""
    z = draw(depths)
    pc = np.array([draw(slopes) * z, draw(slopes) * z, z])
    return (pc - cam.translation) @ cam.rotation             # rotation.T @ (pc - t)


def same_depth_neighbour(cam: Camera, p: np.ndarray, du: float, dv: float) -> np.ndarray:
    """A world point at the depth of `p`, offset by (du, dv) metres along the camera's axes."""
    return p + du * cam.rotation[0] + dv * cam.rotation[1]


def angle_gap(a: float, b: float) -> float:
    return abs(math.remainder(a - b, 2 * math.pi))


# ----------------------------------------------------------------------------- focal
@given(data=st.data(), cam=cameras(), focal=focals)
def test_focal_about_a_point_keeps_its_pixel_and_scales_the_model_about_it(data, cam, focal):
    a = data.draw(in_view(cam))
    b = same_depth_neighbour(cam, a, 0.3, -0.2)
    zoomed = cam.with_focal(focal, about=a)
    np.testing.assert_allclose(zoomed.project(a), cam.project(a), rtol=0, atol=1e-6)
    ua, ub = cam.project(a), cam.project(b)
    np.testing.assert_allclose(zoomed.project(b), ua + (ub - ua) * focal / cam.focal, rtol=0, atol=1e-6)
    assert zoomed.focal == focal and (zoomed.cx, zoomed.cy, zoomed.size) == (cam.cx, cam.cy, cam.size)
    np.testing.assert_array_equal(zoomed.rotation, cam.rotation)          # orientation kept
    assert zoomed.depth(a) == pytest.approx(cam.depth(a), abs=1e-9)       # and the depth


def test_focal_without_about_still_zooms_about_the_principal_point():
    cam = Camera.default(640, 360)
    assert cam.with_focal(900.0) == Camera(640, 360, 900.0, cam.cx, cam.cy, cam.rotation, cam.translation)


@pytest.mark.parametrize("focal, about, match", [
    (0.0, [0, 1, 0], "focal"), (math.nan, [0, 1, 0], "focal"), (500.0, [0, 1, math.nan], "about"),
    (500.0, [0, 1], "about"), (500.0, [0, 1, 10], "about.*not in front"),
])
def test_focal_about_rejects_bad_input(focal, about, match):
    with pytest.raises(HumocapError, match=match):
        Camera.default(640, 360).with_focal(focal, about=about)   # the default camera is at z = 3.4


# ----------------------------------------------------------------------------- rays
@given(data=st.data(), cam=cameras())
def test_unproject_and_ray_invert_project(data, cam):
    p = data.draw(in_view(cam))
    uv, z = cam.project(p), cam.depth(p)
    np.testing.assert_allclose(cam.unproject(uv, z), p, rtol=0, atol=1e-9)
    d = cam.ray(uv)
    assert np.linalg.norm(d) == pytest.approx(1.0)
    np.testing.assert_allclose(cam.project(cam.position + 2.5 * d), uv, rtol=0, atol=1e-6)
    assert cam.depth(cam.position + d) > 0                                # every ray looks forward


def test_rays_and_unproject_keep_batch_dimensions():
    cam = Camera.default(640, 360)
    uv = np.random.default_rng(7).uniform(0, 360, (4, 5, 2))
    assert cam.ray(uv).shape == (4, 5, 3) and cam.unproject(uv, np.full((4, 5), 2.0)).shape == (4, 5, 3)
    np.testing.assert_allclose(cam.unproject(uv, 3.0)[2, 1], cam.unproject(uv[2, 1], 3.0))


# ----------------------------------------------------------------------------- the subject
@given(data=st.data(), cam=cameras())
def test_place_at_pixel_lands_the_anchor_on_the_click_at_the_same_depth(data, cam):
    a = data.draw(in_view(cam))
    b = same_depth_neighbour(cam, a, -0.25, 0.4)
    root = a + np.array([0.1, -0.9, 0.05])
    click = np.array([data.draw(st.floats(0, cam.width)), data.draw(st.floats(0, cam.height))])
    new = place_at_pixel(cam, root, a, click)
    moved = new - root                                    # a root translation moves every point by it
    np.testing.assert_allclose(cam.project(a + moved), click, rtol=0, atol=1e-6)
    assert cam.depth(a + moved) == pytest.approx(cam.depth(a), abs=1e-9)
    # the size stays: a neighbour at the same depth keeps its offset from the anchor in the image
    np.testing.assert_allclose(cam.project(b + moved) - click, cam.project(b) - cam.project(a), rtol=0, atol=1e-6)


@given(data=st.data(), cam=cameras(), factor=st.floats(0.2, 5))
def test_depth_change_keeps_the_anchors_pixel_and_changes_the_size(data, cam, factor):
    a = data.draw(in_view(cam))
    b = same_depth_neighbour(cam, a, 0.2, 0.3)
    root = a + np.array([0.0, -0.9, 0.0])
    depth = float(cam.depth(a)) * factor
    moved = move_to_depth(cam, root, a, depth) - root
    np.testing.assert_allclose(cam.project(a + moved), cam.project(a), rtol=0, atol=1e-6)
    assert cam.depth(a + moved) == pytest.approx(depth, abs=1e-9)
    # the image of the model scales by old depth / new depth about the anchor
    ua = cam.project(a)
    np.testing.assert_allclose(cam.project(b + moved) - ua, (cam.project(b) - ua) / factor, rtol=0, atol=1e-6)


def test_place_on_floor_stands_the_foot_where_the_clicked_ray_meets_the_floor():
    cam = Camera.default(640, 360)
    root, heel = np.array([0.3, 0.93, -0.5]), np.array([0.35, 0.02, -0.45])
    rng = np.random.default_rng(7)
    for _ in range(50):
        click = np.array([rng.uniform(0, 639), rng.uniform(200, 359)])   # below the horizon
        moved = place_on_floor(cam, root, heel, click) - root
        foot = heel + moved
        assert foot[1] == pytest.approx(0.0, abs=1e-9)
        np.testing.assert_allclose(cam.project(foot), click, rtol=0, atol=1e-6)
    raised = place_on_floor(cam, root, heel, [320.0, 340.0], floor_height=0.4) - root
    assert (heel + raised)[1] == pytest.approx(0.4, abs=1e-9)


@pytest.mark.parametrize("call, match", [
    (lambda c: place_at_pixel(c, [0, 0.9, 0], [0, 0.9, 0], [math.nan, 3]), "pixel"),
    (lambda c: place_at_pixel(c, [0, 0.9, 0], [0, 0.9, 0], [3, 4, 5]), "pixel"),
    (lambda c: place_at_pixel(c, [0, 0.9], [0, 0.9, 0], [3, 4]), "root_position"),
    (lambda c: place_at_pixel(c, [0, 0.9, 0], [0, 0.9, 9.0], [3, 4]), "anchor.*not in front"),
    (lambda c: place_at_pixel("camera", [0, 0.9, 0], [0, 0.9, 0], [3, 4]), "camera"),
    (lambda c: move_to_depth(c, [0, 0.9, 0], [0, 0.9, 0], 0.0), "depth"),
    (lambda c: move_to_depth(c, [0, 0.9, 0], [0, 0.9, 0], -2.0), "depth"),
    (lambda c: move_to_depth(c, [0, 0.9, 0], [0, 0.9, 0], math.nan), "depth"),
    (lambda c: move_to_depth(c, [0, 0.9, 0], [0, 0.9, 20.0], 2.0), "anchor"),
    (lambda c: place_on_floor(c, [0, 0.9, 0], [0, 0, 0], [320, 0]), "pixel.*floor"),
    (lambda c: place_on_floor(c, [0, 0.9, 0], [0, 0, 0], [320, 340], floor_height=5.0), "pixel.*floor"),
    (lambda c: place_on_floor(c, [0, 0.9, 0], [0, 0, 0], [320, 340], floor_height=math.inf), "floor_height"),
    (lambda c: c.unproject([3, 4], 0.0), "depth"),
    (lambda c: c.ray([3, math.inf]), "pixel"),
])
def test_subject_controls_reject_bad_input_by_name(call, match):
    with pytest.raises(HumocapError, match=match):
        call(Camera.default(640, 360))


# ----------------------------------------------------------------------------- placement
placements = st.builds(Placement, height=st.floats(-3, 12), distance=st.floats(0.1, 50),
                       tilt=st.floats(-1.55, 1.55), heading=angles, pan=angles, roll=angles)
subjects = st.builds(lambda x, y, z: np.array([x, y, z]), coords, coords, coords)


@given(p=placements, s=subjects)
def test_placement_round_trips_through_a_camera(p, s):
    cam = p.camera(Camera(640, 360, 500.0), s)
    back = Placement.from_camera(cam, s)
    for name in ("height", "distance"):
        assert getattr(back, name) == pytest.approx(getattr(p, name), abs=1e-9)
    for name in ("tilt", "heading", "pan", "roll"):
        assert angle_gap(getattr(back, name), getattr(p, name)) < 1e-9, name


@given(cam=cameras(), s=subjects)
def test_any_camera_round_trips_through_a_placement(cam, s):
    c = cam.position
    assume(math.hypot(c[0] - s[0], c[2] - s[2]) > 1e-3 and abs(cam.rotation[2, 1]) < 0.9999)
    again = Placement.from_camera(cam, s).camera(cam, s)
    np.testing.assert_allclose(again.rotation, cam.rotation, rtol=0, atol=1e-9)
    np.testing.assert_allclose(again.translation, cam.translation, rtol=0, atol=1e-9)


@given(p=placements, s=subjects)
def test_placement_means_what_its_fields_say(p, s):
    cam = p.camera(Camera(640, 360, 500.0), s)
    c = cam.position
    assert c[1] == pytest.approx(p.height, abs=1e-9)                         # height above the floor
    assert math.hypot(c[0] - s[0], c[2] - s[2]) == pytest.approx(p.distance, abs=1e-9)
    assert angle_gap(math.atan2(c[0] - s[0], c[2] - s[2]), p.heading) < 1e-9  # 0 on +Z, + towards +X
    forward = cam.rotation[2]                                                # optical axis in the world
    assert math.asin(-forward[1]) == pytest.approx(p.tilt, abs=1e-9)         # + looks down


def test_level_placement_looking_at_the_subject():
    s = np.array([0.5, 0.0, -1.0])
    cam = Placement(1.5, 4.0, 0.0, heading=0.7).camera(Camera(640, 360, 500.0), s)
    for y in (0.0, 0.9, 1.8):                                      # the subject's axis: the centre column
        assert cam.project(s + [0, y, 0])[0] == pytest.approx(cam.cx, abs=1e-9)
    assert cam.project(s + [0, 1.5, 0])[1] == pytest.approx(cam.cy, abs=1e-9)   # level: at its height, centre
    assert cam.project(s + [0, 1.8, 0])[1] < cam.cy                              # world up is image up


def test_the_signs_of_tilt_pan_and_roll():
    base, s = Camera(640, 360, 500.0), np.zeros(3)
    at_eye = s + [0, 1.5, 0]
    tilted = Placement(1.5, 4.0, math.radians(10)).camera(base, s)
    assert tilted.project(at_eye)[1] < tilted.cy                 # looking down: the subject rises in the image
    panned = Placement(1.5, 4.0, 0.0, pan=math.radians(10)).camera(base, s)
    assert panned.project(at_eye)[0] < panned.cx                 # turned right: the subject moves left
    rolled = Placement(1.5, 4.0, 0.0, roll=math.radians(10)).camera(base, s)
    right_of_centre = s + [1.0, 1.5, 0]                          # image right at heading 0 is world +X
    assert rolled.project(right_of_centre)[1] < rolled.cy        # clockwise camera: the picture turns counter-clockwise
    aimed = Placement.aimed(2.5, 4.0, 0.9).camera(base, s)
    np.testing.assert_allclose(aimed.project(s + [0, 0.9, 0]), [aimed.cx, aimed.cy], atol=1e-9)


def test_the_default_camera_is_a_level_placement_in_front():
    cam = Camera.default(640, 360, subject_height=1.75)
    p = Placement.from_camera(cam, [0.0, 0.93, 0.0])
    assert (p.heading, p.pan, p.roll) == pytest.approx((0, 0, 0), abs=1e-12)
    assert p.height == pytest.approx(1.1) and p.distance == pytest.approx(cam.position[2])
    assert p.tilt == pytest.approx(math.atan2(1.1 - 0.875, cam.position[2]))


@pytest.mark.parametrize("kwargs, match", [
    ({"distance": 0.0}, "distance"), ({"distance": -1.0}, "distance"), ({"height": math.nan}, "height"),
    ({"tilt": math.pi / 2}, "tilt"), ({"tilt": -2.0}, "tilt"), ({"roll": math.inf}, "roll"),
    ({"heading": "north"}, "heading"), ({"pan": True}, "pan"),
])
def test_placement_rejects_bad_fields_by_name(kwargs, match):
    with pytest.raises(HumocapError, match=match):
        Placement(**{"height": 1.5, "distance": 4.0, "tilt": 0.1, **kwargs})


def test_from_camera_rejects_what_has_no_placement():
    base = Camera(640, 360, 500.0)
    above = base.look_at([0.0, 5.0, 0.0], [0.0, 0.0, 0.0], up=[0.0, 0.0, -1.0])
    with pytest.raises(HumocapError, match="subject.*vertical axis"):
        Placement.from_camera(above, [0.0, 0.0, 0.0])
    with pytest.raises(HumocapError, match="camera.*straight"):
        Placement.from_camera(above, [1.0, 0.0, 0.0])
    with pytest.raises(HumocapError, match="subject"):
        Placement.from_camera(base, [0.0, math.nan, 0.0])
    with pytest.raises(HumocapError, match="camera"):
        Placement(1.5, 4.0, 0.0).camera("cam", [0.0, 0.0, 0.0])
    with pytest.raises(HumocapError, match="distance"):
        Placement.aimed(1.5, 0.0, 1.0)
