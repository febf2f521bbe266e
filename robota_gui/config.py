"""Configuration: one frozen dataclass per area, loaded from TOML (defaults in resources/)."""

from __future__ import annotations

import tomllib
from dataclasses import asdict, dataclass, field, fields, replace
from pathlib import Path
from typing import Any

DEFAULT_CONFIG_PATH = Path(__file__).resolve().parent.parent / "resources" / "default_config.toml"


@dataclass(frozen=True)
class RobotConfig:
    port: str = "sim"
    baudrate: int = 115200
    telemetry_hz: int = 200
    command_timeout_s: float = 0.5
    sim_seed: int = 0
    sim_wear_per_launch: float = 0.0
    sim_realtime: bool = True
    sim_has_hit_sensor: bool = True


@dataclass(frozen=True)
class SessionsConfig:
    root: str = "sessions"

    @property
    def root_path(self) -> Path:
        return Path(self.root).expanduser().resolve()


@dataclass(frozen=True)
class TeleopConfig:
    trial_quota: int = 20
    control_hz: int = 200
    input_timeout_ms: int = 100


@dataclass(frozen=True)
class Config:
    robot: RobotConfig = field(default_factory=RobotConfig)
    sessions: SessionsConfig = field(default_factory=SessionsConfig)
    teleop: TeleopConfig = field(default_factory=TeleopConfig)

    def as_dict(self) -> dict[str, dict[str, Any]]:
        """The effective configuration, for session metadata."""
        return asdict(self)


class ConfigError(ValueError):
    """A configuration file that cannot be used, explained in words."""


def _section(cls: type, data: dict[str, Any], name: str) -> Any:
    known = {f.name: f for f in fields(cls)}
    unknown = set(data) - set(known)
    if unknown:
        raise ConfigError(f"[{name}] has unknown setting(s): {', '.join(sorted(unknown))}")
    base = cls()
    values = {}
    for key, value in data.items():
        expected = type(getattr(base, key))
        if expected is float and isinstance(value, int) and not isinstance(value, bool):
            value = float(value)
        if not isinstance(value, expected) or (expected is int and isinstance(value, bool)):
            raise ConfigError(
                f"[{name}] {key} must be a {expected.__name__}, not {type(value).__name__}"
            )
        values[key] = value
    return replace(base, **values)


def load_config(path: str | Path | None = None) -> Config:
    """Read the defaults, then `path` on top of them. Raises ConfigError with a clear message."""
    merged: dict[str, dict[str, Any]] = {}
    for p in [DEFAULT_CONFIG_PATH, *([Path(path)] if path else [])]:
        try:
            data = tomllib.loads(Path(p).read_text(encoding="utf-8"))
        except FileNotFoundError:
            if p == DEFAULT_CONFIG_PATH:
                continue
            raise ConfigError(f"Configuration file not found: {p}") from None
        except tomllib.TOMLDecodeError as exc:
            raise ConfigError(f"{p} is not valid TOML: {exc}") from None
        for section, values in data.items():
            if not isinstance(values, dict):
                raise ConfigError(f"{p}: '{section}' must be a [section]")
            merged.setdefault(section, {}).update(values)
    sections = {"robot": RobotConfig, "sessions": SessionsConfig, "teleop": TeleopConfig}
    unknown = set(merged) - set(sections)
    if unknown:
        raise ConfigError(f"Unknown configuration section(s): {', '.join(sorted(unknown))}")
    return Config(**{k: _section(cls, merged.get(k, {}), k) for k, cls in sections.items()})
