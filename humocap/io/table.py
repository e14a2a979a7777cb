"""Motion as a table: CSV files for spreadsheets, plotting and biomechanics tools.

The file
--------
:func:`save_csv` writes one header row, then one row per frame, comma-separated, ``.``
as the decimal point, LF line ends, UTF-8; numbers in Python's shortest round-trip form
(``repr``: ``0.1``, ``-3.2e-05``), so :func:`load_csv` gives back the very same floats.
Every column but the first two is named ``<joint>.<quantity>``:

``frame``
    0-based frame index.
``time_s``
    ``frame / fps``, seconds.
``<root>.x_m``, ``<root>.y_m``, ``<root>.z_m``
    World position of the root joint (joint 0, e.g. ``HumanoidRoot.x_m``), metres, in
    humocap's world: right-handed, +Y up, the rest pose faces +Z with its left at +X.
``<joint>.x_m``, … for other joints
    Only for joints whose offsets change over time (``Motion.offsets``, e.g. BVH joints
    with position channels): the joint's centre in its parent's frame, metres.
``<joint>.qw``, ``.qx``, ``.qy``, ``.qz``
    The joint's local rotation (relative to its parent; the root's is the whole body's
    orientation), a unit Hamilton quaternion, scalar first, as stored in the motion
    (signs are not changed).
``<joint>.rx_deg``, ``.ry_deg``, ``.rz_deg`` in the joint's Euler order
    The same rotation as intrinsic Euler angles in the joint's own order
    (``Skeleton.euler_orders``), the columns in the order of the rotations: order
    ``"ZXY"`` gives ``rz_deg, rx_deg, ry_deg`` with ``R = Rz · Rx · Ry``.  A repeated
    axis of a proper Euler order gets a ``2`` (``"ZXZ"``: ``rz, rx, rz2``).  Angles are
    continuous over frames (no ±360° jumps), so they plot as smooth curves; ``_rad``
    instead of ``_deg`` with ``degrees=False``.

Joints appear in the skeleton's order, each with its quaternion then its Euler angles.

Reading
-------
:func:`load_csv` needs the skeleton (the file does not describe it) and reads the
quaternions; Euler columns are optional and, when present, must describe the same
rotations (an angle edited in a spreadsheet without its quaternion is an error, not
silently ignored).  The frame rate comes from ``time_s`` (or ``fps=``).  Problems raise
:class:`humocap.errors.FileFormatError` naming the file, line and column: text that is not
UTF-8, a value beyond ±:data:`humocap.io.bvh.MAX_VALUE` (out of range), more rows than
:func:`humocap.io.bvh.frame_limit` allows for the skeleton (frames × joints × 32 bytes ≤
:data:`humocap.io.bvh.MAX_MOTION_BYTES`; refused while reading, before the rows are
kept).  The file is written atomically (:func:`humocap.io.files.atomic_write_text`).
"""

from __future__ import annotations

import csv
import io
import math
import os
import re

import numpy as np

from ..errors import FileFormatError, HumocapError
from ..motion import MAX_MOTION_BYTES, MAX_VALUE, Motion, frame_limit
from ..rotations import quat_angle, quat_from_euler_per_joint
from ..skeleton import Skeleton
from .bvh import NICE_FPS, unwrapped_angles
from .files import atomic_write_text

__all__ = ["save_csv", "load_csv"]

_QUAT = ("qw", "qx", "qy", "qz")
_POSITION = ("x_m", "y_m", "z_m")
_NON_FINITE = re.compile(r"[+-]?(?:nan|inf|infinity)", re.IGNORECASE)
#: Largest angle (radians) between a row's Euler angles and its quaternion on reading.
_EULER_TOLERANCE = 1e-6


def _euler_columns(order: str, unit: str) -> tuple[str, ...]:
    """``"ZXZ", "deg"`` → ``("rz_deg", "rx_deg", "rz2_deg")``."""
    names = []
    for k, axis in enumerate(order.lower()):
        names.append(f"r{axis}{'2' if axis in order.lower()[:k] else ''}_{unit}")
    return tuple(names)


def _moving_joints(motion: Motion) -> np.ndarray:
    """Joints (other than the root) whose per-frame offsets differ from the rest offset."""
    if motion.offsets is None:
        return np.zeros(0, dtype=int)
    moving = np.any(motion.offsets != motion.skeleton.offsets, axis=(0, 2))
    return np.flatnonzero(moving[1:]) + 1


