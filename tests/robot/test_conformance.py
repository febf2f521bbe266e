"""`robota-gui check-robot`: it passes the built-in simulator on a real pty, and each fault
planted in a subclass of the simulator makes exactly the rule it breaks FAIL."""

from __future__ import annotations

import contextlib
import os
import re
import threading
from pathlib import Path

import pytest
import serial
from robot_test_helpers import wait_until

from robota_gui.cli import main
from robota_gui.robot import conformance
from robota_gui.robot.conformance import Checker, Verdict, _with_check, rule_keys
from robota_gui.robot.sim_link import (
    SimFaults,
    SimulatorHandle,
    _PtyEnd,
    _TcpEnd,
    start_embedded_simulator,
)
from robota_gui.robot.simulated_robota import (
    VERB_CAPABILITY,
    ErrorCode,
    SimulatedRobota,
    _Refused,
)
from robota_gui.robot.wire import MAX_FRAME_BYTES, crc16_ccitt

pytestmark = pytest.mark.skipif(not hasattr(os, "openpty"), reason="needs a pty")

_CHECKED = re.compile(rb"\$([^$*\n]*)\*([0-9A-Fa-f]{4})")


def _check(firmware_class=SimulatedRobota, only=None, **firmware_options):
    with start_embedded_simulator(
        seed=2, realtime=True, firmware_class=firmware_class, **firmware_options
    ) as sim:
        port = serial.serial_for_url(sim.url, timeout=0.05)
        try:
            # A generous reply timeout: a loaded test machine must not fail a rule.
            return Checker(port, seed=9, reply_timeout_s=2.0).run(only=only)
        finally:
            port.close()


def test_the_builtin_simulator_passes_every_rule():
    report = _check()
    assert [r.key for r in report.results] == rule_keys()
    assert report.is_conforming, "\n".join(report.lines())
    assert report.latency is not None and report.latency.n_replies == 60
    assert report.latency.p50_ms <= report.latency.p99_ms <= report.latency.max_ms
    tel = report.telemetry
    assert tel is not None and abs(tel.robot_clock_hz - 50.0) < 2.5


def test_a_minimal_robot_passes_with_its_optional_rules_skipped():
    # No trial, telemetry or maintenance: those verbs must be UNSUPPORTED, and no sensor.
    report = _check(
        caps=[],
        only=[
            "unknown_and_unsupported",
            "trial_and_result",
            "trial_id_repeated",
            "telemetry_rate",
            "estop",
            "watchdog_trial",
        ],
    )
    verdicts = {r.key: r.verdict for r in report.results}
    assert verdicts == {
        "handshake": Verdict.PASS,
        "unknown_and_unsupported": Verdict.PASS,
        "trial_and_result": Verdict.SKIP,
        "trial_id_repeated": Verdict.SKIP,
        "telemetry_rate": Verdict.SKIP,
        "estop": Verdict.PASS,
        "watchdog_trial": Verdict.PASS,
    }, "\n".join(report.lines())
    assert report.is_conforming


class UnsupportedAnsweredUnknown(SimulatedRobota):
    """A robot that calls a known verb it lacks UNKNOWN_CMD (section 5 says UNSUPPORTED)."""

    def _execute(self, frame, now: float) -> bytes:
        needed = VERB_CAPABILITY.get(frame.verb)
        if needed is not None and needed not in self.caps:
            return self._err(frame, ErrorCode.UNKNOWN_CMD)
        return super()._execute(frame, now)


def test_the_repeated_trial_id_rule_is_skipped_for_a_1_1_robot():
    report = _check(protocol_version="1.1", only=["trial_id_repeated"])
    assert [r.verdict for r in report.results] == [Verdict.PASS, Verdict.SKIP]
    assert "proto=1.1" in report.results[1].detail


