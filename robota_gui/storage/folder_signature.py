"""`folder_signature(root)`: a cheap fingerprint of a sessions folder (one `stat` per session
file, nothing read), so a window can tell when sessions were added, grew or closed without
listing them all again."""

from __future__ import annotations

import os
from pathlib import Path

from robota_gui.storage.session_store import LOG_FILE, META_FILE

#: One entry per session folder: (name, then (mtime_ns, size) of its metadata and its log).
FolderSignature = tuple[tuple[str, tuple[int, int], tuple[int, int]], ...]


def _stamp(path: str) -> tuple[int, int]:
    try:
        st = os.stat(path)
    except OSError:  # not there yet (a session being created) or gone
        return (0, -1)
    return (st.st_mtime_ns, st.st_size)


def folder_signature(root: str | Path) -> FolderSignature:
    """The fingerprint of the sessions under `root`; empty when the folder does not exist.
    Equal fingerprints mean no session was added, removed, appended to or closed."""
    try:
        entries = sorted(e.name for e in os.scandir(root) if e.is_dir(follow_symlinks=False))
    except OSError:
        return ()
    return tuple(
        (
            name,
            _stamp(os.path.join(root, name, META_FILE)),
            _stamp(os.path.join(root, name, LOG_FILE)),
        )
        for name in entries
    )
