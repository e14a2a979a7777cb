"""glTF 2.0 export: the humanoid as a node per joint, a rigid mesh per segment, animated.

The file
--------
:func:`save` writes ``.glb`` (binary glTF: a JSON chunk and a BIN chunk) or ``.gltf``
(JSON, self-contained: the buffer is embedded as a base64 ``data:`` URI, so there is one
file to move around and no sidecar ``.bin`` to lose), chosen by the path's extension.

* **Nodes.** One node per joint, named after it, node ``i`` = joint ``i``; the children
  of a node are the joint's children; the scene's one root node is joint 0.  A node's
  ``translation`` is the joint's rest offset (``Skeleton.offsets[i]``, its centre in the
  parent's frame), the root's is its world position, and its ``rotation`` is the joint's
  local rotation, both at the first exported time.  So node transforms compose exactly as
  humocap's forward kinematics: ``T_i = T_parent · Translate(offset) · R(q_i)``.
* **Meshes.** Every drawn segment (``segment_radii > 0``) is a low-poly capsule with
  ``POSITION``, ``NORMAL`` (unit, outward) and triangle indices (counter-clockwise seen
  from outside), in the joint's own frame and attached to the joint's node: rigid, no
  skin.  The capsule's rounded ends reach ``segment_starts`` and ``segment_ends`` (as in
  :attr:`humocap.Skeleton.height`).  Three materials colour the segments by side in the
  rest pose: ``left`` (+X of the root, blue), ``right`` (red) and ``midline`` (grey).
* **Cameras** (optional, ``cameras=``; by default the rig's of a key file posed on several
  cameras, :class:`humocap.io.rigkeys.RigKeyframeSet`): one node per camera, named after
  it, a root of the scene beside joint 0, with a ``perspective`` camera: ``yfov = 2
  atan(height / (2 fy))``, ``aspectRatio = (width / fx) / (height / fy)``, ``znear`` 0.01 m,
  no ``zfar``.  The node is placed at the camera's centre and turned so that its −Z looks
  along the camera's optical axis and its +Y is the image's up (glTF's camera axes; OpenCV's
  turned half a turn about x).  glTF's camera has no principal point and no lens
  distortion: the node's ``extras.humocap_camera`` keeps the whole camera
  (:meth:`humocap.camera.Camera.to_dict`).  The cameras are in the world the keys are in.
* **Animation.** One animation, ``"humocap"``: a ``rotation`` channel for every joint,
  a ``translation`` channel for the root and for every joint whose per-frame offsets
  (``Motion.offsets``, BVH joints with position channels) differ from its rest offset.
  All samplers are ``LINEAR`` (slerp for rotations) and share one input accessor: times
  in seconds, ``frame / fps``, starting at 0 (video frame 0).  The animation's
  ``extras.fps`` records the frame rate.
* **Key frames.** Given a :class:`humocap.KeyframeSet` (and ``method="slerp"``, the
  default) only the keys are written: glTF's own slerp then replays exactly
  ``KeyframeSet.interpolate("slerp")``, translation included (linear).  Keys are added
  where that needs them: at frame 0 and at the last video frame (holding the first and
  last key's pose, as humocap does) and midway between two keys where some joint turns
  more than :data:`humocap.motion.NEAR_HALF_TURN` (170°), so that no segment is near the
  half turn at which the way round depends on rounding (the midpoint lies on humocap's
  slerp arc, so the motion is unchanged).  Any other ``method`` is baked: the motion
  interpolated at every frame.  A :class:`humocap.Motion` (a sampled animation, e.g. a
  BVH clip) is written frame by frame, with or without a ``method``.

Clients
-------
The files pass the Khronos glTF validator with no errors, warnings, infos or hints.
Blender 3.4's importer (tested in ``tests/test_blender.py``) turns the nodes into objects
(empties, or meshes where a segment is drawn), not bones, and maps Y-up to its Z-up by
``(x, y, z) → (x, -z, y)``.  It replays rotations as per-component F-curves, i.e. nlerp
between keys rather than glTF's slerp: exact at every written key, a few centimetres off
between sparse keys that are far apart.  For Blender, export the baked motion
(``save(path, keys.skeleton, keys.interpolate("slerp"))``), which has a key per frame.

Conventions at the boundary
---------------------------
* **Axes and units:** glTF is right-handed, **+Y up**, metres, and an asset's front faces
  **+Z** with its left at +X, which is humocap's world (see :mod:`humocap.skeleton`):
  positions and offsets are written unchanged.
* **Quaternions:** glTF stores (x, y, z, w), scalar last; humocap's are (w, x, y, z).
  :func:`_gltf_from_quat` is the one reorder.  Over time, every rotation keeps the sign of
  the previous one (:func:`humocap.rotations.make_continuous`, dot >= 0), so players that
  do and players that do not flip signs in their slerp both take the short way.
* **Precision:** the binary data are float32, as glTF requires for animation and vertex
  data (6e-8 relative: joint positions within a few micrometres); node transforms in
  the JSON are float64.

The file is replaced atomically (temporary file, fsync, rename).
"""

