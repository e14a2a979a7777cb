"""notebooks/02_interpolation_methods.ipynb runs headless and its numbers are right.

The test reads each section's numbers from the notebook's own variables (through the live
kernel, :mod:`notebook_run`) and compares them with values computed here, independently of
``humocap.plots`` (which draws and measures for the notebook): closed-form math where the
lesson is math, scipy's rotations for Euler lerp, and ``humocap.interpolation`` /
``KeyframeSet.check`` (the library the lesson is about) on the same key poses, built here.
Never from the notebook's printout.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from notebook_run import execute_notebook
from pytest import approx
from scipy.spatial.transform import Rotation

import humocap
from humocap.errors import GimbalLockWarning
from humocap.interpolation import METHODS, angular_speed, interpolate_rotations
from humocap.rotations import euler_from_quat, quat_from_euler

NAME = "02_interpolation_methods.ipynb"
FPS = 24
#: the shoulder's four keys (section 2): Euler X-Y-Z degrees, one every 24 frames
SHOULDER_KEYS = ([0, 0, 0], [-60, 20, 70], [-120, 40, 10], [-30, -10, 40])
STEP = 24


@pytest.fixture(scope="module")
def run():
    """The notebook, executed once in a fresh kernel that stays up for the module's tests."""
    with execute_notebook(NAME) as run:
        yield run


# ----------------------------------------------------------------------------- references
def nlerp_turn_deg(theta_deg, t):
    """Degrees nlerp has turned at ``t`` between two keys ``theta_deg`` apart (closed form).

    The keys are ``theta/2`` apart in R^4; relative to the first, nlerp's point is
    ``(1 - t) (1, 0) + t (cos theta/2, sin theta/2)`` in their plane, and a rotation's angle
    is twice its angle in that plane.
    """
    half = np.radians(theta_deg) / 2
    t = np.asarray(t, dtype=float)
    return np.degrees(2 * np.arctan2(t * np.sin(half), (1 - t) + t * np.cos(half)))


def wxyz(r: Rotation) -> np.ndarray:
    return r.as_quat(scalar_first=True)


def geodesic_deg(a_deg, b_deg, order: str = "XYZ") -> float:
    """Angle between two intrinsic Euler poses (scipy: upper-case order = intrinsic)."""
    a, b = Rotation.from_euler(order, a_deg, degrees=True), Rotation.from_euler(order, b_deg, degrees=True)
    return float(np.degrees((a.inv() * b).magnitude()))


def euler_lerp_steps(a_deg, b_deg, n_frames: int, order: str = "XYZ") -> np.ndarray:
    """Degrees turned frame to frame when the Euler angles go linearly from a to b (scipy)."""
    t = np.linspace(0.0, 1.0, n_frames + 1)[:, None]
    r = Rotation.from_euler(order, (1 - t) * np.asarray(a_deg, float) + t * np.asarray(b_deg, float),
                            degrees=True)
    return np.degrees((r[:-1].inv() * r[1:]).magnitude())


def shoulder_spline_speed() -> np.ndarray:
    """The spline's frame-to-frame speed (deg/s) through the shoulder keys: humocap.interpolation."""
    key_quats = wxyz(Rotation.from_euler("XYZ", SHOULDER_KEYS, degrees=True))
    key_times = np.arange(len(SHOULDER_KEYS)) * STEP
    q = interpolate_rotations(key_times, key_quats, np.arange(key_times[-1] + 1), "spline")
    return np.degrees(angular_speed(q, dt=1 / FPS))


def keys_for(skeleton, joint, *angles_deg, step=48):
    """A KeyframeSet with one key every ``step`` frames, ``joint`` at the given Euler angles."""
    keys = humocap.KeyframeSet(skeleton, fps=FPS, n_frames=step * (len(angles_deg) - 1) + 1)
    for k, angles in enumerate(angles_deg):
        keys.set(k * step, humocap.Pose.rest(skeleton).with_joint(skeleton, joint, angles, degrees=True))
    return keys


def int_keys(d: dict) -> dict:
    """JSON made the notebook's int keys strings."""
    return {int(k): v for k, v in d.items()}


# ----------------------------------------------------------------------------- the run
def test_runs_and_draws_its_figures(run):
    assert run.kernel_seconds < 300, f"cells took {run.kernel_seconds:.0f} s"   # a hang guard, not speed
    assert len(run.images) >= 8
    assert not run.errors
    assert not run.stderr, run.stderr              # warnings are caught and printed, not spilled


# ----------------------------------------------------------------------------- 1 · two keys
def test_one_joint_two_keys_nlerp_lags_at_a_quarter(run):
    quarter = run.value("quarter")
    # 90° about one axis: every method but nlerp has turned t·90° at t = 1/4
    assert quarter == approx({m: 22.5 for m in METHODS} | {"nlerp": nlerp_turn_deg(90, 0.25)}, abs=1e-7)
    assert quarter["nlerp"] == approx(21.598, abs=5e-4)      # the number the text quotes
    t, nl, sl = map(np.array, run.values("elbow_slice.t", "elbow_slice.nlerp_deg", "elbow_slice.slerp_deg"))
    assert t.tolist() == [0.25, 0.5, 0.75]
    assert nl == approx(nlerp_turn_deg(90, t), abs=1e-9)
    assert sl == approx(90 * t, abs=1e-9)                    # slerp turns t·θ


