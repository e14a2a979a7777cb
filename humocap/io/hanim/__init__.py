"""H-Anim humanoids and their animation: X3D (XML) and VRML97 export, X3D import.

The H-Anim model is the method's own format: a tree of Joints, each a Transform about its
centre, with Segments (geometry) and Sites (named points); animation is a ``TimeSensor``
driving one ``OrientationInterpolator`` per joint and a ``PositionInterpolator`` for the
root, connected by ROUTEs.

Conventions
-----------
* The H-Anim frame is humocap's world frame (:mod:`humocap.skeleton`): metres, **+Y up**,
  the humanoid faces **+Z**, its left is **+X**; the rest pose (every rotation the
  identity) is the H-Anim default pose, standing with the arms down.
* A Joint is a Transform with centre ``C``: ``child = T · C · R · -C``.  Joint ``center``
  fields are the joints' **rest positions in the humanoid's frame** (not offsets from the
  parent), ``rotation`` is humocap's **local** rotation (relative to the parent, about the
  joint centre), so nesting the Joints reproduces :func:`humocap.forward_kinematics`
  exactly.  ``translation`` is ``position - rest position`` on HumanoidRoot (the whole
  body's translation) and ``offset - rest offset`` on a joint whose offset varies
  (``Motion.offsets``, e.g. BVH position channels); it is written only where it moves.
* SFRotation is ``axis_x axis_y axis_z angle`` (radians, angle in [0, pi]) from
  quaternions (w, x, y, z).  An interpolator's ``key`` is the TimeSensor's fraction:
  frame ``f`` of a clip of ``n`` frames at ``fps`` is ``key = f / (n - 1)`` with
  ``cycleInterval = (n - 1) / fps`` (one frame's time for a one-frame clip).
* Joint DEF names are ``hanim_`` + name (the H-Anim convention), Segment DEFs ``hanim_`` +
  segment name; names that are not identifiers are made so (``_`` for other characters).

Modules
-------
* :mod:`~humocap.io.hanim.names`: H-Anim names, versions and the VRML PROTO table, and
  what a file plays from its keys (shared by both directions);
* :mod:`~humocap.io.hanim.write`: :func:`save_x3d` and :func:`save_vrml`, the export (how
  key frames become a file that replays humocap's interpolation);
* :mod:`~humocap.io.hanim.read`: :func:`load_x3d` and :func:`read_x3d`, the import (how a
  file's interpolators become key frames; safety and limits).

Every name is importable from ``humocap.io.hanim`` itself.
"""

from __future__ import annotations

from .names import HANIM_JOINT_NAMES, HANIM_VERSION, VRML_PROTOS, X3D_VERSION
from .read import MAX_DEPTH, MAX_FRAMES, HanimFile, HanimImportInfo, load_x3d, read_x3d
from .write import MAX_ARC, save_vrml, save_x3d

__all__ = [
    "HANIM_JOINT_NAMES",
    "HANIM_VERSION",
    "MAX_ARC",
    "MAX_DEPTH",
    "MAX_FRAMES",
    "VRML_PROTOS",
    "X3D_VERSION",
    "HanimFile",
    "HanimImportInfo",
    "load_x3d",
    "read_x3d",
    "save_vrml",
    "save_x3d",
]
