"""Owns sessions on disk: the crash-safe trial log, recovery, the index and CSV export.
May import config and progress only, never a device (docs/architecture.md, Package map).

Layout and columns: docs/data-format.md. Modules by job: `durable_files` (fsynced writes and
appends, the writer lock), `trial_log` (the line format with its CRC32 checks, parsing and
checking rows by named `TrialColumn`), `session_store` (the store and its writer), `records`
(value types), `csv_export`. The API others use::

    store = SessionStore(root)                      # root: the sessions folder
    writer = store.create(SessionMeta(session_id=new_session_id("human", "S07"), kind="human",
                                      subject_id="S07", operator="ab", ...))
    writer.write_samples(writer.next_trial_index, t_s=..., theta1_deg=...)   # optional, first
    record = writer.append_trial(started_at=..., ended_at=..., speed=..., delay_ms=...,
                                 theta1_deg=..., theta2_deg=..., outcome="hit",
                                 outcome_source="sensor", fitness=None, reason="", extra={})
    writer.discard(record.trial_index, "volunteer distracted")   # appended flag, row kept
    writer.close()

- `append_trial` returning is the commit point (one JSON line, flushed and fsynced); it
  returns the `TrialRecord` with its gap-free `trial_index` (from 1) and a `trial_uid`.
- `store.list()` / `store.unclosed()` give `SessionSummary`s; `store.load(id)` a
  `LoadedSession` (meta, trials, problems, warnings, torn tail, orphan samples);
  `store.resume(id)` recovers and returns a writer that continues the indices;
  `store.close_session(id)` recovers and closes; `store.discard(id, index, reason)` flags a
  trial of a session without a live writer; `store.load_samples(id, index)` reads arrays.
- `export_csv(store, ids_or_None, out_path, ExportFilters(...), workers=None, progress=None)`
  -> `ExportReport`; big exports run in worker processes (same bytes), `progress(n_done,
  n_sessions)` follows it; `iter_export_csv(...)` is the same as a generator of
  `ExportProgress` ending with the report (for a GUI worker). `read_csv(path)` reads an
  export back with typed values.
- Ids: `new_session_id(kind, subject_id)` makes a fresh one; `sanitize_session_id(text)` turns
  user text into a safe id; `create` refuses an existing id.
- `outcome` is "hit" / "miss" / "aborted"; `outcome_source` is "sensor" / "operator" /
  "fitness", or "none" for an aborted trial; an aborted trial needs a `reason`.
- A value of an event that did not happen is `NO_VALUE` (NaN; pass NaN or None): ΔT and the
  angles without a strike, the speed of an aborted trial never confirmed launched. It is
  null on disk, an empty CSV cell, "–" on screen (`format_value`); `has_value` tells.
- One live writer per session (a lock on `.lock`: flock on POSIX, msvcrt on Windows; a
  second `create`/`resume` is refused).
  `SessionWriter` is thread-safe. `close()` marks the session closed, `release()` lets it go
  but leaves it open to be resumed. Used as a context manager it closes on success and
  releases on an exception.
- `load`/`list` never change a session's files and are safe while a writer appends (e.g. a
  data tab). `list` reads the session index (`session_index`: `.index/<id>.json`, one summary
  per session, kept by the writer in each commit); an entry whose session changed is rebuilt
  from the log and written back there.
  `SessionSummary.is_active` means a live writer holds it; `is_open and not is_active` means a
  crash left it open (these are what `unclosed()` returns).
- Every failure is a `StorageError` whose message is meant for the operator. A damaged or
  crafted session is a problem of that session (in `problems`), never an exception out of
  `list`, `load` or an export. `store.remove_leftovers()` deletes what a crash during
  `create` left (the window calls it at start).
"""

from robota_gui.storage.csv_export import (
    CSV_COLUMNS,
    CSV_SCHEMA_VERSION,
    ExportFilters,
    ExportProgress,
    ExportReport,
    export_csv,
    iter_export_csv,
    read_csv,
)
from robota_gui.storage.records import (
    NO_VALUE,
    SCHEMA_VERSION,
    LoadedSession,
    SessionMeta,
    SessionSummary,
    StorageError,
    TrialRecord,
    check_session_id,
    format_utc,
    format_value,
    has_value,
    new_session_id,
    sanitize_session_id,
    utc_now_iso,
)
from robota_gui.storage.session_store import SessionStore, SessionWriter

__all__ = [
    "CSV_COLUMNS",
    "CSV_SCHEMA_VERSION",
    "NO_VALUE",
    "SCHEMA_VERSION",
    "ExportFilters",
    "ExportProgress",
    "ExportReport",
    "LoadedSession",
    "SessionMeta",
    "SessionStore",
    "SessionSummary",
    "SessionWriter",
    "StorageError",
    "TrialRecord",
    "check_session_id",
    "export_csv",
    "format_utc",
    "format_value",
    "has_value",
    "iter_export_csv",
    "new_session_id",
    "read_csv",
    "sanitize_session_id",
    "utc_now_iso",
]
