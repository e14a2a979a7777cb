"""Calibrations of several cameras in and out.

One job: turn calibration files into :class:`~humocap.camera.Camera` objects (and back).

Formats (:func:`load` tells them by suffix, else by content; :func:`save` by suffix):

* **Qualisys** ``.qca.txt`` (XML; read only).  Per ``<camera serial=...>``: the image is
  ``fov_video`` (``right - left + 1`` by ``bottom - top + 1`` pixels); ``focalLengthU/V``
  and ``centerPointU/V`` are in sensor sub-pixels, 1/64 px (``sensorMaxU = 64 · (width -
  1)``), counted from the sensor's pixel 0 centre, so ``fx = focalLengthU / 64`` and
  ``cx = centerPointU / 64 - left``; ``radialDistortion1..3`` and
  ``tangentalDistortion1..2`` are OpenCV's k1 k2 k3 p1 p2 **as they are** (not divided by
  64); ``r11 … r33`` is the camera-to-world rotation written by column (its first column
  is ``(r11, r12, r13)``) of Qualisys camera axes (x right, y up, z backward), and
  ``x y z`` is the camera centre in millimetres.  humocap's (OpenCV's) camera axes are
  Qualisys' turned half a turn about x, so ``rotation = diag(1, -1, -1) @ M.T`` with M
  that matrix, and ``translation = -rotation @ centre / 1000``.  Each of these was checked
  on the images of the Pose2Sim four-camera clip (tests/test_calibration.py).
* **OpenCV-style TOML** ``.toml`` (Pose2Sim, Anipose, FreeMoCap, Caliscope; read and
  write): one table per camera with ``name``, ``size = [width, height]``, ``matrix`` (K,
  3 × 3), ``distortions`` (4, 5 or 8 OpenCV coefficients), ``rotation`` (the world→camera
  rotation vector, Rodrigues; a 3 × 3 matrix is read too), ``translation`` (world→camera)
  and ``fisheye = false``; other fields are ignored, and so are tables that are not cameras
  (``[metadata]``, Caliscope's ``[charuco]``...).  Lengths are metres
  (Pose2Sim's); Anipose and FreeMoCap write the board's unit, often millimetres: pass
  ``units="mm"``.
* **OpenCV FileStorage** ``.yml`` / ``.yaml`` / ``.json`` / ``.xml`` (read and write, with
  OpenCV): either one camera as OpenCV's calibration sample writes it (``camera_matrix``,
  ``distortion_coefficients``, ``image_width``, ``image_height``, optionally ``rvec`` or
  ``R`` and ``tvec`` or ``T``), named by the file's stem; or several, EasyMocap's way:
  ``names`` (a list) and per camera ``K_<name>``, ``dist_<name>``, ``R_<name>`` (rotation
  vector) or ``Rot_<name>`` (matrix), ``T_<name>``, ``W_<name>``, ``H_<name>``.

The world axes are the file's (Qualisys and Pose2Sim: +Z up); :func:`y_up` turns a
calibration into humocap's +Y-up world.  Lengths are converted to metres.

Triangulation (:func:`triangulate`, :func:`fix_swaps`, :class:`Triangulation`,
``THRESHOLD_PX``) lives in :mod:`humocap.triangulation`; this module re-exports it, so
``humocap.calibration.triangulate`` is the public path the issue fixed.
"""

from __future__ import annotations

import json
import math
import os
import re
import tomllib
import xml.etree.ElementTree as ET
from collections.abc import Iterable, Mapping
from pathlib import Path

import numpy as np

from .camera import Camera
from .errors import FileFormatError, HumocapError
from .io.files import atomic_write_text
from .rotations import matrix_from_quat, quat_from_matrix, quat_from_rotvec, rotvec_from_quat
from .triangulation import THRESHOLD_PX, Triangulation, check_cameras, fix_swaps, triangulate

