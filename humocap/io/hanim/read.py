"""The reader: an H-Anim X3D (XML) animation into key frames.

Conventions are those of :mod:`humocap.io.hanim`.  :func:`read_x3d` reads a file in three
stages, each a function: :func:`_parse_xml` (bytes → a tree of XML elements, safely),
:func:`_scene` (the tree → the H-Anim scene: the file's joints and the interpolators that
drive them, mapped onto the target skeleton's joints, with their clocks) and
:func:`_key_frames` (the scene → key frames of the target skeleton).

:func:`load_x3d` (and :func:`read_x3d`, which also returns a :class:`HanimImportInfo`)
read an X3D XML animation into a :class:`~humocap.KeyframeSet`:

* **Which joint an interpolator drives.**  A ROUTE from its ``value_changed`` to a
  ``set_rotation``/``rotation`` (``set_translation``/``translation``) of an
  ``HAnimJoint`` (or ``Joint`` ProtoInstance) names it.  An interpolator with ROUTEs to
  other nodes is taken by the target's DEF name if that is an H-Anim joint name
  (``hanim_l_hip``).  One inside a ProtoDeclare with no ROUTE out (an animation prototype
  such as the Web3D ``LOA1_WalkAnimation``) is taken by the prototype field it is
  connected to (``l_hip_rotation_changed``), else by its own DEF (``L_HIP_ANIMATOR``,
  ``SACROILIAC_ANIMATOR``).  Names match case-insensitively, ignoring ``_`` and a
  ``hanim_`` prefix, and across H-Anim versions (``HumanoidRoot`` = ``humanoid_root``,
  ``l_ankle`` = ``l_talocrural``, ``l_wrist`` = ``l_radiocarpal``).  Joints the target
  skeleton lacks (``l_midtarsal``, ``vl1``, ``vc4``, ...) are dropped: listed in
  :attr:`HanimImportInfo.dropped`, with a ``UserWarning`` when they move.
* **Time.**  An interpolator's fraction times the ``cycleInterval`` of the TimeSensor
  routed to it (its own field, or the prototype field it is connected to, or that field
  of the prototype's instance) is seconds.  The union of the key times (within [0, 1];
  0 or 1 added when keys lie beyond) becomes key frames at ``fps``: frame =
  ``floor(seconds * fps + 0.5)``.  Each joint is evaluated at those times by slerp of its
  own keys (the shortest arc, holding before the first and after the last key), which is
  exactly what the file means; so ``KeyframeSet.interpolate("slerp")`` reproduces the file
  at the key frames and, between them, at the frame positions mapped linearly from the key
  times.  Where key times are not on frame boundaries the keys move to the nearest frame
  (:attr:`HanimImportInfo.rounding` is the largest shift, in frames); pick an ``fps`` whose
  frames hold the keys (12 for the Web3D LOA1 animations: 2 s cycles keyed in 24ths).  Key
  times that land on an already used frame are dropped with a warning (``merged``).
  A repeated key time (a jump) gives a key at its frame with the value after the jump and
  one a frame earlier with the value just before it.
* **What transfers.**  Rotations are local, so they transfer by joint name to any skeleton
  standing in the same rest pose (H-Anim's: standing, arms down, facing +Z), whatever its
  proportions; the root translation is added to the target's rest root position
  unchanged (not rescaled).  Not transferred: the file's joint centres (kept in
  :attr:`HanimImportInfo.centers`), segments, sites, skins, the rotations of dropped
  joints, non-root translations, joint scales and the Humanoid node's own transform.
  Where the file's tree differs from the target's (e.g. arms on ``vl1``), the children's
  rotations are still applied as local ones.  A joint without an interpolator keeps its
  ``rotation`` field (identity by default); a file with no animation gives one key at
  frame 0.  VRML (``.wrl``/``.x3dv``) and HAnimMotion are not read.
* **Safety.**  The XML is parsed with the standard library's expat; a DOCTYPE with an
  internal subset and any ENTITY declaration are refused (no entity expansion, no
  external entities, no DTD fetching; a DOCTYPE naming a public/system DTD is fine).
  Every problem with a file is a :class:`~humocap.errors.FileFormatError` naming the file,
  the line and the node.field.
* **Limits.**  Numbers beyond ±:data:`humocap.io.bvh.MAX_VALUE` are refused (no metre,
  radian or fraction is that large), and so is a clip whose frames × joints would take more
  than :data:`humocap.io.bvh.MAX_MOTION_BYTES` once interpolated (32 bytes, one float64
  quaternion, per joint and frame), or more than :data:`MAX_FRAMES` frames, and elements
  nested more than :data:`MAX_DEPTH` deep; the error names the limit, before anything that
  size is allocated.
"""

