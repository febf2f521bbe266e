"""`SessionFolder`: every open for writing, move and delete inside one session, none through
a symbolic link, and the modes of what the store creates (private unless told otherwise).

Lab folders are shared, synced and copied between machines, so a session folder is untrusted
input: a planted link (`trials.jsonl`, `samples/`, `recovered/`, `.lock`, or the session folder
itself) must never make the store write, move or delete anything outside the session. On POSIX
every operation goes through file descriptors: the session folder is opened once with
`O_NOFOLLOW | O_DIRECTORY`, and each file and sub-folder is reached from it one plain name at a
time, again with `O_NOFOLLOW`, so a link swapped in between a check and the operation is
refused by the kernel as well. Where those calls do not exist (Windows), each path is checked
with `lstat` just before its operation.
"""

from __future__ import annotations

import errno
import os
import re
import shutil
import stat
import uuid
from pathlib import Path
from typing import Any

from robota_gui.storage.records import StorageError

#: Set to 1 to make what the store creates readable by the owner's group (a lab group):
#: files 0640 and folders 0750 instead of 0600 and 0700 (docs/data-format.md).
GROUP_READABLE_ENV = "ROBOTA_GUI_GROUP_READABLE"

_O_NOFOLLOW = getattr(os, "O_NOFOLLOW", 0)
_O_DIRECTORY = getattr(os, "O_DIRECTORY", 0)
_O_CLOEXEC = getattr(os, "O_CLOEXEC", 0)
# A FIFO planted under a session file's name would block a plain open for ever; with
# O_NONBLOCK the open returns and the regular-file check below refuses it.
_O_NONBLOCK = getattr(os, "O_NONBLOCK", 0)
_O_BINARY = getattr(os, "O_BINARY", 0)
_LINK_ERRNOS = {errno.ELOOP, getattr(errno, "EMLINK", errno.ELOOP)}
#: True where every operation can be made relative to an open folder without following links.
HAS_FD_OPS = bool(
    os.name == "posix" and _O_NOFOLLOW and _O_DIRECTORY and os.open in os.supports_dir_fd
)
_PLAIN_NAME = re.compile(r"^[A-Za-z0-9_.-]{1,255}$")


def is_group_readable() -> bool:
    """The lab-group setting: environment variable ROBOTA_GUI_GROUP_READABLE=1."""
    return os.environ.get(GROUP_READABLE_ENV, "").strip().lower() in ("1", "true", "yes")


def file_mode() -> int:
    """Mode of a file the store creates: 0600, or 0640 with the lab-group setting."""
    return 0o640 if is_group_readable() else 0o600


def dir_mode() -> int:
    """Mode of a folder the store creates: 0700, or 0750 with the lab-group setting."""
    return 0o750 if is_group_readable() else 0o700


def link_refused(path: Path | str) -> StorageError:
    """The error for a symbolic link met where a session keeps a real file or folder."""
    try:
        target = f" (to {os.readlink(path)!r:.200})"
    except OSError:
        target = ""
    return StorageError(
        f"{path} is a symbolic link{target}: refused, a session folder never holds links (one "
        "could point outside the session); replace it by the real file or folder"
    )


def create_private_file(path: Path | str) -> int:
    """Create a new file (never through a link, never over an existing one) with `file_mode()`
    and return its descriptor open for writing: exports and their temporary files."""
    return os.open(
        path, os.O_WRONLY | os.O_CREAT | os.O_EXCL | _O_NOFOLLOW | _O_CLOEXEC | _O_BINARY,
        file_mode(),
    )  # fmt: skip


def make_private_dir(path: Path, *, parents: bool = False) -> None:
    """mkdir with `dir_mode()` (its parents, if made, get the usual mode); exists is fine."""
    if parents:
        path.parent.mkdir(parents=True, exist_ok=True)
    try:
        os.mkdir(path, dir_mode())
    except FileExistsError:
        if not path.is_dir():
            raise


def _is_link(path: Path) -> bool:
    try:
        return stat.S_ISLNK(os.lstat(path).st_mode)
    except OSError:
        return False


