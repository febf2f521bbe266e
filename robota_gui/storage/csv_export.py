"""CSV export of trials from many sessions (validated first, written atomically) and its reader.

The column list `CSV_COLUMNS` is a contract with the lab's analysis scripts; docs/data-format.md
describes every column. Change it only together with `CSV_SCHEMA_VERSION`.
"""

from __future__ import annotations

import contextlib
import csv
import errno
import gc
import io
import json
import logging
import os
import re
import shutil
import sys
import time
import uuid
from collections import deque
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from datetime import date
from itertools import islice
from pathlib import Path
from typing import TYPE_CHECKING, Any, BinaryIO, NamedTuple

from robota_gui.storage.records import (
    SESSION_KINDS,
    LoadedSession,
    SessionMeta,
    StorageError,
    brief,
    parse_utc,
)
from robota_gui.storage.session_folder import create_private_file
from robota_gui.storage.session_store import LOG_FILE, SessionStore, _fsync_dir, _storage_error

if TYPE_CHECKING:
    from concurrent.futures import Future

log = logging.getLogger(__name__)

#: Version of the CSV layout; also written in the `schema_version` column of every row.
#: 2: numbers at the robot's resolution (`CSV_DECIMALS`), an empty `delay_ms` for an aborted
#: trial that never struck, formula-like text guarded with a leading `'`. 3: an empty cell
#: for every value that does not exist (`speed` never launched; `delay_ms`, `theta1_deg`,
#: `theta2_deg` without a strike, whatever the outcome).
CSV_SCHEMA_VERSION = 3

#: Decimals written per number column: the robot reports speeds and times with 3 and joint
#: angles with 2 (docs/protocol.md, section 3), written with exactly that many; a fitness is a
#: model value, rounded to 6 and written in its shortest form.
CSV_DECIMALS = {"speed": 3, "delay_ms": 3, "theta1_deg": 2, "theta2_deg": 2, "fitness": 6}

#: A text cell starting with one of these is run as a formula by spreadsheets (and tab or
#: carriage return can smuggle one in), so it is written with a leading `'`.
FORMULA_CHARS = ("=", "+", "-", "@", "\t", "\r")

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
#: Number columns; an empty cell means the value does not exist (None when read back).
_OPTIONAL_FLOAT_COLUMNS = ("speed", "delay_ms", "theta1_deg", "theta2_deg", "fitness")
#: Text columns that may carry a guard against formulas (`guard_formula`).
_GUARDED_COLUMNS = ("session_id", "subject_id", "operator", "trial_uid", "reason",
                    "discard_reason")  # fmt: skip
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
            return f"subject {brief(meta.subject_id)} not selected"
        if self.kinds and meta.kind not in self.kinds:
            return f"kind {brief(meta.kind)} not selected"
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
#: A number cell of only zeros after a minus sign (f"{-1e-9:.2f}" is "-0.00").
_NEGATIVE_ZERO = re.compile(r"(?<![^,])-(0\.0+)(?![^,])")
#: First characters of text that may need the formula guard ("" never does).
_GUARD_FIRST = frozenset("=+-@\t\r'")


def _is_formula_like(text: str) -> bool:
    """True if `text`, after any leading quotes, starts like a formula: such text gets one more
    leading quote, so stripping one quote on reading is never ambiguous."""
    return text.lstrip("'").startswith(FORMULA_CHARS)


def guard_formula(text: str) -> str:
    """`text` made safe to open in a spreadsheet: a leading `'` before formula-like text (and
    before text that already looks guarded, so `unguard_formula` undoes exactly this)."""
    return "'" + text if text and _is_formula_like(text) else text


def unguard_formula(text: str) -> str:
    """The text `guard_formula` was given."""
    return text[1:] if text.startswith("'") and _is_formula_like(text[1:]) else text


def _number(value: float, decimals: int) -> str:
    """A number cell at `decimals`; empty for NO_VALUE (NaN)."""
    return f"{value:.{decimals}f}" if value == value else ""


def _text(value: str) -> str:
    """One CSV text field, quoted the way the csv module does only when it must be."""
    if _NEEDS_QUOTING.search(value):
        return '"' + value.replace('"', '""') + '"'
    return value


