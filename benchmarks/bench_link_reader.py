"""How fast the host reads what a robot sends: `FrameParser` alone, and `SerialRobot` behind a
robot that floods its link.

Target (issue 24): the host reads and decodes at least 1 MB/s of valid frames, more than ten
times a 115 200-baud line. Two floods: TEL frames padded to the 512-byte limit with keys the
host does not know (allowed by section 2), and plain TEL frames (about 80 bytes; 2 kHz of them
is what a robot sends when nobody asked). The flooding robot runs in a process of its own (a
simulated Robota that answers every command, sending TEL frames whenever the link takes them),
on a pty and on TCP, so the figures are the host's. Also shown: the round trip of `STATE`
while the flood runs (the reply waits behind what the OS already holds).

Peer in the same run: the reader before issue 24 (`wire.py` and `serial_robot.py` at commit
462c87a, loaded from git), when git has that commit.
Run: python benchmarks/bench_link_reader.py [--quick]
"""

from __future__ import annotations

import argparse
import binascii
import contextlib
import math
import os
import select
import socket
import statistics
import subprocess
import sys
import threading
import time
import types
from collections.abc import Callable
from pathlib import Path

from robota_gui.robot import wire
from robota_gui.robot.interface import RobotError
from robota_gui.robot.serial_robot import SerialRobot

#: The implementation before issue 24, for the peer figures.
OLD_COMMIT = "462c87a4982471ca5429983bd75af734f68f6518"
TARGET_MB_S = 1.0
_REPO = Path(__file__).resolve().parent.parent
_TEL = "TEL t={t:.3f} t1=-12.50 t2=20.75 la=idle sa=tracking es=0 tr=0"


def tel_frame(seq: int, t_ms: float, *, is_padded: bool) -> bytes:
    """One TEL frame; padded ones carry unknown keys up to exactly 512 bytes."""
    body = f"{seq} " + _TEL.format(t=t_ms)
    if is_padded:
        room = wire.MAX_FRAME_BYTES - (len(body) + 7)  # "$" "*" 4 hex "\n"
        i = 0
        while room > 4:
            key = f"pad{i}"
            n = min(64, room - len(key) - 2)
            body += f" {key}=" + "p" * n
            room -= len(key) + 2 + n
            i += 1
    raw = body.encode("ascii")
    return b"$" + raw + b"*" + b"%04X" % binascii.crc_hqx(raw, 0xFFFF) + b"\n"


def flood_bytes(n_frames: int, *, is_padded: bool) -> bytes:
    return b"".join(
        tel_frame(i % 65536, 0.5 * i, is_padded=is_padded) for i in range(1, n_frames + 1)
    )


# ----- the implementation before issue 24


def load_old() -> tuple[type, type] | None:
    """(FrameParser, SerialRobot) as they were at OLD_COMMIT, or None without git."""

    def show(path: str) -> str:
        return subprocess.run(
            ["git", "-C", str(_REPO), "show", f"{OLD_COMMIT}:{path}"],
            capture_output=True,
            text=True,
            check=True,
        ).stdout

    try:
        wire_src = show("robota_gui/robot/wire.py")
        robot_src = show("robota_gui/robot/serial_robot.py")
    except (OSError, subprocess.CalledProcessError):
        return None
    old_wire = _exec_module("_bench_old_wire", wire_src)
    # The old driver imports the old wire module; everything else is today's.
    saved = sys.modules["robota_gui.robot.wire"]
    sys.modules["robota_gui.robot.wire"] = old_wire
    try:
        old_robot = _exec_module("_bench_old_serial_robot", robot_src)
    finally:
        sys.modules["robota_gui.robot.wire"] = saved
    return old_wire.FrameParser, old_robot.SerialRobot


def _exec_module(name: str, source: str) -> types.ModuleType:
    module = types.ModuleType(name)
    sys.modules[name] = module
    exec(compile(source, f"<{name}>", "exec"), module.__dict__)
    return module


# ----- FrameParser alone


def bench_parser(parser_class: type, data: bytes, chunk: int, min_s: float) -> tuple[float, int]:
    """MB/s and frames decoded, feeding `data` in `chunk`-byte reads for at least `min_s`."""
    n_bytes = n_frames = 0
    t0 = time.perf_counter()
    while True:
        parser = parser_class()
        for i in range(0, len(data), chunk):
            n_frames += len(parser.feed(data[i : i + chunk]))
        n_bytes += len(data)
        elapsed = time.perf_counter() - t0
        if elapsed >= min_s:
            return n_bytes / elapsed / 1e6, n_frames


# ----- the flooding robot (its own process)


