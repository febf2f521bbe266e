"""The simulator's transport (`sim_link.py`): a TCP robot serving a sequence of clients, and
the byte-level link faults, over real sockets and ptys with pyserial."""

from __future__ import annotations

import itertools
import os
import subprocess
import sys
import time

import pytest
import serial
from robot_test_helpers import wait_until

from robota_gui.robot import SerialRobot
from robota_gui.robot.physics import HITTING_THETA1_DEG, HITTING_THETA2_DEG
from robota_gui.robot.sim_link import SimFaults, parse_faults, start_embedded_simulator
from robota_gui.robot.wire import Frame, FrameParser, encode


def _read_frames_until(port, parser, predicate, timeout_s: float = 3.0) -> list[Frame]:
    frames: list[Frame] = []
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        frames += parser.feed(port.read(4096))
        if any(predicate(f) for f in frames):
            return frames
    raise AssertionError(f"no matching frame within {timeout_s} s; got {frames[-5:]}")


def _is_reply(seq):
    return lambda f: f.verb in ("ACK", "ERR") and f.seq == seq


def test_a_returning_tcp_client_gets_no_stale_bytes():
    with start_embedded_simulator(seed=1, realtime=True, tcp_port=0) as sim:
        first = serial.serial_for_url(sim.url, timeout=0.05)
        first.write(encode(1, "HELLO", {"proto": "1.1", "host": "a", "nonce": "0000000A"}))
        first.write(encode(2, "TELEM", {"hz": 1000}))
        parser = FrameParser()
        _read_frames_until(first, parser, lambda f: f.verb == "TEL")
        # Leave without reading: the robot keeps producing 1000 samples a second for nobody.
        first.close()
        second = serial.serial_for_url(sim.url, timeout=0.05)
        try:
            second.write(encode(777, "PING"))
            frames = _read_frames_until(second, FrameParser(), _is_reply(777))
        finally:
            second.close()
    # (A WATCHDOG event may come first on a loaded machine: news, not a stale byte.)
    assert [f.verb for f in frames if f.get("ev") != "WATCHDOG"] == ["ACK"], (
        "stale telemetry reached the new client"
    )


def test_a_new_tcp_client_is_not_answered_from_the_last_ones_memory():
    with start_embedded_simulator(seed=1, realtime=False, tcp_port=0) as sim:
        hello = encode(1, "HELLO", {"proto": "1.1", "host": "same"})
        sids = []
        for _ in range(2):
            port = serial.serial_for_url(sim.url, timeout=0.05)
            try:
                port.write(hello)
                frames = _read_frames_until(port, FrameParser(), _is_reply(1))
                (ack,) = [f for f in frames if _is_reply(1)(f)]
                sids.append(ack.get("sid"))
            finally:
                port.close()
        assert sids[0] != sids[1]


@pytest.fixture
def sim_tcp_process():
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "1"}
    cmd = [sys.executable, "-m", "robota_gui", "sim", "--tcp", "0", "--seed", "4"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, env=env)
    try:
        assert proc.stdout is not None
        url = proc.stdout.readline().decode().strip()  # printed once it listens
        assert url.startswith("socket://"), url
        yield url
    finally:
        proc.terminate()
        proc.wait(10.0)


def test_one_sim_tcp_process_serves_six_hosts_in_a_row(sim_tcp_process):
    results = []
    for _ in range(6):
        robot = SerialRobot(sim_tcp_process, timeout_s=0.5)
        robot.connect()
        try:
            results.append(
                robot.run_trial(0.91, 300.0, HITTING_THETA1_DEG, HITTING_THETA2_DEG, 5.0)
            )
        finally:
            robot.disconnect()
    assert all(r.outcome in ("hit", "miss") for r in results), results
    # Each host's trial is a new launch, never another host's remembered result.
    launch_times_ms = [r.t_launch_ms for r in results]
    assert all(b > a for a, b in itertools.pairwise(launch_times_ms))


def test_byte_faults_are_parsed_and_validated():
    faults = parse_faults(["dup_rate=0.01", "corrupt_rate=0.02", "drop_rate=0.001"])
    assert (faults.dup_rate, faults.corrupt_rate, faults.drop_rate) == (0.01, 0.02, 0.001)
    with pytest.raises(ValueError, match="dup_rate"):
        SimFaults(dup_rate=1.5)
    with pytest.raises(ValueError, match="corrupt_rate"):
        parse_faults(["corrupt_rate=-1"])


def _pings_through(faults: dict, n: int = 80) -> tuple[bytes, list[Frame], object]:
    """Send `n` PINGs one at a time through a faulty link; return what came back."""
    with start_embedded_simulator(seed=3, realtime=False, faults=faults) as sim:
        port = serial.serial_for_url(sim.url, timeout=0.02)
        raw = bytearray()
        parser = FrameParser()
        frames: list[Frame] = []
        try:
            for seq in range(1, n + 1):
                port.write(encode(seq, "PING"))
                end = time.monotonic() + 0.1
                while time.monotonic() < end:
                    chunk = port.read(4096)
                    raw += chunk
                    frames += parser.feed(chunk)
                    if frames and frames[-1].seq == seq:
                        break
        finally:
            port.close()
        return bytes(raw), frames, sim.stats()


#: The robot's own e-stop button, pressed after its BOOT event: the text before the time.
ESTOP_PREFIX = b"$1 EVT ev=ESTOP why=button t="


def _estop_event_through(faults: dict) -> bytes:
    """The bytes of one EVT ESTOP (the robot's own button) through a faulty link."""
    with start_embedded_simulator(seed=3, realtime=False, faults=faults) as sim:
        # The BOOT event goes into the pty first; opening the port flushes it (pyserial
        # resets the input buffer), so the e-stop event is all the host reads.
        wait_until(lambda: sim.stats().n_bytes_out > 0)
        port = serial.serial_for_url(sim.url, timeout=0.05)
        try:
            sim.press_estop_button()
            raw = bytearray()
            end = time.monotonic() + 3.0
            while time.monotonic() < end:
                chunk = port.read(4096)
                raw += chunk
                if raw and not chunk:
                    break
        finally:
            port.close()
        return bytes(raw)


def test_dup_rate_one_sends_every_byte_twice():
    raw = _estop_event_through({"dup_rate": 1.0})
    assert raw[::2] == raw[1::2]
    (frame,) = FrameParser().feed(raw[::2])
    assert frame.get("ev") == "ESTOP" and frame.seq == 1


def test_corrupt_rate_one_flips_exactly_one_bit_of_every_byte():
    raw = _estop_event_through({"corrupt_rate": 1.0})
    assert len(raw) > len(ESTOP_PREFIX)
    flips = [bin(a ^ b).count("1") for a, b in zip(raw, ESTOP_PREFIX, strict=False)]
    assert flips == [1] * len(ESTOP_PREFIX)
    assert FrameParser().feed(raw) == []


def test_moderate_dup_and_corrupt_rates_lose_some_frames_and_never_misread_one():
    for faults in ({"dup_rate": 0.01}, {"corrupt_rate": 0.01}):
        _raw, frames, stats = _pings_through(faults)
        assert stats.n_bytes_duplicated + stats.n_bytes_corrupted > 0
        frames = [f for f in frames if f.verb != "EVT"]  # the BOOT event
        assert all(f.verb == "ACK" and f.get("cmd") == "PING" for f in frames)
        assert 0 < len(frames) < 80
        seqs = [f.seq for f in frames]
        assert seqs == sorted(set(seqs))  # each reply is a real one, never a misread seq
