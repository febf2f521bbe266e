"""The reference firmware (C) beside the Python simulator, in one run: reply latency of PING
as the host sees it, ΔT execution error of scripted trials, telemetry delivered at 1000 Hz, and
the firmware's RAM (sizeof its state on the host, avr-size on an ATmega2560 when avr-gcc is
installed). Both robots run as child processes on TCP (`robota-gui sim --tcp 0` and
`robota-fw --tcp 0`), and the firmware also on a pty, so the link is the same.
Targets (docs/protocol.md section 10): a reply within 20 ms; ΔT within 1 ms.
Run: python benchmarks/bench_firmware.py [--n 1000]
"""

from __future__ import annotations

import argparse
import os
import re
import statistics
import subprocess
import sys
import tempfile
import time
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import serial

from robota_gui.robot.firmware_process import FIRMWARE_DIR, build_firmware, start_firmware
from robota_gui.robot.physics import HITTING_THETA1_DEG, HITTING_THETA2_DEG
from robota_gui.robot.serial_robot import SerialRobot
from robota_gui.robot.wire import FrameParser, encode


@contextmanager
def python_simulator_on_tcp():
    """`robota-gui sim --tcp 0` as a child process; yields its URL."""
    proc = subprocess.Popen(
        [sys.executable, "-m", "robota_gui", "sim", "--tcp", "0", "--wear-per-launch", "0"],
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        assert proc.stdout is not None
        url = proc.stdout.readline().strip()
        if not url.startswith("socket://"):
            raise SystemExit(f"the simulator did not start: {url!r}")
        yield url
    finally:
        proc.terminate()
        proc.wait(timeout=5)


def ping_round_trips_ms(url: str, n: int) -> list[float]:
    """Send PING, wait for its ACK, n times: the host-side reply latency of the robot."""
    port = serial.serial_for_url(url, baudrate=115200, timeout=1.0)
    parser = FrameParser()
    try:
        port.write(encode(1, "HELLO", {"proto": "1.1", "host": "bench", "nonce": "BE0C0001"}))
        _wait_reply(port, parser, 1)
        out = []
        for i in range(n):
            seq = 2 + i
            t0 = time.perf_counter()
            port.write(encode(seq, "PING"))
            _wait_reply(port, parser, seq)
            out.append((time.perf_counter() - t0) * 1000.0)
        return out
    finally:
        port.close()


def _wait_reply(port, parser: FrameParser, seq: int) -> None:
    deadline = time.monotonic() + 2.0
    while time.monotonic() < deadline:
        for f in parser.feed(port.read(max(1, port.in_waiting))):
            if f.verb in ("ACK", "ERR") and f.seq == seq:
                return
    raise SystemExit(f"no reply to seq {seq}")


def delay_errors_ms(url: str, n: int) -> list[float]:
    robot = SerialRobot(url, telemetry_hz=0)
    robot.connect()
    try:
        errors = []
        for i in range(n):
            want = 200.0 + 10.0 * i
            r = robot.run_trial(0.95, want, HITTING_THETA1_DEG, HITTING_THETA2_DEG)
            errors.append(r.delay_ms - want)
        return errors
    finally:
        robot.disconnect()


def telemetry_rate(url: str, hz: int = 1000, duration_s: float = 3.0) -> tuple[float, int]:
    robot = SerialRobot(url, telemetry_hz=hz)
    robot.connect()
    try:
        time.sleep(0.3)  # past the first samples
        before = robot.stats()
        t0 = time.monotonic()
        time.sleep(duration_s)  # a benchmark measures over a fixed span; not a test wait
        after = robot.stats()
        n = after.n_telemetry - before.n_telemetry
        lost = after.n_unsolicited_lost - before.n_unsolicited_lost
        return n / (time.monotonic() - t0), lost
    finally:
        robot.disconnect()


def ram_figures() -> list[str]:
    with tempfile.TemporaryDirectory() as tmp:
        done = subprocess.run(
            ["make", "-s", "-C", str(FIRMWARE_DIR), f"BUILD={tmp}", "test", "avr"],
            capture_output=True,
            text=True,
            timeout=300,
        )
    lines = [ln for ln in done.stdout.splitlines() if re.match(r"sizeof|Program|Data|avr-gcc", ln)]
    return lines or [done.stdout + done.stderr]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=1000, help="PINGs per robot")
    ap.add_argument("--trials", type=int, default=10, help="scripted trials per robot")
    args = ap.parse_args(argv)
    print(f"cores: {os.cpu_count()}, load average: {os.getloadavg()[0]:.1f}")
    binary = build_firmware(Path(tempfile.mkdtemp()) / "fw")
    rows = {}
    with start_firmware(binary=binary, wear_per_launch=0.0) as fw_pty:
        rows["firmware (C), pty"] = (
            ping_round_trips_ms(fw_pty.url, args.n),
            delay_errors_ms(fw_pty.url, args.trials),
            telemetry_rate(fw_pty.url),
        )
    with start_firmware(binary=binary, wear_per_launch=0.0, tcp_port=0) as fw_tcp:
        rows["firmware (C), tcp"] = (
            ping_round_trips_ms(fw_tcp.url, args.n),
            delay_errors_ms(fw_tcp.url, args.trials),
            telemetry_rate(fw_tcp.url),
        )
    with python_simulator_on_tcp() as url:
        rows["Python simulator, tcp"] = (
            ping_round_trips_ms(url, args.n),
            delay_errors_ms(url, args.trials),
            telemetry_rate(url),
        )
    print(f"\nPING reply latency seen by the host (n={args.n}), ΔT error ({args.trials} trials):")
    base = statistics.median(rows["Python simulator, tcp"][0])
    for name, (rtt, errs, (tel_hz, lost)) in rows.items():
        med = statistics.median(rtt)
        p99 = np.percentile(rtt, 99, method="nearest")  # an observed round trip
        print(
            f"  {name:<22} p50 {med:5.2f} ms  p99 {p99:5.2f} ms  "
            f"max {max(rtt):6.2f} ms  (p50 {med / base:4.2f}x the simulator's)  "
            f"ΔT error max |{max(abs(e) for e in errs):.3f}| ms  "
            f"telemetry {tel_hz:6.1f}/s of 1000, {lost} lost"
        )
    print("\nRAM:")
    for line in ram_figures():
        print("  " + line)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
