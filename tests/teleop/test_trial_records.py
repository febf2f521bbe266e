"""A finished trial becomes its row: ΔT from the robot clock, the abort's cause and decider in
`extra`, read back typed from a real session on disk and from a CSV export; rows written
before those keys existed read as unknown."""

from __future__ import annotations

import math
from datetime import UTC, datetime

from robota_gui.storage import SessionMeta, SessionStore, export_csv, read_csv
from robota_gui.storage.records import AbortCause, AbortedBy
from robota_gui.teleop.trial_machine import Transition, TrialData, TrialMachine, TrialState
from robota_gui.teleop.trial_records import trial_values

WHEN = datetime(2026, 12, 17, 12, 0, tzinfo=UTC)


def _struck_trial() -> TrialData:
    t = TrialData(
        started_at=WHEN,
        t_launch_host_s=5.0,
        speed_sent=0.9,
        transitions=[Transition(TrialState.ARMED, 5.0)],
        t_launch_ms=1000.0,
        t_strike_ms=1312.5,
        strike_angles=(-20.0, -10.0),
    )
    return t


def _values(t: TrialData) -> dict:
    return trial_values(t, ended_at=WHEN, aim=(1.0, 2.0), speed_mode="direct", is_practice=False)


def test_delta_t_is_the_robot_clocks_onset_minus_launch():
    t = _struck_trial()
    t.outcome, t.outcome_source = "miss", "sensor"
    values = _values(t)
    assert values["delay_ms"] == 312.5
    assert (values["theta1_deg"], values["theta2_deg"]) == (-20.0, -10.0)
    assert "abort_cause" not in values["extra"]


def test_robot_clock_differences_carry_no_float_noise():
    """Issue 25 item 13: trials.jsonl held 951.4470000000001 for a ΔT of two 3-decimal stamps."""
    t = _struck_trial()
    t.t_launch_ms, t.t_strike_ms = 100.1, 1156.047  # 1156.047 - 100.1 = 1055.9470000000001
    t.transitions = [Transition(TrialState.ARMED, 5.000000123456)]
    t.outcome, t.outcome_source = "miss", "sensor"
    values = _values(t)
    assert repr(values["delay_ms"]) == "1055.947"
    assert values["extra"]["transitions"][0][1] == 5.0


def test_an_abort_is_saved_with_its_cause_and_decider_and_reads_back(sessions_dir):
    m = TrialMachine()
    m.state = TrialState.LAUNCHED
    m.trial = TrialData(
        started_at=WHEN, t_launch_host_s=5.0, speed_sent=0.9, transitions=[], input_gap_ms_max=1234
    )
    m.abort(AbortCause.INPUT_LOST, AbortedBy.SYSTEM, "input lost: pad stalled", 6.3)
    values = _values(m.trial)
    # Never struck: no ΔT and no angles; the aim held on screen is kept beside them.
    assert all(math.isnan(values[k]) for k in ("delay_ms", "theta1_deg", "theta2_deg"))
    assert (values["extra"]["aim_theta1_deg"], values["extra"]["aim_theta2_deg"]) == (1.0, 2.0)
    store = SessionStore(sessions_dir)
    writer = store.create(SessionMeta(session_id="abort-1", kind="human", subject_id="S01"))
    writer.append_trial(**values)
    writer.close()
    (row,) = store.load("abort-1").trials
    assert (row.abort_cause, row.aborted_by) == (AbortCause.INPUT_LOST, AbortedBy.SYSTEM)
    assert row.outcome_source == "none"
    assert row.extra["input_gap_ms_max"] == 1234.0
    out = sessions_dir.parent / "trials.csv"
    export_csv(store, None, out)
    (csv_row,) = read_csv(out)
    assert csv_row["extra"]["abort_cause"] == "input_lost"
    assert csv_row["extra"]["aborted_by"] == "system"


def test_rows_without_the_keys_read_as_unknown_and_decided_rows_as_none(sessions_dir):
    store = SessionStore(sessions_dir)
    writer = store.create(SessionMeta(session_id="old-1", kind="human", subject_id="S01"))
    common = dict(started_at=WHEN, ended_at=WHEN, speed=0.5, delay_ms=0.0, theta1_deg=0.0)
    writer.append_trial(
        **common, theta2_deg=0.0, outcome="aborted", outcome_source="operator", reason="old"
    )
    writer.append_trial(
        **common,
        theta2_deg=0.0,
        outcome="aborted",
        outcome_source="none",
        reason="from a newer version",
        extra={"abort_cause": "meteor", "aborted_by": "alien"},
    )
    writer.append_trial(**common, theta2_deg=0.0, outcome="hit", outcome_source="sensor")
    writer.close()
    old, newer, hit = store.load("old-1").trials
    assert (old.abort_cause, old.aborted_by) == (AbortCause.UNKNOWN, AbortedBy.UNKNOWN)
    assert (newer.abort_cause, newer.aborted_by) == (AbortCause.UNKNOWN, AbortedBy.UNKNOWN)
    assert (hit.abort_cause, hit.aborted_by) == (None, None)
