"""The record is the truth on the wire (issue 24): `robota-gui learn` against a robot this
project did not write (tests/robot/foreign_robot.py, written from docs/protocol.md alone),
under each fault of the issue's "Done when", and every host row compared with the robot's own
log of what it physically did.

"Matches" means: no second ball for one id; no launched ball recorded as not started; no ΔT or
angle for a strike that did not happen; no row for a command never executed; no lost ball; and
each row's v, ΔT, angles, outcome and launch time are the robot's.
"""

from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
from collections import Counter
from pathlib import Path

import pytest
import serial
from foreign_robot import (
    MOTION_VERBS,
    Deframer,
    ForeignRobot,
    Modes,
    RobotLog,
    build_frame,
    crc16,
)
from robot_test_helpers import wait_until

from robota_gui.storage import SessionStore

# Plays in real time against a robot thread: .ci/run runs it again with the CPU saturated.
pytestmark = pytest.mark.timing

EXIT_ESTOP = 4  # the contract's exit code of a headless run ended by the e-stop
RUN_TIMEOUT_S = 16.0  # a normal 23-trial run takes about 4 s


# ------------------------------------------------------------------------------ running the host
def learn(robot: ForeignRobot, sessions: Path, *args: str, trials: int = 20, seed: int = 3):
    """`robota-gui learn --robot URL` as an operator types it; (exit code, stderr)."""
    cmd = [
        sys.executable,
        "-m",
        "robota_gui",
        "--sessions",
        str(sessions),
        "learn",
        "--robot",
        robot.url,
        "--oracle",
        "robot",
        "--dims",
        "delay,speed",
        "--n-init",
        "3",
        "--trials",
        str(trials),
        "--seed",
        str(seed),
        "--session-id",
        "run",
        "--quiet",
        *args,
    ]
    # A session of its own, so a run that hangs is ended with every process it started.
    proc = subprocess.Popen(
        cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True
    )
    try:
        _, err = proc.communicate(timeout=RUN_TIMEOUT_S)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        _, err = proc.communicate()
        return None, err
    return proc.returncode, err


def robot_rows(sessions: Path):
    loaded = SessionStore(sessions).load("run")
    return loaded, [t for t in loaded.trials if t.extra.get("phase") == "robot"]


def _missing(value) -> bool:
    return value is None or (isinstance(value, float) and math.isnan(value))


def _near(a, b, tol: float = 1.5e-3) -> bool:
    return not _missing(a) and abs(float(a) - float(b)) <= tol


def mismatches(rows, log: RobotLog) -> list[str]:
    """Every way the host's rows differ from what the robot did, in words."""
    problems = []
    launched = Counter(x.trial_id for x in log.launches if x.trial_id > 0)
    for trial_id, n in launched.items():
        if n > 1:
            boots = [x.boot for x in log.launches_of(trial_id)]
            problems.append(f"id {trial_id}: {n} balls for one id (boots {boots})")
    by_id: dict[int, list] = {}
    for row in rows:
        rid = row.extra.get("robot_trial_id")
        if not rid or rid not in launched:
            problems.append(
                f"row {row.trial_index} ({row.outcome}, {row.reason!r}) for id {rid}, which the "
                f"robot never launched; it answered {log.answers_to(rid) if rid else '-'}"
            )
            continue
        by_id.setdefault(rid, []).append(row)
    for launch in log.launches:
        if launch.trial_id <= 0:
            continue
        got = by_id.get(launch.trial_id, [])
        what = f"id {launch.trial_id} (launch {launch.number}, boot {launch.boot})"
        if not got:
            problems.append(f"{what}: launched (v={launch.v:.3f}) but no row: a lost ball")
            continue
        if len(got) > 1:
            problems.append(f"{what}: {len(got)} rows for one ball")
        row = got[0]
        if "not started" in row.reason:
            problems.append(f"{what}: launched, but the row says {row.reason!r}")
        if not _near(row.speed, launch.v, 5e-4):
            problems.append(f"{what}: row v={row.speed}, robot launched v={launch.v:.3f}")
        if launch.reported:
            tl = row.extra.get("t_launch_ms")
            if not _near(tl, launch.tl):
                problems.append(f"{what}: row t_launch_ms={tl}, robot tl={launch.tl:.3f}")
        strike = log.strike_of(launch)
        row_strike = (row.delay_ms, row.theta1_deg, row.theta2_deg)
        ts = row.extra.get("t_strike_ms")
        if strike is None and not _missing(ts):
            problems.append(f"{what}: no strike, row t_strike_ms={ts}")
        if strike is not None and strike.reported and not _near(ts, strike.ts):
            problems.append(f"{what}: row t_strike_ms={ts}, robot ts={strike.ts:.3f}")
        if strike is None:
            if not all(_missing(x) for x in row_strike):
                problems.append(
                    f"{what}: no strike (dt=- ts=-), row ΔT={row.delay_ms} "
                    f"θ=({row.theta1_deg}, {row.theta2_deg})"
                )
        elif strike.reported or not all(_missing(x) for x in row_strike):
            robot_strike = (strike.dt, strike.t1, strike.t2)
            if not all(_near(a, b) for a, b in zip(row_strike, robot_strike, strict=True)):
                problems.append(
                    f"{what}: row ΔT={row.delay_ms} θ=({row.theta1_deg}, {row.theta2_deg}), "
                    f"robot dt={strike.dt:.3f} θ=({strike.t1:.3f}, {strike.t2:.3f})"
                )
        outcome = log.outcome_of(launch)
        if outcome is None or outcome.out == "cut" or not outcome.reported:
            if row.outcome != "aborted" and (outcome is None or row.outcome != outcome.out):
                robot_says = "no outcome" if outcome is None else f"{outcome.out} ({outcome.why})"
                problems.append(f"{what}: row {row.outcome}, robot: {robot_says}")
        elif row.outcome != outcome.out:
            problems.append(
                f"{what}: row {row.outcome} ({row.reason!r}), robot {outcome.out} {outcome.why}"
            )
    return problems