#: `json.dumps(value, separators=(",", ":"), sort_keys=True)`, built once rather than per row.
_EXTRA_JSON = json.JSONEncoder(separators=(",", ":"), sort_keys=True).encode


def _session_lines(
    session: LoadedSession, raw: list[list[Any]], *, is_text_raw: bool = False
) -> list[str]:
    """The CSV lines of one session's trials.

    Formatted with one f-string per row rather than csv.writer: for a million rows that is
    several times faster. Numbers are written at `CSV_DECIMALS`. Text that could need quoting
    goes through `_text`; the rest (numbers, ids, fixed words checked on load) cannot contain a
    comma, a quote or a newline. Formula-like text is guarded unless `is_text_raw`.
    """
    meta = session.meta
    assert meta is not None
    guard = (lambda text: text) if is_text_raw else guard_formula
    head = ",".join(
        (
            _text(guard(session.session_id)),
            _text(guard(meta.subject_id)),
            _text(guard(meta.operator)),
            meta.kind,
            _BOOL_TEXT[meta.pilot],
            _BOOL_TEXT[meta.synthetic],
        )
    )
    tail = f"{_text(meta.created_at)}"
    version = CSV_SCHEMA_VERSION
    dumps = _EXTRA_JSON
    d_speed, d_ms, d_deg1, d_deg2, d_fitness = (
        CSV_DECIMALS[c] for c in ("speed", "delay_ms", "theta1_deg", "theta2_deg", "fitness")
    )
    # One %-format per row for the four numbers: twice as fast as an f-string with nested
    # precisions (a fifth of the time of the whole row).
    numbers_format = f"%.{d_speed}f,%.{d_ms}f,%.{d_deg1}f,%.{d_deg2}f"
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
        # Text is guarded only when its first character could start a formula (most reasons
        # are empty).
        if not is_text_raw:
            if uid[:1] in _GUARD_FIRST:
                uid = guard(uid)
            if reason[:1] in _GUARD_FIRST:
                reason = guard(reason)
            if discard_reason[:1] in _GUARD_FIRST:
                discard_reason = guard(discard_reason)
        # Four `in` tests of the joined text: a third of the time of the regular expression.
        text = uid + started + ended + reason + discard_reason
        if "," in text or '"' in text or "\n" in text or "\r" in text:
            uid, started, ended = _text(uid), _text(started), _text(ended)
            reason, discard_reason = _text(reason), _text(discard_reason)
        if extra_text:
            extra_text = _text(extra_text)
        # Values were checked on load: finite numbers, or NO_VALUE (NaN, the one value unequal
        # to itself) for one that does not exist, written as an empty cell.
        if (
            speed == speed
            and delay_ms == delay_ms
            and theta1_deg == theta1_deg
            and theta2_deg == theta2_deg
        ):
            numbers = numbers_format % (speed, delay_ms, theta1_deg, theta2_deg)
        else:
            numbers = (
                f"{_number(speed, d_speed)},{_number(delay_ms, d_ms)},"
                f"{_number(theta1_deg, d_deg1)},{_number(theta2_deg, d_deg2)}"
            )
        if "-0." in numbers:  # rare: a value that rounds to zero is "0.00", not "-0.00"
            numbers = _NEGATIVE_ZERO.sub(r"\1", numbers)
        lines.append(
            f"{head},{index},{uid},{started},{ended},{numbers},{outcome},{source},"
            f"{'' if fitness is None else repr(round(fitness, d_fitness) + 0.0)},"
            f"{'true' if discarded else 'false'},{reason},{discard_reason},"
            f"{tail},{extra_text},{version}\n"
        )
    return lines


#: Above this many bytes of trial logs in all (and with several sessions and CPUs), `export_csv`
#: checks and formats the sessions in worker processes; below it the ~0.1 s of starting them
#: costs more than it saves.
PARALLEL_MIN_LOG_BYTES = 16 * 1024 * 1024


@dataclass(frozen=True)
class ExportProgress:
    """How far an export is: sessions looked at (exported or skipped) and rows written."""

    n_sessions_done: int
    n_sessions: int
    n_rows_done: int


