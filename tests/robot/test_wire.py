"""Wire format: byte-exact frames, CRC, resynchronising parser (fuzzed), and the doc's examples."""

from __future__ import annotations

import itertools
import math
import re
import sys
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from robota_gui.robot.wire import (
    MAX_FRAME_BYTES,
    Frame,
    FrameError,
    FrameParser,
    crc16_ccitt,
    decode_frame,
    encode,
    encode_frame,
)

DOC = Path(__file__).resolve().parents[2] / "docs" / "protocol.md"


def test_crc_is_ccitt_false():
    assert crc16_ccitt(b"123456789") == 0x29B1
    assert crc16_ccitt(b"") == 0xFFFF


def test_encode_is_byte_exact():
    data = encode(7, "LAUNCH", {"v": 0.81})
    body = b"7 LAUNCH v=0.810"
    assert data == b"$" + body + b"*" + f"{crc16_ccitt(body):04X}".encode() + b"\n"
    assert decode_frame(data) == Frame(7, "LAUNCH", (("v", "0.810"),))


def test_encode_refuses_what_cannot_be_framed():
    for bad in (Frame(1, "launch"), Frame(70000, "PING"), Frame(1, "SET", (("t1", "a b"),))):
        with pytest.raises(FrameError):
            encode_frame(bad)
    with pytest.raises(FrameError):
        encode_frame(Frame(1, "SET", (("v", "$"),)))


def test_parser_resynchronises_after_garbage_and_partial_frames():
    good = encode(1, "PING") + encode(2, "STATE")
    parser = FrameParser()
    frames = parser.feed(b"\x00\xffnoise" + encode(9, "HOME")[:6] + good[:5])
    frames += parser.feed(good[5:] + b"$3 PING*0000\n")
    assert [f.seq for f in frames] == [1, 2]
    assert parser.n_bad_frames == 2  # the cut HOME frame and the bad check
    assert parser.n_discarded_bytes == 7


def test_only_damaged_robota_frames_count_as_numbered():
    p = FrameParser()
    good = encode(7, "PONG", {"t": 1})
    damaged = good.replace(b"PONG", b"PANG")  # the check no longer matches
    p.feed(b"$GPGGA,123519,4807.038,N*47\r\n" + damaged + b"$GPRMC,225446,A\n" + good)
    assert (p.n_frames, p.n_bad_frames, p.n_bad_numbered_frames) == (1, 3, 1)


def test_a_check_with_a_flipped_case_bit_is_refused():
    # "*D097" -> "*d097" is one corrupted byte (bit 0x20) that leaves the hex value as it was.
    data = encode(10469, "TEL", {"id": 10469, "v": 0.5})
    star = data.rindex(b"*")
    letters = [i for i in range(star + 1, len(data) - 1) if data[i : i + 1].isalpha()]
    assert letters, data
    for i in letters:
        flipped = bytearray(data)
        flipped[i] ^= 0x20
        assert decode_frame(bytes(flipped)) is None, bytes(flipped)
    assert decode_frame(data) is not None


def test_parser_accepts_frames_split_byte_by_byte_and_crlf():
    data = encode(42, "TELEM", {"hz": 500}).replace(b"\n", b"\r\n") * 3
    parser = FrameParser()
    frames = [f for b in data for f in parser.feed(bytes([b]))]
    assert [f.get("hz") for f in frames] == ["500"] * 3
    assert parser.n_bad_frames == 0


def test_parser_drops_overlong_frames():
    parser = FrameParser()
    frames = parser.feed(b"$1 PING " + b"x" * (MAX_FRAME_BYTES + 10) + b"\n" + encode(2, "PING"))
    assert [f.seq for f in frames] == [2]
    assert parser.n_bad_frames == 1


@settings(max_examples=300, deadline=None)
@given(st.lists(st.binary(max_size=80), max_size=8))
def test_fuzz_parser_never_raises_and_only_accepts_checked_frames(chunks):
    parser = FrameParser()
    for chunk in chunks:
        for frame in parser.feed(chunk):
            # Every accepted frame re-encodes to a frame whose check is right.
            assert decode_frame(encode_frame(frame)) == frame


@settings(max_examples=300, deadline=None)
@given(
    st.integers(0, 65535),
    st.sampled_from(["PING", "TEL", "TRIAL"]),
    st.integers(0, 200),
    st.integers(1, 255),
)
def test_fuzz_a_corrupted_byte_is_never_accepted(seq, verb, position, xor):
    data = bytearray(encode(seq, verb, {"id": seq, "v": 0.5}))
    i = position % (len(data) - 1)  # leave the newline alone
    data[i] ^= xor
    frames = FrameParser().feed(bytes(data))
    # CRC-16 catches every single-byte error: the frame is rejected, never misread.
    assert frames == []


