"""Runs `SimulatedRobota` behind a real pseudo-terminal (or a TCP socket) with fault injection.

`start_embedded_simulator()` is what the app and the tests use: it returns a handle whose
`.url` a `SerialRobot` opens with pyserial exactly like a USB port.

Over 800 lines on purpose: one job, reaching the simulated robot (its pty and TCP ends, its
thread or child process, fault injection on the wire, and the cleanup of what a killed one
left behind), each part small and used by the others.
"""

from __future__ import annotations

import contextlib
import errno
import logging
import os
import random
import select
import socket
import sys
import tempfile
import threading
import time
from collections import deque
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, fields, replace
from typing import Any, TypeVar

from robota_gui.robot.physics import RobotaPhysics
from robota_gui.robot.simulated_robota import SimulatedRobota

_log = logging.getLogger(__name__)
T = TypeVar("T")

#: Longest the transport thread sleeps between firmware steps (the firmware "tick").
TICK_S = 0.001
#: Within this of a trial deadline the transport thread spins rather than sleeps.
SPIN_S = 0.0015
#: Bytes the simulated firmware can hold back when the host reads too slowly.
TX_BUFFER_BYTES = 64 * 1024
#: Longest delay a fault may put on each byte (latency_ms, jitter_ms).
MAX_DELAY_MS = 10_000.0


@dataclass(frozen=True)
class SimFaults:
    """Faults injected between the simulated firmware and the host.

    Rates are probabilities: `drop_rate` per byte (the byte is lost), `dup_rate` per byte (it
    arrives twice), `corrupt_rate` per byte (one of its bits is flipped), `garble_rate` per
    frame (one byte of the frame is replaced), all applied in both directions; `latency_ms`
    (+ uniform `jitter_ms`) delays every byte in each direction, keeping order. A stalled link
    passes nothing (the firmware's watchdog then trips); a disconnected one looks unplugged:
    the pty closes (the host sees an I/O error) and its path disappears until restored.
    `reboot_mid_trial_rate` is the chance that the robot reboots right after a launch.
    """

    latency_ms: float = 0.0
    jitter_ms: float = 0.0
    drop_rate: float = 0.0
    dup_rate: float = 0.0
    corrupt_rate: float = 0.0
    garble_rate: float = 0.0
    is_stalled: bool = False
    is_disconnected: bool = False
    reboot_mid_trial_rate: float = 0.0

    def __post_init__(self) -> None:
        for name in (
            "drop_rate",
            "dup_rate",
            "corrupt_rate",
            "garble_rate",
            "reboot_mid_trial_rate",
        ):
            value = getattr(self, name)
            if not 0.0 <= value <= 1.0:
                raise ValueError(f"{name} must be between 0 and 1, not {value}")
        for name in ("latency_ms", "jitter_ms"):
            # Past 10 s a byte's delay is no line fault but a link that is gone: say
            # is_stalled or is_disconnected for that.
            if not 0.0 <= getattr(self, name) <= MAX_DELAY_MS:
                raise ValueError(f"{name} must be between 0 and {MAX_DELAY_MS:g} ms")


_TRUE_WORDS = ("1", "true", "yes", "on")
_FALSE_WORDS = ("0", "false", "no", "off")


def parse_faults(specs: list[str] | tuple[str, ...]) -> SimFaults:
    """`["garble_rate=0.01", "latency_ms=5", "is_stalled"]` to SimFaults (ValueError in words)."""
    known = {f.name: f for f in fields(SimFaults)}
    values: dict[str, Any] = {}
    for spec in specs:
        name, sep, text = spec.partition("=")
        name = name.strip().replace("-", "_")
        if name not in known:
            raise ValueError(f"unknown fault '{name}'; known: {', '.join(sorted(known))}")
        if name.startswith("is_"):
            flag = text.strip().lower()
            if sep and flag not in _TRUE_WORDS + _FALSE_WORDS:
                raise ValueError(f"fault {name} is on or off (e.g. {name} or {name}=off)")
            values[name] = not sep or flag in _TRUE_WORDS
        else:
            try:
                values[name] = float(text)
            except ValueError:
                raise ValueError(f"fault {name} needs a number, e.g. {name}=0.01") from None
    return SimFaults(**values)