def check_run(code, err, sessions: Path, robot: ForeignRobot, expected_code: int = 0):
    """Run-level and row-level mismatches, all at once so a failure shows the whole picture."""
    problems = []
    if code != expected_code:
        problems.append(f"exit code {code}, expected {expected_code}: {err.strip()[-400:]}")
    try:
        loaded, rows = robot_rows(sessions)
    except Exception as exc:  # no session at all is one more mismatch, not a crash
        return [*problems, f"no session to read: {exc}"], []
    if expected_code == 0 and loaded.is_open:
        problems.append("the session was left open")
    problems += mismatches(rows, robot.log)
    return problems, rows


def summary(robot: ForeignRobot, rows) -> str:
    log = robot.log
    outs = Counter(o.out for o in log.outcomes)
    return (
        f"robot: {len(log.launches)} launches, {dict(outs)}, {log.n_boots} boots, faults "
        f"{log.faults[:6]}, {log.n_bytes_sent} bytes sent, {log.n_tel_dropped} TEL dropped; "
        f"host: {len(rows)} rows {dict(Counter(r.outcome for r in rows))}"
    )


def assert_matches(problems: list[str], robot: ForeignRobot, rows) -> None:
    assert not problems, summary(robot, rows) + "\n" + "\n".join(problems[:25])


# ------------------------------------------------------------------------------ the robot itself
class RawHost:
    """A few frames by hand, to check the foreign robot before trusting its log."""

    def __init__(self, url: str) -> None:
        self.port = serial.serial_for_url(url, timeout=0.01)
        self.deframer = Deframer()
        self.frames: list[tuple[int, str, dict[str, str], bytes]] = []
        self.seq = 100

    def send(self, verb: str, fields: list[tuple[str, str]]) -> int:
        self.seq += 1
        self.port.write(build_frame(self.seq, verb, fields))
        return self.seq

    def reply(self, seq: int):
        def got():
            self.frames += self.deframer.feed(self.port.read(65536))
            return next((f for f in self.frames if f[1] in ("ACK", "ERR") and f[0] == seq), None)

        return wait_until(got, 3.0)

    def event(self, ev: str, trial_id: int):
        def got():
            self.frames += self.deframer.feed(self.port.read(65536))
            return next(
                (
                    f
                    for f in self.frames
                    if f[1] == "EVT" and f[2]["ev"] == ev and f[2].get("id") == str(trial_id)
                ),
                None,
            )

        return wait_until(got, 3.0)

    def close(self) -> None:
        self.port.close()


def test_the_foreign_robots_framing_is_the_documents():
    assert crc16(b"123456789") == 0x29B1
    assert build_frame(7, "LAUNCH", [("v", "0.810")]) == b"$7 LAUNCH v=0.810*545A\n"
    for n in range(60):
        fields = [("cmd", "TRIAL"), ("id", "1" * (n % 9 + 1)), ("t", "9" * n)]
        assert len(build_frame(3, "ACK", fields, pad_to=512)) == 512
    noise = b"$$$garbage\n$1 PING*0000\n" + build_frame(2, "PING", []) + b"x" * 600
    deframer = Deframer()
    assert [f[:2] for f in deframer.feed(noise + build_frame(3, "PING", []))] == [
        (2, "PING"),
        (3, "PING"),
    ]
    assert deframer.n_bad == 4  # `$`, `$`, `$garbage` and the PING with a wrong check


