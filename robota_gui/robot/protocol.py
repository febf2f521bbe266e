"""Robota protocol vocabulary: version, verbs, error codes, and pure conversions between
frames and the value types of `interface.py`. Shared by the driver and the simulator.
"""

from __future__ import annotations

import math

from robota_gui.robot.interface import JointLimits, RobotEvent, RobotIdentity, RobotState
from robota_gui.robot.wire import Frame

#: "major.minor": a host accepts any robot with the same major number.
PROTOCOL_VERSION = "1.2"
PROTOCOL_MAJOR = 1
ROBOT_MODEL = "Robota"

#: Host -> robot commands.
COMMANDS = (
    "HELLO",
    "PING",
    "HOME",
    "SET",
    "STOP",
    "LAUNCH",
    "STRIKE",
    "TRIAL",
    "RESULT",
    "ESTOP",
    "RESET",
    "STATE",
    "TELEM",
    "MAINT",
)
#: ERR codes and what they mean in words (docs/protocol.md, "Errors").
ERROR_CODES = {
    "UNKNOWN_CMD": "the robot does not know this command",
    "BAD_ARG": "a field is missing or malformed",
    "RANGE": "a value is outside the joint limits",
    "ESTOP": "the emergency stop is latched; send RESET first",
    "BUSY": "a trial or launch is already in progress",
    "NO_SESSION": "the robot (re)booted; send HELLO first",
    "VERSION": "the robot does not speak the host's protocol version",
    "UNKNOWN_TRIAL": "the robot has no record of this trial",
    "UNSUPPORTED": "this robot does not offer the capability",
    "REPEATED": "this trial id already ran since the robot booted; nothing was done",
}

#: Wire event names (EVT ev=...) to interface event kinds.
EVENT_NAMES = {
    "BOOT": "error",
    "LAUNCHED": "launched",
    "STRIKE_STARTED": "strike_started",
    "HIT": "hit",
    "MISS": "miss",
    "TRIAL_DONE": "trial_done",
    "ESTOP": "estop",
    "ESTOP_RESET": "estop_reset",
    "WATCHDOG": "watchdog",
}

LAUNCH_ARM_STATES = ("idle", "launching", "returning")
STRIKE_ARM_STATES = ("idle", "tracking", "striking", "stopped")


def limits_fields(limits: JointLimits) -> dict[str, str]:
    return {
        "v": f"{limits.speed_min:.3f}:{limits.speed_max:.3f}",
        "t1": f"{limits.theta1_min_deg:.2f}:{limits.theta1_max_deg:.2f}",
        "t2": f"{limits.theta2_min_deg:.2f}:{limits.theta2_max_deg:.2f}",
        "dtmax": f"{limits.delay_max_ms:.0f}",
    }


def _range(text: str | None) -> tuple[float, float]:
    if text is None:
        raise ValueError("missing range")
    lo, _, hi = text.partition(":")
    low, high = float(lo), float(hi)
    if not (math.isfinite(low) and math.isfinite(high) and low <= high):
        raise ValueError(f"bad range {text}")
    return low, high


def identity_from_frame(frame: Frame) -> RobotIdentity:
    """The HELLO acknowledgement to a RobotIdentity; raises ValueError on a malformed one."""
    v = _range(frame.get("v"))
    t1 = _range(frame.get("t1"))
    t2 = _range(frame.get("t2"))
    caps = set((frame.get("caps") or "").split(","))
    return RobotIdentity(
        model=frame.get("model") or "",
        serial_number=frame.get("serial") or "",
        firmware_version=frame.get("fw") or "",
        protocol_version=frame.get("proto") or "",
        limits=JointLimits(
            speed_min=v[0],
            speed_max=v[1],
            theta1_min_deg=t1[0],
            theta1_max_deg=t1[1],
            theta2_min_deg=t2[0],
            theta2_max_deg=t2[1],
            delay_max_ms=float(frame.get("dtmax") or "nan"),
        ),
        has_hit_sensor="hit_sensor" in caps,
        watchdog_ms=int(frame.get("wdog") or "0"),
        max_telemetry_hz=int(frame.get("telmax") or "0"),
    )


def capabilities(frame: Frame) -> frozenset[str]:
    return frozenset(c for c in (frame.get("caps") or "").split(",") if c)


def _opt_float(text: str | None) -> float | None:
    if text is None or text == "-":
        return None
    value = float(text)
    return value if math.isfinite(value) else None


def state_from_frame(frame: Frame, t_host_s: float) -> RobotState:
    """A TEL frame (or a STATE acknowledgement) to a RobotState; ValueError if malformed."""
    launch_arm = frame.get("la") or ""
    strike_arm = frame.get("sa") or ""
    if launch_arm not in LAUNCH_ARM_STATES or strike_arm not in STRIKE_ARM_STATES:
        raise ValueError("unknown arm state")
    t = frame.get("t")
    t1 = frame.get("t1")
    t2 = frame.get("t2")
    if t is None or t1 is None or t2 is None:
        raise ValueError("missing field")
    return RobotState(
        t_robot_ms=float(t),
        t_host_s=t_host_s,
        theta1_deg=float(t1),
        theta2_deg=float(t2),
        launch_arm=launch_arm,
        strike_arm=strike_arm,
        is_estopped=frame.get("es") == "1",
        trial_active=frame.get("tr") == "1",
        ball_x_m=_opt_float(frame.get("bx")),
        ball_y_m=_opt_float(frame.get("by")),
    )


_NUMERIC_EVENT_FIELDS = {
    "v": "speed",
    "veff": "effective_speed",
    "t1": "theta1_deg",
    "t2": "theta2_deg",
    "dt": "delay_ms",
    "tl": "t_launch_ms",
    "ts": "t_strike_ms",
}


def event_from_frame(frame: Frame, t_host_s: float) -> RobotEvent:
    """An EVT frame to a RobotEvent; the wire name is kept in data["wire"]."""
    name = frame.get("ev") or ""
    kind = EVENT_NAMES.get(name, "error")
    data: dict[str, object] = {"wire": name}
    for key, value in frame.fields:
        if key in ("ev", "t", "id"):
            continue
        if key in _NUMERIC_EVENT_FIELDS:
            parsed = _opt_float(value)
            data[_NUMERIC_EVENT_FIELDS[key]] = parsed if parsed is not None else math.nan
        elif key == "why":
            data["reason"] = value.replace("_", " ")
        else:
            data[key] = value
    if name == "BOOT":
        data["message"] = "the robot rebooted"
    trial = frame.get("id")
    t = frame.get("t")
    return RobotEvent(
        kind=kind,
        t_robot_ms=float(t) if t is not None else None,
        t_host_s=t_host_s,
        trial_id=int(trial) if trial is not None and trial.isdigit() and trial != "0" else None,
        data=data,
    )
