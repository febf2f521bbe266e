"""`ScriptedInput`: an `InputSource` that replays a timed script or asks a policy callable.

For tests, demos and the simulated volunteers of the experiments. Time comes from an injectable
clock (`ManualClock` for faster-than-real-time runs), so nothing here sleeps.
"""

from __future__ import annotations

import bisect
import itertools
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

from robota_gui.inputs.interface import (
    DEFAULT_TIMEOUT_MS,
    EVENT_KINDS,
    InputError,
    InputEvent,
    InputSample,
    StrikeTrigger,
)


@dataclass(frozen=True)
class ScriptedFrame:
    """What the scripted operator does from `t_s` (seconds after `start()`) until the next frame.

    `is_fresh=False` freezes the input time (a stalled device: motion stops after the timeout);
    `is_connected=False` is an unplugged device; `events` are EVENT_KINDS fired at `t_s`.
    """

    t_s: float
    arm_x: float = 0.0
    arm_y: float = 0.0
    speed: float = 0.5
    is_deadman_held: bool = True
    is_connected: bool = True
    is_fresh: bool = True
    events: tuple[str, ...] = ()


#: A policy gets the seconds since start and returns the frame for now (its t_s is ignored), or
#: None to keep the previous one. Events it returns fire once per call.
Policy = Callable[[float], ScriptedFrame | None]


class ManualClock:
    """A clock that only moves when told: `clock()` reads it, `advance(dt_s)` moves it."""

    def __init__(self, t_s: float = 1000.0) -> None:
        self._t_s = t_s
        self._lock = threading.Lock()

    def __call__(self) -> float:
        with self._lock:
            return self._t_s

    def advance(self, dt_s: float) -> float:
        if dt_s < 0:
            raise ValueError("a clock does not go backwards")
        with self._lock:
            self._t_s += dt_s
            return self._t_s


