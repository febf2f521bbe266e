"""Sub-commands `sessions list|show|close` and `export`; cheap to import (work is in handlers)."""

from __future__ import annotations

import argparse
import logging
import sys
from collections.abc import Sequence
from datetime import date
from pathlib import Path
from typing import Any

log = logging.getLogger(__name__)


def register(subparsers: Any) -> None:
    sessions = subparsers.add_parser(
        "sessions",
        help="list, inspect or close recorded sessions",
        description="List, inspect or close the sessions in the sessions folder (--sessions "
        "DIR, before or after the action, or the config's [sessions] root).",
    )
    sessions_sub = sessions.add_subparsers(dest="sessions_command", metavar="ACTION")
    sessions.set_defaults(func=_sessions_help(sessions))

    def action(name: str, func: Any, words: str, description: str, *, takes_id: bool) -> Any:
        parser = sessions_sub.add_parser(name, help=words, description=description)
        if takes_id:
            parser.add_argument("session_id", metavar="ID", help="the session's id (sessions list)")
        parser.set_defaults(func=func)
        return parser

    action(
        "list",
        cmd_sessions_list,
        "one line per session",
        "One line per session: id, kind, subject, operator, creation time (UTC), trials, hits, "
        "hit rate, flags (pilot, synthetic, problems) and status (closed, recording, or "
        "UNCLOSED: left open by a crash).",
        takes_id=False,
    )
    show = action(
        "show",
        cmd_sessions_show,
        "metadata, trials and problems of one session",
        "A session's metadata (kind, subject, operator, robot, seed, notes), its trial counts "
        "and hit rate, and every problem or warning found reading it. Exit status 1 when it "
        "has problems.",
        takes_id=True,
    )
    show.add_argument("--trials", action="store_true", help="print every trial row")
    action(
        "close",
        cmd_sessions_close,
        "recover and close a session left open by a crash",
        "Closes a session a crash left open, so it can be exported as finished: an unfinished "
        "last line is set aside and orphan sample files go to recovered/; nothing is deleted. "
        "A closed session is left as it is.",
        takes_id=True,
    )

    export = subparsers.add_parser(
        "export",
        help="write the trials of sessions to one CSV file (see docs/data-format.md)",
        description="Export trials to CSV. Without IDs, all sessions that pass the filters. "
        "Pilot sessions are left out unless --include-pilot is given. The data is checked "
        "first; if anything is wrong, nothing is written and the problems are listed.",
    )
    export.add_argument("session_ids", nargs="*", metavar="ID", help="sessions to export")
    export.add_argument("--out", required=True, metavar="FILE", help="CSV file to write")
    export.add_argument(
        "--subject", action="append", default=[], metavar="S", help="only this subject id"
    )
    export.add_argument(
        "--kind",
        action="append",
        default=[],
        choices=("human", "learning", "experiment"),
        help="only this kind of session",
    )
    export.add_argument("--include-pilot", action="store_true", help="include pilot sessions")
    export.add_argument(
        "--raw-text",
        action="store_true",
        help="write text starting with = + - @ as it is (default: a leading ' keeps "
        "spreadsheets from running it)",
    )
    export.add_argument("--since", type=_date, metavar="DATE", help="created on/after YYYY-MM-DD")
    export.add_argument("--until", type=_date, metavar="DATE", help="created on/before DATE")
    export.add_argument("--force", action="store_true", help="replace FILE if it exists")
    export.set_defaults(func=cmd_export)