__all__ = ["Triangulation", "fix_swaps", "load", "save", "triangulate", "undistort_image", "y_up",
           "QUALISYS_SUBPIXELS", "THRESHOLD_PX"]

#: sensor sub-pixels per pixel in a Qualisys calibration
QUALISYS_SUBPIXELS = 64.0
#: Qualisys camera axes (x right, y up, z backward) to OpenCV's (x right, y down, z forward)
_QUALISYS_TO_OPENCV = np.diag([1.0, -1.0, -1.0])
_UNITS = {"m": 1.0, "mm": 1e-3, "cm": 1e-2}
_ROTATION_TOL = 1e-6
_FILESTORAGE_SUFFIXES = (".yml", ".yaml", ".json", ".xml")
#: the fields of a camera table in the OpenCV-style TOML
_TOML_FIELDS = ("size", "matrix", "distortions", "rotation", "translation")


# ----------------------------------------------------------------------------- small checks
def _unit_scale(units: str) -> float:
    if units not in _UNITS:
        raise HumocapError(f"units: expected one of {', '.join(_UNITS)}, got {units!r}")
    return _UNITS[units]


def _array(path: Path, value: object, field: str, shape: tuple[int, ...]) -> np.ndarray:
    try:
        a = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise FileFormatError(path, f"expected numbers of shape {shape}, got {value!r}", field=field) from None
    if a.shape != shape:
        raise FileFormatError(path, f"expected shape {shape}, got {a.shape}", field=field)
    if not np.all(np.isfinite(a)):
        raise FileFormatError(path, "expected finite numbers", field=field)
    return a


def _rotation(path: Path, m: np.ndarray, field: str, camera: str) -> np.ndarray:
    err = np.abs(m @ m.T - np.eye(3)).max()
    if err > _ROTATION_TOL or np.linalg.det(m) < 0:
        raise FileFormatError(path, f"camera {camera!r}: expected a rotation matrix (orthonormal, determinant +1); "
                              f"it is off by {err:.3g}" + (" and is a reflection" if np.linalg.det(m) < 0 else ""),
                              field=field)
    return m


def _size(path: Path, value: object, field: str) -> tuple[int, int]:
    wh = _array(path, value, field, (2,))
    if not all(float(v).is_integer() and v >= 1 for v in wh):
        raise FileFormatError(path, f"expected [width, height] in whole pixels, got {wh.tolist()}", field=field)
    return int(wh[0]), int(wh[1])


def _intrinsics(path: Path, k: np.ndarray, field: str) -> tuple[float, float, float, float]:
    if k[0, 1] != 0 or k[1, 0] != 0 or not np.array_equal(k[2], [0.0, 0.0, 1.0]):
        raise FileFormatError(path, f"expected K = [[fx, 0, cx], [0, fy, cy], [0, 0, 1]] (no skew), got "
                              f"{k.tolist()}", field=field)
    return float(k[0, 0]), float(k[1, 1]), float(k[0, 2]), float(k[1, 2])


def _camera(path: Path, name: str, **fields: object) -> Camera:
    try:
        return Camera(**fields)  # type: ignore[arg-type]
    except HumocapError as exc:
        raise FileFormatError(path, f"camera {name!r}: {exc}", field=name) from None


def _unique(path: Path, cameras: dict[str, Camera], name: str, camera: Camera) -> None:
    if name in cameras:
        raise FileFormatError(path, f"two cameras are named {name!r}", field=name)
    cameras[name] = camera


def _rotvec_to_matrix(v: np.ndarray) -> np.ndarray:
    return matrix_from_quat(quat_from_rotvec(v))


def _matrix_to_rotvec(m: np.ndarray) -> np.ndarray:
    return rotvec_from_quat(quat_from_matrix(m))