def serve(transport: str, is_padded: bool) -> None:
    """A simulated Robota that answers every command and fills the link with TEL frames."""
    from robota_gui.robot.simulated_robota import SimulatedRobota

    # The parent closing our stdin ends us (it may be killed without cleaning up).
    threading.Thread(target=lambda: (sys.stdin.read(), os._exit(0)), daemon=True).start()
    fw = SimulatedRobota(seed=0, instant=True)
    if transport == "pty":
        import tty

        fd, slave = os.openpty()
        tty.setraw(slave)
        print(os.ttyname(slave), flush=True)
    else:
        server = socket.create_server(("127.0.0.1", 0))
        print(f"socket://127.0.0.1:{server.getsockname()[1]}", flush=True)
        conn, _ = server.accept()
        fd = conn.fileno()
    os.set_blocking(fd, False)
    out = bytearray(fw.take_output())
    replies: list[bytes] = []
    while True:
        flooding = fw.session_id != 0  # from the first HELLO on
        ready, writable, _ = select.select([fd], [fd] if out or flooding else [], [], 0.005)
        if ready:
            with contextlib.suppress(BlockingIOError, OSError):
                data = os.read(fd, 65536)
                if not data and transport == "tcp":
                    return
                fw.receive(data)
        fw.advance()
        replies.append(fw.take_output())
        if not writable:
            continue
        if not out:
            # Replies go between frames, never inside one: the flood resumes after them.
            out += b"".join(replies)
            replies.clear()
            if flooding:
                seq = fw._event_seq  # TEL and EVT share the robot's counter
                out += b"".join(
                    tel_frame((seq + i) % 65536, fw.now_ms(), is_padded=is_padded)
                    for i in range(32)
                )
                fw._event_seq = (seq + 32) % 65536
        with contextlib.suppress(BlockingIOError):
            del out[: os.write(fd, out)]


class FloodingRobot:
    def __init__(self, transport: str, is_padded: bool) -> None:
        args = [sys.executable, __file__, "--serve", transport, "padded" if is_padded else "tel"]
        self.proc = subprocess.Popen(args, stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
        assert self.proc.stdout is not None
        self.url = self.proc.stdout.readline().strip()

    def __enter__(self) -> FloodingRobot:
        return self

    def __exit__(self, *exc: object) -> None:
        assert self.proc.stdin is not None
        self.proc.stdin.close()
        self.proc.wait(timeout=5)


def bench_robot(
    robot_class: Callable[..., SerialRobot], transport: str, is_padded: bool, duration_s: float
) -> tuple[float, float, int, float]:
    """MB/s read by a SerialRobot, frames/s, frames lost, median STATE round trip (ms)."""
    frame_len = len(tel_frame(1, 1.0, is_padded=is_padded))
    with FloodingRobot(transport, is_padded) as robota:
        robot = robot_class(robota.url, telemetry_hz=0, timeout_s=2.0)
        robot.connect()
        try:
            time.sleep(0.3)
            s0, t0 = robot.stats(), time.monotonic()
            time.sleep(duration_s)
            s1, t1 = robot.stats(), time.monotonic()
            rtts = []
            for _ in range(10):
                start = time.perf_counter()
                try:
                    robot.query_state()
                except RobotError:  # the reply is stuck behind what the host has not read
                    rtts.append(math.inf)
                    break
                rtts.append((time.perf_counter() - start) * 1000.0)
        finally:
            robot.disconnect()
    rate = (s1.n_telemetry - s0.n_telemetry) / (t1 - t0)
    lost = s1.n_unsolicited_lost - s0.n_unsolicited_lost
    return rate * frame_len / 1e6, rate, lost, statistics.median(rtts)


def _ms(value: float) -> str:
    return f"{value:.1f} ms" if math.isfinite(value) else "no reply in 3 tries of 2 s"


def _verdict(mb_s: float) -> str:
    return "ok" if mb_s >= TARGET_MB_S else "MISSED"


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="shorter runs")
    ap.add_argument("--serve", nargs=2, metavar=("TRANSPORT", "KIND"), help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.serve:
        serve(args.serve[0], args.serve[1] == "padded")
        return 0
    min_s = 0.5 if args.quick else 2.0
    duration_s = 1.0 if args.quick else 3.0
    old = load_old()
    if old is None:
        print(f"(no git commit {OLD_COMMIT[:7]}: no peer figures)")
    peers: list[tuple[str, type, Callable[..., SerialRobot]]] = [
        ("now", wire.FrameParser, SerialRobot)
    ]
    if old is not None:
        peers.append(("before", old[0], old[1]))
    for is_padded in (True, False):
        kind = "TEL padded to 512 B" if is_padded else "plain TEL (~80 B)"
        data = flood_bytes(8000 if is_padded else 40000, is_padded=is_padded)
        for chunk in (4096, 65536):
            figures = {
                label: bench_parser(parser, data, chunk, min_s) for label, parser, _ in peers
            }
            now = figures["now"][0]
            ratio = f", {now / figures['before'][0]:.1f}x before" if "before" in figures else ""
            before = f" (before: {figures['before'][0]:.2f} MB/s)" if "before" in figures else ""
            print(
                f"FrameParser, {kind}, {chunk}-byte reads: {now:.2f} MB/s{before}{ratio}  "
                f"[target >= {TARGET_MB_S:.0f} MB/s: {_verdict(now)}]"
            )
        for transport in ("pty", "tcp"):
            figures = {}
            for label, _, robot_class in peers:
                figures[label] = bench_robot(robot_class, transport, is_padded, duration_s)
            mb_s, rate, lost, rtt = figures["now"]
            line = (
                f"SerialRobot, {kind} flood over {transport}: {mb_s:.2f} MB/s "
                f"({rate:.0f} frames/s, {lost} lost, STATE round trip {_ms(rtt)})"
            )
            if "before" in figures:
                b_mb_s, _, _, b_rtt = figures["before"]
                line += (
                    f"; before: {b_mb_s:.3f} MB/s, STATE round trip {_ms(b_rtt)}, "
                    f"{mb_s / max(b_mb_s, 1e-9):.1f}x"
                )
            print(f"{line}  [target >= {TARGET_MB_S:.0f} MB/s: {_verdict(mb_s)}]")
    return 0


if __name__ == "__main__":
    sys.exit(main())
