"""Retargeting: put a motion of another skeleton onto the H-Anim humanoid.

:func:`retarget` drives :meth:`Skeleton.humanoid` (or a resized copy) with a motion
recorded on another skeleton, e.g. a BVH file read by :func:`humocap.io.bvh.load`;
:func:`keys_from_motion` turns any motion into a :class:`~humocap.motion.KeyframeSet`,
so that a posing session can start from real motion.

Conventions
-----------
As everywhere in humocap (see :mod:`humocap.rotations` and :mod:`humocap.skeleton`):
metres, **+Y up**, quaternions (w, x, y, z), local joint rotations, identity in the rest
pose.  The source motion must be Y-up (read Z-up BVH files with ``up_axis="z"``); it may
face any way and its rest pose may differ from the humanoid's (T-pose, A-pose, splayed
legs): only its world-space bone directions are used.  The retargeted humanoid moves in
the source's world, so a clip that faces +X makes a humanoid that faces +X.

Mapping
-------
A mapping is a dict from the humanoid's joint names to source joint names.  The end of
a humanoid segment that has no child joint (``l_ankle`` and ``r_ankle``: the feet,
``l_wrist`` and ``r_wrist``: the hands, ``skullbase``: the head) is keyed
``"<joint>_end"`` (e.g. ``"l_ankle_end": "LeftToe"``); without that key the source
joint's own segment end (its BVH End Site, or else its first child) is used.  A source
bone may skip source joints (``"l_shoulder": "LeftArm", "l_elbow": "LeftForeArm"``
skips nothing; ``"vl5": "Chest", "skullbase": "Head"`` spans the upper chest and the
neck).  :func:`guess_mapping` knows four families of names (:data:`FAMILIES`):

===========  ==========================================================================
``cmu``      CMU BVH conversions as in the CMU files shipped by bvh11 and
             AnimatedDrawings: Hips, LHipJoint, LeftHip, LeftKnee, LeftAnkle, LeftToe,
             lowerback, Chest, Chest2, lowerneck, Neck, Head, LeftCollar, LeftShoulder
             (the upper arm), LeftElbow, LeftWrist, lhand, LFingers
``cgspeed``  the "MotionBuilder-friendly" CMU conversion (T-pose): Hips, LHipJoint,
             LeftUpLeg, LeftLeg, LeftFoot, LeftToeBase, LowerBack, Spine, Spine1, Neck,
             Neck1, Head, LeftShoulder (the clavicle), LeftArm, LeftForeArm, LeftHand,
             LeftFingerBase, LeftHandIndex1
``mixamo``   Mixamo rigs, with or without the ``mixamorig:`` prefix: Hips, Spine,
             Spine1, Spine2, Neck, Head, HeadTop_End, LeftShoulder, LeftArm,
             LeftForeArm, LeftHand, LeftHandMiddle1, LeftUpLeg, LeftLeg, LeftFoot,
             LeftToeBase (also the FAIR/AnimatedDrawings variant with Spine3 and
             LeftHandEnd)
``asf``      CMU ASF/AMC bone names: root (or pelvis), lowerback, upperback, thorax,
             lowerneck, upperneck, head, lclavicle, lhumerus, lradius, lwrist, lhand,
             lfingers, lfemur, ltibia, lfoot, ltoes
===========  ==========================================================================

Names are matched ignoring case and any ``namespace:`` prefix.  Where a family offers
several candidates for a humanoid joint, the first one present is taken, skipping
candidates that sit (in the rest pose) within 1 mm of the start of their bone, since a
zero-length bone has no direction (CMU's ``lowerback`` sits on ``Hips``, so ``vl5``
maps to ``Chest``).

Method
------
For every humanoid joint, parents first, its world rotation ``A`` is solved so that its
**bone** points exactly along the source's corresponding bone (2 DOF), and its **twist**
about the bone is taken from a reference direction (the 3rd DOF); the local rotation is
then ``A_parent^T A``.  All frames are solved at once (one loop over the 16 joints).

==============  ======================  =============================================
joint           bone (matched exactly)  twist taken from
==============  ======================  =============================================
HumanoidRoot    root → vl5 (the spine)  the hip line r_hip → l_hip
sacroiliac      r_hip → l_hip           the spine root → vl5
l/r_hip         hip → knee              the knee's bend plane: the shank swings back
l/r_knee        knee → ankle            the source shank's own twist (its forward)
l/r_ankle       ankle → ankle_end       the source foot's own twist (its up)
vl5             vl5 → skullbase         the shoulder line r_shoulder → l_shoulder
skullbase       skullbase → its end     the source head's own twist (its forward)
l/r_shoulder    shoulder → elbow        the elbow's bend plane: the forearm swings
                                        forward
l/r_elbow       elbow → wrist           the source forearm's own twist (its forward)
l/r_wrist       wrist → wrist_end       the source hand's own twist (its forward)
==============  ======================  =============================================

* **A joint's own twist** is the source joint's world orientation carried over with
  the rest-pose alignment of the two bodies (the rotation taking the humanoid's left,
  up and forward to the source's rest-pose left (from its hip and shoulder lines), up
  (+Y) and forward), then swung by the smallest rotation onto the bone direction.
* **A reference line** (hip line, shoulder line, spine, bend plane) gives the twist
  once it is at least 20° away from the bone; below 5° (a straight knee or elbow,
  whose bend plane is undefined) the joint's own twist is used, blended smoothly in
  between.  The line's side is chosen to agree with the joint's own twist, so a
  slightly hyper-extended knee or elbow bends backwards rather than turning the limb
  half a turn.  With the bend planes the humanoid's knees and elbows bend about their
  own hinge (x) axis, as their sliders expect: the lower bone stays in the upper
  bone's y-z plane.
* **No bone**: a mapped joint whose bone is missing (its child unmapped, or a segment
  end shorter than 1 mm, e.g. the hands and head of the cartwheel clip, whose BVH has
  no End Sites) takes the source joint's world orientation, rest-aligned as above.
  An unmapped joint keeps its rest rotation relative to its parent.

Rest poses that differ in construction rather than posture are matched too: a source
whose spine leans back in its rest pose (ASF ``upperback`` sits behind the pelvis)
gives the humanoid's root a constant pitch that vl5 takes back, and a source foot bone
(ankle → ball of the foot) steeper than the humanoid's (ankle → toe tip, 10° down)
points the humanoid's toes down by the difference.

Root translation: the source root's world trajectory, multiplied by
``target_height / source_height`` when ``scale_root`` (the height of the root above the
feet with straight legs: root-to-hip drop + thigh + shank + ankle-to-foot-end drop, in
the rest pose, averaged over both legs), so that a standing source puts the humanoid's
feet on the floor and strides scale with leg length.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from .errors import HumocapError
from .motion import KeyframeSet, Motion
from .rotations import make_continuous, quat_from_matrix
from .skeleton import HUMANOID_JOINTS, Skeleton, forward_kinematics

__all__ = ["retarget", "guess_mapping", "guess_family", "keys_from_motion", "FAMILIES",
           "END_SUFFIX"]

#: Suffix of the mapping key for the end of a humanoid segment with no child joint.
END_SUFFIX = "_end"

#: Bone-to-reference angles (radians) between which the twist passes from the joint's
#: own twist (below the first) to the reference line (above the second).
_LINE_MIN, _LINE_FULL = np.radians(5.0), np.radians(20.0)
_COINCIDENT = 1e-3       # metres: closer source joints make no bone
_EPS = 1e-9


# ============================================================================ the rules
@dataclass(frozen=True)
class _Rule:
    """How one humanoid joint is solved (names are humanoid joints or ``<leaf>_end``).

    ``bone`` is matched exactly; ``line`` sets the twist; ``ref`` is the humanoid's
    rest-pose reference direction for the twist: the rest line's direction when it is
    ``None``, else given (where the rest line lies along the bone, or there is no line).
    """

    bone: tuple[str, str]
    line: tuple[str, str] | None = None
    ref: tuple[float, float, float] | None = None


_BACK, _FORWARD, _UP = (0.0, 0.0, -1.0), (0.0, 0.0, 1.0), (0.0, 1.0, 0.0)

_MIDLINE_AND_LEFT_RULES = {
    "HumanoidRoot": _Rule(("HumanoidRoot", "vl5"), ("r_hip", "l_hip")),
    "sacroiliac": _Rule(("r_hip", "l_hip"), ("HumanoidRoot", "vl5")),
    "l_hip": _Rule(("l_hip", "l_knee"), ("l_knee", "l_ankle"), _BACK),
    "l_knee": _Rule(("l_knee", "l_ankle"), None, _FORWARD),
    "l_ankle": _Rule(("l_ankle", "l_ankle_end"), None, _UP),
    "vl5": _Rule(("vl5", "skullbase"), ("r_shoulder", "l_shoulder")),
    "skullbase": _Rule(("skullbase", "skullbase_end"), None, _FORWARD),
    "l_shoulder": _Rule(("l_shoulder", "l_elbow"), ("l_elbow", "l_wrist"), _FORWARD),
    "l_elbow": _Rule(("l_elbow", "l_wrist"), None, _FORWARD),
    "l_wrist": _Rule(("l_wrist", "l_wrist_end"), None, _FORWARD),
}


def _mirror_target(name: str) -> str:
    return ("r_" + name[2:]) if name.startswith("l_") else name


def _mirrored_rules(rules: dict[str, _Rule]) -> dict[str, _Rule]:
    out = dict(rules)
    for name, rule in rules.items():
        if name.startswith("l_"):  # mirroring in x keeps the (0, y, z) references
            out[_mirror_target(name)] = _Rule(
                tuple(map(_mirror_target, rule.bone)),
                None if rule.line is None else tuple(map(_mirror_target, rule.line)), rule.ref)
    return out


_RULES = _mirrored_rules(_MIDLINE_AND_LEFT_RULES)
_TARGET_NAMES = tuple(name for name, _ in HUMANOID_JOINTS)
_LEAVES = ("l_ankle", "r_ankle", "skullbase", "l_wrist", "r_wrist")
#: mapping keys in solving order: each joint, then the end of its segment if it is a leaf
_KEYS = tuple(k for name in _TARGET_NAMES
              for k in ((name, name + END_SUFFIX) if name in _LEAVES else (name,)))
#: the start of the bone that ends at a key (for skipping coincident candidates)
_BONE_START = {rule.bone[1]: rule.bone[0] for rule in _RULES.values()}


# ============================================================================ families
def _mirror_source(name: str) -> str:
    """Right-side source name from a left-side one (LeftArm, LFingers, lfemur)."""
    for left, right in (("Left", "Right"), ("left", "right")):
        if left in name:
            return name.replace(left, right)
    return {"l": "r", "L": "R"}[name[0]] + name[1:]


@dataclass(frozen=True)
class _Family:
    """Candidate source names per mapping key; names and a ``namespace:`` prefix typical
    of the family (each present one counts when families tie)."""

    name: str
    candidates: dict[str, tuple[str, ...]]
    marks: tuple[str, ...]
    prefix: str = ""


def _family(name: str, table: dict[str, tuple[str, ...]], marks: tuple[str, ...],
            prefix: str = "") -> _Family:
    full = dict(table)
    for key, names in table.items():
        if key.startswith("l_"):
            full[_mirror_target(key)] = tuple(map(_mirror_source, names))
    return _Family(name, {k: full[k] for k in _KEYS if k in full}, marks, prefix)


_HIPS = {"HumanoidRoot": ("Hips",), "sacroiliac": ("Hips",)}
_UPLEG = {"l_hip": ("LeftUpLeg",), "l_knee": ("LeftLeg",), "l_ankle": ("LeftFoot",),
          "l_ankle_end": ("LeftToeBase",)}
_ARM = {"l_shoulder": ("LeftArm",), "l_elbow": ("LeftForeArm",), "l_wrist": ("LeftHand",)}

_FAMILIES = (
    _family("cmu", {
        **_HIPS, "l_hip": ("LeftHip",), "l_knee": ("LeftKnee",), "l_ankle": ("LeftAnkle",),
        "l_ankle_end": ("LeftToe",), "vl5": ("Chest", "Chest2"), "skullbase": ("Head",),
        "l_shoulder": ("LeftShoulder",), "l_elbow": ("LeftElbow",), "l_wrist": ("LeftWrist",),
        "l_wrist_end": ("LFingers", "lhand"),
    }, ("LHipJoint", "lowerback", "Chest2", "lowerneck", "LeftCollar", "LFingers")),
    _family("cgspeed", {
        **_HIPS, **_UPLEG, "vl5": ("Spine", "Spine1"), "skullbase": ("Head",), **_ARM,
        "l_wrist_end": ("LeftHandIndex1", "LeftFingerBase"),
    }, ("LHipJoint", "LowerBack", "Neck1", "LeftFingerBase")),
    _family("mixamo", {
        **_HIPS, **_UPLEG, "vl5": ("Spine1", "Spine"), "skullbase": ("Head",),
        "skullbase_end": ("HeadTop_End",), **_ARM,
        "l_wrist_end": ("LeftHandMiddle1", "LeftHandEnd", "LeftHandIndex1"),
    }, ("Spine2", "HeadTop_End", "LeftToe_End", "LeftHandMiddle1", "LeftHandEnd"), "mixamorig"),
    _family("asf", {
        "HumanoidRoot": ("root", "pelvis", "hips"), "sacroiliac": ("root", "pelvis", "hips"),
        "l_hip": ("lfemur",), "l_knee": ("ltibia",), "l_ankle": ("lfoot",),
        "l_ankle_end": ("ltoes",), "vl5": ("upperback", "thorax", "lowerback"),
        "skullbase": ("head", "upperneck", "neck"), "l_shoulder": ("lhumerus",),
        "l_elbow": ("lradius",), "l_wrist": ("lwrist", "lhand"),
        "l_wrist_end": ("lfingers", "lhand"),
    }, ("lhipjoint", "lowerback", "thorax", "lowerneck", "lclavicle")),
)

#: Names of the built-in families of joint names (see the module documentation).
FAMILIES = tuple(f.name for f in _FAMILIES)


def _lookup(skeleton: Skeleton) -> dict[str, str]:
    """Source names by their matching form: lower case, without a ``namespace:`` prefix."""
    out: dict[str, str] = {}
    for name in skeleton.joint_names:
        out.setdefault(name.rsplit(":", 1)[-1].lower(), name)
    return out


def _present(family: _Family, lookup: dict[str, str]) -> tuple[list[str], int]:
    """Humanoid joints the family cannot map by name, and how many of its marks appear."""
    missing = [k for k in _TARGET_NAMES
               if not any(c.lower() in lookup for c in family.candidates[k])]
    prefixed = bool(family.prefix) and any(
        ":" in n and n.lower().startswith(family.prefix) for n in lookup.values())
    return missing, sum(m.lower() in lookup for m in family.marks) + prefixed


def _check_skeleton(skeleton, name: str = "skeleton") -> Skeleton:
    if not isinstance(skeleton, Skeleton):
        raise HumocapError(f"{name}: expected a humocap Skeleton, got {type(skeleton).__name__}")
    return skeleton


def guess_family(skeleton: Skeleton) -> str:
    """The built-in family of joint names a skeleton uses.

    Parameters
    ----------
    skeleton : Skeleton
        The source skeleton, e.g. from :func:`humocap.io.bvh.load`.

    Returns
    -------
    str
        One of :data:`FAMILIES`: the family that names all 16 humanoid joints (ignoring
        case and ``namespace:`` prefixes) and, of those, has most of its typical names
        present (ties go to the earlier family in :data:`FAMILIES`).

    Raises
    ------
    HumocapError
        If no family names all 16 joints; the message lists what the closest family
        lacks.

    Examples
    --------
    >>> sk = Skeleton(("mixamorig:Hips", "mixamorig:Spine"), [-1, 0], [[0, 1, 0], [0, .1, 0]])
    >>> guess_family(sk)                                   # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    humocap.errors.HumocapError: skeleton: the joint names fit no built-in family ...
    """
    lookup = _lookup(_check_skeleton(skeleton))
    scored = [(f, *_present(f, lookup)) for f in _FAMILIES]
    complete = [(marks, -i, f.name) for i, (f, missing, marks) in enumerate(scored) if not missing]
    if complete:
        return max(complete)[2]
    family, missing, _ = min(scored, key=lambda s: len(s[1]))
    wanted = ", ".join(f"{k} ({' or '.join(family.candidates[k])})" for k in missing)
    raise HumocapError(
        f"skeleton: the joint names fit no built-in family ({', '.join(FAMILIES)}); the closest, "
        f"{family.name!r}, lacks joints for {wanted}. Pass mapping={{humanoid joint: source joint}} "
        "to retarget() instead")


def guess_mapping(skeleton: Skeleton, family: str | None = None) -> dict[str, str]:
    """The mapping (humanoid joint → source joint) for a skeleton of a built-in family.

    Parameters
    ----------
    skeleton : Skeleton
        The source skeleton.
    family : str, optional
        One of :data:`FAMILIES`; default :func:`guess_family`.

    Returns
    -------
    dict of str to str
        Every humanoid joint, and the ``"<leaf>_end"`` keys the family names, to the
        skeleton's own joint names (first present candidate not coincident with the
        start of its bone; see the module documentation).

    Raises
    ------
    HumocapError
        If the family is unknown or the skeleton lacks joints it needs (listed).

    See Also
    --------
    retarget : uses this mapping when given none.
    """
    skeleton = _check_skeleton(skeleton)
    if family is None:
        family = guess_family(skeleton)
    fam = {f.name: f for f in _FAMILIES}.get(family)
    if fam is None:
        raise HumocapError(f"family: expected one of {', '.join(FAMILIES)}, got {family!r}")
    lookup = _lookup(skeleton)
    rest = _rest_positions(skeleton)
    mapping: dict[str, str] = {}
    for key, names in fam.candidates.items():
        start = mapping.get(_BONE_START.get(key, ""))
        for cand in names:
            src = lookup.get(cand.lower())
            if src is None or (start is not None and np.linalg.norm(
                    rest[skeleton.index(src)] - rest[skeleton.index(start)]) < _COINCIDENT):
                continue
            mapping[key] = src
            break
    missing = [k for k in _TARGET_NAMES if k not in mapping]
    if missing:
        wanted = ", ".join(f"{k} ({' or '.join(fam.candidates[k])})" for k in missing)
        raise HumocapError(f"skeleton: as a {family!r} skeleton it lacks joints (apart from each "
                           f"bone's start) for {wanted}")
    return mapping


def _check_mapping(mapping, source: Skeleton) -> dict[str, str]:
    if not isinstance(mapping, Mapping):
        raise HumocapError(f"mapping: expected a dict of humanoid joint to source joint, got "
                           f"{type(mapping).__name__}")
    bad_keys = [k for k in mapping if k not in _KEYS]
    if bad_keys:
        raise HumocapError(f"mapping: unknown humanoid joints {', '.join(map(repr, bad_keys))}; "
                           f"keys are {', '.join(_KEYS)}")
    bad_values = [f"{k}: {v!r}" for k, v in mapping.items() if v not in source.joint_names]
    if bad_values:
        raise HumocapError(f"mapping: the source skeleton has no joints {', '.join(bad_values)}; "
                           f"its joints are {', '.join(source.joint_names)}")
    if "HumanoidRoot" not in mapping:
        raise HumocapError("mapping: must map 'HumanoidRoot' (to the source's root joint)")
    return dict(mapping)


# ============================================================================ geometry
def _rest_positions(skeleton: Skeleton) -> np.ndarray:
    rest = np.tile([1.0, 0.0, 0.0, 0.0], (len(skeleton), 1))
    return forward_kinematics(skeleton, skeleton.offsets[0], rest)[0]


def _unit(v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unit vectors (..., 3) and the lengths (...); zero vectors stay zero."""
    n = np.linalg.norm(v, axis=-1)
    return v / np.where(n > _EPS, n, 1.0)[..., None], n