class RepeatedIdAnsweredRepeated(SimulatedRobota):
    """Keeps the ids but not the records: a finished repeat gets ERR REPEATED, also allowed."""

    def _repeated(self, frame, trial_id: int) -> bytes | None:
        answer = super()._repeated(frame, trial_id)
        if answer is not None and b"state=done" in answer:
            return self._err(frame, ErrorCode.REPEATED, id=trial_id)
        return answer


def test_err_repeated_for_a_finished_repeated_trial_passes():
    report = _check(RepeatedIdAnsweredRepeated, only=["trial_id_repeated"])
    assert report.is_conforming, "\n".join(report.lines())


def test_unknown_cmd_for_a_missing_capability_fails():
    report = _check(UnsupportedAnsweredUnknown, caps=[], only=["unknown_and_unsupported"])
    assert [r.verdict for r in report.results] == [Verdict.PASS, Verdict.FAIL]
    assert "expected ERR code=UNSUPPORTED" in report.results[1].detail


# ----- planted faults: each a small subclass of the simulator, not a copy of it


class LowerCaseHexAccepted(SimulatedRobota):
    def receive(self, data: bytes) -> None:
        super().receive(_CHECKED.sub(lambda m: b"$" + m[1] + b"*" + m[2].upper(), data))


class BadCheckAnswered(SimulatedRobota):
    def receive(self, data: bytes) -> None:
        def recheck(m: re.Match[bytes]) -> bytes:
            return b"$" + m[1] + b"*" + f"{crc16_ccitt(m[1]):04X}".encode()

        super().receive(_CHECKED.sub(recheck, data))


class MemoryKeptAcrossHello(SimulatedRobota):
    """A 1.0-style robot: its reply memory survives a new HELLO."""

    def _on_frame(self, frame) -> None:
        kept = dict(self._replies)
        super()._on_frame(frame)
        if frame.verb == "HELLO":
            for seq, pair in kept.items():
                self._replies.setdefault(seq, pair)


class HelloRetryExecuted(SimulatedRobota):
    def _on_frame(self, frame) -> None:
        self._session_hello = None  # every HELLO opens a new session, retries too
        super()._on_frame(frame)


class NoWatchdog(SimulatedRobota):
    def _trip_watchdog_at(self, t: float) -> None:
        self._watchdog_fired = True  # never acts


class WatchdogFiresRepeatedly(SimulatedRobota):
    def _trip_watchdog_at(self, t: float) -> None:
        super()._trip_watchdog_at(t)
        self._watchdog_fired = False  # re-armed at once: it trips again every wdog ms
        self._last_rx_ms = t


class EstopNotLatched(SimulatedRobota):
    def _check_estop(self) -> None:
        pass


class NoBusy(SimulatedRobota):
    def _check_launcher_free(self, now: float) -> None:
        pass


class BusyWithoutHonestRetry(SimulatedRobota):
    def _busy(self, until_ms: float, now: float) -> _Refused:
        return _Refused(ErrorCode.BUSY, retry=1)  # "try again in 1 ms", while it is 900


class UnknownTrialAnsweredDone(SimulatedRobota):
    def _cmd_result(self, frame, now: float) -> bytes:
        reply = super()._cmd_result(frame, now)
        if b"UNKNOWN_TRIAL" in reply:
            return self._ack(frame, state="done", id=frame.get("id"), out="miss")
        return reply


class TelemetryAtHalfRate(SimulatedRobota):
    def _cmd_telem(self, frame, now: float) -> bytes:
        reply = super()._cmd_telem(frame, now)
        self.telemetry_hz //= 2
        return reply


class LateStrike(SimulatedRobota):
    def _launch(self, trial_id, speed, delay_ms, theta1_deg, theta2_deg, now) -> None:
        late = None if delay_ms is None else delay_ms + 4.0
        super()._launch(trial_id, speed, late, theta1_deg, theta2_deg, now)


class EstopBeforeBadArg(SimulatedRobota):
    def _angle_args(self, frame):
        self._check_estop()
        return super()._angle_args(frame)


