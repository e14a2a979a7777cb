"""Background threads of the video package: in-order pipelines, low priority, stop at exit.

:func:`pipelined` runs a function over items in one background thread, a few items ahead
of the caller (decoding ahead of an export, encoding behind one).  Builders that run for a
long time beside the user's work (the proxy build, the frame count's decoding pass) lower
their priority with :func:`lower_thread_priority` and register with :func:`stop_at_exit`:
a decoder thread still running at interpreter exit aborts the process (SIGABRT in FFmpeg's
thread shutdown), so they are stopped and joined first.
"""

from __future__ import annotations

import atexit
import os
import sys
import threading
import weakref
from collections import deque
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import ThreadPoolExecutor
from typing import Protocol

__all__ = ["AHEAD", "BACKGROUND_NICE", "lower_thread_priority", "pipelined", "stop_at_exit"]

#: Items a background decoder or encoder may run ahead of its caller.
AHEAD = 8
#: The nice increment of background builders (Linux), so that interaction comes first.
BACKGROUND_NICE = 10


class Stoppable(Protocol):
    def stop(self, wait: bool = True) -> None: ...


_RUNNING: weakref.WeakSet = weakref.WeakSet()


def stop_at_exit(builder: Stoppable) -> None:
    """Have ``builder.stop(wait=True)`` called before the interpreter tears down (held
    weakly: a builder that is gone needs no stopping)."""
    _RUNNING.add(builder)


@atexit.register
def _stop_builders() -> None:
    for builder in list(_RUNNING):
        builder.stop(wait=True)


def lower_thread_priority() -> None:
    """Raise the calling thread's nice value by :data:`BACKGROUND_NICE` (Linux only, where
    the nice value belongs to a thread; elsewhere it would apply to the process)."""
    if not sys.platform.startswith("linux"):
        return
    try:
        tid = threading.get_native_id()
        os.setpriority(os.PRIO_PROCESS, tid,
                       min(os.getpriority(os.PRIO_PROCESS, tid) + BACKGROUND_NICE, 19))
    except OSError:  # pragma: no cover - e.g. a sandbox forbidding it: run at full speed
        pass


def pipelined(fn: Callable, items: Iterable, ahead: int = AHEAD) -> Iterator:
    """``fn(item)`` for each item, in order, computed by one background thread.

    The items are drawn here, in the caller's thread, at most `ahead` before the result
    being handed out; one worker keeps `fn`'s calls in order (sequential decoding stays
    sequential).  An exception in `fn` is raised here, at its item's turn; closing the
    iterator early cancels the calls not yet started.
    """
    with ThreadPoolExecutor(1, thread_name_prefix="humocap-io") as pool:
        pending: deque = deque()
        try:
            for item in items:
                pending.append(pool.submit(fn, item))
                if len(pending) >= ahead:
                    yield pending.popleft().result()
            while pending:
                yield pending.popleft().result()
        finally:
            pool.shutdown(wait=True, cancel_futures=True)
            close = getattr(items, "close", None)       # a generator feeding us: end it too
            if close is not None:
                close()
