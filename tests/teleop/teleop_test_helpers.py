"""Constants shared by the teleop tests (imported by name; pytest puts this folder on the path)."""

#: The robot's watchdog for trial tests. Robota 1's 250 ms trips when the test process is
#: starved for a quarter second (CI runs these tests with the CPU saturated), which is the
#: host's fault the control-core work addresses, not what a trial test checks; the watchdog
#: itself is tested in tests/robot.
TRIAL_TEST_WATCHDOG_MS = 2000

#: SerialRobot's reply and write timeout for trial tests: a simulator thread starved on a
#: saturated CPU reads its pty late, and 0.5 s then fails the handshake or a write.
TRIAL_TEST_TIMEOUT_S = 2.0

#: How long the simulated robot may be silent before SerialRobot drops the link, for trial
#: tests: a simulator thread starved on a saturated CPU can be silent for over a second.
TRIAL_TEST_LINK_SILENCE_S = 5.0
