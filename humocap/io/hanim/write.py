"""The writer: an H-Anim humanoid and its animation as X3D 3.3 XML or VRML97.

Conventions are those of :mod:`humocap.io.hanim` (the H-Anim frame is humocap's world,
Joint centres are rest positions in the humanoid's frame, rotations are local).

:func:`save_x3d` writes **X3D 3.3** XML (Immersive profile + the ``H-Anim`` component,
level 1: ``HAnimHumanoid`` / ``HAnimJoint`` / ``HAnimSegment`` / ``HAnimSite``) — X3D 3.3
rather than 4.0 because its H-Anim component (ISO/IEC 19774:2006) has the H-Anim 1.1 joint
names and semantics humocap uses (HAnim 2.0 in X3D 4.0 renames joints, e.g. ``l_ankle`` to
``l_talocrural``) and more browsers read it.  :func:`save_vrml` writes VRML97 with the
**H-Anim 1.1 PROTOs** ``Humanoid``, ``Joint``, ``Segment`` and ``Site`` declared in the file
(:data:`VRML_PROTOS`).  Both serialise one scene description, so they hold the same nodes:

* the humanoid (``name "humocap"``, ``version "1.1"``): the Joint tree with each joint's
  Segment; a segment is drawn as the skeleton's capsule (a Transform holding a Cylinder and
  two end Spheres; a Sphere when shorter than its diameter; nothing for radius 0); leaf
  segments carry a Site ``<segment>_tip`` at their end; the humanoid's ``joints``,
  ``segments`` and ``sites`` USE lists;
* a ``Viewpoint`` in front (on +Z, looking at the body), ``WorldInfo`` whose ``info`` says
  ``humocap.fps=``, ``humocap.n_frames=`` (read back by :func:`load_x3d`);
* animation, when a Motion or KeyframeSet is given: a looping ``TimeSensor``
  (``cycleInterval`` = the clip's duration), an ``OrientationInterpolator`` per joint and a
  ``PositionInterpolator`` per translating joint, with their ROUTEs.  From key frames the
  WorldInfo also lists them (``humocap.key_frames=``), so that keys added for the replay
  can be told apart.

From a :class:`~humocap.Motion` every frame is a key.  From a
:class:`~humocap.KeyframeSet` the **key frames** are written, as animators keep them: every
joint gets every key frame, and intermediate keys only where that joint needs them, so that
the file replays humocap's interpolation by ``method`` (X3D interpolates orientations by
slerp on the shortest arc, positions linearly):

* with ``"slerp"`` (the default) the keys replay exactly, except where two consecutive keys
  of a joint are 179° or more apart, where the shortest arc is ambiguous (a browser's
  float32 may go either way): there the key from humocap's own interpolation half-way is
  inserted (at a frame, or half a frame for adjacent keys), repeatedly until every arc is
  under 179°.  humocap's slerp also takes the short way when the entered Euler angles dial
  more than half a turn (``KeyframeSet.check()`` kind ``"over_half_turn"``), so the file
  does too;
* with another method (``"euler"`` follows dialled turns beyond 180°; ``"spline"``,
  ``"nlerp"``, ``"axis_angle"``) keys are added, per joint, at the frames where the
  written slerp strays most from humocap's curve, until it is within ``angle_tolerance``
  at every frame (and the root within ``position_tolerance``; linear except for
  ``"spline"``), plus the 179° rule.

Both serialisers walk the scene with an explicit stack (no recursion), so a chain of
joints of any depth is written (indentation stops growing at 64 levels).
"""

from __future__ import annotations

import math
import os
import re
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import NamedTuple
from xml.sax.saxutils import escape

import numpy as np

from ... import _quat
from ..._version import __version__
from ...errors import HumocapError
from ...interpolation import METHODS
from ...motion import KeyframeSet, Motion
from ...rotations import axis_angle_from_quat
from ...skeleton import Skeleton, forward_kinematics
from ..files import atomic_write_text
from .names import HANIM_VERSION, VRML_PROTOS, X3D_VERSION, replay

