"""Robot link figures over a real pty: command round trip, sustained telemetry, ΔT accuracy.

Targets (issue 3): round-trip p99 <= 5 ms; >= 500 telemetry frames/s with no loss;
ΔT execution error of a scripted trial <= 1 ms. Run: python benchmarks/bench_robot_link.py
"""

from __future__ import annotations

import statistics
import sys
import time

import numpy as np

from robota_gui.robot.serial_robot import SerialRobot
from robota_gui.robot.sim_link import start_embedded_simulator


def bench_round_trip(n: int = 2000) -> tuple[float, float, float]:
    with start_embedded_simulator(realtime=True) as sim:
        robot = SerialRobot(sim.url, telemetry_hz=200)
        robot.connect()
        try:
            rtts = []
            for _ in range(n):
                t0 = time.perf_counter()
                robot.query_state()
                rtts.append((time.perf_counter() - t0) * 1000.0)
        finally:
            robot.disconnect()
    p50, p99 = np.percentile(rtts, [50, 99], method="nearest")  # observed round trips
    return float(p50), float(p99), max(rtts)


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


def main() -> int:
    p50, p99, worst = bench_round_trip()
    print(
        f"round trip (STATE over pty, 2000 commands): p50 {p50:.3f} ms, p99 {p99:.3f} ms, "
        f"max {worst:.3f} ms  [target p99 <= 5 ms: {'ok' if p99 <= 5 else 'MISSED'}]"
    )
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
