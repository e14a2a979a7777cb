"""propose_views: the detector in every view of the four-camera clip, one pose fitted to all."""

from __future__ import annotations

import numpy as np
import pytest

from humocap import Skeleton, calibration
from humocap.detect.views import exchanged, propose_views
from humocap.errors import HumocapError
from humocap.rig import Rig

NAMES = ("cam01", "cam02", "cam03", "cam04")


@pytest.fixture(scope="module")
def rig(shared_data):
    clip = shared_data / "video" / "pose2sim_single_person"
    with Rig(clip / "Calib.qca.txt", {n: clip / f"{n}.mp4" for n in NAMES}, fit="letterbox") as r:
        yield r


def test_exchanged_swaps_the_labels_of_a_group_only():
    t = {"l_knee": (1.0, 2.0), "r_knee": (3.0, 4.0), "l_wrist": (5.0, 6.0), "skullbase": (7.0, 8.0)}
    assert exchanged(t, "legs") == {"r_knee": (1.0, 2.0), "l_knee": (3.0, 4.0), "l_wrist": (5.0, 6.0),
                                    "skullbase": (7.0, 8.0)}
    assert exchanged(t, "all")["r_wrist"] == (5.0, 6.0)
    assert exchanged(exchanged(t, "arms"), "arms") == t
    with pytest.raises(HumocapError, match="group"):
        exchanged(t, "hands")


def test_four_views_give_one_pose_near_every_views_landmarks(rig):
    """Frame 50: the detector's landmarks in four views, the default humanoid (not sized to
    the person) fitted to all: each view within 40 px RMS of its landmarks, and the pose
    stands upright in humocap's world (+Y up) between the cameras."""
    cams = calibration.y_up(rig.cameras)
    result, targets = propose_views(Skeleton.humanoid(), cams, {n: rig.frame(n, 50) for n in NAMES})
    assert set(targets) == set(NAMES)
    assert all(len(t) >= 12 for t in targets.values())
    for name, rms in result.rms_by_view.items():
        assert rms < 40.0, (name, rms)
    assert 0.6 < result.pose.root_position[1] < 1.3          # the hips above the floor
    centres = np.array([c.position for c in cams.values()])
    assert np.all(np.abs(result.pose.root_position[[0, 2]] - centres[:, [0, 2]].mean(axis=0)) < 3.0)


def test_bad_images_name_the_view(rig):
    cams = calibration.y_up(rig.cameras)
    images = {n: rig.frame(n, 50) for n in NAMES}
    with pytest.raises(HumocapError, match="no image for view 'cam04'"):
        propose_views(Skeleton.humanoid(), cams, {n: images[n] for n in NAMES[:3]})
    with pytest.raises(HumocapError, match=r"images\['cam02'\]: expected 1080×1920"):
        propose_views(Skeleton.humanoid(), cams, dict(images, cam02=images["cam02"][:100]))
    blank = {n: np.zeros_like(images[n]) for n in NAMES}
    with pytest.raises(HumocapError, match="no person found in any of the views"):
        propose_views(Skeleton.humanoid(), cams, blank)
