"""The Data tab: browse recorded sessions (filter, multi-select) and analyse the selection: its
trials, the v against ΔT scatter (Fig 4), Table I, the Fitness Gaussian in 1-D and 2-D (Fig 6),
CSV / PNG / SVG export, a trial's samples replayed; CSV export and demo data run off the GUI
thread.

Over 800 lines on purpose: one tab's widgets and their slots; the listing, export, replay,
figures and statistics it shows are in storage, experiments and gui modules of their own.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any, NamedTuple

import pyqtgraph as pg
from PySide6.QtCore import Qt, QTimer
from PySide6.QtWidgets import (
    QAbstractItemView,
    QCheckBox,
    QComboBox,
    QFileDialog,
    QHBoxLayout,
    QHeaderView,
    QLabel,
    QLineEdit,
    QProgressBar,
    QPushButton,
    QSpinBox,
    QSplitter,
    QTableWidget,
    QTableWidgetItem,
    QTabWidget,
    QVBoxLayout,
    QWidget,
)

from robota_gui.experiments.demo_data import DemoDataRequest, generate_demo_data
from robota_gui.experiments.session_stats import TrialArrays, decided_trials, table1
from robota_gui.gui.figures import export_plot, thin
from robota_gui.gui.fitness_view import FitnessView
from robota_gui.gui.generator_worker import GeneratorWorker
from robota_gui.gui.stats_table import Table1View
from robota_gui.gui.trial_replay import TrialReplay
from robota_gui.gui.trial_table import HIT_BRUSH, MISS_BRUSH, TrialTable
from robota_gui.storage import (
    ExportFilters,
    ExportProgress,
    ExportReport,
    SessionStore,
    SessionSummary,
    StorageError,
    TrialRecord,
    export_csv,
    iter_export_csv,
)
from robota_gui.storage.folder_signature import FolderSignature, folder_signature
from robota_gui.storage.records import printable
from robota_gui.storage.session_folder import make_private_dir
from robota_gui.user_dirs import default_output_dir

BROWSER_COLUMNS = (
    "session", "kind", "subject", "date", "trials", "hit rate", "pilot", "state", "synthetic",
)  # fmt: skip
POLL_MS = 50
#: The folder beside the sessions folder where export and plot dialogs open first.
EXPORTS_FOLDER = "exports"
#: How often the shown tab looks for sessions added, grown or closed on disk (a stat per file).
FOLDER_POLL_MS = 1000
#: Selections with more trials than this load in a worker thread (about 0.3 s per 100 000).
LOAD_IN_THREAD_ABOVE_TRIALS = 20_000


class Fig4Scatter(pg.PlotWidget):
    """v (x) against ΔT (y) of the selected decided trials: hits blue, misses red (Fig 4)."""

    def __init__(self, parent=None) -> None:
        super().__init__(parent, background="w")
        item = self.getPlotItem()
        item.setTitle("v against ΔT of the selection (Fig 4)", color="k")
        item.setLabel("bottom", "launch speed v")
        item.setLabel("left", "ΔT (ms)")
        item.showGrid(x=True, y=True, alpha=0.25)
        item.addLegend(offset=(8, 8))
        self.hits = pg.ScatterPlotItem(size=9, brush=pg.mkBrush(HIT_BRUSH), pen=None, name="hit")
        self.misses = pg.ScatterPlotItem(
            size=8, brush=pg.mkBrush(MISS_BRUSH), pen=None, symbol="x", name="miss"
        )
        item.addItem(self.misses)
        item.addItem(self.hits)
        self.setMinimumSize(260, 220)

    def set_trials(self, decided: TrialArrays) -> None:
        t = decided.with_delay()  # a trial without a strike has no ΔT, so no point here
        hits, misses = thin(t.is_hit), thin(~t.is_hit)
        self.hits.setData(t.speed[hits], t.delay_ms[hits])
        self.misses.setData(t.speed[misses], t.delay_ms[misses])
        title = "v against ΔT of the selection (Fig 4)"
        if hits.size + misses.size < t.n:
            title += f": {hits.size + misses.size} of {t.n} trials drawn, evenly spread"
        if t.n < decided.n:
            title += f" ({decided.n - t.n} without a strike not drawn)"
        self.getPlotItem().setTitle(title, color="k")
        top = max(1000.0, float(t.delay_ms.max()) * 1.05) if t.n else 1000.0
        self.getPlotItem().setXRange(0.0, 1.0, padding=0.02)
        self.getPlotItem().setYRange(0.0, top, padding=0.02)


class _Listed(NamedTuple):
    """A listing done off the GUI thread: the folder's signature it was made at and the
    summaries (None when the signature had not changed: nothing was listed)."""

    signature: FolderSignature
    summaries: tuple[SessionSummary, ...] | None
    error: str
    cpu_s: float  # what looking (and listing) cost the worker thread


def _list_sessions(store: SessionStore, last: FolderSignature | None) -> _Listed:
    """The worker's job: the folder's signature (a stat per session), then the listing
    unless the signature equals `last`. Never run on the GUI thread."""
    t0 = time.thread_time()
    signature = folder_signature(store.root)
    if last is not None and signature == last:
        return _Listed(signature, None, "", time.thread_time() - t0)
    try:
        summaries = tuple(store.list())
    except StorageError as exc:
        return _Listed(signature, (), f"Cannot read the sessions folder: {exc}", 0.0)
    return _Listed(signature, summaries, "", time.thread_time() - t0)


class DataTab(QWidget):
    """The Data tab. `store` defaults to `services.store` (tests hand in their own). Listing
    the sessions runs on a worker thread: `refresh()` and `follow_folder()` start it, the
    browser changes when it is done (`is_listing` says it is under way)."""

    def __init__(self, services, parent=None, *, store: SessionStore | None = None) -> None:
        super().__init__(parent)
        self.services = services
        self.store = store if store is not None else services.store
        self.summaries: list[SessionSummary] = []
        self.list_worker: GeneratorWorker | None = None
        self._list_again: bool | None = None  # after this listing: None, or force (True)
        #: Listings done (store.list() called), for the window's tests and the status.
        self.n_listings = 0
        self.selected_ids: list[str] = []
        self._problems_shown = ""  # the status text that lists the selection's problems
        self.trials: tuple[TrialRecord, ...] = ()
        self.trial_sessions: tuple[str, ...] = ()  # session id of each row of `trials`
        self.arrays: TrialArrays = decided_trials(())
        self.worker: GeneratorWorker | None = None
        self.export_worker: GeneratorWorker | None = None
        self.load_worker: GeneratorWorker | None = None
        #: Selections with more trials than this load in a worker thread.
        self.load_in_thread_above_trials = LOAD_IN_THREAD_ABOVE_TRIALS
        self._export_path = ""
        self._dialog_dir = ""  # the folder of the last export or plot saved

        # --- browser
        self.filter_edit = QLineEdit()
        self.filter_edit.setPlaceholderText("filter: subject, session id or notes")
        self.kind_combo = QComboBox()
        self.kind_combo.addItems(["all kinds", "human", "learning", "calibration"])
        self.synthetic_check = QCheckBox("synthetic")
        self.synthetic_check.setChecked(True)
        self.pilot_check = QCheckBox("pilot")
        self.pilot_check.setChecked(True)
        self.refresh_button = QPushButton("Refresh")
        self.listing_progress = QProgressBar()  # busy (no range) while a listing runs
        self.listing_progress.setRange(0, 0)
        self.listing_progress.setFormat("listing…")
        self.listing_progress.setTextVisible(True)
        self.listing_progress.setMaximumWidth(120)
        self.listing_progress.setVisible(False)
        self.browser = QTableWidget(0, len(BROWSER_COLUMNS))
        self.browser.setHorizontalHeaderLabels(BROWSER_COLUMNS)
        self.browser.setEditTriggers(QAbstractItemView.EditTrigger.NoEditTriggers)
        self.browser.setSelectionBehavior(QAbstractItemView.SelectionBehavior.SelectRows)
        self.browser.setSelectionMode(QAbstractItemView.SelectionMode.ExtendedSelection)
        self.browser.verticalHeader().setVisible(False)
        self.browser.horizontalHeader().setSectionResizeMode(
            QHeaderView.ResizeMode.ResizeToContents
        )
        self.browser.setSortingEnabled(False)
        self.select_all_button = QPushButton("Select all shown")
        self.export_button = QPushButton("Export selection to CSV…")
        self.raw_text_check = QCheckBox("formulas as typed")
        self.raw_text_check.setToolTip(
            "Write text that starts with =, +, - or @ as it is. Off (the default), such text "
            "gets a leading ' so a spreadsheet shows it instead of running it as a formula; "
            "read_csv() takes the ' off again."
        )
        self.export_progress = QProgressBar()
        self.export_progress.setMinimumWidth(180)  # room for "n of m sessions"
        self.export_progress.setVisible(False)
        self.demo_subjects = QSpinBox()
        self.demo_subjects.setRange(1, 50)
        self.demo_subjects.setValue(13)
        self.demo_trials = QSpinBox()
        self.demo_trials.setRange(1, 100)
        self.demo_trials.setValue(20)
        self.demo_button = QPushButton("Record demo data")
        self.demo_progress = QProgressBar()
        self.demo_progress.setVisible(False)
        self.status = QLabel("")
        self.status.setWordWrap(True)

        filters = QHBoxLayout()
        filters.addWidget(self.filter_edit, 1)
        filters.addWidget(self.kind_combo)
        filters.addWidget(self.synthetic_check)
        filters.addWidget(self.pilot_check)
        filters.addWidget(self.refresh_button)
        filters.addWidget(self.listing_progress)
        demo = QHBoxLayout()
        demo.addWidget(QLabel("Simulated volunteers:"))
        demo.addWidget(self.demo_subjects)
        demo.addWidget(QLabel("× trials"))
        demo.addWidget(self.demo_trials)
        demo.addWidget(self.demo_button)
        demo.addWidget(self.demo_progress, 1)
        buttons = QHBoxLayout()
        buttons.addWidget(self.select_all_button)
        buttons.addWidget(self.export_button)
        buttons.addWidget(self.raw_text_check)
        buttons.addWidget(self.export_progress, 1)
        buttons.addStretch(1)
        left = QWidget()
        lv = QVBoxLayout(left)
        lv.setContentsMargins(0, 0, 0, 0)
        lv.addLayout(filters)
        lv.addWidget(self.browser, 1)
        lv.addLayout(buttons)
        lv.addLayout(demo)
        lv.addWidget(self.status)

        # --- analysis of the selection
        self.summary_label = QLabel("Select one or more sessions.")
        self.summary_label.setWordWrap(True)
        self.trial_table = TrialTable()
        self.replay = TrialReplay()
        trials_page = QSplitter(Qt.Orientation.Horizontal)
        trials_page.addWidget(self.trial_table)
        trials_page.addWidget(self.replay)
        trials_page.setSizes([520, 420])
        self.scatter = Fig4Scatter()
        self.table1 = Table1View()
        self.fitness = FitnessView()
        self.pages = QTabWidget()
        self.pages.addTab(trials_page, "Trials && replay")
        for page, title, term in (
            (self.scatter, "Speed against timing", "v against ΔT, as Fig 4 of the paper"),
            (self.table1, "Hits and misses in numbers", "Table I of the paper"),
            (self.fitness, "Where the hits lie", "The Fitness Gaussian (section II-F, Fig 6)"),
        ):
            self.pages.addTab(page, title)
            self.pages.setTabToolTip(self.pages.count() - 1, term)
        self.save_plot_button = QPushButton("Save plot as PNG/SVG…")
        right = QWidget()
        rv = QVBoxLayout(right)
        rv.setContentsMargins(0, 0, 0, 0)
        rv.addWidget(self.summary_label)
        rv.addWidget(self.pages, 1)
        prow = QHBoxLayout()
        prow.addStretch(1)
        prow.addWidget(self.save_plot_button)
        rv.addLayout(prow)

        split = QSplitter(Qt.Orientation.Horizontal)
        split.addWidget(left)
        split.addWidget(right)
        split.setSizes([560, 760])
        layout = QVBoxLayout(self)
        layout.addWidget(split)

        self.filter_edit.textChanged.connect(self._fill_browser)
        self.kind_combo.currentIndexChanged.connect(self._fill_browser)
        self.synthetic_check.toggled.connect(self._fill_browser)
        self.pilot_check.toggled.connect(self._fill_browser)
        self.refresh_button.clicked.connect(self.refresh)
        self.select_all_button.clicked.connect(self.browser.selectAll)
        self.browser.itemSelectionChanged.connect(self._on_selection)
        self.trial_table.selectionModel().selectionChanged.connect(
            lambda *_: self._on_trial_selected()
        )
        self.export_button.clicked.connect(self._on_export_clicked)
        self.save_plot_button.clicked.connect(self._on_save_plot_clicked)
        self.demo_button.clicked.connect(self._on_demo_clicked)
        self._timer = QTimer(self)
        self._timer.setInterval(POLL_MS)
        self._timer.timeout.connect(self._poll_worker)
        self._export_timer = QTimer(self)
        self._export_timer.setInterval(POLL_MS)
        self._load_timer = QTimer(self)
        self._load_timer.setInterval(POLL_MS)
        self._load_timer.timeout.connect(self._poll_load)
        self._list_timer = QTimer(self)
        self._list_timer.setInterval(POLL_MS)
        self._list_timer.timeout.connect(self._poll_listing)
        self._export_timer.timeout.connect(self._poll_export)
        # The browser follows the sessions folder by itself (sessions recorded in the Human
        # session tab, by `robota-gui demo-data` or by another machine on a shared folder).
        self._folder_signature: FolderSignature = ()
        self._is_selection_stale = False
        self._folder_timer = QTimer(self)
        self._folder_timer.setInterval(FOLDER_POLL_MS)
        self._folder_timer.timeout.connect(self.follow_folder)
        self.refresh()

    def showEvent(self, event) -> None:  # Qt override
        super().showEvent(event)
        self.follow_folder()
        self._folder_timer.start()

    def hideEvent(self, event) -> None:  # Qt override
        super().hideEvent(event)
        self._folder_timer.stop()

    def follow_folder(self) -> bool:
        """Look (on the worker thread) whether the folder changed since the last listing, and
        list it again if so; a selected session that changed is loaded again. False when a
        listing is already under way (it is looked at again after it)."""
        return self._start_listing(force=False)

    # ------------------------------------------------------------------ browser
    def refresh(self) -> None:
        """List the sessions again, on the worker thread; the browser follows when done."""
        self._start_listing(force=True)

    @property
    def is_listing(self) -> bool:
        return self.list_worker is not None

    def _start_listing(self, *, force: bool) -> bool:
        if self.list_worker is not None:  # one at a time; the newest wish runs after it
            self._list_again = bool(self._list_again) or force
            return False
        store = self.store
        last = None if force else self._folder_signature

        def factory(stop):
            yield _list_sessions(store, last)

        self.list_worker = GeneratorWorker(factory, self)
        self.listing_progress.setVisible(True)
        self.list_worker.start()
        self._list_timer.start()
        return True

    def _poll_listing(self) -> None:
        w = self.list_worker
        if w is None or w.isRunning() or not w.isFinished():
            return
        self._list_timer.stop()
        self.list_worker = None
        listed = w.latest()
        if w.error or not isinstance(listed, _Listed):
            self.status.setText(f"Listing the sessions failed: {w.error}")
        else:
            # A big archive costs a stat per session each look: look less often then, so
            # following the folder never takes more than a tenth of a CPU.
            self._folder_timer.setInterval(max(FOLDER_POLL_MS, int(10_000 * listed.cpu_s)))
            if listed.summaries is not None:
                self._show_listing(listed)
        again, self._list_again = self._list_again, None
        if again is not None:
            self._start_listing(force=again)
        else:
            self.listing_progress.setVisible(False)

    def _show_listing(self, listed: _Listed) -> None:
        before = {entry[0]: entry for entry in self._folder_signature}
        now = {entry[0]: entry for entry in listed.signature}
        # A selected session that changed is loaded again, with its new trials.
        self._is_selection_stale = any(before.get(i) != now.get(i) for i in self.selected_ids)
        self._folder_signature = listed.signature
        self.summaries = list(listed.summaries or ())
        self.n_listings += 1
        if listed.error:
            self.status.setText(listed.error)
        self._fill_browser()

    def visible_summaries(self) -> list[SessionSummary]:
        text = self.filter_edit.text().strip().lower()
        kind = self.kind_combo.currentText()
        out = []
        for s in self.summaries:
            if kind != "all kinds" and s.kind != kind:
                continue
            if s.synthetic and not self.synthetic_check.isChecked():
                continue
            if s.pilot and not self.pilot_check.isChecked():
                continue
            if text and text not in f"{s.session_id} {s.subject_id} {s.operator}".lower():
                continue
            out.append(s)
        return out

    def _fill_browser(self) -> None:
        keep = set(self.selected_ids)
        shown = self.visible_summaries()
        self.browser.blockSignals(True)
        self.browser.clearSelection()
        self.browser.setRowCount(len(shown))
        for row, s in enumerate(shown):
            rate = "–" if s.hit_rate is None else f"{s.hit_rate:.0%}"
            state = "active" if s.is_active else ("open" if s.is_open else "closed")
            if s.problems:  # said in the list too, before anyone selects it
                state += f", {len(s.problems)} problem(s)"
            cells = (
                s.session_id, s.kind, s.subject_id, s.created_at[:16].replace("T", " "),
                str(s.n_trials), rate, "yes" if s.pilot else "", state,
                "synthetic" if s.synthetic else "",
            )  # fmt: skip
            for col, text in enumerate(cells):
                item = QTableWidgetItem(printable(text, 200))
                item.setData(Qt.ItemDataRole.UserRole, s.session_id)
                if s.problems:
                    item.setToolTip("\n".join(printable(p, 300) for p in s.problems[:20]))
                self.browser.setItem(row, col, item)
            if s.session_id in keep:
                self.browser.selectRow(row)
        self.browser.blockSignals(False)
        self._on_selection()

    def select_sessions(self, session_ids: Sequence[str]) -> None:
        """Select these sessions in the browser (those not shown by the filters are ignored)."""
        wanted = set(session_ids)
        self.browser.blockSignals(True)
        self.browser.clearSelection()
        mode = self.browser.selectionMode()
        self.browser.setSelectionMode(QAbstractItemView.SelectionMode.MultiSelection)
        for row in range(self.browser.rowCount()):
            if self.browser.item(row, 0).text() in wanted:
                self.browser.selectRow(row)
        self.browser.setSelectionMode(mode)
        self.browser.blockSignals(False)
        self._on_selection()

    def _on_selection(self) -> None:
        rows = sorted({i.row() for i in self.browser.selectedIndexes()})
        ids = [self.browser.item(r, 0).text() for r in rows]
        is_shown = ids == self.selected_ids and (self.trials or self.is_loading)
        if is_shown and not self._is_selection_stale:
            return
        self._is_selection_stale = False
        self.selected_ids = ids
        if self.load_worker is not None:
            self.load_worker.request_stop()  # its result is for an older selection
        wanted = set(ids)
        n_trials = sum(s.n_trials for s in self.summaries if s.session_id in wanted)
        if n_trials <= self.load_in_thread_above_trials:
            self._show_selection(_load_sessions(self.store, ids, lambda: False))
            return
        # Big selections load in a worker thread (about 0.3 s per 100 000 trials): the window
        # stays responsive and says what it is doing; the analysis follows when it is done.
        store, chosen = self.store, tuple(ids)

        def factory(stop):
            yield from _iter_load_sessions(store, chosen, stop)

        self.load_worker = GeneratorWorker(factory, self)
        self.summary_label.setText(f"Loading {len(ids)} session(s), {n_trials} trials…")
        self.load_worker.start()
        self._load_timer.start()

    @property
    def is_loading(self) -> bool:
        return self.load_worker is not None and self.load_worker.isRunning()

    def _poll_load(self) -> None:
        w = self.load_worker
        if w is None:
            self._load_timer.stop()
            return
        item = w.latest()
        if w.isRunning() or not w.isFinished():
            if isinstance(item, tuple) and len(item) == 2:
                done, total = item
                self.summary_label.setText(f"Loading… {done} of {total} session(s)")
            return
        self._load_timer.stop()
        self.load_worker = None
        if w.is_stop_requested:
            return  # superseded by a newer selection, already shown
        if w.error:
            self.status.setText(f"Loading the sessions failed: {w.error}")
        elif isinstance(item, _Loaded):
            self._show_selection(item)

    def _show_selection(self, loaded: _Loaded) -> None:
        self.trials = loaded.trials
        self.trial_sessions = loaded.owners
        self.arrays = loaded.arrays
        self._update_analysis()
        shown = _problems_line(loaded.problems)
        if shown or self.status.text() == self._problems_shown:
            self.status.setText(shown)  # a healthy selection clears the last one's problems
            self.status.setToolTip("\n".join(printable(p, 500) for p in loaded.problems[:50]))
        self._problems_shown = shown

    # ------------------------------------------------------------------ analysis
    def _update_analysis(self) -> None:
        a = self.arrays
        if not self.selected_ids:
            self.summary_label.setText("Select one or more sessions.")
        else:
            rate = "–" if not a.n else f"{a.hit_rate:.1%}"
            self.summary_label.setText(
                f"{len(self.selected_ids)} session(s), {len(self.trials)} trials, {a.n} decided, "
                f"{a.n_hits} hits ({rate})."
            )
        self.trial_table.set_trials(self.trials)
        self.scatter.set_trials(a)
        self.table1.set_stats(table1(a))
        self.fitness.set_trials(a.with_delay())  # its points are (ΔT) and (ΔT, v)
        self.replay.clear()

    def _on_trial_selected(self) -> None:
        rows = self.trial_table.selectionModel().selectedRows()
        if not rows:
            return
        self.replay_trial(rows[0].row())

    def replay_trial(self, row: int) -> None:
        """Load the samples of the selection's `row`-th trial into the replay view."""
        if not 0 <= row < len(self.trials):
            return
        t = self.trials[row]
        sid = self.trial_sessions[row]
        title = f"{sid} trial {t.trial_index} ({t.outcome})"
        if not t.samples_file:
            self.replay.clear(f"{title}: no samples were recorded for this trial.")
            return
        try:
            samples = self.store.load_samples(sid, t.trial_index)
        except StorageError as exc:
            self.replay.clear(f"{title}: {exc}")
            return
        self.replay.set_samples(samples, title)

    # ------------------------------------------------------------------ export
    # The operator picked these sessions: pilots included (the CLI leaves them out unless
    # asked, as there the selection is by filters).
    _EXPORT_FILTERS = ExportFilters(include_pilot=True)

    def export_selection(self, path: str | Path) -> str:
        """Export the selected sessions to CSV (`robota-gui export` format) on the calling
        thread and return a message; the button uses `start_export` instead."""
        if not self.selected_ids:
            return "Select the sessions to export first."
        try:
            report = export_csv(
                self.store,
                self.selected_ids,
                path,
                self._EXPORT_FILTERS,
                overwrite=True,
                is_text_raw=self.raw_text_check.isChecked(),
            )
        except StorageError as exc:
            return f"Export failed: {exc}"
        return _export_message(report, path)

    @property
    def is_exporting(self) -> bool:
        return self.export_worker is not None and self.export_worker.isRunning()

    def start_export(self, path: str | Path) -> None:
        """Export the selection to CSV in a worker thread (a big export takes seconds): the
        button is disabled meanwhile, a bar shows the sessions done, the status says how it
        ended."""
        if self.is_exporting:
            return
        if not self.selected_ids:
            self.status.setText("Select the sessions to export first.")
            return
        store, ids, filters = self.store, tuple(self.selected_ids), self._EXPORT_FILTERS
        is_text_raw = self.raw_text_check.isChecked()

        def factory(stop):
            # Closing the generator (the worker does so on a stop) deletes its temporary file.
            return iter_export_csv(
                store, ids, path, filters, overwrite=True, is_text_raw=is_text_raw
            )

        self._export_path = str(path)
        self.status.setStyleSheet("")
        self.export_worker = GeneratorWorker(factory, self)
        self.export_button.setEnabled(False)
        self.export_progress.setRange(0, len(ids))
        self.export_progress.setValue(0)
        self.export_progress.setFormat("%v of %m sessions")
        self.export_progress.setVisible(True)
        self.status.setText(f"Exporting… 0 of {len(ids)} sessions")
        self.export_worker.start()
        self._export_timer.start()

    def _poll_export(self) -> None:
        w = self.export_worker
        if w is None:
            self._export_timer.stop()
            return
        item = w.latest()
        if isinstance(item, ExportProgress):
            self.export_progress.setValue(item.n_sessions_done)
            self.status.setText(
                f"Exporting… {item.n_sessions_done} of {item.n_sessions} sessions "
                f"({item.n_rows_done} trials so far)"
            )
        if w.isRunning() or not w.isFinished():
            return
        self._export_timer.stop()
        self.export_button.setEnabled(True)
        self.export_progress.setVisible(False)
        if w.error:
            self.status.setText(f"Export failed: {w.error}")
        elif isinstance(item, ExportReport):
            self.status.setText(_export_message(item, self._export_path))
            if item.ok and item.warnings:
                self.status.setStyleSheet(_WARNING_STYLE)
        else:
            self.status.setText("Export stopped; no file was written.")

    def current_plot(self) -> pg.PlotWidget | None:
        page = self.pages.currentWidget()
        if page is self.scatter:
            return self.scatter
        if page is self.fitness:
            return self.fitness.plot_2d if self.fitness.separations.get(2) else self.fitness.plot_1d
        return None

    def save_plot(self, path: str | Path, plot: pg.PlotWidget | None = None) -> str:
        plot = plot or self.current_plot() or self.scatter
        try:
            export_plot(plot, path)
        except (ValueError, OSError) as exc:
            return f"Saving the plot failed: {exc}"
        return f"Saved the plot to {path}."

    def _on_export_clicked(self) -> None:
        path, _ = QFileDialog.getSaveFileName(
            self, "Export trials", self.dialog_path("trials.csv"), "CSV (*.csv)"
        )
        if path:
            self._dialog_dir = str(Path(path).parent)
            self.start_export(path)

    def dialog_path(self, file_name: str) -> str:
        """Where a save dialog opens: the folder last saved to, else `exports/` in the user's
        data folder (made if need be), never the folder the app happened to start in, nor
        beside a sessions folder that is `./sessions` in a checkout (issue 25 item 10). Not
        the sessions folder itself: an export is refused there, so a file in it is never
        taken for a session."""
        if self._dialog_dir:
            return str(Path(self._dialog_dir) / file_name)
        exports = default_output_dir(EXPORTS_FOLDER)
        try:
            make_private_dir(exports, parents=True)  # exports hold volunteers' data too
        except OSError:
            exports = Path(self.store.root).parent
        return str(exports / file_name)

    def _on_save_plot_clicked(self) -> None:
        path, _ = QFileDialog.getSaveFileName(
            self,
            "Save plot",
            self.dialog_path("plot.png"),
            "PNG image (*.png);;SVG drawing (*.svg)",
        )
        if path:
            self._dialog_dir = str(Path(path).parent)
            self.status.setText(self.save_plot(path))

    # ------------------------------------------------------------------ demo data
    def set_read_only(self, reason: str) -> None:
        """Another window records into this sessions folder: browse and export only."""
        self.demo_button.setEnabled(False)
        self.demo_button.setToolTip(reason)

    @property
    def is_busy(self) -> bool:
        return self.worker is not None and self.worker.isRunning()

    def start_demo_data(self, request: DemoDataRequest) -> None:
        if self.is_busy:
            return
        store = self.store

        def factory(stop):
            return generate_demo_data(store, request, stop)

        self.worker = GeneratorWorker(factory, self)
        self._demo_total = request.n_subjects * request.n_trials
        self._demo_subject = -1
        self.demo_subjects.setValue(request.n_subjects)
        self.demo_trials.setValue(request.n_trials)
        self.demo_progress.setRange(0, self._demo_total)
        self.demo_progress.setValue(0)
        self.demo_progress.setVisible(True)
        self.demo_button.setText("Stop")
        self.status.setText("Recording demo data (simulated volunteers on a simulated robot)…")
        self.worker.start()
        self._timer.start()

    def _on_demo_clicked(self) -> None:
        if self.is_busy:
            assert self.worker is not None
            self.worker.request_stop()
            self.status.setText("Stopping after the current trial…")
            return
        self.start_demo_data(
            DemoDataRequest(self.demo_subjects.value(), self.demo_trials.value(),
                            seed=int(time.time()) % 100000)
        )  # fmt: skip

    def _poll_worker(self) -> None:
        w = self.worker
        if w is None:
            self._timer.stop()
            return
        p = w.latest()
        if p is not None and p.subject_index != self._demo_subject:
            self._demo_subject = p.subject_index
            self.refresh()  # the new volunteer's session shows up while it is recorded
        if p is not None:
            self.demo_progress.setValue(p.subject_index * p.n_trials + p.n_trials_done)
            self.status.setText(
                f"Volunteer {p.subject_id} ({p.subject_index + 1}/{p.n_subjects}): "
                f"{p.n_trials_done}/{p.n_trials} trials, {p.n_hits} hits"
            )
        if not w.isRunning() and w.isFinished():
            self._timer.stop()
            self.demo_button.setText("Record demo data")
            self.demo_progress.setVisible(False)
            self.status.setText(
                f"Demo data failed: {w.error}" if w.error else "Demo data recorded."
            )
            self.refresh()

    def shutdown(self) -> None:
        for worker in (self.worker, self.export_worker, self.load_worker, self.list_worker):
            if worker is not None:
                worker.request_stop()
                worker.wait(30000)
        self._timer.stop()
        self._export_timer.stop()
        self._load_timer.stop()
        self._list_timer.stop()
        self._folder_timer.stop()


