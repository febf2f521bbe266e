"""The simulated firmware as a state machine on a fake clock: timing, retries, e-stop, watchdog."""

from __future__ import annotations

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from robota_gui.robot.protocol import COMMANDS
from robota_gui.robot.simulated_robota import SimulatedRobota
from robota_gui.robot.wire import FrameParser, encode


class Bench:
    """A firmware on a hand-driven clock, with a parser for what it says."""

    def __init__(self, **kwargs) -> None:
        self.t_ms = 0.0
        self.fw = SimulatedRobota(clock_ms=lambda: self.t_ms, **kwargs)
        self.parser = FrameParser()
        self.seq = 0

    def send(self, verb, fields=None, seq=None):
        if seq is None:
            self.seq += 1
            seq = self.seq
        self.fw.receive(encode(seq, verb, fields))
        return self.run(0.0)

    def run(self, ms: float, step_ms: float = 0.5, heartbeat: bool = True):
        frames = []
        end = self.t_ms + ms
        last_ping = self.t_ms
        while True:
            if heartbeat and self.t_ms - last_ping >= 100.0:
                self.fw.receive(encode(0, "PING"))
                last_ping = self.t_ms
            self.fw.advance()
            frames += self.parser.feed(self.fw.take_output())
            if self.t_ms >= end:
                return frames
            self.t_ms = min(self.t_ms + step_ms, end)


def events(frames, name=None):
    return [f for f in frames if f.verb == "EVT" and (name is None or f.get("ev") == name)]


def hello(b: Bench, proto: str = "1.2"):
    fields = {"proto": proto, "host": "bench", "nonce": f"{b.seq + 1:08X}"}
    (ack,) = [f for f in b.send("HELLO", fields) if f.verb == "ACK"]
    return ack


def test_hello_reports_identity_and_commands_need_a_session():
    b = Bench()
    (err,) = [f for f in b.send("LAUNCH", {"v": 0.9}) if f.verb == "ERR"]
    assert err.get("code") == "NO_SESSION"
    ack = hello(b)
    assert ack.get("model") == "Robota" and ack.get("proto") == "1.2"
    assert ack.get("t1") == "-105.00:21.27" and "hit_sensor" in ack.get("caps")
    assert ack.get("wdog") == "250"


def test_wrong_protocol_major_is_refused():
    b = Bench(protocol_version="2.0")
    (err,) = [f for f in b.send("HELLO", {"proto": "1.0"}) if f.verb == "ERR"]
    assert err.get("code") == "VERSION" and err.get("proto") == "2.0"


def test_scripted_trial_measures_delay_on_robot_clock():
    b = Bench()
    hello(b)
    b.t_ms = 1000.0
    frames = b.send("TRIAL", {"id": 5, "v": 0.9, "dt": 298.0, "t1": 0.0, "t2": 21.27})
    frames += b.run(3000.0, step_ms=0.25)
    (launched,) = events(frames, "LAUNCHED")
    (strike,) = events(frames, "STRIKE_STARTED")
    (done,) = events(frames, "TRIAL_DONE")
    assert float(launched.get("t")) == 1000.0
    assert abs(float(strike.get("t")) - 1298.0) <= 0.25
    assert float(done.get("dt")) == float(strike.get("t")) - float(launched.get("t"))
    assert done.get("out") in ("hit", "miss") and done.get("id") == "5"
    assert len(events(frames, done.get("out").upper())) == 1


def test_retried_trial_is_acknowledged_again_but_launched_once():
    b = Bench(instant=True)
    hello(b)
    fields = {"id": 1, "v": 0.9, "dt": 300.0, "t1": 0.0, "t2": 21.27}
    first = b.send("TRIAL", fields, seq=40)
    again = b.send("TRIAL", fields, seq=40)
    assert [f.verb for f in first if f.seq == 40] == ["ACK"]
    assert [f.verb for f in again if f.verb in ("ACK", "ERR")] == ["ACK"]
    assert b.fw.n_launches == 1
    assert len(events(first + again, "LAUNCHED")) == 1


