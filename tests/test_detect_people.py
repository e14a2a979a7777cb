"""Two people and more: every person found, and a proposal takes the one nearest the model.

On COCO's 000000197388.jpg (five annotated people, ``../shared/data/images/coco_gt``),
BlazePose's detector on its own gives one person; the search that blanks out each person
found (:meth:`humocap.detect.BlazePose.people`) finds more.  A model placed on one of them
(fitted to that person's ground-truth keypoints, as a user would have posed the previous
key there) makes :func:`humocap.detect.propose` take that person, and say which of the N
it took.  Each person is identified by PCK@0.2 against the ground truth.
"""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest

from humocap import Skeleton
from humocap.camera import Camera
from humocap.detect import COCO_FROM_BLAZEPOSE, default_pipeline, detect_pose, detect_poses, propose
from humocap.fit import fit_pose
from humocap.fit.landmarks import targets_from_coco

PHOTO = "000000197388.jpg"


@pytest.fixture(scope="module")
def photo(shared_data):
    root = shared_data / "images" / "coco_gt"
    data = json.loads((root / "test_coco.json").read_text())
    image_id = next(im["id"] for im in data["images"] if im["file_name"] == PHOTO)
    people = [a for a in data["annotations"] if a["image_id"] == image_id and a["num_keypoints"] > 0]
    image = cv2.cvtColor(cv2.imread(str(root / PHOTO)), cv2.COLOR_BGR2RGB)
    return image, people, data["categories"][0]["keypoints"]


def pck(landmarks, annotation, alpha=0.2):
    truth = np.asarray(annotation["keypoints"], float).reshape(17, 3)
    labelled = truth[:, 2] > 0
    error = np.linalg.norm(np.asarray(landmarks)[list(COCO_FROM_BLAZEPOSE)] - truth[:, :2], axis=1)[labelled]
    return float(np.mean(error <= alpha * max(annotation["bbox"][2], annotation["bbox"][3])))


def who(landmarks, people):
    """The annotated person these landmarks are (PCK@0.2 >= 0.8), or None."""
    scores = [pck(landmarks, a) for a in people]
    best = int(np.argmax(scores))
    return best if scores[best] >= 0.8 else None


@pytest.fixture(scope="module")
def found(photo):
    image, people, _ = photo
    return detect_poses(image)


def test_the_detector_alone_finds_one_person_and_the_search_finds_more(photo, found):
    image, people, _ = photo
    assert len(default_pipeline().detect(image)) == 1          # BlazePose's SSD: the prominent person
    assert len(found) >= 2
    ids = [who(p.landmarks, people) for p in found[:2]]
    assert None not in ids and ids[0] != ids[1]                  # two different real people
    first = detect_pose(image)                                   # the single answer is still the first
    assert np.allclose(first.landmarks, found[0].landmarks)


@pytest.fixture(scope="module")
def scene(photo):
    image = photo[0]
    return Skeleton.humanoid(1.7), Camera.default(image.shape[1], image.shape[0])


def placed_on(scene, photo, person):
    """The humanoid fitted to one annotated person's keypoints: the model 'where she is'."""
    skeleton, camera = scene
    _, people, names = photo
    targets = targets_from_coco(names, people[person]["keypoints"], camera=camera)
    return fit_pose(skeleton, camera, targets).pose


def test_a_proposal_takes_the_person_nearest_the_model_and_says_so(scene, photo, found):
    image, people, _ = photo
    ids = [who(p.landmarks, people) for p in found]
    second = ids[1]
    got = propose(*scene, image, init=placed_on(scene, photo, second))
    assert who(got.detection.landmarks, people) == second        # not the detector's first choice
    assert got.people == len(found) and got.person == 1
    assert got.chosen == "nearest the model"
    assert f"took person 2 of {len(found)}" in got.message and "nearest the model" in got.message
    # placed on the first person, it takes the first
    first = propose(*scene, image, init=placed_on(scene, photo, ids[0]))
    assert who(first.detection.landmarks, people) == ids[0] and first.person == 0


def test_without_a_model_the_most_confident_is_taken_and_said(scene, photo, found):
    image, people, _ = photo
    got = propose(*scene, image)
    assert got.chosen == "most confident" and got.person == 0 and got.people == len(found)
    assert who(got.detection.landmarks, people) == who(found[0].landmarks, people)
    assert "most confident" in got.message and "world landmarks" in got.message
