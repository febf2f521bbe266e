"""A simulated Robota on a virtual clock, for experiments: the simulator's firmware
(`SimulatedRobota`, its physics and wear model) in this process, spoken to in protocol frames
with no pty, no threads and no timeouts. The firmware's instant mode jumps its clock over each
trial, and the host clock it reads never moves, so a trial's outcome depends on the seed and
the trials before it, never on how busy the machine is (issue 25, item 6).

The host side mirrors `SerialRobot.run_trial`: the same clamping and rounding of what is sent,
the same `TrialResult` from the robot's TRIAL_DONE. A real robot, or the window's simulator,
keeps the real-time serial path.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass

from robota_gui.robot.interface import JointLimits, RobotIdentity, TrialResult
from robota_gui.robot.protocol import PROTOCOL_VERSION, identity_from_frame
from robota_gui.robot.simulated_robota import SimulatedRobota
from robota_gui.robot.wear_models import WearModel
from robota_gui.robot.wire import MAX_SEQ, Frame, FrameParser, encode

#: The TEL rate asked for: in instant mode the firmware samples only at a trial's decision
#: (the ball's position at contact or as it passes), whatever the rate.
_TELEMETRY_HZ = 100


class VirtualRobotError(RuntimeError):
    """The in-process firmware answered something a host cannot go on from (a bug, said)."""


@dataclass(frozen=True)
class VirtualTrial:
    """A trial's `TrialResult` and where the ball was when the robot decided it (metres from
    the catapult; None when the robot sent no position): a ball short of the racket plane
    fell short, as a volunteer watching the screen would see."""

    result: TrialResult
    ball_x_m: float | None


class VirtualRobot:
    """Scripted trials on an in-process simulated Robota whose clock is virtual.

    Has what the experiments use of `Robot`: `identity`, `is_connected`, `run_trial`; and
    `play`, which also says where the ball was. Deterministic for (seed, wear, model)."""

    def __init__(
        self,
        seed: int,
        wear_per_launch: float | None = None,
        wear_model: WearModel | str = WearModel.SLOWER_LAUNCHES,
    ) -> None:
        # The host clock stands still: robot time advances only by the firmware's instant
        # jumps over each trial, so the watchdog never sees host silence.
        self.firmware = SimulatedRobota(
            seed=seed,
            wear_per_launch=wear_per_launch,
            instant=True,
            clock_ms=lambda: 0.0,
            wear_model=wear_model,
        )
        self._parser = FrameParser()
        self._seq = 0
        self._trial_id = 0
        self._session_id = ""
        self.identity: RobotIdentity | None = None
        self.is_connected = False

    def connect(self) -> RobotIdentity:
        """HELLO and telemetry on, as the serial driver's handshake; returns the identity."""
        ack = self._request("HELLO", {"proto": PROTOCOL_VERSION})
        self.identity = identity_from_frame(ack)
        self._session_id = ack.get("sid") or ""
        self._request("TELEM", {"hz": _TELEMETRY_HZ})
        self.is_connected = True
        return self.identity

    def _limits(self) -> JointLimits:
        return self.identity.limits if self.identity is not None else JointLimits()

    def _exchange(self, verb: str, fields: dict[str, object]) -> list[Frame]:
        self._seq = self._seq % MAX_SEQ + 1
        self.firmware.receive(encode(self._seq, verb, fields))
        self.firmware.advance()
        return list(self._parser.feed(self.firmware.take_output()))

    def _request(self, verb: str, fields: dict[str, object]) -> Frame:
        frames = self._exchange(verb, fields)
        reply = _reply(frames, self._seq)
        if reply.verb != "ACK":
            raise VirtualRobotError(f"{verb}: the simulated robot answered {reply}")
        return reply

    def run_trial(
        self,
        speed: float,
        delay_ms: float,
        theta1_deg: float,
        theta2_deg: float,
        timeout_s: float = 5.0,
    ) -> TrialResult:
        """As `SerialRobot.run_trial` (``timeout_s`` is ignored: nothing here waits)."""
        return self.play(speed, delay_ms, theta1_deg, theta2_deg).result

    def play(
        self, speed: float, delay_ms: float, theta1_deg: float, theta2_deg: float
    ) -> VirtualTrial:
        """One scripted trial: TRIAL, decided before this returns."""
        if not self.is_connected:
            self.connect()
        self._trial_id += 1
        lim = self._limits()
        v, t1, t2 = lim.clamp(float(speed), float(theta1_deg), float(theta2_deg))
        dt = min(max(float(delay_ms), 0.0), lim.delay_max_ms)
        v, dt, t1, t2 = round(v, 3), round(dt, 3), round(t1, 3), round(t2, 3)
        fields: dict[str, object] = {"id": self._trial_id, "v": v, "dt": dt, "t1": t1, "t2": t2}
        frames = self._exchange("TRIAL", {**fields, "sid": self._session_id})
        reply = _reply(frames, self._seq)
        if reply.verb != "ACK":
            # A refusal did nothing on the robot (BUSY cannot happen: each trial is over
            # before the next is sent).
            code = reply.get("code") or reply.verb
            result = TrialResult(
                self._trial_id, math.nan, math.nan, math.nan, math.nan, "aborted", "none",
                f"the simulated robot refused the trial ({code})",
                commanded_speed=v, commanded_delay_ms=dt, commanded_theta1_deg=t1,
                commanded_theta2_deg=t2, is_started=False, refusal=code,
            )  # fmt: skip
            return VirtualTrial(result, None)
        done = next(_events(frames, "TRIAL_DONE"), None)
        if done is None:
            raise VirtualRobotError(f"trial {self._trial_id}: no TRIAL_DONE in instant mode")
        ball_x = None
        for tel in (f for f in frames if f.verb == "TEL"):
            x = _num(tel.get("bx"))
            if x is not None:
                ball_x = x if ball_x is None else max(ball_x, x)
        return VirtualTrial(_result(done, v, dt, t1, t2, self._has_sensor()), ball_x)

    def _has_sensor(self) -> bool:
        return self.identity is not None and self.identity.has_hit_sensor

    def disconnect(self) -> None:
        self.is_connected = False


