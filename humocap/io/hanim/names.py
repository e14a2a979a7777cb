"""H-Anim names and tables shared by the writer and the reader, and what a file plays.

* versions: the X3D and H-Anim versions written (:data:`X3D_VERSION`, :data:`HANIM_VERSION`);
* names: the H-Anim 1.1 joint names, name keys that match names across spellings and
  H-Anim versions (:func:`name_key`), the map from a file's joint names onto a
  skeleton's (:class:`JointNames`);
* the H-Anim 1.1 VRML97 PROTO declarations (:data:`VRML_PROTOS`);
* :func:`replay`: what a browser plays from an interpolator's keys (slerp on the shortest
  arc for orientations, linear for positions), which the writer checks its keys against
  and the reader evaluates files by.
"""

from __future__ import annotations

import re

import numpy as np

from ...interpolation import slerp
from ...skeleton import Skeleton

__all__ = ["HANIM_JOINT_NAMES", "HANIM_VERSION", "KNOWN_KEYS", "VRML_PROTOS", "X3D_VERSION",
           "JointNames", "name_key", "replay"]

X3D_VERSION = "3.3"
HANIM_VERSION = "1.1"


def _sides(*names: str) -> list[str]:
    return [f"{s}_{n}" for n in names for s in "lr"]


#: H-Anim 1.1 / ISO 19774:2006 joint names (LOA 1-4), for recognising joints by name.
HANIM_JOINT_NAMES = frozenset(
    ["HumanoidRoot", "sacroiliac", "skullbase", "temporomandibular"]
    + [f"vl{i}" for i in range(1, 6)] + [f"vt{i}" for i in range(1, 13)]
    + [f"vc{i}" for i in range(1, 8)]
    + _sides("hip", "knee", "ankle", "subtalar", "midtarsal", "metatarsal", "sternoclavicular",
             "acromioclavicular", "shoulder", "elbow", "wrist", "eyeball_joint", "eyelid_joint",
             "eyebrow_joint")
    + _sides(*[f"{d}{i}" for d in ("thumb",) for i in (1, 2, 3)],
             *[f"{d}{i}" for d in ("index", "middle", "ring", "pinky") for i in range(4)]))

# HAnim 2.0 (ISO 19774-1:2019) renamings of the LOA1 joints, as canonical keys (see name_key)
_ALIASES = {"humanoidroot": "humanoidroot", "ltalocrural": "lankle", "rtalocrural": "rankle",
            "lradiocarpal": "lwrist", "rradiocarpal": "rwrist"}


def name_key(name: str) -> str:
    """Name key: lower case, without a ``hanim_`` prefix or separators, 2.0 names → 1.1."""
    k = re.sub(r"[\W_]+", "", name.lower())
    if k.startswith("hanim") and len(k) > 5:
        k = k[5:]
    return _ALIASES.get(k, k)


#: The name keys (:func:`name_key`) of :data:`HANIM_JOINT_NAMES`.
KNOWN_KEYS = frozenset(name_key(n) for n in HANIM_JOINT_NAMES)


class JointNames:
    """Maps the file's joint names onto the target skeleton's."""

    def __init__(self, skeleton: Skeleton):
        self.target: dict[str, str] = {}
        for n in skeleton.joint_names:
            self.target.setdefault(name_key(n), n)
        self.known = KNOWN_KEYS | set(self.target)

    def __call__(self, name: str) -> str | None:
        return self.target.get(name_key(name))

    def guess(self, text: str) -> str | None:
        """The longest leading run of ``_``-separated words of ``text`` that is a joint name."""
        words = [w for w in re.split(r"[\W_]+", text[:200]) if w]
        if words and words[0].lower() == "hanim":
            words = words[1:]
        words = words[:6]                  # H-Anim names have at most four
        for k in range(len(words), 0, -1):
            candidate = "_".join(words[:k])
            if name_key(candidate) in self.known:
                return candidate
        return None


