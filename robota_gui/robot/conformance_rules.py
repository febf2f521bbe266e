"""check-robot's rules: one function per rule of docs/protocol.md, in the order they run.

Each `@_rule(section, words)` function gets the `Checker` and raises `CheckFailed` (with what
the robot did instead) or `NotApplicable`; the checker runs them in turn (`conformance.py`).
"""

from __future__ import annotations

import itertools
import logging
import math
import statistics
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

from robota_gui.robot.conformance_link import (
    BUSY_GIVE_UP_S,
    BUSY_RETRY_SLACK_MS,
    CHECKER_PROTO,
    HOST_NAME,
    MAX_FRAME_BYTES_1_0,
    N_COMMANDS_BEFORE_REPEAT,
    RECORD_KEYS,
    REPLY_BOUND_MS,
    STRIKE_TOLERANCE_MS,
    CheckFailed,
    LatencyFigures,
    NotApplicable,
    TelemetryFigures,
    _frame_len,
    _Link,
    _num,
    _with_check,
)
from robota_gui.robot.wire import MAX_FRAME_BYTES, Frame, crc16_ccitt, encode

if TYPE_CHECKING:
    from robota_gui.robot.conformance import Checker

log = logging.getLogger(__name__)


def _join(*parts: str) -> str:
    return "; ".join(p for p in parts if p)


def _expect_ack(reply: Frame, verb: str) -> Frame:
    if reply.verb != "ACK" or reply.get("cmd") != verb:
        raise CheckFailed(
            f"{verb} got {reply.verb} cmd={reply.get('cmd')} code={reply.get('code')}"
        )
    return reply


def _expect_err(reply: Frame, verb: str, code: str) -> None:
    if reply.verb != "ERR" or reply.get("code") != code:
        got = reply.get("code") if reply.verb == "ERR" else "ACK"
        raise CheckFailed(f"{verb} answered {got}, expected ERR code={code}")
    if reply.get("cmd") != verb:
        raise CheckFailed(f"ERR code={code} names cmd={reply.get('cmd')}, not {verb}")


def _events(frames: list[Frame], name: str | None = None) -> list[Frame]:
    return [f for f in frames if f.verb == "EVT" and (name is None or f.get("ev") == name)]


def _launched(frames: list[Frame], trial_id: int | object) -> list[Frame]:
    return [f for f in _events(frames, "LAUNCHED") if f.get("id") == str(trial_id)]


def _kinds(frames: list[Frame]) -> list[str]:
    return [f.get("ev") or f.verb for f in frames if f.verb in ("ACK", "ERR", "EVT", "TEL")]


@dataclass
class _Robot:
    """What the handshake said, with the defaults of Robota 1 until it has said it."""

    sid: str = "0"
    proto: tuple[int, int] = (1, 0)
    caps: frozenset[str] = frozenset()
    wdog_ms: float = 250.0
    telmax_hz: int = 1000
    v_range: tuple[float, float] = (0.0, 1.0)
    t1_range: tuple[float, float] = (-105.0, 21.27)
    t2_range: tuple[float, float] = (-105.0, 21.27)
    dtmax_ms: float = 2000.0
    next_trial_id: int = 1  # the checker starts it at a random value (section 4)

    def trial_id(self) -> int:
        self.next_trial_id += 1
        return self.next_trial_id


def _range(frame: Frame, key: str) -> tuple[float, float]:
    lo, sep, hi = (frame.get(key) or "").partition(":")
    try:
        low, high = float(lo), float(hi)
    except ValueError:
        low = high = math.nan
    if not sep or not (math.isfinite(low) and math.isfinite(high) and low <= high):
        raise CheckFailed(f"HELLO ACK range {key}={frame.get(key)!r} is not min:max")
    return low, high


_Check = Callable[["Checker"], None]
_CHECKS: list[tuple[str, str, _Check]] = []
#: Runs first even when only some rules are asked for: the others need its session.
HANDSHAKE_KEY = "handshake"


def _key(fn: _Check) -> str:
    return fn.__name__.lstrip("_")


def _rule(section: str, rule: str) -> Callable[[_Check], _Check]:
    def register(fn: _Check) -> _Check:
        _CHECKS.append((section, rule, fn))
        return fn

    return register


# ----- the rules, in the order they run (each names its section of docs/protocol.md)


_HELLO_KEYS: tuple[str, ...] = (
    *("sid", "model", "serial", "fw", "proto", "v", "t1", "t2", "dtmax", "caps"),
    *("wdog", "telmax", "t"),
)


