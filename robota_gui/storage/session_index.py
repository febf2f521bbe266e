"""The session index: one summary per session, so listing never parses a trial log.

Each session has an entry `.index/<session_id>.json` under the sessions folder: its
`SessionSummary` (without `is_active`, which is probed at each listing) and the fingerprint
of the files it was computed from (`lstat` of the session folder, `trials.jsonl`,
`session.json` and `samples/`: inode, size, mtime and ctime in ns). The live writer rewrites
its entry after each trial's fsynced append, in the same commit; the listing trusts an entry
only while the fingerprint still matches the files, and otherwise rebuilds it from the log
(and writes it back). The log is the truth: an entry is a cache, never fsynced, and a missing,
stale, damaged (its CRC32 fails) or implausible one is rebuilt. Why a sidecar per session
rather than SQLite: docs/data-format.md, "The session index".

Entries live in the sessions folder's own `.index/` rather than in each session folder, so
refreshing one never changes a session folder (its mtime is part of the fingerprint) and
listing never writes into a session. `.index/` is reached with `SessionFolder`, so a planted
link there is refused like anywhere else, and it is private (0700, files 0600).
"""

from __future__ import annotations

import functools
import json
import logging
import os
import stat
import threading
import zlib
from collections.abc import Callable, Iterable
from dataclasses import fields, replace
from pathlib import Path
from typing import Any

from robota_gui.storage.records import (
    MAX_NAME_CHARS,
    MAX_UID_CHARS,
    SESSION_KINDS,
    SessionSummary,
    StorageError,
    has_control_chars,
    is_clean_text,
)
from robota_gui.storage.session_folder import SessionFolder, make_private_dir

log = logging.getLogger(__name__)

INDEX_DIR = ".index"
INDEX_VERSION = 1
#: Every entry of the last cold listing in one file; a session id never starts with a dot.
SNAPSHOT_NAME = ".listing.json"
#: A listing that had to read this many entries or logs writes the snapshot again.
SNAPSHOT_AFTER_READS = 50
#: What an entry's file may hold at most (a summary with MAX_PROBLEMS_LISTED long problems).
MAX_ENTRY_BYTES = 4 * 1024 * 1024
_MAX_MESSAGE_CHARS = 20_000
_MAX_MESSAGES = 1000
# The entries whose status a summary depends on (the session folder's own comes first): the
# folder's mtime changes when an entry is added, removed or replaced (a planted link, a stray
# file, recovered/), samples/'s when a samples file comes or goes; the log's and the
# metadata's with any write. ctime as well, since a tool can put an mtime back.
_WATCHED = ("trials.jsonl", "session.json", "samples")
_MISSING = (-1, -1, -1, -1, -1)

Fingerprint = tuple[int, ...]
_SUMMARY_FIELDS = tuple(f.name for f in fields(SessionSummary))
_STORED_FIELDS = tuple(f for f in _SUMMARY_FIELDS if f not in ("is_active", "hit_rate"))
_COUNTS = ("n_trials", "n_hits", "n_misses", "n_aborted", "n_discarded")


def fingerprint(folder: Path | str, *, is_full: bool = True) -> Fingerprint | None:
    """The status of what a session's summary is computed from, or None when the folder is not
    a plain folder (a link, gone): such a session is always read in full. Without `is_full`,
    all but samples/'s (the first QUICK_LEN values), for a closed session."""
    base = os.fspath(folder)
    lstat = os.lstat
    try:
        found = lstat(base)
    except OSError:
        return None
    if not stat.S_ISDIR(found.st_mode):
        return None
    out = [found.st_ino, found.st_mode, found.st_mtime_ns, found.st_ctime_ns]
    for name in _WATCHED if is_full else _WATCHED[:2]:
        try:
            s = lstat(f"{base}/{name}")
        except FileNotFoundError:
            out += _MISSING
            continue
        except OSError:
            return None
        out += (s.st_ino, s.st_mode, s.st_size, s.st_mtime_ns, s.st_ctime_ns)
    return tuple(out)


#: The values of a fingerprint that a closed session is checked by: its folder's, its log's
#: and its metadata's.
QUICK_LEN = 14


def _fp_part(fp: Fingerprint, name: str) -> Fingerprint:
    """The part of a fingerprint about one watched entry ("" for the session folder)."""
    if not name:
        return fp[:4]
    start = 4 + 5 * _WATCHED.index(name)
    return fp[start : start + 5]


def summary_from_counts(**values: Any) -> SessionSummary:
    """A SessionSummary from the stored fields (hit_rate follows from the counts)."""
    decided = values["n_hits"] + values["n_misses"]
    return SessionSummary(
        **values, hit_rate=(values["n_hits"] / decided) if decided else None, is_active=False
    )


