"""Issue 25, item 6: every experiment's simulated robots and volunteers run on a virtual clock,
so their files are byte for byte the same with one worker or two and however starved the host
is; item 12: synthetic volunteers are never mixed with real ones unasked."""

from __future__ import annotations

import itertools
import math
import time

import pytest

from robota_gui.cli import main
from robota_gui.experiment_cli import EXPERIMENT_NAMES
from robota_gui.experiments import experiment_adaptation, experiment_unreliability
from robota_gui.experiments.demo_data import choose_volunteers
from robota_gui.experiments.experiment_runs import ExperimentConfig, human_subjects
from robota_gui.experiments.virtual_robot import VirtualRobot
from robota_gui.experiments.volunteers import make_profiles, record_virtual_sessions
from robota_gui.robot.physics import HITTING_THETA1_DEG, HITTING_THETA2_DEG, RobotaPhysics
from robota_gui.storage import SessionMeta, SessionStore

SMALL = {
    "unreliability": ["--runs", "1"],
    "init": ["--runs", "2", "--max-trials", "60"],
    "humans": ["--runs", "2", "--max-trials", "60"],
    "adaptation": ["--runs", "1", "--max-trials", "60"],
}


def _starved_clock(monkeypatch) -> None:
    """Every reading of the host's clock 7.5 s after the last: a host that stalls between
    any two steps (a real-time path times out everywhere)."""
    ticks = itertools.count(1000.0, 7.5)
    monkeypatch.setattr(time, "monotonic", lambda: next(ticks))


def test_the_virtual_robot_is_the_simulators_physics_for_its_seed():
    robot = VirtualRobot(seed=11)
    identity = robot.connect()
    assert identity.serial_number.startswith("SIM")
    physics = RobotaPhysics(seed=11)
    for delay in (250.0, 300.0, 350.0, 420.0, 700.0, 1200.0):
        result = robot.run_trial(0.92, delay, HITTING_THETA1_DEG, HITTING_THETA2_DEG)
        expected = physics.play_trial(0.92, delay, HITTING_THETA1_DEG, HITTING_THETA2_DEG)
        assert result.outcome == ("hit" if expected else "miss"), delay
        assert result.speed == 0.92 and result.commanded_delay_ms == delay
        if math.isfinite(result.delay_ms):  # struck: the robot timed it exactly
            assert result.delay_ms == delay
    assert physics.wear > 0 and robot.firmware.physics.wear == physics.wear  # it wears alike


@pytest.mark.parametrize("module", [experiment_unreliability, experiment_adaptation])
def test_robot_experiments_do_not_depend_on_the_hosts_clock(module, monkeypatch):
    config = ExperimentConfig(runs=1, max_trials=60)
    quiet = list(module.run(config))[-1].raw_rows
    _starved_clock(monkeypatch)
    starved = list(module.run(config))[-1].raw_rows
    assert starved == quiet
    assert all("-" not in r["outcomes"] for r in quiet)  # no trial aborted by a timeout


def test_virtual_volunteers_record_the_same_sessions_on_a_starved_host(tmp_path, monkeypatch):
    profiles = make_profiles(3, seed=4)
    list(record_virtual_sessions(SessionStore(tmp_path / "a"), profiles, 12, seed=4))
    _starved_clock(monkeypatch)
    list(record_virtual_sessions(SessionStore(tmp_path / "b"), profiles, 12, seed=4))

    def trials(root):
        return [
            (
                s.subject_id,
                [(t.speed, t.delay_ms, t.theta1_deg, t.theta2_deg, t.outcome) for t in s.trials],
            )
            for s in human_subjects(SessionStore(root))
        ]

    a = trials(tmp_path / "a")
    assert a == trials(tmp_path / "b")
    assert [s for s, _ in a] == ["SIM01", "SIM02", "SIM03"]
    assert all(len(t) == 12 for _, t in a)
    assert any(o == "hit" for _, t in a for *_, o in t)
    sessions = SessionStore(tmp_path / "a").list()
    assert all(s.synthetic for s in sessions)
    loaded = SessionStore(tmp_path / "a").load(sessions[0].session_id)
    assert loaded.meta.extra["clock"] == "virtual"
    # A strike the robot never saw (its ball had passed) is a late strike, as on the teleop path.
    late = [t for s in sessions for t in SessionStore(tmp_path / "a").load(s.session_id).trials
            if t.extra.get("is_late_strike")]  # fmt: skip
    assert all(t.outcome == "miss" and math.isfinite(t.delay_ms) for t in late)