class _SessionPart(NamedTuple):
    """One session's share of an export, as a worker process sends it back (picklable)."""

    session_id: str
    is_chosen: bool  # passed the filters (its problems still block the export)
    skipped_why: str  # non-empty: filtered out for this reason
    problems: tuple[str, ...]
    warnings: tuple[str, ...]
    data: bytes  # its CSV lines, UTF-8; empty if not formatted or in `part_file`
    n_rows: int
    part_file: str = ""  # a worker's CSV lines, in a file beside the output


def _session_part(
    store: SessionStore,
    sid: str,
    filters: ExportFilters,
    do_format: bool,
    is_text_raw: bool = False,
) -> _SessionPart:
    """Read, check and (if `do_format` and it is sound) format one session: the one code path
    of both the in-process export and its worker processes."""
    try:
        session, raw = store.read_raw(sid)
    except StorageError as exc:
        return _SessionPart(sid, False, "", (str(exc),), (), b"", 0)
    if session.meta is None:
        return _SessionPart(sid, False, "", (f"{sid}: " + "; ".join(session.problems),), (), b"", 0)
    why = filters.excludes(session.meta)
    if why:
        return _SessionPart(sid, False, why, (), (), b"", 0)
    problems = tuple(f"{sid}: {p}" for p in session.problems)
    warnings = tuple(f"{sid}: {w}" for w in session.warnings)
    if session.is_open:
        warnings += (
            f"{sid}: the session is not closed (still recording, or left open by a crash): "
            "trials played after this export are not in it",
        )
    data = b""
    if do_format and not problems:
        try:
            data = "".join(_session_lines(session, raw, is_text_raw=is_text_raw)).encode("utf-8")
        except UnicodeEncodeError as exc:  # hand-edited logs only: the writer refuses such text
            problems = (f"{sid}: text that cannot be written as UTF-8 in the data: {exc}",)
    return _SessionPart(sid, True, "", problems, warnings, data, len(raw))


def _sessions_part_in_worker(
    root: str, sids: Sequence[str], filters: ExportFilters, part_file: str, is_text_raw: bool
) -> list[_SessionPart]:
    """`_session_part` of consecutive sessions in a spawned worker process (module level:
    spawn pickles it by name); one task per batch of sessions, so a thousand small sessions
    do not cost a thousand round trips.

    The CSV goes to `part_file` rather than back through the result pipe: the main process
    then appends it with an in-kernel copy instead of unpickling ~20 MB per 100k rows (that
    took it about 0.5 s of CPU per million rows, which the workers needed). The batch's last
    part names the file; it holds the rows of every session of the batch, in order.
    """
    gc.disable()  # as in the main process: the parsed rows hold no cycles
    parts: list[_SessionPart] = []
    fh: BinaryIO | None = None
    try:
        store = SessionStore(root)
        for sid in sids:
            part = _session_part(store, sid, filters, True, is_text_raw)
            if part.data:
                if fh is None:
                    # A part is someone's trial data too: private like the export (never via
                    # a link).
                    fh = os.fdopen(create_private_file(part_file), "wb")
                fh.write(part.data)
                part = part._replace(data=b"")
            parts.append(part)
        if fh is not None and parts:
            parts[-1] = parts[-1]._replace(part_file=part_file)
        return parts
    finally:
        if fh is not None:
            fh.close()
        gc.enable()


def _append_file(fh: BinaryIO, path: str) -> None:
    """Append the file at `path` to `fh`, copied inside the kernel where it can be."""
    fh.flush()
    with open(path, "rb") as src:
        copy_range = getattr(os, "copy_file_range", None)  # Linux only
        if copy_range is not None:
            try:
                while copy_range(src.fileno(), fh.fileno(), 1 << 30):
                    pass
                return
            except OSError as exc:
                if exc.errno not in (errno.EXDEV, errno.EINVAL, errno.ENOSYS, errno.EOPNOTSUPP):
                    raise
        shutil.copyfileobj(src, fh)  # from where the kernel copy stopped, if it started


def _usable_cpus() -> int:
    try:
        return len(os.sched_getaffinity(0))  # the CPUs this process may run on
    except AttributeError:  # not on every platform
        return os.cpu_count() or 1