#: The pty link's folder is `robota-sim-<owner pid>-<random>` in the temporary folder: the pid
#: is in the name from the moment the folder exists, so a start that runs beside another's
#: creation never takes a live folder for a leftover.
SIM_DIR_PREFIX = "robota-sim-"
#: In each folder: "<pid> <start time>" of the process that made it (the start time tells a
#: reused pid from the owner).
OWNER_FILE = "owner"
_PTY_LINK = "ttyROBOTA"
#: The only names a simulator folder holds; a folder with anything else is left alone.
_SIM_DIR_ENTRIES = frozenset({OWNER_FILE, _PTY_LINK, _PTY_LINK + ".new"})
#: A folder made by a version that did not record its owner is removed once its pty link
#: points nowhere and it is older than this (it may be in the middle of being made).
_LEGACY_MIN_AGE_S = 60.0


def _proc_stat(pid: int) -> tuple[str, str]:
    """(state, start time) of process `pid` from /proc ("", "" where it does not tell): a pid
    reused after its owner died has another start time, and "Z" is a process that has ended."""
    try:
        with open(f"/proc/{pid}/stat", "rb") as f:
            stat = f.read()
    except OSError:
        return "", ""
    # Fields 3 and 22; the command name (field 2) is in parentheses and may hold spaces.
    after_name = stat.rpartition(b")")[2].split()
    if len(after_name) < 20:
        return "", ""
    return after_name[0].decode(), after_name[19].decode()


def _is_alive(pid: int, start_time: str) -> bool:
    if pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except OSError:
        return True  # e.g. another user's process has that pid now: not ours to judge
    state, now_start_time = _proc_stat(pid)
    if state == "Z":
        return False  # killed, not yet reaped by its parent: it holds no pty any more
    return not (start_time and now_start_time) or now_start_time == start_time


def _owner_of(name: str, dir_fd: int) -> tuple[int, str] | None:
    """(pid, start time) of a folder's owner, None for a folder of an older version (no pid
    in its name). The name's pid counts even when the owner file is not written yet."""
    pid_text, dash, _ = name[len(SIM_DIR_PREFIX) :].partition("-")
    if not (dash and pid_text.isdigit()):
        return None
    start_time = ""
    with contextlib.suppress(OSError, ValueError):
        fd = os.open(OWNER_FILE, os.O_RDONLY | os.O_NOFOLLOW, dir_fd=dir_fd)
        try:
            recorded_pid, _, start_time = os.read(fd, 200).decode().strip().partition(" ")
        finally:
            os.close(fd)
        if int(recorded_pid) != int(pid_text):
            start_time = ""  # not the record this name promises: judge by the pid alone
    return int(pid_text), start_time


def _is_leftover(name: str, dir_fd: int, st: os.stat_result) -> bool:
    owner = _owner_of(name, dir_fd)
    if owner is not None:
        return not _is_alive(*owner)
    if time.time() - st.st_mtime < _LEGACY_MIN_AGE_S:
        return False
    try:
        os.stat(_PTY_LINK, dir_fd=dir_fd)  # follows the link: does its pty still exist?
    except FileNotFoundError:
        return True
    except OSError:
        return False
    return False


def remove_stale_sim_folders(temp_dir: str | None = None) -> list[str]:
    """Remove the pty folders left by simulators whose process is gone (a SIGKILL never runs
    `shutdown`). Only folders of this user, that are real folders (a link is never followed)
    and hold nothing but a simulator's own entries, are removed. Returns the removed paths."""
    base = temp_dir or tempfile.gettempdir()
    removed: list[str] = []
    try:
        names = [n for n in os.listdir(base) if n.startswith(SIM_DIR_PREFIX)]
    except OSError:
        return removed
    uid = os.getuid() if hasattr(os, "getuid") else None
    for name in names:
        path = os.path.join(base, name)
        try:
            fd = os.open(path, os.O_RDONLY | os.O_DIRECTORY | os.O_NOFOLLOW)
        except OSError:
            continue  # a link, a file, or gone already
        try:
            st = os.fstat(fd)
            if uid is not None and st.st_uid != uid:
                continue
            entries = os.listdir(fd)
            if not set(entries) <= _SIM_DIR_ENTRIES or not _is_leftover(name, fd, st):
                continue
            for entry in entries:
                os.unlink(entry, dir_fd=fd)  # the link itself, never what it points to
            os.rmdir(path)  # a link put in its place since is refused (ENOTDIR), not followed
        except OSError as exc:
            _log.debug("simulator folder %s left: %s", path, exc)
            continue
        finally:
            os.close(fd)
        removed.append(path)
    if removed:
        _log.info("removed %d simulator folder(s) left by ended processes", len(removed))
    return removed


