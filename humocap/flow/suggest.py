"""Deciding: candidate key frames from a motion profile (:func:`suggest_video_keys`).

The method puts keys at the start and the end of every movement, and where the camera
starts (or stops) moving.  A movement is a stretch where the smoothed body speed rises
above a threshold that adapts to the noise (hysteresis: it ends when the speed falls below
half of that), and the camera moves where its *drift* (the fitted motion averaged over
~0.3 s, so that hand-held shake and a walking operator's bob, which go back and forth,
cancel, while a pan, tilt or zoom adds up) exceeds a threshold.  Thresholds are documented
at :func:`suggest_video_keys`; :func:`decision_signals` gives the curves it decides on
(what :func:`humocap.plots.plot_profile` draws).

numpy and scipy only: no OpenCV and no video code, so every decision can be tested on a
:class:`~humocap.flow.types.MotionProfile` built from numbers.  Speeds are px/s at the
analysis size, frames 0-based video indices, times ``frame / fps``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from humocap.errors import HumocapError

from .types import PRIORITY, KeyCandidate, MotionProfile

__all__ = [
    "CAMERA_ON", "CAMERA_SMOOTH_S", "DEFAULTS", "EXTREME_RATIO", "MIN_MOVE_S", "MIN_STILL_S",
    "MOTION_ON", "NOISE_FACTOR", "OFF_RATIO", "SMOOTH_S", "Signals", "decision_signals",
    "suggest_video_keys",
]

#: Defaults of :func:`suggest_video_keys` (speeds in px/s at the analysis size).
MOTION_ON = 12.0          # body speed a movement must exceed (at least)
NOISE_FACTOR = 3.0        # ... and this many times the flow noise
CAMERA_ON = 20.0          # camera drift a camera move must exceed
OFF_RATIO = 0.5           # hysteresis: a movement ends below this fraction of its threshold
SMOOTH_S = 0.06           # s, Gaussian sigma smoothing the body speed
CAMERA_SMOOTH_S = 0.15    # s, Gaussian sigma averaging the camera motion into its drift
MIN_MOVE_S = 0.12         # s, shorter movements are ignored
MIN_STILL_S = 0.2         # s, shorter pauses do not split a movement
EXTREME_RATIO = 0.6       # an extreme slows down to this fraction of both neighbouring peaks
#: The keyword arguments of :func:`decision_signals` (those of :func:`suggest_video_keys`
#: that shape the signals) and their defaults.
DEFAULTS = {"motion_on": MOTION_ON, "noise_factor": NOISE_FACTOR, "camera_on": CAMERA_ON,
            "off_ratio": OFF_RATIO, "smooth_s": SMOOTH_S, "camera_smooth_s": CAMERA_SMOOTH_S,
            "min_move_s": MIN_MOVE_S, "min_still_s": MIN_STILL_S}


@dataclass(frozen=True, eq=False)
class Signals:
    """What :func:`suggest_video_keys` decides on, per analysed frame (see
    :func:`decision_signals`; :func:`humocap.plots.plot_profile` draws it).

    Arrays have one entry per analysed frame of the profile; speeds are px/s at the
    analysis size.  A segment is ``(a, b, peak, threshold at the peak, index of the
    peak)``: entries ``a..b`` (inclusive) of the profile are moving.
    """

    frames: np.ndarray
    body: np.ndarray          # smoothed body speed, px/s
    body_raw: np.ndarray      # 3-median body speed
    body_on: np.ndarray       # threshold, px/s
    body_on_typical: float    # its median over the clip
    camera: np.ndarray        # camera drift, px/s
    camera_fine: np.ndarray   # 3-median camera speed, for placing the edges
    camera_on: np.ndarray
    drift: np.ndarray         # (K, 4) smoothed shift x, y (px/s), rotation, zoom (px/s at r)
    off_ratio: float
    body_segments: list
    camera_segments: list


def suggest_video_keys(profile: MotionProfile, *, min_gap_s: float = 0.3,
                       motion_on: float = MOTION_ON, noise_factor: float = NOISE_FACTOR,
                       camera_on: float = CAMERA_ON, off_ratio: float = OFF_RATIO,
                       smooth_s: float = SMOOTH_S, camera_smooth_s: float = CAMERA_SMOOTH_S,
                       min_move_s: float = MIN_MOVE_S, min_still_s: float = MIN_STILL_S,
                       extremes: bool = True,
                       extreme_ratio: float = EXTREME_RATIO) -> list[KeyCandidate]:
    """Candidate key frames from a :class:`MotionProfile`.

    Parameters
    ----------
    profile : MotionProfile
        From :func:`motion_profile`.
    min_gap_s : float, default 0.3
        Two candidates closer than this (seconds) are one: the one of higher priority is
        kept (first/last, then starts and stops, then extremes; then the higher score),
        and its reason names the other.  The first and the last frame are always kept
        (even when the clip is shorter than `min_gap_s`).
    motion_on : float, default 12 px/s
        A movement starts where the smoothed body speed exceeds
        ``max(motion_on, noise_factor * noise)`` (the noise smoothed over ~0.5 s) ...
    noise_factor : float, default 3
        ... so the threshold rises with the flow noise (compression, blur, parallax, a
        fast camera move), which keeps a pan or a shaky frame from reading as body motion.
    camera_on : float, default 20 px/s
        The camera moves where its drift exceeds this.  The drift is the fitted camera
        motion (shift, rotation and zoom, the latter two as the speed they give at the
        frame's r.m.s. radius) averaged with a Gaussian of sigma `camera_smooth_s`, then
        its r.m.s. speed over the frame.  20 px/s at width 320 is a pan across the whole
        frame in 16 s.
    off_ratio : float, default 0.5
        Hysteresis: a movement (of the body or the camera) goes on until its speed falls
        below ``off_ratio`` times its threshold.
    smooth_s : float, default 0.06
        Sigma (s) of the Gaussian smoothing the body speed (after a 3-frame median that
        removes one-frame glitches).
    camera_smooth_s : float, default 0.15
        Sigma (s) of the Gaussian averaging the camera motion into the drift: shake and
        a walking operator's bob (2 Hz and faster) are damped by 5 or more.
    min_move_s : float, default 0.12
        Movements shorter than this (s) are ignored.
    min_still_s : float, default 0.2
        Pauses shorter than this (s) do not split a movement.
    extremes : bool, default True
        Also suggest ``"extreme"`` frames: inside a movement, where the smoothed body
        speed dips to at most `extreme_ratio` times both neighbouring peaks.
    extreme_ratio : float, default 0.6

    Returns
    -------
    list of KeyCandidate
        Sorted by frame, no two closer than `min_gap_s`, the first and the last frame of
        the video always included.

    Notes
    -----
    Where a candidate goes: a movement's edges are first found on the smoothed signal,
    then moved inwards (never outwards) to where the 3-frame median of the unsmoothed
    speed (the body's, the camera's) crosses the hysteresis level, by at most two
    sigmas.  ``"motion_start"`` is the last frame before the movement (the still pose it
    starts from), ``"motion_stop"`` the first still frame after it; likewise for the
    camera.  A movement already going at the first frame has no start, one still going
    at the last frame no stop.  With ``profile`` taken at ``step > 1`` all of this is to
    within `step` frames.

    A start or stop whose still side had the body threshold raised by flow noise to more
    than twice its median over the clip (typically during a fast camera move, with motion
    blur) says so in its reason and has its score halved: the body was perhaps hidden in
    the noise rather than still.
    """
    _check_numbers(min_gap_s=min_gap_s, motion_on=motion_on, noise_factor=noise_factor,
                   camera_on=camera_on, off_ratio=off_ratio, smooth_s=smooth_s,
                   camera_smooth_s=camera_smooth_s, min_move_s=min_move_s,
                   min_still_s=min_still_s, extreme_ratio=extreme_ratio)
    _check_profile(profile)
    sig = _signals(profile, motion_on=motion_on, noise_factor=noise_factor,
                   camera_on=camera_on, off_ratio=off_ratio, smooth_s=smooth_s,
                   camera_smooth_s=camera_smooth_s, min_move_s=min_move_s,
                   min_still_s=min_still_s)
    frames, fps = profile.frames, profile.fps
    out: list[KeyCandidate] = []
    last = profile.n_frames - 1

    def t(f: int) -> str:
        return f"{f / fps:.2f} s"

    for (a, b, peak, on_at_peak, kp) in sig.body_segments:
        score = max(0.0, 1.0 - on_at_peak / peak)
        what = (f"body speed peaks at {peak:.0f} px/s (threshold {on_at_peak:.0f}) at "
                f"frame {int(frames[kp])}")
        if a > 0:
            f = int(frames[a - 1])
            note, s = _noisy(sig, a - 1, "before", score)
            out.append(KeyCandidate(f, "motion_start", f"movement starts after {t(f)}: "
                                    f"{what}{note}", s))
        if b < len(frames) - 1:
            f = int(frames[b])
            note, s = _noisy(sig, b + 1, "after", score)
            out.append(KeyCandidate(f, "motion_stop", f"movement stops at {t(f)}: "
                                    f"{what}{note}", s))
    for (a, b, peak, on_at_peak, kp) in sig.camera_segments:
        score = max(0.0, 1.0 - on_at_peak / peak)
        what = (f"{_describe_drift(sig.drift[kp])}, drift peaks at {peak:.0f} px/s "
                f"(threshold {on_at_peak:.0f}) at frame {int(frames[kp])}")
        if a > 0:
            f = int(frames[a - 1])
            out.append(KeyCandidate(f, "camera_start", f"camera starts moving after "
                                    f"{t(f)}: {what}", score))
        if b < len(frames) - 1:
            f = int(frames[b])
            out.append(KeyCandidate(f, "camera_stop", f"camera stops at {t(f)}: {what}",
                                    score))
    if extremes:
        out += _extremes(sig, profile, extreme_ratio)

    def state(k: int) -> str:
        body = any(a <= k <= b for a, b, *_ in sig.body_segments)
        camera = any(a <= k <= b for a, b, *_ in sig.camera_segments)
        return (f"body {'moving' if body else 'still'}, "
                f"camera {'moving' if camera else 'still'}")

    out.append(KeyCandidate(0, "first", f"first frame ({state(0)})", 1.0))
    out.append(KeyCandidate(last, "last", f"last frame ({state(len(frames) - 1)})", 1.0))
    return _deduplicate(out, min_gap_s * fps)


def decision_signals(profile: MotionProfile, **thresholds: float) -> Signals:
    """The smoothed speeds, thresholds and movements :func:`suggest_video_keys` decides on.

    Parameters
    ----------
    profile : MotionProfile
    **thresholds
        Any of :data:`DEFAULTS` (``motion_on``, ``noise_factor``, ``camera_on``,
        ``off_ratio``, ``smooth_s``, ``camera_smooth_s``, ``min_move_s``,
        ``min_still_s``), as given to :func:`suggest_video_keys`; the others take their
        defaults.

    Returns
    -------
    Signals

    Raises
    ------
    humocap.errors.HumocapError
        For an unknown keyword, a value out of range or a `profile` that is not a
        MotionProfile.
    """
    unknown = set(thresholds) - set(DEFAULTS)
    if unknown:
        raise HumocapError(f"thresholds: unknown keyword(s) {sorted(unknown)}; "
                           f"expected some of {sorted(DEFAULTS)}")
    params = dict(DEFAULTS)
    params.update(thresholds)
    _check_numbers(**params)
    _check_profile(profile)
    return _signals(profile, **params)


def _check_numbers(**values: float) -> None:
    """Every value >= 0 and finite; ratios in (0, 1]."""
    for name, value in values.items():
        if name in ("off_ratio", "extreme_ratio"):
            if not (isinstance(value, (int, float)) and 0 < value <= 1):
                raise HumocapError(f"{name}: expected a number in (0, 1], got {value!r}")
        elif not (isinstance(value, (int, float)) and 0 <= value < math.inf):
            raise HumocapError(f"{name}: expected a number >= 0, got {value!r}")


def _check_profile(profile: object) -> None:
    if not isinstance(profile, MotionProfile):
        raise HumocapError(f"profile: expected a MotionProfile, got {type(profile).__name__}")


def _noisy(sig: Signals, k: int, side: str, score: float) -> tuple[str, float]:
    """A note (and a halved score) when the still side of a body movement's edge had a
    threshold raised by flow noise (a fast camera move, blur): the body may not have been
    still there, only hidden."""
    if sig.body_on[k] > 2.0 * sig.body_on_typical:
        note = (f" (but the flow was noisy just {side}, threshold {sig.body_on[k]:.0f} "
                f"px/s: the body may not have been still)")
        return note, 0.5 * score
    return "", score


def _signals(profile: MotionProfile, *, motion_on, noise_factor, camera_on, off_ratio,
             smooth_s, camera_smooth_s, min_move_s, min_still_s) -> Signals:
    from scipy.ndimage import gaussian_filter1d, median_filter

    frames = profile.frames
    k_n = len(frames)
    dt = np.diff(frames).mean() / profile.fps if k_n > 1 else 1.0 / profile.fps  # s

    def gauss(x, sigma_s):
        sigma = sigma_s / dt
        if sigma <= 0 or len(x) < 2:
            return np.asarray(x, float)
        return gaussian_filter1d(np.asarray(x, float), sigma, axis=0, mode="nearest")

    def median3(x):
        return median_filter(np.asarray(x, float), size=3, mode="nearest") if len(x) > 2 \
            else np.asarray(x, float)

    body_raw = median3(profile.body_speed)
    body = gauss(body_raw, smooth_s)
    noise = gauss(median_filter(profile.noise, size=min(5, k_n), mode="nearest"), 0.25)
    body_on = np.maximum(motion_on, noise_factor * noise)

    w, h = profile.size
    r = math.sqrt(((w * w - 1) + (h * h - 1)) / 12.0)
    motion4 = np.column_stack([profile.camera_shift, profile.camera_rotation * r,
                               profile.camera_zoom * r])
    drift = gauss(motion4, camera_smooth_s)
    camera = np.linalg.norm(drift, axis=1)
    camera_fine = median3(profile.camera_speed)
    camera_thr = np.full(k_n, float(camera_on))

    per_frame = 1.0 / dt
    reach_body = max(1, math.ceil(2 * smooth_s * per_frame))
    reach_cam = max(1, math.ceil(2 * camera_smooth_s * per_frame))
    body_segments = _segments(body, body_raw, body_on, off_ratio, reach_body,
                              min_move_s * per_frame, min_still_s * per_frame)
    camera_segments = _segments(camera, camera_fine, camera_thr, off_ratio, reach_cam,
                                min_move_s * per_frame, min_still_s * per_frame)
    return Signals(frames, body, body_raw, body_on, float(np.median(body_on)), camera, camera_fine, camera_thr,
                    drift, off_ratio, body_segments, camera_segments)


def _segments(smooth: np.ndarray, fine: np.ndarray, on: np.ndarray, off_ratio: float,
              reach: int, min_len: float, min_gap: float) -> list[tuple]:
    """Hysteresis segments ``(a, b, peak, threshold at peak, index of peak)``: entries
    ``a..b`` (inclusive) of the profile are moving."""
    n = len(smooth)
    off = off_ratio * on
    segs: list[list[int]] = []
    k = 0
    while k < n:
        if smooth[k] >= on[k] and smooth[k] > 0:
            a = k
            while a > 0 and smooth[a - 1] >= off[a - 1]:
                a -= 1
            b = k
            while b + 1 < n and smooth[b + 1] >= off[b + 1]:
                b += 1
            if segs and a <= segs[-1][1] + 1:
                segs[-1][1] = b
            else:
                segs.append([a, b])
            k = b + 1
        else:
            k += 1
    # pauses shorter than min_gap do not split a movement
    merged: list[list[int]] = []
    for a, b in segs:
        if merged and a - merged[-1][1] - 1 < min_gap:
            merged[-1][1] = b
        else:
            merged.append([a, b])
    out = []
    for a, b in merged:
        # The smoothed signal crosses the off level early at a start and late at a stop
        # (by up to ~2 sigmas for a strong movement): move each edge inwards to where
        # the finer signal crosses it, never outwards.
        if a > 0:
            hi = min(b, a + reach)
            above = np.flatnonzero(fine[a:hi + 1] >= off[a:hi + 1])
            if len(above):
                a += int(above[0])
        if b < n - 1:
            lo = max(a, b - reach)
            above = np.flatnonzero(fine[lo:b + 1] >= off[lo:b + 1])
            if len(above):
                b = lo + int(above[-1])
        if b - a + 1 < min_len and 0 < a and b < n - 1:
            continue
        kp = a + int(np.argmax(smooth[a:b + 1]))
        out.append((a, b, float(smooth[kp]), float(on[kp]), kp))
    return out


def _extremes(sig: Signals, profile: MotionProfile, ratio: float) -> list[KeyCandidate]:
    """Turning points: deep local minima of the body speed inside a movement."""
    frames, fps = profile.frames, profile.fps
    out = []
    # speed at a frame: the mean of the intervals arriving at it and leaving it
    speed = sig.body.copy()
    speed[:-1] = 0.5 * (sig.body[:-1] + sig.body[1:])
    for (a, b, *_rest) in sig.body_segments:
        seg = speed[a:b + 1]
        if len(seg) < 3:
            continue
        for d, peak in _dips(seg):
            low = float(seg[d])
            if peak <= 0 or low > ratio * peak or peak < sig.body_on[a + d]:
                continue
            k = a + int(d)
            f = int(frames[k])
            out.append(KeyCandidate(
                f, "extreme", f"body slows to {low:.0f} px/s between peaks of {peak:.0f} "
                f"px/s or more at {f / fps:.2f} s (a turning point)", 1.0 - low / peak))
    return out


def _dips(x: np.ndarray) -> list[tuple[int, float]]:
    """Local minima of `x` inside it (not at its ends; the middle of a flat bottom), each
    with the lower of the two highest values reached on either side before `x` drops
    below the minimum again (the "peaks" around it, as for a topographic prominence)."""
    out = []
    n = len(x)
    i = 1
    while i < n - 1:
        if x[i] < x[i - 1]:
            j = i
            while j + 1 < n and x[j + 1] == x[i]:
                j += 1
            if j + 1 < n and x[j + 1] > x[i]:
                low = x[i]
                left = i - 1
                while left > 0 and x[left - 1] >= low:
                    left -= 1
                right = j + 1
                while right < n - 1 and x[right + 1] >= low:
                    right += 1
                peak = min(float(x[left:i].max()), float(x[j + 1:right + 1].max()))
                out.append(((i + j) // 2, peak))
            i = j + 1
        else:
            i += 1
    return out


def _describe_drift(d: np.ndarray) -> str:
    """'pan right', 'tilt up', 'zoom in', ... from a drift vector (x, y, rotation, zoom).

    The picture moves against the camera: content moving right (+x) is a pan to the
    left, content moving down (+y) a tilt up, content turning clockwise a roll
    counter-clockwise; a growing picture is a zoom in (or a move forward)."""
    names = (("pan left", "pan right"), ("tilt up", "tilt down"),
             ("roll counter-clockwise", "roll clockwise"), ("zoom in", "zoom out"))
    i = int(np.argmax(np.abs(d)))
    return names[i][0 if d[i] > 0 else 1]


def _deduplicate(cands: list[KeyCandidate], min_gap: float) -> list[KeyCandidate]:
    order = sorted(cands, key=lambda c: (-PRIORITY[c.kind], -c.score, c.frame))
    kept: list[KeyCandidate] = []
    merged: dict[int, list[KeyCandidate]] = {}
    ends = {"first", "last"}
    for c in order:
        near = [i for i, k in enumerate(kept)
                if (abs(k.frame - c.frame) < min_gap or k.frame == c.frame)
                and not (c.kind in ends and k.kind in ends and k.frame != c.frame)]
        if near:
            i = min(near, key=lambda i: abs(kept[i].frame - c.frame))
            merged.setdefault(i, []).append(c)
        else:
            kept.append(c)
    out = []
    for i, k in enumerate(kept):
        extra = merged.get(i)
        if extra:
            also = "; ".join(f"{c.kind} at {c.frame}" for c in sorted(extra))
            k = k._replace(reason=f"{k.reason} [also near: {also}]")
        out.append(k)
    return sorted(out, key=lambda c: c.frame)

