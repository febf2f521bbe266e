"""Rules a host library would paper over, checked on the wire against the C firmware: the
watchdog trips once per silence (and the planted-fault build does not), an idempotent retry,
the reply memory cleared by a new HELLO, framing errors answered with nothing, and (1.2) a
repeated trial id that never launches again."""

from __future__ import annotations

from collections.abc import Iterator

import pytest
from fw_raw_link import RawLink

from robota_gui.robot.firmware_process import build_firmware, start_firmware
from robota_gui.robot.wire import encode


def _hello(link: RawLink, seq: int, nonce: str):
    link.send(seq, "HELLO", {"proto": "1.1", "host": "test", "nonce": nonce})
    return link.reply(seq)


def _robot_time_ms(link: RawLink) -> float:
    """The robot clock of the latest telemetry sample (-1 before the first)."""
    tel = [f for f in list(link.frames) if f.verb == "TEL"]
    return float(tel[-1].get("t")) if tel else -1.0


def _silent_until(link: RawLink, t_robot_ms: float, wait_until) -> None:
    """Send nothing until telemetry shows the robot clock past `t_robot_ms`."""
    wait_until(lambda: _robot_time_ms(link) > t_robot_ms, 5.0)


def test_watchdog_trips_once_per_silence_and_a_frame_rearms_it(raw_link, wait_until):
    ack = _hello(raw_link, 1, "00000001")
    assert ack.get("wdog") == "250"
    raw_link.send(2, "TELEM", {"hz": 50})
    assert raw_link.reply(2).get("hz") == "50"
    wait_until(lambda: raw_link.events("WATCHDOG"), 5.0)
    first = raw_link.events("WATCHDOG")[0]
    t_first = float(first.get("t"))
    assert int(first.get("silent")) > 250
    # Four more watchdog times of silence: still the one trip, and the arm stays stopped.
    _silent_until(raw_link, t_first + 1000, wait_until)
    assert len(raw_link.events("WATCHDOG")) == 1
    assert [f.get("sa") for f in raw_link.frames if f.verb == "TEL"][-1] == "stopped"
    # A valid frame re-arms it: the next silence trips again.
    raw_link.send(3, "PING")
    t_ping = float(raw_link.reply(3).get("t"))
    wait_until(lambda: len(raw_link.events("WATCHDOG")) == 2, 5.0)
    assert float(raw_link.events("WATCHDOG")[1].get("t")) > t_ping + 250


def test_the_no_watchdog_fault_is_planted(tmp_path, wait_until):
    binary = build_firmware(tmp_path, faults=["FAULT_NO_WATCHDOG"])
    fw = start_firmware(binary=binary, seed=0)
    link = RawLink(fw.url)
    try:
        _hello(link, 1, "00000002")
        link.send(2, "TELEM", {"hz": 50})
        t0 = float(link.reply(1).get("t"))
        _silent_until(link, t0 + 1000, wait_until)
        assert link.events("WATCHDOG") == []
    finally:
        link.close()
        fw.close()


def test_a_retried_launch_is_answered_from_memory(raw_link):
    sid = _hello(raw_link, 1, "00000003").get("sid")
    frame = encode(2, "LAUNCH", {"v": "0.900", "sid": sid, "id": "7"})
    raw_link.send_raw(frame)
    first = raw_link.reply(2)
    raw_link.send_raw(frame)
    raw_link.send(3, "PING")
    raw_link.reply(3)
    acks = [f for f in raw_link.frames if f.seq == 2 and f.verb == "ACK"]
    assert len(acks) == 2 and acks[0] == acks[1] == first
    assert len(raw_link.events("LAUNCHED")) == 1


def test_a_new_hello_forgets_the_replies_and_a_retry_keeps_the_session(raw_link):
    hello = {"proto": "1.1", "host": "test", "nonce": "0000000A"}
    a = _hello(raw_link, 1, "0000000A")
    launch = encode(2, "LAUNCH", {"v": "0.300", "sid": a.get("sid")})
    raw_link.send_raw(launch)
    remembered = raw_link.reply(2)
    assert remembered.verb == "ACK"
    # A retry of the opening HELLO: same session, the memory kept (the LAUNCH is not re-run).
    raw_link.send(1, "HELLO", hello)
    raw_link.send_raw(launch)
    raw_link.send(3, "PING")
    raw_link.reply(3)
    assert [f.get("sid") for f in raw_link.frames if f.seq == 1 and f.verb == "ACK"] == [
        a.get("sid")
    ] * 2
    assert [f for f in raw_link.frames if f.seq == 2][-1] == remembered
    # Another HELLO: new session, memory forgotten, so the same LAUNCH bytes are executed and
    # refused for their stale sid.
    b = _hello(raw_link, 4, "0000000B")
    assert b.get("sid") != a.get("sid")
    raw_link.send_raw(launch)
    raw_link.send(5, "PING")
    raw_link.reply(5)
    last = [f for f in raw_link.frames if f.seq == 2][-1]
    assert (last.verb, last.get("code")) == ("ERR", "NO_SESSION")
    assert len(raw_link.events("LAUNCHED")) == 1


