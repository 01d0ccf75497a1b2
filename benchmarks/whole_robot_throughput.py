"""Whole-robot plant throughput: robot-ticks per wall second, and the cost of one substep.

The whole-robot plant (hamrgen.plant.whole_robot) steps one robot: per 2.5 kHz tick
``plant_substeps`` physics substeps, each one MuJoCo step (chassis, legs, floor contact),
one batched native call of the four transmissions (4 RK4 steps each), one leg-pose call,
and the Python glue between them. The robot trots in place under an open-loop sine drive
(30 Hz, 100 um, lift leading by 90 degrees) so that the feet make and break contact.

Two paths: native (the substeps of a tick in C, whole_robot_native.c, one call per tick)
and Python (the reference path, one Python substep at a time). Prints robot-ticks/s of each
(median of repeats) and the per-substep split: MuJoCo (mj_step and mj_rnePostConstraint)
and transmissions (the batched RK4 substep and pose calls) timed around those same native
calls on the Python path; the rest of a native tick (C glue, the per-tick Python: DAC/ADC
conversion, noise, checks) is its wall time minus those. Not a test.

Run: taskset -c 0 python benchmarks/whole_robot_throughput.py [--seconds 2]
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

import mujoco
import numpy as np

from hamrgen.plant.drives import sine_drive_V, small_signal_drive_V
from hamrgen.plant.from_robot import robot_params
from hamrgen.plant.whole_robot import WholeRobotPlant
from hamrgen.robot.board import Board
from hamrgen.robot.load import load

TARGET_TICKS_PER_S = 10_000


class Timed:
    """Wraps a callable and accumulates its wall time."""

    def __init__(self, fn):
        self.fn, self.t = fn, 0.0

    def __call__(self, *a):
        t0 = time.perf_counter()
        r = self.fn(*a)
        self.t += time.perf_counter() - t0
        return r


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=2.0, help="wall seconds per repeat")
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    robot = load()
    f = 30.0
    amp = small_signal_drive_V(robot_params(robot), f, 100e-6).reshape(8)
    n = int(robot.loop_hz)
    t = np.arange(n) / robot.loop_hz
    rates = {}
    for native in (True, False):
        pl = WholeRobotPlant(robot, noise=True, native=native)
        dac = pl.electronics.volts_to_dac(sine_drive_V(Board.of(robot).u0_V, amp, f, t))
        for k in range(200):                      # land and start walking in place
            pl.step(dac[k % n:k % n + 1])
        got = []
        k = 0
        for _ in range(args.repeats):
            t0 = time.perf_counter()
            ticks = 0
            while time.perf_counter() - t0 < args.seconds:
                pl.step(dac[k % n:k % n + 1])
                k += 1
                ticks += 1
            got.append(ticks / (time.perf_counter() - t0))
        rates[native] = statistics.median(got)
    rate = rates[True]

    # cost split: wrap the native calls in timers for one more run
    mj_step, mj_rne = Timed(mujoco.mj_step), Timed(mujoco.mj_rnePostConstraint)
    fn = pl._fn
    tick, pose = Timed(fn.tick), Timed(fn.pose)
    mujoco_step, mujoco_rne = mujoco.mj_step, mujoco.mj_rnePostConstraint
    fn_tick, fn_pose = fn.tick, fn.pose
    mujoco.mj_step, mujoco.mj_rnePostConstraint = mj_step, mj_rne
    fn.tick, fn.pose = tick, pose
    try:
        n_sub = 0
        t0 = time.perf_counter()
        while time.perf_counter() - t0 < args.seconds:
            pl.step(dac[k % n:k % n + 1])
            k += 1
            n_sub += pl.substeps
        wall = time.perf_counter() - t0
    finally:
        mujoco.mj_step, mujoco.mj_rnePostConstraint = mujoco_step, mujoco_rne
        fn.tick, fn.pose = fn_tick, fn_pose
    us = lambda x: 1e6 * x / n_sub  # noqa: E731
    t_mj, t_tr = mj_step.t + mj_rne.t, tick.t + pose.t
    t_py = wall - t_mj - t_tr
    aff = sorted(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else "?"
    print(f"# whole-robot plant, robot '{robot.name}', {robot.loop_hz:g} Hz ticks, "
          f"{pl.substeps} substeps/tick ({pl.h_s * 1e6:.0f} us), MuJoCo {mujoco.__version__}, "
          f"CPU affinity {aff}, load average {os.getloadavg()[0]:.1f}")
    print(f"robot-ticks/s, native: {rate:,.0f} ({rate / robot.loop_hz:.2f} x real time); "
          f"Python path: {rates[False]:,.0f} (median of {args.repeats}); target >= "
          f"{TARGET_TICKS_PER_S:,}")
    print(f"Python path, per substep ({n_sub} timed): total {us(wall):.1f} us = MuJoCo "
          f"{us(t_mj):.1f} us (mj_step {us(mj_step.t):.1f}, contact wrenches {us(mj_rne.t):.1f}) "
          f"+ transmissions {us(t_tr):.1f} us (4 legs x 4 RK4 {us(tick.t):.1f}, pose "
          f"{us(pose.t):.1f}) + Python {us(t_py):.1f} us")
    sub_native = 1e6 / rate / pl.substeps
    rest = sub_native - us(t_mj) - us(t_tr)
    print(f"native path, per substep: total {sub_native:.1f} us = MuJoCo {us(t_mj):.1f} + "
          f"transmissions {us(t_tr):.1f} + glue and per-tick Python {rest:.1f} us "
          f"(shares {us(t_mj) / sub_native:.0%}, {us(t_tr) / sub_native:.0%}, "
          f"{rest / sub_native:.0%})")


if __name__ == "__main__":
    main()
