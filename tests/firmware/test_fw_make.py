"""`make -C firmware test` (the C unit tests with the doc's frames) passes, and the planted
faults are real: the C tests catch the lower-case hex build."""

from __future__ import annotations

import re
import shutil
import subprocess

import pytest

from robota_gui.robot.firmware_process import FIRMWARE_DIR, FirmwareError, build_firmware


def _make_test(build_dir, fault: str = "") -> subprocess.CompletedProcess:
    return subprocess.run(
        ["make", "-s", "-C", str(FIRMWARE_DIR), f"BUILD={build_dir}", f"FAULT={fault}", "test"],
        capture_output=True,
        text=True,
        timeout=120,
    )


def test_c_unit_tests_pass_and_report_the_ram(firmware_build_dir):
    done = _make_test(firmware_build_dir)
    assert done.returncode == 0, done.stdout + done.stderr
    assert "0 failed" in done.stdout
    # Every byte-for-byte frame of docs/protocol.md went through the C parser and CRC, and the
    # firmware said every robot frame of the section 11 capture.
    n_frames = int(re.search(r"doc frames checked: (\d+)", done.stdout).group(1))
    n_session = int(re.search(r"doc session frames compared: (\d+)", done.stdout).group(1))
    assert n_frames >= 60 and n_session >= 38, done.stdout
    assert "sizeof(robota) = " in done.stdout


def test_c_unit_tests_catch_the_lower_case_hex_fault(tmp_path, firmware_build_dir):
    done = _make_test(tmp_path, "-DFAULT_LOWERCASE_HEX")
    assert done.returncode != 0
    assert "FAIL" in done.stdout


def test_an_unknown_fault_is_refused_in_words(tmp_path, firmware_build_dir):
    with pytest.raises(FirmwareError, match="unknown planted fault"):
        build_firmware(tmp_path, faults=["FAULT_EVERYTHING"])


def test_no_sources_is_a_clear_error(tmp_path):
    with pytest.raises(FirmwareError, match="sources are not at"):
        build_firmware(tmp_path, firmware_dir=tmp_path)


def test_a_broken_build_reports_the_compiler_output(tmp_path, firmware_build_dir):
    src = tmp_path / "firmware"
    shutil.copytree(FIRMWARE_DIR, src, ignore=shutil.ignore_patterns("build*"))
    (src / "protocol.c").write_text("this is not C\n")
    with pytest.raises(FirmwareError, match="building the firmware failed") as info:
        build_firmware(tmp_path / "out", firmware_dir=src)
    assert "protocol.c" in info.value.message
