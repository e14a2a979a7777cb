"""Reading BVH files: the tokenizer, the HIERARCHY and MOTION parsers, unit and frame-rate
guesses, and the skeleton and motion in humocap's conventions (see :mod:`humocap.io.bvh`)."""

from __future__ import annotations

import math
import os
import re
import warnings
from dataclasses import dataclass
from decimal import Decimal, InvalidOperation
from pathlib import Path
from typing import NamedTuple

import numpy as np

from ...errors import FileFormatError, HumocapError
from ...motion import MAX_MOTION_BYTES, MAX_VALUE, Motion, frame_limit
from ...rotations import quat_from_euler
from ...skeleton import Skeleton
from .names import CHANNEL_NAMES, MAX_JOINTS, NICE_FPS, ROTATION_CHANNELS, UNIT_GUESSES

__all__ = ["BvhFile", "BvhInfo", "load", "read"]

_ROTATIONS = ROTATION_CHANNELS
_CANONICAL = {c.lower(): c for c in CHANNEL_NAMES}
_NUMBER = re.compile(r"[+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?", re.ASCII)
_NOT_NUMERIC = re.compile(r"[^0-9eE+\-.\s]")        # a character no number contains
_NON_FINITE = re.compile(r"[+-]?(?:nan|inf|infinity)", re.IGNORECASE)
_FRAMES = re.compile(r"frames\s*:\s*(.*)", re.IGNORECASE)
_FRAME_TIME = re.compile(r"frame\s+time\s*:\s*(.*)", re.IGNORECASE)
_Z_UP_ORDER = str.maketrans("YZ", "ZY")


@dataclass(frozen=True)
class BvhInfo:
    """What :func:`read` found in a file and what it guessed.

    Attributes
    ----------
    path : str
    unit : str
        ``"metres"``, one of the :data:`UNIT_GUESSES` names, or ``"given"`` for an
        explicit ``scale``.
    scale : float
        Metres per file unit, as applied.
    rest_height : float
        Extent of the rest pose (joints and End Sites) along the up axis, file units.
    up_axis : str
        ``"y"`` or ``"z"``, as read.
    frame_time : float
        Seconds per frame as written in the file.
    fps : float
        The frame rate chosen (``Motion.fps``).
    channels : tuple of tuple of str
        Each joint's channels as listed in the file (canonical spelling).
    """

    path: str
    unit: str
    scale: float
    rest_height: float
    up_axis: str
    frame_time: float
    fps: float
    channels: tuple[tuple[str, ...], ...]


class BvhFile(NamedTuple):
    """A file's skeleton, motion and :class:`BvhInfo`, as :func:`read` returns them."""

    skeleton: Skeleton
    motion: Motion
    info: BvhInfo


@dataclass
class _Joint:
    name: str
    parent: int
    line: int
    offset: np.ndarray
    channels: tuple[str, ...] = ()
    end_site: np.ndarray | None = None
    end_line: int = 0


# ============================================================================ reading
class _Tokens:
    """The words of the hierarchy, read a line at a time, with 1-based line numbers."""

    def __init__(self, path: str, lines: list[str]):
        self.path = path
        self.lines = lines
        self.next_row = 0
        self.pending: list[tuple[str, int]] = []     # the current line's words, reversed
        blank_tail = len(lines)
        while blank_tail > 1 and not lines[blank_tail - 1].strip():
            blank_tail -= 1
        self.last_line = max(blank_tail, 1)

    def fail(self, message: str, line: int | None) -> FileFormatError:
        return FileFormatError(self.path, message, line=line)

    def peek(self) -> tuple[str, int] | None:
        while not self.pending and self.next_row < len(self.lines):
            words = self.lines[self.next_row].split()
            self.next_row += 1
            self.pending = [(w, self.next_row) for w in reversed(words)]
        return self.pending[-1] if self.pending else None

    def take(self, what: str) -> tuple[str, int]:
        if self.peek() is None:
            raise self.fail(f"expected {what}, but the file ends", self.last_line)
        return self.pending.pop()

    def rest_of_line(self, line: int) -> list[str]:
        """The remaining words of ``line`` up to a ``{`` (which is left to read)."""
        words = []
        while self.pending and self.pending[-1][1] == line and self.pending[-1][0] != "{":
            words.append(self.pending.pop()[0])
        return words

    def keyword(self, keyword: str, what: str) -> int:
        word, line = self.take(what)
        if word.upper() != keyword.upper():
            raise self.fail(f"expected {what}, got {word!r}", line)
        return line

    def numbers(self, n: int, what: str) -> np.ndarray:
        out = np.empty(n)
        for k in range(n):
            word, line = self.take(f"{n} numbers after {what}")
            out[k] = _number(self, word, line, f"{n} numbers after {what}")
        return out


