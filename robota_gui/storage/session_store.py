"""Sessions on disk: `SessionStore` (create, list, load, recover) and `SessionWriter`.

The trial log is append-only JSON lines; one fsynced append is the commit point of a trial.
See docs/data-format.md for the files and their fields.
"""

from __future__ import annotations

import errno
import gc
import io
import json
import math
import os
import re
import threading
import uuid
from collections.abc import Mapping
from dataclasses import replace
from datetime import UTC, datetime
from pathlib import Path
from typing import Any, NamedTuple

from robota_gui.storage.records import (
    LOG_TRIAL_COLUMNS,
    OUTCOME_SOURCES,
    OUTCOMES,
    REQUIRED_TRIAL_FIELDS,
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
    utc_now_iso,
)

try:  # POSIX: a lock file tells a live writer apart from a crashed one.
    import fcntl
except ImportError:  # pragma: no cover - Windows: no cross-process writer detection
    fcntl = None  # type: ignore[assignment]

META_FILE = "session.json"
LOG_FILE = "trials.jsonl"
SAMPLES_DIR = "samples"
RECOVERED_DIR = "recovered"
LOCK_FILE = ".lock"
_KNOWN_ENTRIES = {META_FILE, LOG_FILE, SAMPLES_DIR, RECOVERED_DIR, LOCK_FILE}
_SAMPLES_RE = re.compile(r"^trial_(\d+)\.npz$")
_DISK_FULL_ERRNOS = {errno.ENOSPC, errno.EFBIG, getattr(errno, "EDQUOT", errno.ENOSPC)}
_PACKAGE_DIR = Path(__file__).resolve().parent.parent


def samples_name(trial_index: int) -> str:
    """Samples file of a trial, relative to the session folder."""
    return f"{SAMPLES_DIR}/trial_{trial_index:06d}.npz"


def _storage_error(verb: str, path: Path, exc: OSError) -> StorageError:
    if exc.errno in _DISK_FULL_ERRNOS:
        return StorageError(
            f"disk full: could not {verb} {path}; free some space (trials saved before are intact)"
        )
    return StorageError(f"could not {verb} {path}: {exc.strerror or exc}")


def _fsync_dir(path: Path) -> None:
    # A rename or a new file is durable only once its directory entry is on disk.
    if os.name != "posix":  # pragma: no cover
        return
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _sync_data(fd: int) -> None:
    if hasattr(fcntl, "F_FULLFSYNC"):  # macOS: plain fsync does not flush the drive cache
        try:
            fcntl.fcntl(fd, fcntl.F_FULLFSYNC)
            return
        except OSError:
            pass
    if hasattr(os, "fdatasync"):
        os.fdatasync(fd)  # the file size is flushed too, which is all an append needs
    else:  # pragma: no cover
        os.fsync(fd)


def _write_all(fd: int, data: bytes) -> None:
    view = memoryview(data)
    while view:
        n = os.write(fd, view)
        view = view[n:]


def _write_file_durably(path: Path, data: bytes) -> None:
    """Write a new file via a temporary name + fsync + rename, so it is whole or absent."""
    tmp = path.with_name(f".{path.name}.{uuid.uuid4().hex[:8]}.tmp")
    try:
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)
        try:
            _write_all(fd, data)
            _sync_data(fd)
        finally:
            os.close(fd)
        os.replace(tmp, path)
        _fsync_dir(path.parent)
    except OSError as exc:
        tmp.unlink(missing_ok=True)
        raise _storage_error("write", path, exc) from None


class _SessionLock:
    """An exclusive flock on the session's .lock file, held by the one live writer."""

    def __init__(self, folder: Path) -> None:
        self._fd: int | None = None
        if fcntl is None:  # pragma: no cover
            return
        try:
            fd = os.open(folder / LOCK_FILE, os.O_RDWR | os.O_CREAT, 0o644)
        except OSError as exc:
            raise _storage_error("open the lock of", folder, exc) from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            os.close(fd)
            raise StorageError(
                f"session {folder.name} is being written by another window or process; "
                "finish or close it there first"
            ) from None
        self._fd = fd

    def release(self) -> None:
        if self._fd is not None:
            os.close(self._fd)  # closing the descriptor drops the flock
            self._fd = None


