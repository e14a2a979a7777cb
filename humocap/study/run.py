"""Running the key-frame study: how well do N-frame keys and each interpolation method
rebuild real motion?  The measurement, as pure functions of (clip, settings), and the
runner that maps them over clips (:func:`run_study`).

The method this project follows poses a key every ~18 frames (78 keys for ~1400 frames) and
interpolates by slerp, claiming that this suffices and that slerp beats Euler-angle,
axis-angle and normalised-quaternion (nlerp) interpolation.  This module measures it on
motion capture: take the captured pose every N frames (and the last frame) as the keys,
rebuild every frame from them with each method (exactly as
:meth:`humocap.KeyframeSet.interpolate` would), and compare with the capture.

Per clip, key spacing and method (:class:`MethodResult`):

* **rotation error**: geodesic angle between the rebuilt and captured *local* joint
  rotation (:func:`humocap.rotations.quat_angle`), degrees; mean, 99th percentile and max
  over joints × frames.  Joints whose capture jumps by more than ``GLITCH_STEP_DEG`` between two
  consecutive frames (the CMU clips' thumbs flip by ~180°: capture noise no key spacing
  can follow) are left out and listed (``excluded_joints``); ``exclude_glitches=False``
  keeps them.
* **position error**: distance between rebuilt and captured joint centres
  (:meth:`humocap.Motion.joint_positions`, the file's own skeleton, metres → mm), all
  joints; mean and max over joints × frames.
* **smoothness**: RMS angular acceleration, deg/s², over the measured joints and frames
  (body-frame angular velocity ``ω_t = log(q_t⁻¹ q_{t+1}) · fps``, acceleration its
  finite difference × fps).  The capture's own value is given for comparison: lower than
  the capture means the rebuild is smoother than the motion (it has lost detail), much
  higher means kinks at the keys.

Frame rates: motion capture is often 120 fps, but video is ~30 fps and fast motion is where
the methods differ, so :func:`run_study` also studies each clip faster than
``resample_fps`` resampled to it (:func:`resample`).

The units of work are :func:`errors_task` and :func:`advice_task`: module-level functions
of a clip's path and plain settings, returning plain results, so that they pickle for the
batch engine's workers (``workers=``, ``client=``; :mod:`humocap.batch.engine`) and give the
same numbers in any process.  :func:`clip_parts` groups them into one clip's units of
work and :func:`assemble_clip` puts their results together.  The report is
:mod:`humocap.study.report`; the figure :func:`humocap.plots.plot_error_vs_n`.
"""

from __future__ import annotations

import functools
import math
import os
import time
import warnings
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .. import _quat
from ..advice import rebuild, rebuild_rotations, suggest_keys, uniform_keys
from ..errors import HumocapError
from ..interpolation import METHODS, interpolate_rotations
from ..motion import Motion
from ..skeleton import Skeleton, forward_kinematics

__all__ = [
    "DEFAULT_BOUNDS_DEG",
    "DEFAULT_EVERYS",
    "GLITCH_STEP_DEG",
    "METHOD_EVERY",
    "AdviceResult",
    "ClipResult",
    "ClipStudy",
    "MethodResult",
    "StudyResult",
    "SPLIT_BYTES",
    "TaskResult",
    "advice_task",
    "assemble_clip",
    "best_uniform_every",
    "clip_part",
    "clip_parts",
    "compare_advice",
    "errors_task",
    "glitch_joints",
    "load_clip",
    "resample",
    "rms_angular_acceleration",
    "run_study",
    "study_clip",
    "study_motion",
]

#: A joint turning more than this between two consecutive captured frames is a glitch.
GLITCH_STEP_DEG = 90.0
#: Key spacings studied by default (frames).
DEFAULT_EVERYS = (6, 12, 18, 24, 36)
#: Error bounds for the suggest_keys vs uniform comparison (degrees).
DEFAULT_BOUNDS_DEG = (5.0,)
#: The method's own spacing: 78 keys for ~1400 frames.
METHOD_EVERY = 18


