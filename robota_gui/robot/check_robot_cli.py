"""`robota-gui check-robot URL`: run the conformance checker of `conformance.py` on a robot
(a device path, a pyserial URL, `sim` for the built-in simulator, or `firmware` for the reference
firmware built from `firmware/`) and print its table."""

from __future__ import annotations

import argparse
import sys
from typing import Any

from robota_gui.robot.firmware_process import FAULT_FLAGS


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "check-robot",
        help="check a robot against docs/protocol.md (moves the arms, launches balls)",
        description="Drives a robot through every rule of docs/protocol.md and prints one "
        "PASS/FAIL line per rule with its section, then the reply latency and telemetry "
        "figures. Exit status: 0 all pass, 1 a rule failed, 2 the robot could not be opened.",
    )
    parser.add_argument(
        "url",
        help="'sim', 'firmware' (the reference C firmware, built on first use), a device path, "
        "or a pyserial URL (socket://h:p)",
    )
    parser.add_argument(
        "--fault",
        action="append",
        default=[],
        choices=FAULT_FLAGS,
        metavar="FLAG",
        help=f"with 'firmware': build it with a planted fault ({', '.join(FAULT_FLAGS)}), to "
        "see the checker catch it",
    )
    parser.add_argument(
        "--baud",
        type=int,
        default=115200,
        help="UART speed (default 115200); on a real UART the telemetry asked for fits half the "
        "line, and the reply latency leaves out the reply's own time on it",
    )
    parser.add_argument(
        "--timeout-s", type=float, default=0.5, help="reply timeout per command (default 0.5)"
    )
    parser.add_argument("--seed", type=int, default=None, help="seed for seq, ids and nonces")
    parser.add_argument(
        "--only",
        action="append",
        metavar="RULE",
        help="run only this rule (after the handshake); repeatable; --only list names them",
    )
    parser.set_defaults(func=run_check_robot)


def run_check_robot(args: argparse.Namespace) -> int:
    import serial

    from robota_gui.robot.conformance import Checker, rule_keys
    from robota_gui.robot.interface import RobotError
    from robota_gui.robot.ports import FIRMWARE_PORT, SIMULATOR_PORT
    from robota_gui.robot.serial_robot import is_uart

    if args.only == ["list"]:
        print("\n".join(rule_keys()))
        return 0
    unknown = set(args.only or ()) - set(rule_keys())
    if unknown or not args.timeout_s > 0:
        why = f"unknown rule {', '.join(sorted(unknown))} (--only list names them)"
        print(
            f"robota-gui check-robot: {why if unknown else '--timeout-s must be positive'}",
            file=sys.stderr,
        )
        return 2
    sim: Any = None  # the built-in simulator or the firmware process, closed at the end
    url = args.url
    if args.fault and url != FIRMWARE_PORT:
        print(
            "robota-gui check-robot: --fault plants a fault in the reference firmware only; "
            "for the simulator use robota-gui sim --fault NAME=VALUE",
            file=sys.stderr,
        )
        return 2
    try:
        if url == SIMULATOR_PORT:
            from robota_gui.robot.sim_link import start_embedded_simulator

            sim = start_embedded_simulator(seed=0, realtime=True)
            url = sim.url
        elif url == FIRMWARE_PORT:
            from robota_gui.robot.firmware_process import start_firmware

            sim = start_firmware(seed=0, faults=args.fault)
            url = sim.url
        port = serial.serial_for_url(url, baudrate=args.baud, timeout=0.05)
    except RobotError as exc:  # the firmware could not be built or started
        print(f"robota-gui check-robot: {exc.message}", file=sys.stderr)
        return 2
    except (serial.SerialException, OSError, ValueError) as exc:
        if sim is not None:
            sim.close()
        print(f"robota-gui check-robot: cannot open {args.url}: {exc}", file=sys.stderr)
        return 2
    try:
        checker = Checker(
            port,
            reply_timeout_s=args.timeout_s,
            seed=args.seed,
            line_baud=args.baud if sim is None and is_uart(url) else None,
        )
        report = checker.run(
            progress=lambda result: print(result.line(), flush=True), only=args.only
        )
        for line in report.lines()[len(report.results) :]:
            print(line)
    except (serial.SerialException, OSError) as exc:
        print(f"robota-gui check-robot: link to {args.url} failed: {exc}", file=sys.stderr)
        return 2
    finally:
        port.close()
        if sim is not None:
            sim.close()
    return 0 if report.is_conforming else 1
