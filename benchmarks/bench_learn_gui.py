"""Heatmap frames per second of the "Robot learns" tab during a fast run (paints of the plot
showing a new state, not timer ticks), and the longest stall of the window's own event loop from
the press of "run" on (targets, issue 26: >= 25 fps, stall <= 50 ms). Also the GUI thread's CPU and
run-queue wait.

    QT_QPA_PLATFORM=offscreen python benchmarks/bench_learn_gui.py [--dims delay,speed]
        [--oracle robot] [--trials 1500] [--seconds 8] [--adapt] [--busy-per-core 2]

``--busy-per-core N``: N busy loops per core beside it (issue 26 measures with 2), each a
process at normal priority, as a video call or a notebook would be.
"""

from __future__ import annotations

import argparse
import gc
import os
import statistics
import sys
import tempfile
import threading
import time


def _runqueue_wait_s() -> float:
    """Time the calling thread has waited for a CPU (Linux schedstat; nan elsewhere)."""
    try:
        with open(f"/proc/self/task/{threading.get_native_id()}/schedstat") as f:
            return int(f.read().split()[1]) / 1e9
    except (OSError, IndexError, ValueError):
        return float("nan")


def main(argv: list[str] | None = None) -> int:
    os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--dims", default="delay,speed", choices=("delay", "delay,speed", "all"))
    parser.add_argument("--oracle", default="robot")
    parser.add_argument("--trials", type=int, default=3000)
    parser.add_argument("--seconds", type=float, default=8.0, help="measure at most this long")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument(
        "--adapt", action="store_true", help="the learner options for a wearing robot"
    )
    parser.add_argument(
        "--busy-per-core", type=int, default=0, help="busy loops per core beside the window"
    )
    args = parser.parse_args(argv)
    sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
    from busy_loops import BusyLoops, load_average, load_words

    busy = BusyLoops(args.busy_per_core) if args.busy_per_core > 0 else None
    if busy is not None:
        busy.start()
    try:
        return _measure(args, busy)
    finally:
        if busy is not None:
            busy.stop()
        print(f"  load average at the end: {load_words(load_average())}")


