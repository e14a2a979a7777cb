"""Pictures of candidate key frames: :func:`thumbnails`, and :func:`contact_sheet` (a grid
of them labelled with frame, time and kind) as an RGB image or PNG bytes.

OpenCV (scaling, text, PNG).  Frames are 0-based video indices; images RGB ``uint8``,
``(height, width, 3)``.
"""

from __future__ import annotations

import math
import os
from collections.abc import Iterable, Sequence

import numpy as np

from humocap.errors import HumocapError
from humocap.video import VideoSource

from .types import KIND_COLOURS, KeyCandidate

try:
    import cv2
except ImportError as exc:  # pragma: no cover - depends on the environment
    raise ImportError("humocap.flow needs OpenCV: pip install 'humocap[video]'") from exc

__all__ = ["contact_sheet", "contact_sheet_png", "thumbnails"]


def thumbnails(video: VideoSource | str | os.PathLike, frames: Iterable[int],
               width: int = 160) -> list[np.ndarray]:
    """Small RGB copies of some frames.

    Parameters
    ----------
    video : VideoSource, str or os.PathLike
    frames : iterable of int
        Frame indices, in any order, repeats allowed.
    width : int, default 160
        Width of the thumbnails in pixels (height in proportion); frames are never scaled
        up.

    Returns
    -------
    list of numpy.ndarray
        ``(h, w, 3)`` RGB ``uint8`` (writable copies), one per requested frame, in the
        order asked.  The frames are read in increasing order, so that a video decodes on
        instead of seeking back.
    """
    if not (isinstance(width, (int, np.integer)) and width >= 8):
        raise HumocapError(f"width: expected an integer >= 8, got {width!r}")
    if not isinstance(video, VideoSource):
        with VideoSource(video, cache_mb=0) as src:
            return thumbnails(src, frames, width)
    wanted = [int(f) for f in frames]
    vw, vh = video.size
    scale = min(1.0, width / vw)
    size = (max(1, round(vw * scale)), max(1, round(vh * scale)))
    small = {}
    for f in sorted(set(wanted)):
        rgb = video.frame(f)
        small[f] = (cv2.resize(rgb, size, interpolation=cv2.INTER_AREA) if scale < 1
                    else rgb.copy())
    return [small[f].copy() for f in wanted]


def contact_sheet(video: VideoSource | str | os.PathLike,
                  candidates: Sequence[KeyCandidate | int], columns: int = 6, *,
                  width: int = 160) -> np.ndarray:
    """An RGB image of the candidates' frames in a grid, each labelled with its frame
    index, time and kind.

    Parameters
    ----------
    video : VideoSource, str or os.PathLike
    candidates : sequence of KeyCandidate or int
        In the order to show them (plain frame indices get no kind).
    columns : int, default 6
    width : int, default 160
        Width of each thumbnail.

    Returns
    -------
    numpy.ndarray
        ``(H, W, 3)`` RGB ``uint8``: thumbnails framed in their kind's colour
        (:data:`KIND_COLOURS`), with ``"123  2.46 s"`` and the kind under each.  Show it
        with ``PIL.Image.fromarray``, ``plt.imshow`` or save it with ``cv2.imwrite``
        (after ``cv2.cvtColor(sheet, cv2.COLOR_RGB2BGR)``).
    """
    if not (isinstance(columns, (int, np.integer)) and columns >= 1):
        raise HumocapError(f"columns: expected an integer >= 1, got {columns!r}")
    if not isinstance(video, VideoSource):
        with VideoSource(video, cache_mb=0) as src:
            return contact_sheet(src, candidates, columns, width=width)
    cands = [c if isinstance(c, KeyCandidate) else KeyCandidate(int(c), "", "", 0.0)
             for c in candidates]
    if not cands:
        raise HumocapError("candidates: nothing to show")
    thumbs = thumbnails(video, [c.frame for c in cands], width)
    th, tw = thumbs[0].shape[:2]
    border, label_h, pad = 3, 30, 6
    cell_w, cell_h = tw + 2 * border, th + 2 * border + label_h
    rows = math.ceil(len(cands) / columns)
    cols = min(columns, len(cands))
    sheet = np.full((pad + rows * (cell_h + pad), pad + cols * (cell_w + pad), 3), 255,
                    np.uint8)
    font = cv2.FONT_HERSHEY_SIMPLEX
    for n, (c, thumb) in enumerate(zip(cands, thumbs)):
        y0 = pad + (n // columns) * (cell_h + pad)
        x0 = pad + (n % columns) * (cell_w + pad)
        colour = KIND_COLOURS.get(c.kind, (60, 60, 60))
        sheet[y0:y0 + th + 2 * border, x0:x0 + cell_w] = colour
        sheet[y0 + border:y0 + border + th, x0 + border:x0 + border + tw] = thumb
        ty = y0 + th + 2 * border
        cv2.putText(sheet, f"{c.frame}  {c.frame / video.fps:.2f} s", (x0 + 2, ty + 12),
                    font, 0.4, (0, 0, 0), 1, cv2.LINE_AA)
        if c.kind:
            cv2.putText(sheet, c.kind, (x0 + 2, ty + 26), font, 0.4, colour, 1,
                        cv2.LINE_AA)
    return sheet



def contact_sheet_png(video: VideoSource | str | os.PathLike,
                      candidates: Sequence[KeyCandidate | int], columns: int = 6, *,
                      width: int = 160) -> bytes:
    """:func:`contact_sheet` encoded as PNG (for an ``ipywidgets.Image`` or a file).

    Parameters are those of :func:`contact_sheet`.
    """
    rgb = contact_sheet(video, candidates, columns, width=width)
    ok, png = cv2.imencode(".png", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
    if not ok:  # pragma: no cover - OpenCV always has its PNG encoder
        raise HumocapError("contact sheet: OpenCV could not encode it as PNG")
    return png.tobytes()