def test_instant_mode_completes_a_trial_at_once():
    b = Bench(instant=True)
    hello(b)
    frames = b.send("TRIAL", {"id": 1, "v": 0.9, "dt": 300.0, "t1": 0.0, "t2": 21.27})
    (done,) = events(frames, "TRIAL_DONE")
    assert float(done.get("dt")) == 300.0
    assert b.t_ms == 0.0  # no wall time passed


def test_estop_latches_until_reset_and_aborts_the_trial():
    b = Bench()
    hello(b)
    b.send("TRIAL", {"id": 2, "v": 0.9, "dt": 500.0, "t1": 0.0, "t2": 21.27})
    b.run(100.0)
    frames = b.send("ESTOP")
    (done,) = events(frames, "TRIAL_DONE")
    assert done.get("out") == "aborted" and done.get("why") == "estop"
    assert events(frames, "ESTOP")
    for verb, fields in (("LAUNCH", {"v": 0.5}), ("SET", {"t1": 0, "t2": 0}), ("HOME", None)):
        (err,) = [f for f in b.send(verb, fields) if f.verb == "ERR"]
        assert err.get("code") == "ESTOP"
    frames = b.send("RESET")
    assert events(frames, "ESTOP_RESET")
    b.run(300.0)  # the launch arm finishes returning
    assert [f.verb for f in b.send("LAUNCH", {"v": 0.5}) if f.verb in ("ACK", "ERR")] == ["ACK"]


def test_silent_host_trips_watchdog_and_arm_stops():
    b = Bench()
    hello(b)
    b.send("SET", {"t1": -100.0, "t2": -100.0})
    frames = b.run(240.0, heartbeat=False)
    assert not events(frames, "WATCHDOG") and b.fw.strike_arm == "tracking"
    frames = b.run(20.0, heartbeat=False)
    (wd,) = events(frames, "WATCHDOG")
    assert 250.0 <= float(wd.get("t")) <= 251.0
    assert b.fw.strike_arm == "stopped"
    held = (b.fw.theta1_deg, b.fw.theta2_deg)
    b.run(200.0, heartbeat=False)
    assert (b.fw.theta1_deg, b.fw.theta2_deg) == held


def test_out_of_range_and_malformed_commands_are_refused():
    b = Bench()
    hello(b)
    codes = [
        [f.get("code") for f in b.send(verb, fields) if f.verb == "ERR"]
        for verb, fields in (
            ("SET", {"t1": 50.0, "t2": 0.0}),
            ("LAUNCH", {"v": "fast"}),
            ("FLY", None),
        )
    ]
    assert codes == [["RANGE"], ["BAD_ARG"], ["UNKNOWN_CMD"]]


def test_same_seed_same_outcomes():
    def outcomes(seed):
        b = Bench(seed=seed, instant=True)
        hello(b)
        result = []
        for i in range(1, 30):
            frames = b.send("TRIAL", {"id": i, "v": 0.95, "dt": 250.0, "t1": 0.0, "t2": 21.27})
            result.append(events(frames, "TRIAL_DONE")[0].get("out"))
        return result

    assert outcomes(3) == outcomes(3)


def test_reboot_forgets_the_session_and_the_trial():
    b = Bench()
    hello(b)
    b.send("TRIAL", {"id": 3, "v": 0.9, "dt": 500.0, "t1": 0.0, "t2": 21.27})
    b.fw.reboot()
    frames = b.run(1.0)
    assert events(frames, "BOOT")
    (err,) = [
        f for f in b.send("RESULT", {"id": 3}) + b.send("LAUNCH", {"v": 0.5}) if f.verb == "ERR"
    ][:1]
    assert err.get("code") == "NO_SESSION"
    assert not events(b.run(2000.0, heartbeat=False), "TRIAL_DONE")


_VALUES = st.one_of(
    st.sampled_from(["0", "-1", "1e999", "nan", "21.27", "-105", "0.5", "abc", "-", "99999999999"]),
    st.text(
        alphabet=st.characters(min_codepoint=33, max_codepoint=126, exclude_characters="$*="),
        min_size=1,
        max_size=8,
    ),
)