# ============================================================================ results
@dataclass(frozen=True)
class MethodResult:
    """One method's rebuild of one clip from one key spacing (angles in degrees).

    ``worst_turn_deg`` is the geodesic angle between the two keys around the worst frame
    (for the worst joint), ``worst_path_deg`` the angle the captured joint actually turns
    through between them (sum of frame-to-frame angles): when the path is much longer than
    the turn, the joint does not move along a great circle between the keys.
    """

    method: str
    mean_rot_deg: float
    p99_rot_deg: float
    max_rot_deg: float
    max_rot_joint: str
    max_rot_frame: int
    worst_turn_deg: float
    worst_path_deg: float
    mean_pos_mm: float
    max_pos_mm: float
    rms_acc_deg_s2: float


@dataclass(frozen=True)
class ClipResult:
    """One clip rebuilt from a key every ``every`` frames (plus the last) by each method."""

    name: str
    fps: float
    n_frames: int
    n_joints: int
    every: int
    n_keys: int
    excluded_joints: tuple[str, ...]
    capture_rms_acc_deg_s2: float
    methods: dict[str, MethodResult]

    def __getitem__(self, method: str) -> MethodResult:
        return self.methods[method]


@dataclass(frozen=True)
class AdviceResult:
    """Keys needed for one error bound: :func:`suggest_keys` vs the best uniform spacing.

    ``uniform_every`` is the largest spacing N whose uniform keys meet the bound
    (``uniform_keys`` keys); ``same_keys_every`` the closest uniform spacing with no more
    keys than suggested (``same_keys`` keys), and ``same_keys_mean_deg``/``same_keys_max_deg``
    its errors.
    """

    method: str
    bound_deg: float
    n_frames: int
    suggested_keys: int
    suggested_max_gap: int
    suggested_mean_deg: float
    uniform_every: int
    uniform_keys: int
    same_keys_every: int
    same_keys: int
    same_keys_mean_deg: float
    same_keys_max_deg: float
    seconds: float

    @property
    def saving(self) -> float:
        """Fraction of the uniform keys that suggest_keys saves."""
        return 1.0 - self.suggested_keys / self.uniform_keys


@dataclass
class ClipStudy:
    """Everything measured on one clip (one frame rate): per key spacing and advice."""

    name: str
    source: str
    fps: float
    n_frames: int
    n_joints: int
    excluded_joints: tuple[str, ...]
    by_every: dict[int, ClipResult] = field(default_factory=dict)
    advice: list[AdviceResult] = field(default_factory=list)
    seconds: float = 0.0
    cpu_seconds: float = 0.0

    @property
    def resampled(self) -> bool:
        return "@" in self.name


@dataclass
class StudyResult:
    """The whole study: its settings and one :class:`ClipStudy` per clip and frame rate."""

    clips: list[ClipStudy]
    everys: tuple[int, ...]
    methods: tuple[str, ...]
    bounds_deg: tuple[float, ...]
    resample_fps: float | None
    exclude_glitches: bool
    seconds: float = 0.0
    headline_every: int = METHOD_EVERY
    workers: int = 1

    @property
    def cpu_seconds(self) -> float:
        """CPU time of all the work, in whichever process it ran (wall time on a shared
        machine depends on what else runs; this does not)."""
        return sum(c.cpu_seconds for c in self.clips)

    def resampled_of(self, clip: ClipStudy) -> ClipStudy | None:
        """The study of `clip`'s file resampled to :attr:`resample_fps`; None if there is
        none (a clip not faster than that) or `clip` is itself the resampled one."""
        if clip.resampled:
            return None
        return next((c for c in self.clips if c.resampled and c.source == clip.source), None)


# ============================================================================ clips
def load_clip(path: str | os.PathLike) -> tuple[Skeleton, Motion]:
    """A BVH clip on its own skeleton, in metres, with its up axis detected.

    BVH does not say which axis is up.  The file is read as Y-up; if its rest pose is
    taller along Z than along Y (a Z-up file, e.g. the AnimatedDrawings clips), it is read
    again as Z-up.  The up axis does not change local rotation errors (a fixed change of
    basis), but it decides the unit guess from the rest height, hence the millimetres.
    """
    from ..io import bvh
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)       # unit guesses of the wrong axis
        skeleton, motion = bvh.load(path)
        rest = np.tile([1.0, 0.0, 0.0, 0.0], (len(skeleton), 1))
        pos, _ = forward_kinematics(skeleton, skeleton.offsets[0], rest)
        extent = np.ptp(pos, axis=0)
        if extent[2] > extent[1]:
            skeleton, motion = bvh.load(path, up_axis="z")
    return skeleton, motion


