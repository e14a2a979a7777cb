"""The humanoid in body terms: what each joint's Euler angle does, in words, and which side
of the body each joint and site is on (with the one colour legend every view shares).

This is the one table of words for the editor's controls: a label such as
``"Left elbow · bend −"`` or ``"Body · turn (left +)"`` says the body part, what the angle
does and which sign does it; the tooltip gives the H-Anim name, the Euler axis and order,
and what you see.  The tests check every label against forward kinematics, not against
this table.

Conventions (those of :mod:`humocap.skeleton`: +Y up, the rest pose faces +Z, its left is
+X; every joint's frame is the world's at rest):

* **Rotation words are the subject's own**: *left* is the subject's left (H-Anim ``l_*``),
  *forward* is where it faces, *outward* is away from its midline, *up* is +Y.  A label
  describes one Euler angle moved alone from the rest pose (the joint's other angles
  zero), so it does not depend on the joint's Euler order.
* **The sign** ends the label: ``+`` or ``−`` (U+2212) is the sign of the angles that do
  what the words say (``"Left elbow · bend −"``: negative angles bend it).  In a *turn*,
  the sign sits with its direction: ``"Head · turn (left +)"``.  The right side mirrors
  the left through the midline (x ↦ −x): its x angles keep their sign, its y and z angles
  change it (``"Left shoulder · raise sideways +"``, ``"Right shoulder · raise sideways −"``).
* **Root translations are named as the camera sees them**, not as the body does (the body
  may face any way): ``HumanoidRoot`` ``tx`` / ``ty`` / ``tz`` move it along world +X / +Y
  / +Z, which are *right in the image*, *up* and *toward the camera* for a camera that looks
  along −Z (:meth:`humocap.camera.Camera.default`, and :class:`humocap.camera.Placement`
  at heading 0).  For a subject facing that camera, the image's right is the subject's left.
* **Sides**: a joint, site or segment is ``"left"`` (name ``l_*``), ``"right"`` (``r_*``)
  or ``"centre"``.  :data:`SIDE_COLORS` gives each side one RGB colour (floats in [0, 1]),
  for the stick figure, the 3D mesh and the browser canvas alike (:data:`COLOR_LEGEND`).
  A bone or segment takes the colour of the joint that moves it (as
  :func:`humocap.overlay.draw_skeleton` and :mod:`humocap.render` colour them).

Joints this table does not know (other H-Anim joints, BVH names) get a plain label, the
name and the axis (``"Hips · x"``), with no claim about what it does.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from types import MappingProxyType
from typing import NamedTuple

import numpy as np

from .errors import HumocapError
from .rotations import EULER_ORDERS
from .skeleton import Skeleton

__all__ = ["AxisTerm", "COLOR_LEGEND", "LegendEntry", "SIDES", "SIDE_COLORS", "TRANSLATION_AXES",
           "axis_term", "axis_terms", "joint_label", "point_sides", "segment_label", "side_of",
           "side_rgb"]

PLUS, MINUS = "+", "\u2212"

#: The three sides of the body, in legend order.
SIDES = ("left", "right", "centre")

#: One RGB colour (floats in [0, 1]) per side, shared by the stick figure, the mesh and the
#: canvas: the Okabe–Ito colour-blind-safe palette (M. Okabe and K. Ito, "Color Universal
#: Design", 2008): sky blue (86, 180, 233) left, vermillion (213, 94, 0) right, yellow
#: (240, 228, 66) on the midline.  Blue against vermillion stays apart for red-green
#: colour blindness.
SIDE_COLORS: Mapping[str, tuple[float, float, float]] = MappingProxyType({
    "left": (86 / 255, 180 / 255, 233 / 255),
    "right": (213 / 255, 94 / 255, 0.0),
    "centre": (240 / 255, 228 / 255, 66 / 255),
})


class LegendEntry(NamedTuple):
    """One line of the colour legend."""

    side: str                            #: "left", "right" or "centre"
    text: str                            #: what the legend says
    rgb: tuple[float, float, float]      #: floats in [0, 1] (:data:`SIDE_COLORS`)
    hex: str                             #: the same colour for CSS / a canvas, ``"#rrggbb"``


def _hex(rgb: tuple[float, float, float]) -> str:
    return "#" + "".join(f"{round(c * 255):02x}" for c in rgb)


#: The legend, in :data:`SIDES` order.
COLOR_LEGEND = tuple(LegendEntry(s, t, SIDE_COLORS[s], _hex(SIDE_COLORS[s]))
                     for s, t in zip(SIDES, ("subject's left", "subject's right", "midline")))

#: The slider keys of the root's translation, after :class:`PoseEditor`'s ``"HumanoidRoot.tx"``.
TRANSLATION_AXES = ("tx", "ty", "tz")

# ----------------------------------------------------------------------------- the table
# Written once, for the midline and the left side (the right side is its mirror image).
# joint: (body part, segment it moves, ((words, sign, what you see) for Euler x, y, z)).
# "{s}" in the words is where the sign goes (at the end when absent).
_TABLE: dict[str, tuple[str, str, tuple[tuple[str, int, str], ...]]] = {
    "HumanoidRoot": ("Body", "", (
        ("lean forward", +1, "the whole body tips forward about the hips: the head forward, the feet back"),
        ("turn (left {s})", +1, "the whole body turns about the vertical: its front turns to its left"),
        ("lean right", +1, "the whole body tips to its right about the hips: the head to its right"))),
    "sacroiliac": ("Pelvis", "Pelvis (hip width)", (
        ("tilt forward", +1, "the top of the pelvis tips forward: both legs swing back"),
        ("turn (left {s})", +1, "the pelvis turns to its left: the left hip goes back, the legs turn with it"),
        ("tilt right", +1, "the top of the pelvis tips to its right: the left hip rises, the legs swing left"))),
    "vl5": ("Torso", "Torso", (
        ("bend forward", +1, "the chest and head go forward"),
        ("turn (left {s})", +1, "the chest turns to its left: the left shoulder goes back"),
        ("bend right", +1, "the chest and head go to its right"))),
    "skullbase": ("Head", "Head", (
        ("nod forward", +1, "the chin goes down, the top of the head forward"),
        ("turn (left {s})", +1, "the face turns to its left"),
        ("tilt right", +1, "the top of the head goes to its right (right ear to shoulder)"))),
    "l_shoulder": ("Left shoulder", "Left upper arm", (
        ("raise forward", -1, "the arm swings forward and up"),
        ("twist outward", +1, "the upper arm rolls outward about its length (a bent forearm swings out)"),
        ("raise sideways", +1, "the arm swings out to the side and up"))),
    "l_elbow": ("Left elbow", "Left forearm", (
        ("bend", -1, "the forearm folds forward: the wrist comes forward and up"),
        ("twist outward", +1, "the forearm rolls outward about its length: the palm turns to the front"),
        ("bend outward", +1, "the forearm swings out to the side"))),
    "l_wrist": ("Left wrist", "Left hand", (
        ("bend backward", +1, "the fingers go back"),
        ("twist outward", +1, "the hand rolls outward about its length: the palm turns to the front"),
        ("bend outward", +1, "the fingers go out, away from the body (the back of the hand)"))),
    "l_hip": ("Left hip", "Left thigh", (
        ("raise forward", -1, "the leg swings forward and up"),
        ("twist outward", +1, "the leg rolls outward about its length: the toes turn out"),
        ("raise sideways", +1, "the leg swings out to the side and up"))),
    "l_knee": ("Left knee", "Left shin", (
        ("bend", +1, "the shin folds back: the foot goes back and up"),
        ("twist outward", +1, "the shin rolls outward about its length: the toes turn out"),
        ("bend outward", +1, "the shin swings out to the side"))),
    "l_ankle": ("Left ankle", "Left foot", (
        ("toes down", +1, "the foot points: the toes go down"),
        ("toes out", +1, "the foot turns about the vertical: the toes point out"),
        ("sole out", +1, "the foot rolls: its sole turns outward"))),
}

_TRANSLATIONS = {
    "tx": ("move right", "to the right in the image (world +X; the subject's left when it faces the camera)"),
    "ty": ("move up", "up (world +Y)"),
    "tz": ("move toward camera", "toward the camera (world +Z), so it looks bigger"),
}


def side_of(name: str) -> str:
    """``"left"``, ``"right"`` or ``"centre"`` for an H-Anim joint, site or segment name.

    >>> side_of("l_elbow"), side_of("r_tragion_pt"), side_of("skullbase")
    ('left', 'right', 'centre')
    """
    if not isinstance(name, str):
        raise HumocapError(f"name: expected a joint, site or segment name, got {name!r}")
    return "left" if name.startswith("l_") else "right" if name.startswith("r_") else "centre"


def _left_name(joint: str) -> tuple[str, bool]:
    """The table's name for ``joint`` and whether it is the mirror image (a right joint)."""
    if joint.startswith("r_"):
        return "l_" + joint[2:], True
    return joint, False


