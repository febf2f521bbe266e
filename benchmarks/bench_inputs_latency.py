"""Latency from a virtual-joystick change to what the teleop loop sees through `latest()`.

Drives a real SDL virtual pad through a running PygameJoystick and prints p50/p99/max for axis
changes (visible in `latest()`), button presses (a `launch` event from `drain_events()`) and
the axis latency as seen by a 200 Hz poller. Target: p99 ≤ 10 ms. Run:
    python benchmarks/bench_inputs_latency.py [--n 600] [--pump-hz 500]
"""

from __future__ import annotations

import argparse
import os
import random
import statistics
import sys
import threading
import time

import numpy as np

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")

from robota_gui.inputs import PygameJoystick, VirtualJoystick


def _wait(predicate, timeout_s: float = 2.0) -> float:
    t0 = time.perf_counter()
    while not predicate():
        if time.perf_counter() - t0 > timeout_s:
            raise SystemExit("timed out waiting for the joystick; is SDL working?")
        time.sleep(0)  # yield the GIL to the SDL thread, poll again at once
    return time.perf_counter()


def _percentiles(values_ms: list[float]) -> str:
    p50 = statistics.median(values_ms)
    p99 = np.percentile(values_ms, 99, method="nearest")  # an observed latency
    n = len(values_ms)
    return f"p50 {p50:6.2f} ms  p99 {p99:6.2f} ms  max {max(values_ms):6.2f} ms  (n={n})"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=600, help="changes per measurement")
    parser.add_argument("--pump-hz", type=float, default=500.0)
    parser.add_argument("--seed", type=int, default=7)
    args = parser.parse_args(argv)
    rng = random.Random(args.seed)

    with PygameJoystick(pump_hz=args.pump_hz) as joystick:
        pad = VirtualJoystick.attach(4, 8, name="Bench Pad", run_in_sdl=joystick.call_in_sdl_thread)
        _wait(lambda: joystick.latest().is_motion_allowed)
        joystick.drain_events()

        axis_ms: list[float] = []
        value = 0.0
        for _ in range(args.n):
            time.sleep(rng.uniform(0.0, 0.005))  # land at random points of the pump cycle
            value = rng.uniform(0.2, 0.9) if value < 0.1 else rng.uniform(-0.9, -0.2)
            target = round(value * 32767) / 32767
            t0 = time.perf_counter()
            pad.set_axis(0, value)
            t1 = _wait(lambda t=target: abs(joystick.latest().raw_axes[0] - t) < 1e-4)
            axis_ms.append((t1 - t0) * 1000)

        button_ms: list[float] = []
        for _ in range(args.n // 2):
            time.sleep(rng.uniform(0.0, 0.005))
            t0 = time.perf_counter()
            pad.set_button(0, True)
            _wait(lambda: any(e.kind == "launch" for e in joystick.drain_events()))
            button_ms.append((time.perf_counter() - t0) * 1000)
            pad.set_button(0, False)
            _wait(lambda: not joystick.latest().raw_buttons[0])

        # A teleop-like 200 Hz poller on its own thread: adds its own polling delay (≤ 5 ms).
        seen: dict[float, float] = {}
        stop = threading.Event()

        def poller() -> None:
            next_t = time.perf_counter()
            while not stop.is_set():
                raw = joystick.latest().raw_axes[0]
                seen.setdefault(round(raw, 4), time.perf_counter())
                next_t += 0.005
                time.sleep(max(0.0, next_t - time.perf_counter()))

        thread = threading.Thread(target=poller, daemon=True)
        thread.start()
        poll_ms: list[float] = []
        for i in range(args.n // 3):
            target = round((0.2 + 0.7 * i / args.n) * (1 if i % 2 else -1) * 32767) / 32767
            t0 = time.perf_counter()
            pad.set_axis(0, target)
            _wait(lambda t=target: round(t, 4) in seen)
            poll_ms.append((seen[round(target, 4)] - t0) * 1000)
            time.sleep(rng.uniform(0.0, 0.005))
        stop.set()
        thread.join()
        pump_hz = joystick.pump_hz
        pad.detach()

    print(f"PygameJoystick latency, SDL {args.pump_hz:.0f} Hz pump (measured {pump_hz:.0f} Hz)")
    print(f"  axis change -> latest():        {_percentiles(axis_ms)}")
    print(f"  button press -> launch event:   {_percentiles(button_ms)}")
    print(f"  axis change -> 200 Hz poller:   {_percentiles(poll_ms)}")
    p99 = sorted(axis_ms)[round(0.99 * (len(axis_ms) - 1))]
    verdict = "meets" if p99 <= 10.0 else "MISSES"
    print(f"  target p99 <= 10 ms (axis -> latest()): {verdict} ({p99:.2f} ms)")
    return 0 if p99 <= 10.0 else 1


if __name__ == "__main__":
    sys.exit(main())
