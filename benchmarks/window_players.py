"""Players and probes for benchmarks that drive the whole window from a second thread: calls
onto the GUI thread, a keyboard volunteer who types Qt key events into the window, a pad
volunteer on an SDL virtual joystick, a frame counter and an input->robot latency clock.

Benchmark helpers only (nothing in the app imports them). They use the app's public surfaces:
`AppServices` attributes, the window's widgets, `services.teleop.snapshot()`, and read fields
that may not exist yet with `getattr`, so they run before and after the control-core split.
"""

from __future__ import annotations

import bisect
import logging
import math
import threading
import time
from collections.abc import Callable
from concurrent.futures import Future
from dataclasses import dataclass, replace
from typing import Any

from PySide6.QtCore import QEvent, QObject, Qt, Signal
from PySide6.QtGui import QInputDevice, QKeyEvent
from PySide6.QtWidgets import QApplication, QWidget

from robota_gui.inputs import VirtualJoystick
from robota_gui.robot.interface import JointLimits
from robota_gui.teleop import angles_to_stick

log = logging.getLogger(__name__)

#: Pad layout of the virtual joystick (SDL indices): the mapping profile's defaults, plus a
#: throttle axis for the speed so one move sets it.
PAD_N_AXES, PAD_N_BUTTONS = 6, 12
PAD_SPEED_AXIS = 2
PAD_LAUNCH_BUTTON = 0
#: The profile's default deadzone: the pad player undoes it so the shaped stick lands on aim.
PAD_DEADZONE = 0.1


class BenchAborted(Exception):
    """The run was asked to stop (Ctrl-C, SIGTERM) or the window went away."""


class PartFailed(Exception):
    """A part of the benchmark cannot go on; the message says why in words."""


# ------------------------------------------------------------------------- the GUI thread
class GuiCalls(QObject):
    """Runs callables on the GUI thread for another thread and hands back their result.

    Built on the GUI thread; `call(fn)` from any other thread blocks until `fn` ran there (a
    queued signal: the window's own event loop runs it between its other events)."""

    _called = Signal(object)

    def __init__(self) -> None:
        super().__init__()
        self._called.connect(self._run, Qt.ConnectionType.QueuedConnection)

    def _run(self, job: tuple[Callable[[], Any], Future[Any]]) -> None:
        fn, future = job
        if not future.set_running_or_notify_cancel():
            return
        try:
            future.set_result(fn())
        except BaseException as exc:  # handed to the calling thread
            future.set_exception(exc)

    def call(self, fn: Callable[[], Any], timeout_s: float = 30.0) -> Any:
        future: Future[Any] = Future()
        self._called.emit((fn, future))
        return future.result(timeout_s)


class StopFlag:
    """Set by a signal handler; every wait of the players checks it."""

    def __init__(self) -> None:
        self._event = threading.Event()
        self.why = ""

    def set(self, why: str) -> None:
        self.why = why
        self._event.set()

    @property
    def is_set(self) -> bool:
        return self._event.is_set()

    def sleep(self, seconds: float) -> None:
        if self._event.wait(max(seconds, 0.0)):
            raise BenchAborted(self.why)


def wait_for(stop: StopFlag, predicate: Callable[[], object], timeout_s: float, what: str) -> None:
    """Poll `predicate` every 2 ms until true; PartFailed naming `what` on timeout."""
    deadline = time.monotonic() + timeout_s
    while not predicate():
        if time.monotonic() > deadline:
            raise PartFailed(f"timed out after {timeout_s:.0f} s waiting for {what}")
        stop.sleep(0.002)


def prime_key_events() -> None:
    """GUI thread, before a volunteer types from another thread: Qt creates its keyboard
    device (a QObject owned by the application) with the first key event, which must not
    happen on a thread other than the application's."""
    QInputDevice.primaryKeyboard()


# ------------------------------------------------------------------------- probes
_NOTHING_PAINTED = object()


