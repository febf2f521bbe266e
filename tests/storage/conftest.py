"""Fixtures for storage tests: a store on a real temporary folder and a trial-writing helper."""

from __future__ import annotations

from typing import Any

import pytest

from robota_gui.storage import SessionMeta, SessionStore, SessionWriter, TrialRecord


@pytest.fixture
def store(sessions_dir) -> SessionStore:
    return SessionStore(sessions_dir)


def _make_meta(session_id: str = "s1", **over: Any) -> SessionMeta:
    values: dict[str, Any] = {
        "session_id": session_id,
        "kind": "human",
        "operator": "op-a",
        "subject_id": "S07",
        "app_version": "0.1.0",
        "robot": {"model": "Robota", "serial_number": "R-1", "firmware_version": "2.1"},
        "config": {"teleop": {"trial_quota": 20}},
        "rng_seed": 7,
    }
    values.update(over)
    return SessionMeta(**values)


def _add_trial(writer: SessionWriter, i: int = 0, **over: Any) -> TrialRecord:
    values: dict[str, Any] = {
        "started_at": "2026-12-13T05:00:00.000Z",
        "ended_at": "2026-12-13T05:00:01.250Z",
        "speed": 0.5 + i / 1000,
        "delay_ms": 250.0 + i,
        "theta1_deg": -10.0 - i / 7,
        "theta2_deg": 21.27,
        "outcome": ("hit", "miss")[i % 2],
        "outcome_source": "sensor",
        "fitness": None if i % 3 == 0 else i / 10,
    }
    values.update(over)
    return writer.append_trial(**values)


@pytest.fixture
def make_meta():
    """make_meta(session_id="s1", **fields) -> SessionMeta with realistic defaults."""
    return _make_meta


@pytest.fixture
def add_trial():
    """add_trial(writer, i=0, **fields) -> TrialRecord, values varying with i."""
    return _add_trial
