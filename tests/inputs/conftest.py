"""Fixtures for input tests: a running PygameJoystick on a temporary profile folder, virtual pads
attached through its SDL thread, and a poll-until helper (no fixed sleeps)."""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator

import pytest

from robota_gui.inputs import ProfileStore, PygameJoystick, VirtualJoystick


def _wait_until(predicate: Callable[[], object], timeout_s: float = 2.0) -> float:
    """Poll `predicate` until true; returns the seconds it took, fails the test on timeout."""
    t0 = time.monotonic()
    while not predicate():
        if time.monotonic() - t0 > timeout_s:
            raise AssertionError(f"condition not met within {timeout_s} s")
        time.sleep(0.0005)
    return time.monotonic() - t0


@pytest.fixture
def wait_until() -> Callable[..., float]:
    """wait_until(predicate, timeout_s=2.0): poll until true, fail on timeout."""
    return _wait_until


@pytest.fixture
def profile_store(tmp_path) -> ProfileStore:
    return ProfileStore(tmp_path / "profiles")


@pytest.fixture
def joystick(profile_store) -> Iterator[PygameJoystick]:
    js = PygameJoystick(profile_store)
    js.start()
    yield js
    js.stop()


@pytest.fixture
def attach(joystick) -> Iterator[Callable[..., VirtualJoystick]]:
    """attach(**kwargs) plugs a virtual pad into the running joystick and waits until it is seen."""
    pads: list[VirtualJoystick] = []

    def _attach(n_axes: int = 4, n_buttons: int = 8, **kwargs: object) -> VirtualJoystick:
        pad = VirtualJoystick.attach(
            n_axes, n_buttons, run_in_sdl=joystick.call_in_sdl_thread, **kwargs
        )
        pads.append(pad)
        _wait_until(lambda: any(d.instance_id == pad.instance_id for d in joystick.devices()))
        return pad

    yield _attach
    for pad in pads:
        pad.detach()
