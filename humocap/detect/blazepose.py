"""BlazePose's two stages on one image: person detection, then 33 landmarks in a rotated crop.

One job: run the two models of MediaPipe Pose (``pose_detection.tflite``,
``pose_landmark_full.tflite``) the way their model cards and MediaPipe's published graphs
describe (BlazePose, Bazarevsky et al. 2020; GHUM-based world landmarks):

1. **Detector.** The whole image, letterboxed (aspect kept, black bars) into 224×224, values
   in [-1, 1].  2254 SSD anchors (strides 8, 16, 32, 32, 32; 2 anchors a cell on the first two
   layers, 6 on the 28×28 / 14×14 / 7×7 grids merged, fixed size 1), box and 4 keypoints
   decoded relative to the anchor centre (scale 224), score = sigmoid(clip(raw, ±100)),
   weighted non-maximum suppression (IoU > 0.3 averaged by score).  Keypoint 0 is the hip
   centre, keypoint 1 the point that encodes the body's size and rotation.
2. **Region of interest.** A square centred on the hip centre, side 2·|kp1 − kp0|·1.25,
   rotated so that hip → kp1 points up in the crop (rotation = 90° − atan2(−dy, dx)).
3. **Landmarks.** The rotated square resampled to 256×256 (bilinear, border replicated,
   values in [0, 1]); 39 landmarks (33 of the body, then 2 auxiliary ones that give the next
   frame's region the same way as step 2, 4 unused), each x, y, z, visibility and presence
   (sigmoid).  x and y are refined by the 64×64 heatmap (a 7×7 window's sigmoid-weighted mean
   where its peak is ≥ 0.5), then mapped back to the image.  The pose's presence score (its
   own output) below 0.5 means no person in the region.  World landmarks: metres,
   origin between the hips, rotated back by the region's rotation in the image plane.

Conventions: pixels as in :mod:`humocap.camera` (pixel centres at integer coordinates, the
top-left pixel covers ``[-0.5, 0.5]²``, x right, y down).  MediaPipe's normalised
coordinates times the image size are read as such pixel-centre coordinates, as its own
resampling does (a crop corner maps to the first sample), so landmarks agree with
MediaPipe's to the sample.  World landmarks keep the model's axes: x to the image's right,
y down, z away from the camera, metres, hip-centred.  Images are RGB ``uint8`` ``(H, W, 3)``
(as :mod:`humocap.video` gives them).  Needs numpy and ai_edge_litert only.
"""

from __future__ import annotations

import math
import os
import threading
from dataclasses import dataclass

import numpy as np

from ..camera import Camera
from ..errors import HumocapError
from ..fit.landmarks import targets_from_mediapipe
from .models import load_model

__all__ = ["LANDMARK_NAMES", "COCO_FROM_BLAZEPOSE", "Region", "PersonBox", "Landmarks", "PoseDetection",
           "BlazePose", "check_image", "default_pipeline", "MAX_PEOPLE"]

#: MediaPipe Pose's 33 landmarks, in the model's order.
LANDMARK_NAMES = (
    "NOSE", "LEFT_EYE_INNER", "LEFT_EYE", "LEFT_EYE_OUTER", "RIGHT_EYE_INNER", "RIGHT_EYE",
    "RIGHT_EYE_OUTER", "LEFT_EAR", "RIGHT_EAR", "MOUTH_LEFT", "MOUTH_RIGHT", "LEFT_SHOULDER",
    "RIGHT_SHOULDER", "LEFT_ELBOW", "RIGHT_ELBOW", "LEFT_WRIST", "RIGHT_WRIST", "LEFT_PINKY",
    "RIGHT_PINKY", "LEFT_INDEX", "RIGHT_INDEX", "LEFT_THUMB", "RIGHT_THUMB", "LEFT_HIP",
    "RIGHT_HIP", "LEFT_KNEE", "RIGHT_KNEE", "LEFT_ANKLE", "RIGHT_ANKLE", "LEFT_HEEL",
    "RIGHT_HEEL", "LEFT_FOOT_INDEX", "RIGHT_FOOT_INDEX",
)

