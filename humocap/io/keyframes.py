"""Key-frame files: ``*.humocap.json``.

A UTF-8 JSON document, human-readable and diff-able (one line per key)::

    {
      "format": "humocap-keyframes",
      "version": 3,                                         # 2 unless the file needs 3 (below)
      "fps": 50.0,
      "n_frames": 205,
      "video": {"path": "clip.mp4", "fingerprint": "…"} | null,
      "camera": {…} | null,
      "rig": {"calibration": "Calib.qca.txt" | null,         # version 3, optional
              "cameras": [{"name": "cam01", "camera": {…}, "video": {"path": …, "fingerprint": …} | null,
                           "offset": 0}, …]},
      "notes": "",
      "editor": {"frame": 40, "joint": "l_elbow", …,          # view state to reopen where left
                 "suggested": {"fingerprint": "…", "candidates": [[frame, kind, reason, score], …]}}
                | null,                                  # ("suggested": the video's key candidates)
      "conventions": {…},                       # informative, not read
      "skeleton": {"symmetric": true, "joints": [
          {"name": "HumanoidRoot", "parent": null, "offset": [x, y, z],
           "euler_order": "XYZ", "limits_deg": [[lo, hi] × 3],   # null = unlimited
           "segment": {"name": "", "start": [..], "end": [..], "radius": r}}, …],
          "sites": [{"name": "head_top", "joint": "skullbase", "offset": [x, y, z]}, …]},  # optional
      "keys": [
          {"frame": 0, "root_position": [x, y, z],
           "rotations": {"HumanoidRoot": [w, x, y, z], …},       # every joint
           "euler": {"HumanoidRoot": [a, b, c], …} | absent,
           "targets": {"l_wrist": {"uv": [u, v], "pinned": true}, …} | absent,   # version 2
           "branches": {"l_elbow": "near", …} | absent,                         # version 2
           "views": {"cam02": {"l_wrist": {"uv": [u, v], "pinned": true}, …}, …} | absent}, …]  # version 3
    }

Positions in metres, quaternions (w, x, y, z), Euler angles in radians in each joint's
intrinsic order (the angles the user entered; absent for keys made from quaternions,
e.g. imported motion capture); joint limits in degrees.  Floats are written with Python's shortest round-trip repr, so a
save/load cycle is exact.

Versions: **2** adds, per key, the 2D ``targets`` (point → pixels ``uv`` of the file's
camera at the video's full size, and ``pinned``: whether the fit uses it; a point is a
joint or a site of the skeleton) and the user's pinned depth ``branches`` (limb →
``"near"``/``"far"``; see :mod:`humocap.targets`).  Version **1** files (no targets) open
unchanged.

Version **3** adds the ``rig`` (:mod:`humocap.io.rigkeys`): the cameras the keys were posed
on, in order, each with its name, calibrated camera (``width``, ``height``, ``focal``, ``cx``,
``cy``, ``rotation`` (world→camera, row-major), ``translation`` (metres), and when not the
default ``focal_y`` and ``distortion``: OpenCV's k1 k2 p1 p2 [k3 [k4 k5 k6]]; the fields of
:meth:`humocap.camera.Camera.to_dict`), its video reference and its frame ``offset`` (the
view's clip frame that is the key file's frame 0, as :class:`humocap.rig.Rig`'s); and per key
``views``: the targets in every camera but the first, in that camera's pixels at its
video's full size.  The **first** camera is the reference: the file's ``camera`` and
``video`` are its own (checked), and each key's ``targets`` are in it, so a reader that
knows one view reads a rig file as its first view.  ``calibration`` only says where the
cameras came from; the file keeps the cameras themselves.  Version 3 also holds a
``camera`` with ``focal_y`` or ``distortion`` (a lens model that version-2 readers do not
know).

Which version humocap writes: the oldest that holds the file (:func:`version_needed`):
**2** for one camera without ``focal_y``/``distortion`` (older humocap opens it, and a
version-1 or 2 file saved again without new content stays readable by them), **3** with a
rig or with a distorted camera, so that an older humocap refuses it ("format version 3,
written by a newer humocap; this humocap reads versions up to 2. Upgrade humocap") instead
of taking the camera for a pinhole one.  (Version-2 files with such a camera, written
before version 3 existed, open unchanged.)  A file of a newer version than :data:`VERSION` is
refused with a message saying so.  A key file with a rig loads as a
:class:`~humocap.io.rigkeys.RigKeyframeSet` (a :class:`~humocap.motion.KeyframeSet`, so every
exporter and single-view tool takes it), any other as a ``KeyframeSet``.

Writes are atomic (:mod:`humocap.io.files`): a crash or a kill at any moment leaves
either the old file or the new one, never a torn one.
Loading validates every field and raises :class:`humocap.errors.FileFormatError`
naming the file and the field.  Nothing in a file is executed (plain JSON: humocap's own layout is read by orjson a
megabyte of keys at a time, anything else by the standard ``json`` scanner, whose errors name the line).
Saving runs the same checks first (:func:`dumps`), so humocap never writes a file that it
would refuse to load.  (The checks live in :mod:`humocap.io._keycheck`, the reading of the
text in :mod:`humocap.io._keyread`; this module is the format and its public functions.)

Limits: integers of more than 18 digits are refused (they cannot be frame counts or
positions); a rig camera's image sides are at most 65,536 pixels and its offset at most
10⁹ frames; ``n_frames`` is refused when the motion interpolated over it would not fit
:data:`MAX_MOTION_BYTES` (``n_frames × joints × 4 × 8`` bytes of quaternions; the budget
every reader shares; see :func:`max_frames`).
"""


