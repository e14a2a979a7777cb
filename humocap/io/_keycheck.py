"""Every check of a parsed key-frame document (:mod:`humocap.io.keyframes` documents the
format): typed access that names the failing field (:class:`Reader`), the skeleton, the
keys as checked arrays (:class:`Keys`), their targets and branches, and the document
(:func:`validate`).  Loading and saving run the same checks; each failure is a
:class:`humocap.errors.FileFormatError` naming the file, the field and what was expected.
"""

from __future__ import annotations

import itertools
import math
import operator
import os
from typing import Any, NamedTuple, NoReturn

import numpy as np

from ..camera import Camera
from ..errors import FileFormatError, HumocapError
from ..motion import MAX_MOTION_BYTES, MAX_VALUE, frame_limit
from ..rotations import EULER_ORDERS, quat_angle, quat_from_euler_per_joint
from ..skeleton import Skeleton
from ..targets import BRANCHES, Target, limb_names
from ._rigcheck import DISTORTED_FIELDS, read_rig
from .rigkeys import KeyRig

__all__ = ["FORMAT", "VERSION", "TARGETS_VERSION", "RIG_VERSION", "MAX_INT_DIGITS", "max_frames", "Digits",
           "parse_int", "Reader", "kind", "read_skeleton", "Keys", "Document", "validate", "key_arrays", "joined",
           "version_needed"]

FORMAT = "humocap-keyframes"
#: The newest version this humocap reads (and the one it writes when a file needs it).
VERSION = 3
#: The first version with per-key ``targets`` and ``branches``.
TARGETS_VERSION = 2
#: The first version with a ``rig`` (several cameras, per-view ``views`` targets) and with
#: cameras that have ``focal_y`` or ``distortion`` (which version-2 readers do not know).
RIG_VERSION = 3


def version_needed(doc: dict) -> int:
    """The oldest version that holds the document humocap is about to write: 3 with a rig
    or a camera with ``focal_y`` / ``distortion`` (a version-2 reader would take that
    camera for a pinhole one, or fail on it later), else 2 (older humocap opens it)."""
    camera = doc.get("camera")
    if doc.get("rig") is not None or (isinstance(camera, dict) and any(k in camera for k in DISTORTED_FIELDS)):
        return RIG_VERSION
    return TARGETS_VERSION

MAX_INT_DIGITS = 18          # |n| < 10**18: exact in int64, far below float overflow
_EULER_TOL = 1e-6             # rad: entered Euler angles and their quaternion must agree


def max_frames(n_joints: int) -> int:
    """The most frames a key file for ``n_joints`` joints may have: the motion interpolated
    over them fits the memory budget :data:`humocap.motion.MAX_MOTION_BYTES` (``frames ×
    joints × 4 × 8`` bytes, :func:`humocap.motion.frame_limit`), as ``KeyframeSet`` checks."""
    return frame_limit(n_joints)



class Digits(str):
    """An integer literal too long to be a number in a key file (kept as its digits)."""


def parse_int(text: str) -> int | Digits:
    return int(text) if len(text.lstrip("-")) <= MAX_INT_DIGITS else Digits(text)


def _huge(v: Any) -> bool:
    """A whole number a key file cannot hold: more than 18 digits (read, or about to be written)."""
    return isinstance(v, Digits) or (type(v) is int and abs(v) >= 10 ** MAX_INT_DIGITS)