def _frame(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Rotation matrices with columns ``u``, ``v``, ``u × v`` (unit, orthogonal inputs)."""
    return np.stack([u, v, np.cross(u, v)], axis=-1)


def _swing(u: np.ndarray, v: np.ndarray, half_turn_axis: np.ndarray) -> np.ndarray:
    """The smallest rotations (..., 3, 3) taking unit ``u`` to unit ``v``.

    Where ``v = -u`` the smallest rotation is not unique: a half turn about
    ``half_turn_axis`` (unit, perpendicular to ``u``) is used.
    """
    c = np.sum(u * v, axis=-1)[..., None, None]
    kx, ky, kz = np.moveaxis(np.cross(u, v), -1, 0)
    zero = np.zeros_like(kx)
    k = np.stack([zero, -kz, ky, kz, zero, -kx, -ky, kx, zero], axis=-1).reshape(kx.shape + (3, 3))
    opposite = c < -1.0 + 1e-9
    swing = np.eye(3) + k + k @ k / np.where(opposite, 1.0, 1.0 + c)
    half = 2.0 * half_turn_axis[..., :, None] * half_turn_axis[..., None, :] - np.eye(3)
    return np.where(opposite, half, swing)


def _apply(m: np.ndarray, v: np.ndarray) -> np.ndarray:
    return np.einsum("...ab,...b->...a", m, v)


def _perpendicular(v: np.ndarray, axis: np.ndarray) -> np.ndarray:
    """The part of ``v`` perpendicular to the unit ``axis``."""
    return v - np.sum(v * axis, axis=-1, keepdims=True) * axis


def _smoothstep(x: np.ndarray) -> np.ndarray:
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3.0 - 2.0 * x)


def _solve_joint(d: np.ndarray, own: np.ndarray, bone: np.ndarray, ref: np.ndarray,
                 line: np.ndarray | None) -> np.ndarray:
    """World rotations (F, 3, 3) of one joint.

    ``d`` (F, 3) is the source bone, ``own`` (F, 3, 3) the source joint's own
    orientation carried onto the humanoid; ``bone`` and ``ref`` (3,) are the humanoid's
    rest bone and twist reference (unit, orthogonal); ``line`` (F, 3) the source
    reference line or ``None``.
    """
    d_hat, d_len = _unit(d)
    fallback = _swing(_apply(own, bone), d_hat, _apply(own, ref)) @ own
    e = _apply(fallback, ref)                              # own twist: unit, ⊥ d
    if line is not None:
        across, across_len = _unit(_perpendicular(line, d_hat))
        sine = across_len / np.maximum(np.linalg.norm(line, axis=-1), _EPS)
        angle = np.arcsin(np.clip(sine, 0.0, 1.0))
        w = _smoothstep((angle - _LINE_MIN) / (_LINE_FULL - _LINE_MIN))[..., None]
        side = np.where(np.sum(across * e, axis=-1, keepdims=True) < 0, -1.0, 1.0)
        e = _unit(_perpendicular(w * side * across + (1.0 - w) * e, d_hat))[0]
    solved = _frame(d_hat, e) @ _frame(bone, ref).T
    return np.where((d_len > _EPS)[:, None, None], solved, fallback)


def _body_alignment(rest: dict[str, np.ndarray]) -> np.ndarray:
    """Rotation (3, 3) taking the humanoid's rest axes (left +X, up +Y, forward +Z) to
    the source's rest-pose left, up (+Y) and forward, the left from its hip and
    shoulder lines (+X when it has neither)."""
    left = np.zeros(3)
    for side in ("hip", "shoulder"):
        if f"l_{side}" in rest and f"r_{side}" in rest:
            left += _unit(rest[f"l_{side}"] - rest[f"r_{side}"])[0]
    left[1] = 0.0
    left, n = _unit(left)
    if n < 1e-6:
        left = np.array([1.0, 0.0, 0.0])
    up = np.array([0.0, 1.0, 0.0])
    return np.stack([left, up, np.cross(left, up)], axis=-1)


def _leg_height(rest: dict[str, np.ndarray]) -> float:
    """Height of the root above the feet with straight legs, from rest positions."""
    heights = []
    for s in "lr":
        need = ("HumanoidRoot", f"{s}_hip", f"{s}_knee", f"{s}_ankle")
        if not all(k in rest for k in need):
            raise HumocapError(f"scale_root: needs the legs mapped ({', '.join(need)}) to scale the "
                               "root trajectory; map them or pass scale_root=False")
        root, hip, knee, ankle = (rest[k] for k in need)
        foot = rest.get(f"{s}_ankle{END_SUFFIX}", ankle)
        heights.append(max(root[1] - hip[1], 0.0) + np.linalg.norm(knee - hip)
                       + np.linalg.norm(ankle - knee) + max(ankle[1] - foot[1], 0.0))
    return float(np.mean(heights))


def _source_points(skeleton: Skeleton, mapping: dict[str, str]) -> dict[str, tuple[int, np.ndarray]]:
    """Each mapping key's point on the source: (joint index, offset in that joint's frame).

    A ``<leaf>_end`` that is not mapped is the leaf's source joint's segment end, when
    that is at least 1 mm long.
    """
    points = {k: (skeleton.index(v), np.zeros(3)) for k, v in mapping.items()}
    for leaf in _LEAVES:
        end = leaf + END_SUFFIX
        if end not in points and leaf in points:
            j = points[leaf][0]
            if np.linalg.norm(skeleton.segment_ends[j]) >= _COINCIDENT:
                points[end] = (j, skeleton.segment_ends[j])
    return points


def _check_target(target) -> Skeleton:
    target = _check_skeleton(target, "target_skeleton")
    humanoid = Skeleton.humanoid()
    if target.joint_names != humanoid.joint_names or not np.array_equal(target.parents,
                                                                         humanoid.parents):
        raise HumocapError("target_skeleton: expected the H-Anim humanoid (Skeleton.humanoid() or "
                           f"a resized copy) with joints {', '.join(humanoid.joint_names)}")
    return target


# ============================================================================ retarget
def retarget(motion: Motion, target_skeleton: Skeleton | None = None,
             mapping: Mapping[str, str] | None = None, *, scale_root: bool = True) -> Motion:
    """Put a motion of another skeleton onto the humanoid by matching bone directions.

    Parameters
    ----------
    motion : Motion
        The source motion on its own skeleton (``motion.skeleton``), Y-up, metres, e.g.
        from :func:`humocap.io.bvh.load`.  Its rest pose may differ from the
        humanoid's (T-pose, other facing).
    target_skeleton : Skeleton, optional
        The humanoid to drive: :meth:`Skeleton.humanoid` (default) or a resized copy.
    mapping : dict of str to str, optional
        Humanoid joint (and ``"<leaf>_end"``) → source joint name; default
        :func:`guess_mapping`.  Must map ``HumanoidRoot``; unmapped joints keep their
        rest rotation relative to their parent.
    scale_root : bool
        Scale the root trajectory by the ratio of the humanoid's leg height to the
        source's, so that the feet stay near the floor (needs the legs mapped).
        Otherwise the source root's trajectory is used as it is.

    Returns
    -------
    Motion
        On ``target_skeleton``, at the source's fps: every mapped bone points along
        its source bone in every frame (see the module documentation for the bones
        and the twist choices); quaternions continuous over frames.

    Raises
    ------
    HumocapError
        For a bad motion, target, mapping, or a skeleton whose joint names fit no
        built-in family when ``mapping`` is not given.

    See Also
    --------
    guess_mapping, keys_from_motion

    Examples
    --------
    >>> from humocap.io import bvh
    >>> skeleton, motion = bvh.load("walk.bvh")
    >>> on_humanoid = retarget(motion)
    >>> len(on_humanoid.skeleton), len(on_humanoid)
    (16, 994)
    >>> keys = keys_from_motion(on_humanoid, every=18)
    >>> len(keys), keys.frames[:3]
    (57, [0, 18, 36])
    """
    if not isinstance(motion, Motion):
        raise HumocapError(f"motion: expected a humocap Motion, got {type(motion).__name__}")
    target = Skeleton.humanoid() if target_skeleton is None else _check_target(target_skeleton)
    source = motion.skeleton
    mapping = guess_mapping(source) if mapping is None else _check_mapping(mapping, source)
    points = _source_points(source, mapping)

    positions, transforms = motion.forward_kinematics()           # (F, J, 3), (F, J, 4, 4)
    world = transforms[..., :3, :3]
    src = {k: positions[:, j] + _apply(world[:, j], off) for k, (j, off) in points.items()}
    src_rest_pos = _rest_positions(source)
    src_rest = {k: src_rest_pos[j] + off for k, (j, off) in points.items()}
    tgt_rest_pos = _rest_positions(target)
    tgt_rest = {name: tgt_rest_pos[i] for i, name in enumerate(target.joint_names)}
    tgt_rest.update({leaf + END_SUFFIX: tgt_rest[leaf] + target.segment_ends[target.index(leaf)]
                     for leaf in _LEAVES})
    alignment = _body_alignment(src_rest)

    solved = np.empty((len(motion), len(target), 3, 3))       # world rotations of the humanoid
    for j, name in enumerate(target.joint_names):             # parents first
        if name not in mapping:                               # rest rotation: as its parent
            solved[:, j] = solved[:, target.parents[j]] if j else np.eye(3)
            continue
        own = world[:, points[name][0]] @ alignment           # the source joint's orientation
        rule = _RULES[name]
        a, b = rule.bone
        bone = _unit(tgt_rest[b] - tgt_rest[a])[0]
        if a not in src or b not in src or np.linalg.norm(src_rest[b] - src_rest[a]) < _COINCIDENT:
            solved[:, j] = own                                # no bone
            continue
        has_line = rule.line is not None and all(k in src for k in rule.line)
        ref = (tgt_rest[rule.line[1]] - tgt_rest[rule.line[0]]) if rule.ref is None \
            else np.array(rule.ref)
        ref = _unit(_perpendicular(ref, bone))[0]
        line = src[rule.line[1]] - src[rule.line[0]] if has_line else None
        solved[:, j] = _solve_joint(src[b] - src[a], own, bone, ref, line)

    parents = np.where(target.parents < 0, 0, target.parents)
    local = np.swapaxes(solved[:, parents], -1, -2) @ solved
    local[:, 0] = solved[:, 0]
    rotations = quat_from_matrix(local)
    if len(motion) > 1:
        rotations = make_continuous(rotations, axis=0)

    root = src["HumanoidRoot"]
    if scale_root:
        root = root * (_leg_height(tgt_rest) / _leg_height(src_rest))
    return Motion(root, rotations, motion.fps, target)


# ============================================================================ key frames
def keys_from_motion(motion: Motion, every: int = 18, *, first: int = 0) -> KeyframeSet:
    """Key frames taken from a motion: every ``every``-th frame from ``first``, and the last.

    Parameters
    ----------
    motion : Motion
        Any motion, e.g. the result of :func:`retarget`; its joints must not translate
        (``motion.offsets`` absent or equal to the rest offsets): keys hold rotations
        and the root position only.
    every : int
        Frames between keys: keys at ``first, first + every, first + 2 every, …`` and
        at the last frame.  18 keys a clip about as densely as a posing session does:
        a 1400-frame clip gets 79 keys (frames 0, 18, …, 1386 and 1399).
    first : int
        Frame of the first key (earlier frames hold its pose when interpolated).

    Returns
    -------
    KeyframeSet
        On ``motion.skeleton`` with the motion's fps and frame count; the keys' poses
        are the motion's poses at those frames (no Euler angles: sliders decompose them).

    Raises
    ------
    HumocapError
        For a bad ``every`` or ``first``, or a motion whose joints translate.

    Examples
    --------
    >>> sk = Skeleton.humanoid()
    >>> rest = np.tile([1.0, 0, 0, 0], (100, len(sk), 1))
    >>> keys = keys_from_motion(Motion(np.zeros((100, 3)), rest, 30.0, sk), every=40)
    >>> keys.frames
    [0, 40, 80, 99]
    """
    if not isinstance(motion, Motion):
        raise HumocapError(f"motion: expected a humocap Motion, got {type(motion).__name__}")
    n = len(motion)
    for name, value, low in (("every", every, 1), ("first", first, 0)):
        if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)) \
                or value < low:
            raise HumocapError(f"{name}: expected a whole number >= {low}, got {value!r}")
    if n == 0 or first >= n:
        raise HumocapError(f"first: frame {first} is outside the motion (frames 0 to {n - 1})")
    if motion.offsets is not None and np.any(motion.offsets[:, 1:] != motion.skeleton.offsets[1:]):
        raise HumocapError("motion: some joints translate (motion.offsets), which key frames "
                           "cannot hold; retarget it onto the humanoid first")
    return KeyframeSet.from_motion(motion, np.array(sorted({*range(int(first), n, int(every)), n - 1})))