#: COCO's 17 keypoints (nose, eyes, ears, shoulders, elbows, wrists, hips, knees, ankles; left
#: before right) as indices into :data:`LANDMARK_NAMES`.
COCO_FROM_BLAZEPOSE = (0, 2, 5, 7, 8, 11, 12, 13, 14, 15, 16, 23, 24, 25, 26, 27, 28)

DETECTOR_SIZE = 224
LANDMARK_SIZE = 256
HEATMAP_KERNEL = 7
HEATMAP_MIN_CONFIDENCE = 0.5
NMS_IOU = 0.3
ROI_SCALE = 1.25
N_BODY = 33
N_ALL = 39
#: How many people :meth:`BlazePose.people` looks for by default.
MAX_PEOPLE = 6
#: A found person's box (of its landmarks) grows by this share of its longer side before
#: it is blanked out for the next search.
MASK_MARGIN = 0.15


def check_image(image) -> np.ndarray:
    """``image`` as a C-contiguous RGB ``uint8`` array ``(H, W, 3)``, or a HumocapError."""
    arr = np.asarray(image)
    if arr.dtype != np.uint8:
        raise HumocapError(f"image: expected RGB uint8 pixels (H, W, 3), got dtype {arr.dtype}")
    if arr.ndim != 3 or arr.shape[2] != 3:
        raise HumocapError(f"image: expected shape (H, W, 3) (RGB), got {arr.shape}")
    if arr.shape[0] < 8 or arr.shape[1] < 8:
        raise HumocapError(f"image: {arr.shape[1]}×{arr.shape[0]} px is too small to find a person in")
    return np.ascontiguousarray(arr)


def _sigmoid(x: np.ndarray) -> np.ndarray:
    return 1.0 / (1.0 + np.exp(-x))


def _normalize_angle(a: float) -> float:
    return a - 2 * math.pi * math.floor((a + math.pi) / (2 * math.pi))


@dataclass(frozen=True)
class Region:
    """A rotated square of the image, in pixels: centre ``(cx, cy)``, side ``size``, and
    ``rotation`` (radians; the crop's x axis is ``(cos, sin)`` in the image, y down)."""

    cx: float
    cy: float
    size: float
    rotation: float

    @classmethod
    def from_points(cls, centre, scale_point, scale: float = ROI_SCALE) -> Region:
        """The region of a centre (hip) point and its size/rotation point (steps 2 and 3)."""
        (x0, y0), (x1, y1) = centre, scale_point
        rotation = _normalize_angle(math.pi / 2 - math.atan2(-(y1 - y0), x1 - x0))
        size = 2.0 * math.hypot(x1 - x0, y1 - y0) * scale
        return cls(float(x0), float(y0), float(size), float(rotation))

    @classmethod
    def around(cls, box, scale: float = ROI_SCALE) -> Region:
        """An upright region around a person's box ``(x0, y0, x1, y1)`` px: its centre, side
        ``scale`` × its longer side (e.g. the box of the model's projection in the editor)."""
        x0, y0, x1, y1 = (float(v) for v in box)
        if not all(math.isfinite(v) for v in (x0, y0, x1, y1)) or x1 <= x0 or y1 <= y0:
            raise HumocapError(f"box: expected (x0, y0, x1, y1) px with x1 > x0 and y1 > y0, got {box!r}")
        return cls((x0 + x1) / 2, (y0 + y1) / 2, max(x1 - x0, y1 - y0) * scale, 0.0)

    def to_image(self, uv: np.ndarray) -> np.ndarray:
        """Crop coordinates in [0, 1] (``(..., 2)``) → image pixels."""
        c, s = math.cos(self.rotation), math.sin(self.rotation)
        x = (uv[..., 0] - 0.5) * self.size
        y = (uv[..., 1] - 0.5) * self.size
        return np.stack([self.cx + c * x - s * y, self.cy + s * x + c * y], axis=-1)

    def sample(self, image: np.ndarray, n: int, *, zero_border: bool) -> np.ndarray:
        """The region resampled to ``n × n`` (float32, the image's 0–255 values), bilinear."""
        j = np.arange(n, dtype=np.float32) / n
        grid = np.stack(np.broadcast_arrays(j[None, :], j[:, None]), axis=-1)
        return _bilinear(image, self.to_image(grid).astype(np.float32), zero_border)


