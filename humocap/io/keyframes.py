"""Key-frame files: ``*.humocap.json``.

A UTF-8 JSON document, human-readable and diff-able (one line per key)::

    {
      "format": "humocap-keyframes",
      "version": 1,
      "fps": 50.0,
      "n_frames": 205,
      "video": {"path": "clip.mp4", "fingerprint": "…"} | null,
      "camera": {…} | null,
      "notes": "",
      "editor": {"frame": 40, "joint": "l_elbow", …,          # view state to reopen where left
                 "suggested": {"fingerprint": "…", "candidates": [[frame, kind, reason, score], …]}}
                | null,                                  # ("suggested": the video's key candidates)
      "conventions": {…},                       # informative, not read
      "skeleton": {"symmetric": true, "joints": [
          {"name": "HumanoidRoot", "parent": null, "offset": [x, y, z],
           "euler_order": "XYZ", "limits_deg": [[lo, hi] × 3],   # null = unlimited
           "segment": {"name": "", "start": [..], "end": [..], "radius": r}}, …]},
      "keys": [
          {"frame": 0, "root_position": [x, y, z],
           "rotations": {"HumanoidRoot": [w, x, y, z], …},       # every joint
           "euler": {"HumanoidRoot": [a, b, c], …} | absent}, …]
    }

Positions in metres, quaternions (w, x, y, z), Euler angles in radians in each joint's
intrinsic order (the angles the user entered; absent for keys made from quaternions,
e.g. imported motion capture); joint limits in degrees.  Floats are written with Python's shortest round-trip repr, so a
save/load cycle is exact.

Writes are atomic (:mod:`humocap.io.files`): a crash or a kill at any moment leaves
either the old file or the new one, never a torn one.
Loading validates every field and raises :class:`humocap.errors.FileFormatError`
naming the file and the field.  Nothing in a file is executed (plain ``json``).
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import FileFormatError, HumocapError
from ..motion import KeyframeSet, Pose
from ..rotations import EULER_ORDERS
from ..skeleton import Skeleton
from .files import atomic_write_text

__all__ = ["FORMAT", "VERSION", "save", "load", "to_dict", "from_dict", "atomic_write_text"]

FORMAT = "humocap-keyframes"
VERSION = 1

_CONVENTIONS = {
    "quaternion": "Hamilton (w, x, y, z), unit, local to the parent joint",
    "position": "metres, world frame, +Y up, humanoid faces +Z, left is +X",
    "euler": "radians, intrinsic, each joint's euler_order; the angles as entered",
    "limits_deg": "degrees, per Euler angle",
    "frame": "0-based video frame index; time = frame / fps",
}


# ----------------------------------------------------------------------------- writing
def to_dict(keys: KeyframeSet) -> dict[str, Any]:
    """The JSON-ready document for a KeyframeSet."""
    sk = keys.skeleton
    doc_keys = []
    for frame, pose in keys.items():
        entry: dict[str, Any] = {
            "frame": frame,
            "root_position": pose.root_position.tolist(),
            "rotations": {n: pose.rotations[i].tolist() for i, n in enumerate(sk.joint_names)},
        }
        if pose.euler is not None:
            entry["euler"] = {n: pose.euler[i].tolist() for i, n in enumerate(sk.joint_names)}
        doc_keys.append(entry)
    return {
        "format": FORMAT, "version": VERSION,
        "fps": keys.fps, "n_frames": keys.n_frames,
        "video": keys.video, "camera": keys.camera, "notes": keys.notes, "editor": keys.editor,
        "conventions": _CONVENTIONS,
        "skeleton": sk.to_dict(),
        "keys": doc_keys,
    }


def save(keys: KeyframeSet, path: str | os.PathLike) -> None:
    """Write ``keys`` to ``path`` atomically."""
    if not isinstance(keys, KeyframeSet):
        raise HumocapError(f"keys: expected a KeyframeSet, got {type(keys).__name__}")
    atomic_write_text(path, _format(to_dict(keys)) + "\n")


def _format(value: Any, depth: int = 0, key: str = "") -> str:
    """JSON with one line per top-level field, per key and per skeleton joint.

    Diff-friendly (editing a key changes one line) and fast: the leaves go through
    json's C encoder, which ``indent=`` would switch off (10× slower for autosave).
    """
    if not (isinstance(value, (dict, list)) and value and (depth < 2 or key == "joints")):
        return json.dumps(value, allow_nan=False, ensure_ascii=False)
    pad = " " * (depth + 1)
    if isinstance(value, dict):
        items = [f"{pad}{json.dumps(k, ensure_ascii=False)}: {_format(v, depth + 1, k)}" for k, v in value.items()]
        return "{\n" + ",\n".join(items) + "\n" + " " * depth + "}"
    return "[\n" + ",\n".join(pad + _format(v, depth + 1) for v in value) + "\n" + " " * depth + "]"


# ----------------------------------------------------------------------------- reading
class _Reader:
    """Typed access to a parsed document that reports the failing field."""

    def __init__(self, path: str | os.PathLike):
        self.path = os.fspath(path)

    def fail(self, field: str, message: str) -> FileFormatError:
        return FileFormatError(self.path, message, field=field)

    def get(self, obj: dict, key: str, where: str, *, optional: bool = False) -> Any:
        if not isinstance(obj, dict):
            raise self.fail(where, f"expected an object, got {_kind(obj)}")
        if key not in obj:
            if optional:
                return None
            raise self.fail(f"{where}.{key}" if where else key, "missing field")
        return obj[key]

    def number(self, v: Any, field: str) -> float:
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise self.fail(field, f"expected a number, got {_kind(v)}")
        if not math.isfinite(v):
            raise self.fail(field, f"expected a finite number, got {v}")
        return float(v)

    def vector(self, v: Any, n: int, field: str, what: str = "numbers") -> np.ndarray:
        if not isinstance(v, list) or len(v) != n:
            got = f"{len(v)} values" if isinstance(v, list) else _kind(v)
            raise self.fail(field, f"expected a list of {n} {what}, got {got}")
        return np.array([self.number(x, f"{field}[{i}]") for i, x in enumerate(v)])

    def string(self, v: Any, field: str) -> str:
        if not isinstance(v, str):
            raise self.fail(field, f"expected a string, got {_kind(v)}")
        return v

    def listof(self, v: Any, field: str) -> list:
        if not isinstance(v, list):
            raise self.fail(field, f"expected a list, got {_kind(v)}")
        return v


def _kind(v: Any) -> str:
    if v is None:
        return "null"
    return {bool: "true/false", str: "a string", list: "a list", dict: "an object",
            int: "a number", float: "a number"}.get(type(v), type(v).__name__)


def _skeleton(r: _Reader, d: Any) -> Skeleton:
    joints = r.listof(r.get(d, "joints", "skeleton"), "skeleton.joints")
    if not joints:
        raise r.fail("skeleton.joints", "expected at least one joint")
    names, parents, offsets, orders, limits = [], [], [], [], []
    seg_names, starts, ends, radii = [], [], [], []
    for i, j in enumerate(joints):
        w = f"skeleton.joints[{i}]"
        name = r.string(r.get(j, "name", w), f"{w}.name")
        if name in names:
            raise r.fail(f"{w}.name", f"joint name {name!r} appears twice")
        parent = r.get(j, "parent", w)
        if i == 0:
            if parent is not None:
                raise r.fail(f"{w}.parent", "the first joint is the root: expected null")
            parents.append(-1)
        else:
            parent = r.string(parent, f"{w}.parent")
            if parent not in names:
                raise r.fail(f"{w}.parent", f"{parent!r} is not a joint listed before {name!r}")
            parents.append(names.index(parent))
        names.append(name)
        offsets.append(r.vector(r.get(j, "offset", w), 3, f"{w}.offset"))
        order = r.string(r.get(j, "euler_order", w), f"{w}.euler_order")
        if order not in EULER_ORDERS:
            raise r.fail(f"{w}.euler_order", f"expected one of the intrinsic orders "
                         f"{', '.join(EULER_ORDERS)}, got {order!r}")
        orders.append(order)
        lim = r.listof(r.get(j, "limits_deg", w), f"{w}.limits_deg")
        if len(lim) != 3:
            raise r.fail(f"{w}.limits_deg", f"expected 3 [low, high] pairs, got {len(lim)}")
        pairs = []
        for a, pair in enumerate(lim):
            f = f"{w}.limits_deg[{a}]"
            if not isinstance(pair, list) or len(pair) != 2:
                raise r.fail(f, "expected [low, high] (null for unlimited)")
            lo = -np.inf if pair[0] is None else np.radians(r.number(pair[0], f + "[0]"))
            hi = np.inf if pair[1] is None else np.radians(r.number(pair[1], f + "[1]"))
            if lo > hi:
                raise r.fail(f, f"low {pair[0]} is above high {pair[1]}")
            pairs.append((lo, hi))
        limits.append(pairs)
        seg = r.get(j, "segment", w)
        seg_names.append(r.string(r.get(seg, "name", f"{w}.segment"), f"{w}.segment.name"))
        starts.append(r.vector(r.get(seg, "start", f"{w}.segment"), 3, f"{w}.segment.start"))
        ends.append(r.vector(r.get(seg, "end", f"{w}.segment"), 3, f"{w}.segment.end"))
        rad = r.number(r.get(seg, "radius", f"{w}.segment"), f"{w}.segment.radius")
        if rad < 0:
            raise r.fail(f"{w}.segment.radius", f"expected a radius >= 0, got {rad}")
        radii.append(rad)
    sym = r.get(d, "symmetric", "skeleton")
    if not isinstance(sym, bool):
        raise r.fail("skeleton.symmetric", f"expected true or false, got {_kind(sym)}")
    try:
        return Skeleton(tuple(names), np.array(parents), np.array(offsets), tuple(orders),
                        np.array(limits), tuple(seg_names), np.array(starts), np.array(ends),
                        np.array(radii), sym)
    except HumocapError as exc:
        raise r.fail("skeleton", str(exc)) from None


def from_dict(doc: Any, path: str | os.PathLike = "<key-frame document>") -> KeyframeSet:
    """Validate a parsed document and build the KeyframeSet."""
    r = _Reader(path)
    if not isinstance(doc, dict):
        raise r.fail("", f"expected a JSON object at the top, got {_kind(doc)}")
    fmt = doc.get("format")
    if fmt != FORMAT:
        raise r.fail("format", f"expected {FORMAT!r}: this is not a humocap key-frame file "
                     f"(format is {fmt!r})")
    version = r.get(doc, "version", "")
    if isinstance(version, bool) or not isinstance(version, int):
        raise r.fail("version", f"expected a whole number, got {_kind(version)}")
    if version > VERSION:
        raise r.fail("version", f"the file is format version {version}, written by a newer humocap; "
                     f"this humocap reads versions up to {VERSION}. Upgrade humocap to open it")
    if version < 1:
        raise r.fail("version", f"expected a version from 1 to {VERSION}, got {version}")
    fps = r.number(r.get(doc, "fps", ""), "fps")
    if fps <= 0:
        raise r.fail("fps", f"expected a positive frame rate, got {fps}")
    n_frames = r.get(doc, "n_frames", "")
    if isinstance(n_frames, bool) or not isinstance(n_frames, int) or n_frames < 1:
        raise r.fail("n_frames", f"expected a positive whole number, got {n_frames!r}")
    video = r.get(doc, "video", "", optional=True)
    camera = r.get(doc, "camera", "", optional=True)
    editor = r.get(doc, "editor", "", optional=True)
    for name, v in (("video", video), ("camera", camera), ("editor", editor)):
        if v is not None and not isinstance(v, dict):
            raise r.fail(name, f"expected an object or null, got {_kind(v)}")
    notes = r.get(doc, "notes", "", optional=True) or ""
    notes = r.string(notes, "notes")
    skeleton = _skeleton(r, r.get(doc, "skeleton", ""))
    out = KeyframeSet(skeleton, fps, n_frames, video=video, camera=camera, notes=notes, editor=editor)
    names = skeleton.joint_names
    for k, entry in enumerate(r.listof(r.get(doc, "keys", ""), "keys")):
        w = f"keys[{k}]"
        frame = r.get(entry, "frame", w)
        if isinstance(frame, bool) or not isinstance(frame, int):
            raise r.fail(f"{w}.frame", f"expected a whole frame index, got {_kind(frame)}")
        if not 0 <= frame < n_frames:
            raise r.fail(f"{w}.frame", f"frame {frame} is outside the video (0 to {n_frames - 1})")
        if frame in out:
            raise r.fail(f"{w}.frame", f"a second key at frame {frame}")
        root = r.vector(r.get(entry, "root_position", w), 3, f"{w}.root_position")
        quats = _per_joint(r, r.get(entry, "rotations", w), names, 4, f"{w}.rotations",
                           "numbers (w, x, y, z)")
        norms = np.linalg.norm(quats, axis=1)
        bad = np.flatnonzero(np.abs(norms - 1) > 1e-6)
        if bad.size:
            j = int(bad[0])
            raise r.fail(f"{w}.rotations.{names[j]}", f"expected a unit quaternion, norm is {norms[j]:.6g}")
        euler = None
        e = r.get(entry, "euler", w, optional=True)
        if e is not None:
            euler = _per_joint(r, e, names, 3, f"{w}.euler", "angles in radians")
        try:
            pose = Pose(root, quats, euler)
        except HumocapError as exc:
            raise r.fail(w, str(exc)) from None
        out.set(frame, pose)
    return out


def _per_joint(r: _Reader, obj: Any, names: tuple[str, ...], n: int, field: str, what: str) -> np.ndarray:
    if not isinstance(obj, dict):
        raise r.fail(field, f"expected an object of joint name → list, got {_kind(obj)}")
    unknown = [k for k in obj if k not in names]
    if unknown:
        raise r.fail(f"{field}.{unknown[0]}", f"unknown joint {unknown[0]!r}; the skeleton's joints "
                     f"are {', '.join(names)}")
    missing = [n_ for n_ in names if n_ not in obj]
    if missing:
        raise r.fail(f"{field}.{missing[0]}", "missing joint (every joint needs a value)")
    return np.stack([r.vector(obj[name], n, f"{field}.{name}", what) for name in names])


def load(path: str | os.PathLike) -> KeyframeSet:
    """Read and validate a key-frame file."""
    path = Path(path)
    try:
        raw = path.read_bytes()
    except FileNotFoundError:
        raise FileNotFoundError(f"{path}: no such key-frame file") from None
    except IsADirectoryError:
        raise FileFormatError(path, "is a directory, expected a key-frame file") from None
    if not raw.strip():
        raise FileFormatError(path, "the file is empty")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise FileFormatError(path, f"not UTF-8 text (byte {exc.start})") from None
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as exc:
        hint = " (the file looks cut short)" if exc.pos >= len(text.rstrip()) else ""
        raise FileFormatError(path, f"not valid JSON: {exc.msg}{hint}", line=exc.lineno) from None
    except RecursionError:
        raise FileFormatError(path, "not valid JSON: nested too deeply") from None
    return from_dict(doc, path)
