"""The host against robots that follow docs/protocol.md but not our simulator's habits.

Each robot here behaves as an independently written firmware did (issue "Robots we did not
write"): it is the simulated Robota with one behaviour changed, served on a real pty and driven
by `SerialRobot` through pyserial. Every test failed on the host of protocol 1.0.
"""

from __future__ import annotations

import errno
import threading

import pytest
from robot_test_helpers import wait_until

from robota_gui.robot.protocol import PROTOCOL_VERSION
from robota_gui.robot.serial_robot import SerialRobot
from robota_gui.robot.sim_link import SimFaults, SimulatorHandle, _PtyEnd, start_embedded_simulator
from robota_gui.robot.simulated_robota import SimulatedRobota
from robota_gui.robot.wire import Frame, FrameParser

# Plays in real time: .ci/run runs it again with the CPU saturated.
pytestmark = pytest.mark.timing


def serve(firmware: SimulatedRobota, **faults: object) -> SimulatorHandle:
    """Run `firmware` behind a pseudo-terminal, as the built-in simulator runs."""
    return SimulatorHandle(firmware, _PtyEnd(), SimFaults(**faults), seed=0)


class _SilentTrialAck(SimulatedRobota):
    """Runs TRIAL and sends its events, but every ACK of TRIAL is lost on the way."""

    def _cmd_trial(self, frame: Frame, now: float) -> bytes:
        super()._cmd_trial(frame, now)
        return b""


class _IgnoresTrial(SimulatedRobota):
    """Never receives TRIAL at all (as if every copy were corrupted); RESULT works."""

    def _on_frame(self, frame: Frame) -> None:
        if frame.verb != "TRIAL":
            super()._on_frame(frame)


class _NoTelemetry(SimulatedRobota):
    """A robot without the optional `telemetry` capability."""

    def _cmd_hello(self, frame: Frame, now: float) -> bytes:
        reply = super()._cmd_hello(frame, now)
        return _recheck(reply.replace(b"trial,telemetry,", b"trial,"))

    def _cmd_telem(self, frame: Frame, now: float) -> bytes:
        return self._err(frame, "UNSUPPORTED")


def _recheck(reply: bytes) -> bytes:
    from robota_gui.robot.wire import crc16_ccitt

    body = reply[1 : reply.rindex(b"*")]
    return b"$" + body + b"*" + f"{crc16_ccitt(body):04X}".encode() + b"\n"


class _LongIdentity(SimulatedRobota):
    """A minor version's longer HELLO acknowledgement (extra fields a host must ignore)."""

    def _cmd_hello(self, frame: Frame, now: float) -> bytes:
        reply = super()._cmd_hello(frame, now)
        extra = b" vendor=" + b"V" * 60 + b" site=" + b"S" * 60
        body = reply[1 : reply.rindex(b"*")] + extra
        return _recheck(b"$" + body + b"*0000\n")


def test_a_trial_whose_replies_are_lost_is_reconciled_from_its_events():
    with serve(_SilentTrialAck(seed=3, instant=True)) as handle:
        robot = SerialRobot(handle.url, timeout_s=0.2)
        robot.connect()
        try:
            result = robot.run_trial(0.9, 300.0, 0.0, 21.27)
        finally:
            robot.disconnect()
        assert handle.firmware.n_launches == 1
    # The ball was launched and its outcome reported: not "trial not started".
    assert result.outcome in ("hit", "miss"), result.reason
    assert result.delay_ms == pytest.approx(300.0, abs=1e-6)


def test_a_trial_the_robot_never_received_is_reported_as_not_started():
    with serve(_IgnoresTrial(seed=3, instant=True)) as handle:
        robot = SerialRobot(handle.url, timeout_s=0.2)
        robot.connect()
        try:
            result = robot.run_trial(0.9, 300.0, 0.0, 21.27)
        finally:
            robot.disconnect()
        assert handle.firmware.n_launches == 0
    assert result.outcome == "aborted"
    assert result.reason.startswith("trial not started")