def _parts(rel: str) -> list[str]:
    """The plain names of a path relative to a session folder; refuses anything else."""
    parts = rel.split("/")
    for part in parts:
        if not _PLAIN_NAME.match(part) or part in (".", ".."):
            raise StorageError(f"{rel!r:.120} is not a plain name inside the session folder")
    return parts


class SessionFolder:
    """One session's folder, opened without following a link; the store's only way to write,
    move or delete inside it. `rel` paths are plain names joined by "/" ("samples/x.npz").
    Raises StorageError for a link (naming its path) or any other failure. Close it after use
    (a context manager)."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self._fd: int | None = None
        if not HAS_FD_OPS:  # pragma: no cover - Windows
            if _is_link(path):
                raise link_refused(path)
            if not path.is_dir():
                raise StorageError(f"{path} is not a folder")
            return
        try:
            self._fd = os.open(path, os.O_RDONLY | _O_DIRECTORY | _O_NOFOLLOW | _O_CLOEXEC)
        except OSError as exc:
            raise self._error("open", "", exc) from None

    def close(self) -> None:
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None

    def __enter__(self) -> SessionFolder:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _error(self, verb: str, rel: str, exc: OSError) -> StorageError:
        from robota_gui.storage.durable_files import storage_error

        path = self.path / rel if rel else self.path
        if exc.errno in _LINK_ERRNOS or (exc.errno == errno.ENOTDIR and _is_link(path)):
            return link_refused(path)
        return storage_error(verb, path, exc)

    # ---------------------------------------------------------------- the parent of a name
    def _parent(self, rel: str, verb: str) -> tuple[int | None, str, str]:
        """(descriptor of the folder holding `rel`'s last name, that name, the path of that
        folder relative to the session); the descriptor is to be given to `_done`."""
        *dirs, name = _parts(rel)
        if not HAS_FD_OPS:  # pragma: no cover - Windows: check each folder on the way
            walked_path = self.path
            for part in dirs:
                walked_path = walked_path / part
                if _is_link(walked_path):
                    raise link_refused(walked_path)
            return None, str(self.path / rel), "/".join(dirs)
        fd: int = self._root()
        walked: list[str] = []
        for part in dirs:
            walked.append(part)
            try:
                fd_next = os.open(
                    part, os.O_RDONLY | _O_DIRECTORY | _O_NOFOLLOW | _O_CLOEXEC, dir_fd=fd
                )
            except OSError as exc:
                self._done(fd)
                raise self._error(verb, "/".join(walked), exc) from None
            self._done(fd)
            fd = fd_next
        return fd, name, "/".join(dirs)

    def _root(self) -> int:
        # Once closed, a None descriptor would make each dir_fd call relative to the working
        # folder instead: refuse rather than touch another folder.
        if self._fd is None:
            raise StorageError(f"{self.path} was closed")
        return self._fd

    def _done(self, fd: int | None) -> None:
        if fd is not None and fd != self._fd:
            os.close(fd)

    # ---------------------------------------------------------------- operations
    def lstat(self, rel: str) -> os.stat_result | None:
        """The entry's own status (a link is not followed), or None when it does not exist."""
        parent, name, _ = self._parent(rel, "read")
        try:
            if parent is None:  # pragma: no cover - Windows
                return os.lstat(name)
            return os.stat(name, dir_fd=parent, follow_symlinks=False)
        except FileNotFoundError:
            return None
        except OSError as exc:
            raise self._error("read", rel, exc) from None
        finally:
            self._done(parent)

    def open(self, rel: str, flags: int, *, verb: str = "open") -> int:
        """os.open of a regular file inside the session, never through a link; a file it
        creates gets `file_mode()`. Returns the descriptor (the caller closes it)."""
        parent, name, _ = self._parent(rel, verb)
        flags |= _O_NOFOLLOW | _O_CLOEXEC | _O_NONBLOCK | _O_BINARY
        try:
            if parent is None:  # pragma: no cover - Windows
                if _is_link(Path(name)):
                    raise link_refused(name)
                fd = os.open(name, flags, file_mode())
            else:
                fd = os.open(name, flags, file_mode(), dir_fd=parent)
        except OSError as exc:
            raise self._error(verb, rel, exc) from None
        finally:
            self._done(parent)
        try:
            if not stat.S_ISREG(os.fstat(fd).st_mode):
                raise StorageError(f"{self.path / rel} is not a regular file: refused")
            if _O_NONBLOCK:
                os.set_blocking(fd, True)
        except BaseException:
            os.close(fd)
            raise
        return fd

    def read(self, rel: str, max_bytes: int | None = None) -> bytes:
        """The whole content of a regular file inside the session; a file larger than
        `max_bytes` is refused unread."""
        fd = self.open(rel, os.O_RDONLY, verb="read")
        try:
            size = os.fstat(fd).st_size
            if max_bytes is not None and size > max_bytes:
                raise StorageError(
                    f"{self.path / rel} holds {size / 1e6:.1f} MB, more than such a file ever "
                    f"does ({max_bytes / 1e6:.0f} MB); it was not read"
                )
            with os.fdopen(fd, "rb", closefd=False) as fh:
                return fh.read()
        except OSError as exc:
            raise self._error("read", rel, exc) from None
        finally:
            os.close(fd)

    def read_name(self, name: str, max_bytes: int) -> bytes | None:
        """Like `read` for one plain name directly in this folder, or None when there is no
        such entry; lighter, for reading thousands of small files (index entries)."""
        if not HAS_FD_OPS or not _PLAIN_NAME.match(name) or name in (".", ".."):
            try:
                return self.read(name, max_bytes)  # pragma: no cover - Windows
            except StorageError:
                if self.lstat(name) is None:
                    return None
                raise
        try:
            fd = os.open(
                name, os.O_RDONLY | _O_NOFOLLOW | _O_CLOEXEC | _O_NONBLOCK, dir_fd=self._root()
            )
        except FileNotFoundError:
            return None
        except OSError as exc:
            raise self._error("read", name, exc) from None
        try:
            found = os.fstat(fd)
            if not stat.S_ISREG(found.st_mode):
                raise StorageError(f"{self.path / name} is not a regular file: refused")
            if found.st_size > max_bytes:
                raise StorageError(f"{self.path / name} is too big to be read")
            want = found.st_size + 1  # one more: a file that grew meanwhile shows it
            chunks = []
            while chunk := os.read(fd, want):
                chunks.append(chunk)
                if sum(map(len, chunks)) > max_bytes:
                    raise StorageError(f"{self.path / name} is too big to be read")
                if len(chunk) < want:  # a short read of a regular file is its end
                    break
            return b"".join(chunks)
        except OSError as exc:
            raise self._error("read", name, exc) from None
        finally:
            os.close(fd)

    def read_line(self, rel: str, limit: int = 65536) -> bytes:
        """The first line of a file (at most `limit` bytes)."""
        fd = self.open(rel, os.O_RDONLY, verb="read")
        try:
            with os.fdopen(fd, "rb", closefd=False) as fh:
                return fh.readline(limit)
        except OSError as exc:
            raise self._error("read", rel, exc) from None
        finally:
            os.close(fd)

    def listdir(self, rel: str) -> list[str]:
        """Names in a sub-folder of the session (a link is refused, never listed)."""
        if not HAS_FD_OPS:  # pragma: no cover - Windows
            path = self.path / rel
            if _is_link(path):
                raise link_refused(path)
            try:
                return os.listdir(path)
            except OSError as exc:
                raise self._error("read", rel, exc) from None
        parent, name, _ = self._parent(rel, "read")
        try:
            fd = os.open(name, os.O_RDONLY | _O_DIRECTORY | _O_NOFOLLOW | _O_CLOEXEC, dir_fd=parent)
        except OSError as exc:
            raise self._error("read", rel, exc) from None
        finally:
            self._done(parent)
        try:
            return os.listdir(fd)
        except OSError as exc:
            raise self._error("read", rel, exc) from None
        finally:
            os.close(fd)

    def mkdir(self, rel: str) -> None:
        """A sub-folder with `dir_mode()`; an existing real folder is fine, a link is not."""
        parent, name, _ = self._parent(rel, "create")
        try:
            if parent is None:  # pragma: no cover - Windows
                os.mkdir(name, dir_mode())
            else:
                os.mkdir(name, dir_mode(), dir_fd=parent)
        except FileExistsError:
            self._done(parent)
            found = self.lstat(rel)
            if found is None or not stat.S_ISDIR(found.st_mode):
                if found is not None and stat.S_ISLNK(found.st_mode):
                    raise link_refused(self.path / rel) from None
                raise StorageError(f"{self.path / rel} is not a folder") from None
            return
        except OSError as exc:
            self._done(parent)
            raise self._error("create", rel, exc) from None
        self._done(parent)

    def fsync_dir(self, rel: str = "") -> None:
        """Flush a folder's entries (after a rename or a new file)."""
        if not HAS_FD_OPS:  # pragma: no cover - Windows cannot fsync a folder
            return
        if not rel:
            os.fsync(self._root())
            return
        parent, name, _ = self._parent(rel, "sync")
        try:
            fd = os.open(name, os.O_RDONLY | _O_DIRECTORY | _O_NOFOLLOW | _O_CLOEXEC, dir_fd=parent)
            try:
                os.fsync(fd)
            finally:
                os.close(fd)
        except OSError as exc:
            raise self._error("sync", rel, exc) from None
        finally:
            self._done(parent)

    def write_durably(self, rel: str, data: bytes, *, is_replacing: bool = True) -> None:
        """A new file via a temporary name + fsync + rename in the same folder, so it is whole
        or absent. Without `is_replacing`, an existing entry of that name is refused."""
        from robota_gui.storage.durable_files import sync_data, write_all

        folder = rel.rpartition("/")[0]
        tmp_rel = (
            f"{folder + '/' if folder else ''}.{rel.rpartition('/')[2]}.{uuid.uuid4().hex[:8]}.tmp"
        )
        fd = self.open(tmp_rel, os.O_WRONLY | os.O_CREAT | os.O_EXCL, verb="write")
        is_placed = False
        try:
            try:
                write_all(fd, data)
                sync_data(fd)
            except OSError as exc:
                raise self._error("write", rel, exc) from None
            finally:
                os.close(fd)
            if not is_replacing and self.lstat(rel) is not None:
                raise StorageError(f"{self.path / rel} already exists; it was not replaced")
            self._rename(tmp_rel, rel, is_replacing=True)
            is_placed = True
            self.fsync_dir(folder)
        finally:
            if not is_placed:
                self.unlink(tmp_rel, missing_ok=True)

    def overwrite_name(self, name: str, data: bytes) -> None:
        """Write `data` over the regular file `name` directly in this folder (made if missing,
        never through a link), in place and without fsync. A reader may see it half written,
        so only for files that carry their own check (index entries): replacing by rename
        would make ext4 flush the data at once (its auto_da_alloc), several ms a trial."""
        from robota_gui.storage.durable_files import write_all

        fd = self.open(name, os.O_WRONLY | os.O_CREAT, verb="write")
        try:
            write_all(fd, data)  # from offset 0: the file is not opened to append
            if os.fstat(fd).st_size > len(data):
                os.ftruncate(fd, len(data))
        except OSError as exc:
            raise self._error("write", name, exc) from None
        finally:
            os.close(fd)

    def append(self, rel: str, line: bytes) -> None:
        """Append one line to an existing regular file and fsync it; a failed write leaves no
        partial line."""
        from robota_gui.storage.durable_files import sync_data, write_all

        fd = self.open(rel, os.O_WRONLY | os.O_APPEND, verb="append to")
        try:
            size = os.fstat(fd).st_size
            try:
                write_all(fd, line)
            except OSError:
                os.ftruncate(fd, size)
                raise
            sync_data(fd)
        except OSError as exc:
            raise self._error("append to", rel, exc) from None
        finally:
            os.close(fd)

    def truncate(self, rel: str, length: int) -> None:
        """Cut a regular file to `length` bytes and fsync it."""
        fd = self.open(rel, os.O_WRONLY, verb="trim")
        try:
            os.ftruncate(fd, length)
            os.fsync(fd)
        except OSError as exc:
            raise self._error("trim", rel, exc) from None
        finally:
            os.close(fd)

    def move(self, src_rel: str, dst_rel: str) -> None:
        """Move a regular file (never a link, never onto an existing entry) inside the session."""
        found = self.lstat(src_rel)
        if found is None:
            raise StorageError(f"{self.path / src_rel} is gone; nothing was moved")
        if stat.S_ISLNK(found.st_mode):
            raise link_refused(self.path / src_rel)
        if not stat.S_ISREG(found.st_mode):
            raise StorageError(f"{self.path / src_rel} is not a regular file; it was not moved")
        if self.lstat(dst_rel) is not None:
            raise StorageError(f"{self.path / dst_rel} already exists; nothing was moved")
        self._rename(src_rel, dst_rel, is_replacing=False)

    def _rename(self, src_rel: str, dst_rel: str, *, is_replacing: bool) -> None:
        src_parent, src_name, _ = self._parent(src_rel, "move")
        try:
            dst_parent, dst_name, _ = self._parent(dst_rel, "move")
        except BaseException:
            self._done(src_parent)
            raise
        rename = os.replace if is_replacing else os.rename
        try:
            if src_parent is None:  # pragma: no cover - Windows
                rename(src_name, dst_name)
            else:
                rename(src_name, dst_name, src_dir_fd=src_parent, dst_dir_fd=dst_parent)
        except OSError as exc:
            raise self._error("move", src_rel, exc) from None
        finally:
            self._done(src_parent)
            self._done(dst_parent)

    def rmdir(self, rel: str) -> None:
        """Delete an empty sub-folder."""
        self._remove(rel, os.rmdir, missing_ok=False)

    def unlink(self, rel: str, *, missing_ok: bool = False) -> None:
        """Delete one entry (a link itself, never its target)."""
        self._remove(rel, os.unlink, missing_ok=missing_ok)

    def _remove(self, rel: str, remove: Any, *, missing_ok: bool) -> None:
        parent, name, _ = self._parent(rel, "delete")
        try:
            if parent is None:  # pragma: no cover - Windows
                remove(name)
            else:
                remove(name, dir_fd=parent)
        except FileNotFoundError:
            if not missing_ok:
                raise StorageError(f"{self.path / rel} is gone") from None
        except OSError as exc:
            raise self._error("delete", rel, exc) from None
        finally:
            self._done(parent)


