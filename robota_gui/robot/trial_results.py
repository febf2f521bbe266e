"""One scripted trial in hand (`TrialWait`: what the host commanded and what the robot said of
it) and the `TrialResult` made of it: the robot's record, or its events when no record came,
or "not started". Plain functions of frames; the frame fields as numbers."""

from __future__ import annotations

import math
import threading
from dataclasses import dataclass, field

from robota_gui.robot.interface import RobotIdentity, TrialResult
from robota_gui.robot.wire import Frame

_NOT_STARTED = "trial not started"
REBOOTED_LAUNCHED = "the robot rebooted after launching"
REBOOTED_MAYBE = "the robot rebooted; it may have launched"


@dataclass
class TrialWait:
    """One trial in hand: what the host commanded and everything the robot said about it."""

    trial_id: int
    v: float  # commanded, clamped and rounded
    dt: float
    t1: float
    t2: float
    event: threading.Event = field(default_factory=threading.Event)
    #: TRIAL_DONE, a RESULT `state=done` or an ACK `state=done` (protocol 1.2 repeat).
    done: Frame | None = None
    abort_reason: str = ""
    #: The abort is the robot's own word (it rebooted): nothing left to reconcile.
    is_final: bool = False
    #: LAUNCHED or an ACK was seen: it ran, whatever happens to the replies, across reboots
    #: and reconnects.
    is_launched: bool = False
    #: The robot rebooted while this trial was in hand: its records of it are gone.
    saw_boot: bool = False
    speed: float = math.nan  # LAUNCHED v (or the LAUNCH ACK's v)
    t_launch_ms: float | None = None  # LAUNCHED t
    t_ack_ms: float | None = None  # the ACK's t (= tl)
    #: EVT STRIKE_STARTED with this id: the robot's report of the strike when no TRIAL_DONE
    #: comes (a reboot after the strike).
    strike: Frame | None = None
    t_sent_s: float = math.nan  # host time the launching command's last copy was written


def result_from_record(w: TrialWait, frame: Frame, identity: RobotIdentity | None) -> TrialResult:
    """The robot's record of a trial (TRIAL_DONE, or RESULT/ACK `state=done`): what it
    did, nan where an event did not happen (`ts=-`: no strike)."""
    outcome = frame.get("out") or "aborted"
    if outcome not in ("hit", "miss", "aborted", "unknown"):
        outcome = "aborted"
    has_sensor = identity is not None and identity.has_hit_sensor
    t_strike = opt_num(frame, "ts")
    is_struck = t_strike is not None
    t_launch = opt_num(frame, "tl")
    if t_launch is None:
        t_launch = w.t_launch_ms if w.t_launch_ms is not None else w.t_ack_ms
    return TrialResult(
        trial_id=int_field(frame, "id") or w.trial_id,
        speed=nan_if_none(opt_num(frame, "v")),
        delay_ms=nan_if_none(opt_num(frame, "dt")) if is_struck else math.nan,
        theta1_deg=nan_if_none(opt_num(frame, "t1")) if is_struck else math.nan,
        theta2_deg=nan_if_none(opt_num(frame, "t2")) if is_struck else math.nan,
        outcome=outcome,  # type: ignore[arg-type]
        outcome_source="none" if outcome == "aborted" or not has_sensor else "sensor",
        reason=(frame.get("why") or "").replace("_", " "),
        t_launch_ms=t_launch,
        t_strike_ms=t_strike,
        commanded_speed=w.v,
        commanded_delay_ms=w.dt,
        commanded_theta1_deg=w.t1,
        commanded_theta2_deg=w.t2,
    )


def aborted(w: TrialWait, reason: str) -> TrialResult:
    """A trial that ran, or may have, without a record from the robot: what its events said
    (LAUNCHED's v and t, STRIKE_STARTED's dt, t and angles), nan for the rest."""
    strike = w.strike
    t_launch = w.t_launch_ms if w.t_launch_ms is not None else w.t_ack_ms
    return TrialResult(
        trial_id=w.trial_id,
        speed=w.speed if w.is_launched else math.nan,
        delay_ms=nan_if_none(opt_num(strike, "dt")) if strike is not None else math.nan,
        theta1_deg=nan_if_none(opt_num(strike, "t1")) if strike is not None else math.nan,
        theta2_deg=nan_if_none(opt_num(strike, "t2")) if strike is not None else math.nan,
        outcome="aborted",
        outcome_source="none",
        reason=reason or "aborted",
        t_launch_ms=t_launch,
        t_strike_ms=opt_num(strike, "t") if strike is not None else None,
        commanded_speed=w.v,
        commanded_delay_ms=w.dt,
        commanded_theta1_deg=w.t1,
        commanded_theta2_deg=w.t2,
    )


def not_started(w: TrialWait, reason: str, refusal: str) -> TrialResult:
    """A trial proven never to have run: nothing to report but the command and the refusal."""
    assert not w.is_launched, "a launched trial is never 'not started'"
    return TrialResult(
        trial_id=w.trial_id,
        speed=math.nan,
        delay_ms=math.nan,
        theta1_deg=math.nan,
        theta2_deg=math.nan,
        outcome="aborted",
        outcome_source="none",
        reason=f"{_NOT_STARTED}: {reason}" if reason else _NOT_STARTED,
        commanded_speed=w.v,
        commanded_delay_ms=w.dt,
        commanded_theta1_deg=w.t1,
        commanded_theta2_deg=w.t2,
        is_started=False,
        refusal=refusal,
    )


def opt_num(frame: Frame, key: str) -> float | None:
    """A finite number field, or None when missing, `-` or malformed."""
    text = frame.get(key)
    if text is None or text == "-":
        return None
    try:
        value = float(text)
    except ValueError:
        return None
    return value if math.isfinite(value) else None


def nan_if_none(value: float | None) -> float:
    return math.nan if value is None else value


def nan_or(x: object) -> float:
    try:
        return float(x)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        return math.nan


def int_field(frame: Frame, key: str) -> int:
    text = frame.get(key) or ""
    return int(text) if text.isdigit() else 0


def finite(x: float) -> float:
    value = float(x)
    if not math.isfinite(value):
        raise ValueError(f"{x!r} is not a finite number")
    return value
