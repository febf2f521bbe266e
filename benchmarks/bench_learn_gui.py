"""Heatmap frames per second of the "Robot learns" tab during a fast run, and the longest stall
of the GUI event loop (targets: >= 30 fps, stall <= 50 ms).

    QT_QPA_PLATFORM=offscreen python benchmarks/bench_learn_gui.py [--dims delay,speed]
        [--oracle robot] [--trials 1500] [--seconds 8]
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time


def main(argv: list[str] | None = None) -> int:
    os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--dims", default="delay,speed", choices=("delay", "delay,speed", "all"))
    parser.add_argument("--oracle", default="robot")
    parser.add_argument("--trials", type=int, default=3000)
    parser.add_argument("--seconds", type=float, default=8.0, help="measure at most this long")
    parser.add_argument("--seed", type=int, default=1)
    args = parser.parse_args(argv)

    from PySide6.QtCore import QElapsedTimer, Qt, QTimer
    from PySide6.QtWidgets import QApplication

    from robota_gui.app import build_services
    from robota_gui.config import Config, SessionsConfig
    from robota_gui.experiments.learning_session import LearnSettings
    from robota_gui.gui.learn_tab import LearnTab

    app = QApplication.instance() or QApplication([])
    root = tempfile.mkdtemp(prefix="bench-learn-gui-")
    services = build_services(Config(sessions=SessionsConfig(root=root)), use_joystick=False)
    tab = LearnTab(services)
    tab.resize(1400, 900)
    tab.show()

    # A 1 ms precise timer: any gap well beyond 1 ms is the event loop being blocked.
    clock = QElapsedTimer()
    clock.start()
    gaps: list[float] = []
    last = [clock.nsecsElapsed()]

    def beat() -> None:
        now = clock.nsecsElapsed()
        gaps.append((now - last[0]) / 1e6)
        last[0] = now

    probe = QTimer()
    probe.setTimerType(Qt.TimerType.PreciseTimer)
    probe.setInterval(1)
    probe.timeout.connect(beat)

    settings = LearnSettings(
        dims=args.dims, oracle=args.oracle, n_trials=args.trials, seed=args.seed
    )
    tab.start(settings, fast=True)
    # Measure from the first drawn trial, so the simulator's start-up is not counted.
    deadline = time.monotonic() + 20.0
    while not tab.events and time.monotonic() < deadline:
        app.processEvents()
        time.sleep(0.001)
    redraws0, events0 = tab.view.n_redraws, len(tab.events)
    t0 = time.monotonic()
    last[0] = clock.nsecsElapsed()
    probe.start()
    while time.monotonic() - t0 < args.seconds and tab.is_busy:
        app.processEvents()
        time.sleep(0.0005)
    probe.stop()
    elapsed = time.monotonic() - t0
    redraws = tab.view.n_redraws - redraws0
    n_trials = len(tab.events) - events0
    fps = redraws / elapsed
    stall = max(gaps) if gaps else float("nan")
    gaps_sorted = sorted(gaps)
    p99 = gaps_sorted[int(0.99 * (len(gaps_sorted) - 1))] if gaps else float("nan")
    frame = tab.frame
    print(f"Robot learns tab, fast run, {args.dims}, oracle {args.oracle}")
    print(f"  measured {elapsed:.2f} s: {n_trials} trials drawn ({n_trials / elapsed:.0f}/s)")
    print(f"  heatmap redraws: {redraws} ({fps:.1f} per second; timer cap 30)")
    print(
        f"  event loop: longest stall {stall:.1f} ms, p99 gap {p99:.1f} ms, "
        f"median gap {statistics.median(gaps):.2f} ms over {len(gaps)} beats"
    )
    if frame is not None:
        print(
            f"  drawn at the end: {frame.n_trials} trials, {len(frame.holes)} holes, "
            f"stage {frame.stage}"
        )
    print(
        f"  targets: fps >= 30 {'met' if fps >= 29.5 else 'MISSED'}; "
        f"stall <= 50 ms {'met' if stall <= 50 else 'MISSED'}"
    )
    tab.shutdown()
    services.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