def _number(tokens: _Tokens, word: str, line: int, what: str) -> float:
    if _NON_FINITE.fullmatch(word):
        raise tokens.fail(f"expected {what}, got {word!r}: NaN and infinity are not allowed", line)
    if not _NUMBER.fullmatch(word):
        raise tokens.fail(f"expected {what}, got {word!r}", line)
    value = float(word)
    if not math.isfinite(value):
        raise tokens.fail(f"expected {what}, got {word!r}, which overflows to infinity", line)
    if abs(value) > MAX_VALUE:
        raise tokens.fail(f"expected {what}, got {word!r}, which is out of range (expected at "
                          f"most {MAX_VALUE:g} in magnitude)", line)
    return value


def _parse_hierarchy(tokens: _Tokens) -> list[_Joint]:
    word = tokens.peek()
    if word is None:
        raise tokens.fail("the file is empty; expected HIERARCHY", 1)
    tokens.keyword("HIERARCHY", "HIERARCHY at the start of a BVH file")
    joints: list[_Joint] = []
    seen: dict[str, int] = {}                       # name → line, for duplicates
    stack = [_open_joint(tokens, joints, seen, "ROOT", -1)]
    while stack:
        j = joints[stack[-1]]
        where = f"JOINT, End Site or '}}' in {j.name} (opened on line {j.line})"
        if tokens.peek() is None:
            raise tokens.fail(f"unbalanced braces: the file ends inside {j.name} (opened on line "
                              f"{j.line}); expected '}}'", tokens.last_line)
        word, line = tokens.take(where)
        key = word.upper()
        if word == "}":
            stack.pop()
        elif key == "JOINT":
            stack.append(_open_joint(tokens, joints, seen, "JOINT", stack[-1], line))
        elif key == "END":
            _end_site(tokens, j, line)
        elif key == "MOTION":
            raise tokens.fail(f"unbalanced braces: MOTION inside {j.name} (opened on line "
                              f"{j.line}); expected '}}' first", line)
        else:
            raise tokens.fail(f"expected {where}, got {word!r}", line)
    word = tokens.peek()
    if word is None:
        raise tokens.fail("expected MOTION after the joint hierarchy, but the file ends",
                          tokens.last_line)
    if word[0] == "}":
        raise tokens.fail("unbalanced braces: a '}' too many after the joint hierarchy; "
                          "expected MOTION", word[1])
    if word[0].upper() == "ROOT":
        raise tokens.fail("expected MOTION after the joint hierarchy, got a second ROOT "
                          "(files with several skeletons are not supported)", word[1])
    line = tokens.keyword("MOTION", "MOTION after the joint hierarchy")
    if tokens.pending and tokens.pending[-1][1] == line:
        raise tokens.fail("expected nothing after MOTION on its line, got "
                          f"{tokens.pending[-1][0]!r}", line)
    return joints


def _open_joint(tokens: _Tokens, joints: list[_Joint], seen: dict[str, int], kind: str,
                parent: int, line: int | None = None) -> int:
    """Read ``<kind> name { OFFSET x y z [CHANNELS n ...]``; return the joint's index."""
    if line is None:
        line = tokens.keyword(kind, f"{kind} after HIERARCHY")
    words = tokens.rest_of_line(line)
    if not words:
        raise tokens.fail(f"expected a joint name after {kind}", line)
    name = "_".join(words)
    if name in seen:
        raise tokens.fail(f"duplicate joint name {name!r} (first on line {seen[name]}); "
                          "expected unique names", line)
    seen[name] = line
    if len(joints) == MAX_JOINTS:
        raise tokens.fail(f"more than the limit of {MAX_JOINTS} joints (MAX_JOINTS)", line)
    tokens.keyword("{", f"'{{' after {kind} {name}")
    tokens.keyword("OFFSET", f"OFFSET first in {name}")
    joint = _Joint(name, parent, line, tokens.numbers(3, f"OFFSET of {name}"))
    nxt = tokens.peek()
    if nxt is not None and nxt[0].upper() == "CHANNELS":
        joint.channels = _channels(tokens, name)
    joints.append(joint)
    return len(joints) - 1


