"""Human trials (teleoperation): the trial state machine and its control loop, Qt-free.

`TeleopLoop(slot, inputs, arbiter=..., settings=TeleopSettings(...))` polls an `InputSource`,
commands the robot and saves each trial through a `SessionWriter`; the GUI pulls
`TeleopLoop.snapshot()`. `stick_to_angles` maps the stick onto the joint ranges;
`ScriptedVolunteer(plan).bind(loop).input` is a machine player for demos and tests.
"""

from robota_gui.teleop.scripted_volunteer import PlannedTrial, ScriptedVolunteer
from robota_gui.teleop.stick_mapping import angles_to_stick, deflection, stick_to_angles
from robota_gui.teleop.teleop_loop import (
    STATES,
    TELEOP_OWNER,
    FixedRobot,
    RobotSlot,
    SessionEndCause,
    TeleopLoop,
    TeleopSettings,
    TeleopSnapshot,
    Transition,
)

__all__ = [
    "STATES",
    "TELEOP_OWNER",
    "FixedRobot",
    "PlannedTrial",
    "RobotSlot",
    "ScriptedVolunteer",
    "SessionEndCause",
    "TeleopLoop",
    "TeleopSettings",
    "TeleopSnapshot",
    "Transition",
    "angles_to_stick",
    "deflection",
    "stick_to_angles",
]