def _problems_line(problems: Sequence[str], max_chars: int = 80) -> str:
    """The first problem, cut to one line of the status (the status row has room for one;
    the label's tooltip lists them all)."""
    if not problems:
        return ""
    more = f" (+{len(problems) - 1} more: hover to read)" if len(problems) > 1 else ""
    return printable(problems[0], max_chars - len(more)) + more


class _Loaded(NamedTuple):
    """The trials of a selection, each with its session id, and what could not be read."""

    trials: tuple[TrialRecord, ...]
    owners: tuple[str, ...]
    problems: tuple[str, ...]
    arrays: TrialArrays  # the decided trials as arrays, built where the loading ran


def _iter_load_sessions(
    store: SessionStore, ids: Sequence[str], stop: Callable[[], bool]
) -> Iterator[tuple[int, int] | _Loaded]:
    """Load the sessions one by one, yielding (done, total) after each, then the `_Loaded`."""
    trials: list[TrialRecord] = []
    owners: list[str] = []
    problems: list[str] = []
    for n, sid in enumerate(ids, 1):
        if stop():
            return
        try:
            loaded = store.load(sid)
        except StorageError as exc:
            problems.append(str(exc))
        else:
            # Damage found while reading is said on the status line: a duplicated or skipped
            # row changes the hit rate shown, and the operator must know why.
            problems.extend(f"{sid}: {p}" for p in loaded.problems)
            trials.extend(loaded.trials)
            owners.extend([sid] * len(loaded.trials))
        yield (n, len(ids))
    yield _Loaded(tuple(trials), tuple(owners), tuple(problems), decided_trials(trials))