def _channels(tokens: _Tokens, name: str) -> tuple[str, ...]:
    _, line = tokens.take("CHANNELS")
    word, count_line = tokens.take("the number of channels after CHANNELS")
    if not re.fullmatch(r"0*[0-6]", word, re.ASCII):     # (no int() of a 5000-digit word)
        raise tokens.fail(f"expected a number of channels from 0 to 6 after CHANNELS, got "
                          f"{word[:20]!r}{'…' if len(word) > 20 else ''}", count_line)
    n = int(word)
    channels: list[str] = []
    for k in range(n):
        word, at = tokens.take(f"{n} channel names after CHANNELS {n}")
        canonical = _CANONICAL.get(word.lower())
        if canonical is None:
            if at != line:
                raise tokens.fail(f"CHANNELS {n} of {name} lists {k} channel names on line {line}; "
                                  f"expected {n}", line)
            raise tokens.fail(f"unknown channel name {word!r} in {name}; expected one of "
                              f"{', '.join(CHANNEL_NAMES)}", at)
        if canonical in channels:
            raise tokens.fail(f"channel {canonical} listed twice in {name}; expected each at most "
                              "once", at)
        channels.append(canonical)
    return tuple(channels)


def _end_site(tokens: _Tokens, joint: _Joint, line: int) -> None:
    """Read ``End Site [name] { OFFSET x y z }`` (``End`` already read) into ``joint``."""
    tokens.keyword("Site", "'Site' after 'End'")
    tokens.rest_of_line(line)          # some exporters name their End Sites; ignored
    if joint.end_site is not None:
        raise tokens.fail(f"a second End Site in {joint.name} (the first on line "
                          f"{joint.end_line}); expected one at most", line)
    tokens.keyword("{", "'{' after End Site")
    tokens.keyword("OFFSET", "OFFSET in End Site")
    joint.end_site = tokens.numbers(3, f"OFFSET of the End Site of {joint.name}")
    joint.end_line = line
    tokens.keyword("}", f"'}}' closing the End Site of {joint.name}")


def _header(tokens: _Tokens, pattern: re.Pattern, what: str) -> tuple[str, int]:
    """The value of the next non-blank line, which must be ``what`` (e.g. ``Frames:``)."""
    lines = tokens.lines
    while tokens.next_row < len(lines) and not lines[tokens.next_row].strip():
        tokens.next_row += 1
    if tokens.next_row == len(lines):
        raise tokens.fail(f"expected '{what} ...' after MOTION, but the file ends", tokens.last_line)
    text = lines[tokens.next_row].strip()
    tokens.next_row += 1
    match = pattern.fullmatch(text)
    if match is None:
        raise tokens.fail(f"expected '{what} ...', got {text[:40]!r}", tokens.next_row)
    return match.group(1).strip(), tokens.next_row


