"""Reporting the key-frame study: the conclusion in words, tables and the whole markdown
document (:func:`to_markdown`), from a :class:`~humocap.study.run.StudyResult`.

Every statement is computed from the result's numbers.  Clips are grouped by their own
frame rate (:func:`rate_groups`; rates within 1% are one group, e.g. 119.88 and 120 fps):
the conclusion compares the fastest group with the group at the study's ``resample_fps``
(video's rate).  Where the clips come from is the caller's to say (``credits=``), e.g.
from the data's manifest (:func:`read_credits`); nothing here knows any clip by name.
"""

from __future__ import annotations

import math
import os
import re
from collections import Counter
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from ..errors import FileFormatError
from .run import GLITCH_STEP_DEG, ClipStudy, StudyResult

__all__ = [
    "CMU_ACKNOWLEDGEMENT",
    "conclusion",
    "headline_table",
    "rate_groups",
    "rate_label",
    "read_credits",
    "to_markdown",
]

#: The acknowledgement the CMU Graphics Lab Motion Capture Database asks for; added under
#: the credits when one of them names that database.
CMU_ACKNOWLEDGEMENT = ("The CMU data was obtained from mocap.cs.cmu.edu; the database was "
                       "created with funding from NSF EIA-0196217.")
_CMU = re.compile(r"\bCMU\b[^;|]*\bdatabase\b", re.IGNORECASE)
_SAME_RATE = 0.01          # rates within 1% of each other are one group


# ============================================================================ inputs
def read_credits(path: str | os.PathLike) -> dict[str, str]:
    """Credits per data file, from a data manifest in markdown.

    The manifest holds tables whose header has a ``file`` column, a column starting with
    ``source`` and one starting with ``licence`` (or ``license``), e.g.
    ``| file | source (repo @ commit : path) | licence | what it is |``.  Each row gives the
    credit ``"<licence>; from <source>"`` to the file named in its first column (a name
    with a ``*`` or several names are skipped: they are not one clip).

    Parameters
    ----------
    path : str or os.PathLike
        The manifest, e.g. ``../shared/data/MANIFEST.md``.

    Returns
    -------
    dict of str to str
        File name (as in the manifest, e.g. ``"walk.bvh"``) → credit.

    Raises
    ------
    FileNotFoundError
        If there is no such file.
    humocap.errors.FileFormatError
        If it has no such table, or a row of one has fewer cells than its header.
    """
    lines = Path(path).read_text(encoding="utf-8").splitlines()
    credits: dict[str, str] = {}
    columns: tuple[int, int, int] | None = None
    tables = 0
    for number, line in enumerate(lines, 1):
        text = line.strip()
        if not text.startswith("|"):
            columns = None
            continue
        cells = [c.strip() for c in text.strip("|").split("|")]
        if columns is None:
            names = [c.lower() for c in cells]
            if "file" in names:
                try:
                    source = next(i for i, c in enumerate(names) if c.startswith("source"))
                    licence = next(i for i, c in enumerate(names)
                                   if c.startswith(("licence", "license")))
                except StopIteration:
                    continue
                columns = (names.index("file"), source, licence)
                tables += 1
            continue
        if set("".join(cells)) <= set("-: "):
            continue                                               # the |---|---| row
        if len(cells) <= max(columns):
            raise FileFormatError(path, f"expected {max(columns) + 1} cells in this table row, "
                                  f"got {len(cells)}", line=number)
        name, source, licence = (cells[i] for i in columns)
        if name and "*" not in name and "," not in name and "…" not in name:
            credits[name] = f"{licence}; from {source}"
    if not tables:
        raise FileFormatError(path, "expected a markdown table with the columns file, source "
                              "and licence")
    return credits


def rate_groups(result: StudyResult) -> dict[float, list[ClipStudy]]:
    """The clips grouped by their frame rate, fastest first.

    Rates within 1% of each other are one group (119.88 and 120 fps); a group's key is its
    most common rate (the fastest of those on a tie).  Resampled clips are in the group of
    their new rate.
    """
    groups: list[list[ClipStudy]] = []
    for c in sorted(result.clips, key=lambda c: -c.fps):
        if groups and abs(groups[-1][0].fps - c.fps) <= _SAME_RATE * groups[-1][0].fps:
            groups[-1].append(c)
        else:
            groups.append([c])
    out = {}
    for g in groups:
        counts = Counter(c.fps for c in g)
        rate = max(counts, key=lambda f: (counts[f], f))
        ids = {id(c) for c in g}
        out[rate] = [c for c in result.clips if id(c) in ids]      # in the study's order
    return out


