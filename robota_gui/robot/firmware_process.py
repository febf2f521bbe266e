"""The reference firmware (`firmware/`, C) built with make and run as a child process on a
pseudo-terminal or TCP, so the app and the tests can drive the C code like a robot on a port.
POSIX only (the host board uses ptys); nothing here parses the protocol."""

from __future__ import annotations

import logging
import os
import selectors
import shutil
import signal
import subprocess
import sys
import sysconfig
import time
from collections.abc import Sequence
from pathlib import Path

from robota_gui.robot.interface import RobotError

log = logging.getLogger(__name__)

#: Where an installed wheel puts the firmware sources (pyproject's data-files): beside the
#: environment's other shared data, so `check-robot firmware` builds them without a checkout.
INSTALLED_FIRMWARE_DIR = Path(sysconfig.get_path("data")) / "share" / "robota_gui" / "firmware"


def _find_firmware_dir() -> Path:
    """`firmware/` of a source checkout (an editable install keeps the package inside it), or
    else the copy an installed wheel carries."""
    checkout = Path(__file__).resolve().parents[2] / "firmware"
    if (checkout / "Makefile").is_file() or not (INSTALLED_FIRMWARE_DIR / "Makefile").is_file():
        return checkout
    return INSTALLED_FIRMWARE_DIR


FIRMWARE_DIR = _find_firmware_dir()
#: The planted faults the firmware can be built with, for checking a conformance checker.
FAULT_FLAGS = ("FAULT_NO_WATCHDOG", "FAULT_LOWERCASE_HEX")
#: Environment variable naming the folder the default builds go to (default: `firmware/`).
BUILD_DIR_ENV = "ROBOTA_FIRMWARE_BUILD"
#: Environment variable with the watchdog (ms) of a firmware started without `watchdog_ms`.
WATCHDOG_ENV = "ROBOTA_FIRMWARE_WDOG_MS"
_START_TIMEOUT_S = 5.0
_BUILD_TIMEOUT_S = 120.0


class FirmwareError(RobotError):
    """The firmware could not be built or started; the message says why in words."""

    def __init__(self, message: str) -> None:
        super().__init__("firmware", message)


def missing_build_tools() -> list[str]:
    """The tools `build_firmware` needs that are not on PATH (empty when it can build)."""
    missing = [tool for tool in ("make",) if shutil.which(tool) is None]
    if not any(shutil.which(cc) for cc in (os.environ.get("CC", "cc"), "cc", "gcc", "clang")):
        missing.append("a C compiler (cc)")
    return missing


def build_firmware(
    build_dir: Path | None = None,
    *,
    faults: Sequence[str] = (),
    firmware_dir: Path = FIRMWARE_DIR,
) -> Path:
    """Build the host board with make (a no-op when it is up to date) and return the binary.

    `faults` are names of FAULT_FLAGS; each set of faults builds into its own folder so a
    faulty binary never replaces the good one. Raises FirmwareError without sources or tools,
    or when the build fails (with the compiler's output)."""
    unknown = [f for f in faults if f not in FAULT_FLAGS]
    if unknown:
        raise FirmwareError(f"unknown planted fault {unknown}: choose from {list(FAULT_FLAGS)}")
    if not (firmware_dir / "Makefile").is_file():
        raise FirmwareError(
            f"the firmware sources are not at {firmware_dir}: reinstall robota_gui from its "
            "wheel, or run from a source checkout"
        )
    missing = missing_build_tools()
    if missing:
        raise FirmwareError(
            "cannot build the reference firmware: "
            + " and ".join(missing)
            + " not found (Debian: apt-get install build-essential)"
        )
    if build_dir is None:
        # ROBOTA_FIRMWARE_BUILD moves the default out of the source tree (read-only installs).
        root = Path(os.environ.get(BUILD_DIR_ENV) or _default_build_root(firmware_dir))
        name = "build" if not faults else "build-" + "-".join(sorted(faults)).lower()
        build_dir = root / name
    build_dir = Path(build_dir).resolve()
    fault_args = " ".join(f"-D{f}" for f in sorted(faults))
    cmd = ["make", "-s", "-C", str(firmware_dir), f"BUILD={build_dir}", f"FAULT={fault_args}"]
    try:
        done = subprocess.run(cmd, capture_output=True, text=True, timeout=_BUILD_TIMEOUT_S)
    except subprocess.TimeoutExpired as exc:
        raise FirmwareError(f"building the firmware took over {_BUILD_TIMEOUT_S:.0f} s") from exc
    if done.returncode != 0:
        raise FirmwareError(f"building the firmware failed:\n{done.stdout}{done.stderr}".strip())
    return build_dir / "robota-fw"