def _parse_motion(tokens: _Tokens, n_channels: int, n_joints: int) -> tuple[np.ndarray, float]:
    """The values (F, n_channels) and the frame time, after the MOTION line."""
    word, frames_line = _header(tokens, _FRAMES, "Frames:")
    if not re.fullmatch(r"\d+", word, re.ASCII):
        raise tokens.fail(f"expected a whole number of frames after 'Frames:', got {word[:40]!r}",
                          frames_line)
    limit = frame_limit(n_joints)
    if len(word.lstrip("0")) > len(str(limit)) or int(word) > limit:    # no int() of 5000 digits
        raise tokens.fail(f"'Frames: {word[:20]}{'…' if len(word) > 20 else ''}' is more than the "
                          f"limit of {limit} frames for {n_joints} joints (frames × joints × 32 bytes "
                          f"≤ MAX_MOTION_BYTES = {MAX_MOTION_BYTES // 2**20} MiB)", frames_line)
    n_frames = int(word)
    word, time_line = _header(tokens, _FRAME_TIME, "Frame Time:")
    frame_time = _number(tokens, word, time_line, "a frame time in seconds after 'Frame Time:'")
    if frame_time <= 0 or not math.isfinite(1.0 / frame_time):
        raise tokens.fail(f"expected a positive frame time after 'Frame Time:', got {word!r}",
                          time_line)
    first = tokens.next_row
    rows = []                              # (line, text), at most one more than announced
    for i, s in enumerate(tokens.lines[first:]):
        if s.strip():
            rows.append((first + i + 1, s))
            if len(rows) > n_frames:
                break
    if n_channels == 0:
        if rows:
            raise tokens.fail("expected no motion values (no joint has channels), got "
                              f"{rows[0][1].split()[0]!r}", rows[0][0])
        return np.zeros((n_frames, 0)), frame_time
    if len(rows) > n_frames:               # before converting more values than announced
        rest = tokens.lines[rows[-1][0]:]
        found = len(rows) + sum(map(bool, map(str.strip, rest)))
        raise tokens.fail(f"'Frames: {n_frames}' disagrees with the motion: expected {n_frames} "
                          f"lines of values, found {found} (lines {rows[0][0]}–{tokens.last_line})",
                          frames_line)
    words = [s.split() for _, s in rows]
    try:                                   # fast path; any problem → the in-order scan
        if any(len(w) != n_channels for w in words) or any(_NOT_NUMERIC.search(s) for _, s in rows):
            raise ValueError
        values = np.array([w for row in words for w in row], dtype=np.float64)
        if not np.all(np.abs(values) <= MAX_VALUE):        # NaN, infinity, out of range
            raise ValueError
    except ValueError:
        _raise_first_bad_row(tokens, rows, n_channels)
    if len(rows) != n_frames:
        span = f"lines {rows[0][0]}–{rows[-1][0]}" if rows else "none"
        raise tokens.fail(f"'Frames: {n_frames}' disagrees with the motion: expected {n_frames} "
                          f"lines of values, found {len(rows)} ({span})", frames_line)
    return values.reshape(n_frames, n_channels), frame_time


def _raise_first_bad_row(tokens: _Tokens, rows: list[tuple[int, str]], n_channels: int) -> None:
    """Raise for the first motion line with a word that is not a finite number or with the
    wrong number of values."""
    for line, text in rows:
        words = text.split()
        for word in words:
            _number(tokens, word, line, "a number")
        if len(words) != n_channels:
            raise tokens.fail(f"expected {n_channels} values on this line of motion (one per "
                              f"channel), got {len(words)}", line)
    raise tokens.fail("expected numbers in the motion", rows[0][0] if rows else None)


def _split_lines(raw: bytes) -> list[str]:
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError:
        text = raw.decode("latin-1")
    return text.replace("\r\n", "\n").replace("\r", "\n").split("\n")     # LF, CRLF or CR


def _guess_scale(path: str, height: float) -> tuple[str, float]:
    for unit, metres, low, high in UNIT_GUESSES:
        if low <= height <= high:
            return unit, metres
    if not 0.5 <= height <= 3.0:
        warnings.warn(f"{path}: cannot tell the unit from the rest height {height:.4g}; reading it "
                      "as metres. Pass scale= (metres per file unit) to choose.", UserWarning,
                      stacklevel=3)
    return "metres", 1.0


def _nice_fps(frame_time: float, written: str) -> float:
    raw = 1.0 / frame_time
    try:
        half_unit = 0.5 * 10.0 ** Decimal(written).as_tuple().exponent
    except (InvalidOperation, TypeError, OverflowError):
        half_unit = 0.0
    near = [r for r in NICE_FPS
            if abs(raw - r) <= 1e-4 * r
            or (abs(1.0 / r - frame_time) <= half_unit and abs(raw - r) <= 1e-3 * r)]
    return min(near, key=lambda r: abs(raw - r)) if near else raw