@_rule("7", "HELLO is answered with the identity")
def _handshake(c: Checker) -> None:
    ack = c.hello()
    missing = [k for k in _HELLO_KEYS if k not in ack.as_dict()]
    if missing:
        raise CheckFailed(f"HELLO ACK lacks {', '.join(missing)}")
    if ack.get("model") != "Robota":
        raise CheckFailed(f"model={ack.get('model')}, must be Robota")
    if (ack.get("proto") or "").partition(".")[0] != "1":
        raise CheckFailed(f"proto={ack.get('proto')} is not a 1.x version")
    r = c.robot
    major, _, minor = (ack.get("proto") or "").partition(".")
    r.proto = (int(major), int(minor)) if major.isdigit() and minor.isdigit() else (1, 0)
    r.caps = frozenset(x for x in (ack.get("caps") or "").split(",") if x and x != "-")
    r.v_range, r.t1_range, r.t2_range = (_range(ack, k) for k in ("v", "t1", "t2"))
    r.dtmax_ms = _num(ack, "dtmax")
    r.wdog_ms = _num(ack, "wdog")
    r.telmax_hz = int(_num(ack, "telmax"))
    if not 1 <= int(_num(ack, "sid")) <= 65535:
        raise CheckFailed(f"sid={ack.get('sid')} is outside 1..65535")
    c.has_identity = True


@_rule("4", "a retried HELLO (same seq and body) is answered from memory")
def _hello_retry(c: Checker) -> None:
    seq = c.link.next_seq()
    data = encode(seq, "HELLO", {"proto": CHECKER_PROTO, "host": HOST_NAME, "nonce": "C0FFEE01"})
    first, _, _ = c.link.send_raw(data, seq)
    c.link.listen(0.005)  # a robot that re-executes would answer with a later `t`
    again, _, _ = c.link.send_raw(data, seq)
    if first is None or again is None:
        raise CheckFailed("no reply to HELLO")
    _expect_ack(first, "HELLO")
    if again != first:
        raise CheckFailed(
            f"the retry was executed again (sid {first.get('sid')} -> {again.get('sid')}, "
            f"t {first.get('t')} -> {again.get('t')})"
        )
    c.robot.sid = first.get("sid") or "0"


@_rule("4", "a new HELLO clears the reply memory and turns telemetry off")
def _memory_across_hello(c: Checker) -> None:
    c.hello()
    seq = c.link.next_seq()
    ping = encode(seq, "PING")
    first, _, _ = c.link.send_raw(ping, seq)
    c.link.listen(0.005)
    retry, _, _ = c.link.send_raw(ping, seq)
    if first is None or retry is None:
        raise CheckFailed("no reply to PING")
    if retry != first:
        raise CheckFailed("a retried PING (same seq) was executed again, not answered from memory")
    if c.has("telemetry"):
        c.link.request("TELEM", {"hz": c.telemetry_rate(20)})
    old_sid = c.robot.sid
    ack = c.hello()
    if ack.get("sid") == old_sid:
        raise CheckFailed(f"the new session kept sid {old_sid}")
    c.link.listen(0.005)
    after, _, _ = c.link.send_raw(ping, seq)
    if after is None:
        raise CheckFailed("no reply to PING after HELLO")
    if after == first:
        raise CheckFailed("after a new HELLO, an old PING's reply came back from memory")
    if c.has("telemetry"):
        tel = [f for f in c.link.listen(0.25) if f.verb == "TEL"]
        if tel:
            raise CheckFailed(f"{len(tel)} TEL frames in 0.25 s after a new HELLO (rate not reset)")


@_rule("2", "a frame ending in \\r\\n is accepted")
def _crlf(c: Checker) -> None:
    seq = c.link.next_seq()
    reply, _, _ = c.link.send_raw(encode(seq, "PING")[:-1] + b"\r\n", seq)
    if reply is None:
        raise CheckFailed("no reply to a PING ending in \\r\\n")


def _refused_silently(c: Checker, data: bytes, seq: int, what: str) -> None:
    # A reply is due within 20 ms (section 4): a few times that is long enough to be sure.
    reply, start, _ = c.link.send_raw(data, seq, timeout_s=min(c.link.reply_timeout_s, 0.15))
    follow = c.link.next_seq()
    if reply is None and c.link.send_raw(encode(follow, "PING"), follow)[0] is None:
        raise CheckFailed(f"after {what}, a good PING got no reply")
    # A late answer to the bad frame, come in while waiting for the PING's, counts too.
    answers = [f for f in c.link.since(start) if f.seq == seq and f.verb in ("ACK", "ERR")]
    if answers:
        raise CheckFailed(f"{what} was answered ({answers[0].verb} cmd={answers[0].get('cmd')})")


@_rule("2", "a frame with a bad check gets no reply")
def _bad_check(c: Checker) -> None:
    seq = c.link.next_seq()
    body = f"{seq} PING".encode()
    wrong = f"{crc16_ccitt(body) ^ 0x0101:04X}".encode()
    _refused_silently(c, _with_check(body, wrong), seq, "a PING with a wrong check")


@_rule("2", "a check in lower-case hex gets no reply")
def _lower_case_hex(c: Checker) -> None:
    # A body whose check has a letter in it: lower-casing must change the text.
    while True:
        seq = c.link.next_seq()
        body = f"{seq} PING".encode()
        check = f"{crc16_ccitt(body):04X}"
        if any(ch in "ABCDEF" for ch in check):
            break
    data = _with_check(body, check.lower().encode())
    _refused_silently(c, data, seq, f"a PING with check {check.lower()}")


