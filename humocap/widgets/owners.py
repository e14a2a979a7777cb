"""Which open editor owns a key file, in this kernel.

One job: re-running a notebook cell makes a new editor on the same key file while the old
one is still open in the kernel; the new one takes the file over and the old one closes
(greyed out, saying why), so two editors of one kernel never write the same file.
"""

from __future__ import annotations

import os
import threading
import weakref
from typing import Protocol

__all__ = ["take_over", "release", "REPLACED_NOTICE"]

#: What an editor replaced by a newer one on the same key file says.
REPLACED_NOTICE = "closed: a newer editor opened this key file (run this cell again to edit here)"

_LOCK = threading.Lock()
_OWNERS: dict[str, weakref.ref] = {}


class _Editor(Protocol):
    @property
    def closed(self) -> bool: ...

    def close(self, *, notice: str = ...) -> None: ...


def take_over(path: str | os.PathLike, editor: _Editor) -> None:
    """Make ``editor`` the owner of the key file ``path``; the previous owner, if still
    open, is closed with :data:`REPLACED_NOTICE`."""
    key = os.path.realpath(path)
    with _LOCK:
        ref = _OWNERS.get(key)
        old = ref() if ref is not None else None
        _OWNERS[key] = weakref.ref(editor)
    if old is not None and old is not editor and not old.closed:
        old.close(notice=REPLACED_NOTICE)


def release(path: str | os.PathLike, editor: object) -> None:
    """``editor`` no longer owns ``path`` (it closed)."""
    key = os.path.realpath(path)
    with _LOCK:
        ref = _OWNERS.get(key)
        if ref is not None and ref() is editor:
            del _OWNERS[key]