def _reply(frames: list[Frame], seq: int) -> Frame:
    for f in frames:
        if f.seq == seq and f.verb in ("ACK", "ERR"):
            return f
    raise VirtualRobotError(f"no reply to frame {seq} from the simulated robot")


def _events(frames: list[Frame], name: str) -> Iterator[Frame]:
    return (f for f in frames if f.verb == "EVT" and f.get("ev") == name)


def _num(text: str | None) -> float | None:
    if text is None or text == "-":
        return None
    try:
        return float(text)
    except ValueError:
        return None


def _nan(text: str | None) -> float:
    value = _num(text)
    return math.nan if value is None else value


def _result(done: Frame, v: float, dt: float, t1: float, t2: float, has_sensor: bool):
    """The TRIAL_DONE as `SerialRobot._result_from_record` reads it."""
    outcome = done.get("out") or "aborted"
    if outcome not in ("hit", "miss", "aborted", "unknown"):
        outcome = "aborted"
    t_strike = _num(done.get("ts"))
    is_struck = t_strike is not None
    return TrialResult(
        trial_id=int(done.get("id") or 0),
        speed=_nan(done.get("v")),
        delay_ms=_nan(done.get("dt")) if is_struck else math.nan,
        theta1_deg=_nan(done.get("t1")) if is_struck else math.nan,
        theta2_deg=_nan(done.get("t2")) if is_struck else math.nan,
        outcome=outcome,  # type: ignore[arg-type]
        outcome_source="none" if outcome == "aborted" or not has_sensor else "sensor",
        reason=(done.get("why") or "").replace("_", " "),
        t_launch_ms=_num(done.get("tl")),
        t_strike_ms=t_strike,
        commanded_speed=v,
        commanded_delay_ms=dt,
        commanded_theta1_deg=t1,
        commanded_theta2_deg=t2,
    )
