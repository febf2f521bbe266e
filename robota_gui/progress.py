"""Progress of a long command on stderr, with rate and ETA (tqdm): on a terminal one line
redrawn in place; piped or in a log file, one line when the work ends, never one per step.

    with Progress("learning", total=200, unit="trial") as bar:
        for snap in run:
            bar.update(snap.n_done, f"{snap.n_successes} successes")

Used by `learn` and `export`; any command can (the experiments' sweeps too).
"""

from __future__ import annotations

import logging
import os
import sys
import time
from types import TracebackType
from typing import TYPE_CHECKING, Any, TextIO

if TYPE_CHECKING:
    from tqdm import tqdm


def is_terminal(stream: TextIO) -> bool:
    try:
        return stream.isatty()
    except (AttributeError, ValueError):  # no isatty, or a closed stream
        return False


def _screen(stream: TextIO) -> tuple[int, int]:
    """The terminal's columns and rows; 80 x 24 where it says 0 (a pty nobody sized): given
    0 rows, tqdm hides the bar."""
    try:
        size = os.get_terminal_size(stream.fileno())
    except (AttributeError, OSError, ValueError):
        return 80, 24
    return size.columns or 80, size.lines or 24


class Progress:
    """`total` steps (None: not known ahead) of `unit`, labelled `label`. `update(n, note)`
    sets how many are done and a short note after the bar. `close()` (or leaving the `with`)
    ends it: on a terminal the bar stays (`leave`) or gives way to what follows; elsewhere the
    one line is written then. `enabled=False` writes nothing."""

    def __init__(
        self,
        label: str,
        total: int | None = None,
        *,
        unit: str = "it",
        enabled: bool = True,
        leave: bool = True,
        stream: TextIO | None = None,
    ) -> None:
        self.label = label
        self.total = total
        self.unit = unit
        self.n = 0
        self.note = ""
        self._is_updated = False
        self._stream = stream if stream is not None else sys.stderr
        self._enabled = enabled
        self._is_closed = False
        self._t_start = time.monotonic()
        self._bar: tqdm | None = None
        self._patched: list[logging.Handler] = []
        if enabled and is_terminal(self._stream):
            from tqdm import tqdm  # 70 ms to import: only when a bar is drawn

            ncols, nrows = _screen(self._stream)
            self._bar = tqdm(
                total=total,
                desc=label,
                unit=unit,
                file=self._stream,
                leave=leave,
                ncols=ncols,
                nrows=nrows,
                mininterval=0.2,
            )
            self._keep_log_lines_apart()

    def _keep_log_lines_apart(self) -> None:
        """A warning logged to the bar's terminal while it is drawn clears the bar, takes a
        line of its own, and the bar is drawn again below it (not glued onto the bar)."""
        from tqdm import tqdm

        for handler in logging.getLogger().handlers:
            if not isinstance(handler, logging.StreamHandler) or handler.stream is not self._stream:
                continue
            emit = handler.emit

            def apart(record: logging.LogRecord, emit: Any = emit) -> None:
                with tqdm.external_write_mode(file=self._stream):
                    emit(record)

            setattr(handler, "emit", apart)  # noqa: B010  # undone in close()
            self._patched.append(handler)

    def update(self, n: int, note: str = "") -> None:
        """`n` steps are done now (counted from the start, not added)."""
        self.n = n
        self.note = note
        self._is_updated = True
        bar = self._bar
        if bar is None:
            return
        if note != (bar.postfix or ""):
            bar.set_postfix_str(note, refresh=False)
        if n >= bar.n:
            bar.update(n - bar.n)
        else:  # counted again from fewer: redraw at n (the rate goes on from the start)
            bar.n = n
            bar.refresh()

    def restart(self, total: int | None) -> None:
        """Count again from 0 towards `total`, the rate and ETA from now (a new phase)."""
        self.total, self.n = total, 0
        self._t_start = time.monotonic()
        if self._bar is not None:
            self._bar.reset(total=total)

    def line(self) -> str:
        """The one line written when not on a terminal: count, rate and time taken."""
        from tqdm import tqdm

        return tqdm.format_meter(
            self.n,
            self.total,
            time.monotonic() - self._t_start,
            prefix=self.label,
            unit=self.unit,
            postfix=self.note or None,
            ncols=0,  # no bar: a log line is read, not watched
        )

    def close(self) -> None:
        if self._is_closed:
            return
        self._is_closed = True
        if self._bar is not None:
            for handler in self._patched:
                vars(handler).pop("emit", None)  # the class's own emit again
            self._bar.refresh()  # the last count is drawn, even inside mininterval
            self._bar.close()
        elif self._enabled and self._is_updated:
            try:
                self._stream.write(self.line() + "\n")
                self._stream.flush()
            except (OSError, ValueError):
                pass  # stderr is gone: the command's result still counts

    def __enter__(self) -> Progress:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()
