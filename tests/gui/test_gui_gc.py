"""Cyclic garbage is collected on the GUI thread only (robota_gui.gui.gui_gc)."""

from __future__ import annotations

import gc
import threading
from typing import ClassVar


class _Cycle:
    """Records the thread that finalised it; part of a reference cycle."""

    died_in: ClassVar[list[str]] = []

    def __init__(self) -> None:
        self.me = self

    def __del__(self) -> None:
        _Cycle.died_in.append(threading.current_thread().name)


def test_cycles_made_in_a_worker_thread_die_on_the_gui_thread(qtbot, _collect_on_the_gui_thread):
    from robota_gui.gui.gui_gc import GuiThreadCollector

    session_collector = _collect_on_the_gui_thread
    collector = GuiThreadCollector(interval_ms=20)
    try:
        # The session fixture already runs one; either way automatic collection is off.
        assert not gc.isenabled()
        # Either timer may be first to see the counts pass the threshold: count both.
        collections_before = session_collector.n_collections + collector.n_collections
        _Cycle.died_in.clear()
        threshold0 = gc.get_threshold()[0]

        def churn() -> None:
            # Far past the generation-0 threshold: automatic GC would collect in here.
            for _ in range(20 * threshold0):
                _Cycle()

        worker = threading.Thread(target=churn, name="churn")
        worker.start()
        worker.join(10)
        assert not worker.is_alive()
        assert "churn" not in _Cycle.died_in
        # The timer collects them on the GUI thread...
        qtbot.waitUntil(lambda: len(_Cycle.died_in) >= threshold0, timeout=10000)
        assert session_collector.n_collections + collector.n_collections > collections_before
        # ...but one being built while a collection ran moved to an older generation,
        # which the thresholds may leave for later: collect the rest here, then count.
        gc.collect()
        assert len(_Cycle.died_in) == 20 * threshold0
        assert set(_Cycle.died_in) == {threading.main_thread().name}, set(_Cycle.died_in)
    finally:
        collector.stop()
    assert not gc.isenabled()  # the session's collector is still on: it stays off
