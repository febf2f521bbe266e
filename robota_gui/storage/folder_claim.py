"""`SessionsFolderClaim`: one app window records into a sessions folder at a time. The claim is
an flock on a small file in the folder (dropped by the OS when the process dies, so a crash
never leaves a stale claim) that also says who holds it, for the second window to show."""

from __future__ import annotations

import os
import socket
import stat
from dataclasses import dataclass
from pathlib import Path

from robota_gui.storage.records import utc_now_iso
from robota_gui.storage.session_folder import file_mode, make_private_dir

try:
    import fcntl
except ImportError:  # pragma: no cover - Windows: no claim, as for the session locks
    fcntl = None  # type: ignore[assignment]

_NOFOLLOW = getattr(os, "O_NOFOLLOW", 0) | getattr(os, "O_CLOEXEC", 0)
_NONBLOCK = getattr(os, "O_NONBLOCK", 0)  # a FIFO in its place must not block the window

#: The claim file in the sessions folder (not a session: session folders are directories).
CLAIM_FILE = ".robota-app.lock"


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

    def __init__(self, root: Path, fd: int | None) -> None:
        self.root = root
        self._fd = fd

    @classmethod
    def try_claim(cls, root: str | Path) -> SessionsFolderClaim | None:
        """Claim `root` (created if missing); None if another app holds it. An unwritable
        folder gives a claim that holds nothing: the store reports that problem itself."""
        root = Path(root)
        if fcntl is None:  # pragma: no cover
            return cls(root, None)
        try:
            make_private_dir(root, parents=True)
            # Never through a link: the claim file is truncated and written below.
            fd = os.open(root / CLAIM_FILE, os.O_RDWR | os.O_CREAT | _NOFOLLOW, file_mode())
        except OSError:
            return cls(root, None)
        try:
            is_file = stat.S_ISREG(os.fstat(fd).st_mode)
        except OSError:
            is_file = False
        if not is_file:
            os.close(fd)
            return cls(root, None)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            os.close(fd)
            return None
        try:
            os.ftruncate(fd, 0)
            text = f"{os.getpid()}\n{socket.gethostname()}\n{utc_now_iso()}\n"
            os.write(fd, text.encode("utf-8"))
        except OSError:
            pass  # the lock is what counts; the words are for the other window
        return cls(root, fd)

    @staticmethod
    def holder(root: str | Path) -> ClaimHolder:
        """Who holds `root`'s claim, from its file."""
        try:
            fd = os.open(Path(root) / CLAIM_FILE, os.O_RDONLY | _NOFOLLOW | _NONBLOCK)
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
        return self._fd is not None

    def release(self) -> None:
        if self._fd is not None:
            os.close(self._fd)  # closing the descriptor drops the flock
            self._fd = None
