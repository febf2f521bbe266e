"""The control core in its own process: the window is a client that may stall, die or be
killed without a committed trial being lost or a trial in flight being mis-recorded."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from robota_gui.app import build_services
from robota_gui.config import Config, RobotConfig, SessionsConfig
from robota_gui.core.core_channel import TRANSPORT_ENV, TRANSPORTS
from robota_gui.core.core_wire import CoreGone, Target
from robota_gui.robot.sim_link import start_embedded_simulator
from robota_gui.storage import SessionStore

pytestmark = pytest.mark.skipif(sys.platform == "win32", reason="POSIX ptys and signals")

CHILD = Path(__file__).with_name("window_child.py")


def wait_until(predicate, timeout_s: float = 30.0, what: str = "condition") -> None:
    deadline = time.monotonic() + timeout_s
    while not predicate():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out waiting for {what}")
        time.sleep(0.01)


def is_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    # A zombie (exited, not yet reaped by its dead parent's reaper) counts as gone.
    try:
        return Path(f"/proc/{pid}/stat").read_text().split()[2] != "Z"
    except OSError:
        return False


#: The robot's watchdog in these tests. Longer than Robota's 250 ms, so a core stalled by a
#: loaded CI machine does not trip it, and far shorter than the window freeze below, so a link
#: kept alive by the window (the core in its process) would trip it every time.
WATCHDOG_MS = 1500
FREEZE_MS = 3000


@pytest.fixture
def realtime_sim():
    handle = start_embedded_simulator(seed=3, realtime=True, watchdog_ms=WATCHDOG_MS)
    yield handle
    handle.close()


@pytest.fixture(params=TRANSPORTS)
def core_services(request, tmp_path, realtime_sim, monkeypatch):
    """The window's services with the core apart, on each transport (issue 27: the stdio
    path, Windows', runs on Linux too)."""
    monkeypatch.setenv(TRANSPORT_ENV, request.param)
    config = Config(
        robot=RobotConfig(port=realtime_sim.url), sessions=SessionsConfig(root=str(tmp_path / "s"))
    )
    services = build_services(
        config, profile_dir=tmp_path / "profiles", use_joystick=False, separate_core=True
    )
    yield services
    services.close()


def test_the_core_runs_apart_and_drives_the_robot(core_services):
    services = core_services
    assert services.core.pid != os.getpid()
    identity = services.connection.connect()
    assert identity.model == "Robota"
    robot = services.connection.robot
    assert robot is not None and robot.is_connected
    result = robot.run_trial(0.9, 600.0, -30.0, -20.0)
    assert result.outcome in ("hit", "miss")
    assert result.delay_ms == pytest.approx(600.0, abs=2.0)
    # Telemetry reaches the window through the core's pushes.
    wait_until(lambda: robot.latest_state() is not None, what="telemetry")


def test_a_call_the_core_does_not_offer_is_refused_by_name(core_services):
    with pytest.raises(PermissionError, match=r"does not accept robot\.disconnect"):
        core_services.core.call(Target.ROBOT, "disconnect")
    with pytest.raises(PermissionError, match=r"teleop\._commit"):
        core_services.core.call(Target.TELEOP, "_commit")


def test_a_robot_error_crosses_as_itself(core_services):
    services = core_services
    services.connection.connect()
    services.arbiter.acquire("Robot learns")
    with pytest.raises(Exception) as caught:
        services.arbiter.acquire("Human session")
    assert getattr(caught.value, "code", None) == "busy"
    assert "Robot learns" in str(caught.value)


def test_a_core_that_dies_is_started_again(core_services):
    services = core_services
    services.connection.connect()
    first = services.core.pid
    problems: list[str] = []
    services.core.subscribe_problems(problems.append)
    os.kill(first, signal.SIGKILL)
    wait_until(lambda: services.core.pid != first and services.core.is_alive, what="restart")
    assert services.core.n_restarts == 1
    wait_until(lambda: problems, what="the restart to be reported")
    assert "started again" in problems[0]
    services.connection.connect()  # the new core connects again
    assert services.connection.robot.identity is not None


