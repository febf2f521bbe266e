"""Configuration: one frozen dataclass per area, loaded from TOML, every value range-checked.

The defaults ship inside the package (`robota_gui/default_config.toml`, read with
importlib.resources, so a wheel install has them too); a file given with --config goes on top.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import asdict, dataclass, field, fields, replace
from importlib import resources
from pathlib import Path
from typing import Any

#: The package's defaults, as shipped (the one copy; copy it to make your own).
DEFAULT_CONFIG_NAME = "default_config.toml"


def _limits(low: float, high: float, unit: str = "") -> dict[str, Any]:
    return {"range": (low, high), "unit": unit}


@dataclass(frozen=True)
class RobotConfig:
    port: str = "sim"
    baudrate: int = field(default=115200, metadata=_limits(300, 4_000_000, "baud"))
    # Below 1 Hz telemetry is as good as off (the stall and wear checks need it).
    telemetry_hz: int = field(default=200, metadata=_limits(1, 1000, "Hz"))
    command_timeout_s: float = field(default=0.5, metadata=_limits(0.01, 30.0, "s"))
    sim_seed: int = field(default=0, metadata=_limits(0, 2**32 - 1))  # numpy seed range
    # The simulator's wear saturates at half the launch speed (physics.MAX_WEAR).
    sim_wear_per_launch: float = field(default=0.0, metadata=_limits(0.0, 0.5))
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
    trial_quota: int = field(default=20, metadata=_limits(1, 10_000, "trials"))
    control_hz: int = field(default=200, metadata=_limits(20, 2000, "Hz"))  # TeleopSettings'
    # Past a second the stale-input stop no longer protects anyone (the arm moves on old input).
    input_timeout_ms: int = field(default=100, metadata=_limits(10, 1000, "ms"))
    # A ball in flight survives an input gap this long (the arm is held meanwhile); five times
    # the window stalls a loaded machine shows (docs/data-format.md, "Input loss").
    input_loss_abort_ms: int = field(default=1000, metadata=_limits(100, 10_000, "ms"))
    # A lapse of the keyboard's heartbeat up to this long is the window's stall: it holds the
    # arm, never stops a swing or gives a ball up (0: every lapse is a lost input).
    stall_allowance_ms: int = field(default=500, metadata=_limits(0, 5000, "ms"))


@dataclass(frozen=True)
class Config:
    robot: RobotConfig = field(default_factory=RobotConfig)
    sessions: SessionsConfig = field(default_factory=SessionsConfig)
    teleop: TeleopConfig = field(default_factory=TeleopConfig)

    def as_dict(self) -> dict[str, dict[str, Any]]:
        """The effective configuration, for session metadata."""
        return asdict(self)


SECTIONS: dict[str, type] = {
    "robot": RobotConfig,
    "sessions": SessionsConfig,
    "teleop": TeleopConfig,
}


class ConfigError(ValueError):
    """A configuration file that cannot be used, explained in words."""


def _check_value(cls: type, key: str, value: Any, where: str) -> Any:
    """`value` as the field's type, or ConfigError naming the file, key, value and range."""
    spec = next(f for f in fields(cls) if f.name == key)
    expected = type(getattr(cls(), key))
    if expected is float and isinstance(value, int) and not isinstance(value, bool):
        value = float(value)
    if not isinstance(value, expected) or (expected is int and isinstance(value, bool)):
        raise ConfigError(f"{where} = {value!r}: must be a {expected.__name__}")
    if expected is float and not math.isfinite(value):
        raise ConfigError(f"{where} = {value!r}: must be a finite number")
    if expected is str and not value.strip():
        raise ConfigError(f"{where} is empty")
    limits = spec.metadata.get("range")
    if limits is not None and not limits[0] <= value <= limits[1]:
        unit = spec.metadata.get("unit", "")
        raise ConfigError(
            f"{where} = {value!r} is out of range: allowed {limits[0]} to {limits[1]}"
            + (f" {unit}" if unit else "")
        )
    return value


def _read_toml(path: Path, text: str | None = None) -> dict[str, Any]:
    try:
        if text is None:
            text = path.read_bytes().decode("utf-8")
        return tomllib.loads(text)
    except FileNotFoundError:
        raise ConfigError(f"configuration file not found: {path}") from None
    except IsADirectoryError:
        raise ConfigError(f"{path} is a folder, not a configuration file") from None
    except OSError as exc:
        raise ConfigError(f"cannot read {path}: {exc.strerror or exc}") from None
    except UnicodeDecodeError as exc:
        raise ConfigError(
            f"{path} is not UTF-8 text (byte {exc.start}); save it as UTF-8"
        ) from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path} is not valid TOML: {exc}") from None


def default_config_text() -> str:
    """The shipped defaults file, as text (also what to copy to start a file of your own)."""
    return resources.files("robota_gui").joinpath(DEFAULT_CONFIG_NAME).read_text(encoding="utf-8")


def load_config_reporting(path: str | Path | None = None) -> tuple[Config, list[str]]:
    """Like `load_config`, but unknown sections and settings are returned as notes (and
    ignored) instead of refused: the window opens and shows them. Bad values still raise."""
    sources: list[tuple[str, dict[str, Any]]] = [
        (
            f"{DEFAULT_CONFIG_NAME} (shipped)",
            _read_toml(Path(DEFAULT_CONFIG_NAME), default_config_text()),
        )
    ]
    if path:
        sources.append((str(path), _read_toml(Path(path))))
    notes: list[str] = []
    values: dict[str, dict[str, Any]] = {name: {} for name in SECTIONS}
    for origin, data in sources:
        for section, table in data.items():
            if section not in SECTIONS:
                notes.append(f"{origin}: unknown section [{section}] (ignored)")
                continue
            if not isinstance(table, dict):
                raise ConfigError(f"{origin}: '{section}' must be a [section]")
            known = {f.name for f in fields(SECTIONS[section])}
            for key, value in table.items():
                if key not in known:
                    notes.append(
                        f"{origin}: [{section}] has an unknown setting '{key}' (ignored; known: "
                        f"{', '.join(sorted(known))})"
                    )
                    continue
                where = f"{origin}: [{section}] {key}"
                values[section][key] = _check_value(SECTIONS[section], key, value, where)
    config = Config(**{name: replace(cls(), **values[name]) for name, cls in SECTIONS.items()})
    return config, notes


def load_config(path: str | Path | None = None) -> Config:
    """Read the shipped defaults, then `path` on top of them. Raises ConfigError with a clear
    message (file, key, value and allowed range) for anything it cannot use."""
    config, notes = load_config_reporting(path)
    if notes:
        raise ConfigError("; ".join(notes))
    return config
