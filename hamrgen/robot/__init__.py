"""Robot description files: schema, validation, the embedded default robot."""

from hamrgen.robot.load import Robot, load, parse

__all__ = ["Robot", "load", "parse"]
