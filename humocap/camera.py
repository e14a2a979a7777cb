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
:meth:`Camera.with_focal` (``about=`` a point of the model keeps that point where it is in
the image).  A :class:`Camera` is immutable; the ``with_*`` and :meth:`~Camera.look_at`
methods return new cameras.  It needs only numpy.

The editor's camera and subject controls:

* :class:`Placement` describes a camera by where it stands around the subject: its height
  above the floor (world y = 0, where the rest pose's soles are), its horizontal distance
  to the subject's vertical axis, its tilt, and its heading, pan and roll; it converts to
  and from a camera's ``rotation`` and ``translation``.
* :func:`place_at_pixel` moves the subject (its root position) so that a point of it (the
  pelvis, the feet) lands on a clicked pixel, at the same depth; :func:`place_on_floor`
  puts a foot point where the pixel's ray meets the floor; :func:`move_to_depth` moves the
  subject along the ray through a point of it, which changes its size in the image but not
  where that point is.  They return the new root position: a translation of the root moves
  every point of the model by the same vector.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from ._validation import check_array
from .errors import HumocapError

__all__ = ["Camera", "Placement", "move_to_depth", "place_at_pixel", "place_on_floor"]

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


def _point(value: npt.ArrayLike, name: str) -> np.ndarray:
    p = check_array(value, name, 3)
    if p.shape != (3,):
        raise HumocapError(f"{name}: expected one point, shape (3,), got {p.shape}")
    return p


def _pixel(value: npt.ArrayLike, name: str = "pixel") -> np.ndarray:
    uv = check_array(value, name, 2)
    if uv.shape != (2,):
        raise HumocapError(f"{name}: expected one pixel (u, v), shape (2,), got {uv.shape}")
    return uv


def _camera(value: object) -> Camera:
    if not isinstance(value, Camera):
        raise HumocapError(f"camera: expected a Camera, got {type(value).__name__}")
    return value


def _rot_x(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def _rot_y(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def _rot_z(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _wrap(a: float) -> float:
    """An angle in (-pi, pi]."""
    w = math.remainder(a, 2 * math.pi)
    return math.pi if w == -math.pi else w


#: Camera axes (x right, y down, z forward) in the world for a level camera looking along
#: -Z: image right is world +X, image down world -Y (the columns are the camera's axes).
_LOOK_MINUS_Z = np.diag([1.0, -1.0, -1.0])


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

    def with_focal(self, focal: float, *, about: npt.ArrayLike | None = None) -> Camera:
        """A copy with another focal length: a zoom.

        Without ``about`` the image scales about the principal point, which stays put.
        With ``about`` (a world point of the model, e.g. its pelvis) the image scales about
        that point's pixel instead, which stays where it is (to rounding): the camera
        slides parallel to its image plane, keeping its orientation and the point's depth,
        so points at that depth scale by ``focal / self.focal`` about it.  This is the zoom
        a user expects while aligning the model: its size changes, its place does not.

        Raises
        ------
        humocap.errors.HumocapError
            For a focal length that is not a finite number > 0, or an ``about`` that is
            not a finite point (3,) in front of the camera.

        Examples
        --------
        >>> cam = Camera.default(640, 360)
        >>> pelvis = [0.2, 0.93, 0.0]
        >>> np.round(cam.project(pelvis), 6), np.round(cam.with_focal(800.0, about=pelvis).project(pelvis), 6)
        (array([352.376788, 170.478992]), array([352.376788, 170.478992]))
        """
        if about is None:
            return Camera(self.width, self.height, focal, self.cx, self.cy, self.rotation, self.translation)
        new = _number(focal, "focal")
        if new <= 0:
            raise HumocapError(f"focal: expected a focal length > 0 pixels, got {focal!r}")
        p = self.to_camera(_point(about, "about"))
        if not p[2] > 0:
            raise HumocapError(f"about: the point is not in front of the camera (depth {p[2]:.6g} m)")
        shift = np.array([p[0], p[1], 0.0]) * (self.focal / new - 1.0)
        return Camera(self.width, self.height, new, self.cx, self.cy, self.rotation, self.translation + shift)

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

    def ray(self, pixels: npt.ArrayLike) -> np.ndarray:
        """Unit world directions ``(..., 3)`` from the camera centre through ``pixels`` ``(..., 2)``.

        Every pixel has a ray in front of the camera (depth > 0 along it).
        """
        uv = check_array(pixels, "pixel", 2)
        d = np.concatenate([(uv - [self.cx, self.cy]) / self.focal, np.ones(uv.shape[:-1] + (1,))], axis=-1)
        d = d @ self.rotation                              # rotation.T @ d, batched
        return d / np.linalg.norm(d, axis=-1, keepdims=True)

    def unproject(self, pixels: npt.ArrayLike, depth: npt.ArrayLike) -> np.ndarray:
        """World points ``(..., 3)`` seen at ``pixels`` ``(..., 2)`` at ``depth`` ``(...)``
        metres along the optical axis: the inverse of :meth:`project` and :meth:`depth`.

        >>> cam = Camera.default(640, 360)
        >>> p = np.array([0.3, 1.2, -0.4])
        >>> bool(np.allclose(cam.unproject(cam.project(p), cam.depth(p)), p))
        True
        """
        uv = check_array(pixels, "pixel", 2)
        z = check_array(depth, "depth")
        if np.any(z <= 0):
            raise HumocapError(f"depth: expected depths > 0 metres (in front of the camera), got {np.min(z):.6g}")
        z = z[..., None]
        pc = np.concatenate([(uv - [self.cx, self.cy]) / self.focal * z,
                             np.broadcast_to(z, np.broadcast_shapes(uv.shape[:-1] + (1,), z.shape))], axis=-1)
        return (pc - self.translation) @ self.rotation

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


# ----------------------------------------------------------------------------- placement
@dataclass(frozen=True)
class Placement:
    """Where a camera stands around the subject, and where it points: the editor's
    camera controls.  Angles in radians, lengths in metres; world +Y up, floor at y = 0.

    Parameters
    ----------
    height : float
        The camera centre's height above the floor (world y).
    distance : float
        Horizontal distance from the camera centre to the subject's vertical axis, > 0.
    tilt : float
        Pitch, strictly between -pi/2 and pi/2: positive looks down.
    heading : float
        Where the camera stands around the subject, seen from above: 0 on the subject's
        +Z side (in front of the rest pose, as :meth:`Camera.default`), positive towards
        +X (the rest pose's left): the camera centre is ``subject + distance · (sin heading,
        ·, cos heading)``.
    pan : float
        Yaw from looking at the subject's axis: 0 points the optical axis (seen from above)
        at it, so the axis is on the image's centre column when ``roll`` is 0; positive
        turns the camera right (the subject moves left in the image).
    roll : float
        About the optical axis: positive turns the camera clockwise as seen from behind it,
        so the picture turns counter-clockwise (a point right of the centre moves up).

    The camera's axes in the world are ``Ry(heading - pan) · diag(1, -1, -1) · Rx(-tilt) ·
    Rz(roll)`` (columns x right, y down, z forward; ``diag(1, -1, -1)`` is a level camera
    looking along -Z).  :meth:`pose` and :meth:`from_camera` convert exactly (to rounding)
    for any camera not on the subject's vertical axis and not looking straight up or down.

    Examples
    --------
    >>> cam = Camera.default(640, 360)
    >>> p = Placement.from_camera(cam, subject=[0.0, 0.0, 0.0])
    >>> round(p.height, 3), round(p.distance, 3), round(math.degrees(p.tilt), 2)
    (1.1, 3.368, 3.82)
    >>> [round(math.degrees(a), 9) + 0.0 for a in (p.heading, p.pan, p.roll)]
    [0.0, 0.0, 0.0]
    >>> again = p.camera(cam, subject=[0.0, 0.0, 0.0])
    >>> bool(np.allclose(again.rotation, cam.rotation) and np.allclose(again.translation, cam.translation))
    True
    """

    height: float
    distance: float
    tilt: float
    heading: float = 0.0
    pan: float = 0.0
    roll: float = 0.0

    def __post_init__(self) -> None:
        for name in ("height", "distance", "tilt", "heading", "pan", "roll"):
            object.__setattr__(self, name, _number(getattr(self, name), name))
        if self.distance <= 0:
            raise HumocapError(f"distance: expected a horizontal distance > 0 metres from the subject, "
                               f"got {self.distance!r}")
        if not abs(self.tilt) < math.pi / 2:
            raise HumocapError(f"tilt: expected an angle strictly between -pi/2 and pi/2 radians "
                               f"(-90 and 90 degrees), got {self.tilt!r}")

    @classmethod
    def aimed(cls, height: float, distance: float, target_height: float, *, heading: float = 0.0) -> Placement:
        """A level camera (no pan or roll) whose optical axis passes through the point
        ``target_height`` metres up the subject's axis: the tilt that looks at it.

        >>> p = Placement.aimed(1.6, 4.0, 1.6)
        >>> p.tilt
        0.0
        """
        h, d, y = _number(height, "height"), _number(distance, "distance"), _number(target_height, "target_height")
        if d <= 0:
            raise HumocapError(f"distance: expected a horizontal distance > 0 metres from the subject, "
                               f"got {distance!r}")
        return cls(h, d, math.atan2(h - y, d), heading)

    def camera_axes(self) -> np.ndarray:
        """The camera's axes in the world, columns x right, y down, z forward (3, 3)."""
        return (_rot_y(self.heading - self.pan) @ _LOOK_MINUS_Z @ _rot_x(-self.tilt) @ _rot_z(self.roll))

    def centre(self, subject: npt.ArrayLike) -> np.ndarray:
        """The camera centre in the world (3,), for a subject whose vertical axis passes
        through ``subject`` (a world point; only its x and z count)."""
        s = _point(subject, "subject")
        return np.array([s[0] + self.distance * math.sin(self.heading), self.height,
                         s[2] + self.distance * math.cos(self.heading)])

    def pose(self, subject: npt.ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """The camera's ``(rotation, translation)``, world to camera, as :class:`Camera` takes them."""
        rot = self.camera_axes().T
        return rot, -rot @ self.centre(subject)

    def camera(self, camera: Camera, subject: npt.ArrayLike) -> Camera:
        """``camera`` (its intrinsics) placed here, for the subject at ``subject``."""
        return _camera(camera).with_pose(*self.pose(subject))

    @classmethod
    def from_camera(cls, camera: Camera, subject: npt.ArrayLike) -> Placement:
        """The placement of ``camera`` around a subject whose vertical axis passes
        through ``subject`` (a world point, e.g. the root or the pelvis; only x and z count).

        Raises
        ------
        humocap.errors.HumocapError
            If the camera stands on the subject's vertical axis (distance 0: no heading),
            or looks straight up or down (no pan or roll apart).
        """
        cam = _camera(camera)
        s = _point(subject, "subject")
        c = cam.position
        dx, dz = c[0] - s[0], c[2] - s[2]
        distance = math.hypot(dx, dz)
        if distance < 1e-9:
            raise HumocapError("subject: the camera stands on the subject's vertical axis (distance 0), "
                               "so its heading is undefined")
        axes = cam.rotation.T                                   # columns: camera axes in the world
        f = axes[:, 2]
        horizontal = math.hypot(f[0], f[2])
        if horizontal < 1e-9:
            raise HumocapError("camera: it looks straight up or down (tilt ±90°), so its pan and roll "
                               "are not apart")
        tilt = math.atan2(-f[1], horizontal)
        yaw = math.atan2(-f[0], -f[2])
        m = _rot_x(tilt) @ _LOOK_MINUS_Z @ _rot_y(-yaw) @ axes   # = Rz(roll)
        roll = math.atan2(m[1, 0], m[0, 0])
        heading = math.atan2(dx, dz)
        return cls(float(c[1]), distance, tilt, heading, _wrap(heading - yaw), roll)


# ----------------------------------------------------------------------------- the subject
def _anchor_depth(camera: Camera, anchor: np.ndarray) -> float:
    z = float(camera.depth(anchor))
    if not z > 0:
        raise HumocapError(f"anchor: the point is not in front of the camera (depth {z:.6g} m)")
    return z


def place_at_pixel(camera: Camera, root_position: npt.ArrayLike, anchor: npt.ArrayLike,
                   pixel: npt.ArrayLike) -> np.ndarray:
    """The root position that puts the model's ``anchor`` on ``pixel``, at its current depth.

    Parameters
    ----------
    camera : Camera
    root_position : array_like, shape (3,)
        The pose's root position (world, metres).
    anchor : array_like, shape (3,)
        The world position, in that pose, of the point the user placed: the pelvis, or the
        feet (e.g. the midpoint of the two heels), from :func:`humocap.forward_kinematics`.
    pixel : array_like, shape (2,)
        Where the user clicked, ``(u, v)`` in :class:`Camera` pixels.

    Returns
    -------
    ndarray, shape (3,)
        The new root position: the whole model moves along the plane of constant depth
        through the anchor, so its size in the image stays and the anchor lands on the pixel.

    Raises
    ------
    humocap.errors.HumocapError
        Naming the argument: a non-finite value or a wrong shape, or an anchor at or
        behind the camera.

    Examples
    --------
    >>> cam = Camera.default(640, 360)
    >>> root = np.array([0.0, 0.93, 0.0])
    >>> new = place_at_pixel(cam, root, root, [400.0, 180.0])
    >>> np.round(cam.project(new), 9), bool(np.isclose(cam.depth(new), cam.depth(root)))
    (array([400., 180.]), True)
    """
    cam = _camera(camera)
    root, a, uv = _point(root_position, "root_position"), _point(anchor, "anchor"), _pixel(pixel)
    target = cam.unproject(uv, _anchor_depth(cam, a))
    return root + (target - a)


def move_to_depth(camera: Camera, root_position: npt.ArrayLike, anchor: npt.ArrayLike,
                  depth: float) -> np.ndarray:
    """The root position that moves the model along the ray through its ``anchor`` to
    ``depth`` metres (along the optical axis): it changes size, the anchor keeps its pixel.

    Parameters as :func:`place_at_pixel`; ``depth`` > 0.  A depth smaller than the anchor's
    brings the model closer (bigger in the image), by the factor ``old depth / depth``.

    Examples
    --------
    >>> cam = Camera.default(640, 360)
    >>> root = np.array([0.4, 0.93, 0.0])
    >>> new = move_to_depth(cam, root, root, 2.0)
    >>> bool(np.allclose(cam.project(new), cam.project(root))), round(float(cam.depth(new)), 12)
    (True, 2.0)
    """
    cam = _camera(camera)
    root, a = _point(root_position, "root_position"), _point(anchor, "anchor")
    z = _number(depth, "depth")
    if z <= 0:
        raise HumocapError(f"depth: expected a depth > 0 metres (in front of the camera), got {depth!r}")
    old = _anchor_depth(cam, a)
    c = cam.position
    return root + (c + (a - c) * (z / old) - a)


def place_on_floor(camera: Camera, root_position: npt.ArrayLike, anchor: npt.ArrayLike,
                   pixel: npt.ArrayLike, floor_height: float = 0.0) -> np.ndarray:
    """The root position that stands the model's ``anchor`` (a foot point: a heel, a sole)
    where the ray through ``pixel`` meets the floor ``y = floor_height``.

    Unlike :func:`place_at_pixel` the depth follows from the camera's placement: the
    clicked feet are on the floor, so the model lands at the right distance.

    Raises
    ------
    humocap.errors.HumocapError
        If the pixel's ray does not reach the floor in front of the camera (it points at
        or above the horizon, or the camera is at or below the floor), and for bad input.

    Examples
    --------
    >>> cam = Camera.default(640, 360)
    >>> root, heel = np.array([0.0, 0.93, 0.0]), np.array([0.0, 0.02, 0.0])
    >>> new = place_on_floor(cam, root, heel, [320.0, 340.0])
    >>> round(float((heel + new - root)[1]), 12)
    0.0
    """
    cam = _camera(camera)
    root, a, uv = _point(root_position, "root_position"), _point(anchor, "anchor"), _pixel(pixel)
    floor = _number(floor_height, "floor_height")
    c, d = cam.position, cam.ray(uv)
    s = (floor - c[1]) / d[1] if abs(d[1]) > 1e-12 else -1.0
    if not s > 0:
        raise HumocapError(f"pixel: its ray does not meet the floor (y = {floor:g} m) in front of the "
                           f"camera: it points at or above the horizon, or the camera is not above the floor")
    return root + (c + s * d - a)
