"""The robot's own launch log, and waits on conditions, for the tests that kill the control
core mid-trial."""

from __future__ import annotations

import time
from typing import Any

from robota_gui.robot.simulated_robota import SimulatedRobota


class LoggingRobota(SimulatedRobota):
    """The simulator with its own log: every launch in order (`launches`; teleoperated ones
    have id 0), the scripted ones by id (`launch_log`), each with the record of its end."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        self.launches: list[dict[str, Any]] = []
        self.launch_log: dict[int, dict[str, Any]] = {}
        super().__init__(*args, **kwargs)

    def _launch(self, trial_id, speed, delay_ms, theta1_deg, theta2_deg, now) -> None:
        super()._launch(trial_id, speed, delay_ms, theta1_deg, theta2_deg, now)
        entry = {"id": trial_id, "v": speed, "tl": now}
        self.launches.append(entry)
        if trial_id:
            assert trial_id not in self.launch_log, f"a second launch for id {trial_id}"
            self.launch_log[trial_id] = entry

    def _finish(self, f, outcome, why, t) -> None:
        super()._finish(f, outcome, why, t)
        self.launches[-1].update(self._results.get(f.trial_id, {"out": outcome}))


def wait_until(predicate, timeout_s: float = 60.0, what: str = "condition") -> None:
    deadline = time.monotonic() + timeout_s
    while not predicate():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out waiting for {what}")
        time.sleep(0.005)


def in_flight_for(handle, at_least_ms: float) -> bool:
    """A ball is in flight, launched at least `at_least_ms` ago on the robot clock."""

    def ask(fw: LoggingRobota) -> bool:
        last = fw.launches[-1] if fw.launches else None
        return last is not None and "out" not in last and fw.now_ms() - last["tl"] >= at_least_ms

    return handle.call(ask)