__all__ = ["MAX_ARC", "save_vrml", "save_x3d"]

#: Consecutive keys of a joint this far apart get a key in between (see the module doc).
MAX_ARC = math.radians(179.0)


# ============================================================================ scene description
@dataclass(eq=False)
class _Node:
    """One node of the scene, format-neutral: X3D field names, H-Anim nodes by their
    VRML PROTO names (Humanoid, Joint, Segment, Site).  The scene is a DAG: a node met a
    second time is written as ``USE`` of its DEF by both serialisers."""

    type: str
    DEF: str | None = None
    fields: list[tuple[str, str, object]] = field(default_factory=list)  # (name, type, value)
    nodes: list[tuple[str, list[_Node]]] = field(default_factory=list)  # (field, children)


class _Scene(NamedTuple):
    title: str
    info: list[str]
    nodes: list[_Node]
    routes: list[tuple[str, str, str, str]]  # from DEF, field, to DEF, field


class _Track(NamedTuple):
    """Keys of one joint: times in frames (K,) and values (K, 4) quats or (K, 3) vectors."""

    times: np.ndarray
    values: np.ndarray


class _Animation(NamedTuple):
    span: int                        # the clip lasts `span` frames: fraction = frame / span
    fps: float
    rotations: dict[int, _Track]     # joint index -> track
    translations: dict[int, _Track]  # joint index -> track (of translation, not position)
    info: list[str]


class _Defs:
    """Unique DEF names that are identifiers in both encodings."""

    def __init__(self):
        self.used: set[str] = set()

    def __call__(self, name: str) -> str:
        base = re.sub(r"\W", "_", name, flags=re.ASCII) or "node"
        if base[0].isdigit():
            base = "_" + base
        out, k = base, 2
        while out in self.used:
            out, k = f"{base}_{k}", k + 1
        self.used.add(out)
        return out


def _check_text(what: str, text: str) -> str:
    if any(ord(c) < 32 or ord(c) == 127 for c in text):
        raise HumocapError(f"{what}: {text!r} contains a control character and cannot be written")
    return text


def _align_y(d: np.ndarray) -> np.ndarray:
    """Axis-angle (4,) turning +Y onto the unit vector ``d``."""
    axis = np.array([d[2], 0.0, -d[0]])            # Y × d
    s, c = np.linalg.norm(axis), d[1]
    if s < 1e-12:
        return np.array([1.0, 0.0, 0.0, 0.0 if c > 0 else np.pi])
    return np.concatenate([axis / s, [math.atan2(s, c)]])


def _segment_shape(a: np.ndarray, b: np.ndarray, r: float, skin: _Node) -> _Node | None:
    """The skeleton's capsule from a to b (rest, humanoid frame) with radius r."""
    length = float(np.linalg.norm(b - a))
    if r <= 0:
        return None

    def shape(geometry: _Node) -> _Node:
        return _Node("Shape", nodes=[("appearance", [skin]), ("geometry", [geometry])])

    def sphere() -> _Node:
        return _Node("Sphere", fields=[("radius", "SFFloat", r)])

    core = length - 2 * r
    if core <= 1e-9:
        parts = [shape(sphere())]
    else:
        cylinder = _Node("Cylinder", fields=[("radius", "SFFloat", r), ("height", "SFFloat", core),
                                             ("top", "SFBool", False), ("bottom", "SFBool", False)])
        parts = [shape(cylinder)] + [
            _Node("Transform", fields=[("translation", "SFVec3f", np.array([0.0, y, 0.0]))],
                  nodes=[("children", [shape(sphere())])])
            for y in (core / 2, -core / 2)]
    fields = [("translation", "SFVec3f", (a + b) / 2)]
    if length > 0:
        fields.append(("rotation", "SFRotation", _align_y((b - a) / length)))
    return _Node("Transform", fields=fields, nodes=[("children", parts)])