class FrameCounter(QObject):
    """Counts the frames the window composes (its UpdateRequests: one per repaint of any of
    its widgets) and the live view's paints that show something new (a paint of the same
    content, because a neighbour repainted, is not a frame of that view).
    Installed on the window and the view only, not on the application: an application-wide
    filter would add a Python call to every event and load the GUI thread it measures."""

    def __init__(self, window: QWidget) -> None:
        super().__init__()
        self.window = window
        self.n_frames = 0
        self.n_live_paints = 0
        self._view: QObject | None = None
        self._content: Callable[[], object] = lambda: None
        self._last_content: object = _NOTHING_PAINTED
        window.installEventFilter(self)

    def watch(self, view: QObject, content: Callable[[], object]) -> None:
        """Count the paints of `view` whose `content()` (any value) changed since its last
        paint (GUI thread); replaces the previous view."""
        if self._view is not None:
            self._view.removeEventFilter(self)
        self._view, self._content, self._last_content = view, content, _NOTHING_PAINTED
        view.installEventFilter(self)

    def reset(self) -> tuple[int, int]:
        counts = (self.n_frames, self.n_live_paints)
        self.n_frames = self.n_live_paints = 0
        return counts

    def eventFilter(self, watched: QObject, event: QEvent) -> bool:  # Qt override
        kind = event.type()
        if kind == QEvent.Type.UpdateRequest and watched is self.window:
            self.n_frames += 1
        elif kind == QEvent.Type.Paint and watched is self._view:
            content = self._content()
            if content != self._last_content:
                self._last_content = content
                self.n_live_paints += 1
        return super().eventFilter(watched, event)


@dataclass(frozen=True)
class RobotEventSeen:
    kind: str
    t_robot_ms: float
    t_host_s: float


#: A robot report this long after an input does not answer it (the volunteer has long
#: pressed again, or the trial ended without that command).
MAX_LATENCY_S = 2.0
#: The clock mapping may put a report this much before the input that caused it.
CLOCK_SLACK_S = 0.0005


class LatencyClock:
    """Input->robot latency from outside the app: from the moment a volunteer delivered an
    input (posted the key event, moved the pad) to the moment the robot received the
    command, on the robot's own clock (its LAUNCHED / STRIKE_STARTED reports).

    The robot clock is mapped to the host clock by the smallest (host arrival - robot time)
    seen over the part's robot reports and telemetry: that offset includes the fastest
    robot->host transfer, so a latency is over-stated by that (sub-millisecond on a pty).
    """

    def __init__(self, connection: Any) -> None:
        self._lock = threading.Lock()
        self._events: list[RobotEventSeen] = []
        self._inputs: list[tuple[str, float]] = []
        self._offset_ms = math.inf
        subscribe = getattr(connection, "subscribe", None)
        self.is_available = callable(subscribe)
        self._unsubscribe = subscribe(self._on_event) if callable(subscribe) else None

    def close(self) -> None:
        if self._unsubscribe is not None:
            self._unsubscribe()
            self._unsubscribe = None

    def _on_event(self, event: Any) -> None:  # the link's reader thread: record only
        t_robot_ms = getattr(event, "t_robot_ms", None)
        t_host_s = getattr(event, "t_host_s", None)
        if t_robot_ms is None or t_host_s is None:
            return
        seen = RobotEventSeen(str(event.kind), float(t_robot_ms), float(t_host_s))
        with self._lock:
            self._events.append(seen)
            self._offset_ms = min(self._offset_ms, seen.t_host_s * 1000.0 - seen.t_robot_ms)

    def note_state(self, state: Any) -> None:
        """A telemetry sample (from a snapshot): refines the clock offset."""
        t_robot_ms = getattr(state, "t_robot_ms", None)
        t_host_s = getattr(state, "t_host_s", None)
        if t_robot_ms is None or t_host_s is None:
            return
        with self._lock:
            self._offset_ms = min(self._offset_ms, float(t_host_s) * 1000.0 - float(t_robot_ms))

    def note_input(self, kind: str) -> None:
        """The volunteer delivers an input meant to make the robot do `kind` ("launched" or
        "strike_started"); call it just before delivering."""
        with self._lock:
            self._inputs.append((kind, time.monotonic()))

    def reset(self) -> None:
        with self._lock:
            self._events.clear()
            self._inputs.clear()
            self._offset_ms = math.inf

    def latencies_ms(self) -> tuple[list[float], int]:
        """Each input matched to the first robot report of its kind after it and before the
        next input of that kind (within `MAX_LATENCY_S`); and how many inputs had none (the
        command never reached the robot: the trial ended first, or the press was not seen)."""
        with self._lock:
            events, inputs, offset_ms = list(self._events), list(self._inputs), self._offset_ms
        if not math.isfinite(offset_ms):
            return [], len(inputs)
        out: list[float] = []
        n_unanswered = 0
        for kind in ("launched", "strike_started"):
            times = sorted((e.t_robot_ms + offset_ms) / 1000.0 for e in events if e.kind == kind)
            starts = sorted(t for k, t in inputs if k == kind)
            for t_in, t_next in zip(starts, [*starts[1:], math.inf], strict=True):
                j = bisect.bisect_left(times, t_in - CLOCK_SLACK_S)
                if j < len(times) and times[j] < min(t_next, t_in + MAX_LATENCY_S):
                    out.append((times[j] - t_in) * 1000.0)
                else:
                    n_unanswered += 1
        return out, n_unanswered


