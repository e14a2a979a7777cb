"""Frames the benchmarks build their clips from (realistic content for the coders)."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import cv2
import numpy as np


def cycled_frames(path: Path, count: int, size: tuple[int, int] | None = None) -> Iterator[np.ndarray]:
    """`count` RGB frames: the video at `path` decoded from the start again and again,
    scaled to ``size = (width, height)`` by area averaging if given."""
    done = 0
    while done < count:
        cap = cv2.VideoCapture(str(path), cv2.CAP_FFMPEG)
        try:
            while done < count:
                ok, bgr = cap.read()
                if not ok:
                    break
                if size is not None and (bgr.shape[1], bgr.shape[0]) != tuple(size):
                    bgr = cv2.resize(bgr, size, interpolation=cv2.INTER_AREA)
                yield cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)
                done += 1
        finally:
            cap.release()