def save_csv(path: str | os.PathLike, motion: Motion, *, degrees: bool = True) -> None:
    """Write a motion as CSV, one row per frame (see the module notes), atomically.

    Parameters
    ----------
    path : str or os.PathLike
    motion : Motion
        Its skeleton names the columns and gives each joint's Euler order.
    degrees : bool
        Euler angles in degrees (``*_deg`` columns, default) or radians (``*_rad``).

    Raises
    ------
    HumocapError
        If ``motion`` is not a Motion.

    Warns
    -----
    UserWarning
        When a joint is at gimbal lock in its Euler order in some frame (its angles are
        still exact, but their curves may jump there).

    Examples
    --------
    >>> from humocap.io import bvh
    >>> from humocap.retarget import retarget
    >>> motion = retarget(bvh.load("walk.bvh")[1])              # onto the humanoid
    >>> save_csv("walk.csv", motion)
    >>> import csv
    >>> header = next(csv.reader(open("walk.csv")))
    >>> header[:3], "l_knee.rx_deg" in header                   # e.g. pandas.read_csv("walk.csv")
    (['frame', 'time_s', 'HumanoidRoot.x_m'], True)
    """
    if not isinstance(motion, Motion):
        raise HumocapError(f"motion: expected a humocap Motion, got {type(motion).__name__}")
    sk = motion.skeleton
    names = sk.joint_names
    unit = "deg" if degrees else "rad"
    moving = _moving_joints(motion)
    angles = unwrapped_angles(sk, motion.rotations, list(sk.euler_orders))      # degrees
    if not degrees:
        angles = np.radians(angles)
    header = ["frame", "time_s"] + [f"{names[0]}.{c}" for c in _POSITION]
    header += [f"{names[j]}.{c}" for j in moving for c in _POSITION]
    columns = [motion.root_positions] + [motion.offsets[:, j] for j in moving]
    for j, name in enumerate(names):
        header += [f"{name}.{c}" for c in _QUAT + _euler_columns(sk.euler_orders[j], unit)]
        columns += [motion.rotations[:, j], angles[:, j]]
    values = np.concatenate(columns, axis=1) + 0.0                  # + 0.0: no "-0.0" cells
    text = io.StringIO()
    writer = csv.writer(text, lineterminator="\n")
    writer.writerow(header)
    motion.check_uniform("a CSV file")
    frames = np.arange(len(motion))
    writer.writerows([f, f / motion.fps, *row] for f, row in zip(frames.tolist(), values.tolist()))
    atomic_write_text(path, text.getvalue())


