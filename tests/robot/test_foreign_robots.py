"""The host against robots that follow docs/protocol.md but not our simulator's habits.

Each robot here behaves as an independently written firmware did (issue "Robots we did not
write"): it is the simulated Robota with one behaviour changed, served on a real pty and driven
by `SerialRobot` through pyserial. Every test failed on the host of protocol 1.0.
"""

from __future__ import annotations

import errno
import math
import threading
import time
from collections import Counter

import pytest
from robot_test_helpers import wait_until

from robota_gui.robot.interface import RobotError
from robota_gui.robot.protocol import PROTOCOL_VERSION
from robota_gui.robot.serial_robot import SerialRobot
from robota_gui.robot.sim_link import (
    SimFaults,
    SimulatorHandle,
    _PtyEnd,
    _TcpEnd,
    start_embedded_simulator,
)
from robota_gui.robot.simulated_robota import SimulatedRobota
from robota_gui.robot.wire import MAX_FRAME_BYTES, Frame, FrameParser, crc16_ccitt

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


# ----- issue 24: the record is the truth on the wire


class _Counting(SimulatedRobota):
    """Counts every frame it receives, by verb (retries answered from memory included)."""

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self.received: Counter[str] = Counter()

    def _on_frame(self, frame: Frame) -> None:
        self.received[frame.verb] += 1
        super()._on_frame(frame)


def _pad(frame: bytes) -> bytes:
    """The frame with keys nobody knows, up to the 512-byte limit (section 2 allows it)."""
    if not frame.startswith(b"$"):
        return frame  # noise stays noise
    body = frame[1 : frame.rindex(b"*")]
    room, i = MAX_FRAME_BYTES - len(frame), 0
    while room > 8:
        n = min(64, room - 7)
        body += b" pad%d=" % i + b"p" * n
        room -= 6 + n
        i += 1
    return b"$" + body + b"*%04X\n" % crc16_ccitt(body)


class _Flooding(_Counting):
    """Pads every frame to 512 bytes and sends 2 kHz of telemetry whether asked or not: about
    1 MB/s, the foreign robot of issue 24 item 1."""

    def _cmd_hello(self, frame: Frame, now: float) -> bytes:
        reply = super()._cmd_hello(frame, now)
        self.telemetry_hz, self._next_tel_ms = 2000, now
        return reply

    def _cmd_telem(self, frame: Frame, now: float) -> bytes:
        reply = super()._cmd_telem(frame, now)
        self.telemetry_hz = 2000
        return reply

    def take_output(self) -> bytes:
        return b"".join(_pad(f) for f in super().take_output().splitlines(keepends=True))


def serve_tcp(firmware: SimulatedRobota) -> SimulatorHandle:
    """As `serve`, on TCP: a socket holds megabytes, a pty a few kB."""
    return SimulatorHandle(firmware, _TcpEnd(0), SimFaults(), seed=0)


def _matches_the_robots_record(result, record: dict) -> None:
    """The host's row says what the robot's own record says."""
    assert result.outcome == record["out"]
    assert result.speed == pytest.approx(record["v"])
    if record["ts"] == "-":
        assert math.isnan(result.delay_ms) and math.isnan(result.theta1_deg)
        assert result.t_strike_ms is None
    else:
        assert result.delay_ms == pytest.approx(record["dt"], abs=1e-3)
        assert result.t_strike_ms == pytest.approx(record["ts"], abs=1e-3)
        assert (result.theta1_deg, result.theta2_deg) == (record["t1"], record["t2"])
    assert result.t_launch_ms == pytest.approx(record["tl"], abs=1e-3)


