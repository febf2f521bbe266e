"""Sessions on disk: `SessionStore` (create, list, load, recover) and `SessionWriter`.

The trial log is append-only JSON lines (format in `trial_log`); one fsynced append is the
commit point of a trial. See docs/data-format.md for the files and their fields.
"""

from __future__ import annotations

import builtins  # SessionStore.list shadows the type in the class's annotations
import gc
import io
import json
import logging
import os
import re
import threading
import time
import uuid
from collections.abc import Mapping
from dataclasses import replace
from datetime import UTC, datetime
from pathlib import Path
from typing import Any, NamedTuple

from robota_gui.storage.durable_files import (
    LOCK_FILE,
    SessionLock,
    append_durably,
    fsync_dir,
    is_locked,
    remove_tree,
    storage_error,
    sync_data,
    write_all,
    write_file_durably,
)
from robota_gui.storage.records import (
    NO_VALUE,
    SCHEMA_VERSION,
    LoadedSession,
    SessionMeta,
    SessionSummary,
    StorageError,
    TrialRecord,
    _plain_json,
    check_session_id,
    check_trial_fields,
    format_utc,
    is_clean_text,
    is_no_value,
    utc_now_iso,
)
from robota_gui.storage.trial_log import (
    LOG_FILE,
    TrialColumn,
    encode_log_line,
    is_checked_log,
    log_header_bytes,
    parse_log,
    scan_records,
)

# csv_export used these under their private names; they now live in durable_files.
_fsync_dir = fsync_dir
_storage_error = storage_error

log = logging.getLogger(__name__)

META_FILE = "session.json"
SAMPLES_DIR = "samples"
RECOVERED_DIR = "recovered"
CREATING_PREFIX = ".creating-"
_CREATED_ENTRIES = {META_FILE, LOG_FILE, SAMPLES_DIR}  # what `create` builds, with its .tmp files
_KNOWN_ENTRIES = {META_FILE, LOG_FILE, SAMPLES_DIR, RECOVERED_DIR, LOCK_FILE}
_SAMPLES_RE = re.compile(r"^trial_(\d+)\.npz$")
_PACKAGE_DIR = Path(__file__).resolve().parent.parent


def _value_or_none(value: Any) -> float | None:
    """A trial value for the log: a float, or None (null) for no value (None or NaN)."""
    return None if is_no_value(value) else float(value)


def samples_name(trial_index: int) -> str:
    """Samples file of a trial, relative to the session folder."""
    return f"{SAMPLES_DIR}/trial_{trial_index:06d}.npz"


_to_trial = TrialRecord._make


