"""What the benchmarks build their material from: video frames cycled from a file, and the
shared motion captures retargeted onto the humanoid (the synthetic oracle's truth) with
cameras that film them and a start pose placed in front of those cameras."""

from __future__ import annotations

import itertools
import warnings
from collections.abc import Iterator, Sequence
from pathlib import Path

import cv2
import numpy as np

import humocap
from humocap import forward_kinematics
from humocap.camera import Camera
from humocap.errors import GimbalLockWarning
from humocap.fit import anatomical_limits
from humocap.io import bvh
from humocap.retarget import retarget
from humocap.rotations import euler_from_quat, euler_from_quat_per_joint, matrix_from_quat, quat_from_matrix

#: The oracle's image size (``bench_fit.py``, ``bench_assist.py``).
W, H = 1920, 1080
DATA = Path(__file__).resolve().parents[2] / "shared" / "data"
if not DATA.exists():
    DATA = Path("/work/shared/data")
#: The shared motion captures (BVH).
BVH_DIR = DATA / "bvh"


def cycled_frames(path: Path, count: int, size: tuple[int, int] | None = None) -> Iterator[np.ndarray]:
    """`count` RGB frames: the video at `path` decoded from the start again and again,
    scaled to ``size = (width, height)`` by area averaging if given."""
    done = 0
    while done < count:
        cap = cv2.VideoCapture(str(path), cv2.CAP_FFMPEG)
        try:
            while done < count:
                ok, bgr = cap.read()
                if not ok:
                    break
                if size is not None and (bgr.shape[1], bgr.shape[0]) != tuple(size):
                    bgr = cv2.resize(bgr, size, interpolation=cv2.INTER_AREA)
                yield cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)
                done += 1
        finally:
            cap.release()


def mocap_paths(names: Sequence[str] | None = None) -> list[Path]:
    """The BVH files of :data:`BVH_DIR`, sorted; ``names`` keeps those whose stem contains
    one of the given strings.  Raises ``SystemExit`` naming the choices when none match."""
    paths = sorted(BVH_DIR.glob("*.bvh"))
    if names:
        paths = [p for p in paths if any(n in p.stem for n in names)]
        if not paths:
            raise SystemExit(f"--clips {' '.join(names)}: no clip matches; the clips are "
                             f"{', '.join(p.stem for p in sorted(BVH_DIR.glob('*.bvh')))}")
    return paths


def retargeted(path: Path):
    """The motion capture at ``path`` retargeted onto the humanoid (a ``humocap.Motion``;
    the retarget's warnings about dropped channels are silenced)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return retarget(bvh.load(path)[1])


def truth_pose(motion, frame: int):
    """Frame ``frame`` of a retargeted ``motion`` as a ``humocap.Pose`` with Euler angles in
    the skeleton's orders (what the sliders show)."""
    sk = motion.skeleton
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", GimbalLockWarning)
        e = euler_from_quat_per_joint(motion.rotations[frame], sk.euler_orders)
    return humocap.Pose.from_euler(sk, motion.root_positions[frame], e)


def world_points(sk, pose) -> np.ndarray:
    """World positions (P, 3) of a pose's joints, then its sites."""
    _, tf = forward_kinematics(sk, pose.root_position, pose.rotations)
    return sk.point_positions(tf)


def tracking_cameras(rng, roots: np.ndarray, points: np.ndarray) -> tuple[list[Camera], dict]:
    """Cameras of the oracle (``bench_fit.py``) that follow the subject: f uniform in
    1000–1500 px at :data:`W` × :data:`H`, 2.5–6 m away, yaw uniform, height 0.3–2.2 m, drawn
    once from ``rng``; at each key (root ``roots[k]``, points ``points[k]``) the camera sits
    at that offset from the root and looks at it.  Redrawn until every point of every key is
    inside the image.  Returns the cameras and the draw (f, d, yaw_deg, height)."""
    for _ in range(500):
        f = rng.uniform(1000, 1500)
        d = rng.uniform(2.5, 6.0)
        yaw = rng.uniform(0, 2 * np.pi)
        height = rng.uniform(0.3, 2.2)
        offset = np.array([d * np.sin(yaw), 0.0, d * np.cos(yaw)])
        cams = []
        for root, pts in zip(roots, points):
            eye = np.array([root[0] + offset[0], height, root[2] + offset[2]])
            cam = Camera(W, H, f).look_at(eye, root)
            uv = cam.project(pts)
            if not (np.all(np.isfinite(uv)) and np.all((uv > 8) & (uv < [W - 9, H - 9]))):
                break
            cams.append(cam)
        else:
            return cams, {"f": f, "d": d, "yaw_deg": np.degrees(yaw), "height": height}
    raise RuntimeError("no tracking camera keeps the whole body in the image at every key")


def clip_limits(sk, truths) -> tuple[np.ndarray, int]:
    """The anatomical limits widened to admit every key's truth, and how many Euler angle
    bounds had to move."""
    base = anatomical_limits(sk)
    e = np.stack([t.euler for t in truths])
    lim = base.copy()
    lim[..., 0] = np.minimum(lim[..., 0], e.min(0) - 1e-9)
    lim[..., 1] = np.maximum(lim[..., 1], e.max(0) + 1e-9)
    return lim, int(np.sum(lim[1:] != base[1:]))


def _nearest_right_angle(R: np.ndarray) -> np.ndarray:
    """Of the 24 rotations that map axes onto axes, the nearest to ``R``."""
    best, score = np.eye(3), -np.inf
    for perm in itertools.permutations(range(3)):
        for signs in itertools.product((1.0, -1.0), repeat=3):
            Q = np.zeros((3, 3))
            Q[list(range(3)), list(perm)] = signs
            if np.linalg.det(Q) > 0 and np.trace(Q.T @ R) > score:
                best, score = Q, np.trace(Q.T @ R)
    return best


def placed_rest(sk, cam: Camera, truth, truth_uv: np.ndarray):
    """The first key's start: the rest pose turned to the truth's orientation rounded to
    right angles in the camera's upright frame, root on the ray through the root's pixel
    at the depth where its size in the image matches the person's."""
    rest = humocap.Pose.rest(sk)
    toward = cam.position - truth.root_position
    toward[1] = 0.0
    z = toward / np.linalg.norm(toward)
    y = np.array([0.0, 1.0, 0.0])
    F = np.stack([np.cross(y, z), y, z], axis=1)            # columns: the camera's upright frame
    R0 = F @ _nearest_right_angle(F.T @ matrix_from_quat(truth.rotations[0]))
    e = rest.euler_angles(sk)
    e[0] = euler_from_quat(quat_from_matrix(R0), sk.euler_orders[0])
    pose = humocap.Pose.from_euler(sk, np.zeros(3), e)
    X = world_points(sk, pose)                                 # root at the origin
    Xc = X @ cam.rotation.T                                    # camera axes
    spread_m = np.sqrt(np.mean(np.sum((Xc[:, :2] - Xc[:, :2].mean(0)) ** 2, -1)))
    spread_px = np.sqrt(np.mean(np.sum((truth_uv - truth_uv.mean(0)) ** 2, -1)))
    depth = cam.focal * spread_m / spread_px
    u, v = truth_uv[0]
    ray = np.array([(u - cam.cx) / cam.focal, (v - cam.cy) / cam.focal, 1.0])
    root = (depth * ray - cam.translation) @ cam.rotation     # R^T (x - t)
    return pose.with_root_position(root)
