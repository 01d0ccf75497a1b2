"""Errors a user can cause and fix. The CLI prints them without a traceback, exit code 2."""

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