def _is_locked(folder: Path) -> bool:
    if fcntl is None:  # pragma: no cover
        return False
    try:
        fd = os.open(folder / LOCK_FILE, os.O_RDONLY)
    except OSError:
        return False
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        return True
    finally:
        os.close(fd)
    return False


_RECORD_TYPES = frozenset((dict, list))  # a list is a trial row, an object any other record


def parse_log(data: bytes) -> tuple[list[Any], list[str], bytes, int]:
    """Split raw log bytes into records, problems, the unfinished tail and the good length.

    Only a last line without its newline counts as torn: every append ends in a newline, so
    anything after the last one was never committed.
    """
    good_len = data.rfind(b"\n") + 1
    tail = data[good_len:]
    body = data[:good_len]
    if not body:
        return [], [], tail, good_len
    try:
        # One parse of the whole log, its newlines turned into the commas of one JSON array,
        # is several times faster than a parse per line. A line that is empty, broken or holds
        # two values fails or changes the count; the parse line by line below says which.
        records = json.loads(b"[" + body[:-1].replace(b"\n", b",") + b"]")
        if len(records) == body.count(b"\n") and set(map(type, records)) <= _RECORD_TYPES:
            return records, [], tail, good_len
    except ValueError:
        pass
    lines = body.split(b"\n")
    lines.pop()  # the empty string after the final newline
    records, problems = [], []
    for number, line in enumerate(lines, 1):
        try:
            record = json.loads(line)
        except ValueError:
            record = None
        if type(record) not in _RECORD_TYPES:
            problems.append(
                f"{LOG_FILE} line {number} is not a valid record and was skipped: {line[:60]!r}"
            )
            continue
        records.append(record)
    return records, problems, tail, good_len


_OUTCOME_SET = frozenset(OUTCOMES)
_SOURCE_SET = frozenset(OUTCOME_SOURCES)
_NUMBER_TYPES = frozenset((int, float))  # exact types: a JSON true is not a speed


_NOT_DISCARDED = (False, "")
_TRIAL_DEFAULTS: dict[str, Any] = {"fitness": None, "reason": "", "samples_file": "", "extra": {}}
_N_LOG_COLUMNS = len(LOG_TRIAL_COLUMNS)


def _row_from_mapping(rec: dict[str, Any], number: int, problems: list[str]) -> list[Any] | None:
    """A trial given as an object (hand-made files, other column orders) as a standard row."""
    missing = [k for k in REQUIRED_TRIAL_FIELDS if k not in rec]
    if missing:
        problems.append(f"trial record #{number} lacks required field(s) {', '.join(missing)}")
        return None
    return [rec[c] if c in rec else _TRIAL_DEFAULTS[c] for c in LOG_TRIAL_COLUMNS]


