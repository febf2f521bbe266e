"""The per-user folders, from platformdirs: the log, the settings and joystick profiles, and the
default place for outputs (exports, experiment results), each in the platform's own place.

`migrate_once` brings a file or folder an older version kept elsewhere to its new place, the
first time the new place is asked for. Qt-free; nothing is created until a caller writes.
"""

from __future__ import annotations

import logging
import os
import shutil
from pathlib import Path

import platformdirs

log = logging.getLogger(__name__)

#: One folder name on every platform; no vendor folder above it (appauthor=False), so that
#: Windows gets %APPDATA%\robota-gui, not %APPDATA%\RobotaLab\robota-gui.
APP_NAME = "robota-gui"


def user_log_dir() -> Path:
    """Linux: $XDG_STATE_HOME/robota-gui/log, macOS: ~/Library/Logs/robota-gui, Windows:
    %LOCALAPPDATA%\\robota-gui\\Logs (where the log always was)."""
    return Path(platformdirs.user_log_dir(APP_NAME, appauthor=False))


def user_config_dir() -> Path:
    """Linux: $XDG_CONFIG_HOME/robota-gui, macOS: ~/Library/Application Support/robota-gui,
    Windows: %APPDATA%\\robota-gui (roaming: settings follow the lab account)."""
    return Path(platformdirs.user_config_dir(APP_NAME, appauthor=False, roaming=True))


def user_data_dir() -> Path:
    """Linux: $XDG_DATA_HOME/robota-gui, macOS: ~/Library/Application Support/robota-gui,
    Windows: %LOCALAPPDATA%\\robota-gui."""
    return Path(platformdirs.user_data_dir(APP_NAME, appauthor=False))


#: The output folders under the user's data folder (issue 25: never the current folder).
OUTPUT_KINDS = ("exports", "experiments", "results")


def default_output_dir(kind: str) -> Path:
    """Where outputs of `kind` (exports, experiments, results) go when the user names no
    folder: under the user's data folder, never the folder the command was started in."""
    if kind not in OUTPUT_KINDS:
        raise ValueError(f"unknown output kind {kind!r}; one of {', '.join(OUTPUT_KINDS)}")
    return user_data_dir() / kind


def migrate_once(old: Path, new: Path) -> bool:
    """Copy `old` (a file or a folder) to `new` when `new` does not exist yet and `old` does;
    True when it was copied. A copy, not a move: an older version of the app still finds its
    own. The copy is made beside `new` and renamed into place, so an interrupted one is tried
    again next time instead of leaving half a folder that counts as migrated. A failure is
    logged, and the caller goes on with the new (empty) place."""
    old, new = Path(old), Path(new)
    if old == new or os.path.lexists(new) or not old.exists():
        return False
    part = new.with_name(f".{new.name}.migrating-{os.getpid()}")
    try:
        new.parent.mkdir(parents=True, exist_ok=True)
        if old.is_dir():
            shutil.copytree(old, part, symlinks=True)
        else:
            shutil.copy2(old, part)
        os.replace(part, new)
    except OSError as exc:
        _remove_part(part)
        if not os.path.lexists(new):  # else another process (the control core) was first
            log.warning("could not bring %s over to %s: %s", old, new, exc)
        return False
    log.info("from an older version: %s copied to %s (the old copy is kept)", old, new)
    return True


def _remove_part(part: Path) -> None:
    try:
        if part.is_dir() and not part.is_symlink():
            shutil.rmtree(part)
        elif os.path.lexists(part):
            part.unlink()
    except OSError:
        pass  # a leftover named .<name>.migrating-PID harms nothing