def _bilinear(image: np.ndarray, xy: np.ndarray, zero_border: bool) -> np.ndarray:
    """Bilinear samples of ``image`` at pixel-centre coordinates ``xy`` ``(n, m, 2)``: the
    border replicated, or black (``zero_border``) beyond the image's outer pixel centres.

    As an 8-bit image warp does it (MediaPipe warps the uint8 frame, then scales the values):
    the coordinates on a 1/32 px grid, the samples rounded to whole 0–255 levels."""
    if zero_border:   # one black pixel around, then replicate that
        image = np.pad(image, ((1, 1), (1, 1), (0, 0)))
        xy = xy + np.float32(1.0)
    h, w = image.shape[:2]
    x = np.clip(np.rint(xy[..., 0].ravel() * 32) / 32, 0, w - 1)
    y = np.clip(np.rint(xy[..., 1].ravel() * 32) / 32, 0, h - 1)
    x0 = np.minimum(x.astype(np.intp), w - 2)       # x >= 0: truncation is floor
    y0 = np.minimum(y.astype(np.intp), h - 2)
    fx = (x - x0.astype(np.float32))[:, None]      # float32 throughout: the blend is the cost
    fy = (y - y0.astype(np.float32))[:, None]
    flat = image.reshape(-1, 3)
    i = y0 * w + x0
    a = np.take(flat, i, axis=0).astype(np.float32)     # np.take: far faster than flat[i]
    b = np.take(flat, i + 1, axis=0).astype(np.float32)
    c = np.take(flat, i + w, axis=0).astype(np.float32)
    d = np.take(flat, i + w + 1, axis=0).astype(np.float32)
    top = a + (b - a) * fx
    out = np.rint(top + (c + (d - c) * fx - top) * fy)
    return out.reshape(xy.shape[:-1] + (3,))


def _anchors() -> np.ndarray:
    """The detector's 2254 SSD anchor centres ``(x, y)`` in [0, 1] (all of size 1)."""
    centres = []
    for stride, per_cell in ((8, 2), (16, 2), (32, 6)):
        n = math.ceil(DETECTOR_SIZE / stride)
        ys, xs = np.meshgrid((np.arange(n) + 0.5) / n, (np.arange(n) + 0.5) / n, indexing="ij")
        cell = np.stack([xs.ravel(), ys.ravel()], axis=-1)
        centres.append(np.repeat(cell, per_cell, axis=0))
    return np.concatenate(centres).astype(np.float64)


ANCHORS = _anchors()


@dataclass(frozen=True)
class PersonBox:
    """One detection: ``score``, the face box ``(x0, y0, x1, y1)`` px and 4 keypoints ``(4, 2)`` px
    (hip centre, body size/rotation point, shoulder centre, upper-body point)."""

    score: float
    box: tuple[float, float, float, float]
    keypoints: np.ndarray

    def region(self) -> Region:
        return Region.from_points(self.keypoints[0], self.keypoints[1])


def _iou(box: np.ndarray, boxes: np.ndarray) -> np.ndarray:
    x0 = np.maximum(box[0], boxes[:, 0])
    y0 = np.maximum(box[1], boxes[:, 1])
    x1 = np.minimum(box[2], boxes[:, 2])
    y1 = np.minimum(box[3], boxes[:, 3])
    inter = np.clip(x1 - x0, 0, None) * np.clip(y1 - y0, 0, None)
    area = (box[2] - box[0]) * (box[3] - box[1])
    areas = (boxes[:, 2] - boxes[:, 0]) * (boxes[:, 3] - boxes[:, 1])
    union = area + areas - inter
    return np.where(union > 0, inter / np.where(union > 0, union, 1), 0.0)


