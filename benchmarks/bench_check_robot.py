"""How long `robota-gui check-robot` takes, and what it measures, against the simulator.

Target (issue 13): a few seconds against the built-in simulator, and a bounded run against
a robot that never answers. Peer in the same run: the same checker reading in fixed 10 ms
slices (as its first version did) instead of returning as soon as a reply's bytes arrive.
Run: python benchmarks/bench_check_robot.py [n_runs]
"""

from __future__ import annotations

import statistics
import sys
import time

import serial

from robota_gui.robot import conformance
from robota_gui.robot.conformance import Checker, ConformanceReport
from robota_gui.robot.sim_link import start_embedded_simulator


class _SlicedLink(conformance._Link):
    """The naive reader: every wait reads out a whole 10 ms slice."""

    def pump(self, until_s: float, *, is_done_on_data: bool = False) -> None:
        super().pump(min(until_s, time.monotonic() + 0.01) if is_done_on_data else until_s)


def run_once(
    *, is_sliced: bool = False, is_stalled: bool = False
) -> tuple[ConformanceReport, dict[str, float]]:
    faults = {"is_stalled": True} if is_stalled else None
    with start_embedded_simulator(seed=0, realtime=True, faults=faults) as sim:
        port = serial.serial_for_url(sim.url, timeout=0.05)
        try:
            checker = Checker(port, seed=1, reply_timeout_s=0.5)
            if is_sliced:
                checker.link.__class__ = _SlicedLink
            times: dict[str, float] = {}
            last = [time.monotonic()]

            def progress(result: conformance.CheckResult) -> None:
                now = time.monotonic()
                times[result.key] = now - last[0]
                last[0] = now

            return checker.run(progress=progress), times
        finally:
            port.close()


def main() -> None:
    n_runs = int(sys.argv[1]) if len(sys.argv) > 1 else 3
    for label, sliced in (("checker", False), ("peer: 10 ms read slices", True)):
        durations, p50s, p99s, n_pass = [], [], [], []
        slowest: dict[str, list[float]] = {}
        for _ in range(n_runs):
            report, times = run_once(is_sliced=sliced)
            durations.append(report.duration_s)
            assert report.latency is not None
            p50s.append(report.latency.p50_ms)
            p99s.append(report.latency.p99_ms)
            n_pass.append(len(report.results) - report.n_failed)
            for key, t in times.items():
                slowest.setdefault(key, []).append(t)
        print(
            f"{label}: {statistics.median(durations):.2f} s per run "
            f"(min {min(durations):.2f}, max {max(durations):.2f}, {n_runs} runs), "
            f"{min(n_pass)}-{max(n_pass)} of {len(report.results)} rules pass, "
            f"reply latency p50 {statistics.median(p50s):.2f} ms, "
            f"p99 {statistics.median(p99s):.2f} ms"
        )
        if not sliced:
            top = sorted(slowest.items(), key=lambda kv: -statistics.median(kv[1]))[:5]
            print(
                "  slowest rules (median s, with the settling before the next): "
                + ", ".join(f"{k} {statistics.median(v):.2f}" for k, v in top)
            )
    report, _ = run_once(is_stalled=True)
    print(
        f"robot that never answers: {report.duration_s:.1f} s, "
        f"{report.n_failed} of {len(report.results)} rules FAIL"
    )


if __name__ == "__main__":
    main()