def _padded_ping(seq: int, n_bytes: int) -> bytes:
    """A valid PING of exactly `n_bytes` (unknown keys pad it; receivers ignore them)."""
    head = f"{seq} PING"
    pads: list[str] = []
    remaining = n_bytes - 7 - len(head)  # `$`, `*`, the check and `\n` take 7
    while remaining > 0:
        key = f"x{len(pads)}"
        overhead = len(key) + 2  # the space before it and the `=`
        if remaining - overhead <= 64:
            value_len = remaining - overhead
        else:  # leave enough for one more field rather than a stub too short to hold one
            value_len = min(64, remaining - overhead - 8)
        pads.append(f"{key}={'p' * value_len}")
        remaining -= overhead + value_len
    return _with_check(" ".join([head, *pads]).encode())


@_rule("2", "a valid 512-byte frame is accepted")
def _frame_at_limit(c: Checker) -> None:
    seq = c.link.next_seq()
    if c.link.send_raw(_padded_ping(seq, MAX_FRAME_BYTES), seq)[0] is None:
        raise CheckFailed(f"no reply to a valid {MAX_FRAME_BYTES}-byte PING")


@_rule("2", "a frame over 512 bytes gets no reply")
def _frame_over_limit(c: Checker) -> None:
    seq = c.link.next_seq()
    data = _padded_ping(seq, MAX_FRAME_BYTES + 40)
    _refused_silently(c, data, seq, f"a {len(data)}-byte PING")


@_rule("2", "the robot resynchronises after noise and a cut frame")
def _resync(c: Checker) -> None:
    noise = bytes(c.rng.randrange(256) for _ in range(200)).replace(b"$", b"#")
    seq = c.link.next_seq()
    cut = f"${c.link.next_seq()} SET t1=0.0".encode()  # a frame cut off by the next `$`
    reply, _, _ = c.link.send_raw(noise + b"\n" + cut + encode(seq, "PING"), seq)
    if reply is None:
        raise CheckFailed("no reply to a PING after noise and a cut frame")
    seq = c.link.next_seq()
    start = len(c.link.log)
    for byte in encode(seq, "PING"):  # one byte at a time, as a slow UART delivers it
        c.link.write(bytes([byte]))
    if c.link.wait_for(lambda f: f.seq == seq and f.verb == "ACK", 0.5, start) is None:
        raise CheckFailed("no reply to a PING sent one byte at a time")


@_rule("5", "PING, STATE, HOME, SET, STOP acknowledge with their fields")
def _basic_commands(c: Checker) -> None:
    _num(_expect_ack(c.link.request("PING"), "PING"), "t")
    state = _expect_ack(c.link.request("STATE"), "STATE")
    for key in ("t", "t1", "t2"):
        _num(state, key)
    if state.get("la") not in ("idle", "launching", "returning"):
        raise CheckFailed(f"STATE la={state.get('la')}")
    if state.get("sa") not in ("idle", "tracking", "striking", "stopped"):
        raise CheckFailed(f"STATE sa={state.get('sa')}")
    if state.get("es") not in ("0", "1") or state.get("tr") not in ("0", "1"):
        raise CheckFailed(f"STATE es={state.get('es')} tr={state.get('tr')}")
    home = _expect_ack(c.link.request("HOME"), "HOME")
    if (_num(home, "t1"), _num(home, "t2")) != (0.0, 0.0):
        raise CheckFailed(f"HOME ACK t1={home.get('t1')} t2={home.get('t2')}, not the target 0 0")
    t1 = round(c.robot.t1_range[0] / 4, 3)
    sset = _expect_ack(c.link.request("SET", {"t1": t1, "t2": 0.0}), "SET")
    if abs(_num(sset, "t1") - t1) > 1e-3:
        raise CheckFailed(f"SET ACK t1={sset.get('t1')}, sent {t1}")
    stop = _expect_ack(c.link.request("STOP"), "STOP")
    for key in ("t1", "t2"):
        _num(stop, key)  # where it stopped


@_rule("6", "STRIKE: EVT STRIKE_STARTED, then the ACK with t1 t2 t")
def _strike(c: Checker) -> None:
    reply, frames = c.link.exchange("STRIKE", {"t1": 0.0, "t2": 0.0})
    _expect_ack(reply, "STRIKE")
    _num(reply, "t")
    order = [k for k in _kinds(frames) if k != "TEL"]
    if order != ["STRIKE_STARTED", "ACK"]:
        raise CheckFailed(f"frames for STRIKE: {order[:3]}")