class Reader:
    """Typed access to a parsed document that reports the failing field."""

    def __init__(self, path: str | os.PathLike, writing: bool = False):
        self.path = os.fspath(path)
        self.writing = writing

    def kind(self, v: Any) -> str:
        """What ``v`` is, in words (:func:`kind`)."""
        return kind(v)

    def fail(self, field: str, message: str) -> FileFormatError:
        if self.writing:
            message = f"not saved, the file would not load: {message}"
        return FileFormatError(self.path, message, field=field)

    def get(self, obj: dict, key: str, where: str, *, optional: bool = False) -> Any:
        if not isinstance(obj, dict):
            raise self.fail(where, f"expected an object, got {kind(obj)}")
        if key not in obj:
            if optional:
                return None
            raise self.fail(f"{where}.{key}" if where else key, "missing field")
        return obj[key]

    def number(self, v: Any, field: str) -> float:
        if isinstance(v, bool) or not isinstance(v, (int, float)) or _huge(v):
            raise self.fail(field, f"expected a number, got {kind(v)}")
        if not math.isfinite(v):
            raise self.fail(field, f"expected a finite number, got {v}")
        return float(v)

    def whole(self, v: Any, field: str, what: str) -> int:
        if isinstance(v, bool) or type(v) is not int or _huge(v):
            raise self.fail(field, f"expected {what}, got {kind(v)}")
        return v

    def vector(self, v: Any, n: int, field: str, what: str = "numbers") -> np.ndarray:
        if not isinstance(v, list) or len(v) != n:
            got = f"{len(v)} values" if isinstance(v, list) else kind(v)
            raise self.fail(field, f"expected a list of {n} {what}, got {got}")
        return np.array([self.number(x, f"{field}[{i}]") for i, x in enumerate(v)])

    def string(self, v: Any, field: str) -> str:
        if not isinstance(v, str) or isinstance(v, Digits):
            raise self.fail(field, f"expected a string, got {kind(v)}")
        return v

    def listof(self, v: Any, field: str) -> list:
        if not isinstance(v, list):
            raise self.fail(field, f"expected a list, got {kind(v)}")
        return v

    def plain(self, v: Any, field: str) -> None:
        """Check free-form JSON (video, camera, editor): finite numbers, no huge integers."""
        stack = [(v, field)]
        while stack:
            value, where = stack.pop()
            if _huge(value):
                raise self.fail(where, f"expected a number of at most {MAX_INT_DIGITS} digits, "
                                f"got {kind(value)}")
            if isinstance(value, float) and not math.isfinite(value):
                raise self.fail(where, f"expected a finite number, got {value}")
            if isinstance(value, dict):
                for k, item in value.items():
                    if not isinstance(k, str):
                        raise self.fail(where, f"expected text keys, got {kind(k)}")
                    stack.append((item, f"{where}.{k}"))
            elif isinstance(value, (list, tuple)):
                stack.extend((item, f"{where}[{i}]") for i, item in enumerate(value))
            elif not (value is None or isinstance(value, (str, bool, int, float))):
                raise self.fail(where, f"expected a JSON value, got {type(value).__name__}")


def kind(v: Any) -> str:
    if v is None:
        return "null"
    if _huge(v):
        digits = len(v.lstrip("-")) if isinstance(v, Digits) else int(math.log10(abs(v))) + 1
        return f"a {digits}-digit whole number"
    return {bool: "true/false", str: "a string", list: "a list", dict: "an object",
            int: "a number", float: "a number"}.get(type(v), type(v).__name__)


def read_skeleton(r: Reader, d: Any) -> Skeleton:
    joints = r.listof(r.get(d, "joints", "skeleton"), "skeleton.joints")
    if not joints:
        raise r.fail("skeleton.joints", "expected at least one joint")
    names: list[str] = []
    parents, offsets, orders, limits = [], [], [], []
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
        raise r.fail("skeleton.symmetric", f"expected true or false, got {kind(sym)}")
    site_names, site_joints, site_offsets = [], [], []
    for i, site in enumerate(r.listof(r.get(d, "sites", "skeleton", optional=True) or [], "skeleton.sites")):
        w = f"skeleton.sites[{i}]"
        name = r.string(r.get(site, "name", w), f"{w}.name")
        if name in names or name in site_names:
            raise r.fail(f"{w}.name", f"site name {name!r} is not unique among the joints and sites")
        joint = r.string(r.get(site, "joint", w), f"{w}.joint")
        if joint not in names:
            raise r.fail(f"{w}.joint", f"{joint!r} is not a joint of the skeleton")
        site_names.append(name)
        site_joints.append(names.index(joint))
        site_offsets.append(r.vector(r.get(site, "offset", w), 3, f"{w}.offset"))
    try:
        return Skeleton(tuple(names), np.array(parents), np.array(offsets), tuple(orders),
                        np.array(limits), tuple(seg_names), np.array(starts), np.array(ends),
                        np.array(radii), sym, tuple(site_names), np.array(site_joints, dtype=np.intp),
                        np.array(site_offsets).reshape(-1, 3))
    except HumocapError as exc:
        raise r.fail("skeleton", str(exc)) from None