def glitch_joints(motion: Motion, max_step_deg: float = GLITCH_STEP_DEG) -> list[int]:
    """Joints whose rotation jumps by more than ``max_step_deg`` between consecutive frames."""
    if len(motion) < 2:
        return []
    step = _quat.angle(motion.rotations[:-1], motion.rotations[1:])
    return [int(j) for j in np.flatnonzero(step.max(axis=0) > np.radians(max_step_deg))]


def resample(motion: Motion, fps: float) -> Motion:
    """The motion at another frame rate, over the same time span.

    New frame ``i`` is at time ``i / fps``; it is taken from the original frames around
    it: rotations by slerp between the two neighbouring frames (shortest path, per joint),
    root positions and per-frame offsets linearly.  When the original rate is a whole
    multiple of ``fps`` (120 → 30) every frame falls on an original one and the result is
    exactly every k-th frame (no interpolation).  No low-pass filter: a video frame is a
    sample of the pose at one instant (key frames are posed on single frames), so plain
    decimation is the model.
    """
    if isinstance(fps, bool) or not np.isfinite(fps) or fps <= 0:
        raise HumocapError(f"fps: expected a positive frame rate, got {fps!r}")
    n = len(motion)
    duration = (n - 1) / motion.fps
    m = int(math.floor(duration * fps + 1e-9)) + 1
    ratio = motion.fps / fps
    if abs(ratio - round(ratio)) < 1e-9 and round(ratio) >= 1:
        idx = np.arange(m) * int(round(ratio))
        off = None if motion.offsets is None else motion.offsets[idx]
        return Motion(motion.root_positions[idx], motion.rotations[idx], fps, motion.skeleton, off)
    x = np.arange(m) * ratio                                 # fractional original frames
    near = np.round(x)
    x = np.where(np.abs(x - near) < 1e-9, near, x)
    x = np.minimum(x, n - 1)
    src = np.arange(n, dtype=float)
    rot = interpolate_rotations(src, motion.rotations, x, "slerp")
    root = np.stack([np.interp(x, src, motion.root_positions[:, c]) for c in range(3)], axis=-1)
    off = None
    if motion.offsets is not None:
        flat = motion.offsets.reshape(n, -1)
        off = np.stack([np.interp(x, src, flat[:, c]) for c in range(flat.shape[1])], axis=-1)
        off = off.reshape((m,) + motion.offsets.shape[1:])
    return Motion(root, rot, fps, motion.skeleton, off)


def rms_angular_acceleration(rotations: np.ndarray, fps: float) -> float:
    """RMS angular acceleration (deg/s²) of rotations (F, J, 4) over joints × frames."""
    if len(rotations) < 3:
        return 0.0
    omega = _quat.rotvec(_quat.multiply(_quat.conjugate(rotations[:-1]), rotations[1:])) * fps   # (F-1, J, 3)
    acc = np.diff(omega, axis=0) * fps
    return float(np.degrees(np.sqrt(np.mean(np.sum(acc * acc, axis=-1)))))


