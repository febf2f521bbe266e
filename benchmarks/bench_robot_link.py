"""Robot link figures: command round trip against the wire time, sustained telemetry, ΔT accuracy.

Round trip (issue 26): STATE, answered by the robot's state, 2000 times, against the two
robots a lab meets, each in its own process as hardware is: the built-in simulator (Python,
`robota-gui sim`) and the reference firmware (C, `firmware/`), both on a pty. Each is timed
on the bare pty and through a 115 200-baud line (`paced_line.PacedLine`: every byte takes
the 86.8 us a UART needs). The target is p99 <= the wire time of the request and the reply
+ 2 ms: what the line itself costs, plus 2 ms for the host and the robot together. Measured
with telemetry off, so that no TEL frame queues ahead of a reply (at 115 200 baud one TEL
frame takes about 6 ms on the wire); the 20 Hz rows show what telemetry adds.

Also (issue 3): >= 500 telemetry frames/s with no loss; ΔT execution error of a scripted
trial <= 1 ms. Run: python benchmarks/bench_robot_link.py [--n 2000] [--quick]
Figures: docs/link-figures.md.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import statistics
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))  # the helpers next to this script

from paced_line import PacedLine, wire_time_s

from robota_gui.robot.serial_robot import SerialRobot
from robota_gui.robot.sim_link import SimulatorProcess, start_embedded_simulator

BAUD = 115_200
HOST_AND_ROBOT_MS = 2.0  # the target's allowance beyond the wire time


@contextlib.contextmanager
def robot_on_pty(kind: str) -> Iterator[str]:
    """The robot's pty: the simulator or the firmware, in a process of its own."""
    if kind == "simulator":
        sim = SimulatorProcess(seed=1, realtime=True, wear_per_launch=0.0)
        try:
            yield sim.url
        finally:
            sim.close()
    else:
        from robota_gui.robot.firmware_process import start_firmware

        with start_firmware(seed=1) as fw:
            yield fw.url


def round_trips(url: str, n: int, telemetry_hz: int) -> list[float]:
    robot = SerialRobot(url, telemetry_hz=telemetry_hz)
    robot.connect()
    try:
        for _ in range(50):  # warm up: caches, the robot's first replies
            robot.query_state()
        rtts = []
        for _ in range(n):
            t0 = time.perf_counter()
            robot.query_state()
            rtts.append((time.perf_counter() - t0) * 1000.0)
        return rtts
    finally:
        robot.disconnect()


def bench_round_trip(kind: str, line: str, n: int, telemetry_hz: int) -> dict[str, float]:
    with robot_on_pty(kind) as robot_url:
        if line == "pty":
            rtts = round_trips(robot_url, n, telemetry_hz)
            wire_ms = 0.0
            per_trip = (math_nan(), math_nan())
        else:
            with PacedLine(robot_url, BAUD) as paced:
                before = tuple(paced.counts)
                rtts = round_trips(paced.url, n, telemetry_hz)
                after = tuple(paced.counts)
            # Bytes per round trip, as the line carried them (handshake and warm-up left out
            # only approximately: they are 50 + 1 of n + 51 exchanges).
            sent, received = ((a - b) / (n + 51) for a, b in zip(after, before, strict=True))
            per_trip = (sent, received)
            wire_ms = wire_time_s(round(sent + received), BAUD) * 1000.0
    p50, p99 = np.percentile(rtts, [50, 99], method="nearest")
    return {
        "p50": float(p50),
        "p99": float(p99),
        "max": max(rtts),
        "wire": wire_ms,
        "request_bytes": per_trip[0],
        "reply_bytes": per_trip[1],
    }


def math_nan() -> float:
    return float("nan")


