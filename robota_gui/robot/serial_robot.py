"""`SerialRobot`: the host-side driver for a Robota (real or simulated) over pyserial.

This file is its public API: connect and disconnect, state, commands and scripted trials. The
work is done by the parts below it, one job a module, each a base class of the next:

- `port_io.py`: opening the port and reading all the OS holds (plain functions);
- `link_state.py` (`LinkState`): the fields every part shares, writing a frame, dropping the
  link, delivering events;
- `link_requests.py` (`LinkRequests`): commands and their replies, retries, BUSY resends;
- `link_thread.py` (`LinkThread`): the handshake; the thread that reads, dispatches replies
  and events, sends the heartbeat and reconnects with backoff;
- `trial_runner.py` (`TrialRunner`): running scripted trials and reconciling cut ones;
- `trial_results.py`: what the robot reported of a trial, as a `TrialResult`.

They are base classes, not separate objects, because they share one set of fields under one
lock, on the caller's thread and the link thread at once; each uses only the layers below it.

What the record of a trial says is what the robot reported (docs/protocol.md sections 4-6):
the trial id is its idempotency key, a trial whose LAUNCHED or ACK was seen is launched
whatever happens next, and no timeout or retry is decided before everything the OS holds
has been read and dispatched.
"""

from __future__ import annotations

import logging
import math
import statistics
import threading
from collections.abc import Callable

from robota_gui.robot.interface import (
    JointLimits,
    LinkStats,
    RobotError,
    RobotEvent,
    RobotIdentity,
    RobotState,
    TrialResult,
)
from robota_gui.robot.link_requests import ESTOP_WORDS
from robota_gui.robot.link_state import host_now
from robota_gui.robot.link_thread import N_HELLO_TRIES
from robota_gui.robot.port_io import is_uart, open_error
from robota_gui.robot.protocol import state_from_frame
from robota_gui.robot.trial_results import TrialWait, finite, nan_or, not_started, opt_num
from robota_gui.robot.trial_runner import TrialRunner
from robota_gui.robot.wire import Frame

#: What others import from here (some of it lives in the modules named above).
__all__ = [
    "ESTOP_WORDS",
    "KEEPALIVE_MS",
    "N_HELLO_TRIES",
    "SerialRobot",
    "is_uart",
    "open_error",
]

_log = logging.getLogger(__name__)
#: Keep-alive after this much silence. The protocol allows up to 100 ms; half of it leaves a
#: 250 ms robot watchdog 200 ms of host stall (a busy machine) instead of 150.
KEEPALIVE_MS = 50.0


