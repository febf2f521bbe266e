"""The commit path without a robot: a practice session's rows, the discard rule, the quota
count and the waiting of `run_trials`; and the snapshot's p99 figures."""

from __future__ import annotations

import threading
from concurrent.futures import Future
from datetime import UTC, datetime

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from robota_gui.storage import StorageError
from robota_gui.teleop.trial_commit import TrialStore, commit_payload
from robota_gui.teleop.trial_controller import p99
from robota_gui.teleop.trial_machine import Transition, TrialData, TrialState


def _decided(outcome: str) -> TrialData:
    t = TrialData(
        started_at=datetime(2026, 1, 1, tzinfo=UTC),
        t_launch_host_s=0.0,
        speed_sent=0.5,
        transitions=[Transition(TrialState.ARMED, 0.0)],
        outcome=outcome,
    )
    t.samples["input_t_s"].extend([0.0, 0.005])
    return t


def _payload(outcome: str):
    return commit_payload(
        _decided(outcome),
        ended_at=datetime(2026, 1, 1, 0, 0, 1, tzinfo=UTC),
        aim=(1.0, 2.0),
        speed_mode="direct",
        is_practice=True,
    )


def test_the_payload_is_a_copy_the_loop_may_go_on_adding_to():
    t = _decided("hit")
    values, samples = commit_payload(
        t, ended_at=datetime(2026, 1, 1, tzinfo=UTC), aim=(0, 0), speed_mode="direct",
        is_practice=True,
    )  # fmt: skip
    t.samples["input_t_s"].append(9.0)
    assert samples == {"input_t_s": [0.0, 0.005]} and values["outcome"] == "hit"


def test_practice_rows_are_numbered_counted_and_awaited():
    seen = []
    store = TrialStore(on_trial=seen.append)
    try:
        store.begin_session(())
        assert not store.wait_committed(1, 0.0)
        for outcome in ("hit", "aborted", "miss"):
            record = store.submit(None, *_payload(outcome)).result(timeout=30)
            assert record is not None
        assert store.wait_committed(3, 30.0) and store.n_committed == 3
        assert [r.trial_index for r in store.trials()] == [1, 2, 3]
        assert [r.outcome for r in seen] == ["hit", "aborted", "miss"]
        assert store.n_valid() == 2  # the aborted trial does not count towards the quota
        assert store.trials() is store.trials()  # the same tuple until a row changes
        assert [r.outcome for r in store.committed_records(1, 5)] == ["aborted", "miss"]
        # A new session starts its rows (and the practice numbers) again.
        store.begin_session(store.trials()[:1])
        assert store.n_valid() == 1
        assert store.submit(None, *_payload("hit")).result(timeout=30).trial_index == 1
    finally:
        store.shutdown()


def test_a_discard_needs_a_reason_and_then_flags_the_row():
    store = TrialStore()
    try:
        store.begin_session(())
        store.submit(None, *_payload("hit")).result(timeout=30)
        refused: Future[None] = Future()
        store.discard(None, 1, "  ", refused)
        with pytest.raises(StorageError, match="needs a reason"):
            refused.result(timeout=30)
        done: Future[None] = Future()
        store.discard(None, 1, "the pad slipped", done)
        done.result(timeout=30)
        (row,) = store.trials()
        assert row.discarded and row.discard_reason == "the pad slipped"
        assert store.n_valid() == 0
    finally:
        store.shutdown()


def test_wait_committed_wakes_on_the_commit():
    store = TrialStore()
    woke = threading.Event()
    waiter = threading.Thread(target=lambda: store.wait_committed(1, 60.0) and woke.set())
    try:
        waiter.start()
        store.submit(None, *_payload("miss")).result(timeout=30)
        waiter.join(timeout=60)
        assert woke.is_set()
    finally:
        store.shutdown()


@settings(derandomize=True, max_examples=300)
@given(st.lists(st.floats(0.0, 1e4, allow_nan=False), max_size=2500))
def test_the_snapshots_p99_is_the_value_it_always_was(values):
    """np.percentile (method "higher") replaced a hand-made index: the same observed value."""
    ordered = sorted(values)
    old = ordered[min(int(0.99 * len(ordered)), len(ordered) - 1)] if ordered else None
    assert p99(values) == old
