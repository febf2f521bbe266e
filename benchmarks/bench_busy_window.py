"""Trials survive a busy computer (issue 15): the whole window, idle and then with two busy loops
per core, in one run on one machine.

The real `MainWindow` on the built-in simulator in real time. In each condition a scripted
volunteer plays human trials by typing Qt key events into the window, then as many through an
SDL virtual pad that pygame sees as a hotplugged device, and the Robot learns tab runs a
learning run on the robot (the simulator judges the hits). Per condition and part it prints:

- trials lost to host starvation: aborted for input loss, heartbeat, watchdog or link
  reasons (counted by the recorded cause where the record has one, else by its reason), with
  every abort reason seen;
- window frames/s (frames the window composed) and the live view's paints/s (the robot
  drawing in the human parts, the density plot in the learning run);
- input->robot command latency p99: the app's own figure (`command_latency_p99_ms`, input
  sample to command sent) and, measured from outside, key event or pad change to the robot's
  receipt on its own clock;
- the control loop's jitter p99 (`loop_jitter_p99_ms` when the snapshot has it, else n/a) and
  its lowest rate.

    python benchmarks/bench_busy_window.py                      # 50/50/100, idle then busy
    python benchmarks/bench_busy_window.py --trials-human 5 --trials-learn 10   # smoke check
    QT_QPA_PLATFORM=xcb DISPLAY=:99 python benchmarks/bench_busy_window.py   # under Xvfb

Figures and how to read them: docs/busy-machine.md.
"""

from __future__ import annotations

import argparse
import collections
import enum
import inspect
import logging
import math
import os
import re
import signal
import sys
import tempfile
import threading
import time
import traceback
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))  # the helpers next to this script

os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")
os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
os.environ.setdefault("SDL_JOYSTICK_ALLOW_BACKGROUND_EVENTS", "1")

import numpy as np
from busy_loops import BusyLoops, load_average, load_words, n_cores, runqueue_wait_s
from PySide6.QtCore import Qt, QTimer, QtMsgType, qInstallMessageHandler
from PySide6.QtWidgets import QApplication
from window_players import (
    BenchAborted,
    FrameCounter,
    GuiCalls,
    KeyboardVolunteer,
    LatencyClock,
    PadVolunteer,
    PartFailed,
    PlannedTrial,
    StopFlag,
    is_active_input,
    prime_key_events,
    wait_for,
)

from robota_gui.app import build_services, freeze_startup_objects
from robota_gui.config import Config, SessionsConfig
from robota_gui.gui.gui_gc import GuiThreadCollector
from robota_gui.gui.main_window import MainWindow
from robota_gui.gui.session_dialogs import NewSessionRequest
from robota_gui.robot.physics import HITTING_THETA1_DEG, HITTING_THETA2_DEG

log = logging.getLogger("bench_busy_window")

#: Trials in a row the volunteer could not play before the part gives up.
MAX_UNPLAYED_IN_ROW = 5
#: Seconds the busy loops run before the first trial of the busy condition, so the scheduler
#: has settled into sharing the cores.
BUSY_RAMP_S = 3.0


class Condition(enum.StrEnum):
    IDLE = "idle"
    BUSY = "busy"


class Part(enum.StrEnum):
    KEYBOARD = "keyboard"
    JOYSTICK = "joystick"
    LEARNING = "learning"


class LossKind(enum.StrEnum):
    """Why an aborted trial was lost: the host starved (what this benchmark counts) or not."""

    INPUT = "input lost"
    WATCHDOG = "robot watchdog"
    LINK = "robot link"
    NO_RESULT = "no result in time"
    OTHER = "other"


#: Words of a recorded abort reason -> loss kind, for records without a cause field.
_REASON_WORDS: tuple[tuple[tuple[str, ...], LossKind], ...] = (
    (("heartbeat", "input lost", "no fresh", "stale", "input gap"), LossKind.INPUT),
    (("watchdog",), LossKind.WATCHDOG),
    (("link", "reconnect", "disconnected", "could not write", "write timeout"), LossKind.LINK),
    (("no result", "timed out", "timeout"), LossKind.NO_RESULT),
)
STARVATION_KINDS = frozenset({LossKind.INPUT, LossKind.WATCHDOG, LossKind.LINK, LossKind.NO_RESULT})


