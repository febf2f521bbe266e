"""The simulated firmware as a state machine on a fake clock: timing, retries, e-stop, watchdog."""

from __future__ import annotations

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


def hello(b: Bench):
    (ack,) = [f for f in b.send("HELLO", {"proto": "1.0"}) if f.verb == "ACK"]
    return ack


def test_hello_reports_identity_and_commands_need_a_session():
    b = Bench()
    (err,) = [f for f in b.send("LAUNCH", {"v": 0.9}) if f.verb == "ERR"]
    assert err.get("code") == "NO_SESSION"
    ack = hello(b)
    assert ack.get("model") == "Robota" and ack.get("proto") == "1.1"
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
