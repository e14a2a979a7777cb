"""Pose proposals from an offline detector (issue 11): BlazePose's 33 landmarks, no network.

One job: the public names of the detector.  Install the models once with
``humocap models install`` (:func:`install_models`); then

* :func:`detect_pose` finds the most confident person in one RGB ``uint8`` image
  ``(H, W, 3)`` and returns a :class:`PoseDetection` (or None: no person);
  :func:`detect_poses` returns every person the detector finds;
* :class:`PoseTracker` follows one person through a video's frames, with One-Euro smoothing
  that ``smooth=False`` turns off.

Conventions: pixels as in :mod:`humocap.camera` (pixel centres at integer coordinates,
x right, y down), landmarks in BlazePose's order (:data:`LANDMARK_NAMES`), world landmarks
in metres with the origin between the hips (x to the image's right, y down, z away from the
camera).  The mapping of landmarks to the humanoid's joints and sites is
:mod:`humocap.fit.landmarks`' (:meth:`PoseDetection.targets`).  Needs the ``detect`` extra
(ai-edge-litert); ``import humocap`` does not load this package.
"""

from __future__ import annotations

from .blazepose import (
    COCO_FROM_BLAZEPOSE,
    LANDMARK_NAMES,
    MAX_PEOPLE,
    BlazePose,
    PoseDetection,
    Region,
    check_image,
    default_pipeline,
)
from .check import Check, Flag, check_against_video, key_from_detections
from .models import INSTALL_COMMAND, MODELS, ModelError, install_models, model_path, models_dir
from .propose import Proposal, propose, propose_pose
from .store import (
    Detections,
    DetectionsCancelled,
    cached_detections,
    detections_path,
    load_detections,
    save_detections,
    track_video,
)
from .track import OneEuroFilter, PoseTracker

__all__ = ["LANDMARK_NAMES", "COCO_FROM_BLAZEPOSE", "MAX_PEOPLE", "PoseDetection", "detect_pose", "detect_poses",
           "PoseTracker",
           "OneEuroFilter", "BlazePose", "Region", "ModelError", "MODELS", "INSTALL_COMMAND",
           "install_models", "model_path", "models_dir", "propose_pose", "propose", "Proposal",
           "default_pipeline", "Check", "Flag", "check_against_video", "key_from_detections", "Detections",
           "DetectionsCancelled", "cached_detections", "detections_path", "load_detections", "save_detections",
           "track_video"]


def detect_poses(image, *, max_people: int | None = None, min_presence: float = 0.5,
                 models: str | None = None) -> list[PoseDetection]:
    """Every person found in ``image`` (RGB uint8, ``(H, W, 3)``), the detector's most
    confident first; each one's landmarks from its own region.  ``models``: a folder holding
    the two model files (default :func:`models_dir`).  ``max_people``: default
    :data:`~humocap.detect.blazepose.MAX_PEOPLE`.

    BlazePose's detector finds the most prominent person; the others are found by blanking
    out those already found and running it again (:meth:`BlazePose.people`).  Small or
    heavily occluded people may still be missed: pass ``box=`` to :func:`detect_pose` for
    one of them."""
    image = check_image(image)
    pipeline = default_pipeline(models)
    people = pipeline.people(image, MAX_PEOPLE if max_people is None else max_people, min_presence)
    return [PoseDetection.from_landmarks(found) for found in people]


def detect_pose(image, *, box=None, min_presence: float = 0.5, models: str | None = None) -> PoseDetection | None:
    """The most confident person in ``image`` (RGB uint8, ``(H, W, 3)``), or None when the
    detector finds no person (or the landmark model finds no pose where it looked).

    ``box``: ``(x0, y0, x1, y1)`` px around the person wanted (e.g. the box of the model's
    projection); the detector is then skipped and the landmark model looks there
    (:meth:`Region.around`)."""
    if box is None:
        found = detect_poses(image, max_people=1, min_presence=min_presence, models=models)
        return found[0] if found else None
    region = Region.around(box)
    image = check_image(image)
    landmarks = default_pipeline(models).landmarks(image, region)
    return PoseDetection.from_landmarks(landmarks) if landmarks.score >= min_presence else None
