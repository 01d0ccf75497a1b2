"""Errors a user can cause and fix. The CLI prints them without a traceback, exit code 2.

Library messages name the argument or file at fault (``s1 = 120``, ``data[0]``), never a
command-line flag: the same function serves scripts and the CLI.
"""

from __future__ import annotations


class UserError(Exception):
    """Bad input: a file, a value or an option the user supplied.

    The message says what is wrong, where (file and key), and how to fix it. Several
    problems found at once are joined one per line.
    """

    exit_code = 2


class RobotError(UserError):
    """The robot description is unreadable or invalid."""


class TrajectoryError(UserError):
    """A trajectory (simulated or recorded data) file is unreadable or invalid."""


class IdentificationError(UserError):
    """Calibration or identification cannot proceed on the given records."""


class DesignError(UserError):
    """The estimator, controller, references or feed-forward cannot be designed."""


class CodegenError(UserError):
    """The design cannot be turned into fixed-point firmware, or a firmware folder does
    not belong to the design it is paired with."""