def load_csv(path: str | os.PathLike, skeleton: Skeleton, *, fps: float | None = None) -> Motion:
    """Read a CSV file written by :func:`save_csv` (or laid out like one) into a Motion.

    Parameters
    ----------
    path : str or os.PathLike
    skeleton : Skeleton
        The skeleton the motion drives; every joint needs its four quaternion columns.
    fps : float, optional
        Frame rate; by default ``(frames - 1) / time_s`` of the last row, taken to 12
        significant digits (and to the exact NTSC rate, e.g. 30000/1001, when within
        1e-9 of one).  Needed for a file of one frame.

    Returns
    -------
    Motion
        Root positions, rotations (normalised), ``offsets`` if the file has joint
        position columns, and ``fps``.

    Raises
    ------
    FileFormatError
        A missing or unknown column (a joint not in ``skeleton``, an unknown quantity),
        a duplicated column, a row of the wrong length, a value that is not a finite
        number, frames that are not ``0, 1, 2, …``, a ``time_s`` that is not
        ``frame / fps``, or Euler angles that disagree with the quaternions.
    HumocapError
        For a bad ``skeleton`` or ``fps``.
    FileNotFoundError
        If there is no such file.
    """
    if not isinstance(skeleton, Skeleton):
        raise HumocapError(f"skeleton: expected a humocap Skeleton, got {type(skeleton).__name__}")
    if fps is not None and (isinstance(fps, bool) or not isinstance(fps, (int, float))
                            or not math.isfinite(fps) or fps <= 0):
        raise HumocapError(f"fps: expected a positive frame rate, got {fps!r}")
    p = os.fspath(path)
    rows = csv.reader(io.StringIO(_text(p), newline=""))
    header = _next_row(p, rows)
    if not header:
        raise FileFormatError(p, "the file is empty; expected a header row", line=1)
    if len(header) == 1 and ";" in header[0]:
        raise FileFormatError(p, "the header has ';' but no ',' between columns: the file was "
                              "saved with another list separator; save it comma-separated", line=1)
    columns = _columns(p, header, skeleton)
    values, lines = _numbers(p, rows, header, frame_limit(len(skeleton)))    # (F, C), (F,)
    if not len(values):
        raise FileFormatError(p, "no rows of values after the header", line=2)
    frames, times = values[:, columns["frame"]], values[:, columns["time_s"]]
    expected = np.arange(len(values))
    if np.any(frames != expected):
        k = int(np.flatnonzero(frames != expected)[0])
        raise FileFormatError(p, f"column 'frame': expected {k}, got {frames[k]:g} (frames must "
                              "be 0, 1, 2, … in order)", line=lines[k])
    fps = _frame_rate(p, times, fps)
    off = np.abs(times - expected / fps)
    if np.any(off > 1e-6 * np.maximum(1.0, np.abs(times))):
        k = int(np.argmax(off))
        raise FileFormatError(p, f"column 'time_s': {times[k]!r} is not frame / fps = "
                              f"{expected[k] / fps!r} (fps {fps!r})", line=lines[k])
    names = skeleton.joint_names

    def take(j: int, quantities: tuple[str, ...]) -> np.ndarray:     # (F, len(quantities))
        return values[:, [columns[f"{names[j]}.{c}"] for c in quantities]]

    rotations = np.stack([take(j, _QUAT) for j in range(len(names))], axis=1)
    norms = np.linalg.norm(rotations, axis=-1)
    if np.any(norms < 1e-9):
        k, j = (int(v[0]) for v in np.nonzero(norms < 1e-9))
        raise FileFormatError(p, f"{names[j]}: the quaternion is zero, not a rotation", line=lines[k],
                              field=f"{names[j]}.qw")
    offsets = None
    moving = [j for j in range(1, len(names)) if f"{names[j]}.x_m" in columns]
    if moving:
        offsets = np.broadcast_to(skeleton.offsets, (len(values),) + skeleton.offsets.shape).copy()
        for j in moving:
            offsets[:, j] = take(j, _POSITION)
    motion = Motion(take(0, _POSITION), rotations, fps, skeleton, offsets)
    _check_euler(p, columns, values, lines, motion)
    return motion


def _columns(path: str, header: list[str], skeleton: Skeleton) -> dict[str, int]:
    """Column index by name, after checking every name and that the required ones exist."""
    names = skeleton.joint_names
    index: dict[str, int] = {}
    for k, name in enumerate(header):
        if name in index:
            raise FileFormatError(path, f"column {name!r} appears twice (columns {index[name] + 1} "
                                  f"and {k + 1})", line=1)
        index[name] = k
    known = {"frame", "time_s"}
    for j, joint in enumerate(names):
        known.update(f"{joint}.{c}" for c in _QUAT + _POSITION)
        for unit in ("deg", "rad"):
            known.update(f"{joint}.{c}" for c in _euler_columns(skeleton.euler_orders[j], unit))
    for k, name in enumerate(header):
        if name not in known:
            joint = name.rpartition(".")[0]
            why = (f"the skeleton has no joint {joint!r}" if joint not in names
                   else f"expected one of {', '.join(sorted(c for c in known if c.startswith(joint + '.')))}")
            raise FileFormatError(path, f"unknown column {name!r} (column {k + 1}): {why}", line=1)
    required = ["frame", "time_s"] + [f"{names[0]}.{c}" for c in _POSITION]
    required += [f"{joint}.{c}" for joint in names for c in _QUAT]
    for j in range(1, len(names)):                           # a joint's position: all or none
        some = [f"{names[j]}.{c}" for c in _POSITION]
        if any(c in index for c in some):
            required += some
    missing = [c for c in required if c not in index]
    if missing:
        more = f" and {len(missing) - 1} more" if len(missing) > 1 else ""
        raise FileFormatError(path, f"missing column {missing[0]!r}{more}", line=1)
    return index