# ----------------------------------------------------------------------------- Qualisys
def _attr(path: Path, element: ET.Element, name: str, camera: str, where: str) -> float:
    field = f"{camera}.{where}.{name}"
    raw = element.get(name)
    if raw is None:
        raise FileFormatError(path, f"missing attribute {name!r} of <{where}>", field=field)
    try:
        value = float(raw)
    except ValueError:
        raise FileFormatError(path, f"expected a number, got {raw!r}", field=field) from None
    if not math.isfinite(value):
        raise FileFormatError(path, f"expected a finite number, got {raw!r}", field=field)
    return value


def _child(path: Path, element: ET.Element, tag: str, camera: str) -> ET.Element:
    child = element.find(tag)
    if child is None:
        raise FileFormatError(path, f"missing element <{tag}>", field=f"{camera}.{tag}")
    return child


def _read_qualisys(path: Path, text: str) -> dict[str, Camera]:
    if "<!DOCTYPE" in text or "<!ENTITY" in text:
        raise FileFormatError(path, "a Qualisys calibration has no DOCTYPE or ENTITY declarations")
    try:
        root = ET.fromstring(text)
    except ET.ParseError as exc:
        raise FileFormatError(path, f"not well-formed XML: {exc}", line=exc.position[0]) from None
    if root.tag != "calibration":
        raise FileFormatError(path, f"expected a Qualisys <calibration> document, got <{root.tag}>")
    elements = root.findall("cameras/camera")
    if not elements:
        raise FileFormatError(path, "no <cameras><camera> elements", field="cameras")
    cameras: dict[str, Camera] = {}
    for i, el in enumerate(elements):
        name = el.get("serial") or ""
        if not name:
            raise FileFormatError(path, "a <camera> has no serial (its name)", field=f"cameras[{i}].serial")
        if el.get("viewrotation", "0") not in ("0", ""):
            raise FileFormatError(path, f"viewrotation {el.get('viewrotation')!r} is not supported (only 0)",
                                  field=f"{name}.viewrotation")
        fov = _child(path, el, "fov_video", name)
        left, right, top, bottom = (_attr(path, fov, k, name, "fov_video") for k in ("left", "right", "top",
                                                                                      "bottom"))
        width, height = right - left + 1, bottom - top + 1
        intr = _child(path, el, "intrinsic", name)
        a = {k: _attr(path, intr, k, name, "intrinsic") for k in (
            "focalLengthU", "focalLengthV", "centerPointU", "centerPointV", "radialDistortion1",
            "radialDistortion2", "radialDistortion3", "tangentalDistortion1", "tangentalDistortion2")}
        full = el.find("fov_video_max")
        fmax = full if full is not None else fov
        for key, lo, hi in (("sensorMaxU", "left", "right"), ("sensorMaxV", "top", "bottom")):
            if intr.get(key) is None:
                continue
            n = _attr(path, intr, key, name, "intrinsic") / QUALISYS_SUBPIXELS + 1
            want = _attr(path, fmax, hi, name, fmax.tag) - _attr(path, fmax, lo, name, fmax.tag) + 1
            if n != want:
                raise FileFormatError(path, f"mismatched image sizes: the sensor is {n:g} pixels ({key} / 64 + 1) "
                                      f"but <{fmax.tag}> is {want:g}", field=f"{name}.intrinsic.{key}")
        if width < 1 or height < 1 or left < 0 or top < 0:
            raise FileFormatError(path, f"expected a video window of at least 1 pixel, got left {left:g}, right "
                                  f"{right:g}, top {top:g}, bottom {bottom:g}", field=f"{name}.fov_video")
        if intr.get("skew") is not None and _attr(path, intr, "skew", name, "intrinsic") != 0:
            raise FileFormatError(path, "a non-zero skew is not supported", field=f"{name}.intrinsic.skew")
        tr = _child(path, el, "transform", name)
        r = np.array([[_attr(path, tr, f"r{i}{j}", name, "transform") for j in (1, 2, 3)] for i in (1, 2, 3)])
        centre = np.array([_attr(path, tr, k, name, "transform") for k in "xyz"]) * 1e-3
        cam_to_world = _rotation(path, r.T, f"{name}.transform", name)   # columns (r11 r12 r13), ...
        rot = _QUALISYS_TO_OPENCV @ cam_to_world.T
        _unique(path, cameras, name, _camera(
            path, name, width=width, height=height, focal=a["focalLengthU"] / QUALISYS_SUBPIXELS,
            focal_y=a["focalLengthV"] / QUALISYS_SUBPIXELS, cx=a["centerPointU"] / QUALISYS_SUBPIXELS - left,
            cy=a["centerPointV"] / QUALISYS_SUBPIXELS - top, rotation=rot, translation=-rot @ centre,
            distortion=[a["radialDistortion1"], a["radialDistortion2"], a["tangentalDistortion1"],
                        a["tangentalDistortion2"], a["radialDistortion3"]]))
    return cameras


