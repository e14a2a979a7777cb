"""humocap.rotations: quaternion algebra and conversions, checked against scipy and by properties."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from conftest import assert_quat_equal, quat_angle_np, quats, random_quats
from hypothesis import given
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from scipy.spatial.transform import Rotation

from humocap import HumocapError
from humocap import rotations as R
from humocap.errors import GimbalLockWarning


def scipy_rot(q):
    """scipy Rotation from w-x-y-z written out here, independently of humocap's converter."""
    q = np.asarray(q)
    return Rotation.from_quat(np.concatenate([q[..., 1:], q[..., :1]], axis=-1))


# ----------------------------------------------------------------------------- conventions
def test_quaternion_order_is_w_first_and_rotations_are_active():
    q = R.quat_from_axis_angle([0, 0, 1], np.pi / 2)
    np.testing.assert_allclose(q, [np.cos(np.pi / 4), 0, 0, np.sin(np.pi / 4)])
    # active rotation of a column vector: +90° about z takes x to y
    np.testing.assert_allclose(R.quat_apply(q, [1.0, 0, 0]), [0, 1, 0], atol=1e-15)
    np.testing.assert_allclose(R.matrix_from_quat(q) @ [1.0, 0, 0], [0, 1, 0], atol=1e-15)


def test_product_applies_right_factor_first():
    qx = R.quat_from_axis_angle([1, 0, 0], np.pi / 2)
    qz = R.quat_from_axis_angle([0, 0, 1], np.pi / 2)
    v = np.array([0.3, -0.2, 0.9])
    np.testing.assert_allclose(R.quat_apply(R.quat_multiply(qz, qx), v),
                               R.quat_apply(qz, R.quat_apply(qx, v)), atol=1e-14)
    np.testing.assert_allclose(R.matrix_from_quat(R.quat_multiply(qz, qx)),
                               R.matrix_from_quat(qz) @ R.matrix_from_quat(qx), atol=1e-14)


def test_identity_is_read_only():
    with pytest.raises(ValueError):
        R.QUAT_IDENTITY[0] = 2.0


# ----------------------------------------------------------------------------- against scipy
def test_multiply_conjugate_apply_matrix_agree_with_scipy(rng):
    p, q = random_quats(rng, 50), random_quats(rng, 50)
    v = rng.normal(size=(50, 3))
    assert_quat_equal(R.quat_multiply(p, q), R.quat_from_rotation(scipy_rot(p) * scipy_rot(q)))
    assert_quat_equal(R.quat_conjugate(q), R.quat_from_rotation(scipy_rot(q).inv()))
    np.testing.assert_allclose(R.quat_apply(q, v), scipy_rot(q).apply(v), atol=1e-12)
    np.testing.assert_allclose(R.matrix_from_quat(q), scipy_rot(q).as_matrix(), atol=1e-12)


@pytest.mark.parametrize("order", R.EULER_ORDERS)
def test_euler_all_twelve_orders_agree_with_scipy_intrinsic(order, rng):
    angles = rng.uniform(-np.pi, np.pi, size=(40, 3))
    angles[:, 1] = rng.uniform(-1.3, 1.3, 40) if order[0] != order[2] else rng.uniform(0.2, 2.9, 40)
    q = R.quat_from_euler(angles, order)
    assert_quat_equal(q, R.quat_from_rotation(Rotation.from_euler(order, angles)))
    np.testing.assert_allclose(R.euler_from_quat(q, order), angles, atol=1e-9)
    np.testing.assert_allclose(R.euler_from_quat(q, order, degrees=True), np.degrees(angles), atol=1e-7)
    assert_quat_equal(R.quat_from_euler(np.degrees(angles), order, degrees=True), q)


def test_intrinsic_xyz_means_rx_ry_rz():
    a, b, c = 0.3, -0.5, 1.1
    m = R.matrix_from_quat(R.quat_from_euler([a, b, c], "XYZ"))
    rx = R.matrix_from_quat(R.quat_from_axis_angle([1, 0, 0], a))
    ry = R.matrix_from_quat(R.quat_from_axis_angle([0, 1, 0], b))
    rz = R.matrix_from_quat(R.quat_from_axis_angle([0, 0, 1], c))
    np.testing.assert_allclose(m, rx @ ry @ rz, atol=1e-14)


def test_euler_gimbal_lock_warns():
    q = R.quat_from_euler([0.3, np.pi / 2, 0.2], "XYZ")
    with pytest.warns(UserWarning, match="gimbal lock in Euler order XYZ"):
        e = R.euler_from_quat(q, "XYZ")
    assert_quat_equal(R.quat_from_euler(e, "XYZ"), q, atol=1e-7)


def test_euler_away_from_lock_does_not_warn(rng):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        R.euler_from_quat(R.quat_from_euler([0.3, 1.0, 0.2], "ZXY"), "ZXY")


def test_matrix_round_trip_and_scipy(rng):
    q = random_quats(rng, 7, 3)
    m = R.matrix_from_quat(q)
    back = R.quat_from_matrix(m)
    assert back.shape == (7, 3, 4)
    assert np.all(back[..., 0] >= 0)
    assert_quat_equal(back, q, atol=1e-12)