def _sign(s: int) -> str:
    return PLUS if s > 0 else MINUS


def joint_label(joint: str) -> str:
    """The body part a joint moves about, in words: ``"Left elbow"``, ``"Body"``.

    Unknown joints keep their name.

    >>> joint_label("r_knee"), joint_label("HumanoidRoot"), joint_label("l_midtarsal")
    ('Right knee', 'Body', 'l_midtarsal')
    """
    base, mirrored = _left_name(_joint_name(joint))
    if base not in _TABLE:
        return joint
    part = _TABLE[base][0]
    return "Right" + part[4:] if mirrored else part


def segment_label(joint: str, *, both: bool = False) -> str:
    """The body segment a joint moves, in words (what a size control resizes):
    ``"Left forearm"`` for ``l_elbow``; unknown joints keep their name, the root has none.

    With ``both=True`` a left or right segment is named for the pair, as a symmetric size
    control resizes both: ``"Forearm (both)"``.

    >>> segment_label("l_elbow"), segment_label("r_knee"), segment_label("sacroiliac")
    ('Left forearm', 'Right shin', 'Pelvis (hip width)')
    >>> segment_label("r_elbow", both=True)
    'Forearm (both)'
    """
    base, mirrored = _left_name(_joint_name(joint))
    if base not in _TABLE:
        return joint
    seg = _TABLE[base][1]
    if not seg.startswith("Left"):
        return seg
    if both:
        return seg[5].upper() + seg[6:] + " (both)"
    return "Right" + seg[4:] if mirrored else seg