def loss_kind(cause: str | None, reason: str) -> LossKind:
    """The loss kind of an aborted trial: from its recorded cause when there is one (the
    control core names it), else from the words of its reason."""
    for text in (cause or "", reason):
        folded = text.casefold().replace("_", " ")
        for words, kind in _REASON_WORDS:
            if any(w in folded for w in words):
                return kind
    return LossKind.OTHER


def record_decider(record: Any) -> str | None:
    """Who the record says decided the abort: a field the control core may add, else the
    outcome source the trial row carries."""
    found = _record_value(record, ("aborted_by", "decided_by"))
    if found is not None:
        return found
    source = getattr(record, "outcome_source", None)
    return str(source) if source else None


def _record_value(record: Any, names: tuple[str, ...]) -> str | None:
    """The first of `names` the record has as an attribute or in `extra` ("unknown", what a
    row written before the field existed reads as, counts as absent)."""
    extra = getattr(record, "extra", None) or {}
    for name in names:
        value = getattr(record, name, None) or extra.get(name)
        if value and str(value) != "unknown":
            return str(value)
    return None


def record_cause(record: Any) -> str | None:
    """The abort cause a record carries (a field, or in `extra`), if the app records one."""
    return _record_value(record, ("abort_cause", "cause"))


class ReasonGroups:
    """Reasons that differ only in a number ("no keyboard heartbeat for 101 ms", "... 588
    ms") counted as one, shown with the numbers' range."""

    _NUMBER = re.compile(r"\b\d+(?:\.\d+)?\b")  # whole numbers only, not digits in a path

    def __init__(self) -> None:
        self._counts: collections.Counter[str] = collections.Counter()
        self._numbers: dict[str, list[float]] = collections.defaultdict(list)

    def add(self, reason: str) -> None:
        shape = self._NUMBER.sub("#", reason)
        self._counts[shape] += 1
        numbers = self._NUMBER.findall(reason)
        if len(numbers) == 1:
            self._numbers[shape].append(float(numbers[0]))

    @property
    def n(self) -> int:
        return self._counts.total()

    def words(self) -> list[str]:
        out = []
        for shape, n in self._counts.most_common():
            values = self._numbers.get(shape)
            if values and len(values) == n:
                low, high = min(values), max(values)
                span = f"{low:g}" if low == high else f"{low:g}-{high:g}"
                out.append(f"{n} x {shape.replace('#', span)}")
            else:
                out.append(f"{n} x {shape}")
        return out


@dataclass
class PartResult:
    condition: Condition
    part: Part
    n_planned: int
    n_recorded: int = 0
    n_hits: int = 0
    n_lost: int = 0
    #: Trials the volunteer could not play (no launch, the robot gone), by what they saw.
    unplayed: ReasonGroups = field(default_factory=lambda: ReasonGroups())
    aborts: ReasonGroups = field(default_factory=lambda: ReasonGroups())
    lost_by_kind: collections.Counter[str] = field(default_factory=collections.Counter)
    frames_per_s: float = math.nan
    live_paints_per_s: float = math.nan
    app_latency_p99_ms: float | None = None
    is_app_latency_rolling: bool = False  # the snapshot's figure, not the part's own
    measured_latency_p99_ms: float | None = None
    n_latencies: int = 0
    n_unanswered: int = 0  # inputs no robot command followed (see LatencyClock)
    jitter_p99_ms: float | None = None
    loop_hz_min: float | None = None
    gui_wait_pct: float = math.nan  # of the part's time, the GUI thread waited for a CPU
    n_pauses: int = 0  # learning: the run paused with a fault and the operator continued it
    pause_messages: list[str] = field(default_factory=list)
    duration_s: float = 0.0
    load_before: tuple[float, float, float] | None = None
    error: str = ""

    def add_abort(self, reason: str, cause: str | None, decided_by: str | None = None) -> None:
        kind = loss_kind(cause, reason)
        notes = [f"cause: {cause}"] if cause else []
        if decided_by:
            notes.append(f"by {decided_by}")
        label = f"{reason} [{'; '.join(notes)}]" if notes else reason
        self.aborts.add(label)
        if kind in STARVATION_KINDS:
            self.n_lost += 1
            self.lost_by_kind[kind.value] += 1


