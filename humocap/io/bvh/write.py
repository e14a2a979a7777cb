"""Writing BVH files that Blender reads back to the same joint positions (see
:mod:`humocap.io.bvh`): channel orders, Euler angles unwrapped over frames, exact numbers."""

from __future__ import annotations

import os
import warnings
from collections.abc import Mapping, Sequence

import numpy as np

from ...errors import GimbalLockWarning, HumocapError
from ...motion import Motion
from ...rotations import euler_from_quat
from ...skeleton import Skeleton
from ..files import atomic_write_text
from .names import CHANNEL_NAMES, ROTATION_CHANNELS

__all__ = ["save", "unwrapped_angles"]

_ROTATIONS = ROTATION_CHANNELS

def save(path: str | os.PathLike, skeleton: Skeleton, motion: Motion, *,
         channel_orders: Mapping[str, str] | Sequence[str] | str | None = None,
         precision: int = 6) -> None:
    """Write a motion as a BVH file (metres, Y-up, LF line ends), atomically.

    Parameters
    ----------
    path : str or os.PathLike
    skeleton : Skeleton
        Joints are written depth-first, children in index order (the skeleton's own
        order when it is depth-first, as loaded BVH skeletons and the built-in humanoid
        are).  Names must be single words without braces.
    motion : Motion
        Its rotations ``(F, J, 4)`` and root positions drive ``skeleton``; joints whose
        ``motion.offsets`` differ from their rest offset in some frame get position
        channels.
    channel_orders : str, sequence of str or mapping of joint name to str, optional
        Rotation channel order per joint (a permutation of ``"XYZ"``); one string for all
        joints, one per joint, or some joints by name.  Default: ``skeleton.euler_orders``.
    precision : int
        Decimals of the motion values (metres and degrees): 6 is 1 µm and 1e-6°.

    Raises
    ------
    HumocapError
        If the skeleton and motion disagree, an order is not a permutation of ``"XYZ"``
        (BVH cannot write proper Euler orders such as ``"ZXZ"``), or a name cannot be
        written.

    Warns
    -----
    UserWarning
        When a joint's rotation is at gimbal lock in its order in some frame: the angles
        still give the exact rotation, but its angle curves may jump there.

    Examples
    --------
    >>> from humocap.io.bvh import load
    >>> skeleton, motion = load("walk.bvh")
    >>> save("walk_copy.bvh", skeleton, motion)
    >>> _, again = load("walk_copy.bvh")
    >>> bool(np.abs(again.joint_positions() - motion.joint_positions()).max() < 1e-5)
    True
    """
    if not isinstance(skeleton, Skeleton):
        raise HumocapError(f"skeleton: expected a humocap Skeleton, got {type(skeleton).__name__}")
    if not isinstance(motion, Motion):
        raise HumocapError(f"motion: expected a humocap Motion, got {type(motion).__name__}")
    if motion.rotations.shape[1] != len(skeleton):
        raise HumocapError(f"motion: has {motion.rotations.shape[1]} joints, the skeleton has "
                           f"{len(skeleton)}")
    if isinstance(precision, bool) or not isinstance(precision, (int, np.integer)) \
            or not 0 <= precision <= 17:
        raise HumocapError(f"precision: expected a number of decimals from 0 to 17, got {precision!r}")
    for name in skeleton.joint_names:
        if not name or any(c.isspace() or c in "{}" for c in name):
            raise HumocapError(f"skeleton: joint name {name!r} cannot be written to BVH; expected "
                               "one word without braces")
    motion.check_uniform("a BVH file")
    orders = _channel_orders(skeleton, channel_orders)
    angles = unwrapped_angles(skeleton, motion.rotations, orders)
    moving = np.zeros(len(skeleton), dtype=bool)
    moving[0] = True
    if motion.offsets is not None:
        moving[1:] = np.any(motion.offsets[:, 1:] != skeleton.offsets[1:], axis=0).any(axis=-1)
    joint_order = _depth_first(skeleton.parents)
    columns, channels = [], {}
    for j in joint_order:
        channels[j] = [_ROTATIONS[a] for a in orders[j]]
        if moving[j]:
            columns.append(motion.root_positions if j == 0 else motion.offsets[:, j])
            channels[j] = list(CHANNEL_NAMES[:3]) + channels[j]
        columns.append(angles[:, j])
    values = np.round(np.concatenate(columns, axis=1), int(precision)) + 0.0
    row = " ".join([f"%.{int(precision)}f"] * values.shape[1])
    lines = _hierarchy_lines(skeleton, joint_order, channels)
    lines += ["MOTION", f"Frames: {len(values)}", f"Frame Time: {_exact(1.0 / motion.fps)}"]
    lines += [row % tuple(r) for r in values.tolist()]
    atomic_write_text(path, "\n".join(lines) + "\n")


