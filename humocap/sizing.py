"""The subject's size as the editor's controls see it: the built-in humanoid's overall
size and per-segment scales, with left/right symmetry, standing on the floor.

Conventions (:mod:`humocap.skeleton`'s: metres, +Y up, the floor at y = 0):

* The **nominal height** of a skeleton made from :meth:`Skeleton.humanoid` is the height
  it had before any segment was resized: :meth:`Skeleton.resized` with ``height=`` scales
  it, ``lengths=`` does not.  It is measured on the root-to-``vl5`` offset, which no
  segment's resizing changes.
* A segment's **scale** is its length over the same segment of ``Skeleton.humanoid`` of
  the nominal height: every scale is 1 for the built-in humanoid of any height.  A segment
  is named by the joint that moves it (``"l_elbow"``: the left forearm), as in
  :meth:`Skeleton.resized`.
* Resizing keeps the subject **on the floor**: the root's rest height follows the legs, so
  the rest pose's lowest point stays at y = 0 (a longer shin lifts the body).

Standing height is :attr:`Skeleton.height`; changing it with ``resized(height=...)`` keeps
every scale (all lengths scale together) and the feet on the floor (lengths scale about the
floor).
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Mapping

import numpy as np

from .body_terms import segment_label
from .errors import HumocapError
from .motion import Pose
from .skeleton import Skeleton, forward_kinematics

__all__ = ["SIZE_JOINTS", "nominal_height", "segment_scales", "size_controls", "standing_on_floor",
           "with_segment_scales"]

_UNIT = Skeleton.humanoid(1.0)

#: The built-in humanoid's joints whose segment a scale resizes, parents first.
SIZE_JOINTS = tuple(n for n in _UNIT.joint_names if _UNIT.segment_length(n) > 0)

_VL5 = _UNIT.index("vl5")
_UNIT_VL5 = float(np.linalg.norm(_UNIT.offsets[_VL5]))


def _humanoid(skeleton: object) -> Skeleton:
    if not isinstance(skeleton, Skeleton):
        raise HumocapError(f"skeleton: expected a Skeleton, got {type(skeleton).__name__}")
    if skeleton.joint_names != _UNIT.joint_names:
        raise HumocapError("skeleton: segment scales are relative to the built-in humanoid "
                           "(Skeleton.humanoid), and this skeleton has other joints")
    return skeleton


def nominal_height(skeleton: Skeleton) -> float:
    """The height of the built-in humanoid this skeleton was sized from, metres.

    >>> sk = Skeleton.humanoid(1.8)
    >>> round(nominal_height(sk.resized(lengths={"l_knee": 0.5})), 12)
    1.8
    """
    sk = _humanoid(skeleton)
    return float(np.linalg.norm(sk.offsets[_VL5])) / _UNIT_VL5


def segment_scales(skeleton: Skeleton) -> dict[str, float]:
    """Each segment's scale (see the module documentation), by joint name.

    >>> s = segment_scales(Skeleton.humanoid(1.6))
    >>> len(s), {round(v, 12) for v in s.values()}
    (15, {1.0})
    """
    sk = _humanoid(skeleton)
    h = nominal_height(sk)
    return {n: sk.segment_length(n) / (h * _UNIT.segment_length(n)) for n in SIZE_JOINTS}


def _scale(value: object, name: str) -> float:
    s = float(value) if isinstance(value, numbers.Real) and not isinstance(value, bool) else math.nan
    if not (math.isfinite(s) and s > 0):
        raise HumocapError(f"{name}: expected a scale > 0 (1 is the built-in humanoid's length), got {value!r}")
    return s


def with_segment_scales(skeleton: Skeleton, scales: Mapping[str, float], *,
                        symmetric: bool | None = None) -> Skeleton:
    """A copy with the given segments at the given scales, the others as they are, standing
    on the floor.

    Parameters
    ----------
    skeleton : Skeleton
        Made from :meth:`Skeleton.humanoid` (and resized).
    scales : mapping
        Joint name (one of :data:`SIZE_JOINTS`) → scale > 0.
    symmetric : bool, optional
        Setting a left segment sets the right one too (default: the skeleton's own
        ``symmetric``); giving both sides different scales is then an error.

    Examples
    --------
    >>> sk = with_segment_scales(Skeleton.humanoid(1.75), {"l_knee": 1.1})
    >>> round(segment_scales(sk)["r_knee"], 12), round(sk.height - 1.75, 3)   # both shins: 4.3 cm taller
    (1.1, 0.043)
    """
    sk = _humanoid(skeleton)
    if not isinstance(scales, Mapping):
        raise HumocapError(f"scales: expected a mapping of joint name to scale, got {type(scales).__name__}")
    sym = sk.symmetric if symmetric is None else bool(symmetric)
    wanted: dict[str, float] = {}
    for name, value in scales.items():
        if name not in SIZE_JOINTS:
            raise HumocapError(f"scales: {name!r} is not a segment a scale resizes; they are {', '.join(SIZE_JOINTS)}")
        s = _scale(value, f"scales[{name!r}]")
        for target in ((name, sk.joint_names[sk.mirror(name)]) if sym else (name,)):
            if target in wanted and not math.isclose(wanted[target], s, rel_tol=1e-12):
                raise HumocapError(f"scales: {target} is given {wanted[target]} and {s} but the skeleton is "
                                   "symmetric; pass symmetric=False to size the sides apart")
            wanted[target] = s
    h = nominal_height(sk)
    lengths = {n: s * h * _UNIT.segment_length(n) for n, s in wanted.items()}
    return standing_on_floor(sk.resized(lengths=lengths, symmetric=sym))


def standing_on_floor(skeleton: Skeleton) -> Skeleton:
    """A copy whose root rest height puts the rest pose's lowest drawn point on y = 0.

    The drawn segments are capsules whose rounded ends reach their start and end points
    (:mod:`humocap.skeleton`); a skeleton with none drawn puts its lowest joint on the floor.

    >>> sk = Skeleton.humanoid(1.75)
    >>> standing_on_floor(sk) == sk
    True
    """
    if not isinstance(skeleton, Skeleton):
        raise HumocapError(f"skeleton: expected a Skeleton, got {type(skeleton).__name__}")
    sk = skeleton
    rest = Pose.rest(sk)
    pos, tf = forward_kinematics(sk, rest.root_position, rest.rotations)
    drawn = sk.segment_radii > 0
    if np.any(drawn):
        a = pos[drawn] + np.einsum("jab,jb->ja", tf[drawn, :3, :3], sk.segment_starts[drawn])
        b = pos[drawn] + np.einsum("jab,jb->ja", tf[drawn, :3, :3], sk.segment_ends[drawn])
        r = sk.segment_radii[drawn]
        length = np.linalg.norm(b - a, axis=1)
        pull = np.minimum(r, length / 2) / np.where(length > 0, length, 1.0)    # the core ends
        low = np.minimum(a[:, 1] + (b - a)[:, 1] * pull, b[:, 1] - (b - a)[:, 1] * pull) - r
        lowest = float(low.min())
    else:
        lowest = float(pos[:, 1].min())
    if lowest == 0.0:
        return sk
    offsets = sk.offsets.copy()
    offsets[0, 1] -= lowest
    return Skeleton(sk.joint_names, sk.parents, offsets, sk.euler_orders, sk.limits, sk.segment_names,
                    sk.segment_starts, sk.segment_ends, sk.segment_radii, sk.symmetric, sk.site_names,
                    sk.site_joints, sk.site_offsets)


def size_controls(skeleton: Skeleton, *, symmetric: bool | None = None) -> tuple[tuple[str, str], ...]:
    """The size controls an editor shows: ``(joint, label)`` per segment, parents first.

    With symmetry (default: the skeleton's own) one control per left/right pair, on the left
    joint, labelled for both (``("l_elbow", "Forearm (both)")``); without, one per segment.

    >>> size_controls(Skeleton.humanoid())[:3]
    (('sacroiliac', 'Pelvis (hip width)'), ('l_hip', 'Thigh (both)'), ('l_knee', 'Shin (both)'))
    """
    sk = _humanoid(skeleton)
    sym = sk.symmetric if symmetric is None else bool(symmetric)
    return tuple((n, segment_label(n, both=sym)) for n in SIZE_JOINTS if not (sym and n.startswith("r_")))
