"""`RobotWatcher`: connects, disconnects and lists ports off the GUI thread and publishes an
immutable `LinkSnapshot` the device bar pulls on its timer (no Qt objects cross threads)."""

from __future__ import annotations

import threading
import time
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass

from robota_gui.robot.connection import RobotConnection
from robota_gui.robot.interface import RobotError, RobotEvent, RobotIdentity
from robota_gui.robot.ports import PortInfo, list_ports


@dataclass(frozen=True)
class LinkSnapshot:
    """The robot link as the operator sees it. `light`: "green", "amber", "red" or "grey"."""

    port: str
    phase: str  # "disconnected" | "connecting" | "connected" | "lost" | "failed"
    light: str
    words: str
    identity: RobotIdentity | None
    round_trip_ms: float | None
    telemetry_hz: float
    error: str


class RobotWatcher:
    """Owns no device: works on the app's `RobotConnection`. Thread-safe."""

    def __init__(self, connection: RobotConnection) -> None:
        self.connection = connection
        self._pool = ThreadPoolExecutor(1, thread_name_prefix="robot-connect")
        self._lock = threading.Lock()
        self._phase = "disconnected"
        self._error = ""
        self._ports: tuple[PortInfo, ...] = ()
        self._is_lost = False
        self._unsubscribe = connection.subscribe(self._on_event)

    def _on_event(self, event: RobotEvent) -> None:
        if event.kind == "link_lost":
            with self._lock:
                self._is_lost = True
                self._error = str(event.data.get("message") or "the link was lost")
        elif event.kind == "link_restored":
            with self._lock:
                self._is_lost = False
                self._error = ""

    def connect(self, port: str | None = None) -> Future[RobotIdentity | None]:
        """Open `port` (None: the current one) in the background."""
        with self._lock:
            self._phase = "connecting"
            self._error = ""

        def do() -> RobotIdentity | None:
            try:
                identity = self.connection.connect(port)
            except RobotError as exc:
                with self._lock:
                    self._phase, self._error = "failed", exc.message
                return None
            except Exception as exc:  # an unexpected driver problem is still words, not a crash
                with self._lock:
                    self._phase, self._error = "failed", f"Could not connect: {exc}"
                return None
            with self._lock:
                self._phase, self._is_lost = "connected", False
            return identity

        return self._pool.submit(do)

    def disconnect(self) -> Future[None]:
        def do() -> None:
            self.connection.disconnect()
            with self._lock:
                self._phase, self._error, self._is_lost = "disconnected", "", False

        return self._pool.submit(do)

    def refresh_ports(self) -> Future[tuple[PortInfo, ...]]:
        def do() -> tuple[PortInfo, ...]:
            ports = tuple(list_ports())
            with self._lock:
                self._ports = ports
            return ports

        return self._pool.submit(do)

    @property
    def ports(self) -> tuple[PortInfo, ...]:
        with self._lock:
            return self._ports

    def snapshot(self) -> LinkSnapshot:
        conn = self.connection
        robot = conn.robot
        with self._lock:
            phase, error, lost = self._phase, self._error, self._is_lost
        rtt, hz = None, 0.0
        if robot is not None:
            try:
                stats = robot.stats()
                rtt, hz = stats.round_trip_ms, stats.telemetry_hz
                if stats.last_error and phase == "connected" and not robot.is_connected:
                    error = stats.last_error
            except Exception:  # stats must never break the display
                pass
        restarting = False
        if phase == "connected" and robot is None:
            # The robot went with its control core (it died): the new core is being connected
            # back, or could not be. Never "connected" while the core has no robot.
            if getattr(conn, "is_reconnecting", False):
                phase = "connecting"
                restarting = True
            else:
                phase = "failed"
                error = getattr(conn, "reconnect_error", "") or "The robot is not connected."
        if phase == "connected" and robot is not None and not robot.is_connected:
            phase, lost = "lost", True
        if phase == "connected" and lost:
            phase = "lost"
        identity = robot.identity if robot is not None else None
        if phase == "connected":
            light = "green"
            names = {"sim": "built-in simulator", "firmware": "reference firmware (C)"}
            name = names.get(conn.port, conn.port)
            words = f"Connected to {identity.serial_number if identity else '?'} on {name}"
        elif phase == "connecting":
            light, words = "amber", f"Connecting to {conn.port}..."
            if restarting:
                words = f"The control core restarted: reconnecting to {conn.port}..."
        elif phase == "lost":
            light, words = "red", "Link lost: reconnecting..."
        elif phase == "failed":
            light, words = "red", "Not connected"
        else:
            light, words = "grey", "Disconnected"
        return LinkSnapshot(conn.port, phase, light, words, identity, rtt, hz, error)

    def close(self) -> None:
        self._unsubscribe()
        self._pool.shutdown(wait=True, cancel_futures=True)


def wait_idle(watcher: RobotWatcher, timeout_s: float = 5.0) -> None:
    """Block until queued connect/disconnect work is done (tests, shutdown)."""
    done = watcher._pool.submit(lambda: None)
    done.result(timeout=timeout_s)
    time.sleep(0)
