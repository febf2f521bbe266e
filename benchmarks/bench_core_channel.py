"""Round trip of a call from the window to the control core and back (docs/architecture.md).

Part 1, the real core: `CoreProcess` started as the app starts it, on the built-in simulator;
the window's thread times `ping` (the smallest call), `simulator.stats` (a dataclass back, no
robot I/O) and `robot.query_state` (a robot round trip through the core). p50/p99 in ms.

Part 2, the channel alone, old and new in one run: a child process echoes each message, as the
core reads and answers it. Old: pickles over an authenticated AF_UNIX `Listener`/`Client` (the
channel before issue 29). New: JSON checked and rebuilt by `core_codec` on both sides, over
`multiprocessing.Pipe`. Two messages: a `ping` call and a status push (`CoreStatus` with the
robot's identity, state and link figures). p50/p99 in ms and new/old ratios.

Run: python benchmarks/bench_core_channel.py [--n 2000]
"""

from __future__ import annotations

import argparse
import logging
import multiprocessing
import os
import secrets
import sys
import tempfile
import time
from multiprocessing.connection import Client, Listener, Pipe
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
                "simulator.stats": percentiles_ms(
                    time_calls(lambda: core.call(Target.SIMULATOR, "stats"), n)
                ),
                "robot.query_state": percentiles_ms(
                    time_calls(lambda: core.call(Target.ROBOT, "query_state"), max(n // 4, 1))
                ),
            }
        finally:
            core.close()
    return figures


# ----- part 2: the channel alone, old and new ---------------------------------------------------


def sample_status():
    from robota_gui.core.core_wire import CoreStatus
    from robota_gui.robot.interface import JointLimits, LinkStats, RobotIdentity, RobotState

    identity = RobotIdentity("Robota", "RB-0001", "1.2.0", "1.2", JointLimits(), True, 250, 500)
    state = RobotState(12345.0, 678.9, -30.5, -20.25, "idle", "tracking", False, True, 0.1, None)
    stats = LinkStats(0.8, 199.5, 0, 1, "", 123456, 0, 2)
    return CoreStatus(
        time.monotonic(), "sim", True, identity, state, stats, True, True, None, "keyboard",
        None, 4242,
    )  # fmt: skip


def echo_old(address: str, key: bytes) -> None:
    with Client(address, family="AF_UNIX", authkey=key) as conn:
        while True:
            try:
                conn.send(conn.recv())  # unpickle, pickle: what the old core did per message
            except EOFError:
                return


def echo_new(conn) -> None:
    from robota_gui.core.core_codec import converter
    from robota_gui.core.core_wire import CoreStatus, dumps, loads

    status = converter(CoreStatus)
    while True:
        try:
            message = loads(conn.recv_bytes())
        except EOFError:
            return
        if message[0] == "push":  # decode and encode again: what each side does per push
            message[2] = status.encode(status.decode(message[2]))
        conn.send_bytes(dumps(message))


def bench_channels(n: int) -> dict[str, tuple[float, float]]:
    from robota_gui.core.core_codec import converter
    from robota_gui.core.core_wire import CoreStatus, dumps, loads

    spawn = multiprocessing.get_context("spawn")
    status = sample_status()
    figures: dict[str, tuple[float, float]] = {}

    with tempfile.TemporaryDirectory() as folder:
        key = secrets.token_bytes(32)
        address = str(Path(folder) / "old.sock")
        listener = Listener(address, family="AF_UNIX", authkey=key)
        child = spawn.Process(target=echo_old, args=(address, key), daemon=True)
        child.start()
        conn = listener.accept()
        ping = ("call", 1, "core", "ping", (), {})
        push = ("push", "status", status)
        figures["old ping"] = percentiles_ms(time_calls(lambda: (conn.send(ping), conn.recv()), n))
        figures["old status"] = percentiles_ms(
            time_calls(lambda: (conn.send(push), conn.recv()), n)
        )
        conn.close()
        listener.close()
        child.join(5.0)

    mine, theirs = Pipe(duplex=True)
    child = spawn.Process(target=echo_new, args=(theirs,), daemon=True)
    child.start()
    theirs.close()
    conv = converter(CoreStatus)

    def new_ping() -> None:
        mine.send_bytes(dumps(["call", 1, "core", "ping", [], {}]))
        loads(mine.recv_bytes())

    def new_status() -> None:
        mine.send_bytes(dumps(["push", "status", conv.encode(status)]))
        conv.decode(loads(mine.recv_bytes())[2])

    figures["new ping"] = percentiles_ms(time_calls(new_ping, n))
    figures["new status"] = percentiles_ms(time_calls(new_status, n))
    mine.close()
    child.join(5.0)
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
    channels = bench_channels(args.n)
    for name, (p50, p99) in channels.items():
        sys.stdout.write(f"channel {name:<19} p50 {p50:8.3f}  p99 {p99:8.3f}\n")
    for what in ("ping", "status"):
        (old50, old99), (new50, new99) = channels[f"old {what}"], channels[f"new {what}"]
        sys.stdout.write(
            f"channel {what:<19} new/old p50 {new50 / old50:6.2f}  p99 {new99 / old99:6.2f}\n"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
