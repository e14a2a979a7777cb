"""What the benchmarks build their material from: video frames cycled from a file, and the
shared motion captures retargeted onto the humanoid (the synthetic oracle's truth)."""

from __future__ import annotations

import warnings
from collections.abc import Iterator, Sequence
from pathlib import Path

import cv2
import numpy as np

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
    from humocap.io import bvh
    from humocap.retarget import retarget

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return retarget(bvh.load(path)[1])


def truth_pose(motion, frame: int):
    """Frame ``frame`` of a retargeted ``motion`` as a ``humocap.Pose`` with Euler angles in
    the skeleton's orders (what the sliders show)."""
    import humocap
    from humocap.errors import GimbalLockWarning
    from humocap.rotations import euler_from_quat_per_joint

    sk = motion.skeleton
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", GimbalLockWarning)
        e = euler_from_quat_per_joint(motion.rotations[frame], sk.euler_orders)
    return humocap.Pose.from_euler(sk, motion.root_positions[frame], e)