class SessionWriter:
    """The one live writer of a session; from `SessionStore.create` or `SessionStore.resume`.

    Call `write_samples(next_trial_index, ...)` (optional) and then `append_trial(...)` when a
    trial ends; `append_trial` returning is the commit point. Thread-safe; holds the session
    lock until `close()` or `release()`.
    """

    def __init__(
        self, folder: Path, meta: SessionMeta, trials: list[TrialRecord], lock: SessionLock
    ) -> None:
        self._folder = folder
        self._meta = meta
        self._lock = lock
        self._mutex = threading.Lock()
        self._next_index = (trials[-1].trial_index + 1) if trials else 1
        self._indices = {t.trial_index for t in trials}
        self._discarded = {t.trial_index for t in trials if t.discarded}
        self._pending_samples: str | None = None
        self._is_broken = False
        log = folder / LOG_FILE
        try:
            # Appends follow the log's own schema, so a resumed schema 1 log stays readable.
            with open(log, "rb") as fh:
                self._is_checked = is_checked_log(fh.readline(65536))
            self._fd: int | None = os.open(log, os.O_WRONLY | os.O_APPEND)
            self._size = os.fstat(self._fd).st_size
        except OSError as exc:
            lock.release()
            raise storage_error("open", log, exc) from None

    @property
    def session_id(self) -> str:
        return self._meta.session_id

    @property
    def meta(self) -> SessionMeta:
        return self._meta

    @property
    def path(self) -> Path:
        return self._folder

    @property
    def next_trial_index(self) -> int:
        """The index the next `append_trial` will get (gap-free, from 1)."""
        return self._next_index

    @property
    def is_closed(self) -> bool:
        return self._fd is None

    def write_samples(self, trial_index: int, **arrays: Any) -> str:
        """Save the high-rate samples of the coming trial as named numeric arrays.

        Must be called before `append_trial` for the same index; written durably, so a crash
        leaves the file either whole or absent. Returns the file name relative to the folder.
        """
        import numpy as np

        with self._mutex:
            self._check_usable()
            if trial_index != self._next_index:
                raise StorageError(
                    f"samples are for the coming trial {self._next_index}, not {trial_index} "
                    "(committed trials are never rewritten)"
                )
            if not arrays:
                raise StorageError("write_samples needs at least one named array")
            clean = {}
            for name, value in arrays.items():
                array = np.asarray(value)
                if array.dtype.kind not in "biuf":
                    raise StorageError(f"samples {name!r} must be numeric, not {array.dtype}")
                clean[name] = array
            buffer = io.BytesIO()
            np.savez(buffer, **clean)
            name = samples_name(trial_index)
            write_file_durably(self._folder / name, buffer.getvalue())
            self._pending_samples = name
            return name

    def append_trial(
        self,
        *,
        started_at: datetime | str,
        ended_at: datetime | str,
        speed: float,
        delay_ms: float,
        theta1_deg: float,
        theta2_deg: float,
        outcome: str,
        outcome_source: str,
        fitness: float | None = None,
        reason: str = "",
        extra: Mapping[str, Any] | None = None,
    ) -> TrialRecord:
        """Commit one trial: append a JSON line, flush and fsync it, then return the record.

        The record gets `trial_index = next_trial_index` and a fresh `trial_uid`. Raises
        StorageError (nothing written) for invalid values or a full disk.
        """
        problems = check_trial_fields(
            speed=speed,
            delay_ms=delay_ms,
            theta1_deg=theta1_deg,
            theta2_deg=theta2_deg,
            outcome=outcome,
            outcome_source=outcome_source,
            fitness=fitness,
            reason=reason,
        )
        if problems:
            raise StorageError("trial not saved: " + "; ".join(problems))
        started, ended = format_utc(started_at), format_utc(ended_at)
        if extra is not None and not isinstance(extra, Mapping):
            raise StorageError("trial not saved: extra must be a dict")
        extra_plain = _plain_json(dict(extra or {}), "trial extra")
        with self._mutex:
            self._check_usable()
            index = self._next_index
            samples = self._pending_samples or ""
            values = [_value_or_none(v) for v in (speed, delay_ms, theta1_deg, theta2_deg)]
            row = [
                index,
                uuid.uuid4().hex,
                started,
                ended,
                *values,
                outcome,
                outcome_source,
                None if fitness is None else float(fitness),
                reason,
                samples,
                extra_plain,
            ]  # in LOG_TRIAL_COLUMNS order; null for a value that does not exist
            self._append(row)
            self._next_index = index + 1
            self._indices.add(index)
            self._pending_samples = None
        row[4:8] = [NO_VALUE if v is None else v for v in values]
        return TrialRecord._make((*row, False, ""))

    def discard(self, trial_index: int, reason: str) -> None:
        """Flag a committed trial as discarded; an appended annotation, the row stays."""
        with self._mutex:
            self._check_usable()
            _check_discard(trial_index, reason, self._indices, self._discarded)
            self._append(
                {
                    "type": "discard",
                    "trial_index": trial_index,
                    "reason": reason,
                    "at": utc_now_iso(),
                }
            )
            self._discarded.add(trial_index)

    def close(self) -> None:
        """Mark the session closed (an appended record) and release it. Idempotent."""
        with self._mutex:
            if self._fd is None:
                return
            if not self._is_broken:
                self._append({"type": "close", "at": utc_now_iso()})
            self._release_locked()

    def release(self) -> None:
        """Let go of the session without closing it (it stays open, to be resumed)."""
        with self._mutex:
            self._release_locked()

    def __enter__(self) -> SessionWriter:
        return self

    def __exit__(self, exc_type: object, exc: object, tb: object) -> None:
        # On an error the session is left open, so recovery can offer to resume it.
        if exc_type is None:
            self.close()
        else:
            self.release()

    def _release_locked(self) -> None:
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None
        self._lock.release()

    def _check_usable(self) -> None:
        if self._fd is None:
            raise StorageError(f"session {self.session_id} is closed; resume it to add trials")
        if self._is_broken:
            raise StorageError(
                f"session {self.session_id} had a write failure; close the window and resume "
                "the session to continue"
            )

    def _append(self, record: dict[str, Any] | list[Any]) -> None:
        assert self._fd is not None
        line = encode_log_line(record, checked=self._is_checked)
        log = self._folder / LOG_FILE
        try:
            write_all(self._fd, line)
        except OSError as exc:
            # A short write (e.g. at a file-size limit) leaves a partial line: cut it off so the
            # log again ends at the last committed record.
            try:
                os.ftruncate(self._fd, self._size)
            except OSError:
                self._is_broken = True
            raise storage_error("append to", log, exc) from None
        try:
            sync_data(self._fd)
        except OSError as exc:
            # After a failed fsync the kernel may have dropped the data; do not pretend.
            self._is_broken = True
            raise storage_error("sync", log, exc) from None
        self._size += len(line)