def _stored(summary: SessionSummary, fp: Fingerprint) -> dict[str, Any]:
    stored = {name: getattr(summary, name) for name in _STORED_FIELDS}
    stored["problems"] = list(summary.problems)
    stored["warnings"] = list(summary.warnings)
    return {"fingerprint": list(fp), "summary": stored}


def _with_crc(top: dict[str, Any]) -> bytes:
    payload = json.dumps(top, ensure_ascii=False, separators=(",", ":")).encode()
    return b"%08x\n" % zlib.crc32(payload) + payload


def _checked_top(data: bytes) -> dict[str, Any]:
    head, sep, payload = data.partition(b"\n")
    if not sep or len(head) != 8 or head != b"%08x" % zlib.crc32(payload):
        raise StorageError("its CRC32 check fails")
    try:
        top = json.loads(payload)
    except (ValueError, RecursionError) as exc:
        raise StorageError(f"it is not valid JSON: {exc}") from None
    if not isinstance(top, dict) or top.get("index_version") != INDEX_VERSION:
        raise StorageError("it is of another index version")
    return top


def encode_entry(summary: SessionSummary, fp: Fingerprint) -> bytes:
    """An entry's bytes: a CRC32 line, then the JSON it checks."""
    return _with_crc({"index_version": INDEX_VERSION, **_stored(summary, fp)})


def decode_entry(data: bytes, session_id: str) -> tuple[SessionSummary, Fingerprint]:
    """The summary and fingerprint of an entry; StorageError when it is damaged or holds a
    value no listing of this program wrote (then the entry is rebuilt from the log)."""
    return _decode_stored(_checked_top(data), session_id)


def _decode_stored(top: Any, session_id: str) -> tuple[SessionSummary, Fingerprint]:
    if not isinstance(top, dict):
        raise StorageError("it is not an entry")
    fp, values = top.get("fingerprint"), top.get("summary")
    if not isinstance(fp, list) or set(map(type, fp)) != {int}:
        raise StorageError("its fingerprint is not a list of integers")
    if len(fp) != QUICK_LEN + 5:
        raise StorageError("its fingerprint is not of this index version")
    if not isinstance(values, dict) or set(values) != set(_STORED_FIELDS):
        raise StorageError("its summary does not have the summary's fields")
    problem = _check_values(values, session_id)
    if problem:
        raise StorageError(problem)
    values["problems"] = tuple(values["problems"])
    values["warnings"] = tuple(values["warnings"])
    return summary_from_counts(**values), tuple(fp)


def encode_snapshot(seen: dict[str, tuple[Fingerprint, SessionSummary]]) -> bytes:
    """Every entry a listing saw, in one file (a new process reads one file, not 10 000)."""
    entries = {sid: _stored(summary, fp) for sid, (fp, summary) in seen.items()}
    return _with_crc({"index_version": INDEX_VERSION, "entries": entries})


def decode_snapshot(data: bytes) -> dict[str, tuple[Fingerprint, SessionSummary]]:
    """The entries of a snapshot whose values hold (each checked as an entry is); a damaged
    snapshot gives StorageError, an implausible entry in it is left out."""
    entries = _checked_top(data).get("entries")
    if not isinstance(entries, dict):
        raise StorageError("it holds no entries")
    out = {}
    for sid, stored in entries.items():
        try:
            summary, fp = _decode_stored(stored, sid)
        except StorageError:
            continue  # that session's own entry, or its log, is read instead
        out[sid] = (fp, summary)
    return out


@functools.lru_cache(maxsize=4096)
def _is_short_line(text: str, limit: int) -> bool:
    # Remembered: 10 000 entries hold a few dozen subjects, operators and dates.
    return is_clean_text(text) and len(text) <= limit and not has_control_chars(text)


_KINDS = frozenset((*SESSION_KINDS, "?"))


def _check_values(values: dict[str, Any], session_id: str) -> str:
    if values["session_id"] != session_id:
        return "it names another session"
    if type(values["kind"]) is not str or values["kind"] not in _KINDS:
        return "its kind is unknown"
    for name in ("subject_id", "operator", "created_at"):
        text = values[name]
        limit = MAX_UID_CHARS if name == "created_at" else MAX_NAME_CHARS
        if type(text) is not str or not _is_short_line(text, limit):
            return f"its {name} is not a short line of text"
    for name in _COUNTS:
        if type(values[name]) is not int or values[name] < 0:
            return f"its {name} is not a count"
    if values["n_trials"] != sum(values[name] for name in _COUNTS[1:]):
        return "its counts do not add up"
    for name in ("pilot", "synthetic", "is_open"):
        if type(values[name]) is not bool:
            return f"its {name} is not true or false"
    for name in ("problems", "warnings"):
        messages = values[name]
        if not isinstance(messages, list) or len(messages) > _MAX_MESSAGES:
            return f"its {name} are not a list"
        for text in messages:
            if not is_clean_text(text) or len(text) > _MAX_MESSAGE_CHARS:
                return f"its {name} are not text"
            if has_control_chars(text):
                return f"its {name} hold control characters"
    return ""