def _scene(skeleton: Skeleton, anim: _Animation | None, title: str) -> _Scene:
    """The whole file as one format-neutral description."""
    n = len(skeleton)
    names = [_check_text("skeleton: joint name", s) for s in skeleton.joint_names]
    rest, _ = forward_kinematics(skeleton, skeleton.offsets[0], np.tile([1.0, 0, 0, 0], (n, 1)))
    defs = _Defs()
    joint_defs = [defs("hanim_" + s) for s in names]
    skin = _Node("Appearance", DEF=defs("humocap_skin"), nodes=[("material", [_Node(
        "Material", fields=[("diffuseColor", "SFColor", np.array([0.85, 0.62, 0.5]))])])])
    joints, segments, sites = [], [], []
    children: dict[int, list[int]] = {}
    for j in range(1, n):
        children.setdefault(int(skeleton.parents[j]), []).append(j)
    for j in range(n):
        joints.append(_Node("Joint", DEF=joint_defs[j], fields=[
            ("name", "SFString", names[j]), ("center", "SFVec3f", rest[j])]))
        a = rest[j] + skeleton.segment_starts[j]
        b = rest[j] + skeleton.segment_ends[j]
        seg_name = _check_text("skeleton: segment name", skeleton.segment_names[j]) or names[j]
        content = []
        shape = _segment_shape(a, b, float(skeleton.segment_radii[j]), skin)
        if shape is not None:
            content.append(shape)
        if j not in children and np.linalg.norm(b - a) > 0:
            site = _Node("Site", DEF=defs(f"hanim_{seg_name}_tip"), fields=[
                ("name", "SFString", f"{seg_name}_tip"), ("translation", "SFVec3f", b)])
            sites.append(site)
            content.append(site)
        if content:
            segments.append(_Node("Segment", DEF=defs("hanim_" + seg_name),
                                  fields=[("name", "SFString", seg_name)],
                                  nodes=[("children", content)]))
            joints[j].nodes.append(("children", [segments[-1]]))
    for j, kids in children.items():               # after the joint's own segment
        own = joints[j].nodes[0][1] if joints[j].nodes else []
        joints[j].nodes = [("children", own + [joints[c] for c in kids])]
    humanoid = _Node("Humanoid", DEF=defs("hanim_humanoid"), fields=[
        ("name", "SFString", "humocap"), ("version", "SFString", HANIM_VERSION),
        ("info", "MFString", [f"authorName=humocap {__version__}",
                              f"humanoidVersion=humocap skeleton, {n} joints, {skeleton.height:.3f} m"])],
        nodes=[("skeleton", [joints[0]]), ("joints", joints), ("segments", segments),
               ("sites", sites)])
    low, high = rest.min(axis=0), rest.max(axis=0)
    size = max(float(np.max(high - low)), skeleton.height, 0.1)
    middle = (low + high) / 2
    viewpoint = _Node("Viewpoint", fields=[
        ("description", "SFString", "front"),
        ("position", "SFVec3f", np.array([middle[0], middle[1], high[2] + 1.6 * size]))])
    info = ["generator=humocap " + __version__,
            ("conventions=metres, +Y up, the humanoid faces +Z, its left is +X; Joint center = "
             "rest position in the humanoid's frame, rotation = local rotation")]
    nodes = [_Node("WorldInfo", fields=[("title", "SFString", title), ("info", "MFString", info)]),
             _Node("NavigationInfo", fields=[("type", "MFString", ["EXAMINE", "ANY"])]),
             viewpoint, humanoid]
    routes = []
    if anim is not None:
        info += anim.info
        clock = defs("humocap_clock")
        nodes.append(_Node("TimeSensor", DEF=clock, fields=[
            ("cycleInterval", "SFTime", anim.span / anim.fps), ("loop", "SFBool", True)]))
        for kind, tracks, field_, value_type in (
                ("OrientationInterpolator", anim.rotations, "rotation", "MFRotation"),
                ("PositionInterpolator", anim.translations, "translation", "MFVec3f")):
            for j, track in sorted(tracks.items()):
                values = track.values
                if value_type == "MFRotation":
                    axis, angle = axis_angle_from_quat(values)
                    values = np.concatenate([axis, angle[:, None]], axis=1)
                interp = defs(f"{names[j]}_{field_}_interpolator")
                nodes.append(_Node(kind, DEF=interp, fields=[
                    ("key", "MFFloat", track.times / anim.span), ("keyValue", value_type, values)]))
                routes += [(clock, "fraction_changed", interp, "set_fraction"),
                           (interp, "value_changed", joint_defs[j], "set_" + field_)]
    return _Scene(title, info, nodes, routes)


