"""humocap: markerless motion capture from ordinary video by key-frame posing.

The math (rotations, interpolation, skeleton, motion) is imported here; video,
rendering and widgets live in their own modules and load only when used, so
``import humocap`` needs neither OpenCV, PyVista nor ipywidgets.

Conventions are documented once, in :mod:`humocap.rotations` (quaternions (w, x, y, z),
active, radians, intrinsic Euler orders), :mod:`humocap.skeleton` (metres, +Y up,
facing +Z, left +X) and :mod:`humocap.motion` (0-based frame indices, time = frame / fps);
a key's 2D targets (:class:`Target`) are in the pixels of the key file's camera at the
video's full size (:mod:`humocap.targets`).
"""

from . import interpolation, rotations
from ._version import __version__
from .errors import FileFormatError, HumocapError
from .interpolation import METHODS, interpolate_rotations
from .motion import KeyframeSet, KeyWarning, Motion, Pose
from .skeleton import Skeleton, forward_kinematics
from .targets import Target

__all__ = [
    "Skeleton", "forward_kinematics", "Pose", "Motion", "KeyframeSet", "KeyWarning", "Target",
    "METHODS", "interpolate_rotations", "rotations", "interpolation",
    "HumocapError", "FileFormatError", "__version__",
]
