"""Open-loop sinusoidal drive of a simulated robot (``hamrgen simulate``)."""

from __future__ import annotations

from typing import Callable

import numpy as np

from hamrgen.errors import UserError
from hamrgen.plant.drives import sine_drive_V, small_signal_drive_V
from hamrgen.plant.from_robot import robot_params
from hamrgen.robot.board import Board
from hamrgen.robot.load import Robot
from hamrgen.robot.shape import N_CHANNELS
from hamrgen.plant.record import record_drive
from hamrgen.trajectory import Trajectory

Progress = Callable[[int, int], None]


def open_loop_sine(robot: Robot, freq_Hz: float, amplitude_m: float = 100e-6,
                   seconds: float = 1.0, contact: bool = False, seed: int = 0,
                   lift_phase_deg: float = 90.0, noise: bool = True,
                   progress: Progress | None = None) -> Trajectory:
    """Drive every actuator with ``u_0 + a sin(2 pi f t + phase)`` and record the run.

    The lift actuators lead the swing actuators by ``lift_phase_deg`` so that each leg tip
    traces a loop. ``a`` per actuator comes from the plant's small-signal gain, so the
    nominal deflection amplitude is ``amplitude_m`` (the nonlinear plant will differ).
    """
    nyquist = 0.5 * robot.loop_hz
    if not 0 < freq_Hz < nyquist:
        raise UserError(f"freq_Hz = {freq_Hz:g}: must be in (0, {nyquist:g}) Hz (below half the loop rate)")
    if not 0 < amplitude_m <= 250e-6:
        raise UserError(f"amplitude {amplitude_m * 1e6:g} um: must be in (0, 250] um "
                        "(hard stops sit near 200 um)")
    if not 0 < seconds <= 3600:
        raise UserError(f"seconds = {seconds:g}: must be in (0, 3600]")
    # the operator sets the drive up from the in-air small-signal gain
    amp = small_signal_drive_V(robot_params(robot), freq_Hz, amplitude_m).reshape(1, N_CHANNELS)
    board = Board.of(robot)
    u0, headroom = board.u0_V, board.headroom_V
    if amp.max() > headroom:
        feasible = amplitude_m * headroom / amp.max()
        raise UserError(f"amplitude {amplitude_m * 1e6:g} um at {freq_Hz:g} Hz needs "
                        f"{amp.max():.0f} V of drive, more than the {headroom:.0f} V available "
                        f"around u_0; use at most {feasible * 1e6:.0f} um")
    n = max(2, int(round(seconds * robot.loop_hz)))
    t = np.arange(n) / robot.loop_hz
    drive = sine_drive_V(u0, amp[0], freq_Hz, t, lift_phase_deg)
    return record_drive(robot, drive, contact=contact, seed=seed, noise=noise, progress=progress,
                        experiment={"kind": "open_loop_sine", "freq_Hz": freq_Hz,
                                    "amplitude_m": amplitude_m, "lift_phase_deg": lift_phase_deg,
                                    "noise": noise,
                                    "drive_amplitude_V": [float(a) for a in amp[0]]})