from __future__ import annotations

import base64
import json
import os
import struct
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from .._version import __version__
from ..camera import Camera
from ..errors import HumocapError
from ..interpolation import METHODS, check_method
from ..motion import NEAR_HALF_TURN, KeyframeSet, Motion
from ..rotations import make_continuous, quat_angle, quat_from_matrix
from ..skeleton import Skeleton, forward_kinematics
from .files import atomic_write_bytes, atomic_write_text
from .rigkeys import RigKeyframeSet

__all__ = ["save"]

_FLOAT, _UNSIGNED_SHORT, _UNSIGNED_INT = 5126, 5123, 5125
_ARRAY_BUFFER, _ELEMENT_ARRAY_BUFFER = 34962, 34963
_COMPONENT = {np.dtype(np.float32): _FLOAT, np.dtype(np.uint16): _UNSIGNED_SHORT,
              np.dtype(np.uint32): _UNSIGNED_INT}
_TYPE = {1: "SCALAR", 3: "VEC3", 4: "VEC4"}
_GLB_MAGIC, _GLB_JSON, _GLB_BIN = b"glTF", 0x4E4F534A, 0x004E4942

#: Capsule resolution: sides around, and latitude rings per half from the equator (the
#: pole is one more vertex): 8 × 2 × 3 + 2 = 50 vertices, 96 triangles.
_SIDES, _RINGS = 8, 3

#: (name, linear RGBA) of the materials, indexed by side: 0 midline, 1 left, 2 right.
_MATERIALS = (("midline", (0.6, 0.6, 0.6, 1.0)), ("left", (0.15, 0.3, 0.8, 1.0)),
              ("right", (0.8, 0.2, 0.15, 1.0)))


def save(path: str | os.PathLike, skeleton: Skeleton, motion: Motion | KeyframeSet, *,
         method: str | None = None, cameras: Mapping[str, Camera] | bool | None = None) -> None:
    """Write a motion (or key frames) as glTF 2.0: ``.glb`` binary or ``.gltf`` JSON.

    Parameters
    ----------
    path : str or os.PathLike
        Ends in ``.glb`` (binary) or ``.gltf`` (JSON with the buffer embedded).
    skeleton : Skeleton
        The joints, their rest offsets and segments; must have the motion's joints.
    motion : Motion or KeyframeSet
        A Motion is written frame by frame.  A KeyframeSet is written as its keys (see
        the module notes), or baked with ``method``.
    method : str, optional
        For a KeyframeSet: ``"slerp"`` (default) writes the keys, glTF's ``LINEAR``
        sampler being slerp; any other of :data:`humocap.METHODS` writes
        ``motion.interpolate(method)`` at every frame.  A Motion is already sampled:
        every frame is written whatever the (valid) method, as :func:`humocap.io.hanim.save_x3d`
        does, so one call serves key frames and motions alike (``humocap export``).
    cameras : dict of str to Camera, bool or None
        Camera nodes to add (see the module notes): None (default) the rig's cameras of a
        key set posed on a rig, else none; False none; True the rig's (an error without
        one); a dict those cameras.

    Raises
    ------
    HumocapError
        For another extension, a skeleton that does not match the motion, a motion
        without frames, or an unknown method.

    Examples
    --------
    >>> from humocap.io import bvh
    >>> from humocap.retarget import keys_from_motion, retarget
    >>> skeleton, motion = bvh.load("walk.bvh")
    >>> save("walk.glb", skeleton, motion)                      # every frame
    >>> keys = keys_from_motion(retarget(motion), every=18)
    >>> save("keys.gltf", keys.skeleton, keys)                  # the keys, slerp in between
    >>> open("walk.glb", "rb").read(4)
    b'glTF'
    """
    suffix = Path(path).suffix.lower()
    if suffix not in (".glb", ".gltf"):
        raise HumocapError(f"path: expected a .glb or .gltf file name, got {os.fspath(path)!r}")
    if not isinstance(skeleton, Skeleton):
        raise HumocapError(f"skeleton: expected a humocap Skeleton, got {type(skeleton).__name__}")
    frames, sampled = _sampled(motion, method)
    if sampled.rotations.shape[1] != len(skeleton):
        raise HumocapError(f"motion: has {sampled.rotations.shape[1]} joints, the skeleton has "
                           f"{len(skeleton)}")
    doc, binary = _document(skeleton, sampled, frames)
    _add_cameras(doc, _cameras_of(motion, cameras))
    if suffix == ".glb":
        atomic_write_bytes(path, _glb(doc, binary))
    else:
        doc["buffers"][0]["uri"] = ("data:application/octet-stream;base64,"
                                    + base64.b64encode(binary).decode("ascii"))
        atomic_write_text(path, json.dumps(doc, indent=1, allow_nan=False) + "\n")


