"""The private channel between the window and its control core: connections made before the
core starts and handed to it at spawn (inherited), so there is no listening socket to race
for, no name to find and no key to keep.

Two transports, one interface (`send`, `recv`, `poll`, `close`); messages are bytes and
`core_wire` says what is in them:
- `socketpair` (Linux, macOS): `multiprocessing.Pipe()`, a socket pair handed to the core as
  inherited file descriptors;
- `stdio` (Windows, where AF_UNIX and fd passing are not the platform's way, and anywhere on
  request): the core's standard input and output, the anonymous pipes every platform gives a
  child. Each message is a 4-byte length and its bytes. A reader thread reads them, so nothing
  calls select() on a pipe (Windows cannot). The core moves the pipes off fds 0 and 1 at once,
  so that nothing a library prints can reach the channel.
`default_transport()` picks the platform's; tests run both on Linux.
"""

from __future__ import annotations

import contextlib
import os
import queue
import struct
import subprocess
import sys
import threading
from dataclasses import dataclass
from multiprocessing.connection import Connection, Pipe
from typing import Any, Protocol

from robota_gui.core.core_wire import MAX_MESSAGE_BYTES

#: The command-line option that hands the core its end of the channel.
CHANNEL_ARG = "--channel"
#: The `--channel` value of the stdio transport.
STDIO = "stdio"
TRANSPORTS = ("socketpair", STDIO)


#: Names the transport for every core this process starts (tests; trying Windows' path on
#: Linux): `socketpair` or `stdio`.
TRANSPORT_ENV = "ROBOTA_CORE_TRANSPORT"


def default_transport() -> str:
    """`$ROBOTA_CORE_TRANSPORT`, else the platform's own: a socket pair where file descriptors
    can be inherited, stdio on Windows."""
    chosen = os.environ.get(TRANSPORT_ENV, "")
    if chosen in TRANSPORTS:
        return chosen
    return STDIO if sys.platform == "win32" else "socketpair"


class ChannelEnd(Protocol):
    """What either transport's end offers."""

    def send(self, data: bytes) -> None: ...
    def recv(self) -> bytes: ...
    def poll(self, timeout_s: float) -> bool: ...
    def close(self) -> None: ...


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


def from_handover(value: str) -> Channel | StreamChannel:
    """The core's end, from the `--channel` value `handover` gave it (or `stdio`)."""
    if value == STDIO:
        return core_end_from_stdio()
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


# ----- the stdio transport ------------------------------------------------------------------------

_LENGTH = struct.Struct(">I")
_GONE = object()  # what the reader thread queues when the other end has gone


class StreamChannel:
    """A channel over two byte streams (binary files): length-prefixed messages, read by a
    thread of its own into a queue, so `poll` and `recv` never select() on a pipe."""

    def __init__(self, reader: Any, writer: Any, name: str = "channel") -> None:
        self._reader = reader
        self._writer = writer
        self._write_lock = threading.Lock()
        self._inbox: queue.Queue[Any] = queue.Queue()
        self._head: Any = None  # a message taken by poll(), handed out by the next recv()
        self._thread = threading.Thread(
            target=self._read_loop, name=f"robota-{name}-reader", daemon=True
        )
        self._thread.start()

    def _read_exactly(self, n: int) -> bytes | None:
        chunks, left = [], n
        while left:
            chunk = self._reader.read(left)
            if not chunk:
                return None
            chunks.append(chunk)
            left -= len(chunk)
        return b"".join(chunks)

    def _read_loop(self) -> None:
        try:
            while True:
                head = self._read_exactly(_LENGTH.size)
                if head is None:
                    break
                (n,) = _LENGTH.unpack(head)
                if n > MAX_MESSAGE_BYTES:  # cut off, as the socket pair's recv_bytes does
                    self._inbox.put(OSError(f"a message of {n} bytes, over the limit"))
                    return
                body = self._read_exactly(n)
                if body is None:
                    break
                self._inbox.put(body)
        except (OSError, ValueError):  # closed under us
            pass
        self._inbox.put(_GONE)

    def send(self, data: bytes) -> None:
        with self._write_lock:
            try:
                self._writer.write(_LENGTH.pack(len(data)) + data)
                self._writer.flush()
            except ValueError as exc:  # a closed file
                raise OSError(str(exc)) from None

    def poll(self, timeout_s: float) -> bool:
        if self._head is None:
            try:
                self._head = self._inbox.get(timeout=max(timeout_s, 0.0))
            except queue.Empty:
                return False
        return True

    def recv(self) -> bytes:
        if self._head is None:
            item = None
            while item is None:  # a timeout in the loop keeps a signal handler able to run
                with contextlib.suppress(queue.Empty):
                    item = self._inbox.get(timeout=0.5)
        else:
            item, self._head = self._head, None
        if item is _GONE:
            self._head = _GONE  # and every later recv() too
            raise EOFError("the other end of the channel is gone")
        if isinstance(item, OSError):
            self._head = _GONE
            raise item
        return item

    def close(self) -> None:
        for stream in (self._writer, self._reader):
            with contextlib.suppress(OSError, ValueError):
                stream.close()


def stdio_popen_options() -> dict[str, Any]:
    """`subprocess.Popen` options that give a child the stdio channel."""
    return {"stdin": subprocess.PIPE, "stdout": subprocess.PIPE, "bufsize": 0}


def window_end_of(proc: subprocess.Popen[bytes]) -> StreamChannel:
    """The window's end of the stdio channel of a child started with `stdio_popen_options`."""
    assert proc.stdin is not None and proc.stdout is not None
    return StreamChannel(proc.stdout, proc.stdin, name="core-channel")


def core_end_from_stdio() -> StreamChannel:
    """The core's end: its stdin and stdout, moved to new descriptors; fds 0 and 1 then point
    at the null device and at stderr, so a library that prints never writes into the channel."""
    reader_fd, writer_fd = os.dup(0), os.dup(1)
    null = os.open(os.devnull, os.O_RDONLY)
    os.dup2(null, 0)
    os.close(null)
    os.dup2(2, 1)
    sys.stdout = sys.stderr
    if sys.platform == "win32":  # the CRT opens descriptors in text mode there
        import msvcrt

        msvcrt.setmode(reader_fd, os.O_BINARY)  # type: ignore[attr-defined]
        msvcrt.setmode(writer_fd, os.O_BINARY)  # type: ignore[attr-defined]
    return StreamChannel(
        os.fdopen(reader_fd, "rb", buffering=0),
        os.fdopen(writer_fd, "wb", buffering=0),
        name="window-channel",
    )