from __future__ import annotations

import math
import os
import re
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import NamedTuple
from xml.parsers import expat

import numpy as np

from ...errors import FileFormatError, HumocapError
from ...motion import MAX_VALUE, KeyframeSet, Pose, frame_limit
from ...skeleton import Skeleton
from .names import JointNames, replay

__all__ = ["MAX_DEPTH", "MAX_FRAMES", "HanimFile", "HanimImportInfo", "load_x3d", "read_x3d"]

#: Longest clip :func:`load_x3d` makes (frames); longer cycleInterval × fps is refused.
MAX_FRAMES = 10_000_000
#: Deepest nesting of XML elements read (a chain of 1,000 joints nests about 1,010 deep).
MAX_DEPTH = 10_000


class _El:
    """An XML element: tag (without namespace prefix), attributes, children, line, parent."""

    __slots__ = ("attrs", "children", "line", "parent", "tag")

    def __init__(self, tag: str, attrs: dict[str, str], line: int, parent: _El | None):
        self.tag, self.attrs, self.line, self.parent = tag, attrs, line, parent
        self.children: list[_El] = []

    def iter(self):
        stack = [self]
        while stack:
            el = stack.pop()
            yield el
            stack.extend(reversed(el.children))

    def ancestor(self, tag: str) -> _El | None:
        el = self.parent
        while el is not None and el.tag != tag:
            el = el.parent
        return el


def _parse_xml(path: str) -> _El:
    """Stage 1: the file's bytes → the tree of its XML elements (root ``<X3D>``).

    Parsed by expat with no entity expansion: a DOCTYPE with an internal subset, an
    ENTITY declaration or a reference to an undefined entity is refused.
    """
    def fail(msg, line=None):
        return FileFormatError(path, msg, line=line)
    try:
        data = Path(path).read_bytes()
    except FileNotFoundError:
        raise FileNotFoundError(f"{path}: no such X3D file") from None
    except IsADirectoryError:
        raise fail("is a folder, expected an .x3d file") from None
    head = data.lstrip()[:16]
    if head.startswith((b"#VRML", b"#X3D")):
        raise fail("this is a VRML/X3D classic file; load_x3d reads the X3D XML encoding (.x3d)", 1)
    parser = expat.ParserCreate()
    parser.SetParamEntityParsing(expat.XML_PARAM_ENTITY_PARSING_NEVER)
    root: list[_El] = []
    stack: list[_El] = []

    def doctype(name, system_id, public_id, has_internal_subset):
        if has_internal_subset:
            raise fail("a DOCTYPE with an internal subset (entity declarations) is not read, "
                       "for safety", parser.CurrentLineNumber)

    def entity(*args):
        raise fail("ENTITY declarations are not read, for safety", parser.CurrentLineNumber)

    def skipped(name, is_parameter_entity):             # a reference to an undeclared entity
        raise fail(f"the entity &{name}; is not defined (entities are not read)",
                   parser.CurrentLineNumber)

    def start(tag, attrs):
        if len(stack) == MAX_DEPTH:
            raise fail(f"elements nested more than {MAX_DEPTH} deep (MAX_DEPTH); not read",
                       parser.CurrentLineNumber)
        el = _El(tag.rpartition(":")[2], attrs, parser.CurrentLineNumber, stack[-1] if stack else None)
        (stack[-1].children if stack else root).append(el)
        stack.append(el)

    parser.StartDoctypeDeclHandler = doctype
    parser.EntityDeclHandler = entity
    parser.UnparsedEntityDeclHandler = entity
    parser.ExternalEntityRefHandler = entity
    parser.SkippedEntityHandler = skipped
    parser.StartElementHandler = start
    parser.EndElementHandler = lambda tag: stack.pop()
    try:
        parser.Parse(data, True)
    except expat.ExpatError as exc:
        raise fail(f"not well-formed XML: {expat.errors.messages[exc.code]}", exc.lineno) from None
    except FileFormatError:                            # from the handlers above, as it is
        raise
    except (LookupError, ValueError) as exc:           # unknown or unsupported encoding
        raise fail(f"cannot decode the XML: {exc}", 1) from None
    if not root or root[0].tag != "X3D":
        raise fail(f"expected an X3D document (root element <X3D>), got "
                   f"<{root[0].tag if root else ''}>", root[0].line if root else None)
    return root[0]