def replay(times: np.ndarray, values: np.ndarray, at: np.ndarray, rotation: bool) -> np.ndarray:
    """What a browser plays at ``at`` from keys at ``times`` (non-decreasing): slerp on the
    shortest arc or lerp, holding the end values; at a repeated time (a jump) the later value.

    ``values`` are quaternions (K, 4) when ``rotation``, else vectors (K, 3); returns
    (len(at), 4) or (len(at), 3).
    """
    t = np.clip(at, times[0], times[-1])
    if len(times) == 1:
        return np.repeat(values[:1], len(t), axis=0)
    seg = np.clip(np.searchsorted(times, t, side="right") - 1, 0, len(times) - 2)
    h = times[seg + 1] - times[seg]
    u = np.divide(t - times[seg], h, out=np.ones_like(t), where=h > 0)
    a, b = values[seg], values[seg + 1]
    if rotation:
        return slerp(a, b, u)                     # the shortest arc
    return a + (b - a) * u[:, None]


#: The H-Anim 1.1 PROTO declarations written at the top of every VRML97 file.
VRML_PROTOS = """\
PROTO Joint [
    exposedField     SFVec3f      center              0 0 0
    exposedField     MFNode       children            []
    exposedField     MFFloat      llimit              []
    exposedField     SFRotation   limitOrientation    0 0 1 0
    exposedField     SFString     name                ""
    exposedField     SFRotation   rotation            0 0 1 0
    exposedField     SFVec3f      scale               1 1 1
    exposedField     SFRotation   scaleOrientation    0 0 1 0
    exposedField     MFFloat      stiffness           [ 0 0 0 ]
    exposedField     SFVec3f      translation         0 0 0
    exposedField     MFFloat      ulimit              []
] {
    Transform {
        center IS center  children IS children  rotation IS rotation  scale IS scale
        scaleOrientation IS scaleOrientation  translation IS translation
    }
}
PROTO Segment [
    field           SFVec3f     bboxCenter        0 0 0
    field           SFVec3f     bboxSize          -1 -1 -1
    exposedField    SFVec3f     centerOfMass      0 0 0
    exposedField    MFNode      children          [ ]
    exposedField    SFNode      coord             NULL
    exposedField    MFNode      displacers        [ ]
    exposedField    SFFloat     mass              0
    exposedField    MFFloat     momentsOfInertia  [ 0 0 0 0 0 0 0 0 0 ]
    exposedField    SFString    name              ""
    eventIn         MFNode      addChildren
    eventIn         MFNode      removeChildren
] {
    Group {
        addChildren IS addChildren  bboxCenter IS bboxCenter  bboxSize IS bboxSize
        children IS children  removeChildren IS removeChildren
    }
}
PROTO Site [
    eventIn         MFNode      addChildren
    eventIn         MFNode      removeChildren
    field           SFVec3f     bboxCenter        0 0 0
    field           SFVec3f     bboxSize          -1 -1 -1
    exposedField    SFVec3f     center            0 0 0
    exposedField    MFNode      children          [ ]
    exposedField    SFString    name              ""
    exposedField    SFRotation  rotation          0 0 1 0
    exposedField    SFVec3f     scale             1 1 1
    exposedField    SFRotation  scaleOrientation  0 0 1 0
    exposedField    SFVec3f     translation       0 0 0
] {
    Transform {
        addChildren IS addChildren  bboxCenter IS bboxCenter  bboxSize IS bboxSize
        center IS center  children IS children  removeChildren IS removeChildren
        rotation IS rotation  scale IS scale  scaleOrientation IS scaleOrientation
        translation IS translation
    }
}
PROTO Humanoid [
    field           SFVec3f    bboxCenter            0 0 0
    field           SFVec3f    bboxSize              -1 -1 -1
    exposedField    SFVec3f    center                0 0 0
    exposedField    MFNode     humanoidBody          [ ]
    exposedField    MFString   info                  [ ]
    exposedField    MFNode     joints                [ ]
    exposedField    SFString   name                  ""
    exposedField    SFRotation rotation              0 0 1 0
    exposedField    SFVec3f    scale                 1 1 1
    exposedField    SFRotation scaleOrientation      0 0 1 0
    exposedField    MFNode     segments              [ ]
    exposedField    MFNode     sites                 [ ]
    exposedField    SFVec3f    translation           0 0 0
    exposedField    SFString   version               "1.1"
    exposedField    MFNode     viewpoints            [ ]
] {
    Transform {
        bboxCenter IS bboxCenter  bboxSize IS bboxSize  center IS center  rotation IS rotation
        scale IS scale  scaleOrientation IS scaleOrientation  translation IS translation
        children [
            Group { children IS viewpoints }
            Group { children IS humanoidBody }
        ]
    }
}
"""