def _rest_points(tokens: _Tokens, joints: list[_Joint]) -> np.ndarray:
    """Rest-pose positions of the joints and End Sites (file units); must be finite."""
    heads: list[np.ndarray] = []
    points = []
    with np.errstate(over="ignore", invalid="ignore"):
        for j in joints:
            head = j.offset + (heads[j.parent] if j.parent >= 0 else 0.0)
            heads.append(head)
            points.append((head, j.line))
            if j.end_site is not None:
                points.append((head + j.end_site, j.end_line))
    for p, line in points:
        if not np.all(np.isfinite(p)):
            raise tokens.fail("the OFFSETs add up to infinity; expected the lengths of a skeleton",
                              line)
    return np.array([p for p, _ in points])


def _euler_order(channels: tuple[str, ...]) -> str:
    letters = "".join(c[0] for c in channels if c.endswith("rotation"))
    return letters + "".join(a for a in "XYZ" if a not in letters)


def read(path: str | os.PathLike, *, scale: float | None = None, up_axis: str = "y") -> BvhFile:
    """Read a BVH file: its skeleton, its motion and what was guessed.

    Parameters
    ----------
    path : str or os.PathLike
    scale : float, optional
        Metres per file unit.  ``None`` guesses it from the rest height (see the module
        notes and :data:`UNIT_GUESSES`).
    up_axis : {"y", "z"}
        The file's up axis; a Z-up file is mapped by ``(x, y, z) → (x, z, -y)``.

    Returns
    -------
    BvhFile
        ``(skeleton, motion, info)``.

    Raises
    ------
    FileFormatError
        If the file is not a valid BVH file (with the line and what was expected).
    FileNotFoundError
        If there is no such file.
    HumocapError
        For a bad ``scale`` or ``up_axis``.

    Warns
    -----
    UserWarning
        When ``scale=None`` and the rest height fits no known unit.

    See Also
    --------
    load : the same without the info.
    """
    if up_axis not in ("y", "z", "Y", "Z"):
        raise HumocapError(f"up_axis: expected 'y' or 'z', got {up_axis!r}")
    up_axis = up_axis.lower()
    if scale is not None and (isinstance(scale, bool) or not isinstance(scale, (int, float))
                              or not math.isfinite(scale) or scale <= 0):
        raise HumocapError(f"scale: expected a positive number of metres per file unit, got {scale!r}")
    path_s = os.fspath(path)
    try:
        raw = Path(path).read_bytes()
    except FileNotFoundError:
        raise FileNotFoundError(f"{path_s}: no such BVH file") from None
    except IsADirectoryError:
        raise FileFormatError(path_s, "is a folder, expected a .bvh file") from None
    if b"\x00" in raw:
        raise FileFormatError(path_s, "contains NUL bytes: a binary file, expected BVH text", line=1)
    tokens = _Tokens(path_s, _split_lines(raw))
    joints = _parse_hierarchy(tokens)
    n_channels = sum(len(j.channels) for j in joints)
    values, frame_time = _parse_motion(tokens, n_channels, len(joints))
    rest = _rest_points(tokens, joints)
    height = float(np.ptp(rest[:, 1 if up_axis == "y" else 2]))
    if scale is None:
        unit, metres = _guess_scale(path_s, height)
    else:
        unit, metres = "given", float(scale)
    fps = _nice_fps(frame_time, _written_frame_time(tokens))
    try:
        skeleton, motion = _build(joints, values, metres, up_axis, fps)
    except HumocapError as exc:  # e.g. lengths that overflow once scaled
        raise FileFormatError(path_s, f"cannot build the skeleton and motion: {exc}") from None
    info = BvhInfo(path_s, unit, metres, height, up_axis, frame_time, fps,
                   tuple(j.channels for j in joints))
    return BvhFile(skeleton, motion, info)


def _written_frame_time(tokens: _Tokens) -> str:
    """The Frame Time as written (the line before the motion)."""
    row = tokens.next_row - 1
    match = _FRAME_TIME.fullmatch(tokens.lines[row].strip())
    return match.group(1).strip() if match else ""


