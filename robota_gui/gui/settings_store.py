"""`SettingsStore`: what the window remembers between runs (layout, last port, joystick profile,
sessions folder, last operator, teleop options), in an INI file through QSettings."""

from __future__ import annotations

from pathlib import Path

from PySide6.QtCore import QByteArray, QSettings, QStandardPaths

from robota_gui.user_dirs import migrate_once, user_config_dir

SETTINGS_FILE = "robota-workbench.ini"


def legacy_settings_path() -> Path:
    """Where versions before platformdirs kept the file: Qt's generic config folder (Linux
    ~/.config, macOS ~/Library/Preferences, Windows %LOCALAPPDATA%), under RobotaLab/."""
    base = QStandardPaths.writableLocation(QStandardPaths.StandardLocation.GenericConfigLocation)
    return Path(base or Path.home() / ".config") / "RobotaLab" / SETTINGS_FILE


def default_settings_path() -> Path:
    """The per-user settings file, in the app's config folder beside the joystick profiles
    (platformdirs; Linux ~/.config/robota-gui/robota-workbench.ini). A file an older version
    left in its place is copied over the first time, when there is none here yet."""
    path = user_config_dir() / SETTINGS_FILE
    migrate_once(legacy_settings_path(), path)
    return path


class SettingsStore:
    """Typed access to remembered settings. `path=None` keeps them in memory (tests)."""

    def __init__(self, path: Path | None = None) -> None:
        self._memory: dict[str, object] | None = None
        if path is None:
            self._memory = {}
            self._qs = None
        else:
            self._qs = QSettings(str(path), QSettings.Format.IniFormat)

    def get(self, key: str, default: object = None) -> object:
        if self._memory is not None:
            return self._memory.get(key, default)
        assert self._qs is not None
        return self._qs.value(key, default)

    def set(self, key: str, value: object) -> None:
        if self._memory is not None:
            self._memory[key] = value
            return
        assert self._qs is not None
        self._qs.setValue(key, value)

    def sync(self) -> None:
        if self._qs is not None:
            self._qs.sync()

    def _text(self, key: str) -> str:
        value = self.get(key, "")
        return value if isinstance(value, str) else ""

    @property
    def last_port(self) -> str:
        return self._text("robot/last_port")

    @last_port.setter
    def last_port(self, port: str) -> None:
        self.set("robot/last_port", port)

    @property
    def sessions_folder(self) -> str:
        return self._text("sessions/folder")

    @sessions_folder.setter
    def sessions_folder(self, folder: str) -> None:
        self.set("sessions/folder", folder)

    @property
    def joystick_guid(self) -> str:
        return self._text("joystick/guid")

    @joystick_guid.setter
    def joystick_guid(self, guid: str) -> None:
        self.set("joystick/guid", guid)

    @property
    def operator(self) -> str:
        return self._text("session/operator")

    @operator.setter
    def operator(self, name: str) -> None:
        self.set("session/operator", name)

    def geometry(self) -> QByteArray | None:
        value = self.get("window/geometry")
        return value if isinstance(value, QByteArray) and not value.isEmpty() else None

    def window_state(self) -> QByteArray | None:
        value = self.get("window/state")
        return value if isinstance(value, QByteArray) and not value.isEmpty() else None

    def save_layout(self, geometry: QByteArray, state: QByteArray) -> None:
        self.set("window/geometry", geometry)
        self.set("window/state", state)

    def int_value(self, key: str, default: int) -> int:
        value = self.get(key, default)
        try:
            return int(value)  # type: ignore[arg-type]
        except (TypeError, ValueError):
            return default

    def text_value(self, key: str, default: str = "") -> str:
        value = self.get(key, default)
        return value if isinstance(value, str) else default