# ----------------------------------------------------------------------------- TOML
def _read_toml(path: Path, text: str, scale: float) -> dict[str, Camera]:
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        m = re.search(r"line (\d+)", str(exc))
        raise FileFormatError(path, f"not valid TOML: {exc}", line=int(m.group(1)) if m else None) from None
    cameras: dict[str, Camera] = {}
    for key, table in doc.items():
        looks_like_camera = key.startswith("cam") or (isinstance(table, dict) and bool(set(table) & set(_TOML_FIELDS)))
        if key == "metadata" or not looks_like_camera:
            continue                                       # [metadata], Caliscope's [charuco]...
        if not isinstance(table, dict):
            raise FileFormatError(path, f"expected a camera table [{key}], got a {type(table).__name__}", field=key)
        name = table.get("name", key)
        if not isinstance(name, str) or not name:
            raise FileFormatError(path, f"expected a camera name (a string), got {name!r}", field=f"{key}.name")
        for f in _TOML_FIELDS:
            if f not in table:
                raise FileFormatError(path, f"camera {name!r}: missing field {f!r}", field=f"{key}.{f}")
        if table.get("fisheye", False) is not False:
            raise FileFormatError(path, f"camera {name!r}: the fisheye model is not supported",
                                  field=f"{key}.fisheye")
        width, height = _size(path, table["size"], f"{key}.size")
        fx, fy, cx, cy = _intrinsics(path, _array(path, table["matrix"], f"{key}.matrix", (3, 3)), f"{key}.matrix")
        dist = np.asarray(table["distortions"], dtype=object).reshape(-1)
        dist = _array(path, table["distortions"], f"{key}.distortions", (dist.size,))
        rot_raw = np.asarray(table["rotation"], dtype=object)
        if rot_raw.shape == (3, 3):
            rot = _rotation(path, _array(path, table["rotation"], f"{key}.rotation", (3, 3)), f"{key}.rotation",
                            name)
        else:
            rot = _rotvec_to_matrix(_array(path, table["rotation"], f"{key}.rotation", (3,)))
        t = _array(path, table["translation"], f"{key}.translation", (3,)) * scale
        _unique(path, cameras, name, _camera(path, name, width=width, height=height, focal=fx, focal_y=fy,
                                             cx=cx, cy=cy, rotation=rot, translation=t, distortion=dist))
    if not cameras:
        raise FileFormatError(path, "no camera tables")
    return cameras


def _toml_value(v: object) -> str:
    if isinstance(v, str):
        return json.dumps(v, ensure_ascii=False)         # a JSON string is a TOML basic string
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (list, tuple, np.ndarray)):
        return "[ " + ", ".join(_toml_value(x) for x in v) + "]"
    return repr(float(v))  # type: ignore[arg-type]  # the shortest exact decimal


