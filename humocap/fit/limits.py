"""Anatomical joint limits of the built-in humanoid, with their sources.

One job: the table of ranges of motion the fit keeps to (:data:`ANATOMICAL_LIMITS_DEG`)
and :func:`anatomical_limits`, which lays it out as a skeleton's ``limits`` array.

Conventions are those of :mod:`humocap.skeleton`'s ``_LIMITS_DEG``: degrees, per Euler
angle of the joint's own order (XYZ for every joint, intrinsic ``R = Rx(x) Ry(y) Rz(z)``),
``(low, high)``, given for the **left** side; the right side is mirrored (x kept, y and z
negated and swapped).  The humanoid stands with +Y up, faces +Z, its left is +X, limbs
hang along -Y.  So, for the left side:

* hip / shoulder / elbow: **-x** swings the limb forward (flexion), +x backward
  (extension); knee: **+x** bends it (flexion); ankle: +x points the toes down
  (plantarflexion).
* hip / shoulder: **+z** raises the limb sideways (abduction); +y turns its front
  outwards (lateral / external rotation).  Elbow +y: supination (as the forearm hangs
  with the palm facing the thigh, +y turns the palm forward).
* wrist: **-z** bends towards the palm (flexion; the palm faces the thigh, -X), -x
  towards the thumb (radial deviation).
* vl5 (the trunk on the whole body, thoracolumbar spine): +x bends forward (flexion),
  z bends it sideways (lateral flexion, the same range either way), y turns it (axial
  rotation).  skullbase (the head on the trunk, cervical spine):
  +x chin down (flexion).
* ankle: with the foot along +Z, z rolls the sole: -z turns the sole inwards (inversion)
  for the left foot, +z outwards (eversion); y turns the toes in or out.

Sources (active range of motion of healthy adults):

* [AAOS] American Academy of Orthopaedic Surgeons, *Joint Motion: Method of Measuring
  and Recording*, 1965; R. Greene & J. Heckman (eds.), *The Clinical Measurement of
  Joint Motion*, AAOS 1994 — as tabulated in C. C. Norkin & D. J. White, *Measurement
  of Joint Motion: A Guide to Goniometry*, 4th ed., F. A. Davis 2009, Appendix A.
* [N&W] Norkin & White, same book, chapters on each joint (the knee's tibial rotation,
  the subtalar joint and the spine).

Where a source gives no figure for an Euler angle of this rig (a twist the rig puts at
a hinge, the carrying angle of the elbow, the pelvis on the root), the range is a
rig allowance and says so in the table's comment.  Every range has a margin
(:data:`MARGIN_DEG`, 10°) beyond the measured active range: active ranges are averages,
passive ranges are larger, and a posing tool must not refuse a real pose.
"""

from __future__ import annotations

import numpy as np

from ..errors import HumocapError
from ..skeleton import Skeleton

__all__ = ["ANATOMICAL_LIMITS_DEG", "LIMIT_SOURCES", "MARGIN_DEG", "anatomical_limits"]

#: Margin (degrees) added on each side of every measured range.
MARGIN_DEG = 10.0

