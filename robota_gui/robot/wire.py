"""Robota wire format: pure functions between bytes and `Frame`s, and an incremental parser.

No I/O and no threads here; the grammar is documented in docs/protocol.md ("Framing").
"""

from __future__ import annotations

import binascii
import re
from collections.abc import Mapping
from dataclasses import dataclass

#: Longest frame accepted, from `$` to `\n` inclusive (protocol 1.1). Longer input is discarded.
MAX_FRAME_BYTES = 512
#: Longest frame a 1.0 peer accepts: a robot keeps within it when the host says `proto=1.0`.
MAX_FRAME_BYTES_1_0 = 250
MAX_SEQ = 65535

_VERB_RE = re.compile(r"[A-Z][A-Z_]{0,11}\Z")
_KEY_RE = re.compile(r"[a-z][a-z0-9_]{0,11}\Z")
# Printable ASCII except space and the three framing characters.
_VALUE_RE = re.compile(r"[!-~]{1,64}\Z")
_FORBIDDEN_IN_VALUE = frozenset("$*=")
# Upper case only: a byte with its case bit flipped (0x20, a common single-bit error) turns a
# valid hex digit into another spelling of the same digit, which the CRC itself cannot see.
_CRC_RE = re.compile(rb"[0-9A-F]{4}\Z")
# The whole checked body in one match (section 2's grammar): seq, verb, then " key=value"
# pairs. Values are printable ASCII except space, "$", "*" and "=".
_BODY_RE = re.compile(
    r"([0-9]{1,5}) ([A-Z][A-Z_]{0,11})((?: [a-z][a-z0-9_]{0,11}=[!-#%-)+-<>-~]{1,64})*)\Z"
)
_PAIR_RE = re.compile(r" ([^=]+)=([^ ]+)")


def crc16_ccitt(data: bytes) -> int:
    """CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF, no reflection, no final xor).

    Check value: crc16_ccitt(b"123456789") == 0x29B1. `binascii.crc_hqx` is this CRC (the
    XMODEM one, started at 0xFFFF), in C: the reader decodes megabytes a second with it.
    """
    return binascii.crc_hqx(data, 0xFFFF)


def crc16_ccitt_bitwise(data: bytes) -> int:
    """The same CRC bit by bit, without a table, as an 8-bit MCU short of flash computes it:
    the reference `crc16_ccitt` is checked against."""
    crc = 0xFFFF
    for byte in data:
        crc ^= byte << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1021) & 0xFFFF if crc & 0x8000 else (crc << 1) & 0xFFFF
    return crc


class FrameError(ValueError):
    """A frame that cannot be encoded (bad verb, key or value)."""


@dataclass(frozen=True)
class Frame:
    """One message: sequence number, verb and ordered key=value fields (values are text)."""

    seq: int
    verb: str
    fields: tuple[tuple[str, str], ...] = ()

    def get(self, key: str, default: str | None = None) -> str | None:
        for k, v in self.fields:
            if k == key:
                return v
        return default

    def as_dict(self) -> dict[str, str]:
        return dict(self.fields)


def format_value(value: object) -> str:
    """Text form of a field value: bools as 1/0, floats with 3 decimals, the rest via str()."""
    if isinstance(value, bool):
        return "1" if value else "0"
    if isinstance(value, float):
        text = f"{value:.3f}"
        return "0.000" if text == "-0.000" else text
    return str(value)


def make_frame(seq: int, verb: str, fields: Mapping[str, object] | None = None) -> Frame:
    """Build a frame, formatting values with `format_value`; None values are left out."""
    pairs = tuple((k, format_value(v)) for k, v in (fields or {}).items() if v is not None)
    return Frame(seq, verb, pairs)


def _check(frame: Frame) -> None:
    if not 0 <= frame.seq <= MAX_SEQ:
        raise FrameError(f"sequence number {frame.seq} is outside 0..{MAX_SEQ}")
    if not _VERB_RE.match(frame.verb):
        raise FrameError(f"verb {frame.verb!r} must be 1-12 capital letters or '_'")
    for key, value in frame.fields:
        if not _KEY_RE.match(key):
            raise FrameError(f"key {key!r} must be 1-12 lower-case letters, digits or '_'")
        if not _VALUE_RE.match(value) or _FORBIDDEN_IN_VALUE.intersection(value):
            raise FrameError(f"value {value!r} of {key} must be printable, without ' $*='")


def frame_body(frame: Frame) -> bytes:
    """The checked part of a frame: everything between `$` and `*`."""
    parts = [str(frame.seq), frame.verb, *(f"{k}={v}" for k, v in frame.fields)]
    return " ".join(parts).encode("ascii")


