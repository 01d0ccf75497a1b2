"""Excitation signals and the simulated rig experiments that record identification data."""

from __future__ import annotations

from typing import Callable

import numpy as np

from hamrgen.robot.load import Robot
from hamrgen.trajectory import Trajectory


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


def record_drive(robot: Robot, drive_V: np.ndarray, contact: bool = False, seed: int = 0,
                 experiment: dict | None = None, noise: bool = True,
                 progress: Callable[[int, int], None] | None = None) -> Trajectory:
    """Run the simulated robot under a prescribed drive (T, 8) volts and record it.

    Plays the role of a rig session: DAC commands in, ADC counts out, and the ground truth
    that a displacement sensor would give.
    """
    from hamrgen import __version__
    from sil.plant import RobotPlant

    plant = RobotPlant(robot, contact=contact, seed=seed, noise=noise)
    el = plant.electronics
    n = drive_V.shape[0]
    dac = el.volts_to_dac(drive_V)
    rec = {k: np.empty((n, 8), np.int32) for k in ("adc_vm_counts", "adc_v_counts")}
    truth = {"q_m": np.empty((n, 8)), "qdot_m_per_s": np.empty((n, 8)),
             "leg_xz_m": np.empty((n, 4, 2)), "foot_m": np.empty((n, 4, 3)),
             "contact_force_N": np.empty((n, 4, 3))}
    s = plant.reset()
    every = max(1, n // 20)
    for k in range(n):
        rec["adc_vm_counts"][k], rec["adc_v_counts"][k] = s.vm_counts[0], s.v_counts[0]
        tr = plant.truth()
        for key in truth:
            truth[key][k] = getattr(tr, key)[0]
        s = plant.step(dac[k:k + 1])
        if progress and (k + 1) % every == 0:
            progress(k + 1, n)
    meta = {"robot": robot.name, "robot_toml": robot.text, "loop_hz": robot.loop_hz,
            "dac_lsb_V": float(el.dac_lsb_V[0, 0]), "adc_lsb_V": float(el.adc_lsb_V[0, 0]),
            "channels": list(robot.channel_names), "generator": f"hamrgen {__version__}",
            "experiment": {"contact": contact, "seed": seed, **(experiment or {})}}
    return Trajectory(t_s=np.arange(n) / robot.loop_hz, dac_counts=dac, meta=meta,
                      truth=truth, **rec)


def identification_drive(robot: Robot, seconds: float, seed: int, peak_m: float = 150e-6,
                         f_lo_Hz: float = 5.0, f_hi_Hz: float = 200.0) -> np.ndarray:
    """Multisine drive (T, 8) volts scaled per actuator so deflections peak near ``peak_m``.

    The scale is found by a pilot run at 10 V amplitude (what an operator does with a
    displacement sensor), then clipped to the drive range around u_0.
    """
    fs = robot.loop_hz
    n = int(round(seconds * fs))
    shape = multisine(n, fs, f_lo_Hz, f_hi_Hz, 8, seed)
    d = robot.data["drive"]
    u0 = 0.5 * d["bias_V"]
    head = min(u0 - d["v_min_V"], d["v_max_V"] - u0)
    pilot = record_drive(robot, u0 + 10.0 * shape, seed=seed)
    peak = np.abs(pilot.truth["q_m"]).max(axis=0)
    amp = np.minimum(10.0 * peak_m / np.maximum(peak, 1e-9), head)
    return u0 + amp * shape