def _doc_frames() -> list[bytes]:
    text = DOC.read_text(encoding="utf-8")
    return [
        m.group(1).encode() + b"\n"
        for m in re.finditer(r"^(?:[<>] )?(\$\S.*\*[0-9A-F]{4})$", text, re.M)
    ]


def test_every_example_in_the_protocol_doc_is_a_valid_frame():
    lines = _doc_frames()
    assert len(lines) >= 20
    for line in lines:
        frame = decode_frame(line)
        assert frame is not None, line
        assert encode_frame(frame) == line, line


def test_doc_shows_the_canonical_launch_frame():
    assert encode(7, "LAUNCH", {"v": 0.81}) in _doc_frames()


# ----- section 11: a real capture from the simulator, replayed byte for byte
#
# The listing was captured by `capture_session` below (`python tests/robot/test_wire.py`
# prints a new one): a host writing raw frames with pyserial to the simulator on its pty, the
# simulator's clock counting whole milliseconds like an MCU's. The replay feeds each host frame
# to a simulator on a hand-driven clock at the robot time the listing shows for it, ticking
# every millisecond in between as the transport thread does, and compares every robot frame.

#: The capture's simulator seed (its ball noise) and the host's seed (its opening seq, nonce
#: and first trial id: a real host draws them at random, section 4).
CAPTURE_SIM_SEED = 0
CAPTURE_HOST_SEED = 2024
#: The host's keep-alive (section 10): a PING whenever it has sent nothing for 50 ms.
KEEPALIVE_S = 0.050


def _section_11_lines(text: str | None = None) -> list[str]:
    """The `>`/`<` lines of every listing in section 11, in order."""
    text = text if text is not None else DOC.read_text(encoding="utf-8")
    section = text.split("\n## 11.")[1].split("\n## 12.")[0]
    return [line for line in section.splitlines() if re.match(r"[<>] \$", line)]


def _decode_line(line: str) -> Frame:
    frame = decode_frame(line[2:].encode())
    assert frame is not None, line
    return frame


def _t(frame: Frame) -> float | None:
    text = frame.get("t")
    return float(text) if text is not None and text != "-" else None


def _host_times(lines: list[str]) -> list[tuple[float, bytes]]:
    """Each host frame with the robot time it was executed at, read from the listing.

    A reply's `t` is that time (not in a repeated TRIAL's ACK, whose `t` is the launch's).
    ESTOP, RESET and TELEM are timed by the event or first sample they cause. Any other
    command (SET, RESULT, a refusal) by the latest robot time before it: what it does does
    not depend on the exact millisecond."""
    frames = [(line[0], _decode_line(line)) for line in lines]
    out: list[tuple[float, bytes]] = []
    latest = 0.0
    for i, (side, frame) in enumerate(frames):
        if side == "<":
            latest = max(latest, _t(frame) or 0.0)
            continue
        later = [f for s, f in frames[i + 1 :] if s == "<"]
        reply = next((f for f in later if f.verb in ("ACK", "ERR") and f.seq == frame.seq), None)
        caused = {"ESTOP": "ESTOP", "RESET": "ESTOP_RESET"}.get(frame.verb)
        when = None
        if reply is not None and reply.get("state") is None and frame.verb != "RESULT":
            when = _t(reply)
        if when is None and caused is not None and reply is not None:
            # The event comes before the ACK (section 6, frame order), and only if it changed
            # something: look between this command and its reply.
            upto = later[: later.index(reply)]
            when = next((_t(f) for f in upto if f.get("ev") == caused), None)
        if when is None and frame.verb == "TELEM" and frame.get("hz") != "0":
            when = next((_t(f) for f in later if f.verb == "TEL"), None)
        when = max(when if when is not None else latest, out[-1][0] if out else 0.0)
        out.append((when, encode_frame(frame)))
    return out


def replay_on_simulator(lines: list[str]) -> list[str]:
    """What the simulator says, frame by frame, when the host side of `lines` is replayed."""
    from robota_gui.robot.simulated_robota import SimulatedRobota

    clock = [0.0]
    fw = SimulatedRobota(seed=CAPTURE_SIM_SEED, clock_ms=lambda: clock[0])
    fw.take_output()  # the capture's host opened the port after this boot: it reboots it
    fw.reboot()
    said: list[bytes] = []

    def tick_to(t_ms: float) -> None:
        while clock[0] < t_ms:
            clock[0] += 1.0
            fw.advance()
            said.append(fw.take_output())

    fw.advance()
    said.append(fw.take_output())
    for when, data in _host_times(lines):
        tick_to(when)
        fw.advance()
        fw.receive(data)
        fw.advance()
        said.append(fw.take_output())
    robot_times = [_t(_decode_line(x)) or 0.0 for x in lines if x.startswith("<")]
    tick_to(math.ceil(max(robot_times)) + 2.0)
    return [f"< {x}" for x in b"".join(said).decode().splitlines()]