class ScriptedInput:
    """Replays `script` (frames sorted by t_s) or asks `policy`; implements `InputSource`.

    Input counts as fresh while the script runs; after its last frame it ends: input stops being
    fresh and motion stops once `timeout_ms` has passed (unless `is_held_at_end`).
    """

    def __init__(
        self,
        script: Sequence[ScriptedFrame] | Policy,
        *,
        clock: Callable[[], float] = time.monotonic,
        timeout_ms: float = DEFAULT_TIMEOUT_MS,
        name: str = "Scripted input",
        is_deadman_required: bool = False,
        is_held_at_end: bool = False,
    ) -> None:
        self._policy: Policy | None = None
        self._frames: tuple[ScriptedFrame, ...] = ()
        if callable(script):
            self._policy = script
        else:
            frames = tuple(script)
            if not frames:
                raise InputError("A script needs at least one frame")
            if any(b.t_s < a.t_s for a, b in itertools.pairwise(frames)):
                raise InputError("Script frames must be in time order")
            for frame in frames:
                _check_frame(frame)
            self._frames = frames
        self._clock = clock
        self._timeout_ms = timeout_ms
        self._name = name
        self._is_deadman_required = is_deadman_required
        self._is_held_at_end = is_held_at_end
        self._lock = threading.Lock()
        self._t0: float | None = None
        self._next_frame = 0  # index of the first frame whose events have not fired
        self._current = ScriptedFrame(t_s=0.0)
        self._fresh_t_s = 0.0
        self._events: list[InputEvent] = []
        self._policy_t_s: float | None = None

    @classmethod
    def from_recording(
        cls,
        samples: Sequence[InputSample],
        events: Sequence[InputEvent] = (),
        **kwargs: object,
    ) -> ScriptedInput:
        """Replay what another source produced (times are made relative to the first sample)."""
        if not samples:
            raise InputError("A recording needs at least one sample")
        t_first = samples[0].t_s
        by_time: dict[float, list[str]] = {}
        for event in events:
            if event.kind in EVENT_KINDS:
                by_time.setdefault(max(event.t_s - t_first, 0.0), []).append(event.kind)
        frames = [
            ScriptedFrame(
                t_s=s.t_s - t_first,
                arm_x=s.arm_x,
                arm_y=s.arm_y,
                speed=s.speed,
                is_deadman_held=s.is_motion_allowed,
            )
            for s in samples
        ]
        for t_s, kinds in by_time.items():
            frames.append(_frame_at(frames, t_s, tuple(kinds)))
        frames.sort(key=lambda f: f.t_s)
        return cls(frames, **kwargs)  # type: ignore[arg-type]

    # --- InputSource -------------------------------------------------------------------------
    @property
    def name(self) -> str:
        return self._name

    @property
    def preferred_trigger(self) -> StrikeTrigger:
        return StrikeTrigger.DEFLECTION

    @property
    def state(self) -> str:
        with self._lock:
            if self._t0 is None:
                return f"{self._name}: not started"
            if self._policy is None and self._is_ended(self._clock() - self._t0):
                return f"{self._name}: script ended"
            return f"{self._name}: playing"

    @property
    def is_finished(self) -> bool:
        """True once a script has played its last frame (never for a policy)."""
        with self._lock:
            if self._t0 is None or self._policy is not None:
                return False
            return self._is_ended(self._clock() - self._t0)

    def start(self) -> None:
        with self._lock:
            if self._t0 is not None:
                return
            self._t0 = self._clock()
            self._fresh_t_s = self._t0
            self._advance()

    def stop(self) -> None:
        with self._lock:
            self._t0 = None
            self._next_frame = 0

    def latest(self) -> InputSample:
        with self._lock:
            if self._t0 is None:
                return InputSample(
                    t_s=self._clock(),
                    arm_x=0.0,
                    arm_y=0.0,
                    speed=self._current.speed,
                    is_motion_allowed=False,
                    reason="scripted input not started",
                    source=self._name,
                )
            now = self._advance()
            frame = self._current
            age_ms = (now - self._fresh_t_s) * 1000.0
            reason = ""
            if not frame.is_connected:
                reason = "scripted device removed"
            elif age_ms > self._timeout_ms:
                reason = f"no fresh scripted input for {age_ms:.0f} ms"
            elif self._is_deadman_required and not frame.is_deadman_held:
                reason = "deadman released"
            return InputSample(
                t_s=self._fresh_t_s,
                arm_x=frame.arm_x,
                arm_y=frame.arm_y,
                speed=frame.speed,
                is_motion_allowed=not reason,
                reason=reason,
                is_deadman_held=frame.is_deadman_held,
                is_deadman_required=self._is_deadman_required,
                source=self._name,
                raw_axes=(frame.arm_x, frame.arm_y, frame.speed),
            )

    def drain_events(self) -> list[InputEvent]:
        with self._lock:
            if self._t0 is not None:
                self._advance()
            events, self._events = self._events, []
            return events

    def emit(self, kind: str, **data: object) -> None:
        """Fire an event now (a simulated volunteer pressing a button)."""
        if kind not in EVENT_KINDS:
            raise InputError(f"Unknown input event kind '{kind}'")
        with self._lock:
            self._events.append(self._event(kind, self._clock(), data))

    # --- internals (called with the lock held) -------------------------------------------------
    def _advance(self) -> float:
        assert self._t0 is not None
        now = self._clock()
        elapsed = now - self._t0
        if self._policy is not None:
            if now == self._policy_t_s:
                return now  # asked already at this instant (latest() then drain_events())
            self._policy_t_s = now
            frame = self._policy(elapsed)
            if frame is not None:
                _check_frame(frame)
                self._set_frame(frame, now)
            elif self._current.is_fresh:
                self._fresh_t_s = now
            return now
        upto = bisect.bisect_right([f.t_s for f in self._frames], elapsed)
        for index in range(self._next_frame, upto):
            frame = self._frames[index]
            self._set_frame(frame, self._t0 + frame.t_s)
        self._next_frame = max(self._next_frame, upto)
        if self._current.is_fresh and (self._is_held_at_end or not self._is_ended(elapsed)):
            self._fresh_t_s = now
        return now

    def _set_frame(self, frame: ScriptedFrame, t_s: float) -> None:
        # A fresh frame was being delivered right up to the next frame's time.
        if frame.is_fresh or self._current.is_fresh:
            self._fresh_t_s = t_s
        self._current = frame
        for kind in frame.events:
            data = {"speed": frame.speed} if kind == "launch" else {}
            self._events.append(self._event(kind, t_s, data))

    def _is_ended(self, elapsed: float) -> bool:
        return bool(self._frames) and elapsed > self._frames[-1].t_s

    def _event(self, kind: str, t_s: float, data: dict[str, object]) -> InputEvent:
        return InputEvent(kind=kind, t_s=t_s, source=self._name, data=data)


def _check_frame(frame: ScriptedFrame) -> None:
    if not (-1.0 <= frame.arm_x <= 1.0 and -1.0 <= frame.arm_y <= 1.0):
        raise InputError(f"Scripted arm position must be within -1..1 (frame at {frame.t_s} s)")
    if not 0.0 <= frame.speed <= 1.0:
        raise InputError(f"Scripted speed must be within 0..1 (frame at {frame.t_s} s)")
    unknown = [k for k in frame.events if k not in EVENT_KINDS]
    if unknown:
        raise InputError(f"Unknown input event kind(s) {unknown} (frame at {frame.t_s} s)")


def _frame_at(frames: list[ScriptedFrame], t_s: float, events: tuple[str, ...]) -> ScriptedFrame:
    """A copy of the frame in force at t_s, carrying `events`."""
    before = [f for f in frames if f.t_s <= t_s]
    base = before[-1] if before else frames[0]
    return ScriptedFrame(
        t_s=t_s,
        arm_x=base.arm_x,
        arm_y=base.arm_y,
        speed=base.speed,
        is_deadman_held=base.is_deadman_held,
        events=events,
    )