def percentile(values: list[float], q: float) -> float | None:
    """The ``q`` (a fraction) quantile as the nearest rank (an observed value), None if empty."""
    return float(np.percentile(values, 100.0 * q, method="inverted_cdf")) if values else None


class LoopSampler:
    """Samples the control loop's snapshot figures 10 times a second on its own thread."""

    def __init__(self, services: Any) -> None:
        self.services = services
        self._stop = threading.Event()
        self._lock = threading.Lock()
        self._hz: list[float] = []
        self._jitter: list[float] = []
        self._thread = threading.Thread(target=self._run, name="bench-loop-sampler", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.wait(0.1):
            snap = self.services.teleop.snapshot()
            hz = getattr(snap, "loop_hz", None)
            jitter = getattr(snap, "loop_jitter_p99_ms", None)
            with self._lock:
                if hz:
                    self._hz.append(float(hz))
                if jitter is not None:
                    self._jitter.append(float(jitter))

    def take(self) -> tuple[float | None, float | None]:
        """(lowest loop rate, highest jitter p99) since the last take."""
        with self._lock:
            hz, jitter = self._hz, self._jitter
            self._hz, self._jitter = [], []
        # The first samples of a part still average over the part before it.
        return (min(hz[5:] or hz) if hz else None, max(jitter) if jitter else None)

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2.0)


class CoreMode(enum.StrEnum):
    """Where the control core runs: as `robota-gui` runs it, or inside the window's process."""

    APP = "app"
    INLINE = "inline"


def build_app_services(config: Config, profile_dir: Path, mode: CoreMode) -> tuple[Any, str]:
    """The services as `robota_gui.app.run_gui` builds them (`CoreMode.APP`: the control core
    in its own process and the window's thread niced below it, where this version of the app
    has those), or with the core in this process; and words saying which it got."""
    is_app_way = mode is not CoreMode.INLINE
    accepts_core = "separate_core" in inspect.signature(build_services).parameters
    if not accepts_core:
        return build_services(config, profile_dir=profile_dir), "one process (no control core)"
    services = build_services(config, profile_dir=profile_dir, separate_core=is_app_way)
    if not is_app_way:
        return services, "control core inside the window's process"
    try:
        from robota_gui.core.core_client import lower_gui_thread_priority
    except ImportError:
        return services, "control core in its own process"
    lower_gui_thread_priority()  # as run_gui does, from the thread that runs the window
    return services, "control core in its own process, the window niced below it"