@pytest.mark.parametrize("name", EXPERIMENT_NAMES)
def test_every_experiment_writes_the_same_files_with_one_worker_or_two(name, tmp_path):
    files = {}
    for n in (1, 2):
        out = tmp_path / f"workers{n}"
        args = ["--sessions", str(tmp_path / "s"), "experiment", name, *SMALL[name],
                "--workers", str(n), "--no-figures", "--out", str(out)]  # fmt: skip
        assert main(args) == 0
        files[n] = {p.name: p.read_bytes() for p in out.glob(f"{name}_*")}
    assert set(files[1]) == {f"{name}_runs.csv", f"{name}_summary.csv", f"{name}_summary.md"}
    assert files[1] == files[2]


def _real_session(store: SessionStore, subject: str, n: int) -> None:
    writer = store.create(
        SessionMeta(
            session_id=f"real-{subject}",
            kind="human",
            operator="lab",
            subject_id=subject,
            synthetic=False,
        )
    )
    for i in range(n):
        writer.append_trial(
            started_at="2026-12-01T10:00:00Z", ended_at="2026-12-01T10:00:02Z",
            speed=0.9, delay_ms=300.0 + 40.0 * i, theta1_deg=0.0, theta2_deg=21.27,
            outcome="hit" if i % 2 else "miss", outcome_source="sensor",
        )  # fmt: skip
    writer.close()


def test_init_never_mixes_synthetic_volunteers_with_real_ones_unasked(tmp_path, capsys):
    root = tmp_path / "s"
    store = SessionStore(root)
    root.mkdir()
    list(record_virtual_sessions(store, make_profiles(2, seed=0), 6))
    _real_session(store, "S07", 6)

    def run(*extra: str) -> tuple[str, str]:
        out = tmp_path / ("o" + "".join(extra))
        args = ["--sessions", str(root), "experiment", "init", "--runs", "1", "--max-trials",
                "40", "--no-figures", "--out", str(out), *extra]  # fmt: skip
        assert main(args) == 0
        printed = capsys.readouterr().out
        return printed, (out / "init_summary.md").read_text(encoding="utf-8")

    everyone = human_subjects(store)
    auto = choose_volunteers(everyone)
    assert [s.subject_id for s in auto.subjects] == ["S07"]
    assert [s.subject_id for s in auto.left_out] == ["SIM01", "SIM02"]
    assert len(choose_volunteers(everyone, "all").subjects) == 3
    assert not choose_volunteers(everyone, "all").left_out
    printed, summary = run()
    assert "volunteers: 1 real (S07); left out 2 synthetic (SIM01, SIM02)" in printed
    assert "--volunteers all" in printed
    assert "volunteers = S07." in summary
    printed, summary = run("--volunteers", "all")
    assert "1 real (S07) and 2 synthetic (SIM01, SIM02)" in printed
    assert "volunteers = S07, SIM01, SIM02." in summary
    printed, summary = run("--volunteers", "synthetic")
    assert "left out 1 real (S07)" in printed
    assert "S07" not in summary


def test_demo_data_on_the_virtual_clock_records_the_same_trials_twice(tmp_path, capsys):
    for name in ("a", "b"):
        args = ["--sessions", str(tmp_path / name), "demo-data", "--subjects", "2", "--trials",
                "5", "--seed", "3", "--virtual-clock"]  # fmt: skip
        assert main(args) == 0
    a, b = (human_subjects(SessionStore(tmp_path / n)) for n in ("a", "b"))
    assert [s.trials for s in a] != []
    assert [[(t.speed, t.delay_ms, t.outcome) for t in s.trials] for s in a] == [
        [(t.speed, t.delay_ms, t.outcome) for t in s.trials] for s in b
    ]
    assert "recorded 2 synthetic human sessions" in capsys.readouterr().out
    args = ["--sessions", str(tmp_path / "c"), "--port", "/dev/null", "demo-data",
            "--virtual-clock"]  # fmt: skip
    assert main(args) == 2
    assert "--virtual-clock plays on the built-in simulator" in capsys.readouterr().err