_NOT_NUMERIC = re.compile(r"[^0-9eE+\-.\s,]")
_SEPARATORS = re.compile(r"[\s,]+")


class _Reader:
    """Typed field access with errors naming the file, line and node.field."""

    def __init__(self, path: str):
        self.path = path

    def fail(self, el: _El, attr: str | None, message: str) -> FileFormatError:
        node = el.attrs.get("DEF") or el.tag
        return FileFormatError(self.path, message, line=el.line,
                               field=f"{node}.{attr}" if attr else node)

    def numbers(self, el: _El, attr: str, width: int = 1, text: str | None = None) -> np.ndarray:
        raw = el.attrs.get(attr, "") if text is None else text
        if _NOT_NUMERIC.search(raw):
            raise self.fail(el, attr, f"expected numbers, got {raw[:60]!r}")
        words = [w for w in _SEPARATORS.split(raw) if w]
        try:
            values = np.array([float(w) for w in words], dtype=float)
        except ValueError:
            raise self.fail(el, attr, f"expected numbers, got {raw[:60]!r}") from None
        if not np.all(np.isfinite(values)):
            raise self.fail(el, attr, "contains a number too large for a float")
        if np.any(np.abs(values) > MAX_VALUE):
            big = values[np.argmax(np.abs(values))]
            raise self.fail(el, attr, f"contains a number too large: {big:g} is out of range "
                            f"(expected at most {MAX_VALUE:g} in magnitude)")
        if len(values) % width:
            raise self.fail(el, attr, f"expected groups of {width} numbers, got {len(values)} numbers")
        return values.reshape(-1, width) if width > 1 else values

    def fixed(self, el: _El, attr: str, width: int, default, text: str | None = None) -> np.ndarray:
        if text is None and attr not in el.attrs:
            return np.array(default, dtype=float)
        v = self.numbers(el, attr, 1, text)
        if len(v) != width:
            raise self.fail(el, attr, f"expected {width} number{'s' * (width > 1)}, got {v.size}")
        return v if width > 1 else v[0]


def _quats_from_sfrotation(v: np.ndarray) -> np.ndarray:
    """(K, 4) axis-angle → (K, 4) quaternions; a zero axis is the identity (as browsers do)."""
    axis = v[:, :3]
    big = np.max(np.abs(axis), axis=1, keepdims=True)
    axis = np.divide(axis, big, out=np.zeros_like(axis), where=big > 0)
    norm = np.linalg.norm(axis, axis=1, keepdims=True)
    half = np.where(norm[:, 0] > 0, v[:, 3] / 2, 0.0)[:, None]
    unit = np.divide(axis, norm, out=np.zeros_like(axis), where=norm > 0)
    return np.concatenate([np.cos(half), np.sin(half) * unit], axis=1)


