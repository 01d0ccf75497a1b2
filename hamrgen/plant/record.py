"""The simulated rig session: a prescribed drive in, the firmware interface's records out."""

from __future__ import annotations

from typing import Callable

import numpy as np

from hamrgen._version import __version__
from hamrgen.plant.factory import make_plant
from hamrgen.plant.openloop import run_open_loop
from hamrgen.robot.load import Robot
from hamrgen.robot.shape import N_CHANNELS, N_LEGS
from hamrgen.trajectory import Trajectory


def record_drive(robot: Robot, drive_V: np.ndarray, contact: bool = False, seed: int = 0,
                 experiment: dict | None = None, noise: bool = True,
                 progress: Callable[[int, int], None] | None = None) -> Trajectory:
    """Run the simulated robot under a prescribed drive (T, N_CHANNELS) volts and record it.

    Plays the role of a rig session: DAC commands in, ADC counts out, and the ground truth
    that a displacement sensor would give.
    """
    plant = make_plant(robot, "rig", contact=contact, seed=seed, noise=noise)
    el = plant.electronics
    n = drive_V.shape[0]
    dac = el.volts_to_dac(drive_V)
    rec = {k: np.empty((n, N_CHANNELS), np.int32) for k in ("adc_vm_counts", "adc_v_counts")}
    truth = {"q_m": np.empty((n, N_CHANNELS)), "qdot_m_per_s": np.empty((n, N_CHANNELS)),
             "leg_xz_m": np.empty((n, N_LEGS, 2)), "foot_m": np.empty((n, N_LEGS, 3)),
             "contact_force_N": np.empty((n, N_LEGS, 3))}
    plant.reset()
    # in C (plant/openloop.py: RobotPlant.step's ticks bit for bit), in 20 parts for progress
    every = max(1, -(-n // 20))
    for a in range(0, n, every):
        b = min(a + every, n)
        got = run_open_loop(plant, dac[a:b, None])
        rec["adc_vm_counts"][a:b], rec["adc_v_counts"][a:b] = got.vm_counts[:, 0], got.v_counts[:, 0]
        tr = plant.truth_of(got.x)
        for key in truth:
            truth[key][a:b] = getattr(tr, key)[:, 0]
        if progress:
            progress(b, n)
    meta = {"robot": robot.name, "robot_toml": robot.text, "loop_hz": robot.loop_hz,
            "dac_lsb_V": float(el.dac_lsb_V[0, 0]), "adc_lsb_V": float(el.adc_lsb_V[0, 0]),
            "channels": list(robot.channel_names), "generator": f"hamrgen {__version__}",
            "experiment": {"contact": contact, "seed": seed, **(experiment or {})}}
    return Trajectory(t_s=np.arange(n) / robot.loop_hz, dac_counts=dac, meta=meta,
                      truth=truth, **rec)
