"""`KeyboardInput`: the complete keyboard fallback, fed plain key names (no Qt here).

`robota_gui.gui.keyboard_filter.KeyboardFilter` turns Qt key events into `press`/`release`
calls and beats `heartbeat()` from the GUI thread; this module only keeps state.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

from robota_gui.inputs.interface import (
    DEFAULT_TIMEOUT_MS,
    InputEvent,
    InputSample,
    StrikeTrigger,
)


@dataclass(frozen=True)
class KeyBindings:
    """Which keys do what (names compared case-insensitively) and how fast held keys act.

    Arrow keys move a held stick position: one press steps by `arm_step`, holding moves at
    `arm_rate_per_s`; the position stays where it is when the key is released. Speed keys do
    the same for the speed level. `deadman` empty = no deadman (the default for a keyboard).
    """

    arm_left: tuple[str, ...] = ("Left",)
    arm_right: tuple[str, ...] = ("Right",)
    arm_up: tuple[str, ...] = ("Up",)
    arm_down: tuple[str, ...] = ("Down",)
    speed_up: tuple[str, ...] = ("W", "PageUp")
    speed_down: tuple[str, ...] = ("S", "PageDown")
    launch: tuple[str, ...] = ("Space",)
    stop: tuple[str, ...] = ("Escape",)
    label_hit: tuple[str, ...] = ("H",)
    label_miss: tuple[str, ...] = ("M",)
    deadman: tuple[str, ...] = ()
    arm_step: float = 0.05
    arm_rate_per_s: float = 1.0
    speed_step: float = 0.05
    speed_rate_per_s: float = 0.4
    initial_speed: float = 0.5

    def action_for(self, key: str) -> str | None:
        wanted = key.casefold()
        for action in _ACTIONS:
            if any(k.casefold() == wanted for k in getattr(self, action)):
                return action
        return None


_ACTIONS = (
    "arm_left",
    "arm_right",
    "arm_up",
    "arm_down",
    "speed_up",
    "speed_down",
    "launch",
    "stop",
    "label_hit",
    "label_miss",
    "deadman",
)
_EVENT_FOR = {
    "launch": "launch",
    "stop": "stop",
    "label_hit": "label_hit",
    "label_miss": "label_miss",
}
# action -> (state field, direction)
_MOVES = {
    "arm_left": ("x", -1),
    "arm_right": ("x", +1),
    "arm_up": ("y", +1),
    "arm_down": ("y", -1),
    "speed_up": ("speed", +1),
    "speed_down": ("speed", -1),
}


class KeyboardInput:
    """Keyboard `InputSource`. Thread-safe: fed on the GUI thread, polled by teleop.

    Freshness: input is fresh while key events or `heartbeat()` calls keep arriving (the Qt
    filter beats every 20 ms); if the GUI thread stalls for longer than `timeout_ms`, a key
    release may be stuck in its queue, so motion stops.
    """

    def __init__(
        self,
        bindings: KeyBindings | None = None,
        *,
        clock: Callable[[], float] = time.monotonic,
        timeout_ms: float = DEFAULT_TIMEOUT_MS,
        name: str = "Keyboard",
    ) -> None:
        self.bindings = bindings or KeyBindings()
        self._clock = clock
        self._timeout_ms = timeout_ms
        self._name = name
        self._lock = threading.Lock()
        self._held: dict[str, str] = {}  # casefolded key -> action
        self._x = 0.0
        self._y = 0.0
        self._speed = self.bindings.initial_speed
        self._t_update = clock()
        self._t_heard = clock()
        self._events: list[InputEvent] = []
        self._is_running = False

    @property
    def name(self) -> str:
        return self._name

    @property
    def preferred_trigger(self) -> StrikeTrigger:
        return StrikeTrigger.BUTTON  # keys aim a held position; a second press strikes

    @property
    def state(self) -> str:
        if not self._is_running:
            return "Keyboard input stopped"
        b = self.bindings
        return (
            f"Keyboard: {_first(b.arm_left)}/{_first(b.arm_right)}/{_first(b.arm_up)}/"
            f"{_first(b.arm_down)} steer, {_first(b.speed_up)}/{_first(b.speed_down)} speed, "
            f"{_first(b.launch)} launches, {_first(b.stop)} stops, "
            f"{_first(b.label_hit)}/{_first(b.label_miss)} label hit/miss"
        )

    def start(self) -> None:
        with self._lock:
            self._is_running = True
            self._t_heard = self._t_update = self._clock()

    def stop(self) -> None:
        with self._lock:
            self._is_running = False
            self._held.clear()

    # --- feeding (GUI thread) ---------------------------------------------------------------------
    def press(self, key: str) -> bool:
        """A key went down; returns True when it is bound. Repeats while held are ignored."""
        action = self.bindings.action_for(key)
        with self._lock:
            now = self._clock()
            self._t_heard = now
            folded = key.casefold()
            if action is None or folded in self._held:
                return action is not None
            self._integrate(now)
            self._held[folded] = action
            move = _MOVES.get(action)
            if move is not None:
                field, direction = move
                step = self.bindings.speed_step if field == "speed" else self.bindings.arm_step
                self._nudge(field, direction * step)
            kind = _EVENT_FOR.get(action)
            if kind is not None:
                data = {"speed": self._speed} if kind == "launch" else {}
                self._events.append(InputEvent(kind=kind, t_s=now, source=self._name, data=data))
            return True

    def release(self, key: str) -> bool:
        """A key went up; returns True when it is bound."""
        with self._lock:
            now = self._clock()
            self._t_heard = now
            folded = key.casefold()
            if folded not in self._held:
                return self.bindings.action_for(key) is not None
            self._integrate(now)
            del self._held[folded]
            return True

    def release_all(self) -> None:
        """Forget every held key (the window lost focus: their releases will never come)."""
        with self._lock:
            self._integrate(self._clock())
            self._held.clear()

    def heartbeat(self) -> None:
        """The feeding thread is alive and its key state is current."""
        with self._lock:
            self._t_heard = self._clock()

    # --- polling (any thread) ---------------------------------------------------------------------
    def latest(self) -> InputSample:
        with self._lock:
            now = self._clock()
            self._integrate(now)
            deadman_required = bool(self.bindings.deadman)
            deadman = "deadman" in self._held.values()
            age_ms = (now - self._t_heard) * 1000.0
            reason = ""
            if not self._is_running:
                reason = "keyboard input stopped"
            elif age_ms > self._timeout_ms:
                reason = f"no keyboard heartbeat for {age_ms:.0f} ms (window busy?)"
            elif deadman_required and not deadman:
                reason = "deadman released"
            elif "stop" in self._held.values():
                reason = "stop held"
            return InputSample(
                t_s=self._t_heard,
                arm_x=self._x,
                arm_y=self._y,
                speed=self._speed,
                is_motion_allowed=not reason,
                reason=reason,
                is_deadman_held=deadman,
                is_deadman_required=deadman_required,
                source=self._name,
                raw_buttons=tuple(a in self._held.values() for a in _ACTIONS),
            )

    def drain_events(self) -> list[InputEvent]:
        with self._lock:
            events, self._events = self._events, []
            return events

    def held_keys(self) -> tuple[str, ...]:
        with self._lock:
            return tuple(sorted(self._held))

    # --- internals (lock held) --------------------------------------------------------------------
    def _integrate(self, now: float) -> None:
        dt_s = max(now - self._t_update, 0.0)
        self._t_update = now
        if dt_s == 0.0 or not self._held:
            return
        for action in set(self._held.values()):
            move = _MOVES.get(action)
            if move is None:
                continue
            field, direction = move
            rate = (
                self.bindings.speed_rate_per_s if field == "speed" else self.bindings.arm_rate_per_s
            )
            self._nudge(field, direction * rate * dt_s)

    def _nudge(self, field: str, delta: float) -> None:
        if field == "x":
            self._x = min(max(self._x + delta, -1.0), 1.0)
        elif field == "y":
            self._y = min(max(self._y + delta, -1.0), 1.0)
        else:
            self._speed = min(max(self._speed + delta, 0.0), 1.0)


def _first(keys: tuple[str, ...]) -> str:
    return keys[0] if keys else "-"