def _weighted_nms(scores: np.ndarray, boxes: np.ndarray, keypoints: np.ndarray):
    """Weighted NMS: each kept detection is the score-weighted mean of those overlapping it."""
    order = np.argsort(-scores, kind="stable")
    kept = []
    while order.size:
        overlap = _iou(boxes[order[0]], boxes[order]) > NMS_IOU
        overlap[0] = True
        group = order[overlap]
        wts = scores[group][:, None]
        box = (boxes[group] * wts).sum(0) / wts.sum()
        kps = (keypoints[group] * wts[:, :, None]).sum(0) / wts.sum()
        kept.append((float(scores[order[0]]), box, kps))
        order = order[~overlap]
    return kept


@dataclass(frozen=True)
class Landmarks:
    """The landmark model's answer in one region (image pixels, before any smoothing)."""

    points: np.ndarray      # (39, 3): x, y px and z (px, MediaPipe's depth scaled like x)
    visibility: np.ndarray  # (39,)
    presence: np.ndarray    # (39,)
    world: np.ndarray       # (39, 3) m, hip-centred
    score: float            # the pose's presence
    region: Region

    def next_region(self) -> Region:
        """The region for the next frame, from the two auxiliary landmarks."""
        return Region.from_points(self.points[N_BODY, :2], self.points[N_BODY + 1, :2])


@dataclass(frozen=True)
class PoseDetection:
    """One person's 33 landmarks in one image.

    Attributes
    ----------
    landmarks : (33, 2) float array
        Image pixels (u, v), BlazePose's order (:data:`LANDMARK_NAMES`).
    visibility : (33,) float array
        The model's probability that each landmark is visible (not occluded), 0–1.
    presence : (33,) float array
        The probability that each landmark lies inside the image region, 0–1.
    world : (33, 3) float array
        Metres, origin between the hips (x right, y down, z away from the camera).
    depth : (33,) float array
        MediaPipe's relative depth per landmark, in pixels (smaller is nearer), hip-centred.
    score : float
        The pose's presence score (the landmark model's own), 0–1.
    region : Region
        The rotated square the landmark model saw.
    """

    landmarks: np.ndarray
    visibility: np.ndarray
    presence: np.ndarray
    world: np.ndarray
    depth: np.ndarray
    score: float
    region: Region

    names = LANDMARK_NAMES

    @classmethod
    def from_landmarks(cls, found: Landmarks) -> PoseDetection:
        def frozen(a):
            a = np.array(a, dtype=np.float64)
            a.setflags(write=False)
            return a
        return cls(frozen(found.points[:N_BODY, :2]), frozen(found.visibility[:N_BODY]),
                   frozen(found.presence[:N_BODY]), frozen(found.world[:N_BODY]),
                   frozen(found.points[:N_BODY, 2]), float(found.score), found.region)

    def as_rows(self) -> np.ndarray:
        """``(33, 4)`` rows ``[u, v, depth, visibility]``, as the shared MediaPipe files store them."""
        return np.column_stack([self.landmarks, self.depth, self.visibility])

    def targets(self, *, min_visibility: float = 0.5, camera: Camera | None = None) -> dict[str, tuple[float, float]]:
        """Fit targets for :func:`humocap.fit.fit_pose`: the humanoid's joints and sites
        (the mapping of :mod:`humocap.fit.landmarks`), landmarks below ``min_visibility``
        or outside ``camera``'s image left out."""
        return targets_from_mediapipe(LANDMARK_NAMES, self.as_rows(), min_visibility=min_visibility,
                                      camera=camera)