def test_busy_is_waited_out_and_the_trial_runs():
    with start_embedded_simulator(seed=1, realtime=True) as handle:
        # A starved simulator thread reads its pty late: 2 s, not 0.5 s, before a write fails.
        robot = SerialRobot(handle.url, timeout_s=2.0)
        robot.connect()
        try:
            robot.launch(0.5)  # a ball in flight: the next TRIAL is refused with BUSY
            result = robot.run_trial(0.9, 300.0, 0.0, 21.27)
        finally:
            robot.disconnect()
        assert handle.firmware.n_launches == 2
    assert result.outcome in ("hit", "miss"), result.reason


def test_a_new_host_is_never_answered_from_another_hosts_memory(sim):
    outcomes = []
    for _ in range(3):
        robot = SerialRobot(sim.url)
        robot.connect()
        try:
            outcomes.append(robot.run_trial(0.9, 300.0, 0.0, 21.27).outcome)
        finally:
            robot.disconnect()
    # Each host's trial launched a ball of its own.
    assert sim.firmware.n_launches == 3
    assert all(o in ("hit", "miss") for o in outcomes)


def test_hello_bytes_differ_between_hosts():
    a, b = SerialRobot("unused"), SerialRobot("unused")
    (seq_a, hello_a), (_, hello_b) = a._hello_bytes(), b._hello_bytes()
    assert hello_a != hello_b
    frame = FrameParser().feed(hello_a)[0]
    assert frame.verb == "HELLO" and len(frame.get("nonce") or "") == 8
    assert frame.get("proto") == PROTOCOL_VERSION and frame.seq == seq_a


def test_hello_retries_reuse_the_seq_so_a_slow_link_still_connects():
    # 300 ms each way: every reply comes after the host's 500 ms timeout.
    with start_embedded_simulator(seed=0, realtime=False, faults={"latency_ms": 300}) as handle:
        robot = SerialRobot(handle.url, timeout_s=0.5, telemetry_hz=0)
        try:
            identity = robot.connect()
        finally:
            robot.disconnect()
    assert identity.model == "Robota"


def test_an_identity_reply_longer_than_250_bytes_is_accepted():
    with serve(_LongIdentity(seed=0, instant=True)) as handle:
        robot = SerialRobot(handle.url, timeout_s=0.3)
        try:
            identity = robot.connect()
        finally:
            robot.disconnect()
    assert identity.model == "Robota"


def test_a_robot_without_telemetry_is_used_without_it():
    with serve(_NoTelemetry(seed=0, instant=True)) as handle:
        robot = SerialRobot(handle.url, timeout_s=0.3, telemetry_hz=200)
        try:
            robot.connect()
            result = robot.run_trial(0.9, 300.0, 0.0, 21.27)
        finally:
            robot.disconnect()
        assert handle.firmware.telemetry_hz == 0
    assert result.outcome in ("hit", "miss")


class _FlakyWrites:
    """A port whose writes fail once armed, as a socket does after the far end cut it."""

    def __init__(self, ser, armed: threading.Event) -> None:
        self._ser, self._armed = ser, armed

    def write(self, data: bytes) -> int:
        if self._armed.is_set():
            raise OSError(errno.EPIPE, "Broken pipe")
        return self._ser.write(data)

    def __getattr__(self, name: str):
        return getattr(self._ser, name)


class _CutRobot(SerialRobot):
    """The real driver; only its port is wrapped, so writes can be made to fail."""

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self.armed = threading.Event()
        self.n_opens = 0

    def _open(self):
        self.n_opens += 1
        if self.n_opens > 1:
            self.armed.clear()  # the cable is back
        return _FlakyWrites(super()._open(), self.armed)


def test_the_link_thread_survives_a_failed_heartbeat_write_and_reconnects(sim, caplog):
    robot = _CutRobot(sim.url, telemetry_hz=20)
    robot.connect()
    try:
        thread = robot._thread
        robot.armed.set()  # the next PING fails to write
        wait_until(lambda: robot.stats().n_reconnects >= 1, timeout_s=10)
        assert thread is not None and thread.is_alive()
        assert robot.is_connected
        assert robot.run_trial(0.9, 300.0, 0.0, 21.27).outcome in ("hit", "miss")
        # The cut is on record for the operator (the log file, and the window's status bar).
        assert any("Broken pipe" in r.getMessage() for r in caplog.records)
    finally:
        robot.disconnect()