def _check_discard(trial_index: int, reason: str, indices: set[int], discarded: set[int]) -> None:
    if trial_index not in indices:
        raise StorageError(f"there is no trial {trial_index} to discard")
    if trial_index in discarded:
        raise StorageError(f"trial {trial_index} is already discarded")
    if not is_clean_text(reason) or not reason.strip():
        raise StorageError("discarding a trial needs a reason (valid text)")


class SessionStore:
    """All sessions under one root folder (one sub-folder per session)."""

    def __init__(self, root: str | Path) -> None:
        self.root = Path(root).expanduser().resolve()
        if self.root == _PACKAGE_DIR or _PACKAGE_DIR in self.root.parents:
            raise StorageError(f"the sessions folder must not be inside the program: {self.root}")
        if self.root.exists() and not self.root.is_dir():
            raise StorageError(f"the sessions folder {self.root} is a file, not a folder")

    def folder(self, session_id: str) -> Path:
        """The folder of a session id; refuses ids that could point outside the root."""
        check_session_id(session_id)
        path = self.root / session_id
        if path.parent != self.root:  # belt and braces: the id check already forbids this
            raise StorageError(f"session id {session_id!r} points outside the sessions folder")
        return path

    def exists(self, session_id: str) -> bool:
        return self.folder(session_id).is_dir()

    def create(self, meta: SessionMeta) -> SessionWriter:
        """Start a new session; refuses an id that exists. Returns its writer."""
        meta = meta.validated()
        target = self.folder(meta.session_id)
        if target.exists():
            raise StorageError(f"session {meta.session_id} already exists; choose another id")
        try:
            self.root.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise storage_error("create", self.root, exc) from None
        # Build the folder under a hidden name and rename it into place, so a session folder
        # never exists without its metadata.
        tmp = self.root / f"{CREATING_PREFIX}{meta.session_id}-{uuid.uuid4().hex[:8]}"
        try:
            tmp.mkdir()
            (tmp / SAMPLES_DIR).mkdir()
            write_file_durably(tmp / META_FILE, _meta_bytes(meta))
            write_file_durably(tmp / LOG_FILE, log_header_bytes())
            fsync_dir(tmp)
            os.rename(tmp, target)
            fsync_dir(self.root)
        except OSError as exc:
            remove_tree(tmp)
            if target.exists():
                raise StorageError(
                    f"session {meta.session_id} already exists; choose another id"
                ) from None
            raise storage_error("create", target, exc) from None
        except StorageError:
            remove_tree(tmp)
            raise
        return SessionWriter(target, meta, [], SessionLock(target))

    def session_ids(self) -> list[str]:
        """Ids of the session folders under the root, sorted."""
        if not self.root.is_dir():
            return []
        ids = []
        for entry in os.scandir(self.root):
            if entry.name.startswith(".") or not entry.is_dir():
                continue
            try:
                check_session_id(entry.name)
            except StorageError:
                continue
            ids.append(entry.name)
        return sorted(ids)

    def list(self) -> list[SessionSummary]:
        """Summaries of all sessions, oldest first; broken sessions are listed with problems.

        One session that cannot be read at all is a row with its problem, never a failed list.
        """
        summaries = []
        for sid in self.session_ids():
            try:
                summaries.append(_summarise(*self.read_raw(sid)))
            except (StorageError, OSError) as exc:
                log.warning("session %s cannot be listed: %s", sid, exc)
                summaries.append(_unreadable_summary(self.folder(sid), exc))
        summaries.sort(key=lambda s: (s.created_at, s.session_id))
        return summaries

    def remove_leftovers(self, *, min_age_s: float = 60.0) -> builtins.list[str]:
        """Delete the hidden half-built folders a crash during `create` left behind.

        They never held a trial (a session is published by renaming its finished folder), so
        nothing is lost. Only folders older than `min_age_s` are touched: a younger one may be
        another process's `create` at work. Returns the names removed; a folder holding files
        `create` never writes is left alone and logged.
        """
        removed: list[str] = []
        try:
            entries = list(os.scandir(self.root))
        except FileNotFoundError:
            return removed
        except OSError as exc:
            raise storage_error("read", self.root, exc) from None
        now = time.time()
        for entry in entries:
            if not entry.name.startswith(CREATING_PREFIX):
                continue
            path = Path(entry.path)
            try:
                if not entry.is_dir(follow_symlinks=False):
                    continue
                if now - entry.stat(follow_symlinks=False).st_mtime < min_age_s:
                    continue
                names = [p.name for p in path.rglob("*")]
                if any(n not in _CREATED_ENTRIES and not n.endswith(".tmp") for n in names):
                    log.warning("left %s in place: it holds files a session never has", path)
                    continue
                remove_tree(path)
            except OSError as exc:
                log.warning("could not remove the leftover %s: %s", path, exc)
                continue
            log.info("removed %s, left by a crash while a session was being created", path)
            removed.append(entry.name)
        return removed

    def unclosed(self) -> builtins.list[SessionSummary]:
        """Sessions that were never closed and have no live writer: crashed, to recover."""
        return [s for s in self.list() if s.is_open and not s.is_active]

    def load(self, session_id: str, *, _holding_lock: bool = False) -> LoadedSession:
        """Read a session. Damage is reported in `problems`/`warnings`; only a missing folder
        raises StorageError. Read-only: safe while a writer appends."""
        session, raw = self.read_raw(session_id, _holding_lock=_holding_lock)
        gc_was_enabled = gc.isenabled()
        gc.disable()  # building 100 000 records trips the cyclic GC dozens of times for nothing
        try:
            trials = tuple(map(_to_trial, raw))
        finally:
            if gc_was_enabled:
                gc.enable()
        return replace(session, trials=trials)

    def read_raw(
        self, session_id: str, *, _holding_lock: bool = False
    ) -> tuple[LoadedSession, builtins.list[builtins.list[Any]]]:
        """Like `load` but the trials come as checked rows of `TrialRecord._fields` values
        (for fast export and listing); the returned LoadedSession has no trials."""
        folder = self.folder(session_id)
        if not folder.is_dir():
            raise StorageError(f"there is no session {session_id} in {self.root}")
        # While recovering we hold the lock ourselves; nobody else can be appending.
        is_active = False if _holding_lock else is_locked(folder)
        problems: list[str] = []
        warnings: list[str] = []
        meta = _read_meta(folder, problems)
        if meta is not None and meta.session_id != session_id:
            warnings.append(
                f"session.json names session {meta.session_id!r} but the folder is "
                f"{session_id!r} (renamed or copied?); the folder name is used"
            )
            meta = replace(meta, session_id=session_id)
        log = folder / LOG_FILE
        try:
            data = log.read_bytes()
        except FileNotFoundError:
            problems.append(f"{LOG_FILE} is missing")
            data = b""
        except OSError as exc:
            problems.append(f"{LOG_FILE} cannot be read: {exc.strerror or exc}")
            data = b""
        gc_was_enabled = gc.isenabled()
        gc.disable()
        try:
            records, log_problems, tail, _ = parse_log(data)
            raw, trial_problems, is_open, closed_at = scan_records(records)
        finally:
            if gc_was_enabled:
                gc.enable()
        problems.extend(log_problems)
        problems.extend(trial_problems)
        if is_active:
            tail = b""  # a live writer may be in the middle of an append
        elif tail:
            warnings.append(
                f"the last line of {LOG_FILE} was cut off ({len(tail)} bytes, a crash during "
                "a save); it is not loaded; resume or close the session to set it aside"
            )
        orphans = _orphan_samples(folder, raw, is_active)
        if orphans:
            warnings.append(
                f"{len(orphans)} samples file(s) have no saved trial row (a crash between "
                f"samples and row): {', '.join(orphans)}"
            )
        torn_files: list[str] = []
        try:
            entries = sorted(os.listdir(folder))
        except OSError as exc:
            problems.append(f"the session folder cannot be read: {exc.strerror or exc}")
            entries = []
        for entry in entries:
            if entry == RECOVERED_DIR:
                try:
                    torn_files = sorted(
                        f"{RECOVERED_DIR}/{n}"
                        for n in os.listdir(folder / RECOVERED_DIR)
                        if n.startswith("torn-")
                    )
                except OSError as exc:
                    warnings.append(f"{RECOVERED_DIR}/ cannot be read: {exc.strerror or exc}")
            elif entry not in _KNOWN_ENTRIES and not entry.startswith("."):
                warnings.append(f"unexpected file {entry!r} in the session folder (ignored)")
        session = LoadedSession(
            session_id=session_id,
            path=folder,
            meta=meta,
            trials=(),
            is_open=is_open,
            is_active=is_active,
            problems=tuple(problems),
            warnings=tuple(warnings),
            torn_tail=tail,
            torn_files=tuple(torn_files),
            orphan_samples=tuple(orphans),
            closed_at=closed_at,
        )
        return session, raw

    def load_samples(self, session_id: str, trial_index: int) -> dict[str, Any]:
        """The sample arrays of one committed trial (name -> numpy array); {} if none."""
        import numpy as np

        session = self.load(session_id)
        for trial in session.trials:
            if trial.trial_index == trial_index:
                if not trial.samples_file:
                    return {}
                path = session.path / trial.samples_file
                try:
                    with np.load(path, allow_pickle=False) as npz:
                        return {k: npz[k] for k in npz.files}
                except (OSError, ValueError) as exc:
                    raise StorageError(
                        f"samples of trial {trial_index} unreadable: {exc}"
                    ) from None
        raise StorageError(f"session {session_id} has no trial {trial_index}")

    def resume(self, session_id: str) -> SessionWriter:
        """Reopen a session to add trials: recover it first, continue indices without gaps."""
        folder = self.folder(session_id)
        if not folder.is_dir():
            raise StorageError(f"there is no session {session_id} in {self.root}")
        lock = SessionLock(folder)
        try:
            session, recovered = self._recover(session_id)
            if session.meta is None:
                raise StorageError(
                    f"session {session_id} cannot be resumed: "
                    + "; ".join(session.problems or ("its metadata is unreadable",))
                )
            writer = SessionWriter(folder, session.meta, list(session.trials), lock)
        except BaseException:
            lock.release()
            raise
        try:
            # The resume line says which schema writes the rows after it: an older log goes on
            # with rows that hold null for a value that does not exist.
            writer._append(
                {
                    "type": "resume",
                    "at": utc_now_iso(),
                    "schema_version": SCHEMA_VERSION,
                    **recovered,
                }
            )
        except BaseException:
            writer.release()
            raise
        return writer

    def close_session(self, session_id: str) -> LoadedSession:
        """Recover and close a session left open (a crash); no-op for a closed one."""
        folder = self.folder(session_id)
        if not folder.is_dir():
            raise StorageError(f"there is no session {session_id} in {self.root}")
        lock = SessionLock(folder)
        try:
            session, recovered = self._recover(session_id)
            if session.is_open:
                record = {"type": "close", "at": utc_now_iso(), **recovered}
                _append_once(folder / LOG_FILE, record)
            return self.load(session_id, _holding_lock=True)
        finally:
            lock.release()

    def discard(self, session_id: str, trial_index: int, reason: str) -> None:
        """Flag a trial of a session with no live writer as discarded (appended annotation)."""
        folder = self.folder(session_id)
        lock = SessionLock(folder)
        try:
            session, _ = self._recover(session_id)
            indices = {t.trial_index for t in session.trials}
            discarded = {t.trial_index for t in session.trials if t.discarded}
            _check_discard(trial_index, reason, indices, discarded)
            record = {
                "type": "discard",
                "trial_index": trial_index,
                "reason": reason,
                "at": utc_now_iso(),
            }
            _append_once(folder / LOG_FILE, record)
        finally:
            lock.release()

    def _recover(self, session_id: str) -> tuple[LoadedSession, dict[str, Any]]:
        """With the lock held: set a torn tail and orphan samples aside (moved, never deleted)."""
        session = self.load(session_id, _holding_lock=True)
        folder = session.path
        recovered: dict[str, Any] = {}
        stamp = datetime.now(UTC).strftime("%Y%m%dT%H%M%S%fZ")
        if session.torn_tail or session.orphan_samples:
            try:
                (folder / RECOVERED_DIR).mkdir(exist_ok=True)
            except OSError as exc:
                raise storage_error("create", folder / RECOVERED_DIR, exc) from None
        if session.torn_tail:
            side = folder / RECOVERED_DIR / f"torn-{stamp}.jsonl.part"
            write_file_durably(side, session.torn_tail)
            log = folder / LOG_FILE
            try:
                fd = os.open(log, os.O_WRONLY)
                try:
                    os.ftruncate(fd, os.fstat(fd).st_size - len(session.torn_tail))
                    os.fsync(fd)
                finally:
                    os.close(fd)
            except OSError as exc:
                raise storage_error("trim", log, exc) from None
            recovered["torn_file"] = f"{RECOVERED_DIR}/{side.name}"
        moved = []
        for name in session.orphan_samples:
            src = folder / name
            dst = folder / RECOVERED_DIR / f"{stamp}-{src.name.lstrip('.')}"
            try:
                os.rename(src, dst)
            except OSError as exc:
                raise storage_error("move aside", src, exc) from None
            moved.append(f"{RECOVERED_DIR}/{dst.name}")
        if moved:
            fsync_dir(folder / SAMPLES_DIR)
            fsync_dir(folder / RECOVERED_DIR)
            recovered["orphan_samples"] = moved
        if recovered:
            session = self.load(session_id, _holding_lock=True)
        return session, recovered