# ============================================================================ animation keys
def _densify(times: np.ndarray, curve: np.ndarray, tolerance: float,
             value_at: Callable[[np.ndarray], np.ndarray] | None = None) -> _Track:
    """Keys at ``times`` (frames) plus, where needed, frames of ``curve`` (humocap's value at
    every frame: quaternions (F, 4) or vectors (F, 3)) so that the browser's replay is within
    ``tolerance`` of it at every frame; for rotations also halving every arc of MAX_ARC or
    more, with ``value_at(frames)`` giving humocap's value at fractional frames."""
    rotation = curve.shape[-1] == 4
    frames = np.arange(len(curve))
    keys = np.unique(times).astype(float)
    for _ in range(64):                            # each pass adds the worst frame of each bad segment
        inside = frames[(frames > keys[0]) & (frames < keys[-1])]
        if not len(inside):
            break
        played = replay(keys, curve[keys.astype(int)], inside.astype(float), rotation)
        err = (_quat.angle(played, curve[inside]) if rotation
               else np.linalg.norm(played - curve[inside], axis=-1))
        seg = np.searchsorted(keys, inside, side="right") - 1
        bad = err > tolerance
        if not bad.any():
            break
        order = np.lexsort((-err[bad], seg[bad]))   # per segment, the worst frame first
        _, first = np.unique(seg[bad][order], return_index=True)
        keys = np.union1d(keys, inside[bad][order][first])
    values = curve[keys.astype(int)]
    if rotation and value_at is not None:
        for _ in range(64):
            arcs = _quat.angle(values[:-1], values[1:])
            wide = np.flatnonzero(arcs >= MAX_ARC)
            if not len(wide):
                break
            a, b = keys[wide], keys[wide + 1]
            mid = np.where(b - a >= 2, np.floor((a + b) / 2), (a + b) / 2)
            keys = np.concatenate([keys, mid])
            values = np.concatenate([values, value_at(mid)])
            order = np.argsort(keys, kind="stable")
            keys, values = keys[order], values[order]
    return _Track(keys, values)


def _from_keys(skeleton: Skeleton, keys: KeyframeSet, method: str, angle_tolerance: float,
               position_tolerance: float) -> _Animation:
    if method not in METHODS:
        raise HumocapError(f"method: expected one of {', '.join(METHODS)}, got {method!r}")
    if len(keys) == 0:
        raise HumocapError("keys: this KeyframeSet has no keys to export")
    motion = keys.interpolate(method)
    frames = np.array(keys.frames, dtype=float)
    # humocap's slerp replays exactly: tolerance only guards the float noise there
    tol = max(angle_tolerance, 1e-9) if method != "slerp" else 1e-9
    rotations = {j: _densify(frames, motion.rotations[:, j], tol,
                             lambda t, j=j: keys.interpolate(method, frames=t).rotations[:, j])
                 for j in range(len(skeleton))}
    translation = motion.root_positions - skeleton.offsets[0]
    noise = 1e-12 * max(1.0, float(np.abs(translation).max()))   # float noise of the linear replay
    ptol = max(position_tolerance, noise) if method == "spline" else noise
    root = _densify(frames, translation, ptol)
    info = [f"humocap.fps={keys.fps!r}", f"humocap.n_frames={keys.n_frames}",
            "humocap.source=key frames", f"humocap.method={method}",
            "humocap.key_frames=" + " ".join(str(f) for f in keys.frames)]
    return _Animation(max(keys.n_frames - 1, 1), keys.fps, rotations, {0: root}, info)


