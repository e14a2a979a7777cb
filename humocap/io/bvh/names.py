"""The BVH format's names and numbers that its reader and writer share: channel names, the
units tried for a file's scale, the frame rates a Frame Time rounds to, the joint limit."""

from __future__ import annotations

__all__ = ["CHANNEL_NAMES", "UNIT_GUESSES", "NICE_FPS", "MAX_JOINTS", "ROTATION_CHANNELS"]

CHANNEL_NAMES = ("Xposition", "Yposition", "Zposition", "Xrotation", "Yrotation", "Zrotation")

#: (unit, metres per unit, lowest and highest rest height in that unit) tried in turn
#: when ``scale=None``; a rest height that fits none is read as metres.
UNIT_GUESSES = (
    ("centimetres", 0.01, 100.0, 250.0),
    ("millimetres", 0.001, 1000.0, 2500.0),
    ("inches", 0.0254, 40.0, 90.0),
    ("CMU units", 0.0254 / 0.45, 20.0, 40.0),
)

#: Frame rates a Frame Time is rounded to when it is that close (see the module notes).
NICE_FPS = tuple(sorted(
    [1.0, 2.0, 5.0, 6.0, 8.0, 10.0, 12.0, 15.0, 20.0, 24.0, 25.0, 30.0, 48.0, 50.0, 60.0,
     72.0, 90.0, 96.0, 100.0, 120.0, 144.0, 150.0, 180.0, 200.0, 240.0, 250.0, 300.0,
     360.0, 480.0, 500.0, 960.0, 1000.0]
    + [r * 1000.0 / 1001.0 for r in (24.0, 30.0, 60.0, 120.0, 240.0)]))

#: Most joints read from a BVH file: more than any rig has (fingers and face rigs have a few
#: hundred), and the most that load in well under a second.
MAX_JOINTS = 4096



#: The rotation channel of each axis letter.
ROTATION_CHANNELS = {"X": "Xrotation", "Y": "Yrotation", "Z": "Zrotation"}
