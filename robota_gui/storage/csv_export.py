"""CSV export of trials from many sessions (validated first, written atomically) and its reader.

The column list `CSV_COLUMNS` is a contract with the lab's analysis scripts; docs/data-format.md
describes every column. Change it only together with `CSV_SCHEMA_VERSION`.
"""

from __future__ import annotations

import contextlib
import csv
import gc
import io
import json
import os
import re
import uuid
from collections.abc import Sequence
from dataclasses import dataclass
from datetime import date
from pathlib import Path
from typing import Any

from robota_gui.storage.records import (
    SESSION_KINDS,
    LoadedSession,
    SessionMeta,
    StorageError,
    parse_utc,
)
from robota_gui.storage.session_store import SessionStore, _fsync_dir, _storage_error

#: Version of the CSV layout; also written in the `schema_version` column of every row.
CSV_SCHEMA_VERSION = 1

CSV_COLUMNS: tuple[str, ...] = (
    "session_id",
    "subject_id",
    "operator",
    "kind",
    "pilot",
    "synthetic",
    "trial_index",
    "trial_uid",
    "started_at",
    "ended_at",
    "speed",
    "delay_ms",
    "theta1_deg",
    "theta2_deg",
    "outcome",
    "outcome_source",
    "fitness",
    "discarded",
    "reason",
    "discard_reason",
    "session_created_at",
    "extra",
    "schema_version",
)

_BOOL_TEXT = {True: "true", False: "false"}
_INT_COLUMNS = ("trial_index", "schema_version")
_FLOAT_COLUMNS = ("speed", "delay_ms", "theta1_deg", "theta2_deg")
_BOOL_COLUMNS = ("pilot", "synthetic", "discarded")


@dataclass(frozen=True)
class ExportFilters:
    """Which sessions to export. Empty tuples mean any; dates compare the session's UTC
    creation date, both ends inclusive. Pilot sessions are left out unless asked for."""

    subjects: tuple[str, ...] = ()
    kinds: tuple[str, ...] = ()
    include_pilot: bool = False
    since: date | None = None
    until: date | None = None

    def excludes(self, meta: SessionMeta) -> str | None:
        """Why `meta` is filtered out, or None when it is exported."""
        if meta.pilot and not self.include_pilot:
            return "pilot session (use --include-pilot)"
        if self.subjects and meta.subject_id not in self.subjects:
            return f"subject {meta.subject_id!r} not selected"
        if self.kinds and meta.kind not in self.kinds:
            return f"kind {meta.kind!r} not selected"
        created = parse_utc(meta.created_at).date()
        if self.since is not None and created < self.since:
            return f"created {created} before {self.since}"
        if self.until is not None and created > self.until:
            return f"created {created} after {self.until}"
        return None


@dataclass(frozen=True)
class ExportReport:
    """What `export_csv` did. `ok` is False when nothing was written; `problems` says why."""

    ok: bool
    out_path: Path | None
    session_ids: tuple[str, ...]
    n_rows: int
    problems: tuple[str, ...] = ()
    warnings: tuple[str, ...] = ()
    skipped: tuple[tuple[str, str], ...] = ()


_NEEDS_QUOTING = re.compile(r'[,"\r\n]')


def _text(value: str) -> str:
    """One CSV text field, quoted the way the csv module does only when it must be."""
    if _NEEDS_QUOTING.search(value):
        return '"' + value.replace('"', '""') + '"'
    return value


#: `json.dumps(value, separators=(",", ":"), sort_keys=True)`, built once rather than per row.
_EXTRA_JSON = json.JSONEncoder(separators=(",", ":"), sort_keys=True).encode


def _session_lines(session: LoadedSession, raw: list[list[Any]]) -> list[str]:
    """The CSV lines of one session's trials.

    Formatted with one f-string per row rather than csv.writer: for a million rows that is
    several times faster, and floats use repr() exactly like csv.writer, so they round-trip.
    Text that could need quoting goes through `_text`; the rest (numbers, ids, fixed words
    checked on load) cannot contain a comma, a quote or a newline. Most of the time left is
    repr() of the floats, which the output needs as it is.
    """
    meta = session.meta
    assert meta is not None
    head = ",".join(
        (
            _text(session.session_id),
            _text(meta.subject_id),
            _text(meta.operator),
            meta.kind,
            _BOOL_TEXT[meta.pilot],
            _BOOL_TEXT[meta.synthetic],
        )
    )
    tail = f"{_text(meta.created_at)}"
    version = CSV_SCHEMA_VERSION
    dumps = _EXTRA_JSON
    lines = []
    for row in raw:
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
            _samples,
            extra,
            discarded,
            discard_reason,
        ) = row
        extra_text = dumps(extra) if extra else ""
        # Four `in` tests of the joined text: a third of the time of the regular expression.
        text = uid + started + ended + reason + discard_reason
        if "," in text or '"' in text or "\n" in text or "\r" in text:
            uid, started, ended = _text(uid), _text(started), _text(ended)
            reason, discard_reason = _text(reason), _text(discard_reason)
        if extra_text:
            extra_text = _text(extra_text)
        # Values were checked to be finite numbers on load; repr() of an int reads back as
        # the same float.
        lines.append(
            f"{head},{index},{uid},{started},{ended},{speed!r},{delay_ms!r},{theta1_deg!r},"
            f"{theta2_deg!r},{outcome},{source},{'' if fitness is None else repr(fitness)},"
            f"{'true' if discarded else 'false'},{reason},{discard_reason},"
            f"{tail},{extra_text},{version}\n"
        )
    return lines