class SessionIndex:
    """The index of one sessions folder, and the summaries this process last saw (so that a
    listing after a change reads only what changed). Thread-safe."""

    def __init__(self, root: Path) -> None:
        self.root = root
        self._seen: dict[str, tuple[Fingerprint, SessionSummary]] = {}
        self._mutex = threading.Lock()
        self._warned = False

    # ---------------------------------------------------------------- entries on disk
    def _open_dir(self, *, create: bool) -> SessionFolder | None:
        path = self.root / INDEX_DIR
        try:
            if create:
                make_private_dir(path)
            elif not os.path.lexists(path):
                return None
            return SessionFolder(path)
        except (StorageError, OSError) as exc:
            if not self._warned:  # a link or a file in the way: list from the logs
                self._warned = True
                log.warning("the session index %s cannot be used: %s", path, exc)
            return None

    def write_entry(self, session_id: str, summary: SessionSummary, fp: Fingerprint | None) -> None:
        """Replace a session's entry (best effort: a failure is logged, the log stays the
        truth); with fp None, remove it (the summary could not be kept up to date)."""
        sf = self._open_dir(create=fp is not None)
        if sf is None:
            return
        name = f"{session_id}.json"
        try:
            with sf:
                if fp is None:
                    sf.unlink(name, missing_ok=True)
                else:
                    sf.overwrite_name(name, encode_entry(summary, fp))
        except StorageError as exc:
            log.warning("the index entry of session %s was not updated: %s", session_id, exc)
            return
        with self._mutex:
            if fp is None:
                self._seen.pop(session_id, None)
            else:
                self._seen[session_id] = (fp, summary)

    # ---------------------------------------------------------------- listing
    def summaries(
        self,
        session_ids: Iterable[str],
        rebuild: Callable[[str], tuple[SessionSummary, bool]],
        is_active: Callable[[str], bool],
    ) -> list[SessionSummary]:
        """Summaries of `session_ids`: from what this process saw, else from the entry, else
        rebuilt from the log (`rebuild` gives the summary and whether it may be kept: not
        when the session could not be read) and written back when no writer holds the
        session. Only sessions that are open are probed for a live writer (`is_active`)."""
        out = []
        n_entries = n_rebuilt = 0
        index_dir: SessionFolder | None = None
        index_looked = False
        base = os.fspath(self.root)
        with self._mutex:
            seen = dict(self._seen)  # a copy: a writer's commit may update it meanwhile
        if not seen:  # this process's first listing: the last cold listing's entries
            seen = self._read_snapshot()  # each still checked by its fingerprint below
            with self._mutex:
                for sid, candidate in seen.items():
                    self._seen.setdefault(sid, candidate)
        try:
            for sid in session_ids:
                path = f"{base}/{sid}"
                # A closed session is checked by its folder, log and metadata (3 lstats);
                # only an open one, which a writer may be adding samples to, by samples/ too.
                quick = fingerprint(path, is_full=False)
                summary = None
                if quick is not None:
                    known = seen.get(sid)
                    if known is None or known[0][:QUICK_LEN] != quick:
                        if not index_looked:
                            index_dir, index_looked = self._open_dir(create=False), True
                        known = self._from_entry(index_dir, sid)
                        n_entries += known is not None
                    if (
                        known is not None
                        and known[0][:QUICK_LEN] == quick
                        and (not known[1].is_open or fingerprint(path) == known[0])
                    ):
                        summary = known[1]
                        if seen.get(sid) is not known:
                            with self._mutex:
                                self._seen[sid] = known
                if summary is None:
                    n_rebuilt += 1
                    fp = fingerprint(path)  # before reading: a change meanwhile is seen later
                    summary, is_keepable = rebuild(sid)
                    if fp is not None and is_keepable and not summary.is_active:
                        self.write_entry(sid, summary, fp)
                elif summary.is_open and is_active(sid):
                    summary = replace(summary, is_active=True)
                out.append(summary)
        finally:
            if index_dir is not None:
                index_dir.close()
        log.debug(
            "listed %d sessions: %d from index entries, %d read from their logs",
            len(out),
            n_entries,
            n_rebuilt,
        )
        if n_entries + n_rebuilt >= SNAPSHOT_AFTER_READS:
            self._write_snapshot([s.session_id for s in out])
        return out

    def _read_snapshot(self) -> dict[str, tuple[Fingerprint, SessionSummary]]:
        index_dir = self._open_dir(create=False)
        if index_dir is None:
            return {}
        try:
            with index_dir:
                data = index_dir.read_name(SNAPSHOT_NAME, 64 * MAX_ENTRY_BYTES)
            return {} if data is None else decode_snapshot(data)
        except StorageError as exc:
            log.info("the index snapshot is not used (each entry is read instead): %s", exc)
            return {}

    def _write_snapshot(self, session_ids: list[str]) -> None:
        with self._mutex:
            seen = {sid: self._seen[sid] for sid in session_ids if sid in self._seen}
        sf = self._open_dir(create=True)
        if sf is None:
            return
        try:
            with sf:
                sf.overwrite_name(SNAPSHOT_NAME, encode_snapshot(seen))
        except StorageError as exc:
            log.warning("the index snapshot was not written: %s", exc)

    def _from_entry(
        self, index_dir: SessionFolder | None, sid: str
    ) -> tuple[Fingerprint, SessionSummary] | None:
        if index_dir is None:
            return None
        try:
            data = index_dir.read_name(f"{sid}.json", MAX_ENTRY_BYTES)
            if data is None:
                return None
            summary, stored_fp = decode_entry(data, sid)
        except StorageError as exc:
            log.info("rebuilding the index entry of session %s: %s", sid, exc)
            return None
        return stored_fp, summary


