"""`SimulatorProcess`: the simulated Robota in a child process, reached over its real pty."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time

import pytest

from robota_gui.robot import SerialRobot
from robota_gui.robot.physics import HITTING_THETA1_DEG, HITTING_THETA2_DEG
from robota_gui.robot.sim_link import SimulatorProcess

pytestmark = pytest.mark.skipif(not hasattr(os, "openpty"), reason="needs a pty")


def _wait_until(predicate, timeout_s: float) -> bool:
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if predicate():
            return True
        time.sleep(0.02)
    return predicate()


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    # A zombie (exited, not yet reaped by its new parent) counts as gone.
    with open(f"/proc/{pid}/stat") as f:
        return f.read().split(")")[-1].split()[0] != "Z"


def test_a_child_simulator_plays_instant_trials_over_serial_and_stops_on_close():
    with SimulatorProcess(seed=5, realtime=False, wear_per_launch=0.0) as sim:
        assert sim.is_running and os.path.exists(sim.url)
        robot = SerialRobot(sim.url, timeout_s=2.0)
        robot.connect()
        try:
            assert robot.identity.serial_number.startswith("SIM")
            results = [
                robot.run_trial(0.91, 300.0, HITTING_THETA1_DEG, HITTING_THETA2_DEG, 5.0)
                for _ in range(20)
            ]
        finally:
            robot.disconnect()
        assert all(r.outcome in ("hit", "miss") for r in results)
        assert any(r.outcome == "hit" for r in results)  # the fresh best strategy hits often
        url = sim.url
    assert not sim.is_running
    assert not os.path.exists(url)  # it stopped cleanly (SIGINT) and removed its pty link


@pytest.mark.skipif(not os.path.isdir("/proc/self/task"), reason="needs Linux /proc")
def test_the_child_runs_numpy_with_one_blas_thread():
    # A pool of BLAS threads in the simulator competed with the window for the CPUs.
    with SimulatorProcess(seed=1, realtime=False) as sim:
        pid = sim._proc.pid
        with open(f"/proc/{pid}/environ", "rb") as f:
            env = dict(item.split(b"=", 1) for item in f.read().split(b"\0") if b"=" in item)
        assert env[b"OPENBLAS_NUM_THREADS"] == b"1"
        assert env[b"OMP_NUM_THREADS"] == b"1"
        assert len(os.listdir(f"/proc/{pid}/task")) <= 3  # no pool besides its own threads


def test_the_child_starts_without_importing_scipy():
    # What a fast run waits for: scipy.special alone was 40% of the child's start.
    cmd = [sys.executable, "-X", "importtime", "-m", "robota_gui", "sim", "--instant"]
    child = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        url = child.stdout.readline().decode().strip()
        assert url, "the simulator printed no address"
    finally:
        child.send_signal(signal.SIGINT)
        _, err = child.communicate(timeout=10)
    imported = {line.rsplit("|", 1)[-1].strip() for line in err.decode().splitlines()}
    assert "numpy" in imported  # the log is read right
    assert not {name for name in imported if name.split(".")[0] == "scipy"}


def test_the_same_seed_gives_the_same_outcomes_in_a_child_and_in_process():
    from robota_gui.robot.sim_link import start_embedded_simulator

    def play(sim) -> list[str]:
        robot = SerialRobot(sim.url, timeout_s=2.0)
        robot.connect()
        try:
            return [
                robot.run_trial(
                    0.91, 250.0 + 40 * i, HITTING_THETA1_DEG, HITTING_THETA2_DEG, 5.0
                ).outcome
                for i in range(12)
            ]
        finally:
            robot.disconnect()
            sim.close()

    child = play(SimulatorProcess(seed=9, realtime=False))
    here = play(start_embedded_simulator(seed=9, realtime=False))
    assert child == here


def test_a_child_that_cannot_start_raises_a_clear_error():
    with pytest.raises(OSError, match=r"did not start.*wear-per-launch"):
        SimulatorProcess(seed=0, wear_per_launch=-1.0)


def test_the_child_stops_by_itself_when_the_app_that_started_it_dies(tmp_path):
    # A stand-in for the app: starts the simulator, reports its pid, then is killed.
    script = textwrap.dedent(
        """
        import sys, time
        from robota_gui.robot.sim_link import SimulatorProcess
        sim = SimulatorProcess(seed=1, realtime=False)
        print(sim._proc.pid, flush=True)
        time.sleep(60)
        """
    )
    app = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, text=True)
    try:
        assert app.stdout is not None
        child_pid = int(app.stdout.readline())
        assert _alive(child_pid)
        app.kill()  # SIGKILL: no clean-up code runs in the app
        app.wait(10)
        assert _wait_until(lambda: not _alive(child_pid), 10.0)
    finally:
        if app.poll() is None:
            app.kill()
            app.wait(10)