class LaunchIdsForgotten(SimulatedRobota):
    """Says proto=1.2 but keeps no launch ids: a copy past the 64-reply memory launches."""

    def _repeated(self, frame, trial_id: int) -> bytes | None:
        return None


class LaunchIdsKeptWithTheReplies(SimulatedRobota):
    """Says proto=1.2 but forgets a launch id once 64 more commands came (the issue's robot
    kept no more than its reply memory): a copy in flight is refused, a late one launches."""

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self.n_commands = 0
        self.launched_at: dict[int, int] = {}

    def _on_frame(self, frame) -> None:
        self.n_commands += 1
        super()._on_frame(frame)

    def _launch(self, trial_id, *args) -> None:
        self.launched_at[trial_id] = self.n_commands
        super()._launch(trial_id, *args)

    def _repeated(self, frame, trial_id: int) -> bytes | None:
        if self.n_commands - self.launched_at.get(trial_id, self.n_commands) > 64:
            return None
        return super()._repeated(frame, trial_id)


class AnyVersionAccepted(SimulatedRobota):
    def _cmd_hello(self, frame, now: float) -> bytes:
        fields = {**frame.as_dict(), "proto": self.protocol_version}
        return super()._cmd_hello(type(frame)(frame.seq, frame.verb, tuple(fields.items())), now)


@pytest.mark.parametrize(
    ("firmware_class", "rules"),
    [
        (LowerCaseHexAccepted, ["lower_case_hex"]),
        (BadCheckAnswered, ["bad_check"]),
        (MemoryKeptAcrossHello, ["memory_across_hello"]),
        (HelloRetryExecuted, ["hello_retry"]),
        (NoWatchdog, ["watchdog_idle", "watchdog_trial"]),
        (WatchdogFiresRepeatedly, ["watchdog_idle"]),
        (EstopNotLatched, ["estop"]),
        (EstopBeforeBadArg, ["estop"]),
        (NoBusy, ["busy"]),
        (UnknownTrialAnsweredDone, ["result_refusals"]),
        (TelemetryAtHalfRate, ["telemetry_rate"]),
        (LateStrike, ["trial_and_result"]),
        (AnyVersionAccepted, ["version_refused"]),
        (LaunchIdsForgotten, ["trial_id_repeated"]),
        (LaunchIdsKeptWithTheReplies, ["trial_id_repeated"]),
    ],
    ids=lambda value: value.__name__ if isinstance(value, type) else "",
)
def test_a_planted_fault_fails_its_rule(firmware_class, rules):
    report = _check(firmware_class, only=rules)
    verdicts = {r.key: r.verdict for r in report.results}
    assert verdicts == {"handshake": Verdict.PASS, **dict.fromkeys(rules, Verdict.FAIL)}, "\n".join(
        report.lines()
    )
    assert all(r.detail for r in report.results if r.verdict is Verdict.FAIL)


def test_a_wrong_busy_retry_estimate_is_said_not_failed():
    # Section 5: `retry` is "an estimate, not a promise".
    report = _check(BusyWithoutHonestRetry, only=["busy"])
    assert report.is_conforming, "\n".join(report.lines())
    assert re.search(r"retry=1 ms, but LAUNCH was BUSY for \d+ ms longer", report.results[1].detail)


class DropsEveryTenthTel(SimulatedRobota):
    """Drops every tenth TEL (section 1: a robot may drop telemetry), counting it."""

    def _emit_unsolicited(self, verb: str, fields: dict[str, object]) -> None:
        if verb == "TEL" and self._event_seq % 10 == 9:
            self._event_seq += 1
            return
        super()._emit_unsolicited(verb, fields)


class DropsTeleoperatedLaunchedEvents(SimulatedRobota):
    """Drops EVT LAUNCHED of a teleoperated launch (id=0), while telemetry is off."""

    def _emit_unsolicited(self, verb: str, fields: dict[str, object]) -> None:
        if fields.get("ev") == "LAUNCHED" and fields.get("id") == 0:
            self._event_seq += 1
            return
        super()._emit_unsolicited(verb, fields)


