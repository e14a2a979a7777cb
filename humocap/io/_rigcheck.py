"""The checks of a key file's ``rig`` field (format version 3, :mod:`humocap.io.keyframes`):
every camera's fields, video reference and offset, each failure a
:class:`humocap.errors.FileFormatError` naming the file, the field and the camera.

Numbers are bounded before anything is sized by them: image sides up to
:data:`~humocap.io.rigkeys.MAX_IMAGE_SIDE` pixels, offsets up to
:data:`~humocap.io.rigkeys.MAX_OFFSET` frames, other values within ±``MAX_VALUE``.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..camera import Camera
from ..errors import HumocapError
from ..motion import MAX_VALUE
from .rigkeys import MAX_IMAGE_SIDE, MAX_OFFSET, KeyRig, RigView

#: ``humocap.io._keycheck.Reader``, passed in (not imported: _keycheck imports this module)
Reader = Any

__all__ = ["CAMERA_FIELDS", "DISTORTED_FIELDS", "read_rig", "read_camera"]

#: the fields of a rig camera (``Camera.to_dict``), the last two optional
CAMERA_FIELDS = ("width", "height", "focal", "cx", "cy", "rotation", "translation", "focal_y", "distortion")
#: fields of a camera dict that a reader of format version 2 or older does not know
DISTORTED_FIELDS = ("focal_y", "distortion")
_VIEW_FIELDS = ("name", "camera", "video", "offset")
_ROTATION_TOL = 1e-6


def _bounded(r: Reader, v: Any, field: str, what: str, *, positive: bool = False) -> float:
    x = r.number(v, field)
    if abs(x) > MAX_VALUE or (positive and x <= 0):
        need = "> 0 and at most" if positive else "within ±"
        raise r.fail(field, f"{what}: expected a number {need} {MAX_VALUE:g}, got {x:g}")
    return x


def read_camera(r: Reader, d: Any, field: str, name: str) -> Camera:
    """The camera of ``rig.cameras[i].camera`` (``name`` in the messages)."""
    what = f"camera {name!r}"
    if not isinstance(d, dict):
        raise r.fail(field, f"{what}: expected an object of camera fields, got {r.kind(d)}")
    unknown = [k for k in d if k not in CAMERA_FIELDS]
    if unknown:
        raise r.fail(f"{field}.{unknown[0]}", f"{what}: unknown field {unknown[0]!r}; a camera has "
                     f"{', '.join(CAMERA_FIELDS)}")
    size = []
    for k in ("width", "height"):
        v = r.whole(r.get(d, k, field), f"{field}.{k}", "a whole number of pixels")
        if not 1 <= v <= MAX_IMAGE_SIDE:
            raise r.fail(f"{field}.{k}", f"{what}: expected 1 to {MAX_IMAGE_SIDE} pixels, got {v}")
        size.append(v)
    focal = _bounded(r, r.get(d, "focal", field), f"{field}.focal", what, positive=True)
    focal_y = None
    if "focal_y" in d:
        focal_y = _bounded(r, d["focal_y"], f"{field}.focal_y", what, positive=True)
    cx = _bounded(r, r.get(d, "cx", field), f"{field}.cx", what)
    cy = _bounded(r, r.get(d, "cy", field), f"{field}.cy", what)
    rows = r.listof(r.get(d, "rotation", field), f"{field}.rotation")
    if len(rows) != 3:
        raise r.fail(f"{field}.rotation", f"{what}: expected 3 rows of 3 numbers, got {len(rows)} rows")
    rot = np.stack([r.vector(row, 3, f"{field}.rotation[{i}]") for i, row in enumerate(rows)])
    err = float(np.abs(rot @ rot.T - np.eye(3)).max())
    det = float(np.linalg.det(rot))
    if not err <= _ROTATION_TOL or det < 0:
        raise r.fail(f"{field}.rotation", f"{what}: expected a rotation matrix (orthonormal, determinant +1, to "
                     f"{_ROTATION_TOL:g}); R·Rᵀ is {err:.3g} off the identity"
                     + (f" and the determinant is {det:.3g} (a reflection)" if det < 0 else ""))
    t = r.vector(r.get(d, "translation", field), 3, f"{field}.translation")
    if np.abs(t).max() > MAX_VALUE:
        raise r.fail(f"{field}.translation", f"{what}: expected metres within ±{MAX_VALUE:g}")
    dist = None
    if "distortion" in d:
        raw = r.listof(d["distortion"], f"{field}.distortion")
        if len(raw) not in (4, 5, 8):
            raise r.fail(f"{field}.distortion", f"{what}: expected OpenCV's k1 k2 p1 p2 [k3 [k4 k5 k6]] "
                         f"(4, 5 or 8 numbers), got {len(raw)}")
        dist = [_bounded(r, x, f"{field}.distortion[{i}]", what) for i, x in enumerate(raw)]
    try:
        lens: dict[str, Any] = {"focal_y": focal_y, "distortion": dist}
        return Camera(size[0], size[1], focal, cx, cy, rot, t, **lens)
    except HumocapError as exc:        # the checks above cover these; kept so nothing leaves unnamed
        raise r.fail(field, f"{what}: {exc}") from None


def _video(r: Reader, v: Any, field: str, name: str) -> dict | None:
    if v is None:
        return None
    if not isinstance(v, dict):
        raise r.fail(field, f"camera {name!r}: expected a video reference {{\"path\": ..., \"fingerprint\": ...}} "
                     f"or null, got {r.kind(v)}")
    r.plain(v, field)
    for k in ("path", "fingerprint"):
        if k in v and v[k] is not None:
            r.string(v[k], f"{field}.{k}")
    return v


def read_rig(r: Reader, d: Any) -> KeyRig:
    """The ``rig`` field: ``{"calibration": str | null, "cameras": [{"name", "camera",
    "video", "offset"}, ...]}`` (at least one camera; names unique)."""
    if not isinstance(d, dict):
        raise r.fail("rig", f"expected an object with the rig's cameras, got {r.kind(d)}")
    unknown = [k for k in d if k not in ("calibration", "cameras")]
    if unknown:
        raise r.fail(f"rig.{unknown[0]}", f"unknown field {unknown[0]!r}; the rig has calibration and cameras")
    calibration = r.get(d, "calibration", "rig", optional=True)
    if calibration is not None:
        calibration = r.string(calibration, "rig.calibration")
    entries = r.listof(r.get(d, "cameras", "rig"), "rig.cameras")
    if not entries:
        raise r.fail("rig.cameras", "expected at least one camera")
    views: list[RigView] = []
    names: list[str] = []
    for i, e in enumerate(entries):
        w = f"rig.cameras[{i}]"
        if not isinstance(e, dict):
            raise r.fail(w, f"expected an object (name, camera, video, offset), got {r.kind(e)}")
        name = r.string(r.get(e, "name", w), f"{w}.name")
        if not name:
            raise r.fail(f"{w}.name", "expected a camera name, got an empty string")
        if name in names:
            raise r.fail(f"{w}.name", f"two cameras are named {name!r}")
        extra = [k for k in e if k not in _VIEW_FIELDS]
        if extra:
            raise r.fail(f"{w}.{extra[0]}", f"camera {name!r}: unknown field {extra[0]!r}; a rig camera has "
                         f"{', '.join(_VIEW_FIELDS)}")
        names.append(name)
        camera = read_camera(r, r.get(e, "camera", w), f"{w}.camera", name)
        video = _video(r, r.get(e, "video", w, optional=True), f"{w}.video", name)
        offset = r.whole(r.get(e, "offset", w), f"{w}.offset", "a whole number of frames")
        if not 0 <= offset <= MAX_OFFSET:
            raise r.fail(f"{w}.offset", f"camera {name!r}: expected a frame offset from 0 to {MAX_OFFSET}, "
                         f"got {offset}")
        try:
            views.append(RigView(name, camera, video, offset))
        except HumocapError as exc:  # covered above; kept so nothing leaves unnamed
            raise r.fail(w, str(exc)) from None
    return KeyRig(tuple(views), calibration)