def _date(text: str) -> date:
    try:
        return date.fromisoformat(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a date like 2026-12-13") from None


def _sessions_help(parser: argparse.ArgumentParser) -> Any:
    def show_help(args: argparse.Namespace) -> int:
        parser.print_help()
        return 2

    return show_help


def _store(args: argparse.Namespace) -> Any:
    from robota_gui.storage import SessionStore

    root = getattr(args, "sessions", None)
    if root is None:
        from robota_gui.config import load_config

        root = load_config(getattr(args, "config", None)).sessions.root_path
    return SessionStore(Path(root))


def _fail(message: str) -> int:
    log.error("%s", message)
    return 1


def _cell(value: float, width: int, decimals: int) -> str:
    """A number right-aligned in `width`, or "–" when the value does not exist (no strike)."""
    from robota_gui.storage.records import format_value

    return f"{format_value(value, f'.{decimals}f'):>{width}}"


def _status(is_open: bool, is_active: bool) -> str:
    if is_active:
        return "recording"
    return "UNCLOSED" if is_open else "closed"


def _shown(text: object, max_chars: int = 200) -> str:
    """Text from a session as the terminal gets it: no control character (an ANSI escape in a
    crafted session must not drive the terminal), one line, bounded."""
    from robota_gui.storage.records import printable

    return printable(text, max_chars)


def cmd_sessions_list(args: argparse.Namespace) -> int:
    from robota_gui.storage import StorageError

    try:
        store = _store(args)
        summaries = store.list()
    except StorageError as exc:
        return _fail(str(exc))
    if not summaries:
        print(f"no sessions in {store.root}")
        return 0
    header = (
        "ID",
        "KIND",
        "SUBJECT",
        "OPERATOR",
        "CREATED (UTC)",
        "TRIALS",
        "HITS",
        "HIT%",
        "FLAGS",
        "STATUS",
    )
    rows = []
    for s in summaries:
        flags = ",".join(f for f, on in (("pilot", s.pilot), ("synthetic", s.synthetic)) if on)
        if s.problems:
            flags = ",".join(filter(None, (flags, f"{len(s.problems)} problem(s)")))
        rows.append(
            (
                s.session_id,
                _shown(s.kind, 20),
                _shown(s.subject_id, 40) or "-",
                _shown(s.operator, 40) or "-",
                _shown(s.created_at[:19].replace("T", " ")) or "-",
                str(s.n_trials),
                str(s.n_hits),
                "-" if s.hit_rate is None else f"{100 * s.hit_rate:.0f}",
                flags or "-",
                _status(s.is_open, s.is_active),
            )
        )
    widths = [max(len(r[i]) for r in (header, *rows)) for i in range(len(header))]
    for row in (header, *rows):
        print("  ".join(v.ljust(w) for v, w in zip(row, widths, strict=True)).rstrip())
    unclosed = [s.session_id for s in summaries if s.is_open and not s.is_active]
    if unclosed:
        print(
            f"\n{len(unclosed)} session(s) were not closed (a crash?): resume them in the app "
            "or run 'robota-gui sessions close ID'"
        )
    return 0


def cmd_sessions_show(args: argparse.Namespace) -> int:
    from robota_gui.storage import StorageError

    try:
        session = _store(args).load(args.session_id)
    except StorageError as exc:
        return _fail(str(exc))
    meta = session.meta
    s = session.summary()
    print(f"session   {session.session_id}  ({_shown(session.path, 1000)})")
    print(
        f"status    {_status(session.is_open, session.is_active)}"
        + (f" at {_shown(session.closed_at)}" if session.closed_at else "")
    )
    if meta is not None:
        print(
            f"kind      {meta.kind}{'  PILOT' if meta.pilot else ''}"
            f"{'  SYNTHETIC (simulated volunteer)' if meta.synthetic else ''}"
        )
        print(f"subject   {_shown(meta.subject_id) or '-'}")
        print(f"operator  {_shown(meta.operator) or '-'}")
        print(f"created   {meta.created_at}")
        print(f"app       {_shown(meta.app_version) or '-'}   schema {meta.schema_version}")
        robot = meta.robot
        if robot:
            print(
                f"robot     {_shown(robot.get('model', '?'), 60)} serial "
                f"{_shown(robot.get('serial_number', '?'), 60)}"
                f" firmware {_shown(robot.get('firmware_version', '?'), 60)}"
            )
        if meta.rng_seed is not None:
            print(f"rng seed  {meta.rng_seed}")
        if meta.notes:
            print(f"notes     {_shown(meta.notes, 2000)}")
    rate = "-" if s.hit_rate is None else f"{100 * s.hit_rate:.1f}%"
    print(
        f"trials    {s.n_trials}: {s.n_hits} hit, {s.n_misses} miss, {s.n_aborted} aborted, "
        f"{s.n_discarded} discarded; hit rate {rate}"
    )
    if args.trials and session.trials:
        print()
        print(
            "  #  STARTED (UTC)            SPEED  DELAY_MS  THETA1  THETA2  OUTCOME  SOURCE"
            "    FITNESS  NOTE"
        )
        for t in session.trials:
            fitness = "-" if t.fitness is None else f"{t.fitness:.3f}"
            note = _shown(
                "; ".join(
                    filter(
                        None, (t.reason, f"DISCARDED: {t.discard_reason}" if t.discarded else "")
                    )
                ),
                400,
            )
            print(
                f"{t.trial_index:3d}  {t.started_at:<24} {_cell(t.speed, 5, 2)}  "
                f"{_cell(t.delay_ms, 8, 1)}  {_cell(t.theta1_deg, 6, 1)}  "
                f"{_cell(t.theta2_deg, 6, 1)}  {t.outcome:<7}  "
                f"{t.outcome_source:<8}  {fitness:>7}  {note}"
            )
    for p in session.problems:
        print(f"PROBLEM   {_shown(p, 1000)}")
    for w in session.warnings:
        print(f"warning   {_shown(w, 1000)}")
    if session.torn_files:
        print(f"set aside {_shown(', '.join(session.torn_files), 1000)}")
    return 1 if session.problems else 0


def cmd_sessions_close(args: argparse.Namespace) -> int:
    from robota_gui.storage import StorageError

    try:
        before = _store(args).load(args.session_id)
        after = _store(args).close_session(args.session_id)
    except StorageError as exc:
        return _fail(str(exc))
    if not before.is_open:
        print(f"session {args.session_id} was already closed; nothing was changed")
    else:
        print(f"session {args.session_id} closed with {len(after.trials)} trial(s)")
        if before.torn_tail:
            print(f"  an unfinished last line ({len(before.torn_tail)} bytes) was set aside")
        if before.orphan_samples:
            print(f"  {len(before.orphan_samples)} orphan samples file(s) moved to recovered/")
    return 0


def cmd_export(args: argparse.Namespace) -> int:
    from robota_gui.progress import Progress
    from robota_gui.storage import ExportFilters, StorageError, export_csv

    filters = ExportFilters(
        subjects=tuple(args.subject),
        kinds=tuple(args.kind),
        include_pilot=args.include_pilot,
        since=args.since,
        until=args.until,
    )
    bar: list[Progress] = []  # made at the first call: the number of sessions is known then

    def progress(n_done: int, n_total: int) -> None:
        if not bar:
            bar.append(Progress("exporting", n_total, unit="session", leave=False))
        bar[0].update(n_done)

    try:
        store = _store(args)
        report = export_csv(
            store,
            args.session_ids or None,
            args.out,
            filters,
            overwrite=args.force,
            progress=progress,
            is_text_raw=getattr(args, "raw_text", False),
        )
    except StorageError as exc:
        return _fail(str(exc))
    finally:
        for b in bar:
            b.close()  # on a terminal the bar gives way to the result
    for line in _skipped_words(store, report.skipped, filters, is_named=bool(args.session_ids)):
        print(line, file=sys.stderr)
    for w in report.warnings:
        log.warning("%s", w)
    if not report.ok:
        log.error("nothing was exported:\n%s", "\n".join(f"  - {p}" for p in report.problems))
        return 1
    print(
        f"wrote {report.n_rows} trial(s) from {len(report.session_ids)} session(s) to "
        f"{report.out_path}"
    )
    return 0


def _skipped_words(
    store: Any, skipped: Sequence[tuple[str, str]], filters: Any, *, is_named: bool
) -> list[str]:
    """What to say of the sessions left out: each one named on the command line, with why;
    without names only the pilot sessions the filters would otherwise have exported (the
    sessions of other subjects or kinds were never candidates: saying so for each one buried
    the result)."""
    if is_named:
        return [f"skipped {sid}: {why}" for sid, why in skipped]
    from dataclasses import replace

    from robota_gui.storage import StorageError

    with_pilots = replace(filters, include_pilot=True)
    pilots: list[tuple[str, str]] = []
    for sid, why in skipped:
        if not why.startswith("pilot"):
            continue
        try:
            meta = store.load(sid).meta
        except StorageError:
            continue
        if meta is not None and with_pilots.excludes(meta) is None:
            pilots.append((sid, why))
    return [f"skipped {sid}: {why}" for sid, why in pilots]