#: Left-side ranges, degrees, per Euler angle (x, y, z) of order XYZ, before the margin.
#: ``None`` for the whole body (any orientation).
ANATOMICAL_LIMITS_DEG: dict[str, tuple[tuple[float, float], ...] | None] = {
    "HumanoidRoot": None,
    # pelvis on the whole body: the root carries the pelvis, this joint only takes up the
    # small tilt the retargeted captures put here (rig allowance)
    "sacroiliac": ((-20, 20), (-20, 20), (-20, 20)),
    # hip: flexion 120, extension 30, medial/lateral rotation 45/45, adduction 30,
    # abduction 45 [AAOS]
    "l_hip": ((-120, 30), (-45, 45), (-30, 45)),
    # knee: flexion 135 [AAOS], extension 0 (+10 hyperextension allowance [N&W]); tibial
    # rotation at a flexed knee about 30 each way [N&W]; varus/valgus: rig allowance 5
    "l_knee": ((-10, 135), (-30, 30), (-5, 5)),
    # ankle: dorsiflexion 20, plantarflexion 50 [AAOS]; toe-out/in (forefoot abduction /
    # adduction) 10/20 [N&W]; inversion 35, eversion 15 [AAOS]
    "l_ankle": ((-20, 50), (-20, 10), (-35, 15)),
    # thoracolumbar spine: flexion 80, extension 25, rotation 45, lateral flexion 35 [AAOS]
    "vl5": ((-25, 80), (-45, 45), (-35, 35)),
    # cervical spine: flexion 45, extension 45, rotation 60, lateral flexion 45 [AAOS]
    "skullbase": ((-45, 45), (-60, 60), (-45, 45)),
    # shoulder: flexion 180, extension 60 [AAOS]; medial rotation 70, lateral rotation 90
    # [AAOS]; abduction 180 [AAOS], adduction (across the body) 30 [N&W]
    "l_shoulder": ((-180, 60), (-70, 90), (-30, 180)),
    # elbow: flexion 150, extension 0 (+5 hyperextension [N&W]) [AAOS]; forearm pronation
    # 80, supination 80 [AAOS] (the rig twists the forearm at the elbow); carrying angle:
    # rig allowance 10
    "l_elbow": ((-150, 5), (-80, 80), (-10, 10)),
    # wrist: radial deviation 20, ulnar deviation 30 [AAOS]; twist: none at the wrist
    # (pronation is the elbow's; rig allowance 15); flexion 80, extension 70 [AAOS]
    "l_wrist": ((-20, 30), (-15, 15), (-80, 70)),
}

#: The sources the table cites, by key.
LIMIT_SOURCES = {
    "AAOS": "American Academy of Orthopaedic Surgeons, Joint Motion: Method of Measuring and "
            "Recording (1965); Greene & Heckman, The Clinical Measurement of Joint Motion (AAOS 1994); "
            "as tabulated in Norkin & White, Measurement of Joint Motion, 4th ed. (2009), Appendix A",
    "N&W": "C. C. Norkin & D. J. White, Measurement of Joint Motion: A Guide to Goniometry, "
           "4th ed., F. A. Davis (2009)",
}


def _mirror(name: str) -> str | None:
    if name.startswith("l_"):
        return "r_" + name[2:]
    if name.startswith("r_"):
        return "l_" + name[2:]
    return None


def anatomical_limits(skeleton: Skeleton, margin_deg: float = MARGIN_DEG) -> np.ndarray:
    """The table as a ``limits`` array (J, 3, 2) in radians for ``skeleton``.

    Joints the table does not name keep the skeleton's own limits; right-side joints take
    the mirrored left-side range (x kept; y and z negated and swapped).  Each range is
    widened by ``margin_deg`` on both sides.  Raises :class:`HumocapError` for a joint
    whose Euler order is not XYZ (the table is written for that order).
    """
    if not isinstance(skeleton, Skeleton):
        raise HumocapError(f"skeleton: expected a humocap.Skeleton, got {type(skeleton).__name__}")
    if not np.isfinite(margin_deg) or margin_deg < 0:
        raise HumocapError(f"margin_deg: expected a margin >= 0 degrees, got {margin_deg!r}")
    out = np.array(skeleton.limits, dtype=float)
    for j, name in enumerate(skeleton.joint_names):
        key = name if name in ANATOMICAL_LIMITS_DEG else _mirror(name)
        if key not in ANATOMICAL_LIMITS_DEG:
            continue
        table = ANATOMICAL_LIMITS_DEG[key]
        if table is None:
            out[j] = [[-np.inf, np.inf]] * 3
            continue
        if skeleton.euler_orders[j] != "XYZ":
            raise HumocapError(f"{name}: the anatomical limits are written for Euler order XYZ, "
                               f"the skeleton uses {skeleton.euler_orders[j]}")
        lim = np.radians(np.array(table, dtype=float))
        lim[:, 0] -= np.radians(margin_deg)
        lim[:, 1] += np.radians(margin_deg)
        if key != name:          # the right side: mirrored in x
            lim[1:] = -lim[1:, ::-1]
        out[j] = lim
    return out
