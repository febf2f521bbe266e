"""The commit path of human trials: a decided trial's row and samples go to the storage thread,
which writes the samples first and then the row (the commit point), and keeps the session's
rows for the loop's snapshot and for `TeleopLoop.run_trials`.

`TrialStore` is shared by the loop thread (it submits trials and reads the rows) and the
threads that wait for commits; its own lock and condition guard what they share. A practice
session (no `SessionWriter`) numbers its trials but writes nothing.
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Callable, Iterable
from concurrent.futures import Future, ThreadPoolExecutor
from datetime import datetime
from typing import Any

from robota_gui.storage import SessionWriter, StorageError, TrialRecord
from robota_gui.teleop.trial_machine import TrialData
from robota_gui.teleop.trial_records import trial_values

log = logging.getLogger(__name__)


def commit_payload(
    t: TrialData,
    *,
    ended_at: datetime,
    aim: tuple[float, float],
    speed_mode: str,
    is_practice: bool,
) -> tuple[dict[str, Any], dict[str, list[float]]]:
    """The row's values (`trial_records.trial_values`) and a copy of the trial's samples (the
    loop may go on adding to its lists while the storage thread writes)."""
    values = trial_values(
        t, ended_at=ended_at, aim=aim, speed_mode=speed_mode, is_practice=is_practice
    )
    samples = {k: list(v) for k, v in t.samples.items() if v}
    return values, samples


class TrialStore:
    """The storage thread and the rows of the session (committed ones only)."""

    def __init__(self, on_trial: Callable[[TrialRecord], None] | None = None) -> None:
        self._on_trial = on_trial
        self._executor = ThreadPoolExecutor(1, thread_name_prefix="teleop-storage")
        self._committed = threading.Condition()
        self._n_committed = 0
        self._committed_records: list[TrialRecord] = []
        self._lock = threading.Lock()
        self._trials: list[TrialRecord] = []
        self._cache: tuple[TrialRecord, ...] = ()
        self._is_dirty = False
        self._n_practice = 0

    def begin_session(self, previous: Iterable[TrialRecord]) -> None:
        """A new session's rows: `previous` (a resumed session's) and none of practice."""
        with self._lock:
            self._trials = list(previous)
            self._is_dirty = True
        self._n_practice = 0

    def submit(
        self,
        writer: SessionWriter | None,
        values: dict[str, Any],
        samples: dict[str, list[float]],
    ) -> Future[TrialRecord | None]:
        """Save a decided trial on the storage thread; the future holds its record."""
        return self._executor.submit(self._save, writer, values, samples)

    def _save(
        self, writer: SessionWriter | None, values: dict[str, Any], samples: dict[str, list]
    ) -> TrialRecord | None:
        """Storage thread: samples first, then the row (the commit point)."""
        if writer is None:
            self._n_practice += 1
            record = TrialRecord(trial_index=self._n_practice, trial_uid="", **values)
        else:
            if samples:
                import numpy as np

                writer.write_samples(
                    writer.next_trial_index,
                    **{k: np.asarray(v, dtype=float) for k, v in samples.items()},
                )
            record = writer.append_trial(**values)
        # The operator's record of the day: one line per trial, after its commit point.
        where = f"session {writer.session_id}" if writer is not None else "practice"
        why = f": {record.reason}" if record.outcome == "aborted" and record.reason else ""
        log.info("%s: trial %d saved, %s%s", where, record.trial_index, record.outcome, why)
        with self._lock:
            self._trials.append(record)
        with self._committed:
            self._n_committed += 1
            self._committed_records.append(record)
            self._committed.notify_all()
        if self._on_trial is not None:
            self._on_trial(record)
        return record

    def discard(
        self, writer: SessionWriter | None, index: int, reason: str, future: Future[None]
    ) -> None:
        """Flag the committed trial `index` as discarded (appended, never rewritten), on the
        storage thread, after every save queued before it."""

        def do() -> None:
            try:
                if not reason.strip():
                    raise StorageError("discarding a trial needs a reason")
                if writer is not None:
                    writer.discard(index, reason)
                with self._lock:
                    for i, r in enumerate(self._trials):
                        if r.trial_index == index:
                            self._trials[i] = r._replace(discarded=True, discard_reason=reason)
                    self._is_dirty = True
            except StorageError as exc:
                future.set_exception(exc)
                return
            future.set_result(None)

        self._executor.submit(do)

    def n_valid(self) -> int:
        """Rows that count towards the quota: neither aborted nor discarded."""
        with self._lock:
            return sum(1 for r in self._trials if r.outcome != "aborted" and not r.discarded)

    def trials(self) -> tuple[TrialRecord, ...]:
        """The session's rows (the same tuple until one is added or changed)."""
        with self._lock:
            if len(self._trials) != len(self._cache) or self._is_dirty:
                self._cache = tuple(self._trials)
                self._is_dirty = False
            return self._cache

    @property
    def n_committed(self) -> int:
        """Trials committed since the loop was made (every session)."""
        with self._committed:
            return self._n_committed

    def wait_committed(self, n: int, timeout_s: float) -> bool:
        """Wait up to `timeout_s` for `n` commits in all; True when they are in."""
        with self._committed:
            if self._n_committed >= n:
                return True
            self._committed.wait(timeout_s)
            return self._n_committed >= n

    def committed_records(self, start: int, n: int) -> list[TrialRecord]:
        with self._committed:
            return self._committed_records[start : start + n]

    def shutdown(self) -> None:
        self._executor.shutdown(wait=True)
