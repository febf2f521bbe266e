"""`ScriptedVolunteer`: a minimal machine player for the teleop loop (demos, screenshots, tests,
benchmarks). It watches the loop's snapshot and plays planned trials through a `ScriptedInput`,
exactly as a person would: speed, launch press, stick push after a delay."""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

from robota_gui.inputs.scripted_input import ScriptedFrame, ScriptedInput
from robota_gui.robot.interface import JointLimits
from robota_gui.teleop.stick_mapping import angles_to_stick


@dataclass(frozen=True)
class PlannedTrial:
    """One trial to play: launch speed, how long after the launch to strike (host ms), and
    the end angles to aim at."""

    speed: float
    strike_after_ms: float
    theta1_deg: float
    theta2_deg: float


class ScriptedVolunteer:
    """Plays `plan` (cycled when `is_repeating`) on the loop given to `bind`.

    `input` is the `ScriptedInput` to hand to the `TeleopLoop`. Thread-safe enough for its use:
    it only reads the loop's immutable snapshot.
    """

    def __init__(
        self,
        plan: Sequence[PlannedTrial],
        limits: JointLimits | None = None,
        *,
        clock: Callable[[], float] = time.monotonic,
        name: str = "Scripted volunteer",
        is_repeating: bool = False,
        launch_after_ms: float = 20.0,
    ) -> None:
        if not plan:
            raise ValueError("a volunteer needs at least one planned trial")
        self.plan = tuple(plan)
        self.limits = limits or JointLimits()
        self.is_repeating = is_repeating
        self.launch_after_ms = launch_after_ms
        self.n_launched = 0
        self._loop = None
        self._clock = clock
        self._phase_t_s: float | None = None
        self._phase = ""
        self._has_launched = False
        self._has_struck = False
        self.input = ScriptedInput(self, clock=clock, name=name)

    def bind(self, loop) -> ScriptedVolunteer:
        """Watch `loop` (a `TeleopLoop`); returns self."""
        self._loop = loop
        return self

    def _current(self) -> PlannedTrial | None:
        i = self.n_launched - (1 if self._has_launched else 0)
        if i < 0:
            i = 0
        if i >= len(self.plan):
            if not self.is_repeating:
                return None
            i %= len(self.plan)
        return self.plan[i]

    def __call__(self, elapsed_s: float) -> ScriptedFrame:
        loop = self._loop
        snap = loop.snapshot() if loop is not None else None
        state = snap.state if snap is not None else "idle"
        now = self._clock()
        if state != self._phase:
            self._phase, self._phase_t_s = state, now
            if state == "armed":
                self._has_launched = False
                self._has_struck = False
        since_ms = (now - (self._phase_t_s or now)) * 1000.0
        if state == "armed" and self._has_launched and since_ms > 500.0:
            # The launch was refused (robot busy, STOP latched): press again later.
            self._has_launched = False
            self.n_launched -= 1
            self._phase_t_s = now
            since_ms = 0.0
        plan = self._current()
        if plan is None:
            return ScriptedFrame(0.0, 0.0, 0.0, 0.5)
        aim_x, aim_y = angles_to_stick(plan.theta1_deg, plan.theta2_deg, self.limits)
        centre = ScriptedFrame(0.0, 0.0, 0.0, plan.speed)
        if state == "armed" and not self._has_launched and since_ms >= self.launch_after_ms:
            self._has_launched = True
            self.n_launched += 1
            return ScriptedFrame(0.0, 0.0, 0.0, plan.speed, events=("launch",))
        if state == "launched" and since_ms >= plan.strike_after_ms:
            if snap is not None and snap.strike_trigger == "button":
                events = () if self._has_struck else ("launch",)
                self._has_struck = True
                return ScriptedFrame(0.0, aim_x, aim_y, plan.speed, events=events)
            return ScriptedFrame(0.0, aim_x, aim_y, plan.speed)
        if state == "launched" and snap is not None and snap.strike_trigger == "button":
            return ScriptedFrame(0.0, aim_x, aim_y, plan.speed)  # aim held, strike on a press
        if state == "striking":
            return ScriptedFrame(0.0, aim_x, aim_y, plan.speed)
        return centre
