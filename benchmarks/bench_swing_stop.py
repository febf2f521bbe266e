"""A swing stops when the pad is lost mid-swing (issue 29, item 9): unplugged, or gone stale.

The teleop loop on a real-time simulated Robota in its own process (as hardware is), over its
pty, at the robot's own swing speed; an SDL virtual pad that pygame sees as a device steers.
Each attempt launches, pushes the stick to a far aim and, once the robot's telemetry shows
the strike arm swinging, loses the pad at a seeded point of the swing:
- `unplug`: the virtual pad is detached (SDL's device-removed event);
- `stale`: the pad's SDL thread is held (as a starved pump is), so its samples stop coming and
  grow old; it is let go once the trial is over.
A loss counts as stopped when the robot reports its strike arm halted short of the aim; a
swing that reached the aim ran on. Attempts whose swing ended before the loss could be made
(a starved benchmark thread) are counted apart and retried. It prints, per case, swings
stopped of losses made, the loop's STOPs sent on the tick that saw the loss, and the time
from the loss to the robot's telemetry showing the arm halted (p50/p99/max).

    python benchmarks/bench_swing_stop.py                      # 20 each, 4 busy loops per core
    python benchmarks/bench_swing_stop.py --n 5 --busy-per-core 0
"""

from __future__ import annotations

import argparse
import contextlib
import logging
import os
import sys
import tempfile
import threading
import time
from pathlib import Path

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
os.environ.setdefault("SDL_JOYSTICK_ALLOW_BACKGROUND_EVENTS", "1")
sys.path.insert(0, str(Path(__file__).resolve().parent))  # the helpers next to this script

import numpy as np
from busy_loops import BusyLoops, load_average, load_words

from robota_gui.inputs import (
    ProfileStore,
    PygameJoystick,
    ScriptedFrame,
    ScriptedInput,
    VirtualJoystick,
)
from robota_gui.robot.control_arbiter import ControlArbiter
from robota_gui.robot.serial_robot import SerialRobot
from robota_gui.robot.sim_link import SimulatorProcess
from robota_gui.storage import SessionMeta, SessionStore
from robota_gui.teleop import FixedRobot, TeleopLoop, TeleopSettings, angles_to_stick

log = logging.getLogger("bench_swing_stop")

FAR_AIM_DEG = (-100.0, -90.0)  # a long swing from home: about 100 degrees
CASES = ("unplug", "stale")


def wait(predicate, timeout_s: float = 20.0, what: str = "condition") -> None:
    deadline = time.monotonic() + timeout_s
    while not predicate():
        if time.monotonic() > deadline:
            raise TimeoutError(f"{what} not met within {timeout_s} s")
        time.sleep(0.001)


class Hold:
    """Holds the joystick's SDL thread until released: its samples stop, as a starved pump's."""

    def __init__(self, joystick: PygameJoystick) -> None:
        self._release = threading.Event()
        self._held = threading.Event()

        def block() -> None:
            self._held.set()
            self._release.wait(30.0)

        self._thread = threading.Thread(
            target=lambda: joystick.call_in_sdl_thread(block, timeout_s=60.0), daemon=True
        )
        self._thread.start()
        self._held.wait(10.0)

    def release(self) -> None:
        self._release.set()
        self._thread.join(10.0)


def as_hardware(pid: int, niceness: int) -> bool:
    """Give every thread of the robot's process `niceness` (negative: ahead of the busy loops),
    as a real robot has a processor of its own; False when not allowed (not root)."""
    try:
        for tid in os.listdir(f"/proc/{pid}/task"):
            os.setpriority(os.PRIO_PROCESS, int(tid), niceness)
    except (OSError, ValueError):
        return False
    return True


