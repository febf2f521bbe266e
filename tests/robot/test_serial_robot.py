"""SerialRobot end to end over a real pty (and TCP) against the simulated Robota."""

from __future__ import annotations

import contextlib
import errno
import math
import os
import threading
import time

import pytest
import serial
from hypothesis import given
from hypothesis import strategies as st
from robot_test_helpers import wait_until

from robota_gui.robot.interface import Robot, RobotError
from robota_gui.robot.protocol import PROTOCOL_VERSION
from robota_gui.robot.serial_robot import N_HELLO_TRIES, SerialRobot, open_error
from robota_gui.robot.sim_link import start_embedded_simulator
from robota_gui.robot.wire import FrameParser, crc16_ccitt, crc16_ccitt_bitwise, encode

# Plays in real time: .ci/run runs it again with the CPU saturated.
pytestmark = pytest.mark.timing


def test_handshake_gives_identity_and_telemetry(sim, sim_robot):
    assert isinstance(sim_robot, Robot)
    ident = sim_robot.identity
    assert ident.model == "Robota" and ident.protocol_version == PROTOCOL_VERSION
    assert ident.has_hit_sensor and ident.watchdog_ms == 250
    assert ident.limits.theta2_max_deg == pytest.approx(21.27)
    state = wait_until(sim_robot.latest_state)
    assert state.launch_arm == "idle" and not state.is_estopped
    assert sim_robot.query_state().t_robot_ms >= state.t_robot_ms


def test_scripted_trial_in_real_time_is_timed_by_the_robot():
    with start_embedded_simulator(seed=1, realtime=True) as handle:
        robot = SerialRobot(handle.url)
        robot.connect()
        seen = []
        robot.subscribe(seen.append)
        try:
            result = robot.run_trial(0.95, 120.0, 0.0, 21.27)
        finally:
            robot.disconnect()
    assert result.outcome in ("hit", "miss") and result.outcome_source == "sensor"
    # Timed by the robot (precision is measured by benchmarks/bench_robot_link.py; a loaded
    # CI machine may deschedule the simulator thread for a few ms).
    assert abs(result.delay_ms - 120.0) <= 10.0
    assert result.t_strike_ms - result.t_launch_ms == pytest.approx(result.delay_ms, abs=2e-3)
    kinds = [e.kind for e in seen]
    assert kinds.index("launched") < kinds.index("strike_started") < kinds.index("trial_done")
    assert any(k in kinds for k in ("hit", "miss"))


def test_commands_return_what_was_sent_after_clamping(sim, sim_robot):
    assert sim_robot.launch(1.7) == 1.0
    assert sim_robot.stream_setpoint(50.0, -300.0) == (21.27, -105.0)
    result = sim_robot.run_trial(0.9, 99999.0, -500.0, 30.0)
    commanded = (result.commanded_speed, result.commanded_delay_ms)
    assert commanded == (0.9, 2000.0)
    assert (result.commanded_theta1_deg, result.commanded_theta2_deg) == (-105.0, 21.27)
    # What the robot did: launched at 0.9; a strike 2 s after the launch comes after the ball.
    assert result.speed == 0.9 and result.t_strike_ms is None
    assert math.isnan(result.delay_ms) and math.isnan(result.theta1_deg)


def test_teleop_streaming_moves_the_arm_to_the_setpoint(sim, sim_robot):
    for i in range(1, 41):
        sim_robot.stream_setpoint(-0.5 * i, -0.25 * i)
    wait_until(
        lambda: (
            sim.call(lambda fw: (round(fw.theta1_deg, 3), round(fw.theta2_deg, 3)))
            == (-20.0, -10.0)
        )
    )
    state = wait_until(lambda: (s := sim_robot.latest_state()) and s.theta1_deg == -20.0 and s)
    assert state.theta2_deg == -10.0
    sim_robot.stop_motion()
    assert sim.call(lambda fw: fw.strike_arm) == "idle"


def test_estop_latches_until_reset(sim, sim_robot):
    seen = []
    sim_robot.subscribe(seen.append)
    sim_robot.emergency_stop()
    wait_until(lambda: (s := sim_robot.latest_state()) and s.is_estopped)
    with pytest.raises(RobotError) as info:
        sim_robot.launch(0.5)
    assert info.value.code == "estop" and "RESET" in info.value.message
    aborted = sim_robot.run_trial(0.9, 300.0, 0.0, 21.27)
    assert aborted.outcome == "aborted" and "emergency stop" in aborted.reason
    sim_robot.reset_stop()
    assert sim_robot.run_trial(0.9, 300.0, 0.0, 21.27).outcome in ("hit", "miss")
    wait_until(lambda: {"estop", "estop_reset"} <= {e.kind for e in seen})