def _toml_text(cameras: Mapping[str, Camera], scale: float) -> str:
    lines: list[str] = []
    for i, (name, cam) in enumerate(cameras.items(), start=1):
        lines += [f"[cam_{i}]", f"name = {_toml_value(name)}",
                  f"size = {_toml_value([float(cam.width), float(cam.height)])}",
                  f"matrix = {_toml_value(cam.intrinsic_matrix.tolist())}",
                  f"distortions = {_toml_value(_written_distortion(cam).tolist())}",
                  f"rotation = {_toml_value(_matrix_to_rotvec(cam.rotation).tolist())}",
                  f"translation = {_toml_value((cam.translation / scale).tolist())}",
                  "fisheye = false", ""]
    lines += ["[metadata]", "adjusted = false", "error = 0.0", ""]
    return "\n".join(lines)


def _written_distortion(cam: Camera) -> np.ndarray:
    d = cam.distortion_coefficients()
    return d if d.size >= 4 else np.zeros(4)               # the readers expect at least k1 k2 p1 p2


# ----------------------------------------------------------------------------- OpenCV FileStorage
def _fs_open(path: Path, text: str):
    import cv2  # OpenCV reads its own YAML/JSON/XML dialect; loaded only for these files

    try:
        fs = cv2.FileStorage(text, cv2.FILE_STORAGE_READ | cv2.FILE_STORAGE_MEMORY)
    except (cv2.error, SystemError) as exc:  # a parse error may come wrapped in a SystemError
        cause = exc.__cause__ or exc.__context__ or exc
        msg = str(cause).strip().splitlines()[-1] if str(cause).strip() else "cannot parse"
        m = re.search(r"\((\d+)\)", msg)
        raise FileFormatError(path, f"OpenCV cannot read it as FileStorage YAML/JSON/XML: {msg}",
                              line=int(m.group(1)) if m else None) from None
    if not fs.isOpened():
        raise FileFormatError(path, "OpenCV cannot read it as FileStorage YAML/JSON/XML")
    return fs


def _fs_array(path: Path, fs, key: str, shape: tuple[int, ...] | None, required: bool = True):
    node = fs.getNode(key)
    if node.empty() or node.isNone():
        if required:
            raise FileFormatError(path, "missing", field=key)
        return None
    if node.isSeq():
        values = [node.at(i).real() for i in range(node.size())]
        a = np.array(values, dtype=np.float64)
    elif node.isReal() or node.isInt():
        a = np.array([node.real()])
    else:
        m = node.mat()
        if m is None:
            raise FileFormatError(path, "expected a matrix or a list of numbers", field=key)
        a = np.asarray(m, dtype=np.float64)
    if shape is None:
        return _array(path, a.reshape(-1), key, (a.size,))
    if a.size != math.prod(shape):
        raise FileFormatError(path, f"expected {math.prod(shape)} numbers (shape {shape}), got {a.size}", field=key)
    return _array(path, a.reshape(shape), key, shape)


def _fs_camera(path: Path, fs, name: str, keys: dict[str, tuple[str, ...]], scale: float) -> Camera:
    def first(role: str, shape, required=True):
        for key in keys[role]:
            if not fs.getNode(key).empty():
                return key, _fs_array(path, fs, key, shape)
        if required:
            raise FileFormatError(path, f"camera {name!r}: missing {' or '.join(keys[role])}", field=keys[role][0])
        return None, None

    kkey, k = first("K", (3, 3))
    fx, fy, cx, cy = _intrinsics(path, k, kkey)
    _, dist = first("dist", None, required=False)
    wkey, w = first("width", (1,))
    hkey, h = first("height", (1,))
    width, height = _size(path, [w[0], h[0]], f"{wkey}/{hkey}")
    rkey, r = first("rvec", (3,), required=False)
    if r is not None:
        rot = _rotvec_to_matrix(r)
    else:
        mkey, m = first("R", (3, 3), required=False)
        rot = np.eye(3) if m is None else _rotation(path, m, mkey, name)
    _, t = first("T", (3,), required=False)
    return _camera(path, name, width=width, height=height, focal=fx, focal_y=fy, cx=cx, cy=cy, rotation=rot,
                   translation=np.zeros(3) if t is None else t * scale,
                   distortion=dist)


