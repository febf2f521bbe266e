"""A human trial with no strike on record is no demonstration point (issue 24)."""

from __future__ import annotations

import math

from robota_gui.experiments.experiment_runs import human_subjects, point_of
from robota_gui.storage import SessionMeta, SessionStore


def test_a_decided_trial_without_a_delay_is_not_a_demonstration(tmp_path):
    store = SessionStore(tmp_path / "sessions")
    writer = store.create(SessionMeta(session_id="h1", kind="human", subject_id="S01"))
    common = {"started_at": "2026-12-25T10:00:00Z", "ended_at": "2026-12-25T10:00:01Z"}
    writer.append_trial(
        **common,
        speed=0.8,
        delay_ms=300.0,
        theta1_deg=-10.0,
        theta2_deg=5.0,
        outcome="hit",
        outcome_source="sensor",
    )
    # A ball that met the racket resting at the pose: a hit, but no strike, so no ΔT.
    writer.append_trial(
        **common,
        speed=0.7,
        delay_ms=math.nan,
        theta1_deg=math.nan,
        theta2_deg=math.nan,
        outcome="hit",
        outcome_source="sensor",
    )
    writer.close()

    (subject,) = human_subjects(store)
    assert [t.trial_index for t in subject.trials] == [1]
    points = [point_of(t, 2) for t in subject.trials]
    assert all(math.isfinite(v) for p in points for v in p)
