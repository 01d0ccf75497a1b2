"""The records identification works from: a rest record, an identification record and a
validation record, either simulated rig sessions of the robot or a lab's trajectory files
(``docs/trajectory-format.md``)."""

from __future__ import annotations

import multiprocessing
import os
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass

import numpy as np

from hamrgen import trajectory
from hamrgen.errors import IdentificationError
from hamrgen.ident.excitation import identification_drive
from hamrgen.ident.model import MIN_TICKS
from hamrgen.plant.record import record_drive
from hamrgen.robot.board import Board
from hamrgen.robot.load import Robot
from hamrgen.robot.shape import N_CHANNELS
from hamrgen.trajectory import Trajectory


@dataclass(frozen=True)
class Records:
    rest: Trajectory
    ident: Trajectory
    validation: Trajectory


def simulated_records(robot: Robot, ident_seconds: float, seed: int,
                      workers: int | None = None) -> Records:
    """Rig sessions on the simulated robot: rest, identification and validation multisines.
    Each session is its own plant and seed, so with ``workers`` > 1 (default: the machine's
    cores) they run in processes side by side, the records the same either way (the
    plant's per-tick loop holds the GIL: threads would not use a second core)."""
    u0 = Board.of(robot).u0_V
    n_rest = int(round(0.5 * robot.loop_hz))
    jobs = [  # the longest first: the other worker takes the two shorter ones
        (identification_drive(robot, ident_seconds, seed), seed, {"kind": "multisine-identification"}),
        (np.full((n_rest, N_CHANNELS), u0), seed + 100, {"kind": "rest"}),
        (identification_drive(robot, ident_seconds / 2, seed + 1), seed + 1,
         {"kind": "multisine-validation"})]
    workers = (os.cpu_count() or 1) if workers is None else workers
    if workers > 1 and multiprocessing.parent_process() is None:
        with ProcessPoolExecutor(max_workers=min(workers, 2)) as pool:
            futs = [pool.submit(record_drive, robot, d, seed=s, experiment=e) for d, s, e in jobs]
            ident, rest, val = (f.result() for f in futs)
    else:
        ident, rest, val = (record_drive(robot, d, seed=s, experiment=e) for d, s, e in jobs)
    return Records(rest, ident, val)


def leg_states(traj: Trajectory, leg_index: int) -> np.ndarray:
    """Truth [q_s, qdot_s, q_l, qdot_l] (T, 4) of one leg."""
    q, qd = traj.truth["q_m"], traj.truth["qdot_m_per_s"]
    i = 2 * leg_index
    return np.c_[q[:, i], qd[:, i], q[:, i + 1], qd[:, i + 1]]


def records_from_files(paths: list[str], robot: Robot) -> Records:
    """Records from a lab's trajectory files (``data``, in the order given).

    A file whose DAC commands never change is the rest record (offsets and noise); the
    others need ground truth ``q_m`` and ``qdot_m_per_s``: the first is the identification
    record, the second (if any) the validation record. With a single excited record, its
    last 30 % is held out for validation.
    """
    rest, excited = None, []
    for p in paths:
        t = trajectory.load(p)
        if np.ptp(t.dac_counts, axis=0).max() == 0:
            if rest is not None:
                raise IdentificationError(f"{p}: a second rest record (constant drive); give one")
            rest = t
        else:
            t = trajectory.load(p, require_truth=("q_m", "qdot_m_per_s"))
            if t.n_ticks < MIN_TICKS:
                raise IdentificationError(f"{p}: {t.n_ticks} ticks is too short for "
                                          f"identification; record at least {MIN_TICKS} ticks")
            excited.append(t)
    if rest is None:
        raise IdentificationError("data: no rest record (a run with the drive held at u_0) "
                                  f"among {', '.join(paths)}; it is needed for offsets and noise")
    if not excited:
        raise IdentificationError("data: no excited record with ground truth among "
                                  f"{', '.join(paths)}")
    board = Board.of(robot)
    lsb = {"adc_lsb_V": board.adc_lsb_V, "dac_lsb_V": board.dac_lsb_V}
    for p, t in zip(paths, [rest, *excited]):
        if abs(t.loop_hz - robot.loop_hz) > 1e-9 * robot.loop_hz:
            raise IdentificationError(
                f"data: a record runs at {t.loop_hz:g} Hz but robot '{robot.name}' ticks at "
                f"{robot.loop_hz:g} Hz; record at the robot's loop rate")
        for key, value in lsb.items():
            got = t.meta.setdefault(key, value)  # absent: the board's spec
            if abs(got - value) > 1e-9 * value:
                raise IdentificationError(f"data: meta.{key} = {got:g} V differs from the robot "
                                          f"description's {value:g} V; check the robot file")
    if len(excited) == 1:
        t = excited[0]
        cut = int(0.7 * t.n_ticks)

        def part(a: int, b: int) -> Trajectory:
            return Trajectory(t_s=t.t_s[a:b] - t.t_s[a], dac_counts=t.dac_counts[a:b],
                              adc_vm_counts=t.adc_vm_counts[a:b], adc_v_counts=t.adc_v_counts[a:b],
                              meta=t.meta, truth={k: v[a:b] for k, v in t.truth.items()})
        return Records(rest, part(0, cut), part(cut, t.n_ticks))
    return Records(rest, excited[0], excited[1])
