"""Owns the robot link: `Robot` protocol, wire format, `SerialRobot`, the simulated Robota.
May import nothing of ours, only pyserial (docs/architecture.md, Package map).
"""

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
    "SerialRobot",
    "SimFaults",
    "SimulatorHandle",
    "TrialResult",
    "list_ports",
    "open_robot",
    "start_embedded_simulator",
]


def __getattr__(name: str):
    # Lazy: importing the interface must not pull in pyserial (cheap `commands` imports).
    if name == "SerialRobot":
        from robota_gui.robot.serial_robot import SerialRobot

        return SerialRobot
    if name in ("SimFaults", "SimulatorHandle", "start_embedded_simulator"):
        from robota_gui.robot import sim_link

        return getattr(sim_link, name)
    if name == "list_ports":
        from robota_gui.robot.ports import list_ports

        return list_ports
    if name == "open_robot":
        from robota_gui.robot.connect import open_robot

        return open_robot
    raise AttributeError(name)