def _joint_name(joint: object) -> str:
    if not isinstance(joint, str) or not joint:
        raise HumocapError(f"joint: expected a joint name, got {joint!r}")
    return joint


@dataclass(frozen=True)
class AxisTerm:
    """What one slider of a joint does, in words.

    Attributes
    ----------
    joint : str
        H-Anim joint name.
    axis : str
        ``"x"``, ``"y"`` or ``"z"`` (an Euler angle about the joint's axis), or ``"tx"``,
        ``"ty"``, ``"tz"`` (the root's translation).
    part : str
        The body part, ``"Left elbow"``.
    action : str
        What the angle does, without the sign, ``"bend"``; ``"turn (left)"`` for a turn.
    sign : int
        +1 or −1: the sign of the angles (or translations) that do ``action``; 0 for a
        joint the table does not know.
    label : str
        The full label, ``"Left elbow · bend −"``.
    tooltip : str
        The H-Anim name, the Euler axis and order, the units and what you see.
    """

    joint: str
    axis: str
    part: str
    action: str
    sign: int
    label: str
    tooltip: str


def axis_term(joint: str, axis: str, order: str = "XYZ") -> AxisTerm:
    """The words for one slider: joint ``joint``'s Euler angle about ``axis``.

    Parameters
    ----------
    joint : str
        H-Anim joint name (``"l_elbow"``).
    axis : {"x", "y", "z", "tx", "ty", "tz"}
        An Euler axis (lower or upper case), or one of the root's translations.
    order : str
        The joint's Euler order, for the tooltip (:attr:`Skeleton.euler_orders`).

    Raises
    ------
    humocap.errors.HumocapError
        For an axis or order that is none of those, or a translation of a joint other
        than ``HumanoidRoot``.

    Examples
    --------
    >>> t = axis_term("l_elbow", "x")
    >>> t.label
    'Left elbow · bend −'
    >>> print(t.tooltip)
    l_elbow · Euler angle x of XYZ (intrinsic), degrees. Negative: the forearm folds forward:
    the wrist comes forward and up.
    >>> axis_term("HumanoidRoot", "y", "YXZ").label
    'Body · turn (left +)'
    >>> axis_term("r_shoulder", "z").label
    'Right shoulder · raise sideways −'
    """
    name = _joint_name(joint)
    if not isinstance(axis, str) or axis.lower() not in ("x", "y", "z", "tx", "ty", "tz"):
        raise HumocapError(f"axis: expected x, y, z (an Euler axis) or tx, ty, tz (the root's "
                           f"translation), got {axis!r}")
    if not isinstance(order, str) or order.upper() not in EULER_ORDERS:
        raise HumocapError(f"order: expected one of the intrinsic Euler orders {', '.join(EULER_ORDERS)}, "
                           f"got {order!r}")
    axis, order = axis.lower(), order.upper()
    base, mirrored = _left_name(name)
    if axis.startswith("t"):
        if name != "HumanoidRoot":
            raise HumocapError(f"axis: {axis!r} is a translation, and only HumanoidRoot translates "
                               f"(joint {name!r})")
        words, seen = _TRANSLATIONS[axis]
        return AxisTerm(name, axis, "Body", words, +1, f"Body · {words} {PLUS}",
                        f"{name} · translation {axis[1]} (world {axis[1].upper()} axis), metres. "
                        f"Positive: the whole body moves {seen}.")
    tip_head = f"{name} · Euler angle {axis} of {order} (intrinsic), degrees."
    if base not in _TABLE:
        return AxisTerm(name, axis, name, axis, 0, f"{name} · {axis}", tip_head)
    part = joint_label(name)
    words, sign, seen = _TABLE[base][2]["xyz".index(axis)]
    if mirrored and axis != "x":                       # mirroring in x reverses y and z angles
        sign = -sign
    if "{s}" in words:
        label = f"{part} · {words.format(s=_sign(sign))}"
        action = words.replace(" {s}", "")
    else:
        label = f"{part} · {words} {_sign(sign)}"
        action = words
    if mirrored:
        seen = seen.replace("left", "\0").replace("right", "left").replace("\0", "right")
    return AxisTerm(name, axis, part, action, sign, label,
                    f"{tip_head} {'Positive' if sign > 0 else 'Negative'}: {seen}.")


