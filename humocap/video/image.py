"""Operations on one frame that the video package shares: :func:`resize` and size checks.

Sizes are ``(width, height)`` in pixels; frames are ``(height, width, 3)`` ``uint8``.
"""

from __future__ import annotations

import operator

import cv2
import numpy as np

from humocap._validation import check_frame
from humocap.errors import HumocapError

__all__ = ["check_size", "resize"]


def check_size(size: object) -> tuple[int, int]:
    """``(width, height)`` as two ints of 1 to 32768 pixels, else a HumocapError."""
    try:
        w, h = (operator.index(v) for v in size)
    except (TypeError, ValueError):
        raise HumocapError(f"size: expected (width, height) in whole pixels, got {size!r}") from None
    if not (1 <= w <= 1 << 15 and 1 <= h <= 1 << 15):
        raise HumocapError(f"size: expected (width, height) of 1 to 32768 pixels, got {size!r}")
    return w, h


def resize(frame_rgb: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """The frame scaled to ``size = (width, height)``: area averaging down, bilinear up."""
    frame = check_frame(frame_rgb)
    w, h = check_size(size)
    if (w, h) == (frame.shape[1], frame.shape[0]):
        return frame.copy()
    shrink = w < frame.shape[1] and h < frame.shape[0]
    return cv2.resize(frame, (w, h), interpolation=cv2.INTER_AREA if shrink else cv2.INTER_LINEAR)