@settings(max_examples=200, deadline=None)
@given(
    st.lists(
        st.tuples(
            st.sampled_from([*COMMANDS, "BOGUS"]),
            st.dictionaries(
                st.sampled_from(["v", "dt", "t1", "t2", "id", "hz", "proto", "sid"]),
                _VALUES,
                max_size=5,
            ),
        ),
        max_size=12,
    )
)
def test_fuzz_firmware_answers_every_command_and_never_raises(commands):
    b = Bench(instant=True)
    hello(b)
    for i, (verb, fields) in enumerate(commands, start=2):
        replies = [f for f in b.send(verb, fields, seq=i) if f.verb in ("ACK", "ERR")]
        assert len(replies) == 1 and replies[0].seq == i


def test_a_scripted_trial_owns_the_strike_arm():
    b = Bench()
    hello(b)
    b.send("TRIAL", {"id": 1, "v": 0.9, "dt": 400.0, "t1": 0.0, "t2": 21.27})
    b.run(50.0)
    for verb, fields in (
        ("SET", {"t1": -50, "t2": 0}),
        ("STRIKE", {"t1": 0, "t2": 0}),
        ("HOME", None),
    ):
        (err,) = [f for f in b.send(verb, fields) if f.verb == "ERR"]
        assert err.get("code") == "BUSY"
    (err,) = [f for f in b.send("LAUNCH", {"v": 0.5}) if f.verb == "ERR"]
    assert err.get("code") == "BUSY"


# ----- protocol 1.1 (docs/protocol.md sections 4-8)


def replies(frames):
    return [f for f in frames if f.verb in ("ACK", "ERR")]


def code_of(frames):
    (reply,) = replies(frames)
    return reply.get("code")


TRIAL_FIELDS = {"id": 1, "v": 0.9, "dt": 300.0, "t1": 0.0, "t2": 21.27}


def test_a_retried_opening_hello_is_answered_from_memory_even_after_many_commands():
    b = Bench()
    hello_fields = {"proto": "1.1", "host": "a", "nonce": "0000000A"}
    (first,) = replies(b.send("HELLO", hello_fields, seq=100))
    for i in range(80):  # more than the 64 remembered replies
        b.send("PING", seq=200 + i)
    (again,) = replies(b.send("HELLO", hello_fields, seq=100))
    assert again == first and again.get("sid") == first.get("sid")


def test_another_hello_forgets_every_reply_and_turns_telemetry_off():
    b = Bench(instant=True)
    b.send("HELLO", {"proto": "1.1", "host": "a", "nonce": "0000000A"}, seq=1)
    b.send("TELEM", {"hz": 50}, seq=2)
    b.send("LAUNCH", {"v": 0.5}, seq=3)
    assert b.fw.telemetry_hz == 50 and b.fw.n_launches == 1
    b.send("HELLO", {"proto": "1.1", "host": "b", "nonce": "0000000B"}, seq=1)
    assert b.fw.telemetry_hz == 0
    assert not [f for f in b.run(100.0) if f.verb == "TEL"]
    # The same bytes as the old host's LAUNCH are a new command for the new session.
    b.send("LAUNCH", {"v": 0.5}, seq=3)
    assert b.fw.n_launches == 2


def test_a_refused_hello_also_clears_the_memory():
    b = Bench(instant=True, protocol_version="1.1")
    hello(b)
    b.send("LAUNCH", {"v": 0.5}, seq=30)
    assert code_of(b.send("HELLO", {"proto": "2.0"}, seq=31)) == "VERSION"
    b.send("LAUNCH", {"v": 0.5}, seq=30)
    assert b.fw.n_launches == 2


def test_busy_carries_the_time_until_the_robot_is_free():
    b = Bench()
    hello(b)
    b.send("LAUNCH", {"v": 0.5})
    (err,) = replies(b.send("LAUNCH", {"v": 0.5}))
    retry_ms = int(err.get("retry"))
    assert err.get("code") == "BUSY" and retry_ms > 300  # the ball is still in the air
    b.run(retry_ms - 2.0)
    assert code_of(b.send("LAUNCH", {"v": 0.5})) == "BUSY"
    b.run(2.0)
    assert [f.verb for f in replies(b.send("LAUNCH", {"v": 0.5}))] == ["ACK"]