#: A worker task gets consecutive sessions holding at least this many bytes of logs (or one
#: session bigger than that): each task costs a round trip and a part file.
TASK_MIN_LOG_BYTES = 4 * 1024 * 1024
#: Starting a spawned worker (a fresh interpreter importing the store) costs about as much as
#: formatting this many bytes of logs in the main process; the choice below counts it.
WORKER_START_LOG_BYTES = 8 * 1024 * 1024


def _log_sizes(store: SessionStore, ids: Sequence[str]) -> list[int]:
    sizes = []
    for sid in ids:
        try:
            sizes.append((store.folder(sid) / LOG_FILE).stat().st_size)
        except (OSError, StorageError):
            sizes.append(0)  # the export itself reports it
    return sizes


def _idle_cpus() -> float:
    """CPUs no one is using (the usable ones less the 1-minute load average), or all of them
    where the load average is not known (Windows)."""
    try:
        return max(0.0, _usable_cpus() - os.getloadavg()[0])
    except (AttributeError, OSError):
        return float(_usable_cpus())


def _n_export_workers(store: SessionStore, ids: Sequence[str], workers: int | None) -> int:
    """How many worker processes to use; 1 means in this process.

    The automatic choice estimates both ways in bytes of log to read and format: one process
    does them all; n workers are done when the busiest has done its share, which is never
    less than the biggest session (a session is not split), after starting. Workers are used
    only when that is clearly shorter, and only as many as there are CPUs idle beside this
    process: on a machine whose CPUs are all busy, a second worker gets no CPU of its own
    (measured: 2 workers took 1.16 times as long as one process under a load of 14 on 2
    cores), so they never lose to one process.
    """
    if workers is not None:
        return max(1, min(workers, len(ids)))
    n_cpus = min(_usable_cpus(), 1 + int(_idle_cpus()))
    # A subclass may read differently from what SessionStore(root) in a worker would.
    if n_cpus < 2 or len(ids) < 2 or type(store) is not SessionStore:
        return 1
    sizes = _log_sizes(store, ids)
    total = sum(sizes)
    if total < PARALLEL_MIN_LOG_BYTES:
        return 1
    n = min(n_cpus, len(ids))
    parallel = max(total / n, max(sizes)) + WORKER_START_LOG_BYTES
    return n if parallel < 0.8 * total else 1