def _text(path: str) -> str:
    """The file as text: UTF-8, with or without a BOM (a spreadsheet's)."""
    try:
        raw = open(path, "rb").read()
    except FileNotFoundError:
        raise FileNotFoundError(f"{path}: no such CSV file") from None
    except IsADirectoryError:
        raise FileFormatError(path, "is a folder, expected a .csv file") from None
    try:
        return raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        line = raw.count(b"\n", 0, exc.start) + 1
        raise FileFormatError(path, f"not UTF-8 text: byte 0x{raw[exc.start]:02x} at offset "
                              f"{exc.start} (save the file as UTF-8)", line=line) from None


def _next_row(path: str, rows) -> list[str] | None:
    """The next row of the csv reader ``rows`` (None at the end), its errors named."""
    try:
        return next(rows, None)
    except csv.Error as exc:                      # a NUL byte, a field over csv's size limit
        raise FileFormatError(path, f"not a CSV row: {exc}", line=rows.line_num) from None


def _numbers(path: str, rows, header: list[str], limit: int) -> tuple[np.ndarray, list[int]]:
    """The rows after the header as floats (F, width) and their 1-based line numbers; blank
    lines are skipped; more than ``limit`` rows are refused before they are kept."""
    width = len(header)
    out, lines = [], []
    while (row := _next_row(path, rows)) is not None:
        line = rows.line_num
        if not row or (len(row) == 1 and not row[0].strip()):
            continue
        if len(row) != width:
            raise FileFormatError(path, f"expected {width} values (one per column), got {len(row)}",
                                  line=line)
        if len(out) == limit:
            raise FileFormatError(path, f"more than the limit of {limit} rows (frames) for this "
                                  f"skeleton (frames × joints × 32 bytes ≤ MAX_MOTION_BYTES = "
                                  f"{MAX_MOTION_BYTES // 2**20} MiB)", line=line)
        try:
            numbers = np.array([float(v) for v in row])
        except ValueError:
            k, bad = next((k, v) for k, v in enumerate(row) if not _is_float(v))
            raise FileFormatError(path, f"expected a number, got {bad[:40]!r}", line=line,
                                  field=header[k]) from None
        if not np.all(np.abs(numbers) <= MAX_VALUE):
            k = int(np.flatnonzero(~(np.abs(numbers) <= MAX_VALUE))[0])
            why = ("NaN and infinity are not allowed" if _NON_FINITE.fullmatch(row[k].strip()) else
                   f"{row[k][:40]} is out of range (expected at most {MAX_VALUE:g} in magnitude)")
            raise FileFormatError(path, f"column {header[k]!r}: {why}", line=line, field=header[k])
        out.append(numbers)
        lines.append(line)
    return np.array(out, dtype=float).reshape(-1, width), lines


def _is_float(v: str) -> bool:
    try:
        float(v)
    except ValueError:
        return False
    return True


def _frame_rate(path: str, times: np.ndarray, fps: float | None) -> float:
    if fps is not None:
        return float(fps)
    if len(times) < 2 or times[-1] <= 0:
        raise FileFormatError(path, "cannot tell the frame rate from column 'time_s' (one frame, "
                              "or no time passes): pass fps=", field="time_s")
    rate = float(f"{(len(times) - 1) / times[-1]:.12g}")
    nice = min(NICE_FPS, key=lambda r: abs(r - rate))
    return nice if abs(nice - rate) <= 1e-9 * rate else rate


def _check_euler(path: str, columns: dict[str, int], values: np.ndarray, lines: list[int],
                 motion: Motion) -> None:
    """Euler columns, where present, must give the quaternions' rotations."""
    sk = motion.skeleton
    for j, joint in enumerate(sk.joint_names):
        for unit in ("deg", "rad"):
            names = [f"{joint}.{c}" for c in _euler_columns(sk.euler_orders[j], unit)]
            present = [c in columns for c in names]
            if not any(present):
                continue
            if not all(present):
                missing = names[present.index(False)]
                raise FileFormatError(path, f"missing column {missing!r} (the other Euler angles of "
                                      f"{joint} are there)", line=1)
            angles = values[:, [columns[c] for c in names]]
            q = quat_from_euler_per_joint(angles[:, None], [sk.euler_orders[j]], degrees=unit == "deg")
            off = quat_angle(q[:, 0], motion.rotations[:, j])
            if np.any(off > _EULER_TOLERANCE):
                k = int(np.argmax(off))
                raise FileFormatError(
                    path, f"{joint}: the Euler angles and the quaternion describe different rotations "
                    f"({np.degrees(off[k]):.3g}° apart); edit both, or delete the Euler columns",
                    line=lines[k], field=names[0])
