"""The private channel between the window and its control core: connections made before the
core starts and handed to it at spawn (inherited), so there is no listening socket to race
for, no name to find and no key to keep.

The channel is `multiprocessing.Pipe()`: a socket pair (AF_UNIX) on Linux and macOS, handed to
the core as inherited file descriptors. Messages are bytes; `core_wire` says what is in them.
"""

from __future__ import annotations

import contextlib
import sys
from dataclasses import dataclass
from multiprocessing.connection import Connection, Pipe
from typing import Any

from robota_gui.core.core_wire import MAX_MESSAGE_BYTES

#: The command-line option that hands the core its end of the channel.
CHANNEL_ARG = "--channel"


@dataclass
class Channel:
    """One end: the connection it reads and the one it writes (the same one here)."""

    reader: Any  # multiprocessing.connection.Connection
    writer: Any

    def send(self, data: bytes) -> None:
        self.writer.send_bytes(data)

    def recv(self) -> bytes:
        """The next message (EOFError when the other end is gone; OSError for one that is
        longer than `MAX_MESSAGE_BYTES`, after which the channel is unusable)."""
        return self.reader.recv_bytes(MAX_MESSAGE_BYTES)

    def poll(self, timeout_s: float) -> bool:
        """Whether a message (or the other end's close) is there to read within `timeout_s`."""
        return self.reader.poll(timeout_s)

    def close(self) -> None:
        for conn in {id(self.reader): self.reader, id(self.writer): self.writer}.values():
            with contextlib.suppress(OSError):
                conn.close()


def open_pair() -> tuple[Channel, Channel]:
    """(the window's end, the core's end) of a new channel."""
    window, core = Pipe(duplex=True)
    return Channel(window, window), Channel(core, core)


def handover(end: Channel) -> tuple[list[str], dict[str, Any]]:
    """The command-line arguments and `subprocess.Popen` options that give a child `end` (and
    nothing else of ours): inherited file descriptors."""
    if sys.platform == "win32":
        raise OSError("the control core's channel is not handed over on Windows yet")
    reader, writer = end.reader.fileno(), end.writer.fileno()
    spec = f"{reader},{writer}"
    return [CHANNEL_ARG, f"fd:{spec}"], {"pass_fds": tuple(sorted({reader, writer}))}


def from_handover(value: str) -> Channel:
    """The core's end, from the `--channel` value `handover` gave it."""
    kind, _, spec = value.partition(":")
    reader_s, _, writer_s = spec.partition(",")
    reader, writer = int(reader_s), int(writer_s)
    if kind == "fd" and sys.platform != "win32":
        make: Any = Connection
    else:
        raise ValueError(f"a channel of kind {kind!r} cannot be opened on {sys.platform}")
    if reader == writer:
        conn = make(reader)
        return Channel(conn, conn)
    return Channel(make(reader, writable=False), make(writer, readable=False))