@_rule("5", "UNKNOWN_CMD for an unknown verb, UNSUPPORTED for a missing capability")
def _unknown_and_unsupported(c: Checker) -> None:
    c.wait_until_free()  # MAINT waits for a ball in flight
    _expect_err(c.link.request("FLY"), "FLY", "UNKNOWN_CMD")
    for verb, cap, fields in (
        ("MAINT", "maintenance", None),
        ("TELEM", "telemetry", {"hz": 0}),
    ):
        reply = c.link.request(verb, fields)
        if c.has(cap):
            _expect_ack(reply, verb)
        else:
            _expect_err(reply, verb, "UNSUPPORTED")
    if not c.has("trial"):
        _expect_err(c.link.request("TRIAL", c.trial_fields()), "TRIAL", "UNSUPPORTED")


@_rule("9", "RANGE, BAD_ARG and NO_SESSION refusals, in the order of section 5")
def _refusals(c: Checker) -> None:
    hi = c.robot.t1_range[1]
    _expect_err(c.link.request("SET", {"t1": hi + 50.0, "t2": 0.0}), "SET", "RANGE")
    _expect_err(c.link.request("SET", {"t1": "abc", "t2": 0.0}), "SET", "BAD_ARG")
    _expect_err(c.link.request("SET", {"t1": "1e1", "t2": 0.0}), "SET", "BAD_ARG")
    _expect_err(c.link.request("LAUNCH", {"sid": c.robot.sid}), "LAUNCH", "BAD_ARG")
    v_hi = c.robot.v_range[1]
    _expect_err(c.link.request("LAUNCH", c.launch_fields(v_hi + 1.0)), "LAUNCH", "RANGE")
    wrong_sid = int(c.robot.sid) % 65535 + 1
    reply = c.link.request("LAUNCH", {"v": "abc", "sid": wrong_sid})
    _expect_err(reply, "LAUNCH", "NO_SESSION")  # NO_SESSION is checked before BAD_ARG


@_rule("5", "RESULT: UNKNOWN_TRIAL for an unknown id, BAD_ARG for id=0")
def _result_refusals(c: Checker) -> None:
    unknown = c.robot.trial_id() + 500_000_000
    reply = c.link.request("RESULT", {"id": unknown})
    _expect_err(reply, "RESULT", "UNKNOWN_TRIAL")
    if reply.get("id") != str(unknown):
        raise CheckFailed(f"UNKNOWN_TRIAL carries id={reply.get('id')}, not {unknown}")
    _expect_err(c.link.request("RESULT", {"id": 0}), "RESULT", "BAD_ARG")


@_rule("4", "a retried LAUNCH is answered again and launches one ball")
def _launch_retry(c: Checker) -> None:
    c.wait_until_free()
    seq = c.link.next_seq()
    trial_id = c.robot.trial_id()
    data = encode(seq, "LAUNCH", c.launch_fields(id=trial_id))
    first, start, _ = c.link.send_raw(data, seq)
    if first is None:
        raise CheckFailed(c.link.no_reply("LAUNCH"))
    _expect_ack(first, "LAUNCH")
    again, _, _ = c.link.send_raw(data, seq)
    if again is None:
        raise CheckFailed(c.link.no_reply("LAUNCH sent again (the same seq and body)"))
    if again != first:
        raise CheckFailed(f"the retry got {again}, not the first reply again")
    # EVT LAUNCHED may come before or after the ACK (section 6: a host accepts either order).
    if c.wait_for_launched(trial_id, start) is None:
        raise CheckFailed(f"no EVT LAUNCHED id={trial_id} for an acknowledged LAUNCH")
    c.link.listen(0.05 + c.link.round_trip_s)  # time for a second one to show
    n = len(_launched(c.link.since(start), trial_id))
    if n != 1:
        raise CheckFailed(f"{n} LAUNCHED events for one LAUNCH sent twice")


@_rule("9", "BUSY carries retry, and the command succeeds once the robot is free")
def _busy(c: Checker) -> None:
    # The ball of the LAUNCH retry rule may still be in the air: no need for another.
    state = c.link.request("STATE")
    if state.get("tr") != "1":
        c.link.request("LAUNCH", c.launch_fields())
    # RANGE is checked before BUSY (section 5).
    v_hi = c.robot.v_range[1]
    _expect_err(c.link.request("LAUNCH", c.launch_fields(v_hi + 1.0)), "LAUNCH", "RANGE")
    reply = c.link.request("LAUNCH", c.launch_fields())
    _expect_err(reply, "LAUNCH", "BUSY")
    retry_ms = _num(reply, "retry")
    t_busy = time.monotonic()
    c.keep_alive_for(min(max(retry_ms, 20.0), 5000.0) / 1000.0)
    # `retry` is an estimate, not a promise (section 5): a wrong one is said, not failed. A
    # robot BUSY for longer than a host waits (5 s, section 10) while it says it is free is.
    while True:
        reply = c.link.request("LAUNCH", c.launch_fields())
        if reply.verb == "ACK":
            break
        waited_s = time.monotonic() - t_busy
        if reply.get("code") != "BUSY":
            raise CheckFailed(
                f"LAUNCH {waited_s * 1000:.0f} ms after BUSY retry={retry_ms:.0f} was "
                f"{reply.verb} code={reply.get('code')}"
            )
        if waited_s >= BUSY_GIVE_UP_S:
            state = c.link.request("STATE")
            raise CheckFailed(
                f"LAUNCH still BUSY {waited_s:.1f} s after BUSY retry={retry_ms:.0f}, with STATE "
                f"tr={state.get('tr')} la={state.get('la')} (section 5: BUSY while a ball is "
                "in flight or the launch arm moves)"
            )
        c.keep_alive_for(0.02)
    late_ms = (time.monotonic() - t_busy) * 1000.0 - retry_ms
    if retry_ms > 0 and late_ms > BUSY_RETRY_SLACK_MS:
        c.remark(f"retry={retry_ms:.0f} ms, but LAUNCH was BUSY for {late_ms:.0f} ms longer")