def remove_tree(path: Path) -> None:
    """Remove a folder and what it holds without following a link (a link inside is removed,
    its target never touched): `shutil.rmtree`, whose fd-based walk resists link attacks
    where the platform allows it (`shutil.rmtree.avoids_symlink_attacks`), started from the
    parent's descriptor. A link or a file in place of the folder: that entry alone goes.
    Raises OSError."""
    if not HAS_FD_OPS or not shutil.rmtree.avoids_symlink_attacks:  # pragma: no cover
        if _is_link(path):
            raise OSError(errno.ELOOP, "is a symbolic link", str(path))
        shutil.rmtree(path)
        return
    parent_fd = os.open(path.parent, os.O_RDONLY | _O_DIRECTORY | _O_CLOEXEC)
    try:
        mode = os.stat(path.name, dir_fd=parent_fd, follow_symlinks=False).st_mode
        if not stat.S_ISDIR(mode):
            os.unlink(path.name, dir_fd=parent_fd)
            return
        shutil.rmtree(path.name, dir_fd=parent_fd)
    finally:
        os.close(parent_fd)


def walk_names(path: Path) -> list[str]:
    """The names of every entry under a folder, links not followed (links are listed)."""
    names: list[str] = []
    for dirpath, dirnames, filenames in os.walk(path, followlinks=False):
        names += dirnames + filenames
        # os.walk lists a link to a folder among dirnames and never enters it.
        dirnames[:] = [d for d in dirnames if not _is_link(Path(dirpath) / d)]
    return names
