"""`SessionsFolderClaim`: one app window records into a sessions folder at a time. The claim is
a file lock (filelock: flock on Unix, LockFileEx on Windows, both dropped by the OS when the
process dies, so a crash never leaves a stale claim) on a small file in the folder; a second
file says who holds it, for the second window to show."""

from __future__ import annotations

import contextlib
import os
import socket
import stat
from dataclasses import dataclass
from pathlib import Path

from filelock import FileLock, Timeout

from robota_gui.storage.records import utc_now_iso
from robota_gui.storage.session_folder import file_mode, make_private_dir

_NOFOLLOW = getattr(os, "O_NOFOLLOW", 0) | getattr(os, "O_CLOEXEC", 0)
_NONBLOCK = getattr(os, "O_NONBLOCK", 0)  # a FIFO in its place must not block the window

#: The claim's lock file in the sessions folder (not a session: session folders are
#: directories), and the file naming its holder. Apart, because Windows keeps a locked byte
#: from every other process's reads, and older filelock versions empty the lock file on open.
CLAIM_FILE = ".robota-app.lock"
HOLDER_FILE = ".robota-app.holder"


@dataclass(frozen=True)
class ClaimHolder:
    """Who holds a folder's claim, as that app wrote it (empty fields if unreadable)."""

    pid: str
    host: str
    since: str

    def words(self) -> str:
        who = f"process {self.pid}" if self.pid else "another process"
        where = f" on {self.host}" if self.host else ""
        since = f", since {self.since[:16].replace('T', ' ')} UTC" if self.since else ""
        return f"{who}{where}{since}"


class SessionsFolderClaim:
    """Held by the app that records into `root`; `try_claim` returns None and `holder` says who
    when another app holds it. Release with `release()` (idempotent)."""

    def __init__(self, root: Path, lock: FileLock | None) -> None:
        self.root = root
        self._lock = lock

    @classmethod
    def try_claim(cls, root: str | Path) -> SessionsFolderClaim | None:
        """Claim `root` (created if missing); None if another app holds it. An unwritable
        folder gives a claim that holds nothing: the store reports that problem itself."""
        root = Path(root)
        lock_path = root / CLAIM_FILE
        try:
            make_private_dir(root, parents=True)
            # Never through a link, nor on a device or FIFO put in the file's place: an older
            # filelock would follow the link and truncate what it points at.
            st = os.lstat(lock_path)
        except FileNotFoundError:
            pass
        except OSError:
            return cls(root, None)
        else:
            if not stat.S_ISREG(st.st_mode):
                return cls(root, None)
        # thread_local=False: the window's thread that claims need not be the one releasing.
        lock = FileLock(lock_path, mode=file_mode(), timeout=0, thread_local=False)
        try:
            lock.acquire()
        except Timeout:
            return None
        except (OSError, NotImplementedError):
            return cls(root, None)
        _write_holder(root / HOLDER_FILE)
        return cls(root, lock)

    @staticmethod
    def holder(root: str | Path) -> ClaimHolder:
        """Who holds `root`'s claim, from its holder file."""
        try:
            fd = os.open(Path(root) / HOLDER_FILE, os.O_RDONLY | _NOFOLLOW | _NONBLOCK)
            try:
                lines = os.read(fd, 4096).decode("utf-8").splitlines()  # a few short lines
            finally:
                os.close(fd)
        except (OSError, UnicodeDecodeError):
            lines = []
        pid, host, since = [*lines, "", "", ""][:3]
        return ClaimHolder(pid.strip(), host.strip(), since.strip())

    @property
    def is_held(self) -> bool:
        return self._lock is not None

    def release(self) -> None:
        if self._lock is not None:
            # The words first: once the lock is free, the next holder writes its own.
            with contextlib.suppress(OSError):
                os.unlink(self.root / HOLDER_FILE)
            self._lock.release()
            self._lock = None


def _write_holder(path: Path) -> None:
    """Who holds the claim, written beside it and renamed into place (a link planted at
    `path` is replaced, never written through)."""
    part = path.with_name(f"{path.name}.{os.getpid()}")
    text = f"{os.getpid()}\n{socket.gethostname()}\n{utc_now_iso()}\n"
    try:
        fd = os.open(part, os.O_WRONLY | os.O_CREAT | os.O_TRUNC | _NOFOLLOW, file_mode())
        try:
            os.write(fd, text.encode("utf-8"))
        finally:
            os.close(fd)
        os.replace(part, path)
    except OSError:
        # The lock is what counts; the words are for the other window.
        with contextlib.suppress(OSError):
            os.unlink(part)
