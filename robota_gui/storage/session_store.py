"""Sessions on disk: `SessionStore` (create, list, load, recover) and `SessionWriter`.

The trial log is append-only JSON lines (format in `trial_log`); one fsynced append is the
commit point of a trial. See docs/data-format.md for the files and their fields.

Over 800 lines on purpose: the store, its writer and recovery share one set of invariants
(the commit point, the lock, what recovery may move), kept in one file so that they are
read together; the line format, durable writes, the index and the folder are apart.
"""

from __future__ import annotations

import builtins  # SessionStore.list shadows the type in the class's annotations
import functools
import gc
import io
import json
import logging
import operator
import os
import re
import stat
import threading
import time
import uuid
from collections.abc import Callable, Mapping
from dataclasses import replace
from datetime import UTC, datetime
from pathlib import Path
from typing import Any, NamedTuple

from robota_gui.storage.durable_files import (
    LOCK_FILE,
    SessionLock,
    fsync_dir,
    is_locked,
    storage_error,
    sync_data,
    write_all,
)
from robota_gui.storage.records import (
    MAX_REASON_CHARS,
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
    clean_reason,
    format_utc,
    has_control_chars,
    is_clean_text,
    is_no_value,
    printable,
    utc_now_iso,
)
from robota_gui.storage.session_folder import (
    SessionFolder,
    dir_mode,
    is_group_readable,
    link_refused,
    make_private_dir,
    remove_tree,
    walk_names,
)
from robota_gui.storage.session_index import EntryKeeper, SessionIndex, fingerprint
from robota_gui.storage.trial_log import (
    LOG_FILE,
    TrialColumn,
    encode_log_line,
    is_checked_log,
    is_log_header,
    is_samples_path,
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
# What a crash inside `SessionFolder.write_durably` of a samples file leaves: its temporary file.
_SAMPLES_TMP_RE = re.compile(r"^\.trial_(\d{6})\.npz\.[0-9a-f]{8}\.tmp$")
#: Entries a session keeps as real files or folders; a link under one of these names is refused.
_NEVER_LINKS = (META_FILE, LOG_FILE, SAMPLES_DIR, RECOVERED_DIR, LOCK_FILE)
#: Problems listed per session at most; the rest are counted in one more line.
MAX_PROBLEMS_LISTED = 200
#: session.json holds a few kB; anything this big was not written by the store.
MAX_META_BYTES = 16 * 1024 * 1024
_PACKAGE_DIR = Path(__file__).resolve().parent.parent


_by_creation = operator.attrgetter("created_at", "session_id")  # the listing's order


@functools.lru_cache(maxsize=1 << 16)
def _is_session_id(name: str) -> bool:
    # Remembered: a listing of 10 000 sessions checks the same names each time.
    try:
        check_session_id(name)
    except StorageError:
        return False
    return True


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
        self,
        folder: SessionFolder,
        meta: SessionMeta,
        trials: list[TrialRecord],
        lock: SessionLock,
        keeper: EntryKeeper | None = None,
    ) -> None:
        # The writer owns `folder` (every write goes through it, never through a link) and
        # closes it with the lock.
        self._dir = folder
        self._folder = folder.path
        self._meta = meta
        self._lock = lock
        self._mutex = threading.Lock()
        self._next_index = (trials[-1].trial_index + 1) if trials else 1
        self._indices = {t.trial_index for t in trials}
        self._discarded = {t.trial_index for t in trials if t.discarded}
        self._pending_samples: str | None = None
        self._keeper = keeper  # the session's index entry, updated in each commit
        self._is_broken = False
        self._fd: int | None = None
        try:
            # Appends follow the log's own schema, so a resumed schema 1 log stays readable.
            self._is_checked = is_checked_log(folder.read_line(LOG_FILE))
            self._fd = folder.open(LOG_FILE, os.O_WRONLY | os.O_APPEND)
            self._size = os.fstat(self._fd).st_size
        except BaseException:
            if self._fd is not None:
                os.close(self._fd)
            lock.release()
            folder.close()
            raise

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
            clean: dict[str, Any] = {}
            for name, value in arrays.items():
                array = np.asarray(value)
                if array.dtype.kind not in "biuf":
                    raise StorageError(f"samples {name!r} must be numeric, not {array.dtype}")
                clean[name] = array
            buffer = io.BytesIO()
            np.savez(buffer, **clean)
            name = samples_name(trial_index)
            # Never over a file this writer did not write: it belongs to someone (a crash
            # leaves one there only when recovery could not show it to be torn).
            if name != self._pending_samples and self._dir.lstat(name) is not None:
                raise StorageError(
                    f"{self._folder / name} already exists and is no saved trial's; move it "
                    "out of the session (or close and resume the session) to record samples"
                )
            if self._keeper is not None:
                self._keeper.before_samples()
            self._dir.write_durably(name, buffer.getvalue())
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
        if isinstance(reason, str):
            cleaned = clean_reason(reason)
            if cleaned != reason:
                log.warning(
                    "the reason of trial %d was cut or had control characters replaced: %s",
                    self._next_index,
                    printable(reason, 120),
                )
                reason = cleaned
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
            if self._keeper is not None:
                self._keeper.trial_added(index, outcome)
                self._keep_index()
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
            if self._keeper is not None:
                self._keeper.trial_discarded(trial_index)
                self._keep_index()

    def close(self) -> None:
        """Mark the session closed (an appended record) and release it. Idempotent."""
        with self._mutex:
            if self._fd is None:
                return
            if not self._is_broken:
                self._append({"type": "close", "at": utc_now_iso()})
                if self._keeper is not None:
                    self._keeper.closed()
                    self._keep_index()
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
        self._dir.close()

    def _keep_index(self) -> None:
        """Update the index entry after a commit; never fails the commit (the log is the
        truth, and a stale entry is rebuilt from it)."""
        assert self._keeper is not None
        try:
            self._keeper.commit(self._size)
        except Exception:  # the trial is saved; only listing speed is at stake
            log.exception("the index entry of session %s was not updated", self.session_id)
            self._keeper = None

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
    if len(reason) > MAX_REASON_CHARS or has_control_chars(reason, is_multiline=True):
        raise StorageError(
            f"a discard reason is text of at most {MAX_REASON_CHARS} characters, without "
            "control characters"
        )