# ============================================================================ one clip
def study_motion(motion: Motion, every: int = METHOD_EVERY, methods: Sequence[str] = METHODS, *,
                 name: str = "motion", exclude: Sequence[int] = (),
                 reference_positions: np.ndarray | None = None) -> ClipResult:
    """Rebuild ``motion`` from a key every ``every`` frames (plus the last) by each method.

    Parameters
    ----------
    motion : Motion
    every : int
        Key spacing N, frames.
    methods : sequence of str
        Any of :data:`humocap.interpolation.METHODS`.
    name : str
        The clip's name in the result.
    exclude : sequence of int
        Joints left out of the rotation errors and the smoothness (glitches); positions
        always use every joint.
    reference_positions : ndarray (F, J, 3), optional
        ``motion.joint_positions()``, when already computed (saves one FK per call).

    Returns
    -------
    ClipResult
    """
    for m in methods:
        if m not in METHODS:
            raise HumocapError(f"methods: expected any of {', '.join(METHODS)}, got {m!r}")
    keys = uniform_keys(len(motion), every)
    names = motion.skeleton.joint_names
    keep = np.setdiff1d(np.arange(len(names)), np.asarray(exclude, dtype=int))
    ref_pos = motion.joint_positions() if reference_positions is None else reference_positions
    original = motion.rotations[:, keep]
    out = {}
    for method in methods:
        rebuilt = rebuild(motion, keys, method)
        err = np.degrees(_quat.angle(rebuilt.rotations[:, keep], original))        # (F, Jk)
        worst = np.unravel_index(int(np.argmax(err)), err.shape)
        wf, wj = int(worst[0]), int(keep[worst[1]])
        ka = int(keys[max(np.searchsorted(keys, wf, side="right") - 1, 0)])
        kb = int(keys[min(np.searchsorted(keys, wf, side="right"), len(keys) - 1)])
        qj = motion.rotations[:, wj]
        turn = float(np.degrees(_quat.angle(qj[ka], qj[kb])))
        path = float(np.degrees(_quat.angle(qj[ka:kb], qj[ka + 1:kb + 1]).sum()))
        pos = np.linalg.norm(rebuilt.joint_positions() - ref_pos, axis=-1) * 1000.0
        out[method] = MethodResult(
            method, float(err.mean()), float(np.percentile(err, 99)), float(err.max()),
            names[wj], wf, turn, path,
            float(pos.mean()), float(pos.max()),
            rms_angular_acceleration(rebuilt.rotations[:, keep], motion.fps))
    return ClipResult(name, motion.fps, len(motion), len(names), int(every), len(keys),
                      tuple(names[j] for j in exclude),
                      rms_angular_acceleration(original, motion.fps), out)


def _clip_name(path) -> str:
    return Path(path).stem


def study_clip(path: str | os.PathLike, every: int = METHOD_EVERY, methods: Sequence[str] = METHODS,
               resample_fps: float | None = None, *, exclude_glitches: bool = True) -> ClipResult:
    """:func:`study_motion` on a BVH clip, optionally resampled to ``resample_fps`` first.

    Glitch joints (see :func:`glitch_joints`) are found on the clip as captured and left
    out of the rotation errors unless ``exclude_glitches=False``.
    """
    _, motion = load_clip(path)
    exclude = glitch_joints(motion) if exclude_glitches else []
    name = _clip_name(path)
    if resample_fps is not None:
        motion = resample(motion, resample_fps)
        name += f"@{resample_fps:g}fps"
    return study_motion(motion, every, methods, name=name, exclude=exclude)


# ============================================================================ advice
def best_uniform_every(motion: Motion, max_error_deg: float, method: str = "slerp", *,
                       joints: Sequence[int] | None = None, max_every: int | None = None) -> int:
    """The largest spacing N <= ``max_every`` whose uniform keys (:func:`uniform_keys`)
    rebuild ``motion`` within ``max_error_deg`` on every frame and joint of ``joints``.

    Every N from ``max_every`` down is tried with the real rebuild (errors are not
    monotone in N: a spacing can pass where a shorter one fails, by where its keys fall),
    so this is the best uniform spacing, not the first that fails.  N = 1 always passes.
    """
    n = len(motion)
    cols = np.arange(len(motion.skeleton)) if joints is None else np.asarray(joints, dtype=int)
    eps = np.radians(max_error_deg)
    top = max(1, min(n - 1, n - 1 if max_every is None else int(max_every)))
    original = motion.rotations[:, cols]
    for every in range(top, 1, -1):
        rot = rebuild_rotations(motion, uniform_keys(n, every), method, cols)
        if _quat.angle(rot, original).max() <= eps:
            return every
    return 1