# ------------------------------------------------------------------------- volunteers
@dataclass(frozen=True)
class PlannedTrial:
    """One scripted trial: launch speed (0..1), the volunteer's reaction from the launch
    press to the strike, and the aim in degrees."""

    speed: float
    reaction_ms: float
    theta1_deg: float
    theta2_deg: float


def is_active_input(services: Any, source: Any) -> bool:
    """True when the control loop drives from `source` (by identity where the loop is in this
    process, else by the input name its snapshot shows)."""
    teleop = services.teleop
    if hasattr(teleop, "active_input"):
        return teleop.active_input is source
    return source is not None and teleop.snapshot().input_name == getattr(source, "name", None)


def _robot_ready(snap: Any) -> bool:
    state = snap.robot_state
    return state is not None and state.launch_arm == "idle" and not state.trial_active


def joint_limits(services: Any) -> Any:
    """The robot's joint limits from its handshake (the defaults if it is not reachable)."""
    robot = getattr(services.connection, "robot", None)
    identity = getattr(robot, "identity", None)
    limits = getattr(identity, "limits", None)
    if limits is None:
        limits = JointLimits()
    return limits


class Volunteer:
    """What both volunteers share: waiting for the trial states and recording the trial."""

    def __init__(self, services: Any, stop: StopFlag, clock: LatencyClock) -> None:
        self.services = services
        self.stop = stop
        self.clock = clock

    @property
    def snap(self) -> Any:
        snap = self.services.teleop.snapshot()
        self.clock.note_state(snap.robot_state)
        return snap

    def wait(self, predicate: Callable[[], object], timeout_s: float, what: str) -> None:
        wait_for(self.stop, predicate, timeout_s, what)

    def wait_ready(self) -> None:
        # A link lost on a busy machine comes back by itself; the volunteer waits for it.
        self.wait(lambda: self.snap.is_robot_connected, 20.0, "the robot link to come back")
        self.wait(lambda: self.snap.state == "armed", 10.0, "the trial state 'armed'")
        self.wait(lambda: _robot_ready(self.snap), 10.0, "the robot to be ready for a ball")

    def finish(self, n_before: int) -> Any:
        """After the strike: wait until the trial is committed; returns its record."""
        self.wait(lambda: self.snap.state != "launched", 6.0, "the end of the ball's flight")
        self.wait(lambda: len(self.snap.trials) > n_before, 10.0, "the trial to be saved")
        return self.snap.trials[-1]

    def play(self, plan: PlannedTrial) -> Any:
        """One trial; returns its committed record."""
        self.wait_ready()
        n_before = len(self.snap.trials)
        self.prepare(plan)
        for _ in range(10):
            self.wait_ready()
            self.clock.note_input("launched")
            t_press = time.monotonic()
            if self.press_launch(n_before):
                break
            if "busy" not in self.snap.message:  # a volunteer presses again after "busy"
                raise PartFailed(f"no launch: {self.snap.message!r} ({self.snap.state})")
        else:
            raise PartFailed(f"no launch after 10 presses: {self.snap.message!r}")
        self.stop.sleep(plan.reaction_ms / 1000.0 - (time.monotonic() - t_press))
        if len(self.snap.trials) == n_before and self.snap.state == "launched":
            self.clock.note_input("strike_started")
            self.strike(plan)
        try:
            return self.finish(n_before)
        finally:
            self.after_trial()

    def prepare(self, plan: PlannedTrial) -> None:
        """Set the speed (and the aim, where it is held) before the launch."""
        raise NotImplementedError

    def press_launch(self, n_before: int) -> bool:
        """Press launch; True once the ball flies."""
        raise NotImplementedError

    def strike(self, plan: PlannedTrial) -> None:
        raise NotImplementedError

    def after_trial(self) -> None:
        """Let go of the controls after the trial (nothing to do by default)."""

    def launched(self, n_before: int, timeout_s: float) -> bool:
        """True once the launch took (or the trial already ended, e.g. aborted at once)."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            snap = self.snap
            if snap.state in ("launched", "striking", "outcome") or len(snap.trials) > n_before:
                return True
            self.stop.sleep(0.002)
        return False


class KeyboardVolunteer(Volunteer):
    """Types into the window as a volunteer does: taps W/S until the colour bar shows the
    speed, holds the arrows until the ghost arm points at the aim, Space to launch, Space again
    after the reaction time to strike. Key events are posted to the window's event queue from
    this thread, so a busy GUI thread delays them as it delays real typing."""

    def __init__(
        self,
        services: Any,
        stop: StopFlag,
        clock: LatencyClock,
        target: QWidget,
        rng: Any,
    ) -> None:
        super().__init__(services, stop, clock)
        self.target = target
        self.rng = rng
        self.limits = joint_limits(services)

    def _post(self, kind: QEvent.Type, key: Qt.Key) -> None:
        QApplication.postEvent(self.target, QKeyEvent(kind, key, Qt.KeyboardModifier.NoModifier))

    def press(self, key: Qt.Key) -> None:
        self._post(QEvent.Type.KeyPress, key)

    def release(self, key: Qt.Key) -> None:
        self._post(QEvent.Type.KeyRelease, key)

    def tap(self, key: Qt.Key) -> None:
        """A finger's tap: down, held 40-90 ms, up."""
        self.press(key)
        self.stop.sleep(float(self.rng.uniform(0.04, 0.09)))
        self.release(key)
        self.stop.sleep(float(self.rng.uniform(0.06, 0.12)))  # between two taps

    def set_speed(self, speed: float) -> None:
        for _ in range(16):
            error = speed - self.snap.speed
            if abs(error) <= 0.045:  # one tap moves the bar about 0.07
                return
            self.tap(Qt.Key.Key_W if error > 0 else Qt.Key.Key_S)
            self.stop.sleep(0.03)  # the bar shows it a frame later

    def _hold_until(self, key: Qt.Key, reached: Callable[[Any], bool]) -> None:
        self.press(key)
        try:
            self.wait(lambda: reached(self.snap), 4.0, f"the aim to follow the {key.name} key")
        finally:
            self.release(key)
        self.stop.sleep(0.08)

    def aim(self, theta1_deg: float, theta2_deg: float) -> None:
        """Hold the arrows until the aim shows the target, as closely as a careful volunteer
        gets it: a press first jumps the stick by a step, so one who is less than a step away
        backs off and comes again."""
        x, y = angles_to_stick(theta1_deg, theta2_deg, self.limits)
        self._aim_axis("arm_x", x, Qt.Key.Key_Right, Qt.Key.Key_Left)
        self._aim_axis("arm_y", y, Qt.Key.Key_Up, Qt.Key.Key_Down)

    def _aim_axis(self, name: str, target: float, more: Qt.Key, less: Qt.Key) -> None:
        close_enough, step = 0.012, 0.05  # stick units; a press steps by `step` at once
        for _ in range(4):
            error = target - getattr(self.snap, name)
            if abs(error) <= close_enough:
                return
            if abs(error) < step + close_enough:
                self.tap(less if error > 0 else more)  # back off, then come again
                continue
            if error > 0:
                self._hold_until(more, lambda s: getattr(s, name) >= target - close_enough / 2)
            else:
                self._hold_until(less, lambda s: getattr(s, name) <= target + close_enough / 2)

    def prepare(self, plan: PlannedTrial) -> None:
        self.set_speed(plan.speed)
        self.aim(plan.theta1_deg, plan.theta2_deg)

    def press_launch(self, n_before: int) -> bool:
        self.tap(Qt.Key.Key_Space)
        return self.launched(n_before, 0.5)

    def strike(self, plan: PlannedTrial) -> None:
        # Space again strikes towards the held aim (the keyboard's "button" trigger).
        self.press(Qt.Key.Key_Space)
        self.stop.sleep(float(self.rng.uniform(0.04, 0.09)))
        self.release(Qt.Key.Key_Space)