@pytest.mark.parametrize("proto", ["1.1", PROTOCOL_VERSION])
def test_padded_frames_and_a_telemetry_flood_never_bring_a_second_trial(proto):
    fw = _Flooding(seed=3, instant=True, protocol_version=proto)
    with serve_tcp(fw) as handle:
        robot = SerialRobot(handle.url, timeout_s=0.3)
        robot.connect()
        try:
            wait_until(lambda: robot.stats().n_telemetry > 500, timeout_s=10)
            results = [robot.run_trial(0.9, 280.0 + 10 * i, 0.0, 21.27) for i in range(3)]
            records = handle.call(lambda fw: dict(fw._results))
            n_bytes = handle.stats().n_bytes_out
        finally:
            robot.disconnect()
    assert n_bytes > 100_000  # the flood did flow
    # Each trial went on the wire once: its reply, behind the flood, was read, not timed out.
    assert fw.received["TRIAL"] == 3 and fw.n_launches == 3
    for r in results:
        assert r.outcome in ("hit", "miss") and r.is_started, r.reason
        _matches_the_robots_record(r, records[r.trial_id])


class _Reboots200msAfterLaunch(_Counting):
    """Launches, loses its TRIAL acknowledgement, and reboots 200 ms after the launch (after
    the strike's onset at ΔT = 100 ms, before any outcome): issue 24, item 2."""

    def _cmd_trial(self, frame: Frame, now: float) -> bytes:
        super()._cmd_trial(frame, now)
        self.reboot_at_ms = now + 200.0
        return b""

    def advance(self, is_host_data_pending: bool = False) -> None:
        at = getattr(self, "reboot_at_ms", None)
        if at is not None and self.now_ms() >= at:
            super().advance()
            self.reboot_at_ms = None
            self.reboot()
        super().advance(is_host_data_pending)


def test_a_reboot_after_the_launch_is_a_launched_abort_never_a_new_ball():
    fw = _Reboots200msAfterLaunch(seed=3)
    with serve(fw) as handle:
        robot = SerialRobot(handle.url, timeout_s=0.5)
        robot.connect()
        launched = []
        robot.subscribe(lambda e: e.kind == "launched" and launched.append(e))
        try:
            result = robot.run_trial(0.9, 100.0, 0.0, 21.27)
            assert fw.n_boots == 2  # it did reboot
        finally:
            robot.disconnect()
    assert result.outcome == "aborted" and result.is_started and not result.refusal
    assert result.reason == "the robot rebooted after launching"
    # Never sent again into the new boot, never run again.
    assert fw.received["TRIAL"] == 1 and fw.n_launches == 1
    # What the robot said before it rebooted: LAUNCHED's v and t, STRIKE_STARTED's ΔT.
    assert result.t_launch_ms == launched[0].t_robot_ms and result.speed == 0.9
    assert result.delay_ms == pytest.approx(100.0, abs=1.5)
    assert result.t_strike_ms == pytest.approx(result.t_launch_ms + result.delay_ms, abs=1e-3)


class _AckThenReboot(_Counting):
    """Acknowledges TRIAL (its EVT LAUNCHED lost), then reboots: the trial ran."""

    def _cmd_trial(self, frame: Frame, now: float) -> bytes:
        reply = super()._cmd_trial(frame, now)
        self.take_output()  # the LAUNCHED event
        self.reboot()
        self._out.insert(0, reply)  # sent before the reboot
        return b""


def test_an_acknowledged_trial_cut_by_a_reboot_is_launched_with_the_acks_time():
    fw = _AckThenReboot(seed=3, instant=True)
    with serve(fw) as handle:
        robot = SerialRobot(handle.url, timeout_s=0.3)
        robot.connect()
        try:
            result = robot.run_trial(0.9, 300.0, 0.0, 21.27)
        finally:
            robot.disconnect()
    assert result.outcome == "aborted" and result.is_started
    assert fw.received["TRIAL"] == 1 and fw.n_launches == 1
    assert result.reason == "the robot rebooted after launching"
    assert result.t_launch_ms is not None and math.isnan(result.delay_ms)  # the ACK's t