def scan_records(
    records: list[Any],
) -> tuple[list[list[Any]], list[str], bool, str | None]:
    """Check log records; return the trial rows, problems, is_open and closed_at.

    Each returned row holds the values of `TrialRecord._fields` in order (the 14 logged
    columns, then `discarded` and `discard_reason` from the discard annotations). Hot path for
    100 000-trial logs: a cheap combined test per row, the wordy check only when that fails.
    """
    trials: list[list[Any]] = []
    problems: list[str] = []
    discards: dict[Any, str] = {}
    is_open, closed_at = True, None
    columns: tuple[str, ...] = LOG_TRIAL_COLUMNS
    expected = 1
    seen_uids: set[Any] = set()
    isfinite = math.isfinite
    numbers = _NUMBER_TYPES
    for number, rec in enumerate(records, 1):
        if type(rec) is list:
            if columns is LOG_TRIAL_COLUMNS:
                if len(rec) != _N_LOG_COLUMNS:
                    problems.append(
                        f"trial row #{number} has {len(rec)} values, expected {_N_LOG_COLUMNS}"
                    )
                    continue
                row = rec
            else:
                if len(rec) != len(columns):
                    problems.append(
                        f"trial row #{number} has {len(rec)} values, expected {len(columns)}"
                    )
                    continue
                row = _row_from_mapping(dict(zip(columns, rec, strict=True)), number, problems)
                if row is None:
                    continue
        elif type(rec) is dict:
            kind = rec.get("type")
            if kind == "trial":
                row = _row_from_mapping(rec, number, problems)
                if row is None:
                    continue
            elif kind == "discard":
                discards[rec.get("trial_index")] = str(rec.get("reason", ""))
                continue
            elif kind == "close":
                is_open, closed_at = False, rec.get("at")
                continue
            elif kind == "resume":
                is_open, closed_at = True, None
                continue
            elif kind == "header":
                declared = rec.get("trial_columns")
                version = rec.get("schema_version")
                if isinstance(version, int) and version > SCHEMA_VERSION:
                    problems.append(
                        f"{LOG_FILE} has schema version {version}; this program reads up to "
                        f"{SCHEMA_VERSION} (update robota-gui)"
                    )
                if not isinstance(declared, list) or not set(REQUIRED_TRIAL_FIELDS) <= set(
                    declared
                ):
                    problems.append(f"log header #{number} does not name the trial columns")
                elif tuple(declared) != LOG_TRIAL_COLUMNS:
                    columns = tuple(declared)
                continue
            else:
                problems.append(f"log record #{number} has unknown type {kind!r}")
                continue
        else:
            problems.append(f"log record #{number} is neither a row nor an object")
            continue
        (
            index,
            uid,
            started,
            ended,
            speed,
            delay_ms,
            theta1_deg,
            theta2_deg,
            outcome,
            source,
            fitness,
            reason,
            samples,
            extra,
        ) = row
        try:
            is_valid = (
                type(speed) in numbers
                and type(delay_ms) in numbers
                and type(theta1_deg) in numbers
                and type(theta2_deg) in numbers
                and isfinite(speed)
                and isfinite(delay_ms)
                and isfinite(theta1_deg)
                and isfinite(theta2_deg)
                and (fitness is None or (type(fitness) in numbers and isfinite(fitness)))
                and outcome in _OUTCOME_SET
                and source in _SOURCE_SET
                and (source != "none" or outcome == "aborted")
                and type(reason) is str
                and (outcome != "aborted" or bool(reason))
                and type(started) is str
                and type(ended) is str
                and type(uid) is str
                and type(samples) is str
                and type(extra) is dict
            )
        except TypeError:
            is_valid = False
        if not is_valid:
            bad = check_trial_fields(
                speed=speed,
                delay_ms=delay_ms,
                theta1_deg=theta1_deg,
                theta2_deg=theta2_deg,
                outcome=outcome,
                outcome_source=source,
                fitness=fitness,
                reason=reason,
            )
            for name, value in (
                ("trial_uid", uid),
                ("started_at", started),
                ("ended_at", ended),
                ("samples_file", samples),
            ):
                if type(value) is not str:
                    bad.append(f"{name} must be text")
            if type(extra) is not dict:
                bad.append("extra must be a JSON object")
            problems.append(f"trial {index!r}: {'; '.join(bad) or 'invalid values'}")
            continue
        if type(index) is not int or index != expected:
            problems.append(
                f"trial index {index!r} where {expected} was expected (indices must be "
                "contiguous from 1)"
            )
            if type(index) is not int:
                continue
        expected = index + 1
        if uid in seen_uids:
            problems.append(f"trial {index}: duplicate trial_uid {uid}")
        seen_uids.add(uid)
        row += _NOT_DISCARDED  # discarded, discard_reason (set below from the discards)
        trials.append(row)
    if discards:
        by_index = {t[0]: t for t in trials}
        for index, reason in discards.items():
            if index not in by_index:
                problems.append(f"a discard names trial {index!r}, which does not exist")
                continue
            by_index[index][14] = True
            by_index[index][15] = reason
    return trials, problems, is_open, closed_at


