"""The LRU cache of decoded frames, bounded by the frames' total bytes."""

from __future__ import annotations

from collections import OrderedDict
from typing import NamedTuple

import numpy as np

__all__ = ["CacheInfo", "FrameCache"]


class CacheInfo(NamedTuple):
    """Statistics of a :class:`~humocap.video.VideoSource` frame cache (like
    ``functools.lru_cache``)."""

    hits: int
    misses: int
    frames: int
    nbytes: int
    max_nbytes: int


class FrameCache:
    """LRU cache of frames, bounded by the frames' total bytes (not thread-safe: the
    caller holds a lock)."""

    def __init__(self, max_nbytes: int):
        self.max_nbytes = max_nbytes
        self.nbytes = 0
        self.hits = self.misses = 0
        self._frames: OrderedDict[int, np.ndarray] = OrderedDict()

    def get(self, i: int, count_miss: bool = True) -> np.ndarray | None:
        rgb = self._frames.get(i)
        if rgb is None:
            self.misses += count_miss
        else:
            self.hits += 1
            self._frames.move_to_end(i)
        return rgb

    def peek(self, i: int) -> np.ndarray | None:
        """Frame `i` if cached, without counting or reordering."""
        return self._frames.get(i)

    def put(self, i: int, rgb: np.ndarray) -> None:
        if rgb.nbytes > self.max_nbytes:
            return
        self._frames[i] = rgb
        self.nbytes += rgb.nbytes
        while self.nbytes > self.max_nbytes:
            self.nbytes -= self._frames.popitem(last=False)[1].nbytes

    def clear(self) -> None:
        self._frames.clear()
        self.nbytes = 0

    def info(self) -> CacheInfo:
        return CacheInfo(self.hits, self.misses, len(self._frames), self.nbytes,
                         self.max_nbytes)