def test_busy_for_the_strike_arm_carries_retry_too():
    b = Bench()
    hello(b)
    b.send("STRIKE", {"t1": -100.0, "t2": -100.0})
    (err,) = replies(b.send("SET", {"t1": 0.0, "t2": 0.0}))
    assert err.get("code") == "BUSY" and int(err.get("retry")) > 0
    b.run(float(err.get("retry")))
    assert [f.verb for f in replies(b.send("SET", {"t1": 0.0, "t2": 0.0}))] == ["ACK"]


def _latched(b):
    hello(b)
    b.send("ESTOP")


def _in_flight(b):
    hello(b)
    b.send("LAUNCH", {"v": 0.9})


@pytest.mark.parametrize(
    ("setup", "verb", "fields", "code"),
    [
        (None, "FLY", None, "UNKNOWN_CMD"),  # UNKNOWN_CMD before NO_SESSION
        (None, "LAUNCH", {"v": "fast"}, "NO_SESSION"),  # NO_SESSION before BAD_ARG
        (hello, "TRIAL", {**TRIAL_FIELDS, "sid": 9, "v": "x"}, "NO_SESSION"),
        (_latched, "LAUNCH", {"v": "fast"}, "BAD_ARG"),  # BAD_ARG before ESTOP
        (_latched, "SET", {"t1": "x", "t2": 0}, "BAD_ARG"),
        (_latched, "STRIKE", {"t1": 0}, "BAD_ARG"),
        (_latched, "TRIAL", {"id": 1}, "BAD_ARG"),
        (_latched, "LAUNCH", {"v": 1.5}, "ESTOP"),  # ESTOP before RANGE
        (_latched, "SET", {"t1": 50, "t2": 0}, "ESTOP"),
        (_latched, "TRIAL", {**TRIAL_FIELDS, "dt": 5000.0}, "ESTOP"),
        (_in_flight, "LAUNCH", {"v": 1.5}, "RANGE"),  # RANGE before BUSY
        (_in_flight, "TRIAL", {**TRIAL_FIELDS, "t1": 90.0}, "RANGE"),
        (_in_flight, "TRIAL", {"id": 2, "v": 0.9}, "BAD_ARG"),  # BAD_ARG before BUSY
        (_in_flight, "LAUNCH", {"v": 0.9, "id": -3}, "BAD_ARG"),
        (_in_flight, "MAINT", None, "BUSY"),
        (hello, "RESULT", {"id": 0}, "BAD_ARG"),
        (hello, "RESULT", None, "BAD_ARG"),
        (hello, "RESULT", {"id": 77}, "UNKNOWN_TRIAL"),
        (hello, "TELEM", {"hz": "1e3"}, "BAD_ARG"),  # no exponents (section 2)
        (hello, "LAUNCH", {"v": "nan"}, "BAD_ARG"),
    ],
)
def test_refusals_follow_the_order_of_checks(setup, verb, fields, code):
    b = Bench()
    if setup is not None:
        setup(b)
    assert code_of(b.send(verb, fields)) == code


@pytest.mark.parametrize(
    ("verb", "fields", "cap"),
    [
        ("TRIAL", TRIAL_FIELDS, "trial"),
        ("TELEM", {"hz": 5}, "telemetry"),
        ("MAINT", None, "maintenance"),
    ],
)
def test_a_known_verb_without_its_capability_is_unsupported(verb, fields, cap):
    caps = {"hit_sensor", "trial", "telemetry", "maintenance"} - {cap}
    b = Bench(caps=caps)
    assert code_of(b.send(verb, fields)) == "UNSUPPORTED"  # even before a session
    ack = hello(b)
    assert cap not in ack.get("caps").split(",")
    assert code_of(b.send(verb, fields)) == "UNSUPPORTED"


