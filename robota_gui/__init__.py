"""Robota Workbench: teleoperation, MultiDonut learning and analysis for the Robota set-up.

Importing this package is cheap and pulls in no Qt, SDL or serial code.
"""

__version__ = "0.1.0"
