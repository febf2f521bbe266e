"""Owns human trials: the trial state machine, safety policy, control loop and commit path.
May import robot, inputs, storage (docs/architecture.md, Package map); Qt-free.

`TeleopLoop(slot, inputs, arbiter=..., settings=TeleopSettings(...))` polls an `InputSource`,
commands the robot and saves each trial through a `SessionWriter`; the GUI pulls
`TeleopLoop.snapshot()`. One job per module (docs/architecture.md, "The teleop loop"): the
states as data (`trial_machine`), the safety policy (`safety_policy`, pure), the robot's
reports (`robot_events`), the commit path (`trial_commit`), the requests (`request_table`),
the input (`input_handling`), carrying out (`trial_controller`), a trial's row
(`trial_records`). `stick_to_angles` maps the stick onto the joint ranges;
`ScriptedVolunteer(plan).bind(loop).input` is a machine player for demos and tests.
"""

from robota_gui.teleop.scripted_volunteer import PlannedTrial, ScriptedVolunteer
from robota_gui.teleop.stick_mapping import angles_to_stick, deflection, stick_to_angles
from robota_gui.teleop.teleop_loop import RequestKind, TeleopLoop
from robota_gui.teleop.teleop_types import (
    STATES,
    TELEOP_OWNER,
    FixedRobot,
    RobotSlot,
    SessionEndCause,
    SwingStop,
    TeleopSettings,
    TeleopSnapshot,
)
from robota_gui.teleop.trial_machine import (
    TRANSITIONS,
    Transition,
    TrialEvent,
    TrialMachine,
    TrialState,
)

__all__ = [
    "STATES",
    "TELEOP_OWNER",
    "TRANSITIONS",
    "FixedRobot",
    "PlannedTrial",
    "RequestKind",
    "RobotSlot",
    "ScriptedVolunteer",
    "SessionEndCause",
    "SwingStop",
    "TeleopLoop",
    "TeleopSettings",
    "TeleopSnapshot",
    "Transition",
    "TrialEvent",
    "TrialMachine",
    "TrialState",
    "angles_to_stick",
    "deflection",
    "stick_to_angles",
]