def test_frames_fit_250_bytes_towards_a_1_0_host():
    long_serial = "SIM-" + "X" * 60
    b = Bench(serial_number=long_serial)
    (new_host,) = replies(b.send("HELLO", {"proto": "1.1", "host": "h", "nonce": "00000001"}))
    b2 = Bench(serial_number=long_serial)
    b2.fw.receive(encode(1, "HELLO", {"proto": "1.0", "host": "h"}))
    b2.fw.advance()
    raw = b2.fw.take_output().split(b"\n")[-2] + b"\n"
    assert len(raw) <= 250
    (old_host,) = FrameParser().feed(raw)
    assert old_host.get("model") == "Robota" and old_host.get("sid")
    assert len(encode(1, "ACK", new_host.as_dict())) > 250  # a 1.1 host gets it all
    assert new_host.get("serial") == long_serial


def _order(frames):
    return [f.get("ev") or f.verb for f in frames]


def test_frame_order_of_a_launch_a_strike_and_an_outcome():
    b = Bench()
    hello(b)
    b.send("TELEM", {"hz": 1})
    b.run(10.0)
    assert _order(b.send("LAUNCH", {"v": 0.9, "id": 4})) == ["LAUNCHED", "ACK"]
    assert _order(b.send("STRIKE", {"t1": 0.0, "t2": 21.27})) == ["STRIKE_STARTED", "ACK"]
    frames = b.run(1500.0)
    decided = [f for f in frames if f.get("ev") in ("HIT", "MISS")]
    i = frames.index(decided[0])
    assert _order(frames[i - 1 : i + 2])[0] == "TEL"
    assert _order(frames[i + 1 : i + 2]) == ["TRIAL_DONE"]
    assert frames[i - 1].get("t") == decided[0].get("t")  # the sample of that instant


def test_frame_order_of_estop_and_watchdog_during_a_launch():
    b = Bench()
    hello(b)
    b.send("TRIAL", TRIAL_FIELDS)
    assert _order(b.send("ESTOP")) == ["ESTOP", "TRIAL_DONE", "ACK"]
    b.send("RESET")
    b.run(400.0)
    b.send("TRIAL", {**TRIAL_FIELDS, "id": 2})
    frames = b.run(300.0, heartbeat=False)
    assert _order(events(frames)) == ["WATCHDOG", "TRIAL_DONE"]
    (done,) = events(frames, "TRIAL_DONE")
    assert done.get("why") == "watchdog"


def test_estop_while_latched_and_reset_while_free_change_nothing():
    b = Bench()
    hello(b)
    assert _order(b.send("RESET")) == ["ACK"]
    assert _order(b.send("ESTOP")) == ["ESTOP", "ACK"]
    assert _order(b.send("ESTOP")) == ["ACK"]
    assert b.fw.is_estopped
    assert _order(b.send("RESET")) == ["ESTOP_RESET", "ACK"]
    assert _order(b.send("RESET")) == ["ACK"]
    assert not b.fw.is_estopped


def test_watchdog_trips_once_per_silence_even_when_idle_and_does_not_latch():
    b = Bench()
    hello(b)
    assert len(events(b.run(2000.0, heartbeat=False), "WATCHDOG")) == 1
    b.send("PING")
    assert len(events(b.run(2000.0, heartbeat=False), "WATCHDOG")) == 1
    assert _order(b.send("SET", {"t1": -10.0, "t2": 0.0})) == ["ACK"]
    b.run(100.0)
    assert b.fw.theta1_deg == -10.0


def test_a_1_0_host_may_reuse_its_ids_after_a_new_hello():
    # A 1.0 host counts trial ids from 1 on every connection: its HELLO forgets the launch ids.
    b = Bench()
    hello(b, proto="1.0")
    b.send("TRIAL", TRIAL_FIELDS)
    b.run(1500.0)
    (done,) = replies(b.send("RESULT", {"id": 1}))
    assert done.get("state") == "done"
    hello(b, proto="1.0")  # the host restarted
    frames = b.send("TRIAL", TRIAL_FIELDS)
    assert len(events(frames, "LAUNCHED")) == 1 and b.fw.n_launches == 2
    (pending,) = replies(b.send("RESULT", {"id": 1}))
    assert pending.get("state") == "pending"