def _refine(xy: np.ndarray, heatmap: np.ndarray) -> np.ndarray:
    """Heatmap refinement of crop coordinates ``xy`` (39, 2) in [0, 1]; ``heatmap`` (64, 64, 39)."""
    hh, hw, n = heatmap.shape
    col = np.floor(xy[:, 0] * hw).astype(np.int64)
    row = np.floor(xy[:, 1] * hh).astype(np.int64)
    ok = (col >= 0) & (col < hw) & (row >= 0) & (row < hh)
    half = (HEATMAP_KERNEL - 1) // 2
    k = np.arange(-half, half + 1)
    rows = row[:, None, None] + k[None, :, None]
    cols = col[:, None, None] + k[None, None, :]
    inside = (rows >= 0) & (rows < hh) & (cols >= 0) & (cols < hw)
    values = heatmap[np.clip(rows, 0, hh - 1), np.clip(cols, 0, hw - 1), np.arange(n)[:, None, None]]
    conf = _sigmoid(values) * inside
    total = conf.sum(axis=(1, 2))
    peak = conf.max(axis=(1, 2))
    use = ok & (peak >= HEATMAP_MIN_CONFIDENCE) & (total > 0)
    out = xy.copy()
    safe = np.where(total > 0, total, 1.0)
    out[use, 0] = ((cols * conf).sum(axis=(1, 2)) / safe / hw)[use]
    out[use, 1] = ((rows * conf).sum(axis=(1, 2)) / safe / hh)[use]
    return out


class BlazePose:
    """The two models, loaded once (checked, see :mod:`humocap.detect.models`).  Not
    thread-safe by itself: each call holds a lock."""

    def __init__(self, models_dir=None, *, num_threads: int | None = 2, min_score: float = 0.5):
        self.detector = load_model("detector", models_dir, num_threads=num_threads)
        self.landmarker = load_model("landmarks", models_dir, num_threads=num_threads)
        self.min_score = float(min_score)
        self._lock = threading.Lock()
        self._det_in = self.detector.get_input_details()[0]["index"]
        outs = {tuple(d["shape"]): d["index"] for d in self.detector.get_output_details()}
        self._det_out = outs[(1, 2254, 12)], outs[(1, 2254, 1)]
        self._lm_in = self.landmarker.get_input_details()[0]["index"]
        outs = {tuple(d["shape"]): d["index"] for d in self.landmarker.get_output_details()}
        self._lm_out = outs[(1, 195)], outs[(1, 1)], outs[(1, 64, 64, 39)], outs[(1, 117)]

    def detect(self, image: np.ndarray) -> list[PersonBox]:
        """Every person the detector finds in ``image``, best first (step 1)."""
        h, w = image.shape[:2]
        side = float(max(w, h))
        letterbox = Region(w / 2, h / 2, side, 0.0)  # the whole image, centred (MediaPipe: 0.5 · size)
        x = letterbox.sample(image, DETECTOR_SIZE, zero_border=True) * (2.0 / 255.0) - 1.0
        with self._lock:
            self.detector.set_tensor(self._det_in, x[None])
            self.detector.invoke()
            raw = self.detector.get_tensor(self._det_out[0])[0].astype(np.float64)
            logits = self.detector.get_tensor(self._det_out[1])[0, :, 0].astype(np.float64)
        scores = _sigmoid(np.clip(logits, -100.0, 100.0))
        keep = scores >= self.min_score
        if not keep.any():
            return []
        raw, scores, anchors = raw[keep], scores[keep], ANCHORS[keep]
        centre = raw[:, 0:2] / DETECTOR_SIZE + anchors
        half = raw[:, 2:4] / DETECTOR_SIZE / 2
        boxes = np.concatenate([centre - half, centre + half], axis=1)
        kps = raw[:, 4:12].reshape(-1, 4, 2) / DETECTOR_SIZE + anchors[:, None, :]
        people = []
        for score, box, kp in _weighted_nms(scores, boxes, kps):
            box_px = letterbox.to_image(box.reshape(2, 2)).ravel()
            people.append(PersonBox(score, tuple(float(v) for v in box_px), letterbox.to_image(kp)))
        return people

    def people(self, image: np.ndarray, max_people: int = MAX_PEOPLE, min_presence: float = 0.5) -> list[Landmarks]:
        """Up to ``max_people`` people in ``image``, each one's landmarks from its own region.

        BlazePose's detector is built for the most prominent person: on a crowd its SSD
        gives one detection after NMS.  So the search repeats: each person found (landmark
        presence ≥ ``min_presence``) is blanked out of the detector's copy of the image (the
        box of its visible landmarks, :data:`MASK_MARGIN` wider), and the detector runs
        again, until it finds nobody new.  The landmark model always sees the image itself.
        The first is the detector's most confident person (what :meth:`detect` gives first)."""
        if isinstance(max_people, bool) or not isinstance(max_people, int) or max_people < 1:
            raise HumocapError(f"max_people: expected a whole number >= 1, got {max_people!r}")
        work = None
        found: list[Landmarks] = []
        for _ in range(max_people):
            people = self.detect(image if work is None else work)
            fresh = [p for p in people if not any(_inside_box(p.keypoints[0], _box(f)) for f in found)]
            if not fresh:
                break
            one = self.landmarks(image, fresh[0].region())
            if one.score < min_presence:
                break
            found.append(one)
            work = image.copy() if work is None else work
            h, w = image.shape[:2]
            x0, y0, x1, y1 = _box(one)
            work[max(int(y0), 0):min(int(math.ceil(y1)) + 1, h), max(int(x0), 0):min(int(math.ceil(x1)) + 1, w)] = 0
        return found

    def landmarks(self, image: np.ndarray, region: Region) -> Landmarks:
        """The landmark model on ``region`` of ``image`` (step 3)."""
        x = region.sample(image, LANDMARK_SIZE, zero_border=False) * (1.0 / 255.0)
        with self._lock:
            self.landmarker.set_tensor(self._lm_in, x[None])
            self.landmarker.invoke()
            raw = self.landmarker.get_tensor(self._lm_out[0])[0].astype(np.float64).reshape(N_ALL, 5)
            flag = float(self.landmarker.get_tensor(self._lm_out[1])[0, 0])
            heatmap = self.landmarker.get_tensor(self._lm_out[2])[0]
            world = self.landmarker.get_tensor(self._lm_out[3])[0].astype(np.float64).reshape(N_ALL, 3)
        xy = _refine(raw[:, :2] / LANDMARK_SIZE, heatmap)
        points = np.empty((N_ALL, 3))
        points[:, :2] = region.to_image(xy)
        points[:, 2] = raw[:, 2] / LANDMARK_SIZE * region.size
        c, s = math.cos(region.rotation), math.sin(region.rotation)
        wx, wy = world[:, 0].copy(), world[:, 1].copy()
        world[:, 0], world[:, 1] = c * wx - s * wy, s * wx + c * wy
        return Landmarks(points, _sigmoid(raw[:, 3]), _sigmoid(raw[:, 4]), world, flag, region)


