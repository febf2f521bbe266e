"""Opening "the robot" the app is configured for: the embedded simulator, the reference
firmware (C, on a pty) or a real port."""

from __future__ import annotations

from typing import Any

from robota_gui.robot.firmware_process import FirmwareProcess, start_firmware
from robota_gui.robot.ports import FIRMWARE_PORT, SIMULATOR_PORT
from robota_gui.robot.serial_robot import SerialRobot
from robota_gui.robot.sim_link import SimulatorHandle, start_embedded_simulator


def open_robot(
    port: str = SIMULATOR_PORT,
    *,
    baudrate: int = 115200,
    timeout_s: float = 0.5,
    telemetry_hz: int = 200,
    sim_seed: int = 0,
    sim_wear_per_launch: float | None = None,
    sim_realtime: bool = True,
    sim_has_hit_sensor: bool = True,
    sim_wear_model: str | None = None,
) -> tuple[SerialRobot, SimulatorHandle | FirmwareProcess | None]:
    """A (not yet connected) SerialRobot for `port`, plus the simulator handle when `port` is
    "sim" or the firmware process when it is "firmware" (the caller closes it after
    disconnecting the robot). Same code path either way. "firmware" builds the C firmware on
    first use and raises FirmwareError (a RobotError) when it cannot."""
    sim: SimulatorHandle | FirmwareProcess | None = None
    if port == FIRMWARE_PORT:
        sim = start_firmware(
            seed=sim_seed, wear_per_launch=sim_wear_per_launch, has_hit_sensor=sim_has_hit_sensor
        )
        port = sim.url
    if port == SIMULATOR_PORT:
        model: dict[str, Any] = {} if sim_wear_model is None else {"wear_model": sim_wear_model}
        sim = start_embedded_simulator(
            seed=sim_seed,
            realtime=sim_realtime,
            wear_per_launch=sim_wear_per_launch,
            has_hit_sensor=sim_has_hit_sensor,
            **model,
        )
        port = sim.url
    robot = SerialRobot(port, baudrate=baudrate, timeout_s=timeout_s, telemetry_hz=telemetry_hz)
    return robot, sim