def test_quat_from_matrix_rejects_non_rotations():
    with pytest.raises(HumocapError, match="rotation matrices"):
        R.quat_from_matrix(np.diag([1.0, 1.0, -1.0]))
    with pytest.raises(HumocapError, match="rotation matrices"):
        R.quat_from_matrix(np.eye(3) * 2)


def test_rotvec_and_axis_angle_agree_with_scipy(rng):
    q = random_quats(rng, 100)
    np.testing.assert_allclose(R.rotvec_from_quat(q), scipy_rot(q).as_rotvec(), atol=1e-12)
    v = rng.normal(size=(100, 3))
    assert_quat_equal(R.quat_from_rotvec(v), R.quat_from_rotation(Rotation.from_rotvec(v)))
    axis, angle = R.axis_angle_from_quat(q)
    np.testing.assert_allclose(np.linalg.norm(axis, axis=-1), 1.0)
    assert np.all((angle >= 0) & (angle <= np.pi))
    assert_quat_equal(R.quat_from_axis_angle(axis, angle), q, atol=1e-12)


def test_rotvec_is_accurate_for_tiny_and_half_turn_angles():
    for angle in (0.0, 1e-12, 1e-8, 1e-6, np.pi - 1e-9, np.pi):
        v = np.array([angle, 0, 0])
        np.testing.assert_allclose(R.rotvec_from_quat(R.quat_from_rotvec(v)), v, atol=1e-15, rtol=1e-12)
    axis, angle = R.axis_angle_from_quat([1.0, 0, 0, 0])
    assert angle == 0 and np.array_equal(axis, [1.0, 0, 0])


def test_axis_is_normalised_and_angles_broadcast():
    q = R.quat_from_axis_angle([0, 0, 5], np.array([0.0, np.pi / 2, np.pi]))
    assert q.shape == (3, 4)
    np.testing.assert_allclose(np.linalg.norm(q, axis=-1), 1)
    with pytest.raises(HumocapError, match="zero length"):
        R.quat_from_axis_angle([0, 0, 0], 1.0)


# ----------------------------------------------------------------------------- angle, canonical, continuity
def test_geodesic_angle_is_double_cover_aware(rng):
    q0, q1 = random_quats(rng, 200), random_quats(rng, 200)
    a = R.quat_angle(q0, q1)
    np.testing.assert_allclose(a, quat_angle_np(q0, q1), atol=1e-7)
    np.testing.assert_allclose(R.quat_angle(q0, -q1), a, atol=1e-12)
    np.testing.assert_allclose(a, (scipy_rot(q0).inv() * scipy_rot(q1)).magnitude(), atol=1e-9)
    assert np.all((a >= 0) & (a <= np.pi))


def test_geodesic_angle_accurate_near_zero():
    q = R.quat_from_axis_angle([0, 1, 0], 1e-9)
    assert abs(R.quat_angle([1.0, 0, 0, 0], q) - 1e-9) < 1e-20
    assert abs(R.quat_angle(q) - 1e-9) < 1e-20


def test_canonical_picks_positive_w_and_breaks_ties():
    q = np.array([[-0.5, 0.5, 0.5, 0.5], [0.0, -1.0, 0.0, 0.0], [0.0, 0.0, 0.0, -1.0]])
    c = R.canonical(q)
    np.testing.assert_array_equal(c, [[0.5, -0.5, -0.5, -0.5], [0, 1, 0, 0], [0, 0, 0, 1]])


def test_make_continuous_removes_sign_flips(rng):
    q = R.quat_from_axis_angle([0, 0, 1], np.linspace(0, 6 * np.pi, 200))[:, None, :]
    q = np.concatenate([q, q], axis=1)                                  # (200, 2, 4)
    flipped = q * rng.choice([-1.0, 1.0], size=(200, 2, 1))
    c = R.make_continuous(flipped)
    assert np.all(np.sum(c[1:] * c[:-1], axis=-1) > 0)
    assert_quat_equal(c, q)
    np.testing.assert_array_equal(c[0], flipped[0])


@given(quats, quats)
def test_product_is_unit_and_inverse_cancels(p, q):
    pq = R.quat_multiply(p, q)
    assert abs(np.linalg.norm(pq) - 1) < 1e-12
    assert_quat_equal(R.quat_multiply(R.quat_conjugate(q), q), R.QUAT_IDENTITY, atol=1e-12)


@given(quats, st.sampled_from(R.EULER_ORDERS))
def test_euler_round_trip_property(q, order):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)      # gimbal lock examples still round-trip
        e = R.euler_from_quat(q, order)
    assert_quat_equal(R.quat_from_euler(e, order), q, atol=1e-6)


@given(quats)
def test_matrix_and_rotvec_round_trips_property(q):
    assert_quat_equal(R.quat_from_matrix(R.matrix_from_quat(q)), q, atol=1e-10)
    assert_quat_equal(R.quat_from_rotvec(R.rotvec_from_quat(q)), q, atol=1e-10)