def test_slerp_has_constant_speed_and_nlerp_eases_in_and_out(run):
    slerp_speed, nlerp_speed = map(np.array, run.values("slerp_speed", "nlerp_speed"))
    assert slerp_speed == approx(np.full(48, 90 / 2), abs=1e-9)     # 90° in 48 frames at 24 fps
    expected = np.diff(nlerp_turn_deg(90, np.arange(49) / 48)) * FPS
    assert nlerp_speed == approx(expected, abs=1e-9)
    assert {int(np.argmin(nlerp_speed)), int(np.argmax(nlerp_speed))} <= {0, 23, 24, 47}   # slow ends, fast middle
    assert nlerp_speed.max() / nlerp_speed.min() == approx(1.164, abs=5e-4)


# ----------------------------------------------------------------------------- 2 · several keys
def test_the_notebook_keys_the_shoulder_as_the_test_does(run):
    keys = np.array(run.value("[shoulder[f].rotations[skeleton.index('l_shoulder')] for f in shoulder.frames]"))
    assert run.value("shoulder.frames") == [0, 24, 48, 72]
    expected = wxyz(Rotation.from_euler("XYZ", SHOULDER_KEYS, degrees=True))
    assert np.minimum(np.abs(keys - expected), np.abs(keys + expected)).max() < 1e-12


def test_several_keys_path_lengths(run):
    rows = run.value("first_segment")                         # frames 0–24, by method
    assert set(rows) == set(METHODS)
    geo = geodesic_deg(SHOULDER_KEYS[0], SHOULDER_KEYS[1])
    euler = euler_lerp_steps(SHOULDER_KEYS[0], SHOULDER_KEYS[1], STEP)
    nlerp = np.diff(nlerp_turn_deg(geo, np.arange(STEP + 1) / STEP))
    spline = shoulder_spline_speed()[:STEP] / FPS
    expected = {                                              # (path, fastest / slowest frame)
        "euler": (euler.sum(), euler.max() / euler.min()),
        "axis_angle": (geo, 1.0),                             # from rest: a fixed axis at a steady rate
        "nlerp": (geo, nlerp.max() / nlerp.min()),            # the geodesic, unevenly
        "slerp": (geo, 1.0),
        "spline": (spline.sum(), spline.max() / spline.min()),
    }
    for method, (path, ratio) in expected.items():
        row = rows[method]
        assert row["geodesic_deg"] == approx(geo, abs=1e-9), method
        assert row["path_deg"] == approx(path, abs=1e-8), method
        assert row["speed_ratio"] == approx(ratio, abs=1e-8), method
    assert geo == approx(83.091, abs=5e-4)
    assert rows["euler"]["path_deg"] == approx(86.166, abs=5e-4)     # Euler lerp's detour
    assert rows["nlerp"]["speed_ratio"] == approx(1.132, abs=5e-4)


def test_slerp_speed_jumps_at_keys_the_spline_does_not(run):
    jumps = int_keys(run.value("key_jumps"))
    largest = run.value("spline_largest_change")
    assert list(jumps) == [24, 48]
    # slerp crosses each 24-frame segment at a steady speed: its geodesic per second
    segment = [geodesic_deg(a, b) for a, b in zip(SHOULDER_KEYS, SHOULDER_KEYS[1:])]
    spline = shoulder_spline_speed()
    for k, f in enumerate(jumps):
        assert jumps[f]["slerp"] == approx(abs(segment[k + 1] - segment[k]), abs=1e-8)
        assert jumps[f]["spline"] == approx(abs(spline[f] - spline[f - 1]), abs=1e-8)
        assert jumps[f]["spline"] < jumps[f]["slerp"] and jumps[f]["spline"] <= largest
    assert largest == approx(np.abs(np.diff(spline)).max(), abs=1e-8)
    assert jumps[24]["slerp"] == approx(21.208, abs=5e-4)


# ----------------------------------------------------------------------------- 3 · double cover
def test_double_cover_and_shortest_path(run):
    assert run.value("twin_angle") == approx(0.0, abs=1e-9)
    turned = [np.sin(np.radians(70)), 0.0, np.cos(np.radians(70))]   # +z turned 70° about +y
    z_by_q, z_by_minus_q = run.values("z_by_q", "z_by_minus_q")
    assert z_by_q == approx(turned, abs=1e-12) and z_by_minus_q == approx(turned, abs=1e-12)
    # the short way round: half the turn, or half of (turn − 360°) past a half turn
    midpoints = int_keys(run.value("midpoints"))
    assert midpoints == approx({turn: (turn if turn < 180 else turn - 360) / 2 for turn in (90, 179, 181, 270)},
                               abs=1e-9)