@pytest.mark.parametrize(("proto", "n_balls"), [("1.2", 1), ("1.1", 2)])
def test_the_foreign_robot_launches_a_repeated_id_once_only_in_protocol_1_2(proto, n_balls):
    with ForeignRobot(Modes(transport="tcp", proto=proto)) as robot:
        host = RawHost(robot.url)
        try:
            hello = host.reply(host.send("HELLO", [("proto", "1.2"), ("nonce", "0000BEEF")]))
            trial = [("id", "77"), ("v", "0.910"), ("dt", "300.000"), ("t1", "0.000")]
            trial += [("t2", "21.270"), ("sid", hello[2]["sid"])]
            host.reply(host.send("TRIAL", trial))
            host.event("TRIAL_DONE", 77)
            for _ in range(100):  # past the 64 replies a robot must remember
                host.reply(host.send("PING", []))
            wait_until(lambda: robot.t > robot.la_idle_at, 3.0)
            again = host.reply(host.send("TRIAL", trial))
        finally:
            host.close()
    assert len(robot.log.launches_of(77)) == n_balls
    if proto == "1.2":
        assert again[2]["state"] == "done" and again[2]["tl"] == again[2]["t"]


def test_the_foreign_robot_times_a_host_strike_on_its_own_clock():
    """Without `trial`: LAUNCH with an id, then a STRIKE; the robot's dt is onset - launch, and a
    STRIKE after the outcome is no trial's (section 5, "Which strike counts")."""
    modes = Modes(transport="tcp", has_trial=False, time_scale=1.0)
    with ForeignRobot(modes) as robot:
        host = RawHost(robot.url)
        try:
            sid = host.reply(host.send("HELLO", [("proto", "1.2"), ("nonce", "0000CAFE")]))[2]
            refused = host.reply(host.send("TRIAL", [("id", "8"), ("v", "0.9")]))
            launch = [("v", "0.910"), ("id", "9"), ("sid", sid["sid"])]
            tl = float(host.reply(host.send("LAUNCH", launch))[2]["t"])
            wait_until(lambda: robot.t >= tl + 150.0, 3.0)
            strike = host.reply(host.send("STRIKE", [("t1", "0.000"), ("t2", "21.270")]))
            started = host.event("STRIKE_STARTED", 9)
            done = host.event("TRIAL_DONE", 9)
            late = host.reply(host.send("STRIKE", [("t1", "0.000"), ("t2", "21.270")]))
        finally:
            host.close()
    assert refused[1] == "ERR" and refused[2]["code"] == "UNSUPPORTED"
    dt = float(strike[2]["t"]) - tl
    assert dt >= 150.0 and float(started[2]["dt"]) == pytest.approx(dt, abs=1e-3)
    assert done[2]["dt"] == started[2]["dt"] and late[1] == "ACK"
    (own,) = [s for s in robot.log.strikes if s.trial_id == 9]
    assert own.dt == pytest.approx(dt, abs=1e-3) and robot.log.strikes[-1].trial_id == 0


# ------------------------------------------------------------------------------ the host against it
def test_a_learning_run_on_the_foreign_robot_matches_its_log(sessions_dir):
    """No fault: the comparison itself holds (this passed on the host of protocol 1.1)."""
    with ForeignRobot(Modes(seed=1)) as robot:
        code, err = learn(robot, sessions_dir, trials=20)
    problems, rows = check_run(code, err, sessions_dir, robot)
    assert_matches(problems, robot, rows)
    assert len(rows) == len(robot.log.launches) >= 20
    assert robot.deframer.n_bad == 0  # the host sent no frame the robot had to drop


@pytest.mark.parametrize("proto", ["1.2", "1.1"])
def test_frames_padded_to_the_limit(sessions_dir, proto):
    """Every frame 512 bytes with unknown keys (section 2), at the 20 Hz telemetry asked for."""
    with ForeignRobot(Modes(seed=2, transport="tcp", proto=proto, pad_frames=True)) as robot:
        code, err = learn(robot, sessions_dir, trials=20)
    problems, rows = check_run(code, err, sessions_dir, robot)
    assert robot.log.n_bytes_sent >= 512 * len(robot.log.received)  # one full reply each
    assert_matches(problems, robot, rows)


@pytest.mark.parametrize("proto", ["1.2", "1.1"])
def test_two_kilohertz_of_telemetry_nobody_asked_for(sessions_dir, proto):
    modes = Modes(seed=3, transport="tcp", proto=proto, unasked_telemetry_hz=2000)
    with ForeignRobot(modes) as robot:
        code, err = learn(robot, sessions_dir, trials=20)
    problems, rows = check_run(code, err, sessions_dir, robot)
    heard = robot.log.received
    rate = robot.log.n_tel_made / (heard[-1].wall - heard[0].wall)
    assert rate > 1000, f"the robot made only {rate:.0f} TEL/s"  # 2000 asked of it
    assert_matches(problems, robot, rows)


