"""humocap.interpolation: the five methods, their facts, and agreement with scipy."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import assert_quat_equal, quats, random_quats, unit_t
from hypothesis import assume, given
from hypothesis import strategies as st
from scipy.spatial.transform import RotationSpline, Slerp

from humocap import HumocapError
from humocap.interpolation import METHODS, angular_speed, interpolate_rotations, nlerp, path_length, slerp
from humocap.rotations import (
    quat_angle,
    quat_from_axis_angle,
    quat_from_euler,
    quat_from_rotation,
    rotation_from_quat,
    rotvec_from_quat,
)

Z = [0.0, 0.0, 1.0]


def about_z(deg):
    return quat_from_axis_angle(Z, np.radians(deg))


def z_angle_deg(q):
    """Signed angle about z of rotations about z, in (-180, 180]."""
    return np.degrees(rotvec_from_quat(q)[..., 2])


# ----------------------------------------------------------------------------- the teaching facts
def test_keys_0_and_270_slerp_to_minus_45_the_short_way():
    mid = slerp(about_z(0), about_z(270), 0.5)
    np.testing.assert_allclose(z_angle_deg(mid), -45.0, atol=1e-12)


def test_a_middle_key_at_135_makes_the_motion_go_the_long_way():
    keys = about_z(np.array([0.0, 135.0, 270.0]))
    t = np.linspace(0, 2, 9)
    q = interpolate_rotations([0, 1, 2], keys, t, "slerp")
    unwrapped = np.degrees(np.unwrap(np.radians(z_angle_deg(q))))
    np.testing.assert_allclose(unwrapped, np.linspace(0, 270, 9), atol=1e-9)


@pytest.mark.parametrize("end, expected", [(179.0, 89.5), (181.0, -89.5)])
def test_just_under_and_just_over_half_a_turn(end, expected):
    np.testing.assert_allclose(z_angle_deg(slerp(about_z(0), about_z(end), 0.5)), expected, atol=1e-9)


def test_nlerp_is_uneven_where_slerp_is_even_for_a_90_degree_pair():
    t = [0.25, 0.5, 0.75]
    np.testing.assert_allclose(np.degrees(quat_angle(nlerp(about_z(0), about_z(90), t))),
                               [21.598, 45.0, 68.402], atol=5e-4)
    np.testing.assert_allclose(np.degrees(quat_angle(slerp(about_z(0), about_z(90), t))),
                               [22.5, 45.0, 67.5], atol=1e-12)


def test_slerp_speed_is_constant_and_nlerp_speed_is_not():
    t = np.linspace(0, 1, 101)
    s = angular_speed(slerp(about_z(0), about_z(90), t))
    n = angular_speed(nlerp(about_z(0), about_z(90), t))
    assert np.ptp(s) < 1e-9
    assert n.max() / n.min() > 1.1          # fast in the middle, slow at the ends
    assert n[50] > n[0] and n[50] > n[-1]


def test_euler_lerp_detours_on_a_three_axis_move_and_slerp_does_not():
    k = quat_from_euler(np.radians([[0, 0, 0], [80, 60, 70]]), "XYZ")
    t = np.linspace(0, 1, 401)
    geodesic = quat_angle(k[0], k[1])
    for method, longer in (("euler", True), ("axis_angle", False), ("nlerp", False), ("slerp", False)):
        q = interpolate_rotations([0, 1], k, t, method)
        length = path_length(q)
        if longer:
            assert length > geodesic * 1.02, method
        else:
            np.testing.assert_allclose(length, geodesic, rtol=1e-6, err_msg=method)


# ----------------------------------------------------------------------------- properties
@given(quats, quats, unit_t)
def test_slerp_is_unit_and_constant_speed(q0, q1, t):
    q = slerp(q0, q1, t)
    assert abs(np.linalg.norm(q) - 1) < 1e-12
    total = quat_angle(q0, q1)
    np.testing.assert_allclose(quat_angle(q0, q), t * total, atol=1e-7)
    np.testing.assert_allclose(quat_angle(q, q1), (1 - t) * total, atol=1e-7)


@given(quats, quats, unit_t)
def test_slerp_ignores_the_sign_of_either_key(q0, q1, t):
    assume(abs(np.dot(q0, q1)) > 1e-9)   # exactly half a turn apart: no shortest way (documented)
    assert_quat_equal(slerp(q0, -q1, t), slerp(q0, q1, t), atol=1e-12)
    assert_quat_equal(slerp(-q0, q1, t), slerp(q0, q1, t), atol=1e-12)


@given(quats, quats)
def test_endpoints(q0, q1):
    for rule in (slerp, nlerp):
        assert_quat_equal(rule(q0, q1, 0.0), q0, atol=1e-12)
        assert_quat_equal(rule(q0, q1, 1.0), q1, atol=1e-12)


@given(quats, st.floats(0, 1e-7), unit_t)
def test_slerp_is_safe_for_nearly_equal_keys(q0, tiny, t):
    q1 = quat_from_rotation(rotation_from_quat(q0) * rotation_from_quat(quat_from_axis_angle([1, 2, 3], tiny)))
    q = slerp(q0, q1, t)
    assert np.all(np.isfinite(q))
    assert quat_angle(q0, q) <= tiny + 1e-12


def test_slerp_of_identical_and_opposite_keys():
    q = random_quats(np.random.default_rng(1), 4)
    assert_quat_equal(slerp(q, q, 0.3), q, atol=1e-15)
    assert_quat_equal(slerp(q, -q, 0.3), q, atol=1e-15)     # same orientation: stays put
    with pytest.raises(HumocapError, match="360"):
        slerp(q, -q, 0.3, shortest_path=False)


def test_without_shortest_path_slerp_follows_the_signs():
    q1 = -about_z(90)                           # the same orientation, reached the long way
    mid = slerp(about_z(0), q1, 0.5, shortest_path=False)
    np.testing.assert_allclose(quat_angle(mid), np.radians(135), atol=1e-12)


def test_slerp_agrees_with_scipy_slerp(rng):
    kt = np.sort(rng.uniform(0, 10, 12))
    kq = random_quats(rng, 12)
    t = np.linspace(kt[0], kt[-1], 300)
    ours = interpolate_rotations(kt, kq, t, "slerp")
    ref = quat_from_rotation(Slerp(kt, rotation_from_quat(kq))(t))
    assert np.max(quat_angle(ours, ref)) < 1e-9


def test_slerp_batch_over_joints_equals_loop(rng):
    kt = [0.0, 3.0, 7.0, 8.0]
    kq = random_quats(rng, 4, 5)
    t = np.linspace(0, 8, 50)
    batch = interpolate_rotations(kt, kq, t, "slerp")
    assert batch.shape == (50, 5, 4)
    for j in range(5):
        loop = np.array([interpolate_rotations(kt, kq[:, j], [ti], "slerp")[0] for ti in t])
        assert_quat_equal(batch[:, j], loop, atol=1e-14)


@pytest.mark.parametrize("method", METHODS)
def test_every_method_hits_its_keys_and_returns_unit_quaternions(method, rng):
    kt = np.array([0.0, 2.0, 3.0, 7.0, 10.0])
    kq = quat_from_euler(rng.uniform(-1.0, 1.0, (5, 3, 3)), "XYZ")
    q = interpolate_rotations(kt, kq, np.linspace(0, 10, 101), method)
    assert q.shape == (101, 3, 4)
    np.testing.assert_allclose(np.linalg.norm(q, axis=-1), 1, atol=1e-12)
    at_keys = interpolate_rotations(kt, kq, kt, method)
    assert_quat_equal(at_keys, kq, atol=1e-9)


@pytest.mark.parametrize("method", METHODS)
def test_a_constant_pose_stays_constant(method, rng):
    q = np.repeat(random_quats(rng, 1, 2), 4, axis=0)
    out = interpolate_rotations([0, 1, 5, 6], q, np.linspace(0, 6, 31), method)
    assert_quat_equal(out, np.broadcast_to(q[0], out.shape), atol=1e-9)


def test_methods_coincide_for_a_single_axis_turn_under_90_degrees():
    # about one axis, euler / axis-angle / slerp / spline are all linear in angle
    kq = about_z(np.array([0.0, 30.0, 60.0, 90.0]))
    t = np.linspace(0, 3, 61)
    ref = about_z(np.linspace(0, 90, 61))
    for method in ("euler", "axis_angle", "slerp", "spline"):
        assert np.max(quat_angle(interpolate_rotations([0, 1, 2, 3], kq, t, method), ref)) < 1e-9, method


def test_spline_agrees_with_scipy_rotation_spline_on_a_uniform_turn():
    kt = np.array([0.0, 1.0, 2.5, 4.0])
    kq = quat_from_axis_angle([1, 1, 0], 0.4 * kt)
    t = np.linspace(0, 4, 81)
    ours = interpolate_rotations(kt, kq, t, "spline")
    ref = quat_from_rotation(RotationSpline(kt, rotation_from_quat(kq))(t))
    assert np.max(quat_angle(ours, ref)) < 1e-9


def test_spline_is_c1_and_stays_close_to_scipy(rng):
    kt = np.array([0.0, 1.0, 1.7, 3.0, 4.2, 5.0])
    kq = quat_from_euler(np.cumsum(rng.uniform(-0.6, 0.6, (6, 3)), axis=0), "XYZ")
    h = 1e-5
    for k in kt[1:-1]:                              # one-sided angular velocity at each inner key
        before = interpolate_rotations(kt, kq, [k - h, k], "spline")
        after = interpolate_rotations(kt, kq, [k, k + h], "spline")
        w_before = rotvec_from_quat(quat_from_rotation(
            rotation_from_quat(before[0]).inv() * rotation_from_quat(before[1]))) / h
        w_after = rotvec_from_quat(quat_from_rotation(
            rotation_from_quat(after[0]).inv() * rotation_from_quat(after[1]))) / h
        np.testing.assert_allclose(w_before, w_after, atol=1e-3)
    t = np.linspace(0, 5, 200)
    ours = interpolate_rotations(kt, kq, t, "spline")
    ref = quat_from_rotation(RotationSpline(kt, rotation_from_quat(kq))(t))
    assert np.max(quat_angle(ours, ref)) < np.radians(10)   # a different C¹ curve, not a wild one


def test_spline_speed_is_continuous_where_slerp_jumps():
    kq = about_z(np.array([0.0, 10.0, 80.0]))
    t = np.linspace(0, 2, 201)
    jump = lambda q: np.abs(np.diff(angular_speed(q, dt=0.01))).max()  # noqa: E731  rad/s between samples
    assert jump(interpolate_rotations([0, 1, 2], kq, t, "slerp")) == pytest.approx(np.radians(70 - 10))
    assert jump(interpolate_rotations([0, 1, 2], kq, t, "spline")) < np.radians(2)


def test_euler_method_agrees_with_scipy_from_euler_and_uses_entered_angles():
    e = np.radians([[0.0, 0.0, 0.0], [40.0, -20.0, 300.0]])
    kq = quat_from_euler(e, "ZXY")
    t = np.linspace(0, 1, 11)
    expected = quat_from_euler((1 - t)[:, None] * e[0] + t[:, None] * e[1], "ZXY")
    assert_quat_equal(interpolate_rotations([0, 1], kq, t, "euler", order="ZXY", key_euler=e), expected)
    # decomposed keys are unwrapped: 300° becomes -60°, the near way
    decomposed = interpolate_rotations([0, 1], kq, t, "euler", order="ZXY")
    e2 = e.copy()
    e2[1, 2] -= 2 * np.pi
    assert_quat_equal(decomposed, quat_from_euler((1 - t)[:, None] * e2[0] + t[:, None] * e2[1], "ZXY"),
                      atol=1e-9)


def test_euler_orders_per_joint():
    e = np.radians([[[0, 0, 0], [0, 0, 0]], [[30, 40, 50], [30, 40, 50]]])
    kq = np.stack([quat_from_euler(e[:, 0], "XYZ"), quat_from_euler(e[:, 1], "ZYX")], axis=1)
    out = interpolate_rotations([0, 1], kq, [0.5], "euler", order=["XYZ", "ZYX"], key_euler=e)
    assert_quat_equal(out[0, 0], quat_from_euler(e[1, 0] / 2, "XYZ"))
    assert_quat_equal(out[0, 1], quat_from_euler(e[1, 1] / 2, "ZYX"))


def test_axis_angle_lerp_is_linear_in_rotation_vectors(rng):
    kq = random_quats(rng, 2)
    v = rotvec_from_quat(kq)
    out = interpolate_rotations([0, 1], kq, [0.3], "axis_angle")[0]
    np.testing.assert_allclose(rotvec_from_quat(out), 0.7 * v[0] + 0.3 * v[1], atol=1e-12)


# ----------------------------------------------------------------------------- errors and edges
def test_times_outside_the_keys_raise_or_hold():
    kq = about_z(np.array([0.0, 90.0]))
    with pytest.raises(HumocapError, match="outside the key range"):
        interpolate_rotations([0, 1], kq, [1.5], "slerp")
    held = interpolate_rotations([0, 1], kq, [-1.0, 2.0], "slerp", extrapolate="hold")
    assert_quat_equal(held, kq)


def test_non_increasing_key_times_raise():
    kq = about_z(np.array([0.0, 10.0, 20.0]))
    with pytest.raises(HumocapError, match="strictly increasing"):
        interpolate_rotations([0, 1, 1], kq, [0.5], "slerp")
    with pytest.raises(HumocapError, match="strictly increasing"):
        interpolate_rotations([0, 2, 1], kq, [0.5], "slerp")


def test_other_bad_input():
    kq = about_z(np.array([0.0, 10.0]))
    with pytest.raises(HumocapError, match="method"):
        interpolate_rotations([0, 1], kq, [0.5], "cubic")
    with pytest.raises(HumocapError, match="key_quats"):
        interpolate_rotations([0, 1, 2], kq, [0.5], "slerp")
    with pytest.raises(HumocapError, match="order"):
        interpolate_rotations([0, 1], np.stack([kq, kq], 1), [0.5], "euler", order=["XYZ"])
    with pytest.raises(HumocapError, match="dt"):
        angular_speed(kq, 0.0)


def test_a_single_key_is_held():
    q = random_quats(np.random.default_rng(3), 1, 2)
    out = interpolate_rotations([5.0], q, [0.0, 5.0, 9.0], "spline", extrapolate="hold")
    assert_quat_equal(out, np.broadcast_to(q[0], (3, 2, 4)))


def test_path_length_and_speed_units():
    q = about_z(np.linspace(0, 90, 11))
    np.testing.assert_allclose(path_length(q), np.pi / 2)
    np.testing.assert_allclose(angular_speed(q, dt=0.5), np.radians(9) / 0.5)


def test_check_method_is_the_one_method_check():
    from humocap.interpolation import check_method
    for m in METHODS:
        assert check_method(m) == m
    for bad in ("lerp", None, 3, "SLERP"):
        with pytest.raises(HumocapError, match="method: expected one of euler, axis_angle"):
            check_method(bad)
    with pytest.raises(HumocapError, match="how: expected one of slerp, nlerp"):
        check_method("euler", "how", allowed=("slerp", "nlerp"))


def test_nlerp_of_opposite_quaternions_without_shortest_path_is_an_error_not_nan():
    q = np.array([0.5, 0.5, 0.5, 0.5])
    with pytest.raises(HumocapError, match="no unique nlerp path"):
        nlerp(q, -q, 0.5, shortest_path=False)
    with pytest.raises(HumocapError, match="no unique slerp path"):
        slerp(q, -q, 0.5, shortest_path=False)