def _read_filestorage(path: Path, text: str, scale: float) -> dict[str, Camera]:
    fs = _fs_open(path, text)
    try:
        names_node = fs.getNode("names")
        cameras: dict[str, Camera] = {}
        if names_node.empty():
            stem = path.name.split(".")[0]
            keys = {"K": ("camera_matrix", "cameraMatrix", "K"), "dist": ("distortion_coefficients", "dist_coeffs",
                                                                          "distCoeffs", "dist", "D"),
                    "width": ("image_width", "width", "W"), "height": ("image_height", "height", "H"),
                    "rvec": ("rvec", "rotation_vector"), "R": ("R", "rotation_matrix"), "T": ("tvec", "T", "t")}
            cameras[stem] = _fs_camera(path, fs, stem, keys, scale)
            return cameras
        if not names_node.isSeq() or names_node.size() == 0:
            raise FileFormatError(path, "expected a list of camera names", field="names")
        for i in range(names_node.size()):
            name = names_node.at(i).string()
            if not name:
                raise FileFormatError(path, "expected a camera name (a string)", field=f"names[{i}]")
            keys = {"K": (f"K_{name}",), "dist": (f"dist_{name}", f"D_{name}"), "width": (f"W_{name}",),
                    "height": (f"H_{name}",), "rvec": (f"R_{name}",), "R": (f"Rot_{name}",), "T": (f"T_{name}",)}
            _unique(path, cameras, name, _fs_camera(path, fs, name, keys, scale))
        return cameras
    finally:
        fs.release()


def _filestorage_text(cameras: Mapping[str, Camera], suffix: str, scale: float) -> str:
    import cv2  # OpenCV writes its own dialect, so that OpenCV reads it back as it is

    fs = cv2.FileStorage("out" + suffix, cv2.FILE_STORAGE_WRITE | cv2.FILE_STORAGE_MEMORY)
    fs.startWriteStruct("names", cv2.FILE_NODE_SEQ)
    for name in cameras:
        fs.write("", name)
    fs.endWriteStruct()
    for name, cam in cameras.items():
        fs.write(f"K_{name}", cam.intrinsic_matrix)
        fs.write(f"dist_{name}", _written_distortion(cam).reshape(1, -1))
        fs.write(f"Rot_{name}", np.array(cam.rotation))
        fs.write(f"T_{name}", (cam.translation / scale).reshape(3, 1))
        fs.write(f"W_{name}", cam.width)
        fs.write(f"H_{name}", cam.height)
    return fs.releaseAndGetString()


# ----------------------------------------------------------------------------- load / save
def _kind(path: Path, text: str) -> str:
    name = path.name.lower()
    if name.endswith(".qca.txt"):
        return "qualisys"
    if name.endswith(".toml"):
        return "toml"
    if name.endswith(_FILESTORAGE_SUFFIXES):
        return "filestorage"
    head = text.lstrip()[:400]
    if "<calibration" in head:
        return "qualisys"
    if head.startswith(("%YAML", "<?xml", "<opencv_storage", "{")):
        return "filestorage"
    if head.startswith("["):
        return "toml"
    raise FileFormatError(path, "not a calibration humocap knows: expected a Qualisys .qca.txt, an OpenCV-style "
                          ".toml or an OpenCV FileStorage .yml/.json/.xml")


