"""Robot-level identification: records -> calibration -> one model per transmission.

:func:`identify` calibrates every sensing channel from the rest and identification
records, runs N4SID per transmission (:mod:`hamrgen.ident.model`), estimates each model's
process noise from its one-step residual, and fits the nonlinear in-air model the
feed-forward uses (:mod:`hamrgen.ident.ffmodel`). The result, a frozen
:class:`Identification`, is all that the design layer reads about the robot besides the
board's electronics specification: the plant's physical parameters are never read.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import control
import numpy as np

from hamrgen.ident.calibration import ChannelCalibration, calibrate, readings_V
from hamrgen.ident.ffmodel import FeedforwardModel, identify_feedforward_model
from hamrgen.ident.model import TransmissionModel, process_input
from hamrgen.ident.model import identify as identify_transmission
from hamrgen.ident.records import Records, leg_states, simulated_records
from hamrgen.robot.board import Board
from hamrgen.robot.load import Robot

Progress = Callable[[str], None]


@dataclass(frozen=True)
class IdentOptions:
    """What identification reads besides the robot and the records: the length of the
    simulated identification record and the seed of the simulated sessions."""

    ident_seconds: float = 4.0
    seed: int = 1


@dataclass(frozen=True)
class Identification:
    """Calibration (8 channels, channel order) and models (4 transmissions, leg order)."""

    robot: Robot
    options: IdentOptions
    calibration: tuple[ChannelCalibration, ...]
    models: tuple[TransmissionModel, ...]
    ff_models: tuple[FeedforwardModel, ...]

    @property
    def board(self) -> Board:
        return Board.of(self.robot)

    def statespace(self, leg: str) -> control.StateSpace:
        """Identified process model of ``leg`` as a discrete python-control StateSpace.

        States [q_s, qdot_s, q_l, qdot_l] (m, m/s), inputs actuator voltages minus u_0 (V),
        outputs the states (C = I), sample time the loop period.
        """
        m = self.models[self.robot.legs.index(leg)]
        return control.ss(m.A, m.B, np.eye(4), np.zeros((4, 2)), m.h_s)

    @property
    def adc_offsets_V(self) -> tuple[np.ndarray, np.ndarray]:
        """Calibrated ADC offsets (V^m, V), each (8,) in channel order."""
        return (np.array([c.offset_vm_V for c in self.calibration]),
                np.array([c.offset_v_V for c in self.calibration]))

    def leg_calibration(self, leg_index: int) -> tuple[ChannelCalibration, ChannelCalibration]:
        """(swing, lift) calibration of one transmission."""
        return self.calibration[2 * leg_index], self.calibration[2 * leg_index + 1]


def shunt_ohm(robot: Robot) -> np.ndarray:
    """Nominal shunt resistors of the board (a component value, not a plant parameter)."""
    return np.array([robot.get(f"legs.{c}.shunt_ohm") for c in robot.channel_names])


def identify(robot: Robot, options: IdentOptions = IdentOptions(), records: Records | None = None,
             progress: Progress | None = None) -> Identification:
    """Calibrate and identify ``robot`` from ``records`` (default: simulated sessions)."""
    say = progress or (lambda s: None)
    board = Board.of(robot)
    u0, h = board.u0_V, robot.period_s
    if records is None:
        say("recording rest, identification and validation runs on the simulated robot")
        records = simulated_records(robot, options.ident_seconds, options.seed)
    say("calibrating sensors")
    cal = calibrate(records.rest, records.ident, shunt_ohm(robot), u0)
    offsets = (np.array([c.offset_vm_V for c in cal]), np.array([c.offset_v_V for c in cal]))
    _, v_samples = readings_V(records.ident, offsets)
    v = process_input(v_samples)
    cmd = records.ident.dac_counts * float(records.ident.meta["dac_lsb_V"])
    models, ffms = [], []
    for i, leg in enumerate(robot.legs):
        say(f"identifying transmission {leg}")
        x = leg_states(records.ident, i)
        m = identify_transmission(leg, v[:, 2 * i:2 * i + 2], x, u0, h)
        # W^p: covariance of the one-step residual in physical coordinates
        w = x[1:] - x[:-1] @ m.A.T - (v[:-1, 2 * i:2 * i + 2] - u0) @ m.B.T
        m = TransmissionModel(leg, m.A, m.B, np.cov(w.T), u0, h)
        models.append(m)
        ffms.append(identify_feedforward_model(m, x, v_samples[:, 2 * i:2 * i + 2],
                                               cmd[:, 2 * i:2 * i + 2]))
    return Identification(robot, options, tuple(cal), tuple(models), tuple(ffms))