class _Interp(NamedTuple):
    el: _El
    rotation: bool
    keys: np.ndarray          # fractions (K,)
    values: np.ndarray        # (K, 4) quats or (K, 3) vectors
    cycle: float              # seconds


@dataclass(frozen=True)
class HanimImportInfo:
    """What :func:`read_x3d` found and how it mapped it.

    Attributes
    ----------
    matched : tuple of str
        Target joints the file animates (rotation or translation), in skeleton order.
    dropped : tuple of str
        The file's joints (animated or not) the target skeleton lacks.
    unmatched : tuple of str
        Interpolators (DEF or line) not used, each with the reason.
    key_counts : dict of str to int
        Keys in the interpolator of each matched joint: ``"l_hip"`` for its rotation,
        ``"HumanoidRoot.translation"`` for the root's translation.
    cycle_interval : float
        The animation's duration, seconds (the longest cycle of the interpolators used).
    fps : float
    key_times : ndarray, shape (K,)
        The union of the key times used, seconds.
    frames : ndarray of int, shape (K,)
        The frame of each key time (``merged`` ones included).
    rounding : float
        Largest ``|seconds * fps - frame|`` over the key times, in frames.
    merged : tuple of float
        Key times (seconds) dropped because another key time took their frame.
    centers : dict of str to ndarray
        The file's joint centres by the file's names (metres, humanoid frame).
    """

    matched: tuple[str, ...]
    dropped: tuple[str, ...]
    unmatched: tuple[str, ...]
    key_counts: dict[str, int]
    cycle_interval: float
    fps: float
    key_times: np.ndarray
    frames: np.ndarray
    rounding: float
    merged: tuple[float, ...]
    centers: dict[str, np.ndarray]


class HanimFile(NamedTuple):
    """What :func:`read_x3d` returns."""

    keys: KeyframeSet
    info: HanimImportInfo


def _cycle_interval(reader: _Reader, doc: _Doc, interp: _El) -> float:
    """Seconds of the TimeSensor routed to ``interp``: the only one if none is (X3D default 1)."""
    name = interp.attrs.get("DEF")
    sensors = [doc.defs.get(r.attrs.get("fromNode", "")) for r in doc.routes
               if name and r.attrs.get("toNode") == name and r.attrs.get("toField") in
               ("set_fraction", "fraction")]
    routed = [x for x in sensors if x is not None and x.tag == "TimeSensor"]
    if routed:
        sensor = routed[0]
    elif len(doc.sensors) == 1:
        sensor = doc.sensors[0]
    else:
        return 1.0
    if "cycleInterval" in sensor.attrs:
        value = float(reader.fixed(sensor, "cycleInterval", 1, 1.0))
    else:
        value = _proto_value(reader, doc, sensor, "cycleInterval", 1.0)
    if value <= 0:
        raise reader.fail(sensor, "cycleInterval", f"expected a positive time, got {value!r}")
    return value


def _proto_value(reader: _Reader, doc: _Doc, el: _El, node_field: str, default: float) -> float:
    """A field connected by IS to a prototype field: the instance's value, else the default."""
    connects = [c for is_ in el.children if is_.tag == "IS" for c in is_.children
                if c.tag == "connect" and c.attrs.get("nodeField") == node_field]
    declare = el.ancestor("ProtoDeclare")
    if not connects or declare is None:
        return default
    proto_field = connects[0].attrs.get("protoField", "")
    for inst in doc.instances.get(declare.attrs.get("name", ""), []):   # (not a scan per field)
        for fv in inst.children:
            if fv.tag == "fieldValue" and fv.attrs.get("name") == proto_field:
                return float(reader.fixed(fv, "value", 1, default))
    for iface in declare.children:
        if iface.tag == "ProtoInterface":
            for f in iface.children:
                if f.tag == "field" and f.attrs.get("name") == proto_field:
                    return float(reader.fixed(f, "value", 1, default))
    return default