def encode_frame(frame: Frame) -> bytes:
    """`$<seq> <VERB> k=v ...*<CRC16 hex>\\n`; raises FrameError on fields that cannot be sent."""
    _check(frame)
    body = frame_body(frame)
    data = b"$" + body + b"*" + f"{crc16_ccitt(body):04X}".encode("ascii") + b"\n"
    if len(data) > MAX_FRAME_BYTES:
        raise FrameError(f"frame of {len(data)} bytes exceeds {MAX_FRAME_BYTES}")
    return data


def encode(seq: int, verb: str, fields: Mapping[str, object] | None = None) -> bytes:
    """Shorthand for `encode_frame(make_frame(...))`."""
    return encode_frame(make_frame(seq, verb, fields))


def decode_frame(line: bytes) -> Frame | None:
    """One complete line (with or without the trailing newline) to a Frame, or None if the
    line is not a valid frame (bad check, bad grammar, non-ASCII). Never raises."""
    try:
        if line.endswith(b"\n"):
            line = line[:-1]
        if line.endswith(b"\r"):
            line = line[:-1]
        if len(line) + 1 > MAX_FRAME_BYTES or not line.startswith(b"$"):
            return None
        star = line.rfind(b"*")
        if star < 0:
            return None
        body, check = line[1:star], line[star + 1 :]
        if not _CRC_RE.match(check) or int(check, 16) != binascii.crc_hqx(body, 0xFFFF):
            return None
        match = _BODY_RE.match(body.decode("ascii"))
        if match is None:
            return None
        seq_text, verb, rest = match.groups()
        seq = int(seq_text)
        if seq > MAX_SEQ:
            return None
        # The grammar matched: every " key=value" after the verb is one pair.
        return Frame(seq, verb, tuple(_PAIR_RE.findall(rest)))
    except (ValueError, UnicodeDecodeError):
        return None


class FrameParser:
    """Incremental parser: feed it bytes as they arrive, get whole valid frames back.

    Resynchronises on `$`: a frame cut short by a new `$`, a frame longer than
    MAX_FRAME_BYTES, or one failing its check is counted in `n_bad_frames` and skipped;
    bytes outside frames are counted in `n_discarded_bytes`. Never raises on any input.
    `n_bad_numbered_frames` counts the bad frames whose `$` is followed by a digit, as a
    Robota frame's sequence number is: a damaged frame from a robot, not another device's
    `$`-led line (an NMEA sentence's `$GPGGA`, say).
    """

    def __init__(self) -> None:
        self._pending = bytearray()  # an unfinished frame, starting with b"$"
        self.n_frames = 0
        self.n_bad_frames = 0
        self.n_bad_numbered_frames = 0
        self.n_discarded_bytes = 0

    def feed(self, data: bytes) -> list[Frame]:
        frames: list[Frame] = []
        buf = bytes(self._pending) + bytes(data)
        self._pending.clear()
        i, n = 0, len(buf)
        # Searches are bounded so that any input parses in linear time: the next newline is
        # looked up once and reused until parsing passes it, and a `$` is searched for only
        # up to that newline (or one frame length on).
        newline = -1
        while i < n:
            if buf[i] != 0x24:  # "$"
                start = buf.find(b"$", i)
                stop = n if start < 0 else start
                self.n_discarded_bytes += _count_noise(buf, i, stop)
                i = stop
                continue
            if newline <= i:
                newline = buf.find(b"\n", i + 1)
                if newline < 0:
                    newline = n  # none before the end: remember that, do not search again
            end = min(newline, i + MAX_FRAME_BYTES)
            dollar = buf.find(b"$", i + 1, end)
            if dollar >= 0:
                # A new frame begins before this one ended: the link lost bytes.
                self._bad(buf, i)
                i = dollar
                continue
            if newline >= n:  # no end of frame yet
                if n - i >= MAX_FRAME_BYTES:
                    self._bad(buf, i)
                    self.n_discarded_bytes += n - i
                else:
                    self._pending.extend(buf[i:])
                break
            if newline - i + 1 > MAX_FRAME_BYTES:
                # Over-long: drop it whole; parsing resumes at the next `$` after it.
                self._bad(buf, i)
                i = newline + 1
                continue
            frame = decode_frame(buf[i : newline + 1])
            if frame is None:
                self._bad(buf, i)
            else:
                self.n_frames += 1
                frames.append(frame)
            i = newline + 1
        return frames

    def _bad(self, buf: bytes, i: int) -> None:
        self.n_bad_frames += 1
        if i + 1 < len(buf) and 0x30 <= buf[i + 1] <= 0x39:
            self.n_bad_numbered_frames += 1

    def reset(self) -> None:
        """Forget a partial frame (after a reconnect); counters are kept."""
        self._pending.clear()


def _count_noise(buf: bytes, start: int, stop: int) -> int:
    # Line ends between frames are normal (a terminal may add "\r"); anything else is noise.
    return sum(1 for b in buf[start:stop] if b not in (0x0A, 0x0D))