def _video_and_capture(result: StudyResult) -> tuple[tuple[float, list], tuple[float, list]]:
    """(rate, clips) of the group at the resampling rate (else the slowest), and of the
    fastest group if that is another one (else ``(nan, [])``)."""
    groups = rate_groups(result)
    if not groups:
        return (math.nan, []), (math.nan, [])
    rates = list(groups)
    lo_rate = rates[-1]
    if result.resample_fps:
        near = [r for r in rates if abs(r - result.resample_fps) <= _SAME_RATE * result.resample_fps]
        lo_rate = near[0] if near else lo_rate
    hi_rate = rates[0]
    lo = (lo_rate, groups[lo_rate])
    hi = (hi_rate, groups[hi_rate]) if hi_rate != lo_rate else (math.nan, [])
    return lo, hi


# ============================================================================ text
def rate_label(fps: float) -> str:
    """A frame rate as the tables show it: two decimals at most (``"119.88"``, ``"30"``)."""
    return f"{fps:.2f}".rstrip("0").rstrip(".")


def _rate(c: ClipStudy) -> str:
    return rate_label(c.fps)


def _table(header: list[str], rows: list[list[str]], align: str | None = None) -> list[str]:
    align = align or "l" + "r" * (len(header) - 1)
    sep = ["---:" if a == "r" else "---" for a in align]
    return ["| " + " | ".join(header) + " |", "| " + " | ".join(sep) + " |"] + \
        ["| " + " | ".join(r) + " |" for r in rows]


def _pairs(result: StudyResult, a: str, b: str, clips=None):
    """(clip, result a, result b) at the headline spacing for clips having both methods."""
    n = result.headline_every
    for c in clips if clips is not None else result.clips:
        r = c.by_every[n]
        if a in r.methods and b in r.methods:
            yield c, r[a], r[b]


def _rng(values, fmt="{:.1f}") -> str:
    values = list(values)
    if not values:
        return "n/a"
    lo, hi = min(values), max(values)
    return fmt.format(lo) if fmt.format(lo) == fmt.format(hi) else f"{fmt.format(lo)}–{fmt.format(hi)}"