def test_without_the_trial_capability_the_host_launches_and_strikes_itself():
    fw = _Counting(seed=1, caps=("hit_sensor", "telemetry", "maintenance"))
    with serve(fw) as handle:
        robot = SerialRobot(handle.url, timeout_s=0.5)
        robot.connect()
        done = []
        robot.subscribe(lambda e: e.kind == "trial_done" and done.append(e))
        try:
            result = robot.run_trial(0.9, 300.0, 0.0, 21.27)
            wait_until(lambda: done)
        finally:
            robot.disconnect()
    assert fw.received["TRIAL"] == 0
    assert (fw.received["LAUNCH"], fw.received["STRIKE"], fw.n_launches) == (1, 1, 1)
    assert result.outcome in ("hit", "miss") and result.is_started, result.reason
    # ΔT is the robot's measure of the host-timed strike, close to the command.
    assert result.commanded_delay_ms == 300.0
    assert result.delay_ms == pytest.approx(300.0, abs=40.0)
    # tl, ts and dt are each given to 3 decimals: their difference may be off by 1.5 us.
    assert result.t_strike_ms - result.t_launch_ms == pytest.approx(result.delay_ms, abs=2e-3)
    # Subscribers get the same fields.
    assert done[0].trial_id == result.trial_id
    assert done[0].data["delay_ms"] == result.delay_ms
    assert done[0].data["commanded_delay_ms"] == 300.0


def test_after_the_estop_button_no_motion_command_goes_out():
    fw = _Counting(seed=1, instant=True)
    with serve(fw) as handle:
        robot = SerialRobot(handle.url, timeout_s=0.3)
        robot.connect()
        try:
            handle.press_estop_button()
            wait_until(lambda: robot.is_estop_latched)
            results = [robot.run_trial(0.9, 300.0, 0.0, 21.27) for _ in range(3)]
            with pytest.raises(RobotError) as info:
                robot.launch(0.5)
            with pytest.raises(RobotError):
                robot.stream_setpoint(1.0, 1.0)
            robot.reset_stop()  # RESET always goes out
            assert not robot.is_estop_latched
            after = robot.run_trial(0.9, 300.0, 0.0, 21.27)
        finally:
            robot.disconnect()
    assert all(not r.is_started and r.refusal == "ESTOP" for r in results)
    assert all(math.isnan(r.speed) and math.isnan(r.delay_ms) for r in results)
    assert info.value.code == "estop" and info.value.refusal == "ESTOP"
    assert "emergency stop" in info.value.message
    assert fw.received["TRIAL"] == 1 and fw.received["LAUNCH"] == fw.received["SET"] == 0
    assert fw.received["RESET"] == 1 and after.outcome in ("hit", "miss")


def test_an_estop_button_mid_trial_ends_it_launched_and_stops_the_next():
    fw = _Counting(seed=1)
    with serve(fw) as handle:
        robot = SerialRobot(handle.url, timeout_s=0.3)
        robot.connect()
        try:
            box = {}
            worker = threading.Thread(
                target=lambda: box.update(r=robot.run_trial(0.9, 800.0, 0.0, 21.27))
            )
            worker.start()
            wait_until(lambda: fw.n_launches == 1)
            handle.press_estop_button()
            worker.join(timeout=5.0)
            following = robot.run_trial(0.9, 300.0, 0.0, 21.27)
        finally:
            robot.disconnect()
    result = box["r"]
    assert result.outcome == "aborted" and result.is_started and result.reason == "estop"
    assert result.speed == 0.9 and math.isnan(result.delay_ms)  # no strike happened
    assert not following.is_started and following.refusal == "ESTOP"
    assert fw.received["TRIAL"] == 1


class _HidesEstop(_Counting):
    """Its EVT ESTOP never arrives (a noisy line): the host learns from ERR ESTOP."""

    def _event(self, name: str, **fields: object) -> None:
        if name != "ESTOP":
            super()._event(name, **fields)