def _joint_fields(el: _El) -> dict[str, str] | None:
    """Fields of an HAnimJoint element or a ``Joint`` ProtoInstance; None for other nodes."""
    if el.tag == "HAnimJoint":
        return el.attrs
    if el.tag == "ProtoInstance" and el.attrs.get("name") in ("Joint", "HAnimJoint"):
        out = {k: v for k, v in el.attrs.items() if k in ("DEF", "USE")}
        out.update({fv.attrs["name"]: fv.attrs["value"] for fv in el.children
                    if fv.tag == "fieldValue" and "name" in fv.attrs and "value" in fv.attrs})
        return out
    return None


def read_x3d(path: str | os.PathLike, *, skeleton: Skeleton | None = None,
             fps: float | None = None) -> HanimFile:
    """Read an H-Anim X3D animation into key frames, and say how it was mapped.

    Parameters
    ----------
    path : str or os.PathLike
        An X3D XML file (``.x3d``).
    skeleton : Skeleton, optional
        The skeleton the keys drive (default :meth:`Skeleton.humanoid`).
    fps : float, optional
        Frame rate of the key frames; default: the rate written by humocap's exporter
        (``humocap.fps=`` in the WorldInfo), else 30.

    Returns
    -------
    HanimFile
        ``keys`` (a KeyframeSet whose ``notes`` summarise the import) and ``info``
        (:class:`HanimImportInfo`).

    Raises
    ------
    FileFormatError
        Not X3D XML, unsafe XML, bad numbers, key and keyValue counts that differ,
        decreasing keys, a non-positive cycleInterval, a clip longer than MAX_FRAMES.

    Warns
    -----
    UserWarning
        When animated joints are dropped, interpolators are ignored, or key times share a
        frame.
    """
    path = os.fspath(path)
    skeleton = Skeleton.humanoid() if skeleton is None else skeleton
    _check_read_args(skeleton, fps)
    return _read_warning(path, skeleton, fps, stacklevel=3)


def _read_warning(path: str, skeleton: Skeleton, fps: float | None, stacklevel: int) -> HanimFile:
    try:
        with np.errstate(over="ignore", invalid="ignore"):   # huge numbers: checked where used
            out, messages = _read(path, skeleton, fps)
    except FileFormatError:
        raise
    except (HumocapError, OverflowError, ValueError) as exc:   # e.g. numbers out of range
        raise FileFormatError(path, str(exc)) from None
    for message in messages:
        warnings.warn(f"{path}: {message}", UserWarning, stacklevel=stacklevel)
    return out


def _check_read_args(skeleton, fps) -> None:
    if not isinstance(skeleton, Skeleton):
        raise HumocapError(f"skeleton: expected a humocap Skeleton, got {type(skeleton).__name__}")
    if fps is not None and (isinstance(fps, bool) or not isinstance(fps, (int, float, np.number))
                            or not np.isfinite(fps) or fps <= 0):
        raise HumocapError(f"fps: expected a positive frame rate, got {fps!r}")


def load_x3d(path: str | os.PathLike, *, skeleton: Skeleton | None = None,
             fps: float | None = None) -> KeyframeSet:
    """Key frames from an H-Anim X3D animation: :func:`read_x3d` without the info.

    Examples
    --------
    >>> keys = load_x3d("LOA1_WalkAnimation.x3d", fps=12)          # the Web3D LOA1 walk
    >>> motion = keys.interpolate("slerp")
    >>> len(keys) > 1, len(motion) == keys.n_frames
    (True, True)
    """
    path = os.fspath(path)
    skeleton = Skeleton.humanoid() if skeleton is None else skeleton
    _check_read_args(skeleton, fps)
    return _read_warning(path, skeleton, fps, stacklevel=3).keys


class _Doc(NamedTuple):
    """The parts of an X3D document the import uses."""

    root: _El
    defs: dict[str, _El]                    # DEF name -> element (the first of that name)
    routes: list[_El]
    joints: list[tuple[_El, dict[str, str]]]  # HAnimJoint / Joint ProtoInstance, their fields
    interpolators: list[_El]
    sensors: list[_El]                      # TimeSensors (not USE)
    instances: dict[str, list[_El]]         # ProtoInstances by prototype name
    meta: dict[str, str]                    # humocap.<name>=<value> strings of the WorldInfo