# ----- protocol 1.2: the trial id is the idempotency key (docs/protocol.md section 4)


def _trial(trial_id: int) -> dict:
    return {**TRIAL_FIELDS, "id": trial_id}


def test_a_repeated_trial_id_never_launches_again_even_past_the_reply_memory():
    b = Bench()
    hello(b)
    first = b.send("TRIAL", _trial(7), seq=500)
    (launched,) = events(first, "LAUNCHED")
    # In flight: a copy under a new seq is told the trial is pending, nothing moves.
    (pending,) = replies(b.send("TRIAL", _trial(7), seq=501))
    want_pending = {"cmd": "TRIAL", "id": "7", "t": launched.get("t"), "state": "pending"}
    assert pending.as_dict() == want_pending
    (done,) = events(b.run(1500.0), "TRIAL_DONE")
    for i in range(120):  # far past the 64 remembered replies
        b.send("PING", seq=1000 + i)
    frames = b.send("TRIAL", _trial(7), seq=500)  # the first copy's very bytes, 120 frames on
    frames += b.send("TRIAL", {**_trial(7), "v": 0.3}, seq=502)  # other fields, same id
    assert events(frames, "LAUNCHED") == [] and b.fw.n_launches == 1
    want = {k: v for k, v in done.fields if k not in ("ev", "t", "id")}
    for reply in replies(frames):
        assert reply.verb == "ACK" and reply.get("state") == "done"
        assert reply.get("t") == done.get("tl") == launched.get("t")
        assert {k: reply.get(k) for k in want} == want


def test_a_repeated_id_is_answered_before_estop_range_and_busy_but_after_bad_arg():
    b = Bench(instant=True)
    hello(b)
    b.send("TRIAL", _trial(3))
    b.send("LAUNCH", {"v": 0.5, "id": 4})
    assert code_of(b.send("TRIAL", {"id": 3, "v": 0.9})) == "BAD_ARG"
    b.send("ESTOP")
    (reply,) = replies(b.send("TRIAL", {**_trial(3), "dt": 9999.0}))  # also out of range
    assert reply.verb == "ACK" and reply.get("state") == "done"
    (reply,) = replies(b.send("LAUNCH", {"v": 0.5, "id": 4}))
    assert reply.verb == "ACK" and reply.get("cmd") == "LAUNCH" and reply.get("id") == "4"
    assert code_of(b.send("LAUNCH", {"v": 0.5})) == "ESTOP"  # id 0: teleoperated, never kept
    assert b.fw.n_launches == 2


def test_a_repeated_id_whose_record_is_gone_is_refused_and_256_ids_are_kept():
    b = Bench(instant=True)
    hello(b)
    for trial_id in range(1, 41):  # 40 trials: the records of the first 8 are gone
        assert events(b.send("TRIAL", _trial(trial_id)), "TRIAL_DONE")
    (err,) = replies(b.send("TRIAL", _trial(1)))
    assert (err.verb, err.get("code"), err.get("id")) == ("ERR", "REPEATED", "1")
    assert replies(b.send("TRIAL", _trial(40)))[0].get("state") == "done"
    for trial_id in range(41, 258):  # 257 launches with an id: the first one is forgotten
        b.send("LAUNCH", {"v": 0.5, "id": trial_id})
    assert b.fw.n_launches == 257
    assert code_of(b.send("TRIAL", _trial(2))) == "REPEATED"  # the 256th newest
    assert events(b.send("TRIAL", _trial(1)), "LAUNCHED")  # past the bound: a new trial


def test_a_reboot_clears_the_launch_ids():
    b = Bench(instant=True)
    hello(b)
    b.send("TRIAL", _trial(9))
    b.fw.reboot()
    hello(b)
    assert events(b.send("TRIAL", _trial(9)), "LAUNCHED")