def compare_advice(motion: Motion, bound_deg: float, method: str = "slerp", *,
                   joints: Sequence[int] | None = None) -> AdviceResult:
    """How many keys :func:`suggest_keys` and the best uniform spacing need for one bound,
    and how uniform keys do with as many keys as suggested.

    Uniform spacings up to 1.5× the suggested keys' mean gap are tried: a uniform key set
    with fewer keys than the suggestion would beat a minimum (it can only happen where
    the DP is not exact, see :func:`humocap.advice.suggest_keys`), and the margin leaves
    room for that.
    """
    cols = np.arange(len(motion.skeleton)) if joints is None else np.asarray(joints, dtype=int)
    t0 = time.perf_counter()
    keys = suggest_keys(motion, bound_deg, method, joints=joints)
    seconds = time.perf_counter() - t0
    n = len(motion)
    mean_gap = (n - 1) / max(len(keys) - 1, 1)
    every = best_uniform_every(motion, bound_deg, method, joints=joints,
                               max_every=int(math.ceil(1.5 * mean_gap)) + 1)
    original = motion.rotations[:, cols]
    sugg = np.degrees(_quat.angle(rebuild_rotations(motion, keys, method, cols), original))
    same = max(1, int(math.ceil(mean_gap - 1e-9)))        # uniform with at most as many keys
    err = np.degrees(_quat.angle(rebuild_rotations(motion, uniform_keys(n, same), method, cols), original))
    return AdviceResult(method, float(bound_deg), n, len(keys), int(np.diff(keys).max(initial=0)),
                        float(sugg.mean()), every, len(uniform_keys(n, every)), same,
                        len(uniform_keys(n, same)), float(err.mean()), float(err.max()), seconds)


# ============================================================================ the study
#: What a task returns: (its result, wall seconds, CPU seconds).
TaskResult = tuple[object, float, float]


@functools.lru_cache(maxsize=4)
def _variant(path: str, fps: float | None, exclude_glitches: bool) -> tuple[str, Motion, tuple[int, ...]]:
    """A clip as captured (``fps=None``) or resampled, its name and glitch joints (cached:
    the tasks of one clip in one process load it once, and its resampling starts from the
    clip as captured, cached; the cache changes no result)."""
    if fps is not None:
        name, captured, exclude = _variant(path, None, exclude_glitches)
        return f"{name}@{fps:g}fps", resample(captured, fps), exclude
    _, motion = load_clip(path)
    exclude = tuple(glitch_joints(motion)) if exclude_glitches else ()
    return _clip_name(path), motion, exclude


def errors_task(path: str, fps: float | None, exclude_glitches: bool,
                everys: tuple[int, ...], methods: tuple[str, ...]) -> TaskResult:
    """One unit of work: the errors of every key spacing of one clip at one rate.

    Parameters
    ----------
    path : str
        The BVH clip.
    fps : float or None
        Resample to this rate first (:func:`resample`); None: as captured.
    exclude_glitches : bool
        Leave the glitch joints (:func:`glitch_joints`, found as captured) out of the
        rotation errors.
    everys, methods
        Key spacings and interpolation methods.

    Returns
    -------
    (dict of int to ClipResult, float, float)
        :func:`study_motion` per spacing, then the wall and CPU seconds it took.
    """
    t0, c0 = time.perf_counter(), time.process_time()
    name, m, exclude = _variant(path, fps, exclude_glitches)
    ref = m.joint_positions()
    out = {e: study_motion(m, e, methods, name=name, exclude=exclude, reference_positions=ref)
           for e in everys}
    return out, time.perf_counter() - t0, time.process_time() - c0


def advice_task(path: str, fps: float | None, exclude_glitches: bool,
                bound_deg: float, method: str) -> TaskResult:
    """One unit of work: :func:`compare_advice` of one clip at one rate, for one bound and
    method, over the joints that are not glitches (parameters as :func:`errors_task`).

    Returns
    -------
    (AdviceResult, float, float)
        The comparison, then the wall and CPU seconds it took.
    """
    t0, c0 = time.perf_counter(), time.process_time()
    _, m, exclude = _variant(path, fps, exclude_glitches)
    keep = [j for j in range(len(m.skeleton)) if j not in exclude]
    out = compare_advice(m, bound_deg, method, joints=keep)
    return out, time.perf_counter() - t0, time.process_time() - c0