@_rule("5", "TRIAL: strike onset dt after the launch; RESULT pending, then done")
def _trial_and_result(c: Checker) -> None:
    c.require("trial")
    c.wait_until_free()
    if c.has("telemetry"):
        c.link.request("TELEM", {"hz": c.telemetry_rate(10)})
    fields = c.trial_fields(dt_ms=300.0)
    reply, start, _ = c.link.send("TRIAL", fields)
    if reply is None:
        raise CheckFailed(c.link.no_reply("TRIAL"))
    _expect_ack(reply, "TRIAL")
    trial_id = fields["id"]
    pending = _expect_ack(c.link.request("RESULT", {"id": trial_id}), "RESULT")
    if pending.get("state") != "pending":
        raise CheckFailed(f"RESULT of a trial in flight says state={pending.get('state')}")
    got = c.link.wait_for(
        lambda f: f.get("ev") == "TRIAL_DONE" and f.get("id") == str(trial_id), 3.0, start
    )
    if got is None:
        raise CheckFailed("no TRIAL_DONE within 3 s")
    # The RESULT's reply may come between; the order rules are about the rest.
    frames = [f for f in c.link.since(start) if f.get("cmd") != "RESULT"]
    order = [k for k in _kinds(frames) if k != "TEL"]
    # LAUNCHED, then the ACK, or the other way round: section 6 has a host accept either.
    if sorted(order[:2]) != ["ACK", "LAUNCHED"]:
        raise CheckFailed(f"frames after TRIAL: {order[:3]} (section 6: LAUNCHED and the ACK)")
    launched: Frame | None = next(iter(_launched(frames, trial_id)), None)
    strikes = [f for f in _events(frames, "STRIKE_STARTED") if f.get("id") == str(trial_id)]
    if launched is None or not strikes:
        raise CheckFailed("no LAUNCHED or no STRIKE_STARTED with the trial's id")
    onset_ms = _num(strikes[0], "t") - _num(launched, "t")
    if abs(onset_ms - float(str(fields["dt"]))) > STRIKE_TOLERANCE_MS:
        raise CheckFailed(f"strike onset {onset_ms:.3f} ms after the launch, asked {fields['dt']}")
    done = got.frame
    if abs(_num(done, "dt") - (_num(done, "ts") - _num(done, "tl"))) > 1e-3:
        raise CheckFailed("TRIAL_DONE dt is not ts - tl")
    i = frames.index(done)
    decided = frames[i - 1] if i else None
    if c.has("hit_sensor"):
        if decided is None or decided.get("ev") not in ("HIT", "MISS"):
            raise CheckFailed("no HIT or MISS just before TRIAL_DONE")
        if c.has("telemetry") and (i < 2 or frames[i - 2].verb != "TEL"):
            raise CheckFailed("no TEL sample just before the HIT/MISS (section 6)")
    elif done.get("out") != "unknown":
        raise CheckFailed(f"a robot without hit_sensor says out={done.get('out')}")
    result = _expect_ack(c.link.request("RESULT", {"id": trial_id}), "RESULT")
    if result.get("state") != "done" or result.get("id") != str(trial_id):
        raise CheckFailed(f"RESULT of a finished trial: state={result.get('state')}")
    _check_record(result, done, "RESULT")


def _check_record(reply: Frame, done: Frame, what: str) -> None:
    """A reply with `state=done` carries at least the TRIAL_DONE's fields, with its values."""
    keys = RECORD_KEYS + (("why",) if done.get("out") == "aborted" else ())
    differ = [k for k in keys if reply.get(k) != done.get(k)]
    if differ:
        got = " ".join(f"{k}={reply.get(k)}" for k in differ)
        want = " ".join(f"{k}={done.get(k)}" for k in differ)
        raise CheckFailed(f"{what} says {got}, its TRIAL_DONE {want} (section 5)")