def _frame_with_a_hex_letter(verb: str) -> bytes:
    for seq in range(3000, 4000):
        frame = encode(seq, verb)
        if any(c in b"ABCDEF" for c in frame[-5:-1]):
            return frame
    raise AssertionError("no check with a letter")


def test_bad_frames_get_no_reply_and_the_parser_resyncs(raw_link):
    _hello(raw_link, 1, "0000000C")
    good = _frame_with_a_hex_letter("PING")
    lower_seq = int(good[1 : good.index(b" ")])
    raw_link.send_raw(good[:-5] + good[-5:-1].lower() + b"\n")
    raw_link.send_raw(b"noise$2000 PI" + encode(2001, "PING") + b"$" + b"x" * 600 + b"\n")
    raw_link.send_raw(b"$2002 PING*0000\n")
    raw_link.send(2003, "STATE")
    raw_link.reply(2003)
    seqs = {f.seq for f in raw_link.frames if f.verb in ("ACK", "ERR")}
    assert {2001, 2003} <= seqs
    assert lower_seq not in seqs and 2000 not in seqs and 2002 not in seqs


# ----- protocol 1.2: the trial id is the idempotency key (docs/protocol.md section 4)


@pytest.fixture
def slow_link(tolerant_firmware) -> Iterator[RawLink]:
    """A raw link to the firmware with a 2 s watchdog: the test keeps it alive itself, and a
    starved test process must not trip it."""
    link = RawLink(tolerant_firmware.url)
    yield link
    link.close()


def _replies(link: RawLink, seq: int) -> list:
    return [f for f in list(link.frames) if f.verb in ("ACK", "ERR") and f.seq == seq]


def test_a_repeated_trial_id_past_the_reply_memory_never_launches_again(slow_link):
    link = slow_link
    sid = _hello(link, 1, "00000012").get("sid")
    fields = {"id": "4711", "v": "0.950", "dt": "260.000", "t1": "0.000", "t2": "21.270"}
    fields["sid"] = sid
    trial = encode(2, "TRIAL", fields)
    link.send_raw(trial)
    first = link.reply(2)
    (launched,) = link.events("LAUNCHED")
    assert first.verb == "ACK" and first.get("t") == launched.get("t")
    # In flight, a copy under a new seq: pending, with the launch time.
    link.send(3, "TRIAL", fields)
    pending = link.reply(3)
    assert (pending.get("state"), pending.get("t")) == ("pending", launched.get("t"))
    seq = 10
    while not link.events("TRIAL_DONE"):  # keep the link alive until the outcome
        link.send(seq, "PING")
        link.reply(seq)
        seq += 1
    (done,) = link.events("TRIAL_DONE")
    for _ in range(110):  # past the 64 replies the robot remembers
        link.send(seq, "PING")
        seq += 1
    link.reply(seq - 1)
    link.send_raw(trial)  # the first copy's very bytes, 110+ frames later
    link.send(seq + 1, "TRIAL", {**fields, "v": "0.300"})  # same id, new fields
    link.send(seq + 2, "PING")
    link.reply(seq + 2)
    assert len(link.events("LAUNCHED")) == 1 and len(_replies(link, 2)) == 2
    want = {k: v for k, v in done.fields if k not in ("ev", "t", "id")}
    for reply in (_replies(link, 2)[-1], link.reply(seq + 1)):
        assert reply.verb == "ACK" and reply.get("state") == "done", reply
        assert reply.get("t") == launched.get("t")
        assert {k: reply.get(k) for k in want} == want


def test_a_1_1_host_still_works(slow_link):
    ack = _hello(slow_link, 1, "00000013")
    assert ack.get("proto") == "1.2" and ack.get("fw") == "ref-1.2.0"
    slow_link.send(2, "LAUNCH", {"v": "0.500", "id": "77", "sid": ack.get("sid")})
    assert slow_link.reply(2).verb == "ACK" and len(slow_link.events("LAUNCHED")) == 1