_to_trial = TrialRecord._make


class SessionWriter:
    """The one live writer of a session; from `SessionStore.create` or `SessionStore.resume`.

    Call `write_samples(next_trial_index, ...)` (optional) and then `append_trial(...)` when a
    trial ends; `append_trial` returning is the commit point. Thread-safe; holds the session
    lock until `close()` or `release()`.
    """

    def __init__(
        self, folder: Path, meta: SessionMeta, trials: list[TrialRecord], lock: _SessionLock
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
            self._fd: int | None = os.open(log, os.O_WRONLY | os.O_APPEND)
            self._size = os.fstat(self._fd).st_size
        except OSError as exc:
            lock.release()
            raise _storage_error("open", log, exc) from None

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
            _write_file_durably(self._folder / name, buffer.getvalue())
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
            row = [
                index,
                uuid.uuid4().hex,
                started,
                ended,
                float(speed),
                float(delay_ms),
                float(theta1_deg),
                float(theta2_deg),
                outcome,
                outcome_source,
                None if fitness is None else float(fitness),
                reason,
                samples,
                extra_plain,
            ]  # in LOG_TRIAL_COLUMNS order
            self._append(row)
            self._next_index = index + 1
            self._indices.add(index)
            self._pending_samples = None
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
        line = (json.dumps(record, separators=(",", ":"), allow_nan=False) + "\n").encode()
        log = self._folder / LOG_FILE
        try:
            _write_all(self._fd, line)
        except OSError as exc:
            # A short write (e.g. at a file-size limit) leaves a partial line: cut it off so the
            # log again ends at the last committed record.
            try:
                os.ftruncate(self._fd, self._size)
            except OSError:
                self._is_broken = True
            raise _storage_error("append to", log, exc) from None
        try:
            _sync_data(self._fd)
        except OSError as exc:
            # After a failed fsync the kernel may have dropped the data; do not pretend.
            self._is_broken = True
            raise _storage_error("sync", log, exc) from None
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
            raise _storage_error("create", self.root, exc) from None
        # Build the folder under a hidden name and rename it into place, so a session folder
        # never exists without its metadata.
        tmp = self.root / f".creating-{meta.session_id}-{uuid.uuid4().hex[:8]}"
        try:
            tmp.mkdir()
            (tmp / SAMPLES_DIR).mkdir()
            _write_file_durably(tmp / META_FILE, _meta_bytes(meta))
            _write_file_durably(tmp / LOG_FILE, _log_header_bytes())
            _fsync_dir(tmp)
            os.rename(tmp, target)
            _fsync_dir(self.root)
        except OSError as exc:
            _remove_tree(tmp)
            if target.exists():
                raise StorageError(
                    f"session {meta.session_id} already exists; choose another id"
                ) from None
            raise _storage_error("create", target, exc) from None
        except StorageError:
            _remove_tree(tmp)
            raise
        return SessionWriter(target, meta, [], _SessionLock(target))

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
        """Summaries of all sessions, oldest first; broken sessions are listed with problems."""
        summaries = [_summarise(*self.read_raw(sid)) for sid in self.session_ids()]
        summaries.sort(key=lambda s: (s.created_at, s.session_id))
        return summaries

    def unclosed(self) -> list[SessionSummary]:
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
    ) -> tuple[LoadedSession, list[list[Any]]]:
        """Like `load` but the trials come as checked rows of `TrialRecord._fields` values
        (for fast export and listing); the returned LoadedSession has no trials."""
        folder = self.folder(session_id)
        if not folder.is_dir():
            raise StorageError(f"there is no session {session_id} in {self.root}")
        # While recovering we hold the lock ourselves; nobody else can be appending.
        is_active = False if _holding_lock else _is_locked(folder)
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
        for entry in sorted(os.listdir(folder)):
            if entry == RECOVERED_DIR:
                torn_files = sorted(
                    f"{RECOVERED_DIR}/{n}"
                    for n in os.listdir(folder / RECOVERED_DIR)
                    if n.startswith("torn-")
                )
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
        lock = _SessionLock(folder)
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
            writer._append({"type": "resume", "at": utc_now_iso(), **recovered})
        except BaseException:
            writer.release()
            raise
        return writer

    def close_session(self, session_id: str) -> LoadedSession:
        """Recover and close a session left open (a crash); no-op for a closed one."""
        folder = self.folder(session_id)
        if not folder.is_dir():
            raise StorageError(f"there is no session {session_id} in {self.root}")
        lock = _SessionLock(folder)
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
        lock = _SessionLock(folder)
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
                raise _storage_error("create", folder / RECOVERED_DIR, exc) from None
        if session.torn_tail:
            side = folder / RECOVERED_DIR / f"torn-{stamp}.jsonl.part"
            _write_file_durably(side, session.torn_tail)
            log = folder / LOG_FILE
            try:
                fd = os.open(log, os.O_WRONLY)
                try:
                    os.ftruncate(fd, os.fstat(fd).st_size - len(session.torn_tail))
                    os.fsync(fd)
                finally:
                    os.close(fd)
            except OSError as exc:
                raise _storage_error("trim", log, exc) from None
            recovered["torn_file"] = f"{RECOVERED_DIR}/{side.name}"
        moved = []
        for name in session.orphan_samples:
            src = folder / name
            dst = folder / RECOVERED_DIR / f"{stamp}-{src.name.lstrip('.')}"
            try:
                os.rename(src, dst)
            except OSError as exc:
                raise _storage_error("move aside", src, exc) from None
            moved.append(f"{RECOVERED_DIR}/{dst.name}")
        if moved:
            _fsync_dir(folder / SAMPLES_DIR)
            _fsync_dir(folder / RECOVERED_DIR)
            recovered["orphan_samples"] = moved
        if recovered:
            session = self.load(session_id, _holding_lock=True)
        return session, recovered