def test_an_estop_refusal_latches_the_host_too():
    fw = _HidesEstop(seed=1, instant=True)
    with serve(fw) as handle:
        robot = SerialRobot(handle.url, timeout_s=0.3, telemetry_hz=0)
        robot.connect()
        try:
            handle.press_estop_button()
            first = robot.run_trial(0.9, 300.0, 0.0, 21.27)
            second = robot.run_trial(0.9, 300.0, 0.0, 21.27)
        finally:
            robot.disconnect()
    assert (first.is_started, first.refusal) == (False, "ESTOP")
    assert (second.is_started, second.refusal) == (False, "ESTOP")
    assert fw.received["TRIAL"] == 1  # the second never went out


def test_a_1_1_robot_is_not_sent_a_trial_again_while_its_reply_waits_unread():
    """The link thread is held up (a stalled process) far longer than the reply timeout with
    the TRIAL's acknowledgement read but not handled: a late host, not a silent robot."""
    fw = _Counting(seed=3, instant=True, protocol_version="1.1")
    with serve(fw) as handle:
        robot = SerialRobot(handle.url, timeout_s=0.2, telemetry_hz=1000)
        robot.connect()
        stalled = threading.Event()

        def stall_on_launch(event) -> None:
            if event.kind == "launched" and not stalled.is_set():
                stalled.set()
                time.sleep(1.5)  # a stalled link thread: 7 timeouts long

        robot.subscribe(stall_on_launch)
        try:
            result = robot.run_trial(0.9, 300.0, 0.0, 21.27)
        finally:
            robot.disconnect()
    assert stalled.is_set()
    assert fw.received["TRIAL"] == 1
    assert result.outcome in ("hit", "miss"), result.reason


def test_a_robot_without_telemetry_is_never_sent_telem():
    fw = _Counting(seed=0, instant=True, caps=("hit_sensor", "trial"))
    with serve(fw) as handle:
        robot = SerialRobot(handle.url, timeout_s=0.3, telemetry_hz=200)
        try:
            robot.connect()
            assert robot.set_telemetry_rate(100) == 0
            assert robot.set_telemetry_rate(0) == 0
            with pytest.raises(RobotError):
                robot.maintenance()
            robot.query_state()
        finally:
            robot.disconnect()
    assert fw.received["TELEM"] == 0 and fw.received["MAINT"] == 0


class _FloodsFromBoot(_Flooding):
    """Floods before any HELLO too, and writes 20 kB of noise just before its HELLO reply."""

    def _boot(self) -> None:
        super()._boot()
        self.telemetry_hz = 2000

    def link_changed(self) -> None:
        super().link_changed()
        self.telemetry_hz = 2000

    def _cmd_hello(self, frame: Frame, now: float) -> bytes:
        self._out.append(b"~" * 20_000 + b"\n")
        return super()._cmd_hello(frame, now)


def test_a_hello_reply_behind_a_flood_is_read_in_the_first_try():
    fw = _FloodsFromBoot(seed=0, instant=True)
    with serve_tcp(fw) as handle:
        robot = SerialRobot(handle.url, timeout_s=0.5)
        try:
            identity = robot.connect()
            result = robot.run_trial(0.9, 300.0, 0.0, 21.27)
        finally:
            robot.disconnect()
    assert identity.model == "Robota"
    assert fw.received["HELLO"] == 1  # its reply was read, not given up on
    assert result.outcome in ("hit", "miss") and fw.received["TRIAL"] == 1


class _LosesTrialThenLatches(_Counting):
    """The first TRIAL is lost on the line, and the e-stop button is pressed just then."""

    def _on_frame(self, frame: Frame) -> None:
        if frame.verb == "TRIAL" and not self.received["TRIAL"]:
            self.received["TRIAL"] += 1
            self.press_estop_button()
            return
        super()._on_frame(frame)