class _PtyEnd:
    """The robot's end of a pseudo-terminal, published under a stable symlink so that the
    host can reopen "the same port" after a simulated unplug."""

    def __init__(self) -> None:
        remove_stale_sim_folders()
        pid = os.getpid()
        self._dir = tempfile.mkdtemp(prefix=f"{SIM_DIR_PREFIX}{pid}-")
        # Written before the link exists: the next start reads whose folder it is.
        owner = os.open(
            os.path.join(self._dir, OWNER_FILE),
            os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_NOFOLLOW,
            0o600,
        )
        try:
            os.write(owner, f"{pid} {_proc_stat(pid)[1]}\n".encode())
        finally:
            os.close(owner)
        self.url = os.path.join(self._dir, _PTY_LINK)
        self.fd: int | None = None
        self._slave_fd: int | None = None
        self.open()

    def open(self) -> None:
        import tty

        master, slave = os.openpty()
        # Raw mode before the host opens it: no echo, no newline translation.
        tty.setraw(slave)
        os.set_blocking(master, False)
        tmp = self.url + ".new"
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        os.symlink(os.ttyname(slave), tmp)
        os.replace(tmp, self.url)
        # Keeping our own slave fd open means the host closing its end is not a hang-up here.
        self.fd, self._slave_fd = master, slave

    def close(self) -> None:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(self.url)
        for fd in (self.fd, self._slave_fd):
            if fd is not None:
                with contextlib.suppress(OSError):
                    os.close(fd)
        self.fd = self._slave_fd = None

    def read(self) -> bytes:
        assert self.fd is not None
        try:
            return os.read(self.fd, 65536)
        except BlockingIOError:
            return b""
        except OSError as exc:
            if exc.errno == errno.EIO:  # no host has the port open right now
                return b""
            raise

    def write(self, data: bytes) -> int:
        assert self.fd is not None
        try:
            return os.write(self.fd, data)
        except (BlockingIOError, OSError):
            return 0  # host not reading and buffer full: bytes are lost, as on a UART

    def shutdown(self) -> None:
        self.close()
        with contextlib.suppress(OSError):
            os.unlink(os.path.join(self._dir, OWNER_FILE))
        with contextlib.suppress(OSError):
            os.rmdir(self._dir)


class _TcpEnd:
    """One client at a time on a TCP port (pyserial `socket://host:port`)."""

    def __init__(self, port: int, host: str = "127.0.0.1") -> None:
        self._host = host
        self._port = port
        self._listener: socket.socket | None = None
        self._client: socket.socket | None = None
        self.fd: int | None = None
        #: Incremented whenever a client connects or goes away: the handle then drops what
        #: it queued for the previous one (a returning host must never get stale bytes).
        self.n_client_changes = 0
        self.open()
        self.url = f"socket://{host}:{self._port}"

    def open(self) -> None:
        listener = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        listener.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        listener.bind((self._host, self._port))
        self._port = listener.getsockname()[1]
        listener.listen(1)
        listener.setblocking(False)
        self._listener = listener
        self.fd = listener.fileno()

    def _accept(self) -> None:
        assert self._listener is not None
        try:
            client, _ = self._listener.accept()
        except (BlockingIOError, OSError):
            return
        client.setblocking(False)
        client.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        if self._client is not None:
            self._client.close()
        self._client = client
        self.n_client_changes += 1

    @property
    def has_client(self) -> bool:
        return self._client is not None

    def wait_fds(self) -> list[int]:
        fds = [self._listener.fileno()] if self._listener else []
        if self._client is not None:
            fds.append(self._client.fileno())
        return fds

    def read(self) -> bytes:
        self._accept()
        if self._client is None:
            return b""
        try:
            data = self._client.recv(65536)
        except (BlockingIOError, InterruptedError):
            return b""
        except OSError:
            data = b""
        if not data:
            self._client.close()
            self._client = None
            self.n_client_changes += 1
        return data

    def write(self, data: bytes) -> int:
        if self._client is None:
            return 0
        try:
            return self._client.send(data)
        except BlockingIOError:
            return 0
        except OSError:  # the client went away while we wrote: as if it had closed
            self._client.close()
            self._client = None
            self.n_client_changes += 1
            return 0

    def close(self) -> None:
        for s in (self._client, self._listener):
            if s is not None:
                s.close()
        self._client = self._listener = None
        self.fd = None

    def shutdown(self) -> None:
        self.close()