def _batches(sizes: Sequence[int], n_workers: int) -> list[range]:
    """Consecutive sessions grouped into tasks: at least TASK_MIN_LOG_BYTES each, and small
    enough that each worker gets about four (so one slow task does not leave the others
    idle at the end)."""
    target = max(TASK_MIN_LOG_BYTES, sum(sizes) // (4 * n_workers))
    batches, start, held = [], 0, 0
    for i, size in enumerate(sizes):
        held += size
        if held >= target:
            batches.append(range(start, i + 1))
            start, held = i + 1, 0
    if start < len(sizes):
        batches.append(range(start, len(sizes)))
    return batches


def _parts_from_pool(
    store: SessionStore,
    ids: Sequence[str],
    filters: ExportFilters,
    n_workers: int,
    part_stem: Path,
    notes: list[str],
    is_text_raw: bool = False,
) -> Iterator[_SessionPart]:
    """The parts of `ids` in order, formatted by `n_workers` spawned processes into files
    named after `part_stem`; the caller deletes each part file once it has appended it.

    Spawn, not fork: the GUI runs Qt threads, and a forked child of a threaded process can hang
    on a lock some other thread held. Consecutive sessions go to the workers in batches
    (`_batches`); a few batches are queued ahead of the one being written, so the workers stay
    busy while only a few part files exist at a time. If the pool cannot
    start or a worker fails, the remaining sessions are done in this process (same bytes) and
    `notes` says why.
    """
    # Imported here: the command line and the GUI import this module, most runs never need it.
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    root = str(store.root)
    batches = _batches(_log_sizes(store, ids), n_workers)
    part_files = [f"{part_stem}.{i}.part" for i in range(len(batches))]
    n_done = 0  # batches handed on
    pool = None

    def submit(i: int) -> Future[list[_SessionPart]]:
        assert pool is not None
        sids = [ids[k] for k in batches[i]]
        return pool.submit(
            _sessions_part_in_worker, root, sids, filters, part_files[i], is_text_raw
        )

    try:
        pool = ProcessPoolExecutor(n_workers, mp_context=multiprocessing.get_context("spawn"))
        pending: deque[Future[list[_SessionPart]]] = deque()
        queue = iter(range(len(batches)))
        for i in islice(queue, 2 * n_workers):
            pending.append(submit(i))
        while pending:
            parts = pending.popleft().result()
            for i in islice(queue, 1):
                pending.append(submit(i))
            yield from parts
            n_done += 1  # after: a batch closed half way is deleted below
    except Exception as exc:  # a worker died or the pool could not start: finish here
        n_left = sum(len(b) for b in batches[n_done:])
        notes.append(
            f"the export could not use worker processes ({type(exc).__name__}: "
            f"{' '.join(str(exc).split())[:160]}); "
            f"{n_left} session(s) were exported in the main process instead (a "
            'script that exports should start the export under `if __name__ == "__main__":`)'
        )
    finally:
        if pool is not None:
            pool.shutdown(wait=True, cancel_futures=True)
        for name in part_files[n_done:]:  # batches not handed on: a failure or a cancel
            Path(name).unlink(missing_ok=True)
    for k in (k for b in batches[n_done:] for k in b):
        yield _session_part(store, ids[k], filters, True, is_text_raw)


def iter_export_csv(
    store: SessionStore,
    session_ids: Sequence[str] | None,
    out_path: str | Path,
    filters: ExportFilters | None = None,
    *,
    overwrite: bool = False,
    workers: int | None = None,
    is_text_raw: bool = False,
) -> Iterator[ExportProgress | ExportReport]:
    """`export_csv` as a generator: an `ExportProgress` after each session, then the
    `ExportReport` as the last item. Closing it early deletes the temporary file and writes
    nothing (that is how a stop flag cancels an export)."""
    mp = sys.modules.get("multiprocessing")
    if mp is not None and getattr(mp.current_process(), "_inheriting", False):
        # A spawned worker is re-running, as it starts, a main script that exports at import
        # time (the test multiprocessing itself makes): failing here stops it doing the whole
        # export again; the parent notices the lost worker and finishes the export alone.
        raise StorageError(
            "an export worker process re-ran the main script; a script that exports should "
            'start the export under `if __name__ == "__main__":`'
        )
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
    notes: list[str] = []
    tmp = out.with_name(f".{out.name}.{uuid.uuid4().hex[:8]}.tmp")
    is_renamed = False
    t0 = time.perf_counter()
    n_workers = 1
    # One pass, session by session, so a million rows never sit in memory at once: rows go to
    # a hidden temporary file while the data is checked, and the file is only renamed into
    # place if every selected session passed. Any problem deletes it instead.
    gc_was_enabled = gc.isenabled()
    gc.disable()  # the parsed rows hold no cycles; the collector would only rescan them
    try:
        with contextlib.ExitStack() as stack:
            fh = None
            if not problems:
                # Created private (0600, or 0640 for a lab group), never through a link.
                fh = stack.enter_context(os.fdopen(create_private_file(tmp), "wb"))
                fh.write((",".join(CSV_COLUMNS) + "\n").encode("utf-8"))
            n_workers = _n_export_workers(store, ids, workers) if fh is not None else 1
            if n_workers > 1:
                parts = _parts_from_pool(store, ids, filters, n_workers, tmp, notes, is_text_raw)
            else:  # formatting stops at the first problem: the file will not be kept anyway
                parts = (
                    _session_part(store, sid, filters, fh is not None and not problems, is_text_raw)
                    for sid in ids
                )
            stack.callback(parts.close)  # an early close shuts the pool down too
            for n_done, part in enumerate(parts, 1):
                if part.skipped_why:
                    skipped.append((part.session_id, part.skipped_why))
                problems.extend(part.problems)
                warnings.extend(part.warnings)
                if part.is_chosen:
                    chosen.append(part.session_id)
                try:
                    if fh is not None and not problems:
                        if part.part_file:
                            _append_file(fh, part.part_file)
                        else:
                            fh.write(part.data)
                        n_rows += part.n_rows
                finally:
                    if part.part_file:
                        Path(part.part_file).unlink(missing_ok=True)
                yield ExportProgress(n_done, len(ids), n_rows)
            warnings.extend(notes)
            if not chosen and not problems:
                problems.append("no session matches the selection and filters")
            if fh is not None and not problems:
                fh.flush()
                os.fsync(fh.fileno())
        if not problems:
            os.replace(tmp, out)
            is_renamed = True
            _fsync_dir(out.parent)
    except OSError as exc:
        problems.append(str(_storage_error("write", out, exc)))
    finally:
        if gc_was_enabled:
            gc.enable()
        if not is_renamed:
            tmp.unlink(missing_ok=True)
    elapsed_s = time.perf_counter() - t0
    if problems:
        log.info(
            "export to %s not written (%d problem(s), the first: %s)", out, len(problems),
            problems[0][:200],
        )  # fmt: skip
        yield ExportReport(
            False, None, tuple(chosen), 0, tuple(problems), tuple(warnings), tuple(skipped)
        )
        return
    log.info(
        "exported %d rows of %d session(s) (%s) to %s in %.2f s (%.0f rows/s, %s; %d skipped, "
        "%d warning(s))", n_rows, len(chosen), _brief_ids(chosen), out, elapsed_s,
        n_rows / elapsed_s if elapsed_s > 0 else 0.0,
        "one process" if n_workers == 1 else f"{n_workers} worker processes", len(skipped),
        len(warnings),
    )  # fmt: skip
    yield ExportReport(True, out, tuple(chosen), n_rows, (), tuple(warnings), tuple(skipped))


def _brief_ids(ids: Sequence[str], n_shown: int = 5) -> str:
    shown = ", ".join(ids[:n_shown])
    return shown + (f" and {len(ids) - n_shown} more" if len(ids) > n_shown else "")


def export_csv(
    store: SessionStore,
    session_ids: Sequence[str] | None,
    out_path: str | Path,
    filters: ExportFilters | None = None,
    *,
    overwrite: bool = False,
    workers: int | None = None,
    progress: Callable[[int, int], None] | None = None,
    is_text_raw: bool = False,
) -> ExportReport:
    """Export the trials of the named sessions (None: all sessions) that pass `filters`.

    Every selected session is checked first (readable metadata, contiguous indices, required
    fields); any problem means no file is written and the report lists the problems. The file
    appears atomically (temporary file + rename), so readers never see half an export.

    `workers`: None picks the number of processes (several only for big exports of several
    sessions on several CPUs), 1 keeps everything in this process; the file is the same byte
    for byte either way. `progress(n_sessions_done, n_sessions)` is called from the calling
    thread after each session.

    Numbers are written at the robot's resolution (`CSV_DECIMALS`). Text cells that a
    spreadsheet would run as a formula get a leading `'` (`guard_formula`) unless
    `is_text_raw`; `read_csv` takes it off again. A session that is not closed is exported
    with a warning.
    """
    report = None
    for item in iter_export_csv(
        store,
        session_ids,
        out_path,
        filters,
        overwrite=overwrite,
        workers=workers,
        is_text_raw=is_text_raw,
    ):
        if isinstance(item, ExportReport):
            report = item
        elif progress is not None:
            progress(item.n_sessions_done, item.n_sessions)
    assert report is not None  # the generator always ends with its report
    return report


def read_csv(path: str | Path) -> list[dict[str, Any]]:
    """Read an export back with typed values (int, float, bool, None, dict for `extra`):
    None for an empty `delay_ms` or `fitness`; text cells with the formula guard taken off.
    Fields of any size are read (the csv module's own limit is 128 KB).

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
    # No field can be longer than the file; the limit is process-wide, so it is put back.
    old_limit = csv.field_size_limit()
    csv.field_size_limit(max(old_limit, len(text) + 1))
    try:
        return _read_rows(path, text)
    finally:
        csv.field_size_limit(old_limit)


def _read_rows(path: Path, text: str) -> list[dict[str, Any]]:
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
            for name in _OPTIONAL_FLOAT_COLUMNS:
                row[name] = None if row[name] == "" else float(row[name])
            if row["schema_version"] >= 2:
                for name in _GUARDED_COLUMNS:
                    row[name] = unguard_formula(row[name])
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