class Keys(NamedTuple):
    """The keys of a document as arrays, every value checked."""

    frames: np.ndarray          # (K,) int
    roots: np.ndarray           # (K, 3)
    quats: np.ndarray           # (K, J, 4), as written (unit within 1e-6)
    euler: np.ndarray           # (E, J, 3), for the keys in `entered`
    entered: np.ndarray         # (E,) indices of the keys with Euler angles
    # (key index, targets, branches, views) of the keys that have any: as read, then (after
    # _check_marks) as {point: Target}, {limb: side} and {camera: {point: Target}}
    marks: tuple = ()


class Document(NamedTuple):
    fps: float
    n_frames: int
    video: dict | None
    camera: dict | None
    notes: str
    editor: dict | None
    skeleton: Skeleton
    keys: Keys
    rig: KeyRig | None = None


def validate(doc: Any, r: Reader, keys: Keys | None = None) -> Document:
    """Every check of a parsed document (loading a file and, before writing, saving one).
    ``keys``: the document's keys already as arrays (:func:`stream`), else ``doc["keys"]``."""
    if not isinstance(doc, dict):
        raise r.fail("", f"expected a JSON object at the top, got {kind(doc)}")
    fmt = doc.get("format")
    if fmt != FORMAT:
        raise r.fail("format", f"expected {FORMAT!r}: this is not a humocap key-frame file "
                     f"(format is {fmt!r})")
    version = r.whole(r.get(doc, "version", ""), "version", "a whole number")
    if version > VERSION:  # (a version-2 humocap says the same of version 3: its reader reads up to 2)
        raise r.fail("version", f"the file is format version {version}, written by a newer humocap; "
                     f"this humocap reads versions up to {VERSION}. Upgrade humocap to open it")
    if version < 1:
        raise r.fail("version", f"expected a version from 1 to {VERSION}, got {version}")
    fps = r.number(r.get(doc, "fps", ""), "fps")
    if fps <= 0:
        raise r.fail("fps", f"expected a positive frame rate, got {fps}")
    n_frames = r.get(doc, "n_frames", "")
    if isinstance(n_frames, bool) or type(n_frames) is not int or _huge(n_frames) or n_frames < 1:
        raise r.fail("n_frames", f"expected a positive whole number, got "
                     f"{kind(n_frames) if _huge(n_frames) else repr(n_frames)}")
    video = r.get(doc, "video", "", optional=True)
    camera = r.get(doc, "camera", "", optional=True)
    editor = r.get(doc, "editor", "", optional=True)
    for name, v in (("video", video), ("camera", camera), ("editor", editor)):
        if v is not None and not isinstance(v, dict):
            raise r.fail(name, f"expected an object or null, got {kind(v)}")
        r.plain(v, name)
    notes = r.get(doc, "notes", "", optional=True) or ""
    notes = r.string(notes, "notes")
    rig = _rig(r, doc, version, camera, video)
    skeleton = read_skeleton(r, r.get(doc, "skeleton", ""))
    limit = max_frames(len(skeleton))
    if n_frames > limit:
        need = n_frames * len(skeleton) * 32 / 1024 ** 3
        bound = f"humocap.motion.MAX_MOTION_BYTES = {MAX_MOTION_BYTES / 1024 ** 2:g} MiB"
        raise r.fail("n_frames", f"{n_frames} frames of {len(skeleton)} joints would need {need:.3g} GiB "
                     f"for the interpolated motion (frames × joints × 4 × 8 bytes); the limit is "
                     f"{bound}: at most {limit} frames for this skeleton")
    if keys is None:
        keys = _keys(r, r.listof(r.get(doc, "keys", ""), "keys"), skeleton, n_frames)
    else:
        keys = _check_keys(r, keys, skeleton, n_frames)
    keys = _check_marks(r, keys, skeleton, version, rig)
    return Document(fps, n_frames, video, camera, notes, editor, skeleton, keys, rig)


