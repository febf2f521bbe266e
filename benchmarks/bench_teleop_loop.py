"""The teleop control loop on a real-time simulated Robota, idle and with the CPU saturated.

Plays `--trials` scripted human trials through `TeleopLoop` (ScriptedVolunteer -> loop ->
SerialRobot -> pty -> simulator, the robot's own 250 ms watchdog) and prints, per condition:
trials saved and aborted by cause and decider, the loop's jitter p99 (how late control ticks
start against their schedule, `TeleopSnapshot.loop_jitter_p99_ms`), the input-to-command
latency p99, and the jitter p99 of a bare 200 Hz sleep loop measured in the same run (the floor
any loop gets from this machine: the ratio says what the teleop loop's own work adds).
Saturated = two busy processes per core, killed at the end.

`--keyboard N` adds the keyboard path (issue 25): N trials on the real `KeyboardInput`, fed by
a thread that beats its heartbeat every 20 ms and presses Space (launch, then strike) as the
window does, played twice per condition: with `stall_allowance_ms=0` (before: every heartbeat
lapse is a lost input) and with the default allowance (after: a stall of the feeding thread
only holds the arm). It prints the trials lost to the input or to a stall, and the longest
stall measured. Run:
    python benchmarks/bench_teleop_loop.py [--trials 30] [--conditions idle,saturated]
        [--keyboard 20]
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

from robota_gui.inputs import KeyboardInput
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


class _KeyboardFeeder:
    """The window's side of the keyboard: a heartbeat every 20 ms; Space when armed, and again
    250 ms after the launch (the button trigger's strike)."""

    def __init__(self, keyboard: KeyboardInput, loop: TeleopLoop) -> None:
        self.keyboard, self.loop = keyboard, loop
        self._done = threading.Event()
        self._thread = threading.Thread(target=self._run, name="window-feeder", daemon=True)

    def __enter__(self) -> _KeyboardFeeder:
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._done.set()
        self._thread.join(timeout=5.0)

    def _tap(self) -> None:
        self.keyboard.press("Space")
        self.keyboard.release("Space")

    def _run(self) -> None:
        launched_at: float | None = None
        while not self._done.wait(0.02):
            self.keyboard.heartbeat()
            state = self.loop.snapshot().state
            if state == "armed" and launched_at is None:
                self._tap()
                launched_at = time.monotonic()
            elif state == "launched" and launched_at and time.monotonic() - launched_at > 0.25:
                self._tap()
                launched_at = 0.0  # struck: wait for the next "armed"
            elif state == "armed" and launched_at == 0.0:
                launched_at = None


def _play_keyboard(n_trials: int, folder: Path, allowance_ms: float | None) -> dict[str, object]:
    sim = start_embedded_simulator(seed=3, realtime=True, wear_per_launch=0.0)
    robot = SerialRobot(sim.url)
    robot.connect()
    writer = SessionStore(folder).create(
        SessionMeta(session_id=f"bench-kb-{time.monotonic_ns()}", kind="human", subject_id="B02")
    )
    keyboard = KeyboardInput()
    keyboard.start()
    options: dict[str, object] = {"review_ms": 0.0, "strike_trigger": "button"}
    if allowance_ms is not None:
        options["stall_allowance_ms"] = allowance_ms
    loop = TeleopLoop(
        FixedRobot(robot), [keyboard], arbiter=ControlArbiter(), settings=TeleopSettings(**options)
    )
    loop.start()
    try:
        with _KeyboardFeeder(keyboard, loop):
            loop.start_session(writer, quota=n_trials)
            records = loop.run_trials(n_trials, timeout_s=30.0 * n_trials)
    finally:
        loop.stop()
        writer.close()
        robot.disconnect()
        sim.close()
    input_causes = ("input_lost", "input_lost_in_swing", "window_stalled")
    return {
        "n_saved": len(records),
        "n_lost": sum(
            1 for r in records if r.outcome == "aborted" and r.abort_cause in input_causes
        ),
        "aborts": dict(
            collections.Counter(str(r.abort_cause) for r in records if r.outcome == "aborted")
        ),
        "stall_ms_max": max((r.extra.get("window_stall_ms_max", 0.0) for r in records), default=0),
    }


def _busy_processes() -> list[subprocess.Popen]:
    n = 2 * (os.cpu_count() or 1)
    return [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(n)]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trials", type=int, default=30)
    parser.add_argument("--conditions", default="idle,saturated")
    parser.add_argument("--keyboard", type=int, default=0, help="keyboard trials per run")
    args = parser.parse_args(argv)
    print(f"{os.cpu_count()} CPUs, load average at start {os.getloadavg()[0]:.1f}")
    with tempfile.TemporaryDirectory() as tmp:
        for condition in args.conditions.split(","):
            busy = _busy_processes() if condition == "saturated" else []
            try:
                floor = _bare_loop_jitter_p99_ms(5.0)
                got = _play(args.trials, Path(tmp))
                keyboard = {
                    label: _play_keyboard(args.keyboard, Path(tmp), allowance)
                    for label, allowance in (("before", 0.0), ("after", None))
                    if args.keyboard > 0
                }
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
            for label, kb in keyboard.items():
                print(
                    f"{'':>11}keyboard {label:>6}: {kb['n_lost']} of {kb['n_saved']} trials "
                    f"lost to the input or a stall, longest stall {kb['stall_ms_max']:.0f} ms, "
                    f"aborted: {kb['aborts'] or 'none'}"
                )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
