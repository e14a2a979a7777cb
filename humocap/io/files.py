"""Atomic file replacement, the one way humocap writes user files.

A temporary file beside the target is written, flushed and fsync'ed, then renamed over
the target and the directory is fsync'ed, so a crash or a kill at any moment leaves
either the old file or the new one, never a torn or empty one.

Conventions:

* **Temporary files** are named ``.NAME.humocap-tmp-PID-RANDOM`` (plus a suffix for
  encoders that pick the container by it), beside the target.  A crash can leave one
  behind; :func:`clean_stale_temps` removes those whose process is gone (or that nobody
  has touched for a day), and every open (:func:`read_stamped`) and the first write of a
  file in a process call it.
* **The target's mode is respected**: a read-only file (no write bit, e.g. 0444) is not
  replaced (a rename would go around its mode); the new file keeps the old one's
  permissions (new files get 0644).
* **Symlinks are followed**: the link's target is replaced, the link stays a link.
* **Errors name the destination** (the file the caller asked for), never the temporary
  file; the ``OSError`` subclass and ``errno`` are kept (disk full stays ``ENOSPC``).
* **Concurrent writers** (two editors of one key file): a write may carry the
  :class:`FileStamp` (mtime, size, SHA-256) the caller last read or wrote; it is compared
  with the file on disk under an exclusive lock (``fcntl.flock`` on a sidecar
  ``.NAME.humocap-lock``, removed again by its holder) right before the rename, and a
  mismatch raises :class:`WriteConflict` instead of overwriting.
"""

from __future__ import annotations

import contextlib
import errno
import hashlib
import os
import re
import secrets
import stat
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

from ..errors import HumocapError

try:
    import fcntl
except ImportError:  # pragma: no cover - Windows: no advisory locks, the stamp check still runs
    fcntl = None  # type: ignore[assignment]

__all__ = ["atomic_replace", "atomic_write_bytes", "atomic_write_text", "read_stamped",
           "FileStamp", "WriteConflict", "file_lock", "clean_stale_temps", "TEMP_MARK"]

#: Marks humocap's temporary files: ``.NAME`` + TEMP_MARK + ``PID-RANDOM[suffix]``.
TEMP_MARK = ".humocap-tmp-"
_LOCK_MARK = ".humocap-lock"
_STALE_AGE_S = 24 * 3600          # a temp file untouched this long is stale even if its PID lives
_LEGACY_AGE_S = 3600              # temp files of humocap <= 0.1 (".NAME.XXXXXXXX.tmp")
_UNCHECKED = object()


@dataclass(frozen=True)
class FileStamp:
    """What a file was when it was last read or written: ``mtime_ns``, ``size``, ``sha256``.

    Two stamps describe the same file contents when size and hash agree (a ``touch`` or a
    rewrite with the same bytes is not a change).
    """

    mtime_ns: int
    size: int
    sha256: str

    @classmethod
    def of_bytes(cls, data: bytes, mtime_ns: int) -> FileStamp:
        return cls(int(mtime_ns), len(data), hashlib.sha256(data).hexdigest())

    @classmethod
    def of(cls, path: str | os.PathLike) -> FileStamp | None:
        """The stamp of the file at ``path`` now, or None if there is no file."""
        try:
            return read_stamped(path, clean=False)[1]
        except FileNotFoundError:
            return None

    def same_content(self, other: FileStamp | None) -> bool:
        return other is not None and (self.size, self.sha256) == (other.size, other.sha256)

    def describe(self) -> str:
        when = time.strftime("%Y-%m-%d %H:%M:%S", time.localtime(self.mtime_ns / 1e9))
        return f"{self.size} bytes, modified {when}"


class WriteConflict(HumocapError):
    """A file changed on disk since the writer last read or wrote it: not overwritten.

    Attributes
    ----------
    path : str
        The file.
    expected : FileStamp or None
        What the writer last saw (None: there was no file).
    found : FileStamp or None
        What is on disk now (None: the file is gone).
    """

    def __init__(self, path: str | os.PathLike, expected: FileStamp | None, found: FileStamp | None):
        self.path = os.fspath(path)
        self.expected = expected
        self.found = found
        if expected is None:
            what = f"was created by another editor or program ({found.describe()})" if found else "changed"
        else:
            what = (f"was changed by another editor or program ({found.describe()}; this session "
                    f"last saw {expected.describe()})") if found else "was deleted"
        super().__init__(f"{self.path}: the file {what} since this session read or wrote it, so it "
                         "was NOT overwritten; reload it, merge the keys, or save under another name")


def read_stamped(path: str | os.PathLike, *, clean: bool = True) -> tuple[bytes, FileStamp]:
    """The bytes of ``path`` and their :class:`FileStamp` (one open: they belong together).

    With ``clean`` (an *open* of the file), stale temporary files of it are removed first.
    Raises ``FileNotFoundError``, ``IsADirectoryError`` and other ``OSError`` as ``open``.
    """
    path = Path(path)
    if clean:
        with contextlib.suppress(OSError):
            clean_stale_temps(path)
    with open(path, "rb") as f:
        st = os.fstat(f.fileno())
        data = f.read()
    return data, FileStamp.of_bytes(data, st.st_mtime_ns)