def _measure(args: argparse.Namespace, busy) -> int:

    from PySide6.QtCore import QElapsedTimer, QEvent, QObject, Qt, QTimer
    from PySide6.QtWidgets import QApplication

    from robota_gui.app import build_services, freeze_startup_objects
    from robota_gui.config import Config, SessionsConfig
    from robota_gui.experiments.learning_session import LearnSettings
    from robota_gui.gui.learn_tab import LearnTab

    app = QApplication.instance() or QApplication([])
    from robota_gui.learning.blas import blas_thread_counts, one_blas_thread

    one_blas_thread()  # as the app does (robota_gui.app.run_gui)
    from robota_gui.gui.gui_gc import GuiThreadCollector

    _collector = GuiThreadCollector(app)  # as the app does (robota_gui.app.run_gui)
    root = tempfile.mkdtemp(prefix="bench-learn-gui-")
    services = build_services(Config(sessions=SessionsConfig(root=root)), use_joystick=False)
    tab = LearnTab(services)
    tab.resize(1400, 900)
    tab.show()
    freeze_startup_objects()  # as run_gui does

    # A 1 ms precise timer: any gap well beyond 1 ms is the event loop being blocked.
    clock = QElapsedTimer()
    clock.start()
    gaps: list[float] = []
    gap_end: list[float] = []  # when each gap ended, s into the measurement
    gap_cpu: list[float] = []  # the GUI thread's own CPU time within each gap
    last = [clock.nsecsElapsed()]
    clock0 = [last[0]]
    last_cpu = [time.thread_time()]

    gap_gc: list[float] = []  # garbage collection (any thread) within each gap, ms
    gc_ms = [0.0]  # collected since the last beat
    gc_longest: dict[int, float] = {0: 0.0, 1: 0.0, 2: 0.0}
    gc_started = [0.0]

    def on_gc(phase: str, info: dict) -> None:
        if phase == "start":
            gc_started[0] = time.perf_counter()
        else:
            took = (time.perf_counter() - gc_started[0]) * 1e3
            gc_ms[0] += took
            generation = info["generation"]
            gc_longest[generation] = max(gc_longest[generation], took)

    def beat() -> None:
        now = clock.nsecsElapsed()
        cpu = time.thread_time()
        gaps.append((now - last[0]) / 1e6)
        gap_end.append((now - clock0[0]) / 1e9)
        gap_cpu.append((cpu - last_cpu[0]) * 1e3)
        gap_gc.append(gc_ms[0])
        gc_ms[0] = 0.0
        last[0] = now
        last_cpu[0] = cpu

    probe = QTimer()
    probe.setTimerType(Qt.TimerType.PreciseTimer)
    probe.setInterval(1)
    probe.timeout.connect(beat)

    class PaintCounter(QObject):
        """Counts the heatmap's paints that show something new (not timer ticks): a paint
        of the plot after the tab handed it a new state, and the density frames shown."""

        def __init__(self) -> None:
            super().__init__()
            self.n_painted = 0
            self.serials: set[int] = set()
            self._redraws_seen = tab.view.n_redraws

        def eventFilter(self, obj, event) -> bool:  # Qt override
            if event.type() == QEvent.Type.Paint and tab.view.n_redraws != self._redraws_seen:
                self._redraws_seen = tab.view.n_redraws
                self.n_painted += 1
                if tab.frame is not None:
                    self.serials.add(tab.frame.serial)
            return False

    counter = PaintCounter()
    tab.view.plot_widget.viewport().installEventFilter(counter)

    from robota_gui.experiments.learning_session import ADAPT_TO_WEAR_OPTIONS

    settings = LearnSettings(
        dims=args.dims,
        oracle=args.oracle,
        n_trials=args.trials,
        seed=args.seed,
        options=dict(ADAPT_TO_WEAR_OPTIONS) if args.adapt else {},
    )
    # Stalls count from the press of "run": laying the view out for the run is part of it.
    last[0] = clock0[0] = clock.nsecsElapsed()
    last_cpu[0] = time.thread_time()
    gc.callbacks.append(on_gc)
    probe.start()
    tab.start(settings, fast=True)
    # Frames and trials count from the first drawn trial, so the simulator's start-up is not
    # counted in the rates.
    deadline = time.monotonic() + 20.0
    while not tab.events and time.monotonic() < deadline:
        app.processEvents()
        time.sleep(0.001)
    painted0, serials0 = counter.n_painted, set(counter.serials)
    redraws0, ticks0 = tab.view.n_redraws, tab.n_ticks
    events0 = len(tab.events)
    t0 = time.monotonic()
    cpu0, wait0 = time.thread_time(), _runqueue_wait_s()

    # The window's own event loop (as in the app), left when the time is up or the run ends.
    def check_end() -> None:
        if time.monotonic() - t0 >= args.seconds or not tab.is_busy:
            app.quit()

    ender = QTimer()
    ender.setInterval(50)
    ender.timeout.connect(check_end)
    ender.start()
    app.exec()
    ender.stop()
    probe.stop()
    gc.callbacks.remove(on_gc)
    elapsed = time.monotonic() - t0
    gui_cpu_s, gui_wait_s = time.thread_time() - cpu0, _runqueue_wait_s() - wait0
    painted = counter.n_painted - painted0
    n_frames = len(counter.serials - serials0)
    n_trials = len(tab.events) - events0
    fps = painted / elapsed
    stall = max(gaps) if gaps else float("nan")
    gaps_sorted = sorted(gaps)
    p99 = gaps_sorted[int(0.99 * (len(gaps_sorted) - 1))] if gaps else float("nan")
    print(
        f"Robot learns tab, fast run, {args.dims}, oracle {args.oracle}"
        f"{', adapt to wear' if args.adapt else ''}; "
        f"{busy.n_loops if busy is not None else 0} busy loops beside it; BLAS threads "
        f"{blas_thread_counts()}"
    )
    print(f"  measured {elapsed:.2f} s: {n_trials} trials drawn ({n_trials / elapsed:.0f}/s)")
    print(
        f"  heatmap painted with a new state: {painted} ({fps:.1f} per second; timer cap 30), "
        f"{n_frames} distinct density frames ({n_frames / elapsed:.1f} per second); "
        f"{tab.view.n_redraws - redraws0} states handed to the view in "
        f"{tab.n_ticks - ticks0} timer ticks"
    )
    print(
        f"  event loop: longest stall {stall:.1f} ms, p99 gap {p99:.1f} ms, "
        f"median gap {statistics.median(gaps):.2f} ms over {len(gaps)} beats"
    )
    frame = tab.frame
    print(
        f"  GUI thread: {gui_cpu_s:.2f} s of CPU, {gui_wait_s:.2f} s waiting for a CPU "
        f"(the rest of the time idle or waiting for the GIL)"
    )
    worst = sorted(range(len(gaps)), key=gaps.__getitem__, reverse=True)[:3]
    print(
        "  longest stalls (ms, of which GUI-thread CPU / garbage collection; when it ended): "
        + ", ".join(
            f"{gaps[i]:.1f} ({gap_cpu[i]:.1f} / {gap_gc[i]:.1f}) at {gap_end[i]:.2f} s"
            for i in worst
        )
    )
    print(
        "  longest collection by generation (ms): "
        + ", ".join(f"{g}: {gc_longest[g]:.1f}" for g in range(3))
    )
    if tab.message.text():
        print(f"  tab message: {tab.message.text()}")
    if frame is not None:
        print(
            f"  drawn at the end: {frame.n_trials} trials, {len(frame.holes)} holes, "
            f"stage {frame.stage}"
        )
    # A paint shows something new only when the run has made something new: the frames per
    # second cannot exceed the new states per second, which the learner and the robot set.
    # The timer's ticks handled per second are the rate the window itself kept up.
    tick_rate = (tab.n_ticks - ticks0) / elapsed
    states_rate = (tab.view.n_redraws - redraws0) / elapsed
    print(
        f"  window: {tick_rate:.1f} timer ticks handled per second (of 30); the run made "
        f"{n_trials / elapsed:.1f} trials and {n_frames / elapsed:.1f} density frames per "
        f"second, {states_rate:.1f} states per second to draw"
    )
    bound = "" if fps >= 25 else f" (new states: {states_rate:.1f}/s)"
    print(
        f"  targets (issue 26): fps >= 25 {'met' if fps >= 25 else 'MISSED'}{bound}; "
        f"ticks >= 25/s {'met' if tick_rate >= 25 else 'MISSED'}; "
        f"stall <= 50 ms {'met' if stall <= 50 else 'MISSED'}"
    )
    tab.shutdown()
    services.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
