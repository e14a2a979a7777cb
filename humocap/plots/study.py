"""The key-frame study's figure (:mod:`humocap.study`): an error statistic against the key
spacing N, one panel per clip, one line per method (matplotlib)."""

from __future__ import annotations

import math
from collections.abc import Sequence

import matplotlib.pyplot as plt
from matplotlib.figure import Figure

from ..study.report import rate_label
from ..study.run import StudyResult

__all__ = ["plot_error_vs_n"]


def plot_error_vs_n(result: StudyResult, stat: str = "mean_rot_deg",
                    clips: Sequence[str] | None = None) -> Figure:
    """A matplotlib figure: ``stat`` (a :class:`~humocap.study.MethodResult` field, e.g.
    ``"max_rot_deg"``) against N, one panel per clip (of `clips`, by name; default all),
    one line per method; the grey line is the study's headline N."""
    chosen = [c for c in result.clips if clips is None or c.name in clips]
    cols = min(3, max(1, len(chosen)))
    rows = int(math.ceil(len(chosen) / cols))
    fig, axes = plt.subplots(rows, cols, figsize=(4.2 * cols, 3.2 * rows), squeeze=False)
    for ax, c in zip(axes.flat, chosen):
        for m in result.methods:
            ax.plot(result.everys, [getattr(c.by_every[e][m], stat) for e in result.everys],
                    marker="o", ms=3, label=m)
        ax.axvline(result.headline_every, color="0.8", lw=0.8)
        ax.set(title=f"{c.name} ({rate_label(c.fps)} fps)", xlabel="key every N frames",
               ylabel=stat.replace("_", " "))
    for ax in list(axes.flat)[len(chosen):]:
        ax.set_visible(False)
    axes.flat[0].legend(fontsize=8)
    fig.tight_layout()
    return fig