@_rule("4", "a repeated TRIAL id never launches again, also 100+ frames later (1.2)")
def _trial_id_repeated(c: Checker) -> None:
    c.require("trial")
    if c.robot.proto < (1, 2):
        major, minor = c.robot.proto
        raise NotApplicable(f"proto={major}.{minor}: trial ids are idempotency keys from 1.2 on")
    c.wait_until_free()
    fields = c.trial_fields(dt_ms=100.0)
    trial_id = fields["id"]
    first, start, _ = c.link.send("TRIAL", fields)
    if first is None:
        raise CheckFailed(c.link.no_reply("TRIAL"))
    tl = _expect_ack(first, "TRIAL").get("t")
    # A copy under a new seq while the ball is in the air: its state, never a second ball.
    copy = c.link.request("TRIAL", fields)
    if copy.verb != "ACK" or copy.get("state") not in ("pending", "done"):
        raise CheckFailed(
            f"a copy of TRIAL id={trial_id} in flight got {copy.verb} code={copy.get('code')} "
            f"state={copy.get('state')}, not ACK state=pending (section 4)"
        )
    got = c.link.wait_for(
        lambda f: f.get("ev") == "TRIAL_DONE" and f.get("id") == str(trial_id),
        3.0 + c.link.round_trip_s,
        start,
    )
    if got is None:
        raise CheckFailed("no TRIAL_DONE within 3 s")
    for _ in range(N_COMMANDS_BEFORE_REPEAT):
        _expect_ack(c.link.request("PING"), "PING")
    c.wait_until_free()  # so that a robot that forgot the id could launch, and show it
    again, _, _ = c.link.send("TRIAL", fields)
    if again is None:
        raise CheckFailed(c.link.no_reply(f"TRIAL id={trial_id} sent again"))
    c.link.listen(0.1 + c.link.round_trip_s)  # time for a launch to show
    n = len(_launched(c.link.since(start), trial_id))
    if n != 1:
        raise CheckFailed(
            f"{n} launches for TRIAL id={trial_id} sent three times, the last "
            f"{N_COMMANDS_BEFORE_REPEAT} commands later (section 4: a repeated id is not "
            "executed)"
        )
    if again.verb == "ERR":
        if again.get("code") != "REPEATED" or again.get("id") != str(trial_id):
            raise CheckFailed(
                f"TRIAL id={trial_id} sent again got ERR code={again.get('code')} "
                f"id={again.get('id')}, not its state or REPEATED (section 4)"
            )
        return
    if again.get("state") != "done" or again.get("id") != str(trial_id) or again.get("t") != tl:
        raise CheckFailed(
            f"TRIAL id={trial_id} sent again after it finished: state={again.get('state')} "
            f"id={again.get('id')} t={again.get('t')}, not state=done with t={tl} (section 4)"
        )
    _check_record(again, got.frame, "the repeated TRIAL's ACK")


@_rule("8", "ESTOP latches, aborts a trial, refuses motion; ESTOP and RESET are idempotent")
def _estop(c: Checker) -> None:
    c.wait_until_free()
    trial = c.has("trial")
    if trial:
        c.link.request("TRIAL", c.trial_fields(dt_ms=1000.0))
    else:
        c.link.request("LAUNCH", c.launch_fields(id=c.robot.trial_id()))
    reply, frames = c.link.exchange("ESTOP", what="ESTOP during a trial")
    _expect_ack(reply, "ESTOP")
    order = [k for k in _kinds(frames) if k != "TEL"]
    if order != ["ESTOP", "TRIAL_DONE", "ACK"]:
        raise CheckFailed(f"frames for ESTOP during a trial: {order[:4]} (section 6)")
    done = _events(frames, "TRIAL_DONE")[0]
    if (done.get("out"), done.get("why")) != ("aborted", "estop"):
        raise CheckFailed(f"TRIAL_DONE out={done.get('out')} why={done.get('why')}")
    motions = {
        "HOME": None,
        "SET": {"t1": 0.0, "t2": 0.0},
        "STRIKE": {"t1": 0.0, "t2": 0.0},
        "LAUNCH": c.launch_fields(),
    }
    if trial:
        motions["TRIAL"] = c.trial_fields()
    for verb, fields in motions.items():
        _expect_err(c.link.request(verb, fields), verb, "ESTOP")
    # BAD_ARG comes before ESTOP, ESTOP before RANGE (section 5).
    _expect_err(c.link.request("SET", {"t1": "x", "t2": 0.0}), "SET", "BAD_ARG")
    _expect_err(c.link.request("SET", {"t1": 999.0, "t2": 0.0}), "SET", "ESTOP")
    if c.link.request("STATE").get("es") != "1":
        raise CheckFailed("STATE es is not 1 while latched")
    reply, frames = c.link.exchange("ESTOP", what="ESTOP while latched")
    _expect_ack(reply, "ESTOP")
    if _events(frames, "ESTOP"):
        raise CheckFailed("ESTOP while latched sent EVT ESTOP again")
    reply, frames = c.link.exchange("RESET", what="RESET while latched")
    _expect_ack(reply, "RESET")
    order = [k for k in _kinds(frames) if k != "TEL"]
    if order != ["ESTOP_RESET", "ACK"]:
        raise CheckFailed(f"frames for RESET while latched: {order[:3]} (section 6)")
    unlatched, start, _ = c.link.send("RESET")
    if unlatched is None:
        raise CheckFailed(c.link.no_reply("RESET while not latched"))
    _expect_ack(unlatched, "RESET")
    # An EVT sent after the ACK would still be this RESET's: read on to the SET's reply.
    _expect_ack(c.link.request("SET", {"t1": 0.0, "t2": 0.0}), "SET")
    if _events(c.link.since(start), "ESTOP_RESET"):
        raise CheckFailed("RESET while not latched sent EVT ESTOP_RESET")