def _scan(root: _El) -> _Doc:
    doc = _Doc(root, {}, [], [], [], [], {}, {})
    for el in root.iter():
        if "DEF" in el.attrs:
            doc.defs.setdefault(el.attrs["DEF"], el)
        if "USE" in el.attrs:
            continue
        if el.tag == "ROUTE":
            doc.routes.append(el)
        elif el.tag in ("OrientationInterpolator", "PositionInterpolator"):
            doc.interpolators.append(el)
        elif el.tag == "TimeSensor":
            doc.sensors.append(el)
        elif el.tag == "ProtoInstance":
            doc.instances.setdefault(el.attrs.get("name", ""), []).append(el)
        elif el.tag == "WorldInfo":
            doc.meta.update(re.findall(r'humocap\.(\w+)=([^"]*)', el.attrs.get("info", "")))
        fields = _joint_fields(el)
        if fields is not None:
            doc.joints.append((el, fields))
    return doc


def _driven_joint(el: _El, doc: _Doc, names: JointNames, file_names: dict[str, str],
                  kind: str) -> str | None:
    """The file's name of the joint whose ``kind`` (rotation/translation) ``el`` drives."""
    name = el.attrs.get("DEF")
    out = [r for r in doc.routes if name and r.attrs.get("fromNode") == name
           and r.attrs.get("fromField") in ("value_changed", "value")]
    for r in out:                          # routed: the target decides
        dest_name = r.attrs.get("toNode", "")
        if r.attrs.get("toField") not in (kind, "set_" + kind):
            continue
        dest = doc.defs.get(dest_name)
        found = (file_names.get(dest_name) if dest is not None and _joint_fields(dest) is not None
                 else names.guess(dest_name))
        if found:
            return found
    if out:
        return None
    connects = [c.attrs.get("protoField", "") for is_ in el.children if is_.tag == "IS"
                for c in is_.children if c.tag == "connect" and c.attrs.get("nodeField") == "value_changed"]
    for text in connects + [name or ""]:   # an animation prototype: its field, else the DEF
        found = names.guess(text)
        if found:
            return found
    return None


class _FileScene(NamedTuple):
    """What :func:`_scene` finds: the file's H-Anim content mapped onto the target's joints."""

    meta: dict[str, str]                           # humocap.<name>=<value> of the WorldInfo
    centers: dict[str, np.ndarray]                 # the file's joint name -> its centre
    static: dict[str, tuple[np.ndarray, np.ndarray]]   # target joint -> (quat, translation) fields
    used: dict[tuple[str, str], _Interp]           # (target joint, "rotation"/"translation")
    dropped: list[str]                             # the file's joints the target lacks
    moving_dropped: list[str]                      # ... those of them that are animated
    unmatched: list[str]                           # interpolators not used, with the reason


def _read(path: str, skeleton: Skeleton, fps: float | None) -> tuple[HanimFile, list[str]]:
    """The three stages: XML → element tree → H-Anim scene → key frames (and warnings)."""
    reader = _Reader(path)
    root = _parse_xml(path)
    scene = _scene(reader, root, skeleton)
    return _key_frames(path, scene, skeleton, fps)