def _rig(r: Reader, doc: dict, version: int, camera: dict | None, video: dict | None) -> KeyRig | None:
    """The ``rig`` field (version 3), and the file's ``camera`` and ``video``, which must be
    its first (reference) camera's."""
    raw = doc.get("rig")
    if raw is None:
        return None
    if version < RIG_VERSION:
        raise r.fail("rig", f"a rig is new in format version {RIG_VERSION}, but the file says version {version}")
    rig = read_rig(r, raw)
    ref = rig.views[0]
    if camera is None or camera != ref.camera.to_dict():
        try:
            same = camera is not None and Camera.from_dict(camera) == ref.camera
        except HumocapError:
            same = False
        if not same:
            raise r.fail("camera", f"expected the rig's first camera {ref.name!r} (rig.cameras[0].camera): a rig "
                         "file's camera is its reference view's")
    if video != ref.video:
        raise r.fail("video", f"expected the rig's first camera {ref.name!r}'s video (rig.cameras[0].video), "
                     f"got {video!r}")
    return rig


def _keys(r: Reader, entries: list, skeleton: Skeleton, n_frames: int) -> Keys:
    """The keys, checked in bulk (see :func:`key_arrays` and :func:`_check_keys`)."""
    return _check_keys(r, key_arrays(r, entries, skeleton.joint_names), skeleton, n_frames)


def key_arrays(r: Reader, entries: list, names: tuple[str, ...], offset: int = 0) -> Keys:
    """Key entries ``keys[offset:offset + len(entries)]`` as arrays, every value's type and
    shape checked: one pass of dict look-ups, then numpy.  Anything irregular is handed
    to :func:`_key_errors`, which names the field."""
    n, nj = len(entries), len(names)
    per_joint = operator.itemgetter(*names) if nj > 1 else (lambda d: (d[names[0]],))
    frames, roots, entered = [], [], []
    quat_rows: list[Any] = []
    euler_rows: list[Any] = []
    marks = []
    for k, entry in enumerate(entries):
        try:
            frame, rot, eul = entry["frame"], entry["rotations"], entry.get("euler")
            targets, branches, views = entry.get("targets"), entry.get("branches"), entry.get("views")
            if targets is not None or branches is not None or views is not None:
                marks.append((offset + k, targets, branches, views))
            roots.append(entry["root_position"])
            if type(frame) is not int or type(rot) is not dict or len(rot) != nj:
                raise KeyError
            quat_rows.extend(per_joint(rot))             # all the joints, and only them
            if eul is not None:
                if type(eul) is not dict or len(eul) != nj:
                    raise KeyError
                euler_rows.extend(per_joint(eul))
                entered.append(offset + k)
        except (KeyError, TypeError, AttributeError):
            _key_errors(r, entries, names, k, offset)
        frames.append(frame)
    roots_a = _numbers(roots, 3)
    quats = _numbers(quat_rows, 4)
    euler = _numbers(euler_rows, 3)
    if roots_a is None or quats is None or euler is None:
        _key_errors(r, entries, names, 0, offset)
    return Keys(np.array(frames, dtype=np.int64), roots_a, quats.reshape(n, nj, 4),
                 euler.reshape(len(entered), nj, 3), np.array(entered, dtype=np.int64), tuple(marks))


