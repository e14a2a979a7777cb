"""A pinhole camera: intrinsics from the image size and a focal length, and a pose.

Conventions (OpenCV's, so that OpenCV and humocap agree to the last digit):

* **Camera axes**: x right, y down, z forward (along the optical axis).  A point in front
  of the camera has positive depth ``z``.
* **Extrinsics** map the world into the camera: ``x_cam = rotation @ x_world +
  translation`` (``rotation`` is the world→camera rotation, a proper 3×3 rotation
  matrix; the camera centre in the world is ``-rotation.T @ translation``).  The world
  is humocap's: metres, **+Y up** (see :mod:`humocap.skeleton`).
* **Intrinsics**: square pixels, one focal length ``focal`` in pixels (fx = fy), the
  principal point ``(cx, cy)`` in pixels, no skew, no lens distortion.  Pixel centres
  sit at integer coordinates: the top-left pixel covers ``[-0.5, 0.5]²`` and the image
  centre is ``((width - 1) / 2, (height - 1) / 2)``, the default principal point.
* **Projection**: ``u = focal · x / z + cx``, ``v = focal · y / z + cy``, the same as
  ``cv2.projectPoints`` with ``K = [[f, 0, cx], [0, f, cy], [0, 0, 1]]`` and zero
  distortion.

No calibration is needed: :meth:`Camera.default` gives a plausible phone/TV lens that
sees a standing person, and the focal length (the zoom) can be adjusted with
:meth:`Camera.with_focal`.  A :class:`Camera` is immutable; the ``with_*`` and
:meth:`~Camera.look_at` methods return new cameras.  It needs only numpy.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from ._validation import check_array
from .errors import HumocapError

__all__ = ["Camera"]

_FIELDS = ("width", "height", "focal", "cx", "cy", "rotation", "translation")
_ROTATION_TOL = 1e-6


def _frozen(a: np.ndarray) -> np.ndarray:
    a = np.array(a, dtype=np.float64)
    a.setflags(write=False)
    return a


def _number(value: object, name: str) -> float:
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or not math.isfinite(value):
        raise HumocapError(f"{name}: expected a finite number, got {value!r}")
    return float(value)


def _size(value: object, name: str) -> int:
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or not (
            isinstance(value, numbers.Integral) or (math.isfinite(value) and float(value).is_integer())):
        raise HumocapError(f"{name}: expected a whole number of pixels, got {value!r}")
    # typeshed's numbers.Real has no __int__ (its __trunc__ returns an "integral-like", not int)
    pixels = int(value)  # type: ignore[call-overload]
    if pixels < 1:
        raise HumocapError(f"{name}: expected at least 1 pixel, got {value!r}")
    return pixels


def _unit(v: np.ndarray, name: str) -> np.ndarray:
    n = np.linalg.norm(v)
    if n < 1e-12:
        raise HumocapError(name)
    return v / n


@dataclass(frozen=True, eq=False)
class Camera:
    """A pinhole camera with OpenCV axes (see the module documentation).

    Parameters
    ----------
    width, height : int
        Image size in pixels.
    focal : float
        Focal length in pixels (fx = fy), > 0.
    cx, cy : float, optional
        Principal point in pixels; default the image centre ``((W-1)/2, (H-1)/2)``.
    rotation : array_like, shape (3, 3), optional
        World→camera rotation (``x_cam = rotation @ x_world + translation``); default
        the identity: looking along world +Z with world +Y *down* in the image (place
        cameras with :meth:`default` or :meth:`look_at` instead).
    translation : array_like, shape (3,), optional
        World→camera translation, metres; default zero.

    Raises
    ------
    humocap.errors.HumocapError
        Naming the field, for a non-positive size or focal length, a non-finite value or
        a rotation that is not orthonormal with determinant +1 (to 1e-6).

    Examples
    --------
    >>> cam = Camera(640, 480, focal=500.0)
    >>> cam.project([0.0, 0.0, 2.0])          # on the optical axis: the image centre
    array([319.5, 239.5])
    >>> cam.project([0.2, -0.1, 2.0])
    array([369.5, 214.5])
    """

    width: int
    height: int
    focal: float
    cx: float = None  # type: ignore[assignment]
    cy: float = None  # type: ignore[assignment]
    # None means "identity" / "zero": __post_init__ replaces it with a frozen array
    rotation: np.ndarray = field(default=None)  # type: ignore[arg-type]
    translation: np.ndarray = field(default=None)  # type: ignore[arg-type]

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        width, height = _size(self.width, "width"), _size(self.height, "height")
        focal = _number(self.focal, "focal")
        if focal <= 0:
            raise HumocapError(f"focal: expected a focal length > 0 pixels, got {self.focal!r}")
        cx = (width - 1) / 2 if self.cx is None else _number(self.cx, "cx")
        cy = (height - 1) / 2 if self.cy is None else _number(self.cy, "cy")
        rot = np.eye(3) if self.rotation is None else check_array(self.rotation, "rotation", (3, 3))
        if rot.shape != (3, 3):
            raise HumocapError(f"rotation: expected shape (3, 3), got {rot.shape}")
        if np.abs(rot @ rot.T - np.eye(3)).max() > _ROTATION_TOL or np.linalg.det(rot) < 0:
            raise HumocapError("rotation: expected a rotation matrix (orthonormal, determinant +1)")
        t = np.zeros(3) if self.translation is None else check_array(self.translation, "translation", 3)
        if t.shape != (3,):
            raise HumocapError(f"translation: expected shape (3,), got {t.shape}")
        for name, value in (("width", width), ("height", height), ("focal", focal), ("cx", cx),
                            ("cy", cy), ("rotation", _frozen(rot)), ("translation", _frozen(t))):
            set_(self, name, value)

    # --------------------------------------------------------------- construction
    @classmethod
    def default(cls, width: int, height: int, fov_deg: float = 60.0, *,
                subject_height: float = 1.75) -> Camera:
        """A camera that sees a person standing at the origin, full height.

        The field of view ``fov_deg`` is measured along the longer image side (60° is a
        typical phone or TV lens).  The camera stands on the +Z side at 1.1 m (about
        chest height), looks towards −Z at the middle of a ``subject_height`` humanoid
        (world +Y up on the image), and is far enough for the whole body to fill about
        80 % of the image height, so the humanoid's left (+X) is on the image right.

        Examples
        --------
        >>> cam = Camera.default(640, 360)
        >>> round(cam.fov_deg[0], 6), round(float(cam.position[2]), 3)
        (60.0, 3.368)
        """
        fov = _number(fov_deg, "fov_deg")
        if not 0 < fov < 180:
            raise HumocapError(f"fov_deg: expected an angle between 0 and 180 degrees, got {fov_deg!r}")
        h = _number(subject_height, "subject_height")
        if h <= 0:
            raise HumocapError(f"subject_height: expected a height > 0 metres, got {subject_height!r}")
        width, height = _size(width, "width"), _size(height, "height")
        focal = max(width, height) / 2 / math.tan(math.radians(fov) / 2)
        half_height = (height / 2) / focal                 # tan of the vertical half angle
        distance = (h / 2) / (0.8 * half_height)          # the body spans 80 % of the height
        target = np.array([0.0, h / 2, 0.0])
        eye = np.array([0.0, 1.1 * h / 1.75, distance])
        return cls(width, height, focal).look_at(eye, target)

    def look_at(self, eye: npt.ArrayLike, target: npt.ArrayLike,
                up: npt.ArrayLike = (0.0, 1.0, 0.0)) -> Camera:
        """The same intrinsics, placed at ``eye`` looking at ``target``.

        Parameters
        ----------
        eye, target : array_like, shape (3,)
            Camera centre and a point on the optical axis (world, metres).
        up : array_like, shape (3,)
            World direction that appears up in the image (image −y); default +Y.

        Raises
        ------
        humocap.errors.HumocapError
            If ``eye == target`` or ``up`` is parallel to the viewing direction.
        """
        eye = check_array(eye, "eye", 3)
        target = check_array(target, "target", 3)
        up = check_array(up, "up", 3)
        if eye.shape != (3,) or target.shape != (3,) or up.shape != (3,):
            raise HumocapError("look_at: eye, target and up must each have shape (3,)")
        z = _unit(target - eye, "look_at: eye and target are the same point")
        x = _unit(np.cross(z, up), "look_at: up is parallel to the viewing direction")
        y = np.cross(z, x)                               # image down: -up, made orthogonal
        rot = np.stack([x, y, z])                        # rows: camera axes in world coordinates
        return Camera(self.width, self.height, self.focal, self.cx, self.cy, rot, -rot @ eye)

    def with_focal(self, focal: float) -> Camera:
        """A copy with another focal length (a zoom: the principal point stays put)."""
        return Camera(self.width, self.height, focal, self.cx, self.cy, self.rotation, self.translation)

    def with_fov(self, fov_deg: float) -> Camera:
        """A copy whose field of view along the longer image side is ``fov_deg`` degrees."""
        fov = _number(fov_deg, "fov_deg")
        if not 0 < fov < 180:
            raise HumocapError(f"fov_deg: expected an angle between 0 and 180 degrees, got {fov_deg!r}")
        return self.with_focal(max(self.width, self.height) / 2 / math.tan(math.radians(fov) / 2))

    def scaled(self, width: int, height: int) -> Camera:
        """The same view on an image of another size (e.g. a smaller display copy).

        Pixel edges scale with the image: ``cx' = (cx + 0.5) · width / W - 0.5`` (and so
        for ``cy``), ``focal' = focal · width / W``.  Keep the aspect ratio: with one
        focal length the vertical scale follows the horizontal one.
        """
        sx = _size(width, "width") / self.width
        sy = _size(height, "height") / self.height
        return Camera(width, height, self.focal * sx, (self.cx + 0.5) * sx - 0.5, (self.cy + 0.5) * sy - 0.5,
                      self.rotation, self.translation)

    def with_pose(self, rotation: npt.ArrayLike, translation: npt.ArrayLike) -> Camera:
        """A copy with other extrinsics (world→camera ``rotation`` and ``translation``)."""
        # __post_init__ checks and converts any array-like (or None) to a frozen float64 array
        return Camera(self.width, self.height, self.focal, self.cx, self.cy,
                      rotation, translation)  # type: ignore[arg-type]

    # --------------------------------------------------------------- queries
    @property
    def size(self) -> tuple[int, int]:
        """``(width, height)`` in pixels."""
        return self.width, self.height

    @property
    def intrinsic_matrix(self) -> np.ndarray:
        """``K = [[f, 0, cx], [0, f, cy], [0, 0, 1]]``, OpenCV's camera matrix."""
        return np.array([[self.focal, 0.0, self.cx], [0.0, self.focal, self.cy], [0.0, 0.0, 1.0]])

    @property
    def position(self) -> np.ndarray:
        """The camera centre in the world, ``-rotation.T @ translation``, shape (3,)."""
        return -self.rotation.T @ self.translation

    @property
    def fov_deg(self) -> tuple[float, float]:
        """Full horizontal and vertical fields of view, degrees (image edges, not pixel centres)."""
        return (math.degrees(2 * math.atan(self.width / 2 / self.focal)),
                math.degrees(2 * math.atan(self.height / 2 / self.focal)))

    def to_camera(self, points: npt.ArrayLike) -> np.ndarray:
        """World points ``(..., 3)`` in camera coordinates ``(..., 3)``."""
        p = check_array(points, "points", 3)
        return p @ self.rotation.T + self.translation

    def depth(self, points: npt.ArrayLike) -> np.ndarray:
        """Depth ``z`` along the optical axis of world points ``(..., 3)``: shape (...)."""
        return self.to_camera(points)[..., 2]

    def project(self, points: npt.ArrayLike) -> np.ndarray:
        """Pixel coordinates ``(..., 2)`` (u right, v down) of world points ``(..., 3)``.

        Points at or behind the camera centre (depth <= 0) have no image: NaN.
        """
        pc = self.to_camera(points)
        z = pc[..., 2:]
        with np.errstate(divide="ignore", invalid="ignore"):
            uv = self.focal * pc[..., :2] / z + np.array([self.cx, self.cy])
        return np.where(z > 0, uv, np.nan)

    # --------------------------------------------------------------- files
    def to_dict(self) -> dict:
        """A JSON-ready dict of the seven fields (pixels, metres, row-major rotation)."""
        return {"width": self.width, "height": self.height, "focal": self.focal,
                "cx": self.cx, "cy": self.cy, "rotation": self.rotation.tolist(),
                "translation": self.translation.tolist()}

    @classmethod
    def from_dict(cls, d: dict) -> Camera:
        """The camera :meth:`to_dict` described; raises :class:`HumocapError` naming a bad field."""
        if not isinstance(d, dict):
            raise HumocapError(f"camera: expected a dict, got {type(d).__name__}")
        missing = [k for k in _FIELDS if k not in d]
        unknown = sorted(set(d) - set(_FIELDS))
        if missing:
            raise HumocapError(f"camera: missing field {missing[0]!r}")
        if unknown:
            raise HumocapError(f"camera: unknown field {unknown[0]!r} (fields are {', '.join(_FIELDS)})")
        for name in _FIELDS:  # None would silently mean "the default" to the constructor
            if d[name] is None:
                raise HumocapError(f"{name}: expected a value, got None")
        return cls(**{k: d[k] for k in _FIELDS})

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Camera):
            return NotImplemented
        return (self.size == other.size and (self.focal, self.cx, self.cy) == (other.focal, other.cx, other.cy)
                and np.array_equal(self.rotation, other.rotation)
                and np.array_equal(self.translation, other.translation))

    __hash__ = None  # type: ignore[assignment]

    def __repr__(self) -> str:
        x, y, z = self.position
        return (f"Camera({self.width}x{self.height}, focal {self.focal:.1f} px, "
                f"at ({x:.3f}, {y:.3f}, {z:.3f}) m)")