# ----------------------------------------------------------------------------- 4 · over half a turn
def test_a_turn_over_half_needs_an_extra_key(run):
    skeleton = humocap.Skeleton.humanoid()
    order = skeleton.euler_orders[skeleton.index("HumanoidRoot")]

    def heading(deg):
        angles = [0, 0, 0]
        angles[order.index("Y")] = deg
        return angles

    asdict = "[__import__('dataclasses').asdict(w) for w in {}]"
    spin = keys_for(skeleton, "HumanoidRoot", heading(0), heading(270))
    advice = run.value(asdict.format("advice"))
    assert advice == [dataclasses.asdict(w) for w in spin.check()]       # what KeyframeSet.check says
    assert [(w["kind"], w["joint"], w["suggested_frame"]) for w in advice] == [("over_half_turn", "HumanoidRoot", 24)]
    # Euler lerp follows the dialled 270°; slerp takes the short way, 90° back
    assert run.value("turns_two_keys") == approx({"euler": 270.0, "slerp": 90.0}, abs=1e-9)

    fixed = keys_for(skeleton, "HumanoidRoot", heading(0), heading(135), heading(270), step=24)
    assert run.value("middle") == 24
    assert run.value("fixed.frames") == fixed.frames == [0, 24, 48]
    assert run.value(asdict.format("fixed_advice")) == [] == fixed.check()
    assert run.value("turns_three_keys") == approx({"euler": 270.0, "slerp": 270.0}, abs=1e-9)


# ----------------------------------------------------------------------------- 5 · gimbal lock
def test_gimbal_lock_warns_and_loses_a_degree_of_freedom(run):
    apart = int_keys(run.value("apart"))
    assert apart == approx({y: geodesic_deg([30, y, 0], [0, y, 30]) for y in (60, 90)}, abs=1e-7)
    assert apart[90] == approx(0.0, abs=1e-6)                # X and Z turn about one axis
    assert apart[60] == approx(15.364, abs=5e-4)

    with pytest.warns(GimbalLockWarning) as caught:
        euler_from_quat(quat_from_euler([30, 90, 0], "XYZ", degrees=True), "XYZ", degrees=True)
    library = ("GimbalLockWarning", str(caught[0].message))
    seen = "[(w.category.__name__, str(w.message)) for w in {}]"
    assert [tuple(w) for w in run.value(seen.format("read_back_warnings"))] == [library]
    assert run.value("read_back") == approx([30.0, 90.0, 0.0], abs=1e-6)   # the third angle set to 0
    near_lock = [tuple(w) for w in run.value(seen.format("near_lock_warnings"))]
    assert near_lock and {w[0] for w in near_lock} == {"GimbalLockWarning"}


def test_slider_jacobian_loses_rank_at_y_90(run):
    # intrinsic X-Y-Z: the sliders turn about Ry(y)ᵀ x, y and z (in the joint's frame, up to a
    # turn about z), whose singular values are sqrt(1 + sin y), 1, sqrt(1 − sin y)
    singular = int_keys(run.value("singular_values"))
    ranks = int_keys(run.value("ranks"))
    assert list(singular) == list(ranks) == [0, 45, 80, 89, 90]
    for y, sv in singular.items():
        s = np.sin(np.radians(y))
        assert sv == approx([np.sqrt(1 + s), 1.0, np.sqrt(1 - s)], abs=1e-6), y
    assert ranks == {0: 3, 45: 3, 80: 3, 89: 3, 90: 2}


def test_euler_lerp_wanders_near_gimbal_lock(run):
    rows = run.value("near_lock_table")
    a, b = [-90, 60, 90], [90, 100, -90]
    # (90, 100, -90) is (-90, 80, 90): the keys differ by 20° about one axis
    assert geodesic_deg(a, b) == approx(20.0, abs=1e-9)
    steps = euler_lerp_steps(a, b, 48)
    assert rows["euler"]["path_deg"] == approx(steps.sum(), abs=1e-8)
    assert rows["euler"]["speed_ratio"] == approx(steps.max() / steps.min(), abs=1e-8)
    assert rows["slerp"]["path_deg"] == approx(20.0, abs=1e-8)
    assert rows["slerp"]["speed_ratio"] == approx(1.0, abs=1e-8)
    for method in ("euler", "slerp"):
        assert rows[method]["geodesic_deg"] == approx(20.0, abs=1e-8)
    assert rows["euler"]["path_deg"] == approx(59.281, abs=5e-4)    # three times as far
    assert rows["euler"]["speed_ratio"] == approx(2.505, abs=5e-4)


# ----------------------------------------------------------------------------- 6 · summary
def test_nlerp_error_grows_with_the_angle_between_keys(run):
    off = int_keys(run.value("nlerp_off"))
    t = np.linspace(0, 1, 201)
    assert off == approx({turn: np.abs(nlerp_turn_deg(turn, t) - turn * t).max() for turn in (10, 45, 90, 170)},
                         abs=1e-9)
    assert list(off) == [10, 45, 90, 170] and np.all(np.diff(list(off.values())) > 0)
    assert off[10] < 0.01                                    # negligible for keys a few degrees apart