def axis_terms(skeleton: Skeleton) -> dict[str, AxisTerm]:
    """The words for every slider of ``skeleton``, keyed as :class:`PoseEditor`'s sliders:
    ``"l_elbow.x"`` for each joint and axis of its Euler order, and ``"HumanoidRoot.tx"``,
    ``".ty"``, ``".tz"`` for the root's translation.

    >>> terms = axis_terms(Skeleton.humanoid())
    >>> len(terms), terms["HumanoidRoot.tz"].label
    (51, 'Body · move toward camera +')
    """
    if not isinstance(skeleton, Skeleton):
        raise HumocapError(f"skeleton: expected a Skeleton, got {type(skeleton).__name__}")
    out: dict[str, AxisTerm] = {}
    for j, (name, order) in enumerate(zip(skeleton.joint_names, skeleton.euler_orders)):
        if j == 0:
            for t in TRANSLATION_AXES:
                out[f"{name}.{t}"] = (axis_term(name, t) if name == "HumanoidRoot" else
                                      AxisTerm(name, t, name, t, 0, f"{name} · {t}",
                                               f"{name} · translation {t[1]}, metres."))
        for axis in order.lower():
            out[f"{name}.{axis}"] = axis_term(name, axis, order)
    return out


def point_sides(skeleton: Skeleton) -> tuple[str, ...]:
    """The side of each of ``skeleton.point_names`` (the joints, then the sites).

    >>> sk = Skeleton.humanoid()
    >>> point_sides(sk)[:4], len(point_sides(sk)) == len(sk.point_names)
    (('centre', 'centre', 'left', 'left'), True)
    """
    if not isinstance(skeleton, Skeleton):
        raise HumocapError(f"skeleton: expected a Skeleton, got {type(skeleton).__name__}")
    return tuple(side_of(n) for n in skeleton.point_names)


def side_rgb(skeleton: Skeleton, *, sites: bool = False, uint8: bool = False) -> np.ndarray:
    """The legend's colour of each joint (and, with ``sites=True``, then each site).

    Returns shape ``(J, 3)`` or ``(J + S, 3)``: RGB floats in [0, 1] (the 3D scene's
    colours), or with ``uint8=True`` ``uint8`` triples (the stick figure's; reverse the last
    axis for a BGR frame).

    >>> side_rgb(Skeleton.humanoid(), uint8=True)[[0, 2, 5]].tolist()
    [[240, 228, 66], [86, 180, 233], [213, 94, 0]]
    """
    names = point_sides(skeleton) if sites else point_sides(skeleton)[:len(skeleton)]
    rgb = np.array([SIDE_COLORS[s] for s in names], dtype=np.float64).reshape(-1, 3)
    return np.round(rgb * 255).astype(np.uint8) if uint8 else rgb
