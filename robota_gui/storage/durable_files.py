"""Durable file helpers of the session store: fsynced writes and appends, the writer lock.

No knowledge of the log's format lives here: these are the file-system primitives that make a
committed trial survive a crash, and the one-writer-per-session lock (POSIX and Windows).
"""

from __future__ import annotations

import errno
import logging
import os
from pathlib import Path

from robota_gui.storage.records import StorageError
from robota_gui.storage.session_folder import SessionFolder

try:  # POSIX: an flock on a lock file tells a live writer apart from a crashed one.
    import fcntl
except ImportError:  # pragma: no cover - Windows
    fcntl = None  # type: ignore[assignment]
try:  # Windows: a byte-range lock on the same file does the same job.
    import msvcrt
except ImportError:
    msvcrt = None  # type: ignore[assignment]

log = logging.getLogger(__name__)

LOCK_FILE = ".lock"
_DISK_FULL_ERRNOS = {errno.ENOSPC, errno.EFBIG, getattr(errno, "EDQUOT", errno.ENOSPC)}


def storage_error(verb: str, path: Path, exc: OSError) -> StorageError:
    """An OSError met while doing `verb` to `path`, in words for the operator."""
    if exc.errno in _DISK_FULL_ERRNOS:
        return StorageError(
            f"disk full: could not {verb} {path}; free some space (trials saved before are intact)"
        )
    return StorageError(f"could not {verb} {path}: {exc.strerror or exc}")


def fsync_dir(path: Path) -> None:
    """Flush a folder's entries: a rename or a new file is durable only once they are on disk."""
    if os.name != "posix":  # pragma: no cover - Windows cannot open a folder for fsync
        return
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def sync_data(fd: int) -> None:
    """Flush a file's data to the drive (what an append needs to be committed)."""
    if hasattr(fcntl, "F_FULLFSYNC"):  # macOS: plain fsync does not flush the drive cache
        try:
            fcntl.fcntl(fd, fcntl.F_FULLFSYNC)
            return
        except OSError:
            pass
    if hasattr(os, "fdatasync"):
        os.fdatasync(fd)  # the file size is flushed too, which is all an append needs
    else:  # pragma: no cover
        os.fsync(fd)


def write_all(fd: int, data: bytes) -> None:
    """os.write until every byte is written (a write may be short)."""
    view = memoryview(data)
    while view:
        n = os.write(fd, view)
        view = view[n:]


def _try_lock(fd: int) -> bool:
    """Take the exclusive lock on an open lock file without waiting; False if someone holds it."""
    try:
        if fcntl is not None:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        elif msvcrt is not None:  # pragma: no cover - Windows only
            # A lock on the first byte; it may lie past the end of the (empty) file.
            os.lseek(fd, 0, os.SEEK_SET)
            msvcrt.locking(fd, msvcrt.LK_NBLCK, 1)
    except OSError:
        return False
    return True


class SessionLock:
    """The exclusive lock on a session's .lock file, held by its one live writer.

    flock on POSIX, msvcrt.locking on Windows; either is dropped by the system when the
    process dies, so a crashed writer never leaves a session locked.
    """

    def __init__(self, folder: SessionFolder) -> None:
        self._fd: int | None = None
        # Never through a link: a dangling `.lock` link would create its target outside.
        fd = folder.open(LOCK_FILE, os.O_RDWR | os.O_CREAT, verb="open the lock of")
        if not _try_lock(fd):
            os.close(fd)
            raise StorageError(
                f"session {folder.path.name} is being written by another window or process; "
                "finish or close it there first"
            )
        self._fd = fd

    def release(self) -> None:
        if self._fd is not None:
            os.close(self._fd)  # closing the descriptor drops the lock
            self._fd = None


def is_locked(folder: SessionFolder) -> bool:
    """True while a live writer holds the session in `folder` (probes the lock, never waits).
    A `.lock` that is a link is no lock (the load reports the link)."""
    try:
        fd = folder.open(LOCK_FILE, os.O_RDWR if msvcrt is not None else os.O_RDONLY)
    except StorageError:
        return False
    try:
        return not _try_lock(fd)  # a lock we took is dropped by the close below
    finally:
        os.close(fd)