from __future__ import annotations

import contextlib
import gc
import json
import os
from collections.abc import Iterator
from pathlib import Path
from typing import Any, cast

import numpy as np

from ..errors import FileFormatError, HumocapError
from ..motion import MAX_MOTION_BYTES, KeyframeSet, Pose
from ._keycheck import (  # noqa: F401 (re-exported)
    FORMAT,
    RIG_VERSION,
    TARGETS_VERSION,
    VERSION,
    Document,
    Reader,
    max_frames,
    validate,
    version_needed,
)
from ._keyread import decode, orjson, read_document  # orjson: the fast parser, None if missing
from .files import FileStamp, atomic_write_text, read_stamped
from .rigkeys import KeyRig, RigKeyframeSet, RigView

__all__ = ["FORMAT", "VERSION", "TARGETS_VERSION", "RIG_VERSION", "MAX_MOTION_BYTES", "max_frames", "save", "load",
           "load_stamped", "dumps", "loads", "to_dict", "from_dict", "atomic_write_text",
           "KeyRig", "RigView", "RigKeyframeSet"]

_CONVENTIONS = {
    "quaternion": "Hamilton (w, x, y, z), unit, local to the parent joint",
    "position": "metres, world frame, +Y up, humanoid faces +Z, left is +X",
    "euler": "radians, intrinsic, each joint's euler_order; the angles as entered",
    "limits_deg": "degrees, per Euler angle",
    "frame": "0-based video frame index; time = frame / fps",
}


# ----------------------------------------------------------------------------- writing
def to_dict(keys: KeyframeSet) -> dict[str, Any]:
    """The JSON-ready document for a KeyframeSet (not checked: see :func:`dumps`)."""
    sk = keys.skeleton
    views = keys.marks_of_views() if isinstance(keys, RigKeyframeSet) else {}
    doc_keys = []
    for frame, pose in keys.items():
        entry: dict[str, Any] = {
            "frame": frame,
            "root_position": pose.root_position.tolist(),
            "rotations": {n: pose.rotations[i].tolist() for i, n in enumerate(sk.joint_names)},
        }
        if pose.euler is not None:
            entry["euler"] = {n: pose.euler[i].tolist() for i, n in enumerate(sk.joint_names)}
        targets, branches = keys.targets(frame), keys.branches(frame)
        if targets:
            entry["targets"] = {p: {"uv": [t.u, t.v], "pinned": t.pinned} for p, t in targets.items()}
        if branches:
            entry["branches"] = branches
        if views.get(frame):
            entry["views"] = {c: {p: {"uv": [t.u, t.v], "pinned": t.pinned} for p, t in targets.items()}
                              for c, targets in views[frame].items()}
        doc_keys.append(entry)
    doc: dict[str, Any] = {
        "format": FORMAT, "version": TARGETS_VERSION,
        "fps": keys.fps, "n_frames": keys.n_frames,
        "video": keys.video, "camera": keys.camera}
    if isinstance(keys, RigKeyframeSet):
        doc["rig"] = keys.rig.to_dict()
    doc.update({"notes": keys.notes, "editor": keys.editor,
                "conventions": _CONVENTIONS,
                "skeleton": sk.to_dict(),
                "keys": doc_keys})
    doc["version"] = version_needed(doc)
    return doc


def dumps(keys: KeyframeSet, path: str | os.PathLike = "<key-frame document>", *,
          check: bool = True) -> str:
    """The text of the key-frame file for ``keys``, checked as :func:`load` checks a file.

    ``check=False`` skips the checks (a rescue copy of keys that cannot be saved as they
    are, to be repaired by hand).

    Raises
    ------
    FileFormatError
        If :func:`load` would refuse the result (e.g. a key at frame 150 with
        ``n_frames`` 100), naming ``path`` and the field; nothing is written then.
    """
    if not isinstance(keys, KeyframeSet):
        raise HumocapError(f"keys: expected a KeyframeSet, got {type(keys).__name__}")
    doc = to_dict(keys)
    if check:
        validate(doc, Reader(path, writing=True))
        return _format(doc) + "\n"
    return json.dumps(doc, ensure_ascii=False, default=repr) + "\n"