class SessionStore:
    """All sessions under one root folder (one sub-folder per session)."""

    def __init__(self, root: str | Path) -> None:
        self.root = Path(root).expanduser().resolve()
        if self.root == _PACKAGE_DIR or _PACKAGE_DIR in self.root.parents:
            raise StorageError(f"the sessions folder must not be inside the program: {self.root}")
        if self.root.exists() and not self.root.is_dir():
            raise StorageError(f"the sessions folder {self.root} is a file, not a folder")
        self._index = SessionIndex(self.root)

    def folder(self, session_id: str) -> Path:
        """The folder of a session id; refuses ids that could point outside the root."""
        check_session_id(session_id)
        path = self.root / session_id
        if path.parent != self.root:  # belt and braces: the id check already forbids this
            raise StorageError(f"session id {session_id!r} points outside the sessions folder")
        return path

    def exists(self, session_id: str) -> bool:
        """True when something holds the session's name (a link too: it is refused later)."""
        return os.path.lexists(self.folder(session_id))

    def _open(self, session_id: str) -> SessionFolder:
        """The session's folder opened for writing; refused when it is a link or holds one
        where the session keeps a real file or folder (before anything else is looked at)."""
        folder = self.folder(session_id)
        if not os.path.lexists(folder):
            raise StorageError(f"there is no session {session_id} in {self.root}")
        sf = SessionFolder(folder)
        links: list[str] = []
        _planted_links(sf, links)
        if links:
            sf.close()
            raise StorageError(links[0])
        return sf

    def create(self, meta: SessionMeta) -> SessionWriter:
        """Start a new session; refuses an id that exists. Returns its writer."""
        meta = meta.validated()
        target = self.folder(meta.session_id)
        if os.path.lexists(target):
            raise StorageError(f"session {meta.session_id} already exists; choose another id")
        try:
            make_private_dir(self.root, parents=True)
        except OSError as exc:
            raise storage_error("create", self.root, exc) from None
        _warn_if_open_to_others(self.root)
        # Build the folder under a hidden name and rename it into place, so a session folder
        # never exists without its metadata.
        tmp = self.root / f"{CREATING_PREFIX}{meta.session_id}-{uuid.uuid4().hex[:8]}"
        try:
            os.mkdir(tmp, dir_mode())
            with SessionFolder(tmp) as building:
                building.mkdir(SAMPLES_DIR)
                building.write_durably(META_FILE, _meta_bytes(meta))
                building.write_durably(LOG_FILE, log_header_bytes())
                building.fsync_dir()
            os.rename(tmp, target)
            fsync_dir(self.root)
        except OSError as exc:
            _remove_quietly(tmp)
            if os.path.lexists(target):
                raise StorageError(
                    f"session {meta.session_id} already exists; choose another id"
                ) from None
            raise storage_error("create", target, exc) from None
        except StorageError:
            _remove_quietly(tmp)
            raise
        folder = SessionFolder(target)
        try:
            lock = SessionLock(folder)
        except BaseException:
            folder.close()
            raise
        empty = LoadedSession(meta.session_id, target, meta, (), True, False, (), ())
        keeper = EntryKeeper(self._index, target, empty.summary(), {})
        writer = SessionWriter(folder, meta, [], lock, keeper)
        writer._keep_index()
        return writer

    def session_ids(self) -> list[str]:
        """Ids of the session folders under the root, sorted; a link with a session's name is
        one too (it is listed with its problem, never read or written)."""
        if not self.root.is_dir():
            return []
        ids = []
        for entry in os.scandir(self.root):
            if entry.name.startswith("."):
                continue
            if not (entry.is_symlink() or entry.is_dir(follow_symlinks=False)):
                continue
            if _is_session_id(entry.name):
                ids.append(entry.name)
        return sorted(ids)

    def list(self) -> list[SessionSummary]:
        """Summaries of all sessions, oldest first; broken sessions are listed with problems.

        One session that cannot be read at all is a row with its problem, never a failed list.
        Read from the session index (`session_index`): only a session whose files changed
        since its entry was written is read from its log (and its entry rewritten).
        """
        summaries = self._index.summaries(
            self.session_ids(), self._summary_from_log, self._is_active
        )
        summaries.sort(key=_by_creation)
        return summaries

    def _list_from_logs(self) -> builtins.list[SessionSummary]:
        """`list` as it was before the index: every log parsed (benchmarks and tests compare)."""
        summaries = [self._summary_from_log(sid)[0] for sid in self.session_ids()]
        summaries.sort(key=_by_creation)
        return summaries

    def _summary_from_log(self, session_id: str) -> tuple[SessionSummary, bool]:
        """(the summary read from the log, whether it may be kept in the index)."""
        try:
            return _summarise(*self.read_raw(session_id)), True
        except (StorageError, OSError) as exc:
            log.warning("session %s cannot be listed: %s", session_id, exc)
            return _unreadable_summary(self.folder(session_id), exc), False

    def _is_active(self, session_id: str) -> bool:
        try:
            with SessionFolder(self.folder(session_id)) as sf:
                return is_locked(sf)
        except StorageError:
            return False

    def _refresh_entry(self, session_id: str) -> None:
        """Rewrite a session's index entry from its log, with the lock held (after a close or
        a discard without a writer)."""
        fp = fingerprint(self.folder(session_id))
        session, raw = self.read_raw(session_id, _holding_lock=True)
        self._index.write_entry(session_id, _summarise(session, raw), fp)

    def remove_leftovers(self, *, min_age_s: float = 60.0) -> builtins.list[str]:
        """Delete the hidden half-built folders a crash during `create` left behind.

        They never held a trial (a session is published by renaming its finished folder), so
        nothing is lost. Only folders older than `min_age_s` are touched: a younger one may be
        another process's `create` at work. Returns the names removed; a folder holding files
        `create` never writes (or a link) is left alone and logged.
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
                names = walk_names(path)
                if any(n not in _CREATED_ENTRIES and not n.endswith(".tmp") for n in names):
                    log.warning("left %s in place: it holds files a session never has", path)
                    continue
                if any(os.path.islink(p) for p in _all_paths(path)):
                    log.warning("left %s in place: it holds a link, which create never makes", path)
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
        if not os.path.lexists(folder):
            raise StorageError(f"there is no session {session_id} in {self.root}")
        try:
            opened = SessionFolder(folder)
        except StorageError as exc:
            if not os.path.islink(folder):
                raise
            # A session folder that is a link (to a folder anywhere) is never read or written.
            return _unreadable_session(folder, str(exc)), []
        with opened as sf:
            return self._read_raw(session_id, sf, _holding_lock)

    def _read_raw(
        self, session_id: str, sf: SessionFolder, _holding_lock: bool
    ) -> tuple[LoadedSession, builtins.list[builtins.list[Any]]]:
        folder = sf.path
        problems: list[str] = []
        warnings: list[str] = []
        links = _planted_links(sf, problems)
        # While recovering we hold the lock ourselves; nobody else can be appending.
        is_active = False if _holding_lock else is_locked(sf)
        meta = None if META_FILE in links else _read_meta(sf, problems)
        if meta is not None and meta.session_id != session_id:
            warnings.append(
                f"session.json names session {meta.session_id!r} but the folder is "
                f"{session_id!r} (renamed or copied?); the folder name is used"
            )
            meta = replace(meta, session_id=session_id)
        data = b"" if LOG_FILE in links else _read_log(sf, problems)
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
        if len(problems) > MAX_PROBLEMS_LISTED:  # a log of 100 000 bad rows: say it, briefly
            n_more = len(problems) - MAX_PROBLEMS_LISTED
            problems[MAX_PROBLEMS_LISTED:] = [f"... and {n_more} more problems like these"]
        if is_active:
            tail = b""  # a live writer may be in the middle of an append
        elif tail:
            warnings.append(
                f"the last line of {LOG_FILE} was cut off ({len(tail)} bytes, a crash during "
                "a save); it is not loaded; resume or close the session to set it aside"
            )
        orphans: list[str] = []
        if SAMPLES_DIR not in links:
            orphans, strays = _orphan_samples(sf, raw, is_active, is_sound=not problems)
            if orphans:
                warnings.append(
                    f"{len(orphans)} samples file(s) have no saved trial row (a crash between "
                    f"samples and row): {', '.join(orphans)}"
                )
            if strays:
                warnings.append(
                    f"{len(strays)} samples file(s) are named by no saved trial row and were "
                    f"not left by a crash of the writer; left in place: {', '.join(strays[:5])}"
                    + (" ..." if len(strays) > 5 else "")
                )
        torn_files: list[str] = []
        try:
            entries = sorted(os.listdir(folder))
        except OSError as exc:
            problems.append(f"the session folder cannot be read: {exc.strerror or exc}")
            entries = []
        for entry in entries:
            if entry == RECOVERED_DIR:
                if RECOVERED_DIR in links:
                    continue
                try:
                    torn_files = sorted(
                        f"{RECOVERED_DIR}/{n}"
                        for n in sf.listdir(RECOVERED_DIR)
                        if n.startswith("torn-")
                    )
                except StorageError as exc:
                    warnings.append(f"{RECOVERED_DIR}/ cannot be read: {exc}")
            elif entry not in _KNOWN_ENTRIES and not entry.startswith("."):
                warnings.append(f"unexpected file {entry!r:.80} in the session folder (ignored)")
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
        """The sample arrays of one committed trial (name -> numpy array); {} if none.
        Only a plain file in the session's samples/ folder is read (never ../, an absolute
        path or a link)."""
        import numpy as np

        session = self.load(session_id)
        for trial in session.trials:
            if trial.trial_index == trial_index:
                if not trial.samples_file:
                    return {}
                name = trial.samples_file
                if not is_samples_path(name):
                    raise StorageError(
                        f"samples of trial {trial_index}: {name!r:.80} is not a file of the "
                        f"session's {SAMPLES_DIR}/ folder; refused"
                    )
                with SessionFolder(session.path) as sf:
                    fd = sf.open(name, os.O_RDONLY, verb="read")
                try:
                    with os.fdopen(fd, "rb") as fh, np.load(fh, allow_pickle=False) as npz:
                        return {k: npz[k] for k in npz.files}
                except (OSError, ValueError, AttributeError, TypeError) as exc:
                    # AttributeError/TypeError: a plain .npy under an .npz name (no archive)
                    raise StorageError(
                        f"samples of trial {trial_index} unreadable: {exc}"
                    ) from None
        raise StorageError(f"session {session_id} has no trial {trial_index}")

    def resume(self, session_id: str) -> SessionWriter:
        """Reopen a session to add trials: recover it first, continue indices without gaps."""
        sf = self._open(session_id)
        try:
            lock = SessionLock(sf)
        except BaseException:
            sf.close()
            raise
        try:
            session = self.load(session_id, _holding_lock=True)
            if session.meta is None:
                raise StorageError(
                    f"session {session_id} cannot be resumed: "
                    + "; ".join(session.problems or ("its metadata is unreadable",))
                )
            recovery = _Recovery.run(session, sf)
        except BaseException:
            lock.release()
            sf.close()
            raise
        try:
            if recovery.keys:
                session = self.load(session_id, _holding_lock=True)
            if session.meta is None:  # recovery cannot lose it, but say so if it did
                raise StorageError(f"session {session_id} lost its metadata in recovery")
            keeper = EntryKeeper(
                self._index,
                session.path,
                replace(session.summary(), is_open=True),
                {t.trial_index: t.outcome for t in session.trials},
            )
            writer = SessionWriter(sf, session.meta, builtins.list(session.trials), lock, keeper)
        except BaseException:
            recovery.undo()
            lock.release()
            sf.close()
            raise
        try:
            # The resume line says which schema writes the rows after it: an older log goes on
            # with rows that hold null for a value that does not exist.
            writer._append(
                {
                    "type": "resume",
                    "at": utc_now_iso(),
                    "schema_version": SCHEMA_VERSION,
                    **recovery.keys,
                }
            )
        except BaseException:
            recovery.undo()
            writer.release()
            raise
        writer._keep_index()
        return writer

    def close_session(self, session_id: str) -> LoadedSession:
        """Recover and close a session left open (a crash); no-op for a closed one (nothing is
        moved then). Nothing is moved either when the close fails."""
        with self._open(session_id) as sf:
            lock = SessionLock(sf)
            try:
                session = self.load(session_id, _holding_lock=True)
                if not session.is_open:
                    return session
                recovery = _Recovery.run(session, sf)
                try:
                    record = {"type": "close", "at": utc_now_iso(), **recovery.keys}
                    _append_once(sf, record)
                except BaseException:
                    recovery.undo()
                    raise
                self._refresh_entry(session_id)
                return self.load(session_id, _holding_lock=True)
            finally:
                lock.release()

    def discard(self, session_id: str, trial_index: int, reason: str) -> None:
        """Flag a trial of a session with no live writer as discarded (appended annotation)."""
        with self._open(session_id) as sf:
            lock = SessionLock(sf)
            try:
                session = self.load(session_id, _holding_lock=True)
                indices = {t.trial_index for t in session.trials}
                discarded = {t.trial_index for t in session.trials if t.discarded}
                _check_discard(trial_index, reason, indices, discarded)
                recovery = _Recovery.run(session, sf)
                record = {
                    "type": "discard",
                    "trial_index": trial_index,
                    "reason": reason,
                    "at": utc_now_iso(),
                }
                try:
                    _append_once(sf, record)
                except BaseException:
                    recovery.undo()
                    raise
                self._refresh_entry(session_id)
            finally:
                lock.release()


class _Recovery:
    """Setting aside what a crash left, with the lock held: a torn tail (copied to
    `recovered/`, then trimmed from the log) and the samples file of the trial that was being
    saved. Only what can be shown to be torn is touched: nothing at all when the log is not
    sound (missing, empty, a folder, a damaged header) or a link is in the way, and `undo()`
    puts everything back when the record that follows it cannot be written."""

    def __init__(self, sf: SessionFolder) -> None:
        self.sf = sf
        self.keys: dict[str, Any] = {}  # what the close/resume line records
        self._made_dir = False
        self._torn_copy = ""
        self._trimmed = b""
        self._moved: list[tuple[str, str]] = []

    @classmethod
    def run(cls, session: LoadedSession, sf: SessionFolder) -> _Recovery:
        """Check first, then set aside; raises StorageError (nothing changed) when the log
        cannot be trusted: no record may be appended to it then either."""
        recovery = cls(sf)
        why_not = _why_not_recoverable(session, sf)
        if why_not:
            raise StorageError(
                f"session {session.session_id} cannot be recovered: {why_not}; nothing was "
                "moved or changed (see docs/data-format.md, Crashes and recovery)"
            )
        if not session.torn_tail and not session.orphan_samples:
            return recovery
        try:
            recovery._do(session)
        except BaseException:
            recovery.undo()
            raise
        return recovery

    def _do(self, session: LoadedSession) -> None:
        sf = self.sf
        stamp = datetime.now(UTC).strftime("%Y%m%dT%H%M%S%fZ")
        if sf.lstat(RECOVERED_DIR) is None:
            sf.mkdir(RECOVERED_DIR)
            self._made_dir = True
        if session.torn_tail:
            side = f"{RECOVERED_DIR}/torn-{stamp}.jsonl.part"
            sf.write_durably(side, session.torn_tail, is_replacing=False)
            self._torn_copy = side
            size = sf.lstat(LOG_FILE).st_size  # type: ignore[union-attr]
            sf.truncate(LOG_FILE, size - len(session.torn_tail))
            self._trimmed = session.torn_tail
            self.keys["torn_file"] = side
        for src in session.orphan_samples:
            dst = f"{RECOVERED_DIR}/{stamp}-{src.rpartition('/')[2].lstrip('.')}"
            sf.move(src, dst)
            self._moved.append((src, dst))
        if self._moved:
            sf.fsync_dir(SAMPLES_DIR)
            sf.fsync_dir(RECOVERED_DIR)
            self.keys["orphan_samples"] = [dst for _, dst in self._moved]

    def undo(self) -> None:
        """Put back what was set aside (best effort; each step that fails is logged)."""
        sf = self.sf
        for src, dst in reversed(self._moved):
            try:
                sf.move(dst, src)
            except StorageError as exc:
                log.error("could not put %s back to %s: %s", dst, src, exc)
        self._moved.clear()
        if self._trimmed:
            try:
                sf.append(LOG_FILE, self._trimmed)
            except StorageError as exc:  # the tail is still whole in its recovered/ copy
                log.error("could not put the torn tail back on %s: %s", LOG_FILE, exc)
                self._torn_copy = ""
            self._trimmed = b""
        steps: list[Callable[[], None]] = []
        if self._torn_copy:
            steps.append(functools.partial(sf.unlink, self._torn_copy, missing_ok=True))
        if self._made_dir:
            steps.append(functools.partial(sf.rmdir, RECOVERED_DIR))
        for step in steps:
            try:
                step()
            except StorageError as exc:
                log.warning("recovery undone, but: %s", exc)
        self._torn_copy, self._made_dir = "", False
        self.keys = {}


def _why_not_recoverable(session: LoadedSession, sf: SessionFolder) -> str:
    """Why setting material aside could not be shown to be right, or "" when it can."""
    found = sf.lstat(LOG_FILE)
    if found is None:
        return f"{LOG_FILE} is missing"
    if stat.S_ISLNK(found.st_mode):
        return str(link_refused(sf.path / LOG_FILE))
    if not stat.S_ISREG(found.st_mode):
        return f"{LOG_FILE} is not a regular file"
    if not is_log_header(sf.read_line(LOG_FILE)):
        return f"{LOG_FILE} does not start with a sound header line (empty or damaged)"
    for name in (SAMPLES_DIR, RECOVERED_DIR):
        entry = sf.lstat(name)
        if entry is not None and not stat.S_ISDIR(entry.st_mode):
            if stat.S_ISLNK(entry.st_mode):
                return str(link_refused(sf.path / name))
            return f"{name} is not a folder"
    return ""


def _summarise(session: LoadedSession, raw: list[list[Any]]) -> SessionSummary:
    """`session.summary()` computed from raw rows: no TrialRecords, so long logs list fast."""
    index, outcome, discarded = TrialColumn.TRIAL_INDEX, TrialColumn.OUTCOME, TrialColumn.DISCARDED
    stand_in = [_SummaryRow(row[index], row[outcome], row[discarded]) for row in raw]
    return replace(session, trials=tuple(stand_in)).summary()  # type: ignore[arg-type]


def _unreadable_session(folder: Path, problem: str) -> LoadedSession:
    return LoadedSession(
        session_id=folder.name,
        path=folder,
        meta=None,
        trials=(),
        is_open=False,
        is_active=False,
        problems=(problem,),
        warnings=(),
    )


def _unreadable_summary(folder: Path, exc: Exception) -> SessionSummary:
    return _unreadable_session(folder, f"the session cannot be read: {exc}").summary()


class _SummaryRow(NamedTuple):
    trial_index: int
    outcome: str
    discarded: bool


def _planted_links(sf: SessionFolder, problems: list[str]) -> set[str]:
    """The entries a session keeps as real files or folders that are links (each a problem:
    nothing is read through them, and no write of the store goes through one)."""
    links = set()
    for name in _NEVER_LINKS:
        try:
            found = sf.lstat(name)
        except StorageError:
            continue
        if found is not None and stat.S_ISLNK(found.st_mode):
            links.add(name)
            problems.append(str(link_refused(sf.path / name)))
    return links


def _read_log(sf: SessionFolder, problems: list[str]) -> bytes:
    try:
        found = sf.lstat(LOG_FILE)
        if found is None:
            problems.append(f"{LOG_FILE} is missing")
            return b""
        if not stat.S_ISREG(found.st_mode):
            problems.append(f"{LOG_FILE} is not a regular file (a folder?)")
            return b""
        return sf.read(LOG_FILE)
    except StorageError as exc:
        problems.append(f"{LOG_FILE} cannot be read: {exc}")
        return b""


def _append_once(sf: SessionFolder, record: dict[str, Any]) -> None:
    """Append one record to a log without a live writer (closing or discarding after a crash)."""
    is_checked = is_checked_log(sf.read_line(LOG_FILE))
    sf.append(LOG_FILE, encode_log_line(record, checked=is_checked))


def _meta_bytes(meta: SessionMeta) -> bytes:
    return (json.dumps(meta.to_json(), indent=2, allow_nan=False) + "\n").encode()


def _read_meta(sf: SessionFolder, problems: list[str]) -> SessionMeta | None:
    try:
        found = sf.lstat(META_FILE)
        if found is None:
            problems.append(f"{META_FILE} is missing")
            return None
        if not stat.S_ISREG(found.st_mode):
            problems.append(f"{META_FILE} is not a regular file (a folder?)")
            return None
        text = sf.read(META_FILE, max_bytes=MAX_META_BYTES)
    except StorageError as exc:
        problems.append(f"{META_FILE} cannot be read: {exc}")
        return None
    try:
        data = json.loads(text)
    except (ValueError, RecursionError) as exc:  # RecursionError: absurdly nested brackets
        problems.append(f"{META_FILE} is not valid JSON: {exc}")
        return None
    try:
        return SessionMeta.from_json(data)
    except StorageError as exc:
        problems.append(str(exc))
        return None


def _orphan_samples(
    sf: SessionFolder, trials: list[list[Any]], is_active: bool, *, is_sound: bool
) -> tuple[list[str], list[str]]:
    """(the samples files a crash of the writer left, to be set aside; other files no row
    names, left in place). Only the coming trial's file and the writer's own temporary files
    are shown to be left by a crash: the writer saves samples for the next trial alone, just
    before its row. With problems in the log (`is_sound` false) nothing is shown so."""
    try:
        names = sorted(sf.listdir(SAMPLES_DIR))
    except StorageError:
        return [], []
    if not names:
        return [], []
    referenced = {t[TrialColumn.SAMPLES_FILE] for t in trials}
    next_index = (trials[-1][TrialColumn.TRIAL_INDEX] + 1) if trials else 1
    orphans, strays = [], []
    for name in names:
        rel = f"{SAMPLES_DIR}/{name}"
        if rel in referenced:
            continue
        match = _SAMPLES_RE.match(name) or _SAMPLES_TMP_RE.match(name)
        if is_active:
            if match is None or int(match.group(1)) >= next_index:
                continue  # the live writer's samples for the coming trial, or its temp file
            strays.append(rel)
        elif is_sound and match is not None and int(match.group(1)) == next_index:
            orphans.append(rel)
        else:
            strays.append(rel)
    return orphans, strays


_warned_roots: set[Path] = set()


def _warn_if_open_to_others(root: Path) -> None:
    """Say once when the sessions folder lets other accounts list it (an older folder, made
    before sessions were private): its session ids name the volunteers' codes."""
    if root in _warned_roots:
        return
    _warned_roots.add(root)
    try:
        mode = os.stat(root).st_mode
    except OSError:
        return
    allowed = 0o077 if not is_group_readable() else 0o007
    if mode & allowed:
        log.warning(
            "the sessions folder %s can be read by other accounts (mode %o); new sessions are "
            "private, but to hide the folder's list run: chmod go-rwx %s (docs/data-format.md)",
            root,
            stat.S_IMODE(mode),
            root,
        )


def _remove_quietly(path: Path) -> None:
    """Remove a half-built folder of `create` (ours alone, never published)."""
    try:
        remove_tree(path)
    except FileNotFoundError:
        pass
    except OSError as exc:
        log.warning("could not remove %s: %s", path, exc)


def _all_paths(path: Path) -> builtins.list[str]:
    out = []
    for dirpath, dirnames, filenames in os.walk(path, followlinks=False):
        out += [os.path.join(dirpath, n) for n in dirnames + filenames]
    return out