def test_an_unanswered_trial_is_not_sent_again_into_a_latched_estop():
    fw = _LosesTrialThenLatches(seed=1, instant=True)
    with serve(fw) as handle:
        robot = SerialRobot(handle.url, timeout_s=0.3)
        robot.connect()
        try:
            result = robot.run_trial(0.9, 300.0, 0.0, 21.27)
        finally:
            robot.disconnect()
    # RESULT proved it never ran; the copy that would follow it was not sent.
    assert (result.is_started, result.refusal) == (False, "ESTOP")
    assert fw.received["TRIAL"] == 1 and fw.received["RESULT"] >= 1 and fw.n_launches == 0


class _ForgetsAndHides(_Counting):
    """Protocol 1.2 with the worst luck: the first TRIAL's ACK and events are all lost, and
    its reply memory is gone by the time the copy comes (a host that fell far behind)."""

    def _cmd_trial(self, frame: Frame, now: float) -> bytes:
        reply = super()._cmd_trial(frame, now)
        if self.received["TRIAL"] == 1:
            self.take_output()  # LAUNCHED
            self.advance()  # instant mode: the trial is over
            self.take_output()  # STRIKE_STARTED, HIT or MISS, TRIAL_DONE
            return b""
        return reply

    def _on_frame(self, frame: Frame) -> None:
        if frame.verb == "TRIAL":
            self._replies.clear()
        super()._on_frame(frame)


def test_a_1_2_robot_answers_a_repeated_trial_with_its_record_and_launches_once():
    fw = _ForgetsAndHides(seed=3, instant=True)
    with serve(fw) as handle:
        robot = SerialRobot(handle.url, timeout_s=0.2, telemetry_hz=0)
        robot.connect()
        try:
            result = robot.run_trial(0.9, 300.0, 0.0, 21.27)
            records = handle.call(lambda fw: dict(fw._results))
        finally:
            robot.disconnect()
    assert fw.received["TRIAL"] == 2 and fw.n_launches == 1
    assert result.outcome in ("hit", "miss") and result.is_started, result.reason
    _matches_the_robots_record(result, records[result.trial_id])


class _LaunchesSilently(_Counting):
    """Runs the first TRIAL but everything it says about it is lost on the line.

    It was switched on a minute before the host came, as a robot on a bench is: its clock
    after a reboot then starts far below what the host last saw, however long a loaded
    machine takes to reconnect (with a fresh robot, a reconnect slower than the trial's
    dead time left the new boot's clock above the old one, and the test failed by load)."""

    def _boot(self) -> None:
        super()._boot()
        if self.n_boots == 1:
            self._skip_ms += 60_000.0

    def _cmd_trial(self, frame: Frame, now: float) -> bytes:
        reply = super()._cmd_trial(frame, now)
        if self.received["TRIAL"] > 1:
            return reply
        self.advance()  # instant mode: the trial is over
        self.take_output()
        return b""


def test_a_robot_that_rebooted_while_the_link_was_down_has_not_proven_anything():
    fw = _LaunchesSilently(seed=3, instant=True)
    with serve(fw) as handle:
        robot = SerialRobot(handle.url, timeout_s=0.3)
        robot.connect()
        try:
            wait_until(lambda: robot.stats().round_trip_ms is not None)  # a PING answered
            box = {}
            worker = threading.Thread(
                target=lambda: box.update(r=robot.run_trial(0.9, 300.0, 0.0, 21.27))
            )
            worker.start()
            wait_until(lambda: fw.n_launches == 1)
            handle.disconnect()
            handle.reboot()  # its record of the trial goes with it; no BOOT reaches the host
            handle.restore()
            worker.join(timeout=10.0)
        finally:
            robot.disconnect()
    result = box["r"]
    # RESULT would say UNKNOWN_TRIAL: from a robot that rebooted, that proves nothing.
    assert result.outcome == "aborted" and result.is_started, result.reason
    assert "rebooted" in result.reason
    assert fw.n_launches == 1