_switch_lock = threading.Lock()
_n_realtime = 0
_saved_switch_s = 0.005


def _realtime_started() -> None:
    global _n_realtime, _saved_switch_s
    with _switch_lock:
        if _n_realtime == 0:
            _saved_switch_s = sys.getswitchinterval()
            sys.setswitchinterval(min(_saved_switch_s, 0.0005))
        _n_realtime += 1


def _realtime_stopped() -> None:
    global _n_realtime
    with _switch_lock:
        _n_realtime -= 1
        if _n_realtime == 0:
            sys.setswitchinterval(_saved_switch_s)


@dataclass(frozen=True)
class SimLinkStats:
    n_bytes_in: int
    n_bytes_out: int
    n_bytes_lost_overflow: int
    n_frames_garbled: int
    n_bytes_dropped: int
    n_reboots_injected: int
    n_bytes_duplicated: int = 0
    n_bytes_corrupted: int = 0


class SimulatorHandle:
    """A running simulated Robota. All methods are thread-safe (they run under the lock the
    transport thread holds while it steps the firmware)."""

    def __init__(
        self,
        firmware: SimulatedRobota,
        transport: _PtyEnd | _TcpEnd,
        faults: SimFaults,
        seed: int,
    ) -> None:
        self.firmware = firmware
        self._transport = transport
        self.url = transport.url
        self._faults = faults
        self._rng = random.Random(seed + 7919)
        self._lock = threading.RLock()
        self._stop = threading.Event()
        self._is_closed = False
        self._inbound: deque[tuple[float, bytes]] = deque()
        self._outbound: deque[tuple[float, bytes]] = deque()
        self._last_due = {"in": 0.0, "out": 0.0}
        self._counts = dict.fromkeys(
            ("in", "out", "overflow", "garbled", "dropped", "reboots", "duplicated", "corrupted"),
            0,
        )
        self._n_client_changes = getattr(transport, "n_client_changes", 0)
        # Python hands the GIL over every 5 ms by default, longer than the 1 ms the strike
        # timing allows; a real-time simulator in the host's process needs a finer interval.
        if not firmware.instant:
            _realtime_started()
        self._thread = threading.Thread(target=self._run, name="robota-sim", daemon=True)
        self._thread.start()

    # ----- control from tests and the app

    @property
    def physics(self) -> RobotaPhysics:
        """The simulator's model: ground truth for evaluation only, never sent over the wire."""
        return self.firmware.physics

    @property
    def faults(self) -> SimFaults:
        return self._faults

    def set_faults(self, faults: SimFaults | None = None, **changes: Any) -> SimFaults:
        """Replace the fault settings now (e.g. `set_faults(garble_rate=0.01)`)."""
        with self._lock:
            new = replace(faults or self._faults, **changes)
            if new.is_disconnected != self._faults.is_disconnected:
                self._set_plugged(not new.is_disconnected)
            self._faults = new
            return new

    def disconnect(self) -> None:
        """Cut the link now, like pulling the USB cable."""
        self.set_faults(is_disconnected=True)

    def restore(self) -> None:
        """Plug the cable back in (same URL)."""
        self.set_faults(is_disconnected=False)

    def call(self, fn: Callable[[SimulatedRobota], T]) -> T:
        """Run `fn(firmware)` on a consistent firmware (e.g. `lambda fw: fw.theta1_deg`)."""
        with self._lock:
            return fn(self.firmware)

    def reboot(self) -> None:
        self.call(lambda fw: fw.reboot())

    def trip_watchdog(self) -> None:
        self.call(lambda fw: fw.trip_watchdog())

    def press_estop_button(self) -> None:
        self.call(lambda fw: fw.press_estop_button())

    def maintenance(self) -> None:
        self.call(lambda fw: fw.physics.maintenance())

    def replay_launches(self, trials: Sequence[tuple[float, tuple[float, float, float] | None]]):
        """Replay recorded trials on the physics, in order: each `(speed, strike)` launches at
        `speed` and, when `strike` is `(delay_ms, theta1_deg, theta2_deg)`, strikes, so wear
        and noise continue as after those trials (resuming a run on a fresh simulator)."""

        def replay(fw: SimulatedRobota) -> None:
            physics = fw.physics
            for speed, strike in trials:
                flight = physics.launch(speed)
                if strike is not None:
                    physics.is_hit(flight, *strike)

        self.call(replay)

    def stats(self) -> SimLinkStats:
        c = self._counts
        return SimLinkStats(
            c["in"],
            c["out"],
            c["overflow"],
            c["garbled"],
            c["dropped"],
            c["reboots"],
            c["duplicated"],
            c["corrupted"],
        )

    def close(self) -> None:
        self._stop.set()
        if self._thread is not threading.current_thread():
            self._thread.join(timeout=2.0)
        self._transport.shutdown()
        if not self.firmware.instant and not self._is_closed:
            _realtime_stopped()
        self._is_closed = True

    def __enter__(self) -> SimulatorHandle:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ----- transport thread

    def _set_plugged(self, plugged: bool) -> None:
        if plugged:
            self._transport.open()
        else:
            self._transport.close()
            self._inbound.clear()
            self._outbound.clear()

    def _corrupt(self, data: bytes) -> bytes:
        f = self._faults
        if not (f.garble_rate or f.drop_rate or f.dup_rate or f.corrupt_rate) or not data:
            return data
        out = bytearray()
        for segment in data.split(b"\n"):
            seg = bytearray(segment)
            if seg and self._rng.random() < f.garble_rate:
                i = self._rng.randrange(len(seg))
                seg[i] ^= self._rng.randrange(1, 256)
                self._counts["garbled"] += 1
            out += seg + b"\n"
        out = out[:-1]  # split() added one newline too many
        if f.drop_rate or f.dup_rate or f.corrupt_rate:
            out = self._per_byte_faults(out, f)
        return bytes(out)

    def _per_byte_faults(self, data: bytearray, f: SimFaults) -> bytearray:
        rng = self._rng
        kept = bytearray()
        for b in data:
            if f.drop_rate and rng.random() < f.drop_rate:
                self._counts["dropped"] += 1
                continue
            if f.corrupt_rate and rng.random() < f.corrupt_rate:
                b ^= 1 << rng.randrange(8)
                self._counts["corrupted"] += 1
            kept.append(b)
            if f.dup_rate and rng.random() < f.dup_rate:
                kept.append(b)
                self._counts["duplicated"] += 1
        return kept

    def _delay_s(self, direction: str) -> float:
        f = self._faults
        due = time.monotonic()
        if f.latency_ms or f.jitter_ms:
            due += (f.latency_ms + self._rng.uniform(0.0, f.jitter_ms)) / 1000.0
        due = max(due, self._last_due[direction])  # a serial line keeps byte order
        self._last_due[direction] = due
        return due

    def _wait(self, timeout_s: float) -> None:
        t = self._transport
        fds = t.wait_fds() if isinstance(t, _TcpEnd) else ([t.fd] if t.fd is not None else [])
        if self._faults.is_stalled or not fds:
            time.sleep(timeout_s)
            return
        with contextlib.suppress(OSError, ValueError):
            select.select(fds, [], [], timeout_s)

    def _run(self) -> None:
        fw = self.firmware
        while not self._stop.is_set():
            with self._lock:
                now_s = time.monotonic()
                wait_s = TICK_S
                deadline_ms = fw.next_deadline_ms()
                to_deadline_s = max((deadline_ms - fw.now_ms()) / 1000.0, 0.0)
                wait_s = min(wait_s, to_deadline_s)
                for queue in (self._inbound, self._outbound):
                    if queue:
                        wait_s = min(wait_s, max(queue[0][0] - now_s, 0.0))
                spin = fw.is_busy and wait_s == to_deadline_s and 0.0 < wait_s < SPIN_S
            if spin:
                # Close to a firmware deadline (a scripted strike onset): spin instead of
                # trusting the OS timer, yielding the GIL so other threads still run.
                end_s = time.monotonic() + wait_s
                while time.monotonic() < end_s:
                    time.sleep(0)
            else:
                self._wait(wait_s)
            with self._lock:
                try:
                    self._pump(fw)
                except Exception:  # keep the robot alive; report like firmware would
                    _log.exception("simulated robot: transport error")
                    time.sleep(0.01)

    def _on_client_change(self, fw: SimulatedRobota) -> None:
        """A TCP client came or went: what was queued for the last one is stale, and nobody
        asked the next one for telemetry. A socket, unlike a UART, tells the robot that the
        host changed, so it forgets that host's replies too (a host that reuses its opening
        bytes is then not answered from another's memory)."""
        self._inbound.clear()
        self._outbound.clear()
        self._last_due = {"in": 0.0, "out": 0.0}
        fw.take_output()
        fw.link_changed()

    def _pump(self, fw: SimulatedRobota) -> None:
        f = self._faults
        transport = self._transport
        plugged = transport.fd is not None and not f.is_disconnected
        data = transport.read() if plugged and not f.is_stalled else b""
        if isinstance(transport, _TcpEnd):
            if transport.n_client_changes != self._n_client_changes:
                self._n_client_changes = transport.n_client_changes
                self._on_client_change(fw)
                data = data if transport.has_client else b""
            plugged = plugged and transport.has_client
        if plugged and not f.is_stalled and data:
            self._counts["in"] += len(data)
            self._inbound.append((self._delay_s("in"), self._corrupt(data)))
        now_s = time.monotonic()
        # Bytes that arrived while this thread was not running are not host silence.
        fw.advance(is_host_data_pending=bool(self._inbound and self._inbound[0][0] <= now_s))
        while self._inbound and self._inbound[0][0] <= now_s:
            n_launches = fw.n_launches
            fw.receive(self._inbound.popleft()[1])
            fw.advance()
            if fw.n_launches != n_launches and self._rng.random() < f.reboot_mid_trial_rate:
                out = fw.take_output()
                if not fw.instant:  # in instant mode the trial already ended: lose it too
                    self._outbound.append((self._delay_s("out"), self._corrupt(out)))
                fw.reboot()
                self._counts["reboots"] += 1
        out = fw.take_output()
        if not plugged or f.is_stalled:
            return  # nobody listening: the bytes are gone
        if out:
            self._outbound.append((self._delay_s("out"), self._corrupt(out)))
        while self._outbound and self._outbound[0][0] <= now_s:
            due, chunk = self._outbound.popleft()
            n = self._transport.write(chunk)
            self._counts["out"] += n
            if n < len(chunk):
                # Host is slow to read: keep the rest, like a firmware TX ring buffer, and
                # only lose bytes once that buffer would overflow.
                rest = chunk[n:]
                backlog = len(rest) + sum(len(c) for _, c in self._outbound)
                if backlog > TX_BUFFER_BYTES:
                    self._counts["overflow"] += len(rest)
                else:
                    self._outbound.appendleft((due, rest))
                break