def _cameras_of(motion: object, cameras: object) -> dict[str, Camera]:
    rig = motion.rig.cameras if isinstance(motion, RigKeyframeSet) else None
    if cameras is None:
        return rig or {}
    if cameras is False:
        return {}
    if cameras is True:
        if rig is None:
            raise HumocapError("cameras=True: the keys have no rig (a key file posed on several cameras)")
        return rig
    if not isinstance(cameras, Mapping) or not all(isinstance(c, Camera) for c in cameras.values()):
        raise HumocapError(f"cameras: expected a dict of camera name to humocap.camera.Camera, got "
                           f"{type(cameras).__name__}")
    return {str(n): c for n, c in cameras.items()}


#: glTF camera axes (x right, y up, looking along -z) in OpenCV's (x right, y down, z forward)
_GLTF_FROM_OPENCV = np.diag([1.0, -1.0, -1.0])


def _add_cameras(doc: dict, cameras: Mapping[str, Camera]) -> None:
    """A perspective camera and a root node for each of ``cameras`` (module notes)."""
    if not cameras:
        return
    doc["cameras"] = []
    for name, cam in cameras.items():
        doc["cameras"].append({"name": name, "type": "perspective", "perspective": {
            "yfov": float(2 * np.arctan(cam.height / (2 * cam.focal_y))),
            "aspectRatio": float((cam.width / cam.focal) / (cam.height / cam.focal_y)), "znear": 0.01}})
        cam_to_world = cam.rotation.T @ _GLTF_FROM_OPENCV
        doc["scenes"][0]["nodes"].append(len(doc["nodes"]))
        doc["nodes"].append({"name": name, "camera": len(doc["cameras"]) - 1,
                             "translation": cam.position.tolist(),
                             "rotation": _gltf_from_quat(quat_from_matrix(cam_to_world)).tolist(),
                             "extras": {"humocap_camera": cam.to_dict()}})


# ----------------------------------------------------------------------------- sampling
def _sampled(motion: Motion | KeyframeSet, method: str | None) -> tuple[np.ndarray, Motion]:
    """The frames to write (T,), possibly fractional, and the motion at exactly those frames."""
    if isinstance(motion, KeyframeSet):
        if method is not None and method not in METHODS:
            raise HumocapError(f"method: expected one of {', '.join(METHODS)}, got {method!r}")
        if not len(motion):
            raise HumocapError("motion: the KeyframeSet has no keys")
        if method not in (None, "slerp"):
            return np.arange(motion.n_frames, dtype=float), motion.interpolate(check_method(method))
        frames = _key_frames(motion)
        return frames, motion.interpolate("slerp", frames=frames)
    if not isinstance(motion, Motion):
        raise HumocapError(f"motion: expected a humocap Motion or KeyframeSet, got {type(motion).__name__}")
    if method is not None and method not in METHODS:
        raise HumocapError(f"method: expected one of {', '.join(METHODS)}, got {method!r}")
    if not len(motion):
        raise HumocapError("motion: has no frames")
    frames = motion.frame_indices                       # the video's frames (Motion.frames)
    if np.any(np.diff(frames) <= 0):
        raise HumocapError("motion: its frames (Motion.frames) must increase for glTF's animation times")
    return frames, motion


def _key_frames(keys: KeyframeSet) -> np.ndarray:
    """Key frames, plus frame 0, the last frame and midpoints of near-half-turn steps."""
    frames = np.array(keys.frames, dtype=float)
    quats = np.stack([keys[f].rotations for f in keys.frames])           # (K, J, 4)
    half_turn = np.any(quat_angle(quats[:-1], quats[1:]) > NEAR_HALF_TURN, axis=1)
    mid = (frames[:-1] + frames[1:])[half_turn] / 2
    return np.unique(np.concatenate([[0.0, keys.n_frames - 1.0], frames, mid]))


