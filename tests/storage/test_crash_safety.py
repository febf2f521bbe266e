"""Crash safety with real processes: SIGKILL at random moments, and a full disk (RLIMIT_FSIZE)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from robota_gui.storage import SessionStore
from robota_gui.storage.session_store import LOG_FILE

pytestmark = pytest.mark.skipif(os.name != "posix", reason="needs POSIX signals and rlimits")

# The child writes trials as fast as it can (with samples for about half of them and rows of
# varying size) and prints each index only after append_trial has returned.
WRITER_CHILD = r"""
import sys
import numpy as np
from robota_gui.storage import SessionMeta, SessionStore

root, sid, seed = sys.argv[1], sys.argv[2], int(sys.argv[3])
store = SessionStore(root)
if store.exists(sid):
    writer = store.resume(sid)
else:
    writer = store.create(SessionMeta(session_id=sid, kind="learning", subject_id="sim-1",
                                      synthetic=True))
rng = np.random.default_rng(seed)
print("ready", writer.next_trial_index, flush=True)
while True:
    i = writer.next_trial_index
    if rng.random() < 0.5:
        writer.write_samples(i, t_s=rng.random(int(rng.integers(10, 5000))))
    record = writer.append_trial(
        started_at="2026-12-13T05:00:00.000Z", ended_at="2026-12-13T05:00:01.000Z",
        speed=float(rng.random()), delay_ms=float(rng.uniform(0, 600)),
        theta1_deg=-10.0, theta2_deg=21.27, outcome="miss", outcome_source="fitness",
        fitness=float(rng.random()), extra={"pad": "x" * int(rng.integers(0, 4000))},
    )
    print(record.trial_index, flush=True)
"""


def _child_env() -> dict[str, str]:
    env = dict(os.environ)
    env["PYTHONDONTWRITEBYTECODE"] = "1"
    return env


def test_sigkill_at_random_moments_loses_no_acknowledged_trial(sessions_dir):
    rng = np.random.default_rng(20261213)
    store = SessionStore(sessions_dir)
    acknowledged: set[int] = set()
    n_rounds = 20
    n_orphan_rounds = n_unacked_rounds = 0
    for round_no in range(n_rounds):
        committed_before = len(store.load("crash").trials) if store.exists("crash") else 0
        child = subprocess.Popen(
            [sys.executable, "-c", WRITER_CHILD, str(sessions_dir), "crash", str(round_no)],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            env=_child_env(),
        )
        try:
            ready = child.stdout.readline().split()
            assert ready and ready[0] == b"ready", child.stderr.read().decode()
            # resume continues right after the last committed trial: no gap, no reuse
            assert int(ready[1]) == committed_before + 1
            for _ in range(int(rng.integers(0, 40))):
                line = child.stdout.readline()
                assert line, child.stderr.read().decode()
                acknowledged.add(int(line))
            # a random moment inside the next few appends
            time.sleep(float(rng.uniform(0, 0.004)))
            child.send_signal(signal.SIGKILL)
            rest, _ = child.communicate(timeout=10)
        finally:
            if child.poll() is None:
                child.kill()
                child.wait()
        acknowledged.update(int(x) for x in rest.split())
        assert child.returncode == -signal.SIGKILL

        session = store.load("crash")
        indices = [t.trial_index for t in session.trials]
        assert indices == list(range(1, len(indices) + 1))
        assert acknowledged <= set(indices), sorted(acknowledged - set(indices))
        assert session.problems == ()
        n_orphan_rounds += bool(session.orphan_samples)
        n_unacked_rounds += len(indices) > max(acknowledged, default=0)
        assert all(len(t.extra["pad"]) < 4000 for t in session.trials)  # whole rows only
        for trial in session.trials:
            if trial.samples_file:
                assert (session.path / trial.samples_file).is_file()

    assert len(acknowledged) > n_rounds  # the test really wrote something
    print(
        f"kills after samples before row: {n_orphan_rounds}; after a row, before its "
        f"acknowledgement: {n_unacked_rounds}; of {n_rounds}"
    )
    closed = store.close_session("crash")
    assert not closed.is_open and closed.problems == () and closed.warnings == ()
    assert len(closed.trials) >= max(acknowledged)
    for trial in closed.trials[:50]:
        if trial.samples_file:
            assert store.load_samples("crash", trial.trial_index)["t_s"].ndim == 1


DISK_FULL_CHILD = r"""
import resource, signal, sys
import numpy as np
from robota_gui.storage import SessionMeta, SessionStore, StorageError

signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # get EFBIG from write() instead of dying
root, limit = sys.argv[1], int(sys.argv[2])
store = SessionStore(root)
writer = store.create(SessionMeta(session_id="full", kind="human", subject_id="S01"))
resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))

def trial():
    return writer.append_trial(
        started_at="2026-12-13T05:00:00.000Z", ended_at="2026-12-13T05:00:01.000Z",
        speed=0.8, delay_ms=300.0, theta1_deg=-10.0, theta2_deg=21.27, outcome="hit",
        outcome_source="sensor", extra={"pad": "y" * 150},
    )

try:
    writer.write_samples(writer.next_trial_index, t_s=np.zeros(limit))
except StorageError as exc:
    print("SAMPLES", exc, flush=True)
print(trial().trial_index, flush=True)  # the log itself still has room
while True:
    try:
        print(trial().trial_index, flush=True)
    except StorageError as exc:
        print("ERROR", exc, flush=True)
        break
try:
    trial()
except StorageError as exc:
    print("AGAIN", exc, flush=True)
writer.release()
"""


def test_disk_full_gives_a_clear_error_and_keeps_earlier_trials(sessions_dir):
    limit = 4096
    result = subprocess.run(
        [sys.executable, "-c", DISK_FULL_CHILD, str(sessions_dir), str(limit)],
        capture_output=True,
        timeout=60,
        env=_child_env(),
    )
    assert result.returncode == 0, result.stderr.decode()
    lines = result.stdout.decode().splitlines()
    assert lines[0].startswith("SAMPLES disk full: could not write")
    errors = [line for line in lines if line.startswith(("ERROR", "AGAIN"))]
    assert len(errors) == 2
    assert all("disk full" in e and "trials saved before are intact" in e for e in errors)
    acknowledged = [int(line) for line in lines[1:] if line.isdigit()]
    assert acknowledged == list(range(1, len(acknowledged) + 1)) and len(acknowledged) >= 5

    store = SessionStore(sessions_dir)
    session = store.load("full")
    assert [t.trial_index for t in session.trials] == acknowledged
    assert session.problems == ()
    assert session.torn_tail == b""  # the partial line was cut off again
    assert session.warnings == ()  # and the failed samples file left nothing behind
    assert (session.path / LOG_FILE).stat().st_size <= limit
    resumed = store.resume("full")  # with space again, the session continues gap-free
    assert resumed.next_trial_index == len(acknowledged) + 1
    resumed.close()