def load(path: str | os.PathLike, *, scale: float | None = None,
         up_axis: str = "y") -> tuple[Skeleton, Motion]:
    """Read a BVH file into its own skeleton and its motion (metres, Y-up).

    Parameters
    ----------
    path : str or os.PathLike
    scale : float, optional
        Metres per file unit; ``None`` guesses it (see the module notes).
    up_axis : {"y", "z"}
        The file's up axis; a Z-up file is mapped by ``(x, y, z) → (x, z, -y)``.

    Returns
    -------
    skeleton : Skeleton
        The file's joints (End Sites are segment ends), with per-joint Euler orders.
    motion : Motion
        Root positions, rotations, ``offsets`` for joints with position channels, fps.

    Raises
    ------
    FileFormatError
        If the file is not a valid BVH file (with the line and what was expected).

    See Also
    --------
    read : the same plus a :class:`BvhInfo` (the unit and frame rate chosen).

    Examples
    --------
    >>> skeleton, motion = load("walk.bvh")                     # a CMU walk, 120 fps
    >>> positions = motion.joint_positions()
    >>> len(skeleton), positions.shape
    (31, (994, 31, 3))
    """
    skeleton, motion, _ = read(path, scale=scale, up_axis=up_axis)
    return skeleton, motion


def _build(joints: list[_Joint], values: np.ndarray, metres: float, up_axis: str,
           fps: float) -> tuple[Skeleton, Motion]:
    """Skeleton and Motion from the parsed joints and values (F, C)."""
    n, n_frames = len(joints), len(values)
    # Column of every channel; -1 (the appended zero column) for absent ones.
    padded = np.concatenate([values, np.zeros((n_frames, 1))], axis=1)
    rot_cols = np.full((n, 3), -1)
    pos_cols = np.full((n, 3), -1)
    orders = []
    start = 0
    for j, joint in enumerate(joints):
        order = _euler_order(joint.channels)
        orders.append(order)
        for k, channel in enumerate(joint.channels):
            axis = "XYZ".index(channel[0])
            if channel.endswith("position"):
                pos_cols[j, axis] = start + k
            else:
                rot_cols[j, order.index(channel[0])] = start + k
        start += len(joint.channels)
    angles = padded[:, rot_cols]                                   # (F, J, 3), degrees
    quats = np.empty((n_frames, n, 4))
    for order in set(orders):
        cols = [j for j, o in enumerate(orders) if o == order]
        quats[:, cols] = quat_from_euler(angles[:, cols], order, degrees=True)
    offsets = np.array([j.offset for j in joints])
    moving = (pos_cols >= 0).any(axis=1)
    local = np.where(moving[None, :, None], padded[:, pos_cols], offsets[None])  # (F, J, 3)
    children = {}
    for j in range(n - 1, 0, -1):
        children[joints[j].parent] = j
    ends = np.array([j.end_site if j.end_site is not None
                     else offsets[children[i]] if i in children else np.zeros(3)
                     for i, j in enumerate(joints)])
    with np.errstate(over="ignore", invalid="ignore"):
        offsets, ends, local = offsets * metres, ends * metres, local * metres
    if up_axis == "z":
        offsets, ends, local = (_y_up(a) for a in (offsets, ends, local))
        quats = quats[..., [0, 1, 3, 2]] * np.array([1.0, 1.0, 1.0, -1.0])
        orders = [o.translate(_Z_UP_ORDER) for o in orders]
    with np.errstate(over="ignore", invalid="ignore"):
        radii = 0.1 * np.linalg.norm(ends, axis=1)
    names = tuple(j.name for j in joints)
    skeleton = Skeleton(names, np.array([j.parent for j in joints]), offsets, tuple(orders),
                        segment_ends=ends, segment_radii=radii, symmetric=False)
    per_frame = local if moving[1:].any() else None
    return skeleton, Motion(local[:, 0], quats, fps, skeleton, per_frame)


def _y_up(v: np.ndarray) -> np.ndarray:
    """Z-up vectors (..., 3) in the Y-up world: ``(x, y, z) → (x, z, -y)``."""
    return v[..., [0, 2, 1]] * np.array([1.0, 1.0, -1.0]) + 0.0


# ============================================================================ writing