def _scene(reader: _Reader, root: _El, skeleton: Skeleton) -> _FileScene:
    """Stage 2: the element tree → the H-Anim scene.

    Finds the joints (``HAnimJoint`` elements and ``Joint`` ProtoInstances: name, centre,
    rotation and translation fields) and every interpolator with the joint it drives (by
    ROUTE, by the target's DEF name, or by an animation prototype's field or DEF, see the
    module notes), its keys, values and the ``cycleInterval`` of its clock.  Names are
    mapped onto ``skeleton``'s joints; what does not map is listed, not an error.
    """
    doc = _scan(root)
    names = JointNames(skeleton)
    file_names: dict[str, str] = {}
    centers: dict[str, np.ndarray] = {}
    static: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    dropped: list[str] = []
    for el, f in doc.joints:
        name = f.get("name") or re.sub(r"^hanim_", "", f.get("DEF", ""))
        if not name:
            continue
        if "DEF" in f:
            file_names[f["DEF"]] = name
        centers[name] = reader.fixed(el, "center", 3, [0.0, 0.0, 0.0], f.get("center"))
        rotation = reader.fixed(el, "rotation", 4, [0, 0, 1, 0], f.get("rotation"))
        translation = reader.fixed(el, "translation", 3, [0, 0, 0], f.get("translation"))
        target = names(name)
        if target is None:
            dropped.append(name)
        else:
            static.setdefault(target, (_quats_from_sfrotation(rotation[None])[0], translation))

    used: dict[tuple[str, str], _Interp] = {}
    unmatched: list[str] = []
    moving_dropped: list[str] = []
    for el in doc.interpolators:
        rotation = el.tag == "OrientationInterpolator"
        kind = "rotation" if rotation else "translation"
        label = el.attrs.get("DEF") or f"{el.tag} at line {el.line}"
        file_joint = _driven_joint(el, doc, names, file_names, kind)
        if not file_joint:
            unmatched.append(f"{label}: drives no joint {kind} that could be identified")
            continue
        keys = reader.numbers(el, "key")
        values = reader.numbers(el, "keyValue", 4 if rotation else 3)
        if len(keys) != len(values):
            raise reader.fail(el, "keyValue", f"has {len(values)} values for {len(keys)} keys")
        if np.any(np.diff(keys) < 0):
            raise reader.fail(el, "key", "keys must not decrease")
        target = names(file_joint)
        if target is None:
            dropped.append(file_joint)
            if len(keys):
                moving_dropped.append(file_joint)
        elif not rotation and target != skeleton.joint_names[0]:
            unmatched.append(f"{label}: translation of {target} (only the root translates in humocap)")
        elif not len(keys):
            unmatched.append(f"{label}: has no keys")
        elif (target, kind) in used:
            unmatched.append(f"{label}: {target} {kind} is already driven by "
                             f"{used[target, kind].el.attrs.get('DEF', 'another interpolator')}")
        else:
            used[target, kind] = _Interp(el, rotation, keys,
                                         _quats_from_sfrotation(values) if rotation else values,
                                         _cycle_interval(reader, doc, el))
    return _FileScene(doc.meta, centers, static, used, dropped, moving_dropped, unmatched)


def _file_fps(meta: dict[str, str]) -> float:
    """The frame rate humocap's exporter wrote (``humocap.fps=``), else 30."""
    try:
        fps = float(meta.get("fps", 30.0))
    except ValueError:
        return 30.0
    return fps if np.isfinite(fps) and fps > 0 else 30.0