def test_wrong_protocol_version_is_refused_in_words():
    with start_embedded_simulator(realtime=False, protocol_version="2.3") as handle:
        robot = SerialRobot(handle.url, timeout_s=0.3)
        with pytest.raises(RobotError) as info:
            robot.connect()
    assert info.value.code == "version"
    assert "2.3" in info.value.message and PROTOCOL_VERSION in info.value.message
    assert not robot.is_connected


def _drain(fd: int) -> bytes:
    """Everything written to the other end of a pty so far."""
    os.set_blocking(fd, False)
    got = b""
    with contextlib.suppress(BlockingIOError):
        while chunk := os.read(fd, 65536):
            got += chunk
    return got


def test_silent_port_and_foreign_device_are_told_apart():
    master, slave = os.openpty()
    try:
        path = os.ttyname(slave)
        with pytest.raises(RobotError) as info:
            SerialRobot(path, timeout_s=0.1, n_retries=0).connect()
        assert info.value.code == "no_reply"
        _drain(master)
        stop = threading.Event()

        def chatter():
            while not stop.is_set():
                os.write(master, b"GPS $GPGGA,123519,4807.038,N\r\n")
                stop.wait(0.01)

        thread = threading.Thread(target=chatter, daemon=True)
        thread.start()
        with pytest.raises(RobotError) as info:
            # Long enough for a starved chatter thread to be heard (CI's saturated pass).
            SerialRobot(path, timeout_s=1.0, n_retries=0).connect()
        stop.set()
        thread.join()
        assert info.value.code == "not_robota"
        # NMEA's `$` lines are not a robot behind a noisy line: no extra HELLO tries for them.
        assert _drain(master).count(b" HELLO ") == N_HELLO_TRIES
    finally:
        os.close(master)
        os.close(slave)


def test_missing_and_busy_ports_are_explained(sim, sim_robot):
    with pytest.raises(RobotError) as info:
        SerialRobot("/dev/does-not-exist-robota").connect()
    assert info.value.code == "not_found" and "plugged in" in info.value.message
    with pytest.raises(RobotError) as info:
        SerialRobot(sim.url).connect()
    assert info.value.code == "port_busy"


def test_garbled_line_every_trial_completes_or_aborts():
    faults = {"garble_rate": 0.01, "drop_rate": 0.0001}
    with start_embedded_simulator(seed=2, realtime=False, faults=faults) as h:
        robot = SerialRobot(h.url, timeout_s=0.1)
        robot.connect()
        try:
            results = [robot.run_trial(0.9, 300.0, 0.0, 21.27, timeout_s=2.0) for _ in range(300)]
            stats = robot.stats()
        finally:
            robot.disconnect()
        n_launches = h.firmware.n_launches
    assert h.stats().n_frames_garbled > 0 and stats.n_bad_frames > 0
    assert all(r.outcome in ("hit", "miss", "aborted") for r in results)
    assert all(r.reason for r in results if r.outcome == "aborted")
    assert sum(r.outcome != "aborted" for r in results) >= 285
    # A retry never launches twice: at most one launch per trial.
    assert n_launches <= len(results)


def test_unplug_mid_trial_aborts_then_reconnects():
    with start_embedded_simulator(seed=3, realtime=True) as handle:
        robot = SerialRobot(handle.url, timeout_s=0.3)
        robot.connect()
        seen = []
        robot.subscribe(seen.append)
        try:
            outcome = {}
            worker = threading.Thread(
                target=lambda: outcome.update(r=robot.run_trial(0.9, 800.0, 0.0, 21.27))
            )
            worker.start()
            wait_until(lambda: handle.firmware.n_launches == 1)
            handle.disconnect()
            worker.join(timeout=5.0)
            result = outcome["r"]
            assert result.outcome == "aborted" and "link lost" in result.reason
            assert any(e.kind == "link_lost" for e in seen)
            with pytest.raises(RobotError) as info:
                robot.launch(0.5)
            assert info.value.code == "link_lost"
            handle.restore()
            wait_until(lambda: any(e.kind == "link_restored" for e in seen), timeout_s=5.0)
            assert robot.is_connected and robot.stats().n_reconnects == 1
            wait_until(lambda: not handle.call(lambda fw: fw.is_busy))
            assert robot.run_trial(0.9, 300.0, 0.0, 21.27).outcome in ("hit", "miss")
            assert handle.firmware.n_launches == 2  # the aborted trial was not retried
        finally:
            robot.disconnect()


