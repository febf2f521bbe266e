"""Fixtures of the experiments' tests: volunteers played on bare physics (fast) and a small
store of sessions recorded by simulated volunteers through the real teleop path."""

from __future__ import annotations

import pytest

from robota_gui.experiments.volunteers import physics_subjects


@pytest.fixture(scope="session")
def subjects():
    """13 volunteers × 20 decided trials on bare physics (seed 0)."""
    return physics_subjects(13, 20, seed=0)