class EntryKeeper:
    """A live writer's entry, kept up to date in the commit of each trial: the counts change
    with the writer's own appends, and the fingerprint is checked to have changed only where
    the writer wrote. Anything else changing the session (another program) removes the entry,
    so the listing rebuilds it from the log."""

    def __init__(
        self,
        index: SessionIndex,
        folder: Path,
        summary: SessionSummary,
        outcomes: dict[int, str],
    ) -> None:
        self._index = index
        self._folder = folder
        self._summary = replace(summary, is_active=False)
        self._outcomes = dict(outcomes)
        self._fp: Fingerprint | None = None
        self._samples_fp: Fingerprint | None = None
        self._is_given_up = False

    def before_samples(self) -> None:
        """Before the writer adds a samples file: samples/ must still be as last seen."""
        if self._fp is None or self._is_given_up:
            return
        now = fingerprint(self._folder)
        if now is None or _fp_part(now, "samples") != _fp_part(self._fp, "samples"):
            self._give_up()
        else:
            self._samples_fp = _fp_part(now, "samples")

    def trial_added(self, trial_index: int, outcome: str) -> None:
        self._outcomes[trial_index] = outcome
        field = {"hit": "n_hits", "miss": "n_misses"}.get(outcome, "n_aborted")
        s = self._summary
        self._summary = replace(s, n_trials=s.n_trials + 1, **{field: getattr(s, field) + 1})

    def trial_discarded(self, trial_index: int) -> None:
        outcome = self._outcomes.get(trial_index, "aborted")
        field = {"hit": "n_hits", "miss": "n_misses"}.get(outcome, "n_aborted")
        s = self._summary
        self._summary = replace(s, n_discarded=s.n_discarded + 1, **{field: getattr(s, field) - 1})

    def closed(self) -> None:
        self._summary = replace(self._summary, is_open=False)

    def commit(self, log_size: int) -> None:
        """Write the entry after an append that left the log `log_size` bytes long."""
        if self._is_given_up:
            return
        now = fingerprint(self._folder)
        if now is None or _fp_part(now, "trials.jsonl")[2] != log_size:
            self._give_up()
            return
        if self._fp is not None:
            samples_now = _fp_part(now, "samples")
            if self._samples_fp is not None:  # this trial added a file: same folder still
                is_samples_ours = samples_now[:2] == self._samples_fp[:2]
            else:
                is_samples_ours = samples_now == _fp_part(self._fp, "samples")
            if (
                not is_samples_ours
                or _fp_part(now, "") != _fp_part(self._fp, "")
                or _fp_part(now, "session.json") != _fp_part(self._fp, "session.json")
            ):
                self._give_up()
                return
        self._samples_fp = None
        self._fp = now
        s = self._summary
        decided = s.n_hits + s.n_misses
        self._summary = replace(s, hit_rate=(s.n_hits / decided) if decided else None)
        self._index.write_entry(self._summary.session_id, self._summary, now)

    def _give_up(self) -> None:
        log.info(
            "session %s changed beside its writer; its index entry is rebuilt at the next listing",
            self._summary.session_id,
        )
        self._is_given_up = True
        self._index.write_entry(self._summary.session_id, self._summary, None)