def load(path: str | os.PathLike, *, units: str = "m",
         expect: Iterable[str] | None = None) -> dict[str, Camera]:
    """The cameras of a calibration file, by name, in the file's order.

    Parameters
    ----------
    path : str or os.PathLike
        A Qualisys ``.qca.txt``, an OpenCV-style ``.toml`` or an OpenCV FileStorage
        ``.yml`` / ``.yaml`` / ``.json`` / ``.xml`` (told by the suffix, else by the content).
    units : {"m", "mm", "cm"}
        The length unit of a TOML or FileStorage file's translations (default metres, as
        Pose2Sim writes them).  Qualisys files are in millimetres whatever ``units`` says.
    expect : iterable of str, optional
        Camera names the file must hold (e.g. the rig's); a missing one is an error.

    Returns
    -------
    dict of str to Camera
        Translations in metres; the file's world axes (see :func:`y_up`).

    Raises
    ------
    FileNotFoundError
        If there is no such file.
    humocap.errors.FileFormatError
        Naming the file and the camera or field: a missing camera field, a rotation that is
        not orthonormal, mismatched image sizes, a malformed line, a skewed or fisheye camera.
    """
    p = Path(path)
    scale = _unit_scale(units)
    try:
        text = p.read_text(encoding="utf-8")
    except UnicodeDecodeError as exc:
        raise FileFormatError(p, f"not UTF-8 text ({exc.reason} at byte {exc.start})") from None
    kind = _kind(p, text)
    if kind == "qualisys":
        cameras = _read_qualisys(p, text)
    elif kind == "toml":
        cameras = _read_toml(p, text, scale)
    else:
        cameras = _read_filestorage(p, text, scale)
    for name in expect or ():
        if name not in cameras:
            raise FileFormatError(p, f"camera {name!r} is missing (the file has {', '.join(cameras)})", field=name)
    return cameras


def save(path: str | os.PathLike, cameras: Mapping[str, Camera], *, units: str = "m") -> None:
    """Write ``cameras`` to ``path`` atomically: ``.toml`` (OpenCV-style, as Pose2Sim writes
    it) or an OpenCV FileStorage ``.yml`` / ``.yaml`` / ``.json`` / ``.xml`` (EasyMocap's
    ``names`` + ``K_<name>`` layout).  Translations are written in ``units``.  Numbers are
    written to the last digit, so :func:`load` gives the same cameras back."""
    p = Path(path)
    cams = check_cameras(cameras)
    scale = _unit_scale(units)
    name = p.name.lower()
    if name.endswith(".toml"):
        text = _toml_text(cams, scale)
    elif name.endswith(_FILESTORAGE_SUFFIXES):
        bad = [n for n in cams if not re.fullmatch(r"[A-Za-z0-9_]+", n)]
        if bad:
            raise HumocapError(f"cameras: FileStorage keys allow letters, digits and _ only, not {bad[0]!r}")
        text = _filestorage_text(cams, p.suffix.lower(), scale)
    else:
        raise HumocapError(f"path: expected a .toml, .yml, .yaml, .json or .xml file name, got {p.name!r}")
    atomic_write_text(p, text)


def y_up(cameras: Mapping[str, Camera]) -> dict[str, Camera]:
    """The same cameras in a world turned from +Z up (Qualisys, Pose2Sim) to humocap's +Y
    up: a world point ``(x, y, z)`` becomes ``(x, z, -y)``; every image stays the same."""
    q = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])
    return {n: c.with_pose(c.rotation @ q.T, c.translation) for n, c in check_cameras(cameras).items()}


def undistort_image(camera: Camera, image: np.ndarray) -> np.ndarray:
    """``image`` (H, W[, C]) of ``camera`` as :meth:`Camera.without_distortion` would see it
    (bilinear, OpenCV's ``remap``)."""
    import cv2  # the image work is OpenCV's remap

    img = np.asarray(image)
    if img.shape[:2] != (camera.height, camera.width):
        raise HumocapError(f"image: expected {camera.width}x{camera.height} pixels, got "
                           f"{img.shape[1] if img.ndim > 1 else '?'}x{img.shape[0]}")
    mx, my = camera.undistort_maps()
    return cv2.remap(img, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT)