def _key_frames(path: str, scene: _FileScene, skeleton: Skeleton,
                fps: float | None) -> tuple[HanimFile, list[str]]:
    """Stage 3: the H-Anim scene → key frames of ``skeleton`` at ``fps``, and the warnings.

    The union of the interpolators' key times (seconds) becomes key frames (one per
    frame: the nearest key time; a repeated key time also gives the value just before
    it, a frame earlier); every target joint is evaluated there by its own keys' slerp
    (or lerp), else keeps its field.  The clip's length is checked against the limits
    before anything of that length exists.
    """
    if fps is None:
        fps = _file_fps(scene.meta)
    used, meta = scene.used, scene.meta
    # the union of the key times (seconds; fractions beyond [0, 1] act at 0 or 1), with a
    # time one frame before each jump (a repeated key) for the value just before it → frames
    duration = max((i.cycle for i in used.values()), default=0.0)
    jumps = [i.keys[1:][np.diff(i.keys) == 0] * i.cycle - 1 / fps for i in used.values()]
    times = np.unique(np.concatenate([np.clip(i.keys, 0, 1) * i.cycle for i in used.values()]
                                     + [j[(j >= 0) & (j <= duration)] for j in jumps]
                                     + [np.zeros(1 if not used else 0)]))
    limit = min(MAX_FRAMES, frame_limit(len(skeleton)))
    n_frames = duration * fps + 0.5
    if not n_frames < limit:
        raise FileFormatError(path, f"the animation lasts {duration:g} s, {n_frames:.3g} frames at "
                              f"{fps:g} fps; more than {limit} frames are not read (the limit for "
                              f"{len(skeleton)} joints: MAX_FRAMES, or frames × joints × 32 bytes "
                              "≤ MAX_MOTION_BYTES)")
    n_frames = math.floor(n_frames) + 1
    try:                                                  # humocap's export: the clip's own length
        if float(meta.get("fps", "nan")) == fps:
            written = meta.get("n_frames", "0")
            if len(written) > 12:                         # no int() of a huge digit string
                raise ValueError
            n_frames = max(n_frames, min(int(written), limit))
    except ValueError:
        pass
    exact = times * fps
    frames = np.floor(exact + 0.5).astype(np.int64)
    keep = np.ones(len(times), dtype=bool)               # one key time per frame: the nearest
    for f in np.unique(frames[1:][frames[1:] == frames[:-1]]):
        same = np.flatnonzero(frames == f)
        keep[same] = False
        keep[same[np.argmin(np.abs(exact[same] - f))]] = True
    merged = tuple(float(t) for t in times[~keep])

    # every target joint at the kept key times: its own keys' slerp, else its field
    kt = times[keep]
    quats = np.tile([1.0, 0.0, 0.0, 0.0], (len(kt), len(skeleton), 1))
    translation = np.zeros((len(kt), 3))
    for name, (q, t) in scene.static.items():
        quats[:, skeleton.index(name)] = q
        if name == skeleton.joint_names[0]:
            translation[:] = t
    key_counts: dict[str, int] = {}
    for (target, _), i in used.items():
        played = replay(i.keys, i.values, np.clip(kt / i.cycle, 0.0, 1.0), i.rotation)
        if i.rotation:
            quats[:, skeleton.index(target)] = played
            key_counts[target] = len(i.keys)
        else:
            translation[:] = played
            key_counts[f"{target}.translation"] = len(i.keys)

    matched = tuple(s for s in skeleton.joint_names
                    if s in key_counts or f"{s}.translation" in key_counts)
    dropped_t = tuple(dict.fromkeys(scene.dropped))
    messages = []
    if scene.moving_dropped:
        messages.append(f"the target skeleton has no joint {', '.join(dict.fromkeys(scene.moving_dropped))}; "
                        "their animation is dropped")
    if scene.unmatched:
        messages.append("interpolators not used: " + "; ".join(scene.unmatched))
    if len({i.cycle for i in used.values()}) > 1:
        messages.append("the interpolators run on clocks of different cycleIntervals "
                        f"({', '.join(sorted({f'{i.cycle:g} s' for i in used.values()}))}); each "
                        "holds its last value after its own cycle")
    if merged:
        messages.append(f"{len(merged)} key time(s) fall on the frame of another at {fps:g} fps and "
                        "are dropped; use a higher fps to keep every key")
    notes = (f"imported from {Path(path).name}: {len(matched)} joints animated "
             f"({', '.join(matched) or 'none'})"
             + (f"; dropped {', '.join(dropped_t)}" if dropped_t else ""))
    out = KeyframeSet(skeleton, fps, n_frames, notes=notes)
    for k, f in enumerate(frames[keep]):
        out.set(int(f), Pose(skeleton.offsets[0] + translation[k], quats[k]))
    info = HanimImportInfo(matched, dropped_t, tuple(scene.unmatched), key_counts, float(duration),
                           float(fps), times, frames, float(np.max(np.abs(exact - frames))),
                           merged, scene.centers)
    return HanimFile(out, info), messages