def _from_motion(skeleton: Skeleton, motion: Motion) -> _Animation:
    motion.check_uniform("an H-Anim animation of a motion")
    n = len(motion)
    frames = np.arange(n, dtype=float)
    rot = motion.rotations

    def halfway(j: int):
        def value_at(t: np.ndarray) -> np.ndarray:        # slerp between the two frames
            a = np.clip(np.floor(t).astype(int), 0, n - 1)
            b = np.minimum(a + 1, n - 1)
            q0 = rot[a, j]
            return _quat.slerp(q0, _quat.shortest(q0, rot[b, j]), t - a)
        return value_at

    rotations = {j: _densify(frames, rot[:, j], np.inf, halfway(j)) for j in range(len(skeleton))}
    translations = {0: _Track(frames, motion.root_positions - skeleton.offsets[0])}
    if motion.offsets is not None:
        moved = motion.offsets - skeleton.offsets
        for j in np.flatnonzero(np.any(moved[:, 1:] != 0, axis=(0, 2))) + 1:
            translations[int(j)] = _Track(frames, moved[:, j])
    info = [f"humocap.fps={motion.fps!r}", f"humocap.n_frames={n}", "humocap.source=motion"]
    return _Animation(max(n - 1, 1), motion.fps, rotations, translations, info)


def _animation(skeleton, motion, keys, method, angle_tolerance, position_tolerance) -> _Animation | None:
    if not isinstance(skeleton, Skeleton):
        raise HumocapError(f"skeleton: expected a humocap Skeleton, got {type(skeleton).__name__}")
    if motion is not None and keys is not None:
        raise HumocapError("give either motion= (every frame) or keys= (the key frames), not both")
    if motion is not None and not isinstance(motion, Motion):
        raise HumocapError(f"motion: expected a humocap Motion, got {type(motion).__name__} "
                           "(key frames go in keys=)")
    if keys is not None and not isinstance(keys, KeyframeSet):
        raise HumocapError(f"keys: expected a humocap KeyframeSet, got {type(keys).__name__}")
    source = motion if motion is not None else keys
    if source is None:
        return None
    theirs = source.skeleton
    if theirs.joint_names != skeleton.joint_names or not np.array_equal(theirs.parents, skeleton.parents):
        raise HumocapError("skeleton: its joints (names and parents) differ from those of the "
                           f"{type(source).__name__}'s skeleton")
    for name, tol in (("angle_tolerance", angle_tolerance), ("position_tolerance", position_tolerance)):
        if not np.isfinite(tol) or tol <= 0:
            raise HumocapError(f"{name}: expected a positive number, got {tol!r}")
    if isinstance(source, Motion):
        if len(source) == 0:
            raise HumocapError("motion: has no frames to export")
        return _from_motion(skeleton, source)
    return _from_keys(skeleton, source, method, angle_tolerance, position_tolerance)


# ============================================================================ serialisers
def _numbers(values) -> str:
    a = np.asarray(values, dtype=float) + 0.0          # + 0.0: no negative zeros
    if a.ndim < 2:
        return " ".join(map(repr, a.ravel().tolist()))
    return ", ".join(" ".join(map(repr, row)) for row in a.reshape(len(a), -1).tolist())


def _vrml_string(s: str) -> str:
    return '"' + s.replace("\\", "\\\\").replace('"', '\\"') + '"'


class _Dialect(NamedTuple):
    node_types: dict[str, str]
    field_names: dict[tuple[str, str], str]
    true: str
    false: str


_X3D = _Dialect({"Humanoid": "HAnimHumanoid", "Joint": "HAnimJoint", "Segment": "HAnimSegment",
                 "Site": "HAnimSite"}, {}, "true", "false")
_VRML = _Dialect({}, {("Humanoid", "skeleton"): "humanoidBody"}, "TRUE", "FALSE")
_SFNODE_FIELDS = {"appearance", "material", "geometry"}   # the rest are MFNode fields
#: Indentation stops growing at this depth (a deep chain would otherwise grow quadratically).
_MAX_INDENT = 64
_DEFAULT_CONTAINER = {"Appearance": "appearance", "Material": "material", "Sphere": "geometry",
                      "Cylinder": "geometry"}


