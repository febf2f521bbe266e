"""Port listing for the connect dialog: the built-in simulator first, then real serial ports."""

from __future__ import annotations

from dataclasses import dataclass

#: The `port` value that means "start the built-in simulated Robota".
SIMULATOR_PORT = "sim"
#: The `port` value that means "build and start the reference firmware (C) on a pty".
FIRMWARE_PORT = "firmware"


@dataclass(frozen=True)
class PortInfo:
    device: str
    description: str
    manufacturer: str = ""
    vid_pid: str = ""  # "2341:0043", empty when not a USB device
    serial_number: str = ""
    is_simulator: bool = False


def list_ports() -> list[PortInfo]:
    """Every port a Robota could be on; never raises (an empty OS listing is just empty)."""
    ports = [
        PortInfo(
            device=SIMULATOR_PORT,
            description="Built-in simulated Robota (pseudo-terminal)",
            manufacturer="robota_gui",
            is_simulator=True,
        )
    ]
    try:
        from serial.tools import list_ports as serial_list_ports

        found = sorted(serial_list_ports.comports(), key=lambda p: p.device)
    except (ImportError, OSError):
        found = []
    for p in found:
        vid_pid = f"{p.vid:04X}:{p.pid:04X}" if p.vid is not None and p.pid is not None else ""
        ports.append(
            PortInfo(
                device=p.device,
                description=p.description if p.description not in (None, "n/a") else "",
                manufacturer=p.manufacturer or "",
                vid_pid=vid_pid,
                serial_number=p.serial_number or "",
            )
        )
    return ports
