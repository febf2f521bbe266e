"""GUI tests need Qt; they are skipped as a whole where PySide6 is not installed."""

import pytest

pytest.importorskip("PySide6")
pytest.importorskip("pytestqt")