# ----------------------------------------------------------------------------- document
def _gltf_from_quat(q: np.ndarray) -> np.ndarray:
    """glTF quaternions (x, y, z, w) from humocap's (w, x, y, z): the one reorder."""
    return q[..., [1, 2, 3, 0]]


class _Binary:
    """The one buffer being built, with its bufferViews and accessors (one view each)."""

    def __init__(self) -> None:
        self.parts: list[bytes] = []
        self.size = 0
        self.views: list[dict] = []
        self.accessors: list[dict] = []

    def add(self, data: np.ndarray, *, target: int | None = None, bounds: bool = False) -> int:
        """Append an array (N,) or (N, 3|4); return its accessor's index."""
        raw = np.ascontiguousarray(data).tobytes()
        view = {"buffer": 0, "byteOffset": self.size, "byteLength": len(raw)}
        if target is not None:
            view["target"] = target
        padded = raw + b"\0" * (-len(raw) % 4)            # every view starts 4-byte aligned
        self.parts.append(padded)
        self.size += len(padded)
        self.views.append(view)
        accessor = {"bufferView": len(self.views) - 1, "componentType": _COMPONENT[data.dtype],
                    "count": len(data), "type": _TYPE[1 if data.ndim == 1 else data.shape[1]]}
        if bounds:  # float32 values are exact as JSON (float64) numbers
            accessor["min"] = np.atleast_1d(data.min(axis=0)).tolist()
            accessor["max"] = np.atleast_1d(data.max(axis=0)).tolist()
        self.accessors.append(accessor)
        return len(self.accessors) - 1


def _document(skeleton: Skeleton, motion: Motion, frames: np.ndarray) -> tuple[dict, bytes]:
    """The glTF JSON (without the buffer's URI) and the binary buffer."""
    times = (frames / motion.fps).astype(np.float32)     # distinct below 2**24 frames
    rotations = make_continuous(motion.rotations, axis=0)                # (T, J, 4)
    local = (np.broadcast_to(skeleton.offsets, rotations.shape[:2] + (3,)).copy()
             if motion.offsets is None else motion.offsets.copy())
    local[:, 0] = motion.root_positions                                  # (T, J, 3)
    moving = np.any(local != local[:1], axis=(0, 2))
    moving[0] = True

    binary = _Binary()
    nodes = []
    for j, name in enumerate(skeleton.joint_names):
        nodes.append({"name": name, "translation": local[0, j].tolist(),
                      "rotation": _gltf_from_quat(rotations[0, j]).tolist()})
        if j:
            nodes[skeleton.parents[j]].setdefault("children", []).append(j)
    meshes: list[dict[str, object]] = []
    sides = _sides(skeleton)
    used = sorted(set(sides.tolist()))                       # materials only where used
    for j, side in zip(np.flatnonzero(skeleton.segment_radii > 0).tolist(), sides):
        positions, normals, triangles = _capsule(skeleton.segment_starts[j], skeleton.segment_ends[j],
                                                 skeleton.segment_radii[j])
        index_type = np.uint16 if len(positions) <= 0xFFFF else np.uint32
        primitive = {
            "attributes": {
                "POSITION": binary.add(positions.astype(np.float32), target=_ARRAY_BUFFER, bounds=True),
                "NORMAL": binary.add(normals.astype(np.float32), target=_ARRAY_BUFFER)},
            "indices": binary.add(triangles.ravel().astype(index_type), target=_ELEMENT_ARRAY_BUFFER),
            "material": used.index(side)}
        nodes[j]["mesh"] = len(meshes)
        meshes.append({"name": skeleton.segment_names[j] or skeleton.joint_names[j],
                       "primitives": [primitive]})

    time_input = binary.add(times, bounds=True)
    samplers: list[dict[str, object]] = []
    channels = []
    outputs = [("rotation", j, _gltf_from_quat(rotations[:, j])) for j in range(len(skeleton))]
    outputs += [("translation", j, local[:, j]) for j in np.flatnonzero(moving).tolist()]
    for path, j, values in outputs:
        channels.append({"sampler": len(samplers), "target": {"node": int(j), "path": path}})
        samplers.append({"input": time_input, "interpolation": "LINEAR",
                         "output": binary.add(values.astype(np.float32))})

    data = b"".join(binary.parts)
    doc = {
        "asset": {"version": "2.0", "generator": f"humocap {__version__}"},
        "scene": 0,
        "scenes": [{"name": "humocap", "nodes": [0]}],
        "nodes": nodes,
        "meshes": meshes,
        "materials": [{"name": name, "pbrMetallicRoughness": {
            "baseColorFactor": list(rgba), "metallicFactor": 0.0, "roughnessFactor": 0.7}}
            for name, rgba in (_MATERIALS[k] for k in used)],
        "animations": [{"name": "humocap", "channels": channels, "samplers": samplers,
                        "extras": {"fps": motion.fps}}],
        "accessors": binary.accessors,
        "bufferViews": binary.views,
        "buffers": [{"byteLength": len(data)}],
    }
    if not meshes:
        del doc["meshes"], doc["materials"]
    return doc, data


