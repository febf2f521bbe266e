"""`robota-gui check-robot` against the reference firmware: every rule passes on the real build,
and a build with a planted fault fails the rules that fault breaks."""

from __future__ import annotations

import pytest

from robota_gui.robot.conformance import Checker, ConformanceReport
from robota_gui.robot.firmware_process import build_firmware, start_firmware


def _check(binary) -> ConformanceReport:
    import serial

    with start_firmware(binary=binary, seed=0) as fw:
        port = serial.serial_for_url(fw.url, timeout=0.05)
        try:
            return Checker(port, reply_timeout_s=0.5, seed=1).run()
        finally:
            port.close()


def test_the_firmware_passes_every_rule(firmware_binary):
    report = _check(firmware_binary)
    assert report.failed_rules() == []
    assert len(report.results) >= 25


@pytest.mark.parametrize(
    ("fault", "broken", "words"),
    [
        (
            "FAULT_NO_WATCHDOG",
            {"the watchdog trips once per silence, also when idle"},
            "",
        ),
        # Judged over the whole run: about one reply in seven has a check with no letter in it,
        # which reads the same in either case, so no single reply (the HELLO ACK, say) is sure
        # to be refused.
        (
            "FAULT_LOWERCASE_HEX",
            {"TEL and EVT count up by one, and every robot frame is valid"},
            "with the check in lower-case hex",
        ),
    ],
)
def test_a_planted_fault_is_reported(firmware_build_dir, fault, broken, words):
    binary = build_firmware(firmware_build_dir / fault, faults=(fault,))
    report = _check(binary)
    assert broken <= set(report.failed_rules())
    details = " ".join(r.detail for r in report.results if r.rule in broken)
    assert words in details
