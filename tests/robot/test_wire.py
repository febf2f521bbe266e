"""Wire format: byte-exact frames, CRC, resynchronising parser (fuzzed), and the doc's examples."""

from __future__ import annotations

import re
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


def test_the_docs_handshake_transcript_is_what_the_firmware_says():
    from robota_gui.robot.simulated_robota import SimulatedRobota

    text = DOC.read_text(encoding="utf-8").split("## 11.")[1]
    block = text.split("```")[1].strip().splitlines()
    t_ms = [0.0]
    fw = SimulatedRobota(seed=0, clock_ms=lambda: t_ms[0])
    fw.advance()
    said = [f"< {line}" for line in fw.take_output().decode().splitlines()]
    t_ms[0] = 12.0
    for line in block:
        if line.startswith("> "):
            said.append(line)
            fw.receive(line[2:].encode() + b"\n")
            fw.advance()
            said += [f"< {x}" for x in fw.take_output().decode().splitlines()]
    assert said == block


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