def _expand(paths: Iterable[str | os.PathLike]) -> list[str]:
    out = []
    for p in paths:
        p = Path(p)
        if p.is_dir():
            found = sorted(p.glob("*.bvh"))
            if not found:
                raise HumocapError(f"{p}: no .bvh files in this folder")
            out += [str(f) for f in found]
        elif p.is_file():
            out.append(str(p))
        else:
            raise FileNotFoundError(f"{p}: no such file or folder")
    if not out:
        raise HumocapError("paths: expected at least one BVH file or folder")
    return out


#: Clip files at least this big are split into one part per rate and comparison (so that
#: the workers share a long clip); smaller ones are one part (less scheduling per clip).
SPLIT_BYTES = 300_000

#: What :func:`clip_part` returns per rate: (name, fps, n_frames, n_joints, excluded joint
#: names), the errors per spacing ({} if none asked), the advice results, wall s, CPU s.
RatePart = tuple[tuple, dict, list, float, float]


def clip_part(path: str, rates: tuple[float | None, ...], exclude_glitches: bool,
              everys: tuple[int, ...], methods: tuple[str, ...],
              advice: tuple[tuple[float, str], ...]) -> list[tuple[float | None, RatePart]]:
    """One unit of work of a clip for the batch engine: :func:`errors_task` (if `everys`)
    and one :func:`advice_task` per ``(bound, method)`` of `advice`, at each of `rates`
    (None: as captured) that applies (a resampling rate applies to a clip faster than it).

    Returns ``[(rate, RatePart), ...]`` for the rates that apply, in the order given."""
    _, captured, _ = _variant(path, None, exclude_glitches)
    out = []
    for fps in rates:
        if fps is not None and not captured.fps > fps * 1.01:
            continue
        name, m, exclude = _variant(path, fps, exclude_glitches)
        meta = (name, float(m.fps), len(m), len(m.skeleton), tuple(m.skeleton.joint_names[j] for j in exclude))
        errors, found, seconds, cpu = {}, [], 0.0, 0.0
        if everys:
            errors, s, c = errors_task(path, fps, exclude_glitches, everys, methods)
            seconds, cpu = seconds + s, cpu + c
        for bound, method in advice:
            r, s, c = advice_task(path, fps, exclude_glitches, bound, method)
            found.append(r)
            seconds, cpu = seconds + s, cpu + c
        out.append((fps, (meta, errors, found, seconds, cpu)))
    return out


def clip_parts(path: str, everys: tuple[int, ...], methods: tuple[str, ...], resample_fps: float | None,
               advice: tuple[tuple[float, str], ...], exclude_glitches: bool, *,
               split: bool | None = None) -> list[tuple[Callable, tuple]]:
    """The parts of one clip's study, ``(clip_part, args)`` each: one part, or (`split`,
    default: a file of :data:`SPLIT_BYTES` or more) one per rate for the errors and one per
    rate and comparison.  The results do not depend on the split (:func:`assemble_clip`)."""
    rates = (None,) if resample_fps is None else (None, float(resample_fps))
    if split is None:
        split = os.path.getsize(path) >= SPLIT_BYTES
    if not split:
        return [(clip_part, (path, rates, exclude_glitches, everys, methods, advice))]
    parts = []
    for fps in rates:
        parts.append((clip_part, (path, (fps,), exclude_glitches, everys, methods, ())))
        parts += [(clip_part, (path, (fps,), exclude_glitches, (), methods, (a,))) for a in advice]
    return parts