def test_dropped_telemetry_is_said_and_a_dropped_event_fails():
    report = _check(DropsEveryTenthTel, only=["telemetry_rate", "unsolicited_seq"])
    assert report.is_conforming, "\n".join(report.lines())
    assert "missing while telemetry was on" in report.results[-1].detail
    # The watchdog's EVT comes after the last launch's: every gap is followed by a frame.
    rules = ["busy", "watchdog_idle", "unsolicited_seq"]
    report = _check(DropsTeleoperatedLaunchedEvents, only=rules)
    verdicts = [r.verdict for r in report.results]
    assert verdicts == [Verdict.PASS] * 3 + [Verdict.FAIL], "\n".join(report.lines())
    assert "events lost" in report.results[-1].detail


def test_every_rule_names_a_section_of_the_document():
    text = (Path(__file__).parents[2] / "docs" / "protocol.md").read_text(encoding="utf-8")
    sections = set(re.findall(r"^## (\d+)\. ", text, re.M))
    named = {key: section for section, _, fn in conformance._CHECKS for key in [fn.__name__]}
    assert named and all(section in sections for section in named.values()), named


def test_a_robot_that_never_answers_fails_every_rule_and_the_run_goes_on():
    with start_embedded_simulator(seed=2, realtime=True, faults={"is_stalled": True}) as sim:
        port = serial.serial_for_url(sim.url, timeout=0.05)
        try:
            report = Checker(port, reply_timeout_s=0.05, seed=1).run()
        finally:
            port.close()
    assert [r.key for r in report.results] == rule_keys()
    assert all(r.verdict is Verdict.FAIL for r in report.results)
    assert "no reply" in report.results[0].detail


def test_cli_exit_status_and_table(capsys):
    with start_embedded_simulator(seed=2, firmware_class=LowerCaseHexAccepted) as sim:
        assert main(["check-robot", sim.url, "--only", "lower_case_hex"]) == 1
        out = capsys.readouterr().out
        assert re.search(r"^FAIL  section 2 .*lower-case hex", out, re.M), out
        assert main(["check-robot", sim.url, "--only", "crlf"]) == 0
        assert re.search(r"^PASS  section 2 .*\\r\\n", capsys.readouterr().out, re.M)