def _load_sessions(store: SessionStore, ids: Sequence[str], stop: Callable[[], bool]) -> _Loaded:
    last: Any = _Loaded((), (), (), decided_trials(()))
    for last in _iter_load_sessions(store, ids, stop):  # noqa: B007 (the final item is the result)
        pass
    return last


#: The status line after an export that needs the operator's attention (a session not closed).
_WARNING_STYLE = "color: #e65100; font-weight: bold;"


def _export_message(report: ExportReport, path: str | Path) -> str:
    if report.problems:
        return "Export failed: " + "; ".join(report.problems)
    text = f"Exported {len(report.session_ids)} session(s), {report.n_rows} trials, to {path}."
    if report.warnings:
        text += " ⚠ Warnings: " + "; ".join(report.warnings)
    return text


def screenshot_states(tab: DataTab) -> Iterator[str]:
    """States worth a screenshot; yields a file-name stem for each. An empty sessions folder
    first gets a small synthetic cohort (recorded in the worker, as the button does)."""
    from PySide6.QtWidgets import QApplication

    tab.refresh()
    if not tab.summaries:
        tab.start_demo_data(DemoDataRequest(4, 10, seed=1, time_scale=8.0))
        yield "data_tab_recording_demo_data"
        deadline = time.monotonic() + 120.0
        while tab.is_busy and time.monotonic() < deadline:
            QApplication.processEvents()
            time.sleep(0.01)
        tab._poll_worker()
    tab.browser.selectAll()
    for index, stem in ((0, "data_tab_trials"), (1, "data_tab_fig4"), (2, "data_tab_table1"),
                        (3, "data_tab_fitness")):  # fmt: skip
        tab.pages.setCurrentIndex(index)
        if index == 0 and tab.trials:
            for row, t in enumerate(tab.trials):
                if t.samples_file:
                    tab.trial_table.selectRow(row)
                    tab.replay_trial(row)
                    tab.replay.slider.setValue(max(tab.replay.n_frames - 4, 0))
                    break
        yield stem
    # An export of the selection: with a session not closed, the status line warns.
    import tempfile

    out = Path(tempfile.mkdtemp(prefix="robota-export-")) / "trials.csv"
    tab.start_export(out)
    deadline = time.monotonic() + 60.0
    while tab.is_exporting and time.monotonic() < deadline:
        QApplication.processEvents()
        time.sleep(0.01)
    tab._poll_export()
    tab.pages.setCurrentIndex(0)
    yield "data_tab_exported"