def _summarise(session: LoadedSession, raw: list[list[Any]]) -> SessionSummary:
    """`session.summary()` computed from raw rows: no TrialRecords, so long logs list fast."""
    index, outcome, discarded = TrialColumn.TRIAL_INDEX, TrialColumn.OUTCOME, TrialColumn.DISCARDED
    stand_in = [_SummaryRow(row[index], row[outcome], row[discarded]) for row in raw]
    return replace(session, trials=tuple(stand_in)).summary()  # type: ignore[arg-type]


def _unreadable_summary(folder: Path, exc: Exception) -> SessionSummary:
    session = LoadedSession(
        session_id=folder.name,
        path=folder,
        meta=None,
        trials=(),
        is_open=False,
        is_active=False,
        problems=(f"the session cannot be read: {exc}",),
        warnings=(),
    )
    return session.summary()


class _SummaryRow(NamedTuple):
    trial_index: int
    outcome: str
    discarded: bool


def _append_once(path: Path, record: dict[str, Any]) -> None:
    """Append one record to a log without a live writer (closing or discarding after a crash)."""
    try:
        with open(path, "rb") as fh:
            is_checked = is_checked_log(fh.readline(65536))
    except OSError as exc:
        raise storage_error("read", path, exc) from None
    append_durably(path, encode_log_line(record, checked=is_checked))