def save(keys: KeyframeSet, path: str | os.PathLike) -> FileStamp:
    """Write ``keys`` to ``path`` atomically, after the checks :func:`load` makes.

    Returns the new file's :class:`~humocap.io.files.FileStamp`.
    """
    return atomic_write_text(path, dumps(keys, path))


def _format(value: Any, depth: int = 0, key: str = "") -> str:
    """JSON with one line per top-level field, per key and per skeleton joint.

    Diff-friendly (editing a key changes one line) and fast: the leaves go through
    json's C encoder, which ``indent=`` would switch off (10× slower for autosave).
    """
    if not (isinstance(value, (dict, list)) and value and (depth < 2 or key == "joints"
                                                           or (key == "cameras" and depth == 2))):
        return json.dumps(value, allow_nan=False, ensure_ascii=False)
    pad = " " * (depth + 1)
    if isinstance(value, dict):
        items = [f"{pad}{json.dumps(k, ensure_ascii=False)}: {_format(v, depth + 1, k)}" for k, v in value.items()]
        return "{\n" + ",\n".join(items) + "\n" + " " * depth + "}"
    return "[\n" + ",\n".join(pad + _format(v, depth + 1) for v in value) + "\n" + " " * depth + "]"


def _build(d: Document, r: Reader) -> KeyframeSet:
    """The KeyframeSet of a checked document: the poses made in bulk (:meth:`Pose.batch`)."""
    ks = d.keys
    try:
        if d.rig is None:
            out = KeyframeSet(d.skeleton, d.fps, d.n_frames, video=d.video, camera=d.camera, notes=d.notes,
                              editor=d.editor)
        else:
            out = RigKeyframeSet(d.skeleton, d.fps, d.n_frames, video=d.video, camera=d.camera, notes=d.notes,
                                 editor=d.editor, rig=d.rig)
        plain = np.ones(len(ks.frames), dtype=bool)
        plain[ks.entered] = False
        poses: list[Pose | None] = [None] * len(ks.frames)
        for rows, euler in ((ks.entered, ks.euler), (np.flatnonzero(plain), None)):
            made = Pose.batch(d.skeleton, ks.roots[rows], ks.quats[rows], euler, name="keys",
                              euler_checked=True)           # validate checked the angles
            for k, pose in zip(rows.tolist(), made):
                poses[k] = pose
        # every key is in exactly one of the two row sets above, so no None is left
        out.update(zip(ks.frames.tolist(), cast("list[Pose]", poses)))
        for k, targets, branches, views in ks.marks:          # checked by _check_marks
            out.set_targets(int(ks.frames[k]), targets)
            out.set_branches(int(ks.frames[k]), branches)
            for camera, view in views.items():                # only with a rig (checked)
                cast(RigKeyframeSet, out).set_view_targets(int(ks.frames[k]), camera, view)
    except HumocapError as exc:  # the checks above cover these; kept so nothing leaves unnamed
        raise r.fail("keys", str(exc)) from None
    return out


def from_dict(doc: Any, path: str | os.PathLike = "<key-frame document>") -> KeyframeSet:
    """Validate a parsed document and build the KeyframeSet."""
    r = Reader(path)
    return _build(validate(doc, r), r)


@contextlib.contextmanager
def _no_cycle_collection() -> Iterator[None]:
    """Pause the cyclic garbage collector: parsing makes millions of objects and no cycles,
    and the collector's passes over them grow with the file (a fifth of a 10,000-key load)."""
    was = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if was:
            gc.enable()


def loads(text: str | bytes, path: str | os.PathLike = "<key-frame document>") -> KeyframeSet:
    """Parse and validate the text of a key-frame file (``path`` names it in errors)."""
    r = Reader(path)
    with _no_cycle_collection():
        doc, keys = read_document(text, r, fast=orjson is not None)
        return _build(validate(doc, r, keys), r)


def load_stamped(path: str | os.PathLike) -> tuple[KeyframeSet, FileStamp]:
    """Read and validate a key-frame file; also return the :class:`~humocap.io.files.FileStamp`
    of the bytes read (to detect another writer later, see :class:`humocap.session.PoseSession`).

    Stale temporary files of the file (left by a killed writer) are removed first.
    """
    path = Path(path)
    try:
        raw, stamp = read_stamped(path)
    except FileNotFoundError:
        raise FileNotFoundError(f"{path}: no such key-frame file") from None
    except IsADirectoryError:
        raise FileFormatError(path, "is a directory, expected a key-frame file") from None
    except PermissionError as exc:
        raise FileFormatError(path, f"cannot be read: {exc.strerror or exc}") from None
    text = decode(raw, path)
    del raw                                   # a big file's bytes need not live beside its text
    return loads(text, path), stamp


def load(path: str | os.PathLike) -> KeyframeSet:
    """Read and validate a key-frame file (see :func:`load_stamped`)."""
    return load_stamped(path)[0]