def start_embedded_simulator(
    seed: int = 0,
    realtime: bool = True,
    wear_per_launch: float | None = None,
    faults: SimFaults | Mapping[str, Any] | None = None,
    tcp_port: int | None = None,
    firmware_class: type[SimulatedRobota] = SimulatedRobota,
    **firmware_options: Any,
) -> SimulatorHandle:
    """Start a simulated Robota in this process and return its handle (`.url`, `.close()`).

    On a pty by default (POSIX), or on TCP `tcp_port` (0 picks a free port; also the fallback
    where there are no ptys). `realtime=False` is the instant mode. `firmware_options` go to
    `SimulatedRobota` (e.g. `protocol_version="2.0"` to test refusal); `firmware_class` is
    for tests that plant a fault in a subclass of it.
    """
    if isinstance(faults, Mapping):
        faults = SimFaults(**faults)
    firmware = firmware_class(
        seed=seed, wear_per_launch=wear_per_launch, instant=not realtime, **firmware_options
    )
    transport: _PtyEnd | _TcpEnd
    transport = _PtyEnd() if tcp_port is None and hasattr(os, "openpty") else _TcpEnd(tcp_port or 0)
    faults = faults or SimFaults()
    if faults.is_disconnected:
        transport.close()
    return SimulatorHandle(firmware, transport, faults, seed)