def _value(dialect: _Dialect, kind: str, value) -> str:
    if kind == "SFBool":
        return dialect.true if value else dialect.false
    if kind == "SFString":
        return value if dialect is _X3D else _vrml_string(value)
    if kind == "MFString":
        quoted = " ".join(_vrml_string(s) for s in value)
        return quoted if dialect is _X3D else f"[ {quoted} ]"
    text = _numbers(value)
    return f"[ {text} ]" if kind.startswith("MF") and dialect is _VRML else text


def _x3d_text(scene: _Scene) -> str:
    out = ["<?xml version='1.0' encoding='UTF-8'?>",
           (f'<!DOCTYPE X3D PUBLIC "ISO//Web3D//DTD X3D {X3D_VERSION}//EN" '
            f'"https://www.web3d.org/specifications/x3d-{X3D_VERSION}.dtd">'),
           (f"<X3D profile='Immersive' version='{X3D_VERSION}' "
            "xmlns:xsd='http://www.w3.org/2001/XMLSchema-instance' "
            f"xsd:noNamespaceSchemaLocation='https://www.web3d.org/specifications/x3d-{X3D_VERSION}.xsd'>"),
           "  <head>", "    <component level='1' name='H-Anim'/>"]
    def attr(s):
        return escape(s, {"'": "&apos;", "\n": "&#10;"})
    out += [f"    <meta content='{attr(c)}' name='{n}'/>"
            for n, c in (("title", scene.title), ("generator", f"humocap {__version__}"))]
    out += ["  </head>", "  <Scene>"]
    seen: set[int] = set()
    # an explicit stack (a chain of any depth): an element to open, or a closing tag
    stack: list[tuple[_Node, str, int] | str] = [(node, "children", 2)
                                                  for node in reversed(scene.nodes)]
    while stack:
        item = stack.pop()
        if isinstance(item, str):
            out.append(item)
            continue
        node, container, depth = item
        pad = "  " * min(depth, _MAX_INDENT)
        tag = _X3D.node_types.get(node.type, node.type)
        use = id(node) in seen
        seen.add(id(node))
        parts = [tag] + ([f"{'USE' if use else 'DEF'}='{node.DEF}'"] if node.DEF else [])
        if container != _DEFAULT_CONTAINER.get(node.type, "children"):
            parts.append(f"containerField='{container}'")
        if use:
            out.append(f"{pad}<{' '.join(parts)}/>")
            continue
        parts += [f"{name}='{attr(_value(_X3D, kind, v))}'" for name, kind, v in node.fields]
        if not node.nodes:
            out.append(f"{pad}<{' '.join(parts)}/>")
            continue
        out.append(f"{pad}<{' '.join(parts)}>")
        stack.append(f"{pad}</{tag}>")
        stack.extend(reversed([(child, f, depth + 1) for f, nodes in node.nodes for child in nodes]))
    out += [f"    <ROUTE fromNode='{a}' fromField='{b}' toNode='{c}' toField='{d}'/>"
            for a, b, c, d in scene.routes]
    out += ["  </Scene>", "</X3D>", ""]
    return "\n".join(out)


