"""`robota-gui sim` (run the simulated Robota standalone) and `robota-gui ports`."""

from __future__ import annotations

import argparse
import sys

from robota_gui.robot.wear_models import WEAR_MODEL_NAMES


def register(subparsers: argparse._SubParsersAction) -> None:
    sim = subparsers.add_parser(
        "sim",
        help="run the simulated Robota and print the URL to connect to",
        description="Runs the simulated Robota on a pseudo-terminal (or TCP with --tcp) until "
        "interrupted with Ctrl-C.",
    )
    sim.add_argument("--tcp", type=int, metavar="PORT", help="listen on TCP PORT (0: any free)")
    sim.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    sim.add_argument(
        "--wear-per-launch",
        type=float,
        default=None,
        metavar="X",
        help="how fast the robot wears, 0 (never) to 0.5: the wear model's rate "
        "(docs/simulator.md; default 0.01)",
    )
    sim.add_argument(
        "--wear-model",
        default=None,
        choices=WEAR_MODEL_NAMES,
        metavar="NAME",
        help="how the robot wears (docs/simulator.md): " + ", ".join(WEAR_MODEL_NAMES),
    )
    sim.add_argument("--instant", action="store_true", help="instant mode (no real-time waits)")
    sim.add_argument(
        "--fault",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="inject a fault, e.g. garble_rate=0.01, drop_rate=0.001, dup_rate=0.01, "
        "corrupt_rate=0.01, latency_ms=5, jitter_ms=2, reboot_mid_trial_rate=0.1, "
        "is_stalled (repeatable)",
    )
    sim.add_argument(
        "--duration-s", type=float, default=None, help=argparse.SUPPRESS
    )  # for tests: stop after this long
    sim.add_argument(
        "--parent-pid", type=int, default=None, help=argparse.SUPPRESS
    )  # started by the app (start_simulator_process): stop once that process is gone
    sim.set_defaults(func=run_sim)
    ports = subparsers.add_parser(
        "ports",
        help="list serial ports a Robota could be on",
        description="Lists this computer's serial ports, one a line: the device to give as "
        "--port, its description, and maker, USB vendor:product id and serial number where "
        "the port reports them. A Robota on USB shows up here once plugged in.",
    )
    ports.set_defaults(func=run_ports)


def run_sim(args: argparse.Namespace) -> int:
    import os
    import time

    from robota_gui.robot.sim_link import parse_faults, start_embedded_simulator

    try:
        faults = parse_faults(args.fault)
        if args.wear_per_launch is not None and args.wear_per_launch < 0:
            raise ValueError("--wear-per-launch must not be negative")
        handle = start_embedded_simulator(
            seed=args.seed,
            realtime=not args.instant,
            wear_per_launch=args.wear_per_launch,
            faults=faults,
            tcp_port=args.tcp,
            **({} if args.wear_model is None else {"wear_model": args.wear_model}),
        )
    except (ValueError, OSError) as exc:
        print(f"robota-gui sim: {exc}", file=sys.stderr)
        return 2
    try:
        print(handle.url, flush=True)
        print(
            f"simulated Robota running (seed {args.seed}); connect with "
            f"`robota-gui --port {handle.url}`. Ctrl-C stops it.",
            file=sys.stderr,
            flush=True,
        )
        end = None if args.duration_s is None else time.monotonic() + args.duration_s
        while end is None or time.monotonic() < end:
            if args.parent_pid is not None and os.getppid() != args.parent_pid:
                break  # the app that started us died: never leave an orphan robot behind
            time.sleep(0.2)
    finally:
        handle.close()
    return 0


def run_ports(args: argparse.Namespace) -> int:
    from robota_gui.robot.ports import list_ports

    for p in list_ports():
        extra = ", ".join(x for x in (p.manufacturer, p.vid_pid, p.serial_number) if x)
        print(f"{p.device}\t{p.description}" + (f" ({extra})" if extra else ""))
    return 0
