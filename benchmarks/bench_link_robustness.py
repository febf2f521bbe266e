"""The host link on a bad day: reply latency while telemetry runs, connecting and finishing
trials through 1 % byte faults, idle and with the CPU saturated by other programs.

Protocol 1.1 ("Robots we did not write"). The robot is the built-in simulator on TCP behind a
fault proxy written here (so the faults do not depend on the simulator's own injection): each
byte from either side is dropped, sent twice, or has one bit flipped with probability 1 %.
"Saturated" runs two busy processes per core beside the benchmark. The robot runs in a process
of its own (`robota-gui sim --tcp 0`), as a real robot would, so the host's figures are the
host's.

Run: python benchmarks/bench_link_robustness.py [--quick]
"""

from __future__ import annotations

import argparse
import os
import random
import select
import socket
import statistics
import subprocess
import sys
import threading
import time
from contextlib import contextmanager

import numpy as np

from robota_gui.robot.interface import RobotError
from robota_gui.robot.serial_robot import SerialRobot

FAULTS = ("none", "drop", "dup", "corrupt")


class FaultProxy:
    """A TCP proxy that damages bytes in both directions (one client at a time)."""

    def __init__(self, target_url: str, fault: str, rate: float, seed: int) -> None:
        host, port = target_url.removeprefix("socket://").rsplit(":", 1)
        self._target = (host, int(port))
        self.fault, self.rate = fault, rate
        self._rng = random.Random(seed)
        self._listener = socket.create_server(("127.0.0.1", 0))
        self.url = f"socket://127.0.0.1:{self._listener.getsockname()[1]}"
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._serve, daemon=True)
        self._thread.start()

    def _damage(self, data: bytes) -> bytes:
        if self.fault == "none" or not data:
            return data
        out = bytearray()
        for b in data:
            if self._rng.random() >= self.rate:
                out.append(b)
            elif self.fault == "dup":
                out += bytes((b, b))
            elif self.fault == "corrupt":
                out.append(b ^ (1 << self._rng.randrange(8)))
            # "drop": nothing
        return bytes(out)

    def _serve(self) -> None:
        while not self._stop.is_set():
            ready, _, _ = select.select([self._listener], [], [], 0.05)
            if not ready:
                continue
            client, _ = self._listener.accept()
            try:
                upstream = socket.create_connection(self._target)
            except OSError:
                client.close()
                continue
            self._pump(client, upstream)

    def _pump(self, client: socket.socket, upstream: socket.socket) -> None:
        peers = {client: upstream, upstream: client}
        try:
            while not self._stop.is_set():
                ready, _, _ = select.select(list(peers), [], [], 0.05)
                for s in ready:
                    data = s.recv(65536)
                    if not data:
                        return
                    peers[s].sendall(self._damage(data))
        except OSError:
            return
        finally:
            client.close()
            upstream.close()

    def close(self) -> None:
        self._stop.set()
        self._thread.join(2.0)
        self._listener.close()


@contextmanager
def robot_process(seed: int, instant: bool):
    """A simulated Robota in its own process on TCP; yields its URL."""
    cmd = [sys.executable, "-m", "robota_gui", "sim", "--tcp", "0", "--seed", str(seed)]
    cmd += ["--parent-pid", str(os.getpid())] + (["--instant"] if instant else [])
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    try:
        assert proc.stdout is not None
        url = proc.stdout.readline().strip()
        if not url.startswith("socket://"):
            raise RuntimeError(f"the simulator did not start: {url!r}")
        yield url
    finally:
        proc.terminate()
        proc.wait(10)


@contextmanager
def cpu_load(is_on: bool):
    procs = []
    if is_on:
        n = 2 * (os.cpu_count() or 1)
        procs = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(n)]
    try:
        yield
    finally:
        for p in procs:
            p.kill()
            p.wait()


