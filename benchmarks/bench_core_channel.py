"""Round trip of a call from the window to the control core and back (docs/architecture.md).

Part 1, the real core: `CoreProcess` started as the app starts it, on the built-in simulator;
the window's thread times `ping` (the smallest call), `robot.stats` (a dataclass back, no robot
I/O) and `robot.query_state` (a robot round trip through the core). Prints p50/p99 in ms.

Run: python benchmarks/bench_core_channel.py [--n 2000]
"""

from __future__ import annotations

import argparse
import logging
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from robota_gui.config import Config, RobotConfig, SessionsConfig
from robota_gui.core.control_core import CoreOptions
from robota_gui.core.core_client import CoreProcess
from robota_gui.core.core_wire import Target

log = logging.getLogger("bench_core_channel")


def percentiles_ms(samples_s: list[float]) -> tuple[float, float]:
    p50, p99 = np.percentile(np.asarray(samples_s) * 1000.0, [50, 99])
    return float(p50), float(p99)


def time_calls(fn, n: int) -> list[float]:
    for _ in range(min(50, n)):  # warm up: first calls pay for imports and thread starts
        fn()
    samples = []
    for _ in range(n):
        t0 = time.perf_counter()
        fn()
        samples.append(time.perf_counter() - t0)
    return samples


def bench_core(n: int) -> dict[str, tuple[float, float]]:
    with tempfile.TemporaryDirectory() as root:
        config = Config(
            robot=RobotConfig(port="sim", sim_seed=1, sim_realtime=True),
            sessions=SessionsConfig(root=str(Path(root) / "s")),
        )
        options = CoreOptions(config=config, use_joystick=False, start_teleop=False)
        t0 = time.perf_counter()
        core = CoreProcess(options)
        start_s = time.perf_counter() - t0
        try:
            core.call(Target.CONNECTION, "connect", None, timeout_s=60.0)
            figures = {
                "start (ms, once)": (start_s * 1000.0, start_s * 1000.0),
                "ping": percentiles_ms(time_calls(lambda: core.call(Target.CORE, "ping"), n)),
                "robot.stats": percentiles_ms(
                    time_calls(lambda: core.call(Target.ROBOT, "stats"), n)
                ),
                "robot.query_state": percentiles_ms(
                    time_calls(lambda: core.call(Target.ROBOT, "query_state"), max(n // 4, 1))
                ),
            }
        finally:
            core.close()
    return figures


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=2000, help="calls per figure")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.WARNING)
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    sys.stdout.write(f"load average {load:.1f} on {os.cpu_count()} cores, n={args.n}\n")
    for name, (p50, p99) in bench_core(args.n).items():
        sys.stdout.write(f"core {name:<22} p50 {p50:8.3f}  p99 {p99:8.3f}\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