@_rule("8", "the watchdog trips once per silence, also when idle")
def _watchdog_idle(c: Checker) -> None:
    c.link.request("PING")
    silence_ms = 2.5 * c.robot.wdog_ms
    # The robot's WATCHDOG comes one round trip later on a slow line than on a fast one.
    frames = c.link.quiet(silence_ms / 1000.0 + c.link.round_trip_s)
    trips = _events(frames, "WATCHDOG")
    if len(trips) != 1:
        raise CheckFailed(f"{len(trips)} WATCHDOG events in one silence of {silence_ms:.0f} ms")
    silent = _num(trips[0], "silent")
    if silent < c.robot.wdog_ms:
        raise CheckFailed(f"WATCHDOG silent={silent:.0f} ms, less than wdog")
    c.link.request("PING")
    again = c.link.quiet(1.4 * c.robot.wdog_ms / 1000.0 + c.link.round_trip_s)
    again = _events(again, "WATCHDOG")
    if len(again) != 1:
        raise CheckFailed(f"{len(again)} WATCHDOG events in the next silence (re-armed?)")


@_rule("8", "the watchdog aborts a trial and does not latch")
def _watchdog_trial(c: Checker) -> None:
    c.wait_until_free()
    if c.has("trial"):
        reply = c.link.request("TRIAL", c.trial_fields(dt_ms=1000.0))
    else:
        reply = c.link.request("LAUNCH", c.launch_fields(id=c.robot.trial_id()))
    _expect_ack(reply, "TRIAL" if c.has("trial") else "LAUNCH")
    start = len(c.link.log)
    frames = c.link.quiet(1.6 * c.robot.wdog_ms / 1000.0 + 0.05 + c.link.round_trip_s)
    order = [k for k in _kinds(frames) if k in ("WATCHDOG", "TRIAL_DONE")]
    if order[:2] != ["WATCHDOG", "TRIAL_DONE"]:
        raise CheckFailed(f"after a silence during a trial: {order[:2]}")
    done = _events(c.link.since(start), "TRIAL_DONE")[0]
    if (done.get("out"), done.get("why")) != ("aborted", "watchdog"):
        raise CheckFailed(f"TRIAL_DONE out={done.get('out')} why={done.get('why')}")
    _expect_ack(c.link.request("SET", {"t1": 0.0, "t2": 0.0}), "SET")


@_rule("6", "telemetry comes at the rate asked, on the robot clock and on arrival")
def _telemetry_rate(c: Checker) -> None:
    c.require("telemetry")
    asked = c.telemetry_rate(c.telemetry_hz)
    ack = _expect_ack(c.link.request("TELEM", {"hz": asked}), "TELEM")
    applied = int(_num(ack, "hz"))
    if applied != asked:
        raise CheckFailed(f"TELEM hz={asked} applied hz={applied}")
    start = len(c.link.log)
    t0 = time.monotonic()
    c.keep_alive_for(0.6)
    received = [r for r in c.link.log[start:] if r.frame.verb == "TEL"]
    duration_s = time.monotonic() - t0
    if len(received) < 3:
        raise CheckFailed(f"{len(received)} TEL frames in 0.6 s at hz={asked}")
    robot_t = [_num(r.frame, "t") for r in received]
    periods = [b - a for a, b in itertools.pairwise(robot_t)]
    # The usual period, so that a TEL dropped for a slow host (section 1 allows it) does not
    # read as a slower rate.
    typical_ms = statistics.median(periods) if periods else 0.0
    robot_hz = 1000.0 / typical_ms if typical_ms > 0 else 0.0
    arrival_hz = len(received) / duration_s
    c.telemetry = TelemetryFigures(asked, applied, len(received), robot_hz, arrival_hz)
    period_ms = 1000.0 / asked
    if abs(robot_hz - asked) > 0.05 * asked:
        raise CheckFailed(f"{robot_hz:.1f} Hz on the robot clock, asked {asked}")
    if max(periods) > 2.0 * period_ms + 1.0:
        raise CheckFailed(f"a gap of {max(periods):.1f} ms between samples (period {period_ms} ms)")
    if abs(arrival_hz - asked) > 0.5 * asked:  # host-side: the OS and the line add their share
        c.remark(f"{arrival_hz:.1f} Hz on arrival, asked {asked}")
    over = _expect_ack(c.link.request("TELEM", {"hz": c.robot.telmax_hz + 1}), "TELEM")
    if int(_num(over, "hz")) != c.robot.telmax_hz:
        raise CheckFailed(
            f"TELEM above telmax applied hz={over.get('hz')}, not {c.robot.telmax_hz}"
        )