def reply_latency(n: int) -> tuple[float, float, float, float, int]:
    """Command round trips (STATE) at about 50 Hz while telemetry runs at 200 Hz; the last
    figure counts commands that got no reply at all."""
    with robot_process(seed=0, instant=False) as url:
        robot = SerialRobot(url, telemetry_hz=200)
        robot.connect()
        try:
            rtts, n_failed = [], 0
            t_start = time.monotonic()
            n0 = robot.stats().n_telemetry
            for _ in range(n):
                t0 = time.perf_counter()
                try:
                    robot.query_state()
                except RobotError:
                    n_failed += 1
                    continue
                rtts.append((time.perf_counter() - t0) * 1000.0)
                time.sleep(0.02)
            tel_hz = (robot.stats().n_telemetry - n0) / (time.monotonic() - t_start)
        finally:
            robot.disconnect()
    p50, p99 = np.percentile(rtts, [50, 99], method="nearest")  # observed round trips
    return float(p50), float(p99), max(rtts), tel_hz, n_failed


def connect_and_trials(
    fault: str, n_connects: int, n_trials: int, seed: int
) -> tuple[int, float, int, int]:
    """Connect attempts that succeed (each a new host), their median time, and scripted
    trials completed (hit/miss) out of those started."""
    ok, times, done, started = 0, [], 0, 0
    with robot_process(seed=seed, instant=True) as url:
        for k in range(n_connects):
            proxy = FaultProxy(url, fault, 0.01, seed * 1000 + k)
            robot = SerialRobot(proxy.url, telemetry_hz=0, reconnect=True)
            try:
                t0 = time.perf_counter()
                try:
                    robot.connect()
                except RobotError:
                    continue
                ok += 1
                times.append(time.perf_counter() - t0)
                per_connect = max(n_trials // n_connects, 1)
                for _ in range(per_connect):
                    started += 1
                    result = robot.run_trial(0.91, 300.0, 0.0, 21.27)
                    done += result.outcome in ("hit", "miss")
            finally:
                robot.disconnect()
                proxy.close()
    return ok, statistics.median(times) if times else float("nan"), done, started


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer repeats")
    parser.add_argument("--connects", type=int, default=None, help="new hosts per fault")
    parser.add_argument("--trials", type=int, default=None, help="scripted trials per fault")
    args = parser.parse_args()
    n_rtt = 150 if args.quick else 500
    n_connects = args.connects or (10 if args.quick else 30)
    n_trials = args.trials or (20 if args.quick else 60)
    print(f"machine: {os.cpu_count()} cores; python {sys.version.split()[0]}", flush=True)
    print(f"\nreply latency (STATE round trip, telemetry asked at 200 Hz), n={n_rtt}", flush=True)
    print(
        f"{'load':<10} {'p50 ms':>8} {'p99 ms':>8} {'max ms':>8} {'TEL Hz':>8} {'no reply':>9}",
        flush=True,
    )
    for loaded in (False, True):
        with cpu_load(loaded):
            p50, p99, worst, hz, n_failed = reply_latency(n_rtt)
        name = "saturated" if loaded else "idle"
        print(f"{name:<10} {p50:8.2f} {p99:8.2f} {worst:8.1f} {hz:8.0f} {n_failed:>9}")
    print(
        f"\nthrough a 1 % byte-fault proxy: {n_connects} new hosts connect, "
        f"{n_trials} scripted trials"
    )
    print(
        f"{'load':<10} {'fault':<8} {'connects':>9} {'median s':>9} {'trials done':>12}", flush=True
    )
    for loaded in (False, True):
        with cpu_load(loaded):
            for i, fault in enumerate(FAULTS):
                ok, t_med, done, started = connect_and_trials(fault, n_connects, n_trials, i + 1)
                name = "saturated" if loaded else "idle"
                print(
                    f"{name:<10} {fault:<8} {ok:>4}/{n_connects:<4} {t_med:9.2f} "
                    f"{done:>6}/{started:<5}"
                )


if __name__ == "__main__":
    main()