def _default_build_root(firmware_dir: Path) -> Path:
    """Builds go beside the sources in a checkout; an installed copy is often read-only (and
    shared by every user of the environment), so its builds go to the user's cache folder."""
    if os.access(firmware_dir, os.W_OK) and firmware_dir != INSTALLED_FIRMWARE_DIR:
        return firmware_dir
    if sys.platform == "darwin":
        cache = Path.home() / "Library" / "Caches"
    else:
        cache = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
    return cache / "robota-gui" / "firmware"


class FirmwareProcess:
    """A running firmware process; `url` is what SerialRobot opens. Close it when done (it also
    exits by itself when the process that started it is gone: its stdin closes)."""

    def __init__(self, proc: subprocess.Popen[bytes], url: str) -> None:
        self._proc = proc
        self.url = url

    @property
    def pid(self) -> int:
        return self._proc.pid

    @property
    def is_running(self) -> bool:
        return self._proc.poll() is None

    def press_estop_button(self) -> None:
        """The robot's own e-stop button (the host board maps SIGUSR1 to one press)."""
        if self.is_running:
            self._proc.send_signal(signal.SIGUSR1)

    def close(self) -> None:
        proc = self._proc
        if proc.poll() is None:
            proc.terminate()
            try:
                proc.wait(timeout=2.0)
            except subprocess.TimeoutExpired:
                log.warning("firmware process %d ignored SIGTERM; killing it", proc.pid)
                proc.kill()
                proc.wait(timeout=2.0)
        for stream in (proc.stdin, proc.stdout, proc.stderr):
            if stream is not None:
                stream.close()

    def __enter__(self) -> FirmwareProcess:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def start_firmware(
    *,
    seed: int = 0,
    wear_per_launch: float | None = None,
    has_hit_sensor: bool = True,
    tcp_port: int | None = None,
    watchdog_ms: int | None = None,
    faults: Sequence[str] = (),
    binary: Path | None = None,
    build_dir: Path | None = None,
) -> FirmwareProcess:
    """Build (if needed) and start the host-board firmware on a new pty, or on TCP
    `tcp_port` (0: any free port) on 127.0.0.1. Returns once it listens. Raises FirmwareError.

    `watchdog_ms` (default: ROBOTA_FIRMWARE_WDOG_MS, else the protocol's 250 ms; the handshake
    reports it) is for hosts that cannot promise a keep-alive that often, such as tests on an
    overloaded machine."""
    if binary is None:
        binary = build_firmware(build_dir, faults=faults)
    cmd = [str(binary), "--seed", str(int(seed)), "--watch-stdin"]
    if wear_per_launch is not None:
        cmd += ["--wear", repr(float(wear_per_launch))]
    if not has_hit_sensor:
        cmd.append("--no-hit-sensor")
    if tcp_port is not None:
        cmd += ["--tcp", str(int(tcp_port))]
    if watchdog_ms is None and os.environ.get(WATCHDOG_ENV):
        try:
            watchdog_ms = int(os.environ[WATCHDOG_ENV])
        except ValueError as exc:
            raise FirmwareError(f"{WATCHDOG_ENV} must be a whole number of ms") from exc
    if watchdog_ms is not None:
        cmd += ["--wdog-ms", str(int(watchdog_ms))]
    try:
        proc = subprocess.Popen(
            cmd, stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE
        )
    except OSError as exc:
        raise FirmwareError(f"cannot run the firmware {binary}: {exc}") from exc
    line = _first_line(proc)
    kind, _, where = line.partition(" ")
    if kind == "PTY" and where:
        url = where
    elif kind == "TCP" and where.isdigit():
        url = f"socket://127.0.0.1:{where}"
    else:
        err = b""
        if proc.poll() is not None and proc.stderr is not None:
            err = proc.stderr.read()
        FirmwareProcess(proc, "").close()
        raise FirmwareError(
            f"the firmware did not start (said {line!r}): {err.decode(errors='replace')}".strip()
        )
    log.info("reference firmware (pid %d) on %s", proc.pid, url)
    return FirmwareProcess(proc, url)


def _first_line(proc: subprocess.Popen[bytes]) -> str:
    """Its first stdout line, waiting at most _START_TIMEOUT_S (a hung start is an error)."""
    assert proc.stdout is not None
    data = b""
    deadline = time.monotonic() + _START_TIMEOUT_S
    with selectors.DefaultSelector() as sel:
        sel.register(proc.stdout, selectors.EVENT_READ)
        while b"\n" not in data:
            left = deadline - time.monotonic()
            if left <= 0 or not sel.select(timeout=left):
                break
            chunk = os.read(proc.stdout.fileno(), 256)
            if not chunk:
                break
            data += chunk
    return data.split(b"\n", 1)[0].decode(errors="replace").strip()