def test_a_stopped_window_does_not_starve_the_robot_link(tmp_path, realtime_sim):
    """SIGSTOP freezes the whole window process for twice the robot's watchdog time: the core,
    in its own process, keeps the link alive and the robot never trips."""
    proc = subprocess.Popen(
        [sys.executable, str(CHILD), realtime_sim.url, str(tmp_path / "s")],
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        line = proc.stdout.readline()
        assert line.startswith("IN_FLIGHT"), line
        trips_before = realtime_sim.call(lambda fw: fw.n_watchdog_trips)
        os.kill(proc.pid, signal.SIGSTOP)
        t_stop = realtime_sim.call(lambda fw: fw.now_ms())
        wait_until(
            lambda: realtime_sim.call(lambda fw: fw.now_ms()) - t_stop > FREEZE_MS, what="freeze"
        )
        assert realtime_sim.call(lambda fw: fw.n_watchdog_trips) == trips_before
        os.kill(proc.pid, signal.SIGCONT)
    finally:
        proc.kill()
        proc.wait()


def test_killing_the_window_mid_trial_loses_nothing(tmp_path, realtime_sim):
    root = tmp_path / "s"
    proc = subprocess.Popen(
        [sys.executable, str(CHILD), realtime_sim.url, str(root)],
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        line = proc.stdout.readline()
        assert line.startswith("IN_FLIGHT"), line
        _, core_pid, sid = line.split()
        proc.kill()
        proc.wait()
        wait_until(lambda: not is_alive(int(core_pid)), what="the core to exit")
    finally:
        if proc.poll() is None:
            proc.kill()
    loaded = SessionStore(root).load(sid)
    assert [t.trial_index for t in loaded.trials] == [1, 2]
    first, in_flight = loaded.trials
    assert first.outcome in ("hit", "miss"), first.reason  # committed before the kill
    assert in_flight.outcome == "aborted"
    assert "window went away" in in_flight.reason
    assert in_flight.abort_cause == "window_lost" and in_flight.aborted_by == "system"
    # The session stays open, to be resumed.
    assert loaded.is_open
    # The robot was left stopped: no trial in flight, the strike arm not swinging.
    wait_until(lambda: not realtime_sim.call(lambda fw: fw.is_busy), what="the robot to settle")
    assert realtime_sim.call(lambda fw: fw.strike_arm) in ("idle", "stopped", "tracking")


def test_calls_after_the_core_is_closed_say_so(tmp_path, realtime_sim):
    config = Config(
        robot=RobotConfig(port=realtime_sim.url), sessions=SessionsConfig(root=str(tmp_path))
    )
    services = build_services(config, use_joystick=False, separate_core=True)
    services.close()
    with pytest.raises(CoreGone):
        services.connection.connect()


def test_a_trial_the_dead_core_never_sent_is_no_launch_and_no_row(core_services, realtime_sim):
    """The core is frozen, a scripted trial is asked of it (the request waits, unread, in the
    channel), then the core is killed: the trial never reached the robot. The call returns it
    as not started (no row, the run sends it again), and the robot launched nothing."""
    from robota_gui.core.remote_devices import CORE_DIED_UNSENT, CORE_LOST_REFUSAL

    services = core_services
    services.connection.connect()
    robot = services.connection.robot
    core = services.core
    n_launches = realtime_sim.call(lambda fw: fw.n_launches)
    pid, generation = core.pid, core.n_restarts
    os.kill(pid, signal.SIGSTOP)
    results = []
    caller = threading.Thread(target=lambda: results.append(robot.run_trial(0.9, 500, -30, -20)))
    caller.start()
    wait_until(lambda: core.pending_calls > 0, what="the call to be sent")
    os.kill(pid, signal.SIGKILL)
    caller.join(60.0)
    (result,) = results
    assert not result.is_started and result.refusal == CORE_LOST_REFUSAL, result
    assert result.reason == CORE_DIED_UNSENT and result.trial_id == 0
    assert core.n_restarts == generation + 1
    assert realtime_sim.call(lambda fw: fw.n_launches) == n_launches
    # The restarted core is connected back to the robot, and the next trial runs there.
    assert robot.run_trial(0.9, 500.0, -30.0, -20.0).outcome in ("hit", "miss")
    assert realtime_sim.call(lambda fw: fw.n_launches) == n_launches + 1


def test_the_watcher_shows_a_restarted_core_that_could_not_reconnect(tmp_path):
    """The robot is gone while the core is dead: the new core cannot connect back, and the
    robot watcher says so ("failed", with the reason), never "connected"."""
    from robota_gui.gui.robot_watcher import RobotWatcher

    sim = start_embedded_simulator(seed=4, realtime=True)
    config = Config(robot=RobotConfig(port=sim.url), sessions=SessionsConfig(root=str(tmp_path)))
    services = build_services(config, use_joystick=False, separate_core=True)
    watcher = RobotWatcher(services.connection)
    try:
        watcher.connect().result(30.0)
        assert watcher.snapshot().phase == "connected"
        sim.close()  # the robot goes (its port with it) ...
        first = services.core.pid
        os.kill(first, signal.SIGKILL)  # ... and so does the core
        wait_until(lambda: watcher.snapshot().phase != "connected", what="the watcher")
        wait_until(lambda: services.core.pid != first and not services.core.is_reconnecting)
        shown = watcher.snapshot()
        assert shown.phase == "failed" and shown.light == "red", shown
        assert shown.error and services.connection.reconnect_error == shown.error
    finally:
        watcher.close()
        services.close()
