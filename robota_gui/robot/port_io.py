"""The serial port as the driver uses it: opening a pyserial URL (with an operator's words for
why it failed), and reading everything the OS holds at once. No frames, no threads here."""

from __future__ import annotations

import contextlib
import errno
import os
import select
import socket

import serial

from robota_gui.robot.interface import RobotError

#: How long one read waits for a first byte; the link thread does its housekeeping in between.
_READ_TIMEOUT_S = 0.01
#: One socket read takes up to this much (pyserial's socket `in_waiting` says only 0 or 1, and
#: its `read(n)` waits its whole timeout for n bytes: a 1 MB/s robot needs neither).
SOCKET_CHUNK = 1 << 18
#: A write that makes no progress for this long means a wedged port. pyserial measures its
#: write timeout from the start of the call, so a process stalled that long by the OS after
#: the bytes went out also "timed out"; the link was then dropped for a write that succeeded.
#: It must therefore be far longer than the worst stall of a busy machine.
_WRITE_STALL_S = 5.0


def is_uart(url: str) -> bool:
    """A real serial line (baud-limited), not a pty, a socket or another pyserial URL."""
    if "://" in url:
        return False
    try:
        real = os.path.realpath(url)
    except OSError:
        return True
    return not (real.startswith("/dev/pts/") or real.startswith("/dev/pty"))


def open_error(url: str, exc: BaseException) -> RobotError:
    """A pyserial open failure in words an operator can act on."""
    text = str(exc)
    code = getattr(exc, "errno", None)
    lowered = text.lower()
    if code in (errno.EBUSY, errno.EAGAIN) or "busy" in lowered or "exclusively lock" in lowered:
        return RobotError(
            "port_busy",
            f"{url} is busy: another program (or another Robota Workbench) has it open. "
            "Close it and try again.",
        )
    if (
        code in (errno.EACCES, errno.EPERM)
        or "permission" in lowered
        or "access is denied" in lowered
    ):
        return RobotError(
            "permission",
            f"Permission denied opening {url}. On Linux add yourself to the 'dialout' group "
            "(sudo usermod -aG dialout $USER), then log out and back in.",
        )
    if code == errno.ENOENT or "no such file" in lowered or "cannot find" in lowered:
        return RobotError(
            "not_found",
            f"There is no port {url}. Is the robot plugged in and powered? "
            "`robota-gui ports` lists the ports this computer sees.",
        )
    if "refused" in lowered:
        return RobotError("not_found", f"Nothing is listening at {url}. Is the simulator running?")
    return RobotError("link_lost", f"Could not open {url}: {text}")


def open_port(url: str, baudrate: int) -> serial.SerialBase:
    """`url` opened for the driver (exclusively, for a device path), its stale input dropped;
    RobotError in an operator's words when it cannot be."""
    kwargs: dict[str, object] = {
        "baudrate": baudrate,
        "timeout": _READ_TIMEOUT_S,
        "write_timeout": _WRITE_STALL_S,
    }
    if "://" not in url:
        kwargs["exclusive"] = True  # a second program must not share the robot
    try:
        ser = serial.serial_for_url(url, **kwargs)
    except (serial.SerialException, OSError) as exc:
        raise open_error(url, exc) from None
    except ValueError as exc:
        raise RobotError("not_found", f"{url} is not a usable port: {exc}") from None
    with contextlib.suppress(serial.SerialException, OSError):
        ser.reset_input_buffer()  # stale bytes from before we opened it
    return ser


def _socket_of(ser: serial.SerialBase) -> socket.socket | None:
    sock = getattr(ser, "_socket", None)  # pyserial's socket:// port
    return sock if isinstance(sock, socket.socket) else None


def read_some(ser: serial.SerialBase, buffer: bytearray) -> bytes:
    """Everything the OS holds now, or what arrives within _READ_TIMEOUT_S when it holds
    nothing; never a byte at a time (a robot may send 1 MB/s)."""
    sock = _socket_of(ser)
    if sock is not None:
        ready, _, _ = select.select([sock], [], [], _READ_TIMEOUT_S)
        if not ready:
            return b""
        try:
            n = sock.recv_into(buffer)
        except (BlockingIOError, InterruptedError):
            return b""
        if n == 0:
            raise serial.SerialException("the robot closed the connection")
        return bytes(memoryview(buffer)[:n])
    n = ser.in_waiting
    if n:
        return ser.read(n)
    data = ser.read(1)  # waits up to the port's timeout for a first byte
    n = ser.in_waiting if data else 0
    return data + ser.read(n) if n else data


def has_unread(ser: serial.SerialBase) -> bool:
    """The OS holds bytes from the robot that the link thread has not read."""
    sock = _socket_of(ser)
    if sock is not None:
        ready, _, _ = select.select([sock], [], [], 0)
        return bool(ready)
    return ser.in_waiting > 0


def has_unread_safe(ser: serial.SerialBase) -> bool:
    try:
        return has_unread(ser)
    except (serial.SerialException, OSError, ValueError):
        return False  # the next read reports the fault
