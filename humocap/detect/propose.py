"""A key's first pose from the detector: world landmarks → bone directions → fit to the image.

One job: :func:`propose_pose` (and :func:`propose`, which also says what it chose).  Three steps:

1. **The person.**  Every person in the image is looked for
   (:meth:`~humocap.detect.blazepose.BlazePose.people`).  Without ``init``, the detector's
   most confident one is taken; with ``init`` (the model as it stands on the key), the one
   nearest the model (median pixel distance between their visible landmarks and the
   model's points), the landmark model also looking in the box of the model's projection
   (someone the detector missed).  :attr:`Proposal.message` names which of the N people
   was taken.
2. **A first 3D pose** from the world landmarks (metres, hip-centred, camera axes; turned
   into humocap's world by the camera's rotation): a one-frame "landmark body" whose joints
   sit on the landmarks (hips, knees, ankles, toes, shoulders, elbows, wrists, index
   knuckles, the ears' midpoint for the skull base) is retargeted onto the humanoid by
   bone directions (:func:`humocap.retarget.retarget`), and the root is put on the ray
   through the hips' midpoint at the depth where the body's image size matches.
3. **The fit.**  :func:`humocap.fit.fit_pose` from that pose against the landmarks mapped to
   the humanoid's joints and sites (:mod:`humocap.fit.landmarks`, the mapping written
   once), each weighted by its visibility, with a prior of :data:`PROPOSAL_PRIOR` towards
   the first pose.  **The world landmarks decide the depth branches first**: the first pose
   is the neighbour every limb's two branches are ranked against (``neighbours=[first
   pose]``, as assisted posing ranks them against the neighbouring keys); with
   ``rank_by_world=False`` the neighbouring keys rank them instead.

:func:`fit_landmarks` is steps 2 and 3 for landmarks already found (the stored detections
of a video, :func:`humocap.detect.key_from_detections`).

Conventions: pixels as in :mod:`humocap.camera`; the world as in :mod:`humocap.skeleton`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ..camera import Camera
from ..errors import HumocapError
from ..fit import PoseFit, fit_pose
from ..fit.landmarks import MEDIAPIPE_TO_HANIM, targets_from_mediapipe
from ..motion import Motion, Pose
from ..retarget import retarget
from ..skeleton import Skeleton, forward_kinematics
from .blazepose import LANDMARK_NAMES, BlazePose, Landmarks, PoseDetection, Region, check_image, default_pipeline

__all__ = ["Proposal", "propose", "propose_pose", "fit_landmarks", "first_pose", "LANDMARK_BODY",
           "PROPOSAL_PRIOR"]

_I = {name: i for i, name in enumerate(LANDMARK_NAMES)}

#: The landmark body: joint → (parent, where it sits: landmark names averaged).
LANDMARK_BODY = {
    "Hips": (None, ("LEFT_HIP", "RIGHT_HIP")),
    "Spine": ("Hips", None),                   # a tenth of the way up to the shoulders
    "Head": ("Spine", ("LEFT_EAR", "RIGHT_EAR")),
    "HeadTop": ("Head", None),                 # above the ears, along the neck
    "LeftUpLeg": ("Hips", ("LEFT_HIP",)), "LeftLeg": ("LeftUpLeg", ("LEFT_KNEE",)),
    "LeftFoot": ("LeftLeg", ("LEFT_ANKLE",)), "LeftToe": ("LeftFoot", ("LEFT_FOOT_INDEX",)),
    "RightUpLeg": ("Hips", ("RIGHT_HIP",)), "RightLeg": ("RightUpLeg", ("RIGHT_KNEE",)),
    "RightFoot": ("RightLeg", ("RIGHT_ANKLE",)), "RightToe": ("RightFoot", ("RIGHT_FOOT_INDEX",)),
    "LeftArm": ("Spine", ("LEFT_SHOULDER",)), "LeftForeArm": ("LeftArm", ("LEFT_ELBOW",)),
    "LeftHand": ("LeftForeArm", ("LEFT_WRIST",)), "LeftHandIndex": ("LeftHand", ("LEFT_INDEX",)),
    "RightArm": ("Spine", ("RIGHT_SHOULDER",)), "RightForeArm": ("RightArm", ("RIGHT_ELBOW",)),
    "RightHand": ("RightForeArm", ("RIGHT_WRIST",)), "RightHandIndex": ("RightHand", ("RIGHT_INDEX",)),
}

#: The humanoid's joints (and segment ends) → the landmark body's joints.
MAPPING = {
    "HumanoidRoot": "Hips", "sacroiliac": "Hips", "vl5": "Spine", "skullbase": "Head",
    "skullbase_end": "HeadTop",
    "l_hip": "LeftUpLeg", "l_knee": "LeftLeg", "l_ankle": "LeftFoot", "l_ankle_end": "LeftToe",
    "r_hip": "RightUpLeg", "r_knee": "RightLeg", "r_ankle": "RightFoot", "r_ankle_end": "RightToe",
    "l_shoulder": "LeftArm", "l_elbow": "LeftForeArm", "l_wrist": "LeftHand", "l_wrist_end": "LeftHandIndex",
    "r_shoulder": "RightArm", "r_elbow": "RightForeArm", "r_wrist": "RightHand",
    "r_wrist_end": "RightHandIndex",
}


#: The weight of a proposal's prior towards its first pose (from the world landmarks), px
#: per radian (:func:`humocap.fit.fit_pose`'s ``prior``; its default 0.03 is for a drag).
#: Measured on the four-camera clip against the triangulated reference (bench_detect.py,
#: 20 frames): 0.03 → 154 mm PA-MPJPE at 3.6 px RMS, 1.0 → 113 mm at 3.6 px (5.0 → 86 mm
#: but 6.8 px, on 10 frames): the 2D landmarks leave depth open, and a weak prior lets the
#: fit trade the world landmarks' 3D (104 mm alone) for a pixel.
PROPOSAL_PRIOR = 1.0


@dataclass(frozen=True)
class Proposal:
    """What :func:`propose` found: the fit, the detection it fitted, and how the person
    was chosen.

    ``chosen``: ``"most confident"`` (no ``init``: the detector's first person),
    ``"nearest the model"`` (one of the people found, the nearest the model in ``init``),
    or ``"where the model is"`` (found only by looking in the box of the model's
    projection).  ``people``: how many people were found (the model's own box included
    when it held someone else); ``person``: which of them was taken (0-based, in the order
    found: the detector's most confident first).  ``start``: the first pose, from the world
    landmarks; ``ranked_by``: what decided the depth branches (``"world landmarks"`` or
    ``"neighbouring keys"``, ``"limits and prior"`` when there were none).
    :attr:`message` says it in a sentence."""

    fit: PoseFit
    detection: PoseDetection
    chosen: str
    start: Pose
    people: int = 1
    person: int = 0
    ranked_by: str = "world landmarks"

    @property
    def message(self) -> str:
        who = (f"{self.people} people found; took person {self.person + 1} of {self.people} ({self.chosen})"
               if self.people > 1 else f"1 person found ({self.chosen})")
        return f"{who}; depth branches ranked by the {self.ranked_by}"


def _mid(w: np.ndarray, names) -> np.ndarray:
    return np.mean([w[_I[n]] for n in names], axis=0)


def landmark_points(world: np.ndarray) -> dict[str, np.ndarray]:
    """The landmark body's joint positions from world landmarks already in humocap's world."""
    pts: dict[str, np.ndarray] = {}
    for name, (_, where) in LANDMARK_BODY.items():
        if where is not None:
            pts[name] = _mid(world, where)
    pts["Spine"] = pts["Hips"] + 0.1 * (_mid(world, ("LEFT_SHOULDER", "RIGHT_SHOULDER")) - pts["Hips"])
    neck = pts["Head"] - _mid(world, ("LEFT_SHOULDER", "RIGHT_SHOULDER"))
    pts["HeadTop"] = pts["Head"] + 0.8 * neck
    return pts


def _landmark_body(points: dict[str, np.ndarray]) -> Skeleton:
    names = list(LANDMARK_BODY)
    parents = [-1 if LANDMARK_BODY[n][0] is None else names.index(LANDMARK_BODY[n][0]) for n in names]
    offsets = [points[n] - (points[LANDMARK_BODY[n][0]] if LANDMARK_BODY[n][0] else 0.0) for n in names]
    return Skeleton(tuple(names), np.array(parents), np.array(offsets, dtype=float))


def first_pose(skeleton: Skeleton, camera: Camera, landmarks, world=None) -> Pose:
    """Step 2: the humanoid's pose by bone directions from the world landmarks ``world``
    ``(33, 3)`` (the detector's camera axes), its root on the ray through the hips'
    midpoint of ``landmarks`` ``(33, 2)`` px at the depth that matches the image.
    ``landmarks`` may be a :class:`PoseDetection` (its landmarks and world landmarks)."""
    if isinstance(landmarks, PoseDetection):
        landmarks, world = landmarks.landmarks, landmarks.world
    world = np.asarray(world, dtype=float) @ camera.rotation     # camera axes → the world (rows: R^T w)
    points = landmark_points(world)
    body = _landmark_body(points)
    identity = np.tile([1.0, 0.0, 0.0, 0.0], (1, len(body), 1))
    motion = Motion(points["Hips"][None], identity, 30.0, body)
    on_humanoid = retarget(motion, skeleton, MAPPING, scale_root=False)
    rotations = on_humanoid.rotations[0]
    # depth: the 3D size of hips → shoulders → ears over its image size
    px = np.asarray(landmarks, dtype=float)
    hips_uv = _mid(px, ("LEFT_HIP", "RIGHT_HIP"))
    spans_3d, spans_px = [], []
    for a, b in (("LEFT_HIP", "LEFT_ANKLE"), ("RIGHT_HIP", "RIGHT_ANKLE"), ("LEFT_HIP", "LEFT_SHOULDER"),
                 ("RIGHT_HIP", "RIGHT_SHOULDER")):
        spans_3d.append(np.linalg.norm(world[_I[a]] - world[_I[b]]))
        spans_px.append(np.linalg.norm(px[_I[a]] - px[_I[b]]))
    depth = camera.focal * float(np.sum(spans_3d)) / max(float(np.sum(spans_px)), 1.0)
    # the humanoid's root relative to its hips' midpoint, in that orientation
    _, tf = forward_kinematics(skeleton, np.zeros(3), rotations)
    j = skeleton.joint_names
    hips_model = (tf[j.index("l_hip"), :3, 3] + tf[j.index("r_hip"), :3, 3]) / 2
    hips_world = camera.unproject(hips_uv, np.array(depth))
    return Pose(hips_world - hips_model, rotations)


def _model_box(skeleton: Skeleton, camera: Camera, pose: Pose):
    _, tf = forward_kinematics(skeleton, pose.root_position, pose.rotations)
    pts = skeleton.point_positions(tf)
    if np.any(camera.depth(pts) <= 0):
        raise HumocapError("init: part of the model is behind the camera; place it in front before proposing")
    uv = camera.project(pts)
    (x0, y0), (x1, y1) = uv.min(axis=0), uv.max(axis=0)
    return (x0, y0, x1, y1), uv          # the box, and every point's pixel


_MAPPED = [(_I[k], skeleton_point) for k, skeleton_point in MEDIAPIPE_TO_HANIM.items()]


def _distance(found: Landmarks, model_uv: np.ndarray, point_names: Sequence[str]) -> float:
    """Median px distance between a person's visible mapped landmarks and the model's points."""
    d = [np.hypot(*(found.points[i, :2] - model_uv[point_names.index(p)]))
         for i, p in _MAPPED if found.visibility[i] >= 0.5]
    if not d:
        d = [np.hypot(*(found.points[i, :2] - model_uv[point_names.index(p)])) for i, p in _MAPPED]
    return float(np.median(d))


def _same_person(a: Landmarks, b: Landmarks) -> bool:
    hips_a, hips_b = _mid(a.points[:, :2], ("LEFT_HIP", "RIGHT_HIP")), _mid(b.points[:, :2], ("LEFT_HIP", "RIGHT_HIP"))
    return float(np.hypot(*(hips_a - hips_b))) < 0.15 * max(a.region.size, b.region.size)


def _choose(image, camera: Camera, skeleton: Skeleton, init: Pose | None, pipeline: BlazePose):
    """(the person's landmarks, how chosen, which person, how many people)."""
    people = pipeline.people(image)
    if init is None:
        if not people:
            raise HumocapError("no person found in the image (the detector found nobody, or no pose where it "
                               "looked); pose this key by hand, or pass init= with the model placed on the person")
        return people[0], "most confident", 0, len(people)
    box, model_uv = _model_box(skeleton, camera, init)
    w, h = camera.size
    x0, y0, x1, y1 = max(box[0], 0.0), max(box[1], 0.0), min(box[2], w - 1.0), min(box[3], h - 1.0)
    candidates = [(found, "nearest the model", k) for k, found in enumerate(people)]
    n = len(people)
    if x1 > x0 and y1 > y0:
        here = pipeline.landmarks(image, Region.around((x0, y0, x1, y1)))
        if here.score >= 0.5:
            same = [k for k, found in enumerate(people) if _same_person(here, found)]
            if same:      # the person the detector found, as the model's own box frames them
                candidates.append((here, "nearest the model", same[0]))
            else:
                candidates.append((here, "where the model is", n))
                n += 1
    if not candidates:
        raise HumocapError("no person found where the model is, nor by the detector; pose this key by hand")
    best = min(candidates, key=lambda c: _distance(c[0], model_uv, skeleton.point_names))
    return best[0], best[1], best[2], n


def fit_landmarks(skeleton: Skeleton, camera: Camera, landmarks, visibility, world=None, *,
                  init: Pose | None = None, neighbours: Sequence[Pose] | None = None,
                  neighbour_times: Sequence[float] | None = None, rank_by_world: bool = True,
                  prior: float | None = None, min_visibility: float = 0.5) -> tuple[PoseFit, Pose | None, str]:
    """Steps 2 and 3 for one person's landmarks (``(33, 2)`` px, ``(33,)`` visibility and,
    if known, ``(33, 3)`` world landmarks in the detector's camera axes): ``(fit, first
    pose, what ranked the branches)``.

    With ``world``: the first pose by bone directions (:func:`first_pose`), the fit from it
    with a prior of :data:`PROPOSAL_PRIOR` towards it (``prior`` overrides), and, with
    ``rank_by_world``, that pose is the neighbour every limb's depth branch is ranked
    against (the world landmarks decide the branches; ``neighbours`` are then not used for
    them).  Without ``world`` (or ``rank_by_world=False``) the ``neighbours`` (and
    ``neighbour_times``) rank them, as in assisted posing; without ``world`` the fit starts
    from ``init`` (None: :func:`~humocap.fit.fit_pose`'s rest-pose starts) with its default
    prior.  A camera with lens distortion: the landmarks are undistorted first and the fit
    uses :meth:`Camera.without_distortion` (the fit's pinhole model; the same pose)."""
    if not isinstance(camera, Camera):
        raise HumocapError(f"camera: expected a Camera, got {type(camera).__name__}")
    px = np.asarray(landmarks, dtype=float)
    vis = np.asarray(visibility, dtype=float)
    if px.shape != (len(LANDMARK_NAMES), 2) or vis.shape != (len(LANDMARK_NAMES),):
        raise HumocapError(f"landmarks, visibility: expected shapes ({len(LANDMARK_NAMES)}, 2) and "
                           f"({len(LANDMARK_NAMES)},), got {px.shape} and {vis.shape}")
    if camera.has_distortion:
        ok = np.isfinite(px).all(axis=1)
        px = px.copy()
        px[ok] = camera.undistort(px[ok])
        camera = camera.without_distortion()
    rows = np.column_stack([px, np.zeros(len(px)), vis])
    targets = targets_from_mediapipe(LANDMARK_NAMES, rows, min_visibility=min_visibility, camera=camera)
    names = {v: k for k, v in MEDIAPIPE_TO_HANIM.items()}
    weights = {point: float(vis[_I[names[point]]]) for point in targets}
    if len(targets) < 4:
        raise HumocapError(f"only {len(targets)} landmarks visible (at least 4 are needed); pose this key by hand")
    ranked = "neighbouring keys" if neighbours else "limits and prior"
    start = None
    if world is not None:
        world = np.asarray(world, dtype=float)
        if world.shape != (len(LANDMARK_NAMES), 3) or not np.isfinite(world).all():
            raise HumocapError(f"world: expected finite world landmarks of shape ({len(LANDMARK_NAMES)}, 3), "
                               f"got {world.shape}")
        start = first_pose(skeleton, camera, px, world)
        init = start
        prior = PROPOSAL_PRIOR if prior is None else prior
        if rank_by_world:
            neighbours, neighbour_times, ranked = [start], None, "world landmarks"
    fit = fit_pose(skeleton, camera, targets, init=init, weights=weights, neighbours=neighbours or None,
                   neighbour_times=neighbour_times if neighbours else None, alternatives=True,
                   **({} if prior is None else {"prior": prior}))
    return fit, start, ranked


def propose(skeleton: Skeleton, camera: Camera, image, *, init: Pose | None = None,
            neighbours: Sequence[Pose] | None = None, min_visibility: float = 0.5,
            pipeline: BlazePose | None = None, rank_by_world: bool = True,
            prior: float | None = None) -> Proposal:
    """:func:`propose_pose` with what it found and chose (a :class:`Proposal`).

    ``rank_by_world=False`` ranks the depth branches by ``neighbours`` instead of the world
    landmarks; ``prior``: the fit's prior towards the first pose (default
    :data:`PROPOSAL_PRIOR`); ``pipeline``: the models (default :func:`default_pipeline`)."""
    if not isinstance(camera, Camera):
        raise HumocapError(f"camera: expected a Camera, got {type(camera).__name__}")
    image = check_image(image)
    if (image.shape[1], image.shape[0]) != camera.size:
        raise HumocapError(f"image: {image.shape[1]}×{image.shape[0]} px, but the camera is "
                           f"{camera.size[0]}×{camera.size[1]}; scale the camera (Camera.scaled) to the image")
    if pipeline is None:
        pipeline = default_pipeline()
    found, chosen, person, people = _choose(image, camera, skeleton, init, pipeline)
    detection = PoseDetection.from_landmarks(found)
    fit, start, ranked = fit_landmarks(skeleton, camera, detection.landmarks, detection.visibility, detection.world,
                                       neighbours=neighbours, rank_by_world=rank_by_world, prior=prior,
                                       min_visibility=min_visibility)
    return Proposal(fit, detection, chosen, start, people, person, ranked)


def propose_pose(skeleton: Skeleton, camera: Camera, image, *, init: Pose | None = None,
                 neighbours: Sequence[Pose] | None = None) -> PoseFit:
    """A proposed pose of ``skeleton`` for the person in ``image`` (RGB uint8, the camera's
    size), fitted to BlazePose's landmarks (see the module documentation).

    ``init``: the model as it stands on the key; of the people found, the one nearest it
    is taken (:attr:`Proposal.message` says which: use :func:`propose`).
    ``neighbours``: the neighbouring keys; the world landmarks rank each limb's depth
    alternatives (``propose(..., rank_by_world=False)`` for the keys instead).
    Raises HumocapError "no person found" when there is nobody to propose from."""
    return propose(skeleton, camera, image, init=init, neighbours=neighbours).fit
