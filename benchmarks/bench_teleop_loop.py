"""The teleop control loop on a real-time simulated Robota, idle and with the CPU saturated.

Plays `--trials` scripted human trials through `TeleopLoop` (ScriptedVolunteer -> loop ->
SerialRobot -> pty -> simulator, the robot's own 250 ms watchdog) and prints, per condition:
trials saved and aborted by cause and decider, the loop's jitter p99 (how late control ticks
start against their schedule, `TeleopSnapshot.loop_jitter_p99_ms`), the input-to-command
latency p99, and the jitter p99 of a bare 200 Hz sleep loop measured in the same run (the floor
any loop gets from this machine: the ratio says what the teleop loop's own work adds).
Saturated = two busy processes per core, killed at the end. Run:
    python benchmarks/bench_teleop_loop.py [--trials 30] [--conditions idle,saturated]
"""

from __future__ import annotations

import argparse
import collections
import os
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

from robota_gui.robot.control_arbiter import ControlArbiter
from robota_gui.robot.physics import HITTING_THETA1_DEG, HITTING_THETA2_DEG
from robota_gui.robot.serial_robot import SerialRobot
from robota_gui.robot.sim_link import start_embedded_simulator
from robota_gui.storage import SessionMeta, SessionStore
from robota_gui.teleop import (
    FixedRobot,
    PlannedTrial,
    ScriptedVolunteer,
    TeleopLoop,
    TeleopSettings,
)

PLAN = [
    PlannedTrial(0.97, 250.0, HITTING_THETA1_DEG, HITTING_THETA2_DEG),
    PlannedTrial(0.80, 120.0, -20.0, 0.0),
    PlannedTrial(0.95, 300.0, HITTING_THETA1_DEG, HITTING_THETA2_DEG),
]


def _p99(values: list[float]) -> float:
    # "higher": the observed value at or above the 99 % point, the one this table always showed.
    return float(np.percentile(values, 99, method="higher")) if values else float("nan")


def _bare_loop_jitter_p99_ms(seconds: float, hz: float = 200.0) -> float:
    """A thread that only sleeps to a 200 Hz schedule: its lateness is the machine's floor."""
    lateness: list[float] = []

    def run() -> None:
        period = 1.0 / hz
        next_t = time.monotonic()
        end = next_t + seconds
        while next_t < end:
            lateness.append(max(time.monotonic() - next_t, 0.0) * 1000.0)
            next_t += period
            delay = next_t - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            elif delay < -0.1:
                next_t = time.monotonic()

    thread = threading.Thread(target=run)
    thread.start()
    thread.join()
    return _p99(lateness)


def _play(n_trials: int, folder: Path) -> dict[str, object]:
    sim = start_embedded_simulator(seed=3, realtime=True, wear_per_launch=0.0)
    robot = SerialRobot(sim.url)
    robot.connect()
    store = SessionStore(folder)
    writer = store.create(
        SessionMeta(session_id=f"bench-{time.monotonic_ns()}", kind="human", subject_id="B01")
    )
    volunteer = ScriptedVolunteer(PLAN, robot.identity.limits, is_repeating=True)
    loop = TeleopLoop(
        FixedRobot(robot),
        [volunteer.input],
        arbiter=ControlArbiter(),
        settings=TeleopSettings(review_ms=0.0),
    )
    volunteer.bind(loop).input.start()
    loop.start()
    t0 = time.monotonic()
    try:
        loop.start_session(writer, quota=n_trials)
        records = loop.run_trials(n_trials, timeout_s=30.0 * n_trials)
        snap = loop.snapshot()
    finally:
        loop.stop()
        writer.close()
        robot.disconnect()
        sim.close()
    causes = collections.Counter(
        f"{r.abort_cause}/{r.aborted_by}" for r in records if r.outcome == "aborted"
    )
    return {
        "seconds": time.monotonic() - t0,
        "n_saved": len(records),
        "n_decided": sum(1 for r in records if r.outcome in ("hit", "miss")),
        "aborts": dict(causes),
        "jitter_p99_ms": snap.loop_jitter_p99_ms,
        "latency_p99_ms": snap.command_latency_p99_ms,
        "loop_hz": snap.loop_hz,
    }


def _busy_processes() -> list[subprocess.Popen]:
    n = 2 * (os.cpu_count() or 1)
    return [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(n)]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trials", type=int, default=30)
    parser.add_argument("--conditions", default="idle,saturated")
    args = parser.parse_args(argv)
    print(f"{os.cpu_count()} CPUs, load average at start {os.getloadavg()[0]:.1f}")
    with tempfile.TemporaryDirectory() as tmp:
        for condition in args.conditions.split(","):
            busy = _busy_processes() if condition == "saturated" else []
            try:
                floor = _bare_loop_jitter_p99_ms(5.0)
                got = _play(args.trials, Path(tmp))
            finally:
                for proc in busy:
                    proc.kill()
                for proc in busy:
                    proc.wait()
            jitter = got["jitter_p99_ms"]
            ratio = jitter / floor if jitter is not None and floor > 0 else float("nan")
            print(
                f"{condition:>9}: {got['n_saved']} trials saved in {got['seconds']:.0f} s, "
                f"{got['n_decided']} hit/miss, aborted: {got['aborts'] or 'none'}\n"
                f"{'':>11}loop {got['loop_hz']:.0f} Hz, jitter p99 {jitter:.2f} ms "
                f"(bare 200 Hz sleep loop {floor:.2f} ms, ratio {ratio:.1f}), "
                f"input->command p99 {got['latency_p99_ms']:.2f} ms"
            )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