def test_reboot_mid_trial_is_aborted_and_never_relaunched():
    faults = {"reboot_mid_trial_rate": 1.0}
    with start_embedded_simulator(seed=4, realtime=False, faults=faults) as handle:
        robot = SerialRobot(handle.url, timeout_s=0.2)
        robot.connect()
        try:
            result = robot.run_trial(0.9, 300.0, 0.0, 21.27)
            assert result.outcome == "aborted" and result.reason
            assert handle.firmware.n_launches == 1
            handle.set_faults(reboot_mid_trial_rate=0.0)
            # The driver re-handshakes after the reboot and carries on.
            wait_until(lambda: robot.query_state() and True)
            assert robot.run_trial(0.9, 300.0, 0.0, 21.27).outcome in ("hit", "miss")
        finally:
            robot.disconnect()


def test_silent_host_arm_stops_within_watchdog_time():
    with start_embedded_simulator(realtime=True) as handle:
        port = serial.serial_for_url(handle.url, timeout=0.05)
        try:
            parser = FrameParser()
            port.write(encode(1, "HELLO", {"proto": "1.0"}))
            port.write(encode(2, "SET", {"t1": -105.0, "t2": -105.0}))
            port.write(encode(3, "PING"))
            frames = []

            def seen(verb, **match):
                frames.extend(parser.feed(port.read(4096)))
                return next(
                    (
                        f
                        for f in frames
                        if f.verb == verb and all(f.get(k) == v for k, v in match.items())
                    ),
                    None,
                )

            ping = wait_until(lambda: seen("ACK", cmd="PING"))
            # The host now says nothing; the arm must stop by itself.
            watchdog = wait_until(lambda: seen("EVT", ev="WATCHDOG"), 2.0)
            held = handle.call(lambda fw: (fw.strike_arm, fw.theta1_deg))
        finally:
            port.close()
    assert float(watchdog.get("t")) - float(ping.get("t")) <= 250.0 + 2.0
    assert held[0] == "stopped"
    assert held[1] > -105.0  # stopped on the way, not at the target


def test_heartbeat_keeps_an_idle_robot_alive(sim_robot, sim):
    seen = []
    sim_robot.subscribe(seen.append)
    start = sim.call(lambda fw: fw.now_ms())
    wait_until(lambda: sim.call(lambda fw: fw.now_ms()) - start > 600.0)
    assert sim.firmware.n_watchdog_trips == 0
    assert not [e for e in seen if e.kind == "watchdog"]
    assert sim_robot.stats().round_trip_ms is not None


def test_tcp_link_works_like_the_pty():
    with start_embedded_simulator(realtime=False, tcp_port=0) as handle:
        assert handle.url.startswith("socket://127.0.0.1:")
        with SerialRobot(handle.url) as robot:
            result = robot.run_trial(0.9, 300.0, 0.0, 21.27)
    assert result.outcome in ("hit", "miss") and not math.isnan(result.delay_ms)


def test_subscriber_errors_do_not_break_the_link(sim_robot):
    def broken(event):
        raise RuntimeError("subscriber bug")

    unsubscribe = sim_robot.subscribe(broken)
    assert sim_robot.run_trial(0.9, 300.0, 0.0, 21.27).outcome in ("hit", "miss")
    unsubscribe()
    assert sim_robot.is_connected


def test_stalled_link_trips_watchdog_then_recovers():
    with start_embedded_simulator(realtime=True) as handle:
        robot = SerialRobot(handle.url, timeout_s=0.2, link_silence_s=0.4)
        robot.connect()
        seen = []
        robot.subscribe(seen.append)
        try:
            robot.stream_setpoint(-100.0, -100.0)
            wait_until(lambda: handle.call(lambda fw: fw.strike_arm) == "tracking")
            handle.set_faults(is_stalled=True)
            wait_until(lambda: handle.firmware.n_watchdog_trips == 1)
            assert handle.call(lambda fw: fw.strike_arm) == "stopped"
            wait_until(lambda: any(e.kind == "link_lost" for e in seen))
            assert "silent" in robot.stats().last_error
            handle.set_faults(is_stalled=False)
            wait_until(lambda: any(e.kind == "link_restored" for e in seen), timeout_s=5.0)
            assert robot.query_state().strike_arm == "stopped"
        finally:
            robot.disconnect()


def test_latency_shows_in_round_trip(sim, sim_robot):
    sim.set_faults(latency_ms=4.0, jitter_ms=1.0)
    robot_rtts = []
    for _ in range(5):
        t0 = time.perf_counter()
        sim_robot.query_state()
        robot_rtts.append((time.perf_counter() - t0) * 1000.0)
    assert min(robot_rtts) >= 8.0


