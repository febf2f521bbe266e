"""`RobotConnection`: the app's one robot slot. It opens the configured port (or the built-in
simulator), keeps subscribers across reconnects and port changes, and closes everything it made.
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Callable
from typing import Any

from robota_gui.robot.interface import RobotError, RobotEvent, RobotIdentity
from robota_gui.robot.ports import SIMULATOR_PORT

log = logging.getLogger(__name__)

#: Robot events worth a line in the log (the operator's record of what the robot did), with
#: their level; a trial's own events are in its row, and a cut link is logged by the link.
_LOGGED_EVENTS = {
    "estop": logging.WARNING,
    "estop_reset": logging.INFO,
    "watchdog": logging.WARNING,
    "link_restored": logging.INFO,
    "error": logging.WARNING,
}


class RobotConnection:
    """Thread-safe. `connect()` blocks (handshake): the GUI calls it from a worker thread.

    `robot` is None while disconnected; callers read it once and use that object, so a
    concurrent port change cannot swap the robot under a command in flight.
    """

    def __init__(
        self,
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
    ) -> None:
        self.port = port
        self._options: dict[str, Any] = dict(
            baudrate=baudrate,
            timeout_s=timeout_s,
            telemetry_hz=telemetry_hz,
            sim_seed=sim_seed,
            sim_wear_per_launch=sim_wear_per_launch,
            sim_realtime=sim_realtime,
            sim_has_hit_sensor=sim_has_hit_sensor,
            sim_wear_model=sim_wear_model,
        )
        self._lock = threading.RLock()
        self._robot: Any = None
        self._sim: Any = None
        self._unsubscribe: Callable[[], None] | None = None
        self._subscribers: list[Callable[[RobotEvent], None]] = []

    @property
    def robot(self):  # -> SerialRobot | None
        return self._robot

    @property
    def simulator(self):  # -> SimulatorHandle | None: the built-in simulator, when in use
        return self._sim

    @property
    def is_connected(self) -> bool:
        robot = self._robot
        return robot is not None and robot.is_connected

    def connect(self, port: str | None = None) -> RobotIdentity:
        """(Re)open `port` (default: the current one) and handshake. Raises RobotError."""
        from robota_gui.robot.connect import open_robot

        with self._lock:
            if port is not None and port != self.port:
                self.disconnect()
                self.port = port
            if self._robot is not None:
                return self._robot.connect()
            try:
                robot, sim = open_robot(self.port, **self._options)
            except RobotError as exc:
                log.warning("could not connect to %s: %s", self.port, exc.message)
                raise
            try:
                identity = robot.connect()
            except RobotError as exc:
                robot.disconnect()
                if sim is not None:
                    sim.close()
                log.warning("could not connect to %s: %s", self.port, exc.message)
                raise
            self._robot, self._sim = robot, sim
            self._unsubscribe = robot.subscribe(self._deliver)
            log.info(
                "connected to %s %s on %s (firmware %s, protocol %s)",
                identity.model,
                identity.serial_number,
                self.port,
                identity.firmware_version,
                identity.protocol_version,
            )
            return identity

    def disconnect(self) -> None:
        with self._lock:
            robot, sim = self._robot, self._sim
            self._robot = self._sim = None
            if self._unsubscribe is not None:
                self._unsubscribe()
                self._unsubscribe = None
        if robot is not None:
            robot.disconnect()
            log.info("disconnected from %s", self.port)
        if sim is not None:
            sim.close()

    close = disconnect

    def subscribe(self, callback: Callable[[RobotEvent], None]) -> Callable[[], None]:
        """Events of whichever robot is connected, now and after reconnects (reader thread)."""
        with self._lock:
            self._subscribers.append(callback)

        def unsubscribe() -> None:
            with self._lock:
                if callback in self._subscribers:
                    self._subscribers.remove(callback)

        return unsubscribe

    def _deliver(self, event: RobotEvent) -> None:
        level = _LOGGED_EVENTS.get(event.kind)
        if level is not None:
            words = event.data.get("message") or event.data.get("why")
            detail = f" ({words})" if words else ""
            log.log(level, "robot on %s: %s%s", self.port, event.kind, detail)
        with self._lock:
            subscribers = list(self._subscribers)
        for callback in subscribers:
            callback(event)