@_rule("4", "replies come within 20 ms (median; p50 and p99 printed)")
def _latency(c: Checker) -> None:
    hz = 0
    if c.has("telemetry"):
        hz = c.telemetry_rate(c.telemetry_hz)
        c.link.request("TELEM", {"hz": hz})
    latencies_ms = []
    for _ in range(c.n_latency_pings):
        reply, _, latency_s = c.link.send("PING")
        if reply is None:
            raise CheckFailed(c.link.no_reply("a PING"))
        # The bound is the robot's (section 4): the reply's own bytes on a slow UART are not.
        latencies_ms.append((latency_s - c.line_time_s(reply)) * 1000.0)
        c.link.listen(0.002)
    latencies_ms.sort()
    p99 = latencies_ms[min(len(latencies_ms) - 1, math.ceil(0.99 * len(latencies_ms)) - 1)]
    c.latency = LatencyFigures(
        len(latencies_ms), statistics.median(latencies_ms), p99, latencies_ms[-1], hz
    )
    if c.latency.p50_ms > REPLY_BOUND_MS:
        raise CheckFailed(f"median reply latency {c.latency.p50_ms:.1f} ms")


@_rule("2", "towards a proto=1.0 host every frame fits 250 bytes")
def _old_host(c: Checker) -> None:
    reply = c.link.request("HELLO", {"proto": "1.0", "host": HOST_NAME})
    _expect_ack(reply, "HELLO")
    if _frame_len(reply) > MAX_FRAME_BYTES_1_0:
        raise CheckFailed(f"the HELLO ACK to a 1.0 host is {_frame_len(reply)} bytes")
    c.hello()


@_rule("7", "HELLO of another major version: ERR code=VERSION with the robot's proto")
def _version_refused(c: Checker) -> None:
    reply = c.link.request("HELLO", {"proto": "9.0", "host": HOST_NAME, "nonce": "0000A9A9"})
    _expect_err(reply, "HELLO", "VERSION")
    if (reply.get("proto") or "").partition(".")[0] != "1":
        raise CheckFailed(f"ERR code=VERSION says proto={reply.get('proto')}, not 1.x")
    c.hello()


@_rule("6", "TEL and EVT count up by one, and every robot frame is valid")
def _unsolicited_seq(c: Checker) -> None:
    lost_events, lost_tel = _sequence_gaps(c.link)
    n_unsolicited = sum(r.frame.verb in ("TEL", "EVT") for r in c.link.log)
    problems = [] if n_unsolicited else ["the robot sent no TEL or EVT frame during the whole run"]
    if c.link.parser.n_bad_frames:  # named first: a frame refused here is also a gap below
        lower = c.link.n_lower_case_checks
        problems.insert(
            0,
            f"{c.link.parser.n_bad_frames} invalid frames from the robot"
            + (f", {lower} of them with the check in lower-case hex" if lower else ""),
        )
    if lost_events:
        problems.append(
            f"{lost_events} frames missing from the TEL/EVT sequence while telemetry was off: "
            "events lost (section 1: a robot must not drop an event)"
        )
    if lost_tel:
        c.remark(f"{lost_tel} frames missing while telemetry was on (a robot may drop TEL)")
    if problems:
        raise CheckFailed("; ".join(problems))


def _sequence_gaps(link: _Link) -> tuple[int, int]:
    """Frames missing from the robot's TEL/EVT counter: (while telemetry was off, so they
    were events; while it was on, so they may have been TEL, which a robot may drop). Frames
    lost while the link was down, or across a BOOT, are not counted."""
    lost_events = lost_tel = 0
    tel_on = False  # the rate asked last (a HELLO sets it to 0, section 4)
    tel_since_last = False  # telemetry was on at some point since the last TEL/EVT
    last: int | None = None
    reopened = set(link.reconnects)
    for i, r in enumerate(link.log):
        f = r.frame
        if i in reopened:
            last = None
        if f.verb == "ACK" and f.get("cmd") == "TELEM":
            tel_on = f.get("hz") not in ("0", None)
        elif f.get("cmd") == "HELLO":
            tel_on = False
        tel_since_last = tel_since_last or tel_on
        if f.verb not in ("TEL", "EVT"):
            continue
        if last is not None and f.seq != 0:
            n_lost = (f.seq - last - 1) % 65536
            if tel_since_last or f.verb == "TEL":
                lost_tel += n_lost
            else:
                lost_events += n_lost
        last, tel_since_last = f.seq, tel_on
    return lost_events, lost_tel


def rule_keys() -> list[str]:
    """The short name of every rule, in the order they run."""
    return [_key(fn) for _, _, fn in _CHECKS]
