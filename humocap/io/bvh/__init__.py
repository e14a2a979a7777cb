"""BVH motion-capture files (Biovision Hierarchy): read what real files contain, write
files Blender reads back to the same joint positions.

Reading
-------
:func:`load` gives the file's own skeleton and its motion in humocap's conventions
(metres, +Y up, quaternions (w, x, y, z), see :mod:`humocap.rotations`);
:func:`read` also returns a :class:`BvhInfo` saying what was found and guessed.

* **Rotation channels.** A joint's rotation channels, in the order listed, give its
  intrinsic Euler order: ``Zrotation Xrotation Yrotation`` is ``"ZXY"``,
  ``R = Rz(a) @ Rx(b) @ Ry(c)`` with the angles (degrees in the file) in channel order.
  Joints of one file may differ; each keeps its order in ``Skeleton.euler_orders``.  Axes
  with no channel have angle 0 and are appended in x, y, z order (``"ZX"`` → ``"ZXY"``);
  a joint with no rotation channel gets ``"XYZ"``.
* **Position channels** may be on any joint, in any order, interleaved with the
  rotations.  As in Blender's importer (``io_anim_bvh/import_bvh.py`` sets a pose bone's
  location to ``bvh_loc - rest_head_local``, so that the OFFSET cancels out), the values
  *replace* the joint's OFFSET, an axis without a channel counting as 0, and the
  translation comes before the rotations wherever the channels are listed.  So the root's
  world position is its position channels, nothing added; the root OFFSET is only its
  rest position (``Skeleton.offsets[0]``), and a root without position channels stays
  there.  Non-root joints with position channels get per-frame local offsets in
  ``Motion.offsets``.  Joints with no channels at all are fixed.
* **End Sites** are not joints: an End Site's OFFSET is the segment end of its joint.  A
  joint with neither End Site nor children has a zero-length segment.  Segments start at
  the joint and have radius 0.1 × length (drawing only).  Any number of 0 to 6 distinct
  channels per joint is read; the skeleton is not ``symmetric``.
* **Up axis.** ``up_axis="y"`` takes the file as it is.  ``up_axis="z"`` reads a Z-up file
  (+Z up; a standing figure's depth along Y) and turns it into humocap's Y-up world by the
  right-handed map ``(x, y, z) → (x, z, -y)``, a rotation of -90° about X: file +Z becomes
  +Y (up), file +Y becomes -Z, x is kept.  Offsets, End Sites and positions are mapped
  that way, rotations are conjugated (``q → (w, x, z, -y)``), and Euler orders have Y and
  Z swapped (``"ZXY"`` → ``"YXZ"``), so that a rest pose stays the identity.
* **Units.** Lengths are multiplied by ``scale`` into metres.  With ``scale=None`` it is
  guessed from the rest height (extent along the up axis of the rest-pose joints and End
  Sites, file units) by :data:`UNIT_GUESSES`: 100–250 centimetres, 1000–2500 millimetres,
  40–90 inches, 20–40 CMU units (the CMU database's 1/0.45 inch, kept by the common BVH
  conversions of it), anything else metres (with a warning unless it is 0.5–3).  What was
  chosen is in :attr:`BvhInfo.unit` and :attr:`BvhInfo.scale`.
* **Frame rate.** ``fps = 1 / frame_time``, replaced by the nearest of :data:`NICE_FPS`
  (NTSC rates exact: 29.97 is 30000/1001) when within 1e-4 relative, or when the Frame
  Time as written is that rate's frame time rounded to the digits shown and within 1e-3
  relative (``.03333`` is 30 fps, although 1.0001e-4 off).  Otherwise the raw value.
  :attr:`BvhInfo.frame_time` keeps the written value.
* **Text.** UTF-8 (or Latin-1) with or without BOM; LF, CRLF or CR line ends; spaces and
  tabs; blank lines anywhere; keywords and channel names in any case.  A joint name of
  several words is joined with ``_`` (as Blender does).  ``Frames:`` must agree with the
  number of lines of values.  Only one ROOT per file.

Every problem with a file's contents raises :class:`humocap.errors.FileFormatError`
naming the file, the line (``.line``, 1-based) and what was expected: a missing
``HIERARCHY``, ``MOTION``, ``Frames:`` or ``Frame Time:``, an unknown keyword or channel,
a non-number, NaN or infinity, a wrong number of values on a line of motion, unbalanced
braces, a duplicate joint name, a frame count that disagrees with the motion lines.

Limits, checked before anything that size is allocated, each error naming its limit: a
number beyond ±:data:`MAX_VALUE` is out of range; more than :data:`MAX_JOINTS` joints are
not read; ``Frames:`` may not exceed :func:`frame_limit` (frames × joints × 32 bytes ≤
:data:`MAX_MOTION_BYTES`, the memory budget the CSV and H-Anim readers share).  A folder
is a :class:`~humocap.errors.FileFormatError` ("is a folder").

Writing
-------
:func:`save` writes ``HIERARCHY``/``ROOT``/``JOINT``/``End Site``, ``OFFSET``,
``CHANNELS``, ``MOTION``, ``Frames:``, ``Frame Time:`` with tab indents and LF line ends,
Y-up, in metres (Blender's importer default, scale 1).  Channels: ``Xposition Yposition
Zposition`` then the rotations on the root and on every joint whose per-frame offsets
(``Motion.offsets``) differ from its rest offset in some frame; only the rotations
elsewhere.  The rotation channels of a joint follow its Euler order
(``Skeleton.euler_orders``, or ``channel_orders``).  OFFSETs, End Sites (the segment end of
each leaf joint) and the Frame Time are written with the shortest digits that read back
to the same float; motion values with ``precision`` decimals (default 6, like Blender's
exporter).  Angles come from decomposing the quaternions and are unwrapped over frames
(no ±360° jumps); they equal the original file's angles only up to equivalent rotations,
so a load → save → load round trip keeps rotations and positions (to the written
precision), not the angles themselves.  The file is replaced atomically.
"""

from __future__ import annotations

from ...motion import MAX_MOTION_BYTES, MAX_VALUE, frame_limit
from .names import CHANNEL_NAMES, MAX_JOINTS, NICE_FPS, UNIT_GUESSES
from .read import BvhFile, BvhInfo, load, read
from .write import save, unwrapped_angles

__all__ = ["load", "read", "save", "BvhFile", "BvhInfo", "CHANNEL_NAMES", "UNIT_GUESSES",
           "NICE_FPS", "MAX_JOINTS", "MAX_MOTION_BYTES", "MAX_VALUE", "frame_limit", "unwrapped_angles"]