# ----------------------------------------------------------------------------- temp files
def _target(path: Path) -> Path:
    """The file a write of ``path`` replaces: the end of its symlink chain."""
    return Path(os.path.realpath(path)) if path.is_symlink() else path


def _directory(path: Path) -> Path:
    return path.parent if str(path.parent) else Path(".")


def _pid_alive(pid: int) -> bool:
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:       # another user's process
        return True
    except (OverflowError, OSError):
        return False
    return True


_TEMP_RE = re.compile(r"(\d+)-[0-9a-f]+")
_LEGACY_RE = re.compile(r"[a-z0-9_]{8}\.tmp")


def clean_stale_temps(path: str | os.PathLike) -> list[Path]:
    """Remove the temporary files a crashed or killed writer of ``path`` left beside it.

    A temporary file is stale when the process named in it is gone, or when nobody has
    touched it for a day; an unused lock file is removed too.  Returns what was removed.
    """
    target = _target(Path(path))
    directory, prefix = _directory(target), f".{target.name}"
    removed: list[Path] = []
    now = time.time()
    try:
        entries = list(os.scandir(directory))
    except OSError:
        return removed
    for entry in entries:
        name = entry.name
        if not name.startswith(prefix):
            continue
        rest = name[len(prefix):]
        stale = False
        try:
            age = now - entry.stat(follow_symlinks=False).st_mtime
        except OSError:
            continue
        if rest.startswith(TEMP_MARK):
            m = _TEMP_RE.match(rest[len(TEMP_MARK):])
            stale = m is None or not _pid_alive(int(m.group(1))) or age > _STALE_AGE_S
        elif rest.startswith(".") and _LEGACY_RE.fullmatch(rest[1:]):
            stale = age > _LEGACY_AGE_S
        elif rest == _LOCK_MARK:
            if _remove_unused_lock(Path(entry.path)):
                removed.append(Path(entry.path))
            continue
        if stale:
            with contextlib.suppress(FileNotFoundError):
                os.unlink(entry.path)
                removed.append(Path(entry.path))
    return removed


_cleaned: set[str] = set()
_cleaned_lock = threading.Lock()


def _clean_once(target: Path) -> None:
    """Clean a file's stale temps at its first write in this process (later ones skip the scan)."""
    key = os.path.abspath(target)
    with _cleaned_lock:
        if key in _cleaned:
            return
        _cleaned.add(key)
    with contextlib.suppress(OSError):
        clean_stale_temps(target)


def _new_temp(target: Path, suffix: str) -> Path:
    directory = _directory(target)
    for _ in range(100):
        tmp = directory / f".{target.name}{TEMP_MARK}{os.getpid()}-{secrets.token_hex(4)}{suffix}"
        try:
            fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
        except FileExistsError:
            continue
        os.close(fd)
        return tmp
    raise FileExistsError(errno.EEXIST, "no free temporary name", str(tmp))  # pragma: no cover


# ----------------------------------------------------------------------------- locking
def _lock_path(target: Path) -> Path:
    return _directory(target) / f".{target.name}{_LOCK_MARK}"


def _remove_unused_lock(lock: Path) -> bool:
    if fcntl is None:
        return False
    try:
        fd = os.open(lock, os.O_RDWR)
    except OSError:
        return False
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            return False                  # held: in use
        if _same_inode(fd, lock):
            os.unlink(lock)
            return True
        return False
    finally:
        os.close(fd)


def _same_inode(fd: int, path: Path) -> bool:
    try:
        a, b = os.fstat(fd), os.stat(path)
    except FileNotFoundError:
        return False
    return (a.st_dev, a.st_ino) == (b.st_dev, b.st_ino)


@contextlib.contextmanager
def file_lock(path: str | os.PathLike) -> Iterator[None]:
    """Hold the exclusive write lock of ``path`` (between processes and threads).

    ``fcntl.flock`` on the sidecar ``.NAME.humocap-lock`` beside the file (a symlink's
    target); its holder removes it on release, so no lock file stays behind.  A killed
    holder's lock is released by the kernel.
    """
    if fcntl is None:  # pragma: no cover
        yield
        return
    lock = _lock_path(_target(Path(path)))
    while True:
        fd = os.open(lock, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX)
        except BaseException:
            os.close(fd)
            raise
        if _same_inode(fd, lock):        # not a lock file its last holder removed meanwhile
            break
        os.close(fd)
    try:
        yield
    finally:
        with contextlib.suppress(OSError):
            os.unlink(lock)
        os.close(fd)


# ----------------------------------------------------------------------------- writing
def _refuse_read_only(dest: Path, target: Path) -> None:
    try:
        st = os.stat(target)
    except FileNotFoundError:
        return
    if stat.S_ISDIR(st.st_mode):
        raise IsADirectoryError(errno.EISDIR, "is a folder, not a file: not replaced", os.fspath(dest))
    if not st.st_mode & 0o222 or not os.access(target, os.W_OK):
        shown = os.fspath(dest) if dest == target else f"{dest} (-> {target})"
        raise PermissionError(errno.EACCES, f"the file is read-only (mode {stat.S_IMODE(st.st_mode):04o}), "
                              "so it was not replaced; make it writable (chmod u+w) or save under "
                              "another name", shown)


