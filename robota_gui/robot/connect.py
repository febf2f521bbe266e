"""Opening "the robot" the app is configured for: the embedded simulator or a real port."""

from __future__ import annotations

from robota_gui.robot.ports import SIMULATOR_PORT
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
) -> tuple[SerialRobot, SimulatorHandle | None]:
    """A (not yet connected) SerialRobot for `port`, plus the simulator handle when `port` is
    "sim" (the caller closes it after disconnecting the robot). Same code path either way."""
    sim = None
    if port == SIMULATOR_PORT:
        sim = start_embedded_simulator(
            seed=sim_seed,
            realtime=sim_realtime,
            wear_per_launch=sim_wear_per_launch,
            has_hit_sensor=sim_has_hit_sensor,
        )
        port = sim.url
    robot = SerialRobot(port, baudrate=baudrate, timeout_s=timeout_s, telemetry_hz=telemetry_hz)
    return robot, sim