def export_csv(
    store: SessionStore,
    session_ids: Sequence[str] | None,
    out_path: str | Path,
    filters: ExportFilters | None = None,
    *,
    overwrite: bool = False,
) -> ExportReport:
    """Export the trials of the named sessions (None: all sessions) that pass `filters`.

    Every selected session is checked first (readable metadata, contiguous indices, required
    fields); any problem means no file is written and the report lists the problems. The file
    appears atomically (temporary file + rename), so readers never see half an export.
    """
    filters = filters or ExportFilters()
    out = Path(out_path).expanduser().resolve()
    problems: list[str] = []
    warnings: list[str] = []
    skipped: list[tuple[str, str]] = []
    for kind in filters.kinds:
        if kind not in SESSION_KINDS:
            problems.append(f"unknown session kind {kind!r} (use {', '.join(SESSION_KINDS)})")
    if store.root == out.parent or store.root in out.parents:
        problems.append(f"the export must not be written inside the sessions folder {store.root}")
    if out.exists() and not overwrite:
        problems.append(
            f"{out} already exists (choose another name, or allow replacing it: --force)"
        )
    if not out.parent.is_dir():
        problems.append(f"the folder {out.parent} does not exist")
    ids = list(dict.fromkeys(session_ids)) if session_ids is not None else store.session_ids()
    chosen: list[str] = []
    n_rows = 0
    tmp = out.with_name(f".{out.name}.{uuid.uuid4().hex[:8]}.tmp")
    # One pass, session by session, so a million rows never sit in memory at once: rows go to
    # a hidden temporary file while the data is checked, and the file is only renamed into
    # place if every selected session passed. Any problem deletes it instead.
    gc_was_enabled = gc.isenabled()
    gc.disable()  # the parsed rows hold no cycles; the collector would only rescan them
    try:
        with contextlib.ExitStack() as stack:
            fh = None
            if not problems:
                fh = stack.enter_context(open(tmp, "w", encoding="utf-8", newline=""))
                fh.write(",".join(CSV_COLUMNS) + "\n")
            for sid in ids:
                try:
                    session, raw = store.read_raw(sid)
                except StorageError as exc:
                    problems.append(str(exc))
                    continue
                if session.meta is None:
                    problems.append(f"{sid}: " + "; ".join(session.problems))
                    continue
                why = filters.excludes(session.meta)
                if why:
                    skipped.append((sid, why))
                    continue
                problems.extend(f"{sid}: {p}" for p in session.problems)
                warnings.extend(f"{sid}: {w}" for w in session.warnings)
                chosen.append(sid)
                if fh is not None and not problems:
                    fh.write("".join(_session_lines(session, raw)))
                    n_rows += len(raw)
                del raw
            if not chosen and not problems:
                problems.append("no session matches the selection and filters")
            if fh is not None and not problems:
                fh.flush()
                os.fsync(fh.fileno())
        if not problems:
            os.replace(tmp, out)
            _fsync_dir(out.parent)
    except OSError as exc:
        problems.append(str(_storage_error("write", out, exc)))
    except UnicodeEncodeError as exc:  # hand-edited logs only: the writer refuses such text
        problems.append(f"text that cannot be written as UTF-8 in the data: {exc}")
    finally:
        if gc_was_enabled:
            gc.enable()
        if problems:
            tmp.unlink(missing_ok=True)
    if problems:
        return ExportReport(
            False, None, tuple(chosen), 0, tuple(problems), tuple(warnings), tuple(skipped)
        )
    return ExportReport(True, out, tuple(chosen), n_rows, (), tuple(warnings), tuple(skipped))


def read_csv(path: str | Path) -> list[dict[str, Any]]:
    """Read an export back with typed values (int, float, bool, None, dict for `extra`).

    Raises StorageError if the file is not a robota-gui export of a known schema version.
    """
    path = Path(path)
    try:
        with open(path, encoding="utf-8", newline="") as fh:
            text = fh.read()
    except OSError as exc:
        raise _storage_error("read", path, exc) from None
    except UnicodeDecodeError:
        raise StorageError(f"{path} is not a UTF-8 text file") from None
    reader = csv.reader(io.StringIO(text, newline=""))
    header = next(reader, None)
    if header is None or tuple(header[: len(CSV_COLUMNS)]) != CSV_COLUMNS:
        raise StorageError(f"{path} is not a robota-gui export (unexpected header)")
    rows = []
    for values in reader:
        number = reader.line_num
        if len(values) != len(header):
            raise StorageError(
                f"{path} line {number}: {len(values)} values, expected {len(header)}"
            )
        row: dict[str, Any] = dict(zip(header, values, strict=True))
        try:
            for name in _INT_COLUMNS:
                row[name] = int(row[name])
            for name in _FLOAT_COLUMNS:
                row[name] = float(row[name])
            row["fitness"] = None if row["fitness"] == "" else float(row["fitness"])
            for name in _BOOL_COLUMNS:
                if row[name] not in ("true", "false"):
                    raise ValueError(f"{name} must be true or false, not {row[name]!r}")
                row[name] = row[name] == "true"
            row["extra"] = json.loads(row["extra"]) if row["extra"] else {}
        except ValueError as exc:
            raise StorageError(f"{path} line {number}: {exc}") from None
        if row["schema_version"] > CSV_SCHEMA_VERSION:
            raise StorageError(
                f"{path} has CSV schema version {row['schema_version']}; this program "
                f"reads up to {CSV_SCHEMA_VERSION}"
            )
        rows.append(row)
    return rows