def _summarise(session: LoadedSession, raw: list[list[Any]]) -> SessionSummary:
    """`session.summary()` computed from raw rows: no TrialRecords, so long logs list fast."""
    stand_in = [_SummaryRow(row[0], row[8], row[14]) for row in raw]
    return replace(session, trials=tuple(stand_in)).summary()  # type: ignore[arg-type]


class _SummaryRow(NamedTuple):
    trial_index: int
    outcome: str
    discarded: bool


def _append_once(log: Path, record: dict[str, Any]) -> None:
    line = (json.dumps(record, separators=(",", ":")) + "\n").encode()
    try:
        fd = os.open(log, os.O_WRONLY | os.O_APPEND)
        try:
            size = os.fstat(fd).st_size
            try:
                _write_all(fd, line)
            except OSError:
                os.ftruncate(fd, size)
                raise
            _sync_data(fd)
        finally:
            os.close(fd)
    except OSError as exc:
        raise _storage_error("append to", log, exc) from None


def _log_header_bytes() -> bytes:
    header = {
        "type": "header",
        "schema_version": SCHEMA_VERSION,
        "trial_columns": list(LOG_TRIAL_COLUMNS),
    }
    return (json.dumps(header, separators=(",", ":")) + "\n").encode()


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
    except ValueError as exc:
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
    referenced = {t[12] for t in trials}
    next_index = (trials[-1][0] + 1) if trials else 1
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


def _remove_tree(path: Path) -> None:
    """Remove a half-built, never-published session folder (our own temporary files only)."""
    if not path.exists():
        return
    for child in sorted(path.rglob("*"), reverse=True):
        if child.is_dir():
            child.rmdir()
        else:
            child.unlink()
    path.rmdir()