def test_batch_equals_loop(rng):
    q = random_quats(rng, 4, 5)
    p = random_quats(rng, 4, 5)
    batch = R.quat_multiply(p, q)
    loop = np.array([[R.quat_multiply(p[i, j], q[i, j]) for j in range(5)] for i in range(4)])
    np.testing.assert_array_equal(batch, loop)
    e = R.euler_from_quat(q, "ZXY")
    np.testing.assert_allclose(e, [[R.euler_from_quat(q[i, j], "ZXY") for j in range(5)] for i in range(4)])


# ----------------------------------------------------------------------------- validation
@pytest.mark.parametrize("bad, match", [
    (np.zeros((17, 3)), r"expected shape \(\.\.\., 4\), got \(17, 3\)"),
    ([np.nan, 0, 0, 1], "NaN"),
    ([0.0, 0, 0, 0], "zero norm"),
    ("wxyz", "array of numbers"),
])
def test_bad_quaternions_give_clear_errors(bad, match):
    with pytest.raises(HumocapError, match=match):
        R.matrix_from_quat(bad)


def test_bad_euler_order_is_named():
    with pytest.raises(HumocapError, match="intrinsic Euler orders"):
        R.quat_from_euler([0, 0, 0], "xyz")
    with pytest.raises(HumocapError, match="intrinsic Euler orders"):
        R.quat_from_euler([0, 0, 0], "XXY")


def test_unit_quaternions_are_not_renormalised():
    q = np.array([0.1, 0.2, 0.3, np.sqrt(1 - 0.14)])
    out = R.quat_apply(q, [1.0, 0, 0])   # noqa: F841 - exercising the check
    from humocap._validation import check_quat
    assert check_quat(q) is not None and np.array_equal(check_quat(q), q)
    np.testing.assert_allclose(np.linalg.norm(check_quat(q * 3)), 1.0)


# ----------------------------------------------------------------------------- continuous Euler angles
def test_continuous_euler_equals_unwrapped_scipy_away_from_the_branch_switch():
    t = np.linspace(0, 1, 200)
    # a path that turns 400° about x while pitching gently: scipy's angles wrap, ours continue
    angles = np.stack([np.radians(400) * t, 0.3 * np.sin(6 * t), 0.2 * t], axis=-1)
    q = R.quat_from_euler(angles, "XYZ")
    ours = R.continuous_euler(q, "XYZ")
    ref = np.unwrap(scipy_rot(q).as_euler("XYZ"), axis=0)
    np.testing.assert_allclose(ours, ref, atol=1e-9)
    np.testing.assert_allclose(ours, angles, atol=1e-9)


def test_continuous_euler_goes_over_the_top_without_a_half_turn_jump():
    # pitch through +90° (gimbal lock at the middle frame) and on to 120°
    b = np.radians(np.linspace(60, 120, 61))
    angles = np.stack([np.full_like(b, 0.2), b, np.full_like(b, -0.1)], axis=-1)
    q = R.quat_from_euler(angles, "XYZ")
    with pytest.warns(GimbalLockWarning):
        principal = R.euler_from_quat(q, "XYZ")
    assert np.abs(np.diff(principal, axis=0)).max() > 3          # the principal triple jumps by π
    ours = R.continuous_euler(q, "XYZ")
    assert np.abs(np.diff(ours, axis=0)).max() < 0.02             # ours stays on its branch
    assert_quat_equal(R.quat_from_euler(ours, "XYZ"), q, atol=1e-9)


@given(arrays(np.float64, (12, 3, 4), elements=st.floats(-1, 1, allow_nan=False)).filter(
    lambda v: np.linalg.norm(v, axis=-1).min() > 1e-3))
def test_continuous_euler_describes_the_same_rotations(v):
    q = v / np.linalg.norm(v, axis=-1, keepdims=True)
    orders = ["XYZ", "ZXZ", "YXZ"]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", GimbalLockWarning)
        e = R.continuous_euler(q, orders)
    assert e.shape == (12, 3, 3)
    assert_quat_equal(R.quat_from_euler_per_joint(e, orders), q, atol=1e-7)


def test_continuous_euler_continues_from_a_given_start():
    q = R.quat_from_euler([[0.1, 0.2, 0.3]] * 3, "XYZ")
    e = R.continuous_euler(q, "XYZ", start=[0.1 + 2 * np.pi, 0.2, 0.3])
    np.testing.assert_allclose(e[:, 0], 0.1 + 2 * np.pi, atol=1e-12)
    with pytest.raises(HumocapError, match="orders"):
        R.continuous_euler(np.tile(q[:, None], (1, 2, 1)), ["XYZ"] * 3)


def test_gimbal_lock_is_a_warning_category_of_its_own():
    q = R.quat_from_euler([0.3, np.pi / 2, 0.2], "XYZ")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        R.euler_from_quat(q, "XYZ")
    assert [w.category for w in caught] == [GimbalLockWarning]   # scipy's own is not passed on
    assert issubclass(GimbalLockWarning, UserWarning)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        R.euler_from_quat(R.quat_from_euler([0.3, 1.2, 0.2], "XYZ"), "XYZ")
    assert caught == []