def _sides(skeleton: Skeleton) -> np.ndarray:
    """Material index of each drawn segment: 1 left (+X of the root), 2 right, 0 midline."""
    drawn = skeleton.segment_radii > 0
    rest = np.tile([1.0, 0.0, 0.0, 0.0], (len(skeleton), 1))
    pos, tf = forward_kinematics(skeleton, skeleton.offsets[0], rest)
    middle = (skeleton.segment_starts[drawn] + skeleton.segment_ends[drawn]) / 2
    x = pos[drawn, 0] + np.einsum("jb,jb->j", tf[drawn, 0, :3], middle) - pos[0, 0]
    tol = 1e-3 * max(skeleton.height, 1e-9)
    return np.select([x > tol, x < -tol], [1, 2], 0)


def _capsule(start: np.ndarray, end: np.ndarray, radius: float
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A low-poly capsule whose rounded ends reach ``start`` and ``end``.

    Returns
    -------
    positions, normals : ndarray, shape (V, 3)
        Normals unit and outward.
    triangles : ndarray of int, shape (T, 3)
        Counter-clockwise seen from outside.
    """
    axis = end - start
    length = float(np.linalg.norm(axis))
    up = axis / length if length > 0 else np.array([0.0, 1.0, 0.0])
    side = np.eye(3)[np.argmin(np.abs(up))]                 # the world axis least along `up`
    e1 = np.cross(up, side)
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(up, e1)                                    # (e1, e2, up) right-handed
    shrink = min(radius, length / 2)                         # the caps lie inside start..end
    low, high = start + up * shrink, end - up * shrink
    lat = np.pi / 2 * np.arange(_RINGS) / _RINGS             # 0 (equator) up to below the pole
    lats = np.concatenate([-lat[::-1], lat])                 # rings from bottom to top
    centres = np.repeat([low, high], _RINGS, axis=0)
    if np.allclose(low, high):                               # a sphere: one equator ring
        lats, centres = np.delete(lats, _RINGS), np.delete(centres, _RINGS, axis=0)
    lon = 2 * np.pi * np.arange(_SIDES) / _SIDES
    around = np.cos(lon)[:, None] * e1 + np.sin(lon)[:, None] * e2          # (S, 3)
    ring_dirs = (np.cos(lats)[:, None, None] * around
                 + np.sin(lats)[:, None, None] * up).reshape(-1, 3)          # (R * S, 3)
    normals = np.concatenate([[-up], ring_dirs, [up]])
    positions = np.concatenate([[low - up * radius], np.repeat(centres, _SIDES, axis=0)
                                + radius * ring_dirs, [high + up * radius]])
    n_rings = len(lats)
    k = np.arange(_SIDES)

    def ring(r, kk):                                         # vertex index of ring r, side kk
        return 1 + r * _SIDES + kk % _SIDES

    r = np.arange(n_rings - 1)[:, None]
    a, b, c, d = ring(r, k), ring(r, k + 1), ring(r + 1, k + 1), ring(r + 1, k)
    bands = np.stack([np.stack([a, b, c], -1), np.stack([a, c, d], -1)], axis=2).reshape(-1, 3)
    top = len(positions) - 1
    bottom_fan = np.stack([np.zeros(_SIDES, int), ring(0, k + 1), ring(0, k)], -1)
    top_fan = np.stack([ring(n_rings - 1, k), ring(n_rings - 1, k + 1), np.full(_SIDES, top)], -1)
    return positions, normals, np.concatenate([bottom_fan, bands, top_fan])


# ----------------------------------------------------------------------------- files
def _glb(doc: dict, binary: bytes) -> bytes:
    """A binary glTF: 12-byte header, JSON chunk (space-padded), BIN chunk (zero-padded)."""
    text = json.dumps(doc, separators=(",", ":"), allow_nan=False).encode("utf-8")
    text += b" " * (-len(text) % 4)
    binary += b"\0" * (-len(binary) % 4)
    total = 12 + 8 + len(text) + 8 + len(binary)
    return b"".join([struct.pack("<4sII", _GLB_MAGIC, 2, total),
                     struct.pack("<II", len(text), _GLB_JSON), text,
                     struct.pack("<II", len(binary), _GLB_BIN), binary])