def run_case(
    case: str, n: int, seed: int, folder: Path, robot_nice: int | None
) -> dict[str, object]:
    sim = SimulatorProcess(seed=seed, realtime=True, wear_per_launch=0.0)
    if robot_nice is not None and not as_hardware(sim.pid, robot_nice):
        log.warning("the robot's process could not be given niceness %d", robot_nice)
    robot = SerialRobot(sim.url, telemetry_hz=200)
    robot.connect()
    joystick = PygameJoystick(ProfileStore(folder / f"profiles-{case}"), pump_hz=500.0)
    joystick.start()
    operator = ScriptedInput([ScriptedFrame(0.0)], is_held_at_end=True, name="operator")
    operator.start()
    loop = TeleopLoop(
        FixedRobot(robot),
        [joystick, operator],
        arbiter=ControlArbiter(),
        settings=TeleopSettings(review_ms=0.0, strike_trigger="deflection"),
    )
    store = SessionStore(folder / f"sessions-{case}")
    writer = store.create(SessionMeta(session_id=f"bench-{case}", kind="human", subject_id="B1"))
    rng = np.random.default_rng(seed)
    aim = angles_to_stick(*FAR_AIM_DEG, robot.identity.limits)
    halt_ms: list[float] = []
    n_made = n_stopped = n_on_tick = n_skipped = 0
    state = robot.latest_state
    loop.start()
    try:
        loop.start_session(writer, quota=10 * n)
        while n_made < n:
            if n_skipped > 3 * n:
                break
            pad = VirtualJoystick.attach(4, 8, run_in_sdl=joystick.call_in_sdl_thread)
            wait(lambda: joystick.latest().is_motion_allowed, what="pad ready")
            wait(lambda: loop.snapshot().state == "armed", what="armed")
            wait(lambda: not state().trial_active and state().launch_arm == "idle")
            n_stops, n_trials = len(loop.swing_stops()), len(loop.snapshot().trials)
            for _ in range(5):  # a press unheard on a busy machine is pressed again
                operator.emit("launch")
                with contextlib.suppress(TimeoutError):
                    wait(lambda: loop.snapshot().state != "armed", 1.0)
                    break
            pad.set_axis(0, (0.1 + abs(aim[0]) * 0.9) * np.sign(aim[0]))
            pad.set_axis(1, -(0.1 + abs(aim[1]) * 0.9) * np.sign(aim[1]))
            fraction = rng.uniform(0.1, 0.4)

            def mid_swing(f=fraction) -> bool:
                st = state()
                return st.strike_arm == "striking" and st.theta1_deg < FAR_AIM_DEG[0] * f

            wait(lambda: mid_swing() or loop.snapshot().state not in ("launched", "striking"))
            if not mid_swing():
                n_skipped += 1
                pad.detach()
                wait(lambda n0=n_trials: len(loop.snapshot().trials) > n0, what="trial saved")
                continue
            t_loss = time.monotonic()
            hold = None
            if case == "unplug":
                pad.detach()
            else:
                hold = Hold(joystick)
            n_made += 1
            wait(lambda: state().strike_arm != "striking", what="arm out of its swing")
            halt_ms.append((time.monotonic() - t_loss) * 1000.0)
            if state().theta1_deg > FAR_AIM_DEG[0] + 2.0:
                n_stopped += 1
            if hold is not None:
                hold.release()
                pad.detach()
            with contextlib.suppress(TimeoutError):
                wait(lambda n0=n_stops: len(loop.swing_stops()) > n0, 5.0)
            stops = loop.swing_stops()[n_stops:]
            n_on_tick += any(s.tick_stop_sent == s.tick_loss_seen for s in stops)
            wait(lambda n0=n_trials: len(loop.snapshot().trials) > n0, what="trial saved")
    finally:
        loop.stop()
        joystick.stop()
        robot.disconnect()
        sim.close()
        with contextlib.suppress(Exception):
            writer.close()
    return {
        "made": n_made,
        "stopped": n_stopped,
        "on_tick": n_on_tick,
        "skipped": n_skipped,
        "halt_ms": halt_ms,
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=20, help="losses mid-swing per case")
    parser.add_argument(
        "--busy-per-core", type=int, default=4, help="busy loops per core (0: none)"
    )
    parser.add_argument("--seed", type=int, default=2026)
    parser.add_argument(
        "--robot-nice",
        type=int,
        default=None,
        help="niceness for the simulated robot's process (e.g. -10, as root): a real robot "
        "does not share the host's cores, so its latency is then the host's alone",
    )
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.WARNING)
    busy = BusyLoops(args.busy_per_core) if args.busy_per_core > 0 else contextlib.nullcontext()
    with tempfile.TemporaryDirectory() as tmp, busy:
        robot = "normal" if args.robot_nice is None else f"nice {args.robot_nice}"
        sys.stdout.write(
            f"{args.busy_per_core} busy loops per core; robot process at {robot} priority; "
            f"{load_words(load_average())}\n"
        )
        for i, case in enumerate(CASES):
            r = run_case(case, args.n, args.seed + i, Path(tmp), args.robot_nice)
            halt = r["halt_ms"]
            p50, p99 = np.percentile(halt, [50, 99]) if halt else (float("nan"),) * 2
            verdict = "ok" if r["made"] == args.n and r["stopped"] == r["made"] else "MISSED"
            sys.stdout.write(
                f"{case:<7} swings stopped {r['stopped']}/{r['made']} losses mid-swing "
                f"(STOP on the tick of the loss {r['on_tick']}/{r['made']}; {r['skipped']} "
                f"tries ended before a loss); loss -> arm halted p50 {p50:.0f} ms, p99 "
                f"{p99:.0f} ms, max {max(halt, default=float('nan')):.0f} ms  "
                f"[target {args.n}/{args.n}: {verdict}]\n"
            )
        sys.stdout.write(f"after: {load_words(load_average())}\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