def conclusion(result: StudyResult) -> str:
    """The conclusion, every statement computed from ``result``'s numbers.

    The wording follows the numbers (which method is ahead, and whether a difference is
    worth mentioning) rather than the claim being tested.
    """
    n = result.headline_every
    (lo_fps, lo), (hi_fps, hi) = _video_and_capture(result)
    lo_at = f"{lo_fps:g} fps"
    hi_at = f"{hi_fps:g} fps" if hi else "a higher rate"        # (said of none, then)
    lo_ids = {id(c) for c in lo}
    native, resampled = any(not c.resampled for c in lo), any(c.resampled for c in lo)
    how = " (native or resampled)" if native and resampled else " (resampled)" if resampled else ""
    ms = result.methods
    out = []

    if "slerp" in ms:
        def stat(cs, key):
            return [getattr(c.by_every[n]["slerp"], key) for c in cs]
        parts = []
        if hi:
            parts.append(f"On the {len(hi)} clips at {hi_at} the slerp rebuild is off by "
                         f"{_rng(stat(hi, 'mean_rot_deg'), '{:.2f}')}° on average and by "
                         f"{_rng(stat(hi, 'max_rot_deg'))}° at the worst joint and frame")
        if lo:
            parts.append(f"on the {len(lo)} clips at {lo_at}{how} by "
                         f"{_rng(stat(lo, 'mean_rot_deg'), '{:.2f}')}° on average and "
                         f"{_rng(stat(lo, 'max_rot_deg'))}° at worst (99th percentile "
                         f"{_rng(stat(lo, 'p99_rot_deg'))}°; worst joint position errors "
                         f"{_rng(stat(lo, 'max_pos_mm'), '{:.0f}')} mm)")
        worst_lo = max(stat(lo, "max_rot_deg"), default=0.0)
        mean_lo = min(stat(lo, "mean_rot_deg"), default=0.0)
        if lo and (worst_lo > 20 or mean_lo > 3):
            verdict = (f"so one key every {n} frames (the method's 78 keys for ~1400 frames) does "
                       f"**not** suffice for these motions at video frame rates: at {lo_at} that is "
                       f"{n / lo_fps:.1f} s between keys, and fast limbs travel too far in that time for "
                       "any of the five methods to follow")
        else:
            verdict = f"so one key every {n} frames is enough for these motions"
        if hi and lo:
            ratio = np.mean(stat(lo, "mean_rot_deg")) / np.mean(stat(hi, "mean_rot_deg"))
            verdict += (f". The same N is {ratio:.1f}× worse on average at {lo_at} than at {hi_at}: "
                        "what matters is the time between keys, not the number of frames")
        out.append(f"**One key every {n} frames.** " + "; ".join(parts) + "; " + verdict + ".")

    if "slerp" in ms and "nlerp" in ms:
        rows = list(_pairs(result, "slerp", "nlerp"))
        dmean = max(abs(s.mean_rot_deg - q.mean_rot_deg) for _, s, q in rows)
        dmax = max(abs(s.max_rot_deg - q.max_rot_deg) for _, s, q in rows)
        lo_rows = list(_pairs(result, "slerp", "nlerp", lo))
        wins = sum(s.max_rot_deg <= q.max_rot_deg + 1e-9 for _, s, q in lo_rows)
        hi_rows = list(_pairs(result, "slerp", "nlerp", hi))
        wins_hi = sum(s.max_rot_deg <= q.max_rot_deg + 1e-9 for _, s, q in hi_rows)
        better_mean = sum(s.mean_rot_deg < q.mean_rot_deg for _, s, q in rows)
        if dmean < 0.2 and dmax < 2.0:
            out.append(f"**Slerp vs nlerp: no difference that matters.** At N = {n} their mean "
                       f"errors differ by at most {dmean:.3f}° and their worst errors by at most "
                       f"{dmax:.2f}° on any clip, either way round (slerp's worst error is the lower "
                       f"or equal on {wins_hi} of the {len(hi_rows)} clips at {hi_at} and {wins} of "
                       f"the {len(lo_rows)} at {lo_at}; its mean the lower on {better_mean} of "
                       f"{len(rows)} clips). The two follow the same arc between two keys, only at "
                       "different speeds, and for the turns between these keys that moves the errors "
                       f"by under {math.ceil(dmax):.0f}°: far less than the error of assuming that "
                       "the joint moves along one great-circle arc at all.")
        else:
            lead = "slerp" if better_mean * 2 > len(rows) else "nlerp"
            out.append(f"**Slerp vs nlerp.** At N = {n} their mean errors differ by up to {dmean:.2f}° "
                       f"and worst errors by up to {dmax:.1f}°; {lead} has the lower mean on most "
                       f"clips, and slerp's worst error is the lower or equal on {wins} of "
                       f"{len(lo_rows)} clips at {lo_at}.")

    if "slerp" in ms and "euler" in ms:
        rows = list(_pairs(result, "slerp", "euler"))
        lower_mean = sum(s.mean_rot_deg < e.mean_rot_deg for _, s, e in rows)
        lower_max = sum(s.max_rot_deg <= e.max_rot_deg + 1e-9 for _, s, e in rows)
        gap = max(abs(e.mean_rot_deg - s.mean_rot_deg) for _, s, e in rows)
        def per_rate(pred) -> str:
            parts = []
            for label, group in ((hi_at, hi), (lo_at, lo)):
                sub = list(_pairs(result, "slerp", "euler", group))
                if sub:
                    what = " clips" if not parts else ""
                    parts.append(f"{sum(pred(s, e) for _, s, e in sub)} of {len(sub)}{what} at {label}")
            return " and ".join(parts)
        close = lower_max * 2 <= len(rows) or lower_mean * 4 <= 3 * len(rows)
        title = ("close, and not always in slerp's favour" if close else "slerp ahead")
        text = (f"**Slerp vs Euler-angle lerp: {title}.** Slerp's mean error is the lower on "
                f"{per_rate(lambda s, e: s.mean_rot_deg < e.mean_rot_deg)} (the means differ "
                f"by at most {gap:.2f}°); its worst error is the lower or equal on "
                f"{per_rate(lambda s, e: s.max_rot_deg <= e.max_rot_deg + 1e-9)}.")
        c1, s1, e1 = max(rows, key=lambda r: r[2].max_rot_deg - r[1].max_rot_deg)
        if e1.max_rot_deg - s1.max_rot_deg > 5:
            text += (f" Euler lerp's big failure is on {c1.name}: {e1.max_rot_deg:.0f}° against "
                     f"slerp's {s1.max_rot_deg:.0f}° ({e1.max_rot_joint}, frame {e1.max_rot_frame}, "
                     f"where the joint turns {e1.worst_turn_deg:.0f}° between two keys along a "
                     f"{e1.worst_path_deg:.0f}° path, close to a great circle, and the Euler angles "
                     "take a long detour).")
        c2, s2, e2 = min(rows, key=lambda r: r[2].max_rot_deg - r[1].max_rot_deg)
        if s2.max_rot_deg - e2.max_rot_deg > 5:
            text += (f" But Euler lerp is better by {s2.max_rot_deg - e2.max_rot_deg:.0f}° on "
                     f"{c2.name} ({e2.max_rot_deg:.0f}° vs {s2.max_rot_deg:.0f}°; slerp's worst is "
                     f"{s2.max_rot_joint}, frame {s2.max_rot_frame}, which turns "
                     f"{s2.worst_turn_deg:.0f}° between the keys but travels "
                     f"{s2.worst_path_deg:.0f}° on the way: the shortest arc is not the path "
                     "either, and here the Euler curves happened to be closer).")
        out.append(text)

    if "axis_angle" in ms:
        rows = [(c, c.by_every[n]["axis_angle"]) for c in result.clips if "axis_angle" in c.by_every[n].methods]
        broken = [(c, r) for c, r in rows if r.max_rot_deg > 150]
        if broken:
            joints = sorted({r.max_rot_joint for _, r in broken})
            out.append(f"**Axis-angle lerp is the one clear loser:** on {len(broken)} of {len(rows)} "
                       f"clips its worst error is over 150° ({', '.join(joints)}): where a joint's "
                       "rotation passes through 180° (whole-body turns, an arm swung over the head) "
                       "its rotation vector jumps to the opposite side and the lerp swings the wrong "
                       "way round.")
        else:
            out.append("**Axis-angle lerp** stays within the other methods' errors on these clips.")

    if "spline" in ms and "slerp" in ms:
        rows_hi = list(_pairs(result, "slerp", "spline", hi))
        rows_lo = list(_pairs(result, "slerp", "spline", lo))
        hi_better = sum(p.mean_rot_deg < s.mean_rot_deg for _, s, p in rows_hi)
        lo_better = sum(p.mean_rot_deg < s.mean_rot_deg for _, s, p in rows_lo)
        smooth = [p.rms_acc_deg_s2 / s.rms_acc_deg_s2 for _, s, p in rows_hi + rows_lo]
        out.append(f"**The C¹ spline** has a lower mean error than slerp on {hi_better} of "
                   f"{len(rows_hi)} clips at {hi_at} and on {lo_better} of {len(rows_lo)} at {lo_at} "
                   f"(with keys {n / lo_fps:.1f} s apart its tangents, estimated from the neighbouring "
                   "keys, overshoot), and its RMS angular acceleration is "
                   f"{_rng(smooth, '{:.2f}')}× slerp's: no kinks at the keys.")

    adv = [(c, a) for c in result.clips for a in c.advice if a.method == "slerp"]
    if adv:
        b = adv[0][1].bound_deg
        adv = [(c, a) for c, a in adv if a.bound_deg == b]
        per_s = [a.suggested_keys / (c.n_frames / c.fps) for c, a in adv if id(c) in lo_ids]
        frac = [a.suggested_keys / a.uniform_keys for _, a in adv]
        ones = sum(a.uniform_every == 1 for _, a in adv)
        text = (f"**Where to put the keys.** To keep every joint within {b:g}° on every frame with "
                f"slerp, `suggest_keys` needs {_rng([a.suggested_keys for _, a in adv], '{:.0f}')} "
                f"keys per clip ({_rng(frac, '{:.0%}')} of the keys of the best uniform spacing "
                "that meets the same bound")
        if per_s:
            text += f"; {_rng(per_s, '{:.1f}')} keys per second at {lo_at}"
        text += ")."
        if ones:
            text += (f" On {ones} of {len(adv)} clips no uniform spacing but every frame meets the "
                     "bound: a few fast or jittery frames break it for any regular spacing.")
        lower_mean = sum(a.suggested_mean_deg < a.same_keys_mean_deg for _, a in adv)
        text += (f" Uniform keys, no more than suggested, leave worst errors of "
                 f"{_rng([a.same_keys_max_deg for _, a in adv])}°: the error of a key spacing is "
                 "set by the few fastest moments, so keys belong where the motion is fast and can "
                 "be sparse elsewhere, which is what the suggestion does. It bounds the worst "
                 f"error, not the mean: its mean error is the lower on {lower_mean} of {len(adv)} "
                 "clips.")
        counts = {}
        for c in result.clips:
            row = {a.method: a.suggested_keys for a in c.advice if a.bound_deg == b}
            if row:
                best = min(row.values())
                for m, k in row.items():
                    counts[m] = counts.get(m, 0) + (k == best)
        if len(counts) > 1:
            ranked = ", ".join(f"{m} {k}" for m, k in sorted(counts.items(), key=lambda x: (-x[1], x[0])))
            text += (f" Clips on which each method needs the fewest keys for {b:g}° (ties count for "
                     f"each; of {len(result.clips)}): {ranked}.")
        out.append(text)

    if {"slerp", "nlerp", "axis_angle", "spline"} <= set(ms) and lo and hi:
        rows = list(_pairs(result, "slerp", "nlerp"))
        same = max(abs(s.mean_rot_deg - q.mean_rot_deg) for _, s, q in rows) < 0.2
        broken = any(c.by_every[n]["axis_angle"].max_rot_deg > 150 for c in result.clips)
        spline_hi = all(p.mean_rot_deg < s.mean_rot_deg for _, s, p in _pairs(result, "slerp", "spline", hi))
        too_few = max(c.by_every[n]["slerp"].max_rot_deg for c in lo) > 20
        advice = ["**Advice.** Interpolate by slerp" + (" (or nlerp: the same path and, on real "
                  "motion, the same errors)" if same else "")]
        if broken:
            advice.append("never by axis-angle lerp")
        if spline_hi:
            advice.append("and by the spline where keys are dense and smooth motion matters")
        text = ", ".join(advice) + "."
        if too_few:
            text += (" But the choice of method matters far less than the choice of keys: place "
                     "them by the motion, not by a fixed count (with `suggest_keys` on a rough "
                     "dense fit, or by hand at the start, end and turning point of every fast "
                     f"movement), and expect one key every {n} frames of {lo_at} video to be off by "
                     "tens of degrees on fast limbs.")
        out.append(text)

    return "\n\n".join(out)