def test_telemetry_rate_is_clamped_and_delivered_without_loss(sim, sim_robot):
    assert sim_robot.set_telemetry_rate(50_000) == sim_robot.identity.max_telemetry_hz
    assert sim_robot.set_telemetry_rate(500) == 500
    start = sim_robot.stats().n_telemetry
    wait_until(lambda: sim_robot.stats().n_telemetry - start >= 100)
    stats = sim_robot.stats()
    assert stats.n_unsolicited_lost == 0 and stats.n_bad_frames == 0


def test_open_errors_are_explained_in_words():
    busy = open_error("/dev/ttyUSB0", serial.SerialException(errno.EAGAIN, "lock failed"))
    perm = open_error("/dev/ttyUSB0", serial.SerialException(errno.EACCES, "denied"))
    refused = open_error("socket://localhost:1", serial.SerialException("Connection refused"))
    assert busy.code == "port_busy" and "another program" in busy.message
    assert perm.code == "permission" and "dialout" in perm.message
    assert refused.code == "not_found" and "listening" in refused.message


@pytest.mark.hardware
@pytest.mark.skipif(not os.environ.get("ROBOTA_PORT"), reason="set ROBOTA_PORT to a real Robota")
def test_real_robota_handshake():
    with SerialRobot(os.environ["ROBOTA_PORT"]) as robot:
        assert robot.identity.model == "Robota"
        assert robot.query_state().t_robot_ms >= 0.0


def test_watchdog_trip_mid_trial_is_reported_as_aborted():
    with start_embedded_simulator(seed=6, realtime=True) as handle:
        robot = SerialRobot(handle.url)
        robot.connect()
        seen = []
        robot.subscribe(seen.append)
        try:
            outcome = {}
            worker = threading.Thread(
                target=lambda: outcome.update(r=robot.run_trial(0.9, 900.0, 0.0, 21.27))
            )
            worker.start()
            wait_until(lambda: handle.firmware.n_launches == 1)
            handle.trip_watchdog()
            worker.join(timeout=5.0)
        finally:
            robot.disconnect()
    result = outcome["r"]
    assert result.outcome == "aborted" and result.reason == "watchdog"
    assert result.t_launch_ms is not None and math.isnan(result.delay_ms)
    assert any(e.kind == "watchdog" for e in seen)


def test_same_seed_gives_the_same_trials_over_the_wire():
    def play(seed):
        handle = start_embedded_simulator(seed=seed, realtime=False)
        with handle, SerialRobot(handle.url) as robot:
            return [robot.run_trial(0.9, 280.0 + 5 * i, 0.0, 21.27).outcome for i in range(40)]

    first = play(11)
    assert first == play(11)
    assert set(first) <= {"hit", "miss"}


def test_disconnect_then_connect_again(sim):
    robot = SerialRobot(sim.url)
    first = robot.connect()
    assert robot.connect() == first  # already connected: same identity, no new handshake
    robot.disconnect()
    assert not robot.is_connected
    with pytest.raises(RobotError) as info:
        robot.home()
    assert info.value.code == "link_lost" and sim.url in info.value.message
    assert robot.connect() == first
    assert robot.run_trial(0.9, 300.0, 0.0, 21.27).outcome in ("hit", "miss")
    robot.disconnect()


def test_recent_states_keep_every_sample_including_the_contact_pose():
    with start_embedded_simulator(seed=1, realtime=True) as handle:
        robot = SerialRobot(handle.url, telemetry_hz=200)
        robot.connect()
        try:
            start = wait_until(robot.latest_state).t_robot_ms
            result = robot.run_trial(0.95, 100.0, 0.0, 21.27)
            states = robot.recent_states(after_t_robot_ms=start)
        finally:
            robot.disconnect()
    times = [s.t_robot_ms for s in states]
    assert times == sorted(times) and len(times) == len(set(times))
    assert robot.stats().n_unsolicited_lost == 0
    # The sample of the decision instant is there: the arm at the end of its swing.
    assert any(s.theta2_deg == 21.27 and s.t_robot_ms <= result.t_strike_ms + 1000 for s in states)
    assert max(s.theta2_deg for s in states if s.trial_active) == pytest.approx(21.27)


# ----- the reader keeps up (benchmarks/bench_link_reader.py measures it; these check it is right)


@given(st.binary(max_size=600))
def test_the_c_crc_is_the_table_free_reference(data):
    assert crc16_ccitt(data) == crc16_ccitt_bitwise(data)
    assert crc16_ccitt_bitwise(b"123456789") == 0x29B1
