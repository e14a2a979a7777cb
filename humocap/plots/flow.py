"""The motion profile of a video (:mod:`humocap.flow`): body speed and camera drift over
the frames, with the thresholds and movements :func:`humocap.flow.suggest_video_keys`
decided on, and the candidates it found (matplotlib).

Frames on the x axes (0-based video frames), px/s at the analysis size on the y axes.
"""

from __future__ import annotations

from collections.abc import Sequence

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.figure import Figure

from ..flow.suggest import decision_signals
from ..flow.types import KIND_COLOURS, KeyCandidate, MotionProfile

__all__ = ["plot_profile"]


def plot_profile(profile: MotionProfile, candidates: Sequence[KeyCandidate] | None = None,
                 *, ax=None, **thresholds) -> Figure:
    """Plot the body speed and the camera drift with their thresholds (matplotlib).

    Parameters
    ----------
    profile : MotionProfile
    candidates : sequence of KeyCandidate, optional
        Drawn as vertical lines in their kind's colour (:data:`humocap.flow.KIND_COLOURS`).
    ax : pair of matplotlib Axes, optional
        Where to draw (body, camera); default a new figure with two rows.
    **thresholds
        The keyword arguments given to :func:`humocap.flow.suggest_video_keys` that shape
        its signals (:data:`humocap.flow.suggest.DEFAULTS`: thresholds and smoothing), so
        that the lines drawn are the ones it used.

    Returns
    -------
    matplotlib.figure.Figure

    Raises
    ------
    humocap.errors.HumocapError
        For a keyword that is not a threshold, or a value out of its range.
    """
    sig = decision_signals(profile, **thresholds)
    if ax is None:
        fig, ax = plt.subplots(2, 1, figsize=(10, 5), sharex=True)
    fig = ax[0].figure
    f = profile.frames
    ax[0].plot(f, profile.body_speed, color="0.75", lw=0.8, label="body speed (p99)")
    ax[0].plot(f, sig.body, color="k", lw=1.2, label="smoothed")
    ax[0].plot(f, sig.body_on, color="tab:red", lw=0.8, ls="--", label="threshold")
    ax[0].plot(f, sig.off_ratio * sig.body_on, color="tab:red", lw=0.6, ls=":",
               label="off level")
    ax[0].plot(f, profile.noise, color="tab:blue", lw=0.8, label="noise (median)")
    ax[0].set_ylabel("px/s")
    ax[1].plot(f, profile.camera_speed, color="0.75", lw=0.8, label="camera speed")
    ax[1].plot(f, sig.camera, color="k", lw=1.2, label="drift")
    ax[1].plot(f, sig.camera_on, color="tab:red", lw=0.8, ls="--", label="threshold")
    ax[1].plot(f, sig.off_ratio * sig.camera_on, color="tab:red", lw=0.6, ls=":",
               label="off level")
    ax[1].set_ylabel("px/s")
    ax[1].set_xlabel("frame")
    for a, segs in ((ax[0], sig.body_segments), (ax[1], sig.camera_segments)):
        for s, e, *_ in segs:
            a.axvspan(f[max(s - 1, 0)], f[e], color="gold", alpha=0.15, lw=0)
    for c in candidates or ():
        colour = np.array(KIND_COLOURS.get(c.kind, (0, 0, 0))) / 255
        for a in ax:
            a.axvline(c.frame, color=colour, lw=1, alpha=0.8)
        ax[0].annotate(c.kind, (c.frame, 1.0), xycoords=("data", "axes fraction"),
                       rotation=90, va="top", ha="right", fontsize=7, color=colour)
    ax[0].set_title(f"body motion ({profile.size[0]}x{profile.size[1]} analysis, "
                    f"{profile.fps:g} fps)", fontsize=9)
    ax[1].set_title("camera motion", fontsize=9)
    for a in ax:
        a.legend(fontsize=7, loc="upper left", ncols=3)
        a.grid(alpha=0.3)
        a.set_ylim(bottom=0)
    fig.tight_layout()
    return fig
