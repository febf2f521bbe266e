"""A human session in the real window (offscreen) on the real-time simulator with 200 Hz
telemetry, played through a virtual SDL pad from another thread. Prints:

- the longest GUI event-loop stall (a 2 ms QTimer's largest gap; target ≤ 50 ms),
- the control-loop rate per second (target ≥ 100 Hz sustained; 200 Hz configured),
- joystick-to-robot latency: from the pad change (`set_axis`/`set_button`) to the moment the
  simulated robot received the command (its STRIKE_STARTED / LAUNCHED robot time mapped to the
  host clock; same process, same monotonic clock). Target p99 ≤ 15 ms.

Run:  python benchmarks/bench_gui_session.py [--trials 25]
"""

from __future__ import annotations

import argparse
import itertools
import os
import statistics
import sys
import tempfile
import threading
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")
os.environ.setdefault("SDL_VIDEODRIVER", "dummy")


def _pct(values: list[float], q: float) -> float:
    # "nearest": an observed value, the one the hand-made index round(q * (n - 1)) picked.
    return float(np.percentile(values, 100.0 * q, method="nearest"))


def _line(name: str, values_ms: list[float]) -> str:
    if not values_ms:
        return f"{name}: no samples"
    return (
        f"{name}: p50 {statistics.median(values_ms):6.2f} ms  p99 {_pct(values_ms, 0.99):6.2f} ms"
        f"  max {max(values_ms):6.2f} ms  (n={len(values_ms)})"
    )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser()
    parser.add_argument("--trials", type=int, default=25)
    args = parser.parse_args(argv)

    from PySide6.QtCore import QTimer
    from PySide6.QtWidgets import QApplication

    from robota_gui.app import build_services, freeze_startup_objects
    from robota_gui.config import Config, RobotConfig, SessionsConfig
    from robota_gui.gui.main_window import MainWindow
    from robota_gui.gui.session_dialogs import NewSessionRequest
    from robota_gui.inputs import VirtualJoystick
    from robota_gui.robot.physics import HITTING_THETA1_DEG, HITTING_THETA2_DEG
    from robota_gui.teleop import angles_to_stick

    app = QApplication(sys.argv[:1])
    from robota_gui.gui.gui_gc import GuiThreadCollector

    _collector = GuiThreadCollector(app)  # as the app does (robota_gui.app.run_gui)
    tmp = tempfile.TemporaryDirectory(prefix="robota-bench-")
    config = Config(
        robot=RobotConfig(port="sim", sim_seed=4, sim_wear_per_launch=0.0, telemetry_hz=200),
        sessions=SessionsConfig(root=str(Path(tmp.name) / "sessions")),
    )
    services = build_services(config, profile_dir=Path(tmp.name) / "profiles")
    if services.joystick is None:
        print("SDL joystick layer unavailable:", services.problems)
        return 1
    window = MainWindow(services)
    window.resize(1400, 900)
    window.show()

    def pump_until(cond, timeout_s: float = 10.0) -> None:
        deadline = time.monotonic() + timeout_s
        while not cond():
            if time.monotonic() > deadline:
                raise SystemExit("timed out")
            app.processEvents()
            time.sleep(0.002)

    pump_until(lambda: window.watcher.snapshot().phase == "connected")
    js = services.joystick
    pad = VirtualJoystick.attach(6, 12, name="Bench pad", run_in_sdl=js.call_in_sdl_thread)
    pump_until(lambda: js.profile is not None and services.teleop.active_input is js)
    js.set_profile(replace(js.profile, speed_axis=2), save=False)
    freeze_startup_objects()  # as run_gui does
    window.human_tab.start_new_session(
        NewSessionRequest("B01", "bench", True, args.trials, "", "direct", "auto", 0.0)
    )
    sim = services.connection.simulator
    boot_wall_ms = sim.call(lambda fw: fw._boot_wall_ms)
    robot_times: dict[str, list[float]] = {"launched": [], "strike_started": []}

    def on_event(ev) -> None:
        if ev.kind in robot_times and ev.t_robot_ms is not None:
            # Robot clock -> host monotonic (the simulator's clock is monotonic ms since boot).
            robot_times[ev.kind].append((ev.t_robot_ms + boot_wall_ms) / 1000.0)

    services.connection.subscribe(on_event)
    limits = services.connection.robot.identity.limits
    aim = angles_to_stick(HITTING_THETA1_DEG, HITTING_THETA2_DEG, limits)
    raw_aim = (0.1 + aim[0] * 0.9, -(0.1 + aim[1] * 0.9))
    teleop = services.teleop
    press_times: list[float] = []
    push_times: list[float] = []
    rates: list[float] = []
    done = threading.Event()
    failure: list[str] = []

    def wait(cond, timeout_s: float = 5.0) -> None:
        deadline = time.monotonic() + timeout_s
        while not cond():
            if time.monotonic() > deadline:
                raise TimeoutError(teleop.snapshot().message)
            time.sleep(0.0005)

    def robot_idle() -> bool:
        st = teleop.snapshot().robot_state
        return st is not None and st.launch_arm == "idle"

    def volunteer() -> None:
        try:
            for i in range(args.trials):
                wait(lambda: teleop.snapshot().state == "armed")
                wait(robot_idle)
                pad.set_axis(0, 0.0)
                pad.set_axis(1, 0.0)
                pad.set_axis(2, 2 * 0.96 - 1)
                wait(lambda: abs(js.latest().speed - 0.96) < 0.01)
                n_before = len(robot_times["launched"])
                press_times.append(time.monotonic())
                pad.set_button(0, True)
                wait(lambda n=n_before: len(robot_times["launched"]) > n, 2.0)
                pad.set_button(0, False)
                time.sleep(0.15 + 0.01 * (i % 10))  # the volunteer's reaction time
                n_before = len(robot_times["strike_started"])
                push_times.append(time.monotonic())
                pad.set_axis(0, raw_aim[0])
                pad.set_axis(1, raw_aim[1])
                wait(lambda n=n_before: len(robot_times["strike_started"]) > n, 2.0)
                wait(lambda n=i: len(teleop.snapshot().trials) > n, 5.0)
                pad.set_axis(0, 0.0)
                pad.set_axis(1, 0.0)
        except Exception as exc:
            failure.append(repr(exc))
        finally:
            done.set()

    def rate_sampler() -> None:
        last_n, last_t = teleop.n_ticks, time.monotonic()
        while not done.wait(1.0):
            n, t = teleop.n_ticks, time.monotonic()
            rates.append((n - last_n) / (t - last_t))
            last_n, last_t = n, t

    ticks: list[float] = []
    probe = QTimer()
    probe.setInterval(2)
    probe.timeout.connect(lambda: ticks.append(time.monotonic()))
    probe.start()
    t0 = time.monotonic()
    threading.Thread(target=volunteer, daemon=True).start()
    threading.Thread(target=rate_sampler, daemon=True).start()
    while not done.is_set():
        app.processEvents()
        time.sleep(0.0005)
    elapsed = time.monotonic() - t0
    probe.stop()
    tel_hz = services.connection.robot.stats().telemetry_hz
    n_trials = len(teleop.snapshot().trials)
    window.shutdown()
    pad.detach()
    services.close()
    tmp.cleanup()
    if failure:
        print("volunteer failed:", failure[0])
    gaps = [(b - a) * 1000.0 for a, b in itertools.pairwise(ticks)]
    launch_ms = [
        (r - p) * 1000.0 for p, r in zip(press_times, robot_times["launched"], strict=False)
    ]
    strike_ms = [
        (r - p) * 1000.0 for p, r in zip(push_times, robot_times["strike_started"], strict=False)
    ]
    print(f"session: {n_trials} trials in {elapsed:.1f} s, telemetry {tel_hz:.0f} Hz")
    print(
        f"GUI event loop: longest stall {max(gaps):.1f} ms (2 ms probe timer, "
        f"p99 gap {_pct(gaps, 0.99):.1f} ms, n={len(gaps)})  target ≤ 50 ms"
    )
    worst = sorted(range(len(gaps)), key=gaps.__getitem__)[-3:]
    print(
        "  the three longest, at (s into the run): "
        + ", ".join(f"{gaps[i]:.0f} ms @ {ticks[i] - t0:.1f} s" for i in reversed(worst))
    )
    print(
        f"control loop: min {min(rates):.1f} Hz, mean {statistics.fmean(rates):.1f} Hz over "
        f"{len(rates)} one-second windows  target ≥ 100 Hz"
    )
    print(_line("joystick→robot, stick push → STRIKE received", strike_ms) + "  target p99 ≤ 15 ms")
    print(_line("joystick→robot, button → LAUNCH received", launch_ms))
    print(_line("both", strike_ms + launch_ms))
    return 0 if not failure else 1


if __name__ == "__main__":
    raise SystemExit(main())