def test_reboots_are_not_counted_as_lost_frames(sim):
    robot = SerialRobot(sim.url, telemetry_hz=200)
    robot.connect()
    try:
        wait_until(lambda: robot.stats().n_telemetry > 20)
        for n in range(1, 4):
            sim.reboot()
            wait_until(lambda n=n: robot.stats().n_telemetry > 20 * (n + 1), timeout_s=10)
        assert robot.stats().n_unsolicited_lost < 100
    finally:
        robot.disconnect()


def test_a_host_behind_its_telemetry_waits_for_the_reply_instead_of_timing_out(sim):
    """The link thread is held up (a stalled process) while the reply sits unread: the request
    is answered once the backlog is read, not declared unanswered."""
    robot = SerialRobot(sim.url, timeout_s=0.2, telemetry_hz=1000)
    robot.connect()
    release = threading.Event()
    stalled = threading.Event()

    def stall_on_launch(event) -> None:
        if event.kind == "launched" and not stalled.is_set():
            stalled.set()
            release.wait(0.5)  # the link thread stalls for longer than the reply timeout

    robot.subscribe(stall_on_launch)
    try:
        result = robot.run_trial(0.9, 300.0, 0.0, 21.27)
        assert stalled.is_set()
        assert result.outcome in ("hit", "miss"), result.reason
        assert robot.stats().n_timeouts == 0
    finally:
        release.set()
        robot.disconnect()


@pytest.mark.parametrize(
    ("url", "expected"),
    [("socket://localhost:7000", False), ("/dev/pts/4", False), ("/dev/ttyUSB0", True)],
)
def test_only_a_uart_limits_the_telemetry_asked_for(url, expected):
    from robota_gui.robot.serial_robot import is_uart

    assert is_uart(url) is expected


def test_the_telemetry_asked_for_fits_a_115200_baud_line():
    robot = SerialRobot("/dev/ttyUSB0", baudrate=115200, telemetry_hz=200)
    robot._caps = frozenset({"telemetry"})
    assert robot._telemetry_request_hz() == 72  # half of what the line carries
    robot._caps = frozenset()
    assert robot._telemetry_request_hz() == 0  # no telemetry capability: never asked


class _Chatty(SimulatedRobota):
    """Writes a 100 KB line of noise (no `$`) just before each TRIAL_DONE."""

    def _finish(self, f, outcome: str, why: str, t: float) -> None:
        self._out.append(b"x" * 100_000 + b"\n")
        super()._finish(f, outcome, why, t)


def test_a_long_line_of_noise_does_not_cost_an_outcome():
    with serve(_Chatty(seed=3, instant=True)) as handle:
        robot = SerialRobot(handle.url, timeout_s=0.3)
        robot.connect()
        try:
            results = [robot.run_trial(0.9, 300.0, 0.0, 21.27) for _ in range(3)]
        finally:
            robot.disconnect()
    assert [r.outcome in ("hit", "miss") for r in results] == [True] * 3


class _LosesFirstTrial(SimulatedRobota):
    """Every copy of the first TRIAL is lost on the line (RESULT gets through)."""

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self.lost_seq: int | None = None

    def _on_frame(self, frame: Frame) -> None:
        if frame.verb == "TRIAL" and self.lost_seq in (None, frame.seq):
            self.lost_seq = frame.seq
            return
        super()._on_frame(frame)


def test_a_trial_proven_never_to_have_run_is_sent_again_and_runs_once():
    with serve(_LosesFirstTrial(seed=3, instant=True)) as handle:
        robot = SerialRobot(handle.url, timeout_s=0.2)
        robot.connect()
        try:
            result = robot.run_trial(0.9, 300.0, 0.0, 21.27)
        finally:
            robot.disconnect()
        assert handle.firmware.n_launches == 1
    assert result.outcome in ("hit", "miss"), result.reason