class SerialRobot(TrialRunner):
    """A Robota on a serial port or any pyserial URL (`/dev/ttyUSB0`, `COM3`,
    `socket://host:port`, the pty path of the built-in simulator). Implements `Robot`."""

    def __init__(
        self,
        url: str,
        baudrate: int = 115200,
        timeout_s: float = 0.5,
        reconnect: bool = True,
        *,
        telemetry_hz: int = 200,
        heartbeat_ms: float = KEEPALIVE_MS,
        n_retries: int = 2,
        link_silence_s: float = 1.0,
    ) -> None:
        self.url = url
        self.baudrate = baudrate
        self.timeout_s = timeout_s
        self.reconnect = reconnect
        self.telemetry_hz = telemetry_hz
        self.heartbeat_s = heartbeat_ms / 1000.0
        self.n_retries = n_retries
        self.link_silence_s = link_silence_s
        super().__init__()
        #: Called with the speed just before a teleoperated LAUNCH goes out (a control core
        #: notes it where a kill cannot lose it: that launch has no id to ask the robot about).
        self.before_launch: Callable[[float], None] | None = None

    # ----- connection

    @property
    def identity(self) -> RobotIdentity | None:
        return self._identity

    @property
    def is_connected(self) -> bool:
        return self._is_connected

    def connect(self) -> RobotIdentity:
        if self._running:
            if self._identity is None:
                raise RobotError("link_lost", f"{self.url}: reconnecting, not ready yet")
            return self._identity
        ser = self._open()
        try:
            identity = self._handshake(ser)
        except RobotError:
            ser.close()
            raise
        self._attach(ser, identity)
        self._event_t_ms = self._hello_t_ms if self._hello_t_ms is not None else -math.inf
        self._running = True
        self._thread = threading.Thread(target=self._link_loop, name="robota-link", daemon=True)
        self._thread.start()
        hz = self._telemetry_request_hz()
        if hz:
            try:
                self._apply_telemetry_rate(hz)
            except RobotError as exc:
                # Telemetry is optional (section 7): carry on without it, and say so.
                _log.warning("%s: no telemetry (%s)", self.url, exc.message)
                self._last_error = f"no telemetry: {exc.message}"
        self._ask_latch()
        return identity

    def disconnect(self) -> None:
        self._running = False
        thread = self._thread
        if thread is not None and thread is not threading.current_thread():
            thread.join(timeout=2.0)
        self._thread = None
        self._drop_link("disconnected by the host", emit=False)

    def __enter__(self) -> SerialRobot:
        self.connect()
        return self

    def __exit__(self, *exc: object) -> None:
        self.disconnect()

    # ----- events

    def subscribe(self, callback: Callable[[RobotEvent], None]) -> Callable[[], None]:
        with self._lock:
            self._subscribers.append(callback)

        def unsubscribe() -> None:
            with self._lock:
                if callback in self._subscribers:
                    self._subscribers.remove(callback)

        return unsubscribe

    # ----- state

    def latest_state(self) -> RobotState | None:
        """Newest state: the last TEL (decoded on first use) or STATE reply, whichever is
        newer. A malformed TEL is skipped (the previous state stays)."""
        entry = self._latest_tel
        cached = self._latest_state
        if entry is None or (cached is not None and cached.t_host_s >= entry[1]):
            return cached
        try:
            state = state_from_frame(*entry)
        except ValueError:
            return cached
        if self._latest_tel is entry:
            self._latest_state = state
        return state

    def recent_states(self, after_t_robot_ms: float | None = None) -> list[RobotState]:
        """Every telemetry sample received (the last N_HISTORY), oldest first, optionally only
        those stamped after `after_t_robot_ms`: for recording without missing any, where
        polling `latest_state` at the control rate would skip some."""
        entries = list(self._history)  # one C call: safe against the link thread's appends
        if after_t_robot_ms is not None:
            # Newest first until the stamp is reached: only those are decoded.
            start = len(entries)
            while start > 0 and _stamp(entries[start - 1][0]) > after_t_robot_ms:
                start -= 1
            entries = entries[start:]
        states = []
        for frame, t_host in entries:
            try:
                states.append(state_from_frame(frame, t_host))
            except ValueError:
                continue  # a malformed TEL: not a sample
        return states

    def query_state(self) -> RobotState:
        frame = self._request("STATE", {})
        state = state_from_frame(frame, host_now())
        self._latest_state = state
        return state

    def set_telemetry_rate(self, hz: int) -> int:
        """Ask for `hz` samples/s (kept as the wanted rate across reconnects); returns the rate
        applied, which the robot's `telmax` and a UART's bandwidth may lower (section 6). A
        robot without `telemetry` in its caps is never sent TELEM: the rate is 0."""
        self.telemetry_hz = max(int(hz), 0)
        if "telemetry" not in self._caps:
            return 0
        return self._apply_telemetry_rate(self._telemetry_request_hz() if hz else 0)

    def _apply_telemetry_rate(self, hz: int) -> int:
        frame = self._request("TELEM", {"hz": int(hz)})
        try:
            return int(frame.get("hz") or "0")
        except ValueError:
            return 0

    def stats(self) -> LinkStats:
        now = host_now()
        times = list(self._tel_times)
        recent = [t for t in times if now - t <= 1.0]
        hz = float(len(recent))
        if len(times) == self._tel_times.maxlen and recent and recent[0] == times[0]:
            # Faster than the window holds: the rate over the span it covers.
            hz = (len(recent) - 1) / max(now - recent[0], 1e-6)
        with self._lock:
            rtt = statistics.median(self._rtts_ms) if self._rtts_ms else None
            return LinkStats(
                round_trip_ms=rtt,
                telemetry_hz=hz,
                n_bad_frames=self._n_bad_frames_before + self._parser.n_bad_frames,
                n_timeouts=self._n_timeouts,
                last_error=self._last_error,
                n_telemetry=self._n_telemetry,
                n_unsolicited_lost=self._n_lost,
                n_reconnects=self._n_reconnects,
            )

    # ----- commands

    def _limits(self) -> JointLimits:
        if self._identity is None:
            raise RobotError("link_lost", self._not_connected_words())
        return self._identity.limits

    def home(self) -> None:
        self._request("HOME", {})

    def stream_setpoint(self, theta1_deg: float, theta2_deg: float) -> tuple[float, float]:
        lim = self._limits()
        _, t1, t2 = lim.clamp(lim.speed_min, finite(theta1_deg), finite(theta2_deg))
        t1, t2 = round(t1, 3), round(t2, 3)
        # Streamed at the control rate: never wait; a refusal arrives as an "error" event.
        self._send_nowait("SET", {"t1": t1, "t2": t2})
        return t1, t2

    def stop_motion(self) -> None:
        self._request("STOP", {})

    def launch(self, speed: float) -> float:
        lim = self._limits()
        v = round(lim.clamp(finite(speed), 0.0, 0.0)[0], 3)
        hook = self.before_launch
        if hook is not None and not self._is_estop_latched:  # latched: nothing goes out
            try:
                hook(v)
            except Exception:  # a note that failed must not cost the launch
                _log.exception("%s: the launch note failed", self.url)
        self._request("LAUNCH", {"v": v})
        return v

    def start_strike(self, theta1_deg: float, theta2_deg: float) -> tuple[float, float]:
        lim = self._limits()
        _, t1, t2 = lim.clamp(lim.speed_min, finite(theta1_deg), finite(theta2_deg))
        t1, t2 = round(t1, 3), round(t2, 3)
        self._request("STRIKE", {"t1": t1, "t2": t2})
        return t1, t2

    def emergency_stop(self) -> None:
        self._request("ESTOP", {}, n_retries=max(self.n_retries, 3))

    def reset_stop(self) -> None:
        """RESET goes out whatever the host thinks of the latch (section 8)."""
        n_estops = self._n_estop_events
        self._request("RESET", {})
        # EVT ESTOP_RESET came before this ACK when it was latched; a button still held would
        # have latched it again (a new EVT ESTOP). Neither: it is not latched now.
        if self._n_estop_events == n_estops:
            self._set_estop_latched(False, "RESET acknowledged")

    @property
    def is_estop_latched(self) -> bool:
        """The e-stop is latched, as the robot last said: motion commands are not sent."""
        return self._is_estop_latched

    def maintenance(self) -> None:
        """Simulated robot only: re-tighten the catapult (resets wear)."""
        if "maintenance" not in self._caps:
            raise RobotError("rejected", "This robot has no remote maintenance.")
        self._request("MAINT", {})

    # ----- scripted trials (trial_runner.py runs and reconciles them)

    def run_trial(
        self,
        speed: float,
        delay_ms: float,
        theta1_deg: float,
        theta2_deg: float,
        timeout_s: float = 5.0,
    ) -> TrialResult:
        """A scripted trial: TRIAL, timed by the robot; without `trial` in the robot's caps,
        LAUNCH (with the id) and a STRIKE sent by the host `delay_ms` later, whose ΔT the
        robot measures. Never raises, never launches twice for one id."""
        with self._lock:
            self._trial_id += 1
            trial_id = self._trial_id
        try:
            lim = self._limits()
            v, t1, t2 = lim.clamp(finite(speed), finite(theta1_deg), finite(theta2_deg))
            dt = min(max(finite(delay_ms), 0.0), lim.delay_max_ms)
        except (RobotError, ValueError) as exc:
            reason = exc.message if isinstance(exc, RobotError) else str(exc)
            v, dt, t1, t2 = (nan_or(x) for x in (speed, delay_ms, theta1_deg, theta2_deg))
            return not_started(TrialWait(trial_id, v, dt, t1, t2), reason, "")
        wait = TrialWait(trial_id, round(v, 3), round(dt, 3), round(t1, 3), round(t2, 3))
        if self._is_estop_latched:
            # Section 8: nothing goes on the wire; nothing happened, so no record either.
            return not_started(wait, ESTOP_WORDS, "ESTOP")
        with self._lock:
            self._trials[trial_id] = wait
        try:
            if "trial" in self._caps:
                return self._run_trial(wait, timeout_s)
            return self._run_launch_strike(wait, timeout_s)
        finally:
            with self._lock:
                self._trials.pop(trial_id, None)

    @property
    def next_trial_id(self) -> int:
        """The id the next `run_trial` sends (a control core announces it to its window
        before the trial goes out, so that a core that dies mid-trial leaves the id behind)."""
        with self._lock:
            return self._trial_id + 1

    def reconcile_trial(
        self,
        trial_id: int,
        speed: float,
        delay_ms: float,
        theta1_deg: float,
        theta2_deg: float,
        timeout_s: float = 5.0,
        *,
        seen_robot_ms: float | None = None,
    ) -> TrialResult:
        """What became of a trial an earlier host (a control core that died) sent with this id:
        the robot's record (RESULT, section 6 "Late results"; records survive a new HELLO),
        waited for while it is in flight. `is_started` is False when the robot never saw it
        (UNKNOWN_TRIAL): nothing launched. Never sends the trial itself. `seen_robot_ms`, the
        robot clock the earlier host saw last: a HELLO reply earlier than it means the robot
        rebooted since (section 4), so its ignorance proves nothing."""
        try:
            lim = self._limits()
            v, t1, t2 = lim.clamp(finite(speed), finite(theta1_deg), finite(theta2_deg))
            dt = min(max(finite(delay_ms), 0.0), lim.delay_max_ms)
        except (RobotError, ValueError):
            v, dt, t1, t2 = (nan_or(x) for x in (speed, delay_ms, theta1_deg, theta2_deg))
        wait = TrialWait(trial_id, round(v, 3), round(dt, 3), round(t1, 3), round(t2, 3))
        hello_ms = self._hello_t_ms
        if seen_robot_ms is not None and hello_ms is not None:
            wait.saw_boot = hello_ms < seen_robot_ms
        with self._lock:
            self._trials[trial_id] = wait
        try:
            return self._reconcile(wait, timeout_s, "the control core died during the trial")
        finally:
            with self._lock:
                self._trials.pop(trial_id, None)


def _stamp(frame: Frame) -> float:
    """A TEL's robot time, -inf when it has none."""
    value = opt_num(frame, "t")
    return -math.inf if value is None else value