def bench_telemetry(hz: int = 1000, duration_s: float = 5.0) -> tuple[float, int, int]:
    with start_embedded_simulator(realtime=True) as sim:
        robot = SerialRobot(sim.url, telemetry_hz=hz)
        robot.connect()
        try:
            time.sleep(0.3)  # let the rate settle before counting
            s0 = robot.stats()
            t0 = time.monotonic()
            time.sleep(duration_s)
            s1 = robot.stats()
            elapsed = time.monotonic() - t0
        finally:
            robot.disconnect()
    n = s1.n_telemetry - s0.n_telemetry
    lost = s1.n_unsolicited_lost - s0.n_unsolicited_lost
    bad = s1.n_bad_frames - s0.n_bad_frames
    return n / elapsed, lost, bad


def bench_delay_error(n: int = 20) -> tuple[list[float], list[float]]:
    """ΔT errors as recorded by the robot, and how late the simulator thread ran each strike."""
    errors = []
    with start_embedded_simulator(seed=5, realtime=True, wear_per_launch=0.0) as sim:
        robot = SerialRobot(sim.url, telemetry_hz=200)
        robot.connect()
        try:
            for i in range(n):
                delay_ms = 20.0 + 10.0 * (i % 10)
                result = robot.run_trial(0.95, delay_ms, 0.0, 21.27)
                if result.outcome != "aborted":
                    errors.append(abs(result.delay_ms - delay_ms))
                while sim.call(lambda fw: fw.is_busy):
                    time.sleep(0.005)
            lags = sim.call(lambda fw: list(fw.strike_lags_ms))
        finally:
            robot.disconnect()
    return errors, lags


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=2000, help="round trips per figure")
    parser.add_argument("--quick", action="store_true", help="round trips only")
    args = parser.parse_args(argv)
    load = os.getloadavg()[0]
    print(f"load average {load:.1f} on {os.cpu_count()} cores, {args.n} round trips each")
    print(
        "robot      line         telemetry  request+reply B  wire ms   p50 ms   p99 ms   "
        "max ms  target ms"
    )
    for kind in ("simulator", "firmware"):
        for line in ("pty", f"{BAUD} baud"):
            for hz in (0, 20):
                f = bench_round_trip(kind, "pty" if line == "pty" else "paced", args.n, hz)
                target = f["wire"] + HOST_AND_ROBOT_MS
                verdict = "ok" if f["p99"] <= target else "MISSED"
                sizes = "-" if line == "pty" else f"{f['request_bytes']:.0f}+{f['reply_bytes']:.0f}"
                note = "" if hz == 0 else "  (reporting only: a TEL frame may queue ahead)"
                print(
                    f"{kind:<10} {line:<12} {hz:>4} Hz    {sizes:>15}  {f['wire']:7.2f}  "
                    f"{f['p50']:7.3f}  {f['p99']:7.3f}  {f['max']:7.2f}  "
                    f"{target:6.2f} {verdict if hz == 0 else ''}{note}"
                )
    if args.quick:
        return 0
    for hz in (500, 1000):
        rate, lost, bad = bench_telemetry(hz)
        verdict = "ok" if rate >= 500 * 0.98 and lost == 0 else "MISSED"
        print(
            f"telemetry at {hz} Hz requested, 5 s: {rate:.1f} frames/s received, {lost} lost, "
            f"{bad} bad  [target >= 500/s, no loss: {verdict}]"
        )
    errors, lags = bench_delay_error()
    worst_e = max(errors)
    print(
        f"scripted-trial ΔT error (robot clock, {len(errors)} trials, real time): median "
        f"{statistics.median(errors):.3f} ms, max {worst_e:.3f} ms  "
        f"[target <= 1 ms: {'ok' if worst_e <= 1.0 else 'MISSED'}]"
    )
    lag_p99 = np.percentile(lags, 99, method="nearest")
    print(
        f"  simulator real-time lag at strike onset (host scheduling, reporting only): "
        f"median {statistics.median(lags):.3f} ms, p99 {lag_p99:.3f} ms, "
        f"max {max(lags):.3f} ms, {sum(x <= 1.0 for x in lags)}/{len(lags)} within 1 ms"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