def assemble_clip(path: str, results: list[list[tuple[float | None, RatePart]]]) -> list[ClipStudy]:
    """A clip's :class:`ClipStudy` per rate (as captured, then resampled) from the results
    of its parts (:func:`clip_parts`), in the parts' order."""
    by_rate: dict[float | None, ClipStudy] = {}
    for part in results:
        for fps, (meta, errors, advice, seconds, cpu) in part:
            cs = by_rate.get(fps)
            if cs is None:
                cs = by_rate[fps] = ClipStudy(meta[0], path, meta[1], meta[2], meta[3], meta[4])
            cs.by_every.update(errors)
            cs.advice += advice
            cs.seconds += seconds
            cs.cpu_seconds += cpu
    return [by_rate[k] for k in sorted(by_rate, key=lambda f: -1.0 if f is None else f)]


def run_study(paths: Iterable[str | os.PathLike], everys: Sequence[int] = DEFAULT_EVERYS,
              methods: Sequence[str] = METHODS, *, resample_fps: float | None = 30.0,
              bounds_deg: Sequence[float] = DEFAULT_BOUNDS_DEG,
              advice_methods: Sequence[str] | None = None, exclude_glitches: bool = True,
              headline_every: int = METHOD_EVERY, workers: int = 1, client=None,
              progress: Callable[[int, int, list[ClipStudy]], None] | None = None) -> StudyResult:
    """The study on several clips: error vs key spacing per method, and suggest_keys vs uniform.

    Parameters
    ----------
    paths : iterable of paths
        BVH files, or folders (their ``*.bvh``, sorted).
    everys : sequence of int
        Key spacings N to study (``headline_every`` is added if missing).
    methods : sequence of str
        Interpolation methods.
    resample_fps : float or None
        Also study every clip faster than this, resampled to it (:func:`resample`).
    bounds_deg : sequence of float
        Error bounds for the suggest_keys vs uniform comparison.
    advice_methods : sequence of str, optional
        Methods for that comparison (default: ``methods``).
    exclude_glitches : bool
        Leave glitch joints out of rotation errors and advice (see the module notes).
    headline_every : int
        The spacing the summary and conclusion speak of (the method's 18).
    workers : int
        1: in this process; more: on a new Dask LocalCluster of that many worker processes
        (:mod:`humocap.batch.engine`).  Each clip is one unit of work, a long one split
        into a part per rate and comparison (:func:`clip_parts`).
    client : distributed.Client, optional
        Run on this Dask client's cluster instead (``workers`` is then ignored).
    progress : callable, optional
        Called ``progress(done, total, [clip_study, ...])`` as each clip is done (``total``
        clips; the list holds the clip as captured and, if studied, resampled).

    Raises
    ------
    The first failed clip's exception (in the order of the clips), after all have run.
    """
    from ..batch.engine import Unit, execute, open_client

    files = _expand(paths)
    everys = tuple(sorted({int(e) for e in everys} | {int(headline_every)}))
    methods = tuple(methods)
    advice_methods = methods if advice_methods is None else tuple(advice_methods)
    bounds = tuple(float(b) for b in bounds_deg)
    advice = tuple((b, m) for b in bounds for m in advice_methods)
    for m in methods + advice_methods:
        if m not in METHODS:
            raise HumocapError(f"methods: expected any of {', '.join(METHODS)}, got {m!r}")
    t0 = time.perf_counter()
    units = [Unit(f"study-{_clip_name(f)}", tuple(clip_parts(f, everys, methods, resample_fps, advice,
                                                             exclude_glitches)), (assemble_clip, (f,)),
                  size=os.path.getsize(f))        # on Dask the largest parts go first
             for f in files]
    done = 0

    def finished(outcome) -> None:
        nonlocal done
        done += 1
        if progress and outcome.ok:
            progress(done, len(units), outcome.value)

    with open_client(client, workers=workers, serial=client is None and workers <= 1,
                     preload=("humocap.study.run",)) as c:
        ordered = execute(units, c, on_done=finished)
        n_workers = 1 if c is None else len(c.scheduler_info()["workers"])
    for o in ordered:
        if not o.ok:
            raise o.exception if o.exception is not None else HumocapError(o.error)
    studies = [cs for o in ordered for cs in o.value]
    return StudyResult(studies, everys, methods, bounds, resample_fps, exclude_glitches,
                       time.perf_counter() - t0, int(headline_every), n_workers)
