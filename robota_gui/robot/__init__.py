"""The robot link: `Robot` protocol, wire format, `SerialRobot` driver and the simulated Robota."""

from robota_gui.robot.interface import (
    JointLimits,
    LinkStats,
    Robot,
    RobotError,
    RobotEvent,
    RobotIdentity,
    RobotState,
    TrialResult,
)

__all__ = [
    "JointLimits",
    "LinkStats",
    "Robot",
    "RobotError",
    "RobotEvent",
    "RobotIdentity",
    "RobotState",
    "TrialResult",
]