# ------------------------------------------------------------------------- the run
class WindowBench:
    """The window, its services and the players; `run_part` plays one part of a condition."""

    def __init__(self, args: argparse.Namespace, app: Any, tmp: Path) -> None:
        self.args = args
        self.app = app
        base = Config()
        config = replace(
            base,
            robot=replace(base.robot, port="sim", sim_seed=args.seed, sim_realtime=True),
            sessions=SessionsConfig(root=str(tmp / "sessions")),
        )
        self.services, self.core_words = build_app_services(config, tmp / "profiles", args.core)
        self.window = MainWindow(self.services)
        self.window.resize(1400, 900)
        self.window.show()
        freeze_startup_objects()  # as run_gui does
        prime_key_events()
        self.gui = GuiCalls()
        self.stop = StopFlag()
        self.frames = FrameCounter(self.window)
        self.clock = LatencyClock(self.services.connection)
        self.sampler = LoopSampler(self.services)
        self.results: list[PartResult] = []
        self.is_done = False

    def close(self) -> None:
        self.sampler.close()
        self.clock.close()
        self.window.shutdown()
        self.services.close()

    # ----- helpers
    def tab(self, title: str) -> Any:
        tabs = self.window.tabs
        for i in range(tabs.count()):
            if tabs.tabText(i) == title:
                return tabs.widget(i)
        raise RuntimeError(f"the window has no {title!r} tab")

    def show_tab(self, title: str, view: Any, content: Callable[[], object]) -> None:
        """GUI thread: bring the tab to the front, as the operator would, and count the new
        frames of its live view."""
        tab = self.tab(title)
        self.window.tabs.setCurrentWidget(tab)
        self.frames.watch(view, content)

    def connected(self) -> bool:
        return self.window.watcher.snapshot().phase == "connected"

    @contextmanager
    def measured(self, result: PartResult) -> Iterator[None]:
        """Frames, latencies and loop figures over the part."""
        wait_for(self.stop, self.connected, 20.0, "the window to connect to the robot")
        self.gui.call(self.frames.reset)
        self.clock.reset()
        self.sampler.take()
        latencies = getattr(self.services.teleop, "command_latencies_ms", None)
        n_app_latencies = len(latencies()) if callable(latencies) else 0
        gui_tid = threading.main_thread().native_id
        wait0 = runqueue_wait_s(gui_tid)
        t0 = time.monotonic()
        try:
            yield
        finally:
            elapsed = time.monotonic() - t0
            result.duration_s = elapsed
            result.gui_wait_pct = 100.0 * (runqueue_wait_s(gui_tid) - wait0) / elapsed
            n_frames, n_live = self.gui.call(self.frames.reset)
            result.frames_per_s = n_frames / elapsed
            result.live_paints_per_s = n_live / elapsed
            result.loop_hz_min, result.jitter_p99_ms = self.sampler.take()
            if result.part is not Part.LEARNING:
                if callable(latencies):
                    result.app_latency_p99_ms = percentile(latencies()[n_app_latencies:], 0.99)
                else:  # only the app's rolling figure: earlier parts are in it too
                    snap = self.services.teleop.snapshot()
                    result.app_latency_p99_ms = getattr(snap, "command_latency_p99_ms", None)
                    result.is_app_latency_rolling = True
                if self.clock.is_available:  # the robot's reports reach this process
                    measured, result.n_unanswered = self.clock.latencies_ms()
                    result.n_latencies = len(measured)
                    result.measured_latency_p99_ms = percentile(measured, 0.99)

    def plan(self, part: Part, n: int) -> list[Any]:
        """The volunteer's trials: mostly near the paper's success region (a fast ball, the
        hitting pose), one in four a wild try; reaction times of 150-320 ms. Seeded."""
        rng = np.random.default_rng([self.args.seed, list(Part).index(part)])
        trials = []
        for i in range(n):
            if i % 4 == 3:
                # Far enough from the centre that the push starts a strike.
                v, t1, t2 = float(rng.uniform(0.6, 0.9)), -90.0, float(rng.uniform(-90, 0))
            else:
                v, t1, t2 = float(rng.uniform(0.9, 1.0)), HITTING_THETA1_DEG, HITTING_THETA2_DEG
            trials.append(PlannedTrial(round(v, 2), float(rng.integers(150, 320)), t1, t2))
        return trials

    # ----- the parts
    def run_part(self, condition: Condition, part: Part) -> PartResult:
        n = self.args.trials_learn if part is Part.LEARNING else self.args.trials_human
        result = PartResult(condition, part, n, load_before=load_average())
        print(
            f"[{time.strftime('%H:%M:%S')}] {condition} / {part}: {n} trials "
            f"(load {load_words(result.load_before)})",
            flush=True,
        )
        try:
            if part is Part.LEARNING:
                self._learning(result)
            else:
                self._human(result)
        except BenchAborted as exc:
            result.error = f"interrupted ({exc}); the figures cover the part so far"
            self.results.append(result)
            raise
        except Exception as exc:
            result.error = f"{type(exc).__name__}: {exc}"
            log.debug("part failed", exc_info=True)
            print(f"  part failed: {result.error}", flush=True)
        self.results.append(result)
        if self.args.screenshots is not None:
            self._screenshot(result)
        return result

    def _screenshot(self, result: PartResult) -> None:
        """The window as it looks at the end of the part (for a look at what was driven)."""
        folder = self.args.screenshots
        path = folder / f"{result.condition}-{result.part}.png"
        try:
            folder.mkdir(parents=True, exist_ok=True)
            if not self.gui.call(lambda: self.window.grab().save(str(path))):
                raise OSError(f"Qt could not write {path}")
        except (OSError, TimeoutError) as exc:
            log.warning("screenshot not saved: %s", exc)

    def _human(self, result: PartResult) -> None:
        services, window, tab = self.services, self.window, self.window.human_tab
        is_pad = result.part is Part.JOYSTICK
        rng = np.random.default_rng([self.args.seed, 99, int(is_pad)])
        pad = PadVolunteer(services, self.stop, self.clock) if is_pad else None
        if pad is not None:
            pad.plug()
        else:
            # No pad: the window falls back to the keyboard by itself.
            wait_for(
                self.stop,
                lambda: is_active_input(services, services.keyboard),
                5.0,
                "the keyboard to be the active input",
            )

        def start() -> Any:
            # A new frame of the drawing is a paint of a new robot state.
            self.show_tab("Human session", tab.robot_view, lambda: tab.robot_view.state)
            window.activateWindow()
            tab.setFocus(Qt.FocusReason.MouseFocusReason)  # as a click on the tab gives it
            return tab.start_new_session(
                NewSessionRequest(
                    subject_id=f"B-{result.condition}-{result.part}",
                    operator="bench",
                    is_pilot=True,
                    quota=result.n_planned * 10,  # ended by the script, not by the quota
                    notes="benchmarks/bench_busy_window.py",
                    speed_mode="direct",
                    strike_trigger="auto",
                    review_s=0.0,
                )
            )

        if self.gui.call(start) is None:
            raise PartFailed(f"the session did not start: {tab.last_problem}")
        volunteer = pad or KeyboardVolunteer(services, self.stop, self.clock, window, rng)
        try:
            with self.measured(result):
                n_in_row = 0
                for plan in self.plan(result.part, result.n_planned):
                    try:
                        volunteer.play(plan)
                        n_in_row = 0
                    except PartFailed as exc:
                        # The volunteer tries the next trial; five in a row and the part ends.
                        result.unplayed.add(str(exc))
                        n_in_row += 1
                        if n_in_row >= MAX_UNPLAYED_IN_ROW:
                            raise
        finally:
            records = list(services.teleop.snapshot().trials)
            result.n_recorded = len(records)
            result.n_hits = sum(1 for r in records if r.outcome == "hit")
            for record in records:
                if record.outcome == "aborted":
                    result.add_abort(record.reason, record_cause(record), record_decider(record))
            self.gui.call(lambda: tab.end_session(confirm=False))
            if pad is not None:
                pad.unplug()

    def _learning(self, result: PartResult) -> None:
        tab = self.tab("Robot learns")

        def start() -> None:
            view = tab.view
            self.show_tab("Robot learns", view.plot_widget.viewport(), lambda: view.n_redraws)
            for combo, value in ((tab.dims, "delay,speed"), (tab.oracle, "robot")):
                combo.setCurrentIndex(combo.findData(value))
            tab.init.setCurrentIndex(tab.init.findData("random"))
            tab.n_trials.setValue(result.n_planned)
            tab.n_successes.setValue(0)
            tab.seed.setValue(self.args.seed)
            tab.fast.setChecked(False)  # the window's own robot, in real time
            tab.run_button.click()

        self.gui.call(start)
        wait_for(self.stop, lambda: tab.is_busy, 10.0, "the learning run to start")
        # A real-time trial takes a few seconds; the initial points come on top of the run's.
        deadline = time.monotonic() + 15.0 * (result.n_planned + 10) + 60.0
        try:
            with self.measured(result):
                self._follow_run(tab, result, deadline)
        finally:
            events = list(tab.events)
            result.n_recorded = len(events)
            result.n_hits = sum(1 for e in events if e.success)
            for event in events:
                if event.success is None:
                    result.add_abort(event.reason, None)

    def _follow_run(self, tab: Any, result: PartResult, deadline: float) -> None:
        """Watch the run as an operator does until it finishes; press Continue when it
        pauses itself."""

        def is_finished() -> bool:
            snap = tab.snapshot
            return snap is not None and snap.is_done

        while tab.is_busy:
            if time.monotonic() > deadline:
                self.gui.call(tab.stop_button.click)
                raise PartFailed("the learning run did not finish in time; stopped")
            if self.gui.call(lambda: tab.run_button.text() == "Continue"):
                # The run paused itself after aborts in a row: the operator reads the
                # message and presses Continue.
                result.n_pauses += 1
                result.pause_messages.append(self.gui.call(tab.message.text))
                self.gui.call(tab.run_button.click)
            self.stop.sleep(0.25)
        # The tab shows the end on its next redraw tick (its trials before its snapshot).
        try:
            wait_for(self.stop, is_finished, 5.0, "the tab to show the run's end")
        except PartFailed:
            message = self.gui.call(tab.message.text)
            raise PartFailed(f"the run ended without finishing: {message!r}") from None