def _vrml_text(scene: _Scene) -> str:
    out = ["#VRML V2.0 utf8", f"# {scene.title}",
           f"# written by humocap {__version__}: H-Anim {HANIM_VERSION} humanoid", "", VRML_PROTOS]

    seen: set[int] = set()
    # an explicit stack (a chain of any depth): a line, or (node, depth, text before its
    # first line); a node's other lines are indented by its depth
    stack: list[tuple[_Node, int, str] | str] = [(node, 0, "") for node in reversed(scene.nodes)]
    while stack:
        item = stack.pop()
        if isinstance(item, str):
            out.append(item)
            continue
        node, depth, prefix = item
        pad = "  " * min(depth, _MAX_INDENT)
        if id(node) in seen:
            out.append(f"{prefix}USE {node.DEF}")
            continue
        seen.add(id(node))
        out.append(prefix + (f"DEF {node.DEF} " if node.DEF else "") + node.type + " {")
        out += [f"{pad}  {name} {_value(_VRML, kind, v)}" for name, kind, v in node.fields]
        todo: list[tuple[_Node, int, str] | str] = []
        for f, nodes in node.nodes:
            name = _VRML.field_names.get((node.type, f), f)
            if f in _SFNODE_FIELDS:
                todo.append((nodes[0], depth + 1, f"{pad}  {name} "))
                continue
            todo.append(f"{pad}  {name} [")
            todo += [(child, depth + 2, f"{pad}    ") for child in nodes]
            todo.append(f"{pad}  ]")
        todo.append(pad + "}")
        stack.extend(reversed(todo))
    out += [f"ROUTE {a}.{b} TO {c}.{d}" for a, b, c, d in scene.routes]
    return "\n".join(out) + "\n"


def _save(path, text_of, skeleton, motion, keys, method, angle_tolerance, position_tolerance) -> None:
    anim = _animation(skeleton, motion, keys, method, angle_tolerance, position_tolerance)
    title = _check_text("path", Path(path).name)
    atomic_write_text(path, text_of(_scene(skeleton, anim, title)))


def save_x3d(path: str | os.PathLike, skeleton: Skeleton, motion: Motion | None = None, *,
             keys: KeyframeSet | None = None, method: str = "slerp",
             angle_tolerance: float = 1e-3, position_tolerance: float = 1e-4) -> None:
    """Write the humanoid, and its animation, as an X3D 3.3 XML file (atomically).

    Parameters
    ----------
    path : str or os.PathLike
        Usually ``*.x3d``.
    skeleton : Skeleton
        The body written (joint centres, segment capsules); it must have the joints (names
        and parents) of the motion's or keys' skeleton, its proportions may differ.
    motion : Motion, optional
        Every frame becomes a key.
    keys : KeyframeSet, optional
        The key frames are written (sparse), with intermediate keys per joint only where
        the file would otherwise not replay humocap's ``method`` (see the module
        documentation).  Give ``motion`` or ``keys`` or neither (the humanoid only).
    method : {"slerp", "euler", "axis_angle", "nlerp", "spline"}
        The interpolation of ``keys`` the file replays.
    angle_tolerance : float
        Radians; for methods other than slerp, the largest difference allowed at a frame
        between the file's slerp and humocap's interpolation.
    position_tolerance : float
        Metres; the same for the root translation with ``"spline"``.

    Raises
    ------
    HumocapError
        Bad arguments: both or wrong types of ``motion``/``keys``, a skeleton with other
        joints, names with control characters.

    Examples
    --------
    >>> from humocap import KeyframeSet, Pose
    >>> sk = Skeleton.humanoid()
    >>> keys = KeyframeSet(sk, 25, 50)
    >>> keys.set(0, Pose.rest(sk))
    >>> keys.set(49, Pose.rest(sk).with_joint(sk, "l_elbow", [-90, 0, 0], degrees=True))
    >>> save_x3d("walk.x3d", sk, keys=keys)
    >>> "HAnimHumanoid" in open("walk.x3d").read()
    True
    """
    _save(path, _x3d_text, skeleton, motion, keys, method, angle_tolerance, position_tolerance)


def save_vrml(path: str | os.PathLike, skeleton: Skeleton, motion: Motion | None = None, *,
              keys: KeyframeSet | None = None, method: str = "slerp",
              angle_tolerance: float = 1e-3, position_tolerance: float = 1e-4) -> None:
    """Write the humanoid, and its animation, as VRML97 with the H-Anim 1.1 PROTOs.

    Same arguments and the same scene as :func:`save_x3d` (``Humanoid``, ``Joint``,
    ``Segment`` and ``Site`` are the PROTOs of :data:`VRML_PROTOS`, declared in the file;
    the humanoid's tree is its ``humanoidBody``); usually ``*.wrl``.
    """
    _save(path, _vrml_text, skeleton, motion, keys, method, angle_tolerance, position_tolerance)