def _naming(exc: OSError, dest: Path, tmp: Path) -> OSError:
    """``exc`` retold about ``dest`` (the caller's file) instead of the temporary file."""
    ours = {os.fspath(tmp), os.fspath(_lock_path(_target(dest))), os.fspath(_target(dest))}
    if exc.filename is not None and os.fspath(exc.filename) not in ours:
        return exc                      # about another file (e.g. an encoder's input)
    reason = exc.strerror or str(exc) or type(exc).__name__
    try:
        out = type(exc)(exc.errno, f"cannot write the file: {reason}", os.fspath(dest)) \
            if exc.errno is not None else type(exc)(f"{dest}: cannot write the file: {reason}")
    except Exception:  # an OSError subclass with another constructor
        out = OSError(exc.errno, f"cannot write the file: {reason}", os.fspath(dest))
    return out


def _fsync_dir(directory: Path) -> None:
    try:
        dfd = os.open(directory, os.O_RDONLY)
    except OSError:  # platforms without directory handles
        return
    try:
        os.fsync(dfd)
    except OSError:
        pass
    finally:
        os.close(dfd)


def _commit(tmp: Path, target: Path, expect: object) -> int:
    """fsync ``tmp``, give it the target's mode, check ``expect`` under the lock, rename.
    Returns the new file's mtime_ns."""
    with open(tmp, "rb+") as f:
        os.fsync(f.fileno())
    try:
        mode = stat.S_IMODE(os.stat(target).st_mode)
    except FileNotFoundError:
        mode = 0o644
    os.chmod(tmp, mode)
    mtime_ns = os.stat(tmp).st_mtime_ns        # a rename keeps it
    if expect is _UNCHECKED:
        with file_lock(target):
            os.replace(tmp, target)
    else:
        with file_lock(target):
            found = FileStamp.of(target)
            if found is not None and not (expect is not None and expect.same_content(found)):
                raise WriteConflict(target, expect, found)        # type: ignore[arg-type]
            os.replace(tmp, target)
    _fsync_dir(_directory(target))
    return mtime_ns


@contextlib.contextmanager
def atomic_replace(path: str | os.PathLike, suffix: str = ".tmp") -> Iterator[Path]:
    """A temporary path beside `path` to write; it replaces `path` if the block succeeds.

    For writers that need a file name (video encoders); `suffix` ends the temporary
    name (an encoder may choose the container by it).  If the block raises, the
    temporary file is removed and `path` is left as it was.

    Raises
    ------
    PermissionError
        If `path` is read-only (before the block runs).
    OSError
        From the block or the replacement, naming `path`.
    """
    dest = Path(path)
    target = _target(dest)
    _refuse_read_only(dest, target)
    _clean_once(target)
    try:
        tmp = _new_temp(target, suffix)
    except OSError as exc:
        raise _naming(exc, dest, Path(exc.filename or "")) from exc
    try:
        yield tmp
        _commit(tmp, target, _UNCHECKED)
    except OSError as exc:
        tmp.unlink(missing_ok=True)
        raise _naming(exc, dest, tmp) from exc
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def atomic_write_bytes(path: str | os.PathLike, data: bytes, *,
                       expect: FileStamp | None | object = _UNCHECKED) -> FileStamp:
    """Replace ``path`` with ``data`` atomically (temp file, fsync, rename, fsync dir).

    Parameters
    ----------
    expect : FileStamp or None, optional
        What the caller last read or wrote at ``path`` (None: no file).  If given, the
        file on disk is compared with it under the write lock right before the rename,
        and :class:`WriteConflict` is raised (nothing written) if its contents differ; a
        file that is gone is written again.

    Returns
    -------
    FileStamp
        The new file's stamp (pass it as ``expect`` to the next write).
    """
    dest = Path(path)
    target = _target(dest)
    _refuse_read_only(dest, target)
    _clean_once(target)
    try:
        tmp = _new_temp(target, ".tmp")
    except OSError as exc:
        raise _naming(exc, dest, Path(exc.filename or "")) from exc
    try:
        with open(tmp, "wb") as f:
            f.write(data)
        mtime_ns = _commit(tmp, target, expect)
    except OSError as exc:
        tmp.unlink(missing_ok=True)
        raise _naming(exc, dest, tmp) from exc
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return FileStamp.of_bytes(data, mtime_ns)


def atomic_write_text(path: str | os.PathLike, text: str, *,
                      expect: FileStamp | None | object = _UNCHECKED) -> FileStamp:
    """Replace ``path`` with UTF-8 ``text`` (LF line ends as given) atomically
    (see :func:`atomic_write_bytes`)."""
    return atomic_write_bytes(path, text.encode("utf-8"), expect=expect)