def _channel_orders(skeleton: Skeleton, channel_orders) -> list[str]:
    names = skeleton.joint_names
    if channel_orders is None:
        orders = list(skeleton.euler_orders)
    elif isinstance(channel_orders, str):
        orders = [channel_orders] * len(names)
    elif isinstance(channel_orders, Mapping):
        unknown = [k for k in channel_orders if k not in names]
        if unknown:
            raise HumocapError(f"channel_orders: unknown joint {unknown[0]!r}")
        orders = [channel_orders.get(n, o) for n, o in zip(names, skeleton.euler_orders)]
    else:
        orders = list(channel_orders)
        if len(orders) != len(names):
            raise HumocapError(f"channel_orders: expected {len(names)} orders, one per joint, "
                               f"got {len(orders)}")
    for name, order in zip(names, orders):
        if not isinstance(order, str) or sorted(order) != ["X", "Y", "Z"]:
            raise HumocapError(f"channel_orders: {name} has order {order!r}; BVH needs a permutation "
                               "of 'XYZ' (pass channel_orders= for joints with proper Euler orders)")
    return orders


def unwrapped_angles(skeleton: Skeleton, rotations: np.ndarray, orders: list[str]) -> np.ndarray:
    """Euler angles (F, J, 3), degrees, in each joint's order, as BVH and CSV files write
    them: each angle unwrapped over frames (no step over 180°), the principal branch of the
    decomposition kept, so every row gives its frame's rotation exactly.  (For smooth paths
    that should also stay on one branch through gimbal lock, see
    :func:`humocap.rotations.continuous_euler`.)  One warning names the joints at gimbal lock."""
    angles = np.empty(rotations.shape[:2] + (3,))
    locked = []
    for j, order in enumerate(orders):
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", GimbalLockWarning)
            angles[:, j] = euler_from_quat(rotations[:, j], order, degrees=True)
        for w in caught:
            if issubclass(w.category, GimbalLockWarning):
                locked.append(skeleton.joint_names[j])
            else:
                warnings.warn(w.message, w.category, stacklevel=3)
    if locked:
        warnings.warn(f"gimbal lock in the Euler angles of {', '.join(dict.fromkeys(locked))}: the "
                      "written angles give the exact rotations, but their curves may jump there",
                      UserWarning, stacklevel=3)
    return np.unwrap(angles, period=360.0, axis=0) if len(angles) else angles


def _depth_first(parents: np.ndarray) -> list[int]:
    children: dict[int, list[int]] = {}
    for j in range(1, len(parents)):
        children.setdefault(int(parents[j]), []).append(j)
    order, stack = [], [0]
    while stack:
        j = stack.pop()
        order.append(j)
        stack.extend(reversed(children.get(j, [])))
    return order


def _hierarchy_lines(skeleton: Skeleton, joint_order: list[int],
                     channels: dict[int, list[str]]) -> list[str]:
    depth = {0: 0}
    lines = ["HIERARCHY"]
    open_blocks: list[int] = []                   # joints whose '}' is still to come
    for j in joint_order:
        parent = int(skeleton.parents[j])
        if j:
            depth[j] = depth[parent] + 1
        while open_blocks and open_blocks[-1] != parent:
            lines.append("\t" * depth[open_blocks.pop()] + "}")
        pad = "\t" * depth[j]
        lines += [f"{pad}{'JOINT' if j else 'ROOT'} {skeleton.joint_names[j]}", pad + "{",
                  f"{pad}\tOFFSET {_vector(skeleton.offsets[j])}",
                  f"{pad}\tCHANNELS {len(channels[j])} {' '.join(channels[j])}"]
        if not np.any(skeleton.parents == j):
            lines += [f"{pad}\tEnd Site", f"{pad}\t{{",
                      f"{pad}\t\tOFFSET {_vector(skeleton.segment_ends[j])}", f"{pad}\t}}"]
        open_blocks.append(j)
    while open_blocks:
        lines.append("\t" * depth[open_blocks.pop()] + "}")
    return lines


def _exact(x: float) -> str:
    """Shortest positional digits that read back to the same float (no exponent)."""
    return np.format_float_positional(float(x) + 0.0, unique=True, trim="-")


def _vector(v: np.ndarray) -> str:
    return " ".join(_exact(x) for x in v)
