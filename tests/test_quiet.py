"""Nothing the user cannot act on goes to stderr (a notebook shows it as a red line):
the detector runtime's start-up log, and the Euler angles of an in-between at gimbal lock."""

from __future__ import annotations

import subprocess
import sys
import warnings

import numpy as np

import humocap
from humocap import fit
from humocap.camera import Camera
from humocap.errors import GimbalLockWarning
from humocap.rotations import quat_from_euler
from humocap.session import PoseSession


def test_the_detector_runtime_says_nothing_on_stderr_and_stderr_still_works():
    code = ("import sys, numpy as np\n"
            "from humocap.detect import detect_pose\n"
            "assert detect_pose(np.zeros((360, 640, 3), np.uint8)) is None\n"
            "print('after', file=sys.stderr)\n")
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr
    assert run.stderr.strip() == "after", run.stderr          # no "INFO: Created TensorFlow Lite XNNPACK ..."


def locked_pose(sk):
    """The rest pose with the left shoulder turned 90° about its middle (Y) axis: its XYZ
    decomposition is at gimbal lock, and the pose keeps no Euler angles (as an in-between)."""
    q = np.tile([1.0, 0.0, 0.0, 0.0], (len(sk), 1))
    j = sk.joint_names.index("l_shoulder")
    assert sk.euler_orders[j] == "XYZ"
    q[j] = quat_from_euler([0.3, np.pi / 2, 0.0], "XYZ")
    return humocap.Pose(np.array([0.0, 0.93, 0.0]), q)


def test_an_in_between_at_gimbal_lock_gives_the_sliders_angles_without_a_warning():
    sk = humocap.Skeleton.humanoid()
    pose = locked_pose(sk)
    with warnings.catch_warnings(record=True) as seen:          # the decomposition itself does warn
        warnings.simplefilter("always")
        pose.euler_angles(sk)
    assert any(issubclass(w.category, GimbalLockWarning) for w in seen)
    session = PoseSession(humocap.KeyframeSet(sk, 25, 10), autosave=False)
    session.pose = pose
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        e = session.euler
    again = quat_from_euler(e[sk.joint_names.index("l_shoulder")], "XYZ")
    assert min(np.abs(again - pose.rotations[sk.joint_names.index("l_shoulder")]).max(),
               np.abs(again + pose.rotations[sk.joint_names.index("l_shoulder")]).max()) < 1e-9


def test_a_fit_started_at_gimbal_lock_does_not_warn():
    sk = humocap.Skeleton.humanoid()
    pose = locked_pose(sk).with_root_position([0.0, 0.93, 0.0])
    cam = Camera.default(640, 480).look_at([0.0, 1.0, 4.0], [0.0, 1.0, 0.0])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        result = fit.fit_pose(sk, cam, {"l_wrist": (300.0, 200.0), "r_wrist": (340.0, 260.0)}, init=pose)
    assert np.isfinite(result.rms_px)