def _box(found: Landmarks) -> tuple[float, float, float, float]:
    """The box of a person's visible landmarks (all of them when none is), widened by
    :data:`MASK_MARGIN` of its longer side."""
    pts = found.points[:N_BODY, :2]
    seen = pts[found.visibility[:N_BODY] >= 0.5]
    pts = seen if len(seen) >= 3 else pts
    (x0, y0), (x1, y1) = pts.min(axis=0), pts.max(axis=0)
    m = MASK_MARGIN * max(x1 - x0, y1 - y0)
    return float(x0 - m), float(y0 - m), float(x1 + m), float(y1 + m)


def _inside_box(point, box) -> bool:
    return box[0] <= point[0] <= box[2] and box[1] <= point[1] <= box[3]


_DEFAULT: dict[str, BlazePose] = {}
_DEFAULT_LOCK = threading.Lock()


def default_pipeline(models_dir=None) -> BlazePose:
    """One shared :class:`BlazePose` per model folder (default :func:`~humocap.detect.models.models_dir`),
    loaded on first use."""
    key = os.fspath(models_dir) if models_dir is not None else ""
    with _DEFAULT_LOCK:
        if key not in _DEFAULT:
            _DEFAULT[key] = BlazePose(models_dir)
        return _DEFAULT[key]