def test_section_11_is_a_capture_that_the_simulator_replays_byte_for_byte():
    lines = _section_11_lines()
    assert len(lines) >= 60
    assert replay_on_simulator(lines) == [x for x in lines if x.startswith("<")]


def test_section_11_host_keeps_the_watchdog_fed_and_numbers_every_command():
    """The listing respects what it documents: no host silence over 100 ms (section 8; the
    host's 50 ms keep-alive) except the one the last listing stages for the watchdog, and
    host seqs and robot seqs with no gap."""
    lines = _section_11_lines()
    host = [_decode_line(x) for x in lines if x.startswith(">")]
    robot = [_decode_line(x) for x in lines if x.startswith("<")]
    seqs = [f.seq for f in host]
    assert seqs == list(range(seqs[0], seqs[0] + len(seqs)))
    unsolicited = [f.seq for f in robot if f.verb in ("EVT", "TEL")]
    assert unsolicited == list(range(len(unsolicited)))
    times = [t for t, _ in _host_times(lines)][1:]  # from the HELLO that arms the watchdog
    assert max(b - a for a, b in itertools.pairwise(times)) <= 100.0
    (watchdog,) = [f for f in robot if f.get("ev") == "WATCHDOG"]
    assert _t(watchdog) == times[-1] + 250.0
    hits = [f for f in robot if f.get("ev") == "HIT"]
    assert hits and all(_t(h) < _t(watchdog) for h in hits)


def test_the_replay_would_catch_a_changed_frame():
    lines = _section_11_lines()
    i = next(i for i, x in enumerate(lines) if "ev=STRIKE_STARTED" in x and "id=" in x)
    strike = _decode_line(lines[i]).as_dict()
    wrong = encode(_decode_line(lines[i]).seq, "EVT", {**strike, "dt": "299.000"})
    changed = [*lines[:i], "< " + wrong.decode().strip(), *lines[i + 1 :]]
    assert replay_on_simulator(changed) != [x for x in changed if x.startswith("<")]
    assert replay_on_simulator(lines[:i] + lines[i + 1 :]) != [
        x for x in lines if x.startswith("<") and x != lines[i]
    ]


class _CaptureHost:
    """The host side of the capture: raw frames on pyserial, every frame logged in the order
    the host wrote or read it."""

    def __init__(self, url: str) -> None:
        import threading

        import serial

        self.port = serial.serial_for_url(url, baudrate=115200, timeout=0.005)
        self.log: list[str] = []
        self.frames: list[Frame] = []
        self.lock = threading.Lock()
        self._parser = FrameParser()
        self._stop = threading.Event()
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()
        self.last_send_s = 0.0

    def _read(self) -> None:
        while not self._stop.is_set():
            data = self.port.read(4096)
            for frame in self._parser.feed(data) if data else ():
                with self.lock:
                    self.log.append("< " + encode_frame(frame).decode().strip())
                    self.frames.append(frame)

    def send(self, seq: int, verb: str, fields: dict | None = None) -> int:
        import time

        data = encode(seq, verb, fields)
        with self.lock:
            self.log.append("> " + data.decode().strip())
        self.port.write(data)
        self.last_send_s = time.monotonic()
        return seq

    def find(self, predicate) -> Frame | None:
        with self.lock:
            return next((f for f in self.frames if predicate(f)), None)

    def close(self) -> None:
        self._stop.set()
        self._reader.join(timeout=2.0)
        self.port.close()