def test_cli_reports_a_port_it_cannot_open_in_one_line(capsys, tmp_path):
    assert main(["check-robot", str(tmp_path / "ttyNOPE")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("robota-gui check-robot: cannot open") and "\n" not in err
    assert main(["check-robot", "sim", "--only", "nonsense"]) == 2
    assert "unknown rule nonsense" in capsys.readouterr().err


# ----- robots we did not write (issue 24), served on a real pty or TCP socket


def serve(firmware: SimulatedRobota, *, tcp: bool = False, **faults: object) -> SimulatorHandle:
    """Run `firmware` behind a pseudo-terminal (or a TCP socket), as the simulator runs."""
    return SimulatorHandle(firmware, _TcpEnd(0) if tcp else _PtyEnd(), SimFaults(**faults), seed=0)


class _CountingPort:
    """A pyserial port that counts the reads that returned bytes."""

    def __init__(self, port) -> None:
        self._port = port
        self.n_reads = 0

    def read(self, size: int = 1) -> bytes:
        data = self._port.read(size)
        self.n_reads += bool(data)
        return data

    def __getattr__(self, name: str):
        return getattr(self._port, name)

    def __setattr__(self, name: str, value) -> None:
        if name in ("_port", "n_reads"):
            object.__setattr__(self, name, value)
        else:
            setattr(self._port, name, value)


def _padded_frames(n: int) -> bytes:
    """`n` valid robot frames of 512 bytes, with keys a receiver ignores (section 2)."""
    frames = []
    for i in range(n):
        body = f"{i} TEL t={i}.000 " + " ".join(f"x{k}={'p' * 60}" for k in range(7))
        frames.append(_with_check(body[: MAX_FRAME_BYTES - 7].rstrip(" =").encode()))
    return b"".join(frames)


class _FloodsBeforeHello(SimulatedRobota):
    """Sends 20 kB of junk and 40 frames padded to 512 bytes just before its HELLO reply."""

    def _cmd_hello(self, frame, now: float) -> bytes:
        self._out.append(b"#" * 20_000 + b"\n" + _padded_frames(40))
        return super()._cmd_hello(frame, now)


def test_a_flood_before_the_hello_reply_is_read_in_a_few_big_reads():
    # Over TCP pyserial's in_waiting only says "1 or more": the reader that trusted it read
    # two bytes at a time, 30 000 reads for these 40 kB (about 30 kB/s).
    with serve(_FloodsBeforeHello(seed=1), tcp=True) as handle:
        port = _CountingPort(serial.serial_for_url(handle.url, timeout=0.05))
        try:
            report = Checker(port, seed=9, reply_timeout_s=2.0).run(only=[])
        finally:
            port.close()
    assert [r.verdict for r in report.results] == [Verdict.PASS], "\n".join(report.lines())
    assert port.n_reads < 100


class _HeldUpHost:
    """A pyserial port whose host is descheduled once, right after its first read following
    `armed_by`, for longer than the reply timeout, while the robot's reply comes in."""

    def __init__(self, port, armed_by: bytes, stall_s: float) -> None:
        object.__setattr__(self, "_port", port)
        object.__setattr__(self, "_armed_by", armed_by)
        object.__setattr__(self, "_stall_s", stall_s)
        object.__setattr__(self, "is_armed", False)
        object.__setattr__(self, "n_stalls", 0)

    def write(self, data: bytes) -> int:
        if self._armed_by in data and not self.n_stalls:
            object.__setattr__(self, "is_armed", True)
        return self._port.write(data)

    def read(self, size: int = 1) -> bytes:
        data = self._port.read(size)
        if self.is_armed:
            object.__setattr__(self, "is_armed", False)
            object.__setattr__(self, "n_stalls", 1)
            threading.Event().wait(self._stall_s)  # the host process is not running
        return data

    def __getattr__(self, name: str):
        return getattr(self._port, name)

    def __setattr__(self, name: str, value) -> None:
        setattr(self._port, name, value)


def test_a_reply_waiting_in_the_hosts_own_backlog_is_not_called_missing():
    # Over TCP, where the reader that trusted in_waiting saw two bytes of it by the deadline.
    with serve(SimulatedRobota(seed=1), tcp=True) as handle:
        port = _HeldUpHost(serial.serial_for_url(handle.url, timeout=0.05), b" STATE*", stall_s=2.0)
        try:
            report = Checker(port, seed=9, reply_timeout_s=1.0).run(only=["basic_commands"])
        finally:
            port.close()
    assert port.n_stalls == 1
    assert [r.verdict for r in report.results] == [Verdict.PASS] * 2, "\n".join(report.lines())


class _LateResetReply(SimulatedRobota):
    """Answers a RESET that finds the e-stop released 3 s late; everything else in time."""

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self.held: list[tuple[float, bytes]] = []

    def _cmd_reset(self, frame, now: float) -> bytes:
        was_latched = self.is_estopped
        reply = super()._cmd_reset(frame, now)
        if was_latched:
            return reply
        self.held.append((now + 3000.0, reply))
        return b""

    def _advance(self) -> None:
        super()._advance()
        while self.held and self.held[0][0] <= self.now_ms():
            self._out.append(self.held.pop(0)[1])


def test_a_late_reply_to_reset_is_called_late_not_a_second_estop_reset():
    with serve(_LateResetReply(seed=1)) as handle:
        port = serial.serial_for_url(handle.url, timeout=0.05)
        try:
            report = Checker(port, seed=9, reply_timeout_s=1.0).run(only=["estop"])
        finally:
            port.close()
    estop = report.results[1]
    assert estop.verdict is Verdict.FAIL, "\n".join(report.lines())
    assert estop.detail.startswith("no reply to RESET while not latched within 1.00 s")


def test_a_slow_line_is_kept_alive_while_the_checker_waits_for_replies():
    # 150 ms each way (a 9 600-baud line carrying padded frames): each reply takes 300 ms, more
    # than the 250 ms watchdog. The checker silent while it waited tripped it in every trial.
    with serve(SimulatedRobota(seed=1), latency_ms=150) as handle:
        port = serial.serial_for_url(handle.url, timeout=0.05)
        try:
            rules = ["basic_commands", "trial_and_result", "estop", "watchdog_idle"]
            report = Checker(port, seed=9, reply_timeout_s=2.0).run(only=rules)
        finally:
            port.close()
        n_trips = handle.firmware.n_watchdog_trips
    assert report.is_conforming, "\n".join(report.lines())
    assert n_trips == 2  # the two silences of the watchdog rule, and no other


def test_on_a_uart_the_telemetry_asked_for_fits_half_the_line():
    with serve(SimulatedRobota(seed=1)) as handle:
        port = serial.serial_for_url(handle.url, timeout=0.05)
        try:
            checker = Checker(port, seed=9, reply_timeout_s=2.0, line_baud=9600)
            report = checker.run(only=["telemetry_rate"])
        finally:
            port.close()
    assert report.is_conforming, "\n".join(report.lines())
    assert report.telemetry is not None and report.telemetry.requested_hz == 6


class _UnpluggedOnStrike(SimulatedRobota):
    """Its cable is pulled when a STRIKE arrives (before the reply goes out)."""

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self.pulled = threading.Event()

    def _on_frame(self, frame) -> None:
        if frame.verb == "STRIKE":
            self.pulled.set()  # and no reply: the cable is gone
            return
        super()._on_frame(frame)


@pytest.mark.parametrize("tcp", [False, True], ids=["pty", "tcp"])
def test_after_a_dropped_link_the_checker_reconnects_and_says_so(tcp):
    rules = ["basic_commands", "strike", "refusals", "trial_and_result"]
    with serve(_UnpluggedOnStrike(seed=1), tcp=tcp) as handle:
        port = serial.serial_for_url(handle.url, timeout=0.05)
        checker = Checker(port, seed=9, reply_timeout_s=2.0)

        def unplug_then_replug() -> None:
            handle.firmware.pulled.wait(30)
            handle.disconnect()
            # Plugged back once the checker has seen the cut (or after 5 s, for a checker that
            # never looks).
            with contextlib.suppress(AssertionError):
                wait_until(lambda: getattr(checker, "link_drops", None), timeout_s=5)
            handle.restore()

        cable = threading.Thread(target=unplug_then_replug)
        cable.start()
        try:
            report = checker.run(only=rules)
        finally:
            cable.join()
            port.close()
    results = {r.key: r for r in report.results}
    table = "\n".join(report.lines())
    assert results["strike"].verdict is Verdict.FAIL, table
    assert results["refusals"].verdict is Verdict.PASS, table
    assert "the link dropped" in results["refusals"].detail, table
    assert "reopened" in results["refusals"].detail, table
    assert results["trial_and_result"].verdict is Verdict.PASS, table


class _AckBeforeLaunched(SimulatedRobota):
    """Sends the ACK of LAUNCH and TRIAL before their EVT LAUNCHED (section 6 has a host
    accept either order)."""

    def _on_frame(self, frame) -> None:
        n = len(self._out)
        super()._on_frame(frame)
        if frame.verb in ("LAUNCH", "TRIAL"):
            new = self._out[n:]
            launched = [b for b in new if b" ev=LAUNCHED " in b]
            self._out[n:] = [b for b in new if b not in launched] + launched


def test_an_ack_before_its_launched_event_is_accepted():
    report = _check(_AckBeforeLaunched, only=["launch_retry", "trial_and_result"])
    assert report.is_conforming, "\n".join(report.lines())