def joined(parts: list[Keys], nj: int) -> Keys:
    if len(parts) == 1:
        return parts[0]
    if not parts:
        return Keys(np.zeros(0, np.int64), np.zeros((0, 3)), np.zeros((0, nj, 4)), np.zeros((0, nj, 3)),
                     np.zeros(0, np.int64))
    frames, roots, quats, euler, entered = (np.concatenate(columns) for columns in zip(*(p[:-1] for p in parts)))
    return Keys(frames, roots, quats, euler, entered, tuple(m for part in parts for m in part.marks))


def _check_marks(r: Reader, keys: Keys, skeleton: Skeleton, version: int, rig: KeyRig | None = None) -> Keys:
    """The keys' targets and branches (version 2) and other views' targets (``views``,
    version 3 with a rig), every field checked: unknown points, limbs and cameras, pixels
    that are not two finite numbers, ``pinned`` not true/false.  One quick pass of type
    checks; anything irregular goes to :func:`_mark_errors`, which names it."""
    if not keys.marks:
        return keys
    for k, targets, branches, views in keys.marks:
        if version < TARGETS_VERSION:
            field = "targets" if targets is not None else "branches" if branches is not None else "views"
            raise r.fail(f"keys[{k}].{field}", f"per-key {field} are new in format version {TARGETS_VERSION}, "
                         f"but the file says version {version}")
        if views is not None and rig is None:
            raise r.fail(f"keys[{k}].views", f"key at frame {int(keys.frames[k])}: per-view targets need the file's "
                         f"rig (format version {RIG_VERSION}), and the file has none")
    points, limbs = frozenset(skeleton.point_names), frozenset(limb_names(skeleton))
    others = frozenset(rig.names[1:]) if rig is not None else frozenset()
    out = []
    for k, targets, branches, views in keys.marks:
        pinned: dict[str, str] = {}
        per_view: dict[str, dict[str, Target]] = {}
        try:
            checked = _quick_targets(targets, points)
            for limb, side in (branches.items() if branches is not None else ()):
                if limb not in limbs or type(side) is not str or side not in BRANCHES:
                    raise ValueError
                pinned[limb] = side
            for camera, view in (views.items() if views is not None else ()):
                if camera not in others or view is None:
                    raise ValueError
                got = _quick_targets(view, points)
                if got:
                    per_view[camera] = got
        except (KeyError, TypeError, AttributeError, ValueError):
            _mark_errors(r, k, int(keys.frames[k]), targets, branches, views, skeleton, rig)
        out.append((k, checked, pinned, per_view))
    return keys._replace(marks=tuple(out))


def _quick_targets(targets: Any, points: frozenset) -> dict[str, Target]:
    """``{point: {"uv": [u, v], "pinned": bool}}`` as Targets; ValueError (or a
    KeyError/TypeError/AttributeError) for anything irregular, which the caller names."""
    checked: dict[str, Target] = {}
    numbers = (int, float)
    for name, t in (targets.items() if targets is not None else ()):
        uv, pin = t["uv"], t["pinned"]
        if name not in points or len(t) != 2 or type(uv) is not list or len(uv) != 2 \
                or type(pin) is not bool or type(uv[0]) not in numbers or type(uv[1]) not in numbers \
                or not (abs(uv[0]) <= MAX_VALUE and abs(uv[1]) <= MAX_VALUE):   # also NaN, huge
            raise ValueError
        checked[name] = Target(uv[0], uv[1], pin)
    return checked