def test_a_1_1_host_still_works_and_gets_the_same_protection():
    b = Bench()
    ack = hello(b, proto="1.1")
    assert ack.get("proto") == "1.2" and ack.get("sid")
    frames = b.send("TRIAL", {**_trial(11), "sid": ack.get("sid")}, seq=70)
    frames += b.run(1500.0)
    assert len(events(frames, "LAUNCHED")) == 1 and events(frames, "TRIAL_DONE")
    for i in range(80):
        b.send("PING", seq=100 + i)
    (reply,) = replies(b.send("TRIAL", {**_trial(11), "sid": ack.get("sid")}, seq=70))
    assert reply.get("state") == "done" and b.fw.n_launches == 1


def test_telemetry_keeps_its_schedule_on_the_robot_clock_when_the_thread_runs_late():
    b = Bench()
    hello(b)
    b.send("TELEM", {"hz": 50})
    frames = []
    for late_ms in (0.0, 7.0, 13.0, 3.0, 19.0, 0.5, 11.0):  # a host OS waking the thread late
        frames += b.run(20.0 + late_ms, step_ms=20.0 + late_ms, heartbeat=False)
    stamps = [float(f.get("t")) for f in frames if f.verb == "TEL"]
    assert len(stamps) >= 6
    assert all(t % 20.0 == 0.0 for t in stamps), stamps  # on the 20 ms grid, never late
    assert stamps == sorted(set(stamps))


def test_bytes_waiting_for_a_starved_thread_are_not_host_silence():
    b = Bench()
    hello(b)
    b.run(100.0)
    b.t_ms += 400.0  # the transport thread slept 400 ms; the host's PING came meanwhile
    b.fw.advance(is_host_data_pending=True)
    b.fw.receive(encode(0, "PING"))
    b.fw.advance()
    assert not events(b.parser.feed(b.fw.take_output()), "WATCHDOG")
    assert b.fw.n_watchdog_trips == 0
    b.t_ms += 400.0  # a real silence still trips it
    b.fw.advance()
    assert b.fw.n_watchdog_trips == 1


def test_a_late_thread_keeps_telemetry_in_time_order_around_an_outcome_sample():
    b = Bench()
    hello(b)
    b.send("TELEM", {"hz": 200})
    b.send("LAUNCH", {"v": 0.9})
    frames = b.run(400.0, step_ms=0.5)
    b.send("STRIKE", {"t1": 0.0, "t2": 21.27})
    # The thread wakes 30 ms late, past the outcome: its sample and the schedule's meet.
    frames += b.run(1500.0, step_ms=30.0)
    stamps = [float(f.get("t")) for f in frames if f.verb == "TEL"]
    assert events(frames, "TRIAL_DONE")
    assert stamps == sorted(set(stamps))


def test_stop_before_a_scripted_strike_cancels_it():
    b = Bench()
    hello(b)
    frames = b.send("TRIAL", {"id": 3, "v": 0.9, "dt": 300.0, "t1": 0.0, "t2": 21.27})
    frames += b.run(100.0)
    frames += b.send("STOP")
    frames += b.run(2000.0)
    assert events(frames, "STRIKE_STARTED") == []
    (done,) = events(frames, "TRIAL_DONE")
    assert done.get("out") == "miss" and done.get("dt") == "-" and done.get("ts") == "-"


def test_boot_is_stamped_zero_even_when_the_clock_ticks_during_it():
    """A capture on a busy machine said BOOT t=1.000: the real-time clock had moved between
    the boot's first line and its event. The robot clock counts from the boot: BOOT is 0."""
    ticks = iter(range(1_000_000))
    fw = SimulatedRobota(seed=0, clock_ms=lambda: float(next(ticks)))  # 1 ms a reading
    (boot,) = [x for x in fw.take_output().decode().splitlines() if "ev=BOOT" in x]
    assert " t=0.000" in boot, boot
    fw.reboot()
    (again,) = [x for x in fw.take_output().decode().splitlines() if "ev=BOOT" in x]
    assert " t=0.000" in again, again