def _fmt(x: float, nd: int) -> str:
    return f"{x:.{nd}f}"


def headline_table(result: StudyResult, every: int | None = None) -> str:
    """Markdown table: per clip, each method's mean / worst rotation error (degrees) at one
    key spacing (default the headline N); the lowest worst error of a row in bold."""
    n = result.headline_every if every is None else every
    ms = result.methods
    rows = []
    for c in result.clips:
        r = c.by_every[n]
        best = min(r[m].max_rot_deg for m in ms)
        cells = []
        for m in ms:
            x = r[m]
            cell = f"{x.mean_rot_deg:.2f} / {x.max_rot_deg:.1f}"
            cells.append(f"**{cell}**" if np.isclose(x.max_rot_deg, best) else cell)
        rows.append([c.name, _rate(c), str(c.n_frames), str(r.n_keys)] + cells)
    return "\n".join(_table(["clip", "fps", "frames", "keys"] + list(ms), rows)
                     + ["", "Bold: the lowest worst error of the row."])


def to_markdown(result: StudyResult, *, command: str | None = None,
                credits: Mapping[str, str] | None = None) -> str:
    """The study as markdown: settings, headline table, per-clip tables, advice, conclusion.

    Parameters
    ----------
    result : StudyResult
    command : str, optional
        The command that made it, named in the document (default ``humocap study``).
    credits : mapping of str to str, optional
        Where each clip comes from, by file name (``"walk.bvh"``) or stem (``"walk"``),
        e.g. :func:`read_credits` of the data's manifest; a clip without one is listed as
        "see the data manifest".
    """
    n = result.headline_every
    ms = result.methods
    lines = ["# Key-frame study: how few keys, and which interpolation?", ""]
    lines += [(f"Generated by `{command or 'humocap study'}` (`humocap.study`) in "
              f"{result.seconds:.0f} s with {result.workers} worker process"
              f"{'es' if result.workers > 1 else ''} ({result.cpu_seconds:.0f} s of CPU time). "
              "Do not edit by hand: rerun the command."), ""]
    lines += [("The method poses a key every ~18 frames (78 keys for ~1400 frames) and interpolates "
              "by slerp, claiming that this suffices and that slerp beats Euler-angle, axis-angle "
              "and normalised-quaternion (nlerp) interpolation. Here the claim is measured on "
              "motion capture: the captured pose every N frames (and the last frame) is taken as "
              "the keys, every frame is rebuilt from them by each method exactly as "
              "`KeyframeSet.interpolate` does, and the rebuild is compared with the capture."), ""]
    lines += ["## Conclusion", "", conclusion(result), ""]
    # headline table
    lines += [f"## At N = {n} (the method's spacing)", "",
              "Joint rotation error, degrees: mean / worst over joints × frames."]
    rate_of = {id(c): rate for rate, group in rate_groups(result).items() for c in group}
    origins = dict.fromkeys(f"{rate_of[id(c)]:g}" for c in result.clips
                            if result.resampled_of(c) is not None)
    if origins:
        lines[-1] += (f" Clips marked @{result.resample_fps:g}fps are resampled from "
                      f"~{' or '.join(origins)} fps.")
    glitchy = {}
    for c in result.clips:
        if c.excluded_joints:
            glitchy.setdefault(Path(c.source).stem, c.excluded_joints)
    if glitchy:
        lines[-1] += " Left out as capture glitches (a turn of over {:g}° from one frame to the next): {}.".format(
            GLITCH_STEP_DEG, "; ".join(f"{', '.join(j)} of {k}" for k, j in glitchy.items()))
    lines += ["", headline_table(result), ""]
    # advice
    if any(c.advice for c in result.clips):
        lines += ["## `suggest_keys` vs uniform spacing", "",
                  ("Keys needed to keep every measured joint within the bound on every frame: "
                  "`suggest_keys` (DP, see `humocap.advice`) vs the best uniform spacing N that "
                  "meets it (uniform N = 1 means only keying every frame does). Below, for slerp: "
                  "the suggested keys against uniform keys, no more of them, and their errors "
                  "(the suggestion bounds the worst error, not the mean)."), ""]
        for b in result.bounds_deg:
            header = ["clip", "fps", "frames"] + [f"{m}" for m in ms if any(
                a.method == m and a.bound_deg == b for c in result.clips for a in c.advice)]
            meths = header[3:]
            rows = []
            for c in result.clips:
                by = {a.method: a for a in c.advice if a.bound_deg == b}
                rows.append([c.name, _rate(c), str(c.n_frames)] + [
                    f"{by[m].suggested_keys} vs {by[m].uniform_keys} (N={by[m].uniform_every})"
                    if m in by else "" for m in meths])
            lines += [f"### Bound {b:g}°: suggested keys vs uniform keys", ""] + _table(header, rows) + [""]
            if "slerp" in meths:
                rows = []
                for c in result.clips:
                    a = next((a for a in c.advice if a.bound_deg == b and a.method == "slerp"), None)
                    if a:
                        rows.append([c.name, str(a.suggested_keys), f"{a.suggested_mean_deg:.2f}",
                                     f"≤ {a.bound_deg:g}", str(a.suggested_max_gap),
                                     f"{a.same_keys} (N={a.same_keys_every})",
                                     f"{a.same_keys_mean_deg:.2f}", f"{a.same_keys_max_deg:.1f}"])
                lines += [(f"Slerp, bound {b:g}°: the suggested keys against uniform keys, no more "
                          "of them:"), ""]
                lines += _table(["clip", "suggested keys", "mean °", "worst °", "longest gap",
                                 "uniform keys", "mean °", "worst °"], rows) + [""]
    # per clip
    lines += ["## Per clip", "",
              ("Rotation error in degrees (mean, 99th percentile, worst and where), joint position "
              "error in mm (all joints, the file's own skeleton), RMS angular acceleration in "
              "deg/s² (the capture's own in the caption: a rebuild far below it has lost detail, "
              "far above it has kinks)."), ""]
    for c in result.clips:
        r = c.by_every[n]
        excl = f"; left out as glitches: {', '.join(c.excluded_joints)}" if c.excluded_joints else ""
        lines += [f"### {c.name}", "",
                  (f"{c.n_frames} frames at {_rate(c)} fps, {c.n_joints} joints{excl}; capture RMS "
                  f"angular acceleration {r.capture_rms_acc_deg_s2:,.0f} deg/s²."), ""]
        rows = []
        for m in ms:
            x = r[m]
            rows.append([m, _fmt(x.mean_rot_deg, 2), _fmt(x.p99_rot_deg, 1), _fmt(x.max_rot_deg, 1),
                         f"{x.max_rot_joint} @ {x.max_rot_frame}", _fmt(x.mean_pos_mm, 1),
                         _fmt(x.max_pos_mm, 0), f"{x.rms_acc_deg_s2:,.0f}"])
        lines += [f"N = {n} ({r.n_keys} keys):", ""]
        lines += _table(["method", "mean °", "p99 °", "worst °", "worst at (joint @ frame)",
                         "mean mm", "worst mm", "RMS acc deg/s²"], rows, "lrrrlrrr") + [""]
        rows = []
        for every in result.everys:
            re_ = c.by_every[every]
            rows.append([str(every), str(re_.n_keys)] + [
                f"{re_[m].mean_rot_deg:.2f} / {re_[m].max_rot_deg:.0f}" for m in ms])
        lines += ["Error vs key spacing N (mean / worst °):", ""]
        lines += _table(["N", "keys"] + list(ms), rows) + [""]
    # settings and credits
    lines += ["## Settings", "",
              (f"- Key spacings N: {', '.join(map(str, result.everys))} frames; keys at 0, N, 2N, … and "
              "the last frame."),
              (f"- Methods: {', '.join(ms)} (`humocap.interpolation`); root translation linear, cubic "
              "with `spline`."),
              "- Rotation error: geodesic angle between rebuilt and captured local joint rotations.",
              ("- Position error: joint centres by forward kinematics on the file's skeleton, metres "
              "from the file's unit (up axis detected from the rest pose)."),
              f"- Glitches: joints that turn more than {GLITCH_STEP_DEG:g}° between two captured "
              "frames are left out of the rotation errors and the advice"
              + ("" if result.exclude_glitches else " (off in this run)") + ".",
              "- Resampling: " + (f"clips faster than {result.resample_fps:g} fps are also studied "
                                  f"at {result.resample_fps:g} fps (every k-th frame when the rate "
                                  "divides, else slerp between neighbouring frames)."
                                  if result.resample_fps else "none."),
              f"- suggest_keys bounds: {', '.join(f'{b:g}°' for b in result.bounds_deg)}.", ""]
    lines += ["## Data", "", "| clip | source |", "|---|---|"]
    given = {} if credits is None else credits
    used = []
    for source in dict.fromkeys(Path(c.source) for c in result.clips):
        credit = given.get(source.name, given.get(source.stem))
        if credit:
            used.append(credit)
        cell = credit.replace("|", "\\|") if credit else "see the data manifest"
        lines.append(f"| {source.stem} | {cell} |")
    if any(_CMU.search(c) for c in used):
        lines += ["", CMU_ACKNOWLEDGEMENT]
    lines += [""]
    return "\n".join(lines)