def _meta_bytes(meta: SessionMeta) -> bytes:
    return (json.dumps(meta.to_json(), indent=2, allow_nan=False) + "\n").encode()


def _read_meta(folder: Path, problems: list[str]) -> SessionMeta | None:
    path = folder / META_FILE
    try:
        data = json.loads(path.read_bytes())
    except FileNotFoundError:
        problems.append(f"{META_FILE} is missing")
        return None
    except OSError as exc:
        problems.append(f"{META_FILE} cannot be read: {exc.strerror or exc}")
        return None
    except (ValueError, RecursionError) as exc:  # RecursionError: absurdly nested brackets
        problems.append(f"{META_FILE} is not valid JSON: {exc}")
        return None
    try:
        return SessionMeta.from_json(data)
    except StorageError as exc:
        problems.append(str(exc))
        return None


def _orphan_samples(folder: Path, trials: list[list[Any]], is_active: bool) -> list[str]:
    try:
        names = sorted(os.listdir(folder / SAMPLES_DIR))
    except OSError:
        return []
    if not names:
        return []
    referenced = {t[TrialColumn.SAMPLES_FILE] for t in trials}
    next_index = (trials[-1][TrialColumn.TRIAL_INDEX] + 1) if trials else 1
    orphans = []
    for name in names:
        rel = f"{SAMPLES_DIR}/{name}"
        if rel in referenced:
            continue
        match = _SAMPLES_RE.match(name)
        if is_active and (match is None or int(match.group(1)) >= next_index):
            continue  # the live writer's samples for the coming trial, or its temp file
        orphans.append(rel)
    return orphans