def capture_session(timeout_s: float = 20.0) -> list[str]:
    """Run the section 11 session against the simulator on its pty; the log, both directions.

    The host keeps the watchdog fed (a PING whenever it has sent nothing for 50 ms) until
    the last part, where it falls silent on purpose."""
    import random
    import time

    from robota_gui.robot.sim_link import start_embedded_simulator

    rng = random.Random(CAPTURE_HOST_SEED)
    seq = [rng.randrange(1, 60000)]
    nonce = f"{rng.getrandbits(32):08X}"
    trial_id = rng.randrange(100_000, 999_999_999)
    sim = start_embedded_simulator(
        seed=CAPTURE_SIM_SEED, clock_ms=lambda: float(math.floor(time.monotonic() * 1000.0))
    )
    host = _CaptureHost(sim.url)
    deadline = time.monotonic() + timeout_s

    def command(verb: str, fields: dict | None = None) -> Frame:
        n = host.send(seq[0], verb, fields)
        seq[0] += 1
        return wait(lambda f: f.verb in ("ACK", "ERR") and f.seq == n)

    def wait_until(is_done, *, keep_alive: bool = True) -> None:
        while not is_done():
            assert time.monotonic() < deadline, "the capture took too long"
            if keep_alive and time.monotonic() - host.last_send_s >= KEEPALIVE_S:
                command("PING")
            time.sleep(0.001)

    def wait(predicate, *, keep_alive: bool = True) -> Frame:
        wait_until(lambda: host.find(predicate) is not None, keep_alive=keep_alive)
        found = host.find(predicate)
        assert found is not None
        return found

    def pause(seconds: float, *, keep_alive: bool = True) -> None:
        end = time.monotonic() + seconds
        wait_until(lambda: time.monotonic() >= end, keep_alive=keep_alive)

    try:
        # What the robot said before the host opened the port may or may not have reached it:
        # a PING answered marks the end of that, then a reboot starts the listing with BOOT.
        command("PING")
        with host.lock:
            host.log.clear()
            host.frames.clear()
        sim.reboot()
        wait(lambda f: f.get("ev") == "BOOT", keep_alive=False)
        pause(0.02, keep_alive=False)
        hello = command("HELLO", {"proto": "1.2", "host": "robota-gui", "nonce": nonce})
        sid = hello.get("sid")
        command("TELEM", {"hz": 0})
        command("STATE")
        command("SET", {"t1": -10.0, "t2": 5.5})
        pause(0.06)
        # A scripted trial; a copy of it under a new seq while it is in flight (a 1.2 host may
        # resend it whenever it likes), its record, and another copy once it is done.
        trial = {"id": trial_id, "v": 0.91, "dt": 298.0, "t1": 0.0, "t2": 21.27, "sid": sid}
        command("TRIAL", trial)
        pause(0.1)
        command("TRIAL", trial)
        wait(lambda f: f.get("ev") == "TRIAL_DONE")
        command("RESULT", {"id": trial_id})
        command("TRIAL", trial)
        pause(0.06)
        # Refusals, the emergency stop (no motion command while it is latched), a
        # teleoperated strike, and telemetry at 2 Hz while the host falls silent.
        command("LAUNCH", {"v": 1.5, "id": trial_id + 1, "sid": sid})
        command("FLY")
        command("ESTOP")
        command("STATE")
        command("RESET")
        pause(0.06)
        command("STRIKE", {"t1": 0.0, "t2": 21.27})
        command("TELEM", {"hz": 2})
        tels = lambda f: f.verb == "TEL"  # noqa: E731
        wait(lambda f: f.get("ev") == "WATCHDOG", keep_alive=False)
        n_tel = sum(1 for f in list(host.frames) if tels(f))
        wait(lambda f: sum(1 for g in list(host.frames) if tels(g)) > n_tel, keep_alive=False)
        with host.lock:
            return list(host.log)
    finally:
        host.close()
        sim.close()


@pytest.mark.timeout(120)
def test_a_fresh_capture_replays_like_the_documented_one():
    """The replay reproduces a live run byte for byte, so the listing of section 11 is what
    a real session looks like, not a hand edit. On a loaded machine the host may be late;
    the replay follows whatever really happened."""
    lines = capture_session()
    assert any("ev=TRIAL_DONE" in x for x in lines)
    assert replay_on_simulator(lines) == [x for x in lines if x.startswith("<")]


@pytest.mark.timeout(60)
def test_a_flood_of_frame_starts_parses_in_linear_time():
    # 3 MB of `$` then a frame: a parser that searched for the newline from every `$` needs
    # minutes for it (quadratic), far beyond the timeout; a linear one a second or two.
    parser = FrameParser()
    good = encode(9, "PING")
    assert parser.feed(b"$" * 3_000_000 + good) == [decode_frame(good)]
    assert parser.n_bad_frames == 3_000_000


def test_a_frame_of_512_bytes_is_accepted_and_one_over_it_is_dropped():
    body_fields = {f"k{i}": "v" * 60 for i in range(7)}
    frame = encode(1, "ACK", body_fields)
    assert len(frame) <= 512
    assert FrameParser().feed(frame)
    body = frame[1:-6] + b" x=" + b"e" * (513 - len(frame) - 3)
    over = b"$" + body + f"*{crc16_ccitt(body):04X}\n".encode()
    assert len(over) == 513 and decode_frame(over[:-1]) is None
    assert FrameParser().feed(over + frame) == [decode_frame(frame)]


if __name__ == "__main__":
    # A new capture for docs/protocol.md section 11, one frame a line.
    sys.stdout.write("\n".join(capture_session()) + "\n")