class SimulatorProcess:
    """A simulated Robota running in a child process (`robota-gui sim`), reached over its pty.

    The same serial path as `start_embedded_simulator`, but the firmware's Python work runs
    on its own interpreter: a fast learning run then shares the window's GIL only with the
    learner and the serial reader. `.url`, `.close()`; the child also stops by itself once
    this process is gone.
    """

    def __init__(
        self,
        seed: int = 0,
        realtime: bool = True,
        wear_per_launch: float | None = None,
        start_timeout_s: float = 20.0,
        wear_model: str | None = None,
    ) -> None:
        import subprocess

        cmd = [sys.executable, "-m", "robota_gui", "sim", "--seed", str(int(seed))]
        cmd += ["--parent-pid", str(os.getpid())]
        if not realtime:
            cmd.append("--instant")
        if wear_per_launch is not None:
            cmd += ["--wear-per-launch", repr(float(wear_per_launch))]
        if wear_model is not None:
            cmd += ["--wear-model", str(wear_model)]
        self._errors = tempfile.TemporaryFile()  # noqa: SIM115 (kept open for the child, closed in close())
        try:
            # One BLAS thread: the simulator does no linear algebra, and numpy's import would
            # otherwise start a pool of spinning threads that compete with the window.
            env = {**os.environ, "OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1"}
            self._proc = subprocess.Popen(
                cmd,
                stdin=subprocess.DEVNULL,
                stdout=subprocess.PIPE,
                stderr=self._errors,
                env=env,
            )
        except OSError as exc:
            self._errors.close()
            raise OSError(f"cannot start the simulated robot process: {exc}") from None
        assert self._proc.stdout is not None
        line = b""
        deadline = time.monotonic() + start_timeout_s
        fd = self._proc.stdout.fileno()
        while not line.endswith(b"\n"):
            left = deadline - time.monotonic()
            ready, _, _ = select.select([fd], [], [], max(left, 0.0))
            chunk = os.read(fd, 4096) if ready else b""
            if not chunk:  # timed out, or the child ended
                self._errors.seek(0)
                why = self._errors.read().decode(errors="replace").strip().splitlines()
                self.close()
                reason = why[-1] if why else "no answer in time"
                raise OSError(f"the simulated robot process did not start: {reason}")
            line += chunk
        self.url = line.split(b"\n", 1)[0].decode().strip()

    @property
    def is_running(self) -> bool:
        return self._proc.poll() is None

    @property
    def pid(self) -> int:
        return self._proc.pid

    def close(self) -> None:
        """Stop the child (SIGINT, so it removes its pty link; SIGKILL after 5 s); idempotent."""
        import signal
        import subprocess

        if self._proc.poll() is None:
            self._proc.send_signal(signal.SIGINT)
            try:
                self._proc.wait(5.0)
            except subprocess.TimeoutExpired:
                self._proc.kill()
                self._proc.wait(5.0)
        if self._proc.stdout is not None:
            self._proc.stdout.close()
        self._errors.close()

    def __enter__(self) -> SimulatorProcess:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