# ------------------------------------------------------------------------- reporting
def _ms(value: float | None) -> str:
    return "n/a" if value is None or math.isnan(value) else f"{value:.1f}"


def print_table(results: list[PartResult]) -> None:
    header = (
        f"{'condition':<9} {'part':<9} {'trials':>8} {'hits':>4} {'lost':>5} {'aborts':>6} "
        f"{'unplayed':>8} "
        f"{'frames/s':>8} {'view/s':>6} {'app p99':>8} {'meas p99':>8} {'jitter':>7} "
        f"{'loop Hz':>7} {'GUI wait':>8} {'load':>5} {'time s':>7}"
    )
    print()
    print(header)
    print("-" * len(header))
    for r in results:
        print(
            f"{r.condition:<9} {r.part:<9} {f'{r.n_recorded}/{r.n_planned}':>8} {r.n_hits:>4} "
            f"{r.n_lost:>5} {r.aborts.n:>6} {r.unplayed.n:>8} "
            f"{_ms(r.frames_per_s):>8} {_ms(r.live_paints_per_s):>6} "
            f"{_ms(r.app_latency_p99_ms) + ('*' if r.is_app_latency_rolling else ''):>8} "
            f"{_ms(r.measured_latency_p99_ms):>8} "
            f"{_ms(r.jitter_p99_ms):>7} "
            f"{'n/a' if r.loop_hz_min is None else f'{r.loop_hz_min:.0f}':>7} "
            f"{'n/a' if math.isnan(r.gui_wait_pct) else f'{r.gui_wait_pct:.0f}%':>8} "
            f"{'n/a' if r.load_before is None else f'{r.load_before[0]:.1f}':>5} "
            f"{r.duration_s:>7.0f}"
        )
    print(
        "\ntrials: recorded/planned (a learning run also records its 5 initial points and "
        "every aborted trial);\nunplayed: trials the volunteer could not start or finish (listed "
        "below with what they saw);\nlost: aborted for input loss, heartbeat, watchdog, link "
        "or a missing result (host starvation);\naborts: every aborted trial; frames/s: frames "
        "the window composed; view/s: paints of the live view;\napp p99 / meas p99: "
        "input->robot command latency p99 in ms, the app's own figure / key or pad to the "
        "robot's receipt\n(* the app's rolling figure as the part ended: earlier parts count in "
        "it);\njitter: control-loop jitter p99 in ms (n/a: the app does not report "
        "it); loop Hz: the control loop's lowest rate;\nGUI wait: share of the part's time the "
        "window's thread was ready to run but waited for a CPU (how starved it was);\nload: the "
        "1-minute load average as the part began (other programs count too)."
    )
    for r in results:
        lines = []
        if r.n_lost:
            lines.append(
                "lost: " + ", ".join(f"{n} {kind}" for kind, n in r.lost_by_kind.most_common())
            )
        if r.aborts.n:
            lines.append("aborts: " + "; ".join(r.aborts.words()))
        if r.n_pauses:
            lines.append(f"paused {r.n_pauses} x: " + "; ".join(sorted(set(r.pause_messages))))
        if r.n_unanswered:
            lines.append(
                f"{r.n_unanswered} input(s) of {r.n_unanswered + r.n_latencies} no robot "
                "command followed (not in the measured latency)"
            )
        if r.unplayed.n:
            lines.append("not played: " + "; ".join(r.unplayed.words()))
        if r.error:
            lines.append(f"problem: {r.error}")
        if lines:
            print(f"  {r.condition} / {r.part}: " + "\n    ".join(lines))


