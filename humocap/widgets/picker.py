"""A notebook list of candidate key frames: :func:`key_picker` (ipywidgets).

Picking an entry moves an editor (a :class:`humocap.widgets.PoseEditor`, or anything with
``.video`` and ``.go_to(frame)``) to that frame.  The candidates come from
:func:`humocap.flow.find_video_keys`; frames are 0-based video indices.
"""

from __future__ import annotations

from collections.abc import Sequence

import ipywidgets as W

from humocap.errors import HumocapError
from humocap.flow.measure import find_video_keys
from humocap.flow.sheet import contact_sheet_png
from humocap.flow.types import KeyCandidate
from humocap.video import VideoSource

__all__ = ["key_picker"]


def key_picker(editor, candidates: Sequence[KeyCandidate] | None = None, *,
               sheet: bool = True, step: int = 1, max_width: int = 320, **thresholds):
    """A list of candidate key frames for a notebook; picking one moves the editor there.

    Parameters
    ----------
    editor : PoseEditor, or any object with ``.video`` (a VideoSource) and ``.go_to(frame)``
        E.g. ``humocap.widgets.PoseEditor``.
    candidates : sequence of KeyCandidate, optional
        Default: found now with :func:`humocap.flow.find_video_keys` (a progress bar
        shows while the video is read: a few seconds for 200 HD frames).
    sheet : bool, default True
        Show the :func:`humocap.flow.contact_sheet` under the list.
    step, max_width, **thresholds
        For :func:`humocap.flow.find_video_keys` when `candidates` is not given.

    Returns
    -------
    ipywidgets.VBox
        The list (``ipywidgets.Select``: ``frame · time · kind``), the reason of the picked
        entry, and the sheet.  ``box.candidates`` holds the candidates, ``box.profile`` the
        :class:`humocap.flow.MotionProfile` (None if `candidates` was given).

    Examples
    --------
    >>> editor = PoseEditor("walk.mp4", "walk.humocap.json")   # doctest: +SKIP
    >>> display(editor)                                         # doctest: +SKIP
    >>> key_picker(editor)                                      # doctest: +SKIP
    """
    video = getattr(editor, "video", None)
    go_to = getattr(editor, "go_to", None)
    if not isinstance(video, VideoSource) or not callable(go_to):
        raise HumocapError("editor: expected an object with .video (a VideoSource) and "
                           f".go_to(frame), such as a PoseEditor; got {editor!r}")
    profile = None
    if candidates is None:
        bar = W.IntProgress(value=0, min=0, max=1, description="Finding keys",
                            style={"description_width": "initial"})
        _display(bar)

        def progress(done: int, total: int) -> None:
            bar.max, bar.value = total, done

        candidates, profile = find_video_keys(video, step=step, max_width=max_width,
                                              progress=progress, **thresholds)
        bar.bar_style = "success"
        bar.layout.display = "none"
    candidates = list(candidates)
    fps = video.fps
    options = [(f"{c.frame:>6} · {c.frame / fps:6.2f} s · {c.kind}", n)
               for n, c in enumerate(candidates)]
    select = W.Select(options=options, value=None, rows=min(12, max(3, len(options))),
                      description="Keys", layout=W.Layout(width="420px"))
    reason = W.HTML()

    def picked(change) -> None:
        n = change["new"]
        if n is None:
            return
        c = candidates[n]
        reason.value = f"<small><b>{c.kind}</b> (score {c.score:.2f}): {_html(c.reason)}</small>"
        go_to(c.frame)

    select.observe(picked, names="value")
    children = [select, reason]
    if sheet and candidates:
        children.append(W.Image(value=contact_sheet_png(video, candidates), format="png"))
    box = W.VBox(children)
    box.candidates = candidates
    box.profile = profile
    return box


def _display(widget) -> None:
    try:
        from IPython import get_ipython
        from IPython.display import display
    except ImportError:  # pragma: no cover - IPython comes with ipywidgets
        return
    if get_ipython() is not None:
        display(widget)


def _html(text: str) -> str:
    return text.replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;")