def _target_errors(r: Reader, w: str, frame: int, targets: Any, skeleton: Skeleton, view: str = "") -> None:
    """Raise the error of the first irregular target of ``targets`` (the field ``w``)."""
    points = skeleton.point_names
    at = f"key at frame {frame}{view}"
    if not isinstance(targets, dict):
        raise r.fail(w, f"{at}: expected an object of point name → target, got {kind(targets)}")
    for name, t in targets.items():
        f = f"{w}.{name}"
        if name not in points:
            raise r.fail(f, f"{at}: unknown point {name!r}; a target names a joint or "
                         f"a site of the skeleton ({', '.join(points[:4])}, ..., {points[-1]})")
        if not isinstance(t, dict) or set(t) != {"uv", "pinned"}:
            got = f"the fields {', '.join(sorted(t))}" if isinstance(t, dict) else kind(t)
            raise r.fail(f, f'{at}: expected {{"uv": [u, v], "pinned": true/false}}, got {got}')
        for i, x in enumerate(r.vector(t["uv"], 2, f"{f}.uv", "pixel coordinates (u, v)")):
            if abs(x) > MAX_VALUE:                 # a huge whole number that orjson read as a float
                raise r.fail(f"{f}.uv[{i}]", f"{at}: expected a number of pixels within "
                             f"±{MAX_VALUE:g}, got {x:g}")
        if not isinstance(t["pinned"], bool):
            raise r.fail(f"{f}.pinned", f"{at}: expected true or false, got {kind(t['pinned'])}")


def _mark_errors(r: Reader, k: int, frame: int, targets: Any, branches: Any, views: Any, skeleton: Skeleton,
                 rig: KeyRig | None) -> NoReturn:
    """Raise the error of the first irregular target, branch or view of ``keys[k]``, naming its field."""
    w = f"keys[{k}]"
    limbs = limb_names(skeleton)
    if targets is not None:
        _target_errors(r, f"{w}.targets", frame, targets, skeleton)
    if branches is not None:
        if not isinstance(branches, dict):
            raise r.fail(f"{w}.branches", f"expected an object of limb → \"near\" or \"far\", "
                         f"got {kind(branches)}")
        for limb, side in branches.items():
            if limb not in limbs:
                raise r.fail(f"{w}.branches.{limb}", f"key at frame {frame}: {limb!r} is not a limb; "
                             f"limbs are {', '.join(limbs)}")
            if not isinstance(side, str) or side not in BRANCHES:
                got = repr(side) if isinstance(side, str) else kind(side)
                raise r.fail(f"{w}.branches.{limb}", f'key at frame {frame}: expected "near" or "far", '
                             f"got {got}")
    if views is not None and rig is not None:
        if not isinstance(views, dict):
            raise r.fail(f"{w}.views", f"key at frame {frame}: expected an object of camera name → targets, "
                         f"got {kind(views)}")
        for camera, view in views.items():
            if camera == rig.reference:
                raise r.fail(f"{w}.views.{camera}", f"key at frame {frame}: {camera!r} is the rig's first "
                             f"(reference) camera, whose targets are the key's own \"targets\"")
            if camera not in rig.names:
                raise r.fail(f"{w}.views.{camera}", f"key at frame {frame}: {camera!r} is not one of the rig's "
                             f"cameras ({', '.join(rig.names)})")
            _target_errors(r, f"{w}.views.{camera}", frame, view, skeleton, f", camera {camera!r}")
    raise r.fail(f"{w}.targets", "the targets are not as expected")   # pragma: no cover - caught above