def test_a_reboot_200_ms_after_a_launch(sessions_dir):
    """Launches 3 and 9 are cut by a reboot 200 ms (robot clock) after they left: EVT LAUNCHED
    and the ACK had arrived, so the host must record them as launched and aborted."""
    with ForeignRobot(Modes(seed=4, reboot_after_launch={3: 200.0, 9: 200.0})) as robot:
        code, err = learn(robot, sessions_dir, trials=20)
    problems, rows = check_run(code, err, sessions_dir, robot)
    assert robot.log.n_boots == 3, robot.log.faults
    assert_matches(problems, robot, rows)


@pytest.mark.parametrize("transport", ["pty", "tcp"])
def test_links_dropped_mid_trial(sessions_dir, transport):
    """The pty (or socket) closes 100 ms into launches 3 and 8 and comes back 0.3 s later."""
    modes = Modes(seed=5, transport=transport, drop_link_after_launch={3: 100.0, 8: 100.0})
    with ForeignRobot(modes) as robot:
        code, err = learn(robot, sessions_dir, trials=20)
    problems, rows = check_run(code, err, sessions_dir, robot)
    assert sum("link back" in f for f in robot.log.faults) == 2, robot.log.faults
    assert robot.log.n_frames_lost > 0  # the outage cost frames: the host had to reconcile
    assert_matches(problems, robot, rows)


def test_random_reboots(sessions_dir):
    """One launch in five (seeded) is followed by a reboot within 600 ms."""
    with ForeignRobot(Modes(seed=6, transport="tcp", random_reboot_rate=0.2)) as robot:
        code, err = learn(robot, sessions_dir, trials=20)
    problems, rows = check_run(code, err, sessions_dir, robot)
    assert robot.log.n_boots >= 3, robot.log.faults
    assert_matches(problems, robot, rows)


def test_a_robot_without_the_trial_capability(sessions_dir):
    """No `trial` in caps: the host runs LAUNCH (with the id) and a STRIKE it times itself, so
    the robot clock is real time. A ball may meet the racket resting at the pose before the
    STRIKE comes (a hit with dt=- ts=-), and a STRIKE after the outcome is no trial's."""
    modes = Modes(seed=7, has_trial=False, time_scale=1.0, resting_hits=True)
    with ForeignRobot(modes) as robot:
        code, err = learn(robot, sessions_dir, trials=4)
    problems, rows = check_run(code, err, sessions_dir, robot)
    trials_sent = [r for r in robot.log.received if r.verb == "TRIAL"]
    if trials_sent:
        problems.append(f"{len(trials_sent)} TRIAL sent to a robot without `trial` in caps")
    if len(robot.log.launches) < 7:
        problems.append(f"only {len(robot.log.launches)} launches for 3 + 4 trials")
    assert_matches(problems, robot, rows)


def test_an_estop_button_pressed_mid_trial(sessions_dir):
    """The button latches 100 ms into launch 4: that trial is aborted (why=estop), no motion
    command goes out while latched, the headless run ends with its e-stop exit code, and no
    row is written for a command never executed."""
    with ForeignRobot(Modes(seed=8, estop_after_launch={4: 100.0})) as robot:
        code, err = learn(robot, sessions_dir, trials=20)
    assert [o.why for o in robot.log.outcomes if o.out == "aborted"] == ["estop"]
    problems, rows = check_run(code, err, sessions_dir, robot, expected_code=EXIT_ESTOP)
    into_latch = [f"{r.verb} seq={r.seq}: {r.answer}" for r in robot.log.received if r.latched]
    into_latch = [x for x in into_latch if x.split()[0] in MOTION_VERBS]
    if into_latch:
        problems.append(f"motion commands sent into the latched e-stop: {into_latch[:5]}")
    if len(robot.log.launches) != 4:
        problems.append(f"{len(robot.log.launches)} launches, expected 4 (then the latch)")
    assert_matches(problems, robot, rows)


def test_the_comparison_catches_a_row_the_robot_disowns(sessions_dir):
    """The comparison is not vacuous: a changed ΔT, a lost row and a row for nothing show."""
    with ForeignRobot(Modes(seed=1)) as robot:
        code, _ = learn(robot, sessions_dir, trials=3)
    _, rows = robot_rows(sessions_dir)
    assert code == 0 and not mismatches(rows, robot.log)
    changed = [rows[0]._replace(delay_ms=rows[0].delay_ms + 1.0), *rows[2:]]
    changed.append(rows[1]._replace(extra={**rows[1].extra, "robot_trial_id": 12345}))
    found = " | ".join(mismatches(changed, robot.log))
    assert "robot dt=" in found and "never launched" in found and "lost ball" in found, found