class PadVolunteer(Volunteer):
    """Plays through an SDL virtual pad that the app's joystick layer sees as a hotplugged
    device: the throttle sets the speed, button 0 launches, pushing the stick strikes."""

    def __init__(self, services: Any, stop: StopFlag, clock: LatencyClock) -> None:
        super().__init__(services, stop, clock)
        self.js = services.joystick
        self.pad: Any = None
        self.limits = joint_limits(services)

    def plug(self) -> None:
        js = self.js
        if js is None:
            raise PartFailed("the app has no joystick layer (SDL did not start)")
        # Plugged in where SDL runs: this process, or the control core's.
        if hasattr(js, "attach_virtual_pad"):
            self.pad = js.attach_virtual_pad(PAD_N_AXES, PAD_N_BUTTONS, name="Bench pad")
        else:  # a version from before the control core (for the comparison runs)
            self.pad = VirtualJoystick.attach(
                PAD_N_AXES, PAD_N_BUTTONS, name="Bench pad", run_in_sdl=js.call_in_sdl_thread
            )
        self.wait(
            lambda: js.profile is not None and any(d.is_active for d in js.devices()),
            5.0,
            "the joystick layer to see the virtual pad",
        )
        js.set_profile(replace(js.profile, speed_axis=PAD_SPEED_AXIS), save=False)
        # The window picks the pad over the keyboard by itself on its next refresh.
        self.wait(lambda: is_active_input(self.services, js), 5.0, "the pad to be chosen")

    def unplug(self) -> None:
        pad, self.pad = self.pad, None
        if pad is not None and pad.is_attached:
            pad.detach()

    def stick(self, x: float, y: float) -> None:
        """Put the shaped stick at (x, y) in [-1, 1] (undoing the deadzone and y inversion)."""

        def raw(v: float) -> float:
            if v == 0:
                return 0.0
            return (PAD_DEADZONE + abs(v) * (1 - PAD_DEADZONE)) * (1 if v > 0 else -1)

        self.pad.set_axis(0, raw(x))
        self.pad.set_axis(1, -raw(y))

    def prepare(self, plan: PlannedTrial) -> None:
        self.stick(0.0, 0.0)
        self.pad.set_axis(PAD_SPEED_AXIS, 2.0 * plan.speed - 1.0)
        self.wait(lambda: abs(self.snap.speed - plan.speed) < 0.01, 3.0, "the speed to show")

    def press_launch(self, n_before: int) -> bool:
        self.pad.set_button(PAD_LAUNCH_BUTTON, True)
        # SDL keeps only a virtual pad's newest state: a thumb holds the button until the
        # ball flies, or a stalled joystick thread would never see the press.
        try:
            return self.launched(n_before, 1.0)
        finally:
            self.pad.set_button(PAD_LAUNCH_BUTTON, False)

    def strike(self, plan: PlannedTrial) -> None:
        self.stick(*angles_to_stick(plan.theta1_deg, plan.theta2_deg, self.limits))

    def after_trial(self) -> None:
        self.stick(0.0, 0.0)