def _check_keys(r: Reader, keys: Keys, skeleton: Skeleton, n_frames: int) -> Keys:
    """The checks across keys, vectorised: frames inside the video and unique, unit
    quaternions, entered Euler angles that describe the quaternions."""
    names = skeleton.joint_names
    frames, _, quats, euler, entered_a, _ = keys

    outside = np.flatnonzero((frames < 0) | (frames >= n_frames))
    if outside.size:
        k = int(outside[0])
        raise r.fail(f"keys[{k}].frame", f"frame {frames[k]} is outside the video (0 to {n_frames - 1})")
    order = np.argsort(frames, kind="stable")
    again = order[1:][frames[order[1:]] == frames[order[:-1]]]
    if again.size:
        k = int(again.min())
        raise r.fail(f"keys[{k}].frame", f"a second key at frame {frames[k]}")
    norms = np.linalg.norm(quats, axis=-1)
    bad = np.argwhere(np.abs(norms - 1) > 1e-6)
    if bad.size:
        k, j = map(int, bad[0])
        raise r.fail(f"keys[{k}].rotations.{names[j]}",
                     f"key at frame {frames[k]}: expected a unit quaternion, norm is {norms[k, j]:.6g}")
    if len(entered_a):
        off = quat_angle(quat_from_euler_per_joint(euler, skeleton.euler_orders), quats[entered_a])
        bad = np.argwhere(off > _EULER_TOL)
        if bad.size:
            e, j = map(int, bad[0])
            k = int(entered_a[e])
            raise r.fail(f"keys[{k}].euler.{names[j]}",
                         f"key at frame {frames[k]}: the Euler angles of {names[j]} describe another "
                         f"rotation than keys[{k}].rotations.{names[j]} ({np.degrees(off[e, j]):.3g}° "
                         f"apart; they must agree within {_EULER_TOL:g} rad)")
    return keys


def _numbers(rows: list, width: int) -> np.ndarray | None:
    """``rows`` (lists of ``width`` finite JSON numbers) as an (N, width) array, or None.

    The leaves are laid out flat once (one C-level pass), and both the type check and the
    conversion run over that flat list: numpy converting a flat list of floats is about
    three times as fast as converting the same numbers as a list of rows."""
    if not rows:
        return np.zeros((0, width))
    try:
        if set(map(len, rows)) != {width}:
            return None
        # leaves of JSON numbers only (a string, object or list row shows its str leaves)
        flat = list(itertools.chain.from_iterable(rows))
    except TypeError:                                    # a number or null where a list belongs
        return None
    if not set(map(type, flat)) <= {int, float}:
        return None                                      # strings, true/false, null, huge integers
    a = np.array(flat, dtype=np.float64).reshape(len(rows), width)
    return a if np.isfinite(a).all() else None


def _key_errors(r: Reader, entries: list, names: tuple[str, ...], start: int, offset: int) -> NoReturn:
    """Raise the error of the first irregular key from ``start`` on, naming its field
    (``entries[k]`` is ``keys[offset + k]``)."""
    for k in range(start, len(entries)):
        entry = entries[k]
        w = f"keys[{offset + k}]"
        frame = r.get(entry, "frame", w)
        r.whole(frame, f"{w}.frame", "a whole frame index")
        r.vector(r.get(entry, "root_position", w), 3, f"{w}.root_position")
        _per_joint(r, r.get(entry, "rotations", w), names, 4, f"{w}.rotations", "numbers (w, x, y, z)")
        e = r.get(entry, "euler", w, optional=True)
        if e is not None:
            _per_joint(r, e, names, 3, f"{w}.euler", "angles in radians")
    raise r.fail("keys", "the keys are not as expected")      # pragma: no cover - a bulk check missed nothing


def _per_joint(r: Reader, obj: Any, names: tuple[str, ...], n: int, field: str, what: str) -> np.ndarray:
    if not isinstance(obj, dict):
        raise r.fail(field, f"expected an object of joint name → list, got {kind(obj)}")
    unknown = [k for k in obj if k not in names]
    if unknown:
        raise r.fail(f"{field}.{unknown[0]}", f"unknown joint {unknown[0]!r}; the skeleton's joints "
                     f"are {', '.join(names)}")
    missing = [n_ for n_ in names if n_ not in obj]
    if missing:
        raise r.fail(f"{field}.{missing[0]}", "missing joint (every joint needs a value)")
    return np.stack([r.vector(obj[name], n, f"{field}.{name}", what) for name in names])
