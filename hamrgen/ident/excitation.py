"""Excitation signals for identification, and the drive of a simulated identification session."""

from __future__ import annotations

import numpy as np

from hamrgen.plant.record import record_drive
from hamrgen.robot.board import Board
from hamrgen.robot.load import Robot
from hamrgen.robot.shape import N_CHANNELS


def multisine(n: int, fs_Hz: float, f_lo_Hz: float, f_hi_Hz: float, n_channels: int,
              seed: int, df_Hz: float | None = None) -> np.ndarray:
    """Unit-peak random-phase multisines, one per channel, shape (n, n_channels).

    The frequency grid (spacing ``df_Hz``, default fs/n rounded so the record holds whole
    periods) is dealt out round-robin over the channels, so the channels excite disjoint
    lines and are uncorrelated; the phases are random (seeded), which keeps the crest
    factor moderate. Each channel is scaled to a peak of 1.
    """
    df = fs_Hz / n if df_Hz is None else df_Hz
    lines = np.arange(np.ceil(f_lo_Hz / df), np.floor(f_hi_Hz / df) + 1) * df
    if lines.size < n_channels:
        raise ValueError("band too narrow for the number of channels")
    rng = np.random.default_rng(seed)
    t = np.arange(n) / fs_Hz
    out = np.zeros((n, n_channels))
    for c in range(n_channels):
        f = lines[c::n_channels]
        ph = rng.uniform(0, 2 * np.pi, f.size)
        out[:, c] = np.sin(2 * np.pi * np.outer(t, f) + ph).sum(axis=1)
        out[:, c] /= np.abs(out[:, c]).max()
    return out


def identification_drive(robot: Robot, seconds: float, seed: int, peak_m: float = 150e-6,
                         f_lo_Hz: float = 5.0, f_hi_Hz: float = 200.0) -> np.ndarray:
    """Multisine drive (T, N_CHANNELS) volts scaled per actuator so deflections peak near ``peak_m``.

    The scale is found by a pilot run at 10 V amplitude (what an operator does with a
    displacement sensor), then clipped to the drive range around u_0.
    """
    fs = robot.loop_hz
    n = int(round(seconds * fs))
    shape = multisine(n, fs, f_lo_Hz, f_hi_Hz, N_CHANNELS, seed)
    board = Board.of(robot)
    u0, head = board.u0_V, board.headroom_V
    pilot = record_drive(robot, u0 + 10.0 * shape, seed=seed)
    peak = np.abs(pilot.truth["q_m"]).max(axis=0)
    amp = np.minimum(10.0 * peak_m / np.maximum(peak, 1e-9), head)
    return u0 + amp * shape
