"""GUI tests need Qt; they are skipped as a whole where PySide6 is not installed.

As in the app (robota_gui.app.run_gui), cycles are collected on the GUI thread only: a widget
of a finished test collected by a teleop or learning thread deadlocks Qt against the GIL.
"""

import gc

import pytest

pytest.importorskip("PySide6")
pytest.importorskip("pytestqt")


@pytest.fixture(scope="session", autouse=True)
def _collect_on_the_gui_thread(qapp):
    from robota_gui.gui.gui_gc import GuiThreadCollector

    collector = GuiThreadCollector()
    yield collector
    collector.stop()


@pytest.fixture(autouse=True)
def _collect_each_tests_cycles_here():
    yield
    gc.collect()  # on this (the GUI) thread, after the test's fixtures are torn down