# ------------------------------------------------------------------------- main
def _qt_message(kind: QtMsgType, _context: object, message: str) -> None:
    """Qt's own messages through logging; the offscreen platform's notice that it cannot
    size windows from hints (once per dialog or window) says nothing about the run."""
    if "propagateSizeHints" in message:
        return
    level = logging.WARNING if kind != QtMsgType.QtDebugMsg else logging.DEBUG
    logging.getLogger("qt").log(level, "%s", message)


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trials-human", type=int, default=50, help="per human part")
    parser.add_argument("--trials-learn", type=int, default=100)
    parser.add_argument(
        "--conditions", default=f"{Condition.IDLE},{Condition.BUSY}", help="idle, busy or both"
    )
    parser.add_argument(
        "--parts",
        default=f"{Part.KEYBOARD},{Part.JOYSTICK},{Part.LEARNING}",
        help="which parts, in this order",
    )
    parser.add_argument(
        "--core",
        type=CoreMode,
        choices=list(CoreMode),
        default=CoreMode.APP,
        help="app: as robota-gui runs (the control core apart where it exists); inline: in "
        "this process (the joystick part needs it while the pad is plugged in this process)",
    )
    parser.add_argument("--loops-per-core", type=int, default=2)
    parser.add_argument("--seed", type=int, default=15)
    parser.add_argument(
        "--screenshots", type=Path, default=None, help="save the window after each part here"
    )
    args = parser.parse_args(argv)
    try:
        args.conditions = [Condition(c.strip()) for c in args.conditions.split(",") if c.strip()]
        args.parts = [Part(p.strip()) for p in args.parts.split(",") if p.strip()]
    except ValueError as exc:
        parser.error(f"{exc}; conditions are {', '.join(Condition)}, parts are {', '.join(Part)}")
    if args.trials_human < 1 or args.trials_learn < 1:
        parser.error("--trials-human and --trials-learn must be at least 1")
    return args


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    qInstallMessageHandler(_qt_message)
    app = QApplication(sys.argv[:1])
    collector = GuiThreadCollector(app)  # as the app does (robota_gui.app.run_gui)
    tmp = tempfile.TemporaryDirectory(prefix="robota-bench-busy-")
    loops = BusyLoops(args.loops_per_core)
    bench: WindowBench | None = None
    failure: list[str] = []
    t_start = time.monotonic()
    load_start = load_average()
    print(
        f"bench_busy_window: {n_cores()} cores, load before the run {load_words(load_start)}, "
        f"Qt platform {os.environ['QT_QPA_PLATFORM']}, conditions "
        f"{','.join(args.conditions)}, parts {','.join(args.parts)}",
        flush=True,
    )
    try:
        bench = WindowBench(args, app, Path(tmp.name))
        print(f"app: {bench.core_words}", flush=True)

        def on_signal(signum: int, _frame: object) -> None:
            assert bench is not None
            bench.stop.set(f"signal {signal.Signals(signum).name}")

        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, on_signal)

        def director() -> None:
            assert bench is not None
            try:
                for condition in args.conditions:
                    if condition is Condition.BUSY:
                        loops.start()
                        print(f"{loops.n_loops} busy loops started: {loops.pids}", flush=True)
                        bench.stop.sleep(BUSY_RAMP_S)
                    try:
                        for part in args.parts:
                            bench.run_part(condition, part)
                    finally:
                        loops.stop()
            except BenchAborted as exc:
                failure.append(f"stopped: {exc}")
            except Exception:
                failure.append(traceback.format_exc())
            finally:
                bench.is_done = True

        # The window's own event loop runs on this (the main) thread, as in the app; the
        # volunteers and the run's control live on a thread of their own.
        thread = threading.Thread(target=director, name="bench-director", daemon=True)
        ender = QTimer()
        ender.setInterval(100)
        ender.timeout.connect(lambda: app.quit() if bench.is_done or bench.stop.is_set else None)
        ender.start()
        thread.start()
        app.exec()
        ender.stop()
        bench.stop.set(bench.stop.why or "the window's event loop ended")
        # The director may be waiting on a call to the GUI thread: keep serving it.
        deadline = time.monotonic() + 30.0
        while thread.is_alive() and time.monotonic() < deadline:
            app.processEvents()
            thread.join(0.02)
    finally:
        loops.stop()
        if bench is not None:
            try:
                bench.close()
            except Exception:
                log.exception("closing the window failed")
        collector.stop()
        tmp.cleanup()
    if bench is not None:
        print_table(bench.results)
    minutes = (time.monotonic() - t_start) / 60.0
    print(f"\nwhole run: {minutes:.1f} min; load at the end {load_words(load_average())}")
    for text in failure:
        print(text)
    return 1 if failure or (bench is not None and any(r.error for r in bench.results)) else 0


def run_safely(fn: Callable[[], int]) -> int:
    try:
        return fn()
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(run_safely(main))
